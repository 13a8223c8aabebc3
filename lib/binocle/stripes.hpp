// Laser stripes: segmentation, sub-pixel centre lines, labelling and the crossing point of two
// lasers (seeds 000 and 004; docs/formats.md#binocle-stripes).
//
// A stripe is a bright line a few pixels wide. A near-horizontal stripe is measured once per
// image column (its centre v at integer u), a near-vertical one once per image row (centre u at
// integer v). One pass over the image finds the pixels above the threshold; each run of such
// pixels across a column (or row) no wider than `max_width_px` is a candidate, whose centre is
// found to a fraction of a pixel by one of three methods:
//   centroid  seed 000: sum(I*y)/sum(I) over the run plus a margin, local background removed
//   gaussian  weighted least-squares fit of a parabola to ln(I) (a Gaussian profile)
//   steger    zero of the first derivative of the Gaussian-smoothed profile (Steger 1998),
//             refined by Newton steps on the continuous smoothed profile
// Saturated pixels (>= saturation_level in the input) are left out of the Gaussian fit; the
// centroid and Steger estimates of a clipped, symmetric top stay unbiased.
// Candidates are linked into stripes by continuity (neighbouring columns, small jumps). The default
// segmentation (`automatic`) takes the laser-off frame when there is one, else the laser's colour
// estimated from the image (chroma), else brightness; with chroma only stripe-like chains are kept
// (StripeOptions::structure).
#pragma once
#include <limits>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/io.hpp"

