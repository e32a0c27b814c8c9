"""Cloud modelling: proxy → level set → Cumulo noise layers → advection → fog.

Thesis chapter 4. The kernels are C++ (``cumulo._core``); this module holds
the settings, the presets, and the order of the steps::

    settings = cumulo.model.preset("thesis")
    cloud = cumulo.model.build("proxy.obj", settings)
    cumulo.io.write_vdb("cloud.vdb", cloud.grids())

Presets are written for a proxy whose longest side is ``reference_size``
world units; with ``fit=True`` (the default) every length (amplitude, offset,
scale, translate, advection strength, falloff) is multiplied by
``s = proxy size / reference_size`` and every frequency divided by it, so a
0.2-unit scan and a 50-unit Maya proxy get the same-looking cloud.
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import os
import time
from typing import Callable, List, Optional, Tuple, Union

from . import _core, settings as xmlset
from ._core import Grid, InputError, IoError

__all__ = ["Layer", "Field", "AdvectionSettings", "EvolutionSettings", "ModelSettings", "build_frames",
           "CLOUD_TYPES", "CLOUD_TYPE_SIZE", "type_preset",
           "preset", "PRESETS", "wind_flow",
           "load_settings", "Cloud", "build", "default_source", "level_set_from_source",
           "layer_to_core", "advection_to_core"]

Vec3 = Tuple[float, float, float]


@dataclasses.dataclass
class Layer:
    """One Cumulo displacement layer (thesis Table 4.1; see displace.h)."""
    octaves: float = 3.0
    fjump: float = 2.0
    roughness: float = 0.5
    frequency: float = 1.0
    gamma: float = 1.0
    amplitude: float = 0.0
    billow: float = 0.0
    scale: float = 1.0
    offset: float = 0.0
    translate: Vec3 = (0.0, 0.0, 0.0)
    seed: int = 1


@dataclasses.dataclass
class Field:
    """A fractal-noise scalar field whose gradient feeds the advection."""
    octaves: float = 2.0
    fjump: float = 2.0
    roughness: float = 0.5
    frequency: float = 1.0
    translate: Vec3 = (0.0, 0.0, 0.0)
    seed: int = 11


@dataclasses.dataclass
class AdvectionSettings:
    """v = strength · mask · ∇N_a × ∇N_b / (freq_a·freq_b), for ``time``."""
    enabled: bool = False
    strength: float = 0.0
    time: float = 1.0
    substeps: int = 0
    field_a: Field = dataclasses.field(default_factory=Field)
    field_b: Field = dataclasses.field(default_factory=lambda: Field(seed=12))
    mask: bool = False
    mask_from: Vec3 = (0.5, 1.0, 0.5)
    mask_to: Vec3 = (0.5, 0.0, 0.5)
    mask_space: str = "bounds"  # "bounds": points in [0,1]^3 of the proxy bounds; "world"
    # The large-scale wind, a linear divergence-free flow about the proxy's
    # centre (advect.h): ``shear`` is the wind's growth with height
    # along ``wind`` (per unit time: towers lean, streaks trail); ``stretch``
    # a strain rate pulling along ``wind`` and squeezing across it and
    # vertically by half each (cirrus fibres: features grow e^(stretch·time)
    # along the wind). Rates, so never rescaled by fit.
    wind: Vec3 = (1.0, 0.0, 0.0)
    shear: float = 0.0
    stretch: float = 0.0

    def moves(self) -> bool:
        return self.enabled and self.time > 0 and (self.strength > 0 or self.shear != 0 or self.stretch != 0)


@dataclasses.dataclass
class EvolutionSettings:
    """How a cloud evolves over a shot (``cumulo model --frames``,
    :func:`build_frames`): the advection's two noise fields (unmasked, no
    wind) at ``speed`` reference units per second, their pattern moving by
    ``drift`` reference units per second; the first frame's cloud carried
    by its characteristic map (evolve.h)."""
    speed: float = 0.08
    drift: Vec3 = (0.12, 0.0, 0.06)


@dataclasses.dataclass
class ModelSettings:
    voxel_size: Optional[float] = None   # world units; None: longest side / voxels_across
    voxels_across: float = 200.0
    half_width: float = 3.0              # narrow band, voxels
    reference_size: float = 10.0         # the proxy size the lengths below are written for
    fit: bool = True
    fit_by: str = "longest"              # "longest" side, or "height" (layers and fields: their thickness)
    density_falloff: float = 0.25        # depth over which density rises 0 → 1 (reference units)
    half_float: bool = False
    density_scale: float = 1.0           # the fog's interior value (thin ice clouds: a fraction)
    # A flat base at the condensation level: everything below base_height
    # (world units; None: the proxy's lowest point) is cut away after the
    # noise and the advection, so neither can bulge it.
    flat_base: bool = False
    base_height: Optional[float] = None
    closing_radius: Optional[float] = None  # world units; None: automatic (open meshes)
    layers: List[Layer] = dataclasses.field(default_factory=list)
    advection: AdvectionSettings = dataclasses.field(default_factory=AdvectionSettings)
    # The advection's flow as a vec3 grid of this name for motion blur, world
    # units per second (the advection's time in seconds): "vel" (Houdini,
    # Karma, Arnold), "velocity" (Blender); "" for none. Only with advection.
    velocity_name: str = "vel"
    evolution: EvolutionSettings = dataclasses.field(default_factory=EvolutionSettings)
    preset: str = "none"

    def scaled(self, s: float) -> "ModelSettings":
        """A copy with lengths × s and frequencies ÷ s."""
        out = copy.deepcopy(self)
        for L in out.layers:
            L.amplitude *= s
            L.offset *= s
            L.scale *= s
            L.frequency /= s
            L.translate = tuple(t * s for t in L.translate)
        a = out.advection
        a.strength *= s
        for f in (a.field_a, a.field_b):
            f.frequency /= s
            f.translate = tuple(t * s for t in f.translate)
        if a.mask_space == "world":
            pass  # world points are the user's: never rescaled
        out.evolution.speed *= s
        out.evolution.drift = tuple(d * s for d in out.evolution.drift)
        out.density_falloff *= s
        return out

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _thesis() -> ModelSettings:
    # Table 4.1 verbatim; advection after the layers, strongest at the base
    # (thesis §4: "the advection on the bottom part of the cloud is more
    # extensive than that on the top").
    return ModelSettings(
        preset="thesis",
        layers=[
            Layer(octaves=2, fjump=1, roughness=0.3, frequency=2.5, gamma=0.2, amplitude=1.8,
                  billow=0.1, scale=5, seed=1),
            Layer(octaves=2, fjump=3.2, roughness=0.24, frequency=3.5, gamma=0.4, amplitude=0.6,
                  billow=0.8, scale=4, seed=2),
            Layer(octaves=3.5, fjump=3.5, roughness=0.5, frequency=5, gamma=1, amplitude=0.2,
                  billow=0.6, scale=1, seed=3),
        ],
        advection=AdvectionSettings(
            enabled=True, strength=0.25, time=1.0,
            field_a=Field(octaves=2, fjump=2.2, roughness=0.5, frequency=1.2, seed=11),
            field_b=Field(octaves=2, fjump=2.2, roughness=0.5, frequency=1.5, seed=12),
            mask=True, mask_from=(0.5, 1.0, 0.5), mask_to=(0.5, 0.0, 0.5), mask_space="bounds"),
    )


def _smooth() -> ModelSettings:
    return ModelSettings(preset="none")


# ---- cloud types (cloudtypes.py generates their proxies) --------------------

CLOUD_TYPES = ("cumulus", "congestus", "stratocumulus", "stratus", "cirrus")

# W, H, D in world units: the sizes the types' presets are written for.
CLOUD_TYPE_SIZE = {
    "cumulus": (10.0, 5.5, 8.0),
    "congestus": (8.0, 13.0, 8.0),
    "stratocumulus": (40.0, 2.5, 40.0),
    "stratus": (40.0, 1.5, 40.0),
    "cirrus": (30.0, 1.2, 30.0),
}

# Cirrus: the strain's total stretch along the wind, e^(stretch·time).
CIRRUS_STRETCH = 4.0


def _flow(strength: float, freq_a: float, freq_b: float, **kw):
    """The types' advection: two 2-octave curl-noise fields (advect.h)."""
    return AdvectionSettings(enabled=True, strength=strength, time=1.0,
                             field_a=Field(octaves=2, fjump=2.2, roughness=0.5, frequency=freq_a, seed=11),
                             field_b=Field(octaves=2, fjump=2.2, roughness=0.5, frequency=freq_b, seed=12), **kw)


