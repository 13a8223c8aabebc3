// binocle::laser against seed 000's Table 3 and analytic door-frame / doorstep point sets.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>

#include "binocle/error.hpp"
#include "binocle/jamb_edges.hpp"
#include "binocle/laser_measure.hpp"
#include "binocle/rig.hpp"
#include "testing.hpp"

using namespace binocle;
using binocle::testing::run_tool;
using binocle::testing::TempDir;

namespace {

// A door frame in a corridor wall, seen by a level camera at the origin (camera frame, mm):
// wall at Z = 1500, jambs 60 mm wide with their front faces 20 mm proud (Z 1480..1500), the
// opening |X| < 450. Horizontal laser stripes at several heights sample, densely as in seed 000's
// focused raster scan (0.25 mm along the jambs' inner faces), the wall, the jamb fronts, the inner
// faces and, through the opening, a far room (open) or a door panel at Z = 1520 (closed).
// right_inner = false: no band sees the right jamb's inner face.
std::vector<laser::LaserPoint> door_points(bool open, double noise_mm, uint64_t seed, bool right_inner = true) {
  cv::RNG rng(seed);
  std::vector<laser::LaserPoint> pts;
  int stripe = 0;
  for (double y = -400; y <= 400; y += 50, ++stripe) {
    auto add = [&](double x, double z) {
      pts.push_back({cv::Vec3d(x + rng.gaussian(noise_mm), y + rng.gaussian(noise_mm), z + rng.gaussian(noise_mm)),
                     stripe});
    };
    for (double x = -1000; x < -510; x += 5) add(x, 1500);
    for (double x = -510; x <= -450; x += 2) add(x, 1480);
    for (double z = 1480; z <= 1500; z += 0.25) add(-450, z);
    if (open) {
      for (double x = -1100; x <= 1100; x += 10) add(x, 4000);
    } else {
      for (double x = -440; x <= 440; x += 5) add(x, 1520);
    }
    if (right_inner)
      for (double z = 1500; z >= 1480; z -= 0.25) add(450, z);
    for (double x = 450; x <= 510; x += 2) add(x, 1480);
    for (double x = 512; x < 1000; x += 5) add(x, 1500);
  }
  return pts;
}

// Two vertical laser stripes (X = +-100) running forward over the floor (camera 400 mm above it,
// level) and over a threshold `step` mm high between Z = 1000 and 1150.
std::vector<laser::LaserPoint> step_points(double step, double noise_mm, uint64_t seed) {
  cv::RNG rng(seed);
  std::vector<laser::LaserPoint> pts;
  for (int s = 0; s < 2; ++s) {
    const double x = s == 0 ? -100 : 100;
    auto add = [&](double y, double z) {
      pts.push_back({cv::Vec3d(x + rng.gaussian(noise_mm), y + rng.gaussian(noise_mm), z + rng.gaussian(noise_mm)), s});
    };
    for (double z = 500; z < 1000; z += 4) add(400, z);
    for (double y = 400; y > 400 - step; y -= 2) add(y, 1000);
    for (double z = 1000; z <= 1150; z += 4) add(400 - step, z);
    for (double z = 1150 + 30; z < 2000; z += 4) add(400, z);  // beyond: floor again (riser shadowed)
  }
  return pts;
}

}  // namespace

TEST(LaserMeasure, SeedTable3ThicknessesAre2035And1927) {
  // Seed 000, Table 3: left and right jamb, front and back edge points (mm).
  EXPECT_NEAR(laser::jamb_thickness_mm({48.71, 1.19, 457.41}, {46.65, 0.73, 437.06}), 20.35, 1e-9);
  EXPECT_NEAR(laser::jamb_thickness_mm({12.76, 21.95, 530.09}, {13.77, 20.05, 510.82}), 19.27, 1e-9);
}

TEST(LaserMeasure, OpenDoorJambsGapAndState) {
  const auto r = laser::analyze(door_points(true, 0.05, 3), {});
  ASSERT_TRUE(r.door.has_value()) << r.to_json().dump();
  EXPECT_NEAR(r.door->jamb_thickness_mm[0], 20.0, 0.3);
  EXPECT_NEAR(r.door->jamb_thickness_mm[1], 20.0, 0.3);
  EXPECT_NEAR(r.door->gap_mm, 900, 5);
  EXPECT_TRUE(r.door->open);
  EXPECT_NEAR(r.door->distance_mm, 1480, 2);
  EXPECT_FALSE(r.discontinuities.empty());
}

