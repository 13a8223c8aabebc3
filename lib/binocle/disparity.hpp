// Dense stereo matching on rectified pairs (docs/formats.md#binocle-disparity).
//
// Conventions: the input pair is rectified (rows are epipolar lines); disparity d = x_left -
// x_right in pixels of the full-resolution left image, >= 0; invalid = +inf (never guessed).
// OpenCV's ×16 fixed point never leaves this module.
//
// Methods:
//  - bm:         OpenCV StereoBM (SAD block matching, seed 002)
//  - sgbm:       OpenCV StereoSGBM, MODE_SGBM_3WAY with the tuned settings of issue 4 (seed 001)
//  - census-sgm: ours — 9×7 census (64-bit), Hamming + truncated absolute difference cost averaged
//                over a 3×3 box, semi-global aggregation over 8 paths in uint16, AVX-512 or AVX2
//                by CPU (P2 adaptive to edges),
//                two threads (forward/backward passes meet in the middle), left-right check,
//                sub-pixel, median, speckle removal, a wider median at hole borders, uniqueness
//                confidence.
#pragma once
#include <string>

#include <opencv2/core.hpp>

#include "binocle/io.hpp"
#include "binocle/rig.hpp"

namespace binocle {

enum class DisparityMethod { bm, sgbm, census_sgm };
std::string to_string(DisparityMethod m);
DisparityMethod disparity_method_from_string(const std::string& s);  // throws bad_input

enum class Subpixel { none, parabola, equiangular };
std::string to_string(Subpixel s);
Subpixel subpixel_from_string(const std::string& s);  // throws bad_input

struct DisparityOptions {
  DisparityMethod method = DisparityMethod::census_sgm;
  // Disparities searched: [0, max_disp), px of the full-resolution image. A multiple of 16
  // (OpenCV's constraint and our SIMD width); with downscale f, max_disp / f must be too.
  int max_disp = 128;
  // Matching window, px (odd). 0 = method default: bm 15, sgbm 5. census-sgm uses a fixed
  // 9×7 census window and ignores it.
  int block_size = 0;
  // Smoothness penalties for a ±1 px change / a larger jump. 0 = method default:
  // sgbm 8·25 and 32·25 (block 5, grayscale); census-sgm 10 and 120 (Hamming units, 0..63).
  int p1 = 0, p2 = 0;
  // census-sgm: P2 is divided by (1 + |ΔI| / p2_gradient) along a path, so depth edges at
  // intensity edges are cheap (0 = constant P2). Grey levels.
  int p2_gradient = 30;
  // census-sgm: matching cost = mean over a cost_window² box (1 or 3) of the census Hamming
  // distance plus min(|ΔI|, ad_cap), the pair's absolute grey-level difference (AD-census;
  // grey levels, 0..192, 0 = census only).
  int cost_window = 3;
  int ad_cap = 0;
  int paths = 8;                 // census-sgm: 4 (horizontal + vertical) or 8 (plus diagonals)
  // Uniqueness margin, percent: the best cost must beat every other (non-adjacent) disparity
  // by this margin, else the pixel is invalid. 0 = method default (sgbm 5, census-sgm 5, bm 15).
  int uniqueness = 0;
  bool lr_check = true;          // left-right consistency (census-sgm, sgbm disp12MaxDiff)
  int lr_max_diff = 1;           // px
  Subpixel subpixel = Subpixel::equiangular;  // census-sgm; OpenCV methods do their own
  int speckle_window = 100;      // px: connected regions smaller than this are invalidated (0 = off)
  double speckle_range = 2.0;    // px: neighbours within this disparity step are connected
  bool median = true;            // census-sgm: 3×3 median of valid disparities before speckle removal
  // census-sgm, after speckle removal: valid pixels within hole_border px of an invalid one take the
  // median of the valid disparities in a (2·hole_median + 1)² window (px of the matching grid; 0 = off).
  // SGM's streaks and foreground fattening sit at the borders of occlusions and mismatches, and
  // row-wise filling of the holes would carry them across.
  int hole_median = 0;
  int hole_border = 3;
  bool edge_filter = false;      // edge-aware post-filter: weighted median guided by the left image
  // census-sgm: textureless pixels are invalid: the grey-level standard deviation in the 9×7 window around
  // the pixel must reach this (grey levels; 0 = off). Sensor noise alone gives ~1-2.
  double min_texture = 3.0;
  int texture_radius = 7;  // px: only pixels farther than this from any textured pixel are invalidated
  // census-sgm: a pixel within texture_radius of texture whose 9×7 standard deviation is below
  // flat_confidence_texture (grey levels: noise only) is invalid unless its confidence reaches
  // flat_min_confidence (0 = off).
  double flat_confidence_texture = 1.5;
  double flat_min_confidence = 0.3;
  // census-sgm: a pixel inside a low-texture region (the min_texture rule) keeps SGM's value when its
  // confidence reaches this, as flat_min_confidence near texture: its cost curve has one clear minimum
  // (0..1; 0 = off: always invalid).
  double flat_keep_confidence = 0.0;
  // ... and, when > 0, only when its matching cost at the winner (as flat_max_cost, 0..85) is at most this
  // too: a clear minimum of the aggregated curve can be carried in by SGM, a low cost of its own cannot.
  int flat_keep_max_cost = 0;
  // census-sgm: both texture thresholds (min_texture, flat_confidence_texture) are lowered to this multiple
  // of the left image's noise when that is smaller: sigma from the median absolute response of the 3×3
  // Laplacian-difference mask (Immerkær), so a quiet image's weak texture counts as texture while a
  // noise-only patch (std ~ sigma) stays flat. Never raises them. 0 = off (fixed thresholds).
  double texture_noise_factor = 0.0;
  // census-sgm: a low-texture pixel (either rule above) whose matching cost at the winner (the 3×3 mean of
  // census Hamming + AD, 0..85) is at most this keeps its value: its weak texture matched (sensor noise
  // alone matches at ~16-32). Not when its census has < 4 bits set (a uniform patch). 0 = off.
  int flat_max_cost = 0;
  // Pixels whose confidence (0..1, see DisparityResult) is below this are invalidated.
  double min_confidence = 0.0;
  // Speed: compute on images pyrDown'ed this many times (factor 2^downscale), report the result
  // in full-resolution px on the full-resolution grid (nearest upsampling).
  int downscale = 0;
  // Region of interest in the left image, px; empty = whole image. Outside it: invalid.
  cv::Rect roi;
  // sgbm/census-sgm: give the left margin (x < d) disparities by letting matches leave the right
  // image (sgbm: images padded on the left by max_disp; ours: constant cost there).
  bool left_margin = true;
  int threads = 0;               // 0 = all cores (census-sgm uses at most 2, one per pass)
  // Also a filled map (DisparityResult::filled, binocle-disparity --fill), built from the map before the
  // texture rules (census-sgm's value where only they invalidated it: SGM carried it in, unconfirmed):
  // with hole_median 0, its hole-border median of radius fill_hole_median (px, 0 = off) first; then every
  // invalid pixel takes the background along its row: the smaller of the medians of the fill_row_median
  // nearest valid disparities to the hole's left and to its right (occlusions lie beside the nearer
  // surface along the epipolar line; the medians step over streaks at the hole's border). Every pixel
  // whose value is not the measured one is marked (filled_mask); `disparity` itself stays unfilled.
  bool fill = false;
  int fill_row_median = 5;   // valid pixels per side, 1..64 (1 = the nearest, as the KITTI devkit's fill)
  int fill_hole_median = 3;  // px, 0..15

