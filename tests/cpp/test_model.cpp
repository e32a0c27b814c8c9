/// @file test_model.cpp
/// @brief the modelling steps together: the same grids whatever the thread count.

#include "model_fixtures.h"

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
