"""Independent-renderer check: cumulo against Mitsuba 3 in single scattering.

    .venv/bin/python bench/mitsuba_compare.py [--res 160 100] [--n 64] [--spp 4096]
                                              [--K 4] [--step 1.0 0.25] [--g 0]

Renders one smooth analytic density (three overlapping Gaussian blobs under a
smooth spherical taper, zero on a border of several voxels) with cumulo and
with Mitsuba 3 (``volpath``, ``max_depth=2``: single scattering with emitter
sampling only; heterogeneous medium, albedo 1, isotropic phase; a directional
emitter of irradiance 1; black background) from the same camera, and prints a
Markdown summary for BENCHMARKS.md.

Why the two should agree: cumulo's pixel is
``L = ∫ T(s) K ρ(s) · I C · exp(−K_dsm DSM(x)) ds`` with the isotropic phase
normalised to 1, i.e. 4π times the physical 1/(4π); Mitsuba's single
scattering is the same integral with σ_s = K ρ and phase 1/(4π). So
``cumulo = 4π · mitsuba`` pixel by pixel, up to Monte Carlo noise (Mitsuba),
the ray-march step and the deep shadow map (cumulo) and pixel footprint
(cumulo samples the pixel centre, Mitsuba averages over the pixel; ``--ss``
supersamples cumulo to match).

Conventions matched here:

* grid: cumulo voxel (i, j, k) has its centre at world (i, j, k)·vs and is
  interpolated trilinearly between centres; Mitsuba's ``gridvolume`` is
  cell-centred over the unit cube with data indexed [z, y, x], so its box is
  [−vs/2, (n − 1/2)·vs]³ and the data the transposed array;
* camera: the same pose (Mitsuba's ``look_at``) and horizontal field of view
  (``fov_axis='x'``); the first row of both images is the top. The script
  checks that both cameras shoot the same rays through pixel centres;
* light: cumulo's ``direction`` and Mitsuba's directional ``direction`` are
  both the direction the light travels.

Mitsuba's llvm variants need LLVM 19 here (the default LLVM found on Debian
12 crashes); the script points ``DRJIT_LIBLLVM_PATH`` at
``/usr/lib/x86_64-linux-gnu/libLLVM-19.so`` unless it is set, and falls back
to ``scalar_rgb`` without it. Images go to ``bench/results/``.
"""
from __future__ import annotations

import argparse
import glob
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

FOUR_PI = 4.0 * math.pi
RESULTS = Path(__file__).resolve().parent / "results"

#: World extent of the grid (both renderers): the grid spans ~[0, 2]^3
#: whatever its resolution, so K and the optical depths do not depend on n.
EXTENT = 2.0
#: Distant light: the direction the light travels (from upper left, front).
LIGHT_DIR = (0.7, -0.6, -0.4)
#: Camera position and aim relative to the grid's centre.
CAM_OFFSET = (0.6, 0.9, 4.2)
HFOV = 40.0


# --------------------------------------------------------------------------
# Mitsuba set-up
# --------------------------------------------------------------------------

def find_libllvm19() -> Optional[str]:
    """Debian's LLVM 19 shared library, or None."""
    for pat in ("/usr/lib/x86_64-linux-gnu/libLLVM-19.so", "/usr/lib/x86_64-linux-gnu/libLLVM.so.19*",
                "/usr/lib/*/libLLVM-19.so", "/usr/lib/llvm-19/lib/libLLVM*.so*"):
        hits = sorted(glob.glob(pat))
        if hits:
            return hits[0]
    return None


def prepare_env() -> Optional[str]:
    """Sets DRJIT_LIBLLVM_PATH (before mitsuba is imported) unless it is set;
    returns the library used, or None when there is no LLVM 19."""
    if os.environ.get("DRJIT_LIBLLVM_PATH"):
        return os.environ["DRJIT_LIBLLVM_PATH"]
    lib = find_libllvm19()
    if lib:
        os.environ["DRJIT_LIBLLVM_PATH"] = lib
    return lib


def setup_mitsuba(variant: Optional[str] = None):
    """Imports mitsuba and sets a variant: ``llvm_ad_rgb`` when LLVM 19 is
    there, else ``scalar_rgb``. Returns (mitsuba module, variant)."""
    lib = prepare_env()
    import mitsuba as mi
    if variant is None:
        variant = "llvm_ad_rgb" if lib else "scalar_rgb"
    try:
        mi.set_variant(variant)
    except Exception as e:  # no llvm in this build / no usable LLVM
        if variant == "scalar_rgb":
            raise
        print(f"# mitsuba variant {variant} failed ({e}); falling back to scalar_rgb", file=sys.stderr)
        variant = "scalar_rgb"
        mi.set_variant(variant)
    return mi, variant


