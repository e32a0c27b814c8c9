"""Environment (dome) lights: light from the whole sky (issue 16).

A ``Light(type="environment")`` is a lat-long radiance map (an HDR image, or
a procedural sky of zenith, horizon and ground colours) around the scene. It
renders as ``samples`` distant lights, each with its own deep shadow map (so
the sky shadows the cloud), cached like every DSM:

- The map is cut into ``samples`` regions by the median cut of Debevec
  (2005, "A median cut algorithm for light probe sampling"): a region is
  split across its longer side (in angle) where its power is halved; the
  region split next is the one of most power × angular size (Debevec's
  order, power alone, spends the lights on a bright sun's pixels and leaves
  the sky a few huge regions).
- Each region becomes a distant light from its power-weighted mean direction,
  carrying the region's whole irradiance ``E = ∫ L dω`` (``I·C = E / 4π``,
  cumulo's units: a distant light of I gives the march ``I·p·4π``; so a map
  of radiance L gives what Mitsuba's ``envmap`` of L gives). Its phase is
  averaged over a disc of the region's solid angle (up to 90°), its shadow
  map averages the transmittance of its sub-regions' directions (soft
  shadows, light/dsm.cpp); with an anisotropic phase its scattering sums
  its sub-regions' phases and its map's directions are weighted by the
  phase each sends toward the camera (:func:`view_weighted`: the forward
  lobe's directions are the most shadowed ones).
- With ``multiple_scattering="full"`` the regions' photons are traced
  together into one source (render/multiple_scattering.h, a group source):
  the photon budget is the light's, not ``samples`` times it.
- The regions' passes are one EXR layer named after the light.

Orientation (docs/rendering.md, "Environment light"): OpenEXR's lat-long
convention (ImfEnvmap.h), which Mitsuba 3's ``envmap`` follows too: the top
row is +Y (up), the image's centre looks along +Z, its left quarter along
+X, its right quarter along −X, and its left and right edges along −Z.
``rotate`` turns the map about +Y by that many degrees (right-handed: +90
brings the centre's +Z to +X). Blender's equirectangular world (Z-up, the
centre along Blender's +X) is ``rotate=90`` in cumulo's Y-up world (a test
checks it against Cycles' mapping). A map in a ``<render up_axis="Z">``
file is still read Y-up: the map is the sky's picture, not a vector.
"""
from __future__ import annotations

import dataclasses
import math
import os
from typing import TYPE_CHECKING, List, Sequence, Tuple

from ._core import InputError, IoError

if TYPE_CHECKING:
    import numpy as np

__all__ = ["direction", "map_uv", "procedural_sky", "read_map", "radiance_map", "median_cut", "EnvSample",
           "expand", "view_weighted", "sample_names"]

#: The size of the procedural sky's map (width; the height is half).
SKY_WIDTH = 256
#: The most degrees a region's disc may have (LightDesc.angle's limit).
MAX_DISC = 90.0
#: The sub-regions over which a region's shadow map averages (dsm.cpp).
SHADOW_SPLIT = 8


def direction(u, v, rotate: float = 0.0):
    """The world direction (toward the sky) of map coordinates ``u``, ``v``
    in [0, 1] (v = 0 the top row): OpenEXR's lat-long, turned by ``rotate``
    degrees about +Y. Arrays in, arrays (..., 3) out."""
    import numpy as np
    u, v = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64))
    theta = v * math.pi                                         # from +Y
    phi = 2.0 * math.pi * u - math.radians(rotate)
    s = np.sin(theta)
    # u = 0.25 → +X, 0.5 → +Z, 0 and 1 → −Z (longitude π − 2πu, OpenEXR's).
    return np.stack([s * np.sin(phi), np.cos(theta), -s * np.cos(phi)], axis=-1)


