// Obstacles and dimensions from laser 3D points (seeds 000, 004): depth discontinuities along
// each stripe, obstacle clusters above the floor, door frames (jamb thickness |Z_front - Z_back|,
// gap, open/closed) and doorsteps (height |Y_floor - Y_step|, distance, traversable).
// Points are in the left rectified camera frame (x right, y down, z forward), mm.
#pragma once
#include <array>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/io.hpp"
#include "binocle/obstacles.hpp"

namespace binocle::laser {

struct LaserPoint {
  cv::Vec3d X{0, 0, 0};
  int stripe = 0;
};

// Reads `points3d`: [[X, Y, Z, stripe_id], ...] (stripe_id optional, default 0) from a record.
// Throws bad_input naming `name` when the key is missing, malformed or the set is empty.
std::vector<LaserPoint> points_from_json(const json& record, const std::string& name);

// Seed 000 Table 3: the thickness of a jamb from a point on its front and one on its back edge.
double jamb_thickness_mm(const cv::Vec3d& front, const cv::Vec3d& back);

struct Options {
  double jump_mm = 8;               // a depth step larger than this between neighbours is a discontinuity
  double gap_mm = 25;               // lateral spacing larger than this between neighbours is a gap
  double floor_tolerance_mm = 6;    // floor inlier band
  double floor_max_tilt_deg = 25;   // floor normal within this of the prior (mount, else camera y)
  double min_floor_fraction = 0.15; // of all points, for a floor to be accepted
  int ransac_iterations = 200;
  double floor_min_spread_mm = 100; // floor inliers whose sd across their main axis is below this
                                    // (stripes along the floor): keep the prior's normal, refit d
  uint64_t seed = 0;
  double floor_max_offset_mm = 30;  // with a mount prior: a floor whose camera height differs more is not the floor
  double floor_max_mount_tilt_deg = 5;  // with a mount prior: the floor normal within this of the mount's
  double min_obstacle_height_mm = 20;  // points higher above the floor are obstacle points
  double cluster_radius_mm = 30;       // Euclidean clustering radius
  int min_cluster_points = 5;
  // Doors.
  double band_mm = 20;              // height bands in which jambs are measured
  double jamb_max_width_mm = 150;   // lateral window of a jamb beside the opening
  double door_min_width_mm = 500, door_max_width_mm = 1600;
  double clear_mm = 200;            // the opening is clear when nothing is nearer than front + clear_mm
  int min_door_bands = 3;           // bands that must agree on the opening
  // Doors from one line's profile (door_profile.hpp), when the bands find none.
  double profile_max_yaw_deg = 35;  // the wall line within this of across the floor frame, deg
  int profile_min_side_points = 5;  // wall points within jamb_max_width_mm on each side of the gap
  double profile_inlier_sigmas = 3; // the wall line's inlier band, in sigmas of its residuals
  double profile_max_jamb_mm = 60;  // an inner-face point lies at most this behind the front line
  // Steps.
  double min_step_mm = 5;           // smaller height changes along a floor stripe are not a step
  double max_step_height_mm = 40;   // traversable up to this height (the gait decision)
  int min_plateau_points = 5;

  bool validate(std::string* why) const;
  json to_json() const;
};
// The one field list of Options: to_json (--dump-config, records) and from_json (--config).
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(Options, jump_mm, gap_mm, floor_tolerance_mm, floor_max_tilt_deg, min_floor_fraction, ransac_iterations, seed, floor_min_spread_mm, min_obstacle_height_mm, cluster_radius_mm, min_cluster_points, band_mm, jamb_max_width_mm, door_min_width_mm, door_max_width_mm, clear_mm, min_door_bands, profile_max_yaw_deg, profile_min_side_points, profile_inlier_sigmas, profile_max_jamb_mm, floor_max_offset_mm, floor_max_mount_tilt_deg, min_step_mm, max_step_height_mm, min_plateau_points)

struct Discontinuity {
  int stripe = 0;
  cv::Vec3d before{0, 0, 0}, after{0, 0, 0};
  double jump_mm = 0;  // |dZ|
};

struct Door {
  std::array<double, 2> jamb_thickness_mm{0, 0};  // left, right; NaN (JSON null): no band saw that jamb's depth
  std::array<int, 2> jamb_bands{0, 0};            // bands that measured each jamb's thickness
  double gap_mm = 0;                               // clear width between the jambs
  bool open = false;
  double distance_mm = 0;                          // Z of the jambs' front faces
  double lateral_mm = 0;                           // middle of the opening, across (+ right)
  int bands = 0;                                   // height bands that measured it
  // For the image refinement (jamb_edges.hpp): each jamb's inner face (lateral, floor frame) and
  // front face (forward distance, the median of its points away from the corner), mm.
  std::array<double, 2> edge_lateral_mm{0, 0};
  std::array<double, 2> front_mm{0, 0};
  std::string jamb_method = "laser";               // laser (stripe extent per band) | image (edge fit)
  json jamb_edges;                                 // image: per-jamb fit summaries (JambFit::to_json)
  // Uncertainty (±1σ, mm) from the stripe noise; NaN (JSON null) with a reason when not measured.
  double gap_sigma_mm = std::numeric_limits<double>::quiet_NaN();
  std::array<double, 2> jamb_thickness_sigma_mm{std::numeric_limits<double>::quiet_NaN(),
                                                std::numeric_limits<double>::quiet_NaN()};
  std::array<std::string, 2> jamb_reason;          // why a jamb has no thickness ("" when it has one)
  std::string detection = "bands";                 // bands (height bands of many lines) | profile (one line)
  double noise_mm = std::numeric_limits<double>::quiet_NaN();  // the stripe noise the sigmas come from
  int wall_points = 0;                             // profile: points on the wall line
  std::string open_evidence;                       // profile: through | leaf | no return
  json to_json() const;
};

struct Step {
  double height_mm = 0;    // |Y_floor - Y_step| (above/below the floor plane)
  double distance_mm = 0;  // Z of the riser
  double height_sigma_mm = std::numeric_limits<double>::quiet_NaN();  // ±1σ from the tread's and floor's scatter
  bool up = true;          // up-step (true) or down-step
  bool traversable = true; // height <= max_step_height_mm
  int stripe = 0;
  json to_json() const;
};

struct Result {
  std::optional<obstacles::Plane> floor;
  std::string floor_source = "none";
  std::vector<Discontinuity> discontinuities;
  std::vector<obstacles::Obstacle> obstacles;  // bbox is empty (no image); distance = nearest Z
  std::optional<Door> door;
  std::string door_reason;  // why door is null
  std::optional<Step> step;
  json to_json() const;
};

Result analyze(const std::vector<LaserPoint>& points, const Options& options,
               const std::optional<obstacles::Plane>& floor_prior = std::nullopt);

}  // namespace binocle::laser
