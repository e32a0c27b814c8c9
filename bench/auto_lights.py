"""Automatic interior lights against hand-placed ones and none (issue 16,
item 3): how close each brings the thesis's single scattering to Mitsuba's
full multiple scattering.

    .venv/bin/python bench/auto_lights.py [--res W H] [--spp N] [--count 6] [--dsm-k 4 8 24]

The demo cloud (K = 8, isotropic, albedo 1) lit by examples/demo_render.xml's
key light alone (its direction and colour, intensity 1), from the
validation set's camera. Reference: Mitsuba 3 ``volpath`` ``max_depth=-1``,
80×45 at 256 spp in 4 passes (cached in bench/results/), × 4π (cumulo's
units). cumulo renders single scattering (``multiple_scattering="none"``,
isotropic: the thesis's look) with: no interior lights; the hand-placed
ones of examples/interior_lights.csv as demo_render.xml sets them (its
intensities per unit of its key's 0.85; dsm_k 24, box voxel 0.3); and
cumulo.autolights' (1 transport mean free path deep) for each ``--dsm-k``
(the default is K/4 = 2). The per-pixel L1 over the mean
(4×-downsampled, covered pixels) and the mean ratio against Mitsuba; and,
for scale, cumulo's own full multiple scattering.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RESULTS = HERE / "results"
sys.path.insert(0, str(HERE))
import mitsuba_compare as mc  # noqa: E402
import octave_fit as of  # noqa: E402

KEY = (-0.5, -0.7, -0.4)
KEY_COLOR = (1.0, 0.95, 0.82)


def reference(res, spp, passes=4):
    w, h = res
    path = RESULTS / f"auto_ref_key_{w}x{h}_{spp}.npy"
    if path.exists():
        return np.load(path)
    mc.prepare_env()
    mi, _ = mc.setup_mitsuba()
    rho, vs, origin = of.dense(of.demo_vdb())
    scene = mc.mitsuba_scene(mi, rho, vs, tuple(res), of.K, -1, origin=origin, camera=of.CAMERA, light=KEY,
                             light_color=KEY_COLOR, phase={"phase": "isotropic"})
    t0 = time.perf_counter()
    r = mc.render_mitsuba(mi, scene, spp, passes)
    print(f"# Mitsuba: {spp} spp in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    out = mc.FOUR_PI * r["passes"]
    RESULTS.mkdir(parents=True, exist_ok=True)
    np.save(path, out)
    return out


def frame(res, lights, mode="none"):
    from cumulo import render as rn
    (pos, aim, fov), (w, h) = of.CAMERA, res
    scene = rn.Scene(volume=str(of.demo_vdb()), lights=lights,
                     camera=rn.Camera(position=pos, aim=aim, fov=fov, width=w, height=h),
                     settings=rn.RenderSettings(K=of.K, multiple_scattering=mode, phase="isotropic"))
    return mc.rgb_alpha(rn.render(scene))


def main(argv=None) -> int:
    from cumulo import autolights, render as rn
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--res", type=int, nargs=2, default=[80, 45])
    ap.add_argument("--spp", type=int, default=256)
    ap.add_argument("--count", type=int, default=6)
    ap.add_argument("--dsm-k", type=float, nargs="+", default=[1.0, 2.0, 4.0, 24.0])
    ap.add_argument("--json")
    ap.add_argument("--png", help="write the tiles (none | auto at K/4 | cumulo full | Mitsuba) here")
    a = ap.parse_args(argv)
    res = tuple(a.res)
    ref = reference(res, a.spp)
    key = rn.Light("key", direction=KEY, color=KEY_COLOR, intensity=1.0)
    rows = []
    tiles = {}

    def report(name, rgb, al, extra=""):
        tiles[name] = rgb
        ratio, l1, noise = of.errors(rgb, al, ref)
        rows.append(dict(case=name, ratio=ratio, l1=l1, noise=noise))
        print(f"| {name} | {ratio:.3f} | {100 * l1:.1f} % | {100 * noise:.1f} % | {extra} |", flush=True)

    print("| interior lights (single scattering) | mean cumulo / Mitsuba | L1 (4× down) | Mitsuba noise | |")
    print("|---|---|---|---|---|")
    report("none", *frame(res, [key]))
    hand = rn.lights_from_points(str(ROOT / "examples" / "interior_lights.csv"), prefix="hand", type="point",
                                 shadow="box", color=(1.0, 0.9, 0.8), intensity=0.12 / 0.85, dsm_k=24.0,
                                 box_voxel_size=0.3)
    report("hand-placed (examples/interior_lights.csv, 2 lights)", *frame(res, [key] + hand))
    with tempfile.TemporaryDirectory() as tmp:
        for k in a.dsm_k:
            t0 = time.perf_counter()
            auto = autolights.auto_lights(str(of.demo_vdb()), KEY, K=of.K, count=a.count, color=KEY_COLOR,
                                          dsm_k=k, dsm_cache=tmp)
            secs = time.perf_counter() - t0
            path = autolights.write_lights(auto, str(Path(tmp) / "auto.csv"))
            lights = rn.lights_from_points(path, prefix="auto", type="point", shadow="box", dsm_k=k,
                                           box_voxel_size=auto.box_voxel_size)
            report(f"auto, {a.count} lights, dsm_k {k:g}", *frame(res, [key] + lights),
                   f"placed in {secs:.1f} s; intensities {', '.join(f'{x:.2f}' for x in auto.intensities)}")
    report("(cumulo full multiple scattering, no interior lights)", *frame(res, [key], "full"))
    if a.png:
        from PIL import Image
        auto_name = next((n for n in tiles if n.startswith("auto") and "dsm_k 2 " in n + " "), None)
        img = np.hstack([tiles["none"], tiles[auto_name] if auto_name else tiles["none"],
                         tiles["(cumulo full multiple scattering, no interior lights)"], ref.mean(axis=0)])
        img = np.clip(img / (1 + img), 0, 1) ** (1 / 2.2)
        Image.fromarray((img * 255).astype(np.uint8)).resize((img.shape[1] * 4, img.shape[0] * 4),
                                                            Image.NEAREST).save(a.png)
        print(f"wrote {a.png}")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
