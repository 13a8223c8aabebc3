// Portable SIMD primitives of census_sgm's row stages (disparity_census_rows.hpp) over Google
// Highway: this file is compiled once per Highway target (foreach_target: SCALAR, SSE4, AVX2,
// AVX3, AVX3_DL on x86; NEON on arm64) and the best one the CPU supports is chosen at run time
// (HWY_DYNAMIC_DISPATCH). The arithmetic is the hand-written kernels' (disparity_census.cpp,
// disparity_census_avx512.cpp): the same saturating uint16 SGM recurrence, sums mod 2^16, so every
// target gives the same bits.
//
// Vector widths: the SGM and cost loops run over d in whole vectors of the target's width when D
// is a multiple of it, else (AVX-512 with D % 32 == 16) in 16-lane vectors; D is a multiple of 16.
#include "binocle/simd_hwy.hpp"  // the target set, before Highway
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "binocle/disparity_census_hwy.cpp"
#include <hwy/foreach_target.h>  // before highway.h
#include <hwy/highway.h>

#include "binocle/disparity_census_kernels.hpp"

HWY_BEFORE_NAMESPACE();
namespace binocle::detail::census {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

#if HWY_TARGET == HWY_SCALAR
// The fallback without SIMD (HWY_SCALAR: Highway's EMU128 is disabled on GCC < 12.3) and the
// reference the vector targets are tested against: plain loops over the same arithmetic.
struct Hwy {
  static void census_row(const uint8_t* c, size_t step, int W, uint64_t* out) {
    for (int x = 0; x < W; ++x) {
      uint64_t o = 0;
      int bit = 0;
      for (int dy = -3; dy <= 3; ++dy)
        for (int dx = -4; dx <= 4; ++dx) {
          if (dx == 0 && dy == 0) continue;
          o |= uint64_t(c[x + ptrdiff_t(dy) * ptrdiff_t(step) + dx] < c[x]) << bit++;
        }
      out[x] = o;
    }
  }
  static void hamming_row(const uint64_t* cl, const uint64_t* rrev, int W, int D, uint8_t* out) {
    for (int x = 0; x < W; ++x) {
      const uint64_t* r = rrev + (W - 1 - x);
      uint8_t* o = out + size_t(x) * D;
      for (int d = 0; d < D; ++d) o[d] = uint8_t(__builtin_popcountll(cl[x] ^ r[d]));
    }
  }
  static void add_ad(const uint8_t* l, const uint8_t* grev, int W, int D, uint8_t cap, uint8_t* out) {
    for (int x = 0; x < W; ++x) {
      const uint8_t* g = grev + (W - 1 - x);
      uint8_t* o = out + size_t(x) * D;
      for (int d = 0; d < D; ++d) {
        const int ad = l[x] > g[d] ? l[x] - g[d] : g[d] - l[x];
        const int v = o[d] + (ad < cap ? ad : cap);
        o[d] = uint8_t(v < kMaxPixelCost ? v : kMaxPixelCost);
      }
    }
  }
  static void horizontal_sum(const uint8_t* ham, int W, int D, uint16_t* slot) {
    for (int x = 0; x < W; ++x) {
      const uint8_t* a = ham + size_t(x > 0 ? x - 1 : 0) * D;
      const uint8_t* b = ham + size_t(x) * D;
      const uint8_t* e = ham + size_t(x + 1 < W ? x + 1 : W - 1) * D;
      uint16_t* o = slot + size_t(x) * D;
      for (int d = 0; d < D; ++d) o[d] = uint16_t(a[d] + b[d] + e[d]);
    }
  }
  static void mean3(const uint16_t* h0, const uint16_t* h1, const uint16_t* h2, size_t n, uint8_t* cost) {
    for (size_t i = 0; i < n; ++i) cost[i] = uint8_t(((h0[i] + h1[i] + h2[i]) * 3641 + 16384) >> 15);
  }
  template <int N, bool Final>
  static void paths_step(const uint8_t* cost, const uint16_t* const* pred, const uint16_t* pmin, uint16_t* const* out,
                         uint16_t* omin, const int* p2, int P1, int D, uint16_t* sum, const uint16_t* other,
                         uint16_t* acc, uint16_t* rmin, uint16_t* smin) {
    for (int k = 0; k < N; ++k) {
      const uint16_t* q = pred[k];
      uint16_t* o = out[k];
      omin[k] = 0xFFFF;
      int before = kPadValue;  // q[d-1] before it was overwritten
      const int mp2 = int(pmin[k]) + p2[k] < 0x7FFF ? int(pmin[k]) + p2[k] : 0x7FFF;
      for (int d = 0; d < D; ++d) {
        const int a = q[d], e = d + 1 < D ? q[d + 1] : kPadValue;
        int t = (before < e ? before : e) + P1;
        t = t < 0xFFFF ? t : 0xFFFF;  // saturating, as the vector targets
        t = a < t ? a : t;
        t = t < mp2 ? t : mp2;
        const uint16_t l = uint16_t(cost[d] + t - pmin[k]);
        before = a;
        o[d] = l;
        omin[k] = l < omin[k] ? l : omin[k];
        acc[d] = k == 0 ? l : uint16_t(acc[d] + l);
      }
    }
    uint16_t m = 0xFFFF;
    for (int d = 0; d < D; ++d) {
      sum[d] = uint16_t(acc[d] + (Final ? other[d] : 0));
      if constexpr (Final) {
        m = sum[d] < m ? sum[d] : m;
        rmin[d] = sum[d] < rmin[d] ? sum[d] : rmin[d];
      }
    }
    if constexpr (Final) *smin = m;
  }
  static int winner(const uint16_t* t, int, uint16_t bmin) {
    int best = 0;
    while (t[best] != bmin) ++best;
    return best;
  }
  static void confidences(const uint16_t* bmin, const uint16_t* second, int n, float* out) {
    for (int i = 0; i < n; ++i) out[i] = second[i] > 0 ? float(1.0 - double(bmin[i]) / double(second[i])) : 0.f;
  }
  static uint16_t second(uint16_t* t, int D, int best) {
    uint16_t m = 0xFFFF;
    for (int d = 0; d < D; ++d)
      if ((d < best - 1 || d > best + 1) && t[d] < m) m = t[d];
    return m;
  }
};
#else
// Paths of a pixel aggregated together (the matching cost loaded once, the partial sum in a register;
// between groups it goes through memory): all four with 32 vector registers, two with AVX2's 16
// (measured faster than one, bench_disparity Kernel/aggregate), one on the 128-bit x86 targets.
constexpr int kFusedPaths = (HWY_TARGET & (HWY_SSE4 | HWY_SSSE3 | HWY_EMU128)) ? 1 : (HWY_TARGET & HWY_AVX2) ? 2 : 4;

// Runs f(tag, i) over [0, n) (a multiple of 16) in vectors of tag D, then a tail of 16-lane vectors.
template <class D, class F>
HWY_INLINE void for_vectors(D d, size_t n, F&& f) {
  constexpr size_t N = hn::MaxLanes(D());
  size_t i = 0;
  for (; i + N <= n; i += N) f(d, i);
  if constexpr (N > 16) {
    const hn::CappedTag<hn::TFromD<D>, 16> d16;
    for (; i < n; i += 16) f(d16, i);
  }
}

template <class D>
HWY_INLINE uint16_t min_lanes(D d, hn::Vec<D> v) {
  if constexpr (hn::MaxLanes(D()) * sizeof(hn::TFromD<D>) > 16) {
    const hn::Half<D> dh;
    return min_lanes(dh, hn::Min(hn::LowerHalf(dh, v), hn::UpperHalf(dh, v)));
  } else {
    return hn::GetLane(hn::MinOfLanes(d, v));  // phminposuw on x86, uminv on NEON
  }
}

// P(d-1) and P(d+1) of a vector of path values cur from its neighbours prev / next along d: lane i
// of lo is cur[i-1] (lane 0: prev's last), of hi cur[i+1] (the last: next[0]). Byte shifts within
// 128-bit blocks plus the block before / after: the 256-bit block swap of AVX2, a block rotation
// by table on wider vectors (kept per path: rot_up(cur) becomes the next vector's rot_up(prev)).
template <class D>
struct Neighbours {
  using V = hn::Vec<D>;
  static constexpr size_t kBlocks = hn::MaxLanes(D()) * sizeof(hn::TFromD<D>) / 16;
  static_assert(kBlocks >= 1);
  const hn::Repartition<uint64_t, D> d64;
  using Idx = decltype(hn::IndicesFromVec(hn::Repartition<uint64_t, D>(), hn::Zero(hn::Repartition<uint64_t, D>())));
  Idx up, down;  // rotate by one block towards higher / lower lanes
  hn::Mask<decltype(d64)> first_block, not_last_block;
  Neighbours() {
    if constexpr (kBlocks > 2) {
      const auto iota = hn::Iota(d64, 0);
      const auto wrap = hn::Set(d64, uint64_t(hn::Lanes(d64) - 1));
      up = hn::IndicesFromVec(d64, hn::And(hn::Sub(iota, hn::Set(d64, 2)), wrap));
      down = hn::IndicesFromVec(d64, hn::And(hn::Add(iota, hn::Set(d64, 2)), wrap));
      first_block = hn::FirstN(d64, 2);
      not_last_block = hn::FirstN(d64, hn::Lanes(d64) - 2);
    }
  }
  V rot_up(V v) const { return hn::BitCast(D(), hn::TableLookupLanes(hn::BitCast(d64, v), up)); }
  V rot_down(V v) const { return hn::BitCast(D(), hn::TableLookupLanes(hn::BitCast(d64, v), down)); }
  // The state of one path along d is three vectors, kept by the caller (arrays of vectors in its
  // own body: a struct of vectors would get an implicit constructor without the target's options):
  // cur, prev_x = prev (or rot_up(prev) with kBlocks > 2), cur_down = rot_down(cur) (kBlocks > 2).
  void start(V& cur, V& prev_x, V& cur_down, V pad, V first) const {
    cur = first;
    prev_x = pad;
    cur_down = first;
    if constexpr (kBlocks > 2) cur_down = rot_down(first);  // unused by the AVX-512 permute
  }
  // lo and hi of cur given the next vector; then advances the state to next.
  HWY_INLINE void step(V& cur, V& prev_x, V& cur_down, V next, V& lo, V& hi) const {
    const D d;
    if constexpr (kBlocks == 1) {
      lo = hn::CombineShiftRightBytes<14>(d, cur, prev_x);
      hi = hn::CombineShiftRightBytes<2>(d, next, cur);
      prev_x = cur;
    } else if constexpr (kBlocks == 2) {
      lo = hn::CombineShiftRightBytes<14>(d, cur, hn::ConcatLowerUpper(d, cur, prev_x));
      hi = hn::CombineShiftRightBytes<2>(d, hn::ConcatLowerUpper(d, next, cur), cur);
      prev_x = cur;
#if HWY_TARGET == HWY_AVX3 || HWY_TARGET == HWY_AVX3_DL
    } else if constexpr (kBlocks == 4 && sizeof(hn::TFromD<D>) == 2) {
      // AVX-512BW has the two-source word permute Highway 1.0.3 does not expose: one instruction
      // per direction instead of three.
      const __m512i idx_lo = _mm512_set_epi16(30, 29, 28, 27, 26, 25, 24, 23, 22, 21, 20, 19, 18, 17, 16, 15, 14, 13,
                                              12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0, 63);
      const __m512i idx_hi = _mm512_set_epi16(32, 31, 30, 29, 28, 27, 26, 25, 24, 23, 22, 21, 20, 19, 18, 17, 16, 15,
                                              14, 13, 12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1);
      lo = V{_mm512_permutex2var_epi16(cur.raw, idx_lo, prev_x.raw)};
      hi = V{_mm512_permutex2var_epi16(cur.raw, idx_hi, next.raw)};
      prev_x = cur;
#endif
    } else {
      const V cur_up = rot_up(cur), next_down = rot_down(next);
      const V before = hn::BitCast(d, hn::IfThenElse(first_block, hn::BitCast(d64, prev_x), hn::BitCast(d64, cur_up)));
      const V after =
          hn::BitCast(d, hn::IfThenElse(not_last_block, hn::BitCast(d64, cur_down), hn::BitCast(d64, next_down)));
      lo = hn::CombineShiftRightBytes<14>(d, cur, before);
      hi = hn::CombineShiftRightBytes<2>(d, after, cur);
      prev_x = cur_up;
      cur_down = next_down;
    }
    cur = next;
  }
};

// Stores K vectors of counts (< 256) in lanes of type T, in order, as bytes: pairs narrowed by
// taking their even halves until one vector remains, then truncated to bytes. AVX-512 vectors are
// truncated to bytes one by one: Highway 1.0.3's AVX3_DL TruncateTo from 32- and 16-bit lanes
// permutes with swapped or wrong-sized indices, its 64-bit one is right.
template <class D, size_t K>
HWY_INLINE void store_bytes(D d, const hn::Vec<D> (&v)[K], uint8_t* out) {
  using T = hn::TFromD<D>;
  constexpr size_t N = hn::MaxLanes(D());
  if constexpr (N * sizeof(T) > 32) {
    static_assert(sizeof(T) == 8);
    const hn::Rebind<uint8_t, D> d8;
    if constexpr (K == 2) {
      const hn::Twice<decltype(d8)> d16;
      hn::StoreU(hn::Combine(d16, hn::TruncateTo(d8, v[1]), hn::TruncateTo(d8, v[0])), d16, out);
    } else {
      for (size_t i = 0; i < K; ++i) hn::StoreU(hn::TruncateTo(d8, v[i]), d8, out + i * N);
    }
#if HWY_TARGET == HWY_AVX2
  } else if constexpr (N * sizeof(T) == 32 && sizeof(T) == 8 && K == 4) {
    // Two rounds of AVX2's ReorderDemote2To (vpackssdw, block-interleaved; the counts fill the low
    // 32 bits) and one DemoteTo leave d in the order 0 1 4 5 8 9 12 13 2 3 6 7 10 11 14 15: one
    // byte shuffle puts it right (5 instructions instead of 10).
    const hn::Repartition<int32_t, D> d32;
    const hn::Repartition<int16_t, D> d16;
    const auto p01 = hn::ReorderDemote2To(d16, hn::BitCast(d32, v[0]), hn::BitCast(d32, v[1]));
    const auto p23 = hn::ReorderDemote2To(d16, hn::BitCast(d32, v[2]), hn::BitCast(d32, v[3]));
    const auto q = hn::ReorderDemote2To(d16, hn::BitCast(d32, p01), hn::BitCast(d32, p23));
    const hn::Full128<uint8_t> d8;
    alignas(16) static constexpr uint8_t kOrder[16] = {0, 1, 8, 9, 2, 3, 10, 11, 4, 5, 12, 13, 6, 7, 14, 15};
    hn::StoreU(hn::TableLookupBytes(hn::DemoteTo(d8, q), hn::Load(d8, kOrder)), d8, out);
#endif
  } else if constexpr (K == 1) {
    if constexpr (sizeof(T) == 1) {
      hn::StoreU(v[0], d, out);
    } else {
      const hn::Rebind<uint8_t, D> d8;
      hn::StoreU(hn::TruncateTo(d8, v[0]), d8, out);
    }
  } else {
    const hn::Repartition<hwy::MakeNarrow<T>, D> dn;
    hn::Vec<decltype(dn)> w[K / 2];
    for (size_t i = 0; i < K / 2; ++i) w[i] = hn::ConcatEven(dn, hn::BitCast(dn, v[2 * i + 1]), hn::BitCast(dn, v[2 * i]));
    store_bytes(dn, w, out);
  }
}

struct Hwy {
  static constexpr int kW = 9, kH = 7;

