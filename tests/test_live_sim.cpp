// The whole live pipeline in closed loop with the simulator: seed 002's scenarios.
#include <gtest/gtest.h>

#include "binocle/live_pipeline.hpp"
#include "testing.hpp"

using namespace binocle;

namespace {
struct LiveRun {
  std::vector<json> records;
  LiveSummary summary;
};
LiveRun run_scene(const std::string& scene, int frames) {
  SimulatedRobot robot(binocle::testing::source_dir() / "data/scenes" / scene, 1);
  LivePipelineOptions opt;
  opt.disparity.max_disp = 256;  // down to 330 mm with this rig (f 700 px, B 120 mm)
  LivePipeline pipeline(robot.rig(), opt);
  StereoCapture capture(robot.left_source(), robot.right_source(), 20.0);
  LiveOptions lo;
  lo.max_frames = frames;
  lo.stale_timeout_ms = 60000;  // rendering is slow under sanitizers; staleness is tested elsewhere
  LiveRun run;
  run.summary = run_live_loop(
      capture, [&](const StereoPair& p, int64_t f) { return pipeline.process(p, f); }, robot.actuators(),
      [&](const json& r) { run.records.push_back(r); }, lo);
  return run;
}
}  // namespace

TEST(LiveSim, ObstacleSlightlyRightTurnsLeft) {
  const LiveRun r = run_scene("avoid_right_obstacle.yaml", 2);
  ASSERT_EQ(r.summary.frames, 2);
  EXPECT_EQ(r.records[0]["action"], "left") << r.records[0].dump();
}

TEST(LiveSim, ObstacleSlightlyLeftTurnsRight) {
  const LiveRun r = run_scene("avoid_left_obstacle.yaml", 2);
  ASSERT_EQ(r.summary.frames, 2);
  EXPECT_EQ(r.records[0]["action"], "right") << r.records[0].dump();
}

TEST(LiveSim, ObstacleCloserThanNearStops) {
  const LiveRun r = run_scene("avoid_stop.yaml", 2);
  ASSERT_EQ(r.summary.frames, 2);
  EXPECT_EQ(r.records[0]["action"], "stop") << r.records[0].dump();
}
