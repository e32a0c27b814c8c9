/// @file march.h
/// @brief The ray-marching kernel (thesis eqs. 3.5–3.8 with the light term
///        of eq. 3.10), as plain structs.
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
/// DDA over the brick map.
#pragma once
#include "cumulo/light/frustum.h"
#include "cumulo/light/kinds.h"
#include "cumulo/render/kernels/bricks.h"
#include "cumulo/render/kernels/fastmath.h"
#include "cumulo/render/kernels/sampling.h"

#include <cmath>
#include <cstdint>
#include <vector>

namespace cumulo::render {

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
};

constexpr int kPack = 8;

struct MarchParams {
    float step = 0.05f;        ///< world units
    float K = 1.f;             ///< extinction per unit density per world unit
    float density_scale = 1.f;
    float cutoff = 1e-3f;      ///< stop when T < cutoff
    float phase_g = 0.f;
    std::uint32_t seed = 1;
    bool jitter = true;
};

struct DensityView {
    BrickView bricks;
    Affine world_to_index;
    float lo[3], hi[3];       ///< index-space box to clip rays to
};

/// Deep output (thesis §4; OpenEXR "Interpreting Deep Pixels"): consecutive
/// steps are merged into one volumetric sample until its alpha reaches
/// @c max_alpha, it spans @c max_steps steps, or the ray leaves the density
/// for more than @c max_gap steps; a single step denser than @c hard_alpha is
/// split into equal-depth pieces below it. Each sample's colour is
/// accumulated with the transmittance reset at the sample's front, i.e.
/// premultiplied by its own alpha, so compositing the samples front to back
/// gives exactly the flat pixel.
struct DeepParams {
    bool enabled = false;
    bool per_light = false;
    float max_alpha = 0.6f;
    float hard_alpha = 0.9f;
    int max_steps = 24;
    int max_gap = 2;
};

/// Per-pixel result.
struct PixelResult {
    static constexpr int kMaxLights = 32;
    Vec3 light[kMaxLights];
    float alpha = 0.f;
    float depth = 0.f;        ///< opacity-weighted mean camera depth; 0 if empty
    std::uint64_t samples = 0, lookups = 0;
};

