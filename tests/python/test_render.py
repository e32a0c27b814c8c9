"""The renderer against analytic answers and its own invariants.

* A homogeneous slab seen straight on: alpha = 1 − exp(−K ρ L) per pixel.
* A camera inside a homogeneous box (and its near clip).
* Frustum and box deep shadow maps against a brute-force march.
* Gobos (near-plane and world-plane), light passes summing to the beauty,
  thread-count independence (arrays and EXR bytes), placement invariance of
  the density grid, deterministic jitter, the RGB pack.

Where the density ends. Density values sit at voxel centres (integer index
coordinates) and are interpolated trilinearly, so a run of N active voxels of
value ρ along an axis (indices a..b, zero at a−1 and b+1) is a plateau from a
to b with a linear ramp of one voxel on each side. Its integral along the
axis is ρ (N − 1) + 2 · ρ/2 = ρ N voxels: the *effective* faces are the outer
faces of the outermost voxels, at a − ½ and b + ½. A ray crossing the slab
at angle θ to the axis sees L = N · voxel / |cos θ|.

Quadrature. The marcher clips each ray to the index box [a − 1, b + 1],
then samples at t0 + (n + ξ) Δs (ξ = ½ without jitter) and multiplies
exp(−K ρ_n Δs). That is the midpoint rule for ∫ρ, exact for a linear
function on each step, so it is exact for the trapezoid profile whenever the
profile's kinks (a − 1, a, b, b + 1) fall on step boundaries. With a step of
one voxel and a ray along the axis they do (t0 is exactly at a − 1); a
camera far away with a 3° field of view is within 1 − cos θ ≈ 1e-4 of that.
For a wide field of view the kinks fall inside steps; the midpoint rule's
error at a kink of slope change s inside a step h is at most s h²/8, so a
step of 1/20 voxel keeps the error in alpha below ~2e-5.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

import cumulo
from cumulo import _core, _imageio, io
from cumulo import render as rn

LUMA = np.array([0.2126, 0.7152, 0.0722], dtype=np.float64)


# ---- helpers -------------------------------------------------------------------


def rays(camera: rn.Camera) -> np.ndarray:
    """Unit world directions of every pixel centre, shape (H, W, 3), float64."""
    cd = rn.to_core(camera)
    out = np.empty((camera.height, camera.width, 3))
    for py in range(camera.height):
        for px in range(camera.width):
            out[py, px] = _core.camera_ray(cd, px + 0.5, py + 0.5)
    return out


def light(name, **kw) -> rn.Light:
    """A light with small frustum grids (fast to build)."""
    kw.setdefault("resolution", (64, 64, 64))
    return rn.Light(name, **kw)


def thesis(**settings) -> rn.RenderSettings:
    """Render settings of the thesis's model (single scattering, isotropic)
    unless the test sets its own: what these invariants are stated for
    (full multiple scattering has its own, test_multiple_scattering.py)."""
    return rn.RenderSettings(**{**rn.THESIS_LOOK, **settings})


def do_render(volume, camera, lights, **settings) -> rn.RenderResult:
    return rn.render(rn.Scene(volume=volume, camera=camera, lights=list(lights), settings=thesis(**settings)))


def write_gobo(path, alpha: np.ndarray, rgb: float = 1.0) -> str:
    """An RGBA float EXR gobo; ``alpha`` is (height, width)."""
    h, w = alpha.shape
    arr = np.empty((h, w, 4), dtype=np.float32)
    arr[..., :3] = rgb
    arr[..., 3] = alpha
    o = _core.ExrOptions()
    o.half = False
    _core.write_exr(str(path), _core.Image(np.ascontiguousarray(arr), ["R", "G", "B", "A"]), o)
    return str(path)


def ray_box(o, d, lo, hi):
    """Entry and exit t of rays o + t d (d: (..., 3)) with the box [lo, hi]."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (np.asarray(lo) - o) / d
        tb = (np.asarray(hi) - o) / d
    t0 = np.minimum(ta, tb).max(axis=-1)
    t1 = np.maximum(ta, tb).min(axis=-1)
    return t0, t1


N_BLOB, VS_BLOB = 48, 0.1


def blob_array(n=N_BLOB, sigma=7.0) -> np.ndarray:
    """A smooth Gaussian blob, peak 1, cut below 1e-3."""
    idx = np.indices((n, n, n), dtype=np.float64) - (n - 1) / 2
    a = np.exp(-(idx ** 2).sum(axis=0) / (2 * sigma ** 2)).astype(np.float32)
    a[a < 1e-3] = 0.0
    return a


@pytest.fixture(scope="module")
def blob():
    """The blob at voxel size 0.1, centred near the origin (world ±2.4)."""
    return io.dense_to_grid(blob_array(), voxel_size=VS_BLOB, origin=(-24, -24, -24))


@pytest.fixture(scope="module")
def blob_volume(blob):
    return _core.make_volume(blob)


def three_lights():
    return [light("key", direction=(-0.5, -1.0, -0.3)),
            light("fill", type="spot", position=(4.0, 1.0, 4.0), direction=(-4.0, -1.0, -4.0), cone=20.0,
                  penumbra=3.0, color=(0.5, 0.6, 1.0)),
            light("rim", type="point", position=(-3.0, 2.0, -4.0), decay="quadratic", intensity=20.0)]


BLOB_CAMERA = dict(position=(0.0, 0.5, 10.0), aim=(0.0, 0.0, 0.0), fov=35.0, width=96, height=64)


# ---- 1. homogeneous slab, straight on --------------------------------------------

SLAB_VS, SLAB_RHO = 0.25, 0.5
SLAB_N = 12                      # active voxels across the slab (z)
SLAB_ORIGIN = (-24, -24, -10)
SLAB_M = np.array([[SLAB_VS, 0, 0, 1.0], [0, SLAB_VS, 0, -2.0], [0, 0, SLAB_VS, 0.5], [0, 0, 0, 1]])


@pytest.fixture(scope="module")
def slab():
    """A 40 x 40 x 12-voxel slab of ρ = 0.5 in a 48 x 48 x 20 array (zero
    border), voxel 0.25, translated and with origin ≠ 0: its active voxels
    are indices -20..19 (x, y) and -6..5 (z)."""
    a = np.zeros((48, 48, 20), dtype=np.float32)
    a[4:44, 4:44, 4:4 + SLAB_N] = SLAB_RHO
    return io.dense_to_grid(a, index_to_world=SLAB_M, origin=SLAB_ORIGIN)


def slab_world(i, j, k):
    return SLAB_M[:3, :3] @ np.array([i, j, k], dtype=float) + SLAB_M[:3, 3]


@pytest.mark.parametrize("fov, distance, step, tol", [
    (3.0, 40.0, 1.0, 1e-5),     # quadrature exact up to 1 − cos θ: a tight bound
    (30.0, 8.0, 0.05, 1e-4),    # rays up to ~19° off the axis, kinks inside steps
], ids=["narrow-exact", "wide-fine-step"])
def test_homogeneous_slab_alpha_is_analytic(slab, fov, distance, step, tol):
    centre = slab_world(-0.5, -0.5, -0.5)            # middle of the active voxels
    cam = rn.Camera(position=tuple(centre + [0, 0, distance]), aim=tuple(centre), fov=fov, width=64, height=48)
    K = 1.2 / (SLAB_RHO * SLAB_N * SLAB_VS)          # τ = 1.2 straight through
    res = do_render(slab, cam, [light("key", shadow="none")], step=step, jitter=False, cutoff=0.0, K=K)
    d = rays(cam)
    # Every ray crosses the two big faces well inside the plateau (else the
    # analytic length below would not apply).
    z_near, z_far = slab_world(0, 0, 5.5)[2], slab_world(0, 0, -6.5)[2]
    for z in (z_near, z_far):
        t = (z - cam.position[2]) / d[..., 2]
        p = np.asarray(cam.position) + t[..., None] * d
        assert np.all(np.abs(p[..., 0] - centre[0]) < 18 * SLAB_VS)
        assert np.all(np.abs(p[..., 1] - centre[1]) < 18 * SLAB_VS)
    L = SLAB_N * SLAB_VS / np.abs(d[..., 2])
    expect = 1.0 - np.exp(-K * SLAB_RHO * L)
    A = res.array[..., res.channels.index("A")]
    err = np.abs(A - expect)
    print(f"slab fov {fov}: max |alpha - analytic| {err.max():.3g}, mean {err.mean():.3g}")
    assert err.max() <= tol, f"max |alpha - analytic| = {err.max():.3g} (mean {err.mean():.3g})"
    # A white unshadowed distant light with the isotropic phase: the radiance
    # Σ T (1 − ΔT) telescopes to 1 − T, i.e. R = G = B = A.
    for c in "RGB":
        np.testing.assert_allclose(res.array[..., res.channels.index(c)], A, atol=2e-6)


