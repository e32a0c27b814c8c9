"""Lights, deep shadow maps and the ray-marching renderer (thesis ch. 3–4).

Scene objects you can build and change in a script, the same as the XML
render settings (``cumulo render settings.xml``)::

    scene = cumulo.render.Scene(volume="cloud.vdb",
                                camera=cumulo.render.Camera(position=(0, 3, 24), aim=(0, 2, 0)),
                                lights=[cumulo.render.Light("key", direction=(-0.5, -0.7, -0.4))])
    result = cumulo.render.render(scene)
    cumulo.render.write_outputs(result, exr="out/cloud.exr", png="out/cloud.png")

Conventions: world right-handed, Y up; the camera looks down its −Z; a
distant light's ``direction`` is the way its light travels. Radiance follows
thesis eqs. 3.5–3.10: per step ``ΔT = exp(−K ρ Δs)``,
``L += T (1 − ΔT) Σ_l I_l C_l C^S p(θ) exp(−K_dsm,l DSM_l)``, with the phase
p × 4π of ``phase`` (``hg`` with ``phase_g`` = 0, the default, is isotropic:
the thesis; ``dual``, ``mie``: cloud phases), averaged over a distant light's
disc (``angle``).
EXR channels: ``R G B A`` (premultiplied), ``<light>.R/G/B`` per light (they
sum to the beauty) and ``Z``: the opacity-weighted mean camera depth
``Σ w_i z_i / Σ w_i`` with ``w_i = T_i (1 − ΔT_i)``, 0 where ``A = 0``. The
flat and deep EXRs' headers hold the camera: ``worldToCamera``,
``worldToNDC`` (Nuke's convention, docs/rendering.md) and ``cumulo/camera/*``.
"""
from __future__ import annotations

import concurrent.futures
import copy
import dataclasses
import json
import os
import time
from typing import TYPE_CHECKING, Callable, List, Optional, Sequence, Tuple, Union

# numpy is imported in the functions that use it: a render that needs none
# (EXR and PNG out, no deep statistics) starts 0.05 s sooner without it.
if TYPE_CHECKING:
    import numpy as np
from . import _core, color, settings as xmlset
from .cameras import FILM_GATES, LENS_FIELDS, to_y_up
from ._core import Grid, InputError, IoError, ParseError
from .frames import frame_file

__all__ = ["Camera", "Light", "RenderSettings", "Scene", "RenderResult", "render", "write_outputs",
           "load_scene", "apply_overrides", "quick_look", "lights_from_points", "frame_path", "light_pass", "rgb_pack",
           "to_core", "horizontal_fov", "LENS_FIELDS"]

Vec3 = Tuple[float, float, float]


@dataclasses.dataclass
class Camera:
    position: Vec3 = (0.0, 0.0, 10.0)
    aim: Vec3 = (0.0, 0.0, 0.0)
    up: Vec3 = (0.0, 1.0, 0.0)
    # The lens, one way (docs/cameras.md): fov alone, or focal with one
    # tool's film gate; None: not given. Giving two ways is an InputError.
    fov: Optional[float] = None       # horizontal, degrees; 45 when no lens is given
    focal: Optional[float] = None     # focal length, mm
    aperture: Optional[float] = None  # Maya horizontal film aperture, inches (1.417 with focal alone)
    vertical_aperture: Optional[float] = None     # Maya vertical film aperture, inches
    aperture_mm: Optional[float] = None           # Houdini / Nuke horizontal aperture, mm (USD: cameras.usd_lens)
    vertical_aperture_mm: Optional[float] = None  # Nuke vertical aperture, mm
    sensor_width_mm: Optional[float] = None       # Blender sensor width, mm
    sensor_height_mm: Optional[float] = None      # Blender sensor height, mm
    # The image side the gate spans: horizontal (width), vertical (the
    # gate's height spans the height) or auto: Blender's AUTO for
    # sensor_width_mm (the larger side), the width for the others.
    fit: str = "auto"
    width: int = 640
    height: int = 360
    near: float = 1e-3
    far: float = 1e30


@dataclasses.dataclass
class Light:
    name: str = "key"
    type: str = "distant"             # distant | spot | point | environment
    direction: Vec3 = (0.0, -1.0, 0.0)
    position: Vec3 = (0.0, 10.0, 0.0)
    color: Vec3 = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    cone: float = 40.0                # spot: full angle, degrees
    penumbra: float = 5.0
    decay: str = "none"               # none | linear | quadratic
    dsm_k: Optional[float] = None     # None: the render's K (physically consistent shadows)
    shadow: str = "frustum"           # frustum | box | none
    resolution: Tuple[int, int, int] = (256, 256, 256)
    box_voxel_size: float = 0.0       # 0: two density voxels
    gobo: Optional[str] = None        # image; 'name.####.png' takes the frame number
    gobo_channel: str = "alpha"       # alpha | luminance
    gobo_colorspace: str = ""         # the gobo file's colour space; "": the file's own, else sRGB for 8/16-bit
    gobo_point: Vec3 = (0.0, 0.0, 0.0)
    gobo_normal: Vec3 = (0.0, 1.0, 0.0)
    gobo_up: Vec3 = (0.0, 0.0, -1.0)
    gobo_size: Tuple[float, float] = (10.0, 10.0)
    angle: float = 0.53               # distant: angular diameter, degrees (the sun's; <= 90); phase averaged over it
    # Distant: (x, y, z, weight) directions whose mean transmittance its
    # shadow map holds (an environment light's regions set them); (): its
    # disc's, where the disc is wider than 2 degrees (docs/rendering.md).
    shadow_directions: Tuple[Tuple[float, float, float, float], ...] = ()
    # Distant: (x, y, z, weight) directions whose phases its single
    # scattering sums (an environment light's regions, weighted toward the
    # camera, set them); (): its direction's phase, averaged over its disc.
    phase_directions: Tuple[Tuple[float, float, float, float], ...] = ()
    # The phase its scattering sees; None: the render's (RenderSettings.phase ...).
    phase: Optional[str] = None       # isotropic | hg | dual | mie
    phase_g: Optional[float] = None
    phase_g2: Optional[float] = None
    phase_w: Optional[float] = None
    droplet_um: Optional[float] = None
    multiple_scattering: Optional[str] = None  # none | octaves | full; None: the render's
    # Environment (dome) light (cumulo.environment): a lat-long map (EXR/HDR;
    # OpenEXR's orientation, turned by rotate degrees about +Y), else the
    # procedural sky of zenith, horizon and ground colours; rendered as
    # `samples` distant lights (median-cut regions), each with its DSM.
    map: Optional[str] = None         # 'sky.####.exr' takes the frame number
    map_colorspace: str = ""          # the map file's colour space; "": the file's own
    samples: int = 16
    rotate: float = 0.0
    zenith: Vec3 = (0.10, 0.22, 0.55)
    horizon: Vec3 = (0.45, 0.55, 0.70)
    ground: Vec3 = (0.0, 0.0, 0.0)


