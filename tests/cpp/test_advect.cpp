/// @file test_advect.cpp
/// @brief advection: a divergence-free velocity, the ramp mask, volume kept, zero strength or time.

#include "model_fixtures.h"

#include <openvdb/tools/GridOperators.h>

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

TEST_F(Model, VelocityGridIsTheFlowOnTheDensitysVoxelsAndDivergenceFree)
{
    auto s = sphere(6.0);
    auto fog = fog_from_level_set(*s, 0.3);
    const Advection adv = advection(0.7f);
    auto vel = velocity_grid(*fog, adv, "velocity");
    EXPECT_EQ(vel->getName(), "velocity");
    EXPECT_EQ(vel->getVectorType(), openvdb::VEC_CONTRAVARIANT_RELATIVE);
    // Every active voxel of the density, each the flow at its centre.
    openvdb::FloatGrid dense_fog = *fog;
    dense_fog.tree().voxelizeActiveTiles();
    EXPECT_EQ(vel->activeVoxelCount(), dense_fog.activeVoxelCount());
    const CurlNoiseVelocity v = make_velocity(adv);
    int checked = 0;
    for (auto it = vel->cbeginValueOn(); it && checked < 200; ++it, ++checked) {
        const openvdb::Vec3d X = vel->transform().indexToWorld(it.getCoord());
        const float x[3] = {float(X.x()), float(X.y()), float(X.z())};
        float w[3];
        v.eval(x, w);
        for (int c = 0; c < 3; ++c) EXPECT_NEAR((*it)[c], w[c], 1e-6f);  // (the library and the test round apart)
    }
    // OpenVDB's own divergence of the grid (central differences) against
    // its gradient's size: ~0 for the steady curl-noise flow.
    auto div = openvdb::tools::divergence(*vel);
    double sd = 0.0, sg = 0.0;
    size_t n = 0;
    const auto acc = vel->getConstAccessor();
    const double h = 2.0 * vel->voxelSize()[0];
    for (auto it = div->cbeginValueOn(); it; ++it) {
        const openvdb::Coord c = it.getCoord();
        bool inner = true;  // all six neighbours active: central differences inside
        for (int a = 0; a < 3 && inner; ++a) {
            openvdb::Coord p = c, m = c;
            p[a] += 1;
            m[a] -= 1;
            inner = acc.isValueOn(p) && acc.isValueOn(m);
        }
        if (!inner) continue;
        double g = 0.0;
        for (int a = 0; a < 3; ++a) {
            openvdb::Coord p = c, m = c;
            p[a] += 1;
            m[a] -= 1;
            g += (acc.getValue(p) - acc.getValue(m)).lengthSqr() / (h * h);
        }
        sd += std::fabs(*it);
        sg += std::sqrt(g);
        ++n;
    }
    ASSERT_GT(n, 1000u);
    EXPECT_LT(sd / sg, 0.05) << "mean |div v| " << sd / n << ", mean |∇v| " << sg / n;
}

TEST_F(Model, LinearWindIsDivergenceFreeAndStretchesAlongTheWind)
{
    // A pure strain along x (stretch e^(ε t) along x, e^(−ε t / 2) across
    // and up): the curl noise off, so the sphere becomes an ellipsoid.
    Advection adv = advection(0.f);
    const double eps = std::log(2.0);
    adv.linear = openvdb::Mat3d::zero();
    adv.linear(0, 0) = eps;
    adv.linear(1, 1) = adv.linear(2, 2) = -0.5 * eps;
    adv.linear_origin = kCenter;
    const CurlNoiseVelocity v = make_velocity(adv);
    ASSERT_TRUE(v.linear);
    const float x[3] = {float(kCenter.x() + 1.0), float(kCenter.y() + 0.5), float(kCenter.z())};
    float w[3];
    v.eval(x, w);
    EXPECT_NEAR(w[0], eps * 1.0, 1e-5);
    EXPECT_NEAR(w[1], -0.5 * eps * 0.5, 1e-5);
    EXPECT_NEAR(w[2], 0.0, 1e-5);
    auto s = sphere();
    auto e = advect(*s, adv);
    // Volume kept (divergence-free), the ends moved to 2 and 1/√2 of the radius.
    EXPECT_NEAR(interior_voxels(*e) / interior_voxels(*s), 1.0, 0.03);
    EXPECT_LT(sample(*e, kCenter + Vec3d(1.9, 0, 0)), 0.f);
    EXPECT_GT(sample(*e, kCenter + Vec3d(2.1, 0, 0)), 0.f);
    EXPECT_LT(sample(*e, kCenter + Vec3d(0, 0.65, 0)), 0.f);
    EXPECT_GT(sample(*e, kCenter + Vec3d(0, 0.78, 0)), 0.f);
    EXPECT_GT(sample(*e, kCenter + Vec3d(0, 0, 0.78)), 0.f);
    // A shear is traceless too; a flow with a trace is refused.
    adv.linear = openvdb::Mat3d::zero();
    adv.linear(0, 1) = 0.3;
    EXPECT_NO_THROW(make_velocity(adv));
    adv.linear(0, 0) = 0.3;
    EXPECT_THROW(make_velocity(adv), cumulo::InputError);
    adv.linear(0, 0) = std::nan("");
    EXPECT_THROW(make_velocity(adv), cumulo::InputError);
}

