#include "binocle/stripes.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <numeric>
#include <string_view>

#include <opencv2/imgproc.hpp>

#if defined(__AVX2__)
#include <immintrin.h>
#endif

#include "binocle/error.hpp"
#include "binocle/fit.hpp"
#include "binocle/io.hpp"
#include "binocle/stats.hpp"
#include "binocle/stripes_kernels.hpp"
#include "binocle/stripes_ridge.hpp"
#include "binocle/image_size.hpp"

namespace binocle {
namespace {

constexpr double kFwhmPerSigma = 2.3548200450309493;  // 2 sqrt(2 ln 2)
constexpr double kMinCrossingDeg = 25.0;  // two stripes of one scan class cross when this far apart in angle

// One candidate centre on a scan line: s = line index (column u or row v), t = centre across.
struct Candidate {
  int s;
  double t, width, peak;
  bool strong = true;  // from a run above the threshold (else above the low threshold only)
};

struct Chain {
  std::vector<Candidate> pts;
  int last_s() const { return pts.back().s; }
  double last_t() const { return pts.back().t; }
};

cv::Mat pick_channel(const cv::Mat& image, const std::string& channel) {
  if (image.channels() == 1) return image;
  CV_Assert(image.channels() == 3);
  if (channel == "gray") return to_grey(image);
  std::vector<cv::Mat> ch;
  cv::split(image, ch);
  if (channel == "blue") return ch[0];
  if (channel == "green") return ch[1];
  if (channel == "red") return ch[2];
  cv::Mat m;
  cv::max(ch[0], ch[1], m);
  cv::max(m, ch[2], m);
  return m;
}

bool valid_range(const std::vector<int>& v) { return v.size() == 3; }

// Automatic threshold from a sparse sample: background median plus half the way to the bright
// tail (99.9th percentile), at least min_contrast above the background.
int auto_threshold(const cv::Mat& r, int min_contrast, int* background = nullptr, double* sigma = nullptr) {
  int hist[256] = {0};
  int n = 0;
  const int sy = r.rows >= 256 ? 4 : 1, sx = r.cols >= 256 ? 2 : 1;
  for (int y = 0; y < r.rows; y += sy) {
    const uint8_t* row = r.ptr<uint8_t>(y);
    for (int x = 0; x < r.cols; x += sx) ++hist[row[x]], ++n;
  }
  if (n == 0) return 255;
  int acc = 0, median = 0, p999 = 255;
  for (int i = 0; i < 256; ++i) {
    acc += hist[i];
    if (acc * 2 >= n) {
      median = i;
      break;
    }
  }
  acc = 0;
  for (int i = 255; i >= 0; --i) {
    acc += hist[i];
    if (acc * 1000 >= n) {
      p999 = i;
      break;
    }
  }
  if (background) *background = median;
  if (sigma) {
    // Noise of the response from its 50th-90th percentile spread (1.28 sigma for Gaussian noise),
    // grey level k counted as [k - 0.5, k + 0.5): a stripe covers a few % of the pixels at most.
    auto percentile = [&](double q) {
      double a = 0;
      for (int i = 0; i < 256; ++i) {
        if (a + hist[i] >= q * n) return i - 0.5 + (q * n - a) / std::max(1, hist[i]);
        a += hist[i];
      }
      return 255.0;
    };
    *sigma = (percentile(0.9) - percentile(0.5)) / 1.2816;
  }
  const int thr = median + std::max(min_contrast, (p999 - median) / 2);
  return std::clamp(thr, 1, 255);
}

// (on - off) * ref / max(off', floor): on = albedo (ambient + laser) and off = albedo ambient, so
// the albedo cancels and the stripe keeps its shape on texture. off' is the off frame lightly
// smoothed (sigma 0.8 px) against its noise; ref, one constant for the image (the off frame's
// median), keeps the response in grey levels.
cv::Mat ratio_response(const cv::Mat& on, const cv::Mat& off, int floor) {
  int hist[256] = {0};
  for (int y = 0; y < off.rows; y += 2) {
    const uint8_t* row = off.ptr<uint8_t>(y);
    for (int x = 0; x < off.cols; x += 2) ++hist[row[x]];
  }
  const int n = std::accumulate(hist, hist + 256, 0);
  int acc = 0, ref = 0;
  while (ref < 255 && (acc += hist[ref]) * 2 < n) ++ref;
  const float fref = float(std::max(ref, floor)), fl = float(floor);
  cv::Mat div;
  cv::GaussianBlur(off, div, {0, 0}, 0.8);
  cv::Mat r(on.size(), CV_8U);
  for (int y = 0; y < on.rows; ++y) {
    const uint8_t* a = on.ptr<uint8_t>(y);
    const uint8_t* b = off.ptr<uint8_t>(y);
    const uint8_t* dv = div.ptr<uint8_t>(y);
    uint8_t* o = r.ptr<uint8_t>(y);
    for (int x = 0; x < on.cols; ++x) {
      const int d = int(a[x]) - int(b[x]);
      o[x] = d <= 0 ? 0 : cv::saturate_cast<uint8_t>(float(d) * fref / std::max(float(dv[x]), fl));
    }
  }
  return r;
}

// The laser's light over its surroundings per pixel (float BGR): on minus off, else the image minus
// its local mean (a box of `box` px).
cv::Mat light_excess(const cv::Mat& image, const cv::Mat& off, int box) {
  // Per-thread buffers: large images freshly allocated on every frame cost their page faults again.
  thread_local cv::Mat f, b;
  image.convertTo(f, CV_32FC3);
  if (!off.empty() && off.size() == image.size() && off.type() == image.type())
    off.convertTo(b, CV_32FC3);
  else
    cv::blur(f, b, {box, box}, {-1, -1}, cv::BORDER_REFLECT);
  cv::subtract(f, b, b);
  return b;
}

// The image projected on the unit chroma direction c, less its local mean (a box of `box` px),
// smoothed with a Gaussian of `sigma` px first, times `gain`, as grey levels (CV_8U, negative parts 0).
cv::Mat chroma_response(const cv::Mat& image, const cv::Vec3d& c, double gain, int box, double sigma) {
  // The projection from the three 8-bit planes straight into one float plane (no float colour
  // image); per-thread buffers (see light_excess).
  thread_local std::vector<cv::Mat> ch;
  thread_local cv::Mat q, g, m, t;
  cv::split(image, ch);
  cv::addWeighted(ch[0], c[0], ch[1], c[1], 0.0, q, CV_32F);
  ch[2].convertTo(t, CV_32F, c[2]);
  cv::add(q, t, q);
  // JPEG and Bayer chroma is sampled at half resolution: smoothing it at that scale loses no stripe
  // detail and removes most of the chroma speckle.
  const cv::Mat* src = &q;
  if (sigma > 0) cv::GaussianBlur(q, g, {0, 0}, sigma), src = &g;
  cv::blur(*src, m, {box, box}, {-1, -1}, cv::BORDER_REFLECT);
  cv::subtract(*src, m, t);
  cv::Mat r;
  t.convertTo(r, CV_8U, gain);
  return r;
}

// Stripe-like structure (StripeOptions::structure): long enough, widths that agree, a smooth centre line.
template <typename Pts>
bool stripe_like(const Pts& pts, const StripeOptions& o) {
  if (pts.size() < 3) return false;
  const int extent = pts.back().s - pts.front().s + 1;
  if (extent < o.min_length_px || double(pts.size()) < o.min_coverage * extent) return false;
  // Relative spread (MAD over the median) of a per-point value.
  auto spread = [&](auto get) {
    std::vector<double> v;
    for (const auto& p : pts) v.push_back(get(p));
    const double m = upper_median(v);
    for (auto& x : v) x = std::abs(x - m);
    return m > 0 ? upper_median(v) / m : 1e9;
  };
  if (spread([](const auto& p) { return p.width; }) > o.max_width_spread) return false;
  if (spread([](const auto& p) { return p.peak; }) > o.max_peak_spread) return false;
  std::vector<double> d2;
  for (size_t i = 1; i + 1 < pts.size(); ++i)
    if (pts[i].s - pts[i - 1].s == 1 && pts[i + 1].s - pts[i].s == 1)
      d2.push_back(std::abs(pts[i - 1].t - 2 * pts[i].t + pts[i + 1].t));
  return !d2.empty() && upper_median(d2) <= o.max_roughness_px;
}

// Row-major positions (y << 16 | x) of the pixels >= thr: the portable kernel (stripes_hwy.cpp),
// or with BINOCLE_SIMD=avx2 the hand-written AVX2 loop below, kept for comparison.
void find_hits(const cv::Mat& r, int thr, std::vector<uint32_t>& hits) {
  hits.clear();
  const int w = r.cols;
  const char* simd = std::getenv("BINOCLE_SIMD");
  if (!simd || std::string_view(simd) != "avx2") {
    for (int y = 0; y < r.rows; ++y)
      detail::stripes::find_hits_row(r.ptr<uint8_t>(y), w, thr, uint32_t(y) << 16, hits);
    return;
  }
  for (int y = 0; y < r.rows; ++y) {
    const uint8_t* row = r.ptr<uint8_t>(y);
    const uint32_t yy = uint32_t(y) << 16;
    int x = 0;
#if defined(__AVX2__)
    const __m256i t = _mm256_set1_epi8(char(thr));
    for (; x + 32 <= w; x += 32) {
      const __m256i v = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(row + x));
      uint32_t mask = uint32_t(_mm256_movemask_epi8(_mm256_cmpeq_epi8(_mm256_max_epu8(v, t), v)));
      while (mask) {
        const int b = __builtin_ctz(mask);
        hits.push_back(yy | uint32_t(x + b));
        mask &= mask - 1;
      }
    }
#endif
    for (; x < w; ++x)
      if (row[x] >= thr) hits.push_back(yy | uint32_t(x));
  }
}

// Runs [a, b] of consecutive positions in a sorted list (gaps of one pixel are bridged).
template <typename F>
void for_each_run(const int* pos, int n, F&& f) {
  int i = 0;
  while (i < n) {
    int j = i;
    while (j + 1 < n && pos[j + 1] - pos[j] <= 2) ++j;
    f(pos[i], pos[j]);
    i = j + 1;
  }
}

// Measures all runs on one scan line. get(i) reads the response at position i along the line,
// sat(i) the saturation source. Appends candidates.
// With strong_thr > 0 the runs are the low-threshold pass's: those reaching strong_thr (measured
// in the strong pass) are skipped, the others give weak candidates.
template <typename Get, typename Sat>
void measure_line(int s, const int* pos, int n, int line_len, const StripeOptions& o, Get&& get, Sat&& sat,
                  bool have_sat, std::vector<Candidate>& out, std::vector<float>& buf,
                  std::vector<unsigned char>& sbuf, int strong_thr, const uint8_t* det, size_t det_step) {
  // Collect runs first, so windows can be clipped at neighbouring runs.
  int runs[2 * 64];
  int nr = 0;
  for_each_run(pos, n, [&](int a, int b) {
    if (nr < 64) {
      runs[2 * nr] = a;
      runs[2 * nr + 1] = b;
      ++nr;
    }
  });
  for (int k = 0; k < nr; ++k) {
    const int a = runs[2 * k], b = runs[2 * k + 1];
    const int len = b - a + 1;
    if (len > o.max_width_px) continue;
    if (strong_thr > 0) {
      bool reaches = false;
      for (int i = a; i <= b && !reaches; ++i) reaches = det[size_t(i) * det_step] >= strong_thr;
      if (reaches) continue;
    }
    const int prev_end = k > 0 ? runs[2 * k - 1] : -1;
    const int next_start = k + 1 < nr ? runs[2 * k + 2] : line_len;
    auto measure = [&](int margin) {
      const int lo = std::max({0, prev_end + 1, a - margin - 2});
      const int hi = std::min({line_len - 1, next_start - 1, b + margin + 2});
      const int m = hi - lo + 1;
      buf.resize(size_t(m));
      sbuf.resize(size_t(m));
      for (int i = 0; i < m; ++i) {
        buf[size_t(i)] = float(get(lo + i));
        sbuf[size_t(i)] = have_sat ? (sat(lo + i) >= o.saturation_level ? 1 : 0) : 0;
      }
      double c, w, pk;
      if (!profile_centre(buf.data(), have_sat ? sbuf.data() : nullptr, m, a - lo, b - lo, margin, o, &c, &w, &pk))
        return false;
      out.push_back({s, c + lo, w, pk, strong_thr <= 0});
      return true;
    };
    if (measure(std::clamp(len, 2, o.max_width_px))) continue;
    // A dim stripe just reaching the threshold gives a run of 1-2 px whose tails reach several px
    // out, so the margin's background sits on its tails and the peak looks too low: measured
    // again with the margin from the stripe's width at half the run's maximum. Only on laser-off
    // responses (the laser's light alone): on a brightness image it would raise texture to stripes.
    if (o.refit_narrow != 1 || (o.segmentation != Segmentation::difference && o.segmentation != Segmentation::ratio))
      continue;
    int top = 0;
    for (int i = a; i <= b; ++i) top = std::max(top, int(get(i)));
    int ea = a, eb = b;
    while (ea - 1 > prev_end && 2 * int(get(ea - 1)) >= top && eb - ea < o.max_width_px) --ea;
    while (eb + 1 < next_start && 2 * int(get(eb + 1)) >= top && eb - ea < o.max_width_px) ++eb;
    if (eb - ea > len - 1) measure(std::clamp(eb - ea + 1, 2, o.max_width_px));
  }
}

// Least-squares line t = a + b s over candidates with |s - s0| <= half.
bool fit_line(const std::vector<StripePoint>& pts, bool horizontal, double s0, double half, double* a,
              double* b) {
  LineSums ls;
  for (const auto& p : pts) {
    const double s = horizontal ? p.u : p.v, t = horizontal ? p.v : p.u;
    if (std::abs(s - s0) <= half) ls.add(s - s0, t);
  }
  if (ls.n < 4 || std::abs(ls.det()) < 1e-9) return false;
  *b = ls.slope();
  *a = ls.intercept(*b) - *b * s0;  // t = a + b s in absolute s
  return true;
}

// Links candidates (sorted by s, then t) into chains by continuity.
std::vector<Chain> link(const std::vector<Candidate>& cands, const StripeOptions& o) {
  std::vector<Chain> done, active;
  size_t i = 0;
  std::vector<int> used;
  while (i < cands.size()) {
    const int s = cands[i].s;
    size_t j = i;
    while (j < cands.size() && cands[j].s == s) ++j;
    // Retire chains that ended too long ago.
    for (size_t c = 0; c < active.size();) {
      if (s - active[c].last_s() > o.max_gap_px + 1) {
        done.push_back(std::move(active[c]));
        active.erase(active.begin() + long(c));
      } else {
        ++c;
      }
    }
    // Greedy assignment by distance: each chain and each candidate at most once per line.
    struct Link {
      double d;
      size_t cand, chain;
    };
    std::vector<Link> links;
    for (size_t k = i; k < j; ++k)
      for (size_t c = 0; c < active.size(); ++c) {
        const int ds = s - active[c].last_s();
        const double d = std::abs(cands[k].t - active[c].last_t());
        if (d <= o.max_jump_px * ds + 0.5) links.push_back({d, k, c});
      }
    std::sort(links.begin(), links.end(), [](const Link& x, const Link& y) { return x.d < y.d; });
    std::vector<char> cand_used(j - i, 0), chain_used(active.size(), 0);
    for (const auto& l : links) {
      if (cand_used[l.cand - i] || chain_used[l.chain]) continue;
      cand_used[l.cand - i] = chain_used[l.chain] = 1;
      active[l.chain].pts.push_back(cands[l.cand]);
    }
    for (size_t k = i; k < j; ++k)
      if (!cand_used[k - i]) active.push_back(Chain{{cands[k]}});
    i = j;
  }
  for (auto& c : active) done.push_back(std::move(c));
  return done;
}

double chain_slope(const Chain& c) {
  LineSums ls;
  for (const auto& p : c.pts) ls.add(p.s, p.t);
  return ls.det() > 0 ? ls.slope() : 0.0;
}

// Joins chains interrupted by a crossing stripe or a short occlusion: the end of one lines up
// with the start of the next.
void merge_collinear(std::vector<Chain>& chains, const StripeOptions& o) {
  std::sort(chains.begin(), chains.end(),
            [](const Chain& a, const Chain& b) { return a.pts.front().s < b.pts.front().s; });
  const int max_bridge = 2 * o.max_width_px + o.max_gap_px;
  bool merged = true;
  while (merged) {
    merged = false;
    for (size_t i = 0; i < chains.size() && !merged; ++i) {
      const Chain& a = chains[i];
      if (a.pts.size() < 4) continue;
      // End slope from the last points.
      const size_t n = std::min<size_t>(a.pts.size(), 15);
      const Candidate& e = a.pts.back();
      const Candidate& e0 = a.pts[a.pts.size() - n];
      const double slope = e.s != e0.s ? (e.t - e0.t) / double(e.s - e0.s) : 0.0;
      for (size_t j = 0; j < chains.size(); ++j) {
        if (j == i) continue;
        const Chain& b = chains[j];
        const int gap = b.pts.front().s - e.s;
        if (gap <= 0 || gap > max_bridge || b.pts.size() < 4) continue;
        const double pred = e.t + slope * gap;
        if (std::abs(pred - b.pts.front().t) > 2.0 + 0.05 * gap) continue;
        chains[i].pts.insert(chains[i].pts.end(), b.pts.begin(), b.pts.end());
        chains.erase(chains.begin() + long(j));
        merged = true;
        break;
      }
    }
  }
}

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

// A dim stripe's peak splits between two pixels on some lines and falls under the low threshold
// there: the chain's skipped lines (gaps up to max_gap_px) are measured again over the two pixels
// around the position interpolated between their neighbours, with `guided`'s contrast; a centre
// more than 1 px from the interpolation is not taken.
void fill_gaps(Chain& c, bool horizontal, const cv::Mat& r, const cv::Mat& sat_src, const StripeOptions& guided) {
  const int len = horizontal ? r.rows : r.cols;
  std::vector<Candidate> out;
  std::array<float, 64> buf{};
  std::array<unsigned char, 64> sbuf{};
  for (size_t k = 0; k < c.pts.size(); ++k) {
    out.push_back(c.pts[k]);
    if (k + 1 == c.pts.size()) break;
    const Candidate &p = c.pts[k], &q = c.pts[k + 1];
    if (q.s - p.s < 2 || q.s - p.s > guided.max_gap_px + 1) continue;
    const int margin = std::clamp(int(std::lround(0.5 * (p.width + q.width))), 2, guided.max_width_px);
    for (int s = p.s + 1; s < q.s; ++s) {
      const double t = p.t + (q.t - p.t) * (s - p.s) / double(q.s - p.s);
      const int a = int(std::floor(t)), b = a + 1;
      const int lo = std::max(0, a - margin - 2), hi = std::min(len - 1, b + margin + 2);
      const int m = hi - lo + 1;
      if (a - lo < 2 || hi - b < 2 || m > int(buf.size())) continue;
      for (int i = 0; i < m; ++i) {
        const int x = horizontal ? s : lo + i, y = horizontal ? lo + i : s;
        buf[size_t(i)] = float(r.at<uint8_t>(y, x));
        sbuf[size_t(i)] = !sat_src.empty() && sat_src.at<uint8_t>(y, x) >= guided.saturation_level ? 1 : 0;
      }
      double cc, w, pk;
      if (!profile_centre(buf.data(), sat_src.empty() ? nullptr : sbuf.data(), m, a - lo, b - lo, margin, guided, &cc,
                          &w, &pk))
        continue;
      cc += lo;
      if (std::abs(cc - t) <= 1.0) out.push_back({s, cc, w, pk, false});
    }
  }
  c.pts = std::move(out);
}

// Runs the full-resolution extraction on a response image.
// `det` is thresholded for the stripe pixels, `r` measured (the same image but for ratio segmentation).
// thr_low > 0: hysteresis, a second pass at thr_low adds the weaker runs (not reaching thr) of a
// stripe; chains with fewer than 3 strong candidates are dropped unless, their gaps filled (`guided`,
// see fill_gaps), they have weak_min_points.
// ridge_mask (may be empty): a last pass over its pixels (ridge_support) adds the runs that reach
// neither threshold, measured with `dim`'s contrast on ridge_r (r smoothed, CV_32F: a centre of a
// few sigmas per pixel is measured on the light of its neighbours along the stripe too), counted
// as strong (their line was detected).
std::vector<Stripe> extract_at(const cv::Mat& det, const cv::Mat& r, const cv::Mat& sat_src, int thr, int thr_low,
                               const StripeOptions& o, const StripeOptions& weak, const StripeOptions& guided,
                               const cv::Mat& ridge_mask = cv::Mat(), const cv::Mat& ridge_r = cv::Mat(),
                               const StripeOptions* dim = nullptr) {
  std::vector<uint32_t> hits;
  const bool have_sat = !sat_src.empty();
  std::vector<Candidate> hcands, vcands;
  std::vector<float> buf;
  std::vector<unsigned char> sbuf;
  std::vector<int> pos;
  const bool want_h = o.orientation != StripeOrientation::vertical;
  const bool want_v = o.orientation != StripeOrientation::horizontal;
  const bool hysteresis = thr_low > 0 && thr_low < thr;

  const int passes = hysteresis ? 2 : 1;
  const bool ridge_pass = !ridge_mask.empty() && !ridge_r.empty() && dim;
  for (int pass = 0; pass < passes + (ridge_pass ? 1 : 0); ++pass) {
    const bool rp = pass == passes;
    if (rp) find_hits(ridge_mask, 1, hits);
    else find_hits(det, pass == 0 ? thr : thr_low, hits);
    // The ridge pass measures every run of its own (a run an earlier pass could not measure at its
    // contrast is measured again at dim's; skipping the runs that reach the threshold lost dim
    // lasers' brighter pieces, docs/robustness.md); those duplicating an earlier centre are dropped below.
    const int strong_thr = rp ? 0 : pass == 0 ? 0 : thr;
    const StripeOptions& po = rp ? *dim : pass == 0 ? o : weak;  // continuations: the lower contrast
    const size_t h0 = hcands.size(), v0 = vcands.size();
    if (want_v) {  // row scan: runs along x in each row
      size_t i = 0;
      while (i < hits.size()) {
        const int y = int(hits[i] >> 16);
        pos.clear();
        while (i < hits.size() && int(hits[i] >> 16) == y) pos.push_back(int(hits[i++] & 0xffff));
        const uint8_t* row = r.ptr<uint8_t>(y);
        const uint8_t* srow = have_sat ? sat_src.ptr<uint8_t>(y) : nullptr;
        if (rp) {
          const float* frow = ridge_r.ptr<float>(y);
          measure_line(
              y, pos.data(), int(pos.size()), r.cols, po, [&](int x) { return frow[x]; },
              [&](int x) { return srow[x]; }, have_sat, vcands, buf, sbuf, strong_thr, det.ptr<uint8_t>(y), 1);
          continue;
        }
        measure_line(
            y, pos.data(), int(pos.size()), r.cols, po, [&](int x) { return row[x]; },
            [&](int x) { return srow[x]; }, have_sat, vcands, buf, sbuf, strong_thr, det.ptr<uint8_t>(y), 1);
      }
    }
    if (want_h) {  // column scan: counting sort of the hits by x keeps rows in order
      std::vector<int> start(size_t(r.cols) + 1, 0);
      for (uint32_t h : hits) ++start[(h & 0xffff) + 1];
      for (int x = 0; x < r.cols; ++x) start[size_t(x) + 1] += start[size_t(x)];
      std::vector<int> ys(hits.size());
      std::vector<int> fill(start.begin(), start.end() - 1);
      for (uint32_t h : hits) ys[size_t(fill[h & 0xffff]++)] = int(h >> 16);
      const size_t step = r.step[0];
      const uint8_t* base = r.data;
      const uint8_t* sbase = have_sat ? sat_src.data : nullptr;
      const size_t sstep = have_sat ? sat_src.step[0] : 0;
      for (int x = 0; x < r.cols; ++x) {
        const int n = start[size_t(x) + 1] - start[size_t(x)];
        if (n == 0) continue;
        if (rp) {
          const size_t fstep = ridge_r.step[0] / sizeof(float);
          const float* fbase = ridge_r.ptr<float>(0) + x;
          measure_line(
              x, ys.data() + start[size_t(x)], n, r.rows, po, [&](int y) { return fbase[size_t(y) * fstep]; },
              [&](int y) { return sbase[size_t(y) * sstep + size_t(x)]; }, have_sat, hcands, buf, sbuf, strong_thr,
              det.data + size_t(x), det.step[0]);
          continue;
        }
        measure_line(
            x, ys.data() + start[size_t(x)], n, r.rows, po, [&](int y) { return base[size_t(y) * step + size_t(x)]; },
            [&](int y) { return sbase[size_t(y) * sstep + size_t(x)]; }, have_sat, hcands, buf, sbuf, strong_thr,
            det.data + size_t(x), det.step[0]);
      }
    }
    if (rp) {
      auto keep_new = [](std::vector<Candidate>& cands, size_t first, int lines) {
        std::vector<std::vector<double>> seen(size_t(std::max(lines, 0)));
        for (size_t k = 0; k < first; ++k) seen[size_t(cands[k].s)].push_back(cands[k].t);
        size_t w = first;
        for (size_t k = first; k < cands.size(); ++k) {
          const auto& ts = seen[size_t(cands[k].s)];
          if (std::any_of(ts.begin(), ts.end(), [&](double t) { return std::abs(t - cands[k].t) < 1.5; })) continue;
          cands[k].strong = true;
          cands[w++] = cands[k];
        }
        cands.resize(w);
      };
      keep_new(hcands, h0, r.cols);
      keep_new(vcands, v0, r.rows);
    }
  }

  std::vector<Stripe> out;
  auto finish = [&](std::vector<Candidate>& cands, bool horizontal) {
    std::sort(cands.begin(), cands.end(),
              [](const Candidate& a, const Candidate& b) { return a.s != b.s ? a.s < b.s : a.t < b.t; });
    auto chains = link(cands, o);
    chains.erase(std::remove_if(chains.begin(), chains.end(), [](const Chain& c) { return c.pts.size() < 4; }),
                 chains.end());
    merge_collinear(chains, o);
    // With hysteresis, a chain of continuations alone (fewer than 3 strong points) is weak: a dim
    // piece of a horizontal stripe (a far surface) is kept when, its gaps filled, it is long enough.
    // Not vertical ones: a vertical laser grazes vertical faces and lights thin lines along their
    // occluding edges (door jambs), which such a piece most often is.
    std::vector<bool> weak(chains.size(), false), drop(chains.size(), false);
    if (hysteresis)
      for (size_t i = 0; i < chains.size(); ++i) {
        Chain& c = chains[i];
        weak[i] = std::count_if(c.pts.begin(), c.pts.end(), [](const Candidate& p) { return p.strong; }) < 3;
        if (!weak[i]) continue;
        if (!horizontal || o.weak_min_points == 0) {
          drop[i] = true;
          continue;
        }
        fill_gaps(c, horizontal, r, sat_src, guided);
        drop[i] = int(c.pts.size()) < o.weak_min_points;
      }
    std::vector<Stripe> group;
    for (size_t i = 0; i < chains.size(); ++i) {
      const Chain& c = chains[i];
      if (drop[i]) continue;
      if (int(c.pts.size()) < o.min_points) continue;
      if (o.structure == 1 && !stripe_like(c.pts, o)) continue;
      if (o.orientation == StripeOrientation::both && std::abs(chain_slope(c)) > 1.0) continue;
      Stripe st;
      st.horizontal = horizontal;
      st.weak = weak[i];
      for (const auto& p : c.pts)
        st.points.push_back(horizontal ? StripePoint{double(p.s), p.t, p.width, p.peak}
                                       : StripePoint{p.t, double(p.s), p.width, p.peak});
      locate_ends_profile(r, st);
      group.push_back(std::move(st));
    }
    // Order: horizontal stripes top to bottom, vertical ones left to right (by mean position).
    auto mean_t = [&](const Stripe& st) {
      double m = 0;
      for (const auto& p : st.points) m += horizontal ? p.v : p.u;
      return m / double(st.points.size());
    };
    std::sort(group.begin(), group.end(), [&](const Stripe& a, const Stripe& b) { return mean_t(a) < mean_t(b); });
    for (auto& st : group) out.push_back(std::move(st));
  };
  finish(hcands, true);
  finish(vcands, false);
  for (size_t i = 0; i < out.size(); ++i) out[i].id = int(i);
  return out;
}

std::vector<StripeCrossing> find_crossings(const std::vector<Stripe>& stripes) {
  std::vector<StripeCrossing> out;
  constexpr double half = 25;
  for (const auto& h : stripes) {
    if (!h.horizontal) continue;
    for (const auto& v : stripes) {
      if (v.horizontal) continue;
      const double umin = h.points.front().u, umax = h.points.back().u;
      const double vmin = v.points.front().v, vmax = v.points.back().v;
      // Start in the middle of the vertical stripe's columns, then alternate.
      std::vector<double> us;
      for (const auto& p : v.points) us.push_back(p.u);
      double u0 = upper_median_inplace(us), v0 = 0;
      bool ok = false;
      for (int it = 0; it < 4; ++it) {
        double a1, b1, a2, b2;
        if (!fit_line(h.points, true, u0, half, &a1, &b1)) break;  // v = a1 + b1 u
        v0 = a1 + b1 * u0;
        if (!fit_line(v.points, false, v0, half, &a2, &b2)) break;  // u = a2 + b2 v
        const double den = 1 - b1 * b2;
        if (std::abs(den) < 1e-6) break;
        u0 = (a2 + b2 * a1) / den;
        v0 = a1 + b1 * u0;
        ok = true;
      }
      if (!ok || u0 < umin - 2 || u0 > umax + 2 || v0 < vmin - 2 || v0 > vmax + 2) continue;
      out.push_back({h.id, v.id, {u0, v0}});
    }
  }
  // Two stripes of one scan class that cross at an angle (a diagonal laser over a horizontal or a
  // vertical one): lines t = a + b s fitted near the crossing, intersected; the flatter one takes
  // the horizontal_id place. (Angles are from the rows, unsigned: two diagonals at +-45 deg are not
  // seen crossing.)
  for (size_t i = 0; i < stripes.size(); ++i)
    for (size_t j = i + 1; j < stripes.size(); ++j) {
      const Stripe &a = stripes[i], &b = stripes[j];
      if (a.horizontal != b.horizontal || a.points.size() < 8 || b.points.size() < 8) continue;
      const double aa = stripe_angle_deg(a), ab = stripe_angle_deg(b);
      if (std::abs(aa - ab) < kMinCrossingDeg) continue;
      const bool h = a.horizontal;
      auto key = [h](const StripePoint& p) { return h ? p.u : p.v; };
      const double lo = std::max(key(a.points.front()), key(b.points.front()));
      const double hi = std::min(key(a.points.back()), key(b.points.back()));
      if (hi - lo < 4) continue;
      double s0 = 0.5 * (lo + hi), t0 = 0;
      bool ok = false;
      for (int it = 0; it < 6; ++it) {
        double a1, b1, a2, b2;
        if (!fit_line(a.points, h, s0, half, &a1, &b1) || !fit_line(b.points, h, s0, half, &a2, &b2)) break;
        if (std::abs(b1 - b2) < 1e-3) break;
        s0 = (a2 - a1) / (b1 - b2);
        t0 = a1 + b1 * s0;
        ok = s0 >= lo - 2 && s0 <= hi + 2;
        if (!ok) break;
      }
      if (!ok) continue;
      const bool a_first = aa < ab;  // the flatter one first (nearer the rows)
      const Stripe &f = a_first ? a : b, &g = a_first ? b : a;
      out.push_back({f.id, g.id, h ? cv::Point2d(s0, t0) : cv::Point2d(t0, s0)});
    }
  return out;
}

// Inside a crossing each stripe's profiles hold the other stripe's light too, so its centres there
// are missing or pulled towards the other stripe. They are replaced by the line through the
// stripe's own points on both sides of the crossing (the crossing itself is located the same way).
void fill_crossings(std::vector<Stripe>& stripes, const std::vector<StripeCrossing>& crossings) {
  auto mean_width = [](const Stripe& st) {
    double w = 0;
    for (const auto& p : st.points) w += p.width;
    return st.points.empty() ? 0.0 : w / double(st.points.size());
  };
  for (const auto& x : crossings) {
    for (const int which : {0, 1}) {
      Stripe* st = nullptr;
      const Stripe* other = nullptr;
      for (auto& c : stripes) {
        if (c.id == (which == 0 ? x.horizontal_id : x.vertical_id)) st = &c;
        if (c.id == (which == 0 ? x.vertical_id : x.horizontal_id)) other = &c;
      }
      if (!st || !other) continue;
      const bool h = st->horizontal;
      const double s0 = h ? x.uv.x : x.uv.y;
      // The other stripe's light covers its width over sin(crossing angle) along this stripe's scan.
      const double cross = std::abs(stripe_angle_deg(*st) - stripe_angle_deg(*other)) * CV_PI / 180.0;
      const int R = int(std::ceil(1.5 * mean_width(*other) / std::max(0.5, std::sin(cross)))) + 2;
      // Line fit on the stripe's points just outside the zone, both sides.
      std::vector<StripePoint> ring, rest;
      for (const auto& p : st->points) {
        const double d = std::abs((h ? p.u : p.v) - s0);
        if (d > R) rest.push_back(p);
        if (d > R && d <= R + 25) ring.push_back(p);
      }
      int lo = 0, hi = 0;
      for (const auto& p : ring) ((h ? p.u : p.v) < s0 ? lo : hi)++;
      if (lo < 4 || hi < 4) continue;
      double a, b;
      if (!fit_line(ring, h, s0, R + 25, &a, &b)) continue;
      double w = 0, pk = 0;
      for (const auto& p : ring) w += p.width, pk += p.peak;
      w /= double(ring.size()), pk /= double(ring.size());
      for (int s = int(std::ceil(s0 - R)); s <= int(std::floor(s0 + R)); ++s) {
        const double t = a + b * s;
        rest.push_back(h ? StripePoint{double(s), t, w, pk} : StripePoint{t, double(s), w, pk});
      }
      std::sort(rest.begin(), rest.end(),
                [&](const StripePoint& p, const StripePoint& q) { return h ? p.u < q.u : p.v < q.v; });
      st->points = std::move(rest);
    }
  }
}

}  // namespace

