// binocle-calibrate: mono and stereo calibration from folders of board images.
#include <map>

#include <CLI/CLI.hpp>

#include "binocle/calibration_job.hpp"
#include "binocle/error.hpp"
#include "common/tool.hpp"

using namespace binocle;

namespace {

void add_board_flags(CLI::App* sub, calib::BoardJob& job, calib::CalibrateOptions& o, ConfigFlags& cfg) {
  const std::map<std::string, calib::Pattern> patterns{
      {"chessboard", calib::Pattern::chessboard}, {"charuco", calib::Pattern::charuco}, {"circles", calib::Pattern::circles}};
  sub->add_option("--pattern", o.board.pattern, "Board: chessboard, charuco or circles (asymmetric grid unless --symmetric)")
      ->transform(CLI::CheckedTransformer(patterns));
  sub->add_option("--cols", o.board.cols, "Inner corners per row (charuco: squares per row; circles: per row)")->required();
  sub->add_option("--rows", o.board.rows, "Inner corners per column (charuco: squares per column)")->required();
  sub->add_option("--square", o.board.square,
                  "Square side (circles: row pitch, half the spacing within a row of an asymmetric grid), mm; "
                  "1 = square units")
      ->required();
  sub->add_flag_callback("--symmetric", [&o] { o.board.asymmetric = false; }, "Circles: a symmetric grid (default asymmetric)");
  sub->add_option("--marker", o.board.marker, "ChArUco marker side, mm (default 0.7 * square)");
  sub->add_option("--dict", o.board.dict, "ChArUco ArUco dictionary, e.g. DICT_4X4_50");
  const std::map<std::string, DistortionModel> models{
      {"plumb_bob", DistortionModel::plumb_bob}, {"rational", DistortionModel::rational}, {"fisheye", DistortionModel::fisheye}};
  sub->add_option("--model", o.model, "Distortion model: plumb_bob (5 coefficients), rational, fisheye")
      ->transform(CLI::CheckedTransformer(models));
  sub->add_flag("--sector-based", o.detect.sector_based, "Chessboard: use the sector-based detector (slower)");
  sub->add_option("--subpix-blur", o.detect.subpix_blur_sigma,
                  "Chessboard: Gaussian sigma (px) of the image the sub-pixel refinement sees (0 = none)");
  sub->add_flag_callback("--no-saddle-fit", [&o] { o.detect.saddle_fit = false; },
                         "Chessboard, ChArUco: skip the final saddle-model fit of each corner (faster, less accurate)");
  sub->add_option("--threads", o.detect.threads, "Detection threads (0 = all cores)");
  sub->add_option("--outlier-k", o.outlier_k, "Reject views with RMS > median + k*1.4826*MAD (0 = keep all)");
  sub->add_option("--min-views", o.min_views, "Fewest usable views (exit 4 below)");
  sub->add_option_function<std::string>(
      "--hold-out", [&o](const std::string& names) { o.hold_out = calib::split_names(names); },
      "Comma-separated pair names held out and evaluated (e.g. 03,08,13)");
  sub->add_option("-o,--output", job.output, "Output rig YAML")->required();
  sub->add_option("--report", job.report, "Report JSON file ('-' = stdout, the default)");
  sub->add_option("--coverage", job.coverage, "Coverage picture (PNG) of the corners over the image");
  add_config_flags(*sub, cfg);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "Calibrates one camera or a stereo pair from images of a board and writes a rig YAML with\n"
      "the rectification, plus a JSON report (docs/formats.md#binocle-calibrate).\n\n"
      "Example (the opencv-doc chessboards, 9x6 inner corners, square size unknown):\n"
      "  D=/usr/share/doc/opencv-doc/examples/data\n"
      "  binocle-calibrate stereo --left \"$D/left??.jpg\" --right \"$D/right??.jpg\" \\\n"
      "      --cols 9 --rows 6 --square 1 --hold-out 03,08,13 -o rig.yaml --report report.json\n"
      "  binocle-calibrate mono --images \"$D/left??.jpg\" --cols 9 --rows 6 --square 1 -o cam.yaml\n"
      "  binocle-calibrate laser --rig rig.yaml --images laser/ --cols 9 --rows 6 --square 25 -o rig.yaml\n"
      "  binocle-calibrate import-ros left.yaml right.yaml -o rig.yaml   # ROS camera_info pair -> rig\n"
      "  binocle-calibrate export-ros rig.yaml -o ros/                  # rig -> ros/left.yaml, ros/right.yaml",
      "binocle-calibrate"};
  add_common_flags(app);
  app.require_subcommand(1);
  ConfigFlags cfg;
  calib::BoardJob job;
  calib::CalibrateOptions o;
  CLI::App* stereo = app.add_subcommand("stereo", "Calibrate a stereo pair (left/right images paired by name)");
  stereo->add_option("--left", job.left, "Left images: a directory or a glob")->required();
  stereo->add_option("--right", job.right, "Right images: a directory or a glob")->required();
  stereo->add_option("--alpha", o.alpha, "Rectification: 0 = only valid pixels, 1 = all pixels");
  stereo->add_option("--export-ros", job.export_ros, "Also write left.yaml/right.yaml (ROS camera_info) here");
  add_board_flags(stereo, job, o, cfg);
  CLI::App* mono = app.add_subcommand("mono", "Calibrate one camera");
  mono->add_option("--images", job.images, "Images: a directory or a glob")->required();
  add_board_flags(mono, job, o, cfg);

