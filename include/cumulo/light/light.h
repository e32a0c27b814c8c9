/// @file light.h
/// @brief Lights as a user describes them (thesis ch. 3–4): distant, spot,
///        point; each with its shadow grid (frustum, box, none) and gobo.
#pragma once
#include "cumulo/light/kinds.h"
#include "cumulo/render/kernels/phase.h"

#include <array>
#include <limits>
#include <string>
#include <vector>

namespace cumulo::light {

struct LightDesc {
    std::string name = "key";
    LightType type = LightType::Distant;
    double color[3] = {1, 1, 1};
    double intensity = 1.0;
    /// Distant: the direction light travels (from the sun toward the scene).
    /// Spot: where it points. Point: unused.
    double direction[3] = {0, -1, 0};
    double position[3] = {0, 10, 0};   ///< spot and point
    double cone = 40.0;                ///< spot: full cone angle, degrees
    double penumbra = 5.0;             ///< spot: soft edge inside the cone, degrees
    Decay decay = Decay::None;         ///< Maya's default for volume lights
    double dsm_k = 1.0;                ///< K of exp(−K·DSM) (thesis Table 4.2)
    /// Distant: the angular diameter of the light's disc, degrees (the sun's
    /// 0.53°): the phase is averaged over it (render/phase_function.h).
    double angle = 0.53;
    /// Distant: the directions (the way light travels) and weights, (x, y,
    /// z, w) each, over which the light's shadow map holds the mean
    /// transmittance (an environment light's region, cumulo.environment);
    /// empty: its disc's, where the disc is wide (dsm.h, soft shadows).
    std::vector<std::array<double, 4>> shadow_directions;
    /// Distant: directions and weights, (x, y, z, w) each, whose phases its
    /// single scattering sums, Σ w p(ω·ω_o) / Σ w (an environment region's
    /// sub-regions: each scatters toward the camera by its own angle,
    /// cumulo.environment.view_weighted); empty: its direction's phase,
    /// averaged over its disc.
    std::vector<std::array<double, 4>> phase_directions;
    /// The phase function this light's scattering sees: Inherit (and NaN
    /// parameters) take the render's (RenderSettings::phase ...).
    render::PhaseKind phase = render::PhaseKind::Inherit;
    double phase_g = std::numeric_limits<double>::quiet_NaN();
    double phase_g2 = std::numeric_limits<double>::quiet_NaN();
    double phase_w = std::numeric_limits<double>::quiet_NaN();
    double droplet_um = std::numeric_limits<double>::quiet_NaN();
    /// Single or multiple scattering for this light (Inherit: the render's);
    /// an interior light of the thesis workflow may stay single.
    MultipleScattering multiple_scattering = MultipleScattering::Inherit;
    ShadowGrid shadow = ShadowGrid::Frustum;
    int resolution[3] = {256, 256, 256};  ///< frustum DSM voxels: across, across, depth
    double box_voxel_size = 0.0;       ///< world units; 0: 2 density voxels
    std::string gobo;                  ///< image path; "" = none
    GoboChannel gobo_channel = GoboChannel::Alpha;  ///< what of the gobo image attenuates
    /// World-space gobo plane for box-grid lights (thesis Fig. 4.5b).
    double gobo_point[3] = {0, 0, 0};
    double gobo_normal[3] = {0, 1, 0};
    double gobo_up[3] = {0, 0, -1};
    double gobo_size[2] = {10, 10};
};

/// The most shadow_directions a light may have (validate_light).
constexpr int kMaxShadowDirections = 64;

/// The (x, y, z, w) directions of weight > 0, the weights normalised to
/// sum to 1; empty when there are none.
std::vector<std::array<double, 4>> spread(const std::vector<std::array<double, 4>>& directions);

/// A light's shadow_directions as a spread (what its soft map and its
/// photons spread over).
inline std::vector<std::array<double, 4>> shadow_spread(const LightDesc& light)
{
    return spread(light.shadow_directions);
}

const char* to_string(LightType t);
const char* to_string(ShadowGrid g);
const char* to_string(Decay d);
const char* to_string(GoboChannel c);
const char* to_string(MultipleScattering m);

} // namespace cumulo::light
