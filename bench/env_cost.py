"""What an environment light costs (issue 16, item 1): the demo cloud at HD,
the defaults (full multiple scattering, dual phase), its key light alone and
with the procedural sky (``samples`` directions), the whole ``render()``
(maps, sources, march), cold (an empty cache folder) and warm (every DSM and
source read back); the two alternated, medians of ``--rounds``.

    .venv/bin/python bench/env_cost.py [--res 1920 1080] [--samples 16] [--rounds 2]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def frame(lights, res, cache):
    from cumulo import render as rn
    w, h = res
    scene = rn.Scene(volume=str(ROOT / "out" / "demo.vdb"), lights=lights,
                     camera=rn.Camera(position=(0, 3.5, 24), aim=(0, 2.2, 0), fov=40, width=w, height=h),
                     settings=rn.RenderSettings(K=8.0, dsm_cache=cache))
    t0 = time.perf_counter()
    r = rn.render(scene)
    return time.perf_counter() - t0, r.stats.seconds


def main(argv=None) -> int:
    from cumulo import render as rn
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--res", type=int, nargs=2, default=[1920, 1080])
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--rounds", type=int, default=2)
    a = ap.parse_args(argv)
    key = rn.Light("key", direction=(-0.5, -0.7, -0.4), color=(1.0, 0.95, 0.82), intensity=0.3)
    sky = rn.Light("sky", type="environment", samples=a.samples)
    rigs = {"key": [key], f"key + sky ({a.samples})": [key, sky]}
    times = {n: {"cold": [], "warm": [], "march": []} for n in rigs}
    for _ in range(a.rounds):
        for name, lights in rigs.items():
            with tempfile.TemporaryDirectory() as tmp:
                cold, _ = frame(lights, a.res, tmp)
                warm, march = frame(lights, a.res, tmp)
            times[name]["cold"].append(cold)
            times[name]["warm"].append(warm)
            times[name]["march"].append(march)
    print(f"| lights | cold | warm | of it the march | ({a.res[0]}x{a.res[1]}, medians of {a.rounds}) |")
    print("|---|---|---|---|---|")
    base = {k: statistics.median(v) for k, v in times["key"].items()}
    for name, t in times.items():
        m = {k: statistics.median(v) for k, v in t.items()}
        print(f"| {name} | {m['cold']:.2f} s ({m['cold'] / base['cold']:.2f}×) | {m['warm']:.2f} s "
              f"({m['warm'] / base['warm']:.2f}×) | {m['march']:.2f} s | |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
