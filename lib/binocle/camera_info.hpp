// ROS camera_info YAML, out and in: a rig's cameras as the ROS camera_info files robot software
// reads (binocle-calibrate --export-ros / export-ros), and a rectified pair of such files back as a
// stereo rig (binocle-calibrate import-ros; docs/formats.md#binocle-calibrate).
#pragma once
#include <string>

#include <opencv2/core.hpp>

#include "binocle/io.hpp"
#include "binocle/rig.hpp"

namespace binocle {

// ROS camera_info YAML of one camera of a rig (right = false: left). Lengths in P are divided
// by 1000 (mm -> m), as ROS expects metres.
std::string ros_camera_info(const Rig& rig, bool right, const std::string& camera_name);

// One ROS camera_info YAML file (what ros_camera_info and ROS's camera_calibration_parsers write;
// with or without OpenCV's %YAML header). P's last column as in the file (metres in ROS).
struct RosCameraInfo {
  std::string path, camera_name, distortion_model;  // plumb_bob | rational_polynomial | equidistant
  cv::Size image_size;
  cv::Matx33d K, R;
  cv::Mat D;  // 1xN
  cv::Matx34d P;
};
// Throws bad_input naming the file and the missing or malformed key.
RosCameraInfo load_ros_camera_info(const fs::path& path);
// The same from the file's text (`name` for messages).
RosCameraInfo parse_ros_camera_info(const std::string& text, const std::string& name);
// The checks of one camera (the file's, or a message's converted to a RosCameraInfo; `path` names it
// in errors): a known model with its number of coefficients (plumb_bob's 4 get k3 = 0), finite
// values, positive focal lengths, R a rotation, the image size within the limits.
void check_ros_camera_info(RosCameraInfo& camera);

// The stereo rig of a rectified camera_info pair (`binocle-calibrate import-ros`): intrinsics and
// distortion from K and D; the extrinsics from the rectification rotations and the projection
// matrices: each P_i = K'[I | t_i] in the common rectified frame (t_i = K'^-1 P_i's last column,
// metres -> mm), so X_r = R2^T (R1 X_l + t_2 - t_1): R = R2^T R1, T = R2^T (t_2 - t_1). R1 R2 P1 P2
// are kept as in the files (P in mm), Q follows from them as cv::stereoRectify's. Throws bad_input:
// different image sizes or models, R not a rotation, P's not of one rectified pair (fx', fy', cy'
// or cx' for a vertical pair), and no baseline (t_2 = t_1: an unrectified pair, extrinsics missing).
Rig rig_from_ros_camera_info(const RosCameraInfo& left, const RosCameraInfo& right);

}  // namespace binocle
