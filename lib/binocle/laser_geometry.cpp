#include "binocle/laser_geometry.hpp"

#include <cmath>

namespace binocle {

LaserGeometry laser_geometry(const LaserMount& mount, double pan_deg, double tilt_deg) {
  constexpr double kDeg = CV_PI / 180.0;
  const double p = pan_deg * kDeg, t = tilt_deg * kDeg, r = mount.roll_deg * kDeg;
  // Camera frame rotations: tilt turns z toward +y (down), pan turns z toward +x (right),
  // roll turns the fan's spread direction from x toward y.
  const cv::Matx33d Ry(std::cos(p), 0, std::sin(p), 0, 1, 0, -std::sin(p), 0, std::cos(p));
  const cv::Matx33d Rx(1, 0, 0, 0, std::cos(t), std::sin(t), 0, -std::sin(t), std::cos(t));
  const cv::Matx33d Rz(std::cos(r), -std::sin(r), 0, std::sin(r), std::cos(r), 0, 0, 0, 1);
  const cv::Matx33d R = Ry * Rx * Rz;
  LaserGeometry g;
  g.origin = mount.origin_mm;
  g.center_dir = R * cv::Vec3d(0, 0, 1);
  g.spread_dir = R * cv::Vec3d(1, 0, 0);
  g.normal = cv::normalize(g.center_dir.cross(g.spread_dir));
  g.d = g.normal.dot(g.origin);
  if (g.d < -1e-9 || (std::abs(g.d) <= 1e-9 && g.normal[1] < 0)) {
    g.normal = -g.normal;
    g.d = -g.d;
  }
  return g;
}

}  // namespace binocle
