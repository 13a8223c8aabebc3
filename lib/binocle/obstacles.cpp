#include "binocle/obstacles.hpp"
#include "binocle/stats.hpp"
#include "binocle/fit.hpp"
#include "binocle/union_find.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include <opencv2/imgproc.hpp>

#include "binocle/depth_model.hpp"
#include "binocle/error.hpp"

namespace binocle::obstacles {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kDeg = 180.0 / M_PI;

enum Cls : uint8_t { kInvalid = 0, kFloor = 1, kObstacle = 2, kNegative = 3, kMissing = 4, kOther = 5 };

json num_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

// Least-squares plane through points (PCA), oriented like `toward`.
std::optional<Plane> fit_plane(const std::vector<cv::Vec3d>& pts, const cv::Vec3d& toward) {
  const auto f = fit_plane_pca(pts);
  if (!f) return std::nullopt;
  const cv::Vec3d n = f->normal.dot(toward) < 0 ? -f->normal : f->normal;
  return Plane{n, n.dot(f->centroid)};
}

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
Workspace& workspace() {
  static thread_local Workspace w;
  return w;
}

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

// 8-bit BGR (a view when it already is).
cv::Mat to_bgr8(const cv::Mat& image) {
  cv::Mat img8, out;
  if (image.depth() == CV_8U) img8 = image;
  else image.convertTo(img8, CV_8U, image.depth() == CV_16U ? 1.0 / 256 : 1.0);
  if (img8.channels() == 1) cv::cvtColor(img8, out, cv::COLOR_GRAY2BGR);
  else if (img8.channels() == 4) cv::cvtColor(img8, out, cv::COLOR_BGRA2BGR);
  else out = img8;
  return out;
}

// Colour step at the pixel boundary x - 0.5 of row v: the sum over channels of
// |mean(I[x, x+h)) - mean(I[x-h, x))|, averaged over rows v-1..v+1; -1 where a window leaves the image.
double colour_step(const cv::Mat& img, int v, int x, int h) {
  if (x - h < 0 || x + h > img.cols) return -1;
  double s = 0;
  int n = 0;
  for (int vv = std::max(0, v - 1); vv <= std::min(img.rows - 1, v + 1); ++vv, ++n) {
    const cv::Vec3b* row = img.ptr<cv::Vec3b>(vv);
    int d[3] = {0, 0, 0};
    for (int k = 0; k < h; ++k)
      for (int ch = 0; ch < 3; ++ch) d[ch] += int(row[x + k][ch]) - int(row[x - 1 - k][ch]);
    s += double(std::abs(d[0]) + std::abs(d[1]) + std::abs(d[2])) / h;
  }
  return n > 0 ? s / n : -1;
}

// Sub-pixel position (px, pixel centres at integers) of a box-filtered step from the colour a
// (left) to c (right) in row v, scanning from pixel x: the first pixel k whose share of a,
// t = (I - c).(a - c) / |a - c|^2, is below 1 - kPure lies at k - 0.5 + t. NaN where a and c are too
// alike or no pixel within 5 departs from a.
double step_position(const cv::Mat& img, int v, int x, const cv::Vec3d& a, const cv::Vec3d& c) {
  constexpr double kMinContrast2 = 300;  // |a - c|^2, grey levels^2 summed over channels
  constexpr double kPure = 0.1;
  const cv::Vec3d ac = a - c;
  const double ac2 = ac.dot(ac);
  if (ac2 < kMinContrast2 || v < 0 || v >= img.rows) return std::numeric_limits<double>::quiet_NaN();
  const cv::Vec3b* row = img.ptr<cv::Vec3b>(v);
  for (int k = std::max(0, x); k < std::min(img.cols, x + 5); ++k) {
    const double t = (cv::Vec3d(row[k]) - c).dot(ac) / ac2;
    if (t < 1 - kPure) return k - 0.5 + std::clamp(t, 0.0, 1.0);
  }
  return std::numeric_limits<double>::quiet_NaN();
}

cv::Vec3d mean_colour(const cv::Mat& img, int v, int x0, int x1) {
  cv::Vec3d s(0, 0, 0);
  for (int x = x0; x <= x1; ++x) s += cv::Vec3d(img.at<cv::Vec3b>(v, x));
  return s * (1.0 / (x1 - x0 + 1));
}

// The boundary x in [xlo, xhi] (between pixels x - 1 and x) with the strongest colour step of at
// least min_step; x0 when there is none.
int snap_edge(const cv::Mat& img, int v, int xlo, int xhi, int x0, int h, double min_step) {
  int best = x0;
  double best_s = min_step;
  for (int x = xlo; x <= xhi; ++x) {
    const double sc = colour_step(img, v, x, h);
    if (sc > best_s) best_s = sc, best = x;
  }
  return best;
}

// The outermost point of a silhouette edge: e[k] its lateral position (mm) in row v[k] (px).
// Around each row a line e = a + b v is fitted over `window` rows (shifted to stay inside the
// rows; one fit per kStride rows) robustly: the median of the slopes of row pairs half a window
// apart, the median intercept, then Tukey-weighted least squares (scale: the residuals' MAD, at
// least kMinScale, mm).
// The extreme is over the fitted values at the rows that are inliers of their window's line, so
// a run of rows shorter than half a window with stray edges does not set it, while a corner seen
// in a single row, with the edge receding linearly below it, does. sign: +1 max, -1 min (returns
// the extreme of sign * e). running_lines: the fitted value and inlier flag of every row (min_scale
// in e's unit).
void running_lines(const std::vector<double>& v, const std::vector<double>& e, int window, double min_scale,
                   std::vector<double>& fits, std::vector<char>& inliers) {
  constexpr double kTukey = 4.685, kInlier = 2.5;
  constexpr int kStride = 4;  // rows sharing one window
  const int n = int(e.size());
  const int w = std::min(n, std::max(1, window));
  fits.assign(size_t(n), 0.0);
  inliers.assign(size_t(n), 0);
  std::vector<double> tmp;
  int last_a = -1;
  double a = 0, b = 0, scale = min_scale;
  for (int k = 0; k < n; ++k) {
    const int kc = std::min(n - 1, (k / kStride) * kStride + kStride / 2);
    const int s0 = std::clamp(kc - w / 2, 0, n - w);
    if (s0 != last_a) {
      last_a = s0;
      const int h = std::max(1, w / 2);
      tmp.clear();
      for (int i = s0; i + h < s0 + w; ++i)
        if (v[size_t(i + h)] != v[size_t(i)]) tmp.push_back((e[size_t(i + h)] - e[size_t(i)]) / (v[size_t(i + h)] - v[size_t(i)]));
      b = tmp.empty() ? 0.0 : upper_median_inplace(tmp);
      tmp.clear();
      for (int i = s0; i < s0 + w; ++i) tmp.push_back(e[size_t(i)] - b * v[size_t(i)]);
      a = upper_median_inplace(tmp);
      for (int it = 0; it < 3; ++it) {
        tmp.clear();
        for (int i = s0; i < s0 + w; ++i) tmp.push_back(std::abs(e[size_t(i)] - a - b * v[size_t(i)]));
        scale = std::max(min_scale, kMadToSigma * upper_median_inplace(tmp));
        LineSums ls;
        for (int i = s0; i < s0 + w; ++i) {
          const double r = (e[size_t(i)] - a - b * v[size_t(i)]) / (kTukey * scale);
          const double wi = std::abs(r) < 1 ? (1 - r * r) * (1 - r * r) : 0.0;
          ls.add(v[size_t(i)] - v[size_t(s0)], e[size_t(i)], wi);
        }
        if (ls.n <= 0) break;
        if (ls.det() > 1e-9 * ls.n * ls.n) {
          b = ls.slope();
          a = ls.intercept(b) - b * v[size_t(s0)];
        } else {
          b = 0, a = ls.sy / ls.n;
        }
      }
    }
    fits[size_t(k)] = a + b * v[size_t(k)];
    inliers[size_t(k)] = std::abs(e[size_t(k)] - fits[size_t(k)]) <= kInlier * scale;
  }
}

double edge_extreme(const std::vector<double>& v, const std::vector<double>& e, int window, int sign) {
  constexpr double kMinScale = 0.75;  // mm
  std::vector<double> fits;
  std::vector<char> inliers;
  running_lines(v, e, window, kMinScale, fits, inliers);
  double best = -kInf;
  for (size_t k = 0; k < e.size(); ++k)
    if (inliers[k]) best = std::max(best, sign * fits[k]);
  return std::isfinite(best) ? best : sign * quantile(e, 0.5);
}

// Solves the symmetric positive definite A x = b1 and A y = b2 (A's upper triangle) by Cholesky;
// false when A is singular to working precision.
bool solve_sym3(const double (&A)[3][3], const double (&b1)[3], const double (&b2)[3], double (&x)[3],
                double (&y)[3]) {
  Eigen::Matrix3d M;
  Eigen::Matrix<double, 3, 2> b;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) M(r, c) = A[std::min(r, c)][std::max(r, c)];
    b(r, 0) = b1[r], b(r, 1) = b2[r];
  }
  const auto s = solve_spd(M, b);
  if (!s) return false;
  for (int r = 0; r < 3; ++r) x[r] = (*s)(r, 0), y[r] = (*s)(r, 1);
  return true;
}

