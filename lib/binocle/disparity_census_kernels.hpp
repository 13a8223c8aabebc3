// Internal to census_sgm (disparity_census*.cpp): the per-row stages, compiled once per
// instruction set (AVX2 or the portable fallback in disparity_census.cpp, AVX-512 in
// disparity_census_avx512.cpp) and chosen at run time. Only plain structs and raw pointers cross
// the boundary, so no inline function or template is shared between translation units built with
// different -m flags.
#pragma once

#include <cstddef>
#include <cstdint>

namespace binocle::detail::census {

constexpr uint16_t kPadValue = 0x3FFF;  // P(-1) and P(D): never the minimum (L <= 85 + 8000)
// Cost of a match that leaves the right image (left margin): census only / with the AD term.
constexpr uint8_t kOutsideCost = 24, kOutsideCostAd = 36;
// A pixel's census + AD cost is clamped here, so three of them sum in a byte (the AVX-512 box).
constexpr uint8_t kMaxPixelCost = 85;
// Finish::match_cost is 255 (no evidence of a match) for pixels whose census has fewer bits set.
constexpr int kMinCensusBits = 4;

struct Ctx {
  int W = 0, H = 0, D = 0, P1 = 0, P2 = 0;
  int cost_window = 1;                 // 1 or 3: box of census costs summed per pixel
  bool diagonals = true;
  const uint64_t* census_l = nullptr;  // row stride W
  const uint64_t* census_r = nullptr;
  const uint8_t* grey = nullptr;       // left image for adaptive P2 and the AD term
  const uint8_t* grey_r = nullptr;     // right image (AD term)
  size_t grey_step = 0, grey_r_step = 0;  // bytes
  int ad_cap = 0;                      // AD term min(|ΔI|, ad_cap) added to the Hamming cost (0 = off)
  uint8_t outside_cost = kOutsideCost;
  int p2_lut[256] = {};                // adaptive P2 by |ΔI|
  uint8_t* costs = nullptr;            // W×H×D matching costs (row_costs), by the row's first pass
};

// Raw view of one pass's state (PassState in disparity_census.cpp): the vertical and both
// diagonal paths keep one W×D buffer each, updated in place; the horizontal path keeps one D
// buffer.
struct PassView {
  uint16_t* buf[3];    // W×D each: vertical, diagonal from x-Dir, diagonal from x+Dir
  uint16_t* mins[3];   // W each, indexed like buf
  uint16_t *h, *acc;   // D each
  const uint16_t* zero;  // D zeros
  uint8_t* ham;        // W×D Hamming costs of one row (cost window > 1)
  uint64_t* rrev;      // W+D+16: reversed right census row (see hamming_row)
  uint8_t* grev;       // W+D+64: reversed right grey row (AD term, like rrev)
  uint16_t* hsum[3];   // ring of horizontally summed Hamming rows
  int* hsum_row;       // [3]: image row held by each ring slot
  // Of the row being finalized: rmin[W-1-xr] = min_d S(xr+d, d), the right image's minimum cost
  // (W+D+16), and bmin[x] = min_d S(x, d) (W).
  uint16_t *rmin, *bmin;
};

// What finalize_row needs of DisparityOptions and the outputs.
struct Finish {
  float* disparity = nullptr;  // CV_32F rows
  float* confidence = nullptr;
  size_t disparity_step = 0, confidence_step = 0;  // floats
  uint8_t* match_cost = nullptr;  // optional: the matching cost C(x, y, d) at the integer winner (255 = invalid
                                  // or kMinCensusBits)
  size_t match_cost_step = 0;     // bytes
  double uniqueness = 0;                           // fraction
  bool left_margin = false, lr_check = true;
  int lr_max_diff = 1;
  int subpixel = 2;  // 0 none, 1 parabola, 2 equiangular (Subpixel's order)
};

struct Kernels {
  const char* name;
  // 9×7 census of one image row: centre points at the row's first pixel in an image padded by
  // 4 columns and 3 rows (step bytes per row); out[x] bit k set when neighbour k (row-major,
  // centre skipped) is darker than the centre.
  void (*census_row)(const uint8_t* centre, size_t step, int W, uint64_t* out);
  // Matching costs of row y (W×D bytes).
  void (*row_costs)(const Ctx&, const PassView&, int y, uint8_t* cost);
  // [forward][final]: aggregates one pass's paths of row y (the pass's i-th row) into sum_row,
  // plus other_row when final (then also bmin and rmin).
  void (*aggregate_row[2][2])(const Ctx&, const PassView&, int i, int y, uint16_t* sum_row,
                              const uint16_t* other_row);
  // Disparity and confidence of row y from its summed costs (modified temporarily).
  void (*finalize_row)(const Ctx&, const Finish&, int y, uint16_t* total, const uint16_t* bmin, const uint16_t* rmin);
};

// The portable kernels (disparity_census_hwy.cpp, Google Highway): the best target the CPU supports
// among those compiled (HWY_DYNAMIC_DISPATCH, so hwy::SetSupportedTargetsForTest applies); name is
// the target's (hwy::TargetName: "AVX3_DL", "AVX2", "SSE4", "NEON", "SCALAR").
const Kernels& kernels_hwy();
// The hand-written x86 kernels, kept beside for comparison:
const Kernels& kernels_avx2();    // AVX2, or portable C++ when built without -mavx2
const Kernels* kernels_avx512();  // nullptr when the compiler lacks AVX-512; the caller checks the CPU

// The kernels census_sgm uses now: kernels_hwy(), unless the environment variable BINOCLE_SIMD is
// "avx2" or "avx512" (the hand-written ones; "avx512" only where the CPU has avx512f/bw/vl/vpopcntdq)
// for tests and benchmarks comparing them.
const Kernels& active_kernels();

}  // namespace binocle::detail::census
