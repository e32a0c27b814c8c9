/// @file march.h
/// @brief The ray-marching kernel (thesis eqs. 3.5–3.8 with the light term
///        of eq. 3.10), as plain structs; with full multiple scattering a
///        light adds T (1 − ΔT) I C_l C^S M(X), its photon-traced source
///        (ms_source.h).
///
/// Per step Δs along a camera ray, with σ = K·ρ(X):
///   ΔT = exp(−σ Δs)                                            (3.6)
///   L_l += T · (1 − ΔT) · I_l C_l C^S · p(θ) · exp(−K_dsm,l DSM_l(X)) · g_l(X)   (3.7, 3.10)
///   T  *= ΔT                                                   (3.8)
/// T·(1 − ΔT) is exact for density and light constant over the step
/// (Hillaire 2016's energy-conserving form with S = σ C). p(θ) is
/// Henyey–Greenstein scaled by 4π (1 for isotropic: the thesis's model), g_l
/// the gobo and the spot cone and decay. Samples sit at t = t_in + (n + ξ)Δs,
/// ξ a per-pixel hash of the seed: no banding, and the same image whatever
/// the tiling or thread count. Empty 8³ cells (no brick) are skipped by a
/// DDA over the brick map. A step whose optical depth K·ρ̂·Δs may exceed
/// max_step_tau (ρ̂ the largest density of the step and its two
/// neighbours) is split into n equal sub-steps sampled at their centres
/// (substep.h): a coarse, optically thick grid is marched in steps of
/// optical depth, a thin one exactly as before.
///
/// The pieces, one concept per header: light_view.h (a light, its cone,
/// decay and gobo), shadow.h (DSM lookups), phase.h, rng.h (the jitter),
/// deep_sink.h (deep samples); shade.h is the per-pixel function every
/// driver (the TBB tile loop, a CUDA grid) calls.
#pragma once
#include "cumulo/hostdev.h"
#include "cumulo/math.h"
#include "cumulo/render/camera.h"
#include "cumulo/render/kernels/bricks.h"
#include "cumulo/render/kernels/deep_sink.h"
#include "cumulo/render/kernels/fastmath.h"
#include "cumulo/render/kernels/light_view.h"
#include "cumulo/render/kernels/phase.h"
#include "cumulo/render/kernels/rng.h"
#include "cumulo/render/kernels/sampling.h"
#include "cumulo/render/kernels/shadow.h"
#include "cumulo/render/kernels/substep.h"

#include <cstdint>

