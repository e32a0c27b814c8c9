"""Interior lights that place themselves (issue 16, item 3; the thesis's
future work: "pick the scattered points based on the key light's DSM values
... and the levelset value range").

The thesis's single-scatter workflow fakes a cloud's multiple scattering
with point lights inside it, placed by hand in Houdini. :func:`auto_lights`
places them from the physics:

1. **Candidates**: density voxels (above a tenth of the peak) inside the
   surface (its level set, when the VDB has one, is negative there), in the
   key light's shadow (its DSM: T = exp(−K τ) below ``shadow``), and at
   least ``depth`` transport mean free paths inside the cloud: the least
   optical depth to the outside over six axis directions (six box DSMs of
   distant lights along ±x, ±y, ±z), times (1 − g).
2. **What they stand for**: the key light's multiple-scattered light M(x),
   its full multiple-scattering source (render/multiple_scattering.h),
   is the light interior lights replace.
3. **Placement**: the candidates clustered into ``count`` groups by k-means
   weighted by M (seeded, deterministic); a light at each group's weighted
   centre.
4. **Intensities**: non-negative least squares so that the lights' single
   scattering, I_i exp(−dsm_k τ_i(x)) (each light's own box DSM, no decay),
   matches I_key M(x) over the cloud, each point weighted by exp(−τ_min),
   its least optical depth to the outside: what a camera sees of a cloud
   is its outer layer. The lights' shadow K defaults to K/4: light that
   stands for diffused light must reach the surface from inside (the
   thesis's dsm_k 24 keeps it where it is: bench/auto_lights.py).

The result is a points file the renderer already reads
(``<lights_file file="auto.csv" dsm_k="2" box_voxel_size="0.3"/>``, the dsm_k it was fitted for,
cumulo.points): CSV ``x,y,z,r,g,b,intensity`` or an ASCII PLY with the same
columns (Houdini reads both).
"""
from __future__ import annotations

import dataclasses
import math
import os
from typing import TYPE_CHECKING, Optional, Sequence, Tuple

from ._core import InputError

if TYPE_CHECKING:
    import numpy as np

__all__ = ["AutoLights", "auto_lights", "write_lights", "kmeans", "nnls"]

#: The six directions whose box DSMs give a point's depth.
AXES = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))


@dataclasses.dataclass
class AutoLights:
    positions: "np.ndarray"        # (count, 3) world
    intensities: "np.ndarray"      # (count,)
    color: Tuple[float, float, float]
    candidates: int                # points that met every criterion
    fit_error: float               # Σ|A I − b| / Σ b over the fit points
    dsm_k: float
    box_voxel_size: float


def kmeans(points: "np.ndarray", weights: "np.ndarray", k: int, seed: int = 1, iterations: int = 40,
           restarts: int = 4):
    """Weighted k-means: the centres (k, 3) and each point's cluster, the
    best (least weighted squared distance) of ``restarts`` k-means++ starts
    drawn from one seeded generator (one start can put two centres in one
    cluster)."""
    import numpy as np
    rng = np.random.default_rng(seed)
    w = weights / weights.sum()
    best = None
    for _ in range(restarts):
        centres = [points[rng.choice(len(points), p=w)]]
        for _ in range(1, k):
            d2 = np.min([((points - c) ** 2).sum(axis=1) for c in centres], axis=0)
            p = w * d2
            centres.append(points[rng.choice(len(points), p=p / p.sum())] if p.sum() > 0
                           else points[rng.integers(len(points))])
        C = np.array(centres)
        for _ in range(iterations):
            d2 = ((points[:, None, :] - C[None, :, :]) ** 2).sum(axis=2)
            label = np.argmin(d2, axis=1)
            new = C.copy()
            for j in range(k):
                m = label == j
                if weights[m].sum() > 0:
                    new[j] = (points[m] * weights[m, None]).sum(axis=0) / weights[m].sum()
            if np.allclose(new, C):
                break
            C = new
        d2 = ((points[:, None, :] - C[None, :, :]) ** 2).sum(axis=2)
        label = np.argmin(d2, axis=1)
        inertia = float((w * d2[np.arange(len(points)), label]).sum())
        if best is None or inertia < best[0]:
            best = (inertia, C, label)
    return best[1], best[2]


