"""What multiple-scattering octaves cost: the bench's one-light HD frame
(bench/results/cloud_310.vdb, made by render_bench.py; its camera and sun)
rendered alternately with multiple_scattering none and octaves (the
defaults), the march time ("rendered ... in") of each, REPEAT pairs.

    .venv/bin/python bench/octave_cost.py [--repeat 3] [--width 1920]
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
    a = ap.parse_args(argv)
    from cumulo import render as rn
    vdb = os.path.join(rb.RESULTS, "cloud_310.vdb")
    if not os.path.exists(vdb):
        raise SystemExit("run bench/render_bench.py first (it makes bench/results/cloud_310.vdb)")
    w = a.width
    cam = rn.Camera(position=tuple(rb.CAMERA["position"]), aim=tuple(rb.CAMERA["aim"]), fov=rb.CAMERA["fov"],
                    width=w, height=w * 9 // 16)
    sun = rn.Light("key", direction=tuple(rb.LIGHT_DIR), color=tuple(rb.LIGHT_COLOR))
    times = {"none": [], "octaves": []}
    means = {}
    for _ in range(a.repeat):
        for mode in times:
            r = rn.render(rn.Scene(volume=vdb, camera=cam, lights=[sun],
                                   settings=rn.RenderSettings(K=rb.K, multiple_scattering=mode,
                                                              phase="isotropic")))
            times[mode].append(r.stats.seconds)
            means[mode] = float(r.array[..., 0].mean())
    t0, t1 = statistics.median(times["none"]), statistics.median(times["octaves"])
    print(f"single: {t0:.2f} s ({', '.join(f'{t:.2f}' for t in times['none'])}), mean R {means['none']:.4f}")
    print(f"octaves: {t1:.2f} s ({', '.join(f'{t:.2f}' for t in times['octaves'])}), mean R {means['octaves']:.4f}")
    print(f"octaves / single: {t1 / t0:.2f}x the march time")
    return 0


if __name__ == "__main__":
    sys.exit(main())