std::string to_string(CentreMethod m) {
  switch (m) {
    case CentreMethod::centroid: return "centroid";
    case CentreMethod::gaussian: return "gaussian";
    case CentreMethod::steger: return "steger";
  }
  return "gaussian";
}

CentreMethod centre_method_from_string(const std::string& s) {
  if (s == "centroid") return CentreMethod::centroid;
  if (s == "gaussian") return CentreMethod::gaussian;
  if (s == "steger") return CentreMethod::steger;
  throw_bad_input("", "unknown centre method '" + s + "' (centroid, gaussian, steger)");
}

std::string to_string(Segmentation s) {
  switch (s) {
    case Segmentation::brightness: return "brightness";
    case Segmentation::red: return "red";
    case Segmentation::green: return "green";
    case Segmentation::difference: return "difference";
    case Segmentation::ratio: return "ratio";
    case Segmentation::chroma: return "chroma";
    case Segmentation::automatic: return "auto";
  }
  return "brightness";
}

Segmentation segmentation_from_string(const std::string& s) {
  if (s == "brightness") return Segmentation::brightness;
  if (s == "red") return Segmentation::red;
  if (s == "green") return Segmentation::green;
  if (s == "difference") return Segmentation::difference;
  if (s == "ratio") return Segmentation::ratio;
  if (s == "chroma") return Segmentation::chroma;
  if (s == "auto") return Segmentation::automatic;
  throw_bad_input("", "unknown segmentation '" + s + "' (auto, brightness, red, green, chroma, difference, ratio)");
}

