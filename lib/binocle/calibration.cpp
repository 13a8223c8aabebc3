#include "binocle/calibration.hpp"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <map>
#include <numeric>
#include <set>
#include <sstream>
#include <thread>

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "binocle/interrupt.hpp"
#include "binocle/run_context.hpp"
#include "binocle/dataset.hpp"
#include "binocle/error.hpp"
#include "binocle/stats.hpp"
#include "binocle/fit.hpp"
#include "binocle/io.hpp"

namespace binocle::calib {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = 180.0 / kPi;

cv::Ptr<cv::aruco::CharucoBoard> make_charuco(const Board& b) {
  auto dict = cv::aruco::getPredefinedDictionary(aruco_dictionary_id(b.dict));
  const double marker = b.marker > 0 ? b.marker : 0.7 * b.square;
  return cv::aruco::CharucoBoard::create(b.cols, b.rows, float(b.square), float(marker), dict);
}

cv::Mat to_gray(const cv::Mat& image) {
  cv::Mat gray = to_grey(image);
  if (gray.depth() != CV_8U) {
    double lo, hi;
    cv::minMaxLoc(gray, &lo, &hi);
    gray.convertTo(gray, CV_8U, hi > lo ? 255.0 / (hi - lo) : 1.0, hi > lo ? -lo * 255.0 / (hi - lo) : 0.0);
  }
  return gray;
}

// Smallest distance between grid-adjacent chessboard corners (px).
double min_adjacent_px(const std::vector<cv::Point2f>& c, int cols, int rows) {
  double m = 1e9;
  for (int y = 0; y < rows; ++y)
    for (int x = 0; x < cols; ++x) {
      const int i = y * cols + x;
      if (x + 1 < cols) m = std::min(m, double(cv::norm(c[i] - c[i + 1])));
      if (y + 1 < rows) m = std::min(m, double(cv::norm(c[i] - c[i + cols])));
    }
  return m;
}

// Refines a chessboard-type saddle near q (px) by fitting I(x) = a + b tanh(n1.(x-q)/s) tanh(n2.(x-q)/s)
// to the raw pixels within +-min(w, 6) px, each pixel's model averaged over 2 x 2 sub-samples (its area).
// No image resampling, so no pixel locking. Levenberg-Marquardt on (qx, qy, theta1, theta2, a, b, s);
// the line directions start from the sign changes of the image on a circle around q. Returns false
// (q unchanged) when the neighbourhood is not a clean saddle or the fit wanders off.
bool refine_saddle(const cv::Mat& gray, cv::Point2f& q_inout, int w) {
  w = std::min(w, 6);  // the edges near the corner carry the information; wider only costs time
  const cv::Point2d q0(q_inout);
  const int cx = int(std::lround(q0.x)), cy = int(std::lround(q0.y));
  if (w < 2 || cx - w < 1 || cy - w < 1 || cx + w >= gray.cols - 1 || cy + w >= gray.rows - 1) return false;
  // Line directions: sign changes around a circle of radius 0.7 w (bilinear samples).
  const auto bilinear = [&](double x, double y) {
    const int x0 = int(std::floor(x)), y0 = int(std::floor(y));
    const double fx = x - x0, fy = y - y0;
    const float* r0 = gray.ptr<float>(y0) + x0;
    const float* r1 = gray.ptr<float>(y0 + 1) + x0;
    return (1 - fy) * ((1 - fx) * r0[0] + fx * r0[1]) + fy * ((1 - fx) * r1[0] + fx * r1[1]);
  };
  constexpr int kRing = 72;
  std::array<double, kRing> ring{};
  double mean = 0;
  for (int k = 0; k < kRing; ++k) {
    const double t = 2 * kPi * k / kRing, r = 0.7 * w;
    ring[size_t(k)] = bilinear(q0.x + r * std::cos(t), q0.y + r * std::sin(t));
    mean += ring[size_t(k)] / kRing;
  }
  std::vector<double> cross;
  for (int k = 0; k < kRing; ++k) {
    const double a = ring[size_t(k)] - mean, b = ring[size_t((k + 1) % kRing)] - mean;
    if ((a < 0) != (b < 0)) cross.push_back(2 * kPi * (k + a / (a - b)) / kRing);
  }
  if (cross.size() != 4) return false;
  // Each line runs through opposite crossings; its normal is 90 deg on.
  using Vec7 = Eigen::Matrix<double, 7, 1>;
  using Mat7 = Eigen::Matrix<double, 7, 7>;
  Vec7 p;
  p << q0.x, q0.y, 0.5 * (cross[0] + cross[2] - kPi) + kPi / 2, 0.5 * (cross[1] + cross[3] - kPi) + kPi / 2, 0, 1,
      0.7;
  constexpr double kSub[2] = {-0.25, 0.25};
  // Sum of squared residuals, and the normal equations J^T J, J^T r, at pp (each pixel's model is
  // the mean over its 2 x 2 sub-samples).
  struct Normal {
    double cost = 0;
    Mat7 H = Mat7::Zero();
    Vec7 g = Vec7::Zero();
  };
  const auto evaluate = [&](const Vec7& pp) {
    Normal out;
    const double c1 = std::cos(pp[2]), s1 = std::sin(pp[2]), c2 = std::cos(pp[3]), s2 = std::sin(pp[3]);
    const double inv_s = 1 / pp[6], b = pp[5];
    // tanh(u) = 1 - 2 / (exp(2u) + 1): one exp per pixel and line, the sub-samples' factors fixed.
    std::array<double, 4> k1{}, k2{};
    for (int k = 0; k < 4; ++k) {
      const double ox = kSub[k % 2], oy = kSub[k / 2];
      k1[size_t(k)] = std::exp(2 * (c1 * ox + s1 * oy) * inv_s);
      k2[size_t(k)] = std::exp(2 * (c2 * ox + s2 * oy) * inv_s);
    }
    constexpr double kClamp = 40;  // tanh is +-1 in double well before; keeps exp finite
    for (int y = cy - w; y <= cy + w; ++y) {
      const float* row = gray.ptr<float>(y);
      for (int x = cx - w; x <= cx + w; ++x) {
        const double dx0 = x - pp[0], dy0 = y - pp[1];
        const double e1 = std::exp(2 * std::clamp((c1 * dx0 + s1 * dy0) * inv_s, -kClamp, kClamp));
        const double e2 = std::exp(2 * std::clamp((c2 * dx0 + s2 * dy0) * inv_s, -kClamp, kClamp));
        double m = 0;
        Vec7 gr = Vec7::Zero();
        for (int k = 0; k < 4; ++k) {
          const double dx = dx0 + kSub[k % 2], dy = dy0 + kSub[k / 2];
          const double l1 = c1 * dx + s1 * dy, l2 = c2 * dx + s2 * dy;
          const double t1 = 1 - 2 / (e1 * k1[size_t(k)] + 1), t2 = 1 - 2 / (e2 * k2[size_t(k)] + 1);
          m += pp[4] + b * t1 * t2;
          const double d1 = (1 - t1 * t1) * inv_s, d2 = (1 - t2 * t2) * inv_s;
          gr[0] += b * (d1 * -c1 * t2 + t1 * d2 * -c2);
          gr[1] += b * (d1 * -s1 * t2 + t1 * d2 * -s2);
          gr[2] += b * d1 * (-s1 * dx + c1 * dy) * t2;
          gr[3] += b * t1 * d2 * (-s2 * dx + c2 * dy);
          gr[4] += 1;
          gr[5] += t1 * t2;
          gr[6] += b * (-d1 * l1 * inv_s * t2 - t1 * d2 * l2 * inv_s);
        }
        const double r = m / 4 - row[x];
        out.cost += r * r;
        gr /= 4;
        out.H.selfadjointView<Eigen::Lower>().rankUpdate(gr);
        out.g += gr * r;
      }
    }
    out.H = out.H.selfadjointView<Eigen::Lower>();
    return out;
  };
  // a, b by linear least squares for the initial lines (the model is linear in them).
  {
    Eigen::Matrix2d AtA = Eigen::Matrix2d::Zero();
    Eigen::Vector2d Atv = Eigen::Vector2d::Zero();
    const double c1 = std::cos(p[2]), s1 = std::sin(p[2]), c2 = std::cos(p[3]), s2 = std::sin(p[3]);
    for (int y = cy - w; y <= cy + w; ++y)
      for (int x = cx - w; x <= cx + w; ++x) {
        double tt = 0;
        for (double oy : kSub)
          for (double ox : kSub) {
            const double dx = x + ox - p[0], dy = y + oy - p[1];
            tt += std::tanh((c1 * dx + s1 * dy) / p[6]) * std::tanh((c2 * dx + s2 * dy) / p[6]);
          }
        const Eigen::Vector2d row(1, tt / 4);
        AtA += row * row.transpose();
        Atv += row * double(gray.at<float>(y, x));
      }
    const Eigen::Vector2d ab = AtA.ldlt().solve(Atv);
    p[4] = ab[0];
    p[5] = ab[1];
  }
  if (!std::isfinite(p[5]) || std::abs(p[5]) < 5) return false;  // too little contrast (8-bit levels)
  // Levenberg-Marquardt; a trial's normal equations are kept for the next step when it is taken.
  Normal cur = evaluate(p);
  double lambda = 1e-3;
  for (int it = 0; it < 30; ++it) {
    Mat7 A = cur.H;
    A.diagonal() += lambda * cur.H.diagonal();
    const Vec7 step = A.ldlt().solve(-cur.g);
    Vec7 p2 = p + step;
    if (!(p2[6] > 0.05)) p2[6] = 0.05;
    Normal trial = evaluate(p2);
    if (trial.cost < cur.cost) {
      const bool done = cur.cost - trial.cost < 1e-10 * cur.cost || std::hypot(step[0], step[1]) < 1e-5;
      p = p2;
      cur = trial;
      lambda = std::max(1e-7, lambda * 0.3);
      if (done) break;
    } else {
      lambda *= 10;
      if (lambda > 1e6) break;
    }
  }
  const cv::Point2d q(p[0], p[1]);
  if (!std::isfinite(q.x) || !std::isfinite(q.y) || cv::norm(q - q0) > 1.0 || p[6] > w) return false;
  q_inout = cv::Point2f(q);
  return true;
}

// Adjacent feature pairs of a board (indices into object_points()).
std::vector<std::pair<int, int>> adjacent_pairs(const Board& b) {
  std::vector<std::pair<int, int>> out;
  const int cols = b.pattern == Pattern::charuco ? b.cols - 1 : b.cols;
  const int rows = b.pattern == Pattern::charuco ? b.rows - 1 : b.rows;
  for (int y = 0; y < rows; ++y)
    for (int x = 0; x < cols; ++x) {
      const int i = y * cols + x;
      if (x + 1 < cols) out.emplace_back(i, i + 1);
      if (y + 1 < rows) out.emplace_back(i, i + cols);
    }
  return out;
}

int calib_flags(DistortionModel m) {
  return m == DistortionModel::rational ? cv::CALIB_RATIONAL_MODEL : 0;
}

std::vector<std::vector<cv::Point3f>> objects_of(const std::vector<View>& v) {
  std::vector<std::vector<cv::Point3f>> o;
  for (const auto& x : v) o.push_back(x.object);
  return o;
}
std::vector<std::vector<cv::Point2f>> images_of(const std::vector<View>& v, bool right) {
  std::vector<std::vector<cv::Point2f>> o;
  for (const auto& x : v) o.push_back(right ? x.right : x.left);
  return o;
}

struct MonoFit {
  Camera cam;
  double rms = 0;
  std::vector<double> per_view;
  std::vector<cv::Mat> rvecs, tvecs;
  cv::Mat std_intrinsics;  // fx fy cx cy k1 k2 p1 p2 k3 ... (plumb_bob / rational)
};

MonoFit fit_mono(const std::vector<View>& views, bool right, cv::Size size, DistortionModel model) {
  MonoFit f;
  const auto obj = objects_of(views);
  const auto img = images_of(views, right);
  cv::Mat K, D;
  try {
    if (model == DistortionModel::fisheye) {
      std::vector<std::vector<cv::Point3d>> o3;
      std::vector<std::vector<cv::Point2d>> i2;
      for (size_t v = 0; v < obj.size(); ++v) {
        o3.emplace_back(obj[v].begin(), obj[v].end());
        i2.emplace_back(img[v].begin(), img[v].end());
      }
      f.rms = cv::fisheye::calibrate(o3, i2, size, K, D, f.rvecs, f.tvecs,
                                     cv::fisheye::CALIB_RECOMPUTE_EXTRINSIC | cv::fisheye::CALIB_FIX_SKEW,
                                     cv::TermCriteria(3, 100, 1e-10));
      for (size_t v = 0; v < obj.size(); ++v) {
        std::vector<cv::Point2d> p;
        cv::fisheye::projectPoints(o3[v], p, f.rvecs[v], f.tvecs[v], K, D);
        double s = 0;
        for (size_t k = 0; k < p.size(); ++k) s += std::pow(cv::norm(p[k] - i2[v][k]), 2);
        f.per_view.push_back(std::sqrt(s / double(p.size())));
      }
    } else {
      cv::Mat std_ext, pve;
      f.rms = cv::calibrateCamera(obj, img, size, K, D, f.rvecs, f.tvecs, f.std_intrinsics, std_ext, pve,
                                  calib_flags(model), cv::TermCriteria(3, 100, DBL_EPSILON));
      for (int i = 0; i < pve.rows; ++i) f.per_view.push_back(pve.at<double>(i));
      // OpenCV 4.6 estimates the residual variance as sum|e|^2 / (points - parameters), counting
      // each point once although it gives two residuals: the deviations come out ~sqrt(2) too
      // large (checked against the seed-to-seed spread of synthetic calibrations). Correct it.
      size_t points = 0;
      for (const auto& v : img) points += v.size();
      const double params = double(cv::countNonZero(f.std_intrinsics)) + 6.0 * double(img.size());
      const double n = double(points);
      if (2 * n > params && n > params) f.std_intrinsics *= std::sqrt((n - params) / (2 * n - params));
    }
  } catch (const cv::Exception& e) {
    throw_job_failed(std::string("calibration of the ") + (right ? "right" : "left") +
                     " camera failed: " + e.err);
  }
  if (!std::isfinite(f.rms)) throw_job_failed("calibration diverged (non-finite error)");
  f.cam.K = cv::Matx33d(K);
  D.reshape(1, 1).convertTo(f.cam.D, CV_64F);
  return f;
}

struct StereoFit {
  Rig rig;
  double rms = 0;
  std::vector<double> per_view;  // sqrt((l^2 + r^2) / 2)
  std::vector<double> per_view_left, per_view_right;
  MonoFit left, right;
};

StereoFit fit_stereo(const std::vector<View>& views, cv::Size size, DistortionModel model) {
  StereoFit s;
  s.left = fit_mono(views, false, size, model);
  s.right = fit_mono(views, true, size, model);
  const auto obj = objects_of(views);
  const auto l = images_of(views, false), r = images_of(views, true);
  cv::Mat K1(s.left.cam.K), D1 = s.left.cam.D.clone(), K2(s.right.cam.K), D2 = s.right.cam.D.clone();
  cv::Mat R, T, E, F, pve;
  try {
    if (model == DistortionModel::fisheye) {
      std::vector<std::vector<cv::Point3d>> o3;
      std::vector<std::vector<cv::Point2d>> l2, r2;
      for (size_t v = 0; v < obj.size(); ++v) {
        o3.emplace_back(obj[v].begin(), obj[v].end());
        l2.emplace_back(l[v].begin(), l[v].end());
        r2.emplace_back(r[v].begin(), r[v].end());
      }
      s.rms = cv::fisheye::stereoCalibrate(o3, l2, r2, K1, D1, K2, D2, size, R, T,
                                           cv::fisheye::CALIB_USE_INTRINSIC_GUESS | cv::fisheye::CALIB_FIX_SKEW,
                                           cv::TermCriteria(3, 100, 1e-10));
      s.per_view.assign(views.size(), s.rms);
      s.per_view_left = s.left.per_view;
      s.per_view_right = s.right.per_view;
    } else {
      s.rms = cv::stereoCalibrate(obj, l, r, K1, D1, K2, D2, size, R, T, E, F, pve,
                                  cv::CALIB_USE_INTRINSIC_GUESS | calib_flags(model),
                                  cv::TermCriteria(3, 100, 1e-7));
      for (int i = 0; i < pve.rows; ++i) {
        const double a = pve.at<double>(i, 0), b = pve.at<double>(i, 1);
        s.per_view_left.push_back(a);
        s.per_view_right.push_back(b);
        s.per_view.push_back(std::sqrt(0.5 * (a * a + b * b)));
      }
    }
  } catch (const cv::Exception& e) {
    throw_job_failed(std::string("stereo calibration failed: ") + e.err);
  }
  if (!std::isfinite(s.rms) || cv::norm(T) <= 0) throw_job_failed("stereo calibration diverged");
  Rig& rig = s.rig;
  rig.image_size = size;
  rig.model = model;
  rig.left.K = cv::Matx33d(K1);
  D1.reshape(1, 1).convertTo(rig.left.D, CV_64F);
  Camera rc;
  rc.K = cv::Matx33d(K2);
  D2.reshape(1, 1).convertTo(rc.D, CV_64F);
  rig.right = rc;
  cv::Mat Rd, Td;
  R.convertTo(Rd, CV_64F);
  T.convertTo(Td, CV_64F);
  rig.R = cv::Matx33d(Rd);
  rig.T = cv::Vec3d(Td.at<double>(0), Td.at<double>(1), Td.at<double>(2));
  rig.update_essential();
  return s;
}

// Views whose error exceeds the robust threshold; returns the threshold.
double outlier_threshold(const std::vector<double>& errors, const CalibrateOptions& o) {
  const double m = median_or(errors, 0);
  std::vector<double> dev;
  for (double e : errors) dev.push_back(std::abs(e - m));
  const double mad = median_or(dev, 0);
  return std::max(m + o.outlier_k * kMadToSigma * mad, o.outlier_floor_ratio * m);
}

struct Rejection {
  std::string name;
  double rms_px, threshold_px;
  int round;
};

// Repeats `fit` while views exceed the threshold. `errors(fit)` gives the per-view errors.
template <class Fit, class FitFn, class ErrFn>
Fit fit_with_rejection(std::vector<View>& views, const CalibrateOptions& o, FitFn fit, ErrFn errors,
                       std::vector<Rejection>& rejected) {
  if (int(views.size()) < o.min_views)
    throw_job_failed("only " + std::to_string(views.size()) + " usable views, at least " +
                     std::to_string(o.min_views) + " needed (show the board in more images)");
  Fit f = fit(views);
  for (int round = 1; o.outlier_k > 0 && round <= o.outlier_rounds; ++round) {
    const std::vector<double> e = errors(f);
    const double thr = outlier_threshold(e, o);
    std::vector<View> keep;
    std::vector<Rejection> now;
    for (size_t i = 0; i < views.size(); ++i) {
      if (e[i] > thr) now.push_back({views[i].name, e[i], thr, round});
      else keep.push_back(views[i]);
    }
    if (now.empty()) break;
    if (int(keep.size()) < o.min_views) {
      spdlog::warn("{} views exceed the outlier threshold {:.3f} px, but rejecting them would leave fewer than {}",
                   now.size(), thr, o.min_views);
      break;
    }
    for (const auto& r : now) spdlog::info("rejecting view {}: RMS {:.3f} px > threshold {:.3f} px", r.name, r.rms_px, thr);
    rejected.insert(rejected.end(), now.begin(), now.end());
    views = std::move(keep);
    f = fit(views);
  }
  return f;
}

json rejections_json(const std::vector<Rejection>& r) {
  json a = json::array();
  for (const auto& x : r)
    a.push_back({{"name", x.name},
                 {"rms_px", x.rms_px},
                 {"threshold_px", x.threshold_px},
                 {"round", x.round},
                 {"reason", "per-view RMS reprojection error above median + k*MAD"}});
  return a;
}

// Board tilt (deg): angle between the board normal and the optical axis.
std::vector<double> tilts_deg(const std::vector<cv::Mat>& rvecs) {
  std::vector<double> t;
  for (const auto& rv : rvecs) {
    cv::Matx33d R;
    cv::Rodrigues(rv, R);
    t.push_back(std::acos(std::min(1.0, std::abs(R(2, 2)))) * kDeg);
  }
  return t;
}

struct Coverage {
  double fraction = 0;
  cv::Mat picture;
};

Coverage coverage_of(const std::vector<std::vector<cv::Point2f>>& pts, cv::Size size, cv::Size grid) {
  cv::Mat count = cv::Mat::zeros(grid, CV_32S);
  for (const auto& v : pts)
    for (const auto& p : v) {
      const int gx = std::clamp(int(p.x * grid.width / size.width), 0, grid.width - 1);
      const int gy = std::clamp(int(p.y * grid.height / size.height), 0, grid.height - 1);
      count.at<int>(gy, gx)++;
    }
  Coverage c;
  c.fraction = double(cv::countNonZero(count)) / double(grid.area());
  c.picture = cv::Mat(size, CV_8UC3, cv::Scalar(40, 40, 40));
  for (int gy = 0; gy < grid.height; ++gy)
    for (int gx = 0; gx < grid.width; ++gx) {
      const cv::Rect cell(gx * size.width / grid.width, gy * size.height / grid.height, size.width / grid.width,
                          size.height / grid.height);
      if (count.at<int>(gy, gx) > 0) cv::rectangle(c.picture, cell, cv::Scalar(0, 90, 0), cv::FILLED);
      cv::rectangle(c.picture, cell, cv::Scalar(90, 90, 90), 1);
    }
  for (const auto& v : pts)
    for (const auto& p : v) cv::circle(c.picture, p, 2, cv::Scalar(0, 220, 255), cv::FILLED);
  return c;
}

json tilt_json(const std::vector<double>& t) {
  if (t.empty()) return json::object();
  return {{"min_deg", *std::min_element(t.begin(), t.end())}, {"max_deg", *std::max_element(t.begin(), t.end())}};
}

// Intrinsic standard deviations as a JSON object (plumb_bob/rational order).
json intrinsics_std_json(const cv::Mat& s, int n_dist) {
  if (s.empty()) return nullptr;
  const double* d = s.ptr<double>();
  json dist = json::array();
  for (int i = 4; i < int(s.total()) && i < 4 + n_dist; ++i) dist.push_back(d[i]);
  return {{"fx_px", d[0]}, {"fy_px", d[1]}, {"cx_px", d[2]}, {"cy_px", d[3]}, {"distortion", dist}};
}

json camera_json(const Camera& c) {
  std::vector<double> d(c.D.begin<double>(), c.D.end<double>());
  return {{"fx_px", c.fx()}, {"fy_px", c.fy()}, {"cx_px", c.cx()}, {"cy_px", c.cy()}, {"distortion", d}};
}

// Standard deviation of the extrinsics (rotation vector, rad; T, length unit), conditional on
// the intrinsics and the left board poses: sigma^2 (J^T J)^-1 of the right-image residuals.
struct ExtrinsicStd {
  cv::Vec3d rot_rad{0, 0, 0}, t{0, 0, 0};
  bool ok = false;
};

ExtrinsicStd extrinsic_std(const Rig& rig, const std::vector<View>& views) {
  ExtrinsicStd out;
  if (rig.model == DistortionModel::fisheye) return out;
  std::vector<cv::Mat> rb, tb;
  for (const auto& v : views) {
    cv::Mat rv, tv;
    cv::solvePnP(v.object, v.left, cv::Mat(rig.left.K), rig.left.D, rv, tv, false, cv::SOLVEPNP_ITERATIVE);
    rb.push_back(rv);
    tb.push_back(tv);
  }
  auto residuals = [&](const cv::Vec<double, 6>& p) {
    cv::Matx33d R;
    cv::Rodrigues(cv::Vec3d(p[0], p[1], p[2]), R);
    const cv::Vec3d T(p[3], p[4], p[5]);
    std::vector<double> r;
    for (size_t v = 0; v < views.size(); ++v) {
      cv::Matx33d Rb;
      cv::Rodrigues(rb[v], Rb);
      const cv::Matx33d Rc = R * Rb;
      const cv::Vec3d tc = R * cv::Vec3d(tb[v]) + T;
      cv::Vec3d rc;
      cv::Rodrigues(Rc, rc);
      std::vector<cv::Point2d> proj;
      const std::vector<cv::Point3d> obj(views[v].object.begin(), views[v].object.end());
      cv::projectPoints(obj, rc, tc, cv::Mat(rig.right->K), rig.right->D, proj);
      for (size_t k = 0; k < proj.size(); ++k) {
        r.push_back(proj[k].x - views[v].right[k].x);
        r.push_back(proj[k].y - views[v].right[k].y);
      }
    }
    return r;
  };
  cv::Vec3d r0;
  cv::Rodrigues(rig.R, r0);
  const cv::Vec<double, 6> p0(r0[0], r0[1], r0[2], rig.T[0], rig.T[1], rig.T[2]);
  const std::vector<double> res0 = residuals(p0);
  const int n = int(res0.size());
  if (n <= 6) return out;
  cv::Mat J(n, 6, CV_64F);
  const double tscale = std::max(1e-9, cv::norm(rig.T));
  for (int j = 0; j < 6; ++j) {
    const double h = j < 3 ? 1e-6 : 1e-6 * tscale;
    cv::Vec<double, 6> a = p0, b = p0;
    a[j] += h;
    b[j] -= h;
    const auto ra = residuals(a), rbm = residuals(b);
    for (int i = 0; i < n; ++i) J.at<double>(i, j) = (ra[size_t(i)] - rbm[size_t(i)]) / (2 * h);
  }
  double sse = 0;
  for (double x : res0) sse += x * x;
  const double s2 = sse / double(n - 6);
  cv::Mat cov;
  if (cv::invert(J.t() * J, cov, cv::DECOMP_SVD) == 0) return out;
  cov *= s2;
  for (int j = 0; j < 3; ++j) out.rot_rad[j] = std::sqrt(cov.at<double>(j, j));
  for (int j = 0; j < 3; ++j) out.t[j] = std::sqrt(cov.at<double>(j + 3, j + 3));
  out.ok = true;
  return out;
}

// Rectifies and triangulates the points of one view.
void rectified_points(const Rig& rig, const View& v, std::vector<cv::Point2d>& l, std::vector<cv::Point2d>& r) {
  std::vector<cv::Point2d> li(v.left.begin(), v.left.end()), ri(v.right.begin(), v.right.end());
  if (rig.model == DistortionModel::fisheye) {
    cv::fisheye::undistortPoints(li, l, cv::Mat(rig.left.K), rig.left.D, rig.R1, rig.P1);
    cv::fisheye::undistortPoints(ri, r, cv::Mat(rig.right->K), rig.right->D, rig.R2, rig.P2);
  } else {
    const cv::TermCriteria tc(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-12);
    cv::undistortPoints(li, l, cv::Mat(rig.left.K), rig.left.D, rig.R1, rig.P1, tc);
    cv::undistortPoints(ri, r, cv::Mat(rig.right->K), rig.right->D, rig.R2, rig.P2, tc);
  }
}

// Plane fit RMS (SVD) of 3-D points.
double plane_rms(const std::vector<cv::Point3d>& X) {
  if (X.size() < 4) return 0;
  cv::Mat A(int(X.size()), 3, CV_64F);
  cv::Point3d c(0, 0, 0);
  for (const auto& x : X) c += x;
  c *= 1.0 / double(X.size());
  for (int i = 0; i < A.rows; ++i) {
    A.at<double>(i, 0) = X[size_t(i)].x - c.x;
    A.at<double>(i, 1) = X[size_t(i)].y - c.y;
    A.at<double>(i, 2) = X[size_t(i)].z - c.z;
  }
  cv::Mat w, u, vt;
  cv::SVD::compute(A, w, u, vt);
  return w.at<double>(2) / std::sqrt(double(X.size()));
}

}  // namespace

