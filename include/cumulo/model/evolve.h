/// @file evolve.h
/// @brief A cloud that evolves over a shot: the characteristic map of a
///        slowly moving flow (Tessendorf & Pelfrey 2011, "The
///        Characteristic Map for Fast and Efficient VFX Fluid Simulations").
#pragma once
#include "cumulo/model/advect.h"
#include <openvdb/openvdb.h>

namespace cumulo::model {

/// How the flow that evolves a modelled cloud moves.
///
/// The flow is the advection's curl noise (advect.h), its two fields
/// translated by @c drift · t (the flow's pattern moves, so the cloud does
/// not settle into a steady swirl), with the speed @c strength; a linear
/// wind is kept.
struct Evolution {
    Advection flow;              ///< strength: world units per second
    openvdb::Vec3d drift{0.0};   ///< world units per second
    bool flat_base = false;      ///< density below base_height stays 0
    double base_height = 0.0;
};

/// The flow at time @a t (seconds): the advection with its fields moved.
Advection flow_at(const Evolution& e, double t);

/// The backward characteristic map X_t of a modelled cloud: the point each
/// voxel's content came from at the first frame. Frame t's density is
/// ρ_0(X_t(x)) and its surface φ_0(X_t(x)): the rest state is sampled once,
/// never resampled frame after frame, so nothing blurs; only the map,
/// which is smooth where the density is not, is carried by semi-Lagrangian
/// steps (an RK2 backtrace, or Euler's when a substep goes under half a
/// voxel; trilinear lookups):
///
///     X_{t+dt}(x) = X_t(y),  y = x − dt · v(x − ½dt·v(x, t+½dt), t+½dt)
///
/// stored as the displacement D = X − x (0 where nothing has moved: far
/// from the cloud, the map is the identity). The map covers the rest
/// state's active voxels dilated by @a reach (world units: the farthest
/// anything moves over the shot). Each step costs one flow evaluation and
/// one vec3 lookup per voxel, a fraction of modelling the frame again.
/// Multi-threaded, deterministic.
class CharacteristicMap {
public:
    /// @throw InputError reach < 0 or not finite, empty density
    CharacteristicMap(openvdb::FloatGrid::ConstPtr density, openvdb::FloatGrid::ConstPtr surface,
                      const Evolution& evolution, double reach);

    /// Advances the map from time() by @a dt seconds (substeps of at most
    /// a voxel's travel).
    void step(double dt);
    double time() const { return t_; }

    /// Frame's density ρ_0(X_t(x)), zeros pruned (and nothing below the
    /// base with flat_base); its surface φ_0(X_t(x)) on the rest surface's
    /// band moved with the map. Both keep the rest grids' names and metadata.
    openvdb::FloatGrid::Ptr density() const;
    openvdb::FloatGrid::Ptr surface() const;
    /// The flow at time() over @a density's voxels (velocity_grid): what
    /// moves the cloud between frames, so motion blur matches the change.
    openvdb::Vec3SGrid::Ptr velocity(const openvdb::FloatGrid& density, const std::string& name = "vel") const;

private:
    openvdb::FloatGrid::Ptr sample(const openvdb::FloatGrid& rest, bool density) const;

    openvdb::FloatGrid::ConstPtr density0_, surface0_;
    Evolution evolution_;
    openvdb::Vec3SGrid::Ptr map_;  ///< D = X − x over the dilated rest topology
    double t_ = 0.0;
};

} // namespace cumulo::model
