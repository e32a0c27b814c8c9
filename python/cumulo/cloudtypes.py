"""Cloud types: a seeded proxy generator and a model preset for each.

``cumulo model builtin:cumulus -o c.vdb [--seed N] [--size W,H,D]`` is
:func:`builtin`; ``--preset cumulus`` on any mesh proxy is
``model.preset("cumulus")``. Sizes are world units: W along x, H from the
base up (y), D along z.

Each type is built the way the cloud forms (WMO International Cloud Atlas
descriptions; Tessendorf's and Wrenninge's production notes):

- **cumulus** (fair weather): a dome of big lobes over a flat base at the
  condensation level, wider than tall; puffs on puffs on its upper surface.
- **congestus**: a tower of lobes, taller than wide, narrowing a little as it
  rises, billows on the sides and a cauliflower head.
- **stratocumulus**: a layer of flattened cells on a jittered lattice, with
  gaps between them (``coverage`` sets the cells' footprint).
- **stratus**: a uniform low slab with a soft, noisy top.
- **cirrus**: thin strands of ice, drawn out along the wind by a strain flow
  in the advection (features grow e^(stretch·time) along ``wind``).

Lobe sizes follow a hierarchy: big lobes a sizeable fraction of the cloud,
puffs on them at ~0.4×, puffs on those at ~0.4× again (a fractal cascade,
like the thesis's layered noise), then three noise layers down to voxel
detail — so no single sphere size shows through.

The flat base is cut *after* the noise and the advection
(``ModelSettings.flat_base``), and the lowest lobes reach below it by the
noise's reach, so the base is flat to a voxel.
"""
from __future__ import annotations

import dataclasses
import math
from typing import List, Optional, Tuple

import numpy as np

from . import _core, model
from ._core import InputError

__all__ = ["TYPES", "DEFAULT_SIZE", "CloudShape", "proxy", "builtin", "properties",
           "FIELD_TYPES", "FieldShape", "field_clouds", "build_field", "merge_field", "field_voxel_size"]

Vec3 = Tuple[float, float, float]

# The types, their default sizes, and their presets live with the other
# presets in model.py (cumulo.model.preset("cumulus")); the cirrus's stretch
# is shared by its preset and its generator.
TYPES, DEFAULT_SIZE, _CIRRUS_STRETCH = model.CLOUD_TYPES, model.CLOUD_TYPE_SIZE, model.CIRRUS_STRETCH


@dataclasses.dataclass
class CloudShape:
    """What an artist directs: the type, its size, where its base sits, how
    big its puffs are (× the type's default), the wind, coverage (cells)."""
    type: str = "cumulus"
    size: Optional[Vec3] = None      # None: DEFAULT_SIZE[type]
    base_height: float = 0.0
    puff_scale: float = 1.0
    wind: Vec3 = (1.0, 0.0, 0.0)     # horizontal direction
    coverage: float = 0.75           # stratocumulus: fraction of the area under cells
    seed: int = 1

    def resolved_size(self) -> Vec3:
        return tuple(float(v) for v in (self.size if self.size is not None else DEFAULT_SIZE[self.type]))

    def validate(self) -> None:
        if self.type not in TYPES:
            raise InputError(f"unknown cloud type '{self.type}' (types: {', '.join(TYPES)})")
        size = self.resolved_size()
        if len(size) != 3 or not all(math.isfinite(v) and v > 0 for v in size):
            raise InputError(f"size must be three finite numbers > 0 (W,H,D), got {tuple(size)}")
        if not (math.isfinite(self.puff_scale) and self.puff_scale > 0):
            raise InputError(f"puff_scale must be a finite number > 0, got {self.puff_scale}")
        if not math.isfinite(self.base_height):
            raise InputError(f"base_height must be a finite number, got {self.base_height}")
        if not (math.isfinite(self.coverage) and 0 <= self.coverage <= 1):
            raise InputError(f"coverage must be in [0, 1], got {self.coverage}")
        if self.type == "stratocumulus" and self.coverage == 0:
            raise InputError("coverage 0 leaves no stratocumulus cells")
        wx, wz = self.wind[0], self.wind[2]
        if len(self.wind) != 3 or not all(math.isfinite(v) for v in self.wind) or math.hypot(wx, wz) == 0:
            raise InputError(f"wind must be a finite direction with a horizontal part, got {tuple(self.wind)}")

    def wind_axes(self) -> Tuple[np.ndarray, np.ndarray]:
        """Unit horizontal wind w and across-wind c = ŷ × w."""
        w = np.array([self.wind[0], 0.0, self.wind[2]], float)
        w /= np.linalg.norm(w)
        return w, np.array([w[2], 0.0, -w[0]])