bool DetectOptions::validate(std::string* why) const {
  if (!(subpix_window_fraction > 0 && subpix_window_fraction <= 1)) {
    if (why) *why = "subpix_window_fraction must be in (0, 1]";
    return false;
  }
  if (!(subpix_blur_sigma >= 0 && subpix_blur_sigma <= 5)) {
    if (why) *why = "subpix_blur_sigma must be in [0, 5] px";
    return false;
  }
  if (!(charuco_window_fraction > 0 && charuco_window_fraction <= 2)) {
    if (why) *why = "charuco_window_fraction must be in (0, 2]";
    return false;
  }
  if (threads < 0) {
    if (why) *why = "threads must be >= 0";
    return false;
  }
  return true;
}

json DetectOptions::to_json() const {
  return {{"sector_based", sector_based},
          {"subpix_window_fraction", subpix_window_fraction},
          {"subpix_blur_sigma", subpix_blur_sigma},
          {"saddle_fit", saddle_fit},
          {"charuco_window_fraction", charuco_window_fraction},
          {"threads", threads}};
}

bool CalibrateOptions::validate(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  if (!board.validate(why) || !detect.validate(why)) return false;
  if (min_views < 2) return fail("min_views must be at least 2");
  if (outlier_rounds < 0) return fail("outlier_rounds must be >= 0");
  if (outlier_floor_ratio < 1) return fail("outlier_floor_ratio must be >= 1");
  if (alpha < -1 || alpha > 1) return fail("alpha must be in [0, 1] (or -1 for OpenCV's default)");
  if (coverage_grid.width < 1 || coverage_grid.height < 1) return fail("coverage_grid must be positive");
  for (double d : depth_distances)
    if (!(d > 0)) return fail("depth_distances must be positive");
  return true;
}

