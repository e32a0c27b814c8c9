"""``cumulo render settings.xml``: a small blob rendered to EXR and PNG,
``--set`` overrides, the DSM cache, and every bad input (exit 2, one stderr
line naming the file or the field, nothing written)."""
from __future__ import annotations

import os
import re
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import cumulo
from cumulo import _core, _imageio, io

from conftest import communicate_or_explain, error_line, listing, popen_cli

CAMERA = {"position": "0 0.3 8", "aim": "0 0 0", "fov": "35", "width": "64", "height": "48"}
KEY = {"name": "key", "type": "distant", "direction": "-0.5 -1 -0.3", "resolution": "48 48 48"}
FILL = {"name": "fill", "type": "spot", "position": "4 1 4", "direction": "-4 -1 -4", "cone": "25",
        "color": "0.5 0.6 1", "resolution": "48 48 48"}
OUTPUT = {"exr": "out/cloud.exr", "png": "out/cloud.png"}
CHANNELS = {"R", "G", "B", "A", "key.R", "key.G", "key.B", "fill.R", "fill.G", "fill.B", "Z"}


def blob(n=32, vs=0.1, sigma=5.0, peak=1.0) -> np.ndarray:
    idx = np.indices((n, n, n), dtype=np.float64) - (n - 1) / 2
    a = (peak * np.exp(-(idx ** 2).sum(axis=0) / (2 * sigma ** 2))).astype(np.float32)
    a[a < 1e-3] = 0.0
    return a


def write_grid(path: Path, arr: np.ndarray, name="density", background=0.0) -> Path:
    g = io.dense_to_grid(arr, voxel_size=0.1, origin=(-16, -16, -16), background=background)
    io.write_vdb(path, {name: g})
    return path


@pytest.fixture(scope="module")
def blob_vdb(tmp_path_factory) -> Path:
    """A 32³ Gaussian blob (voxel 0.1, world ±1.6) as grid 'density'."""
    return write_grid(tmp_path_factory.mktemp("vol") / "blob.vdb", blob())


def attrs(d: dict) -> str:
    return " ".join(f'{k}="{v}"' for k, v in d.items())


#: The scenes here are single-scattered and isotropic (the thesis's look)
#: unless a test sets its own: they test the command, not the light.
THESIS_XML = {"multiple_scattering": "none", "phase": "isotropic"}


def write_settings(folder: Path, volume, *, grid="density", camera=None, lights=None, settings=None,
                   output=None, extra_lines=()) -> Path:
    """A render settings XML in ``folder``; one element per line:
    line 1 <render>, 2 <volume>, 3 <settings>, 4 <camera>, then the lights,
    then <output>."""
    lines = ["<render>",
             f'  <volume file="{volume}" grid="{grid}"/>',
             f"  <settings {attrs({**THESIS_XML, **(settings or {})})}/>",
             f"  <camera {attrs(CAMERA if camera is None else camera)}/>"]
    for L in (lights if lights is not None else [KEY, FILL]):
        lines.append(f"  <light {attrs(L)}/>")
    lines += list(extra_lines)
    lines.append(f"  <output {attrs(OUTPUT if output is None else output)}/>")
    lines.append("</render>")
    (folder / "out").mkdir(exist_ok=True)
    path = folder / "settings.xml"
    path.write_text("\n".join(lines) + "\n")
    return path


def read(path) -> "_core.Image":
    return _imageio.read_image(str(path))


def plane(img, name) -> np.ndarray:
    return img.array[..., list(img.channels).index(name)]


# ---- a good render ---------------------------------------------------------------


def test_render_writes_exr_and_png(cli, tmp_path, blob_vdb):
    xml = write_settings(tmp_path, blob_vdb)
    p = cli("render", xml)
    assert p.returncode == 0, p.stderr
    exr, png = tmp_path / "out" / "cloud.exr", tmp_path / "out" / "cloud.png"
    assert listing(tmp_path / "out") == ["cloud.exr", "cloud.png"]   # no temporary files left
    assert f"wrote {exr}" in p.stdout and f"wrote {png}" in p.stdout
    img = read(exr)
    assert (img.width, img.height) == (64, 48)
    assert set(img.channels) == CHANNELS and len(img.channels) == len(CHANNELS)
    a = plane(img, "A")
    assert 0.3 < a.max() <= 1.0 and a[0, 0] == 0.0                     # the blob, and empty corners
    for light in ("key", "fill"):
        assert plane(img, f"{light}.R").max() > 0.01
    # the passes sum to the beauty (through half floats)
    for c in "RGB":
        np.testing.assert_allclose(plane(img, c), plane(img, f"key.{c}") + plane(img, f"fill.{c}"),
                                   rtol=2e-3, atol=1e-4)
    prev = read(png)
    assert (prev.width, prev.height) == (64, 48)
    assert prev.array[..., :3].max() > 0.05


