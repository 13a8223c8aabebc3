#include "binocle/depth_model.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <functional>
#include <iostream>
#include <limits>
#include <numeric>
#include <random>
#include <sstream>

#include <Eigen/Dense>
#include <ceres/ceres.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "binocle/interrupt.hpp"
#include "binocle/run_context.hpp"
#include "binocle/error.hpp"
#include "binocle/input_path.hpp"
#include "binocle/stats.hpp"
#include "binocle/rig.hpp"
#include "binocle/yaml_file.hpp"
#include "binocle/image_size.hpp"

namespace binocle {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// --- Ceres residuals -------------------------------------------------------------------

// r = p(t) − Z with t = d / scale, coefficients a_i of t^i (well conditioned).
class PolynomialResidual : public ceres::CostFunction {
 public:
  PolynomialResidual(double t, double z, int n) : t_(t), z_(z), n_(n) {
    set_num_residuals(1);
    mutable_parameter_block_sizes()->push_back(n);
  }
  bool Evaluate(double const* const* p, double* r, double** jac) const override {
    double pw = 1, sum = 0;
    for (int i = 0; i < n_; ++i) {
      sum += p[0][i] * pw;
      if (jac && jac[0]) jac[0][i] = pw;
      pw *= t_;
    }
    r[0] = sum - z_;
    return true;
  }

 private:
  double t_, z_;
  int n_;
};

// p = {k, d0} or {k, d0, c}.
template <bool kOffset>
struct InverseResidual {
  InverseResidual(double d, double z) : d(d), z(z) {}
  template <typename T>
  bool operator()(const T* p, T* r) const {
    r[0] = p[0] / (T(d) - p[1]) - T(z);
    if constexpr (kOffset) r[0] += p[2];
    return true;
  }
  double d, z;
};

ceres::LossFunction* make_loss(RobustLoss loss, double scale) {
  switch (loss) {
    case RobustLoss::huber: return new ceres::HuberLoss(scale);
    case RobustLoss::cauchy: return new ceres::CauchyLoss(scale);
    case RobustLoss::none: break;
  }
  return nullptr;
}

ceres::Solver::Options solver_options(int max_iterations) {
  ceres::Solver::Options o;
  o.linear_solver_type = ceres::DENSE_QR;
  o.max_num_iterations = max_iterations;
  o.minimizer_progress_to_stdout = false;
  o.logging_type = ceres::SILENT;
  o.function_tolerance = 1e-12;
  o.gradient_tolerance = 1e-14;
  o.parameter_tolerance = 1e-12;
  o.num_threads = 1;
  return o;
}

DepthFitScores score(const std::vector<DepthSample>& s, const DepthModel& m, std::vector<double>* residuals) {
  DepthFitScores sc;
  const size_t n = s.size();
  double mean = 0;
  for (const auto& x : s) mean += x.distance_mm;
  mean /= double(n);
  double ss_res = 0, ss_tot = 0, abs_sum = 0, ape = 0, max_abs = 0;
  residuals->clear();
  for (const auto& x : s) {
    const double e = m.distance_mm(x.disparity_px) - x.distance_mm;
    residuals->push_back(e);
    ss_res += e * e;
    ss_tot += (x.distance_mm - mean) * (x.distance_mm - mean);
    abs_sum += std::abs(e);
    ape += std::abs(e) / x.distance_mm;
    max_abs = std::max(max_abs, std::abs(e));
  }
  sc.r2 = ss_tot > 0 ? 1.0 - ss_res / ss_tot : (ss_res == 0 ? 1.0 : 0.0);
  sc.rmse_mm = std::sqrt(ss_res / double(n));
  sc.mae_mm = abs_sum / double(n);
  sc.mape_percent = 100.0 * ape / double(n);
  sc.max_abs_error_mm = max_abs;
  return sc;
}

json optional_json(const std::optional<double>& v) { return v ? json(*v) : json(nullptr); }

}  // namespace

// --- DepthModel -------------------------------------------------------------------------

double DepthModel::distance_mm(double d) const {
  if (!std::isfinite(d)) return kNaN;
  if (kind == DepthModelKind::polynomial) {
    double z = 0;
    for (size_t i = coefficients.size(); i-- > 0;) z = z * d + coefficients[i];
    return z;
  }
  const double k = coefficients.at(0), d0 = coefficients.at(1);
  const double c = with_offset ? coefficients.at(2) : 0.0;
  if (d <= d0) return kInf;
  return k / (d - d0) + c;
}

