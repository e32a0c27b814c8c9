"""Fits the octaves' eccentricity c (``octave_eccentricity``: octave i's
phase has g scaled by c^i) against Mitsuba 3's full multiple scattering of
the cloud phases (issue 15, item 2: "N, a, b, c ... fitted, not copied").

    .venv/bin/python bench/octave_phase_fit.py [--camera on|off] [--grid 0 0.25 0.5 ...]

bench/octave_fit.py fits N, a and b on isotropic references, where c does
nothing. Here N, a and b stay the model's fitted values and c runs over a
grid on the validation set's anisotropic cases (bench/ms_validation.py: the
demo cloud front- and back-lit, dual HG and Mie, its cached references at
80x45, 256 spp; cumulo at 4x4 rays per pixel). Cost per c: Σ (log mean
ratio)² + L1², the same as octave_fit.py's.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import ms_validation as mv  # noqa: E402
import octave_fit as of  # noqa: E402

CASES = [("demo", l, p, 1.0) for p in ("dual", "mie") for l in ("front", "back")]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--camera", choices=("on", "off"), default="off", help="octave_camera (default off: the default)")
    ap.add_argument("--grid", type=float, nargs="+", default=[0.0, 0.25, 0.5, 0.65, 0.8, 0.9, 1.0])
    ap.add_argument("--res", type=int, nargs=2, default=[80, 45])
    ap.add_argument("--spp", type=int, default=256)
    a = ap.parse_args(argv)
    res = tuple(a.res)
    refs = {c: mv.reference(c, res, a.spp)[0] for c in CASES}
    cam = a.camera == "on"
    print(f"octave_camera={cam}; per case: mean cumulo / Mitsuba / L1 (4x down)\n")
    print("| c | " + " | ".join(f"{l} {p}" for _, l, p, _ in CASES) + " | cost |")
    print("|---|" + "---|" * (len(CASES) + 1))
    best = None
    for c in a.grid:
        cost, cells = 0.0, []
        for case in CASES:
            rgb, alpha, _ = mv.cumulo_frame(case, res, "octaves", octave_camera=cam, octave_eccentricity=c)
            ratio, l1, _ = of.errors(rgb, alpha, refs[case])
            cost += np.log(ratio) ** 2 + l1 ** 2
            cells.append(f"{ratio:.3f} / {100 * l1:.1f} %")
        print(f"| {c:g} | " + " | ".join(cells) + f" | {cost:.4f} |", flush=True)
        if best is None or cost < best[0]:
            best = (cost, c)
    print(f"\n# best: c {best[1]:g} (cost {best[0]:.4f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
