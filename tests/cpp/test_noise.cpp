/// @file test_noise.cpp
/// @brief PerlinNoise and FractalNoise (noise/perlin.h, noise/fractal.h): value
///        range, lattice zeros, continuity, analytic gradients, seeds, period,
///        fractional octaves, the fractal sum and its translate; the
///        eight-lane evaluators (noise/lanes.h) bit-identical to them.

#include "cumulo/noise/fractal.h"
#include "cumulo/noise/lanes.h"
#include "cumulo/noise/perlin.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <random>
#include <vector>

using cumulo::noise::FractalNoise;
using cumulo::noise::FractalParams;
using cumulo::noise::PerlinNoise;

namespace {

struct P3 {
    float v[3];
};

/// Random points in [lo, hi)^3, reproducible.
std::vector<P3> random_points(size_t n, float lo, float hi, unsigned seed)
{
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> d(lo, hi);
    std::vector<P3> pts(n);
    for (auto& p : pts)
        for (float& c : p.v) c = d(rng);
    return pts;
}

/// Analytic gradient against central differences (computed in double from
/// float evaluations at offsets exactly representable around p).
template <typename F>
void expect_gradient_matches(const F& f, const std::vector<P3>& pts, float h, double rel_tol, double abs_tol,
                             const char* what)
{
    int bad = 0;
    double worst = 0.0;
    for (const P3& p : pts) {
        float g[3];
        f(p.v, g);
        double fd[3];
        for (int a = 0; a < 3; ++a) {
            float xp[3] = {p.v[0], p.v[1], p.v[2]}, xm[3] = {p.v[0], p.v[1], p.v[2]};
            xp[a] += h;
            xm[a] -= h;
            const double step = double(xp[a]) - double(xm[a]);  // the step actually taken
            fd[a] = (double(f(xp, nullptr)) - double(f(xm, nullptr))) / step;
        }
        const double gn = std::sqrt(double(g[0]) * g[0] + double(g[1]) * g[1] + double(g[2]) * g[2]);
        const double err = std::sqrt((fd[0] - g[0]) * (fd[0] - g[0]) + (fd[1] - g[1]) * (fd[1] - g[1]) +
                                     (fd[2] - g[2]) * (fd[2] - g[2]));
        worst = std::max(worst, err / (abs_tol + rel_tol * gn));
        if (err > abs_tol + rel_tol * gn) {
            if (++bad <= 5)
                ADD_FAILURE() << what << ": gradient at (" << p.v[0] << ", " << p.v[1] << ", " << p.v[2]
                              << ") analytic (" << g[0] << ", " << g[1] << ", " << g[2] << ") vs FD (" << fd[0] << ", "
                              << fd[1] << ", " << fd[2] << ")";
        }
    }
    EXPECT_EQ(bad, 0) << what << ": worst error / tolerance = " << worst;
}

FractalNoise make_fractal(std::uint64_t seed, float octaves, float fjump = 2.f, float roughness = 0.5f,
                          float frequency = 1.f)
{
    FractalNoise f;
    f.perlin = PerlinNoise::make(seed);
    f.params.octaves = octaves;
    f.params.fjump = fjump;
    f.params.roughness = roughness;
    f.params.frequency = frequency;
    return f;
}

} // namespace

// ---- PerlinNoise -------------------------------------------------------------

TEST(PerlinNoise, ValueRangeOverAMillionPoints)
{
    const PerlinNoise n = PerlinNoise::make(7);
    std::mt19937 rng(1234);
    std::uniform_real_distribution<float> d(-300.f, 300.f);
    float lo = 1e9f, hi = -1e9f;
    double sum = 0.0, sum2 = 0.0;
    const int count = 1000000;
    for (int i = 0; i < count; ++i) {
        const float p[3] = {d(rng), d(rng), d(rng)};
        const float v = n.eval(p);
        ASSERT_TRUE(std::isfinite(v));
        lo = std::min(lo, v);
        hi = std::max(hi, v);
        sum += v;
        sum2 += double(v) * v;
    }
    EXPECT_LE(std::max(std::fabs(lo), std::fabs(hi)), 1.05f) << "range [" << lo << ", " << hi << "]";
    EXPECT_GT(hi, 0.8f) << "the field never comes near its bound: max " << hi;
    EXPECT_LT(lo, -0.8f) << "min " << lo;
    // Symmetric about 0 with a real spread (not a constant or near-zero field).
    const double mean = sum / count, sd = std::sqrt(sum2 / count - mean * mean);
    EXPECT_LT(std::fabs(mean), 0.01);
    EXPECT_GT(sd, 0.1);
}

