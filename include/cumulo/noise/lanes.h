/// @file lanes.h
/// @brief The noise kernels eight points at a time on the CPU (host only):
///        PerlinNoise::eval and FractalNoise::eval over SIMD lanes.
///
/// Modelling spends most of its arithmetic in noise: a layer's displacement
/// at every voxel of its band, the curl-noise flow at every surface point
/// and RK2 substep, the velocity grid at every voxel. The scalar kernels
/// (perlin.h, fractal.h) stay what a GPU thread runs; these evaluate eight
/// points in the lanes of one vector (GCC/Clang vector extensions: AVX2 with
/// the core's -march=x86-64-v3, SSE pairs without). Only the permutation
/// lookups are done lane by lane (gathers are slow on the CPUs we run on).
///
/// Each lane performs the scalar kernel's IEEE operations in the same order
/// (the core builds with -ffp-contract=off): the results are bit-identical
/// to eval()'s (tests/cpp/test_noise.cpp checks it), so a point's value does
/// not depend on which batch, thread or code path computed it.
#pragma once
#include "cumulo/noise/fractal.h"
#include "cumulo/noise/perlin.h"

#include <cstdint>
#include <cstring>
#include <initializer_list>

namespace cumulo::noise {

/// Points per batch.
constexpr int kLanes = 8;

using LaneF = float __attribute__((vector_size(kLanes * sizeof(float))));
using LaneI = std::int32_t __attribute__((vector_size(kLanes * sizeof(std::int32_t))));

inline LaneF load_lanes(const float* p)
{
    LaneF v;
    std::memcpy(&v, p, sizeof v);
    return v;
}
inline void store_lanes(float* p, LaneF v) { std::memcpy(p, &v, sizeof v); }
inline LaneF splat(float x) { return LaneF{} + x; }

/// The spare lanes of a last, partial batch: each array's element
/// count − 1 (count > 0) repeated up to the next multiple of kLanes, which is
/// returned. The arrays need room for it.
inline int pad_lanes(int count, std::initializer_list<float*> arrays)
{
    const int padded = (count + kLanes - 1) / kLanes * kLanes;
    for (float* a : arrays)
        for (int k = count; k < padded; ++k) a[k] = a[count - 1];
    return padded;
}

/// PerlinNoise::eval of the points (px[l], py[l], pz[l]), l < kLanes: the
/// values, and d(noise)/dp when @a gx is not null.
inline void perlin_lanes(const PerlinNoise& P, const float* px, const float* py, const float* pz, float* value,
                         float* gx = nullptr, float* gy = nullptr, float* gz = nullptr)
{
    constexpr int W = kLanes;
    const float* p[3] = {px, py, pz};
    LaneF f[3];
    std::int32_t cell[3][W];
    for (int a = 0; a < 3; ++a) {
        // floorf_: the truncation, one less where it rounded up.
        const LaneF x = load_lanes(p[a]);
        const LaneF t = __builtin_convertvector(__builtin_convertvector(x, LaneI), LaneF);
        const LaneF fl = t > x ? t - 1.f : t;
        f[a] = x - fl;
        const LaneI c = __builtin_convertvector(fl, LaneI) & 255;
        std::memcpy(cell[a], &c, sizeof c);
    }
    // The hashes and the corners' gradients, lane by lane (byte lookups).
    static constexpr float G[16][3] = {{1, 1, 0},  {-1, 1, 0},  {1, -1, 0}, {-1, -1, 0}, {1, 0, 1},  {-1, 0, 1},
                                       {1, 0, -1}, {-1, 0, -1}, {0, 1, 1},  {0, -1, 1},  {0, 1, -1}, {0, -1, -1},
                                       {1, 1, 0},  {0, -1, 1},  {-1, 1, 0}, {0, -1, -1}};
    alignas(32) float grad[8][3][W];
    const std::uint8_t* perm = P.perm;
    for (int l = 0; l < W; ++l) {
        const int X = cell[0][l], Y = cell[1][l], Z = cell[2][l];
        const int A = perm[X] + Y, AA = perm[A] + Z, AB = perm[A + 1] + Z;
        const int B = perm[X + 1] + Y, BA = perm[B] + Z, BB = perm[B + 1] + Z;
        const int h[8] = {perm[AA],     perm[BA],     perm[AB],     perm[BB],
                          perm[AA + 1], perm[BA + 1], perm[AB + 1], perm[BB + 1]};
        for (int c = 0; c < 8; ++c)
            for (int a = 0; a < 3; ++a) grad[c][a][l] = G[h[c] & 15][a];
    }
    LaneF d[8], g0[8], g1[8], g2[8];
    const LaneF fm[3] = {f[0] - 1.f, f[1] - 1.f, f[2] - 1.f};
    for (int c = 0; c < 8; ++c) {
        g0[c] = load_lanes(grad[c][0]);
        g1[c] = load_lanes(grad[c][1]);
        g2[c] = load_lanes(grad[c][2]);
        d[c] = g0[c] * ((c & 1) ? fm[0] : f[0]) + g1[c] * ((c & 2) ? fm[1] : f[1]) + g2[c] * ((c & 4) ? fm[2] : f[2]);
    }
    auto fade = [](LaneF t) { return t * t * t * (t * (t * 6.f - 15.f) + 10.f); };
    auto lerp = [](LaneF a, LaneF b, LaneF t) { return a + t * (b - a); };
    const LaneF u = fade(f[0]), v = fade(f[1]), w = fade(f[2]);
    const LaneF x00 = lerp(d[0], d[1], u), x10 = lerp(d[2], d[3], u);
    const LaneF x01 = lerp(d[4], d[5], u), x11 = lerp(d[6], d[7], u);
    store_lanes(value, lerp(lerp(x00, x10, v), lerp(x01, x11, v), w));
    if (!gx) return;
    auto dfade = [](LaneF t) { return 30.f * t * t * (t * (t - 2.f) + 1.f); };
    const LaneF du = dfade(f[0]), dv = dfade(f[1]), dw = dfade(f[2]);
    const LaneF iu = 1.f - u, iv = 1.f - v, iw = 1.f - w;
    LaneF sx = LaneF{}, sy = LaneF{}, sz = LaneF{};
    for (int c = 0; c < 8; ++c) {
        const LaneF wx = (c & 1) ? u : iu, wy = (c & 2) ? v : iv, wz = (c & 4) ? w : iw;
        const float ex = (c & 1) ? 1.f : -1.f, ey = (c & 2) ? 1.f : -1.f, ez = (c & 4) ? 1.f : -1.f;
        const LaneF wgt = wx * wy * wz;
        sx += ex * du * wy * wz * d[c] + wgt * g0[c];
        sy += ey * dv * wx * wz * d[c] + wgt * g1[c];
        sz += ez * dw * wx * wy * d[c] + wgt * g2[c];
    }
    store_lanes(gx, sx);
    store_lanes(gy, sy);
    store_lanes(gz, sz);
}

/// FractalNoise::eval of kLanes points: the values, and ∇f (per world unit)
/// when @a gx is not null.
inline void fractal_lanes(const FractalNoise& F, const float* x, const float* y, const float* z, float* value,
                          float* gx = nullptr, float* gy = nullptr, float* gz = nullptr)
{
    const FractalParams& P = F.params;
    int whole = int(P.octaves);
    float frac = P.octaves - float(whole);
    int count = whole + (frac > 0.f ? 1 : 0);
    if (count > FractalNoise::kMaxOctaves) {
        count = FractalNoise::kMaxOctaves;
        frac = 0.f;
        whole = FractalNoise::kMaxOctaves;
    }
    const bool grad = gx != nullptr;
    const LaneF X = load_lanes(x), Y = load_lanes(y), Z = load_lanes(z);
    LaneF sum = LaneF{}, g[3] = {LaneF{}, LaneF{}, LaneF{}};
    float wsum = 0.f, amp = 1.f, freq = P.frequency;
    alignas(32) float p[3][kLanes], n[kLanes], gi[3][kLanes];
    for (int i = 0; i < count; ++i) {
        const float w = (i < whole) ? amp : amp * frac;
        store_lanes(p[0], freq * (X - P.translate[0]) + FractalNoise::octave_shift(i, 0));
        store_lanes(p[1], freq * (Y - P.translate[1]) + FractalNoise::octave_shift(i, 1));
        store_lanes(p[2], freq * (Z - P.translate[2]) + FractalNoise::octave_shift(i, 2));
        if (grad) perlin_lanes(F.perlin, p[0], p[1], p[2], n, gi[0], gi[1], gi[2]);
        else perlin_lanes(F.perlin, p[0], p[1], p[2], n);
        sum += w * load_lanes(n);
        wsum += w;
        if (grad)
            for (int a = 0; a < 3; ++a) g[a] += w * freq * load_lanes(gi[a]);
        amp *= P.roughness;
        freq *= P.fjump;
    }
    if (wsum <= 0.f) {
        store_lanes(value, LaneF{});
        if (grad) {
            store_lanes(gx, LaneF{});
            store_lanes(gy, LaneF{});
            store_lanes(gz, LaneF{});
        }
        return;
    }
    const LaneF f = sum / wsum;
    const LaneI clamped = (f > 1.f) | (f < -1.f);
    store_lanes(value, f > 1.f ? splat(1.f) : (f < -1.f ? splat(-1.f) : f));
    if (grad) {
        float* out[3] = {gx, gy, gz};
        for (int a = 0; a < 3; ++a) store_lanes(out[a], clamped ? LaneF{} : g[a] / wsum);
    }
}

} // namespace cumulo::noise
