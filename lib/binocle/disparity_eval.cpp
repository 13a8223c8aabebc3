#include "binocle/disparity_eval.hpp"

#include <cmath>
#include <limits>
#include <map>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/error.hpp"
#include "binocle/io.hpp"

namespace binocle {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

bool known(float g) { return std::isfinite(g) && g > 0; }

}  // namespace

int search_range(const std::string& name, const cv::Mat& truth) {
  static const std::map<std::string, int> readme = {{"kitti2015_000000_10", 128}, {"kitti2012_000001_10", 160},
                                                    {"eth3d_playground", 64},     {"mb2005_Art", 256},
                                                    {"mb2006_Baby", 64}};
  if (auto it = readme.find(name); it != readme.end()) return it->second;
  int r = 128;
  if (name.rfind("eth3d", 0) == 0 || name.rfind("mb2006", 0) == 0) r = 64;
  if (name.rfind("mb2005", 0) == 0) r = 256;
  double largest = 0;
  for (int y = 0; y < truth.rows; ++y)
    for (int x = 0; x < truth.cols; ++x)
      if (const float g = truth.at<float>(y, x); known(g)) largest = std::max(largest, double(g));
  while (r <= largest) r += 16;
  return r;
}

GroundTruthPair read_ground_truth_pair(const fs::path& dir, int max_disp) {
  GroundTruthPair p;
  p.name = dir.filename().string();
  p.left = read_image(dir / "left.png", cv::IMREAD_UNCHANGED);
  p.right = read_image(dir / "right.png", cv::IMREAD_UNCHANGED);
  if (p.left.size() != p.right.size())
    throw_bad_input((dir / "right.png").string(), "differs in size from left.png");
  if (fs::exists(dir / "gt.pfm")) {
    p.truth = read_pfm(dir / "gt.pfm");
    if (p.truth.channels() != 1) throw_bad_input((dir / "gt.pfm").string(), "ground truth must have one channel");
  } else {
    const fs::path gt = dir / "gt.png";
    const cv::Mat raw = read_image(gt, cv::IMREAD_UNCHANGED);
    if (raw.channels() != 1) throw_bad_input(gt.string(), "ground truth must have one channel");
    if (raw.depth() == CV_16U) raw.convertTo(p.truth, CV_32F, 1.0 / 256);       // KITTI
    else if (raw.depth() == CV_8U) raw.convertTo(p.truth, CV_32F);              // Middlebury
    else throw_bad_input(gt.string(), "ground truth PNG must be 8 or 16 bit");
    p.truth.setTo(kInf, raw == 0);
  }
  if (p.truth.size() != p.left.size()) throw_bad_input(dir.string(), "ground truth differs in size from left.png");
  p.max_disp = max_disp > 0 ? max_disp : search_range(p.name, p.truth);
  return p;
}

cv::Mat visible_in_right(const cv::Mat& truth, double tolerance_px) {
  CV_Assert(truth.type() == CV_32FC1);
  cv::Mat visible(truth.size(), CV_8U, cv::Scalar(0));
  std::vector<float> nearest(truth.cols);
  for (int y = 0; y < truth.rows; ++y) {
    const float* g = truth.ptr<float>(y);
    std::fill(nearest.begin(), nearest.end(), -kInf);
    for (int x = 0; x < truth.cols; ++x) {
      if (!known(g[x])) continue;
      const float xr = float(x) - g[x];
      const int lo = int(std::floor(xr));
      for (int c = lo; c <= lo + 1; ++c)
        if (c >= 0 && c < truth.cols) nearest[c] = std::max(nearest[c], g[x]);
    }
    uint8_t* v = visible.ptr<uint8_t>(y);
    for (int x = 0; x < truth.cols; ++x) {
      if (!known(g[x])) continue;
      const float xr = float(x) - g[x];
      const int c = int(std::lround(xr));
      if (xr < 0 || c >= truth.cols) continue;
      v[x] = g[x] + tolerance_px >= nearest[c] ? 255 : 0;
    }
  }
  return visible;
}

