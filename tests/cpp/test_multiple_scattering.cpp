/// @file test_multiple_scattering.cpp
/// @brief Full multiple scattering (render/multiple_scattering.h): the
///        photon-traced source against the analytic once-scattered fluence
///        of a homogeneous cube, a point light against a distant one, the
///        phase sampler's mean cosine, albedo 0, and the same grid whatever
///        the thread count.

#include "cumulo/error.h"
#include "cumulo/render/kernels/photon_walk.h"
#include "cumulo/render/camera_desc.h"
#include "cumulo/render/multiple_scattering.h"

#include <gtest/gtest.h>
#include <openvdb/tools/Dense.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <vector>

using namespace cumulo;
using namespace cumulo::render;

namespace {

constexpr double kSide = 2.0;     // world units
constexpr double kVoxel = 0.025;  // 80 voxels across
constexpr double kK = 1.0;        // τ = 2 across

/// A homogeneous cube of density 1, voxels 0..79: its trilinear density is
/// 1 on [0, 79] and ramps to 0 over the next voxel, i.e. on average a cube
/// from index −0.5 to 79.5 (world 0 … 2 after the half-voxel shift).
Volume cube()
{
    openvdb::initialize();
    auto g = openvdb::FloatGrid::create(0.f);
    const int n = int(std::lround(kSide / kVoxel));
    g->tree().fill(openvdb::CoordBBox(openvdb::Coord(0), openvdb::Coord(n - 1)), 1.f, true);
    g->tree().voxelizeActiveTiles();
    auto xf = openvdb::math::Transform::createLinearTransform(kVoxel);
    xf->postTranslate(openvdb::Vec3d(0.5 * kVoxel));  // voxel i's centre at (i + 0.5)·voxel
    g->setTransform(xf);
    g->setName("density");
    return make_volume(g);
}

RenderSettings settings(int max_bounces, double photons = 1 << 20)
{
    RenderSettings S;
    S.K = kK;
    S.multiple_scattering = light::MultipleScattering::Full;
    S.ms_photons = photons;
    S.ms_voxel = 4;  // cells of 0.1
    S.ms_max_bounces = max_bounces;
    return S;
}

RenderLight sun()
{
    RenderLight L;
    L.desc.name = "sun";
    L.desc.type = light::LightType::Distant;
    L.desc.direction[0] = 0;
    L.desc.direction[1] = -1;
    L.desc.direction[2] = 0;
    L.desc.shadow = light::ShadowGrid::None;
    return L;
}

/// M(x) = φ₁(x) / (4π I) for the sun along −y over the cube [0, 2]³, albedo
/// 1, isotropic: once-scattered light reaching x from every y in the cube,
/// φ₁(x) = ∫ σ E e^{−K (top − y_y)} e^{−K |x − y|} / (4π |x − y|²) dy with
/// E = 4π I. In spherical coordinates around x the r² cancels and the
/// radial integral is exact: M = (1/4π) ∫ dω e^{−K d} (1 − e^{−K R (1 − ω_y)})
/// / (1 − ω_y), d = top − x_y, R(ω) the distance to the cube's face.
double analytic_once(const double x[3])
{
    const int nt = 400, np = 400;
    double sum = 0.0;
    for (int i = 0; i < nt; ++i) {
        const double mu = -1.0 + (i + 0.5) * 2.0 / nt;  // ω_y
        const double st = std::sqrt(1.0 - mu * mu);
        for (int j = 0; j < np; ++j) {
            const double phi = (j + 0.5) * 2.0 * M_PI / np;
            const double w[3] = {st * std::cos(phi), mu, st * std::sin(phi)};
            double R = 1e30;
            for (int a = 0; a < 3; ++a) {
                if (w[a] > 1e-12) R = std::min(R, (kSide - x[a]) / w[a]);
                if (w[a] < -1e-12) R = std::min(R, -x[a] / w[a]);
            }
            const double k = kK * (1.0 - mu);
            const double radial = k > 1e-12 ? (1.0 - std::exp(-k * R)) / (1.0 - mu) : kK * R;
            sum += std::exp(-kK * (kSide - x[1])) * radial;
        }
    }
    return sum * (2.0 / nt) * (2.0 * M_PI / np) / (4.0 * M_PI);
}

/// The mean of the source over the 3×3×3 cells around world point x (the
/// cell-average noise averaged down), and the analytic value the same way.
void block_means(const MsSource& ms, const double x[3], double& got, double& want)
{
    const MsView v = ms.view();
    const double h = ms.cell * kVoxel;
    got = want = 0.0;
    for (int dz = -1; dz <= 1; ++dz)
        for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
                const double p[3] = {x[0] + dx * h, x[1] + dy * h, x[2] + dz * h};
                got += v(Vec3{float(p[0]), float(p[1]), float(p[2])}).x / 27.0;
                want += analytic_once(p) / 27.0;
            }
}

} // namespace

