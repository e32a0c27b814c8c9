"""Single scattering, the two octave models and Mitsuba's full multiple
scattering side by side (docs/gallery/ms_octaves_vs_mitsuba.png): single |
octaves of the light (the default) | octaves with octave_camera | Mitsuba;
the demo cloud front-lit (top) and back-lit (bottom), 80x45 each (Mitsuba's cached references of
bench/octave_fit.py, 256 spp), the same tone curve x/(1+x), gamma 2.2.

    .venv/bin/python bench/octave_look.py [OUT.png]
"""
import sys

import numpy as np
sys.path.insert(0, __import__("os").path.dirname(__import__("os").path.abspath(__file__)))
from PIL import Image  # noqa: E402

import octave_fit as of  # noqa: E402

rows = []
for n in ["front", "back"]:
    ref = np.load(of.RESULTS / f"ms_ref_{n}_80x45_256.npy").mean(axis=0)
    tiles = []
    for st in [{"multiple_scattering": "none"}, {"multiple_scattering": "octaves"},
               {"multiple_scattering": "octaves", "octave_camera": True}]:
        rgb, alpha, _, _ = of.cumulo_frame(n, (80, 45), st)
        tiles.append(rgb)
    tiles.append(ref)
    rows.append(np.hstack(tiles))
img = np.vstack(rows)
img = np.clip(img / (1 + img), 0, 1) ** (1 / 2.2)   # a simple tone curve, the same for all
Image.fromarray((img * 255).astype(np.uint8)).resize((img.shape[1] * 4, img.shape[0] * 4), Image.NEAREST).save(sys.argv[1] if len(sys.argv) > 1 else "ms_octaves_vs_mitsuba.png")