std::string DepthModel::name() const {
  if (kind == DepthModelKind::polynomial) return "poly" + std::to_string(degree);
  return with_offset ? "inverse+c" : "inverse";
}

int DepthModel::parameter_count() const {
  if (kind == DepthModelKind::polynomial) return degree + 1;
  return with_offset ? 3 : 2;
}

bool DepthModel::validate(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  if (kind == DepthModelKind::polynomial && (degree < 1 || degree > 6))
    return fail("degree: must be 1..6, got " + std::to_string(degree));
  if (int(coefficients.size()) != parameter_count())
    return fail("coefficients: " + name() + " needs " + std::to_string(parameter_count()) + " values, got " +
                std::to_string(coefficients.size()));
  for (double c : coefficients)
    if (!std::isfinite(c)) return fail("coefficients: not finite");
  if (kind == DepthModelKind::inverse && coefficients[0] <= 0)
    return fail("coefficients: k must be > 0 for the inverse model");
  return true;
}

std::string to_string(RobustLoss loss) {
  switch (loss) {
    case RobustLoss::huber: return "huber";
    case RobustLoss::cauchy: return "cauchy";
    case RobustLoss::none: break;
  }
  return "none";
}

RobustLoss robust_loss_from_string(const std::string& s) {
  if (s == "none") return RobustLoss::none;
  if (s == "huber") return RobustLoss::huber;
  if (s == "cauchy") return RobustLoss::cauchy;
  throw Error(ExitCode::usage, "loss: expected none, huber or cauchy, got \"" + s + "\"");
}

// --- Options ----------------------------------------------------------------------------

bool DepthFitOptions::validate(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  for (int d : polynomial_degrees)
    if (d < 1 || d > 6) return fail("polynomial_degrees: each degree must be 1..6, got " + std::to_string(d));
  if (polynomial_degrees.empty() && !inverse && !inverse_offset) return fail("no model to fit (degrees empty, inverse off)");
  if (!(loss_scale_mm > 0)) return fail("loss_scale_mm: must be > 0");
  if (folds < 0 || folds == 1) return fail("folds: 0 (leave-one-out) or >= 2, got " + std::to_string(folds));
  if (max_iterations < 1) return fail("max_iterations: must be >= 1");
  return true;
}

json DepthFitOptions::to_json() const { return json(*this); }

// --- Fitting ----------------------------------------------------------------------------

