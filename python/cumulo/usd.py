"""USD in and out (docs/usd.md), on PyPI's ``usd-core`` (``pip install 'cumulo[usd]'``).

Export (:func:`export_stage`, ``cumulo usd export``): a shot's frames as one
stage — the cloud as a ``UsdVol.Volume`` whose ``OpenVDBAsset`` fields
(``density``, and ``surface`` / ``vel`` when the VDB has them) point at the
VDB files (a per-frame file is a time-sampled ``filePath``), the camera as a
time-sampled ``UsdGeom.Camera``, the lights as UsdLux (distant →
``DistantLight`` with its ``angle``; spot → ``SphereLight`` with
``ShapingAPI``, whose cone angle is the *half* angle; point →
``SphereLight`` treated as a point; environment → ``DomeLight``, latlong:
its map, or its procedural sky written beside the stage as an EXR, and
``rotate`` as a rotation about +Y), a ``UsdRender.Settings`` with the
resolution, and cumulo's own settings (K, phase, DSMs...) as ``cumulo:``
custom attributes.

Import (:func:`read_camera_track`, ``cumulo usd import``): a camera's time
samples, its transform hierarchy composed, in any up axis and units, as a
cumulo Track (docs/tracks.md); a ``UsdGeomMesh`` as a modelling proxy
(:func:`read_mesh`: ``cumulo model stage.usd:/World/proxy``) and
``UsdGeomPoints`` as interior lights (:func:`read_points`:
``<lights_file file="stage.usd:/World/lights"/>``), both in world space.

Conventions. USD and cumulo cameras both look down −Z with +Y up; a Gf
matrix is row-vector (p' = p·M), so a camera's rows are its right, up and
back (+Z) axes and its position. USD's ``focalLength`` and apertures are in
tenths of a scene unit (millimetres when the stage is in centimetres): the
field of view is ``2·atan(horizontalAperture / (2·focalLength))`` in any
unit, and cumulo writes a 36 mm-wide film back scaled to the stage's
``metersPerUnit``. A Z-up stage is turned into cumulo's Y-up world by a
−90° rotation about X: (x, y, z) → (x, z, −y).
"""
from __future__ import annotations

import dataclasses
import math
import os
from typing import List, Optional, Sequence

from ._core import InputError, IoError

__all__ = ["export_stage", "read_camera_track", "read_mesh", "read_points", "split_prim_path", "film_back",
           "hfov_from_usd", "Z_UP_TO_Y_UP"]

#: cumulo's film back when a camera is given by its field of view (mm).
FILM_WIDTH_MM = 36.0

#: Z-up world → Y-up world, applied to column vectors: (x, y, z) → (x, z, −y).
Z_UP_TO_Y_UP = ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, -1.0, 0.0))


def _pxr():
    try:
        from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdRender, UsdVol
    except ImportError:
        raise InputError("USD needs usd-core: pip install 'cumulo[usd]'") from None
    return Gf, Sdf, Usd, UsdGeom, UsdLux, UsdRender, UsdVol


def _hfov(lens: dict, width: int = 640, height: int = 360) -> float:
    """The core's horizontal field of view (render/camera.h horizontal_fov:
    one rule for every tool's lens) of lens fields by name (cameras.LENS_FIELDS
    and fit). This module does not import cumulo.render (which reads USD
    points through cumulo.points)."""
    from . import _core
    d = _core.CameraDesc()
    for k, v in lens.items():
        setattr(d, k, v)
    d.width, d.height = int(width), int(height)
    return _core.horizontal_fov(d)


def hfov_from_usd(focal_length: float, horizontal_aperture: float) -> float:
    """Horizontal field of view (degrees) of a USD camera whose horizontal
    aperture spans the image width: both values in the same unit (USD's
    tenths of a scene unit); the rule is the core's (cameras.usd_lens)."""
    from . import cameras
    try:
        lens = cameras.usd_lens(focal_length, horizontal_aperture)
    except ValueError as e:
        raise InputError(str(e)) from None
    return _hfov(lens)


def film_back(camera, meters_per_unit: float):
    """(focalLength, horizontalAperture, verticalAperture) in USD's tenths
    of a scene unit for a cumulo Camera, the horizontal aperture across the
    image width: its focal length and the aperture its lens gives at that
    focal length (any tool's gate and fit), or a 36 mm film back and the
    focal length of its field of view. A millimetre is 1 / (100 ·
    metersPerUnit) tenths of a unit."""
    from .cameras import LENS_FIELDS
    lens = {f: getattr(camera, f) for f in LENS_FIELDS + ("fit",)}
    th = math.tan(math.radians(_hfov(lens, camera.width, camera.height)) / 2.0)
    if camera.focal:
        focal_mm = float(camera.focal)
        ap_mm = 2.0 * focal_mm * th
    else:
        ap_mm = FILM_WIDTH_MM
        focal_mm = 0.5 * ap_mm / th
    k = 1.0 / (100.0 * float(meters_per_unit))
    return focal_mm * k, ap_mm * k, ap_mm * k * float(camera.height) / float(camera.width)


