// binocle::obstacles against analytic ground truth: disparity maps ray-cast exactly (d = f*B/Z)
// from a rig at a known height and pitch over a floor, with boxes and a pit at known positions.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include <opencv2/core.hpp>

#include "binocle/error.hpp"
#include "binocle/io.hpp"
#include "binocle/depth_model.hpp"
#include "binocle/obstacles.hpp"
#include "binocle/rig.hpp"
#include "testing.hpp"

using namespace binocle;
using binocle::testing::run_tool;
using binocle::testing::TempDir;

namespace {

constexpr double kF = 500, kCx = 320, kCy = 240, kB = 120;
constexpr int kW = 640, kH = 480;

Rig make_rig(std::optional<double> height, std::optional<double> pitch) {
  Rig r;
  r.image_size = {kW, kH};
  r.left.K = cv::Matx33d(kF, 0, kCx, 0, kF, kCy, 0, 0, 1);
  r.right = r.left;
  r.T = cv::Vec3d(-kB, 0, 0);
  r.R1 = cv::Mat::eye(3, 3, CV_64F);
  r.R2 = cv::Mat::eye(3, 3, CV_64F);
  r.P1 = (cv::Mat_<double>(3, 4) << kF, 0, kCx, 0, 0, kF, kCy, 0, 0, 0, 1, 0);
  r.P2 = (cv::Mat_<double>(3, 4) << kF, 0, kCx, -kF * kB, 0, kF, kCy, 0, 0, 0, 1, 0);
  r.Q = (cv::Mat_<double>(4, 4) << 1, 0, 0, -kCx, 0, 1, 0, -kCy, 0, 0, 0, kF, 0, 0, 1.0 / kB, 0);
  r.mount_height_mm = height;
  r.mount_pitch_deg = pitch;
  return r;
}

// World: X right, Y up, Z forward, floor Y = 0; camera at (0, h, 0) pitched down by `pitch`.
struct Box {
  double x0, x1, y0, y1, z0, z1;  // world, mm
};
struct Pit {
  double x0, x1, z0, z1, depth;  // an opening in the floor, `depth` mm deep
};
struct Scene {
  double h = 400, pitch_deg = 6;
  std::vector<Box> boxes;
  std::vector<Pit> pits;
  cv::Vec3d xc() const { return {1, 0, 0}; }
  cv::Vec3d yc() const {
    const double p = pitch_deg * M_PI / 180;
    return {0, -std::cos(p), -std::sin(p)};
  }
  cv::Vec3d zc() const {
    const double p = pitch_deg * M_PI / 180;
    return {0, -std::sin(p), std::cos(p)};
  }
  cv::Vec3d origin() const { return {0, h, 0}; }
  cv::Vec3d to_cam(const cv::Vec3d& w) const {
    const cv::Vec3d q = w - origin();
    return {q.dot(xc()), q.dot(yc()), q.dot(zc())};
  }
};

// Ray/box slab test; returns t of entry or inf.
double hit_box(const cv::Vec3d& o, const cv::Vec3d& d, const Box& b) {
  double t0 = 0, t1 = 1e18;
  const double lo[3] = {b.x0, b.y0, b.z0}, hi[3] = {b.x1, b.y1, b.z1};
  for (int k = 0; k < 3; ++k) {
    if (std::abs(d[k]) < 1e-12) {
      if (o[k] < lo[k] || o[k] > hi[k]) return INFINITY;
      continue;
    }
    double a = (lo[k] - o[k]) / d[k], c = (hi[k] - o[k]) / d[k];
    if (a > c) std::swap(a, c);
    t0 = std::max(t0, a);
    t1 = std::min(t1, c);
  }
  return t0 <= t1 && t0 > 0 ? t0 : INFINITY;
}

// Disparity of the scene (CV_32F, +inf = nothing) plus Gaussian noise and invalid pixels.
cv::Mat render(const Scene& s, double noise_px = 0, double invalid_fraction = 0, uint64_t seed = 1) {
  cv::Mat d(kH, kW, CV_32F, cv::Scalar(INFINITY));
  cv::RNG rng(seed);
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u) {
      const cv::Vec3d rc((u - kCx) / kF, (v - kCy) / kF, 1);
      const cv::Vec3d dir = s.xc() * rc[0] + s.yc() * rc[1] + s.zc() * rc[2];  // t = Z (camera)
      const cv::Vec3d o = s.origin();
      double t = INFINITY;
      for (const auto& b : s.boxes) t = std::min(t, hit_box(o, dir, b));
      if (dir[1] < 0) {
        const double tf = -o[1] / dir[1];
        const cv::Vec3d p = o + dir * tf;
        bool in_pit = false;
        for (const auto& pit : s.pits) {
          if (p[0] < pit.x0 || p[0] > pit.x1 || p[2] < pit.z0 || p[2] > pit.z1) continue;
          in_pit = true;
          // Inside the pit: bottom, far wall or side walls.
          double tp = INFINITY;
          const double tb = (-pit.depth - o[1]) / dir[1];
          const cv::Vec3d pb = o + dir * tb;
          if (pb[0] >= pit.x0 && pb[0] <= pit.x1 && pb[2] >= pit.z0 && pb[2] <= pit.z1) tp = tb;
          for (double zw : {pit.z1}) {
            const double tw = (zw - o[2]) / dir[2];
            const cv::Vec3d pw = o + dir * tw;
            if (tw > tf && pw[1] <= 0 && pw[1] >= -pit.depth && pw[0] >= pit.x0 && pw[0] <= pit.x1) tp = std::min(tp, tw);
          }
          for (double xw : {pit.x0, pit.x1}) {
            if (std::abs(dir[0]) < 1e-12) continue;
            const double tw = (xw - o[0]) / dir[0];
            const cv::Vec3d pw = o + dir * tw;
            if (tw > tf && pw[1] <= 0 && pw[1] >= -pit.depth && pw[2] >= pit.z0 && pw[2] <= pit.z1) tp = std::min(tp, tw);
          }
          t = std::min(t, tp);
        }
        if (!in_pit) t = std::min(t, tf);
      }
      if (!std::isfinite(t)) continue;
      if (invalid_fraction > 0 && rng.uniform(0.0, 1.0) < invalid_fraction) continue;
      d.at<float>(v, u) = float(kF * kB / t + (noise_px > 0 ? rng.gaussian(noise_px) : 0.0));
    }
  return d;
}