// Width: the lateral extent (floor frame) between the cluster's silhouette edges. Each row's
// leftmost and rightmost cells are its edges. The matcher's disparity is wrong in the few pixels at
// a depth edge (the census window straddles it: the nearer surface is fattened outward, a receding
// side face is flattened), so each edge is rebuilt from what is reliable:
// - where: the left image's colour step within +-width_snap_px of the disparity edge (outward up to
//   width_snap_occluded_px at a left edge, where a receding side face may be missing altogether);
// - lateral position: a plane lat(u, v) of the cells' own lateral positions, fitted to the cells
//   kSkip..kSkip+kInward inward of the edge (past the contaminated ones) in the rows within +-kRows
//   and extrapolated to the boundary (exact for a front face, and a side face running along the
//   view keeps its lateral position whatever its depth noise);
// - at a left edge with an occlusion band (invalid cells, then a farther background): the
//   background's last visible pixel xb puts the occluding contour at u_R = xb + 0.5 - d_bg in the
//   right image, so the silhouette at ub has disparity ub - u_R (a triangulated contour: a side face
//   seen edge-on by the right camera gets its far corner's depth). Used where the matcher lost the
//   face's outer part (the edge cell >= kLost px inside the silhouette), when it is farther than
//   the plane's and within the ordering limit (|dd| <= |du| on a surface both cameras see).
//   With the right image the contour is measured in both images instead (the band's boundary is
//   whole-pixel and biased by the matcher by ~1 px): in the right one at the outermost clear step
//   within kRightSearch px of the band's estimate, in each to sub-pixel (step_position, from the
//   background's colour toward the face's, the same surface in both views), and both contours are
//   smoothed over rows by running lines before triangulating (single rows are a pixel off, mostly
//   outward).
// The extremes over rows come from robust lines over `width_edge_rows` rows (edge_extreme): a
// box's silhouette edge is a straight line per face edge, so a run of stray rows shorter than half
// the window does not set the width, while a corner seen in one row (a top face's) does.
double silhouette_width(const Context& c, const std::vector<int>& cells, int label, int v0, int v1) {
  constexpr int kSkip = 2, kInward = 6, kRows = 3, kStepHalf = 3;
  constexpr double kMinStep = 20;  // grey levels, summed over the 3 channels
  constexpr double kOuterStep = 0.5;  // past a band, an outer step this fraction of the strongest wins
  constexpr double kLost = 4;         // px: the band's contour only where this much face is lost
  constexpr double kContourScale = 0.15;  // px: the contours' running lines' smallest scale
  constexpr int kRightSearch = 3;     // px: the right image's contour within this of the band's
  constexpr double kMargin = 16;   // px: the occlusion constraint needs both contours this far inside
                                   // the right image (the matcher's border columns are invalid)
  const Grid& g = c.g;
  const Options& o = c.o;
  const FloorFrame ff(c.floor ? c.floor->n : cv::Vec3d(0, 1, 0));
  const int r0 = v0 / g.step, nrows = (v1 - v0) / g.step + 1;
  std::vector<int> lo(size_t(nrows), INT32_MAX), hi(size_t(nrows), -1);
  // A left edge's occluding contour in both images (px), for smoothing over rows.
  struct Contour {
    double v, ul, ur, dplane, dbg, pd0, lost_px, plane_lat;
  };
  std::vector<Contour> contours;
  // The lateral position of a left edge at u (px) with the contour's disparity d: accepted where the
  // matcher lost kLost px of the face or more, farther than the plane, nearer than the background
  // and within the ordering limit (|dd| <= |du| on a surface both cameras see); else the plane's.
  auto contour_lat = [&](const Contour& ct, double u, double d) {
    if (!(ct.lost_px >= kLost && d < ct.dplane && d > ct.dbg && d >= ct.pd0 - ct.lost_px - 1)) return ct.plane_lat;
    const double z = c.to_depth(d);
    if (!std::isfinite(z) || z <= 0) return kNaN;
    return cv::Vec3d((u - g.cx) / g.f * z, (ct.v - g.cy) / g.f * z, z).dot(ff.right);
  };
  {
    // A row's extremes in registers until the row changes (cells come mostly in increasing order).
    const int cols = g.cols;
    int row = -1, start = 0, end = 0, rlo = INT32_MAX, rhi = -1;
    auto flush = [&] {
      if (row < 0) return;
      lo[size_t(row)] = std::min(lo[size_t(row)], rlo);
      hi[size_t(row)] = std::max(hi[size_t(row)], rhi);
    };
    for (const int i : cells) {
      if (i < start || i >= end) {
        flush();
        const int r = g.row(i);
        row = r - r0, start = r * cols, end = start + cols, rlo = INT32_MAX, rhi = -1;
      }
      rlo = std::min(rlo, i - start);
      rhi = std::max(rhi, i - start);
    }
    flush();
  }
  auto member = [&](int row, int col) {
    if (col < 0 || col >= g.cols) return false;
    const size_t j = size_t(row) * size_t(g.cols) + size_t(col);
    return c.label ? (*c.label)[j] == label : g.cls[j] == kObstacle;
  };
  // Each row's sums over the cells kSkip..kSkip+kInward inward of its edge, u = cc - (the row's edge
  // cell), once per row and side: every edge fit below combines the 2 kRows + 1 rows around it.
  struct Moments {
    int n = 0, su = 0, suu = 0;
    double sd = 0, sud = 0, sl = 0, sul = 0;
  };
  std::vector<Moments> moments[2];
  for (int side = 0; side < 2; ++side) {
    const int dir = side == 0 ? +1 : -1;
    moments[side].assign(size_t(nrows), Moments{});
    for (int rr = 0; rr < nrows; ++rr) {
      if (hi[size_t(rr)] < 0) continue;
      const int ec = dir > 0 ? lo[size_t(rr)] : hi[size_t(rr)];
      Moments& m = moments[side][size_t(rr)];
      for (int k = kSkip; k <= kSkip + kInward; ++k) {
        const int cc = ec + dir * k;
        if (!member(r0 + rr, cc)) continue;
        const size_t j = size_t(r0 + rr) * size_t(g.cols) + size_t(cc);
        const int u = dir * k;
        const double d = g.disp[j], lat = cv::Vec3d(g.X[j]).dot(ff.right);
        m.n += 1, m.su += u, m.suu += u * u;
        m.sd += d, m.sud += u * d, m.sl += lat, m.sul += u * lat;
      }
    }
  }
  // Lateral position of row r's edge (r relative to r0); dir = +1 (left edge: inward is +u) or -1.
  auto edge = [&](int r, int dir) {
    const int col = dir > 0 ? lo[size_t(r)] : hi[size_t(r)];
    // Least squares d = a + b du + e dv and lat = a' + b' du + e' dv (du in cells from the edge cell,
    // du = u + off with off = the row's edge cell - this row's).
    long n = 0, s1 = 0, s2 = 0, s11 = 0, s12 = 0, s22 = 0;
    double rhs_d[3] = {}, rhs_lat[3] = {};
    for (int dr = -kRows; dr <= kRows; ++dr) {
      const int rr = r + dr;
      if (rr < 0 || rr >= nrows || hi[size_t(rr)] < 0) continue;
      const Moments& m = moments[dir > 0 ? 0 : 1][size_t(rr)];
      if (m.n == 0) continue;
      const long off = (dir > 0 ? lo[size_t(rr)] : hi[size_t(rr)]) - col;
      const long sdu = m.su + off * m.n;
      n += m.n, s1 += sdu, s2 += long(dr) * m.n;
      s11 += m.suu + 2 * off * m.su + off * off * m.n, s12 += long(dr) * sdu, s22 += long(dr) * dr * m.n;
      rhs_d[0] += m.sd, rhs_d[1] += m.sud + double(off) * m.sd, rhs_d[2] += dr * m.sd;
      rhs_lat[0] += m.sl, rhs_lat[1] += m.sul + double(off) * m.sl, rhs_lat[2] += dr * m.sl;
    }
    const double A[3][3] = {{double(n), double(s1), double(s2)}, {0, double(s11), double(s12)}, {0, 0, double(s22)}};
    double pd[3], pl[3];
    if (n < 8 || !solve_sym3(A, rhs_d, rhs_lat, pd, pl)) return kNaN;
    const int v = (r0 + r) * g.step;
    const size_t row = size_t(r0 + r) * size_t(g.cols);
    // The occlusion band left of a left edge: invalid cells, then the background's last visible one.
    int xb = -1;
    double dbg = 0;
    if (dir > 0 && o.width_occlusion) {
      int cc = col - 1;
      while (cc >= 0 && g.disp[row + size_t(cc)] <= 0 && (col - cc) * g.step < pd[0] + 2) --cc;
      if (cc >= 2 && col - cc >= 2 && g.disp[row + size_t(cc)] > 0 && g.disp[row + size_t(cc - 1)] > 0 &&
          g.disp[row + size_t(cc - 2)] > 0) {
        const float a = g.disp[row + size_t(cc)], b1 = g.disp[row + size_t(cc - 1)], b2 = g.disp[row + size_t(cc - 2)];
        dbg = std::max(std::min(a, b1), std::min(std::max(a, b1), b2));  // median of 3
        const int x = cc * g.step + g.step - 1;
        if (dbg < pd[0] - 2 && x + 0.5 - dbg > kMargin && col * g.step - pd[0] > kMargin) xb = x;
      }
    }
    // The silhouette boundary ub (px, between pixels), snapped to the colour step.
    const int b0 = dir > 0 ? col * g.step : (col + 1) * g.step;
    int b = b0;
    if (!c.image.empty() && o.width_snap_px > 0) {
      const int out = dir > 0 ? std::max(o.width_snap_px, o.width_snap_occluded_px) : o.width_snap_px;
      int xlo = dir > 0 ? b0 - out : b0 - o.width_snap_px, xhi = dir > 0 ? b0 + o.width_snap_px : b0 + out;
      if (xb >= 0) xlo = std::max(xlo, xb + 1);
      b = snap_edge(c.image, v, xlo, xhi, b0, kStepHalf, kMinStep);
      // Past an occlusion band the silhouette is the outermost clear step (a side face's inner
      // corner, often the stronger one, lies inward of it). Without the right image only where the
      // snap moved the edge: the band's whole-pixel depth is tuned to that (this rule at every band
      // row measured far_box +7.69 %, seed 7).
      const double sb = colour_step(c.image, v, b, kStepHalf);
      if (xb >= 0 && (c.right.empty() ? b != b0 : sb >= kMinStep)) {
        for (int x = xlo; x < b; ++x)
          if (colour_step(c.image, v, x, kStepHalf) >= std::max(kMinStep, kOuterStep * sb)) {
            b = x;
            break;
          }
      }
    }
    const double ub = b - 0.5;
    const double du = (ub + 0.5 * dir * g.step - col * g.step) / g.step;  // from the edge cell's centre
    const double dplane = pd[0] + pd[1] * du;
    double uc = ub;  // the occluding contour in the left image
    bool stereo = false;
    double docc = xb >= 0 ? ub - (xb + 0.5 - dbg) : kInf;
    // With the right image: the contour there is its colour step near the band's estimate, both
    // contours to sub-pixel (the band's boundary is whole-pixel and biased by the matcher).
    if (xb >= 0 && !c.right.empty() && colour_step(c.image, v, b, kStepHalf) >= kMinStep) {
      const double ur0 = xb + 0.5 - dbg;
      const int xc = int(std::lround(ur0 + 0.5));
      const int rlo = xc - kRightSearch, rhi = std::min(xc + kRightSearch, int(std::floor(ub - dbg + 0.5)));
      int br = snap_edge(c.right, v, rlo, rhi, -1, kStepHalf, kMinStep);
      if (br >= 0) {
        const double sb = colour_step(c.right, v, br, kStepHalf);
        for (int x = rlo; x < br; ++x)
          if (colour_step(c.right, v, x, kStepHalf) >= std::max(kMinStep, kOuterStep * sb)) {
            br = x;
            break;
          }
        // Each step from its own background to the face's colour just inside the left image's
        // silhouette (the same surface in both views). The snapped boundaries may be a pixel off:
        // the background from 3-4 px out, the face from 2 px in, the step scanned from 2 px out.
        if (b >= 4 && b + 2 < c.image.cols && br >= 4) {
          const cv::Vec3d face = mean_colour(c.image, v, b + 2, b + 2);
          const double ul = step_position(c.image, v, b - 2, mean_colour(c.image, v, b - 4, b - 3), face);
          const double ur = step_position(c.right, v, br - 2, mean_colour(c.right, v, br - 4, br - 3), face);
          if (std::isfinite(ul) && std::isfinite(ur)) {
            uc = ul;
            docc = ul - ur;
            stereo = true;
          }
        }
      }
    }
    const double lost_px = col * g.step - ub;
    const double plane_lat = pl[0] + pl[1] * du;
    const Contour ct{double(v), uc, uc - docc, dplane, dbg, pd[0], lost_px, plane_lat};
    if (stereo) {
      contours.push_back(ct);
      return plane_lat;  // replaced once both contours are smoothed over rows
    }
    // Only where the matcher lost the face's outer part (its edge cell kLost px or more inside the
    // silhouette): where it kept it, the plane is better than the band's whole-pixel boundary.
    return contour_lat(ct, uc, docc);
  };
  std::vector<double> L, R, V;
  std::vector<int> contour_row;  // index into L of each entry of `contours`, -1 = dropped
  for (int r = 0; r < nrows; ++r) {
    if (hi[size_t(r)] < 0) continue;
    const size_t nc = contours.size();
    const double l = edge(r, +1), rr = edge(r, -1);
    const bool keep = std::isfinite(l) && std::isfinite(rr);
    if (contours.size() > nc) contour_row.push_back(keep ? int(L.size()) : -1);
    if (keep) L.push_back(l), R.push_back(rr), V.push_back((r0 + r) * g.step);
  }
  // The stereo contours: each image's occluding contour is a straight line over rows (a vertical
  // box edge, rectified), so both are smoothed with robust running lines before triangulating.
  {
    std::vector<double> cv_, cl, cr, fl, fr;
    std::vector<char> il, ir;
    std::vector<size_t> at;
    for (size_t k = 0; k < contours.size(); ++k)
      if (contour_row[k] >= 0) {
        at.push_back(k);
        cv_.push_back(V[size_t(contour_row[k])]);
        cl.push_back(contours[k].ul);
        cr.push_back(contours[k].ur);
      }
    if (!at.empty()) {
      running_lines(cv_, cl, o.width_edge_rows, kContourScale, fl, il);
      running_lines(cv_, cr, o.width_edge_rows, kContourScale, fr, ir);
      for (size_t m = 0; m < at.size(); ++m) {
        const Contour& ct = contours[at[m]];
        const double lat = contour_lat(ct, fl[m], fl[m] - fr[m]);
        if (std::isfinite(lat)) L[size_t(contour_row[at[m]])] = lat;
      }
    }
  }
  if (L.empty()) return 0.0;
  const double lmin = -edge_extreme(V, L, o.width_edge_rows, -1), rmax = edge_extreme(V, R, o.width_edge_rows, +1);
  return std::max(0.0, rmax - lmin);
}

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