# ---- 7. a camera inside the cloud ------------------------------------------------

BOX_VS, BOX_RHO = 0.25, 0.5


@pytest.fixture(scope="module")
def box():
    """ρ = 0.5 in indices 4..43 of a 48³ array (zero border), voxel 0.25."""
    a = np.zeros((48, 48, 48), dtype=np.float32)
    a[4:44, 4:44, 4:44] = BOX_RHO
    return io.dense_to_grid(a, voxel_size=BOX_VS)


@pytest.mark.parametrize("near", [0.0, 1.0, 2.5], ids=["near0", "near1", "near-beyond-face"])
def test_camera_inside_box(box, near):
    # The camera sits at the centre of voxel (24, 24, 12), looking down −z;
    # the effective face is at index 3.5: d = 8.5 voxels = 2.125 world.
    pos = np.array([24.0, 24.0, 12.0]) * BOX_VS
    d_face = (12.0 - 3.5) * BOX_VS
    cam = rn.Camera(position=tuple(pos), aim=tuple(pos - [0, 0, 1]), fov=60.0, width=33, height=25, near=near)
    K = 1.0
    res = do_render(box, cam, [light("key", shadow="none")], step=0.1, jitter=False, cutoff=0.0, K=K)
    d = rays(cam)
    cos = -d[..., 2]                                   # dot(d, forward)
    # Each ray leaves through the −z face, inside the plateau.
    hit = pos + (d_face / cos)[..., None] * d
    assert np.all(np.abs(hit[..., :2] - pos[:2]) < 18 * BOX_VS)
    path = np.maximum(d_face - near, 0.0) / cos        # near clip: a plane at distance `near`
    expect = 1.0 - np.exp(-K * BOX_RHO * path)
    A = res.array[..., res.channels.index("A")]
    err = np.abs(A - expect)
    print(f"inside, near {near}: max |alpha - analytic| {err.max():.3g}")
    assert err.max() <= 1e-3, f"max |alpha - analytic| = {err.max():.3g}"
    if near > d_face + BOX_VS:                         # beyond the density's last ramp
        assert np.all(A == 0.0)
    else:
        centre = A[12, 16]                             # the pixel on the axis
        assert abs(centre - (1 - np.exp(-K * BOX_RHO * (d_face - near)))) <= 1e-4


# ---- 2. deep shadow maps against brute force ------------------------------------


@pytest.fixture(scope="module")
def dsm_points(blob):
    """Points inside the blob (density > 0.1), jittered within their voxel."""
    D = io.grid_to_dense(blob)
    pts = D.world_points()[D.array > 0.1].reshape(-1, 3)
    rng = np.random.default_rng(7)
    pts = pts[rng.choice(len(pts), 2500, replace=False)]
    pts = pts + rng.uniform(-0.5 * VS_BLOB, 0.5 * VS_BLOB, pts.shape)
    return np.ascontiguousarray(pts, dtype=np.float32)


@pytest.mark.parametrize("lt, kind", [
    (dict(name="sun", direction=(-0.3, -1.0, -0.2), resolution=(128, 128, 128)), "frustum"),
    (dict(name="spot", type="spot", position=(3.0, 4.0, 2.0), direction=(-3.0, -4.0, -2.0), cone=40.0,
          penumbra=2.0, resolution=(128, 128, 128)), "frustum"),
    (dict(name="bulb", type="point", position=(5.0, -2.0, 6.0), resolution=(128, 128, 128)), "frustum"),
    (dict(name="inner", type="point", position=(0.33, 0.22, -0.14), shadow="box", box_voxel_size=VS_BLOB), "box"),
    (dict(name="sunbox", direction=(0.2, -1.0, 0.3), shadow="box", box_voxel_size=VS_BLOB), "box"),
], ids=["distant-frustum", "spot-frustum", "point-frustum", "point-inside-box", "distant-box"])
def test_dsm_matches_brute_force(blob_volume, dsm_points, lt, kind):
    K = 1.0
    L = rn.Light(**lt)
    desc = rn.to_core(L, K=K)
    dsm = _core.build_dsm(blob_volume, desc, _core.DsmOptions())
    assert dsm.kind == kind
    pts = dsm_points
    if L.type == "spot":
        # The spot's frustum covers its cone only (outside it the light is 0).
        axis = np.asarray(L.direction) / np.linalg.norm(L.direction)
        v = pts - np.asarray(L.position)
        cosang = (v @ axis) / np.linalg.norm(v, axis=1)
        pts = pts[cosang > np.cos(np.radians(0.5 * L.cone - 1.0))]
    if L.type == "point" and kind == "box":
        # Where the trilinear stencil holds the light itself, τ has a cone's
        # apex inside one DSM voxel: interpolation error O(ρ · voxel) by
        # construction. Leave out the points that close to the light.
        far = np.linalg.norm(pts - np.asarray(L.position), axis=1) > 2 * np.sqrt(3) * VS_BLOB
        pts = np.ascontiguousarray(pts[far])
    assert len(pts) > 1000
    got = dsm.sample(pts).astype(np.float64)
    ref = _core.march_optical_depth(blob_volume, desc, pts, 0.01 * VS_BLOB).astype(np.float64)
    assert ref.max() > 1.0                             # real shadowing, not a vacuous test
    t_err = np.abs(np.exp(-K * got) - np.exp(-K * ref)) / np.exp(-K * ref)
    deep = ref > 0.25
    if L.type == "point" and kind == "box":
        # Near the light τ ≈ ρ r, a cone: trilinear interpolation's relative
        # error there falls as (voxel / r)², 1.5% at 3.5 voxels, 0.7% at 5.
        deep &= np.linalg.norm(pts - np.asarray(L.position), axis=1) > 5 * VS_BLOB
    tau_err = np.abs(got - ref)[deep] / ref[deep]
    print(f"{lt['name']}: exp(-Kτ) rel err max {t_err.max():.3g} mean {t_err.mean():.3g}; "
          f"τ rel err (τ > 0.25) max {tau_err.max():.3g} mean {tau_err.mean():.3g}")
    assert t_err.max() <= 0.01
    assert tau_err.max() <= 0.01
    assert t_err.mean() <= 0.002


