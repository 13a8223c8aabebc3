// binocle-calibrate: mono and stereo calibration from folders of board images.
#include <iostream>

#include <CLI/CLI.hpp>
#include <opencv2/calib3d.hpp>
#include <spdlog/spdlog.h>

#include "binocle/calibration.hpp"
#include "binocle/camera_info.hpp"
#include "common/tool.hpp"
#include "binocle/dataset.hpp"
#include "binocle/error.hpp"

using namespace binocle;

namespace {

struct Args {
  std::string left, right, images, output, report = "-", coverage, export_ros;
  std::string pattern = "chessboard", model = "plumb_bob", hold_out;
  bool dump_config = false;
  bool symmetric = false;
};

void add_board_flags(CLI::App* sub, Args& a, calib::CalibrateOptions& o) {
  sub->add_option("--pattern", a.pattern, "Board: chessboard, charuco or circles (asymmetric grid unless --symmetric)")
      ->check(CLI::IsMember({"chessboard", "charuco", "circles"}));
  sub->add_option("--cols", o.board.cols, "Inner corners per row (charuco: squares per row; circles: per row)")->required();
  sub->add_option("--rows", o.board.rows, "Inner corners per column (charuco: squares per column)")->required();
  sub->add_option("--square", o.board.square,
                  "Square side (circles: row pitch, half the spacing within a row of an asymmetric grid), mm; "
                  "1 = square units")
      ->required();
  sub->add_flag("--symmetric", a.symmetric, "Circles: a symmetric grid (default asymmetric)");
  sub->add_option("--marker", o.board.marker, "ChArUco marker side, mm (default 0.7 * square)");
  sub->add_option("--dict", o.board.dict, "ChArUco ArUco dictionary, e.g. DICT_4X4_50");
  sub->add_option("--model", a.model, "Distortion model: plumb_bob (5 coefficients), rational, fisheye")
      ->check(CLI::IsMember({"plumb_bob", "rational", "fisheye"}));
  sub->add_flag("--sector-based", o.detect.sector_based, "Chessboard: use the sector-based detector (slower)");
  sub->add_option("--subpix-blur", o.detect.subpix_blur_sigma,
                  "Chessboard: Gaussian sigma (px) of the image the sub-pixel refinement sees (0 = none)");
  sub->add_flag_callback("--no-saddle-fit", [&o] { o.detect.saddle_fit = false; },
                         "Chessboard, ChArUco: skip the final saddle-model fit of each corner (faster, less accurate)");
  sub->add_option("--threads", o.detect.threads, "Detection threads (0 = all cores)");
  sub->add_option("--outlier-k", o.outlier_k, "Reject views with RMS > median + k*1.4826*MAD (0 = keep all)");
  sub->add_option("--min-views", o.min_views, "Fewest usable views (exit 4 below)");
  sub->add_option("--hold-out", a.hold_out, "Comma-separated pair names held out and evaluated (e.g. 03,08,13)");
  sub->add_option("-o,--output", a.output, "Output rig YAML")->required();
  sub->add_option("--report", a.report, "Report JSON file ('-' = stdout, the default)");
  sub->add_option("--coverage", a.coverage, "Coverage picture (PNG) of the corners over the image");
  sub->add_flag("--dump-config", a.dump_config, "Print the effective options as JSON and exit");
}

void export_ros(const fs::path& dir, const Rig& rig) {
  if (!rig.is_stereo()) throw_bad_input("", "ROS camera_info export needs a stereo rig");
  fs::create_directories(dir);
  write_text_atomically(dir / "left.yaml", ros_camera_info(rig, false, "left"));
  write_text_atomically(dir / "right.yaml", ros_camera_info(rig, true, "right"));
}

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : s + ",") {
    if (c == ',') {
      if (!cur.empty()) out.push_back(cur);
      cur.clear();
    } else if (c != ' ') {
      cur += c;
    }
  }
  return out;
}