json CalibrateOptions::to_json() const {
  return {{"board", board.to_json()},
          {"detect", detect.to_json()},
          {"model", binocle::to_string(model)},
          {"outlier_k", outlier_k},
          {"outlier_floor_ratio", outlier_floor_ratio},
          {"outlier_rounds", outlier_rounds},
          {"min_views", min_views},
          {"alpha", alpha},
          {"coverage_grid", {coverage_grid.width, coverage_grid.height}},
          {"coverage_warn", coverage_warn},
          {"tilt_warn_deg", tilt_warn_deg},
          {"depth_distances", depth_distances},
          {"hold_out", hold_out}};
}

Detection detect_board(const cv::Mat& image, const Board& board, const DetectOptions& o) {
  Detection d;
  d.image_size = image.size();
  const cv::Mat gray = to_gray(image);
  if (board.pattern == Pattern::chessboard) {
    const cv::Size ps(board.cols, board.rows);
    std::vector<cv::Point2f> c;
    bool ok;
    if (o.sector_based) {
      ok = cv::findChessboardCornersSB(gray, ps, c, cv::CALIB_CB_ACCURACY | cv::CALIB_CB_NORMALIZE_IMAGE);
    } else {
      ok = cv::findChessboardCorners(gray, ps, c, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_FAST_CHECK);
      if (ok) {
        const int w = std::clamp(int(min_adjacent_px(c, board.cols, board.rows) * o.subpix_window_fraction), 3, 11);
        cv::Mat g = gray;  // see DetectOptions::subpix_blur_sigma
        if (o.subpix_blur_sigma > 0) cv::GaussianBlur(gray, g, cv::Size(), o.subpix_blur_sigma);
        cv::cornerSubPix(g, c, cv::Size(w, w), cv::Size(-1, -1),
                         cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 40, 0.001));
        if (o.saddle_fit) {
          cv::Mat gf;
          gray.convertTo(gf, CV_32F);
          for (auto& q : c) refine_saddle(gf, q, w);
        }
      }
    }
    if (ok && int(c.size()) == board.cols * board.rows) {
      d.found = true;
      d.points = c;
      d.ids.resize(c.size());
      std::iota(d.ids.begin(), d.ids.end(), 0);
    }
  } else if (board.pattern == Pattern::circles) {
    std::vector<cv::Point2f> c;
    const int flags = board.asymmetric ? cv::CALIB_CB_ASYMMETRIC_GRID : cv::CALIB_CB_SYMMETRIC_GRID;
    if (cv::findCirclesGrid(gray, cv::Size(board.cols, board.rows), c, flags) &&
        int(c.size()) == board.cols * board.rows) {
      d.found = true;
      d.points = c;
      d.ids.resize(c.size());
      std::iota(d.ids.begin(), d.ids.end(), 0);
    }
  } else {
    const auto cb = make_charuco(board);
    std::vector<std::vector<cv::Point2f>> mc;
    std::vector<int> mid;
    cv::aruco::detectMarkers(gray, cb->dictionary, mc, mid);
    if (!mid.empty()) {
      std::vector<cv::Point2f> cc;
      std::vector<int> cid;
      cv::aruco::interpolateCornersCharuco(mc, mid, gray, cb, cc, cid);
      // OpenCV 4.6 returns these corners about +0.5 px off in x and y (measured against rendered
      // truth, tests/test_synth.cpp): refine them again, with a window kept inside the white gap
      // between the corner and the nearest marker so that marker edges do not pull on it; the
      // saddle fit (same window) then removes cornerSubPix's pixel locking.
      if (!cc.empty()) {
        double side = 1e9;
        for (const auto& q : mc)
          for (int k = 0; k < 4; ++k) side = std::min(side, double(cv::norm(q[size_t(k)] - q[size_t((k + 1) % 4)])));
        const double marker = board.marker > 0 ? board.marker : 0.7 * board.square;
        const double gap_px = side * (board.square - marker) / (2 * marker);
        const int w = std::clamp(int(gap_px * o.charuco_window_fraction), 2, 11);
        cv::cornerSubPix(gray, cc, cv::Size(w, w), cv::Size(-1, -1),
                         cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 40, 0.001));
        if (o.saddle_fit) {
          cv::Mat gf;
          gray.convertTo(gf, CV_32F);
          for (auto& q : cc) refine_saddle(gf, q, w);
        }
      }
      if (cc.size() >= 6) {
        d.found = true;
        d.points = cc;
        d.ids = cid;
      }
    }
  }
  if (!d.found) d.problem = "no board found";
  return d;
}