@dataclasses.dataclass
class RenderSettings:
    step: float = 1.0                 # march step, density voxels
    step_world: float = 0.0           # > 0: march step in world units instead
    K: float = 1.0                    # extinction per unit density per world unit
    density_scale: float = 1.0
    cutoff: float = 1e-3
    color: Vec3 = (1.0, 1.0, 1.0)     # material colour C^S
    # The phase function (docs/rendering.md): dual = (1 - w) HG(g) + w HG(g2),
    # a cloud's forward lobe and back-scatter (the default); hg; isotropic,
    # the thesis's model; mie: water droplets of droplet_um (Jendersie &
    # d'Eon 2023, 5-50 um).
    phase: str = "dual"               # isotropic | hg | dual | mie
    phase_g: float = 0.8
    phase_g2: float = -0.4
    phase_w: float = 0.3
    droplet_um: float = 20.0
    # Multiple scattering (docs/rendering.md): none (single scattering, the
    # thesis); octaves (Hillaire 2016 after Wrenninge et al. 2013): octave i
    # scales the light's optical depth by octave_extinction^i, its weight by
    # octave_scattering^i and the phase's g by octave_eccentricity^i, about
    # single scattering's cost; or full (the default): photons traced from
    # each light through the cloud into a coarse source grid the march reads
    # (render/multiple_scattering.h), cached beside the DSMs.
    # The thesis's look: multiple_scattering="none", phase="isotropic".
    multiple_scattering: str = "full"
    # None: the values fitted to Mitsuba's full multiple scattering for the
    # octave model octave_camera picks (BENCHMARKS.md): N / a / b / c
    # 5 / 0.45 / 1.0 / 0.65 for the light's octaves, 3 / 0.4 / 0.7 / 0.5 with
    # octave_camera.
    octaves: Optional[int] = None
    octave_extinction: Optional[float] = None
    octave_scattering: Optional[float] = None
    octave_eccentricity: Optional[float] = None
    # Octaves: False (the default), only the light's optical depth is scaled
    # (Hillaire 2016: one march as single scattering's, deep output allowed);
    # True, the camera ray's extinction too (Wrenninge et al. 2013: the
    # camera sees deeper into the cloud per octave, brighter front-lit,
    # ~2x single scattering's march).
    octave_camera: bool = False
    # Octaves with octave_camera: once the camera no longer sees octaves
    # 0..j-1 (deep in the cloud), a march sample stands for
    # floor(1/octave_extinction^j) steps; False: every step (the reference
    # the strides are measured against).
    octave_strides: bool = True
    ms_photons: int = 1 << 20         # full: photons per light
    # Full: the source grid's cell, density voxels; 0: about 3/4 of a mean
    # free path at the densest value, 2..8 (render/multiple_scattering.h ms_cell).
    ms_voxel: int = 0
    ms_max_bounces: int = 4096        # full: the most scatterings a photon's walk takes
    # Full: light a phase scatters by less than this many degrees counts as
    # unscattered (delta-M, Wiscombe 1977): a droplet's forward peak flies
    # on with the sun's light instead of sitting in the source's ~18° bins.
    # 0: off; isotropic phases are never truncated.
    ms_delta_m: float = 3.0
    # Ground bounce (full multiple scattering): a diffuse plane at y =
    # ground_height below the cloud's base, lit by the distant lights (sun,
    # sky) with the cloud's shadow on it, its light traced with the photons.
    ground: bool = False
    ground_height: float = 0.0
    ground_albedo: Vec3 = (0.2, 0.2, 0.2)  # grass ~0.2, sea ~0.06, snow ~0.8
    ground_radius: float = 0.0        # the disc around the cloud; 0: automatic
    seed: int = 1
    jitter: bool = True
    dsm_step: float = 1.0             # DSM accumulation step, density voxels
    # A shadow map is looked up along a camera ray at most this many of its
    # voxels apart, the optical depth interpolated between (a box map of
    # ten-voxel cells is not read at every step); 0: at every step.
    dsm_lookup_spacing: float = 0.5
    dsm_cache: Optional[str] = None   # folder; unchanged DSMs are read back
    half: bool = True                 # EXR colour as half
    # The flat EXR's compression (OpenEXR's: none, rle, zips, zip, piz,
    # pxr24, b44, b44a, dwaa, dwab) and, for zip and zips, zlib's level 1..9
    # (0: OpenEXR's default, 4; 1 writes an HD frame in ~3/4 the time, ~6 %
    # larger).
    compression: str = "zip"
    zip_level: int = 0
    # Colour management (docs/color.md): every colour above and the
    # background are numbers in working_space (an OCIO scene-linear space);
    # the PNG leaves it through the config's display and view ("" = defaults).
    working_space: str = "lin_rec709"
    display: str = ""
    view: str = ""
    background: Vec3 = (0.0, 0.0, 0.0)  # PNG preview background (working space)
    # The EXR layer of each light's pass: "{light}" gives key.R; "C_{light}"
    # gives C_key.R (for a studio's Nuke light-rebuild templates).
    layer_template: str = "{light}"
    rgb_pack: Optional[Tuple[str, str, str]] = None  # lights shown as pure R, G, B
    frame: int = 1                    # for '####' gobo sequences
    deep_per_light: bool = False      # per-light channels in the deep EXR
    deep_half: bool = False           # deep colour as half (Z, ZBack always float)
    deep_max_alpha: float = 0.6       # merge steps into a sample up to this alpha
    deep_max_steps: int = 24          # ... or this many steps


#: OpenEXR's compressions (RenderSettings.compression).
EXR_COMPRESSIONS = ("none", "rle", "zips", "zip", "piz", "pxr24", "b44", "b44a", "dwaa", "dwab")

#: The thesis's look, one setting away from the defaults (single
#: scattering, isotropic phase): ``RenderSettings(**THESIS_LOOK)``, or in a
#: scene file ``<settings multiple_scattering="none" phase="isotropic"/>``.
THESIS_LOOK = {"multiple_scattering": "none", "phase": "isotropic"}

#: The C++ struct of each settings class: the same fields under the same
#: names (bindings/python/bind_render.cpp binds the structs' fields).
_CORE_STRUCT = {Camera: "CameraDesc", Light: "LightDesc", RenderSettings: "RenderSettings"}

