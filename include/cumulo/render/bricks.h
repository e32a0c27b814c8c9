/// @file bricks.h
/// @brief Building the apron bricks (kernels/bricks.h) of a float grid.
#pragma once
#include "cumulo/render/kernels/bricks.h"
#include "cumulo/uninitialized.h"

#include <openvdb/openvdb.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace cumulo::render {

/// Owns the arrays a BrickView points into.
struct BrickMap {
    BrickView view;
    std::vector<std::int32_t> index;
    std::vector<std::uint64_t> bits;  ///< see BrickView::bits
    /// Not zero-filled first: make_bricks writes every value, in parallel.
    std::vector<float, UninitializedAllocator<float>> data;
    std::size_t cells = 0;   ///< occupied cells
    std::size_t bricks = 0;  ///< bricks stored (constant cells share one per value; dropped ones stay stored)
};

/// Bricks of @a grid in its index space, built with TBB. Cells are occupied
/// where a trilinear lookup can read a leaf or a tile that is not the
/// background. @a what names the grid in the memory-estimate error. With
/// @a drop_background, cells whose whole stencil holds the background value
/// (leaves of it) are empty too: lookups are the same, and the marcher skips
/// them. Not for maps that must share one layout (packed box DSMs).
/// @throw InputError when the bricks would not fit in memory
std::shared_ptr<const BrickMap> make_bricks(const openvdb::FloatGrid& grid, const std::string& what,
                                            bool drop_background = false);

} // namespace cumulo::render
