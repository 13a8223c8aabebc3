#include "binocle/tracking.hpp"

#include <algorithm>
#include <charconv>
#include <cctype>
#include <cmath>
#include <map>
#include <unordered_map>

#include <opencv2/calib3d.hpp>

#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <opencv2/videoio.hpp>
#include <spdlog/spdlog.h>

#include "binocle/error.hpp"
#include "binocle/input_path.hpp"
#include "binocle/inputs.hpp"
#include "binocle/run_context.hpp"
#include "binocle/interrupt.hpp"
#include "binocle/stats.hpp"
#include "binocle/union_find.hpp"
#include "binocle/io.hpp"
#include "binocle/image_size.hpp"

namespace binocle::tracking {
namespace {

double mad(const std::vector<double>& v, double m) { return v.empty() ? 0 : median_abs_deviation(v, m); }

json opt_num(const std::optional<double>& v) { return v ? json(*v) : json(nullptr); }
json opt_vec(const std::optional<cv::Vec3d>& v) {
  return v ? json::array({(*v)[0], (*v)[1], (*v)[2]}) : json(nullptr);
}

cv::Rect2f shrink(const cv::Rect2f& r, double margin) {
  const float dx = float(r.width * margin), dy = float(r.height * margin);
  return {r.x + dx, r.y + dy, r.width - 2 * dx, r.height - 2 * dy};
}

// Position, velocity, speed, heading, range and ttc of a target from its 3D filter.
void fill_3d(TargetState& st, const ConstantVelocityKalman& kf, double collision_range_mm) {
  if (!kf.initialized()) return;
  const auto p = kf.position(), v = kf.velocity();
  const cv::Vec3d P(p[0], p[1], p[2]), V(v[0], v[1], v[2]);
  st.position_mm = P;
  st.velocity_mm_s = V;
  st.speed_mm_s = cv::norm(V);
  st.heading_deg = std::atan2(V[0], V[2]) * 180 / CV_PI;
  const double range = cv::norm(P);
  st.range_mm = range;
  const double closing = range > 0 ? -P.dot(V) / range : 0;
  if (range <= collision_range_mm) {
    st.ttc_s = 0;
  } else if (closing > 0) {
    st.ttc_s = (range - collision_range_mm) / closing;
  }
}

}  // namespace

// ---------------------------------------------------------------------------------------------
bool TrackOptions::validate(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (max_points < 1) return fail("max_points must be >= 1");
  if (window_px < 5 || window_px % 2 == 0) return fail("window_px must be odd and >= 5");
  if (pyramid_levels < 0 || pyramid_levels > 8) return fail("pyramid_levels must be in 0..8");
  if (stereo_pyramid_levels < 0 || stereo_pyramid_levels > 8) return fail("stereo_pyramid_levels must be in 0..8");
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  if (!(epsilon > 0)) return fail("epsilon must be > 0");
  if (!(fb_max_px > 0)) return fail("fb_max_px must be > 0");
  if (!(motion_gate_px > 0)) return fail("motion_gate_px must be > 0");
  if (!(quality_level > 0 && quality_level < 1)) return fail("quality_level must be in (0, 1)");
  if (!(min_distance_px >= 1)) return fail("min_distance_px must be >= 1");
  if (reacquire_every < 0) return fail("reacquire_every must be >= 0");
  if (!(reacquire_below >= 0 && reacquire_below <= 1)) return fail("reacquire_below must be in [0, 1]");
  if (!(roi_margin >= 0 && roi_margin < 0.5)) return fail("roi_margin must be in [0, 0.5)");
  if (!(stereo_fb_max_px > 0)) return fail("stereo_fb_max_px must be > 0");
  if (!(stereo_row_max_px > 0)) return fail("stereo_row_max_px must be > 0");
  if (!(min_disparity_px > 0)) return fail("min_disparity_px must be > 0");
  if (!(depth_gate > 0)) return fail("depth_gate must be > 0");
  if (!(process_accel_mm_s2 > 0)) return fail("process_accel_mm_s2 must be > 0");
  if (!(process_accel_px_s2 > 0)) return fail("process_accel_px_s2 must be > 0");
  if (!(measurement_floor_mm > 0)) return fail("measurement_floor_mm must be > 0");
  if (!(initial_speed_sigma_mm_s > 0)) return fail("initial_speed_sigma_mm_s must be > 0");
  if (!(gap_factor > 1)) return fail("gap_factor must be > 1");
  if (!(fps > 0)) return fail("fps must be > 0");
  if (!(collision_range_mm >= 0)) return fail("collision_range_mm must be >= 0");
  if (!(moving_px > 0)) return fail("moving_px must be > 0");
  if (!(moving_memory >= 0 && moving_memory < 1)) return fail("moving_memory must be in [0, 1)");
  if (!(scene_inlier_px > 0)) return fail("scene_inlier_px must be > 0");
  if (!(cluster_px > 0)) return fail("cluster_px must be > 0");
  if (!(cluster_depth > 0)) return fail("cluster_depth must be > 0");
  if (min_cluster_points < 1) return fail("min_cluster_points must be >= 1");
  if (forget_after < 0) return fail("forget_after must be >= 0");
  return true;
}

json TrackOptions::to_json() const { return json(*this); }

// ---------------------------------------------------------------------------------------------
ConstantVelocityKalman::ConstantVelocityKalman(int dims, double accel_sigma, double initial_speed_sigma)
    : n_(dims), q_(accel_sigma * accel_sigma), v0_(initial_speed_sigma) {}

void ConstantVelocityKalman::init(const std::vector<double>& z, const std::vector<double>& sigma) {
  x_ = cv::Mat::zeros(2 * n_, 1, CV_64F);
  P_ = cv::Mat::zeros(2 * n_, 2 * n_, CV_64F);
  for (int i = 0; i < n_; ++i) {
    x_.at<double>(i) = z[size_t(i)];
    P_.at<double>(i, i) = sigma[size_t(i)] * sigma[size_t(i)];
    P_.at<double>(n_ + i, n_ + i) = v0_ * v0_;
  }
  initialized_ = true;
}

void ConstantVelocityKalman::predict(double dt) {
  if (!initialized_) return;
  cv::Mat F = cv::Mat::eye(2 * n_, 2 * n_, CV_64F), Q = cv::Mat::zeros(2 * n_, 2 * n_, CV_64F);
  for (int i = 0; i < n_; ++i) {
    F.at<double>(i, n_ + i) = dt;
    Q.at<double>(i, i) = q_ * dt * dt * dt / 3;
    Q.at<double>(i, n_ + i) = Q.at<double>(n_ + i, i) = q_ * dt * dt / 2;
    Q.at<double>(n_ + i, n_ + i) = q_ * dt;
  }
  x_ = F * x_;
  P_ = F * P_ * F.t() + Q;
}

void ConstantVelocityKalman::update(const std::vector<double>& z, const std::vector<double>& sigma) {
  if (!initialized_) {
    init(z, sigma);
    return;
  }
  cv::Mat H = cv::Mat::zeros(n_, 2 * n_, CV_64F), R = cv::Mat::zeros(n_, n_, CV_64F), zz(n_, 1, CV_64F);
  for (int i = 0; i < n_; ++i) {
    H.at<double>(i, i) = 1;
    R.at<double>(i, i) = sigma[size_t(i)] * sigma[size_t(i)];
    zz.at<double>(i) = z[size_t(i)];
  }
  const cv::Mat S = H * P_ * H.t() + R;
  const cv::Mat K = P_ * H.t() * S.inv(cv::DECOMP_CHOLESKY);
  x_ = x_ + K * (zz - H * x_);
  const cv::Mat I = cv::Mat::eye(2 * n_, 2 * n_, CV_64F);
  const cv::Mat A = I - K * H;
  P_ = A * P_ * A.t() + K * R * K.t();  // Joseph form: stays symmetric positive definite
}

void ConstantVelocityKalman::reset_velocity() {
  if (!initialized_) return;
  for (int i = 0; i < n_; ++i) {
    x_.at<double>(n_ + i) = 0;
    for (int j = 0; j < 2 * n_; ++j) P_.at<double>(n_ + i, j) = P_.at<double>(j, n_ + i) = 0;
    P_.at<double>(n_ + i, n_ + i) = v0_ * v0_;
  }
}

std::vector<double> ConstantVelocityKalman::position() const {
  std::vector<double> p(size_t(n_), 0.0);
  if (initialized_)
    for (int i = 0; i < n_; ++i) p[size_t(i)] = x_.at<double>(i);
  return p;
}

std::vector<double> ConstantVelocityKalman::velocity() const {
  std::vector<double> v(size_t(n_), 0.0);
  if (initialized_)
    for (int i = 0; i < n_; ++i) v[size_t(i)] = x_.at<double>(n_ + i);
  return v;
}

std::vector<double> ConstantVelocityKalman::velocity_sigma() const {
  std::vector<double> s(size_t(n_), v0_);
  if (initialized_)
    for (int i = 0; i < n_; ++i) s[size_t(i)] = std::sqrt(P_.at<double>(n_ + i, n_ + i));
  return s;
}

// ---------------------------------------------------------------------------------------------
StereoGeometry StereoGeometry::from_rig(const Rig& rig) {
  if (!rig.is_stereo() || !rig.has_rectification())
    throw_bad_input("rig", "stereo tracking needs a stereo rig with rectification (R1, R2, P1, P2, Q)");
  StereoGeometry g;
  cv::Mat P1, P2, R1;
  rig.P1.convertTo(P1, CV_64F);
  rig.P2.convertTo(P2, CV_64F);
  rig.R1.convertTo(R1, CV_64F);
  g.f_px = P1.at<double>(0, 0);
  g.cx = P1.at<double>(0, 2);
  g.cy = P1.at<double>(1, 2);
  g.doffs_px = P1.at<double>(0, 2) - P2.at<double>(0, 2);
  g.baseline_mm = std::abs(P2.at<double>(0, 3) / P2.at<double>(0, 0));
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) g.R1(r, c) = R1.at<double>(r, c);
  return g;
}