#: RenderSettings fields that are not the renderer's, and where they go.
_NOT_IN_CORE = {RenderSettings: {
    "dsm_step": "DsmOptions", "dsm_cache": "DsmOptions", "frame": "gobo and output file names",
    "half": "the EXR", "compression": "the EXR", "zip_level": "the EXR",
    "deep_half": "the deep EXR", "background": "the PNG", "rgb_pack": "the PNG",
    "working_space": "the EXR's chromaticities, gobos, the PNG", "display": "the PNG", "view": "the PNG",
    "layer_template": "the EXR's layer names"},
    Light: {"gobo_colorspace": "the gobo's reading (cumulo.color)",
            **{f: "the environment light's directions (cumulo.environment)"
               for f in ("map", "map_colorspace", "samples", "rotate", "zenith", "horizon", "ground")}}}


def to_core(obj, K: Optional[float] = None, **values):
    """The C++ struct of a :class:`Camera`, :class:`Light` or
    :class:`RenderSettings` (``_core.CameraDesc``, ``LightDesc``,
    ``RenderSettings``): every field copied by name, ``values`` (by name)
    in place of the object's. A field the struct lacks is an error, so the
    two languages cannot drift apart. ``K``: the render's extinction, which
    a light whose ``dsm_k`` is None shadows with."""
    if isinstance(obj, Light) and obj.dsm_k is None and "dsm_k" not in values:
        if K is None:
            raise InputError(f"light '{obj.name}': dsm_k is None (the render's K) and no K was given")
        values["dsm_k"] = float(K)
    cls = getattr(_core, _CORE_STRUCT[type(obj)])
    c = cls()
    skip = _NOT_IN_CORE.get(type(obj), {})
    for f in dataclasses.fields(obj):
        if f.name not in skip:
            values.setdefault(f.name, getattr(obj, f.name))
    for name, v in values.items():
        setattr(c, name, os.fspath(v) if isinstance(v, os.PathLike) else v)
    return c


def horizontal_fov(camera: Camera) -> float:
    """The horizontal field of view, degrees, that ``camera``'s lens gives at
    its resolution (InputError for a lens given badly, naming the fields)."""
    return _core.horizontal_fov(to_core(camera))


@dataclasses.dataclass
class Scene:
    volume: Union[str, Grid, None] = None
    grid: str = "density"
    camera: Camera = dataclasses.field(default_factory=Camera)
    lights: List[Light] = dataclasses.field(default_factory=list)
    settings: RenderSettings = dataclasses.field(default_factory=RenderSettings)
    exr: Optional[str] = None
    png: Optional[str] = None
    deep: Optional[str] = None        # deep EXR output
    # The up axis of the settings file the scene was loaded from (<render
    # up_axis>): load_scene turned its vectors into cumulo's Y-up world, and
    # apply_overrides reads --set vectors in it. The scene itself is Y-up.
    settings_up_axis: str = "Y"


@dataclasses.dataclass
class RenderResult:
    image: "_core.Image"
    stats: "_core.RenderStats"
    log: List[str]
    scene: Scene
    deep: Optional["_core.DeepImage"] = None

    @property
    def array(self) -> np.ndarray:
        return self.image.array

    @property
    def channels(self) -> List[str]:
        return list(self.image.channels)


#: A gobo sequence's file for a frame: ``fish.####.png`` or ``fish.%04d.png``,
#: 7 → ``fish.0007.png`` (:func:`cumulo.frames.frame_file`, the grammar
#: shots use for their outputs).
frame_path = frame_file


def _load_density(scene: Scene) -> Grid:
    if isinstance(scene.volume, Grid):
        g = scene.volume
    elif scene.volume is None:
        raise InputError("scene has no volume")
    else:
        # A sequence (cloud.####.vdb: cumulo model --frames) reads the frame's file.
        path = frame_path(os.fspath(scene.volume), scene.settings.frame)
        g = _core.read_vdb_grid(path, scene.grid)  # the file's other grids are not read
        if g.value_type != "float":
            raise InputError(f"{path}: grid '{scene.grid}' holds {g.value_type} values, not float")
    return g


def lights_from_points(path: str, prefix: str = "interior", up_axis: str = "Y", **light_attrs) -> List[Light]:
    """One light per point of a Houdini points file (points.read_points):
    named prefix1, prefix2, ...; the file's colour and intensity (when it has
    them) multiply ``color`` and ``intensity``. ``up_axis="Z"``: the points
    are Z-up, turned into cumulo's Y-up world (cameras.to_y_up)."""
    from .points import read_points
    pts = read_points(path)
    out = []
    base_color = tuple(light_attrs.pop("color", (1.0, 1.0, 1.0)))
    base_int = float(light_attrs.pop("intensity", 1.0))
    for i, p in enumerate(pts["P"]):
        c = base_color
        if "Cd" in pts:
            c = tuple(float(a * b) for a, b in zip(base_color, pts["Cd"][i]))
        inten = base_int * (float(pts["intensity"][i]) if "intensity" in pts else 1.0)
        out.append(Light(name=f"{prefix}{i + 1}", position=to_y_up(p, up_axis), color=c,
                         intensity=inten, **light_attrs))
    return out


def check_output(path: Optional[str], kind: str) -> None:
    """Fail before rendering when an output cannot be written: its folder
    is missing or not writable, or its name does not end in ``.exr``
    (``kind`` exr: flat or deep) / ``.png``."""
    if not path:
        return
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise IoError(f"{path}: output folder '{folder}' does not exist")
    if not os.access(folder, os.W_OK):
        raise IoError(f"{path}: output folder '{folder}' is not writable")
    ext = os.path.splitext(path)[1].lower()
    if kind == "exr" and ext != ".exr":
        raise InputError(f"{path}: the EXR output must end in .exr")
    if kind == "png" and ext != ".png":
        raise InputError(f"{path}: the PNG output must end in .png")


def check_outputs(exr: Optional[str] = None, png: Optional[str] = None, deep: Optional[str] = None) -> None:
    """:func:`check_output` for each output of a frame."""
    check_output(exr, "exr")
    check_output(png, "png")
    check_output(deep, "exr")


def _check_frame_memory(vol, cam, lights, descs, opts, layers: int) -> None:
    """Refuses, before any map is built, a frame whose image and shadow maps
    together would not fit: every map of a frame is alive while it renders
    (and several build at once), so they are counted together, not one by
    one. The message names the largest map. ``layers``: the image's light
    layers."""
    nch = 4 + 3 * layers + 1
    total = float(cam.width) * cam.height * nch * 4 * 1.2
    what = f"an image of {cam.width}x{cam.height} with {nch} channels"
    advice = "lower the image resolution"
    maps = [(_core.estimate_dsm_bytes(vol, d, opts), L) for L, d in zip(lights, descs)]
    big, L = max(maps, key=lambda m: m[0])
    if big > 0:
        total += sum(b for b, _ in maps)
        frustum = L.shadow == "frustum"
        grid = ("frustum " + "x".join(str(int(r)) for r in L.resolution) if frustum
                else f"box, voxel {L.box_voxel_size or 'two density voxels'}")
        n = sum(1 for b, _ in maps if b > 0)
        what += (f" and {n} shadow maps (the largest: light '{L.name}', " if n > 1
                 else f" and the shadow map of light '{L.name}' (") + f"{grid}, about {big / 2**30:.1f} GiB)"
        advice += f", or light '{L.name}'s " + ("shadow resolution" if frustum else "box_voxel_size (larger)")
    _core.check_memory(total, what, advice)