namespace cumulo::render {

struct MarchParams {
    float step = 0.05f;        ///< world units
    float K = 1.f;             ///< extinction per unit density per world unit
    float density_scale = 1.f;
    float cutoff = 1e-3f;      ///< stop when T < cutoff
    float max_step_tau = kMaxStepTau;  ///< a step of larger optical depth is split (substep.h)
    std::uint32_t seed = 1;
    bool jitter = true;
    /// Multiple scattering by octaves (Wrenninge et al. 2013): octave i is
    /// the render with extinction scaled by octave_a[i] = a^i and
    /// scattering by b^i: along the camera ray T_i = T^(a^i), and a step
    /// adds T_i (1 − ΔT^(a^i)) · octave_w[i] (octave_w[i] = (b/a)^i / Σ b^k:
    /// albedo b^i/a^i, normalised so that a thin wisp is single
    /// scattering). Lights with LightView::octaves > 1 use them. 1: none.
    int octaves = 1;
    float octave_a[kMaxOctaves] = {};
    float octave_w[kMaxOctaves] = {};
    /// Octaves: once the camera's optical depth τ has put octaves 0..j−1
    /// out of sight (a^i τ > −ln cutoff: their transmittance T^(a^i) is
    /// below the cutoff), a sample stands for ⌊1/a^j⌋ steps, so that the
    /// octaves still in sight see about one step's optical depth per
    /// sample (a^j × the stride), as octave 0 does at the front; steps are
    /// split by the optical depth octave j sees. The march still goes on
    /// to where the last octave is out of sight. Off: every step, to the
    /// end. Measured in BENCHMARKS.md (issue 15): ~0.6× the lookups,
    /// within 0.2 % (L1) of a ¼-step march.
    bool octave_strides = true;
    /// Octaves: whether they scale the camera ray's extinction too (true:
    /// each octave the whole render with extinction a^i, as above) or only
    /// the light's (false; Hillaire 2016, "Physically based sky, atmosphere
    /// and cloud rendering in Frostbite"): one march, as single scattering,
    /// whose step adds T (1 − ΔT) Σ_i octave_w[i] exp(−a^i K_dsm τ) p_i
    /// (octave_w[i] = b^i / Σ b^k, so that a thin wisp is single
    /// scattering); no strides, and deep samples as single scattering's.
    bool octave_camera = true;
};

struct DensityView {
    BrickView bricks;
    Affine world_to_index;
    float lo[3], hi[3];       ///< index-space box to clip rays to
    /// The largest density a lookup can return: where K·max·Δs is within
    /// max_step_tau no step is split and the march takes the plain path.
    float max_density = 3.4e38f;
};

/// Per-pixel result.
struct PixelResult {
    static constexpr int kMaxLights = render::kMaxLights;
    Vec3 light[kMaxLights];
    float alpha = 0.f;
    float depth = 0.f;        ///< opacity-weighted mean camera depth; 0 if empty
    std::uint64_t samples = 0, lookups = 0;
};

/// Marches one camera ray through the density and every light. With
/// @a deep enabled and a @a sink, the ray's deep samples go to the sink
/// (see DeepSink for what happens when it is full).
CUMULO_HOSTDEV inline void march_ray(const Camera& cam, const DensityView& vol, const LightView* lights, int nlights,
                                     const MarchParams& P, int px, int py, PixelResult& out,
                                     const DeepParams* deep = nullptr, DeepSink* sink = nullptr)
{
    constexpr int kBatch = 64;
    // Octaves with strides flush every kOctaveBatch samples, so that the
    // stride follows the camera's optical depth (8, 16, 32, 64 measured:
    // 32 the fastest).
    constexpr int kOctaveBatch = 32;
    constexpr int kMaxStride = 64;
    // Per-light radiance (3 floats per light) of each lit sample of a batch,
    // for the deep samples; left uninitialised (64 × 3 × kMaxLights floats:
    // 48 KiB; only the entries of lit samples are written, then read).
    float Lbatch[kBatch][3 * PixelResult::kMaxLights];
    const bool want_deep = deep && deep->enabled && sink;
    OpenSample* open_sample = want_deep ? &sink->state : nullptr;
    if (open_sample) {
        open_sample->open = false;
        open_sample->T = 1.f;
        open_sample->steps = 0;
        open_sample->last = -1;
        open_sample->prev_z1 = -3.4e38f;
        sink->count = 0;
    }
    for (int l = 0; l < nlights; ++l) out.light[l] = Vec3{};
    out.alpha = 0.f;
    out.depth = 0.f;
    const Vec3 d = cam.direction(float(px) + 0.5f, float(py) + 0.5f);
    const Vec3 o = cam.position;
    const Vec3 oi = vol.world_to_index.point(o), di = vol.world_to_index.vector(d);
    // Clip to the index box and the camera's near/far range.
    float t0 = cam.near / dot(d, cam.forward), t1 = cam.far / dot(d, cam.forward);
    const float ov[3] = {oi.x, oi.y, oi.z}, dv[3] = {di.x, di.y, di.z};
    if (!clip_box(ov, dv, vol.lo, vol.hi, t0, t1)) return;
    const float xi = P.jitter ? hash01(std::uint32_t(px), std::uint32_t(py), P.seed) : 0.5f;
    const float ds = P.step;
    const Vec3 wo = d * -1.f;
    const float cos_fwd = dot(d, cam.forward);
    // A distant light's phase is the same all along the ray (its light
    // travels one way; the ray looks one way): once per ray, not per sample.
    float ray_phase[kMaxLights];
    for (int l = 0; l < nlights; ++l) {
        const LightView& L = lights[l];
        if (L.lobes > 0) {
            // Its parts' phases, each by its own angle to the ray (lobes are
            // set for a distant light of one octave only: light_view).
            float p = 0.f;
            for (int k = 0; k < L.lobes; ++k) p += L.lobe_w[k] * eval_phase(L.lobe_phase, L.lobe_dir[k], wo);
            ray_phase[l] = p;
        } else {
            ray_phase[l] = L.type == light::LightType::Distant && L.octaves <= 1 ? eval_phase(L.phase, L.dir, wo) : 1.f;
        }
    }
    float T = 1.f, wsum = 0.f, zsum = 0.f;
    // 3D DDA over 8³ cells in index space.
    Vec3 p = oi + di * t0;
    int cell[3] = {floor_int(p.x) >> 3, floor_int(p.y) >> 3, floor_int(p.z) >> 3};
    int stepc[3];
    float tmax[3], tdelta[3];
    const float pv[3] = {p.x, p.y, p.z};
    for (int a = 0; a < 3; ++a) {
        if (dv[a] > 0.f) {
            stepc[a] = 1;
            tmax[a] = t0 + ((float(cell[a]) + 1.f) * 8.f - pv[a]) / dv[a];
            tdelta[a] = 8.f / dv[a];
        } else if (dv[a] < 0.f) {
            stepc[a] = -1;
            tmax[a] = t0 + (float(cell[a]) * 8.f - pv[a]) / dv[a];
            tdelta[a] = -8.f / dv[a];
        } else {
            stepc[a] = 0;
            tmax[a] = 3.4e38f;
            tdelta[a] = 3.4e38f;
        }
    }
    // Samples are taken in batches of up to kBatch along the ray: their
    // densities, the step transmittances and each light's shadow
    // exponentials are computed in plain loops over the batch (which the
    // compiler vectorises), then accumulated in ray order, so the result is
    // the same as one sample at a time.
    float bt[kBatch], brho[kBatch], bdT[kBatch];
    long long bn[kBatch];
    // A batch's sub-steps where a step is split: positions, densities,
    // transmittances, lengths, and the index of the step they split.
    float st[kBatch], srho[kBatch], sdT[kBatch], sh[kBatch];
    long long sn[kBatch];
    // The density of the last sample of the previous batch (a neighbour of
    // this batch's first) and its index.
    float prev_rho = 0.f;
    long long prev_n = -2;  // the step after the previous batch's last
    int lit[kBatch];
    float lw[kBatch], lf[kBatch], ltau[kBatch];
    float lx[kBatch], ly[kBatch], lz[kBatch], fx[kBatch], fy[kBatch], fz[kBatch];
    float ptau[kPack][kBatch], px_[kBatch], py_[kBatch], pz_[kBatch];  // a light pack's depths
    float ltt[kBatch];                 // the lit samples' ray distances
    LookupAnchors<kBatch> anchors;     // where coarse maps are looked up (shadow.h)
    int pack_lookups = 0;              // a shadow-only pack's, counted for each of its lights
    float psum[kPack];  // a light pack's shadowed sums
    // Octaves: each lit sample's camera optical depth, each octave's step
    // weight, and a light's shadowed contribution.
    float ltc[kBatch], lst[kBatch], lc[kBatch];
    float lwo[kMaxOctaves][kBatch];
    const int no = P.octaves > 1 ? P.octaves : 1;
    // Octaves that scale the camera's extinction (MarchParams::octave_camera)
    // march on past single scattering's cutoff, each sample weighted per
    // octave; octaves of the light only march as single scattering does.
    const bool cam_oct = no > 1 && P.octave_camera;
    float tau_cam = 0.f;
    const float tau_cut = -log_fast(P.cutoff > 1e-30f ? P.cutoff : 1e-30f);
    const float tau_stop = cam_oct ? tau_cut / P.octave_a[no - 1] : 0.f;
    // Strides (MarchParams::octave_strides): base steps per sample, set at
    // batch ends from the lowest octave still in sight (`live`); the step
    // lengths of a strided batch, for shade().
    const bool strides = cam_oct && P.octave_strides;
    const int blim = strides ? kOctaveBatch : kBatch;
    int stride = 1, live = 0;
    float bh[kBatch];
    int nb = 0;
    bool done = false;
    // Local copies: the batch loops store to arrays the compiler cannot
    // prove apart from P, and would reload them every iteration.
    const float dscale = P.density_scale, Kds = P.K * ds;
    const float max_tau = P.max_step_tau;
    // Whether any step of this grid can be split (substep.h); if not, the
    // march is the plain one, step for step.
    const bool may_split = Kds * dscale * vol.max_density > max_tau;
    // Shades @a cnt samples in ray order: positions t_, densities rho_,
    // step transmittances dT_, step indices n_ and lengths h_ (nullptr: all
    // ds).
    auto shade = [&](const float* t_, const float* rho_, const float* dT_, const long long* n_, const float* h_,
                     int cnt) {
        // Which samples are lit, up to where the ray becomes opaque (for
        // octaves: where the last octave's T^(a^(N-1)) does).
        int m = 0;
        float Tk = T;
        if (cam_oct) {
            float tau = tau_cam;
            for (int k = 0; k < cnt; ++k) {
                if (rho_[k] <= 0.f) continue;
                lit[m] = k;
                lw[m] = Tk * (1.f - dT_[k]);
                ltc[m] = tau;
                lst[m] = (h_ ? P.K * h_[k] : Kds) * rho_[k];
                tau += lst[m];
                ++m;
                Tk *= dT_[k];
                if (tau > tau_stop) {
                    done = true;
                    break;
                }
            }
            tau_cam = tau;  // the camera's optical depth past the lit samples
            for (int i = 0; i < no; ++i) {
                const float ai = P.octave_a[i], wi = P.octave_w[i];
                for (int j = 0; j < m; ++j) lwo[i][j] = exp_fast(-ai * ltc[j]) * (1.f - exp_fast(-ai * lst[j])) * wi;
            }
        } else
            for (int k = 0; k < cnt; ++k) {
                if (rho_[k] <= 0.f) continue;
                lit[m] = k;
                lw[m] = Tk * (1.f - dT_[k]);
                ++m;
                Tk *= dT_[k];
                if (Tk < P.cutoff) {
                    done = true;
                    break;
                }
            }
        for (int j = 0; j < m; ++j) {
            const float tk = t_[lit[j]];
            ltt[j] = tk;
            lx[j] = o.x + d.x * tk;
            ly[j] = o.y + d.y * tk;
            lz[j] = o.z + d.z * tk;
        }
        anchors.spacing = -1.f;  // this batch's are built by the first light that needs them
        for (int l = 0; l < nlights; ++l) {
            const LightView& L = lights[l];
            // A map coarser than the step is looked up at anchors no
            // farther apart than its lookup_spacing, interpolated between
            // (shadow.h, LookupAnchors); a near-plane gobo is read at every
            // sample from the frustum coordinates, so its light is too.
            // (A pack whose lights go through light_factor, or with deep
            // output, is looked up at every sample.)
            const bool shadow_only_pack = L.pack_k && !want_deep;
            const bool anchored = L.lookup_spacing > 0.f && m > 2 && L.gobo_mode != LightView::GoboMode::NearPlane &&
                (!L.packed || shadow_only_pack);
            if (anchored && anchors.spacing != L.lookup_spacing) anchors.build(L.lookup_spacing, ltt, lx, ly, lz, m);
            if (shadow_only_pack) {
                // Only its shadow: the pack's sums, formed by its first light.
                if (L.pack_slot == 0 && anchored) {
                    pack_lookups = anchored_packed_sums(L, anchors, lx, ly, lz, lw, psum, m);
                } else if (L.pack_slot == 0) {
                    packed_sums(L, lx, ly, lz, lw, psum, m);
                    pack_lookups = m;
                }
                out.light[l] = out.light[l] + L.radiance * psum[L.pack_slot];
                out.lookups += std::uint64_t(pack_lookups);
                continue;
            }
            if (L.packed) {
                if (L.pack_slot == 0) packed_depths<kBatch>(L, lx, ly, lz, px_, py_, pz_, ptau, m);
                for (int j = 0; j < m; ++j) {
                    ltau[j] = ptau[L.pack_slot][j];
                    fx[j] = px_[j];
                    fy[j] = py_[j];
                    fz[j] = pz_[j];
                }
                out.lookups += std::uint64_t(m);
            } else if (anchored) {
                out.lookups += std::uint64_t(anchored_depths(L, anchors, lx, ly, lz, fx, fy, fz, ltau, m));
            } else {
                out.lookups += std::uint64_t(shadow_depths(L, lx, ly, lz, fx, fy, fz, ltau, m));
            }
            const bool local_phase = L.type != light::LightType::Distant && L.phase.table;
            const bool per_sample = L.type == light::LightType::Spot || L.decay != light::Decay::None ||
                L.gobo_mode != LightView::GoboMode::None || local_phase;
            if (L.octaves <= 1) {
                const float kd = L.dsm_k;
                for (int j = 0; j < m; ++j) lf[j] = exp_fast(-kd * ltau[j]);
                // Without a spot cone, decay or gobo, and with a distant
                // light's or an isotropic phase (ray_phase), the light has
                // nothing more to add per sample.
                if (per_sample)
                    for (int j = 0; j < m; ++j) {
                        Vec3 wi;
                        const float f = light_factor(L, Vec3{lx[j], ly[j], lz[j]}, Vec3{fx[j], fy[j], fz[j]}, wi);
                        lf[j] *= local_phase ? f * eval_phase(L.phase, wi, wo) : f;
                    }
                for (int j = 0; j < m; ++j) lc[j] = lf[j] * lw[j];
            } else {
                // Octaves (Wrenninge et al. 2013; of the light only,
                // Hillaire 2016): Σ_i w_i · exp(−a^i K_dsm τ) · p_i(θ), one
                // DSM lookup for all; a distant light's p_i are one per ray.
                const int lo_ = L.octaves < no ? L.octaves : no;
                float ok[kMaxOctaves], op[kMaxOctaves];
                for (int i = 0; i < lo_; ++i) {
                    ok[i] = -L.octave_k[i];
                    op[i] = L.type == light::LightType::Distant ? eval_phase(L.octave_phase[i], L.dir, wo) : 1.f;
                }
                if (per_sample) {
                    // A cone, decay, gobo or a local light's phase: sample
                    // by sample. The camera's octaves carry their own step
                    // weights (lwo); the light's octaves (Hillaire 2016)
                    // share the camera's T (1 − ΔT) (lw), so lf is their
                    // light, as for deep samples.
                    for (int j = 0; j < m; ++j) {
                        Vec3 wi = L.dir;
                        const float f = light_factor(L, Vec3{lx[j], ly[j], lz[j]}, Vec3{fx[j], fy[j], fz[j]}, wi);
                        float sum = 0.f;
                        for (int i = 0; i < lo_; ++i) {
                            const float p = local_phase ? eval_phase(L.octave_phase[i], wi, wo) : op[i];
                            sum += (cam_oct ? lwo[i][j] : P.octave_w[i]) * exp_fast(ok[i] * ltau[j]) * p;
                        }
                        lf[j] = cam_oct ? 0.f : f * sum;  // (deep output is refused with camera octaves)
                        lc[j] = cam_oct ? f * sum : lf[j] * lw[j];
                    }
                } else if (!cam_oct) {
                    // A distant light (or an isotropic one) without cone,
                    // decay or gobo: octave by octave over the batch, which
                    // the compiler vectorises (the same sums, in the same
                    // order, as the loop above). The light's octaves:
                    // Σ_i w_i exp(−a^i K_dsm τ) p_i through T (1 − ΔT).
                    for (int j = 0; j < m; ++j) lf[j] = 0.f;
                    for (int i = 0; i < lo_; ++i) {
                        const float k_ = ok[i], p_ = op[i] * P.octave_w[i];
                        for (int j = 0; j < m; ++j) lf[j] += exp_fast(k_ * ltau[j]) * p_;
                    }
                    for (int j = 0; j < m; ++j) lc[j] = lf[j] * lw[j];
                } else {
                    // The camera's octaves, each with its step weight lwo.
                    for (int j = 0; j < m; ++j) lc[j] = 0.f;
                    for (int i = 0; i < lo_; ++i) {
                        const float k_ = ok[i], p_ = op[i];
                        const float* w_ = lwo[i];
                        for (int j = 0; j < m; ++j) lc[j] += w_[j] * exp_fast(k_ * ltau[j]) * p_;
                    }
                    for (int j = 0; j < m; ++j) lf[j] = 0.f;  // (deep output is refused with camera octaves)
                }
            }
            const Vec3 rad = L.radiance * ray_phase[l];
            Vec3 acc = out.light[l];
            for (int j = 0; j < m; ++j) acc = acc + rad * lc[j];
            out.light[l] = acc;
            if (want_deep)
                for (int j = 0; j < m; ++j) {
                    Lbatch[j][3 * l] = rad.x * lf[j];
                    Lbatch[j][3 * l + 1] = rad.y * lf[j];
                    Lbatch[j][3 * l + 2] = rad.z * lf[j];
                }
            if (L.ms.data) {
                // Full multiple scattering: the light's already-scattered
                // fluence as this camera sees it through the light's phase
                // (ms_source.h; resolved per frame, multiple_scattering.h).
                Vec3 macc{};
                const Vec3 R = L.ms_radiance;
                for (int j = 0; j < m; ++j) {
                    const Vec3 M = L.ms(Vec3{lx[j], ly[j], lz[j]});
                    macc = macc + M * lw[j];
                    if (want_deep) {
                        Lbatch[j][3 * l] += R.x * M.x;
                        Lbatch[j][3 * l + 1] += R.y * M.y;
                        Lbatch[j][3 * l + 2] += R.z * M.z;
                    }
                }
                out.light[l] = out.light[l] + Vec3{R.x * macc.x, R.y * macc.y, R.z * macc.z};
            }
        }
        for (int j = 0; j < m; ++j) {
            const int k = lit[j];
            if (want_deep) {
                const float hk = h_ ? h_[k] : ds;
                deep_step(*deep, *sink, *open_sample, nlights, n_[k], dT_[k], Lbatch[j], (t_[k] - 0.5f * hk) * cos_fwd,
                          (t_[k] + 0.5f * hk) * cos_fwd);
            }
            wsum += lw[j];
            zsum += lw[j] * t_[k] * cos_fwd;
            T *= dT_[k];
        }
    };
    // Shades the sub-steps gathered so far (their densities looked up in
    // one batch; a step left whole is looked up where it was, so it is the
    // same sample).
    int ns = 0;
    auto shade_substeps = [&]() {
        vol.bricks.along(oi, di, st, srho, ns);
        for (int k = 0; k < ns; ++k) {
            srho[k] *= dscale;
            sdT[k] = exp_fast(-P.K * sh[k] * srho[k]);
        }
        out.samples += std::uint64_t(ns);
        shade(st, srho, sdT, sn, sh, ns);
        ns = 0;
    };
    auto flush = [&]() {
        vol.bricks.along(oi, di, bt, brho, nb);
        // The batch's step (one stride: base steps, ds when 1) and its
        // optical depth per unit density; splitting follows the optical
        // depth the lowest live octave sees (a^live ≤ 1; octave 0: all).
        const float fs = float(stride), h = stride == 1 ? ds : fs * ds;
        const float Kh = stride == 1 ? Kds : P.K * h;
        const float Kse = live == 0 ? Kh : P.octave_a[live] * Kh;
        const float* hs = nullptr;
        if (stride != 1) {
            for (int k = 0; k < nb; ++k) bh[k] = h;
            hs = bh;
        }
        for (int k = 0; k < nb; ++k) {
            brho[k] *= dscale;
            bdT[k] = exp_fast(-Kh * brho[k]);
        }
        out.samples += std::uint64_t(nb);
        if (!may_split) {
            shade(bt, brho, bdT, bn, hs, nb);
            nb = 0;
            return;
        }
        // A step whose sample lies outside [t0, t1) is taken only for the
        // part of it inside, should it be split: as a whole it is 0.
        for (int k = 0; k < nb; ++k)
            if (!(bt[k] >= t0 && bt[k] < t1)) {
                brho[k] = 0.f;
                bdT[k] = 1.f;
            }
        // The next step's density, a neighbour of this batch's last step,
        // where the batch is full (otherwise the ray ends here). A step
        // that is not taken lies in an empty cell: its density is 0 there
        // as the lookup says.
        const long long n_last = bn[nb - 1];
        float next_rho = 0.f;
        if (nb == blim) {
            const float tn = t0 + (float(n_last + stride) + xi * fs) * ds;
            next_rho = vol.bricks(oi + di * tn) * dscale;
        }
        // Whether any step may be optically thick: a sample's own density
        // or its neighbours' across the batch's ends (substep.h).
        const float prev = bn[0] == prev_n ? prev_rho : 0.f;
        float rmax = max_of(next_rho, prev);
        for (int k = 0; k < nb; ++k) rmax = max_of(rmax, brho[k]);
        prev_rho = brho[nb - 1];
        prev_n = n_last + stride;  // the step that would follow it
        if (!(Kse * rmax > max_tau)) {
            shade(bt, brho, bdT, bn, hs, nb);
            nb = 0;
            return;
        }
        // Steps that follow the optical depth: each step of optical depth
        // K·ρ̂·Δs above max_tau, ρ̂ the largest of its density and its
        // neighbours', becomes n equal sub-steps sampled at their centres.
        for (int k = 0; k < nb && !done; ++k) {
            const float left = k > 0 ? (bn[k - 1] == bn[k] - stride ? brho[k - 1] : 0.f) : prev;
            const float right = k + 1 < nb ? (bn[k + 1] == bn[k] + stride ? brho[k + 1] : 0.f) : next_rho;
            const int parts = substeps(Kse * max_of(brho[k], max_of(left, right)), max_tau);
            const float hp = h / float(parts);
            for (int i = 0; i < parts && !done; ++i) {
                st[ns] = parts == 1 ? bt[k] : bt[k] + (float(i) + 0.5f) * hp - 0.5f * h;
                if (!(st[ns] >= t0 && st[ns] < t1)) continue;  // outside the ray's range: 0
                sh[ns] = hp;
                sn[ns] = bn[k];
                if (++ns == kBatch) shade_substeps();
            }
        }
        if (ns > 0 && !done) shade_substeps();
        ns = 0;
        nb = 0;
    };
    float t = t0;
    const float reach = may_split ? 0.5f : 0.f;
    long long n = may_split ? -1 : 0;  // next sample index: t_n = t0 + (n + xi) ds
    // The DDA walks the occupancy bits by a linear cell position (one add
    // per step) and keeps the map-relative cell only for the bounds test.
    const BrickView& B = vol.bricks;
    int rc[3] = {cell[0] - B.c0[0], cell[1] - B.c0[1], cell[2] - B.c0[2]};
    const std::int64_t lstep[3] = {std::int64_t(stepc[0]), std::int64_t(stepc[1]) * B.n[0],
                                   std::int64_t(stepc[2]) * B.n[0] * B.n[1]};
    std::int64_t li = (std::int64_t(rc[2]) * B.n[1] + rc[1]) * B.n[0] + rc[0];
    while (t < t1 && !done) {
        // The axis whose boundary comes first, as selects (no branch to
        // mispredict: which axis it is changes from step to step); ties go
        // to y over x and z over both.
        const bool x_first = tmax[0] < tmax[1];
        const float tm01 = x_first ? tmax[0] : tmax[1];
        const int axis = tm01 < tmax[2] ? (x_first ? 0 : 1) : 2;
        const float tnext = tmax[axis] < t1 ? tmax[axis] : t1;
        const bool inside = (unsigned(rc[0]) < unsigned(B.n[0])) & (unsigned(rc[1]) < unsigned(B.n[1])) &
            (unsigned(rc[2]) < unsigned(B.n[2]));
        if (inside && B.occupied_bit(li)) {
            // Where steps may be split, every step whose extent
            // [ts − ½Δs, ts + ½Δs) reaches into the cell, so that split
            // steps cover the cell's edges, and the ends of [t0, t1), too (a
            // step's sample in an empty cell reads 0, and one outside
            // [t0, t1) counts as 0: unsplit, neither adds anything).
            // A sample of stride s stands for [ts − ½ s Δs, ts + ½ s Δs),
            // ts = t0 + (n + s ξ) Δs: consecutive ones tile the ray (where
            // the stride changes from s1 to s2 they part or overlap by
            // (s1 − s2)(½ − ξ) steps: nothing on average over ξ).
            float fs = float(stride);
            const float first = ceil_f((t - t0) / ds - xi * fs - reach * fs);
            if (float(n) < first) n = (long long)first;
            for (;;) {
                const float ts = t0 + (float(n) + xi * fs) * ds;
                if (ts >= tnext + reach * fs * ds) break;
                bt[nb] = ts;
                bn[nb] = n;
                n += stride;
                if (++nb == blim) {
                    flush();
                    if (done) break;
                    if (strides) {
                        // The lowest octave the camera still sees sets the stride.
                        while (live + 1 < no && P.octave_a[live] * tau_cam > tau_cut) ++live;
                        const float inv = 1.f / P.octave_a[live];
                        stride = inv >= float(kMaxStride) ? kMaxStride : (inv > 1.f ? int(inv) : 1);
                        fs = float(stride);
                    }
                }
            }
        }
        t = tnext;
        rc[axis] += stepc[axis];
        li += lstep[axis];
        tmax[axis] += tdelta[axis];
    }
    if (nb > 0 && !done) flush();
    out.alpha = 1.f - T;
    out.depth = wsum > 0.f ? zsum / wsum : 0.f;
    if (want_deep) emit_sample(*deep, *sink, *open_sample, nlights);
}

} // namespace cumulo::render
