// The whole live pipeline in closed loop with the simulator: seed 002's scenarios.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>

#include "binocle/live_pipeline.hpp"
#include "binocle/sim_robot.hpp"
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

namespace {
// The corridor door in closed loop with the laser path: the scanner's aims steer the simulated
// servos; stripes are segmented by colour (no laser-off frames live). Supersample 1 keeps it quick.
struct LaserRun {
  std::vector<json> records;
  LiveSummary summary;
  Rig rig;
};
// supersample: the simulator's samples per pixel side (1 by default; the scenes' own is 3).
LaserRun run_corridor_door(int frames, double raster_step_deg, const std::string& scene = "corridor_door_approach",
                           const std::function<void(LivePipelineOptions&)>& tweak = {}, int supersample = 1) {
  SimulatedRobot robot(binocle::testing::source_dir() / "data/scenes" / (scene + ".yaml"), 1, 300, 45, supersample);
  LivePipelineOptions opt;
  opt.disparity.max_disp = 256;
  opt.lasers = true;
  opt.laser_mounts = robot.laser_mounts();
  opt.scan.focused_step_deg = raster_step_deg;  // the default 0.5 deg gives 25 raster lines
  opt.frame_interval_s = robot.frame_interval_s();  // lockstep: the stamps are wall time
  if (tweak) tweak(opt);
  LivePipeline pipeline(robot.rig(), opt);
  pipeline.set_laser_planes_source([&] { return robot.laser_planes(); });
  robot.actuators().aim_lasers(pipeline.aims());
  StereoCapture capture(robot.left_source(), robot.right_source(), 20.0);
  LiveOptions lo;
  lo.max_frames = frames;
  lo.stale_timeout_ms = 60000;
  LaserRun run;
  run.rig = robot.rig();
  run.summary = run_live_loop(
      capture,
      [&](const StereoPair& p, int64_t f) {
        json d = pipeline.process(p, f);
        // What the simulator actually rendered this frame with (the previous command).
        json applied = json::array();
        const json rendered = robot.last_record();
        for (const auto& L : rendered.at("lasers")) applied.push_back({L.at("pan_deg"), L.at("tilt_deg")});
        d["rendered_servo_deg"] = applied;
        // The pipeline's own plane model (mounts + angles) against the simulator's true planes.
        std::vector<LaserAim> aims;
        for (const auto& a : applied) aims.push_back({a[0].get<double>(), a[1].get<double>()});
        const auto model = laser_planes_for(opt.laser_mounts, aims), truth = robot.laser_planes();
        double err = model.size() == truth.size() ? 0.0 : 1e9;
        for (size_t k = 0; k < model.size() && k < truth.size(); ++k) err = std::max(err, cv::norm(model[k] - truth[k]));
        d["plane_model_error"] = err;
        // Where the simulated robot (left camera) stood for this frame, world mm.
        const cv::Vec3d t = robot.pose().translation();
        d["pose_mm"] = {t[0], t[1], t[2]};
        const cv::Matx33d Rw = robot.pose().rotation();
        d["pose_rotation"] = {Rw(0, 0), Rw(0, 1), Rw(0, 2), Rw(1, 0), Rw(1, 1), Rw(1, 2), Rw(2, 0), Rw(2, 1), Rw(2, 2)};
        return d;
      },
      robot.actuators(), [&](const json& r) { run.records.push_back(r); }, lo);
  return run;
}
}  // namespace

TEST(LiveSimLasers, DecisionRecordsSplitTheirTimeByStage) {
  const LaserRun r = run_corridor_door(3, 3.0);
  int decisions = 0;
  for (const auto& rec : r.records) {
    if (!rec.contains("process_ms")) continue;
    ++decisions;
    ASSERT_TRUE(rec.contains("stage_ms")) << rec.dump();
    double sum = 0;
    for (const char* stage : {"rectify", "disparity", "obstacles", "decide", "laser"}) {
      ASSERT_TRUE(rec["stage_ms"].contains(stage)) << stage << ": " << rec.dump();
      const double ms = rec["stage_ms"][stage].get<double>();
      EXPECT_GE(ms, 0.0) << stage;
      sum += ms;
    }
    // The stages are consecutive laps of one clock inside process_ms.
    EXPECT_LE(sum, rec["process_ms"].get<double>() + 1e-6);
    EXPECT_GT(sum, 0.5 * rec["process_ms"].get<double>());
  }
  EXPECT_EQ(decisions, 3);
}