  // Census bits in four uint16 lanes per pixel (bits 16j..16j+15 in word j), interleaved into the
  // pixel's uint64 on the store.
  template <class D>
  static HWY_INLINE void census_block(D d, const uint8_t* c, size_t step, int x0, uint64_t* out) {
    const hn::Rebind<uint8_t, D> d8;
    const auto centre = hn::PromoteTo(d, hn::LoadU(d8, c + x0));
    hn::Vec<D> w[4] = {hn::Zero(d), hn::Zero(d), hn::Zero(d), hn::Zero(d)};
    int bit = 0;
    for (int dy = -kH / 2; dy <= kH / 2; ++dy) {
      const uint8_t* row = c + x0 + ptrdiff_t(dy) * ptrdiff_t(step);
      for (int dx = -kW / 2; dx <= kW / 2; ++dx) {
        if (dx == 0 && dy == 0) continue;
        const auto n = hn::PromoteTo(d, hn::LoadU(d8, row + dx));
        w[bit >> 4] = hn::Or(w[bit >> 4], hn::IfThenElseZero(hn::Lt(n, centre), hn::Set(d, int16_t(1u << (bit & 15)))));
        ++bit;
      }
    }
    hn::StoreInterleaved4(w[0], w[1], w[2], w[3], d, reinterpret_cast<int16_t*>(out + x0));
  }

