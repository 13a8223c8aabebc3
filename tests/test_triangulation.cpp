// Triangulation against analytic geometry: a distorted, slightly rotated stereo rig; laser planes
// cutting a slanted wall (their intersection is a known 3D line).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <opencv2/calib3d.hpp>

#include "binocle/error.hpp"
#include "binocle/triangulation.hpp"

using namespace binocle;

namespace {

Rig stereo_rig() {
  Rig rig;
  rig.image_size = {640, 480};
  rig.left.K = cv::Matx33d(600, 0, 322, 0, 602, 238, 0, 0, 1);
  rig.left.D = (cv::Mat_<double>(1, 5) << -0.12, 0.03, 0.001, -0.0005, 0);
  Camera r;
  r.K = cv::Matx33d(605, 0, 318, 0, 604, 243, 0, 0, 1);
  r.D = (cv::Mat_<double>(1, 5) << -0.1, 0.02, -0.0008, 0.0004, 0);
  rig.right = r;
  cv::Mat R;
  cv::Rodrigues(cv::Vec3d(0.01, -0.02, 0.005), R);
  rig.R = cv::Matx33d(R);
  rig.T = cv::Vec3d(-60, 0.5, 0.3);
  rig.update_essential();
  rig.compute_rectification(0);
  return rig;
}

cv::Vec3d unit(cv::Vec3d v) { return v / cv::norm(v); }

// Pixel of a point in the rectified left / right image (X in the left rectified frame).
cv::Point2d project_rect(const cv::Mat& P, const cv::Vec3d& X) {
  const cv::Matx34d p(P);
  const cv::Vec3d x = p * cv::Vec4d(X[0], X[1], X[2], 1);
  return {x[0] / x[2], x[1] / x[2]};
}

// The 3D line where plane n.X = d meets plane m.X = e: point and direction.
void plane_line(const cv::Vec4d& a, const cv::Vec4d& b, cv::Vec3d* p, cv::Vec3d* dir) {
  const cv::Vec3d n(a[0], a[1], a[2]), m(b[0], b[1], b[2]);
  *dir = unit(n.cross(m));
  // Solve n.p = d, m.p = e, dir.p = 0.
  const cv::Matx33d A(n[0], n[1], n[2], m[0], m[1], m[2], (*dir)[0], (*dir)[1], (*dir)[2]);
  *p = A.solve(cv::Vec3d(a[3], b[3], 0), cv::DECOMP_LU);
}

// A stripe sampled at integer columns (horizontal) or rows (vertical) along the image of a 3D line.
Stripe line_stripe(const cv::Mat& P, const cv::Vec3d& p0, const cv::Vec3d& dir, bool horizontal, int id, double s0,
                   double s1) {
  const cv::Point2d a = project_rect(P, p0 - 300 * dir), b = project_rect(P, p0 + 300 * dir);
  Stripe st;
  st.id = id;
  st.horizontal = horizontal;
  for (int s = int(std::ceil(s0)); s <= int(s1); ++s) {
    // The image of a 3D line is a 2D line.
    const double f = horizontal ? (s - a.x) / (b.x - a.x) : (s - a.y) / (b.y - a.y);
    const double t = horizontal ? a.y + f * (b.y - a.y) : a.x + f * (b.x - a.x);
    st.points.push_back(horizontal ? StripePoint{double(s), t, 3.5, 100} : StripePoint{t, double(s), 3.5, 100});
  }
  return st;
}

}  // namespace

TEST(Triangulation, RawPixelsRectifyOntoOneRowAndTriangulateExactly) {
  const Rig rig = stereo_rig();
  cv::RNG rng(1);
  std::vector<cv::Point3d> Xl;
  for (int i = 0; i < 200; ++i)
    Xl.emplace_back(rng.uniform(-200.0, 200.0), rng.uniform(-150.0, 150.0), rng.uniform(400.0, 2000.0));
  std::vector<cv::Point3d> Xr;
  for (const auto& X : Xl) {
    const cv::Vec3d x = rig.R * cv::Vec3d(X.x, X.y, X.z) + rig.T;
    Xr.emplace_back(x[0], x[1], x[2]);
  }
  const auto pl = project_points(rig.left, rig.model, Xl);
  const auto pr = project_points(*rig.right, rig.model, Xr);
  const auto rl = rectify_points(rig, false, pl);
  const auto rr = rectify_points(rig, true, pr);
  const cv::Matx33d R1(rig.R1);
  for (size_t i = 0; i < Xl.size(); ++i) {
    EXPECT_NEAR(rl[i].y, rr[i].y, 1e-6);
    const cv::Point3d X = triangulate_rectified(rig.Q, rl[i].x, rl[i].y, rl[i].x - rr[i].x);
    const cv::Vec3d truth = R1 * cv::Vec3d(Xl[i].x, Xl[i].y, Xl[i].z);
    EXPECT_NEAR(cv::norm(cv::Vec3d(X.x, X.y, X.z) - truth), 0.0, 1e-4 * truth[2] / 1000) << i;
  }
}

