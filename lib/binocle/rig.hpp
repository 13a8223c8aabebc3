// The camera rig: one pinhole camera or a calibrated stereo pair, with optional laser planes
// and mount pose. Stored as OpenCV FileStorage YAML (docs/formats.md#rig-yaml).
//
// Conventions (stated once, here):
//  - Units: millimetres, pixels, degrees (angles in files), radians inside computations.
//  - Camera frame: x right, y down, z forward (OpenCV).
//  - R, T map left-camera coordinates to right-camera coordinates: X_r = R * X_l + T
//    (as cv::stereoCalibrate). For a right camera to the right of the left one, T.x < 0.
//  - baseline_mm() is positive: |T|.
//  - Laser planes: rows [nx ny nz d], n unit length, plane n . X = d in the left camera frame (mm).
#pragma once
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/io.hpp"

namespace binocle {

enum class DistortionModel { plumb_bob, rational, fisheye };
std::string to_string(DistortionModel m);
DistortionModel distortion_model_from_string(const std::string& s);  // throws bad_input

struct Camera {
  cv::Matx33d K = cv::Matx33d::eye();
  cv::Mat D = cv::Mat::zeros(1, 5, CV_64F);  // 1xN, N = 4 (fisheye), 5, 8, 12 or 14

  double fx() const { return K(0, 0); }
  double fy() const { return K(1, 1); }
  double cx() const { return K(0, 2); }
  double cy() const { return K(1, 2); }
};

struct Rig {
  cv::Size image_size;
  DistortionModel model = DistortionModel::plumb_bob;
  Camera left;
  std::optional<Camera> right;  // set for a stereo rig

  // Extrinsics (stereo only).
  cv::Matx33d R = cv::Matx33d::eye();
  cv::Vec3d T{0, 0, 0};
  cv::Matx33d E = cv::Matx33d::zeros(), F = cv::Matx33d::zeros();

  // Rectification (stereo only; empty until computed).
  cv::Mat R1, R2, P1, P2, Q;

  // Laser planes n . X = d in the left camera frame, Nx4 CV_64F (may be empty).
  cv::Mat laser_planes;

  // Mount over the floor (optional): camera height and downward pitch.
  std::optional<double> mount_height_mm;
  std::optional<double> mount_pitch_deg;

  bool is_stereo() const { return right.has_value(); }
  bool has_rectification() const { return !P1.empty() && !P2.empty() && !Q.empty(); }
  double baseline_mm() const { return cv::norm(T); }

  // Focal length (px) and baseline (mm) of the rectified pair; requires rectification.
  double rectified_focal_px() const;
  // Rectified disparity (px) -> depth (mm): Z = f*B / (d - (cx1 - cx2)).
  double depth_from_disparity(double disparity_px) const;
  double disparity_from_depth(double depth_mm) const;

  // Computes E, F from R, T and K (always consistent after this).
  void update_essential();
  // Computes R1, R2, P1, P2, Q with cv::stereoRectify (CALIB_ZERO_DISPARITY) or
  // cv::fisheye::stereoRectify. alpha: 0 = only valid pixels, 1 = all pixels, -1 = OpenCV default.
  void compute_rectification(double alpha = 0.0);

  // Validation of shapes; returns false and a reason naming the key.
  bool validate(std::string* why) const;
};

// Loads a rig YAML; throws bad_input naming the file and the missing/malformed key.
Rig load_rig(const fs::path& path);
// Writes a rig YAML atomically; `provenance` (tool, argv, time) is stored as a `meta` string.
void save_rig(const fs::path& path, const Rig& rig, const std::string& provenance = "");

// Rectification maps of one camera, computed once (fixed-point CV_16SC2 + CV_16UC1).
struct RectifyMaps {
  cv::Mat map1_left, map2_left, map1_right, map2_right;
  cv::Size size;
};
RectifyMaps make_rectify_maps(const Rig& rig);
void rectify_pair(const RectifyMaps& maps, const cv::Mat& left, const cv::Mat& right,
                  cv::Mat& left_rect, cv::Mat& right_rect, int interpolation = 1 /*INTER_LINEAR*/);

// Undistorts pixel coordinates of a camera to normalized image coordinates (x/z, y/z).
std::vector<cv::Point2d> undistort_to_normalized(const Camera& cam, DistortionModel model,
                                                 const std::vector<cv::Point2d>& pixels);
// Projects camera-frame 3D points (mm) to pixels with distortion.
std::vector<cv::Point2d> project_points(const Camera& cam, DistortionModel model,
                                        const std::vector<cv::Point3d>& points_cam);

}  // namespace binocle