  bool validate(std::string* why) const;
  json to_json() const;
  // Fills fields present in j (same keys as to_json); throws bad_input naming the key.
  static DisparityOptions from_json(const json& j, const std::string& name_for_errors);
  // Method-dependent defaults resolved (block_size, p1, p2, uniqueness).
  DisparityOptions resolved() const;
};

// The most accurate census-sgm: the AD term (ad_cap 40), the hole-border median (hole_median 5),
// flat_max_cost 16, no 3×3 median.
// Not the default: it costs ~15 % more time, and it moves the occluding edges so that obstacle
// widths from the left image alone miss (far_box -4 .. -13 %); with the right image too
// (obstacles::detect's right_image) they hold (ObstaclesSim.BoxWidthsWithin3PercentWithTheAccurateDisparity).
DisparityOptions accurate_preset();

// A preset for >= 30 fps on 640×480: census-sgm, 4 paths, downscale 1, no median, no hole median.
DisparityOptions realtime_preset();

struct DisparityResult {
  cv::Mat disparity;   // CV_32F, full-resolution left grid, px; +inf = invalid
  cv::Mat confidence;  // CV_32F 0..1 (1 - best/second-best cost; bm/sgbm: 1 where valid); 0 = invalid
  cv::Mat filled;       // with options.fill: CV_32F, disparity with its holes filled (+inf where nothing to fill from)
  cv::Mat filled_mask;  // with options.fill: CV_8U, 255 = filled differs from disparity (a hole filled, or a
                        // hole-border value replaced); 0 = the measured value
  double valid_fraction = 0;  // share of finite disparities
  double time_ms = 0;         // matching time (no io)
};

// Computes the disparity of a rectified pair (8-bit grey or BGR, same size). Throws bad_input
// on different sizes or options a method does not allow.
DisparityResult compute_disparity(const cv::Mat& left, const cv::Mat& right, const DisparityOptions& options);

// A dense reference for benchmarks: OpenCV SGBM-3WAY with the options' sgbm settings (method is
// ignored; sgbm defaults = the tuned settings), its right-view matcher, and ximgproc's WLS filter
// guided by the left image (lambda 8000, sigma 1.5: OpenCV's sample defaults). Grey, px, +inf invalid.
cv::Mat sgbm_wls_disparity(const cv::Mat& left, const cv::Mat& right, const DisparityOptions& options);

// Depth (mm, +inf = invalid) of each pixel through the rig's Q.
cv::Mat depth_from_disparity(const cv::Mat& disparity, const Rig& rig);
// Point cloud (mm, left rectified camera frame) of the valid pixels with their colours.
PointCloud point_cloud_from_disparity(const cv::Mat& disparity, const cv::Mat& left_bgr, const Rig& rig,
                                      double max_depth_mm = 1e9);

// A colour visualisation (turbo-like colormap, black = invalid) with a scale bar labelled in px
// below the image. max_disp <= 0: the largest finite value.
cv::Mat colorize_disparity(const cv::Mat& disparity, double max_disp = 0);

// KITTI-style row-wise filling: each invalid pixel takes the smaller (background) of the nearest
// valid disparities to its left and right on the row.
cv::Mat fill_invalid_rowwise(const cv::Mat& disparity);

// Errors against ground truth (CV_32F, +inf / <= 0 = unknown), threshold in px.
struct DisparityErrors {
  double bad = 0;          // share of GT-valid pixels that are invalid or off by > threshold
  double bad_filled = 0;   // the same after fill_invalid_rowwise
  double bad_valid = 0;    // among GT-valid pixels we answered
  double density = 0;      // share of GT-valid pixels we answered
  long long count = 0;     // GT-valid pixels (inside mask)
  json to_json() const;
};
DisparityErrors evaluate_disparity(const cv::Mat& estimate, const cv::Mat& truth, double threshold_px,
                                   const cv::Mat& mask = cv::Mat());

namespace detail {
// Our matcher on 8-bit grey images of equal size; writes disparity (CV_32F, +inf invalid) and
// confidence (CV_32F), and when match_cost is given the matching cost at the integer winner (CV_8U,
// Hamming units with the AD term, 255 = invalid or a census with < 4 bits set, as in a uniform patch).
// Options must be resolved and valid.
void census_sgm(const cv::Mat& left_grey, const cv::Mat& right_grey, const DisparityOptions& o,
                cv::Mat& disparity, cv::Mat& confidence, cv::Mat* match_cost = nullptr);
// Noise standard deviation of an 8-bit grey image, grey levels (DisparityOptions::texture_noise_factor).
double noise_sigma(const cv::Mat& grey);
// The hole-border median (DisparityOptions::hole_median, hole_border) on a disparity map in place.
void median_at_hole_borders(cv::Mat& disparity, int radius, int border, int max_disp);
}  // namespace detail

}  // namespace binocle

namespace binocle {

// One pair from files to files (the body of binocle-disparity, callable from tests).
struct DisparityOutputs {
  fs::path disparity;   // PFM (required)
  fs::path png16;       // KITTI 16-bit PNG
  fs::path color;       // colour visualisation with a scale bar
  fs::path confidence;  // PFM of the confidence (0..1)
  fs::path depth;       // depth PFM, mm (needs a rig)
  fs::path ply;         // coloured point cloud, mm (needs a rig)
  fs::path filled;      // PFM of the filled map (DisparityOptions::fill; set by process_pair when given)
  fs::path filled_mask; // 8-bit PNG, 255 = filled pixel (needs filled)
};
struct PairInput {
  fs::path left, right;
  std::optional<Rig> rig;  // rectification; with `rectify` the images are raw and rectified first
  std::string rig_name;    // for messages
  bool rectify = false;
};
// Reads, checks sizes (left vs right, rig vs images), matches, writes every requested output
// atomically (nothing is written when any check fails) and returns the output record fields:
// disparity, [png16, color, confidence, depth, ply, filled, filled_mask, filled_fraction], valid_fraction,
// time_ms, width, height.
json process_pair(const PairInput& in, const DisparityOptions& options, const DisparityOutputs& out);

}  // namespace binocle
