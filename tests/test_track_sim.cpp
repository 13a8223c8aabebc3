// binocle-track (issue #9) on the simulator's moving_target scenes, against the truth JSON.
// The tracker runs in process on the pair rectified with the scene's rig, started from the
// projection of the box's front face in the segment's first frame.
//
// Like with like: the tracker's position is its reference point, the centre of the initial ROI at
// the robust depth of the face's features, carried along by the features. So the truth is the
// centre of the box's front face (the face towards the cameras, normal world -Z), derived from the
// truth box centre, its size and the rig pose (rig_pose_world); both in the left camera frame.
//
// Cost: 20-24 frames per segment (the --auto runs reuse the ROI runs' frames) at 1x1 supersampling;
// 2x2 gave the same figures within 0.3 % (speed) and 0.15 deg (heading) on 30-frame segments, at
// about three times the render time.
// Error vs the angle between motion and optical axis (seed 11, 20 frames, velocity from frame 8):
// the heading error grows with the angle (RMS 0.07 deg at 3 deg, 0.2 at 21, 0.6 at 45, 0.8 at 70),
// the speed error does not (1-2 % at 2.5 m, 0.2 % at 1 m); see the rows each test prints.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <map>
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
  int frames = 0, velocity_frames = 0;  // frames with a position, with a velocity error counted
  int first_seen = -1;                  // auto: frame where the target first appeared
};

// Sums of squared errors, folded into a SegmentErrors at the end.
struct ErrorSums {
  double position = 0, speed = 0, heading = 0;
  int velocities = 0;
  void add_position(SegmentErrors& e, double relative_error, double range) {
    position += relative_error * relative_error;
    e.range_to = range;
    ++e.frames;
  }
  void add_velocity(SegmentErrors& e, const cv::Vec3d& v, const cv::Vec3d& truth) {
    const double se = std::abs(cv::norm(v) - cv::norm(truth)) / cv::norm(truth);
    const double he = std::acos(std::clamp(v.dot(truth) / (cv::norm(v) * cv::norm(truth)), -1.0, 1.0)) * kDeg;
    speed += se * se;
    heading += he * he;
    e.speed_max = std::max(e.speed_max, se);
    e.heading_max_deg = std::max(e.heading_max_deg, he);
    ++velocities;
  }
  void finish(SegmentErrors& e) const {
    e.position_rms = std::sqrt(position / std::max(1, e.frames));
    e.velocity_frames = velocities;
    e.speed_rms = std::sqrt(speed / std::max(1, velocities));
    e.heading_rms_deg = std::sqrt(heading / std::max(1, velocities));
  }
};

// Frames [first, first + count) of a scene (1x1 supersampling, noise seed 11), rectified with the
// scene's rig, kept for the tests that share them (ROI and --auto runs of one scene).
struct Sequence {
  Rig rig;
  std::vector<synth::RenderedFrame> frames;  // left/right: the rectified pair; truth, record
};
const Sequence& rendered(const std::string& scene, int first, int count) {
  static std::map<std::string, Sequence> cache;
  const std::string key = scene + "/" + std::to_string(first) + "/" + std::to_string(count);
  if (auto it = cache.find(key); it != cache.end()) return it->second;
  cv::setNumThreads(2);
  synth::SimOptions so;
  so.seed = 11;
  so.supersample = 1;
  const auto sim = synth::Simulator::from_file(source_dir() / "data/scenes" / (scene + ".yaml"), so);
  Sequence seq{sim.rig(), {}};
  const RectifyMaps maps = make_rectify_maps(seq.rig);
  for (int i = 0; i < count; ++i) {
    const auto fr = sim.render(sim.default_state(first + i));
    synth::RenderedFrame kept;
    kept.name = fr.name;
    kept.truth = fr.truth;
    kept.record = fr.record;
    rectify_pair(maps, fr.left, fr.right, kept.left, kept.right);
    seq.frames.push_back(std::move(kept));
  }
  return cache.emplace(key, std::move(seq)).first->second;
}

// Tracks frames [first, first + count) of a scene from the front face's ROI in frame `first`.
// Velocity errors count from frame `warmup` of the segment (the filter starts at rest).
SegmentErrors track_segment(const std::string& scene, int first, int count, int warmup = 8) {
  const Sequence& seq = rendered(scene, first, count);
  const auto geo = tracking::StereoGeometry::from_rig(seq.rig);
  std::optional<tracking::TargetTracker> tracker;
  SegmentErrors e;
  e.scene = scene;
  ErrorSums sums;
  for (int i = 0; i < count; ++i) {
    const auto& fr = seq.frames[size_t(i)];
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
    in.left = fr.left;
    in.right = fr.right;
    const auto r = tracker->process(in);
    EXPECT_EQ(r.targets.size(), 1u) << fr.name;
    if (r.targets.empty() || !r.targets[0].position_mm) {
      ADD_FAILURE() << scene << " " << fr.name << ": no 3D position";
      continue;
    }
    const auto& st = r.targets[0];
    const double range = cv::norm(t.center);
    sums.add_position(e, cv::norm(*st.position_mm - t.center) / range, range);
    if (i >= warmup) sums.add_velocity(e, *st.velocity_mm_s, t.velocity);
  }
  sums.finish(e);
  return e;
}