json StereoScores::to_json() const {
  return json{{"bad1_all", bad_all[0]},     {"bad2_all", bad_all[1]},     {"bad4_all", bad_all[2]},
              {"bad1_valid", bad_valid[0]}, {"bad2_valid", bad_valid[1]}, {"bad4_valid", bad_valid[2]},
              {"d1_all", d1_all},           {"d1_valid", d1_valid},       {"density", density},
              {"count", count}};
}

StereoScores score_disparity(const cv::Mat& est, const cv::Mat& truth, const cv::Mat& mask) {
  CV_Assert(est.size() == truth.size() && est.type() == CV_32FC1 && truth.type() == CV_32FC1);
  CV_Assert(mask.empty() || (mask.size() == truth.size() && mask.type() == CV_8UC1));
  constexpr double thr[3] = {1, 2, 4};
  long long n = 0, answered = 0, d1 = 0;
  std::array<long long, 3> bad{};
  for (int y = 0; y < est.rows; ++y) {
    const float* e = est.ptr<float>(y);
    const float* g = truth.ptr<float>(y);
    const uint8_t* m = mask.empty() ? nullptr : mask.ptr<uint8_t>(y);
    for (int x = 0; x < est.cols; ++x) {
      if (!known(g[x]) || (m && !m[x])) continue;
      ++n;
      if (!std::isfinite(e[x])) continue;
      ++answered;
      const double err = std::abs(double(e[x]) - g[x]);
      for (int k = 0; k < 3; ++k) bad[k] += err > thr[k];
      d1 += err > 3 && err > 0.05 * g[x];
    }
  }
  StereoScores s;
  s.count = n;
  if (n == 0) return s;
  s.density = double(answered) / double(n);
  const long long missing = n - answered;
  for (int k = 0; k < 3; ++k) {
    s.bad_all[k] = double(bad[k] + missing) / double(n);
    s.bad_valid[k] = answered ? double(bad[k]) / double(answered) : 0;
  }
  s.d1_all = double(d1 + missing) / double(n);
  s.d1_valid = answered ? double(d1) / double(answered) : 0;
  return s;
}

std::string to_string(ErrorCause c) {
  switch (c) {
    case ErrorCause::other: return "other";
    case ErrorCause::occluded: return "occluded";
    case ErrorCause::depth_edge: return "depth_edge";
    case ErrorCause::textureless: return "textureless";
    case ErrorCause::large_disparity: return "large_disparity";
    case ErrorCause::unknown: break;
  }
  return "unknown";
}

cv::Mat error_causes(const cv::Mat& truth, const cv::Mat& left, int max_disp) {
  CV_Assert(truth.type() == CV_32FC1 && truth.size() == left.size());
  const cv::Mat grey = to_grey(left);
  cv::Mat g32, mean, mean2;
  grey.convertTo(g32, CV_32F);
  cv::boxFilter(g32, mean, CV_32F, {9, 7});
  cv::boxFilter(g32.mul(g32), mean2, CV_32F, {9, 7});
  // Depth steps between known 4-neighbours, widened by 3 px.
  cv::Mat step(truth.size(), CV_8U, cv::Scalar(0));
  for (int y = 0; y < truth.rows; ++y) {
    const float* g = truth.ptr<float>(y);
    const float* below = y + 1 < truth.rows ? truth.ptr<float>(y + 1) : nullptr;
    uint8_t* s = step.ptr<uint8_t>(y);
    for (int x = 0; x < truth.cols; ++x) {
      if (!known(g[x])) continue;
      if (x + 1 < truth.cols && known(g[x + 1]) && std::abs(g[x + 1] - g[x]) > 1.5f) s[x] = s[x + 1] = 255;
      if (below && known(below[x]) && std::abs(below[x] - g[x]) > 1.5f) {
        s[x] = 255;
        step.at<uint8_t>(y + 1, x) = 255;
      }
    }
  }
  cv::dilate(step, step, cv::getStructuringElement(cv::MORPH_RECT, {7, 7}));
  const cv::Mat visible = visible_in_right(truth);
  cv::Mat causes(truth.size(), CV_8U, cv::Scalar(uint8_t(ErrorCause::unknown)));
  for (int y = 0; y < truth.rows; ++y) {
    const float* g = truth.ptr<float>(y);
    const float* m = mean.ptr<float>(y);
    const float* m2 = mean2.ptr<float>(y);
    uint8_t* c = causes.ptr<uint8_t>(y);
    for (int x = 0; x < truth.cols; ++x) {
      if (!known(g[x])) continue;
      ErrorCause k = ErrorCause::other;
      if (!visible.at<uint8_t>(y, x)) k = ErrorCause::occluded;
      else if (step.at<uint8_t>(y, x)) k = ErrorCause::depth_edge;
      else if (m2[x] - m[x] * m[x] < 16.0f) k = ErrorCause::textureless;
      else if (2 * g[x] >= max_disp) k = ErrorCause::large_disparity;
      c[x] = uint8_t(k);
    }
  }
  return causes;
}