// Truth of a box in the camera frame: nearest Z, lateral centre.
struct BoxTruth {
  double z_near, width, height, x_center;
};
BoxTruth truth_of(const Scene& s, const Box& b) {
  double zmin = 1e18;
  for (double x : {b.x0, b.x1})
    for (double y : {b.y0, b.y1})
      for (double z : {b.z0, b.z1}) zmin = std::min(zmin, s.to_cam({x, y, z})[2]);
  return {zmin, b.x1 - b.x0, b.y1 - b.y0, 0.5 * (b.x0 + b.x1)};
}

const obstacles::Obstacle* match(const obstacles::Result& r, const Scene& s, const Box& b) {
  const cv::Vec3d c = s.to_cam({0.5 * (b.x0 + b.x1), 0.5 * (b.y0 + b.y1), 0.5 * (b.z0 + b.z1)});
  const double size = std::max({b.x1 - b.x0, b.y1 - b.y0, b.z1 - b.z0});
  const obstacles::Obstacle* best = nullptr;
  for (const auto& o : r.obstacles)
    if (o.kind == "positive" && cv::norm(o.centroid_mm - c) < size &&
        (!best || cv::norm(o.centroid_mm - c) < cv::norm(best->centroid_mm - c)))
      best = &o;
  return best;
}

Scene boxes_scene() {
  Scene s;
  s.boxes = {{-700, -400, 0, 200, 1500, 1800},   // 300 wide, 200 tall at 1.5 m, left
             {300, 700, 0, 300, 2500, 2800},     // 400 wide, 300 tall at 2.5 m, right
             {-150, 150, 0, 100, 900, 1100},     // 300 wide, 10 cm tall at 0.9 m, centre
             {-250, 250, 0, 500, 2900, 3100}};   // 500 wide, 0.5 m tall at 2.9 m
  return s;
}

