/// @file phase.h
/// @brief Phase functions as the kernels read them, scaled by 4π so that
///        isotropic scattering is 1 (the thesis's model): a light's radiance
///        times the phase value is what one scattering event sends toward
///        the camera. The functions themselves (Henyey–Greenstein, dual
///        lobe, Jendersie & d'Eon's approximate Mie) and their averaging over
///        the sun's disc are render/phase_function.h; a kernel reads a table.
#pragma once
#include "cumulo/hostdev.h"
#include "cumulo/math.h"

namespace cumulo::render {

/// Which phase function (REFERENCES.md): isotropic (the thesis), Henyey–
/// Greenstein, a dual-lobe HG mix, or the approximate Mie phase of water
/// droplets. Inherit: a light that takes the render's.
enum class PhaseKind { Inherit, Isotropic, HG, Dual, Mie };

/// Entries of a phase table.
constexpr int kPhaseTableSize = 2048;

/// The phase seen by one light: a table of p·4π over
/// s = ((1 − cos θ)/2)^¼ = sin(θ/2)^½ in [0, 1] (entry i at s = i/(N−1)),
/// θ the scattering angle; nullptr: isotropic (1). The fourth root puts half
/// the entries within 29° of the forward direction and resolves a lobe a
/// few 10⁻⁵ sr wide (Mie's) with a dozen of them.
struct PhaseView {
    const float* table = nullptr;
};

/// The table's coordinate of cos θ.
CUMULO_HOSTDEV inline float phase_coord(float cos_theta)
{
    const float u = 0.5f * (1.f - cos_theta);
    return sqrt_f(sqrt_f(u > 0.f ? (u < 1.f ? u : 1.f) : 0.f));
}

/// p(θ)·4π for light travelling along wi scattered toward wo (cos θ =
/// wi·wo), linear between the table's entries.
CUMULO_HOSTDEV CUMULO_INLINE float eval_phase(const PhaseView& p, Vec3 wi, Vec3 wo)
{
    if (!p.table) return 1.f;
    const float x = phase_coord(dot(wi, wo)) * float(kPhaseTableSize - 1);
    int i = int(x);
    i = i < kPhaseTableSize - 2 ? i : kPhaseTableSize - 2;
    return lerp(p.table[i], p.table[i + 1], x - float(i));
}

} // namespace cumulo::render
