// Maneuver decisions from obstacle records (issue #8, docs/formats.md#binocle-avoid-decide).
//
// Seed 002's rule: the nearest obstacle closer than the near threshold n -> stop; between n and
// the far threshold f -> turn away from it, by a_l = x_l / (I_w/2) · 100 % (obstacle mostly on the
// right, x_l = its left edge measured from the image middle) or a_r = x_r / (I_w/2) · 100 %
// (mostly on the left, x_r = the middle minus its right edge), a constant (10 %) when that edge
// overshoots the middle; beyond f -> forward. The side is picked with seed 002's multi-window
// technique: the image is cut into vertical windows and the side whose windows are freer wins.
//
// Beyond the seed:
//  - with a polar range profile, the heading is the free one nearest the goal (corridor heading
//    or straight) whose corridor is wide enough for the robot (vector-field-histogram style);
//  - moving obstacles slow the robot down by time to collision, and stop it below ttc_stop_s;
//  - hysteresis: once turning one way, the robot only switches side on clear evidence;
//  - a laser-measured step higher than max_step_mm is an obstacle across the path.
//
// Bearings: degrees, positive to the right of the optical axis (camera x right, z forward).
#pragma once
#include <optional>
#include <string>
#include <vector>

#include "binocle/io.hpp"

namespace binocle {

// One obstacle of binocle-measure's records (issue #6).
struct Obstacle {
  std::string id;
  std::string kind = "positive";         // positive | negative (a hole)
  std::optional<cv::Rect2d> bbox;        // [x, y, w, h] px in the (rectified left) image
  std::optional<cv::Vec3d> centroid_mm;  // [X, Y, Z] camera frame
  double distance_mm = 0;                // distance used for the near/far rule
  double bearing_deg = 0;
  double width_mm = 0, height_mm = 0;
  double confidence = 1;
};

struct MovingTarget {
  std::string id;
  double ttc_s = 0;  // time to collision, s; <= 0 or missing = not approaching
  std::optional<double> distance_mm, bearing_deg;
};

struct RangeProfile {
  std::vector<double> bearing_deg, range_mm;  // same length; range <= 0 or non-finite = no return
};

struct StepMeasurement {
  double height_mm = 0;    // > 0 up, < 0 down
  double distance_mm = 0;  // ahead of the robot
  std::optional<bool> traversable;
};

struct ObstacleFrame {
  std::string frame;
  std::optional<double> t_s;
  int image_width = 0;
  std::vector<Obstacle> obstacles;
  std::optional<RangeProfile> profile;
  std::optional<StepMeasurement> step;
  std::optional<double> heading_deg;  // goal heading (corridor vanishing point), when confident
  double heading_confidence = 0;
  std::vector<MovingTarget> targets;
};

// Parses one record; throws bad_input "<where>: <field>: <problem>".
ObstacleFrame parse_obstacle_frame(const json& record, const std::string& where);

struct ManeuverOptions {
  double near_mm = 400;              // n: nearest obstacle closer than this -> stop
  double far_mm = 1200;              // f: nearest obstacle beyond this -> forward
  double robot_width_mm = 350;       // the robot's width
  double clearance_mm = 50;          // extra lateral margin on each side of the robot
  double overshoot_percent = 10;     // seed 002's constant when the obstacle overshoots the middle
  int windows = 8;                   // seed 002's multi-window count across the image
  // Switch side only if the other side is freer by this (0..1) or, when both are equally free, the
  // obstacle centre is this far across the middle (fraction of the half image width).
  double hysteresis = 0.15;
  double hysteresis_deg = 10;        // profile mode: cost added to headings on the other side, deg
  double max_step_mm = 30;           // higher (or deeper) steps are not traversable
  double ttc_stop_s = 1.0;           // a moving obstacle this close in time -> stop
  double ttc_slow_s = 4.0;           // below this, speed scales down linearly to 0 at ttc_stop_s
  double min_confidence = 0.0;       // obstacles below are ignored
  double half_fov_deg = 30;          // profile mode: headings searched, ±; turn_percent = |heading| / this
  double straight_deg = 3;           // profile mode: |heading| below this counts as forward
  double heading_min_confidence = 0.5;  // corridor heading used as the goal above this
  bool use_profile = true;           // use the polar profile when a record has one
  double forward_speed = 1.0;        // speeds, fraction of the robot's maximum
  double turn_speed = 0.5;

  bool validate(std::string* why) const;
  json to_json() const;  // the field list below (--dump-config, --config)
};
// The one field list of ManeuverOptions: to_json/from_json cannot drift.
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(ManeuverOptions, near_mm, far_mm, robot_width_mm, clearance_mm,
                                                overshoot_percent, windows, hysteresis, hysteresis_deg, max_step_mm,
                                                ttc_stop_s, ttc_slow_s, min_confidence, half_fov_deg, straight_deg,
                                                heading_min_confidence, use_profile, forward_speed, turn_speed)

struct ManeuverDecision {
  std::string action;  // stop | forward | left | right
  double turn_percent = 0;
  double speed = 0;
  std::string reason;
  std::optional<double> nearest_distance_mm, nearest_bearing_deg;
  std::optional<double> heading_deg;  // profile mode: the chosen heading
  std::optional<double> ttc_s;        // smallest time to collision of the frame's targets
  json to_json(const std::string& frame) const;  // one "binocle.maneuver/1" record
};

// Seed 002's turn percentage (eq. 5, 6) for an obstacle box and a turn direction.
double seed_turn_percent(const cv::Rect2d& bbox, int image_width, bool turn_left, double overshoot_percent);

// The freest heading of a profile wide enough for the robot, nearest `goal_deg` (with a cost of
// `side_penalty_deg` for headings on the side opposite `prefer_side` (-1 left, +1 right, 0 none)).
// nullopt when no heading is free. Points farther than lookahead_mm are ignored.
std::optional<double> freest_heading(const RangeProfile& profile, const ManeuverOptions& options, double goal_deg,
                                     double lookahead_mm, int prefer_side = 0, double side_penalty_deg = 0);

// Decides frame after frame; keeps the state hysteresis needs.
class ManeuverPlanner {
 public:
  explicit ManeuverPlanner(ManeuverOptions options);
  ManeuverDecision decide(const ObstacleFrame& frame);
  const ManeuverOptions& options() const { return options_; }

 private:
  ManeuverOptions options_;
  int last_side_ = 0;  // -1 left, +1 right, 0 none (after forward/stop the memory is kept)
};

// binocle-avoid decide: obstacle records (JSON Lines; '-' = stdin) -> one decision record per frame
// (JSON Lines; '-' = stdout; the first with meta), a summary line on the log. Stops at an interrupt.
// Returns the frames decided.
int decide_records(const ManeuverOptions& options, const std::string& input, const std::string& output);

}  // namespace binocle
