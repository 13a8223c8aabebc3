// Internal to stripes.cpp: the vector kernels of the stripe extractor. find_hits_row is written
// once over Google Highway (stripes_hwy.cpp) and dispatched at run time to the best target of the
// CPU; the hand-written AVX2 version in stripes.cpp is kept beside it (BINOCLE_SIMD=avx2).
#pragma once

#include <cstdint>
#include <vector>

namespace binocle::detail::stripes {

// Appends base | x for every x in [0, w) with row[x] >= thr, in increasing x.
void find_hits_row(const uint8_t* row, int w, int thr, uint32_t base, std::vector<uint32_t>& hits);

}  // namespace binocle::detail::stripes
