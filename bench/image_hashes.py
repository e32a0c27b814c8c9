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
    lights = rb.production_lights(info)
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
