"""Colour management (cumulo.color, docs/color.md): the shipped OpenColorIO
config, working spaces, the EXR's chromaticities, plates and gobos read into
the working space, PNG previews through a display/view, $OCIO.

The central property: a render is linear in its light colours, so an ACEScg
render whose light colours are the Rec.709 ones converted to ACEScg,
converted back to Rec.709, is the Rec.709 render (grey medium)."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from cumulo import _core, _imageio, color, comp, io
from cumulo import render as rn
from cumulo.cli import main as cli_main

# ACES AP1 → XYZ (Academy S-2014-004), middle row: ACEScg's luminance weights.
AP1_LUMA = (0.2722287168, 0.6740817658, 0.0536895174)
REC709_XY = (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290)
AP1_XY = (0.713, 0.293, 0.165, 0.830, 0.128, 0.044, 0.32168, 0.33767)


def srgb_encode(v):
    v = np.clip(v, 0.0, 1.0)
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * np.power(v, 1 / 2.4) - 0.055)


def srgb_decode(e):
    return np.where(e <= 0.04045, e / 12.92, np.power((e + 0.055) / 1.055, 2.4))


def blob(n=24, vs=0.1):
    i = np.indices((n, n, n)).astype(np.float32) - (n - 1) / 2
    r = np.sqrt((i ** 2).sum(axis=0)) * vs
    a = np.clip(1.1 - r / 1.0, 0.0, 1.0).astype(np.float32)
    return io.dense_to_grid(a, voxel_size=vs, origin=(-n // 2, -n // 2, -n // 2))


def scene(working_space="lin_rec709", key=(1.0, 0.8, 0.6), fill=(0.2, 0.4, 1.0), **settings):
    return rn.Scene(volume=blob(), camera=rn.Camera(position=(0.3, 0.4, 5.0), fov=35, width=48, height=36),
                    lights=[rn.Light("key", direction=(-0.5, -0.7, -0.4), color=tuple(key), resolution=(48, 48, 48)),
                            rn.Light("fill", direction=(0.6, -0.2, -0.5), color=tuple(fill), intensity=0.5,
                                     resolution=(48, 48, 48))],
                    settings=rn.RenderSettings(**{**rn.THESIS_LOOK, "K": 5.0, "half": False,
                                                  "working_space": working_space, **settings}))


def image(arr, names=("R", "G", "B")):
    return _core.Image(np.ascontiguousarray(arr, dtype=np.float32), list(names))


def floats(text):
    return [float(x) for x in text.replace(",", " ").split()]


# ---- the config -------------------------------------------------------------------


def test_shipped_config_names_and_defaults(monkeypatch):
    monkeypatch.delenv("OCIO", raising=False)
    assert color.config_path() == color.SHIPPED_CONFIG and os.path.isfile(color.SHIPPED_CONFIG)
    cfg = color.config()
    for alias, canonical in (("lin_rec709", "Linear Rec.709 (sRGB)"), ("LIN_REC709", "Linear Rec.709 (sRGB)"),
                             ("acescg", "ACEScg"), ("lin_ap1", "ACEScg"), ("scene_linear", "Linear Rec.709 (sRGB)"),
                             ("sRGB", "sRGB - Texture"), ("aces_interchange", "ACES2065-1")):
        assert cfg.space(alias) == canonical, alias
    assert cfg.default_display() == "sRGB" and cfg.default_view("sRGB") == "Standard"
    assert "ACES 1.0 - SDR Video" in cfg.views("sRGB")
    assert color.check("ACEScg") == ("ACEScg", "sRGB", "Standard")


def test_shipped_default_answered_without_the_config_is_the_configs(monkeypatch):
    monkeypatch.delenv("OCIO", raising=False)
    cfg = color.config()
    for name in color._DEFAULT_NAMES:
        assert color._shipped_default(name) is not None
        ws = cfg.working_space(name)
        assert (ws, cfg.default_display(), cfg.default_view(cfg.default_display())) == color._DEFAULT_ANSWER[:3]
        np.testing.assert_allclose(cfg.chromaticities(ws), color._DEFAULT_ANSWER[3], atol=1e-7)
    assert color._shipped_default("ACEScg") is None and color._shipped_default("lin_rec709", view="Raw") is None
    monkeypatch.setenv("OCIO", color.SHIPPED_CONFIG)
    assert color._shipped_default("lin_rec709") is None


def test_working_space_must_be_scene_linear_colour():
    for bad, why in (("Raw", "data space"), ("ACEScct", "not a scene-linear"), ("sRGB - Texture", "not a scene-linear"),
                     ("no_such_space", "unknown colour space 'no_such_space'")):
        with pytest.raises(_core.InputError, match=why):
            color.check(bad, where="shot.xml")
    with pytest.raises(_core.InputError, match="shot.xml: display/view: display 'sRGB' has no view 'Filmic'"):
        color.check("lin_rec709", "sRGB", "Filmic", where="shot.xml")


def test_chromaticities_and_luma_of_standard_spaces():
    np.testing.assert_allclose(color.chromaticities("lin_rec709"), REC709_XY, atol=1e-6)
    np.testing.assert_allclose(color.chromaticities("ACEScg"), AP1_XY, atol=1e-6)
    np.testing.assert_allclose(color.config().luma("lin_rec709"), (0.2126, 0.7152, 0.0722), atol=2e-4)
    np.testing.assert_allclose(color.config().luma("ACEScg"), AP1_LUMA, atol=2e-4)


def test_conversion_matches_the_published_matrix():
    # Rec.709 → AP1 with a Bradford adaptation D65 → ACES white, as the
    # Academy/OCIO configs publish it.
    M = np.array([[0.6130974, 0.3395231, 0.0473795], [0.0701937, 0.9163539, 0.0134524],
                  [0.0206156, 0.1095698, 0.8698151]])
    c = np.array([0.18, 0.5, 1.0])
    got = color.config().convert_color(tuple(c), "lin_rec709", "ACEScg")
    np.testing.assert_allclose(got, M @ c, atol=2e-5)
    back = color.config().convert_color(got, "ACEScg", "lin_rec709")
    np.testing.assert_allclose(back, c, atol=1e-6)


# ---- renders ------------------------------------------------------------------------


def test_acescg_render_converts_to_the_rec709_render(tmp_path):
    cfg = color.config()
    r709 = rn.render(scene())
    key, fill = (1.0, 0.8, 0.6), (0.2, 0.4, 1.0)
    key_ap1 = cfg.convert_color(key, "lin_rec709", "ACEScg")
    fill_ap1 = cfg.convert_color(fill, "lin_rec709", "ACEScg")
    rap1 = rn.render(scene("ACEScg", key_ap1, fill_ap1))
    assert rap1.channels == r709.channels
    # The ACEScg numbers differ (else the test shows nothing) ...
    assert np.abs(rap1.array[..., :3] - r709.array[..., :3]).max() > 0.01
    back = color.convert(rap1.image, "ACEScg", "lin_rec709")
    a, b = np.asarray(back.array), r709.array
    assert float(b[..., 0].max()) > 0.2
    # ... and converted back they are the Rec.709 render, beauty and passes;
    # alpha and Z untouched.
    np.testing.assert_allclose(a, b, atol=1e-4, rtol=0)
    for ch in ("A", "Z"):
        i = r709.channels.index(ch)
        np.testing.assert_array_equal(np.asarray(back.array)[..., i], b[..., i])

    exr, deep, png = tmp_path / "aces.exr", tmp_path / "aces.deep.exr", tmp_path / "aces.png"
    rd = rn.render(scene("ACEScg", key_ap1, fill_ap1), want_deep=True)
    rn.write_outputs(rd, exr=str(exr), deep=str(deep), png=str(png))
    for f in (exr, deep):
        np.testing.assert_allclose(floats(_imageio.read_attribute(str(f), "chromaticities")), AP1_XY, atol=1e-6)
        assert _imageio.read_attribute(str(f), "cumulo/working_space") == "ACEScg"
    # The PNG preview is the same picture as the Rec.709 render's.
    png709 = tmp_path / "709.png"
    rn.write_outputs(rn.render(scene()), png=str(png709))
    d = np.abs(np.asarray(_imageio.read_image(str(png)).array) - np.asarray(_imageio.read_image(str(png709)).array))
    assert d.max() <= 1.5 / 255


def test_rec709_exr_declares_rec709(tmp_path):
    exr = tmp_path / "a.exr"
    rn.write_outputs(rn.render(scene()), exr=str(exr))
    np.testing.assert_allclose(floats(_imageio.read_attribute(str(exr), "chromaticities")), REC709_XY, atol=1e-6)
    if shutil.which("iinfo"):
        out = subprocess.run(["iinfo", "-v", str(exr)], capture_output=True, text=True).stdout
        assert "chromaticities" in out and "ACEScg" not in out


# ---- previews ------------------------------------------------------------------------


def test_standard_view_is_the_srgb_curve_and_aces_tone_maps(tmp_path):
    v = np.linspace(0.0, 4.0, 64, dtype=np.float32)
    arr = np.stack([v, v[::-1] / 4, np.full_like(v, 0.18)], axis=-1)[None]
    std, aces = tmp_path / "std.png", tmp_path / "aces.png"
    color.write_png(std, image(arr))
    grey = np.repeat(v[None, :, None], 3, axis=-1)
    color.write_png(aces, image(grey), view="ACES 1.0 - SDR Video")
    got = np.asarray(_imageio.read_image(str(std)).array)
    np.testing.assert_allclose(got, np.round(srgb_encode(arr) * 255) / 255, atol=1.01 / 255)
    a = np.asarray(_imageio.read_image(str(aces)).array)[0, :, 0]
    # The ACES rendering of grey rolls off: no clipping at 1, still rising at 4.
    assert np.all(np.diff(a) >= 0) and a[-1] > a[len(a) // 4] and a[-1] < 1.0
    assert got[0, -1, 0] == 1.0


def test_unknown_view_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "p.png"
    with pytest.raises(_core.InputError, match="p.png: .*no view 'Nope'.*Standard"):
        color.write_png(out, image(np.zeros((2, 2, 3))), view="Nope")
    assert not out.exists()


# ---- plates and gobos -------------------------------------------------------------------


def test_8bit_plate_round_trips(tmp_path):
    rng = np.random.default_rng(3)
    lin = rng.uniform(0.0, 1.0, (6, 5, 3)).astype(np.float32)
    png = tmp_path / "plate.png"
    color.write_png(png, image(lin))
    # Into Rec.709: the linear values again, within one 8-bit step.
    back = np.asarray(color.read_image(png).array)
    np.testing.assert_allclose(srgb_encode(back), srgb_encode(lin), atol=0.51 / 255 + 1e-4)
    # Into ACEScg: the same colours, as ACEScg numbers.
    ap1 = np.asarray(color.read_image(png, "ACEScg").array)
    np.testing.assert_allclose(np.asarray(color.convert(image(ap1), "ACEScg", "lin_rec709").array), back,
                               atol=1e-5)
    # A float plate is in the working space unless it says otherwise.
    exr = tmp_path / "plate.exr"
    o = _core.ExrOptions()
    o.half = False
    _core.write_exr(str(exr), image(ap1), o)
    np.testing.assert_allclose(np.asarray(color.read_image(exr, "ACEScg").array), ap1, atol=1e-7)
    np.testing.assert_allclose(np.asarray(color.read_image(exr, "lin_rec709", "ACEScg").array), back, atol=1e-5)
    with pytest.raises(_core.InputError, match="plate.exr: colorspace: unknown colour space 'bogus'"):
        color.read_image(exr, "lin_rec709", "bogus")


def test_comp_plate_in_the_renders_working_space(tmp_path):
    # A render in ACEScg over an sRGB plate: the plate arrives as ACEScg
    # numbers, found from the render's EXR (cumulo/working_space).
    cfg = color.config()
    r = rn.render(scene("ACEScg", cfg.convert_color((1, 0.8, 0.6), "lin_rec709", "ACEScg"),
                        cfg.convert_color((0.2, 0.4, 1.0), "lin_rec709", "ACEScg")))
    exr = tmp_path / "r.exr"
    rn.write_outputs(r, exr=str(exr))
    plate_lin = np.full((36, 48, 3), 0.3, np.float32) * np.array([1.0, 0.5, 0.25], np.float32)
    plate = tmp_path / "sky.png"
    color.write_png(plate, image(plate_lin))
    out = comp.regrade(str(exr), plate=str(plate), exr=str(tmp_path / "c.exr"))
    arr = np.asarray(out.array)
    empty = r.array[..., r.channels.index("A")] == 0
    want = np.asarray(color.read_image(plate, "ACEScg").array)
    np.testing.assert_allclose(arr[empty][:, :3], want[empty], atol=1e-6)
    assert _imageio.read_attribute(str(tmp_path / "c.exr"), "cumulo/working_space") == "ACEScg"


def test_gobo_luminance_is_the_working_spaces():
    lin = np.array([[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.5, 0.5, 0.5]]], np.float32)
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        f = os.path.join(d, "g.exr")
        o = _core.ExrOptions()
        o.half = False
        _core.write_exr(f, image(lin), o)
        g709 = np.asarray(color.read_gobo(f, False, "lin_rec709").data)
        gap1 = np.asarray(color.read_gobo(f, False, "ACEScg").data)
    np.testing.assert_allclose(g709, (0.2126, 0.7152, 0.0722, 0.5), atol=2e-4)
    np.testing.assert_allclose(gap1, AP1_LUMA + (0.5,), atol=2e-4)


# ---- settings, CLI, $OCIO -------------------------------------------------------------------


def test_xml_settings_and_cli(tmp_path, capsys):
    grid = tmp_path / "blob.vdb"
    io.write_vdb(str(grid), [blob()])
    xml = tmp_path / "s.xml"
    xml.write_text(f"""<render>
  <volume file="{grid}"/>
  <settings K="5" half="false" working_space="ACEScg"/>
  <camera position="0.3 0.4 5" aim="0 0 0" fov="35" width="32" height="24"/>
  <light name="key" direction="-0.5 -0.7 -0.4" resolution="32 32 32"/>
  <output exr="o.exr" png="o.png" view="ACES 1.0 - SDR Video"/>
