// Obstacles from a rectified disparity map (seeds 001, 002): floor plane, positive obstacles as
// 3D clusters standing above the floor (or seed 001's depth layers), negative obstacles (holes,
// down-steps), a polar range profile and a top-down occupancy grid (docs/formats.md#binocle-measure).
//
// Frames and units: the left *rectified* camera frame (x right, y down, z forward), mm, px, deg.
// The floor frame used for widths, heights, ranges and bearings: up = -n (n the floor normal,
// pointing from the camera down to the floor), forward = the optical axis projected onto the
// floor, right = forward x up. Bearing > 0 is to the right.
#pragma once
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/io.hpp"
#include "binocle/rig.hpp"

namespace binocle::obstacles {

// Disparity (px) -> depth Z (mm); a non-finite or non-positive result marks the pixel invalid.
// This is the plug-in point for binocle-fitdepth's model (--depth-model); empty = the rig's Q.
using DepthFunction = std::function<double(double disparity_px)>;

// Loads binocle-fitdepth's model.yaml (binocle::load_depth_model, format "binocle.depth_model/1":
// polynomial or inverse Z(d)) as a DepthFunction of the raw disparity (px). Throws bad_input
// naming the file and the missing/malformed key.
DepthFunction load_depth_function(const fs::path& path);

// A plane n . X = d (mm), |n| = 1, oriented so that d > 0 (the camera is on the -n side):
// for the floor, d is the camera height and height_above(X) = d - n . X.
struct Plane {
  cv::Vec3d n{0, 1, 0};
  double d = 0;
  double height_above(const cv::Vec3d& x) const { return d - n.dot(x); }
  json to_json() const;
};

// The floor prior from the rig's mount_height_mm / mount_pitch_deg, in the rectified frame
// (rotated by R1 when the rig has one). nullopt when the rig has no mount height.
std::optional<Plane> floor_from_mount(const Rig& rig);

struct Obstacle {
  int id = 0;
  std::string kind = "positive";   // positive | negative
  cv::Rect bbox;                   // px, rectified left image
  cv::Vec3d centroid_mm{0, 0, 0};  // mean of the points, camera frame
  double distance_mm = 0;          // Z of the nearest part (negative: of the near edge on the floor)
  double range_mm = 0;             // horizontal floor-plane distance to the nearest part
  double bearing_deg = 0;          // of the centroid, > 0 right
  double width_mm = 0;             // extent across the view (floor frame right axis), silhouette edges
  double height_mm = 0;            // top above the floor (negative: depth below the floor)
  int points = 0;                  // pixels in the cluster
  double confidence = 0;           // 0..1: valid fill of the bbox x support
  // +-1 sigma of distance_mm, width_mm, height_mm from the measured disparity noise (Result::
  // disparity_sigma_px) propagated through the geometry (docs/formats.md); NaN (JSON null) unknown.
  double distance_sigma_mm = std::numeric_limits<double>::quiet_NaN();
  double width_sigma_mm = std::numeric_limits<double>::quiet_NaN();
  double height_sigma_mm = std::numeric_limits<double>::quiet_NaN();
  json to_json() const;
};

// Nearest obstacle range per bearing bin (like a laser scan); +inf = nothing seen.
struct RangeProfile {
  double start_deg = 0, bin_deg = 1;
  std::vector<double> range_mm;
  json to_json() const;
};

struct Options {
  std::string method = "clusters";  // "clusters" (3D connected components) | "layers" (seed 001)
  int step_px = 1;                  // process every step_px-th pixel in x and y (1 = all)
  double min_disparity_px = 0.5;    // smaller disparities are invalid (too far)
  double min_range_mm = 150;        // points nearer than this (Z) are ignored
  double max_range_mm = 6000;       // points farther than this (Z) are ignored
  double disparity_noise_px = 0.3;  // expected disparity noise (1 sigma), sets depth tolerances

  // Floor (seed 001's floor filter, RANSAC on 3D points seeded by the rig mount when given).
  bool remove_floor = true;
  double floor_tolerance_mm = 25;   // inlier band around the plane: tol_mm + 3 sigma_Z * tan(grazing)
  double floor_max_tilt_deg = 25;   // floor normal within this of the prior (mount, else camera y)
  // How RANSAC scores a floor hypothesis: "disparity" (the default: within 3 disparity_noise_px of
  // the plane's disparity, with the camera height within floor_max_height_ratio of the mount's) or
  // "band" (within floor_tolerance_mm + 3 sigma_Z tan(grazing) of the plane, the rule before #22's
  // hole rule; docs/robustness.md has both on the drawn families).
  std::string floor_score = "disparity";
  double floor_max_height_ratio = 1.5;  // floor_score disparity, with a mount prior: camera height over
                                        // the floor within [mount / ratio, mount * ratio]
  int ransac_iterations = 150;
  int ransac_samples = 3000;        // points sampled for RANSAC
  double min_floor_fraction = 0.05; // of valid points, for the floor to be accepted
  uint64_t seed = 0;                // RANSAC seed

