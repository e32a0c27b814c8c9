"""The render camera in the EXR header, read back from rendered files.

A small dense ball of fog sits off the centre of a tilted, non-square
camera's view. The flat and the deep EXR carry ``worldToCamera`` and
``worldToNDC`` (docs/rendering.md, "Camera in the EXR header": Imath row
vectors, OpenEXR's camera space with +z the view direction, NDC x and y in
[-1, 1] over the display window with y up). Projecting the ball's centre
through worldToNDC must land on the pixel where cumulo rendered it (the most
opaque one), and worldToCamera must take the camera to the origin and the
aim onto +z at its distance; the formulas of Nuke's camera-from-metadata
scripts must rebuild the render camera and its lens. OpenImageIO (``oiiotool --info -v``), as a
second reader, sees the same matrices. The compositing verbs carry the
camera to what they write, and empty pixels have Z = 0 in the flat render
and in the flattened deep render alike.
"""
from __future__ import annotations

import dataclasses
import re
import shutil
import subprocess

import numpy as np
import pytest

import cumulo
from cumulo import _core, io
from cumulo import comp as cp
from cumulo import render as rn

VS = 0.02
BALL, RADIUS = np.array([0.55, -0.3, 0.25]), 0.15
W, H = 80, 48
CAMERA = rn.Camera(position=(0.4, 0.5, 4.0), aim=(-0.2, 0.1, 0.0), fov=40, width=W, height=H, near=0.01, far=100)
CAMERA_KEYS = {"worldToCamera", "worldToNDC", "cumulo/camera/position", "cumulo/camera/focal_length_mm",
               "cumulo/camera/horizontal_aperture_mm", "cumulo/camera/vertical_aperture_mm",
               "cumulo/camera/horizontal_fov_deg", "cumulo/camera/vertical_fov_deg",
               "cumulo/camera/near_clip", "cumulo/camera/far_clip"}


def ball_grid():
    """(1 − d²/R²)² of peak 3 around BALL, on voxels of VS (index origin at
    the ball's lower corner)."""
    n = int(np.ceil(2 * RADIUS / VS)) + 3
    lo = np.floor((BALL - RADIUS) / VS).astype(int) - 1
    idx = np.indices((n, n, n), dtype=np.float64).reshape(3, -1).T + lo
    d2 = (((idx * VS) - BALL) ** 2).sum(axis=1) / RADIUS ** 2
    a = (3.0 * np.clip(1.0 - d2, 0.0, None) ** 2).astype(np.float32).reshape(n, n, n)
    return io.dense_to_grid(a, voxel_size=VS, origin=tuple(int(v) for v in lo))


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    d = tmp_path_factory.mktemp("exr_meta")
    scene = rn.Scene(volume=ball_grid(), camera=CAMERA,
                     lights=[rn.Light("key", direction=(-0.4, -1, -0.3), shadow="none")],
                     settings=rn.RenderSettings(K=4, half=False, **rn.THESIS_LOOK))
    r = rn.render(scene, want_deep=True)
    rn.write_outputs(r, exr=d / "ball.exr", deep=d / "ball.deep.exr")
    return {"dir": d, "result": r, "flat": d / "ball.exr", "deep": d / "ball.deep.exr"}


def header(path) -> dict:
    return {a.name: a.value for a in _core.read_exr_attributes(str(path))}


def project(m, p) -> np.ndarray:
    """p · M (row vector, w = 1)."""
    return np.append(np.asarray(p, dtype=np.float64), 1.0) @ np.asarray(m, dtype=np.float64)


def pixel_of(ndc_matrix, p):
    x, y, _, w = project(ndc_matrix, p)
    return (x / w + 1) * W / 2, (1 - y / w) * H / 2


def alpha(img) -> np.ndarray:
    return np.asarray(img.array)[..., list(img.channels).index("A")]


@pytest.mark.parametrize("which", ["flat", "deep"])
def test_world_to_ndc_projects_the_ball_onto_the_pixel_it_was_rendered_at(rendered, which):
    h = header(rendered[which])
    assert CAMERA_KEYS <= set(h)
    px, py = pixel_of(h["worldToNDC"], BALL)
    assert 10 < px < W - 10 and 8 < py < H - 8 and abs(px - W / 2) > 10   # off-centre, in the frame
    a = alpha(rendered["result"].image if which == "flat" else cp.deep_flatten(rendered["deep"]))
    iy, ix = np.unravel_index(np.argmax(a), a.shape)
    assert abs(ix + 0.5 - px) <= 1.0 and abs(iy + 0.5 - py) <= 1.0, (ix, iy, px, py)
    # The ball is symmetric: its alpha's centroid is the projected centre.
    ys, xs = np.indices(a.shape) + 0.5
    assert abs((a * xs).sum() / a.sum() - px) < 0.25
    assert abs((a * ys).sum() / a.sum() - py) < 0.25