json CauseSplit::to_json() const {
  json j = json::object();
  for (int k = 0; k < kErrorCauses; ++k)
    j[to_string(ErrorCause(k))] = json{{"pixels", pixels[k]}, {"bad", bad[k]}};
  return j;
}

CauseSplit split_errors_by_cause(const cv::Mat& est, const cv::Mat& truth, const cv::Mat& causes, double thr) {
  CV_Assert(est.size() == truth.size() && causes.size() == truth.size() && causes.type() == CV_8UC1);
  CauseSplit s;
  for (int y = 0; y < est.rows; ++y) {
    const float* e = est.ptr<float>(y);
    const float* g = truth.ptr<float>(y);
    const uint8_t* c = causes.ptr<uint8_t>(y);
    for (int x = 0; x < est.cols; ++x) {
      if (c[x] >= kErrorCauses) continue;
      ++s.pixels[c[x]];
      s.bad[c[x]] += !(std::isfinite(e[x]) && std::abs(e[x] - g[x]) <= thr);
    }
  }
  return s;
}

RuleEffect& RuleEffect::operator+=(const RuleEffect& o) {
  pixels += o.pixels;
  removed_correct += o.removed_correct;
  removed_wrong += o.removed_wrong;
  added_correct += o.added_correct;
  added_wrong += o.added_wrong;
  fixed += o.fixed;
  broken += o.broken;
  return *this;
}

json RuleEffect::to_json() const {
  return json{{"pixels", pixels},           {"removed_correct", removed_correct}, {"removed_wrong", removed_wrong},
              {"added_correct", added_correct}, {"added_wrong", added_wrong},     {"fixed", fixed},
              {"broken", broken}};
}

RuleEffect compare_rule(const cv::Mat& with_rule, const cv::Mat& without_rule, const cv::Mat& truth, double thr,
                        const cv::Mat& mask) {
  CV_Assert(with_rule.type() == CV_32F && without_rule.type() == CV_32F && truth.type() == CV_32F);
  CV_Assert(with_rule.size() == truth.size() && without_rule.size() == truth.size());
  CV_Assert(mask.empty() || (mask.type() == CV_8U && mask.size() == truth.size()));
  RuleEffect e;
  for (int y = 0; y < truth.rows; ++y) {
    const float* w = with_rule.ptr<float>(y);
    const float* wo = without_rule.ptr<float>(y);
    const float* g = truth.ptr<float>(y);
    const uint8_t* m = mask.empty() ? nullptr : mask.ptr<uint8_t>(y);
    for (int x = 0; x < truth.cols; ++x) {
      if (!known(g[x]) || (m && !m[x])) continue;
      ++e.pixels;
      const bool a = std::isfinite(w[x]), b = std::isfinite(wo[x]);
      const bool ra = a && std::abs(w[x] - g[x]) <= thr, rb = b && std::abs(wo[x] - g[x]) <= thr;
      if (b && !a) ++(rb ? e.removed_correct : e.removed_wrong);
      else if (a && !b) ++(ra ? e.added_correct : e.added_wrong);
      else if (a && b && ra != rb) ++(ra ? e.fixed : e.broken);
    }
  }
  return e;
}

}  // namespace binocle
