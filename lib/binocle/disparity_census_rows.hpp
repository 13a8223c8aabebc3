// Internal to disparity_census*.cpp: the row stages of census_sgm over a set of SIMD primitives K.
// Each translation unit includes this with its own K defined in an anonymous namespace, so every
// instantiation has internal linkage (nothing compiled with -mavx512* can be picked by the linker
// for the AVX2 build). For the same reason this header uses no std:: templates.
//
// K provides (see disparity_census.cpp for the reference semantics):
//   census_row(centre, step, W, out)           Kernels::census_row
//   hamming_row(cl, rrev, W, D, out)           out[x*D+d] = popcount(cl[x] ^ rrev[W-1-x+d])
//   add_ad(l, grev, W, D, cap, out)            out[x*D+d] = min(out + min(|l[x] - grev[W-1-x+d]|, cap),
//                                              kMaxPixelCost)
//   horizontal_sum(ham, W, D, slot)            slot(x) = ham(x-1) + ham(x) + ham(x+1), clamped x, in
//                                              K's own layout (a uint16 ring slot of W·D)
//   mean3(s0, s1, s2, n, cost)                 cost[i] = round((s0+s1+s2)[i] / 9) (mulhrs 3641)
//   paths_step<N, Final>(...)                  one SGM step of N paths at one pixel
//   winner(t, D, bmin)                         first d with t[d] == bmin
//   second(t, D, best)                         min of t outside best ± 1
//   confidences(bmin, second, n, out)          out[i] = float(1 - bmin[i] / second[i]) in double, 0 if second 0
//
// No include guard: disparity_census_hwy.cpp includes this once per Highway target, inside that
// target's #pragma region, with BINOCLE_CENSUS_ROWS_NS naming the target's namespace (templates
// take the target options of their definition, so each target needs its own copy of Rows).
#include <cstdlib>

#include "binocle/disparity_census_kernels.hpp"

namespace binocle::detail::census {
#ifdef BINOCLE_CENSUS_ROWS_NS
namespace BINOCLE_CENSUS_ROWS_NS {
#endif

constexpr int kPrefetchAhead = 8;  // pixels

template <class K>
struct Rows {
  static int imin(int a, int b) { return a < b ? a : b; }
  static int imax(int a, int b) { return a > b ? a : b; }

  // Hamming costs of row y: out[x*D + d] = popcount(census_l(x) ^ census_r(x - d)), the right
  // column clamped at 0 (the left margin gets its constant cost later). rrev is the right census
  // row reversed and padded: rrev[i] = census_r(W-1-i), = census_r(0) for i >= W, so that the D
  // right pixels of one left pixel are contiguous and increasing in d.
  static void hamming_row(const Ctx& c, int y, uint64_t* rrev, uint8_t* out) {
    const int W = c.W, D = c.D;
    const uint64_t* cl = c.census_l + size_t(y) * W;
    const uint64_t* cr = c.census_r + size_t(y) * W;
    for (int i = 0; i < W; ++i) rrev[i] = cr[W - 1 - i];
    for (int i = W; i < W + D; ++i) rrev[i] = cr[0];
    K::hamming_row(cl, rrev, W, D, out);
  }

  // AD-census (Mei et al. 2011, in its plain truncated form): adds min(|I_l(x) - I_r(x - d)|,
  // ad_cap) to the Hamming costs of row y, the sum clamped at kMaxPixelCost. With grey levels and
  // census bits on one scale it breaks census ties on smooth ramps and repetitive texture. grev is
  // the right grey row reversed like rrev (x - d < 0 reads column 0: those costs are replaced).
  static void add_ad_row(const Ctx& c, int y, uint8_t* grev, uint8_t* out) {
    const int W = c.W, D = c.D;
    const uint8_t* l = c.grey + size_t(y) * c.grey_step;
    const uint8_t* r = c.grey_r + size_t(y) * c.grey_r_step;
    for (int i = 0; i < W; ++i) grev[i] = r[W - 1 - i];
    for (int i = W; i < W + D + 64; ++i) grev[i] = r[0];
    K::add_ad(l, grev, W, D, uint8_t(c.ad_cap), out);
  }

  static void pixel_costs(const Ctx& c, const PassView& st, int y, uint8_t* out) {
    hamming_row(c, y, st.rrev, out);
    if (c.ad_cap > 0) add_ad_row(c, y, st.grev, out);
  }