FittedDepthModel fit_depth_model(const std::vector<DepthSample>& samples, DepthModelKind kind, int degree,
                                 bool with_offset, const DepthFitOptions& options) {
  FittedDepthModel out;
  DepthModel& m = out.model;
  m.kind = kind;
  m.degree = kind == DepthModelKind::polynomial ? degree : 0;
  m.with_offset = kind == DepthModelKind::inverse && with_offset;
  const int n = int(samples.size());
  if (n < m.parameter_count())
    throw_job_failed(std::to_string(n) + " pair" + (n == 1 ? "" : "s") + " but model " + m.name() + " has " +
                     std::to_string(m.parameter_count()) + " parameters (measure more distances)");
  // Repeated disparities add no constraint: a curve through fewer distinct points than it has
  // parameters is not determined (identical pairs would "fit" with R2 1).
  std::vector<double> distinct;
  for (const auto& s : samples) distinct.push_back(s.disparity_px);
  std::sort(distinct.begin(), distinct.end());
  const int k = int(std::unique(distinct.begin(), distinct.end()) - distinct.begin());
  if (k < m.parameter_count())
    throw_job_failed(std::to_string(n) + " pairs at " + std::to_string(k) + " distinct disparit" +
                     (k == 1 ? "y" : "ies") + " but model " + m.name() + " has " +
                     std::to_string(m.parameter_count()) + " parameters (measure more distances)");
  double dmin = kInf, dmax = -kInf;
  for (const auto& s : samples) {
    dmin = std::min(dmin, s.disparity_px);
    dmax = std::max(dmax, s.disparity_px);
  }
  m.min_disparity_px = dmin;
  m.max_disparity_px = dmax;

  ceres::Problem::Options popt;
  ceres::Problem problem(popt);
  ceres::Solver::Summary summary;

  if (kind == DepthModelKind::polynomial) {
    const int p = degree + 1;
    const double scale = std::max(std::abs(dmax), std::abs(dmin));
    // Linear least squares for the start (exact answer without a robust loss).
    Eigen::MatrixXd A(n, p);
    Eigen::VectorXd b(n);
    for (int i = 0; i < n; ++i) {
      const double t = samples[i].disparity_px / scale;
      double pw = 1;
      for (int j = 0; j < p; ++j, pw *= t) A(i, j) = pw;
      b(i) = samples[i].distance_mm;
    }
    Eigen::VectorXd a = A.colPivHouseholderQr().solve(b);
    std::vector<double> params(a.data(), a.data() + p);
    for (int i = 0; i < n; ++i)
      problem.AddResidualBlock(new PolynomialResidual(samples[i].disparity_px / scale, samples[i].distance_mm, p),
                               make_loss(options.loss, options.loss_scale_mm), params.data());
    ceres::Solve(solver_options(options.max_iterations), &problem, &summary);
    m.coefficients.resize(p);
    double sp = 1;
    for (int j = 0; j < p; ++j, sp *= scale) m.coefficients[j] = params[j] / sp;
  } else {
    // Start: d0 = 0 and a linear fit of Z against 1/d (and 1).
    const int p = m.with_offset ? 3 : 2;
    Eigen::MatrixXd A(n, m.with_offset ? 2 : 1);
    Eigen::VectorXd b(n);
    for (int i = 0; i < n; ++i) {
      A(i, 0) = 1.0 / samples[i].disparity_px;
      if (m.with_offset) A(i, 1) = 1.0;
      b(i) = samples[i].distance_mm;
    }
    Eigen::VectorXd x = A.colPivHouseholderQr().solve(b);
    double params[3] = {x(0), 0.0, m.with_offset ? x(1) : 0.0};
    if (!(params[0] > 0)) params[0] = std::abs(params[0]) + 1.0;
    for (int i = 0; i < n; ++i) {
      const double d = samples[i].disparity_px, z = samples[i].distance_mm;
      ceres::CostFunction* cost =
          m.with_offset
              ? static_cast<ceres::CostFunction*>(new ceres::AutoDiffCostFunction<InverseResidual<true>, 1, 3>(
                    new InverseResidual<true>(d, z)))
              : new ceres::AutoDiffCostFunction<InverseResidual<false>, 1, 2>(new InverseResidual<false>(d, z));
      problem.AddResidualBlock(cost, make_loss(options.loss, options.loss_scale_mm), params);
    }
    // d0 must stay below every disparity (else the model has a pole inside the data).
    const double margin = std::max(1e-3, 1e-3 * (dmax - dmin));
    problem.SetParameterUpperBound(params, 1, dmin - margin);
    ceres::Solve(solver_options(options.max_iterations), &problem, &summary);
    m.coefficients.assign(params, params + p);
  }
  out.converged = summary.termination_type == ceres::CONVERGENCE;
  out.iterations = int(summary.iterations.size());
  out.scores = score(samples, m, &out.residuals_mm);
  return out;
}

DepthFitReport fit_depth_models(const std::vector<DepthSample>& samples, const DepthFitOptions& options) {
  std::string why;
  if (!options.validate(&why)) throw Error(ExitCode::usage, why);
  if (samples.empty()) throw_job_failed("no usable disparity/distance pairs");

  struct Spec {
    DepthModelKind kind;
    int degree;
    bool offset;
  };
  std::vector<Spec> specs;
  for (int d : options.polynomial_degrees) specs.push_back({DepthModelKind::polynomial, d, false});
  if (options.inverse) specs.push_back({DepthModelKind::inverse, 0, false});
  if (options.inverse_offset) specs.push_back({DepthModelKind::inverse, 0, true});

  const int n = int(samples.size());
  // Fold assignment: leave-one-out, or a seeded shuffle dealt round robin.
  const bool loo = options.folds == 0 || options.folds >= n;
  const int k = loo ? n : options.folds;
  std::vector<int> fold(n);
  {
    std::vector<int> order(n);
    std::iota(order.begin(), order.end(), 0);
    if (!loo) {
      std::mt19937_64 rng(options.seed);
      std::shuffle(order.begin(), order.end(), rng);
    }
    for (int i = 0; i < n; ++i) fold[order[i]] = i % k;
  }

  DepthFitReport report;
  report.samples = n;
  for (const auto& spec : specs) {
    FittedDepthModel fm = fit_depth_model(samples, spec.kind, spec.degree, spec.offset, options);
    fm.scores.cv_method = loo ? "loo" : std::to_string(k) + "-fold";
    fm.scores.cv_folds = k;
    bool cv_ok = true;
    double abs_sum = 0, sq_sum = 0;
    for (int f = 0; f < k && cv_ok; ++f) {
      std::vector<DepthSample> train, test;
      for (int i = 0; i < n; ++i) (fold[i] == f ? test : train).push_back(samples[i]);
      if (int(train.size()) < fm.model.parameter_count()) {
        cv_ok = false;
        break;
      }
      const FittedDepthModel cv = fit_depth_model(train, spec.kind, spec.degree, spec.offset, options);
      for (const auto& t : test) {
        const double e = cv.model.distance_mm(t.disparity_px) - t.distance_mm;
        if (!std::isfinite(e)) {
          // The held-out disparity falls beyond the fold's pole: the model cannot predict it.
          abs_sum += t.distance_mm;
          sq_sum += t.distance_mm * t.distance_mm;
        } else {
          abs_sum += std::abs(e);
          sq_sum += e * e;
        }
      }
    }
    if (cv_ok) {
      fm.scores.cv_mae_mm = abs_sum / n;
      fm.scores.cv_rmse_mm = std::sqrt(sq_sum / n);
    }
    report.models.push_back(std::move(fm));
  }

  // Best: lowest cross-validated MAE; without any, lowest fit MAE.
  bool any_cv = false;
  for (const auto& m : report.models) any_cv |= m.scores.cv_mae_mm.has_value();
  report.best_by = any_cv ? "cv_mae_mm" : "mae_mm";
  double best = kInf;
  for (size_t i = 0; i < report.models.size(); ++i) {
    const auto& s = report.models[i].scores;
    const double v = any_cv ? s.cv_mae_mm.value_or(kInf) : s.mae_mm;
    if (v < best) {
      best = v;
      report.best = int(i);
    }
  }
  if (report.best >= 0) report.models[report.best].best = true;
  return report;
}