def _build_dsms(vol, lights, descs, opts, rs) -> list:
    """Every light's DSM (None for shadow="none"), in the lights' order.

    Up to as many at once as there are threads: each build is parallel
    inside, but reading or writing a cache file and building a map's
    topology are not, and they overlap with another light's work (warm: nine
    cache reads in about half the time). The maps do not depend on it; the
    first failing light, in order, is the error raised. A map is built for
    the smallest extinction the render reads it with (its octaves', its
    delta-M's: DsmOptions.read_k)."""
    def build(i):
        o = _core.DsmOptions(opts)
        o.read_k = _core.dsm_read_k(descs[i], rs)
        try:
            return _core.build_dsm(vol, descs[i], o)
        except InputError as e:
            raise InputError(f"light '{lights[i].name}': {e}") from None

    todo = [i for i, L in enumerate(lights) if L.shadow != "none"]
    out = [None] * len(lights)
    workers = min(len(todo), max(1, _core.get_threads()))
    if workers <= 1:
        for i in todo:
            out[i] = build(i)
        return out
    with concurrent.futures.ThreadPoolExecutor(max_workers=workers) as pool:
        for i, dsm in zip(todo, pool.map(build, todo)):
            out[i] = dsm
    return out


@dataclasses.dataclass
class _Expanded:
    """The lights a frame renders: an environment light's directions in
    its place (cumulo.environment), each with the layer its pass joins."""
    lights: List[Light]
    layers: List[str]                 # "" = the light's own
    groups: dict                      # environment light name → indices of its directions


def _expand_lights(scene: Scene) -> _Expanded:
    from . import environment
    s = scene.settings
    names = [L.name for L in scene.lights]
    out = _Expanded([], [], {})
    for L in scene.lights:
        if L.type != "environment":
            out.lights.append(L)
            out.layers.append("")
            continue
        if L.multiple_scattering not in (None, "none", "octaves", "full"):
            raise InputError(f"light '{L.name}': multiple_scattering must be none, octaves or full")
        _core.validate_light(to_core(dataclasses.replace(L, type="distant"), K=s.K))  # its name and common fields
        subs, _ = environment.expand(L, s.working_space, s.frame, taken=names)
        mode = L.multiple_scattering or s.multiple_scattering
        first = len(out.lights)
        for k, sub_light in enumerate(subs):
            if mode == "full" and k > 0:
                # One photon trace serves the whole sky: the first direction
                # carries the group's source (render()).
                sub_light = dataclasses.replace(sub_light, multiple_scattering="none")
            out.lights.append(sub_light)
            out.layers.append(L.name)
        out.groups[L.name] = list(range(first, len(out.lights)))
    return out


def render(scene: Scene, progress: Optional[Callable[[int, int], None]] = None,
           log: Optional[Callable[[str], None]] = None, want_deep: bool = False) -> RenderResult:
    """Build (or load) every light's DSM and render the frame (and its deep
    samples when ``want_deep`` or ``scene.deep`` is set)."""
    say = log or (lambda m: None)
    lines: List[str] = []

    def note(m):
        lines.append(m)
        say(m)

    s = scene.settings
    if not scene.lights:
        raise InputError("scene has no lights")
    check_outputs(scene.exr, scene.png, scene.deep)   # before any work, not after the march
    if s.rgb_pack:
        names = [l.name for l in scene.lights]
        for n in s.rgb_pack:
            if n not in names:
                raise InputError(f"rgb_pack names light '{n}', which the scene does not have ({', '.join(names)})")
    t0 = time.perf_counter()
    density = _load_density(scene)
    where = frame_path(scene.volume, s.frame) if isinstance(scene.volume, str) else "volume"
    try:
        vol = _core.make_volume(density)
    except InputError as e:
        raise InputError(f"{where}: {e}") from None
    cam = to_core(scene.camera)
    _core.validate_camera(cam)
    rs = to_core(s)
    _core.validate_settings(rs)
    # The colour names too (cumulo.color: OpenColorIO, with OIIO).
    color.check(s.working_space, s.display, s.view, where="render settings")
    if s.compression not in EXR_COMPRESSIONS:
        raise InputError(f"render setting compression must be one of {', '.join(EXR_COMPRESSIONS)}, "
                         f"not '{s.compression}'")
    if not (isinstance(s.zip_level, int) and 0 <= s.zip_level <= 9):
        raise InputError(f"render setting zip_level must be 0..9 (0: OpenEXR's default), not {s.zip_level!r}")
    layer_names(scene)
    opts = _core.DsmOptions()
    opts.dsm_step = float(s.dsm_step)
    opts.dsm_cache = os.fspath(s.dsm_cache) if s.dsm_cache else ""
    # Everything that can be refused is checked before any map is built.
    ex = _expand_lights(scene)
    lights = ex.lights
    group_of = {i: g for g, idx in ex.groups.items() for i in idx}
    descs, gobos = [], []
    # An environment region's shadow map and single scattering are weighted
    # by the phase toward the camera (cumulo.environment.view_weighted); its
    # photons (the group source below) come from the unweighted light.
    from . import environment
    centre = [0.5 * (a + b) for a, b in zip(*vol.bounds)]
    toward = [c - m for c, m in zip(scene.camera.position, centre)]
    for i, L in enumerate(lights):
        if i in group_of and len(L.shadow_directions) > 1 and not _core.uses_octaves(to_core(L, K=s.K), rs):
            L = environment.view_weighted(
                L, toward, _core.phase_table(rs, to_core(dataclasses.replace(L, angle=0.0), K=s.K)))
        desc = to_core(L, K=s.K)
        _core.validate_light(desc)
        _core.check_light_placement(vol, desc)
        gobo = None
        if L.gobo:
            path = frame_path(L.gobo, s.frame)
            try:
                gobo = color.read_gobo(path, L.gobo_channel == "alpha", s.working_space, L.gobo_colorspace)
            except (IoError, InputError) as e:
                raise type(e)(f"light '{L.name}' gobo: {e}") from None
        descs.append(desc)
        gobos.append(gobo)
    if s.ground:
        base = vol.bounds[0][1]
        if not s.ground_height <= base:
            raise InputError(f"render setting ground_height ({s.ground_height:g}) must be at or below the cloud's "
                             f"base (y = {base:.4g})")
        if not any(_core.uses_full(d, rs) for d in descs):
            raise InputError('render setting ground: the ground\'s light is traced with the photons of '
                             'multiple_scattering="full", which no light uses')
    if (want_deep or scene.deep) and s.octave_camera and any(_core.uses_octaves(d, rs) for d in descs):
        raise InputError('deep output with multiple_scattering="octaves" and octave_camera is not supported (its '
                         'octaves see through the cloud\'s alpha): render the deep image with octave_camera=false '
                         'or multiple_scattering="none"')
    _check_frame_memory(vol, cam, lights, descs, opts, len(scene.lights))
    dsms = _build_dsms(vol, lights, descs, opts, rs)
    for g, idx in ex.groups.items():
        built = [dsms[i] for i in idx if dsms[i] is not None]
        cached = sum(1 for d in built if d.from_cache)
        note(f"light '{g}': environment as {len(idx)} distant lights (median cut), {len(built)} DSMs "
             f"({cached} read from cache) in {sum(d.seconds for d in built):.2f} s")
    core_lights = []
    for i, (L, desc, gobo, dsm) in enumerate(zip(lights, descs, gobos, dsms)):
        g = group_of.get(i)
        if dsm is not None:
            if dsm.cache_rejected:
                note(f"light '{L.name}': cache entry {dsm.cache_path} not used ({dsm.cache_rejected}): rebuilt")
            if g is None:
                how = "read from cache" if dsm.from_cache else "built"
                note(f"light '{L.name}': {L.shadow} DSM {how} in {dsm.seconds:.2f} s "
                     f"({dsm.grid.active_voxel_count:,} voxels{', ' + dsm.cache_path if dsm.cache_path else ''})")
        ms = None
        if _core.uses_full(desc, rs):
            # Full multiple scattering: the light's photon-traced source
            # (parallel inside; cached by content like the DSMs); an
            # environment light's directions are traced together, into one
            # source its first direction carries.
            who = g or L.name
            if g is None:
                ms = _core.build_ms_source(vol, _core.RenderLight(desc, dsm, gobo), rs, opts.dsm_cache)
            else:
                idx = ex.groups[g]
                group = [_core.RenderLight(to_core(dataclasses.replace(lights[j], multiple_scattering="full"),
                                                   K=s.K), dsms[j], gobos[j]) for j in idx]
                ms = _core.build_ms_source(vol, group, rs, opts.dsm_cache)
            if ms.cache_rejected:
                note(f"light '{who}': cache entry {ms.cache_path} not used ({ms.cache_rejected}): rebuilt")
            how = "read from cache" if ms.from_cache else (
                f"traced ({ms.photons:,} photons, {ms.mean_bounces:.0f} scatterings each)")
            note(f"light '{who}': multiple-scattering source {how} in {ms.seconds:.2f} s "
                 f"({'x'.join(str(n) for n in ms.shape)} cells{', ' + ms.cache_path if ms.cache_path else ''})")
        core_lights.append(_core.RenderLight(desc, dsm, gobo, ms, layer=ex.layers[i]))
    image, stats, deep = _core.render(vol, cam, core_lights, rs, progress, bool(want_deep or scene.deep))
    note(f"rendered {cam.width}x{cam.height} in {stats.seconds:.2f} s on {stats.threads} threads: "
         f"{stats.density_lookups:,} density + {stats.dsm_lookups:,} DSM lookups "
         f"(total {time.perf_counter() - t0:.2f} s)")
    if deep is not None:
        import numpy as np
        covered = int((np.asarray(deep.counts) > 0).sum())
        note(f"deep: {deep.sample_count:,} samples, {deep.sample_count / max(covered, 1):.2f} per covered pixel")
    return RenderResult(image=image, stats=stats, log=lines, scene=scene, deep=deep)