cv::Point3d StereoGeometry::point(cv::Point2f xy, double d) const {
  const double Z = f_px * baseline_mm / (d - doffs_px);
  return {(xy.x - cx) * Z / f_px, (xy.y - cy) * Z / f_px, Z};
}

cv::Point3d StereoGeometry::to_left(const cv::Point3d& p) const {
  const cv::Vec3d v = R1.t() * cv::Vec3d(p.x, p.y, p.z);
  return {v[0], v[1], v[2]};
}

// ---------------------------------------------------------------------------------------------
cv::Rect2f parse_roi(const std::string& text) {
  float v[4];
  char extra = 0;
  if (std::sscanf(text.c_str(), "%f,%f,%f,%f%c", &v[0], &v[1], &v[2], &v[3], &extra) != 4)
    throw Error(ExitCode::usage, "--roi " + text + ": expected x,y,w,h in pixels, e.g. --roi 200,120,160,200");
  if (!(v[2] > 0 && v[3] > 0)) throw Error(ExitCode::usage, "--roi " + text + ": width and height must be > 0");
  return {v[0], v[1], v[2], v[3]};
}

TargetTracker::TargetTracker(const TrackOptions& options, std::optional<StereoGeometry> geometry,
                             std::optional<cv::Rect2f> roi)
    : opt_(options), geo_(geometry), roi0_(roi) {
  std::string why;
  if (!opt_.validate(&why)) throw Error(ExitCode::usage, "tracking options: " + why);
  kf3_ = ConstantVelocityKalman(3, opt_.process_accel_mm_s2, opt_.initial_speed_sigma_mm_s);
}

