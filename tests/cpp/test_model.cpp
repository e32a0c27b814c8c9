/// @file test_model.cpp
/// @brief The modelling steps: mesh → level set (closed and open meshes),
///        sphere clusters, rebuild, displacement, advection, fog, determinism
///        across thread counts, and the checks on bad input.
///
/// Grids are small (40–80 voxels across) so the whole binary stays fast.

#include "cumulo/error.h"
#include "cumulo/io/vdb_file.h"
#include "cumulo/model/advect.h"
#include "cumulo/model/displace.h"
#include "cumulo/model/level_set.h"
#include "cumulo/grid_hash.h"
#include "cumulo/memory.h"
#include "cumulo/model/mesh.h"
#include "cumulo/model/primitives.h"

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

namespace {

// ---- helpers ----------------------------------------------------------------

/// Trilinear sample at a world point. (The grid-based sampler: an
/// accessor-based one must not be built from a temporary accessor, it keeps
/// a pointer to it.)
float sample(const FloatGrid& g, const Vec3d& w)
{
    const openvdb::tools::GridSampler<FloatGrid, openvdb::tools::BoxSampler> s(g);
    return s.wsSample(w);
}

double voxel(const FloatGrid& g) { return g.voxelSize().x(); }

const Mesh& kitten()
{
    static const Mesh m = read_mesh(CUMULO_SHARED_DATA "/meshes/kitten_genus1.ply");
    return m;
}

const Mesh& bunny()
{
    static const Mesh m = read_mesh(CUMULO_SHARED_DATA "/meshes/bunny_res2_ascii.ply");
    return m;
}

double longest_side(const Mesh& m)
{
    auto [lo, hi] = m.bounds();
    return std::max({hi.x() - lo.x(), hi.y() - lo.y(), hi.z() - lo.z()});
}

struct Tri {
    Vec3d a, b, c;
};

std::vector<Tri> triangles_of(const Mesh& m)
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
std::vector<Vec3d> vertex_normals(const Mesh& m)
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

double signed_volume(const Mesh& m)
{
    double v = 0.0;
    for (const Tri& t : triangles_of(m)) v += t.a.dot(t.b.cross(t.c)) / 6.0;
    return v;
}

/// Number of triangles the ray p + t·d (t > 0) crosses (Möller–Trumbore).
int ray_crossings(const std::vector<Tri>& tris, const Vec3d& p, const Vec3d& d)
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

double distance_to_mesh(const std::vector<Tri>& tris, const Vec3d& p)
{
    double best = std::numeric_limits<double>::max();
    Vec3d uvw;
    for (const Tri& t : tris)
        best = std::min(best, (openvdb::math::closestPointOnTriangleToPoint(t.a, t.b, t.c, p, uvw) - p).lengthSqr());
    return std::sqrt(best);
}

/// |∇φ| by central differences (index space / voxel size) at active voxels
/// with |φ| < @a band_voxels voxels whose six neighbours are active.
std::vector<double> gradient_norms(const FloatGrid& g, double band_voxels)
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

double mean(const std::vector<double>& v)
{
    double s = 0.0;
    for (double x : v) s += x;
    return v.empty() ? 0.0 : s / double(v.size());
}

double fraction_within(const std::vector<double>& v, double target, double tol)
{
    size_t n = 0;
    for (double x : v) n += std::fabs(x - target) <= tol;
    return v.empty() ? 0.0 : double(n) / double(v.size());
}

/// Points of the zero surface (volumeToMesh vertices).
std::vector<Vec3d> zero_surface_points(const FloatGrid& g)
{
    std::vector<openvdb::Vec3s> pts;
    std::vector<openvdb::Vec3I> tris;
    std::vector<openvdb::Vec4I> quads;
    openvdb::tools::volumeToMesh(g, pts, tris, quads, 0.0, 0.0);
    return std::vector<Vec3d>(pts.begin(), pts.end());
}

/// Voxels (tiles counted by size) with φ < 0: the enclosed volume in voxels.
double interior_voxels(const FloatGrid& g)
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

double sphere_sdf(const Vec3d& p) { return (p - kCenter).length() - kRadius; }

FloatGrid::Ptr sphere(double half_width = 3.0)
{
    SphereCluster c;
    c.spheres = {{kCenter, kRadius}};
    c.flatten_base = false;
    return sphere_cluster_level_set(c, kVs, half_width);
}

NoiseLayer noise_layer(float amplitude, float offset, std::uint64_t seed = 7)
{
    NoiseLayer L;
    L.fractal.octaves = 2.f;
    L.fractal.frequency = 1.5f;
    L.amplitude = amplitude;
    L.offset = offset;
    L.seed = seed;
    return L;
}

Advection advection(float strength)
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

} // namespace

// ---- mesh → level set --------------------------------------------------------

