"""Renderer benchmark: cumulo beside Debian's vdb_render and Mitsuba 3, on the same scene.

    .venv/bin/python bench/render_bench.py [--across 310] [--res 1920x1080] [--small 480x270]
        [--mitsuba-spp 1024] [--skip-equal-error] [--skip-production] [--accuracy]

1. Models the reference cloud (built-in sphere cluster, thesis preset) at
   `--across` voxels across (310 gives ~13.9 M active voxels) into
   bench/results/ (reused when present).
2. **Agreement first.** At `--small` it renders cumulo's converged reference,
   vdb_render at converged settings and (at a third of that size, the
   reference box-filtered down) Mitsuba 3's single scattering, and stops
   with an error unless each agrees with the reference: mean within 2 %,
   per-pixel L1 within 3 %. No time is printed for a peer that rendered
   another scene.
3. **Equal error.** At `--small`, a table of vdb_render and cumulo settings →
   whole-command time → error against the converged reference, and the
   speed-up at equal error (the fastest vdb_render setting whose L1 is no
   worse than cumulo's default). At `--res` (HD) the same for the settings
   that fit in minutes: defaults against defaults.
4. With `--accuracy`: cumulo's DSM resolution / DSM step / march step table
   at `--res`.
5. A production frame at `--res`: 3 frustum-DSM lights and 6 interior
   box-DSM point lights with per-light passes, cold (DSMs built) and warm
   (read from the cache), with 1 and 2 threads; lookups per second.
Prints Markdown for BENCHMARKS.md; the targets are checked here, not in tests.

The same scene in each renderer (the conversions, once)
-------------------------------------------------------
cumulo: density ρ ∈ [0, 1] from the grid, extinction K ρ per *world unit*,
albedo 1, isotropic phase normalised to 1 (the thesis's), a distant light
of colour C × intensity I travelling along `direction`, single scattering.

vdb_render (OpenVDB's `tools::VolumeRender`):
- its `-scatter`/`-absorb` multiply density × a step measured in *voxels*
  (index space), so the same medium is `-scatter s,s,s -absorb 0,0,0` with
  s = K · voxel size (K = 8, voxel 0.03065: s = 0.245). `-scatter 8` would
  be 8 per voxel = 261 per world unit, a 33× denser cloud;
- `-gain 0`: its default 0.2 scales shadow-ray extinction by 1/(1 + t·gain),
  a fake multiple scattering; 0 is single scattering, cumulo's model;
- `-light X,Y,Z,R,G,B` points *towards* the light: −direction, and C·I;
  its albedo is scatter / (scatter + absorb) = 1 and its phase is 1, as
  cumulo's isotropic phase;
- `-fov` is horizontal (its aperture is the film's width), as cumulo's;
  `-translate`/`-lookat`/`-up 0,1,0` the camera's position, aim and up; one
  ray through each pixel centre, as cumulo;
- `-cutoff c` skips densities below c and stops a ray once |T|² < c: at its
  default 0.005 that is a bias; converged is `-step 0.25 -shadowstep 0.25
  -cutoff 1e-4`. Output is EXR (RGBA), as cumulo's.

Mitsuba 3 (`volpath`, `max_depth=2`: single scattering, emitter sampling):
`heterogeneous` medium with σ_t = `gridvolume` of the same dense ρ
(cell-centred, trilinear, over the voxels' outer faces) × `scale` K, albedo
1, isotropic phase 1/(4π), so cumulo = 4π × Mitsuba; a `directional`
emitter of irradiance C·I along `direction`; a box pixel filter (Mitsuba
averages over the pixel, so cumulo's pixel centres are box-filtered 3×3
down to Mitsuba's size). See bench/mitsuba_compare.py for the set-up.

Errors, always against cumulo's converged reference (step ¼ voxel, DSM
step ¼ voxel, a 1024²×512 frustum, float EXR), on the luminance (RGB mean)
over the pixels the reference covers (alpha > 0.05): mean ratio = Σ
out / Σ ref; per-pixel L1 = Σ |out − ref| / Σ ref; p95 = 95th percentile of
|out − ref| / max(ref, 1e-3).
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import re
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

K = 8.0                                  # extinction per unit density per world unit
CAMERA = dict(position=(0.0, 3.5, 24.0), aim=(0.0, 2.2, 0.0), fov=40.0)   # fov horizontal, degrees
LIGHT_DIR = (-0.5, -0.7, -0.4)           # the way the light travels
LIGHT_COLOR = (1.0, 0.92, 0.8)           # colour × intensity (a warm sun: checks the colour conversion)

#: Agreement tolerances against the converged reference (issue 13).
AGREE_MEAN, AGREE_L1 = 0.02, 0.03
#: cumulo's converged reference.
REF_SETTINGS = 'step="0.25" dsm_step="0.25" half="false"'
REF_LIGHT = 'resolution="1024 1024 512"'
#: vdb_render's converged settings. Its bias is its shadow step's (mean
#: +4.4 % at 1 voxel, +2.3 % at ½, +1.2 % at ¼, +0.7 % at ⅛, whatever the
#: primary step: BENCHMARKS.md) and its cutoff's (at 1e-4 a shadow ray stops
#: with ~0.6 % of the light left, which it adds; 1e-8 removes that floor).
VDB_CONVERGED = dict(step=1.0, shadowstep=0.125, cutoff=1e-8)


def run(cmd, **kw):
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, **kw)
    dt = time.perf_counter() - t
    if p.returncode != 0:
        sys.stderr.write(p.stdout + p.stderr)
        raise SystemExit(f"failed: {' '.join(cmd)}")
    return dt, p


def vec(v, sep=" "):
    return sep.join(f"{x:g}" for x in v)


def scene_xml(path, vdb, out, w, h, lights, settings=""):
    # Single scattering, isotropic (the thesis's look, what vdb_render
    # computes): the renders this bench times and hashes.
    body = "\n".join(lights)
    with open(path, "w") as f:
        f.write(f"""<render>
  <volume file="{vdb}" grid="density"/>
  <settings K="{K:g}" multiple_scattering="none" phase="isotropic" {settings}/>
  <camera position="{vec(CAMERA['position'])}" aim="{vec(CAMERA['aim'])}" fov="{CAMERA['fov']:g}" width="{w}" height="{h}"/>
{body}
  <output exr="{out}"/>
