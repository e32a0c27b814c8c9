"""The environment light's look (docs/gallery/env_sun_sky.png and
docs/gallery/env_vs_mitsuba.png).

    .venv/bin/python bench/env_look.py [OUT_DIR]

1. The demo cloud (out/demo.vdb, `make demo`) at the defaults (full multiple
   scattering, dual phase) under the demo's key light alone, under
   cumulo's procedural sky alone (``Light(type="environment")``, 16
   samples), under both, and under both over a sandy ground (albedo 0.5 /
   0.45 / 0.35, half a unit below the base): 640x360 each, written through
   cumulo's PNG preview (sRGB).
2. cumulo against Mitsuba 3's ``envmap`` on the validation set's sun-and-sky
   map (bench/env_validation.py: the demo cloud, dual phase, full multiple
   scattering, its cached reference at 80x45, 256 spp): the same tone curve
   x/(1+x) and gamma 2.2 for both tiles, upscaled 4x.
"""
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from PIL import Image  # noqa: E402

import env_validation as ev  # noqa: E402

out = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE.parent / "docs" / "gallery"
out.mkdir(parents=True, exist_ok=True)

from cumulo import render as rn  # noqa: E402

ROOT = HERE.parent
key = rn.Light("key", direction=(-0.5, -0.7, -0.4), color=(1.0, 0.95, 0.82), intensity=0.3)
sky = rn.Light("sky", type="environment", samples=16)
cam = rn.Camera(position=(0, 3.5, 24), aim=(0, 2.2, 0), fov=40, width=640, height=360)
tiles = []
GROUND = dict(ground=True, ground_height=-2.5, ground_albedo=(0.5, 0.45, 0.35))
for name, lights, extra in (("key", [key], {}), ("sky", [sky], {}), ("key_sky", [key, sky], {}),
                            ("key_sky_ground", [key, sky], GROUND)):
    scene = rn.Scene(volume=str(ROOT / "out" / "demo.vdb"), camera=cam, lights=lights,
                     settings=rn.RenderSettings(K=8.0, dsm_cache=str(ROOT / "out" / "dsm_cache"),
                                                background=(0.0, 0.0, 0.0), **extra))
    r = rn.render(scene, log=lambda m: print(m, file=sys.stderr))
    png = out / f"env_{name}.png"
    rn.write_outputs(r, png=str(png))
    tiles.append(np.asarray(Image.open(png).convert("RGB")))
    png.unlink()
Image.fromarray(np.hstack(tiles)).save(out / "env_sun_sky.png")
print(f"wrote {out / 'env_sun_sky.png'}")

case = ("demo", "sun", "dual")
ref, _ = ev.reference(case, (80, 45), 256, -1)
rgb, _, _ = ev.cumulo_frame(case, (80, 45), "full", 16)
img = np.hstack([rgb, ref.mean(axis=0)])
img = np.clip(img / (1 + img), 0, 1) ** (1 / 2.2)
Image.fromarray((img * 255).astype(np.uint8)).resize((img.shape[1] * 4, img.shape[0] * 4), Image.NEAREST).save(
    out / "env_vs_mitsuba.png")
print(f"wrote {out / 'env_vs_mitsuba.png'}")
