"""USD export and import (cumulo.usd, ``cumulo usd``), checked with pxr
itself: the exported stage's camera rays (Gf.Camera's frustum) and light
directions are cumulo's own, frame by frame; a camera read back is the
same track; stages the tests write with pxr (transform stacks, Z-up,
animated) import as the cameras pxr says they are; bad input is one line."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cumulo import InputError, _core, io, usd
from cumulo import render as rn
from cumulo import shot as sh
from cumulo import tracks

from conftest import error_line

pxr = pytest.importorskip("pxr")
from pxr import Gf, Usd, UsdGeom, UsdLux, UsdVol  # noqa: E402

SCRIPT = '''\
import math
from cumulo.render import Scene, Camera, Light, RenderSettings
from cumulo.shot import Shot

def per_frame(scene, frame):
    a = math.radians(15 * frame)
    scene.camera.position = (6 * math.sin(a), 0.5 + 0.1 * frame, 6 * math.cos(a))
    scene.lights[1].intensity = 0.5 + 0.1 * frame

scene = Scene(volume={vdb!r},
              camera=Camera(position=(0, 0.5, 6), aim=(0, 0.2, 0), {lens}, width=64, height=40),
              lights=[Light("sun", direction=(-0.5, -1, -0.3), angle=0.8, resolution=(24, 24, 24)),
                      Light("lamp", type="spot", position=(3, 2, 3), direction=(-3, -2, -3), cone=40, penumbra=5,
                            color=(1, 0.8, 0.6), resolution=(24, 24, 24)),
                      Light("glow", type="point", position=(0, 0, 0), shadow="box", dsm_k=9)],
              settings=RenderSettings(K=4, phase="dual", phase_g=0.7))
shot = Shot(scene, frames="1-4", exr="out/u.####.exr", per_frame=per_frame)
'''


@pytest.fixture(scope="module")
def vdb(tmp_path_factory) -> Path:
    n = 12
    idx = np.indices((n, n, n), dtype=np.float64) - (n - 1) / 2
    a = np.exp(-(idx ** 2).sum(axis=0) / 10.0).astype(np.float32)
    a[a < 1e-3] = 0
    p = tmp_path_factory.mktemp("uvol") / "blob.vdb"
    io.write_vdb(p, {"density": io.dense_to_grid(a, voxel_size=0.1, origin=(-6, -6, -6))})
    return p


def script(folder: Path, vdb: Path, lens="fov=35") -> Path:
    p = folder / "shot.py"
    p.write_text(SCRIPT.format(vdb=str(vdb), lens=lens))
    return p


def cumulo_rays(camera: rn.Camera, pixels):
    cd = rn.to_core(camera)
    return np.array([_core.camera_ray(cd, x, y) for x, y in pixels])


def usd_rays(stage, path, t, width, height, pixels):
    """Rays through pixel positions from pxr's own camera model."""
    gc = UsdGeom.Camera(stage.GetPrimAtPath(path)).GetCamera(Usd.TimeCode(t))
    fr = gc.frustum
    out = []
    for x, y in pixels:
        ndc = Gf.Vec2d(2.0 * x / width - 1.0, 1.0 - 2.0 * y / height)
        ray = fr.ComputePickRay(ndc)
        d = np.array(ray.direction)
        out.append(d / np.linalg.norm(d))
    return np.array(out), np.array(fr.position)


PIXELS = [(0.5, 0.5), (32, 20), (63.5, 0.5), (10.25, 39.5), (50, 7)]


