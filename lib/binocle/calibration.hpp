// Camera calibration (docs/formats.md#binocle-calibrate): board detection over image folders,
// mono and stereo calibration with outlier-view rejection, rectification, and the report that
// says how far the result can be trusted (reprojection, epipolar and transfer errors, corner
// spacing, planarity, coverage, tilts, parameter and depth uncertainty).
//
// Units: board geometry is in the unit of Board::square (mm for a real rig; "square units" when
// the size is unknown, as for the opencv-doc chessboards). T and all lengths follow that unit.
#pragma once
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/board.hpp"
#include "binocle/io.hpp"
#include "binocle/rig.hpp"

namespace binocle {
class Progress;
}

namespace binocle::calib {

struct DetectOptions {
  bool sector_based = false;  // chessboard: cv::findChessboardCornersSB (slower, ~0.4 s per VGA image)
  // chessboard: sub-pixel window half-size = this fraction of the smallest adjacent corner
  // distance in the image (px), clamped to [3, 11]. Keeps the window inside one square, where the
  // two edges through the corner are straight even under lens distortion and blur.
  double subpix_window_fraction = 0.35;
  // chessboard: Gaussian blur (sigma, px; 0 = none) of the image cornerSubPix works on. On a sharp
  // image cornerSubPix's bilinear sampling pulls corners towards pixel boundaries ("pixel
  // locking", +-0.05 px on the rendered sets); the blur is point-symmetric about a saddle, so it
  // removes most of that without moving the corner.
  double subpix_blur_sigma = 1.5;
  // charuco: sub-pixel window half-size = this fraction of the white gap between a corner and the
  // nearest marker (px, from the smallest marker side in the image), clamped to [2, 11].
  double charuco_window_fraction = 1.0;
  // chessboard, charuco: after cornerSubPix, fit a blurred-saddle model to the raw pixels around
  // each corner (within the same window, at most +-6 px; pixel area modelled). Free of pixel
  // locking: corner RMS vs truth 0.015 px on chessboard_stereo, 0.022 px on charuco_stereo.
  bool saddle_fit = true;
  int threads = 0;  // detection threads; 0 = hardware concurrency
  bool validate(std::string* why) const;
  json to_json() const;
};

// The board found (or not) in one image.
struct Detection {
  fs::path file;
  cv::Size image_size;  // 0x0 when unreadable
  bool found = false;
  std::string problem;  // why it is unusable: "unreadable: ...", "no board found"
  std::vector<cv::Point2f> points;  // image points, px
  std::vector<int> ids;             // feature id of each point (index into Board::object_points())
};

Detection detect_board(const cv::Mat& image, const Board& board, const DetectOptions& options);
// Reads and detects every file in parallel; unreadable files become detections with a problem.
std::vector<Detection> detect_all(const std::vector<fs::path>& files, const Board& board,
                                  const DetectOptions& options, Progress* progress = nullptr);

struct CalibrateOptions {
  Board board;
  DetectOptions detect;
  DistortionModel model = DistortionModel::plumb_bob;  // plumb_bob: k1 k2 p1 p2 k3
  // Outlier views: a view whose RMS reprojection error (px) exceeds
  // max(median + outlier_k * 1.4826 * MAD, outlier_floor_ratio * median) is dropped and the
  // calibration repeated, for at most outlier_rounds rounds. outlier_k <= 0 disables rejection.
  double outlier_k = 3.0;
  double outlier_floor_ratio = 1.5;
  int outlier_rounds = 3;
  int min_views = 3;          // fewer usable views -> job_failed
  double alpha = 0.0;         // rectification: 0 = only valid pixels, 1 = all pixels
  cv::Size coverage_grid{8, 6};  // cells over the image for the coverage fraction
  double coverage_warn = 0.6;    // warn when fewer cells than this fraction hold corners
  double tilt_warn_deg = 20.0;   // warn when the largest board tilt is below this
  // Distances (length unit) for the depth-uncertainty table; empty = 10, 20, 50, 100 baselines.
  std::vector<double> depth_distances;
  // Pair names (left file stem with "left"/"L" removed, e.g. "03" for left03.jpg, or the stem
  // itself) held out of the calibration and evaluated afterwards.
  std::vector<std::string> hold_out;
  bool validate(std::string* why) const;
  json to_json() const;
};

// A view ready for calibration: board points and the image points of one or both cameras.
struct View {
  std::string name;
  std::vector<cv::Point3f> object;
  std::vector<cv::Point2f> left, right;  // right empty for mono
};

// The pair name used in reports and hold-out lists.
std::string pair_name(const fs::path& left_file);

// Builds stereo views from paired detections (common feature ids; right ordering made
// consistent with the left). Pairs missing the board on either side are skipped.
std::vector<View> stereo_views(const std::vector<std::pair<Detection, Detection>>& pairs, const Board& board);
std::vector<View> mono_views(const std::vector<Detection>& detections, const Board& board);

struct Result {
  Rig rig;
  json report;       // "binocle.calibration/1" (without meta; the tool adds it)
  cv::Mat coverage;  // BGR picture of the corner coverage (left | right)
  std::vector<std::string> warnings;
};

// Calibrates from views. Throws job_failed when fewer than min_views remain or OpenCV fails.
Result calibrate_mono(const std::vector<View>& views, cv::Size image_size, const CalibrateOptions& options);
Result calibrate_stereo(const std::vector<View>& views, cv::Size image_size, const CalibrateOptions& options);

// Accuracy of a rectified stereo rig on views (held-out or calibration views).
struct StereoEvaluation {
  int views = 0, points = 0;
  double epipolar_rms_px = 0, epipolar_mean_px = 0, epipolar_max_px = 0;  // |dy| after rectification
  double transfer_rms_px = 0;  // left-image board pose -> R,T -> right image, vs detected right points
  double spacing_mean = 0;     // mean triangulated adjacent-corner distance (length unit)
  double spacing_error_pct = 0;  // mean of (distance / true distance - 1) * 100 over adjacent pairs
  double spacing_rms_pct = 0;    // RMS of the per-edge relative errors, %
  double planarity_rms = 0;      // RMS distance of triangulated corners to their best plane (length unit)
  json to_json() const;
};
StereoEvaluation evaluate_stereo(const Rig& rig, const std::vector<View>& views, const Board& board);

// The whole job of `binocle-calibrate stereo|mono` on image lists: detection, pairing checks,
// hold-out split, calibration, evaluation. Throws bad_input for empty/unpaired/mixed-size inputs
// or when no board is found anywhere; job_failed when calibration cannot succeed.
Result run_stereo(const std::vector<fs::path>& left, const std::vector<fs::path>& right,
                  const CalibrateOptions& options, Progress* progress = nullptr);
Result run_mono(const std::vector<fs::path>& images, const CalibrateOptions& options,
                Progress* progress = nullptr);


// --- Laser planes (seed 004's mono scanner, stereo cross-checks) -------------------------------
// Images of one laser line falling on the board at several poses: the board pose comes from its
// corners (solvePnP with the calibrated left camera), the laser pixels (sub-pixel centre across
// the line) are intersected with the board plane, and a plane is fitted to all poses' points
// robustly (RANSAC, then least squares on the inliers).
struct LaserOptions {
  Board board;
  double min_redness = 30;   // laser pixel: R - max(G, B) (8-bit) at least this
  double inlier_tol = 0.5;   // RANSAC inlier distance to the plane (length unit, mm)
  int ransac_iterations = 500;
  uint64_t seed = 0;         // RANSAC sampling
  int min_poses = 2;         // the line must be seen on at least this many board poses
  bool validate(std::string* why) const;
  json to_json() const;
};

struct LaserView {
  std::string name;
  bool board_found = false;
  std::vector<cv::Point2d> pixels;  // laser centre pixels on the board
  std::vector<cv::Point3d> points;  // the same on the board plane, left camera frame
};

// Extracts the laser points of one image (BGR); `rig` supplies the left camera.
LaserView laser_view(const cv::Mat& image, const Rig& rig, const LaserOptions& o);

struct PlaneFit {
  cv::Vec4d plane{0, 0, 0, 0};  // [nx ny nz d], |n| = 1, n.X = d, d >= 0
  int points = 0, inliers = 0;
  double rms = 0;               // inlier RMS distance (length unit)
};
PlaneFit fit_plane_robust(const std::vector<cv::Point3d>& points, double inlier_tol, int iterations,
                          uint64_t seed);

struct LaserResult {
  PlaneFit fit;
  json report;  // "binocle.laser_calibration/1"
};
// Throws bad_input when no board is found anywhere, job_failed with fewer than min_poses views.
LaserResult calibrate_laser(const std::vector<fs::path>& images, const Rig& rig, const LaserOptions& o,
                            Progress* progress = nullptr);

}  // namespace binocle::calib
