// Our matcher: 9×7 census + Hamming cost plus the truncated absolute grey-level difference
// (AD-census, optional; optionally averaged over a 3×3 box), semi-global
// aggregation (Hirschmüller 2008) over 4 or 8 paths on uint16 costs with AVX2 or AVX-512, and a
// winner-take-all with uniqueness, left-right check and sub-pixel refinement done row by row.
//
// Memory/threads: the aggregated cost S(x, y, d) of the forward paths (→, ↘, ↓, ↙) and of the
// backward paths (←, ↖, ↑, ↗) are computed by two threads walking the rows in opposite directions.
// Whichever thread reaches a row first computes its matching costs C(x, y, d) into a W×H×D byte
// volume and stores its row sum in the one W×H×D uint16 volume; the second reads both, adds its
// own sum and finalizes the row (the winner's minimum and the right-image minima come out of its
// last path, then disparity and confidence). So each volume is written once and read once, both
// cores are busy, and the result does not depend on timing.
//
// The row stages (disparity_census_rows.hpp) are compiled in disparity_census_hwy.cpp over Google
// Highway primitives, once per SIMD target and dispatched at run time (the default), and, kept for
// comparison, here over hand-written AVX2 primitives (portable C++ without -mavx2) and in
// disparity_census_avx512.cpp over AVX-512 ones (BINOCLE_SIMD=avx2 / avx512); all give identical
// results.
#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <mutex>
#include <string_view>
#include <thread>
#include <vector>

#include <opencv2/core.hpp>
#include <spdlog/spdlog.h>
#include <opencv2/imgproc.hpp>
#include <sys/mman.h>

#if defined(__SSE2__)
#include <immintrin.h>
#endif

#include "binocle/disparity.hpp"
#include "binocle/disparity_census_kernels.hpp"
#include "binocle/disparity_census_rows.hpp"

