"""Environment (dome) lights (cumulo.environment): a lat-long sky as distant
lights with their own DSMs, one pass, one multiple-scattering source.

* The map's orientation is OpenEXR's lat-long (ImfEnvmap.h), turned by
  ``rotate`` right-handed about +Y; Blender's (from Cycles' mapping) is
  ``rotate=90``.
* The median cut keeps the map's irradiance, and a map of one bright spot
  renders as the distant light from that spot (same irradiance).
* An optically thin cloud under a uniform sky has the analytic radiance
  (isotropic phase).
* The directions' passes are one layer that sums to the beauty (flat and
  deep); one and two threads give the same pixels; a second frame reads
  every DSM and the source from the cache.
* Bad input fails before any work, naming the light and the field.

Against Mitsuba's ``envmap`` (single and full multiple scattering):
bench/env_validation.py.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import cumulo
from cumulo import _core, io
from cumulo import environment as env
from cumulo import render as rn

from conftest import error_line, soft_ball

N, VS = 32, 0.1
CAMERA = dict(position=(0.0, 0.4, 9.0), aim=(0.0, 0.0, 0.0), fov=30.0, width=48, height=36)


@pytest.fixture(scope="module")
def blob():
    """A soft ball of radius ~1.2 (peak density 1)."""
    return soft_ball(N, VS, 1.2, 0.3)


def write_map(path, rgb):
    img = _core.Image(np.ascontiguousarray(rgb, dtype=np.float32), ["R", "G", "B"])
    o = _core.ExrOptions()
    o.half = False
    _core.write_exr(str(path), img, o)
    return str(path)


def render(volume, lights, want_deep=False, **settings):
    settings = {**rn.THESIS_LOOK, **settings}
    scene = rn.Scene(volume=volume, camera=rn.Camera(**CAMERA), lights=list(lights),
                     settings=rn.RenderSettings(**settings))
    return rn.render(scene, want_deep=want_deep)


def sky(name="sky", **kw):
    kw.setdefault("resolution", (48, 48, 48))
    return rn.Light(name, type="environment", **kw)


def test_the_map_is_openexr_latlong_and_rotate_turns_it_right_handed_about_y():
    d = env.direction(np.array([0.5, 0.25, 0.75, 0.0, 0.3]), np.array([0.5, 0.5, 0.5, 0.5, 0.0]))
    np.testing.assert_allclose(d[:4], [[0, 0, 1], [1, 0, 0], [-1, 0, 0], [0, 0, -1]], atol=1e-12)
    np.testing.assert_allclose(d[4], [0, 1, 0], atol=1e-12)   # the top row is +Y
    # rotate=90: the centre's +Z goes to +X (a right-handed turn about +Y).
    np.testing.assert_allclose(env.direction(0.5, 0.5, rotate=90.0), [1, 0, 0], atol=1e-12)
    rng = np.random.default_rng(3)
    u, v = rng.random(50), rng.uniform(0.02, 0.98, 50)
    for rot in (0.0, 37.0, -120.0):
        uu, vv = env.map_uv(env.direction(u, v, rot), rot)
        np.testing.assert_allclose(np.stack([uu, vv]), np.stack([u, v]), atol=1e-9)


def test_blender_equirectangular_world_is_rotate_90():
    # Cycles' direction_to_equirectangular (its default range): u = 0.5 −
    # atan2(y, x)/2π in Blender's Z-up world, whose (x, y, z) is Y-up
    # (x, z, −y). The same pixel's direction in cumulo at rotate=90:
    rng = np.random.default_rng(5)
    u, v = rng.random(40), rng.uniform(0.05, 0.95, 40)
    ours = env.direction(u, v, rotate=90.0)
    bx, by, bz = ours[:, 0], -ours[:, 2], ours[:, 1]       # back to Blender's axes
    ub = np.mod(0.5 - np.arctan2(by, bx) / (2 * math.pi), 1.0)
    np.testing.assert_allclose(ub, u, atol=1e-9)
    np.testing.assert_allclose(np.arccos(bz) / math.pi, v, atol=1e-9)  # polar angle from Blender's +Z


def test_median_cut_keeps_the_irradiance_and_cuts_equal_powers():
    rgb = env.procedural_sky((0.1, 0.2, 0.5), (0.5, 0.6, 0.7), (0.05, 0.04, 0.03), width=128)
    h, w = rgb.shape[:2]
    E = (rgb * env.pixel_solid_angles(h, w)[:, None, None]).sum(axis=(0, 1))
    regions = env.median_cut(rgb, 16)
    assert len(regions) == 16
    np.testing.assert_allclose(np.sum([r.irradiance for r in regions], axis=0), E, rtol=1e-9)
    assert sum(r.solid_angle for r in regions) == pytest.approx(4 * math.pi, rel=1e-9)
    lum = np.array([r.irradiance for r in regions]) @ [0.2126, 0.7152, 0.0722]
    assert lum.max() / lum.min() < 2.5          # nearly equal powers (pixel-sized cuts)
    # Each light travels away from its region: from the sky, downward.
    assert sum(r.direction[1] < 0 for r in regions) >= 12
    # A uniform white sphere: 4π of irradiance, L = 1.
    white = np.ones((32, 64, 3))
    assert sum(r.irradiance[0] for r in env.median_cut(white, 8)) == pytest.approx(4 * math.pi, rel=1e-9)
    assert env.median_cut(np.zeros((16, 32, 3)), 8) == []   # a black map gives no light


def test_a_map_of_one_bright_spot_renders_as_the_distant_light_from_it(blob, tmp_path):
    h, w = 64, 128
    rgb = np.zeros((h, w, 3))
    iy, ix = 20, 45
    rgb[iy, ix] = (900.0, 600.0, 300.0)   # a small sun: E ≈ (1.6, 1.1, 0.5)
    path = write_map(tmp_path / "spot.exr", rgb)
    toward = env.direction((ix + 0.5) / w, (iy + 0.5) / h)
    E = rgb[iy, ix] * env.pixel_solid_angles(h, w)[iy]
    for mode in ("none", "full"):
        extra = dict(multiple_scattering=mode, ms_photons=40000, ms_voxel=2, K=6.0)
        a = render(blob, [sky(map=path, samples=4)], **extra)
        b = render(blob, [rn.Light("sky", direction=tuple(-toward), color=tuple(E / (4 * math.pi)), angle=0.0,
                                   resolution=(48, 48, 48))], **extra)
        A, B = a.array[..., :3].astype(np.float64), b.array[..., :3].astype(np.float64)
        assert B.mean() > 1e-4
        # The spot is one region of its own (4 asked, 1 with power); its
        # disc is one pixel's solid angle: the same light.
        assert abs(A.mean() / B.mean() - 1) < 0.01, mode
        assert np.abs(A - B).mean() / B.mean() < 0.02, mode


def test_a_thin_cloud_under_a_uniform_sky_has_the_analytic_radiance(blob, tmp_path):
    # Radiance L all round, optically thin: every point sees L from every
    # direction unshadowed, so the pixel is L (1 − e^(−τ)) for any phase.
    L = 0.8
    path = write_map(tmp_path / "white.exr", np.full((64, 128, 3), L))
    # τ ≤ 0.01 through the ball: its own shadow takes < 0.5 %. (Isotropic:
    # a forward-peaked phase against a few wide regions is the method's
    # weak case, measured in BENCHMARKS.md, not asserted here.)
    r = render(blob, [sky(map=path, samples=16)], K=0.004, cutoff=0.0, phase="isotropic")
    a = r.array.astype(np.float64)
    alpha = a[..., 3]
    covered = alpha > 1e-4
    expect = L * alpha[covered]
    np.testing.assert_allclose(a[..., 0][covered], expect, rtol=0.01)
    assert a[..., 0][covered].sum() == pytest.approx(expect.sum(), rel=0.006)


def test_directions_are_one_layer_that_sums_to_the_beauty_flat_and_deep(blob):
    lights = [sky(samples=6), rn.Light("sun", direction=(-0.4, -1.0, -0.3), resolution=(48, 48, 48))]
    r = render(blob, lights, want_deep=True, K=5.0, deep_per_light=True, multiple_scattering="full",
               ms_photons=30000, ms_voxel=2)
    assert r.channels == ["R", "G", "B", "A", "sky.R", "sky.G", "sky.B", "sun.R", "sun.G", "sun.B", "Z"]
    a = r.array.astype(np.float64)
    np.testing.assert_allclose(a[..., 4:7] + a[..., 7:10], a[..., :3], rtol=1e-5, atol=1e-6)
    assert a[..., 4:7].mean() > 0.05 * a[..., :3].mean()   # the sky lights it
    assert list(r.deep.channels)[6:] == ["sky.R", "sky.G", "sky.B", "sun.R", "sun.G", "sun.B"]
    # Compositing the deep samples front to back gives the flat passes.
    d = r.deep
    ch = list(d.channels)
    S = np.asarray(d.samples, dtype=np.float64)
    cnt, off = np.asarray(d.counts).ravel(), np.asarray(d.offsets).ravel()
    names = ["R", "A", "sky.R", "sky.B", "sun.G"]
    comp = np.zeros((cnt.size, len(names)))
    for p in np.nonzero(cnt)[0]:
        T = 1.0
        for smp in S[off[p]:off[p] + cnt[p]]:
            comp[p] += T * smp[[ch.index(c) for c in names]]
            T *= 1.0 - smp[ch.index("A")]
    flat = a.reshape(-1, a.shape[-1])
    for i, c in enumerate(names):
        np.testing.assert_allclose(comp[:, i], flat[:, r.channels.index(c)], atol=3e-5, err_msg=c)


def test_threads_do_not_change_the_pixels_and_a_second_frame_reads_the_cache(blob, tmp_path, reset_threads):
    settings = dict(K=5.0, multiple_scattering="full", ms_photons=30000, ms_voxel=2, dsm_cache=str(tmp_path))
    cumulo.set_threads(1)
    one = render(blob, [sky(samples=5)], **settings)
    cumulo.set_threads(2)
    two = render(blob, [sky(samples=5)], **settings)
    np.testing.assert_array_equal(one.array, two.array)
    cold = "\n".join(one.log)
    assert "environment as 5 distant lights" in cold and "(0 read from cache)" in cold
    assert "multiple-scattering source traced" in cold
    warm = "\n".join(two.log)
    assert "(5 read from cache)" in warm and "multiple-scattering source read from cache" in warm


def test_the_environment_photons_are_one_trace_of_the_light_s_budget(blob):
    """One source per environment light, traced with ms_photons in all; its
    brightness is the sum of its directions' own sources."""
    from cumulo.render import to_core
    s = rn.RenderSettings(K=5.0, multiple_scattering="full", ms_photons=80000, ms_voxel=2)
    vol = _core.make_volume(blob)
    subs, _ = env.expand(sky(samples=3), s.working_space)
    rs = to_core(s)
    opts = _core.DsmOptions()
    lights = [_core.RenderLight(to_core(L, K=s.K), _core.build_dsm(vol, to_core(L, K=s.K), opts), None)
              for L in subs]
    group = _core.build_ms_source(vol, lights, rs)
    assert group.photons == 80000
    radiance = np.array(group.radiance)
    np.testing.assert_allclose(radiance, np.sum([L.color for L in subs], axis=0), rtol=1e-6)
    # M_group · Σ(I C) against Σ_k M_k · (I C)_k, each direction traced alone.
    total = np.asarray(group.values(), dtype=np.float64) * radiance
    alone = sum(np.asarray(_core.build_ms_source(vol, l, rs).values(), dtype=np.float64) * np.array(L.color)
                for l, L in zip(lights, subs))
    assert total.sum() == pytest.approx(alone.sum(), rel=0.03)
    assert np.abs(total - alone).sum() / alone.sum() < 0.25   # cell by cell, 80k photons either way


