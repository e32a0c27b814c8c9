/// @file test_march.cpp
/// @brief march_ray itself (render/kernels/march.h) on a box of constant
///        density: alpha against the analytic transmittance, the radiance
///        of an unshadowed isotropic light equal to alpha (eqs. 3.5–3.8
///        telescope), and the deep samples composited front to back equal
///        to the flat pixel; on an optically thick box (K·ρ·voxel = 40),
///        the default step's radiance and depth against the analytic
///        integrals, and the shadow maps' optical depth near its face.

#include "cumulo/render/camera_desc.h"
#include "cumulo/render/kernels/dsm_sweep.h"
#include "cumulo/render/kernels/march.h"
#include "cumulo/render/volume.h"

#include <gtest/gtest.h>

#include <openvdb/openvdb.h>

#include <cmath>
#include <vector>

using namespace cumulo;
using namespace cumulo::render;

namespace {

constexpr int kN = 24;         // voxels per side of the box
constexpr double kVs = 0.1;    // voxel size
constexpr float kK = 1.5f;     // extinction per unit density per world unit

/// Density @a rho on voxels [0, kN)³ (a fog box), 0 outside.
Volume box_volume(float rho = 1.f)
{
    openvdb::initialize();
    auto g = openvdb::FloatGrid::create(0.f);
    g->setTransform(openvdb::math::Transform::createLinearTransform(kVs));
    g->setGridClass(openvdb::GRID_FOG_VOLUME);
    g->denseFill(openvdb::CoordBBox(openvdb::Coord(0), openvdb::Coord(kN - 1)), rho, true);
    return make_volume(g);
}

/// The thick box: K·ρ·voxel = 40 (one default step's optical depth).
constexpr double kThickTau = 40.0;

/// ∫ρ over the first x voxels (voxel units, ρ 1) past the box's +z face
/// along its axis: the trilinear density rises linearly from 0 at index
/// z = kN to 1 at z = kN − 1, then stays 1.
double face_depth(double x) { return x <= 0.0 ? 0.0 : (x < 1.0 ? 0.5 * x * x : x - 0.5); }

/// A camera on the box's axis looking down −z through its middle.
Camera axis_camera()
{
    CameraDesc d;
    const double c = 0.5 * (kN - 1) * kVs;
    d.position[0] = c, d.position[1] = c, d.position[2] = 10.0;
    d.aim[0] = c, d.aim[1] = c, d.aim[2] = c;
    d.fov = 1.0;  // every pixel's ray crosses the box along ~z
    d.width = d.height = 3;
    return make_camera(d);
}

LightView sun()
{
    LightView L;
    L.type = light::LightType::Distant;
    L.radiance = {1.f, 0.5f, 0.25f};
    L.dir = {0.f, -1.f, 0.f};
    L.shadow = light::ShadowGrid::None;
    return L;
}

MarchParams params(float step_voxels)
{
    MarchParams P;
    P.step = float(step_voxels * kVs);
    P.K = kK;
    P.cutoff = 0.f;  // march the whole box
    return P;
}

} // namespace

TEST(March, ConstantBoxAlphaIsAnalytic)
{
    const Volume vol = box_volume();
    const DensityView dv = density_view(vol);
    const Camera cam = axis_camera();
    const LightView L = sun();
    // Along the axis the trilinear density is 1 between the first and last
    // voxel centres and falls linearly to 0 over one voxel beyond each: the
    // optical depth is K·kN·vs.
    const double want = 1.0 - std::exp(-double(kK) * kN * kVs);
    for (float step : {1.f, 0.5f, 0.25f}) {
        PixelResult px;
        march_ray(cam, dv, &L, 1, params(step), 1, 1, px);
        EXPECT_NEAR(px.alpha, want, 2e-3) << "step " << step;
        // No shadow, isotropic phase: Σ T (1 − ΔT) = 1 − T_end = alpha.
        EXPECT_NEAR(px.light[0].x, px.alpha * 1.f, 1e-5f);
        EXPECT_NEAR(px.light[0].y, px.alpha * 0.5f, 1e-5f);
        EXPECT_NEAR(px.light[0].z, px.alpha * 0.25f, 1e-5f);
        EXPECT_GT(px.samples, 0u);
    }
    // A ray that misses the box: nothing.
    CameraDesc d;
    d.position[0] = 50, d.position[1] = 50, d.position[2] = 10;
    d.aim[0] = 50, d.aim[1] = 50, d.aim[2] = 0;
    d.width = d.height = 1;
    PixelResult miss;
    march_ray(make_camera(d), dv, &L, 1, params(1.f), 0, 0, miss);
    EXPECT_EQ(miss.alpha, 0.f);
    EXPECT_EQ(miss.light[0].x, 0.f);
}