void expect_boxes_found(const obstacles::Result& r, const Scene& s, const char* what) {
  for (const auto& b : s.boxes) {
    const BoxTruth t = truth_of(s, b);
    const auto* o = match(r, s, b);
    ASSERT_NE(o, nullptr) << what << ": box at z " << b.z0 << " x " << t.x_center << " not found in "
                          << r.to_json()["obstacles"].dump();
    EXPECT_NEAR(o->distance_mm, t.z_near, 0.015 * t.z_near) << what << ": box at z " << b.z0;
    EXPECT_NEAR(o->width_mm, t.width, 0.03 * t.width) << what << ": box at z " << b.z0;
    EXPECT_NEAR(o->height_mm, t.height, 0.1 * t.height + 20) << what << ": box at z " << b.z0;
  }
  int positives = 0;
  for (const auto& o : r.obstacles) positives += o.kind == "positive";
  EXPECT_EQ(positives, int(s.boxes.size())) << what << ": a false obstacle (floor?)";
}

}  // namespace

TEST(Obstacles, EmptyFloorIsAValidResultWithoutObstacles) {
  Scene s;
  const Rig rig = make_rig(s.h, s.pitch_deg);
  for (double noise : {0.0, 0.3}) {
    const auto r = obstacles::detect(render(s, noise, 0.05), rig, {});
    EXPECT_TRUE(r.obstacles.empty()) << "noise " << noise << ": " << r.to_json()["obstacles"].dump();
    ASSERT_TRUE(r.floor.has_value());
    EXPECT_EQ(r.floor_source, "ransac");
    EXPECT_NEAR(r.floor->d, s.h, 0.01 * s.h);
    const double p = s.pitch_deg * M_PI / 180;
    EXPECT_NEAR(std::acos(std::min(1.0, r.floor->n.dot(cv::Vec3d(0, std::cos(p), std::sin(p))))) * 180 / M_PI, 0, 0.5);
  }
}

TEST(Obstacles, FloorIsFoundWithoutMountPrior) {
  Scene s;
  s.boxes = boxes_scene().boxes;
  const auto r = obstacles::detect(render(s, 0.2, 0.02), make_rig(std::nullopt, std::nullopt), {});
  ASSERT_TRUE(r.floor.has_value());
  EXPECT_NEAR(r.floor->d, s.h, 0.01 * s.h);
  expect_boxes_found(r, s, "no prior");
}

TEST(Obstacles, BoxesAreFoundWithDistanceAndWidthWithinTargets) {
  const Scene s = boxes_scene();
  const Rig rig = make_rig(s.h, s.pitch_deg);
  expect_boxes_found(obstacles::detect(render(s), rig, {}), s, "exact");
  expect_boxes_found(obstacles::detect(render(s, 0.3, 0.05, 7), rig, {}), s, "noise 0.3 px, 5% invalid");
}

TEST(Obstacles, TwoObstaclesAtEqualDistanceStaySeparate) {
  Scene s;
  s.boxes = {{-500, -200, 0, 250, 2000, 2300}, {200, 500, 0, 250, 2000, 2300}};
  const auto r = obstacles::detect(render(s, 0.3, 0.02), make_rig(s.h, s.pitch_deg), {});
  expect_boxes_found(r, s, "pair");
  // Without the floor filter the floor between them joins them (seed 001's problem).
  obstacles::Options no_floor;
  no_floor.remove_floor = false;
  const auto merged = obstacles::detect(render(s), make_rig(s.h, s.pitch_deg), no_floor);
  EXPECT_LT(merged.obstacles.size(), 2u);
}

// The disparity noise is measured from the floor's residuals: the rendered noise is the truth.
TEST(Obstacles, DisparityNoiseIsMeasuredFromTheFloorAndPropagatedToTheDistance) {
  const Scene s = boxes_scene();
  const Rig rig = make_rig(s.h, s.pitch_deg);
  for (double noise : {0.15, 0.3, 0.6}) {
    const auto r = obstacles::detect(render(s, noise, 0.02, 3), rig, {});
    EXPECT_EQ(r.disparity_sigma_source, "floor");
    EXPECT_NEAR(r.disparity_sigma_px, noise, 0.15 * noise) << "noise " << noise;
    for (const auto& b : s.boxes) {
      const auto* m = match(r, s, b);
      ASSERT_NE(m, nullptr) << "noise " << noise;
      // sigma_Z = Z^2 sigma_d / (f B) at the reported distance.
      EXPECT_NEAR(m->distance_sigma_mm, m->distance_mm * m->distance_mm * r.disparity_sigma_px / (kF * kB), 1e-6);
      EXPECT_GT(m->width_sigma_mm, 0);
      EXPECT_GT(m->height_sigma_mm, 0);
    }
  }
  // No RANSAC floor: the option's noise.
  obstacles::Options no_floor;
  no_floor.remove_floor = false;
  const auto r = obstacles::detect(render(s, 0.3), rig, no_floor);
  EXPECT_EQ(r.disparity_sigma_source, "option");
  EXPECT_DOUBLE_EQ(r.disparity_sigma_px, no_floor.disparity_noise_px);
}

