#include "binocle/rectify.hpp"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include <spdlog/spdlog.h>

#include "binocle/error.hpp"
#include "binocle/stats.hpp"
#include "binocle/io.hpp"

namespace binocle::rectify {
namespace {

cv::Mat gray8(const cv::Mat& m) {
  cv::Mat g = to_grey(m);
  if (g.depth() != CV_8U) g.convertTo(g, CV_8U);
  return g;
}

// The nearest-rank quantile, 0 for no values.
double quantile_or_0(std::vector<double> v, double q) { return v.empty() ? 0 : binocle::quantile(std::move(v), q); }

// Vertex offset of a parabola through (-1, a), (0, b), (1, c), in [-0.5, 0.5].
double parabola(double a, double b, double c) {
  const double den = a - 2 * b + c;
  if (std::abs(den) < 1e-12) return 0;
  return std::clamp(0.5 * (a - c) / den, -0.5, 0.5);
}

}  // namespace

bool CheckOptions::validate(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  if (!(threshold_px > 0)) return fail("threshold_px must be positive");
  if (max_features < 1) return fail("max_features must be >= 1");
  if (max_dy_px < 1) return fail("max_dy_px must be >= 1");
  if (max_disparity_px < 0) return fail("max_disparity_px must be >= 0");
  if (half_window_px < 2) return fail("half_window_px must be >= 2");
  if (!(min_ncc > 0 && min_ncc < 1)) return fail("min_ncc must be in (0, 1)");
  if (!(max_second_ratio > 0 && max_second_ratio <= 1)) return fail("max_second_ratio must be in (0, 1]");
  if (min_matches < 1) return fail("min_matches must be >= 1");
  return true;
}

json CheckOptions::to_json() const { return json(*this); }

json CheckResult::to_json() const {
  return {{"features", features},
          {"matches", matches},
          {"median_dy_px", median_dy_px},
          {"median_abs_dy_px", median_abs_dy_px},
          {"p90_abs_dy_px", p90_abs_dy_px},
          {"mean_dy_px", mean_dy_px},
          {"conclusive", conclusive},
          {"drifted", drifted}};
}

CheckResult check_vertical_disparity(const cv::Mat& left_rect, const cv::Mat& right_rect, const CheckOptions& o) {
  std::string why;
  if (!o.validate(&why)) throw Error(ExitCode::usage, "invalid check options: " + why);
  if (left_rect.size() != right_rect.size()) throw_bad_input("", "left and right rectified images differ in size");
  const cv::Mat L = gray8(left_rect), R = gray8(right_rect);
  const int h = o.half_window_px, band = o.max_dy_px;
  const int maxd = o.max_disparity_px > 0 ? o.max_disparity_px : L.cols / 3;
  // Rectification leaves black borders; features must sit in valid image content.
  cv::Mat valid = L > 0;
  cv::erode(valid, valid, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * h + 3, 2 * h + 3)));
  std::vector<cv::Point2f> feats;
  cv::goodFeaturesToTrack(L, feats, o.max_features, 0.01, double(2 * h), valid, 5);
  CheckResult res;
  res.features = int(feats.size());
  std::vector<cv::Point2f> from, to;
  for (const auto& f : feats) {
    const int x = int(std::lround(f.x)), y = int(std::lround(f.y));
    if (x - h < 0 || y - h < 0 || x + h >= L.cols || y + h >= L.rows) continue;
    const cv::Mat tpl = L(cv::Rect(x - h, y - h, 2 * h + 1, 2 * h + 1));
    cv::Scalar mean, sd;
    cv::meanStdDev(tpl, mean, sd);
    if (sd[0] < 4) continue;
    const int x0 = std::max(0, x - maxd - h), x1 = std::min(R.cols, x + 8 + h + 1);
    const int y0 = std::max(0, y - band - h - 1), y1 = std::min(R.rows, y + band + h + 2);
    if (x1 - x0 < 2 * h + 3 || y1 - y0 < 2 * h + 3) continue;
    cv::Mat score;
    cv::matchTemplate(R(cv::Rect(x0, y0, x1 - x0, y1 - y0)), tpl, score, cv::TM_CCOEFF_NORMED);
    double best;
    cv::Point at;
    cv::minMaxLoc(score, nullptr, &best, nullptr, &at);
    if (!(best >= o.min_ncc) || at.y == 0 || at.y == score.rows - 1) continue;
    // Ambiguity across rows (the same structure a few rows away) makes dy meaningless; along the
    // row it does not matter (repetitive texture changes the disparity, not dy).
    cv::Mat masked = score.clone();
    masked.rowRange(std::max(0, at.y - 2), std::min(score.rows, at.y + 3)).setTo(-1);
    double second;
    cv::minMaxLoc(masked, nullptr, &second);
    if (second > o.max_second_ratio * best) continue;
    const double sy = parabola(score.at<float>(at.y - 1, at.x), score.at<float>(at.y, at.x),
                               score.at<float>(at.y + 1, at.x));
    const double sx = at.x > 0 && at.x + 1 < score.cols
                          ? parabola(score.at<float>(at.y, at.x - 1), score.at<float>(at.y, at.x),
                                     score.at<float>(at.y, at.x + 1))
                          : 0.0;
    // The template centre (x, y) matched at the right-image position below.
    from.emplace_back(float(x), float(y));
    to.emplace_back(float(x0 + at.x + h + sx), float(y0 + at.y + h + sy));
  }
  // Sub-pixel refinement by Lucas-Kanade from the correlation match (NCC peaks alone are biased
  // towards whole pixels).
  std::vector<double> dys;
  if (!from.empty()) {
    std::vector<cv::Point2f> refined = to;
    std::vector<uchar> status;
    std::vector<float> err;
    cv::calcOpticalFlowPyrLK(L, R, from, refined, status, err, cv::Size(2 * h + 1, 2 * h + 1), 0,
                             cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.005),
                             cv::OPTFLOW_USE_INITIAL_FLOW);
    for (size_t i = 0; i < from.size(); ++i)
      if (status[i] && cv::norm(refined[i] - to[i]) < 1.0) dys.push_back(double(refined[i].y) - from[i].y);
  }
  res.matches = int(dys.size());
  if (dys.empty()) return res;
  std::vector<double> ad;
  double sum = 0;
  for (double d : dys) {
    ad.push_back(std::abs(d));
    sum += d;
  }
  res.median_dy_px = quantile_or_0(dys, 0.5);
  res.median_abs_dy_px = quantile_or_0(ad, 0.5);
  res.p90_abs_dy_px = quantile_or_0(ad, 0.9);
  res.mean_dy_px = sum / double(dys.size());
  res.conclusive = res.matches >= o.min_matches;
  res.drifted = res.conclusive && res.median_abs_dy_px > o.threshold_px;
  return res;
}

