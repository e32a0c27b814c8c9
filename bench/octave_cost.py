"""What multiple-scattering octaves cost: the bench's one-light HD frame
(bench/results/cloud_310.vdb, made by render_bench.py; its camera and sun)
rendered alternately with multiple_scattering none, octaves with every
step (octave_strides=False), octaves with strides (octave_camera: the
octaves scale the camera's extinction too) and octaves of the light only
(octave_camera=False), the march time ("rendered ... in") of each, REPEAT
rounds; then each octave image against its own model marching every step
at a quarter of the step (mean ratio, per-pixel L1, p95 of the per-pixel
relative difference).

    .venv/bin/python bench/octave_cost.py [--repeat 3] [--width 1920] [--vdb PATH] [--light x,y,z]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import render_bench as rb  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--width", type=int, default=1920)
    ap.add_argument("--vdb", default=os.path.join(rb.RESULTS, "cloud_310.vdb"))
    ap.add_argument("--light", default=None, help="the way the light travels (default: the bench's sun)")
    a = ap.parse_args(argv)
    import numpy as np
    from cumulo import render as rn
    vdb = a.vdb
    if not os.path.exists(vdb):
        raise SystemExit(f"{vdb}: run bench/render_bench.py first (it makes bench/results/cloud_310.vdb)")
    w = a.width
    cam = rn.Camera(position=tuple(rb.CAMERA["position"]), aim=tuple(rb.CAMERA["aim"]), fov=rb.CAMERA["fov"],
                    width=w, height=w * 9 // 16)
    direction = tuple(float(v) for v in a.light.split(",")) if a.light else tuple(rb.LIGHT_DIR)
    sun = rn.Light("key", direction=direction, color=tuple(rb.LIGHT_COLOR))
    modes = {"single": dict(multiple_scattering="none"),
             "octaves, every step": dict(multiple_scattering="octaves", octave_strides=False, octave_camera=True),
             "octaves, strides": dict(multiple_scattering="octaves", octave_camera=True),
             "octaves of the light only": dict(multiple_scattering="octaves", octave_camera=False)}

    def render(**kw):
        return rn.render(rn.Scene(volume=vdb, camera=cam, lights=[sun],
                                  settings=rn.RenderSettings(K=rb.K, phase="isotropic", **kw)))

    times = {m: [] for m in modes}
    images, lookups = {}, {}
    for _ in range(a.repeat):
        for m, kw in modes.items():
            r = render(**kw)
            times[m].append(r.stats.seconds)
            images[m] = r.array[..., :3].astype(np.float64)
            lookups[m] = r.stats.density_lookups + r.stats.dsm_lookups
    # Each octave model against itself marching every step at a quarter of the step.
    refs = {c: render(multiple_scattering="octaves", octave_strides=False, octave_camera=c, step=0.25)
            .array[..., :3].astype(np.float64) for c in (True, False)}
    cover = refs[True].sum(-1) > 1e-3
    t0 = statistics.median(times["single"])
    print(f"{os.path.basename(vdb)}, {w}x{w * 9 // 16}, light travelling {direction}; errors against each "
          "octave model with every step at ¼ voxel\n")
    print("| mode | march (median) | × single | lookups | mean ratio | per-pixel L1 | p95 |")
    print("|---|---|---|---|---|---|---|")
    for m in modes:
        t = statistics.median(times[m])
        if m == "single":
            err = "– | – | –"
        else:
            ref = refs[modes[m]["octave_camera"]]
            d = np.abs(images[m] - ref)
            rel = (d.sum(-1) / np.maximum(ref.sum(-1), 1e-3))[cover]
            err = (f"{images[m][cover].sum() / ref[cover].sum():.4f} | {d[cover].sum() / ref[cover].sum() * 100:.2f} % | "
                   f"{np.percentile(rel, 95) * 100:.2f} %")
        print(f"| {m} | {t:.2f} s ({', '.join(f'{x:.2f}' for x in times[m])}) | {t / t0:.2f}× | "
              f"{lookups[m] / 1e6:.1f} M | {err} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