TEST(LiveSimLasers, CorridorDoorPatrolHaltFocusedMeasured) {
  // Patrol while driving (a few frames), halt 2, a raster over the region (jamb edge to heading,
  // ±6 deg) in 3 deg steps, measured: 20 frames leave margin.
  const LaserRun r = run_corridor_door(20, 3.0);
  std::vector<std::string> modes;
  for (const auto& rec : r.records)
    if (rec.contains("scan")) modes.push_back(rec["scan"]["mode"]);
  std::string seq;
  for (const auto& rec : r.records)
    if (rec.contains("scan")) seq.append(rec["scan"]["mode"].get<std::string>()).append("/").append(rec["action"].get<std::string>()).append(" ");
  ASSERT_FALSE(modes.empty());
  EXPECT_EQ(modes.front(), "patrol") << seq;
  const auto halt = std::find(modes.begin(), modes.end(), "halt");
  const auto focused = std::find(modes.begin(), modes.end(), "focused");
  const auto measured = std::find(modes.begin(), modes.end(), "measured");
  ASSERT_NE(halt, modes.end()) << seq;
  ASSERT_NE(focused, modes.end()) << seq;
  ASSERT_NE(measured, modes.end()) << seq;
  EXPECT_LT(halt, focused);
  EXPECT_LT(focused, measured);
  for (size_t i = 0; i < r.records.size(); ++i) {
    const json& rec = r.records[i];
    if (!rec.contains("scan")) continue;
    const std::string m = rec["scan"]["mode"];
    // The robot stands while the scanner halts and rasters.
    if (m == "halt" || m == "focused") {
      EXPECT_EQ(rec["action"], "stop") << rec.dump();
      EXPECT_EQ(rec["reason"], "scan: " + m);
    }
    // Closed loop through the servos: what frame i+1 was rendered with is what frame i commanded.
    if (i + 1 < r.records.size() && r.records[i + 1].contains("rendered_servo_deg")) {
      const json& cmd = rec["servo_deg"];
      const json& got = r.records[i + 1]["rendered_servo_deg"];
      ASSERT_EQ(cmd.size(), got.size());
      for (size_t k = 0; k < cmd.size(); ++k) {
        EXPECT_NEAR(cmd[k][0].get<double>(), got[k][0].get<double>(), 1e-9);
        EXPECT_NEAR(cmd[k][1].get<double>(), got[k][1].get<double>(), 1e-9);
      }
    }
  }
  for (const auto& rec : r.records)
    if (rec.contains("plane_model_error")) {
      EXPECT_LT(rec["plane_model_error"].get<double>(), 1e-6);
    }
  // The focused raster moves the pan across the region of interest.
  std::vector<double> pans;  // the first raster
  for (size_t i = size_t(focused - modes.begin()); i < r.records.size() && modes[i] == "focused"; ++i)
    pans.push_back(r.records[i]["scan"]["pan_deg"]);
  ASSERT_GE(pans.size(), 3u);
  EXPECT_GT(pans.back() - pans.front(), 10.0);
  // The measurement ran on the raster's points.
  const json& m = r.records[size_t(measured - modes.begin())];
  EXPECT_GT(m["measured_points"].get<int>(), 100) << m.dump();
  EXPECT_TRUE(m.contains("door") && m.contains("step"));
  // The robot drove while patrolling and stood from HALT to MEASURED.
  EXPECT_EQ(r.records.front()["action"], "forward") << seq;
  EXPECT_EQ(m["action"], "forward") << m.dump();  // measured: the robot may move again
  std::cerr << "scan sequence: " << seq << "\nroi " << r.records[size_t(halt - modes.begin())]["scan"].dump()
            << "\nmeasured: door " << m["door"].dump() << " step " << m["step"].dump() << "\n";
}

