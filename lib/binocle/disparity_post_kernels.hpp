// Internal to disparity.cpp: the vector kernel of the hole-border median, written once over Google
// Highway (disparity_post_hwy.cpp) and dispatched at run time; the hand-written AVX2 version in
// disparity.cpp is kept beside it (BINOCLE_SIMD=avx2).
#pragma once

#include <cstddef>
#include <cstdint>

namespace binocle::detail::post {

// The k-th smallest of the values rows[y][x] (rows at disp + y·disp_step floats, y in [0, n_rows),
// x in [x0, x1]) whose 1/16 px bin (bins + y·bin_step) is b. v: room for n_rows·(x1 - x0 + 1) + 16
// floats; rows and bins readable 16 entries past x1.
using BinKth = float (*)(const float* disp, size_t disp_step, const uint16_t* bins, size_t bin_step, int n_rows,
                         int x0, int x1, uint16_t b, int k, float* v);
BinKth bin_kth();  // the best target's

}  // namespace binocle::detail::post