def test_box_dsm_stops_where_the_light_is_gone(box):
    # A box map stops marching toward the light once exp(−dsm_k τ) < 1e-7
    # (τ_cap = 16.1 / dsm_k, checked every batch of 32 samples or more):
    # exact where the light is left, and where it is not the light it gives
    # stays below 1e-7. A point light in the homogeneous box: τ = ρ r.
    vol = _core.make_volume(box)
    cap = 0.9
    k = -np.log(1e-7) / cap
    P = np.full(3, 23.5 * BOX_VS)  # the box's centre (effective faces 3.5 and 43.5)
    L = rn.Light("inner", type="point", position=tuple(P), shadow="box", box_voxel_size=BOX_VS, dsm_k=k)
    desc = rn.to_core(L, K=1.0)
    o = _core.DsmOptions()
    o.dsm_step = 0.25  # a first batch of 32 samples spans 8 voxels: τ 1.0, past the cap
    dsm = _core.build_dsm(vol, desc, o)
    rng = np.random.default_rng(3)
    pts = rng.uniform(8 * BOX_VS, 39 * BOX_VS, (4000, 3))
    r = np.linalg.norm(pts - P, axis=1)
    pts = np.ascontiguousarray(pts[r > 3 * BOX_VS], dtype=np.float32)  # away from the cone's apex
    ref = BOX_RHO * np.linalg.norm(pts - P, axis=1)
    got = dsm.sample(pts).astype(np.float64)
    below, above = ref < 0.8 * cap, ref > 2.0 * cap
    assert below.sum() > 50 and above.sum() > 1000      # both sides are tested
    # Below the cap the map is the uncapped one (dsm_k 0: no cap) to the bit
    # (every voxel a lookup there blends is below the cap too).
    whole = rn.Light("inner", type="point", position=tuple(P), shadow="box", box_voxel_size=BOX_VS, dsm_k=0.0)
    uncapped = _core.build_dsm(vol, rn.to_core(whole, K=1.0), o).sample(pts).astype(np.float64)
    assert np.array_equal(got[below], uncapped[below])
    assert np.abs(uncapped - ref).max() <= 0.03 * ref.max()  # and both are the analytic depth there
    assert np.all(got[above] >= 0.9 * cap)               # light there: < exp(−0.9·16.1) = 5e-7
    assert np.median(got[above] / ref[above]) < 0.8      # the march did stop (not a vacuous cap)
    light_err = np.abs(np.exp(-k * got) - np.exp(-k * ref))
    assert light_err[above].max() <= 1e-6
    # The cap depends on dsm_k, so a box map's cache key does; a frustum
    # map's does not (it stores the whole depth) unless dsm_k may split its
    # samples: dsm_k · ρmax · dsm_step above 0.25 (substep.h; here 0.03,
    # 0.09 and 0.28).
    other = rn.to_core(rn.Light("inner", type="point", position=tuple(P), shadow="box", box_voxel_size=BOX_VS,
                                dsm_k=2 * k))
    assert _core.dsm_key(vol, desc, o) != _core.dsm_key(vol, other, o)
    sun = [rn.to_core(rn.Light("sun", direction=(0, -1, 0), resolution=(64, 64, 64), dsm_k=kk)) for kk in (1, 3, 9)]
    assert _core.dsm_key(vol, sun[0], o) == _core.dsm_key(vol, sun[1], o)
    assert _core.dsm_key(vol, sun[0], o) != _core.dsm_key(vol, sun[2], o)


@pytest.mark.parametrize("lt", [
    dict(name="sun", direction=(-0.3, -1.0, -0.2), resolution=(320, 320, 320)),
    dict(name="bulb", type="point", position=(5.0, -2.0, 6.0), resolution=(400, 400, 256)),
    dict(name="inner", type="point", position=(0.33, 0.22, -0.14), shadow="box", box_voxel_size=VS_BLOB / 4),
    dict(name="inner", type="point", position=(0.33, 0.22, -0.14), shadow="box", box_voxel_size=VS_BLOB),
    dict(name="inner", type="point", position=(0.33, 0.22, -0.14), shadow="box"),
    dict(name="inner", type="point", position=(0.33, 0.22, -0.14), shadow="box", box_voxel_size=8 * VS_BLOB),
], ids=["distant-frustum", "point-frustum", "box-fine", "box", "box-default", "box-coarse"])
def test_dsm_memory_estimate_follows_what_is_stored(blob_volume, lt):
    # The estimate (refusing a map before it is built) is per stored voxel:
    # 4 bytes of value, ~6 of bricks, the build's parts. Frustums this size
    # take the coarse-build path (their full size is over 64 MiB), which
    # must find the few voxels a frustum around a blob stores.
    desc = rn.to_core(rn.Light(**lt), K=1.0)
    est = _core.estimate_dsm_bytes(blob_volume, desc, _core.DsmOptions())
    stored = _core.build_dsm(blob_volume, desc, _core.DsmOptions()).grid.active_voxel_count
    assert 8.0 * stored <= est, (est, stored)  # never well under
    # ... nor far over, but for coarse box voxels, whose maps are small by
    # construction (the estimate is then the cloud's box in box voxels).
    assert est <= 40.0 * stored or est <= 2**20, (est, stored)
    if lt.get("shadow") != "box":
        assert est < 0.5 * np.prod(lt["resolution"]) * 16.0  # not the full map's bound


def test_shadow_maps_too_large_together_are_refused_before_any_is_built(blob, blob_volume, tmp_path):
    # Every map of a frame lives while it renders, and several build at
    # once: n maps that each fit but together do not are refused up front.
    avail = _core.available_memory_bytes()
    if not avail > 0:
        pytest.skip("MemAvailable unknown here")
    probe = rn.Light("probe", direction=(-0.3, -1.0, -0.2), resolution=(1024, 1024, 1024))
    e1024 = _core.estimate_dsm_bytes(blob_volume, rn.to_core(probe, K=1.0), _core.DsmOptions())
    target = 0.3 * 0.75 * avail  # each map: under half of what a frame may hold
    r = int(min(8192, 1024 * (target / e1024) ** (1 / 3)))
    sun = rn.Light("sun0", direction=(-0.3, -1.0, -0.2), resolution=(r, r, r))
    one = _core.estimate_dsm_bytes(blob_volume, rn.to_core(sun, K=1.0), _core.DsmOptions())
    assert one < 0.5 * 0.75 * avail
    n = int(np.ceil(1.5 * 0.75 * avail / one))  # half again over the limit: memory freed meanwhile cannot let it by
    assert 3 <= n <= 64
    lights = [rn.Light(f"sun{i}", direction=(-0.3, -1.0, -0.2), resolution=(r, r, r)) for i in range(n)]
    cache = tmp_path / "cache"
    cam = rn.Camera(position=(0, 0, 12), aim=(0, 0, 0), fov=30, width=16, height=9)
    with pytest.raises(cumulo.InputError, match=f"{n} shadow maps .*sun0.*{r}x{r}x{r}.*GiB.*shadow resolution"):
        rn.render(rn.Scene(volume=blob, camera=cam, lights=lights, settings=thesis(dsm_cache=cache)))
    assert not cache.exists()  # nothing was built


# ---- 3. gobos ------------------------------------------------------------------------


def test_gobo_black_removes_light_white_keeps_it(blob, tmp_path):
    cam = rn.Camera(**BLOB_CAMERA)
    base_lights = [light("key", direction=(-0.5, -1.0, -0.3)), light("fill", direction=(0.6, -0.4, -0.7))]
    base = do_render(blob, cam, base_lights)
    key = rn.light_pass(base, "key")
    assert key.max() > 0.05
    zero = write_gobo(tmp_path / "black.exr", np.zeros((16, 16), np.float32), rgb=1.0)
    ones = write_gobo(tmp_path / "white.exr", np.ones((16, 16), np.float32), rgb=0.0)
    for shadow in ("frustum", "box"):
        lights = [light("key", direction=(-0.5, -1.0, -0.3), shadow=shadow), base_lights[1]]
        ref = do_render(blob, cam, lights) if shadow != "frustum" else base
        # value 0 (alpha 0, even though the RGB is white): the light is gone.
        lights[0].gobo, lights[0].gobo_channel = zero, "alpha"
        lights[0].gobo_point, lights[0].gobo_size = (0.0, 5.0, 0.0), (20.0, 20.0)
        r = do_render(blob, cam, lights)
        assert np.all(rn.light_pass(r, "key") == 0.0), shadow
        np.testing.assert_array_equal(rn.light_pass(r, "fill"), rn.light_pass(ref, "fill"))
        np.testing.assert_array_equal(r.array[..., :3], rn.light_pass(ref, "fill"))
        np.testing.assert_array_equal(r.array[..., 3], ref.array[..., 3])
        # the same file read by luminance (white RGB): no attenuation.
        lights[0].gobo_channel = "luminance"
        r = do_render(blob, cam, lights)
        np.testing.assert_allclose(rn.light_pass(r, "key"), rn.light_pass(ref, "key"), rtol=1e-6, atol=1e-9)
        # alpha 1 everywhere: unchanged.
        lights[0].gobo, lights[0].gobo_channel = ones, "alpha"
        r = do_render(blob, cam, lights)
        np.testing.assert_array_equal(rn.light_pass(r, "key"), rn.light_pass(ref, "key"))


def _halves(base_pass, axis_vals_min, axis_vals_max, split, margin):
    """Pixels entirely on either side of ``split`` (with light in the base)."""
    lit = base_pass.max(axis=-1) > 1e-3
    low = lit & (axis_vals_max < split - margin)
    high = lit & (axis_vals_min > split + margin)
    return low, high


