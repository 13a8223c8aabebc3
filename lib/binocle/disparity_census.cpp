// Our matcher: 9×7 census + Hamming cost, plus the truncated absolute grey-level difference
// (AD-census, optional), optionally averaged over a 3×3 box; semi-global
// aggregation (Hirschmüller 2008) over 4 or 8 paths on uint16 costs with AVX2, and a
// winner-take-all with uniqueness, left-right check and sub-pixel refinement done row by row.
//
// Memory/threads: the aggregated cost S(x, y, d) of the forward paths (→, ↘, ↓, ↙) and of the
// backward paths (←, ↖, ↑, ↗) are computed by two threads walking the rows in opposite directions.
// Whichever thread reaches a row first computes its matching costs C(x, y, d) into a W×H×D byte
// volume and stores its row sum in the one W×H×D uint16 volume; the second reads both, adds its
// own sum and finalizes the row (the winner's minimum and the right-image minima come out of its
// last path, then disparity and confidence). So each volume is written once and read once, both
// cores are busy, and the result does not depend on timing.
#include <algorithm>
#include <array>
#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <memory>
#include <thread>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <sys/mman.h>

#if defined(__AVX2__)
#include <immintrin.h>
#endif

#include "binocle/disparity.hpp"

namespace binocle::detail {
namespace {

constexpr uint16_t kPadValue = 0x3FFF;  // P(-1) and P(D): never the minimum (L <= 63 + ad_cap + P2 <= 8063)
constexpr int kCensusW = 9, kCensusH = 7;
// Cost of a match that leaves the right image (left margin): census only / with the AD term.
constexpr uint8_t kOutsideCost = 24, kOutsideCostAd = 36;

// 64-byte aligned, not zero-initialised storage (the volume is large; page faults are paid once
// per size because the workspace is reused by the next call on the same thread).
struct AlignedBuffer {
  void* p = nullptr;
  size_t bytes = 0;
  void reserve(size_t n) {
    if (n <= bytes) return;
    std::free(p);
    bytes = (n + 4095) / 4096 * 4096;
    p = std::aligned_alloc(4096, bytes);
    if (!p) throw std::bad_alloc();
#ifdef MADV_HUGEPAGE
    madvise(p, bytes, MADV_HUGEPAGE);
#endif
  }
  ~AlignedBuffer() { std::free(p); }
  template <class T>
  T* as() const { return static_cast<T*>(p); }
};

// 9×7 census of an 8-bit image: bit k set when neighbour k is darker than the centre. Borders
// replicate.
void census_9x7(const cv::Mat& grey, cv::Mat& padded, cv::Mat& out) {
  cv::copyMakeBorder(grey, padded, kCensusH / 2, kCensusH / 2, kCensusW / 2, kCensusW / 2, cv::BORDER_REPLICATE);
  out.create(grey.size(), CV_64FC1);  // used as uint64 storage
  cv::parallel_for_(cv::Range(0, grey.rows), [&](const cv::Range& r) {
    for (int y = r.start; y < r.end; ++y) {
      uint64_t* o = reinterpret_cast<uint64_t*>(out.ptr(y));
      const uint8_t* c = padded.ptr<uint8_t>(y + kCensusH / 2) + kCensusW / 2;
      std::fill(o, o + grey.cols, uint64_t(0));
      int bit = 0;
      for (int dy = -kCensusH / 2; dy <= kCensusH / 2; ++dy) {
        const uint8_t* n = padded.ptr<uint8_t>(y + kCensusH / 2 + dy) + kCensusW / 2;
        for (int dx = -kCensusW / 2; dx <= kCensusW / 2; ++dx) {
          if (dx == 0 && dy == 0) continue;
          const uint8_t* nn = n + dx;
          for (int x = 0; x < grey.cols; ++x) o[x] |= uint64_t(nn[x] < c[x]) << bit;
          ++bit;
        }
      }
    }
  });
}

// One SGM step of N paths for one pixel:
//   L_k(d) = C(d) + min(P_k(d), P_k(d±1) + P1, minP_k + P2_k) - minP_k
// pred[k]: the D values of path k's predecessor; out[k] may be the same buffer (in-place update:
// P(d±1) come from registers, and each block is loaded before the previous one is stored). A zero
// predecessor with minimum 0 starts a path (L = C). sum = Σ_k L_k (+ other, the opposite pass's
// sum, when given). Each path's min_d L goes to omin.
#if defined(__AVX2__)
// One path of paths_step. Mode 0: acc = other + L; 1: acc += L; 2: sum = acc + L, and with Final
// also smin = min_d sum and rmin[d] = min(rmin[d], sum[d]) (the winner and the left-right check
// read these instead of scanning the row again).
template <int Mode, bool Final = false>
inline uint16_t path_avx2(const uint8_t* cost, const uint16_t* q, uint16_t pmin, uint16_t* o, int p2, __m256i vP1,
                          int D, uint16_t* acc, uint16_t* sum, const uint16_t* other, uint16_t* rmin = nullptr,
                          uint16_t* smin = nullptr) {
  const __m256i pad = _mm256_set1_epi16(int16_t(kPadValue));
  const __m256i vMin = _mm256_set1_epi16(int16_t(pmin));
  const __m256i vMinP2 = _mm256_set1_epi16(int16_t(std::min(int(pmin) + p2, 0x7FFF)));
  __m256i run_min = _mm256_set1_epi16(-1), sum_min = run_min;
  __m256i prev = pad, cur = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(q));
  for (int d = 0; d < D; d += 16) {
    const __m256i next = d + 16 < D ? _mm256_loadu_si256(reinterpret_cast<const __m256i*>(q + d + 16)) : pad;
    // P(d-1) and P(d+1): cur shifted by one element, filled from prev / next.
    const __m256i lo = _mm256_alignr_epi8(cur, _mm256_permute2x128_si256(prev, cur, 0x21), 14);
    const __m256i hi = _mm256_alignr_epi8(_mm256_permute2x128_si256(cur, next, 0x21), cur, 2);
    const __m256i c = _mm256_cvtepu8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(cost + d)));
    __m256i t = _mm256_min_epu16(cur, _mm256_adds_epu16(_mm256_min_epu16(lo, hi), vP1));
    t = _mm256_min_epu16(t, vMinP2);
    const __m256i l = _mm256_sub_epi16(_mm256_add_epi16(c, t), vMin);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(o + d), l);
    run_min = _mm256_min_epu16(run_min, l);
    __m256i* a = reinterpret_cast<__m256i*>(acc + d);
    if constexpr (Mode == 0) {
      _mm256_storeu_si256(a, _mm256_add_epi16(l, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(other + d))));
    } else if constexpr (Mode == 1) {
      _mm256_storeu_si256(a, _mm256_add_epi16(_mm256_loadu_si256(a), l));
    } else {
      const __m256i s = _mm256_add_epi16(_mm256_loadu_si256(a), l);
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(sum + d), s);
      if constexpr (Final) {
        sum_min = _mm256_min_epu16(sum_min, s);
        __m256i* r = reinterpret_cast<__m256i*>(rmin + d);
        _mm256_storeu_si256(r, _mm256_min_epu16(_mm256_loadu_si256(r), s));
      }
    }
    prev = cur;
    cur = next;
  }
  if constexpr (Final) {
    const __m128i s8 = _mm_min_epu16(_mm256_castsi256_si128(sum_min), _mm256_extracti128_si256(sum_min, 1));
    *smin = uint16_t(_mm_cvtsi128_si32(_mm_minpos_epu16(s8)) & 0xFFFF);
  }
  const __m128i m8 = _mm_min_epu16(_mm256_castsi256_si128(run_min), _mm256_extracti128_si256(run_min, 1));
  return uint16_t(_mm_cvtsi128_si32(_mm_minpos_epu16(m8)) & 0xFFFF);
}
#endif