TEST_F(Model, ClosedKittenConvertsDirectlyWithCorrectSigns)
{
    const Mesh& m = kitten();
    const double vs = longest_side(m) / 60.0;
    MeshConversion rep;
    auto g = mesh_to_level_set(m, vs, 3.0, -1.0, &rep);
    ASSERT_TRUE(g);
    EXPECT_EQ(rep.method, "meshToLevelSet");
    EXPECT_TRUE(rep.closed);
    EXPECT_EQ(rep.boundary_edges, 0u);
    EXPECT_EQ(rep.closing_radius, 0.0);
    EXPECT_EQ(g->getGridClass(), openvdb::GRID_LEVEL_SET);
    EXPECT_NEAR(voxel(*g), vs, 1e-12);

    // Far outside the bounds: outside.
    auto [lo, hi] = m.bounds();
    const Vec3d ext = hi - lo;
    for (int c = 0; c < 8; ++c) {
        const Vec3d corner((c & 1) ? hi.x() : lo.x(), (c & 2) ? hi.y() : lo.y(), (c & 4) ? hi.z() : lo.z());
        const Vec3d dir = corner - (lo + hi) * 0.5;
        EXPECT_GT(sample(*g, corner + dir * 0.2), 0.f);
        EXPECT_GT(sample(*g, corner + dir * 50.0), 0.f);
    }
    for (int a = 0; a < 3; ++a) {
        Vec3d p = (lo + hi) * 0.5, q = p;
        p[a] = hi[a] + 0.1 * ext[a];
        q[a] = lo[a] - 0.1 * ext[a];
        EXPECT_GT(sample(*g, p), 0.f);
        EXPECT_GT(sample(*g, q), 0.f);
    }

    // Along vertex normals: 2 voxels in is inside, 2 voxels out is outside.
    const auto normals = vertex_normals(m);
    const double orient = signed_volume(m) > 0.0 ? 1.0 : -1.0;
    size_t in_ok = 0, out_ok = 0, n = 0;
    for (size_t i = 0; i < m.points.size(); ++i) {
        if (normals[i].lengthSqr() == 0.0) continue;
        const Vec3d p(m.points[i]), nrm = normals[i] * orient;
        ++n;
        in_ok += sample(*g, p - nrm * (2.0 * vs)) < 0.f;
        out_ok += sample(*g, p + nrm * (2.0 * vs)) > 0.f;
    }
    ASSERT_GT(n, 10000u);
    EXPECT_GE(double(in_ok) / n, 0.97) << in_ok << " of " << n;
    EXPECT_GE(double(out_ok) / n, 0.97) << out_ok << " of " << n;

    // Random points in the box, classified by brute-force ray parity (three
    // directions that must agree): φ has the same sign wherever the point is
    // more than 1.5 voxels from the surface, and |φ| ≈ the distance there.
    const auto tris = triangles_of(m);
    const Vec3d dirs[3] = {Vec3d(0.5773, 0.5774, 0.5775).unitSafe(), Vec3d(-0.3, 0.81, -0.5).unitSafe(),
                           Vec3d(0.1, -0.2, 0.97).unitSafe()};
    std::mt19937 rng(2024);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    int checked = 0, inside = 0, wrong = 0, far_off = 0;
    for (int i = 0; i < 600; ++i) {
        const Vec3d p(lo.x() + u(rng) * ext.x(), lo.y() + u(rng) * ext.y(), lo.z() + u(rng) * ext.z());
        const int c0 = ray_crossings(tris, p, dirs[0]) & 1;
        if ((ray_crossings(tris, p, dirs[1]) & 1) != c0 || (ray_crossings(tris, p, dirs[2]) & 1) != c0) continue;
        const double dist = distance_to_mesh(tris, p);
        if (dist < 1.5 * vs) continue;
        ++checked;
        inside += c0;
        const float phi = sample(*g, p);
        if ((phi < 0.f) != bool(c0)) {
            if (++wrong <= 5)
                ADD_FAILURE() << "sign wrong at " << p << ": phi " << phi << ", parity " << c0 << ", distance " << dist;
        }
        // In the band the value is the distance (within a voxel).
        if (dist < 2.5 * vs && std::fabs(std::fabs(phi) - dist) > vs) ++far_off;
    }
    EXPECT_GT(checked, 400);
    EXPECT_GT(inside, 30) << "too few interior samples to mean anything";
    EXPECT_EQ(wrong, 0);
    EXPECT_EQ(far_off, 0);
}

TEST_F(Model, ForcedClosingRadiusUsesMorphologicalClosing)
{
    const Mesh& m = bunny();
    const double vs = longest_side(m) / 40.0;
    MeshConversion rep;
    auto g = mesh_to_level_set(m, vs, 3.0, 3.0 * vs, &rep);
    EXPECT_EQ(rep.method, "closing");
    EXPECT_DOUBLE_EQ(rep.closing_radius, 3.0 * vs);
    // No leak: far outside is outside, the middle of the body inside.
    auto [lo, hi] = m.bounds();
    const openvdb::FloatGrid::ConstAccessor acc = g->getConstAccessor();
    openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> s(acc, g->transform());
    EXPECT_GT(s.wsSample(lo - (hi - lo) * 0.2), 0.f);
    EXPECT_GT(s.wsSample(hi + (hi - lo) * 0.2), 0.f);
}

TEST_F(Model, OpenBunnyIsClosedWithoutLeaking)
{
    const Mesh& m = bunny();
    const double vs = longest_side(m) / 60.0;
    MeshConversion rep;
    auto g = mesh_to_level_set(m, vs, 3.0, -1.0, &rep);
    ASSERT_TRUE(g);
    // Holes are capped by fans; no morphological closing is needed.
    EXPECT_EQ(rep.method, "capped");
    EXPECT_FALSE(rep.closed);
    EXPECT_GT(rep.boundary_edges, 0u);
    EXPECT_GT(rep.holes, 0u);
    EXPECT_EQ(rep.closing_radius, 0.0);
    EXPECT_EQ(g->getGridClass(), openvdb::GRID_LEVEL_SET);

    // No leak: the corners of the padded bounds (and far beyond) are outside.
    auto [lo, hi] = m.bounds();
    const Vec3d pad = (hi - lo) * 0.1 + Vec3d(2.0 * vs);
    const Vec3d plo = lo - pad, phi_ = hi + pad;
    for (int c = 0; c < 8; ++c) {
        const Vec3d corner((c & 1) ? phi_.x() : plo.x(), (c & 2) ? phi_.y() : plo.y(), (c & 4) ? phi_.z() : plo.z());
        EXPECT_GT(sample(*g, corner), 0.f) << corner;
        EXPECT_GT(sample(*g, corner + (corner - (lo + hi) * 0.5) * 10.0), 0.f);
    }

    // The centroid region is inside.
    Vec3d centroid(0.0);
    for (const auto& p : m.points) centroid += Vec3d(p);
    centroid /= double(m.points.size());
    for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
            for (int dz = -1; dz <= 1; ++dz) {
                const Vec3d p = centroid + Vec3d(dx, dy, dz) * (2.0 * vs);
                EXPECT_LT(sample(*g, p), 0.f) << p;
            }

    // Slightly outside the scanned surface along the vertex normals: outside.
    const auto normals = vertex_normals(m);
    double orient_sum = 0.0;
    for (size_t i = 0; i < m.points.size(); ++i) orient_sum += normals[i].dot(Vec3d(m.points[i]) - centroid);
    const double orient = orient_sum > 0.0 ? 1.0 : -1.0;
    size_t out_ok = 0, in_ok = 0, near = 0, n = 0;
    for (size_t i = 0; i < m.points.size(); ++i) {
        if (normals[i].lengthSqr() == 0.0) continue;
        const Vec3d p(m.points[i]), nrm = normals[i] * orient;
        ++n;
        out_ok += sample(*g, p + nrm * (2.0 * vs)) > 0.f;
        in_ok += sample(*g, p - nrm * (2.0 * vs)) < 0.f;
        near += std::fabs(sample(*g, p)) < 1.5 * vs;
    }
    ASSERT_GT(n, 8000u);
    EXPECT_GE(double(out_ok) / n, 0.95) << out_ok << " of " << n;
    EXPECT_GE(double(in_ok) / n, 0.95) << in_ok << " of " << n;
    // The surface is the scan's within about a voxel (except near the caps).
    EXPECT_GE(double(near) / n, 0.9) << near << " of " << n;

    // Away from the holes (more than 2r from any boundary vertex) nothing is
    // capped: the level set passes within about a voxel of the scan there
    // (level_set.h: "elsewhere the surface is the original within about a voxel").
    std::map<std::pair<openvdb::Index32, openvdb::Index32>, int> uses;
    for (const auto& t : m.triangles)
        for (int k = 0; k < 3; ++k) {
            const openvdb::Index32 a = t[k], b = t[(k + 1) % 3];
            ++uses[{std::min(a, b), std::max(a, b)}];
        }
    std::vector<Vec3d> rim;
    for (const auto& [e, count] : uses)
        if (count == 1) {
            rim.push_back(Vec3d(m.points[e.first]));
            rim.push_back(Vec3d(m.points[e.second]));
        }
    ASSERT_FALSE(rim.empty());
    size_t away = 0, away_close = 0;
    for (const auto& p3 : m.points) {
        const Vec3d p(p3);
        double d = std::numeric_limits<double>::max();
        for (const Vec3d& b : rim) d = std::min(d, (b - p).lengthSqr());
        if (std::sqrt(d) <= 2.0 * rep.closing_radius) continue;
        ++away;
        away_close += std::fabs(sample(*g, p)) < 1.5 * vs;
    }
    ASSERT_GT(away, 1000u);
    EXPECT_GE(double(away_close) / away, 0.95)
        << away_close << " of " << away << " vertices far from the holes lie within 1.5 voxels of the surface";
}