std::vector<Detection> detect_all(const std::vector<fs::path>& files, const Board& board, const DetectOptions& o,
                                  Progress* progress) {
  std::vector<Detection> out(files.size());
  std::atomic<size_t> next{0};
  auto work = [&] {
    for (size_t i = next++; i < files.size() && !interrupted(); i = next++) {
      Detection d;
      try {
        d = detect_board(read_image(files[i], 1 /*IMREAD_COLOR*/), board, o);
      } catch (const Error& e) {
        d.problem = std::string("unreadable: ") + e.what();
      } catch (const cv::Exception& e) {
        d.problem = std::string("detection failed: ") + e.err;
      }
      d.file = files[i];
      out[i] = std::move(d);
      if (progress) progress->tick();
    }
  };
  const int n = std::max(1, std::min<int>(o.threads > 0 ? o.threads : int(std::thread::hardware_concurrency()),
                                          int(files.size())));
  std::vector<std::thread> pool;
  for (int t = 1; t < n; ++t) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  if (interrupted()) throw Error(ExitCode::interrupted, "interrupted");
  return out;
}

std::string pair_name(const fs::path& left_file) {
  std::string s = left_file.stem().string();
  for (const char* tok : {"left", "Left", "LEFT"}) {
    const auto pos = s.find(tok);
    if (pos != std::string::npos) {
      s.erase(pos, std::string(tok).size());
      break;
    }
  }
  while (!s.empty() && (s.front() == '_' || s.front() == '-')) s.erase(s.begin());
  while (!s.empty() && (s.back() == '_' || s.back() == '-')) s.pop_back();
  return s.empty() ? left_file.stem().string() : s;
}