// A jamb whose inner face no band saw has no thickness (null), not the span of its front face's
// noise (1.65-1.85 mm on these seeds before a band had to show a depth behind its front face beyond
// that face's scatter); the other jamb keeps its.
TEST(LaserMeasure, JambWithoutItsInnerFaceHasNoThickness) {
  for (uint64_t seed = 1; seed <= 4; ++seed) {
    const auto r = laser::analyze(door_points(true, 0.5, seed, false), {});
    ASSERT_TRUE(r.door.has_value()) << r.to_json().dump();
    EXPECT_NEAR(r.door->jamb_thickness_mm[0], 20.0, 1.5) << "seed " << seed;
    EXPECT_TRUE(std::isnan(r.door->jamb_thickness_mm[1])) << "seed " << seed << ": " << r.door->jamb_thickness_mm[1];
    EXPECT_EQ(r.door->jamb_bands[1], 0) << "seed " << seed;
    EXPECT_GT(r.door->jamb_bands[0], 0) << "seed " << seed;
  }
}

TEST(LaserMeasure, ClosedDoorIsNotOpen) {
  const auto r = laser::analyze(door_points(false, 0.05, 4), {});
  ASSERT_TRUE(r.door.has_value()) << r.to_json().dump();
  EXPECT_FALSE(r.door->open);
  EXPECT_NEAR(r.door->jamb_thickness_mm[0], 20.0, 0.3);
  EXPECT_NEAR(r.door->jamb_thickness_mm[1], 20.0, 0.3);
}

TEST(LaserMeasure, DoorstepHeightDistanceAndGait) {
  for (double h : {15.0, 60.0}) {
    const auto r = laser::analyze(step_points(h, 0.3, 5), {});
    ASSERT_TRUE(r.floor.has_value());
    EXPECT_NEAR(r.floor->d, 400, 1);
    ASSERT_TRUE(r.step.has_value()) << r.to_json().dump();
    EXPECT_NEAR(r.step->height_mm, h, 1.0);
    EXPECT_NEAR(r.step->distance_mm, 1000, 5);
    EXPECT_TRUE(r.step->up);
    EXPECT_EQ(r.step->traversable, h <= laser::Options{}.max_step_height_mm);
  }
}

// A doorstep as the live step check sees it (corridor_door from ~0.85 m): one vertical stripe,
// 15 mm riser, 60 mm tread, points 4 mm apart, heights as noisy as stereo stripes (sd 0.8 mm), and
// the floor seen again beyond. Neighbour differences exceed 1.5 mm on ~1 pair in 5 there; the
// tread is one plateau all the same.
TEST(LaserMeasure, DoorstepOnNoisyStripe) {
  for (uint64_t seed = 1; seed <= 8; ++seed) {
    cv::RNG rng(seed);
    std::vector<laser::LaserPoint> pts;
    auto add = [&](double y, double z) { pts.push_back({cv::Vec3d(50, y + rng.gaussian(0.8), z), 0}); };
    for (double z = 550; z < 850; z += 3) add(300, z);
    for (double y = 300; y > 285; y -= 1.5) add(y, 850);
    for (double z = 852; z <= 910; z += 4) add(285, z);
    for (double z = 960; z < 1300; z += 5) add(300, z);
    const auto r = laser::analyze(pts, {}, obstacles::Plane{cv::Vec3d(0, 1, 0), 300});
    ASSERT_TRUE(r.step.has_value()) << "seed " << seed;
    EXPECT_NEAR(r.step->height_mm, 15.0, 1.0) << "seed " << seed;
    EXPECT_NEAR(r.step->distance_mm, 850, 5) << "seed " << seed;
    EXPECT_TRUE(r.step->up);
  }
}

TEST(LaserMeasure, FlatFloorHasNoStepAndNoObstacle) {
  std::vector<laser::LaserPoint> pts;
  cv::RNG rng(9);
  for (double z = 500; z < 2000; z += 5) pts.push_back({cv::Vec3d(rng.gaussian(0.3), 400 + rng.gaussian(0.3), z), 0});
  for (double z = 500; z < 2000; z += 5) pts.push_back({cv::Vec3d(80, 400 + rng.gaussian(0.3), z), 1});
  const auto r = laser::analyze(pts, {});
  EXPECT_FALSE(r.step.has_value());
  EXPECT_TRUE(r.obstacles.empty());
  EXPECT_FALSE(r.door.has_value());
}