@pytest.mark.parametrize("field,value,expect", [
    ("samples", 0, "samples must be a whole number in 1..64"),
    ("samples", 80, "samples must be a whole number in 1..64"),
    ("intensity", -1.0, "intensity must be finite and >= 0"),
    ("zenith", (0.1, -0.2, 0.3), "zenith must be three numbers >= 0"),
    ("map", "/no/such/sky.exr", "map '/no/such/sky.exr': no such file"),
])
def test_bad_environment_fields_name_the_light_and_the_field(blob, field, value, expect):
    with pytest.raises((_core.InputError, _core.IoError), match="light 'sky'") as e:
        render(blob, [sky(**{field: value})])
    assert expect in str(e.value)


def test_a_map_that_is_not_lat_long_is_refused(blob, tmp_path):
    path = write_map(tmp_path / "square.exr", np.ones((32, 32, 3)))
    with pytest.raises(_core.InputError, match=r"light 'sky': map .*square.exr': 32x32 is not a lat-long map"):
        render(blob, [sky(map=path)])


def test_a_direction_name_taken_by_another_light_is_refused(blob):
    with pytest.raises(_core.InputError, match="another light named 'sky_e01'"):
        render(blob, [sky(samples=4), rn.Light("sky_e01")])


def test_xml_and_set_give_the_environment_light(tmp_path, cli, blob):
    io.write_vdb(str(tmp_path / "ball.vdb"), {"density": blob})
    write_map(tmp_path / "sky.exr", env.procedural_sky((0.1, 0.2, 0.5), (0.5, 0.6, 0.7), (0, 0, 0), width=64))
    xml = tmp_path / "env.xml"
    xml.write_text("""<render>
  <volume file="ball.vdb"/>
  <settings K="5" multiple_scattering="none" phase="isotropic"/>
  <camera position="0 0.4 9" aim="0 0 0" fov="30" width="32" height="24"/>
  <light name="sky" type="environment" map="sky.exr" samples="8" rotate="30" resolution="32 32 32"/>
  <output exr="out.exr" png="out.png"/>
</render>""")
    scene = rn.load_scene(xml)
    L = scene.lights[0]
    assert (L.type, L.samples, L.rotate, L.map) == ("environment", 8, 30.0, str(tmp_path / "sky.exr"))
    p = cli("render", str(xml), "--set", "light.sky.samples=4")
    assert p.returncode == 0, p.stderr
    assert "environment as 4 distant lights" in p.stderr + p.stdout
    assert (tmp_path / "out.exr").exists() and (tmp_path / "out.png").exists()
    bad = tmp_path / "bad.xml"
    bad.write_text(xml.read_text().replace('samples="8"', 'samples="0"').replace("out.", "bad."))
    p = cli("render", str(bad))
    assert p.returncode == 2
    assert "samples" in error_line(p)
    assert not (tmp_path / "bad.exr").exists()