// Where the ray of cell i meets the floor (or nullopt when it looks above the horizon).
std::optional<cv::Vec3d> floor_hit(const Grid& g, const Plane& p, int i) {
  const cv::Vec3d r = g.ray(i);
  const double nr = p.n.dot(r);
  if (nr <= 1e-9) return std::nullopt;
  return r * (p.d / nr);
}

// Hole evidence (classify marks kNegative): a point deeper below the floor than its band and
// min(negative_depth_mm, negative_sigmas x its own height noise). With hole_median_rows, a mark stays
// only where the median of that margin over the +-rows valid cells of its column is positive too,
// i.e. where more than half of them are marked: an isolated noisy floor point or a one-row mismatch
// streak is not evidence, the step at a hole's lip stays where it is. Decided on the marks as
// classified, then cleared together.
void confirm_holes_by_column(Grid& g, int rows_half, std::vector<int>& cleared) {
  cleared.clear();
  const size_t n = g.cls.size();
  for (size_t i = 0; i < n; ++i) {
    if (g.cls[i] != kNegative) continue;
    const int row = g.row(int(i)), col = int(i) - row * g.cols;
    int valid = 0, marked = 0;
    for (int rr = std::max(0, row - rows_half); rr <= std::min(g.rows - 1, row + rows_half); ++rr) {
      const uint8_t c = g.cls[size_t(rr * g.cols + col)];
      valid += c != kInvalid;
      marked += c == kNegative;
    }
    if (valid < rows_half + 1 || 2 * marked <= valid) cleared.push_back(int(i));
  }
  for (int i : cleared) g.cls[size_t(i)] = kOther;
}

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

}  // namespace