TEST(Triangulation, RectifyingNeedsARectifiedRig) {
  Rig rig = stereo_rig();
  rig.P1.release();
  try {
    rectify_points(rig, false, {{1, 1}});
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ExitCode::bad_input);
    EXPECT_NE(std::string(e.what()).find("rectification"), std::string::npos);
  }
}

TEST(Triangulation, RayPlaneIntersectionIsExactThroughDistortion) {
  const Rig rig = stereo_rig();
  // A floor laser tilted down in front of the camera (seed 004's range 80-130 mm).
  const cv::Vec3d n = unit({0, -0.8, -0.6});
  const cv::Vec4d plane(n[0], n[1], n[2], -60);
  std::vector<cv::Point3d> X;
  for (double x = -40; x <= 40; x += 10)
    for (double z = 80; z <= 130; z += 5) {
      const double y = (plane[3] - n[0] * x - n[2] * z) / n[1];
      X.emplace_back(x, y, z);
    }
  const auto px = project_points(rig.left, rig.model, X);
  const auto xn = undistort_to_normalized(rig.left, rig.model, px);
  for (size_t i = 0; i < X.size(); ++i) {
    const auto Y = intersect_ray_plane(xn[i], plane);
    ASSERT_TRUE(Y);
    EXPECT_NEAR(cv::norm(*Y - X[i]), 0.0, 1e-6) << i;
  }
  EXPECT_FALSE(intersect_ray_plane({0, 0}, {1, 0, 0, 10}));                 // ray in the plane's direction
  EXPECT_FALSE(intersect_ray_plane({0, 0}, {0, 0, 1, -100}));               // plane behind the camera
}

TEST(Triangulation, MonoStripesGetTheirOwnPlane) {
  const Rig rig = stereo_rig();
  // Seed 004's four lasers: floor, ceiling, left and right walls, seen 80-130 mm ahead.
  const std::vector<cv::Vec4d> planes{{0, 1, 0, 40}, {0, -1, 0, 40}, {-1, 0, 0, 50}, {1, 0, 0, 50}};
  StripeSet set;
  // An obstacle face at Z = 100 mm: each laser draws a segment on it.
  for (int k = 0; k < 4; ++k) {
    std::vector<cv::Point3d> X;
    for (double s = -30; s <= 30; s += 0.5)
      X.push_back(k < 2 ? cv::Point3d(s, k == 0 ? 40 : -40, 100) : cv::Point3d(k == 2 ? -50 : 50, s, 100));
    const auto px = project_points(rig.left, rig.model, X);
    Stripe st;
    st.id = k;
    st.horizontal = k < 2;
    for (const auto& p : px) st.points.push_back({p.x, p.y, 3, 100});
    set.stripes.push_back(st);
  }
  const MonoResult res = triangulate_mono(rig.left, rig.model, set, planes, {50, 500});
  ASSERT_EQ(res.plane_of_stripe, (std::vector<int>{0, 1, 2, 3}));
  ASSERT_EQ(res.points3d.size(), 4u * 121u);
  for (const auto& p : res.points3d) EXPECT_NEAR(p[2], 100.0, 1e-6);
  // The obstacle's width along the floor laser: 60 mm between the end points.
  const auto& a = res.points3d.front();
  const auto& b = res.points3d[120];
  EXPECT_NEAR(std::hypot(b[0] - a[0], b[1] - a[1]), 60.0, 1e-6);
  EXPECT_THROW(triangulate_mono(rig.left, rig.model, set, {}, {}), Error);
}