# A homogeneous slab, wide in x and z, its top face at y = 19.5 voxels.
SLAB_VS, SLAB_RHO, SLAB_TOP = 0.1, 1.0, 19.5


@pytest.fixture(scope="module")
def slab():
    a = np.zeros((64, 24, 64), dtype=np.float32)
    a[4:60, 4:20, 4:60] = SLAB_RHO
    return _core.make_volume(io.dense_to_grid(a, voxel_size=SLAB_VS))


def tilted(theta_deg, phi_deg):
    """The way light travels from a direction θ off the zenith."""
    t, p = math.radians(theta_deg), math.radians(phi_deg)
    return (math.sin(t) * math.cos(p), -math.cos(t), math.sin(t) * math.sin(p))


# Three directions θ off the zenith (degrees), their azimuths and weights.
SLAB_DIRS = ((0.0, 0.0, 0.4), (40.0, 30.0, 0.3), (55.0, 200.0, 0.3))


def slab_case(seed, K):
    """SLAB_DIRS as shadow_directions, 400 points at depths d in [0.3, 1.2]
    below the slab's top, d, and the depth of their mean transmittance
    there, −ln(Σ w e^(−K ρ d / cos θ)) / K."""
    rng = np.random.default_rng(seed)
    d = rng.uniform(0.3, 1.2, 400)
    pts = np.stack([rng.uniform(2.8, 3.6, 400), SLAB_TOP * SLAB_VS - d, rng.uniform(2.8, 3.6, 400)], axis=1)
    pts = np.ascontiguousarray(pts, dtype=np.float32)
    w = np.array([w for *_, w in SLAB_DIRS])
    cos = np.cos(np.radians([t for t, *_ in SLAB_DIRS]))
    expect = -np.log((w[None, :] * np.exp(-K * SLAB_RHO * d[:, None] / cos[None, :])).sum(axis=1)) / K
    return tuple((*tilted(t, p), w) for t, p, w in SLAB_DIRS), pts, d, expect