std::vector<View> stereo_views(const std::vector<std::pair<Detection, Detection>>& pairs, const Board& board) {
  const auto obj = board.object_points();
  std::vector<View> views;
  for (const auto& [l, r0] : pairs) {
    if (!l.found || !r0.found) continue;
    Detection r = r0;
    // A chessboard or circle grid may be found rotated by 180 degrees in one image: make the
    // right ordering agree with the left (both cameras look the same way).
    if (board.pattern != Pattern::charuco && r.points.size() == l.points.size() && l.points.size() > 1) {
      const cv::Point2f dl = l.points.back() - l.points.front(), dr = r.points.back() - r.points.front();
      if (dl.dot(dr) < 0) std::reverse(r.points.begin(), r.points.end());
    }
    std::map<int, cv::Point2f> rm;
    for (size_t k = 0; k < r.ids.size(); ++k) rm[r.ids[k]] = r.points[k];
    View v;
    v.name = pair_name(l.file);
    for (size_t k = 0; k < l.ids.size(); ++k) {
      auto it = rm.find(l.ids[k]);
      if (it == rm.end() || l.ids[k] < 0 || l.ids[k] >= int(obj.size())) continue;
      v.object.push_back(obj[size_t(l.ids[k])]);
      v.left.push_back(l.points[k]);
      v.right.push_back(it->second);
    }
    if (v.object.size() >= 6) views.push_back(std::move(v));
  }
  return views;
}

std::vector<View> mono_views(const std::vector<Detection>& detections, const Board& board) {
  const auto obj = board.object_points();
  std::vector<View> views;
  for (const auto& d : detections) {
    if (!d.found) continue;
    View v;
    v.name = d.file.stem().string();
    for (size_t k = 0; k < d.ids.size(); ++k) {
      if (d.ids[k] < 0 || d.ids[k] >= int(obj.size())) continue;
      v.object.push_back(obj[size_t(d.ids[k])]);
      v.left.push_back(d.points[k]);
    }
    if (v.object.size() >= 6) views.push_back(std::move(v));
  }
  return views;
}

json StereoEvaluation::to_json() const {
  return {{"views", views},
          {"points", points},
          {"epipolar_rms_px", epipolar_rms_px},
          {"epipolar_mean_px", epipolar_mean_px},
          {"epipolar_max_px", epipolar_max_px},
          {"transfer_rms_px", transfer_rms_px},
          {"spacing_mean", spacing_mean},
          {"spacing_error_pct", spacing_error_pct},
          {"spacing_rms_pct", spacing_rms_pct},
          {"planarity_rms", planarity_rms}};
}

StereoEvaluation evaluate_stereo(const Rig& rig, const std::vector<View>& views, const Board& board) {
  if (!rig.is_stereo() || !rig.has_rectification()) throw_bad_input("", "evaluation needs a rectified stereo rig");
  StereoEvaluation ev;
  double se = 0, sa = 0, st = 0, sp = 0, sr = 0, sp2 = 0, pl = 0;
  int nt = 0, ns = 0;
  const auto obj_all = board.object_points();
  const auto adj = adjacent_pairs(board);
  for (const auto& v : views) {
    std::vector<cv::Point2d> l, r;
    rectified_points(rig, v, l, r);
    for (size_t k = 0; k < l.size(); ++k) {
      const double dy = std::abs(l[k].y - r[k].y);
      se += dy * dy;
      sa += dy;
      ev.epipolar_max_px = std::max(ev.epipolar_max_px, dy);
      ev.points++;
    }
    // Transfer: board pose from the left image alone, through R,T into the right image.
    cv::Mat rv, tv;
    if (rig.model == DistortionModel::fisheye) {
      std::vector<cv::Point2d> li(v.left.begin(), v.left.end()), un;
      cv::fisheye::undistortPoints(li, un, cv::Mat(rig.left.K), rig.left.D);
      cv::solvePnP(v.object, un, cv::Mat::eye(3, 3, CV_64F), cv::Mat(), rv, tv);
    } else {
      cv::solvePnP(v.object, v.left, cv::Mat(rig.left.K), rig.left.D, rv, tv);
    }
    cv::Matx33d Rb;
    cv::Rodrigues(rv, Rb);
    std::vector<cv::Point3d> cam_r;
    for (const auto& p : v.object) cam_r.push_back(cv::Point3d(rig.R * (Rb * cv::Vec3d(p.x, p.y, p.z) + cv::Vec3d(tv)) + rig.T));
    const auto proj = project_points(*rig.right, rig.model, cam_r);
    for (size_t k = 0; k < proj.size(); ++k) {
      st += std::pow(cv::norm(proj[k] - cv::Point2d(v.right[k])), 2);
      nt++;
    }
    // Triangulation with the rectified rig: X = Q (x, y, d, 1).
    std::map<std::pair<float, float>, cv::Point3d> by_obj;
    std::vector<cv::Point3d> X;
    const cv::Matx44d Q(rig.Q);
    for (size_t k = 0; k < l.size(); ++k) {
      const cv::Vec4d h = Q * cv::Vec4d(l[k].x, 0.5 * (l[k].y + r[k].y), l[k].x - r[k].x, 1.0);
      const cv::Point3d x(h[0] / h[3], h[1] / h[3], h[2] / h[3]);
      X.push_back(x);
      by_obj[{v.object[k].x, v.object[k].y}] = x;
    }
    pl += std::pow(plane_rms(X), 2);
    for (const auto& [a, b] : adj) {
      const auto ia = by_obj.find({obj_all[size_t(a)].x, obj_all[size_t(a)].y});
      const auto ib = by_obj.find({obj_all[size_t(b)].x, obj_all[size_t(b)].y});
      if (ia == by_obj.end() || ib == by_obj.end()) continue;
      // against the true distance of the pair (board.square except on asymmetric circle grids)
      const double d = cv::norm(ia->second - ib->second);
      const double truth = cv::norm(obj_all[size_t(a)] - obj_all[size_t(b)]);
      sp += d;
      sr += d / truth;
      sp2 += std::pow(d / truth - 1.0, 2);
      ns++;
    }
    ev.views++;
  }
  if (ev.points) {
    ev.epipolar_rms_px = std::sqrt(se / ev.points);
    ev.epipolar_mean_px = sa / ev.points;
  }
  if (nt) ev.transfer_rms_px = std::sqrt(st / nt);
  if (ns) {
    ev.spacing_mean = sp / ns;
    ev.spacing_error_pct = (sr / ns - 1.0) * 100.0;
    ev.spacing_rms_pct = std::sqrt(sp2 / ns) * 100.0;
  }
  if (ev.views) ev.planarity_rms = std::sqrt(pl / ev.views);
  return ev;
}

