// Portable SIMD kernels of the stripe extractor (see stripes_kernels.hpp), compiled once per
// Highway target (foreach_target) and dispatched at run time.
#include "binocle/simd_hwy.hpp"  // the target set, before Highway
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "binocle/stripes_hwy.cpp"
#include <hwy/foreach_target.h>  // before highway.h
#include <hwy/highway.h>

#include "binocle/stripes_kernels.hpp"

HWY_BEFORE_NAMESPACE();
namespace binocle::detail::stripes {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

void find_hits_row(const uint8_t* row, int w, int thr, uint32_t base, std::vector<uint32_t>& hits) {
  int x = 0;
#if HWY_TARGET != HWY_SCALAR
  const hn::ScalableTag<uint8_t> d;
  constexpr int N = int(hn::MaxLanes(decltype(d)()));
  const auto t = hn::Set(d, uint8_t(thr));
  for (; x + N <= w; x += N) {
    const auto v = hn::LoadU(d, row + x);
    const auto ge = hn::Eq(hn::Max(v, t), v);
    if (hn::AllFalse(d, ge)) continue;
    uint8_t bits[(N + 7) / 8 > 8 ? (N + 7) / 8 : 8] = {};
    hn::StoreMaskBits(d, ge, bits);
    for (int b0 = 0; b0 < N; b0 += 64) {
      uint64_t m = 0;
      for (int i = 0; i < 8 && b0 / 8 + i < (N + 7) / 8; ++i) m |= uint64_t(bits[b0 / 8 + i]) << (8 * i);
      while (m) {
        hits.push_back(base | uint32_t(x + b0 + __builtin_ctzll(m)));
        m &= m - 1;
      }
    }
  }
#endif
  for (; x < w; ++x)
    if (row[x] >= thr) hits.push_back(base | uint32_t(x));
}

}  // namespace HWY_NAMESPACE
}  // namespace binocle::detail::stripes
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace binocle::detail::stripes {
HWY_EXPORT(find_hits_row);
void find_hits_row(const uint8_t* row, int w, int thr, uint32_t base, std::vector<uint32_t>& hits) {
  HWY_DYNAMIC_DISPATCH(find_hits_row)(row, w, thr, base, hits);
}
}  // namespace binocle::detail::stripes
#endif
