/// @file volume.h
/// @brief A density grid prepared for rendering: the OpenVDB grid, its
///        apron bricks (what the kernels sample) and its maps.
#pragma once
#include "cumulo/render/bricks.h"
#include "cumulo/render/kernels/march.h"

#include <openvdb/openvdb.h>

#include <cstdint>
#include <memory>
#include <vector>

namespace cumulo::render {

struct Volume {
    openvdb::FloatGrid::ConstPtr grid;
    Affine world_to_index;
    double lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};  ///< world bounds of the active voxels (+1 voxel)
    double voxel_size = 1.0;  ///< smallest axis, world units
    std::uint64_t hash = 0;   ///< content hash (DSM cache key)
    float max_value = 0.f;
    /// The density as apron bricks (what the kernels sample); shared so
    /// copies of a Volume stay valid. Empty cells skip space.
    std::shared_ptr<const BrickMap> bricks;

    const BrickView& view() const { return bricks->view; }
};

/// Checks and converts a density grid.
/// @throw InputError for a non-linear transform, no active voxels, a NaN or
///        negative value (names the grid)
Volume make_volume(openvdb::FloatGrid::ConstPtr density);

/// The density as the kernels read it: its bricks, world → index, and the
/// index box one voxel around the active voxels that rays are clipped to.
DensityView density_view(const Volume& volume);

/// world → index of a linear transform, as the kernels' Affine (OpenVDB
/// stores index → world for row vectors; this is its inverse, transposed).
Affine world_to_index(const openvdb::math::Transform& xform);

} // namespace cumulo::render