// other: the opposite pass's sum, or zeros. Final: the row is complete here; also *smin =
// min_d sum and rmin[d] = min(rmin[d], sum[d]) (rmin: this pixel's window of the right-image minima).
template <int N, bool Final>
inline void paths_step(const uint8_t* cost, const uint16_t* const* pred, const uint16_t* pmin, uint16_t* const* out,
                       uint16_t* omin, const int* p2, int P1, int D, uint16_t* sum, const uint16_t* other,
                       uint16_t* acc, uint16_t* rmin, uint16_t* smin) {
  static_assert(N >= 2);
#if defined(__AVX2__)
  const __m256i vP1 = _mm256_set1_epi16(int16_t(P1));
  omin[0] = path_avx2<0>(cost, pred[0], pmin[0], out[0], p2[0], vP1, D, acc, sum, other);
  for (int k = 1; k < N - 1; ++k)
    omin[k] = path_avx2<1>(cost, pred[k], pmin[k], out[k], p2[k], vP1, D, acc, sum, other);
  omin[N - 1] =
      path_avx2<2, Final>(cost, pred[N - 1], pmin[N - 1], out[N - 1], p2[N - 1], vP1, D, acc, sum, other, rmin, smin);
#else
  for (int k = 0; k < N; ++k) {
    const uint16_t* q = pred[k];
    uint16_t* o = out[k];
    omin[k] = 0xFFFF;
    int before = kPadValue;  // q[d-1] before it was overwritten
    for (int d = 0; d < D; ++d) {
      const int a = q[d], e = d + 1 < D ? q[d + 1] : kPadValue;
      const int t = std::min({a, std::min(before, e) + P1, int(pmin[k]) + p2[k]});
      const uint16_t l = uint16_t(cost[d] + t - pmin[k]);
      before = a;
      o[d] = l;
      omin[k] = std::min(omin[k], l);
      acc[d] = k == 0 ? l : uint16_t(acc[d] + l);
    }
  }
  uint16_t m = 0xFFFF;
  for (int d = 0; d < D; ++d) {
    sum[d] = uint16_t(acc[d] + other[d]);
    if constexpr (Final) {
      m = std::min(m, sum[d]);
      rmin[d] = std::min(rmin[d], sum[d]);
    }
  }
  if constexpr (Final) *smin = m;
#endif
}