std::string to_string(StripeOrientation o) {
  switch (o) {
    case StripeOrientation::horizontal: return "horizontal";
    case StripeOrientation::vertical: return "vertical";
    case StripeOrientation::both: return "both";
  }
  return "both";
}

StripeOrientation stripe_orientation_from_string(const std::string& s) {
  if (s == "horizontal") return StripeOrientation::horizontal;
  if (s == "vertical") return StripeOrientation::vertical;
  if (s == "both") return StripeOrientation::both;
  throw_bad_input("", "unknown orientation '" + s + "' (horizontal, vertical, both)");
}

bool StripeOptions::validate(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  if (channel != "max" && channel != "gray" && channel != "red" && channel != "green" && channel != "blue")
    return fail("channel must be max, gray, red, green or blue");
  if (!valid_range(hsv_lo1) || !valid_range(hsv_hi1)) return fail("hsv_lo1/hsv_hi1 must have 3 values");
  if (!(hsv_lo2.empty() && hsv_hi2.empty()) && (!valid_range(hsv_lo2) || !valid_range(hsv_hi2)))
    return fail("hsv_lo2/hsv_hi2 must have 3 values or be empty");
  if (ratio_floor < 1 || ratio_floor > 255) return fail("ratio_floor must be in [1, 255]");
  if (median_ksize != 0 && median_ksize != 3 && median_ksize != 5) return fail("median_ksize must be 0, 3 or 5");
  if (tophat_px < 0 || tophat_px > 255) return fail("tophat_px must be in [0, 255]");
  if (threshold < 0 || threshold > 255) return fail("threshold must be in [0, 255] (0 = automatic)");
  if (min_contrast < 0 || min_contrast > 255) return fail("min_contrast must be in [0, 255]");
  if (!(noise_contrast == -1 || (noise_contrast >= 0 && noise_contrast <= 100)))
    return fail("noise_contrast must be -1 (auto) or in [0, 100] (0 = off)");
  if (ridge < 0 || ridge > 1) return fail("ridge must be 0 or 1");
  if (ridge_length_px < 3 || ridge_length_px > 101) return fail("ridge_length_px must be in [3, 101]");
  if (!(ridge_z >= 2 && ridge_z <= 50)) return fail("ridge_z must be in [2, 50]");
  if (saturation_level < 1 || saturation_level > 256) return fail("saturation_level must be in [1, 256]");
  if (!(steger_sigma_px >= 0.5 && steger_sigma_px <= 10)) return fail("steger_sigma_px must be in [0.5, 10]");
  if (max_width_px < 1 || max_width_px > 60) return fail("max_width_px must be in [1, 60]");
  if (max_gap_px < 0) return fail("max_gap_px must be >= 0");
  if (!(max_jump_px > 0)) return fail("max_jump_px must be > 0");
  if (min_points < 2) return fail("min_points must be >= 2");
  if (grid_k < 1 || grid_k > 64) return fail("grid_k must be in [1, 64]");
  if (hysteresis < -1 || hysteresis > 1) return fail("hysteresis must be -1 (auto), 0 or 1");
  if (weak_contrast < 0 || weak_contrast > 255) return fail("weak_contrast must be in [0, 255] (0 = automatic)");
  if (weak_min_points < 0) return fail("weak_min_points must be >= 0 (0 = off)");
  if (refit_narrow < -1 || refit_narrow > 1) return fail("refit_narrow must be -1 (auto), 0 or 1");
  if (!(end_edge_px >= 0 && end_edge_px <= 5)) return fail("end_edge_px must be in [0, 5] (0 = off)");
  if (chroma_box_px < 3 || chroma_box_px > 255) return fail("chroma_box_px must be in [3, 255]");
  if (!(chroma_sigma_px >= 0 && chroma_sigma_px <= 5)) return fail("chroma_sigma_px must be in [0, 5] (0 = off)");
  if (!(min_chroma > 0)) return fail("min_chroma must be > 0");
  if (structure < -1 || structure > 1) return fail("structure must be -1 (auto), 0 or 1");
  if (min_length_px < 0) return fail("min_length_px must be >= 0");
  if (!(max_width_spread > 0)) return fail("max_width_spread must be > 0");
  if (!(max_roughness_px > 0)) return fail("max_roughness_px must be > 0");
  if (!(max_peak_spread > 0)) return fail("max_peak_spread must be > 0");
  if (!(min_coverage >= 0 && min_coverage <= 1)) return fail("min_coverage must be in [0, 1]");
  return true;
}

