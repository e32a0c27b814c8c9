/// @file renderer.cpp
/// @brief The frame loop: density and light views, TBB over tiles.
#include "cumulo/render/renderer.h"
#include "cumulo/render/multiple_scattering.h"
#include "cumulo/error.h"
#include "cumulo/memory.h"
#include "cumulo/render/kernels/shade.h"
#include "cumulo/threads.h"

#include <tbb/blocked_range2d.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <cmath>
#include <set>
#include <sstream>

namespace cumulo::render {

namespace {

Vec3 v3(const double d[3]) { return {float(d[0]), float(d[1]), float(d[2])}; }

/// The render's phase function.
PhaseDesc scene_phase(const RenderSettings& S)
{
    PhaseDesc p;
    p.kind = S.phase;
    p.g = S.phase_g;
    p.g2 = S.phase_g2;
    p.w = S.phase_w;
    p.droplet_um = S.droplet_um;
    return p;
}

} // namespace

PhaseDesc light_phase(const light::LightDesc& D, const RenderSettings& S)
{
    PhaseDesc p = scene_phase(S);
    if (D.phase != PhaseKind::Inherit) p.kind = D.phase;
    if (!std::isnan(D.phase_g)) p.g = D.phase_g;
    if (!std::isnan(D.phase_g2)) p.g2 = D.phase_g2;
    if (!std::isnan(D.phase_w)) p.w = D.phase_w;
    if (!std::isnan(D.droplet_um)) p.droplet_um = D.droplet_um;
    return p;
}

void validate_light(const light::LightDesc& L)
{
    const std::string w = "light '" + L.name + "': ";
    auto finite3 = [](const double* v) { return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]); };
    if (L.name.empty()) throw InputError("a light needs a name");
    validate_layer_name(L.name, "light name");
    if (!finite3(L.color) || L.color[0] < 0 || L.color[1] < 0 || L.color[2] < 0)
        throw InputError(w + "color must be finite and >= 0");
    if (!std::isfinite(L.intensity) || L.intensity < 0) throw InputError(w + "intensity must be finite and >= 0");
    if (!std::isfinite(L.dsm_k) || L.dsm_k < 0) throw InputError(w + "dsm_k must be finite and >= 0");
    if (!finite3(L.position)) throw InputError(w + "position must be finite");
    if (!finite3(L.direction)) throw InputError(w + "direction must be finite");
    if (L.type != light::LightType::Point) {
        const double l = std::sqrt(L.direction[0] * L.direction[0] + L.direction[1] * L.direction[1] +
                                   L.direction[2] * L.direction[2]);
        if (!(l > 0)) throw InputError(w + "direction must not be zero");
    }
    if (L.type == light::LightType::Spot &&
        (!(L.cone > 0 && L.cone < 179) || !(L.penumbra >= 0) || L.penumbra > 0.5 * L.cone))
        throw InputError(w + "cone must be in (0, 179) degrees and penumbra in [0, cone/2]");
    if (L.shadow == light::ShadowGrid::Box && L.box_voxel_size < 0)
        throw InputError(w + "box_voxel_size must be > 0 (or 0 for automatic)");
    if (!(L.angle >= 0.0 && L.angle <= 90.0)) throw InputError(w + "angle must be in [0, 90] degrees");
    // (x, y, z, weight) lists: at most `most`, each finite, not zero, weight
    // >= 0, the weights not all 0.
    auto check_directions = [&](const std::vector<std::array<double, 4>>& dirs, const char* field, int most) {
        if (dirs.empty()) return;
        if (dirs.size() > size_t(most)) throw InputError(w + field + ": at most " + std::to_string(most));
        double sum = 0.0;
        for (const auto& d : dirs) {
            if (!(std::isfinite(d[0]) && std::isfinite(d[1]) && std::isfinite(d[2]) && std::isfinite(d[3]) &&
                  d[3] >= 0.0 && d[0] * d[0] + d[1] * d[1] + d[2] * d[2] > 0.0))
                throw InputError(w + field + " must be (x, y, z, weight): finite, not zero, weight >= 0");
            sum += d[3];
        }
        if (!(sum > 0.0)) throw InputError(w + field + "' weights must not all be 0");
    };
    check_directions(L.shadow_directions, "shadow_directions", light::kMaxShadowDirections);
    check_directions(L.phase_directions, "phase_directions", light::kMaxPhaseDirections);
    // The phase fields the light sets (the others, NaN, are the render's).
    const std::pair<const char*, double> own[] = {
        {"phase_g", L.phase_g}, {"phase_g2", L.phase_g2}, {"phase_w", L.phase_w}, {"droplet_um", L.droplet_um}};
    for (const auto& [field, v] : own)
        if (!std::isnan(v)) validate_phase_field(field, v, "light '" + L.name + "':");
}

