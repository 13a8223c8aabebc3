// Which SIMD code the vector kernels run: they are written once over Google Highway, compiled for
// several instruction sets (x86: SSE4, AVX2, AVX3 = AVX-512, AVX3_DL = AVX-512 with VPOPCNTDQ/VBMI2;
// arm64: NEON; SCALAR everywhere) and the best one the CPU supports is chosen at run time.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace binocle {

// The instruction set census-sgm's kernels use on this CPU: a Highway target name ("AVX3_DL",
// "AVX3", "AVX2", "SSE4", "NEON", "SCALAR"), or "avx2" / "avx512" when the environment variable
// BINOCLE_SIMD selects the hand-written x86 kernels. Logged once at debug level when first used.
std::string simd_target_name();

// The Highway targets compiled into the library that this CPU supports, best first (for tests,
// with hwy::SetSupportedTargetsForTest).
std::vector<int64_t> simd_targets();

}  // namespace binocle
