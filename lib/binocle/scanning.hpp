// Seed 000's adaptive laser scanning: PATROL (wide, low-frequency sweep while the robot moves)
// -> a depth discontinuity along a stripe -> HALT (robot stops) -> FOCUSED (dense raster over the
// region of interest) -> MEASURED (points collected for jamb / step measurement) -> PATROL.
//
// Laser servo geometry: a laser at `origin_mm` (left camera frame); pan turns its fan plane about
// the camera's y axis (> 0 right), tilt about the x axis (> 0 down; the simulator's servo
// convention, synth::laser_geometry). angles_toward(P) gives the pan/tilt that put the
// centre of the fan on point P.
#pragma once
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/io.hpp"

namespace binocle {

enum class ScanMode { patrol, halt, focused, measured };
std::string to_string(ScanMode m);

struct ScanOptions {
  double patrol_pan_min_deg = -25, patrol_pan_max_deg = 25;  // patrol sweep range (pan)
  double patrol_step_deg = 5;          // pan change per frame while patrolling (low frequency)
  double discontinuity_mm = 15;        // Z jump between neighbouring stripe points that starts a HALT
  double min_range_mm = 150, max_range_mm = 3000;  // jumps outside this range are ignored
  // An edge, not a slanted surface: the jump must be this many times the Z steps next to it along
  // the stripe (a wall or floor seen at a grazing angle has large but even steps). 0 = off.
  double min_jump_ratio = 4;
  int halt_frames = 2;                 // frames to wait stopped before the focused scan starts
  double focused_half_width_deg = 6;   // raster half-width around the region of interest
  double focused_step_deg = 0.5;       // raster step (dense)
  cv::Vec3d origin_mm{0, 0, 0};        // laser origin in the left camera frame
  bool validate(std::string* why) const;
};

// Commanded servo angles and the robot's permission to move for the next frame.
struct ScanCommand {
  ScanMode mode = ScanMode::patrol;
  double pan_deg = 0, tilt_deg = 0;
  bool robot_may_move = true;   // false in HALT and FOCUSED
  bool measurement_ready = false;  // true once in MEASURED: `collected()` holds the raster points
  json to_json() const;
};

struct Discontinuity {
  bool found = false;
  cv::Point3d near_point, far_point;  // the two sides of the jump, mm
  double jump_mm = 0;
};

// Finds the largest depth jump between consecutive points of one stripe (points ordered along
// the stripe, [X, Y, Z, stripe_id]).
Discontinuity find_discontinuity(const std::vector<cv::Vec4f>& stripe_points, const ScanOptions& options);

class ActiveScanner {
 public:
  explicit ActiveScanner(ScanOptions options = {});
  // One frame: the laser 3D points seen with the previous command. Returns the next command.
  ScanCommand update(const std::vector<cv::Vec4f>& points3d);
  const std::vector<cv::Vec4f>& collected() const { return collected_; }
  ScanMode mode() const { return mode_; }
  cv::Point3d region_of_interest() const { return roi_; }
  // Pan/tilt (deg) that aim the laser fan centre at point P (left camera frame, mm).
  cv::Vec2d angles_toward(const cv::Point3d& p) const;

 private:
  ScanOptions opt_;
  ScanMode mode_ = ScanMode::patrol;
  double pan_ = 0, tilt_ = 0, direction_ = 1;
  int halt_count_ = 0;
  cv::Point3d roi_;
  double raster_center_pan_ = 0, raster_pos_ = 0;
  std::vector<cv::Vec4f> collected_;
};

}  // namespace binocle
