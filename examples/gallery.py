"""Renders the gallery of image kinds into out/gallery/ (run after `make demo`):
each light pass alone, the thesis's RGB-packed image, a gobo shadow, the
Houdini smoke of ../shared/data/vdb/gaffer_smoke.vdb, and the phase functions
side by side (phases_backlit.png: isotropic, hg, dual, mie).

    .venv/bin/python examples/gallery.py [--width 640]
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)

from cumulo import _core, color  # noqa: E402
from cumulo import render as rn  # noqa: E402
from cumulo.cli.demo import demo_scene  # noqa: E402


def save_rgb(path, rgb, alpha):
    img = _core.Image(np.ascontiguousarray(np.dstack([rgb, alpha]).astype(np.float32)), ["R", "G", "B", "A"])
    color.write_png(path, img, (0.0, 0.0, 0.0))


def fish_gobo(path, w=512, h=512):
    """A dark fish silhouette (alpha 0 = light blocked) on a clear field."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    u, v = (x - 0.45 * w) / (0.30 * w), (y - 0.5 * h) / (0.14 * h)
    body = u * u + v * v < 1.0
    tu, tv = (x - 0.80 * w) / (0.12 * w), (y - 0.5 * h) / (0.16 * h)
    tail = (tu > 0) & (np.abs(tv) < tu * 1.2) & (tu < 1.0)
    a = np.where(body | tail, 0.0, 1.0).astype(np.float32)
    img = np.dstack([a, a, a, a]).astype(np.float32)
    _core.write_exr(path, _core.Image(np.ascontiguousarray(img), ["R", "G", "B", "A"]), _core.ExrOptions())


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--out", default=os.path.join(ROOT, "out", "gallery"))
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    w, h = a.width, a.width * 9 // 16
    vdb = os.path.join(ROOT, "out", "demo.vdb")
    if not os.path.exists(vdb):
        print("run `make demo` first (needs out/demo.vdb)", file=sys.stderr)
        return 2
    # 1. light passes alone and the RGB pack (thesis Fig. 3.5: rim red, key green, fill blue)
    scene = demo_scene(vdb, w, h)
    res = rn.render(scene)
    A = res.array[..., res.channels.index("A")]
    for L in scene.lights:
        save_rgb(os.path.join(a.out, f"pass_{L.name}.png"), rn.light_pass(res, L.name), A)
    white = demo_scene(vdb, w, h)
    for L in white.lights:
        L.color = (1.0, 1.0, 1.0)
    packed = rn.rgb_pack(rn.render(white), ("rim", "key", "fill"))
    color.write_png(os.path.join(a.out, "rgb_pack.png"), packed, (0.0, 0.0, 0.0))
    # 2. a gobo on the key light: a fish shadow across the top of the cloud
    gobo = os.path.join(a.out, "fish_gobo.exr")
    fish_gobo(gobo)
    g = demo_scene(vdb, w, h)
    g.lights[0].gobo = gobo
    g.lights[0].direction = (-0.15, -1.0, -0.1)
    g.camera.position = (0.0, 14.0, 20.0)
    g.settings.background = (0.22, 0.38, 0.65)
    rn.write_outputs(rn.render(g), png=os.path.join(a.out, "gobo_fish.png"))
    # 3. Houdini smoke (half-float fog, density up to 5.7)
    smoke = rn.Scene(volume=os.path.join(ROOT, "..", "shared", "data", "vdb", "gaffer_smoke.vdb"),
                     camera=rn.Camera(position=(-8.0, 20.0, 95.0), aim=(-8.0, 17.0, 0.0), fov=45.0, width=w, height=h),
                     lights=[rn.Light("key", direction=(-0.4, -0.8, -0.45), color=(1.0, 0.96, 0.9), intensity=0.5),
                             rn.Light("fill", direction=(0.7, -0.1, -0.7), color=(0.5, 0.6, 0.9), intensity=0.15)],
                     settings=rn.RenderSettings(K=0.6, background=(0.05, 0.05, 0.07)))
    rn.write_outputs(rn.render(smoke), png=os.path.join(a.out, "gaffer_smoke.png"))
    # 4. phase functions, the demo cloud back-lit by a low sun (single
    # scattering): isotropic | hg 0.8 over dual 0.8/-0.4/0.3 | mie 20 um
    sun = rn.Light("sun", direction=(-0.25, -0.12, 1.0), color=(1.0, 0.92, 0.8), intensity=1.0)
    tiles = []
    for ph in (dict(phase="isotropic"), dict(phase="hg", phase_g=0.8),
               dict(phase="dual", phase_g=0.8, phase_g2=-0.4, phase_w=0.3), dict(phase="mie", droplet_um=20.0)):
        sc = rn.Scene(volume=vdb, camera=rn.Camera(position=(0, 3.5, 24), aim=(0, 2.2, 0), fov=40, width=w // 2,
                                                   height=h // 2),
                      lights=[sun], settings=rn.RenderSettings(K=8.0, multiple_scattering="none", **ph))
        r = rn.render(sc)
        ch = r.channels
        tiles.append(r.array[..., [ch.index("R"), ch.index("G"), ch.index("B"), ch.index("A")]])
    grid = np.vstack([np.hstack(tiles[:2]), np.hstack(tiles[2:])])
    save_rgb(os.path.join(a.out, "phases_backlit.png"), grid[..., :3], grid[..., 3])
    for f in sorted(os.listdir(a.out)):
        print(os.path.join(a.out, f))
    return 0


if __name__ == "__main__":
    sys.exit(main())
