// Stripe ends: the plateau fraction along the stripe, the along-stripe profile, and the laser-off
// image's silhouette edges.
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "binocle/fit.hpp"
#include "binocle/stats.hpp"
#include "binocle/stripes_internal.hpp"

namespace binocle::stripes_detail {
namespace {

// Integrated cross-section of the response at scan position s (column of a horizontal stripe, row
// of a vertical one) over [t - h, t + h], minus the background from the pixels just outside.
double cross_section(const cv::Mat& r, bool horizontal, int s, double t, int h) {
  const int len = horizontal ? r.rows : r.cols, lim = horizontal ? r.cols : r.rows;
  if (s < 0 || s >= lim) return 0;
  auto at = [&](int i) { return double(horizontal ? r.at<uint8_t>(i, s) : r.at<uint8_t>(s, i)); };
  const int c = int(std::lround(t));
  if (c - h - 2 < 0 || c + h + 2 >= len) return 0;
  // The darker side: light of another surface's stripe next to this one must not raise it.
  const double bg = std::min(at(c - h - 1) + at(c - h - 2), at(c + h + 1) + at(c + h + 2)) / 2;
  double sum = 0;
  for (int i = c - h; i <= c + h; ++i) sum += at(i) - bg;
  return sum;
}

// Sub-pixel ends of a stripe from the response (see Stripe::end_lo).
void locate_ends(const cv::Mat& r, Stripe& st) {
  const auto& P = st.points;
  if (P.size() < 8) return;
  auto key = [&](const StripePoint& p) { return st.horizontal ? p.u : p.v; };
  auto val = [&](const StripePoint& p) { return st.horizontal ? p.v : p.u; };
  double w = 0;
  for (const auto& p : P) w += p.width;
  const int h = std::max(2, int(std::ceil(w / double(P.size()))));
  for (const int dir : {-1, 1}) {
    // Inner points (from the third to the seventh from the end): plateau and centre-line line fit.
    std::vector<double> I;
    LineSums ls;
    for (int k = 2; k < 7; ++k) {
      const auto& p = dir < 0 ? P[size_t(k)] : P[P.size() - 1 - size_t(k)];
      I.push_back(cross_section(r, st.horizontal, int(std::lround(key(p))), val(p), h));
      ls.add(key(p), val(p));
    }
    const double plateau = select_kth_inplace(I, 2);
    if (!(plateau > 0) || std::abs(ls.det()) < 1e-9) continue;
    const double b = ls.slope(), a = ls.intercept(b);
    const auto& inner = dir < 0 ? P[2] : P[P.size() - 3];
    const int s0 = int(std::lround(key(inner)));
    // Light beyond s0 in plateau units. Past the edge the window may still catch light of the
    // surface behind (a nearly collinear stripe there): its level `behind` (median a few columns
    // out) is removed as a mixture, q = f + (1 - f) behind, and the sum stops at the first column
    // below the midpoint.
    std::array<double, 8> q{};
    for (int k = 1; k <= 7; ++k) {
      const int s = s0 + dir * k;
      q[size_t(k)] = std::max(0.0, cross_section(r, st.horizontal, s, a + b * s, h) / plateau);
    }
    std::array<double, 3> far{q[5], q[6], q[7]};
    std::sort(far.begin(), far.end());
    const double behind = far[1];
    if (behind > 0.6) continue;  // no clear end: the light goes on
    double light = 0;
    for (int k = 1; k <= 7; ++k) {
      light += std::clamp((q[size_t(k)] - behind) / (1 - behind), 0.0, 1.0);
      if (q[size_t(k)] < (1 + behind) / 2) break;
    }
    const double e = s0 + dir * (0.5 + light);
    (dir < 0 ? st.end_lo : st.end_hi) = e;
  }
}

// ---- Sub-pixel stripe ends from the along-stripe profile (mono scanner widths, issue #5) ----
// The light a scan line (column of a horizontal stripe) holds, summed across the stripe, is the
// plateau level times the fraction of that pixel lit: a step at the end, cut by the pixel area.
// One end: the centre line from the last points (a quadratic, for the lens' curvature); the
// profile I(s) along it, summed over a window of +-1 FWHM with fractional end pixels (smooth in
// the centre's sub-pixel position) minus one background level for the whole end (the median of
// the darker side bands over the plateau lines: a per-line background from a few pixels would be
// the largest noise); the plateau as a least-squares line through the lines 3..22 in from the end
// (the light may change along the stripe); the lit fraction q = I / plateau. The end: the first
// line below q = 1/2 walking out, the level `tail` just past it (light of a side face seen past
// the corner, or of a surface behind), and end = last full line + 1/2 + the sum of (q - tail) /
// (1 - tail) over the two transition lines (unclamped: an unlit line's noise averages out).
namespace end_profile {

constexpr int kInner = 3, kPlateau = 22, kFarLo = 4, kFarHi = 8;
constexpr int kBand = 4;  // background band width each side of the window, px
constexpr double kMaxTail = 0.1;  // largest light level past the end this estimate takes (plateau units)

// Least-squares polynomial (degree <= 2) of t over s - s0: coefficients c0 + c1 d + c2 d^2.
std::array<double, 3> fit_poly(const std::vector<double>& s, const std::vector<double>& t, int degree, double s0) {
  cv::Mat A(int(s.size()), degree + 1, CV_64F), b(int(s.size()), 1, CV_64F), x;
  for (int k = 0; k < A.rows; ++k) {
    const double d = s[size_t(k)] - s0;
    for (int j = 0; j <= degree; ++j) A.at<double>(k, j) = std::pow(d, j);
    b.at<double>(k) = t[size_t(k)];
  }
  std::array<double, 3> c{0, 0, 0};
  if (!cv::solve(A, b, x, cv::DECOMP_SVD)) return c;
  for (int j = 0; j <= degree; ++j) c[size_t(j)] = x.at<double>(j);
  return c;
}

// Sum of the response at scan line s over [t - H, t + H] (fractional end pixels) and the mean of
// the darker of the two bands beyond it. False outside the image.
bool window_sum(const cv::Mat& r, bool horizontal, int s, double t, double H, double* sum, double* band) {
  const int len = horizontal ? r.rows : r.cols, lim = horizontal ? r.cols : r.rows;
  if (s < 0 || s >= lim) return false;
  auto at = [&](int i) { return double(horizontal ? r.at<uint8_t>(i, s) : r.at<uint8_t>(s, i)); };
  const int lo = int(std::floor(t - H + 0.5)), hi = int(std::floor(t + H + 0.5));
  if (lo - kBand - 1 < 0 || hi + kBand + 1 >= len) return false;
  double acc = 0;
  for (int i = lo; i <= hi; ++i) {
    const double w = std::min(i + 0.5, t + H) - std::max(i - 0.5, t - H);
    if (w > 0) acc += w * at(i);
  }
  double b1 = 0, b2 = 0;
  for (int k = 1; k <= kBand; ++k) b1 += at(lo - k), b2 += at(hi + k);
  *sum = acc;
  *band = std::min(b1, b2) / kBand;
  return true;
}

double nan() { return std::numeric_limits<double>::quiet_NaN(); }

// One end (dir -1: low, +1: high); NaN when the stripe does not clearly end.
double locate_end(const cv::Mat& r, const Stripe& st, int dir, double H) {
  const auto& P = st.points;
  const int n = int(P.size());
  auto key = [&](const StripePoint& p) { return st.horizontal ? p.u : p.v; };
  auto val = [&](const StripePoint& p) { return st.horizontal ? p.v : p.u; };
  auto at = [&](int k) -> const StripePoint& { return dir < 0 ? P[size_t(k)] : P[size_t(n - 1 - k)]; };
  const double s_end = key(at(0));
  // Centre line from the points kInner - 1.. from the end (the last ones hold partial light).
  std::vector<double> cs, ct;
  for (int k = kInner - 1; k < std::min(n, kPlateau + 8); ++k) cs.push_back(key(at(k))), ct.push_back(val(at(k)));
  if (cs.size() < 5) return nan();
  const auto c = fit_poly(cs, ct, cs.size() >= 12 ? 2 : 1, s_end);
  auto centre = [&](double s) { const double d = s - s_end; return c[0] + c[1] * d + c[2] * d * d; };
  // Plateau lines: their sums and background bands.
  std::vector<double> ps, pi, bands;
  for (int k = kInner; k < std::min(n, kPlateau + 1); ++k) {
    const int s = int(std::lround(key(at(k))));
    double sum, band;
    if (!window_sum(r, st.horizontal, s, centre(s), H, &sum, &band)) continue;
    ps.push_back(s), pi.push_back(sum), bands.push_back(band);
  }
  if (ps.size() < 4) return nan();
  const double bg = upper_median(bands) * 2 * H;
  for (auto& v : pi) v -= bg;
  auto pl = fit_poly(ps, pi, 1, s_end);
  // One refit without the outliers (a crossing stripe, a speck): beyond 3 robust sigmas.
  {
    std::vector<double> res;
    for (size_t k = 0; k < ps.size(); ++k) res.push_back(std::abs(pi[k] - pl[0] - pl[1] * (ps[k] - s_end)));
    const double lim = 3 * kMadToSigma * upper_median(res) + 1e-9;
    std::vector<double> s2, i2;
    for (size_t k = 0; k < ps.size(); ++k)
      if (res[k] <= lim) s2.push_back(ps[k]), i2.push_back(pi[k]);
    if (s2.size() >= 4) pl = fit_poly(s2, i2, 1, s_end);
  }
  const int e0 = int(std::lround(s_end));
  if (!(pl[0] > 0)) return nan();  // the plateau at the end
  auto q = [&](int s) {
    double sum, band;
    if (!window_sum(r, st.horizontal, s, centre(s), H, &sum, &band)) return nan();
    return (sum - bg) / std::max(1e-9, pl[0] + pl[1] * (s - s_end));
  };
  // No clear end: the light goes on past it (at a level of more than 0.6 of the plateau).
  std::vector<double> far;
  for (int k = kFarLo; k <= kFarHi; ++k) far.push_back(q(e0 + dir * k));
  if (std::any_of(far.begin(), far.end(), [](double v) { return !std::isfinite(v); })) return nan();
  if (select_kth_inplace(far, 2) > 0.6) return nan();
  // The first line below half walking out from a full one, the tail level past it, the end.
  int s1 = e0 - dir * kInner;
  for (int k = 0; k < kInner + kFarLo && q(s1) >= 0.5; ++k) s1 += dir;
  std::array<double, 3> tail{q(s1 + dir), q(s1 + 2 * dir), q(s1 + 3 * dir)};
  if (std::any_of(tail.begin(), tail.end(), [](double v) { return !std::isfinite(v); })) return nan();
  std::sort(tail.begin(), tail.end());
  // Light past the transition (a side face seen past the corner, a crossing stripe): its level
  // is not constant there, leave such an end to the plateau-fraction estimate.
  if (std::abs(tail[1]) > kMaxTail || tail[2] > 2 * kMaxTail + 0.1) return nan();
  const double tau = tail[1];
  const int full = s1 - 2 * dir;
  const double light = (q(full + dir) - tau) / (1 - tau) + (q(s1) - tau) / (1 - tau);
  const double e = full + dir * (0.5 + std::clamp(light, -0.5, 2.5));
  return e;
}

}  // namespace end_profile

// ---- Stripe ends on the laser-off image's silhouette edges (StripeOptions::end_edge_px) ----
// Where a stripe ends at a face's edge (a box's vertical corner), the laser-off image shows that
// edge as a step between two surfaces, cut by the pixel area. On each of the scan lines across the
// stripe's end (+-kLines) the step's pixel k is found, with pure pixels 2-3 px either side; the
// inside level A and outside level B are the lines' medians of the nearest pure pixels, and the one
// partly inside pixel of k-1..k+1 (the others counted 0 or 1) locates the step: edge = k - 1.5 +
// sum of the inside fractions (inside on the low side). The lines' edges, fitted by a line across
// them, give the edge at the stripe's centre line. Texture next to the edge, a weak step, a third
// surface or lines that do not agree reject it (the profile end stays).
namespace end_edge {

constexpr int kLines = 5;           // scan lines either side of the stripe's centre line
constexpr int kMinLines = 6;        // of the 2 kLines + 1, with a clean step
constexpr double kMinStep = 8.0;    // grey levels between the two sides
constexpr double kFlat = 0.2;       // pure pixels: the two on one side differ by at most this of the step
constexpr double kFlatNoise = 4.0;  // ... or this, grey levels (2 sigma of two pixels' difference at noise 1.5)
constexpr double kMaxRms = 0.35;    // px, the lines' edges about their fitted line

// One end: e (along the stripe, px), t (across: the centre line there), dir -1 low end, +1 high end.
// NaN when no clean edge is found.
double locate(const cv::Mat& g, bool horizontal, double e, double t, int dir) {
  const double none = std::numeric_limits<double>::quiet_NaN();
  const int len = horizontal ? g.cols : g.rows, lim = horizontal ? g.rows : g.cols;
  auto at = [&](int along, int across) { return double(horizontal ? g.at<float>(across, along) : g.at<float>(along, across)); };
  const int c = int(std::lround(e)), t0 = int(std::lround(t));
  if (c - 5 < 0 || c + 5 >= len || t0 - kLines < 0 || t0 + kLines >= lim) return none;
  struct Line {
    int a, k;
    double A, B;  // the nearest pure pixels inside and outside (a narrow side face: the next may lie beyond it)
  };
  std::vector<Line> lines;
  for (int j = -kLines; j <= kLines; ++j) {
    const int a = t0 + j;
    int k = c;
    double best = -1;
    for (int m = c - 1; m <= c + 1; ++m) {
      const double d = std::abs(at(m + 1, a) - at(m - 1, a));
      if (d > best) best = d, k = m;
    }
    const double A1 = at(k - 2 * dir, a), A2 = at(k - 3 * dir, a), B1 = at(k + 2 * dir, a), B2 = at(k + 3 * dir, a);
    const double step = A1 - B1, flat = std::max(kFlat * std::abs(step), kFlatNoise);
    if (std::abs(step) < kMinStep || std::abs(A1 - A2) > flat || std::abs(B1 - B2) > flat) continue;
    if (!lines.empty() && (lines.front().A - lines.front().B) * step < 0) return none;  // not one edge
    lines.push_back({a, k, A1, B1});
  }
  if (int(lines.size()) < kMinLines) return none;
  // The same two surfaces on every line: the levels are the lines' medians, and lines whose levels
  // differ from them (the floor below a box's corner, a texture spot) are left out.
  std::vector<double> As, Bs;
  for (const auto& l : lines) As.push_back(l.A), Bs.push_back(l.B);
  const double A = upper_median(As), B = upper_median(Bs), step = A - B;
  const double flat = std::max(kFlat * std::abs(step), kFlatNoise), tau = flat / std::abs(step);
  std::vector<double> xs, ys;
  for (const auto& l : lines) {
    if (std::abs(l.A - A) > flat || std::abs(l.B - B) > flat) continue;
    // One step within one pixel: at most one of the three partly inside (a third surface -- a
    // sliver of a side face between the step's two -- makes two); the others count as 0 or 1.
    double F = 0;
    int partial = 0;
    for (int m = l.k - 1; m <= l.k + 1; ++m) {
      const double f = (at(m, l.a) - B) / step;
      if (f > tau && f < 1 - tau)
        F += f, ++partial;
      else
        F += f >= 0.5 ? 1.0 : 0.0;
    }
    if (partial > 1) continue;
    xs.push_back(l.a - t), ys.push_back(dir > 0 ? l.k - 1.5 + F : l.k + 1.5 - F);
  }
  if (int(xs.size()) < kMinLines) return none;
  // Line fit across the lines, once more without those beyond 3 robust sigmas.
  auto fit = [&](const std::vector<double>& x, const std::vector<double>& y, double* a0, double* b0) {
    const Line2 l = fit_line(x, y);
    *a0 = l.a, *b0 = l.b;
  };
  double a0, b0;
  fit(xs, ys, &a0, &b0);
  std::vector<double> res;
  for (size_t i = 0; i < xs.size(); ++i) res.push_back(std::abs(ys[i] - a0 - b0 * xs[i]));
  const double lim_r = std::max(0.1, 3 * kMadToSigma * upper_median(res));
  std::vector<double> x2, y2;
  for (size_t i = 0; i < xs.size(); ++i)
    if (res[i] <= lim_r) x2.push_back(xs[i]), y2.push_back(ys[i]);
  if (int(x2.size()) < kMinLines) return none;
  fit(x2, y2, &a0, &b0);
  double ss = 0;
  for (size_t i = 0; i < x2.size(); ++i) ss += (y2[i] - a0 - b0 * x2[i]) * (y2[i] - a0 - b0 * x2[i]);
  if (std::sqrt(ss / double(x2.size())) > kMaxRms) return none;
  return a0;
}

// The centre line at the end: a line through the last (up to) 10 points.
double across_at_end(const Stripe& st, int dir, double e) {
  const auto& P = st.points;
  const size_t m = std::min<size_t>(10, P.size());
  LineSums ls;
  for (size_t k = 0; k < m; ++k) {
    const auto& p = dir < 0 ? P[k] : P[P.size() - 1 - k];
    ls.add(st.horizontal ? p.u : p.v, st.horizontal ? p.v : p.u);
  }
  const double b = std::abs(ls.det()) > 1e-9 ? ls.slope() : 0.0;
  return ls.intercept(b) + b * e;
}

void refine(const cv::Mat& off, std::vector<Stripe>& stripes, double max_shift_px) {
  cv::Mat g = to_grey(off);
  g.convertTo(g, CV_32F);
  for (auto& st : stripes)
    for (const int dir : {-1, 1}) {
      double& e = dir < 0 ? st.end_lo : st.end_hi;
      if (!std::isfinite(e)) continue;
      const double x = locate(g, st.horizontal, e, across_at_end(st, dir, e), dir);
      if (std::isfinite(x) && std::abs(x - e) <= max_shift_px) e = x;
    }
}

}  // namespace end_edge

}  // namespace

// Sub-pixel ends of a stripe from the response (see Stripe::end_lo): the plateau-fraction
// estimate, and the profile one where that finds light going on past the end.
void locate_ends_profile(const cv::Mat& r, Stripe& st) {
  if (st.points.size() < 8) return;
  locate_ends(r, st);
  double w = 0;
  for (const auto& p : st.points) w += p.width;
  const double H = std::max(1.5, w / double(st.points.size()));
  if (!std::isfinite(st.end_lo)) st.end_lo = end_profile::locate_end(r, st, -1, H);
  if (!std::isfinite(st.end_hi)) st.end_hi = end_profile::locate_end(r, st, 1, H);
}

void refine_ends_on_edges(const cv::Mat& off, std::vector<Stripe>& stripes, double max_shift_px) {
  end_edge::refine(off, stripes, max_shift_px);
}

}  // namespace binocle::stripes_detail