# ---- proxies ---------------------------------------------------------------

class _Lobes:
    """Spheres for a SphereCluster, with the cascade of puffs on puffs."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.c: List[np.ndarray] = []
        self.r: List[float] = []

    def add(self, centre, radius: float) -> None:
        self.c.append(np.asarray(centre, float))
        self.r.append(float(radius))

    def buried(self, p: np.ndarray, r: float) -> bool:
        """Whether a puff at p would hide inside the union (adds nothing)."""
        if not self.c:
            return False
        d = np.linalg.norm(np.asarray(self.c) - p, axis=1) - np.asarray(self.r)
        return bool(d.min() < -0.6 * r)

    def cascade(self, parents: range, count: Tuple[int, int], ratio: float, min_ny: float,
                min_y: float) -> range:
        """Puffs of radius ~ratio·parent on each parent's surface where its
        normal's y ≥ min_ny (upper side) and the puff's centre is above
        min_y, skipping those buried in the union. Returns the new ones."""
        start = len(self.c)
        for i in parents:
            pc, pr = self.c[i], self.r[i]
            n = int(self.rng.integers(count[0], count[1] + 1))
            for _ in range(n):
                for _try in range(8):
                    v = self.rng.normal(size=3)
                    v /= np.linalg.norm(v)
                    if v[1] >= min_ny:
                        break
                else:
                    continue
                r = pr * ratio * self.rng.uniform(0.75, 1.25)
                p = pc + v * (pr * self.rng.uniform(0.75, 0.95))
                if p[1] < min_y or self.buried(p, r):
                    continue
                self.add(p, r)
        return range(start, len(self.c))

    def cluster(self, base_height: float, flatten: bool = True) -> "_core.SphereCluster":
        c = _core.SphereCluster()
        c.spheres = [_core.Sphere(tuple(float(v) for v in p), float(r)) for p, r in zip(self.c, self.r)]
        c.base_height = float(base_height)
        c.flatten_base = flatten
        return c


def _reach(settings) -> float:
    """How far the noise can push the surface out (world units, scaled)."""
    return sum(L.amplitude + max(L.offset, 0.0) for L in settings.layers)


def _inner(shape: CloudShape, below: float) -> Vec3:
    """The proxy's size, so that the noise (which reaches out by about the
    lobes' ``below`` margin) brings the cloud to the size asked."""
    W, H, D = shape.resolved_size()
    r = 0.5 * below
    return (max(W - 2 * r, 0.5 * W), max(H - r, 0.5 * H), max(D - 2 * r, 0.5 * D))


def _cumulus(shape: CloudShape, rng, below: float):
    W, H, D = _inner(shape, below)
    B = shape.base_height
    P = shape.puff_scale
    lobes = _Lobes(rng)
    a, b = 0.5 * W, 0.5 * D
    # The skirt: lobes centred under the base fill the footprint, so the cut
    # leaves a solid flat bottom.
    rs = 0.28 * min(W, D) * P
    for t in np.linspace(0, 2 * np.pi, 7)[:-1] + rng.uniform(0, 1):
        rho = 0.55
        lobes.add((a * rho * np.cos(t) * 0.85, B - below - 0.2 * rs, b * rho * np.sin(t) * 0.85), rs)
    lobes.add((0.0, B - below - 0.2 * rs, 0.0), rs * 1.2)
    # The dome: lobe tops follow H·(1 − ρ²)^½ over the elliptic footprint.
    big = []
    n_big = 7
    for k in range(n_big):
        if k == 0:
            rho, t = 0.0, 0.0
        else:
            rho, t = rng.uniform(0.35, 0.75), 2 * np.pi * (k - 1 + rng.uniform(0.2, 0.8)) / (n_big - 1)
        r = min(W, D) * P * rng.uniform(0.26, 0.34) * (1.0 - 0.35 * rho)
        top = H * math.sqrt(max(0.1, 1.0 - rho * rho)) * rng.uniform(0.9, 1.0)
        x, z = a * rho * np.cos(t), b * rho * np.sin(t)
        lobes.add((x, B + top - r, z), r)
        big.append(len(lobes.c) - 1)
    mid = lobes.cascade(range(len(lobes.c)), (4, 6), 0.42, -0.15, B - 0.5 * below)
    lobes.cascade(mid, (2, 4), 0.42, -0.1, B)
    return lobes.cluster(B - below - 2 * rs)