def test_world_to_camera_puts_the_camera_at_the_origin_and_the_aim_on_plus_z(rendered):
    h = header(rendered["flat"])
    m = h["worldToCamera"]
    np.testing.assert_allclose(project(m, CAMERA.position)[:3], 0.0, atol=1e-5)
    dist = np.linalg.norm(np.subtract(CAMERA.aim, CAMERA.position))
    np.testing.assert_allclose(project(m, CAMERA.aim)[:3], [0.0, 0.0, dist], atol=1e-5)
    # z is the depth the Z channel holds: at the ball's pixel, about its centre's.
    r = rendered["result"]
    px, py = pixel_of(h["worldToNDC"], BALL)
    z = np.asarray(r.image.array)[int(py), int(px), list(r.channels).index("Z")]
    assert abs(z - project(m, BALL)[2]) < 0.25 * RADIUS
    # worldToNDC is worldToCamera then a projection that keeps the camera frame.
    P = np.linalg.inv(np.asarray(m, dtype=np.float64)) @ np.asarray(h["worldToNDC"], dtype=np.float64)
    th = np.tan(np.radians(CAMERA.fov / 2))
    np.testing.assert_allclose(P[0, 0], 1 / th, rtol=1e-5)
    np.testing.assert_allclose(P[1, 1], 1 / (th * H / W), rtol=1e-5)
    np.testing.assert_allclose(P[:, 3], [0, 0, 1, 0], atol=1e-6)       # w = z
    assert h["cumulo/camera/position"] == pytest.approx(list(CAMERA.position))
    assert h["cumulo/camera/horizontal_fov_deg"] == pytest.approx(CAMERA.fov, rel=1e-6)
    # A lens given as a field of view: a 36 mm film back (as cumulo's USD export).
    assert h["cumulo/camera/focal_length_mm"] == pytest.approx(36.0 / (2 * th), rel=1e-6)
    assert h["cumulo/camera/near_clip"] == pytest.approx(CAMERA.near)
    assert h["cumulo/camera/far_clip"] == pytest.approx(CAMERA.far)
    deep = header(rendered["deep"])
    for k in CAMERA_KEYS:
        assert deep[k] == h[k], k


def test_nuke_camera_from_metadata_scripts_rebuild_the_render_camera(rendered):
    """The published Nuke readers' formulas, in numpy (docs/rendering.md):
    metadataToCamera's camera-to-world matrix (its Matrix node: rows m0 m1
    −m2 tx, ..., t = −R·(m12, m13, m14)), Hezer's focal length and
    Lelievre's apertures from worldToNDC · worldToCamera⁻¹."""
    h = header(rendered["flat"])
    m = np.asarray(h["worldToCamera"], dtype=np.float64).reshape(16)
    R = m[[0, 1, 2, 4, 5, 6, 8, 9, 10]].reshape(3, 3)
    world = np.eye(4)
    world[:3, :3] = R * [1, 1, -1]
    world[:3, 3] = -R @ m[12:15]
    # Nuke's camera sits at the render camera and looks down its local −Z
    # toward the aim; its local +X is the image's right, +Y its up.
    np.testing.assert_allclose(world[:3, 3], CAMERA.position, atol=1e-5)
    forward = np.subtract(CAMERA.aim, CAMERA.position)
    forward /= np.linalg.norm(forward)
    np.testing.assert_allclose(-world[:3, 2], forward, atol=1e-6)
    cd = rn.to_core(CAMERA)
    right = np.subtract(_core.camera_ray(cd, W, H / 2), _core.camera_ray(cd, 0, H / 2))
    assert np.dot(world[:3, 0], right) > 0 and abs(np.dot(world[:3, 0], forward)) < 1e-6
    assert world[1, 1] > 0.9                                # up stays up
    # The lens from the projection.
    P = np.linalg.inv(np.asarray(h["worldToCamera"], dtype=np.float64)) @ np.asarray(h["worldToNDC"],
                                                                                        dtype=np.float64)
    x, _, _, w = np.array([1.0, 0.0, 1.0, 1.0]) @ P
    hap, vap = h["cumulo/camera/horizontal_aperture_mm"], h["cumulo/camera/vertical_aperture_mm"]
    focal = h["cumulo/camera/focal_length_mm"]
    assert x / w * hap / 2 == pytest.approx(focal, rel=1e-5)
    assert 2 * focal / P[0, 0] == pytest.approx(hap, rel=1e-5)
    assert 2 * focal / P[1, 1] == pytest.approx(vap, rel=1e-5)


