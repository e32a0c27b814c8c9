/// @file photon_walk.h
/// @brief One photon's random walk through the density, tallying the track
///        length of its scattered light into a coarse grid: the Monte Carlo
///        estimate of a light's multiple-scattering fluence (the track-length
///        estimator, Spanier & Gelbard 1969; PBRT-v4 §14.2 for the
///        delta tracking over a majorant grid). Plain structs, CPU now.
///
/// Free flights are sampled by delta tracking (Woodcock et al. 1965): in
/// each coarse cell of the majorant grid, tentative collisions at rate
/// σ̄ = K·ρ̄_cell, a collision real with probability ρ(X)/ρ̄_cell (ρ the
/// trilinear density, ρ̄ the largest value a lookup in the cell can return),
/// so the flight is exact whatever the density's variation. The part of a
/// flight after the photon's first real collision, i.e. light that has
/// scattered at least once, adds w·ℓ to each cell it crosses (ℓ the length
/// inside it): Σ w·ℓ / V is the cell's fluence. The unscattered flight adds
/// nothing — the march's single scattering (its DSMs) is that light.
/// At each real collision the weight is multiplied by the albedo (per
/// channel; Russian roulette once it is small) and a new direction is drawn
/// from the phase function.
#pragma once
#include "cumulo/hostdev.h"
#include "cumulo/math.h"
#include "cumulo/render/kernels/bricks.h"
#include "cumulo/render/kernels/fastmath.h"
#include "cumulo/render/kernels/phase.h"
#include "cumulo/render/kernels/sampling.h"

#include <cstdint>

namespace cumulo::render {

/// PCG32 (O'Neill 2014): one stream per photon, so a photon's walk depends
/// only on the seed and its index (the same grid whatever the thread count).
struct Pcg32 {
    std::uint64_t state = 0, inc = 1;
    CUMULO_HOSTDEV Pcg32(std::uint64_t seed, std::uint64_t stream) : state(0), inc((stream << 1u) | 1u)
    {
        next();
        state += seed;
        next();
    }
    CUMULO_HOSTDEV CUMULO_INLINE std::uint32_t next()
    {
        const std::uint64_t old = state;
        state = old * 6364136223846793005ull + inc;
        const std::uint32_t xs = std::uint32_t(((old >> 18u) ^ old) >> 27u);
        const std::uint32_t rot = std::uint32_t(old >> 59u);
        return (xs >> rot) | (xs << ((0u - rot) & 31u));
    }
    /// Uniform in [0, 1).
    CUMULO_HOSTDEV CUMULO_INLINE float uniform() { return float(next() >> 8) * (1.f / 16777216.f); }
};

/// Sampling a phase table (kernels/phase.h): its CDF over the table's
/// coordinate s (cos θ = 1 − 2 s⁴; the density over s is p·8s³ up to a
/// constant), kPhaseTableSize entries from 0 to 1, linear between them.
/// nullptr: isotropic.
struct PhaseSampler {
    const float* cdf = nullptr;

