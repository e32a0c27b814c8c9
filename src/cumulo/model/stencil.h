/// @file stencil.h
/// @brief Per-voxel stencils of a level set's leaves, shared by the
///        modelling kernels (displace.cpp, level_set.cpp).
#pragma once
#include <openvdb/openvdb.h>

#include <cmath>

namespace cumulo::model {

/// The six face neighbours of voxel @a n (at @a ijk) of a leaf whose values
/// are @a data, in the order −x, +x, −y, +y, −z, +z: straight from the
/// leaf's buffer inside it (strides 64, 8, 1), through @a acc across its
/// faces.
template <typename Accessor>
inline void face_neighbours(const float* data, openvdb::Index n, const openvdb::Coord& ijk, Accessor& acc, float nb[6])
{
    const int x = int(n >> 6), y = int((n >> 3) & 7), z = int(n & 7);
    nb[0] = x > 0 ? data[n - 64] : acc.getValue(ijk.offsetBy(-1, 0, 0));
    nb[1] = x < 7 ? data[n + 64] : acc.getValue(ijk.offsetBy(1, 0, 0));
    nb[2] = y > 0 ? data[n - 8] : acc.getValue(ijk.offsetBy(0, -1, 0));
    nb[3] = y < 7 ? data[n + 8] : acc.getValue(ijk.offsetBy(0, 1, 0));
    nb[4] = z > 0 ? data[n - 1] : acc.getValue(ijk.offsetBy(0, 0, -1));
    nb[5] = z < 7 ? data[n + 1] : acc.getValue(ijk.offsetBy(0, 0, 1));
}

/// The closest surface point of a voxel at world position @a w with value
/// @a phi: w − φ·∇φ/|∇φ| (∇φ by central differences of its face
/// neighbours @a nb, world units; w itself where ∇φ vanishes).
inline openvdb::Vec3f closest_point(const openvdb::Vec3d& w, float phi, const float nb[6], float inv_vs)
{
    openvdb::Vec3f g = openvdb::Vec3f(nb[1] - nb[0], nb[3] - nb[2], nb[5] - nb[4]) * (0.5f * inv_vs);
    const float len = g.length();
    if (len > 1e-6f) g /= len;
    return {float(w.x()) - phi * g.x(), float(w.y()) - phi * g.y(), float(w.z()) - phi * g.z()};
}

} // namespace cumulo::model