@pytest.mark.skipif(shutil.which("oiiotool") is None, reason="oiiotool not installed")
def test_oiio_reads_the_same_matrices(rendered):
    h = header(rendered["flat"])
    for which in ("flat", "deep"):
        out = subprocess.run(["oiiotool", "--info", "-v", str(rendered[which])], capture_output=True, text=True,
                             check=True).stdout
        for name in ("worldToCamera", "worldToNDC"):
            line = next(ln for ln in out.splitlines() if ln.strip().startswith(name + ":"))
            numbers = [float(v) for v in re.findall(r"[-+]?\d*\.?\d+(?:[eE][-+]?\d+)?", line.split(":", 1)[1])]
            np.testing.assert_allclose(np.reshape(numbers, (4, 4)), np.asarray(h[name]), rtol=1e-5, atol=1e-6,
                                       err_msg=f"{which} {name}")


def test_compositing_carries_the_camera(rendered, tmp_path):
    flat, deep = str(rendered["flat"]), str(rendered["deep"])
    want = {k: v for k, v in header(flat).items() if k in CAMERA_KEYS}
    cp.deep_flatten(deep, tmp_path / "f.exr")
    cp.deep_merge([deep, deep], tmp_path / "m.exr")
    cp.deep_flatten_held_out(deep, deep, tmp_path / "h.exr")
    cp.depth(flat, tmp_path / "z.exr")
    cp.depth(deep, tmp_path / "zd.exr")
    cp.regrade(flat, {"key": (1, 0.5, 0.2)}, exr=tmp_path / "r.exr")
    for out in ("f", "m", "h", "z", "zd", "r"):
        got = header(tmp_path / f"{out}.exr")
        assert {k: v for k, v in got.items() if k in CAMERA_KEYS} == want, out
        assert "cumulo/scene" not in got, out           # no longer that render
    # An image in memory has no header: nothing to carry.
    cp.deep_flatten(rendered["result"].deep, tmp_path / "mem.exr")
    assert not CAMERA_KEYS & set(header(tmp_path / "mem.exr"))


def test_empty_pixels_have_z_zero_in_the_flat_and_the_flattened_deep_render(rendered):
    r = rendered["result"]
    flat_z = np.asarray(r.image.array)[..., list(r.channels).index("Z")]
    flattened = cp.deep_flatten(rendered["deep"])
    fz = np.asarray(flattened.array)[..., list(flattened.channels).index("Z")]
    empty = np.asarray(cp.read_deep(rendered["deep"]).counts) == 0
    assert empty.sum() > W * H // 2
    assert np.all(alpha(r.image)[empty] == 0) and np.all(alpha(flattened)[empty] == 0)
    assert np.all(flat_z[empty] == 0) and np.all(fz[empty] == 0)
    np.testing.assert_array_equal(flat_z == 0, fz == 0)


@pytest.mark.parametrize("compression, zip_level, oiio_name", [
    ("zip", 0, "zip"), ("zip", 1, "zip"), ("piz", 0, "piz"), ("dwaa", 0, "dwaa")])
def test_the_exr_is_written_with_the_compression_asked_for(rendered, tmp_path, compression, zip_level, oiio_name):
    """RenderSettings.compression and zip_level reach the file: OpenImageIO
    reads the compression back; lossless ones give the same pixels, zip at
    level 1 a larger file than OpenEXR's default level (4)."""
    r = rendered["result"]
    out = tmp_path / f"{compression}{zip_level}.exr"
    s = dataclasses.replace(r.scene.settings, compression=compression, zip_level=zip_level)
    rn.write_outputs(dataclasses.replace(r, scene=dataclasses.replace(r.scene, settings=s)), exr=out)
    if shutil.which("iinfo"):
        info = subprocess.run(["iinfo", "-v", str(out)], capture_output=True, text=True, check=True).stdout
        assert re.search(rf'compression: "{oiio_name}', info), info
    back = cp.read_flat(out).array
    if compression != "dwaa":
        np.testing.assert_array_equal(back, cp.read_flat(rendered["flat"]).array)
    if compression == "zip" and zip_level == 1:
        assert out.stat().st_size > rendered["flat"].stat().st_size