def _frame(forward, up):
    """Right, up, forward (unit) as cumulo's make_camera builds them."""
    import numpy as np
    f = np.asarray(forward, dtype=np.float64)
    f = f / np.linalg.norm(f)
    r = np.cross(f, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(r) < 1e-9:
        raise InputError("a direction is parallel to its up vector")
    r /= np.linalg.norm(r)
    return r, np.cross(r, f), f


def _matrix(Gf, position, forward, up):
    """The Gf (row-vector) matrix of a prim at ``position`` whose −Z is
    ``forward`` and +Y is as close to ``up`` as it can be."""
    r, u, f = _frame(forward, up)
    b = -f
    p = position
    return Gf.Matrix4d(r[0], r[1], r[2], 0, u[0], u[1], u[2], 0, b[0], b[1], b[2], 0, p[0], p[1], p[2], 1)


def _value_type(Sdf, v):
    from pxr import Gf
    if isinstance(v, bool):
        return Sdf.ValueTypeNames.Bool, v
    if isinstance(v, int):
        return Sdf.ValueTypeNames.Int, v
    if isinstance(v, float):
        return Sdf.ValueTypeNames.Double, v
    if isinstance(v, str):
        return Sdf.ValueTypeNames.String, v
    if isinstance(v, (tuple, list)) and len(v) == 3 and all(isinstance(x, (int, float)) for x in v):
        if all(isinstance(x, int) for x in v):
            return Sdf.ValueTypeNames.Int3, Gf.Vec3i(*v)
        return Sdf.ValueTypeNames.Double3, Gf.Vec3d(*[float(x) for x in v])
    if isinstance(v, (tuple, list)) and all(isinstance(x, str) for x in v):
        return Sdf.ValueTypeNames.StringArray, list(v)
    if isinstance(v, (tuple, list)) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v):
        return Sdf.ValueTypeNames.Double2, Gf.Vec2d(*[float(x) for x in v])
    return None, None


def _custom(Sdf, prim, obj, skip=()):
    """Every set field of a settings dataclass as a ``cumulo:<name>`` attribute."""
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if f.name in skip or v is None:
            continue
        t, val = _value_type(Sdf, v)
        if t is not None:
            prim.CreateAttribute(f"cumulo:{f.name}", t, custom=True).Set(val)


def _write_sky(rgb, path: str) -> None:
    from . import _core
    import numpy as np
    o = _core.ExrOptions()
    o.half = False
    _core.write_exr(path, _core.Image(np.ascontiguousarray(rgb, dtype=np.float32), ["R", "G", "B"]), o)


def _set(attr, values: dict, times):
    """One value, or time samples when it changes over the frames."""
    vals = [values[t] for t in times]
    if all(v == vals[0] for v in vals):
        attr.Set(vals[0])
    else:
        for t in times:
            attr.Set(values[t], t)