namespace binocle::detail {
namespace {

using census::Ctx;
using census::kPadValue;
using census::PassView;
constexpr int kCensusW = 9, kCensusH = 7;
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
void census_9x7(const census::Kernels& k, const cv::Mat& grey, cv::Mat& padded, cv::Mat& out) {
  cv::copyMakeBorder(grey, padded, kCensusH / 2, kCensusH / 2, kCensusW / 2, kCensusW / 2, cv::BORDER_REPLICATE);
  out.create(grey.size(), CV_64FC1);  // used as uint64 storage
  cv::parallel_for_(cv::Range(0, grey.rows), [&](const cv::Range& r) {
    for (int y = r.start; y < r.end; ++y)
      k.census_row(padded.ptr<uint8_t>(y + kCensusH / 2) + kCensusW / 2, padded.step[0], grey.cols,
                   reinterpret_cast<uint64_t*>(out.ptr(y)));
  });
}

// The AVX2 primitives of disparity_census_rows.hpp (portable C++ without -mavx2).
struct Avx2 {
// Census bits one neighbour at a time over the row (the compiler vectorises the x loop).
static void census_row(const uint8_t* c, size_t step, int W, uint64_t* o) {
  std::fill(o, o + W, uint64_t(0));
  int bit = 0;
  for (int dy = -kCensusH / 2; dy <= kCensusH / 2; ++dy) {
    const uint8_t* n = c + ptrdiff_t(dy) * ptrdiff_t(step);
    for (int dx = -kCensusW / 2; dx <= kCensusW / 2; ++dx) {
      if (dx == 0 && dy == 0) continue;
      const uint8_t* nn = n + dx;
      for (int x = 0; x < W; ++x) o[x] |= uint64_t(nn[x] < c[x]) << bit;
      ++bit;
    }
  }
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
static uint16_t path_avx2(const uint8_t* cost, const uint16_t* q, uint16_t pmin, uint16_t* o, int p2, __m256i vP1,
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
static void paths_step(const uint8_t* cost, const uint16_t* const* pred, const uint16_t* pmin, uint16_t* const* out,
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


static void hamming_row(const uint64_t* cl, const uint64_t* rrev, int W, int D, uint8_t* out) {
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

static void add_ad(const uint8_t* l, const uint8_t* grev, int W, int D, uint8_t cap, uint8_t* out) {
#if defined(__AVX2__)
  const __m256i vcap = _mm256_set1_epi8(int8_t(cap)), vmax = _mm256_set1_epi8(int8_t(census::kMaxPixelCost));
  for (int x = 0; x < W; ++x) {
    const __m256i vl = _mm256_set1_epi8(int8_t(l[x]));
    const uint8_t* g = grev + (W - 1 - x);
    uint8_t* o = out + size_t(x) * D;
    auto step = [&](int d, auto load, auto store) {
      const __m256i v = load(g + d);
      const __m256i ad = _mm256_min_epu8(_mm256_or_si256(_mm256_subs_epu8(v, vl), _mm256_subs_epu8(vl, v)), vcap);
      store(o + d, _mm256_min_epu8(_mm256_adds_epu8(load(o + d), ad), vmax));
    };
    int d = 0;
    for (; d + 32 <= D; d += 32)
      step(d, [](const uint8_t* p) { return _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p)); },
           [](uint8_t* p, __m256i v) { _mm256_storeu_si256(reinterpret_cast<__m256i*>(p), v); });
    if (d < D)  // D is a multiple of 16: one half block (only its low 16 bytes are used)
      step(d, [](const uint8_t* p) { return _mm256_castsi128_si256(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p))); },
           [](uint8_t* p, __m256i v) { _mm_storeu_si128(reinterpret_cast<__m128i*>(p), _mm256_castsi256_si128(v)); });
  }
#else
  for (int x = 0; x < W; ++x) {
    const uint8_t* g = grev + (W - 1 - x);
    uint8_t* o = out + size_t(x) * D;
    for (int d = 0; d < D; ++d) {
      const int ad = std::min(std::abs(int(l[x]) - int(g[d])), int(cap));
      o[d] = uint8_t(std::min(int(census::kMaxPixelCost), o[d] + ad));
    }
  }
#endif
}

// Sum over x-1..x+1 (clamped) of a Hamming row, uint16.
static void horizontal_sum(const uint8_t* ham, int W, int D, uint16_t* out) {
  for (int x = 0; x < W; ++x) {
    const uint8_t* a = ham + size_t(std::max(0, x - 1)) * D;
    const uint8_t* b = ham + size_t(x) * D;
    const uint8_t* e = ham + size_t(std::min(W - 1, x + 1)) * D;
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


// cost[i] = round((h0 + h1 + h2)[i] / 9) for n (a multiple of 16) elements: the mean of a 3×3
// box of pixel costs (<= 9 · kMaxPixelCost). Writes exactly n bytes.
static void mean3(const uint16_t* h0, const uint16_t* h1, const uint16_t* h2, size_t n, uint8_t* cost) {
#if defined(__AVX2__)
  const __m256i ninth = _mm256_set1_epi16(3641);  // round(2^15 / 9): mulhrs gives round(s / 9)
  auto mean16 = [&](size_t k) {
    const __m256i s = _mm256_add_epi16(_mm256_add_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(h0 + k)),
                                                         _mm256_loadu_si256(reinterpret_cast<const __m256i*>(h1 + k))),
                                       _mm256_loadu_si256(reinterpret_cast<const __m256i*>(h2 + k)));
    return _mm256_mulhrs_epi16(s, ninth);
  };
  size_t i = 0;
  for (; i + 32 <= n; i += 32)
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(cost + i),
                        _mm256_permute4x64_epi64(_mm256_packus_epi16(mean16(i), mean16(i + 16)), 0xD8));
  if (i < n) {
    const __m256i q = mean16(i);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(cost + i),
                     _mm_packus_epi16(_mm256_castsi256_si128(q), _mm256_extracti128_si256(q, 1)));
  }
#else
  for (size_t i = 0; i < n; ++i) cost[i] = uint8_t(((h0[i] + h1[i] + h2[i]) * 3641 + 16384) >> 15);
#endif
}

// The first d with t[d] == bmin (bmin is the row's minimum, so there is one).
static int winner(const uint16_t* t, [[maybe_unused]] int D, uint16_t bmin) {
#if defined(__AVX2__)
  const __m256i target = _mm256_set1_epi16(int16_t(bmin));
  for (int d = 0; d < D; d += 16) {
    const __m256i eq = _mm256_cmpeq_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(t + d)), target);
    const unsigned mask = unsigned(_mm256_movemask_epi8(eq));
    if (mask) return d + __builtin_ctz(mask) / 2;
  }
  return 0;
#else
  int best = 0;
  while (t[best] != bmin) ++best;
  return best;
#endif
}

static void confidences(const uint16_t* bmin, const uint16_t* second, int n, float* out) {
  for (int i = 0; i < n; ++i) out[i] = second[i] > 0 ? float(1.0 - double(bmin[i]) / double(second[i])) : 0.f;
}

// min of t[d] over d outside best ± 1 (t is restored).
static uint16_t second(uint16_t* t, int D, int best) {
  const uint16_t keep_lo = best > 0 ? t[best - 1] : 0, keep_mid = t[best], keep_hi = best + 1 < D ? t[best + 1] : 0;
  if (best > 0) t[best - 1] = 0xFFFF;
  t[best] = 0xFFFF;
  if (best + 1 < D) t[best + 1] = 0xFFFF;
  uint16_t m = 0xFFFF;
#if defined(__AVX2__)
  __m256i v = _mm256_set1_epi16(-1);
  for (int d = 0; d < D; d += 16) v = _mm256_min_epu16(v, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(t + d)));
  const __m128i m8 = _mm_min_epu16(_mm256_castsi256_si128(v), _mm256_extracti128_si256(v, 1));
  m = uint16_t(_mm_cvtsi128_si32(_mm_minpos_epu16(m8)) & 0xFFFF);
