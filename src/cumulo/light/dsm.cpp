/// @file dsm.cpp
/// @brief Building deep shadow maps: frustum sweeps and box-grid marches.
#include "cumulo/light/dsm.h"
#include "cumulo/error.h"
#include "cumulo/io/vdb_file.h"

#include <openvdb/tools/GridTransformer.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tree/LeafManager.h>

#include <tbb/blocked_range2d.h>
#include <tbb/parallel_for.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <sstream>

namespace fs = std::filesystem;

namespace cumulo::light {

using render::BrickView;
using render::Vec3;

const char* to_string(LightType t)
{
    switch (t) {
    case LightType::Distant: return "distant";
    case LightType::Spot: return "spot";
    default: return "point";
    }
}

const char* to_string(ShadowGrid g)
{
    switch (g) {
    case ShadowGrid::Frustum: return "frustum";
    case ShadowGrid::Box: return "box";
    default: return "none";
    }
}

namespace {

struct Hasher {
    std::uint64_t h = 1469598103934665603ull;
    void bytes(const void* p, size_t n)
    {
        const auto* c = static_cast<const unsigned char*>(p);
        for (size_t i = 0; i < n; ++i) { h ^= c[i]; h *= 1099511628211ull; }
    }
    template <typename T> void add(const T& v) { bytes(&v, sizeof(T)); }
};

double box_voxel(const render::Volume& volume, const LightDesc& light)
{
    return light.box_voxel_size > 0.0 ? light.box_voxel_size : 2.0 * volume.voxel_size;
}

/// Entry and exit of the segment p + t·u, t in [0, tmax], with the volume's
/// world box (slab test). False when it misses.
bool clip_to_box(const render::Volume& v, Vec3 p, Vec3 u, float tmax, float& t0, float& t1)
{
    t0 = 0.f;
    t1 = tmax;
    const float o[3] = {p.x, p.y, p.z}, d[3] = {u.x, u.y, u.z};
    for (int a = 0; a < 3; ++a) {
        if (std::fabs(d[a]) < 1e-12f) {
            if (o[a] < v.lo[a] || o[a] > v.hi[a]) return false;
            continue;
        }
        float ta = float((v.lo[a] - o[a]) / d[a]), tb = float((v.hi[a] - o[a]) / d[a]);
        if (ta > tb) std::swap(ta, tb);
        t0 = std::max(t0, ta);
        t1 = std::min(t1, tb);
    }
    return t1 > t0;
}

/// Whether index point p can have density (its 8³ cell is occupied).
inline bool occupied(const render::Volume& v, Vec3 p)
{
    using render::floor_int;
    return v.view().occupied(floor_int(p.x) >> 3, floor_int(p.y) >> 3, floor_int(p.z) >> 3);
}

/// ∫ρ ds from X toward the light (midpoint rule, fixed step).
float optical_depth(const render::Volume& v, const BrickView& density, const LightDesc& light, Vec3 X, float step)
{
    Vec3 u;
    float tmax;
    if (light.type == LightType::Distant) {
        u = render::normalize(Vec3{float(-light.direction[0]), float(-light.direction[1]), float(-light.direction[2])});
        tmax = 1e30f;
    } else {
        const Vec3 P{float(light.position[0]), float(light.position[1]), float(light.position[2])};
        tmax = render::length(P - X);
        u = render::normalize(P - X);
    }
    float t0, t1;
    if (!clip_to_box(v, X, u, tmax, t0, t1)) return 0.f;
    const int n = std::max(1, int(std::ceil((t1 - t0) / step)));
    const float ds = (t1 - t0) / float(n);
    float tau = 0.f;
    for (int s = 0; s < n; ++s) {
        const Vec3 p = v.world_to_index.point(X + u * (t0 + (float(s) + 0.5f) * ds));
        if (occupied(v, p)) tau += density(p);
    }
    return tau * ds;
}

DeepShadowMap build_frustum(const render::Volume& v, const LightDesc& light, const DsmOptions& opt)
{
    DeepShadowMap dsm;
    dsm.kind = ShadowGrid::Frustum;
    dsm.frustum = light_frustum(v, light);
    const FrustumMap& F = dsm.frustum;
    const float step = float(opt.step_voxels * v.voxel_size);
    const BrickView& density = v.view();

    // Blocks of 8x8 columns (one leaf's footprint); each block also sweeps a
    // one-column border so a voxel is stored wherever a trilinear lookup
    // around density might reach it.
    const int bx = (F.nx + 7) / 8, by = (F.ny + 7) / 8;
    std::vector<openvdb::FloatGrid::Ptr> parts(size_t(bx) * by);
    tbb::parallel_for(tbb::blocked_range2d<int>(0, by, 1, 0, bx, 1), [&](const tbb::blocked_range2d<int>& r) {
        const int nz = F.nz;
        std::vector<float> tau(size_t(10) * 10 * nz);
        std::vector<int> first(100), last(100);
        for (int b_j = r.rows().begin(); b_j != r.rows().end(); ++b_j)
            for (int b_i = r.cols().begin(); b_i != r.cols().end(); ++b_i) {
                auto grid = openvdb::FloatGrid::create(0.f);
                auto acc = grid->getAccessor();
                const int i0 = b_i * 8 - 1, j0 = b_j * 8 - 1;
                bool any = false;
                for (int cj = 0; cj < 10; ++cj)
                    for (int ci = 0; ci < 10; ++ci) {
                        const int c = cj * 10 + ci, i = i0 + ci, j = j0 + cj;
                        first[c] = nz; last[c] = -1;
                        float* col = &tau[size_t(c) * nz];
                        if (i < 0 || j < 0 || i >= F.nx || j >= F.ny) { std::fill(col, col + nz, 0.f); continue; }
                        float acc_tau = 0.f;
                        col[0] = 0.f;
                        Vec3 prev = F.to_world(float(i), float(j), 0.f);
                        for (int k = 1; k < nz; ++k) {
                            const Vec3 X = F.to_world(float(i), float(j), float(k));
                            const Vec3 seg = X - prev;
                            const float len = render::length(seg);
                            const int m = std::max(1, int(std::ceil(len / step)));
                            float sum = 0.f;
                            for (int s = 0; s < m; ++s) {
                                const Vec3 ijk = v.world_to_index.point(prev + seg * ((float(s) + 0.5f) / float(m)));
                                // Empty 8³ cells (and all outside the cloud) hold no density.
                                if (occupied(v, ijk)) sum += density(ijk);
                            }
                            if (sum > 0.f) { first[c] = std::min(first[c], k - 1); last[c] = k; }
                            acc_tau += sum * (len / float(m));
                            col[k] = acc_tau;
                            prev = X;
                        }
                    }
                for (int cj = 1; cj < 9; ++cj)
                    for (int ci = 1; ci < 9; ++ci) {
                        const int i = i0 + ci, j = j0 + cj;
                        if (i >= F.nx || j >= F.ny) continue;
                        int k0 = nz, k1 = -1;
                        for (int dj = -1; dj <= 1; ++dj)
                            for (int di = -1; di <= 1; ++di) {
                                const int c = (cj + dj) * 10 + (ci + di);
                                k0 = std::min(k0, first[c]);
                                k1 = std::max(k1, last[c]);
                            }
                        if (k1 < 0) continue;
                        k0 = std::max(0, k0 - 1);
                        k1 = std::min(nz - 1, k1 + 1);
                        const float* col = &tau[size_t(cj * 10 + ci) * nz];
                        for (int k = k0; k <= k1; ++k) acc.setValue(openvdb::Coord(i, j, k), col[k]);
                        any = true;
                    }
                if (any) parts[size_t(b_j) * bx + b_i] = grid;
            }
    });
    auto grid = openvdb::FloatGrid::create(0.f);
    for (auto& p : parts)
        if (p) grid->tree().merge(p->tree(), openvdb::MERGE_ACTIVE_STATES);
    grid->setTransform(to_openvdb(F));
    dsm.grid = grid;
    return dsm;
}

DeepShadowMap build_box(const render::Volume& v, const LightDesc& light, const DsmOptions& opt)
{
    DeepShadowMap dsm;
    dsm.kind = ShadowGrid::Box;
    const double b = box_voxel(v, light);
    if (!(b > 0.0) || !std::isfinite(b)) throw InputError("light '" + light.name + "': box_voxel_size must be > 0");
    const double extent = std::max({v.hi[0] - v.lo[0], v.hi[1] - v.lo[1], v.hi[2] - v.lo[2]});
    if (extent / b > 4096.0)
        throw InputError("light '" + light.name + "': box_voxel_size " + std::to_string(b) +
                         " gives more than 4096 voxels across the cloud");
    auto xform = openvdb::math::Transform::createLinearTransform(b);
    // The density at the DSM's voxel size; then the interior and a two-voxel
    // skin are active so lookups just outside the surface see the shadow too.
    auto grid = openvdb::FloatGrid::create(0.f);
    grid->setTransform(xform);
    openvdb::tools::resampleToMatch<openvdb::tools::BoxSampler>(*v.grid, *grid);
    grid->tree().voxelizeActiveTiles();
    openvdb::tools::dilateActiveValues(grid->tree(), 2, openvdb::tools::NN_FACE_EDGE_VERTEX,
                                       openvdb::tools::EXPAND_TILES);
    grid->tree().voxelizeActiveTiles();
    const float step = float(opt.step_voxels * v.voxel_size);
    const BrickView& density = v.view();
    openvdb::tree::LeafManager<openvdb::FloatTree> leaves(grid->tree());
    leaves.foreach([&](openvdb::FloatTree::LeafNodeType& leaf, size_t) {
        for (auto it = leaf.beginValueAll(); it; ++it) {
            if (!it.isValueOn()) { it.setValue(0.f); continue; }
            const openvdb::Vec3d w = xform->indexToWorld(it.getCoord());
            it.setValue(optical_depth(v, density, light, Vec3{float(w.x()), float(w.y()), float(w.z())}, step));
        }
    });
    dsm.grid = grid;  // finish() derives world_to_index from its transform
    return dsm;
}

void finish(DeepShadowMap& dsm, const render::Volume& v, const LightDesc& light)
{
    // A frustum map is a function of the light and the cloud's bounds (both
    // in the cache key), so a cached grid gets it back the same way.
    if (dsm.kind == ShadowGrid::Frustum) dsm.frustum = light_frustum(v, light);
    else dsm.world_to_index = render::world_to_index(dsm.grid->transform());
    dsm.bricks = render::make_bricks(*dsm.grid, "the shadow map of light '" + light.name + "'");
}

} // namespace

FrustumMap light_frustum(const render::Volume& v, const LightDesc& light)
{
    const double zero[3] = {0, 0, 0};
    const double* dir = light.type == LightType::Point ? zero : light.direction;
    const double half = light.type == LightType::Spot ? 0.5 * light.cone_degrees : 0.0;
    const int* res = light.frustum_resolution;
    return fit_frustum(light.type == LightType::Distant, light.position, dir, v.lo, v.hi, res[0], res[1], res[2],
                       half);
}

std::uint64_t dsm_key(const render::Volume& volume, const LightDesc& light, const DsmOptions& options)
{
    Hasher h;
    const char tag[] = "cumulo-dsm-1";
    h.bytes(tag, sizeof(tag));
    h.add(volume.hash);
    h.add(int(light.type));
    h.add(int(light.shadow));
    for (int a = 0; a < 3; ++a) { h.add(light.position[a]); h.add(light.direction[a]); h.add(light.frustum_resolution[a]); }
    if (light.type == LightType::Spot) h.add(light.cone_degrees);
    if (light.shadow == ShadowGrid::Box) h.add(box_voxel(volume, light));
    h.add(options.step_voxels);
    return h.h;
}

double march_optical_depth(const render::Volume& volume, const LightDesc& light, const double X[3], double step_world)
{
    return optical_depth(volume, volume.view(), light, Vec3{float(X[0]), float(X[1]), float(X[2])}, float(step_world));
}

DeepShadowMap build_dsm(const render::Volume& volume, const LightDesc& light, const DsmOptions& options)
{
    const auto t0 = std::chrono::steady_clock::now();
    DeepShadowMap dsm;
    dsm.kind = light.shadow;
    if (light.shadow == ShadowGrid::None) return dsm;
    if (!(options.step_voxels > 0.0) || options.step_voxels > 8.0)
        throw InputError("dsm step must be in (0, 8] voxels");
    const std::uint64_t key = dsm_key(volume, light, options);
    std::string path;
    if (!options.cache_dir.empty()) {
        std::ostringstream name;
        name << "dsm_" << std::hex << key << ".vdb";
        path = (fs::path(options.cache_dir) / name.str()).string();
        std::error_code ec;
        if (fs::exists(path, ec)) {
            try {
                auto g = openvdb::gridPtrCast<openvdb::FloatGrid>(io::read_vdb_grid(path, "dsm"));
                if (g) {
                    dsm.grid = g;
                    dsm.kind = light.shadow;
                    finish(dsm, volume, light);
                    dsm.key = key;
                    dsm.from_cache = true;
                    dsm.cache_path = path;
                    dsm.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
                    return dsm;
                }
            } catch (const IoError&) {
                // A damaged cache entry is rebuilt (and overwritten) below.
            }
        }
    }
    dsm = light.shadow == ShadowGrid::Frustum ? build_frustum(volume, light, options)
                                              : build_box(volume, light, options);
    dsm.grid->setName("dsm");
    dsm.grid->insertMeta("cumulo_light", openvdb::StringMetadata(light.name));
    dsm.grid->insertMeta("cumulo_shadow", openvdb::StringMetadata(to_string(light.shadow)));
    finish(dsm, volume, light);
    dsm.key = key;
    if (!path.empty()) {
        std::error_code ec;
        fs::create_directories(options.cache_dir, ec);
        io::write_vdb(path, {dsm.grid});
        dsm.cache_path = path;
    }
    dsm.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return dsm;
}

} // namespace cumulo::light