def export_stage(shot, path, frames: Optional[Sequence[int]] = None, fps: float = 24.0,
                 meters_per_unit: float = 1.0) -> str:
    """Write ``shot`` (a cumulo.shot.Shot) as a USD stage at ``path`` (.usda,
    .usdc or .usd; written under a temporary name, then renamed). Every
    frame's scene is built first, so a bad frame writes nothing."""
    Gf, Sdf, Usd, UsdGeom, UsdLux, UsdRender, UsdVol = _pxr()
    from . import io
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".usda", ".usdc", ".usd"):
        raise InputError(f"{path}: a USD stage is .usda, .usdc or .usd")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise IoError(f"{path}: folder '{folder}' does not exist")
    if not meters_per_unit > 0:
        raise InputError(f"meters_per_unit must be > 0, got {meters_per_unit}")
    frames = list(frames if frames is not None else shot.frames)
    scenes = {f: shot.scene_for(f) for f in frames}
    for f, s in scenes.items():
        if not isinstance(s.volume, str):
            raise InputError(f"frame {f}: the volume is an in-memory grid; write it to a VDB to export the shot")
    first = scenes[frames[0]]
    grids = {g["name"]: g for g in io.info(first.volume)}
    if first.grid not in grids:
        raise InputError(f"{first.volume}: no grid '{first.grid}' (grids: {', '.join(grids)})")

    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, float(meters_per_unit))
    stage.SetStartTimeCode(frames[0])
    stage.SetEndTimeCode(frames[-1])
    stage.SetTimeCodesPerSecond(float(fps))
    stage.SetFramesPerSecond(float(fps))
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    times = frames

    # The cloud: one OpenVDBAsset per field, filePath per frame.
    vol = UsdVol.Volume.Define(stage, "/World/cloud")
    fields = [("density", first.grid)]
    if "surface" in grids and first.grid != "surface":
        fields.append(("surface", "surface"))
    vel = next((n for n in ("vel", "v", "velocity") if n in grids and grids[n]["value_type"].startswith("vec3")),
               None)
    if vel:
        fields.append(("vel", vel))
    for field, grid in fields:
        asset = UsdVol.OpenVDBAsset.Define(stage, f"/World/cloud/{field}")
        _set(asset.CreateFilePathAttr(), {t: Sdf.AssetPath(os.path.abspath(scenes[t].volume)) for t in times}, times)
        asset.CreateFieldNameAttr(grid)
        vol.CreateFieldRelationship(field, asset.GetPath())
    _custom(Sdf, vol.GetPrim(), first.settings)

    # The camera, time-sampled.
    cam = UsdGeom.Camera.Define(stage, "/World/camera")
    op = cam.AddTransformOp()
    focal, hap, vap = {}, {}, {}
    for t in times:
        c = scenes[t].camera
        fwd = [a - p for a, p in zip(c.aim, c.position)]
        op.Set(_matrix(Gf, c.position, fwd, c.up), t)
        focal[t], hap[t], vap[t] = film_back(c, meters_per_unit)
    _set(cam.CreateFocalLengthAttr(), focal, times)
    _set(cam.CreateHorizontalApertureAttr(), hap, times)
    _set(cam.CreateVerticalApertureAttr(), vap, times)
    c0 = first.camera
    cam.CreateClippingRangeAttr(Gf.Vec2f(float(c0.near), float(min(c0.far, 1e9))))
    cam.CreateProjectionAttr(UsdGeom.Tokens.perspective)
    rs = UsdRender.Settings.Define(stage, "/Render/cumulo")
    rs.CreateResolutionAttr(Gf.Vec2i(int(c0.width), int(c0.height)))
    rs.CreateCameraRel().SetTargets([cam.GetPath()])

    # The lights.
    UsdGeom.Scope.Define(stage, "/World/lights")
    for i, L0 in enumerate(first.lights):
        lp = f"/World/lights/{L0.name}"
        if L0.type == "environment":
            # A DomeLight: USD's latlong orientation is OpenEXR's, cumulo's
            # (cumulo.environment), so the map goes as it is and `rotate`
            # is the dome's rotation about +Y. A procedural sky is written
            # beside the stage as the map it renders.
            dome = UsdLux.DomeLight.Define(stage, lp)
            tex = L0.map
            if not tex:
                from . import environment
                tex = os.path.join(folder, f"{os.path.splitext(os.path.basename(path))[0]}_{L0.name}_sky.exr")
                _write_sky(environment.procedural_sky(L0.zenith, L0.horizon, L0.ground), tex)
            dome.CreateTextureFileAttr(Sdf.AssetPath(os.path.relpath(tex, folder) if not L0.map else tex))
            dome.CreateTextureFormatAttr("latlong")
            UsdGeom.Xformable(dome.GetPrim()).AddRotateYOp().Set(float(L0.rotate))
            inten = {t: float(scenes[t].lights[i].intensity) for t in times}
            col = {t: Gf.Vec3f(*[float(x) for x in scenes[t].lights[i].color]) for t in times}
            _set(dome.CreateIntensityAttr(), inten, times)
            _set(dome.CreateColorAttr(), col, times)
            _custom(Sdf, dome.GetPrim(), L0, skip=("name", "color", "intensity", "rotate", "map"))
            continue
        if L0.type == "distant":
            light = UsdLux.DistantLight.Define(stage, lp)
            light.CreateAngleAttr(float(L0.angle))
        else:
            light = UsdLux.SphereLight.Define(stage, lp)
            light.CreateRadiusAttr(0.0)
            light.CreateTreatAsPointAttr(True)
            if L0.type == "spot":
                sh = UsdLux.ShapingAPI.Apply(light.GetPrim())
                half = 0.5 * float(L0.cone)
                sh.CreateShapingConeAngleAttr(half)
                sh.CreateShapingConeSoftnessAttr(min(1.0, float(L0.penumbra) / half) if half > 0 else 0.0)
        xop = UsdGeom.Xformable(light.GetPrim()).AddTransformOp()
        inten, col = {}, {}
        for t in times:
            L = scenes[t].lights[i]
            pos = (0.0, 0.0, 0.0) if L.type == "distant" else L.position
            d = L.direction
            helper_up = (0.0, 1.0, 0.0) if abs(d[1]) < 0.99 * math.sqrt(sum(x * x for x in d)) else (0.0, 0.0, 1.0)
            xop.Set(_matrix(Gf, pos, d, helper_up), t)
            inten[t], col[t] = float(L.intensity), Gf.Vec3f(*[float(x) for x in L.color])
        _set(light.CreateIntensityAttr(), inten, times)
        _set(light.CreateColorAttr(), col, times)
        _custom(Sdf, light.GetPrim(), L0, skip=("name", "direction", "position", "color", "intensity", "angle"))

    tmp = os.path.join(folder, f".{os.path.splitext(os.path.basename(path))[0]}.tmp{os.getpid()}{ext}")
    try:
        if not stage.GetRootLayer().Export(tmp):
            raise IoError(f"{path}: USD could not write the stage")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path


