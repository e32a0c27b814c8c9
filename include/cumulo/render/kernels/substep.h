/// @file substep.h
/// @brief Steps that follow the optical depth: the rule by which a march
///        step (march.h) or a shadow-map sample (dsm_sweep.h) whose optical
///        depth is large is split into sub-steps, and the sub-stepped mean
///        density the shadow maps sum.
///
/// A step of length h stands for the density ρ at its sample. Where K·ρ·h
/// is small that is the midpoint rule, and T·(1 − ΔT) is exact for density
/// and light constant over the step; where it is large (a coarse, optically
/// thick grid: K·ρ·voxel ≈ 47 in a Bifrost fog export), the step's one
/// sample stands for density and light that change by orders of magnitude
/// across it, and the image comes out dark and noisy. The rule: a step whose
/// optical depth may exceed kMaxStepTau is split into
///     n = ⌈K·ρ̂·h / kMaxStepTau⌉   (at most kMaxSubsteps)
/// equal sub-steps, each sampled at its centre, where ρ̂ is the largest of
/// the step's own density and its two neighbours' along the line (density
/// is trilinear: between two samples one step apart it is below the larger
/// of them but for a crease, and a step that ends in a thick wall has the
/// wall's density as its neighbour). Steps below the bound are untouched,
/// so a grid whose steps are all thin renders exactly as before.
#pragma once
#include "cumulo/hostdev.h"
#include "cumulo/math.h"
#include "cumulo/render/kernels/bricks.h"

namespace cumulo::render {

/// The largest optical depth one step may have before it is split. At the
/// bench cloud's densest (K 8, ρ 1, step 1 voxel of 0.031) a step is 0.245:
/// it is not split, and its images are unchanged.
constexpr float kMaxStepTau = 0.25f;
/// The most sub-steps one step is split into (at 1024, a step of optical
/// depth 256 still gets sub-steps of 0.25).
constexpr int kMaxSubsteps = 1024;

/// How many sub-steps a step of optical depth @a tau (K·ρ̂·h) needs under
/// the bound @a max_tau: 1 when tau ≤ max_tau.
CUMULO_HOSTDEV CUMULO_INLINE int substeps(float tau, float max_tau = kMaxStepTau)
{
    if (!(tau > max_tau)) return 1;
    const float n = ceil_f(tau / max_tau);
    return n < float(kMaxSubsteps) ? int(n) : kMaxSubsteps;
}

/// Mean density over the step t ∈ [tc − ½, tc + ½] of the index line
/// a + dv·t (dv: one step) from @a n samples at the centres of n equal
/// sub-steps, in batches of lookups.
CUMULO_HOSTDEV inline float substep_mean(const BrickView& density, Vec3 a, Vec3 dv, float tc, int n)
{
    constexpr int kBatch = 64;
    float t[kBatch], rho[kBatch];
    float sum = 0.f;
    const float h = 1.f / float(n), t_first = tc - 0.5f + 0.5f * h;
    for (int i0 = 0; i0 < n; i0 += kBatch) {
        const int c = min_of(kBatch, n - i0);
        for (int i = 0; i < c; ++i) t[i] = t_first + float(i0 + i) * h;
        density.along(a, dv, t, rho, c);
        for (int i = 0; i < c; ++i) sum += rho[i];
    }
    return sum * h;
}

} // namespace cumulo::render
