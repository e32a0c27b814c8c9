/// @file grid_hash.h
/// @brief A content hash of a float grid: what the DSM cache keys and the
///        modelling tests' determinism checks are built on.
#pragma once
#include <openvdb/openvdb.h>

#include <cstdint>

namespace cumulo {

/// A 64-bit hash of a float grid's content: transform, background, class,
/// every voxel and tile (coordinates, active state, value bits), in the tree's
/// deterministic order. Same grid → same hash, whatever the thread count.
std::uint64_t content_hash(const openvdb::FloatGrid& grid);

} // namespace cumulo
