/// @file hostdev.h
/// @brief CUMULO_HOSTDEV marks plain-struct kernels that must also compile as
///        CUDA device code later (pbrt-v4's PBRT_CPU_GPU idea).
#pragma once
#if defined(__CUDACC__)
#define CUMULO_HOSTDEV __host__ __device__
#else
#define CUMULO_HOSTDEV
#endif

/// For the few small functions of the marcher's inner loop that GCC would
/// otherwise call out of line (measured: the march ran ~1.4× slower).
#if defined(__CUDACC__)
#define CUMULO_INLINE __forceinline__
#elif defined(__GNUC__)
#define CUMULO_INLINE inline __attribute__((always_inline))
#else
#define CUMULO_INLINE inline
#endif
