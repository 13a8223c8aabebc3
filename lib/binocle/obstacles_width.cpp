// An obstacle's width between its silhouette edges, rebuilt from the left (and right) image.
#include <algorithm>
#include <cmath>

#include "binocle/fit.hpp"
#include "binocle/obstacles_internal.hpp"
#include "binocle/stats.hpp"

namespace binocle::obstacles::detail {
namespace {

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

}  // namespace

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

}  // namespace binocle::obstacles::detail
