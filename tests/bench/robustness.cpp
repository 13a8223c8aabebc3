// bench_robustness: every stage on scenes drawn from the families in data/families, run through
// the tools as users chain them, scored against the simulator's truth, plus the real images of
// ../shared/realdata. Prints one table (per stage and figure: n, median, p95, worst, target,
// pass) and writes the same as JSON. docs/robustness.md explains each figure.
#include <algorithm>
#include <numeric>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <set>

#include <CLI/CLI.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/flann.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/disparity.hpp"
#include "binocle/disparity_eval.hpp"
#include "binocle/io.hpp"
#include "binocle/rig.hpp"
#include "binocle/synth.hpp"
#include "testing.hpp"

using namespace binocle;

namespace {

// ---------------------------------------------------------------- figures
constexpr double kInfo = std::numeric_limits<double>::quiet_NaN();  // a figure without a target

// `le`: the figure is an error, p95 must be <= target; otherwise a rate whose 5th percentile
// (the value 95 % of the draws reach) must be >= target.
struct Figure {
  std::string stage, name, unit;
  double target = 0;
  bool le = true;
  std::string per;  // what one value is: draw, box, frame, pair, ...
  std::vector<double> values;
  int missing = 0;  // where the figure could not be measured (nothing found, a stage failed)
};

class Table {
 public:
  void add(const std::string& stage, const std::string& name, const std::string& unit, double target, bool le,
           const std::string& per, std::optional<double> v) {
    Figure& f = fig(stage, name, unit, target, le, per);
    if (v && std::isfinite(*v)) f.values.push_back(*v);
    else f.missing++;
  }
  const std::vector<Figure>& figures() const { return figs_; }

 private:
  Figure& fig(const std::string& stage, const std::string& name, const std::string& unit, double target, bool le,
              const std::string& per) {
    const std::string key = stage + "/" + name;
    const auto it = index_.find(key);
    if (it != index_.end()) return figs_[it->second];
    index_[key] = figs_.size();
    figs_.push_back({stage, name, unit, target, le, per, {}, 0});
    return figs_.back();
  }
  std::vector<Figure> figs_;
  std::map<std::string, size_t> index_;
};

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  const double pos = q * double(v.size() - 1);
  const size_t i = size_t(pos);
  const double f = pos - double(i);
  return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v[i];
}

// ---------------------------------------------------------------- running the tools
struct Context {
  fs::path bin, families, work, realdata;
  int supersample = 2;
  bool verbose = false;
};

