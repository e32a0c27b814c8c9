/// @file dsm.h
/// @brief Deep shadow maps (Lokovic & Veach 2000; thesis eq. 3.3): optical
///        depth toward a light, DSM(X) = Σ Δs ρ(X + N_L s). The exponential is
///        applied at render time, T_light = exp(−K_dsm · DSM).
///
/// Frustum grids (frustum.h) are filled by one accumulating sweep along each
/// frustum ray — more detail near the light. Box grids live at their own
/// voxel size: the density is resampled to it (resampleToMatch), its interior
/// activated and dilated so no light leaks at the surface (thesis ch. 4), and
/// every active voxel marches toward the light (until its light is below
/// 1e-7 of the light's own). Both are built with TBB and
/// are deterministic. A cache folder keyed by a content hash of the density,
/// the light and the parameters lets unchanged DSMs be read back.
#pragma once
#include "cumulo/light/frustum.h"
#include "cumulo/light/light.h"
#include "cumulo/render/volume.h"

#include <string>

namespace cumulo::light {

struct DsmOptions {
    /// March step in density voxels: the spacing of the samples summed into
    /// each map value (what a finer step changes: BENCHMARKS.md).
    double dsm_step = 1.0;
    /// Folder for cached DSMs; "" = no cache.
    std::string dsm_cache;
    /// The smallest extinction the map is read with, where less than the
    /// light's dsm_k (0: dsm_k): a light with multiple-scattering octaves
    /// reads it at a^(N−1)·dsm_k, so its box map marches deeper before it
    /// stops (box_tau_cap).
    double read_k = 0.0;
};

struct DeepShadowMap {
    ShadowGrid kind = ShadowGrid::None;
    openvdb::FloatGrid::Ptr grid;  ///< optical depth; frustum or linear transform
    std::shared_ptr<const render::BrickMap> bricks;  ///< what the marcher samples
    FrustumMap frustum;            ///< kind == Frustum
    render::Affine world_to_index; ///< kind == Box
    std::uint64_t key = 0;
    bool from_cache = false;
    double seconds = 0.0;          ///< build or load time
    std::string cache_path;
    /// Why the cache entry at cache_path was not used (unreadable, written
    /// for another key, its content not what was written: a crash
    /// mid-write or a bad disk); the map was rebuilt and the entry rewritten.
    /// Empty when the entry was used or there was none.
    std::string cache_rejected;
};

/// The frustum a frustum-DSM light uses over @a volume (fit_frustum with the
/// light's type, position, direction, cone and resolution).
/// @throw InputError as fit_frustum (a light inside the cloud's bounds, ...)
FrustumMap light_frustum(const render::Volume& volume, const LightDesc& light);

/// The cache key: density hash, light geometry and shadow parameters (not
/// colour, intensity, K or gobo: they do not change the map; a box map's key
/// has its dsm_k, which sets where its marches stop, and any map's has its
/// dsm_k where that may split optically thick samples, dsm_sweep.h).
std::uint64_t dsm_key(const render::Volume& volume, const LightDesc& light, const DsmOptions& options);

/// Rough bytes the DSM of @a light over @a volume holds while a frame
/// renders (its grid and its bricks), estimated without building it, so a
/// map that cannot fit is refused before minutes of work and an OOM kill.
/// A frustum map stores only voxels between a column's first and last
/// density: its full size bounds it, and when that bound exceeds 64 MiB a
/// coarse build (at most 48 across, 4-voxel steps) counts what it
/// stores and is scaled to the real resolution (over-, not under-estimating:
/// a coarse voxel's border spans several fine ones). A box map: the density
/// leaves' footprint at the box voxel size, or for box voxels over two
/// density voxels the cloud's box in box voxels (an upper bound; such maps
/// are small). 0 for shadow "none".
double estimate_dsm_bytes(const render::Volume& volume, const LightDesc& light, const DsmOptions& options);

/// Builds (or loads from the cache) the DSM of @a light over @a volume.
DeepShadowMap build_dsm(const render::Volume& volume, const LightDesc& light, const DsmOptions& options);

/// Optical depth from X toward the light by brute-force marching (the
/// reference the DSMs are tested against).
double march_optical_depth(const render::Volume& volume, const LightDesc& light, const double X[3], double step_world);

} // namespace cumulo::light