// A patch of the floor matched 8 px too near hovers in front of the floor below it: with
// require_support not an obstacle (a matcher's mistake) while a box standing on the floor stays one;
// without it (the default) the patch is an obstacle.
TEST(Obstacles, PatchHoveringInFrontOfTheFloorIsNotAnObstacle) {
  Scene s;
  s.boxes = {{300, 600, 0, 250, 1800, 2000}};
  const Rig rig = make_rig(s.h, s.pitch_deg);
  cv::Mat d = render(s, 0.3, 0.0, 5);
  d(cv::Rect(150, 300, 80, 30)) += 8.0;
  obstacles::Options support;
  support.require_support = true;
  const auto r = obstacles::detect(d, rig, support);
  int positives = 0;
  for (const auto& o : r.obstacles) positives += o.kind == "positive";
  EXPECT_EQ(positives, 1) << r.to_json()["obstacles"].dump();
  ASSERT_NE(match(r, s, s.boxes[0]), nullptr);
  obstacles::Options keep;
  keep.require_support = false;
  const auto r2 = obstacles::detect(d, rig, keep);
  int positives2 = 0;
  for (const auto& o : r2.obstacles)
    positives2 += o.kind == "positive" && (o.bbox & cv::Rect(150, 300, 80, 30)).area() > 0;
  EXPECT_EQ(positives2, 1) << r2.to_json()["obstacles"].dump();
}

TEST(Obstacles, SeedLayersMethodSeparatesEqualDistanceObstacles) {
  Scene s;
  s.boxes = {{-500, -200, 0, 250, 2000, 2300}, {200, 500, 0, 250, 2000, 2300}};
  obstacles::Options o;
  o.method = "layers";
  const auto r = obstacles::detect(render(s, 0.2), make_rig(s.h, s.pitch_deg), o);
  ASSERT_EQ(r.obstacles.size(), 2u) << r.to_json().dump();
  for (const auto& b : s.boxes) {
    const auto* m = match(r, s, b);
    ASSERT_NE(m, nullptr);
    EXPECT_NEAR(m->distance_mm, truth_of(s, b).z_near, 0.015 * truth_of(s, b).z_near);
  }
}

TEST(Obstacles, HoleIsANegativeObstacleWithItsNearEdge) {
  Scene s;
  s.pits = {{-400, 400, 1800, 2400, 300}};
  const auto r = obstacles::detect(render(s, 0.3, 0.02), make_rig(s.h, s.pitch_deg), {});
  int positives = 0;
  const obstacles::Obstacle* hole = nullptr;
  for (const auto& o : r.obstacles) {
    if (o.kind == "negative") hole = &o;
    positives += o.kind == "positive";
  }
  EXPECT_EQ(positives, 0) << r.to_json().dump();
  ASSERT_NE(hole, nullptr) << r.to_json().dump();
  // Near edge: floor point (0, 0, 1800) world -> camera Z, and horizontal range 1800.
  EXPECT_NEAR(hole->distance_mm, s.to_cam({0, 0, 1800})[2], 50);
  EXPECT_NEAR(hole->range_mm, 1800, 50);
  // The lateral rims are lost: rays hitting the side walls less than negative_depth_mm below
  // the rim look like floor, so the width is a lower bound.
  EXPECT_GT(hole->width_mm, 0.8 * 800);
  EXPECT_LT(hole->width_mm, 800 + 40);
  EXPECT_GT(hole->height_mm, 50);
}