    /// cos θ of a scattering, for u uniform in [0, 1).
    CUMULO_HOSTDEV CUMULO_INLINE float sample_cos(float u) const
    {
        if (!cdf) return 1.f - 2.f * u;
        int lo = 0, hi = kPhaseTableSize - 1;  // cdf[lo] <= u < cdf[hi]
        while (hi - lo > 1) {
            const int mid = (lo + hi) >> 1;
            if (cdf[mid] <= u) lo = mid;
            else hi = mid;
        }
        const float span = cdf[hi] - cdf[lo];
        const float f = span > 0.f ? (u - cdf[lo]) / span : 0.5f;
        const float s = (float(lo) + f) * (1.f / float(kPhaseTableSize - 1));
        const float s2 = s * s;
        return 1.f - 2.f * s2 * s2;
    }
};

/// A direction at cos θ = mu from w, uniform in azimuth: the azimuth from a
/// point of the unit disc by rejection (no trigonometry in a kernel) and an
/// orthonormal basis around w (Duff et al. 2017).
CUMULO_HOSTDEV inline Vec3 scatter_dir(Vec3 w, float mu, Pcg32& rng)
{
    float a, b, r2;
    do {
        a = 2.f * rng.uniform() - 1.f;
        b = 2.f * rng.uniform() - 1.f;
        r2 = a * a + b * b;
    } while (r2 > 1.f || r2 < 1e-12f);
    const float inv = 1.f / sqrt_f(r2);
    const float cphi = a * inv, sphi = b * inv;
    const float sign = w.z >= 0.f ? 1.f : -1.f;
    const float k = -1.f / (sign + w.z);
    const float m = w.x * w.y * k;
    const Vec3 t1{1.f + sign * w.x * w.x * k, sign * m, -sign * w.x};
    const Vec3 t2{m, sign + w.y * w.y * k, -w.y};
    const float mu_c = mu > 1.f ? 1.f : (mu < -1.f ? -1.f : mu);
    const float st = sqrt_f(max_of(0.f, 1.f - mu_c * mu_c));
    return normalize(w * mu_c + t1 * (st * cphi) + t2 * (st * sphi));
}

/// The coarse grid photons are tracked and tallied on, in the density's
/// index space: cell (i, j, k) covers the density voxels
/// o + cell·(i, j, k) ... o + cell·(i + 1, j + 1, k + 1).
struct PhotonGrid {
    int n[3] = {0, 0, 0};
    int o[3] = {0, 0, 0};
    int cell = 4;
    /// Per cell: the largest density a trilinear lookup inside it reads (its
    /// voxels and the next one along each axis), before density_scale.
    const float* majorant = nullptr;
};

struct WalkParams {
    float K = 1.f;              ///< σ_t = K·ρ per world unit (the march's K)
    float density_scale = 1.f;
    float albedo[3] = {1.f, 1.f, 1.f};  ///< per scattering: the material colour C^S
    int max_bounces = 1 << 20;  ///< a walk stops at this many real collisions
    PhaseSampler phase;
    /// The directions a flight's tally is binned by (the nearest to the
    /// direction it travels), nbins of them: what the camera's phase is
    /// later applied to (multiple_scattering.h, resolve_ms_view).
    const Vec3* bins = nullptr;
    int nbins = 0;
    /// The nearest bin per texel of a cube map (6 faces of bin_map_res²,
    /// cube_texel's order), so a flight's bin is one lookup; nullptr: the
    /// nearest of bins by their dot products.
    const std::uint8_t* bin_map = nullptr;
    int bin_map_res = 0;
    /// A diffuse (Lambertian) ground plane, world y = ground_y, of albedo
    /// ground_albedo per channel, a disc of ground_r2 (squared radius)
    /// around (ground_cx, ground_cz): a photon leaving the grid downward
    /// that lands on it bounces back up (a cosine-weighted direction) and
    /// is walked on, tallied from there on (ground light is not the
    /// march's single scattering). Off when !ground.
    bool ground = false;
    float ground_y = 0.f, ground_cx = 0.f, ground_cz = 0.f, ground_r2 = 0.f;
    float ground_albedo[3] = {0.f, 0.f, 0.f};
    Affine index_to_world;  ///< the density's (for the ground's hits)
};

/// A cosine-weighted direction about world +y (the ground's normal):
/// Malley's method, a point of the unit disc (by rejection) lifted onto the
/// hemisphere.
CUMULO_HOSTDEV inline Vec3 cosine_up(Pcg32& rng)
{
    float a, b, r2;
    do {
        a = 2.f * rng.uniform() - 1.f;
        b = 2.f * rng.uniform() - 1.f;
        r2 = a * a + b * b;
    } while (r2 >= 1.f);
    return Vec3{a, sqrt_f(1.f - r2), b};
}

/// Where a photon at world X going along w (w.y < 0) lands on the ground
/// disc: the hit in @a hit, false when it misses the disc.
CUMULO_HOSTDEV inline bool ground_hit(const WalkParams& W, Vec3 X, Vec3 w, Vec3& hit)
{
    // (X may be below the plane already: it crossed it in the grid's empty
    // bottom cells; the line's crossing is where it landed.)
    if (!W.ground || !(w.y < 0.f)) return false;
    hit = X + w * ((W.ground_y - X.y) / w.y);
    hit.y = W.ground_y;
    const float dx = hit.x - W.ground_cx, dz = hit.z - W.ground_cz;
    return dx * dx + dz * dz <= W.ground_r2;
}

/// Into the grid's index box from index point p along index direction di:
/// p moved just inside its first cell; false when the ray misses the box.
CUMULO_HOSTDEV inline bool enter_grid(const PhotonGrid& G, Vec3& p, Vec3 di)
{
    float lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
        lo[a] = float(G.o[a]);
        hi[a] = float(G.o[a] + G.n[a] * G.cell);
    }
    const float ov[3] = {p.x, p.y, p.z}, dv[3] = {di.x, di.y, di.z};
    float t0 = 0.f, t1 = 3.4e38f;
    if (!clip_box(ov, dv, lo, hi, t0, t1)) return false;
    p = p + di * t0;
    p.x = min_of(max_of(p.x, lo[0] + 1e-3f), hi[0] - 1e-3f);
    p.y = min_of(max_of(p.y, lo[1] + 1e-3f), hi[1] - 1e-3f);
    p.z = min_of(max_of(p.z, lo[2] + 1e-3f), hi[2] - 1e-3f);
    return true;
}

