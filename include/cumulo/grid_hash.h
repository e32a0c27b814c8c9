/// @file grid_hash.h
/// @brief A content hash of a float grid: what the DSM cache keys and the
///        modelling tests' determinism checks are built on.
#pragma once
#include <openvdb/openvdb.h>

#include <cstddef>
#include <cstdint>
#include <string>

namespace cumulo {

/// FNV-1a over bytes: the cache keys' hash (DSMs, multiple-scattering
/// sources) of the values that make an entry.
struct Fnv1a {
    std::uint64_t h = 1469598103934665603ull;
    void bytes(const void* p, std::size_t n)
    {
        const auto* c = static_cast<const unsigned char*>(p);
        for (std::size_t i = 0; i < n; ++i) {
            h ^= c[i];
            h *= 1099511628211ull;
        }
    }
    template <typename T>
    void add(const T& v)
    {
        bytes(&v, sizeof(T));
    }
};

/// A hash as lowercase hex, as cache entries name and tag themselves.
std::string to_hex(std::uint64_t v);

/// A 64-bit hash of a float grid's content: transform, background, class,
/// every voxel and tile (coordinates, active state, value bits), in the tree's
/// deterministic order. Same grid → same hash, whatever the thread count.
std::uint64_t content_hash(const openvdb::FloatGrid& grid);

} // namespace cumulo
