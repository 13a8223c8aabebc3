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

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

bool parse_double(const std::string& text, double* out) {
  const std::string t = trim(text);
  if (t.empty()) return false;
  try {
    size_t used = 0;
    *out = std::stod(t, &used);
    return used == t.size();
  } catch (const std::exception&) {
    return false;
  }
}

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

namespace {

DepthModel read_depth_model(const fs::path& path) {
  const std::string name = path.string();
  const cv::FileStorage fsr = open_yaml_file(path, "a depth model YAML");
  std::string format, model;
  fsr["format"] >> format;
  if (format != "binocle.depth_model/1")
    throw_bad_input(name, "format: expected \"binocle.depth_model/1\", got \"" + format + "\"");
  fsr["model"] >> model;
  DepthModel m;
  if (model == "polynomial") {
    m.kind = DepthModelKind::polynomial;
  } else if (model == "inverse") {
    m.kind = DepthModelKind::inverse;
  } else {
    throw_bad_input(name, "model: expected polynomial or inverse, got \"" + model + "\"");
  }
  const cv::FileNode coeffs = fsr["coefficients"];
  if (coeffs.empty() || !coeffs.isSeq()) throw_bad_input(name, "coefficients: missing or not a list");
  for (const auto& c : coeffs) m.coefficients.push_back(double(c));
  if (m.kind == DepthModelKind::polynomial) {
    if (fsr["degree"].empty()) throw_bad_input(name, "degree: missing");
    m.degree = int(fsr["degree"]);
  } else {
    m.with_offset = m.coefficients.size() == 3;
  }
  if (!fsr["min_disparity_px"].empty()) m.min_disparity_px = double(fsr["min_disparity_px"]);
  if (!fsr["max_disparity_px"].empty()) m.max_disparity_px = double(fsr["max_disparity_px"]);
  std::string why;
  if (!m.validate(&why)) throw_bad_input(name, why);
  return m;
}

}  // namespace

DepthModel load_depth_model(const fs::path& path) {
  try {
    return read_depth_model(path);
  } catch (const cv::Exception& e) {
    std::string err = e.err;
    std::replace(err.begin(), err.end(), '\n', ' ');
    throw_bad_input(path.string(), "malformed depth model: " + err);
  }
}