inline int adaptive_p2(int P1, int P2, int gradient, int i0, int i1) {
  if (gradient <= 0) return P2;
  const int p = P2 * gradient / (gradient + std::abs(i0 - i1));
  return std::max(p, P1 + 1);
}

struct Ctx {
  int W = 0, H = 0, D = 0, P1 = 0, P2 = 0, p2_gradient = 0;
  int cost_window = 1;                 // 1 or 3: box of census costs summed per pixel
  bool diagonals = true;
  const uint64_t* census_l = nullptr;  // row stride W
  const uint64_t* census_r = nullptr;
  const cv::Mat* grey = nullptr;       // left image for adaptive P2 and the AD term
  const cv::Mat* grey_r = nullptr;     // right image (AD term)
  int ad_cap = 0;                      // AD term: min(|ΔI|, ad_cap) added to the Hamming cost (0 = off)
  uint8_t outside_cost = kOutsideCost;
  std::array<int, 256> p2_lut{};       // adaptive P2 by |ΔI|
  uint8_t* costs = nullptr;            // W×H×D matching costs (row_costs), by the row's first pass
};

// Per-thread state of one pass. The vertical and both diagonal paths keep one W×D buffer each,
// updated in place: the vertical path's pixel x uses slot x; a diagonal whose predecessor is
// (x - s, y - Dir) uses slot (x - s·i) mod W in the pass's i-th row, so that it reads its
// predecessor from, and writes its own values to, the same slot (no copies; 3·W·D·2 bytes stay
// in L2 for VGA). The horizontal path keeps one D buffer.
struct PassState {
  std::vector<uint16_t> buf[3];   // W×D each: vertical, diagonal from x-Dir, diagonal from x+Dir
  std::vector<uint16_t> mins[3];  // W each, indexed like buf
  std::vector<uint16_t> h, zero, acc;  // D each
  std::vector<uint8_t> ham;                      // W×D Hamming costs of one row (cost window > 1)
  std::vector<uint64_t> rrev;                    // reversed right census row (see hamming_row)
  std::vector<uint8_t> grev;                     // reversed right grey row (see add_ad_row)
  std::vector<uint16_t> hsum[3];                 // ring of horizontally summed Hamming rows
  int hsum_row[3] = {-1, -1, -1};                // image row held by each ring slot
  // Of the row being finalized: rmin[W-1-xr] = min_d S(xr+d, d), the right image's minimum cost
  // (W+D+16), and bmin[x] = min_d S(x, d) (W).
  std::vector<uint16_t> rmin, bmin;
  void init(const Ctx& c) {
    for (int k = 0; k < 3; ++k) {
      buf[k].assign(size_t(c.W) * c.D, 0);
      mins[k].assign(c.W, 0);
    }
    for (auto* v : {&h, &zero, &acc}) v->assign(c.D, 0);
    rrev.assign(size_t(c.W) + c.D + 16, 0);
    grev.assign(size_t(c.W) + c.D + 32, 0);
    rmin.assign(size_t(c.W) + c.D + 16, 0xFFFF);
    bmin.assign(c.W, 0);
    if (c.cost_window > 1) {
      ham.assign(size_t(c.W) * c.D, 0);
      for (auto& h : hsum) h.assign(size_t(c.W) * c.D, 0);
      for (int& r : hsum_row) r = -1;
    }
  }
};

