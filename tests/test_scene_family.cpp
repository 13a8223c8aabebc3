// Scene families (issue #20): draws are deterministic, inside their ranges, honour the family's
// constraints, are recorded in scene_drawn.yaml, re-render alone, and bad ranges are exit 3.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <regex>
#include <set>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>

#include "binocle/scene_family.hpp"
#include "binocle/synth.hpp"
#include "testing.hpp"

using namespace binocle;
using binocle::testing::run_tool;
using binocle::testing::TempDir;

namespace {

fs::path write(const TempDir& dir, const std::string& name, const std::string& text) {
  const fs::path p = dir / name;
  std::ofstream(p) << text;
  return p;
}

const std::string kSmallFamily = R"(%YAML:1.0
---
name: small
frames: 1
vars:
  z: { uniform: [ 900.0, 1500.0 ] }
rig:
  image_width: 96
  image_height: 72
  left: { fx: 90.0, fy: 90.0, cx: 47.5, cy: 35.5 }
  baseline_mm: { uniform: [ 80.0, 120.0 ] }
  sensor: { noise_sigma: { uniform: [ 0.5, 4.0 ] } }
  mount_height_mm: 300.0
  mount_pitch_deg: 8.0
render: { supersample: 1 }
materials:
  - { name: floor, type: texture, albedo: { uniform: [ 0.1, 0.9 ] }, seed: { int: [ 1, 9999 ] } }
  - { name: box, type: { choice: [ texture, plain ] }, albedo: 0.5 }
objects:
  - { kind: floor, name: floor, material: floor }
  - { kind: wall, name: back, material: floor, from_mm: [ -3000.0, { var: z, offset: 2000.0 } ], to_mm: [ 3000.0, { var: z, offset: 2000.0 } ], height_mm: 2000.0 }
  - repeat: { int: [ 1, 4 ] }
    item: { kind: box, name: b, material: box, on_floor: 1, center_mm: [ { uniform: [ -600.0, 600.0 ] }, 0.0, { uniform: [ 900.0, 2500.0 ] } ], size_mm: [ { uniform: [ 50.0, 400.0 ] }, { uniform: [ 100.0, 300.0 ] }, 200.0 ], yaw_deg: { uniform: [ -45.0, 45.0 ] } }
  - { kind: box, name: touching, material: box, center_mm: [ 0.0, 0.0, 0.0 ], size_mm: [ 150.0, 150.0, 150.0 ], beside_previous: 0.0 }
  - repeat: 3
    item: { kind: quad, name: joint, material: box, center_mm: [ 0.0, 1.0, { sequence: [ 500.0, 250.0 ] } ], size_mm: [ 500.0, 10.0 ], pitch_deg: 90.0 }
draw: { separate: { kinds: [ box ], gap_mm: 50.0 }, visible: { kinds: [ box ], margin_px: 10.0 } }
)";

}  // namespace

TEST(SceneFamily, SameIndexSameSceneOtherIndexOther) {
  TempDir dir;
  const fs::path f = write(dir, "f.yaml", kSmallFamily);
  const auto a = synth::draw_scene(f, 5), b = synth::draw_scene(f, 5), c = synth::draw_scene(f, 6);
  EXPECT_EQ(a.yaml, b.yaml);
  EXPECT_NE(a.yaml, c.yaml);
  EXPECT_TRUE(synth::is_family(f));
  EXPECT_FALSE(synth::is_family(binocle::testing::source_dir() / "data" / "scenes" / "boxes.yaml"));
}

TEST(SceneFamily, DrawsStayInTheirRangesAndAreRecorded) {
  TempDir dir;
  const fs::path f = write(dir, "f.yaml", kSmallFamily);
  std::set<int> counts;
  for (uint64_t k = 0; k < 40; ++k) {
    const auto d = synth::draw_scene(f, k);
    const double z = d.values.at("vars.z").get<double>();
    EXPECT_GE(z, 900.0);
    EXPECT_LE(z, 1500.0);
    const int n = d.values.at("objects[2].repeat").get<int>();
    counts.insert(n);
    EXPECT_GE(n, 1);
    EXPECT_LE(n, 4);
    for (int i = 0; i < n; ++i) {
      const std::string p = "objects[2]#" + std::to_string(i);
      const double w = d.values.at(p + ".size_mm[0]").get<double>(), yaw = d.values.at(p + ".yaw_deg").get<double>();
      EXPECT_GE(w, 50.0);
      EXPECT_LE(w, 400.0);
      EXPECT_LE(std::abs(yaw), 45.0);
      // the drawn value is what the scene holds, and the header comment records it
      EXPECT_NE(d.yaml.find("name: \"b_" + std::to_string(i) + "\""), std::string::npos);
      EXPECT_NE(d.yaml.find("#   " + p + ".size_mm[0] = "), std::string::npos);
    }
    const auto albedo = d.values.at("materials[0].albedo").get<double>();
    EXPECT_GE(albedo, 0.1);
    EXPECT_LE(albedo, 0.9);
    // sequence: joints at 500, 750, 1000 mm
    EXPECT_NE(d.yaml.find("center_mm: [ 0.0, 1.0, 1000.0 ]"), std::string::npos);
  }
  EXPECT_EQ(counts.size(), 4u) << "1..4 boxes over 40 draws";
}