</render>""")
    s = rn.load_scene(str(xml))
    assert (s.settings.working_space, s.settings.view) == ("ACEScg", "ACES 1.0 - SDR Video")
    assert cli_main(["render", str(xml)]) == 0
    assert _imageio.read_attribute(str(tmp_path / "o.exr"), "cumulo/working_space") == "ACEScg"
    assert (tmp_path / "o.png").exists()
    capsys.readouterr()
    assert cli_main(["render", str(xml), "--set", "settings.working_space=Raw"]) == 2
    err = capsys.readouterr().err
    assert "working_space" in err and "data space" in err and len(err.strip().splitlines()) == 1
    assert cli_main(["color"]) == 0
    out = capsys.readouterr().out
    assert "ACEScg" in out and "sRGB: Standard, ACES 1.0 - SDR Video" in out
    assert cli_main(["color", "--check", "lin_ap1"]) == 0
    assert "ACEScg: chromaticities R 0.7130,0.2930" in capsys.readouterr().out


def test_ocio_environment_is_honoured(tmp_path):
    # A studio config: cumulo's, with ACES as the default view. Run in a
    # fresh process (the config is read once per process).
    with open(color.SHIPPED_CONFIG) as f:
        text = f.read()
    text = text.replace(
        "    - !<View> {name: Standard, view_transform: Un-tone-mapped, display_colorspace: sRGB - Display}\n"
        "    - !<View> {name: ACES 1.0 - SDR Video, view_transform: ACES 1.0 - SDR Video, "
        "display_colorspace: sRGB - Display}\n",
        "    - !<View> {name: ACES 1.0 - SDR Video, view_transform: ACES 1.0 - SDR Video, "
        "display_colorspace: sRGB - Display}\n"
        "    - !<View> {name: Standard, view_transform: Un-tone-mapped, display_colorspace: sRGB - Display}\n")
    studio = tmp_path / "studio.ocio"
    assert "Standard" in text.split("ACES 1.0 - SDR Video", 2)[2].split("Rec.1886", 1)[0]  # the swap happened
    studio.write_text(text)
    code = "from cumulo import color; print(color.config_path()); print(color.check()[2])"
    env = dict(os.environ, OCIO=str(studio))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    assert out.split()[0] == str(studio) and "ACES 1.0 - SDR Video" in out
    env["OCIO"] = str(tmp_path / "missing.ocio")
    p = subprocess.run([sys.executable, "-m", "cumulo", "color"], env=env, capture_output=True, text=True)
    assert p.returncode == 2 and "$OCIO" in p.stderr and "missing.ocio" in p.stderr