json to_json(const StripeOptions& o) {
  return json{{"segmentation", to_string(o.segmentation)},
              {"channel", o.channel},
              {"hsv_lo1", o.hsv_lo1},
              {"hsv_hi1", o.hsv_hi1},
              {"hsv_lo2", o.hsv_lo2},
              {"hsv_hi2", o.hsv_hi2},
              {"ratio_floor", o.ratio_floor},
              {"median_ksize", o.median_ksize},
              {"clahe", o.clahe},
              {"tophat_px", o.tophat_px},
              {"threshold", o.threshold},
              {"min_contrast", o.min_contrast},
              {"noise_contrast", o.noise_contrast},
              {"hysteresis", o.hysteresis < 0 ? json("auto") : json(o.hysteresis == 1)},
              {"weak_contrast", o.weak_contrast},
              {"weak_min_points", o.weak_min_points},
              {"ridge", o.ridge},
              {"ridge_length_px", o.ridge_length_px},
              {"ridge_z", o.ridge_z},
              {"saturation_level", o.saturation_level},
              {"method", to_string(o.method)},
              {"steger_sigma_px", o.steger_sigma_px},
              {"orientation", to_string(o.orientation)},
              {"max_width_px", o.max_width_px},
              {"max_gap_px", o.max_gap_px},
              {"max_jump_px", o.max_jump_px},
              {"min_points", o.min_points},
              {"grid_k", o.grid_k},
              {"refit_narrow", o.refit_narrow},
              {"end_edge_px", o.end_edge_px},
              {"chroma_box_px", o.chroma_box_px},
              {"chroma_sigma_px", o.chroma_sigma_px},
              {"min_chroma", o.min_chroma},
              {"structure", o.structure},
              {"min_length_px", o.min_length_px},
              {"max_width_spread", o.max_width_spread},
              {"max_peak_spread", o.max_peak_spread},
              {"min_coverage", o.min_coverage},
              {"max_roughness_px", o.max_roughness_px}};
}

