/// @file sampling.h
/// @brief Affine maps as plain structs, shared by the DSM builder and the
///        ray marcher (CPU now, CUDA later); lookups are in bricks.h.
#pragma once
#include "cumulo/hostdev.h"
#include "cumulo/math.h"

namespace cumulo::render {

/// world → index of a linear (affine) grid: i = M x + b, as three rows.
struct Affine {
    float m[3][4] = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}};
    CUMULO_HOSTDEV Vec3 point(Vec3 p) const
    {
        return {m[0][0] * p.x + m[0][1] * p.y + m[0][2] * p.z + m[0][3],
                m[1][0] * p.x + m[1][1] * p.y + m[1][2] * p.z + m[1][3],
                m[2][0] * p.x + m[2][1] * p.y + m[2][2] * p.z + m[2][3]};
    }
    CUMULO_HOSTDEV Vec3 vector(Vec3 v) const
    {
        return {m[0][0] * v.x + m[0][1] * v.y + m[0][2] * v.z, m[1][0] * v.x + m[1][1] * v.y + m[1][2] * v.z,
                m[2][0] * v.x + m[2][1] * v.y + m[2][2] * v.z};
    }
};

} // namespace cumulo::render