def _segment_range(cam, lo, hi, axis):
    """Min and max world coordinate ``axis`` along each pixel's ray inside [lo, hi]."""
    d = rays(cam)
    o = np.asarray(cam.position, dtype=float)
    t0, t1 = ray_box(o, d, lo, hi)
    t0 = np.maximum(t0, 0.0)
    a0 = o[axis] + t0 * d[..., axis]
    a1 = o[axis] + t1 * d[..., axis]
    return np.minimum(a0, a1), np.maximum(a0, a1)


def _assert_split(gobo_pass, base_pass, low, high):
    assert low.sum() > 50 and high.sum() > 50
    dark_low = np.all(gobo_pass[low] == 0.0) and np.array_equal(gobo_pass[high], base_pass[high])
    dark_high = np.all(gobo_pass[high] == 0.0) and np.array_equal(gobo_pass[low], base_pass[low])
    assert dark_low or dark_high, (
        f"half gobo: low side max {gobo_pass[low].max():.3g} (base {base_pass[low].max():.3g}), "
        f"high side max {gobo_pass[high].max():.3g} (base {base_pass[high].max():.3g})")


def test_half_gobo_on_frustum_light(blob, blob_volume, tmp_path):
    # A distant light straight down: its frustum's across axes are world z
    # (image u) and world x (image v), centred on the cloud's box. A gobo
    # whose left half is 0 blocks one z half-space; seen from +x, each pixel's
    # ray keeps (almost) one z, so the image splits into a dark and an
    # unchanged half.
    half = np.ones((32, 32), np.float32)
    half[:, :16] = 0.0
    g = write_gobo(tmp_path / "half.exr", half)
    cam = rn.Camera(position=(10.0, 0.0, 0.0), aim=(0.0, 0.0, 0.0), fov=35.0, width=96, height=64)
    lights = [light("key", direction=(0.0, -1.0, 0.0)), light("fill", direction=(0.3, -0.5, 0.8))]
    base = do_render(blob, cam, lights)
    lights[0].gobo = g
    r = do_render(blob, cam, lights)
    lo, hi = (np.asarray(b) for b in blob_volume.bounds)
    zmin, zmax = _segment_range(cam, lo, hi, axis=2)
    margin = 3 * (hi[2] - lo[2]) / 32                  # a few gobo pixels (the bilinear blend)
    low, high = _halves(rn.light_pass(base, "key"), zmin, zmax, 0.5 * (lo[2] + hi[2]), margin)
    _assert_split(rn.light_pass(r, "key"), rn.light_pass(base, "key"), low, high)
    np.testing.assert_array_equal(rn.light_pass(r, "fill"), rn.light_pass(base, "fill"))
    key_g, key_b = rn.light_pass(r, "key").sum(), rn.light_pass(base, "key").sum()
    assert 0.2 * key_b < key_g < 0.8 * key_b


def test_half_gobo_on_world_plane_of_box_light(blob, blob_volume, tmp_path):
    # A box-grid light takes its gobo on a world plane: here y = 3 above the
    # cloud, facing up, image up = −z, 6 x 6 world units; its u runs along
    # world x, so the split is at x = 0. Seen from +z, pixel columns are x.
    half = np.ones((32, 32), np.float32)
    half[:, :16] = 0.0
    g = write_gobo(tmp_path / "half.exr", half)
    cam = rn.Camera(**BLOB_CAMERA)
    lights = [light("key", direction=(0.0, -1.0, 0.0), shadow="box", gobo_point=(0.0, 3.0, 0.0),
                    gobo_normal=(0.0, 1.0, 0.0), gobo_up=(0.0, 0.0, -1.0), gobo_size=(6.0, 6.0)),
              light("fill", direction=(0.3, -0.5, -0.8))]
    base = do_render(blob, cam, lights)
    lights[0].gobo = g
    r = do_render(blob, cam, lights)
    lo, hi = (np.asarray(b) for b in blob_volume.bounds)
    xmin, xmax = _segment_range(cam, lo, hi, axis=0)
    low, high = _halves(rn.light_pass(base, "key"), xmin, xmax, 0.0, 3 * 6.0 / 32)
    _assert_split(rn.light_pass(r, "key"), rn.light_pass(base, "key"), low, high)
    np.testing.assert_array_equal(rn.light_pass(r, "fill"), rn.light_pass(base, "fill"))


# ---- 4. light passes sum to the beauty ------------------------------------------------


def test_light_passes_sum_to_beauty(blob):
    cam = rn.Camera(**BLOB_CAMERA)
    res = do_render(blob, cam, three_lights())
    ch = res.channels
    assert ch == ["R", "G", "B", "A", "key.R", "key.G", "key.B", "fill.R", "fill.G", "fill.B",
                  "rim.R", "rim.G", "rim.B", "Z"]
    passes = [rn.light_pass(res, n).astype(np.float64) for n in ("key", "fill", "rim")]
    for p in passes:                                   # each light really lights the cloud
        assert p.max() > 0.01
    fill_lum = passes[1] @ LUMA
    assert (fill_lum == 0).mean() > 0.2 and (fill_lum > 0).mean() > 0.1   # the spot's cone
    beauty = res.array[..., :3].astype(np.float64)
    err = np.abs(beauty - sum(passes))
    assert err.max() <= 1e-5 * max(1.0, beauty.max())
    assert res.array[..., 3].max() > 0.5


# ---- 5. threads ------------------------------------------------------------------------


def test_one_and_two_threads_identical(blob, tmp_path, reset_threads):
    cam = rn.Camera(**BLOB_CAMERA)
    lights = three_lights() + [light("bulb", type="point", position=(0.2, 0.1, 0.0), shadow="box")]
    results, files = [], []
    for n in (1, 2):
        reset_threads(n)
        assert cumulo.get_threads() == n
        res = do_render(blob, cam, lights, half=False)
        results.append(res)
        path = tmp_path / f"t{n}.exr"
        if n == 2:
            # The second file is written in a later second of the clock: the
            # bytes must not depend on when the file was written.
            time.sleep(1.05 - (time.time() % 1.0))
        rn.write_outputs(res, exr=str(path))
        files.append(path)
    np.testing.assert_array_equal(results[0].array, results[1].array)
    assert results[0].array.max() > 0.05
    a, b = (f.read_bytes() for f in files)
    assert a == b, "EXR files of the same image differ (bytes)"
    # the render reports the threads it ran on
    assert [r.stats.threads for r in results] == [1, 2]


INNER_SPOTS = [((0.3, 0.2, -0.1), 1.0), ((-0.4, 0.1, 0.2), 4.0), ((0.0, -0.3, 0.4), 2.0)]


def inner_lights(decay, box_voxel_size=0.3):
    return [light(f"in{i}", type="point", position=p, shadow="box", box_voxel_size=box_voxel_size, dsm_k=k,
                  decay=decay, intensity=0.5) for i, (p, k) in enumerate(INNER_SPOTS)]


