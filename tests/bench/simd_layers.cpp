// Why Highway and not xsimd (docs/simd.md): the SGM path step of census-sgm, the matcher's hottest
// loop, written portably in each layer for AVX2 and timed in one run. Not part of the build (xsimd
// is not a dependency); build and run by hand:
//
//   g++ -std=c++20 -O2 -march=haswell -maes tests/bench/simd_layers.cpp -o /tmp/simd_layers && /tmp/simd_layers
//
// Per pixel and path: L(d) = C(d) + min(P(d), min(P(d-1), P(d+1)) + P1, minP + P2) - minP over
// D = 128 uint16 lanes, in place, and min_d L. Highway 1.0.3 has the in-register neighbour shifts
// (CombineShiftRightBytes, ConcatLowerUpper) and lane reductions; xsimd 8.1 has neither (no slide,
// no reduce_min, no popcount, no widening load from uint8), so its portable form loads P(d±1)
// unaligned from a padded ping-pong row, widens the costs through memory and reduces through memory.
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <random>
#include <vector>

#include <hwy/highway.h>
#include <xsimd/xsimd.hpp>

namespace hn = hwy::HWY_NAMESPACE;

constexpr int D = 128, W = 640, kPad = 0x3FFF;

// Highway: registers only.
uint16_t step_hwy(const uint8_t* cost, uint16_t* p, uint16_t pmin, int P1, int P2) {
  const hn::Full256<uint16_t> d;
  const hn::Rebind<uint8_t, decltype(d)> d8;
  constexpr int L = 16;
  const auto pad = hn::Set(d, kPad), vP1 = hn::Set(d, uint16_t(P1)), vmin = hn::Set(d, pmin);
  const auto vmp2 = hn::Set(d, uint16_t(std::min(pmin + P2, 0x7FFF)));
  auto prev = pad, cur = hn::LoadU(d, p), run = hn::Set(d, uint16_t(0xFFFF));
  for (int i = 0; i < D; i += L) {
    const auto next = i + L < D ? hn::LoadU(d, p + i + L) : pad;
    const auto lo = hn::CombineShiftRightBytes<14>(d, cur, hn::ConcatLowerUpper(d, cur, prev));
    const auto hi = hn::CombineShiftRightBytes<2>(d, hn::ConcatLowerUpper(d, next, cur), cur);
    auto t = hn::Min(cur, hn::SaturatedAdd(hn::Min(lo, hi), vP1));
    t = hn::Min(t, vmp2);
    const auto l = hn::Sub(hn::Add(hn::PromoteTo(d, hn::LoadU(d8, cost + i)), t), vmin);
    hn::StoreU(l, d, p + i);
    run = hn::Min(run, l);
    prev = cur;
    cur = next;
  }
  const hn::Full128<uint16_t> dh;
  return hn::GetLane(hn::MinOfLanes(dh, hn::Min(hn::LowerHalf(dh, run), hn::UpperHalf(dh, run))));
}

// xsimd: P(d±1) by unaligned loads from a padded row (in: pad, D values, pad), written to another
// padded row (ping-pong, so no copy), the minimum through memory.
uint16_t step_xsimd(const uint8_t* cost, const uint16_t* scratch, uint16_t* p, uint16_t pmin, int P1, int P2) {
  using B = xsimd::batch<uint16_t, xsimd::avx2>;
  constexpr int L = int(B::size);
  const B vP1 = B(uint16_t(P1)), vmin = B(pmin), vmp2 = B(uint16_t(std::min(pmin + P2, 0x7FFF)));
  B run = B(uint16_t(0xFFFF));
  for (int i = 0; i < D; i += L) {
    const B cur = B::load_unaligned(scratch + 1 + i), lo = B::load_unaligned(scratch + i),
            hi = B::load_unaligned(scratch + 2 + i);
    alignas(32) uint16_t c16[L];
    for (int j = 0; j < L; ++j) c16[j] = cost[i + j];
    B t = xsimd::min(cur, xsimd::sadd(xsimd::min(lo, hi), vP1));
    t = xsimd::min(t, vmp2);
    const B l = B::load_aligned(c16) + t - vmin;
    l.store_unaligned(p + i);
    run = xsimd::min(run, l);
  }
  alignas(32) uint16_t r[L];
  run.store_aligned(r);
  return *std::min_element(r, r + L);
}

int main() {
  std::mt19937 rng(1);
  std::vector<uint8_t> cost(size_t(W) * D);
  for (auto& c : cost) c = uint8_t(rng() % 64);
  std::vector<uint16_t> a(D, 0), b[2] = {std::vector<uint16_t>(D + 2, kPad), std::vector<uint16_t>(D + 2, kPad)};
  double best_h = 1e9, best_x = 1e9;
  uint64_t check_h = 0, check_x = 0;
  for (int rep = 0; rep < 41; ++rep) {
    for (int which = 0; which < 2; ++which) {
      std::fill(a.begin(), a.end(), 0);
      for (auto& v : b) std::fill(v.begin() + 1, v.end() - 1, 0);
      uint16_t mh = 0, mx = 0;
      const auto t0 = std::chrono::steady_clock::now();
      for (int row = 0; row < 100; ++row)
        for (int x = 0; x < W; ++x) {
          if (which == 0) mh = step_hwy(cost.data() + size_t(x) * D, a.data(), mh, 8, 96), check_h += mh;
          else mx = step_xsimd(cost.data() + size_t(x) * D, b[x & 1].data(), b[~x & 1].data() + 1, mx, 8, 96),
               check_x += mx;
        }
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      (which == 0 ? best_h : best_x) = std::min(which == 0 ? best_h : best_x, s);
    }
  }
  std::printf("SGM path step, AVX2, D %d, %d pixels x 100 rows, best of 41: Highway %.2f ms, xsimd %.2f ms, "
              "xsimd / Highway %.2f (same results: %s)\n",
              D, W, best_h * 1e3, best_x * 1e3, best_x / best_h, check_h == check_x ? "yes" : "NO");
  return check_h == check_x ? 0 : 1;
}