def test_a_soft_shadow_map_holds_its_directions_mean_transmittance(slab):
    # Inside the slab at depth d below its top, light from θ off the
    # zenith has crossed ρ d / cos θ: the map of several such directions
    # must hold τ_eff = −ln(Σ w e^(−K ρ d / cos θ)) / K, the depth of their
    # mean transmittance (dsm.cpp, soft shadows), not the vertical's ρ d.
    K = 2.0
    soft, pts, d, expect = slab_case(5, K)

    def tau(**kw):
        L = rn.Light("k", direction=(0.0, -1.0, 0.0), resolution=(64, 64, 64), dsm_k=K, **kw)
        return _core.build_dsm(slab, rn.to_core(L, K=K), _core.DsmOptions()).sample(pts).astype(np.float64)

    got, hard = tau(shadow_directions=soft), tau()
    np.testing.assert_allclose(hard, SLAB_RHO * d, rtol=0.03)       # the plain map: the vertical's depth
    print(f"soft map / expected depth: {np.abs(got / expect - 1).max():.4f} at most")
    np.testing.assert_allclose(got, expect, rtol=0.03)
    assert np.all(expect > 1.1 * hard)       # what the test tells apart: the slanted paths are longer
    # A spread of nothing is the hard map; the sun's 0.53° keeps its one direction.
    np.testing.assert_allclose(tau(shadow_directions=((0.0, -1.0, 0.0, 1.0),) * 3), hard, rtol=1e-5)
    np.testing.assert_array_equal(tau(angle=0.53), hard)
    # A wide disc (no directions given) is soft too, with its key of its own.
    wide = rn.to_core(rn.Light("k", direction=(0.0, -1.0, 0.0), angle=40.0, dsm_k=K), K=K)
    assert _core.dsm_key(slab, wide, _core.DsmOptions()) != _core.dsm_key(
        slab, rn.to_core(rn.Light("k", direction=(0.0, -1.0, 0.0), dsm_k=K), K=K), _core.DsmOptions())
    # Its directions are uniform in solid angle (1 − cos θ): the mean over
    # μ = cos θ in [cos 20°, 1] of e^(−K ρ d / μ).
    mu = np.linspace(math.cos(math.radians(20.0)), 1.0, 2001)
    disc = -np.log(np.exp(-K * SLAB_RHO * d[:, None] / mu[None, :]).mean(axis=1)) / K
    np.testing.assert_allclose(tau(angle=40.0), disc, rtol=0.03)
    assert np.all(disc > 1.02 * hard)