TEST_F(Model, ClosingRadiusForcesClosingOnAClosedMesh)
{
    const Mesh& m = kitten();
    const double vs = longest_side(m) / 40.0;
    MeshConversion rep;
    auto g = mesh_to_level_set(m, vs, 3.0, 2.0 * vs, &rep);
    EXPECT_EQ(rep.method, "closing");
    EXPECT_DOUBLE_EQ(rep.closing_radius, 2.0 * vs);
    auto [lo, hi] = m.bounds();
    EXPECT_GT(sample(*g, hi + (hi - lo) * 0.1), 0.f);
    EXPECT_GT(interior_voxels(*g), 100.0);
}

// ---- sphere clusters ---------------------------------------------------------

TEST_F(Model, SingleSphereMatchesItsDistanceInTheBand)
{
    auto g = sphere();
    EXPECT_EQ(g->getGridClass(), openvdb::GRID_LEVEL_SET);
    EXPECT_EQ(g->getName(), "surface");
    EXPECT_NEAR(voxel(*g), kVs, 1e-7);
    size_t n = 0;
    double worst = 0.0;
    for (auto it = g->cbeginValueOn(); it; ++it) {
        const Vec3d w = g->transform().indexToWorld(it.getCoord());
        worst = std::max(worst, std::fabs(double(*it) - sphere_sdf(w)));
        ++n;
    }
    EXPECT_GT(n, 10000u);
    EXPECT_LT(worst, kVs) << "worst |φ − (|x−c|−r)| over " << n << " band voxels";
    // Band of ±3 voxels, inside negative, outside positive.
    EXPECT_NEAR(g->background(), 3.0 * kVs, 1e-6);
    EXPECT_LT(sample(*g, kCenter), 0.f);
    EXPECT_GT(sample(*g, kCenter + Vec3d(0.0, 1.5, 0.0)), 0.f);
    EXPECT_LT(sample(*g, kCenter + Vec3d(0.0, -0.9, 0.0)), 0.f);  // no base cut
}

TEST_F(Model, SphereClusterKeepsTheRequestedVoxelSize)
{
    // Grids made at one voxel size, from a mesh or from spheres, share one
    // transform (and so line up voxel for voxel, and hash alike when equal).
    SphereCluster c;
    c.spheres = {{kCenter, kRadius}};
    for (double vs : {0.04, 0.1, 1.0 / 30.0}) {
        auto g = sphere_cluster_level_set(c, vs);
        EXPECT_DOUBLE_EQ(voxel(*g), vs) << "asked for " << vs;
        EXPECT_TRUE(g->transform() == *openvdb::math::Transform::createLinearTransform(vs)) << vs;
    }
}

TEST_F(Model, FlattenedBaseRemovesEverythingBelowIt)
{
    SphereCluster c;
    c.spheres = {{{0.0, 0.4, 0.0}, 1.0}, {{0.8, 0.1, 0.3}, 0.6}};
    c.base_height = 0.05;
    c.flatten_base = true;
    auto g = sphere_cluster_level_set(c, kVs);
    const double vs = voxel(*g);
    // Every voxel a voxel and a half below the base is outside.
    size_t below = 0;
    for (auto it = g->cbeginValueAll(); it; ++it) {
        const Vec3d w = g->transform().indexToWorld(it.getCoord());
        if (w.y() < c.base_height - 1.5 * vs) {
            ++below;
            ASSERT_GT(*it, 0.f) << "below the base at " << w;
        }
    }
    EXPECT_GT(below, 100u);
    // Points inside the spheres but under the base are outside; above it, inside.
    EXPECT_GT(sample(*g, Vec3d(0.0, -0.3, 0.0)), 0.f);
    EXPECT_GT(sample(*g, Vec3d(0.8, -0.2, 0.3)), 0.f);
    EXPECT_LT(sample(*g, Vec3d(0.0, 0.3, 0.0)), 0.f);
    EXPECT_LT(sample(*g, Vec3d(0.8, 0.3, 0.3)), 0.f);
    // The base is a plane: φ ≈ base_height − y just under and above it, near the axis.
    EXPECT_NEAR(sample(*g, Vec3d(0.0, c.base_height + 2.0 * vs, 0.0)), -2.0 * vs, 0.5 * vs);
    EXPECT_NEAR(sample(*g, Vec3d(0.0, c.base_height - 2.0 * vs, 0.0)), 2.0 * vs, 0.5 * vs);
    // Without flattening the same cluster goes below the base.
    c.flatten_base = false;
    auto full = sphere_cluster_level_set(c, kVs);
    EXPECT_LT(sample(*full, Vec3d(0.0, -0.3, 0.0)), 0.f);
    // Bounds follow the cut.
    EXPECT_NEAR(c.bounds().first.y(), -0.6, 1e-12);
    c.flatten_base = true;
    EXPECT_NEAR(c.bounds().first.y(), c.base_height, 1e-12);
}

TEST_F(Model, DefaultCloudIsAFlatBottomedSolid)
{
    const SphereCluster c = default_cloud();
    EXPECT_EQ(c.spheres.size(), 8u);
    auto [lo, hi] = c.bounds();
    EXPECT_NEAR(lo.y(), 0.0, 1e-12);
    EXPECT_NEAR(hi.x() - lo.x(), 9.5, 0.3);
    auto g = sphere_cluster_level_set(c, (hi.x() - lo.x()) / 60.0);
    EXPECT_LT(sample(*g, Vec3d(0.0, 1.0, 0.0)), 0.f);
    EXPECT_GT(sample(*g, Vec3d(0.0, -0.3, 0.0)), 0.f);
}

