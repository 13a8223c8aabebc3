#include <gtest/gtest.h>

#include <cmath>

#include "binocle/scanning.hpp"

using namespace binocle;

namespace {
// A vertical-ish laser plane through the origin at pan angle `pan_deg` meets a scene made of a
// wall at Z = 1000 mm with a door jamb face at Z = 900 mm for X in [100, 150]: points along the stripe.
std::vector<cv::Vec4f> stripe_on_scene(double pan_deg, bool with_jamb) {
  std::vector<cv::Vec4f> pts;
  const double t = std::tan(pan_deg * M_PI / 180);
  for (double y = -200; y <= 200; y += 5) {
    double z = 1000, x = t * z;
    if (with_jamb && t * 900 >= 100 && t * 900 <= 150) {
      z = 900;
      x = t * z;
    }
    pts.push_back(cv::Vec4f(float(x), float(y), float(z), 0));
  }
  return pts;
}
// A horizontal stripe crossing the scene (ordered by X): the jump shows between neighbours.
std::vector<cv::Vec4f> horizontal_stripe(bool with_jamb) {
  std::vector<cv::Vec4f> pts;
  for (double x = -400; x <= 400; x += 5) {
    const double z = (with_jamb && x >= 100 && x <= 150) ? 900 : 1000;
    pts.push_back(cv::Vec4f(float(x), 0.f, float(z), 1));
  }
  return pts;
}
}  // namespace

TEST(Scanning, DiscontinuityIsTheLargestJumpWithinAStripe) {
  ScanOptions opt;
  const Discontinuity d = find_discontinuity(horizontal_stripe(true), opt);
  ASSERT_TRUE(d.found);
  EXPECT_NEAR(d.jump_mm, 100, 1e-6);
  EXPECT_NEAR(d.near_point.z, 900, 1e-6);
  EXPECT_FALSE(find_discontinuity(horizontal_stripe(false), opt).found);
  // Jumps between different stripes do not count.
  std::vector<cv::Vec4f> two = {cv::Vec4f(0, 0, 500, 0), cv::Vec4f(0, 0, 1500, 1)};
  EXPECT_FALSE(find_discontinuity(two, opt).found);
}

TEST(Scanning, PatrolHaltFocusedMeasuredPatrol) {
  ScanOptions opt;
  ActiveScanner scanner(opt);
  // Patrol sweeps back and forth within the range while the robot may move.
  double last = -1e9;
  for (int i = 0; i < 6; ++i) {
    const ScanCommand c = scanner.update(horizontal_stripe(false));
    EXPECT_EQ(c.mode, ScanMode::patrol);
    EXPECT_TRUE(c.robot_may_move);
    EXPECT_GE(c.pan_deg, opt.patrol_pan_min_deg);
    EXPECT_LE(c.pan_deg, opt.patrol_pan_max_deg);
    EXPECT_NE(c.pan_deg, last);
    last = c.pan_deg;
  }
  // A jamb appears: HALT, robot stops, lasers aim at the region of interest.
  ScanCommand c = scanner.update(horizontal_stripe(true));
  EXPECT_EQ(c.mode, ScanMode::halt);
  EXPECT_FALSE(c.robot_may_move);
  const cv::Vec2d aim = scanner.angles_toward(scanner.region_of_interest());
  EXPECT_NEAR(aim[0], std::atan2(scanner.region_of_interest().x, 900) * 180 / M_PI, 1e-9);
  // The region spans both edges of the jamb face (x = 100 and 150 mm at Z = 900).
  const cv::Vec2d region = scanner.region_pan_deg();
  EXPECT_NEAR(region[0], std::atan2(100, 900) * 180 / M_PI, 0.5);
  EXPECT_NEAR(region[1], std::atan2(150, 900) * 180 / M_PI, 0.5);
  int frames = 0;
  while ((c = scanner.update(stripe_on_scene(c.pan_deg, true))).mode != ScanMode::measured) {
    EXPECT_FALSE(c.robot_may_move);
    if (c.mode == ScanMode::focused) {
      EXPECT_GE(c.pan_deg, region[0] - opt.focused_half_width_deg - 1e-9);
      EXPECT_LE(c.pan_deg, region[1] + opt.focused_half_width_deg + 1e-9);
    }
    ASSERT_LT(++frames, 100);
  }
  // The raster is dense: (region + 2 * half-width) / step + 1 lines.
  const int lines = int(std::floor((region[1] - region[0] + 2 * opt.focused_half_width_deg) / opt.focused_step_deg + 1e-9)) + 1;
  EXPECT_EQ(frames, opt.halt_frames - 1 + lines);
  EXPECT_TRUE(c.measurement_ready);
  EXPECT_EQ(scanner.collected().size(), size_t(lines) * stripe_on_scene(0, true).size());
  // Some collected points lie on the jamb face (Z = 900).
  EXPECT_TRUE(std::any_of(scanner.collected().begin(), scanner.collected().end(),
                          [](const cv::Vec4f& p) { return std::abs(p[2] - 900) < 1e-3; }));
  c = scanner.update({});
  EXPECT_EQ(c.mode, ScanMode::patrol);
}

