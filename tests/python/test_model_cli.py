"""``cumulo model INPUT -o OUT.vdb``: the built-in cloud, small meshes in
every format, and every bad input (exit 2, one stderr line naming the file
or the field, nothing written). Also: modelling does not depend on the
number of threads."""
from __future__ import annotations

import hashlib
import json
import math
import struct
import textwrap
from pathlib import Path

import numpy as np
import pytest

import cumulo
from cumulo import io, model

from conftest import error_line, listing, run_cli

SMALL = '<model preset="none" voxels_across="48"/>\n'
THESIS_SMALL = '<model preset="thesis" voxels_across="40"/>\n'


# ---- small meshes ------------------------------------------------------------

CUBE_POINTS = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
# outward-facing quads, 0-based
CUBE_QUADS = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]


def _fmt(v):
    return repr(float(v)) if isinstance(v, float) and not math.isfinite(v) else f"{v}"


def write_obj(path, points, faces):
    lines = ["# cumulo test mesh", "o thing"]
    lines += ["v " + " ".join(_fmt(c) for c in p) for p in points]
    lines += ["f " + " ".join(str(i + 1) for i in f) for f in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


def write_ply_ascii(path, points, faces):
    head = ["ply", "format ascii 1.0", "comment cumulo test", f"element vertex {len(points)}",
            "property float x", "property float y", "property float z", f"element face {len(faces)}",
            "property list uchar int vertex_indices", "end_header"]
    body = [" ".join(_fmt(c) for c in p) for p in points]
    body += [f"{len(f)} " + " ".join(map(str, f)) for f in faces]
    path.write_text("\n".join(head + body) + "\n")
    return path


def write_ply_binary(path, points, faces):
    head = ("ply\nformat binary_little_endian 1.0\n"
            f"element vertex {len(points)}\nproperty float x\nproperty float y\nproperty float z\n"
            f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n")
    data = bytearray(head.encode("ascii"))
    for p in points:
        data += struct.pack("<3f", *p)
    for f in faces:
        data += struct.pack(f"<B{len(f)}i", len(f), *f)
    path.write_bytes(bytes(data))
    return path


def write_off(path, points, faces):
    lines = ["OFF", "# cumulo test mesh", f"{len(points)} {len(faces)} 0"]
    lines += [" ".join(_fmt(c) for c in p) for p in points]
    lines += [f"{len(f)} " + " ".join(map(str, f)) for f in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


WRITERS = {".obj": write_obj, ".ply": write_ply_ascii, ".off": write_off}


def icosphere(subdivisions=2, radius=1.0):
    t = (1.0 + 5 ** 0.5) / 2.0
    pts = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
           (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    pts = [tuple(c / math.sqrt(sum(x * x for x in p)) for c in p) for p in pts]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2),
             (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5),
             (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    for _ in range(subdivisions):
        cache = {}

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = [(x + y) / 2 for x, y in zip(pts[a], pts[b])]
                n = math.sqrt(sum(x * x for x in m))
                pts.append(tuple(x / n for x in m))
                cache[key] = len(pts) - 1
            return cache[key]

        new = []
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return [tuple(radius * x for x in p) for p in pts], faces


# ---- helpers -----------------------------------------------------------------

def _settings(folder: Path, text: str, name="model.xml") -> Path:
    p = folder / name
    p.write_text(textwrap.dedent(text).lstrip("\n"))
    return p


def _model_ok(cli, *args):
    proc = cli("model", *args)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stdout.startswith("wrote "), proc.stdout
    return proc


def _check_cloud_file(out: Path):
    """Properties every model output has; returns (density, surface, meta)."""
    assert listing(out.parent).count(out.name) == 1
    assert not [n for n in listing(out.parent) if ".tmp" in n], listing(out.parent)
    grids = io.read_vdb(out)
    # (and the advection's flow, when the model advects: test_velocity.py)
    assert set(grids) - {"vel"} == {"density", "surface"}
    d, s = grids["density"], grids["surface"]
    assert d.value_type == "float" and s.value_type == "float"
    assert d.grid_class == "fog volume"
    assert s.grid_class == "level set"
    assert d.active_voxel_count > 0 and s.active_voxel_count > 0
    a = io.grid_to_dense(d).array
    assert np.all(np.isfinite(a))
    assert a.min() >= 0.0
    assert a.max() >= 1.0 - 1e-6  # something is fully dense ([0, 1]: test_density_in_unit_range)
    assert d.voxel_size == s.voxel_size
    meta = d.metadata()
    for k in ("cumulo_version", "cumulo_source", "cumulo_model", "cumulo_voxel_size",
              "cumulo_scale_factor", "cumulo_preset"):
        assert k in meta, k
        assert s.metadata()[k] == meta[k], k
    assert meta["cumulo_version"] == cumulo.__version__
    doc = json.loads(meta["cumulo_model"])
    assert set(doc) >= {"settings", "scale_factor", "voxel_size", "source"}
    assert doc["voxel_size"] == pytest.approx(meta["cumulo_voxel_size"])
    assert doc["scale_factor"] == pytest.approx(meta["cumulo_scale_factor"])
    assert doc["source"] == meta["cumulo_source"]
    assert doc["settings"]["preset"] == meta["cumulo_preset"]
    # the recorded voxel size is the one the grids have
    assert d.voxel_size[0] == pytest.approx(meta["cumulo_voxel_size"], rel=1e-6)
    return d, s, meta


# ---- successful runs -----------------------------------------------------------

@pytest.fixture(scope="module")
def builtin_small(tmp_path_factory):
    folder = tmp_path_factory.mktemp("builtin")
    xml = _settings(folder, SMALL)
    out = folder / "cloud.vdb"
    proc = run_cli("model", "builtin:cloud", "-o", out, "--settings", xml)
    return proc, out


def test_builtin_cloud_small(builtin_small):
    proc, out = builtin_small
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().startswith(f"wrote {out}: density ")
    assert "cumulo model: model done" in proc.stderr
    d, s, meta = _check_cloud_file(out)
    doc = json.loads(meta["cumulo_model"])
    assert doc["settings"]["voxels_across"] == 48.0
    assert doc["settings"]["layers"] == []
    assert not any(k.startswith("cumulo_layer") for k in meta)
    assert meta["cumulo_source"].startswith("sphere cluster")
    # voxels_across=48 over the proxy's longest side
    lo, hi = model.default_source().bounds()
    longest = max(h - l for l, h in zip(lo, hi))
    assert meta["cumulo_voxel_size"] == pytest.approx(longest / 48.0)
    # the fog is where the level set is inside
    ilo, ihi = d.active_bbox
    slo, shi = s.active_bbox
    assert all(a >= b for a, b in zip(ilo, slo)) and all(a <= b for a, b in zip(ihi, shi))
    assert d.save_float_as_half is False


def test_builtin_cloud_density_inside_surface(builtin_small):
    _, out = builtin_small
    grids = io.read_vdb(out)
    d, s = grids["density"], grids["surface"]
    box = s.active_bbox
    fd = io.grid_to_dense(d, bbox=box).array
    fs = io.grid_to_dense(s, bbox=box).array
    vs = d.voxel_size[0]
    # outside the surface: no density (the fog comes from a rebuilt copy of
    # the level set, so allow a voxel of resampling difference)
    assert np.all(fd[fs > vs] == 0.0)
    assert np.count_nonzero(fd[fs > 0]) <= 0.001 * np.count_nonzero(fs > 0)
    assert np.all(fd[fs < -0.5] > 0.99)       # deep inside (falloff ~0.24): dense
    assert np.count_nonzero(fs < 0) > 1000


def test_builtin_thesis_small_and_half(cli, tmp_path):
    xml = _settings(tmp_path, THESIS_SMALL)
    out = tmp_path / "thesis.vdb"
    proc = _model_ok(cli, "builtin", "-o", out, "--settings", xml, "--half")
    assert "layer 3/3" in proc.stderr and "advection" in proc.stderr
    d, s, meta = _check_cloud_file(out)
    assert meta["cumulo_preset"] == "thesis"
    sf = meta["cumulo_scale_factor"]
    assert 0 < sf < 10
    for i, amp in enumerate([1.8, 0.6, 0.2], start=1):
        assert meta[f"cumulo_layer{i}_amplitude"] == pytest.approx(amp * sf)
    assert meta["cumulo_layer1_translate"] == (0.0, 0.0, 0.0)
    assert d.save_float_as_half is True and s.save_float_as_half is True
    assert d.info()["saved_as_half"] is True


def _unit_range_source(kind, folder):
    if kind == "builtin-none":
        return "builtin:cloud", SMALL
    if kind == "builtin-thesis":
        return "builtin:cloud", THESIS_SMALL
    if kind == "cube-obj":
        return write_obj(folder / "cube.obj", CUBE_POINTS, CUBE_QUADS), SMALL
    if kind == "icosphere-ply":
        pts, faces = icosphere(2)
        return write_ply_binary(folder / "ico.ply", pts, faces), '<model preset="none" voxels_across="40"/>\n'
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["builtin-none", "builtin-thesis", "cube-obj", "icosphere-ply"])
def test_density_in_unit_range(cli, tmp_path, kind):
    src, xml_text = _unit_range_source(kind, tmp_path)
    xml = _settings(tmp_path, xml_text)
    out = tmp_path / "cloud.vdb"
    _model_ok(cli, src, "-o", out, "--settings", xml)
    d = io.read_vdb(out)["density"]
    a = io.grid_to_dense(d).array
    assert a.min() >= 0.0
    assert a.max() <= 1.0, (f"density reaches {a.max():g}; {np.count_nonzero(a > 1.0)} of "
                            f"{d.active_voxel_count} active voxels are above 1")


def test_explicit_preset_wins_over_settings_file(cli, tmp_path):
    # cli/model.py: "an explicit --preset wins over the file's preset attribute"
    xml = _settings(tmp_path, '<model preset="thesis" voxels_across="40"/>\n')
    out = tmp_path / "p.vdb"
    _model_ok(cli, "builtin:cloud", "-o", out, "--settings", xml, "--preset", "none")
    d, s, meta = _check_cloud_file(out)
    doc = json.loads(meta["cumulo_model"])
    assert meta["cumulo_preset"] == "none"
    # what the file records must be what was applied: the 'none' preset has
    # no layers and no advection
    assert doc["settings"]["layers"] == [], "thesis layers applied under --preset none"
    assert not any(k.startswith("cumulo_layer") for k in meta)


def test_voxel_size_option(cli, tmp_path):
    out = tmp_path / "vs.vdb"
    _model_ok(cli, "builtin:cloud", "-o", out, "--preset", "none", "--voxel-size", "0.3")
    d, s, meta = _check_cloud_file(out)
    assert d.voxel_size == pytest.approx([0.3] * 3)
    assert meta["cumulo_voxel_size"] == pytest.approx(0.3)


def _check_cube(out: Path, vs: float):
    d, s, meta = _check_cloud_file(out)
    assert d.voxel_size[0] == pytest.approx(vs)
    assert meta["cumulo_scale_factor"] == pytest.approx(0.1)  # 1 unit / reference 10
    # world bounds of the level set: the unit cube, plus the narrow band
    wlo, whi = s.info()["world_bbox"]
    band = 4 * vs
    assert all(-band <= v <= 0.0 for v in wlo) and all(1.0 <= v <= 1.0 + band for v in whi)
    f = io.grid_to_dense(d, bbox=s.active_bbox)
    pts = f.world_points()
    inside = np.all((pts > 0.15) & (pts < 0.85), axis=-1)     # deeper than the falloff (0.025)
    outside = np.any((pts < -1.5 * vs) | (pts > 1 + 1.5 * vs), axis=-1)
    assert inside.sum() > 1000 and outside.sum() > 1000
    assert np.all(f.array[inside] >= 1.0 - 1e-6)
    assert np.all(f.array[outside] == 0.0)
    return d, s, meta


@pytest.mark.parametrize("ext", [".obj", ".ply", ".off"])
def test_cube_mesh_formats(cli, tmp_path, ext):
    mesh = WRITERS[ext](tmp_path / f"cube{ext}", CUBE_POINTS, CUBE_QUADS)
    xml = _settings(tmp_path, SMALL)
    out = tmp_path / "cube.vdb"
    proc = _model_ok(cli, mesh, "-o", out, "--settings", xml)
    assert "method=meshToLevelSet" in proc.stderr and "closed=True" in proc.stderr
    d, s, meta = _check_cube(out, 1.0 / 48)
    assert meta["cumulo_source"] == f"mesh cube{ext}"
    assert meta["cumulo_source_sha256"] == hashlib.sha256(mesh.read_bytes()).hexdigest()


def test_cube_same_in_every_format(tmp_path):
    s = model.load_settings(_settings(tmp_path, SMALL))
    hashes = set()
    for ext, writer in WRITERS.items():
        c = model.build(writer(tmp_path / f"c{ext}", CUBE_POINTS, CUBE_QUADS), s)
        hashes.add((c.surface.content_hash(), c.density.content_hash()))
    # triangulated the same way by hand: still a unit cube
    tris = [t for a, b, c, d in CUBE_QUADS for t in ((a, b, c), (a, c, d))]
    c = model.build(write_ply_binary(tmp_path / "tri.ply", CUBE_POINTS, tris), s)
    assert len(hashes) == 1
    assert abs(c.density.active_voxel_count - model.build(tmp_path / "c.obj", s).density.active_voxel_count) \
        < 0.02 * c.density.active_voxel_count


def test_icosphere_binary_ply(cli, tmp_path):
    pts, faces = icosphere(2, radius=2.0)
    mesh = write_ply_binary(tmp_path / "ico.ply", pts, faces)
    xml = _settings(tmp_path, '<model preset="none" voxels_across="40"/>\n')
    out = tmp_path / "ico.vdb"
    _model_ok(cli, mesh, "-o", out, "--settings", xml)
    d, s, meta = _check_cloud_file(out)
    vs = meta["cumulo_voxel_size"]
    assert vs == pytest.approx(4.0 / 40, rel=1e-3)
    f = io.grid_to_dense(d, bbox=s.active_bbox)
    r = np.linalg.norm(f.world_points(), axis=-1)
    assert np.all(f.array[r < 1.4] >= 1.0 - 1e-6)
    assert np.all(f.array[r > 2.0 + 1.5 * vs] == 0.0)


def test_real_meshes(cli, tmp_path, shared_data):
    xml = _settings(tmp_path, '<model preset="none" voxels_across="40"/>\n')
    for name, method in (("kitten_genus1.ply", "meshToLevelSet"), ("bunny_res2_ascii.ply", "capped")):
        out = tmp_path / (name + ".vdb")
        proc = _model_ok(cli, shared_data / "meshes" / name, "-o", out, "--settings", xml)
        assert f"method={method}" in proc.stderr
        _check_cloud_file(out)


def test_level_set_vdb_input(cli, tmp_path, vdb_dir):
    out = tmp_path / "ls.vdb"
    _model_ok(cli, vdb_dir / "gaffer_ls_sphere.vdb", "-o", out, "--preset", "none")
    d, s, meta = _check_cloud_file(out)
    assert d.voxel_size == pytest.approx([0.05] * 3)
    assert meta["cumulo_source"] == "level set 'ls_sphere' gaffer_ls_sphere.vdb"


def test_level_set_vdb_input_with_other_voxel_size(cli, tmp_path, vdb_dir):
    # a level set given another --voxel-size is resampled to it (a rebuild
    # into the new transform); the grids, the metadata and the CLI agree
    out = tmp_path / "ls.vdb"
    proc = _model_ok(cli, vdb_dir / "gaffer_ls_sphere.vdb", "-o", out, "--preset", "none",
                     "--voxel-size", "0.1")
    d, s, meta = _check_cloud_file(out)
    assert d.voxel_size == pytest.approx([0.1] * 3)
    assert s.voxel_size == pytest.approx([0.1] * 3)
    assert meta["cumulo_voxel_size"] == pytest.approx(0.1)
    assert proc.stdout.strip().endswith("voxel 0.1")
    assert "resampled_from=0.05" in proc.stderr
    # the resampled sphere keeps its size: same world bounds within a voxel
    ref = tmp_path / "ref.vdb"
    _model_ok(cli, vdb_dir / "gaffer_ls_sphere.vdb", "-o", ref, "--preset", "none")
    _, s_ref, _ = _check_cloud_file(ref)
    for a, b in zip(s.info()["world_bbox"], s_ref.info()["world_bbox"]):
        assert a == pytest.approx(b, abs=0.15)


# ---- bad inputs: exit 2, one line, nothing written -----------------------------

def _refused(cli, tmp_path, *args, names=()):
    """Runs ``cumulo model ARGS``; checks exit 2, one stderr line containing
    every string of ``names``, and that the folder is unchanged."""
    before = listing(tmp_path)
    proc = cli("model", *args)
    line = error_line(proc)
    for n in names:
        assert str(n) in line, (n, line)
    assert listing(tmp_path) == before, "output or temporary file left behind"
    assert proc.stdout == ""
    return line


def test_missing_mesh(cli, tmp_path):
    mesh = tmp_path / "nope.obj"
    line = _refused(cli, tmp_path, mesh, "-o", tmp_path / "o.vdb", names=[mesh])
    assert "no such file" in line


@pytest.mark.parametrize("ext", [".obj", ".ply", ".off"])
@pytest.mark.parametrize("content", ["", "\n\n  \n"], ids=["empty", "blank"])
def test_empty_mesh(cli, tmp_path, ext, content):
    mesh = tmp_path / f"empty{ext}"
    mesh.write_text(content)
    line = _refused(cli, tmp_path, mesh, "-o", tmp_path / "o.vdb", names=[mesh])
    assert "empty" in line


@pytest.mark.parametrize("name,content,hint", [
    ("bad.obj", "v 0 0 0\nv 1 0 0\nv zero 1 0\nf 1 2 3\n", "line 3"),
    ("bad2.obj", "v 0 0 0\nf 1 2 9\n", "line 2"),
    ("junk.obj", "\x00\x01\x02 binary junk\n", "line 1"),
    ("bad.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1\n2\n3\n", "line 3"),
    ("notply.ply", "solid cube\nfacet normal 0 0 1\n", "line 1"),
    ("short.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                  "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                  "0 0 0\n1 0 0\n", "vertex 2 of 3"),
    ("bad.off", "OFF\nthree two\n", "line 2"),
    ("trunc.off", "OFF\n4 1 0\n0 0 0\n1 0 0\n", "line 4"),
    ("noface.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no polygons"),
])
def test_unparsable_mesh(cli, tmp_path, name, content, hint):
    mesh = tmp_path / name
    mesh.write_bytes(content.encode("latin-1"))
    _refused(cli, tmp_path, mesh, "-o", tmp_path / "o.vdb", names=[mesh, hint])


@pytest.mark.parametrize("ext", [".obj", ".ply", ".off"])
@pytest.mark.parametrize("bad", [float("nan"), float("inf")], ids=["nan", "inf"])
def test_non_finite_vertex(cli, tmp_path, ext, bad):
    pts = list(CUBE_POINTS)
    pts[6] = (bad, 1, 1)
    mesh = WRITERS[ext](tmp_path / f"nan{ext}", pts, CUBE_QUADS)
    line = _refused(cli, tmp_path, mesh, "-o", tmp_path / "o.vdb", names=[mesh])
    assert "vertex 6 is not finite" in line


@pytest.mark.parametrize("value", ["0", "-1", "nan"])
def test_bad_voxel_size(cli, tmp_path, value):
    mesh = write_obj(tmp_path / "cube.obj", CUBE_POINTS, CUBE_QUADS)
    line = _refused(cli, tmp_path, mesh, "-o", tmp_path / "o.vdb", "--voxel-size", value,
                    names=["--voxel-size"])
    assert "> 0" in line


def test_infinite_voxel_size(cli, tmp_path):
    mesh = write_obj(tmp_path / "cube.obj", CUBE_POINTS, CUBE_QUADS)
    _refused(cli, tmp_path, mesh, "-o", tmp_path / "o.vdb", "--voxel-size", "inf", names=["voxel"])


@pytest.mark.skipif(not cumulo._core.available_memory_bytes() > 0,
                    reason="no MemAvailable: the memory check is off, the run would really try")
def test_voxel_size_needing_too_much_memory(cli, tmp_path):
    mesh = write_obj(tmp_path / "cube.obj", CUBE_POINTS, CUBE_QUADS)
    # 10,000 voxels across a unit cube: ~1e5 GiB of narrow band
    line = _refused(cli, tmp_path, mesh, "-o", tmp_path / "o.vdb", "--voxel-size", "1e-4",
                    names=["GiB", "0.0001"])
    assert "larger voxel size" in line


def test_a_memory_limit_refuses_what_the_machine_would_take(cli, tmp_path, monkeypatch):
    """CUMULO_MEMORY_LIMIT (a farm task's reservation) caps the memory the
    estimate is held to: a model this machine holds easily is refused under
    1 MiB, by name, and a limit that is not a size is an error naming it."""
    mesh = write_obj(tmp_path / "cube.obj", CUBE_POINTS, CUBE_QUADS)
    out = tmp_path / "o.vdb"
    _model_ok(cli, mesh, "-o", out, "--voxel-size", "0.01")
    out.unlink()
    monkeypatch.setenv("CUMULO_MEMORY_LIMIT", "1M")
    line = _refused(cli, tmp_path, mesh, "-o", out, "--voxel-size", "0.01",
                    names=["more than 3/4 of the 1 MiB available (CUMULO_MEMORY_LIMIT)"])
    assert "larger voxel size" in line
    monkeypatch.setenv("CUMULO_MEMORY_LIMIT", "a lot")
    _refused(cli, tmp_path, mesh, "-o", out, "--voxel-size", "0.01",
             names=["CUMULO_MEMORY_LIMIT: 'a lot' is not a memory size"])


def test_voxel_size_far_too_small(cli, tmp_path):
    mesh = write_obj(tmp_path / "cube.obj", CUBE_POINTS, CUBE_QUADS)
    # 100,000 voxels across: refused before any memory is touched
    line = _refused(cli, tmp_path, mesh, "-o", tmp_path / "o.vdb", "--voxel-size", "1e-5",
                    names=["voxel_size", "1e-05"])
    assert "GiB" in line or "20000" in line


def test_unknown_preset(cli, tmp_path):
    line = _refused(cli, tmp_path, "builtin:cloud", "-o", tmp_path / "o.vdb", "--preset", "nope",
                    names=["'nope'"])
    assert "thesis" in line  # lists the valid ones


def test_unknown_input_type(cli, tmp_path):
    stl = tmp_path / "cube.stl"
    stl.write_text("solid cube\nendsolid cube\n")
    _refused(cli, tmp_path, stl, "-o", tmp_path / "o.vdb", names=[stl, ".stl"])


def test_vdb_input_without_level_set(cli, tmp_path, vdb_dir):
    path = vdb_dir / "gaffer_smoke.vdb"
    _refused(cli, tmp_path, path, "-o", tmp_path / "o.vdb", names=[path, "level-set"])


def test_output_must_be_vdb(cli, tmp_path):
    _refused(cli, tmp_path, "builtin:cloud", "-o", tmp_path / "o.exr", "--preset", "none",
             names=["o.exr"])


def test_output_in_missing_folder(cli, tmp_path):
    out = tmp_path / "missing" / "o.vdb"
    line = _refused(cli, tmp_path, "builtin:cloud", "-o", out, "--preset", "none", names=[out])
    assert "does not exist" in line


def test_negative_threads(cli, tmp_path):
    proc = cli("--threads", "-1", "model", "builtin:cloud", "-o", tmp_path / "o.vdb", "--preset", "none")
    assert "--threads" in error_line(proc)
    assert listing(tmp_path) == []


SETTINGS_ERRORS = [
    ("unknown-attribute",
     '<model preset="none" voxels_across="48">\n  <layer amplitude="0.1" amplitdue="0.2"/>\n</model>\n',
     [":2:", "unknown attribute 'amplitdue'", "did you mean 'amplitude'"]),
    ("unknown-model-attribute", '<model voxles_across="48"/>\n',
     [":1:", "'voxles_across'", "did you mean 'voxels_across'"]),
    ("unknown-element",
     '<model preset="none">\n\n\n  <layr amplitude="0.1"/>\n</model>\n',
     [":4:", "unknown element <layr>", "did you mean 'layer'"]),
    ("negative-amplitude",
     '<model preset="none">\n  <layer/>\n  <layer amplitude="-1"/>\n</model>\n',
     [":3:", "amplitude", "-1"]),
    ("octaves-abc", '<model>\n  <layer octaves="abc"/>\n</model>\n', [":2:", "octaves", "'abc'"]),
    ("bad-bool", '<model fit="maybe"/>\n', [":1:", "fit", "'maybe'"]),
    ("bad-vec3", '<model>\n <advection>\n  <mask to="1 2"/>\n </advection>\n</model>\n',
     [":3:", "to", "three numbers"]),
    ("voxels-across-too-big", '<model voxels_across="1e9"/>\n', [":1:", "voxels_across"]),
    ("malformed", '<model preset="none">\n  <layer amplitude="0.1">\n</model>\n', [":3:", "malformed XML"]),
    ("not-xml", 'preset = thesis\n', [":1:", "malformed XML"]),
    ("wrong-root", '<cloud/>\n', [":1:", "<cloud>"]),
    ("empty", '', ["empty"]),
]


@pytest.mark.parametrize("text,parts", [(t, p) for _, t, p in SETTINGS_ERRORS],
                         ids=[i for i, _, _ in SETTINGS_ERRORS])
def test_bad_settings_file(cli, tmp_path, text, parts):
    xml = tmp_path / "bad_settings.xml"
    xml.write_text(text)
    line = _refused(cli, tmp_path, "builtin:cloud", "-o", tmp_path / "o.vdb", "--settings", xml,
                    names=[xml])
    for p in parts:
        assert p in line, (p, line)
    if parts[0].startswith(":"):
        assert f"{xml}{parts[0]}" in line


def test_missing_settings_file(cli, tmp_path):
    xml = tmp_path / "nope.xml"
    _refused(cli, tmp_path, "builtin:cloud", "-o", tmp_path / "o.vdb", "--settings", xml,
             names=[xml, "no such file"])


def test_failed_run_keeps_existing_output(cli, tmp_path):
    out = tmp_path / "o.vdb"
    out.write_bytes(b"previous")
    xml = _settings(tmp_path, '<model octaves="3"/>\n')
    _refused(cli, tmp_path, "builtin:cloud", "-o", out, "--settings", xml, names=[xml])
    assert out.read_bytes() == b"previous"


# ---- determinism -----------------------------------------------------------------

def test_build_is_deterministic_across_thread_counts(reset_threads):
    s = model.preset("thesis")
    s.voxels_across = 50
    src = model.default_source()
    results = {}
    for run, n in enumerate((1, 2, 2)):
        reset_threads(n)
        assert cumulo.get_threads() == n
        c = model.build(src, s)
        results[(run, n)] = (c.surface.content_hash(), c.density.content_hash(),
                             c.surface.active_voxel_count, c.density.active_voxel_count)
    reset_threads(0)
    assert cumulo.get_threads() >= 1
    values = list(results.values())
    assert values[0][2] > 0 and values[0][3] > 0
    assert values[1] == values[2], "two runs with the same settings differ"
    assert values[0] == values[1], "1 thread and 2 threads give different clouds"


def test_cli_output_independent_of_threads(cli, tmp_path):
    xml = _settings(tmp_path, THESIS_SMALL)
    hashes = []
    for n in ("1", "2"):
        out = tmp_path / f"t{n}.vdb"
        proc = cli("--threads", n, "model", "builtin:cloud", "-o", out, "--settings", xml)
        assert proc.returncode == 0, proc.stderr
        g = io.read_vdb(out)
        hashes.append((g["density"].content_hash(), g["surface"].content_hash()))
    assert hashes[0] == hashes[1]
