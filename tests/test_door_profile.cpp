// binocle::laser doors from one laser line (door_profile.hpp) on drawn door frames: a level camera
// 300 mm above the floor, one horizontal line 100 mm above the floor ray-cast per image column
// against the simulator's door (synth.cpp: wall panels and leaf as deep as the thicker jamb, the
// jambs centred on them, a far wall 2.5 m behind), noise along each ray. Truth is the drawn door.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <optional>

#include "binocle/door_profile.hpp"
#include "binocle/laser_measure.hpp"

using namespace binocle;

namespace {

struct DoorDraw {
  double dist, offset, yaw_deg, opening, t_left, t_right, jamb_width, noise;
  bool open;
};

DoorDraw draw(uint64_t k) {
  cv::RNG rng(0xd00f + k);
  return {rng.uniform(1000.0, 1600.0), rng.uniform(-80.0, 80.0), rng.uniform(-20.0, 20.0),
          rng.uniform(700.0, 1000.0), rng.uniform(10.0, 40.0), rng.uniform(10.0, 40.0),
          rng.uniform(30.0, 80.0), rng.uniform(0.5, 3.0), true};
}

struct Seg {
  cv::Vec2d a, b;  // (x, z), camera frame
};

// The door's faces in the camera's (x, z) plane at the line's height.
std::vector<Seg> door_faces(const DoorDraw& d) {
  const double c = std::cos(d.yaw_deg * CV_PI / 180), s = std::sin(d.yaw_deg * CV_PI / 180);
  auto at = [&](double u, double w) { return cv::Vec2d(d.offset + c * u + s * w, d.dist - s * u + c * w); };
  const double hw = d.opening / 2, D = std::max(d.t_left, d.t_right), W = d.jamb_width;
  std::vector<Seg> f;
  auto box = [&](double u0, double u1, double depth) {  // front, back and both sides of a box
    f.push_back({at(u0, -depth / 2), at(u1, -depth / 2)});
    f.push_back({at(u0, -depth / 2), at(u0, depth / 2)});
    f.push_back({at(u1, -depth / 2), at(u1, depth / 2)});
    f.push_back({at(u0, depth / 2), at(u1, depth / 2)});
  };
  box(-hw - W, -hw, d.t_left);
  box(hw, hw + W, d.t_right);
  box(-hw - W - 800, -hw - W, D);
  box(hw + W, hw + W + 800, D);
  if (!d.open) box(-hw, hw, D);
  f.push_back({cv::Vec2d(-3000, d.dist + 2500), cv::Vec2d(3000, d.dist + 2500)});
  return f;
}

// One point per image column (fx 700, 640 columns) where the ray hits, with Gaussian noise along the
// ray. sides: how many of them fell on the wall's line left / right of the opening.
std::vector<laser::LaserPoint> line_points(const DoorDraw& d, uint64_t seed, std::array<int, 2>* sides = nullptr) {
  const auto faces = door_faces(d);
  cv::RNG rng(seed);
  std::vector<laser::LaserPoint> pts;
  for (int u = 0; u < 640; ++u) {
    const cv::Vec2d r((u - 319.5) / 700.0, 1.0);
    double best = 1e18;
    size_t hit = 0;
    for (size_t fi = 0; fi < faces.size(); ++fi) {
      const Seg& f = faces[fi];
      const cv::Vec2d e = f.b - f.a;
      const double den = r[0] * (-e[1]) - r[1] * (-e[0]);
      if (std::abs(den) < 1e-12) continue;
      const double t = (f.a[0] * (-e[1]) - f.a[1] * (-e[0])) / den;  // along the ray
      const double v = (r[0] * f.a[1] - r[1] * f.a[0]) / den;        // along the face
      if (t > 0 && v >= 0 && v <= 1 && t < best) best = t, hit = fi;
    }
    if (best > 1e17) continue;
    // On the wall's line: a panel's front, or the front of a jamb as thick as the panels.
    const double D = std::max(d.t_left, d.t_right);
    if (sides && (hit == 8 || (hit == 0 && d.t_left == D))) ++(*sides)[0];
    if (sides && (hit == 12 || (hit == 4 && d.t_right == D))) ++(*sides)[1];
    const double z = best + rng.gaussian(d.noise);
    pts.push_back({cv::Vec3d(r[0] * z, 200.0 * z / best, z), 0});
  }
  return pts;
}

const obstacles::Plane kFloor{cv::Vec3d(0, 1, 0), 300};

}  // namespace

TEST(DoorProfile, RobustSigmaOfKnownResiduals) {
  EXPECT_NEAR(laser::robust_sigma({-1, 1, -1, 1}), 1.4826, 1e-12);
  EXPECT_TRUE(std::isnan(laser::robust_sigma({})));
}

