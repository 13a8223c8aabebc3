// Which SIMD code the vector kernels run: they are written once over Google Highway, compiled for
// several instruction sets (x86: SSE4, AVX2, AVX3 = AVX-512, AVX3_DL = AVX-512 with VPOPCNTDQ/VBMI2;
// arm64: NEON; SCALAR everywhere) and the best one the CPU supports is chosen at run time.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace binocle {

// The instruction set the portable kernels dispatch to on this CPU, a Highway target name: "AVX3_DL",
// "AVX3", "AVX2", "SSE4", "NEON", "SCALAR" (hwy::SetSupportedTargetsForTest applies). The census
// matcher logs the kernels it uses once, at debug level; tools record this in their provenance.
// (The environment variable BINOCLE_SIMD=avx2 / avx512 selects the hand-written x86 kernels kept
// for comparison instead; this name does not change then.)
std::string simd_target_name();

// The Highway targets compiled into the library that this CPU supports, best first (for tests,
// with hwy::SetSupportedTargetsForTest).
std::vector<int64_t> simd_targets();

}  // namespace binocle
