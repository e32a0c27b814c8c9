/// @file dsm.cpp
/// @brief Building deep shadow maps: frustum sweeps and box-grid marches.
#include "cumulo/light/dsm.h"
#include "cumulo/error.h"
#include "cumulo/grid_hash.h"
#include "cumulo/io/vdb_file.h"
#include "cumulo/render/kernels/dsm_sweep.h"
#include "cumulo/render/kernels/fastmath.h"

#include <openvdb/tools/GridTransformer.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tree/LeafManager.h>

#include <tbb/blocked_range.h>
#include <tbb/blocked_range2d.h>
#include <tbb/parallel_for.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <mutex>
#include <sstream>
#include <vector>

namespace fs = std::filesystem;

namespace cumulo::light {

using cumulo::Vec3;
using render::BrickView;

std::vector<std::array<double, 4>> spread(const std::vector<std::array<double, 4>>& directions)
{
    double sum = 0.0;
    for (const auto& d : directions) sum += d[3];
    std::vector<std::array<double, 4>> out;
    for (const auto& d : directions)
        if (d[3] > 0.0) out.push_back({d[0], d[1], d[2], d[3] / sum});
    return out;
}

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

const char* to_string(Decay d)
{
    switch (d) {
    case Decay::Linear: return "linear";
    case Decay::Quadratic: return "quadratic";
    default: return "none";
    }
}

const char* to_string(GoboChannel c) { return c == GoboChannel::Alpha ? "alpha" : "luminance"; }

const char* to_string(MultipleScattering m)
{
    switch (m) {
    case MultipleScattering::None: return "none";
    case MultipleScattering::Octaves: return "octaves";
    case MultipleScattering::Full: return "full";
    default: return "inherit";
    }
}

namespace {

using Hasher = Fnv1a;

/// The dsm_k by which a map of @a light splits optically thick samples
/// (dsm_sweep.h), 0 where none can be: where dsm_k × the densest value ×
/// the DSM step is within kMaxStepTau, no sample is split, and the map is
/// the plain midpoint sum whatever dsm_k (its cache key leaves dsm_k out,
/// and maps cached before sub-samples existed stay valid).
float split_k(const render::Volume& v, const LightDesc& light, const DsmOptions& opt)
{
    const double densest = std::max(double(v.max_value), double(v.grid->background()));
    return light.dsm_k * densest * opt.dsm_step * v.voxel_size > double(render::kMaxStepTau) ? float(light.dsm_k) : 0.f;
}

double box_voxel(const render::Volume& volume, const LightDesc& light)
{
    return light.box_voxel_size > 0.0 ? light.box_voxel_size : 2.0 * volume.voxel_size;
}

/// ∫ρ ds from X toward the light (midpoint rule, fixed step; with
/// @a dsm_k > 0 optically thick steps split, dsm_sweep.h); the march may
/// stop once the depth passes @a cap (the result is then ≥ cap).
float optical_depth(const render::Volume& v, const BrickView& density, const LightDesc& light, Vec3 X, float step,
                    float cap = std::numeric_limits<float>::infinity(), float dsm_k = 0.f)
{
    Vec3 u;
    float tmax;
    if (light.type == LightType::Distant) {
        u = cumulo::normalize(Vec3{float(-light.direction[0]), float(-light.direction[1]), float(-light.direction[2])});
        tmax = 1e30f;
    } else {
        const Vec3 P{float(light.position[0]), float(light.position[1]), float(light.position[2])};
        tmax = cumulo::length(P - X);
        u = cumulo::normalize(P - X);
    }
    return optical_depth_toward(density, v.world_to_index, v.lo, v.hi, X, u, tmax, step, cap, dsm_k);
}

/// The optical depth past which a box DSM stops marching: where the light's
/// own exp(−dsm_k·τ) is below 1e-7, about the smallest value a half-float
/// EXR holds (6e-8) and a ten-thousandth of a half's step at 1. An interior
/// light is local by design (the thesis's dsm_k 3–24), and most of a box
/// map's voxels lie deep in the cloud, far past that: their marches toward
/// the light are what the cap saves. It depends on dsm_k (or on the
/// octaves' smallest a^(N−1)·dsm_k, DsmOptions::read_k), so box maps' cache
/// key includes it.
float box_tau_cap(const LightDesc& light, const DsmOptions& opt)
{
    const double k = opt.read_k > 0.0 && opt.read_k < light.dsm_k ? opt.read_k : light.dsm_k;
    return k > 0.0 ? float(-std::log(1e-7) / k) : std::numeric_limits<float>::infinity();
}

DeepShadowMap build_frustum(const render::Volume& v, const LightDesc& light, const DsmOptions& opt)
{
    DeepShadowMap dsm;
    dsm.kind = ShadowGrid::Frustum;
    dsm.frustum = light_frustum(v, light);
    const FrustumMap& F = dsm.frustum;
    const float step = float(opt.dsm_step * v.voxel_size);
    const BrickView& density = v.view();
    const int nz = F.nz;

    // Blocks of kB×kB columns; each block also sweeps a one-column border so
    // a voxel is stored wherever a trilinear lookup around density might
    // reach it (the border costs (kB+2)²/kB²: 1.13× at 32, 1.27× at 16;
    // 32 builds a 384³ map ~15 % faster, the same map).
    constexpr int kB = 32, kC = kB + 2;
    const int bx = (F.nx + kB - 1) / kB, by = (F.ny + kB - 1) / kB;
    std::vector<openvdb::FloatGrid::Ptr> parts(size_t(bx) * by);
    tbb::parallel_for(tbb::blocked_range2d<int>(0, by, 1, 0, bx, 1), [&](const tbb::blocked_range2d<int>& r) {
        std::vector<float> tau(size_t(kC) * kC * nz);
        std::vector<int> first(kC * kC), last(kC * kC);
        std::vector<float> seg(static_cast<size_t>(nz));
        for (int b_j = r.rows().begin(); b_j != r.rows().end(); ++b_j)
            for (int b_i = r.cols().begin(); b_i != r.cols().end(); ++b_i) {
                auto grid = openvdb::FloatGrid::create(0.f);
                auto acc = grid->getAccessor();
                const int i0 = b_i * kB - 1, j0 = b_j * kB - 1;
                bool any = false;
                for (int cj = 0; cj < kC; ++cj)
                    for (int ci = 0; ci < kC; ++ci) {
                        const int c = cj * kC + ci, i = i0 + ci, j = j0 + cj;
                        first[c] = nz;
                        last[c] = -1;
                        float* col = &tau[size_t(c) * nz];
                        if (i < 0 || j < 0 || i >= F.nx || j >= F.ny) {
                            std::fill(col, col + nz, 0.f);
                            continue;
                        }
                        const ColumnSpan span = sweep_column(F, density, v.world_to_index, step, i, j, col, seg.data(),
                                                             split_k(v, light, opt));
                        first[c] = span.first;
                        last[c] = span.last;
                    }
                for (int cj = 1; cj <= kB; ++cj)
                    for (int ci = 1; ci <= kB; ++ci) {
                        const int i = i0 + ci, j = j0 + cj;
                        if (i >= F.nx || j >= F.ny) continue;
                        int k0 = nz, k1 = -1;
                        for (int dj = -1; dj <= 1; ++dj)
                            for (int di = -1; di <= 1; ++di) {
                                const int c = (cj + dj) * kC + (ci + di);
                                k0 = std::min(k0, first[c]);
                                k1 = std::max(k1, last[c]);
                            }
                        if (k1 < 0) continue;
                        k0 = std::max(0, k0 - 1);
                        k1 = std::min(nz - 1, k1 + 1);
                        const float* col = &tau[size_t(cj * kC + ci) * nz];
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

/// The box grid's active voxels: the density resampled to voxel size @a b
/// (resampleToMatch), its interior voxelised and a two-voxel skin added so
/// lookups just outside the surface see the shadow too. The same for every
/// box light of a cloud at one voxel size, and the resampling is most of a
/// box DSM's cost, so the last result is kept (a copy is returned).
openvdb::FloatGrid::Ptr box_topology(const render::Volume& v, double b)
{
    static std::mutex mutex;
    static std::uint64_t memo_hash = 0;
    static double memo_b = 0.0;
    static openvdb::FloatGrid::Ptr memo;
    std::lock_guard<std::mutex> lock(mutex);
    if (!memo || memo_hash != v.hash || memo_b != b) {
        auto grid = openvdb::FloatGrid::create(0.f);
        grid->setTransform(openvdb::math::Transform::createLinearTransform(b));
        // Only the active set is used (the values are marched afresh), so
        // the cheapest sampler will do.
        openvdb::tools::resampleToMatch<openvdb::tools::PointSampler>(*v.grid, *grid);
        // Point samples can step over a wisp thinner than a box voxel: every
        // box voxel that overlaps a density leaf or tile is made active too.
        auto acc = grid->getAccessor();
        const openvdb::math::Transform& src = v.grid->transform();
        const openvdb::math::Transform& dst = grid->transform();
        auto cover = [&](const openvdb::CoordBBox& ib) {
            openvdb::Vec3d lo(1e300), hi(-1e300);
            for (int c = 0; c < 8; ++c) {
                const openvdb::Vec3d corner((c & 1) ? ib.max().x() + 1.0 : ib.min().x() - 1.0,
                                            (c & 2) ? ib.max().y() + 1.0 : ib.min().y() - 1.0,
                                            (c & 4) ? ib.max().z() + 1.0 : ib.min().z() - 1.0);
                const openvdb::Vec3d d = dst.worldToIndex(src.indexToWorld(corner));
                lo = openvdb::math::minComponent(lo, d);
                hi = openvdb::math::maxComponent(hi, d);
            }
            const openvdb::Coord a = openvdb::Coord::floor(lo), z = openvdb::Coord::ceil(hi);
            for (int x = a.x(); x <= z.x(); ++x)
                for (int y = a.y(); y <= z.y(); ++y)
                    for (int k = a.z(); k <= z.z(); ++k) acc.setActiveState(openvdb::Coord(x, y, k), true);
        };
        for (auto leaf = v.grid->tree().cbeginLeaf(); leaf; ++leaf) cover(leaf->getNodeBoundingBox());
        auto tile = v.grid->cbeginValueOn();
        tile.setMaxDepth(openvdb::FloatTree::ValueOnCIter::LEAF_DEPTH - 1);
        for (; tile; ++tile) cover(tile.getBoundingBox());
        grid->tree().voxelizeActiveTiles();
        openvdb::tools::dilateActiveValues(grid->tree(), 2, openvdb::tools::NN_FACE_EDGE_VERTEX,
                                           openvdb::tools::EXPAND_TILES);
        grid->tree().voxelizeActiveTiles();
        memo = grid;
        memo_hash = v.hash;
        memo_b = b;
    }
    return memo->deepCopy();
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
    auto grid = box_topology(v, b);
    const openvdb::math::Transform::Ptr xform = grid->transformPtr();
    const float step = float(opt.dsm_step * v.voxel_size);
    const float cap = box_tau_cap(light, opt);
    const BrickView& density = v.view();
    openvdb::tree::LeafManager<openvdb::FloatTree> leaves(grid->tree());
    leaves.foreach([&](openvdb::FloatTree::LeafNodeType& leaf, size_t) {
        for (auto it = leaf.beginValueAll(); it; ++it) {
            if (!it.isValueOn()) {
                it.setValue(0.f);
                continue;
            }
            const openvdb::Vec3d w = xform->indexToWorld(it.getCoord());
            it.setValue(optical_depth(v, density, light, Vec3{float(w.x()), float(w.y()), float(w.z())}, step, cap,
                                      split_k(v, light, opt)));
        }
    });
    dsm.grid = grid;  // finish() derives world_to_index from its transform
    return dsm;
}

/// Soft shadows of a wide distant light. One map along a light's centre
/// direction shadows its whole disc (or sky region) with e^(−K τ(centre)),
/// but what a spread of directions gives is the mean of e^(−K τ(ω)) over
/// it, and that differs most where thin parts of the cloud are seen from
/// many angles. An environment light's regions (environment.py) span up to
/// ~2 sr: with one direction each, the thin-limbed kitten under a plain sky
/// rendered 4 % dark at 16 samples (BENCHMARKS.md, "Environment light").
/// So the map of a light with shadow_directions (an environment region's
/// sub-regions, power-weighted), or of a disc wider than kSoftAngle
/// (kSoftDirs directions uniform in its solid angle), stores
/// τ_eff = −ln(Σ_m w_m e^(−K τ_m)) / K, the optical depth whose e^(−K τ) is
/// the mean transmittance at the light's dsm_k. The sun's 0.53° (a
/// penumbra of a voxel or two over a whole cloud) keeps its one direction,
/// and its maps stay as they were.
///
/// The directions' maps are built at half the resolution, and what they
/// change is applied to the full map as a ratio (soften), so its detail
/// stays.
constexpr double kSoftAngle = 2.0;  ///< degrees
constexpr int kSoftDirs = 8;

bool soft_shadow(const LightDesc& light)
{
    return light.type == LightType::Distant && light.shadow != ShadowGrid::None && light.dsm_k > 0.0 &&
        (light.shadow_directions.size() > 1 || (light.shadow_directions.empty() && light.angle > kSoftAngle));
}

/// The directions (and weights, summing to 1) a soft map averages over:
/// the light's shadow_directions, or @a n directions uniform in solid angle
/// over the disc of angular diameter angle about the light's direction:
/// 1 − cos θ stratified, φ turning by the golden angle (a spherical
/// Fibonacci cap), so any n covers the disc evenly.
std::vector<std::array<double, 4>> soft_directions(const LightDesc& light, int n)
{
    if (!light.shadow_directions.empty()) return shadow_spread(light);
    std::vector<std::array<double, 4>> out;
    const double* dir = light.direction;
    const double angle_deg = light.angle;
    const double a = 0.5 * angle_deg * M_PI / 180.0;
    openvdb::Vec3d d(dir[0], dir[1], dir[2]);
    d.normalize();
    const openvdb::Vec3d helper = std::fabs(d.y()) < 0.9 ? openvdb::Vec3d(0, 1, 0) : openvdb::Vec3d(1, 0, 0);
    openvdb::Vec3d e1 = helper.cross(d);
    e1.normalize();
    const openvdb::Vec3d e2 = d.cross(e1);
    const double one_minus_cos = 1.0 - std::cos(a);
    for (int m = 0; m < n; ++m) {
        const double omc = (m + 0.5) / n * one_minus_cos;
        const double ct = 1.0 - omc, st = std::sqrt(std::max(0.0, omc * (2.0 - omc)));
        const double phi = m * 2.399963229728653;  // π (3 − √5)
        const openvdb::Vec3d w = d * ct + e1 * (st * std::cos(phi)) + e2 * (st * std::sin(phi));
        out.push_back({w.x(), w.y(), w.z(), 1.0 / n});
    }
    return out;
}

/// The world position of an index coordinate of @a dsm's grid.
Vec3 map_world(const DeepShadowMap& dsm, const FrustumMap& F, const openvdb::Coord& c)
{
    if (dsm.kind == ShadowGrid::Frustum) return F.to_world(float(c.x()), float(c.y()), float(c.z()));
    const openvdb::Vec3d w = dsm.grid->transform().indexToWorld(c);
    return Vec3{float(w.x()), float(w.y()), float(w.z())};
}

/// A frustum map as a dense array, every column swept to its far end (so a
/// lookup anywhere behind the cloud reads the column's whole depth): the
/// soft maps' form, small (≤ 128³) and read at other maps' voxels.
struct DenseFrustum {
    FrustumMap F;
    FrustumLookup look;
    std::vector<float> tau;  ///< column (i, j) at (j·nx + i)·nz, k fastest
    float weight = 1.f;

    float at(int i, int j, int k) const
    {
        if (i < 0 || j < 0 || k < 0 || i >= F.nx || j >= F.ny) return 0.f;  // no cloud there
        return tau[(size_t(j) * F.nx + i) * F.nz + std::min(k, F.nz - 1)];
    }
    /// Optical depth at world X (trilinear).
    float operator()(Vec3 X) const
    {
        const Vec3 p = look.to_index(X);
        const float fi = std::floor(p.x), fj = std::floor(p.y), fk = std::floor(p.z);
        const int i = int(fi), j = int(fj), k = int(fk);
        const float u = p.x - fi, w = p.y - fj, t = p.z - fk;
        auto lerp = [](float a, float b, float f) { return a + (b - a) * f; };
        auto row = [&](int jj, int kk) { return lerp(at(i, jj, kk), at(i + 1, jj, kk), u); };
        return lerp(lerp(row(j, k), row(j + 1, k), w), lerp(row(j, k + 1), row(j + 1, k + 1), w), t);
    }
};

DenseFrustum dense_frustum(const render::Volume& v, const LightDesc& light, const DsmOptions& opt, double weight)
{
    DenseFrustum d;
    d.F = light_frustum(v, light);
    d.look = FrustumLookup(d.F);
    d.weight = float(weight);
    const FrustumMap& F = d.F;
    d.tau.resize(size_t(F.nx) * F.ny * F.nz);
    const float step = float(opt.dsm_step * v.voxel_size), k = split_k(v, light, opt);
    tbb::parallel_for(tbb::blocked_range<int>(0, F.ny), [&](const tbb::blocked_range<int>& r) {
        std::vector<float> seg(size_t(F.nz));
        for (int j = r.begin(); j != r.end(); ++j)
            for (int i = 0; i < F.nx; ++i)
                sweep_column(F, v.view(), v.world_to_index, step, i, j, &d.tau[(size_t(j) * F.nx + i) * F.nz],
                             seg.data(), k);
    });
    return d;
}

/// Makes @a dsm (built along the light's centre direction) the map of its
/// whole disc or region (soft_shadow's τ_eff): at each of its voxels X,
/// τ(X) += −ln(Σ_m w_m T_m(X) / T_c(X)) / K, where T_m is e^(−K τ) of the
/// direction m's low-resolution map and T_c that of the centre
/// direction's, all read at X the same way (trilinear). Reading the
/// centre the way the directions are read matters: a trilinear τ read off
/// the voxels is itself darker than the truth where the light falls off
/// within a voxel (5 % on the demo cloud at 128³), and a ratio of like with
/// like cancels it (a spread of 0.5° then changes the image by 0.25 %, not
/// 3.4 %: tests/python/test_environment.py).
void soften(DeepShadowMap& dsm, const render::Volume& v, const LightDesc& light, const DsmOptions& opt)
{
    // Half the map's resolution, at most 128 across (a ratio of smooth
    // transmittances needs no more, and it bounds the memory of the maps
    // held at once to 8 MiB each: 9 for a region), with steps as long as their voxels are
    // wide (two density voxels at the default 256³).
    LightDesc low = light;
    low.shadow = ShadowGrid::Frustum;
    for (int a = 0; a < 3; ++a) low.resolution[a] = std::min(128, std::max(8, (light.resolution[a] + 1) / 2));
    DsmOptions lopt = opt;
    lopt.dsm_step = std::min(8.0, 2.0 * opt.dsm_step);
    auto map_of = [&](const double dir[3], double weight) {
        LightDesc l = low;
        for (int a = 0; a < 3; ++a) l.direction[a] = dir[a];
        return dense_frustum(v, l, lopt, weight);
    };
    const auto spread = soft_directions(light, kSoftDirs);
    if (spread.size() > size_t(kMaxShadowDirections))  // (validate_light refuses them first)
        throw InputError("light '" + light.name + "': at most " + std::to_string(kMaxShadowDirections) +
                         " shadow_directions (it has " + std::to_string(spread.size()) + ")");
    const DenseFrustum centre = map_of(light.direction, 1.0);
    std::vector<DenseFrustum> dirs;
    for (const auto& w : spread) dirs.push_back(map_of(w.data(), w[3]));
    const FrustumMap F = dsm.kind == ShadowGrid::Frustum ? light_frustum(v, light) : FrustumMap{};
    const float K = float(light.dsm_k);
    // A box map's marches stop past box_tau_cap: a value at or past it is
    // a bound, not the depth, so there the centre's own low-resolution
    // depth stands in for it (else a ratio would lift a capped voxel deep
    // in the cloud to daylight).
    const float cap = dsm.kind == ShadowGrid::Box ? box_tau_cap(light, opt) : std::numeric_limits<float>::infinity();
    openvdb::tree::LeafManager<openvdb::FloatTree>(dsm.grid->tree())
        .foreach([&](openvdb::FloatTree::LeafNodeType& leaf, size_t) {
            for (auto it = leaf.beginValueOn(); it; ++it) {
                // Every voxel, the deep ones too: a point deep along the
                // centre may be near the surface along part of the region
                // (skipping those of light below 1e-7 made the kitten's
                // sky 1 % darker). In logarithms (log-sum-exp), so that no
                // depth underflows.
                const Vec3 X = map_world(dsm, F, it.getCoord());
                float a[kMaxShadowDirections], top = -3.4e38f;
                for (size_t m = 0; m < dirs.size(); ++m) top = std::max(top, a[m] = -K * dirs[m](X));
                float sum = 0.f;
                for (size_t m = 0; m < dirs.size(); ++m) sum += dirs[m].weight * render::exp_fast(a[m] - top);
                const float ln_mean = top + render::log_f(sum);  // ln Σ w_m e^(−K τ_m)
                const float tc = centre(X), own = it.getValue() < cap ? it.getValue() : std::max(tc, cap);
                it.setValue(std::max(0.f, own - ln_mean / K - tc));
            }
        });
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
    const double half = light.type == LightType::Spot ? 0.5 * light.cone : 0.0;
    const int* res = light.resolution;
    return fit_frustum(light.type == LightType::Distant, light.position, dir, v.lo, v.hi, res[0], res[1], res[2], half);
}

std::uint64_t dsm_key(const render::Volume& volume, const LightDesc& light, const DsmOptions& options)
{
    Hasher h;
    const char tag[] = "cumulo-dsm-1";
    h.bytes(tag, sizeof(tag));
    h.add(volume.hash);
    h.add(int(light.type));
    h.add(int(light.shadow));
    for (int a = 0; a < 3; ++a) {
        h.add(light.position[a]);
        h.add(light.direction[a]);
        h.add(light.resolution[a]);
    }
    if (light.type == LightType::Spot) h.add(light.cone);
    if (light.shadow == ShadowGrid::Box) {
        h.add(box_voxel(volume, light));
        h.add(double(box_tau_cap(light, options)));
    }
    // Which samples are split follows dsm_k, where any can be.
    if (const float k = split_k(volume, light, options); k > 0.f) {
        const char split[] = "split-0.25";
        h.bytes(split, sizeof(split));
        h.add(double(k));
    }
    // A wide disc's map is its mean transmittance at its dsm_k (soften).
    if (soft_shadow(light)) {
        const char soft[] = "soft-8-half";
        h.bytes(soft, sizeof(soft));
        h.add(light.dsm_k);
        for (const auto& d : soft_directions(light, kSoftDirs))
            for (double c : d) h.add(c);
    }
    h.add(options.dsm_step);
    return h.h;
}

double march_optical_depth(const render::Volume& volume, const LightDesc& light, const double X[3], double step_world)
{
    return optical_depth(volume, volume.view(), light, Vec3{float(X[0]), float(X[1]), float(X[2])}, float(step_world));
}

double estimate_dsm_bytes(const render::Volume& volume, const LightDesc& light, const DsmOptions& options)
{
    // Bytes per stored voxel at the build's peak, measured on the bench
    // cloud (256³ to 1024³ frustums, box voxels of 2 to ½ density voxels):
    // leaf values (4), apron bricks (9³/8³ · 4 = 5.7, more in partly filled
    // cells) and the build's parts: frustum 10–20, box 15–21 (its topology
    // is kept for the next box light). The estimates came out 0.9–1.3× the
    // measured peaks for frustums with 16, 1.0–1.5× for boxes with 20.
    constexpr double kFrustumBytes = 16.0, kBoxBytes = 20.0;
    if (light.shadow == ShadowGrid::None) return 0.0;
    if (light.shadow == ShadowGrid::Frustum) {
        const int* res = light.resolution;
        const double full = double(res[0]) * res[1] * res[2];
        if (full * kFrustumBytes <= double(64 << 20)) return full * kFrustumBytes;
        constexpr int kCoarse = 48;
        const int s = (std::max({res[0], res[1], res[2]}) + kCoarse - 1) / kCoarse;
        LightDesc coarse = light;
        double cells = 1.0;
        for (int a = 0; a < 3; ++a) {
            coarse.resolution[a] = std::max(2, (res[a] + s - 1) / s);
            cells *= coarse.resolution[a];
        }
        DsmOptions o = options;
        o.dsm_step = 4.0;
        const double stored = double(build_frustum(volume, coarse, o).grid->activeVoxelCount());
        return std::min(full, stored * (full / cells)) * kFrustumBytes;
    }
    const double b = box_voxel(volume, light);
    if (!(b > 0.0) || !std::isfinite(b)) return 0.0;  // build_box refuses it
    // The cloud's box in box voxels, with the leaf-overlap margin and the
    // dilation on each side: an upper bound, and the estimate for box voxels
    // over two density voxels (small maps by construction, where the
    // dilation's shell is most of the map).
    double bound = 1.0;
    for (int a = 0; a < 3; ++a) bound *= (volume.hi[a] - volume.lo[a]) / b + 12.0;
    if (volume.voxel_size / b < 0.45) return bound * kBoxBytes;  // (two voxels, the default, is finer)
    // Finer: every box voxel a density leaf or tile overlaps, plus the
    // dilation (a quarter more).
    const auto& tree = volume.grid->tree();
    double covered = double(tree.leafCount()) * 512.0;
    auto tile = tree.cbeginValueOn();
    tile.setMaxDepth(openvdb::FloatTree::ValueOnCIter::LEAF_DEPTH - 1);  // tiles only
    for (; tile; ++tile) covered += double(tile.getBoundingBox().volume());
    const double r = volume.voxel_size / b;
    return std::min(bound, 1.25 * covered * r * r * r) * kBoxBytes;
}

namespace {

/// Why a cache entry cannot be used, or "" when it can: it must be the map
/// of @a key (cumulo_dsm_key) with the content it was written with
/// (cumulo_dsm_hash, grid_hash.h). Entries are written atomically (a
/// temporary name, then renamed), so two processes filling one cache never
/// read half a file; what the check catches is a file damaged after that.
std::string cache_entry_problem(const openvdb::FloatGrid& g, std::uint64_t key)
{
    const std::string k = io::string_metadata(g, "cumulo_dsm_key"), h = io::string_metadata(g, "cumulo_dsm_hash");
    if (k.empty() || h.empty()) return "no key or content hash: written by an older cumulo";
    if (k != to_hex(key)) return "written for another key (" + k + ")";
    if (h != to_hex(content_hash(g))) return "its content is not what was written (a damaged file)";
    return {};
}

} // namespace

DeepShadowMap build_dsm(const render::Volume& volume, const LightDesc& light, const DsmOptions& options)
{
    const auto t0 = std::chrono::steady_clock::now();
    DeepShadowMap dsm;
    dsm.kind = light.shadow;
    if (light.shadow == ShadowGrid::None) return dsm;
    if (!(options.dsm_step > 0.0) || options.dsm_step > 8.0) throw InputError("dsm step must be in (0, 8] voxels");
    const std::uint64_t key = dsm_key(volume, light, options);
    std::string path;
    if (!options.dsm_cache.empty()) {
        std::ostringstream name;
        name << "dsm_" << std::hex << key << ".vdb";
        path = (fs::path(options.dsm_cache) / name.str()).string();
        std::error_code ec;
        if (fs::exists(path, ec)) {
            std::string rejected;
            try {
                auto g = openvdb::gridPtrCast<openvdb::FloatGrid>(io::read_vdb_grid(path, "dsm"));
                rejected = g ? cache_entry_problem(*g, key) : "no float grid 'dsm'";
                if (rejected.empty()) {
                    dsm.grid = g;
                    dsm.kind = light.shadow;
                    finish(dsm, volume, light);
                    dsm.key = key;
                    dsm.from_cache = true;
                    dsm.cache_path = path;
                    dsm.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
                    return dsm;
                }
            } catch (const std::exception& e) {
                rejected = std::string("unreadable: ") + e.what();
            }
            // Not used: rebuilt and overwritten below.
            dsm.cache_rejected = rejected;
        }
    }
    const std::string rejected = dsm.cache_rejected;
    dsm =
        light.shadow == ShadowGrid::Frustum ? build_frustum(volume, light, options) : build_box(volume, light, options);
    if (soft_shadow(light)) soften(dsm, volume, light, options);
    dsm.grid->setName("dsm");
    dsm.grid->insertMeta("cumulo_light", openvdb::StringMetadata(light.name));
    dsm.grid->insertMeta("cumulo_shadow", openvdb::StringMetadata(to_string(light.shadow)));
    finish(dsm, volume, light);
    dsm.key = key;
    dsm.cache_rejected = rejected;
    if (!path.empty()) {
        std::error_code ec;
        fs::create_directories(options.dsm_cache, ec);
        dsm.grid->insertMeta("cumulo_dsm_key", openvdb::StringMetadata(to_hex(key)));
        dsm.grid->insertMeta("cumulo_dsm_hash", openvdb::StringMetadata(to_hex(content_hash(*dsm.grid))));
        io::write_vdb(path, {dsm.grid});
        dsm.cache_path = path;
    }
    dsm.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return dsm;
}

} // namespace cumulo::light
