"""Compositing: light-pass regrading, deep flatten / merge / holdout, depth.

Inputs are small renders made here (96 x 64, two distant lights) plus the
real deep files in shared/data/exr when present.

Chunks. Two clouds rendered separately and deep-merged must match one render
of both. Each chunk's render knows only its own density, so its shadows
ignore the other cloud; the scene is built so that there are none to miss:
the lights travel in the x-y plane (direction z = 0) and the two clouds
occupy disjoint z ranges, so no shadow ray crosses from one into the other.
Cloud B is two lobes, one in front of cloud A and one behind it (seen from
the camera on +z), so along the rays through both the samples interleave
B, A, B: a flat "A over B" (or "B over A") is wrong there and only a deep
merge gets it right.
"""
from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from cumulo import _core, _imageio, color, io
from cumulo import comp as cp
from cumulo import render as rn

from conftest import REPO_ROOT, error_line, listing

VS = 0.1
N = (44, 20, 52)
W, H = 96, 64
DEEP6 = ["R", "G", "B", "A", "Z", "ZBack"]


def _coords():
    idx = [np.arange(n) * VS for n in N]
    return np.meshgrid(*idx, indexing="ij")


CENTRE = np.array([n * VS / 2 for n in N])


def blob(offset, radius=0.5, density=3.0) -> np.ndarray:
    X, Y, Z = _coords()
    c = CENTRE + np.asarray(offset)
    d2 = ((X - c[0]) ** 2 + (Y - c[1]) ** 2 + (Z - c[2]) ** 2) / radius ** 2
    return (density * np.clip(1 - d2, 0, None) ** 1.5).astype(np.float32)


CAMERA = rn.Camera(position=tuple(CENTRE + [0, 0.3, 7]), aim=tuple(CENTRE), width=W, height=H, fov=30)
# Both lights travel in the x-y plane: no shadow ray changes z.
LIGHTS = [rn.Light("key", direction=(0.35, -1, 0), resolution=(64, 64, 64), intensity=1.6),
          rn.Light("fill", direction=(-1, -0.3, 0), resolution=(64, 64, 64), intensity=0.6)]


def render(density: np.ndarray, folder: Path, name: str, **settings) -> rn.RenderResult:
    s = rn.RenderSettings(**{**rn.THESIS_LOOK, "K": 4, "half": False, **settings})
    r = rn.render(rn.Scene(volume=io.dense_to_grid(density, voxel_size=VS), camera=CAMERA, lights=LIGHTS,
                           settings=s), want_deep=True)
    rn.write_outputs(r, exr=folder / f"{name}.exr", deep=folder / f"{name}.deep.exr")
    return r


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    """Renders: A (one cloud), B (two lobes), AB (both), F (B's front lobe)."""
    d = tmp_path_factory.mktemp("comp")
    A = blob((-0.3, 0, 0))
    front, back = blob((0.3, 0, 1.15), 0.45), blob((0.3, 0, -1.15), 0.45)
    out = {"dir": d}
    for name, dens in (("A", A), ("B", front + back), ("AB", A + front + back), ("F", front)):
        out[name] = render(dens, d, name)
    return out


def arr(img) -> np.ndarray:
    return np.asarray(img.array)


def flat(path) -> np.ndarray:
    return arr(_imageio.read_image(str(path)))


def ch(img, name) -> np.ndarray:
    return arr(img)[..., list(img.channels).index(name)]


# ---- comp: light passes --------------------------------------------------------------


def test_unit_grades_reproduce_the_beauty(scenes):
    r = scenes["AB"]
    src = scenes["dir"] / "AB.exr"
    assert cp.light_passes(src) == ["fill", "key"]       # OIIO lists EXR channels sorted
    for grades in (None, {"key": (1, 1, 1), "fill": (1, 1, 1)}, ["key=1,1,1@1", "fill=@1"]):
        img = cp.regrade(src, grades)
        assert list(img.channels) == ["R", "G", "B", "A", "fill.R", "fill.G", "fill.B",
                                      "key.R", "key.G", "key.B", "Z"]
        np.testing.assert_allclose(arr(img)[..., :4], r.array[..., :4], atol=1e-5)
        np.testing.assert_array_equal(ch(img, "Z"), r.array[..., r.channels.index("Z")])