def light_pass(result: RenderResult, name: str) -> np.ndarray:
    """One light's RGB (height, width, 3)."""
    ch = result.channels
    try:
        idx = [ch.index(f"{name}.{c}") for c in "RGB"]
    except ValueError:
        raise InputError(f"no light pass named '{name}' (passes: "
                         + ", ".join(sorted({c.split('.')[0] for c in ch if '.' in c})) + ")") from None
    return result.array[..., idx]


def rgb_pack(result: RenderResult, names: Sequence[str]) -> "_core.Image":
    """Thesis §3 / Fig. 3.5: three lights as the pure R, G and B of one image
    (each light's pass brightness, Rec.709 luminance), with the beauty's A."""
    import numpy as np
    w = np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)
    a = result.array
    planes = [light_pass(result, n) @ w for n in names]
    out = np.stack(planes + [a[..., result.channels.index("A")]], axis=-1).astype(np.float32)
    return _core.Image(np.ascontiguousarray(out), ["R", "G", "B", "A"])


def layer_names(scene: Scene) -> dict:
    """Each light's EXR layer under ``settings.layer_template`` ("{light}"
    once, with letters, digits and '_' around it), checked by the rule a
    light's own name is (validate_light: no '.', no space, none of the
    names Nuke and OpenEXR readers use) and for clashes."""
    t = scene.settings.layer_template
    if t.count("{light}") != 1:
        raise InputError(f"layer_template '{t}': it needs '{{light}}' exactly once (e.g. 'C_{{light}}')")
    out = {}
    for L in scene.lights:
        name = t.replace("{light}", L.name)
        try:
            _core.validate_layer_name(name, "light name")
        except InputError as e:
            raise InputError(f"layer_template '{t}': {e}") from None
        if name in out.values():
            raise InputError(f"layer_template '{t}': two lights make the layer '{name}'")
        out[L.name] = name
    return out


def _renamed(channels: Sequence[str], layers: dict) -> List[str]:
    out = []
    for c in channels:
        head, dot, tail = c.rpartition(".")
        out.append(f"{layers[head]}.{tail}" if dot and head in layers else c)
    return out


