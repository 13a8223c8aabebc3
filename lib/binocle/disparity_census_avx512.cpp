// AVX-512 (F/BW/VL/VPOPCNTDQ) primitives of census_sgm's row stages: 32 uint16 lanes per
// instruction, the four paths of one pixel fused into one pass over d (the matching cost is
// loaded once and the path sum stays in a register: 32 vector registers hold the four paths'
// state), masked tails instead of padding, and vpopcntq for the Hamming costs. Results are
// identical to the AVX2 unit's (disparity_census.cpp): the same saturating uint16 arithmetic, and
// sums are mod 2^16 in any order.
//
// This file is compiled with -mavx512f -mavx512bw -mavx512vl -mavx512vpopcntdq (CMakeLists.txt)
// when the compiler takes them; disparity_census.cpp calls it only on CPUs that have them.
#include "binocle/disparity_census_kernels.hpp"

#if defined(__AVX512F__) && defined(__AVX512BW__) && defined(__AVX512VL__) && defined(__AVX512VPOPCNTDQ__)
// GCC 12's AVX-512 intrinsics start from _mm*_undefined_*() and warn -Wuninitialized once
// inlined (GCC bug 105593); the locations are in the header, so silence it there only.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <immintrin.h>
#pragma GCC diagnostic pop

#include "binocle/disparity_census_rows.hpp"

namespace binocle::detail::census {
namespace {

// Lanes of block d that hold d < D (D - d is 16 or >= 32: D is a multiple of 16).
inline __mmask32 lanes(int d, int D) { return D - d >= 32 ? __mmask32(0xFFFFFFFFu) : __mmask32(0xFFFFu); }

inline uint16_t min_epu16(__m512i v) {
  const __m256i a = _mm256_min_epu16(_mm512_castsi512_si256(v), _mm512_extracti64x4_epi64(v, 1));
  const __m128i b = _mm_min_epu16(_mm256_castsi256_si128(a), _mm256_extracti128_si256(a, 1));
  return uint16_t(_mm_cvtsi128_si32(_mm_minpos_epu16(b)) & 0xFFFF);
}

// Loads and stores of one block: plain for full blocks, masked only for a tail (masked loads do
// not take store-forwarded data, and the rmin windows of neighbouring pixels overlap).
constexpr __mmask32 kFull = __mmask32(0xFFFFFFFFu);
inline __m512i load(const uint16_t* p, __mmask32 m) {
  return m == kFull ? _mm512_loadu_si512(p) : _mm512_maskz_loadu_epi16(m, p);
}
inline __m512i load_or(__m512i fill, const uint16_t* p, __mmask32 m) {
  return m == kFull ? _mm512_loadu_si512(p) : _mm512_mask_loadu_epi16(fill, m, p);
}
inline void store(uint16_t* p, __mmask32 m, __m512i v) {
  if (m == kFull) _mm512_storeu_si512(p, v);
  else _mm512_mask_storeu_epi16(p, m, v);
}
inline __m512i load_u8(const uint8_t* p, __mmask32 m) {
  return _mm512_cvtepu8_epi16(m == kFull ? _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p))
                                         : _mm256_maskz_loadu_epi8(m, p));
}

struct Avx512 {
  // 64 pixels at a time: one byte comparison per neighbour gives a 64-bit mask over the pixels
  // (M[k] bit x); the census words are that 64×64 bit matrix transposed (out[x] bit k).
  static void census_row(const uint8_t* c, size_t step, int W, uint64_t* out) {
    constexpr int kW = 9, kH = 7;
    for (int x0 = 0; x0 < W; x0 += 64) {
      const int n = W - x0 < 64 ? W - x0 : 64;
      const __mmask64 valid = n == 64 ? ~__mmask64(0) : (__mmask64(1) << n) - 1;
      const __m512i centre = _mm512_maskz_loadu_epi8(valid, c + x0);
      uint64_t m[64];
      int bit = 0;
      for (int dy = -kH / 2; dy <= kH / 2; ++dy) {
        const uint8_t* row = c + x0 + ptrdiff_t(dy) * ptrdiff_t(step);
        for (int dx = -kW / 2; dx <= kW / 2; ++dx) {
          if (dx == 0 && dy == 0) continue;
          m[bit++] = _mm512_cmplt_epu8_mask(_mm512_maskz_loadu_epi8(valid, row + dx), centre);
        }
      }
      m[62] = m[63] = 0;
      // Transpose (Hacker's Delight 7-3, LSB-first): at level j swap the block of rows k / k|j
      // between the columns with bit j set in row k and those with it clear in row k|j.
      uint64_t mask = 0x00000000FFFFFFFFull;
      for (int j = 32; j != 0; j >>= 1, mask ^= mask << j)
        for (int k = 0; k < 64; k = ((k | j) + 1) & ~j) {
          const uint64_t t = ((m[k] >> j) ^ m[k | j]) & mask;
          m[k | j] ^= t;
          m[k] ^= t << j;
        }
      for (int x = 0; x < n; ++x) out[x0 + x] = m[x];
    }
  }

