"""Ground bounce (``ground=True``): a diffuse plane under the cloud whose
light, with the cloud's shadow on it, is traced with the photons of full
multiple scattering.

* A thin cloud over a ground of albedo a, lit by a sun at cos θ from the
  zenith, gets 2 a cos θ (1 − H/√(H² + R²)) of its single scattering from
  the ground (isotropic phase; H its height above a disc of radius R).
* A black ground changes no pixel; a brighter one lights the base more.
* Bad settings fail before any work, naming the field.

Against Mitsuba 3 with a diffuse disk under the cloud:
bench/ground_validation.py.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cumulo import _core, io
from cumulo import render as rn

from conftest import soft_ball

N, VS = 24, 0.1
CAMERA = dict(position=(0.0, 0.0, 9.0), aim=(0.0, 0.0, 0.0), fov=20.0, width=40, height=30)
SUN = (-0.3, -0.8, -0.2)


@pytest.fixture(scope="module")
def blob():
    """A soft ball of radius ~0.9 (peak density 1), centred at the origin."""
    return soft_ball(N, VS, 0.9, 0.3)


def render(blob, **settings):
    s = dict(phase="isotropic", multiple_scattering="full", ms_photons=400000, ms_voxel=2)
    s.update(settings)
    scene = rn.Scene(volume=blob, camera=rn.Camera(**CAMERA), lights=[rn.Light("sun", direction=SUN, angle=0.0,
                                                                               resolution=(48, 48, 48))],
                     settings=rn.RenderSettings(**s))
    return rn.render(scene).array.astype(np.float64)


def test_a_thin_cloud_gets_the_analytic_light_of_a_lambertian_ground(blob):
    K, H, R, a = 0.02, 3.0, 6.0, 0.6
    single = render(blob, K=K, multiple_scattering="none")
    off = render(blob, K=K)
    on = render(blob, K=K, ground=True, ground_height=-H, ground_radius=R, ground_albedo=(a, a, a))
    cos_sun = -SUN[1] / math.sqrt(sum(c * c for c in SUN))
    want = 2 * a * cos_sun * (1 - H / math.sqrt(H * H + R * R))
    covered = single[..., 3] > 1e-4
    got = (on[..., 0][covered] - off[..., 0][covered]).sum() / single[..., 0][covered].sum()
    assert got == pytest.approx(want, rel=0.05)
    np.testing.assert_allclose(on[..., 3], off[..., 3])          # light, not density


def test_a_black_ground_changes_nothing_and_a_brighter_one_lights_the_base(blob):
    off = render(blob, K=4.0)
    black = render(blob, K=4.0, ground=True, ground_height=-1.5, ground_albedo=(0, 0, 0))
    np.testing.assert_array_equal(black, off)
    grass = render(blob, K=4.0, ground=True, ground_height=-1.5, ground_albedo=(0.2, 0.2, 0.2))
    snow = render(blob, K=4.0, ground=True, ground_height=-1.5, ground_albedo=(0.8, 0.8, 0.8))
    base = slice(20, 30)   # the image's lower rows: the ball's underside
    assert off[base, :, 0].sum() < grass[base, :, 0].sum() < snow[base, :, 0].sum()
    assert snow[base, :, 0].sum() > 1.3 * off[base, :, 0].sum()
    # Coloured ground, coloured bounce.
    green = render(blob, K=4.0, ground=True, ground_height=-1.5, ground_albedo=(0.1, 0.6, 0.1))
    d = green[base].sum(axis=(0, 1)) - off[base].sum(axis=(0, 1))
    assert d[1] > 3 * d[0] and d[1] > 3 * d[2]


@pytest.mark.parametrize("settings,expect", [
    (dict(ground_height=0.5), "ground_height (0.5) must be at or below the cloud's base"),
    (dict(ground_height=-2.0, ground_albedo=(1.2, 0.2, 0.2)), "ground_albedo must be in [0, 1]"),
    (dict(ground_height=-2.0, ground_radius=-1.0), "ground_radius must be >= 0"),
    (dict(ground_height=-2.0, multiple_scattering="none"), "multiple_scattering=\"full\", which no light uses"),
])
def test_bad_ground_settings_name_the_field(blob, settings, expect):
    with pytest.raises(_core.InputError) as e:
        render(blob, K=4.0, ground=True, **settings)
    assert expect in str(e.value)


def test_xml_gives_the_ground(tmp_path):
    xml = tmp_path / "g.xml"
    xml.write_text("""<render>
  <volume file="cloud.vdb"/>
  <settings ground="true" ground_height="-3" ground_albedo="0.3 0.35 0.2" ground_radius="40"/>
  <light name="sun"/>
</render>""")
    s = rn.load_scene(xml).settings
    assert (s.ground, s.ground_height, s.ground_albedo, s.ground_radius) == (True, -3.0, (0.3, 0.35, 0.2), 40.0)


def test_cli_ground_above_the_base_is_one_line_exit_2_and_nothing_written(cli, blob, tmp_path):
    from conftest import error_line
    io.write_vdb(str(tmp_path / "ball.vdb"), {"density": blob})
    xml = tmp_path / "g.xml"
    xml.write_text("""<render>
  <volume file="ball.vdb"/>
  <settings K="4" ground="true" ground_height="0.5"/>
  <camera width="16" height="12"/>
  <light name="sun"/>
  <output exr="out.exr" png="out.png"/>
</render>""")
    assert "ground_height (0.5) must be at or below the cloud's base" in error_line(cli("render", str(xml)))
    assert not (tmp_path / "out.exr").exists() and not (tmp_path / "out.png").exists()