@pytest.mark.parametrize("lens", ["fov=35", "focal=50, aperture=1.417"])
def test_export_cameras_lights_and_volume_match_cumulo(cli, vdb, tmp_path, lens):
    p = script(tmp_path, vdb, lens)
    out = tmp_path / "shot.usda"
    r = cli("usd", "export", p, "-o", out, "--meters-per-unit", "0.01")
    assert r.returncode == 0, r.stderr
    stage = Usd.Stage.Open(str(out))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y and UsdGeom.GetStageMetersPerUnit(stage) == 0.01
    shot = sh.load_shot(p)
    for f in shot.frames:
        s = shot.scene_for(f)
        got, pos = usd_rays(stage, "/World/camera", f, 64, 40, PIXELS)
        np.testing.assert_allclose(got, cumulo_rays(s.camera, PIXELS), atol=2e-6)
        np.testing.assert_allclose(pos, s.camera.position, atol=1e-9)
        for L in s.lights:
            prim = stage.GetPrimAtPath(f"/World/lights/{L.name}")
            M = UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(Usd.TimeCode(f))
            d = np.array(M.TransformDir(Gf.Vec3d(0, 0, -1)))
            np.testing.assert_allclose(d / np.linalg.norm(d), np.array(L.direction) / np.linalg.norm(L.direction),
                                       atol=1e-9)
            if L.type != "distant":
                np.testing.assert_allclose(np.array(M.ExtractTranslation()), L.position, atol=1e-9)
        assert UsdLux.SphereLight(stage.GetPrimAtPath("/World/lights/lamp")).GetIntensityAttr().Get(f) == \
            pytest.approx(0.5 + 0.1 * f)
    # 50 mm on Maya's 1.417 in back is USD's focalLength 50 (mm = tenths of a cm).
    cam = UsdGeom.Camera(stage.GetPrimAtPath("/World/camera"))
    if "focal" in lens:
        assert cam.GetFocalLengthAttr().Get() == pytest.approx(50.0)
        assert cam.GetHorizontalApertureAttr().Get() == pytest.approx(1.417 * 25.4)
    sun = UsdLux.DistantLight(stage.GetPrimAtPath("/World/lights/sun"))
    assert sun.GetAngleAttr().Get() == pytest.approx(0.8)
    lamp = stage.GetPrimAtPath("/World/lights/lamp")
    assert UsdLux.ShapingAPI(lamp).GetShapingConeAngleAttr().Get() == pytest.approx(20.0)   # the half angle
    glow = stage.GetPrimAtPath("/World/lights/glow")
    assert glow.GetAttribute("cumulo:shadow").Get() == "box" and glow.GetAttribute("cumulo:dsm_k").Get() == 9
    vol = UsdVol.Volume(stage.GetPrimAtPath("/World/cloud"))
    asset = UsdVol.OpenVDBAsset(stage.GetPrimAtPath(vol.GetFieldPath("density")))
    assert asset.GetFilePathAttr().Get().path == str(vdb) and asset.GetFieldNameAttr().Get() == "density"
    assert vol.GetPrim().GetAttribute("cumulo:K").Get() == 4.0
    assert vol.GetPrim().GetAttribute("cumulo:phase").Get() == "dual"
    res = stage.GetPrimAtPath("/Render/cumulo").GetAttribute("resolution").Get()
    assert tuple(res) == (64, 40)


def test_camera_round_trips_through_usd(cli, vdb, tmp_path):
    p = script(tmp_path, vdb)
    out = tmp_path / "shot.usdc"
    assert cli("usd", "export", p, "-o", out).returncode == 0
    r = cli("usd", "import", out, "--camera", "/World/camera", "-o", tmp_path / "cam.track")
    assert r.returncode == 0, r.stderr
    assert "4 keys, frames 1-4" in r.stdout
    track = tracks.read_track(tmp_path / "cam.track")
    shot = sh.load_shot(p)
    for f in shot.frames:
        s = shot.scene_for(f)
        np.testing.assert_allclose(cumulo_rays(track.camera(f, s.camera), PIXELS), cumulo_rays(s.camera, PIXELS),
                                   atol=2e-6)