TEST(MultipleScattering, OnceScatteredFluenceOfACubeIsTheAnalyticIntegral)
{
    const Volume vol = cube();
    const MsSource ms = build_ms_source(vol, sun(), settings(1));
    ASSERT_GT(ms.data.size(), 0u);
    // Near the top (lit) face, the middle and the bottom, on the axis.
    for (const double y : {0.45, 1.05, 1.65}) {
        const double x[3] = {1.0, y, 1.0};
        double got = 0.0, want = 0.0;
        block_means(ms, x, got, want);
        EXPECT_NEAR(got / want, 1.0, 0.03) << "y " << y << ": " << got << " vs " << want;
    }
}

TEST(MultipleScattering, PointLightFarAwayIsTheDistantLight)
{
    const Volume vol = cube();
    RenderLight far = sun();
    far.desc.type = light::LightType::Point;
    far.desc.position[0] = 1.0;
    far.desc.position[1] = 201.0;  // 200 above the cube's centre
    far.desc.position[2] = 1.0;
    far.desc.decay = light::Decay::Quadratic;
    const RenderSettings S = settings(1);
    const MsSource a = build_ms_source(vol, sun(), S), b = build_ms_source(vol, far, S);
    // The fluence over the whole grid, × d² for the point light's 1/r² at
    // the cube (which varies by ±1 % over it).
    double sa = 0.0, sb = 0.0;
    for (size_t i = 0; i < a.data.size(); i += 3) {
        sa += a.data[i];
        sb += b.data[i] * 200.0 * 200.0;
    }
    EXPECT_NEAR(sb / sa, 1.0, 0.02);
}

TEST(MultipleScattering, AlbedoZeroHasNoScatteredLight)
{
    const Volume vol = cube();
    RenderSettings S = settings(4096, 20000);
    S.color[0] = S.color[1] = S.color[2] = 0.0;
    const MsSource ms = build_ms_source(vol, sun(), S);
    for (float v : ms.data) ASSERT_EQ(v, 0.f);
    // Colour per channel: a red material scatters only red.
    S.color[0] = 1.0;
    const MsSource red = build_ms_source(vol, sun(), S);
    double r = 0.0, g = 0.0;
    for (size_t i = 0; i < red.data.size(); i += 3) {
        r += red.data[i];
        g += red.data[i + 1];
    }
    EXPECT_GT(r, 0.0);
    EXPECT_EQ(g, 0.0);
}

TEST(MultipleScattering, SameGridWhateverTheThreadCount)
{
    const Volume vol = cube();
    const RenderSettings S = settings(4096, 50000);
    MsSource one;
    {
        tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
        one = build_ms_source(vol, sun(), S);
    }
    const MsSource many = build_ms_source(vol, sun(), S);
    ASSERT_EQ(one.data.size(), many.data.size());
    EXPECT_TRUE(one.data == many.data);
    EXPECT_GT(one.mean_bounces, 1.0);
}