void from_json(const json& j, StripeOptions& o, const std::string& name) {
  if (!j.is_object()) throw_bad_input(name, "stripe options must be a JSON object");
  auto get = [&](const char* key, auto& field) {
    if (!j.contains(key)) return;
    try {
      j.at(key).get_to(field);
    } catch (const json::exception&) {
      throw_bad_input(name, std::string("bad value for '") + key + "'");
    }
  };
  std::string s;
  if (j.contains("segmentation")) {
    get("segmentation", s);
    o.segmentation = segmentation_from_string(s);
  }
  if (j.contains("method")) {
    get("method", s);
    o.method = centre_method_from_string(s);
  }
  if (j.contains("orientation")) {
    get("orientation", s);
    o.orientation = stripe_orientation_from_string(s);
  }
  get("channel", o.channel);
  get("hsv_lo1", o.hsv_lo1);
  get("hsv_hi1", o.hsv_hi1);
  get("hsv_lo2", o.hsv_lo2);
  get("hsv_hi2", o.hsv_hi2);
  get("ratio_floor", o.ratio_floor);
  get("median_ksize", o.median_ksize);
  get("clahe", o.clahe);
  get("tophat_px", o.tophat_px);
  get("threshold", o.threshold);
  get("min_contrast", o.min_contrast);
  get("noise_contrast", o.noise_contrast);
  if (j.contains("hysteresis")) {
    const json& h = j["hysteresis"];
    if (h.is_boolean())
      o.hysteresis = h.get<bool>() ? 1 : 0;
    else if (h.is_string() && h.get<std::string>() == "auto")
      o.hysteresis = -1;
    else if (h.is_number_integer())
      o.hysteresis = h.get<int>();
    else
      throw_bad_input(name, "bad value for 'hysteresis' (true, false or \"auto\")");
  }
  get("weak_contrast", o.weak_contrast);
  get("weak_min_points", o.weak_min_points);
  get("ridge", o.ridge);
  get("ridge_length_px", o.ridge_length_px);
  get("ridge_z", o.ridge_z);
  get("saturation_level", o.saturation_level);
  get("steger_sigma_px", o.steger_sigma_px);
  get("max_width_px", o.max_width_px);
  get("max_gap_px", o.max_gap_px);
  get("max_jump_px", o.max_jump_px);
  get("min_points", o.min_points);
  get("grid_k", o.grid_k);
  get("refit_narrow", o.refit_narrow);
  get("end_edge_px", o.end_edge_px);
  get("chroma_box_px", o.chroma_box_px);
  get("chroma_sigma_px", o.chroma_sigma_px);
  get("min_chroma", o.min_chroma);
  get("structure", o.structure);
  get("min_length_px", o.min_length_px);
  get("max_width_spread", o.max_width_spread);
  get("max_peak_spread", o.max_peak_spread);
  get("min_coverage", o.min_coverage);
  get("max_roughness_px", o.max_roughness_px);
}