// Hamming costs of row y: out[x*D + d] = popcount(census_l(x) ^ census_r(x - d)), the right
// column clamped at 0 (the left margin gets its constant cost later). rrev is the right census
// row reversed and padded: rrev[i] = census_r(W-1-i), = census_r(0) for i >= W, so that the D
// right pixels of one left pixel are contiguous and increasing in d.
void hamming_row(const Ctx& c, int y, uint64_t* rrev, uint8_t* out) {
  const int W = c.W, D = c.D;
  const uint64_t* cl = c.census_l + size_t(y) * W;
  const uint64_t* cr = c.census_r + size_t(y) * W;
  for (int i = 0; i < W; ++i) rrev[i] = cr[W - 1 - i];
  for (int i = W; i < W + D; ++i) rrev[i] = cr[0];
#if defined(__AVX2__)
  const __m256i lut = _mm256_setr_epi8(0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4, 0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2,
                                       3, 2, 3, 3, 4);
  const __m256i nib = _mm256_set1_epi8(0x0F);
  const __m256i zero = _mm256_setzero_si256();
  // After the packs below the 16 counts are in the order d = 0,1,4,5,8,9,12,13,2,3,6,7,...
  const __m128i order = _mm_setr_epi8(0, 1, 8, 9, 2, 3, 10, 11, 4, 5, 12, 13, 6, 7, 14, 15);
  for (int x = 0; x < W; ++x) {
    const __m256i l = _mm256_set1_epi64x(int64_t(cl[x]));
    const uint64_t* r = rrev + (W - 1 - x);
    uint8_t* o = out + size_t(x) * D;
    for (int d = 0; d < D; d += 16) {
      __m256i cnt[4];
      for (int j = 0; j < 4; ++j) {
        const __m256i v = _mm256_xor_si256(l, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(r + d + 4 * j)));
        const __m256i lo = _mm256_shuffle_epi8(lut, _mm256_and_si256(v, nib));
        const __m256i hi = _mm256_shuffle_epi8(lut, _mm256_and_si256(_mm256_srli_epi16(v, 4), nib));
        cnt[j] = _mm256_sad_epu8(_mm256_add_epi8(lo, hi), zero);  // 4 × 64-bit counts
      }
      const __m256i p = _mm256_packus_epi32(_mm256_packus_epi32(cnt[0], cnt[1]), _mm256_packus_epi32(cnt[2], cnt[3]));
      const __m256i b = _mm256_permute4x64_epi64(_mm256_packus_epi16(p, p), 0x08);
      _mm_storeu_si128(reinterpret_cast<__m128i*>(o + d), _mm_shuffle_epi8(_mm256_castsi256_si128(b), order));
    }
  }
#else
  for (int x = 0; x < W; ++x) {
    const uint64_t* r = rrev + (W - 1 - x);
    uint8_t* o = out + size_t(x) * D;
    for (int d = 0; d < D; ++d) o[d] = uint8_t(__builtin_popcountll(cl[x] ^ r[d]));
  }
#endif
}

// AD-census: adds min(|I_l(x) - I_r(x - d)|, ad_cap) to out[x*D + d] (saturating), the AD term
// of Mei et al. 2011 in its plain truncated form; with grey levels and census bits on one scale
// it breaks census ties on smooth intensity ramps and repetitive texture. grev is the right grey
// row reversed like rrev in hamming_row (x - d < 0 reads column 0: those costs are replaced).
void add_ad_row(const Ctx& c, int y, uint8_t* grev, uint8_t* out) {
  const int W = c.W, D = c.D;
  const uint8_t* l = c.grey->ptr<uint8_t>(y);
  const uint8_t* r = c.grey_r->ptr<uint8_t>(y);
  for (int i = 0; i < W; ++i) grev[i] = r[W - 1 - i];
  for (int i = W; i < W + D + 32; ++i) grev[i] = r[0];
  const uint8_t cap = uint8_t(c.ad_cap);
#if defined(__AVX2__)
  const __m256i vcap = _mm256_set1_epi8(int8_t(cap));
  for (int x = 0; x < W; ++x) {
    const __m256i vl = _mm256_set1_epi8(int8_t(l[x]));
    const uint8_t* g = grev + (W - 1 - x);
    uint8_t* o = out + size_t(x) * D;
    int d = 0;
    for (; d + 32 <= D; d += 32) {
      const __m256i v = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(g + d));
      const __m256i ad = _mm256_min_epu8(_mm256_or_si256(_mm256_subs_epu8(v, vl), _mm256_subs_epu8(vl, v)), vcap);
      __m256i* p = reinterpret_cast<__m256i*>(o + d);
      _mm256_storeu_si256(p, _mm256_adds_epu8(_mm256_loadu_si256(p), ad));
    }
    if (d < D) {  // D is a multiple of 16
      const __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i*>(g + d));
      const __m128i l8 = _mm256_castsi256_si128(vl);
      const __m128i ad = _mm_min_epu8(_mm_or_si128(_mm_subs_epu8(v, l8), _mm_subs_epu8(l8, v)), _mm256_castsi256_si128(vcap));
      __m128i* p = reinterpret_cast<__m128i*>(o + d);
      _mm_storeu_si128(p, _mm_adds_epu8(_mm_loadu_si128(p), ad));
    }
  }