TEST(MultipleScattering, AGroupIsPerUnitOfItsSummedLightAndSplitsThePhotonsByPower)
{
    // Two lights along one direction, red and blue, traced as a group: per
    // unit of their sum (1, 0, 3), the same fluence per channel as one white
    // light's source times each light's share, and the photons split 1 : 3
    // (their power: luminance × area).
    const Volume vol = cube();
    const RenderSettings S = settings(4096, 200000);
    RenderLight red = sun(), blue = sun();
    red.desc.name = "red";
    red.desc.color[1] = red.desc.color[2] = 0.0;
    blue.desc.name = "blue";
    blue.desc.color[0] = blue.desc.color[1] = 0.0;
    blue.desc.intensity = 3.0 * 0.2126 / 0.0722;  // three times red's luminance
    const MsSource g = build_ms_source(vol, std::vector<RenderLight>{red, blue}, S);
    EXPECT_DOUBLE_EQ(g.radiance[0], 1.0);
    EXPECT_DOUBLE_EQ(g.radiance[1], 0.0);
    EXPECT_DOUBLE_EQ(g.radiance[2], blue.desc.intensity);
    const MsSource w = build_ms_source(vol, sun(), S);
    for (int c = 0; c < 3; ++c) EXPECT_DOUBLE_EQ(w.radiance[c], sun().desc.intensity * sun().desc.color[c]);
    double gr = 0, gg = 0, gb = 0, ww = 0;
    for (size_t i = 0; i < g.data.size(); i += 3) {
        gr += g.data[i];
        gg += g.data[i + 1];
        gb += g.data[i + 2];
        ww += w.data[i];
    }
    // Per unit of the group's own channel, each channel is the white light's.
    EXPECT_NEAR(gr / ww, 1.0, 0.02);
    EXPECT_EQ(gg, 0.0);
    EXPECT_NEAR(gb / ww, 1.0, 0.02);
    // A group of one is that light's source exactly.
    const MsSource one = build_ms_source(vol, std::vector<RenderLight>{sun()}, S);
    EXPECT_TRUE(one.data == w.data);
    EXPECT_EQ(one.key, w.key);
    // Lights with different phases cannot share one walk.
    RenderLight other = sun();
    other.desc.name = "other";
    other.desc.phase = PhaseKind::HG;
    other.desc.phase_g = 0.5;
    EXPECT_THROW(build_ms_source(vol, std::vector<RenderLight>{sun(), other}, S), InputError);
}

TEST(Render, LightsNamingOneLayerSumIntoIt)
{
    const Volume vol = cube();
    RenderSettings S;
    S.K = kK;
    CameraDesc cd;
    cd.position[0] = 1.0;
    cd.position[1] = 1.0;
    cd.position[2] = 8.0;
    cd.aim[0] = cd.aim[1] = cd.aim[2] = 1.0;
    cd.fov = 30.0;
    cd.width = 24;
    cd.height = 16;
    const Camera cam = make_camera(cd);
    RenderLight a = sun(), b = sun(), c = sun();
    a.desc.name = "sky_e00";
    b.desc.name = "sky_e01";
    b.desc.direction[0] = -0.5;
    c.desc.name = "key";
    c.desc.direction[2] = -1.0;
    a.layer = b.layer = "sky";
    const io::Image img = cumulo::render::render(vol, cam, {a, b, c}, S);
    const std::vector<std::string> want = {"R",     "G",     "B",     "A",     "sky.R", "sky.G",
                                           "sky.B", "key.R", "key.G", "key.B", "Z"};
    ASSERT_EQ(img.channels, want);
    // The layer is the sum of the lights' own passes.
    a.layer = b.layer = "";
    const io::Image apart = cumulo::render::render(vol, cam, {a, b, c}, S);
    const int nc = img.channel_count(), na = apart.channel_count();
    for (int p = 0; p < cam.width * cam.height; ++p) {
        for (int k = 0; k < 3; ++k) {
            EXPECT_NEAR(img.data[size_t(p) * nc + 4 + k],
                        apart.data[size_t(p) * na + 4 + k] + apart.data[size_t(p) * na + 7 + k], 1e-6f);
            EXPECT_EQ(img.data[size_t(p) * nc + k], apart.data[size_t(p) * na + k]);
        }
        EXPECT_EQ(img.data[size_t(p) * nc + nc - 1], apart.data[size_t(p) * na + na - 1]);
    }
    // A layer named like another light (whose pass is its own) is refused.
    a.layer = "key";
    EXPECT_THROW(cumulo::render::render(vol, cam, {a, b, c}, S), InputError);
    a.layer = "bad name";
    EXPECT_THROW(cumulo::render::render(vol, cam, {a, b, c}, S), InputError);
}

TEST(MultipleScattering, RefusesBadSettingsAndSingleScatteredLights)
{
    const Volume vol = cube();
    RenderSettings S = settings(1);
    S.ms_voxel = -1;
    EXPECT_THROW(build_ms_source(vol, sun(), S), InputError);
    S.ms_voxel = 33;
    EXPECT_THROW(build_ms_source(vol, sun(), S), InputError);
    S = settings(1, 10.0);
    EXPECT_THROW(build_ms_source(vol, sun(), S), InputError);
    S = settings(1);
    S.multiple_scattering = light::MultipleScattering::None;
    EXPECT_THROW(build_ms_source(vol, sun(), S), InputError);
}