json Plane::to_json() const { return json{{"normal", {n[0], n[1], n[2]}}, {"d_mm", d}}; }

json Obstacle::to_json() const {
  return json{{"id", id},
              {"kind", kind},
              {"bbox", {bbox.x, bbox.y, bbox.width, bbox.height}},
              {"centroid_mm", {centroid_mm[0], centroid_mm[1], centroid_mm[2]}},
              {"distance_mm", distance_mm},
              {"range_mm", range_mm},
              {"bearing_deg", bearing_deg},
              {"width_mm", width_mm},
              {"height_mm", height_mm},
              {"points", points},
              {"confidence", confidence},
              {"distance_sigma_mm", num_or_null(distance_sigma_mm)},
              {"width_sigma_mm", num_or_null(width_sigma_mm)},
              {"height_sigma_mm", num_or_null(height_sigma_mm)}};
}

json RangeProfile::to_json() const {
  json r = json::array();
  for (double v : range_mm) r.push_back(num_or_null(v));
  return json{{"start_deg", start_deg}, {"bin_deg", bin_deg}, {"range_mm", r}};
}

bool Options::validate(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (method != "clusters" && method != "layers") return fail("method must be clusters or layers");
  if (step_px < 1 || step_px > 16) return fail("step_px must be in 1..16");
  if (!(min_disparity_px >= 0)) return fail("min_disparity_px must be >= 0");
  if (!(min_range_mm >= 0 && max_range_mm > min_range_mm)) return fail("max_range_mm must exceed min_range_mm >= 0");
  if (!(disparity_noise_px >= 0)) return fail("disparity_noise_px must be >= 0");
  if (!(floor_tolerance_mm > 0)) return fail("floor_tolerance_mm must be > 0");
  if (!(floor_max_tilt_deg > 0 && floor_max_tilt_deg < 90)) return fail("floor_max_tilt_deg must be in (0, 90)");
  if (!(floor_max_height_ratio >= 1)) return fail("floor_max_height_ratio must be >= 1");
  if (floor_score != "band" && floor_score != "disparity") return fail("floor_score must be band or disparity");
  if (ransac_iterations < 1 || ransac_samples < 3) return fail("ransac_iterations >= 1 and ransac_samples >= 3");
  if (!(min_floor_fraction >= 0 && min_floor_fraction <= 1)) return fail("min_floor_fraction must be in [0, 1]");
  if (!(min_obstacle_height_mm >= 0 && max_obstacle_height_mm > min_obstacle_height_mm))
    return fail("max_obstacle_height_mm must exceed min_obstacle_height_mm >= 0");
  if (!(cluster_step_mm >= 0 && cluster_step_sigmas >= 0)) return fail("cluster_step_mm and cluster_step_sigmas must be >= 0");
  if (min_points < 1) return fail("min_points must be >= 1");
  if (!(merge_gap_mm >= 0)) return fail("merge_gap_mm must be >= 0");
  if (!(near_quantile >= 0.5 && near_quantile <= 1)) return fail("near_quantile must be in [0.5, 1]");
  if (width_edge_rows < 1 || width_edge_rows > 101) return fail("width_edge_rows must be in 1..101");
  if (width_snap_px < 0 || width_snap_px > 32) return fail("width_snap_px must be in 0..32");
  if (width_snap_occluded_px < 0 || width_snap_occluded_px > 64) return fail("width_snap_occluded_px must be in 0..64");
  if (!(layer_width_px > 0)) return fail("layer_width_px must be > 0");
  if (erode_px < 0) return fail("erode_px must be >= 0");
  if (!(min_area_px >= 0 && max_area_px > min_area_px)) return fail("max_area_px must exceed min_area_px >= 0");
  if (!(negative_depth_mm > 0)) return fail("negative_depth_mm must be > 0");
  if (!(negative_sigmas >= 0)) return fail("negative_sigmas must be >= 0");
  if (hole_median_rows < 0 || hole_median_rows > 31) return fail("hole_median_rows must be in 0..31");
  if (!(hole_edge_quantile >= 0 && hole_edge_quantile <= 1)) return fail("hole_edge_quantile must be in [0, 1]");
  if (!(profile_bin_deg > 0 && profile_bin_deg <= 45)) return fail("profile_bin_deg must be in (0, 45]");
  if (!(grid_cell_mm > 0 && grid_width_mm >= grid_cell_mm && grid_depth_mm >= grid_cell_mm))
    return fail("grid_cell_mm must be > 0 and not exceed grid_width_mm, grid_depth_mm");
  if (grid_width_mm / grid_cell_mm * grid_depth_mm / grid_cell_mm > 4e7) return fail("grid_cell_mm too small: grid over 40M cells");
  return true;
}