def _open(path: str):
    _, _, Usd, *_ = _pxr()
    if not os.path.isfile(path):
        raise IoError(f"{path}: no such file")
    try:
        stage = Usd.Stage.Open(path)
    except Exception as e:   # pxr raises Tf.ErrorException
        raise IoError(f"{path}: not a USD stage: {str(e).strip().splitlines()[-1]}") from None
    if stage is None:
        raise IoError(f"{path}: not a USD stage")
    return stage


def _prims_of(stage, type_name: str) -> List[str]:
    return [str(p.GetPath()) for p in stage.Traverse() if p.GetTypeName() == type_name]


def read_camera_track(path, camera: str, frames: Optional[Sequence[float]] = None,
                      meters_per_unit: Optional[float] = None):
    """The USD camera prim ``camera`` of the stage ``path`` as a cumulo
    Track: at its time samples (those of its attributes and every ancestor's
    transform) or at ``frames``; the hierarchy composed
    (ComputeLocalToWorldTransform), a Z-up stage turned Y-up, positions
    scaled from the stage's metersPerUnit to ``meters_per_unit`` (default:
    the stage's, i.e. unchanged), the lens as a horizontal fov."""
    import numpy as np
    Gf, Sdf, Usd, UsdGeom, *_ = _pxr()
    from .tracks import Track
    path = os.fspath(path)
    stage = _open(path)
    prim = stage.GetPrimAtPath(camera) if Sdf.Path.IsValidPathString(camera) else None
    if prim is None or not prim.IsValid():
        cams = ", ".join(_prims_of(stage, "Camera")) or "none"
        raise InputError(f"{path}: no prim at '{camera}' (cameras: {cams})")
    if not prim.IsA(UsdGeom.Camera):
        cams = ", ".join(_prims_of(stage, "Camera")) or "none"
        raise InputError(f"{path}: '{camera}' is a {prim.GetTypeName() or 'typeless prim'}, not a Camera "
                         f"(cameras: {cams})")
    cam = UsdGeom.Camera(prim)
    samples = set()
    p = prim
    while p and p.IsValid() and not p.IsPseudoRoot():
        for a in p.GetAttributes():
            samples.update(a.GetTimeSamples())
        p = p.GetParent()
    if frames is None:
        times = sorted(samples) or [stage.GetStartTimeCode() if stage.HasAuthoredTimeCodeRange() else 1.0]
    else:
        if not samples and len(list(frames)) > 1:
            raise InputError(f"{path}: camera '{camera}' has no time samples, but frames "
                             f"{frames[0]:g}-{frames[-1]:g} were asked for")
        times = [float(f) for f in frames]
    zup = UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    R = np.array(Z_UP_TO_Y_UP) if zup else np.eye(3)
    scale = 1.0 if meters_per_unit is None else UsdGeom.GetStageMetersPerUnit(stage) / float(meters_per_unit)
    pos, aim, up, fov = [], [], [], []
    for t in times:
        M = cam.ComputeLocalToWorldTransform(Usd.TimeCode(t))
        o = np.array(M.Transform(Gf.Vec3d(0, 0, 0)))
        f = np.array(M.TransformDir(Gf.Vec3d(0, 0, -1)))
        u = np.array(M.TransformDir(Gf.Vec3d(0, 1, 0)))
        o, f, u = R @ o * scale, R @ f, R @ u
        f /= np.linalg.norm(f)
        pos.append(o)
        aim.append(o + f)
        up.append(u / np.linalg.norm(u))
        gc = cam.GetCamera(Usd.TimeCode(t))
        fov.append(hfov_from_usd(gc.focalLength, gc.horizontalAperture))
    return Track.from_keys(times, pos, aim, up=up, fov=fov, path=f"{path}:{camera}")


