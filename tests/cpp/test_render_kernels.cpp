/// @file test_render_kernels.cpp
/// @brief The marcher's building blocks against their references: apron
///        bricks vs OpenVDB's BoxSampler, exp_fast and log_fast vs std::exp
///        and std::log, the ray/box clip, the frustum lookup as the inverse
///        of FrustumMap::to_world.

#include "cumulo/light/frustum.h"
#include "cumulo/render/bricks.h"
#include "cumulo/render/kernels/fastmath.h"

#include <gtest/gtest.h>

#include <openvdb/openvdb.h>
#include <openvdb/tools/Interpolation.h>

#include <cmath>
#include <random>

using namespace cumulo;
using cumulo::Vec3;

namespace {

/// A grid with leaves of random values, a constant active tile (a cloud's
/// interior), a tile of another value, and negative coordinates.
openvdb::FloatGrid::Ptr mixed_grid(float background)
{
    openvdb::initialize();
    auto g = openvdb::FloatGrid::create(background);
    auto acc = g->getAccessor();
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> u(0.f, 2.f);
    for (int x = -20; x < 13; ++x)
        for (int y = -5; y < 9; ++y)
            for (int z = -9; z < 30; z += 3) acc.setValue(openvdb::Coord(x, y, z), u(rng));
    g->tree().addTile(2, openvdb::Coord(128, 0, 0), 1.f, true);    // 128³ of 1
    g->tree().addTile(1, openvdb::Coord(256, 0, 0), 0.25f, false); // 8³, inactive, not background
    acc.setValue(openvdb::Coord(127, 5, 5), 3.f);                    // a leaf beside the tile
    // Leaves that hold only the background (a fog volume's outside zeros).
    // (Inside the bounding box of the rest: leaves with no active voxel do
    // not widen it.)
    for (int x = 0; x < 40; x += 8) acc.touchLeaf(openvdb::Coord(x, 40, 40));
    return g;
}

} // namespace

TEST(Bricks, MatchBoxSamplerEverywhere)
{
    for (bool drop : {false, true})
        for (float bg : {0.f, 0.5f}) {
            auto g = mixed_grid(bg);
            auto map = render::make_bricks(*g, "test grid", drop);
            const openvdb::tools::GridSampler<openvdb::FloatGrid, openvdb::tools::BoxSampler> ref(*g);
            std::mt19937 rng(11);
            std::uniform_real_distribution<float> x(-40.f, 400.f), y(-30.f, 140.f), z(-30.f, 140.f);
            double worst = 0.0;
            for (int i = 0; i < 200000; ++i) {
                const Vec3 p{x(rng), y(rng), z(rng)};
                const double want = ref.isSample(openvdb::Vec3d(p.x, p.y, p.z));
                worst = std::max(worst, std::fabs(double(map->view(p)) - want));
            }
            EXPECT_LT(worst, 2e-6) << "background " << bg << " drop " << drop;
        // Exactly on voxel centres the value is the voxel's own.
            auto acc = g->getConstAccessor();
            for (int i = -22; i < 300; i += 3) {
                const openvdb::Coord c(i, i % 17 - 3, (i * 7) % 31 - 9);
                EXPECT_EQ(map->view(Vec3{float(c.x()), float(c.y()), float(c.z())}), acc.getValue(c)) << c;
            }
        }
}