def test_a_grade_scales_its_pass_linearly(scenes):
    r = scenes["AB"]
    src = scenes["dir"] / "AB.exr"
    key, fill = rn.light_pass(r, "key"), rn.light_pass(r, "fill")
    g = np.array([2.0, 0.5, 0.25]) * 1.5
    img = cp.regrade(src, [cp.Grade("key", (2.0, 0.5, 0.25), 1.5), "fill=0.3,0.4,0.8"])
    want = key * g + fill * np.array([0.3, 0.4, 0.8])
    np.testing.assert_allclose(arr(img)[..., :3], want, atol=1e-5)
    np.testing.assert_array_equal(ch(img, "A"), r.array[..., 3])           # coverage unchanged
    np.testing.assert_allclose(arr(img)[..., [list(img.channels).index(f"key.{c}") for c in "RGB"]],
                               key * g, atol=1e-6)
    # Linear: doubling the intensity adds the graded pass once more.
    img2 = cp.regrade(src, {"key": ((2.0, 0.5, 0.25), 3.0), "fill": (0.3, 0.4, 0.8)})
    np.testing.assert_allclose(arr(img2)[..., :3] - arr(img)[..., :3], key * g, atol=1e-5)
    off = cp.regrade(src, ["key=@0"])
    np.testing.assert_allclose(arr(off)[..., :3], fill, atol=1e-6)


def test_comp_over_a_plate(scenes, tmp_path):
    r = scenes["AB"]
    # A constant 8-bit plate of another size: resized (a constant stays
    # constant) and linearized from sRGB.
    v = np.array([40, 120, 200]) / 255.0
    plate_img = np.ones((20, 30, 3), np.float32) * _srgb_decode(v).astype(np.float32)
    color.write_png(str(tmp_path / "plate.png"), _core.Image(np.ascontiguousarray(plate_img), ["R", "G", "B"]),
                    (0.0, 0.0, 0.0))
    plate = _srgb_decode(np.round(_srgb_encode(_srgb_decode(v)) * 255) / 255)
    img = cp.regrade(scenes["dir"] / "AB.exr", None, plate=tmp_path / "plate.png", exr=tmp_path / "c.exr",
                  png=tmp_path / "c.png")
    a = r.array[..., 3:4]
    np.testing.assert_allclose(arr(img)[..., :3], r.array[..., :3] + (1 - a) * plate, atol=2e-5)
    np.testing.assert_allclose(ch(img, "A"), 1.0, atol=1e-6)
    empty, solid = r.array[..., 3] == 0, r.array[..., 3] > 0.999
    assert empty.sum() > 1000 and solid.sum() > 50
    np.testing.assert_allclose(arr(img)[empty][:, :3], np.broadcast_to(plate, (empty.sum(), 3)), atol=2e-5)
    np.testing.assert_allclose(arr(img)[solid][:, :3], r.array[solid][:, :3], atol=1e-3)
    back = flat(tmp_path / "c.exr")
    np.testing.assert_array_equal(back[..., :4], arr(img)[..., :4])
    png = _imageio.read_image(str(tmp_path / "c.png"))
    assert (png.width, png.height) == (W, H)
    shutil.copy(tmp_path / "c.png", _gallery() / "comp_over_plate.png")


def test_rgb_packed_input(scenes, tmp_path):
    """Thesis Fig. 3.5: three lights as pure R, G, B; grades by channel."""
    r = scenes["AB"]
    packed = rn.rgb_pack(r, ("key", "fill", "key"))
    o = _core.ExrOptions()
    o.half = False
    _core.write_exr(str(tmp_path / "packed.exr"), packed, o)
    assert cp.light_passes(tmp_path / "packed.exr") == []
    img = cp.regrade(tmp_path / "packed.exr", ["R=1,0.9,0.6", "G=0.3,0.4,0.8@2", "B=@0"])
    p = arr(packed)
    want = p[..., 0:1] * [1, 0.9, 0.6] + p[..., 1:2] * np.array([0.3, 0.4, 0.8]) * 2
    assert list(img.channels) == ["R", "G", "B", "A"]
    np.testing.assert_allclose(arr(img)[..., :3], want, atol=1e-5)
    with pytest.raises(_core.InputError, match="RGB-packed"):
        cp.regrade(tmp_path / "packed.exr", ["key=1,1,1"])


@pytest.mark.parametrize("text, want", [
    ("key=1,0.9,0.6@1.2", ("key", (1.0, 0.9, 0.6), 1.2)),
    ("fill=0.3,0.4,0.8", ("fill", (0.3, 0.4, 0.8), 1.0)),
    ("rim=@0.5", ("rim", (1.0, 1.0, 1.0), 0.5)),
    ("a.b=1e-1,2,3@.5", ("a.b", (0.1, 2.0, 3.0), 0.5)),
])
def test_parse_grade(text, want):
    g = cp.parse_grade(text)
    assert (g.name, g.color, g.intensity) == want