// Floor stripes close together (here 30 mm apart) do not determine the floor's roll about their
// axis: the mount prior's normal is kept and only d refitted. Stripes far apart (600 mm) do: a
// floor rolled 2 deg from the prior is then recovered.
TEST(LaserMeasure, FloorKeepsPriorNormalWhenStripesHaveNoSpread) {
  const double roll = 2.0 * M_PI / 180;
  const cv::Vec3d n_true(-std::sin(roll), std::cos(roll), 0);  // true floor n.X = 400
  auto floor_pts = [&](double x0, double x1) {
    std::vector<laser::LaserPoint> pts;
    cv::RNG rng(5);
    for (double x : {x0, x1})
      for (double z = 500; z < 2000; z += 5) {
        const double y = (400 + n_true[0] * -x) / n_true[1];  // on the true floor
        pts.push_back({cv::Vec3d(x, y + rng.gaussian(0.3), z), int(x == x1)});
      }
    return pts;
  };
  const obstacles::Plane prior{cv::Vec3d(0, 1, 0), 400};
  const auto narrow = laser::analyze(floor_pts(0, 30), {}, prior);
  ASSERT_TRUE(narrow.floor.has_value());
  EXPECT_NEAR(cv::norm(narrow.floor->n - prior.n), 0, 1e-9);
  EXPECT_NEAR(narrow.floor->d, 400 - n_true[0] * 15, 1.0);  // d through the stripes' centre
  const auto wide = laser::analyze(floor_pts(-300, 300), {}, prior);
  ASSERT_TRUE(wide.floor.has_value());
  EXPECT_GT(wide.floor->n.dot(n_true), std::cos(0.1 * M_PI / 180));  // within 0.1 deg
  EXPECT_NEAR(wide.floor->d, 400, 1.0);
}

TEST(LaserMeasure, MonoScannerBoxDistanceWidthHeight) {
  // Seed 004: lasers cross a 50 mm wide, 80 mm tall box whose front face is at Z = 130 mm
  // (camera 100 mm over the floor): a horizontal stripe over its front face and a vertical one.
  std::vector<laser::LaserPoint> pts;
  for (double x = -60; x <= 60; x += 0.5) pts.push_back({cv::Vec3d(x, 100, 200 + x), 0});  // floor, oblique line
  for (double z = 100; z <= 300; z += 0.5) pts.push_back({cv::Vec3d(-80, 100, z), 1});      // floor beside
  for (double x = -25; x <= 25; x += 0.5) pts.push_back({cv::Vec3d(x, 60, 130), 2});         // front face
  for (double y = 20; y <= 100; y += 0.5) pts.push_back({cv::Vec3d(0, y, 130), 3});          // front face, vertical
  const auto r = laser::analyze(pts, {});
  ASSERT_EQ(r.obstacles.size(), 1u) << r.to_json().dump();
  const auto& o = r.obstacles[0];
  EXPECT_NEAR(o.distance_mm, 130, 1.33);
  EXPECT_NEAR(o.width_mm, 50, 0.28);
  EXPECT_NEAR(o.height_mm, 80, 1);
}

TEST(LaserMeasure, BadPointSetsAreBadInput) {
  EXPECT_THROW(laser::points_from_json(json{{"points3d", json::array()}}, "s.json"), Error);
  EXPECT_THROW(laser::points_from_json(json{{"other", 1}}, "s.json"), Error);
  EXPECT_THROW(laser::points_from_json(json{{"points3d", {{1, 2}}}}, "s.json"), Error);
  const auto p = laser::points_from_json(json{{"points3d", {{1, 2, 3, 7}, {4, 5, 6}}}}, "s.json");
  ASSERT_EQ(p.size(), 2u);
  EXPECT_EQ(p[0].stripe, 7);
  EXPECT_EQ(p[1].X, cv::Vec3d(4, 5, 6));
}