TEST(March, DeepSamplesCompositeToTheFlatPixel)
{
    const Volume vol = box_volume();
    const DensityView dv = density_view(vol);
    const Camera cam = axis_camera();
    const LightView L = sun();
    for (float max_alpha : {0.2f, 0.6f}) {
        DeepParams DP;
        DP.enabled = true;
        DP.max_alpha = max_alpha;
        std::vector<float> out(size_t(256) * deep_stride(DP, 1));
        DeepSink sink;
        sink.data = out.data();
        sink.capacity = 256;
        PixelResult flat, px;
        march_ray(cam, dv, &L, 1, params(0.5f), 1, 1, flat);
        march_ray(cam, dv, &L, 1, params(0.5f), 1, 1, px, &DP, &sink);
        EXPECT_NEAR(px.alpha, flat.alpha, 1e-6f);  // deep output does not change the flat pixel
        ASSERT_GT(sink.count, 2);
        ASSERT_LE(sink.count, sink.capacity);
        ASSERT_EQ(deep_stride(DP, 1), 6);  // R G B A Z ZBack
        // Front to back, non-overlapping, each sample's alpha below 1.
        double C[3] = {0, 0, 0}, A = 0;
        float prev_back = 0.f;
        for (int s = 0; s < sink.count; ++s) {
            const float* v = &out[size_t(s) * 6];
            EXPECT_GE(v[4], prev_back - 1e-5f);
            EXPECT_GT(v[5], v[4]);
            EXPECT_LT(v[3], 1.f);
            prev_back = v[5];
            for (int c = 0; c < 3; ++c) C[c] += (1.0 - A) * v[c];  // "over", premultiplied
            A += (1.0 - A) * v[3];
        }
        EXPECT_NEAR(A, px.alpha, 1e-5);
        EXPECT_NEAR(C[0], px.light[0].x, 1e-5);
        EXPECT_NEAR(C[1], px.light[0].y, 1e-5);
        EXPECT_NEAR(C[2], px.light[0].z, 1e-5);
    }
}

TEST(March, AFullDeepSinkCountsEverySampleAndWritesWhatFits)
{
    // The CPU driver relies on this to re-march a pixel into a larger buffer.
    const Volume vol = box_volume();
    const DensityView dv = density_view(vol);
    const Camera cam = axis_camera();
    const LightView L = sun();
    DeepParams DP;
    DP.enabled = true;
    DP.max_alpha = 0.2f;
    const int stride = deep_stride(DP, 1);
    std::vector<float> big(size_t(256) * stride, -1.f), small(size_t(2) * stride + 1, -7.f);
    PixelResult px;
    DeepSink all;
    all.data = big.data();
    all.capacity = 256;
    march_ray(cam, dv, &L, 1, params(0.5f), 1, 1, px, &DP, &all);
    ASSERT_GT(all.count, 2);
    DeepSink two;
    two.data = small.data();
    two.capacity = 2;
    march_ray(cam, dv, &L, 1, params(0.5f), 1, 1, px, &DP, &two);
    EXPECT_EQ(two.count, all.count);  // counted, not written
    for (int k = 0; k < 2 * stride; ++k) EXPECT_EQ(small[k], big[k]);
    EXPECT_EQ(small[2 * stride], -7.f);  // nothing past the capacity
}