def test_a_soft_box_map_holds_the_same_where_its_marches_stopped_too(slab):
    # Box maps stop marching once exp(−dsm_k τ) < 1e-7 (τ_cap = 16.1 / K):
    # there the stored value is a bound, and the soft map must still hold
    # the directions' mean depth, not a ratio applied to the bound.
    K = 40.0                                   # τ_cap 0.40
    soft, pts, d, expect = slab_case(6, K)
    L = rn.Light("k", direction=(0.0, -1.0, 0.0), resolution=(64, 64, 64), dsm_k=K, shadow="box",
                 box_voxel_size=SLAB_VS, shadow_directions=soft)
    o = _core.DsmOptions()
    o.dsm_step = 0.25          # a first batch of 32 samples spans 0.8: deeper points stop there, at τ 0.8
    got = _core.build_dsm(slab, rn.to_core(L, K=K), o).sample(pts).astype(np.float64)
    plain = dataclasses.replace(L, shadow_directions=())
    bound = _core.build_dsm(slab, rn.to_core(plain, K=K), o).sample(pts).astype(np.float64)
    capped = bound < 0.97 * SLAB_RHO * d
    assert capped.sum() > 100 and (~capped).sum() > 100     # both kinds of voxel are tested
    np.testing.assert_allclose(got, expect, rtol=0.04)


