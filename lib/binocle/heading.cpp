#include "binocle/heading.hpp"

#include <cmath>
#include <random>

#include <Eigen/Eigenvalues>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/ximgproc/fast_line_detector.hpp>

#include "binocle/error.hpp"
#include "binocle/io.hpp"
#include "binocle/image_size.hpp"

namespace binocle {
namespace {

constexpr double kDeg = M_PI / 180.0;

struct Line {
  Eigen::Vector3d l;  // a x + b y + c = 0 in normalized coordinates, (a, b) unit
  Eigen::Vector2d mid, dir;
  double weight;  // length, px
};

}  // namespace

bool HeadingOptions::validate(std::string* why) const {
  auto fail = [&](const char* w) {
    if (why) *why = w;
    return false;
  };
  if (!(min_segment_px > 0)) return fail("min_segment_px must be > 0");
  if (!(inlier_angle_deg > 0 && inlier_angle_deg < 20)) return fail("inlier_angle_deg must be in (0, 20)");
  if (ransac_iterations < 1) return fail("ransac_iterations must be >= 1");
  if (!(min_confidence >= 0 && min_confidence <= 1)) return fail("min_confidence must be in [0, 1]");
  return true;
}

json HeadingResult::to_json() const {
  json segs = json::array();
  for (const auto& s : inliers) segs.push_back({s.a.x, s.a.y, s.b.x, s.b.y});
  json j{{"found", found}, {"heading_deg", heading_deg}, {"confidence", confidence},
         {"candidate_segments", segments}, {"segments", segs}};
  j["vanishing_point"] = found ? json{vanishing_point.x, vanishing_point.y} : json(nullptr);
  return j;
}

HeadingEstimator::HeadingEstimator(const Camera& camera, DistortionModel model, cv::Size size,
                                   HeadingOptions options, double pitch_deg)
    : camera_(camera), size_(size), options_(options), pitch_rad_(pitch_deg * kDeg) {
  std::string why;
  if (!options_.validate(&why)) throw_bad_input("", "heading options: " + why);
  if (size.width < kMinHeadingImageSide || size.height < kMinHeadingImageSide)
    throw_bad_input("", "image is " + std::to_string(size.width) + "x" + std::to_string(size.height) +
                            ", too small for a heading (at least " + std::to_string(kMinHeadingImageSide) + " px a side)");
  distorted_ = cv::countNonZero(camera.D != 0) > 0;
  if (distorted_) {
    if (model == DistortionModel::fisheye)
      cv::fisheye::initUndistortRectifyMap(cv::Mat(camera.K), camera.D, cv::Mat(), cv::Mat(camera.K), size, CV_16SC2,
                                           map1_, map2_);
    else
      cv::initUndistortRectifyMap(cv::Mat(camera.K), camera.D, cv::Mat(), cv::Mat(camera.K), size, CV_16SC2, map1_,
                                  map2_);
  }
}

cv::Mat HeadingEstimator::undistort(const cv::Mat& image) const {
  if (!distorted_) return image;
  cv::Mat out;
  cv::remap(image, out, map1_, map2_, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  return out;
}

std::vector<Segment> HeadingEstimator::detect_segments(const cv::Mat& gray) const {
  auto fld = cv::ximgproc::createFastLineDetector(int(options_.min_segment_px), 1.414f, 50, 50, 3, true);
  std::vector<cv::Vec4f> lines;
  fld->detect(gray, lines);
  std::vector<Segment> out;
  out.reserve(lines.size());
  for (const auto& l : lines) out.push_back({{l[0], l[1]}, {l[2], l[3]}});
  return out;
}

HeadingResult HeadingEstimator::estimate(const cv::Mat& image) const {
  check_size(image.size(), size_, "", "the camera is", "", "image");
  return estimate_from_segments(detect_segments(undistort(to_grey(image))));
}

HeadingResult HeadingEstimator::estimate_from_segments(const std::vector<Segment>& segments) const {
  HeadingResult result;
  const double fx = camera_.fx(), fy = camera_.fy(), cx = camera_.cx(), cy = camera_.cy();
  auto norm = [&](const cv::Point2d& p) { return Eigen::Vector3d((p.x - cx) / fx, (p.y - cy) / fy, 1.0); };
  std::vector<Line> lines;
  std::vector<const Segment*> source;
  double total_weight = 0;
  for (const auto& s : segments) {
    const cv::Point2d d = s.b - s.a;
    const double len = std::hypot(d.x, d.y);
    if (len < options_.min_segment_px) continue;
    const double angle = std::abs(std::atan2(d.y, d.x)) / kDeg;  // 0..180
    const double from_horizontal = std::min(angle, 180 - angle);
    if (from_horizontal < options_.reject_horizontal_deg || from_horizontal > 90 - options_.reject_vertical_deg)
      continue;
    const Eigen::Vector3d pa = norm(s.a), pb = norm(s.b);
    Eigen::Vector3d l = pa.cross(pb);
    const double n = l.head<2>().norm();
    if (n <= 0) continue;
    l /= n;
    const Eigen::Vector2d mid = (pa.head<2>() + pb.head<2>()) / 2, dir = (pb.head<2>() - pa.head<2>()).normalized();
    lines.push_back({l, mid, dir, len});
    source.push_back(&s);
    total_weight += len;
  }
  result.segments = int(lines.size());
  if (lines.size() < 4) return result;

  const double cos_tol = std::cos(options_.inlier_angle_deg * kDeg);
  // Support of a homogeneous point v for a line: the angle between the segment and the ray from
  // its midpoint to v (points at infinity handled by the homogeneous form).
  auto supports = [&](const Line& ln, const Eigen::Vector3d& v) {
    Eigen::Vector2d to = v.head<2>() - v.z() * ln.mid;
    const double n = to.norm();
    if (n <= 1e-12) return true;
    return std::abs(to.dot(ln.dir)) / n >= cos_tol;
  };
  std::mt19937_64 rng(options_.seed);
  std::uniform_int_distribution<size_t> pick(0, lines.size() - 1);
  Eigen::Vector3d best_v(0, 0, 1);
  double best_score = -1;
  for (int it = 0; it < options_.ransac_iterations; ++it) {
    const size_t i = pick(rng), j = pick(rng);
    if (i == j) continue;
    Eigen::Vector3d v = lines[i].l.cross(lines[j].l);
    if (v.norm() < 1e-12) continue;
    v.normalize();
    if (v.z() < 0) v = -v;
    double score = 0;
    for (const auto& ln : lines)
      if (supports(ln, v)) score += ln.weight;
    if (score > best_score) {
      best_score = score;
      best_v = v;
    }
  }
  // Refine: v minimizing sum w (l . v)^2, iterated with the inlier set.
  Eigen::Vector3d v = best_v;
  std::vector<size_t> inliers;
  for (int round = 0; round < 3; ++round) {
    inliers.clear();
    Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
    for (size_t k = 0; k < lines.size(); ++k) {
      if (!supports(lines[k], v)) continue;
      inliers.push_back(k);
      A += lines[k].weight * lines[k].l * lines[k].l.transpose();
    }
    if (inliers.size() < 2) break;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(A);
    Eigen::Vector3d nv = es.eigenvectors().col(0);
    if (nv.z() < 0) nv = -nv;
    v = nv.normalized();
  }
  if (inliers.size() < 3 || v.z() <= 1e-6) return result;

  // Confidence: share of segment length that supports the point, times the spread of
  // directions meeting there (a corridor has converging lines from several sides).
  double inlier_weight = 0;
  double quadrant_weight[4] = {0, 0, 0, 0};
  const Eigen::Vector2d vp = v.head<2>() / v.z();
  for (size_t k : inliers) {
    inlier_weight += lines[k].weight;
    const Eigen::Vector2d rel = lines[k].mid - vp;
    quadrant_weight[(rel.x() > 0 ? 1 : 0) + (rel.y() > 0 ? 2 : 0)] += lines[k].weight;
  }
  int quadrants = 0;
  for (double q : quadrant_weight)
    if (q > 0.05 * inlier_weight) ++quadrants;
  const double share = inlier_weight / total_weight;
  const double count_term = std::min(1.0, double(inliers.size()) / 12.0);
  result.confidence = std::clamp(share * count_term * (quadrants >= 3 ? 1.0 : quadrants == 2 ? 0.5 : 0.1) * 1.5, 0.0, 1.0);

  result.vanishing_point = {vp.x() * fx + cx, vp.y() * fy + cy};
  // Direction in the camera frame, levelled by the pitch (camera looks down by pitch).
  Eigen::Vector3d d(vp.x(), vp.y(), 1.0);
  const double c = std::cos(pitch_rad_), s = std::sin(pitch_rad_);
  const Eigen::Vector3d level(d.x(), c * d.y() + s * d.z(), -s * d.y() + c * d.z());
  result.heading_deg = std::atan2(level.x(), level.z()) / kDeg;
  for (size_t k : inliers) result.inliers.push_back(*source[k]);
  result.found = result.confidence >= options_.min_confidence;
  return result;
}

cv::Mat draw_heading(const cv::Mat& undistorted, const HeadingResult& r) {
  cv::Mat out;
  if (undistorted.channels() == 1) cv::cvtColor(undistorted, out, cv::COLOR_GRAY2BGR);
  else out = undistorted.clone();
  for (const auto& s : r.inliers) cv::line(out, s.a, s.b, {0, 255, 0}, 1, cv::LINE_AA);
  if (r.confidence > 0) {
    const cv::Scalar color = r.found ? cv::Scalar(0, 0, 255) : cv::Scalar(0, 165, 255);
    cv::drawMarker(out, r.vanishing_point, color, cv::MARKER_CROSS, 24, 2);
    cv::putText(out, cv::format("heading %.2f deg  conf %.2f", r.heading_deg, r.confidence), {10, 24},
                cv::FONT_HERSHEY_SIMPLEX, 0.6, color, 2);
  }
  return out;
}

}  // namespace binocle