// A short hole: rays past its near lip (2 m, camera 400 mm high) drop at most ~47 mm before
// the far wall, under negative_depth_mm (50): the fixed rule misses it. Points deeper than the floor
// band and negative_sigmas x their own height noise find it, and the near edge, from the columns'
// nearest hole cells, lies within 50 mm (#22's target).
TEST(Obstacles, FarShortHoleFoundByItsHeightNoise) {
  Scene s;
  s.pits = {{-400, 400, 2000, 2235, 300}};
  const Rig rig = make_rig(s.h, s.pitch_deg);
  const cv::Mat d = render(s, 0.1, 0.0, 3);
  obstacles::Options fixed;
  fixed.floor_score = "disparity";
  fixed.disparity_noise_px = 0.1;  // the rendered noise: the floor band 25 mm + 3 sigma_Z tan(grazing)
  fixed.negative_sigmas = 0;
  fixed.hole_median_rows = 0;
  fixed.hole_edge_quantile = 0;
  const auto r0 = obstacles::detect(d, rig, fixed);
  for (const auto& o : r0.obstacles) EXPECT_NE(o.kind, "negative") << r0.to_json()["obstacles"].dump();
  obstacles::Options noise = fixed;
  noise.negative_sigmas = 3;
  noise.hole_median_rows = 2;
  noise.hole_edge_quantile = 0.25;
  const auto r = obstacles::detect(d, rig, noise);
  const obstacles::Obstacle* hole = nullptr;
  int positives = 0;
  for (const auto& o : r.obstacles) {
    if (o.kind == "negative") hole = &o;
    positives += o.kind == "positive";
  }
  EXPECT_EQ(positives, 0) << r.to_json()["obstacles"].dump();
  ASSERT_NE(hole, nullptr) << r.to_json()["obstacles"].dump();
  EXPECT_NEAR(hole->distance_mm, s.to_cam({0, 0, 2000})[2], 50) << r.to_json()["obstacles"].dump();
}

// A one-row streak of the flat floor matched far too far (a scanline mismatch, 160 px wide): each
// of its points alone is hole evidence and they make a cluster; with hole_median_rows the median
// along each column is floor, so no hole. A real hole (the pit) is found either way.
TEST(Obstacles, OneRowMismatchStreakIsNotAHole) {
  Scene s;
  const Rig rig = make_rig(s.h, s.pitch_deg);
  cv::Mat d = render(s, 0.2, 0.0, 4);
  d(cv::Rect(200, 400, 160, 1)) *= 0.7f;
  obstacles::Options alone;
  alone.negative_sigmas = 3;
  alone.hole_median_rows = 0;
  int holes = 0;
  for (const auto& o : obstacles::detect(d, rig, alone).obstacles) holes += o.kind == "negative";
  EXPECT_EQ(holes, 1);
  obstacles::Options median = alone;
  median.hole_median_rows = 2;
  const auto r = obstacles::detect(d, rig, median);
  for (const auto& o : r.obstacles) EXPECT_NE(o.kind, "negative") << r.to_json()["obstacles"].dump();
  s.pits = {{-400, 400, 1800, 2400, 300}};
  cv::Mat dp = render(s, 0.2, 0.0, 4);
  dp(cv::Rect(200, 400, 160, 1)) *= 0.7f;
  holes = 0;
  for (const auto& o : obstacles::detect(dp, rig, median).obstacles) holes += o.kind == "negative";
  EXPECT_EQ(holes, 1);
}

TEST(Obstacles, ProfileAndGridSeeTheObstacles) {
  Scene s;
  s.boxes = {{-150, 150, 0, 300, 2000, 2300}};
  const auto r = obstacles::detect(render(s), make_rig(s.h, s.pitch_deg), {});
  ASSERT_EQ(r.obstacles.size(), 1u);
  ASSERT_TRUE(r.floor.has_value());
  EXPECT_NEAR(r.floor->n[2], std::sin(s.pitch_deg * M_PI / 180), 1e-3) << r.to_json().dump();
  // Bin containing bearing 0 holds the box's front range (2000 horizontally).
  const int k = int(std::floor((0 - r.profile.start_deg) / r.profile.bin_deg));
  ASSERT_GE(k, 0);
  EXPECT_NEAR(r.profile.range_mm[size_t(k)], 2000, 30);
  // Far to the side there is nothing.
  EXPECT_FALSE(std::isfinite(r.profile.range_mm.front()));
  // Grid: the cell at (lateral 0, forward 2010) is occupied; (0, 1000) is free floor.
  const obstacles::Options o;
  const int col = int((0 + o.grid_width_mm / 2) / o.grid_cell_mm);
  const int rows = r.grid.rows;
  // The front face (forward 2000) lands in the cell row of 1980..2000 or 2000..2020.
  const int r_front = rows - 1 - int(2000 / o.grid_cell_mm);
  EXPECT_TRUE(r.grid.at<uint8_t>(r_front, col) == 0 || r.grid.at<uint8_t>(r_front + 1, col) == 0)
      << cv::format(r.grid(cv::Rect(col - 2, r_front - 3, 5, 7)), cv::Formatter::FMT_NUMPY);
  EXPECT_EQ(r.grid.at<uint8_t>(rows - 1 - int(1000 / o.grid_cell_mm), col), 255);
}

