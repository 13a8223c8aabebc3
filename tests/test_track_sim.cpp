// binocle-track (issue #9) on the simulator's moving_target scenes, against the truth JSON.
// The tracker runs in process on the pair rectified with the scene's rig, started from the
// projection of the box's front face in the segment's first frame.
//
// Like with like: the tracker's position is its reference point, the centre of the initial ROI at
// the robust depth of the face's features, carried along by the features. So the truth is the
// centre of the box's front face (the face towards the cameras, normal world -Z), derived from the
// truth box centre, its size and the rig pose (rig_pose_world); both in the left camera frame.
//
// Cost: 20 frames per segment at 1x1 supersampling (the 2x2 default-ish renders gave the same
// figures within 0.1 % / 0.1 deg on 30-frame segments, at three times the render time).
// Error vs the angle between motion and optical axis (seed 11, 20 frames, velocity from frame 8):
// the heading error grows with the angle (RMS 0.07 deg at 3 deg, 0.2 at 21, 0.6 at 45, 0.8 at 70),
// the speed error does not (1-2 % at 2.5 m, 0.2 % at 1 m); see the rows each test prints.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/rig.hpp"
#include "binocle/synth.hpp"
#include "binocle/tracking.hpp"
#include "testing.hpp"

using namespace binocle;
using binocle::testing::source_dir;