/// The texel of direction w in a cube map of res² per face: faces +x, −x,
/// +y, −y, +z, −z (the major axis), then rows v, columns u.
CUMULO_HOSTDEV inline int cube_texel(Vec3 w, int res)
{
    const float ax = abs_f(w.x), ay = abs_f(w.y), az = abs_f(w.z);
    int face;
    float u, v, m;
    if (ax >= ay && ax >= az) {
        face = w.x >= 0.f ? 0 : 1;
        m = ax;
        u = w.y;
        v = w.z;
    } else if (ay >= az) {
        face = w.y >= 0.f ? 2 : 3;
        m = ay;
        u = w.x;
        v = w.z;
    } else {
        face = w.z >= 0.f ? 4 : 5;
        m = az;
        u = w.x;
        v = w.y;
    }
    const float inv = m > 0.f ? 0.5f / m : 0.f;
    int iu = int((u * inv + 0.5f) * float(res)), iv = int((v * inv + 0.5f) * float(res));
    iu = iu < 0 ? 0 : (iu >= res ? res - 1 : iu);
    iv = iv < 0 ? 0 : (iv >= res ? res - 1 : iv);
    return (face * res + iv) * res + iu;
}

/// The bin of direction w: the map's, else the nearest of W.bins (largest
/// dot product).
CUMULO_HOSTDEV inline int direction_bin(const WalkParams& W, Vec3 w)
{
    if (W.bin_map) return W.bin_map[cube_texel(w, W.bin_map_res)];
    int best = 0;
    float bd = -2.f;
    for (int b = 0; b < W.nbins; ++b) {
        const float d = dot(w, W.bins[b]);
        if (d > bd) {
            bd = d;
            best = b;
        }
    }
    return best;
}