void TargetTracker::acquire(const cv::Mat& grey) {
  const int want = opt_.max_points - int(features_.size());
  if (want <= 0) return;
  const cv::Rect2f inner = scene_ ? roi_ : shrink(roi_, opt_.roi_margin);
  const cv::Rect box = cv::Rect(cv::Point(int(std::ceil(inner.x)), int(std::ceil(inner.y))),
                                cv::Point(int(std::floor(inner.x + inner.width)),
                                          int(std::floor(inner.y + inner.height)))) &
                       cv::Rect(0, 0, grey.cols, grey.rows);
  if (box.width < 3 || box.height < 3) return;
  cv::Mat mask = cv::Mat::zeros(grey.size(), CV_8U);
  mask(box).setTo(255);
  for (const auto& f : features_)
    cv::circle(mask, cv::Point(cvRound(f.xy.x), cvRound(f.xy.y)), int(std::ceil(opt_.min_distance_px)), 0, -1);
  std::vector<cv::Point2f> corners;
  cv::goodFeaturesToTrack(grey, corners, want, opt_.quality_level, opt_.min_distance_px, mask, 3);
  if (!corners.empty()) {
    cv::cornerSubPix(grey, corners, cv::Size(3, 3), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 10, 0.01));
  }
  for (const auto& c : corners) {
    Feature f;
    f.id = next_id_++;
    f.xy = c;
    f.disparity = float(target_disparity_);
    features_.push_back(f);
  }
  since_acquire_ = 0;
}

void TargetTracker::stereo_depth(const FrameInput& frame) {
  for (auto& f : features_) f.point.reset();
  if (features_.empty()) return;
  const double bad = std::numeric_limits<double>::quiet_NaN();
  std::vector<double> disp(features_.size(), bad);
  if (!frame.disparity.empty()) {
    for (size_t i = 0; i < features_.size(); ++i) {
      const int x = cvRound(features_[i].xy.x), y = cvRound(features_[i].xy.y);
      if (x < 0 || y < 0 || x >= frame.disparity.cols || y >= frame.disparity.rows) continue;
      const float d = frame.disparity.at<float>(y, x);
      if (std::isfinite(d) && d >= opt_.min_disparity_px) disp[i] = d;
    }
  } else {
    const cv::Mat right = to_grey(frame.right);
    check_size(right.size(), size_, frame.name, "the left one is", "", "right image");
    const cv::Size win(opt_.window_px, opt_.window_px);
    // A first disparity guess for the target: its central patch slid along the same rows.
    if (target_disparity_ <= 0 && !scene_) {
      const cv::Rect2f c = shrink(roi_, 0.25);
      const cv::Rect tpl = cv::Rect(int(c.x), int(c.y), int(c.width), int(c.height)) & cv::Rect({}, size_);
      const int x0 = std::max(0, tpl.x - size_.width / 2);
      if (tpl.width >= 8 && tpl.height >= 8 && tpl.x + tpl.width - x0 > tpl.width) {
        const cv::Mat strip = right(cv::Rect(x0, tpl.y, tpl.x + tpl.width - x0, tpl.height));
        const cv::Mat left = to_grey(frame.left);
        cv::Mat score;
        cv::matchTemplate(strip, left(tpl), score, cv::TM_CCOEFF_NORMED);
        cv::Point best;
        double best_score = 0;
        cv::minMaxLoc(score, nullptr, &best_score, nullptr, &best);
        if (best_score >= 0.5) {  // else: no reliable guess; the pyramid has to find it
          target_disparity_ = double(tpl.x - (x0 + best.x));
          for (auto& f : features_)
            if (f.disparity <= 0) f.disparity = float(target_disparity_);
        }
      }
    }
    std::vector<cv::Mat> pyr_right;
    cv::buildOpticalFlowPyramid(right, pyr_right, win, opt_.stereo_pyramid_levels);
    std::vector<cv::Point2f> pl(features_.size()), pr(features_.size()), back;
    for (size_t i = 0; i < features_.size(); ++i) {
      pl[i] = features_[i].xy;
      pr[i] = pl[i] - cv::Point2f(std::max(0.f, features_[i].disparity), 0.f);
    }
    std::vector<uchar> st1, st2;
    std::vector<float> err;
    const cv::TermCriteria term(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, opt_.max_iterations, opt_.epsilon);
    cv::calcOpticalFlowPyrLK(pyr_prev_, pyr_right, pl, pr, st1, err, win, opt_.stereo_pyramid_levels, term,
                             cv::OPTFLOW_USE_INITIAL_FLOW);
    back = pl;
    cv::calcOpticalFlowPyrLK(pyr_right, pyr_prev_, pr, back, st2, err, win, opt_.stereo_pyramid_levels, term,
                             cv::OPTFLOW_USE_INITIAL_FLOW);
    for (size_t i = 0; i < features_.size(); ++i) {
      if (!st1[i] || !st2[i]) continue;
      if (cv::norm(back[i] - pl[i]) > opt_.stereo_fb_max_px) continue;
      if (std::abs(pr[i].y - pl[i].y) > opt_.stereo_row_max_px) continue;
      const double d = double(pl[i].x - pr[i].x);
      if (d >= opt_.min_disparity_px) disp[i] = d;
    }
  }
  for (size_t i = 0; i < features_.size(); ++i) {
    if (!std::isfinite(disp[i]) || disp[i] - geo_->doffs_px <= 0) continue;
    features_[i].disparity = float(disp[i]);
    features_[i].point = geo_->point(features_[i].xy, disp[i]);
  }
}

