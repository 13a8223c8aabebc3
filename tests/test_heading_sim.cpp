// Corridor heading (issue #10) on the simulator's corridor scenes (data/scenes/corridor*.yaml):
// textured floor, walls and ceiling with baseboards, rails, a light strip and tile joints, the
// camera turning from -20 to +20 deg of yaw over the 9 frames. The estimator runs on the left raw
// image with the scene rig's intrinsics, distortion and mount pitch, as binocle-heading does.
//
// Truth heading: the yaw of the corridor axis (world +Z) relative to the camera's forward
// direction, both projected on the floor plane, positive when the corridor end is to the right
// (docs/formats.md), from each frame's rig_pose_world.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "binocle/heading.hpp"
#include "binocle/rig.hpp"
#include "binocle/synth.hpp"
#include "testing.hpp"

using namespace binocle;
using binocle::testing::source_dir;

namespace {

constexpr double kDeg = 180 / M_PI;

double truth_heading_deg(const json& record) {
  const json& M = record.at("rig_pose_world");  // world_from_left_camera: column 2 = optical axis
  const double fx = M[0][2], fz = M[2][2];
  return std::atan2(-fx, fz) * kDeg;
}

struct FrameHeading {
  double truth = 0, estimate = 0, confidence = 0;
  bool found = false;
};

// Renders every frame of `scene` (1x1 supersampling, fixed noise seed) and estimates the heading;
// `ignore_distortion` gives the estimator a distortion-free copy of the camera (the wrong way).
std::vector<FrameHeading> run_scene(const std::string& scene, bool ignore_distortion = false) {
  cv::setNumThreads(2);
  synth::SimOptions so;
  so.seed = 5;
  so.supersample = 1;
  const auto sim = synth::Simulator::from_file(source_dir() / "data/scenes" / (scene + ".yaml"), so);
  const Rig& rig = sim.rig();
  Camera cam = rig.left;
  if (ignore_distortion) cam.D = cv::Mat::zeros(cam.D.size(), cam.D.type());
  const HeadingEstimator est(cam, rig.model, rig.image_size, {}, rig.mount_pitch_deg.value_or(0));
  std::vector<FrameHeading> out;
  for (int i = 0; i < sim.frame_count(); ++i) {
    const auto fr = sim.render(sim.default_state(i));
    const HeadingResult r = est.estimate(fr.left);
    out.push_back({truth_heading_deg(fr.record), r.heading_deg, r.confidence, r.found});
    std::printf("%-20s%s truth %+6.2f deg  estimate %+7.3f  error %+6.3f  confidence %.2f%s\n", scene.c_str(),
                ignore_distortion ? " (no undistortion)" : "", out.back().truth, r.heading_deg,
                r.heading_deg - out.back().truth, r.confidence, r.found ? "" : " (not found)");
  }
  std::fflush(stdout);
  return out;
}

double max_error(const std::vector<FrameHeading>& v) {
  double e = 0;
  for (const auto& f : v) e = std::max(e, std::abs(f.estimate - f.truth));
  return e;
}

// The frames span the issue's -20..+20 deg.
void expect_full_sweep(const std::vector<FrameHeading>& v) {
  ASSERT_FALSE(v.empty());
  double lo = 1e9, hi = -1e9;
  for (const auto& f : v) {
    lo = std::min(lo, f.truth);
    hi = std::max(hi, f.truth);
  }
  EXPECT_NEAR(lo, -20, 1e-6);
  EXPECT_NEAR(hi, 20, 1e-6);
}

}  // namespace

// (a) Clean corridor: error <= 0.3 deg at every yaw, each a confident answer.
TEST(HeadingSim, CleanCorridorWithin0p3Degrees) {
  const auto v = run_scene("corridor");
  expect_full_sweep(v);
  for (const auto& f : v) {
    EXPECT_TRUE(f.found) << "truth " << f.truth << " confidence " << f.confidence;
    EXPECT_LE(std::abs(f.estimate - f.truth), 0.3) << "truth " << f.truth;
  }
}

// (b) Boxes cluttering the corridor: error <= 1 deg at every yaw. (Boxes hide much of the floor
// and walls at the ends of the sweep, so the confidence falls there; the point must still be right.)
TEST(HeadingSim, ClutteredCorridorWithin1Degree) {
  const auto v = run_scene("corridor_clutter");
  expect_full_sweep(v);
  for (const auto& f : v) {
    EXPECT_GT(f.confidence, 0) << "truth " << f.truth;
    EXPECT_LE(std::abs(f.estimate - f.truth), 1.0) << "truth " << f.truth;
  }
}

// (c) Strong barrel distortion handled: segments found on the undistorted image meet the clean
// figure, and beat fitting them as straight in the distorted image (distortion ignored). Radial
// distortion keeps lines through the principal point straight, so ignoring it biases a vanishing
// point near the centre only mildly: measured (1x1 supersampling, seed 5) 0.38 deg worst without
// undistortion (at -15 deg) against 0.07 deg with it (0.17 against 0.06 at 2x2 supersampling).
TEST(HeadingSim, DistortedLensUndistortedWithin0p3Degrees) {
  const auto v = run_scene("corridor_distorted");
  expect_full_sweep(v);
  for (const auto& f : v) {
    EXPECT_TRUE(f.found) << "truth " << f.truth << " confidence " << f.confidence;
    EXPECT_LE(std::abs(f.estimate - f.truth), 0.3) << "truth " << f.truth;
  }
  const auto wrong = run_scene("corridor_distorted", true);
  EXPECT_LT(max_error(v), max_error(wrong));
}

// End to end: binocle-synth renders the distorted corridor, binocle-heading reads its rig.yaml
// (intrinsics, distortion, mount pitch) and every record meets the clean figure against the
// truth from frames.jsonl.
TEST(HeadingSimCli, DistortedCorridorDatasetThroughTheTools) {
  using binocle::testing::parse_records;
  using binocle::testing::run_tool;
  binocle::testing::TempDir tmp;
  const std::string dir = (tmp / "corridor").string();
  auto r = run_tool("binocle-synth", {(source_dir() / "data/scenes/corridor_distorted.yaml").string(), "-o", dir,
                                      "--supersample", "1", "--seed", "5"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto frames = parse_records(r.out);
  r = run_tool("binocle-heading", {dir});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto records = parse_records(r.out);
  ASSERT_EQ(records.size(), frames.size());
  ASSERT_EQ(records.size(), 9u);
  std::ifstream in(fs::path(dir) / "frames.jsonl");
  std::string line;
  for (const auto& rec : records) {
    ASSERT_TRUE(std::getline(in, line));
    const double truth = truth_heading_deg(json::parse(line));
    EXPECT_TRUE(rec["heading"]["found"].get<bool>()) << rec["frame"];
    EXPECT_LE(std::abs(rec["heading"]["heading_deg"].get<double>() - truth), 0.3) << rec["frame"];
  }
}
