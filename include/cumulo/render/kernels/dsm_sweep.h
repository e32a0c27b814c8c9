/// @file dsm_sweep.h
/// @brief The deep shadow maps' kernels (thesis §4.2): the optical depth
///        τ = ∫ρ ds toward a light, accumulated along one frustum column
///        (sweep_column) or marched from one box-grid voxel
///        (optical_depth_toward). light/dsm.cpp drives them over a grid with
///        TBB and stores the result in OpenVDB grids.
///
/// Both take the midpoint rule at about the DSM step; given the light's
/// dsm_k, a sample whose optical depth dsm_k·ρ̂·h exceeds max_tau (ρ̂ the
/// largest of its density and its neighbours') is split into sub-samples
/// (render/kernels/substep.h), until the light that reaches it,
/// exp(−dsm_k·τ), is below 1e-7 (kStopTau): past that no value the map
/// holds can be seen.
#pragma once
#include "cumulo/hostdev.h"
#include "cumulo/math.h"
#include "cumulo/render/kernels/bricks.h"
#include "cumulo/render/kernels/frustum_map.h"
#include "cumulo/render/kernels/sampling.h"
#include "cumulo/render/kernels/substep.h"

namespace cumulo::light {

using render::Affine;
using render::BrickView;

/// The optical depth dsm_k·τ past which a shadow map's samples are no
/// longer split: the light left, exp(−16.12) = 1e-7, is about the smallest
/// value a half-float EXR holds (the box maps' cap, light/dsm.cpp).
constexpr float kStopTau = 16.12f;

/// Σ ρ over samples at index points a + dv·t, t = (q + 0.5)·h for q in
/// [q0, q1), stopping once the sum passes @a limit: batches of lookups
/// along the line (vectorised; empty cells read the background brick, 0,
/// and batches entirely in them are skipped). With @a k_sample > 0 (the
/// optical depth of one sample per unit density, dsm_k × its length), a
/// sample of optical depth above @a max_tau counts the mean of its
/// sub-samples instead (substep.h), while k_sample·Σρ is below kStopTau.
CUMULO_HOSTDEV inline float sum_along(const BrickView& density, Vec3 a, Vec3 dv, float h, long q0, long q1,
                                      float limit = __builtin_huge_valf(), float k_sample = 0.f,
                                      float max_tau = render::kMaxStepTau)
{
    constexpr int kBatch = 64;
    // A march that may stop early starts with batches of 32 samples (a box
    // DSM's cap is often passed within a few dozen) and doubles them up to
    // 64; one that may not takes 64 at a time.
    long batch = limit < __builtin_huge_valf() ? 32 : kBatch;
    float t[kBatch], rho[kBatch];
    float sum = 0.f;
    float prev = 0.f;  // the density of sample q − 1 (0 where it was not looked up: an empty batch)
    for (long q = q0; q < q1 && sum < limit; q += batch, batch = min_of<long>(2 * batch, kBatch)) {
        const int n = int(min_of<long>(batch, q1 - q));
        for (int k = 0; k < n; ++k) t[k] = (float(q + k) + 0.5f) * h;
        if (!density.any_occupied_along(a, dv, t, n)) {
            prev = 0.f;
            continue;  // would add 0
        }
        density.along(a, dv, t, rho, n);
        if (k_sample > 0.f && k_sample * sum < kStopTau) {
            // Split the samples that may be optically thick; their
            // neighbours are the unsplit densities.
            float rmax = prev;
            for (int k = 0; k < n; ++k) rmax = max_of(rmax, rho[k]);
            const float next = q + n < q1 ? density(a + dv * ((float(q + n) + 0.5f) * h)) : 0.f;
            if (k_sample * max_of(rmax, next) > max_tau) {
                float left = prev;
                for (int k = 0; k < n; ++k) {
                    const float self = rho[k], right = k + 1 < n ? rho[k + 1] : next;
                    const int parts = render::substeps(k_sample * max_of(self, max_of(left, right)), max_tau);
                    if (parts > 1) rho[k] = render::substep_mean(density, a, dv * h, float(q + k) + 0.5f, parts);
                    left = self;
                }
                prev = left;
            } else {
                prev = rho[n - 1];
            }
        } else {
            prev = rho[n - 1];
        }
        for (int k = 0; k < n; ++k) sum += rho[k];
    }
    return sum;
}

/// Narrows [qa, qb) to the samples q of the line a + dv·(q + 0.5)/m that
/// can fall in the brick map's cells (an index box; a lookup outside it is
/// the background), with a margin of two samples on each side for rounding.
CUMULO_HOSTDEV inline void clip_to_cells(const BrickView& b, Vec3 a, Vec3 dv, float m, long& qa, long& qb)
{
    const double o[3] = {a.x, a.y, a.z}, d[3] = {dv.x, dv.y, dv.z};
    double lo[3], hi[3];
    for (int ax = 0; ax < 3; ++ax) {
        lo[ax] = double(b.c0[ax]) * 8.0;
        hi[ax] = double(b.c0[ax] + b.n[ax]) * 8.0;
    }
    double tin = -1e300, tout = 1e300;
    if (!clip_box(o, d, lo, hi, tin, tout) && !(tout == tin)) {
        qb = qa;
        return;
    }
    // t = (q + 0.5)/m  <=>  q = t·m − 0.5
    const double q0 = __builtin_floor(tin * m - 0.5) - 2.0, q1 = __builtin_ceil(tout * m - 0.5) + 3.0;
    if (q0 > double(qa)) qa = min_of(qb, long(q0));
    if (q1 < double(qb)) qb = max_of(qa, long(q1));
}

/// ∫ρ ds from world point X along the unit direction u for t in [0, tmax]
/// (toward the light: u, and tmax the distance to a local light, 1e30 for
/// a distant one), clipped to the cloud's world box [lo, hi]: the midpoint
/// rule at about @a step (world units), the segment split into equal steps,
/// and with the light's @a dsm_k > 0 a step of optical depth above
/// @a max_tau split further (sum_along). The march may stop once the depth
/// passes @a cap (the result is then ≥ cap).
CUMULO_HOSTDEV inline float optical_depth_toward(const BrickView& density, const Affine& world_to_index,
                                                 const double lo[3], const double hi[3], Vec3 X, Vec3 u, float tmax,
                                                 float step, float cap = __builtin_huge_valf(), float dsm_k = 0.f,
                                                 float max_tau = render::kMaxStepTau)
{
    const double o[3] = {X.x, X.y, X.z}, d[3] = {u.x, u.y, u.z};
    double c0 = 0.0, c1 = double(tmax);
    if (!clip_box(o, d, lo, hi, c0, c1)) return 0.f;
    const float t0 = float(c0), t1 = float(c1);
    const int n = max_of(1, int(ceil_f((t1 - t0) / step)));
    const float ds = (t1 - t0) / float(n);
    // Index-space line through the clipped segment, parameter in steps.
    const Vec3 a = world_to_index.point(X + u * t0), dv = world_to_index.vector(u * ds);
    return sum_along(density, a, dv, 1.f, 0, n, cap / ds, dsm_k * ds, max_tau) * ds;
}

/// Where a frustum column's optical depth changes: the first and last k
/// whose segment [k−1, k] sees density (first − 1 and last bound the
/// voxels a trilinear lookup near density can reach); first = nz and
/// last = −1 when none does.
struct ColumnSpan {
    int first, last;
};

/// The optical depth τ(k) at every voxel k < F.nz of frustum column (i, j),
/// from the light's near plane: col[k] = ∫ρ ds from the near plane to voxel
/// k, the midpoint rule over each segment [k−1, k] at about @a step (world
/// units); with the light's @a dsm_k > 0, the samples of a segment whose
/// optical depth dsm_k·ρ̂·(its sample spacing) exceeds @a max_tau (ρ̂ the
/// largest mean density of the segment and its two neighbours) are split
/// into sub-samples (substep.h), until dsm_k·τ passes kStopTau. @a seg is
/// scratch of F.nz floats.
CUMULO_HOSTDEV inline ColumnSpan sweep_column(const FrustumMap& F, const BrickView& density,
                                              const Affine& world_to_index, float step, int i, int j,
                                              float* __restrict col, float* __restrict seg, float dsm_k = 0.f,
                                              float max_tau = render::kMaxStepTau)
{
    const int nz = F.nz;
    ColumnSpan span{nz, -1};
    // A frustum ray is a straight line and the map is affine in k along it:
    // X(k) = X(0) + k·V. Every segment [k−1, k] has the same length and the
    // same m midpoint samples.
    const Vec3 X0 = F.to_world(float(i), float(j), 0.f);
    const Vec3 V = F.to_world(float(i), float(j), float(nz - 1)) - X0;
    const Vec3 Vk = V * (1.f / float(nz - 1));
    const float len = length(Vk);
    const int m = max_of(1, int(ceil_f(len / step)));
    const Vec3 a = world_to_index.point(X0), dv = world_to_index.vector(Vk);
    // Index-space samples along the column: a + dv·(q + 0.5)/m.
    const long nq = long(nz - 1) * m;
    // Only samples that can see density are taken: those inside the brick
    // map's cells (outside, a lookup is the background 0; a sample's margin
    // on each side), and of those, batches with a brick in them. Skipped
    // samples would add exactly 0, so the map is the same.
    long qa = 0, qb = nq;
    clip_to_cells(density, a, dv, float(m), qa, qb);
    // Sample q adds to segment q/m + 1: only [ka, kb) can be non-zero.
    const int ka = qb > qa ? int(qa / m) + 1 : 1, kb = qb > qa ? int((qb - 1) / m) + 2 : 1;
    for (int k = ka; k < kb; ++k) seg[k] = 0.f;
    constexpr int kBatch = 64;
    float t[kBatch], rho[kBatch];
    for (long q = qa; q < qb; q += kBatch) {
        const int n = int(min_of<long>(kBatch, qb - q));
        for (int k = 0; k < n; ++k) t[k] = (float(q + k) + 0.5f) / float(m);
        if (!density.any_occupied_along(a, dv, t, n)) continue;
        density.along(a, dv, t, rho, n);
        // seg[(q + k)/m + 1] += rho[k], without a division per sample.
        long kk = q / m + 1;
        int rem = int(q % m);
        for (int k = 0; k < n; ++k) {
            seg[kk] += rho[k];
            if (++rem == m) {
                rem = 0;
                ++kk;
            }
        }
    }
    // τ(k) = Σ_{k' ≤ k} seg·w: 0 before ka, constant from kb (the running
    // sum is a serial chain: keep it short).
    float acc_tau = 0.f;
    const float w = len / float(m);
    // One sample's optical depth per unit density.
    const float k_sample = dsm_k * w;
    for (int k = 0; k < ka; ++k) col[k] = 0.f;
    float left = 0.f;  // segment k − 1's mean density, before it was split
    for (int k = ka; k < kb; ++k) {
        const float self = seg[k];
        if (k_sample > 0.f && dsm_k * acc_tau < kStopTau) {
            const float right = k + 1 < kb ? seg[k + 1] : 0.f;
            const int parts =
                render::substeps(k_sample * max_of(self, max_of(left, right)) * (1.f / float(m)), max_tau);
            // The segment [k − 1, k] as m·parts sub-samples (its sum is m
            // times their mean).
            if (parts > 1)
                seg[k] = float(m) *
                    render::substep_mean(density, a + dv * float(k - 1), dv, 0.5f,
                                         min_of(m * parts, render::kMaxSubsteps));
        }
        left = self;
        if (seg[k] > 0.f) {
            span.first = min_of(span.first, k - 1);
            span.last = k;
        }
        acc_tau += seg[k] * w;
        col[k] = acc_tau;
    }
    for (int k = kb; k < nz; ++k) col[k] = acc_tau;
    return span;
}

} // namespace cumulo::light
