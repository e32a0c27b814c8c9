/// @file primitives.cpp
/// @brief Sphere-cluster proxies through OpenVDB's CSG tools.
#include "cumulo/model/primitives.h"
#include "cumulo/error.h"
#include "cumulo/model/level_set.h"

#include <openvdb/tools/Composite.h>
#include <openvdb/tools/LevelSetRebuild.h>
#include <openvdb/tools/LevelSetSphere.h>
#include <openvdb/tools/MeshToVolume.h>
#include <openvdb/tools/ParticlesToLevelSet.h>

#include <cmath>

namespace cumulo::model {

std::pair<openvdb::Vec3d, openvdb::Vec3d> SphereCluster::bounds() const
{
    openvdb::Vec3d lo(1e300), hi(-1e300);
    for (const Sphere& s : spheres) {
        lo = openvdb::math::minComponent(lo, s.center - openvdb::Vec3d(s.radius));
        hi = openvdb::math::maxComponent(hi, s.center + openvdb::Vec3d(s.radius));
    }
    if (flatten_base) lo.y() = std::max(lo.y(), base_height);
    return {lo, hi};
}

SphereCluster default_cloud()
{
    SphereCluster c;
    // A central tower with shoulders, smaller puffs at the ends; centres
    // above the base so the cut leaves a broad flat bottom.
    c.spheres = {
        {{0.0, 2.1, 0.0}, 2.5},   {{-2.2, 1.4, 0.5}, 1.8}, {{2.3, 1.2, -0.3}, 1.7},  {{0.4, 1.3, 1.9}, 1.6},
        {{-0.6, 1.1, -1.8}, 1.5}, {{1.0, 3.4, 0.2}, 1.5},  {{-3.6, 0.8, -0.4}, 1.1}, {{3.8, 0.7, 0.6}, 1.0},
    };
    c.base_height = 0.0;
    return c;
}

openvdb::FloatGrid::Ptr sphere_cluster_level_set(const SphereCluster& cluster, double voxel_size,
                                                 double half_width_voxels)
{
    check_voxel_size(voxel_size, "voxel_size");
    if (cluster.spheres.empty()) throw InputError("sphere cluster: no spheres");
    for (size_t i = 0; i < cluster.spheres.size(); ++i) {
        const Sphere& s = cluster.spheres[i];
        if (!(s.radius > 0.0) || !std::isfinite(s.radius) || !s.center.isFinite())
            throw InputError("sphere cluster: sphere " + std::to_string(i) + " needs a finite centre and a radius > 0");
    }
    const float hw = float(half_width_voxels);
    // Large lobes one by one (createLevelSetSphere + csgUnion, ~16 ms each
    // whatever the size); the many small puffs of the generated types and
    // fields in one parallel pass of OpenVDB's particle rasterizer (the
    // union is the minimum of their distances), which would instead walk
    // every voxel of a large sphere's box.
    constexpr double kRasterMaxVoxels = 12.0;
    struct Puffs {
        using PosType = openvdb::Vec3R;  // what the rasterizer's PointPartitioner reads
        std::vector<Sphere> s;
        size_t size() const { return s.size(); }
        void getPos(size_t n, openvdb::Vec3R& p) const { p = s[n].center; }
        void getPosRad(size_t n, openvdb::Vec3R& p, openvdb::Real& r) const
        {
            p = s[n].center;
            r = s[n].radius;
        }
    } puffs;
    openvdb::FloatGrid::Ptr grid = openvdb::createLevelSet<openvdb::FloatGrid>(voxel_size, hw);
    for (const Sphere& s : cluster.spheres) {
        if (s.radius <= kRasterMaxVoxels * voxel_size) {
            puffs.s.push_back(s);
            continue;
        }
        auto sphere = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(
            float(s.radius), openvdb::Vec3f(s.center), float(voxel_size), hw);
        sphere->setTransform(grid->transform().copy());  // the exact (double) voxel size
        openvdb::tools::csgUnion(*grid, *sphere);
    }
    if (!puffs.s.empty()) {
        openvdb::FloatGrid::Ptr small = openvdb::createLevelSet<openvdb::FloatGrid>(voxel_size, hw);
        openvdb::tools::ParticlesToLevelSet<openvdb::FloatGrid> raster(*small);
        raster.setRmin(0.5);  // voxels: a puff under a voxel across still leaves its mark
        raster.rasterizeSpheres(puffs);
        raster.finalize(true);
        openvdb::tools::csgUnion(*grid, *small);
    }
    if (grid->activeVoxelCount() == 0) throw InputError("sphere cluster: every sphere is under half a voxel across");
    if (cluster.flatten_base) {
        auto [lo, hi] = cluster.bounds();
        const double pad = 4.0 * voxel_size * (1.0 + half_width_voxels);
        openvdb::math::BBox<openvdb::Vec3d> keep(openvdb::Vec3d(lo.x() - pad, cluster.base_height, lo.z() - pad),
                                                 openvdb::Vec3d(hi.x() + pad, hi.y() + pad, hi.z() + pad));
        auto box = openvdb::tools::createLevelSetBox<openvdb::FloatGrid>(keep, grid->transform(), hw);
        openvdb::tools::csgIntersection(*grid, *box);
    }
    // A union (or a CSG cut) of SDFs is not an SDF near the seams;
    // redistance (fast sweeping from the zero crossing) makes it one.
    openvdb::FloatGrid::Ptr out = redistance(*grid, hw, hw);
    if (out->activeVoxelCount() == 0) throw InputError("sphere cluster: the base plane removes every sphere");
    out->setGridClass(openvdb::GRID_LEVEL_SET);
    out->setName("surface");
    return out;
}

} // namespace cumulo::model
