// Depth models: disparity (px) -> distance (mm), fitted to measured pairs and scored honestly
// (docs/formats.md#binocle-fitdepth).
//
// Two families:
//  - polynomial of degree N: Z = c0 + c1·d + ... + cN·d^N (seed 002 uses N = 3);
//  - inverse (the stereo geometry): Z = k / (d − d0) [+ c], with k ≈ f·B (px·mm) and d0 the
//    disparity offset (cx1 − cx2 of the rectified pair, 0 for CALIB_ZERO_DISPARITY).
// Fitting is least squares in mm with Ceres, optionally with a robust loss. Scores on the fit
// data (R², RMSE, MAE, MAPE) are always optimistic; the cross-validated MAE (leave-one-out or
// k-fold) is what says how a model does on distances it has not seen, and picks the best model.
#pragma once
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "binocle/dataset.hpp"
#include "binocle/io.hpp"

// A region in options files: [x, y, width, height], null when empty (binocle-fitdepth's --roi).
template <>
struct nlohmann::adl_serializer<cv::Rect> {
  static void to_json(json& j, const cv::Rect& r) { j = r.area() > 0 ? json{r.x, r.y, r.width, r.height} : json(nullptr); }
  static void from_json(const json& j, cv::Rect& r) {
    if (j.is_null()) return void(r = cv::Rect());
    const auto v = j.get<std::vector<int>>();
    if (v.size() != 4) throw json::type_error::create(302, "a region is [x, y, width, height] or null", &j);
    r = cv::Rect(v[0], v[1], v[2], v[3]);
  }
};

namespace binocle {

// One measured pair. `source` names where it came from ("file.csv:12", a frame name).
struct DepthSample {
  double disparity_px = 0;
  double distance_mm = 0;
  std::string source;
};

enum class DepthModelKind { polynomial, inverse };

struct DepthModel {
  DepthModelKind kind = DepthModelKind::inverse;
  // polynomial: degree N, coefficients c0..cN (ascending powers of d, mm/px^i).
  // inverse: coefficients {k (px·mm), d0 (px)} or {k, d0, c (mm)} when with_offset.
  int degree = 0;
  bool with_offset = false;
  std::vector<double> coefficients;
  // Disparity range of the data the model was fitted to (px); outside it is extrapolation.
  double min_disparity_px = 0, max_disparity_px = 0;

  // Distance in mm; inverse model: +inf for d <= d0. NaN for a non-finite input.
  double distance_mm(double disparity_px) const;
  // "poly3", "inverse", "inverse+c".
  std::string name() const;
  int parameter_count() const;
  bool validate(std::string* why) const;
};

// A model YAML (cv::FileStorage, format "binocle.depth_model/1"); throws bad_input naming the
// file and the missing/malformed key.
DepthModel load_depth_model(const fs::path& path);
// `scores` (a JSON object of the fit figures) is stored as a flat map under `scores` (scalars
// only; one level of nesting flattened with "_"); provenance as `meta`.
void save_depth_model(const fs::path& path, const DepthModel& model, const json& scores = {},
                      const std::string& provenance = "");

enum class RobustLoss { none, huber, cauchy };
std::string to_string(RobustLoss loss);
RobustLoss robust_loss_from_string(const std::string& s);  // throws Error(usage)
inline void to_json(json& j, RobustLoss loss) { j = to_string(loss); }
inline void from_json(const json& j, RobustLoss& loss) { loss = robust_loss_from_string(j.get<std::string>()); }

struct DepthFitOptions {
  std::vector<int> polynomial_degrees = {3};  // polynomial models to fit (1..6); may be empty
  bool inverse = true;                        // fit Z = k / (d − d0)
  bool inverse_offset = false;                // also fit Z = k / (d − d0) + c
  RobustLoss loss = RobustLoss::none;         // robust loss against outliers
  double loss_scale_mm = 25.0;                // residual scale of the robust loss, mm
  int folds = 0;                              // cross-validation: 0 = leave-one-out, k >= 2 = k-fold
  uint64_t seed = 0;                          // shuffles the k-fold assignment
  int max_iterations = 200;                   // Ceres iterations per fit