void TargetTracker::measure_3d(TargetState& st) {
  // Depth gate: features far from the target's depth are background or mismatches.
  std::vector<double> z;
  for (const auto& f : features_)
    if (f.point) z.push_back(f.point->z);
  if (z.empty()) return;
  const double zm = median_or(z, 0), zmad = mad(z, zm);
  const double zgate = opt_.depth_gate * zm + 3 * kMadToSigma * zmad;
  std::erase_if(features_, [&](const Feature& f) { return f.point && std::abs(f.point->z - zm) > zgate; });
  std::vector<double> disp;
  for (const auto& f : features_)
    if (f.point) disp.push_back(f.disparity);
  target_disparity_ = median_or(disp, 0);

  if (!reference_) {
    // The reference: the ROI centre at the target's depth.
    const cv::Point2f c(roi_.x + roi_.width / 2, roi_.y + roi_.height / 2);
    reference_ = cv::Point3d((c.x - geo_->cx) * zm / geo_->f_px, (c.y - geo_->cy) * zm / geo_->f_px, zm);
    for (auto& f : features_)
      if (f.point) f.offset = *f.point - *reference_;
  }
  std::vector<double> ex, ey, ez;
  for (const auto& f : features_)
    if (f.point && f.offset) {
      const cv::Point3d e = *f.point - *f.offset;
      ex.push_back(e.x);
      ey.push_back(e.y);
      ez.push_back(e.z);
    }
  if (ex.empty()) {
    // Every anchored feature is gone: re-anchor on the ROI centre (a jump is possible).
    spdlog::debug("{}: target {} re-anchored", "track", st.id);
    reference_.reset();
    measure_3d(st);
    return;
  }
  const double mx = median_or(ex, 0), my = median_or(ey, 0), mz = median_or(ez, 0);
  const double fl = opt_.measurement_floor_mm;
  const double gx = 3 * kMadToSigma * mad(ex, mx) + fl, gy = 3 * kMadToSigma * mad(ey, my) + fl,
               gz = 3 * kMadToSigma * mad(ez, mz) + fl;
  cv::Point3d sum(0, 0, 0), sq(0, 0, 0);
  int n = 0;
  for (size_t i = 0; i < ex.size(); ++i) {
    if (std::abs(ex[i] - mx) > gx || std::abs(ey[i] - my) > gy || std::abs(ez[i] - mz) > gz) continue;
    sum += cv::Point3d(ex[i], ey[i], ez[i]);
    sq += cv::Point3d(ex[i] * ex[i], ey[i] * ey[i], ez[i] * ez[i]);
    ++n;
  }
  const cv::Point3d ref = sum / n;
  reference_ = ref;
  for (auto& f : features_)
    if (f.point && !f.offset) f.offset = *f.point - ref;
  st.points_3d = n;
  // Standard error of the mean per axis (rectified frame, rotated as a diagonal: R1 is near identity).
  auto sem = [&](double s, double s2) {
    const double var = std::max(0.0, s2 / n - (s / n) * (s / n));
    return std::max(fl, std::sqrt(var / n));
  };
  const std::vector<double> sigma{sem(sum.x, sq.x), sem(sum.y, sq.y), sem(sum.z, sq.z)};
  const cv::Point3d left = geo_->to_left(ref);
  st.measured_mm = cv::Vec3d(left.x, left.y, left.z);
  kf3_.update({left.x, left.y, left.z}, sigma);
}