cv::Mat draw_epilines(const cv::Mat& left_rect, const cv::Mat& right_rect, int spacing_px) {
  cv::Mat l = left_rect, r = right_rect, out;
  if (l.channels() == 1) cv::cvtColor(l, l, cv::COLOR_GRAY2BGR);
  if (r.channels() == 1) cv::cvtColor(r, r, cv::COLOR_GRAY2BGR);
  cv::hconcat(l, r, out);
  const cv::Scalar colors[] = {{0, 255, 0}, {0, 0, 255}, {255, 0, 0}, {0, 255, 255}};
  for (int y = spacing_px / 2, i = 0; y < out.rows; y += std::max(1, spacing_px), ++i)
    cv::line(out, {0, y}, {out.cols - 1, y}, colors[i % 4], 1, cv::LINE_8);
  return out;
}

bool Options::validate(std::string* why) const {
  if (alpha != -2 && !(alpha >= 0 && alpha <= 1) && alpha != -1) {
    if (why) *why = "alpha must be in [0, 1]";
    return false;
  }
  return check_options.validate(why);
}

json Options::to_json() const {
  return {{"alpha", alpha == -2 ? json(nullptr) : json(alpha)},
          {"check", check},
          {"epilines", epilines},
          {"check_options", check_options.to_json()}};
}