def test_each_region_shadows_over_its_sub_regions():
    rgb = env.procedural_sky((0.1, 0.2, 0.5), (0.5, 0.6, 0.7), (0.0, 0.0, 0.0), width=128)
    rgb[10, 40] = 5000.0          # a sun of one pixel: a region of its own, one direction
    regions = env.median_cut(rgb, 16)
    spread = [r for r in regions if len(r.shadow_directions) > 1]
    assert len(spread) >= 14
    for r in spread:
        sd = np.array(r.shadow_directions)
        assert 2 <= len(sd) <= env.SHADOW_SPLIT
        assert sd[:, 3].sum() == pytest.approx(1.0, abs=1e-12) and np.all(sd[:, 3] > 0)
        np.testing.assert_allclose(np.linalg.norm(sd[:, :3], axis=1), 1.0, rtol=1e-9)
        # Power-weighted, the sub-regions' directions point where the region's does.
        m = (sd[:, :3] * sd[:, 3:]).sum(axis=0)
        assert np.dot(m / np.linalg.norm(m), r.direction) > 0.9999
    sun = [r for r in regions if r.pixels == 1]
    assert len(sun) == 1 and len(sun[0].shadow_directions) == 1       # one direction: a hard shadow
    np.testing.assert_allclose(sun[0].shadow_directions[0][:3], sun[0].direction, atol=1e-12)


@pytest.mark.parametrize("value,expect", [
    (((0.0, -1.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0)), "shadow_directions must be"),
    (((0.0, -1.0, 0.0, -1.0), (0.0, -1.0, 0.1, 1.0)), "shadow_directions must be"),
    (((0.0, -1.0, 0.0, 0.0), (0.0, -1.0, 0.1, 0.0)), "weights must not all be 0"),
    (((math.nan, -1.0, 0.0, 1.0),), "shadow_directions must be"),
])
@pytest.mark.parametrize("field", ["shadow_directions", "phase_directions"])
def test_bad_shadow_directions_name_the_light_and_the_field(blob, value, expect, field):
    with pytest.raises(_core.InputError, match="light 'key'") as e:
        render(blob, [rn.Light("key", **{field: value}, resolution=(32, 32, 32))])
    assert expect.replace("shadow_directions", field) in str(e.value)


def test_too_many_phase_directions_is_refused(blob):
    many = tuple((0.0, -1.0, 0.01 * k, 1.0) for k in range(17))
    with pytest.raises(_core.InputError, match="light 'key': phase_directions: at most 16"):
        render(blob, [rn.Light("key", phase_directions=many, resolution=(32, 32, 32))])


def test_a_light_of_several_directions_emits_its_photons_from_each(blob):
    # Its source is the weighted sum of its directions' own sources (the
    # first collisions lie where each direction's light reaches, as its
    # soft map's single scattering does), not its centre direction's.
    from cumulo.render import to_core
    s = rn.RenderSettings(K=5.0, multiple_scattering="full", ms_photons=80000, ms_voxel=2, phase="isotropic")
    vol, rs, opts = _core.make_volume(blob), to_core(s), _core.DsmOptions()
    top, side = (0.0, -1.0, 0.0), (-0.94, -0.34, 0.0)
    centre = tuple(np.array(top) * 0.7 + np.array(side) * 0.3)

    def source(direction, **kw):
        L = to_core(rn.Light("k", direction=direction, resolution=(32, 32, 32), **kw), K=s.K)
        return np.asarray(_core.build_ms_source(vol, _core.RenderLight(L, _core.build_dsm(vol, L, opts), None),
                                                rs).values(), dtype=np.float64)

    both = source(centre, shadow_directions=((*top, 0.7), (*side, 0.3)))
    mix = 0.7 * source(top) + 0.3 * source(side)
    hard = source(centre)
    assert both.sum() == pytest.approx(mix.sum(), rel=0.03)
    err = np.abs(both - mix).sum() / mix.sum()
    assert err < 0.08, err                                  # cell by cell, 80k photons either way (0.047)
    assert np.abs(hard - mix).sum() / mix.sum() > 2 * err    # what it tells apart: one direction (0.118)