TEST(March, AnOpaqueStepIsSplitIntoPiecesBelowHardAlpha)
{
    // exp_fast gives exactly 0 past e^-87: such a step's alpha is 1.
    const Volume vol = box_volume();
    DensityView dv = density_view(vol);
    const Camera cam = axis_camera();
    const LightView L = sun();
    MarchParams P = params(0.5f);
    P.density_scale = 1e4f;  // K rho ds = 1.5e4 * 0.05 per step
    // Steps left whole: split into sub-steps of optical depth 0.25
    // (substep.h), no step is opaque until the 1024 sub-steps a step may
    // have are each thicker than 87, on grids denser still.
    P.max_step_tau = 1e30f;
    P.cutoff = 1e-3f;        // the march stops at the first step
    DeepParams DP;
    DP.enabled = true;
    std::vector<float> out(size_t(4096) * deep_stride(DP, 1));
    DeepSink sink;
    sink.data = out.data();
    sink.capacity = 4096;
    PixelResult px;
    march_ray(cam, dv, &L, 1, P, 1, 1, px, &DP, &sink);
    EXPECT_EQ(px.alpha, 1.f);
    ASSERT_GE(sink.count, 2);
    ASSERT_LE(sink.count, sink.capacity);
    // The first pieces carry all of it: composited they are opaque.
    double A = 0;
    for (int s = 0; s < sink.count; ++s) A += (1.0 - A) * out[size_t(s) * 6 + 3];
    EXPECT_NEAR(A, 1.0, 1e-6);
    EXPECT_GT(out[5], out[4]);
}

TEST(March, AThickBoxAtTheDefaultStepMatchesTheAnalyticIntegral)
{
    // One voxel's optical depth is 40: a sample one voxel deep sees none of
    // the light. A point light with quadratic decay just in front of the
    // +z face makes the light fall by 3.5x across the lit layer, so one
    // jittered sample per voxel misses the radiance by up to ~3x pixel to
    // pixel; steps that follow the optical depth must give every pixel the
    // integral ∫ σ T f ds within 1 % (and the opacity-weighted depth).
    const Volume vol = box_volume();
    const DensityView dv = density_view(vol);
    const Camera cam = axis_camera();
    MarchParams P = params(1.f);  // the default step, 1 voxel
    P.cutoff = 1e-3f;             // the default cutoff
    P.density_scale = float(kThickTau / (double(kK) * kVs));
    const double c = 0.5 * (kN - 1) * kVs, a = 0.25;  // the light a quarter voxel before the face
    LightView L;
    L.type = light::LightType::Point;
    L.radiance = {1.f, 1.f, 1.f};
    L.pos = {float(c), float(c), float((kN + a) * kVs)};
    L.decay = light::Decay::Quadratic;
    L.shadow = light::ShadowGrid::None;
    for (int py = 0; py < 3; ++py)
        for (int px_ = 0; px_ < 3; ++px_) {
            // The analytic integrals along the pixel's ray, from the face
            // (x: voxels past it along z) to where T reaches the cutoff, as
            // the march stops there; the density depends on z alone.
            const Vec3 d = cam.direction(float(px_) + 0.5f, float(py) + 0.5f);
            const double t_face = (cam.position.z - kN * kVs) / -d.z, dt = 1e-6;
            double rad = 0.0, z_w = 0.0, w = 0.0, tau = 0.0;
            for (double t = t_face + 0.5 * dt; std::exp(-tau) > 1e-3; t += dt) {
                const double x = (kN * kVs - (cam.position.z + d.z * t)) / kVs;
                const double sigma = kThickTau / kVs * (x < 1.0 ? x : 1.0);  // per world unit
                const double wk = std::exp(-tau) * -std::expm1(-sigma * dt);
                const double X[3] = {cam.position.x + d.x * t - L.pos.x, cam.position.y + d.y * t - L.pos.y,
                                     cam.position.z + d.z * t - L.pos.z};
                rad += wk / (X[0] * X[0] + X[1] * X[1] + X[2] * X[2]);
                z_w += wk * t * dot(d, cam.forward);
                w += wk;
                tau += sigma * dt;
            }
            PixelResult px;
            march_ray(cam, dv, &L, 1, P, px_, py, px);
            EXPECT_NEAR(px.light[0].x, rad, 0.01 * rad) << "pixel " << px_ << ", " << py;
            EXPECT_NEAR(px.alpha, 1.0 - 1e-3, 1e-3);
            EXPECT_NEAR(px.depth, z_w / w, 0.01 * kVs);
        }
}