namespace {

constexpr double kDeg = 180 / CV_PI;

struct FaceTruth {
  cv::Vec3d center, velocity;       // left camera frame, mm and mm/s
  std::array<cv::Vec3d, 4> corners;
};

// The front face of the truth box `name` in the left camera frame.
FaceTruth front_face(const synth::RenderedFrame& fr, const std::string& name) {
  const json& pose = fr.record.at("rig_pose_world");  // world_from_left_camera
  // Rows of the world_from_camera rotation are the world axes in the camera frame.
  auto axis = [&](int r) { return cv::Vec3d(pose[r][0], pose[r][1], pose[r][2]); };
  const cv::Vec3d ex = axis(0), ey = axis(1), ez = axis(2);
  for (const auto& o : fr.truth.at("objects")) {
    if (o.at("name") != name) continue;
    const auto c = o.at("center_mm").get<std::vector<double>>();
    const auto s = o.at("size_mm").get<std::vector<double>>();
    const auto v = o.at("velocity_mm_s").get<std::vector<double>>();
    FaceTruth t;
    t.center = cv::Vec3d(c[0], c[1], c[2]) - 0.5 * s[2] * ez;
    t.velocity = cv::Vec3d(v[0], v[1], v[2]);
    int k = 0;
    for (double sx : {-0.5, 0.5})
      for (double sy : {-0.5, 0.5}) t.corners[size_t(k++)] = t.center + sx * s[0] * ex + sy * s[1] * ey;
    return t;
  }
  ADD_FAILURE() << "no object " << name << " in the truth of frame " << fr.name;
  return {};
}

// Projection into the rectified left image.
cv::Point2f rectified_px(const tracking::StereoGeometry& g, const cv::Vec3d& left) {
  const cv::Vec3d p = g.R1 * left;
  return {float(g.f_px * p[0] / p[2] + g.cx), float(g.f_px * p[1] / p[2] + g.cy)};
}

struct SegmentErrors {
  std::string scene;
  double angle_deg = 0;          // between the motion and the optical axis (truth, 3D)
  double range_from = 0, range_to = 0;
  double position_rms = 0;       // RMS over frames of |error| / range
  double speed_rms = 0;          // RMS over frames after warm-up of |speed error| / speed
  double heading_rms_deg = 0;    // RMS over frames after warm-up of the angle between velocities
  double heading_max_deg = 0, speed_max = 0;
  int frames = 0;
};

// Tracks frames [first, first + count) of a scene from the front face's ROI in frame `first`.
// Velocity errors count from frame `warmup` of the segment (the filter starts at rest).
SegmentErrors track_segment(const std::string& scene, int first, int count, int warmup = 8) {
  cv::setNumThreads(2);
  synth::SimOptions so;
  so.seed = 11;
  so.supersample = 1;
  const auto sim = synth::Simulator::from_file(source_dir() / "data/scenes" / (scene + ".yaml"), so);
  const Rig& rig = sim.rig();
  const auto geo = tracking::StereoGeometry::from_rig(rig);
  const RectifyMaps maps = make_rectify_maps(rig);
  std::optional<tracking::TargetTracker> tracker;
  SegmentErrors e;
  e.scene = scene;
  double sp = 0, ss = 0, sh = 0;
  int nv = 0;
  for (int i = 0; i < count; ++i) {
    const auto fr = sim.render(sim.default_state(first + i));
    const FaceTruth t = front_face(fr, "target");
    if (!tracker) {
      cv::Rect2f roi;
      std::vector<cv::Point2f> px;
      for (const auto& c : t.corners) px.push_back(rectified_px(geo, c));
      roi = cv::boundingRect(px);
      tracker.emplace(tracking::TrackOptions{}, geo, roi);
      const cv::Vec3d v = t.velocity;
      e.angle_deg = std::acos(std::min(1.0, -v[2] / cv::norm(v))) * kDeg;
      e.range_from = cv::norm(t.center);
    }
    tracking::FrameInput in;
    in.name = fr.name;
    in.t_s = fr.record.at("t").get<double>();
    rectify_pair(maps, fr.left, fr.right, in.left, in.right);
    const auto r = tracker->process(in);
    EXPECT_EQ(r.targets.size(), 1u) << fr.name;
    if (r.targets.empty() || !r.targets[0].position_mm) {
      ADD_FAILURE() << scene << " " << fr.name << ": no 3D position";
      continue;
    }
    const auto& st = r.targets[0];
    const double range = cv::norm(t.center);
    e.range_to = range;
    const double pe = cv::norm(*st.position_mm - t.center) / range;
    sp += pe * pe;
    ++e.frames;
    if (i >= warmup) {
      const cv::Vec3d v = *st.velocity_mm_s;
      const double se = std::abs(cv::norm(v) - cv::norm(t.velocity)) / cv::norm(t.velocity);
      const double he = std::acos(std::clamp(v.dot(t.velocity) / (cv::norm(v) * cv::norm(t.velocity)), -1.0, 1.0)) * kDeg;
      ss += se * se;
      sh += he * he;
      e.speed_max = std::max(e.speed_max, se);
      e.heading_max_deg = std::max(e.heading_max_deg, he);
      ++nv;
    }
  }
  e.position_rms = std::sqrt(sp / std::max(1, e.frames));
  e.speed_rms = std::sqrt(ss / std::max(1, nv));
  e.heading_rms_deg = std::sqrt(sh / std::max(1, nv));
  return e;
}

void print_row(const SegmentErrors& e) {
  std::printf("%-24s angle %5.1f deg  range %5.0f -> %5.0f mm  position RMS %5.2f %%  speed RMS %5.2f %% (max %5.2f)  "
              "heading RMS %5.2f deg (max %5.2f)\n",
              e.scene.c_str(), e.angle_deg, e.range_from, e.range_to, 100 * e.position_rms, 100 * e.speed_rms,
              100 * e.speed_max, e.heading_rms_deg, e.heading_max_deg);
  std::fflush(stdout);
}

// The acceptance figures.
void expect_acceptance(const SegmentErrors& e) {
  EXPECT_LE(e.position_rms, 0.01) << e.scene;
  EXPECT_LE(e.speed_rms, 0.05) << e.scene;
  EXPECT_LE(e.heading_rms_deg, 5.0) << e.scene;
}

}  // namespace

// Straight toward the cameras (3 deg from the optical axis: the mount pitch): far (2.5 m) and near
// (0.9 m) ends of the 0.8-2.5 m run.
TEST(TrackSim, StraightFar) {
  const auto e = track_segment("moving_target", 0, 20);
  print_row(e);
  expect_acceptance(e);
}

TEST(TrackSim, StraightNear) {
  const auto e = track_segment("moving_target", 275, 20);
  print_row(e);
  expect_acceptance(e);
}

TEST(TrackSim, DiagonalFar) {
  const auto e = track_segment("moving_target_diagonal", 0, 20);
  print_row(e);
  expect_acceptance(e);
}

TEST(TrackSim, DiagonalNear) {
  const auto e = track_segment("moving_target_diagonal", 275, 20);
  print_row(e);
  expect_acceptance(e);
}

TEST(TrackSim, Angle45) {
  const auto e = track_segment("moving_target_45", 0, 20);
  print_row(e);
  expect_acceptance(e);
}

TEST(TrackSim, Angle70) {
  const auto e = track_segment("moving_target_70", 0, 20);
  print_row(e);
  expect_acceptance(e);
}