#else
  for (int d = 0; d < D; ++d) m = std::min(m, t[d]);
#endif
  if (best > 0) t[best - 1] = keep_lo;
  t[best] = keep_mid;
  if (best + 1 < D) t[best + 1] = keep_hi;
  return m;
}
};

inline int adaptive_p2(int P1, int P2, int gradient, int i0, int i1) {
  if (gradient <= 0) return P2;
  const int p = P2 * gradient / (gradient + std::abs(i0 - i1));
  return std::max(p, P1 + 1);
}

// Per-thread state of one pass (see PassView). 3·W·D·2 bytes of path buffers stay in L2 for VGA.
struct PassState {
  std::vector<uint16_t> buf[3], mins[3];
  std::vector<uint16_t> h, zero, acc;
  std::vector<uint8_t> ham;
  std::vector<uint64_t> rrev;
  std::vector<uint8_t> grev;
  std::vector<uint16_t> hsum[3];
  int hsum_row[3] = {-1, -1, -1};
  std::vector<uint16_t> rmin, bmin;
  void init(const Ctx& c) {
    for (int k = 0; k < 3; ++k) {
      buf[k].assign(size_t(c.W) * c.D, 0);
      mins[k].assign(c.W, 0);
    }
    for (auto* v : {&h, &zero, &acc}) v->assign(c.D, 0);
    rrev.assign(size_t(c.W) + c.D + 16, 0);
    grev.assign(size_t(c.W) + c.D + 64, 0);
    rmin.assign(size_t(c.W) + c.D + 16, 0xFFFF);
    bmin.assign(c.W, 0);
    if (c.cost_window > 1) {
      ham.assign(size_t(c.W) * c.D, 0);
      for (auto& h : hsum) h.assign(size_t(c.W) * c.D, 0);
      for (int& r : hsum_row) r = -1;
    }
  }
  PassView view() {
    PassView v{};
    for (int k = 0; k < 3; ++k) {
      v.buf[k] = buf[k].data();
      v.mins[k] = mins[k].data();
      v.hsum[k] = hsum[k].data();
    }
    v.h = h.data();
    v.acc = acc.data();
    v.zero = zero.data();
    v.ham = ham.data();
    v.rrev = rrev.data();
    v.grev = grev.data();
    v.hsum_row = hsum_row;
    v.rmin = rmin.data();
    v.bmin = bmin.data();
    return v;
  }
};

struct Workspace {
  AlignedBuffer volume, costs;
  cv::Mat padded, census_l, census_r;  // reused: fresh pages cost page faults on every call
  PassState fwd, bwd;
  std::vector<uint16_t> local_fwd, local_bwd;
};

template <int Dir>
void run_pass(const census::Kernels& k, const Ctx& c, const census::Finish& f, PassState& st, uint16_t* volume,
              std::vector<uint16_t>& local, std::vector<std::atomic<int>>& claims,
              std::vector<std::atomic<int>>& ready) {
  const size_t row = size_t(c.W) * c.D;
  local.resize(row);
  const PassView v = st.view();
  auto* const store = k.aggregate_row[Dir > 0][0];
  auto* const add = k.aggregate_row[Dir > 0][1];
  for (int i = 0; i < c.H; ++i) {
    const int y = Dir > 0 ? i : c.H - 1 - i;
    if (claims[y].fetch_add(1) == 0) {
      // First here: this pass computes the row's costs (read hot by its own aggregation, later by the
      // other pass) and stores its sum.
      k.row_costs(c, v, y, c.costs + row * y);
      store(c, v, i, y, volume + row * y, nullptr);
#if defined(__SSE2__)
      _mm_sfence();  // the AVX-512 kernels write the volume with non-temporal stores
#endif
      ready[y].store(1, std::memory_order_release);
      ready[y].notify_all();
    } else {
      // The other pass claimed this row first (it is done, or finishing it at the meeting row).
      ready[y].wait(0, std::memory_order_acquire);
      std::fill(st.rmin.begin(), st.rmin.end(), uint16_t(0xFFFF));
      add(c, v, i, y, local.data(), volume + row * y);
      k.finalize_row(c, f, y, local.data(), v.bmin, v.rmin);
    }
  }
}

constexpr census::Kernels kAvx2 = census::Rows<Avx2>::table(
#if defined(__AVX2__)
    "avx2"
#else
    "portable"
#endif
);

}  // namespace