// ---- rebuild -----------------------------------------------------------------

/// The sphere with its values scaled by a positive, varying factor: the same
/// zero surface, |∇φ| far from 1; named "distorted", with a "note".
FloatGrid::Ptr distorted_sphere()
{
    auto distorted = sphere();
    for (auto it = distorted->beginValueOn(); it; ++it) {
        const Vec3d w = distorted->transform().indexToWorld(it.getCoord());
        it.setValue(float(*it * (1.6 + 0.6 * std::sin(2.3 * w.x() + 1.1 * w.y()))));
    }
    distorted->insertMeta("note", openvdb::StringMetadata("kept"));
    distorted->setName("distorted");
    return distorted;
}

TEST_F(Model, RebuildRestoresUnitGradient)
{
    // A sphere whose values are scaled by a positive, varying factor: same
    // zero surface, |∇φ| far from 1.
    auto distorted = distorted_sphere();
    const auto before = gradient_norms(*distorted, 2.0);
    ASSERT_GT(before.size(), 1000u);
    ASSERT_GT(std::fabs(mean(before) - 1.0), 0.3) << "the precondition: a field that is not an SDF";

    auto rebuilt = rebuild(*distorted, 3.0, 3.0);
    const auto after = gradient_norms(*rebuilt, 2.0);
    ASSERT_GT(after.size(), 1000u);
    EXPECT_NEAR(mean(after), 1.0, 0.05);
    EXPECT_GE(fraction_within(after, 1.0, 0.2), 0.95);
    // Same zero surface, name, class, metadata; a 3-voxel band.
    for (const Vec3d& p : zero_surface_points(*rebuilt)) ASSERT_LT(std::fabs(sphere_sdf(p)), kVs);
    EXPECT_EQ(rebuilt->getName(), "distorted");
    EXPECT_EQ(rebuilt->getGridClass(), openvdb::GRID_LEVEL_SET);
    auto note = rebuilt->getMetadata<openvdb::StringMetadata>("note");
    ASSERT_TRUE(note);
    EXPECT_EQ(note->value(), "kept");
    EXPECT_NEAR(rebuilt->background(), 3.0 * kVs, 1e-6);

    // Asymmetric band and an isovalue: the surface moves out by the isovalue.
    auto wide = rebuild(*rebuilt, 5.0, 2.0, 0.1);
    EXPECT_NEAR(wide->background(), 5.0 * kVs, 1e-6);
    for (const Vec3d& p : zero_surface_points(*wide)) ASSERT_NEAR(sphere_sdf(p), 0.1, kVs);

    // Resampled to another voxel size: same surface, new transform.
    auto coarse = rebuild(*rebuilt, 3.0, 3.0, 0.0, 0.06);
    EXPECT_NEAR(voxel(*coarse), 0.06, 1e-12);
    EXPECT_NEAR(coarse->background(), 3.0 * 0.06, 1e-6);
    for (const Vec3d& p : zero_surface_points(*coarse)) ASSERT_LT(std::fabs(sphere_sdf(p)), 0.06);
    const auto coarse_norms = gradient_norms(*coarse, 2.0);
    EXPECT_NEAR(mean(coarse_norms), 1.0, 0.05);
}

TEST_F(Model, RedistanceRestoresUnitGradientAndKeepsTheSurface)
{
    // The same distorted sphere as above: redistance() (fast sweeping, no
    // mesh) must give a signed distance field of the same zero surface.
    auto distorted = distorted_sphere();
    auto fixed = redistance(*distorted, 3.0, 3.0);
    const auto norms = gradient_norms(*fixed, 2.0);
    ASSERT_GT(norms.size(), 1000u);
    EXPECT_NEAR(mean(norms), 1.0, 0.05);
    EXPECT_GE(fraction_within(norms, 1.0, 0.2), 0.95);
    for (const Vec3d& p : zero_surface_points(*fixed)) ASSERT_LT(std::fabs(sphere_sdf(p)), 0.25 * kVs);
    // The values are distances: against the analytic sphere within 0.15
    // voxel over the whole band (measured 0.08; levelSetRebuild: 0.66 at the
    // band's edge), and the band is the one asked for.
    double worst = 0.0;
    size_t n = 0;
    for (auto it = fixed->cbeginValueOn(); it; ++it, ++n) {
        const Vec3d w = fixed->transform().indexToWorld(it.getCoord());
        worst = std::max(worst, std::fabs(double(*it) - sphere_sdf(w)));
        ASSERT_LT(std::fabs(*it), 3.0 * kVs + 1e-6);
    }
    EXPECT_LT(worst, 0.15 * kVs);
    const auto reference = rebuild(*distorted, 3.0, 3.0);
    EXPECT_NEAR(double(n), double(reference->activeVoxelCount()), 0.02 * double(n));
    EXPECT_EQ(fixed->getName(), "distorted");
    EXPECT_EQ(fixed->getGridClass(), openvdb::GRID_LEVEL_SET);
    ASSERT_TRUE(fixed->getMetadata<openvdb::StringMetadata>("note"));
    EXPECT_NEAR(fixed->background(), 3.0 * kVs, 1e-6);
    EXPECT_LT(sample(*fixed, Vec3d(0.0)), 0.f) << "the inside stays inside";
    EXPECT_GT(sample(*fixed, Vec3d(0.0, 0.0, 10.0)), 0.f);
}

TEST_F(Model, WidenedBandIsADistanceFieldAndKeepsTheNarrowBand)
{
    // widen_band solves the far band on a grid twice as coarse: against the
    // analytic sphere within 0.4 voxel on average and 1 voxel at worst
    // (measured 0.26 / 0.67; the fine fast sweep: 0.12 / 0.33), the input's
    // own values kept where it had them, the band the one asked for.
    auto s = sphere();
    auto w = widen_band(*s, 20.0, 4.0);
    double worst = 0.0, sum = 0.0, lo = 0.0, hi = 0.0;
    size_t n = 0;
    auto in = s->getConstAccessor();
    for (auto it = w->cbeginValueOn(); it; ++it, ++n) {
        const Vec3d p = w->transform().indexToWorld(it.getCoord());
        const double e = std::fabs(double(*it) - sphere_sdf(p));
        worst = std::max(worst, e);
        sum += e;
        lo = std::min(lo, double(*it));
        hi = std::max(hi, double(*it));
        float v;
        if (in.probeValue(it.getCoord(), v)) ASSERT_EQ(v, *it);
    }
    EXPECT_LT(sum / double(n), 0.4 * kVs);
    EXPECT_LT(worst, 1.0 * kVs);
    EXPECT_GT(hi, 19.0 * kVs);
    EXPECT_LT(hi, 20.0 * kVs);
    EXPECT_LT(lo, -3.0 * kVs);
    EXPECT_GT(lo, -4.0 * kVs);
    EXPECT_NEAR(w->background(), 20.0 * kVs, 1e-6);
    EXPECT_LT(sample(*w, kCenter), 0.f) << "the inside stays inside";
    EXPECT_GT(sample(*w, kCenter + Vec3d(0.0, 0.0, 2.0)), 0.f);
    // Every voxel within the band of the sphere is there.
    size_t missing = 0;
    const openvdb::CoordBBox box = w->evalActiveVoxelBoundingBox();
    auto acc = w->getConstAccessor();
    for (auto c = box.begin(); c; ++c) {
        const double d = sphere_sdf(w->transform().indexToWorld(*c));
        if (d < 18.5 * kVs && d > -2.5 * kVs && !acc.isValueOn(*c)) ++missing;
    }
    EXPECT_EQ(missing, 0u);
}