def map_uv(d, rotate: float = 0.0):
    """The map coordinates (u, v) of world direction(s) ``d`` (toward the
    sky): the inverse of :func:`direction`."""
    import numpy as np
    d = np.asarray(d, dtype=np.float64)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    v = np.arccos(np.clip(d[..., 1], -1.0, 1.0)) / math.pi
    u = (np.arctan2(d[..., 0], -d[..., 2]) + math.radians(rotate)) / (2.0 * math.pi)
    return np.mod(u, 1.0), v


def procedural_sky(zenith: Sequence[float], horizon: Sequence[float], ground: Sequence[float],
                   width: int = SKY_WIDTH) -> "np.ndarray":
    """A lat-long map (height, width, 3) of a clear sky's gradient: above the
    horizon ``horizon + (zenith − horizon)·sin(elevation)^0.5`` (the sky
    pales toward the horizon over its lower third, as a clear sky does),
    below it the ``ground`` colour, uniform (the ground's light; 0: none)."""
    import numpy as np
    h = width // 2
    v = (np.arange(h) + 0.5) / h
    elev = math.pi * (0.5 - v)                       # +π/2 at the top row
    t = np.sqrt(np.clip(np.sin(elev), 0.0, 1.0))[:, None]
    z, hz, g = (np.asarray(c, dtype=np.float64) for c in (zenith, horizon, ground))
    rows = np.where((elev > 0)[:, None], hz + (z - hz) * t, g)
    return np.ascontiguousarray(np.broadcast_to(rows[:, None, :], (h, width, 3)))


def read_map(path: str, working_space: str, colorspace: str = "", where: str = "") -> "np.ndarray":
    """A lat-long map file as (height, width, 3) radiance in the working
    space (an EXR or HDR through OIIO and OpenColorIO, cumulo.color). A
    missing file, an aspect other than 2:1, or negative or non-finite
    values are an error naming the light."""
    import numpy as np
    from . import color
    if not os.path.exists(path):
        raise IoError(f"{where}map '{path}': no such file")
    img = color.read_image(path, working_space, colorspace)
    a = np.asarray(img.array, dtype=np.float64)
    ch = list(img.channels)
    if a.ndim != 3 or a.shape[1] != 2 * a.shape[0]:
        raise InputError(f"{where}map '{path}': {a.shape[1]}x{a.shape[0]} is not a lat-long map "
                         "(its width must be twice its height)")
    if all(c in ch for c in "RGB"):
        rgb = a[..., [ch.index(c) for c in "RGB"]]
    else:
        rgb = np.repeat(a[..., :1], 3, axis=2)   # one channel: grey
    if not np.all(np.isfinite(rgb)) or (rgb < 0).any():
        raise InputError(f"{where}map '{path}': values must be finite and >= 0")
    return rgb


def pixel_solid_angles(h: int, w: int) -> "np.ndarray":
    """Each row's pixel solid angle (h,), exact for the row's band."""
    import numpy as np
    edges = np.cos(np.arange(h + 1) * math.pi / h)
    return (edges[:-1] - edges[1:]) * (2.0 * math.pi / w)