// Forty drawn doors (yaw, jambs 10-40 mm, opening, distance, offset, noise): where the line lies on
// the wall's line beside both jambs (>= 10 points each side; from 1-1.6 m a 640 px, fx 700 view
// often misses one), the door is found; every door found is open, its gap within 10 mm, and the
// truth lies within 2 sigma for >= 90 % of the figures measured; no door comes with a reason.
TEST(DoorProfile, DrawnOpenDoorsFromOneLine) {
  int gap_in = 0, gap_n = 0, jamb_in = 0, jamb_n = 0, seen = 0;
  std::vector<double> gap_err, jamb_err;
  for (uint64_t k = 0; k < 40; ++k) {
    const DoorDraw d = draw(k);
    std::array<int, 2> sides{0, 0};
    const auto res = laser::analyze(line_points(d, k, &sides), laser::Options{}, kFloor);
    const bool evident = sides[0] >= 10 && sides[1] >= 10;
    if (!evident && !res.door) {
      EXPECT_FALSE(res.door_reason.empty());
      continue;
    }
    seen += evident;
    ASSERT_TRUE(res.door) << "draw " << k << ": " << res.door_reason << " (sides " << sides[0] << ", " << sides[1] << ")";
    const auto& dr = *res.door;
    EXPECT_EQ(dr.detection, "profile");
    EXPECT_TRUE(dr.open) << "draw " << k << " evidence " << dr.open_evidence << " gap " << dr.gap_mm;
    // The clear width across the door's own axis (the line runs along the yawed wall).
    EXPECT_NEAR(dr.gap_mm, d.opening, 10) << "draw " << k;
    ASSERT_TRUE(std::isfinite(dr.gap_sigma_mm));
    EXPECT_GT(dr.gap_sigma_mm, 0);
    gap_in += std::abs(dr.gap_mm - d.opening) <= 2 * dr.gap_sigma_mm;
    gap_err.push_back(std::abs(dr.gap_mm - d.opening));
    ++gap_n;
    for (int s = 0; s < 2; ++s) {
      const double truth = s == 0 ? d.t_left : d.t_right;
      if (!std::isfinite(dr.jamb_thickness_mm[size_t(s)])) {
        EXPECT_FALSE(dr.jamb_reason[size_t(s)].empty()) << "draw " << k << " jamb " << s;
        continue;
      }
      ++jamb_n;
      jamb_in += std::abs(dr.jamb_thickness_mm[size_t(s)] - truth) <= 2 * dr.jamb_thickness_sigma_mm[size_t(s)];
      jamb_err.push_back(std::abs(dr.jamb_thickness_mm[size_t(s)] - truth));
    }
  }
  auto q = [](std::vector<double> v, double p) {
    std::sort(v.begin(), v.end());
    return v.empty() ? NAN : v[std::min(v.size() - 1, size_t(p * double(v.size())))];
  };
  std::printf("doors found %d (%d with both sides in view) of 40; gap error median %.2f p95 %.2f worst %.2f mm, "
              "within 2 sigma %d/%d; jamb error median %.2f p95 %.2f worst %.2f mm, within 2 sigma %d/%d\n",
              gap_n, seen, q(gap_err, 0.5), q(gap_err, 0.95), q(gap_err, 1), gap_in, gap_n, q(jamb_err, 0.5),
              q(jamb_err, 0.95), q(jamb_err, 1), jamb_in, jamb_n);
  EXPECT_GE(seen, 10);
  EXPECT_GE(gap_in, int(std::ceil(0.9 * gap_n))) << gap_in << " of " << gap_n;
  EXPECT_GT(jamb_n, 0);
  EXPECT_GE(jamb_in, int(std::ceil(0.9 * jamb_n))) << jamb_in << " of " << jamb_n;
}

// A closed leaf flush with the wall panels leaves no opening in the line: no door, with the reason.
TEST(DoorProfile, FlushClosedDoorIsNoOpening) {
  DoorDraw d = draw(3);
  d.open = false;
  const auto res = laser::analyze(line_points(d, 3), laser::Options{}, kFloor);
  EXPECT_FALSE(res.door);
  EXPECT_FALSE(res.door_reason.empty());
}

// Too little evidence: a line that sees one jamb only (the left half of the view) is no door.
TEST(DoorProfile, OneJambIsNoDoor) {
  const DoorDraw d = draw(5);
  std::vector<laser::LaserPoint> half;
  for (const auto& p : line_points(d, 5))
    if (p.X[0] < d.offset) half.push_back(p);
  const auto res = laser::analyze(half, laser::Options{}, kFloor);
  EXPECT_FALSE(res.door);
  EXPECT_FALSE(res.door_reason.empty());
}
