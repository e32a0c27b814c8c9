/// @file frustum.h
/// @brief The light frustum of a frustum DSM on the host: the equivalent
///        OpenVDB NonlinearFrustumMap (to store a DSM in a .vdb file) and
///        the frustum that fits a cloud as a light sees it. The map itself,
///        as the kernels read it, is render/kernels/frustum_map.h.
#pragma once
#include "cumulo/render/kernels/frustum_map.h"

#include <openvdb/math/Transform.h>

namespace cumulo::light {

/// The equivalent OpenVDB transform (NonlinearFrustumMap whose second map
/// places the unit frustum in the world), for storing DSMs in .vdb files.
openvdb::math::Transform::Ptr to_openvdb(const FrustumMap& m);

/// A frustum that contains the world box [lo, hi] as seen from a light.
/// Distant lights (@a distant): orthographic along @a direction. Spot and
/// point lights: apex at @a position looking along @a direction (spot) or at
/// the box centre (point: pass direction = 0), wide enough for the box
/// (and no wider than @a max_half_angle_deg when > 0).
/// @throw InputError when the light is inside the box (a frustum cannot
///        hold it: use a box grid) or the box is empty.
FrustumMap fit_frustum(bool distant, const double position[3], const double direction[3], const double lo[3],
                       const double hi[3], int nx, int ny, int nz, double max_half_angle_deg = 0.0);

} // namespace cumulo::light