def _cut(power: "np.ndarray", region, n: int) -> list:
    """``region`` (y0, y1, x0, x1) of a lat-long map of per-pixel ``power``
    cut into at most ``n`` rectangles: the one of most power × angular size
    split first, across its longer side in angle, where its power is halved
    (Debevec 2005's cut; his order, power alone, spends every light on a
    bright sun's pixels and leaves the sky a few huge regions, whose one
    shadow direction and phase are then far from the truth: a region's
    error grows with its power and its size)."""
    import numpy as np
    h, w = power.shape
    sat = np.zeros((h + 1, w + 1))
    sat[1:, 1:] = power.cumsum(0).cumsum(1)

    def total(r):
        y0, y1, x0, x1 = r
        return sat[y1, x1] - sat[y0, x1] - sat[y1, x0] + sat[y0, x0]

    def sides(r):
        # In angle: rows span π/h each; columns 2π/w times the cosine of
        # the region's mid latitude.
        y0, y1, x0, x1 = r
        lat = math.pi * (0.5 - 0.5 * (y0 + y1) / h)
        return (x1 - x0) * 2.0 * math.pi / w * math.cos(lat), (y1 - y0) * math.pi / h

    def score(r):
        return total(r) * math.hypot(*sides(r))

    regions = [tuple(region)]
    while len(regions) < n:
        best = None
        for i, r in enumerate(regions):
            y0, y1, x0, x1 = r
            if total(r) > 0.0 and (y1 - y0 >= 2 or x1 - x0 >= 2) and (best is None or score(r) > score(regions[best])):
                best = i
        if best is None:
            break
        y0, y1, x0, x1 = r = regions[best]
        across, down = sides(r)
        half = 0.5 * total(r)
        if (across >= down and x1 - x0 >= 2) or y1 - y0 < 2:
            cuts = np.array([total((y0, y1, x0, x)) for x in range(x0 + 1, x1)])
            k = x0 + 1 + int(np.argmin(np.abs(cuts - half)))
            regions[best:best + 1] = [(y0, y1, x0, k), (y0, y1, k, x1)]
        else:
            cuts = np.array([total((y0, y, x0, x1)) for y in range(y0 + 1, y1)])
            k = y0 + 1 + int(np.argmin(np.abs(cuts - half)))
            regions[best:best + 1] = [(y0, k, x0, x1), (k, y1, x0, x1)]
    return regions


def _mean_direction(power, dw, rect, rotate, h, w):
    """The power-weighted mean direction (toward the sky) of a rectangle
    (its solid-angle centroid when it has no power), normalised."""
    import numpy as np
    y0, y1, x0, x1 = rect
    vv = (np.arange(y0, y1) + 0.5) / h
    uu = (np.arange(x0, x1) + 0.5) / w
    dirs = direction(uu[None, :], vv[:, None], rotate)
    wgt = power[y0:y1, x0:x1]
    if not (wgt.sum() > 0.0):
        wgt = np.broadcast_to(dw[y0:y1, None], wgt.shape)
    m = (dirs * wgt[..., None]).sum(axis=(0, 1))
    n = float(np.linalg.norm(m))
    if n <= 1e-9 * float(wgt.sum()):   # a region all round the sky: its centre
        m = direction(0.5 * (x0 + x1) / w, 0.5 * (y0 + y1) / h, rotate)
        n = float(np.linalg.norm(m))
    return m / n


@dataclasses.dataclass
class EnvSample:
    """One region of the map as a distant light."""
    direction: Tuple[float, float, float]   # the way its light travels (toward the scene)
    irradiance: Tuple[float, float, float]  # E = ∫ L dω over the region, RGB
    solid_angle: float                      # sr
    pixels: int
    # Its sub-regions' directions and shares of its power, (x, y, z, w):
    # what its shadow map averages over (Light.shadow_directions).
    shadow_directions: Tuple[Tuple[float, float, float, float], ...] = ()


def median_cut(rgb: "np.ndarray", samples: int, rotate: float = 0.0) -> List[EnvSample]:
    """The map cut into at most ``samples`` regions (:func:`_cut`: halves
    of equal power, the region of most power × size split first): each as
    an :class:`EnvSample`. Regions of no power give no sample."""
    import numpy as np
    h, w = rgb.shape[:2]
    dw = pixel_solid_angles(h, w)
    lum = rgb @ np.array([0.2126, 0.7152, 0.0722])
    power = np.maximum(lum, 0.0) * dw[:, None]
    out = []
    for rect in _cut(power, (0, h, 0, w), samples):
        y0, y1, x0, x1 = rect
        sub = rgb[y0:y1, x0:x1]
        om = np.broadcast_to(dw[y0:y1, None], sub.shape[:2])
        E = (sub * om[..., None]).sum(axis=(0, 1))
        if not (E.max() > 0.0):
            continue
        m = _mean_direction(power, dw, rect, rotate, h, w)
        out.append(EnvSample(direction=tuple(float(c) for c in -m), irradiance=tuple(float(c) for c in E),
                             solid_angle=float(om.sum()), pixels=int((y1 - y0) * (x1 - x0)),
                             shadow_directions=_sub_directions(power, dw, rect, rotate, h, w)))
    return out


