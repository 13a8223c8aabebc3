// An obstacle's figures from its cells: distance, size, height, bearing and their uncertainties; a
// hole's near lip.
#include <algorithm>
#include <cmath>

#include "binocle/obstacles_internal.hpp"
#include "binocle/stats.hpp"

namespace binocle::obstacles::detail {
namespace {

// The median (percentile_inplace's nearest rank, p = 0.5) of up to 25 floats: a full 5x5 window by
// the min/max network, fewer values by counting each one's rank over a fixed 32 lanes padded with
// +inf, which no finite value exceeds (vectorizes).
class SmallMedian {
 public:
  SmallMedian() { std::fill(std::begin(v_), std::end(v_), std::numeric_limits<float>::infinity()); }
  void push(float x) { v_[n_++] = x; }
  size_t size() const { return size_t(n_); }
  double median() const {
    if (n_ == 25) return double(median_of_25(v_));
    const int k = int(0.5 * double(n_ - 1) + 0.5);
    for (int j = 0; j < n_; ++j) {
      const float x = v_[j];
      int less = 0, not_more = 0;
      for (int i = 0; i < kLanes; ++i) {
        less += v_[i] < x;
        not_more += v_[i] <= x;
      }
      if (less <= k && k < not_more) return double(x);
    }
    return std::numeric_limits<double>::quiet_NaN();
  }