#else
  for (int x = 0; x < W; ++x) {
    const uint8_t* g = grev + (W - 1 - x);
    uint8_t* o = out + size_t(x) * D;
    for (int d = 0; d < D; ++d) {
      const int ad = std::min(std::abs(int(l[x]) - int(g[d])), int(cap));
      o[d] = uint8_t(std::min(255, o[d] + ad));
    }
  }
#endif
}

// Sum over x-1..x+1 (clamped) of a Hamming row, uint16.
void horizontal_sum(const Ctx& c, const uint8_t* ham, uint16_t* out) {
  const int D = c.D;
  for (int x = 0; x < c.W; ++x) {
    const uint8_t* a = ham + size_t(std::max(0, x - 1)) * D;
    const uint8_t* b = ham + size_t(x) * D;
    const uint8_t* e = ham + size_t(std::min(c.W - 1, x + 1)) * D;
    uint16_t* o = out + size_t(x) * D;
#if defined(__AVX2__)
    for (int d = 0; d < D; d += 16) {
      auto load = [d](const uint8_t* p) {
        return _mm256_cvtepu8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p + d)));
      };
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(o + d), _mm256_add_epi16(_mm256_add_epi16(load(a), load(b)), load(e)));
    }
#else
    for (int d = 0; d < D; ++d) o[d] = uint16_t(a[d] + b[d] + e[d]);
#endif
  }
}

// Matching costs of row y for all x (W×D, uint8, Hamming units): the census Hamming distance (plus
// the AD term), or with cost_window 3 its mean over the 3×3 neighbourhood (rounded). Matches
// leaving the right image (x - d < 0) cost outside_cost.
void row_costs(const Ctx& c, PassState& st, int y, uint8_t* cost) {
  const int W = c.W, D = c.D;
  if (c.cost_window <= 1) {
    hamming_row(c, y, st.rrev.data(), cost);
    if (c.ad_cap > 0) add_ad_row(c, y, st.grev.data(), cost);
  } else {
    const int rows[3] = {std::max(0, y - 1), y, std::min(c.H - 1, y + 1)};
    const uint16_t* h[3];
    for (int k = 0; k < 3; ++k) {
      const int r = rows[k], slot = r % 3;
      if (st.hsum_row[slot] != r) {
        hamming_row(c, r, st.rrev.data(), st.ham.data());
        if (c.ad_cap > 0) add_ad_row(c, r, st.grev.data(), st.ham.data());
        horizontal_sum(c, st.ham.data(), st.hsum[slot].data());
        st.hsum_row[slot] = r;
      }
      h[k] = st.hsum[slot].data();
    }
    const size_t n = size_t(W) * D;
#if defined(__AVX2__)
    const __m256i ninth = _mm256_set1_epi16(3641);  // round(2^15 / 9): mulhrs gives round(s / 9)
    auto mean16 = [&](size_t k) {
      const __m256i s = _mm256_add_epi16(
          _mm256_add_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(h[0] + k)),
                           _mm256_loadu_si256(reinterpret_cast<const __m256i*>(h[1] + k))),
          _mm256_loadu_si256(reinterpret_cast<const __m256i*>(h[2] + k)));
      return _mm256_mulhrs_epi16(s, ninth);
    };
    // Exactly n bytes: the next row may belong to the other pass.
    size_t i = 0;
    for (; i + 32 <= n; i += 32)
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(cost + i),
                          _mm256_permute4x64_epi64(_mm256_packus_epi16(mean16(i), mean16(i + 16)), 0xD8));
    if (i < n) {  // n is a multiple of 16
      const __m256i q = mean16(i);
      _mm_storeu_si128(reinterpret_cast<__m128i*>(cost + i),
                       _mm_packus_epi16(_mm256_castsi256_si128(q), _mm256_extracti128_si256(q, 1)));
    }