TEST(MultipleScattering, AutomaticCellIsAboutThreeQuartersOfAnOpticalDepth)
{
    // ms_voxel 0: round(0.75 / (K · scale · max · voxel)) within [2, 8]; a
    // cell given is kept.
    const Volume vol = cube();
    RenderSettings S = settings(1);
    S.ms_voxel = 0;
    const double per_voxel = double(vol.max_value) * vol.voxel_size;
    for (const double tau : {0.15, 0.2, 0.25, 0.4, 0.01, 5.0}) {
        S.K = tau / per_voxel;
        const int want = int(std::lround(std::clamp(kMsCellDepth / tau, 2.0, 8.0)));
        EXPECT_EQ(ms_cell(vol, S), want) << tau;
    }
    S.K = 0.15 / per_voxel;  // cells of 5
    S.density_scale = 2.0;   // twice as dense: half the cell, rounded
    EXPECT_EQ(ms_cell(vol, S), 3);
    S.ms_voxel = 2;
    EXPECT_EQ(ms_cell(vol, S), 2);
}

TEST(MultipleScattering, AutomaticCellIsCoarserWhereTheGridWouldHaveTooManyCells)
{
    // Two dense voxels 640 voxels apart: cells of 2 would make a grid of
    // ~322³ = 33 M cells, cells of 3 ~215³ = 10 M, of 4 ~162³ = 4.3 M
    // (kMsAutoCells is 8.4 M): the automatic cell is 4, and an explicit
    // one is kept.
    openvdb::initialize();
    auto g = openvdb::FloatGrid::create(0.f);
    g->tree().setValue(openvdb::Coord(0), 1.f);
    g->tree().setValue(openvdb::Coord(640), 1.f);
    g->setTransform(openvdb::math::Transform::createLinearTransform(kVoxel));
    g->setName("density");
    const Volume vol = make_volume(g);
    RenderSettings S = settings(1);
    S.ms_voxel = 0;
    S.K = 1.0 / (double(vol.max_value) * vol.voxel_size);  // by the optical depth alone: round(0.75) → 2
    EXPECT_EQ(ms_cell(vol, S), 4);
    S.ms_voxel = 2;
    EXPECT_EQ(ms_cell(vol, S), 2);
}

TEST(PhaseSampler, MeanCosineIsTheLobes)
{
    // HG's mean cosine is g; the dual lobe's (1 − w) g + w g2.
    for (const auto& [kind, want] : {std::pair<PhaseKind, double>{PhaseKind::HG, 0.8},
                                     std::pair<PhaseKind, double>{PhaseKind::Dual, 0.7 * 0.8 + 0.3 * -0.4}}) {
        PhaseDesc p;
        p.kind = kind;
        p.g = 0.8;
        p.g2 = -0.4;
        p.w = 0.3;
        const std::vector<float> cdf = phase_cdf(p);
        PhaseSampler S{cdf.data()};
        Pcg32 rng(7, 3);
        double mean = 0.0;
        const int n = 200000;
        for (int i = 0; i < n; ++i) mean += S.sample_cos(rng.uniform());
        EXPECT_NEAR(mean / n, want, 0.01) << to_string(kind);
    }
}