def _camera_stage(path: Path, zup: bool):
    """A camera under a parent with a transform stack (translate, rotate,
    scale), its own translate animated over frames 1-3; the same world
    camera in a Y-up or a Z-up stage."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if zup else UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    root = UsdGeom.Xform.Define(stage, "/World")
    if zup:   # Y-up content turned into Z-up: +90° about X
        root.AddRotateXOp().Set(90.0)
    rig = UsdGeom.Xform.Define(stage, "/World/rig")
    rig.AddTranslateOp().Set(Gf.Vec3d(1, 2, 3))
    rig.AddRotateYOp().Set(30.0)
    rig.AddScaleOp().Set(Gf.Vec3f(2, 2, 2))
    cam = UsdGeom.Camera.Define(stage, "/World/rig/cam")
    t = cam.AddTranslateOp()
    for f in (1, 2, 3):
        t.Set(Gf.Vec3d(0.1 * f, 0, 4), f)
    cam.AddRotateXOp().Set(-10.0)
    cam.CreateFocalLengthAttr(35.0)
    cam.CreateHorizontalApertureAttr(24.0)
    cam.CreateVerticalApertureAttr(24.0 * 40 / 64)   # the image's aspect: cumulo fits the width
    UsdGeom.Mesh.Define(stage, "/World/ground")
    stage.GetRootLayer().Save()
    return stage


def test_import_composes_the_hierarchy_in_any_up_axis(tmp_path):
    ys, zs = tmp_path / "y.usda", tmp_path / "z.usda"
    sy = _camera_stage(ys, zup=False)
    _camera_stage(zs, zup=True)
    ty = usd.read_camera_track(ys, "/World/rig/cam")
    tz = usd.read_camera_track(zs, "/World/rig/cam")
    assert list(ty.frames) == [1.0, 2.0, 3.0]
    base = rn.Camera(width=64, height=40)
    for f in (1, 2, 3):
        # pxr's own camera of the Y-up stage is the imported one ...
        want, pos = usd_rays(sy, "/World/rig/cam", f, 64, 40, PIXELS)
        cy = ty.camera(f, base)
        np.testing.assert_allclose(cumulo_rays(cy, PIXELS), want, atol=1e-5)
        np.testing.assert_allclose(cy.position, pos, atol=1e-9)
        assert cy.fov == pytest.approx(math.degrees(2 * math.atan(24.0 / 70.0)))
        # ... and the Z-up stage gives the same world camera.
        np.testing.assert_allclose(cumulo_rays(tz.camera(f, base), PIXELS), want, atol=1e-5)
    # Units: the stage is in cm; asked for metres, positions scale by 0.01.
    tm = usd.read_camera_track(ys, "/World/rig/cam", meters_per_unit=1.0)
    np.testing.assert_allclose(tm.camera(2, base).position, np.array(ty.camera(2, base).position) * 0.01, atol=1e-12)


def test_bad_input_is_one_line_and_writes_nothing(cli, vdb, tmp_path):
    st = tmp_path / "y.usda"
    _camera_stage(st, zup=False)
    out = tmp_path / "cam.track"
    e = error_line(cli("usd", "import", st, "--camera", "/World/nope", "-o", out))
    assert "no prim at '/World/nope' (cameras: /World/rig/cam)" in e
    e = error_line(cli("usd", "import", st, "--camera", "/World/ground", "-o", out))
    assert "'/World/ground' is a Mesh, not a Camera" in e
    still = tmp_path / "still.usda"
    s = Usd.Stage.CreateNew(str(still))
    UsdGeom.Camera.Define(s, "/cam").CreateFocalLengthAttr(50.0)
    s.GetRootLayer().Save()
    e = error_line(cli("usd", "import", still, "--camera", "/cam", "--frames", "1-10", "-o", out))
    assert "has no time samples" in e
    assert "no such file" in error_line(cli("usd", "import", tmp_path / "none.usda", "--camera", "/c", "-o", out))
    (tmp_path / "junk.usda").write_text("this is not usd")
    assert "not a USD stage" in error_line(cli("usd", "import", tmp_path / "junk.usda", "--camera", "/c", "-o", out))
    assert not out.exists()
    p = script(tmp_path, vdb)
    assert ".usda, .usdc or .usd" in error_line(cli("usd", "export", p, "-o", tmp_path / "x.abc"))
    assert not list(tmp_path.glob("*.tmp*"))
    # Without usd-core: the one-line hint.
    code = ("import sys; sys.modules['pxr'] = None\nfrom cumulo.cli import main\n"
            f"sys.exit(main(['usd', 'export', {str(p)!r}, '-o', {str(tmp_path / 'z.usda')!r}]))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 2 and "pip install 'cumulo[usd]'" in r.stderr, r.stderr


def test_in_memory_volume_is_refused():
    blob = io.dense_to_grid(np.ones((4, 4, 4), np.float32), voxel_size=0.1)
    shot = sh.Shot(rn.Scene(volume=blob, lights=[rn.Light("k")]), frames="1", exr="/tmp/never.####.exr")
    with pytest.raises(InputError, match="in-memory grid"):
        usd.export_stage(shot, "/tmp/never.usda")


def test_usd_mesh_is_a_modelling_proxy_and_usd_points_are_lights(cli, tmp_path):
    """A cube UsdGeomMesh under a translated, scaled parent in a Z-up stage:
    `cumulo model stage.usda:/World/rig/box` models it where pxr says it is;
    UsdGeomPoints with displayColor become lights at their world positions."""
    st = tmp_path / "props.usda"
    stage = Usd.Stage.CreateNew(str(st))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    rig = UsdGeom.Xform.Define(stage, "/World/rig")
    rig.AddTranslateOp().Set(Gf.Vec3d(1, 2, 3))
    rig.AddScaleOp().Set(Gf.Vec3f(2, 2, 2))
    box = UsdGeom.Mesh.Define(stage, "/World/rig/box")
    corners = [(x, y, z) for z in (-0.5, 0.5) for y in (-0.5, 0.5) for x in (-0.5, 0.5)]
    box.CreatePointsAttr([Gf.Vec3f(*c) for c in corners])
    faces = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    box.CreateFaceVertexCountsAttr([4] * 6)
    box.CreateFaceVertexIndicesAttr([i for f in faces for i in f])
    pts = UsdGeom.Points.Define(stage, "/World/rig/glow")
    pts.CreatePointsAttr([Gf.Vec3f(0, 0, 0), Gf.Vec3f(0.25, 0, 0)])
    pts.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex).Set([Gf.Vec3f(1, 0.5, 0.25), Gf.Vec3f(0, 1, 0)])
    stage.GetRootLayer().Save()
    # World: centre (1, 2, 3) Z-up → (1, 3, -2) Y-up; side 2.
    mesh = usd.read_mesh(st, "/World/rig/box")
    lo, hi = mesh.bounds()
    np.testing.assert_allclose(lo, (0, 2, -3), atol=1e-6)
    np.testing.assert_allclose(hi, (2, 4, -1), atol=1e-6)
    assert mesh.quad_count == 6
    out = tmp_path / "box.vdb"
    r = cli("model", f"{st}:/World/rig/box", "-o", out, "--voxel-size", "0.1")
    assert r.returncode == 0, r.stderr
    b = io.info(str(out), grid="density")[0]["world_bbox"]
    assert np.all(np.array(b[0]) > (-0.5, 1.5, -3.5)) and np.all(np.array(b[1]) < (2.5, 4.5, -0.5))
    lights = rn.lights_from_points(f"{st}:/World/rig/glow", prefix="g")
    assert [L.name for L in lights] == ["g1", "g2"]
    np.testing.assert_allclose(lights[1].position, (1.5, 3, -2), atol=1e-6)
    np.testing.assert_allclose(lights[0].color, (1, 0.5, 0.25), atol=1e-6)
    # The wrong kind of prim, or none: one line naming what the stage has.
    with pytest.raises(InputError, match=r"'/World/rig/glow' is a Points, not a Mesh \(Mesh prims: /World/rig/box\)"):
        usd.read_mesh(st, "/World/rig/glow")
    assert "no prim at '/World/nope'" in error_line(cli("model", f"{st}:/World/nope", "-o", tmp_path / "n.vdb"))
    assert not (tmp_path / "n.vdb").exists()
    bad = UsdGeom.Mesh.Define(stage, "/World/bad")
    bad.CreatePointsAttr([Gf.Vec3f(0, 0, 0)] * 3)
    bad.CreateFaceVertexCountsAttr([3])
    bad.CreateFaceVertexIndicesAttr([0, 1, 7])
    stage.GetRootLayer().Save()
    with pytest.raises(InputError, match="vertex index 7 out of range"):
        usd.read_mesh(st, "/World/bad")


def test_a_vdb_sequence_is_a_time_sampled_file_path_and_surface_a_field(cli, tmp_path):
    """A shot whose volume is one VDB per frame (density and surface grids):
    the density and surface OpenVDBAssets' filePath are time samples, one
    file per frame."""
    n = 8
    a = np.zeros((n, n, n), np.float32)
    a[2:6, 2:6, 2:6] = 1.0
    for f in (1, 2, 3):
        io.write_vdb(tmp_path / f"seq.{f:04d}.vdb",
                     {"density": io.dense_to_grid(a * f, voxel_size=0.1, origin=(-4, -4, -4)),
                      "surface": io.dense_to_grid(-a, voxel_size=0.1, origin=(-4, -4, -4), name="surface",
                                                  grid_class="level set", background=0.1)})
    p = tmp_path / "seq.py"
    p.write_text(f'''from cumulo.render import Scene, Camera, Light
from cumulo.shot import Shot
def per_frame(scene, frame):
    scene.volume = {str(tmp_path)!r} + f"/seq.{{frame:04d}}.vdb"
scene = Scene(volume={str(tmp_path / "seq.0001.vdb")!r}, camera=Camera(width=16, height=8), lights=[Light("k")])
shot = Shot(scene, frames="1-3", exr="out/s.####.exr", per_frame=per_frame)
''')
    out = tmp_path / "seq.usda"
    r = cli("usd", "export", p, "-o", out)
    assert r.returncode == 0, r.stderr
    stage = Usd.Stage.Open(str(out))
    vol = UsdVol.Volume(stage.GetPrimAtPath("/World/cloud"))
    assert set(vol.GetFieldPaths()) == {"density", "surface"}
    for field, grid in (("density", "density"), ("surface", "surface")):
        asset = UsdVol.OpenVDBAsset(stage.GetPrimAtPath(vol.GetFieldPath(field)))
        attr = asset.GetFilePathAttr()
        assert attr.GetTimeSamples() == [1.0, 2.0, 3.0]
        for f in (1, 2, 3):
            assert attr.Get(f).path == str(tmp_path / f"seq.{f:04d}.vdb")
        assert asset.GetFieldNameAttr().Get() == grid


def test_an_environment_light_is_a_dome_light_with_its_map_and_rotation(tmp_path):
    """USD's DomeLight latlong is OpenEXR's, cumulo's: the map as it is,
    rotate as rotateY; a procedural sky becomes the map it renders."""
    from pxr import Usd, UsdLux
    from cumulo import environment as env
    vdb = tmp_path / "ball.vdb"
    io.write_vdb(str(vdb), {"density": io.dense_to_grid(np.ones((4, 4, 4), np.float32), voxel_size=0.1)})
    lights = [rn.Light("sky", type="environment", rotate=30.0, intensity=2.0, samples=8),
              rn.Light("hdri", type="environment", map=str(tmp_path / "studio.exr"))]
    shot = sh.Shot(rn.Scene(volume=str(vdb), lights=lights), frames="1", exr=str(tmp_path / "o.####.exr"))
    path = usd.export_stage(shot, str(tmp_path / "env.usda"))
    stage = Usd.Stage.Open(path)
    sky = UsdLux.DomeLight(stage.GetPrimAtPath("/World/lights/sky"))
    assert sky and sky.GetTextureFormatAttr().Get() == "latlong"
    assert sky.GetIntensityAttr().Get() == pytest.approx(2.0)
    assert stage.GetPrimAtPath("/World/lights/sky").GetAttribute("xformOp:rotateY").Get() == pytest.approx(30.0)
    tex = tmp_path / sky.GetTextureFileAttr().Get().path
    from cumulo import color
    got = np.asarray(color.read_image(str(tex)).array)[..., :3]
    want = env.procedural_sky(lights[0].zenith, lights[0].horizon, lights[0].ground)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)
    assert stage.GetPrimAtPath("/World/lights/sky").GetAttribute("cumulo:samples").Get() == 8
    hdri = UsdLux.DomeLight(stage.GetPrimAtPath("/World/lights/hdri"))
    assert hdri.GetTextureFileAttr().Get().path == str(tmp_path / "studio.exr")
