// simd.hpp: the Highway target the kernels dispatch to, found the way they find it (this file is
// compiled with the kernels' target set and flags, see CMakeLists.txt).
#include "binocle/simd_hwy.hpp"  // the target set, before Highway
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "binocle/simd_hwy.cpp"
#include <hwy/foreach_target.h>  // before highway.h
#include <hwy/highway.h>

#include "binocle/simd.hpp"

HWY_BEFORE_NAMESPACE();
namespace binocle::detail::simd {
namespace HWY_NAMESPACE {
int64_t dispatched_target() { return HWY_TARGET; }
}  // namespace HWY_NAMESPACE
}  // namespace binocle::detail::simd
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace binocle {
namespace detail::simd {
HWY_EXPORT(dispatched_target);
int64_t dispatched() { return HWY_DYNAMIC_DISPATCH(dispatched_target)(); }  // unqualified, as Highway needs
}  // namespace detail::simd

std::string simd_target_name() { return hwy::TargetName(detail::simd::dispatched()); }
std::vector<int64_t> simd_targets() { return hwy::SupportedAndGeneratedTargets(); }
}  // namespace binocle
#endif
