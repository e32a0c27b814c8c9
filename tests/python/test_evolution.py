"""Clouds that evolve over a shot (issue 17, item 3): `cumulo model
--frames` models the first frame and carries it by its characteristic map
(evolve.h; exactness and volume: tests/cpp/test_evolve.cpp). Here: the
files, a smooth change with no pop at the second frame, the flow as every
frame's velocity, and a shot rendering the volume sequence with the DSM
cache reused where nothing changed. Cost per frame: bench/evolve_bench.py."""
from __future__ import annotations

import numpy as np
import pytest

from cumulo import io
from cumulo import render as rn
from cumulo import shot as sh
from cumulo.io import grid_to_dense

from conftest import error_line, listing


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    d = tmp_path_factory.mktemp("evolve")
    from conftest import run_cli
    p = run_cli("model", "builtin:cloud", "-o", str(d / "c.####.vdb"), "--frames", "1-5", "--voxel-size", "0.2")
    assert p.returncode == 0, p.stderr
    assert "wrote 5 frames" in p.stdout
    return d


def test_every_frame_has_density_surface_and_its_velocity(frames):
    assert listing(frames) == [f"c.{f:04d}.vdb" for f in range(1, 6)]
    for f in range(1, 6):
        g = io.read_vdb(str(frames / f"c.{f:04d}.vdb"))
        assert set(g) == {"density", "surface", "vel"}
        assert g["density"].metadata()["cumulo_frame"] == f
        assert g["density"].metadata()["cumulo_time"] == pytest.approx((f - 1) / 24)
        assert g["surface"].grid_class == "level set"


def test_the_change_is_smooth_and_the_first_frame_is_the_model(frames, tmp_path, cli):
    grids = [io.read_vdb(str(frames / f"c.{f:04d}.vdb"))["density"] for f in range(1, 6)]
    lo, hi = grids[0].active_bbox
    box = ([v - 3 for v in lo], [v + 3 for v in hi])
    arr = [grid_to_dense(g, box).array for g in grids]
    change = [np.abs(b - a).mean() / arr[0].mean() for a, b in zip(arr, arr[1:])]
    # subtle, steady: each frame changes a little, the same little (no pop
    # between the modelled first frame and the first evolved one)
    assert all(1e-4 < c < 0.02 for c in change), change
    assert max(change) / min(change) < 1.3, change
    # mass kept: the flow is divergence-free
    assert arr[-1].sum() / arr[0].sum() == pytest.approx(1.0, abs=0.01)
    # frame 1 is exactly what cumulo model writes without --frames
    one = tmp_path / "one.vdb"
    assert cli("model", "builtin:cloud", "-o", str(one), "--voxel-size", "0.2").returncode == 0
    assert np.array_equal(grid_to_dense(io.read_vdb(str(one))["density"], box).array, arr[0])


def test_a_shot_renders_the_sequence_and_reuses_the_dsm_where_nothing_changed(frames, tmp_path):
    key = rn.Light("key", direction=(-0.5, -1.0, -0.3), resolution=(48, 48, 48))
    scene = rn.Scene(volume=str(frames / "c.####.vdb"), lights=[key],
                     camera=rn.Camera(position=(0, 3, 22), aim=(0, 2, 0), fov=40, width=48, height=27),
                     settings=rn.RenderSettings(K=8.0, multiple_scattering="none"))
    shot = sh.Shot(scene, frames="1-3", exr=tmp_path / "r.####.exr")
    rep = sh.render_shot(shot)
    assert rep.rendered == [1, 2, 3]
    logs = {f: rep.results[f].log for f in rep.rendered}
    # every frame's cloud differs, so every frame builds its map ...
    assert all(any("built" in line for line in logs[f] if line.startswith("light 'key'")) for f in (1, 2, 3))
    # ... and a frame whose cloud did not change reads it back
    again = sh.render_shot(shot, force=True)
    assert all(any("read from cache" in line for line in again.results[f].log if line.startswith("light 'key'"))
               for f in (1, 2, 3))
    # a missing frame of the sequence is refused before anything renders
    with pytest.raises(Exception) as e:
        sh.render_shot(sh.Shot(scene, frames="5-6", exr=tmp_path / "m.####.exr"))
    assert "c.0006.vdb: no such file" in str(e.value)
    assert not list(tmp_path.glob("m.*"))


@pytest.mark.parametrize("args, field", [
    (["-o", "c.vdb", "--frames", "1-4"], "frame token"),
    (["-o", "c.####.vdb", "--frames", "1-x"], "bad frame range"),
    (["-o", "c.####.vdb", "--frames", "1-4", "--fps", "0"], "--fps"),
    (["-o", "f.####.vdb", "--frames", "1-4", "--count", "2"], "--frames"),
])
def test_bad_frame_input(cli, tmp_path, args, field):
    args = [str(tmp_path / a) if a.endswith(".vdb") else a for a in args]
    src = "builtin:field" if "--count" in args else "builtin:cloud"
    line = error_line(cli("model", src, *args, "--voxel-size", "0.3"))
    assert field in line, line
    assert listing(tmp_path) == []