TEST(PhaseSampler, ForwardCapIsThePhasesMassThereAndIsNeverSampled)
{
    // HG's mass within θc of forward, from its CDF over cos θ:
    // P(μ > μc) = 1 − (1 − g²)/(2g)·(1/√(1 + g² − 2gμc) − 1/(1 + g)).
    PhaseDesc hg;
    hg.kind = PhaseKind::HG;
    hg.g = 0.9;
    for (const double cap : {1.0, 3.0, 10.0}) {
        const double g = hg.g, mc = std::cos(cap * M_PI / 180.0);
        const double want = 1.0 - (1 - g * g) / (2 * g) * (1 / std::sqrt(1 + g * g - 2 * g * mc) - 1 / (1 + g));
        EXPECT_NEAR(forward_cap_fraction(hg, cap), want, 2e-3) << cap;
    }
    PhaseDesc iso;
    iso.kind = PhaseKind::Isotropic;
    EXPECT_EQ(forward_cap_fraction(iso, 3.0), 0.0);  // never truncated
    EXPECT_EQ(forward_cap_fraction(hg, 0.0), 0.0);
    // Mie's spike: about half its mass within 3° (Jendersie & d'Eon's fit at
    // 20 µm: w_D 0.50, 90 % of the HG(0.995) lobe inside the cap).
    PhaseDesc mie;
    mie.kind = PhaseKind::Mie;
    const double fm = forward_cap_fraction(mie, 3.0);
    EXPECT_GT(fm, 0.43);
    EXPECT_LT(fm, 0.48);
    // The truncated sampler never lands inside the cap, and its mean cosine
    // is the phase's outside it: (g − f·E[μ | cap]) / (1 − f).
    for (const PhaseDesc& p : {hg, mie}) {
        const double cap = 3.0, mc = std::cos(cap * M_PI / 180.0);
        const double f = forward_cap_fraction(p, cap);
        double m_all = 0.0, m_cap = 0.0, w_cap = 0.0;
        const int n = 400000;
        for (int i = 0; i < n; ++i) {  // ∫ μ p dω by the midpoint rule over θ
            const double th = (i + 0.5) * M_PI / n, mu = std::cos(th);
            const double w = phase_value(p, mu) / (4 * M_PI) * 2 * M_PI * std::sin(th) * (M_PI / n);
            m_all += mu * w;
            if (mu > mc) {
                m_cap += mu * w;
                w_cap += w;
            }
        }
        EXPECT_NEAR(w_cap, f, 3e-3);
        const double want = (m_all - m_cap) / (1.0 - w_cap);
        const std::vector<float> cdf = phase_cdf(p, cap);
        PhaseSampler S{cdf.data()};
        Pcg32 rng(11, 5);
        double mean = 0.0, top = -1.0;
        const int ns = 200000;
        for (int i = 0; i < ns; ++i) {
            const double mu = S.sample_cos(rng.uniform());
            mean += mu;
            top = std::max(top, mu);
        }
        EXPECT_LE(top, mc + 1e-5) << to_string(p.kind);
        EXPECT_NEAR(mean / ns, want, 0.01) << to_string(p.kind);
    }
}

TEST(MultipleScattering, CameraPhaseKeepsLightFromEveryDirectionAndFollowsALobe)
{
    // A source whose light comes equally from every direction (each bin's
    // share its solid angle, measured as the resolve measures it) is seen
    // as M through any phase; all of it in the bin around +x is brighter
    // seen from +x through a forward HG and darker from −x.
    MsSource ms;
    ms.n[0] = ms.n[1] = ms.n[2] = 1;
    ms.nd[0] = ms.nd[1] = ms.nd[2] = 1;
    ms.data = {1.f, 1.f, 1.f};
    ms.grid_transform = openvdb::math::Transform::createLinearTransform(1.0);
    const Vec3* bins = ms_bin_directions();
    WalkParams W;
    W.bins = bins;
    W.nbins = kMsBins;
    std::vector<double> share(kMsBins, 0.0);
    Pcg32 rng(99, 5);
    const int n = 1 << 18;
    for (int i = 0; i < n; ++i)
        share[direction_bin(W, scatter_dir(Vec3{0, 0, 1}, 1.f - 2.f * rng.uniform(), rng))] += 1.0 / n;
    ms.dirs.assign(kMsBins, 0.f);
    for (int b = 0; b < kMsBins; ++b) ms.dirs[b] = float(share[b]);
    PhaseDesc mie;
    mie.kind = PhaseKind::Mie;
    PhaseDesc dual;
    dual.kind = PhaseKind::Dual;
    dual.g = 0.8;
    for (const PhaseDesc& p : {mie, dual})
        for (const Vec3 eye : {Vec3{5, 0, 0}, Vec3{2, 3, -4}})
            EXPECT_NEAR(resolve_ms_view(ms, p, eye)[0], 1.f, 0.02) << to_string(p.kind);
    int bx = 0;
    for (int b = 0; b < kMsBins; ++b)
        if (bins[b].x > bins[bx].x) bx = b;
    ms.dirs.assign(kMsBins, 0.f);
    ms.dirs[bx] = 1.f;
    const Vec3 d = bins[bx];
    PhaseDesc hg;
    hg.g = 0.8;
    const float ahead = resolve_ms_view(ms, hg, d * 5.f)[0], behind = resolve_ms_view(ms, hg, d * -5.f)[0];
    EXPECT_GT(ahead, 3.f);
    EXPECT_LT(behind, 1.f);
}
