/// @file shade.h
/// @brief The per-pixel function every driver calls: the CPU's TBB tile
///        loop (renderer.cpp) and a CUDA grid (one thread per pixel; see
///        tests/kernels/entries.cu, which `make check-kernels` compiles).
#pragma once
#include "cumulo/hostdev.h"
#include "cumulo/render/kernels/march.h"

namespace cumulo::render {

/// Everything a pixel's march reads, as one plain struct a driver copies
/// to a device as is (the pointers then point into device memory).
struct FrameView {
    Camera camera;
    DensityView density;
    const LightView* lights = nullptr;
    int nlights = 0;
    MarchParams params;
    DeepParams deep;  ///< deep.enabled: march into the sink shade_pixel gets
    /// The EXR layer each light's pass is added to (RenderLight::layer):
    /// nullptr: one layer per light, in order; else layer[l] < nlayers.
    const int* layer = nullptr;
    int nlayers = 0;
};

/// Channels of a flat pixel: R, G, B, A, then R, G, B per layer, then Z.
CUMULO_HOSTDEV inline int pixel_channels(int nlayers) { return 5 + 3 * nlayers; }

/// The frame's layers: one per light, or FrameView::nlayers.
CUMULO_HOSTDEV inline int layer_count(const FrameView& F) { return F.layer ? F.nlayers : F.nlights; }

/// Marches pixel (x, y) of @a F and writes its beauty (the sum of the light
/// passes), alpha, light passes and depth to @a o (pixel_channels values);
/// its deep samples to @a sink when F.deep.enabled. @a px is the march's
/// scratch and result (samples and lookups counted there).
CUMULO_HOSTDEV inline void shade_pixel(const FrameView& F, int x, int y, PixelResult& px, float* o,
                                       DeepSink* sink = nullptr)
{
    px.samples = px.lookups = 0;
    march_ray(F.camera, F.density, F.lights, F.nlights, F.params, x, y, px, F.deep.enabled ? &F.deep : nullptr, sink);
    const int nl = F.nlights;
    float R = 0.f, G = 0.f, B = 0.f;
    if (!F.layer) {
        for (int l = 0; l < nl; ++l) {
            o[4 + 3 * l] = px.light[l].x;
            o[5 + 3 * l] = px.light[l].y;
            o[6 + 3 * l] = px.light[l].z;
        }
    } else {
        // Lights sharing a layer (an environment light's directions) sum
        // into it, in light order.
        for (int k = 0; k < 3 * F.nlayers; ++k) o[4 + k] = 0.f;
        for (int l = 0; l < nl; ++l) {
            float* c = o + 4 + 3 * F.layer[l];
            c[0] += px.light[l].x;
            c[1] += px.light[l].y;
            c[2] += px.light[l].z;
        }
    }
    for (int l = 0; l < nl; ++l) {
        R += px.light[l].x;
        G += px.light[l].y;
        B += px.light[l].z;
    }
    o[0] = R;
    o[1] = G;
    o[2] = B;
    o[3] = px.alpha;
    o[pixel_channels(layer_count(F)) - 1] = px.depth;
}

} // namespace cumulo::render