#else
    for (size_t i = 0; i < n; ++i) {
      const int s = h[0][i] + h[1][i] + h[2][i];  // <= 9·63
      cost[i] = uint8_t((s * 3641 + 16384) >> 15);
    }
#endif
  }
  for (int x = 0; x < std::min(W, D); ++x)
    for (int d = x + 1; d < D; ++d) cost[size_t(x) * D + d] = c.outside_cost;
}

// Aggregates the paths of one pass for row y into sum_row (W×D): stored (Final false), or added
// to other_row (the opposite pass's sum of this row; Final true: also st.bmin and st.rmin).
// Dir = +1: forward pass (rows downwards, x rightwards; paths →, ↓, ↘, ↙); -1: backward pass.
template <int Dir, bool Final>
void aggregate_row(const Ctx& c, PassState& st, int i, int y, uint16_t* sum_row, const uint16_t* other_row) {
  const int W = c.W, D = c.D;
  const bool first_row = i == 0;
  const int x_begin = Dir > 0 ? 0 : W - 1, x_end = Dir > 0 ? W : -1;
  const uint8_t* img = c.grey->ptr<uint8_t>(y);
  const uint8_t* img_prev = first_row ? img : c.grey->ptr<uint8_t>(y - Dir);
  const uint16_t* zero = st.zero.data();
  uint16_t* h = st.h.data();
  uint16_t hmin = 0;
  const uint8_t* costs = c.costs + size_t(y) * W * D;
  const int shift = int((int64_t(i) * Dir) % W);  // slot offsets of the diagonals in this row
  const int P2 = c.P2;
  const int* p2_of = c.p2_lut.data();  // P2 by |ΔI|
  for (int x = x_begin; x != x_end; x += Dir) {
    const uint8_t* cost = costs + size_t(x) * D;
    uint16_t* sum = sum_row + size_t(x) * D;
    const uint16_t* other = Final ? other_row + size_t(x) * D : zero;
    const bool first_x = x == x_begin;
    const int xa = x - Dir, xb = x + Dir;  // predecessors of the diagonals in the previous row
    const bool start_a = first_row || first_x, start_b = first_row || xb < 0 || xb >= W;
    int sa = x - shift, sb = x + shift;
    sa += sa < 0 ? W : sa >= W ? -W : 0;
    sb += sb < 0 ? W : sb >= W ? -W : 0;
    uint16_t* L[3] = {st.buf[0].data() + size_t(x) * D, st.buf[1].data() + size_t(sa) * D,
                      st.buf[2].data() + size_t(sb) * D};
    const int i0 = img[x];
    const uint16_t* pred[4] = {first_x ? zero : h, first_row ? zero : L[0], start_a ? zero : L[1], start_b ? zero : L[2]};
    const uint16_t pmin[4] = {first_x ? uint16_t(0) : hmin, first_row ? uint16_t(0) : st.mins[0][x],
                              start_a ? uint16_t(0) : st.mins[1][sa], start_b ? uint16_t(0) : st.mins[2][sb]};
    const int p2[4] = {first_x ? P2 : p2_of[std::abs(i0 - img[xa])], p2_of[std::abs(i0 - img_prev[x])],
                       start_a ? P2 : p2_of[std::abs(i0 - img_prev[xa])],
                       start_b ? P2 : p2_of[std::abs(i0 - img_prev[xb])]};
    uint16_t* out[4] = {h, L[0], L[1], L[2]};
    uint16_t omin[4];
    uint16_t* rmin = Final ? st.rmin.data() + (W - 1 - x) : nullptr;
    uint16_t* smin = Final ? &st.bmin[size_t(x)] : nullptr;
    if (c.diagonals) {
      paths_step<4, Final>(cost, pred, pmin, out, omin, p2, c.P1, D, sum, other, st.acc.data(), rmin, smin);
      st.mins[1][sa] = omin[2];
      st.mins[2][sb] = omin[3];
    } else {
      paths_step<2, Final>(cost, pred, pmin, out, omin, p2, c.P1, D, sum, other, st.acc.data(), rmin, smin);
    }
    st.mins[0][x] = omin[1];
    hmin = omin[0];
  }
}

