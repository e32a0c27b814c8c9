/// @file advect.cpp
/// @brief Advection of a level set by divergence-free noise (front tracking).
#include "cumulo/model/advect.h"
#include "cumulo/error.h"
#include "cumulo/model/level_set.h"

#include "cumulo/model/mesh.h"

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

float max_speed(const std::vector<openvdb::Vec3s>& points, const CurlNoiseVelocity& v)
{
    // max is order-independent: the same whatever the split.
    return tbb::parallel_reduce(
        tbb::blocked_range<size_t>(0, points.size(), 4096), 0.f,
        [&](const tbb::blocked_range<size_t>& r, float m) {
            for (size_t i = r.begin(); i != r.end(); ++i) {
                const float x[3] = {points[i].x(), points[i].y(), points[i].z()};
                float u[3];
                v.eval(x, u);
                m = std::max(m, std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]));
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
    tbb::parallel_for(tbb::blocked_range<size_t>(0, mesh.points.size(), 1024),
                      [&](const tbb::blocked_range<size_t>& r) {
                          for (size_t i = r.begin(); i != r.end(); ++i) {
                              float x[3] = {mesh.points[i].x(), mesh.points[i].y(), mesh.points[i].z()};
                              for (int s = 0; s < steps; ++s) {
                                  float v1[3], mid[3], v2[3];
                                  vel.eval(x, v1);
                                  for (int a = 0; a < 3; ++a) mid[a] = x[a] + 0.5f * dt * v1[a];
                                  vel.eval(mid, v2);
                                  for (int a = 0; a < 3; ++a) x[a] += dt * v2[a];
                              }
                              mesh.points[i] = openvdb::Vec3s(x[0], x[1], x[2]);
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
        for (auto it = leaf.beginValueOn(); it; ++it) {
            const openvdb::Vec3d X = xf.indexToWorld(it.getCoord());
            const float x[3] = {float(X.x()), float(X.y()), float(X.z())};
            float u[3];
            v.eval(x, u);
            it.setValue(openvdb::Vec3s(u[0], u[1], u[2]));
        }
    });
    out->setName(name);
    out->setVectorType(openvdb::VEC_CONTRAVARIANT_RELATIVE);
    return out;
}

} // namespace cumulo::model
