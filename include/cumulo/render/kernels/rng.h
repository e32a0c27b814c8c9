/// @file rng.h
/// @brief The per-pixel jitter: a hash of (x, y, seed) in [0, 1), so a
///        sample's offset depends on nothing but its pixel and the seed (the
///        same image whatever the tiling, thread count or device).
#pragma once
#include "cumulo/hostdev.h"

#include <cstdint>

namespace cumulo::render {

/// Chris Wellons' "lowbias32" finaliser over a mix of the three inputs.
CUMULO_HOSTDEV inline float hash01(std::uint32_t x, std::uint32_t y, std::uint32_t seed)
{
    std::uint32_t h = x * 0x8da6b343u ^ y * 0xd8163841u ^ seed * 0xcb1ab31fu;
    h ^= h >> 16;
    h *= 0x7feb352du;
    h ^= h >> 15;
    h *= 0x846ca68bu;
    h ^= h >> 16;
    return float(h >> 8) * (1.f / 16777216.f);
}

} // namespace cumulo::render
