"""Interior lights that place themselves (cumulo.autolights, ``cumulo
lights auto``).

* Its pieces: weighted k-means finds separated clusters, the same from the
  same seed; the non-negative least squares solves a known system and
  keeps its solution >= 0.
* The lights are where they should be: inside the cloud, in the key light's
  shadow; their intensities are >= 0; the same lights twice.
* They do their job: the single-scattered render with them is closer to
  cumulo's full multiple scattering than without (the error at least
  halved); against Mitsuba's, bench/auto_lights.py.
* The command writes a points file the renderer reads back; bad input is
  one line, exit 2, nothing written.
"""
from __future__ import annotations

import numpy as np
import pytest

from cumulo import _core, autolights, io
from cumulo import render as rn

from conftest import error_line, soft_ball

N, VS = 40, 0.1
KEY = (-0.4, -1.0, -0.3)
CAMERA = dict(position=(0.0, 0.3, 10.0), aim=(0.0, 0.0, 0.0), fov=30.0, width=48, height=36)


@pytest.fixture(scope="module")
def ball(tmp_path_factory):
    """A dense soft ball of radius ~1.5 (K = 8: optically thick), as a VDB."""
    path = tmp_path_factory.mktemp("ball") / "ball.vdb"
    io.write_vdb(str(path), {"density": soft_ball(N, VS, 1.5, 0.3)})
    return str(path)


def test_kmeans_finds_separated_clusters_and_is_seeded():
    rng = np.random.default_rng(0)
    centres = np.array([[0, 0, 0], [5, 0, 0], [0, 5, 5]], dtype=np.float64)
    pts = np.concatenate([c + 0.3 * rng.standard_normal((200, 3)) for c in centres])
    C, label = autolights.kmeans(pts, np.ones(len(pts)), 3, seed=4)
    found = sorted(map(tuple, np.round(C).astype(int)))
    assert found == sorted(map(tuple, centres.astype(int)))
    C2, _ = autolights.kmeans(pts, np.ones(len(pts)), 3, seed=4)
    np.testing.assert_array_equal(C, C2)


def test_nnls_solves_and_stays_non_negative():
    rng = np.random.default_rng(1)
    A = rng.random((50, 4))
    x = np.array([1.0, 0.0, 2.5, 0.3])
    np.testing.assert_allclose(autolights.nnls(A, A @ x), x, atol=1e-9)
    y = autolights.nnls(A, A @ np.array([1.0, -2.0, 0.5, 0.0]))
    assert (y >= 0).all()


def render(ball, lights, mode="none"):
    scene = rn.Scene(volume=ball, camera=rn.Camera(**CAMERA), lights=lights,
                     settings=rn.RenderSettings(K=8.0, multiple_scattering=mode, phase="isotropic",
                                                ms_photons=200000, ms_voxel=2))
    return rn.render(scene).array.astype(np.float64)


def test_the_lights_are_in_the_shadow_inside_and_bring_single_scattering_close_to_full(ball, tmp_path):
    auto = autolights.auto_lights(ball, KEY, K=8.0, count=4, photons=200000)
    again = autolights.auto_lights(ball, KEY, K=8.0, count=4, photons=200000)
    np.testing.assert_array_equal(auto.positions, again.positions)
    np.testing.assert_array_equal(auto.intensities, again.intensities)
    assert (auto.intensities >= 0).all() and auto.intensities.sum() > 0
    assert auto.dsm_k == pytest.approx(2.0)                      # K/4
    # Inside the ball, on its shadowed side (the key comes from +y).
    r = np.linalg.norm(auto.positions, axis=1)
    assert (r < 1.3).all()
    vol = _core.make_volume(io.read_vdb(ball)["density"])
    key_dsm = _core.build_dsm(vol, rn.to_core(rn.Light("k", direction=KEY, shadow="box", box_voxel_size=0.3),
                                              K=8.0), _core.DsmOptions())
    tau = np.asarray(key_dsm.sample(np.ascontiguousarray(auto.positions, dtype=np.float32)))
    assert (np.exp(-8.0 * tau) < 0.5).all()
    # They do the job: the single scattering's error against full halves.
    key = rn.Light("key", direction=KEY, resolution=(64, 64, 64))
    full = render(ball, [key], "full")
    none = render(ball, [key])
    path = autolights.write_lights(auto, str(tmp_path / "auto.csv"))
    lights = rn.lights_from_points(path, prefix="auto", type="point", shadow="box", dsm_k=auto.dsm_k,
                                   box_voxel_size=auto.box_voxel_size)
    with_auto = render(ball, [key] + lights)
    lit = full[..., 3] > 0.05
    err = lambda img: np.abs(img[..., 0][lit] - full[..., 0][lit]).sum() / full[..., 0][lit].sum()  # noqa: E731
    assert err(with_auto) < 0.5 * err(none), (err(with_auto), err(none))


def test_the_command_writes_a_points_file_the_renderer_reads(cli, ball, tmp_path):
    out = tmp_path / "auto.ply"
    p = cli("lights", "auto", ball, "--direction=-0.4,-1,-0.3", "--count", "3", "-o", str(out))
    assert p.returncode == 0, p.stderr
    assert "wrote" in p.stdout and 'dsm_k="2"' in p.stdout
    lights = rn.lights_from_points(str(out), prefix="auto", type="point")
    assert len(lights) == 3 and all(L.intensity >= 0 for L in lights)
    xml = tmp_path / "scene.xml"
    xml.write_text(f"""<render>
  <volume file="{ball}"/>
  <settings K="8" multiple_scattering="none" phase="isotropic"/>
  <light name="sun" direction="-0.4 -1 -0.3"/>
</render>""")
    p = cli("lights", "auto", str(xml), "--key", "sun", "--count", "2", "-o", str(tmp_path / "a.csv"))
    assert p.returncode == 0, p.stderr
    assert len(rn.lights_from_points(str(tmp_path / "a.csv"))) == 2


@pytest.mark.parametrize("args,expect", [
    (["--count", "3"], "needs --direction"),
    (["--direction=0,0,0"], "not all 0"),
    (["--direction=0,-1,0", "--count", "0"], "count 0 is out of range"),
])
def test_bad_input_is_one_line_and_writes_nothing(cli, ball, tmp_path, args, expect):
    out = tmp_path / "x.csv"
    p = cli("lights", "auto", ball, *args, "-o", str(out))
    assert expect in error_line(p)
    assert not out.exists()


def test_a_missing_key_and_a_bad_output_name_are_refused(cli, ball, tmp_path):
    xml = tmp_path / "scene.xml"
    xml.write_text(f'<render><volume file="{ball}"/><light name="sun"/></render>')
    assert "no light named 'key'" in error_line(cli("lights", "auto", str(xml), "-o", str(tmp_path / "a.csv")))
    assert "write a .csv or a .ply" in error_line(
        cli("lights", "auto", ball, "--direction=0,-1,0", "-o", str(tmp_path / "a.txt")))