  // One SGM step of N paths at one pixel (see disparity_census.cpp's paths_step): for each d block,
  //   L_k(d) = C(d) + min(P_k(d), P_k(d±1) + P1, minP_k + P2_k) - minP_k,  sum = other + Σ_k L_k.
  // out[k] may be pred[k] (in place): block d+32 is loaded before block d is stored.
  template <int N, bool Final>
  static void paths_step(const uint8_t* cost, const uint16_t* const* pred, const uint16_t* pmin, uint16_t* const* out,
                         uint16_t* omin, const int* p2, int P1, int D, uint16_t* sum, const uint16_t* other,
                         uint16_t* /*acc*/, uint16_t* rmin, uint16_t* smin) {
    // D a multiple of 32 (the usual 64 / 128 / 224 / 256): no tail, no mask tests in the loop.
    if (D % 32 == 0) paths_step_d<N, Final, false>(cost, pred, pmin, out, omin, p2, P1, D, sum, other, rmin, smin);
    else paths_step_d<N, Final, true>(cost, pred, pmin, out, omin, p2, P1, D, sum, other, rmin, smin);
  }

  template <int N, bool Final, bool Tail>
  static void paths_step_d(const uint8_t* cost, const uint16_t* const* pred, const uint16_t* pmin,
                           uint16_t* const* out, uint16_t* omin, const int* p2, int P1, int D, uint16_t* sum,
                           const uint16_t* other, uint16_t* rmin, uint16_t* smin) {
    auto lanes = [D](int d) { return Tail ? census::lanes(d, D) : kFull; };
    // P(d-1) = lane j-1 of (prev, cur), P(d+1) = lane j+1 of (cur, next); index bit 5 picks the second.
    const __m512i idx_lo = _mm512_set_epi16(30, 29, 28, 27, 26, 25, 24, 23, 22, 21, 20, 19, 18, 17, 16, 15, 14, 13,
                                            12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0, 63);
    const __m512i idx_hi = _mm512_set_epi16(32, 31, 30, 29, 28, 27, 26, 25, 24, 23, 22, 21, 20, 19, 18, 17, 16, 15,
                                            14, 13, 12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1);
    const __m512i pad = _mm512_set1_epi16(int16_t(kPadValue));
    const __m512i vP1 = _mm512_set1_epi16(int16_t(P1));
    __m512i prev[N], cur[N], vmin[N], vmin_p2[N], run[N];
    const __mmask32 m0 = lanes(0);
#pragma GCC unroll 4
    for (int k = 0; k < N; ++k) {
      prev[k] = pad;
      cur[k] = load_or(pad, pred[k], m0);
      vmin[k] = _mm512_set1_epi16(int16_t(pmin[k]));
      const int mp2 = int(pmin[k]) + p2[k];
      vmin_p2[k] = _mm512_set1_epi16(int16_t(mp2 < 0x7FFF ? mp2 : 0x7FFF));
      run[k] = _mm512_set1_epi16(-1);
    }
    __m512i sum_min = _mm512_set1_epi16(-1);
    for (int d = 0; d < D; d += 32) {
      const __mmask32 m = lanes(d);
      const bool more = d + 32 < D;
      const __mmask32 mn = more ? lanes(d + 32) : __mmask32(0);
      const __m512i c = load_u8(cost + d, m);
      __m512i s = Final ? load(other + d, m) : _mm512_setzero_si512();
#pragma GCC unroll 4
      for (int k = 0; k < N; ++k) {
        const __m512i next = more ? load_or(pad, pred[k] + d + 32, mn) : pad;
        const __m512i lo = _mm512_permutex2var_epi16(cur[k], idx_lo, prev[k]);
        const __m512i hi = _mm512_permutex2var_epi16(cur[k], idx_hi, next);
        __m512i t = _mm512_min_epu16(cur[k], _mm512_adds_epu16(_mm512_min_epu16(lo, hi), vP1));
        t = _mm512_min_epu16(t, vmin_p2[k]);
        const __m512i l = _mm512_sub_epi16(_mm512_add_epi16(c, t), vmin[k]);
        store(out[k] + d, m, l);
        run[k] = _mm512_mask_min_epu16(run[k], m, run[k], l);
        s = _mm512_add_epi16(s, l);
        prev[k] = cur[k];
        cur[k] = next;
      }
      if constexpr (!Final) {
        // The W×H×D volume is read back only by the other pass, much later: stream it past the
        // caches (no read for ownership). run_pass fences before publishing the row.
        if (m == kFull && (reinterpret_cast<uintptr_t>(sum + d) & 63) == 0) _mm512_stream_si512(reinterpret_cast<__m512i*>(sum + d), s);
        else store(sum + d, m, s);
      } else {
        store(sum + d, m, s);
        sum_min = _mm512_mask_min_epu16(sum_min, m, sum_min, s);
        store(rmin + d, m, _mm512_min_epu16(load(rmin + d, m), s));
      }
    }
#pragma GCC unroll 4
    for (int k = 0; k < N; ++k) omin[k] = min_epu16(run[k]);
    if constexpr (Final) *smin = min_epu16(sum_min);
  }

