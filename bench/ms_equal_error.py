"""Full multiple scattering against Mitsuba 3 at equal error, at a frame
size where the comparison means something (at the validation set's 80x45
cumulo's cost is its photon trace, which does not depend on the frame size,
while Mitsuba's grows with the pixels).

    .venv/bin/python bench/ms_equal_error.py [--case demo:front:dual:1] [--res 320 180] [--spp 32]

For the case: Mitsuba's error at the reference's 256 spp and the spp at which
it equals cumulo's (bench/ms_validation.py, 80x45: its error falls as
1/sqrt(spp)); then Mitsuba's time per spp at --res (one render of --spp, the
JIT compilation timed apart by a 1-spp warm-up) and cumulo's whole cold frame
at --res (photon trace, DSM, march; no cache). The speed-up is Mitsuba's time
for that many spp over cumulo's.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import mitsuba_compare as mc  # noqa: E402
import ms_validation as mv  # noqa: E402
import octave_fit as of  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default="demo:front:dual:1")
    ap.add_argument("--res", type=int, nargs=2, default=[320, 180])
    ap.add_argument("--spp", type=int, default=32)
    a = ap.parse_args(argv)
    c, l, p, al = a.case.split(":")
    case = (c, l, p, float(al))
    small = (80, 45)
    ref, _ = mv.reference(case, small, 256)
    rgb, alpha, _ = mv.cumulo_frame(case, small, "full")
    ratio, l1, noise = of.errors(rgb, alpha, ref)
    own = float(np.sqrt(max(l1 ** 2 - noise ** 2, (0.25 * l1) ** 2)))
    spp_eq = 256 * (noise / own) ** 2
    print(f"{case}: cumulo L1 {100 * l1:.1f} % against Mitsuba 256 spp (its noise {100 * noise:.1f} %): cumulo's own "
          f"error {100 * own:.1f} %, Mitsuba's at {spp_eq:.0f} spp")
    res = tuple(a.res)
    _, _, secs = mv.cumulo_frame(case, res, "full", ss=1)
    print(f"cumulo full, cold, {res[0]}x{res[1]}: {secs:.2f} s (whole frame)")
    mc.prepare_env()
    mi, _ = mc.setup_mitsuba()
    vdb, cam, K = mv.cloud(c)
    rho, vs, origin = of.dense(vdb)
    scene = mc.mitsuba_scene(mi, rho, vs, res, K, -1, origin=origin, camera=cam, light=mv.LIGHTINGS[l],
                             phase=mv.PHASES[p], albedo=float(al))
    mi.render(scene, spp=1, seed=99)   # JIT
    t0 = time.perf_counter()
    mi.render(scene, spp=a.spp, seed=1)
    ms = time.perf_counter() - t0
    per = ms / a.spp
    print(f"Mitsuba volpath max_depth=-1, {res[0]}x{res[1]}: {a.spp} spp in {ms:.1f} s ({per:.2f} s/spp)")
    print(f"at equal error: Mitsuba {spp_eq:.0f} spp = {per * spp_eq:.0f} s, cumulo {secs:.2f} s: "
          f"{per * spp_eq / secs:.0f}x")
    hd = 1920 * 1080 / (res[0] * res[1])
    print(f"(HD by pixels: Mitsuba ~{per * spp_eq * hd:.0f} s for {spp_eq:.0f} spp)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
