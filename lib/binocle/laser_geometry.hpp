// A servo-steered line laser: where it sits on the robot and the light plane its fan makes at
// given servo angles. The one servo convention shared by the robot loop, the scanner and the
// simulator: pan turns the fan about the camera's y axis (> 0 right), tilt about its x axis
// (> 0 down), roll turns the line within the fan (0 = horizontal line, 90 = vertical).
#pragma once
#include <opencv2/core.hpp>

namespace binocle {

struct LaserMount {
  cv::Vec3d origin_mm{0, 0, 0};  // left camera frame
  double roll_deg = 0;           // 0 = horizontal line, 90 = vertical
};

// The light plane n.X = d (left camera frame, |n| = 1, d >= 0) with the fan's central and
// spread directions.
struct LaserGeometry {
  cv::Vec3d origin, normal, center_dir, spread_dir;
  double d = 0;
  cv::Vec4d plane() const { return {normal[0], normal[1], normal[2], d}; }
};
LaserGeometry laser_geometry(const LaserMount& mount, double pan_deg, double tilt_deg);

}  // namespace binocle