TEST_F(Model, VelocityLanesAreBitIdenticalToEval)
{
    // Plain, masked, and with a linear wind: each lane is eval() bit for bit,
    // so batching cannot change a model.
    Advection plain = advection(0.7f), masked = plain, wind = plain;
    masked.masked = true;
    masked.mask_from = openvdb::Vec3d(0.0, 1.0, 0.0);
    masked.mask_to = openvdb::Vec3d(0.0, -1.0, 0.2);
    wind.linear = openvdb::Mat3d(0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1, 0.0);
    wind.linear_origin = openvdb::Vec3d(0.5, -0.2, 0.0);
    std::mt19937 rng(17);
    std::uniform_real_distribution<float> u(-3.f, 3.f);
    constexpr int W = cumulo::noise::kLanes;
    for (const Advection* adv : {&plain, &masked, &wind}) {
        const CurlNoiseVelocity v = make_velocity(*adv);
        size_t bad = 0;
        for (int batch = 0; batch < 1000; ++batch) {
            float x[W], y[W], z[W], vx[W], vy[W], vz[W];
            for (int l = 0; l < W; ++l) {
                x[l] = u(rng);
                y[l] = u(rng);
                z[l] = u(rng);
            }
            velocity_lanes(v, x, y, z, vx, vy, vz);
            for (int l = 0; l < W; ++l) {
                const float p[3] = {x[l], y[l], z[l]};
                float ref[3];
                v.eval(p, ref);
                bad += std::memcmp(&ref[0], &vx[l], 4) != 0 || std::memcmp(&ref[1], &vy[l], 4) != 0 ||
                    std::memcmp(&ref[2], &vz[l], 4) != 0;
            }
        }
        EXPECT_EQ(bad, 0u);
    }
}

TEST_F(Model, AdvectedSurfaceHoldsTheFrontMovedForwardAndItsVolume)
{
    // A bumpy surface (a noise layer on the sphere) in a strong flow (it moves
    // up to ~8 voxels). advect() reads the old level set at each voxel's
    // point traced back along the flow; an independent front tracker moves
    // the old zero surface's points forward: they must land on the new
    // surface. And the flow is divergence-free: the volume is kept. (Here
    // 0.05 voxel off at the median, 0.59 at the 99th percentile, volume
    // −0.06 %; meshToLevelSet of the moved mesh, which advect() used before:
    // 0.09, 1.0 and +1.5 %, filling the moved mesh's small self-overlaps.)
    auto bumpy = displace(*sphere(), noise_layer(0.12f, 0.f), nullptr, 3.0);
    Advection adv = advection(0.3f);
    adv.substeps = 8;
    auto moved = advect(*bumpy, adv, 3.0);
    EXPECT_NEAR(interior_voxels(*moved) / interior_voxels(*bumpy), 1.0, 0.005);

    std::vector<openvdb::Vec3s> points;
    std::vector<openvdb::Vec3I> triangles;
    std::vector<openvdb::Vec4I> quads;
    openvdb::tools::volumeToMesh(*bumpy, points, triangles, quads, 0.0, 0.0);
    ASSERT_GT(points.size(), 1000u);
    const CurlNoiseVelocity v = make_velocity(adv);
    const float dt = adv.time / float(adv.substeps);
    std::vector<double> off;  // |φ_new| at the moved points, voxels
    double travel = 0.0;
    for (size_t i = 0; i < points.size(); i += 5) {
        float x[3] = {points[i].x(), points[i].y(), points[i].z()};
        for (int s = 0; s < adv.substeps; ++s) {
            float v1[3], mid[3], v2[3];
            v.eval(x, v1);
            for (int a = 0; a < 3; ++a) mid[a] = x[a] + 0.5f * dt * v1[a];
            v.eval(mid, v2);
            for (int a = 0; a < 3; ++a) x[a] += dt * v2[a];
        }
        const Vec3d q(x[0], x[1], x[2]);
        travel = std::max(travel, (q - Vec3d(points[i])).length() / kVs);
        off.push_back(std::fabs(sample(*moved, q)) / kVs);
    }
    std::sort(off.begin(), off.end());
    EXPECT_GT(travel, 4.0);  // the flow did move the surface far
    EXPECT_LT(off[off.size() / 2], 0.1);
    EXPECT_LT(off[off.size() * 99 / 100], 0.75);
    // Still a clean signed distance field.
    EXPECT_NEAR(mean(gradient_norms(*moved, 1.5)), 1.0, 0.05);
}