FrameResult TargetTracker::process(const FrameInput& frame) {
  if (frame.left.empty()) throw_bad_input(frame.name, "empty image");
  const cv::Mat grey = to_grey(frame.left);
  if (grey.depth() != CV_8U) throw_bad_input(frame.name, "expected an 8-bit image");
  FrameResult r;
  r.name = frame.name;
  r.index = index_;
  if (index_ == 0) {
    size_ = grey.size();
    const cv::Rect2f image(0, 0, float(size_.width), float(size_.height));
    if (roi0_) {
      const cv::Rect2f& q = *roi0_;
      if (q.x < 0 || q.y < 0 || q.x + q.width > image.width || q.y + q.height > image.height || q.width < 8 ||
          q.height < 8)
        throw Error(ExitCode::usage, frame.name + ": --roi " + std::to_string(int(q.x)) + "," +
                                         std::to_string(int(q.y)) + "," + std::to_string(int(q.width)) + "," +
                                         std::to_string(int(q.height)) + " is not inside the " +
                                         std::to_string(size_.width) + "x" + std::to_string(size_.height) +
                                         " image (or smaller than 8x8 px)");
      roi_ = q;
    } else {
      scene_ = true;
      roi_ = image;
    }
    kf2_ = ConstantVelocityKalman(2, opt_.process_accel_px_s2, opt_.initial_speed_sigma_mm_s);
    kfs_ = ConstantVelocityKalman(1, 0.1 /* 1/s^2 */, 1.0 /* 1/s */);
  } else {
    check_size(grey.size(), size_, frame.name, "earlier frames are", "frames of one sequence must not change size");
  }
  if (geo_ && frame.right.empty() && frame.disparity.empty())
    throw_bad_input(frame.name, "stereo tracking needs a right image or a disparity map");

  // Time and gaps.
  const double t = frame.t_s >= 0 ? frame.t_s : index_ / opt_.fps;
  r.t_s = t;
  double dt = 0;
  if (index_ > 0) {
    dt = t - t_prev_;
    if (!(dt > 0))
      throw_bad_input(frame.name, "time stamp " + std::to_string(t) + " s does not follow the previous one (" +
                                      std::to_string(t_prev_) + " s)");
    if (dt_nominal_ <= 0) dt_nominal_ = frame.t_s >= 0 ? dt : 1 / opt_.fps;
    r.gap = frame.gap || dt > opt_.gap_factor * dt_nominal_;
    if (!r.gap) dt_nominal_ = std::min(dt_nominal_, dt);
  }
  t_prev_ = t;

  const cv::Size win(opt_.window_px, opt_.window_px);
  std::vector<cv::Mat> pyr;
  cv::buildOpticalFlowPyramid(grey, pyr, win, std::max(opt_.pyramid_levels, geo_ ? opt_.stereo_pyramid_levels : 0));

  TargetState st;
  // --- temporal KLT with the forward-backward check ---
  if (index_ > 0 && !features_.empty()) {
    std::vector<cv::Point2f> p0(features_.size()), p1, back;
    for (size_t i = 0; i < features_.size(); ++i) p0[i] = features_[i].xy;
    std::vector<uchar> s1, s2;
    std::vector<float> err;
    const cv::TermCriteria term(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, opt_.max_iterations, opt_.epsilon);
    cv::calcOpticalFlowPyrLK(pyr_prev_, pyr, p0, p1, s1, err, win, opt_.pyramid_levels, term);
    back = p0;
    cv::calcOpticalFlowPyrLK(pyr, pyr_prev_, p1, back, s2, err, win, opt_.pyramid_levels, term,
                             cv::OPTFLOW_USE_INITIAL_FLOW);
    std::vector<size_t> keep;
    for (size_t i = 0; i < p0.size(); ++i) {
      if (!s1[i] || !s2[i] || cv::norm(back[i] - p0[i]) > opt_.fb_max_px) continue;
      if (p1[i].x < 0 || p1[i].y < 0 || p1[i].x > size_.width - 1 || p1[i].y > size_.height - 1) continue;
      keep.push_back(i);
    }
    if (!scene_ && keep.size() >= 2) {
      // Similarity motion of the target (scale about the ROI centre + translation), robustly.
      const cv::Point2f c(roi_.x + roi_.width / 2, roi_.y + roi_.height / 2);
      std::vector<double> ratios;
      const size_t n = keep.size();
      for (size_t a = 0; a < n; ++a)
        for (size_t m : {size_t(1), n / 3, n / 2}) {
          const size_t b = (a + m) % n;
          if (m == 0 || b == a) continue;
          const double d0 = cv::norm(p0[keep[a]] - p0[keep[b]]);
          if (d0 > 5) ratios.push_back(cv::norm(p1[keep[a]] - p1[keep[b]]) / d0);
        }
      const double s = ratios.empty() ? 1.0 : median(ratios);
      std::vector<double> tx(n), ty(n);
      for (size_t k = 0; k < n; ++k) {
        const cv::Point2f q = p1[keep[k]] - c - float(s) * (p0[keep[k]] - c);
        tx[k] = q.x;
        ty[k] = q.y;
      }
      const double mtx = median_or(tx, 0), mty = median_or(ty, 0);
      std::vector<double> res(n);
      for (size_t k = 0; k < n; ++k) res[k] = std::hypot(tx[k] - mtx, ty[k] - mty);
      const double gate = std::max(opt_.motion_gate_px, 3 * kMadToSigma * median_or(res, 0));
      std::vector<size_t> inl;
      for (size_t k = 0; k < n; ++k)
        if (res[k] <= gate) inl.push_back(keep[k]);
      keep.swap(inl);
      scale_ *= s;
      const cv::Point2f c1(c.x + float(mtx), c.y + float(mty));
      roi_ = cv::Rect2f(c1.x - float(roi_.width * s) / 2, c1.y - float(roi_.height * s) / 2, float(roi_.width * s),
                        float(roi_.height * s));
    }
    std::vector<Feature> next;
    next.reserve(keep.size());
    for (size_t i : keep) {
      Feature f = features_[i];
      f.xy = p1[i];
      ++f.age;
      next.push_back(f);
    }
    features_.swap(next);
    // Features that the ROI left behind are not on the target any more.
    if (!scene_) {
      const cv::Rect2f grow(roi_.x - roi_.width * 0.1f, roi_.y - roi_.height * 0.1f, roi_.width * 1.2f,
                            roi_.height * 1.2f);
      std::erase_if(features_, [&](const Feature& f) { return !grow.contains(f.xy); });
    }
  }
  ++since_acquire_;
  const bool periodic = opt_.reacquire_every > 0 && since_acquire_ >= opt_.reacquire_every;
  if (index_ == 0 || periodic || double(features_.size()) < opt_.reacquire_below * opt_.max_points) acquire(grey);
  pyr_prev_ = pyr;

  // --- fusion ---
  const double dt_pred = index_ > 0 ? dt : 0;
  if (index_ > 0) {
    kf3_.predict(dt_pred);
    kf2_.predict(dt_pred);
    kfs_.predict(dt_pred);
    if (r.gap) {
      spdlog::warn("{}: gap of {:.3f} s before this frame (nominal {:.3f} s): velocity reset", frame.name, dt,
                   dt_nominal_);
      kf3_.reset_velocity();
      kf2_.reset_velocity();
      kfs_.reset_velocity();
    }
  }
  st.lost = features_.empty();
  st.points = int(features_.size());
  if (geo_) {
    stereo_depth(frame);
    if (!scene_) measure_3d(st);
    st.points = int(features_.size());
  }
  if (!scene_ && !st.lost) {
    const cv::Point2f c(roi_.x + roi_.width / 2, roi_.y + roi_.height / 2);
    kf2_.update({c.x, c.y}, {0.1, 0.1});
    kfs_.update({std::log(scale_)}, {1e-3});
  }
  st.roi = roi_;
  st.scale = scale_;
  st.scene = scene_;
  if (kf2_.initialized()) {
    const auto p = kf2_.position(), v = kf2_.velocity();
    st.position_px = {p[0], p[1]};
    st.velocity_px_s = {v[0], v[1]};
    const double rate = kfs_.velocity()[0];  // d ln(scale) / dt, 1/s
    if (rate > 1e-6) st.ttc_scale_s = 1 / rate;
  } else {
    st.position_px = {roi_.x + roi_.width / 2, roi_.y + roi_.height / 2};
  }
  fill_3d(st, kf3_, opt_.collision_range_mm);
  r.targets.push_back(st);
  ++index_;
  return r;
}

// ---------------------------------------------------------------------------------------------
MovingObjectTracker::MovingObjectTracker(const TrackOptions& options, std::optional<StereoGeometry> geometry)
    : opt_(options), geo_(geometry), scene_(options, geometry, std::nullopt) {}

