// detect's clustering phases: connected cells (or seed 001's depth layers), faces of one object
// joined, and whether a cluster rests on something.
#include <algorithm>
#include <cmath>
#include <numeric>

#include <opencv2/imgproc.hpp>

#include "binocle/obstacles_internal.hpp"
#include "binocle/union_find.hpp"

namespace binocle::obstacles::detail {

Clusters cluster_cells(const Context& ctx, Workspace& ws) {
  const Options& o = ctx.o;
  const Grid& g = ws.g;
  const std::vector<int>& valid = ws.valid;
  const size_t n = size_t(g.cols) * size_t(g.rows);
  Clusters out;
  std::vector<std::vector<int>>& pos_clusters = out.pos;
  std::vector<std::vector<int>>& neg_clusters = out.neg;
  auto is_neg = [&](size_t i) { return g.cls[i] == kNegative || g.cls[i] == kMissing; };
  if (o.method == "clusters") {
    // Union-find on raw arrays, set in the scan below; every root is the smallest cell of its set (a
    // union hangs the larger root under the smaller), so parent[i] <= i.
    ws.parent.resize(n);
    int* parent = ws.parent.data();
    auto find = [parent](int x) { return find_root(parent, x); };
    // Locals, not the thread-local grid's fields: they would be reloaded at every cell.
    const cv::Vec3f* X = g.X.data();
    const uint8_t* cls = g.cls.data();
    const int cols = g.cols, rows = g.rows;
    const double step_mm = o.cluster_step_mm, sigmas = o.cluster_step_sigmas, q32 = std::abs(g.q32), f = g.f,
                 sd = o.disparity_noise_px;
    // Neighbours join if |dZ| <= step_mm + sigmas * sigma_z(the nearer Z): each cell's own bound,
    // computed once per cell, is the pair's bound when it is the nearer one. Per row (two rows kept):
    // Z and bound of every cell, then each cell's links (1: to its left neighbour, 2: to its upper
    // one) without branches, then the union-find over the linked cells.
    std::vector<double>& zb = ws.z_bound;
    zb.resize(4 * size_t(cols));
    std::vector<uint8_t>& links = ws.links;
    links.resize(2 * size_t(cols));
    std::vector<Workspace::Run>& runs = ws.runs;
    runs.clear();
    for (int r = 0; r < rows; ++r) {
      const size_t cur = size_t(r % 2) * size_t(cols), up = size_t((r + 1) % 2) * size_t(cols);
      double* const z0 = zb.data() + cur;
      double* const b0 = zb.data() + 2 * size_t(cols) + cur;
      const double* const zu = zb.data() + up;
      const double* const bu = zb.data() + 2 * size_t(cols) + up;
      const cv::Vec3f* const x = X + size_t(r) * size_t(cols);
      for (int k = 0; k < cols; ++k) {
        const double z = x[k][2];
        z0[k] = z;
        b0[k] = step_mm + sigmas * (z * z * q32 / f * sd);  // Grid::sigma_z
      }
      const uint8_t* const c0 = cls + size_t(r) * size_t(cols);
      uint8_t* const l0 = links.data() + cur;
      const uint8_t* const lu = links.data() + up;
      // Links, as 0/1 integers so that the loop vectorizes (z and bounds of invalid cells are
      // arbitrary values, NaN or not, masked out by the classes).
      auto link = [&](uint8_t c, uint8_t cn, double zn, double z, double bn, double b) {
        const int pos = c == kObstacle, ng = (c == kNegative) | (c == kMissing);
        const int pn = cn == kObstacle, nn = (cn == kNegative) | (cn == kMissing);
        const double dz = zn - z, adz = dz < 0 ? -dz : dz;
        const int near = adz <= (zn <= z ? bn : b);
        return (pos & pn & near) | (ng & nn);
      };
      l0[0] = r > 0 ? uint8_t(link(c0[0], c0[-cols], zu[0], z0[0], bu[0], b0[0]) << 1) : uint8_t(0);
      if (r > 0) {
        const uint8_t* const cu = c0 - cols;
        for (int k = 1; k < cols; ++k)
          l0[k] = uint8_t(link(c0[k], c0[k - 1], z0[k - 1], z0[k], b0[k - 1], b0[k]) |
                          (link(c0[k], cu[k], zu[k], z0[k], bu[k], b0[k]) << 1));
      } else {
        for (int k = 1; k < cols; ++k) l0[k] = uint8_t(link(c0[k], c0[k - 1], z0[k - 1], z0[k], b0[k - 1], b0[k]));
      }
      // Runs: the cells of a row chained by left links share a set, headed by the run's first cell
      // (every cell of the run points at it). A run joins the set of each upper cell it is linked
      // to, found once per upper run: consecutive upper cells linked to each other are one set.
      const size_t row0 = size_t(r) * size_t(cols);
      int k = 0;
      while (k < cols) {
        const uint8_t c = c0[k];
        if (c != kObstacle && c != kNegative && c != kMissing) {
          ++k;
          continue;
        }
        const int start = k;
        int e = k + 1;
        while (e < cols && (l0[e] & 1)) ++e;
        const int head = int(row0) + start;
        int root = head;
        parent[size_t(head)] = head;
        for (int j = start; j < e; ++j) {
          parent[row0 + size_t(j)] = head;
          if (!(l0[j] & 2) || (j > start && (l0[j - 1] & 2) && (lu[j] & 1))) continue;
          const int ru = find(int(row0 + size_t(j) - size_t(cols)));
          if (ru != root) {
            parent[size_t(std::max(ru, root))] = std::min(ru, root);
            root = std::min(ru, root);
          }
        }
        runs.push_back({head, e - start, c == kObstacle});
        k = e;
      }
    }
    // The clusters, runs in increasing order (so every list is in increasing cell order, and the
    // clusters come in the order of their smallest cells).
    std::vector<int>& slot = ws.slot;
    slot.assign(n, -1);
    for (const Workspace::Run& run : runs) {
      const int root = find(run.head);
      auto& list = run.positive ? pos_clusters : neg_clusters;
      if (slot[size_t(root)] < 0) {
        slot[size_t(root)] = int(list.size());
        list.emplace_back();
      }
      auto& cells = list[size_t(slot[size_t(root)])];
      const size_t at = cells.size();
      cells.resize(at + size_t(run.length));
      std::iota(cells.begin() + long(at), cells.end(), run.head);
    }
  } else {
    // Seed 001: disparity depth layers, erosion, external contours, area limits.
    cv::Mat obst(g.rows, g.cols, CV_32F, cv::Scalar(0));
    float dmax = 0;
    for (int i : valid)
      if (g.cls[size_t(i)] == kObstacle) {
        obst.at<float>(i / g.cols, i % g.cols) = g.disp[size_t(i)];
        dmax = std::max(dmax, g.disp[size_t(i)]);
      }
    const cv::Mat kernel = cv::getStructuringElement(cv::MORPH_ELLIPSE, {2 * o.erode_px + 1, 2 * o.erode_px + 1});
    const double area_scale = double(g.step * g.step);
    for (double hi = dmax + 1e-3; hi > o.min_disparity_px; hi -= o.layer_width_px) {
      const double lo = std::max(hi - o.layer_width_px, std::max(1e-6, o.min_disparity_px));
      cv::Mat mask = (obst >= lo) & (obst < hi);
      if (o.erode_px > 0) cv::erode(mask, mask, kernel);
      std::vector<std::vector<cv::Point>> contours;
      cv::findContours(mask, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
      for (const auto& ct : contours) {
        const double area = cv::contourArea(ct) * area_scale;
        if (area < o.min_area_px || area > o.max_area_px) continue;
        cv::Mat fill(g.rows, g.cols, CV_8U, cv::Scalar(0));
        cv::drawContours(fill, std::vector<std::vector<cv::Point>>{ct}, 0, cv::Scalar(255), cv::FILLED);
        const cv::Rect br = cv::boundingRect(ct);
        std::vector<int> cells;
        for (int r = br.y; r < br.y + br.height; ++r)
          for (int cidx = br.x; cidx < br.x + br.width; ++cidx) {
            const float dv = obst.at<float>(r, cidx);
            if (fill.at<uint8_t>(r, cidx) && dv >= lo && dv < hi) cells.push_back(r * g.cols + cidx);
          }
        if (!cells.empty()) pos_clusters.push_back(std::move(cells));
      }
    }
    UnionFind uf(ws.parent, n);
    for (int r = 0; r < g.rows; ++r)
      for (int cidx = 0; cidx < g.cols; ++cidx) {
        const size_t i = size_t(r) * size_t(g.cols) + size_t(cidx);
        if (!is_neg(i)) continue;
        if (cidx + 1 < g.cols && is_neg(i + 1)) uf.unite(int(i), int(i + 1));
        if (r + 1 < g.rows && is_neg(i + size_t(g.cols))) uf.unite(int(i), int(i + size_t(g.cols)));
      }
    std::vector<int>& slot = ws.slot;
    slot.assign(n, -1);
    for (size_t i = 0; i < n; ++i) {
      if (!is_neg(i)) continue;
      const int root = uf.find(int(i));
      if (slot[size_t(root)] < 0) {
        slot[size_t(root)] = int(neg_clusters.size());
        neg_clusters.emplace_back();
      }
      neg_clusters[size_t(slot[size_t(root)])].push_back(int(i));
    }
  }
  return out;
}

// A face seen at a grazing angle (a box's receding side) breaks from its neighbours on depth
// steps alone: clusters whose image boxes touch and whose floor footprints meet are one object.
void merge_faces(const Context& ctx, std::vector<std::vector<int>>& pos_clusters) {
  const Options& o = ctx.o;
  const Grid& g = ctx.g;
  const int min_cells = min_cluster_cells(o, g);
    const FloorFrame ff(ctx.floor ? ctx.floor->n : cv::Vec3d(0, 1, 0));
    struct Extent {
      int u0 = INT32_MAX, v0 = INT32_MAX, u1 = -1, v1 = -1;
      double l0 = kInf, l1 = -kInf, f0 = kInf, f1 = -kInf;
    };
    const int min_merge = std::max(3, min_cells / 8);
    std::vector<size_t> idx;
    std::vector<Extent> ext;
    for (size_t k = 0; k < pos_clusters.size(); ++k) {
      if (int(pos_clusters[k].size()) < min_merge) continue;
      Extent e;
      Grid::RowTracker rt{g};
      for (int i : pos_clusters[k]) {
        rt.at(i);
        const int row = rt.r, col = i - rt.start;
        e.u0 = std::min(e.u0, col), e.u1 = std::max(e.u1, col);
        e.v0 = std::min(e.v0, row), e.v1 = std::max(e.v1, row);
        const cv::Vec3d x(g.X[size_t(i)]);
        const double l = x.dot(ff.right), fw = x.dot(ff.fwd);
        e.l0 = std::min(e.l0, l), e.l1 = std::max(e.l1, l), e.f0 = std::min(e.f0, fw), e.f1 = std::max(e.f1, fw);
      }
      idx.push_back(k);
      ext.push_back(e);
    }
    std::vector<int> roots(idx.size());
    UnionFind uf(roots, idx.size());
    for (size_t a = 0; a < idx.size(); ++a)
      for (size_t b = a + 1; b < idx.size(); ++b) {
        const Extent &p = ext[a], &q = ext[b];
        const bool touch = p.u0 <= q.u1 + 1 && q.u0 <= p.u1 + 1 && p.v0 <= q.v1 + 1 && q.v0 <= p.v1 + 1;
        const bool meet = p.l0 <= q.l1 + o.merge_gap_mm && q.l0 <= p.l1 + o.merge_gap_mm &&
                          p.f0 <= q.f1 + o.merge_gap_mm && q.f0 <= p.f1 + o.merge_gap_mm;
        if (touch && meet) uf.unite(int(a), int(b));
      }
    for (size_t a = 0; a < idx.size(); ++a) {
      const size_t r = size_t(uf.find(int(a)));
      if (r == a) continue;
      auto& into = pos_clusters[idx[r]];
      auto& from = pos_clusters[idx[a]];
      into.insert(into.end(), from.begin(), from.end());
      from.clear();
    }
}

// Whether a positive cluster rests on what lies below it in the image (Options::require_support):
// per column of the cluster, the first valid cell below its lowest cell (within kLookPx) is farther
// than the clustering's join bound from it (the cluster hovers in front of that surface: a mismatch
// on the floor or a wall) or not (the floor at an object's foot, a nearer object in front of it).
// Supported unless more of its columns see it farther than nearer, and those are more than half of
// its columns (a column without a valid cell below, at the image border or over invalid cells, gives
// no evidence: an object cut by the image's bottom edge stays).
bool supported(const Context& c, const std::vector<int>& cells) {
  constexpr int kLookPx = 16;
  const Grid& g = c.g;
  const int label = (*c.label)[size_t(cells.front())];
  int c0 = INT32_MAX, c1 = -1;
  std::vector<int> bottom(size_t(g.cols), -1);
  Grid::RowTracker rt{g};
  for (int i : cells) {
    rt.at(i);
    const int col = i - rt.start;
    bottom[size_t(col)] = std::max(bottom[size_t(col)], i);  // same column: the larger index is lower
    c0 = std::min(c0, col), c1 = std::max(c1, col);
  }
  const int look = std::max(1, kLookPx / g.step);
  int farther = 0, nearer = 0;
  for (int col = c0; col <= c1; ++col) {
    const int i = bottom[size_t(col)];
    if (i < 0) continue;
    const int r = g.row(i);
    const double zb = double(g.X[size_t(i)][2]);
    const double bound = c.o.cluster_step_mm + c.o.cluster_step_sigmas * g.sigma_z(zb, c.sd);
    for (int rr = r + 1; rr < std::min(g.rows, r + 1 + look); ++rr) {
      const size_t j = size_t(rr) * size_t(g.cols) + size_t(col);
      if (g.cls[j] == kInvalid || (*c.label)[j] == label) continue;
      if (double(g.X[j][2]) - zb > bound) ++farther;
      else ++nearer;
      break;
    }
  }
  return !(farther > nearer && 2 * farther > c1 - c0 + 1);
}

}  // namespace binocle::obstacles::detail
