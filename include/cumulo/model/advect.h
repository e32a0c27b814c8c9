/// @file advect.h
/// @brief Advection of a level set by divergence-free noise (thesis §4;
///        DeWolf 2005, "Divergence-free noise").
#pragma once
#include "cumulo/hostdev.h"
#include "cumulo/model/displace.h"
#include <openvdb/openvdb.h>

#include <string>
#include <vector>

namespace cumulo::model {

/// Velocity v(x) = strength · m(x) · (∇f_a × ∇f_b) / (freq_a · freq_b).
///
/// The curl-free gradients of two scalar fields give a solenoidal cross
/// product: div(∇a × ∇b) = ∇b·(∇×∇a) − ∇a·(∇×∇b) = 0. (A cross product of
/// two vector-valued noises is not divergence-free.) Dividing by the two
/// base frequencies makes |v| ~ strength whatever the noise scale. The
/// optional ramp mask m(x) = clamp((x − from)·(to − from)/|to − from|², 0, 1)
/// grows from 0 at @c mask_from to 1 at @c mask_to (multiplying by a mask
/// makes div v = ∇m·v, non-zero only across the ramp).
///
/// Plus an optional linear flow L·(x − origin), the large-scale wind: a
/// vertical shear (the wind growing with height: towers lean, fall streaks
/// trail) or a horizontal strain (a jet stream pulling cirrus into fibres).
/// A linear flow is divergence-free exactly when trace L = 0, which
/// make_velocity checks; it is not masked.
struct CurlNoiseVelocity {
    noise::FractalNoise a, b;
    float strength = 1.f;
    float norm = 1.f;           ///< 1 / (freq_a · freq_b)
    bool masked = false;
    float from[3] = {0, 0, 0};
    float axis[3] = {0, 1, 0};  ///< (to − from) / |to − from|²
    bool linear = false;
    float L[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};  ///< row-major: v_i += L[3i+j]·(x_j − origin_j)
    float origin[3] = {0, 0, 0};

    CUMULO_HOSTDEV float mask(const float x[3]) const
    {
        if (!masked) return 1.f;
        const float t = (x[0] - from[0]) * axis[0] + (x[1] - from[1]) * axis[1] + (x[2] - from[2]) * axis[2];
        return t < 0.f ? 0.f : (t > 1.f ? 1.f : t);
    }

    CUMULO_HOSTDEV void eval(const float x[3], float v[3]) const
    {
        float ga[3], gb[3];
        a.eval(x, ga);
        b.eval(x, gb);
        const float s = strength * norm * mask(x);
        v[0] = s * (ga[1] * gb[2] - ga[2] * gb[1]);
        v[1] = s * (ga[2] * gb[0] - ga[0] * gb[2]);
        v[2] = s * (ga[0] * gb[1] - ga[1] * gb[0]);
        if (linear) {
            const float d[3] = {x[0] - origin[0], x[1] - origin[1], x[2] - origin[2]};
            for (int i = 0; i < 3; ++i) v[i] += L[3 * i] * d[0] + L[3 * i + 1] * d[1] + L[3 * i + 2] * d[2];
        }
    }
};

/// CurlNoiseVelocity::eval at noise::kLanes points (x[l], y[l], z[l]) on the
/// CPU, the noise eight at a time (noise/lanes.h): bit-identical per lane.
void velocity_lanes(const CurlNoiseVelocity& v, const float* x, const float* y, const float* z, float* vx, float* vy,
                    float* vz);

/// What `advect` does. The two fields use NoiseLayer's fractal attributes and
/// seed (amplitude, gamma, billow, scale and offset are unused here).
struct Advection {
    NoiseLayer field_a, field_b;
    float strength = 0.f;   ///< world units per unit time
    float time = 1.f;
    int substeps = 0;       ///< 0: chosen from speed, time and frequency
    bool masked = false;
    openvdb::Vec3d mask_from{0.0}, mask_to{0.0, 1.0, 0.0};
    /// The linear flow L·(x − linear_origin), per unit time (see
    /// CurlNoiseVelocity); zero: none. Must be traceless.
    openvdb::Mat3d linear = openvdb::Mat3d::zero();
    openvdb::Vec3d linear_origin{0.0};
};

/// @throw InputError for bad attributes (names the field).
CurlNoiseVelocity make_velocity(const Advection& adv);

/// Advects the surface for `time`: the new level set is φ(Φ⁻¹(y)), the old
/// one read (trilinear) where each voxel's point came from along the steady
/// flow (RK2 substeps backward: backward characteristics, Tessendorf &
/// Pelfrey 2011), at the voxels the zero surface moved forward crosses and
/// their neighbours only — no band as wide as the displacement — then
/// redistanced to @a half_width. Keeps the volume (the flow's). Multi-
/// threaded, deterministic.
openvdb::FloatGrid::Ptr advect(const openvdb::FloatGrid& surface, const Advection& adv, double half_width = 3.0);

/// The advection's flow as a velocity grid for motion blur: v at every
/// active voxel of @a density (its topology and transform, tiles made
/// voxels), world units per unit of the advection's time (seconds), a
/// contravariant-relative vector grid named @a name (Houdini's "vel";
/// Blender's "velocity"). The flow is steady: its divergence is 0 (DeWolf
/// 2005) except across a mask's ramp. Multi-threaded, deterministic.
openvdb::Vec3SGrid::Ptr velocity_grid(const openvdb::FloatGrid& density, const Advection& adv,
                                      const std::string& name = "vel");

/// The largest |v| at @a points (the surface's: what advect moves, and
/// what sets its substeps). Deterministic.
float max_speed(const std::vector<openvdb::Vec3s>& points, const CurlNoiseVelocity& v);

} // namespace cumulo::model