# --------------------------------------------------------------------------
# The scene
# --------------------------------------------------------------------------

def make_density(n: int) -> Tuple[np.ndarray, float]:
    """A smooth density on an n³ grid, indexed [x, y, z]; voxel centres at
    (i, j, k)·vs. Returns (array, voxel size)."""
    vs = EXTENT / n
    c = 0.5 * (n - 1) * vs
    ax = np.arange(n, dtype=np.float64) * vs - c
    X, Y, Z = np.meshgrid(ax, ax, ax, indexing="ij")
    rho = np.zeros_like(X)
    for (bx, by, bz), s, a in (((-0.05, 0.0, 0.0), 0.26, 1.0), ((0.36, 0.22, 0.05), 0.17, 1.0),
                               ((-0.30, -0.26, 0.18), 0.19, 0.9)):
        rho += a * np.exp(-((X - bx) ** 2 + (Y - by) ** 2 + (Z - bz) ** 2) / (2 * s * s))
    r = np.sqrt(X * X + Y * Y + Z * Z)
    t = np.clip((r - 0.6) / (0.85 - 0.6), 0.0, 1.0)
    rho *= 1.0 - t * t * (3.0 - 2.0 * t)   # smooth taper to 0 at r = 0.85 (border of zeros)
    rho[rho < 1e-6] = 0.0
    return rho.astype(np.float32), vs


def grid_centre(n: int, vs: float) -> np.ndarray:
    return np.full(3, 0.5 * (n - 1) * vs)