def nnls(A: "np.ndarray", b: "np.ndarray", iterations: int = 100) -> "np.ndarray":
    """min ‖A x − b‖ with x ≥ 0 (Lawson–Hanson's active set, for the few
    columns here)."""
    import numpy as np
    n = A.shape[1]
    x = np.zeros(n)
    passive = np.zeros(n, dtype=bool)
    for _ in range(iterations):
        grad = A.T @ (b - A @ x)
        if passive.all() or grad[~passive].max(initial=-np.inf) <= 1e-12 * max(1.0, np.abs(grad).max()):
            break
        passive[np.argmax(np.where(passive, -np.inf, grad))] = True
        while True:
            z = np.zeros(n)
            z[passive] = np.linalg.lstsq(A[:, passive], b, rcond=None)[0]
            if (z[passive] > 0).all():
                x = z
                break
            neg = passive & (z <= 0)
            alpha = np.min(x[neg] / (x[neg] - z[neg]))
            x = x + alpha * (z - x)
            passive &= x > 1e-15
    return x


def _box_dsm(vol, direction, K: float, voxel: float, opts, position=None, kind="distant"):
    from . import _core
    from .render import Light, to_core
    L = Light("probe", type=kind, direction=tuple(direction), shadow="box", box_voxel_size=voxel,
              position=tuple(position) if position is not None else (0.0, 0.0, 0.0))
    return _core.build_dsm(vol, to_core(L, K=K), opts)


