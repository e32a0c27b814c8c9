"""A cloud field of >= 50 cumulus (issue 17, item 2): time and peak memory
of `cumulo model builtin:field`, as one grid and as chunks, and its look
(docs/gallery/types_field.png: from the side, below, above).

    .venv/bin/python bench/field_bench.py [--area 300,300] [--coverage 0.2] [--voxel-size V] [--no-render]

Each run is its own process (`/usr/bin/time -f %M` gives the peak RSS).
"""
import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def timed(cmd):
    p = subprocess.run(["/usr/bin/time", "-f", "TIME %e %M"] + cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(p.stderr)
    m = re.search(r"TIME ([\d.]+) (\d+)", p.stderr)
    return float(m.group(1)), int(m.group(2)) / 1024.0, p.stdout.strip(), p.stderr


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--area", default="300,300")
    ap.add_argument("--coverage", default="0.2")
    ap.add_argument("--voxel-size", default=None)
    ap.add_argument("--no-render", action="store_true")
    a = ap.parse_args()
    cumulo = [sys.executable, "-m", "cumulo"]
    out_dir = ROOT / "out" / "types"
    out_dir.mkdir(parents=True, exist_ok=True)
    common = ["--area", a.area, "--coverage", a.coverage, "--seed", "1"]
    if a.voxel_size:
        common += ["--voxel-size", a.voxel_size]
    one = out_dir / "field.vdb"
    t1, m1, msg1, log = timed(cumulo + ["model", "builtin:field", "-o", str(one)] + common)
    n = len(re.findall(r"cloud \d+/", log))
    with tempfile.TemporaryDirectory() as tmp:
        t2, m2, msg2, _ = timed(cumulo + ["model", "builtin:field", "-o", f"{tmp}/chunk.####.vdb", "--chunks"]
                                + common)
        chunks = len(list(Path(tmp).glob("chunk.*.vdb")))
    size_mb = one.stat().st_size / 2 ** 20
    print(f"| field of {n} cumulus, area {a.area}, coverage {a.coverage} | one grid | {t1:.1f} s | {m1:.0f} MiB "
          f"| {size_mb:.0f} MiB file; {msg1.split(': ', 1)[1]} |")
    print(f"| | {chunks} chunks | {t2:.1f} s | {m2:.0f} MiB | |")
    if not a.no_render:
        subprocess.run([sys.executable, str(HERE / "cloud_types_look.py"), "--types", "field", "--vdb-dir",
                        str(out_dir), "--width", "480"], check=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