TEST(DeepShadowMap, AThickBoxsOpticalDepthMatchesTheAnalyticIntegral)
{
    // dsm_k·ρ·voxel = 40: the box DSM's march and a frustum column's sweep
    // at the default dsm_step (1 voxel) against ∫ρ ds near the +z face,
    // where the midpoint rule alone is off by a third.
    const float rho0 = float(kThickTau / (double(kK) * kVs));
    const Volume vol = box_volume(rho0);
    const BrickView& B = vol.view();
    const float step = float(kVs), dsm_k = kK;
    const double c = 0.5 * (kN - 1) * kVs;
    const Vec3 up{0.f, 0.f, 1.f};
    for (double x0 : {0.1, 0.3, 0.63, 1.37, 4.0}) {
        const Vec3 X{float(c), float(c), float((kN - x0) * kVs)};
        const double want = rho0 * kVs * face_depth(x0);
        const float got = light::optical_depth_toward(B, vol.world_to_index, vol.lo, vol.hi, X, up, 1e30f, step,
                                                      __builtin_huge_valf(), dsm_k);
        EXPECT_NEAR(got, want, 0.01 * want) << "box march from " << x0 << " voxels deep";
    }
    // An orthographic frustum looking down −z, its near plane 0.37 voxel
    // above the face, one voxel per depth step (one sample per segment).
    light::FrustumMap F;
    F.nx = F.ny = 3;
    F.nz = 9;
    F.width = float(4 * kVs);
    F.depth = float((F.nz - 1) * kVs) / F.width;
    F.origin = {float(c), float(c), float((kN + 0.37) * kVs)};
    F.ax = {1.f, 0.f, 0.f};
    F.ay = {0.f, -1.f, 0.f};
    F.az = {0.f, 0.f, -1.f};
    std::vector<float> col(size_t(F.nz)), seg(size_t(F.nz));
    light::sweep_column(F, B, vol.world_to_index, step, 1, 1, col.data(), seg.data(), dsm_k);
    for (int k = 0; k < F.nz; ++k) {
        const double want = rho0 * kVs * face_depth(k - 0.37);
        EXPECT_NEAR(col[k], want, 0.01 * want + 1e-6) << "frustum voxel " << k;
    }
}

namespace {

/// A box light whose shadow map is a grid of voxel 0.4 (four density
/// voxels) over the box, its optical depth @a tau(i, j, k) per voxel.
template <class F>
Volume map_grid(F tau)
{
    auto g = openvdb::FloatGrid::create(0.f);
    g->setTransform(openvdb::math::Transform::createLinearTransform(0.4));
    auto acc = g->getAccessor();
    for (int i = -3; i < 11; ++i)
        for (int j = -3; j < 11; ++j)
            for (int k = -3; k < 40; ++k) acc.setValue(openvdb::Coord(i, j, k), tau(i, j, k));
    return make_volume(g);
}

LightView box_light(const Volume& map, float spacing)
{
    LightView L = sun();
    L.shadow = light::ShadowGrid::Box;
    L.dsm = map.view();
    L.box = map.world_to_index;
    L.dsm_k = 1.f;
    L.lookup_spacing = spacing;
    return L;
}

} // namespace

