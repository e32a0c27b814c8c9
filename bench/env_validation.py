"""Environment (dome) light against Mitsuba 3's ``envmap`` (issue 16, item 1).

    .venv/bin/python bench/env_validation.py [--res W H] [--spp N] [--samples 16]
        [--convergence] [--json out.json]

The validation set's clouds (bench/ms_validation.py: the demo cloud and the
kitten cloud, with their cameras and K) under two skies, written once as
lat-long EXRs into bench/results/ so both renderers read the same file:

- ``sky``: cumulo's procedural clear sky (its default zenith and horizon
  colours, black below the horizon);
- ``sun``: that sky plus a sun, a disc of 3° whose irradiance is 3× the
  sky's, 24° above the horizon off the camera's left (the validation set's
  "side" light).

Phases isotropic and dual HG (0.8 / −0.4, w 0.3); single scattering
(Mitsuba ``volpath`` ``max_depth=2``; cumulo ``multiple_scattering="none"``)
and full multiple scattering (``max_depth=-1``; ``"full"``). Mitsuba hides
the directly seen sky (``hide_emitters``): cumulo's image is premultiplied,
without a background. A map of radiance L is the same light in both (no 4π:
cumulo.environment). References are cached in bench/results/ (4 passes;
"Mitsuba noise" is one half of the passes against the other). Errors as
ms_validation.py's: mean ratio over covered pixels (RGB), per-pixel L1 of
the grey over the mean on 4×-downsampled images.

``--convergence``: the demo cloud under the sky with the dual phase (single
and full) and under the sun sky (full), for samples 1 … 64: error and cold
time (DSMs and source built, no cache).

cumulo's frames are rendered 4× larger and box-filtered down
(mitsuba_compare.pixel_average): Mitsuba's pixels are area averages.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RESULTS = HERE / "results"
sys.path.insert(0, str(HERE))
import mitsuba_compare as mc  # noqa: E402
import ms_validation as mv  # noqa: E402
import octave_fit as of  # noqa: E402

SKIES = ("sky", "sun")
PHASES = {"iso": mv.PHASES["iso"], "dual": mv.PHASES["dual"]}
CASES = ([("demo", s, p) for s in SKIES for p in PHASES] + [("kitten", "sky", "iso"), ("kitten", "sun", "dual")])
SUN_TOWARD = np.array([1.0, 0.45, 0.15])   # toward the sun (the "side" light travels the other way)
SUN_DEGREES = 3.0
SUN_SHARE = 3.0                              # its irradiance / the sky's


def sky_map(name: str, width: int = 512) -> Path:
    """The sky's lat-long EXR (written once)."""
    from cumulo import _core
    from cumulo import environment as env
    from cumulo.render import Light
    path = RESULTS / f"env_{name}_{width}.exr"
    if path.exists():
        return path
    L = Light("sky", type="environment")
    rgb = env.procedural_sky(L.zenith, L.horizon, L.ground, width)
    if name == "sun":
        h = width // 2
        vv, uu = np.meshgrid((np.arange(h) + 0.5) / h, (np.arange(width) + 0.5) / width, indexing="ij")
        d = env.direction(uu, vv)
        s = SUN_TOWARD / np.linalg.norm(SUN_TOWARD)
        disc = d @ s > math.cos(math.radians(0.5 * SUN_DEGREES))
        dw = env.pixel_solid_angles(h, width)[:, None]
        sky_E = float((rgb.mean(axis=-1) * dw).sum())
        area = float((disc * dw).sum())
        rgb = rgb.copy()
        rgb[disc] = np.array([1.0, 0.95, 0.88]) * SUN_SHARE * sky_E / area / 0.95
    RESULTS.mkdir(parents=True, exist_ok=True)
    img = _core.Image(np.ascontiguousarray(rgb, dtype=np.float32), ["R", "G", "B"])
    o = _core.ExrOptions()
    o.half = False
    _core.write_exr(str(path), img, o)
    return path


def reference(case, res, spp, depth, passes=4):
    c, sky, p = case
    w, h = res
    path = RESULTS / f"env_ref_{c}_{sky}_{p}_d{depth}_{w}x{h}_{spp}.npy"
    if path.exists():
        return np.load(path), json.loads(path.with_suffix(".json").read_text())["seconds"]
    mc.prepare_env()
    mi, _ = mc.setup_mitsuba()
    vdb, cam, K = mv.cloud(c)
    rho, vs, origin = of.dense(vdb)
    emitter = {"type": "envmap", "filename": str(sky_map(sky)), "scale": 1.0}
    scene = mc.mitsuba_scene(mi, rho, vs, tuple(res), K, depth, origin=origin, camera=cam, phase=PHASES[p],
                             emitter=emitter)
    t0 = time.perf_counter()
    r = mc.render_mitsuba(mi, scene, spp, passes)
    secs = time.perf_counter() - t0
    print(f"# Mitsuba {case} depth {depth}: {spp} spp in {secs:.1f} s", file=sys.stderr, flush=True)
    np.save(path, r["passes"])
    path.with_suffix(".json").write_text(json.dumps({"seconds": secs, "spp": spp}))
    return r["passes"], secs