FrameResult MovingObjectTracker::process(const FrameInput& frame) {
  std::unordered_map<int, cv::Point2f> before;
  for (const auto& f : scene_.features()) before[f.id] = f.xy;
  FrameResult r = scene_.process(frame);
  r.targets.clear();
  const double dt = first_ ? 0 : r.t_s - t_prev_;
  t_prev_ = r.t_s;
  first_ = false;
  const auto& feats = scene_.features();

  // Motion against the scene: residual to the homography of all tracks (static camera: ~identity).
  std::vector<cv::Point2f> p, q;
  std::vector<int> ids;
  for (const auto& f : feats)
    if (auto it = before.find(f.id); it != before.end()) {
      p.push_back(it->second);
      q.push_back(f.xy);
      ids.push_back(f.id);
    }
  // (A similarity, RANSAC: findHomography's refinement was seen to bend towards a moving patch; the
  // inlier threshold is below a target's per-frame motion so its features cannot join the model.)
  cv::Matx23d A(1, 0, 0, 0, 1, 0);
  if (p.size() >= 8) {
    const cv::Mat a = cv::estimateAffinePartial2D(p, q, cv::noArray(), cv::RANSAC, opt_.scene_inlier_px, 2000, 0.99, 10);
    if (!a.empty()) A = cv::Matx23d(a);
  }
  std::unordered_map<int, cv::Point2f> residual, step;
  const float memory = float(opt_.moving_memory);
  for (size_t i = 0; i < p.size(); ++i) {
    const cv::Point2f pred(float(A(0, 0) * p[i].x + A(0, 1) * p[i].y + A(0, 2)),
                           float(A(1, 0) * p[i].x + A(1, 1) * p[i].y + A(1, 2)));
    residual[ids[i]] = memory * residual_[ids[i]] + (q[i] - pred);
    step[ids[i]] = q[i] - pred;
  }
  residual_.swap(residual);  // features that were lost are forgotten

  // Moving features, clustered by image distance (and depth) with union-find.
  std::vector<const Feature*> moving;
  for (const auto& f : feats)
    if (auto it = residual_.find(f.id); it != residual_.end() && cv::norm(it->second) >= opt_.moving_px) {
      // ... and still moving now: this frame's step is at least half the average one (a feature
      // that stopped, e.g. background dragged by an edge, leaves at once).
      const double average = cv::norm(it->second) * (1 - opt_.moving_memory);
      if (cv::norm(step[f.id]) >= 0.5 * average) moving.push_back(&f);
    }
  std::vector<int> parent;
  UnionFind uf(parent, moving.size());
  const double link2 = opt_.cluster_px * opt_.cluster_px;
  for (size_t i = 0; i < moving.size(); ++i)
    for (size_t j = i + 1; j < moving.size(); ++j) {
      const cv::Point2f d = moving[i]->xy - moving[j]->xy;
      if (double(d.dot(d)) > link2) continue;
      if (moving[i]->point && moving[j]->point &&
          std::abs(moving[i]->point->z - moving[j]->point->z) >
              opt_.cluster_depth * std::min(moving[i]->point->z, moving[j]->point->z))
        continue;
      uf.unite(int(i), int(j));
    }
  std::map<int, std::vector<const Feature*>> clusters;
  for (size_t i = 0; i < moving.size(); ++i) clusters[uf.find(int(i))].push_back(moving[i]);
  std::vector<std::vector<const Feature*>> found;
  for (auto& [root, members] : clusters)
    if (int(members.size()) >= opt_.min_cluster_points) found.push_back(std::move(members));
  std::sort(found.begin(), found.end(), [](const auto& a, const auto& b) { return a.size() > b.size(); });

  // Association: the target sharing the most features; otherwise a new target.
  for (auto& t : targets_) {
    t.kf2.predict(dt);
    t.kf3.predict(dt);
    if (r.gap) {
      t.kf2.reset_velocity();
      t.kf3.reset_velocity();
    }
  }
  std::vector<bool> used(targets_.size(), false);
  for (const auto& members : found) {
    std::vector<int> mine;
    for (const Feature* f : members) mine.push_back(f->id);
    std::sort(mine.begin(), mine.end());
    int best = -1;
    size_t best_shared = 0;
    for (size_t k = 0; k < targets_.size(); ++k) {
      if (used[k]) continue;
      size_t shared = 0;
      for (int id : targets_[k].ids) shared += std::binary_search(mine.begin(), mine.end(), id);
      if (shared > best_shared) {
        best_shared = shared;
        best = int(k);
      }
    }
    std::vector<cv::Point2f> xy;
    for (const Feature* f : members) xy.push_back(f->xy);
    const cv::Rect2f box = cv::Rect2f(cv::boundingRect(xy));
    if (best < 0) {
      Target t;
      t.id = next_target_++;
      t.size0 = std::sqrt(std::max(1.0f, box.area()));
      t.kf2 = ConstantVelocityKalman(2, opt_.process_accel_px_s2, opt_.initial_speed_sigma_mm_s);
      t.kf3 = ConstantVelocityKalman(3, opt_.process_accel_mm_s2, opt_.initial_speed_sigma_mm_s);
      targets_.push_back(std::move(t));
      used.push_back(false);
      best = int(targets_.size()) - 1;
    }
    used[size_t(best)] = true;
    Target& t = targets_[size_t(best)];
    t.ids = mine;
    t.missed = 0;
    // Anchored 2D and 3D positions: median of (feature - offset); new members get their offset.
    std::vector<double> xs, ys, X, Y, Z;
    for (const Feature* f : members)
      if (auto it = t.offset_px.find(f->id); it != t.offset_px.end()) {
        xs.push_back(f->xy.x - it->second.x);
        ys.push_back(f->xy.y - it->second.y);
      }
    cv::Point2d ref2;
    if (xs.empty()) {
      for (const Feature* f : members) {
        xs.push_back(f->xy.x);
        ys.push_back(f->xy.y);
      }
    }
    ref2 = {median_or(xs, 0), median_or(ys, 0)};
    const double n = double(xs.size());
    const double sx = std::max(0.1, kMadToSigma * mad(xs, ref2.x) / std::sqrt(n));
    const double sy = std::max(0.1, kMadToSigma * mad(ys, ref2.y) / std::sqrt(n));
    std::unordered_map<int, cv::Point2d> off2;
    for (const Feature* f : members) {
      auto it = t.offset_px.find(f->id);
      off2[f->id] = it != t.offset_px.end() ? it->second : cv::Point2d(f->xy.x, f->xy.y) - ref2;
    }
    t.offset_px.swap(off2);
    t.kf2.update({ref2.x, ref2.y}, {sx, sy});
    if (geo_) {
      std::vector<std::pair<const Feature*, cv::Vec3d>> pts;
      for (const Feature* f : members)
        if (f->point) {
          const cv::Point3d l = geo_->to_left(*f->point);
          pts.emplace_back(f, cv::Vec3d(l.x, l.y, l.z));
        }
      for (const auto& [f, P] : pts)
        if (auto it = t.offset_mm.find(f->id); it != t.offset_mm.end()) {
          X.push_back(P[0] - it->second[0]);
          Y.push_back(P[1] - it->second[1]);
          Z.push_back(P[2] - it->second[2]);
        }
      if (Z.empty())
        for (const auto& [f, P] : pts) {
          X.push_back(P[0]);
          Y.push_back(P[1]);
          Z.push_back(P[2]);
        }
      if (!Z.empty()) {
        const cv::Vec3d ref3(median_or(X, 0), median_or(Y, 0), median_or(Z, 0));
        std::unordered_map<int, cv::Vec3d> off3;
        for (const auto& [f, P] : pts) {
          auto it = t.offset_mm.find(f->id);
          off3[f->id] = it != t.offset_mm.end() ? it->second : P - ref3;
        }
        t.offset_mm.swap(off3);
      }
    }
    TargetState st;
    st.id = t.id;
    st.roi = box;
    st.points = int(members.size());
    st.feature_ids = mine;
    st.scale = std::sqrt(std::max(1.0f, box.area())) / t.size0;
    if (!Z.empty()) {
      const double m = double(Z.size()), fl = opt_.measurement_floor_mm;
      const cv::Vec3d med(median_or(X, 0), median_or(Y, 0), median_or(Z, 0));
      st.points_3d = int(Z.size());
      st.measured_mm = med;
      t.kf3.update({med[0], med[1], med[2]},
                   {std::max(fl, kMadToSigma * mad(X, med[0]) / std::sqrt(m)),
                    std::max(fl, kMadToSigma * mad(Y, med[1]) / std::sqrt(m)),
                    std::max(fl, kMadToSigma * mad(Z, med[2]) / std::sqrt(m))});
    }
    const auto pp = t.kf2.position(), vv = t.kf2.velocity();
    st.position_px = {pp[0], pp[1]};
    st.velocity_px_s = {vv[0], vv[1]};
    fill_3d(st, t.kf3, opt_.collision_range_mm);
    r.targets.push_back(st);
  }
  for (size_t k = 0; k < targets_.size(); ++k)
    if (!used[k]) ++targets_[k].missed;
  std::erase_if(targets_, [&](const Target& t) { return t.missed > opt_.forget_after; });
  std::sort(r.targets.begin(), r.targets.end(), [](const auto& a, const auto& b) { return a.id < b.id; });
  return r;
}

