"""Renderer benchmark, side by side with Debian's vdb_render in one run.

    .venv/bin/python bench/render_bench.py [--across 304] [--res 1920x1080] [--accuracy]

1. Models the reference cloud (built-in sphere cluster, thesis preset) at
   `--across` voxels across (304 gives ~13 M active voxels) into
   bench/results/ (reused when present).
2. Renders it at HD with one distant light (extinction K = 8 per world unit)
   with vdb_render at its defaults and with `cumulo render` at its defaults,
   each timed as a whole command (read, shadows, march, write).
3. Renders a converged cumulo reference (step 1/4 voxel, DSM step 1/4 voxel,
   a 1024²×512 frustum) and reports how far the default render is from it.
4. With `--accuracy`: the same frame at other DSM resolutions, DSM steps
   and march steps, each against the reference (what buys accuracy).
5. A production frame: 3 frustum-DSM lights and 6 interior box-DSM point
   lights with per-light passes, cold (DSMs built) and warm (DSMs read from
   the cache), and with 1 and 2 threads.
Prints Markdown for BENCHMARKS.md.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
RESULTS = os.path.join(HERE, "results")
CUMULO = [sys.executable, "-m", "cumulo"]

CAMERA = dict(position="0 3.5 24", aim="0 2.2 0", fov="40")
LIGHT_DIR = (-0.5, -0.7, -0.4)  # the way the light travels


def run(cmd, **kw):
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, **kw)
    dt = time.perf_counter() - t
    if p.returncode != 0:
        sys.stderr.write(p.stdout + p.stderr)
        raise SystemExit(f"failed: {' '.join(cmd)}")
    return dt, p


def scene_xml(path, vdb, out, w, h, lights, settings=""):
    body = "\n".join(lights)
    with open(path, "w") as f:
        f.write(f"""<render>
  <volume file="{vdb}" grid="density"/>
  <settings K="8" {settings}/>
  <camera position="{CAMERA['position']}" aim="{CAMERA['aim']}" fov="{CAMERA['fov']}" width="{w}" height="{h}"/>
{body}
  <output exr="{out}"/>
