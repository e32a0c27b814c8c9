"""The "Kun" example shot (thesis ch. 2, Fig. 4.6): a giant fish's shadow
crossing a sea of cumulus.

A sea of cumulus clusters (built-in sphere clusters with the thesis's Cumulo
layers), a sun key light with a frustum DSM and an animated gobo — a fish
silhouette generated here, travelling across the frames — fill and rim
lights and a few interior lights; each frame is composited with
`cumulo.comp.regrade` (key warm yellow, fill dim blue, rim peach, thesis Fig.
5.2) over a sky plate into a PNG sequence, and an animated GIF preview.

    .venv/bin/python examples/kun/kun.py                       # 160x90, 3 frames (what the tests run)
    .venv/bin/python examples/kun/kun.py --hd --frames 1-48    # 1920x1080, 48 frames
"""
from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, ROOT)

from cumulo import _core, comp, io, model  # noqa: E402
from cumulo import render as rn  # noqa: E402


def parse_range(text: str):
    a, _, b = text.partition("-")
    return list(range(int(a), int(b or a) + 1))


# ---- the sea of clouds ---------------------------------------------------------

def cluster(rng, cx, cz, size):
    """A cumulus proxy: a tall central sphere with shoulders, flat base at y = 0."""
    c = _core.SphereCluster()
    spheres = [_core.Sphere((cx, 0.55 * size, cz), 0.55 * size)]
    for _ in range(6):
        a = rng.uniform(0, 2 * math.pi)
        r = rng.uniform(0.35, 0.75) * size
        s = rng.uniform(0.28, 0.45) * size
        spheres.append(_core.Sphere((cx + r * math.cos(a), s * rng.uniform(0.5, 0.9), cz + r * math.sin(a)), s))
    c.spheres = spheres
    c.base_height = 0.0
    return c


def build_sea(path: str, voxels_across: float, seed: int = 7) -> str:
    """Five clusters along the camera's view, modelled one by one with the
    thesis preset at one voxel size and combined (OpenVDB compMax)."""
    if os.path.exists(path):
        return path
    rng = np.random.default_rng(seed)
    layout = [(-14.0, -6.0, 7.0), (-4.0, -2.0, 9.0), (7.0, -8.0, 8.0), (16.0, 0.0, 6.0), (2.0, 8.0, 6.5)]
    vs = 9.0 / voxels_across  # one voxel size for all (a 9-unit cloud gets voxels_across)
    densities = []
    for i, (x, z, size) in enumerate(layout):
        s = model.preset("thesis")
        s.voxel_size = vs
        for L in s.layers:
            L.seed += 10 * i
        cloud = model.build(cluster(rng, x, z, size), s)
        densities.append(cloud.density)
        print(f"kun: cloud {i + 1}/{len(layout)}: {cloud.density.active_voxel_count:,} voxels", file=sys.stderr)
    density = _core.merge_grids(densities, "max")   # OpenVDB's compMax: one index space, so exact
    density.name = "density"
    io.write_vdb(path, [density])
    return path


# ---- the fish gobo ----------------------------------------------------------------

