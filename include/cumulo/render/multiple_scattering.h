/// @file multiple_scattering.h
/// @brief `multiple_scattering="full"`: a light's view-independent
///        multiple-scattering source, built by tracing photons from the light
///        through the cloud (kernels/photon_walk.h) and read by the march
///        (kernels/ms_source.h).
///
/// Photons leave the light (a distant light: uniformly over the cloud's box
/// seen from the light, a low-discrepancy R2 sequence; a local light:
/// uniformly over the cone holding the cloud's bounding sphere), fly to their
/// first real collision unscattered — the march's single scattering, with
/// its DSM, is that light — and from there on random-walk through the
/// density with the light's phase function and the material's albedo until
/// they leave. The track length of every scattered flight is tallied into a
/// coarse grid (`ms_voxel` density voxels per cell): the cell's fluence
/// φ_{≥1}, stored per unit of the light's radiance as M = φ/(4π I), so that
/// the march adds T (1 − ΔT) I C_l C^S M(X). A photon's weight at its first
/// collision carries what the march's single scattering sees there apart
/// from the shadow: the gobo, the spot cone and decay (light_factor), so
/// a gobo's shadow stays a shadow in the multiple scattering too.
///
/// Units: a distant light of radiance I gives the march I·p·4π of single
/// scattering, i.e. an irradiance E = 4π I; N photons over a projected area
/// A each carry E·A/N, so M = (A / (N V)) Σ w ℓ per cell of volume V. A local
/// light's photon along ω (pdf q) that first collides at distance r carries
/// 4π I f r² / (q N) (the intensity that gives the march's E = 4π I f there).
///
/// The camera's phase: each flight's tally is also binned by the direction
/// it travels (kMsBins directions of a Fibonacci sphere, ~4π/kMsBins sr
/// each; luminance only, the colour is the cell's). A frame resolves the
/// source for its camera (resolve_ms_view): per cell, the light from each
/// bin scattered toward the camera by the light's phase averaged over the
/// bin (a cap of its solid angle, phase_table's disc average), M_view =
/// M · Σ_b M_b p̄(d_b·ω_cam) / Σ_b M_b, exact as the bins shrink and for an
/// isotropic phase whatever the bins (then the march reads M itself).
///
/// Tallies are 64-bit fixed point added atomically: integer sums do not
/// depend on their order, so the grid is the same whatever the thread count;
/// each photon has its own random stream (seed, index).
#pragma once
#include "cumulo/render/kernels/ms_source.h"
#include "cumulo/render/renderer.h"

#include <openvdb/openvdb.h>

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

namespace cumulo::render {

/// Direction bins of the source (photon_walk.h WalkParams::bins), ~18°
/// across: the camera's last scattering sees each as uniform, which blurs
/// a forward lobe that a back-lit cloud's forward-going light meets (48
/// bins, ~30°: dual HG back-lit 0.94 and Mie 0.88 of Mitsuba; 128: 0.96
/// and 0.97; 192 no better; BENCHMARKS.md).
constexpr int kMsBins = 128;
static_assert(kMsBins <= 256, "bins are stored as bytes in the bin map");

/// The bins' directions: a Fibonacci sphere of kMsBins points.
const Vec3* ms_bin_directions();

/// The bins as a direction belongs to them (WalkParams::bin_map): a cube
/// map of kMsBinMapRes² texels per face, each the bin nearest its centre.
constexpr int kMsBinMapRes = 64;
const std::uint8_t* ms_bin_map();

struct MsSource {
    std::vector<float> data;  ///< n cells × 3 (MsView's layout)
    /// The direction bins, on a grid of twice the cell (nd = ⌈n/2⌉ cells;
    /// direction grid cell (i, j, k) holds cells 2i … 2i+1, ...): nd cells ×
    /// kMsBins, the luminance of M by the direction the light travels (Σ
    /// over the bins = the mean of data's channels over those cells). Twice
    /// coarser: 8× less memory to tally into (the walk's tallies stay in
    /// cache) and to read back, for a direction distribution that changes
    /// more slowly than the fluence. Each cell's bins are kept to 16 bits
    /// of its largest (a traced source's as its cache entry's, so that a
    /// frame is the same from the cache or not).
    std::vector<float> dirs;
    int nd[3] = {0, 0, 0};
    int n[3] = {0, 0, 0};
    int cell = 4;             ///< density voxels per cell
    int o[3] = {0, 0, 0};     ///< the density index of cell 0's first voxel
    Affine world_to_grid;
    openvdb::math::Transform::Ptr grid_transform;  ///< cell index → world (cell centres)
    /// The I · C_light its M is per unit of, from the lights it was built
    /// for: a group's (build_ms_source of several lights) their sum, one
    /// light's its own. The march's light carrying it uses it
    /// (LightView::ms_radiance), so a light marched with another colour
    /// than its photons had (an environment region weighted toward the
    /// camera, cumulo.environment.view_weighted) keeps its source's. NaN
    /// (not built by build_ms_source): the march light's own.
    double radiance[3] = {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN(),
                          std::numeric_limits<double>::quiet_NaN()};
    std::uint64_t key = 0;
    std::uint64_t photons = 0;
    double mean_bounces = 0.0;  ///< real collisions per photon that reached the cloud
    double seconds = 0.0;
    bool from_cache = false;
    std::string cache_path;
    std::string cache_rejected;  ///< why a cache entry was not used ("" when used or none)

