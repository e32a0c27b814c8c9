"""Full multiple scattering against Mitsuba 3 (issue 15, items 2 and 3): the
validation set.

    .venv/bin/python bench/ms_validation.py [--cases all|default] [--refs-only]
        [--res W H] [--spp N] [--sun DEG] [--delta-m DEG] [--ms-delta-m DEG] [--ss N]
        [--json out.json]

Two clouds: the demo cloud (out/demo.vdb, `make demo`) and a cloud modelled
from a mesh proxy of ../shared/data (the kitten, made here once into
bench/results/kitten_cloud.vdb with the thesis preset). Five lightings (the
way the light travels): front (from behind the camera), side, top, back
(toward the camera, low) and below (a low sun under the cloud's base).
Phases: isotropic, dual HG (0.8 / −0.4, w 0.3) and Mie (20 µm droplets);
albedo 1 and 0.95 (cumulo's material colour, Mitsuba's medium albedo).

Mitsuba references: ``volpath`` with ``max_depth=-1`` (every order), the same
dense grid, camera and light (a point in the sky: cumulo's light has angle 0),
rendered once per case in 4 independent passes and cached in bench/results/
(× 4π: cumulo's units). "Mitsuba noise" is one half of the passes against the
other (≈ the error of their mean), on the same 4×-downsampled images the
errors are taken on. cumulo's frames are rendered ``--ss`` (4) times larger
and box-filtered down: the pixel-area average Mitsuba's box filter computes
(one ray per pixel misreads thin rims; mitsuba_compare.pixel_average). cumulo renders each case with
``multiple_scattering="full"`` (cold: its source traced, no cache) and, for
reference, single scattering; the table has the mean ratio over covered
pixels and the per-pixel L1 over the mean (box-downsampled 4×: fair to
Mitsuba's noise).

Mie (``--delta-m``, 1.5° by default): Mitsuba's exact Mie references are
36–41 % noise per pixel at 256 spp, because a droplet's forward peak (g_HG
≈ 0.995, ~0.3° wide) makes the estimate hinge on rare paths that run within
a fraction of a degree of the sun. Its references therefore truncate the
peak by the delta-M method (Wiscombe 1977; mitsuba_compare.mie_delta_m):
the phase's mass f within 1.5° of forward counted as unscattered, σ_t' =
σ_t (1 − f ω), ω' = ω (1 − f)/(1 − f ω), the rest of the phase exact. That
is 3–5 % noise. Checked (demo, front-lit, the sun a 5° disc in an envmap
via ``--sun 5``, where the exact reference is 21 % noise): cumulo / the
exact reference 1.071, / delta-M at 3° 1.040, / delta-M at 1.5° 1.040.
``--delta-m 0``: the exact references.

Equal error: the spp at which Mitsuba's own error would equal cumulo's (its
error falls as 1/√spp from the measured noise at the reference's spp; cumulo's
error is its L1 with Mitsuba's noise taken out in quadrature). What that many
samples cost is bench/ms_equal_error.py's (at a real frame size, without
Mitsuba's JIT compilation, which is most of the references' seconds here).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RESULTS = HERE / "results"
SHARED = ROOT.parent / "shared"
sys.path.insert(0, str(HERE))
import mitsuba_compare as mc  # noqa: E402
import octave_fit as of  # noqa: E402

LIGHTINGS = dict(of.LIGHTINGS, below=(-0.75, 0.35, -0.55))
PHASES = {"iso": {"phase": "isotropic"}, "dual": {"phase": "dual", "phase_g": 0.8, "phase_g2": -0.4, "phase_w": 0.3},
          "mie": {"phase": "mie", "droplet_um": 20.0}}

#: The default set: every lighting on the demo cloud, each phase and the
#: lower albedo on some, the mesh cloud front-, side- and back-lit.
DEFAULT_CASES = (
    [("demo", l, "iso", 1.0) for l in ("front", "side", "top", "back", "below")]
    + [("demo", l, p, 1.0) for p in ("dual", "mie") for l in ("front", "back")]
    + [("demo", l, "iso", 0.95) for l in ("front", "side")]
    + [("kitten", l, "iso", 1.0) for l in ("front", "side", "back")]
    + [("kitten", "front", "mie", 0.95)]
)
ALL_CASES = [(c, l, p, a) for c in ("demo", "kitten") for l in LIGHTINGS for p in PHASES for a in (1.0, 0.95)]


def kitten_vdb() -> Path:
    p = RESULTS / "kitten_cloud.vdb"
    if not p.exists():
        RESULTS.mkdir(parents=True, exist_ok=True)
        subprocess.run([str(ROOT / ".venv" / "bin" / "cumulo"), "model", str(SHARED / "data/meshes/kitten_genus1.ply"),
                        "-o", str(p)], check=True)
    return p


def cloud(name: str):
    """(vdb path, camera (position, aim, hfov), K): K gives each cloud an
    optical thickness of a real cumulus (the demo's K = 8 over its ~13
    units: ~50 to 100 through its body)."""
    if name == "demo":
        return of.demo_vdb(), of.CAMERA, of.K
    vdb = kitten_vdb()
    rho, vs, origin = of.dense(vdb)
    lo = origin
    hi = origin + vs * (np.array(rho.shape) - 1)
    c, r = 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))
    cam = (tuple(c + np.array([0.0, 0.5 * r, 4.4 * r])), tuple(c), 40.0)
    return vdb, cam, 60.0 / float(np.max(hi - lo))


#: The Mie references' delta-M truncation, degrees (``--delta-m``).
DELTA_M = 1.5


def ref_path(c, l, p, a, res, spp, sun=0.0, delta_m=DELTA_M) -> Path:
    w, h = res
    if (c, p, a) == ("demo", "iso", 1.0) and l != "below" and not sun:
        return RESULTS / f"ms_ref_{l}_{w}x{h}_{spp}.npy"   # octave_fit.py's
    tail = (f"_sun{sun:g}" if sun else "") + (f"_dm{delta_m:g}" if delta_m and p == "mie" else "")
    return RESULTS / f"ms_ref_{c}_{l}_{p}_a{a:g}_{w}x{h}_{spp}{tail}.npy"


def sun_map(lighting: str, degrees: float, width: int = 1024) -> Path:
    """A lat-long EXR that is black but for the sun: a disc of ``degrees``
    toward where the ``lighting`` comes from, of uniform radiance, whose
    irradiance on a plane facing it is 1 (Σ L cos γ dω over its pixels):
    the distant light of intensity 1 and that ``angle`` in Mitsuba's terms
    (an ``envmap``, which its phase sampling can hit: with MIS, a sharp
    forward lobe is then no longer a rare path's firefly)."""
    from cumulo import _core
    from cumulo import environment as env
    path = RESULTS / f"ms_sun_{lighting}_{degrees:g}_{width}.exr"
    if path.exists():
        return path
    h = width // 2
    vv, uu = np.meshgrid((np.arange(h) + 0.5) / h, (np.arange(width) + 0.5) / width, indexing="ij")
    d = env.direction(uu, vv)
    s = -np.asarray(LIGHTINGS[lighting], dtype=np.float64)
    s /= np.linalg.norm(s)
    cosg = d @ s
    disc = cosg > np.cos(np.radians(0.5 * degrees))
    dw = np.broadcast_to(env.pixel_solid_angles(h, width)[:, None], disc.shape)
    E = float((cosg * dw)[disc].sum())
    if disc.sum() < 20:
        raise SystemExit(f"ms_validation: a {degrees}° sun covers {int(disc.sum())} pixels of a {width}-wide map")
    rgb = np.zeros((h, width, 3), dtype=np.float32)
    rgb[disc] = 1.0 / E
    RESULTS.mkdir(parents=True, exist_ok=True)
    img = _core.Image(np.ascontiguousarray(rgb), ["R", "G", "B"])
    o = _core.ExrOptions()
    o.half = False
    _core.write_exr(str(path), img, o)
    return path


def reference(case, res, spp, passes=4, sun=0.0, delta_m=DELTA_M):
    """(passes, H, W, 3) Mitsuba full multiple scattering × 4π, and its
    seconds (None when cached). ``sun`` > 0: the light is a disc of that
    many degrees in an environment map (sun_map) instead of a direction.
    ``delta_m`` > 0: Mie's forward peak within that many degrees truncated
    (mitsuba_compare.mie_delta_m) in Mitsuba's medium."""
    c, l, p, a = case
    path = ref_path(c, l, p, a, res, spp, sun, delta_m)
    if path.exists():
        return fill_nans(np.load(path), case), None
    mc.prepare_env()
    mi, _ = mc.setup_mitsuba()
    vdb, cam, K = cloud(c)
    rho, vs, origin = of.dense(vdb)
    emitter = {"type": "envmap", "filename": str(sun_map(l, sun)), "scale": 1.0} if sun else None
    scene = mc.mitsuba_scene(mi, rho, vs, tuple(res), K, -1, origin=origin, camera=cam, light=LIGHTINGS[l],
                             phase=dict(PHASES[p], delta_m=delta_m) if p == "mie" and delta_m else PHASES[p],
                             albedo=a, emitter=emitter)
    t0 = time.perf_counter()
    r = mc.render_mitsuba(mi, scene, spp, passes)
    secs = time.perf_counter() - t0
    print(f"# Mitsuba {case}: {spp} spp in {secs:.1f} s", file=sys.stderr, flush=True)
    out = fill_nans(mc.FOUR_PI * r["passes"], case)
    RESULTS.mkdir(parents=True, exist_ok=True)
    np.save(path, out)
    path.with_suffix(".json").write_text(json.dumps({"seconds": secs, "spp": spp}))
    return out, secs


def fill_nans(passes: np.ndarray, case) -> np.ndarray:
    """Mitsuba now and then returns a NaN pixel in one pass (with a disc sun
    and Mie: a handful of the 4 × 3600). Such a pixel takes the mean of the
    passes where it is finite; counted on stderr."""
    bad = ~np.isfinite(passes).all(axis=-1)
    if bad.any():
        ok = ~bad
        mean = np.where(ok[..., None], passes, 0.0).sum(axis=0) / np.maximum(ok.sum(axis=0), 1)[..., None]
        passes = np.where(bad[..., None], mean[None], passes)
        print(f"# Mitsuba {case}: {int(bad.sum())} pass-pixels not finite, filled from the other passes",
              file=sys.stderr, flush=True)
    return passes


def cumulo_frame(case, res, mode: str, sun=0.0, ss=mc.SS, **extra):
    from cumulo import render as rn
    c, l, p, a = case
    vdb, (pos, aim, fov), K = cloud(c)
    w, h = res
    st = dict(K=K, color=(a, a, a), multiple_scattering=mode, **PHASES[p], **extra)
    scene = rn.Scene(volume=str(vdb),
                     camera=rn.Camera(position=pos, aim=aim, fov=fov, width=w * ss, height=h * ss),
                     lights=[rn.Light("sun", direction=LIGHTINGS[l], angle=float(sun))], settings=rn.RenderSettings(**st))
    t0 = time.perf_counter()
    r = rn.render(scene)
    secs = time.perf_counter() - t0
    return (*mc.pixel_average(r, ss), secs)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--res", type=int, nargs=2, default=[80, 45])
    ap.add_argument("--spp", type=int, default=256)
    ap.add_argument("--cases", choices=("default", "all"), default="default")
    ap.add_argument("--only", nargs="*", help="cases as cloud:lighting:phase:albedo")
    ap.add_argument("--refs-only", action="store_true")
    ap.add_argument("--photons", type=int, default=None)
    ap.add_argument("--voxel", type=int, default=None)
    ap.add_argument("--ms-delta-m", type=float, default=None, help="cumulo's ms_delta_m (default: its own)")
    ap.add_argument("--sun", type=float, default=0.0,
                    help="the sun a disc of this many degrees (Mitsuba: an envmap; cumulo: angle); 0: a direction")
    ap.add_argument("--passes", type=int, default=4)
    ap.add_argument("--ss", type=int, default=mc.SS, help="cumulo's samples per pixel side (pixel-area average)")
    ap.add_argument("--delta-m", type=float, default=DELTA_M,
                    help="Mie references: the forward peak within this many degrees truncated (delta-M); 0: exact")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    res = tuple(a.res)
    cases = DEFAULT_CASES if a.cases == "default" else ALL_CASES
    if a.only:
        cases = [(s.split(":")[0], s.split(":")[1], s.split(":")[2], float(s.split(":")[3])) for s in a.only]
    extra = {}
    if a.photons:
        extra["ms_photons"] = a.photons
    if a.voxel:
        extra["ms_voxel"] = a.voxel
    if a.ms_delta_m is not None:
        extra["ms_delta_m"] = a.ms_delta_m
    rows = []
    if not a.refs_only:
        print("| cloud | lighting | phase | albedo | single: mean | full: mean cumulo / Mitsuba | full: L1 (4× down) "
              "| Mitsuba noise L1 | cumulo's own error | Mitsuba spp at that error |")
        print("|---|---|---|---|---|---|---|---|---|---|")
    for case in cases:
        ref, _ = reference(case, res, a.spp, a.passes, a.sun, a.delta_m)
        if a.refs_only:
            continue
        rgb1, al1, _ = cumulo_frame(case, res, "none", a.sun, a.ss)
        r1, _, _ = of.errors(rgb1, al1, ref)
        rgb, al, secs = cumulo_frame(case, res, "full", a.sun, a.ss, **extra)
        ratio, l1, noise = of.errors(rgb, al, ref)
        # Mitsuba's error falls as 1/sqrt(spp) from `noise` at a.spp; cumulo's
        # own error is its L1 with the reference's noise taken out (at least
        # a quarter of its L1: not below what the reference can tell).
        own = float(np.sqrt(max(l1 ** 2 - noise ** 2, (0.25 * l1) ** 2)))
        spp_eq = a.spp * (noise / own) ** 2
        rows.append(dict(case=list(case), single_ratio=r1, ratio=ratio, l1=l1, noise=noise, own_error=own,
                         seconds=secs, spp_equal=spp_eq))
        print(f"| {case[0]} | {case[1]} | {case[2]} | {case[3]:g} | {r1:.3f} | {ratio:.3f} | {100 * l1:.1f} % | "
              f"{100 * noise:.1f} % | {100 * own:.1f} % | {spp_eq:.0f} |", flush=True)
    if a.json and rows:
        Path(a.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
