"""Cloud types (issue 17, item 1): each generated type measures as that type
— a flat base, aspect ratios, stratocumulus coverage and cells, a stratus's
uniform layer and soft top, a thin cirrus drawn out along the wind — and bad
input is refused (item 7). Coarse voxels keep it fast; the gallery
(bench/cloud_types_look.py) renders them at the defaults."""
from __future__ import annotations

import json
import math

import pytest

from cumulo import _core, cloudtypes as ct, io, model

from conftest import error_line, listing

# Coarse voxels per type: a few seconds each.
VOXEL = {"cumulus": 0.15, "congestus": 0.2, "stratocumulus": 0.25, "stratus": 0.3, "cirrus": 0.12}


def build(t: str, vs: float = None, **kw):
    shape = ct.CloudShape(type=t, **kw)
    src, s = ct.builtin(shape)
    s.voxel_size = vs or VOXEL[t]
    s.velocity_name = ""
    cloud = model.build(src, s)
    W, H, D = shape.resolved_size()
    return cloud, ct.properties(cloud.density, base_height=shape.base_height, area=(W, D), wind=shape.wind)


@pytest.fixture(scope="module")
def clouds():
    cache = {}

    def get(t, **kw):
        key = (t, tuple(sorted(kw.items())))
        if key not in cache:
            cache[key] = build(t, **kw)
        return cache[key]
    return get


@pytest.mark.parametrize("t", ["cumulus", "congestus", "stratocumulus", "stratus"])
def test_flat_base(clouds, t):
    cloud, p = clouds(t, base_height=1.5)
    vs = p["voxel_size"]
    assert p["max_below_base"] < 1e-3           # nothing under the condensation level
    assert abs(p["base"] - 1.5) <= 2 * vs        # and the cloud reaches down to it
    # A flat base: much of the footprint sits on it (a dome's sides rise from it).
    assert p["base_fraction"] > (0.5 if t in ("cumulus", "congestus") else 0.85), p


def test_cumulus_is_wider_than_tall_and_congestus_taller_than_wide(clouds):
    _, cu = clouds("cumulus")
    _, cg = clouds("congestus")
    assert 0.35 < cu["aspect"] < 0.8, cu["size"]
    assert cg["aspect"] > 1.2, cg["size"]
    # The size asked for, within the noise's few percent.
    for p, want in ((cu, ct.DEFAULT_SIZE["cumulus"]), (cg, ct.DEFAULT_SIZE["congestus"])):
        for got, w in zip(p["size"], want):
            assert abs(got / w - 1) < 0.15, (p["size"], want)
    # Dense: a cumulus column is optically thick.
    assert cu["tau_median"] > 10


def test_puffs_span_several_scales():
    # Big lobes a sizeable fraction of the cloud, puffs on them, puffs on those.
    for t in ("cumulus", "congestus"):
        src, _ = ct.builtin(ct.CloudShape(type=t))
        r = sorted(s.radius for s in src.spheres)
        W, _, D = ct.DEFAULT_SIZE[t]
        assert r[-1] > 0.2 * min(W, D)          # a lobe a fifth of the width or more
        assert r[-1] / r[0] > 4, (r[0], r[-1])
    _, s = ct.builtin(ct.CloudShape(type="cumulus"))
    # and the noise goes on down: the finest layer's features ~ a few default voxels
    finest = s.layers[-1]
    assert 1 / finest.frequency < 5 * s.voxel_size * (2 ** finest.octaves)


@pytest.mark.parametrize("coverage", [0.35, 0.7])
def test_stratocumulus_coverage_and_cells(clouds, coverage):
    _, p = clouds("stratocumulus", coverage=coverage)
    assert abs(p["coverage"] - coverage) < 0.1, p["coverage"]
    H = ct.DEFAULT_SIZE["stratocumulus"][1]
    assert p["aspect"] < 0.15          # a layer
    if coverage < 0.5:
        # separate cells, about their spacing (3.5 H) across, gaps between them
        assert p["cells"] >= 8, p["cells"]
        assert 0.4 * 3.5 * H < p["cell_diameter"] < 1.5 * 3.5 * H, p["cell_diameter"]


def test_stratus_is_a_uniform_layer_with_a_soft_noisy_top(clouds):
    _, p = clouds("stratus")
    _, sc = clouds("stratocumulus", coverage=0.35)
    H = ct.DEFAULT_SIZE["stratus"][1]
    assert p["coverage"] > 0.85 and p["cells"] == 1
    assert p["aspect"] < 0.1
    # a noisy top: its height varies, by a fraction of the layer's thickness
    assert 0.03 * H < p["top_roughness"] < 0.5 * H, p["top_roughness"]
    # soft: the density ramps over most of the layer (thinner than a cell's core)
    assert p["tau_median"] < sc["tau_median"]