def _congestus(shape: CloudShape, rng, below: float):
    W, H, D = _inner(shape, below)
    B = shape.base_height
    P = shape.puff_scale
    lobes = _Lobes(rng)
    R0 = 0.5 * min(W, D)
    # Levels of lobes up the tower, each a ring round a core; the tower
    # narrows by a quarter to its head.
    r_core = 0.55 * R0 * P
    y = B - below - 0.2 * r_core
    while True:
        h = (y - B) / H
        # widest a third of the way up, narrowing by a third to the head
        R = R0 * (0.85 + 0.45 * h * (1 - h) * 4 / 3 - 0.3 * max(h, 0.0))
        rc = r_core * (1.0 - 0.3 * max(h, 0.0))
        if y + rc > B + H:
            break
        lobes.add((rng.uniform(-0.2, 0.2) * R, y, rng.uniform(-0.2, 0.2) * R), rc)
        n = int(rng.integers(3, 6))
        for t in np.linspace(0, 2 * np.pi, n + 1)[:-1] + rng.uniform(0, 2 * np.pi):
            rr = rc * rng.uniform(0.55, 0.9)
            d = (R - rr) * rng.uniform(0.8, 1.05)
            lobes.add((d * np.cos(t), y + rng.uniform(-0.35, 0.35) * rr, d * np.sin(t)), rr)
        y += rc * rng.uniform(0.8, 1.15)
    # The head: a cauliflower of lobes round the top, and turrets — smaller
    # towers rising off the upper shoulders to different heights.
    rh = 0.45 * R0 * P * 0.8
    yt = B + H - rh
    lobes.add((0.0, yt, 0.0), rh)
    for t in np.linspace(0, 2 * np.pi, 6)[:-1] + rng.uniform(0, 2 * np.pi):
        lobes.add((0.5 * rh * np.cos(t), yt - 0.35 * rh, 0.5 * rh * np.sin(t)), 0.8 * rh)
    for t in np.linspace(0, 2 * np.pi, 4)[:-1] + rng.uniform(0, 2 * np.pi):
        rt = 0.32 * R0 * P * rng.uniform(0.8, 1.1)
        d = 0.55 * R0 * rng.uniform(0.8, 1.0)
        top = B + H * rng.uniform(0.72, 0.9) - rt
        for y in np.arange(B + 0.5 * H, top + 1e-9, 0.8 * rt):
            lobes.add((d * np.cos(t), y, d * np.sin(t)), rt)
    mid = lobes.cascade(range(len(lobes.c)), (4, 6), 0.42, -0.45, B - 0.5 * below)
    lobes.cascade(mid, (2, 4), 0.42, -0.4, B)
    return lobes.cluster(B - below - 2 * r_core)


def _scatter(rng, W: float, D: float, spacing: float) -> np.ndarray:
    """Points over a W×D area no closer than ``spacing`` (dart throwing,
    seeded): cells without the rows a lattice shows."""
    pts: List[np.ndarray] = []
    target = int(W * D / (spacing * spacing) * 1.2) + 1
    for _ in range(30 * target):
        p = np.array([rng.uniform(-0.5, 0.5) * W, rng.uniform(-0.5, 0.5) * D])
        if pts and np.min(np.sum((np.asarray(pts) - p) ** 2, axis=1)) < spacing * spacing:
            continue
        pts.append(p)
        if len(pts) >= target:
            break
    return np.asarray(pts)


def _cap(lobes: _Lobes, x: float, z: float, bottom: float, height: float, footprint: float) -> None:
    """A spherical cap standing on y = bottom: footprint radius and height."""
    R = (footprint * footprint + height * height) / (2 * height)
    lobes.add((x, bottom + height - R, z), R)