  // Positive obstacles.
  double min_obstacle_height_mm = 40;   // points this far above the floor (and tolerance) are obstacles
  double max_obstacle_height_mm = 2500; // higher points (ceiling) are ignored
  double cluster_step_mm = 25;          // neighbours join if |dZ| <= step_mm + cluster_step_sigmas*sigma_Z
  double cluster_step_sigmas = 4;
  int min_points = 80;                  // smaller clusters are noise (pixels at step 1)
  double min_height_mm = 50;            // obstacles lower than this are dropped
  // An obstacle rests on what lies below it in the image: with this on, a cluster whose bottom
  // columns mostly see, just below them, a surface farther than the clustering's join bound (it
  // hovers in front of it: a mismatch on the floor or a wall) is dropped (obstacles.cpp, supported).
  // Off by default: it changed nothing on the drawn boxes scenes (docs/robustness.md), and overhangs
  // (table tops) would go with it.
  bool require_support = false;
  double merge_gap_mm = 30;             // clusters touching in the image and this close on the floor merge
  double near_quantile = 0.9;           // distance_mm: quantile of the local disparity medians of the
                                        // nearest 2 % of the cluster (obstacles.cpp, positive_stats)
  int width_edge_rows = 41;             // width: each silhouette edge's extreme from robust lines
                                        // fitted over this many rows of its lateral positions
                                        // (obstacles.cpp, edge_extreme)
  // Width edges with the rectified left image (detect's left_image): each silhouette edge moves to
  // the strongest colour step within +-width_snap_px of the disparity edge (0 = off), at a left edge
  // up to width_snap_occluded_px outward (a side face the matcher lost; past an occlusion band the
  // outermost step at least half as strong). px.
  int width_snap_px = 5;
  int width_snap_occluded_px = 12;
  bool width_occlusion = true;          // a left edge next to an occlusion band: its depth from the
                                        // band (the occluding contour triangulated, obstacles.cpp;
                                        // with detect's right_image, from both images' colour steps)
  // Seed 001's depth layers (method "layers").
  double layer_width_px = 10;           // disparity interval width
  int erode_px = 2;                     // erosion kernel radius
  double min_area_px = 200, max_area_px = 1e9;

  // Negative obstacles.
  bool detect_negative = true;
  double negative_depth_mm = 50;            // points this far below the floor are a hole
  // A point is also hole evidence when deeper than negative_sigmas x its own height noise (from the
  // measured disparity noise; 0 = off), and only when the median of that margin over the
  // +-hole_median_rows cells of its image column is too (0 = each point alone). obstacles.cpp,
  // confirm_holes_by_column.
  double negative_sigmas = 3;
  int hole_median_rows = 2;
  // A hole's distance_mm: this quantile over the image columns of each column's nearest hole cell's
  // floor hit (obstacles.cpp, hole_lips); 0 = the 1st percentile over the cells' floor hits.
  double hole_edge_quantile = 0.25;
  bool missing_floor_is_negative = false;   // invalid pixels where floor should be seen count too
  // Ignore the left margin where, by the mount's floor prior, no true match can lie inside the right
  // image (column x < floor disparity at that pixel); needs mount_height_mm in the rig.
  bool skip_unmatchable_margin = true;

  // Polar profile and occupancy grid.
  double profile_bin_deg = 1.0;
  double grid_cell_mm = 20;
  double grid_width_mm = 4000;   // lateral extent, centred on the camera
  double grid_depth_mm = 5000;   // forward extent from the camera

  bool validate(std::string* why) const;
  json to_json() const;
};
// The one field list of Options: to_json (--dump-config, records) and from_json (--config).
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(Options, method, step_px, min_disparity_px, min_range_mm, max_range_mm, disparity_noise_px, remove_floor, floor_tolerance_mm, floor_max_tilt_deg, floor_score, floor_max_height_ratio, ransac_iterations, ransac_samples, min_floor_fraction, seed, min_obstacle_height_mm, max_obstacle_height_mm, cluster_step_mm, cluster_step_sigmas, min_points, min_height_mm, require_support, near_quantile, merge_gap_mm, width_edge_rows, width_snap_px, width_snap_occluded_px, width_occlusion, layer_width_px, erode_px, min_area_px, max_area_px, detect_negative, negative_depth_mm, negative_sigmas, hole_median_rows, hole_edge_quantile, missing_floor_is_negative, skip_unmatchable_margin, profile_bin_deg, grid_cell_mm, grid_width_mm, grid_depth_mm)

struct Result {
  std::optional<Plane> floor;
  std::string floor_source = "none";  // ransac | mount | none
  int floor_points = 0;
  int valid_points = 0;
  // The disparity noise (1 sigma, px) the uncertainties use: measured as the robust scale (1.4826
  // MAD) of the floor inliers' disparity residuals from the fitted plane ("floor"), else the option
  // disparity_noise_px ("option": no RANSAC floor).
  double disparity_sigma_px = 0;
  std::string disparity_sigma_source = "option";
  std::vector<Obstacle> obstacles;
  RangeProfile profile;
  cv::Mat grid;  // CV_8U top-down: 0 occupied, 255 free, 128 unknown; row 0 = far, col 0 = left
  json to_json() const;  // {floor, obstacles, profile, grid:{cell_mm,width_mm,depth_mm}}
};

// Checks a disparity map against the rig; throws bad_input naming the file and the problem.
void check_inputs(const cv::Mat& disparity, const Rig& rig, const std::string& disparity_name,
                  const std::string& rig_name);

// The stage. `disparity`: CV_32F rectified left disparity (px), invalid = non-finite or <= 0.
// `left_image`: the rectified left image the disparity was computed from (8/16-bit gray, BGR or
// BGRA, the disparity's size; else ignored): it places the width's silhouette edges.
// `right_image`: the rectified right image (same types; used with left_image and width_occlusion):
// a left edge's occluding contour triangulated from both images' colour steps to sub-pixel.
Result detect(const cv::Mat& disparity, const Rig& rig, const Options& options,
              const DepthFunction& depth = {}, const cv::Mat& left_image = {}, const cv::Mat& right_image = {});

// Boxes and distances on `image` (BGR or gray; empty = a colour-mapped disparity).
cv::Mat draw_overlay(const cv::Mat& image, const cv::Mat& disparity, const Result& result);

}  // namespace binocle::obstacles