def test_cirrus_is_thin_and_drawn_out_along_the_wind(clouds):
    _, x = clouds("cirrus")
    assert x["tau_median"] < 1.0, x["tau_median"]       # thin: the sun shines through
    assert x["length_along_wind"] > 3 * x["length_across_wind"], x
    # The wind turns the fibres with it.
    _, z = clouds("cirrus", wind=(0.0, 0.0, 1.0))
    assert z["length_along_wind"] > 3 * z["length_across_wind"], z
    assert z["size"][2] > z["size"][0] * 0.6


def test_seeds_are_deterministic_and_differ():
    a, _ = ct.builtin(ct.CloudShape(type="cumulus", seed=3))
    b, _ = ct.builtin(ct.CloudShape(type="cumulus", seed=3))
    c, sc = ct.builtin(ct.CloudShape(type="cumulus", seed=4))
    key = lambda src: [(tuple(s.center), s.radius) for s in src.spheres]  # noqa: E731
    assert key(a) == key(b)
    assert key(a) != key(c)
    assert sc.layers[0].seed != ct.builtin(ct.CloudShape(type="cumulus", seed=3))[1].layers[0].seed


def test_cli_builtin_type_and_a_mesh_with_a_type_preset(cli, tmp_path, shared_data):
    out = tmp_path / "cu.vdb"
    p = cli("model", "builtin:cumulus", "-o", str(out), "--voxel-size", "0.25", "--size", "8,4,6",
            "--seed", "2", "--base-height", "1")
    assert p.returncode == 0, p.stderr
    grids = io.read_vdb(str(out))
    assert set(grids) == {"density", "surface", "vel"}
    assert grids["density"].metadata()["cumulo_preset"] == "cumulus"
    q = ct.properties(grids["density"], base_height=1.0)
    assert q["max_below_base"] < 1e-3 and abs(q["base"] - 1.0) < 0.5
    assert abs(q["size"][0] / 8 - 1) < 0.2 and abs(q["size"][1] / 4 - 1) < 0.2
    # --preset cumulus on a mesh proxy: its noise, and a flat base at the mesh's lowest point.
    obj = tmp_path / "box.obj"
    obj.write_text("v -2 0.5 -1\nv 2 0.5 -1\nv 2 2.5 -1\nv -2 2.5 -1\nv -2 0.5 1\nv 2 0.5 1\nv 2 2.5 1\n"
                   "v -2 2.5 1\nf 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n")
    out2 = tmp_path / "m.vdb"
    p = cli("model", str(obj), "-o", str(out2), "--preset", "cumulus", "--voxel-size", "0.1")
    assert p.returncode == 0, p.stderr
    d = io.read_vdb(str(out2))["density"]
    q = ct.properties(d, base_height=0.5)
    assert q["max_below_base"] < 1e-3 and abs(q["base"] - 0.5) <= 0.2 and q["base_fraction"] > 0.5


@pytest.mark.parametrize("args, field", [
    (["builtin:nimbus"], "builtin:nimbus: unknown cloud type"),
    (["builtin:cumulus", "--size", "0,4,6"], "--size"),
    (["builtin:cumulus", "--size", "nan,4,6"], "--size"),
    (["builtin:cumulus", "--size", "4,6"], "--size"),
    (["builtin:stratocumulus", "--coverage", "1.5"], "--coverage"),
    (["builtin:stratocumulus", "--coverage", "nan"], "--coverage"),
    (["builtin:cumulus", "--puff-scale", "-1"], "--puff-scale"),
    (["builtin:cumulus", "--wind", "0,0"], "--wind"),
    (["builtin:cumulus", "--base-height", "inf"], "--base-height"),
    (["builtin:cloud", "--seed", "3"], "--seed: only for a generated cloud"),
])
def test_bad_input_names_the_field_and_writes_nothing(cli, tmp_path, args, field):
    out = tmp_path / "x.vdb"
    line = error_line(cli("model", args[0], "-o", str(out), *args[1:]))
    assert field in line, line
    assert listing(tmp_path) == []


