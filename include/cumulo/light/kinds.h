/// @file kinds.h
/// @brief What kind a light is: its type, its shadow grid, its decay
///        and its gobo channel.
///        One enum per concept, shared by the light a user describes
///        (light.h) and the light the kernels read (render/kernels/light_view.h).
#pragma once

namespace cumulo::light {

enum class LightType { Distant, Spot, Point };
enum class ShadowGrid { None, Frustum, Box };
enum class Decay { None, Linear, Quadratic };
/// What of a gobo image attenuates the light: its alpha or its luminance.
enum class GoboChannel { Alpha, Luminance };
/// How the light's scattering is computed: single scattering (the thesis),
/// multiple scattering by octaves (render/renderer.h), or full multiple
/// scattering from a photon-traced source (render/multiple_scattering.h);
/// Inherit: a light that takes the render's.
enum class MultipleScattering { Inherit, None, Octaves, Full };
/// The most phase_directions a light may have (light.h; validate_light):
/// the march sums their phases per ray (render/kernels/light_view.h).
constexpr int kMaxPhaseDirections = 16;

} // namespace cumulo::light