def type_preset(name: str) -> ModelSettings:
    """The model preset of a cloud type (cloudtypes.py builds its proxy),
    written for its CLOUD_TYPE_SIZE: its longest side, or for layered types
    its height, is ``reference_size``."""
    if name not in CLOUD_TYPES:
        raise InputError(f"unknown cloud type '{name}' (types: {', '.join(CLOUD_TYPES)})")
    W, H, D = CLOUD_TYPE_SIZE[name]
    if name in ("cumulus", "congestus"):
        ref = max(W, H, D)
        k = ref / 10.0     # lengths below are for a 10-unit cloud
        s = ModelSettings(
            preset=name, reference_size=ref, flat_base=True, density_falloff=0.2 * k,
            layers=[
                # big billows over the lobes, puffs on them, then voxel-level detail
                Layer(octaves=2, fjump=2.1, roughness=0.45, frequency=0.9 / k, gamma=0.45, amplitude=0.55 * k,
                      billow=0.0, scale=1, seed=1),
                Layer(octaves=2, fjump=2.3, roughness=0.4, frequency=2.6 / k, gamma=0.5, amplitude=0.22 * k,
                      billow=0.7, scale=0.4 * k, seed=2),
                Layer(octaves=3, fjump=2.4, roughness=0.5, frequency=7.0 / k, gamma=0.8, amplitude=0.07 * k,
                      billow=0.5, scale=0.1 * k, seed=3),
            ],
            advection=_flow(0.18 * k, 0.9 / k, 1.1 / k, mask=True, mask_from=(0.5, 1.0, 0.5),
                            mask_to=(0.5, 0.0, 0.5), mask_space="bounds",
                            shear=0.04 if name == "cumulus" else 0.06))
        return s
    if name == "stratocumulus":
        k = H / 2.5
        return ModelSettings(
            preset=name, reference_size=H, fit_by="height", flat_base=True, density_falloff=0.12 * k,
            layers=[
                Layer(octaves=2, fjump=2.2, roughness=0.45, frequency=0.8 / k, gamma=0.5, amplitude=0.35 * k,
                      seed=1),
                Layer(octaves=2, fjump=2.3, roughness=0.4, frequency=2.4 / k, gamma=0.55, amplitude=0.14 * k,
                      billow=0.6, scale=0.25 * k, seed=2),
                Layer(octaves=3, fjump=2.4, roughness=0.5, frequency=6.5 / k, gamma=0.8, amplitude=0.05 * k,
                      billow=0.5, scale=0.07 * k, seed=3),
            ],
            advection=_flow(0.12 * k, 0.5 / k, 0.6 / k))
    if name == "stratus":
        k = H / 1.5
        return ModelSettings(
            preset=name, reference_size=H, fit_by="height", flat_base=True, density_falloff=0.7 * k,
            layers=[
                # broad swells, then a fine soft texture (no billows: stratus has no cells)
                Layer(octaves=2, fjump=2.2, roughness=0.5, frequency=0.3 / k, gamma=1.0, amplitude=0.35 * k,
                      seed=1),
                Layer(octaves=3, fjump=2.3, roughness=0.5, frequency=2.0 / k, gamma=1.0, amplitude=0.025 * k,
                      billow=0.0, scale=0.3 * k, seed=2),
            ],
            # gentle: a stronger flow folds the top into wrinkles (0.3 did)
            advection=_flow(0.1 * k, 0.3 / k, 0.35 / k))
    # cirrus: ice, a few percent of a cumulus's extinction, stretched along the wind
    k = H / 1.2
    return ModelSettings(
        preset=name, reference_size=H, fit_by="height", flat_base=False, density_falloff=0.35 * k,
        density_scale=0.6,
        layers=[
            Layer(octaves=3, fjump=2.2, roughness=0.55, frequency=0.9 / k, gamma=0.9, amplitude=0.3 * k, seed=1),
            Layer(octaves=3, fjump=2.4, roughness=0.5, frequency=3.0 / k, gamma=1.0, amplitude=0.1 * k,
                  billow=0.3, scale=0.2 * k, seed=2),
        ],
        advection=_flow(0.25 * k, 0.6 / k, 0.7 / k, stretch=math.log(CIRRUS_STRETCH)))


