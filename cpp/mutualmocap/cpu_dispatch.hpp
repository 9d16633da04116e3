// Per-CPU versions of hot loops, shared by the core's kernels.
#pragma once

// The hot loops are written to vectorise; GCC also clones them for AVX-512 and AVX2 and picks
// the best the CPU has when the library loads (results are identical: no FMA contraction).
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#define MUTUALMOCAP_CLONES __attribute__((target_clones("arch=x86-64-v4", "avx2", "default")))
#else
#define MUTUALMOCAP_CLONES
#endif
#if defined(__GNUC__) || defined(__clang__)
#define MUTUALMOCAP_ALWAYS_INLINE inline __attribute__((always_inline))
#else
#define MUTUALMOCAP_ALWAYS_INLINE inline
#endif