def test_a_region_s_weights_toward_the_camera_give_its_sub_directions_sum():
    """view_weighted's identity: seen from the direction it was weighted
    for, a region's summed phases (its phase_directions) × its weighted
    mean transmittance is Σ_m w_m p(ω_m) T_m, for any transmittances T_m;
    its colour is unchanged; an isotropic phase or a one-direction region
    is left as it was."""
    lights, _ = env.expand(sky(samples=8), "ACEScg")
    rs = rn.to_core(rn.RenderSettings(phase="dual", phase_g=0.8, phase_g2=-0.4, phase_w=0.3))
    wo = np.array([0.2, 0.3, 1.0]) / np.linalg.norm([0.2, 0.3, 1.0])
    rng = np.random.default_rng(3)
    for L in lights:
        dirs = np.array(L.shadow_directions)
        assert len(dirs) > 1
        point = _core.phase_table(rs, rn.to_core(dataclasses.replace(L, angle=0.0), K=1.0))
        V = env.view_weighted(L, 5.0 * wo, point)        # any length: a direction
        vd = np.array(V.shadow_directions)
        np.testing.assert_allclose(vd[:, :3], dirs[:, :3])
        assert vd[:, 3].sum() == pytest.approx(1.0, abs=1e-12)
        assert V.phase_directions == L.shadow_directions and V.color == L.color
        p = np.array([env._table_value(point, float(d[:3] @ wo)) for d in dirs])
        lobes = np.array(V.phase_directions)
        phase = sum(w * env._table_value(point, float(np.dot(d, wo))) for *d, w in lobes) / lobes[:, 3].sum()
        for _ in range(3):
            T = rng.uniform(0.0, 1.0, len(dirs))
            assert phase * float(vd[:, 3] @ T) == pytest.approx(float((dirs[:, 3] * p * T).sum()), rel=1e-9)
    iso = _core.phase_table(rn.to_core(rn.RenderSettings(phase="isotropic")), rn.to_core(lights[0], K=1.0))
    assert env.view_weighted(lights[0], wo, iso) is lights[0]
    one = dataclasses.replace(lights[0], shadow_directions=lights[0].shadow_directions[:1])
    assert env.view_weighted(one, wo, point) is one


def test_a_light_s_phase_directions_sum_their_phases(blob):
    """A distant light with phase_directions scatters, per ray, the weighted
    mean of its directions' phases: without shadows its frame is that mean
    of the frames of lights along each direction."""
    look = dict(multiple_scattering="none", phase="dual", phase_g=0.8, phase_g2=-0.4, phase_w=0.3, K=4.0)
    a, b = (0.3, -0.2, -1.0), (-0.6, -0.5, -0.4)
    one = rn.Light("k", direction=(0.0, -1.0, 0.0), angle=0.0, shadow="none",
                   phase_directions=((*a, 3.0), (*b, 1.0)))
    got = render(blob, [one], **look).image.array[..., :3]
    fa, fb = (render(blob, [rn.Light("k", direction=d, angle=0.0, shadow="none")], **look).image.array[..., :3]
              for d in (a, b))
    np.testing.assert_allclose(got, 0.75 * fa + 0.25 * fb, rtol=1e-5, atol=1e-7)
    assert np.abs(fa - fb).max() > 0.1 * fa.max()                  # the two phases differ