Result calibrate_mono(const std::vector<View>& views_in, cv::Size size, const CalibrateOptions& o) {
  std::string why;
  if (!o.validate(&why)) throw Error(ExitCode::usage, "invalid options: " + why);
  std::vector<View> views = views_in;
  std::vector<Rejection> rejected;
  const MonoFit f = fit_with_rejection<MonoFit>(
      views, o, [&](const std::vector<View>& v) { return fit_mono(v, false, size, o.model); },
      [](const MonoFit& m) { return m.per_view; }, rejected);
  Result res;
  res.rig.image_size = size;
  res.rig.model = o.model;
  res.rig.left = f.cam;
  json& rep = res.report;
  rep["format"] = "binocle.calibration/1";
  rep["mode"] = "mono";
  rep["image_size"] = {size.width, size.height};
  rep["rms_px"] = f.rms;
  json pv = json::array();
  for (size_t i = 0; i < views.size(); ++i) pv.push_back({{"name", views[i].name}, {"rms_px", f.per_view[i]}});
  rep["per_view"] = pv;
  rep["rejected_views"] = rejections_json(rejected);
  rep["camera"] = camera_json(f.cam);
  const Coverage cov = coverage_of(images_of(views, false), size, o.coverage_grid);
  res.coverage = cov.picture;
  const auto tilts = tilts_deg(f.rvecs);
  rep["coverage"] = {{"grid", {o.coverage_grid.width, o.coverage_grid.height}}, {"fraction", cov.fraction}};
  rep["tilt"] = tilt_json(tilts);
  rep["uncertainty"] = {{"camera", intrinsics_std_json(f.std_intrinsics, int(f.cam.D.total()))}};
  if (cov.fraction < o.coverage_warn)
    res.warnings.push_back("corners cover only " + std::to_string(int(cov.fraction * 100)) +
                           "% of the image grid: show the board near the edges and corners");
  if (!tilts.empty() && *std::max_element(tilts.begin(), tilts.end()) < o.tilt_warn_deg)
    res.warnings.push_back("the board is never tilted more than " + std::to_string(int(o.tilt_warn_deg)) +
                           " deg: focal length and distortion are poorly constrained");
  rep["warnings"] = res.warnings;
  return res;
}

Result calibrate_stereo(const std::vector<View>& views_in, cv::Size size, const CalibrateOptions& o) {
  std::string why;
  if (!o.validate(&why)) throw Error(ExitCode::usage, "invalid options: " + why);
  std::vector<View> views = views_in;
  std::vector<Rejection> rejected;
  StereoFit f = fit_with_rejection<StereoFit>(
      views, o, [&](const std::vector<View>& v) { return fit_stereo(v, size, o.model); },
      [](const StereoFit& s) { return s.per_view; }, rejected);
  Result res;
  res.rig = f.rig;
  res.rig.compute_rectification(o.alpha);
  const Rig& rig = res.rig;
  json& rep = res.report;
  rep["format"] = "binocle.calibration/1";
  rep["mode"] = "stereo";
  rep["image_size"] = {size.width, size.height};
  rep["rms_px"] = f.rms;
  json pv = json::array();
  for (size_t i = 0; i < views.size(); ++i)
    pv.push_back({{"name", views[i].name},
                  {"rms_px", f.per_view[i]},
                  {"left_rms_px", f.per_view_left[i]},
                  {"right_rms_px", f.per_view_right[i]}});
  rep["per_view"] = pv;
  rep["rejected_views"] = rejections_json(rejected);
  rep["left"] = camera_json(rig.left);
  rep["right"] = camera_json(*rig.right);
  cv::Vec3d rvec;
  cv::Rodrigues(rig.R, rvec);
  rep["extrinsics"] = {{"rotation_deg", cv::norm(rvec) * kDeg},
                       {"rvec_rad", {rvec[0], rvec[1], rvec[2]}},
                       {"T", {rig.T[0], rig.T[1], rig.T[2]}},
                       {"baseline", rig.baseline_mm()}};
  const Coverage cl = coverage_of(images_of(views, false), size, o.coverage_grid);
  const Coverage cr = coverage_of(images_of(views, true), size, o.coverage_grid);
  cv::hconcat(cl.picture, cr.picture, res.coverage);
  const auto tilts = tilts_deg(f.left.rvecs);
  rep["coverage"] = {{"grid", {o.coverage_grid.width, o.coverage_grid.height}},
                     {"left_fraction", cl.fraction},
                     {"right_fraction", cr.fraction}};
  rep["tilt"] = tilt_json(tilts);
  if (std::min(cl.fraction, cr.fraction) < o.coverage_warn)
    res.warnings.push_back("corners cover only " + std::to_string(int(std::min(cl.fraction, cr.fraction) * 100)) +
                           "% of the image grid: show the board near the edges and corners");
  if (!tilts.empty() && *std::max_element(tilts.begin(), tilts.end()) < o.tilt_warn_deg)
    res.warnings.push_back("the board is never tilted more than " + std::to_string(int(o.tilt_warn_deg)) +
                           " deg: focal length and distortion are poorly constrained");
  const StereoEvaluation ev = evaluate_stereo(rig, views, o.board);
  rep["calibration_views"] = ev.to_json();

  // Uncertainty: intrinsics from the mono fits' Jacobians, extrinsics from the stereo residuals.
  const ExtrinsicStd es = extrinsic_std(rig, views);
  json unc = {{"left", intrinsics_std_json(f.left.std_intrinsics, int(rig.left.D.total()))},
              {"right", intrinsics_std_json(f.right.std_intrinsics, int(rig.right->D.total()))},
              {"note", "1-sigma; intrinsics from each camera's calibration, extrinsics conditional on them; depth sigma "
                        "treats f, baseline, cx1, cx2 and the rotation about y as independent (an upper bound)"}};
  if (es.ok) {
    unc["extrinsics"] = {{"rvec_deg", {es.rot_rad[0] * kDeg, es.rot_rad[1] * kDeg, es.rot_rad[2] * kDeg}},
                         {"T", {es.t[0], es.t[1], es.t[2]}}};
    // Depth Z = f B / d: relative errors of f and B scale Z; a disparity offset error (cx1 - cx2
    // and the rotation about y) grows with Z^2.
    const double fpx = rig.rectified_focal_px(), B = rig.baseline_mm();
    double sf = 0, sd0 = es.rot_rad[1] * fpx;
    if (!f.left.std_intrinsics.empty() && !f.right.std_intrinsics.empty()) {
      sf = std::hypot(f.left.std_intrinsics.at<double>(0), f.right.std_intrinsics.at<double>(0)) / std::sqrt(2.0);
      sd0 = std::sqrt(std::pow(f.left.std_intrinsics.at<double>(2), 2) +
                      std::pow(f.right.std_intrinsics.at<double>(2), 2) + sd0 * sd0);
    }
    const double sB = std::abs(rig.T.dot(es.t)) / std::max(1e-12, B);  // conservative: along T
    const double sBn = std::sqrt(es.t.dot(es.t));
    std::vector<double> dist = o.depth_distances;
    if (dist.empty()) dist = {10 * B, 20 * B, 50 * B, 100 * B};
    json dj = json::array();
    for (double Z : dist) {
      const double a = Z * sf / fpx, b = Z * std::max(sB, 0.0) / B, c = Z * Z / (fpx * B) * sd0;
      const double s = std::sqrt(a * a + b * b + c * c);
      dj.push_back({{"distance", Z}, {"baselines", Z / B}, {"sigma", s}, {"sigma_pct", 100.0 * s / Z}});
    }
    unc["depth"] = dj;
    unc["baseline_sigma"] = sBn;
    unc["disparity_offset_sigma_px"] = sd0;
  }
  rep["uncertainty"] = unc;
  rep["warnings"] = res.warnings;
  return res;
}