@pytest.mark.parametrize("decay", ["none", "quadratic"])
def test_packed_box_lights_equal_each_alone(blob, decay):
    """Box lights whose DSMs share one map and brick layout (interior lights
    of one cloud at one voxel size) are looked up together, as a pack
    (march.h: packed_sums when they need only their shadow, packed_depths
    when decay goes through light_factor). Each light's pass must be what
    the light renders alone, and the passes must still sum to the beauty.
    (At every step: at anchors, a pack looks up the samples where any of
    its lights' light changes fast, a light alone where its own does;
    test_coarse_maps_looked_up_at_anchors_light_as_every_step.)"""
    cam = rn.Camera(**BLOB_CAMERA)
    inner = inner_lights(decay)
    both = do_render(blob, cam, inner, half=False, dsm_lookup_spacing=0.0)
    rgb = np.zeros(both.array.shape[:2] + (3,), dtype=np.float64)
    for L in inner:
        alone = do_render(blob, cam, [L], half=False, dsm_lookup_spacing=0.0)
        for c, comp in enumerate("RGB"):
            mine = both.array[..., both.channels.index(f"{L.name}.{comp}")]
            ref = alone.array[..., alone.channels.index(f"{L.name}.{comp}")]
            assert ref.max() > 1e-3
            np.testing.assert_allclose(mine, ref, rtol=1e-5, atol=1e-7)
            rgb[..., c] += mine
    for c, comp in enumerate("RGB"):
        np.testing.assert_allclose(both.array[..., both.channels.index(comp)], rgb[..., c], rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("decay", ["none", "quadratic"])
def test_coarse_maps_looked_up_at_anchors_light_as_every_step(blob, decay):
    """A shadow map coarser than two march steps is looked up at anchors
    dsm_lookup_spacing of its voxels apart and interpolated between
    (kernels/shadow.h, LookupAnchors). At the default, half a voxel (box
    voxels of 0.5: anchors 2.5 steps apart, every other sample), what that
    adds to each box light's pass is under a tenth of the coarse map's own
    error against a fine one (box voxels of 0.1), per-pixel L1 and mean
    (measured: 0.03-0.62 % against 1.3-37 %), with fewer lookups (samples
    between anchors whose light differs by more than 1/64 are looked up
    too: near these lights, most); a pack of box lights that go through
    light_factor (decay) is looked up at every sample, as before; a frustum
    map of voxels under 4 steps is read at every step (an identical pass)."""
    cam = rn.Camera(**BLOB_CAMERA)
    key = light("key", direction=(-0.5, -1.0, -0.3))
    fine = do_render(blob, cam, inner_lights(decay, box_voxel_size=0.1), half=False, dsm_lookup_spacing=0.0)
    every = do_render(blob, cam, inner_lights(decay, box_voxel_size=0.5) + [key], half=False,
                      dsm_lookup_spacing=0.0)
    anchored = do_render(blob, cam, inner_lights(decay, box_voxel_size=0.5) + [key], half=False)
    assert anchored.scene.settings.dsm_lookup_spacing == 0.5
    assert anchored.stats.density_lookups == every.stats.density_lookups
    # The key's lookups (a quarter of every.stats') unchanged, the box
    # lights' fewer (measured: 68 % of them) where they need only their
    # shadow, the same where they decay.
    if decay == "none":
        assert anchored.stats.dsm_lookups < 0.85 * every.stats.dsm_lookups
    else:
        assert anchored.stats.dsm_lookups == every.stats.dsm_lookups

    def light_pass(r, name):
        return sum(r.array[..., r.channels.index(f"{name}.{c}")].astype(np.float64) for c in "RGB")

    for i in range(len(INNER_SPOTS)):
        f, e, a = (light_pass(r, f"in{i}") for r in (fine, every, anchored))
        assert f.sum() > 1.0
        own_l1, own_mean = np.abs(e - f).sum() / f.sum(), abs(e.sum() / f.sum() - 1)
        assert np.abs(a - e).sum() / e.sum() < 0.1 * own_l1, f"in{i}"
        assert abs(a.sum() / e.sum() - 1) < 0.1 * own_mean, f"in{i}"
    for comp in "RGB":
        c = f"key.{comp}"
        np.testing.assert_array_equal(anchored.array[..., anchored.channels.index(c)],
                                      every.array[..., every.channels.index(c)])


def test_dsm_lookup_spacing_out_of_range_is_refused(blob):
    cam = rn.Camera(**dict(BLOB_CAMERA, width=8, height=6))
    with pytest.raises(_core.InputError, match="dsm_lookup_spacing"):
        do_render(blob, cam, [light("key", direction=(0.0, -1.0, 0.0))], dsm_lookup_spacing=-1.0)


# ---- 6. placement of the density grid ---------------------------------------------------

ROT_Y90 = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])


@pytest.mark.parametrize("scale, rot, origin, offset", [
    (2.5, np.eye(3), (5, -11, 17), (3.0, -1.5, 7.25)),
    (0.4, ROT_Y90, (-40, 3, 9), (-2.0, 0.75, 1.5)),
], ids=["scaled-translated", "rotated-scaled-translated"])
def test_image_invariant_to_grid_placement(blob, scale, rot, origin, offset):
    """The blob placed by world' = s R world + c (voxel 0.1 s, origin ≠ 0, a
    translation in the transform), with camera and lights moved the same way
    and K / s: the same image."""
    arr = blob_array()
    o1 = np.array([-24, -24, -24], dtype=float)
    o2 = np.asarray(origin, dtype=float)
    # world1 = vs (o1 + a); world2 = vs s R (o2 + a) + T2 = s R world1 + c
    T2 = np.asarray(offset) - VS_BLOB * scale * rot @ (o2 - o1)
    M = np.eye(4)
    M[:3, :3] = VS_BLOB * scale * rot
    M[:3, 3] = T2
    moved = io.dense_to_grid(arr, index_to_world=M, origin=origin)
    assert _core.make_volume(moved).voxel_size == pytest.approx(VS_BLOB * scale)

    def P(p):
        return tuple(scale * rot @ np.asarray(p, dtype=float) + np.asarray(offset))

    def V(v):
        return tuple(rot @ np.asarray(v, dtype=float))

    cam1 = rn.Camera(**BLOB_CAMERA)
    cam2 = rn.Camera(position=P(cam1.position), aim=P(cam1.aim), up=V(cam1.up), fov=cam1.fov,
                     width=cam1.width, height=cam1.height, near=cam1.near * scale)
    l1 = [light("key", direction=(-0.5, -1.0, -0.3)),
          light("fill", type="spot", position=(4.0, 1.0, 4.0), direction=(-4.0, -1.0, -4.0), cone=20.0,
                penumbra=3.0),
          light("inner", type="point", position=(0.3, 0.2, -0.1), shadow="box")]
    l2 = [light("key", direction=V(l1[0].direction)),
          light("fill", type="spot", position=P(l1[1].position), direction=V(l1[1].direction), cone=20.0,
                penumbra=3.0),
          light("inner", type="point", position=P(l1[2].position), shadow="box")]
    K = 2.0
    r1 = do_render(blob, cam1, l1, K=K)
    r2 = do_render(moved, cam2, l2, K=K / scale)
    assert r1.channels == r2.channels
    a1, a2 = r1.array.astype(np.float64), r2.array.astype(np.float64)
    for i, c in enumerate(r1.channels):
        if c == "Z":
            m = a1[..., i] > 0
            np.testing.assert_allclose(a2[..., i][m], scale * a1[..., i][m], rtol=2e-3)
            continue
        m1, m2 = a1[..., i].mean(), a2[..., i].mean()
        assert m1 > 1e-3, c
        assert abs(m2 - m1) <= 1e-3 * m1, f"{c}: mean {m1:.6g} vs {m2:.6g}"
        assert np.abs(a2[..., i] - a1[..., i]).max() <= 0.05 * a1[..., i].max(), c


@pytest.mark.parametrize("background", [0.05, -0.1])
def test_nonzero_background_rejected(blob, background):
    arr = blob_array()
    g = io.dense_to_grid(arr, voxel_size=VS_BLOB, background=background, origin=(3, 4, 5))
    with pytest.raises(cumulo.InputError, match="background"):
        _core.make_volume(g)
    with pytest.raises(cumulo.InputError, match="background"):
        do_render(g, rn.Camera(**BLOB_CAMERA), [light("key", shadow="none")])


# ---- 8. jitter ----------------------------------------------------------------------------


def test_jitter_is_deterministic(blob):
    cam = rn.Camera(**BLOB_CAMERA)
    lights = [light("key", direction=(-0.5, -1.0, -0.3))]
    a = do_render(blob, cam, lights, seed=11, jitter=True)
    b = do_render(blob, cam, lights, seed=11, jitter=True)
    c = do_render(blob, cam, lights, seed=12, jitter=True)
    np.testing.assert_array_equal(a.array, b.array)
    assert not np.array_equal(a.array, c.array)
    assert (a.array[..., 3] != c.array[..., 3]).mean() > 0.3     # per-pixel offsets really changed
    for i, ch in enumerate(a.channels):
        ma, mc = float(a.array[..., i].mean()), float(c.array[..., i].mean())
        assert abs(ma - mc) <= 0.01 * abs(ma), (ch, ma, mc)


# ---- 9. RGB pack --------------------------------------------------------------------------


