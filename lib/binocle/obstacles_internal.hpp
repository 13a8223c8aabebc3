// Internal to the obstacle detector (obstacles*.cpp): the cell grid, the per-thread workspace, the
// context every phase of detect reads, and the phases themselves. Not installed, not for callers.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/obstacles.hpp"

namespace binocle::obstacles::detail {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kDeg = 180.0 / M_PI;

enum Cls : uint8_t { kInvalid = 0, kFloor = 1, kObstacle = 2, kNegative = 3, kMissing = 4, kOther = 5 };

// Everything per processed cell of the (possibly subsampled) grid.
struct Grid {
  int cols = 0, rows = 0, step = 1;
  double f = 1, cx = 0, cy = 0, q32 = 0;  // rectified intrinsics; q32 = 1/B
  double doff = 0;                         // Q33/Q32 = cx1 - cx2: Z = f / (q32 * (d + doff))
  std::vector<cv::Vec3f> X;
  std::vector<float> disp;
  std::vector<uint8_t> cls;
  double inv_cols = 1;  // 1 / cols: a cell's row by a multiplication (a division per cell is slow)
  int row(int i) const {
    int r = int(double(i) * inv_cols);
    if (r * cols > i) --r;
    else if ((r + 1) * cols <= i) ++r;
    return r;  // i / cols
  }
  int col(int i) const { return i - row(i) * cols; }  // i % cols
  // Row and column of cells visited mostly in increasing order: the row is kept from cell to cell.
  struct RowTracker {
    const Grid& g;
    int r = 0, start = 0;
    void at(int i) {
      if (i < start || i - start >= g.cols) r = g.row(i), start = r * g.cols;
    }
  };
  int u(int i) const { return col(i) * step; }
  int v(int i) const { return row(i) * step; }
  cv::Vec3d ray(int i) const { return {(u(i) - cx) / f, (v(i) - cy) / f, 1.0}; }
  // 1-sigma depth noise at depth Z for a disparity noise of sd px.
  double sigma_z(double z, double sd) const { return z * z * std::abs(q32) / f * sd; }
};

// Per-thread buffers reused from call to call: a fresh multi-megabyte buffer costs a page fault
// per 4 KiB on every call (measured: about 20 of the 35 ms of a 640x480 call on this VM).
struct Workspace {
  Grid g;
  std::vector<int> valid, parent, slot, label;
  std::vector<double> z_bound;  // the clustering's two rows of Z and of join bounds
  std::vector<uint8_t> links;
  std::vector<double> zrow, lats, fws, ds, hs;
  std::vector<int> cleared;  // confirm_holes_by_column's cleared marks
  struct Run {  // a row's run of linked cells: its first cell, its length, its kind
    int head, length;
    bool positive;
  };
  std::vector<Run> runs;
};

struct FloorFrame {
  cv::Vec3d up, fwd, right;
  explicit FloorFrame(const cv::Vec3d& n) {
    up = -n;
    const cv::Vec3d ez(0, 0, 1);
    fwd = ez - up * ez.dot(up);
    const double len = cv::norm(fwd);
    fwd = len > 1e-9 ? fwd * (1.0 / len) : cv::Vec3d(0, 0, 1);
    right = fwd.cross(up);
  }
};

struct Context {
  const Options& o;
  const Grid& g;
  const DepthFunction& depth;
  std::optional<Plane> floor;
  const std::vector<int>* label = nullptr;  // cell -> positive cluster index (after merging)
  cv::Mat image;                            // the rectified left image, CV_8UC3 (empty: none given)
  cv::Mat right;                            // the rectified right image, CV_8UC3 (empty: none given)
  double sd = 0;                            // the measured disparity noise (Result::disparity_sigma_px)
  // d: the raw disparity (px), as binocle-fitdepth's models take it.
  double to_depth(double d) const {
    if (depth) return depth(d);
    const double w = g.q32 * (d + g.doff);
    return w > 0 ? g.f / w : kInf;
  }
};
Workspace& workspace();

// The smallest cluster kept, in cells (Options::min_points over the cell's pixels).
inline int min_cluster_cells(const Options& o, const Grid& g) { return std::max(1, o.min_points / (g.step * g.step)); }

// The floor's inlier band: tol + 3 sigma_Z * tan(grazing) = tol + kb * Z * |n . X| (sigma_Z / Z =
// Z q32 sd / f); this is kb.
inline double floor_band_k(const Options& o, const Grid& g) { return 3.0 * g.q32 * o.disparity_noise_px / g.f; }

// Where the ray of cell i meets the floor (or nullopt when it looks above the horizon). Out of line
// (obstacles.cpp), so that every phase computes the same bits.
std::optional<cv::Vec3d> floor_hit(const Grid& g, const Plane& p, int i);
// Cells found by the clustering: positive (obstacle) and negative (hole, missing floor) clusters,
// each a list of cells in increasing order.
struct Clusters {
  std::vector<std::vector<int>> pos, neg;
};

// The phases of detect, in order (each file's comment says how).
// obstacles.cpp: the grid and every cell's depth and 3D point; `valid` lists the kept cells.
void fill_cells(const cv::Mat& disparity, const Rig& rig, const Options& o, const DepthFunction& depth,
                Workspace& ws, Result& res);
// obstacles_floor.cpp: the floor plane (RANSAC, or the mount's) and the measured disparity noise.
void find_floor(Context& ctx, const Rig& rig, const std::vector<int>& valid, Result& res);
// obstacles_floor.cpp: floor, obstacle and hole classes of the valid cells, missing floor; the
// floor's cell count.
int classify_cells(const Context& ctx, Workspace& ws);
// obstacles_clusters.cpp: connected cells (method "clusters") or seed 001's depth layers.
Clusters cluster_cells(const Context& ctx, Workspace& ws);
// obstacles_clusters.cpp: positive clusters whose image boxes touch and footprints meet, joined.
void merge_faces(const Context& ctx, std::vector<std::vector<int>>& pos);
// obstacles_clusters.cpp: whether a positive cluster rests on what lies below it.
bool supported(const Context& c, const std::vector<int>& cells);
// obstacles_measures.cpp: a positive or negative cluster's figures.
Obstacle positive_stats(const Context& c, const std::vector<int>& cells);
Obstacle negative_stats(const Context& c, const std::vector<int>& cells);
// obstacles_width.cpp: a positive cluster's width between its silhouette edges.
double silhouette_width(const Context& c, const std::vector<int>& cells, int label, int v0, int v1);
// obstacles_map.cpp: the polar range profile and the occupancy grid of the kept clusters.
void map_obstacles(const Context& ctx, Workspace& ws, const std::vector<const std::vector<int>*>& kept_pos,
                   const std::vector<const std::vector<int>*>& kept_neg, int image_cols, Result& res);

}  // namespace binocle::obstacles::detail
