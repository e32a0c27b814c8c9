"""Multiple scattering: cumulo's octave approximation against Mitsuba 3's full
multiple scattering on the demo cloud (issue 15, item 2).

    .venv/bin/python bench/octave_fit.py [--res W H] [--spp N] [--fit]

Mitsuba references (``volpath``, ``max_depth=-1``, albedo 1, the same dense
grid, camera and light; its light is a point in the sky, so cumulo's light
has angle 0) are rendered once per lighting and cached in bench/results/
(``ms_ref_<lighting>_<W>x<H>_<spp>.npy``, all passes, × 4π: cumulo's units).
Then cumulo renders the same frames with ``multiple_scattering="octaves"``
and prints, per lighting, the mean ratio to Mitsuba and the per-pixel L1
over the mean on images box-downsampled 4× (fair to Mitsuba's noise), with
Mitsuba's own L1 (its passes' halves against each other, downsampled too).
``--fit`` searches the octave parameters (extinction a, scattering b,
eccentricity c at N octaves) for the least mean-squared log ratio plus L1
over the lightings, and prints the best.
"""
from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RESULTS = HERE / "results"
sys.path.insert(0, str(HERE))
import mitsuba_compare as mc  # noqa: E402

CAMERA = ((0.0, 3.5, 24.0), (0.0, 2.2, 0.0), 40.0)
K = 8.0
#: The lightings (the way the light travels): front (from behind the
#: camera), side, top and back-lit (toward the camera, low).
LIGHTINGS = {"front": (-0.3, -0.5, -1.0), "side": (-1.0, -0.45, -0.15), "top": (0.05, -1.0, 0.1),
             "back": (-0.25, -0.3, 1.0)}


#: The --fit grid: octaves, octave_extinction (a), octave_scattering (b).
GRID_N = (3, 4, 6, 8)
GRID_A = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
GRID_B = (0.6, 0.7, 0.8, 0.9, 1.0)


def demo_vdb() -> Path:
    p = ROOT / "out" / "demo.vdb"
    if not p.exists():
        raise SystemExit("run `make demo` first (needs out/demo.vdb)")
    return p


def dense(vdb: Path):
    from cumulo import io
    field = io.grid_to_dense(io.read_vdb(str(vdb))["density"])
    M = np.asarray(field.index_to_world, dtype=np.float64)
    vs = float(M[0, 0])
    origin = M[:3, :3] @ np.asarray(field.origin, dtype=np.float64) + M[:3, 3]
    return field.array, vs, origin