def _stratocumulus(shape: CloudShape, rng, below: float):
    W, H, D = shape.resolved_size()
    B = shape.base_height
    S = 3.5 * H * shape.puff_scale          # the cells' mean spacing
    lobes = _Lobes(rng)
    centres = _scatter(rng, W, D, 0.8 * S)
    # Each cell is two or three caps side by side (cells are irregular, some
    # elongated). The draws are made for a unit cell size a first; a is
    # then solved for so that the caps' footprints cover the coverage asked
    # of the area (bisection on a raster of the discs' union).
    caps = []   # (x, z, height, footprint radius / a)
    for x, z in centres:
        size = rng.uniform(0.75, 1.25)
        h = H * rng.uniform(0.6, 0.95) + below
        k = int(rng.integers(2, 4))
        t = rng.uniform(0, 2 * np.pi)
        for j in range(k):
            u = (j - 0.5 * (k - 1)) * 0.45 * size       # caps spread along the cell's long side
            caps.append((x, z, u * np.cos(t), u * np.sin(t), h * rng.uniform(0.8, 1.0),
                         size * rng.uniform(0.6, 0.75)))
    caps = np.asarray(caps)
    n = 200
    gx, gz = np.meshgrid(np.linspace(-0.5 * W, 0.5 * W, n), np.linspace(-0.5 * D, 0.5 * D, n), indexing="ij")

    def covered(a: float) -> float:
        cx, cz = caps[:, 0] + a * caps[:, 2], caps[:, 1] + a * caps[:, 3]
        inside = np.zeros_like(gx, bool)
        for x, z, r in zip(cx, cz, a * caps[:, 5]):
            inside |= (gx - x) ** 2 + (gz - z) ** 2 <= r * r
        return float(inside.mean())

    lo, hi = 0.02 * S, 3.0 * S
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        # (the τ > 1 cover ends a little inside a footprint's edge: +8 %)
        lo, hi = (mid, hi) if covered(mid) < min(0.99, 1.08 * shape.coverage) else (lo, mid)
    a = 0.5 * (lo + hi)
    for x, z, dx, dz, h, f in caps:
        _cap(lobes, x + a * dx, z + a * dz, B - below, h, a * f)
    # Puffs on the caps' tops, so no cell is a smooth dome.
    for i in range(len(lobes.c)):
        pc, R = lobes.c[i], lobes.r[i]
        for _ in range(int(rng.integers(1, 3))):
            th, q = rng.uniform(0, 2 * np.pi), rng.uniform(0.0, 0.5) * a
            r = min(a * rng.uniform(0.25, 0.4), 0.35 * H)
            x, z = pc[0] + q * np.cos(th), pc[2] + q * np.sin(th)
            ys = pc[1] + math.sqrt(max(R * R - q * q, 0.0))   # the cap's surface above (x, z)
            yc = max(ys - 0.5 * r, B - below + r)
            lobes.add((x, yc, z), r)
    return lobes.cluster(B - below)


def _stratus(shape: CloudShape, rng, below: float):
    W, H, D = shape.resolved_size()
    B = shape.base_height
    # An extruded rounded outline (a superellipse, |x/a|^4 + |z/b|^4 = 1, its
    # radius wobbled by a few low harmonics): a layer's edge, not a box's.
    m = 96
    t = np.linspace(0, 2 * np.pi, m, endpoint=False)
    wob = np.ones(m)
    for h in range(2, 6):
        wob += rng.uniform(-0.06, 0.06) * np.cos(h * t + rng.uniform(0, 2 * np.pi)) / (h / 2)
    c, s_ = np.cos(t), np.sin(t)
    e = (np.abs(c) ** 4 + np.abs(s_) ** 4) ** -0.25
    x = 0.5 * W * wob * e * c
    z = 0.5 * D * wob * e * s_
    y0, y1 = B - below, B + H - _STRATUS_TOP * below
    pts = np.concatenate([np.stack([x, np.full(m, y0), z], 1), np.stack([x, np.full(m, y1), z], 1),
                          [[0.0, y0, 0.0], [0.0, y1, 0.0]]]).astype(np.float32)
    counts, idx = [], []
    for i in range(m):
        j = (i + 1) % m
        counts += [4, 3, 3]
        idx += [i, m + i, m + j, j]            # side, facing out
        idx += [2 * m, i, j]                   # bottom fan, facing down
        idx += [2 * m + 1, m + j, m + i]       # top fan, facing up
    return _core.make_mesh("builtin:stratus", pts, counts, idx)


# The stratus slab's top sits this fraction of the noise's reach below H,
# so that the displaced top averages about H.
_STRATUS_TOP = 0.6