 private:
  static constexpr int kLanes = 32;
  float v_[kLanes];
  int n_ = 0;
};

// A hole's near lip along each image column it covers: the Z where the ray through the column's
// nearest hole cell meets the floor. A quantile over the columns, not over the cells, so a few
// columns where the matcher carried the hole's far surface onto the floor in front of it (several
// rows, at one end of the lip) do not move the edge.
std::vector<double> hole_lips(const Context& c, const std::vector<int>& cells) {
  const Grid& g = c.g;
  std::vector<int> nearest(size_t(g.cols), -1);
  for (int i : cells) {
    int& r = nearest[size_t(g.col(i))];
    r = std::max(r, g.row(i));
  }
  std::vector<double> lips;
  for (int col = 0; col < g.cols; ++col) {
    if (nearest[size_t(col)] < 0) continue;
    if (const auto hit = floor_hit(g, *c.floor, nearest[size_t(col)] * g.cols + col)) lips.push_back((*hit)[2]);
  }
  return lips;
}

}  // namespace

Obstacle positive_stats(const Context& c, const std::vector<int>& cells) {
  const Grid& g = c.g;
  const Options& o = c.o;
  Obstacle ob;
  ob.points = int(cells.size());
  const size_t m = cells.size();
  // Disparities; heights above the floor (a wall's cluster makes ~1 MB each: the workspace's).
  std::vector<double>& ds = workspace().ds;
  std::vector<double>& hs = workspace().hs;
  ds.resize(m);
  hs.resize(c.floor ? m : 0);
  // Locals and raw arrays: the stores below could otherwise alias the grid's fields.
  const cv::Vec3f* const X = g.X.data();
  const float* const disp = g.disp.data();
  const int* const cell = cells.data();
  const int cols = g.cols;
  int col0 = INT32_MAX, col1 = -1, row0 = INT32_MAX, row1 = -1;
  double sx = 0, sy = 0, sz = 0;
  Grid::RowTracker rt{g};
  for (size_t k = 0; k < m; ++k) {
    const int i = cell[k];
    if (i < rt.start || i - rt.start >= cols) rt.at(i);
    const int col = i - rt.start;
    col0 = std::min(col0, col);
    col1 = std::max(col1, col);
    row0 = std::min(row0, rt.r);
    row1 = std::max(row1, rt.r);
    const cv::Vec3f& x = X[size_t(i)];
    sx += double(x[0]);
    sy += double(x[1]);
    sz += double(x[2]);
    ds[k] = double(disp[size_t(i)]);
  }
  if (c.floor) {
    const Plane floor = *c.floor;
    double* const h = hs.data();
    for (size_t k = 0; k < m; ++k) h[k] = floor.height_above(cv::Vec3d(X[size_t(cell[k])]));
  }
  const int u0 = col0 * g.step, u1 = col1 * g.step, v0 = row0 * g.step, v1 = row1 * g.step;
  ob.bbox = cv::Rect(u0, v0, u1 - u0 + g.step, v1 - v0 + g.step);
  ob.centroid_mm = cv::Vec3d(sx, sy, sz) * (1.0 / double(m));
  // The nearest part. Disparity noise is symmetric (depth noise is not) but an extreme of noisy
  // values is biased near, so: candidates = the cells in the top 2 % of the cluster's disparity;
  // each gets the median disparity of its 5x5 neighbourhood inside the cluster (noise / 4); the
  // nearest part is the 90 % quantile of those medians. On a fronto-parallel face that is its
  // nearest row, on a yawed box its nearest corner, within ~2 px; stray matches cannot pull it.
  const double cand = quantile_inplace(ds, 0.98);  // reorders ds: its quantiles below stay the same
  std::vector<double> meds;
  const int label = c.label ? (*c.label)[size_t(cells.front())] : -1;
  const int* const labels = c.label ? c.label->data() : nullptr;
  const uint8_t* const cls = g.cls.data();
  for (size_t k = 0; k < m; ++k) {
    const int i = cell[k];
    if (disp[size_t(i)] < cand) continue;
    SmallMedian nb;
    const int cu = i % cols, cv_ = i / cols;
    const int ulo = std::max(0, cu - 2), uhi = std::min(cols - 1, cu + 2);
    for (int vv = std::max(0, cv_ - 2); vv <= std::min(g.rows - 1, cv_ + 2); ++vv) {
      const size_t row = size_t(vv) * size_t(cols);
      for (int uu = ulo; uu <= uhi; ++uu) {
        const size_t j = row + size_t(uu);
        if (labels ? labels[j] != label : cls[j] != kObstacle) continue;
        nb.push(disp[j]);
      }
    }
    if (nb.size() >= 5) meds.push_back(nb.median());
  }
  double z = c.to_depth(meds.empty() ? quantile_inplace(ds, 0.9) : quantile_inplace(meds, o.near_quantile));
  if (!std::isfinite(z)) {
    std::vector<double> zs;
    zs.reserve(cells.size());
    for (int i : cells) zs.push_back(g.X[size_t(i)][2]);
    z = quantile_inplace(zs, 0.1);
  }
  cv::Vec3d near_sum(0, 0, 0);
  {
    const double s = std::max(5.0, g.sigma_z(z, o.disparity_noise_px));
    int n = 0;
    const double zlo = z - 3 * s, zhi = z + 3 * s;
    for (int i : cells) {  // no branch: a point outside adds a zero, which leaves the sum as it is
      const cv::Vec3d x(g.X[size_t(i)]);
      const bool in = !(x[2] < zlo || x[2] > zhi);
      const double w = in ? 1.0 : 0.0;
      near_sum += cv::Vec3d(x[0] * w, x[1] * w, x[2] * w);
      n += in;
    }
    if (n > 0) near_sum *= 1.0 / n;
    else near_sum = ob.centroid_mm;
  }
  ob.distance_mm = z;
  ob.width_mm = silhouette_width(c, cells, label, v0, v1);
  {
    // Uncertainties from the measured disparity noise. A point's depth noise sigma_Z(Z); a lateral
    // position lat = (u - cx) Z / f carries it scaled by |u - cx| / f, and an edge placed to a whole
    // pixel adds a uniform +-0.5 px (1 / sqrt(12) px) scaled by Z / f. Edges and top take the median
    // depth of the cluster's cells in their two outermost columns / rows.
    std::vector<double> zl, zr, zt;
    Grid::RowTracker rt2{g};
    for (int i : cells) {
      rt2.at(i);
      const int col = i - rt2.start;
      const double zi = double(X[size_t(i)][2]);
      if (col <= col0 + 1) zl.push_back(zi);
      if (col >= col1 - 1) zr.push_back(zi);
      if (rt2.r <= row0 + 1) zt.push_back(zi);
    }
    constexpr double kPixel = 0.28867513459481287;  // 1 / sqrt(12)
    const double sz = g.sigma_z(z, c.sd);
    ob.distance_sigma_mm = sz;
    auto edge_var = [&](double u, double ze) {
      const double a = (u - g.cx) / g.f * g.sigma_z(ze, c.sd), b = ze / g.f * kPixel;
      return a * a + b * b;
    };
    const double ze_l = upper_median(zl), ze_r = upper_median(zr);
    ob.width_sigma_mm = std::sqrt(edge_var(double(u0), ze_l) + edge_var(double(u1 + g.step), ze_r));
    if (c.floor) {
      const double zt_m = upper_median(zt);
      const cv::Vec3d ray(((u0 + u1) * 0.5 - g.cx) / g.f, (v0 - g.cy) / g.f, 1.0);
      const double a = std::abs(c.floor->n.dot(ray)) * g.sigma_z(zt_m, c.sd), b = zt_m / g.f * kPixel;
      ob.height_sigma_mm = std::sqrt(a * a + b * b);
    }
  }
  if (c.floor) {
    const FloorFrame ff(c.floor->n);
    ob.height_mm = quantile_inplace(hs, 0.99);
    const cv::Vec3d near = near_sum * (z / std::max(1e-9, near_sum[2]));
    ob.range_mm = std::hypot(near.dot(ff.fwd), near.dot(ff.right));
    ob.bearing_deg = std::atan2(ob.centroid_mm.dot(ff.right), ob.centroid_mm.dot(ff.fwd)) * kDeg;
  } else {
    ob.height_mm = double(v1 - v0 + g.step) * z / g.f;
    ob.range_mm = std::hypot(near_sum[0] * z / std::max(1e-9, near_sum[2]), z);
    ob.bearing_deg = std::atan2(ob.centroid_mm[0], ob.centroid_mm[2]) * kDeg;
  }
  const double cells_in_box = double(ob.bbox.area()) / double(g.step * g.step);
  ob.confidence = std::clamp(double(cells.size()) / std::max(1.0, cells_in_box), 0.0, 1.0);
  ob.points = int(cells.size()) * g.step * g.step;
  return ob;
}

Obstacle negative_stats(const Context& c, const std::vector<int>& cells) {
  const Grid& g = c.g;
  const Plane& p = *c.floor;
  const FloorFrame ff(p.n);
  Obstacle ob;
  ob.kind = "negative";
  int u0 = INT32_MAX, v0 = INT32_MAX, u1 = -1, v1 = -1, missing = 0;
  cv::Vec3d sum(0, 0, 0);
  std::vector<double> zs, fw, lat, rng, depth;
  for (int i : cells) {
    u0 = std::min(u0, g.u(i));
    u1 = std::max(u1, g.u(i));
    v0 = std::min(v0, g.v(i));
    v1 = std::max(v1, g.v(i));
    const auto hit = floor_hit(g, p, i);
    if (!hit) continue;
    sum += *hit;
    zs.push_back((*hit)[2]);
    fw.push_back(hit->dot(ff.fwd));
    lat.push_back(hit->dot(ff.right));
    rng.push_back(std::hypot(fw.back(), lat.back()));
    if (g.cls[size_t(i)] == kMissing) {
      ++missing;
    } else {
      depth.push_back(-p.height_above(cv::Vec3d(g.X[size_t(i)])));
    }
  }
  ob.bbox = cv::Rect(u0, v0, u1 - u0 + g.step, v1 - v0 + g.step);
  if (zs.empty()) return ob;
  ob.centroid_mm = sum * (1.0 / double(zs.size()));
  ob.distance_mm = quantile(zs, 0.01);
  if (c.o.hole_edge_quantile > 0) {
    const std::vector<double> lips = hole_lips(c, cells);
    if (lips.size() >= 5) ob.distance_mm = quantile(lips, c.o.hole_edge_quantile);
  }
  ob.range_mm = quantile(rng, 0.01);
  ob.width_mm = quantile(lat, 0.995) - quantile(lat, 0.005);
  ob.height_mm = depth.empty() ? 0.0 : quantile(depth, 0.95);
  ob.distance_sigma_mm = g.sigma_z(ob.distance_mm, c.sd);
  ob.bearing_deg = std::atan2(ob.centroid_mm.dot(ff.right), ob.centroid_mm.dot(ff.fwd)) * kDeg;
  const double cells_in_box = double(ob.bbox.area()) / double(g.step * g.step);
  ob.confidence = std::clamp(double(cells.size()) / std::max(1.0, cells_in_box), 0.0, 1.0) *
                  (1.0 - 0.5 * double(missing) / double(cells.size()));
  ob.points = int(cells.size()) * g.step * g.step;
  return ob;
}

}  // namespace binocle::obstacles::detail
