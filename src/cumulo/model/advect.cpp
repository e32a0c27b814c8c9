/// @file advect.cpp
/// @brief Advection of a level set by divergence-free noise (front tracking).
#include "cumulo/model/advect.h"
#include "cumulo/error.h"
#include "cumulo/model/level_set.h"

#include "cumulo/model/mesh.h"
#include "cumulo/noise/lanes.h"

#include <openvdb/tools/MeshToVolume.h>
#include <openvdb/tools/VolumeToMesh.h>

#include <openvdb/tree/LeafManager.h>
#include <tbb/parallel_for.h>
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
    // Front tracking: the zero surface is extracted (volumeToMesh), each of
    // its points follows the flow for `time` (RK2 substeps), and the level set
    // is rebuilt from the moved mesh (meshToLevelSet). A steady
    // divergence-free flow is a volume-preserving diffeomorphism, so the
    // moved mesh stays closed; meshToVolume tolerates the self-intersections
    // a coarse step might still make. Unlike a semi-Lagrangian backtrace, no
    // band as wide as the largest displacement is needed, and nothing is
    // resampled (no blur).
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
    // RK2, eight points at a time (the last batch's spare lanes repeat its
    // last point and are not written back).
    constexpr size_t W = noise::kLanes;
    tbb::parallel_for(tbb::blocked_range<size_t>(0, (mesh.points.size() + W - 1) / W, 128),
                      [&](const tbb::blocked_range<size_t>& r) {
                          alignas(32) float x[3][W], mid[3][W], v1[3][W], v2[3][W];
                          for (size_t c = r.begin(); c != r.end(); ++c) {
                              const size_t first = c * W, n = std::min(W, mesh.points.size() - first);
                              for (size_t l = 0; l < W; ++l)
                                  for (int a = 0; a < 3; ++a) x[a][l] = mesh.points[first + std::min(l, n - 1)][a];
                              for (int s = 0; s < steps; ++s) {
                                  velocity_lanes(vel, x[0], x[1], x[2], v1[0], v1[1], v1[2]);
                                  for (int a = 0; a < 3; ++a)
                                      for (size_t l = 0; l < W; ++l) mid[a][l] = x[a][l] + 0.5f * dt * v1[a][l];
                                  velocity_lanes(vel, mid[0], mid[1], mid[2], v2[0], v2[1], v2[2]);
                                  for (int a = 0; a < 3; ++a)
                                      for (size_t l = 0; l < W; ++l) x[a][l] += dt * v2[a][l];
                              }
                              for (size_t l = 0; l < n; ++l)
                                  mesh.points[first + l] = openvdb::Vec3s(x[0][l], x[1][l], x[2][l]);
                          }
                      });
    return as_level_set_of(openvdb::tools::meshToLevelSet<openvdb::FloatGrid>(
                               surface.transform(), mesh.points, mesh.triangles, mesh.quads, float(half_width)),
                           surface);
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
        for (int k = count; k % W != 0; ++k)
            for (int a = 0; a < 3; ++a) x[a][k] = x[a][count - 1];
        for (int k = 0; k < count; k += W)
            velocity_lanes(v, x[0] + k, x[1] + k, x[2] + k, u[0] + k, u[1] + k, u[2] + k);
        for (int k = 0; k < count; ++k) leaf.setValueOnly(idx[k], openvdb::Vec3s(u[0][k], u[1][k], u[2][k]));
    });
    out->setName(name);
    out->setVectorType(openvdb::VEC_CONTRAVARIANT_RELATIVE);
    return out;
}

} // namespace cumulo::model
