/// @file kinds.h
/// @brief What kind a light is: its type, its shadow grid and its decay.
///        One enum per concept, shared by the light a user describes
///        (light.h) and the light the kernels read (render/kernels/march.h).
#pragma once

namespace cumulo::light {

enum class LightType { Distant, Spot, Point };
enum class ShadowGrid { None, Frustum, Box };
enum class Decay { None, Linear, Quadratic };

} // namespace cumulo::light