TEST(Triangulation, DualLineStereoMatchesOnRowsWithTheCrossingAnchor) {
  const Rig rig = stereo_rig();
  // A slanted wall Z = 600 + 0.3 X (left rectified frame), two lasers crossing on it, plus a
  // second vertical laser parallel to the first (an ambiguity the anchor resolves).
  const cv::Vec3d wn = unit({-0.3, 0, 1});
  const cv::Vec4d wall(wn[0], wn[1], wn[2], 600 * wn[2]);
  const cv::Vec3d hn = unit({0.25, 1, 0.1}), vn = unit({1, -0.08, -0.05}), v2n = vn;
  const cv::Vec4d hl(hn[0], hn[1], hn[2], 5), vl(vn[0], vn[1], vn[2], 10), v2l(v2n[0], v2n[1], v2n[2], 45);
  cv::Vec3d hp, hd, vp, vd, v2p, v2d;
  plane_line(hl, wall, &hp, &hd);
  plane_line(vl, wall, &vp, &vd);
  plane_line(v2l, wall, &v2p, &v2d);
  StripeSet L, R;
  L.stripes = {line_stripe(rig.P1, hp, hd, true, 0, 60, 580), line_stripe(rig.P1, vp, vd, false, 1, 40, 440),
               line_stripe(rig.P1, v2p, v2d, false, 2, 40, 440)};
  R.stripes = {line_stripe(rig.P2, hp, hd, true, 0, 20, 540), line_stripe(rig.P2, v2p, v2d, false, 1, 40, 440),
               line_stripe(rig.P2, vp, vd, false, 2, 40, 440)};  // right ids in another order
  // Crossing of the horizontal and the first vertical laser: a 3D point on all three planes.
  const cv::Matx33d A(hn[0], hn[1], hn[2], vn[0], vn[1], vn[2], wn[0], wn[1], wn[2]);
  const cv::Vec3d Xc = A.solve(cv::Vec3d(hl[3], vl[3], wall[3]), cv::DECOMP_LU);
  L.crossings = {{0, 1, project_rect(rig.P1, Xc)}};
  R.crossings = {{0, 2, project_rect(rig.P2, Xc)}};

  const StereoResult res = match_stereo(L, R, rig.Q);
  ASSERT_FALSE(res.pairs.empty());
  size_t n_v1 = 0, n_h = 0;
  for (size_t i = 0; i < res.pairs.size(); ++i) {
    const auto& p = res.pairs[i];
    EXPECT_DOUBLE_EQ(p.left.y, p.right.y);
    if (p.left_id == 1) {
      EXPECT_EQ(p.right_id, 2);
      ++n_v1;
    }
    if (p.left_id == 2) {
      EXPECT_EQ(p.right_id, 1);
    }
    if (p.left_id == 0) {
      EXPECT_EQ(p.right_id, 0);
      ++n_h;
    }
    // Truth: the left ray through the pixel meets the wall.
    const cv::Matx33d Kr(cv::Mat(rig.P1.colRange(0, 3)));
    const cv::Vec3d ray = Kr.inv() * cv::Vec3d(p.left.x, p.left.y, 1);
    const auto X = intersect_ray_plane({ray[0] / ray[2], ray[1] / ray[2]}, wall);
    ASSERT_TRUE(X);
    const cv::Vec4d& Y = res.points3d[i];
    EXPECT_NEAR(cv::norm(cv::Vec3d(Y[0], Y[1], Y[2]) - cv::Vec3d(X->x, X->y, X->z)), 0.0, 1e-3) << i;
    EXPECT_EQ(int(Y[3]), p.left_id);
  }
  EXPECT_GE(n_v1, 395u);  // every row of the vertical stripe seen in both images
  EXPECT_GE(n_h, 400u);   // the horizontal stripe where it is in both images and steep enough
}