namespace {

cv::Size common_size(const std::vector<Detection>& ds) {
  cv::Size size;
  fs::path first;
  for (const auto& d : ds) {
    if (d.image_size.area() == 0) continue;
    if (size.area() == 0) {
      size = d.image_size;
      first = d.file;
    } else if (d.image_size != size) {
      throw_bad_input(d.file.string(), "is " + std::to_string(d.image_size.width) + "x" +
                                           std::to_string(d.image_size.height) + " but " + first.filename().string() +
                                           " is " + std::to_string(size.width) + "x" + std::to_string(size.height) +
                                           " (all calibration images must have one size)");
    }
  }
  return size;
}

void warn_skipped(const std::vector<Detection>& ds, json& skipped) {
  for (const auto& d : ds) {
    if (d.found) continue;
    spdlog::warn("{}: skipped: {}", d.file.string(), d.problem);
    skipped.push_back({{"file", d.file.string()}, {"reason", d.problem}});
  }
}

bool held_out(const std::string& name, const std::string& stem, const std::vector<std::string>& list) {
  return std::find(list.begin(), list.end(), name) != list.end() ||
         std::find(list.begin(), list.end(), stem) != list.end();
}

}  // namespace

Result run_stereo(const std::vector<fs::path>& left, const std::vector<fs::path>& right, const CalibrateOptions& o,
                  Progress* progress) {
  std::string why;
  if (!o.validate(&why)) throw Error(ExitCode::usage, "invalid options: " + why);
  const auto pairs = pair_by_name(left, right);
  std::vector<fs::path> files;
  for (const auto& [l, r] : pairs) {
    files.push_back(l);
    files.push_back(r);
  }
  const auto det = detect_all(files, o.board, o.detect, progress);
  const cv::Size size = common_size(det);
  int readable = 0, found = 0;
  for (const auto& d : det) {
    readable += d.image_size.area() > 0;
    found += d.found;
  }
  if (readable == 0) throw_bad_input(left.front().parent_path().string(), "none of the images could be read");
  if (found == 0)
    throw_bad_input(left.front().parent_path().string(),
                    "no " + to_string(o.board.pattern) + " of " + std::to_string(o.board.cols) + "x" +
                        std::to_string(o.board.rows) + " found in any image (check --cols/--rows: inner corners)");
  json skipped = json::array();
  warn_skipped(det, skipped);
  std::vector<std::pair<Detection, Detection>> cal, hold;
  int pairs_without_board = 0;
  for (size_t i = 0; i < pairs.size(); ++i) {
    const Detection &l = det[2 * i], &r = det[2 * i + 1];
    if (l.found != r.found && l.image_size.area() > 0 && r.image_size.area() > 0) {
      spdlog::warn("{}: skipped: board found in only one image of the pair", l.file.string());
      skipped.push_back({{"file", (l.found ? r : l).file.string()}, {"reason", "board found in only one image of the pair"}});
    }
    if (!l.found || !r.found) {
      pairs_without_board++;
      continue;
    }
    (held_out(pair_name(l.file), l.file.stem().string(), o.hold_out) ? hold : cal).emplace_back(l, r);
  }
  const auto views = stereo_views(cal, o.board);
  Result res = calibrate_stereo(views, size, o);
  res.report["images"] = {{"pairs", pairs.size()},
                          {"pairs_used", views.size()},
                          {"pairs_without_board", pairs_without_board},
                          {"held_out", hold.size()},
                          {"skipped", skipped}};
  if (!hold.empty()) {
    const auto hv = stereo_views(hold, o.board);
    json h = evaluate_stereo(res.rig, hv, o.board).to_json();
    json names = json::array();
    for (const auto& v : hv) names.push_back(v.name);
    h["names"] = names;
    res.report["held_out"] = h;
  }
  res.report["options"] = o.to_json();
  return res;
}

Result run_mono(const std::vector<fs::path>& images, const CalibrateOptions& o, Progress* progress) {
  std::string why;
  if (!o.validate(&why)) throw Error(ExitCode::usage, "invalid options: " + why);
  const auto det = detect_all(images, o.board, o.detect, progress);
  const cv::Size size = common_size(det);
  int readable = 0, found = 0;
  for (const auto& d : det) {
    readable += d.image_size.area() > 0;
    found += d.found;
  }
  if (readable == 0) throw_bad_input(images.front().parent_path().string(), "none of the images could be read");
  if (found == 0)
    throw_bad_input(images.front().parent_path().string(),
                    "no " + to_string(o.board.pattern) + " of " + std::to_string(o.board.cols) + "x" +
                        std::to_string(o.board.rows) + " found in any image (check --cols/--rows: inner corners)");
  json skipped = json::array();
  warn_skipped(det, skipped);
  std::vector<Detection> cal;
  for (const auto& d : det)
    if (d.found && !held_out(pair_name(d.file), d.file.stem().string(), o.hold_out)) cal.push_back(d);
  Result res = calibrate_mono(mono_views(cal, o.board), size, o);
  res.report["images"] = {{"images", images.size()}, {"used", cal.size()}, {"skipped", skipped}};
  res.report["options"] = o.to_json();
  return res;
}

// --- Laser planes ------------------------------------------------------------------------------

bool LaserOptions::validate(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  if (!board.validate(why)) return false;
  if (board.pattern != Pattern::chessboard) return fail("laser calibration needs a chessboard pattern");
  if (!(min_redness > 0 && min_redness < 255)) return fail("min_redness must be in (0, 255)");
  if (!(inlier_tol > 0)) return fail("inlier_tol must be positive");
  if (ransac_iterations < 1) return fail("ransac_iterations must be >= 1");
  if (min_poses < 2) return fail("min_poses must be >= 2 (one pose gives a line, not a plane)");
  return true;
}

json LaserOptions::to_json() const {
  return {{"board", board.to_json()},         {"min_redness", min_redness}, {"inlier_tol", inlier_tol},
          {"ransac_iterations", ransac_iterations}, {"seed", seed},          {"min_poses", min_poses}};
}

