/// @file hostdev.h
/// @brief CUMULO_HOSTDEV marks plain-struct kernels that also compile as
///        CUDA device code (pbrt-v4's PBRT_CPU_GPU idea); `make
///        check-kernels` compiles them to PTX.
#pragma once

// clang's CUDA mode without the CUDA toolkit's headers (-nocudainc, as
// `make check-kernels` runs it) defines __CUDA__ but not the keywords
// those headers would: spell them as the attributes they stand for. This
// header must then come first (check-kernels passes it with -include).
#if defined(__CUDA__) && !defined(__CUDACC__) && !defined(__host__)
#define __host__ __attribute__((host))
#define __device__ __attribute__((device))
#define __global__ __attribute__((global))
#define __forceinline__ __inline__ __attribute__((always_inline))
#endif

#if defined(__CUDA__) || defined(__CUDACC__)
#define CUMULO_HOSTDEV __host__ __device__
#else
#define CUMULO_HOSTDEV
#endif

/// For the few small functions of the marcher's inner loop that GCC would
/// otherwise call out of line (measured: the march ran ~1.4× slower).
#if defined(__CUDA__) || defined(__CUDACC__)
#define CUMULO_INLINE __forceinline__
#elif defined(__GNUC__)
#define CUMULO_INLINE inline __attribute__((always_inline))
#else
#define CUMULO_INLINE inline
#endif