PRESETS = {"thesis": _thesis, "none": _smooth,
           **{t: (lambda t=t: type_preset(t)) for t in CLOUD_TYPES}}


def preset(name: str) -> ModelSettings:
    if name not in PRESETS:
        raise InputError(f"unknown preset '{name}' (presets: {', '.join(sorted(PRESETS))})")
    return PRESETS[name]()


# ---- XML settings ----------------------------------------------------------

_F = xmlset.float_attr
_LAYER = {
    "octaves": _F(0, 16), "fjump": _F(0, min_exclusive=True), "roughness": _F(0),
    "frequency": _F(0, min_exclusive=True), "gamma": _F(0, min_exclusive=True),
    "amplitude": _F(0), "billow": _F(0), "scale": _F(0, min_exclusive=True), "offset": _F(),
    "translate": xmlset.vec3_attr(), "seed": xmlset.int_attr(0, 2**63 - 1),
}
_FIELD = {k: _LAYER[k] for k in ("octaves", "fjump", "roughness", "frequency", "translate", "seed")}
MODEL_SCHEMA = xmlset.Schema(
    attrs={
        "preset": xmlset.choice_attr(*PRESETS), "voxel_size": _F(0, min_exclusive=True),
        "voxels_across": _F(8, 20000), "half_width": _F(1, 64), "reference_size": _F(0, min_exclusive=True),
        "fit": xmlset.bool_attr(), "fit_by": xmlset.choice_attr("longest", "height"),
        "density_falloff": _F(0, min_exclusive=True), "density_scale": _F(0, min_exclusive=True),
        "flat_base": xmlset.bool_attr(), "base_height": _F(),
        "half_float": xmlset.bool_attr(), "closing_radius": _F(0, min_exclusive=True),
        "velocity_name": xmlset.str_attr(),
    },
    children={
        "layer": xmlset.Schema(attrs=_LAYER, repeat=True),
        "advection": xmlset.Schema(
            attrs={"enabled": xmlset.bool_attr(), "strength": _F(0), "time": _F(0),
                   "substeps": xmlset.int_attr(0, 1000), "wind": xmlset.vec3_attr(),
                   "shear": _F(), "stretch": _F()},
            children={
                "field_a": xmlset.Schema(attrs=_FIELD),
                "field_b": xmlset.Schema(attrs=_FIELD),
                "mask": xmlset.Schema(attrs={"from": xmlset.vec3_attr(), "to": xmlset.vec3_attr(),
                                             "space": xmlset.choice_attr("bounds", "world"),
                                             "enabled": xmlset.bool_attr()}),
            }),
        "evolution": xmlset.Schema(attrs={"speed": _F(0), "drift": xmlset.vec3_attr()}),
    })


