/// @file test_phase.cpp
/// @brief Phase functions (render/phase_function.h) and the tables the
///        kernels read (kernels/phase.h): each normalised (∫ p dω = 1, so
///        ∫ table dω = 4π), the table equal to the function between its
///        entries, the Mie fit at REFERENCES.md's values, and a distant
///        light's disc averaging that keeps the energy and flattens the spike.

#include "cumulo/error.h"
#include "cumulo/render/kernels/phase.h"
#include "cumulo/render/phase_function.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

using namespace cumulo;
using namespace cumulo::render;

namespace {

PhaseDesc make(PhaseKind k, double g = 0.0, double g2 = -0.4, double w = 0.3, double d = 20.0)
{
    PhaseDesc p;
    p.kind = k;
    p.g = g;
    p.g2 = g2;
    p.w = w;
    p.droplet_um = d;
    return p;
}

/// ∫ p dω of a table (p·4π at s_i = i/(N−1), cos θ = 1 − 2s⁴): dω = 2π
/// d(cos θ) = 16π s³ ds, so ∫ p dω = ∫ table · 4 s³ ds (trapezoids; the
/// table is linear in s between entries).
double table_integral(const std::vector<float>& t)
{
    const int n = int(t.size());
    double sum = 0.0;
    for (int i = 0; i + 1 < n; ++i) {
        const double s0 = double(i) / (n - 1), s1 = double(i + 1) / (n - 1);
        // ∫ over [s0, s1] of the linear table × 4 s³, exactly (Simpson is exact to cubic; this is quartic:
        // use 4-point Gauss–Legendre).
        const double xs[4] = {-0.861136311594053, -0.339981043584856, 0.339981043584856, 0.861136311594053};
        const double ws[4] = {0.347854845137454, 0.652145154862546, 0.652145154862546, 0.347854845137454};
        for (int q = 0; q < 4; ++q) {
            const double u = 0.5 * (xs[q] + 1.0), s = s0 + (s1 - s0) * u;
            const double v = t[i] + (t[i + 1] - t[i]) * u;
            sum += 0.5 * ws[q] * (s1 - s0) * v * 4.0 * s * s * s;
        }
    }
    return sum;
}

} // namespace

TEST(Phase, MieFitMatchesTheReferenceValuesAt20um)
{
    const MieFit m = mie_fit(20.0);
    EXPECT_NEAR(m.g_hg, 0.9946, 1e-3);
    EXPECT_NEAR(m.g_d, 0.594, 1e-3);
    EXPECT_NEAR(m.alpha, 27.1, 0.05);
    EXPECT_NEAR(m.w_d, 0.498, 1e-3);
    EXPECT_THROW(mie_fit(4.0), InputError);
    EXPECT_THROW(mie_fit(60.0), InputError);
}

TEST(Phase, EveryTableIsNormalised)
{
    const PhaseDesc phases[] = {make(PhaseKind::HG, 0.8),           make(PhaseKind::HG, -0.5),
                                make(PhaseKind::Dual, 0.8),         make(PhaseKind::Mie, 0, 0, 0, 20.0),
                                make(PhaseKind::Mie, 0, 0, 0, 5.0), make(PhaseKind::Mie, 0, 0, 0, 50.0)};
    for (const PhaseDesc& p : phases)
        for (double angle : {0.0, 0.53, 2.0}) {
            const std::vector<float> t = phase_table(p, angle);
            ASSERT_EQ(int(t.size()), kPhaseTableSize);
            // Mie's spike (g_HG = 0.995: 1/(1 − g)² ≈ 3e4 times the mean) is the
            // hardest; the rest is normalised to a few 1e-5.
            EXPECT_NEAR(table_integral(t), 1.0, p.kind == PhaseKind::Mie ? 2e-3 : 5e-4)
                << to_string(p.kind) << " g " << p.g << " d " << p.droplet_um << " angle " << angle;
        }
}

