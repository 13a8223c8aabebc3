// detect's last phase: the polar range profile and the occupancy grid.
#include <algorithm>
#include <cmath>

#include "binocle/obstacles_internal.hpp"

namespace binocle::obstacles::detail {

void map_obstacles(const Context& ctx, Workspace& ws, const std::vector<const std::vector<int>*>& kept_pos,
                   const std::vector<const std::vector<int>*>& kept_neg, int image_cols, Result& res) {
  const Options& o = ctx.o;
  const Grid& g = ctx.g;
  const int cols = g.cols;
  const double half_fov = std::atan2(0.5 * image_cols, g.f) * kDeg;
  res.profile.bin_deg = o.profile_bin_deg;
  res.profile.start_deg = -std::ceil(half_fov / o.profile_bin_deg) * o.profile_bin_deg;
  const int bins = int(std::lround(-2 * res.profile.start_deg / o.profile_bin_deg));
  res.profile.range_mm.assign(size_t(std::max(1, bins)), kInf);
  const FloorFrame ff(ctx.floor ? ctx.floor->n : cv::Vec3d(0, 1, 0));
  const int gcols = int(std::ceil(o.grid_width_mm / o.grid_cell_mm));
  const int grows = int(std::ceil(o.grid_depth_mm / o.grid_cell_mm));
  res.grid = cv::Mat(grows, gcols, CV_8U, cv::Scalar(128));
  const double inv_cell = 1.0 / o.grid_cell_mm;
  // Locals: the grid's byte stores could alias fields, which would then be reloaded at every point.
  const cv::Vec3d right = ff.right, fwd = ff.fwd;
  const double half_width = 0.5 * o.grid_width_mm;
  uint8_t* const grid = res.grid.data;
  const size_t grid_step = res.grid.step[0];
  auto grid_cell = [=](double lat, double fw, uint8_t value, bool overwrite) {
    const int c = int(std::floor((lat + half_width) * inv_cell));
    const int r = grows - 1 - int(std::floor(fw * inv_cell));
    if (c < 0 || c >= gcols || r < 0 || r >= grows || fw < 0) return;
    uint8_t& v = grid[size_t(r) * grid_step + size_t(c)];
    if (overwrite || v == 128) v = value;
  };
  // The bin of a bearing without atan2 per point: the tangents of the bin boundaries bracket
  // lat / fw; within kNearEdge of a boundary the bin is taken from atan2 as defined. The range: a
  // point's hypot can only lower its bin's minimum if its squared range is within rounding of the
  // bin's smallest so far, so hypot runs only then. Both give atan2's / hypot's answers exactly.
  constexpr double kNearEdge = 1e-9;
  const int nbins = int(res.profile.range_mm.size());
  std::vector<double> edge_tan(size_t(nbins) + 1), min_sq(size_t(nbins), kInf);
  bool tan_bins = true;
  for (int k = 0; k <= nbins; ++k) {
    const double a = res.profile.start_deg + k * o.profile_bin_deg;
    tan_bins &= std::abs(a) < 89;
    edge_tan[size_t(k)] = std::tan(a / kDeg);
  }
  int last_bin = 0;  // neighbouring cells mostly share a bin
  // hint: the bin to try first (a hint, updated; the answer does not depend on it).
  auto profile_bin = [&](double lat, double fw, int& hint) {
    if (tan_bins) {
      // Clear of the last point's bin edges (t = lat / fw, times fw > 0): that bin, no division.
      const double margin = kNearEdge * (fw + std::abs(lat));
      if (lat - fw * edge_tan[size_t(hint)] > margin && fw * edge_tan[size_t(hint + 1)] - lat > margin)
        return hint;
      const double t = lat / fw, tol = kNearEdge * (1 + std::abs(t));
      int k = hint;  // edge_tan[k] <= t < edge_tan[k + 1]
      if (!(k < nbins && edge_tan[size_t(k)] <= t && t < edge_tan[size_t(k + 1)])) {
        k = int(std::upper_bound(edge_tan.begin(), edge_tan.end(), t) - edge_tan.begin()) - 1;
        hint = std::clamp(k, 0, nbins - 1);
      }
      const bool near_lo = k >= 0 && t - edge_tan[size_t(k)] <= tol;
      const bool near_hi = k < nbins && edge_tan[size_t(k + 1)] - t <= tol;
      if (!near_lo && !near_hi) return k < nbins ? k : -1;
    }
    return int(std::floor((std::atan2(lat, fw) * kDeg - res.profile.start_deg) / o.profile_bin_deg));
  };
  auto profile_point = [&](double lat, double fw, int& hint) {
    if (fw <= 0) return;
    const int k = profile_bin(lat, fw, hint);
    if (k < 0 || k >= nbins) return;
    const double sq = lat * lat + fw * fw;
    if (sq > min_sq[size_t(k)] * (1 + kNearEdge)) return;
    min_sq[size_t(k)] = std::min(min_sq[size_t(k)], sq);
    double& v = res.profile.range_mm[size_t(k)];
    v = std::min(v, std::hypot(lat, fw));
  };
  // Free floor: every other cell in each direction is enough (a pixel's floor footprint is a few mm
  // against 20 mm grid cells); obstacles below mark every cell.
  const int free_stride = g.step == 1 ? 2 : 1;
  for (int r = 0; r < g.rows; r += free_stride)
    for (int cidx = 0; cidx < g.cols; cidx += free_stride) {
      const size_t i = size_t(r) * size_t(g.cols) + size_t(cidx);
      if (g.cls[i] == kFloor) {
        const cv::Vec3d x(g.X[i]);
        grid_cell(x.dot(right), x.dot(fwd), 255, false);
      }
    }
  // Obstacle cells: floor-frame coordinates first (a loop without branches), then grid and profile.
  std::vector<double>& lats = ws.lats;
  std::vector<double>& fws = ws.fws;
  std::vector<int> column_bin(size_t(cols), 0);
  for (const auto* cl : kept_pos) {
    const size_t m = cl->size();
    lats.resize(m);
    fws.resize(m);
    const int* const cell = cl->data();
    const cv::Vec3f* const X = g.X.data();
    double* const lat = lats.data();
    double* const fw = fws.data();
    for (size_t k = 0; k < m; ++k) {
      const cv::Vec3d x(X[size_t(cell[k])]);
      lat[k] = x.dot(right);
      fw[k] = x.dot(fwd);
    }
    for (size_t k = 0; k < m; ++k) grid_cell(lat[k], fw[k], 0, true);
    // Each cell's bin first tried: the one of the last cell in its column (a wall's column stays
    // in one bin, while a row crosses a bin every few cells).
    Grid::RowTracker rt{g};
    for (size_t k = 0; k < m; ++k) {
      const int i = cell[k];
      if (i < rt.start || i - rt.start >= cols) rt.at(i);
      profile_point(lat[k], fw[k], column_bin[size_t(i - rt.start)]);
    }
  }
  for (const auto* cl : kept_neg)
    for (int i : *cl) {
      const auto hit = floor_hit(g, *ctx.floor, i);
      if (!hit) continue;
      const double lat = hit->dot(right), fw = hit->dot(fwd);
      grid_cell(lat, fw, 0, true);
      profile_point(lat, fw, last_bin);
    }
}

}  // namespace binocle::obstacles::detail