// Seed 000's obstacle-like discontinuity: with a floor plane, a jump whose near side lies on the
// floor (e.g. a far floor point after a near one) does not halt; one standing above it does.
TEST(Scanning, OnlyJumpsStandingAboveTheFloorCount) {
  ScanOptions opt;
  opt.floor_normal = {0, 1, 0};
  opt.floor_d_mm = 300;  // floor at Y = 300 mm
  std::vector<cv::Vec4f> on_floor, above;
  for (double x = -200; x <= 200; x += 5) {
    on_floor.push_back(cv::Vec4f(float(x), 295.f, float(x < 0 ? 1000 : 1100), 0));  // 5 mm high
    above.push_back(cv::Vec4f(float(x), 200.f, float(x < 0 ? 1000 : 1100), 0));     // 100 mm high
  }
  EXPECT_FALSE(find_discontinuity(on_floor, opt).found);
  const Discontinuity d = find_discontinuity(above, opt);
  ASSERT_TRUE(d.found);
  EXPECT_NEAR(d.near_point.z, 1000, 1e-3);
  // The near side decides the range: a far side beyond max_range_mm (a doorway) still counts.
  opt.max_range_mm = 1050;
  EXPECT_TRUE(find_discontinuity(above, opt).found);
  opt.max_range_mm = 950;
  EXPECT_FALSE(find_discontinuity(above, opt).found);
  // FOCUSED with a floor: vertical fans pan, horizontal fans tilt over the height range.
  opt.max_range_mm = 3000;
  ActiveScanner sc(opt);
  ScanCommand c = sc.update(above);
  ASSERT_EQ(c.mode, ScanMode::halt);
  std::vector<double> tilts;
  while ((c = sc.update(above)).mode != ScanMode::measured) {
    ASSERT_LT(tilts.size(), 200u);
    if (c.mode != ScanMode::focused) continue;
    EXPECT_EQ(c.aim_for_roll(90)[0], c.pan_deg);
    tilts.push_back(c.aim_for_roll(0)[1]);
  }
  ASSERT_GE(tilts.size(), 3u);
  // From 250 mm above the floor (1000 mm ahead, the origin 300 mm above it) down to 60 mm.
  EXPECT_NEAR(tilts.front(), std::atan2(50, 1000) * 180 / M_PI, 0.2);
  EXPECT_NEAR(tilts.back(), std::atan2(240, 1000) * 180 / M_PI, 0.2);
}

TEST(Scanning, InvalidOptionsAreRejected) {
  ScanOptions opt;
  opt.patrol_step_deg = 0;
  std::string why;
  EXPECT_FALSE(opt.validate(&why));
  EXPECT_NE(why.find("patrol_step_deg"), std::string::npos);
  EXPECT_ANY_THROW(ActiveScanner{opt});
}