std::string shell_quote(const std::string& s) {
  std::string out = "'";
  for (const char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

// Runs a bash pipeline (pipefail) with the tools first on PATH; stderr is appended to `log`.
bool sh(const Context& c, const std::string& cmd, const fs::path& log) {
  const std::string script = "set -o pipefail; PATH=" + shell_quote(c.bin.string()) + ":\"$PATH\"; " + cmd;
  if (c.verbose) std::fprintf(stderr, "+ %s\n", cmd.c_str());
  const std::string line = "bash -c " + shell_quote(script) + " 2>>" + shell_quote(log.string());
  return std::system(line.c_str()) == 0;
}

std::vector<json> read_records(const fs::path& p) {
  std::vector<json> out;
  if (!fs::exists(p)) return out;
  try {
    JsonLinesReader r(p.string());
    while (auto j = r.next()) out.push_back(std::move(*j));
  } catch (const std::exception&) {
  }
  return out;
}

fs::path resolve(const fs::path& base, const std::string& p) { return fs::path(p).is_absolute() ? fs::path(p) : base / p; }

template <int R, int C>
cv::Matx<double, R, C> matx(const cv::Mat& m) {
  cv::Mat d;
  m.convertTo(d, CV_64F);
  return cv::Matx<double, R, C>(d.clone().ptr<double>());
}

cv::Vec3d vec3(const json& j) { return {j[0].get<double>(), j[1].get<double>(), j[2].get<double>()}; }

// ---------------------------------------------------------------- truth helpers
// The floor plane of the truth (left camera frame) in the rectified frame, n pointing down.
struct FloorRect {
  cv::Vec3d n{0, 1, 0};
  double d = 0;
  double height(const cv::Vec3d& x) const { return d - n.dot(x); }
};

std::optional<FloorRect> truth_floor(const json& truth, const Rig& rig) {
  for (const auto& t : truth["objects"]) {
    if (t["kind"] != "floor") continue;
    const cv::Matx33d R1 = matx<3, 3>(rig.R1);
    const cv::Vec3d n_cam(t["plane"][0].get<double>(), t["plane"][1].get<double>(), t["plane"][2].get<double>());
    FloorRect f;
    f.n = R1 * n_cam;
    f.d = t["plane"][3].get<double>();
    if (f.d < 0) {
      f.n = -f.n;
      f.d = -f.d;
    }
    return f;
  }
  return std::nullopt;
}

// What the rig can see of each truth box: the rectified-left pixels with a true disparity that the
// right camera sees, inside the box's world-aligned extents and >= 5 mm over the floor; their
// nearest Z and their extent along the floor frame's right axis (what obstacles::width_mm means),
// plus one pixel's footprint at the edge. One pass over the truth maps for all boxes.
struct SeenBox {
  std::string name;
  double height_mm = 0;
  int pixels = 0;
  double near_z = 1e18, lo = 1e18, hi = -1e18, z_lo = 0;
  cv::Rect bbox;
  double width() const { return hi - lo + z_lo / focal; }
  double focal = 1;
};

// labels (optional): per pixel the index of the box it shows, -1 none, -2 floor (< 5 mm over it).
std::vector<SeenBox> seen_boxes(const json& truth, const Rig& rig, const cv::Mat& disp, const cv::Mat& visible,
                                cv::Mat* labels = nullptr) {
  std::vector<SeenBox> out;
  if (labels) *labels = cv::Mat(disp.size(), CV_32S, cv::Scalar(-1));
  const auto floor = truth_floor(truth, rig);
  if (!floor) return out;
  const cv::Matx33d R1 = matx<3, 3>(rig.R1);
  const cv::Matx44d Q = matx<4, 4>(rig.Q);
  const cv::Vec3d up = -floor->n;
  cv::Vec3d fwd = cv::Vec3d(0, 0, 1) - up * up[2];
  fwd *= 1.0 / cv::norm(fwd);
  const cv::Vec3d right = fwd.cross(up);
  struct Box {
    cv::Vec3d c;
    double w, h, d;
  };
  std::vector<Box> boxes;
  for (const auto& t : truth["objects"]) {
    if (t["kind"] != "box") continue;
    boxes.push_back({R1 * vec3(t["center_mm"]), t["width_mm"], t["height_mm"], t["depth_mm"]});
    SeenBox s;
    s.name = t["name"];
    s.height_mm = t["height_mm"];
    s.focal = Q(2, 3);
    out.push_back(s);
  }
  std::vector<cv::Point> tl(out.size(), {1 << 30, 1 << 30}), br(out.size(), {-1, -1});
  for (int v = 0; v < disp.rows; ++v)
    for (int u = 0; u < disp.cols; ++u) {
      const float d = disp.at<float>(v, u);
      if (!std::isfinite(d) || d <= 0 || visible.at<uint8_t>(v, u) == 0) continue;
      const cv::Vec4d h = Q * cv::Vec4d(u, v, d, 1);
      const cv::Vec3d p(h[0] / h[3], h[1] / h[3], h[2] / h[3]);
      const double ht = floor->height(p);
      if (ht < 5) {
        if (labels) labels->at<int>(v, u) = -2;
        continue;
      }
      for (size_t b = 0; b < boxes.size(); ++b) {
        const Box& B = boxes[b];
        if (ht > B.h + 3 || std::abs((p - B.c).dot(right)) > B.w / 2 + 3 || std::abs((p - B.c).dot(fwd)) > B.d / 2 + 3)
          continue;
        SeenBox& s = out[b];
        ++s.pixels;
        s.near_z = std::min(s.near_z, p[2]);
        const double lat = p.dot(right);
        if (lat < s.lo) s.lo = lat, s.z_lo = p[2];
        s.hi = std::max(s.hi, lat);
        tl[b] = {std::min(tl[b].x, u), std::min(tl[b].y, v)};
        br[b] = {std::max(br[b].x, u), std::max(br[b].y, v)};
        if (labels) labels->at<int>(v, u) = int(b);
        break;
      }
    }
  for (size_t b = 0; b < out.size(); ++b)
    if (out[b].pixels > 0) out[b].bbox = cv::Rect(tl[b], br[b] + cv::Point(1, 1));
  return out;
}

double iou(const cv::Rect& a, const cv::Rect& b) {
  const double inter = (a & b).area();
  return inter <= 0 ? 0 : inter / double(a.area() + b.area() - inter);
}

cv::Rect rect_of(const json& bbox) { return {bbox[0].get<int>(), bbox[1].get<int>(), bbox[2].get<int>(), bbox[3].get<int>()}; }

// ---------------------------------------------------------------- stages
struct Draw {
  std::string family;
  int index = 0;
  fs::path dir, log;
};

std::optional<Draw> render(const Context& c, const std::string& family, int k, int frames = -1) {
  Draw d{family, k, c.work / family / std::to_string(k), {}};
  d.log = d.dir.string() + ".log";
  fs::remove_all(d.dir);
  fs::create_directories(d.dir.parent_path());
  std::string cmd = "binocle-synth " + shell_quote((c.families / (family + ".yaml")).string()) + " --draw " +
                    std::to_string(k) + " -o " + shell_quote(d.dir.string()) + " >/dev/null";
  if (frames > 0) cmd += " --frames " + std::to_string(frames);
  if (c.supersample > 0) cmd += " --supersample " + std::to_string(c.supersample);
  if (!sh(c, cmd, d.log)) return std::nullopt;
  return d;
}

// Disparity scored on the truth maps: bad-1 on textured visible pixels, confident-wrong on
// textureless ones (a valid answer more than 1 px off, per textureless pixel), density.
// The search range a user would set for this rig and scene: the largest true disparity, rounded up
// to a multiple of 16 (at least 64).
int max_disp_for(const Draw& d) {
  const cv::Mat gt = read_pfm(d.dir / "truth" / "000000_disp.pfm");
  double hi = 0;
  for (int v = 0; v < gt.rows; ++v)
    for (int u = 0; u < gt.cols; ++u)
      if (std::isfinite(gt.at<float>(v, u))) hi = std::max(hi, double(gt.at<float>(v, u)));
  return std::max(64, int(std::ceil((hi + 1) / 16)) * 16);
}

struct DisparityScore {
  long tex = 0, tex_bad = 0, tex_valid = 0, tex_valid_good = 0, flat = 0, flat_wrong = 0, valid = 0, visible = 0;
  std::vector<double> tex_errors;  // signed, answered textured pixels within 5 px (the truth check's bias)
};

DisparityScore score_map(const cv::Mat& ours, const cv::Mat& gt, const cv::Mat& vis, const cv::Mat& mat) {
  DisparityScore s;
  for (int v = 0; v < gt.rows; ++v)
    for (int u = 0; u < gt.cols; ++u) {
      const float g = gt.at<float>(v, u), o = ours.at<float>(v, u);
      if (!std::isfinite(g) || vis.at<uint8_t>(v, u) == 0) continue;
      const bool ok = std::isfinite(o) && o > 0;
      const bool good = ok && std::abs(o - g) <= 1;
      ++s.visible;
      s.valid += ok;
      if (mat.at<uint8_t>(v, u) == 1) {
        ++s.tex;
        s.tex_bad += !good;
        s.tex_valid += ok;
        s.tex_valid_good += good;
        if (ok && std::abs(o - g) < 5) s.tex_errors.push_back(o - g);
      } else if (mat.at<uint8_t>(v, u) == 2) {
        ++s.flat;
        s.flat_wrong += ok && !good;
      }
    }
  return s;
}

// Disparity scored on the truth maps beside OpenCV SGBM on the same rectified pair (the peer, and
// the truth check: where SGBM answers on textured pixels it must agree with the truth).
void score_sim_disparity(const Context& c, Table& t, const std::string& stage, const json& rec, const Draw& d, int max_disp) {
  const std::string frame = rec.value("frame", "000000");
  cv::Mat ours;
  try {
    ours = read_disparity(resolve(d.dir, rec.at("disparity").get<std::string>()));
  } catch (const std::exception&) {
  }
  const fs::path truth = d.dir / "truth";
  const cv::Mat gt = read_pfm(truth / (frame + "_disp.pfm"));
  const cv::Mat vis = cv::imread((truth / (frame + "_visible.png")).string(), cv::IMREAD_GRAYSCALE);
  const cv::Mat mat = cv::imread((truth / (frame + "_material.png")).string(), cv::IMREAD_GRAYSCALE);
  if (ours.empty() || ours.size() != gt.size()) return t.add(stage, "textured bad-1", "%", 5, true, "draw", std::nullopt);
  const DisparityScore o = score_map(ours, gt, vis, mat);
  if (o.tex > 1000) t.add(stage, "textured bad-1", "%", 5, true, "draw", 100.0 * o.tex_bad / o.tex);
  if (o.flat > 1000) t.add(stage, "textureless confident-wrong", "%", 1, true, "draw", 100.0 * o.flat_wrong / o.flat);
  t.add(stage, "density (visible pixels)", "%", kInfo, false, "draw", o.visible ? 100.0 * o.valid / o.visible : 0.0);
  const fs::path sgbm = d.dir / "sgbm.pfm";
  if (rec.contains("left") && rec.contains("right") &&
      sh(c, "binocle-disparity " + shell_quote(resolve(d.dir, rec["left"]).string()) + " " +
                shell_quote(resolve(d.dir, rec["right"]).string()) + " --method sgbm --max-disp " + std::to_string(max_disp) +
                " -o " + shell_quote(sgbm.string()) + " >/dev/null",
         d.log)) {
    const DisparityScore p = score_map(read_pfm(sgbm), gt, vis, mat);
    if (p.tex > 1000) {
      t.add(stage, "textured bad-1, OpenCV SGBM (peer)", "%", kInfo, true, "draw", 100.0 * p.tex_bad / p.tex);
      if (o.tex > 1000 && p.tex_bad > 0)
        t.add(stage, "textured bad-1 ours / SGBM", "x", 1.0, true, "draw", double(o.tex_bad) / double(p.tex_bad));
      if (p.tex_valid > 1000)
        t.add("truth check", "SGBM answers within 1 px of the truth (textured)", "%", kInfo, false, "draw",
              100.0 * p.tex_valid_good / p.tex_valid);
      if (!p.tex_errors.empty())
        t.add("truth check", "|median SGBM - truth| (textured)", "px", 0.25, true, "draw",
              std::abs(quantile(p.tex_errors, 0.5)));
    }
  }
}

struct BoxCause {
  double good_share = 0, width_err = 0, dist_err = 0;
};
struct BoxCauses {
  std::vector<BoxCause> box;
  std::vector<int> best;  // per box the index of its best-overlapping positive obstacle, -1 none
};

// Per truth box: the share of its pixels where our disparity is within 1 px of the truth, and the
// width / nearest distance computed as the truth does but from our disparity on those pixels: what
// a perfect segmentation that also knew which answers to trust would give.
BoxCauses box_causes(const std::vector<SeenBox>& seen, const cv::Mat& labels, const cv::Mat& ours, const cv::Mat& gt,
                     const Rig& rig, const json& truth, const std::vector<const json*>& positives) {
  BoxCauses out;
  out.box.resize(seen.size());
  out.best.assign(seen.size(), -1);
  for (size_t b = 0; b < seen.size(); ++b) {
    double best_iou = 0.1;
    for (size_t k = 0; k < positives.size(); ++k) {
      const double v = iou(rect_of((*positives[k])["bbox"]), seen[b].bbox);
      if (v > best_iou) best_iou = v, out.best[b] = int(k);
    }
    if (out.best[b] < 0) out.best[b] = -1 - int(b);  // unique: no detection
  }
  const auto floor = truth_floor(truth, rig);
  if (ours.empty() || !floor) return out;
  const cv::Matx44d Q = matx<4, 4>(rig.Q);
  const cv::Vec3d up = -floor->n;
  cv::Vec3d fwd = cv::Vec3d(0, 0, 1) - up * up[2];
  fwd *= 1.0 / cv::norm(fwd);
  const cv::Vec3d right = fwd.cross(up);
  std::vector<double> lo(seen.size(), 1e18), hi(seen.size(), -1e18), zn(seen.size(), 1e18), zlo(seen.size(), 0);
  std::vector<int> good(seen.size(), 0);
  for (int v = 0; v < gt.rows; ++v)
    for (int u = 0; u < gt.cols; ++u) {
      const int b = labels.at<int>(v, u);
      if (b < 0) continue;
      const float d = ours.at<float>(v, u);
      if (!std::isfinite(d) || d <= 0 || std::abs(d - gt.at<float>(v, u)) > 1) continue;
      ++good[size_t(b)];
      const cv::Vec4d h = Q * cv::Vec4d(u, v, d, 1);
      const cv::Vec3d p(h[0] / h[3], h[1] / h[3], h[2] / h[3]);
      const double lat = p.dot(right);
      if (lat < lo[size_t(b)]) lo[size_t(b)] = lat, zlo[size_t(b)] = p[2];
      hi[size_t(b)] = std::max(hi[size_t(b)], lat);
      zn[size_t(b)] = std::min(zn[size_t(b)], p[2]);
    }
  for (size_t b = 0; b < seen.size(); ++b) {
    if (seen[b].pixels == 0) continue;
    out.box[b].good_share = 100.0 * good[b] / seen[b].pixels;
    if (hi[b] < lo[b]) continue;
    out.box[b].width_err = 100 * std::abs(hi[b] - lo[b] + zlo[b] / seen[b].focal - seen[b].width()) / seen[b].width();
    out.box[b].dist_err = 100 * std::abs(zn[b] - seen[b].near_z) / seen[b].near_z;
  }
  return out;
}

struct FalseCause {
  std::string cause;
  double floor = 0, wall = 0, other = 0, good = 0;
};

// What a false obstacle's image box shows in the truth: floor, the back wall (true depth beyond 0.9 x
// its distance), anything else; and how much of our disparity there is within 1 px of the truth.
FalseCause false_cause(const cv::Rect& r0, const cv::Mat& labels, const cv::Mat& ours, const cv::Mat& gt, double wall_z,
                       const Rig& rig) {
  FalseCause fc;
  const cv::Rect r = r0 & cv::Rect(0, 0, gt.cols, gt.rows);
  const cv::Matx44d Q = matx<4, 4>(rig.Q);
  int n = 0, fl = 0, wa = 0, valid = 0, good = 0;
  for (int v = r.y; v < r.br().y; ++v)
    for (int u = r.x; u < r.br().x; ++u) {
      const float g = gt.at<float>(v, u);
      if (!std::isfinite(g) || g <= 0) continue;
      ++n;
      const cv::Vec4d h = Q * cv::Vec4d(u, v, g, 1);
      const double z = h[2] / h[3];
      if (labels.at<int>(v, u) == -2) ++fl;
      else if (z > 0.9 * wall_z) ++wa;
      if (ours.empty()) continue;
      const float d = ours.at<float>(v, u);
      if (!std::isfinite(d) || d <= 0) continue;
      ++valid;
      good += std::abs(d - g) <= 1;
    }
  if (n == 0) return fc;
  fc.floor = 100.0 * fl / n, fc.wall = 100.0 * wa / n, fc.other = 100.0 - fc.floor - fc.wall;
  fc.good = valid ? 100.0 * good / valid : 0;
  fc.cause = fc.floor >= fc.wall && fc.floor >= fc.other ? "floor" : fc.wall >= fc.other ? "wall" : "other";
  if (fc.good < 50) fc.cause += "+disparity";
  return fc;
}

void stage_boxes(const Context& c, Table& t, int k) {
  const auto d = render(c, "boxes", k);
  if (!d) return t.add("boxes", "rendered", "", kInfo, false, "draw", std::nullopt);
  const fs::path m = d->dir / "measure.jsonl";
  const std::string D = shell_quote(d->dir.string());
  const std::string range = " --max-disp " + std::to_string(max_disp_for(*d));
  const bool ok = sh(c, "binocle-rectify --rig " + D + "/rig.yaml " + D + " -o " + D + "/rect | binocle-disparity - -o " +
                            D + "/disp" + range + " | binocle-measure - > " + shell_quote(m.string()) +
                            " && binocle-avoid decide " + shell_quote(m.string()) + " > " + D + "/decide.jsonl",
                     d->log);
  const auto recs = read_records(m);
  if (!ok || recs.empty()) {
    t.add("obstacles", "boxes found", "%", 100, false, "draw", std::nullopt);
    return;
  }
  const json& rec = recs[0];
  score_sim_disparity(c, t, "disparity (boxes)", rec, *d, max_disp_for(*d));

  const Rig rig = load_rig(d->dir / "rig.yaml");
  const json truth = read_json(d->dir / "truth" / "000000.json");
  const cv::Mat gt = read_pfm(d->dir / "truth" / "000000_disp.pfm");
  const cv::Mat vis = cv::imread((d->dir / "truth" / "000000_visible.png").string(), cv::IMREAD_GRAYSCALE);
  cv::Mat labels;
  const auto seen = seen_boxes(truth, rig, gt, vis, &labels);
  std::vector<const json*> positives;
  for (const auto& o : rec["obstacles"])
    if (o["kind"] == "positive") positives.push_back(&o);
  cv::Mat ours;
  try {
    ours = read_disparity(resolve(d->dir, rec.at("disparity").get<std::string>()));
  } catch (const std::exception&) {
  }
  if (ours.size() != gt.size()) ours.release();
  // The error split by cause: a box's figures against the same figures from our disparity on the
  // truth's pixels of that box (a perfect segmentation); a false obstacle by what its box shows.
  const BoxCauses causes = box_causes(seen, labels, ours, gt, rig, truth, positives);
  std::set<const json*> used;
  int counted = 0, found = 0, fragments = 0;
  for (size_t b = 0; b < seen.size(); ++b) {
    const auto& s = seen[b];
    if (s.height_mm < 100 || s.pixels < 200 || s.near_z < 300 || s.near_z > 4000) continue;
    ++counted;
    const json* best = nullptr;
    double best_iou = 0.1;
    for (const json* o : positives) {
      const double v = iou(rect_of((*o)["bbox"]), s.bbox);
      if (v > best_iou) best_iou = v, best = o;
    }
    for (const json* o : positives) {
      const cv::Rect r = rect_of((*o)["bbox"]);
      if (o != best && (r & s.bbox).area() > 0.5 * r.area()) {
        ++fragments;
        used.insert(o);
      }
    }
    if (!best) continue;
    ++found;
    used.insert(best);
    const double dz = 100 * std::abs((*best)["distance_mm"].get<double>() - s.near_z) / s.near_z;
    const double dw = 100 * std::abs((*best)["width_mm"].get<double>() - s.width()) / s.width();
    if (c.verbose)
      std::fprintf(stderr, "  %s: seen %d px, bbox %dx%d+%d+%d, Z %.0f W %.1f | ours Z %.0f W %.1f bbox %s\n", s.name.c_str(),
                   s.pixels, s.bbox.width, s.bbox.height, s.bbox.x, s.bbox.y, s.near_z, s.width(),
                   (*best)["distance_mm"].get<double>(), (*best)["width_mm"].get<double>(), (*best)["bbox"].dump().c_str());
    t.add("obstacles", "distance error", "%", 1.5, true, "box", dz);
    t.add("obstacles", "width error", "%", 3, true, "box", dw);
    // Uncertainty: the error in units of the reported sigma (coverage: the share of boxes <= 2,
    // target >= 90 %, printed with -v and in docs/robustness.md).
    auto in_sigmas = [&](const char* value, const char* sigma, double truth_value) -> std::optional<double> {
      if (!best->contains(sigma) || !(*best)[sigma].is_number() || (*best)[sigma].get<double>() <= 0) return std::nullopt;
      return std::abs((*best)[value].get<double>() - truth_value) / (*best)[sigma].get<double>();
    };
    const auto kz = in_sigmas("distance_mm", "distance_sigma_mm", s.near_z), kw = in_sigmas("width_mm", "width_sigma_mm", s.width());
    t.add("obstacles", "distance |error| / distance_sigma_mm", "sigma", kInfo, true, "box", kz);
    t.add("obstacles", "width |error| / width_sigma_mm", "sigma", kInfo, true, "box", kw);
    if (c.verbose)
      std::fprintf(stderr, "  sigmas %s: distance %.2f width %.2f\n", s.name.c_str(), kz ? *kz : -1.0, kw ? *kw : -1.0);
    if (c.verbose && b < causes.box.size()) {
      const auto& bc = causes.box[b];
      const int shared = int(std::count(causes.best.begin(), causes.best.end(), causes.best[b]));
      const cv::Rect r = rect_of((*best)["bbox"]);
      const char* cause = shared > 1                                       ? "merged with a box"
                          : r.area() > 2 * s.bbox.area()                   ? "merged with background"
                          : bc.good_share < 90                             ? "disparity wrong on > 10 % of it"
                          : (bc.width_err > 3 || bc.dist_err > 1.5)        ? "disparity off at its extremes"
                          : (dw > 3 || dz > 1.5)                           ? "segmentation/rule"
                                                                           : "ok";
      std::fprintf(stderr, "  cause %s: %s (disparity within 1 px %.0f %%, width from our disparity on its pixels within 1 px %.1f %%, distance %.2f %%; ours %.1f / %.2f %%)\n",
                   s.name.c_str(), cause, bc.good_share, bc.width_err, bc.dist_err, dw, dz);
    }
  }
  if (counted > 0) t.add("obstacles", "boxes found", "%", 100, false, "draw", 100.0 * found / counted);
  t.add("obstacles", "fragments", "per draw", 0, true, "draw", double(fragments));
  // A positive obstacle that is no box: nearer than the nearest back-wall point, overlapping no box.
  double wall_z = 1e18;
  for (const auto& o : truth["objects"])
    if (o["kind"] == "wall") wall_z = std::min(wall_z, o["distance_mm"].get<double>());
  int false_obstacles = 0;
  for (const json* o : positives) {
    if (used.count(o) || (*o)["distance_mm"].get<double>() > 0.9 * wall_z) continue;
    bool on_box = false;
    for (const auto& s : seen) on_box |= s.pixels > 0 && (rect_of((*o)["bbox"]) & s.bbox).area() > 0;
    false_obstacles += !on_box;
    if (c.verbose && !on_box) {
      const auto fc = false_cause(rect_of((*o)["bbox"]), labels, ours, gt, wall_z, rig);
      std::fprintf(stderr, "  false cause %s: bbox %s Z %.0f: floor %.0f %%, wall %.0f %%, other %.0f %%, disparity within 1 px %.0f %%\n",
                   fc.cause.c_str(), (*o)["bbox"].dump().c_str(), (*o)["distance_mm"].get<double>(), fc.floor, fc.wall, fc.other, fc.good);
    }
  }
  t.add("obstacles", "false obstacles", "per draw", 0, true, "draw", double(false_obstacles));

  // binocle-avoid decide against the truth: a box in the robot's path (|lateral| < 350/2 + 50 mm,
  // the decide defaults) nearer than `near` (400 mm) must give stop; nearer than `far` (1200 mm)
  // must not give forward. A stop with no box in the path within `far` is a false stop.
  const auto decisions = read_records(d->dir / "decide.jsonl");
  if (decisions.empty()) return t.add("avoid decide", "unsafe decisions", "%", 0, true, "draw", std::nullopt);
  const std::string action = decisions[0].value("action", "");
  double path_range = 1e18;
  for (const auto& s : seen) {
    if (s.pixels < 50) continue;
    if (s.hi > -225 && s.lo < 225) path_range = std::min(path_range, s.near_z);
  }
  const bool unsafe = (path_range < 400 && action != "stop") || (path_range < 1200 && action == "forward");
  t.add("avoid decide", "unsafe decisions", "%", 0, true, "draw", unsafe ? 100.0 : 0.0);
  t.add("avoid decide", "false stops", "%", 5, true, "draw", (path_range >= 1200 && action == "stop") ? 100.0 : 0.0);
}

void stage_hole(const Context& c, Table& t, int k) {
  const auto d = render(c, "hole", k);
  if (!d) return t.add("hole", "rendered", "", kInfo, false, "draw", std::nullopt);
  const fs::path m = d->dir / "measure.jsonl";
  const std::string D = shell_quote(d->dir.string());
  sh(c, "binocle-rectify --rig " + D + "/rig.yaml " + D + " -o " + D + "/rect | binocle-disparity - -o " + D +
            "/disp --max-disp " + std::to_string(max_disp_for(*d)) + " | binocle-measure - > " + shell_quote(m.string()),
     d->log);
  const auto recs = read_records(m);
  const json truth = read_json(d->dir / "truth" / "000000.json");
  double near_edge = 0;
  for (const auto& o : truth["objects"])
    if (o["kind"] == "hole") near_edge = o["near_edge_mm"];
  if (recs.empty()) return t.add("hole", "near edge error", "mm", 50, true, "draw", std::nullopt);
  score_sim_disparity(c, t, "disparity (hole)", recs[0], *d, max_disp_for(*d));
  std::optional<double> err;
  for (const auto& o : recs[0]["obstacles"])
    if (o["kind"] == "negative") {
      const double e = std::abs(o["distance_mm"].get<double>() - near_edge);
      if (!err || e < *err) err = e;
    }
  t.add("hole", "near edge error", "mm", 50, true, "draw", err);
  t.add("hole", "found", "%", 100, false, "draw", err ? 100.0 : 0.0);
}

// Stereo stripes against the truth stripe points of the left camera: each 3D point (rectified
// frame) is taken to the raw left image and matched to the nearest truth point; an outlier is more
// than 1 px from it or more than 1 px off its disparity; recall is the share of truth points seen in both cameras with an inlier within
// 1 px; the 3D error is scaled to 0.5 m by (500 / Z)^2.
// Distance from X to the truth curve near its sample j: the truth is sampled once per pixel
// column (or row), so the nearest sample alone lies up to half a sample (0.7 px on a diagonal)
// along the stripe from a perfect point; the segments to j's neighbours in the same stripe
// (consecutive samples, closer than 1 % of the depth) are the curve there.
double curve_distance(const std::vector<cv::Point3d>& tX, size_t j, const cv::Point3d& X) {
  double best = cv::norm(X - tX[j]);
  for (const size_t k : {j - 1, j + 1}) {
    if (k >= tX.size()) continue;  // j - 1 wraps for j == 0
    const cv::Point3d ab = tX[k] - tX[j];
    const double L2 = ab.dot(ab);
    if (L2 <= 0 || L2 > std::pow(0.01 * tX[j].z, 2)) continue;
    const double a = std::clamp((X - tX[j]).dot(ab) / L2, 0.0, 1.0);
    best = std::min(best, cv::norm(X - (tX[j] + a * ab)));
  }
  return best;
}

void stage_walls(const Context& c, Table& t, int k) {
  const auto d = render(c, "walls_lasers", k);
  if (!d) return t.add("stripes", "rendered", "", kInfo, false, "draw", std::nullopt);
  const fs::path out = d->dir / "stripes.jsonl";
  const std::string D = shell_quote(d->dir.string());
  sh(c, "binocle-stripes " + D + " -o " + shell_quote(out.string()), d->log);
  const auto recs = read_records(out);
  const json truth = read_json(d->dir / "truth" / "000000.json");
  const auto sim = synth::Simulator::from_file(d->dir / "scene_drawn.yaml");
  const Rig& rig = sim.rig();
  std::vector<cv::Point2d> tl;
  std::vector<cv::Point3d> tX;
  std::set<std::pair<int, int>> right_seen;  // truth points (laser, rounded u) the right camera sees
  for (const auto& s : truth["stripes"]) {
    for (const auto& p : s["points"]) {
      if (s["camera"] == "left") {
        tl.emplace_back(p[0].get<double>(), p[1].get<double>());
        tX.emplace_back(p[2].get<double>(), p[3].get<double>(), p[4].get<double>());
      }
    }
  }
  // a left truth point counts as visible to both when a right truth point lies on the same 3D spot
  std::vector<cv::Point3d> rX;
  for (const auto& s : truth["stripes"])
    if (s["camera"] == "right")
      for (const auto& p : s["points"]) rX.emplace_back(p[2].get<double>(), p[3].get<double>(), p[4].get<double>());
  std::vector<bool> both(tl.size(), false);
  {
    cv::Mat rmat(int(rX.size()), 3, CV_32F);
    for (size_t i = 0; i < rX.size(); ++i) {
      rmat.at<float>(int(i), 0) = float(rX[i].x), rmat.at<float>(int(i), 1) = float(rX[i].y),
                          rmat.at<float>(int(i), 2) = float(rX[i].z);
    }
    if (!rX.empty()) {
      cv::flann::Index idx(rmat, cv::flann::KDTreeIndexParams(1));
      for (size_t i = 0; i < tX.size(); ++i) {
        std::vector<float> q{float(tX[i].x), float(tX[i].y), float(tX[i].z)}, dist(1);
        std::vector<int> ind(1);
        idx.knnSearch(q, ind, dist, 1);
        both[i] = std::sqrt(dist[0]) < 0.004 * tX[i].z + 1.0;  // within ~3 px of the truth sampling
      }
    }
  }
  const int visible = int(std::count(both.begin(), both.end(), true));
  t.add("stripes", "draws with a line both cameras see", "%", kInfo, false, "draw", visible >= 50 ? 100.0 : 0.0);
  if (visible < 50) return;
  if (recs.empty()) return t.add("stripes", "stereo recall", "%", 98, false, "draw", std::nullopt);
  const cv::Matx33d R1 = matx<3, 3>(rig.R1);
  const cv::Matx34d P1 = matx<3, 4>(rig.P1), P2 = matx<3, 4>(rig.P2);
  auto disparity_of = [&](const cv::Point3d& Xr) {  // rectified frame
    const cv::Vec3d a = P1 * cv::Vec4d(Xr.x, Xr.y, Xr.z, 1), b = P2 * cv::Vec4d(Xr.x, Xr.y, Xr.z, 1);
    return a[0] / a[2] - b[0] / b[2];
  };
  std::vector<cv::Point3d> cam;
  for (const auto& p : recs[0]["points3d"]) cam.push_back(R1.t() * cv::Point3d(p[0].get<double>(), p[1].get<double>(), p[2].get<double>()));
  const auto proj = cam.empty() ? std::vector<cv::Point2d>{} : sim.project(0, cam);
  cv::Mat tmat(int(tl.size()), 2, CV_32F);
  for (size_t i = 0; i < tl.size(); ++i) tmat.at<float>(int(i), 0) = float(tl[i].x), tmat.at<float>(int(i), 1) = float(tl[i].y);
  std::vector<bool> recovered(tl.size(), false);
  int outliers = 0;
  double acc = 0;
  int inl = 0;
  if (!tl.empty() && !proj.empty()) {
    cv::flann::Index idx(tmat, cv::flann::KDTreeIndexParams(1));
    for (size_t i = 0; i < proj.size(); ++i) {
      std::vector<float> q{float(proj[i].x), float(proj[i].y)}, dist(1);
      std::vector<int> ind(1);
      idx.knnSearch(q, ind, dist, 1);
      const size_t j = size_t(ind[0]);
      if (std::sqrt(dist[0]) > 1.0 || std::abs(disparity_of(R1 * cam[i]) - disparity_of(R1 * tX[j])) > 1.0) {
        ++outliers;
        continue;
      }
      recovered[j] = true;
      const double s = 500.0 / tX[j].z;
      acc += std::pow(curve_distance(tX, j, cam[i]) * s * s, 2);
      ++inl;
    }
  }
  int rec_n = 0;
  for (size_t i = 0; i < tl.size(); ++i) rec_n += both[i] && recovered[i];
  if (c.verbose)
    std::fprintf(stderr, "stripes draw %d: recall %.1f %% (%d of %d), outliers %.2f %% (%d of %zu), 3D RMS %.3f mm\n", k,
                 100.0 * rec_n / visible, rec_n, visible, proj.empty() ? 0.0 : 100.0 * outliers / double(proj.size()),
                 outliers, proj.size(), inl ? std::sqrt(acc / inl) : 0.0);
  t.add("stripes", "stereo recall", "%", 98, false, "draw", 100.0 * rec_n / visible);
  t.add("stripes", "stereo outliers (> 1 px)", "%", 0.5, true, "draw", proj.empty() ? 0.0 : 100.0 * outliers / double(proj.size()));
  t.add("stripes", "3D RMS at 0.5 m", "mm", 0.3, true, "draw", inl ? std::optional<double>(std::sqrt(acc / inl)) : std::nullopt);
}

// Door, jambs and step from the lasers: binocle-rectify | binocle-stripes - | binocle-measure -,
// frame by frame; the door counts as found when a frame reports one, its state from the frames
// that report one (majority), gap, jamb and step errors as medians over the frames that measured them.
void stage_door(const Context& c, Table& t, int k) {
  const auto d = render(c, "corridor_door", k);
  if (!d) return t.add("door", "rendered", "", kInfo, false, "draw", std::nullopt);
  const fs::path m = d->dir / "laser.jsonl";
  const std::string D = shell_quote(d->dir.string());
  sh(c, "binocle-rectify --rig " + D + "/rig.yaml " + D + " -o " + D + "/rect | binocle-stripes - | binocle-measure - > " +
            shell_quote(m.string()),
     d->log);
  const auto recs = read_records(m);
  const json truth = read_json(d->dir / "truth" / "000000.json");
  json door;
  for (const auto& o : truth["objects"])
    if (o["kind"] == "door") door = o;
  std::vector<double> gap, jamb, step;
  // Per frame value with a sigma: 100 when the truth lies within 2 sigma of it, else 0.
  std::vector<double> gap_cov, jamb_cov, step_cov;
  auto within = [](double err, const json& sigma) {
    return sigma.is_number() && std::abs(err) <= 2 * sigma.get<double>() ? 100.0 : 0.0;
  };
  int with_door = 0, open_votes = 0;
  for (const auto& r : recs) {
    if (r.contains("step") && r["step"].is_object() && r["step"]["height_mm"].is_number()) {
      const double e = r["step"]["height_mm"].get<double>() - door["step_height_mm"].get<double>();
      step.push_back(std::abs(e));
      if (door["step_height_mm"].get<double>() > 0) step_cov.push_back(within(e, r["step"].value("height_sigma_mm", json())));
    }
    if (!r.contains("door") || r["door"].is_null()) {
      if (c.verbose) std::fprintf(stderr, "door draw %d frame %s: no door: %s\n", k, r.value("frame", "?").c_str(), r.value("door_reason", "?").c_str());
      continue;
    }
    const json& dr = r["door"];
    ++with_door;
    open_votes += dr.value("open", false) ? 1 : 0;
    if (dr.contains("gap_mm") && dr["gap_mm"].is_number()) {
      const double e = dr["gap_mm"].get<double>() - door["gap_mm"].get<double>();
      gap.push_back(std::abs(e));
      gap_cov.push_back(within(e, dr.value("gap_sigma_mm", json())));
    }
    if (dr.contains("jamb_thickness_mm"))
      for (int s = 0; s < 2; ++s)
        if (dr["jamb_thickness_mm"][s].is_number()) {
          const double e = dr["jamb_thickness_mm"][s].get<double>() - door["jamb_thickness_mm"][s].get<double>();
          jamb.push_back(std::abs(e));
          if (dr.contains("jamb_thickness_sigma_mm")) jamb_cov.push_back(within(e, dr["jamb_thickness_sigma_mm"][s]));
        }
  }
  // Coverage per draw: the share of its measured values whose truth lies within 2 sigma.
  auto share = [](const std::vector<double>& v) {
    return v.empty() ? std::nullopt : std::optional<double>(std::accumulate(v.begin(), v.end(), 0.0) / double(v.size()));
  };
  if (!gap_cov.empty()) t.add("door", "gap truth within 2 sigma", "%", 90, false, "draw", share(gap_cov));
  if (!jamb_cov.empty()) t.add("door", "jamb thickness truth within 2 sigma", "%", 90, false, "draw", share(jamb_cov));
  if (!step_cov.empty()) t.add("door", "step height truth within 2 sigma", "%", 90, false, "draw", share(step_cov));
  const bool truth_open = door.value("open", true);
  t.add("door", "found", "%", 95, false, "draw", with_door > 0 ? 100.0 : 0.0);
  if (with_door > 0) t.add("door", "state right", "%", 95, false, "draw", ((2 * open_votes > with_door) == truth_open) ? 100.0 : 0.0);
  t.add("door", "gap error", "mm", 10, true, "draw", gap.empty() ? std::nullopt : std::optional<double>(quantile(gap, 0.5)));
  t.add("door", "jamb thickness error", "mm", 0.5, true, "draw", jamb.empty() ? std::nullopt : std::optional<double>(quantile(jamb, 0.5)));
  if (door["step_height_mm"].get<double>() > 0)
    t.add("door", "step height error", "mm", 1, true, "draw", step.empty() ? std::nullopt : std::optional<double>(quantile(step, 0.5)));
}

// Seed 004's scanner: binocle-stripes (mono, the rig's planes) | binocle-measure --points; each bar
// the lasers cross is matched to the reported obstacle nearest in bearing; width and distance errors.
void stage_mono(const Context& c, Table& t, int k) {
  const auto d = render(c, "mono_tunnel", k, 1);
  if (!d) return t.add("mono scanner", "rendered", "", kInfo, false, "draw", std::nullopt);
  const fs::path m = d->dir / "scan.jsonl";
  const std::string D = shell_quote(d->dir.string());
  sh(c, "binocle-stripes " + D + " -o " + D + "/stripes.jsonl && binocle-measure --points " + D +
            "/stripes.jsonl --rig " + D + "/rig.yaml -o " + shell_quote(m.string()),
     d->log);
  const json truth = read_json(d->dir / "truth" / "000000.json");
  json out;
  try {
    out = read_json(m);
  } catch (const std::exception&) {
    const auto recs = read_records(m);
    if (!recs.empty()) out = recs[0];
  }
  // bars on a stripe: the truth stripe points that fall inside a bar's extents
  for (const auto& o : truth["objects"]) {
    if (o["kind"] != "box") continue;
    const cv::Vec3d c0 = vec3(o["center_mm"]);
    const double w = o["width_mm"];
    int hits = 0;
    for (const auto& s : truth["stripes"])
      for (const auto& p : s["points"]) {
        const cv::Vec3d X(p[2].get<double>(), p[3].get<double>(), p[4].get<double>());
        hits += std::abs(X[0] - c0[0]) <= w / 2 + 0.5 && std::abs(X[2] - c0[2]) <= o["depth_mm"].get<double>() / 2 + 0.5 &&
                std::abs(X[1] - c0[1]) <= o["height_mm"].get<double>() / 2 + 0.5;
      }
    if (hits < 3) continue;
    std::optional<double> werr, zerr;
    if (out.is_object() && out.contains("obstacles")) {
      double best = 1e18;
      for (const auto& ob : out["obstacles"]) {
        if (!ob.contains("centroid_mm")) continue;
        const cv::Vec3d q = vec3(ob["centroid_mm"]);
        const double dd = std::hypot(q[0] - c0[0], q[2] - c0[2]);
        if (dd < best && dd < std::max(30.0, w)) {
          best = dd;
          if (ob.contains("width_mm") && ob["width_mm"].is_number()) werr = std::abs(ob["width_mm"].get<double>() - w);
          if (ob.contains("distance_mm") && ob["distance_mm"].is_number())
            zerr = std::abs(ob["distance_mm"].get<double>() - o["distance_mm"].get<double>());
        }
      }
    }
    t.add("mono scanner", "obstacle found", "%", 100, false, "bar", werr || zerr ? 100.0 : 0.0);
    t.add("mono scanner", "width error", "mm", 0.3, true, "bar", werr);
    t.add("mono scanner", "distance error", "mm", 0.3, true, "bar", zerr);
  }
}

// binocle-track --auto on 30 frames: the target nearest the truth mover in the last frame; speed
// error (% of the true speed) and direction error (deg, in the X-Z plane).
void stage_track(const Context& c, Table& t, int k) {
  const auto d = render(c, "moving", k);
  if (!d) return t.add("track", "rendered", "", kInfo, false, "draw", std::nullopt);
  const fs::path m = d->dir / "tracks.jsonl";
  const std::string D = shell_quote(d->dir.string());
  sh(c, "binocle-track " + D + " --auto -o " + shell_quote(m.string()), d->log);
  const auto recs = read_records(m);
  const auto frames = read_records(d->dir / "frames.jsonl");
  if (recs.empty() || frames.empty()) return t.add("track", "speed error", "%", 10, true, "draw", std::nullopt);
  const json truth = read_json(resolve(d->dir, frames.back()["truth"].get<std::string>()));
  const json& mv = truth["moving"][0];
  const cv::Vec3d p = vec3(mv["position_mm"]), v = vec3(mv["velocity_mm_s"]);
  std::optional<cv::Vec3d> best_v;
  double best = 1e18;
  for (const auto& tg : recs.back()["targets"]) {
    if (!tg["position_mm"].is_array() || !tg["velocity_mm_s"].is_array()) continue;
    const double dd = cv::norm(vec3(tg["position_mm"]) - p);
    if (dd < best && dd < 500) best = dd, best_v = vec3(tg["velocity_mm_s"]);
  }
  t.add("track", "target found", "%", 100, false, "draw", best_v ? 100.0 : 0.0);
  if (!best_v) return t.add("track", "speed error", "%", 10, true, "draw", std::nullopt);
  const double s_true = std::hypot(v[0], v[2]), s_est = std::hypot((*best_v)[0], (*best_v)[2]);
  t.add("track", "speed error", "%", 10, true, "draw", 100 * std::abs(s_est - s_true) / s_true);
  double da = std::abs(std::atan2((*best_v)[0], (*best_v)[2]) - std::atan2(v[0], v[2])) * 180 / CV_PI;
  if (da > 180) da = 360 - da;
  t.add("track", "direction error", "deg", 10, true, "draw", da);
}

// binocle-heading per frame against the camera's yaw off the corridor axis (world +Z).
void stage_heading(const Context& c, Table& t, int k) {
  const auto d = render(c, "corridor_heading", k);
  if (!d) return t.add("heading", "rendered", "", kInfo, false, "draw", std::nullopt);
  const fs::path m = d->dir / "heading.jsonl";
  const std::string D = shell_quote(d->dir.string());
  sh(c, "binocle-heading " + D + " --rig " + D + "/rig.yaml > " + shell_quote(m.string()), d->log);
  const auto recs = read_records(m);
  std::map<std::string, double> truth;
  for (const auto& f : read_records(d->dir / "frames.jsonl")) {
    const json& M = f["rig_pose_world"];
    truth[f["frame"]] = std::atan2(-M[0][2].get<double>(), M[2][2].get<double>()) * 180 / CV_PI;
  }
  for (const auto& r : recs) {
    const json& h = r["heading"];
    const bool found = h.value("found", false);
    t.add("heading", "found", "%", 95, false, "frame", found ? 100.0 : 0.0);
    if (found && truth.count(r["frame"]))
      t.add("heading", "heading error", "deg", 1, true, "frame", std::abs(h["heading_deg"].get<double>() - truth[r["frame"]]));
  }
}

// ---------------------------------------------------------------- real data
// Every pair of realdata/stereo through binocle-disparity: ours (default, and its own `--fill`)
// beside OpenCV SGBM (`--method sgbm`, the tuned settings; filled with the KITTI devkit's row fill)
// and SGBM with ximgproc's WLS filter,
// scored with disparity_eval: bad-2 on all
// known pixels (a missing answer counts as bad: what a robot gets), on the pixels visible in the
// right view, on the answered pixels only, and the per-pair ratios to SGBM.
void stage_realdata_stereo(const Context& c, Table& t) {
  const fs::path root = c.realdata / "stereo";
  if (!fs::is_directory(root)) return;
  std::vector<fs::path> dirs;
  for (const auto& e : fs::directory_iterator(root))
    if (e.is_directory() && fs::exists(e.path() / "left.png")) dirs.push_back(e.path());
  std::sort(dirs.begin(), dirs.end());
  for (const fs::path& dir : dirs) {
    const GroundTruthPair gt = read_ground_truth_pair(dir);
    const cv::Mat noc = visible_in_right(gt.truth);
    const fs::path out = c.work / "realdata" / gt.name;
    fs::create_directories(out);
    std::map<std::string, StereoScores> all, visible;
    for (const std::string method : {"census-sgm", "sgbm"}) {
      const fs::path pfm = out / (method + ".pfm"), filled = out / (method + "_filled.pfm");
      const std::string fill = method == "census-sgm" ? " --fill " + shell_quote(filled.string()) : "";
      if (!sh(c, "binocle-disparity " + shell_quote((dir / "left.png").string()) + " " +
                     shell_quote((dir / "right.png").string()) + " --method " + method + " --max-disp " +
                     std::to_string(gt.max_disp) + " -o " + shell_quote(pfm.string()) + fill + " >/dev/null",
              out / "log"))
        continue;
      all[method] = binocle::score_disparity(read_pfm(pfm), gt.truth);
      if (method == "sgbm") all["sgbm_filled"] = binocle::score_disparity(fill_invalid_rowwise(read_pfm(pfm)), gt.truth);
      visible[method] = binocle::score_disparity(read_pfm(pfm), gt.truth, noc);
      if (!fill.empty()) all["filled"] = binocle::score_disparity(read_pfm(filled), gt.truth);
    }
    {  // the second peer, in process: SGBM with ximgproc's WLS filter (OpenCV's sample settings)
      DisparityOptions o;
      o.max_disp = gt.max_disp;
      all["sgbm_wls"] = binocle::score_disparity(sgbm_wls_disparity(gt.left, gt.right, o), gt.truth);
    }
    if (!all.count("census-sgm") || !all.count("sgbm")) {
      t.add("real stereo", "bad-2 ours / SGBM", "x", 1.0, true, "pair", std::nullopt);
      continue;
    }
    const double sg = all["sgbm"].bad_all[1], sg_noc = visible["sgbm"].bad_all[1], sg_valid = all["sgbm"].bad_valid[1];
    t.add("real stereo", "bad-2 all pixels, ours", "%", kInfo, true, "pair", 100 * all["census-sgm"].bad_all[1]);
    t.add("real stereo", "bad-2 all pixels, OpenCV SGBM", "%", kInfo, true, "pair", 100 * sg);
    t.add("real stereo", "bad-2 all pixels, SGBM + WLS filter", "%", kInfo, true, "pair", 100 * all["sgbm_wls"].bad_all[1]);
    t.add("real stereo", "bad-2 ours / SGBM (unfilled, missing = bad)", "x", kInfo, true, "pair",
          all["census-sgm"].bad_all[1] / sg);
    if (all.count("filled"))
      t.add("real stereo", "filled bad-2 ours (own fill) / SGBM (devkit row fill)", "x", 0.8, true, "pair",
            all["filled"].bad_all[1] / all["sgbm_filled"].bad_all[1]);
    t.add("real stereo", "non-occluded bad-2 ours / SGBM", "x", 0.9, true, "pair", visible["census-sgm"].bad_all[1] / sg_noc);
    t.add("real stereo", "valid-only bad-2 ours / SGBM", "x", 0.6, true, "pair", all["census-sgm"].bad_valid[1] / sg_valid);
    t.add("real stereo", "density ours", "%", kInfo, false, "pair", 100 * all["census-sgm"].density);
    std::fprintf(stderr, "realdata %-24s bad-2 ours %6.2f %% (filled %6.2f %%), sgbm %6.2f %%\n", gt.name.c_str(),
                 100 * all["census-sgm"].bad_all[1], all.count("filled") ? 100 * all["filled"].bad_all[1] : NAN, 100 * sg);
  }
}

// realdata/laser/redline_floor: one camera and one red laser plane fixed to each other over a carpet
// floor with wooden blocks, the platform advancing 20 mm a frame. Through `binocle-stripes -` with
// the source's calibration and the defaults. The floor line must be the same in every frame: per
// image column (of the undistorted pinhole projection) the median depth over all frames is the
// floor (a block covers a column in fewer than half of the frames); per frame, the floor columns
// (within 20 mm of it) give the median |Z - floor| (mm), and the columns the line was found in.
void stage_realdata_laser(const Context& c, Table& t) {
  const fs::path dir = c.realdata / "laser" / "redline_floor" / "images";
  if (!fs::is_directory(dir)) return;
  const fs::path out = c.work / "realdata" / "redline_floor";
  fs::create_directories(out);
  const Rig rig = binocle::testing::redline_floor_rig();
  save_rig(out / "rig.yaml", rig, "realdata/laser/redline_floor/README.txt");
  std::string records;
  std::vector<fs::path> images;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".jpg") images.push_back(e.path());
  std::sort(images.begin(), images.end());
  for (const auto& p : images)
    records += json{{"frame", p.stem().string()}, {"left", p.string()}, {"rig", (out / "rig.yaml").string()}}.dump() + "\n";
  write_text_atomically(out / "in.jsonl", records);
  if (!sh(c, "binocle-stripes - < " + shell_quote((out / "in.jsonl").string()) + " > " + shell_quote((out / "stripes.jsonl").string()),
          out / "log"))
    return t.add("real laser", "floor line depth spread", "mm", 3, true, "frame", std::nullopt);
  const cv::Matx33d K = rig.left.K;
  std::vector<std::map<int, double>> per_frame;  // column -> median Z of the frame's points there
  for (const auto& r : read_records(out / "stripes.jsonl")) {
    std::map<int, std::vector<double>> cols;
    for (const auto& p : r["points3d"]) {
      const double X = p[0], Z = p[2];
      if (!(Z > 0)) continue;
      cols[int(std::lround(K(0, 0) * X / Z + K(0, 2)))].push_back(Z);
    }
    std::map<int, double> z;
    for (auto& [u, v] : cols) z[u] = quantile(v, 0.5);
    per_frame.push_back(std::move(z));
  }
  std::map<int, std::vector<double>> by_col;
  for (const auto& f : per_frame)
    for (const auto& [u, z] : f) by_col[u].push_back(z);
  std::map<int, double> floor;
  for (auto& [u, v] : by_col)
    if (v.size() * 2 > per_frame.size()) floor[u] = quantile(v, 0.5);
  for (const auto& f : per_frame) {
    std::vector<double> dev;
    int found = 0;
    for (const auto& [u, zf] : floor) {
      const auto it = f.find(u);
      if (it == f.end()) continue;
      ++found;
      if (std::abs(it->second - zf) < 20) dev.push_back(std::abs(it->second - zf));
    }
    t.add("real laser", "floor columns found", "%", kInfo, false, "frame", floor.empty() ? 0.0 : 100.0 * found / double(floor.size()));
    t.add("real laser", "floor line depth off its median over frames", "mm", 3, true, "frame",
          dev.empty() ? std::nullopt : std::optional<double>(quantile(dev, 0.5)));
  }
}

// ---------------------------------------------------------------- report
std::string fmt(double v) {
  if (!std::isfinite(v)) return "-";
  char b[32];
  std::snprintf(b, sizeof b, std::abs(v) >= 100 ? "%.0f" : std::abs(v) >= 10 ? "%.1f" : "%.2f", v);
  return b;
}

json report(const Table& t, std::ostream& os) {
  json out = json::array();
  os << "| stage | figure | per | n | missing | median | p95 | worst | target | pass |\n";
  os << "|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& f : t.figures()) {
    const double med = quantile(f.values, 0.5);
    const double p95 = quantile(f.values, f.le ? 0.95 : 0.05);
    double worst = std::numeric_limits<double>::quiet_NaN();
    if (!f.values.empty()) worst = f.le ? *std::max_element(f.values.begin(), f.values.end()) : *std::min_element(f.values.begin(), f.values.end());
    const bool informational = std::isnan(f.target);
    const bool pass = !f.values.empty() && f.missing == 0 && (f.le ? p95 <= f.target : p95 >= f.target);
    const std::string target = informational ? "-" : std::string(f.le ? "≤ " : "≥ ") + fmt(f.target) + (f.unit.empty() ? "" : " " + f.unit);
    os << "| " << f.stage << " | " << f.name << (f.unit.empty() ? "" : " (" + f.unit + ")") << " | " << f.per << " | "
       << f.values.size() << " | " << f.missing << " | " << fmt(med) << " | " << fmt(p95) << " | " << fmt(worst) << " | "
       << target << " | " << (informational ? "-" : pass ? "pass" : "FAIL") << " |\n";
    out.push_back({{"stage", f.stage}, {"figure", f.name}, {"unit", f.unit}, {"per", f.per}, {"n", f.values.size()},
                   {"missing", f.missing}, {"median", med}, {"p95", p95}, {"worst", worst}, {"target", informational ? json(nullptr) : json(f.target)},
                   {"direction", f.le ? "<=" : ">="}, {"pass", informational ? json(nullptr) : json(pass)}, {"values", f.values}});
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Robustness benchmark: every stage on drawn scenes and on real images, one table (docs/robustness.md)",
               "bench_robustness"};
  int draws = 20, first = 0;
  bool quick = false, keep = false, no_real = false;
  std::string only, json_out, work;
  Context c;
  c.bin = binocle::testing::bin_dir();
  c.families = binocle::testing::source_dir() / "data" / "families";
  c.realdata = binocle::testing::source_dir() / ".." / "shared" / "realdata";
  std::string bin = c.bin.string(), realdata = c.realdata.string();
  app.add_option("--draws", draws, "Draws per family")->check(CLI::PositiveNumber);
  app.add_option("--first", first, "First draw index (the draws are first .. first + draws - 1)")->check(CLI::NonNegativeNumber);
  app.add_flag("--quick", quick, "3 draws per family");
  app.add_option("--stages", only, "Comma-separated stages: boxes,hole,stripes,door,mono,track,heading,real (default all)");
  app.add_option("--json", json_out, "Write the table as JSON here");
  app.add_option("--work", work, "Work directory for the rendered draws (default: a temporary one)");
  app.add_flag("--keep", keep, "Keep the work directory");
  app.add_option("--bin", bin, "Directory of the binocle-* tools");
  app.add_option("--realdata", realdata, "Real data directory (../shared/realdata)");
  app.add_flag("--no-realdata", no_real, "Skip the real-data part");
  app.add_option("--supersample", c.supersample, "Render with K x K samples per pixel (0 = the family's own)")
      ->check(CLI::Range(0, 16));
  app.add_flag("-v,--verbose", c.verbose, "Print each pipeline");
  CLI11_PARSE(app, argc, argv);
  if (quick) draws = 3;
  c.bin = bin;
  c.realdata = realdata;
  const bool temp_work = work.empty();
  c.work = temp_work ? fs::temp_directory_path() / ("binocle-robustness-" + std::to_string(::getpid())) : fs::path(work);
  fs::create_directories(c.work);
  auto wanted = [&](const std::string& s) { return only.empty() || ("," + only + ",").find("," + s + ",") != std::string::npos; };

  Table table;
  const std::vector<std::pair<std::string, void (*)(const Context&, Table&, int)>> stages = {
      {"boxes", stage_boxes}, {"hole", stage_hole}, {"stripes", stage_walls}, {"door", stage_door},
      {"mono", stage_mono},   {"track", stage_track}, {"heading", stage_heading}};
  const auto t0 = std::chrono::steady_clock::now();
  std::map<std::string, double> stage_seconds;
  for (const auto& [name, fn] : stages) {
    if (!wanted(name)) continue;
    const auto s0 = std::chrono::steady_clock::now();
    for (int k = first; k < first + draws; ++k) {
      std::fprintf(stderr, "\r%-8s draw %d/%d", name.c_str(), k - first + 1, draws);
      try {
        fn(c, table, k);
      } catch (const std::exception& e) {
        std::fprintf(stderr, "\n%s draw %d: %s\n", name.c_str(), k, e.what());
      }
    }
    stage_seconds[name] = std::chrono::duration<double>(std::chrono::steady_clock::now() - s0).count();
    std::fprintf(stderr, " (%.0f s)\n", stage_seconds[name]);
  }
  if (!no_real && wanted("real")) {
    if (fs::is_directory(c.realdata)) {
      stage_realdata_stereo(c, table);
      stage_realdata_laser(c, table);
    }
    else std::fprintf(stderr, "no real data at %s: the real-data part is skipped\n", c.realdata.string().c_str());
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::cout << "Robustness: " << draws << " draw(s) per family from index " << first << ", " << fmt(secs) << " s\n\n";
  const json j = report(table, std::cout);
  if (!json_out.empty())
    write_json(json_out, {{"format", "binocle.robustness/1"}, {"draws", draws}, {"first", first}, {"seconds", secs}, {"stage_seconds", stage_seconds}, {"figures", j}});
  if (temp_work && !keep) fs::remove_all(c.work);
  return 0;
}