double stripe_angle_deg(const Stripe& st) {
  double n = 0, mu = 0, mv = 0;
  for (const auto& p : st.points) n += 1, mu += p.u, mv += p.v;
  if (n < 2) return st.horizontal ? 0.0 : 90.0;
  mu /= n, mv /= n;
  double suu = 0, svv = 0, suv = 0;
  for (const auto& p : st.points)
    suu += (p.u - mu) * (p.u - mu), svv += (p.v - mv) * (p.v - mv), suv += (p.u - mu) * (p.v - mv);
  return std::abs(0.5 * std::atan2(2 * suv, suu - svv)) * 180.0 / CV_PI;  // principal axis
}

bool Stripe::across_at(double s, double* t, double max_gap) const {
  if (points.empty()) return false;
  auto key = [&](const StripePoint& p) { return horizontal ? p.u : p.v; };
  auto val = [&](const StripePoint& p) { return horizontal ? p.v : p.u; };
  auto it = std::lower_bound(points.begin(), points.end(), s,
                             [&](const StripePoint& p, double x) { return key(p) < x; });
  if (it != points.end() && std::abs(key(*it) - s) < 1e-9) {
    *t = val(*it);
    return true;
  }
  if (it == points.begin() || it == points.end()) return false;
  const StripePoint& b = *it;
  const StripePoint& a = *(it - 1);
  const double ds = key(b) - key(a);
  if (ds <= 0 || ds > max_gap) return false;
  const double f = (s - key(a)) / ds;
  *t = val(a) + f * (val(b) - val(a));
  return true;
}

bool profile_centre(const float* p, const unsigned char* sat, int n, int a, int b, int margin,
                    const StripeOptions& o, double* centre, double* width, double* peak) {
  const int lo = std::max(0, a - margin), hi = std::min(n - 1, b + margin);
  if (hi - lo < 2) return false;
  // Local linear background from the two outermost pixels at each end of the window.
  const int nl = std::min(2, a - lo), nh = std::min(2, hi - b);
  double bl = p[lo], xl = lo, bh = p[hi], xh = hi;
  if (nl >= 1) {
    bl = xl = 0;
    for (int i = 0; i < nl; ++i) bl += p[lo + i], xl += lo + i;
    bl /= nl, xl /= nl;
  }
  if (nh >= 1) {
    bh = xh = 0;
    for (int i = 0; i < nh; ++i) bh += p[hi - i], xh += hi - i;
    bh /= nh, xh /= nh;
  }
  const double slope = xh > xl ? (bh - bl) / (xh - xl) : 0.0;
  double w[128];
  const int m = hi - lo + 1;
  if (m > 128) return false;
  int ipk = a;
  double wpk = -1e9;
  for (int i = lo; i <= hi; ++i) {
    w[i - lo] = p[i] - (bl + slope * (i - xl));
    if (i >= a && i <= b && w[i - lo] > wpk) wpk = w[i - lo], ipk = i;
  }
  if (wpk < o.min_contrast) return false;
  double pkpos = ipk;
  if (sat && sat[ipk]) {  // saturated plateau: its middle
    int s0 = ipk, s1 = ipk;
    while (s0 > lo && sat[s0 - 1]) --s0;
    while (s1 < hi && sat[s1 + 1]) ++s1;
    pkpos = 0.5 * (s0 + s1);
  }
  // Centroid and second moment of the positive part.
  double s0 = 0, s1 = 0, s2 = 0;
  for (int i = lo; i <= hi; ++i) {
    const double wi = std::max(0.0, w[i - lo]);
    s0 += wi;
    s1 += wi * i;
  }
  if (s0 <= 0) return false;
  const double cen = s1 / s0;
  for (int i = lo; i <= hi; ++i) {
    const double wi = std::max(0.0, w[i - lo]), d = i - cen;
    s2 += wi * d * d;
  }
  double c = cen, sigma = std::sqrt(s2 / s0);

  if (o.method == CentreMethod::gaussian) {
    // Weighted least squares of ln(w) = c0 + c1 x + c2 x^2, weights w^2 (var(ln w) ~ 1/w^2).
    double A[3][3] = {{0}}, B[3] = {0};
    int left = 0, right = 0, cnt = 0;
    const double floor_w = 0.15 * wpk;
    for (int i = lo; i <= hi; ++i) {
      const double wi = w[i - lo];
      if (wi < floor_w || (sat && sat[i])) continue;
      const double x = i - pkpos, l = std::log(wi), ww = wi * wi;
      const double xs[3] = {1, x, x * x};
      for (int r = 0; r < 3; ++r) {
        for (int q = 0; q < 3; ++q) A[r][q] += ww * xs[r] * xs[q];
        B[r] += ww * xs[r] * l;
      }
      left += x < 0, right += x > 0, ++cnt;
    }
    if (cnt >= 3 && left >= 1 && right >= 1) {
      // A fixed-size Cholesky: cv::solve's overhead dominated the per-centre cost.
      const Eigen::Matrix3d Ae = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(&A[0][0]);
      if (const auto sol = solve_spd(Ae, Eigen::Vector3d(B[0], B[1], B[2]))) {
        const double c1 = (*sol)[1], c2 = (*sol)[2];
        if (c2 < 0) {
          const double g = pkpos - c1 / (2 * c2);
          if (g >= lo && g <= hi) {
            c = g;
            sigma = std::sqrt(-1.0 / (2 * c2));
          }
        }
      }
    }
  } else if (o.method == CentreMethod::steger) {
    // Newton iterations on the first derivative of the continuously Gaussian-smoothed profile.
    const double s = o.steger_sigma_px, is2 = 1.0 / (s * s);
    double y = pkpos;
    bool ok = true;
    for (int it = 0; it < 6; ++it) {
      double g1 = 0, g2 = 0;
      for (int i = lo; i <= hi; ++i) {
        const double t = y - i, g = std::exp(-0.5 * t * t * is2);
        g1 += w[i - lo] * (-t * is2) * g;
        g2 += w[i - lo] * (t * t * is2 - 1.0) * is2 * g;
      }
      if (!(g2 < 0)) {
        ok = false;
        break;
      }
      const double step = std::clamp(-g1 / g2, -1.0, 1.0);
      y += step;
      if (std::abs(step) < 1e-4) break;
    }
    if (ok && y >= lo && y <= hi) c = y;
  }
  *centre = c;
  *width = kFwhmPerSigma * sigma;
  *peak = wpk;
  return true;
}