def load_settings(path: Union[str, os.PathLike], base: Optional[ModelSettings] = None,
                  preset_name: Optional[str] = None) -> ModelSettings:
    """Model settings from XML. Starts from the preset ``preset_name`` (the
    command line's ``--preset``), else the file's ``preset`` attribute, else
    ``base``; a ``<layer>`` inherits unspecified attributes from the preset's
    layer at the same position, and the file's layers replace the preset's."""
    path = os.fspath(path)
    root = xmlset.parse_xml(path)
    xmlset.validate(root, MODEL_SCHEMA, path, "model")
    v = root.values
    name = preset_name or v.get("preset")
    s = preset(name) if name else (copy.deepcopy(base) if base else ModelSettings())
    for k in ("voxel_size", "voxels_across", "half_width", "reference_size", "fit", "fit_by",
              "density_falloff", "density_scale", "flat_base", "base_height", "half_float",
              "closing_radius", "velocity_name"):
        if k in v:
            setattr(s, k, v[k])
    layers = [c for c in root.children if c.tag == "layer"]
    if layers:
        new = []
        for i, c in enumerate(layers):
            L = copy.deepcopy(s.layers[i]) if i < len(s.layers) else Layer(seed=i + 1)
            for k, val in c.values.items():
                setattr(L, k, val)
            new.append(L)
        s.layers = new
    for c in root.children:
        if c.tag == "evolution":
            for k, val in c.values.items():
                setattr(s.evolution, k, val)
        if c.tag != "advection":
            continue
        a = s.advection
        a.enabled = c.values.get("enabled", True)
        for k in ("strength", "time", "substeps", "wind", "shear", "stretch"):
            if k in c.values:
                setattr(a, k, c.values[k])
        for sub in c.children:
            if sub.tag in ("field_a", "field_b"):
                f = getattr(a, sub.tag)
                for k, val in sub.values.items():
                    setattr(f, k, val)
            elif sub.tag == "mask":
                a.mask = sub.values.get("enabled", True)
                a.mask_from = sub.values.get("from", a.mask_from)
                a.mask_to = sub.values.get("to", a.mask_to)
                a.mask_space = sub.values.get("space", a.mask_space)
    return s


