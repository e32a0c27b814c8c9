/// @file bricks.cpp
/// @brief Apron bricks from an OpenVDB float tree: cells from its leaves and
///        tiles, values copied straight out of the leaf buffers.
#include "cumulo/render/bricks.h"
#include "cumulo/memory.h"

#include <tbb/parallel_for.h>

#include <cstring>
#include <map>

namespace cumulo::render {

namespace {

inline int cell_of(int v) { return v >> 3; }  // floor(v / 8), arithmetic shift

} // namespace

std::shared_ptr<const BrickMap> make_bricks(const openvdb::FloatGrid& grid, const std::string& what,
                                            bool drop_background)
{
    using Leaf = openvdb::FloatTree::LeafNodeType;
    constexpr int S = BrickView::kSide;
    const openvdb::FloatTree& tree = grid.tree();
    const float bg = tree.background();
    auto map = std::make_shared<BrickMap>();
    BrickView& V = map->view;
    V.background = bg;

    openvdb::CoordBBox box;  // of the leaves and the tiles that are not background
    if (!tree.evalLeafBoundingBox(box)) box = openvdb::CoordBBox();
    // Tiles only: the iterators stop above the leaves.
    auto tiles = [&tree]() {
        auto it = tree.cbeginValueAll();
        it.setMaxDepth(openvdb::FloatTree::ValueAllCIter::LEAF_DEPTH - 1);
        return it;
    };
    for (auto it = tiles(); it; ++it)
        if (*it != bg) box.expand(it.getBoundingBox());
    if (box.empty()) {
        map->index.assign(1, 0);
        map->data.assign(BrickView::kSize, bg);
        map->bricks = 1;
        V.n[0] = V.n[1] = V.n[2] = 1;
        V.index = map->index.data();
        V.data = map->data.data();
        map->bits.assign(1, 0);
        V.bits = map->bits.data();
        return map;
    }
    // Cell c reads cells c and c + 1, so the map starts one cell early.
    int lo[3], n[3];
    for (int a = 0; a < 3; ++a) {
        lo[a] = cell_of(box.min()[a]) - 1;
        n[a] = cell_of(box.max()[a]) - lo[a] + 1;
    }
    const std::size_t ncell = std::size_t(n[0]) * n[1] * n[2];
    check_memory(double(ncell) * 6.0, "the brick index of " + what);
    auto at = [&](int x, int y, int z) { return (std::size_t(z) * n[1] + y) * n[0] + x; };

    // What each cell holds: 0 background, 1 a leaf, 2 a tile of value tv.
    std::vector<std::uint8_t> kind(ncell, 0);
    std::vector<float> tv(ncell, bg);
    for (auto leaf = tree.cbeginLeaf(); leaf; ++leaf) {
        const openvdb::Coord o = leaf->origin();
        kind[at(cell_of(o.x()) - lo[0], cell_of(o.y()) - lo[1], cell_of(o.z()) - lo[2])] = 1;
    }
    for (auto it = tiles(); it; ++it) {
        if (*it == bg) continue;
        openvdb::CoordBBox tb = it.getBoundingBox();
        tb.intersect(box);
        if (tb.empty()) continue;
        for (int z = cell_of(tb.min().z()); z <= cell_of(tb.max().z()); ++z)
            for (int y = cell_of(tb.min().y()); y <= cell_of(tb.max().y()); ++y)
                for (int x = cell_of(tb.min().x()); x <= cell_of(tb.max().x()); ++x) {
                    const std::size_t i = at(x - lo[0], y - lo[1], z - lo[2]);
                    kind[i] = 2;
                    tv[i] = *it;
                }
    }

    // Occupied cells; a stencil of tiles and background of one value is a
    // constant cell and shares that value's brick. Brick 0 is the
    // background's (empty cells), even when no cell is empty.
    map->index.assign(ncell, 0);
    std::vector<std::size_t> fill;  // cells that need their own brick
    std::map<std::uint32_t, std::int32_t> constant;  // value bits -> brick
    std::vector<float> constant_values{bg};
    std::int32_t next = 1;
    for (int z = 0; z < n[2]; ++z)
        for (int y = 0; y < n[1]; ++y)
            for (int x = 0; x < n[0]; ++x) {
                bool any = false, leaf = false, same = true;
                float v0 = bg;
                for (int o = 0; o < 8; ++o) {
                    const int xx = x + (o & 1), yy = y + ((o >> 1) & 1), zz = z + (o >> 2);
                    std::uint8_t k = 0;
                    float v = bg;
                    if (xx < n[0] && yy < n[1] && zz < n[2]) {
                        k = kind[at(xx, yy, zz)];
                        v = tv[at(xx, yy, zz)];
                    }
                    any |= k != 0;
                    leaf |= k == 1;
                    if (o == 0) v0 = v;
                    else same &= v == v0;
                }
                if (!any) continue;
                const std::size_t i = at(x, y, z);
                ++map->cells;
                if (!leaf && same && v0 == bg) {
                    map->index[i] = 0;  // tiles of the background's value: as empty
                    --map->cells;
                } else if (!leaf && same) {
                    std::uint32_t bits;
                    std::memcpy(&bits, &v0, 4);
                    auto [it, fresh] = constant.emplace(bits, -1);
                    if (fresh) {
                        it->second = next++;
                        constant_values.push_back(v0);
                    }
                    map->index[i] = it->second;
                } else {
                    map->index[i] = -2;  // assigned below, after the shared bricks
                    fill.push_back(i);
                }
            }
    const std::int32_t first_own = next;
    for (std::size_t k = 0; k < fill.size(); ++k) map->index[fill[k]] = first_own + std::int32_t(k);
    map->bricks = std::size_t(first_own) + fill.size();
    check_memory(double(map->bricks) * BrickView::kSize * sizeof(float),
                 "the render bricks of " + what + " (" + std::to_string(map->bricks) + " bricks)");
    map->data.resize(map->bricks * BrickView::kSize);
    for (std::int32_t c = 0; c < first_own; ++c)
        std::fill_n(map->data.begin() + std::size_t(c) * BrickView::kSize, BrickView::kSize, constant_values[c]);

    std::vector<std::uint8_t> background_only(fill.size(), 0);
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, fill.size(), 64), [&](const tbb::blocked_range<std::size_t>& r) {
            openvdb::tree::ValueAccessor<const openvdb::FloatTree> acc(tree);
            for (std::size_t k = r.begin(); k != r.end(); ++k) {
                const std::size_t i = fill[k];
                const int cx = int(i % n[0]), cy = int((i / n[0]) % n[1]), cz = int(i / (std::size_t(n[0]) * n[1]));
                const openvdb::Coord o((cx + lo[0]) * 8, (cy + lo[1]) * 8, (cz + lo[2]) * 8);
                float* b = &map->data[std::size_t(first_own + std::int32_t(k)) * BrickView::kSize];
            // The 8 cells of the stencil: the cell itself fills 8 voxels per
            // axis, a +1 neighbour only its first slice (the apron).
                for (int s = 0; s < 8; ++s) {
                    const int a = s & 1, bb = (s >> 1) & 1, c = s >> 2;
                    const openvdb::Coord so = o + openvdb::Coord(8 * a, 8 * bb, 8 * c);
                    const Leaf* L = acc.probeConstLeaf(so);
                    const float t = L ? 0.f : acc.getValue(so);
                    const int x0 = 8 * a, x1 = a ? 9 : 8, y0 = 8 * bb, y1 = bb ? 9 : 8, z0 = 8 * c, z1 = c ? 9 : 8;
                    for (int x = x0; x < x1; ++x)
                        for (int y = y0; y < y1; ++y) {
                            float* row = b + (x * S + y) * S;
                            if (!L) {
                                for (int z = z0; z < z1; ++z) row[z] = t;
                                continue;
                            }
                            const float* src = L->buffer().data() + ((x - x0) << 6) + ((y - y0) << 3);
                            for (int z = z0; z < z1; ++z) row[z] = src[z - z0];
                        }
                }
                if (drop_background) {
                    bool all = true;
                    for (int v = 0; v < BrickView::kSize; ++v) all &= b[v] == bg;
                    background_only[k] = all;
                }
            }
        });
    if (drop_background) {
        // A brick of nothing but the background (a fog volume's leaves hold
        // the zeros outside its surface; a cell beside them reads their
        // apron) gives the background everywhere, as brick 0 does: the cell
        // is made empty, so the marcher's DDA skips it instead of sampling
        // zeros. Its data stays where it is, unused (compacting the rest
        // cost more time, ~45 ms on the bench cloud, than the memory is worth).
        for (std::size_t k = 0; k < fill.size(); ++k)
            if (background_only[k]) {
                map->index[fill[k]] = 0;
                --map->cells;
            }
    }
    for (int a = 0; a < 3; ++a) {
        V.c0[a] = lo[a];
        V.n[a] = n[a];
    }
    V.index = map->index.data();
    V.data = map->data.data();
    map->bits.assign((ncell + 63) / 64, 0);
    for (std::size_t i = 0; i < ncell; ++i)
        if (map->index[i] != 0) map->bits[i >> 6] |= std::uint64_t(1) << (i & 63);
    V.bits = map->bits.data();
    return map;
}

} // namespace cumulo::render