LaserColour estimate_laser_colour(const cv::Mat& image, const cv::Mat& off, const StripeOptions& o) {
  LaserColour out;
  if (image.empty() || image.channels() != 3) return out;
  const cv::Mat d = light_excess(image, off, o.chroma_box_px);
  // Chroma of the excess (its grey part removed) on every second pixel of every second row, where
  // the excess is light added (grey part >= 0).
  thread_local std::vector<cv::Vec3f> x;
  thread_local std::vector<float> mag, sorted;
  x.clear(), mag.clear();
  x.reserve(d.total() / 4);
  for (int y = 0; y < d.rows; y += 2) {
    const cv::Vec3f* row = d.ptr<cv::Vec3f>(y);
    for (int u = 0; u < d.cols; u += 2) {
      const cv::Vec3f& p = row[u];
      const float g = (p[0] + p[1] + p[2]) / 3;
      if (g < 0) continue;
      const cv::Vec3f c(p[0] - g, p[1] - g, p[2] - g);
      x.push_back(c);
      mag.push_back(float(cv::norm(c)));
    }
  }
  if (x.size() < 100) return out;
  const size_t k = std::max<size_t>(20, x.size() / 500);
  sorted.assign(mag.begin(), mag.end());
  const float cut = float(select_kth_inplace(sorted, sorted.size() - k));
  cv::Vec3d sum(0, 0, 0);
  int n = 0;
  for (size_t i = 0; i < x.size(); ++i)
    if (mag[i] >= cut && mag[i] > 0) sum += cv::Vec3d(x[i]) / double(mag[i]), ++n;
  if (n == 0) return out;
  const double resultant = cv::norm(sum) / n;
  if (!(resultant > 0)) return out;
  out.bgr = sum / cv::norm(sum);
  double along = 0;
  for (size_t i = 0; i < x.size(); ++i)
    if (mag[i] >= cut) along += cv::Vec3d(x[i]).dot(out.bgr);
  out.chroma = along / n;
  out.coloured = resultant >= 0.4 && out.chroma >= o.min_chroma;
  return out;
}

Segmentation resolve_segmentation(const cv::Mat& image, const cv::Mat& off, const StripeOptions& o,
                                  LaserColour* colour) {
  if (o.segmentation == Segmentation::chroma && colour) *colour = estimate_laser_colour(image, off, o);
  if (o.segmentation != Segmentation::automatic) return o.segmentation;
  if (!off.empty()) return Segmentation::difference;
  const LaserColour c = estimate_laser_colour(image, off, o);
  if (colour) *colour = c;
  return c.coloured ? Segmentation::chroma : Segmentation::brightness;
}

cv::Mat stripe_response(const cv::Mat& image, const cv::Mat& off, const StripeOptions& o_in, const LaserColour* colour) {
  CV_Assert(image.depth() == CV_8U && (image.channels() == 1 || image.channels() == 3));
  StripeOptions o = o_in;
  LaserColour lc;
  if (colour) lc = *colour;
  if (o.segmentation == Segmentation::automatic) o.segmentation = resolve_segmentation(image, off, o, colour ? nullptr : &lc);
  cv::Mat r;
  switch (o.segmentation) {
    case Segmentation::automatic:
    case Segmentation::brightness: r = pick_channel(image, o.channel); break;
    case Segmentation::chroma: {
      if (image.channels() != 3) throw_bad_input("", "chroma segmentation needs a colour (BGR) image");
      if (!colour && lc.chroma <= 0) lc = estimate_laser_colour(image, off, o);
      if (!(lc.chroma > 0)) {
        r = cv::Mat::zeros(image.size(), CV_8U);  // no colour at all: no stripe
        break;
      }
      // Gain: the laser's chroma excess at about 100 grey levels (min_contrast keeps its meaning).
      r = chroma_response(image, lc.bgr, std::clamp(100.0 / lc.chroma, 1.0, 4.0), o.chroma_box_px, o.chroma_sigma_px);
      break;
    }
    case Segmentation::difference:
    case Segmentation::ratio: {
      if (off.empty()) throw_bad_input("", to_string(o.segmentation) + " segmentation needs the laser-off frame");
      check_size(off.size(), image.size(), "", "the image is", "", "the laser-off frame");
      if (off.type() != image.type()) throw_bad_input("", "the laser-off frame is of another type than the image");
      const cv::Mat on1 = pick_channel(image, o.channel), off1 = pick_channel(off, o.channel);
      if (o.segmentation == Segmentation::difference) {
        cv::subtract(on1, off1, r);
      } else {
        r = ratio_response(on1, off1, o.ratio_floor);
      }
      break;
    }
    case Segmentation::red:
    case Segmentation::green: {
      if (image.channels() != 3) throw_bad_input("", "colour segmentation needs a colour (BGR) image");
      cv::Mat hsv, mask, mask2;
      cv::cvtColor(image, hsv, cv::COLOR_BGR2HSV);
      const bool red = o.segmentation == Segmentation::red;
      const std::vector<int> lo1 = red ? o.hsv_lo1 : std::vector<int>{40, 50, 50};
      const std::vector<int> hi1 = red ? o.hsv_hi1 : std::vector<int>{80, 255, 255};
      cv::inRange(hsv, cv::Scalar(lo1[0], lo1[1], lo1[2]), cv::Scalar(hi1[0], hi1[1], hi1[2]), mask);
      if (red && !o.hsv_lo2.empty()) {
        cv::inRange(hsv, cv::Scalar(o.hsv_lo2[0], o.hsv_lo2[1], o.hsv_lo2[2]),
                    cv::Scalar(o.hsv_hi2[0], o.hsv_hi2[1], o.hsv_hi2[2]), mask2);
        cv::bitwise_or(mask, mask2, mask);
      }
      std::vector<cv::Mat> ch;
      cv::split(hsv, ch);
      r = cv::Mat::zeros(image.size(), CV_8U);
      ch[2].copyTo(r, mask);
      break;
    }
  }
  if (o.median_ksize > 0) {
    cv::Mat t;
    cv::medianBlur(r, t, o.median_ksize);
    r = t;
  }
  if (o.tophat_px > 0) {
    cv::Mat t;
    cv::morphologyEx(r, t, cv::MORPH_TOPHAT,
                     cv::getStructuringElement(cv::MORPH_RECT, {o.tophat_px, o.tophat_px}));
    r = t;
  }
  if (o.clahe) {
    cv::Mat t;
    cv::createCLAHE(2.0, {8, 8})->apply(r, t);
    r = t;
  }
  return r;
}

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