TEST(Obstacles, FittedDepthModelPlugsInForQ) {
  const Scene s = boxes_scene();
  const cv::Mat d = render(s, 0.2);
  const Rig rig = make_rig(s.h, s.pitch_deg);
  TempDir tmp;
  // binocle-fitdepth's library fits Z = k / (d - d0) to exact pairs of this rig and writes its
  // model.yaml; loaded through --depth-model's loader it must reproduce the rig's Q.
  std::vector<DepthSample> samples;
  for (double z = 300; z <= 6000; z += 150) samples.push_back({kF * kB / z, z, std::to_string(int(z))});
  const FittedDepthModel fit = fit_depth_model(samples, DepthModelKind::inverse, 0, false, DepthFitOptions{});
  ASSERT_TRUE(fit.converged);
  save_depth_model(tmp / "model.yaml", fit.model, json::object(), "test");
  const auto fn = obstacles::load_depth_function(tmp / "model.yaml");
  EXPECT_NEAR(fn(30.0), kF * kB / 30.0, 1e-3 * kF * kB / 30.0);
  const auto a = obstacles::detect(d, rig, {});
  const auto b = obstacles::detect(d, rig, {}, fn);
  ASSERT_EQ(a.obstacles.size(), b.obstacles.size());
  for (size_t k = 0; k < a.obstacles.size(); ++k)
    EXPECT_NEAR(a.obstacles[k].distance_mm, b.obstacles[k].distance_mm, 1e-3 * a.obstacles[k].distance_mm);
  // The CLI takes the same file.
  write_pfm(tmp / "d.pfm", d);
  save_rig(tmp / "rig.yaml", rig);
  const auto r = run_tool("binocle-measure", {(tmp / "d.pfm").string(), "--rig", (tmp / "rig.yaml").string(),
                                              "--depth-model", (tmp / "model.yaml").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json out = json::parse(r.out);
  EXPECT_EQ(out["depth_source"], "depth_model");
  ASSERT_EQ(out["obstacles"].size(), b.obstacles.size());
  // A file without the model's keys is bad input naming it.
  { std::ofstream(tmp / "bad.yaml") << "%YAML:1.0\nfoo: 1\n"; }
  EXPECT_THROW(obstacles::load_depth_function(tmp / "bad.yaml"), Error);
  const auto bad = run_tool("binocle-measure", {(tmp / "d.pfm").string(), "--rig", (tmp / "rig.yaml").string(),
                                                "--depth-model", (tmp / "bad.yaml").string()});
  EXPECT_EQ(bad.exit_code, 3);
  EXPECT_NE(bad.err.find("bad.yaml"), std::string::npos) << bad.err;
}

TEST(Obstacles, BadInputsAreBadInput) {
  const Rig rig = make_rig(400, 6);
  try {
    obstacles::check_inputs(cv::Mat(240, 320, CV_32F, cv::Scalar(1)), rig, "d.pfm", "rig.yaml");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ExitCode::bad_input);
    EXPECT_NE(std::string(e.what()).find("320x240"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("640x480"), std::string::npos) << e.what();
  }
  Rig noq = rig;
  noq.Q = cv::Mat();
  try {
    obstacles::check_inputs(cv::Mat(kH, kW, CV_32F, cv::Scalar(1)), noq, "d.pfm", "rig.yaml");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ExitCode::bad_input);
    EXPECT_NE(std::string(e.what()).find("rig.yaml"), std::string::npos);
  }
  obstacles::Options o;
  o.method = "magic";
  std::string why;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("method"), std::string::npos);
  obstacles::Options snap;
  snap.width_snap_px = -1;
  EXPECT_FALSE(snap.validate(&why));
  EXPECT_NE(why.find("width_snap_px"), std::string::npos) << why;
}

TEST(Obstacles, AllInvalidDisparityIsAnEmptyResult) {
  const cv::Mat d(kH, kW, CV_32F, cv::Scalar(INFINITY));
  const auto r = obstacles::detect(d, make_rig(400, 6), {});
  EXPECT_TRUE(r.obstacles.empty());
  EXPECT_EQ(r.valid_points, 0);
}