def test_rgb_pack_written_with_exr(blob, tmp_path):
    cam = rn.Camera(**BLOB_CAMERA)
    lights = [light("key", direction=(-0.5, -1.0, -0.3), color=(1.0, 0.9, 0.8)),
              light("fill", direction=(0.7, -0.3, -0.6), color=(0.3, 0.4, 1.0), intensity=0.5),
              light("rim", direction=(0.1, -0.2, 1.0), color=(1.0, 0.5, 0.2), intensity=2.0)]
    scene = rn.Scene(volume=blob, camera=cam, lights=lights,
                     settings=thesis(rgb_pack=("rim", "key", "fill"), half=False))
    res = rn.render(scene)
    exr = tmp_path / "cloud.exr"
    written = rn.write_outputs(res, exr=str(exr))
    packed = tmp_path / "cloud_rgb.exr"
    assert written == [str(exr), str(packed)]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cloud.exr", "cloud_rgb.exr"]
    img = _imageio.read_image(str(packed))
    assert (img.width, img.height) == (cam.width, cam.height)
    assert list(img.channels) == ["R", "G", "B", "A"]
    a = img.array
    for c, name in zip("RGB", ("rim", "key", "fill")):
        want = rn.light_pass(res, name).astype(np.float64) @ LUMA
        assert want.max() > 0.01
        np.testing.assert_allclose(a[..., "RGB".index(c)], want, rtol=1e-5, atol=1e-7)
    np.testing.assert_array_equal(a[..., 3], res.array[..., 3])
    # the three planes are different lights, not one copied three times
    assert not np.allclose(a[..., 0], a[..., 1]) and not np.allclose(a[..., 1], a[..., 2])
    # without rgb_pack: no extra file
    scene.settings.rgb_pack = None
    other = tmp_path / "plain.exr"
    assert rn.write_outputs(rn.render(scene), exr=str(other)) == [str(other)]
    assert not (tmp_path / "plain_rgb.exr").exists()


def test_rgb_pack_unknown_light_rejected(blob):
    scene = rn.Scene(volume=blob, camera=rn.Camera(**BLOB_CAMERA), lights=[light("key", shadow="none")],
                     settings=thesis(rgb_pack=("key", "nope", "key")))
    with pytest.raises(cumulo.InputError, match="nope"):
        rn.render(scene)


def test_outputs_are_checked_by_the_api_before_any_work(blob, tmp_path):
    """A Python user learns of an unwritable output before the render, not
    after it; write_outputs checks every output before it writes the first."""
    cam = rn.Camera(position=(0, 0, 8), aim=(0, 0, 0), width=24, height=16)
    said = []
    scene = rn.Scene(volume=blob, camera=cam, lights=[light("key")], exr=str(tmp_path / "nope" / "a.exr"))
    with pytest.raises(cumulo.IoError, match="nope.*does not exist"):
        rn.render(scene, log=said.append)
    assert said == []                                         # no map built, nothing marched
    scene.exr, scene.png = str(tmp_path / "a.exr"), str(tmp_path / "a.jpg")
    with pytest.raises(cumulo.InputError, match=r"must end in \.png"):
        rn.render(scene)
    scene.png = None
    result = rn.render(scene)
    with pytest.raises(cumulo.IoError, match="does not exist"):
        rn.write_outputs(result, exr=str(tmp_path / "b.exr"), png=str(tmp_path / "nope" / "b.png"))
    assert not (tmp_path / "b.exr").exists()                  # nothing half-written
    assert rn.write_outputs(result, exr=str(tmp_path / "b.exr")) == [str(tmp_path / "b.exr")]


# ---- one vocabulary: the settings classes and their C++ structs -----------------


@pytest.mark.parametrize("obj", [
    rn.Camera(position=(1, 2, 3), focal=35.0, aperture_mm=24.0, vertical_aperture_mm=13.5, fit="vertical",
              width=320, height=200, near=0.5, far=90),
    rn.Light("rim", type="spot", direction=(0, -1, 0.2), position=(1, 9, 2), color=(1, 0.5, 0.25), intensity=2,
             cone=50, penumbra=7, decay="quadratic", dsm_k=3, shadow="box", resolution=(32, 48, 64),
             box_voxel_size=0.2, gobo="fish.####.png", gobo_channel="luminance", gobo_point=(1, 2, 3),
             gobo_normal=(0, 0, 1), gobo_up=(0, 1, 0), gobo_size=(4, 5)),
    rn.RenderSettings(step=0.5, step_world=0.01, K=8, density_scale=2, cutoff=1e-4, color=(0.9, 0.8, 0.7),
                      phase_g=0.3, seed=7, jitter=False, deep_per_light=True, deep_max_alpha=0.4, deep_max_steps=9),
], ids=["Camera", "Light", "RenderSettings"])
def test_settings_fields_are_the_core_structs_fields(obj):
    """Every field of the Python class is the C++ struct's, under the same
    name, and survives the copy (no converter renames or drops one)."""
    import dataclasses
    core = rn.to_core(obj)
    skip = rn._NOT_IN_CORE.get(type(obj), {})
    for f in dataclasses.fields(obj):
        if f.name in skip:
            assert not hasattr(core, f.name), f"{f.name} is in the core struct: remove it from _NOT_IN_CORE"
            continue
        want, got = getattr(obj, f.name), getattr(core, f.name)
        if isinstance(want, tuple):
            assert tuple(got) == pytest.approx(want), f.name
        elif isinstance(want, float):
            assert got == pytest.approx(want), f.name
        else:
            assert got == want, f.name


def test_to_core_light_takes_the_renders_K_only_when_dsm_k_is_none():
    assert rn.to_core(rn.Light("a"), K=8.0).dsm_k == 8.0
    assert rn.to_core(rn.Light("a", dsm_k=2.0), K=8.0).dsm_k == 2.0
    with pytest.raises(cumulo.InputError, match="light 'a': dsm_k"):
        rn.to_core(rn.Light("a"))
    with pytest.raises(cumulo.InputError, match="gobo_channel 'green'"):
        rn.to_core(rn.Light("a", gobo_channel="green"), K=1.0)
    assert rn.to_core(rn.Camera()).focal is None  # None: the fov is used


# ---- phase functions ---------------------------------------------------------------


def _blob_render(blob, lights, **settings):
    scene = rn.Scene(volume=blob, camera=rn.Camera(**BLOB_CAMERA), lights=lights,
                     settings=thesis(K=4.0, **settings))
    return rn.render(scene).array.astype(np.float64)


@pytest.mark.parametrize("phase", [dict(phase="hg", phase_g=0.8),
                                   dict(phase="dual", phase_g=0.8, phase_g2=-0.4, phase_w=0.3),
                                   dict(phase="mie", droplet_um=20.0)], ids=["hg", "dual", "mie"])
def test_a_distant_lights_phase_scales_each_pixel_by_its_angle(blob, phase):
    """For a distant light the scattering angle is one per ray, so the phase
    is a per-pixel factor: the image over the isotropic one equals the
    phase's value (kernels/phase.h's table, here averaged over the sun's
    disc) at the angle between the light and each pixel's ray."""
    sun = light("sun", direction=(0.3, -0.4, 1.0))   # toward the camera: forward lobes show
    iso = _blob_render(blob, [sun], phase="isotropic")
    got = _blob_render(blob, [sun], **phase)
    table = np.asarray(_core.phase_table(rn.to_core(rn.RenderSettings(**phase)), rn.to_core(sun, K=1.0)))
    d = rays(rn.Camera(**BLOB_CAMERA))
    wi = np.array(sun.direction) / np.linalg.norm(sun.direction)
    wo = -d
    s = (0.5 * (1.0 - np.clip(wo @ wi, -1, 1))) ** 0.25
    want = np.interp(s, np.linspace(0, 1, len(table)), table)
    lit = iso[..., 0] > 1e-3 * iso[..., 0].max()
    ratio = got[..., 0][lit] / iso[..., 0][lit]
    np.testing.assert_allclose(ratio, want[lit], rtol=2e-3)
    assert ratio.max() > 1.5, "a forward-lit view should be brighter than isotropic"
    # The same alpha: the phase moves light, not density.
    np.testing.assert_array_equal(got[..., 3], iso[..., 3])