def split_prim_path(text) -> Optional[tuple]:
    """``"stage.usd:/World/proxy"`` → ``("stage.usd", "/World/proxy")``; None
    for anything else (a plain file name)."""
    import re
    m = re.match(r"^(.+\.usd[ac]?):(/.*)$", os.fspath(text), re.IGNORECASE)
    return (m.group(1), m.group(2)) if m else None


def _prim(stage, path: str, prim_path: str, schema, kind: str):
    _, Sdf, *_ = _pxr()
    prim = stage.GetPrimAtPath(prim_path) if Sdf.Path.IsValidPathString(prim_path) else None
    if prim is None or not prim.IsValid():
        have = ", ".join(_prims_of(stage, kind)) or "none"
        raise InputError(f"{path}: no prim at '{prim_path}' ({kind} prims: {have})")
    if not prim.IsA(schema):
        have = ", ".join(_prims_of(stage, kind)) or "none"
        raise InputError(f"{path}: '{prim_path}' is a {prim.GetTypeName() or 'typeless prim'}, not a {kind} "
                         f"({kind} prims: {have})")
    return prim


def _world_points(stage, prim, points):
    """Local points → cumulo's world: the prim's transform at the default
    time (ComputeLocalToWorldTransform), then Z-up → Y-up."""
    import numpy as np
    Gf, _, Usd, UsdGeom, *_ = _pxr()
    M = np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(Usd.TimeCode.Default()), dtype=np.float64)
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    W = P @ M[:3, :3] + M[3, :3]            # row vectors, as Gf
    if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z:
        W = W @ np.array(Z_UP_TO_Y_UP).T
    return W


def read_mesh(path, prim_path: str):
    """The ``UsdGeomMesh`` at ``prim_path`` as a cumulo Mesh (``_core.Mesh``,
    checked as the mesh files are: indices in range, finite points), its
    points in world space (Y-up)."""
    import numpy as np
    from . import _core
    _, _, _, UsdGeom, *_ = _pxr()
    path = os.fspath(path)
    stage = _open(path)
    prim = _prim(stage, path, prim_path, UsdGeom.Mesh, "Mesh")
    mesh = UsdGeom.Mesh(prim)
    pts, counts, idx = (mesh.GetPointsAttr().Get(), mesh.GetFaceVertexCountsAttr().Get(),
                        mesh.GetFaceVertexIndicesAttr().Get())
    where = f"{path}:{prim_path}"
    if pts is None or counts is None or idx is None:
        raise InputError(f"{where}: the mesh has no points or faces")
    W = np.ascontiguousarray(_world_points(stage, prim, pts), dtype=np.float32)
    return _core.make_mesh(where, W, [int(c) for c in counts], [int(i) for i in idx])


def read_points(path, prim_path: str) -> dict:
    """The ``UsdGeomPoints`` at ``prim_path`` as points-file columns (``x y z``
    in world space, Y-up; ``r g b`` from a per-point ``primvars:displayColor``;
    ``intensity`` from a per-point ``primvars:intensity``), as
    cumulo.points.read_points takes them."""
    import numpy as np
    _, _, _, UsdGeom, *_ = _pxr()
    path = os.fspath(path)
    stage = _open(path)
    prim = _prim(stage, path, prim_path, UsdGeom.Points, "Points")
    pts = UsdGeom.Points(prim).GetPointsAttr().Get()
    if pts is None or len(pts) == 0:
        raise InputError(f"{path}:{prim_path}: no points")
    W = _world_points(stage, prim, pts)
    cols = {"x": W[:, 0], "y": W[:, 1], "z": W[:, 2]}
    pv = UsdGeom.PrimvarsAPI(prim)
    cd = pv.GetPrimvar("displayColor")
    if cd and cd.HasValue():
        c = np.asarray(cd.ComputeFlattened(), dtype=np.float64).reshape(-1, 3)
        if len(c) == len(W):
            cols.update(r=c[:, 0], g=c[:, 1], b=c[:, 2])
    it = pv.GetPrimvar("intensity")
    if it and it.HasValue():
        v = np.asarray(it.ComputeFlattened(), dtype=np.float64).ravel()
        if len(v) == len(W):
            cols["intensity"] = v
    return cols