  static void census_row(const uint8_t* c, size_t step, int W, uint64_t* out) {
    const hn::ScalableTag<int16_t> d;
    const int N = int(hn::Lanes(d));
    int x0 = 0;
    for (; x0 + N <= W; x0 += N) census_block(d, c, step, x0, out);
    if (x0 < W && W >= N) {
      census_block(d, c, step, W - N, out);  // the last N pixels again (same values)
    } else {
      for (int x = x0; x < W; ++x) {
        uint64_t o = 0;
        int bit = 0;
        for (int dy = -kH / 2; dy <= kH / 2; ++dy)
          for (int dx = -kW / 2; dx <= kW / 2; ++dx) {
            if (dx == 0 && dy == 0) continue;
            o |= uint64_t(c[x + ptrdiff_t(dy) * ptrdiff_t(step) + dx] < c[x]) << bit++;
          }
        out[x] = o;
      }
    }
  }

  // out[x*D + d] = popcount(cl[x] ^ rrev[W-1-x+d]), 16 d per step: vpopcntq where the target has
  // it (AVX3_DL) or NEON's cnt, else a nibble table and byte sums (SSE4, AVX2, AVX3).
  static void hamming_row(const uint64_t* cl, const uint64_t* rrev, int W, int D, uint8_t* out) {
    const hn::CappedTag<uint64_t, 16> d64;
    constexpr size_t N = hn::MaxLanes(decltype(d64)()), K = 16 / N;
    const hn::Repartition<uint8_t, decltype(d64)> d8;
    constexpr bool kNative = (HWY_TARGET & (HWY_AVX3_DL | HWY_NEON | HWY_EMU128)) != 0;
    const auto lut = hn::LoadDup128(d8, kNibbleBits);
    const auto nib = hn::Set(d8, uint8_t(0x0F));
    for (int x = 0; x < W; ++x) {
      const auto l = hn::Set(d64, cl[x]);
      const uint64_t* r = rrev + (W - 1 - x);
      uint8_t* o = out + size_t(x) * D;
      for (int d = 0; d < D; d += 16) {
        hn::Vec<decltype(d64)> cnt[K];
        for (size_t j = 0; j < K; ++j) {
          const auto v = hn::Xor(l, hn::LoadU(d64, r + d + j * N));
          if constexpr (kNative) {
            cnt[j] = hn::PopulationCount(v);
          } else {
            const auto b = hn::BitCast(d8, v);
            const auto lo = hn::TableLookupBytes(lut, hn::And(b, nib));
            const auto hi = hn::TableLookupBytes(lut, hn::And(hn::BitCast(d8, hn::ShiftRight<4>(v)), nib));
            cnt[j] = hn::SumsOf8(hn::Add(lo, hi));
          }
        }
        store_bytes(d64, cnt, o + d);
      }
    }
  }
  alignas(16) static constexpr uint8_t kNibbleBits[16] = {0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4};