def _sub_directions(power, dw, rect, rotate, h, w) -> tuple:
    """A region's SHADOW_SPLIT sub-regions (the same cut) as (x, y, z, w):
    the way each one's light travels and its share of the region's power,
    for a shadow map that averages its transmittance over the region (one
    direction darkens thin parts seen from many angles: dsm.cpp, soft
    shadows). A region whose power is in one sub-region (a sun's few
    pixels in a region of black sky) gets that one direction: its shadow
    is hard, not its disc's (a distant light's wide disc is soft)."""
    subs = [r for r in _cut(power, rect, SHADOW_SPLIT) if power[r[0]:r[1], r[2]:r[3]].sum() > 0.0]
    total = sum(float(power[r[0]:r[1], r[2]:r[3]].sum()) for r in subs)
    out = []
    for r in subs:
        d = -_mean_direction(power, dw, r, rotate, h, w)
        out.append((float(d[0]), float(d[1]), float(d[2]), float(power[r[0]:r[1], r[2]:r[3]].sum()) / total))
    return tuple(out)


def _table_value(table, c: float) -> float:
    """A phase table (cumulo._core.phase_table) at cos θ = c, read as the
    kernel reads it (kernels/phase.h: s = ((1 − c)/2)^¼, linear)."""
    n = len(table)
    x = (0.5 * (1.0 - max(-1.0, min(1.0, c)))) ** 0.25 * (n - 1)
    i = min(int(x), n - 2)
    return float(table[i] + (table[i + 1] - table[i]) * (x - i))


def view_weighted(light, toward_camera, point_table) -> "object":
    """A region's light (from :func:`expand`) as the camera sees it through
    an anisotropic phase: its single scattering sums its sub-directions'
    phases, each by its own angle to the ray (``phase_directions``: the
    region's sub-directions and power shares), and its shadow map's
    sub-directions are weighted by the phase each scatters toward
    ``toward_camera`` (a vector from the cloud to the camera),
    w'_m ∝ w_m p(ω_m · ω_cam). Seen along ω_cam its single scattering is
    then Σ_m w_m p_m · Σ_m w'_m T_m = Σ_m w_m p_m T_m, the sum of its
    sub-directions as separate lights. ``point_table`` is the light's phase
    table for a disc of 0° (cumulo._core.phase_table), what the march reads
    at each sub-direction.

    Why: within a region the phase and the shadow are correlated. The
    directions a forward lobe sends toward the camera come from behind the
    cloud and cross it, so they are the most shadowed; a phase averaged
    over the region times a shadow averaged over it is then too bright, the
    centre's phase times that shadow too dark (the demo cloud under the
    plain sky, dual phase, single scattering: 0.946 of Mitsuba at 16
    samples; BENCHMARKS.md). Elsewhere in the frame each pixel has its own
    phases, and only the shadow's weights are ω_cam's.

    An isotropic phase, a region of one direction (a sun) or a camera at the
    cloud's centre give the light back unchanged. The multiple-scattering
    photons are emitted by the unweighted light (cumulo.render keeps it):
    its source is view-independent, so its cache survives a camera move,
    whereas these maps are rebuilt when the camera's direction from the
    cloud changes. Octaves (multiple_scattering="octaves") read one phase
    per octave about the light's direction: cumulo.render leaves their
    regions unweighted."""
    import numpy as np
    dirs = light.shadow_directions
    if len(dirs) < 2:
        return light
    wo = np.asarray(toward_camera, dtype=float)
    n = float(np.linalg.norm(wo))
    if not (n > 0.0) or not math.isfinite(n):
        return light
    wo = wo / n
    if all(v == 1.0 for v in point_table):   # isotropic
        return light
    p = [_table_value(point_table, float(np.dot(d[:3], wo))) for d in dirs]
    total = sum(d[3] * q for d, q in zip(dirs, p))
    if not (total > 0.0):
        return light
    weighted = tuple((d[0], d[1], d[2], d[3] * q / total) for d, q in zip(dirs, p))
    return dataclasses.replace(light, shadow_directions=weighted, phase_directions=tuple(dirs))


