"""What dsm_lookup_spacing changes: cumulo against the bench's converged
reference (render_bench.py's cloud, camera and sun; run render_bench.py
once first to model bench/results/cloud_310.vdb).

    .venv/bin/python bench/lookup_spacing.py 480x270 sun    # one sun, spacings 0..2
    .venv/bin/python bench/lookup_spacing.py 480x270 prod   # the 9-light production frame at 0 and 0.5,
                                                            # each light's pass, against a fine frame

Errors as render_bench.py's (luminance over the reference's pixels): mean
ratio | per-pixel L1 | p95; the march's seconds and lookups from the log.
"""
from __future__ import annotations

import os
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import render_bench as rb  # noqa: E402
from cumulo import comp, io  # noqa: E402

VDB = os.path.join(rb.RESULTS, "cloud_310.vdb")
PROD_LIGHTS = ["key", "fill", "rim"] + [f"int{i}" for i in range(1, 7)]


def light_pass(path, name):
    im = comp.read_flat(path)
    ch = list(im.channels)
    return sum(im.array[..., ch.index(f"{name}.{c}")].astype(np.float64) for c in "RGB")


def production(b, info, w, h, tmp, settings, fine=False, name="p"):
    lights = rb.production_lights(info)
    if fine:  # box voxels of 0.1, frustum maps at the reference's resolution
        lights = [l.replace('box_voxel_size="0.3"', 'box_voxel_size="0.1"') if 'type="point"' in l
                  else l.replace("intensity=", rb.REF_LIGHT + " intensity=") for l in lights]
    x, o = os.path.join(tmp, name + ".xml"), os.path.join(tmp, name + ".exr")
    rb.scene_xml(x, VDB, o, w, h, lights, settings=settings)
    _, p = rb.run(rb.CUMULO + ["render", x])
    return o, p.stderr


def main() -> int:
    w, h = (int(v) for v in sys.argv[1].split("x"))
    mode = sys.argv[2] if len(sys.argv) > 2 else "sun"
    info = io.info(VDB, grid="density")[0]
    tmp = tempfile.mkdtemp(prefix="cumulo_spacing_")
    b = rb.Bench(VDB, tmp, info["voxel_size"][0])
    if mode == "sun":
        _, ref = b.reference(w, h)
        rr, ra = rb.read_rgba(ref)
        for sp in ["0", "0.5", "1", "1.5", "2"]:
            _, o, log = b.cumulo(w, h, "", f'dsm_lookup_spacing="{sp}"')
            ms, _, lk = rb.march_stats(log)
            print(f"sun {w}x{h} spacing {sp}: {rb.err_cells(rb.errors(rb.read_rgba(o)[0], rr, ra))} "
                  f"march {ms:.2f} s, {lk:,} lookups", flush=True)
        return 0
    ref, _ = production(b, info, w, h, tmp, rb.REF_SETTINGS + ' dsm_lookup_spacing="0"', fine=True, name="ref")
    rr, ra = rb.read_rgba(ref)
    base = None
    for sp in ["0", "0.5"]:
        o, log = production(b, info, w, h, tmp, f'dsm_lookup_spacing="{sp}"', name="p" + sp)
        ms, _, lk = rb.march_stats(log)
        print(f"production {w}x{h} spacing {sp}: {rb.err_cells(rb.errors(rb.read_rgba(o)[0], rr, ra))} "
              f"march {ms:.2f} s, {lk:,} lookups", flush=True)
        base = base or o
        for n in PROD_LIGHTS:
            p, r0, b0 = light_pass(o, n), light_pass(ref, n), light_pass(base, n)
            if r0.sum() <= 0 or p.sum() <= 0:
                print(f"   {n}: nothing the camera sees (fine sum {r0.sum():.3g}, this {p.sum():.3g})")
                continue
            print(f"   {n}: against the fine frame L1 {np.abs(p - r0).sum() / r0.sum() * 100:.2f} %, mean "
                  f"{p.sum() / r0.sum():.4f}; against spacing 0 L1 {np.abs(p - b0).sum() / b0.sum() * 100:.3f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