def _cirrus(shape: CloudShape, rng, below: float):
    W, H, D = shape.resolved_size()
    B = shape.base_height
    w, c = shape.wind_axes()
    s = _CIRRUS_STRETCH
    # The strain multiplies lengths along w by s and across and up by
    # s^-½: strands are laid out in that flow's pre-image, as brush strokes
    # of small blobs that the strain draws out into fibres.
    Lw, Lc = max(W * abs(w[0]) + D * abs(w[2]), 1e-6), max(W * abs(c[0]) + D * abs(c[2]), 1e-6)
    q = math.sqrt(s)
    lobes = _Lobes(rng)
    n = max(3, int(round(10 * Lc / 30.0 / shape.puff_scale)))
    y0 = B + 0.5 * H
    for i in range(n):
        across = (-0.5 + (i + rng.uniform(0.1, 0.9)) / n) * Lc * q
        length = rng.uniform(0.35, 0.8) * Lw / s
        start = rng.uniform(-0.5 * Lw / s, 0.5 * Lw / s - length)
        width = rng.uniform(0.6, 1.6) * H * q * shape.puff_scale      # the stroke's spread across
        r0 = 0.22 * H * q * shape.puff_scale                            # its blobs' radius
        bend = rng.uniform(-0.6, 0.6) * width
        hook = rng.uniform(-0.6, 0.6) * H * q                           # the head lifts or drops
        m = max(6, int(3 * length / r0))
        for _ in range(m):
            u = rng.uniform(0, 1)
            taper = math.sin(math.pi * min(1.0, 0.15 + u)) ** 0.7       # thick head at u≈0.35, thin tail
            off = across + bend * math.sin(math.pi * u) + rng.normal(0, 0.3) * width * taper
            p = w * (start + u * length) + c * off
            y = y0 + hook * (1 - u) ** 2 + rng.normal(0, 0.12) * H * q
            lobes.add((p[0], y, p[2]), r0 * rng.uniform(0.5, 1.2) * (0.4 + 0.6 * taper))
    return lobes.cluster(B, flatten=False)


_GENERATORS = {"cumulus": _cumulus, "congestus": _congestus, "stratocumulus": _stratocumulus,
               "stratus": _stratus, "cirrus": _cirrus}


# ---- presets ---------------------------------------------------------------

def _voxel_size(shape: CloudShape) -> float:
    """Default voxel size: 200 across a cumulus or congestus's longest side;
    a layer's thickness in 20 voxels (stratus 16, cirrus strands ~8 across)."""
    W, H, D = shape.resolved_size()
    if shape.type in ("cumulus", "congestus"):
        return max(W, H, D) / 200.0
    per_height = {"stratocumulus": 20.0, "stratus": 16.0, "cirrus": 24.0}[shape.type]
    return H / per_height


def proxy(shape: CloudShape, settings=None):
    """The seeded proxy of a shape (a SphereCluster, or a Mesh for stratus);
    ``settings`` (the type's preset by default, as applied to this size)
    sets how far below the base its lowest lobes reach."""
    shape.validate()
    if settings is None:
        settings = _applied(shape)
    rng = np.random.default_rng(np.random.SeedSequence([int(shape.seed), TYPES.index(shape.type)]))
    # The lobes reach below the base by the noise's reach and a voxel band, so
    # the cut leaves no dents (cumulus, congestus, the cells, stratus).
    below = _reach(settings) + 2.0 * _voxel_size(shape)
    return _GENERATORS[shape.type](shape, rng, below)


def _applied(shape: CloudShape):
    s = model.type_preset(shape.type)
    W, H, D = shape.resolved_size()
    f = (H if s.fit_by == "height" else max(W, H, D)) / s.reference_size
    return s.scaled(f)


def builtin(shape: CloudShape):
    """(proxy, settings) for ``model.build``: the type's preset sized to the
    shape (not refitted to the proxy's bounds: the lobes below the base and
    the cirrus's pre-stretched layout would skew that), with the flat base
    at the shape's base height and the wind along the shape's wind."""
    shape.validate()
    s = _applied(shape)
    s.fit = False
    s.voxel_size = _voxel_size(shape)
    s.base_height = shape.base_height if s.flat_base else None
    s.advection.wind = tuple(float(v) for v in shape.wind)
    if shape.puff_scale != 1.0:
        for L in s.layers:      # the noise follows the puffs
            L.amplitude *= shape.puff_scale
            L.scale *= shape.puff_scale
            L.frequency /= shape.puff_scale
    # Another seed, other noise too (a different prime stride per layer).
    for L in s.layers:
        L.seed = int(L.seed) + 7919 * (int(shape.seed) - 1)
    for f in (s.advection.field_a, s.advection.field_b):
        f.seed = int(f.seed) + 104729 * (int(shape.seed) - 1)
    s.preset = shape.type
    return proxy(shape, s), s