StripeSet extract_stripes(const cv::Mat& image, const cv::Mat& off, const StripeOptions& o_in) {
  std::string why;
  if (!o_in.validate(&why)) throw_bad_input("", "stripe options: " + why);
  if (image.empty()) throw_bad_input("", "empty image");
  if (image.cols > 65535 || image.rows > 65535) throw_bad_input("", "image larger than 65535 px");
  LaserColour colour;
  StripeOptions o = o_in;
  o.segmentation = resolve_segmentation(image, off, o_in, &colour);
  const bool colour_seg = o.segmentation == Segmentation::red || o.segmentation == Segmentation::green ||
                          o.segmentation == Segmentation::chroma;
  if (o.structure < 0) o.structure = o.segmentation == Segmentation::chroma ? 1 : 0;
  cv::Mat r = stripe_response(image, off, o, &colour);
  // Ratio: the stripe pixels are found on the difference (the ratio lifts dark surfaces' noise),
  // the centres measured on the ratio.
  cv::Mat det = r;
  if (o.segmentation == Segmentation::ratio) {
    StripeOptions d = o;
    d.segmentation = Segmentation::difference;
    det = stripe_response(image, off, d);
  }
  // Saturation is judged on the laser-on input itself (a clipped top is clipped in any response).
  // Chroma: the stripe pixels are found on the chroma, the centres measured on the laser's own
  // channel, sampled at full resolution (a camera's chroma is not) and judged there for saturation.
  cv::Mat sat;
  if (o.segmentation == Segmentation::chroma) {
    std::vector<cv::Mat> ch;
    cv::split(image, ch);
    const int k = colour.bgr[0] >= colour.bgr[1] && colour.bgr[0] >= colour.bgr[2] ? 0 : colour.bgr[1] >= colour.bgr[2] ? 1 : 2;
    sat = ch[size_t(k)];
    r = sat;
  } else if (!colour_seg) {
    sat = pick_channel(image, o.channel);
  }
  StripeSet set;
  set.segmentation_used = o.segmentation;
  if (o.segmentation == Segmentation::chroma) set.laser_bgr = colour.bgr;
  int background = 0;
  double sigma = 0;
  set.threshold_used = o.threshold > 0 ? o.threshold : auto_threshold(det, o.min_contrast, &background, &sigma);
  // A response of the laser light alone: the contrast a stripe needs from its noise, not a fixed level.
  StripeOptions strong = o;
  if (o.noise_contrast > 0 && o.threshold == 0 && o.grid_k == 1 &&
      (o.segmentation == Segmentation::difference || o.segmentation == Segmentation::ratio)) {
    strong.min_contrast = std::clamp(int(std::ceil(o.noise_contrast * sigma)), 4, std::max(4, o.min_contrast));
    set.threshold_used = auto_threshold(det, strong.min_contrast);
  }
  // Hysteresis (automatic threshold only): runs down to weak_contrast over the background join a
  // stripe that reaches the threshold elsewhere (dim parts: grazing incidence, far surfaces).
  StripeOptions weak = strong;
  weak.min_contrast = o.weak_contrast > 0 ? std::min(o.weak_contrast, strong.min_contrast)
                                          : std::clamp(int(std::ceil(6.0 * sigma)), 4, std::max(4, strong.min_contrast));
  const int low = o.hysteresis == 1 && o.threshold == 0 ? std::clamp(background + std::max(1, weak.min_contrast), 1, 255) : 0;
  StripeOptions guided = weak;  // fill_gaps: at a known position, 4 sigma of the noise
  guided.min_contrast = std::min(weak.min_contrast, std::max(3, int(std::ceil(4.0 * sigma))));
  // Dim stripes by their direction (a response of the laser light alone, full resolution).
  const bool ridge = o.ridge == 1 && o.threshold == 0 && o.grid_k == 1 &&
                     (o.segmentation == Segmentation::difference || o.segmentation == Segmentation::ratio);
  cv::Mat ridge_mask, ridge_r;
  StripeOptions dim = weak;
  if (ridge) {
    RidgeSupportOptions ro;
    ro.half_length_px = o.ridge_length_px / 2;
    ro.z = o.ridge_z;
    ridge_mask = ridge_support(det, ro).mask;
    r.convertTo(ridge_r, CV_32F);
    cv::GaussianBlur(ridge_r, ridge_r, {0, 0}, ro.sigma_px);
    // The centre's contrast gate on the smoothed response: 3 sigma of its own noise (MAD over every
    // 4th pixel and row; the stripes are a few % of them).
    std::vector<double> smp;
    for (int y = 0; y < ridge_r.rows; y += 4)
      for (int x = 0; x < ridge_r.cols; x += 4) smp.push_back(ridge_r.at<float>(y, x));
    dim.min_contrast = std::min(weak.min_contrast, std::max(1, int(std::ceil(3.0 * mad_sigma(std::move(smp))))));
  }
  if (o.grid_k == 1) {
    set.stripes = extract_at(det, r, sat, set.threshold_used, low, strong, weak, guided, ridge_mask, ridge_r, &dim);
    if (o.end_edge_px > 0 && !off.empty()) end_edge::refine(off, set.stripes, o.end_edge_px);
  } else {
    // Seed 004's k x k segmentation: block means, then the same centre line at block scale.
    const int k = o.grid_k;
    const int gw = r.cols / k, gh = r.rows / k;
    if (gw < 3 || gh < 3) throw_bad_input("", "grid_k " + std::to_string(k) + " is too coarse for the image");
    cv::Mat small;
    cv::resize(r(cv::Rect(0, 0, gw * k, gh * k)), small, {gw, gh}, 0, 0, cv::INTER_AREA);
    StripeOptions g = o;
    g.max_width_px = std::max(3, o.max_width_px / k);
    g.max_gap_px = std::max(1, o.max_gap_px / k);
    g.min_points = std::max(3, o.min_points / k);
    g.min_contrast = std::max(1, int(std::lround(o.min_contrast * std::min(1.0, 3.0 / k))));
    g.steger_sigma_px = std::max(0.5, o.steger_sigma_px / k);
    // A stripe a few pixels wide is diluted in a block mean: threshold the block image itself.
    const int thr = o.threshold > 0 ? std::max(1, int(std::lround(o.threshold * std::min(1.0, 3.0 / k))))
                                    : auto_threshold(small, g.min_contrast);
    set.threshold_used = thr;
    set.stripes = extract_at(small, small, cv::Mat(), thr, 0, g, g, g);
    for (auto& st : set.stripes)
      for (auto& p : st.points) {
        p.u = (p.u + 0.5) * k - 0.5;
        p.v = (p.v + 0.5) * k - 0.5;
        p.width *= k;
      }
    for (auto& st : set.stripes) st.end_lo = (st.end_lo + 0.5) * k - 0.5, st.end_hi = (st.end_hi + 0.5) * k - 0.5;
  }
  set.crossings = find_crossings(set.stripes);
  fill_crossings(set.stripes, set.crossings);
  return set;
}

cv::Mat draw_stripes(const cv::Mat& image, const StripeSet& set) {
  cv::Mat out;
  if (image.channels() == 1)
    cv::cvtColor(image, out, cv::COLOR_GRAY2BGR);
  else
    out = image.clone();
  static const cv::Scalar colours[] = {{0, 255, 0}, {255, 255, 0}, {255, 0, 255}, {0, 255, 255},
                                       {255, 128, 0}, {128, 0, 255}};
  constexpr int shift = 4;
  constexpr double scale = 1 << shift;
  for (const auto& st : set.stripes) {
    const cv::Scalar c = colours[size_t(st.id) % 6];
    std::vector<cv::Point> line;
    auto flush = [&] {
      if (line.size() >= 2) cv::polylines(out, line, false, c, 1, cv::LINE_AA, shift);
      line.clear();
    };
    double prev = -1e9;
    for (const auto& p : st.points) {
      const double s = st.horizontal ? p.u : p.v;
      if (s - prev > 1.5) flush();
      line.emplace_back(int(std::lround(p.u * scale)), int(std::lround(p.v * scale)));
      prev = s;
    }
    flush();
    if (!st.points.empty()) {
      const auto& p = st.points.front();
      cv::putText(out, std::to_string(st.id), {int(p.u) + 3, int(p.v) - 3}, cv::FONT_HERSHEY_SIMPLEX, 0.4, c, 1);
    }
  }
  for (const auto& x : set.crossings) {
    cv::drawMarker(out, {int(std::lround(x.uv.x)), int(std::lround(x.uv.y))}, {0, 0, 255}, cv::MARKER_CROSS, 15, 1);
  }
  return out;
}

json to_json(const StripeSet& set, const std::string& camera) {
  json stripes = json::array();
  for (const auto& st : set.stripes) {
    json pts = json::array();
    for (const auto& p : st.points) pts.push_back({p.u, p.v, p.width, p.peak});
    stripes.push_back({{"id", st.id},
                       {"camera", camera},
                       {"orientation", st.horizontal ? "horizontal" : "vertical"},
                       {"points", std::move(pts)}});
  }
  json crossings = json::array();
  for (const auto& x : set.crossings)
    crossings.push_back({{"camera", camera}, {"stripes", {x.horizontal_id, x.vertical_id}}, {"uv", {x.uv.x, x.uv.y}}});
  return json{{"stripes", std::move(stripes)}, {"crossings", std::move(crossings)}};
}

}  // namespace binocle