TEST(Bricks, ConstantCellsShareOneBrickAndEmptyCellsHaveNone)
{
    auto g = mixed_grid(0.f);
    auto map = render::make_bricks(*g, "test grid");
    // The 128³ tile alone is 16³ = 4096 cells; they must not get 4096 bricks.
    EXPECT_GT(map->cells, 4096u);
    EXPECT_LT(map->bricks, map->cells - 3000);
    const render::BrickView& v = map->view;
    EXPECT_FALSE(v.occupied(1000 >> 3, 0, 0));   // far outside
    EXPECT_FALSE(v.occupied(60 >> 3, 60 >> 3, 60 >> 3));  // inside the bbox, empty
    EXPECT_TRUE(v.occupied(200 >> 3, 10 >> 3, 10 >> 3));  // in the tile
    EXPECT_TRUE(v.occupied(-3, 0, 0));   // holds a leaf (x -24..-17)
    EXPECT_TRUE(v.occupied(-4, 0, 0));   // its lookups reach that leaf
    EXPECT_FALSE(v.occupied(-5, 0, 0));
    // The DDA's occupancy bits say the same as the brick index, cell by cell.
    const std::int64_t ncell = std::int64_t(v.n[0]) * v.n[1] * v.n[2];
    std::int64_t set = 0;
    for (std::int64_t i = 0; i < ncell; ++i) {
        ASSERT_EQ(v.occupied_bit(i), v.index[i] != 0) << i;
        set += v.occupied_bit(i);
    }
    EXPECT_EQ(std::size_t(set), map->cells);
    // An empty grid has only the background's brick and samples to it.
    auto empty = openvdb::FloatGrid::create(0.25f);
    auto em = render::make_bricks(*empty, "empty");
    EXPECT_EQ(em->bricks, 1u);
    EXPECT_EQ(em->cells, 0u);
    EXPECT_EQ(em->view(Vec3{1.f, 2.f, 3.f}), 0.25f);
}

// Cells that read only background leaves are empty with drop_background:
// the marcher skips them (their lookups are the background either way, as
// MatchBoxSamplerEverywhere checks).
TEST(Bricks, BackgroundOnlyCellsAreDropped)
{
    auto g = mixed_grid(0.f);
    auto kept = render::make_bricks(*g, "test grid");
    auto dropped = render::make_bricks(*g, "test grid", /*drop_background=*/true);
    // The five zero leaves at x = 0..39 (cells 0..4 of row y = z = 5) and
    // the cells before them whose stencil reaches them: five cells fewer at
    // least.
    EXPECT_LE(dropped->cells + 5, kept->cells);
    EXPECT_TRUE(kept->view.occupied(2, 5, 5));
    EXPECT_FALSE(dropped->view.occupied(2, 5, 5));
    EXPECT_TRUE(dropped->view.occupied(200 >> 3, 10 >> 3, 10 >> 3));  // the constant tile stays
    EXPECT_EQ(dropped->data.size(), dropped->bricks * std::size_t(render::BrickView::kSize));
}

// The DSM sweeps skip a batch of lookups when any_occupied_along says no
// brick is in it: every lookup there must then be the background, and a
// batch with a non-background value must be reported occupied.
TEST(Bricks, UnoccupiedBatchesAreAllBackground)
{
    auto g = mixed_grid(0.f);
    auto map = render::make_bricks(*g, "test grid");
    const render::BrickView& v = map->view;
    std::mt19937 rng(5);
    std::uniform_real_distribution<float> x(-60.f, 420.f), yz(-50.f, 160.f), dir(-1.f, 1.f);
    int skipped = 0, kept = 0;
    for (int line = 0; line < 20000; ++line) {
        const Vec3 o{x(rng), yz(rng), yz(rng)}, d{dir(rng), dir(rng), dir(rng)};
        float t[16], out[16];
        for (int k = 0; k < 16; ++k) t[k] = float(k) * 0.37f;
        v.along(o, d, t, out, 16);
        bool nonzero = false;
        for (float f : out) nonzero = nonzero || f != 0.f;
        const bool occupied = v.any_occupied_along(o, d, t, 16);
        if (!occupied) {
            ++skipped;
            EXPECT_FALSE(nonzero) << "skipped a batch with density at " << o.x << " " << o.y << " " << o.z;
        } else {
            ++kept;
        }
    }
    EXPECT_GT(skipped, 1000);  // the test sees both kinds
    EXPECT_GT(kept, 1000);
}
TEST(FastMath, ExpMatchesStdExp)
{
    double worst = 0.0;
    for (int i = 0; i <= 2000000; ++i) {
        const float x = -87.f + 97.f * float(i) / 2000000.f;  // [-87, 10]
        const double want = std::exp(double(x));
        worst = std::max(worst, std::fabs(double(render::exp_fast(x)) - want) / want);
    }
    EXPECT_LT(worst, 2.5e-7);
    EXPECT_EQ(render::exp_fast(0.f), 1.f);
    EXPECT_GE(render::exp_fast(-1000.f), 0.f);
    EXPECT_LT(render::exp_fast(-1000.f), 1e-37f);
}

