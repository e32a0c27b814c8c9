"""How long the flat EXR write takes, per compression and zip level.

    .venv/bin/python bench/exr_write.py FRAME.exr [--repeat 3]

Reads a rendered frame (e.g. the production frame of bench/render_bench.py:
32 channels at HD) and writes it again with each compression, as `cumulo
render` does (cumulo._core.write_exr: OpenEXR's own thread pool, colour as
half, Z as float), printing the best of --repeat wall-clock times and the
file sizes (Markdown, for BENCHMARKS.md).
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time

from cumulo import _core
from cumulo import comp

CASES = [("zip", 0), ("zip", 1), ("zip", 2), ("zips", 1), ("piz", 0), ("dwaa", 0), ("none", 0)]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("frame")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    img = comp.read_flat(a.frame)
    print(f"{a.frame}: {img.width}x{img.height}, {len(img.channels)} channels, threads {_core.get_threads()}\n")
    print("| compression | zip level | write (best of %d) | size |" % a.repeat)
    print("|---|---|---|---|")
    with tempfile.TemporaryDirectory() as d:
        for comp_name, level in CASES:
            o = _core.ExrOptions()
            o.compression, o.zip_level = comp_name, level
            out = os.path.join(d, f"{comp_name}{level}.exr")
            best = None
            for _ in range(a.repeat):
                t = time.perf_counter()
                _core.write_exr(out, img, o)
                dt = time.perf_counter() - t
                best = dt if best is None else min(best, dt)
            lvl = str(level) if comp_name in ("zip", "zips") and level else ("default (4)" if comp_name in
                                                                             ("zip", "zips") else "")
            print(f"| {comp_name} | {lvl} | {best:.3f} s | {os.path.getsize(out) / 1e6:.1f} MB |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