// Issue #8's door scenario in closed loop, from corridor_door_centred (door 1.3 m ahead, the rig
// centred on the opening so both jambs stay in the stereo overlap): PATROL while driving halts on
// the jambs (an obstacle-like jump, its near side above the floor) once within 1.12 m; the raster
// (vertical fan panned across both jambs and the floor / riser, horizontal fan tilted over the
// jambs' lower 250 mm) measures the door and the step; door open and step traversable -> the robot
// drives toward the middle of the opening. Figures: gap within 5 % of 800 mm, step within 1 mm
// of 15 mm (the jamb thickness figure: CorridorDoorJambAndStepFigures, docs/results.md).
namespace {
// Truth for corridor_door_centred: the inner face's front corner (edge 0, world z 1090) or back
// edge (1, z 1110) of jamb 0 (x -400) or 1 (x 400) in the rectified left image at row v, seen from
// the record's pose.
double truth_edge_u(const Rig& rig, const json& rec, int jamb, int edge, double v) {
  cv::Mat r1, p1;
  rig.R1.convertTo(r1, CV_64F);
  rig.P1.convertTo(p1, CV_64F);
  const cv::Matx33d R1(r1.ptr<double>());
  cv::Matx33d Rw;
  for (int k = 0; k < 9; ++k) Rw.val[k] = rec["pose_rotation"][size_t(k)].get<double>();
  const cv::Vec3d t(rec["pose_mm"][0].get<double>(), rec["pose_mm"][1].get<double>(), rec["pose_mm"][2].get<double>());
  const double f = p1.at<double>(0, 0), cx = p1.at<double>(0, 2), cy = p1.at<double>(1, 2);
  double lo = 0, hi = 3000;  // the height of the edge point seen in row v (bisection)
  cv::Vec3d X;
  for (int it = 0; it < 60; ++it) {
    const double h = 0.5 * (lo + hi);
    X = R1 * (Rw.t() * (cv::Vec3d(jamb == 0 ? -400 : 400, h, edge == 0 ? 1090 : 1110) - t));
    ((cy + f * X[1] / X[2]) > v ? lo : hi) = h;
  }
  return cx + f * X[0] / X[2];
}

// The step check's moved corner of jamb 0 / 1 (door.odometry) against the truth's (world x -+400,
// z 1090), lateral and forward in the mount's floor frame; prints both, returns the distance (mm).
double corner_error_mm(const Rig& rig, const json& rec, int jamb) {
  const double p = rig.mount_pitch_deg.value_or(0.0) * M_PI / 180;
  const cv::Vec3d up(0, -std::cos(p), -std::sin(p));
  cv::Vec3d fwd = cv::Vec3d(0, 0, 1) - up * up[2];
  fwd *= 1.0 / cv::norm(fwd);
  const cv::Vec3d right = fwd.cross(up);
  cv::Matx33d Rw;
  for (int k = 0; k < 9; ++k) Rw.val[k] = rec["pose_rotation"][size_t(k)].get<double>();
  const cv::Vec3d t(rec["pose_mm"][0].get<double>(), rec["pose_mm"][1].get<double>(), rec["pose_mm"][2].get<double>());
  const cv::Vec3d X = Rw.t() * (cv::Vec3d(jamb ? 400 : -400, 0, 1090) - t);
  const json& o = rec["door"]["odometry"];
  const double lat = o["edge_lateral_mm"][size_t(jamb)].get<double>(), fw = o["front_mm"][size_t(jamb)].get<double>();
  std::printf("corner %d (%s): (%.2f, %.2f) mm, truth (%.2f, %.2f)\n", jamb,
              o["corners"][size_t(jamb)].get<std::string>().c_str(), lat, fw, X.dot(right), X.dot(fwd));
  return std::hypot(lat - X.dot(right), fw - X.dot(fwd));
}

// check_step: also the doorstep (from the first raster or the step check on the way).
// check_jambs: also the jambs' thickness (issue #8: 0.3 mm of 20 / 20 mm) from the step check:
// the first raster's door moved by dead reckoning, the jambs in that pose's mean left image.
void corridor_door_closed_loop(int frames, bool check_step, bool check_jambs = false, int supersample = 1) {
  const LaserRun r = run_corridor_door(frames, 2.5, "corridor_door_centred", [&](LivePipelineOptions& o) {
    o.scan.max_range_mm = 1120;          // halt where both jambs are still in the stereo overlap
    o.scan.focused_half_width_deg = 3;   // the vertical fan pans over the region (jamb edge to heading) ±3 deg
    o.maneuver.far_mm = 1000;            // drive straight on while patrolling toward the door
    o.laser_plane_mm = 5;                // set while chasing stereo ghosts; not re-checked at the default 15
    o.approach_frames = 8;               // then the step check, ~240 mm nearer
    o.jamb_nearer = true;                // the step check's door by dead reckoning (checked below)
    if (check_jambs) {
      o.scan.max_range_mm = 1400;  // halts at once, 1.29 m from the front faces (the raster's door)
      o.approach_frames = 6;       // the step check ~180 mm nearer, ~1.11 m (the jambs from there)
    }
  }, supersample);
  std::string seq;
  std::vector<std::string> modes;
  for (const auto& rec : r.records) {
    modes.push_back(rec.contains("scan") ? rec["scan"]["mode"].get<std::string>() : "");
    seq.append(modes.back()).append("/").append(rec["action"].get<std::string>()).append(" ");
  }
  const auto halt = std::find(modes.begin(), modes.end(), "halt");
  const auto focused = std::find(halt, modes.end(), "focused");
  const auto measured = std::find(focused, modes.end(), "measured");
  if (!check_jambs) {  // (check_jambs: halts at once)
    ASSERT_EQ(modes.front(), "patrol") << seq;
  }
  ASSERT_NE(halt, modes.end()) << seq;
  ASSERT_NE(focused, modes.end()) << seq;
  ASSERT_NE(measured, modes.end()) << seq;
  const size_t hi = size_t(halt - modes.begin()), mi = size_t(measured - modes.begin());
  if (!check_jambs) {
    EXPECT_EQ(r.records.front()["action"], "forward") << seq;
  }
  // The halt is on the door frame above the floor, not on a floor point: the region's near side
  // at the jambs' depth (their front faces at world z 1090) and above the floor (camera y 300 there).
  const json& h = r.records[hi];
  const double door_z = 1090 - h["pose_mm"][2].get<double>();
  EXPECT_NEAR(h["scan"]["roi_mm"][2].get<double>(), door_z, 120) << h.dump();
  EXPECT_LT(h["scan"]["roi_mm"][1].get<double>(), 300 - 30) << h.dump();
  // Measured: the door (open, gap within 5 % of 800 mm).
  const json& m = r.records[mi];
  std::cerr << "scan sequence: " << seq << "\nmeasured: door " << m["door"].dump() << " step " << m["step"].dump()
            << "\n";
  ASSERT_TRUE(m["door"].is_object()) << m.dump();
  EXPECT_TRUE(m["door"]["open"].get<bool>()) << m.dump();
  EXPECT_NEAR(m["door"]["gap_mm"].get<double>(), 800.0, 0.05 * 800.0) << m.dump();
  ASSERT_NE(m["action"], "stop") << m.dump();
  EXPECT_NE(m["reason"].get<std::string>().find("door: open"), std::string::npos) << m.dump();
  std::printf("first raster from %.0f mm (pose z %.0f): jambs %s\n", m["door"]["distance_mm"].get<double>(),
              m["pose_mm"][2].get<double>(), m["door"]["jamb_thickness_mm"].dump().c_str());
  if (check_jambs) {
    // The step check's record: the first raster's door moved by the commanded motion, its jambs
    // measured in the nearer pose's mean left image.
    size_t ji = mi + 1;
    while (ji < r.records.size() && modes[ji] != "measured") ++ji;
    ASSERT_LT(ji, r.records.size()) << seq;
    const json& j = r.records[ji];
    ASSERT_TRUE(j["door"].is_object()) << j.dump();
    const double moved = j["pose_mm"][2].get<double>() - m["pose_mm"][2].get<double>();
    std::printf("step check from %.0f mm (pose z %.0f; odometry %s, true %.1f mm): jambs %s\n%s\n",
                j["door"]["distance_mm"].get<double>(), j["pose_mm"][2].get<double>(),
                j["door"]["odometry"].dump().c_str(), moved, j["door"]["jamb_thickness_mm"].dump().c_str(),
                j["door"]["jamb_edges"].dump().c_str());
    for (int k = 0; k < 2; ++k) {
      const json& e = j["door"]["jamb_edges"][size_t(k)];
      if (!e.value("ok", false)) continue;
      const double v = e["v_px"].get<double>();
      auto at = [&](const char* which) {
        const json& l = e[which];
        return l["u_px"].get<double>() + l["du_dv"].get<double>() * (v - l["v0_px"].get<double>());
      };
      std::printf("jamb %d: front %+.4f back %+.4f px off the truth (face %.2f px)\n", k,
                  at("front") - truth_edge_u(r.rig, j, k, 0, v), at("back") - truth_edge_u(r.rig, j, k, 1, v),
                  truth_edge_u(r.rig, j, k, 1, v) - truth_edge_u(r.rig, j, k, 0, v));
    }
    for (int k = 0; k < 2; ++k) {
      EXPECT_EQ(j["door"]["odometry"]["corners"][size_t(k)], "stereo") << j.dump();
      EXPECT_LT(corner_error_mm(r.rig, j, k), 1.0) << "jamb " << k;
    }
    EXPECT_NEAR(j["door"]["odometry"]["forward_mm"].get<double>(), moved, 1.0) << j.dump();
    EXPECT_EQ(j["door"]["jamb_method"], "image") << j.dump();
    // The thickness: the mean of the approach's views and the standing fit.
    for (int k = 0; k < 2; ++k) EXPECT_GE(j["door"]["jamb_views"][size_t(k)]["views"].get<int>(), 4) << j.dump();
    // The cost: the moving approach frames' process_ms before the step check (with a jamb fit
    // each) and after it (without).
    double ms[2] = {0, 0};
    int n[2] = {0, 0};
    for (size_t i = mi + 1; i < r.records.size(); ++i)
      if (r.records[i].contains("approach") && r.records[i - 1]["action"] != "stop")
        ms[i > ji] += r.records[i]["process_ms"].get<double>(), ++n[i > ji];
    std::printf("jamb views %s; moving approach frames: %d with a jamb fit, %.0f ms each; %d without, %.0f ms\n",
                j["door"]["jamb_views"].dump().c_str(), n[0], n[0] ? ms[0] / n[0] : 0.0, n[1], n[1] ? ms[1] / n[1] : 0.0);
    EXPECT_NEAR(j["door"]["jamb_thickness_mm"][0].get<double>(), 20.0, 0.3) << j.dump();
    EXPECT_NEAR(j["door"]["jamb_thickness_mm"][1].get<double>(), 20.0, 0.3) << j.dump();
  }
  // The step (15 mm within 1 mm, traversable): from this raster or from the step check on the way.
  size_t si = mi;
  if (check_step) {
    while (si < r.records.size() && !(modes[si] == "measured" && r.records[si]["step"].is_object())) ++si;
    ASSERT_LT(si, r.records.size()) << seq;
    const json& s = r.records[si];
    std::cerr << "step from frame " << si << ": " << s["step"].dump() << "\n";
    if (s["door"].is_object() && s["door"].contains("odometry"))
      std::cerr << "door moved by " << s["door"]["odometry"].dump() << ", jambs " << s["door"]["jamb_thickness_mm"].dump()
                << " (" << s["door"]["jamb_method"] << ")\n";
    // The step check's door: the first raster's, moved by the commanded motion (dead reckoning),
    // against the simulated robot's motion (the robot heads along world z there, no turn yet).
    ASSERT_TRUE(s["door"].is_object() && s["door"].contains("odometry")) << s.dump();
    EXPECT_NEAR(s["door"]["odometry"]["forward_mm"].get<double>(),
                s["pose_mm"][2].get<double>() - m["pose_mm"][2].get<double>(), 1.0) << s.dump();
    EXPECT_NEAR(s["door"]["odometry"]["lateral_mm"].get<double>(),
                s["pose_mm"][0].get<double>() - m["pose_mm"][0].get<double>(), 1.0) << s.dump();
    for (int k = 0; k < 2; ++k) corner_error_mm(r.rig, s, k);
    EXPECT_NEAR(s["step"]["height_mm"].get<double>(), 15.0, 1.0) << s.dump();
    EXPECT_TRUE(s["step"]["traversable"].get<bool>());
  }
  // The robot drives toward the middle of the opening (world x 0, z 1100) whenever it may move.
  auto to_door = [&](const json& rec) {
    return std::hypot(rec["pose_mm"][0].get<double>() - 0.0, rec["pose_mm"][2].get<double>() - 1100.0);
  };
  ASSERT_GE(r.records.size(), std::max(si, mi) + 5) << seq;
  double last = to_door(m);
  int moving = 0;
  for (size_t i = mi + 1; i < r.records.size(); ++i) {
    const json& rec = r.records[i];
    if (!rec.contains("pose_mm")) continue;  // the loop's own final STOP record
    const double d = to_door(rec);
    if (r.records[i - 1]["action"] != "stop") {
      ++moving;
      EXPECT_LT(d, last - 20.0) << "frame " << i << " " << rec.dump();  // ~30 mm a frame (300 mm/s, 10 fps)
    }
    if (i > si && modes[i] == "patrol") {  // (the step check's raster stands)
      EXPECT_TRUE(rec.contains("approach")) << rec.dump();
      EXPECT_NE(rec["action"], "stop") << rec.dump();
    }
    last = d;
  }
  EXPECT_GE(moving, 5) << seq;
  std::printf("door gap %.1f mm; %.0f -> %.0f mm from the door centre\n", m["door"]["gap_mm"].get<double>(),
              to_door(m), last);
}
}  // namespace