TEST(LogFast, MatchesStdLogOverTheNormalFloats)
{
    // The device's ln (deep_sink.h splits a dense step with it there).
    double worst = 0.0;
    for (int i = 0; i <= 2000000; ++i) {
        const float x = std::ldexp(1.f + float(i % 1000) / 1000.f, i / 1000 % 250 - 125);  // [2^-125, 2^125)
        const double want = std::log(double(x));
        const double err = std::fabs(double(render::log_fast(x)) - want);
        worst = std::max(worst, want != 0.0 ? err / std::max(std::fabs(want), 1e-3) : err);
    }
    EXPECT_LT(worst, 3e-7);
    EXPECT_EQ(render::log_fast(1.f), 0.f);
    EXPECT_NEAR(render::log_fast(0.1f), std::log(0.1f), 1e-7f);
}

TEST(ClipBox, OneSlabTestForRaysAndSegments)
{
    const float lo[3] = {0, 0, 0}, hi[3] = {2, 1, 4};
    const float o[3] = {-1, 0.5f, 1}, d[3] = {1, 0, 0};
    float t0 = 0.f, t1 = 1e30f;
    ASSERT_TRUE(clip_box(o, d, lo, hi, t0, t1));
    EXPECT_FLOAT_EQ(t0, 1.f);
    EXPECT_FLOAT_EQ(t1, 3.f);
    t0 = 0.f, t1 = 2.f;  // a segment ending inside
    ASSERT_TRUE(clip_box(o, d, lo, hi, t0, t1));
    EXPECT_FLOAT_EQ(t1, 2.f);
    const float above[3] = {-1, 1.5f, 1};  // parallel to y's slab, outside it
    t0 = 0.f, t1 = 1e30f;
    EXPECT_FALSE(clip_box(above, d, lo, hi, t0, t1));
    const float back[3] = {-1, -1, -1};  // leaves every slab behind it
    t0 = 0.f, t1 = 1e30f;
    EXPECT_FALSE(clip_box(o, back, lo, hi, t0, t1));
    const double od[3] = {1, 0.5, 2}, dd[3] = {0, 0, -1}, lod[3] = {0, 0, 0}, hid[3] = {2, 1, 4};
    double a = -1e300, b = 1e300;  // from inside, both ways
    ASSERT_TRUE(clip_box(od, dd, lod, hid, a, b));
    EXPECT_DOUBLE_EQ(a, -2.0);
    EXPECT_DOUBLE_EQ(b, 2.0);
}

TEST(FrustumLookup, InvertsFrustumMapToWorld)
{
    const double lo[3] = {-2, -1, -3}, hi[3] = {3, 2, 1};
    const double spot_pos[3] = {0, 12, 4}, spot_dir[3] = {0, -1, -0.3}, zero[3] = {0, 0, 0};
    const double sun[3] = {-0.5, -0.7, -0.4};
    const light::FrustumMap maps[] = {
        light::fit_frustum(true, zero, sun, lo, hi, 256, 200, 300),
        light::fit_frustum(false, spot_pos, spot_dir, lo, hi, 128, 128, 256, 40.0),
    };
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> u(0.f, 1.f);
    for (const auto& m : maps) {
        const light::FrustumLookup f(m);
        for (int i = 0; i < 10000; ++i) {
            const Vec3 a{u(rng) * float(m.nx - 1), u(rng) * float(m.ny - 1), u(rng) * float(m.nz - 1)};
            const Vec3 b = f.to_index(m.to_world(a.x, a.y, a.z));
            EXPECT_NEAR(a.x, b.x, 2e-3f);
            EXPECT_NEAR(a.y, b.y, 2e-3f);
            EXPECT_NEAR(a.z, b.z, 2e-3f);
        }
    }
}