void save_depth_model(const fs::path& path, const DepthModel& model, const json& scores,
                      const std::string& provenance) {
  std::string why;
  if (!model.validate(&why)) throw Error(ExitCode::internal, "save_depth_model: " + why);
  write_atomically(path, [&](const fs::path& tmp) {
    cv::FileStorage out(tmp.string(), cv::FileStorage::WRITE | cv::FileStorage::FORMAT_YAML);
    out.writeComment(model.kind == DepthModelKind::polynomial
                         ? "Z_mm = sum_i coefficients[i] * d_px^i"
                         : (model.with_offset ? "Z_mm = k / (d_px - d0) + c; coefficients = [k, d0, c]"
                                              : "Z_mm = k / (d_px - d0); coefficients = [k, d0]"));
    out << "format" << "binocle.depth_model/1";
    out << "model" << (model.kind == DepthModelKind::polynomial ? "polynomial" : "inverse");
    out << "name" << model.name();
    if (model.kind == DepthModelKind::polynomial) out << "degree" << model.degree;
    out << "coefficients" << "[";
    for (double c : model.coefficients) out << c;
    out << "]";
    out << "min_disparity_px" << model.min_disparity_px;
    out << "max_disparity_px" << model.max_disparity_px;
    if (scores.is_object() && !scores.empty()) {
      // Scalars only, one level of nesting flattened ("cv": {"mae_mm"} -> cv_mae_mm). (A JSON
      // string would not do: FileStorage reads a leading '{' as the start of a map.)
      out << "scores" << "{";
      std::function<void(const std::string&, const json&)> put = [&](const std::string& key, const json& v) {
        if (v.is_object()) {
          for (const auto& [k, x] : v.items()) put(key + "_" + k, x);
        } else if (v.is_boolean()) {
          out << key << int(v.get<bool>());
        } else if (v.is_number_integer()) {
          out << key << v.get<int>();
        } else if (v.is_number()) {
          out << key << v.get<double>();
        } else if (v.is_string()) {
          out << key << v.get<std::string>();
        }
      };
      for (const auto& [k, x] : scores.items())
        if (!x.is_array() && !x.is_null()) put(k, x);
      out << "}";
    }
    if (!provenance.empty()) out << "meta" << provenance;
    out.release();
  });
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

// --- Reading pairs ----------------------------------------------------------------------

SampleReadResult screen_depth_samples(std::vector<DepthSample> samples) {
  SampleReadResult r;
  for (auto& s : samples) {
    if (!std::isfinite(s.disparity_px) || s.disparity_px <= 0 || s.disparity_px > kMaxSampleDisparityPx) {
      ++r.rejected_disparity;
      r.rejected_sources.push_back(s.source);
    } else if (!std::isfinite(s.distance_mm) || s.distance_mm <= 0 || s.distance_mm > kMaxSampleDistanceMm) {
      ++r.rejected_distance;
      r.rejected_sources.push_back(s.source);
    } else {
      r.samples.push_back(std::move(s));
    }
  }
  return r;
}

SampleReadResult read_depth_samples(std::istream& in, const std::string& name, bool jsonl) {
  std::vector<DepthSample> raw;
  std::string line;
  int lineno = 0;
  bool header_allowed = true;
  auto where = [&] { return "line " + std::to_string(lineno); };
  while (std::getline(in, line)) {
    ++lineno;
    const std::string t = trim(jsonl ? line : line.substr(0, line.find('#')));  // CSV: '#' starts a comment
    if (t.empty() || t[0] == '#') continue;
    DepthSample s;
    s.source = name + ":" + std::to_string(lineno);
    if (jsonl) {
      const json j = parse_json(t, name + ": " + where());
      auto field = [&](const char* a, const char* b, double* v) {
        const json* f = j.contains(a) ? &j[a] : (j.contains(b) ? &j[b] : nullptr);
        if (!f || !f->is_number())
          throw_bad_input(name, where() + ": expected a number in \"" + std::string(a) + "\" (or \"" + b + "\")");
        *v = f->get<double>();
      };
      if (!j.is_object()) throw_bad_input(name, where() + ": expected a JSON object");
      field("disparity_px", "disparity", &s.disparity_px);
      field("distance_mm", "distance", &s.distance_mm);
    } else {
      std::vector<std::string> cells;
      std::stringstream ss(t);
      std::string cell;
      while (std::getline(ss, cell, ',')) cells.push_back(trim(cell));
      if (!t.empty() && t.back() == ',') cells.push_back("");
      double a = 0, b = 0;
      const bool ok = cells.size() == 2 && parse_double(cells[0], &a) && parse_double(cells[1], &b);
      if (!ok) {
        // The first non-comment line may be a header of names.
        const bool names = cells.size() == 2 && !parse_double(cells[0], &a) && !parse_double(cells[1], &b) &&
                           !cells[0].empty() && !cells[1].empty();
        if (header_allowed && names) {
          header_allowed = false;
          continue;
        }
        throw_bad_input(name, where() + ": expected \"disparity_px,distance_mm\" (two numbers), got \"" + t + "\"");
      }
      s.disparity_px = a;
      s.distance_mm = b;
    }
    header_allowed = false;
    raw.push_back(std::move(s));
  }
  if (in.bad()) throw_bad_input(name, "read error");
  return screen_depth_samples(std::move(raw));
}

SampleReadResult read_depth_samples(const std::string& path_or_dash) {
  if (path_or_dash == "-") {
    std::stringstream buf;
    buf << std::cin.rdbuf();
    const std::string text = buf.str();
    const auto first = text.find_first_not_of(" \t\r\n");
    const bool jsonl = first != std::string::npos && text[first] == '{';
    std::istringstream in(text);
    return read_depth_samples(in, "<stdin>", jsonl);
  }
  const fs::path p(path_or_dash);
  std::ifstream in(p);
  if (!in) throw_bad_input(path_or_dash, fs::exists(p) ? "cannot be read" : "no such file");
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  bool jsonl = ext == ".jsonl" || ext == ".json" || ext == ".ndjson";
  if (ext != ".csv" && !jsonl) {
    const int c = in.peek();
    jsonl = c == '{';
  }
  return read_depth_samples(in, path_or_dash, jsonl);
}

// --- Collect mode -----------------------------------------------------------------------

bool DepthCollectOptions::validate(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  if (!(roi_fraction > 0 && roi_fraction <= 1)) return fail("roi_fraction: must be in (0, 1]");
  if (roi.width < 0 || roi.height < 0) return fail("roi: width and height must be >= 0");
  if (num_disparities < 16 || num_disparities % 16 != 0) return fail("num_disparities: a positive multiple of 16");
  if (block_size < 1 || block_size % 2 == 0) return fail("block_size: must be odd and >= 1");
  if (!(min_valid_fraction >= 0 && min_valid_fraction <= 1)) return fail("min_valid_fraction: must be in [0, 1]");
  return true;
}

json DepthCollectOptions::to_json() const { return json(*this); }

std::optional<double> robust_region_disparity(const cv::Mat& disparity, const cv::Rect& roi_in,
                                              double min_valid_fraction) {
  CV_Assert(disparity.type() == CV_32F);
  const cv::Rect roi = roi_in & cv::Rect(0, 0, disparity.cols, disparity.rows);
  if (roi.area() == 0) return std::nullopt;
  std::vector<float> v;
  v.reserve(size_t(roi.area()));
  for (int y = roi.y; y < roi.y + roi.height; ++y) {
    const float* row = disparity.ptr<float>(y);
    for (int x = roi.x; x < roi.x + roi.width; ++x)
      if (std::isfinite(row[x]) && row[x] > 0) v.push_back(row[x]);
  }
  if (v.empty() || double(v.size()) < min_valid_fraction * roi.area()) return std::nullopt;
  const double m0 = median_inplace(v);
  std::vector<float> dev(v.size());
  for (size_t i = 0; i < v.size(); ++i) dev[i] = std::abs(v[i] - float(m0));
  const double mad = median_inplace(dev);
  const double lim = std::max(3.0 * kMadToSigma * mad, 0.25);
  std::vector<float> kept;
  for (float x : v)
    if (std::abs(x - m0) <= lim) kept.push_back(x);
  if (kept.empty()) return m0;
  // Mean of the inliers keeps SGBM's 1/16 px steps from quantizing the estimate.
  return std::accumulate(kept.begin(), kept.end(), 0.0) / double(kept.size());
}

std::optional<double> refine_region_disparity(const cv::Mat& left_rect, const cv::Mat& right_rect,
                                              const cv::Mat& disparity, const cv::Rect& roi_in, double d_init) {
  const cv::Rect roi = roi_in & cv::Rect(1, 1, left_rect.cols - 2, left_rect.rows - 2);
  if (roi.area() == 0 || !std::isfinite(d_init)) return std::nullopt;
  cv::Mat L, R;
  left_rect.convertTo(L, CV_32F);
  right_rect.convertTo(R, CV_32F);
  // Pixels that belong to the target: SGBM within 1 px of the region's estimate, textured.
  cv::Mat mask(roi.size(), CV_8U, cv::Scalar(0));
  for (int y = 0; y < roi.height; ++y)
    for (int x = 0; x < roi.width; ++x) {
      const float v = disparity.at<float>(roi.y + y, roi.x + x);
      if (std::isfinite(v) && std::abs(v - d_init) <= 1.0) mask.at<uchar>(y, x) = 255;
    }
  if (cv::countNonZero(mask) < 16) return std::nullopt;
  const cv::Mat Lr = L(roi);
  cv::Mat mx(roi.size(), CV_32F), my(roi.size(), CV_32F), Rw, gx;
  double d = d_init;
  for (int it = 0; it < 20; ++it) {
    for (int y = 0; y < roi.height; ++y)
      for (int x = 0; x < roi.width; ++x) {
        mx.at<float>(y, x) = float(roi.x + x - d);
        my.at<float>(y, x) = float(roi.y + y);
      }
    cv::remap(R, Rw, mx, my, cv::INTER_CUBIC, cv::BORDER_CONSTANT, cv::Scalar(-1));
    cv::Sobel(Rw, gx, CV_32F, 1, 0, 1, 0.5);  // d Rw / dx, central difference
    // r = L(x) − R(x − d);  dr/dd = +R'(x − d).
    double JtJ = 0, Jtr = 0;
    for (int y = 1; y < roi.height - 1; ++y)
      for (int x = 1; x < roi.width - 1; ++x) {
        if (!mask.at<uchar>(y, x) || Rw.at<float>(y, x) < 0) continue;
        const double g = gx.at<float>(y, x), r = Lr.at<float>(y, x) - Rw.at<float>(y, x);
        JtJ += g * g;
        Jtr += g * r;
      }
    if (JtJ <= 0) return std::nullopt;
    const double step = -Jtr / JtJ;
    d += std::clamp(step, -0.5, 0.5);
    if (std::abs(step) < 1e-4) break;
  }
  if (std::abs(d - d_init) > 1.0) return std::nullopt;  // wandered off: keep SGBM's figure
  return d;
}

DepthCollectResult collect_depth_samples(const Dataset& ds, const DepthCollectOptions& o) {
  std::string why;
  if (!o.validate(&why)) throw Error(ExitCode::usage, why);
  DepthCollectResult out;
  std::optional<Rig> rig;
  std::optional<RectifyMaps> maps;
  cv::Ptr<cv::StereoSGBM> sgbm;

  for (const Frame& f : ds.frames) {
    if (interrupted()) break;
    // Distance.
    std::optional<double> distance;
    for (const char* key : {"distance_mm", "distance"})
      if (!distance && f.record.contains(key) && f.record[key].is_number()) distance = f.record[key].get<double>();
    if (!distance) {
      const fs::path tp = ds.truth_dir() / (f.name + ".json");
      if (input_path_kind(tp) != PathKind::missing) {
        const json t = read_json(tp);
        if (t.contains("objects") && t["objects"].is_array() && !t["objects"].empty() &&
            t["objects"][0].contains("distance_mm") && t["objects"][0]["distance_mm"].is_number())
          distance = t["objects"][0]["distance_mm"].get<double>();
      }
    }
    if (!distance) {
      out.skipped.push_back(f.name + ": no known distance (frames.jsonl distance_mm, truth objects[0].distance_mm)");
      continue;
    }
    // Disparity.
    std::optional<double> disparity;
    cv::Mat map, lr, rr;  // lr, rr: the rectified pair when SGBM ran
    if (!o.disparity_dir.empty()) {
      for (const char* ext : {".pfm", ".png"}) {
        const fs::path p = fs::path(o.disparity_dir) / (f.name + ext);
        if (map.empty() && input_path_kind(p) != PathKind::missing) map = read_disparity(p);
      }
    }
    if (map.empty() && f.record.contains("disparity")) {
      const json& d = f.record["disparity"];
      if (d.is_number()) {
        disparity = d.get<double>();
      } else if (d.is_string()) {
        fs::path p = d.get<std::string>();
        if (p.is_relative()) p = ds.root / p;
        map = read_disparity(p);
      }
    }
    if (!disparity && map.empty()) {
      if (!ds.stereo) throw_bad_input(ds.root.string(), "collect mode needs disparity maps or a stereo dataset");
      if (!rig) {
        if (!ds.rig_path) throw_bad_input(ds.root.string(), "no rig.yaml (needed to rectify for SGBM)");
        rig = load_rig(*ds.rig_path);
        if (!rig->is_stereo()) throw_bad_input(ds.rig_path->string(), "not a stereo rig");
        if (!rig->has_rectification()) rig->compute_rectification(0.0);
        maps = make_rectify_maps(*rig);
        sgbm = cv::StereoSGBM::create(0, o.num_disparities, o.block_size, 8 * o.block_size * o.block_size,
                                      32 * o.block_size * o.block_size, 1, 0, 10, 100, 2,
                                      cv::StereoSGBM::MODE_SGBM);
      }
      cv::Mat l = read_image(f.left, cv::IMREAD_GRAYSCALE), r = read_image(f.right, cv::IMREAD_GRAYSCALE);
      check_size(l.size(), rig->image_size, f.left.string(), ds.rig_path->string() + " says");
      check_size(r.size(), rig->image_size, f.right.string(), ds.rig_path->string() + " says");
      cv::Mat d16;
      rectify_pair(*maps, l, r, lr, rr);
      sgbm->compute(lr, rr, d16);
      d16.convertTo(map, CV_32F, 1.0 / 16.0);
      map.setTo(std::numeric_limits<float>::infinity(), d16 <= 0);
    }
    if (!disparity) {
      cv::Rect roi = o.roi;
      if (roi.area() == 0) {
        const int w = int(std::lround(map.cols * o.roi_fraction)), h = int(std::lround(map.rows * o.roi_fraction));
        roi = cv::Rect((map.cols - w) / 2, (map.rows - h) / 2, w, h);
      }
      disparity = robust_region_disparity(map, roi, o.min_valid_fraction);
      if (!disparity) {
        out.skipped.push_back(f.name + ": too few valid disparities in the target region");
        continue;
      }
      if (o.subpixel_refine && !lr.empty()) {
        if (const auto refined = refine_region_disparity(lr, rr, map, roi, *disparity)) disparity = refined;
      }
    }
    out.samples.push_back({*disparity, *distance, f.name});
  }
  return out;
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