// Patrol -> halt -> focused -> measured (door open, gap within 5 %) -> approached (30 frames).
TEST(LiveSimLasers, CorridorDoorMeasuredThenApproached) { corridor_door_closed_loop(30, false); }

// The step figure in closed loop (47 frames, supersample 1). The door raster from ~1.13 m finds
// no step: the vertical stripes cross the riser but the 60 mm tread gives ~4 points over ~20 mm,
// short of laser::analyze's plateau (5 points over >= 30 mm). The step check 8 frames (~240 mm)
// nearer does: its stripes cross the riser at Z ~850-870 mm with 6-13 tread points over 30-50 mm
// (it had found none: laser::analyze split the treads at neighbour height differences
// over 1.5 mm, stereo noise, and gave up on a stripe at its first short run). Measured: 15.03 mm
// (14.37 mm with the stripe's median floor height as the base: the fitted floor plane is tilted
// ~0.16 deg from the mount's, 0.5 mm over the ~150 mm to the tread), traversable
// (offline, the same stripes from 0.7-1.0 m give 14.85-15.06 mm,
// CorridorDoorStepHeightFromLasers). 47 frames: the step check's approach runs to the end.
TEST(LiveSimLasers, CorridorDoorStepInClosedLoop) { corridor_door_closed_loop(47, true); }