json Options::to_json() const { return json(*this); }

json Result::to_json() const {
  json obs = json::array();
  for (const auto& o : obstacles) obs.push_back(o.to_json());
  json fl = nullptr;
  if (floor) {
    fl = floor->to_json();
    fl["source"] = floor_source;
    fl["points"] = floor_points;
  }
  return json{{"floor", fl},
              {"valid_points", valid_points},
              {"disparity_sigma_px", disparity_sigma_px},
              {"disparity_sigma_source", disparity_sigma_source},
              {"obstacles", obs},
              {"profile", profile.to_json()}};
}

DepthFunction load_depth_function(const fs::path& path) {
  const DepthModel model = load_depth_model(path);  // throws bad_input naming the file and key
  return [model](double d) { return model.distance_mm(d); };
}

std::optional<Plane> floor_from_mount(const Rig& rig) {
  if (!rig.mount_height_mm || *rig.mount_height_mm <= 0) return std::nullopt;
  const double p = rig.mount_pitch_deg.value_or(0.0) / kDeg;
  cv::Vec3d n(0, std::cos(p), std::sin(p));  // world down in the raw left camera frame
  if (!rig.R1.empty()) {
    cv::Mat r1;
    rig.R1.convertTo(r1, CV_64F);
    n = cv::Matx33d(r1.ptr<double>()) * n;
  }
  return Plane{n * (1.0 / cv::norm(n)), *rig.mount_height_mm};
}