// Boxes rest on the floor, keep their 50 mm gap (the touching pair excepted: it shares a face),
// and the touching box stands against the previous box's +X face with its yaw.
TEST(SceneFamily, PlacementAndConstraintsHold) {
  TempDir dir;
  const fs::path f = write(dir, "f.yaml", kSmallFamily);
  for (uint64_t k = 0; k < 20; ++k) {
    const auto d = synth::draw_scene(f, k);
    const int n = d.values.at("objects[2].repeat").get<int>();
    const fs::path p = dir / ("d" + std::to_string(k) + ".yaml");
    std::ofstream(p) << d.yaml;
    const auto sim = synth::Simulator::from_file(p);
    const auto truth = sim.render(sim.default_state(0)).truth;
    std::vector<json> boxes;
    for (const auto& o : truth["objects"])
      if (o["kind"] == "box") boxes.push_back(o);
    ASSERT_EQ(int(boxes.size()), n + 1);
    // the touching box: its centre is (w_prev + w) / 2 from the previous box's along that box's x axis
    const std::regex box_re(R"re(kind: "box", name: "([a-z_0-9]+)", material: "box", center_mm: \[ ([-0-9.e+]+), ([-0-9.e+]+), ([-0-9.e+]+) \], size_mm: \[ ([-0-9.e+]+), ([-0-9.e+]+), ([-0-9.e+]+) \], yaw_deg: ([-0-9.e+]+))re");
    std::vector<std::array<double, 7>> b;
    for (auto it = std::sregex_iterator(d.yaml.begin(), d.yaml.end(), box_re); it != std::sregex_iterator(); ++it) {
      std::array<double, 7> v{};
      for (int i = 0; i < 7; ++i) v[size_t(i)] = std::stod((*it)[i + 2]);
      b.push_back(v);
    }
    ASSERT_EQ(int(b.size()), n + 1) << d.yaml;
    for (const auto& v : b) EXPECT_NEAR(v[1], v[4] / 2, 1e-9) << "on the floor";
    const auto& prev = b[size_t(n - 1)];
    const auto& t = b[size_t(n)];
    const double yaw = prev[6] * CV_PI / 180;
    EXPECT_NEAR(t[6], prev[6], 1e-12);
    EXPECT_NEAR(t[0] - prev[0], (prev[3] + t[3]) / 2 * std::cos(yaw), 1e-6);
    EXPECT_NEAR(t[2] - prev[2], -(prev[3] + t[3]) / 2 * std::sin(yaw), 1e-6);
    // separation: the centres of two non-touching boxes are farther apart than their half
    // diagonals' floor of a 50 mm gap (a necessary condition of the rectangle test)
    for (size_t i = 0; i + 1 < b.size(); ++i)
      for (size_t j = i + 1; j < b.size(); ++j) {
        if (i == size_t(n - 1) && j == size_t(n)) continue;
        const double dx = b[i][0] - b[j][0], dz = b[i][2] - b[j][2];
        const double ri = std::min(b[i][3], b[i][5]) / 2, rj = std::min(b[j][3], b[j][5]) / 2;
        EXPECT_GT(std::hypot(dx, dz), ri + rj + 50) << "boxes " << i << " and " << j << " of draw " << k;
      }
    // visibility: every box centre projects into the image (10 px margin)
    for (const auto& o : boxes) {
      const auto c = o["center_mm"];
      const auto uv = sim.project(0, {cv::Point3d(c[0].get<double>(), c[1].get<double>(), c[2].get<double>())});
      EXPECT_GT(uv[0].x, -12);
      EXPECT_LT(uv[0].x, 96 + 12);
    }
  }
}