// Issue #8's jamb figure in closed loop by dead reckoning (corridor_door_centred, 40 frames, the
// scenes' 3 x 3 samples per pixel; 35-70 s): the robot halts at once, 1.29 m from the front faces;
// the raster's door is kept (from its horizontal fan, its corners triangulated from the raster's
// mean stereo images); 6 approach frames (commanded forward, turning right toward the opening's
// bearing) later the step check stands ~1.11 m away, and the kept door, moved by the commanded
// motion (laser::advance with the turn), places the fits in its mean left image and in each
// approach frame's left image (jamb_approach_views); the thickness is their mean.
// Measured: dead reckoning forward 179.96 / true 180.0 mm; kept corners within 0.6 mm of the truth
// ((-391.09, 1094.76) / (408.26, 1128.67) against (-390.92, 1094.16) / (408.34, 1128.75));
// thickness 20.07 / 19.94 mm from 6 views (the standing fit alone 20.38 / 20.52: its back edges
// +0.086 / -0.158 px off the truth). The step check 7 / 8 approach frames on (1.08 / 1.05 m):
// 20.02 / 19.97 and 20.06 / 19.95 mm.
// Before (all the fans' door, no stereo corners, one view): 47.50 / 59.98 mm at 1 x 1 samples (the
// door's inner faces 19 / 28 mm outward, beyond the fit's 3 px corner window). At 1 x 1 samples
// now: 20.35 / 19.63 mm (point-sampled pixels: the right corner's depth 2.4 mm off, the record's
// door from all the fans 846 mm wide, the kept one 802 mm).
TEST(LiveSimLasers, CorridorDoorJambsInClosedLoop) { corridor_door_closed_loop(40, false, true, 3); }