TEST(PerlinNoise, ZeroAtIntegerLatticePoints)
{
    for (std::uint64_t seed : {0ull, 1ull, 99ull}) {
        const PerlinNoise n = PerlinNoise::make(seed);
        for (int x = -6; x <= 6; ++x)
            for (int y = -6; y <= 6; ++y)
                for (int z = -6; z <= 6; ++z) {
                    const float p[3] = {float(x) + 0.f, float(y), float(z)};
                    ASSERT_EQ(n.eval(p), 0.f) << "seed " << seed << " at " << x << "," << y << "," << z;
                }
        // Far lattice points too (positive and negative beyond the period).
        for (int k : {255, 256, 257, 1000, -257, -1000}) {
            const float p[3] = {float(k), float(-k), float(k + 3)};
            EXPECT_EQ(n.eval(p), 0.f) << k;
        }
    }
}

TEST(PerlinNoise, ContinuousInsideAndAcrossCellBoundaries)
{
    const PerlinNoise n = PerlinNoise::make(3);
    const float eps = 1e-4f;
    // Random points.
    for (const P3& p : random_points(20000, -50.f, 50.f, 5)) {
        for (int a = 0; a < 3; ++a) {
            float q[3] = {p.v[0], p.v[1], p.v[2]};
            q[a] += eps;
            ASSERT_LT(std::fabs(n.eval(q) - n.eval(p.v)), 1e-3f);
        }
    }
    // Straddling lattice planes: k - eps/2 and k + eps/2 lie in different
    // cells (different corner hashes), on every axis, positive and negative k.
    std::mt19937 rng(11);
    std::uniform_real_distribution<float> frac(0.f, 1.f);
    std::uniform_int_distribution<int> cell(-20, 20);
    int straddles = 0;
    for (int i = 0; i < 20000; ++i) {
        const int a = i % 3;
        float lo[3], hi[3];
        for (int b = 0; b < 3; ++b) lo[b] = hi[b] = float(cell(rng)) + frac(rng);
        const float k = float(cell(rng));
        lo[a] = k - eps * 0.5f;
        hi[a] = k + eps * 0.5f;
        ASSERT_LT(std::floor(lo[a]), std::floor(hi[a]));
        ++straddles;
        const float d = std::fabs(n.eval(hi) - n.eval(lo));
        ASSERT_LT(d, 1e-3f) << "jump across the plane " << k << " on axis " << a;
    }
    // And across a cell corner (all three axes at once).
    for (int k = -5; k <= 5; ++k) {
        const float lo[3] = {k - 3e-5f, k - 3e-5f, k - 3e-5f}, hi[3] = {k + 3e-5f, k + 3e-5f, k + 3e-5f};
        EXPECT_LT(std::fabs(n.eval(hi) - n.eval(lo)), 1e-3f) << k;
    }
    EXPECT_EQ(straddles, 20000);
}