namespace binocle {

enum class CentreMethod { centroid, gaussian, steger };
std::string to_string(CentreMethod m);
CentreMethod centre_method_from_string(const std::string& s);  // throws bad_input

// How the stripe response (the 8-bit image whose bright ridges are the stripes) is formed.
enum class Segmentation {
  brightness,  // the chosen channel of the image
  red,         // HSV ranges (seed 004: [0,50,50]-[10,255,255] and [170,50,50]-[180,255,255]); V inside
  green,       // HSV range [40,50,50]-[80,255,255]; V inside
  difference,  // laser-on minus laser-off (needs the off frame), of the chosen channel
  ratio,       // (on - off) / off, scaled by the off frame's median: the laser light relative to the
               // ambient light, free of the surface's albedo (a textured surface does not bias the
               // centre); off is floored at ratio_floor against noise in dark areas
  chroma,      // the laser's colour estimated from the image (estimate_laser_colour): the image projected
               // on the laser's chroma direction, less its local mean (a box of chroma_box_px)
  automatic    // "auto": with a laser-off frame difference (binocle-stripes: ratio for stereo pairs);
               // else chroma when the image holds a coloured laser (estimate_laser_colour), else brightness
};
std::string to_string(Segmentation s);
Segmentation segmentation_from_string(const std::string& s);  // throws bad_input

// Which stripes to look for.
enum class StripeOrientation {
  horizontal,  // near-horizontal stripes, one centre per column
  vertical,    // near-vertical stripes, one centre per row
  both         // both; a stripe steeper than 45 deg is kept from the row scan, else from the column scan
};
std::string to_string(StripeOrientation o);
StripeOrientation stripe_orientation_from_string(const std::string& s);  // throws bad_input

struct StripeOptions {
  Segmentation segmentation = Segmentation::automatic;
  std::string channel = "max";  // brightness/difference channel of a colour image: max, gray, red, green, blue
  // HSV ranges for `red` / `green` (OpenCV H in 0..180). A second range is used when hsv_lo2/hi2 are set.
  std::vector<int> hsv_lo1{0, 50, 50}, hsv_hi1{10, 255, 255}, hsv_lo2{170, 50, 50}, hsv_hi2{180, 255, 255};
  int ratio_floor = 16;         // ratio: smallest laser-off grey level divided by (darker pixels use this)
  int median_ksize = 0;         // median filter aperture (0 = off, 3 or 5)
  bool clahe = false;           // contrast-limited adaptive histogram equalisation of the response
  int tophat_px = 0;            // background subtraction: white top-hat with a square of this size (0 = off)
  int threshold = 0;            // grey level of the response a stripe pixel reaches (0 = automatic)
  int min_contrast = 20;        // a centre's peak must exceed its local background by this (grey levels)
  double noise_contrast = -1;   // automatic threshold on a difference/ratio response (the laser light
                                // alone): min_contrast becomes this many sigmas of the response's noise
                                // (the hysteresis estimate) when that is lower, at least 4 grey levels
                                // (a dim laser far below 20 levels over a clean background is still a
                                // stripe). 0 = off; -1 = auto: binocle-stripes uses 8 for stereo pairs with
                                // laser-off frames, else off; extract_stripes takes auto as off
  int hysteresis = -1;          // automatic threshold: runs down to background + weak_contrast extend a
                                // stripe that reaches the threshold (>= 3 such points) elsewhere (dim
                                // grazing parts). 1 = on, 0 = off, -1 = auto: binocle-stripes turns it on
                                // for stereo pairs with laser-off frames, else off (mono, colour) (it can carry a stripe across a depth
                                // edge onto the surface behind: mono_laser's obstacle widths);
                                // extract_stripes itself takes auto as off
  int weak_contrast = 0;        // hysteresis: peak over the local background a continuation's centre needs
                                // (grey levels; 0 = automatic: 6 sigma of the response's noise, from its
                                // 50th-90th percentile spread, in [4, min_contrast])
  int weak_min_points = 16;     // hysteresis: a horizontal chain of continuations alone (fewer than 3
                                // points reach the threshold: a dim piece of stripe on a far surface) is
                                // kept when it has this many points (0 = never), its skipped columns
                                // measured again at the position interpolated along it (down to 4 sigma
                                // of the noise). Vertical ones are not kept: mostly light along an
                                // occluding edge that the vertical laser grazes (door jambs)
  int ridge = 0;                // dim stripes by their direction (stripes_ridge.hpp): ridge centres whose
                                // strength integrated along the ridge over ridge_length_px reaches ridge_z
                                // robust sigmas of that strength over the image add their runs, measured
                                // on the response smoothed like the detection, down to 3 sigma of its
                                // noise. 1 on, 0 off (the default: on corridor_door_near it also finds the
                                // far, faint stripes, mostly matched wrong; docs/robustness.md); needs a
                                // difference/ratio response and the automatic threshold
  int ridge_length_px = 15;     // ridge: samples along the ridge the strength is integrated over, px
  double ridge_z = 6.0;         // ridge: threshold in robust sigmas of the integrated strength (a false-alarm rate)
  int saturation_level = 250;   // input pixels at or above this are saturated (excluded from fits)
  CentreMethod method = CentreMethod::gaussian;
  double steger_sigma_px = 1.5; // Steger: smoothing scale, px
  StripeOrientation orientation = StripeOrientation::both;
  int max_width_px = 15;        // runs above threshold wider than this are not a stripe (px)
  int max_gap_px = 4;           // continuity: columns (rows) a stripe may skip
  double max_jump_px = 2.0;     // continuity: centre change per column (row) step, px
  int min_points = 12;          // shorter chains are dropped
  int grid_k = 1;               // seed 004's k x k grid: 1 = full resolution, k > 1 = k x k block means
  int refit_narrow = -1;        // difference/ratio: a run too narrow for its stripe (a dim stripe just
                                // reaching the threshold) is measured again with a margin from the
                                // stripe's width at half the run's maximum. 1 = on, 0 = off, -1 = auto:
                                // on for stereo pairs, off for mono (it adds a stripe's dim partial end
                                // pixels, and mono widths come from the sub-pixel ends)
  int chroma_box_px = 15;       // chroma: side of the box whose mean is the local background, px
  double chroma_sigma_px = 1.0; // chroma: Gaussian smoothing of the chroma before the background, px (0 = off)
  double min_chroma = 12.0;     // auto/chroma: a coloured laser lifts its pixels' chroma over their
                                // local background by at least this, grey levels
  int structure = -1;           // stripe-like structure only (a chain is kept when it is min_length_px long
                                // and covers min_coverage of it,
                                // its widths and peaks agree within max_width_spread / max_peak_spread
                                // and its centre line is smooth
                                // within max_roughness_px): 1 on, 0 off, -1 = auto: on for chroma
                                // (texture and JPEG chroma noise pass it); off for red/green (on the real
                                // carpet their HSV masks merge the line with the carpet and it would go too)
  int min_length_px = 20;       // structure: extent of a stripe along its direction, px
  double min_coverage = 0.75;   // structure: points per scan line of that extent (a stripe is continuous)
  double max_width_spread = 0.5;  // structure: MAD of the widths over their median, at most
  double max_peak_spread = 0.5;   // structure: MAD of the peaks (contrast over the local background) over their median
  double max_roughness_px = 0.5;  // structure: median |second difference| of the centres along it, px
  double end_edge_px = 1.5;     // with a laser-off frame: a stripe end moves to the off image's step
                                // edge (the silhouette of the face the stripe ends on) when one is
                                // found within this of it, px (0 = off; full resolution only)