void check_inputs(const cv::Mat& disparity, const Rig& rig, const std::string& disparity_name,
                  const std::string& rig_name) {
  if (rig.Q.empty() || rig.Q.rows != 4 || rig.Q.cols != 4)
    throw_bad_input(rig_name, "rig has no rectification Q (calibrate it with binocle-calibrate stereo, or rectify the pair with binocle-rectify first)");
  if (disparity.empty()) throw_bad_input(disparity_name, "empty disparity map");
  if (disparity.channels() != 1) throw_bad_input(disparity_name, "disparity must have one channel");
  if (disparity.size() != rig.image_size)
    throw_bad_input(disparity_name, "disparity is " + std::to_string(disparity.cols) + "x" +
                                        std::to_string(disparity.rows) + " but " + rig_name + " says " +
                                        std::to_string(rig.image_size.width) + "x" +
                                        std::to_string(rig.image_size.height) +
                                        " (compute disparity on images rectified with this rig)");
}

Result detect(const cv::Mat& disparity_in, const Rig& rig, const Options& o, const DepthFunction& depth,
              const cv::Mat& left_image, const cv::Mat& right_image) {
  std::string why;
  if (!o.validate(&why)) throw Error(ExitCode::usage, "bad options: " + why);
  check_inputs(disparity_in, rig, "", "");
  cv::Mat disparity = disparity_in;
  if (disparity.type() != CV_32F) disparity_in.convertTo(disparity, CV_32F);
  cv::Mat q;
  rig.Q.convertTo(q, CV_64F);

  Workspace& ws = workspace();
  Grid& g = ws.g;
  g.step = o.step_px;
  g.cols = (disparity.cols + g.step - 1) / g.step;
  g.rows = (disparity.rows + g.step - 1) / g.step;
  g.inv_cols = 1.0 / g.cols;
  g.f = q.at<double>(2, 3);
  g.cx = -q.at<double>(0, 3);
  g.cy = -q.at<double>(1, 3);
  g.q32 = q.at<double>(3, 2);
  // Q33 = (cx1 - cx2)/Tx: fold it into the disparity, so Z = f / (q32 * d').
  g.doff = std::abs(g.q32) > 0 ? q.at<double>(3, 3) / g.q32 : 0.0;
  if (g.q32 < 0) g.q32 = -g.q32;  // B > 0 whichever way T points (disparity is x_l - x_r >= 0)
  const size_t n = size_t(g.cols) * size_t(g.rows);
  g.X.resize(n);  // read at valid cells only (and by the clustering's bounds, used at obstacles)
  g.disp.assign(n, 0.f);
  g.cls.assign(n, kInvalid);

  Context ctx{o, g, depth, std::nullopt, nullptr, {}, {}};
  if (!left_image.empty() && left_image.size() == disparity.size() && o.width_snap_px > 0) {
    ctx.image = to_bgr8(left_image);
    if (o.width_occlusion && !right_image.empty() && right_image.size() == disparity.size())
      ctx.right = to_bgr8(right_image);
  }
  const double inv_f = 1.0 / g.f;
  Result res;
  std::vector<int>& valid = ws.valid;
  valid.resize(n);
  // Locals: the class stores (bytes) could alias the grid's and options' fields, reloaded per pixel.
  const int cols = g.cols, step = g.step;
  const double q32 = g.q32, doff = g.doff, f = g.f, cx = g.cx, min_disp = o.min_disparity_px,
               min_range = o.min_range_mm, max_range = o.max_range_mm;
  float* const disp_out = g.disp.data();
  cv::Vec3f* const X_out = g.X.data();
  uint8_t* const cls_out = g.cls.data();
  int* const valid_out = valid.data();
  size_t n_valid = 0;
  ws.zrow.resize(size_t(cols));
  // Left margin that no matcher can see: below the horizon, every surface on a pixel's ray lies at or
  // in front of the floor, so its disparity is at least the floor's; where that exceeds the column x,
  // the match lies outside the right image and any disparity found there is a guess.
  const std::optional<Plane> margin_prior = o.skip_unmatchable_margin ? floor_from_mount(rig) : std::nullopt;
  auto unmatchable = [&](double x, double yrow) {
    if (!margin_prior) return false;
    const double nr = margin_prior->n[0] * (x - g.cx) * inv_f + margin_prior->n[1] * yrow * inv_f + margin_prior->n[2];
    if (nr <= 1e-9 || margin_prior->d <= 0) return false;  // at or above the horizon
    const double z_floor = margin_prior->d / nr;
    const double d_floor = g.f / (g.q32 * z_floor) - g.doff;
    return x < d_floor;
  };
  for (int r = 0; r < g.rows; ++r) {
    const float* row = disparity.ptr<float>(r * g.step);
    const double yrow = r * g.step - g.cy;
    // The floor's disparity falls faster along a row than x grows, so the unmatchable columns are a
    // prefix of the row: find its end once per row (binary search) instead of testing every pixel.
    int first_matchable = 0;
    if (margin_prior) {
      int lo = 0, hi = g.cols;
      while (lo < hi) {
        const int mid = (lo + hi) / 2;
        if (unmatchable(double(mid * g.step), yrow)) lo = mid + 1;
        else hi = mid;
      }
      first_matchable = lo;
    }
    // Every column's depth first, NaN where the cell is not kept: by the rig's Q in a loop without
    // branches (it vectorizes, and the division is most of the cost), or one depth model call per cell.
    double* const zrow = ws.zrow.data();
    if (depth) {
      for (int cidx = first_matchable; cidx < cols; ++cidx) {
        const float d = row[cidx * step];
        double z = kNaN;
        if (std::isfinite(d) && d > 0 && d >= min_disp) {
          z = depth(double(d));
          if (!(z >= min_range && z <= max_range)) z = kNaN;  // also drops NaN
        }
        zrow[cidx] = z;
      }
    } else {
      for (int cidx = first_matchable; cidx < cols; ++cidx) {
        const double dd = row[cidx * step];
        const double w = q32 * (dd + doff);
        const double z = f / w;  // kept only where w > 0 (a conditional division would not vectorize)
        const bool keep = std::isfinite(dd) & (dd > 0) & (dd >= min_disp) & (w > 0) & (z >= min_range) & (z <= max_range);
        zrow[cidx] = keep ? z : kNaN;
      }
    }
    // Then every cell written, without branches (X is NaN at cells not kept; only kept cells are read).
    for (int cidx = first_matchable; cidx < cols; ++cidx) {
      const size_t i = size_t(r) * size_t(cols) + size_t(cidx);
      const double z = zrow[cidx];
      const bool keep = !std::isnan(z);
      const double zf = z * inv_f;
      disp_out[i] = keep ? row[cidx * step] : 0.f;
      X_out[i] = cv::Vec3f(float((cidx * step - cx) * zf), float(yrow * zf), float(z));
      cls_out[i] = keep ? uint8_t(kOther) : uint8_t(kInvalid);
      valid_out[n_valid] = int(i);
      n_valid += keep;
    }
  }
  valid.resize(n_valid);
  res.valid_points = int(valid.size()) * g.step * g.step;

  // --- floor ---
  const std::optional<Plane> prior = floor_from_mount(rig);
  const cv::Vec3d prior_n = prior ? prior->n : cv::Vec3d(0, 1, 0);
  const double cos_tilt = std::cos(o.floor_max_tilt_deg / kDeg);
  // Inlier band: tol + 3 sigma_Z * tan(grazing) = tol + kb * Z * |n . X| (sigma_Z / Z = Z q32 sd / f).
  const double kb = 3.0 * g.q32 * o.disparity_noise_px / g.f;
  auto band = [&](const Plane& p, const cv::Vec3d& x) {
    return o.floor_tolerance_mm + kb * std::max(1.0, x[2]) * std::abs(p.n.dot(x));
  };
  if (o.remove_floor && valid.size() >= 3) {
    cv::RNG rng(o.seed ? o.seed : 0x9e3779b97f4a7c15ULL);
    std::vector<cv::Vec3d> sample;
    const size_t ns = std::min(valid.size(), size_t(o.ransac_samples));
    sample.reserve(ns);
    for (size_t k = 0; k < ns; ++k) {
      const size_t idx = ns == valid.size() ? k : size_t(rng.uniform(0, int(valid.size())));
      sample.emplace_back(g.X[size_t(valid[idx])]);
    }
    // Scoring runs ransac_iterations x ransac_samples times: flat float arrays, no branches.
    std::vector<float> sx(ns), sy(ns), sz(ns);
    for (size_t k = 0; k < ns; ++k) {
      sx[k] = float(sample[k][0]);
      sy[k] = float(sample[k][1]);
      sz[k] = float(std::max(1.0, sample[k][2]));
    }
    // Hypotheses are scored in disparity, where the matcher's noise is the same at every depth (a
    // band in mm lets far points, whose depth noise grows as Z^2, outvote the near floor): a point
    // at height h over the plane p is off the plane's disparity by f h / (B Z p.d), an inlier within
    // 3 disparity_noise_px.
    const double kd = 3.0 * o.disparity_noise_px * g.q32 / g.f;  // |h| <= kd Z p.d
    auto in_disparity = [&](const Plane& p, const cv::Vec3d& x) {
      return std::abs(p.height_above(x)) <= kd * std::max(1.0, x[2]) * p.d;
    };
    const float kdf = float(kd);
    // Far points (small disparities) fit any plane far below the camera: with the mount prior, the
    // camera height stays within a factor floor_max_height_ratio of the mount's.
    const bool by_disparity = o.floor_score == "disparity";
    auto height_ok = [&](const Plane& p) {
      return !by_disparity || !prior ||
             (p.d <= prior->d * o.floor_max_height_ratio && p.d * o.floor_max_height_ratio >= prior->d);
    };
    const float tol = float(o.floor_tolerance_mm), kbf = float(kb);
    auto score = [&](const Plane& p) {
      const float nx = float(p.n[0]), ny = float(p.n[1]), nz = float(p.n[2]), d = float(p.d);
      const float lim = kdf * d;
      int c = 0;
      if (by_disparity) {
        for (size_t k = 0; k < ns; ++k) {
          const float nd = nx * sx[k] + ny * sy[k] + nz * sz[k];
          c += std::fabs(d - nd) <= lim * sz[k] ? 1 : 0;
        }
      } else {
        for (size_t k = 0; k < ns; ++k) {
          const float nd = nx * sx[k] + ny * sy[k] + nz * sz[k];
          c += std::fabs(d - nd) <= tol + kbf * sz[k] * std::fabs(nd) ? 1 : 0;
        }
      }
      return c;
    };
    auto inlier = [&](const Plane& p, const cv::Vec3d& x) {
      return by_disparity ? in_disparity(p, x) : std::abs(p.height_above(x)) <= band(p, x);
    };
    std::optional<Plane> best;
    int best_score = -1;
    if (prior) {
      best = prior;
      best_score = score(*prior);
    }
    for (int it = 0; it < o.ransac_iterations; ++it) {
      const auto& a = sample[size_t(rng.uniform(0, int(ns)))];
      const auto& b = sample[size_t(rng.uniform(0, int(ns)))];
      const auto& cc = sample[size_t(rng.uniform(0, int(ns)))];
      cv::Vec3d nn = (b - a).cross(cc - a);
      const double len = cv::norm(nn);
      if (len < 1e-9) continue;
      nn *= 1.0 / len;
      if (nn.dot(prior_n) < 0) nn = -nn;
      if (nn.dot(prior_n) < cos_tilt) continue;
      const Plane p{nn, nn.dot(a)};
      if (p.d <= 0) continue;  // the camera must be above the floor
      if (!height_ok(p)) continue;
      const int s = score(p);
      if (s > best_score) {
        best_score = s;
        best = p;
      }
    }
    if (best) {
      for (int round = 0; round < 3; ++round) {
        std::vector<cv::Vec3d> in;
        for (const auto& x : sample)
          if (inlier(*best, x)) in.push_back(x);
        auto refined = fit_plane(in, prior_n);
        if (!refined || refined->d <= 0 || refined->n.dot(prior_n) < cos_tilt || !height_ok(*refined)) break;
        best = refined;
        best_score = int(in.size());
      }
    }
    if (best && best_score >= std::max(3.0, o.min_floor_fraction * double(ns))) {
      ctx.floor = best;
      res.floor_source = "ransac";
      // The disparity noise, measured: the floor inliers' disparity residuals from the plane
      // (linearized, dd/dZ = -f / (B Z^2) by the rig's Q), their robust scale (1.4826 MAD).
      std::vector<double> r;
      for (const auto& x : sample) {
        if (std::abs(best->height_above(x)) > band(*best, x) || x[2] <= 0) continue;
        const double nr = best->n.dot(x) / x[2];  // n . ray
        if (nr <= 1e-9) continue;
        r.push_back((x[2] - best->d / nr) * g.f / (g.q32 * x[2] * x[2]));
      }
      if (r.size() >= 30) {
        res.disparity_sigma_px = mad_sigma(std::move(r));
        res.disparity_sigma_source = "floor";
      }
    } else if (prior) {
      ctx.floor = prior;
      res.floor_source = "mount";
    }
  } else if (o.remove_floor && prior) {
    ctx.floor = prior;
    res.floor_source = "mount";
  }
  res.floor = ctx.floor;
  if (res.disparity_sigma_source != "floor") res.disparity_sigma_px = o.disparity_noise_px;
  ctx.sd = res.disparity_sigma_px;

  // --- classify ---
  int floor_count = 0;
  if (ctx.floor) {
    // Locals: the class stores (bytes) could alias the plane and options, reloaded at every cell.
    const Plane floor = *ctx.floor;
    const double tol = o.floor_tolerance_mm, min_h = o.min_obstacle_height_mm, max_h = o.max_obstacle_height_mm,
                 neg_h = o.negative_depth_mm;
    const bool negative = o.detect_negative;
    // negative_sigmas x a point's height sigma = ks * Z * |n . X| (sigma_h = Z |n . X| q32 sd / f).
    const double ks = o.negative_sigmas * std::abs(g.q32) * ctx.sd / g.f;
    const cv::Vec3f* X = g.X.data();
    uint8_t* cls = g.cls.data();
    for (int i : valid) {
      const cv::Vec3d x(X[size_t(i)]);
      const double h = floor.height_above(x);
      const double b = tol + kb * std::max(1.0, x[2]) * std::abs(floor.n.dot(x));  // band(floor, x)
      if (std::abs(h) <= b) {
        cls[size_t(i)] = kFloor;
        ++floor_count;
      } else if (h > std::max(b, min_h) && h < max_h) {
        cls[size_t(i)] = kObstacle;
      } else if (negative && h < -std::max(b, ks > 0 ? std::min(neg_h, ks * std::max(1.0, x[2]) * std::abs(floor.n.dot(x)))
                                                     : neg_h)) {
        cls[size_t(i)] = kNegative;
      }
    }
    if (negative && o.hole_median_rows > 0) confirm_holes_by_column(g, o.hole_median_rows, ws.cleared);
  } else {
    for (int i : valid) g.cls[size_t(i)] = kObstacle;
  }
  res.floor_points = floor_count * g.step * g.step;
  if (ctx.floor && o.detect_negative && o.missing_floor_is_negative) {
    for (size_t i = 0; i < n; ++i) {
      if (g.cls[i] != kInvalid) continue;
      const auto hit = floor_hit(g, *ctx.floor, int(i));
      if (hit && (*hit)[2] >= o.min_range_mm && (*hit)[2] <= o.max_range_mm) g.cls[i] = kMissing;
    }
  }

  // --- clusters ---
  const int min_cells = std::max(1, o.min_points / (g.step * g.step));
  std::vector<std::vector<int>> pos_clusters, neg_clusters;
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

  // A face seen at a grazing angle (a box's receding side) breaks from its neighbours on depth
  // steps alone: clusters whose image boxes touch and whose floor footprints meet are one object.
  if (o.method == "clusters" && o.merge_gap_mm > 0 && pos_clusters.size() > 1) {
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

  ws.label.assign(n, -1);
  for (size_t k = 0; k < pos_clusters.size(); ++k)
    for (int i : pos_clusters[k]) ws.label[size_t(i)] = int(k);
  ctx.label = &ws.label;

  std::vector<const std::vector<int>*> kept_pos, kept_neg;
  for (const auto& cl : pos_clusters) {
    if (int(cl.size()) < (o.method == "clusters" ? min_cells : 1)) continue;
    if (o.method == "clusters" && o.require_support && ctx.floor && !supported(ctx, cl)) continue;
    Obstacle ob = positive_stats(ctx, cl);
    if (ctx.floor && ob.height_mm < o.min_height_mm) continue;
    res.obstacles.push_back(ob);
    kept_pos.push_back(&cl);
  }
  if (ctx.floor) {
    for (const auto& cl : neg_clusters) {
      if (int(cl.size()) < min_cells) continue;
      Obstacle ob = negative_stats(ctx, cl);
      if (ob.distance_mm <= 0) continue;
      res.obstacles.push_back(ob);
      kept_neg.push_back(&cl);
    }
  }
  std::stable_sort(res.obstacles.begin(), res.obstacles.end(),
                   [](const Obstacle& a, const Obstacle& b) { return a.distance_mm < b.distance_mm; });
  for (size_t k = 0; k < res.obstacles.size(); ++k) res.obstacles[k].id = int(k) + 1;

  // --- polar profile and occupancy grid ---
  const double half_fov = std::atan2(0.5 * disparity.cols, g.f) * kDeg;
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
  return res;
}

cv::Mat draw_overlay(const cv::Mat& image, const cv::Mat& disparity, const Result& result) {
  cv::Mat out;
  if (!image.empty() && image.size() == disparity.size()) {
    out = to_bgr8(image).clone();  // drawn on: never the caller's pixels
  } else {
    cv::Mat d = disparity.clone();
    cv::Mat bad = (d != d) | (d <= 0) | (d == std::numeric_limits<float>::infinity());
    d.setTo(0, bad);
    double mx = 0;
    cv::minMaxLoc(d, nullptr, &mx);
    cv::Mat d8;
    d.convertTo(d8, CV_8U, mx > 0 ? 255.0 / mx : 1.0);
    cv::applyColorMap(d8, out, cv::COLORMAP_JET);
    out.setTo(cv::Scalar(0, 0, 0), bad);
  }
  for (const auto& o : result.obstacles) {
    const cv::Scalar colour = o.kind == "negative" ? cv::Scalar(0, 0, 255) : cv::Scalar(0, 255, 0);
    cv::rectangle(out, o.bbox, colour, 2);
    const std::string label = cv::format("#%d %ld mm", o.id, std::lround(o.distance_mm));
    cv::putText(out, label, {o.bbox.x + 2, std::max(12, o.bbox.y - 4)}, cv::FONT_HERSHEY_SIMPLEX, 0.45, colour, 1,
                cv::LINE_AA);
  }
  return out;
}

}  // namespace binocle::obstacles