TEST(PerlinNoise, AnalyticGradientMatchesFiniteDifferences)
{
    for (std::uint64_t seed : {0ull, 42ull}) {
        const PerlinNoise n = PerlinNoise::make(seed);
        auto f = [&](const float x[3], float* g) { return n.eval(x, g); };
        expect_gradient_matches(f, random_points(3000, -20.f, 20.f, unsigned(seed) + 17), 1e-3f, 2e-3, 2e-3, "perlin");
    }
    // The gradient is not trivially zero, and at a lattice point it is the
    // corner's gradient vector (one of the 12 edges: two components ±1).
    const PerlinNoise n = PerlinNoise::make(5);
    const float p[3] = {3.f, -2.f, 7.f};
    float g[3];
    n.eval(p, g);
    int ones = 0, zeros = 0;
    for (float c : g) {
        if (std::fabs(std::fabs(c) - 1.f) < 1e-6f) ++ones;
        if (std::fabs(c) < 1e-6f) ++zeros;
    }
    EXPECT_EQ(ones, 2);
    EXPECT_EQ(zeros, 1);
}

TEST(PerlinNoise, SeedsGiveDifferentFieldsSameSeedIdentical)
{
    const PerlinNoise a1 = PerlinNoise::make(1), a2 = PerlinNoise::make(1), b = PerlinNoise::make(2),
                      ref = PerlinNoise::make(0);
    EXPECT_EQ(std::memcmp(a1.perm, a2.perm, sizeof a1.perm), 0);
    // perm is a permutation of 0..255, repeated.
    for (const PerlinNoise* n : {&a1, &b, &ref}) {
        std::vector<int> seen(256, 0);
        for (int i = 0; i < 256; ++i) {
            ++seen[n->perm[i]];
            EXPECT_EQ(n->perm[i], n->perm[i + 256]);
        }
        EXPECT_TRUE(std::all_of(seen.begin(), seen.end(), [](int c) { return c == 1; }));
    }
    // Seed 0 keeps Perlin's reference permutation.
    EXPECT_EQ(ref.perm[0], 151);
    EXPECT_EQ(ref.perm[1], 160);
    EXPECT_EQ(ref.perm[255], 180);

    int differ = 0;
    double sab = 0.0, saa = 0.0, sbb = 0.0;
    const auto pts = random_points(20000, -40.f, 40.f, 21);
    for (const P3& p : pts) {
        const float va = a1.eval(p.v), vb = b.eval(p.v);
        ASSERT_EQ(va, a2.eval(p.v));  // bitwise identical for the same seed
        if (std::fabs(va - vb) > 1e-3f) ++differ;
        sab += double(va) * vb;
        saa += double(va) * va;
        sbb += double(vb) * vb;
    }
    EXPECT_GT(differ, int(0.9 * pts.size()));
    // Independent fields: near-zero correlation.
    EXPECT_LT(std::fabs(sab / std::sqrt(saa * sbb)), 0.1);
}

TEST(PerlinNoise, Period256)
{
    const PerlinNoise n = PerlinNoise::make(9);
    std::mt19937 rng(3);
    // Coordinates on a 1/1024 grid: p + 256 is exact in float, so the
    // fractional parts are identical and so must be the values.
    std::uniform_int_distribution<int> q(-100 * 1024, 100 * 1024);
    for (int i = 0; i < 5000; ++i) {
        const float p[3] = {q(rng) / 1024.f, q(rng) / 1024.f, q(rng) / 1024.f};
        const float v = n.eval(p);
        for (int a = 0; a < 3; ++a) {
            for (float shift : {256.f, -256.f, 512.f}) {
                float s[3] = {p[0], p[1], p[2]};
                s[a] += shift;
                ASSERT_EQ(n.eval(s), v) << "axis " << a << " shift " << shift;
            }
        }
        const float all[3] = {p[0] + 256.f, p[1] - 256.f, p[2] + 768.f};
        ASSERT_EQ(n.eval(all), v);
    }
    // Not periodic at shorter lengths (e.g. 128 or 1).
    int same128 = 0;
    for (const P3& p : random_points(2000, -20.f, 20.f, 4)) {
        const float s[3] = {p.v[0] + 128.f, p.v[1], p.v[2]};
        if (std::fabs(n.eval(s) - n.eval(p.v)) < 1e-4f) ++same128;
    }
    EXPECT_LT(same128, 200);
}

// ---- FractalNoise ------------------------------------------------------------