</render>
""")


def key_light(extra=""):
    d = " ".join(str(v) for v in LIGHT_DIR)
    return f'  <light name="key" type="distant" direction="{d}" color="1 1 1" intensity="1" {extra}/>'


def read_exr(path):
    from cumulo import _imageio
    img = _imageio.read_image(path, False)
    return np.array(img.array), list(img.channels)


# (label, DSM resolution, dsm_step, step): the default first.
ACCURACY = [("256³ (default)", None, None, None), ("256³", "256 256 256", "0.5", None),
            ("384³", "384 384 384", "1", None), ("512³", "512 512 512", "1", None),
            ("256³ (default)", None, None, "2"), ("384³", "384 384 384", "1", "2"),
            ("512³", "512 512 512", "1", "4")]


def compare(out, ref):
    """Mean luminance ratio over the reference's covered pixels, the
    per-pixel relative error and the largest alpha difference."""
    A, ch = read_exr(out)
    B, _ = read_exr(ref)
    cov = B[..., ch.index("A")] > 0.05
    lum = lambda X: X[..., :3].mean(axis=-1)
    ratio = lum(A)[cov].mean() / lum(B)[cov].mean()
    rel = np.abs(lum(A)[cov] - lum(B)[cov]) / np.maximum(lum(B)[cov], 1e-3)
    return ratio, rel, np.abs(A[..., 3] - B[..., 3]).max()


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--across", type=float, default=304)
    ap.add_argument("--res", default="1920x1080")
    ap.add_argument("--skip-production", action="store_true")
    ap.add_argument("--accuracy", action="store_true", help="also the DSM resolution / step table")
    a = ap.parse_args()
    w, h = (int(v) for v in a.res.split("x"))
    os.makedirs(RESULTS, exist_ok=True)
    vdb = os.path.join(RESULTS, f"cloud_{int(a.across)}.vdb")
    if not os.path.exists(vdb):
        xml = os.path.join(RESULTS, "model.xml")
        with open(xml, "w") as f:
            f.write(f'<model preset="thesis" voxels_across="{a.across}"/>\n')
        dt, _ = run(CUMULO + ["model", "builtin:cloud", "-o", vdb, "--settings", xml])
        print(f"# modelled {vdb} in {dt:.1f} s", file=sys.stderr)
    from cumulo import io
    info = io.info(vdb, grid="density")[0]
    nvox = info["active_voxels"]
    tmp = tempfile.mkdtemp(prefix="cumulo_bench_")
    try:
        # --- vdb_render at its defaults (step 1 voxel, shadow step 3 voxels) ----
        ld = ",".join(str(-v) for v in LIGHT_DIR)  # vdb_render: direction toward the light
        vr_png = os.path.join(tmp, "vdb_render.png")
        vr_cmd = ["vdb_render", vdb, vr_png, "-name", "density", "-res", f"{w}x{h}",
                  "-translate", CAMERA["position"].replace(" ", ","), "-lookat", CAMERA["aim"].replace(" ", ","),
                  "-fov", CAMERA["fov"], "-absorb", "0,0,0", "-scatter", "8,8,8", "-light", f"{ld},1,1,1"]
        t_vr, _ = run(vr_cmd)
        # The same at 16x9: what each command costs before and after its
        # pixels (start-up, reading the grid, shadows, writing), so the
        # per-pixel work can be compared apart from it.
        tiny_cmd = list(vr_cmd)
        tiny_cmd[tiny_cmd.index("-res") + 1] = "16x9"
        t_vr_tiny, _ = run(tiny_cmd)
        # --- cumulo at its defaults -------------------------------------------------
        xml = os.path.join(tmp, "one.xml")
        out = os.path.join(tmp, "one.exr")
        scene_xml(xml, vdb, out, w, h, [key_light()])
        t_cu, p = run(CUMULO + ["render", xml, "--quiet"])
        log = p.stderr
        tiny_xml = os.path.join(tmp, "tiny.xml")
        scene_xml(tiny_xml, vdb, os.path.join(tmp, "tiny.exr"), 16, 9, [key_light()])
        t_cu_tiny, _ = run(CUMULO + ["render", tiny_xml, "--quiet"])
        # --- converged reference --------------------------------------------------
        ref_xml = os.path.join(tmp, "ref.xml")
        ref = os.path.join(tmp, "ref.exr")
        scene_xml(ref_xml, vdb, ref, w, h, [key_light('resolution="1024 1024 512"')],
                  settings='step="0.25" dsm_step="0.25" half="false"')
        t_ref, _ = run(CUMULO + ["render", ref_xml, "--quiet"])
        ratio, rel, alpha_err = compare(out, ref)
        # lookups per second per core, from the render's own log line
        import re
        m = re.search(r"rendered \S+ in ([0-9.]+) s on (\d+) threads: ([0-9,]+) density \+ ([0-9,]+) DSM", log)
        march_s, threads = float(m.group(1)), int(m.group(2))
        lookups = int(m.group(3).replace(",", "")) + int(m.group(4).replace(",", ""))
        dsm_s = sum(float(x) for x in re.findall(r"DSM built in ([0-9.]+) s", log))
        print(f"## One distant light, {w}x{h}, cloud of {nvox:,} active voxels (voxel {info['voxel_size'][0]:.4g})\n")
        print("| renderer | settings | wall (whole command) |")
        print("|---|---|---|")
        print(f"| vdb_render | defaults: step 1 voxel, shadow step 3 voxels | {t_vr:.2f} s |")
        print(f"| cumulo render | defaults: step 1 voxel, DSM 256³ frustum, DSM step 1 voxel | {t_cu:.2f} s |")
        print(f"| cumulo render | converged reference: step ¼ voxel, DSM 1024²×512, DSM step ¼ voxel | {t_ref:.2f} s |")
        print()
        print(f"| vdb_render | the same at 16x9 (start-up, read, write) | {t_vr_tiny:.2f} s |")
        print(f"| cumulo render | the same at 16x9 (start-up, read, DSM, write) | {t_cu_tiny:.2f} s |")
        print()
        print(f"- speed-up over vdb_render at its defaults: **{t_vr / t_cu:.1f}×** (same grid, resolution, one distant light, one run)")
        print(f"- per-pixel work (HD minus 16x9): vdb_render {t_vr - t_vr_tiny:.2f} s, cumulo {t_cu - t_cu_tiny:.2f} s: "
              f"**{(t_vr - t_vr_tiny) / max(t_cu - t_cu_tiny, 1e-3):.1f}×**")
        print(f"- cumulo default vs converged: mean luminance ratio {ratio:.4f}, per-pixel |Δ|/ref mean "
              f"{rel.mean() * 100:.2f} %, 95th pct {np.percentile(rel, 95) * 100:.2f} %, max |ΔA| {alpha_err:.2e}")
        print(f"- cumulo phases: DSM build {dsm_s:.2f} s, march {march_s:.2f} s on {threads} threads; "
              f"{lookups:,} trilinear lookups in the march = "
              f"{lookups / march_s / threads / 1e6:.1f} M lookups/s per core")
        print()
        if a.accuracy:
            print("| DSM resolution | DSM step | march step | wall | mean ratio | per-pixel mean / p95 |")
            print("|---|---|---|---|---|---|")
            for i, (label, res, dsm_step, step) in enumerate(ACCURACY):
                x, o = os.path.join(tmp, f"acc{i}.xml"), os.path.join(tmp, f"acc{i}.exr")
                extra = f'resolution="{res}"' if res else ""
                st = " ".join(f'{k}="{v}"' for k, v in (("dsm_step", dsm_step), ("step", step)) if v)
                scene_xml(x, vdb, o, w, h, [key_light(extra)], settings=st)
                t_a = min(run(CUMULO + ["render", x, "--quiet"])[0] for _ in range(2))
                r_a, rel_a, _ = compare(o, ref)
                print(f"| {label} | {dsm_step or '1'} voxel | {step or '1'} voxel | {t_a:.2f} s | {r_a:.4f} | "
                      f"{rel_a.mean() * 100:.2f} % / {np.percentile(rel_a, 95) * 100:.2f} % |")
            print()
        if a.skip_production:
            return 0
        # --- production frame --------------------------------------------------------
        lo, hi = info["world_bbox"]
        c = [0.5 * (l + u) for l, u in zip(lo, hi)]
        ext = [u - l for l, u in zip(lo, hi)]
        lights = [key_light(),
                  '  <light name="fill" type="distant" direction="0.6 -0.2 -0.5" color="0.55 0.65 1" intensity="0.25"/>',
                  '  <light name="rim" type="distant" direction="0.2 -0.3 1" color="1 0.82 0.68" intensity="0.45"/>']
        rng = np.random.default_rng(3)
        for i in range(6):
            p = [c[k] + (rng.random() - 0.5) * 0.5 * ext[k] for k in range(3)]
            p[1] = lo[1] + 0.35 * ext[1]
            lights.append(f'  <light name="int{i + 1}" type="point" position="{p[0]:.3f} {p[1]:.3f} {p[2]:.3f}" '
                          f'color="1 0.9 0.8" intensity="0.15" decay="none" dsm_k="24" shadow="box" box_voxel_size="0.3"/>')
        prod = os.path.join(tmp, "prod.xml")
        cache = os.path.join(tmp, "cache")
        scene_xml(prod, vdb, os.path.join(tmp, "prod.exr"), w, h, lights, settings=f'dsm_cache="{cache}"')
        t_cold, p_cold = run(CUMULO + ["render", prod, "--quiet"])
        t_warm, p_warm = run(CUMULO + ["render", prod, "--quiet"])
        t_1, _ = run(CUMULO + ["--threads", "1", "render", prod, "--quiet"])
        shutil.rmtree(cache)
        t_cold1, _ = run(CUMULO + ["--threads", "1", "render", prod, "--quiet"])
        shutil.rmtree(cache)
        t_cold2, _ = run(CUMULO + ["--threads", "2", "render", prod, "--quiet"])
        assert p_warm.stderr.count("read from cache") == 9, p_warm.stderr
        print(f"## Production frame: 3 frustum-DSM lights + 6 interior box-DSM lights, {w}x{h}, per-light passes\n")
        print("| run | threads | wall (whole command) |")
        print("|---|---|---|")
        print(f"| cold (9 DSMs built) | 2 | {t_cold:.2f} s |")
        print(f"| warm (9 DSMs read from the cache) | 2 | {t_warm:.2f} s |")
        print(f"| warm | 1 | {t_1:.2f} s |")
        print(f"| cold | 1 | {t_cold1:.2f} s |")
        print(f"| cold | 2 | {t_cold2:.2f} s |")
        print()
        print(f"- 2 threads vs 1: warm {t_1 / t_warm:.2f}×, cold {t_cold1 / t_cold2:.2f}×")
        print("\n```\n" + p_cold.stderr.strip() + "\n```")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
