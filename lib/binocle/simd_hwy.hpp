// Internal: the Highway targets Binocle's portable kernels are compiled for. Included by each
// foreach_target translation unit before any Highway header.
//   x86: SCALAR (no SIMD; EMU128 is off on GCC < 12.3), SSE4, AVX2, AVX3 (AVX-512 F/BW/DQ/VL), AVX3_DL (+ VPOPCNTDQ, VBMI2, ...)
//   arm64: NEON (SVE targets are left out: not built or tested yet)
#pragma once

#ifndef HWY_WANT_AVX3_DL
#define HWY_WANT_AVX3_DL
#endif
#ifndef HWY_DISABLED_TARGETS
#define HWY_DISABLED_TARGETS (HWY_SSSE3 | HWY_SVE | HWY_SVE2 | HWY_SVE_256 | HWY_SVE2_128)
#endif