</render>
""")


def key_light(extra=""):
    return (f'  <light name="key" type="distant" direction="{vec(LIGHT_DIR)}" color="{vec(LIGHT_COLOR)}" '
            f'intensity="1" {extra}/>')


def vdb_render_cmd(vdb, out, w, h, voxel_size, step=None, shadowstep=None, cutoff=None):
    """vdb_render on the same scene (module docstring: the conversions)."""
    s = K * voxel_size
    toward = vec((-v for v in LIGHT_DIR), ",")
    cmd = ["vdb_render", vdb, out, "-name", "density", "-res", f"{w}x{h}",
           "-translate", vec(CAMERA["position"], ","), "-lookat", vec(CAMERA["aim"], ","), "-up", "0,1,0",
           "-fov", f"{CAMERA['fov']:g}", "-absorb", "0,0,0", "-scatter", f"{s:.6g},{s:.6g},{s:.6g}",
           "-gain", "0", "-light", f"{toward},{vec(LIGHT_COLOR, ',')}"]
    for flag, v in (("-step", step), ("-shadowstep", shadowstep), ("-cutoff", cutoff)):
        if v is not None:
            cmd += [flag, f"{v:g}"]
    return cmd


def vdb_label(step=None, shadowstep=None, cutoff=None):
    if step is None and shadowstep is None and cutoff is None:
        return "defaults: step 1 voxel, shadow step 3, cutoff 0.005"
    return (f"step {step if step is not None else 1:g}, shadow step {shadowstep if shadowstep is not None else 3:g}, "
            f"cutoff {cutoff if cutoff is not None else 0.005:g}")


def read_rgba(path):
    """(H, W, 3) RGB and (H, W) alpha of an EXR, as float64."""
    from cumulo import _imageio
    img = _imageio.read_image(path)
    a = np.array(img.array, dtype=np.float64)
    ch = list(img.channels)
    return a[..., [ch.index(c) for c in "RGB"]], a[..., ch.index("A")]


def errors(rgb, ref_rgb, ref_alpha):
    """Mean ratio, per-pixel L1, p95 relative error and per-channel mean
    ratios against the reference, over the pixels it covers."""
    cov = ref_alpha > 0.05
    a, b = rgb[cov].mean(axis=-1), ref_rgb[cov].mean(axis=-1)
    rel = np.abs(a - b) / np.maximum(b, 1e-3)
    return {"ratio": float(a.sum() / b.sum()), "l1": float(np.abs(a - b).sum() / b.sum()),
            "p95": float(np.percentile(rel, 95)), "rel_mean": float(rel.mean()),
            "channels": [float(rgb[cov][:, c].sum() / ref_rgb[cov][:, c].sum()) for c in range(3)]}


def agrees(e):
    return abs(e["ratio"] - 1) <= AGREE_MEAN and e["l1"] <= AGREE_L1 and \
        all(abs(c - 1) <= AGREE_MEAN for c in e["channels"])


def err_cells(e):
    return f"{e['ratio']:.4f} | {e['l1'] * 100:.2f} % | {e['p95'] * 100:.2f} %"


def load_mitsuba_compare():
    spec = importlib.util.spec_from_file_location("mitsuba_compare", os.path.join(HERE, "mitsuba_compare.py"))
    mc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mc)
    return mc


def mitsuba_single_scattering(vdb, w, h, spp, passes=8):
    """Mitsuba 3's single scattering of the bench scene at w×h: (passes,
    H, W, 3) × 4π (cumulo's units), the seconds, the camera-ray mismatch."""
    mc = load_mitsuba_compare()
    mi, variant = mc.setup_mitsuba()
    from cumulo import io
    grid = io.read_vdb(vdb)["density"]
    field = io.grid_to_dense(grid)
    M = np.asarray(field.index_to_world, dtype=np.float64)
    vs = float(M[0, 0])
    if not np.allclose(M[:3, :3], vs * np.eye(3), rtol=1e-6, atol=0):
        raise SystemExit(f"{vdb}: the bench expects an axis-aligned uniform voxel transform, got {M.tolist()}")
    origin = M[:3, :3] @ np.asarray(field.origin, dtype=np.float64) + M[:3, 3]   # world centre of array [0,0,0]
    cam = (CAMERA["position"], CAMERA["aim"], CAMERA["fov"])
    t0 = time.perf_counter()
    scene = mc.mitsuba_scene(mi, field.array, vs, (w, h), K, origin=origin, camera=cam,
                             light=LIGHT_DIR, light_color=LIGHT_COLOR)
    ray_err = mc.camera_ray_mismatch(mi, scene, field.array, vs, (w, h), camera=cam)
    r = mc.render_mitsuba(mi, scene, spp, passes)
    secs = time.perf_counter() - t0
    return mc.FOUR_PI * r["passes"], secs, ray_err, variant, field.array.shape


def march_stats(log):
    """(march seconds, threads, density + DSM lookups) from a render's log line."""
    m = re.search(r"rendered \S+ in ([0-9.]+) s on (\d+) threads: ([0-9,]+) density \+ ([0-9,]+) DSM", log)
    if not m:
        raise SystemExit(f"render_bench: no 'rendered ...' line in the render's log:\n{log}")
    return float(m.group(1)), int(m.group(2)), int(m.group(3).replace(",", "")) + int(m.group(4).replace(",", ""))


def box_down(x, f):
    h, w = x.shape[0] // f, x.shape[1] // f
    return x.reshape(h, f, w, f, *x.shape[2:]).mean(axis=(1, 3))


# (label, DSM resolution, dsm_step, step): cumulo's own accuracy table, the default first.
ACCURACY = [("256³ (default)", None, None, None), ("256³", "256 256 256", "0.5", None),
            ("384³", "384 384 384", "1", None), ("512³", "512 512 512", "1", None),
            ("256³ (default)", None, None, "2"), ("384³", "384 384 384", "1", "2"),
            ("512³", "512 512 512", "1", "4")]

#: Settings in the equal-error tables: vdb_render's (step, shadowstep,
#: cutoff; None = its default) and cumulo's (label, light extra, settings).
VDB_SMALL = [dict(), dict(step=1.0, shadowstep=1.0, cutoff=1e-8), dict(step=1.0, shadowstep=0.5, cutoff=1e-8),
             dict(step=1.0, shadowstep=0.25, cutoff=1e-8), VDB_CONVERGED]
VDB_HD = [dict(), dict(step=1.0, shadowstep=1.0, cutoff=1e-8)]
CUMULO_ROWS = [("defaults: step 1 voxel, DSM 256³, DSM step 1", "", ""),
               ("step 2 voxels", "", 'step="2"'),
               ("DSM 384³", 'resolution="384 384 384"', ""),
               ("DSM 512³", 'resolution="512 512 512"', "")]


class Bench:
    def __init__(self, vdb, tmp, voxel_size):
        self.vdb, self.tmp, self.vs = vdb, tmp, voxel_size
        self.n = 0

    def path(self, ext):
        self.n += 1
        return os.path.join(self.tmp, f"r{self.n}.{ext}")

    def cumulo(self, w, h, light_extra="", settings="", repeat=1):
        """(best whole-command seconds, EXR path, stderr)."""
        x, o = self.path("xml"), self.path("exr")
        scene_xml(x, self.vdb, o, w, h, [key_light(light_extra)], settings=settings)
        best, log = None, ""
        for _ in range(repeat):
            t, p = run(CUMULO + ["render", x, "--quiet"])
            if best is None or t < best:
                best, log = t, p.stderr
        return best, o, log

    def reference(self, w, h):
        t, o, _ = self.cumulo(w, h, REF_LIGHT, REF_SETTINGS)
        return t, o

    def vdb_render(self, w, h, **kw):
        o = self.path("exr")
        t, _ = run(vdb_render_cmd(self.vdb, o, w, h, self.vs, **kw))
        return t, o


def equal_error_table(b, w, h, ref, vdb_rows, cumulo_rows, known=None):
    """Prints the settings → time → error table at w×h; returns the rows."""
    known = known or {}
    ref_rgb, ref_a = read_rgba(ref)
    rows = []
    for kw in vdb_rows:
        key = tuple(sorted(kw.items()))
        t, o = known[key] if key in known else b.vdb_render(w, h, **kw)
        rows.append(("vdb_render", vdb_label(**kw), t, errors(read_rgba(o)[0], ref_rgb, ref_a)))
    for label, extra, st in cumulo_rows:
        t, o, _ = b.cumulo(w, h, extra, st, repeat=2)
        rows.append(("cumulo render", label, t, errors(read_rgba(o)[0], ref_rgb, ref_a)))
    print("| renderer | settings | wall (whole command) | mean ratio | per-pixel L1 | p95 |")
    print("|---|---|---|---|---|---|")
    for r, label, t, e in rows:
        print(f"| {r} | {label} | {t:.2f} s | {err_cells(e)} |")
    print()
    cu = next(r for r in rows if r[0] == "cumulo render")
    vr = [r for r in rows if r[0] == "vdb_render"]
    vdef = vr[0]
    print(f"- defaults vs defaults: vdb_render {vdef[2]:.2f} s at L1 {vdef[3]['l1'] * 100:.2f} %, cumulo "
          f"{cu[2]:.2f} s at L1 {cu[3]['l1'] * 100:.2f} %: **{vdef[2] / cu[2]:.1f}× faster**, "
          f"{vdef[3]['l1'] / cu[3]['l1']:.1f}× less error")
    eq, bound = None, False
    for c in (r for r in rows if r[0] == "cumulo render"):
        good = [r for r in vr if r[3]["l1"] <= c[3]["l1"]]
        if good:
            best = min(good, key=lambda r: r[2])
            sp, lb = best[2] / c[2], False
            print(f"- equal error, cumulo {c[1]} (L1 {c[3]['l1'] * 100:.2f} %, {c[2]:.2f} s): the fastest vdb_render "
                  f"setting with L1 no worse is {best[1]} ({best[3]['l1'] * 100:.2f} %, {best[2]:.2f} s): "
                  f"**{sp:.0f}× faster**")
        else:
            best = min(vr, key=lambda r: r[3]["l1"])
            sp, lb = best[2] / c[2], True
            print(f"- equal error, cumulo {c[1]} (L1 {c[3]['l1'] * 100:.2f} %, {c[2]:.2f} s): no vdb_render setting "
                  f"tried here is that close; its most accurate, {best[1]}, has {best[3]['l1'] * 100:.2f} % in "
                  f"{best[2]:.2f} s: **≥ {sp:.0f}× faster**")
        if eq is None:
            eq, bound = sp, lb
    print()
    return {"rows": rows, "default_speedup": vdef[2] / cu[2], "equal_speedup": eq, "bound": bound,
            "cumulo_default": cu}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--across", type=float, default=310)
    ap.add_argument("--res", default="1920x1080")
    ap.add_argument("--small", default="480x270", help="size of the agreement check and the fine equal-error table")
    ap.add_argument("--mitsuba-spp", type=int, default=1024)
    ap.add_argument("--skip-mitsuba", action="store_true", help="only when mitsuba is not installed")
    ap.add_argument("--skip-equal-error", action="store_true")
    ap.add_argument("--hd-equal-error", action="store_true",
                    help="also vdb_render at a ¼-voxel shadow step at --res (the setting that reaches cumulo's "
                         "default error; ~11 minutes at HD on 2 cores)")
    ap.add_argument("--skip-production", action="store_true")
    ap.add_argument("--accuracy", action="store_true", help="also cumulo's DSM resolution / step table")
    ap.add_argument("--vdb-sweep", action="store_true",
                    help="only: how vdb_render converges (primary step, shadow step, cutoff) at 160x90")
    a = ap.parse_args()
    w, h = (int(v) for v in a.res.split("x"))
    sw, sh = (int(v) for v in a.small.split("x"))
    if sw % 3 or sh % 3:
        raise SystemExit("--small must be a multiple of 3 on each axis (Mitsuba renders a third of it)")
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
    nvox, vs = info["active_voxels"], info["voxel_size"][0]
    tmp = tempfile.mkdtemp(prefix="cumulo_bench_")
    b = Bench(vdb, tmp, vs)
    targets = []
    try:
        print(f"Cloud {os.path.basename(vdb)}: {nvox:,} active voxels, voxel {vs:.5g}, K = {K:g} per world unit "
              f"(vdb_render `-scatter {K * vs:.4g}` per voxel, `-gain 0`); camera at ({vec(CAMERA['position'], ', ')}) "
              f"aiming at ({vec(CAMERA['aim'], ', ')}), hfov {CAMERA['fov']:g}°; one distant light travelling "
              f"({vec(LIGHT_DIR, ', ')}), colour ({vec(LIGHT_COLOR, ', ')}).\n")
        if a.vdb_sweep:
            vdb_sweep(b)
            return 0
        # --- 1. agreement before timing -----------------------------------------------------
        t_ref_s, ref_s = b.reference(sw, sh)
        ref_rgb, ref_a = read_rgba(ref_s)
        t_vconv, vconv = b.vdb_render(sw, sh, **VDB_CONVERGED)
        e_v = errors(read_rgba(vconv)[0], ref_rgb, ref_a)
        print(f"## Agreement at converged settings ({sw}x{sh}; Mitsuba at {sw // 3}x{sh // 3})\n")
        print("Each against cumulo's converged reference (step ¼ voxel, DSM step ¼ voxel, 1024²×512 frustum); "
              f"the bench stops unless |mean − 1| ≤ {AGREE_MEAN * 100:g} % (luminance and each channel) "
              f"and per-pixel L1 ≤ {AGREE_L1 * 100:g} %.\n")
        print("| renderer | settings | mean ratio | per-pixel L1 | p95 | R / G / B mean ratio | agrees |")
        print("|---|---|---|---|---|---|---|")
        checks = [("vdb_render", vdb_label(**VDB_CONVERGED), e_v)]
        mits_note = ""
        if not a.skip_mitsuba:
            m4pi, t_m, ray_err, variant, shape = mitsuba_single_scattering(vdb, sw // 3, sh // 3, a.mitsuba_spp)
            ref3, ref3_a = box_down(ref_rgb, 3), box_down(ref_a, 3)
            e_m = errors(m4pi.mean(axis=0), ref3, ref3_a)
            # Mitsuba's own noise in the same figure: each half of the passes against the other.
            P = m4pi.shape[0]
            e_half = errors(m4pi[: P // 2].mean(axis=0), m4pi[P // 2:].mean(axis=0), ref3_a)
            checks.append(("Mitsuba 3 ×4π", f"{variant}, volpath max_depth 2, {a.mitsuba_spp} spp, box filter; "
                           "cumulo's reference box-filtered 3×3", e_m))
            mits_note = (f"- Mitsuba: dense grid {shape[0]}×{shape[1]}×{shape[2]}, {t_m:.1f} s for the scene and "
                         f"{a.mitsuba_spp} spp; camera rays agree with cumulo's to {ray_err:.1e}°; its own noise "
                         f"(one half of the passes against the other: L1 {e_half['l1'] * 100:.2f} %, twice the "
                         f"noise of the mean of all) is about {e_half['l1'] / 2 * 100:.2f} % of its L1")
        ok = True
        for r, label, e in checks:
            good = agrees(e)
            ok &= good
            print(f"| {r} | {label} | {err_cells(e)} | {' / '.join(f'{c:.4f}' for c in e['channels'])} | "
                  f"{'yes' if good else '**NO**'} |")
        print()
        print(f"- vdb_render converged: {t_vconv:.1f} s; cumulo's reference {t_ref_s:.1f} s")
        if mits_note:
            print(mits_note)
        print()
        sys.stdout.flush()
        if not ok:
            raise SystemExit("render_bench: a peer does not render the same scene as cumulo (table above); "
                             "no timing is printed against a different scene")
        if not a.skip_equal_error:
            # --- 2. equal error, small -----------------------------------------------------------
            print(f"## Settings → time → error, {sw}x{sh} (vdb_render's fine settings fit here)\n")
            known = {tuple(sorted(VDB_CONVERGED.items())): (t_vconv, vconv)}
            small = equal_error_table(b, sw, sh, ref_s, VDB_SMALL, CUMULO_ROWS, known)
            targets.append((f"{sw}x{sh} equal error (cumulo's defaults) ≥ 100×", small["equal_speedup"] >= 100,
                            f"{'≥ ' if small['bound'] else ''}{small['equal_speedup']:.0f}×"))
        # --- 3. HD ----------------------------------------------------------------------------
        t_ref, ref = b.reference(w, h)
        print(f"## Settings → time → error, {w}x{h}\n")
        if a.hd_equal_error:
            print(f"(cumulo's converged reference at {w}x{h}: {t_ref:.2f} s; vdb_render at a ¼-voxel shadow step, "
                  "the setting that reaches cumulo's default error at 480x270, is run here too.)\n")
        else:
            print(f"(cumulo's converged reference at {w}x{h}: {t_ref:.2f} s. vdb_render's finer settings would take "
                  f"~{t_vconv * (w * h) / (sw * sh) / 60:.0f} min here (converged at {sw}x{sh}: {t_vconv:.0f} s): "
                  f"they are compared at {sw}x{sh} (or here with --hd-equal-error).)\n")
        vdb_hd = [dict(), dict(step=1.0, shadowstep=0.25, cutoff=1e-8)] if a.hd_equal_error else VDB_HD
        hd = equal_error_table(b, w, h, ref, vdb_hd, CUMULO_ROWS[:1] + CUMULO_ROWS[2:])
        cu_e = hd["cumulo_default"][3]
        targets.append((f"{w}x{h} defaults vs defaults ≥ 15×", hd["default_speedup"] >= 15,
                        f"{hd['default_speedup']:.1f}×"))
        targets.append((f"{w}x{h} equal error (cumulo's defaults) ≥ 100×", hd["equal_speedup"] >= 100 or
                        (None if hd["bound"] else False),
                        f"{'≥ ' if hd['bound'] else ''}{hd['equal_speedup']:.0f}× (vdb_render's finer settings: "
                        f"see {sw}x{sh})"))
        targets.append((f"{w}x{h} cumulo default within 1 % of converged (mean)", abs(cu_e["ratio"] - 1) <= 0.01,
                        f"{cu_e['ratio']:.4f}"))
        # one-light phases and lookups, from the default render's own log
        t_cu, _, log = b.cumulo(w, h)
        march_s, threads, lookups = march_stats(log)
        dsm_s = sum(float(x) for x in re.findall(r"DSM built in ([0-9.]+) s", log))
        t_tiny, _, _ = b.cumulo(16, 9, repeat=2)
        rate = lookups / march_s / threads / 1e6
        targets.append(("trilinear lookups ≥ 100 M/s per core over the one-light march", rate >= 100,
                        f"{rate:.1f} M/s"))
        print(f"- cumulo, one light at {w}x{h} ({t_cu:.2f} s): DSM build {dsm_s:.2f} s, march {march_s:.2f} s on "
              f"{threads} threads, {lookups:,} trilinear lookups = **{rate:.1f} M "
              f"lookups/s per core**; the same command at 16x9 (start-up, read, DSM, write) {t_tiny:.2f} s")
        print()
        if a.accuracy:
            print(f"### cumulo: what buys accuracy ({w}x{h}, best of two)\n")
            print("| DSM resolution | DSM step | march step | wall | mean ratio | per-pixel L1 | p95 |")
            print("|---|---|---|---|---|---|---|")
            ref_rgb, ref_a = read_rgba(ref)
            for label, res, dsm_step, step in ACCURACY:
                extra = f'resolution="{res}"' if res else ""
                st = " ".join(f'{k}="{v}"' for k, v in (("dsm_step", dsm_step), ("step", step)) if v)
                t_a, o, _ = b.cumulo(w, h, extra, st, repeat=2)
                e = errors(read_rgba(o)[0], ref_rgb, ref_a)
                print(f"| {label} | {dsm_step or '1'} voxel | {step or '1'} voxel | {t_a:.2f} s | {err_cells(e)} |")
            print()
        if not a.skip_production:
            targets += production(b, info, w, h)
        print("## Targets (issue 13)\n")
        for name, met, fig in targets:
            verdict = "**met**" if met else ("not shown (a lower bound only)" if met is None else "**missed**")
            print(f"- {name}: {fig} — {verdict}")
        print()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


#: vdb_render settings of the convergence sweep: which of its steps and
#: its cutoff carry its bias.
VDB_SWEEP = [dict(step=0.25, shadowstep=0.25, cutoff=1e-4), dict(step=0.25, shadowstep=0.25, cutoff=1e-6),
             dict(step=0.25, shadowstep=0.25, cutoff=1e-8), dict(step=1.0, shadowstep=0.25, cutoff=1e-8),
             dict(step=0.5, shadowstep=0.25, cutoff=1e-8), dict(step=0.125, shadowstep=0.25, cutoff=1e-8),
             dict(step=0.25, shadowstep=0.5, cutoff=1e-8), dict(step=0.25, shadowstep=0.125, cutoff=1e-8)]


def vdb_sweep(b, w=160, h=90):
    """How vdb_render converges, against cumulo's converged reference."""
    _, ref = b.reference(w, h)
    ref_rgb, ref_a = read_rgba(ref)
    print(f"## vdb_render's convergence ({w}x{h}, against cumulo's converged reference)\n")
    print("| vdb_render settings | wall | mean ratio | per-pixel L1 | p95 |")
    print("|---|---|---|---|---|")
    for kw in VDB_SWEEP:
        t, o = b.vdb_render(w, h, **kw)
        print(f"| {vdb_label(**kw)} | {t:.1f} s | {err_cells(errors(read_rgba(o)[0], ref_rgb, ref_a))} |")
    print()


def production_lights(info):
    """The production frame's lights (XML): key, fill and rim as frustum-DSM
    distant lights, six interior point lights with box DSMs, placed by a
    seeded generator inside the cloud's box (``info``: cumulo.io.info)."""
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
    return lights


def production(b, info, w, h):
    """The 9-light production frame; returns its targets."""
    lights = production_lights(info)
    prod = os.path.join(b.tmp, "prod.xml")
    cache = os.path.join(b.tmp, "cache")
    scene_xml(prod, b.vdb, os.path.join(b.tmp, "prod.exr"), w, h, lights, settings=f'dsm_cache="{cache}"')
    t_cold, p_cold = run(CUMULO + ["render", prod, "--quiet"])
    t_warm, p_warm = run(CUMULO + ["render", prod, "--quiet"])
    t_1, _ = run(CUMULO + ["--threads", "1", "render", prod, "--quiet"])
    shutil.rmtree(cache)
    t_cold1, _ = run(CUMULO + ["--threads", "1", "render", prod, "--quiet"])
    shutil.rmtree(cache)
    t_cold2, _ = run(CUMULO + ["--threads", "2", "render", prod, "--quiet"])
    assert p_warm.stderr.count("read from cache") == 9, p_warm.stderr
    march_s, threads, lookups = march_stats(p_warm.stderr)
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
    print(f"- warm march {march_s:.2f} s on {threads} threads, {lookups:,} lookups = "
          f"{lookups / march_s / threads / 1e6:.1f} M lookups/s per core")
    print("\n```\n" + p_cold.stderr.strip() + "\n```\n")
    cold = min(t_cold, t_cold2)
    return [(f"production {w}x{h} warm ≤ 2.0 s (2 threads)", t_warm <= 2.0, f"{t_warm:.2f} s"),
            (f"production {w}x{h} cold ≤ 2.5 s (2 threads)", cold <= 2.5, f"{cold:.2f} s")]


if __name__ == "__main__":
    sys.exit(main())