TEST(Triangulation, PointsNoRightStripeConfirmsComeFromTheirLaserPlaneAlone) {
  const Rig rig = stereo_rig();
  const cv::Vec3d wn = unit({-0.3, 0, 1});
  const cv::Vec4d wall(wn[0], wn[1], wn[2], 600 * wn[2]);
  const cv::Vec3d vn = unit({1, -0.08, -0.05});
  const cv::Vec4d vl(vn[0], vn[1], vn[2], 10), other(vn[0], vn[1], vn[2], 45);  // `other`: a parallel laser
  cv::Vec3d vp, vd;
  plane_line(vl, wall, &vp, &vd);
  // The right camera sees the stripe on rows 40-240 only (the rest too dim or edge-on there).
  StripeSet L, R;
  L.stripes = {line_stripe(rig.P1, vp, vd, false, 0, 40, 440)};
  R.stripes = {line_stripe(rig.P2, vp, vd, false, 0, 40, 240)};
  auto count = [](const StereoResult& r, char source) {
    return std::count(r.from_plane.begin(), r.from_plane.end(), source);
  };
  StereoMatchOptions off;
  off.plane_only = 0;
  const StereoResult without = match_stereo(L, R, rig.Q, off, {other, vl});
  EXPECT_EQ(count(without, 2), 0);
  const long matched = count(without, 0);
  EXPECT_GE(matched, 195);

  StereoMatchOptions on;
  on.plane_only = 1;
  const StereoResult res = match_stereo(L, R, rig.Q, on, {other, vl});
  EXPECT_EQ(count(res, 0), matched);
  EXPECT_GE(count(res, 2), 195);  // rows 241-440
  const cv::Matx33d Kr(cv::Mat(rig.P1.colRange(0, 3)));
  for (size_t i = 0; i < res.pairs.size(); ++i) {
    if (res.from_plane[i] != 2) continue;
    EXPECT_EQ(res.pairs[i].right_id, -1);
    EXPECT_GT(res.pairs[i].left.y, 239.0);
    const cv::Vec3d ray = Kr.inv() * cv::Vec3d(res.pairs[i].left.x, res.pairs[i].left.y, 1);
    const auto X = intersect_ray_plane({ray[0] / ray[2], ray[1] / ray[2]}, wall);
    ASSERT_TRUE(X);
    const cv::Vec4d& Y = res.points3d[i];
    EXPECT_NEAR(cv::norm(cv::Vec3d(Y[0], Y[1], Y[2]) - cv::Vec3d(X->x, X->y, X->z)), 0.0, 1e-3) << i;
  }
  // Only a plane the matched points lie on is used: with the parallel laser's alone, none.
  EXPECT_EQ(count(match_stereo(L, R, rig.Q, on, {other}), 2), 0);
  EXPECT_EQ(count(match_stereo(L, R, rig.Q, {}, {other, vl}), 2), 0);  // auto is off in match_stereo
}

// A laser 11 deg off the rows (drawn walls_lasers scenes): its row match amplifies the centre noise
// by 1/sin(11 deg) = 5; the laser plane, known, measures the same disparity from the left point.
// Their inverse-variance mean (plane_fuse) is exact on exact centres and beats the row match alone
// on noisy ones.
TEST(Triangulation, FlatStripeFusesTheRowMatchWithItsLaserPlane) {
  const Rig rig = stereo_rig();
  const cv::Vec3d wn = unit({-0.3, 0, 1});
  const cv::Vec4d wall(wn[0], wn[1], wn[2], 600 * wn[2]);
  const cv::Vec3d hn = unit({0.19, 1, 0.05});
  const cv::Vec4d hl(hn[0], hn[1], hn[2], 40);
  cv::Vec3d hp, hd;
  plane_line(hl, wall, &hp, &hd);
  const Stripe l0 = line_stripe(rig.P1, hp, hd, true, 0, 80, 560), r0 = line_stripe(rig.P2, hp, hd, true, 0, 40, 520);
  const cv::Matx33d Kr(cv::Mat(rig.P1.colRange(0, 3)));
  // RMS of the 3D points against the wall along the left rays (mm), and how many.
  auto score = [&](const StereoResult& res, size_t* n) {
    double acc = 0;
    *n = res.pairs.size();
    for (size_t i = 0; i < res.pairs.size(); ++i) {
      const cv::Vec3d ray = Kr.inv() * cv::Vec3d(res.pairs[i].left.x, res.pairs[i].left.y, 1);
      const auto X = intersect_ray_plane({ray[0] / ray[2], ray[1] / ray[2]}, wall);
      const cv::Vec4d& Y = res.points3d[i];
      acc += std::pow(cv::norm(cv::Vec3d(Y[0], Y[1], Y[2]) - cv::Vec3d(X->x, X->y, X->z)), 2);
    }
    return std::sqrt(acc / std::max<size_t>(1, *n));
  };
  StereoMatchOptions row, fuse;
  row.plane_fuse = false;
  size_t n_exact = 0;
  StripeSet L, R;
  L.stripes = {l0};
  R.stripes = {r0};
  EXPECT_LT(score(match_stereo(L, R, rig.Q, fuse, {hl}), &n_exact), 1e-3);
  EXPECT_GE(n_exact, 400u);
  // 0.15 px of noise across the stripe in both images (the drawn scenes' centre-line RMS).
  cv::RNG rng(7);
  for (auto* st : {&L.stripes[0], &R.stripes[0]})
    for (auto& p : st->points) p.v += rng.gaussian(0.15);
  size_t n_row = 0, n_fuse = 0;
  const double e_row = score(match_stereo(L, R, rig.Q, row, {hl}), &n_row);
  const double e_fuse = score(match_stereo(L, R, rig.Q, fuse, {hl}), &n_fuse);
  EXPECT_EQ(n_fuse, n_row);
  EXPECT_GE(n_fuse, 400u);
  EXPECT_LT(e_fuse, 0.5 * e_row) << e_fuse << " vs " << e_row;
}