TEST(SceneFamily, EveryShippedFamilyDrawsAndParses) {
  TempDir dir;
  int families = 0;
  for (const auto& e : fs::directory_iterator(binocle::testing::source_dir() / "data" / "families")) {
    if (e.path().extension() != ".yaml") continue;
    ++families;
    EXPECT_TRUE(synth::is_family(e.path())) << e.path();
    for (uint64_t k = 0; k < 2; ++k) {
      const auto d = synth::draw_scene(e.path(), k);
      const fs::path p = dir / (e.path().stem().string() + std::to_string(k) + ".yaml");
      std::ofstream(p) << d.yaml;
      EXPECT_NO_THROW(synth::Simulator::from_file(p)) << p;
      EXPECT_GT(d.values.size(), 5u) << p;
    }
  }
  EXPECT_GE(families, 7);
}

// The same draw gives the same images at any thread count, and the written scene_drawn.yaml
// re-renders them alone.
TEST(SceneFamily, DrawRendersTheSameAtAnyThreadCountAndReRendersAlone) {
  TempDir dir;
  const fs::path f = write(dir, "f.yaml", kSmallFamily);
  const int threads = cv::getNumThreads();
  cv::setNumThreads(1);
  auto r1 = run_tool("binocle-synth", {f.string(), "--draw", "3", "-o", (dir / "one").string()});
  cv::setNumThreads(threads);
  ASSERT_EQ(r1.exit_code, 0) << r1.err;
  const auto sim = synth::Simulator::from_file(dir / "one" / "scene_drawn.yaml", 3);
  cv::setNumThreads(1);
  const auto a = sim.render(sim.default_state(0));
  cv::setNumThreads(2);
  const auto b = sim.render(sim.default_state(0));
  cv::setNumThreads(threads);
  EXPECT_EQ(cv::norm(a.left, b.left, cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(a.right, b.right, cv::NORM_INF), 0);
  const cv::Mat written = cv::imread((dir / "one" / "left" / "000000.png").string(), cv::IMREAD_COLOR);
  EXPECT_EQ(cv::norm(a.left, written, cv::NORM_INF), 0) << "the draw's noise seed is its index";
  auto r2 = run_tool("binocle-synth", {(dir / "one" / "scene_drawn.yaml").string(), "--seed", "3", "-o",
                                       (dir / "two").string()});
  ASSERT_EQ(r2.exit_code, 0) << r2.err;
  EXPECT_EQ(binocle::testing::read_text(dir / "one" / "right" / "000000.png"),
            binocle::testing::read_text(dir / "two" / "right" / "000000.png"));
}

TEST(SceneFamily, BadRangesAreExit3NamingTheKey) {
  TempDir dir;
  struct Case {
    std::string from, to, key;
  };
  const std::vector<Case> cases = {
      {"uniform: [ 50.0, 400.0 ]", "uniform: [ 400.0, 50.0 ]", "objects[2]#0.size_mm[0]"},
      {"uniform: [ 50.0, 400.0 ]", "uniform: [ -50.0, 400.0 ]", "size_mm"},
      {"int: [ 1, 4 ]", "int: [ 1.5, 4 ]", "objects[2].repeat"},
      {"choice: [ texture, plain ]", "choice: [ ]", "materials[1].type"},
      {"{ var: z, offset: 2000.0 }", "{ var: nothere }", "objects[1].from_mm[1]"},
      {"uniform: [ 80.0, 120.0 ]", "uniform: [ 80.0 ]", "rig.baseline_mm"},
  };
  for (const auto& c : cases) {
    std::string text = kSmallFamily;
    const size_t at = text.find(c.from);
    ASSERT_NE(at, std::string::npos) << c.from;
    text.replace(at, c.from.size(), c.to);
    const fs::path f = write(dir, "bad.yaml", text);
    const fs::path out = dir / "out";
    const auto r = run_tool("binocle-synth", {f.string(), "--draw", "1", "-o", out.string()});
    EXPECT_EQ(r.exit_code, 3) << c.to << "\n" << r.err;
    EXPECT_NE(r.err.find(f.string()), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(c.key), std::string::npos) << c.to << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_FALSE(fs::exists(out)) << c.to;
  }
}

TEST(SceneFamily, AFamilyWithoutDrawIsAUsageError) {
  TempDir dir;
  const fs::path f = write(dir, "f.yaml", kSmallFamily);
  const auto r = run_tool("binocle-synth", {f.string(), "-o", (dir / "out").string()});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("--draw"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "out"));
}

TEST(SceneFamily, ConstraintsThatCannotHoldAreExit3) {
  TempDir dir;
  std::string text = kSmallFamily;
  text.replace(text.find("margin_px: 10.0"), 15, "margin_px: -1000.0");
  text.replace(text.find("draw: {"), 7, "draw: { attempts: 5,");
  const fs::path f = write(dir, "f.yaml", text);
  const auto r = run_tool("binocle-synth", {f.string(), "--draw", "1", "-o", (dir / "out").string()});
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("5 attempts"), std::string::npos) << r.err;
}
