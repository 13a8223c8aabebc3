// Seed 004's four-laser scanner through the tools: binocle-synth renders mono_laser, binocle-stripes
// triangulates the stripes on their laser planes, binocle-measure finds the obstacles as
// displacements of each laser line from its tunnel face. Checked against the scene's truth boxes.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>

#include "binocle/error.hpp"
#include "binocle/io.hpp"
#include "binocle/laser_scanner.hpp"
#include "binocle/stripes_job.hpp"
#include "binocle/synth.hpp"
#include "binocle/triangulation.hpp"
#include "testing.hpp"

using namespace binocle;
using binocle::testing::parse_records;
using binocle::testing::run_tool;
using binocle::testing::TempDir;

namespace {

fs::path scene() { return binocle::testing::source_dir() / "data/scenes/mono_laser.yaml"; }

struct Scan {
  std::vector<json> records;  // binocle-measure's, one per frame
  std::vector<json> truth;    // the frames' truth
};

// Frames [0, frames) through binocle-synth | binocle-stripes | binocle-measure.
const Scan& scan(int frames) {
  static std::map<int, Scan> cache;
  auto it = cache.find(frames);
  if (it != cache.end()) return it->second;
  TempDir tmp;
  const fs::path data = tmp / "mono";
  auto r = run_tool("binocle-synth", {scene().string(), "-o", data.string(), "--frames", std::to_string(frames)});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  r = run_tool("binocle-stripes", {data.string(), "-o", (tmp / "stripes.jsonl").string()});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  r = run_tool("binocle-measure", {"-", "--rig", (data / "rig.yaml").string()}, binocle::testing::read_text(tmp / "stripes.jsonl"));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  Scan s;
  s.records = parse_records(r.out);
  for (const auto& rec : s.records)
    s.truth.push_back(json::parse(binocle::testing::read_text(data / "truth" / (rec["frame"].get<std::string>() + ".json"))));
  return cache[frames] = std::move(s);
}

struct Match {
  std::string name;
  double truth_distance = 0, distance_error = 0, width_error = 0;
  bool found = false;
};

// Each truth box: the reported obstacle whose centroid is laterally nearest (within its width + 10 mm)
// and nearest in depth; the rest of the reported obstacles must be one of the boxes.
std::vector<Match> match(const json& rec, const json& truth, int* false_obstacles) {
  std::vector<Match> out;
  std::vector<bool> used(rec["obstacles"].size(), false);
  for (const auto& t : truth["objects"]) {
    const std::string name = t["name"];
    if (name.rfind("obstacle_", 0) != 0) continue;
    Match m;
    m.name = name;
    m.truth_distance = t["distance_mm"].get<double>();
    const double tx = t["center_mm"][0].get<double>(), tw = t["width_mm"].get<double>(), td = t["distance_mm"].get<double>();
    double best = 1e18;
    for (size_t i = 0; i < rec["obstacles"].size(); ++i) {
      const json& o = rec["obstacles"][i];
      const double dx = std::abs(o["centroid_mm"][0].get<double>() - tx);
      if (dx > tw / 2 + 10) continue;
      used[i] = true;
      const double e = std::abs(o["distance_mm"].get<double>() - td);
      if (e < best) {
        best = e;
        m.found = true;
        m.distance_error = o["distance_mm"].get<double>() - td;
        m.width_error = o["width_mm"].get<double>() - tw;
      }
    }
    out.push_back(m);
  }
  *false_obstacles = 0;
  for (bool u : used) *false_obstacles += !u;
  return out;
}

void check_frames(const std::vector<int>& frames, bool widths) {
  const Scan& s = scan(frames.back() + 1);
  ASSERT_EQ(int(s.records.size()), frames.back() + 1);
  for (int f : frames) {
    const json& rec = s.records[size_t(f)];
    EXPECT_EQ(rec["analysis"], "scanner");
    int false_obstacles = 0;
    const auto ms = match(rec, s.truth[size_t(f)], &false_obstacles);
    ASSERT_EQ(ms.size(), 4u);
    EXPECT_EQ(false_obstacles, 0) << "frame " << f << ": " << rec["obstacles"].dump();
    for (const auto& m : ms) {
      std::printf("  frame %d %s at %.0f mm: %s, distance error %+.3f mm, width error %+.3f mm\n", f, m.name.c_str(),
                  m.truth_distance, m.found ? "found" : "MISSED", m.distance_error, m.width_error);
      // The issue's range (80-130 mm): nearer, the floor laser passes over the 50 mm boxes' front
      // edge and lights their top face, so their front is not seen.
      if (m.truth_distance < 80 - 1e-6 || m.truth_distance > 130 + 1e-6) continue;
      ASSERT_TRUE(m.found) << "frame " << f << " " << m.name;
      EXPECT_LE(std::abs(m.distance_error), 0.3) << "frame " << f << " " << m.name;  // issue #5/#6: 0.3 mm
      if (widths) {
        EXPECT_LE(std::abs(m.width_error), 0.2) << "frame " << f << " " << m.name;  // issue #5: 0.2 mm
      }
    }
  }
}

}  // namespace