LaserView laser_view(const cv::Mat& image, const Rig& rig, const LaserOptions& o) {
  LaserView lv;
  if (image.channels() != 3) return lv;
  const Detection d = detect_board(image, o.board, DetectOptions{});
  if (!d.found) return lv;
  lv.board_found = true;
  const auto obj_all = o.board.object_points();
  std::vector<cv::Point3f> obj;
  for (int id : d.ids) obj.push_back(obj_all[size_t(id)]);
  cv::Mat rv, tv;
  cv::solvePnP(obj, d.points, cv::Mat(rig.left.K), rig.left.D, rv, tv);
  cv::Matx33d Rb;
  cv::Rodrigues(rv, Rb);
  const cv::Vec3d n(Rb(0, 2), Rb(1, 2), Rb(2, 2));
  const double dist = n.dot(cv::Vec3d(tv));
  // Only pixels inside the hull of the inner corners are surely on the board.
  std::vector<cv::Point> hull;
  std::vector<cv::Point> ip;
  for (const auto& p : d.points) ip.emplace_back(int(std::lround(p.x)), int(std::lround(p.y)));
  cv::convexHull(ip, hull);
  cv::Mat mask = cv::Mat::zeros(image.size(), CV_8U);
  cv::fillConvexPoly(mask, hull, cv::Scalar(255));
  std::vector<cv::Mat> ch;
  cv::split(image, ch);
  cv::Mat gb, red;
  cv::max(ch[0], ch[1], gb);
  cv::subtract(ch[2], gb, red, cv::noArray(), CV_32F);
  red.setTo(0, mask == 0);
  cv::Mat on = red >= o.min_redness;
  std::vector<cv::Point> lit;
  cv::findNonZero(on, lit);
  if (lit.size() < 10) return lv;
  // Line direction by PCA; sample across it (per column for a flat line, per row for a steep one).
  cv::Mat data(int(lit.size()), 2, CV_64F);
  for (int i = 0; i < data.rows; ++i) {
    data.at<double>(i, 0) = lit[size_t(i)].x;
    data.at<double>(i, 1) = lit[size_t(i)].y;
  }
  cv::PCA pca(data, cv::noArray(), cv::PCA::DATA_AS_ROW);
  const bool flat = std::abs(pca.eigenvectors.at<double>(0, 0)) > std::abs(pca.eigenvectors.at<double>(0, 1));
  const int lines = flat ? red.cols : red.rows, len = flat ? red.rows : red.cols;
  for (int a = 0; a < lines; ++a) {
    auto at = [&](int b) { return flat ? red.at<float>(b, a) : red.at<float>(a, b); };
    int best = -1;
    float bv = float(o.min_redness);
    for (int b = 0; b < len; ++b)
      if (at(b) >= bv) {
        bv = at(b);
        best = b;
      }
    if (best < 0) continue;
    // The whole lit run around the peak, not a fixed window: where the red channel clips (bright
    // line on white squares) the redness R - max(G, B) dips at the line's core, and a window
    // centred on one of the two flank peaks would pull the centre toward it.
    const float thr = 0.5f * float(o.min_redness);
    int lo = best, hi = best;
    while (lo > 0 && best - lo < 20 && at(lo - 1) >= thr) --lo;
    while (hi + 1 < len && hi - best < 20 && at(hi + 1) >= thr) ++hi;
    double sw = 0, sb = 0;
    bool inside = true;
    for (int b = lo - 1; b <= hi + 1; ++b) {
      if (b < 0 || b >= len) continue;
      const uchar m = flat ? mask.at<uchar>(b, a) : mask.at<uchar>(a, b);
      if (!m) inside = false;
      const double w = std::max(0.0f, at(b));
      sw += w;
      sb += w * b;
    }
    if (!inside || sw <= 0) continue;  // the profile must lie wholly on the board
    const double c = sb / sw;
    lv.pixels.push_back(flat ? cv::Point2d(a, c) : cv::Point2d(c, a));
  }
  const auto rays = undistort_to_normalized(rig.left, rig.model, lv.pixels);
  for (const auto& r : rays) {
    const cv::Vec3d ray(r.x, r.y, 1.0);
    const double den = n.dot(ray);
    if (std::abs(den) < 1e-9) continue;
    lv.points.emplace_back(ray * (dist / den));
  }
  return lv;
}

namespace {

cv::Vec4d plane_lsq(const std::vector<cv::Point3d>& pts) {
  const PlanePca f = *fit_plane_pca(pts);  // callers pass 3 points or more
  cv::Vec3d n = f.normal;
  double d = n.dot(f.centroid);
  if (d < 0) {
    n = -n;
    d = -d;
  }
  return {n[0], n[1], n[2], d};
}

double plane_dist(const cv::Vec4d& pl, const cv::Point3d& p) { return pl[0] * p.x + pl[1] * p.y + pl[2] * p.z - pl[3]; }

}  // namespace

PlaneFit fit_plane_robust(const std::vector<cv::Point3d>& pts, double tol, int iterations, uint64_t seed) {
  PlaneFit f;
  f.points = int(pts.size());
  if (pts.size() < 3) return f;
  cv::RNG rng(seed ? seed : 0x5eed);
  const double scale = [&] {
    double s = 0;
    for (const auto& p : pts) s = std::max(s, cv::norm(p - pts[0]));
    return s;
  }();
  cv::Vec4d best{0, 0, 0, 0};
  int best_count = -1;
  for (int it = 0; it < iterations; ++it) {
    const auto &a = pts[size_t(rng.uniform(0, int(pts.size())))], &b = pts[size_t(rng.uniform(0, int(pts.size())))],
               &c = pts[size_t(rng.uniform(0, int(pts.size())))];
    cv::Vec3d n = cv::Vec3d(b - a).cross(cv::Vec3d(c - a));
    const double nn = cv::norm(n);
    if (nn < 1e-6 * scale * scale) continue;  // degenerate (collinear) sample
    n *= 1.0 / nn;
    const cv::Vec4d pl(n[0], n[1], n[2], n.dot(cv::Vec3d(a)));
    int count = 0;
    for (const auto& p : pts) count += std::abs(plane_dist(pl, p)) < tol;
    if (count > best_count) {
      best_count = count;
      best = pl;
    }
  }
  if (best_count < 3) return f;
  cv::Vec4d pl = best;
  std::vector<cv::Point3d> in;
  for (int round = 0; round < 3; ++round) {
    in.clear();
    for (const auto& p : pts)
      if (std::abs(plane_dist(pl, p)) < tol) in.push_back(p);
    if (in.size() < 3) return f;
    pl = plane_lsq(in);
  }
  double ss = 0;
  for (const auto& p : in) ss += std::pow(plane_dist(pl, p), 2);
  f.plane = pl;
  f.inliers = int(in.size());
  f.rms = std::sqrt(ss / double(in.size()));
  return f;
}

LaserResult calibrate_laser(const std::vector<fs::path>& images, const Rig& rig, const LaserOptions& o,
                            Progress* progress) {
  std::string why;
  if (!o.validate(&why)) throw Error(ExitCode::usage, "invalid options: " + why);
  LaserResult res;
  std::vector<cv::Point3d> all;
  json views = json::array();
  int boards = 0, poses = 0;
  for (const auto& file : images) {
    LaserView lv;
    cv::Mat img;
    try {
      img = read_image(file, 1);
    } catch (const Error& e) {
      spdlog::warn("{}: skipped: unreadable", file.string());
    }
    if (!img.empty() && img.size() != rig.image_size)
      throw_bad_input(file.string(), "is " + std::to_string(img.cols) + "x" + std::to_string(img.rows) +
                                         " but the rig says " + std::to_string(rig.image_size.width) + "x" +
                                         std::to_string(rig.image_size.height));
    if (!img.empty()) lv = laser_view(img, rig, o);
    if (progress) progress->tick();
    boards += lv.board_found;
    const bool used = lv.points.size() >= 10;
    poses += used;
    if (used) all.insert(all.end(), lv.points.begin(), lv.points.end());
    else if (lv.board_found) spdlog::warn("{}: no laser line found on the board", file.string());
    views.push_back({{"file", file.string()}, {"board_found", lv.board_found}, {"points", lv.points.size()}});
  }
  if (boards == 0)
    throw_bad_input(images.empty() ? "" : images.front().parent_path().string(),
                    "no chessboard of " + std::to_string(o.board.cols) + "x" + std::to_string(o.board.rows) +
                        " found in any image");
  if (poses < o.min_poses)
    throw_job_failed("the laser line was found on " + std::to_string(poses) + " board poses, at least " +
                     std::to_string(o.min_poses) + " needed (tilt or move the board between images)");
  res.fit = fit_plane_robust(all, o.inlier_tol, o.ransac_iterations, o.seed);
  if (res.fit.inliers < 3) throw_job_failed("no plane fits the laser points (all poses on one line?)");
  const auto& pl = res.fit.plane;
  res.report = {{"format", "binocle.laser_calibration/1"},
                {"plane", {pl[0], pl[1], pl[2], pl[3]}},
                {"points", res.fit.points},
                {"inliers", res.fit.inliers},
                {"rms", res.fit.rms},
                {"poses", poses},
                {"views", views},
                {"options", o.to_json()}};
  return res;
}

}  // namespace binocle::calib
