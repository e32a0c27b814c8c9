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

/// Where a light whose shadow map is coarser than the march step is looked
/// up (LightView::lookup_spacing): of a batch's m lit samples, in ray order
/// at ray distances t[j], the anchors are the first and the last, and each
/// sample whose successor lies farther than the spacing from the anchor
/// before it, so that consecutive anchors are at most the spacing apart or
/// neighbours (both sides of an empty gap are looked up). Every other
/// sample's optical depth is the linear interpolation in t between the
/// anchors around it, unless the light those two see, exp(−K τ), differs by
/// more than kAnchorLight (of the unshadowed light): there, at a lit
/// surface of an optically thick map or a sharp shadow edge, each sample is
/// looked up itself. Interpolated, a sample's light is then between its
/// anchors' where τ is monotone between them, within kAnchorLight of
/// either. A map's trilinear field is smooth within each of its voxels, so
/// half a voxel apart the interpolant is close (BENCHMARKS.md measures it
/// against every step's lookups and a converged reference).
constexpr float kAnchorLight = 1.f / 64.f;

template <int Batch>
struct LookupAnchors {
    float spacing = -1.f;  ///< what they were built for (< 0: not built)
    int n = 0;             ///< anchors
    int idx[Batch];        ///< anchor a is sample idx[a]
    int seg[Batch];        ///< sample j lies between anchors seg[j] and seg[j] + 1
    float frac[Batch];     ///< and this far from the first
    float x[Batch], y[Batch], z[Batch];  ///< the anchors' positions

    CUMULO_HOSTDEV void build(float sp, const float* __restrict t, const float* __restrict px,
                              const float* __restrict py, const float* __restrict pz, int m)
    {
        spacing = sp;
        n = 0;
        int a = 0;
        // A spacing of exactly k steps takes every k-th sample, whatever
        // the rounding of the samples' t.
        const float reach = sp * 1.0001f;
        for (int j = 0; j < m; ++j) {
            if (j == 0 || j == m - 1 || t[j + 1] - t[a] > reach) {
                idx[n] = j;
                x[n] = px[j];
                y[n] = py[j];
                z[n] = pz[j];
                ++n;
                a = j;
            }
        }
        int k = 0;
        for (int j = 0; j < m; ++j) {
            if (k + 1 < n && j >= idx[k + 1]) ++k;
            seg[j] = k;
            const int j1 = k + 1 < n ? idx[k + 1] : idx[k];
            const float span = t[j1] - t[idx[k]];
            frac[j] = j == idx[k] || !(span > 0.f) ? 0.f : (t[j] - t[idx[k]]) / span;
        }
    }

    /// Whether sample j is an anchor (its value its own).
    CUMULO_HOSTDEV bool is_anchor(int j) const { return idx[seg[j]] == j; }

    /// out[j] = the anchors' values va (n + 1 entries: va[n] is set to
    /// va[n − 1] here) interpolated at every sample j < m.
    CUMULO_HOSTDEV void interpolate(float* __restrict va, float* __restrict out, int m) const
    {
        va[n] = va[n - 1];
        for (int j = 0; j < m; ++j) {
            const float a = va[seg[j]], b = va[seg[j] + 1];
            out[j] = a + frac[j] * (b - a);
        }
    }
};

