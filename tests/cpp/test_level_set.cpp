/// @file test_level_set.cpp
/// @brief mesh → level set (closed and open meshes), sphere clusters, rebuild, redistance and the widened band, fog, and bad voxel sizes.

#include "model_fixtures.h"
#include "../../src/cumulo/model/fast_sweep.h"

#include <openvdb/tools/Composite.h>
#include <openvdb/tools/LevelSetSphere.h>
#include <openvdb/tools/Morphology.h>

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
    EXPECT_LT(sample(*g, kCenter + Vec3d(0.0, -0.9, 0.0)), 0.f); // no base cut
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

TEST_F(Model, FogRisesLinearlyOverTheFalloff)
{
    auto s = sphere();
    // 2 voxels: within the sphere's 3-voxel band, so the band is used as it
    // is; 0.2 and 0.4 widen it first.
    for (double falloff : {2.0 * kVs, 0.2, 0.4}) {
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
    bad.base_height = 5.0; // removes everything
    EXPECT_THROW(sphere_cluster_level_set(bad, 0.1), cumulo::InputError);
    EXPECT_THROW(mesh_to_level_set(Mesh{}, 0.1), cumulo::InputError);
}

TEST_F(Model, CutBelowLeavesAFlatBaseAndKeepsTheRest)
{
    auto s = sphere();
    const double base = kCenter.y() - 0.4; // through the sphere's lower part
    auto cut = cut_below(*s, base);
    EXPECT_EQ(cut->getName(), s->getName());
    EXPECT_EQ(cut->getGridClass(), openvdb::GRID_LEVEL_SET);
    // Below the plane: outside everywhere (a voxel and a half of slack).
    size_t below = 0;
    for (auto it = cut->cbeginValueAll(); it; ++it) {
        const Vec3d w = cut->transform().indexToWorld(it.getCoord());
        if (w.y() < base - 1.5 * kVs) {
            ++below;
            ASSERT_GT(*it, 0.f) << "inside below the base at " << w;
        }
    }
    EXPECT_GT(below, 100u);
    // The base is a plane: φ ≈ base − y just above it inside the sphere's section.
    for (double r : {0.0, 0.3, 0.6}) {
        const Vec3d p = kCenter + Vec3d(r, base - kCenter.y(), 0.0);
        EXPECT_NEAR(sample(*cut, p + Vec3d(0, 2 * kVs, 0)), -2.0 * kVs, 0.5 * kVs) << r;
        EXPECT_NEAR(sample(*cut, p - Vec3d(0, 2 * kVs, 0)), 2.0 * kVs, 0.5 * kVs) << r;
    }
    // Above the plane the sphere is untouched (its own distance).
    std::mt19937 rng(3);
    std::normal_distribution<double> nd;
    for (int i = 0; i < 200; ++i) {
        Vec3d dir = Vec3d(nd(rng), std::abs(nd(rng)), nd(rng)).unitSafe();
        const Vec3d p = kCenter + dir * (kRadius + 1.5 * kVs * (i % 3 - 1));
        EXPECT_NEAR(sample(*cut, p), sphere_sdf(p), 0.3 * kVs) << p;
    }
    // A plane under the whole sphere changes nothing; one above it leaves nothing.
    EXPECT_EQ(content_hash(*cut_below(*s, kCenter.y() - 2.0)), content_hash(*s));
    EXPECT_THROW(cut_below(*s, kCenter.y() + 2.0), cumulo::InputError);
    EXPECT_THROW(cut_below(*s, std::nan("")), cumulo::InputError);
}

TEST_F(Model, FogScaleScalesEveryValue)
{
    auto s = sphere();
    auto one = fog_from_level_set(*s, 0.3);
    auto tenth = fog_from_level_set(*s, 0.3, 0.1);
    std::mt19937 rng(4);
    std::uniform_real_distribution<double> u(-1.2, 1.2);
    for (int i = 0; i < 300; ++i) {
        const Vec3d p = kCenter + Vec3d(u(rng), u(rng), u(rng));
        EXPECT_NEAR(sample(*tenth, p), 0.1 * sample(*one, p), 1e-6) << p;
    }
    EXPECT_NEAR(sample(*tenth, kCenter), 0.1f, 1e-7);
    EXPECT_THROW(fog_from_level_set(*s, 0.3, 0.0), cumulo::InputError);
    EXPECT_THROW(fog_from_level_set(*s, 0.3, std::nan("")), cumulo::InputError);
}

TEST_F(Model, SmallPuffsAndLargeLobesMakeOneUnion)
{
    // Puffs under 12 voxels across go through OpenVDB's particle
    // rasterizer, larger lobes through CSG; the union is the same surface.
    SphereCluster c;
    c.flatten_base = false;
    c.spheres = {{{0.0, 0.0, 0.0}, 0.8}}; // 20 voxels: a lobe
    std::mt19937 rng(21);
    std::normal_distribution<double> nd;
    for (int i = 0; i < 40; ++i) {
        const Vec3d dir = Vec3d(nd(rng), nd(rng), nd(rng)).unitSafe();
        c.spheres.push_back({dir * 0.85, 0.12 + 0.1 * (i % 3)}); // 3-8 voxels: puffs
    }
    auto g = sphere_cluster_level_set(c, kVs);
    EXPECT_NEAR(voxel(*g), kVs, 1e-12);
    auto sdf = [&](const Vec3d& p) {
        double d = 1e9;
        for (const Sphere& s : c.spheres) d = std::min(d, (p - s.center).length() - s.radius);
        return d;
    };
    // Inside every sphere is inside; away from them, outside; just outside
    // the surface φ is the union's distance within a voxel (there min_i φ_i
    // is the exact distance; inside it is only a bound).
    int near = 0;
    for (int i = 0; i < 3000; ++i) {
        const Vec3d p(1.4 * (2 * (i % 17) / 16.0 - 1), 1.4 * (2 * ((i / 17) % 13) / 12.0 - 1),
                      1.4 * (2 * (i / 221) / 13.0 - 1));
        const double d = sdf(p);
        const float v = sample(*g, p);
        if (d < -2 * kVs) EXPECT_LT(v, 0.f) << p;
        if (d > 2 * kVs) EXPECT_GT(v, 0.f) << p;
        if (d > 0.0 && d < 1.5 * kVs) {
            ++near;
            EXPECT_NEAR(v, d, kVs) << p;
        }
    }
    EXPECT_GT(near, 20);
    for (size_t i = 1; i < c.spheres.size(); ++i) EXPECT_LT(sample(*g, c.spheres[i].center), 0.f) << i;
}

TEST_F(Model, SweepDistanceEqualsOpenVdbMaskSdfBitForBit)
{
    // fast_sweep.h re-reads OpenVDB's fast sweeping from leaf buffers: on a
    // bumpy two-sphere surface (a seed band of 1.5 voxels, a solve region 7
    // voxels out, so the sweeps cross leaves in every direction) every value,
    // the topology and the background equal maskSdf's.
    auto a = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(0.5f, openvdb::Vec3f(0.f), float(kVs), 1.5f);
    auto b = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(0.35f, openvdb::Vec3f(0.45f, 0.2f, -0.1f),
                                                                      float(kVs), 1.5f);
    openvdb::tools::csgUnion(*a, *b);
    const cumulo::noise::FractalNoise n = cumulo::model::make_noise(noise_layer(1.f, 0.f));
    for (auto it = a->tree().beginValueOn(); it; ++it) {
        const openvdb::Vec3d w = a->indexToWorld(it.getCoord());
        const float x[3] = {float(w.x()), float(w.y()), float(w.z())};
        it.setValue(*it + 0.3f * float(kVs) * n.eval(x));
    }
    openvdb::BoolGrid::Ptr solve = openvdb::BoolGrid::create(false);
    solve->setTransform(a->transform().copy());
    solve->tree().topologyUnion(a->tree());
    openvdb::tools::dilateActiveValues(solve->tree(), 7, openvdb::tools::NN_FACE_EDGE_VERTEX,
                                       openvdb::tools::IGNORE_TILES);
    const auto ours = cumulo::model::sweep_distance(*a, *solve);
    const auto theirs = openvdb::tools::maskSdf(*a, *solve);
    ASSERT_EQ(ours->activeVoxelCount(), theirs->activeVoxelCount());
    EXPECT_GT(ours->activeVoxelCount(), 4 * a->activeVoxelCount());
    EXPECT_EQ(ours->background(), theirs->background());
    size_t differ = 0, solved = 0;
    auto acc = theirs->getConstAccessor();
    for (auto it = ours->cbeginValueOn(); it; ++it) {
        float v;
        if (!acc.probeValue(it.getCoord(), v) || std::memcmp(&v, &*it, sizeof v) != 0) ++differ;
        solved += std::fabs(*it) > 2.f * float(kVs);
    }
    EXPECT_EQ(differ, 0u);
    EXPECT_GT(solved, size_t(a->activeVoxelCount())); // the sweep did reach far
}