  bool validate(std::string* why) const;
  json to_json() const;
};
// The one field list of DepthFitOptions: to_json (--dump-config, the metrics) and from_json (--config).
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(DepthFitOptions, polynomial_degrees, inverse, inverse_offset, loss, loss_scale_mm, folds, seed, max_iterations)

struct DepthFitScores {
  double r2 = 0;              // coefficient of determination on the fit data
  double rmse_mm = 0, mae_mm = 0;
  double mape_percent = 0;    // mean |error| / distance · 100
  double max_abs_error_mm = 0;
  std::optional<double> cv_mae_mm, cv_rmse_mm;  // unset when the folds are too small
  std::string cv_method;      // "loo" or "<k>-fold"
  int cv_folds = 0;
};

struct FittedDepthModel {
  DepthModel model;
  DepthFitScores scores;
  std::vector<double> residuals_mm;  // predicted − measured, per sample
  bool converged = false;
  int iterations = 0;
  bool best = false;
};

struct DepthFitReport {
  std::vector<FittedDepthModel> models;
  int best = -1;            // index into models
  std::string best_by;      // "cv_mae_mm" or "mae_mm" (when no model could be cross-validated)
  int samples = 0;
  json to_json() const;     // the `models` array and `best`, as in the metrics JSON
};

// Fits every model the options ask for. Throws job_failed when there are fewer samples than a
// model has parameters (naming the model), or no samples.
DepthFitReport fit_depth_models(const std::vector<DepthSample>& samples, const DepthFitOptions& options);

// Fits one model to samples (no cross-validation); used by fit_depth_models and by tests.
FittedDepthModel fit_depth_model(const std::vector<DepthSample>& samples, DepthModelKind kind, int degree,
                                 bool with_offset, const DepthFitOptions& options);

// Pairs read from CSV ("disparity,distance" per line; optional header; '#' comments) or
// JSON Lines ({"disparity_px": .., "distance_mm": ..}; "disparity"/"distance" accepted). In CSV
// "#" starts a comment anywhere on a line.
// The format is picked by extension (.csv / .jsonl, .json) or, for "-", by the first character.
// A malformed line -> bad_input naming the file and its line number.
// Pairs beyond these are not measurements (and their squares would overflow the fit).
inline constexpr double kMaxSampleDisparityPx = 1e6;
inline constexpr double kMaxSampleDistanceMm = 1e9;  // 1000 km

struct SampleReadResult {
  std::vector<DepthSample> samples;  // the usable pairs
  int rejected_disparity = 0;        // disparity <= 0, > kMaxSampleDisparityPx or non-finite (not used)
  int rejected_distance = 0;         // distance <= 0, > kMaxSampleDistanceMm or non-finite (not used)
  std::vector<std::string> rejected_sources;
};
SampleReadResult read_depth_samples(const std::string& path_or_dash);
SampleReadResult read_depth_samples(std::istream& in, const std::string& name, bool jsonl);
// Drops samples with non-positive/non-finite/out-of-range disparity or distance, counting them.
SampleReadResult screen_depth_samples(std::vector<DepthSample> samples);

// Collect mode: measures the robust disparity of the target region in every frame of a
// dataset with a known distance, and pairs them.
struct DepthCollectOptions {
  // Target region in the rectified left image, px; empty = the central `roi_fraction` box.
  cv::Rect roi;
  double roi_fraction = 0.3;     // width and height of the default central box, fraction of the image
  std::string disparity_dir;     // precomputed maps <dir>/<frame>.pfm|.png; empty = none
  // StereoSGBM when neither a map nor a `disparity` value is given (needs rig.yaml):
  int num_disparities = 192;     // search range, px, multiple of 16
  int block_size = 5;            // odd, px
  double min_valid_fraction = 0.2;  // fewer valid pixels in the region -> the frame is skipped
  // After SGBM: refine the region's disparity by aligning the left region with the shifted right
  // image (1-D Gauss-Newton on the target's pixels). SGBM's own subpixel step pulls disparities
  // towards whole pixels by up to ~0.25 px ("pixel locking"), 1.6 % of distance at 16 px.
  bool subpixel_refine = true;
  bool validate(std::string* why) const;
  json to_json() const;
};
// The one field list of DepthCollectOptions (roi as [x, y, width, height], null when empty).
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(DepthCollectOptions, roi, roi_fraction, disparity_dir, num_disparities, block_size, min_valid_fraction, subpixel_refine)
struct DepthCollectResult {
  std::vector<DepthSample> samples;
  std::vector<std::string> skipped;  // "frame: reason"
};
// Distance per frame: frames.jsonl `distance_mm` or `distance`, else truth/<frame>.json
// `objects[0].distance_mm`. Disparity: <disparity_dir>/<frame>.pfm|.png, else the record's
// `disparity` (a number in px, or a map path relative to the dataset), else SGBM.
DepthCollectResult collect_depth_samples(const Dataset& dataset, const DepthCollectOptions& options);

// Robust disparity of a region: median of the valid (finite, > 0) values after discarding
// those beyond 3 MADs of the first median. nullopt when fewer than min_valid_fraction are valid.
std::optional<double> robust_region_disparity(const cv::Mat& disparity, const cv::Rect& roi,
                                              double min_valid_fraction);

// Subpixel disparity of a region of a rectified pair (8-bit or float, one channel), starting from
// d_init and using only pixels whose `disparity` is within 1 px of it. nullopt when it fails.
std::optional<double> refine_region_disparity(const cv::Mat& left_rect, const cv::Mat& right_rect,
                                              const cv::Mat& disparity, const cv::Rect& roi, double d_init);

// A plot (CV_8UC3) a person can read: data and fitted curves above, residuals below.
cv::Mat plot_depth_fit(const std::vector<DepthSample>& samples, const DepthFitReport& report,
                       cv::Size size = {960, 720});

}  // namespace binocle