def test_a_sky_seen_through_a_forward_lobe_is_the_sum_of_its_sub_directions(blob, monkeypatch):
    """The demo's miss (single scattering, dual phase, plain sky: the
    forward lobe's directions cross the cloud): rendered, the sky is the sum
    of every sub-direction as its own hard-shadowed distant light (the
    quadrature its soft maps stand for), pixel by pixel; without the
    weighting toward the camera it is not."""
    look = dict(multiple_scattering="none", phase="dual", phase_g=0.8, phase_g2=-0.4, phase_w=0.3, K=4.0)
    light = sky(samples=8, intensity=1.0)
    got = render(blob, [light], **look).image.array[..., :3]
    subs = []
    for L in env.expand(light, "ACEScg")[0]:
        for k, (x, y, z, w) in enumerate(L.shadow_directions):
            subs.append(rn.Light(f"{L.name}_{k}", type="distant", direction=(x, y, z), angle=0.0,
                                 color=tuple(c * w for c in L.color), intensity=L.intensity,
                                 resolution=L.resolution))
    ref = sum(render(blob, subs[i:i + 48], **look).image.array[..., :3] for i in range(0, len(subs), 48))
    monkeypatch.setattr(env, "view_weighted", lambda L, *args: L)
    centre = render(blob, [light], **look).image.array[..., :3]
    lit = ref.mean(axis=2) > 0.02 * ref.mean(axis=2).max()
    ratio = got.mean(axis=2)[lit] / ref.mean(axis=2)[lit]
    ratio_centre = centre.mean(axis=2)[lit] / ref.mean(axis=2)[lit]
    err, err_centre = got.mean() / ref.mean() - 1.0, centre.mean() / ref.mean() - 1.0
    print(f"\nsky / sub-directions: mean {1 + err:.4f} (centre's phase {1 + err_centre:.4f}), per pixel "
          f"{ratio.min():.3f}..{ratio.max():.3f} ({ratio_centre.min():.3f}..{ratio_centre.max():.3f})")
    assert abs(err) < 0.01 and abs(err_centre) > 0.05
    assert np.abs(ratio - 1.0).max() < 0.06 < np.abs(ratio_centre - 1.0).max()


@pytest.mark.parametrize("samples", [1, 4])
def test_the_weighting_toward_the_camera_changes_only_the_single_scattering(blob, monkeypatch, samples):
    """The photons of multiple_scattering="full" leave from the unweighted
    sky: with and without view_weighted, the full frames differ by exactly
    what the single-scattering frames do (a sky of one region too, whose
    source is that one light's own)."""
    look = dict(phase="dual", phase_g=0.8, phase_g2=-0.4, phase_w=0.3, K=4.0, ms_delta_m=0.0,
                ms_photons=1 << 15)
    light = sky(samples=samples, intensity=1.0)

    def frames():
        return [render(blob, [light], multiple_scattering=m, **look).image.array[..., :3] for m in ("none", "full")]

    single, full = frames()
    monkeypatch.setattr(env, "view_weighted", lambda L, *args: L)
    single0, full0 = frames()
    assert abs(single.mean() / single0.mean() - 1.0) > 0.01      # the weighting did something
    np.testing.assert_allclose(full - full0, single - single0, atol=2e-6 * float(full.max()))


def test_with_a_forward_lobe_the_sky_s_maps_follow_the_camera_and_its_source_does_not(blob, tmp_path):
    """With the dual phase a still camera reads every map and the source
    back; a camera that moved round the cloud rebuilds the maps (weighted
    toward it) and still reads the source (view-independent)."""
    look = dict(K=5.0, multiple_scattering="full", ms_photons=30000, ms_voxel=2, dsm_cache=str(tmp_path),
                phase="dual", phase_g=0.8, phase_g2=-0.4, phase_w=0.3)

    def frame(position):
        scene = rn.Scene(volume=blob, camera=rn.Camera(**{**CAMERA, "position": position}),
                         lights=[sky(samples=5)], settings=rn.RenderSettings(**look))
        return "\n".join(rn.render(scene).log)

    assert "(0 read from cache)" in frame(CAMERA["position"])
    still = frame(CAMERA["position"])
    assert "(5 read from cache)" in still and "multiple-scattering source read from cache" in still
    moved = frame((6.0, 0.4, 6.0))
    assert "(0 read from cache)" in moved and "multiple-scattering source read from cache" in moved