# ---- fields ----------------------------------------------------------------

FIELD_TYPES = ("cumulus", "congestus")


@dataclasses.dataclass
class FieldShape:
    """A field of clouds of one type over an area (the thesis's "sea of
    cumulus"): sizes from a power law N(D) ∝ D^-exponent between
    ``size_range`` × the type's size (cumulus fields' sizes follow one:
    Cahalan & Joseph 1989, exponent ~1.7 below a kilometre), placed by dart
    throwing without overlapping footprints, as many as ``coverage`` of the
    area needs (or ``count``)."""
    type: str = "cumulus"
    area: Tuple[float, float] = (150.0, 150.0)
    coverage: float = 0.2
    count: Optional[int] = None
    size: Optional[Vec3] = None          # the scale-1 cloud (default: the type's)
    size_range: Tuple[float, float] = (0.4, 1.6)
    exponent: float = 1.7
    base_height: float = 0.0
    puff_scale: float = 1.0
    wind: Vec3 = (1.0, 0.0, 0.0)
    seed: int = 1

    def validate(self) -> None:
        if self.type not in FIELD_TYPES:
            raise InputError(f"field type must be one of {', '.join(FIELD_TYPES)}, got '{self.type}'")
        if len(self.area) != 2 or not all(math.isfinite(v) and v > 0 for v in self.area):
            raise InputError(f"area must be two finite numbers > 0 (W,D), got {tuple(self.area)}")
        if not (math.isfinite(self.coverage) and 0 < self.coverage <= 1):
            raise InputError(f"coverage must be in (0, 1], got {self.coverage}")
        if self.count is not None and not (1 <= self.count <= 10000):
            raise InputError(f"count must be in [1, 10000], got {self.count}")
        lo, hi = self.size_range
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise InputError(f"size_range must be 0 < smallest <= largest, got {tuple(self.size_range)}")
        if not (math.isfinite(self.exponent) and self.exponent >= 0):
            raise InputError(f"exponent must be a finite number >= 0, got {self.exponent}")
        CloudShape(type=self.type, size=self.size, base_height=self.base_height, puff_scale=self.puff_scale,
                   wind=self.wind, seed=self.seed).validate()


def field_clouds(field: FieldShape) -> List[Tuple[CloudShape, Tuple[float, float]]]:
    """The field's clouds: (shape, (x, z) centre), largest first. Seeded."""
    field.validate()
    rng = np.random.default_rng(np.random.SeedSequence([int(field.seed), 977]))
    W0, H0, D0 = (field.size if field.size is not None else DEFAULT_SIZE[field.type])
    A = field.area[0] * field.area[1]
    lo, hi, b = field.size_range[0], field.size_range[1], field.exponent

    def draw() -> float:
        # inverse CDF of p(f) ∝ f^-b on [lo, hi]
        u = rng.uniform()
        if hi == lo:
            return lo
        if abs(b - 1) < 1e-9:
            return lo * (hi / lo) ** u
        e = 1 - b
        return (lo ** e + u * (hi ** e - lo ** e)) ** (1 / e)

    scales: List[float] = []
    covered = 0.0
    while (len(scales) < field.count) if field.count else (covered < field.coverage * A):
        f = draw()
        scales.append(f)
        covered += math.pi / 4 * W0 * D0 * f * f
        if len(scales) > 10000:
            raise InputError(f"coverage {field.coverage} of a {field.area[0]:g}x{field.area[1]:g} area needs "
                             f"more than 10000 clouds; use larger clouds (size) or a smaller area")
    scales.sort(reverse=True)
    placed: List[Tuple[float, float, float]] = []
    out = []
    for i, f in enumerate(scales):
        r = 0.5 * max(W0, D0) * f * 1.05
        for _ in range(400):
            x = rng.uniform(-0.5, 0.5) * field.area[0]
            z = rng.uniform(-0.5, 0.5) * field.area[1]
            if all((x - px) ** 2 + (z - pz) ** 2 >= (r + pr) ** 2 for px, pz, pr in placed):
                break
        else:
            raise InputError(f"coverage {field.coverage}: could not place cloud {i + 1} of {len(scales)} without "
                             f"overlapping the others; lower the coverage or enlarge the area")
        placed.append((x, z, r))
        shape = CloudShape(type=field.type, size=(W0 * f, H0 * f, D0 * f), base_height=field.base_height,
                           puff_scale=field.puff_scale, wind=field.wind, seed=int(field.seed) * 100003 + i + 1)
        out.append((shape, (x, z)))
    return out