// ---------------------------------------------------------------------------------------------
json TargetState::to_json(bool with_points, const std::vector<Feature>& features) const {
  json j{{"id", id},
         {"roi_px", {roi.x, roi.y, roi.width, roi.height}},
         {"points", points},
         {"points_3d", points_3d},
         {"position_mm", opt_vec(position_mm)},
         {"velocity_mm_s", opt_vec(velocity_mm_s)},
         {"measured_mm", opt_vec(measured_mm)},
         {"speed_mm_s", opt_num(speed_mm_s)},
         {"heading_deg", opt_num(heading_deg)},
         {"range_mm", opt_num(range_mm)},
         {"ttc_s", opt_num(ttc_s)},
         {"position_px", {position_px.x, position_px.y}},
         {"velocity_px_s", {velocity_px_s.x, velocity_px_s.y}},
         {"scale", scale},
         {"ttc_scale_s", opt_num(ttc_scale_s)},
         {"lost", lost},
         {"scene", scene}};
  if (with_points) {
    json pts = json::array();
    std::vector<int> mine = feature_ids;
    std::sort(mine.begin(), mine.end());
    for (const auto& f : features)
      if (mine.empty() || std::binary_search(mine.begin(), mine.end(), f.id))
        pts.push_back({f.id, f.xy.x, f.xy.y, f.point ? json(f.point->z) : json(nullptr)});
    j["tracks"] = pts;
  }
  return j;
}

json frame_record(const FrameResult& r, const std::vector<Feature>& features, bool with_points, const json& meta) {
  json targets = json::array();
  for (const auto& t : r.targets) targets.push_back(t.to_json(with_points, features));
  json j{{"format", "binocle.tracks/1"}, {"frame", r.name}, {"index", r.index}, {"t", r.t_s},
         {"gap", r.gap},                 {"targets", targets}};
  if (!meta.is_null()) j["meta"] = meta;
  return j;
}

cv::Mat draw_overlay(const cv::Mat& image, const FrameResult& r, const std::vector<Feature>& features,
                     const std::vector<Feature>& previous) {
  cv::Mat out;
  if (image.channels() == 1)
    cv::cvtColor(image, out, cv::COLOR_GRAY2BGR);
  else
    out = image.clone();
  std::unordered_map<int, cv::Point2f> prev;
  for (const auto& f : previous) prev[f.id] = f.xy;
  for (const auto& f : features) {
    const cv::Scalar colour = f.point ? cv::Scalar(0, 220, 0) : cv::Scalar(0, 220, 220);
    if (auto it = prev.find(f.id); it != prev.end()) cv::line(out, it->second, f.xy, cv::Scalar(255, 128, 0), 1);
    cv::circle(out, f.xy, 2, colour, -1, cv::LINE_AA);
  }
  for (const auto& t : r.targets) {
    cv::rectangle(out, t.roi, cv::Scalar(0, 0, 255), 2);
    std::string label = cv::format("#%d %d pts", int(t.id), int(t.points));
    if (t.position_mm) label += cv::format(" Z %.0f mm", (*t.position_mm)[2]);
    if (t.speed_mm_s) label += cv::format(" %.0f mm/s", *t.speed_mm_s);
    if (t.ttc_s) label += cv::format(" ttc %.1f s", *t.ttc_s);
    cv::putText(out, label, cv::Point(int(t.roi.x), std::max(12, int(t.roi.y) - 4)), cv::FONT_HERSHEY_SIMPLEX, 0.45,
                cv::Scalar(0, 0, 255), 1, cv::LINE_AA);
  }
  return out;
}