CUMULO_HOSTDEV inline float hash01(std::uint32_t x, std::uint32_t y, std::uint32_t seed)
{
    std::uint32_t h = x * 0x8da6b343u ^ y * 0xd8163841u ^ seed * 0xcb1ab31fu;
    h ^= h >> 16;
    h *= 0x7feb352du;
    h ^= h >> 15;
    h *= 0x846ca68bu;
    h ^= h >> 16;
    return float(h >> 8) * (1.f / 16777216.f);
}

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
        if (std::fabs(den) > 1e-12f) {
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

/// Optical depth toward light L at the points (x[j], y[j], z[j]), j < m,
/// from its DSM into tau[], and their frustum index coordinates into
/// (fx, fy, fz) for light_factor. Plain loops over the batch (vectorised).
/// Returns the number of DSM lookups. Points in front of a frustum's near
/// plane (fz ≤ 0) see no shadow.
CUMULO_HOSTDEV CUMULO_INLINE int shadow_depths(const LightView& L, const float* __restrict x, const float* __restrict y,
                                               const float* __restrict z, float* __restrict fx, float* __restrict fy,
                                               float* __restrict fz, float* __restrict tau, int m)
{
    if (L.shadow == light::ShadowGrid::None) {
        for (int j = 0; j < m; ++j) {
            tau[j] = 0.f;
            fx[j] = fy[j] = fz[j] = 0.f;
        }
        return 0;
    }
    if (L.shadow == light::ShadowGrid::Frustum) {
        const light::FrustumLookup F = L.frustum_lookup;
        for (int j = 0; j < m; ++j) {
            const Vec3 i = F.to_index(Vec3{x[j], y[j], z[j]});
            fx[j] = i.x;
            fy[j] = i.y;
            fz[j] = i.z;
        }
    } else {
        const Affine A = L.box;
        for (int j = 0; j < m; ++j) {
            const Vec3 i = A.point(Vec3{x[j], y[j], z[j]});
            fx[j] = i.x;
            fy[j] = i.y;
            fz[j] = i.z;
        }
    }
    L.dsm.points(fx, fy, fz, tau, m);
    if (L.shadow == light::ShadowGrid::Box) return m;
    int lookups = 0;
    for (int j = 0; j < m; ++j) {
        const bool front = fz[j] > 0.f;
        tau[j] = front ? tau[j] : 0.f;
        lookups += front;
    }
    return lookups;
}

/// Optical depths of every light of L's pack at the m points: tau[g][j]
/// for slot g; the box index coordinates into (fx, fy, fz). The same values
/// as shadow_depths on each light's own bricks, one index computation for
/// all of them.
template <int Batch>
CUMULO_HOSTDEV CUMULO_INLINE void packed_depths(const LightView& L, const float* __restrict x,
                                                const float* __restrict y, const float* __restrict z,
                                                float* __restrict fx, float* __restrict fy, float* __restrict fz,
                                                float (*__restrict tau)[Batch], int m)
{
    const Affine A = L.box;
    for (int j = 0; j < m; ++j) {
        const Vec3 p = A.point(Vec3{x[j], y[j], z[j]});
        fx[j] = p.x;
        fy[j] = p.y;
        fz[j] = p.z;
        const BrickView::Corner c = L.dsm.locate(p);
        for (int g = 0; g < kPack; ++g) tau[g][j] = BrickView::blend<kPack>(L.packed, c, g);
    }
}

/// For a pack whose lights need nothing but their shadow: the sums over
/// the m samples of exp(−K_g τ_g)·w for every slot g, in one pass (the
/// lookup, the exponential and the sum vectorised across the pack).
CUMULO_HOSTDEV CUMULO_INLINE void packed_sums(const LightView& L, const float* __restrict x, const float* __restrict y,
                                              const float* __restrict z, const float* __restrict wgt,
                                              float* __restrict sums, int m)
{
    const Affine A = L.box;
    float k[kPack], acc[kPack];
    for (int g = 0; g < kPack; ++g) {
        k[g] = -L.pack_k[g];
        acc[g] = 0.f;
    }
    for (int j = 0; j < m; ++j) {
        const BrickView::Corner c = L.dsm.locate(A.point(Vec3{x[j], y[j], z[j]}));
        const float wj = wgt[j];
        for (int g = 0; g < kPack; ++g) acc[g] += exp_fast(k[g] * BrickView::blend<kPack>(L.packed, c, g)) * wj;
    }
    for (int g = 0; g < kPack; ++g) sums[g] = acc[g];
}

/// Henyey–Greenstein × 4π for light travelling along wi scattered toward wo.
CUMULO_HOSTDEV CUMULO_INLINE float phase(float g, Vec3 wi, Vec3 wo)
{
    if (g == 0.f) return 1.f;
    const float c = dot(wi, wo);
    const float d = 1.f + g * g - 2.f * g * c;
    return (1.f - g * g) / (d * std::sqrt(d));
}

/// The deep sample being merged (see DeepParams).
struct OpenSample {
    bool open = false;
    float T = 1.f;             ///< transmittance since the sample's front
    float z0 = 0.f, z1 = 0.f;  ///< camera depths
    int steps = 0;
    long long last = -1;       ///< index of its last step
    float prev_z1 = -3.4e38f;  ///< back of the last emitted sample (no overlap)
    Vec3 c[PixelResult::kMaxLights + 1];  ///< [0] beauty, [1 + l] light l
};

/// Where a pixel's deep samples go: channel-interleaved floats
/// R, G, B, A, Z, ZBack [, light l R, G, B ...].
struct DeepSink {
    std::vector<float>* out = nullptr;
    int count = 0;
    /// The sample being merged; reused from ray to ray (it is ~400 bytes).
    OpenSample state;
};

inline void emit_sample(const DeepParams& D, DeepSink& sink, OpenSample& s, int nlights)
{
    if (!s.open) return;
    std::vector<float>& o = *sink.out;
    o.push_back(s.c[0].x);
    o.push_back(s.c[0].y);
    o.push_back(s.c[0].z);
    o.push_back(1.f - s.T);
    o.push_back(s.z0);
    o.push_back(s.z1);
    if (D.per_light)
        for (int l = 0; l < nlights; ++l) {
            o.push_back(s.c[1 + l].x);
            o.push_back(s.c[1 + l].y);
            o.push_back(s.c[1 + l].z);
        }
    ++sink.count;
    s.prev_z1 = s.z1;
    s.open = false;
}

/// Adds one march step (its transmittance dT, light l's radiance
/// L[3l..3l+2] constant over the step, camera depths [z0, z1)) to the deep
/// samples.
inline void deep_step(const DeepParams& D, DeepSink& sink, OpenSample& s, int nlights, long long index, float dT,
                      const float* L, float z0, float z1)
{
    const float a = 1.f - dT;
    if (!(a > 0.f)) return;  // rounds to transparent: no sample
    // Too dense for one sample: equal-depth pieces, each below hard_alpha.
    int pieces = 1;
    if (a > D.hard_alpha) pieces = int(std::ceil(std::log(1.f - a) / std::log(1.f - D.hard_alpha)));
    const float dTp = pieces > 1 ? std::pow(dT, 1.f / float(pieces)) : dT;
    for (int p = 0; p < pieces; ++p) {
        const float za = z0 + (z1 - z0) * float(p) / float(pieces), zb = z0 + (z1 - z0) * float(p + 1) / float(pieces);
        const bool contiguous = s.open && index - s.last <= 1 + D.max_gap && (p == 0 || pieces == 1);
        const float after = 1.f - s.T * dTp;
        if (s.open &&
            (!contiguous || s.steps >= D.max_steps || after > D.hard_alpha || (1.f - s.T) >= D.max_alpha || pieces > 1))
            emit_sample(D, sink, s, nlights);
        if (!s.open) {
            s.open = true;
            s.T = 1.f;
            // Rounding must not let a sample start before the last one ended.
            s.z0 = za > s.prev_z1 ? za : s.prev_z1;
            s.steps = 0;
            for (int l = 0; l <= nlights; ++l) s.c[l] = Vec3{};
        }
        const float w = s.T * (1.f - dTp);
        Vec3 sum{};
        for (int l = 0; l < nlights; ++l) {
            const Vec3 c = Vec3{L[3 * l], L[3 * l + 1], L[3 * l + 2]} * w;
            s.c[1 + l] = s.c[1 + l] + c;
            sum = sum + c;
        }
        s.c[0] = s.c[0] + sum;
        s.T *= dTp;
        s.z1 = zb;
        s.last = index;
        ++s.steps;
    }
}

/// Marches one camera ray through the density and every light.
inline void march_ray(const Camera& cam, const DensityView& vol, const LightView* lights, int nlights,
                      const MarchParams& P, int px, int py, PixelResult& out, const DeepParams* deep = nullptr,
                      DeepSink* sink = nullptr)
{
    constexpr int kBatch = 64;
    // Per-light radiance (3 floats per light) of each lit sample of a batch,
    // for the deep samples; left uninitialised (64 × 3 × kMaxLights floats:
    // 24 KiB; only the entries of lit samples are written, then read).
    float Lbatch[kBatch][3 * PixelResult::kMaxLights];
    const bool want_deep = deep && deep->enabled && sink;
    OpenSample* open_sample = want_deep ? &sink->state : nullptr;
    if (open_sample) {
        open_sample->open = false;
        open_sample->T = 1.f;
        open_sample->steps = 0;
        open_sample->last = -1;
        open_sample->prev_z1 = -3.4e38f;
    }
    for (int l = 0; l < nlights; ++l) out.light[l] = Vec3{};
    out.alpha = 0.f;
    out.depth = 0.f;
    const Vec3 d = cam.direction(float(px) + 0.5f, float(py) + 0.5f);
    const Vec3 o = cam.position;
    const Vec3 oi = vol.world_to_index.point(o), di = vol.world_to_index.vector(d);
    // Clip to the index box and the camera's near/far range.
    float t0 = cam.near_clip / dot(d, cam.forward), t1 = cam.far_clip / dot(d, cam.forward);
    const float ov[3] = {oi.x, oi.y, oi.z}, dv[3] = {di.x, di.y, di.z};
    for (int a = 0; a < 3; ++a) {
        if (std::fabs(dv[a]) < 1e-20f) {
            if (ov[a] < vol.lo[a] || ov[a] > vol.hi[a]) return;
            continue;
        }
        float ta = (vol.lo[a] - ov[a]) / dv[a], tb = (vol.hi[a] - ov[a]) / dv[a];
        if (ta > tb) {
            const float s = ta;
            ta = tb;
            tb = s;
        }
        t0 = ta > t0 ? ta : t0;
        t1 = tb < t1 ? tb : t1;
    }
    if (!(t1 > t0)) return;
    const float xi = P.jitter ? hash01(std::uint32_t(px), std::uint32_t(py), P.seed) : 0.5f;
    const float ds = P.step;
    const Vec3 wo = d * -1.f;
    const float cos_fwd = dot(d, cam.forward);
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
    int lit[kBatch];
    float lw[kBatch], lf[kBatch], ltau[kBatch];
    float lx[kBatch], ly[kBatch], lz[kBatch], fx[kBatch], fy[kBatch], fz[kBatch];
    float ptau[kPack][kBatch], px_[kBatch], py_[kBatch], pz_[kBatch];  // a light pack's depths
    float psum[kPack];  // a light pack's shadowed sums
    int nb = 0;
    bool done = false;
    // Local copies: the batch loops store to arrays the compiler cannot
    // prove apart from P, and would reload them every iteration.
    const float dscale = P.density_scale, Kds = P.K * ds;
    auto flush = [&]() {
        vol.bricks.along(oi, di, bt, brho, nb);
        for (int k = 0; k < nb; ++k) {
            brho[k] *= dscale;
            bdT[k] = exp_fast(-Kds * brho[k]);
        }
        out.samples += std::uint64_t(nb);
        // Which samples are lit, up to where the ray becomes opaque.
        int m = 0;
        float Tk = T;
        for (int k = 0; k < nb; ++k) {
            if (brho[k] <= 0.f) continue;
            lit[m] = k;
            lw[m] = Tk * (1.f - bdT[k]);
            ++m;
            Tk *= bdT[k];
            if (Tk < P.cutoff) {
                done = true;
                break;
            }
        }
        for (int j = 0; j < m; ++j) {
            const float tk = bt[lit[j]];
            lx[j] = o.x + d.x * tk;
            ly[j] = o.y + d.y * tk;
            lz[j] = o.z + d.z * tk;
        }
        for (int l = 0; l < nlights; ++l) {
            const LightView& L = lights[l];
            if (L.pack_k && !want_deep) {
                // Only its shadow: the pack's sums, formed by its first light.
                if (L.pack_slot == 0) packed_sums(L, lx, ly, lz, lw, psum, m);
                out.light[l] = out.light[l] + L.radiance * psum[L.pack_slot];
                out.lookups += std::uint64_t(m);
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
            } else {
                out.lookups += std::uint64_t(shadow_depths(L, lx, ly, lz, fx, fy, fz, ltau, m));
            }
            const float kd = L.dsm_k;
            for (int j = 0; j < m; ++j) lf[j] = exp_fast(-kd * ltau[j]);
            // Without a spot cone, decay or gobo, seen through an isotropic
            // phase function, the light has nothing more to add.
            if (L.type == light::LightType::Spot || L.decay != light::Decay::None ||
                L.gobo_mode != LightView::GoboMode::None || P.phase_g != 0.f)
                for (int j = 0; j < m; ++j) {
                    Vec3 wi;
                    const float f = light_factor(L, Vec3{lx[j], ly[j], lz[j]}, Vec3{fx[j], fy[j], fz[j]}, wi);
                    lf[j] *= f * phase(P.phase_g, wi, wo);
                }
            Vec3 acc = out.light[l];
            for (int j = 0; j < m; ++j) acc = acc + L.radiance * (lf[j] * lw[j]);
            out.light[l] = acc;
            if (want_deep)
                for (int j = 0; j < m; ++j) {
                    Lbatch[j][3 * l] = L.radiance.x * lf[j];
                    Lbatch[j][3 * l + 1] = L.radiance.y * lf[j];
                    Lbatch[j][3 * l + 2] = L.radiance.z * lf[j];
                }
        }
        for (int j = 0; j < m; ++j) {
            const int k = lit[j];
            if (want_deep)
                deep_step(*deep, *sink, *open_sample, nlights, bn[k], bdT[k], Lbatch[j], (bt[k] - 0.5f * ds) * cos_fwd,
                          (bt[k] + 0.5f * ds) * cos_fwd);
            wsum += lw[j];
            zsum += lw[j] * bt[k] * cos_fwd;
            T *= bdT[k];
        }
        nb = 0;
    };
    float t = t0;
    long long n = 0;  // next sample index: t_n = t0 + (n + xi) ds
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
            const float first = std::ceil((t - t0) / ds - xi);
            if (float(n) < first) n = (long long)first;
            for (;;) {
                const float ts = t0 + (float(n) + xi) * ds;
                if (ts >= tnext) break;
                bt[nb] = ts;
                bn[nb] = n;
                ++n;
                if (++nb == kBatch) {
                    flush();
                    if (done) break;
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