void validate_layer_name(const std::string& name, const std::string& what)
{
    // The name becomes the EXR layer <name>.R/.G/.B: letters, digits and
    // '_' (a space or a '.' is a layer Nuke splits or mangles), and none of
    // the names Nuke and OpenEXR readers take for their own channels.
    bool ok = !name.empty() && !(name[0] >= '0' && name[0] <= '9');
    for (char c : name)
        ok = ok && ((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_');
    if (!ok)
        throw InputError(what + " '" + name +
                         "': use letters, digits and '_' (not starting with a digit): it becomes the EXR layer '" +
                         name + ".R'");
    // The beauty's channels exactly; Nuke's own layer names in any case.
    const bool channel = name == "R" || name == "G" || name == "B" || name == "A" || name == "Z";
    static const char* const reserved[] = {"rgb",     "rgba",     "alpha", "depth",  "deep", "motion",
                                           "forward", "backward", "mask",  "beauty", "zback"};
    std::string lower = name;
    for (char& c : lower) c = char(c >= 'A' && c <= 'Z' ? c - 'A' + 'a' : c);
    bool taken = channel;
    for (const char* r : reserved) taken = taken || lower == r;
    if (taken) throw InputError(what + " '" + name + "' is a channel or layer name EXR readers use themselves");
}

std::vector<int> light_layers(const std::vector<RenderLight>& lights, std::vector<std::string>* names)
{
    std::vector<std::string> order;
    std::vector<int> out;
    for (const RenderLight& l : lights) {
        const std::string& name = l.layer.empty() ? l.desc.name : l.layer;
        if (!l.layer.empty()) {
            validate_layer_name(l.layer, "light '" + l.desc.name + "': layer");
            for (const RenderLight& o : lights)
                if (o.desc.name == l.layer && o.layer != l.layer)
                    throw InputError("light '" + l.desc.name + "': layer '" + l.layer +
                                     "' is the name of another light, whose pass is its own");
        }
        const auto it = std::find(order.begin(), order.end(), name);
        out.push_back(int(it - order.begin()));
        if (it == order.end()) order.push_back(name);
    }
    if (names) *names = std::move(order);
    return out;
}

double disc_angle(const light::LightDesc& D) { return D.type == light::LightType::Distant ? D.angle : 0.0; }

light::MultipleScattering multiple_scattering_of(const light::LightDesc& D, const RenderSettings& S)
{
    return D.multiple_scattering != light::MultipleScattering::Inherit ? D.multiple_scattering : S.multiple_scattering;
}

OctaveParams octave_params(const RenderSettings& S)
{
    // Fitted on the demo cloud's four lightings (bench/octave_fit.py --fit,
    // least Σ (log mean ratio)² + L1²; BENCHMARKS.md): the light-only
    // model's best is N 5, a 0.45, b 1.0; the camera model's N 3, a 0.4,
    // b 0.7 (its own best, N 6 / 0.7 / 0.95, costs twice the octaves).
    OctaveParams O;
    O.octaves = S.octaves > 0 ? S.octaves : (S.octave_camera ? 3 : 5);
    O.extinction = !std::isnan(S.octave_extinction) ? S.octave_extinction : (S.octave_camera ? 0.4 : 0.45);
    O.scattering = !std::isnan(S.octave_scattering) ? S.octave_scattering : (S.octave_camera ? 0.7 : 1.0);
    // c on the validation set's dual-HG and Mie cases (bench/octave_phase_fit.py).
    O.eccentricity = !std::isnan(S.octave_eccentricity) ? S.octave_eccentricity : (S.octave_camera ? 0.5 : 0.65);
    return O;
}

bool uses_octaves(const light::LightDesc& D, const RenderSettings& S)
{
    return multiple_scattering_of(D, S) == light::MultipleScattering::Octaves && octave_params(S).octaves > 1;
}

double dsm_read_k(const light::LightDesc& D, const RenderSettings& S)
{
    if (uses_octaves(D, S)) {
        const OctaveParams O = octave_params(S);
        return D.dsm_k * std::pow(O.extinction, O.octaves - 1);
    }
    return D.dsm_k * ms_delta_m_scale(D, S);
}

void validate_settings(const RenderSettings& S)
{
    auto positive = [](double v, const char* f) {
        if (!(v > 0.0) || !std::isfinite(v)) throw InputError(std::string("render setting ") + f + " must be > 0");
    };
    if (!(S.step > 0.0) && !(S.step_world > 0.0)) throw InputError("render setting step must be > 0");
    positive(S.K, "K");
    positive(S.density_scale, "density_scale");
    if (!(S.cutoff >= 0.0 && S.cutoff < 1.0)) throw InputError("render setting cutoff must be in [0, 1)");
    if (!(S.dsm_lookup_spacing >= 0.0 && S.dsm_lookup_spacing <= 4.0))
        throw InputError("render setting dsm_lookup_spacing must be in [0, 4] (shadow-map voxels; 0: every step)");
    validate_phase(scene_phase(S), "render setting");
    if (S.multiple_scattering == light::MultipleScattering::Inherit)
        throw InputError("render setting multiple_scattering must be none, octaves or full");
    if (!(S.ms_photons >= 1000.0 && S.ms_photons <= 1e10) || S.ms_photons != std::floor(S.ms_photons))
        throw InputError("render setting ms_photons must be a whole number in [1000, 1e10]");
    if (S.ms_voxel < 0 || S.ms_voxel > 32)
        throw InputError("render setting ms_voxel must be 1..32 (density voxels), or 0: automatic");
    if (!(S.ms_delta_m >= 0.0 && S.ms_delta_m <= 30.0))
        throw InputError("render setting ms_delta_m must be in [0, 30] (degrees)");
    if (S.ms_max_bounces < 1 || S.ms_max_bounces > (1 << 24))
        throw InputError("render setting ms_max_bounces must be 1..16777216");
    if (S.ground) {
        if (!std::isfinite(S.ground_height)) throw InputError("render setting ground_height must be finite");
        for (int c = 0; c < 3; ++c)
            if (!(S.ground_albedo[c] >= 0.0 && S.ground_albedo[c] <= 1.0))
                throw InputError("render setting ground_albedo must be in [0, 1]");
        if (!(S.ground_radius >= 0.0) || !std::isfinite(S.ground_radius))
            throw InputError("render setting ground_radius must be >= 0 (0: automatic)");
    }
    // (0 and NaN: unset, the fitted values; octave_params.)
    if (S.octaves < 0 || S.octaves > kMaxOctaves) throw InputError("render setting octaves must be 1..8");
    if (!std::isnan(S.octave_extinction) && !(S.octave_extinction > 0.0 && S.octave_extinction <= 1.0))
        throw InputError("render setting octave_extinction must be in (0, 1]");
    if (!std::isnan(S.octave_scattering) && !(S.octave_scattering > 0.0 && S.octave_scattering <= 1.0))
        throw InputError("render setting octave_scattering must be in (0, 1]");
    if (!std::isnan(S.octave_eccentricity) && !(S.octave_eccentricity >= 0.0 && S.octave_eccentricity <= 1.0))
        throw InputError("render setting octave_eccentricity must be in [0, 1]");
    for (int c = 0; c < 3; ++c)
        if (!(S.color[c] >= 0.0) || !std::isfinite(S.color[c])) throw InputError("render setting color must be >= 0");
    if (S.tile < 1 || S.tile > 1024) throw InputError("render setting tile must be 1..1024");
}

/// One light as the kernel reads it: radiance (colour × intensity ×
/// material), geometry, its shadow map's view and its gobo.
LightView light_view(const RenderLight& light, const RenderSettings& S, std::vector<std::vector<float>>& tables)
{
    const light::LightDesc& D = light.desc;
    LightView L;
    const PhaseDesc phase = light_phase(D, S);
    const double angle = disc_angle(D);
    if (!is_isotropic(phase)) {
        tables.push_back(phase_table(phase, angle));
        L.phase.table = tables.back().data();
        // A distant light's single scattering summing its
        // phase_directions' phases (each a point: they stand for parts of
        // its disc), per ray (kernels/march.h).
        if (D.type == light::LightType::Distant && !D.phase_directions.empty() && !uses_octaves(D, S)) {
            tables.push_back(phase_table(phase, 0.0));
            L.lobe_phase.table = tables.back().data();
            for (const auto& d : light::spread(D.phase_directions)) {
                L.lobe_dir[L.lobes] = normalize(v3(d.data()));
                L.lobe_w[L.lobes] = float(d[3]);
                ++L.lobes;
            }
        }
    }
    if (uses_octaves(D, S)) {
        const OctaveParams O = octave_params(S);
        L.octaves = O.octaves;
        for (int i = 0; i < O.octaves; ++i) {
            L.octave_k[i] = float(std::pow(O.extinction, i) * D.dsm_k);
            PhaseDesc pi = phase;
            pi.eccentricity = std::pow(O.eccentricity, i);
            if (i == 0) {
                L.octave_phase[0] = L.phase;
            } else if (!is_isotropic(pi)) {
                tables.push_back(phase_table(pi, angle));
                L.octave_phase[i].table = tables.back().data();
            }
        }
    }
    if (uses_full(D, S) && light.ms) L.ms = light.ms->view();
    L.type = D.type;
    const float I = float(D.intensity);
    L.radiance = {I * float(D.color[0] * S.color[0]), I * float(D.color[1] * S.color[1]),
                  I * float(D.color[2] * S.color[2])};
    L.ms_radiance = L.radiance;
    if (light.ms && !std::isnan(light.ms->radiance[0]))  // per unit of the I·C it was built for
        L.ms_radiance = {float(light.ms->radiance[0] * S.color[0]), float(light.ms->radiance[1] * S.color[1]),
                         float(light.ms->radiance[2] * S.color[2])};
    L.dir = normalize(v3(D.direction));
    L.pos = v3(D.position);
    if (D.type == light::LightType::Spot) {
        L.cos_outer = float(std::cos(0.5 * D.cone * M_PI / 180.0));
        L.cos_inner = float(std::cos((0.5 * D.cone - D.penumbra) * M_PI / 180.0));
        if (L.cos_inner <= L.cos_outer) L.cos_inner = L.cos_outer + 1e-6f;
    }
    L.decay = D.decay;
    // Full multiple scattering with delta-M (RenderSettings::ms_delta_m):
    // the light its phase scatters within the forward cap flies on with the
    // unscattered light, which then meets the extinction (1 − f ω̄)·K_dsm;
    // the photons walk the same medium (multiple_scattering.cpp).
    L.dsm_k = float(D.dsm_k * ms_delta_m_scale(D, S));
    const light::DeepShadowMap* dsm = light.dsm;
    if (D.shadow != light::ShadowGrid::None) {
        if (!dsm || !dsm->bricks) throw InputError("light '" + D.name + "': its shadow map was not built");
        L.dsm = dsm->bricks->view;
        if (dsm->kind == light::ShadowGrid::Frustum) {
            L.shadow = light::ShadowGrid::Frustum;
            L.frustum = dsm->frustum;
            L.frustum_lookup = light::FrustumLookup(dsm->frustum);
        } else {
            L.shadow = light::ShadowGrid::Box;
            L.box = dsm->world_to_index;
        }
    }
    if (const io::Gobo* g = light.gobo) {
        L.gobo = g->data.data();
        L.gobo_w = g->width;
        L.gobo_h = g->height;
        if (L.shadow == light::ShadowGrid::Frustum) {
            L.gobo_mode = LightView::GoboMode::NearPlane;
        } else {
            L.gobo_mode = LightView::GoboMode::WorldPlane;
            const Vec3 n = normalize(v3(D.gobo_normal));
            Vec3 up = v3(D.gobo_up);
            up = normalize(up - n * dot(up, n));
            if (length(n) == 0.f || length(up) == 0.f)
                throw InputError("light '" + D.name + "': gobo plane needs a normal and an up not parallel to it");
            const Vec3 right = normalize(cross(up, n));
            L.plane_point = v3(D.gobo_point);
            L.plane_n = n;
            L.plane_u = right * float(1.0 / D.gobo_size[0]);
            L.plane_v = up * float(1.0 / D.gobo_size[1]);
        }
    }
    return L;
}

namespace {

/// The march step in world units, after every render setting is checked.
double checked_step(const Volume& volume, const std::vector<RenderLight>& lights, const RenderSettings& S)
{
    if (lights.size() > size_t(PixelResult::kMaxLights))
        throw InputError("at most " + std::to_string(PixelResult::kMaxLights) +
                         " lights per render (an environment light counts its samples)");
    std::set<std::string> names;
    for (const auto& l : lights) {
        validate_light(l.desc);
        if (!names.insert(l.desc.name).second) throw InputError("two lights are named '" + l.desc.name + "'");
    }
    const double step = S.step_world > 0.0 ? S.step_world : S.step * volume.voxel_size;
    if (!(step > 0.0) || !std::isfinite(step)) throw InputError("render setting step must be > 0");
    if (step < 0.01 * volume.voxel_size) throw InputError("render setting step is below 1/100 voxel");
    validate_settings(S);
    for (const auto& l : lights) validate_phase(light_phase(l.desc, S), "light '" + l.desc.name + "':");
    return step;
}

/// The world distance between a light's shadow-map lookups along a camera
/// ray (LightView::lookup_spacing): dsm_lookup_spacing of the map's
/// smallest voxel side (a frustum's at its near plane, where its voxels are
/// smallest); 0, a lookup at every step, where that is under two steps
/// (LookupAnchors would take every sample anyway).
float lookup_spacing(const RenderLight& light, const RenderSettings& S, double step)
{
    const light::DeepShadowMap* dsm = light.dsm;
    if (!(S.dsm_lookup_spacing > 0.0) || !dsm || light.desc.shadow == light::ShadowGrid::None) return 0.f;
    double side = 0.0;
    if (dsm->kind == light::ShadowGrid::Frustum) {
        const light::FrustumMap& f = dsm->frustum;
        side = std::min(f.width / double(f.nx - 1), f.depth * f.width / double(f.nz - 1));
    } else if (dsm->grid) {
        const openvdb::Vec3d v = dsm->grid->voxelSize();
        side = std::min({v[0], v[1], v[2]});
    }
    const double spacing = S.dsm_lookup_spacing * side;
    return spacing >= 2.0 * step && std::isfinite(spacing) ? float(spacing) : 0.f;
}

/// R G B A, then <layer>.R/.G/.B per layer, then Z (the EXR's layout).
std::vector<std::string> image_channels(const std::vector<std::string>& layers)
{
    std::vector<std::string> channels = {"R", "G", "B", "A"};
    for (const auto& l : layers)
        for (const char* c : {".R", ".G", ".B"}) channels.push_back(l + c);
    channels.push_back("Z");
    return channels;
}

/// The interleaved maps of packed box lights; the views point into them,
/// so they live as long as the march.
struct Packs {
    std::vector<std::vector<float>> values, ks;
};

/// Box lights sharing one map and brick layout are packed (kPack per
/// voxel): one lookup serves them all (march.h, packed_depths).
void pack_box_lights(const std::vector<RenderLight>& lights, std::vector<LightView>& views, const RenderSettings& S,
                     Packs& packs)
{
    packs.values.reserve(views.size());
    packs.ks.reserve(views.size());
    auto same_layout = [](const LightView& a, const LightView& b) {
        if (std::memcmp(&a.box, &b.box, sizeof(Affine)) != 0) return false;
        for (int k = 0; k < 3; ++k)
            if (a.dsm.c0[k] != b.dsm.c0[k] || a.dsm.n[k] != b.dsm.n[k]) return false;
        const size_t cells = size_t(a.dsm.n[0]) * size_t(a.dsm.n[1]) * size_t(a.dsm.n[2]);
        return a.dsm.index == b.dsm.index || std::memcmp(a.dsm.index, b.dsm.index, cells * sizeof(std::int32_t)) == 0;
    };
    std::vector<bool> taken(views.size(), false);
    for (size_t i = 0; i < views.size(); ++i) {
        if (views[i].shadow != light::ShadowGrid::Box || taken[i]) continue;
        std::vector<size_t> members = {i};
        for (size_t j = i + 1; j < views.size() && members.size() < size_t(kPack); ++j)
            if (views[j].shadow == light::ShadowGrid::Box && !taken[j] && same_layout(views[i], views[j]))
                members.push_back(j);
        if (members.size() < 2) continue;
        const size_t nvals = lights[i].dsm->bricks->data.size();
        if (double(nvals) * kPack * 4.0 > 256.0 * 1024 * 1024) continue;  // keep packs small
        std::vector<float> packed(nvals * kPack, 0.f);
        for (size_t g = 0; g < members.size(); ++g) {
            const auto& src = lights[members[g]].dsm->bricks->data;
            if (src.size() != nvals) {
                packed.clear();
                break;
            }
            for (size_t v = 0; v < nvals; ++v) packed[v * kPack + g] = src[v];
        }
        if (packed.empty()) continue;
        packs.values.push_back(std::move(packed));
        // Shadow only (isotropic phase, no cone, decay or gobo): the
        // pack's sums are formed in its lookup pass.
        bool plain = true;
        std::vector<float> ks(kPack, 0.f);
        for (size_t g = 0; g < members.size(); ++g) {
            const LightView& V = views[members[g]];
            plain = plain && V.type != light::LightType::Spot && V.decay == light::Decay::None &&
                V.gobo_mode == LightView::GoboMode::None && !V.phase.table && V.octaves <= 1 && !V.ms.data;
            ks[g] = V.dsm_k;
        }
        packs.ks.push_back(std::move(ks));
        for (size_t g = 0; g < members.size(); ++g) {
            taken[members[g]] = true;
            views[members[g]].packed = packs.values.back().data();
            views[members[g]].pack_slot = int(g);
            views[members[g]].pack_k = plain ? packs.ks.back().data() : nullptr;
        }
    }
}

MarchParams march_params(const RenderSettings& S, double step, const std::vector<LightView>& views)
{
    MarchParams P;
    bool octaves = false;
    for (const LightView& v : views) octaves = octaves || v.octaves > 1;
    if (octaves) {
        // Octave i: extinction a^i, scattering b^i (albedo (b/a)^i where
        // the camera sees the octave's extinction, weight b^i where only
        // the light does), normalised by Σ b^k so that a thin wisp is
        // single scattering.
        const OctaveParams O = octave_params(S);
        P.octaves = O.octaves;
        double norm = 0.0;
        for (int i = 0; i < O.octaves; ++i) norm += std::pow(O.scattering, i);
        const double wb = S.octave_camera ? O.scattering / O.extinction : O.scattering;
        for (int i = 0; i < O.octaves; ++i) {
            P.octave_a[i] = float(std::pow(O.extinction, i));
            P.octave_w[i] = float(std::pow(wb, i) / norm);
        }
    }
    P.step = float(step);
    P.K = float(S.K);
    P.density_scale = float(S.density_scale);
    P.cutoff = float(S.cutoff);
    P.seed = S.seed;
    P.jitter = S.jitter;
    P.octave_strides = S.octave_strides;
    P.octave_camera = S.octave_camera;
    return P;
}

DeepParams deep_params(const RenderSettings& S, bool enabled)
{
    DeepParams DP;
    DP.enabled = enabled;
    DP.per_light = S.deep_per_light;
    DP.max_alpha = float(S.deep_max_alpha);
    DP.max_steps = S.deep_max_steps;
    if (DP.enabled && (!(DP.max_alpha > 0.f && DP.max_alpha <= 0.9f) || DP.max_steps < 1))
        throw InputError("deep settings: max_alpha must be in (0, 0.9] and max_steps >= 1");
    return DP;
}

/// The frame in tiles of S.tile pixels.
struct Tiles {
    int size, nx, ny;
    Tiles(const Camera& c, int tile) : size(tile), nx((c.width + tile - 1) / tile), ny((c.height + tile - 1) / tile) {}
};

/// Deep samples of one tile, its pixels row by row.
struct TileDeep {
    std::vector<float> data;
    std::vector<std::uint32_t> counts;
};

struct Counters {
    std::uint64_t samples = 0, lookups = 0;
};

/// The CPU driver: TBB over tiles, each pixel through shade_pixel. A
/// pixel's deep samples are marched into a per-thread buffer (grown and the
/// pixel marched again when they do not fit) and appended to its tile's.
void march_tiles(const FrameView& F, const Tiles& T, io::Image& img, std::vector<TileDeep>& tile_deep,
                 tbb::enumerable_thread_specific<Counters>& counters, RenderControl* control)
{
    const Camera& camera = F.camera;
    const int nc = img.channel_count();
    const int stride = deep_stride(F.deep, F.nlights);
    tbb::parallel_for(tbb::blocked_range2d<int>(0, T.ny, 1, 0, T.nx, 1), [&](const tbb::blocked_range2d<int>& r) {
        PixelResult px;
        Counters& cnt = counters.local();
        std::vector<float> buffer;
        DeepSink sink;
        for (int by = r.rows().begin(); by != r.rows().end(); ++by)
            for (int bx = r.cols().begin(); bx != r.cols().end(); ++bx) {
                if (control && control->cancel.load(std::memory_order_relaxed)) return;
                const int x1 = std::min(camera.width, (bx + 1) * T.size);
                const int y1 = std::min(camera.height, (by + 1) * T.size);
                TileDeep* td = F.deep.enabled ? &tile_deep[size_t(by) * T.nx + bx] : nullptr;
                for (int y = by * T.size; y < y1; ++y)
                    for (int x = bx * T.size; x < x1; ++x) {
                        float* o = &img.data[(size_t(y) * camera.width + x) * nc];
                        if (!td) {
                            shade_pixel(F, x, y, px, o);
                        } else {
                            if (buffer.empty()) buffer.resize(size_t(256) * stride);
                            sink.data = buffer.data();
                            sink.capacity = int(buffer.size() / size_t(stride));
                            shade_pixel(F, x, y, px, o, &sink);
                            if (sink.count > sink.capacity) {
                                buffer.resize(size_t(sink.count) * stride);
                                sink.data = buffer.data();
                                sink.capacity = sink.count;
                                cnt.samples += px.samples;  // the first march counts too
                                cnt.lookups += px.lookups;
                                shade_pixel(F, x, y, px, o, &sink);
                            }
                            td->data.insert(td->data.end(), buffer.begin(),
                                            buffer.begin() + std::ptrdiff_t(sink.count) * stride);
                            td->counts.push_back(std::uint32_t(sink.count));
                        }
                        cnt.samples += px.samples;
                        cnt.lookups += px.lookups;
                    }
                if (control) control->tiles_done.fetch_add(1, std::memory_order_relaxed);
            }
    });
}

/// The tiles' deep samples as one deep image, in pixel order.
void stitch_deep(const std::vector<TileDeep>& tile_deep, const Tiles& T, const Camera& camera,
                 const std::vector<std::string>& layers, const std::vector<int>& layer_of, const DeepParams& DP,
                 io::DeepImage& deep)
{
    deep.width = camera.width;
    deep.height = camera.height;
    deep.channels = {"R", "G", "B", "A", "Z", "ZBack"};
    if (DP.per_light)
        for (const auto& l : layers)
            for (const char* c : {".R", ".G", ".B"}) deep.channels.push_back(l + c);
    // The march's samples hold one RGB per light; lights sharing a layer
    // are summed into it here.
    const bool grouped = DP.per_light && layers.size() != layer_of.size();
    const size_t snc = grouped ? 6 + 3 * layer_of.size() : deep.channels.size();
    const size_t dnc = deep.channels.size(), npix = size_t(camera.width) * camera.height;
    deep.count.assign(npix, 0);
    deep.offset.assign(npix, 0);
    // Tiles hold their pixels row by row; map them back to the image.
    std::vector<const float*> first(npix, nullptr);
    for (int by = 0; by < T.ny; ++by)
        for (int bx = 0; bx < T.nx; ++bx) {
            const TileDeep& td = tile_deep[size_t(by) * T.nx + bx];
            const float* p = td.data.data();
            size_t k = 0;
            const int x1 = std::min(camera.width, (bx + 1) * T.size);
            const int y1 = std::min(camera.height, (by + 1) * T.size);
            for (int y = by * T.size; y < y1; ++y)
                for (int x = bx * T.size; x < x1; ++x, ++k) {
                    const size_t pix = size_t(y) * camera.width + x;
                    deep.count[pix] = td.counts[k];
                    first[pix] = p;
                    p += size_t(td.counts[k]) * snc;
                }
        }
    std::uint64_t total = 0;
    for (size_t i = 0; i < npix; ++i) {
        deep.offset[i] = std::uint32_t(total);
        total += deep.count[i];
    }
    if (total > 0xffffffffull) throw InputError("deep image has more than 4 billion samples");
    deep.data.resize(total * dnc);
    for (size_t i = 0; i < npix; ++i) {
        if (!deep.count[i]) continue;
        if (!grouped) {
            std::copy(first[i], first[i] + size_t(deep.count[i]) * dnc,
                      deep.data.begin() + size_t(deep.offset[i]) * dnc);
            continue;
        }
        for (std::uint32_t s = 0; s < deep.count[i]; ++s) {
            const float* src = first[i] + size_t(s) * snc;
            float* dst = deep.data.data() + (size_t(deep.offset[i]) + s) * dnc;
            std::copy(src, src + 6, dst);
            std::fill(dst + 6, dst + dnc, 0.f);
            for (size_t l = 0; l < layer_of.size(); ++l)
                for (int c = 0; c < 3; ++c) dst[6 + 3 * layer_of[l] + c] += src[6 + 3 * l + c];
        }
    }
}

} // namespace

io::Image render(const Volume& volume, const Camera& camera, const std::vector<RenderLight>& lights,
                 const RenderSettings& S, RenderControl* control, RenderStats* stats, io::DeepImage* deep)
{
    const auto t_start = std::chrono::steady_clock::now();
    const double step = checked_step(volume, lights, S);
    std::vector<std::string> layers;
    const std::vector<int> layer_of = light_layers(lights, &layers);
    const std::vector<std::string> channels = image_channels(layers);
    check_memory(double(camera.width) * camera.height * channels.size() * 4.0 * 1.2,
                 "an image of " + std::to_string(camera.width) + "x" + std::to_string(camera.height),
                 "lower the image resolution");

    std::vector<LightView> views;
    views.reserve(lights.size());
    std::vector<std::vector<float>> phase_tables;  // the views point into them
    phase_tables.reserve(lights.size() * (kMaxOctaves + 1));  // no reallocation: views point into it
    // Each full multiple-scattering source as this camera sees it through
    // its light's phase (multiple_scattering.h); the views point into them.
    std::vector<std::vector<float>> ms_views;
    ms_views.reserve(lights.size());
    for (const RenderLight& l : lights) {
        if (uses_full(l.desc, S) && !l.ms)
            throw InputError("light '" + l.desc.name + "': its multiple-scattering source was not built");
        views.push_back(light_view(l, S, phase_tables));
        const PhaseDesc phase = light_phase(l.desc, S);
        if (views.back().ms.data && !is_isotropic(phase)) {
            ms_views.push_back(resolve_ms_view(*l.ms, phase, camera.position));
            views.back().ms.data = ms_views.back().data();
        }
    }
    for (size_t i = 0; i < lights.size(); ++i) views[i].lookup_spacing = lookup_spacing(lights[i], S, step);
    Packs packs;
    pack_box_lights(lights, views, S, packs);
    FrameView F;
    F.camera = camera;
    F.density = density_view(volume);
    F.lights = views.data();
    F.nlights = int(views.size());
    if (layers.size() != lights.size()) {
        F.layer = layer_of.data();
        F.nlayers = int(layers.size());
    }
    F.params = march_params(S, step, views);
    F.deep = deep_params(S, deep != nullptr);
    if (F.deep.enabled && F.params.octaves > 1 && F.params.octave_camera)
        throw InputError("deep output with multiple_scattering=\"octaves\" and octave_camera is not supported (its "
                         "octaves see through the cloud's alpha): render the deep image with octave_camera=false or "
                         "multiple_scattering=\"none\"");
    const DeepParams& DP = F.deep;

    // Every value of every pixel is written by the march (in parallel,
    // where its pages are first touched).
    io::Image img(camera.width, camera.height, channels, /*zero=*/false);
    const Tiles T(camera, S.tile);
    if (control) {
        control->tiles_total = T.nx * T.ny;
        control->tiles_done = 0;
    }
    tbb::enumerable_thread_specific<Counters> counters;
    std::vector<TileDeep> tile_deep(DP.enabled ? size_t(T.nx) * T.ny : 0);
    march_tiles(F, T, img, tile_deep, counters, control);
    if (control && control->cancel.load()) throw Error("cancelled");
    if (deep) stitch_deep(tile_deep, T, camera, layers, layer_of, DP, *deep);
    if (stats) {
        stats->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
        stats->density_lookups = stats->dsm_lookups = 0;
        for (const Counters& c : counters) {
            stats->density_lookups += c.samples;
            stats->dsm_lookups += c.lookups;
        }
        stats->threads = allowed_threads();
    }
    return img;
}

} // namespace cumulo::render