Rig load_stereo_rig(const fs::path& path) {
  Rig rig = load_rig(path);
  if (!rig.is_stereo()) throw_bad_input(path.string(), "is a mono rig; stereo tracking needs K2, D2, R, T");
  if (!rig.has_rectification()) rig.compute_rectification(0.0);
  return rig;
}

void Rectifier::operator()(const Rig& rig, const cv::Mat& l, const cv::Mat& r, const std::string& name, cv::Mat& lr,
                           cv::Mat& rr) {
  check_size(l.size(), rig.image_size, name, "the rig says");
  if (!maps_) maps_ = make_rectify_maps(rig);
  rectify_pair(*maps_, l, r, lr, rr);
}

namespace {

// The frame number of a name made of digits only ("000042" -> 42); none for other names and for
// numbers too long for a long long (they number no sequence a camera writes).
std::optional<long long> frame_number(const std::string& s) {
  if (s.empty() || !std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c); })) return std::nullopt;
  long long n = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), n);
  if (ec != std::errc() || end != s.data() + s.size()) return std::nullopt;
  return n;
}

std::unique_ptr<Tracker> make_tracker(const RunOptions& o, std::optional<StereoGeometry> g) {
  if (o.auto_targets) return std::make_unique<MovingObjectTracker>(o.track, g);
  return std::make_unique<TargetTracker>(o.track, g, o.roi);
}

cv::Mat dataset_disparity(const std::string& dir, const std::string& name) {
  if (dir.empty()) return {};
  for (const char* ext : {".pfm", ".png"}) {
    const fs::path p = fs::path(dir) / (name + ext);
    if (input_path_kind(p) != PathKind::missing) return read_disparity(p);
  }
  throw_bad_input(dir, "has no disparity map " + name + ".pfm or .png");
}

}  // namespace

void track_frames(Inputs& frames, const RunOptions& o, const FrameSink& sink) {
  const bool dataset = frames.kind() == Inputs::Kind::dataset;
  std::unique_ptr<Tracker> tracker;
  std::optional<Rig> rig;
  std::string rig_loaded;
  if (dataset && frames.dataset()->stereo) {
    const Dataset& ds = *frames.dataset();
    const std::string rp = rig_for(frames.options().rig, ds.rig_path.value_or(fs::path()).string());
    if (rp.empty()) throw_bad_input(ds.root.string(), "stereo dataset without rig.yaml: give --rig");
    rig = load_stereo_rig(rp);
    rig_loaded = rp;
  }
  if (dataset) tracker = make_tracker(o, rig ? std::optional(StereoGeometry::from_rig(*rig)) : std::nullopt);
  Rectifier rectify;
  Progress progress("track", frames.size());
  long long last_number = -1;
  cv::Size first_size;
  while (auto f = frames.next()) {
    if (interrupted()) break;
    FrameInput in;
    in.name = f->name;
    if (f->record.contains("t") && f->record["t"].is_number()) in.t_s = f->record["t"].get<double>();
    const cv::Mat left = read_image(f->left, 1);
    const PipelineRecord pr{f->record};
    if (dataset) {
      if (const auto number = frame_number(f->name)) {
        const long long n = *number;
        if (last_number >= 0 && n > last_number + 1) {
          in.gap = true;
          spdlog::warn("{}: {} frame(s) missing before this one", f->name, n - last_number - 1);
        }
        last_number = n;
        if (in.t_s < 0) in.t_s = double(n) / o.track.fps;
      }
      if (first_size.empty()) first_size = left.size();
      check_size(left.size(), first_size, f->left.string(), "earlier frames are",
                 "frames of one sequence must not change size");
    }
    const bool have_right = !f->right.empty();
    const bool stereo = dataset ? bool(rig) : !f->rig.empty() && (have_right || !pr.str("disparity").empty());
    if (stereo) {
      if (!dataset && f->rig.string() != rig_loaded) {
        rig = load_stereo_rig(f->rig);
        rig_loaded = f->rig.string();
        rectify.reset();
      }
      if (!tracker) tracker = make_tracker(o, StereoGeometry::from_rig(*rig));
      rectify(*rig, left, have_right ? read_image(f->right, 1) : left, dataset ? f->left.string() : in.name, in.left,
              in.right);
      if (!have_right) in.right.release();
      if (dataset) in.disparity = dataset_disparity(o.disparity_dir, f->name);
      else if (!pr.str("disparity").empty()) in.disparity = read_disparity(pr.str("disparity"));
    } else {
      if (!tracker) tracker = make_tracker(o, std::nullopt);
      in.left = left;
    }
    const FrameResult r = tracker->process(in);
    sink(*tracker, in, r, dataset ? json::object() : f->record);
    if (dataset) progress.tick();
  }
  if (!tracker) throw_bad_input("stdin", "no records");
}

void track_video(const std::string& path, RunOptions o, bool fps_given, const FrameSink& sink) {
  if (!fs::is_regular_file(path)) throw_bad_input(path, "no such video file");
  cv::VideoCapture cap(path);
  if (!cap.isOpened()) throw_bad_input(path, "cannot open the video");
  double fps = cap.get(cv::CAP_PROP_FPS);
  if (fps_given || !(fps > 0)) fps = o.track.fps;
  o.track.fps = fps;
  const std::unique_ptr<Tracker> tracker = make_tracker(o, std::nullopt);
  const int count = int(cap.get(cv::CAP_PROP_FRAME_COUNT));
  Progress progress("track", size_t(std::max(count, 0)));
  cv::Mat frame;
  int i = 0;
  for (; !interrupted() && cap.read(frame); ++i) {
    FrameInput in;
    in.name = cv::format("%06d", i);
    in.t_s = i / fps;
    in.left = frame;
    const FrameResult r = tracker->process(in);
    sink(*tracker, in, r, json::object());
    progress.tick();
  }
  if (i == 0) throw_bad_input(path, "no frames could be read");
}

}  // namespace binocle::tracking