// Two lasers 14 deg apart crossing on the wall: the left image's linking carried each stripe on
// along the other line at the crossing (drawn walls_lasers draws 108, 111), the right one did not.
// Matched whole, the second half of a left stripe is row-matched to the wrong right stripe; matched
// as pieces between turns (max_turn_deg) it is not. (The right stripes are used once each, so two
// of the four left pieces stay unmatched here.)
TEST(Triangulation, StripeLinkedOntoAnotherLaserIsMatchedAsPieces) {
  const Rig rig = stereo_rig();
  const cv::Vec3d wn = unit({-0.3, 0, 1});
  const cv::Vec4d wall(wn[0], wn[1], wn[2], 600 * wn[2]);
  const cv::Vec3d Xc(15, 0, 600 + 0.3 * 15);  // on the wall: both lines pass here
  const cv::Vec3d an = unit({1, -0.12, -0.05}), bn = unit({1, 0.12, -0.05});
  const cv::Vec4d al(an[0], an[1], an[2], an.dot(Xc)), bl(bn[0], bn[1], bn[2], bn.dot(Xc));
  cv::Vec3d ap, ad, bp, bd;
  plane_line(al, wall, &ap, &ad);
  plane_line(bl, wall, &bp, &bd);
  const double vc = project_rect(rig.P1, Xc).y;
  auto chimera = [&](const cv::Vec3d& p0, const cv::Vec3d& d0, const cv::Vec3d& p1, const cv::Vec3d& d1, int id) {
    Stripe s = line_stripe(rig.P1, p0, d0, false, id, 40, std::floor(vc));
    const Stripe t = line_stripe(rig.P1, p1, d1, false, id, std::floor(vc) + 1, 440);
    s.points.insert(s.points.end(), t.points.begin(), t.points.end());
    return s;
  };
  StripeSet L, R;
  L.stripes = {chimera(ap, ad, bp, bd, 0), chimera(bp, bd, ap, ad, 1)};
  R.stripes = {line_stripe(rig.P2, ap, ad, false, 0, 40, 440), line_stripe(rig.P2, bp, bd, false, 1, 40, 440)};
  const cv::Matx33d Kr(cv::Mat(rig.P1.colRange(0, 3)));
  auto off_by = [&](const StereoResult& res, size_t* n) {  // pairs more than 1 mm off the wall
    size_t bad = 0;
    *n = res.pairs.size();
    for (size_t i = 0; i < res.pairs.size(); ++i) {
      const cv::Vec3d ray = Kr.inv() * cv::Vec3d(res.pairs[i].left.x, res.pairs[i].left.y, 1);
      const auto X = intersect_ray_plane({ray[0] / ray[2], ray[1] / ray[2]}, wall);
      const cv::Vec4d& Y = res.points3d[i];
      bad += cv::norm(cv::Vec3d(Y[0], Y[1], Y[2]) - cv::Vec3d(X->x, X->y, X->z)) > 1.0;
    }
    return bad;
  };
  StereoMatchOptions whole;
  whole.max_turn_deg = 0;
  size_t n_whole = 0, n_pieces = 0;
  const size_t bad_whole = off_by(match_stereo(L, R, rig.Q, whole), &n_whole);
  const StereoResult pieces = match_stereo(L, R, rig.Q);
  const size_t bad_pieces = off_by(pieces, &n_pieces);
  std::printf("  whole: %zu pairs, %zu off; pieces: %zu pairs, %zu off\n", n_whole, bad_whole, n_pieces, bad_pieces);
  EXPECT_GE(bad_whole, 100u);
  EXPECT_EQ(bad_pieces, 0u);
  EXPECT_GE(n_pieces, 390u);  // two pieces of about 200 rows
  for (const auto& p : pieces.pairs) EXPECT_TRUE(p.left_id == 0 || p.left_id == 1);  // the stripes' own ids
}