// laser::advance with a turn: the door's corners and middle shifted, then turned about the camera.
TEST(LiveSim, AdvanceMovesAndTurnsTheDoor) {
  laser::Result r;
  laser::Door d;
  d.edge_lateral_mm = {-400, 400};
  d.front_mm = {1000, std::numeric_limits<double>::quiet_NaN()};
  d.distance_mm = 1000;
  d.lateral_mm = 0;
  r.door = d;
  laser::advance(r, 100, 50, 90);  // 100 mm on, 50 mm right, then facing right
  // Relative (-450, 900) / (350, 900): turned right by 90 deg, ahead is +lateral, left is +forward.
  EXPECT_NEAR(r.door->edge_lateral_mm[0], -900, 1e-9);
  EXPECT_NEAR(r.door->front_mm[0], -450, 1e-9);
  EXPECT_NEAR(r.door->edge_lateral_mm[1], -900, 1e-9);  // NaN front: turned about distance_mm
  EXPECT_TRUE(std::isnan(r.door->front_mm[1]));
  EXPECT_NEAR(r.door->lateral_mm, -900, 1e-9);
  EXPECT_NEAR(r.door->distance_mm, -50, 1e-9);
  laser::advance(r, 0, 0, -90);  // turning back restores the shifted door
  EXPECT_NEAR(r.door->edge_lateral_mm[0], -450, 1e-9);
  EXPECT_NEAR(r.door->front_mm[0], 900, 1e-9);
  EXPECT_NEAR(r.door->distance_mm, 900, 1e-9);
}

