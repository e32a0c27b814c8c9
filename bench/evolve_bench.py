"""Clouds that evolve over a shot (issue 17, item 3): the cost of each frame
after the first against a full model, the smoothness of the change, and the
evolving cumulus as docs/gallery/evolve_cumulus.gif (every second frame; with a
PNG strip of its first, middle and last frames beside it).

    .venv/bin/python bench/evolve_bench.py [--frames 1-48] [--no-render]

For each cloud (the demo's builtin:cloud with the thesis preset, and
builtin:cumulus, both at their default voxel sizes) `model.build_frames`
runs frames 1-48 at 24 fps in this process, writing each frame's VDB; the
table gives the first frame (a full model), the median later frame
(map step + density + surface + velocity), their ratio, and the VDB write.
Smoothness: the change of each frame, mean |ρ_{f+1} − ρ_f| / mean ρ_1 over
the first frame's box grown by 8 voxels, its min / median / max, and the
first evolved frame's change against the median (a pop would show there).
"""
import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

from cumulo import cloudtypes, frames as fr, io, model  # noqa: E402
from cumulo import render as rn  # noqa: E402
from cumulo.io import grid_to_dense  # noqa: E402


def run(name, src, settings, frames, out_dir):
    costs, writes, arrays = [], [], []
    box = None
    for f, grids, sec in model.build_frames(src, settings, frames, 24.0):
        t = time.perf_counter()
        io.write_vdb(str(out_dir / f"{name}.{f:04d}.vdb"), grids)
        writes.append(time.perf_counter() - t)
        costs.append(sec)
        if box is None:
            lo, hi = grids[0].active_bbox
            box = ([v - 8 for v in lo], [v + 8 for v in hi])
        arrays.append(grid_to_dense(grids[0], box).array)
    m = arrays[0].mean()
    change = [float(np.abs(b - a).mean() / m) for a, b in zip(arrays, arrays[1:])]
    later = statistics.median(costs[1:])
    print(f"| {name} | {arrays[0].size:,} | {costs[0]:.2f} s | {later:.2f} s | {100 * later / costs[0]:.0f} % "
          f"| {statistics.median(writes):.2f} s |")
    return change, arrays


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", default="1-48")
    ap.add_argument("--no-render", action="store_true")
    a = ap.parse_args()
    frames = fr.parse_frames(a.frames)
    out = ROOT / "out" / "evolve"
    out.mkdir(parents=True, exist_ok=True)
    print("| cloud | voxels in its box | first frame (full model) | later frame (median) | ratio | VDB write |")
    print("|---|---|---|---|---|---|")
    results = {}
    results["demo"] = run("demo", model.default_source(), model.preset("thesis"), frames, out)
    src, s = cloudtypes.builtin(cloudtypes.CloudShape(type="cumulus"))
    results["cumulus"] = run("cumulus", src, s, frames, out)
    print()
    print("| cloud | change per frame: min | median | max | frame 1→2 / median | mass last / first |")
    print("|---|---|---|---|---|---|")
    for name, (change, arrays) in results.items():
        med = statistics.median(change)
        print(f"| {name} | {min(change):.4f} | {med:.4f} | {max(change):.4f} | {change[0] / med:.3f} "
              f"| {arrays[-1].sum() / arrays[0].sum():.5f} |")
    if a.no_render:
        return 0
    from PIL import Image
    sun = rn.Light("sun", direction=(-0.5, -0.6, -0.35), color=(1.0, 0.95, 0.85), intensity=0.25)
    sky = rn.Light("sky", type="environment", samples=16)
    cam = rn.Camera(position=(0, 3.5, 26), aim=(0, 2.8, 0), fov=40, width=320, height=180)
    tiles = []
    with tempfile.TemporaryDirectory() as tmp:
        for f in frames[::2]:
            scene = rn.Scene(volume=str(out / f"cumulus.{f:04d}.vdb"), camera=cam, lights=[sun, sky],
                             settings=rn.RenderSettings(K=8.0, background=(0.32, 0.45, 0.68),
                                                        dsm_cache=str(out / "dsm_cache")))
            r = rn.render(scene)
            png = Path(tmp) / f"f{f:04d}.png"
            rn.write_outputs(r, png=str(png))
            tiles.append((f, Image.open(png).convert("RGB")))
    gallery = ROOT / "docs" / "gallery"
    ims = [im for _, im in tiles]
    ims[0].save(gallery / "evolve_cumulus.gif", save_all=True, append_images=ims[1:], duration=1000 // 12, loop=0)
    pick = [tiles[0][1], tiles[len(tiles) // 2][1], tiles[-1][1]]   # first, middle, last rendered frames
    strip = Image.new("RGB", (sum(i.width for i in pick), pick[0].height))
    x = 0
    for im in pick:
        strip.paste(im, (x, 0))
        x += im.width
    strip.save(gallery / "evolve_cumulus_frames.png")
    print(f"wrote {gallery / 'evolve_cumulus.gif'} ({len(ims)} frames) and evolve_cumulus_frames.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