  static void add_ad(const uint8_t* l, const uint8_t* grev, int W, int D, uint8_t cap, uint8_t* out) {
    const hn::ScalableTag<uint8_t> d8;
    for (int x = 0; x < W; ++x) {
      const uint8_t* g = grev + (W - 1 - x);
      uint8_t* o = out + size_t(x) * D;
      for_vectors(d8, size_t(D), [&](auto d, size_t i) {
        const auto vl = hn::Set(d, l[x]);
        const auto v = hn::LoadU(d, g + i);
        const auto ad = hn::Min(hn::Or(hn::SaturatedSub(v, vl), hn::SaturatedSub(vl, v)), hn::Set(d, cap));
        hn::StoreU(hn::Min(hn::SaturatedAdd(hn::LoadU(d, o + i), ad), hn::Set(d, kMaxPixelCost)), d, o + i);
      });
    }
  }

  // The ring slot holds bytes (sums of 3 pixel costs <= 3 · kMaxPixelCost = 255); only mean3 reads it.
  static void horizontal_sum(const uint8_t* ham, int W, int D, uint16_t* slot) {
    const hn::ScalableTag<uint8_t> d8;
    uint8_t* out = reinterpret_cast<uint8_t*>(slot);
    for (int x = 0; x < W; ++x) {
      const uint8_t* a = ham + size_t(x > 0 ? x - 1 : 0) * D;
      const uint8_t* b = ham + size_t(x) * D;
      const uint8_t* e = ham + size_t(x + 1 < W ? x + 1 : W - 1) * D;
      uint8_t* o = out + size_t(x) * D;
      for_vectors(d8, size_t(D), [&](auto d, size_t i) {
        hn::StoreU(hn::Add(hn::Add(hn::LoadU(d, a + i), hn::LoadU(d, b + i)), hn::LoadU(d, e + i)), d, o + i);
      });
    }
  }

