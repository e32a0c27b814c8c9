"""The advection's flow as a velocity grid (issue 17, item 4): Houdini's
``vel`` (or Blender's ``velocity``) beside ``density`` and ``surface`` in
every modelled VDB with advection, for motion blur in Karma, Arnold, Cycles.
Its values and its divergence: tests/cpp/test_advect.cpp."""
from __future__ import annotations

from cumulo import io

from conftest import error_line


def test_a_modelled_cloud_carries_vel_and_info_shows_it(cli, tmp_path):
    out = tmp_path / "c.vdb"
    p = cli("model", "builtin:cloud", "-o", str(out), "--voxel-size", "0.2")
    assert p.returncode == 0, p.stderr
    assert "vel (the advection's flow)" in p.stdout
    grids = io.read_vdb(str(out))
    assert set(grids) == {"density", "surface", "vel"}
    assert grids["vel"].value_type.startswith("vec3")
    assert grids["vel"].active_voxel_count >= grids["density"].active_voxel_count
    info = cli("info", str(out))
    assert "grid 'vel'" in info.stdout and "vec3s" in info.stdout


def test_blender_s_name_none_and_no_advection(cli, tmp_path):
    p = cli("model", "builtin:cloud", "-o", str(tmp_path / "b.vdb"), "--voxel-size", "0.2",
            "--velocity-name", "velocity")
    assert p.returncode == 0, p.stderr
    assert set(io.read_vdb(str(tmp_path / "b.vdb"))) == {"density", "surface", "velocity"}
    p = cli("model", "builtin:cloud", "-o", str(tmp_path / "n.vdb"), "--voxel-size", "0.2", "--velocity-name", "")
    assert p.returncode == 0, p.stderr
    assert set(io.read_vdb(str(tmp_path / "n.vdb"))) == {"density", "surface"}
    p = cli("model", "builtin:cloud", "-o", str(tmp_path / "s.vdb"), "--voxel-size", "0.2", "--preset", "none")
    assert p.returncode == 0, p.stderr
    assert set(io.read_vdb(str(tmp_path / "s.vdb"))) == {"density", "surface"}   # no advection, no flow


def test_a_velocity_name_taken_by_another_grid_is_refused(cli, tmp_path):
    out = tmp_path / "x.vdb"
    line = error_line(cli("model", "builtin:cloud", "-o", str(out), "--voxel-size", "0.2",
                          "--velocity-name", "density"))
    assert "velocity_name 'density' is the name of another grid" in line
    assert not out.exists()