def fish_alpha(w: int, h: int, cx: float, cy: float, length: float, tail_phase: float) -> np.ndarray:
    """A fish silhouette (alpha 0 = blocks the sun) on a clear field, soft edges."""
    y, x = (np.mgrid[0:h, 0:w].astype(np.float32) + 0.5)
    u = (x - cx * w) / (length * w)
    v = (y - cy * h) / (length * w)
    body = (u / 0.5) ** 2 + (v / 0.16) ** 2 < 1.0
    wag = 0.05 * math.sin(tail_phase)
    tu, tv = u - 0.45, v - wag
    tail = (tu > 0) & (tu < 0.28) & (np.abs(tv) < 0.05 + 0.7 * tu)
    fin = ((u + 0.05) / 0.12) ** 2 + ((v + 0.16) / 0.08) ** 2 < 1.0
    shape = (body | tail | fin).astype(np.float32)
    # soft edge: a few box blurs (the thesis blurred the gobo in Nuke)
    k = max(1, w // 160)
    for _ in range(3):
        shape = (np.roll(shape, k, 0) + np.roll(shape, -k, 0) + shape) / 3
        shape = (np.roll(shape, k, 1) + np.roll(shape, -k, 1) + shape) / 3
    return (1.0 - np.clip(shape, 0, 1)).astype(np.float32)


def write_gobos(folder: str, frames, size: int = 256) -> str:
    """fish.####.png: the fish swims from right to left across the frames."""
    os.makedirs(folder, exist_ok=True)
    n = max(len(frames) - 1, 1)
    for i, f in enumerate(frames):
        t = i / n
        a = fish_alpha(size, size, cx=0.85 - 0.7 * t, cy=0.5 + 0.08 * math.sin(2 * math.pi * t),
                       length=0.4, tail_phase=6.0 * t)
        img = np.dstack([a, a, a, a]).astype(np.float32)
        # an 8-bit PNG; the gobo reads its alpha
        _core.write_exr(os.path.join(folder, f"fish.{f:04d}.exr"),
                        _core.Image(np.ascontiguousarray(img), ["R", "G", "B", "A"]), _core.ExrOptions())
    return os.path.join(folder, "fish.####.exr")


def sky_plate(path: str, w: int, h: int) -> str:
    y = np.linspace(0, 1, h)[:, None, None]
    top, bottom = np.array([0.10, 0.22, 0.50]), np.array([0.62, 0.72, 0.86])
    sky = (top * (1 - y) + bottom * y) * np.ones((1, w, 1))
    img = np.concatenate([sky, np.ones((h, w, 1))], axis=-1).astype(np.float32)
    _core.write_exr(path, _core.Image(np.ascontiguousarray(img), ["R", "G", "B", "A"]), _core.ExrOptions())
    return path


# ---- the shot ------------------------------------------------------------------------

def kun_scene(vdb: str, gobo: str, w: int, h: int, frustum: int) -> rn.Scene:
    # Full multiple scattering (the defaults): the key's photons carry the
    # fish's gobo, so its shadow stays dark in the scattered light too. The
    # lights are ~1/3 of the thesis's single-scattering intensities, and
    # the thesis's interior lights stay single-scattered and dim (they stood
    # in for the multiple scattering the render now computes).
    lights = [
        rn.Light("key", direction=(-0.25, -1.0, -0.15), color=(1, 1, 1), intensity=0.25,
                 resolution=(frustum, frustum, frustum), gobo=gobo, gobo_channel="alpha"),
        rn.Light("fill", direction=(0.5, -0.35, -0.6), color=(1, 1, 1), intensity=0.08,
                 resolution=(frustum, frustum, frustum)),
        rn.Light("rim", direction=(0.1, -0.25, 1.0), color=(1, 1, 1), intensity=0.12,
                 resolution=(frustum, frustum, frustum)),
    ]
    for i, p in enumerate([(-4.0, 2.0, -2.0), (7.0, 1.8, -8.0), (-14.0, 1.8, -6.0)]):
        lights.append(rn.Light(f"interior{i + 1}", type="point", position=p, intensity=0.04, dsm_k=24.0,
                               shadow="box", box_voxel_size=0.6, multiple_scattering="none"))
    return rn.Scene(volume=vdb,
                    camera=rn.Camera(position=(0.0, 42.0, 40.0), aim=(1.0, 0.0, -3.0), fov=50.0, width=w, height=h),
                    lights=lights,
                    settings=rn.RenderSettings(K=6.0, half=True))


# Thesis Fig. 5.2: key light yellow, fill dim blue (sky), rim peach.
GRADES = {"key": ((1.0, 0.93, 0.68), 1.2), "fill": ((0.35, 0.45, 0.85), 0.9), "rim": ((1.0, 0.8, 0.7), 1.0),
          "interior1": ((1.0, 0.85, 0.7), 1.0), "interior2": ((1.0, 0.85, 0.7), 1.0),
          "interior3": ((1.0, 0.85, 0.7), 1.0)}


def run(out: str, frames, w: int, h: int, voxels_across: float, frustum: int) -> list:
    os.makedirs(out, exist_ok=True)
    vdb = build_sea(os.path.join(out, f"sea_{int(voxels_across)}.vdb"), voxels_across)
    gobo = write_gobos(os.path.join(out, "gobo"), frames)
    plate = sky_plate(os.path.join(out, f"sky_{w}x{h}.exr"), w, h)
    scene = kun_scene(vdb, gobo, w, h, frustum)
    scene.settings.dsm_cache = os.path.join(out, "dsm_cache")  # the key's DSM is built once per shot
    pngs = []
    for f in frames:
        scene.settings.frame = f
        r = rn.render(scene, log=lambda m: print(f"kun {f:04d}: {m}", file=sys.stderr))
        exr = os.path.join(out, f"kun.{f:04d}.exr")
        rn.write_outputs(r, exr=exr)
        png = os.path.join(out, f"kun_comp.{f:04d}.png")
        comp.regrade(exr, GRADES, plate=plate, png=png)
        pngs.append(png)
    from PIL import Image
    imgs = [Image.open(p).convert("P", palette=Image.ADAPTIVE) for p in pngs]
    gif = os.path.join(out, "kun.gif")
    imgs[0].save(gif + ".tmp.gif", save_all=True, append_images=imgs[1:], duration=83, loop=0)
    os.replace(gif + ".tmp.gif", gif)
    return pngs + [gif]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=os.path.join(ROOT, "out", "kun"))
    ap.add_argument("--frames", default="1-3")
    ap.add_argument("--hd", action="store_true", help="1920x1080, finer clouds and shadow maps")
    a = ap.parse_args()
    if a.hd:
        w, h, across, fr = 1920, 1080, 160.0, 384
    else:
        w, h, across, fr = 160, 90, 40.0, 96
    for p in run(a.out, parse_range(a.frames), w, h, across, fr):
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