TEST_F(Model, DisplacedSurfaceIsASignedDistanceField)
{
    NoiseLayer L = noise_layer(0.3f, 0.05f);
    L.fractal.octaves = 3.f;
    auto displaced = displace(*sphere(), L);
    auto rebuilt = rebuild(*displaced, 3.0, 3.0);
    for (const FloatGrid* g : {displaced.get(), rebuilt.get()}) {
        const auto norms = gradient_norms(*g, 1.5);
        ASSERT_GT(norms.size(), 1000u);
        EXPECT_NEAR(mean(norms), 1.0, 0.05);
        EXPECT_GE(fraction_within(norms, 1.0, 0.2), 0.95);
    }
}

// ---- displacement ------------------------------------------------------------

TEST_F(Model, ZeroLayerLeavesTheSurfaceUnchanged)
{
    auto s = sphere();
    auto d = displace(*s, noise_layer(0.f, 0.f));
    EXPECT_EQ(d->getGridClass(), openvdb::GRID_LEVEL_SET);
    EXPECT_NEAR(d->background(), s->background(), 1e-6);
    size_t n = 0;
    double worst = 0.0, sum = 0.0;
    for (auto it = s->cbeginValueOn(); it; ++it) {
        if (std::fabs(*it) > 2.0 * kVs) continue;
        const Vec3d w = s->transform().indexToWorld(it.getCoord());
        const double diff = std::fabs(double(sample(*d, w)) - double(*it));
        worst = std::max(worst, diff);
        sum += diff;
        ++n;
    }
    ASSERT_GT(n, 5000u);
    EXPECT_LT(worst, kVs);
    EXPECT_LT(sum / n, 0.1 * kVs);
    for (const Vec3d& p : zero_surface_points(*d)) ASSERT_LT(std::fabs(sphere_sdf(p)), kVs);
}

TEST_F(Model, DisplacedSurfaceLiesBetweenOffsetAndOffsetPlusAmplitude)
{
  // 0.25: a band of 13 voxels, swept on the grid; 0.8: 27, widened on the
  // coarse grid (widen_band).
    for (const float A : {0.25f, 0.8f}) {
        SCOPED_TRACE(A);
        const float O = 0.1f;
        auto d = displace(*sphere(), noise_layer(A, O));
        const auto pts = zero_surface_points(*d);
        ASSERT_GT(pts.size(), 1000u);
        double lo = 1e9, hi = -1e9;
        size_t bad = 0;
        for (const Vec3d& p : pts) {
            const double phi0 = sphere_sdf(p);
            lo = std::min(lo, phi0);
            hi = std::max(hi, phi0);
            if (phi0 < O - kVs || phi0 > A + O + kVs) ++bad;
        }
        EXPECT_EQ(bad, 0u) << "original φ on the new surface ranges over [" << lo << ", " << hi << "], allowed ["
                           << O - kVs << ", " << A + O + kVs << "]";
    // The noise really displaces (not just the offset): a wide spread.
        EXPECT_GT(hi - lo, 0.4 * A) << lo << " .. " << hi;
    // The displacement at each point is D read on the original surface:
    // compare with LayerDisplacement at the closest point of the sphere.
        const LayerDisplacement D(noise_layer(A, O), nullptr);
        size_t close = 0;
        for (const Vec3d& p : pts) {
            const Vec3d cpt = kCenter + (p - kCenter).unitSafe() * kRadius;
            const float x[3] = {float(cpt.x()), float(cpt.y()), float(cpt.z())};
            close += std::fabs(sphere_sdf(p) - D(x)) < kVs;
        }
        EXPECT_GE(double(close) / pts.size(), 0.9);
    }
}

TEST_F(Model, ChainedLayersMatchLayersOneAtATime)
{
    // displace(..., next) hands the next layer the band it needs instead of
    // a narrow one; the next layer then skips its own widening. The cloud
    // must be the same: zero surfaces within a fifth of a voxel on average.
    const NoiseLayer A = noise_layer(0.3f, 0.05f);
    NoiseLayer B = noise_layer(0.15f, 0.f, 8);
    B.fractal.frequency = 3.f;
    B.billow = 0.8f;
    B.scale = 0.2f;
    auto chained_first = displace(*sphere(), A, nullptr, 3.0, &B);
    const Band need = layer_band(LayerDisplacement(B, &A), kVs, 3.0);
    EXPECT_NEAR(chained_first->background(), need.exterior * kVs, 1e-6) << "the band B needs";
    auto chained = displace(*chained_first, B, &A);
    auto single = displace(*displace(*sphere(), A), B, &A);
    EXPECT_NEAR(chained->background(), 3.0 * kVs, 1e-6);
    openvdb::tools::GridSampler<FloatGrid, openvdb::tools::BoxSampler> at(*single);
    double sum = 0.0;
    size_t n = 0, far = 0;
    for (const Vec3d& p : zero_surface_points(*chained)) {
        const double e = std::fabs(at.wsSample(p));
        sum += e;
        far += e > kVs;
        ++n;
    }
    ASSERT_GT(n, 1000u);
    EXPECT_LT(sum / double(n), 0.2 * kVs);
    EXPECT_LT(double(far), 0.01 * double(n));
}

TEST_F(Model, NegativeOffsetErodes)
{
    const float O = -0.2f;
    auto d = displace(*sphere(), noise_layer(0.f, O));
    const auto pts = zero_surface_points(*d);
    ASSERT_GT(pts.size(), 500u);
    for (const Vec3d& p : pts) ASSERT_NEAR(sphere_sdf(p), O, kVs);
    EXPECT_LT(sample(*d, kCenter), 0.f);
    EXPECT_GT(sample(*d, kCenter + Vec3d(0.9, 0.0, 0.0)), 0.f);
    EXPECT_GT(sample(*d, kCenter + Vec3d(0.0, 0.0, -0.9)), 0.f);
    EXPECT_LT(sample(*d, kCenter + Vec3d(0.7, 0.0, 0.0)), 0.f);
    EXPECT_LT(interior_voxels(*d), 0.7 * interior_voxels(*sphere()));  // (0.8)^3 ≈ 0.51
}