# ---- conversions to the C++ structs ----------------------------------------

def layer_to_core(L: Layer) -> "_core.NoiseLayer":
    c = _core.NoiseLayer()
    f = c.fractal
    f.octaves, f.fjump, f.roughness, f.frequency = L.octaves, L.fjump, L.roughness, L.frequency
    f.translate = tuple(L.translate)
    c.fractal = f
    c.amplitude, c.gamma, c.billow, c.scale, c.offset = L.amplitude, L.gamma, L.billow, L.scale, L.offset
    c.seed = int(L.seed)
    return c


def _field_to_core(F: Field) -> "_core.NoiseLayer":
    return layer_to_core(Layer(octaves=F.octaves, fjump=F.fjump, roughness=F.roughness,
                               frequency=F.frequency, translate=F.translate, seed=F.seed))


def advection_to_core(A: AdvectionSettings, bounds: Optional[Tuple[Vec3, Vec3]] = None) -> "_core.Advection":
    c = _core.Advection()
    c.field_a, c.field_b = _field_to_core(A.field_a), _field_to_core(A.field_b)
    c.strength, c.time, c.substeps = A.strength, A.time, int(A.substeps)
    c.masked = bool(A.mask)
    if A.mask:
        p0, p1 = A.mask_from, A.mask_to
        if A.mask_space == "bounds":
            if bounds is None:
                raise InputError("advection mask in 'bounds' space needs the proxy's bounds")
            lo, hi = bounds
            p0 = tuple(l + t * (h - l) for l, h, t in zip(lo, hi, p0))
            p1 = tuple(l + t * (h - l) for l, h, t in zip(lo, hi, p1))
        c.mask_from, c.mask_to = p0, p1
    if A.shear or A.stretch:
        c.linear, c.linear_origin = wind_flow(A, bounds)
    return c


def wind_flow(A: AdvectionSettings, bounds: Optional[Tuple[Vec3, Vec3]]) -> Tuple[Tuple[float, ...], Vec3]:
    """The linear flow L (row-major) and its origin (the bounds' centre)
    of the shear and the stretch along the horizontal wind direction w:
    L = shear·w⊗ŷ + stretch·(w⊗w − ½c⊗c − ½ŷ⊗ŷ), c = ŷ×w; trace 0."""
    wx, wz = float(A.wind[0]), float(A.wind[2])
    n = math.hypot(wx, wz)
    if not (n > 0 and math.isfinite(n)) or not math.isfinite(float(A.wind[1])):
        raise InputError(f"advection wind {tuple(A.wind)} needs a finite, non-zero horizontal direction")
    for k in ("shear", "stretch"):
        if not math.isfinite(getattr(A, k)):
            raise InputError(f"advection {k} must be a finite number, got {getattr(A, k)}")
    w = (wx / n, 0.0, wz / n)
    c = (w[2], 0.0, -w[0])        # ŷ × w: horizontal, across the wind
    y = (0.0, 1.0, 0.0)
    L = [[A.shear * w[i] * y[j] + A.stretch * (w[i] * w[j] - 0.5 * c[i] * c[j] - 0.5 * y[i] * y[j])
          for j in range(3)] for i in range(3)]
    if bounds is None:
        origin = (0.0, 0.0, 0.0)
    else:
        lo, hi = bounds
        origin = tuple(0.5 * (a + b) for a, b in zip(lo, hi))
    return tuple(v for row in L for v in row), origin


# ---- sources ---------------------------------------------------------------

def default_source() -> "_core.SphereCluster":
    """The built-in demo proxy: a sphere cluster with a flattened base."""
    return _core.default_cloud()


MESH_EXTENSIONS = (".obj", ".ply", ".off")
Source = Union[str, os.PathLike, "_core.SphereCluster", "_core.Mesh", Grid]


def _source_bounds_area(source) -> Tuple[Tuple[Vec3, Vec3], float, str]:
    """Bounds, surface area (for the memory estimate) and a description."""
    if isinstance(source, _core.SphereCluster):
        lo, hi = source.bounds()
        area = sum(4 * math.pi * s.radius ** 2 for s in source.spheres)
        return (tuple(lo), tuple(hi)), area, f"sphere cluster ({len(source.spheres)} spheres)"
    if isinstance(source, _core.Mesh):
        lo, hi = source.bounds()
        return (tuple(lo), tuple(hi)), source.surface_area(), "mesh"
    if isinstance(source, Grid):
        b = source.info()["world_bbox"]
        if b is None:
            raise InputError(f"level set '{source.name}' is empty")
        lo, hi = b
        ext = [h - l for l, h in zip(lo, hi)]
        area = 2 * (ext[0] * ext[1] + ext[1] * ext[2] + ext[0] * ext[2])
        return (tuple(lo), tuple(hi)), area, f"level set '{source.name}'"
    raise InputError(f"unsupported source {source!r}")


