/// @file bricks.h
/// @brief Apron bricks: the renderer's read-only copy of a sparse grid for
///        trilinear lookups, as a plain struct (CPU now, CUDA later).
///
/// Every 8³ cell (one VDB leaf's footprint) that a trilinear lookup can see
/// density in gets a 9³ brick: its own 8³ voxels plus the one-voxel apron of
/// its +x, +y, +z neighbours (the "apron" of GVDB, Hoetzlein 2016). A lookup
/// whose floor lies in the cell then reads its eight corners from one brick,
/// with no tree walk and no branch on leaf boundaries, where a leaf-walking
/// sampler needs the tree for the one lookup in three that straddles a leaf
/// face. Cells whose whole stencil is one constant (a cloud's interior tiles)
/// share one brick per value; brick 0 is the background's, for every empty
/// cell and outside the map, so a lookup has no branch (and a loop of them
/// vectorises into gathers). The values are the grid's own, so lookups give
/// exactly OpenVDB's BoxSampler / NanoVDB's SampleFromVoxels<1> values.
#pragma once
#include "cumulo/hostdev.h"
#include "cumulo/math.h"
#include "cumulo/render/kernels/fastmath.h"

#include <cstdint>

namespace cumulo::render {

struct BrickView {
    static constexpr int kSide = 9;  ///< 8 voxels + apron
    static constexpr int kSize = kSide * kSide * kSide;
    int c0[3] = {0, 0, 0};  ///< first cell (index >> 3)
    int n[3] = {0, 0, 0};   ///< cells per axis
    const std::int32_t* index = nullptr;  ///< per cell: brick id, 0 when empty
    const float* data = nullptr;          ///< bricks, kSize floats each, x-major
    float background = 0.f;
    /// One bit per cell, in index's order (bit i of word i / 64): set when
    /// the cell has a brick. The marcher's DDA reads these, a 32nd of the
    /// index's bytes (it stays in L1 for a cloud's ~10⁵ cells).
    const std::uint64_t* bits = nullptr;

    /// Brick id of cell (cx, cy, cz), 0 (background) outside or empty.
    CUMULO_HOSTDEV CUMULO_INLINE std::int32_t cell(int cx, int cy, int cz) const
    {
        cx -= c0[0];
        cy -= c0[1];
        cz -= c0[2];
        // One unsigned compare per axis rejects both sides.
        const bool inside =
            (unsigned(cx) < unsigned(n[0])) & (unsigned(cy) < unsigned(n[1])) & (unsigned(cz) < unsigned(n[2]));
        return inside ? index[(std::int64_t(cz) * n[1] + cy) * n[0] + cx] : 0;
    }

    CUMULO_HOSTDEV CUMULO_INLINE bool occupied(int cx, int cy, int cz) const { return cell(cx, cy, cz) != 0; }

    /// Whether the cell at linear position li (of index) has a brick.
    CUMULO_HOSTDEV CUMULO_INLINE bool occupied_bit(std::int64_t li) const { return (bits[li >> 6] >> (li & 63)) & 1u; }

    /// Where a trilinear lookup at index point p reads: q, the value index
    /// of its first corner (one offset from data, not a pointer per lookup:
    /// GCC turns a loop of lookups into gathers only for base + index), and
    /// the weights.
    struct Corner {
        std::int64_t q;
        float u, v, w;
    };

    CUMULO_HOSTDEV CUMULO_INLINE Corner locate(Vec3 p) const
    {
        const int ix = floor_int(p.x), iy = floor_int(p.y), iz = floor_int(p.z);
        const std::int32_t id = cell(ix >> 3, iy >> 3, iz >> 3);
        return {std::int64_t(id) * kSize + ((ix & 7) * kSide + (iy & 7)) * kSide + (iz & 7), p.x - float(ix),
                p.y - float(iy), p.z - float(iz)};
    }

    /// The trilinear blend at c of values laid out as bricks, Stride values
    /// per voxel (1: a brick map's own data; more: several maps of one
    /// layout interleaved), slot g of them. Same operation order as the
    /// leaf-walking sampler the bricks replaced.
    template <int Stride>
    CUMULO_HOSTDEV static CUMULO_INLINE float blend(const float* D, const Corner& c, int g = 0)
    {
        constexpr int Y = kSide, X = kSide * kSide;
        auto at = [&](int off) { return D[(c.q + off) * Stride + g]; };
        const float c00 = lerp(at(0), at(1), c.w), c01 = lerp(at(Y), at(Y + 1), c.w);
        const float c10 = lerp(at(X), at(X + 1), c.w), c11 = lerp(at(X + Y), at(X + Y + 1), c.w);
        return lerp(lerp(c00, c01, c.v), lerp(c10, c11, c.v), c.u);
    }

    /// Trilinear value at index point p (voxel centres at integers).
    CUMULO_HOSTDEV CUMULO_INLINE float operator()(Vec3 p) const { return blend<1>(data, locate(p)); }

    /// out[k] = value at o + d·t[k], k < count: a batch of lookups along a
    /// ray, which the compiler vectorises (AVX2/AVX-512 gathers).
    CUMULO_HOSTDEV void along(Vec3 o, Vec3 d, const float* __restrict t, float* __restrict out, int count) const
    {
        const BrickView b = *this;
        for (int k = 0; k < count; ++k) {
            const float tk = t[k];
            out[k] = b(Vec3{o.x + d.x * tk, o.y + d.y * tk, o.z + d.z * tk});
        }
    }

    /// Whether any of the points o + d·t[k], k < count, lies in a cell with
    /// a brick: when none does, every lookup there is the background.
    CUMULO_HOSTDEV bool any_occupied_along(Vec3 o, Vec3 d, const float* __restrict t, int count) const
    {
        const BrickView b = *this;
        std::int32_t any = 0;
        for (int k = 0; k < count; ++k) {
            const float tk = t[k];
            any |=
                b.cell(floor_int(o.x + d.x * tk) >> 3, floor_int(o.y + d.y * tk) >> 3, floor_int(o.z + d.z * tk) >> 3);
        }
        return any != 0;
    }

    /// out[k] = value at (x[k], y[k], z[k]), k < count (vectorised).
    CUMULO_HOSTDEV void points(const float* __restrict x, const float* __restrict y, const float* __restrict z,
                               float* __restrict out, int count) const
    {
        const BrickView b = *this;
        for (int k = 0; k < count; ++k) out[k] = b(Vec3{x[k], y[k], z[k]});
    }
};

} // namespace cumulo::render