  calib::LaserOptions lo;
  calib::LaserJob lj;
  CLI::App* laser = app.add_subcommand("laser", "Fit a laser plane from images of the laser line on the board");
  laser->add_option("--rig", lj.rig, "Calibrated rig YAML (the left camera is used)")->required();
  laser->add_option("--images", lj.images, "Images of the line on the board: a directory or a glob")->required();
  laser->add_option("--cols", lo.board.cols, "Inner corners per row")->required();
  laser->add_option("--rows", lo.board.rows, "Inner corners per column")->required();
  laser->add_option("--square", lo.board.square, "Square side, mm (the rig's unit)")->required();
  laser->add_option("--min-redness", lo.min_redness, "Laser pixel: R - max(G, B) at least this (8-bit)");
  laser->add_option("--inlier-tol", lo.inlier_tol, "RANSAC inlier distance to the plane, mm");
  laser->add_option("--seed", lo.seed, "RANSAC seed");
  laser->add_flag("--append", lj.append, "Add the plane to the rig's laser_planes instead of replacing them");
  laser->add_option("-o,--output", lj.output, "Output rig YAML (may be the input)")->required();
  laser->add_option("--report", lj.report, "Report JSON file ('-' = stdout, the default)");
  add_config_flags(*laser, cfg);

  std::string ros_left, ros_right, rig_path, output;
  CLI::App* import_ros = app.add_subcommand(
      "import-ros", "A rectified ROS camera_info pair (left.yaml right.yaml) -> rig.yaml, extrinsics from R and P");
  import_ros->add_option("left", ros_left, "Left camera_info YAML")->required();
  import_ros->add_option("right", ros_right, "Right camera_info YAML")->required();
  import_ros->add_option("-o,--output", output, "Output rig YAML")->required();
  CLI::App* export_ros_cmd =
      app.add_subcommand("export-ros", "rig.yaml -> DIR/left.yaml, DIR/right.yaml (ROS camera_info)");
  export_ros_cmd->add_option("rig", rig_path, "Stereo rig YAML with rectification")->required();
  export_ros_cmd->add_option("-o,--output", output, "Output directory")->required();

  return tool_main(app, argc, argv, [&] {
    if (import_ros->parsed()) {
      write_stdout(calib::import_ros_pair(ros_left, ros_right, output).dump() + "\n");
      return 0;
    }
    if (export_ros_cmd->parsed()) {
      calib::export_ros_pair(rig_path, output);
      return 0;
    }
    std::string why;
    if (laser->parsed()) {
      apply_config(app, cfg, json(lo), [&](const json& j) { lo = j.get<calib::LaserOptions>(); });
      if (!lo.validate(&why)) throw Error(ExitCode::usage, "invalid option: " + why);
      if (cfg.dump) write_stdout(json(lo).dump(2) + "\n");
      else calib::run_laser_job(lj, lo);
      return 0;
    }
    apply_config(app, cfg, json(o), [&](const json& j) { o = j.get<calib::CalibrateOptions>(); });
    if (!o.validate(&why)) throw Error(ExitCode::usage, "invalid option: " + why);
    if (cfg.dump) write_stdout(json(o).dump(2) + "\n");
    else calib::run_board_job(job, o);
    return 0;
  });
}