TEST_F(Model, LayerDisplacementFollowsTheFormula)
{
    NoiseLayer first = noise_layer(0.4f, 0.05f, 3);
    first.gamma = 0.5f;
    NoiseLayer second = noise_layer(0.2f, 0.f, 4);
    second.fractal.frequency = 4.f;
    second.billow = 2.f;
    second.scale = 0.2f;
    const LayerDisplacement D1(first, nullptr), D2(second, &first);
    const auto n1 = make_noise(first), n2 = make_noise(second);
    std::mt19937 rng(9);
    std::uniform_real_distribution<float> u(-2.f, 2.f);
    for (int i = 0; i < 2000; ++i) {
        const float x[3] = {u(rng), u(rng), u(rng)};
        const double N1 = 0.4 * std::pow(std::fabs(double(n1.eval(x))), 0.5);
        ASSERT_NEAR(D1(x), 0.05 + N1, 1e-5);
        ASSERT_GE(D1(x), 0.05f);
        ASSERT_LE(D1(x), 0.45f + 1e-6f);
        const double m = std::min(1.0, N1 / 0.2);
        ASSERT_NEAR(D2(x), 0.2 * std::fabs(double(n2.eval(x))) * m * m, 1e-5);
    }
}

// ---- advection ---------------------------------------------------------------

TEST_F(Model, VelocityIsDivergenceFree)
{
    const CurlNoiseVelocity v = make_velocity(advection(1.f));
    EXPECT_NEAR(v.norm, 1.0 / (1.0 * 0.8), 1e-6);
    std::mt19937 rng(5);
    std::uniform_real_distribution<float> u(-2.f, 2.f);
    const float h = 2e-3f;
    double sum_div = 0.0, sum_grad = 0.0, sum_lap = 0.0, sum_ggrad = 0.0, sum_speed = 0.0;
    const int N = 2000;
    for (int i = 0; i < N; ++i) {
        const float x[3] = {u(rng), u(rng), u(rng)};
        double J[3][3], H[3][3];
        for (int a = 0; a < 3; ++a) {
            float xp[3] = {x[0], x[1], x[2]}, xm[3] = {x[0], x[1], x[2]};
            xp[a] += h;
            xm[a] -= h;
            const double step = double(xp[a]) - double(xm[a]);
            float vp[3], vm[3], gp[3], gm[3];
            v.eval(xp, vp);
            v.eval(xm, vm);
            v.a.eval(xp, gp);  // control: ∇a is not solenoidal
            v.a.eval(xm, gm);
            for (int c = 0; c < 3; ++c) {
                J[c][a] = (double(vp[c]) - double(vm[c])) / step;
                H[c][a] = (double(gp[c]) - double(gm[c])) / step;
            }
        }
        double fro = 0.0, hfro = 0.0;
        for (int c = 0; c < 3; ++c)
            for (int a = 0; a < 3; ++a) {
                fro += J[c][a] * J[c][a];
                hfro += H[c][a] * H[c][a];
            }
        sum_div += std::fabs(J[0][0] + J[1][1] + J[2][2]);
        sum_grad += std::sqrt(fro);
        sum_lap += std::fabs(H[0][0] + H[1][1] + H[2][2]);
        sum_ggrad += std::sqrt(hfro);
        float w[3];
        v.eval(x, w);
        sum_speed += std::sqrt(double(w[0]) * w[0] + double(w[1]) * w[1] + double(w[2]) * w[2]);
    }
    EXPECT_GT(sum_grad / N, 0.1) << "the velocity field barely varies";
    EXPECT_LT(sum_div / sum_grad, 0.02) << "mean |div v| " << sum_div / N << ", mean |∇v| " << sum_grad / N;
    // The same estimator sees the divergence of a gradient field.
    EXPECT_GT(sum_lap / sum_ggrad, 0.1);
    // |v| ~ strength, whatever the frequencies.
    EXPECT_GT(sum_speed / N, 0.1);
    EXPECT_LT(sum_speed / N, 5.0);
}

TEST_F(Model, RampMaskGoesFromZeroToUnmasked)
{
    Advection adv = advection(1.f);
    const CurlNoiseVelocity plain = make_velocity(adv);
    adv.masked = true;
    adv.mask_from = Vec3d(0.0, -1.0, 0.0);
    adv.mask_to = Vec3d(0.0, 1.0, 0.0);
    const CurlNoiseVelocity masked = make_velocity(adv);
    EXPECT_TRUE(masked.masked);
    std::mt19937 rng(6);
    std::uniform_real_distribution<float> u(-2.f, 2.f);
    double nonzero = 0.0;
    for (int i = 0; i < 500; ++i) {
        const float px = u(rng), pz = u(rng);
        for (float y : {-1.f, -1.5f, 1.f, 1.5f, 0.f}) {
            const float x[3] = {px, y, pz};
            float vm[3], vp[3];
            masked.eval(x, vm);
            plain.eval(x, vp);
            const float expect_scale = y <= -1.f ? 0.f : (y >= 1.f ? 1.f : 0.5f);
            EXPECT_FLOAT_EQ(masked.mask(x), expect_scale);
            for (int c = 0; c < 3; ++c) ASSERT_NEAR(vm[c], expect_scale * vp[c], 1e-6f * (1.f + std::fabs(vp[c])));
            if (y == 1.f) nonzero += std::fabs(vp[0]) + std::fabs(vp[1]) + std::fabs(vp[2]);
        }
    }
    EXPECT_GT(nonzero, 1.0);
    // Exactly at mask_from: zero; exactly at mask_to: the unmasked velocity.
    const float A[3] = {0.f, -1.f, 0.f}, B[3] = {0.f, 1.f, 0.f};
    float va[3], vb[3], pb[3];
    masked.eval(A, va);
    masked.eval(B, vb);
    plain.eval(B, pb);
    for (int c = 0; c < 3; ++c) {
        EXPECT_EQ(va[c], 0.f);
        EXPECT_FLOAT_EQ(vb[c], pb[c]);
    }
    // Coincident ends are refused.
    adv.mask_to = adv.mask_from;
    EXPECT_THROW(make_velocity(adv), cumulo::InputError);
}