  // cost = round((h0 + h1 + h2) / 9) from three byte slots (the mean <= 85: narrowing is exact).
  static void mean3(const uint16_t* s0, const uint16_t* s1, const uint16_t* s2, size_t n, uint8_t* cost) {
    const uint8_t* h0 = reinterpret_cast<const uint8_t*>(s0);
    const uint8_t* h1 = reinterpret_cast<const uint8_t*>(s1);
    const uint8_t* h2 = reinterpret_cast<const uint8_t*>(s2);
    const hn::ScalableTag<int16_t> d16;
    for_vectors(d16, n, [&](auto d, size_t i) {
      const hn::Rebind<uint8_t, decltype(d)> d8;
      const auto s = hn::Add(hn::Add(hn::PromoteTo(d, hn::LoadU(d8, h0 + i)), hn::PromoteTo(d, hn::LoadU(d8, h1 + i))),
                             hn::PromoteTo(d, hn::LoadU(d8, h2 + i)));
      // round(2^15 / 9): the rounding fixed-point product gives round(s / 9).
      hn::StoreU(hn::DemoteTo(d8, hn::MulFixedPoint15(s, hn::Set(d, int16_t(3641)))), d8, cost + i);
    });
  }

  // One SGM step of N paths at one pixel (see disparity_census.cpp's paths_step):
  //   L_k(d) = C(d) + min(P_k(d), P_k(d±1) + P1, minP_k + P2_k) - minP_k,  sum = other + Σ_k L_k,
  // G paths at a time (kFusedPaths); out[k] may be pred[k] (in place: the next vector is loaded
  // before this one is stored).
  template <int N, bool Final>
  static void paths_step(const uint8_t* cost, const uint16_t* const* pred, const uint16_t* pmin, uint16_t* const* out,
                         uint16_t* omin, const int* p2, int P1, int D, uint16_t* sum, const uint16_t* other,
                         uint16_t* acc, uint16_t* rmin, uint16_t* smin) {
    const hn::ScalableTag<uint16_t> d;
    if (D % int(hn::Lanes(d)) == 0) {
      paths_d<N, Final>(d, cost, pred, pmin, out, omin, p2, P1, D, sum, other, acc, rmin, smin);
    } else {
      paths_d<N, Final>(hn::CappedTag<uint16_t, 16>(), cost, pred, pmin, out, omin, p2, P1, D, sum, other, acc, rmin,
                        smin);
    }
  }

