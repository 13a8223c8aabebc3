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
#include "binocle/stripes_internal.hpp"
#include "binocle/stripes_kernels.hpp"
#include "binocle/stripes_ridge.hpp"
#include "binocle/image_size.hpp"

namespace binocle {

using stripes_detail::auto_threshold;
using stripes_detail::fill_crossings;
using stripes_detail::find_crossings;
using stripes_detail::locate_ends_profile;
using stripes_detail::pick_channel;
using stripes_detail::refine_ends_on_edges;

namespace {

constexpr double kFwhmPerSigma = 2.3548200450309493;  // 2 sqrt(2 ln 2)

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

}  // namespace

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
    if (o.end_edge_px > 0 && !off.empty()) refine_ends_on_edges(off, set.stripes, o.end_edge_px);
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