// As track_segment, with no ROI: MovingObjectTracker finds the target as features moving against
// the static scene. Errors count from `warmup` frames after the target first appears. Its
// reference point is the median of its first members' 3D points, some body-fixed point of the box
// that the truth does not name; so the position error here is the drift of that point against the
// box's motion: |(p(t) - p(t0)) - (c(t) - c(t0))| / range, c the front face centre, t0 the first
// frame the target is seen.
SegmentErrors track_segment_auto(const std::string& scene, int first, int count, int warmup = 8) {
  const Sequence& seq = rendered(scene, first, count);
  const auto geo = tracking::StereoGeometry::from_rig(seq.rig);
  tracking::MovingObjectTracker tracker(tracking::TrackOptions{}, geo);
  SegmentErrors e;
  e.scene = scene + " (auto)";
  ErrorSums sums;
  int seen = 0, id = -1;
  cv::Vec3d p0, c0;
  for (int i = 0; i < count; ++i) {
    const auto& fr = seq.frames[size_t(i)];
    const FaceTruth t = front_face(fr, "target");
    if (i == 0) {
      e.angle_deg = std::acos(std::min(1.0, -t.velocity[2] / cv::norm(t.velocity))) * kDeg;
      e.range_from = cv::norm(t.center);
    }
    tracking::FrameInput in;
    in.name = fr.name;
    in.t_s = fr.record.at("t").get<double>();
    in.left = fr.left;
    in.right = fr.right;
    const auto r = tracker.process(in);
    const tracking::TargetState* st = nullptr;
    for (const auto& c : r.targets)
      if ((id < 0 && c.position_mm && (!st || c.points > st->points)) || c.id == id) st = &c;
    if (!st || !st->position_mm) continue;
    if (id < 0) {
      e.first_seen = first + i;
      p0 = *st->position_mm;
      c0 = t.center;
    }
    id = st->id;
    ++seen;
    const double range = cv::norm(t.center);
    sums.add_position(e, cv::norm((*st->position_mm - p0) - (t.center - c0)) / range, range);
    if (seen > warmup) sums.add_velocity(e, *st->velocity_mm_s, t.velocity);
  }
  sums.finish(e);
  return e;
}

void print_row(const SegmentErrors& e) {
  std::printf("%-24s angle %5.1f deg  range %5.0f -> %5.0f mm  position RMS %5.2f %%  speed RMS %5.2f %% (max %5.2f)  "
              "heading RMS %5.2f deg (max %5.2f)\n",
              e.scene.c_str(), e.angle_deg, e.range_from, e.range_to, 100 * e.position_rms, 100 * e.speed_rms,
              100 * e.speed_max, e.heading_rms_deg, e.heading_max_deg);
  if (e.first_seen >= 0) std::printf("%-24s target first found in frame %d\n", "", e.first_seen);
  std::fflush(stdout);
}

// The acceptance figures.
void expect_acceptance(const SegmentErrors& e) {
  EXPECT_GT(e.velocity_frames, 0) << e.scene << ": no frames to score";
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
  const auto e = track_segment("moving_target_45", 0, 24);
  print_row(e);
  expect_acceptance(e);
}

TEST(TrackSim, Angle70) {
  const auto e = track_segment("moving_target_70", 0, 24);
  print_row(e);
  expect_acceptance(e);
}

// --auto (no ROI): a crossing target is found within a few frames and meets the figures.
TEST(TrackSim, Auto45) {
  const auto e = track_segment_auto("moving_target_45", 0, 24);
  print_row(e);
  expect_acceptance(e);
}

TEST(TrackSim, Auto70) {
  const auto e = track_segment_auto("moving_target_70", 0, 24);
  print_row(e);
  expect_acceptance(e);
}

// Issue #9 target, not met yet: measured figures and why in docs/results.md (TrackSim.AutoDiagonalFar).
TEST(TrackSim, AutoDiagonalFar) {
  BINOCLE_TARGET_NOT_MET("--auto speed 10.7 % RMS on the far diagonal approach, target <= 5 %");
  const auto e = track_segment_auto("moving_target_diagonal", 0, 60);
  print_row(e);
  expect_acceptance(e);
}

// Issue #9 target, not met yet: measured figures and why in docs/results.md (TrackSim.AutoStraightNear).
TEST(TrackSim, AutoStraightNear) {
  BINOCLE_TARGET_NOT_MET("--auto splits a target coming straight at the camera into 2-6 short-lived targets");
  const auto e = track_segment_auto("moving_target", 260, 40);
  print_row(e);
  expect_acceptance(e);
}
