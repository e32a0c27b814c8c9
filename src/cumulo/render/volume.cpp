/// @file volume.cpp
/// @brief Density grids prepared for the kernels (bricks, maps, bounds).
#include "cumulo/render/volume.h"
#include "cumulo/error.h"
#include "cumulo/grid_hash.h"

#include <openvdb/tree/LeafManager.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>

namespace cumulo::render {

Affine world_to_index(const openvdb::math::Transform& xform)
{
    const openvdb::Mat4d inv = xform.baseMap()->getAffineMap()->getMat4().inverse();
    Affine a;
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) a.m[r][c] = float(inv(c, r));
        a.m[r][3] = float(inv(3, r));
    }
    return a;
}

DensityView density_view(const Volume& volume)
{
    DensityView dv;
    dv.bricks = volume.view();
    dv.world_to_index = volume.world_to_index;
    const openvdb::CoordBBox ib = volume.grid->evalActiveVoxelBoundingBox();
    for (int a = 0; a < 3; ++a) {
        dv.lo[a] = float(ib.min()[a]) - 1.f;
        dv.hi[a] = float(ib.max()[a]) + 1.f;
    }
    dv.max_density = std::max(volume.max_value, volume.grid->background());
    return dv;
}

Volume make_volume(openvdb::FloatGrid::ConstPtr density)
{
    if (!density) throw InputError("no density grid");
    const std::string name = "grid '" + density->getName() + "'";
    if (!density->transform().isLinear())
        throw InputError(name + " has a non-linear (frustum) transform; resample it to a linear grid first");
    const openvdb::CoordBBox box = density->evalActiveVoxelBoundingBox();
    if (box.empty()) throw InputError(name + " has no active voxels");
    // Values must be finite and >= 0 (a density).
    openvdb::tree::LeafManager<const openvdb::FloatTree> leaves(density->tree());
    struct MinMax {
        float lo = 0.f, hi = 0.f;
        bool nan = false;
    };
    auto mm = tbb::parallel_reduce(
        leaves.leafRange(), MinMax{},
        [](const openvdb::tree::LeafManager<const openvdb::FloatTree>::LeafRange& r, MinMax m) {
            for (auto leaf = r.begin(); leaf; ++leaf)
                for (auto it = leaf->cbeginValueOn(); it; ++it) {
                    const float v = *it;
                    if (!std::isfinite(v)) m.nan = true;
                    else {
                        m.lo = std::min(m.lo, v);
                        m.hi = std::max(m.hi, v);
                    }
                }
            return m;
        },
        [](MinMax a, const MinMax& b) {
            a.lo = std::min(a.lo, b.lo);
            a.hi = std::max(a.hi, b.hi);
            a.nan = a.nan || b.nan;
            return a;
        });
    auto tile = density->cbeginValueOn();  // active tiles: stop above the leaves
    tile.setMaxDepth(openvdb::FloatTree::ValueOnCIter::LEAF_DEPTH - 1);
    for (auto it = tile; it; ++it) {
        const float v = *it;
        if (!std::isfinite(v)) mm.nan = true;
        else {
            mm.lo = std::min(mm.lo, v);
            mm.hi = std::max(mm.hi, v);
        }
    }
    if (mm.nan) throw InputError(name + " has NaN or infinite values");
    if (mm.lo < 0.f)
        throw InputError(name + " has negative values (min " + std::to_string(mm.lo) + "); a density must be >= 0");
    if (!std::isfinite(density->background()) || density->background() != 0.f)
        throw InputError(name + ": the background must be 0 for a density (got " +
                         std::to_string(density->background()) + ")");

    Volume v;
    v.grid = density;
    v.max_value = mm.hi;
    const auto& xf = density->transform();
    v.world_to_index = world_to_index(xf);
    const openvdb::Vec3d vs = density->voxelSize();
    v.voxel_size = std::min({vs.x(), vs.y(), vs.z()});
    double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
    for (int c = 0; c < 8; ++c) {
        // One voxel beyond the active box: trilinear support.
        const openvdb::Vec3d ijk((c & 1) ? box.max().x() + 1.0 : box.min().x() - 1.0,
                                 (c & 2) ? box.max().y() + 1.0 : box.min().y() - 1.0,
                                 (c & 4) ? box.max().z() + 1.0 : box.min().z() - 1.0);
        const openvdb::Vec3d w = xf.indexToWorld(ijk);
        for (int a = 0; a < 3; ++a) {
            lo[a] = std::min(lo[a], w[a]);
            hi[a] = std::max(hi[a], w[a]);
        }
    }
    for (int a = 0; a < 3; ++a) {
        v.lo[a] = lo[a];
        v.hi[a] = hi[a];
    }
    v.hash = content_hash(*density);
    v.bricks = make_bricks(*density, name, /*drop_background=*/true);
    return v;
}

} // namespace cumulo::render