def _translated(src, dx: float, dz: float):
    if isinstance(src, _core.SphereCluster):
        src.spheres = [_core.Sphere((s.center[0] + dx, s.center[1], s.center[2] + dz), s.radius)
                       for s in src.spheres]
        return src
    return src.scaled(1.0, (dx, 0.0, dz))


def field_voxel_size(field: FieldShape) -> float:
    """Default voxel of a field: the scale-1 cloud's longest side / 100 (a
    field is seen from afar; half a single cloud's resolution)."""
    return max(field.size if field.size is not None else DEFAULT_SIZE[field.type]) / 100.0


def build_field(field: FieldShape, voxel_size: Optional[float] = None, *, velocity_name: str = "vel",
                progress=None):
    """Models every cloud of the field at one voxel size (one index space,
    so they merge exactly). Returns the list of (shape, centre, Cloud)."""
    vs = voxel_size or field_voxel_size(field)
    _core.check_voxel_size(vs, "voxel_size")
    clouds = []
    items = field_clouds(field)
    for i, (shape, (x, z)) in enumerate(items):
        src, s = builtin(shape)
        s.voxel_size = vs
        s.velocity_name = velocity_name
        # the flat base's height and the wind's centre move with the proxy
        cloud = model.build(_translated(src, x, z), s)
        clouds.append((shape, (x, z), cloud))
        if progress:
            progress(f"cloud {i + 1}/{len(items)}: {shape.size[0]:.3g}x{shape.size[1]:.3g}x{shape.size[2]:.3g} "
                     f"at ({x:.4g}, {z:.4g}), {cloud.density.active_voxel_count:,} voxels")
    return clouds


def merge_field(clouds) -> List["_core.Grid"]:
    """One density, surface (and velocity) grid of a built field."""
    import json
    dens = _core.merge_grids([c.density for _, _, c in clouds], "max")
    surf = _core.merge_grids([c.surface for _, _, c in clouds], "min")
    out = [dens, surf]
    if all(c.velocity is not None for _, _, c in clouds):
        out.append(_core.merge_grids([c.velocity for _, _, c in clouds], "replace"))
    desc = json.dumps([{"size": list(s.size), "centre": [x, z], "seed": s.seed} for s, (x, z), _ in clouds])
    for g in out:
        # the first cloud's own model description is not the field's
        for k in list(g.metadata()):
            if k.startswith("cumulo_layer") or k in ("cumulo_model", "cumulo_scale_factor", "cumulo_source_sha256"):
                g.remove_metadata(k)
        g.set_metadata("cumulo_source", f"field of {len(clouds)} {clouds[0][0].type}")
        g.set_metadata("cumulo_field", desc)
    dens.name, surf.name = "density", "surface"
    return out


# ---- what a modelled cloud measures ---------------------------------------

def _components(mask: np.ndarray) -> int:
    """Number of 4-connected components of a 2-D mask (min-label
    propagation; no SciPy in the dependencies)."""
    big = mask.size + 1
    lab = np.where(mask, np.arange(mask.size).reshape(mask.shape), big)
    while True:
        prev = lab
        p = np.pad(lab, 1, constant_values=big)
        lab = np.minimum.reduce([lab, p[:-2, 1:-1], p[2:, 1:-1], p[1:-1, :-2], p[1:-1, 2:]])
        lab = np.where(mask, lab, big)
        if np.array_equal(lab, prev):
            break
    return int(len(np.unique(lab[mask])))


def _corr_length(tau: np.ndarray, axis_vec: np.ndarray, vs: float) -> float:
    """Where the τ map's autocorrelation along a horizontal direction (x, z)
    first drops below ½, world units (the FFT's circular autocorrelation of
    the zero-padded, mean-removed map)."""
    f = tau - tau[tau > 0].mean() * (tau > 0)
    nx, nz = f.shape
    F = np.fft.rfft2(f, s=(2 * nx, 2 * nz))
    ac = np.fft.irfft2(F * np.conj(F), s=(2 * nx, 2 * nz))
    ac /= ac[0, 0]
    for step in range(1, max(nx, nz)):
        i, k = int(round(step * axis_vec[0])), int(round(step * axis_vec[2]))
        if abs(i) >= nx or abs(k) >= nz:
            break
        if ac[i % (2 * nx), k % (2 * nz)] < 0.5:
            return step * vs * float(np.hypot(axis_vec[0], axis_vec[2]))
    return max(nx, nz) * vs


