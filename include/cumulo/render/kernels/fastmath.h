/// @file fastmath.h
/// @brief An inline exp for the marcher's hot loop (Cephes' expf: Moshier
///        1992): two per step per light, so a library call's cost shows.
#pragma once
#include "cumulo/hostdev.h"

#include <cstdint>
#include <cstring>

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
    std::memcpy(&scale, &bits, 4);
    return er * scale;
}

} // namespace cumulo::render
