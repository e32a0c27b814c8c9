/// @file fractal.h
/// @brief Fractal Sum Perlin Noise (FSPN, thesis §3 and Table 4.1), with its
///        gradient, as a plain struct usable on a GPU.
///
///   f(x) = (1/W) Σ_{i<⌈octaves⌉} w_i · n(frequency·fjump^i·(x − translate) + s_i)
///   w_i  = roughness^i, the last octave times frac(octaves) (3.5 → half an octave)
///   W    = Σ w_i, so |f| <= 1 (clamped: Perlin's |n| can exceed 1 by a hair)
///
/// s_i is a fixed per-octave shift that decorrelates the octaves, so that
/// fjump = 1 (Table 4.1, layer 1) sums independent fields instead of
/// repeating one. frequency is in cycles per world unit; translate is a world
/// offset.
#pragma once
#include "cumulo/hostdev.h"
#include "cumulo/noise/perlin.h"

namespace cumulo::noise {

struct FractalParams {
    float octaves = 3.f;
    float fjump = 2.f;       ///< frequency multiplier per octave
    float roughness = 0.5f;  ///< amplitude multiplier per octave
    float frequency = 1.f;   ///< cycles per world unit, first octave
    float translate[3] = {0.f, 0.f, 0.f};
};

struct FractalNoise {
    PerlinNoise perlin;
    FractalParams params;

    static constexpr int kMaxOctaves = 16;

    /// f(x) in [-1, 1]; if @a gradient is not null, also ∇f (per world unit).
    CUMULO_HOSTDEV float eval(const float x[3], float* gradient = nullptr) const
    {
        const FractalParams& P = params;
        int whole = int(P.octaves);
        float frac = P.octaves - float(whole);
        int count = whole + (frac > 0.f ? 1 : 0);
        if (count > kMaxOctaves) {
            count = kMaxOctaves;
            frac = 0.f;
            whole = kMaxOctaves;
        }
        float sum = 0.f, wsum = 0.f, amp = 1.f, freq = P.frequency;
        float g[3] = {0.f, 0.f, 0.f};
        for (int i = 0; i < count; ++i) {
            const float w = (i < whole) ? amp : amp * frac;
            float p[3], gi[3];
            for (int a = 0; a < 3; ++a) p[a] = freq * (x[a] - P.translate[a]) + octave_shift(i, a);
            const float n = perlin.eval(p, gradient ? gi : nullptr);
            sum += w * n;
            wsum += w;
            if (gradient)
                for (int a = 0; a < 3; ++a) g[a] += w * freq * gi[a];
            amp *= P.roughness;
            freq *= P.fjump;
        }
        if (wsum <= 0.f) {
            if (gradient) gradient[0] = gradient[1] = gradient[2] = 0.f;
            return 0.f;
        }
        float f = sum / wsum;
        const bool clamped = f > 1.f || f < -1.f;
        f = f > 1.f ? 1.f : (f < -1.f ? -1.f : f);
        if (gradient)
            for (int a = 0; a < 3; ++a) gradient[a] = clamped ? 0.f : g[a] / wsum;
        return f;
    }

    /// Irrational-looking constants, far from lattice points, different per
    /// axis and octave.
    CUMULO_HOSTDEV static float octave_shift(int octave, int axis)
    {
        return float(octave) * (axis == 0 ? 19.1731f : axis == 1 ? 47.3519f : 71.8237f);
    }
};

} // namespace cumulo::noise