def write_outputs(result: RenderResult, exr: Optional[str] = None, png: Optional[str] = None,
                  deep: Optional[str] = None) -> List[str]:
    """Write the EXR (all channels), the PNG preview and the deep EXR, each
    atomically. Every output is checked before the first is written."""
    check_outputs(exr, png, deep)
    s = result.scene.settings
    written = []
    space = color.check(s.working_space, where="render settings")[0]
    header = [("cumulo/scene", json.dumps(_scene_dict(result.scene), sort_keys=True, default=str)),
              ("cumulo/working_space", space)]
    # worldToCamera, worldToNDC (Nuke's convention) and the lens: docs/rendering.md;
    # the working space's chromaticities: docs/color.md.
    typed = list(_core.camera_exr_attributes(to_core(result.scene.camera)))
    typed.append(_core.ExrAttribute("chromaticities", color.chromaticities(space)))
    layers = layer_names(result.scene)
    renamed = any(k != v for k, v in layers.items())
    if deep:
        if result.deep is None:
            raise InputError(f"{deep}: this render has no deep samples (render with want_deep=True)")
        d = result.deep
        if renamed:
            import numpy as np
            from . import _imageio
            d = _imageio.make_deep_image(_renamed(d.channels, layers), np.asarray(d.counts),
                                         np.asarray(d.samples))
        o = _core.DeepExrOptions()
        o.half = bool(s.deep_half)
        o.attributes = header
        o.typed_attributes = typed
        _core.write_deep_exr(os.fspath(deep), d, o)
        written.append(os.fspath(deep))
    if exr:
        o = _core.ExrOptions()
        o.half = bool(s.half)
        o.compression = s.compression
        o.zip_level = int(s.zip_level)
        o.attributes = header
        o.typed_attributes = typed
        img = _core.Image(result.array, _renamed(result.channels, layers)) if renamed else result.image
        _core.write_exr(os.fspath(exr), img, o)
        written.append(os.fspath(exr))
        if s.rgb_pack:
            base, ext = os.path.splitext(os.fspath(exr))
            packed = base + "_rgb" + ext
            _core.write_exr(packed, rgb_pack(result, s.rgb_pack), o)
            written.append(packed)
    if png:
        color.write_png(png, result.image, s.background, space, s.display, s.view)
        written.append(os.fspath(png))
    return written


def _scene_dict(scene: Scene) -> dict:
    d = dataclasses.asdict(dataclasses.replace(scene, volume=None))
    d["volume"] = scene.volume if isinstance(scene.volume, str) else "<grid>"
    return d


# ---- XML render settings ------------------------------------------------------

_F = xmlset.float_attr
_V = xmlset.vec3_attr


def _int3(s: str):
    parts = s.replace(",", " ").split()
    if len(parts) != 3:
        raise ValueError(f"'{s}' is not three integers")
    try:
        v = tuple(int(p) for p in parts)
    except ValueError:
        raise ValueError(f"'{s}' is not three integers") from None
    if any(x < 2 or x > 8192 for x in v):
        raise ValueError(f"'{s}': each must be 2..8192")
    return v


def _float2(s: str):
    parts = s.replace(",", " ").split()
    try:
        v = tuple(float(p) for p in parts)
    except ValueError:
        raise ValueError(f"'{s}' is not two numbers") from None
    if len(v) != 2 or not all(x > 0 for x in v):
        raise ValueError(f"'{s}' must be two numbers > 0")
    return v


def _names3(s: str):
    v = tuple(s.replace(",", " ").split())
    if len(v) != 3:
        raise ValueError(f"'{s}' must name three lights (R G B)")
    return v


CAMERA_ATTRS = {"position": _V(), "aim": _V(), "up": _V(), "fov": _F(0, 179, min_exclusive=True),
                **{k: _F(0, min_exclusive=True) for k in LENS_FIELDS[1:]},
                "fit": xmlset.choice_attr("auto", "horizontal", "vertical"),
                "width": xmlset.int_attr(1, 32768), "height": xmlset.int_attr(1, 32768),
                "near": _F(0), "far": _F(0, min_exclusive=True)}
LIGHT_ATTRS = {"name": xmlset.str_attr(), "type": xmlset.choice_attr("distant", "spot", "point", "environment"),
               "direction": _V(), "position": _V(), "color": _V(), "intensity": _F(0),
               "cone": _F(0, 179, min_exclusive=True), "penumbra": _F(0),
               "decay": xmlset.choice_attr("none", "linear", "quadratic"),
               "dsm_k": _F(0), "shadow": xmlset.choice_attr("frustum", "box", "none"), "resolution": _int3,
               "box_voxel_size": _F(0), "gobo": xmlset.str_attr(),
               "gobo_channel": xmlset.choice_attr("alpha", "luminance"), "gobo_colorspace": xmlset.str_attr(),
               "gobo_point": _V(), "gobo_normal": _V(), "gobo_up": _V(), "gobo_size": _float2,
               "angle": _F(0, 90), "phase": xmlset.choice_attr("isotropic", "hg", "dual", "mie"),
               "phase_g": _F(-0.99, 0.99), "phase_g2": _F(-0.99, 0.99), "phase_w": _F(0, 1), "droplet_um": _F(5, 50),
               "multiple_scattering": xmlset.choice_attr("none", "octaves", "full"),
               "map": xmlset.str_attr(), "map_colorspace": xmlset.str_attr(), "samples": xmlset.int_attr(1, 64),
               "rotate": _F(), "zenith": _V(), "horizon": _V(), "ground": _V()}
SETTINGS_ATTRS = {"step": _F(0, min_exclusive=True), "step_world": _F(0), "K": _F(0, min_exclusive=True),
                  "density_scale": _F(0, min_exclusive=True), "cutoff": _F(0, 0.999), "color": _V(),
                  "phase": xmlset.choice_attr("isotropic", "hg", "dual", "mie"), "phase_g": _F(-0.99, 0.99),
                  "phase_g2": _F(-0.99, 0.99), "phase_w": _F(0, 1), "droplet_um": _F(5, 50),
                  "multiple_scattering": xmlset.choice_attr("none", "octaves", "full"),
                  "octaves": xmlset.int_attr(1, 8), "ms_photons": xmlset.int_attr(1000, 10**10),
                  "ms_voxel": xmlset.int_attr(0, 32), "ms_max_bounces": xmlset.int_attr(1, 1 << 24),
                  "ms_delta_m": _F(0, 30),
                  "ground": xmlset.bool_attr(), "ground_height": _F(), "ground_albedo": _V(),
                  "ground_radius": _F(0),
                  "octave_extinction": _F(0, 1, min_exclusive=True), "octave_scattering": _F(0, 1, min_exclusive=True),
                  "octave_eccentricity": _F(0, 1),
                  "seed": xmlset.int_attr(0, 2**32 - 1), "jitter": xmlset.bool_attr(),
                  "octave_strides": xmlset.bool_attr(), "octave_camera": xmlset.bool_attr(),
                  "dsm_step": _F(0, 8, min_exclusive=True), "dsm_lookup_spacing": _F(0, 4),
                  "dsm_cache": xmlset.str_attr(), "half": xmlset.bool_attr(),
                  "compression": xmlset.choice_attr(*EXR_COMPRESSIONS),
                  "zip_level": xmlset.int_attr(0, 9),
                  "frame": xmlset.int_attr(-10**6, 10**6), "deep_per_light": xmlset.bool_attr(),
                  "deep_half": xmlset.bool_attr(), "deep_max_alpha": _F(0, 0.9, min_exclusive=True),
                  "deep_max_steps": xmlset.int_attr(1, 100000), "working_space": xmlset.str_attr()}