    MsView view() const
    {
        MsView v;
        v.data = data.data();
        for (int a = 0; a < 3; ++a) v.n[a] = n[a];
        v.world_to_grid = world_to_grid;
        return v;
    }

    /// The source as float grids (ms.R, ms.G, ms.B; cell centres as
    /// voxels), for the cache and for a look in Houdini. The cache keeps the
    /// direction bins in a file of their own beside it (`ms_<key>.bins`,
    /// 16 bits per bin: multiple_scattering.cpp).
    openvdb::GridPtrVec grids() const;
};

/// The source as a camera at @a eye sees it through @a phase (n cells × 3,
/// MsView's layout): see the bins above. An isotropic phase gives data.
std::vector<float> resolve_ms_view(const MsSource& source, const PhaseDesc& phase, Vec3 eye);

/// Whether the light's scattering is computed by `full` multiple
/// scattering (its own multiple_scattering, or the render's when it
/// inherits).
bool uses_full(const light::LightDesc& light, const RenderSettings& settings);

/// The cache key: the density's hash, the light's geometry, gobo and
/// phase, K, density_scale, the material colour, the photons, cell, seed
/// and bounce limit (not the light's colour or intensity: M is per unit).
std::uint64_t ms_key(const Volume& volume, const RenderLight& light, const RenderSettings& settings);

/// A group's key: each light's, and its share of the group's summed I · C
/// (one light: its own key).
std::uint64_t ms_key(const Volume& volume, const std::vector<RenderLight>& lights, const RenderSettings& settings);

/// The CDF a photon's scatterings sample @a phase by (kernels/photon_walk.h
/// PhaseSampler): over the table coordinate s, whose density is p(s)·8 s³,
/// trapezoids between the table's entries; empty for an isotropic phase.
std::vector<float> phase_cdf(const PhaseDesc& phase);

/// The phase's mass within @a cap_degrees of the forward direction (from
/// phase_cdf's table: the spike of Mie, ~0.3° wide, spans a hundred of its
/// entries); 0 for an isotropic phase or a cap of 0.
double forward_cap_fraction(const PhaseDesc& phase, double cap_degrees);

/// The CDF a photon samples the phase by with its forward cap of
/// @a cap_degrees cut out (delta-M; RenderSettings::ms_delta_m): cos θ is
/// then never within the cap. A cap of 0: phase_cdf.
std::vector<float> phase_cdf(const PhaseDesc& phase, double cap_degrees);

/// A full-multiple-scattering light's delta-M factor 1 − f ω̄ (f the
/// forward-cap fraction of its phase at settings.ms_delta_m, ω̄ the mean of
/// the material colour): its photons' extinction and the single
/// scattering's light extinction are scaled by it. 1 when the light is not
/// full, its phase isotropic or ms_delta_m 0.
double ms_delta_m_scale(const light::LightDesc& light, const RenderSettings& settings);

/// The automatic cell's optical depth at the grid's densest value (mean
/// free paths across; ms_cell).
constexpr double kMsCellDepth = 0.75;
/// The most cells an automatic cell gives (a coarser one beyond: ~1.9 GB
/// of tallies and source at 2²³ cells, estimate_ms_bytes).
constexpr double kMsAutoCells = 8388608.0;

/// The source grid's cell, in density voxels: settings.ms_voxel, or where
/// it is 0 the cell whose optical depth at the grid's densest value is
/// about kMsCellDepth, K · density_scale · max · cell · voxel ≈ 0.75,
/// rounded, within [2, 8], and coarser while the grid would have more than
/// kMsAutoCells cells. A cell's fluence falls across it toward the lit
/// side's inside, and the camera sees its outer part, so a cell of several
/// optical depths renders dark, and a forward phase's back-lit rim, whose
/// light is a few orders of scattering near the surface, too dim
/// (BENCHMARKS.md: the demo cloud, Mie back-lit, 0.979 / L1 9.8 % at 3
/// voxels = 1.14 optical depths, 0.992 / 7.4 % at 2; the kitten's Mie
/// 1.041 at 4 = 0.90, 1.024 at 3). Thin media are smooth and need no fine
/// cells.
int ms_cell(const Volume& volume, const RenderSettings& settings);

/// Rough bytes the build holds (tallies, majorants, the source).
double estimate_ms_bytes(const Volume& volume, const RenderSettings& settings);

/// Builds (or reads from @a cache, a folder; "" = none) light @a light's
/// source. The light's DSM must be built when it has one (the gobo of a
/// frustum light is projected through it). Polls @a cancel between photon
/// batches.
/// @throw InputError bad ms_* settings, the light not using full
/// @throw Error("cancelled")
MsSource build_ms_source(const Volume& volume, const RenderLight& light, const RenderSettings& settings,
                         const std::string& cache = "", const std::atomic<bool>* cancel = nullptr);

/// One source for a group of lights with one phase function (an
/// environment light's directions): their photons traced together, each
/// light's share of them in proportion to its power over the cloud (its
/// emission area × the luminance of I · C), each photon weighted by its
/// light's colour relative to the group's sum, so that the source is per
/// unit of that sum (MsSource::radiance) and one march lookup serves the
/// whole group. A light whose share rounds to no photon adds nothing.
/// @throw InputError as above, lights with different phase functions
MsSource build_ms_source(const Volume& volume, const std::vector<RenderLight>& lights, const RenderSettings& settings,
                         const std::string& cache = "", const std::atomic<bool>* cancel = nullptr);

} // namespace cumulo::render