def _load_source(source):
    """Paths become meshes or level-set grids."""
    if isinstance(source, (str, os.PathLike)):
        path = os.fspath(source)
        ext = os.path.splitext(path)[1].lower()
        from .usd import split_prim_path
        usd_prim = split_prim_path(path)
        if usd_prim is not None:   # stage.usd:/World/proxy, a UsdGeomMesh
            from . import usd
            return usd.read_mesh(*usd_prim), usd_prim[0]
        if ext in MESH_EXTENSIONS:
            return _core.read_mesh(path), path
        if ext == ".vdb":
            grids = _core.read_vdb(path)
            for g in grids:
                if g.grid_class == "level set" and g.value_type == "float":
                    return g, path
            raise InputError(f"{path}: no float level-set grid (grids: "
                             f"{', '.join(g.name + ' [' + g.grid_class + ']' for g in grids)})")
        raise IoError(f"{path}: unknown proxy type '{ext}' (use .obj, .ply, .off or a .vdb level set)")
    return source, None


def _file_sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def level_set_from_source(source, voxel_size: float, half_width: float = 3.0,
                          closing_radius: Optional[float] = None) -> Tuple[Grid, dict]:
    """The base level set of a loaded source, and notes for the log."""
    notes: dict = {}
    if isinstance(source, _core.SphereCluster):
        g = _core.sphere_cluster_level_set(source, voxel_size, half_width)
    elif isinstance(source, _core.Mesh):
        g, rep = _core.mesh_to_level_set(source, voxel_size, half_width,
                                         -1.0 if closing_radius is None else closing_radius)
        notes = {"method": rep.method, "closed": rep.closed, "holes": rep.holes,
                 "widest_hole": rep.widest_hole, "closing_radius": rep.closing_radius,
                 "boundary_edges": rep.boundary_edges, "nonmanifold_edges": rep.nonmanifold_edges}
    elif isinstance(source, Grid):
        # levelSetRebuild into a new transform resamples to our voxel size.
        vs = source.voxel_size[0]
        if abs(vs - voxel_size) > 1e-6 * vs:
            notes["resampled_from"] = float(vs)
            g = _core.rebuild(source, half_width, half_width, 0.0, voxel_size)
        else:
            g = _core.rebuild(source, half_width, half_width)
        g.name = "surface"
    else:
        raise InputError(f"unsupported source {source!r}")
    return g, notes


# ---- the pipeline ----------------------------------------------------------

@dataclasses.dataclass
class Cloud:
    surface: Grid
    density: Grid
    settings: ModelSettings      # as applied (scaled)
    scale_factor: float
    voxel_size: float
    log: List[str]
    velocity: Optional[Grid] = None   # the advection's flow (ModelSettings.velocity_name)

    def grids(self) -> List[Grid]:
        return [self.density, self.surface] + ([self.velocity] if self.velocity is not None else [])


Progress = Callable[[str], None]