void log_summary(const json& r) {
  spdlog::info("RMS reprojection error {:.3f} px over {} views ({} rejected)", r.value("rms_px", 0.0),
               r["per_view"].size(), r["rejected_views"].size());
  if (r.contains("calibration_views")) {
    const json& c = r["calibration_views"];
    spdlog::info("calibration views: epipolar {:.3f} px RMS, transfer {:.3f} px RMS, corner spacing {:+.3f} %",
                 c["epipolar_rms_px"].get<double>(), c["transfer_rms_px"].get<double>(),
                 c["spacing_error_pct"].get<double>());
  }
  if (r.contains("held_out")) {
    const json& h = r["held_out"];
    spdlog::info("held-out views ({}): epipolar {:.3f} px RMS ({:.3f} mean), transfer {:.3f} px RMS, corner "
                 "spacing {:+.3f} %",
                 h["views"].get<int>(), h["epipolar_rms_px"].get<double>(), h["epipolar_mean_px"].get<double>(),
                 h["transfer_rms_px"].get<double>(), h["spacing_error_pct"].get<double>());
  }
  if (r.contains("uncertainty") && r["uncertainty"].contains("depth"))
    for (const auto& d : r["uncertainty"]["depth"])
      spdlog::info("depth uncertainty from calibration at {:.4g}: {:.3g} ({:.3f} %)", d["distance"].get<double>(),
                   d["sigma"].get<double>(), d["sigma_pct"].get<double>());
  for (const auto& w : r["warnings"]) spdlog::warn("{}", w.get<std::string>());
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
  Args a;
  calib::CalibrateOptions o;
  CLI::App* stereo = app.add_subcommand("stereo", "Calibrate a stereo pair (left/right images paired by name)");
  stereo->add_option("--left", a.left, "Left images: a directory or a glob")->required();
  stereo->add_option("--right", a.right, "Right images: a directory or a glob")->required();
  stereo->add_option("--alpha", o.alpha, "Rectification: 0 = only valid pixels, 1 = all pixels");
  stereo->add_option("--export-ros", a.export_ros, "Also write left.yaml/right.yaml (ROS camera_info) here");
  add_board_flags(stereo, a, o);
  CLI::App* mono = app.add_subcommand("mono", "Calibrate one camera");
  mono->add_option("--images", a.images, "Images: a directory or a glob")->required();
  add_board_flags(mono, a, o);

  calib::LaserOptions lo;
  std::string rig_in;
  bool append = false;
  CLI::App* laser = app.add_subcommand("laser", "Fit a laser plane from images of the laser line on the board");
  laser->add_option("--rig", rig_in, "Calibrated rig YAML (the left camera is used)")->required();
  laser->add_option("--images", a.images, "Images of the line on the board: a directory or a glob")->required();
  laser->add_option("--cols", lo.board.cols, "Inner corners per row")->required();
  laser->add_option("--rows", lo.board.rows, "Inner corners per column")->required();
  laser->add_option("--square", lo.board.square, "Square side, mm (the rig's unit)")->required();
  laser->add_option("--min-redness", lo.min_redness, "Laser pixel: R - max(G, B) at least this (8-bit)");
  laser->add_option("--inlier-tol", lo.inlier_tol, "RANSAC inlier distance to the plane, mm");
  laser->add_option("--seed", lo.seed, "RANSAC seed");
  laser->add_flag("--append", append, "Add the plane to the rig's laser_planes instead of replacing them");
  laser->add_option("-o,--output", a.output, "Output rig YAML (may be the input)")->required();
  laser->add_option("--report", a.report, "Report JSON file ('-' = stdout, the default)");
  laser->add_flag("--dump-config", a.dump_config, "Print the effective options as JSON and exit");

  std::string ros_left, ros_right, rig_path;
  CLI::App* import_ros = app.add_subcommand(
      "import-ros", "A rectified ROS camera_info pair (left.yaml right.yaml) -> rig.yaml, extrinsics from R and P");
  import_ros->add_option("left", ros_left, "Left camera_info YAML")->required();
  import_ros->add_option("right", ros_right, "Right camera_info YAML")->required();
  import_ros->add_option("-o,--output", a.output, "Output rig YAML")->required();
  CLI::App* export_ros_cmd =
      app.add_subcommand("export-ros", "rig.yaml -> DIR/left.yaml, DIR/right.yaml (ROS camera_info)");
  export_ros_cmd->add_option("rig", rig_path, "Stereo rig YAML with rectification")->required();
  export_ros_cmd->add_option("-o,--output", a.output, "Output directory")->required();

  return tool_main(app, argc, argv, [&] {
    if (import_ros->parsed()) {
      const Rig rig = rig_from_ros_camera_info(load_ros_camera_info(ros_left),
                                                      load_ros_camera_info(ros_right));
      save_rig(a.output, rig, provenance().to_line());
      const cv::Vec3d rv = [&] {
        cv::Vec3d v;
        cv::Rodrigues(cv::Mat(rig.R), v);
        return v;
      }();
      json rep{{"format", "binocle.import_ros/1"},
               {"rig", a.output},
               {"image_size", {rig.image_size.width, rig.image_size.height}},
               {"distortion_model", to_string(rig.model)},
               {"baseline_mm", rig.baseline_mm()},
               {"rotation_deg", cv::norm(rv) * 180 / M_PI},
               {"T_mm", {rig.T[0], rig.T[1], rig.T[2]}},
               {"meta", meta_json({ros_left, ros_right})}};
      std::cout << rep.dump() << "\n";
      spdlog::info("wrote {}: baseline {:.3f} mm, rotation {:.4f} deg", a.output, rig.baseline_mm(),
                   rep["rotation_deg"].get<double>());
      return 0;
    }
    if (export_ros_cmd->parsed()) {
      const Rig rig = load_rig(rig_path);
      if (!rig.is_stereo() || !rig.has_rectification())
        throw_bad_input(rig_path, "export-ros needs a stereo rig with rectification (R1, R2, P1, P2, Q)");
      export_ros(a.output, rig);
      return 0;
    }
    if (laser->parsed()) {
      std::string why;
      if (!lo.validate(&why)) throw Error(ExitCode::usage, "invalid option: " + why);
      if (a.dump_config) {
        std::cout << lo.to_json().dump(2) << "\n";
        return 0;
      }
      Rig rig = load_rig(rig_in);
      const auto images = list_images(a.images);
      std::vector<std::string> inputs{rig_in};
      for (const auto& p : images) inputs.push_back(p.string());
      Progress progress("laser", images.size());
      auto res = calib::calibrate_laser(images, rig, lo, &progress);
      const cv::Vec4d& pl = res.fit.plane;
      cv::Mat row = (cv::Mat_<double>(1, 4) << pl[0], pl[1], pl[2], pl[3]);
      if (append && !rig.laser_planes.empty()) cv::vconcat(rig.laser_planes, row, rig.laser_planes);
      else rig.laser_planes = row;
      res.report["meta"] = meta_json(inputs);
      res.report["rig"] = a.output;
      spdlog::info("laser plane n = ({:.5f}, {:.5f}, {:.5f}), d = {:.3f}: {} of {} points within {} (RMS {:.3f}) "
                   "over {} poses", pl[0], pl[1], pl[2], pl[3], res.fit.inliers, res.fit.points, lo.inlier_tol,
                   res.fit.rms, res.report["poses"].get<int>());
      save_rig(a.output, rig, provenance().to_line());
      write_json(a.report, res.report);
      return 0;
    }
    o.board.pattern = calib::pattern_from_string(a.pattern);
    o.board.asymmetric = !a.symmetric;
    o.model = distortion_model_from_string(a.model);
    o.hold_out = split(a.hold_out);
    std::string why;
    if (!o.validate(&why)) throw Error(ExitCode::usage, "invalid option: " + why);
    if (a.dump_config) {
      std::cout << o.to_json().dump(2) << "\n";
      return 0;
    }
    const bool is_stereo = stereo->parsed();
    calib::Result res;
    std::vector<std::string> inputs;
    if (is_stereo) {
      const auto left = list_images(a.left), right = list_images(a.right);
      for (const auto& p : left) inputs.push_back(p.string());
      for (const auto& p : right) inputs.push_back(p.string());
      Progress progress("detecting", left.size() + right.size());
      res = calib::run_stereo(left, right, o, &progress);
    } else {
      const auto images = list_images(a.images);
      for (const auto& p : images) inputs.push_back(p.string());
      Progress progress("detecting", images.size());
      res = calib::run_mono(images, o, &progress);
    }
    res.report["meta"] = meta_json(inputs);
    res.report["rig"] = a.output;
    log_summary(res.report);
    OutputBatch outputs;  // the rig, coverage, camera_info and report: all or none
    save_rig(a.output, res.rig, provenance().to_line());
    if (!a.coverage.empty()) write_image(a.coverage, res.coverage);
    if (!a.export_ros.empty()) export_ros(a.export_ros, res.rig);
    write_json(a.report, res.report);
    outputs.commit();
    spdlog::info("wrote {}", a.output);
    return 0;
  });
}