TEST(FractalNoise, BoundedByOne)
{
    // Including settings where every octave has the same weight and scale
    // (fjump = 1, roughness = 1) and many octaves.
    const FractalParams settings[] = {
        {3.f, 2.f, 0.5f, 1.f, {0.f, 0.f, 0.f}},   {1.f, 2.f, 0.5f, 0.7f, {0.f, 0.f, 0.f}},
        {8.f, 1.f, 1.f, 1.3f, {1.f, 2.f, 3.f}},   {16.f, 2.1f, 0.9f, 0.25f, {0.f, 0.f, 0.f}},
        {2.5f, 3.f, 0.7f, 2.f, {-4.f, 0.f, 9.f}},
    };
    for (const FractalParams& s : settings) {
        FractalNoise f;
        f.perlin = PerlinNoise::make(77);
        f.params = s;
        float hi = 0.f;
        for (const P3& p : random_points(100000, -30.f, 30.f, 8)) {
            float g[3];
            const float v = f.eval(p.v, g);
            ASSERT_TRUE(std::isfinite(v) && std::isfinite(g[0]) && std::isfinite(g[1]) && std::isfinite(g[2]));
            ASSERT_LE(std::fabs(v), 1.f);
            hi = std::max(hi, std::fabs(v));
        }
        EXPECT_GT(hi, 0.3f) << "octaves " << s.octaves;
    }
}

TEST(FractalNoise, FractionalOctavesBlendTheLastOctave)
{
    // roughness r: weights 1, r, r^2; octaves 2.5 adds half of the third.
    for (float r : {0.5f, 0.8f}) {
        const FractalNoise f2 = make_fractal(13, 2.f, 2.f, r), f3 = make_fractal(13, 3.f, 2.f, r),
                           f25 = make_fractal(13, 2.5f, 2.f, r), f275 = make_fractal(13, 2.75f, 2.f, r);
        const double W2 = 1.0 + r, W3 = 1.0 + r + double(r) * r, w2 = double(r) * r;
        int strictly_between = 0;
        for (const P3& p : random_points(5000, -10.f, 10.f, 31)) {
            const double a = f2.eval(p.v), b = f3.eval(p.v);
            // f(2 + t) = (S2 + t·w2·n2) / (W2 + t·w2), with S2 = f(2)·W2 and
            // w2·n2 = f(3)·W3 − f(2)·W2.
            for (double t : {0.5, 0.75}) {
                const double expect = (a * W2 + t * (b * W3 - a * W2)) / (W2 + t * w2);
                const double got = (t == 0.5 ? f25 : f275).eval(p.v);
                ASSERT_NEAR(got, expect, 2e-6) << "octaves 2+" << t << " r " << r;
                ASSERT_GE(got, std::min(a, b) - 2e-6);
                ASSERT_LE(got, std::max(a, b) + 2e-6);
            }
            if (std::fabs(a - b) > 1e-3 && std::fabs(f25.eval(p.v) - a) > 1e-4 && std::fabs(f25.eval(p.v) - b) > 1e-4)
                ++strictly_between;
        }
        EXPECT_GT(strictly_between, 4000) << "2.5 octaves is neither 2 nor 3";
    }
    // Continuity in the octave count: 2.999 is close to 3, 2.001 close to 2.
    const FractalNoise f2 = make_fractal(13, 2.f), f3 = make_fractal(13, 3.f), f2p = make_fractal(13, 2.001f),
                       f3m = make_fractal(13, 2.999f);
    for (const P3& p : random_points(2000, -10.f, 10.f, 32)) {
        ASSERT_NEAR(f2p.eval(p.v), f2.eval(p.v), 1e-3);
        ASSERT_NEAR(f3m.eval(p.v), f3.eval(p.v), 1e-3);
    }
}