def build(source: Source, settings: Optional[ModelSettings] = None, *,
          progress: Optional[Progress] = None) -> Cloud:
    """Model a cloud from a proxy (mesh path or Mesh, VDB level set path or
    Grid, or SphereCluster)."""
    settings = copy.deepcopy(settings) if settings is not None else preset("thesis")
    say = progress or (lambda msg: None)
    loaded, path = _load_source(source)
    (lo, hi), area, desc = _source_bounds_area(loaded)
    if path:
        desc = f"{desc} {os.path.basename(path)}"
    size = max(h - l for l, h in zip(lo, hi))
    if not (size > 0 and math.isfinite(size)):
        raise InputError(f"{path or desc}: degenerate bounds {lo} – {hi}")
    fit_size = (hi[1] - lo[1]) if settings.fit_by == "height" else size
    if settings.fit_by not in ("longest", "height"):
        raise InputError(f"fit_by must be 'longest' or 'height', got '{settings.fit_by}'")
    if not (fit_size > 0):
        raise InputError(f"{path or desc}: fit_by height needs a proxy with a height, bounds {lo} – {hi}")
    if not (settings.density_scale > 0 and math.isfinite(settings.density_scale)):
        raise InputError(f"density_scale must be a finite number > 0, got {settings.density_scale}")
    if settings.base_height is not None and not math.isfinite(settings.base_height):
        raise InputError(f"base_height must be a finite number, got {settings.base_height}")
    s = fit_size / settings.reference_size if settings.fit else 1.0
    applied = settings.scaled(s)
    if applied.velocity_name in ("density", "surface"):
        raise InputError(f"velocity_name '{applied.velocity_name}' is the name of another grid")
    if applied.voxel_size is not None:
        _core.check_voxel_size(applied.voxel_size, "voxel_size")
        vs = applied.voxel_size
    elif isinstance(loaded, Grid):
        vs = loaded.voxel_size[0]
    else:
        vs = _core.default_voxel_size(lo, hi, applied.voxels_across)
    if size / vs > 20000:
        raise InputError(f"voxel_size {vs:g} gives {size / vs:.0f} voxels across the proxy (max 20000)")
    # Memory: the widest band any step needs, over the surface grown by the
    # layers' total reach.
    reach = sum(L.amplitude + max(L.offset, 0.0) for L in applied.layers)
    grown = area * ((size + 2 * reach) / size) ** 2 * (2.0 if applied.layers else 1.0)
    widest = max([L.amplitude + abs(L.offset) for L in applied.layers] + [0.0]) / vs
    _core.check_memory(_core.estimate_band_bytes(grown, vs, widest + 2 * applied.half_width + 2),
                       f"modelling at voxel size {vs:g}")
    log: List[str] = []

    def step(msg):
        log.append(msg)
        say(msg)

    t0 = time.perf_counter()
    surface, notes = level_set_from_source(loaded, vs, applied.half_width, applied.closing_radius)
    extra = "".join(f", {k}={v:.4g}" if isinstance(v, float) else f", {k}={v}" for k, v in notes.items())
    step(f"level set from {desc}: voxel {vs:.4g}, {surface.active_voxel_count} voxels{extra} "
         f"({time.perf_counter() - t0:.2f} s)")
    prev = None
    core_layers = []
    for i, L in enumerate(applied.layers):
        core_layers.append(layer_to_core(L))
        _core.validate_layer(core_layers[-1], f"layer {i + 1}")
    for i, core_layer in enumerate(core_layers):
        t = time.perf_counter()
        # Each layer hands the next one the band that one needs (one sweep
        # per layer); the last one a narrow band.
        nxt = core_layers[i + 1] if i + 1 < len(core_layers) else None
        surface = _core.displace(surface, core_layer, prev, applied.half_width, nxt)
        prev = core_layer
        band = f", band widened for layer {i + 2}" if nxt is not None else ""
        step(f"layer {i + 1}/{len(applied.layers)}: amplitude {applied.layers[i].amplitude:.4g}, "
             f"{surface.active_voxel_count} voxels{band} ({time.perf_counter() - t:.2f} s)")
    adv = None
    if applied.advection.moves():
        t = time.perf_counter()
        a = applied.advection
        adv = advection_to_core(a, (lo, hi))
        surface = _core.advect(surface, adv, applied.half_width)
        wind = f", shear {a.shear:.4g}, stretch {a.stretch:.4g} along {tuple(a.wind)}" if a.shear or a.stretch else ""
        step(f"advection: strength {a.strength:.4g}, time {a.time:g}{wind} ({time.perf_counter() - t:.2f} s)")
    if applied.flat_base:
        t = time.perf_counter()
        if applied.base_height is None:
            applied.base_height = lo[1]   # the proxy's lowest point, kept for build_frames
        base = applied.base_height
        surface = _core.cut_below(surface, base, applied.half_width)
        step(f"flat base at y = {base:.4g}, {surface.active_voxel_count} voxels ({time.perf_counter() - t:.2f} s)")
    t = time.perf_counter()
    density = _core.fog_from_level_set(surface, max(applied.density_falloff, vs), applied.density_scale)
    step(f"density: falloff {applied.density_falloff:.4g}, {density.active_voxel_count} active voxels "
         f"({time.perf_counter() - t:.2f} s)")
    surface.name = "surface"
    density.name = "density"
    velocity = None
    if adv is not None and applied.velocity_name:
        t = time.perf_counter()
        velocity = _core.velocity_grid(density, adv, applied.velocity_name)
        step(f"velocity: '{applied.velocity_name}', the advection's flow at {velocity.active_voxel_count} voxels "
             f"({time.perf_counter() - t:.2f} s)")
    meta = {"cumulo_version": "0.1.0", "cumulo_source": desc,
            "cumulo_model": json.dumps({"settings": settings.to_dict(), "scale_factor": s,
                                        "voxel_size": vs, "source": desc}, sort_keys=True),
            "cumulo_voxel_size": float(vs), "cumulo_scale_factor": float(s),
            "cumulo_preset": settings.preset}
    if path and os.path.isfile(path):
        meta["cumulo_source_sha256"] = _file_sha256(path)
    for i, L in enumerate(applied.layers):
        for k, v in dataclasses.asdict(L).items():
            meta[f"cumulo_layer{i + 1}_{k}"] = tuple(v) if isinstance(v, (tuple, list)) else v
    for g in (surface, density) + ((velocity,) if velocity is not None else ()):
        for k, v in meta.items():
            g.set_metadata(k, v)
        g.save_float_as_half = bool(applied.half_float)
    step(f"model done in {time.perf_counter() - t0:.2f} s")
    return Cloud(surface=surface, density=density, settings=applied, scale_factor=s,
                 voxel_size=vs, log=log, velocity=velocity)


