/// @file frustum_map.h
/// @brief The light frustum of a frustum DSM as plain structs for the
///        kernels: index → world (FrustumMap) and world → index
///        (FrustumLookup). No OpenVDB: light/frustum.h converts to and from
///        OpenVDB's NonlinearFrustumMap and fits a frustum to a cloud.
///
/// OpenVDB's map over the index box [0, nx−1] × [0, ny−1] × [0, nz−1]:
///   z' = k · D / (nz−1);  s = (γ z' + 1) / (nx−1)
///   x' = (i − (nx−1)/2) · s;  y' = (j − (ny−1)/2) · s
///   world = origin + W · (x' ax + y' ay + z' az)
/// with W the near-plane width, D the depth in near-plane widths, and
/// γ = (1/taper − 1)/D. γ = 0 (taper 1) is a box: a distant light's
/// orthographic frustum. Frustum rays (i, j fixed) are straight lines from
/// the light, so a DSM is filled by one accumulating sweep along k.
#pragma once
#include "cumulo/hostdev.h"
#include "cumulo/math.h"

namespace cumulo::light {

struct FrustumMap {
    Vec3 origin;           ///< centre of the near plane (world)
    Vec3 ax, ay, az;       ///< right, up, forward (light direction), unit
    float width = 1.f;     ///< W, world units
    float gamma = 0.f;     ///< γ
    float depth = 1.f;     ///< D, near-plane widths
    int nx = 2, ny = 2, nz = 2;

    /// Continuous index → world.
    CUMULO_HOSTDEV Vec3 to_world(float i, float j, float k) const
    {
        const float lx = float(nx - 1);
        const float z = k * depth / float(nz - 1);
        const float s = (gamma * z + 1.f) / lx;
        const float x = (i - 0.5f * lx) * s, y = (j - 0.5f * float(ny - 1)) * s;
        return origin + (ax * x + ay * y + az * z) * width;
    }
};

/// World → continuous index (i, j, k) of a FrustumMap, the inverse of
/// to_world, with its constants folded: one division per lookup (none for a
/// distant light's box frustum). The one world → frustum-index map: the
/// marcher and DeepShadowMap sampling both use it.
struct FrustumLookup {
    Vec3 origin, ex, ey, ez;  ///< ex, ey = ax, ay · (nx−1)/W;  ez = az / W
    float gamma = 0.f, kz = 1.f, cx = 0.f, cy = 0.f;

    FrustumLookup() = default;
    CUMULO_HOSTDEV explicit FrustumLookup(const FrustumMap& m)
        : origin(m.origin),
          ex(m.ax * (float(m.nx - 1) / m.width)),
          ey(m.ay * (float(m.nx - 1) / m.width)),
          ez(m.az * (1.f / m.width)),
          gamma(m.gamma),
          kz(float(m.nz - 1) / m.depth),
          cx(0.5f * float(m.nx - 1)),
          cy(0.5f * float(m.ny - 1))
    {}

    CUMULO_HOSTDEV CUMULO_INLINE Vec3 to_index(Vec3 X) const
    {
        const Vec3 d = X - origin;
        const float z = dot(d, ez);
        const float r = gamma == 0.f ? 1.f : 1.f / (gamma * z + 1.f);
        return {dot(d, ex) * r + cx, dot(d, ey) * r + cy, z * kz};
    }
};

} // namespace cumulo::light
