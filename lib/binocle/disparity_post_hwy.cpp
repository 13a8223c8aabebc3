// Portable SIMD kernel of the hole-border median (see disparity_post_kernels.hpp): the window's
// values in the median's bin packed to the front (CompressStore), then the k-th of up to 16 by
// vector compares, nth_element for more. Compiled once per Highway target, dispatched at run time.
#include "binocle/simd_hwy.hpp"  // the target set, before Highway
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "binocle/disparity_post_hwy.cpp"
#include <hwy/foreach_target.h>  // before highway.h
#include <hwy/highway.h>

#include <algorithm>

#include "binocle/disparity_post_kernels.hpp"

HWY_BEFORE_NAMESPACE();
namespace binocle::detail::post {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

// The k-th smallest of v[0, n): up to 16 values, the one whose count of smaller values is <= k <
// its count of smaller-or-equal values; else nth_element.
float select_kth(float* v, size_t n, int k) {
#if HWY_TARGET != HWY_SCALAR
  if (n <= 16) {
    const hn::CappedTag<float, 16> d;
    constexpr size_t N = hn::MaxLanes(decltype(d)());
    for (size_t i = n; i < 16; ++i) v[i] = __builtin_huge_valf();  // never below or equal to a finite value
    hn::Vec<decltype(d)> a[16 / N];
    for (size_t j = 0; j < 16 / N; ++j) a[j] = hn::LoadU(d, v + j * N);
    for (size_t i = 0; i < n; ++i) {
      const auto c = hn::Set(d, v[i]);
      size_t lt = 0, le = 0;
      for (size_t j = 0; j < 16 / N; ++j) {
        lt += hn::CountTrue(d, hn::Lt(a[j], c));
        le += hn::CountTrue(d, hn::Le(a[j], c));
      }
      if (lt <= size_t(k) && size_t(k) < le) return v[i];
    }
  }
#endif
  std::nth_element(v, v + k, v + n);
  return v[k];
}

float bin_kth(const float* disp, size_t disp_step, const uint16_t* bins, size_t bin_step, int n_rows, int x0, int x1,
              uint16_t b, int k, float* v) {
  size_t cnt = 0;
  for (int y = 0; y < n_rows; ++y) {
    const float* row = disp + size_t(y) * disp_step;
    const uint16_t* brow = bins + size_t(y) * bin_step;
#if HWY_TARGET != HWY_SCALAR
    const hn::ScalableTag<float> df;
    const hn::Rebind<uint16_t, decltype(df)> d16;
    const hn::RebindToUnsigned<decltype(df)> du;
    const int N = int(hn::Lanes(df));
    const auto vb = hn::Set(du, uint32_t(b));
    for (int xx = x0; xx <= x1; xx += N) {
      // Lanes past x1 never match.
      auto hit = hn::RebindMask(df, hn::Eq(hn::PromoteTo(du, hn::LoadU(d16, brow + xx)), vb));
      if (x1 - xx < N - 1) hit = hn::And(hit, hn::FirstN(df, size_t(x1 - xx + 1)));
      cnt += hn::CompressStore(hn::LoadU(df, row + xx), hit, df, v + cnt);
    }
#else
    for (int xx = x0; xx <= x1; ++xx) {
      v[cnt] = row[xx];
      cnt += brow[xx] == b;
    }
#endif
  }
  return select_kth(v, cnt, k);
}

BinKth bin_kth_ptr() { return &bin_kth; }

}  // namespace HWY_NAMESPACE
}  // namespace binocle::detail::post
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace binocle::detail::post {
HWY_EXPORT(bin_kth_ptr);
BinKth bin_kth() { return HWY_DYNAMIC_DISPATCH(bin_kth_ptr)(); }
}  // namespace binocle::detail::post
#endif
