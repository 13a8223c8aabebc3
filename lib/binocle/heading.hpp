// Corridor heading from the dominant vanishing point (seed 001's set-point, made to work).
// Segments are found on the undistorted image (so straight edges are straight), near-vertical
// and near-horizontal ones are rejected, and the vanishing point is found by RANSAC on segment
// pairs, scored by the length of segments that point at it, then refined by weighted least squares.
#pragma once
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/io.hpp"
#include "binocle/rig.hpp"

namespace binocle {

// Smaller images have no lines to fit (and OpenCV's line detector asserts on them).
inline constexpr int kMinHeadingImageSide = 16;  // px

struct HeadingOptions {
  double min_segment_px = 20;        // shorter segments are ignored
  double reject_vertical_deg = 10;   // segments within this of vertical are ignored
  double reject_horizontal_deg = 4;  // ... and of horizontal
  double inlier_angle_deg = 1.0;     // a segment supports a point when it points at it within this
  int ransac_iterations = 400;
  uint64_t seed = 1;
  double min_confidence = 0.3;       // below this, `found` is false (heading not to be used)
  bool validate(std::string* why) const;
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(HeadingOptions, min_segment_px, reject_vertical_deg, reject_horizontal_deg,
                                                inlier_angle_deg, ransac_iterations, seed, min_confidence)

struct Segment {
  cv::Point2d a, b;  // pixels of the undistorted image (same K as the camera)
};

struct HeadingResult {
  bool found = false;
  cv::Point2d vanishing_point{0, 0};  // px, undistorted image of the camera's K
  double heading_deg = 0;             // yaw of the corridor direction, positive = to the right
  double confidence = 0;              // 0..1
  std::vector<Segment> inliers;
  int segments = 0;                   // candidate segments after filtering
  json to_json() const;
};

// Detects segments on `image` (8-bit gray or BGR). With `camera`/`model` the image is undistorted
// first; `pitch_deg` (camera pitched down) levels the direction before the yaw is taken.
class HeadingEstimator {
 public:
  HeadingEstimator(const Camera& camera, DistortionModel model, cv::Size size, HeadingOptions options = {},
                   double pitch_deg = 0);
  HeadingResult estimate(const cv::Mat& image) const;
  // The estimation alone, on given segments (px of the undistorted image).
  HeadingResult estimate_from_segments(const std::vector<Segment>& segments) const;
  std::vector<Segment> detect_segments(const cv::Mat& undistorted_gray) const;
  cv::Mat undistort(const cv::Mat& image) const;

 private:
  Camera camera_;
  cv::Size size_;
  HeadingOptions options_;
  double pitch_rad_;
  cv::Mat map1_, map2_;
  bool distorted_ = false;
};

// Draws inlier segments and the vanishing point on a copy of the undistorted image.
cv::Mat draw_heading(const cv::Mat& undistorted, const HeadingResult& result);

}  // namespace binocle