// Issue #8 target, not met yet: measured figures and why in docs/results.md (LiveSimLasers.CorridorDoorJambAndStepFigures).
TEST(LiveSimLasers, CorridorDoorJambAndStepFigures) {
  BINOCLE_TARGET_NOT_MET("closed-loop jambs 20.85 / 19.04 mm for 20 / 20 and no step from 1.43 m, targets 0.3 mm and 1 mm");
  const LaserRun r = run_corridor_door(20, 3.0);
  const json* m = nullptr;
  for (const auto& rec : r.records)
    if (rec.contains("scan") && rec["scan"]["mode"] == "measured") {
      m = &rec;
      break;
    }
  ASSERT_NE(m, nullptr);
  ASSERT_TRUE((*m)["door"].is_object()) << m->dump();
  EXPECT_NEAR((*m)["door"]["jamb_thickness_mm"][0].get<double>(), 20.0, 0.3);
  EXPECT_NEAR((*m)["door"]["jamb_thickness_mm"][1].get<double>(), 20.0, 0.3);
  ASSERT_TRUE((*m)["step"].is_object()) << m->dump();
  EXPECT_NEAR((*m)["step"]["height_mm"].get<double>(), 15.0, 1.0);
  EXPECT_TRUE((*m)["step"]["traversable"].get<bool>());
}