  // out[x*D + d] = popcount(cl[x] ^ rrev[W-1-x+d]), 16 d per step.
  static void hamming_row(const uint64_t* cl, const uint64_t* rrev, int W, int D, uint8_t* out) {
    for (int x = 0; x < W; ++x) {
      const __m512i l = _mm512_set1_epi64(int64_t(cl[x]));
      const uint64_t* r = rrev + (W - 1 - x);
      uint8_t* o = out + size_t(x) * D;
      for (int d = 0; d < D; d += 16) {
        const __m512i a = _mm512_popcnt_epi64(_mm512_xor_si512(l, _mm512_loadu_si512(r + d)));
        const __m512i b = _mm512_popcnt_epi64(_mm512_xor_si512(l, _mm512_loadu_si512(r + d + 8)));
        _mm_storeu_si128(reinterpret_cast<__m128i*>(o + d),
                         _mm_unpacklo_epi64(_mm512_cvtepi64_epi8(a), _mm512_cvtepi64_epi8(b)));
      }
    }
  }

  static void add_ad(const uint8_t* l, const uint8_t* grev, int W, int D, uint8_t cap, uint8_t* out) {
    const __m512i vcap = _mm512_set1_epi8(int8_t(cap)), vmax = _mm512_set1_epi8(int8_t(kMaxPixelCost));
    auto ad_sum = [&](__m512i cur, __m512i v, __m512i vl) {
      const __m512i ad = _mm512_min_epu8(_mm512_or_si512(_mm512_subs_epu8(v, vl), _mm512_subs_epu8(vl, v)), vcap);
      return _mm512_min_epu8(_mm512_adds_epu8(cur, ad), vmax);
    };
    for (int x = 0; x < W; ++x) {
      const __m512i vl = _mm512_set1_epi8(int8_t(l[x]));
      const uint8_t* g = grev + (W - 1 - x);
      uint8_t* o = out + size_t(x) * D;
      int d = 0;
      for (; d + 64 <= D; d += 64) _mm512_storeu_si512(o + d, ad_sum(_mm512_loadu_si512(o + d), _mm512_loadu_si512(g + d), vl));
      // Tails of 32 and 16 (D is a multiple of 16) with plain narrower loads and stores.
      if (d + 32 <= D) {
        auto ld = [](const uint8_t* p) { return _mm512_castsi256_si512(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p))); };
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(o + d), _mm512_castsi512_si256(ad_sum(ld(o + d), ld(g + d), vl)));
        d += 32;
      }
      if (d < D) {
        auto ld = [](const uint8_t* p) { return _mm512_castsi128_si512(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p))); };
        _mm_storeu_si128(reinterpret_cast<__m128i*>(o + d), _mm512_castsi512_si128(ad_sum(ld(o + d), ld(g + d), vl)));
      }
    }
  }

  // The ring slot holds bytes here (sums of 3 pixel costs <= 3 · kMaxPixelCost = 255), half the memory traffic of
  // uint16; only mean3 below reads it. 64 lanes per add.
  static void horizontal_sum(const uint8_t* ham, int W, int D, uint16_t* slot) {
    uint8_t* out = reinterpret_cast<uint8_t*>(slot);
    for (int x = 0; x < W; ++x) {
      const uint8_t* a = ham + size_t(x > 0 ? x - 1 : 0) * D;
      const uint8_t* b = ham + size_t(x) * D;
      const uint8_t* e = ham + size_t(x + 1 < W ? x + 1 : W - 1) * D;
      uint8_t* o = out + size_t(x) * D;
      int d = 0;
      for (; d + 64 <= D; d += 64)
        _mm512_storeu_si512(o + d, _mm512_add_epi8(_mm512_add_epi8(_mm512_loadu_si512(a + d), _mm512_loadu_si512(b + d)),
                                                   _mm512_loadu_si512(e + d)));
      for (; d < D; d += 16) {
        auto ld = [d](const uint8_t* p) { return _mm_loadu_si128(reinterpret_cast<const __m128i*>(p + d)); };
        _mm_storeu_si128(reinterpret_cast<__m128i*>(o + d), _mm_add_epi8(_mm_add_epi8(ld(a), ld(b)), ld(e)));
      }
    }
  }

  // cost = round((h0 + h1 + h2) / 9) from three byte slots of horizontal_sum (<= 765 in uint16;
  // the mean <= 85, so narrowing without saturation is exact). 64 bytes per store (a masked
  // vpmovwb store is slow); n is a multiple of 16.
  static void mean3(const uint16_t* s0, const uint16_t* s1, const uint16_t* s2, size_t n, uint8_t* cost) {
    const uint8_t* h0 = reinterpret_cast<const uint8_t*>(s0);
    const uint8_t* h1 = reinterpret_cast<const uint8_t*>(s1);
    const uint8_t* h2 = reinterpret_cast<const uint8_t*>(s2);
    const __m512i ninth = _mm512_set1_epi16(3641);  // round(2^15 / 9): mulhrs gives round(s / 9)
    const __m512i order = _mm512_set_epi64(7, 5, 3, 1, 6, 4, 2, 0);  // undo packus' lane interleave
    auto mean = [&](size_t i, __mmask32 m) {
      const __m512i s = _mm512_add_epi16(_mm512_add_epi16(load_u8(h0 + i, m), load_u8(h1 + i, m)), load_u8(h2 + i, m));
      return _mm512_mulhrs_epi16(s, ninth);
    };
    size_t i = 0;
    for (; i + 64 <= n; i += 64) {
      const __m512i p = _mm512_packus_epi16(mean(i, kFull), mean(i + 32, kFull));
      _mm512_storeu_si512(cost + i, _mm512_permutexvar_epi64(order, p));
    }
    for (; i < n; i += 32) {
      const __mmask32 m = n - i >= 32 ? kFull : __mmask32(0xFFFFu);
      const __m256i b = _mm512_cvtepi16_epi8(mean(i, m));
      if (m == kFull) _mm256_storeu_si256(reinterpret_cast<__m256i*>(cost + i), b);
      else _mm_storeu_si128(reinterpret_cast<__m128i*>(cost + i), _mm256_castsi256_si128(b));
    }
  }

  static int winner(const uint16_t* t, int D, uint16_t bmin) {
    const __m512i target = _mm512_set1_epi16(int16_t(bmin));
    for (int d = 0; d < D; d += 32) {
      const __mmask32 m = lanes(d, D);
      const __mmask32 eq = _mm512_mask_cmpeq_epi16_mask(m, load(t + d, m), target);
      if (eq) return d + __builtin_ctz(eq);
    }
    return 0;
  }

  // float(1 - bmin / second) in double, 8 lanes (vdivpd rounds like the scalar division).
  static void confidences(const uint16_t* bmin, const uint16_t* second, int n, float* out) {
    const __m512d one = _mm512_set1_pd(1.0);
    for (int i = 0; i < n; i += 8) {
      const __mmask8 m = n - i >= 8 ? __mmask8(0xFF) : __mmask8((1u << (n - i)) - 1);
      auto wide = [m](const uint16_t* p) {
        return _mm512_cvtepi32_pd(_mm256_cvtepu16_epi32(_mm_maskz_loadu_epi16(m, p)));
      };
      const __m512d b = wide(bmin + i), s = wide(second + i);
      const __mmask8 nz = _mm512_mask_cmpneq_pd_mask(m, s, _mm512_setzero_pd());
      const __m512d q = _mm512_maskz_div_pd(nz, b, _mm512_mask_blend_pd(nz, one, s));
      const __m256 c = _mm512_cvtpd_ps(_mm512_mask_sub_pd(_mm512_setzero_pd(), nz, one, q));
      _mm256_mask_storeu_ps(out + i, m, c);
    }
  }

  // min of t[d] over d outside best ± 1, by masking those lanes (t is not written).
  static uint16_t second(uint16_t* t, int D, int best) {
    __m512i v = _mm512_set1_epi16(-1);
    for (int d = 0; d < D; d += 32) {
      const int lo = best - 1 - d;  // first excluded lane of this block
      const uint64_t ex = lo >= 0 ? (lo < 32 ? uint64_t(7) << lo : 0) : (lo > -3 ? uint64_t(7) >> -lo : 0);
      const __mmask32 m = lanes(d, D) & __mmask32(~ex);
      v = _mm512_mask_min_epu16(v, m, v, load(t + d, lanes(d, D)));
    }
    return min_epu16(v);
  }
};

constexpr Kernels kAvx512 = Rows<Avx512>::table("avx512");

}  // namespace

const Kernels* kernels_avx512() { return &kAvx512; }

}  // namespace binocle::detail::census

#else

namespace binocle::detail::census {
const Kernels* kernels_avx512() { return nullptr; }
}  // namespace binocle::detail::census

#endif
