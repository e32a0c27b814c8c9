"""Deep output of the renderer: tidy volumetric samples whose flattening is
the flat render (checked with our own compositing and with Debian's
oiiotool/idiff)."""
from __future__ import annotations

import dataclasses
import shutil
import subprocess

import numpy as np
import pytest

from cumulo import io
from cumulo import render as rn


def blob_grid(n=40, vs=0.1):
    i = np.indices((n, n, n)).astype(np.float32) - (n - 1) / 2
    r = np.sqrt((i ** 2).sum(axis=0)) * vs
    a = np.clip(1.3 - r / 1.2, 0.0, 1.0).astype(np.float32) ** 1.5
    a[r > 1.5] = 0.0
    return io.dense_to_grid(a, voxel_size=vs, origin=(-n // 2, -n // 2, -n // 2))


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("deep")
    scene = rn.Scene(volume=blob_grid(),
                     camera=rn.Camera(position=(0.4, 0.5, 6.0), aim=(0, 0, 0), fov=40, width=80, height=60),
                     lights=[rn.Light("key", direction=(-0.5, -0.7, -0.4), resolution=(96, 96, 96)),
                             rn.Light("fill", direction=(0.6, -0.2, -0.5), color=(0.5, 0.6, 1.0), intensity=0.4,
                                      resolution=(96, 96, 96))],
                     settings=rn.RenderSettings(K=6.0, half=False, deep_per_light=True, **rn.THESIS_LOOK))
    r = rn.render(scene, want_deep=True)
    flat, deep = tmp / "flat.exr", tmp / "deep.exr"
    rn.write_outputs(r, exr=str(flat), deep=str(deep))
    return r, flat, deep, tmp


def composite(r):
    """Front-to-back 'over' of every pixel's samples, in numpy."""
    d = r.deep
    ch = list(d.channels)
    S = np.asarray(d.samples)
    cnt, off = np.asarray(d.counts).ravel(), np.asarray(d.offsets).ravel()
    out = np.zeros((cnt.size, len(ch)), np.float64)
    for p in np.nonzero(cnt)[0]:
        T = 1.0
        for s in S[off[p]:off[p] + cnt[p]]:
            out[p] += T * s
            T *= 1.0 - s[ch.index("A")]
        out[p, ch.index("A")] = 1.0 - T
    return out.reshape(d.height, d.width, len(ch)), ch


def test_samples_are_tidy(rendered):
    r = rendered[0]
    d = r.deep
    ch = list(d.channels)
    assert ch[:6] == ["R", "G", "B", "A", "Z", "ZBack"]
    S = np.asarray(d.samples)
    cnt, off = np.asarray(d.counts).ravel(), np.asarray(d.offsets).ravel()
    assert S.shape == (d.sample_count, len(ch)) and cnt.sum() == d.sample_count
    z, zb, a = S[:, 4], S[:, 5], S[:, 3]
    assert np.all(zb > z), "volume samples have Z < ZBack"
    assert np.all(a > 0) and np.all(a <= 0.9 + 1e-6), "sample alpha in (0, 0.9]"
    for p in np.nonzero(cnt)[0]:
        zs, zbs = z[off[p]:off[p] + cnt[p]], zb[off[p]:off[p] + cnt[p]]
        assert np.all(np.diff(zs) > 0), "sorted front to back"
        assert np.all(zs[1:] >= zbs[:-1]), "non-overlapping (exactly: no rounding overlap)"
    covered = (cnt > 0).sum()
    assert covered > 500
    assert d.sample_count / covered <= 16.0


def test_flattening_gives_the_flat_image(rendered):
    r = rendered[0]
    comp, ch = composite(r)
    flat = r.array
    for c in "RGBA":
        np.testing.assert_allclose(comp[..., ch.index(c)], flat[..., r.channels.index(c)], atol=2e-5)
    # per-light channels of the deep samples sum to its beauty and
    # flatten to the flat passes
    for L in ("key", "fill"):
        for c in "RGB":
            np.testing.assert_allclose(comp[..., ch.index(f"{L}.{c}")], flat[..., r.channels.index(f"{L}.{c}")],
                                       atol=2e-5)
    S = np.asarray(r.deep.samples)
    np.testing.assert_allclose(S[:, ch.index("R")], S[:, ch.index("key.R")] + S[:, ch.index("fill.R")], atol=1e-6)


def test_octaves_of_the_light_only_flatten_to_the_flat_image():
    """Octaves of the light only (octave_camera=False) are seen through the
    camera's own transmittance, so their deep samples are single
    scattering's with a brighter light: flattened, the flat image."""
    scene = rn.Scene(volume=blob_grid(),
                     camera=rn.Camera(position=(0.4, 0.5, 6.0), aim=(0, 0, 0), fov=40, width=48, height=36),
                     lights=[rn.Light("key", direction=(-0.5, -0.7, -0.4), resolution=(64, 64, 64))],
                     settings=rn.RenderSettings(K=6.0, half=False, deep_per_light=True, **{
                         **rn.THESIS_LOOK, "multiple_scattering": "octaves", "octave_camera": False}))
    r = rn.render(scene, want_deep=True)
    single = rn.render(dataclasses.replace(scene, settings=dataclasses.replace(
        scene.settings, multiple_scattering="none")))
    comp, ch = composite(r)
    for c in ("R", "G", "B", "A", "key.R"):
        np.testing.assert_allclose(comp[..., ch.index(c)], r.array[..., r.channels.index(c)], atol=2e-5)
    assert r.array[..., 0].mean() > 1.2 * single.array[..., 0].mean()  # the octaves did brighten it


def test_header_is_tidy_zips(rendered):
    deep = rendered[2]
    data = deep.read_bytes()[:20000]
    i = data.find(b"deepImageState\x00deepImageState\x00")
    assert i > 0
    size = int.from_bytes(data[i + 30:i + 34], "little")
    assert size == 1 and data[i + 34] == 3  # DIS_TIDY
    i = data.find(b"compression\x00compression\x00")
    assert data[i + 28] == 2  # ZIPS_COMPRESSION (NO=0, RLE=1, ZIPS=2), after name, type and size


@pytest.mark.skipif(shutil.which("oiiotool") is None or shutil.which("idiff") is None,
                    reason="Debian's openimageio-tools are needed")
def test_oiiotool_flatten_equals_flat(rendered):
    _, flat, deep, tmp = rendered
    a, b = tmp / "flattened.exr", tmp / "flat_rgba.exr"
    subprocess.run(["oiiotool", str(deep), "--flatten", "--ch", "R,G,B,A", "-o", str(a)], check=True)
    subprocess.run(["oiiotool", str(flat), "--ch", "R,G,B,A", "-o", str(b)], check=True)
    p = subprocess.run(["idiff", "-fail", "1e-4", "-abs", str(a), str(b)], capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    stats = subprocess.run(["iinfo", "--stats", str(deep)], capture_output=True, text=True)
    assert stats.returncode == 0
    assert "error" not in (stats.stdout + stats.stderr).lower()
    assert "Samples/pixel histogram" in stats.stdout


def test_half_deep_colour(rendered, tmp_path):
    r = rendered[0]
    r.scene.settings.deep_half = True
    try:
        rn.write_outputs(r, deep=str(tmp_path / "h.exr"))
    finally:
        r.scene.settings.deep_half = False
    if shutil.which("iinfo"):
        out = subprocess.run(["iinfo", "-v", str(tmp_path / "h.exr")], capture_output=True, text=True).stdout
        assert "R (half)" in out and "Z (float)" in out and "ZBack (float)" in out


def test_no_deep_without_asking(rendered, tmp_path):
    r = rendered[0]
    plain = rn.RenderResult(image=r.image, stats=r.stats, log=[], scene=r.scene, deep=None)
    with pytest.raises(Exception, match="no deep samples"):
        rn.write_outputs(plain, deep=str(tmp_path / "x.exr"))
    assert not list(tmp_path.iterdir())