TEST_F(Model, MaskedAdvectionMovesTheMaskedInEndMore)
{
    auto s = sphere(6.0);
    Advection adv = advection(0.15f);
    adv.masked = true;
    adv.mask_from = kCenter + Vec3d(0.0, -1.0, 0.0);
    adv.mask_to = kCenter + Vec3d(0.0, 1.0, 0.0);
    auto a = advect(*s, adv, 6.0);
    ASSERT_TRUE(a);
    EXPECT_EQ(a->getName(), s->getName());
    EXPECT_EQ(a->getGridClass(), openvdb::GRID_LEVEL_SET);
    double change_a = 0.0, change_b = 0.0;
    size_t na = 0, nb = 0;
    for (auto it = s->cbeginValueOn(); it; ++it) {
        if (std::fabs(*it) > 1.5 * kVs) continue;
        const Vec3d w = s->transform().indexToWorld(it.getCoord());
        const double dy = w.y() - kCenter.y();
        const double diff = std::fabs(double(sample(*a, w)) - double(*it));
        if (dy < -0.75) {
            change_a += diff;
            ++na;
        }
        if (dy > 0.75) {
            change_b += diff;
            ++nb;
        }
    }
    ASSERT_GT(na, 200u);
    ASSERT_GT(nb, 200u);
    change_a /= na;
    change_b /= nb;
    EXPECT_GT(change_b, 0.25 * kVs) << "the masked-in end barely moved";
    EXPECT_GT(change_b, 3.0 * change_a) << "A end " << change_a << ", B end " << change_b;
}

TEST_F(Model, AdvectionPreservesVolumeAndMovesTheSurface)
{
    auto s = sphere(6.0);
    auto a = advect(*s, advection(0.2f), 6.0);
    const double v0 = interior_voxels(*s), v1 = interior_voxels(*a);
    EXPECT_NEAR(v1 / v0, 1.0, 0.03) << v0 << " → " << v1;
    double change = 0.0;
    size_t n = 0;
    for (auto it = s->cbeginValueOn(); it; ++it) {
        if (std::fabs(*it) > 1.5 * kVs) continue;
        change += std::fabs(double(sample(*a, s->transform().indexToWorld(it.getCoord()))) - double(*it));
        ++n;
    }
    EXPECT_GT(change / n, 0.5 * kVs);
    // Still a clean signed distance field.
    const auto norms = gradient_norms(*a, 1.5);
    EXPECT_NEAR(mean(norms), 1.0, 0.05);
}

TEST_F(Model, ZeroStrengthOrTimeReturnsTheSameContent)
{
    auto s = sphere();
    const auto h = content_hash(*s);
    auto a = advect(*s, advection(0.f));
    EXPECT_EQ(content_hash(*a), h);
    EXPECT_NE(a.get(), s.get());
    Advection adv = advection(0.5f);
    adv.time = 0.f;
    EXPECT_EQ(content_hash(*advect(*s, adv)), h);
    // ... and a real advection does change it.
    EXPECT_NE(content_hash(*advect(*s, advection(0.1f))), h);
}

// ---- fog ---------------------------------------------------------------------

TEST_F(Model, FogRisesLinearlyOverTheFalloff)
{
    auto s = sphere();
    for (double falloff : {0.2, 0.4}) {
        SCOPED_TRACE(falloff);
        auto fog = fog_from_level_set(*s, falloff);
        EXPECT_EQ(fog->getName(), "density");
        EXPECT_EQ(fog->getGridClass(), openvdb::GRID_FOG_VOLUME);
        EXPECT_EQ(fog->background(), 0.f);
        size_t below = 0, above = 0, n = 0;
        float lo = 0.f, hi = 0.f;
        for (auto it = fog->cbeginValueAll(); it; ++it, ++n) {
            below += *it < 0.f;
            above += *it > 1.f;
            lo = std::min(lo, *it);
            hi = std::max(hi, *it);
        }
        EXPECT_EQ(below, 0u) << "min " << lo;
        EXPECT_EQ(above, 0u) << above << " of " << n << " values above 1, max " << hi;
        std::mt19937 rng(12);
        std::normal_distribution<double> nd;
        for (int i = 0; i < 100; ++i) {
            const Vec3d dir = Vec3d(nd(rng), nd(rng), nd(rng)).unitSafe();
            auto at_depth = [&](double d) { return kCenter + dir * (kRadius - d); };
            // Outside (beyond the trilinear stencil's reach of the surface): 0.
            EXPECT_EQ(sample(*fog, at_depth(-2.0 * kVs)), 0.f);
            EXPECT_EQ(sample(*fog, at_depth(-1.0)), 0.f);
            // Over the falloff: depth / falloff.
            for (double t : {0.2, 0.4, 0.6, 0.8}) {
                const double d = t * falloff;
                EXPECT_NEAR(sample(*fog, at_depth(d)), t, 0.06) << "depth " << d;
            }
            // Deeper than the falloff (with the whole stencil): 1.
            EXPECT_NEAR(sample(*fog, at_depth(falloff + 2.0 * kVs)), 1.f, 1e-5);
            EXPECT_NEAR(sample(*fog, at_depth(0.6)), 1.f, 1e-6);
        }
        EXPECT_EQ(sample(*fog, kCenter), 1.f);
    }
    EXPECT_THROW(fog_from_level_set(*s, 0.0), cumulo::InputError);
    EXPECT_THROW(fog_from_level_set(*s, -1.0), cumulo::InputError);
    EXPECT_THROW(fog_from_level_set(*s, std::nan("")), cumulo::InputError);
}

// ---- determinism -------------------------------------------------------------

TEST_F(Model, ResultsDoNotDependOnThreadCount)
{
    auto s = sphere();
    NoiseLayer L = noise_layer(0.2f, 0.05f);
    NoiseLayer L2 = noise_layer(0.1f, 0.f, 8);
    L2.fractal.frequency = 4.f;
    L2.billow = 1.f;
    L2.scale = 0.1f;
    const Mesh& k = kitten();
    const double kvs = longest_side(k) / 50.0;
    const double bvs = longest_side(bunny()) / 40.0;

    NoiseLayer wide = noise_layer(0.8f, 0.f, 9);  // a band of 24 voxels: widen_band's coarse grid
    struct Hashes {
        std::uint64_t d1, d2, wide, adv, kit, bun;
    };
    auto run = [&](int threads) {
        tbb::global_control limit(tbb::global_control::max_allowed_parallelism, size_t(threads));
        Hashes h;
        auto d1 = displace(*s, L);
        h.d1 = content_hash(*d1);
        h.d2 = content_hash(*displace(*d1, L2, &L));
        // Chained: the output carries the band layer L2 needs.
        h.wide = content_hash(*displace(*s, wide, nullptr, 3.0, &L2));
        h.adv = content_hash(*advect(*s, advection(0.2f)));
        h.kit = content_hash(*mesh_to_level_set(k, kvs));
        h.bun = content_hash(*mesh_to_level_set(bunny(), bvs));
        return h;
    };
    const Hashes one = run(1), two = run(2), again = run(2), four = run(4);
    for (const Hashes* h : {&two, &again, &four}) {
        EXPECT_EQ(h->d1, one.d1) << "displace";
        EXPECT_EQ(h->d2, one.d2) << "displace, second layer";
        EXPECT_EQ(h->wide, one.wide) << "displace, coarse widening, band for the next layer";
        EXPECT_EQ(h->adv, one.adv) << "advect";
        EXPECT_EQ(h->kit, one.kit) << "mesh_to_level_set (kitten)";
        EXPECT_EQ(h->bun, one.bun) << "mesh_to_level_set (bunny, closing)";
    }
    // The hash does see content: different steps give different hashes.
    EXPECT_NE(one.d1, one.d2);
    EXPECT_NE(one.d1, content_hash(*s));
}