@pytest.mark.parametrize("text", ["key", "key=", "key=1,1", "key=1,1,1,1", "=1,1,1", "key=1,1,1@", "key=a,b,c"])
def test_parse_grade_refuses(text):
    with pytest.raises(_core.InputError, match="NAME=R,G,B"):
        cp.parse_grade(text)


# ---- deep flatten --------------------------------------------------------------------


def test_flatten_equals_the_flat_render(scenes, tmp_path):
    r = scenes["AB"]
    img = cp.deep_flatten(scenes["dir"] / "AB.deep.exr", tmp_path / "f.exr")
    assert list(img.channels) == ["R", "G", "B", "A", "Z"]
    np.testing.assert_allclose(arr(img)[..., :4], r.array[..., :4], atol=1e-4)
    np.testing.assert_array_equal(flat(tmp_path / "f.exr"), arr(img))
    empty = np.asarray(cp.read_deep(scenes["dir"] / "AB.deep.exr").counts) == 0
    assert empty.sum() > 1000
    # Empty pixels: Z = 0 and A = 0, as in the flat render (OIIO writes 1e30).
    z = r.array[..., r.channels.index("Z")]
    assert np.all(ch(img, "Z")[empty] == 0) and np.all(z[empty] == 0)
    np.testing.assert_array_equal(ch(img, "Z") == 0, ch(img, "A") == 0)
    np.testing.assert_array_equal(ch(img, "Z") == 0, z == 0)


@pytest.mark.skipif(shutil.which("oiiotool") is None, reason="oiiotool not installed")
def test_flatten_matches_oiiotool(scenes, tmp_path):
    deep = scenes["dir"] / "AB.deep.exr"
    subprocess.run(["oiiotool", str(deep), "--flatten", "-o", str(tmp_path / "o.exr")], check=True)
    theirs = _imageio.read_image(str(tmp_path / "o.exr"))
    ours = cp.deep_flatten(deep)
    for c in ("R", "G", "B", "A"):
        np.testing.assert_allclose(ch(ours, c), ch(theirs, c), rtol=1e-6, atol=1e-7, err_msg=c)
    # Z: the same where A > 0; 0 where A = 0, where oiiotool writes 1e30 (no
    # samples) or the depth of samples of alpha 0.
    covered = ch(ours, "A") > 0
    np.testing.assert_allclose(ch(ours, "Z")[covered], ch(theirs, "Z")[covered], rtol=1e-6, atol=1e-7)
    assert np.all(ch(ours, "Z")[~covered] == 0)
    assert np.any(ch(theirs, "Z")[~covered] == np.float32(1e30))


# ---- deep merge: chunks ----------------------------------------------------------------


def test_chunks_merge_to_the_render_of_both(scenes, tmp_path):
    d = scenes["dir"]
    merged = tmp_path / "merged.deep.exr"
    cp.deep_merge([d / "A.deep.exr", d / "B.deep.exr"], merged)
    img = cp.deep_flatten(merged, png=_gallery() / "deep_merge.png")
    ref = scenes["AB"].array[..., :4]
    got = arr(img)[..., :4]
    mean_beauty = ref[..., :3].mean()
    mae = np.abs(got - ref).mean()
    assert mae <= 0.01 * mean_beauty, (mae, mean_beauty)
    # The clouds interleave in depth: neither flat order gets it right.
    fa, fb = scenes["A"].array[..., :4], scenes["B"].array[..., :4]
    for over in (fa + (1 - fa[..., 3:4]) * fb, fb + (1 - fb[..., 3:4]) * fa):
        assert np.abs(over - ref).mean() > 2.5 * mae
    # Merge order does not matter.
    cp.deep_merge([d / "B.deep.exr", d / "A.deep.exr"], tmp_path / "ba.deep.exr")
    np.testing.assert_allclose(arr(cp.deep_flatten(tmp_path / "ba.deep.exr"))[..., :4], got, atol=1e-5)


def test_merged_file_is_tidy(scenes, tmp_path):
    d = scenes["dir"]
    merged = tmp_path / "m.deep.exr"
    cp.deep_merge([d / "A.deep.exr", d / "B.deep.exr", d / "F.deep.exr"], merged)
    data = merged.read_bytes()
    # Attribute: name, type name, size (int32 1), value (TIDY = 3).
    assert b"deepImageState\x00deepImageState\x00\x01\x00\x00\x00\x03" in data
    assert _imageio.deep_untidy_pixels(str(merged)) == 0
    m = cp.read_deep(merged)
    assert list(m.channels) == DEEP6 and _imageio.is_tidy(m)
    counts = np.asarray(m.counts)
    s = np.asarray(m.samples)
    first = np.asarray(m.offsets).ravel()[counts.ravel() > 1]
    assert np.all(s[first, 5] <= s[first + 1, 4])            # spot check of the raw arrays
    assert np.all(s[:, 4] <= s[:, 5])


