"""Each phase function against Mitsuba 3 in single scattering (issue 15).

    .venv/bin/python bench/phase_validation.py [--res W H] [--spp N] [--json F]

For isotropic, Henyey–Greenstein (g 0.8), the dual lobe (g 0.8, g2 −0.4,
w 0.3) and the approximate Mie phase (20 µm), each side-lit (the scene of
mitsuba_compare.py: scattering angles ~100–130°) and back-lit (the light
travelling toward the camera: ~20–50°, where the forward lobes show), cumulo
(a step of ¼ voxel, near converged) against Mitsuba's ``volpath``
``max_depth=2`` with the same phase (``hg``; ``blendphase`` of two ``hg``;
``blendphase`` of ``hg`` and a ``tabphase`` Draine lobe), on
mitsuba_compare.py's analytic density. The light is a point in the sky
(``angle`` 0) in both. Prints a markdown table: mean ratio over the pixels
with alpha > 0.05 (with its Monte Carlo standard error), the per-pixel L1
over the mean radiance, Mitsuba's own per-pixel noise (relative standard
error) and the per-pixel bias RMS with that noise removed (compare()).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import mitsuba_compare as mc  # noqa: E402

PHASES = {
    "isotropic": {"phase": "isotropic"},
    "hg 0.8": {"phase": "hg", "phase_g": 0.8},
    "dual 0.8/-0.4/0.3": {"phase": "dual", "phase_g": 0.8, "phase_g2": -0.4, "phase_w": 0.3},
    "mie 20um": {"phase": "mie", "droplet_um": 20.0},
}
LIGHTS = {"side-lit": None, "back-lit": (-0.2, -0.35, 1.0)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--res", type=int, nargs=2, default=[96, 64], metavar=("W", "H"))
    ap.add_argument("--n", type=int, default=48)
    ap.add_argument("--spp", type=int, default=2048)
    ap.add_argument("--passes", type=int, default=4)
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    mc.prepare_env()
    rows = []
    print("| phase | lighting | mean cumulo / Mitsuba | ± (MC s.e.) | per-pixel L1 / mean | Mitsuba noise per pixel "
          "| bias RMS (noise removed) | Mitsuba s |")
    print("|---|---|---|---|---|---|---|---|")
    for pname, phase in PHASES.items():
        for lname, light in LIGHTS.items():
            r = mc.run(res=tuple(a.res), n=a.n, spp=a.spp, passes=a.passes, K=4.0, steps=(0.25,), phase=phase,
                       light=light)
            r.pop("_images")
            x = r["results"][0]
            row = {"phase": pname, "lighting": lname, "ratio": x["ratio"], "ratio_se": x["ratio_se"],
                   "l1": x["abs_over_mean"], "noise": x["noise_mean"],
                   "bias_rms": x["bias_rms"], "mitsuba_s": r["mitsuba"]["total_s"]}
            rows.append(row)
            print(f"| {pname} | {lname} | {x['ratio']:.4f} | {x['ratio_se']:.4f} | {100 * x['abs_over_mean']:.2f} % | "
                  f"{100 * x['noise_mean']:.2f} % | {100 * x['bias_rms']:.2f} % | {r['mitsuba']['total_s']:.1f} |",
                  flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
