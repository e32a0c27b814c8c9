/// @file advect.cpp
/// @brief Advection of a level set by divergence-free noise (backward
///        characteristics at the moved front).
#include "cumulo/model/advect.h"
#include "cumulo/error.h"
#include "cumulo/model/level_set.h"

#include "cumulo/model/mesh.h"
#include "cumulo/noise/lanes.h"

#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tools/SignedFloodFill.h>
#include <openvdb/tools/VolumeToMesh.h>

#include <openvdb/tree/LeafManager.h>
#include <tbb/parallel_for.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_reduce.h>

#include <cmath>
#include <sstream>

namespace cumulo::model {

CurlNoiseVelocity make_velocity(const Advection& adv)
{
    validate(adv.field_a, "advection field a");
    validate(adv.field_b, "advection field b");
    if (!std::isfinite(adv.strength) || adv.strength < 0.f)
        throw InputError("advection: strength must be a finite number >= 0");
    if (!std::isfinite(adv.time) || adv.time < 0.f) throw InputError("advection: time must be a finite number >= 0");
    if (adv.substeps < 0 || adv.substeps > 1000) throw InputError("advection: substeps must be in [0, 1000]");
    CurlNoiseVelocity v;
    v.a = make_noise(adv.field_a);
    v.b = make_noise(adv.field_b);
    v.strength = adv.strength;
    v.norm = 1.f / (adv.field_a.fractal.frequency * adv.field_b.fractal.frequency);
    v.masked = adv.masked;
    if (adv.masked) {
        const openvdb::Vec3d d = adv.mask_to - adv.mask_from;
        const double l2 = d.lengthSqr();
        if (!(l2 > 0.0) || !std::isfinite(l2))
            throw InputError("advection: mask_from and mask_to must be two different points");
        for (int i = 0; i < 3; ++i) {
            v.from[i] = float(adv.mask_from[i]);
            v.axis[i] = float(d[i] / l2);
        }
    }
    double norm = 0.0, trace = 0.0;
    for (int i = 0; i < 3; ++i) {
        trace += adv.linear(i, i);
        for (int j = 0; j < 3; ++j) {
            if (!std::isfinite(adv.linear(i, j))) throw InputError("advection: the linear flow must be finite");
            norm = std::max(norm, std::abs(adv.linear(i, j)));
        }
    }
    if (!adv.linear_origin.isFinite()) throw InputError("advection: the linear flow's origin must be finite");
    if (std::abs(trace) > 1e-6 * norm)
        throw InputError("advection: the linear flow must be divergence-free (trace 0), got trace " +
                         std::to_string(trace));
    if (norm > 0.0) {
        v.linear = true;
        for (int i = 0; i < 3; ++i) {
            v.origin[i] = float(adv.linear_origin[i]);
            for (int j = 0; j < 3; ++j) v.L[3 * i + j] = float(adv.linear(i, j));
        }
    }
    return v;
}

void velocity_lanes(const CurlNoiseVelocity& v, const float* x, const float* y, const float* z, float* vx, float* vy,
                    float* vz)
{
    // eval()'s operations in its order, per lane.
    using noise::LaneF;
    using noise::load_lanes;
    alignas(32) float a[3][noise::kLanes], b[3][noise::kLanes], scratch[noise::kLanes];
    noise::fractal_lanes(v.a, x, y, z, scratch, a[0], a[1], a[2]);
    noise::fractal_lanes(v.b, x, y, z, scratch, b[0], b[1], b[2]);
    const LaneF X = load_lanes(x), Y = load_lanes(y), Z = load_lanes(z);
    LaneF s = noise::splat(v.strength * v.norm);
    if (v.masked) {
        const LaneF t = (X - v.from[0]) * v.axis[0] + (Y - v.from[1]) * v.axis[1] + (Z - v.from[2]) * v.axis[2];
        s = s * (t < 0.f ? LaneF{} : (t > 1.f ? noise::splat(1.f) : t));
    }
    const LaneF ga[3] = {load_lanes(a[0]), load_lanes(a[1]), load_lanes(a[2])};
    const LaneF gb[3] = {load_lanes(b[0]), load_lanes(b[1]), load_lanes(b[2])};
    LaneF out[3] = {s * (ga[1] * gb[2] - ga[2] * gb[1]), s * (ga[2] * gb[0] - ga[0] * gb[2]),
                    s * (ga[0] * gb[1] - ga[1] * gb[0])};
    if (v.linear) {
        const LaneF d[3] = {X - v.origin[0], Y - v.origin[1], Z - v.origin[2]};
        for (int i = 0; i < 3; ++i) out[i] += v.L[3 * i] * d[0] + v.L[3 * i + 1] * d[1] + v.L[3 * i + 2] * d[2];
    }
    noise::store_lanes(vx, out[0]);
    noise::store_lanes(vy, out[1]);
    noise::store_lanes(vz, out[2]);
}

float max_speed(const std::vector<openvdb::Vec3s>& points, const CurlNoiseVelocity& v)
{
    // max is order-independent: the same whatever the split.
    constexpr size_t W = noise::kLanes;
    return tbb::parallel_reduce(
        tbb::blocked_range<size_t>(0, (points.size() + W - 1) / W, 512), 0.f,
        [&](const tbb::blocked_range<size_t>& r, float m) {
            alignas(32) float x[3][W], u[3][W];
            for (size_t c = r.begin(); c != r.end(); ++c) {
                for (size_t l = 0; l < W; ++l) {
                    const openvdb::Vec3s& p = points[std::min(c * W + l, points.size() - 1)];
                    for (int a = 0; a < 3; ++a) x[a][l] = p[a];
                }
                velocity_lanes(v, x[0], x[1], x[2], u[0], u[1], u[2]);
                for (size_t l = 0; l < W; ++l)
                    m = std::max(m, std::sqrt(u[0][l] * u[0][l] + u[1][l] * u[1][l] + u[2][l] * u[2][l]));
            }
            return m;
        },
        [](float a, float b) { return std::max(a, b); });
}

openvdb::FloatGrid::Ptr advect(const openvdb::FloatGrid& surface, const Advection& adv, double half_width)
{
    const CurlNoiseVelocity vel = make_velocity(adv);
    if ((adv.strength == 0.f && !vel.linear) || adv.time == 0.f) return surface.deepCopy();
    // The advected level set is φ(Φ⁻¹(y)), Φ the flow's map over `time`
    // (a steady divergence-free flow: a volume-preserving diffeomorphism, so
    // the surface stays closed and nothing folds). Where to evaluate it
    // comes from the front: the zero surface (volumeToMesh) moved forward
    // along the flow (RK2 substeps) marks the voxels the new surface
    // crosses; at those and their neighbours each voxel's point is traced
    // back along the flow with the same substeps (backward characteristics,
    // Tessendorf & Pelfrey 2011) and the old level set read there
    // (trilinear, at the old surface: no band as wide as the displacement,
    // and a blur far below a voxel). The new zero crossing is then
    // redistanced (fast sweeping). Replaces meshToLevelSet of the moved
    // mesh, which cost ~75 % of the step (BENCHMARKS.md, modelling).
    Mesh mesh;
    openvdb::tools::volumeToMesh(surface, mesh.points, mesh.triangles, mesh.quads, 0.0, 0.0);
    if (mesh.points.empty()) return surface.deepCopy();

    // The fastest point of the surface (what moves) sets the substeps.
    const float vmax = max_speed(mesh.points, vel);
    int steps = adv.substeps;
    if (steps == 0) {
        // A substep moves at most a quarter of the finest base feature.
        const double fmax = std::max(adv.field_a.fractal.frequency, adv.field_b.fractal.frequency);
        steps = int(std::ceil(double(vmax) * adv.time * fmax * 4.0));
        steps = std::max(1, std::min(steps, 64));
    }
    const float dt = adv.time / float(steps);
    constexpr size_t W = noise::kLanes;
    // RK2 of kLanes points (x[0..2][lane]) over `steps` substeps of h
    // (h < 0: backward).
    auto trace = [&](float(*x)[W], float h) {
        alignas(32) float mid[3][W], v1[3][W], v2[3][W];
        for (int s = 0; s < steps; ++s) {
            velocity_lanes(vel, x[0], x[1], x[2], v1[0], v1[1], v1[2]);
            for (int a = 0; a < 3; ++a)
                for (size_t l = 0; l < W; ++l) mid[a][l] = x[a][l] + 0.5f * h * v1[a][l];
            velocity_lanes(vel, mid[0], mid[1], mid[2], v2[0], v2[1], v2[2]);
            for (int a = 0; a < 3; ++a)
                for (size_t l = 0; l < W; ++l) x[a][l] += h * v2[a][l];
        }
    };
    // 1. The front moved forward, eight points at a time (the last batch's
    //    spare lanes repeat its last point and are not written back).
    tbb::parallel_for(tbb::blocked_range<size_t>(0, (mesh.points.size() + W - 1) / W, 128),
                      [&](const tbb::blocked_range<size_t>& r) {
                          alignas(32) float x[3][W];
                          for (size_t c = r.begin(); c != r.end(); ++c) {
                              const size_t first = c * W, n = std::min(W, mesh.points.size() - first);
                              for (size_t l = 0; l < W; ++l)
                                  for (int a = 0; a < 3; ++a) x[a][l] = mesh.points[first + std::min(l, n - 1)][a];
                              trace(x, dt);
                              for (size_t l = 0; l < n; ++l)
                                  mesh.points[first + l] = openvdb::Vec3s(x[0][l], x[1][l], x[2][l]);
                          }
                      });
    // 2. The voxels the moved front crosses: each polygon sampled at under
    //    half a voxel (however the flow stretched it), then grown by two
    //    voxels (the crossing's neighbours, and room for the sampled point's
    //    rounding).
    const openvdb::math::Transform& xf = surface.transform();
    const size_t polygons = mesh.quads.size() + mesh.triangles.size();
    tbb::enumerable_thread_specific<openvdb::BoolTree> marks(openvdb::BoolTree(false));
    tbb::parallel_for(tbb::blocked_range<size_t>(0, polygons, 1024), [&](const tbb::blocked_range<size_t>& r) {
        openvdb::BoolTree& tree = marks.local();
        openvdb::tree::ValueAccessor<openvdb::BoolTree> acc(tree);
        for (size_t p = r.begin(); p != r.end(); ++p) {
            openvdb::Vec3d c[4];
            if (p < mesh.quads.size()) {
                for (int k = 0; k < 4; ++k) c[k] = xf.worldToIndex(mesh.points[mesh.quads[p][k]]);
            } else {
                const auto& t = mesh.triangles[p - mesh.quads.size()];
                for (int k = 0; k < 3; ++k) c[k] = xf.worldToIndex(mesh.points[t[k]]);
                c[3] = c[2];  // a quad with one edge collapsed
            }
            double edge = 0.0;
            for (int k = 0; k < 4; ++k) edge = std::max(edge, (c[(k + 1) % 4] - c[k]).length());
            edge = std::max(edge, std::max((c[2] - c[0]).length(), (c[3] - c[1]).length()));
            const int n = std::max(1, std::min(4096, int(std::ceil(2.0 * edge))));
            for (int i = 0; i <= n; ++i)
                for (int j = 0; j <= n; ++j) {
                    const double u = double(i) / n, v = double(j) / n;
                    const openvdb::Vec3d q = (1 - u) * ((1 - v) * c[0] + v * c[3]) + u * ((1 - v) * c[1] + v * c[2]);
                    acc.setValueOn(openvdb::Coord::round(q));
                }
        }
    });
    openvdb::BoolTree band(false);
    for (auto& t : marks) band.topologyUnion(t);
    dilate_ball(band, 2);

    // 3. φ(Φ⁻¹(y)) at those voxels: each leaf's voxels traced back eight at
    //    a time, the old level set read where they started.
    openvdb::FloatGrid::Ptr moved = openvdb::FloatGrid::create(surface.background());
    moved->setTransform(xf.copy());
    moved->tree().topologyUnion(band);
    openvdb::tree::LeafManager<openvdb::FloatTree> leaves(moved->tree());
    leaves.foreach([&](openvdb::FloatTree::LeafNodeType& leaf, size_t) {
        auto acc = surface.getConstAccessor();
        alignas(32) float x[3][W];
        openvdb::Index idx[W];
        size_t count = 0;
        auto flush = [&]() {
            for (size_t l = count; l < W; ++l)
                for (int a = 0; a < 3; ++a) x[a][l] = x[a][count - 1];
            trace(x, -dt);
            for (size_t l = 0; l < count; ++l) {
                const openvdb::Vec3d from = xf.worldToIndex(openvdb::Vec3d(x[0][l], x[1][l], x[2][l]));
                leaf.setValueOnly(idx[l], openvdb::tools::BoxSampler::sample(acc, from));
            }
            count = 0;
        };
        for (auto it = leaf.beginValueOn(); it; ++it) {
            const openvdb::Vec3d X = xf.indexToWorld(it.getCoord());
            for (int a = 0; a < 3; ++a) x[a][count] = float(X[a]);
            idx[count++] = it.pos();
            if (count == W) flush();
        }
        if (count > 0) flush();
    });
    // Inside and outside of the new band: its values' signs, flood-filled.
    openvdb::tools::signedFloodFill(moved->tree());
    moved->setGridClass(openvdb::GRID_LEVEL_SET);
    return as_level_set_of(redistance(*moved, half_width, half_width), surface);
}

openvdb::Vec3SGrid::Ptr velocity_grid(const openvdb::FloatGrid& density, const Advection& adv, const std::string& name)
{
    const CurlNoiseVelocity v = make_velocity(adv);
    auto out = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.f));
    out->setTransform(density.transform().copy());
    out->tree().topologyUnion(density.tree());
    out->tree().voxelizeActiveTiles();
    const openvdb::math::Transform& xf = out->transform();
    openvdb::tree::LeafManager<openvdb::Vec3STree> leaves(out->tree());
    leaves.foreach([&](openvdb::Vec3STree::LeafNodeType& leaf, size_t) {
        // The active voxels' positions, the flow at them eight at a time.
        using Leaf = openvdb::Vec3STree::LeafNodeType;
        constexpr int W = noise::kLanes;
        alignas(32) float x[3][Leaf::SIZE + W], u[3][Leaf::SIZE + W];
        openvdb::Index idx[Leaf::SIZE];
        int count = 0;
        for (auto it = leaf.beginValueOn(); it; ++it) {
            const openvdb::Vec3d X = xf.indexToWorld(it.getCoord());
            for (int a = 0; a < 3; ++a) x[a][count] = float(X[a]);
            idx[count++] = it.pos();
        }
        if (count == 0) return;
        const int padded = noise::pad_lanes(count, {x[0], x[1], x[2]});
        for (int k = 0; k < padded; k += W)
            velocity_lanes(v, x[0] + k, x[1] + k, x[2] + k, u[0] + k, u[1] + k, u[2] + k);
        for (int k = 0; k < count; ++k) leaf.setValueOnly(idx[k], openvdb::Vec3s(u[0][k], u[1][k], u[2][k]));
    });
    out->setName(name);
    out->setVectorType(openvdb::VEC_CONTRAVARIANT_RELATIVE);
    return out;
}

} // namespace cumulo::model