// --- the CLI ---

namespace {
struct CliScene {
  TempDir tmp;
  CliScene() {
    const Scene s = boxes_scene();
    write_pfm(tmp / "disp.pfm", render(s, 0.2));
    save_rig(tmp / "rig.yaml", make_rig(s.h, s.pitch_deg));
    Rig noq = make_rig(s.h, s.pitch_deg);
    noq.Q = cv::Mat();
    noq.P1 = cv::Mat();
    noq.P2 = cv::Mat();
    save_rig(tmp / "noq.yaml", noq);
    write_pfm(tmp / "small.pfm", cv::Mat(240, 320, CV_32F, cv::Scalar(5)));
  }
};
}  // namespace

TEST(MeasureCli, WritesObstaclesOverlayAndGrid) {
  CliScene c;
  const auto r = run_tool("binocle-measure", {(c.tmp / "disp.pfm").string(), "--rig", (c.tmp / "rig.yaml").string(),
                                              "-o", (c.tmp / "o.json").string(), "--overlay",
                                              (c.tmp / "ov.png").string(), "--grid", (c.tmp / "grid.png").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = read_json(c.tmp / "o.json");
  EXPECT_EQ(j["format"], "binocle.obstacles/1");
  EXPECT_EQ(j["meta"]["tool"], "binocle-measure");
  ASSERT_EQ(j["obstacles"].size(), boxes_scene().boxes.size());
  for (const auto& o : j["obstacles"])
    for (const char* k : {"id", "kind", "bbox", "centroid_mm", "distance_mm", "range_mm", "bearing_deg", "width_mm",
                          "height_mm", "points", "confidence"})
      EXPECT_TRUE(o.contains(k)) << k;
  EXPECT_TRUE(j["floor"].contains("normal"));
  EXPECT_TRUE(j["profile"]["range_mm"].is_array());
  EXPECT_TRUE(fs::exists(c.tmp / "ov.png"));
  const cv::Mat g = read_image(c.tmp / "grid.png");
  EXPECT_EQ(g.cols, 200);
  EXPECT_EQ(g.rows, 250);
}

TEST(MeasureCli, SizeMismatchAndMissingQAreBadInputWithoutOutput) {
  CliScene c;
  auto r = run_tool("binocle-measure", {(c.tmp / "small.pfm").string(), "--rig", (c.tmp / "rig.yaml").string(), "-o",
                                        (c.tmp / "o.json").string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("binocle-measure: error: "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("320x240"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_FALSE(fs::exists(c.tmp / "o.json"));
  r = run_tool("binocle-measure", {(c.tmp / "disp.pfm").string(), "--rig", (c.tmp / "noq.yaml").string(), "-o",
                                   (c.tmp / "o.json").string()});
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("noq.yaml"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(c.tmp / "o.json"));
  r = run_tool("binocle-measure", {(c.tmp / "disp.pfm").string()});
  EXPECT_EQ(r.exit_code, 2) << r.err;
}

TEST(MeasureCli, StdinRecordsGetObstaclesAdded) {
  CliScene c;
  const json rec{{"frame", "000001"}, {"disparity", (c.tmp / "disp.pfm").string()},
                 {"rig", (c.tmp / "rig.yaml").string()}, {"keep", 42}, {"format", "binocle.disparity/1"}};
  const auto r = run_tool("binocle-measure", {"-"}, rec.dump() + "\n" + rec.dump() + "\n");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::istringstream lines(r.out);
  std::string line;
  int n = 0;
  while (std::getline(lines, line)) {
    const json j = json::parse(line);
    EXPECT_EQ(j["keep"], 42);
    EXPECT_EQ(j["frame"], "000001");
    EXPECT_EQ(j["format"], "binocle.obstacles/1");  // ours, not the producer's
    EXPECT_EQ(j["obstacles"].size(), boxes_scene().boxes.size());
    ++n;
  }
  EXPECT_EQ(n, 2);
}

TEST(MeasureCli, DumpConfigPrintsOptions) {
  const auto r = run_tool("binocle-measure", {"--dump-config", "--step", "2"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_EQ(j["obstacles"]["step_px"], 2);
  EXPECT_TRUE(j["laser"].contains("max_step_height_mm"));
}