def optical_depth_mid(rho: np.ndarray, vs: float, K: float) -> float:
    """K ∫ρ ds along the z line through the grid centre (nearest voxels)."""
    n = rho.shape[0]
    return float(K * rho[n // 2, n // 2, :].sum() * vs)


def camera_pose(n: int, vs: float) -> Tuple[np.ndarray, np.ndarray]:
    c = grid_centre(n, vs)
    return c + np.array(CAM_OFFSET), c


def scene_camera(camera, rho: np.ndarray, vs: float):
    """(position, aim, hfov): ``camera`` when given, else this script's own
    camera on the analytic density."""
    return camera if camera is not None else (*camera_pose(rho.shape[0], vs), HFOV)


def light_dir() -> np.ndarray:
    d = np.array(LIGHT_DIR, dtype=np.float64)
    return d / np.linalg.norm(d)


# --------------------------------------------------------------------------
# cumulo
# --------------------------------------------------------------------------

def cumulo_camera(pos, aim, w: int, h: int, hfov: float = HFOV):
    from cumulo import _core
    cam = _core.CameraDesc()
    cam.position = tuple(float(v) for v in pos)
    cam.aim = tuple(float(v) for v in aim)
    cam.up = (0.0, 1.0, 0.0)
    cam.fov = float(hfov)
    cam.width, cam.height = int(w), int(h)
    return cam


def rgb_alpha(image):
    """A cumulo image's (or RenderResult's) beauty RGB (H, W, 3) and alpha
    (H, W), float64."""
    ch = list(image.channels)
    a = np.asarray(image.array, dtype=np.float64)
    return a[..., [ch.index("R"), ch.index("G"), ch.index("B")]], a[..., ch.index("A")]


def pixel_average(image, ss: int = 1):
    """rgb_alpha of a frame rendered ``ss`` times larger than the
    reference, box-filtered down by ss: each pixel the average over its area
    (ss² samples), which is what Mitsuba's box-filtered pixels hold. One
    sample per pixel is not the same measurement where a pixel holds an
    edge: a back-lit cloud's thin rim at 80×45 read 0.6–0.85 of Mitsuba in
    single scattering, point-sampled, and 0.92–1.0 at ss = 4 (mean 1.045 →
    0.988)."""
    rgb, alpha = rgb_alpha(image)
    if ss > 1:
        h, w = alpha.shape[0] // ss, alpha.shape[1] // ss
        rgb = rgb.reshape(h, ss, w, ss, 3).mean(axis=(1, 3))
        alpha = alpha.reshape(h, ss, w, ss).mean(axis=(1, 3))
    return rgb, alpha


#: The supersampling the Mitsuba validations render cumulo's frames at
#: (pixel_average).
SS = 4


def render_cumulo(rho: np.ndarray, vs: float, res: Tuple[int, int], K: float, steps: Sequence[float],
                  dsm_step: float = 1.0, frustum_res: int = 256, ss: int = 1, g: float = 0.0,
                  phase: Optional[Dict] = None, light=None) -> Dict:
    """cumulo at each march step (in voxels). ``phase``: render settings of
    the phase function (e.g. {"phase": "mie", "droplet_um": 20}), else HG g.
    ``light``: the light's travel direction (default LIGHT_DIR); the light is
    a point in the sky (angle 0) like Mitsuba's directional emitter. Returns the volume/DSM times and,
    per step, the linear RGB (H, W, 3), alpha (H, W) and render seconds. With
    ss > 1 the frame is rendered ss times larger and box-filtered down (the
    pixel-area average Mitsuba computes)."""
    from cumulo import _core, io
    w, h = res
    t0 = time.perf_counter()
    vol = _core.make_volume(io.dense_to_grid(rho, voxel_size=vs, name="density"))
    t_vol = time.perf_counter() - t0
    L = _core.LightDesc()
    L.name = "key"
    L.type = "distant"
    ldir = light_dir() if light is None else np.asarray(light, dtype=np.float64) / np.linalg.norm(light)
    L.direction = tuple(float(v) for v in ldir)
    L.angle = 0.0
    L.color = (1.0, 1.0, 1.0)
    L.intensity = 1.0
    L.shadow = "frustum"
    L.resolution = (frustum_res, frustum_res, frustum_res)
    L.dsm_k = float(K)
    opt = _core.DsmOptions()
    opt.dsm_step = float(dsm_step)
    t0 = time.perf_counter()
    dsm = _core.build_dsm(vol, L, opt)
    t_dsm = time.perf_counter() - t0
    pos, aim = camera_pose(rho.shape[0], vs)
    cam = cumulo_camera(pos, aim, w * ss, h * ss)
    out = {"volume_s": t_vol, "dsm_s": t_dsm, "steps": []}
    for step in steps:
        s = _core.RenderSettings()
        s.K = float(K)
        s.step = float(step)
        s.phase_g = float(g)
        for k, v in (phase or {}).items():
            setattr(s, k, v)
        t0 = time.perf_counter()
        img, stats, _ = _core.render(vol, cam, [_core.RenderLight(L, dsm, None)], s)
        secs = time.perf_counter() - t0
        rgb, alpha = rgb_alpha(img)
        if ss > 1:
            rgb = rgb.reshape(h, ss, w, ss, 3).mean(axis=(1, 3))
            alpha = alpha.reshape(h, ss, w, ss).mean(axis=(1, 3))
        out["steps"].append({"step": float(step), "rgb": rgb, "alpha": alpha, "seconds": secs,
                             "threads": stats.threads})
    return out


# --------------------------------------------------------------------------
# Mitsuba
# --------------------------------------------------------------------------

def mie_phase(droplet_um: float, mu: np.ndarray) -> np.ndarray:
    """Jendersie & d'Eon's Mie fit (cumulo's ``mie``) at cos θ ``mu``, per
    steradian: (1 − w_D) HG(g_HG) + w_D Draine(g_D, α)."""
    from cumulo import _core
    g_hg, g_d, alpha, w_d = _core.mie_fit(float(droplet_um))
    hg = (1 - g_hg ** 2) / (1 + g_hg ** 2 - 2 * g_hg * mu) ** 1.5 / (4 * math.pi)
    return (1 - w_d) * hg + w_d * draine_lobe(g_d, alpha, mu)


def draine_lobe(g: float, alpha: float, mu: np.ndarray) -> np.ndarray:
    """Draine's phase (g, α) at cos θ ``mu``, per steradian: HG(g)·(1 +
    αμ²)/(1 + α(1 + 2g²)/3)."""
    hg = (1 - g ** 2) / (1 + g ** 2 - 2 * g * mu) ** 1.5 / (4 * math.pi)
    return hg * (1 + alpha * mu ** 2) / (1 + alpha * (1 + 2 * g ** 2) / 3)


def mie_delta_m(phase: Dict, n: int = 20001):
    """The Mie phase truncated by the delta-M method (Wiscombe 1977, J. Atmos.
    Sci. 34: the forward peak within ``phase["delta_m"]`` degrees counted as
    unscattered light): (cos θ grid, the truncated phase on it (zero inside
    the cap; Mitsuba's ``tabphase`` renormalises it), f = the phase's mass
    inside the cap). The medium that goes with it has σ_t' = σ_t (1 − f ω)
    and albedo ω' = ω (1 − f) / (1 − f ω): outside the cap it scatters
    exactly as the untruncated one (σ_s' p' = σ_s p), and light deflected
    by less than the cap's angle counts as transmitted. A droplet's peak
    (g_HG ≈ 0.995) otherwise makes a path tracer's estimate hinge on rare
    paths that run within a fraction of a degree of the sun."""
    mu_c = math.cos(math.radians(float(phase["delta_m"])))
    um = float(phase.get("droplet_um", 20.0))
    # The cap's mass on a grid fine enough for the peak (its width ~0.3°).
    t = np.linspace(0.0, math.radians(float(phase["delta_m"])), 200001)
    pc = mie_phase(um, np.cos(t)) * np.sin(t) * 2 * math.pi
    f = float(np.sum(0.5 * (pc[1:] + pc[:-1]) * np.diff(t)))
    mu = np.linspace(-1.0, 1.0, n)
    p = np.where(mu < mu_c, mie_phase(um, mu), 0.0)
    return mu, p, f


def mitsuba_phase(phase: Dict) -> Dict:
    """Mitsuba's phase plugin for cumulo's phase settings (the names of
    cumulo.render.RenderSettings): ``hg``; ``dual`` as a ``blendphase`` of two
    ``hg`` (weight = the second's, phase_w); ``mie`` (Jendersie & d'Eon) as a
    ``blendphase`` of ``hg`` (g_HG) and a ``tabphase`` holding the Draine lobe
    on a regular grid of cos θ."""
    from cumulo import _core
    kind = phase.get("phase", "hg")
    g = float(phase.get("phase_g", 0.0))
    if kind == "isotropic" or (kind == "hg" and g == 0.0):
        return {"type": "isotropic"}
    if kind == "hg":
        return {"type": "hg", "g": g}
    if kind == "dual":
        return {"type": "blendphase", "weight": float(phase.get("phase_w", 0.3)),
                "phase1": {"type": "hg", "g": g}, "phase2": {"type": "hg", "g": float(phase.get("phase_g2", -0.4))}}
    if kind == "mie" and phase.get("delta_m"):
        p = mie_delta_m(phase)[1]
        return {"type": "tabphase", "values": ", ".join(f"{v:.8g}" for v in p)}
    if kind == "mie":
        g_hg, g_d, alpha, w_d = _core.mie_fit(float(phase.get("droplet_um", 20.0)))
        mu = np.linspace(-1.0, 1.0, 4001)
        draine = 4 * math.pi * draine_lobe(g_d, alpha, mu)   # tabphase normalises its table
        # tabphase's cos θ runs as hg's (checked: a tabphase of HG(0.7) in
        # this order renders as hg with g = 0.7, front- and back-lit).
        return {"type": "blendphase", "weight": float(w_d), "phase1": {"type": "hg", "g": float(g_hg)},
                "phase2": {"type": "tabphase", "values": ", ".join(f"{v:.8g}" for v in draine)}}
    raise ValueError(f"phase {kind!r}")


def mitsuba_scene(mi, rho: np.ndarray, vs: float, res: Tuple[int, int], K: float, max_depth: int = 2,
                  g: float = 0.0, origin=None, camera=None, light=None, light_color=(1.0, 1.0, 1.0),
                  phase: Optional[Dict] = None, albedo: float = 1.0, emitter: Optional[Dict] = None,
                  extra: Optional[Dict] = None):
    """The same scene in Mitsuba: a null-BSDF cube holding a heterogeneous
    medium whose cell-centred grid covers cumulo's voxels exactly. g != 0:
    Henyey–Greenstein phase (g > 0 forward in both renderers). By default
    the analytic scene of this script; another scene gives ``origin`` (the
    world centre of rho[0, 0, 0]), ``camera`` = (position, aim, hfov), the
    light's travel direction and its colour × intensity. ``emitter``: a
    Mitsuba emitter in the light's place (an ``envmap``); emitters seen
    directly (the sky behind the cloud) are hidden, as cumulo's
    premultiplied image has no background. ``extra``: more scene objects
    (a ground plane)."""
    n = rho.shape
    w, h = res
    org = np.zeros(3) if origin is None else np.asarray(origin, dtype=np.float64)
    lo = org - 0.5 * vs                           # outer face of voxel 0
    size = np.array(n, dtype=np.float64) * vs     # n cells
    T = mi.ScalarTransform4f
    grid_to_world = T().translate(mi.ScalarPoint3f(*lo)).scale(mi.ScalarPoint3f(*size))
    cube_to_world = T().translate(mi.ScalarPoint3f(*(lo + 0.5 * size))).scale(mi.ScalarPoint3f(*(0.5 * size)))
    data = np.ascontiguousarray(rho.transpose(2, 1, 0)[..., None], dtype=np.float32)   # [z, y, x, 1]
    pos, aim, hfov = scene_camera(camera, rho, vs)
    ldir = light_dir() if light is None else np.asarray(light, dtype=np.float64) / np.linalg.norm(light)
    if phase is not None and phase.get("delta_m"):
        f = mie_delta_m(phase)[2]
        K, albedo = K * (1.0 - f * albedo), albedo * (1.0 - f) / (1.0 - f * albedo)
    medium = {
        "type": "heterogeneous",
        "albedo": float(albedo),
        "sigma_t": {"type": "gridvolume", "grid": mi.VolumeGrid(data), "filter_type": "trilinear",
                    "to_world": grid_to_world},
        "scale": float(K),
        "phase": mitsuba_phase(phase if phase is not None else {"phase": "hg", "phase_g": g}),
    }
    return mi.load_dict({
        "type": "scene",
        "integrator": {"type": "volpath", "max_depth": int(max_depth), "rr_depth": 1000, "hide_emitters": True},
        "sensor": {
            "type": "perspective",
            "fov": float(hfov),
            "fov_axis": "x",
            "near_clip": 0.01,
            "far_clip": 1000.0,
            "to_world": T().look_at(origin=mi.ScalarPoint3f(*pos), target=mi.ScalarPoint3f(*aim),
                                    up=mi.ScalarVector3f(0, 1, 0)),
            "film": {"type": "hdrfilm", "width": int(w), "height": int(h), "pixel_format": "rgb",
                     "rfilter": {"type": "box"}},
            "sampler": {"type": "independent", "sample_count": 16},
        },
        "light": emitter if emitter is not None else {
            "type": "directional", "direction": mi.ScalarVector3f(*ldir),
            "irradiance": {"type": "rgb", "value": [float(c) for c in light_color]}},
        "cloud": {"type": "cube", "to_world": cube_to_world, "bsdf": {"type": "null"}, "interior": medium},
        **(extra or {}),
    })


def camera_ray_mismatch(mi, scene, rho: np.ndarray, vs: float, res: Tuple[int, int], camera=None) -> float:
    """Largest angle (degrees) between cumulo's and Mitsuba's rays through a
    few pixel centres (corners, centre, off-axis): 0 when the cameras agree
    on pose, fov, handedness and which row is the top. ``camera`` as for
    mitsuba_scene."""
    from cumulo import _core
    w, h = res
    pos, aim, hfov = scene_camera(camera, rho, vs)
    cam = cumulo_camera(pos, aim, w, h, hfov)
    sensor = scene.sensors()[0]
    pix = [(0, 0), (w - 1, 0), (0, h - 1), (w - 1, h - 1), (w // 2, h // 2), (w // 5, (2 * h) // 3)]
    worst = 0.0
    for px, py in pix:
        a = np.array(_core.camera_ray(cam, px + 0.5, py + 0.5), dtype=np.float64)
        ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f((px + 0.5) / w, (py + 0.5) / h), mi.Point2f(0.5, 0.5))
        b = np.array([np.ravel(np.array(ray.d.x))[0], np.ravel(np.array(ray.d.y))[0],
                      np.ravel(np.array(ray.d.z))[0]], dtype=np.float64)
        b /= np.linalg.norm(b)
        worst = max(worst, math.degrees(math.acos(min(1.0, float(np.dot(a, b) / np.linalg.norm(a))))))
    return worst


def render_mitsuba(mi, scene, spp: int, passes: int, seed0: int = 0) -> Dict:
    """``passes`` independent renders of spp/passes samples each (their
    spread gives the Monte Carlo error). The first pass includes the JIT
    compilation of the llvm variants; it is timed apart."""
    per = max(1, spp // passes)
    imgs, secs = [], []
    for p in range(passes):
        t0 = time.perf_counter()
        img = np.array(mi.render(scene, spp=per, seed=seed0 + p), dtype=np.float64)
        secs.append(time.perf_counter() - t0)
        imgs.append(img[..., :3])
    return {"passes": np.stack(imgs), "spp": per * passes, "spp_per_pass": per, "seconds": secs}


# --------------------------------------------------------------------------
# Comparison
# --------------------------------------------------------------------------

def compare(cum_rgb: np.ndarray, alpha: np.ndarray, mits_passes: np.ndarray, alpha_min: float = 0.05,
            lit_min: float = 0.1) -> Dict:
    """cumulo against 4π × Mitsuba (grey scene: the RGB mean) over the pixels
    where cumulo's alpha > alpha_min. The mean ratio is Σcumulo / Σ(4π mi)
    over those pixels; its standard error comes from the spread of the
    passes. Per-pixel relative errors |c − m| / m over the lit ones among
    them, with the Monte Carlo noise of m alone alongside, and the RMS error
    with that noise removed (the part that is bias); |c − m| / mean(m) over
    all of them."""
    c = cum_rgb.mean(axis=-1)
    mp = FOUR_PI * mits_passes.mean(axis=-1)          # (P, H, W)
    P = mp.shape[0]
    m = mp.mean(axis=0)
    mask = alpha > alpha_min
    npx = int(mask.sum())
    if npx == 0:
        raise RuntimeError("no pixel has alpha > %g" % alpha_min)
    cs, ms = float(c[mask].sum()), float(m[mask].sum())
    ratio = cs / ms
    pass_sums = mp[:, mask].sum(axis=1)
    se_ratio = ratio * float(pass_sums.std(ddof=1) / math.sqrt(P) / pass_sums.mean()) if P > 1 else float("nan")
    # Per-pixel relative errors over the lit pixels (cumulo radiance above
    # lit_min × its mean: shadowed pixels have ~0 radiance and no useful
    # relative error); selected on cumulo's (noise-free) value so Mitsuba's
    # noise does not bias the selection.
    lit = mask & (c > lit_min * cs / npx)
    nlit = int(lit.sum())
    mm = np.maximum(m[lit], 1e-12)
    rel = (c[lit] - m[lit]) / mm
    noise = mp[:, lit].std(axis=0, ddof=1) / math.sqrt(P) / mm if P > 1 else np.full(nlit, np.nan)
    # Bias RMS from two independent halves of the passes: E[(c − a)(c − b)]
    # = bias² when a and b carry independent noise (relative to c, which is
    # noise-free, so no noisy denominator).
    if P > 1:
        ha, hb = mp[: P // 2, lit].mean(axis=0), mp[P // 2:, lit].mean(axis=0)
        cl = c[lit]
        prod = (cl - ha) * (cl - hb) / (cl * cl)
        b2, b2_se = float(np.mean(prod)), float(np.std(prod) / math.sqrt(nlit))
        bias_rms, bias_rms_upper = math.sqrt(max(0.0, b2)), math.sqrt(max(0.0, b2 + 2.0 * b2_se))
    else:
        bias_rms = bias_rms_upper = float("nan")
    # Absolute per-pixel differences relative to the mean radiance (all masked pixels).
    absn = np.abs(c[mask] - m[mask]) / (ms / npx)
    return {
        "pixels": npx,
        "lit_pixels": nlit,
        "abs_over_mean": float(np.mean(absn)),
        "abs_over_mean_p95": float(np.percentile(absn, 95)),
        "ratio": ratio,
        "ratio_se": se_ratio,
        "median_pixel_ratio": float(np.median(c[lit] / mm)),
        "rel_mean_abs": float(np.mean(np.abs(rel))),
        "rel_p95": float(np.percentile(np.abs(rel), 95)),
        "rel_rms": float(np.sqrt(np.mean(rel ** 2))),
        "noise_mean": float(np.mean(noise)),
        "noise_p95": float(np.percentile(noise, 95)),
        "bias_rms": bias_rms,
        "bias_rms_upper": bias_rms_upper,
        "mean_cumulo": cs / npx,
        "mean_mitsuba_4pi": ms / npx,
        # radiance outside the mask (cumulo vs 4π mitsuba): should be ~0 both
        "outside_cumulo": float(c[~mask].sum()),
        "outside_mitsuba": float(m[~mask].sum()),
    }


# --------------------------------------------------------------------------
# Images
# --------------------------------------------------------------------------

def write_images(out_dir: Path, tag: str, cum_rgb: np.ndarray, alpha: np.ndarray, mits_rgb: np.ndarray,
                 err_scale: float = 0.1) -> List[Path]:
    """PNGs (and EXRs) of cumulo, 4π × Mitsuba and the signed relative error
    (red: cumulo brighter, blue: darker; full scale ±err_scale), and a
    side-by-side mosaic when oiiotool is there."""
    from cumulo import _core, color
    out_dir.mkdir(parents=True, exist_ok=True)
    h, w, _ = cum_rgb.shape
    ones = np.ones((h, w, 1))

    def img(rgb, a):
        arr = np.ascontiguousarray(np.concatenate([rgb, a], axis=-1), dtype=np.float32)
        return _core.Image(arr, ["R", "G", "B", "A"])

    m = FOUR_PI * mits_rgb
    c = cum_rgb
    cg, mg = c.mean(axis=-1), m.mean(axis=-1)
    rel = np.where(alpha > 0.05, (cg - mg) / np.maximum(mg, 1e-12), 0.0)
    t = np.clip(rel / err_scale, -1.0, 1.0)
    err = np.stack([np.clip(t, 0, 1), np.zeros_like(t), np.clip(-t, 0, 1)], axis=-1)
    paths = []
    for name, rgb, a in ((f"{tag}_cumulo", c, alpha[..., None]), (f"{tag}_mitsuba", m, ones),
                         (f"{tag}_relerr", err, ones)):
        p = out_dir / f"{name}.png"
        color.write_png(str(p), img(rgb, a), (0.0, 0.0, 0.0))
        _core.write_exr(str(out_dir / f"{name}.exr"), img(rgb, a), _core.ExrOptions())
        paths.append(p)
    if shutil.which("oiiotool"):
        side = out_dir / f"{tag}_side_by_side.png"
        r = subprocess.run(["oiiotool", *map(str, paths), "--mosaic:pad=4", "3x1", "-o", str(side)],
                           capture_output=True, text=True)
        if r.returncode == 0:
            paths.append(side)
        else:
            print(f"# oiiotool --mosaic failed: {r.stderr.strip()}", file=sys.stderr)
    return paths


# --------------------------------------------------------------------------
# Driver
# --------------------------------------------------------------------------

def run(res=(160, 100), n=64, spp=4096, passes=8, K=4.0, steps=(1.0, 0.25), dsm_step=1.0,
        frustum_res=256, ss=1, variant=None, max_depth=2, seed=0, g=0.0, phase=None, light=None) -> Dict:
    """Renders both and compares; returns every number (no printing)."""
    mi, variant = setup_mitsuba(variant)
    rho, vs = make_density(n)
    t0 = time.perf_counter()
    scene = mitsuba_scene(mi, rho, vs, res, K, max_depth, g, light=light, phase=phase)
    t_load = time.perf_counter() - t0
    ray_err = camera_ray_mismatch(mi, scene, rho, vs, res)
    mits = render_mitsuba(mi, scene, spp, passes, seed)
    cum = render_cumulo(rho, vs, res, K, steps, dsm_step, frustum_res, ss, g, phase, light)
    results = []
    for st in cum["steps"]:
        cmp = compare(st["rgb"], st["alpha"], mits["passes"])
        cmp.update(step=st["step"], seconds=st["seconds"])
        results.append(cmp)
    return {
        "settings": {"res": list(res), "n": n, "voxel_size": vs, "spp": mits["spp"], "passes": passes,
                     "K": K, "tau_mid": optical_depth_mid(rho, vs, K), "dsm_step": dsm_step,
                     "frustum_res": frustum_res, "ss": ss, "variant": variant, "max_depth": max_depth, "g": g,
                     "phase": phase,
                     "light_dir": (light_dir() if light is None else np.asarray(light, float)).tolist(),
                     "hfov": HFOV,
                     "llvm": os.environ.get("DRJIT_LIBLLVM_PATH", "")},
        "camera_ray_mismatch_deg": ray_err,
        "mitsuba": {"load_s": t_load, "pass_s": mits["seconds"], "total_s": float(sum(mits["seconds"]))},
        "cumulo": {"volume_s": cum["volume_s"], "dsm_s": cum["dsm_s"], "threads": cum["steps"][0]["threads"]},
        "results": results,
        "_images": (cum, mits),
    }


def markdown(r: Dict) -> str:
    s = r["settings"]
    mt = r["mitsuba"]
    lines = [
        "### cumulo vs Mitsuba 3 (single scattering)\n",
        f"{s['n']}³ grid (voxel {s['voxel_size']:.4g}), three Gaussian blobs, K = {s['K']:g} "
        f"(optical depth through the middle {s['tau_mid']:.2f}), distant light travelling "
        f"({', '.join(f'{v:.3f}' for v in s['light_dir'])}), {s['res'][0]}×{s['res'][1]}, hfov {s['hfov']:g}°. "
        f"cumulo: frustum DSM {s['frustum_res']}³, DSM step {s['dsm_step']:g} voxel, "
        f"{'pixel centres' if s['ss'] == 1 else '%d×%d supersampled' % (s['ss'], s['ss'])}, "
        f"{r['cumulo']['threads']} threads. Mitsuba {s['variant']} volpath max_depth={s['max_depth']}, "
        f"{s['spp']} spp ({s['passes']} passes), box filter, "
        f"{'isotropic phase' if s['g'] == 0 else 'Henyey–Greenstein g = %g' % s['g']}"
        + (f", DRJIT_LIBLLVM_PATH={s['llvm']}" if s["llvm"] else "") + ".",
        f"Camera rays agree to {r['camera_ray_mismatch_deg']:.2e}°. "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores.\n",
        "Ratio = Σ cumulo / Σ 4π·Mitsuba over the pixels with cumulo alpha > 0.05 (± Monte Carlo standard "
        "error). Per-pixel relative error |c − m|/m over the lit ones among them (cumulo radiance > 0.1 × its "
        "mean), beside the Monte Carlo noise of m alone; bias RMS = RMS relative error with that noise removed (from two independent halves of the passes: "
        "mean of (c − m₁)(c − m₂)/c², with a 2-σ upper bound). "
        "|c − m|/mean: absolute error per pixel over the mean radiance, all masked pixels.\n",
        "| cumulo step (voxels) | pixels (lit) | mean ratio | median pixel ratio | mean / p95 rel. err "
        "| Mitsuba noise mean / p95 | bias RMS | mean / p95 abs err / mean | cumulo render s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for x in r["results"]:
        lines.append(
            f"| {x['step']:g} | {x['pixels']} ({x['lit_pixels']}) | {x['ratio']:.4f} ± {x['ratio_se']:.4f} "
            f"| {x['median_pixel_ratio']:.4f} | {100 * x['rel_mean_abs']:.2f}% / {100 * x['rel_p95']:.2f}% "
            f"| {100 * x['noise_mean']:.2f}% / {100 * x['noise_p95']:.2f}% "
            f"| {100 * x['bias_rms']:.2f}% (≤ {100 * x['bias_rms_upper']:.2f}%) "
            f"| {100 * x['abs_over_mean']:.2f}% / {100 * x['abs_over_mean_p95']:.2f}% | {x['seconds']:.3f} |")
    lines.append("")
    lines.append(f"Times: cumulo volume {r['cumulo']['volume_s']:.3f} s, DSM {r['cumulo']['dsm_s']:.3f} s; "
                 f"Mitsuba scene load {mt['load_s']:.2f} s, render {mt['total_s']:.2f} s "
                 f"(first pass {mt['pass_s'][0]:.2f} s with JIT compilation, "
                 f"then {np.mean(mt['pass_s'][1:]) if len(mt['pass_s']) > 1 else float('nan'):.2f} s per pass).")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--res", type=int, nargs=2, default=[160, 100], metavar=("W", "H"))
    ap.add_argument("--n", type=int, default=64, help="grid voxels per side")
    ap.add_argument("--spp", type=int, default=4096, help="Mitsuba samples per pixel (all passes)")
    ap.add_argument("--passes", type=int, default=8, help="independent Mitsuba passes (for the error)")
    ap.add_argument("--K", type=float, default=4.0, help="extinction per unit density per world unit")
    ap.add_argument("--step", type=float, nargs="+", default=[1.0, 0.25], help="cumulo march steps (voxels)")
    ap.add_argument("--dsm-step", type=float, default=1.0, help="cumulo DSM step (voxels)")
    ap.add_argument("--frustum-res", type=int, default=256)
    ap.add_argument("--ss", type=int, default=1, help="cumulo supersampling per axis (pixel-area average)")
    ap.add_argument("--variant", default=None, help="Mitsuba variant (default llvm_ad_rgb, else scalar_rgb)")
    ap.add_argument("--g", type=float, default=0.0, help="Henyey-Greenstein g (0: isotropic)")
    ap.add_argument("--max-depth", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(RESULTS), help="folder for the images")
    ap.add_argument("--json", help="also write the numbers here")
    a = ap.parse_args(argv)
    r = run(tuple(a.res), a.n, a.spp, a.passes, a.K, a.step, a.dsm_step, a.frustum_res, a.ss, a.variant,
            a.max_depth, a.seed, a.g)
    cum, mits = r.pop("_images")
    mean_m = mits["passes"].mean(axis=0)
    for st in cum["steps"]:
        tag = f"mitsuba_n{a.n}_K{a.K:g}" + (f"_g{a.g:g}" if a.g else "") + f"_step{st['step']:g}"
        paths = write_images(Path(a.out), tag, st["rgb"], st["alpha"], mean_m)
        print(f"# wrote {', '.join(p.name for p in paths)} in {a.out}", file=sys.stderr)
    print(markdown(r))
    if a.json:
        Path(a.json).write_text(json.dumps(r, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