OUTPUT_ATTRS = {"exr": xmlset.str_attr(), "png": xmlset.str_attr(), "deep": xmlset.str_attr(),
                "background": _V(), "rgb_pack": _names3, "display": xmlset.str_attr(), "view": xmlset.str_attr(),
                "layer_template": xmlset.str_attr()}
VOLUME_ATTRS = {"file": xmlset.str_attr(), "grid": xmlset.str_attr(), "density_scale": _F(0, min_exclusive=True)}

LIGHTS_FILE_ATTRS = {k: v for k, v in LIGHT_ATTRS.items() if k not in ("name", "direction", "position", "gobo",
                                                                       "gobo_channel", "gobo_colorspace", "gobo_point",
                                                                       "gobo_normal", "gobo_up", "gobo_size", "cone",
                                                                       "penumbra", "map", "map_colorspace",
                                                                       "samples", "rotate", "zenith", "horizon",
                                                                       "ground")}
LIGHTS_FILE_ATTRS.update({"file": xmlset.str_attr(), "prefix": xmlset.str_attr(),
                          "type": xmlset.choice_attr("distant", "spot", "point")})

#: The vectors <render up_axis="Z"> (and --set) turn from Z-up into cumulo's
#: Y-up world; the volume's grid is left as it is (docs/cameras.md).
AXIS_VECTORS = {"camera": ("position", "aim", "up"),
                "light": ("direction", "position", "gobo_point", "gobo_normal", "gobo_up")}

RENDER_SCHEMA = xmlset.Schema(attrs={"up_axis": xmlset.choice_attr("Y", "Z")}, children={
    "lights_file": xmlset.Schema(attrs=LIGHTS_FILE_ATTRS, repeat=True),
    "volume": xmlset.Schema(attrs=VOLUME_ATTRS),
    "settings": xmlset.Schema(attrs=SETTINGS_ATTRS),
    "camera": xmlset.Schema(attrs=CAMERA_ATTRS),
    "light": xmlset.Schema(attrs=LIGHT_ATTRS, repeat=True),
    "output": xmlset.Schema(attrs=OUTPUT_ATTRS),
})


def _resolve(base: str, p: Optional[str]) -> Optional[str]:
    if p is None or os.path.isabs(p):
        return p
    return os.path.normpath(os.path.join(base, p))


def load_scene(path: Union[str, os.PathLike]) -> Scene:
    """A Scene from an XML render-settings file; relative paths are relative
    to the file's folder."""
    path = os.fspath(path)
    root = xmlset.parse_xml(path)
    xmlset.validate(root, RENDER_SCHEMA, path, "render")
    base = os.path.dirname(os.path.abspath(path))
    up_axis = root.values.get("up_axis", "Y")
    scene = Scene(settings_up_axis=up_axis)
    seen_volume = False
    for node in root.children:
        v = node.values
        if node.tag == "volume":
            seen_volume = True
            if "file" not in v:
                raise ParseError(f"{path}:{node.line}: <volume> needs a file attribute")
            scene.volume = _resolve(base, v["file"])
            scene.grid = v.get("grid", "density")
            if "density_scale" in v:
                scene.settings.density_scale = v["density_scale"]
        elif node.tag == "settings":
            for k, val in v.items():
                setattr(scene.settings, k, _resolve(base, val) if k == "dsm_cache" else val)
        elif node.tag == "camera":
            for k, val in v.items():
                setattr(scene.camera, k, to_y_up(val, up_axis) if k in AXIS_VECTORS["camera"] else val)
            try:
                horizontal_fov(scene.camera)   # a lens given two ways, a gate without focal ...
            except InputError as e:
                raise ParseError(f"{path}:{node.line}: <camera> {str(e).removeprefix('camera: ')}") from None
        elif node.tag == "light":
            if "name" not in v:
                raise ParseError(f"{path}:{node.line}: <light> needs a name")
            L = Light(name=v["name"])
            for k, val in v.items():
                if k in AXIS_VECTORS["light"]:
                    val = to_y_up(val, up_axis)
                setattr(L, k, _resolve(base, val) if k in ("gobo", "map") else val)
            if any(l.name == L.name for l in scene.lights):
                raise ParseError(f"{path}:{node.line}: a second light named '{L.name}'")
            scene.lights.append(L)
        elif node.tag == "lights_file":
            if "file" not in v:
                raise ParseError(f"{path}:{node.line}: <lights_file> needs a file attribute")
            opts = {k: val for k, val in v.items() if k not in ("file", "prefix")}
            opts.setdefault("type", "point")
            opts.setdefault("shadow", "box")
            for L in lights_from_points(_resolve(base, v["file"]), prefix=v.get("prefix", "interior"),
                                        up_axis=up_axis, **opts):
                if any(l.name == L.name for l in scene.lights):
                    raise ParseError(f"{path}:{node.line}: a second light named '{L.name}'")
                scene.lights.append(L)
        elif node.tag == "output":
            scene.exr = _resolve(base, v.get("exr"))
            scene.png = _resolve(base, v.get("png"))
            scene.deep = _resolve(base, v.get("deep"))
            if "background" in v:
                scene.settings.background = v["background"]
            for k in ("rgb_pack", "display", "view", "layer_template"):
                if k in v:
                    setattr(scene.settings, k, v[k])
    if not seen_volume:
        raise ParseError(f"{path}: no <volume> element")
    if not scene.lights:
        raise ParseError(f"{path}: no <light> element")
    return scene


def _lens_fields_replaced(name: str) -> Tuple[str, ...]:
    """The lens fields that giving ``name`` replaces: every other for fov;
    fov for focal; fov and the other tools' gates for a gate field."""
    if name == "fov":
        return LENS_FIELDS[1:]
    if name == "focal":
        return ("fov",)
    return ("fov",) + tuple(f for gate in FILM_GATES if name not in gate for f in gate)