TEST(Phase, TableEqualsTheFunctionBetweenEntries)
{
    const PhaseDesc phases[] = {make(PhaseKind::HG, 0.8), make(PhaseKind::Dual, 0.7, -0.4, 0.35), make(PhaseKind::Mie)};
    for (const PhaseDesc& p : phases) {
        const std::vector<float> t = phase_table(p, 0.0);
        const PhaseView v{t.data()};
        double worst = 0.0;
        for (int k = 0; k <= 2000; ++k) {
            const double theta = 0.02 + (M_PI - 0.02) * k / 2000.0;  // past Mie's spike
            const Vec3 wi{0, 0, 1}, wo{float(std::sin(theta)), 0, float(std::cos(theta))};
            const double want = phase_value(p, std::cos(theta));
            worst = std::max(worst, std::fabs(eval_phase(v, wi, wo) - want) / want);
        }
        EXPECT_LT(worst, 2e-3) << to_string(p.kind);
    }
}

TEST(Phase, IsotropicNeedsNoTable)
{
    EXPECT_TRUE(is_isotropic(make(PhaseKind::Isotropic, 0.7)));
    EXPECT_TRUE(is_isotropic(make(PhaseKind::HG, 0.0)));
    EXPECT_FALSE(is_isotropic(make(PhaseKind::Dual, 0.0)));
    EXPECT_EQ(eval_phase(PhaseView{}, Vec3{0, 0, 1}, Vec3{0, 0, 1}), 1.f);
    EXPECT_DOUBLE_EQ(phase_value(make(PhaseKind::HG, 0.0), 0.3), 1.0);
}

TEST(Phase, TheSunsDiscFlattensMiesSpikeAndKeepsItsEnergy)
{
    const PhaseDesc mie = make(PhaseKind::Mie);
    const std::vector<float> point = phase_table(mie, 0.0), sun = phase_table(mie, 0.53);
    // Forward, the disc's average: ∫_cap p dω / Ω over the cap of the sun's
    // angular radius δ (1D, fine), below the spike's peak.
    const double delta = 0.5 * 0.53 * M_PI / 180.0;
    double num = 0.0;
    const int n = 20000;
    for (int k = 0; k < n; ++k) {
        const double r = delta * (k + 0.5) / n;
        num += phase_value(mie, std::cos(r)) * std::sin(r) * delta / n;
    }
    const double cap_mean = num / (1.0 - std::cos(delta));
    EXPECT_NEAR(sun[0] / cap_mean, 1.0, 2e-3);
    EXPECT_LT(sun[0], 0.8f * point[0]);
    // ... the same as the function well outside the disc ...
    const int i10 = int(std::sqrt(std::sin(5.0 * M_PI / 180.0)) * (kPhaseTableSize - 1));  // θ = 10°
    EXPECT_NEAR(sun[i10] / point[i10], 1.0, 1e-3);
    // ... and the disc's average over the whole sphere is the phase's (1).
    EXPECT_NEAR(table_integral(sun), table_integral(point), 1e-3);
}

TEST(Phase, BadParametersNameTheField)
{
    auto message = [](const PhaseDesc& p) {
        try {
            validate_phase(p, "render setting");
        } catch (const InputError& e) {
            return std::string(e.what());
        }
        return std::string();
    };
    EXPECT_EQ(message(make(PhaseKind::HG, 1.0)), "render setting phase_g must be in (-1, 1)");
    EXPECT_EQ(message(make(PhaseKind::Dual, 0.8, -1.2)), "render setting phase_g2 must be in (-1, 1)");
    EXPECT_EQ(message(make(PhaseKind::Dual, 0.8, -0.4, 1.5)), "render setting phase_w must be in [0, 1]");
    EXPECT_NE(message(make(PhaseKind::Mie, 0, 0, 0, 2.0)).find("droplet_um"), std::string::npos);
    EXPECT_EQ(message(make(PhaseKind::Mie)), "");
    EXPECT_THROW(phase_kind("rayleigh"), InputError);
}
