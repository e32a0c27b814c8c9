/// @file perlin.h
/// @brief Improved Perlin noise (K. Perlin, "Improving Noise", SIGGRAPH 2002)
///        with its analytic gradient, as a plain struct usable on a GPU.
///
/// Value range: |n| < 1.04 in theory, |n| <= 1 in practice for the 12-edge
/// gradient set (tests/cpp/test_noise.cpp samples it); the fractal sum clamps.
/// Period: 256 lattice units. The permutation is shuffled by a seed, so two
/// seeds give independent fields.
#pragma once
#include "cumulo/hostdev.h"
#include "cumulo/math.h"
#include <cstdint>

namespace cumulo::noise {

struct PerlinNoise {
    std::uint8_t perm[512]; ///< permutation of 0..255, repeated twice

    /// Perlin's reference permutation shuffled by @a seed (seed 0 keeps it).
    static PerlinNoise make(std::uint64_t seed);

    CUMULO_HOSTDEV static float fade(float t) { return t * t * t * (t * (t * 6.f - 15.f) + 10.f); }
    CUMULO_HOSTDEV static float dfade(float t) { return 30.f * t * t * (t * (t - 2.f) + 1.f); }

    /// Dot product of the corner's gradient (one of 12 cube-edge vectors) with
    /// (x, y, z); the gradient itself is written to g.
    CUMULO_HOSTDEV static float grad(int hash, float x, float y, float z, float g[3])
    {
        // The 12 edge directions of Perlin 2002, indexed by the low 4 bits
        // (12..15 repeat four of them so no modulo is needed).
        static constexpr signed char G[16][3] = {
            {1, 1, 0}, {-1, 1, 0}, {1, -1, 0}, {-1, -1, 0}, {1, 0, 1}, {-1, 0, 1}, {1, 0, -1}, {-1, 0, -1},
            {0, 1, 1}, {0, -1, 1}, {0, 1, -1}, {0, -1, -1}, {1, 1, 0}, {0, -1, 1}, {-1, 1, 0}, {0, -1, -1}};
        const signed char* v = G[hash & 15];
        g[0] = v[0];
        g[1] = v[1];
        g[2] = v[2];
        return v[0] * x + v[1] * y + v[2] * z;
    }

    /// Noise value at p; if @a gradient is not null, also d(noise)/dp.
    CUMULO_HOSTDEV float eval(const float p[3], float* gradient = nullptr) const
    {
        float fl[3], f[3];
        int ci[3];
        for (int a = 0; a < 3; ++a) {
            fl[a] = floorf_(p[a]);
            f[a] = p[a] - fl[a];
            ci[a] = int(fl[a]) & 255;
        }
        const int X = ci[0], Y = ci[1], Z = ci[2];
        const int A = perm[X] + Y, AA = perm[A] + Z, AB = perm[A + 1] + Z;
        const int B = perm[X + 1] + Y, BA = perm[B] + Z, BB = perm[B + 1] + Z;
        const int h[8] = {perm[AA],     perm[BA],     perm[AB],     perm[BB],
                          perm[AA + 1], perm[BA + 1], perm[AB + 1], perm[BB + 1]};
        float d[8], g[8][3];
        for (int c = 0; c < 8; ++c) {
            const float ox = (c & 1) ? f[0] - 1.f : f[0];
            const float oy = (c & 2) ? f[1] - 1.f : f[1];
            const float oz = (c & 4) ? f[2] - 1.f : f[2];
            d[c] = grad(h[c], ox, oy, oz, g[c]);
        }
        const float u = fade(f[0]), v = fade(f[1]), w = fade(f[2]);
        // Trilinear blend with weights u, v, w.
        const float x00 = lerp(d[0], d[1], u), x10 = lerp(d[2], d[3], u);
        const float x01 = lerp(d[4], d[5], u), x11 = lerp(d[6], d[7], u);
        const float y0 = lerp(x00, x10, v), y1 = lerp(x01, x11, v);
        const float value = lerp(y0, y1, w);
        if (gradient) {
            // d/dp of sum_c weight_c(u,v,w) * d_c = sum_c dweight_c * d_c
            // + sum_c weight_c * g_c  (the corner offsets move with p).
            const float du = dfade(f[0]), dv = dfade(f[1]), dw = dfade(f[2]);
            float gx = 0.f, gy = 0.f, gz = 0.f;
            for (int c = 0; c < 8; ++c) {
                const float wx = (c & 1) ? u : 1.f - u, sx = (c & 1) ? 1.f : -1.f;
                const float wy = (c & 2) ? v : 1.f - v, sy = (c & 2) ? 1.f : -1.f;
                const float wz = (c & 4) ? w : 1.f - w, sz = (c & 4) ? 1.f : -1.f;
                const float wgt = wx * wy * wz;
                gx += sx * du * wy * wz * d[c] + wgt * g[c][0];
                gy += sy * dv * wx * wz * d[c] + wgt * g[c][1];
                gz += sz * dw * wx * wy * d[c] + wgt * g[c][2];
            }
            gradient[0] = gx;
            gradient[1] = gy;
            gradient[2] = gz;
        }
        return value;
    }

private:
    CUMULO_HOSTDEV static float floorf_(float x)
    {
        const float t = float(int(x));
        return (t > x) ? t - 1.f : t;
    }
};

} // namespace cumulo::noise
