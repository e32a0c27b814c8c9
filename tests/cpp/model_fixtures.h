/// @file model_fixtures.h
/// @brief What the modelling tests share: the meshes of ../shared/data,
///        a sphere off the lattice, small noise layers and advections,
///        samplers and distance checks, the Model fixture.
///
/// Grids are small (40–80 voxels across) so the whole binary stays fast.
#pragma once

#include "cumulo/error.h"
#include "cumulo/io/vdb_file.h"
#include "cumulo/model/advect.h"
#include "cumulo/model/displace.h"
#include "cumulo/model/level_set.h"
#include "cumulo/grid_hash.h"
#include "cumulo/memory.h"
#include "cumulo/model/mesh.h"
#include "cumulo/model/primitives.h"
#include "cumulo/noise/lanes.h"

#include <gtest/gtest.h>

#include <openvdb/tools/FastSweeping.h>
#include <openvdb/math/Proximity.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/VolumeToMesh.h>

#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

using openvdb::Coord;
using openvdb::FloatGrid;
using openvdb::Vec3d;
using namespace cumulo::model;
using cumulo::available_memory_bytes;
using cumulo::check_memory;
using cumulo::content_hash;
using cumulo::parse_memory_size;

namespace model_test {

// ---- helpers ----------------------------------------------------------------

/// Trilinear sample at a world point. (The grid-based sampler: an
/// accessor-based one must not be built from a temporary accessor, it keeps
/// a pointer to it.)
inline float sample(const FloatGrid& g, const Vec3d& w)
{
    const openvdb::tools::GridSampler<FloatGrid, openvdb::tools::BoxSampler> s(g);
    return s.wsSample(w);
}

inline double voxel(const FloatGrid& g) { return g.voxelSize().x(); }

inline const Mesh& kitten()
{
    static const Mesh m = read_mesh(CUMULO_SHARED_DATA "/meshes/kitten_genus1.ply");
    return m;
}

inline const Mesh& bunny()
{
    static const Mesh m = read_mesh(CUMULO_SHARED_DATA "/meshes/bunny_res2_ascii.ply");
    return m;
}

inline double longest_side(const Mesh& m)
{
    auto [lo, hi] = m.bounds();
    return std::max({hi.x() - lo.x(), hi.y() - lo.y(), hi.z() - lo.z()});
}

struct Tri {
    Vec3d a, b, c;
};

inline std::vector<Tri> triangles_of(const Mesh& m)
{
    std::vector<Tri> t;
    auto P = [&](openvdb::Index32 i) { return Vec3d(m.points[i]); };
    for (const auto& f : m.triangles) t.push_back({P(f[0]), P(f[1]), P(f[2])});
    for (const auto& q : m.quads) {
        t.push_back({P(q[0]), P(q[1]), P(q[2])});
        t.push_back({P(q[0]), P(q[2]), P(q[3])});
    }
    return t;
}

/// Area-weighted vertex normals, unit length (zero for unused vertices).
inline std::vector<Vec3d> vertex_normals(const Mesh& m)
{
    std::vector<Vec3d> n(m.points.size(), Vec3d(0.0));
    auto add = [&](openvdb::Index32 a, openvdb::Index32 b, openvdb::Index32 c) {
        const Vec3d pa(m.points[a]), pb(m.points[b]), pc(m.points[c]);
        const Vec3d fn = (pb - pa).cross(pc - pa);  // length = 2·area
        n[a] += fn;
        n[b] += fn;
        n[c] += fn;
    };
    for (const auto& f : m.triangles) add(f[0], f[1], f[2]);
    for (const auto& q : m.quads) {
        add(q[0], q[1], q[2]);
        add(q[0], q[2], q[3]);
    }
    for (auto& v : n) {
        const double l = v.length();
        if (l > 0.0) v /= l;
    }
    return n;
}

inline double signed_volume(const Mesh& m)
{
    double v = 0.0;
    for (const Tri& t : triangles_of(m)) v += t.a.dot(t.b.cross(t.c)) / 6.0;
    return v;
}

/// Number of triangles the ray p + t·d (t > 0) crosses (Möller–Trumbore).
inline int ray_crossings(const std::vector<Tri>& tris, const Vec3d& p, const Vec3d& d)
{
    int n = 0;
    for (const Tri& t : tris) {
        const Vec3d e1 = t.b - t.a, e2 = t.c - t.a, h = d.cross(e2);
        const double det = e1.dot(h);
        if (std::fabs(det) < 1e-14) continue;
        const double inv = 1.0 / det;
        const Vec3d s = p - t.a;
        const double u = s.dot(h) * inv;
        if (u < 0.0 || u > 1.0) continue;
        const Vec3d q = s.cross(e1);
        const double v = d.dot(q) * inv;
        if (v < 0.0 || u + v > 1.0) continue;
        if (e2.dot(q) * inv > 0.0) ++n;
    }
    return n;
}

inline double distance_to_mesh(const std::vector<Tri>& tris, const Vec3d& p)
{
    double best = std::numeric_limits<double>::max();
    Vec3d uvw;
    for (const Tri& t : tris)
        best = std::min(best, (openvdb::math::closestPointOnTriangleToPoint(t.a, t.b, t.c, p, uvw) - p).lengthSqr());
    return std::sqrt(best);
}

/// |∇φ| by central differences (index space / voxel size) at active voxels
/// with |φ| < @a band_voxels voxels whose six neighbours are active.
inline std::vector<double> gradient_norms(const FloatGrid& g, double band_voxels)
{
    const double vs = voxel(g);
    auto acc = g.getConstAccessor();
    std::vector<double> out;
    for (auto it = g.cbeginValueOn(); it; ++it) {
        if (std::fabs(*it) >= band_voxels * vs) continue;
        const Coord c = it.getCoord();
        bool ok = true;
        double gr[3];
        for (int a = 0; a < 3 && ok; ++a) {
            Coord p = c, m = c;
            p[a] += 1;
            m[a] -= 1;
            ok = acc.isValueOn(p) && acc.isValueOn(m);
            gr[a] = (double(acc.getValue(p)) - double(acc.getValue(m))) / (2.0 * vs);
        }
        if (ok) out.push_back(std::sqrt(gr[0] * gr[0] + gr[1] * gr[1] + gr[2] * gr[2]));
    }
    return out;
}

inline double mean(const std::vector<double>& v)
{
    double s = 0.0;
    for (double x : v) s += x;
    return v.empty() ? 0.0 : s / double(v.size());
}

inline double fraction_within(const std::vector<double>& v, double target, double tol)
{
    size_t n = 0;
    for (double x : v) n += std::fabs(x - target) <= tol;
    return v.empty() ? 0.0 : double(n) / double(v.size());
}

/// Points of the zero surface (volumeToMesh vertices).
inline std::vector<Vec3d> zero_surface_points(const FloatGrid& g)
{
    std::vector<openvdb::Vec3s> pts;
    std::vector<openvdb::Vec3I> tris;
    std::vector<openvdb::Vec4I> quads;
    openvdb::tools::volumeToMesh(g, pts, tris, quads, 0.0, 0.0);
    return std::vector<Vec3d>(pts.begin(), pts.end());
}

/// Voxels (tiles counted by size) with φ < 0: the enclosed volume in voxels.
inline double interior_voxels(const FloatGrid& g)
{
    double n = 0.0;
    for (auto it = g.cbeginValueAll(); it; ++it)
        if (*it < 0.f) n += double(it.getVoxelCount());
    return n;
}

// A sphere off the lattice, 50 voxels across.
const Vec3d kCenter(0.11, -0.07, 0.23);
constexpr double kRadius = 1.0;
constexpr double kVs = 0.04;

inline double sphere_sdf(const Vec3d& p) { return (p - kCenter).length() - kRadius; }

inline FloatGrid::Ptr sphere(double half_width = 3.0)
{
    SphereCluster c;
    c.spheres = {{kCenter, kRadius}};
    c.flatten_base = false;
    return sphere_cluster_level_set(c, kVs, half_width);
}

inline NoiseLayer noise_layer(float amplitude, float offset, std::uint64_t seed = 7)
{
    NoiseLayer L;
    L.fractal.octaves = 2.f;
    L.fractal.frequency = 1.5f;
    L.amplitude = amplitude;
    L.offset = offset;
    L.seed = seed;
    return L;
}

inline Advection advection(float strength)
{
    Advection adv;
    adv.field_a.fractal.octaves = 2.f;
    adv.field_a.fractal.frequency = 1.f;
    adv.field_a.seed = 1;
    adv.field_b.fractal.octaves = 2.f;
    adv.field_b.fractal.frequency = 0.8f;
    adv.field_b.seed = 2;
    adv.strength = strength;
    adv.time = 1.f;
    return adv;
}

class Model : public ::testing::Test {
protected:
    static void SetUpTestSuite() { cumulo::io::initialize(); }
};

} // namespace model_test

using namespace model_test;
