"""Content hashes of what a user sees, to show a refactor changes no image.

    .venv/bin/python bench/image_hashes.py OUT_DIR
    PYTHONPATH=/path/to/other/package .venv/bin/python bench/image_hashes.py OUT_DIR2   # the other side

Runs `cumulo demo` (model and render) and the bench's production frame
(bench/render_bench.py: 3 frustum + 6 box lights, HD, per-light passes, deep
output) into OUT_DIR and prints each output's hash: the grids' content hash
(a VDB file itself carries a random UUID) and `oiiotool --hash` of each
image (pixels only, deep samples included). Needs bench/results/cloud_310.vdb
(made by render_bench.py).
"""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import render_bench as rb  # noqa: E402


def image_hash(path):
    out = subprocess.run(["oiiotool", "--hash", path], capture_output=True, text=True, check=True).stdout
    return next(line.split()[-1] for line in out.splitlines() if "SHA-1" in line)


def main() -> int:
    if len(sys.argv) != 2:
        raise SystemExit(__doc__)
    out = os.path.abspath(sys.argv[1])
    os.makedirs(out, exist_ok=True)
    rb.run(rb.CUMULO + ["demo", "--out", os.path.join(out, "demo")])
    from cumulo import io
    vdb = os.path.join(rb.RESULTS, "cloud_310.vdb")
    info = io.info(vdb, grid="density")[0]
    lo, hi = info["world_bbox"]
    c = [0.5 * (a + b) for a, b in zip(lo, hi)]
    ext = [b - a for a, b in zip(lo, hi)]
    lights = [rb.key_light(),
              '  <light name="fill" type="distant" direction="0.6 -0.2 -0.5" color="0.55 0.65 1" intensity="0.25"/>',
              '  <light name="rim" type="distant" direction="0.2 -0.3 1" color="1 0.82 0.68" intensity="0.45"/>']
    rng = np.random.default_rng(3)
    for i in range(6):
        p = [c[k] + (rng.random() - 0.5) * 0.5 * ext[k] for k in range(3)]
        p[1] = lo[1] + 0.35 * ext[1]
        lights.append(f'  <light name="int{i + 1}" type="point" position="{p[0]:.3f} {p[1]:.3f} {p[2]:.3f}" '
                      f'color="1 0.9 0.8" intensity="0.15" decay="none" dsm_k="24" shadow="box" box_voxel_size="0.3"/>')
    xml = os.path.join(out, "prod.xml")
    rb.scene_xml(xml, vdb, os.path.join(out, "prod.exr"), 1920, 1080, lights)
    rb.run(rb.CUMULO + ["render", xml, "--quiet", "--deep", os.path.join(out, "prod_deep.exr")])
    grids = io.read_vdb(os.path.join(out, "demo", "demo.vdb"))
    print("| output | hash |\n|---|---|")
    for name in sorted(grids):
        print(f"| demo.vdb `{name}` (content hash) | {grids[name].content_hash():#018x} |")
    for f in ("demo/demo.exr", "demo/demo.png", "prod.exr", "prod_deep.exr"):
        print(f"| {f} | {image_hash(os.path.join(out, f))} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