  // Matching costs of row y for all x (W×D, uint8, Hamming units): the census Hamming distance (plus
  // the AD term), or with cost_window 3 its mean over the 3×3 neighbourhood (rounded). Matches
  // leaving the right image (x - d < 0) cost outside_cost.
  static void row_costs(const Ctx& c, const PassView& st, int y, uint8_t* cost) {
    const int W = c.W, D = c.D;
    if (c.cost_window <= 1) {
      pixel_costs(c, st, y, cost);
    } else {
      const int rows[3] = {imax(0, y - 1), y, imin(c.H - 1, y + 1)};
      const uint16_t* h[3];
      for (int k = 0; k < 3; ++k) {
        const int r = rows[k], slot = r % 3;
        if (st.hsum_row[slot] != r) {
          pixel_costs(c, st, r, st.ham);
          K::horizontal_sum(st.ham, W, D, st.hsum[slot]);
          st.hsum_row[slot] = r;
        }
        h[k] = st.hsum[slot];
      }
      K::mean3(h[0], h[1], h[2], size_t(W) * D, cost);  // exactly W·D bytes: the next row may be the other pass's
    }
    for (int x = 0; x < imin(W, D); ++x)
      for (int d = x + 1; d < D; ++d) cost[size_t(x) * D + d] = c.outside_cost;
  }

  // Aggregates the paths of one pass for row y into sum_row (W×D): stored (Final false), or added
  // to other_row (the opposite pass's sum of this row; Final true: also st.bmin and st.rmin).
  // Dir = +1: forward pass (rows downwards, x rightwards; paths →, ↓, ↘, ↙); -1: backward pass.
  // A diagonal whose predecessor is (x - s, y - Dir) uses slot (x - s·i) mod W in the pass's i-th
  // row, so that it reads its predecessor from, and writes its own values to, the same slot.
  template <int Dir, bool Final>
  static void aggregate_row(const Ctx& c, const PassView& st, int i, int y, uint16_t* sum_row,
                            const uint16_t* other_row) {
    const int W = c.W, D = c.D;
    const bool first_row = i == 0;
    const int x_begin = Dir > 0 ? 0 : W - 1, x_end = Dir > 0 ? W : -1;
    const uint8_t* img = c.grey + size_t(y) * c.grey_step;
    const uint8_t* img_prev = first_row ? img : img - Dir * ptrdiff_t(c.grey_step);
    const uint16_t* zero = st.zero;
    uint16_t* h = st.h;
    uint16_t hmin = 0;
    const uint8_t* costs = c.costs + size_t(y) * W * D;
    const int shift = int((int64_t(i) * Dir) % W);  // slot offsets of the diagonals in this row
    const int P2 = c.P2;
    const int* p2_of = c.p2_lut;  // P2 by |ΔI|
    const int ahead = kPrefetchAhead * Dir;
    for (int x = x_begin; x != x_end; x += Dir) {
      const uint8_t* cost = costs + size_t(x) * D;
      if (Final && x + ahead >= 0 && x + ahead < W) {
        // The opposite pass wrote this row long ago: its sums and costs come from DRAM, in an
        // order (x descending for Dir -1) the hardware prefetcher does not follow well.
        const char* o = reinterpret_cast<const char*>(other_row + size_t(x + ahead) * D);
        for (int b = 0; b < 2 * D; b += 64) __builtin_prefetch(o + b);
        const char* q = reinterpret_cast<const char*>(cost + ptrdiff_t(ahead) * D);
        for (int b = 0; b < D; b += 64) __builtin_prefetch(q + b);
      }
      uint16_t* sum = sum_row + size_t(x) * D;
      const uint16_t* other = Final ? other_row + size_t(x) * D : zero;
      const bool first_x = x == x_begin;
      const int xa = x - Dir, xb = x + Dir;  // predecessors of the diagonals in the previous row
      const bool start_a = first_row || first_x, start_b = first_row || xb < 0 || xb >= W;
      int sa = x - shift, sb = x + shift;
      sa += sa < 0 ? W : sa >= W ? -W : 0;
      sb += sb < 0 ? W : sb >= W ? -W : 0;
      uint16_t* L[3] = {st.buf[0] + size_t(x) * D, st.buf[1] + size_t(sa) * D, st.buf[2] + size_t(sb) * D};
      const int i0 = img[x];
      const uint16_t* pred[4] = {first_x ? zero : h, first_row ? zero : L[0], start_a ? zero : L[1],
                                 start_b ? zero : L[2]};
      const uint16_t pmin[4] = {first_x ? uint16_t(0) : hmin, first_row ? uint16_t(0) : st.mins[0][x],
                                start_a ? uint16_t(0) : st.mins[1][sa], start_b ? uint16_t(0) : st.mins[2][sb]};
      const int p2[4] = {first_x ? P2 : p2_of[std::abs(i0 - img[xa])], p2_of[std::abs(i0 - img_prev[x])],
                         start_a ? P2 : p2_of[std::abs(i0 - img_prev[xa])],
                         start_b ? P2 : p2_of[std::abs(i0 - img_prev[xb])]};
      uint16_t* out[4] = {h, L[0], L[1], L[2]};
      uint16_t omin[4];
      uint16_t* rmin = Final ? st.rmin + (W - 1 - x) : nullptr;
      uint16_t* smin = Final ? &st.bmin[size_t(x)] : nullptr;
      if (c.diagonals) {
        K::template paths_step<4, Final>(cost, pred, pmin, out, omin, p2, c.P1, D, sum, other, st.acc, rmin, smin);
        st.mins[1][sa] = omin[2];
        st.mins[2][sb] = omin[3];
      } else {
        K::template paths_step<2, Final>(cost, pred, pmin, out, omin, p2, c.P1, D, sum, other, st.acc, rmin, smin);
      }
      st.mins[0][x] = omin[1];
      hmin = omin[0];
    }
  }

