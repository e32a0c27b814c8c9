"""Single scattering, octaves, full multiple scattering and Mitsuba's full
multiple scattering side by side (docs/gallery/ms_full_vs_mitsuba.png), the
validation set's cases (bench/ms_validation.py, its cached Mitsuba references
at 80x45, 256 spp): the demo cloud front-lit (isotropic), the demo cloud
back-lit (dual HG, then Mie against the delta-M reference) and the kitten
cloud side-lit; cumulo's tiles at 4×4 rays per pixel; the same tone curve
x/(1+x) and gamma 2.2 for every tile.

    .venv/bin/python bench/ms_look.py [OUT.png]
"""
import os
import sys

import numpy as np
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from PIL import Image  # noqa: E402

import ms_validation as mv  # noqa: E402

CASES = [("demo", "front", "iso", 1.0), ("demo", "back", "dual", 1.0), ("demo", "back", "mie", 1.0),
         ("kitten", "side", "iso", 1.0)]
rows = []
for case in CASES:
    ref, _ = mv.reference(case, (80, 45), 256)
    tiles = [mv.cumulo_frame(case, (80, 45), mode)[0] for mode in ("none", "octaves", "full")]
    tiles.append(ref.mean(axis=0))
    rows.append(np.hstack(tiles))
img = np.vstack(rows)
img = np.clip(img / (1 + img), 0, 1) ** (1 / 2.2)
out = sys.argv[1] if len(sys.argv) > 1 else "ms_full_vs_mitsuba.png"
Image.fromarray((img * 255).astype(np.uint8)).resize((img.shape[1] * 4, img.shape[0] * 4), Image.NEAREST).save(out)
print(f"wrote {out}")