Options Options::from_json(const json& j) {
  Options o;
  if (j.contains("alpha")) o.alpha = j["alpha"].is_null() ? -2 : j["alpha"].get<double>();
  o.check = j.value("check", o.check);
  o.epilines = j.value("epilines", o.epilines);
  if (j.contains("check_options")) o.check_options = j["check_options"].get<CheckOptions>();
  return o;
}

Rig prepare_rig(const Rig& rig, const Options& o) {
  if (!rig.is_stereo()) throw_bad_input("", "rectification needs a stereo rig (K2, D2, R, T)");
  Rig r = rig;
  if (o.alpha != -2) r.compute_rectification(o.alpha);
  else if (!r.has_rectification()) r.compute_rectification(0.0);
  return r;
}

FrameResult rectify_frame(const RectifyMaps& maps, const Rig& rig, const InputFrame& f, const fs::path& out,
                          const Options& o, const std::string& rig_name, const std::function<void()>& before_write) {
  const cv::Mat l = read_image(f.left), r = read_image(f.right);
  for (const auto& [img, file] : {std::pair{l, f.left}, std::pair{r, f.right}})
    check_size(img.size(), rig.image_size, file.string(), rig_name + " says", "wrong rig for these images?");
  OutputBatch outputs;  // this frame's images (and, with the first, the rig): all or none
  before_write();
  cv::Mat lr, rr;
  rectify_pair(maps, l, r, lr, rr);
  const std::string name = f.left.stem().string() + ".png", rname = f.right.stem().string() + ".png";
  write_image(out / "left" / name, lr);
  write_image(out / "right" / rname, rr);
  FrameResult res;
  json& rec = res.record;
  rec = f.record;
  for (const auto& [key, path] : {std::pair{"left_off", f.left_off}, std::pair{"right_off", f.right_off}})
    if (rec.contains(key) && !path.empty()) rec[key] = path.string();
  // The laser-off pair is rectified with the laser-on pair: downstream stages see one geometry.
  if (!f.left_off.empty() && !f.right_off.empty()) {
    const cv::Mat lo = read_image(f.left_off), ro = read_image(f.right_off);
    for (const auto& [img, file] : {std::pair{lo, f.left_off}, std::pair{ro, f.right_off}})
      check_size(img.size(), rig.image_size, file.string(), "its laser-on image is");
    cv::Mat lor, ror;
    rectify_pair(maps, lo, ro, lor, ror);
    fs::create_directories(out / "left_off");
    fs::create_directories(out / "right_off");
    write_image(out / "left_off" / name, lor);
    write_image(out / "right_off" / rname, ror);
    rec["left_off_raw"] = f.left_off.string();
    rec["right_off_raw"] = f.right_off.string();
    rec["left_off"] = (out / "left_off" / name).string();
    rec["right_off"] = (out / "right_off" / rname).string();
  }
  rec["format"] = "binocle.rectify/1";
  rec["frame"] = f.name;
  rec["left_raw"] = f.left.string();
  rec["right_raw"] = f.right.string();
  rec["left"] = (out / "left" / name).string();
  rec["right"] = (out / "right" / rname).string();
  rec["rig"] = (out / "rig.yaml").string();
  if (o.check) {
    const auto c = check_vertical_disparity(lr, rr, o.check_options);
    rec["check"] = c.to_json();
    if (!c.conclusive) {
      spdlog::warn("{}: check inconclusive: only {} matches", f.name, c.matches);
    } else if (c.drifted) {
      res.drifted = true;
      spdlog::warn("{}: median |dy| {:.2f} px > {:.2f} px: the rig has moved, recalibrate it", f.name,
                   c.median_abs_dy_px, o.check_options.threshold_px);
    } else {
      spdlog::info("{}: median |dy| {:.2f} px over {} matches: rectification holds", f.name, c.median_abs_dy_px,
                   c.matches);
    }
  }
  if (o.epilines) {
    const fs::path e = out / "epilines" / name;
    write_image(e, draw_epilines(lr, rr));
    rec["epilines"] = e.string();
  }
  outputs.commit();
  return res;
}

}  // namespace binocle::rectify