def disc_angle(solid_angle: float) -> float:
    """The angular diameter (degrees) of a disc of ``solid_angle``, at most
    MAX_DISC."""
    c = max(-1.0, 1.0 - solid_angle / (2.0 * math.pi))
    return min(MAX_DISC, math.degrees(2.0 * math.acos(c)))


def sample_names(name: str, n: int) -> List[str]:
    """The names of an environment light's directions: ``<name>_e00`` ..."""
    return [f"{name}_e{k:02d}" for k in range(n)]


def radiance_map(light, working_space: str, frame: int = 1) -> "np.ndarray":
    """The light's lat-long radiance (before intensity and colour): its map
    file, or its procedural sky."""
    where = f"light '{light.name}': "
    if light.map:
        from .frames import frame_file
        return read_map(frame_file(os.fspath(light.map), frame), working_space, light.map_colorspace, where)
    for field in ("zenith", "horizon", "ground"):
        v = getattr(light, field)
        if len(v) != 3 or not all(math.isfinite(c) and c >= 0 for c in v):
            raise InputError(f"{where}{field} must be three numbers >= 0")
    return procedural_sky(light.zenith, light.horizon, light.ground)


def expand(light, working_space: str, frame: int = 1, taken: Sequence[str] = ()) -> Tuple[list, List[EnvSample]]:
    """An environment light as its distant lights (cumulo.render.Light, in
    the order of the regions' power) and the regions they stand for.
    ``taken``: the scene's other light names, which its directions may not
    reuse."""
    where = f"light '{light.name}': "
    if not isinstance(light.samples, int) or isinstance(light.samples, bool) or not 1 <= light.samples <= 64:
        raise InputError(f"{where}samples must be a whole number in 1..64 (got {light.samples!r})")
    if not (math.isfinite(light.rotate)):
        raise InputError(f"{where}rotate must be a finite number of degrees")
    if not (math.isfinite(light.intensity) and light.intensity >= 0):
        raise InputError(f"{where}intensity must be finite and >= 0")
    if len(light.color) != 3 or not all(math.isfinite(c) and c >= 0 for c in light.color):
        raise InputError(f"{where}color must be three numbers >= 0")
    rgb = radiance_map(light, working_space, frame)
    regions = median_cut(rgb, light.samples, light.rotate)
    regions.sort(key=lambda r: -(0.2126 * r.irradiance[0] + 0.7152 * r.irradiance[1] + 0.0722 * r.irradiance[2]))
    names = sample_names(light.name, len(regions))
    for n in names:
        if n in taken:
            raise InputError(f"{where}its directions are named {names[0]} ... {names[-1]}, and the scene has "
                             f"another light named '{n}'")
    out = []
    four_pi = 4.0 * math.pi
    for n, r in zip(names, regions):
        c = tuple(light.color[i] * r.irradiance[i] / four_pi for i in range(3))
        out.append(dataclasses.replace(light, name=n, type="distant", direction=r.direction, color=c,
                                       angle=disc_angle(r.solid_angle), map=None,
                                       shadow_directions=r.shadow_directions))
    if not out:
        # A black sky: one light of no power keeps the pass (and the layer).
        out.append(dataclasses.replace(light, name=names[0] if names else f"{light.name}_e00", type="distant",
                                       direction=(0.0, -1.0, 0.0), color=(0.0, 0.0, 0.0), map=None, shadow="none"))
    return out, regions