TEST(FractalNoise, TwoOctavesEqualTheHandComputedSum)
{
    const float freq = 0.8f, fjump = 2.3f, r = 0.6f;
    FractalNoise f = make_fractal(5, 2.f, fjump, r, freq);
    const PerlinNoise n = PerlinNoise::make(5);
    for (const P3& p : random_points(5000, -15.f, 15.f, 41)) {
        float q0[3], q1[3];
        for (int a = 0; a < 3; ++a) {
            q0[a] = freq * p.v[a] + FractalNoise::octave_shift(0, a);
            q1[a] = freq * fjump * p.v[a] + FractalNoise::octave_shift(1, a);
        }
        const double expect = (double(n.eval(q0)) + double(r) * n.eval(q1)) / (1.0 + r);
        ASSERT_NEAR(f.eval(p.v), expect, 2e-5);
    }
    // The per-octave shift is what decorrelates octaves when fjump = 1: a
    // two-octave sum then differs from one octave.
    FractalNoise one = make_fractal(5, 1.f, 1.f, 1.f), two = make_fractal(5, 2.f, 1.f, 1.f);
    int differ = 0;
    for (const P3& p : random_points(1000, -5.f, 5.f, 42))
        if (std::fabs(one.eval(p.v) - two.eval(p.v)) > 1e-3f) ++differ;
    EXPECT_GT(differ, 900);
    EXPECT_NE(FractalNoise::octave_shift(1, 0), 0.f);
    EXPECT_EQ(FractalNoise::octave_shift(0, 2), 0.f);
}

TEST(FractalNoise, AnalyticGradientMatchesFiniteDifferences)
{
    const FractalParams settings[] = {
        {3.f, 2.f, 0.5f, 1.f, {0.f, 0.f, 0.f}},
        {2.5f, 2.f, 0.6f, 0.5f, {0.3f, -1.f, 2.f}},
        {4.f, 1.7f, 0.8f, 2.f, {0.f, 0.f, 0.f}},
    };
    for (const FractalParams& s : settings) {
        FractalNoise f;
        f.perlin = PerlinNoise::make(123);
        f.params = s;
        auto fn = [&](const float x[3], float* g) { return f.eval(x, g); };
        // h relative to the finest octave's wavelength.
        const float finest = s.frequency * std::pow(s.fjump, std::ceil(s.octaves) - 1.f);
        expect_gradient_matches(fn, random_points(2000, -8.f, 8.f, 51), 1e-3f / finest, 5e-3, 5e-3 * finest, "fractal");
    }
}

TEST(FractalNoise, TranslateShiftsTheField)
{
    FractalNoise moved = make_fractal(8, 3.f, 2.f, 0.5f, 1.3f);
    const float t[3] = {0.75f, -2.5f, 10.125f};
    for (int a = 0; a < 3; ++a) moved.params.translate[a] = t[a];
    const FractalNoise still = make_fractal(8, 3.f, 2.f, 0.5f, 1.3f);
    int differ = 0;
    for (const P3& p : random_points(5000, -10.f, 10.f, 61)) {
        const float back[3] = {p.v[0] - t[0], p.v[1] - t[1], p.v[2] - t[2]};
        float g1[3], g2[3];
        const float v1 = moved.eval(p.v, g1), v2 = still.eval(back, g2);
        ASSERT_FLOAT_EQ(v1, v2);
        for (int a = 0; a < 3; ++a) ASSERT_NEAR(g1[a], g2[a], 1e-5f * (1.f + std::fabs(g2[a])));
        if (std::fabs(v1 - still.eval(p.v)) > 1e-3f) ++differ;
    }
    // ... and the translate really moves it.
    EXPECT_GT(differ, 4500);
}

TEST(FractalNoise, ZeroOctavesIsZero)
{
    const FractalNoise f = make_fractal(1, 0.f);
    const float p[3] = {0.3f, 0.7f, -1.1f};
    float g[3] = {9.f, 9.f, 9.f};
    EXPECT_EQ(f.eval(p, g), 0.f);
    EXPECT_EQ(g[0], 0.f);
    EXPECT_EQ(g[1], 0.f);
    EXPECT_EQ(g[2], 0.f);
}