def test_xml_settings_for_the_new_attributes(tmp_path):
    x = tmp_path / "m.xml"
    x.write_text('<model preset="stratus" density_scale="0.5" flat_base="true" base_height="2" fit_by="height">'
                 '<advection shear="0.1" stretch="0.2" wind="0,0,1"/></model>')
    s = model.load_settings(str(x))
    assert (s.density_scale, s.flat_base, s.base_height, s.fit_by) == (0.5, True, 2.0, "height")
    assert (s.advection.shear, s.advection.stretch, tuple(s.advection.wind)) == (0.1, 0.2, (0.0, 0.0, 1.0))
    # the flow it makes is traceless, along z
    L, _ = model.wind_flow(s.advection, ((0, 0, 0), (1, 1, 1)))
    assert abs(L[0] + L[4] + L[8]) < 1e-12 and L[8] == pytest.approx(0.2) and L[2 * 3 + 1] == pytest.approx(0.1)
    bad = tmp_path / "b.xml"
    bad.write_text('<model fit_by="area"/>')
    with pytest.raises(_core.Error) as e:
        model.load_settings(str(bad))
    assert "fit_by" in str(e.value)
    assert math.isfinite(model.preset("cirrus").density_scale)


# ---- fields (item 2) -----------------------------------------------------------

def test_field_layout_covers_the_area_without_overlaps_and_follows_the_power_law():
    f = ct.FieldShape(area=(300.0, 300.0), coverage=0.2, seed=5)
    items = ct.field_clouds(f)
    W0, _, D0 = ct.DEFAULT_SIZE["cumulus"]
    areas = [math.pi / 4 * s.size[0] * s.size[2] for s, _ in items]
    assert 0.2 * 300 * 300 <= sum(areas) < 0.2 * 300 * 300 + max(areas)   # just enough clouds for the coverage
    assert len(items) >= 50
    for i, (a, (xa, za)) in enumerate(items):
        assert abs(xa) <= 150 and abs(za) <= 150
        assert 0.4 - 1e-9 <= a.size[0] / W0 <= 1.6 + 1e-9
        for b, (xb, zb) in items[:i]:
            assert math.hypot(xa - xb, za - zb) >= 0.5 * (max(a.size) + max(b.size)) * 0.99   # footprints apart
    # N(D) ∝ D^-1.7: the smaller half of the size range holds most of the clouds
    small = sum(s.size[0] / W0 < 1.0 for s, _ in items)
    assert small > 0.6 * len(items)
    assert [s.size for s, _ in ct.field_clouds(f)] == [s.size for s, _ in items]   # seeded
    assert [s.seed for s, _ in items] == sorted(set(s.seed for s, _ in items))      # each cloud its own seed


def test_a_field_as_one_grid_and_as_chunks(cli, tmp_path):
    one = tmp_path / "field.vdb"
    args = ["--count", "4", "--area", "40,40", "--voxel-size", "0.3", "--base-height", "2", "--seed", "3"]
    p = cli("model", "builtin:field", "-o", str(one), *args)
    assert p.returncode == 0, p.stderr
    grids = io.read_vdb(str(one))
    assert set(grids) == {"density", "surface", "vel"}
    q = ct.properties(grids["density"], base_height=2.0)
    assert q["cells"] == 4 and q["max_below_base"] < 1e-3        # four separate clouds, all on the base
    meta = grids["density"].metadata()
    assert "field of 4 cumulus" in meta["cumulo_source"] and len(json.loads(meta["cumulo_field"])) == 4
    assert "cumulo_model" not in meta and not any(k.startswith("cumulo_layer") for k in meta)
    p = cli("model", "builtin:field", "-o", str(tmp_path / "chunk.####.vdb"), "--chunks", *args)
    assert p.returncode == 0, p.stderr
    chunks = sorted(x for x in listing(tmp_path) if x.startswith("chunk."))
    assert chunks == [f"chunk.{i:04d}.vdb" for i in range(1, 5)]
    # the chunks are the one grid's clouds: their voxel counts add up to its own
    n = sum(io.read_vdb(str(tmp_path / c))["density"].active_voxel_count for c in chunks)
    assert n == grids["density"].active_voxel_count


@pytest.mark.parametrize("args, field", [
    (["--chunks"], "#### token"),
    (["-o_token"], "needs --chunks"),
    (["--coverage", "0"], "--coverage"),
    (["--area=-1,5"], "--area"),
    (["--field-type", "stratus"], "--field-type"),
    (["--count", "0"], "--count"),
    (["--size-range", "2,1"], "--size-range"),
    (["--coverage", "0.95", "--area", "20,20"], "could not place"),
])
def test_bad_field_input(cli, tmp_path, args, field):
    out = tmp_path / ("f.####.vdb" if args == ["-o_token"] else "f.vdb")
    args = [] if args == ["-o_token"] else args
    line = error_line(cli("model", "builtin:field", "-o", str(out), "--voxel-size", "0.5", *args))
    assert field in line, line
    assert listing(tmp_path) == []