@pytest.mark.parametrize("field, value, match", [
    ("compression", "zip9", "compression must be one of"), ("zip_level", 10, "zip_level must be 0..9")])
def test_a_bad_compression_setting_is_refused_before_the_march(field, value, match):
    scene = rn.Scene(volume=ball_grid(), camera=CAMERA, lights=[rn.Light("key", direction=(0, -1, 0), shadow="none")],
                     settings=rn.RenderSettings(**{field: value}))
    with pytest.raises(_core.InputError, match=match):
        rn.render(scene)


def _attributes(data: bytes):
    """(name, type, offset of its size field, size) of each attribute of a
    single-part EXR header, walked by the size fields."""
    out, pos = [], 8
    while data[pos] != 0:
        name_end = data.index(b"\0", pos)
        type_end = data.index(b"\0", name_end + 1)
        size = int.from_bytes(data[type_end + 1:type_end + 5], "little")
        out.append((data[pos:name_end].decode(), data[name_end + 1:type_end].decode(), type_end + 1, size))
        pos = type_end + 5 + size
    return out


@pytest.mark.parametrize("which", ["flat", "deep"])
def test_a_size_field_that_disagrees_with_how_openexr_reads_its_type_is_refused(rendered, tmp_path, which):
    """OpenEXR reads a channel list up to its empty name and a fixed-size
    type (float, box2i, v2f, m44f …) for its own size, whatever the size
    field says; cumulo's walk of the header follows the size fields. Where
    they disagree the two would read on from different bytes, and OpenEXR's
    reading from bytes never checked (fuzz_deep_exr found a 2 GiB string
    that way). Each such attribute, its size one more, is refused by name."""
    data = rendered[which].read_bytes()
    attrs = _attributes(data)
    cp.read_deep(rendered["deep"]) if which == "deep" else cp.read_flat(rendered["flat"])  # the file as written reads
    checked = {"chlist", "float", "box2i", "v2f", "m44f", "compression", "lineOrder"}
    seen = set()
    for name, typ, at, size in attrs:
        if typ not in checked:
            continue
        seen.add(typ)
        bad = bytearray(data)
        bad[at:at + 4] = (size + 1).to_bytes(4, "little")
        path = tmp_path / f"{name.replace('/', '_')}.exr"
        path.write_bytes(bytes(bad))
        with pytest.raises(cumulo.Error) as e:
            cp.read_deep(path) if which == "deep" else cp.read_flat(path)
        assert str(path) in str(e.value)
        assert f"attribute '{name}' ({typ}) claims {size + 1} bytes" in str(e.value), str(e.value)
    assert checked <= seen, seen


def test_a_preview_whose_pixels_disagree_with_its_size_is_refused(rendered, tmp_path):
    """OpenEXR reads a preview by its width and height (4 bytes a pixel),
    not by its size field: a size that disagrees is refused by name."""
    data = rendered["flat"].read_bytes()
    end = _attributes(data)[-1]
    header_end = end[2] + 4 + end[3]  # the empty name that ends the header

    def with_preview(w, h, size):
        value = w.to_bytes(4, "little") + h.to_bytes(4, "little") + bytes(size - 8)
        attr = b"preview\0preview\0" + size.to_bytes(4, "little") + value
        return data[:header_end] + attr + data[header_end:]

    path = tmp_path / "preview.exr"
    path.write_bytes(with_preview(2, 2, 8 + 16))
    try:  # the chunk offsets now point 40 bytes early: what OpenEXR makes of that
        cp.read_flat(path)
    except cumulo.Error as e:
        assert "(preview)" not in str(e), str(e)
    for w, h in [(3, 2), (1 << 31, 2), (1 << 30, 1 << 30)]:
        path.write_bytes(with_preview(w, h, 8 + 16))
        with pytest.raises(cumulo.Error) as e:
            cp.read_flat(path)
        assert f"attribute 'preview' (preview) is {w}x{h} pixels in 24 bytes" in str(e.value), str(e.value)