def auto_lights(volume: str, direction: Sequence[float], K: float = 8.0, count: int = 6, *,
                intensity: float = 1.0, color: Sequence[float] = (1.0, 1.0, 1.0), depth: float = 1.0,
                g: float = 0.8, shadow: float = 0.5, dsm_k: Optional[float] = None, box_voxel_size: float = 0.3,
                photons: int = 1 << 19, grid: str = "density", seed: int = 1, max_points: int = 20000,
                dsm_cache: Optional[str] = None, log=None) -> AutoLights:
    """``count`` interior lights for the cloud ``volume`` (a VDB path) lit
    by a key light travelling along ``direction`` (its intensity and
    colour), at extinction ``K``. ``dsm_k``: the lights' shadow K (None:
    K/4, measured best on the demo cloud, bench/auto_lights.py: a light
    standing for diffused light reaches farther than the key's own
    extinction lets it). See the module's docstring."""
    import numpy as np
    from . import _core, io
    from .render import Light, RenderSettings, to_core
    say = log or (lambda m: None)
    if dsm_k is None:
        dsm_k = 0.25 * K
    for name, v, ok in (("count", count, isinstance(count, int) and 1 <= count <= 32),
                        ("depth", depth, math.isfinite(depth) and depth >= 0),
                        ("K", K, math.isfinite(K) and K > 0), ("intensity", intensity, intensity >= 0),
                        ("g", g, -1 < g < 1), ("shadow", shadow, 0 < shadow <= 1),
                        ("dsm_k", dsm_k, dsm_k > 0), ("box_voxel_size", box_voxel_size, box_voxel_size > 0)):
        if not ok:
            raise InputError(f"auto lights: {name} {v!r} is out of range")
    d = np.asarray(direction, dtype=np.float64)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
        raise InputError(f"auto lights: direction {tuple(direction)!r} must be three numbers, not all 0")
    grids = io.read_vdb(os.fspath(volume))
    if grid not in grids:
        raise InputError(f"{volume}: no grid '{grid}' (it has {', '.join(grids)})")
    vol = _core.make_volume(grids[grid])
    opts = _core.DsmOptions()
    opts.dsm_cache = os.fspath(dsm_cache) if dsm_cache else ""
    # 1. The density voxels, as world points (a stride keeps at most
    #    max_points; the same points whatever the threads).
    field = io.grid_to_dense(grids[grid])
    rho = np.asarray(field.array)
    M4 = np.asarray(field.index_to_world, dtype=np.float64)
    idx = np.argwhere(rho > 0.1 * rho.max())
    if len(idx) == 0:
        raise InputError(f"{volume}: grid '{grid}' has no density")
    cloud_idx = idx[:: max(1, len(idx) // max_points)]
    pts = (cloud_idx + np.asarray(field.origin)) @ M4[:3, :3].T + M4[:3, 3]
    pts32 = np.ascontiguousarray(pts, dtype=np.float32)
    inside = np.ones(len(pts), dtype=bool)
    if "surface" in grids:
        sf = io.grid_to_dense(grids["surface"])
        S = np.asarray(sf.array)
        Minv = np.linalg.inv(np.asarray(sf.index_to_world, dtype=np.float64))
        ijk = np.rint(pts @ Minv[:3, :3].T + Minv[:3, 3] - np.asarray(sf.origin)).astype(np.int64)
        ok = np.all((ijk >= 0) & (ijk < np.array(S.shape)), axis=1)
        inside[ok] = S[tuple(ijk[ok].T)] < 0.0
        inside[~ok] = False
    # 2. The key's shadow and each point's depth (optical, to the outside).
    tau_key = np.asarray(_box_dsm(vol, d, K, box_voxel_size, opts).sample(pts32), dtype=np.float64)
    depth_tau = np.min([np.asarray(_box_dsm(vol, a, K, box_voxel_size, opts).sample(pts32), dtype=np.float64)
                        for a in AXES], axis=0) * K
    shadowed = np.exp(-K * tau_key) < shadow
    deep = depth_tau * (1.0 - g) >= depth
    cand = inside & shadowed & deep
    say(f"auto lights: {len(pts):,} cloud points, {int(inside.sum()):,} inside the surface, "
        f"{int(shadowed.sum()):,} in the key's shadow, {int(deep.sum()):,} {depth:g} transport mfp deep: "
        f"{int(cand.sum()):,} candidates")
    if int(cand.sum()) < count:
        raise InputError(f"{volume}: only {int(cand.sum())} points are inside, in the key's shadow and "
                         f"{depth:g} transport mean free paths deep; lower depth (or shadow) for {count} lights")
    # 3. What they stand for: the key's multiple-scattered light.
    key = Light("key", direction=tuple(d), color=tuple(color), intensity=intensity, shadow="box",
                box_voxel_size=box_voxel_size)
    rs = to_core(RenderSettings(K=K, multiple_scattering="full", phase="isotropic", ms_photons=photons))
    kd = to_core(key, K=K)
    ms = _core.build_ms_source(vol, _core.RenderLight(kd, _core.build_dsm(vol, kd, opts), None), rs,
                               opts.dsm_cache)
    # The key's scattered light, I C_key M (M is per unit of I C).
    Mrgb = np.array([ms.value_at(tuple(float(c) for c in p)) for p in pts], dtype=np.float64)
    Mrgb *= intensity * np.asarray(color, dtype=np.float64)
    lum = Mrgb @ np.array([0.2126, 0.7152, 0.0722])
    w = np.maximum(lum[cand], 0.0)
    if not (w.sum() > 0):
        raise InputError(f"{volume}: the key light scatters no light into the candidates")
    C, _ = kmeans(pts[cand], w, count, seed)
    # 4. Intensities: their single scattering against I_key M over the cloud.
    A = np.empty((len(pts), count))
    for i, c in enumerate(C):
        tau_i = np.asarray(_box_dsm(vol, d, K, box_voxel_size, opts, position=c, kind="point").sample(pts32),
                           dtype=np.float64)
        A[:, i] = np.exp(-dsm_k * tau_i)
    b = lum
    # Weighted toward the surface, what a camera sees of a cloud: a point's
    # rows count exp(−τ_min), its least optical depth to the outside.
    wr = np.exp(-np.minimum(depth_tau, 50.0))
    I = nnls(A * wr[:, None], b * wr)
    fit = float((np.abs(A @ I - b) * wr).sum() / max((b * wr).sum(), 1e-30))
    # The lights' colour: the scattered light's, relative to its luminance.
    tot = Mrgb[cand].sum(axis=0)
    col = tuple(float(c) for c in tot / max(float(tot @ np.array([0.2126, 0.7152, 0.0722])), 1e-30))
    say(f"auto lights: {count} lights, intensities {', '.join(f'{x:.3g}' for x in I)}; "
        f"fit to the key's multiple scattering within {100 * fit:.0f} % (L1)")
    return AutoLights(positions=C, intensities=I, color=col, candidates=int(cand.sum()), fit_error=fit,
                      dsm_k=dsm_k, box_voxel_size=box_voxel_size)


def write_lights(lights: AutoLights, path: str) -> str:
    """The lights as a points file (by extension: .csv, or .ply ASCII):
    x, y, z, r, g, b, intensity; written under a temporary name, renamed."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".csv", ".ply"):
        raise InputError(f"{path}: write a .csv or a .ply points file")
    from .queues import write_text   # atomic: a temporary name, then renamed
    r, g, b = lights.color
    rows = [(float(p[0]), float(p[1]), float(p[2]), r, g, b, float(i))
            for p, i in zip(lights.positions, lights.intensities)]
    if ext == ".csv":
        text = "x,y,z,r,g,b,intensity\n" + "".join(",".join(f"{v:.6g}" for v in row) + "\n" for row in rows)
    else:
        text = ("ply\nformat ascii 1.0\ncomment cumulo auto interior lights\n"
                f"element vertex {len(rows)}\n"
                + "".join(f"property float {n}\n" for n in ("x", "y", "z", "r", "g", "b", "intensity"))
                + "end_header\n" + "".join(" ".join(f"{v:.6g}" for v in row) + "\n" for row in rows))
    write_text(path, text)
    return path
