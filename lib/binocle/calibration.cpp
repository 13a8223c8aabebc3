// Mono and stereo calibration from detected boards: fits with outlier rejection, the trust report,
// stereo evaluation; the runs over image lists. Detection: calibration_detect; laser planes:
// calibration_laser.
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
#include "binocle/image_size.hpp"

namespace binocle::calib {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = 180.0 / kPi;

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
    } else {
      check_size(d.image_size, size, d.file.string(), first.filename().string() + " is",
                 "all calibration images must have one size");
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

}  // namespace binocle::calib
