// Door-jamb thickness from the left image (issue #6): laser::analyze finds the door, each jamb's
// inner-face position and its front face's depth; the thickness shows in the image only as the
// inner face (normal across the opening), a few pixels wide. Both of its vertical edges (the front
// corner and the back edge) are fitted per image row to a sub-pixel two-edge profile, then a
// robust line over the hundreds of rows the jamb spans; the rays of the two lines, against the
// front plane and the inner face through the corner, give the thickness.
// Error budget: thickness ~ Z (u_f - u_b) / (u_b - cx), so 0.3 mm needs u_f - u_b to ~0.04 px at
// 1.5 m; the depth of the front face matters only as thickness / Z (1 mm of Z: 0.013 mm), but the
// door's yaw (from the two front faces' depths) turns the inner faces, and the back-edge ray meets
// them at a grazing angle: 1 mm of front-depth difference across 800 mm, ~0.15 mm of thickness.
#pragma once
#include <array>
#include <limits>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/io.hpp"
#include "binocle/laser_measure.hpp"
#include "binocle/rig.hpp"

namespace binocle::laser {

struct JambImageOptions {
  double min_height_mm = 60;       // rows fitted: the jamb between these heights above the floor
  double max_height_mm = 1500;     // (clipped to the image)
  double max_thickness_mm = 60;    // the back edge is searched up to this far behind the front face
  double search_px = 3;            // the front corner is searched this far either side of the laser's
  int margin_px = 4;               // pixels of each outer level beside the inner face in a row's fit
  double min_step = 6;             // a row whose level steps are smaller (image DN) is skipped
  int min_rows = 30;               // rows (after outlier rejection) for a jamb to be measured
  double outlier_sigmas = 3;       // line fit: rows farther than this x 1.4826 MAD are dropped
  double ransac_px = 0.5;          // line fit: rows farther than this from the RANSAC line are dropped
  bool rectified = false;          // the image is the rectified left; else the raw left (rig's K, D, R1, P1)
  // With a right image: the front plane (depth and yaw) from the two front corners triangulated
  // from their left and right image lines, in place of the lasers' front faces (which then only
  // place the search windows). The corners are within ~0.01 px in both images, so from 1.1 m
  // (~77 px of disparity) their depth is known to ~0.2 mm; the door prior may be from another
  // pose (e.g. the lasers' door from further back, moved by odometry: laser::advance).
  // Without the lasers' front faces (front_mm NaN) the windows are placed with the door's
  // distance_mm as both jambs' front depth.
  bool front_from_stereo = false;
  // With a right image: its back-edge thickness combined with the left one's (by their lines'
  // scatter); false: the left camera's alone (the right image then only triangulates).
  bool combine_right = true;

  bool validate(std::string* why) const;
  json to_json() const;
};
// The one field list of JambImageOptions: to_json (--dump-config, records) and from_json (--config).
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(JambImageOptions, min_height_mm, max_height_mm, max_thickness_mm, search_px, margin_px, min_step, min_rows, outlier_sigmas, ransac_px, rectified, front_from_stereo, combine_right)

// One image row's profile fitted with three levels and two edges e0 < e1 (px, in the profile's
// coordinates: sample k covers [k - 0.5, k + 0.5]); each pixel integrates the profile over its
// width (a box; the simulator's supersampling and a camera's fill factor). The outer levels are
// linear in u (a texture gradient), the middle one constant.
struct RowEdges {
  bool ok = false;
  double e0 = 0, e1 = 0;
  double level[3] = {0, 0, 0};  // left, middle, right (at the edges)
  double rms = 0;               // residual, DN
  bool at_limit = false;        // an edge ended at its search range's end (or at min_width)
};
// e0 searched in [e0_lo, e0_hi], e1 in [e1_lo, e1_hi], e1 - e0 >= min_width.
RowEdges fit_row_edges(const std::vector<double>& profile, double e0_lo, double e0_hi, double e1_lo,
                       double e1_hi, double min_width = 0.2);

// A line u = a + b (v - v0) in the rectified left image, fitted robustly to per-row edges.
struct EdgeLine {
  double a = 0, b = 0, v0 = 0;
  int rows = 0;       // inliers
  double rms_px = 0;  // inlier residual
  double at(double v) const { return a + b * (v - v0); }
};
// pts: (u, v). RANSAC (inliers within ransac_px), then least squares with iterative rejection
// beyond min(ransac_px, outlier_sigmas x 1.4826 MAD); rows = 0 when fewer than 2 points remain.
EdgeLine fit_edge_line(const std::vector<cv::Point2d>& pts, double outlier_sigmas, double ransac_px);

struct JambFit {
  bool ok = false;
  std::string why;           // when not ok
  EdgeLine front, back;      // rectified left image
  double v_px = 0;           // the row where the rays are taken (the fitted rows' middle)
  double thickness_mm = 0;        // the left camera's, or both cameras' combined
  double thickness_left_mm = 0;   // from the left image's back edge
  // With a right image: its lines (right rectified image), the thickness from its back edge
  // (against the same inner face), its weight in thickness_mm, and the stereo check: the back
  // edge triangulated from its two lines (NaN: not measured).
  EdgeLine right_front, right_back;
  double thickness_right_mm = std::numeric_limits<double>::quiet_NaN();
  double weight_right = 0;
  double thickness_stereo_mm = std::numeric_limits<double>::quiet_NaN();
  // front_from_stereo: the triangulated front corner (lateral, forward mm in the door's frame; NaN:
  // not used).
  double corner_lateral_mm = std::numeric_limits<double>::quiet_NaN();
  double corner_front_mm = std::numeric_limits<double>::quiet_NaN();
  json to_json() const;
};

// The door of `res` as seen after the robot moved forward_mm straight ahead along the floor
// (along fwd, the camera's z projected onto the floor) and lateral_mm to its right, without
// turning: positions across and along the floor shift, the floor plane stays. turn_deg: then
// turned by this (+ toward the right) about the vertical through the left camera; the door's
// corners (edge_lateral_mm, front_mm) and middle turn the other way about it.
void advance(Result& res, double forward_mm, double lateral_mm = 0, double turn_deg = 0);

// Measures both jambs of res.door (left, right) on `image` (BGR or grey; of a BGR image only blue
// and green are used, which a red laser line does not reach, so a laser-on frame works too) and,
// where a jamb is measured, replaces its jamb_thickness_mm and sets door.jamb_method = "image".
// Needs res.door and res.floor; rig with rectification. camera_frame: res was analysed from
// points in the left camera frame (the live pipeline's), else the left rectified frame. The image
// may be 8-bit or float (a mean of frames from one pose). Throws bad_input on an image of the
// wrong size or type, Error(usage) on bad options.
// right_image (optional; the right camera's image of the same pose, raw or rectified as `image`):
// both edges are fitted there too; each camera's back-edge ray meets the inner face through that
// camera's own front corner, and the two thicknesses are combined by the inverse variance of
// their back lines (rms^2 / rows, scaled by d thickness / d u; combine_right false: the left's
// alone); the corner and back edge are also
// triangulated from their two lines as a check (thickness_stereo_mm; ~27 mm of depth per px of
// disparity at 1.5 m, so a coarse one).
std::array<JambFit, 2> measure_jambs(Result& res, const cv::Mat& image, const Rig& rig,
                                     const JambImageOptions& options, bool camera_frame = false,
                                     const cv::Mat& right_image = cv::Mat());

}  // namespace binocle::laser
