/// @file bricks.h
/// @brief Building the apron bricks (kernels/bricks.h) of a float grid.
#pragma once
#include "cumulo/render/kernels/bricks.h"

#include <openvdb/openvdb.h>

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace cumulo::render {

/// An allocator whose resize() leaves new floats uninitialised: the bricks
/// (often 100+ MiB) are filled in parallel right after, and value
/// initialisation would zero them first on one thread.
template <typename T>
struct UninitializedAllocator : std::allocator<T> {
    template <typename U>
    struct rebind { using other = UninitializedAllocator<U>; };
    UninitializedAllocator() = default;
    template <typename U>
    UninitializedAllocator(const UninitializedAllocator<U>&) noexcept {}
    template <typename U>
    void construct(U* p) noexcept { ::new (static_cast<void*>(p)) U; }
    template <typename U, typename... Args>
    void construct(U* p, Args&&... args) { ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...); }
};

/// Owns the arrays a BrickView points into.
struct BrickMap {
    BrickView view;
    std::vector<std::int32_t> index;
    std::vector<std::uint64_t> bits;  ///< see BrickView::bits
    std::vector<float, UninitializedAllocator<float>> data;  ///< every value written by make_bricks
    std::size_t cells = 0;   ///< occupied cells
    std::size_t bricks = 0;  ///< bricks stored (constant cells share one per value)
};

/// Bricks of @a grid in its index space, built with TBB. Cells are occupied
/// where a trilinear lookup can read a leaf or a tile that is not the
/// background. @a what names the grid in the memory-estimate error.
/// @throw InputError when the bricks would not fit in memory
std::shared_ptr<const BrickMap> make_bricks(const openvdb::FloatGrid& grid, const std::string& what);

} // namespace cumulo::render
