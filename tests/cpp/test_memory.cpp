/// @file test_memory.cpp
/// @brief check_memory: refusing what would not fit before allocating it.

#include "model_fixtures.h"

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
