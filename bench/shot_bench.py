"""Shot benchmark: DSM reuse across frames and frames per minute with 1 and
2 local workers (the camera orbits; the cloud and lights do not change).

    .venv/bin/python bench/shot_bench.py [--frames 12] [--res 320x180]
Needs bench/results/cloud_200.vdb (bench/render_bench.py --across 200 makes it).
"""
from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from cumulo import render as rn  # noqa: E402
from cumulo import shot as sh  # noqa: E402


def orbit(scene, frame):
    a = 0.05 * (frame - 1)
    scene.camera.position = (24.0 * math.sin(a), 3.5, 24.0 * math.cos(a))
    return scene


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--res", default="320x180")
    ap.add_argument("--vdb", default=os.path.join(HERE, "results", "cloud_200.vdb"))
    a = ap.parse_args()
    w, h = (int(v) for v in a.res.split("x"))
    base = rn.Scene(volume=a.vdb, camera=rn.Camera(aim=(0.0, 2.2, 0.0), fov=40.0, width=w, height=h),
                    lights=[rn.Light("key", direction=(-0.5, -0.7, -0.4)),
                            rn.Light("fill", direction=(0.6, -0.2, -0.5), intensity=0.3)],
                    settings=rn.RenderSettings(K=8.0, **rn.THESIS_LOOK))
    rows = []
    for workers in (1, 2):
        tmp = tempfile.mkdtemp(prefix="cumulo_shot_")
        try:
            shot = sh.Shot(base, frames=f"1-{a.frames}", exr=os.path.join(tmp, "s.####.exr"),
                           png=os.path.join(tmp, "s.####.png"), per_frame=orbit)
            t = time.perf_counter()
            rep = sh.render_shot(shot, workers=workers)
            wall = time.perf_counter() - t
            rows.append((workers, wall, len(rep.rendered), a.frames / wall * 60.0))
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    # DSM reuse: frame 1 (builds) vs a later frame (reads the cache), one process.
    tmp = tempfile.mkdtemp(prefix="cumulo_shot_")
    try:
        s = rn.Scene(**{**base.__dict__})
        s.settings = rn.RenderSettings(K=8.0, dsm_cache=os.path.join(tmp, "cache"), **rn.THESIS_LOOK)
        t = time.perf_counter()
        rn.render(orbit(s, 1))
        first = time.perf_counter() - t
        t = time.perf_counter()
        rn.render(orbit(s, 2))
        later = time.perf_counter() - t
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"{a.frames} frames, {w}x{h}, {os.path.basename(a.vdb)}, 2 lights (256³ frustum DSMs), EXR + PNG per frame\n")
    print("| local workers | wall | frames rendered | frames per minute |")
    print("|---|---|---|---|")
    for workers, wall, n, fpm in rows:
        print(f"| {workers} | {wall:.1f} s | {n} | {fpm:.0f} |")
    print(f"\nDSM reuse: frame 1 (DSMs built) {first:.2f} s, frame 2 (read from the cache) {later:.2f} s: "
          f"**{first / later:.1f}×** faster")
    return 0


if __name__ == "__main__":
    sys.exit(main())