struct Finalizer {
  const Ctx* c = nullptr;
  const DisparityOptions* o = nullptr;
  cv::Mat* disparity = nullptr;
  cv::Mat* confidence = nullptr;
};

// total: W×D summed costs of row y (modified temporarily), with bmin and rmin from its
// aggregation (PassState). Writes the row's disparity and confidence.
void finalize_row(const Finalizer& f, int y, uint16_t* total, const uint16_t* bmins, const uint16_t* rmin) {
  const Ctx& c = *f.c;
  const int W = c.W, D = c.D;
  const DisparityOptions& o = *f.o;
  float* disp = f.disparity->ptr<float>(y);
  float* conf = f.confidence->ptr<float>(y);
  const float inf = std::numeric_limits<float>::infinity();
  const double uniq = o.uniqueness / 100.0;
  for (int x = 0; x < W; ++x) {
    uint16_t* t = total + size_t(x) * D;
    // Winner.
    int best = 0;
    const uint16_t bmin = bmins[x];
#if defined(__AVX2__)
    {
      const __m256i target = _mm256_set1_epi16(int16_t(bmin));
      for (int d = 0; d < D; d += 16) {
        const __m256i eq = _mm256_cmpeq_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(t + d)), target);
        const unsigned mask = unsigned(_mm256_movemask_epi8(eq));
        if (mask) {
          best = d + __builtin_ctz(mask) / 2;
          break;
        }
      }
    }
#else
    while (t[best] != bmin) ++best;
#endif
    // Second best outside best ± 1.
    const uint16_t keep_lo = best > 0 ? t[best - 1] : 0, keep_mid = t[best], keep_hi = best + 1 < D ? t[best + 1] : 0;
    if (best > 0) t[best - 1] = 0xFFFF;
    t[best] = 0xFFFF;
    if (best + 1 < D) t[best + 1] = 0xFFFF;
    uint16_t second = 0xFFFF;
#if defined(__AVX2__)
    {
      __m256i m = _mm256_set1_epi16(-1);
      for (int d = 0; d < D; d += 16)
        m = _mm256_min_epu16(m, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(t + d)));
      const __m128i m8 = _mm_min_epu16(_mm256_castsi256_si128(m), _mm256_extracti128_si256(m, 1));
      second = uint16_t(_mm_cvtsi128_si32(_mm_minpos_epu16(m8)) & 0xFFFF);
    }
#else
    for (int d = 0; d < D; ++d) second = std::min(second, t[d]);
#endif
    if (best > 0) t[best - 1] = keep_lo;
    t[best] = keep_mid;
    if (best + 1 < D) t[best + 1] = keep_hi;

    const float confidence = second > 0 ? float(1.0 - double(bmin) / double(second)) : 0.f;
    bool valid = confidence >= uniq;
    const bool outside = best > x;  // the match leaves the right image
    if (outside && !o.left_margin) valid = false;
    if (valid && o.lr_check && !outside) {
      const int xr = x - best;
      uint16_t m = 0xFFFF;
      for (int d = std::max(0, best - o.lr_max_diff); d <= std::min(D - 1, best + o.lr_max_diff); ++d)
        if (xr + d < W) m = std::min(m, total[size_t(xr + d) * D + d]);
      if (m > rmin[size_t(W - 1 - xr)]) valid = false;
    }
    if (!valid) {
      disp[x] = inf;
      conf[x] = 0;
      continue;
    }
    float d = float(best);
    if (o.subpixel != Subpixel::none && best > 0 && best < D - 1) {
      const float c0 = t[best - 1], c1 = t[best], c2 = t[best + 1];
      float off = 0;
      if (o.subpixel == Subpixel::parabola) {
        const float den = c0 - 2 * c1 + c2;
        if (den > 0) off = (c0 - c2) / (2 * den);
      } else {
        const float den = std::max(c0 - c1, c2 - c1);
        if (den > 0) off = (c0 - c2) / (2 * den);
      }
      d += std::clamp(off, -0.5f, 0.5f);
    }
    disp[x] = d;
    conf[x] = confidence;
  }
}

struct Workspace {
  AlignedBuffer volume, costs;
  cv::Mat padded, census_l, census_r;  // reused: fresh pages cost page faults on every call
  PassState fwd, bwd;
  std::vector<uint16_t> local_fwd, local_bwd;
};

