/// @file deep_sink.h
/// @brief Deep output of the march: consecutive steps merged into
///        volumetric samples (OpenEXR's "Interpreting Deep Pixels", Kainz
///        2013), written into a fixed-capacity buffer the driver owns.
#pragma once
#include "cumulo/hostdev.h"
#include "cumulo/math.h"
#include "cumulo/render/kernels/fastmath.h"
#include "cumulo/render/kernels/light_view.h"

namespace cumulo::render {

/// Deep output (thesis §4; OpenEXR "Interpreting Deep Pixels"): consecutive
/// steps are merged into one volumetric sample until its alpha reaches
/// @c max_alpha, it spans @c max_steps steps, or the ray leaves the density
/// for more than @c max_gap steps; a single step denser than @c hard_alpha is
/// split into equal-depth pieces below it. Each sample's colour is
/// accumulated with the transmittance reset at the sample's front, i.e.
/// premultiplied by its own alpha, so compositing the samples front to back
/// gives exactly the flat pixel.
struct DeepParams {
    bool enabled = false;
    bool per_light = false;
    float max_alpha = 0.6f;
    float hard_alpha = 0.9f;
    int max_steps = 24;
    int max_gap = 2;
};

/// The deep sample being merged (see DeepParams).
struct OpenSample {
    bool open = false;
    float T = 1.f;             ///< transmittance since the sample's front
    float z0 = 0.f, z1 = 0.f;  ///< camera depths
    int steps = 0;
    long long last = -1;       ///< index of its last step
    float prev_z1 = -3.4e38f;  ///< back of the last emitted sample (no overlap)
    Vec3 c[kMaxLights + 1];  ///< [0] beauty, [1 + l] light l
};

/// Floats per deep sample: R, G, B, A, Z, ZBack, then R, G, B per light
/// when the passes are per light.
CUMULO_HOSTDEV inline int deep_stride(const DeepParams& D, int nlights) { return 6 + (D.per_light ? 3 * nlights : 0); }

/// Where a pixel's deep samples go: a buffer of @c capacity samples the
/// driver owns, deep_stride() floats each, channel-interleaved. The march
/// counts every sample it emits but writes only those that fit: when
/// @c count ends above @c capacity, the driver gives the pixel a buffer of
/// @c count samples and marches it again (the same samples: the march is
/// deterministic). No allocation in the kernel, so it runs on a GPU.
struct DeepSink {
    float* data = nullptr;
    int capacity = 0;  ///< samples that fit in data
    int count = 0;     ///< samples emitted by the last march_ray
    /// The sample being merged; reused from ray to ray (it is ~400 bytes).
    OpenSample state;
};

CUMULO_HOSTDEV inline void emit_sample(const DeepParams& D, DeepSink& sink, OpenSample& s, int nlights)
{
    if (!s.open) return;
    if (sink.count < sink.capacity) {
        float* o = sink.data + static_cast<long long>(sink.count) * deep_stride(D, nlights);
        o[0] = s.c[0].x;
        o[1] = s.c[0].y;
        o[2] = s.c[0].z;
        o[3] = 1.f - s.T;
        o[4] = s.z0;
        o[5] = s.z1;
        if (D.per_light)
            for (int l = 0; l < nlights; ++l) {
                o[6 + 3 * l] = s.c[1 + l].x;
                o[7 + 3 * l] = s.c[1 + l].y;
                o[8 + 3 * l] = s.c[1 + l].z;
            }
    }
    ++sink.count;
    s.prev_z1 = s.z1;
    s.open = false;
}

/// Adds one march step (its transmittance dT, light l's radiance
/// L[3l..3l+2] constant over the step, camera depths [z0, z1)) to the deep
/// samples.
CUMULO_HOSTDEV inline void deep_step(const DeepParams& D, DeepSink& sink, OpenSample& s, int nlights, long long index,
                                     float dT, const float* L, float z0, float z1)
{
    const float a = 1.f - dT;
    if (!(a > 0.f)) return;  // rounds to transparent: no sample
    // Too dense for one sample: equal-depth pieces, each below hard_alpha.
    // (1 − hard_alpha)^pieces ≤ 1 − a; at most kMaxPieces (an opaque
    // step, 1 − a = 0, gives that many, the first of them opaque).
    constexpr int kMaxPieces = 64;
    int pieces = 1;
    if (a > D.hard_alpha) {
        const float n = 1.f - a > 0.f ? log_f(1.f - a) / log_f(1.f - D.hard_alpha) : float(kMaxPieces);
        pieces = n < float(kMaxPieces) ? int(ceil_f(n)) : kMaxPieces;
    }
    const float dTp = pieces > 1 ? pow_f(dT, 1.f / float(pieces)) : dT;
    for (int p = 0; p < pieces; ++p) {
        const float za = z0 + (z1 - z0) * float(p) / float(pieces), zb = z0 + (z1 - z0) * float(p + 1) / float(pieces);
        const bool contiguous = s.open && index - s.last <= 1 + D.max_gap && (p == 0 || pieces == 1);
        const float after = 1.f - s.T * dTp;
        if (s.open &&
            (!contiguous || s.steps >= D.max_steps || after > D.hard_alpha || (1.f - s.T) >= D.max_alpha || pieces > 1))
            emit_sample(D, sink, s, nlights);
        if (!s.open) {
            s.open = true;
            s.T = 1.f;
            // Rounding must not let a sample start before the last one ended.
            s.z0 = za > s.prev_z1 ? za : s.prev_z1;
            s.steps = 0;
            for (int l = 0; l <= nlights; ++l) s.c[l] = Vec3{};
        }
        const float w = s.T * (1.f - dTp);
        Vec3 sum{};
        for (int l = 0; l < nlights; ++l) {
            const Vec3 c = Vec3{L[3 * l], L[3 * l + 1], L[3 * l + 2]} * w;
            s.c[1 + l] = s.c[1 + l] + c;
            sum = sum + c;
        }
        s.c[0] = s.c[0] + sum;
        s.T *= dTp;
        s.z1 = zb;
        s.last = index;
        ++s.steps;
    }
}

} // namespace cumulo::render