// Every stripe goes to the laser whose plane lit it: with crossed lasers every ray meets several
// planes in the depth range, the wrong ones within 11-31 mm of the camera (triangulate_mono).
TEST(ScannerMono, StripesGetTheirOwnLaserPlane) {
  const auto sim = synth::Simulator::from_file(scene(), 7);
  for (int frame : {0, 5}) {
    const auto f = sim.render(sim.default_state(frame));
    StripesFrame in;
    in.name = f.name, in.left = f.left, in.left_off = f.left_off;
    in.planes = planes_from_record(f.record);
    StripesJobOptions o;
    o.stripes.segmentation = Segmentation::difference;
    const auto r = run_stripes_frame(&sim.rig(), in, o);
    int checked = 0, right = 0;
    for (size_t i = 0; i < r.left.stripes.size(); ++i) {
      std::map<int, int> votes;  // the truth laser of the stripe's pixels (nearest truth point within 1 px)
      for (const auto& p : r.left.stripes[i].points) {
        double best = 1.0;
        int laser = -1;
        for (const auto& ts : f.truth["stripes"])
          for (const auto& q : ts["points"]) {
            const double d = std::hypot(q[0].get<double>() - p.u, q[1].get<double>() - p.v);
            if (d < best) best = d, laser = ts["laser"];
          }
        if (laser >= 0) ++votes[laser];
      }
      if (votes.empty()) continue;
      int truth = votes.begin()->first;
      for (const auto& [l, n] : votes)
        if (n > votes[truth]) truth = l;
      if (votes[truth] < 0.9 * double(r.left.stripes[i].points.size())) continue;  // a stripe joining two lasers
      ++checked;
      right += r.mono.plane_of_stripe[i] == truth;
      EXPECT_EQ(r.mono.plane_of_stripe[i], truth) << "frame " << frame << " stripe " << r.left.stripes[i].id;
    }
    EXPECT_GE(checked, 8) << "frame " << frame;
    std::printf("  frame %d: %d of %d stripes on their own laser plane\n", frame, right, checked);
  }
}

// Every box in the issue's 80-130 mm range found, distance within 0.3 mm, no other obstacle (walls,
// ceiling, tunnel corners), frames 0-5 (the robot advancing 5 mm a frame). Measured: 17 boxes in
// range, distance errors within -0.075 ... +0.025 mm.
TEST(ScannerMono, ToolsFindEveryBoxWithinTheDistanceTarget) { check_frames({0, 1, 2, 3, 4, 5}, false); }

// Frame 1 (10, 30, 50 mm boxes in range). Measured width errors: +0.024, +0.076, -0.121 mm.
TEST(ScannerMono, ToolsMeasureWidthsWithinTheTarget) { check_frames({1}, true); }

// Widths on frames 0-5 (17 boxes in range), the issue's 0.2 mm. Measured: errors within -0.184
// (frame 1, 50 mm box) ... +0.153 mm (frame 3, 50 mm box); before: 13 of 17, out were frame 0's
// 50 mm box +0.352 (its ends' 3D points took the depth of the last 8 points; now the end's ray
// meets the front's line), frame 2's 50 mm box -2.709 (one edge at an interior front point: the
// stripe's dim last points are the front's too) and frame 5's -43.6 mm (a fitted line through
// two boxes' fronts cut the front in two). The scene's noise seed matters: binocle-synth --seed 1..8
// gave 118 of 136 in-range boxes within 0.2 mm (worst 0.884 mm, all misses but one on the 50 mm
// box, whose free ends at 0.7 mm/px take light past them: test_stripes_sim's stripe-end test).
TEST(ScannerMono, ToolsMeasureEveryFrameAsTheRobotAdvances) { check_frames({0, 1, 2, 3, 4, 5}, true); }

TEST(ScannerMono, BadRecordsAreOneLine) {
  EXPECT_THROW(laser::scan_stripes_from_json(json{{"points3d", json::array()}}, "x.json"), Error);
  EXPECT_THROW(laser::planes_from_json(json{{"laser_planes", {{1, 2, 3}}}}, "x.json"), Error);
  // No points: no faces, no obstacles (a valid, empty result).
  const auto r = laser::analyze_scanner({}, {}, std::nullopt);
  EXPECT_TRUE(r.obstacles.empty());
}

// Through the tool: a malformed mono record is one line naming the record and the field, exit 3,
// nothing on stdout; a mono record without points is a valid empty result.
TEST(ScannerMono, MeasureCliBadAndEmptyMonoRecords) {
  const std::string bad = R"({"mode":"mono","stripes":[{"id":0,"laser":0}],"points3d":[[1,2]],"laser_planes":[[0,1,0,5]]})";
  auto r = run_tool("binocle-measure", {"-"}, bad + "\n");
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
  EXPECT_NE(r.err.find("stdin line 1"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("points3d[0]"), std::string::npos) << r.err;
  const std::string planes = R"({"mode":"mono","stripes":[],"points3d":[],"laser_planes":[[0,1]]})";
  r = run_tool("binocle-measure", {"-"}, planes + "\n");
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("laser_planes[0]"), std::string::npos) << r.err;
  const std::string empty = R"({"mode":"mono","stripes":[],"points3d":[],"laser_planes":[]})";
  r = run_tool("binocle-measure", {"-"}, empty + "\n");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto recs = parse_records(r.out);
  ASSERT_EQ(recs.size(), 1u);
  EXPECT_EQ(recs[0]["analysis"], "scanner");
  EXPECT_TRUE(recs[0]["obstacles"].empty());
}