def test_occlusion_cull_drops_samples_behind_an_opaque_one(scenes, tmp_path):
    d = scenes["dir"]
    wall = _opaque_plane(tmp_path / "wall.deep.exr", z=1.0)        # in front of everything
    cp.deep_merge([d / "AB.deep.exr", wall], tmp_path / "c.deep.exr", occlusion_cull=True)
    m = cp.read_deep(tmp_path / "c.deep.exr")
    assert np.all(np.asarray(m.counts) == 1)
    cp.deep_merge([d / "AB.deep.exr", wall], tmp_path / "n.deep.exr")
    assert cp.read_deep(tmp_path / "n.deep.exr").sample_count > m.sample_count


# ---- deep holdout ----------------------------------------------------------------------


def _flat(path):
    img = _imageio.read_image(str(path))
    return np.array(img.array), list(img.channels)


def test_holdout_removes_the_chunk_behind(scenes, tmp_path):
    d = scenes["dir"]
    f = cp.read_deep(d / "F.deep.exr")
    a = cp.read_deep(d / "A.deep.exr")
    zf, za = np.asarray(f.samples), np.asarray(a.samples)
    # An opaque plane between B's front lobe and cloud A.
    z = 0.5 * (zf[:, 5].max() + za[:, 4].min())
    plane = _opaque_plane(tmp_path / "plane.deep.exr", z=z)
    cp.deep_flatten_held_out(d / "AB.deep.exr", plane, tmp_path / "h.exr")
    got, ch = _flat(tmp_path / "h.exr")
    assert ch[:4] == ["R", "G", "B", "A"] and "ZBack" not in ch and ch[-1] == "Z"
    ref = scenes["F"].array[..., :4]                                # the front lobe alone
    assert np.abs(got[..., :4] - ref).mean() <= 0.01 * ref[..., :3].mean()
    # A plane in front of everything, over the left half only: that half goes.
    half = _opaque_plane(tmp_path / "half.deep.exr", z=1.0, columns=slice(0, W // 2))
    cp.deep_flatten_held_out(d / "AB.deep.exr", half, tmp_path / "l.exr")
    left, _ = _flat(tmp_path / "l.exr")
    full = arr(cp.deep_flatten(d / "AB.deep.exr"))
    assert np.all(left[:, : W // 2, :4] == 0)
    np.testing.assert_allclose(left[:, W // 2:, :4], full[:, W // 2:, :4], atol=1e-5)
    assert full[:, : W // 2, 3].sum() > 50


def test_a_cloud_holds_out_the_cloud_behind(scenes, tmp_path):
    """Volumetric holdout: flatten(merge(F, A)) = flatten(F) + (A held out by
    F) when F lies in front of A (the compositing 'over' identity)."""
    d = scenes["dir"]
    front, back = d / "F.deep.exr", d / "A.deep.exr"
    zf, za = np.asarray(cp.read_deep(front).samples), np.asarray(cp.read_deep(back).samples)
    assert zf[:, 5].max() < za[:, 4].min()  # F entirely in front of A
    cp.deep_flatten_held_out(back, front, tmp_path / "held.exr")
    held, _ = _flat(tmp_path / "held.exr")
    cp.deep_merge([front, back], tmp_path / "m.deep.exr")
    merged = arr(cp.deep_flatten(tmp_path / "m.deep.exr"))[..., :4]
    parts = arr(cp.deep_flatten(front))[..., :4] + held[..., :4]
    np.testing.assert_allclose(parts, merged, rtol=1e-4, atol=2e-5)
    # ...and the held-out cloud is dimmer than the cloud alone where F covers it
    alone = arr(cp.deep_flatten(back))[..., 3]
    fa = arr(cp.deep_flatten(front))[..., 3]
    both = (fa > 0.2) & (alone > 0.2)
    assert both.sum() > 10
    assert np.all(held[..., 3][both] < alone[both])


# ---- depth ---------------------------------------------------------------------------


def test_depth_from_flat_and_deep(scenes, tmp_path):
    r = scenes["AB"]
    A, Z = r.array[..., 3], r.array[..., r.channels.index("Z")]
    covered = A > 0
    img = cp.depth(scenes["dir"] / "AB.exr", tmp_path / "z.exr")
    assert list(img.channels) == ["Z", "A"]
    np.testing.assert_array_equal(ch(img, "Z"), np.where(covered, Z, 0))
    n = cp.depth(scenes["dir"] / "AB.exr", tmp_path / "n.exr", normalized=True)
    assert list(n.channels) == ["Y", "A"]
    y = ch(n, "Y")
    zmin, zmax = Z[covered].min(), Z[covered].max()
    np.testing.assert_allclose(y[covered], (zmax - Z[covered]) / (zmax - zmin), atol=1e-6)
    assert y[covered].max() == 1.0 and y[covered].min() == 0.0 and np.all(y[~covered] == 0)
    assert b"cumulo/depth_range" in (tmp_path / "n.exr").read_bytes()
    # Deep: OIIO's flattened Z where the flattened A > 0 (the renderer also
    # writes a few samples of alpha 0; they cover nothing).
    dz = cp.depth(scenes["dir"] / "AB.deep.exr", tmp_path / "dz.exr")
    flat_a = ch(cp.deep_flatten(scenes["dir"] / "AB.deep.exr"), "A")
    zd = ch(dz, "Z")
    np.testing.assert_array_equal(ch(dz, "A"), flat_a)
    assert np.all(zd[flat_a == 0] == 0)
    assert np.all((zd[flat_a > 0] > 5.0) & (zd[flat_a > 0] < 8.0))
    assert (flat_a > 0).sum() == covered.sum()


# ---- images in memory: a render merged, held out, flattened without a file -----------


def _same_deep(a, b):
    assert list(a.channels) == list(b.channels) and (a.width, a.height) == (b.width, b.height)
    np.testing.assert_array_equal(np.asarray(a.counts), np.asarray(b.counts))
    np.testing.assert_array_equal(np.asarray(a.samples), np.asarray(b.samples))


def _empty_deep(like):
    return _imageio.make_deep_image(list(like.channels), np.zeros((like.height, like.width), np.uint32),
                                    np.zeros((0, len(like.channels)), np.float32))


def test_flatten_of_an_in_memory_render_is_the_flat_render(scenes):
    r = scenes["AB"]
    assert isinstance(r.deep, _core.DeepImage) and cp.is_tidy(r.deep)     # the renderer's output is canonical
    img = cp.deep_flatten(r.deep)
    assert list(img.channels) == ["R", "G", "B", "A", "Z"]
    np.testing.assert_allclose(arr(img)[..., :4], r.array[..., :4], atol=1e-5)
    # ...and is what flattening its file gives (a float EXR: the same samples).
    np.testing.assert_array_equal(arr(img), arr(cp.deep_flatten(scenes["dir"] / "AB.deep.exr")))


def test_merge_in_memory_without_touching_disk(scenes, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    merged = cp.deep_merge([scenes["A"].deep, scenes["B"].deep])
    assert listing(tmp_path) == []
    assert cp.is_tidy(merged)
    d = scenes["dir"]
    _same_deep(merged, cp.deep_merge([d / "A.deep.exr", d / "B.deep.exr"]))
    ref = scenes["AB"].array[..., :4]
    assert np.abs(arr(cp.deep_flatten(merged))[..., :4] - ref).mean() <= 0.01 * ref[..., :3].mean()
    # Images and files mixed; written when asked.
    out = tmp_path / "m.deep.exr"
    mixed = cp.deep_merge([scenes["A"].deep, d / "B.deep.exr"], out)
    _same_deep(mixed, merged)
    _same_deep(cp.read_deep(out), merged)
    assert b"deep_merge input 1 " + str(d / "B.deep.exr").encode() in out.read_bytes()


def test_merge_with_an_empty_deep_image_is_identity(scenes):
    a = scenes["A"].deep
    assert a.sample_count > 1000
    _same_deep(cp.deep_merge([a, _empty_deep(a)]), a)
    _same_deep(cp.deep_merge([_empty_deep(a), a]), a)


def test_held_out_in_memory(scenes):
    d = scenes["dir"]
    held = cp.deep_flatten_held_out(scenes["A"].deep, scenes["F"].deep)
    np.testing.assert_array_equal(arr(held), arr(cp.deep_flatten_held_out(d / "A.deep.exr", d / "F.deep.exr")))
    np.testing.assert_array_equal(arr(held), arr(cp.deep_flatten_held_out(scenes["A"].deep, d / "F.deep.exr")))
    # flatten(merge(F, A)) = flatten(F) + A held out by F, all in memory.
    F, A = scenes["F"].deep, scenes["A"].deep
    parts = arr(cp.deep_flatten(F))[..., :4] + arr(held)[..., :4]
    np.testing.assert_allclose(parts, arr(cp.deep_flatten(cp.deep_merge([F, A])))[..., :4], rtol=1e-4, atol=2e-5)


def test_tidy_in_memory():
    """Unsorted, overlapping samples with the channels out of order and no
    ZBack's case: every operation tidies its in-memory inputs as it does files'."""
    counts = np.array([[2, 0]], np.uint32)
    # A, Z, zback, B, G, R: [2, 4] before [1, 3] (unsorted, overlapping)
    samples = np.array([[0.5, 2, 4, 0.1, 0.2, 0.3], [0.4, 1, 3, 0.2, 0.2, 0.2]], np.float32)
    messy = _imageio.make_deep_image(["A", "Z", "zback", "B", "G", "R"], counts, samples)
    assert not cp.is_tidy(messy)
    t = cp.tidy(messy)
    assert list(t.channels) == DEEP6 and cp.is_tidy(t)
    assert np.asarray(t.counts)[0, 0] == 3                          # [1, 2] [2, 3] [3, 4]
    np.testing.assert_array_equal(np.asarray(t.samples)[:, 4], [1, 2, 3])
    np.testing.assert_array_equal(arr(cp.deep_flatten(messy)), arr(cp.deep_flatten(t)))
    _same_deep(cp.deep_merge([messy, _empty_deep(t)]), t)


def test_regrade_and_depth_in_memory(scenes, tmp_path):
    r, src = scenes["AB"], scenes["dir"] / "AB.exr"
    grades = ["key=2,0.5,0.25@1.5", "fill=0.3,0.4,0.8"]
    mem, fil = cp.regrade(r.image, grades), cp.regrade(src, grades)
    assert sorted(mem.channels) == sorted(fil.channels)
    for c in fil.channels:                              # the file lists its passes sorted; the render does not
        np.testing.assert_array_equal(ch(mem, c), ch(fil, c), err_msg=c)
    np.testing.assert_array_equal(arr(cp.regrade(cp.read_flat(src), grades)), arr(fil))
    with pytest.raises(_core.InputError, match="AB.deep.exr: is a deep image"):
        cp.read_flat(scenes["dir"] / "AB.deep.exr")
    plate = _core.Image(np.full((5, 7, 3), 0.2, np.float32), ["R", "G", "B"])
    over = cp.regrade(r.image, grades, plate=plate)
    a = r.array[..., 3:4]
    np.testing.assert_allclose(arr(over)[..., :3], arr(mem)[..., :3] + (1 - a) * 0.2, atol=1e-6)
    np.testing.assert_array_equal(arr(cp.regrade(src, grades, plate=plate))[..., :4], arr(over)[..., :4])
    # depth of the flat render, of its deep samples (flattened), as of their files
    np.testing.assert_array_equal(arr(cp.depth(r.image)), arr(cp.depth(src)))
    np.testing.assert_array_equal(arr(cp.depth(r.deep, normalized=True)),
                                  arr(cp.depth(scenes["dir"] / "AB.deep.exr", normalized=True)))
    assert cp.light_passes(r.image) == ["key", "fill"]


def test_in_memory_errors(scenes, bad_inputs):
    A = scenes["A"].deep
    with pytest.raises(_core.InputError, match="^no light pass named 'rim'"):
        cp.regrade(scenes["A"].image, ["rim=1,1,1"])
    plate = _core.Image(np.zeros((2, 2, 3), np.float32), ["R", "G", "B"])
    src = scenes["dir"] / "A.exr"
    with pytest.raises(_core.InputError, match="^" + re.escape(f"{src}: no light pass named 'rim'")):
        cp.regrade(src, ["rim=1,1,1"], plate=plate)                 # a file with an image: still named
    small = bad_inputs / "small.deep.exr"
    want = f"input 1 and {small} have different resolutions: 96x64 and 10x10"
    with pytest.raises(_core.InputError, match="^" + re.escape(want)):
        cp.deep_merge([A, small])
    with pytest.raises(_core.InputError, match="^input 1 and input 2 have different channels"):
        cp.deep_merge([A, cp.read_deep(bad_inputs / "perlight.deep.exr")])
    with pytest.raises(_core.InputError, match="^the source and the holdout have different resolutions"):
        cp.deep_flatten_held_out(A, cp.read_deep(small))
    with pytest.raises(TypeError, match="deep_flatten: expected a path or a cumulo DeepImage, got Image"):
        cp.deep_flatten(scenes["A"].image)


# ---- real files ----------------------------------------------------------------------


def test_trunks_flatten(cli, shared_data, tmp_path):
    """RGBA + Z with no ZBack; 1024 x 435 stored inside a 1024 x 576 display window."""
    out = tmp_path / "trunks.exr"
    proc = cli("deep", "flatten", shared_data / "exr" / "deep_lowres_Trunks.exr", out, "--png", tmp_path / "t.png")
    assert proc.returncode == 0, proc.stderr
    img = _imageio.read_image(str(out))
    assert (img.width, img.height) == (1024, 576)
    assert list(img.channels) == ["R", "G", "B", "A", "Z"]
    a = ch(img, "A")
    assert np.all(a[:141] == 0) and a[141:].sum() > 1000
    shutil.copy(tmp_path / "t.png", _gallery() / "trunks_flatten.png")


def test_tinydeep_flatten(cli, shared_data, tmp_path):
    """A, Z only (a matte): black R, G, B; one opaque sample at (2, 2), Z 10."""
    out = tmp_path / "tiny.exr"
    proc = cli("deep", "flatten", shared_data / "exr" / "oiio_tinydeep.exr", "-o", out)
    assert proc.returncode == 0, proc.stderr
    img = _imageio.read_image(str(out))
    assert list(img.channels) == ["R", "G", "B", "A", "Z"]
    a, z = ch(img, "A"), ch(img, "Z")
    assert a[2, 2] == 1 and z[2, 2] == 10 and a.sum() == 1
    assert np.all(arr(img)[..., :3] == 0)


def test_trunks_merges_with_itself(shared_data, tmp_path):
    t = shared_data / "exr" / "deep_lowres_Trunks.exr"
    cp.deep_merge([t, t], tmp_path / "tt.exr")
    m = cp.read_deep(tmp_path / "tt.exr")
    assert (m.width, m.height) == (1024, 576) and list(m.channels) == DEEP6
    assert _imageio.deep_untidy_pixels(str(tmp_path / "tt.exr")) == 0


# ---- bad inputs: one line naming the file, exit 2, nothing written -------------------


@pytest.fixture(scope="module")
def bad_inputs(scenes, tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    render(blob((-0.3, 0, 0)), d, "perlight", deep_per_light=True)
    _opaque_plane(d / "small.deep.exr", z=1.0, width=10, height=10)
    data = (scenes["dir"] / "A.deep.exr").read_bytes()
    (d / "cut.deep.exr").write_bytes(data[: len(data) // 2])
    return d


def _bad_cases(s, b):
    A, AB = s / "A.deep.exr", s / "AB.deep.exr"
    return {
        "channels": (["deep", "merge", A, b / "perlight.deep.exr", "-o", "OUT"], "have different channels"),
        "resolution": (["deep", "merge", A, b / "small.deep.exr", "-o", "OUT"], "have different resolutions"),
        "holdout-resolution": (["deep", "holdout", A, b / "small.deep.exr", "-o", "OUT"], "different resolutions"),
        "flat-flatten": (["deep", "flatten", s / "A.exr", "OUT"], "A.exr: not a deep image"),
        "flat-merge": (["deep", "merge", A, s / "A.exr", "-o", "OUT"], "A.exr: not a deep image"),
        "flat-holdout": (["deep", "holdout", A, s / "A.exr", "-o", "OUT"], "A.exr: not a deep image"),
        "truncated": (["deep", "flatten", b / "cut.deep.exr", "OUT"], "cut.deep.exr: unreadable or truncated"),
        "truncated-merge": (["deep", "merge", AB, b / "cut.deep.exr", "-o", "OUT"], "cut.deep.exr: "),
        "missing-pass": (["comp", s / "A.exr", "-o", "OUT", "--pass", "rim=1,1,1"],
                         "A.exr: no light pass named 'rim' (passes: fill, key)"),
        "bad-pass": (["comp", s / "A.exr", "-o", "OUT", "--pass", "key=1,1"], "NAME=R,G,B"),
        "deep-to-comp": (["comp", A, "-o", "OUT"], "A.deep.exr: is a deep image"),
        "missing-comp": (["comp", s / "nope.exr", "-o", "OUT"], "nope.exr: no such file"),
        "missing-deep": (["deep", "merge", A, s / "nope.exr", "-o", "OUT"], "nope.exr: no such file"),
        "missing-plate": (["comp", s / "A.exr", "-o", "OUT", "--plate", s / "nope.png"], "nope.png: no such file"),
        "depth-no-z": (["deep", "depth", s / "packed_noz.exr", "-o", "OUT"], "no Z channel"),
        "one-input": (["deep", "merge", A, "-o", "OUT"], "at least two inputs"),
    }


BAD = ["channels", "resolution", "holdout-resolution", "flat-flatten", "flat-merge", "flat-holdout",
       "truncated", "truncated-merge", "missing-pass", "bad-pass", "deep-to-comp", "missing-comp",
       "missing-deep", "missing-plate", "depth-no-z", "one-input"]


@pytest.mark.parametrize("case", BAD)
def test_bad_inputs(case, cli, scenes, bad_inputs, tmp_path):
    s = scenes["dir"]
    if case == "depth-no-z" and not (s / "packed_noz.exr").exists():
        _core.write_exr(str(s / "packed_noz.exr"), rn.rgb_pack(scenes["A"], ("key", "fill", "key")),
                        _core.ExrOptions())
    args, want = _bad_cases(s, bad_inputs)[case]
    out = tmp_path / "out" / "o.exr"
    out.parent.mkdir()
    args = [out if a == "OUT" else a for a in args]
    line = error_line(cli(*args, "--png", out.with_suffix(".png")) if args[0] == "comp" else cli(*args))
    assert want in line, line
    assert listing(out.parent) == []


def test_truncated_trunks(cli, shared_data, tmp_path):
    src = (shared_data / "exr" / "deep_lowres_Trunks.exr").read_bytes()
    cut = tmp_path / "trunks_cut.exr"
    cut.write_bytes(src[: len(src) // 2])
    (tmp_path / "o").mkdir()
    line = error_line(cli("deep", "flatten", cut, tmp_path / "o" / "f.exr"))
    assert f"{cut}: unreadable or truncated deep image" in line
    assert listing(tmp_path / "o") == []


def test_help_documents_the_syntax(cli):
    assert "NAME=R,G,B[@INTENSITY]" in cli("comp", "--help").stdout
    h = cli("deep", "--help").stdout
    for op in ("flatten", "merge", "holdout", "depth", "--occlusion-cull", "--normalized"):
        assert op in h
    # holdout writes a flat image, and any sample holds out (not only opaque ones)
    h = " ".join(cli("deep", "holdout", "--help").stdout.split())
    assert "flat EXR output" in h and "deep EXR output" not in h and "opaque samples" not in h
    assert "Every HOLDOUT sample holds out, volumetrically, not only opaque ones" in h


def test_cli_comp_and_deep_write_outputs(cli, scenes, tmp_path):
    s = scenes["dir"]
    p = cli("comp", s / "AB.exr", "-o", tmp_path / "c.exr", "--png", tmp_path / "c.png",
            "--pass", "key=1,0.9,0.6@1.2", "--pass", "fill=0.3,0.4,0.8")
    assert p.returncode == 0, p.stderr
    assert sorted(listing(tmp_path)) == ["c.exr", "c.png"]
    key, fill = rn.light_pass(scenes["AB"], "key"), rn.light_pass(scenes["AB"], "fill")
    want = key * np.array([1, 0.9, 0.6]) * 1.2 + fill * np.array([0.3, 0.4, 0.8])
    np.testing.assert_allclose(flat(tmp_path / "c.exr")[..., :3], want, atol=1e-5)
    shutil.copy(tmp_path / "c.png", _gallery() / "comp_regraded.png")
    p = cli("deep", "merge", s / "A.deep.exr", s / "B.deep.exr", "-o", tmp_path / "m.exr")
    assert p.returncode == 0, p.stderr
    p = cli("deep", "depth", tmp_path / "m.exr", "-o", tmp_path / "d.exr", "--normalized")
    assert p.returncode == 0, p.stderr
    y = ch(_imageio.read_image(str(tmp_path / "d.exr")), "Y")
    assert y.max() == 1.0 and y.min() == 0.0


# ---- helpers ---------------------------------------------------------------------------


def _srgb_decode(v):
    v = np.asarray(v, dtype=np.float64)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def _srgb_encode(v):
    v = np.asarray(v, dtype=np.float64)
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * v ** (1 / 2.4) - 0.055)


def _opaque_plane(path: Path, z: float, columns=slice(None), width=W, height=H) -> Path:
    """A deep EXR with one opaque black point sample at depth z per pixel
    (only in ``columns``)."""
    counts = np.zeros((height, width), np.uint32)
    counts[:, columns] = 1
    n = int(counts.sum())
    samples = np.zeros((n, 6), np.float32)
    samples[:, 3] = 1
    samples[:, 4:6] = z
    _core.write_deep_exr(str(path), _imageio.make_deep_image(DEEP6, counts, samples), _core.DeepExrOptions())
    return path


def _gallery() -> Path:
    g = REPO_ROOT / "out" / "gallery"
    g.mkdir(parents=True, exist_ok=True)
    return g
