// Rectification of image pairs with a calibrated rig, the vertical-disparity drift check and
// epipolar-line pictures (docs/formats.md#binocle-rectify).
#pragma once
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/inputs.hpp"
#include "binocle/io.hpp"
#include "binocle/rig.hpp"

namespace binocle::rectify {

// The drift detector: features of the rectified left image are matched in the rectified right
// image by normalised cross-correlation over a band of rows, with sub-pixel peaks; the vertical
// disparity dy = y_right - y_left of a well-calibrated rig is ~0 everywhere.
struct CheckOptions {
  double threshold_px = 0.5;  // median |dy| above this (px) -> the rig has moved
  int max_features = 300;     // strongest corners (cv::goodFeaturesToTrack) in the left image
  int max_dy_px = 8;          // vertical search band, +- px (misalignments beyond are not measured)
  int max_disparity_px = 0;   // horizontal search: x_right in [x - max_disparity, x + 8]; 0 = width / 3
  int half_window_px = 7;     // template half-size, px
  double min_ncc = 0.9;       // reject weaker matches
  double max_second_ratio = 0.98;  // reject when a second peak (>= 3 px away) is this close to the best
  int min_matches = 20;       // fewer -> "inconclusive"
  bool validate(std::string* why) const;
  json to_json() const;
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(CheckOptions, threshold_px, max_features, max_dy_px, max_disparity_px, half_window_px, min_ncc, max_second_ratio, min_matches)

struct CheckResult {
  int features = 0, matches = 0;
  double median_dy_px = 0, median_abs_dy_px = 0, p90_abs_dy_px = 0, mean_dy_px = 0;
  bool conclusive = false;
  bool drifted = false;  // conclusive and median |dy| > threshold
  json to_json() const;
};

// left_rect/right_rect: rectified images (any 8-bit type, same size).
CheckResult check_vertical_disparity(const cv::Mat& left_rect, const cv::Mat& right_rect, const CheckOptions& o);

// Side-by-side picture with horizontal lines every `spacing_px` rows.
cv::Mat draw_epilines(const cv::Mat& left_rect, const cv::Mat& right_rect, int spacing_px = 32);

struct Options {
  double alpha = -2;     // recompute rectification with this alpha in [0, 1]; -2 = use the rig's own
  bool check = false;    // run the drift check on every pair
  bool epilines = false; // write epilines/<name>.png
  CheckOptions check_options;
  bool validate(std::string* why) const;
  json to_json() const;
  static Options from_json(const json& j);  // the keys of to_json; absent keys keep the defaults
};

// Rectifies the rig as asked by the options (recomputes when alpha is given or the rig has
// no rectification); the maps are made once per run.
Rig prepare_rig(const Rig& rig, const Options& o);

struct FrameResult {
  json record;    // the frame's binocle.rectify/1 record (the input record's fields kept), without meta
  bool drifted = false;  // --check found drift
};

// Rectifies one frame (and its laser-off pair, with the same maps) into `out`/left, right,
// left_off, right_off, epilines (<stem>.png). The images are read and checked against the rig's
// size (`rig_name` in the message) before `before_write` is called and anything is written.
FrameResult rectify_frame(const RectifyMaps& maps, const Rig& rig, const InputFrame& frame, const fs::path& out,
                          const Options& o, const std::string& rig_name, const std::function<void()>& before_write);

}  // namespace binocle::rectify