TEST(March, ACoarseMapLookedUpAtAnchorsGivesTheLightOfEveryStepsLookups)
{
    // A map four density voxels to its side: looked up every other step
    // (lookup_spacing ½ of its voxel = 2 steps) and interpolated between.
    const Volume vol = box_volume(0.5f);
    const DensityView dv = density_view(vol);
    const Camera cam = axis_camera();
    const MarchParams P = params(1.f);
    // Linear in the index: the trilinear field is linear along a ray, its
    // interpolant the same to rounding.
    const Volume lin =
        map_grid([](int i, int j, int k) { return 1.f + 0.05f * float(i) + 0.02f * float(j) + 0.04f * float(k); });
    // A smooth field that is not: within a fraction of a percent.
    const Volume wavy = map_grid([](int i, int j, int k) {
        return 0.6f + 0.3f * std::sin(0.9f * float(k)) + 0.1f * std::cos(0.7f * float(i + j));
    });
    for (const Volume* map : {&lin, &wavy}) {
        const LightView every = box_light(*map, 0.f), anchored = box_light(*map, 0.2f);
        for (int py = 0; py < 3; ++py)
            for (int px_ = 0; px_ < 3; ++px_) {
                PixelResult a, b;
                march_ray(cam, dv, &every, 1, P, px_, py, a);
                march_ray(cam, dv, &anchored, 1, P, px_, py, b);
                ASSERT_GT(a.light[0].x, 0.01f);
                const float tol = map == &lin ? 1e-5f : 3e-3f;
                EXPECT_NEAR(b.light[0].x, a.light[0].x, tol * a.light[0].x) << "pixel " << px_ << ", " << py;
                EXPECT_EQ(b.alpha, a.alpha);
                // Every other sample's lookup, and each batch's last
                // (the box's 25 samples are one batch); the wavy map's
                // light changes faster than kAnchorLight in places, where
                // every sample is looked up.
                if (map == &lin) EXPECT_LE(b.lookups, a.lookups / 2 + 2);
                EXPECT_LT(b.lookups, a.lookups);
                EXPECT_GE(b.lookups, a.lookups / 2);
            }
    }
}

TEST(LookupAnchors, AreAtMostTheSpacingApartAndKeepBothSidesOfAGap)
{
    // 20 samples one apart, an empty gap, then 10 more.
    float t[30], x[30], y[30], z[30];
    for (int j = 0; j < 30; ++j) {
        t[j] = j < 20 ? float(j) : float(j + 20);
        x[j] = 3.f * t[j] + 1.f;
        y[j] = -t[j];
        z[j] = 0.5f;
    }
    LookupAnchors<64> A;
    A.build(4.5f, t, x, y, z, 30);
    ASSERT_GE(A.n, 2);
    // Anchors are samples: the first and the last among them.
    EXPECT_EQ(A.x[0], x[0]);
    EXPECT_EQ(A.x[A.n - 1], x[29]);
    bool gap_left = false, gap_right = false;
    for (int a = 0; a + 1 < A.n; ++a) {
        const float t0 = (A.x[a] - 1.f) / 3.f, t1 = (A.x[a + 1] - 1.f) / 3.f;
        const bool neighbours = t1 - t0 == 1.f || (t0 == 19.f && t1 == 40.f);
        EXPECT_TRUE(t1 - t0 <= 4.5f || neighbours) << "anchors at " << t0 << " and " << t1;
        gap_left = gap_left || t0 == 19.f;
        gap_right = gap_right || t1 == 40.f;
    }
    EXPECT_TRUE(gap_left && gap_right) << "both sides of the gap are looked up";
    EXPECT_LT(A.n, 12);
    // A linear function of t interpolates to itself; an anchor's value is its own.
    float va[65], out[30];
    for (int a = 0; a < A.n; ++a) va[a] = A.x[a];
    A.interpolate(va, out, 30);
    for (int j = 0; j < 30; ++j) EXPECT_NEAR(out[j], x[j], 1e-4f) << "sample " << j;
    EXPECT_EQ(out[0], x[0]);
    EXPECT_EQ(out[29], x[29]);
}