  template <int N, bool Final, class DU>
  static HWY_INLINE void paths_d(DU d, const uint8_t* cost, const uint16_t* const* pred, const uint16_t* pmin,
                                 uint16_t* const* out, uint16_t* omin, const int* p2, int P1, int D, uint16_t* sum,
                                 const uint16_t* other, uint16_t* acc, uint16_t* rmin, uint16_t* smin) {
    constexpr int G = kFusedPaths < N ? kFusedPaths : N;
    static_assert(N % G == 0);
#pragma GCC unroll 4
    for (int k0 = 0; k0 < N; k0 += G) {
      if (k0 == 0 && k0 + G >= N) group<G, true, true, Final>(d, k0, cost, pred, pmin, out, omin, p2, P1, D, sum, other, acc, rmin, smin);
      else if (k0 == 0) group<G, true, false, Final>(d, k0, cost, pred, pmin, out, omin, p2, P1, D, sum, other, acc, rmin, smin);
      else if (k0 + G >= N) group<G, false, true, Final>(d, k0, cost, pred, pmin, out, omin, p2, P1, D, sum, other, acc, rmin, smin);
      else group<G, false, false, Final>(d, k0, cost, pred, pmin, out, omin, p2, P1, D, sum, other, acc, rmin, smin);
    }
  }

