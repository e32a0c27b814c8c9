/// @file test_grid_hash.cpp
/// @brief content_hash: it sees values, active states and the transform.

#include "model_fixtures.h"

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
