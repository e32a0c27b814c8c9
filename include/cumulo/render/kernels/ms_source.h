/// @file ms_source.h
/// @brief The multiple-scattering source as the marcher reads it: a coarse
///        dense grid over the cloud holding, per cell and colour channel,
///        M = φ_{≥1} / (4π I), the fluence of a light's already-scattered
///        light per unit of the light's radiance (render/multiple_scattering.h
///        builds it by photon tracing, kernels/photon_walk.h).
///
/// A march step adds T (1 − ΔT) · I C_l C^S · M(X) to the light's pass,
/// beside its single scattering T (1 − ΔT) · I C_l C^S p(θ) e^{−K DSM}
/// (march.h). For an isotropic phase M is the source itself; otherwise the
/// frame reads the source as its camera sees it through the light's phase
/// (resolve_ms_view: the fluence by direction bin, each bin's light
/// scattered toward the camera), in the same layout.
#pragma once
#include "cumulo/hostdev.h"
#include "cumulo/math.h"
#include "cumulo/render/kernels/sampling.h"

#include <cstdint>

namespace cumulo::render {

struct MsView {
    /// n[0]·n[1]·n[2] cells × 3 channels, x fastest; nullptr: no source
    /// (the light is single-scattered).
    const float* data = nullptr;
    int n[3] = {0, 0, 0};
    /// world → grid coordinates, cell (i, j, k)'s centre at (i, j, k).
    Affine world_to_grid;

    /// M at world point X: trilinear between cell centres, clamped to the
    /// grid's edge cells (the grid holds a cell of empty space around the
    /// density, so what is clamped is empty space's fluence).
    CUMULO_HOSTDEV CUMULO_INLINE Vec3 operator()(Vec3 X) const
    {
        const Vec3 g = world_to_grid.point(X);
        float c[3] = {g.x, g.y, g.z};
        int i0[3], i1[3];
        float f[3];
        for (int a = 0; a < 3; ++a) {
            const float hi = float(n[a] - 1);
            const float v = c[a] < 0.f ? 0.f : (c[a] > hi ? hi : c[a]);
            const int i = int(v);
            i0[a] = i;
            i1[a] = i + 1 < n[a] ? i + 1 : i;
            f[a] = v - float(i);
        }
        const std::int64_t sx = 3, sy = 3 * std::int64_t(n[0]), sz = sy * n[1];
        const std::int64_t x0 = i0[0] * sx, x1 = i1[0] * sx, y0 = i0[1] * sy, y1 = i1[1] * sy, z0 = i0[2] * sz,
                           z1 = i1[2] * sz;
        float out[3];
        for (int ch = 0; ch < 3; ++ch) {
            auto at = [&](std::int64_t x, std::int64_t y, std::int64_t z) { return data[x + y + z + ch]; };
            const float c00 = lerp(at(x0, y0, z0), at(x1, y0, z0), f[0]);
            const float c10 = lerp(at(x0, y1, z0), at(x1, y1, z0), f[0]);
            const float c01 = lerp(at(x0, y0, z1), at(x1, y0, z1), f[0]);
            const float c11 = lerp(at(x0, y1, z1), at(x1, y1, z1), f[0]);
            out[ch] = lerp(lerp(c00, c10, f[1]), lerp(c01, c11, f[1]), f[2]);
        }
        return {out[0], out[1], out[2]};
    }
};

} // namespace cumulo::render