# ---- evolution over a shot -------------------------------------------------

def build_frames(source: Source, settings: Optional[ModelSettings] = None, frames=(1,), fps: float = 24.0, *,
                 progress: Optional[Progress] = None):
    """Model the first of ``frames`` and evolve it through the others
    (``EvolutionSettings``): yields ``(frame, grids, seconds)`` in frame
    order, each frame's density, surface and (unless velocity_name is "")
    the flow that moves it, world units per second. Frame f is at time
    (f − first) / fps. The first costs a full model; each later one a
    step of the characteristic map and three samplings (evolve.h)."""
    frames = sorted(int(f) for f in frames)
    if not frames:
        raise InputError("no frames to model")
    if not (math.isfinite(fps) and fps > 0):
        raise InputError(f"fps must be a finite number > 0, got {fps}")
    e = (settings or ModelSettings()).evolution
    if not (math.isfinite(e.speed) and e.speed >= 0):   # refused before the model is built
        raise InputError(f"evolution speed must be a finite number >= 0, got {e.speed}")
    if not all(math.isfinite(d) for d in e.drift):
        raise InputError(f"evolution drift must be finite, got {tuple(e.drift)}")
    say = progress or (lambda msg: None)
    t0 = time.perf_counter()
    cloud = build(source, settings, progress=progress)
    e = cloud.settings.evolution   # as applied (scaled)
    flow = advection_to_core(dataclasses.replace(cloud.settings.advection, mask=False, shear=0.0, stretch=0.0))
    flow.strength, flow.time = float(e.speed), 1.0
    ev = _core.Evolution()
    ev.flow, ev.drift = flow, tuple(e.drift)
    ev.flat_base = bool(cloud.settings.flat_base)
    if ev.flat_base:
        ev.base_height = float(cloud.settings.base_height)   # build() resolved it
    if len(frames) == 1:
        yield frames[0], cloud.grids(), time.perf_counter() - t0
        return
    span = (frames[-1] - frames[0]) / fps
    reach = 2.0 * e.speed * span + 2.0 * cloud.voxel_size
    cmap = _core.CharacteristicMap(cloud.density, cloud.surface, ev, reach)
    name = cloud.settings.velocity_name
    # Every frame's velocity is the evolving flow (frame 1's too), so motion
    # blur matches the change from frame to frame.
    first = [cloud.density, cloud.surface] + ([cmap.velocity(cloud.density, name)] if name else [])
    for g in first:
        g.set_metadata("cumulo_frame", int(frames[0]))
        g.set_metadata("cumulo_time", 0.0)
    yield frames[0], first, time.perf_counter() - t0
    for f in frames[1:]:
        t = time.perf_counter()
        cmap.step((f - frames[0]) / fps - cmap.time)
        density, surface = cmap.density(), cmap.surface()
        grids = [density, surface] + ([cmap.velocity(density, name)] if name else [])
        for g in grids:
            g.set_metadata("cumulo_frame", int(f))
            g.set_metadata("cumulo_time", float(cmap.time))
            g.save_float_as_half = bool(cloud.settings.half_float)
        dt = time.perf_counter() - t
        say(f"frame {f}: evolved to t = {cmap.time:.4g} s, {density.active_voxel_count:,} voxels ({dt:.2f} s)")
        yield f, grids, dt