TEST(MeasureCli, LaserPointsModeAndEmptySet) {
  TempDir tmp;
  json pts = json::array();
  for (const auto& p : door_points(true, 0.05, 3)) pts.push_back({p.X[0], p.X[1], p.X[2], p.stripe});
  write_json(tmp / "stripes.json", json{{"points3d", pts}});
  auto r = run_tool("binocle-measure", {"--points", (tmp / "stripes.json").string(), "-o", (tmp / "o.json").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = read_json(tmp / "o.json");
  EXPECT_EQ(j["format"], "binocle.laser_obstacles/1");
  ASSERT_TRUE(j["door"].is_object());
  EXPECT_EQ(j["door"]["open"], true);
  EXPECT_EQ(j["door"]["jamb_thickness_mm"].size(), 2u);
  EXPECT_TRUE(j.contains("step"));
  EXPECT_TRUE(j["meta"].contains("argv"));

  write_json(tmp / "empty.json", json{{"points3d", json::array()}});
  r = run_tool("binocle-measure", {"--points", (tmp / "empty.json").string(), "-o", (tmp / "e.json").string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("empty.json"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("empty point set"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(tmp / "e.json"));
}

// In a stream (binocle-stripes - | binocle-measure -) a frame whose lasers lit nothing is an empty
// result, and the frames after it are measured.
TEST(MeasureCli, PipelineFrameWithoutPointsIsAnEmptyResult) {
  json pts = json::array();
  for (const auto& p : door_points(true, 0.05, 3)) pts.push_back({p.X[0], p.X[1], p.X[2], p.stripe});
  const std::string in = json{{"frame", "a"}, {"points3d", json::array()}}.dump() + "\n" +
                         json{{"frame", "b"}, {"points3d", pts}}.dump() + "\n";
  const auto r = run_tool("binocle-measure", {"-"}, in);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto recs = binocle::testing::parse_records(r.out);
  ASSERT_EQ(recs.size(), 2u);
  EXPECT_EQ(recs[0]["frame"], "a");
  EXPECT_EQ(recs[0]["format"], "binocle.laser_obstacles/1");
  EXPECT_TRUE(recs[0]["obstacles"].empty());
  EXPECT_TRUE(recs[0]["door"].is_null());
  EXPECT_TRUE(recs[1]["door"].is_object()) << recs[1].dump();
}

// ---- jamb edges in the image (jamb_edges.hpp) ----
namespace {

// A box-integrated profile: level a0 + a1 (u - e0) left of e0, b between, c0 + c1 (u - e1) right of e1.
std::vector<double> edge_profile(int n, double e0, double e1, double a0, double a1, double b, double c0, double c1,
                                 double noise, cv::RNG& rng) {
  std::vector<double> p(static_cast<size_t>(n));
  for (int k = 0; k < n; ++k) {
    const double lo = k - 0.5, hi = k + 0.5;
    double v = 0;
    // Exact integrals of the three pieces over the pixel.
    auto lin = [](double x0, double x1, double l0, double l1, double c) {
      return x1 <= x0 ? 0.0 : l0 * (x1 - x0) + l1 * 0.5 * ((x1 - c) * (x1 - c) - (x0 - c) * (x0 - c));
    };
    v += lin(lo, std::min(hi, e0), a0, a1, e0);
    v += lin(std::max(lo, e0), std::min(hi, e1), b, 0, 0);
    v += lin(std::max(lo, e1), hi, c0, c1, e1);
    p[size_t(k)] = v + rng.gaussian(noise);
  }
  return p;
}

// A level rig without distortion (rectification = identity), 640 x 480, f 700, baseline 120 mm.
Rig level_rig() {
  Rig rig;
  rig.image_size = {640, 480};
  rig.left.K = cv::Matx33d(700, 0, 319.5, 0, 700, 239.5, 0, 0, 1);
  rig.right = rig.left;
  rig.T = {-120, 0, 0};
  rig.update_essential();
  rig.compute_rectification(0.0);
  return rig;
}

}  // namespace

// Sub-pixel edges of a 2.3 px face (the jambs' inner faces from 1.5 m), levels as in corridor_door.
TEST(JambEdges, RowFitRecoversSubpixelEdges) {
  cv::RNG rng(5);
  for (int t = 0; t < 20; ++t) {
    const double e0 = 6 + rng.uniform(0.0, 1.0), e1 = e0 + 2.3 + rng.uniform(-0.3, 0.3);
    const auto p = edge_profile(18, e0, e1, 150, -1.5, 100, 65, 0.8, 0, rng);
    const auto r = laser::fit_row_edges(p, e0 - 2, e0 + 2, e0 - 2, e0 + 8);
    ASSERT_TRUE(r.ok);
    EXPECT_NEAR(r.e0, e0, 2e-3);
    EXPECT_NEAR(r.e1, e1, 2e-3);
    EXPECT_NEAR(r.level[1], 100, 0.5);
  }
  // With 2 DN of noise: unbiased over rows (mean error of 400 rows well under 0.02 px).
  double s0 = 0, s1 = 0;
  const int n = 400;
  for (int t = 0; t < n; ++t) {
    const double e0 = 6 + rng.uniform(0.0, 1.0), e1 = e0 + 2.3;
    const auto r = laser::fit_row_edges(edge_profile(18, e0, e1, 150, 0, 100, 65, 0, 2.0, rng), e0 - 2, e0 + 2, e0 - 2,
                                        e0 + 8);
    ASSERT_TRUE(r.ok);
    s0 += r.e0 - e0;
    s1 += r.e1 - e1;
  }
  EXPECT_NEAR(s0 / n, 0, 0.02);
  EXPECT_NEAR(s1 / n, 0, 0.02);
}

TEST(JambEdges, LineFitIgnoresOutlierRows) {
  cv::RNG rng(9);
  std::vector<cv::Point2d> pts;
  for (int v = 0; v < 300; ++v) {
    double u = 200 + 0.03 * (v - 150) + rng.gaussian(0.05);
    if (v % 3 == 0) u += rng.uniform(0.8, 4.0);  // a third of the rows lost the edge
    pts.emplace_back(u, v);
  }
  const auto L = laser::fit_edge_line(pts, 3, 0.5);
  EXPECT_NEAR(L.at(150), 200, 0.01);
  EXPECT_NEAR(L.b, 0.03, 1e-3);
  EXPECT_GE(L.rows, 180);
  EXPECT_LE(L.rows, 200);
  EXPECT_LT(L.rms_px, 0.1);
}

// Synthetic truth end to end: a level camera 300 mm over the floor, jambs' front faces at 1500 mm,
// inner faces at x = -+400 mm, 20 / 30 mm thick, drawn with exact pixel coverage (+ 2 DN noise).
TEST(JambEdges, ThicknessFromSyntheticImage) {
  const Rig rig = level_rig();
  cv::Mat p1;
  rig.P1.convertTo(p1, CV_64F);
  const double f = p1.at<double>(0, 0), cx = p1.at<double>(0, 2);
  const double Z = 1500, t[2] = {20, 30};
  const double uf[2] = {cx - f * 400 / Z, cx + f * 400 / Z};
  const double ub[2] = {cx - f * 400 / (Z + t[0]), cx + f * 400 / (Z + t[1])};
  cv::RNG rng(11);
  cv::Mat img(rig.image_size, CV_8UC1);
  for (int v = 0; v < img.rows; ++v) {
    const auto lrow = edge_profile(img.cols, uf[0], ub[0], 150, 0, 100, 65, 0, 0, rng);
    const auto rrow = edge_profile(img.cols, ub[1], uf[1], 65, 0, 100, 150, 0, 0, rng);
    for (int u = 0; u < img.cols; ++u) {
      const double val = u < cx ? lrow[size_t(u)] : rrow[size_t(u)];
      img.at<uint8_t>(v, u) = cv::saturate_cast<uint8_t>(std::lround(val + rng.gaussian(2.0)));
    }
  }
  laser::Result res;
  res.floor = obstacles::Plane{{0, 1, 0}, 300};
  laser::Door d;
  d.edge_lateral_mm = {-401, 402};  // the lasers' estimate, a few mm off
  // Both front faces 2 mm off (0.03 mm of thickness). Their difference sets the door's yaw: 1 mm
  // over the 800 mm opening turns the inner faces by 0.07 deg, ~0.15 mm of thickness at this
  // grazing view (the lasers put corridor_door's two 0.25 mm apart).
  d.front_mm = {Z + 2, Z + 2};
  d.jamb_thickness_mm = {13, 14};
  res.door = d;
  const auto fits = laser::measure_jambs(res, img, rig, {});
  for (int j = 0; j < 2; ++j) {
    ASSERT_TRUE(fits[size_t(j)].ok) << fits[size_t(j)].why;
    EXPECT_NEAR(fits[size_t(j)].front.at(fits[size_t(j)].v_px), uf[j], 0.02);
    EXPECT_NEAR(fits[size_t(j)].back.at(fits[size_t(j)].v_px), ub[j], 0.02);
    EXPECT_NEAR(res.door->jamb_thickness_mm[size_t(j)], t[j], 0.3) << j;
  }
  EXPECT_EQ(res.door->jamb_method, "image");
  EXPECT_EQ(res.door->to_json()["jamb_edges"].size(), 2u);
}

// The same scene in both cameras (the right one 120 mm to the right, so it sees the left jamb's
// inner face wider): each camera's back edge against the inner face, their combination, and the
// back edge triangulated from its two image lines.
TEST(JambEdges, ThicknessFromSyntheticStereoPair) {
  const Rig rig = level_rig();
  cv::Mat p1;
  rig.P1.convertTo(p1, CV_64F);
  const double f = p1.at<double>(0, 0), cx = p1.at<double>(0, 2), B = rig.baseline_mm();
  const double Z = 1500, t[2] = {20, 30};
  cv::RNG rng(13);
  // Camera at lateral c: the inner faces' front corners and back edges, and the image.
  auto render = [&](double c) {
    const double uf[2] = {cx + f * (-400 - c) / Z, cx + f * (400 - c) / Z};
    const double ub[2] = {cx + f * (-400 - c) / (Z + t[0]), cx + f * (400 - c) / (Z + t[1])};
    cv::Mat img(rig.image_size, CV_8UC1);
    for (int v = 0; v < img.rows; ++v) {
      const auto lrow = edge_profile(img.cols, uf[0], ub[0], 150, 0, 100, 65, 0, 0, rng);
      const auto rrow = edge_profile(img.cols, ub[1], uf[1], 65, 0, 100, 150, 0, 0, rng);
      for (int u = 0; u < img.cols; ++u) {
        const double val = u < 0.5 * (uf[0] + uf[1]) ? lrow[size_t(u)] : rrow[size_t(u)];
        img.at<uint8_t>(v, u) = cv::saturate_cast<uint8_t>(std::lround(val + rng.gaussian(2.0)));
      }
    }
    return img;
  };
  const cv::Mat left = render(0), right = render(B);
  laser::Result res;
  res.floor = obstacles::Plane{{0, 1, 0}, 300};
  laser::Door d;
  d.edge_lateral_mm = {-401, 402};
  d.front_mm = {Z + 2, Z + 2};
  res.door = d;
  const auto fits = laser::measure_jambs(res, left, rig, {}, false, right);
  for (int j = 0; j < 2; ++j) {
    const auto& fj = fits[size_t(j)];
    ASSERT_TRUE(fj.ok) << fj.why;
    std::printf("jamb %d: left %.3f right %.3f (weight %.2f) combined %.3f stereo %.3f mm\n", j,
                fj.thickness_left_mm, fj.thickness_right_mm, fj.weight_right, fj.thickness_mm,
                fj.thickness_stereo_mm);
    EXPECT_NEAR(fj.right_front.at(fj.v_px), cx + f * ((j ? 400 : -400) - B) / Z, 0.02);
    EXPECT_NEAR(fj.right_back.at(fj.v_px), cx + f * ((j ? 400 : -400) - B) / (Z + t[j]), 0.02);
    EXPECT_NEAR(fj.thickness_right_mm, t[j], 0.3) << j;
    EXPECT_NEAR(fj.thickness_mm, t[j], 0.3) << j;
    EXPECT_GT(fj.weight_right, 0);
    EXPECT_LT(fj.weight_right, 1);
    // 0.02 px of disparity is 0.5 mm of depth here.
    EXPECT_NEAR(fj.thickness_stereo_mm, t[j], 1.0) << j;
  }
  // The left jamb's face is wider in the right image (its mm per px smaller): it weighs more.
  EXPECT_GT(fits[0].weight_right, 0.5);
  EXPECT_LT(fits[1].weight_right, 0.5);
  const json e = res.door->to_json()["jamb_edges"][0];
  EXPECT_TRUE(e.contains("thickness_right_mm") && e.contains("right_back") && e.contains("thickness_stereo_mm"));
  try {
    laser::measure_jambs(res, left, rig, {}, false, cv::Mat(240, 320, CV_8UC1, cv::Scalar(0)));
    FAIL() << "wrong right image size accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ExitCode::bad_input);
  }
}

TEST(JambEdges, BadOptionsAndImagesAreRejected) {
  laser::JambImageOptions o;
  std::string why;
  EXPECT_TRUE(o.validate(&why));
  o.margin_px = 1;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("margin_px"), std::string::npos) << why;
  o = {};
  o.max_thickness_mm = 0;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("max_thickness_mm"), std::string::npos) << why;
  o = {};
  o.max_height_mm = o.min_height_mm;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("max_height_mm"), std::string::npos) << why;

  const Rig rig = level_rig();
  laser::Result res;
  laser::JambImageOptions bad;
  bad.min_rows = 0;
  try {
    laser::measure_jambs(res, cv::Mat(480, 640, CV_8UC1, cv::Scalar(0)), rig, bad);
    FAIL() << "bad options accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ExitCode::usage);
    EXPECT_NE(std::string(e.what()).find("min_rows"), std::string::npos) << e.what();
  }
  try {
    laser::measure_jambs(res, cv::Mat(240, 320, CV_8UC1, cv::Scalar(0)), rig, {});
    FAIL() << "wrong image size accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ExitCode::bad_input);
    EXPECT_NE(std::string(e.what()).find("320x240"), std::string::npos) << e.what();
  }
  // No door: nothing measured, nothing thrown.
  const auto fits = laser::measure_jambs(res, cv::Mat(480, 640, CV_8UC1, cv::Scalar(0)), rig, {});
  EXPECT_FALSE(fits[0].ok);
  EXPECT_EQ(fits[0].why, "no door");
}

// binocle-measure --image: needs --rig (usage), and an image of the rig's size (bad input, naming it).
TEST(MeasureCli, JambImageNeedsRigAndMatchingSize) {
  TempDir tmp;
  json pts = json::array();
  for (const auto& p : door_points(true, 0.05, 3)) pts.push_back({p.X[0], p.X[1], p.X[2], p.stripe});
  write_json(tmp / "stripes.json", json{{"points3d", pts}});
  write_image(tmp / "small.png", cv::Mat(240, 320, CV_8UC3, cv::Scalar(90, 90, 90)));
  save_rig(tmp / "rig.yaml", level_rig());
  auto r = run_tool("binocle-measure", {"--points", (tmp / "stripes.json").string(), "--image",
                                        (tmp / "small.png").string()});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("--rig"), std::string::npos) << r.err;
  r = run_tool("binocle-measure", {"--points", (tmp / "stripes.json").string(), "--image",
                                   (tmp / "small.png").string(), "--rig", (tmp / "rig.yaml").string()});
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("small.png"), std::string::npos) << r.err;
  r = run_tool("binocle-measure", {"--points", (tmp / "stripes.json").string(), "--jamb-min-rows", "1"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("min_rows"), std::string::npos) << r.err;
  // --right-image: needs --image (usage), and the left image's size (bad input, naming it).
  r = run_tool("binocle-measure", {"--points", (tmp / "stripes.json").string(), "--rig", (tmp / "rig.yaml").string(),
                                   "--right-image", (tmp / "small.png").string()});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("--image"), std::string::npos) << r.err;
  write_image(tmp / "full.png", cv::Mat(480, 640, CV_8UC3, cv::Scalar(90, 90, 90)));
  r = run_tool("binocle-measure", {"--points", (tmp / "stripes.json").string(), "--rig", (tmp / "rig.yaml").string(),
                                   "--image", (tmp / "full.png").string(), "--right-image", (tmp / "small.png").string()});
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("small.png"), std::string::npos) << r.err;
  // A missing or corrupt --image / --right-image: bad input naming the file, no output.
  { std::ofstream(tmp / "corrupt.png") << "not a png"; }
  const std::vector<std::pair<std::string, std::string>> bad = {{"--image", "missing.png"},
                                                                {"--image", "corrupt.png"},
                                                                {"--right-image", "missing.png"},
                                                                {"--right-image", "corrupt.png"}};
  for (const auto& [flag, file] : bad) {
    std::vector<std::string> args = {"--points", (tmp / "stripes.json").string(), "--rig", (tmp / "rig.yaml").string(),
                                     "-o", (tmp / "out.json").string()};
    if (flag == "--right-image") args.insert(args.end(), {"--image", (tmp / "full.png").string()});
    args.insert(args.end(), {flag, (tmp / file).string()});
    r = run_tool("binocle-measure", args);
    EXPECT_EQ(r.exit_code, 3) << flag << " " << file << ": " << r.err;
    EXPECT_NE(r.err.find(file), std::string::npos) << r.err;
    EXPECT_FALSE(std::filesystem::exists(tmp / "out.json")) << flag << " " << file;
  }
}