def test_a_light_can_override_the_phase(blob):
    """An interior light of the thesis workflow may stay isotropic in a
    cloud-phase scene: its pass equals the isotropic scene's."""
    inner = light("inner", type="point", position=(0.2, 0.1, 0.0), shadow="box", box_voxel_size=0.2, dsm_k=4.0)
    sun = light("sun", direction=(0.3, -0.4, 1.0))
    iso = _blob_render(blob, [sun, inner], phase="isotropic")
    mixed = _blob_render(blob, [sun, dataclasses.replace(inner, phase="isotropic")], phase="hg", phase_g=0.8)
    hg = _blob_render(blob, [sun, inner], phase="hg", phase_g=0.8)
    np.testing.assert_allclose(mixed[..., 7:10], iso[..., 7:10], rtol=1e-6, atol=1e-9)  # inner.R/G/B
    assert not np.allclose(hg[..., 7:10], iso[..., 7:10], rtol=1e-2)                     # it was not already equal
    np.testing.assert_allclose(mixed[..., 4:7], hg[..., 4:7], rtol=1e-6, atol=1e-9)      # the sun keeps hg


@pytest.mark.parametrize("settings, lt, want", [
    (dict(phase="dual", phase_w=1.5), {}, "render setting phase_w must be in [0, 1]"),
    (dict(phase="dual", phase_g2=-1.0), {}, "render setting phase_g2 must be in (-1, 1)"),
    (dict(phase="mie", droplet_um=2.0), {}, "render setting droplet_um must be in [5, 50]"),
    (dict(phase="hg", phase_g=1.0), {}, "render setting phase_g must be in (-1, 1)"),
    (dict(), dict(phase_g=-1.5), "light 'sun': phase_g must be in (-1, 1)"),
    (dict(), dict(angle=95.0), "light 'sun': angle must be in [0, 90]"),
    (dict(phase="rayleigh"), {}, "phase 'rayleigh' (use isotropic, hg, dual or mie)"),
])
def test_bad_phase_settings_fail_before_any_work(blob, settings, lt, want, tmp_path):
    scene = rn.Scene(volume=blob, camera=rn.Camera(**BLOB_CAMERA), lights=[light("sun", **lt)],
                     settings=thesis(dsm_cache=str(tmp_path / "cache"), **settings),
                     exr=str(tmp_path / "x.exr"))
    with pytest.raises(cumulo.InputError) as e:
        rn.render(scene)
    assert want in str(e.value)
    assert not (tmp_path / "cache").exists() and not (tmp_path / "x.exr").exists()  # no map built, nothing written


# ---- multiple scattering: octaves -----------------------------------------------------


OCTAVES = dict(multiple_scattering="octaves", octaves=4, octave_extinction=0.5, octave_scattering=0.8,
               octave_camera=True)


def test_octaves_leave_a_thin_wisp_single_scattered(blob):
    """Normalised by Σ b^i, octaves add nothing where the medium is thin
    (every octave sees T ≈ 1 toward the camera and the light)."""
    scene = dict(volume=blob, camera=rn.Camera(**BLOB_CAMERA), lights=[light("sun", direction=(-0.5, -1.0, -0.3))])
    thin = dict(K=0.02, cutoff=0.0)
    single = rn.render(rn.Scene(**scene, settings=thesis(**thin))).array.astype(np.float64)
    octaves = rn.render(rn.Scene(**scene, settings=thesis(**thin, **OCTAVES))).array.astype(np.float64)
    lit = single[..., 3] > 1e-4
    np.testing.assert_allclose(octaves[..., 0][lit], single[..., 0][lit], rtol=0.02)
    # ... and brighten a dense cloud, where light is scattered more than once.
    dense = dict(K=8.0)
    s1 = rn.render(rn.Scene(**scene, settings=thesis(**dense))).array
    s2 = rn.render(rn.Scene(**scene, settings=thesis(**dense, **OCTAVES))).array
    assert s2[..., 0].mean() > 1.5 * s1[..., 0].mean()
    # The same alpha (light moves, not density), but for the octaves' march
    # going on past the cutoff (1e-3) where the camera's T ends.
    np.testing.assert_allclose(s2[..., 3], s1[..., 3], atol=1.01e-3)
    # The passes still sum to the beauty.
    np.testing.assert_allclose(s2[..., 4:7], s2[..., 0:3], rtol=1e-6)


# (K, step): 24 at a tenth of a voxel marches its steps whole; 30 at one
# voxel splits them (optical depth up to 3 a step, substep.h). Both reach
# deep enough for octaves 0 and 1 to go out of the camera's sight.
@pytest.mark.parametrize("K, step", [(24.0, 0.1), (30.0, 1.0)])
def test_octave_strides_agree_with_a_fine_march_for_fewer_lookups(blob, K, step, reset_threads):
    """Past the depth where the camera no longer sees an octave, a sample
    stands for ⌊1/a^j⌋ steps (MarchParams::octave_strides): the image stays
    that of a march with every step at a quarter of the step, for fewer
    lookups, and does not depend on the thread count."""
    scene = dict(volume=blob, camera=rn.Camera(**BLOB_CAMERA), lights=[light("sun", direction=(-0.5, -1.0, -0.3))])
    # (Every step's DSM lookup, so that the lookups counted are the strides'.)
    octv = dict(multiple_scattering="octaves", octave_camera=True, octaves=3, octave_extinction=0.4,
                octave_scattering=0.7, K=K, dsm_lookup_spacing=0.0)

    def run(**kw):
        return rn.render(rn.Scene(**scene, settings=thesis(**octv, **kw)))

    fine = run(octave_strides=False, step=step / 4).array[..., :3].astype(np.float64)
    every = run(octave_strides=False, step=step)
    strided = run(step=step)
    m = fine.sum(-1) > 1e-4
    for img in (every.array, strided.array):
        img = img[..., :3].astype(np.float64)
        assert abs(img[m].sum() / fine[m].sum() - 1) < 0.005
        assert np.abs(img - fine)[m].sum() / fine[m].sum() < 0.01
    lookups = [r.stats.density_lookups + r.stats.dsm_lookups for r in (every, strided)]
    assert lookups[1] < 0.93 * lookups[0], lookups  # measured 0.90 and 0.79 (most rays here are shallow)
    reset_threads(1)
    one = run(step=step).array
    reset_threads(2)
    np.testing.assert_array_equal(one, run(step=step).array)


def test_xml_turns_octave_strides_off_and_refuses_a_bad_value(tmp_path):
    xml = tmp_path / "o.xml"
    body = '<render>\n  <volume file="cloud.vdb"/>\n  <settings multiple_scattering="octaves" {}/>\n' \
           '  <light name="sun"/>\n</render>\n'
    xml.write_text(body.format('octave_strides="false" octave_camera="false"'))
    assert rn.load_scene(xml).settings.octave_strides is False
    assert rn.load_scene(xml).settings.octave_camera is False
    assert rn.RenderSettings().octave_strides is True
    xml.write_text(body.format('octave_strides="sometimes"'))
    with pytest.raises(cumulo.ParseError, match="octave_strides: .sometimes. is not a boolean"):
        rn.load_scene(xml)


def test_a_light_can_stay_single_scattered_in_an_octave_render(blob):
    sun = light("sun", direction=(-0.5, -1.0, -0.3))
    inner = light("inner", type="point", position=(0.2, 0.1, 0.0), shadow="box", box_voxel_size=0.2, dsm_k=4.0)
    scene = dict(volume=blob, camera=rn.Camera(**BLOB_CAMERA))
    single = rn.render(rn.Scene(**scene, lights=[sun, inner], settings=thesis(K=4.0))).array
    mixed = rn.render(rn.Scene(**scene, lights=[sun, dataclasses.replace(inner, multiple_scattering="none")],
                               settings=thesis(K=4.0, **OCTAVES))).array
    # The interior light's pass is its single scattering (the octave render
    # marches on past the cutoff for the octaves: within 0.2 % of the peak).
    np.testing.assert_allclose(mixed[..., 7:10], single[..., 7:10], atol=2e-3 * single[..., 7:10].max())
    assert mixed[..., 4].mean() > 1.2 * single[..., 4].mean()  # the sun's pass is multiply scattered


