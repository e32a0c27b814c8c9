/// @file light_view.h
/// @brief One light as the kernels read it (LightView), and what arrives
///        from it at a point apart from its shadow: the spot cone, decay and
///        gobo (light_factor; thesis §3.4, Fig. 4.5).
#pragma once
#include "cumulo/hostdev.h"
#include "cumulo/light/kinds.h"
#include "cumulo/math.h"
#include "cumulo/render/kernels/bricks.h"
#include "cumulo/render/kernels/frustum_map.h"
#include "cumulo/render/kernels/ms_source.h"
#include "cumulo/render/kernels/phase.h"
#include "cumulo/render/kernels/sampling.h"

namespace cumulo::render {

/// The most lights one render takes (a pixel keeps a radiance per light).
constexpr int kMaxLights = 64;

/// The most multiple-scattering octaves a light takes.
constexpr int kMaxOctaves = 8;

/// Box lights whose DSMs share one map are looked up kPack at a time.
constexpr int kPack = 8;

struct LightView {
    /// Where the gobo is projected from: the frustum's near plane or a
    /// plane in the world (box lights; thesis Fig. 4.5).
    enum class GoboMode { None, NearPlane, WorldPlane };
    light::LightType type = light::LightType::Distant;
    Vec3 radiance;        ///< I · C_light · C^S
    Vec3 dir{0, -1, 0};   ///< travel direction (distant, spot)
    Vec3 pos;
    float cos_outer = -1.f, cos_inner = -1.f;
    light::Decay decay = light::Decay::None;
    float dsm_k = 1.f;    ///< K of exp(−K·DSM)
    light::ShadowGrid shadow = light::ShadowGrid::None;
    BrickView dsm;        ///< optical depth, in the frustum's or the box's index space
    /// The world distance along a camera ray between this light's DSM
    /// lookups (RenderSettings::dsm_lookup_spacing × the map's smallest
    /// voxel side): the march looks the map up at samples this far apart
    /// (and at each batch's first and last lit sample, and on both sides
    /// of a gap) and interpolates the optical depth linearly between them
    /// (march.h, LookupAnchors). 0: at every sample.
    float lookup_spacing = 0.f;
    light::FrustumMap frustum;
    light::FrustumLookup frustum_lookup;  ///< the same map, constants folded
    Affine box;
    /// Box lights whose DSMs share one map and one brick layout (interior
    /// lights of one cloud at one voxel size) are looked up together: their
    /// optical depths interleaved, kPack per voxel (unused slots 0), so one
    /// index computation and eight 8-wide loads serve them all. The first
    /// light of a pack (slot 0) fills the pack's depths for the batch, the
    /// others read theirs. nullptr: looked up alone.
    const float* packed = nullptr;
    int pack_slot = 0;
    /// When no light of the pack needs light_factor (no cone, decay or
    /// gobo): the pack's K_dsm per slot, and the shadowed sums
    /// Σ exp(−K τ)·w are formed in the same pass. nullptr otherwise.
    const float* pack_k = nullptr;
    GoboMode gobo_mode = GoboMode::None;
    const float* gobo = nullptr;
    int gobo_w = 0, gobo_h = 0;
    Vec3 plane_point, plane_u, plane_v, plane_n;  ///< u, v scaled by 1/size
    PhaseView phase;  ///< the phase its scattering sees (averaged over its disc)
    /// Multiple scattering by octaves (MarchParams::octaves): octave i's
    /// shadow exp(−octave_k[i]·τ), octave_k[i] = a^i·K_dsm, and its phase
    /// with eccentricity c^i (octave_phase[0] is phase). 1: single.
    int octaves = 1;
    float octave_k[kMaxOctaves] = {};
    PhaseView octave_phase[kMaxOctaves];
    /// Full multiple scattering: the light's source (data null: none),
    /// and the radiance it is per unit of: the light's own, or, for a
    /// source traced from a group of lights (an environment light's
    /// directions), the group's summed I · C_light · C^S.
    MsView ms;
    Vec3 ms_radiance;
    /// A distant light whose single scattering sums the phases of several
    /// directions (LightDesc::phase_directions, weights summing to 1):
    /// lobe_phase (the same phase, no disc) at each. 0: phase at dir. Read
    /// once per ray, so last: the per-sample fields above keep their lines.
    int lobes = 0;
    Vec3 lobe_dir[light::kMaxPhaseDirections];
    float lobe_w[light::kMaxPhaseDirections] = {};
    PhaseView lobe_phase;
};

CUMULO_HOSTDEV inline float bilinear(const float* img, int w, int h, float u, float v)
{
    // u, v in [0, 1] over the image (v = 0 the top row), clamped at edges.
    float x = u * float(w) - 0.5f, y = v * float(h) - 0.5f;
    x = x < 0.f ? 0.f : (x > float(w - 1) ? float(w - 1) : x);
    y = y < 0.f ? 0.f : (y > float(h - 1) ? float(h - 1) : y);
    const int x0 = int(x), y0 = int(y);
    const int x1 = x0 + 1 < w ? x0 + 1 : x0, y1 = y0 + 1 < h ? y0 + 1 : y0;
    const float fx = x - float(x0), fy = y - float(y0);
    const float a = img[y0 * w + x0] + fx * (img[y0 * w + x1] - img[y0 * w + x0]);
    const float b = img[y1 * w + x0] + fx * (img[y1 * w + x1] - img[y1 * w + x0]);
    return a + fy * (b - a);
}

/// Light arriving at X from one light, apart from its shadow: the factor f
/// of the spot cone, decay and gobo (the light's radiance times f times
/// exp(−K_dsm τ) arrives), and wi, the direction the light travels. @a fi
/// is X in the frustum's index space (used by a near-plane gobo).
CUMULO_HOSTDEV CUMULO_INLINE float light_factor(const LightView& L, Vec3 X, Vec3 fi, Vec3& wi)
{
    float f = 1.f;
    if (L.type == light::LightType::Distant) {
        wi = L.dir;
    } else {
        const Vec3 d = X - L.pos;
        const float dist = length(d);
        wi = dist > 0.f ? d * (1.f / dist) : L.dir;
        if (L.decay == light::Decay::Linear) f /= (dist > 1e-6f ? dist : 1e-6f);
        else if (L.decay == light::Decay::Quadratic) f /= (dist > 1e-6f ? dist * dist : 1e-12f);
        if (L.type == light::LightType::Spot) {
            const float c = dot(wi, L.dir);
            if (c <= L.cos_outer) return 0.f;
            if (c < L.cos_inner) {
                const float t = (c - L.cos_outer) / (L.cos_inner - L.cos_outer);
                f *= t * t * (3.f - 2.f * t);
            }
        }
    }
    if (L.gobo_mode == LightView::GoboMode::NearPlane && L.shadow == light::ShadowGrid::Frustum) {
        const float u = fi.x / float(L.frustum.nx - 1), v = 1.f - fi.y / float(L.frustum.ny - 1);
        f *= bilinear(L.gobo, L.gobo_w, L.gobo_h, u, v);
    } else if (L.gobo_mode == LightView::GoboMode::WorldPlane) {
        // Where the path from X toward the light crosses the gobo plane.
        const Vec3 toward = L.type == light::LightType::Distant ? wi * -1.f : L.pos - X;
        const float den = dot(toward, L.plane_n);
        if (abs_f(den) > 1e-12f) {
            const float s = dot(L.plane_point - X, L.plane_n) / den;
            if (s > 0.f && (L.type == light::LightType::Distant || s < 1.f)) {
                const Vec3 H = X + toward * s - L.plane_point;
                const float u = dot(H, L.plane_u) + 0.5f, v = 0.5f - dot(H, L.plane_v);
                if (u >= 0.f && u <= 1.f && v >= 0.f && v <= 1.f) f *= bilinear(L.gobo, L.gobo_w, L.gobo_h, u, v);
            }
        }
    }
    return f;
}

} // namespace cumulo::render