  // Paths k0..k0+G-1. First: the sum starts from other (Final) or 0, else from acc; Last: the sum
  // goes to sum (Final: also smin, rmin), else to acc.
  template <int G, bool First, bool Last, bool Final, class DU>
  static HWY_INLINE void group(DU d, int k0, const uint8_t* cost, const uint16_t* const* pred, const uint16_t* pmin,
                               uint16_t* const* out, uint16_t* omin, const int* p2, int P1, int D, uint16_t* sum,
                               const uint16_t* other, uint16_t* acc, uint16_t* rmin, uint16_t* smin) {
    using V = hn::Vec<DU>;
    constexpr int L = int(hn::MaxLanes(DU()));
    const hn::Rebind<uint8_t, DU> d8;
    const Neighbours<DU> nb;
    const V pad = hn::Set(d, kPadValue), vP1 = hn::Set(d, uint16_t(P1)), ones = hn::Set(d, uint16_t(0xFFFF));
    V cur[G], prev_x[G], cur_down[G], vmin[G], vmin_p2[G], run[G];
#pragma GCC unroll 4
    for (int g = 0; g < G; ++g) {
      const int k = k0 + g;
      nb.start(cur[g], prev_x[g], cur_down[g], pad, hn::LoadU(d, pred[k]));
      vmin[g] = hn::Set(d, pmin[k]);
      const int mp2 = int(pmin[k]) + p2[k];
      vmin_p2[g] = hn::Set(d, uint16_t(mp2 < 0x7FFF ? mp2 : 0x7FFF));
      run[g] = ones;
    }
    V sum_min = ones;
    for (int i = 0; i < D; i += L) {
      const bool more = i + L < D;
      const V c = hn::PromoteTo(d, hn::LoadU(d8, cost + i));
      V s = First ? (Final ? hn::LoadU(d, other + i) : hn::Zero(d)) : hn::LoadU(d, acc + i);
#pragma GCC unroll 4
      for (int g = 0; g < G; ++g) {
        const int k = k0 + g;
        const V next = more ? hn::LoadU(d, pred[k] + i + L) : pad;
        const V now = cur[g];
        V lo, hi;
        nb.step(cur[g], prev_x[g], cur_down[g], next, lo, hi);
        V t = hn::Min(now, hn::SaturatedAdd(hn::Min(lo, hi), vP1));
        t = hn::Min(t, vmin_p2[g]);
        const V l = hn::Sub(hn::Add(c, t), vmin[g]);
        hn::StoreU(l, d, out[k] + i);
        run[g] = hn::Min(run[g], l);
        s = hn::Add(s, l);
      }
      if constexpr (!Last) {
        hn::StoreU(s, d, acc + i);
      } else if constexpr (!Final) {
        // The W×H×D volume is read back only by the other pass, much later: stream it past the
        // caches where a vector is a whole aligned cache line (run_pass fences before publishing the row).
        if (sizeof(V) == 64 && (reinterpret_cast<uintptr_t>(sum + i) & 63) == 0) hn::Stream(s, d, sum + i);
        else hn::StoreU(s, d, sum + i);
      } else {
        hn::StoreU(s, d, sum + i);
        sum_min = hn::Min(sum_min, s);
        hn::StoreU(hn::Min(hn::LoadU(d, rmin + i), s), d, rmin + i);
      }
    }
#pragma GCC unroll 4
    for (int g = 0; g < G; ++g) omin[k0 + g] = min_lanes(d, run[g]);
    if constexpr (Last && Final) *smin = min_lanes(d, sum_min);
  }

