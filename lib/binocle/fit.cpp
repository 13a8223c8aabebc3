#include "binocle/fit.hpp"

#include <limits>

namespace binocle {

Line2 fit_line(const std::vector<double>& x, const std::vector<double>& y, double min_det) {
  LineSums s;
  for (size_t i = 0; i < x.size(); ++i) s.add(x[i], y[i]);
  if (s.n == 0) return {std::numeric_limits<double>::quiet_NaN(), 0};
  const double b = std::abs(s.det()) > min_det ? s.slope() : 0.0;
  return {s.intercept(b), b};
}

std::optional<PlanePca> fit_plane_pca(const std::vector<cv::Vec3d>& pts) {
  if (pts.size() < 3) return std::nullopt;
  cv::Vec3d c(0, 0, 0);
  for (const auto& p : pts) c += p;
  c *= 1.0 / double(pts.size());
  cv::Matx33d cov = cv::Matx33d::zeros();
  for (const auto& p : pts) {
    const cv::Vec3d q = p - c;
    cov += q * q.t();
  }
  cv::Mat evals, evecs;
  cv::eigen(cv::Mat(cov), evals, evecs);  // descending
  return PlanePca{c, cv::Vec3d(evecs.at<double>(2, 0), evecs.at<double>(2, 1), evecs.at<double>(2, 2)),
                  cv::Vec3d(evals.at<double>(0), evals.at<double>(1), evals.at<double>(2))};
}

std::optional<PlanePca> fit_plane_pca(const std::vector<cv::Point3d>& pts) {
  return fit_plane_pca(std::vector<cv::Vec3d>(pts.begin(), pts.end()));
}

}  // namespace binocle