def properties(density, *, K: float = 8.0, base_height: Optional[float] = None,
               area: Optional[Tuple[float, float]] = None, wind: Vec3 = (1.0, 0.0, 0.0),
               threshold: float = 0.02) -> dict:
    """What a modelled cloud measures, for tests and for a TD checking a
    preset: size (of density > threshold), aspect H / max(W, D), the base
    (lowest y, the largest density below ``base_height``, the fraction of
    the footprint that sits on the base within two voxels), the spread
    (standard deviation) of the columns' tops, the vertical
    optical depth τ = K∫ρ dy of covered columns (median), the coverage of
    ``area`` (W, D centred on the cloud; default its footprint's box) by
    columns of τ > 1, the cells (4-connected patches of τ > 1) and their mean
    equivalent diameter, and the τ map's correlation lengths along and
    across ``wind``."""
    from .io import grid_to_dense
    f = grid_to_dense(density)
    rho = f.array
    vs = float(density.voxel_size[0])
    m = f.index_to_world
    y_of = lambda j: m[1, 1] * (f.origin[1] + j) + m[1, 3]  # noqa: E731
    x0, z0 = m[0, 0] * f.origin[0] + m[0, 3], m[2, 2] * f.origin[2] + m[2, 3]
    occ = rho > threshold
    if not occ.any():
        raise InputError(f"grid '{density.name}' has no density above {threshold}")
    ix, iy, iz = (np.nonzero(occ.any(axis=a))[0] for a in ((1, 2), (0, 2), (0, 1)))
    W, H, D = ((ix[-1] - ix[0] + 1) * vs, (iy[-1] - iy[0] + 1) * vs, (iz[-1] - iz[0] + 1) * vs)
    W, H, D = float(W), float(H), float(D)
    out = {"voxel_size": vs, "size": (W, H, D), "aspect": H / max(W, D),
           "base": float(y_of(iy[0])), "top": float(y_of(iy[-1]))}
    col = occ.any(axis=1)
    lowest = np.argmax(occ, axis=1).astype(float)    # first occupied j per column
    low = lowest[col]
    out["base_fraction"] = float(np.mean(low - low.min() <= 2.0))
    highest = (rho.shape[1] - 1 - np.argmax(occ[:, ::-1, :], axis=1)).astype(float)
    out["top_roughness"] = float(np.std(highest[col]) * vs)
    if base_height is not None:
        jb = (base_height - m[1, 3]) / m[1, 1] - f.origin[1]    # fractional index of the plane
        below = rho[:, : max(0, int(np.floor(jb - 1.0)) + 1), :]
        out["max_below_base"] = float(below.max()) if below.size else 0.0
    tau = K * rho.sum(axis=1) * vs
    covered = tau > 0.01
    out["tau_median"] = float(np.median(tau[covered]))
    if area is not None:
        cx, cz = x0 + vs * 0.5 * (ix[0] + ix[-1]), z0 + vs * 0.5 * (iz[0] + iz[-1])
        gx = x0 + vs * np.arange(rho.shape[0])
        gz = z0 + vs * np.arange(rho.shape[2])
        inside = (np.abs(gx - cx)[:, None] <= 0.5 * area[0]) & (np.abs(gz - cz)[None, :] <= 0.5 * area[1])
        n_area = (area[0] / vs) * (area[1] / vs)
        out["coverage"] = float(np.sum((tau > 1.0) & inside) / n_area)
    cells = _components(tau > 1.0)
    out["cells"] = cells
    out["cell_diameter"] = float(2.0 * math.sqrt(np.sum(tau > 1.0) * vs * vs / max(cells, 1) / math.pi))
    w = np.array([wind[0], 0.0, wind[2]], float)
    w /= np.linalg.norm(w)
    c = np.array([w[2], 0.0, -w[0]])
    out["length_along_wind"] = _corr_length(tau, w, vs)
    out["length_across_wind"] = _corr_length(tau, c, vs)
    return out
