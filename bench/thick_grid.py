"""A coarse, optically thick grid at default settings against a converged render
(issue 15, item 4: "steps that follow the optical depth").

    .venv/bin/python bench/thick_grid.py [--width 480] [--steps "1 0.25 ..."]

The grid stands in for a Bifrost fog torus export: a torus 22 voxels across
its tube (major radius 28 voxels, voxel size 0.5), density 100 · clamp(depth
/ 6.5 voxels) (depth below the tube's surface), so its median density is
about 50, and at K = 1.9 per world unit one voxel's optical depth is
K · 50 · 0.5 ≈ 47. One distant light, one camera looking down on it.

Each render is compared with the converged one (march step and dsm_step 1/64
voxel, float EXR colour, the same shadow resolution): mean ratio Σ out / Σ
ref, per-pixel L1 Σ |out − ref| / Σ ref, and noise, the standard deviation
RMS(out − ref) / mean(ref) over the pixels the torus covers (ref alpha > 0.9). Times are
the render call's wall time (shadow maps included), after one warm-up render.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

K = 1.9
VOXEL = 0.5
TUBE, RING, FALLOFF, PEAK = 11.0, 28.0, 6.5, 100.0  # voxels, density


def torus_grid(tube=TUBE, ring=RING, falloff=FALLOFF, peak=PEAK, voxel=VOXEL):
    """The fog torus (axis y) as a cumulo Grid, centred on the origin."""
    from cumulo import io
    n, m = int(np.ceil(ring + tube)) + 2, int(np.ceil(tube)) + 2
    c, cy = np.arange(-n, n + 1, dtype=np.float64), np.arange(-m, m + 1, dtype=np.float64)
    x, y, z = np.meshgrid(c, cy, c, indexing="ij")
    depth = tube - np.hypot(np.hypot(x, z) - ring, y)
    rho = (peak * np.clip(depth / falloff, 0.0, 1.0)).astype(np.float32)
    origin = (-n, -m, -n)
    return io.dense_to_grid(rho, origin=origin, voxel_size=voxel), rho


def scene(grid, width, step=1.0, dsm_step=1.0, half=True, K_=K):
    from cumulo import render as rn
    h = width * 9 // 16
    return rn.Scene(volume=grid,
                    camera=rn.Camera(position=(0.0, 24.0, 30.0), aim=(0.0, 0.0, 0.0), fov=48.0, width=width, height=h),
                    lights=[rn.Light("key", direction=(-0.5, -0.7, -0.4))],
                    settings=rn.RenderSettings(K=K_, step=step, dsm_step=dsm_step, half=half, **rn.THESIS_LOOK))


def render(grid, width, **kw):
    from cumulo import render as rn
    t = time.perf_counter()
    r = rn.render(scene(grid, width, **kw))
    return r.array.astype(np.float64), time.perf_counter() - t


def errors(out, ref):
    """Mean ratio, per-pixel L1 and noise (module docstring) on the luminance-free sum R+G+B."""
    a, b = out[..., :3].sum(-1), ref[..., :3].sum(-1)
    cover = ref[..., 3] > 0.9
    return {"ratio": float(a.sum() / b.sum()), "l1": float(np.abs(a - b).sum() / b.sum()),
            "noise": float(np.sqrt(np.mean((a - b)[cover] ** 2)) / b[cover].mean()), "alpha": float(out[..., 3].sum() / ref[..., 3].sum())}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=480)
    ap.add_argument("--steps", default="1 0.5 0.25", help="march steps (voxels) to try")
    ap.add_argument("--dsm-steps", default="1", help="dsm_steps (voxels) to try with each")
    ap.add_argument("--ref", type=float, default=1 / 64, help="converged march and DSM step (voxels)")
    a = ap.parse_args()
    grid, rho = torus_grid()
    med = float(np.median(rho[rho > 0]))
    print(f"torus: {int((rho > 0).sum())} voxels, density max {rho.max():g}, median {med:g}: "
          f"K·ρ·voxel at the median {K * med * VOXEL:.1f}")
    render(grid, 64)  # warm-up (imports, first allocation)
    ref, tref = render(grid, a.width, step=a.ref, dsm_step=a.ref, half=False)
    print(f"converged (step = dsm_step = {a.ref:g} voxel): {tref:.2f} s, mean {ref[..., :3].mean():.5f}\n")
    print("| step | dsm_step | mean ratio | per-pixel L1 | noise | alpha ratio | time |")
    print("|---|---|---|---|---|---|---|")
    for s in a.steps.split():
        for d in map(float, a.dsm_steps.split()):
            out, dt = render(grid, a.width, step=float(s), dsm_step=d)
            e = errors(out, ref)
            print(f"| {s} | {d:g} | {e['ratio']:.4f} | {e['l1'] * 100:.2f} % | {e['noise'] * 100:.2f} % | "
                  f"{e['alpha']:.4f} | {dt:.2f} s |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