@pytest.mark.parametrize("sun, dsm_step", [
    (light("sun", direction=(-0.5, -1.0, -0.3), dsm_k=8.0), 1.0),
    # An interior light's box map stops marching where its own light is
    # below 1e-7 (past 64 samples): for octaves, where the last octave's is
    # (DsmOptions.read_k). Stopping at dsm_k's own depth made this 1.40x
    # the sum.
    (light("inner", type="point", position=(0.2, 0.1, 0.0), shadow="box", box_voxel_size=0.2, dsm_k=40.0), 0.25),
    # A spot's cone and decay: the octaves' light sample by sample.
    (light("spot", type="spot", position=(4.0, 1.0, 4.0), direction=(-4.0, -1.0, -4.0), cone=20.0,
           decay="quadratic", dsm_k=8.0), 1.0),
], ids=["distant", "box", "spot"])
def test_octaves_of_the_light_only_are_single_scattering_of_lighter_shadows(blob, sun, dsm_step):
    """With octave_camera=False (Hillaire 2016) octave i is single scattering
    whose light is shadowed by a^i K_dsm, weighted b^i / Σ b^k: the image is
    that sum of single-scatter renders, from one march with single
    scattering's samples, lookups and alpha."""
    N, a, b = 3, 0.4, 0.7
    scene = dict(volume=blob, camera=rn.Camera(**BLOB_CAMERA))
    oct_ = rn.render(rn.Scene(**scene, lights=[sun], settings=thesis(
        K=8.0, dsm_step=dsm_step, multiple_scattering="octaves", octaves=N, octave_extinction=a,
        octave_scattering=b, octave_camera=False)))
    single = rn.render(rn.Scene(**scene, lights=[sun], settings=thesis(K=8.0, dsm_step=dsm_step)))
    want = np.zeros_like(single.array[..., :3], dtype=np.float64)
    norm = sum(b ** i for i in range(N))
    for i in range(N):
        r = rn.render(rn.Scene(**scene, lights=[dataclasses.replace(sun, dsm_k=sun.dsm_k * a ** i)],
                               settings=thesis(K=8.0, dsm_step=dsm_step)))
        want += b ** i / norm * r.array[..., :3]
    got = oct_.array[..., :3].astype(np.float64)
    # (A map splits optically thick samples by its light's dsm_k, so the
    # single renders' maps of a box or spot differ by ~1e-4.)
    np.testing.assert_allclose(got, want, rtol=2e-5 if sun.type == "distant" else 1e-3, atol=1e-6 * want.max())
    assert got.mean() > 1.2 * single.array[..., 0].mean()  # lighter shadows: brighter (1.26)
    np.testing.assert_array_equal(oct_.array[..., 3], single.array[..., 3])
    assert oct_.stats.density_lookups == single.stats.density_lookups
    assert oct_.stats.dsm_lookups == single.stats.dsm_lookups
    np.testing.assert_allclose(oct_.array[..., 4:7], oct_.array[..., 0:3], rtol=1e-6)  # passes sum to the beauty


@pytest.mark.parametrize("camera, fitted", [(False, (5, 0.45, 1.0, 0.65)), (True, (3, 0.4, 0.7, 0.5))])
def test_unset_octave_settings_are_the_values_fitted_for_the_model(blob, camera, fitted):
    """octaves, octave_extinction, octave_scattering and octave_eccentricity
    left None are the values bench/octave_fit.py and octave_phase_fit.py
    fitted for the model octave_camera picks."""
    scene = dict(volume=blob, camera=rn.Camera(**BLOB_CAMERA), lights=[light("sun", direction=(-0.5, -1.0, -0.3))])
    s = rn.RenderSettings()
    assert (s.octaves, s.octave_extinction, s.octave_scattering, s.octave_eccentricity, s.octave_camera) == \
        (None, None, None, None, False)
    base = dict(K=8.0, multiple_scattering="octaves", octave_camera=camera, phase="hg", phase_g=0.8)
    unset = rn.render(rn.Scene(**scene, settings=rn.RenderSettings(**base))).array
    N, a, b, c = fitted
    given = rn.render(rn.Scene(**scene, settings=rn.RenderSettings(
        **base, octaves=N, octave_extinction=a, octave_scattering=b, octave_eccentricity=c))).array
    np.testing.assert_array_equal(unset, given)
    for k, v in (("octaves", 2), ("octave_eccentricity", 0.3)):
        other = rn.render(rn.Scene(**scene, settings=rn.RenderSettings(**base, **{k: v}))).array
        assert not np.array_equal(unset, other), k


def test_octaves_of_the_light_only_leave_a_thin_wisp_single_scattered(blob):
    scene = dict(volume=blob, camera=rn.Camera(**BLOB_CAMERA), lights=[light("sun", direction=(-0.5, -1.0, -0.3))])
    thin = dict(K=0.02, cutoff=0.0)
    single = rn.render(rn.Scene(**scene, settings=thesis(**thin))).array.astype(np.float64)
    octaves = rn.render(rn.Scene(**scene, settings=thesis(**thin, **{**OCTAVES, "octave_camera": False}))).array
    lit = single[..., 3] > 1e-4
    np.testing.assert_allclose(octaves[..., 0][lit], single[..., 0][lit], rtol=0.015)  # measured 0.97 %


@pytest.mark.parametrize("settings, want", [
    (dict(multiple_scattering="twice"), "multiple_scattering 'twice' (use none, octaves or full)"),
    (dict(multiple_scattering="octaves", octaves=9), "render setting octaves must be 1..8"),
    (dict(multiple_scattering="octaves", octave_extinction=0.0), "octave_extinction must be in (0, 1]"),
    (dict(multiple_scattering="octaves", octave_scattering=1.5), "octave_scattering must be in (0, 1]"),
    (dict(multiple_scattering="octaves", octave_eccentricity=-0.1), "octave_eccentricity must be in [0, 1]"),
    (dict(multiple_scattering="octaves", octaves=0), "render setting octaves must be 1..8"),
    (dict(multiple_scattering="octaves", octave_extinction=float("nan")), "octave_extinction must be in (0, 1]"),
    (dict(multiple_scattering="octaves", octave_scattering=float("nan")), "octave_scattering must be in (0, 1]"),
    (dict(multiple_scattering="octaves", octave_eccentricity=float("nan")), "octave_eccentricity must be in [0, 1]"),
])
def test_bad_octave_settings_fail_before_any_work(blob, settings, want, tmp_path):
    scene = rn.Scene(volume=blob, camera=rn.Camera(**BLOB_CAMERA), lights=[light("sun")],
                     settings=thesis(dsm_cache=str(tmp_path / "cache"), **settings),
                     exr=str(tmp_path / "x.exr"))
    with pytest.raises(cumulo.InputError) as e:
        rn.render(scene)
    assert want in str(e.value)
    assert not (tmp_path / "cache").exists() and not (tmp_path / "x.exr").exists()


def test_deep_output_with_octaves_is_refused_before_any_work(blob, tmp_path):
    """Octaves that scale the camera's extinction are refused (their light
    comes from behind the alpha); octaves of the light only are not
    (test_deep.py flattens them)."""
    scene = rn.Scene(volume=blob, camera=rn.Camera(**BLOB_CAMERA), lights=[light("sun")],
                     settings=thesis(dsm_cache=str(tmp_path / "cache"), **OCTAVES),
                     deep=str(tmp_path / "d.exr"))
    with pytest.raises(cumulo.InputError, match="deep output with multiple_scattering=.octaves. and octave_camera"):
        rn.render(scene)
    assert not (tmp_path / "cache").exists()


@pytest.mark.parametrize("name, want", [
    ("rim light", "use letters, digits and '_'"), ("key.top", "use letters, digits and '_'"),
    ("2nd", "not starting with a digit"), ("depth", "EXR readers use themselves"),
    ("RGBA", "EXR readers use themselves"), ("Z", "EXR readers use themselves"),
])
def test_light_names_must_make_clean_exr_layers(blob, name, want, tmp_path):
    """A light's name is its EXR layer (<name>.R): Nuke splits at '.' and
    spaces, and has layers of its own (issue 18)."""
    scene = rn.Scene(volume=blob, camera=rn.Camera(**BLOB_CAMERA), lights=[light(name)],
                     exr=str(tmp_path / "x.exr"))
    with pytest.raises(cumulo.InputError) as e:
        rn.render(scene)
    assert f"light name '{name}'" in str(e.value) and want in str(e.value)
    assert not (tmp_path / "x.exr").exists()
    rn.render(dataclasses.replace(scene, lights=[light("key_Top2")], exr=None))  # letters, digits, '_' are fine
