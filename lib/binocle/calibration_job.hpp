// binocle-calibrate's subcommands as library calls (docs/formats.md#binocle-calibrate): the
// options' one JSON field list each (--dump-config, --config) and each subcommand's job, from
// file names to the files written.
#pragma once
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/calibration.hpp"
#include "binocle/json_cv.hpp"

namespace binocle {
void to_json(json& j, const DistortionModel& m);    // "plumb_bob", "rational", "fisheye"
void from_json(const json& j, DistortionModel& m);  // an unknown name is a json::type_error
}  // namespace binocle

namespace binocle::calib {
void to_json(json& j, const Pattern& p);  // "chessboard", "charuco", "circles"
void from_json(const json& j, Pattern& p);

// The options files' field lists (every field, unlike the reports' Board::to_json, which leaves
// out what the pattern does not use).
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(Board, pattern, cols, rows, square, marker, dict, asymmetric)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(DetectOptions, sector_based, subpix_window_fraction,
                                                subpix_blur_sigma, saddle_fit, charuco_window_fraction, threads)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(CalibrateOptions, board, detect, model, outlier_k,
                                                outlier_floor_ratio, outlier_rounds, min_views, alpha, coverage_grid,
                                                coverage_warn, tilt_warn_deg, depth_distances, hold_out)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(LaserOptions, board, min_redness, inlier_tol, ransac_iterations, seed,
                                                min_poses)

// `stereo` / `mono`: images (a directory or a glob each) -> rig YAML, report, coverage picture,
// ROS camera_info pair; all written or none.
struct BoardJob {
  std::string left, right;  // stereo
  std::string images;       // mono
  std::string output;       // rig YAML
  std::string report = "-";  // report JSON ('-' = stdout)
  std::string coverage;     // PNG; "" = none
  std::string export_ros;   // directory for left.yaml / right.yaml; "" = none
};
// Runs stereo when job.left is set, else mono; returns the report written.
json run_board_job(const BoardJob& job, const CalibrateOptions& options);

// `laser`: a rig and images of the line on the board -> the rig with the plane, and the report.
struct LaserJob {
  std::string rig;      // input rig YAML
  std::string images;   // a directory or a glob
  std::string output;   // rig YAML (may be the input)
  std::string report = "-";
  bool append = false;  // add the plane to the rig's laser_planes instead of replacing them
};
json run_laser_job(const LaserJob& job, const LaserOptions& options);

// `import-ros`: a rectified ROS camera_info pair -> rig YAML; returns the "binocle.import_ros/1" record.
json import_ros_pair(const std::string& left_yaml, const std::string& right_yaml, const std::string& output);
// `export-ros`: a stereo rig with rectification -> DIR/left.yaml, DIR/right.yaml.
void export_ros_pair(const std::string& rig_yaml, const std::string& dir);

// "03, 08,13" -> {"03", "08", "13"} (blanks dropped).
std::vector<std::string> split_names(const std::string& comma_separated);

}  // namespace binocle::calib