  bool validate(std::string* why) const;
};
json to_json(const StripeOptions& o);
// Reads the fields present in `j` over `o`; throws bad_input naming the key.
void from_json(const json& j, StripeOptions& o, const std::string& name_for_errors = "options");

struct StripePoint {
  double u = 0, v = 0;    // centre, px, in the input image
  double width = 0;       // full width at half maximum across the stripe, px
  double peak = 0;        // peak response above the local background, grey levels
};

struct Stripe {
  int id = 0;
  bool horizontal = true;  // true: one point per column (points sorted by u); false: per row (by v)
  std::vector<StripePoint> points;
  bool weak = false;  // found from continuations alone (StripeOptions::weak_min_points): stereo takes
                      // it through a laser plane only, never by row matching
  // Sub-pixel ends along the stripe (u for horizontal, v for vertical; NaN for stripes shorter than
  // 8 points): where the stripe's integrated cross-section (background removed) falls to
  // nothing, located as the last full point + 1/2 + the remaining integrated light in units of
  // the plateau's (exact for a pixel-area cut at an edge and for any symmetric blur of it).
  // Where that finds the light going on past the end, the along-stripe profile's half-light
  // transition (the lit fraction over a plateau line from 20 scan lines, less the level just past
  // it), unless that level is above 0.1 of the plateau. With a laser-off frame, either moves to
  // the off image's step edge within StripeOptions::end_edge_px (the face's own edge).
  double end_lo = std::numeric_limits<double>::quiet_NaN(), end_hi = std::numeric_limits<double>::quiet_NaN();
  // Position of the stripe across its direction at `s` (u for horizontal, v for vertical),
  // linearly interpolated between points no farther apart than `max_gap`; false outside.
  bool across_at(double s, double* t, double max_gap = 1.5) const;
};

// Angle of a stripe's principal direction from the image rows, deg in [0, 90].
double stripe_angle_deg(const Stripe& st);

// Crossing of a horizontal and a vertical stripe, or of two stripes of one scan class at least 25 deg
// apart (horizontal_id then the flatter one) (seed 000's correspondence anchor), located
// by intersecting lines fitted to each stripe near the crossing. Within 1.5 FWHM (+2 px) of the
// other stripe, a stripe's centres are taken from that same line fit (its own profiles there
// hold both stripes' light).
struct StripeCrossing {
  int horizontal_id = 0, vertical_id = 0;
  cv::Point2d uv;
};

struct StripeSet {
  std::vector<Stripe> stripes;
  std::vector<StripeCrossing> crossings;
  int threshold_used = 0;
  Segmentation segmentation_used = Segmentation::brightness;  // what `automatic` resolved to
  cv::Vec3d laser_bgr{0, 0, 0};  // chroma: the laser's unit chroma direction (B, G, R; sums to 0)
};

// The laser's colour, estimated from a BGR image (and its laser-off frame when there is one): the
// chroma (colour less its grey part) of each pixel over its local mean; the most chromatic 0.2 %
// of the pixels (every second pixel and row) vote with their chroma direction. `coloured` when
// their mean chroma reaches min_chroma and their directions agree (mean resultant length >= 0.4;
// directions at random give about 1/sqrt(voters), under 0.25).
struct LaserColour {
  bool coloured = false;
  cv::Vec3d bgr{0, 0, 0};  // unit chroma direction (B, G, R), components sum to 0
  double chroma = 0;       // the voters' mean chroma along bgr, grey levels
};
LaserColour estimate_laser_colour(const cv::Mat& image, const cv::Mat& off, const StripeOptions& o);

// What `automatic` segmentation resolves to for this image (and off frame); others are returned as they are.
Segmentation resolve_segmentation(const cv::Mat& image, const cv::Mat& off, const StripeOptions& o,
                                  LaserColour* colour = nullptr);

// The stripe response of an image (CV_8U), after segmentation, median, CLAHE and top-hat.
// `off` may be empty unless segmentation is `difference` (then it must have the image's size).
// `automatic` is resolved first (resolve_segmentation); chroma estimates the laser's colour unless
// `colour` gives it.
cv::Mat stripe_response(const cv::Mat& image, const cv::Mat& off, const StripeOptions& o,
                        const LaserColour* colour = nullptr);

// Finds, measures and labels the stripes. `image` is CV_8UC1 or CV_8UC3 (BGR); `off` as above.
// Ids are 0, 1, ... in order (horizontal stripes top to bottom, then vertical left to right).
// Throws bad_input when `off` is needed and missing or of another size.
StripeSet extract_stripes(const cv::Mat& image, const cv::Mat& off, const StripeOptions& o);

// Sub-pixel centre of one profile p[0..n) whose stripe pixels are at [a, b] (inclusive), with
// margin pixels either side for the background and tails. `sat[i]` marks saturated pixels (may
// be null). Returns false when no centre could be measured. Exposed for tests and benchmarks.
bool profile_centre(const float* p, const unsigned char* sat, int n, int a, int b, int margin,
                    const StripeOptions& o, double* centre, double* width, double* peak);

// Draws the centre lines (and crossings) over an image, for people.
cv::Mat draw_stripes(const cv::Mat& image, const StripeSet& set);

json to_json(const StripeSet& set, const std::string& camera);

}  // namespace binocle