namespace {

/// Bit patterns equal (0.f and -0.f differ; NaN equals itself).
bool same_bits(float a, float b) { return std::memcmp(&a, &b, sizeof a) == 0; }

/// Points whose lanes evaluation (values with and without the gradient, and
/// the gradient) differs from the scalar one in any bit. @a lanes(x, y, z,
/// value, gx, gy, gz) with gx null for values only; @a scalar(p, g).
template <typename Lanes, typename Scalar>
size_t lanes_mismatches(const std::vector<P3>& pts, Lanes lanes, Scalar scalar)
{
    constexpr int W = cumulo::noise::kLanes;
    size_t bad = 0;
    for (size_t i = 0; i + W <= pts.size(); i += W) {
        float x[W], y[W], z[W], v[W], gx[W], gy[W], gz[W], v2[W];
        for (int l = 0; l < W; ++l) {
            x[l] = pts[i + l].v[0];
            y[l] = pts[i + l].v[1];
            z[l] = pts[i + l].v[2];
        }
        lanes(x, y, z, v, gx, gy, gz);
        lanes(x, y, z, v2, nullptr, nullptr, nullptr);
        for (int l = 0; l < W; ++l) {
            float g[3];
            const float ref = scalar(pts[i + l].v, g);
            bad += !same_bits(ref, v[l]) || !same_bits(ref, v2[l]) || !same_bits(g[0], gx[l]) ||
                !same_bits(g[1], gy[l]) || !same_bits(g[2], gz[l]);
        }
    }
    return bad;
}

} // namespace

TEST(NoiseLanes, PerlinLanesAreBitIdenticalToEval)
{
    // Negative, large and lattice-adjacent coordinates; with and without the gradient.
    const PerlinNoise n = PerlinNoise::make(9);
    std::vector<P3> pts = random_points(40000, -300.f, 300.f, 4);
    for (const P3& p : random_points(8000, -1.f, 1.f, 5))
        pts.push_back(P3{{std::round(p.v[0] * 50.f), p.v[1], -p.v[2]}});
    const size_t bad = lanes_mismatches(
        pts,
        [&](const float* x, const float* y, const float* z, float* v, float* gx, float* gy, float* gz) {
            cumulo::noise::perlin_lanes(n, x, y, z, v, gx, gy, gz);
        },
        [&](const float* p, float* g) { return n.eval(p, g); });
    EXPECT_EQ(bad, 0u);
}

TEST(NoiseLanes, FractalLanesAreBitIdenticalToEval)
{
    // Whole and fractional octaves, fjump 1 (Table 4.1's layer 1), a translate,
    // a high roughness (sums that clamp), zero octaves.
    const FractalParams cases[] = {{2.f, 1.f, 0.3f, 2.5f, {0.f, 0.f, 0.f}},  {3.5f, 3.5f, 0.5f, 5.f, {0.3f, -1.f, 2.f}},
                                   {2.f, 2.2f, 0.5f, 1.2f, {0.f, 0.f, 0.f}}, {6.f, 2.f, 1.5f, 0.7f, {-4.f, 0.f, 1.f}},
                                   {0.25f, 2.f, 0.5f, 3.f, {0.f, 0.f, 0.f}}, {0.f, 2.f, 0.5f, 1.f, {0.f, 0.f, 0.f}},
                                   {16.f, 1.9f, 0.6f, 0.1f, {0.f, 0.f, 0.f}}};
    const std::vector<P3> pts = random_points(16000, -20.f, 20.f, 6);
    for (const FractalParams& P : cases) {
        FractalNoise f;
        f.perlin = PerlinNoise::make(13);
        f.params = P;
        const size_t bad = lanes_mismatches(
            pts,
            [&](const float* x, const float* y, const float* z, float* v, float* gx, float* gy, float* gz) {
                cumulo::noise::fractal_lanes(f, x, y, z, v, gx, gy, gz);
            },
            [&](const float* p, float* g) { return f.eval(p, g); });
        EXPECT_EQ(bad, 0u) << "octaves " << P.octaves << " roughness " << P.roughness;
    }
}
