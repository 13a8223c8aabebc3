// Scoring disparity maps against real ground truth (docs/notes/stereo-realdata.md): the pairs of
// `realdata/stereo` in their datasets' encodings, KITTI-style figures on all, valid-only and
// non-occluded pixels, and the causes of the errors.
#pragma once
#include <array>
#include <string>

#include <opencv2/core.hpp>

#include "binocle/io.hpp"

namespace binocle {

// A rectified pair with ground truth for the left image (CV_32F px, +inf = unknown).
struct GroundTruthPair {
  std::string name;
  cv::Mat left, right;  // as stored (8-bit grey or BGR)
  cv::Mat truth;
  int max_disp = 0;     // search range, px (multiple of 16)
};

// A folder holding left.png, right.png and gt.png or gt.pfm. The ground truth's encoding follows
// the file: 16-bit PNG = KITTI (value / 256, 0 = none), 8-bit PNG = Middlebury (value px at the
// images' size, 0 = none), PFM = ETH3D/Middlebury (inf = none). max_disp 0 = search_range(name,
// truth). Throws bad_input naming the file.
GroundTruthPair read_ground_truth_pair(const fs::path& dir, int max_disp = 0);

// The search range of a realdata/stereo pair (px): the README's for its folders (KITTI 2015 128,
// kitti2012_000001_10 160, ETH3D 64, Middlebury 2005 full size 256, 2006 third size 64); another
// folder by its dataset prefix (else 128), raised in steps of 16 above its largest truth.
int search_range(const std::string& name, const cv::Mat& truth);

// Pixels whose ground-truth match is visible in the right view, from the ground truth alone: each
// known pixel x with disparity g lands on right column x - g; splatted into the two nearest columns,
// the largest disparity landing there (the nearest surface) hides the others. A pixel is visible
// when its disparity is within tolerance_px of that largest one and x - g lies inside the right
// image. With sparse truth (KITTI, ETH3D) occluders without truth are not seen. CV_8U 255 = visible.
cv::Mat visible_in_right(const cv::Mat& truth, double tolerance_px = 1.0);

// Shares of the known truth pixels inside mask (empty = all): bad-1/2/4 (off by > 1, 2, 4 px) and
// KITTI's D1 (off by > 3 px and > 5 % of the truth). `all` counts invalid estimates as wrong,
// `valid` scores only the answered pixels.
struct StereoScores {
  std::array<double, 3> bad_all{}, bad_valid{};  // thresholds 1, 2, 4 px
  double d1_all = 0, d1_valid = 0;
  double density = 0;   // answered share of the known pixels
  long long count = 0;  // known pixels inside mask
  json to_json() const;
};
StereoScores score_disparity(const cv::Mat& estimate, const cv::Mat& truth, const cv::Mat& mask = cv::Mat());

// Why a known pixel is hard, one cause per pixel by priority: occluded (not visible_in_right), near a
// depth edge (within 3 px of a 4-neighbour truth step > 1.5 px), textureless (9×7 grey standard
// deviation < 4 grey levels), large disparity (truth >= max_disp / 2), else other.
enum class ErrorCause : uint8_t { other, occluded, depth_edge, textureless, large_disparity, unknown };
constexpr int kErrorCauses = 5;
std::string to_string(ErrorCause c);
cv::Mat error_causes(const cv::Mat& truth, const cv::Mat& left, int max_disp);  // CV_8U ErrorCause

// Per cause: known pixels, and those off by > threshold_px or invalid.
struct CauseSplit {
  std::array<long long, kErrorCauses> pixels{}, bad{};
  json to_json() const;
};
CauseSplit split_errors_by_cause(const cv::Mat& estimate, const cv::Mat& truth, const cv::Mat& causes,
                                 double threshold_px);

// What one rule of a matcher does to the known truth pixels inside mask (empty = all): `with_rule` is the
// output with the rule, `without_rule` the same run with only that rule off. removed_*: answered (right /
// wrong by threshold_px) without the rule and invalid with it; added: invalid without, answered with;
// fixed / broken: answered in both, wrong -> right / right -> wrong (rules that move values). The rule's
// net bad-N change on these pixels is (removed_correct + broken) - (removed_wrong + fixed) - added_correct.
struct RuleEffect {
  long long pixels = 0;  // known pixels inside mask
  long long removed_correct = 0, removed_wrong = 0;
  long long added_correct = 0, added_wrong = 0;
  long long fixed = 0, broken = 0;
  RuleEffect& operator+=(const RuleEffect& o);
  json to_json() const;
};
RuleEffect compare_rule(const cv::Mat& with_rule, const cv::Mat& without_rule, const cv::Mat& truth,
                        double threshold_px, const cv::Mat& mask = cv::Mat());

}  // namespace binocle
