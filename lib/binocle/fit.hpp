// Small least-squares fits shared by the stages: straight lines from running sums, planes by PCA,
// small symmetric positive definite solves (Eigen's fixed-size Cholesky).
#pragma once
#include <cmath>
#include <optional>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <opencv2/core.hpp>

namespace binocle {

// The least-squares line y = a + b x from running sums, one point (or one weighted point) at a
// time. Callers choose their own rule for a degenerate fit from det() (0 when all x are equal).
struct LineSums {
  double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;  // n: the count, or the sum of the weights

  void add(double x, double y) { n += 1, sx += x, sy += y, sxx += x * x, sxy += x * y; }
  void add(double x, double y, double w) { n += w, sx += w * x, sy += w * y, sxx += w * x * x, sxy += w * x * y; }
  // n^2 x the variance of x (weighted).
  double det() const { return n * sxx - sx * sx; }
  double slope() const { return (n * sxy - sx * sy) / det(); }
  double intercept(double slope) const { return (sy - slope * sx) / n; }
};

// A line y = a + b x.
struct Line2 {
  double a = 0, b = 0;
  double at(double x) const { return a + b * x; }
};

// The least-squares line through (x[i], y[i]) (sizes equal); when |det| <= min_det (all x equal,
// or one point) the flat line through the mean y. Empty input: NaN intercept.
Line2 fit_line(const std::vector<double>& x, const std::vector<double>& y, double min_det = 1e-9);

// A plane through points by PCA: the centroid and the unit normal (the eigenvector of the scatter
// matrix with the smallest eigenvalue; its sign is the eigensolver's); spread: the eigenvalues of
// the scatter matrix (sum over points of q q^T, q = p - centroid), descending.
struct PlanePca {
  cv::Vec3d centroid, normal, spread;
};
// nullopt for fewer than 3 points.
std::optional<PlanePca> fit_plane_pca(const std::vector<cv::Vec3d>& pts);
std::optional<PlanePca> fit_plane_pca(const std::vector<cv::Point3d>& pts);

// Solves A X = B for a symmetric positive definite A (small, fixed N; B one or more right-hand
// sides) by Cholesky (Eigen's LLT, on A's lower triangle). nullopt when A is not positive definite
// to working precision: a pivot L(i,i)^2 at most rel_tiny x |A(i,i)|.
template <int N, int M>
std::optional<Eigen::Matrix<double, N, M>> solve_spd(const Eigen::Matrix<double, N, N>& A,
                                                     const Eigen::Matrix<double, N, M>& b, double rel_tiny = 1e-12) {
  const Eigen::LLT<Eigen::Matrix<double, N, N>> llt(A);
  if (llt.info() != Eigen::Success) return std::nullopt;
  const auto& L = llt.matrixLLT();
  for (int i = 0; i < N; ++i)
    if (!(L(i, i) * L(i, i) > rel_tiny * std::abs(A(i, i)))) return std::nullopt;
  return Eigen::Matrix<double, N, M>(llt.solve(b));
}

}  // namespace binocle
