/// @file phase.h
/// @brief Phase functions, scaled by 4π so that isotropic scattering is 1
///        (the thesis's model): a light's radiance times the phase value is
///        what one scattering event sends toward the camera.
#pragma once
#include "cumulo/hostdev.h"
#include "cumulo/math.h"

namespace cumulo::render {

/// Henyey–Greenstein × 4π for light travelling along wi scattered toward wo.
CUMULO_HOSTDEV CUMULO_INLINE float phase(float g, Vec3 wi, Vec3 wo)
{
    if (g == 0.f) return 1.f;
    const float c = dot(wi, wo);
    const float d = 1.f + g * g - 2.f * g * c;
    return (1.f - g * g) / (d * sqrt_f(d));
}

} // namespace cumulo::render
