"""Ground bounce against Mitsuba 3 (issue 16, item 2).

    .venv/bin/python bench/ground_validation.py [--res W H] [--spp N] [--json out.json]

The demo cloud (its base at y ≈ −2.0) over a diffuse ground disc at y = −2.5
of radius 30 (cumulo ``ground=True ground_height=-2.5 ground_radius=30``;
Mitsuba a ``disk`` with a ``diffuse`` BSDF of the same albedo), seen from
below the base looking up (the camera's lowest ray rises, so neither
renderer's image shows the ground: cumulo's has none). Full multiple
scattering in both (``volpath`` ``max_depth=-1``: the ground bounce is one
of its path's vertices); lit by the validation set's side sun, by its front
sun, and by the sun-and-sky map of bench/env_validation.py; albedo 0.2
(grass) and 0.8 (snow). Errors as bench/ms_validation.py's (mean over
covered pixels; L1 on 4×-downsampled images; Mitsuba noise = half its
passes against the other half). "no ground" is cumulo without the ground
against the same reference: what the ground adds.

cumulo's frames are rendered 4× larger and box-filtered down
(mitsuba_compare.pixel_average): Mitsuba's pixels are area averages.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
sys.path.insert(0, str(HERE))
import env_validation as ev  # noqa: E402
import mitsuba_compare as mc  # noqa: E402
import ms_validation as mv  # noqa: E402
import octave_fit as of  # noqa: E402

GROUND_Y, GROUND_R = -2.5, 30.0
CAMERA = ((0.0, -1.0, 24.0), (0.0, 4.0, 0.0), 40.0)
CASES = [("side", "iso", 0.8), ("side", "dual", 0.8), ("side", "iso", 0.2), ("front", "iso", 0.8),
         ("sky", "dual", 0.8)]


def centre():
    from cumulo import _core, io
    vol = _core.make_volume(io.read_vdb(str(of.demo_vdb()))["density"])
    lo, hi = vol.bounds
    return 0.5 * (lo[0] + hi[0]), 0.5 * (lo[2] + hi[2])


def reference(case, res, spp, passes=4):
    light, p, a = case
    w, h = res
    path = RESULTS / f"ground_ref_{light}_{p}_a{a:g}_{w}x{h}_{spp}.npy"
    if path.exists():
        return np.load(path), json.loads(path.with_suffix(".json").read_text())["seconds"]
    mc.prepare_env()
    mi, _ = mc.setup_mitsuba()
    rho, vs, origin = of.dense(of.demo_vdb())
    cx, cz = centre()
    T = mi.ScalarTransform4f
    disk = {"type": "disk", "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [a, a, a]}},
            "to_world": T().translate(mi.ScalarPoint3f(cx, GROUND_Y, cz)).rotate(mi.ScalarVector3f(1, 0, 0), -90.0)
            .scale(mi.ScalarPoint3f(GROUND_R, GROUND_R, 1.0))}
    kw = {}
    if light == "sky":
        kw["emitter"] = {"type": "envmap", "filename": str(ev.sky_map("sun")), "scale": 1.0}
    else:
        kw["light"] = mv.LIGHTINGS[light]
    scene = mc.mitsuba_scene(mi, rho, vs, tuple(res), of.K, -1, origin=origin, camera=CAMERA, phase=mv.PHASES[p],
                             extra={"ground": disk}, **kw)
    t0 = time.perf_counter()
    r = mc.render_mitsuba(mi, scene, spp, passes)
    secs = time.perf_counter() - t0
    print(f"# Mitsuba {case}: {spp} spp in {secs:.1f} s", file=sys.stderr, flush=True)
    out = r["passes"] * (1.0 if light == "sky" else mc.FOUR_PI)   # a directional light: cumulo's units
    RESULTS.mkdir(parents=True, exist_ok=True)
    np.save(path, out)
    path.with_suffix(".json").write_text(json.dumps({"seconds": secs, "spp": spp}))
    return out, secs


def cumulo_frame(case, res, ground: bool, ss=mc.SS):
    from cumulo import render as rn
    light, p, a = case
    (pos, aim, fov), w, h = CAMERA, *res
    L = (rn.Light("sky", type="environment", map=str(ev.sky_map("sun"))) if light == "sky"
         else rn.Light("sun", direction=mv.LIGHTINGS[light], angle=0.0))
    st = dict(K=of.K, ground=ground, ground_height=GROUND_Y, ground_radius=GROUND_R, ground_albedo=(a, a, a),
              **mv.PHASES[p])
    scene = rn.Scene(volume=str(of.demo_vdb()), lights=[L], settings=rn.RenderSettings(**st),
                     camera=rn.Camera(position=pos, aim=aim, fov=fov, width=w * ss, height=h * ss))
    t0 = time.perf_counter()
    r = rn.render(scene)
    secs = time.perf_counter() - t0
    return (*mc.pixel_average(r, ss), secs)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--res", type=int, nargs=2, default=[80, 45])
    ap.add_argument("--spp", type=int, default=256)
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    res = tuple(a.res)
    rows = []
    print("| light | phase | ground albedo | no ground: mean | ground: mean cumulo / Mitsuba | L1 (4× down) "
          "| Mitsuba noise | cumulo s | Mitsuba s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for case in CASES:
        ref, msecs = reference(case, res, a.spp)
        rgb0, al0, _ = cumulo_frame(case, res, False)
        r0 = of.errors(rgb0, al0, ref)[0]
        rgb, al, secs = cumulo_frame(case, res, True)
        ratio, l1, noise = of.errors(rgb, al, ref)
        rows.append(dict(case=list(case), no_ground=r0, ratio=ratio, l1=l1, noise=noise, seconds=secs,
                         mitsuba_seconds=msecs))
        print(f"| {case[0]} | {case[1]} | {case[2]:g} | {r0:.3f} | {ratio:.3f} | {100 * l1:.1f} % | "
              f"{100 * noise:.1f} % | {secs:.1f} | {msecs:.0f} |", flush=True)
    if a.json and rows:
        Path(a.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