json DepthFitReport::to_json() const {
  json ms = json::array();
  for (const auto& fm : models) {
    const auto& m = fm.model;
    const auto& s = fm.scores;
    json j{{"name", m.name()},
           {"kind", m.kind == DepthModelKind::polynomial ? "polynomial" : "inverse"},
           {"coefficients", m.coefficients},
           {"parameters", m.parameter_count()},
           {"r2", s.r2},
           {"rmse_mm", s.rmse_mm},
           {"mae_mm", s.mae_mm},
           {"mape_percent", s.mape_percent},
           {"max_abs_error_mm", s.max_abs_error_mm},
           {"cv", {{"method", s.cv_method}, {"folds", s.cv_folds}, {"mae_mm", optional_json(s.cv_mae_mm)},
                   {"rmse_mm", optional_json(s.cv_rmse_mm)}}},
           {"converged", fm.converged},
           {"iterations", fm.iterations},
           {"best", fm.best},
           {"residuals_mm", fm.residuals_mm},
           {"min_disparity_px", m.min_disparity_px},
           {"max_disparity_px", m.max_disparity_px}};
    if (m.kind == DepthModelKind::polynomial) {
      j["degree"] = m.degree;
    } else {
      j["k_px_mm"] = m.coefficients[0];
      j["d0_px"] = m.coefficients[1];
      if (m.with_offset) j["c_mm"] = m.coefficients[2];
    }
    ms.push_back(std::move(j));
  }
  return json{{"models", ms}, {"best", best >= 0 ? json(models[best].model.name()) : json(nullptr)},
              {"best_by", best_by}};
}

// --- Plot -------------------------------------------------------------------------------

