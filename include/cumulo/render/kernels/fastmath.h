/// @file fastmath.h
/// @brief An inline exp for the marcher's hot loop (Cephes' expf: Moshier
///        1992): two per step per light, so a library call's cost shows;
///        and log and pow for the kernels, which have no libm on a GPU.
#pragma once
#include "cumulo/hostdev.h"

#include <cstdint>

namespace cumulo::render {

/// floor(x) as an int for |x| < 2^31: GCC calls floorf unless trapping math
/// is off, and every lookup needs three of these.
CUMULO_HOSTDEV CUMULO_INLINE int floor_int(float x)
{
    const int i = int(x);  // truncates toward zero
    return i - (x < float(i));
}

/// e^x (Cephes' expf): x = n ln 2 + r with |r| ≤ ln 2 / 2 (ln 2 split in
/// two for an exact n ln 2), e^r by Cephes' degree-6 polynomial, 2^n put in
/// the exponent bits. Relative error < 2.5e−7 against std::exp on
/// [−87, 88] (tests/cpp/test_render_kernels.cpp); below that it returns 0
/// (e^−87 ≈ 1.6e−38: a transmittance of zero for every purpose here), and
/// NaN gives 0. The range is clamped on the integer exponent, not with a
/// float compare, so GCC vectorises a loop of these.
CUMULO_HOSTDEV CUMULO_INLINE float exp_fast(float x)
{
    const int n = floor_int(x * 1.44269504088896341f + 0.5f);
    const float fn = float(n);
    float r = x - fn * 0.693359375f;
    r = r + fn * 2.12194440e-4f;
    float p = 1.9875691500e-4f;
    p = p * r + 1.3981999507e-3f;
    p = p * r + 8.3334519073e-3f;
    p = p * r + 4.1665795894e-2f;
    p = p * r + 1.6666665459e-1f;
    p = p * r + 5.0000001201e-1f;
    const float er = p * r * r + r + 1.f;
    int e = n + 127;
    e = e < 0 ? 0 : (e > 254 ? 254 : e);
    const std::int32_t bits = e << 23;
    float scale;
    __builtin_memcpy(&scale, &bits, 4);
    return er * scale;
}

/// ln x for x > 0 finite (Cephes' logf: Moshier 1992): x = m·2^e with
/// m in [√½, √2), ln m by Cephes' degree-9 polynomial in m − 1, e·ln 2 in
/// two parts. Relative error < 3e−7 against std::log on normal floats
/// (tests/cpp/test_render_kernels.cpp). x ≤ 0 gives a large negative value,
/// not −inf or NaN: callers test for it first.
CUMULO_HOSTDEV CUMULO_INLINE float log_fast(float x)
{
    std::int32_t bits;
    __builtin_memcpy(&bits, &x, 4);
    int e = ((bits >> 23) & 0xff) - 126;  // x = m · 2^e, m in [0.5, 1)
    bits = (bits & 0x807fffff) | 0x3f000000;
    float m;
    __builtin_memcpy(&m, &bits, 4);
    if (m < 0.707106781186547524f) {
        e -= 1;
        m = m + m - 1.f;
    } else {
        m = m - 1.f;
    }
    const float z = m * m;
    float y = 7.0376836292e-2f;
    y = y * m - 1.1514610310e-1f;
    y = y * m + 1.1676998740e-1f;
    y = y * m - 1.2420140846e-1f;
    y = y * m + 1.4249322787e-1f;
    y = y * m - 1.6668057665e-1f;
    y = y * m + 2.0000714765e-1f;
    y = y * m - 2.4999993993e-1f;
    y = y * m + 3.3333331174e-1f;
    y = y * m * z;
    const float fe = float(e);
    y += -2.12194440e-4f * fe;
    y += -0.5f * z;
    return m + y + 0.693359375f * fe;
}

/// ln x and x^y in kernels: libm's on the host (what std::log and std::pow
/// are, so CPU images stay as they were), log_fast and exp_fast on the
/// device, where there is no libm (no libdevice either: see
/// check-kernels). Used off the hot path (splitting a dense deep sample).
CUMULO_HOSTDEV inline float log_f(float x)
{
#if defined(__CUDA_ARCH__)
    return log_fast(x);
#else
    return __builtin_logf(x);
#endif
}

CUMULO_HOSTDEV inline float pow_f(float x, float y)
{
#if defined(__CUDA_ARCH__)
    return x > 0.f ? exp_fast(y * log_fast(x)) : 0.f;
#else
    return __builtin_powf(x, y);
#endif
}

} // namespace cumulo::render
