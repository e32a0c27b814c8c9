/// @file test_displace.cpp
/// @brief Cumulo displacement layers (eqs. 4.1–4.2): signed distance kept, bounds of the push, chaining, the formula, and bad layers.

#include "model_fixtures.h"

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
    EXPECT_LT(interior_voxels(*d), 0.7 * interior_voxels(*sphere())); // (0.8)^3 ≈ 0.51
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

TEST_F(Model, LayerDisplacementLanesAreBitIdentical)
{
    // With and without eq. 4.2's billow from a previous layer.
    const NoiseLayer first = noise_layer(0.4f, 0.05f), second = noise_layer(0.15f, 0.f);
    NoiseLayer billowed = second;
    billowed.billow = 0.8f;
    billowed.scale = 0.3f;
    const LayerDisplacement cases[] = {LayerDisplacement(first, nullptr), LayerDisplacement(billowed, &first)};
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> u(-2.f, 2.f);
    constexpr int W = cumulo::noise::kLanes;
    for (const LayerDisplacement& D : cases) {
        size_t bad = 0;
        for (int batch = 0; batch < 2000; ++batch) {
            float x[W], y[W], z[W], d[W];
            for (int l = 0; l < W; ++l) {
                x[l] = u(rng);
                y[l] = u(rng);
                z[l] = u(rng);
            }
            D.lanes(x, y, z, d);
            for (int l = 0; l < W; ++l) {
                const float p[3] = {x[l], y[l], z[l]}, ref = D(p);
                bad += std::memcmp(&ref, &d[l], 4) != 0;
            }
        }
        EXPECT_EQ(bad, 0u);
    }
}