def apply_overrides(scene: Scene, assignments: Sequence[str]) -> Scene:
    """``--set`` values: ``camera.width=320``, ``settings.K=4``,
    ``light.key.intensity=2``, ``output.png=x.png``, ``volume.file=...``,
    each parsed and checked like the XML attribute of the same name (a
    vector in the settings file's up axis, ``scene.settings_up_axis``). A
    lens field replaces a lens the file gives another way
    (``camera.focal=50`` on a file with ``fov``)."""
    # A Grid volume is shared, not copied (overrides never touch it).
    scene = copy.deepcopy(scene, memo={id(scene.volume): scene.volume} if isinstance(scene.volume, Grid) else None)
    for a in assignments:
        if "=" not in a:
            raise InputError(f"--set {a}: expected name=value")
        name, raw = a.split("=", 1)
        parts = name.strip().split(".")
        try:
            if parts[0] == "camera" and len(parts) == 2 and parts[1] in CAMERA_ATTRS:
                val = CAMERA_ATTRS[parts[1]](raw)
                if parts[1] in AXIS_VECTORS["camera"]:
                    val = to_y_up(val, scene.settings_up_axis)
                if parts[1] in LENS_FIELDS:      # the lens given this way replaces the file's other way
                    for f in _lens_fields_replaced(parts[1]):
                        setattr(scene.camera, f, None)
                setattr(scene.camera, parts[1], val)
            elif parts[0] == "settings" and len(parts) == 2 and parts[1] in SETTINGS_ATTRS:
                setattr(scene.settings, parts[1], SETTINGS_ATTRS[parts[1]](raw))
            elif parts[0] == "light" and len(parts) == 3 and parts[2] in LIGHT_ATTRS:
                found = [l for l in scene.lights if l.name == parts[1]]
                if not found:
                    raise InputError(f"--set {name}: no light named '{parts[1]}' "
                                     f"(lights: {', '.join(l.name for l in scene.lights)})")
                val = LIGHT_ATTRS[parts[2]](raw)
                if parts[2] in AXIS_VECTORS["light"]:
                    val = to_y_up(val, scene.settings_up_axis)
                setattr(found[0], parts[2], val)
            elif parts[0] == "output" and len(parts) == 2 and parts[1] in OUTPUT_ATTRS:
                val = OUTPUT_ATTRS[parts[1]](raw)
                if parts[1] in ("exr", "png", "deep"):
                    setattr(scene, parts[1], val)
                else:
                    setattr(scene.settings, parts[1], val)
            elif parts[0] == "volume" and len(parts) == 2 and parts[1] in ("file", "grid"):
                if parts[1] == "file":
                    scene.volume = raw
                else:
                    scene.grid = raw
            else:
                raise InputError(f"--set {name}: unknown setting (use camera.X, settings.X, light.NAME.X, "
                                 "output.X or volume.file/grid)")
        except ValueError as e:
            raise InputError(f"--set {name}: {e}") from None
    return scene


#: Quick look (``cumulo render FILE.vdb``): the median optical depth of the
#: view rays through the grid that K is chosen for (a cloud's look: lit
#: faces, self-shadowed cores, translucent edges).
QUICK_LOOK_TAU = 6.0


def quick_look(path: Union[str, os.PathLike], grid: Optional[str] = None, width: int = 640, height: int = 360,
               log: Optional[Callable[[str], None]] = None) -> Scene:
    """A scene that shows any VDB: its float grid ``grid`` (by default the
    first fog volume, else the first float grid), framed by a camera a
    little above it, lit by a warm sun and a bluish sky fill, with K chosen
    so that the median view ray through the grid has optical depth
    QUICK_LOOK_TAU (the grid's units are unknown). A level set is turned
    into fog (its inside dense, a falloff of two voxels): ``log`` says so.
    Raises InputError for a file without a float grid (naming the grids it
    has) or a ``grid`` it lacks (naming the float grids)."""
    import numpy as np
    note = log or (lambda m: None)
    path = os.fspath(path)
    read = _core.read_vdb(path)  # once: what io.info describes, and the grid to render
    grids = [g.info() for g in read]
    floats = [g for g in grids if g["value_type"] == "float"]
    if grid is None:
        fog = [g for g in floats if g["class"] == "fog volume"]
        if not floats:
            have = ", ".join(f"'{g['name']}' ({g['value_type']}, {g['class']})" for g in grids) or "none"
            raise InputError(f"{path}: no float grid to render (it has {have})")
        chosen = (fog or floats)[0]
    else:
        chosen = next((g for g in grids if g["name"] == grid), None)
        if chosen is None or chosen["value_type"] != "float":
            names = ", ".join(f"'{g['name']}'" for g in floats) or "none"
            what = "is not a float grid" if chosen is not None else "is not in the file"
            raise InputError(f"{path}: grid '{grid}' {what} (float grids: {names})")
    density = read[next(i for i, g in enumerate(grids) if g is chosen)]
    if chosen["class"] == "level set":
        vs = float(chosen["voxel_size"][0])
        density = _core.fog_from_level_set(density, 2.0 * vs)
        note(f"'{chosen['name']}' is a level set: rendered as fog (inside 1, a falloff of {2.0 * vs:.4g})")
    if density.active_voxel_count == 0:
        raise InputError(f"{path}: grid '{chosen['name']}' has no active voxels")
    (lo, hi) = chosen["world_bbox"]
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    centre, radius = 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))
    fov = 40.0
    view = np.array([0.0, np.sin(np.radians(12.0)), np.cos(np.radians(12.0))])  # from the centre, a little above
    fwd = -view
    right = np.cross(fwd, (0.0, 1.0, 0.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    # The nearest camera that sees every corner of the box within 85 % of
    # the frame: a corner c (from the centre) at distance d − c·view is
    # inside when |c·right| ≤ 0.85 tan(hfov/2)·(d − c·view), the same in y.
    th = 0.85 * np.tan(np.radians(fov / 2.0))
    tv = th * height / width
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]) - centre
    dist = float(max(np.max(np.abs(corners @ right) / th + corners @ view),
                     np.max(np.abs(corners @ up) / tv + corners @ view)))
    camera = Camera(position=tuple(centre + dist * view), aim=tuple(centre), fov=fov, width=width, height=height)
    # K: ∫ρ ds along view rays (a light travelling with the view ray, the
    # march from points behind the grid back toward the camera).
    vol = _core.make_volume(density)
    u = np.linspace(-0.5, 0.5, 15) * radius
    pts = np.array([centre + fwd * radius * 1.01 + right * a + up * b for a in u for b in u], dtype=np.float32)
    probe = Light("probe", direction=tuple(fwd), shadow="none")
    tau = np.asarray(_core.march_optical_depth(vol, to_core(probe, K=1.0), pts, float(chosen["voxel_size"][0])))
    positive = tau[tau > 0]
    K = QUICK_LOOK_TAU / float(np.median(positive)) if positive.size else 1.0
    note(f"quick look at '{chosen['name']}': K {K:.4g} (median view optical depth {QUICK_LOOK_TAU:g}), "
         f"camera at distance {dist:.4g}")
    # Shadow maps coarser than a final frame's (a preview at 640 across).
    lights = [Light("key", direction=(-0.5, -0.7, -0.4), color=(1.0, 0.95, 0.85), intensity=1.0,
                    resolution=(192, 192, 192)),
              Light("sky", direction=(0.4, -0.9, 0.3), color=(0.45, 0.6, 0.95), intensity=0.35,
                    resolution=(96, 96, 96))]
    # Single scattering: a look at the grid in about 2 s (full multiple
    # scattering would trace each light's photons first).
    return Scene(volume=density, grid=chosen["name"], camera=camera, lights=lights,
                 settings=RenderSettings(K=K, background=(0.32, 0.45, 0.62), **THESIS_LOOK))