  // The first d with t[d] == bmin (bmin is the row's minimum, so there is one).
  static int winner(const uint16_t* t, int D, uint16_t bmin) {
    const hn::ScalableTag<uint16_t> du;
    if (D % int(hn::Lanes(du)) == 0) return winner_d(du, t, D, bmin);
    return winner_d(hn::CappedTag<uint16_t, 16>(), t, D, bmin);
  }
  template <class DU>
  static HWY_INLINE int winner_d(DU d, const uint16_t* t, int D, uint16_t bmin) {
    const auto target = hn::Set(d, bmin);
    for (int i = 0; i < D; i += int(hn::Lanes(d))) {
      const auto eq = hn::Eq(hn::LoadU(d, t + i), target);
      if (!hn::AllFalse(d, eq)) return i + int(hn::FindKnownFirstTrue(d, eq));
    }
    return 0;
  }

  static void confidences(const uint16_t* bmin, const uint16_t* second, int n, float* out) {
    for (int i = 0; i < n; ++i) out[i] = second[i] > 0 ? float(1.0 - double(bmin[i]) / double(second[i])) : 0.f;
  }

  // min of t[d] over d outside best ± 1 (those lanes masked in the one or two vectors holding
  // them; t is not written).
  static uint16_t second(uint16_t* t, int D, int best) {
    const hn::ScalableTag<uint16_t> du;
    if (D % int(hn::Lanes(du)) == 0) return second_d(du, t, D, best);
    return second_d(hn::CappedTag<uint16_t, 16>(), t, D, best);
  }
  template <class DU>
  static HWY_INLINE uint16_t second_d(DU d, const uint16_t* t, int D, int best) {
    const hn::RebindToSigned<DU> di;
    const int N = int(hn::Lanes(d));
    const auto ones = hn::Set(d, uint16_t(0xFFFF));
    auto m = ones;
    for (int i = 0; i < D; i += N) {
      const auto v = hn::LoadU(d, t + i);
      if (i + N <= best - 1 || i > best + 1) {
        m = hn::Min(m, v);
      } else {
        const auto rel = hn::Add(hn::Iota(di, 0), hn::Set(di, int16_t(i - best)));
        const auto near = hn::RebindMask(d, hn::Lt(hn::Abs(rel), hn::Set(di, int16_t(2))));
        m = hn::Min(m, hn::IfThenElse(near, ones, v));
      }
    }
    return min_lanes(d, m);
  }
};
#endif  // HWY_TARGET == HWY_SCALAR

}  // namespace HWY_NAMESPACE
}  // namespace binocle::detail::census
HWY_AFTER_NAMESPACE();

// The row stages over Hwy, in this target's namespace and #pragma region.
HWY_BEFORE_NAMESPACE();
#define BINOCLE_CENSUS_ROWS_NS HWY_NAMESPACE
#include "binocle/disparity_census_rows.hpp"
#undef BINOCLE_CENSUS_ROWS_NS
namespace binocle::detail::census {
namespace HWY_NAMESPACE {
const Kernels* hwy_kernels() {
  static const Kernels k = Rows<Hwy>::table(hwy::TargetName(HWY_TARGET));
  return &k;
}
}  // namespace HWY_NAMESPACE
}  // namespace binocle::detail::census
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace binocle::detail::census {
HWY_EXPORT(hwy_kernels);
const Kernels& kernels_hwy() { return *HWY_DYNAMIC_DISPATCH(hwy_kernels)(); }
}  // namespace binocle::detail::census
#endif
