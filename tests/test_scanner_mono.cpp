// Seed 004's four-laser scanner through the tools: binocle-synth renders mono_laser, binocle-stripes
// triangulates the stripes on their laser planes, binocle-measure finds the obstacles as
// displacements of each laser line from its tunnel face. Checked against the scene's truth boxes.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>

#include <opencv2/core/utility.hpp>

#include "binocle/error.hpp"
#include "binocle/io.hpp"
#include "binocle/obstacles.hpp"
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
  json obstacle;  // the matched record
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
        m.obstacle = o;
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

// The tools' path through the library (binocle-stripes' record, binocle-measure's scanner) for one
// noise seed: every in-range box's width error per frame. With BINOCLE_TEST_DUMP, each box edge's
// stripe end against the truth edge projected into the image (px along the stripe).
struct WidthCase {
  int seed = 0, frame = 0;
  std::string name;
  double truth_distance = 0, width = 0, truth_width = 0;
  bool found = false;
  std::string ends;  // diagnostics: the edges' kinds and stripe ends against the truth
};

std::vector<WidthCase> lib_widths(uint64_t seed, const std::vector<int>& frames) {
  cv::setNumThreads(1);
  const auto sim = synth::Simulator::from_file(scene(), seed);
  const auto floor = obstacles::floor_from_mount(sim.rig());
  std::vector<WidthCase> out;
  for (const int frame : frames) {
    const auto f = sim.render(sim.default_state(frame));
    StripesFrame in;
    in.name = f.name, in.left = f.left, in.left_off = f.left_off;
    in.planes = planes_from_record(f.record);
    const auto r = run_stripes_frame(&sim.rig(), in, StripesJobOptions{});
    const json rec = json::parse(r.record.dump());  // as binocle-measure reads it
    const auto s = laser::analyze_scanner(laser::scan_stripes_from_json(rec, "record"), laser::planes_from_json(rec, "record"),
                                          floor);
    const json out_rec = {{"obstacles", s.to_json()["obstacles"]}};
    int false_obstacles = 0;
    for (const auto& m : match(out_rec, f.truth, &false_obstacles)) {
      if (m.truth_distance < 80 - 1e-6 || m.truth_distance > 130 + 1e-6) continue;
      WidthCase c;
      c.seed = int(seed), c.frame = frame, c.name = m.name, c.truth_distance = m.truth_distance, c.found = m.found;
      for (const auto& t : f.truth["objects"])
        if (t["name"] == m.name) c.truth_width = t["width_mm"].get<double>();
      c.width = c.truth_width + m.width_error;
      if (m.found) c.ends = m.obstacle["width_edges"].dump();
      if (!getenv("BINOCLE_TEST_DUMP")) {
        out.push_back(c);
        continue;
      }
      // The box's edges against the stripe ends on its front.
      for (const auto& t : f.truth["objects"]) {
        if (t["name"] != m.name) continue;
        const double cx = t["center_mm"][0].get<double>(), w = t["width_mm"].get<double>(), z = t["distance_mm"].get<double>();
        double px_only = 0;
        int px_n = 0;
        for (size_t i = 0; i < r.left.stripes.size(); ++i) {
          const int l = r.mono.plane_of_stripe[i];
          if (l < 0) continue;
          int on_front = 0;
          for (const auto& p : r.mono.points3d)
            on_front += int(p[3]) == r.left.stripes[i].id && std::abs(p[2] - z) < 1.5 && std::abs(p[0] - cx) < w / 2;
          if (on_front < 3) continue;
          for (int e = 0; e < 2; ++e) {
            const double x = e == 0 ? cx - w / 2 : cx + w / 2;
            const cv::Vec4d& pl = in.planes[size_t(l)];
            const cv::Point3d X(x, (pl[3] - pl[0] * x - pl[2] * z) / pl[1], z);
            const auto uv = sim.project(0, {X});
            const auto& st = r.left.stripes[i];
            const double end = e == 0 ? st.end_lo : st.end_hi;
            char buf[200];
            std::snprintf(buf, sizeof buf, " | laser %d stripe %d edge %d: end %.3f px (truth %.3f, %+.3f px; points %.0f..%.0f, peak %.0f)",
                          l, st.id, e, end, uv[0].x, end - uv[0].x, st.points.front().u, st.points.back().u,
                          st.points[st.points.size() / 2].peak);
            c.ends += buf;
            // The end's ray at the true depth: the width error of the pixel ends alone.
            const cv::Point3d q = r.mono.stripe_ends[i][size_t(e)];
            if (std::isfinite(q.x)) px_only += (e == 0 ? -1 : 1) * (q.x / q.z * z - x);
            ++px_n;
          }
        }
        char buf[80];
        std::snprintf(buf, sizeof buf, " | ends at the true depth: %+.3f mm (%d ends)", px_only, px_n);
        c.ends += buf;
      }
      out.push_back(c);
    }
  }
  return out;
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

// Frame 1 (10, 30, 50 mm boxes in range). Measured width errors: +0.052, +0.050, -0.005 mm
// (before the stripe ends took the laser-off image's edges: +0.024, +0.076, -0.121 mm).
TEST(ScannerMono, ToolsMeasureWidthsWithinTheTarget) { check_frames({1}, true); }

// Widths on frames 0-5 (17 boxes in range), the issue's 0.2 mm. Measured: errors within -0.095
// (frame 2, 50 mm box) ... +0.114 mm (frame 0, 50 mm box); before the off-image edges: -0.184 ...
// +0.153 mm; before that: 13 of 17, out were frame 0's
// 50 mm box +0.352 (its ends' 3D points took the depth of the last 8 points; now the end's ray
// meets the front's line), frame 2's 50 mm box -2.709 (one edge at an interior front point: the
// stripe's dim last points are the front's too) and frame 5's -43.6 mm (a fitted line through
// two boxes' fronts cut the front in two). Other noise seeds: WidthsWithinTheTargetOnOtherNoiseSeeds.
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

// The issue's width target on other sensor-noise seeds (binocle-synth --seed N), through the tools'
// library path (lib_widths): every in-range box of frames 0-5 within 0.2 mm. Seeds 1-2 by default;
// BINOCLE_SEEDS=1,2,...,8 runs others (BINOCLE_TEST_DUMP=1 adds each edge's stripe end against the
// projected truth edge). Measured, seeds 1-8 (136 in-range boxes): 136 within 0.2 mm, worst 0.160 mm
// (seed 0: 17 of 17, worst 0.120 mm). Before the stripe ends took the laser-off image's step edges
// (StripeOptions::end_edge_px), the front took its face's direction unless its tilt is significant,
// and an end was checked against the front's outermost point: 118 of 136, worst 0.884 mm
// (per seed 1-8: 15, 16, 14, 14, 15, 12, 17, 15 of 17), 17 of the 18 misses the 50 mm box. The
// stripe ends of the 10/30/50 mm boxes' fronts (256, seeds 1-8) against the projected truth edges:
// RMS 0.159 -> 0.072 px, max 1.39 -> 0.30 px; the front's direction (the 30/50 mm boxes' width error
// left with the ends at their true depth): RMS 0.102 -> 0.079 mm.
TEST(ScannerMono, WidthsWithinTheTargetOnOtherNoiseSeeds) {
  const char* env = getenv("BINOCLE_SEEDS");
  const char* list = env ? env : "1,2";
  std::vector<uint64_t> seeds;
  for (const char* c = list; *c; ++c)
    if (c == list || c[-1] == ',') seeds.push_back(std::strtoull(c, nullptr, 10));
  int total = 0, ok = 0;
  double worst = 0;
  for (const auto seed : seeds) {
    int n = 0, k = 0;
    for (const auto& c : lib_widths(seed, {0, 1, 2, 3, 4, 5})) {
      const double e = c.width - c.truth_width;
      ++n, k += c.found && std::abs(e) <= 0.2;
      if (c.found) worst = std::max(worst, std::abs(e));
      std::printf("  seed %d frame %d %s at %.0f mm: width %.3f mm (truth %.0f, error %+.3f)%s\n", c.seed, c.frame, c.name.c_str(),
                  c.truth_distance, c.width, c.truth_width, e, c.ends.c_str());
      ASSERT_TRUE(c.found) << "seed " << c.seed << " frame " << c.frame << " " << c.name;
      EXPECT_LE(std::abs(e), 0.2) << "seed " << c.seed << " frame " << c.frame << " " << c.name;  // issue #5: 0.2 mm
    }
    std::printf("  seed %d: %d of %d in-range boxes within 0.2 mm\n", int(seed), k, n);
    EXPECT_GE(n, 17) << "seed " << seed;  // frames 0-5: 17 boxes in the 80-130 mm range
    total += n, ok += k;
  }
  std::printf("  all: %d of %d within 0.2 mm, worst %.3f mm\n", ok, total, worst);
}
