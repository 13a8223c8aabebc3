#include "binocle/calibration_job.hpp"

#include <cmath>

#include <opencv2/calib3d.hpp>
#include <spdlog/spdlog.h>

#include "binocle/camera_info.hpp"
#include "binocle/dataset.hpp"
#include "binocle/error.hpp"
#include "binocle/run_context.hpp"

namespace binocle {
namespace {
// The value among `values` whose to_string is j's text; else a json::type_error with `message`.
template <class E, size_t N>
E enum_from_json(const json& j, const E (&values)[N], const char* message) {
  using binocle::to_string;
  using binocle::calib::to_string;
  for (E c : values)
    if (j.is_string() && j.get<std::string>() == to_string(c)) return c;
  throw json::type_error::create(302, message, &j);
}
}  // namespace

void to_json(json& j, const DistortionModel& m) { j = to_string(m); }

void from_json(const json& j, DistortionModel& m) {
  const DistortionModel all[] = {DistortionModel::plumb_bob, DistortionModel::rational, DistortionModel::fisheye};
  m = enum_from_json(j, all, "model must be plumb_bob, rational or fisheye");
}

namespace calib {

void to_json(json& j, const Pattern& p) { j = to_string(p); }

void from_json(const json& j, Pattern& p) {
  const Pattern all[] = {Pattern::chessboard, Pattern::charuco, Pattern::circles};
  p = enum_from_json(j, all, "pattern must be chessboard, charuco or circles");
}

std::vector<std::string> split_names(const std::string& s) {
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

namespace {

void write_ros_pair(const fs::path& dir, const Rig& rig) {
  if (!rig.is_stereo()) throw_bad_input("", "ROS camera_info export needs a stereo rig");
  fs::create_directories(dir);
  write_text_atomically(dir / "left.yaml", ros_camera_info(rig, false, "left"));
  write_text_atomically(dir / "right.yaml", ros_camera_info(rig, true, "right"));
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

json run_board_job(const BoardJob& job, const CalibrateOptions& o) {
  Result res;
  std::vector<std::string> inputs;
  if (!job.left.empty()) {
    const auto left = list_images(job.left), right = list_images(job.right);
    for (const auto& p : left) inputs.push_back(p.string());
    for (const auto& p : right) inputs.push_back(p.string());
    Progress progress("detecting", left.size() + right.size());
    res = run_stereo(left, right, o, &progress);
  } else {
    const auto images = list_images(job.images);
    for (const auto& p : images) inputs.push_back(p.string());
    Progress progress("detecting", images.size());
    res = run_mono(images, o, &progress);
  }
  res.report["meta"] = meta_json(inputs);
  res.report["rig"] = job.output;
  log_summary(res.report);
  OutputBatch outputs;  // the rig, coverage, camera_info and report: all or none
  save_rig(job.output, res.rig, provenance().to_line());
  if (!job.coverage.empty()) write_image(job.coverage, res.coverage);
  if (!job.export_ros.empty()) write_ros_pair(job.export_ros, res.rig);
  write_json(job.report, res.report);
  outputs.commit();
  spdlog::info("wrote {}", job.output);
  return res.report;
}

json run_laser_job(const LaserJob& job, const LaserOptions& lo) {
  Rig rig = load_rig(job.rig);
  const auto images = list_images(job.images);
  std::vector<std::string> inputs{job.rig};
  for (const auto& p : images) inputs.push_back(p.string());
  Progress progress("laser", images.size());
  auto res = calibrate_laser(images, rig, lo, &progress);
  const cv::Vec4d& pl = res.fit.plane;
  cv::Mat row = (cv::Mat_<double>(1, 4) << pl[0], pl[1], pl[2], pl[3]);
  if (job.append && !rig.laser_planes.empty()) cv::vconcat(rig.laser_planes, row, rig.laser_planes);
  else rig.laser_planes = row;
  res.report["meta"] = meta_json(inputs);
  res.report["rig"] = job.output;
  spdlog::info("laser plane n = ({:.5f}, {:.5f}, {:.5f}), d = {:.3f}: {} of {} points within {} (RMS {:.3f}) "
               "over {} poses", pl[0], pl[1], pl[2], pl[3], res.fit.inliers, res.fit.points, lo.inlier_tol,
               res.fit.rms, res.report["poses"].get<int>());
  save_rig(job.output, rig, provenance().to_line());
  write_json(job.report, res.report);
  return res.report;
}

json import_ros_pair(const std::string& left_yaml, const std::string& right_yaml, const std::string& output) {
  const Rig rig = rig_from_ros_camera_info(load_ros_camera_info(left_yaml), load_ros_camera_info(right_yaml));
  save_rig(output, rig, provenance().to_line());
  cv::Vec3d rv;
  cv::Rodrigues(cv::Mat(rig.R), rv);
  json rep{{"format", "binocle.import_ros/1"},
           {"rig", output},
           {"image_size", {rig.image_size.width, rig.image_size.height}},
           {"distortion_model", to_string(rig.model)},
           {"baseline_mm", rig.baseline_mm()},
           {"rotation_deg", cv::norm(rv) * 180 / M_PI},
           {"T_mm", {rig.T[0], rig.T[1], rig.T[2]}},
           {"meta", meta_json({left_yaml, right_yaml})}};
  spdlog::info("wrote {}: baseline {:.3f} mm, rotation {:.4f} deg", output, rig.baseline_mm(),
               rep["rotation_deg"].get<double>());
  return rep;
}

void export_ros_pair(const std::string& rig_yaml, const std::string& dir) {
  const Rig rig = load_rig(rig_yaml);
  if (!rig.is_stereo() || !rig.has_rectification())
    throw_bad_input(rig_yaml, "export-ros needs a stereo rig with rectification (R1, R2, P1, P2, Q)");
  write_ros_pair(dir, rig);
}

}  // namespace calib
}  // namespace binocle
