"""The cloud types' gallery (docs/gallery/types_<type>.png, three views each:
from the side near the ground, looking up from below, from above at 40°;
the field, ``--types field`` after bench/field_bench.py, from under its
bases across it instead of from below).

    .venv/bin/python bench/cloud_types_look.py [--width 480] [--types cumulus,...] [--vdb-dir DIR] [OUT_DIR]

Each type is modelled at its defaults (``cumulo model builtin:TYPE``, seed
1) unless DIR already holds TYPE.vdb, and rendered at the render defaults
(full multiple scattering, dual phase) under a sun and cumulo's procedural
sky (16 samples), K = 8 per world unit; the camera is framed on the
density's bounding box.
"""
import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

from cumulo import _core, cloudtypes, io, model  # noqa: E402
from cumulo import render as rn  # noqa: E402


def views(lo, hi, width, height):
    """Side, below and above cameras framing the box lo–hi: the nearest
    distance at which all eight corners fit the frame, with a margin."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    c = 0.5 * (lo + hi)
    corners = np.array([[(lo, hi)[(i >> a) & 1][a] for a in range(3)] for i in range(8)])
    fov = 40.0
    tx = math.tan(math.radians(0.5 * fov)) * 1.05
    ty = tx * height / width
    out = []
    for name, elev, azim in (("side", 4.0, 25.0), ("below", -30.0, 35.0), ("above", 40.0, 20.0)):
        e, a = math.radians(elev), math.radians(azim)
        back = np.array([math.sin(a) * math.cos(e), math.sin(e), math.cos(a) * math.cos(e)])
        right = np.cross([0.0, 1.0, 0.0], back)
        right /= np.linalg.norm(right)
        up = np.cross(back, right)
        rel = corners - c
        x, y, z = rel @ right, rel @ up, rel @ back
        # corner k fits at distance d when |x| ≤ tx (d − z) and |y| ≤ ty (d − z)
        d = float(np.max(np.maximum(np.abs(x) / tx, np.abs(y) / ty) + z))
        out.append((name, rn.Camera(position=tuple(c + d * back), aim=tuple(c), fov=fov,
                                    width=width, height=height)))
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("out", nargs="?", default=str(ROOT / "docs" / "gallery"))
    ap.add_argument("--width", type=int, default=480)
    ap.add_argument("--types", default=",".join(cloudtypes.TYPES))
    ap.add_argument("--vdb-dir", default=str(ROOT / "out" / "types"))
    ap.add_argument("--ms", default="full")
    a = ap.parse_args()
    out, vdbs = Path(a.out), Path(a.vdb_dir)
    out.mkdir(parents=True, exist_ok=True)
    vdbs.mkdir(parents=True, exist_ok=True)
    w, h = a.width, a.width * 9 // 16
    sun = rn.Light("sun", direction=(-0.5, -0.6, -0.35), color=(1.0, 0.95, 0.85), intensity=0.25)
    sky = rn.Light("sky", type="environment", samples=16)
    for t in a.types.split(","):
        vdb = vdbs / f"{t}.vdb"
        if not vdb.exists() and t == "field":
            sys.exit("model the field first: bench/field_bench.py writes out/types/field.vdb")
        if not vdb.exists():
            t0 = time.perf_counter()
            src, s = cloudtypes.builtin(cloudtypes.CloudShape(type=t))
            cloud = model.build(src, s)
            io.write_vdb(str(vdb), cloud.grids())
            print(f"{t}: modelled in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        dens = [g for g in _core.read_vdb(str(vdb)) if g.name == "density"][0]
        lo, hi = dens.info()["world_bbox"]
        tiles = []
        cams = views(lo, hi, w, h)
        if t == "field":
            # the sea of cumulus from under it: a camera below the bases near one
            # edge, looking across the field to the other
            y0, depth = lo[1], hi[2] - lo[2]
            cams[1] = ("ground", rn.Camera(position=(0.0, y0 - 0.03 * depth, lo[2] - 0.1 * depth),
                                           aim=(0.0, y0 + 0.03 * depth, hi[2]), fov=55, width=w, height=h))
        for name, cam in cams:
            scene = rn.Scene(volume=str(vdb), camera=cam, lights=[sun, sky],
                             settings=rn.RenderSettings(K=8.0, multiple_scattering=a.ms,
                                                        background=(0.32, 0.45, 0.68)))
            t0 = time.perf_counter()
            r = rn.render(scene)
            png = out / f"types_{t}_{name}.png"
            rn.write_outputs(r, png=str(png))
            tiles.append(np.asarray(Image.open(png).convert("RGB")))
            png.unlink()
            print(f"{t} {name}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        Image.fromarray(np.hstack(tiles)).save(out / f"types_{t}.png")
        print(f"wrote {out / f'types_{t}.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