def reference(name: str, res, spp: int, passes: int) -> np.ndarray:
    """(passes, H, W, 3) Mitsuba full multiple scattering × 4π, cached."""
    w, h = res
    path = RESULTS / f"ms_ref_{name}_{w}x{h}_{spp}.npy"
    if path.exists():
        return np.load(path)
    mc.prepare_env()
    mi, _ = mc.setup_mitsuba()
    rho, vs, origin = dense(demo_vdb())
    scene = mc.mitsuba_scene(mi, rho, vs, (w, h), K, -1, origin=origin, camera=CAMERA, light=LIGHTINGS[name])
    t0 = time.perf_counter()
    r = mc.render_mitsuba(mi, scene, spp, passes)
    print(f"# Mitsuba {name}: {spp} spp in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    out = mc.FOUR_PI * r["passes"]
    RESULTS.mkdir(parents=True, exist_ok=True)
    np.save(path, out)
    return out


def box_down(x: np.ndarray, f: int) -> np.ndarray:
    h, w = x.shape[0] // f * f, x.shape[1] // f * f
    x = x[:h, :w]
    return x.reshape(h // f, f, w // f, f, *x.shape[2:]).mean(axis=(1, 3))


def cumulo_frame(name: str, res, settings: dict):
    from cumulo import render as rn
    w, h = res
    pos, aim, fov = CAMERA
    scene = rn.Scene(volume=str(demo_vdb()), camera=rn.Camera(position=pos, aim=aim, fov=fov, width=w, height=h),
                     lights=[rn.Light("sun", direction=LIGHTINGS[name], angle=0.0)],
                     settings=rn.RenderSettings(K=K, **{**rn.THESIS_LOOK, **settings}))
    t0 = time.perf_counter()
    r = rn.render(scene)
    secs = time.perf_counter() - t0
    return (*mc.rgb_alpha(r), secs, r.stats.seconds)


def errors(rgb, alpha, ref_passes, f=4):
    ref = ref_passes.mean(axis=0)
    mask = alpha > 0.05
    ratio = float(rgb[mask].mean() / ref[mask].mean())
    c, m = box_down(rgb.mean(axis=-1), f), box_down(ref.mean(axis=-1), f)
    am = box_down(mask.astype(np.float64), f) > 0.5
    l1 = float(np.abs(c[am] - m[am]).mean() / m[am].mean())
    P = ref_passes.shape[0]
    ha, hb = (box_down(ref_passes[: P // 2].mean(axis=0).mean(axis=-1), f),
              box_down(ref_passes[P // 2:].mean(axis=0).mean(axis=-1), f))
    noise = float(np.abs(ha - hb)[am].mean() / m[am].mean() / 2.0)  # one half's L1 vs the mean, ≈ the mean's ×√2/2
    return ratio, l1, noise


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--res", type=int, nargs=2, default=[80, 45])
    ap.add_argument("--spp", type=int, default=256)
    ap.add_argument("--passes", type=int, default=4)
    ap.add_argument("--lightings", nargs="+", default=list(LIGHTINGS))
    ap.add_argument("--fit", action="store_true")
    ap.add_argument("--grid-n", type=int, nargs="+", default=list(GRID_N))
    ap.add_argument("--grid-a", type=float, nargs="+", default=list(GRID_A))
    ap.add_argument("--grid-b", type=float, nargs="+", default=list(GRID_B))
    ap.add_argument("--octaves", type=int, default=None)
    ap.add_argument("--a", type=float, default=None, help="octave_extinction")
    ap.add_argument("--b", type=float, default=None, help="octave_scattering")
    ap.add_argument("--c", type=float, default=None, help="octave_eccentricity")
    ap.add_argument("--camera", choices=("on", "off"), default=None,
                    help="octave_camera: the octaves scale the camera's extinction too (on) or only the light's "
                         "(off); default: the render setting's default")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    cam = {} if a.camera is None else {"octave_camera": a.camera == "on"}
    res = tuple(a.res)
    refs = {n: reference(n, res, a.spp, a.passes) for n in a.lightings}
    if a.fit:
        best = None
        for N, ea, sb in itertools.product(a.grid_n, a.grid_a, a.grid_b):
            st = dict(multiple_scattering="octaves", octaves=N, octave_extinction=ea, octave_scattering=sb, **cam)
            cost, rows = 0.0, []
            for n in a.lightings:
                rgb, alpha, _, _ = cumulo_frame(n, res, st)
                ratio, l1, _ = errors(rgb, alpha, refs[n])
                cost += np.log(ratio) ** 2 + l1 ** 2
                rows.append((n, ratio, l1))
            print(f"N {N} a {ea} b {sb}: cost {cost:.4f} " + " ".join(f"{n} {r:.3f}/{l:.3f}" for n, r, l in rows),
                  flush=True)
            if best is None or cost < best[0]:
                best = (cost, N, ea, sb)
        print(f"# best: N {best[1]} a {best[2]} b {best[3]} (cost {best[0]:.4f})")
        return 0
    st = {"multiple_scattering": "octaves", **cam}
    for k, v in (("octaves", a.octaves), ("octave_extinction", a.a), ("octave_scattering", a.b),
                 ("octave_eccentricity", a.c)):
        if v is not None:
            st[k] = v
    rows = []
    print("| lighting | mode | mean cumulo / Mitsuba | L1 (4× down) | Mitsuba noise L1 | cumulo render s |")
    print("|---|---|---|---|---|---|")
    for n in a.lightings:
        for mode, s in (("single", {"multiple_scattering": "none"}), ("octaves", st)):
            rgb, alpha, secs, march = cumulo_frame(n, res, s)
            ratio, l1, noise = errors(rgb, alpha, refs[n])
            rows.append(dict(lighting=n, mode=mode, ratio=ratio, l1=l1, noise=noise, seconds=secs))
            print(f"| {n} | {mode} | {ratio:.3f} | {100 * l1:.1f} % | {100 * noise:.1f} % | {secs:.2f} |", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