namespace census {

const Kernels& kernels_avx2() { return kAvx2; }

const Kernels& active_kernels() {
  const char* force = std::getenv("BINOCLE_SIMD");
  const std::string_view want = force ? force : "";
  const Kernels* k = &kernels_hwy();
  if (want == "avx2") k = &kAvx2;
#if defined(__x86_64__) || defined(__i386__)
  // The check is here, in code built for AVX2 at most: the AVX-512 unit may use its
  // instructions anywhere.
  if (want == "avx512")
    if (const Kernels* a = kernels_avx512(); a && __builtin_cpu_supports("avx512f") &&
                                             __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vl") &&
                                             __builtin_cpu_supports("avx512vpopcntdq"))
      k = a;
#endif
  static std::once_flag logged;
  std::call_once(logged, [k] { spdlog::debug("census-sgm: {} SIMD kernels", k->name); });
  return *k;
}

}  // namespace census

void census_sgm(const cv::Mat& left_grey, const cv::Mat& right_grey, const DisparityOptions& o, cv::Mat& disparity,
                cv::Mat& confidence, cv::Mat* match_cost) {
  CV_Assert(left_grey.type() == CV_8UC1 && right_grey.type() == CV_8UC1 && left_grey.size() == right_grey.size());
  CV_Assert(o.max_disp % 16 == 0 && o.max_disp > 0);
  thread_local std::unique_ptr<Workspace> ws_holder;
  if (!ws_holder) ws_holder = std::make_unique<Workspace>();
  Workspace& ws = *ws_holder;
  const census::Kernels& k = census::active_kernels();
  census_9x7(k, left_grey, ws.padded, ws.census_l);
  census_9x7(k, right_grey, ws.padded, ws.census_r);
  const cv::Mat &cl = ws.census_l, &cr = ws.census_r;
  Ctx c;
  c.W = left_grey.cols;
  c.H = left_grey.rows;
  c.D = o.max_disp;
  c.P1 = o.p1;
  c.P2 = o.p2;
  for (int i = 0; i < 256; ++i) c.p2_lut[i] = adaptive_p2(c.P1, c.P2, o.p2_gradient, i, 0);
  c.diagonals = o.paths == 8;
  c.cost_window = o.cost_window;
  c.census_l = reinterpret_cast<const uint64_t*>(cl.data);
  c.census_r = reinterpret_cast<const uint64_t*>(cr.data);
  c.grey = left_grey.data;
  c.grey_step = left_grey.step[0];
  c.grey_r = right_grey.data;
  c.grey_r_step = right_grey.step[0];
  c.ad_cap = o.ad_cap;
  c.outside_cost = o.ad_cap > 0 ? census::kOutsideCostAd : census::kOutsideCost;
  disparity.create(left_grey.size(), CV_32F);
  confidence.create(left_grey.size(), CV_32F);
  census::Finish f;
  f.disparity = disparity.ptr<float>(0);
  f.confidence = confidence.ptr<float>(0);
  f.disparity_step = disparity.step[0] / sizeof(float);
  f.confidence_step = confidence.step[0] / sizeof(float);
  if (match_cost) {
    match_cost->create(left_grey.size(), CV_8U);
    f.match_cost = match_cost->data;
    f.match_cost_step = match_cost->step[0];
  }
  f.uniqueness = o.uniqueness / 100.0;
  f.left_margin = o.left_margin;
  f.lr_check = o.lr_check;
  f.lr_max_diff = o.lr_max_diff;
  static_assert(int(Subpixel::none) == 0 && int(Subpixel::parabola) == 1 && int(Subpixel::equiangular) == 2);
  f.subpixel = int(o.subpixel);

  const size_t row = size_t(c.W) * c.D;
  ws.volume.reserve(row * c.H * sizeof(uint16_t));
  ws.fwd.init(c);
  ws.bwd.init(c);
  uint16_t* volume = ws.volume.as<uint16_t>();
  std::vector<std::atomic<int>> claims(c.H), ready(c.H);
  for (int y = 0; y < c.H; ++y) claims[y].store(0), ready[y].store(0);

  ws.costs.reserve(row * c.H + 64);
  c.costs = ws.costs.as<uint8_t>();

  const int threads = o.threads > 0 ? o.threads : cv::getNumberOfCPUs();
  if (threads >= 2 && c.H >= 2) {
    std::thread back([&] { run_pass<-1>(k, c, f, ws.bwd, volume, ws.local_bwd, claims, ready); });
    run_pass<+1>(k, c, f, ws.fwd, volume, ws.local_fwd, claims, ready);
    back.join();
  } else {
    run_pass<+1>(k, c, f, ws.fwd, volume, ws.local_fwd, claims, ready);
    run_pass<-1>(k, c, f, ws.bwd, volume, ws.local_bwd, claims, ready);
  }
}

}  // namespace binocle::detail