_MAPPED_OIIO = """
import sys
import time
from cumulo.cli import main
rc = main(sys.argv[1:])
maps = open("/proc/self/maps").read()
print("OIIO" if "libOpenImageIO" in maps else "no OIIO", "numpy" if "numpy" in sys.modules else "no numpy")
sys.exit(rc)
"""


@pytest.mark.parametrize("png, want", [(False, "no OIIO no numpy"), (True, "OIIO no numpy")])
def test_exr_only_render_does_not_load_openimageio(tmp_path, blob_vdb, png, want):
    """cumulo._core does not link OpenImageIO (0.2 s of libraries to load):
    a render writing only EXRs never maps it; the PNG preview loads it.
    Neither imports numpy (0.05 s): the modules import it where used."""
    output = {"exr": "out/cloud.exr", **({"png": "out/cloud.png"} if png else {})}
    xml = write_settings(tmp_path, blob_vdb, output=output)
    p = subprocess.run([sys.executable, "-c", _MAPPED_OIIO, "render", str(xml), "--quiet"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-1] == want
    assert (tmp_path / "out" / "cloud.exr").exists()


def test_progress_reports_every_tile(tmp_path, blob_vdb):
    """The render's progress callback ends on all tiles done (16-pixel tiles)."""
    from cumulo import render as rn
    scene = rn.load_scene(write_settings(tmp_path, blob_vdb))
    calls = []
    rn.render(scene, progress=lambda done, total: calls.append((done, total)))
    tiles = -(-64 // 16) * -(-48 // 16)
    assert calls and calls[-1] == (tiles, tiles)
    assert all(t == tiles and 0 <= d <= tiles for d, t in calls)
    assert [d for d, _ in calls] == sorted(d for d, _ in calls)


def _slow_render_xml(tmp_path, blob_vdb) -> Path:
    """A render whose march at 1/100 voxel would take minutes."""
    return write_settings(tmp_path, blob_vdb, settings={"step": "0.01"},
                          camera={**CAMERA, "width": "1280", "height": "960"})


def _signal_mid_march(p: "subprocess.Popen[str]", sent) -> tuple:
    """Sends @a sent, half a second apart, once @a p (a render of
    _slow_render_xml) is marching; returns its stderr and how long it took
    to end after the last signal."""
    try:
        # The second DSM's line comes just before the march starts.
        seen = []
        while not any("'fill'" in line for line in seen):
            line = p.stderr.readline()
            assert line, seen
            seen.append(line)
        for sig in sent:
            time.sleep(0.5)
            assert p.poll() is None, p.communicate()[1]
            p.send_signal(sig)
        t0 = time.monotonic()
        _, err = communicate_or_explain(p, timeout=60)
        return err, time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()


@pytest.mark.parametrize("sigint,sent,code,said", [
    (signal.SIG_DFL, [signal.SIGINT], 130, "interrupted"),
    (signal.SIG_DFL, [signal.SIGTERM], 143, "terminated (SIGTERM)"),
    # Started with SIGINT ignored (nohup, a background job of a
    # non-interactive shell): Ctrl-C stays ignored, as Python's convention
    # has it, and SIGTERM still stops the march.
    (signal.SIG_IGN, [signal.SIGINT, signal.SIGTERM], 143, "terminated (SIGTERM)")])
def test_a_signal_stops_the_render_and_writes_nothing(tmp_path, blob_vdb, sigint, sent, code, said):
    """Ctrl-C, or SIGTERM (what queue managers send), during the march: exit
    128 + signal within seconds with one line, no output, no temporary file
    (a march at 1/100 voxel would take minutes)."""
    xml = _slow_render_xml(tmp_path, blob_vdb)
    # The child's SIGINT disposition is set, not inherited: a shell starts a
    # background job (`make test &`, a CI runner) with SIGINT ignored, and
    # the child would then never see a Ctrl-C.
    p = popen_cli("render", xml, preexec_fn=lambda: signal.signal(signal.SIGINT, sigint))
    err, stopped_in = _signal_mid_march(p, sent)
    assert p.returncode == code, (p.returncode, err)
    # The march itself is cancelled (not merely interrupted after it ends).
    assert stopped_in < 5.0, stopped_in
    assert f"cumulo: {said}; nothing written" in err and "Traceback" not in err
    assert listing(tmp_path / "out") == []


def _cumulo_with_exit_handler(handler: str, *args) -> list:
    """A ``python -m cumulo ARGS`` command line whose interpreter has an exit
    handler registered first (``handler``: a Python expression)."""
    code = (f"import atexit, runpy, sys, time; atexit.register(lambda: {handler}); "
            f"sys.argv = ['cumulo', *{[os.fspath(a) for a in args]!r}]; "
            "runpy.run_module('cumulo', run_name='__main__')")
    return [sys.executable, "-c", code]


def test_a_stopped_command_exits_without_waiting_on_the_interpreters_teardown(tmp_path, blob_vdb):
    """SIGTERM mid-march: once the command has cleaned up and said so, it
    exits 143 at once (cumulo.cli.run), not after what the interpreter's
    exit would wait on. Here an exit handler would take 120 s; CPython
    3.11's process pool (a shot's workers) can hang at the same point, and a
    queue manager would SIGKILL the command. A command that ends normally
    still runs its exit handlers."""
    xml = _slow_render_xml(tmp_path, blob_vdb)
    env = dict(os.environ, PYTHONFAULTHANDLER="1")
    p = subprocess.Popen(_cumulo_with_exit_handler("time.sleep(120)", "render", xml), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=env)
    err, stopped_in = _signal_mid_march(p, [signal.SIGTERM])
    assert p.returncode == 143, (p.returncode, err)
    assert stopped_in < 5.0, stopped_in
    assert "cumulo: terminated (SIGTERM); nothing written" in err
    assert listing(tmp_path / "out") == []
    marker = tmp_path / "exit_handler_ran"
    done = subprocess.run(_cumulo_with_exit_handler(f"open({str(marker)!r}, 'w').close()", "info", blob_vdb),
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert marker.exists()


def test_exr_channel_list_from_iinfo(cli, tmp_path, blob_vdb):
    iinfo = shutil.which("iinfo")
    if iinfo is None:
        pytest.skip("OpenImageIO's iinfo is not installed")
    xml = write_settings(tmp_path, blob_vdb, output={"exr": "out/cloud.exr"})
    assert cli("render", xml).returncode == 0
    out = subprocess.run([iinfo, "-v", str(tmp_path / "out" / "cloud.exr")], capture_output=True, text=True,
                         check=True).stdout
    m = re.search(r"channel list:\s*(.*)", out)
    assert m, out
    names = [re.sub(r"\s*\(.*\)$", "", c.strip()) for c in m.group(1).split(",")]   # 'R (half)' → 'R'
    assert "Z (float)" in m.group(1)                   # depth stays 32-bit
    # OpenEXR keeps channels sorted (R, G, B, A first in OIIO's listing)
    assert names[:4] == ["R", "G", "B", "A"]
    assert set(names) == CHANNELS and len(names) == len(CHANNELS)
    assert re.search(r"64 x\s+48, 11 channel", out), out


def test_set_overrides_take_effect(cli, tmp_path, blob_vdb):
    # float EXRs: doubling is exact there (in half it is not for subnormals)
    xml = write_settings(tmp_path, blob_vdb, settings={"half": "false"})
    a = cli("render", xml, "--set", "camera.width=32", "-o", tmp_path / "out" / "a.exr",
            "--png", tmp_path / "out" / "a.png")
    assert a.returncode == 0, a.stderr
    b = cli("render", xml, "--set", "camera.width=32", "--set", "light.key.intensity=2",
            "-o", tmp_path / "out" / "b.exr", "--png", tmp_path / "out" / "b.png")
    assert b.returncode == 0, b.stderr
    assert listing(tmp_path / "out") == ["a.exr", "a.png", "b.exr", "b.png"]
    ia, ib = read(tmp_path / "out" / "a.exr"), read(tmp_path / "out" / "b.exr")
    assert (ia.width, ia.height) == (ib.width, ib.height) == (32, 48)
    pa = read(tmp_path / "out" / "a.png")
    assert (pa.width, pa.height) == (32, 48)
    for c in "RGB":
        key_a = plane(ia, f"key.{c}")
        assert key_a.max() > 0.01
        # intensity × 2 doubles the key pass exactly (a power of two)
        np.testing.assert_array_equal(plane(ib, f"key.{c}"), 2.0 * key_a)
        np.testing.assert_array_equal(plane(ib, f"fill.{c}"), plane(ia, f"fill.{c}"))
    np.testing.assert_array_equal(plane(ib, "A"), plane(ia, "A"))


def test_dsm_cache_second_run_reads_every_light(cli, tmp_path, blob_vdb):
    xml = write_settings(tmp_path, blob_vdb, settings={"dsm_cache": "cache"})
    first = cli("render", xml, "-o", tmp_path / "out" / "first.exr", "--png", tmp_path / "out" / "first.png")
    assert first.returncode == 0, first.stderr
    for light in ("key", "fill"):
        assert re.search(rf"light '{light}': frustum DSM built", first.stderr), first.stderr
    cached = sorted(os.listdir(tmp_path / "cache"))
    assert len(cached) == 2 and all(n.endswith(".vdb") for n in cached), cached
    second = cli("render", xml, "-o", tmp_path / "out" / "second.exr", "--png", tmp_path / "out" / "second.png")
    assert second.returncode == 0, second.stderr
    for light in ("key", "fill"):
        assert re.search(rf"light '{light}': frustum DSM read from cache", second.stderr), second.stderr
    assert "built" not in second.stderr
    assert sorted(os.listdir(tmp_path / "cache")) == cached
    a, b = read(tmp_path / "out" / "first.exr"), read(tmp_path / "out" / "second.exr")
    assert list(a.channels) == list(b.channels)
    np.testing.assert_array_equal(a.array, b.array)
    np.testing.assert_array_equal(read(tmp_path / "out" / "first.png").array,
                                  read(tmp_path / "out" / "second.png").array)


def test_two_processes_fill_one_dsm_cache_and_damaged_entries_are_rebuilt(tmp_path, blob_vdb):
    """Two `cumulo render` processes at once into one DSM cache: both right
    (entries are written under a temporary name and renamed, so neither
    reads half a file). Then an entry cut in half (a crash mid-write, a full
    disk) and one with flipped bytes (a bad disk): each is refused by its
    size/content check, the map is rebuilt and the entry rewritten; never
    rendered from."""
    xml = write_settings(tmp_path, blob_vdb, settings={"dsm_cache": "cache"})
    out = tmp_path / "out"
    procs = [subprocess.Popen([sys.executable, "-m", "cumulo", "render", str(xml), "-o", str(out / f"p{i}.exr")],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for i in (0, 1)]
    for p in procs:
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
    ref = read(out / "p0.exr").array
    np.testing.assert_array_equal(read(out / "p1.exr").array, ref)
    entries = sorted((tmp_path / "cache").glob("dsm_*.vdb"))
    assert len(entries) == 2 and not list((tmp_path / "cache").glob(".*tmp*"))

    def run(name):
        p = subprocess.run([sys.executable, "-m", "cumulo", "render", str(xml), "-o", str(out / name)],
                           capture_output=True, text=True, timeout=120)
        assert p.returncode == 0, p.stderr
        np.testing.assert_array_equal(read(out / name).array, ref)
        return p.stderr

    assert run("cached.exr").count("read from cache") == 2
    data = entries[0].read_bytes()
    entries[0].write_bytes(data[: len(data) // 2])                 # cut
    flipped = bytearray(entries[1].read_bytes())
    mid = len(flipped) // 2
    flipped[mid:mid + 64] = bytes(b ^ 0xFF for b in flipped[mid:mid + 64])
    entries[1].write_bytes(bytes(flipped))                        # same size, other bytes
    err = run("rebuilt.exr")
    assert err.count("not used (") == 2 and "read from cache" not in err, err
    assert err.count("DSM built") == 2
    # The rewritten entries are good again.
    assert run("again.exr").count("read from cache") == 2


# ---- bad inputs -------------------------------------------------------------------


def assert_nothing_written(tmp_path: Path, inputs=("settings.xml", "out")):
    if (tmp_path / "out").is_dir():
        assert listing(tmp_path / "out") == []
    assert sorted(set(listing(tmp_path)) - set(inputs)) == [], listing(tmp_path)


def fails(cli, xml, *args) -> str:
    return error_line(cli("render", xml, *args))


def test_unknown_grid_name(cli, tmp_path, blob_vdb):
    msg = fails(cli, write_settings(tmp_path, blob_vdb, grid="densty"))
    assert "blob.vdb" in msg and "'densty'" in msg and "'density'" in msg
    assert_nothing_written(tmp_path)


def test_non_float_grid(cli, tmp_path, shared_data):
    pts = shared_data / "vdb" / "gaffer_points.vdb"
    msg = fails(cli, write_settings(tmp_path, pts, grid="points"))
    assert "gaffer_points.vdb" in msg and "points" in msg and "float" in msg
    assert_nothing_written(tmp_path)


SENTINEL = np.float32(1234.5)


def _bad_grid(path: Path, value) -> Path:
    """A density with one NaN or infinite voxel. dense_to_grid refuses those,
    so: a sentinel voxel, rewritten uncompressed by OpenVDB's vdb_tool, its
    bytes patched to the bad value."""
    tool = shutil.which("vdb_tool")
    if tool is None:
        pytest.skip("OpenVDB's vdb_tool is not installed (needed to put a NaN in a .vdb)")
    a = blob()
    a[16, 16, 16] = SENTINEL
    src = write_grid(path.with_name("sentinel_src.vdb"), a)
    raw = path.with_name("raw.vdb")
    subprocess.run([tool, "-read", str(src), "-write", "codec=none", str(raw)], check=True, capture_output=True)
    data = raw.read_bytes()
    sentinel = SENTINEL.tobytes()
    assert data.count(sentinel) == 1
    path.write_bytes(data.replace(sentinel, np.float32(value).tobytes()))
    src.unlink()
    raw.unlink()
    g = _core.read_vdb(str(path))[0]
    assert (~np.isfinite(io.grid_to_dense(g).array)).sum() == 1
    return path


def test_dense_to_grid_refuses_nan_and_inf():
    for bad in (np.nan, np.inf):
        a = blob()
        a[3, 4, 5] = bad
        with pytest.raises(cumulo.InputError, match=r"\(3, 4, 5\)"):
            io.dense_to_grid(a, voxel_size=0.1)


@pytest.mark.parametrize("case", ["nan", "inf", "negative", "background"])
def test_bad_density_values(cli, tmp_path, case):
    vol = tmp_path / "vol"
    vol.mkdir()
    path = vol / "bad.vdb"
    if case == "nan":
        _bad_grid(path, np.nan)
        want = "NaN"
    elif case == "inf":
        _bad_grid(path, np.inf)
        want = "infinite"
    elif case == "negative":
        a = blob()
        a[10, 12, 14] = -0.25
        write_grid(path, a)
        want = "negative"
    else:
        write_grid(path, blob(), background=0.25)
        want = "background"
    msg = fails(cli, write_settings(tmp_path, path))
    assert want in msg, msg
    # the line names the file (the CLI's "cumulo: error: <file>: <problem>"),
    # not only the grid inside it
    assert "bad.vdb" in msg, msg
    assert_nothing_written(tmp_path, inputs=("settings.xml", "out", "vol"))


def test_zero_resolution(cli, tmp_path, blob_vdb):
    xml = write_settings(tmp_path, blob_vdb, camera={**CAMERA, "width": "0"})
    msg = fails(cli, xml)
    assert f"{xml}:4:" in msg and "width" in msg
    assert_nothing_written(tmp_path)


def test_enormous_resolution(cli, tmp_path, blob_vdb):
    # 32768² pixels × (4 + 3·8 + 1) channels × 4 bytes ≈ 116 GiB
    extra = [{"name": f"l{i}", "direction": f"{i - 3} -1 0.5", "shadow": "none"} for i in range(6)]
    xml = write_settings(tmp_path, blob_vdb, camera={**CAMERA, "width": "32768", "height": "32768"},
                         lights=[KEY, FILL] + extra)
    msg = fails(cli, xml)
    assert "32768x32768" in msg and "GiB" in msg
    assert_nothing_written(tmp_path)


def test_enormous_shadow_map(cli, tmp_path, blob_vdb):
    # An 8192³ frustum (a typo'd resolution) would be killed for memory
    # minutes in; its estimate refuses it before anything is built.
    xml = write_settings(tmp_path, blob_vdb, lights=[{**KEY, "resolution": "8192 8192 8192"}, FILL],
                         settings={"dsm_cache": "cache"})
    msg = fails(cli, xml)
    assert "light 'key'" in msg and "8192x8192x8192" in msg and "GiB" in msg and "shadow resolution" in msg, msg
    assert_nothing_written(tmp_path)


def test_missing_gobo(cli, tmp_path, blob_vdb):
    xml = write_settings(tmp_path, blob_vdb, lights=[{**KEY, "gobo": "gobos/missing.png"}, FILL])
    msg = fails(cli, xml)
    assert "missing.png" in msg and "key" in msg
    assert_nothing_written(tmp_path)


@pytest.mark.parametrize("kind", ["point", "spot"])
def test_frustum_light_inside_cloud(cli, tmp_path, blob_vdb, kind):
    inside = {"name": "bulb", "type": kind, "position": "0.2 0.1 0", "direction": "0 -1 0",
              "shadow": "frustum", "resolution": "32 32 32"}
    xml = write_settings(tmp_path, blob_vdb, lights=[KEY, inside])
    msg = fails(cli, xml)
    assert "'bulb'" in msg and "inside" in msg and "box" in msg
    assert_nothing_written(tmp_path)


@pytest.mark.parametrize("case", ["missing", "file", "readonly"])
def test_bad_output_folder(cli, tmp_path, blob_vdb, case):
    inputs = ["settings.xml", "out"]
    if case == "missing":
        exr = "nope/cloud.exr"
    elif case == "file":
        (tmp_path / "afile").write_text("x")
        inputs.append("afile")
        exr = "afile/cloud.exr"
    else:
        if os.geteuid() == 0:
            pytest.skip("root can write to a read-only folder")
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(stat.S_IRUSR | stat.S_IXUSR)
        inputs.append("ro")
        exr = "ro/cloud.exr"
    xml = write_settings(tmp_path, blob_vdb, output={"exr": exr, "png": "out/cloud.png"})
    try:
        msg = fails(cli, xml)
    finally:
        if case == "readonly":
            (tmp_path / "ro").chmod(0o755)
    assert "cloud.exr" in msg
    assert_nothing_written(tmp_path, inputs=inputs)
    if case == "file":
        assert (tmp_path / "afile").read_text() == "x"
    if case == "readonly":
        assert listing(tmp_path / "ro") == []


def test_unknown_xml_attribute(cli, tmp_path, blob_vdb):
    xml = write_settings(tmp_path, blob_vdb, lights=[KEY, {**FILL, "intensty": "2"}])
    msg = fails(cli, xml)
    assert f"{xml}:6:" in msg and "'intensty'" in msg and "did you mean 'intensity'" in msg
    assert_nothing_written(tmp_path)


@pytest.mark.parametrize("assignment, want", [
    ("camera.widht=32", ["camera.widht", "unknown"]),
    ("light.rim.intensity=2", ["rim", "key", "fill"]),
    ("light.key.intesity=2", ["light.key.intesity", "unknown"]),
    ("camera.width=abc", ["camera.width", "abc"]),
    ("camera.width=0", ["camera.width", "0"]),
    ("light.key.direction=1 2", ["light.key.direction", "three numbers"]),
    ("camera.width", ["camera.width", "name=value"]),
])
def test_bad_set(cli, tmp_path, blob_vdb, assignment, want):
    msg = fails(cli, write_settings(tmp_path, blob_vdb), "--set", assignment)
    for w in want:
        assert w in msg, msg
    assert_nothing_written(tmp_path)


@pytest.mark.parametrize("where, attrs, want", [
    ("settings", {"phase": "rayleigh"}, ["phase", "rayleigh"]),
    ("settings", {"phase": "dual", "phase_w": "1.5"}, ["phase_w", "1.5"]),
    ("settings", {"phase": "mie", "droplet_um": "3"}, ["droplet_um", "3"]),
    ("light", {"phase_g2": "-1"}, ["phase_g2", "-1"]),
    ("light", {"angle": "95"}, ["angle", "95"]),
    ("settings", {"multiple_scattering": "twice"}, ["multiple_scattering", "twice"]),
    ("settings", {"multiple_scattering": "octaves", "octaves": "12"}, ["octaves", "12"]),
])
def test_bad_phase_attributes(cli, tmp_path, blob_vdb, where, attrs, want):
    """Each bad phase setting: one line naming the file and the field, exit 2, nothing written."""
    if where == "settings":
        xml = write_settings(tmp_path, blob_vdb, settings=attrs)
    else:
        xml = write_settings(tmp_path, blob_vdb, lights=[{**KEY, **attrs}, FILL])
    msg = fails(cli, xml)
    assert str(xml) in msg
    for w in want:
        assert w in msg, msg
    assert_nothing_written(tmp_path)


def test_phase_attributes_render(cli, tmp_path, blob_vdb):
    xml = write_settings(tmp_path, blob_vdb, settings={"phase": "mie", "droplet_um": "15",
                                                       "multiple_scattering": "octaves", "octaves": "2"},
                         lights=[{**KEY, "angle": "1.0"}, {**FILL, "phase": "isotropic",
                                                           "multiple_scattering": "none"}])
    r = cli("render", xml)
    assert r.returncode == 0, r.stderr


# ---- quick look: cumulo render FILE.vdb --------------------------------------------


def test_quick_look_frames_and_lights_any_fog_vdb(cli, tmp_path, shared_data):
    png = tmp_path / "sphere.png"
    r = cli("render", str(shared_data / "vdb" / "oiio_sphere.vdb"), "--png", str(png), "--quiet")
    assert r.returncode == 0, r.stderr
    assert "quick look at 'density'" in r.stderr
    img = _imageio.read_image(str(png)).array
    lum = img[..., :3].mean(axis=-1)
    # Framed: the sphere is in the picture, not cut by the frame, not a speck.
    bg = lum[0, 0]
    cloud = np.abs(lum - bg) > 0.05
    assert 0.05 < cloud.mean() < 0.6
    assert not cloud[0].any() and not cloud[-1].any() and not cloud[:, 0].any() and not cloud[:, -1].any()
    # Lit and self-shadowed: both brighter and darker parts than the mean.
    assert np.percentile(lum[cloud], 95) - np.percentile(lum[cloud], 5) > 0.1


def test_quick_look_turns_a_level_set_into_fog(cli, tmp_path, shared_data):
    out = tmp_path / "ls.exr"
    r = cli("render", str(shared_data / "vdb" / "gaffer_ls_sphere.vdb"), "-o", str(out), "--quiet",
            "--set", "camera.width=64", "--set", "camera.height=36")
    assert r.returncode == 0, r.stderr
    assert "is a level set: rendered as fog" in r.stderr
    a = read(out)
    assert plane(a, "A").max() > 0.99


@pytest.mark.parametrize("args, want", [
    (["gaffer_points.vdb"], ["gaffer_points.vdb", "no float grid", "'points' (ptdataidx32, point)"]),
    (["oiio_sphere.vdb", "--grid", "temperature"], ["oiio_sphere.vdb", "'temperature'", "float grids: 'density'"]),
])
def test_quick_look_says_why_it_cannot(cli, tmp_path, shared_data, args, want):
    r = cli("render", str(shared_data / "vdb" / args[0]), *args[1:], "--png", str(tmp_path / "x.png"))
    assert r.returncode == 2
    msg = error_line(r)
    for w in want:
        assert w in msg, msg
    assert not (tmp_path / "x.png").exists()


def test_layer_template_names_the_passes(cli, tmp_path, blob_vdb):
    """<output layer_template="C_{light}">: the passes are C_key.R ... in the
    flat and the deep EXR, still summing to the beauty; a template that
    makes a bad layer name is one line."""
    xml = write_settings(tmp_path, blob_vdb, settings={"half": "false", "deep_per_light": "true"},
                         output={"exr": "out/c.exr", "deep": "out/c_deep.exr", "layer_template": "C_{light}"})
    r = cli("render", xml)
    assert r.returncode == 0, r.stderr
    img = read(tmp_path / "out" / "c.exr")
    assert {"C_key.R", "C_fill.B"} <= set(img.channels) and "key.R" not in img.channels
    a = img.array
    passes = sum(plane(img, f"C_{n}.R") for n in ("key", "fill"))
    np.testing.assert_allclose(passes, plane(img, "R"), atol=1e-5)
    from cumulo import comp
    deep = comp.read_deep(str(tmp_path / "out" / "c_deep.exr"))
    assert "C_key.R" in deep.channels
    assert a.shape[2] == len(img.channels)
    for bad, why in (("{light}.x", "use letters, digits and '_'"), ("C_", "exactly once"),
                     ("{light}{light}", "exactly once")):
        e = error_line(cli("render", xml, "--set", f"output.layer_template={bad}"))
        assert "layer_template" in e and why in e, e
