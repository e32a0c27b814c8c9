"""What full multiple scattering costs: one-light HD frames rendered
alternately single-scattered and with ``multiple_scattering="full"``, cold
(an empty cache folder: the DSM, and for full the photon-traced source, are
built) and warm (the same folder again: both read back, as every frame after
the first of a shot whose cloud and light do not change). The whole
``render()`` time (maps, source, march), REPEAT rounds, medians.

    .venv/bin/python bench/ms_cost.py [--cloud bench|demo] [--repeat 3] [--width 1920] [--voxels 4 3]

``bench``: bench/results/cloud_310.vdb (render_bench.py's 13.9 M-voxel cloud,
its camera, sun and K); ``demo``: out/demo.vdb with the validation set's
camera, front sun and K (bench/ms_validation.py).
"""
from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import render_bench as rb  # noqa: E402


def scene_parts(cloud: str, w: int):
    from cumulo import render as rn
    if cloud == "bench":
        vdb = os.path.join(rb.RESULTS, "cloud_310.vdb")
        if not os.path.exists(vdb):
            raise SystemExit("run bench/render_bench.py first (it makes bench/results/cloud_310.vdb)")
        cam = rn.Camera(position=tuple(rb.CAMERA["position"]), aim=tuple(rb.CAMERA["aim"]), fov=rb.CAMERA["fov"],
                        width=w, height=w * 9 // 16)
        return vdb, cam, rn.Light("key", direction=tuple(rb.LIGHT_DIR), color=tuple(rb.LIGHT_COLOR)), rb.K
    import ms_validation as mv
    vdb, (pos, aim, fov), K = mv.cloud("demo")
    cam = rn.Camera(position=pos, aim=aim, fov=fov, width=w, height=w * 9 // 16)
    return str(vdb), cam, rn.Light("sun", direction=mv.LIGHTINGS["front"]), K


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cloud", choices=("bench", "demo"), default="bench")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--width", type=int, default=1920)
    ap.add_argument("--phase", default="dual", help="the phase of both (default: the default, dual)")
    ap.add_argument("--voxels", type=int, nargs="*", default=[],
                    help="full at each of these ms_voxel sizes, alternated in the same rounds (default: the default)")
    a = ap.parse_args(argv)
    from cumulo import render as rn
    vdb, cam, sun, K = scene_parts(a.cloud, a.width)
    runs = [("none", None)] + [("full", v) for v in (a.voxels or [None])]
    name = {r: r[0] if r[1] is None else f"{r[0]}@{r[1]}" for r in runs}
    times = {(r, t): [] for r in runs for t in ("cold", "warm")}
    # The process's CPU seconds too (every thread's): a VM's neighbours move
    # wall-clock seconds by ±20 % from one frame to the next, CPU much less.
    cpu = {(r, t): [] for r in runs for t in ("cold", "warm")}
    march = {r: [] for r in runs}
    for _ in range(a.repeat):
        for run in runs:
            mode, voxel = run
            cache = tempfile.mkdtemp(prefix="ms_cost_")
            extra = {} if voxel is None else {"ms_voxel": voxel}
            try:
                for temp in ("cold", "warm"):
                    st = rn.RenderSettings(K=K, multiple_scattering=mode, dsm_cache=cache, phase=a.phase, **extra)
                    import time
                    t0, c0 = time.perf_counter(), time.process_time()
                    r = rn.render(rn.Scene(volume=vdb, camera=cam, lights=[sun], settings=st))
                    times[(run, temp)].append(time.perf_counter() - t0)
                    cpu[(run, temp)].append(time.process_time() - c0)
                    if temp == "warm":
                        march[run].append(r.stats.seconds)
                    if temp == "cold" and mode == "full":
                        print("# " + " | ".join(line for line in r.log if "source" in line), flush=True)
            finally:
                shutil.rmtree(cache, ignore_errors=True)
    med = {k: statistics.median(v) for k, v in times.items()}
    cmed = {k: statistics.median(v) for k, v in cpu.items()}
    for k, v in times.items():
        print(f"{name[k[0]]:>7} {k[1]}: {med[k]:.2f} s ({', '.join(f'{t:.2f}' for t in v)}); "
              f"CPU {cmed[k]:.2f} s")
    single = runs[0]
    for run in runs[1:]:
        print(f"{name[run]}: march alone: single {statistics.median(march[single]):.2f} s, "
              f"full {statistics.median(march[run]):.2f} s")
        print(f"{name[run]}: full cold / single cold: {med[(run, 'cold')] / med[(single, 'cold')]:.2f}x; "
              f"full cold / single warm: {med[(run, 'cold')] / med[(single, 'warm')]:.2f}x; "
              f"full warm / single warm: {med[(run, 'warm')] / med[(single, 'warm')]:.2f}x; CPU: cold "
              f"{cmed[(run, 'cold')] / cmed[(single, 'cold')]:.2f}x, warm {cmed[(run, 'warm')] / cmed[(single, 'warm')]:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