  // total: W×D summed costs of row y (modified temporarily), with bmin and rmin from its
  // aggregation. Writes the row's disparity and confidence.
  static void finalize_row(const Ctx& c, const Finish& f, int y, uint16_t* total, const uint16_t* bmins,
                           const uint16_t* rmin) {
    const int W = c.W, D = c.D;
    float* disp = f.disparity + size_t(y) * f.disparity_step;
    float* conf = f.confidence + size_t(y) * f.confidence_step;
    uint8_t* mcost = f.match_cost ? f.match_cost + size_t(y) * f.match_cost_step : nullptr;
    const uint8_t* costs = c.costs + size_t(y) * W * D;
    const uint64_t* census_l = c.census_l + size_t(y) * W;
    const float inf = __builtin_huge_valf();  // not std::numeric_limits: no shared template instances
    // By blocks of 16 pixels: winners and runners-up, then the confidences together (divisions
    // in a vector, off the per-pixel branches), then the checks.
    constexpr int kBlock = 16;
    int bests[kBlock];
    uint16_t seconds[kBlock];
    float confs[kBlock];
    for (int x = 0; x < W; ++x) {
      const int i = x % kBlock;
      if (i == 0) {
        const int n = imin(kBlock, W - x);
        for (int j = 0; j < n; ++j) {
          uint16_t* tj = total + size_t(x + j) * D;
          bests[j] = K::winner(tj, D, bmins[x + j]);
          seconds[j] = K::second(tj, D, bests[j]);  // outside best ± 1
        }
        K::confidences(bmins + x, seconds, n, confs);
      }
      uint16_t* t = total + size_t(x) * D;
      const int best = bests[i];
      const float confidence = confs[i];
      bool valid = confidence >= f.uniqueness;
      const bool outside = best > x;  // the match leaves the right image
      if (outside && !f.left_margin) valid = false;
      if (valid && f.lr_check && !outside) {
        const int xr = x - best;
        uint16_t m = 0xFFFF;
        for (int d = imax(0, best - f.lr_max_diff); d <= imin(D - 1, best + f.lr_max_diff); ++d)
          if (xr + d < W && total[size_t(xr + d) * D + d] < m) m = total[size_t(xr + d) * D + d];
        if (m > rmin[size_t(W - 1 - xr)]) valid = false;
      }
      if (mcost) {
        // A pixel with fewer than kMinCensusBits neighbours darker than itself (a uniform patch has
        // none) matches at every disparity; its cost says nothing.
        const bool structured = __builtin_popcountll(census_l[x]) >= kMinCensusBits;
        mcost[x] = valid && structured ? costs[size_t(x) * D + best] : uint8_t(255);
      }
      if (!valid) {
        disp[x] = inf;
        conf[x] = 0;
        continue;
      }
      float d = float(best);
      if (f.subpixel != 0 && best > 0 && best < D - 1) {
        const float c0 = t[best - 1], c1 = t[best], c2 = t[best + 1];
        float off = 0;
        if (f.subpixel == 1) {  // parabola
          const float den = c0 - 2 * c1 + c2;
          if (den > 0) off = (c0 - c2) / (2 * den);
        } else {  // equiangular
          const float den = c0 - c1 > c2 - c1 ? c0 - c1 : c2 - c1;
          if (den > 0) off = (c0 - c2) / (2 * den);
        }
        d += off < -0.5f ? -0.5f : off > 0.5f ? 0.5f : off;
      }
      disp[x] = d;
      conf[x] = confidence;
    }
  }

  static constexpr Kernels table(const char* name) {
    return Kernels{name,
                   &K::census_row,
                   &row_costs,
                   {{&aggregate_row<-1, false>, &aggregate_row<-1, true>},
                    {&aggregate_row<+1, false>, &aggregate_row<+1, true>}},
                   &finalize_row};
  }
};

#ifdef BINOCLE_CENSUS_ROWS_NS
}  // namespace BINOCLE_CENSUS_ROWS_NS
#endif
}  // namespace binocle::detail::census