template <int Dir>
void run_pass(const Ctx& c, const Finalizer& f, PassState& st, uint16_t* volume, std::vector<uint16_t>& local,
              std::vector<std::atomic<int>>& claims, std::vector<std::atomic<int>>& ready) {
  const size_t row = size_t(c.W) * c.D;
  local.resize(row);
  for (int i = 0; i < c.H; ++i) {
    const int y = Dir > 0 ? i : c.H - 1 - i;
    if (claims[y].fetch_add(1) == 0) {
      // First here: this pass computes the row's costs (read hot by its own aggregation, later by the
      // other pass) and stores its sum.
      row_costs(c, st, y, c.costs + row * y);
      aggregate_row<Dir, false>(c, st, i, y, volume + row * y, nullptr);
      ready[y].store(1, std::memory_order_release);
      ready[y].notify_all();
    } else {
      // The other pass claimed this row first (it is done, or finishing it at the meeting row).
      ready[y].wait(0, std::memory_order_acquire);
      std::fill(st.rmin.begin(), st.rmin.end(), uint16_t(0xFFFF));
      aggregate_row<Dir, true>(c, st, i, y, local.data(), volume + row * y);
      finalize_row(f, y, local.data(), st.bmin.data(), st.rmin.data());
    }
  }
}

}  // namespace

void census_sgm(const cv::Mat& left_grey, const cv::Mat& right_grey, const DisparityOptions& o, cv::Mat& disparity,
                cv::Mat& confidence) {
  CV_Assert(left_grey.type() == CV_8UC1 && right_grey.type() == CV_8UC1 && left_grey.size() == right_grey.size());
  CV_Assert(o.max_disp % 16 == 0 && o.max_disp > 0);
  thread_local std::unique_ptr<Workspace> ws_holder;
  if (!ws_holder) ws_holder = std::make_unique<Workspace>();
  Workspace& ws = *ws_holder;
  census_9x7(left_grey, ws.padded, ws.census_l);
  census_9x7(right_grey, ws.padded, ws.census_r);
  const cv::Mat &cl = ws.census_l, &cr = ws.census_r;
  Ctx c;
  c.W = left_grey.cols;
  c.H = left_grey.rows;
  c.D = o.max_disp;
  c.P1 = o.p1;
  c.P2 = o.p2;
  c.p2_gradient = o.p2_gradient;
  for (int i = 0; i < 256; ++i) c.p2_lut[size_t(i)] = adaptive_p2(c.P1, c.P2, c.p2_gradient, i, 0);
  c.diagonals = o.paths == 8;
  c.cost_window = o.cost_window;
  c.census_l = reinterpret_cast<const uint64_t*>(cl.data);
  c.census_r = reinterpret_cast<const uint64_t*>(cr.data);
  c.grey = &left_grey;
  c.grey_r = &right_grey;
  c.ad_cap = o.ad_cap;
  c.outside_cost = o.ad_cap > 0 ? kOutsideCostAd : kOutsideCost;
  disparity.create(left_grey.size(), CV_32F);
  confidence.create(left_grey.size(), CV_32F);
  Finalizer f{&c, &o, &disparity, &confidence};

  const size_t row = size_t(c.W) * c.D;
  ws.volume.reserve(row * c.H * sizeof(uint16_t));
  ws.fwd.init(c);
  ws.bwd.init(c);
  uint16_t* volume = ws.volume.as<uint16_t>();
  std::vector<std::atomic<int>> claims(c.H), ready(c.H);
  for (int y = 0; y < c.H; ++y) claims[y].store(0), ready[y].store(0);

  ws.costs.reserve(row * c.H + 64);
  uint8_t* costs = ws.costs.as<uint8_t>();
  c.costs = costs;

  const int threads = o.threads > 0 ? o.threads : cv::getNumberOfCPUs();
  if (threads >= 2 && c.H >= 2) {
    std::thread back([&] { run_pass<-1>(c, f, ws.bwd, volume, ws.local_bwd, claims, ready); });
    run_pass<+1>(c, f, ws.fwd, volume, ws.local_fwd, claims, ready);
    back.join();
  } else {
    run_pass<+1>(c, f, ws.fwd, volume, ws.local_fwd, claims, ready);
    run_pass<-1>(c, f, ws.bwd, volume, ws.local_bwd, claims, ready);
  }
}

}  // namespace binocle::detail
