/// @file test_evolve.cpp
/// @brief The characteristic map (evolve.h): identity at rest, exact for a
///        linear flow, volume kept by curl noise, change in proportion to time.

#include "model_fixtures.h"

#include "cumulo/model/evolve.h"

namespace {

double total(const FloatGrid& g)
{
    double s = 0.0;
    for (auto it = g.cbeginValueOn(); it; ++it) s += double(*it) * double(it.getVoxelCount());
    return s;
}

} // namespace

TEST_F(Model, CharacteristicMapAtRestIsTheRestState)
{
    auto s = sphere();
    auto fog = fog_from_level_set(*s, 0.3);
    Evolution e;
    e.flow = advection(0.f);
    CharacteristicMap cm(fog, s, e, 0.2);
    cm.step(0.5);  // no flow: nothing moves
    auto d = cm.density();
    EXPECT_EQ(d->getName(), "density");
    auto surf = cm.surface();
    std::mt19937 rng(8);
    std::uniform_real_distribution<double> u(-1.3, 1.3);
    for (int i = 0; i < 300; ++i) {
        const Vec3d p = kCenter + Vec3d(u(rng), u(rng), u(rng));
        EXPECT_NEAR(sample(*d, p), sample(*fog, p), 1e-6) << p;
        EXPECT_NEAR(sample(*surf, p), sample(*s, p), 1e-5) << p;
    }
}

TEST_F(Model, CharacteristicMapIsExactForAShearAndKeepsVolumeUnderCurlNoise)
{
    auto s = sphere();
    auto fog = fog_from_level_set(*s, 0.3);
    // v = 0.6 (y − y0) x̂: after T, ρ(x) = ρ0(x − 0.6 (y − y0) T x̂).
    Evolution e;
    e.flow = advection(0.f);
    e.flow.linear = openvdb::Mat3d::zero();
    e.flow.linear(0, 1) = 0.6;
    e.flow.linear_origin = kCenter;
    CharacteristicMap cm(fog, s, e, 0.4);
    for (int i = 0; i < 10; ++i) cm.step(0.05);
    EXPECT_NEAR(cm.time(), 0.5, 1e-12);
    auto d = cm.density();
    std::mt19937 rng(9);
    std::uniform_real_distribution<double> u(-1.2, 1.2);
    double err = 0.0;
    for (int i = 0; i < 400; ++i) {
        const Vec3d p = kCenter + Vec3d(u(rng), u(rng), u(rng));
        const Vec3d from = p - Vec3d(0.6 * (p.y() - kCenter.y()) * 0.5, 0, 0);
        err = std::max(err, std::abs(double(sample(*d, p)) - double(sample(*fog, from))));
    }
    EXPECT_LT(err, 0.02);  // trilinear lookups of a map that is exactly linear
    // A curl-noise flow moves the cloud but keeps its mass (div v = 0), and
    // each step changes it in proportion to the step.
    Evolution c;
    c.flow = advection(0.8f);
    c.drift = Vec3d(0.3, 0.0, 0.1);
    CharacteristicMap cn(fog, s, c, 0.3);
    auto d0 = cn.density();
    cn.step(0.1);
    auto d1 = cn.density();
    cn.step(0.1);
    auto d2 = cn.density();
    cn.step(0.2);
    auto d3 = cn.density();
    EXPECT_NEAR(total(*d3) / total(*fog), 1.0, 0.01);
    auto change = [&](const FloatGrid& a, const FloatGrid& b) {
        double sum = 0.0;
        std::mt19937 r(10);
        std::uniform_real_distribution<double> w(-1.3, 1.3);
        for (int i = 0; i < 4000; ++i) {
            const Vec3d p = kCenter + Vec3d(w(r), w(r), w(r));
            sum += std::abs(double(sample(a, p)) - double(sample(b, p)));
        }
        return sum;
    };
    const double c1 = change(*d0, *d1), c2 = change(*d1, *d2), c3 = change(*d2, *d3);
    EXPECT_GT(c1, 0.0);
    EXPECT_NEAR(c2 / c1, 1.0, 0.25);  // steady: no pop between equal steps
    EXPECT_NEAR(c3 / c1, 2.0, 0.5);   // twice the time, twice the change
    EXPECT_THROW(cn.step(-1.0), cumulo::InputError);
    EXPECT_THROW(CharacteristicMap(fog, s, c, -1.0), cumulo::InputError);
}