def cumulo_frame(case, res, mode, samples, cache=None, ss=mc.SS):
    from cumulo import render as rn
    c, sky, p = case
    vdb, (pos, aim, fov), K = mv.cloud(c)
    w, h = res
    st = dict(K=K, multiple_scattering=mode, dsm_cache=cache, **PHASES[p])
    scene = rn.Scene(volume=str(vdb),
                     camera=rn.Camera(position=pos, aim=aim, fov=fov, width=w * ss, height=h * ss),
                     lights=[rn.Light("sky", type="environment", map=str(sky_map(sky)), samples=samples)],
                     settings=rn.RenderSettings(**st))
    t0 = time.perf_counter()
    r = rn.render(scene)
    secs = time.perf_counter() - t0
    return (*mc.pixel_average(r, ss), secs)


def rgb_ratio(rgb, alpha, ref):
    m = alpha > 0.05
    return [float(rgb[m][:, k].mean() / ref.mean(axis=0)[m][:, k].mean()) for k in range(3)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--res", type=int, nargs=2, default=[80, 45])
    ap.add_argument("--spp", type=int, default=256)
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--only", nargs="*", help="cases as cloud:sky:phase")
    ap.add_argument("--modes", nargs="*", default=["none", "full"])
    ap.add_argument("--convergence", action="store_true")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    res = tuple(a.res)
    cases = [tuple(s.split(":")) for s in a.only] if a.only else CASES
    rows = []
    if a.convergence:
        import tempfile
        print("| case | scattering | samples | mean cumulo / Mitsuba (R, G, B) | L1 (4× down) | Mitsuba noise "
              "| cold seconds |")
        print("|---|---|---|---|---|---|---|")
        for case, mode in ((("demo", "sky", "dual"), "none"), (("demo", "sky", "dual"), "full"),
                           (("demo", "sun", "dual"), "full")):
            ref, _ = reference(case, res, a.spp, 2 if mode == "none" else -1)
            for n in (1, 2, 4, 8, 16, 32, 64):
                with tempfile.TemporaryDirectory() as tmp:
                    rgb, al, secs = cumulo_frame(case, res, mode, n, cache=tmp)
                ratio, l1, noise = of.errors(rgb, al, ref)
                rr = rgb_ratio(rgb, al, ref)
                rows.append(dict(case=list(case), mode=mode, samples=n, ratio=ratio, rgb=rr, l1=l1, noise=noise,
                                 seconds=secs))
                print(f"| {':'.join(case)} | {'single' if mode == 'none' else mode} | {n} | {ratio:.3f} "
                      f"({', '.join(f'{x:.3f}' for x in rr)}) | {100 * l1:.1f} % | {100 * noise:.1f} % | "
                      f"{secs:.1f} |", flush=True)
    else:
        print("| cloud | sky | phase | scattering | mean cumulo / Mitsuba (R, G, B) | L1 (4× down) | Mitsuba noise "
              "| cumulo s | Mitsuba s |")
        print("|---|---|---|---|---|---|---|---|---|")
        for case in cases:
            for mode in a.modes:
                depth = 2 if mode == "none" else -1
                ref, msecs = reference(case, res, a.spp, depth)
                rgb, al, secs = cumulo_frame(case, res, mode, a.samples)
                ratio, l1, noise = of.errors(rgb, al, ref)
                rr = rgb_ratio(rgb, al, ref)
                rows.append(dict(case=list(case), mode=mode, ratio=ratio, rgb=rr, l1=l1, noise=noise, seconds=secs,
                                 mitsuba_seconds=msecs))
                print(f"| {case[0]} | {case[1]} | {case[2]} | {'single' if mode == 'none' else mode} | {ratio:.3f} "
                      f"({', '.join(f'{x:.3f}' for x in rr)}) | {100 * l1:.1f} % | {100 * noise:.1f} % | "
                      f"{secs:.1f} | {msecs:.0f} |", flush=True)
    if a.json and rows:
        Path(a.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
