// Seed 000's adaptive laser scanning: PATROL (wide, low-frequency sweep while the robot moves)
// -> a depth discontinuity along a stripe -> HALT (robot stops) -> FOCUSED (dense raster over the
// region of interest) -> MEASURED (points collected for jamb / step measurement) -> PATROL.
//
// Laser servo geometry: laser_geometry.hpp's convention (pan about the camera's y axis, > 0 right;
// tilt about its x axis, > 0 down). angles_toward(P) gives the pan/tilt that put the centre of the
// fan on point P.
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
  double min_range_mm = 150, max_range_mm = 3000;  // jumps whose near side is outside this are ignored
  // An edge, not a slanted surface: the jump must be this many times the Z steps next to it along
  // the stripe (a wall or floor seen at a grazing angle has large but even steps). 0 = off.
  double min_jump_ratio = 4;
  int side_points = 3;                 // steps checked on each side of the jump (where the stripe has them)
  // Obstacle-like (seed 000): with a floor plane (floor_d_mm > 0), the near side of a jump must
  // stand this high above it (a jump between floor points, or along a low riser, is no obstacle).
  cv::Vec3d floor_normal{0, 1, 0};     // unit, pointing down (left camera frame)
  double floor_d_mm = 0;               // floor: n.X = d; 0 = no floor known (no height test)
  double min_obstacle_height_mm = 30;
  int halt_frames = 2;                 // frames to wait stopped before the focused scan starts
  // FOCUSED: the pan raster spans the region of interest (all obstacle-like jump edges of the
  // halting frame at the depth of the largest, e.g. both jambs of a door) plus this either side.
  double focused_half_width_deg = 6;
  double focused_step_deg = 0.5;       // raster step (dense)
  // Fans closer to horizontal tilt over these heights above the floor at the region's distance
  // while the others pan (with no floor: they follow the pan raster too). Not lower: a fan aimed
  // near the floor runs within a few mm of it over the floor and a doorstep, where the other
  // fans' points could not be told from its own.
  double focused_min_height_mm = 60, focused_max_height_mm = 250;
  double roi_depth_mm = 300;           // jump edges this much further than the nearest join the region
  // The region also spans the robot's heading (the patrol range's centre): the floor it would
  // drive over (e.g. a doorstep between the jambs when only one jamb's edge was seen).
  bool region_includes_heading = false;
  cv::Vec3d origin_mm{0, 0, 0};        // laser origin in the left camera frame
  bool validate(std::string* why) const;
};

// Commanded servo angles and the robot's permission to move for the next frame.
struct ScanCommand {
  ScanMode mode = ScanMode::patrol;
  double pan_deg = 0, tilt_deg = 0;   // the aim of fans closer to vertical (and of all in PATROL/HALT)
  double horizontal_pan_deg = 0, horizontal_tilt_deg = 0;  // the aim of fans closer to horizontal
  // The aim for a fan of this roll (0 = horizontal line, 90 = vertical).
  cv::Vec2d aim_for_roll(double roll_deg) const;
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
// the stripe, [X, Y, Z, stripe_id]); obstacle-like only (see ScanOptions).
Discontinuity find_discontinuity(const std::vector<cv::Vec4f>& stripe_points, const ScanOptions& options);
// Every such jump, in stripe order.
std::vector<Discontinuity> find_discontinuities(const std::vector<cv::Vec4f>& stripe_points, const ScanOptions& options);

class ActiveScanner {
 public:
  explicit ActiveScanner(ScanOptions options = {});
  // One frame: the laser 3D points seen with the previous command. Returns the next command.
  ScanCommand update(const std::vector<cv::Vec4f>& points3d);
  const std::vector<cv::Vec4f>& collected() const { return collected_; }
  ScanMode mode() const { return mode_; }
  cv::Point3d region_of_interest() const { return roi_; }  // near side of the largest jump
  // Pan extent (deg) of the region's jump edges.
  cv::Vec2d region_pan_deg() const { return {roi_pan_min_, roi_pan_max_}; }
  // The tilt (deg) that makes a fan closer to horizontal level with the floor (0 without one):
  // PATROL's tilt for such fans.
  double level_tilt_deg() const;
  // Starts a HALT -> FOCUSED -> MEASURED raster around point p (left camera frame, mm), whatever
  // the mode: the region is p, the pans [pan_min_deg, pan_max_deg] (and the heading, with
  // region_includes_heading).
  void rescan(const cv::Point3d& p, double pan_min_deg, double pan_max_deg);
  // While suppressed, PATROL keeps sweeping but no jump starts a HALT (e.g. approaching a
  // measured door, whose jambs would halt it again).
  void suppress_halts(bool on) { suppress_ = on; }
  // Pan/tilt (deg) that aim the laser fan centre at point P (left camera frame, mm).
  cv::Vec2d angles_toward(const cv::Point3d& p) const;

 private:
  ScanOptions opt_;
  ScanMode mode_ = ScanMode::patrol;
  double pan_ = 0, tilt_ = 0, direction_ = 1;
  int halt_count_ = 0;
  cv::Point3d roi_;
  double raster_center_pan_ = 0, raster_pos_ = 0, roi_pan_min_ = 0, roi_pan_max_ = 0;
  double h_pan_ = 0, h_tilt_ = 0, h_tilt_lo_ = 0, h_tilt_hi_ = 0;
  bool suppress_ = false;
  void aim_focused();
  void start_halt(const cv::Point3d& roi, const std::vector<cv::Point3d>& edges);
  std::vector<cv::Vec4f> collected_;
};

}  // namespace binocle
