// Triangulation of laser stripes (docs/formats.md#binocle-stripes):
//  - stereo: centre-line points of the left and right images matched on the same rectified row
//    (epipolar constraint: a left point against the right stripe's sub-pixel crossing of its row,
//    whichever way either was scanned), ambiguities resolved by stripe label, laser-plane support
//    and the crossing anchor, and
//    triangulated through Q (X, Y, Z in the left rectified camera frame, mm);
//  - mono: each centre-line pixel's ray intersected with its calibrated laser plane n.X = d
//    (X, Y, Z in the camera frame, mm) -- the rigorous form of seed 004's distance and width
//    formulas, which assume a pinhole at a fixed calibration distance.
#pragma once
#include <array>
#include <optional>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/rig.hpp"
#include "binocle/stripes.hpp"

namespace binocle {

// Raw (distorted) pixels of the left (right = false) or right camera -> rectified pixels,
// through R1/P1 or R2/P2. Requires rectification (throws bad_input otherwise).
std::vector<cv::Point2d> rectify_points(const Rig& rig, bool right, const std::vector<cv::Point2d>& raw);

// The same stripes with every point moved into the rectified image (orientation and ids kept;
// a stripe's points stay sorted along it).
StripeSet rectify_stripes(const Rig& rig, bool right, const StripeSet& raw);

// Rectified left pixel (u, v) with disparity d = u_left - u_right -> left rectified camera (mm).
cv::Point3d triangulate_rectified(const cv::Mat& Q, double u, double v, double disparity_px);

// Intersection of the ray through normalized image point (x, y) with plane n.X = d (camera
// frame). nullopt when the ray is (nearly) parallel or the point is behind the camera.
std::optional<cv::Point3d> intersect_ray_plane(const cv::Point2d& normalized, const cv::Vec4d& plane);

struct StereoMatchOptions {
  double min_disparity_px = 1.0;     // nearer than this disparity (far away) is rejected, px
  double max_disparity_px = 1000.0;  // larger disparity (too near) is rejected, px
  double min_row_slope = 0.05;       // a horizontal stripe flatter than this |dv/du| cannot be matched on a row
  double max_jump_px = 3.0;          // disparity change between neighbouring matches of a stripe, px
  int smooth_half_px = 5;            // horizontal stripes: local line fit over +-this many columns before
                                     // row matching (0 = off); trades detail along the stripe for precision
  double max_turn_deg = 10.0;        // a stripe is matched as pieces between turns sharper than this (over 8
                                     // points either side): two lasers crossing at a small angle, a depth
                                     // edge (0 = off), deg
  bool smooth_rows = true;            // ... stripes scanned per row (steeper than 45 deg) too: their centre
                                     // noise across the stripe is the disparity's noise
  double plane_check_px = 1.0;       // laser-plane assist: the predicted right point must lie this close
                                     // (across the stripe) to a right stripe, px
  bool plane_filter = false;         // a stripe pair with most of its row matches on one laser plane (within
                                     // plane_check_px of its disparity) keeps only the matches on it
  bool plane_fuse = true;            // such a pair's disparities become the inverse-variance mean of the row
                                     // match and the plane's (for a flat stripe the plane is the better one)
  int plane_only = -1;               // 1: left points no right stripe confirms (too dim or too oblique in the
                                     // right view, cut by its border) are triangulated on their stripe's
                                     // laser plane alone (ray-plane, the mono path; from_plane 2). 0: off.
                                     // -1 = auto: binocle-stripes turns it on for frames with laser-off
                                     // frames (match_stereo takes auto as off). Off with colour
                                     // segmentation: the live door measurement (red, test_live_sim) lost
                                     // the door with it (not investigated yet)
  double plane_agree_px = 0.5;       // ... when the stripe's matched points lie on that plane: median
                                     // disparity residual at most this, px, over >= 8 of them
  double diagonal_deg = 20.0;        // a left and a right stripe of different scan classes (per column /
                                     // per row) are matched when both run within this of 45 deg, deg
  bool validate(std::string* why) const;
};

struct StripePair {
  int left_id = 0, right_id = 0;
  cv::Point2d left, right;  // rectified pixels, same row (left.y == right.y)
};

struct StereoResult {
  std::vector<StripePair> pairs;
  std::vector<cv::Vec4d> points3d;  // X, Y, Z (mm, left rectified camera), left stripe id
  std::vector<char> from_plane;     // per pair: 0 = row match; 1 = depth from the laser plane, checked on a
                                    // right stripe (row match degenerate); 2 = laser plane alone, no right
                                    // stripe there (right_id -1; StereoMatchOptions::plane_only)
  int flat_unmatched = 0;           // left points of horizontal stripes left unmatched (flatter than
                                    // min_row_slope along the row and no laser plane to resolve them)
};

// Matches rectified left and right stripes and triangulates the pairs.
//
// A stripe running along a rectified row (a horizontal laser on a surface facing the rig: the
// laser fan then nearly contains the baseline) meets every row along its whole length, so the
// row says nothing about where along the stripe the match is: such points are geometrically
// unmatchable from the images alone. When the frame's laser planes are known (`planes_rect`,
// n.X = d in the left rectified frame; the servo-steered lasers' calibrated planes), those points
// are triangulated on the stripe's laser plane (the plane that the stripe's points, projected
// into the right image, put on a right stripe most often) and kept only when the predicted
// right point lies on that right stripe within plane_check_px. The other points stay unmatched
// and are counted in flat_unmatched.
StereoResult match_stereo(const StripeSet& left_rect, const StripeSet& right_rect, const cv::Mat& Q,
                          const StereoMatchOptions& o = {}, const std::vector<cv::Vec4d>& planes_rect = {});

// Laser planes of the left camera frame (n.X = d) expressed in the left rectified frame (X_rect = R1 X).
std::vector<cv::Vec4d> planes_to_rectified(const Rig& rig, const std::vector<cv::Vec4d>& planes_cam);

struct MonoOptions {
  double min_range_mm = 10.0;     // a plane is assigned to a stripe when its points fall in this
  double max_range_mm = 10000.0;  // depth (Z) range, mm
  bool validate(std::string* why) const;
};

struct MonoResult {
  std::vector<cv::Vec4d> points3d;  // X, Y, Z (mm, camera frame), stripe id
  std::vector<int> plane_of_stripe; // per stripe (index into the planes), -1 = none
  // Per stripe: its sub-pixel ends (Stripe::end_lo, end_hi) on its plane, mm; NaN where unmeasured.
  std::vector<std::array<cv::Point3d, 2>> stripe_ends;
};

// Triangulates raw-pixel stripes of one camera with laser planes (Nx4 rows [nx ny nz d]).
// Each stripe is given, of the planes that put (nearly) most of its points in the depth range, the
// one with the farthest median depth (see triangulation.cpp).
MonoResult triangulate_mono(const Camera& cam, DistortionModel model, const StripeSet& raw,
                            const std::vector<cv::Vec4d>& planes, const MonoOptions& o = {});

// Rows of an Nx4 laser_planes matrix.
std::vector<cv::Vec4d> planes_from_mat(const cv::Mat& laser_planes);

}  // namespace binocle
