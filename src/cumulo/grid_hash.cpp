/// @file grid_hash.cpp
#include "cumulo/grid_hash.h"

#include <openvdb/tree/LeafManager.h>

#include <cstring>
#include <sstream>
#include <vector>

namespace cumulo {

std::string to_hex(std::uint64_t v)
{
    std::ostringstream os;
    os << std::hex << v;
    return os.str();
}

std::uint64_t content_hash(const openvdb::FloatGrid& grid)
{
    // FNV-1a over the header words; each leaf hashed on its own (origin,
    // value mask, 512 values, a 64-bit multiply-rotate mix per word), in
    // parallel, and the leaf hashes folded in leaf order, so the result
    // does not depend on the thread count.
    std::uint64_t h = 1469598103934665603ull;
    auto mix = [&h](std::uint64_t v) {
        for (int i = 0; i < 8; ++i) {
            h ^= (v >> (8 * i)) & 0xffu;
            h *= 1099511628211ull;
        }
    };
    auto mixf = [&mix](float f) {
        std::uint32_t u;
        std::memcpy(&u, &f, 4);
        mix(u);
    };
    const openvdb::math::Mat4d m = grid.transform().baseMap()->getAffineMap()->getMat4();
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) {
            double d = m(i, j);
            std::uint64_t u;
            std::memcpy(&u, &d, 8);
            mix(u);
        }
    mixf(grid.background());
    mix(std::uint64_t(grid.getGridClass()));
    // Tiles (every level above the leaves), active or not: a level set's
    // interior tiles carry its sign.
    auto tile = grid.cbeginValueAll();
    tile.setMaxDepth(openvdb::FloatTree::ValueAllCIter::LEAF_DEPTH - 1);
    for (; tile; ++tile) {
        const openvdb::Coord c = tile.getCoord();
        mix((std::uint64_t(std::uint32_t(c.x())) << 32) | std::uint32_t(c.y()));
        mix((std::uint64_t(std::uint32_t(c.z())) << 16) | (std::uint64_t(tile.getDepth()) << 1) |
            std::uint64_t(tile.isValueOn()));
        mixf(*tile);
    }
    using Leaf = openvdb::FloatTree::LeafNodeType;
    openvdb::tree::LeafManager<const openvdb::FloatTree> leaves(grid.tree());
    std::vector<std::uint64_t> lh(leaves.leafCount());
    leaves.foreach([&lh](const Leaf& leaf, size_t i) {
        std::uint64_t x = 0x9e3779b97f4a7c15ull;
        auto step = [&x](std::uint64_t w) {
            x ^= w * 0xbf58476d1ce4e5b9ull;
            x = ((x << 27) | (x >> 37)) * 0x94d049bb133111ebull;
        };
        const openvdb::Coord o = leaf.origin();
        step((std::uint64_t(std::uint32_t(o.x())) << 32) | std::uint32_t(o.y()));
        step(std::uint32_t(o.z()));
        const auto& mask = leaf.getValueMask();
        for (openvdb::Index w = 0; w < Leaf::NodeMaskType::WORD_COUNT; ++w)
            step(mask.template getWord<openvdb::Index64>(w));
        const float* v = leaf.buffer().data();
        for (int k = 0; k < 512; k += 2) {
            std::uint64_t w;
            std::memcpy(&w, v + k, 8);
            step(w);
        }
        lh[i] = x ^ (x >> 31);
    });
    for (std::uint64_t x : lh) mix(x);
    return h;
}

} // namespace cumulo
