"""``cumulo demo``: the README's main job — model the built-in cloud and
render it with key, fill and rim lights (thesis Fig. 5.2) to EXR and PNG."""
from __future__ import annotations

import os
import sys

from .. import io, model
from .. import render as rn
from . import info as info_cmd
from .render import progress_bar


def add_parser(sub):
    p = sub.add_parser("demo", help="model and render the built-in demo cloud into OUT/")
    p.add_argument("--out", default="out", help="output folder (default: out)")
    p.add_argument("--voxels-across", type=float, default=200.0)
    p.add_argument("--width", type=int, default=960)
    p.add_argument("--height", type=int, default=540)
    p.set_defaults(run=run)


def demo_scene(vdb: str, width: int, height: int) -> rn.Scene:
    """The demo cloud (about 13 × 8 × 10 units, base near y = −2) with the
    thesis's three exterior lights: a warm sun key, a dim blue sky fill and a
    peach rim light behind the cloud. Rendered with the defaults, full
    multiple scattering and a dual-lobe cloud phase: a real cloud scatters
    its light ~5 times over, so the lights are ~1/3 of the thesis's
    single-scattering intensities (0.85, 0.25, 0.45)."""
    return rn.Scene(
        volume=vdb,
        camera=rn.Camera(position=(0.0, 3.5, 24.0), aim=(0.0, 2.2, 0.0), fov=40.0, width=width, height=height),
        lights=[
            rn.Light("key", direction=(-0.5, -0.7, -0.4), color=(1.0, 0.95, 0.82), intensity=0.3),
            rn.Light("fill", direction=(0.6, -0.2, -0.5), color=(0.55, 0.65, 1.0), intensity=0.07),
            rn.Light("rim", direction=(0.2, -0.3, 1.0), color=(1.0, 0.82, 0.68), intensity=0.12),
        ],
        settings=rn.RenderSettings(K=8.0, step=1.0, background=(0.22, 0.38, 0.65)),
    )


def run(args) -> int:
    os.makedirs(args.out, exist_ok=True)
    s = model.preset("thesis")
    s.voxels_across = args.voxels_across
    cloud = model.build(model.default_source(), s,
                        progress=lambda m: print(f"cumulo demo: {m}", file=sys.stderr))
    vdb = os.path.join(args.out, "demo.vdb")
    io.write_vdb(vdb, cloud.grids())
    print(f"wrote {vdb}")
    for d in io.info(vdb, grid="density"):
        print(info_cmd.format_grid(d))
    scene = demo_scene(vdb, args.width, args.height)
    scene.exr = os.path.join(args.out, "demo.exr")
    scene.png = os.path.join(args.out, "demo.png")
    update, close = progress_bar(False)
    try:
        result = rn.render(scene, progress=update, log=lambda m: print(f"cumulo demo: {m}", file=sys.stderr))
    finally:
        close()
    for path in rn.write_outputs(result, exr=scene.exr, png=scene.png):
        print(f"wrote {path}")
    return 0