cv::Mat plot_depth_fit(const std::vector<DepthSample>& samples, const DepthFitReport& report, cv::Size size) {
  cv::Mat img(size, CV_8UC3, cv::Scalar(255, 255, 255));
  if (samples.empty()) return img;
  const int left = 80, right = 20, top = 30, gap = 50, bottom = 45;
  const int h_all = size.height - top - bottom - gap;
  const int h1 = h_all * 2 / 3, h2 = h_all - h1;
  const cv::Rect p1(left, top, size.width - left - right, h1);
  const cv::Rect p2(left, top + h1 + gap, size.width - left - right, h2);
  double dmin = kInf, dmax = -kInf, zmin = kInf, zmax = -kInf, rmax = 1e-9;
  for (const auto& s : samples) {
    dmin = std::min(dmin, s.disparity_px);
    dmax = std::max(dmax, s.disparity_px);
    zmin = std::min(zmin, s.distance_mm);
    zmax = std::max(zmax, s.distance_mm);
  }
  for (const auto& m : report.models)
    for (double r : m.residuals_mm)
      if (std::isfinite(r)) rmax = std::max(rmax, std::abs(r));
  const double dpad = 0.05 * std::max(dmax - dmin, 1.0), zpad = 0.08 * std::max(zmax - zmin, 1.0);
  dmin -= dpad;
  dmax += dpad;
  zmin = std::max(0.0, zmin - zpad);
  zmax += zpad;
  rmax *= 1.15;
  auto X = [&](const cv::Rect& p, double d) { return p.x + int(std::lround((d - dmin) / (dmax - dmin) * p.width)); };
  auto Y1 = [&](double z) { return p1.y + p1.height - int(std::lround((z - zmin) / (zmax - zmin) * p1.height)); };
  auto Y2 = [&](double r) { return p2.y + p2.height / 2 - int(std::lround(r / rmax * (p2.height / 2.0))); };
  const cv::Scalar black(0, 0, 0), grey(200, 200, 200);
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  auto label = [&](const std::string& t, cv::Point at, double scale = 0.45, cv::Scalar c = {0, 0, 0}) {
    cv::putText(img, t, at, font, scale, c, 1, cv::LINE_AA);
  };
  auto fmt = [](double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%.4g", v);
    return std::string(b);
  };
  for (const cv::Rect& p : {p1, p2}) {
    for (int i = 0; i <= 5; ++i) {
      const double d = dmin + (dmax - dmin) * i / 5.0;
      cv::line(img, {X(p, d), p.y}, {X(p, d), p.y + p.height}, grey, 1);
      label(fmt(d), {X(p, d) - 15, p.y + p.height + 16});
    }
    cv::rectangle(img, p, black, 1);
  }
  for (int i = 0; i <= 5; ++i) {
    const double z = zmin + (zmax - zmin) * i / 5.0;
    cv::line(img, {p1.x, Y1(z)}, {p1.x + p1.width, Y1(z)}, grey, 1);
    label(fmt(z), {5, Y1(z) + 5});
  }
  for (double r : {-rmax / 1.15, 0.0, rmax / 1.15}) {
    cv::line(img, {p2.x, Y2(r)}, {p2.x + p2.width, Y2(r)}, r == 0 ? black : grey, 1);
    label(fmt(r), {5, Y2(r) + 5});
  }
  label("distance (mm) vs disparity (px)", {p1.x, p1.y - 10}, 0.55);
  label("residual, predicted - measured (mm)", {p2.x, p2.y - 10}, 0.55);
  label("disparity (px)", {p2.x + p2.width / 2 - 50, size.height - 8}, 0.5);
  const cv::Scalar colors[] = {{200, 60, 0}, {0, 140, 0}, {0, 0, 220}, {160, 0, 160}, {0, 140, 200}, {90, 90, 90}};
  for (size_t mi = 0; mi < report.models.size(); ++mi) {
    const auto& fm = report.models[mi];
    const cv::Scalar c = colors[mi % 6];
    std::vector<cv::Point> curve;
    for (int i = 0; i <= 400; ++i) {
      const double d = dmin + (dmax - dmin) * i / 400.0;
      const double z = fm.model.distance_mm(d);
      if (!std::isfinite(z) || z < zmin - (zmax - zmin) || z > zmax + (zmax - zmin)) continue;
      curve.push_back({X(p1, d), std::clamp(Y1(z), p1.y, p1.y + p1.height)});
    }
    cv::polylines(img, curve, false, c, 2, cv::LINE_AA);
    for (size_t i = 0; i < samples.size() && i < fm.residuals_mm.size(); ++i) {
      const double r = fm.residuals_mm[i];
      if (!std::isfinite(r)) continue;
      cv::drawMarker(img, {X(p2, samples[i].disparity_px), Y2(r)}, c, cv::MARKER_CROSS, 9, 2);
    }
    std::string text = fm.model.name() + ": MAE " + fmt(fm.scores.mae_mm) + " mm";
    if (fm.scores.cv_mae_mm) text += ", " + fm.scores.cv_method + " MAE " + fmt(*fm.scores.cv_mae_mm) + " mm";
    if (fm.best) text += "  (best)";
    const cv::Point at(p1.x + p1.width - 380, p1.y + 22 + 20 * int(mi));
    cv::line(img, {at.x - 30, at.y - 4}, {at.x - 6, at.y - 4}, c, 2);
    label(text, at, 0.45, c);
  }
  for (const auto& s : samples) cv::circle(img, {X(p1, s.disparity_px), Y1(s.distance_mm)}, 4, black, -1, cv::LINE_AA);
  return img;
}

}  // namespace binocle