TEST_F(Model, ContentHashSeesValuesStatesAndTransform)
{
    auto s = sphere();
    const auto h = content_hash(*s);
    EXPECT_EQ(content_hash(*s->deepCopy()), h);
    auto changed = s->deepCopy();
    const Coord c = s->cbeginValueOn().getCoord();
    changed->tree().setValue(c, changed->tree().getValue(c) + 1e-6f);
    EXPECT_NE(content_hash(*changed), h);
    auto off = s->deepCopy();
    off->tree().setValueOff(c);
    EXPECT_NE(content_hash(*off), h);
    auto moved = s->deepCopy();
    moved->setTransform(openvdb::math::Transform::createLinearTransform(kVs * 1.001));
    EXPECT_NE(content_hash(*moved), h);
}

// ---- bad input ---------------------------------------------------------------

TEST_F(Model, BadVoxelSizesAreInputErrors)
{
    const double inf = std::numeric_limits<double>::infinity();
    SphereCluster c;
    c.spheres = {{Vec3d(0.0), 1.0}};
    const Mesh& k = kitten();
    for (double v : {0.0, -1.0, std::nan(""), inf, -inf}) {
        SCOPED_TRACE(v);
        EXPECT_THROW(check_voxel_size(v, "voxel_size"), cumulo::InputError);
        EXPECT_THROW(sphere_cluster_level_set(c, v), cumulo::InputError);
        EXPECT_THROW(mesh_to_level_set(k, v), cumulo::InputError);
    }
    try {
        check_voxel_size(-1.0, "model.voxel_size");
        ADD_FAILURE() << "no exception";
    } catch (const cumulo::InputError& e) {
        EXPECT_NE(std::string(e.what()).find("model.voxel_size"), std::string::npos) << e.what();
    }
    EXPECT_NO_THROW(check_voxel_size(0.01, "voxel_size"));
    // Other bad cluster input.
    EXPECT_THROW(sphere_cluster_level_set(SphereCluster{}, 0.1), cumulo::InputError);
    SphereCluster bad = c;
    bad.spheres[0].radius = 0.0;
    EXPECT_THROW(sphere_cluster_level_set(bad, 0.1), cumulo::InputError);
    bad.spheres[0].radius = 1.0;
    bad.base_height = 5.0;  // removes everything
    EXPECT_THROW(sphere_cluster_level_set(bad, 0.1), cumulo::InputError);
    EXPECT_THROW(mesh_to_level_set(Mesh{}, 0.1), cumulo::InputError);
}

TEST_F(Model, CheckMemoryRefusesHugeAllocations)
{
    ASSERT_GT(available_memory_bytes(), 0.0);
    EXPECT_NO_THROW(check_memory(1024.0, "a tiny grid"));
    try {
        check_memory(1e18, "the test grid");
        ADD_FAILURE() << "no exception for 1e18 bytes";
    } catch (const cumulo::InputError& e) {
        const std::string msg = e.what();
        EXPECT_NE(msg.find("GiB"), std::string::npos) << msg;
        EXPECT_NE(msg.find("the test grid"), std::string::npos) << msg;
    }
    // The estimate grows with area and shrinks with voxel size.
    EXPECT_GT(estimate_band_bytes(2.0, 0.1, 6.0), estimate_band_bytes(1.0, 0.1, 6.0));
    EXPECT_NEAR(estimate_band_bytes(1.0, 0.05, 6.0) / estimate_band_bytes(1.0, 0.1, 6.0), 4.0, 1e-9);
    // A voxel size that would need far too much memory is refused before allocating.
    EXPECT_THROW(mesh_to_level_set(kitten(), longest_side(kitten()) / 900000.0), cumulo::InputError);
}

TEST_F(Model, ValidateRejectsNonsenseLayers)
{
    EXPECT_NO_THROW(validate(noise_layer(0.2f, 0.1f), "layer 1"));
    auto expect_rejected = [](const NoiseLayer& L, const char* what) {
        try {
            validate(L, "layer 3");
            ADD_FAILURE() << what << ": accepted";
        } catch (const cumulo::InputError& e) {
            EXPECT_NE(std::string(e.what()).find("layer 3"), std::string::npos) << e.what();
        } catch (const std::exception& e) {
            ADD_FAILURE() << what << ": wrong exception " << e.what();
        }
    };
    const float nan = std::nanf("");
    NoiseLayer L = noise_layer(0.2f, 0.f);
    L.gamma = 0.f;
    expect_rejected(L, "gamma 0");
    L = noise_layer(0.2f, 0.f);
    L.gamma = -1.f;
    expect_rejected(L, "gamma < 0");
    expect_rejected(noise_layer(-0.1f, 0.f), "negative amplitude");
    expect_rejected(noise_layer(nan, 0.f), "NaN amplitude");
    expect_rejected(noise_layer(0.1f, nan), "NaN offset");
    L = noise_layer(0.2f, 0.f);
    L.fractal.frequency = nan;
    expect_rejected(L, "NaN frequency");
    L = noise_layer(0.2f, 0.f);
    L.fractal.translate[1] = std::numeric_limits<float>::infinity();
    expect_rejected(L, "infinite translate");
    L = noise_layer(0.2f, 0.f);
    L.fractal.octaves = 17.f;
    expect_rejected(L, "17 octaves");
    L = noise_layer(0.2f, 0.f);
    L.scale = 0.f;
    expect_rejected(L, "scale 0");
    L = noise_layer(0.2f, 0.f);
    L.fractal.frequency = 0.f;
    expect_rejected(L, "frequency 0");
    // displace and advect validate too.
    auto s = sphere();
    EXPECT_THROW(displace(*s, noise_layer(-1.f, 0.f)), cumulo::InputError);
    Advection adv = advection(0.1f);
    adv.field_b.gamma = 0.f;
    EXPECT_THROW(advect(*s, adv), cumulo::InputError);
    adv = advection(-0.1f);
    EXPECT_THROW(make_velocity(adv), cumulo::InputError);
    adv = advection(0.1f);
    adv.time = nan;
    EXPECT_THROW(make_velocity(adv), cumulo::InputError);
}