/// Walks one photon from index point @a p along world direction @a w (a
/// unit vector) until it leaves the grid or has scattered max_bounces
/// times. @a first(p) is called at its first real collision with the index
/// point and returns the photon's weight from there on (the light's
/// factor: gobo, cone, decay, emission geometry; 0 ends the walk).
/// @a tally(cell, c, v, bin) adds v[3] to a cell (its linear index and its
/// coordinates c[3]), for light travelling in direction bin @a bin.
/// @a tint scales the weight per channel (a photon of a group of lights
/// carries its light's colour). @a lit: the photon is already light the
/// march does not see (off the ground): weighted @a tint and tallied from
/// its first flight. A photon leaving the grid downward onto W's ground
/// bounces off it (first() gives its weight there when it had not
/// collided yet). Returns the real collisions.
template <class First, class Tally>
CUMULO_HOSTDEV int walk_photon(const BrickView& rho, const Affine& world_to_index, const PhotonGrid& G,
                               const WalkParams& W, Vec3 p, Vec3 w, Pcg32& rng, First&& first, Tally&& tally,
                               Vec3 tint = Vec3{1.f, 1.f, 1.f}, bool lit = false)
{
    float wt[3] = {0.f, 0.f, 0.f};
    float w0 = 0.f;
    bool scattered = lit;
    if (lit) {
        wt[0] = tint.x;
        wt[1] = tint.y;
        wt[2] = tint.z;
        w0 = max_of(tint.x, max_of(tint.y, tint.z));
    }
    int bounces = 0, grounded = 0;
    // The weight from the first collision on: the light's factor there.
    auto start = [&](float f) {
        if (!(f > 0.f)) return false;
        wt[0] = f * tint.x;
        wt[1] = f * tint.y;
        wt[2] = f * tint.z;
        w0 = f * max_of(tint.x, max_of(tint.y, tint.z));
        scattered = true;
        return true;
    };
    // A scattering (the material's albedo) or a ground bounce (its albedo):
    // Russian roulette once the weight is below a tenth of where it began
    // (an absorbing medium; albedo 1 never plays it). False: the walk ends.
    auto reflect = [&](const float* albedo) {
        for (int ch = 0; ch < 3; ++ch) wt[ch] *= albedo[ch];
        const float m = max_of(wt[0], max_of(wt[1], wt[2]));
        if (m < 0.1f * w0) {
            const float q = m / (0.1f * w0);
            if (!(rng.uniform() < q)) return false;
            for (int ch = 0; ch < 3; ++ch) wt[ch] /= q;
        }
        return true;
    };
    const float Kds = W.K * W.density_scale;
    const float inv_cell = 1.f / float(G.cell);
    for (;;) {
        const Vec3 di = world_to_index.vector(w);
        const float pv[3] = {p.x, p.y, p.z}, dv[3] = {di.x, di.y, di.z};
        int c[3], stepc[3];
        float tmax[3], tdelta[3];
        for (int a = 0; a < 3; ++a) {
            const float g = (pv[a] - float(G.o[a])) * inv_cell;
            c[a] = floor_int(g);
            const float rate = dv[a] * inv_cell;  // cells per world unit
            if (rate > 0.f) {
                stepc[a] = 1;
                tmax[a] = (float(c[a]) + 1.f - g) / rate;
                tdelta[a] = 1.f / rate;
            } else if (rate < 0.f) {
                stepc[a] = -1;
                tmax[a] = (float(c[a]) - g) / rate;
                tdelta[a] = -1.f / rate;
            } else {
                stepc[a] = 0;
                tmax[a] = 3.4e38f;
                tdelta[a] = 3.4e38f;
            }
        }
        const int bin = scattered ? direction_bin(W, w) : 0;
        float t = 0.f;
        float tau = -log_f(1.f - rng.uniform());
        bool collided = false, regrid = false;
        while (!collided) {
            if ((unsigned(c[0]) >= unsigned(G.n[0])) | (unsigned(c[1]) >= unsigned(G.n[1])) |
                (unsigned(c[2]) >= unsigned(G.n[2]))) {
                // Left the grid (it holds all the density): onto the
                // ground, or gone.
                Vec3 hit;
                if (!ground_hit(W, W.index_to_world.point(p + di * t), w, hit) || ++grounded > W.max_bounces)
                    return bounces;
                if (!scattered && !start(first(world_to_index.point(hit)))) return bounces;
                if (!reflect(W.ground_albedo)) return bounces;
                w = cosine_up(rng);
                p = world_to_index.point(hit);
                if (!enter_grid(G, p, world_to_index.vector(w))) return bounces;
                regrid = true;  // walk on from where it enters
                break;
            }
            const std::int64_t li = (std::int64_t(c[2]) * G.n[1] + c[1]) * G.n[0] + c[0];
            const int axis = tmax[0] < tmax[1] ? (tmax[0] < tmax[2] ? 0 : 2) : (tmax[1] < tmax[2] ? 1 : 2);
            const float tn = tmax[axis];
            const float rbar = G.majorant[li];
            const float sig = Kds * rbar;
            for (;;) {
                const float seg = tn - t;
                if (!(sig * seg > tau)) {
                    // No tentative collision left in the cell.
                    tau -= sig * seg;
                    if (scattered && seg > 0.f) {
                        const float v[3] = {wt[0] * seg, wt[1] * seg, wt[2] * seg};
                        tally(li, c, v, bin);
                    }
                    t = tn;
                    break;
                }
                const float dt = tau / sig;
                if (scattered) {
                    const float v[3] = {wt[0] * dt, wt[1] * dt, wt[2] * dt};
                    tally(li, c, v, bin);
                }
                t += dt;
                if (rng.uniform() * rbar < rho(p + di * t)) {
                    collided = true;
                    break;
                }
                tau = -log_f(1.f - rng.uniform());  // a null collision: fly on
            }
            if (!collided) {
                c[axis] += stepc[axis];
                tmax[axis] += tdelta[axis];
            }
        }
        if (regrid) continue;
        p = p + di * t;
        ++bounces;
        if (!scattered && !start(first(p))) return bounces;
        if (bounces > W.max_bounces) return bounces;
        if (!reflect(W.albedo)) return bounces;
        w = scatter_dir(w, W.phase.sample_cos(rng.uniform()), rng);
    }
}

} // namespace cumulo::render
