/// @file shadow.h
/// @brief Optical depth toward a light from its deep shadow map, for a
///        batch of points (the T_l = exp(−K_dsm,l · DSM_l(X)) of thesis eq.
///        3.10): one light alone, or a pack of box lights sharing one map.
#pragma once
#include "cumulo/hostdev.h"
#include "cumulo/render/kernels/fastmath.h"
#include "cumulo/render/kernels/light_view.h"

namespace cumulo::render {

/// Optical depth toward light L at the points (x[j], y[j], z[j]), j < m,
/// from its DSM into tau[], and their frustum index coordinates into
/// (fx, fy, fz) for light_factor. Plain loops over the batch (vectorised).
/// Returns the number of DSM lookups. Points in front of a frustum's near
/// plane (fz ≤ 0) see no shadow.
CUMULO_HOSTDEV CUMULO_INLINE int shadow_depths(const LightView& L, const float* __restrict x, const float* __restrict y,
                                               const float* __restrict z, float* __restrict fx, float* __restrict fy,
                                               float* __restrict fz, float* __restrict tau, int m)
{
    if (L.shadow == light::ShadowGrid::None) {
        for (int j = 0; j < m; ++j) {
            tau[j] = 0.f;
            fx[j] = fy[j] = fz[j] = 0.f;
        }
        return 0;
    }
    if (L.shadow == light::ShadowGrid::Frustum) {
        const light::FrustumLookup F = L.frustum_lookup;
        for (int j = 0; j < m; ++j) {
            const Vec3 i = F.to_index(Vec3{x[j], y[j], z[j]});
            fx[j] = i.x;
            fy[j] = i.y;
            fz[j] = i.z;
        }
    } else {
        const Affine A = L.box;
        for (int j = 0; j < m; ++j) {
            const Vec3 i = A.point(Vec3{x[j], y[j], z[j]});
            fx[j] = i.x;
            fy[j] = i.y;
            fz[j] = i.z;
        }
    }
    L.dsm.points(fx, fy, fz, tau, m);
    if (L.shadow == light::ShadowGrid::Box) return m;
    int lookups = 0;
    for (int j = 0; j < m; ++j) {
        const bool front = fz[j] > 0.f;
        tau[j] = front ? tau[j] : 0.f;
        lookups += front;
    }
    return lookups;
}

/// Optical depths of every light of L's pack at the m points: tau[g][j]
/// for slot g; the box index coordinates into (fx, fy, fz). The same values
/// as shadow_depths on each light's own bricks, one index computation for
/// all of them.
template <int Batch>
CUMULO_HOSTDEV CUMULO_INLINE void packed_depths(const LightView& L, const float* __restrict x,
                                                const float* __restrict y, const float* __restrict z,
                                                float* __restrict fx, float* __restrict fy, float* __restrict fz,
                                                float (*__restrict tau)[Batch], int m)
{
    const Affine A = L.box;
    for (int j = 0; j < m; ++j) {
        const Vec3 p = A.point(Vec3{x[j], y[j], z[j]});
        fx[j] = p.x;
        fy[j] = p.y;
        fz[j] = p.z;
        const BrickView::Corner c = L.dsm.locate(p);
        for (int g = 0; g < kPack; ++g) tau[g][j] = BrickView::blend<kPack>(L.packed, c, g);
    }
}

/// For a pack whose lights need nothing but their shadow: the sums over
/// the m samples of exp(−K_g τ_g)·w for every slot g, in one pass (the
/// lookup, the exponential and the sum vectorised across the pack).
CUMULO_HOSTDEV CUMULO_INLINE void packed_sums(const LightView& L, const float* __restrict x, const float* __restrict y,
                                              const float* __restrict z, const float* __restrict wgt,
                                              float* __restrict sums, int m)
{
    const Affine A = L.box;
    float k[kPack], acc[kPack];
    for (int g = 0; g < kPack; ++g) {
        k[g] = -L.pack_k[g];
        acc[g] = 0.f;
    }
    for (int j = 0; j < m; ++j) {
        const BrickView::Corner c = L.dsm.locate(A.point(Vec3{x[j], y[j], z[j]}));
        const float wj = wgt[j];
        for (int g = 0; g < kPack; ++g) acc[g] += exp_fast(k[g] * BrickView::blend<kPack>(L.packed, c, g)) * wj;
    }
    for (int g = 0; g < kPack; ++g) sums[g] = acc[g];
}

} // namespace cumulo::render