/// shadow_depths at the anchors, interpolated to every sample, and looked
/// up at the samples between anchors whose light differs by more than
/// kAnchorLight (the points x, y, z): the optical depths into tau[] and the
/// index coordinates into (fx, fy, fz). Returns the lookups made.
template <int Batch>
CUMULO_HOSTDEV CUMULO_INLINE int anchored_depths(const LightView& L, const LookupAnchors<Batch>& A,
                                                 const float* __restrict x, const float* __restrict y,
                                                 const float* __restrict z, float* __restrict fx, float* __restrict fy,
                                                 float* __restrict fz, float* __restrict tau, int m)
{
    float ax[Batch + 1], ay[Batch + 1], az[Batch + 1], at[Batch + 1];
    int lookups = shadow_depths(L, A.x, A.y, A.z, ax, ay, az, at, A.n);
    A.interpolate(at, tau, m);
    A.interpolate(ax, fx, m);
    A.interpolate(ay, fy, m);
    A.interpolate(az, fz, m);
    float la[Batch + 1];
    const float k = -L.dsm_k;
    for (int a = 0; a <= A.n; ++a) la[a] = exp_fast(k * at[a]);
    int r = 0, ri[Batch];
    float rx[Batch], ry[Batch], rz[Batch];
    for (int j = 0; j < m; ++j) {
        const int s = A.seg[j];
        if (!A.is_anchor(j) && abs_f(la[s] - la[s + 1]) > kAnchorLight) {
            ri[r] = j;
            rx[r] = x[j];
            ry[r] = y[j];
            rz[r] = z[j];
            ++r;
        }
    }
    if (r > 0) {
        float qx[Batch], qy[Batch], qz[Batch], qt[Batch];
        lookups += shadow_depths(L, rx, ry, rz, qx, qy, qz, qt, r);
        for (int i = 0; i < r; ++i) {
            const int j = ri[i];
            tau[j] = qt[i];
            fx[j] = qx[i];
            fy[j] = qy[i];
            fz[j] = qz[i];
        }
    }
    return lookups;
}

/// packed_sums with the pack's optical depths looked up at the anchors and
/// interpolated to each sample between (the exponential and the sum per
/// sample), or looked up at the sample where any slot's light differs
/// between its anchors by more than kAnchorLight. Returns the lookups made.
template <int Batch>
CUMULO_HOSTDEV CUMULO_INLINE int anchored_packed_sums(const LightView& L, const LookupAnchors<Batch>& A,
                                                      const float* __restrict x, const float* __restrict y,
                                                      const float* __restrict z, const float* __restrict wgt,
                                                      float* __restrict sums, int m)
{
    const Affine Af = L.box;
    float tau[Batch + 1][kPack], light[Batch + 1][kPack];
    float k[kPack], acc[kPack];
    for (int g = 0; g < kPack; ++g) {
        k[g] = -L.pack_k[g];
        acc[g] = 0.f;
    }
    for (int a = 0; a < A.n; ++a) {
        const BrickView::Corner c = L.dsm.locate(Af.point(Vec3{A.x[a], A.y[a], A.z[a]}));
        for (int g = 0; g < kPack; ++g) {
            tau[a][g] = BrickView::blend<kPack>(L.packed, c, g);
            light[a][g] = exp_fast(k[g] * tau[a][g]);
        }
    }
    for (int g = 0; g < kPack; ++g) {
        tau[A.n][g] = tau[A.n - 1][g];
        light[A.n][g] = light[A.n - 1][g];
    }
    int lookups = A.n;
    for (int j = 0; j < m; ++j) {
        const int s = A.seg[j];
        const float wj = wgt[j];
        if (A.is_anchor(j)) {
            for (int g = 0; g < kPack; ++g) acc[g] += light[s][g] * wj;
            continue;
        }
        float change = 0.f;
        for (int g = 0; g < kPack; ++g) change = max_of(change, abs_f(light[s][g] - light[s + 1][g]));
        if (change > kAnchorLight) {
            const BrickView::Corner c = L.dsm.locate(Af.point(Vec3{x[j], y[j], z[j]}));
            for (int g = 0; g < kPack; ++g) acc[g] += exp_fast(k[g] * BrickView::blend<kPack>(L.packed, c, g)) * wj;
            ++lookups;
            continue;
        }
        const float* t0 = tau[s];
        const float* t1 = t0 + kPack;
        const float f = A.frac[j];
        for (int g = 0; g < kPack; ++g) acc[g] += exp_fast(k[g] * (t0[g] + f * (t1[g] - t0[g]))) * wj;
    }
    for (int g = 0; g < kPack; ++g) sums[g] = acc[g];
    return lookups;
}

} // namespace cumulo::render
