/// @file displace.h
/// @brief One Cumulo noise layer (Rhythm & Hues, SIGGRAPH 2010; thesis §4,
///        eqs. 4.1–4.2, Table 4.1) applied to a level set.
#pragma once
#include "cumulo/noise/fractal.h"
#include <openvdb/openvdb.h>
#include <cstdint>

namespace cumulo::model {

/// The attributes of one displacement layer. Lengths are world units.
///
///   f(x)   fractal sum (fractal.h) of octaves/fjump/roughness/frequency/translate
///   N(x) = amplitude · |f(x)|^gamma                       the layer's noise
///   D(x) = offset + N(x) · M(x)                           its displacement
///   M(x) = 1 for the first layer; for later ones (eq. 4.2)
///          clamp(|N_prev(x)| / scale, 0, 1)^billow       N_prev: the previous layer's N
///   φ'(x) = φ(x) − D(x_cpt),  x_cpt = x − φ(x)·∇φ(x)     noise read on the surface
///
/// so the surface moves outward by D, at most offset + amplitude. gamma < 1
/// rounds the puffs (|f|^0.2 is near 1 except in the creases where f = 0);
/// billow > 0 and a small scale keep later layers out of the previous layer's
/// creases. scale and billow are unused on the first layer.
struct NoiseLayer {
    noise::FractalParams fractal;
    float amplitude = 0.f;
    float gamma = 1.f;
    float billow = 0.f;
    float scale = 1.f;   ///< Q of eq. 4.2
    float offset = 0.f;  ///< uniform dilation (negative erodes)
    std::uint64_t seed = 0;
};

/// @throw InputError for values that make no sense (negative amplitude,
///        gamma <= 0, scale <= 0, octaves outside [0, 16], NaN, ...);
///        @a where names the layer in the message.
void validate(const NoiseLayer& layer, const std::string& where);

/// Builds the noise of a layer.
noise::FractalNoise make_noise(const NoiseLayer& layer);

/// The displacement D at world point x (before the closest-point lookup).
struct LayerDisplacement {
    noise::FractalNoise noise, previous_noise;
    NoiseLayer layer, previous;
    bool has_previous = false;

    LayerDisplacement(const NoiseLayer& layer, const NoiseLayer* previous);
    float operator()(const float x[3]) const;
    /// operator() at noise::kLanes points (noise/lanes.h; bit-identical).
    void lanes(const float* x, const float* y, const float* z, float* out) const;
    /// The largest D can be anywhere (offset + amplitude, less where eq. 4.2
    /// caps the previous layer's pull): how far out the surface can move.
    float max_push() const;
};

/// Band (voxels each side of the surface) a layer's input needs: eq. 4.1,
/// room outside for max_push(), inside for a negative offset, plus the
/// half width and one voxel.
struct Band {
    int exterior = 0, interior = 0;
};
Band layer_band(const LayerDisplacement& D, double voxel_size, double half_width);

/// Applies one layer: widen the band to layer_band() (eq. 4.1) by fast
/// sweeping unless it is that wide already, displace every active voxel by
/// D(x_cpt), re-distance the new surface (redistance()) on a band of
/// @a half_width voxels — or, given the @a next layer, on the band that one
/// needs, so a stack of layers sweeps once per layer. Multi-threaded (TBB),
/// deterministic.
openvdb::FloatGrid::Ptr displace(const openvdb::FloatGrid& surface, const NoiseLayer& layer,
                                 const NoiseLayer* previous = nullptr, double half_width = 3.0,
                                 const NoiseLayer* next = nullptr);

} // namespace cumulo::model
