/// @file renderer.h
/// @brief Renders a density volume lit by lights with deep shadow maps into
///        a multi-channel float image (beauty, one layer per light, depth).
#pragma once
#include "cumulo/io/deep.h"
#include "cumulo/io/image.h"
#include "cumulo/light/dsm.h"
#include "cumulo/light/light.h"
#include "cumulo/render/camera.h"
#include "cumulo/render/phase_function.h"
#include "cumulo/render/volume.h"

#include <atomic>
#include <cstdint>
#include <limits>
#include <vector>

namespace cumulo::render {

/// The core's defaults are the thesis's model (single scattering, HG with
/// g = 0: isotropic); the Python API and scene files default to full
/// multiple scattering and the dual-lobe phase (python/cumulo/render.py).
struct RenderSettings {
    double step = 1.0;            ///< march step, in density voxels (used if step_world <= 0)
    double step_world = 0.0;      ///< march step, world units
    double K = 1.0;               ///< ray-march extinction K (thesis Table 4.2)
    double density_scale = 1.0;
    double cutoff = 1e-3;         ///< transmittance cutoff
    double color[3] = {1, 1, 1};  ///< the material colour C^S
    /// The phase function (phase_function.h); a light may override it.
    /// hg with g = 0 is isotropic, the thesis's model.
    PhaseKind phase = PhaseKind::HG;
    double phase_g = 0.0;         ///< HG g, and the dual lobe's first lobe
    double phase_g2 = -0.4;       ///< dual: the second lobe's g
    double phase_w = 0.3;         ///< dual: the second lobe's weight
    double droplet_um = 20.0;     ///< mie: droplet diameter, µm (5–50)
    /// Multiple scattering by octaves (Wrenninge, Kulla & Lundqvist 2013,
    /// "Oz: the great and volumetric"; Hillaire 2016): Σ_{i<octaves} b^i ·
    /// exp(−a^i K_dsm DSM) · p(θ; c^i g), normalised by Σ b^i so that a thin
    /// wisp is single scattering; a = octave_extinction, b =
    /// octave_scattering, c = octave_eccentricity (one DSM lookup serves
    /// every octave). octaves 0 and NaN a, b, c: the values fitted to
    /// Mitsuba for octave_camera's model (octave_params).
    light::MultipleScattering multiple_scattering = light::MultipleScattering::None;
    int octaves = 0;
    double octave_extinction = std::numeric_limits<double>::quiet_NaN();
    double octave_scattering = std::numeric_limits<double>::quiet_NaN();
    double octave_eccentricity = std::numeric_limits<double>::quiet_NaN();
    /// Octaves with octave_camera: past the depth where the camera stops
    /// seeing octaves 0..j−1, one sample per ⌊1/a^j⌋ steps
    /// (MarchParams::octave_strides).
    bool octave_strides = true;
    /// Octaves: false (the default), only the light's optical depth is
    /// scaled (Hillaire 2016: the camera sees the cloud as in single
    /// scattering, one march, ~1.15× its cost); true, each octave scales
    /// the camera ray's extinction too (Wrenninge et al. 2013: the whole
    /// render per octave, T^(a^i) toward the camera, albedo (b/a)^i;
    /// brighter front-lit, ~2× the cost). MarchParams::octave_camera.
    bool octave_camera = false;
    /// Full multiple scattering (multiple_scattering.h): photons traced per
    /// light, the coarse grid's cell in density voxels (0: about ¾ of a
    /// mean free path at the densest value, 2..8; ms_cell), and the most real
    /// collisions a photon's walk takes.
    double ms_photons = 1 << 20;
    int ms_voxel = 0;
    int ms_max_bounces = 4096;
    /// Full: a light's paths count the light its phase scatters by less
    /// than this many degrees as unscattered (the delta-M method, Wiscombe
    /// 1977): the photons walk a medium of σ_t' = σ_t (1 − f ω), albedo
    /// ω (1 − f)/(1 − f ω) and the phase with that forward cap cut out (f
    /// its mass), and the single scattering sees the light through
    /// exp(−(1 − f ω) K_dsm τ). Scattering outside the cap is unchanged;
    /// what moves is a water droplet's forward peak (Mie: f ≈ 0.46 at 3°),
    /// whose light otherwise stays within a degree of the sun's direction,
    /// far sharper than the source's direction bins. 0: off; an isotropic
    /// phase is never truncated (ms_delta_m_scale).
    double ms_delta_m = 3.0;
    /// Ground bounce (full multiple scattering): a diffuse plane at world
    /// y = ground_height below the cloud, of albedo ground_albedo, a disc
    /// of ground_radius around the cloud (0: automatic), lit by the
    /// distant lights (sun, sky) with the cloud's shadow on it; the light
    /// it sends back up is traced with the photons (multiple_scattering.h).
    bool ground = false;
    double ground_height = 0.0;
    double ground_albedo[3] = {0.2, 0.2, 0.2};
    double ground_radius = 0.0;
    std::uint32_t seed = 1;
    bool jitter = true;
    /// A light's shadow map is looked up along a camera ray at most this
    /// many of its voxels apart (its smallest voxel side; a frustum's at its
    /// near plane) and the optical depth interpolated linearly between
    /// (kernels/shadow.h, LookupAnchors): a map coarser than two march steps
    /// is not read at every step. 0: at every step.
    double dsm_lookup_spacing = 0.5;
    int tile = 16;
    /// Deep output (see kernels/deep_sink.h DeepParams): used when render() is
    /// given a DeepImage to fill.
    bool deep_per_light = false;
    double deep_max_alpha = 0.6;
    int deep_max_steps = 24;
};

/// A light with what it needs at render time.
struct MsSource;

struct RenderLight {
    light::LightDesc desc;
    const light::DeepShadowMap* dsm = nullptr;  ///< null when shadow == None
    const io::Gobo* gobo = nullptr;             ///< null: no gobo
    /// Its multiple-scattering source (multiple_scattering.h): needed when
    /// the light uses full multiple scattering, null otherwise.
    const MsSource* ms = nullptr;
    /// The EXR layer its pass is added to: "" = its name. Lights that name
    /// one layer sum into it (an environment light's directions are one
    /// pass); a layer is named like a light and may not be another
    /// light's name.
    std::string layer;
};

struct RenderStats {
    double seconds = 0.0;
    std::uint64_t density_lookups = 0;
    std::uint64_t dsm_lookups = 0;
    int threads = 0;
};

/// Progress and cancellation, polled by the caller's thread.
struct RenderControl {
    std::atomic<int> tiles_done{0};
    std::atomic<int> tiles_total{0};
    std::atomic<bool> cancel{false};
};

/// Channels: R, G, B, A (premultiplied), then `<layer>.R/.G/.B` for each
/// layer (a light's, or several lights' RenderLight::layer, in the order
/// they first appear), then Z (opacity-weighted mean camera depth; 0 where A = 0).
/// The light layers sum to the beauty.
/// @throw InputError bad settings (names the field), more than 64 lights,
///        duplicate light names, an image too large for memory
/// @throw Error("cancelled") when @a control->cancel was set
/// With @a deep, also fills it with the frame's deep samples (channels R, G,
/// B, A, Z, ZBack [, <light>.R/.G/.B]); compositing them gives the flat image.
io::Image render(const Volume& volume, const Camera& camera, const std::vector<RenderLight>& lights,
                 const RenderSettings& settings, RenderControl* control = nullptr, RenderStats* stats = nullptr,
                 io::DeepImage* deep = nullptr);

/// The phase function light @a light's scattering sees: its own where it
/// sets one (a kind that is not Inherit, a parameter that is not NaN), the
/// render's otherwise.
PhaseDesc light_phase(const light::LightDesc& light, const RenderSettings& settings);

/// The angular diameter (degrees) a light's phase is averaged over: a
/// distant light's `angle` (a disc in the sky), 0 for a local light (a point).
double disc_angle(const light::LightDesc& light);

/// How the light's scattering is computed: its own multiple_scattering, or
/// the render's when it inherits.
light::MultipleScattering multiple_scattering_of(const light::LightDesc& light, const RenderSettings& settings);

/// Whether the light's scattering is computed by octaves: its own
/// multiple_scattering, or the render's when it inherits, with more than
/// one octave.
bool uses_octaves(const light::LightDesc& light, const RenderSettings& settings);

/// The octave parameters a render uses: its settings', and where octaves,
/// octave_extinction, octave_scattering or octave_eccentricity is unset (0,
/// NaN) the value fitted to Mitsuba's full multiple scattering for its
/// model (bench/octave_fit.py --fit for N, a, b on isotropic clouds;
/// bench/octave_phase_fit.py for c on dual HG and Mie; BENCHMARKS.md):
/// 5 / 0.45 / 1.0 / 0.65 for octaves of the light only, 3 / 0.4 / 0.7 / 0.5
/// with octave_camera.
struct OctaveParams {
    int octaves = 1;
    double extinction = 1.0, scattering = 1.0, eccentricity = 0.5;
};
OctaveParams octave_params(const RenderSettings& settings);

/// The smallest extinction a light's shadow map is read with in a render of
/// @a settings: a^(N−1)·dsm_k for its octaves, (1 − f ω̄)·dsm_k for full
/// multiple scattering's delta-M, else dsm_k (DsmOptions::read_k: how deep
/// a box map marches).
double dsm_read_k(const light::LightDesc& light, const RenderSettings& settings);

/// One light as the kernels read it: radiance (colour × intensity ×
/// material), geometry, its shadow map's view, its gobo, its phase tables
/// (appended to @a tables, which must outlive the view and not reallocate)
/// and its multiple-scattering source.
/// @throw InputError a light whose shadow map or source was not built
LightView light_view(const RenderLight& light, const RenderSettings& settings, std::vector<std::vector<float>>& tables);

/// Checks a light description (names the light and the field).
void validate_light(const light::LightDesc& light);

/// Checks a name that becomes an EXR layer (a light's, a RenderLight's
/// layer): letters, digits and '_', not a name EXR readers take for their
/// own channels. @a what starts the message ("light name", "layer").
void validate_layer_name(const std::string& name, const std::string& what);

/// Each light's layer index, and the layers' names in the order they first
/// appear (RenderLight::layer).
/// @throw InputError a bad layer name, a layer named like another light
std::vector<int> light_layers(const std::vector<RenderLight>& lights, std::vector<std::string>* names = nullptr);

/// The render settings' checks that need no volume (K, density_scale,
/// cutoff, the phase function, color, tile): render() runs them too, this is
/// for failing before any shadow map is built.
/// @throw InputError naming the setting
void validate_settings(const RenderSettings& settings);

} // namespace cumulo::render
