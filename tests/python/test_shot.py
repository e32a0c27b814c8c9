"""Shots (cumulo.shot, ``cumulo shot``): frame ranges, output patterns,
per-frame scenes, resuming (skips complete frames, redoes missing and cut
ones), DSM reuse across frames, local worker processes, a run killed with
SIGKILL and finished by a rerun, and every bad input (exit 2, one line)."""
from __future__ import annotations

import dataclasses
import math
import os
import signal
import statistics
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import cumulo
from cumulo import _core, _imageio, io, jobs
from cumulo import render as rn
from cumulo import shot as sh

from conftest import communicate_or_explain, error_line, popen_cli

W, H = 48, 32


# ---- fixtures -------------------------------------------------------------------

def blob(n=24, sigma=4.0) -> np.ndarray:
    idx = np.indices((n, n, n), dtype=np.float64) - (n - 1) / 2
    a = np.exp(-(idx ** 2).sum(axis=0) / (2 * sigma ** 2)).astype(np.float32)
    a[a < 1e-3] = 0.0
    return a


@pytest.fixture(scope="module")
def blob_vdb(tmp_path_factory) -> Path:
    """A 24³ Gaussian blob (voxel 0.1, world ±1.2) as grid 'density'."""
    path = tmp_path_factory.mktemp("vol") / "blob.vdb"
    io.write_vdb(path, {"density": io.dense_to_grid(blob(), voxel_size=0.1, origin=(-12, -12, -12))})
    return path


def make_scene(vdb, width=W, height=H, res=32, step=1.0, lights=2) -> rn.Scene:
    ls = [rn.Light("key", direction=(-0.5, -1.0, -0.3), resolution=(res, res, res)),
          rn.Light("fill", type="spot", position=(4, 1, 4), direction=(-4, -1, -4), cone=25,
                   color=(0.5, 0.6, 1.0), resolution=(res, res, res))][:lights]
    return rn.Scene(volume=str(vdb), camera=rn.Camera(position=(0, 0.3, 6), aim=(0, 0, 0), fov=35,
                                                      width=width, height=height),
                    lights=ls, settings=rn.RenderSettings(K=4.0, step=step, **rn.THESIS_LOOK))


def orbit(scene: rn.Scene, frame: int) -> None:
    """The per-frame function of these tests: the camera circles the blob."""
    a = math.radians(20 * frame)
    scene.camera.position = (6 * math.sin(a), 0.3, 6 * math.cos(a))


def read(path) -> "_core.Image":
    return _imageio.read_image(str(path))


def valid(shot: sh.Shot, frame: int) -> bool:
    s = shot.scene_for(frame)
    return sh.outputs_complete(shot.outputs_for(frame), s.camera.width, s.camera.height)[0]


def temporaries(folder) -> list:
    return sorted(n for n in os.listdir(folder) if ".tmp" in n)


# ---- frame ranges and patterns -------------------------------------------------------

@pytest.mark.parametrize("text,frames", [
    ("1-48", list(range(1, 49))),
    ("1-48x2", list(range(1, 49, 2))),
    ("7", [7]),
    ("1-10,20,30-40x5", list(range(1, 11)) + [20, 30, 35, 40]),
    ("5,3,3,1-2", [1, 2, 3, 5]),
    (" 1 - 3 , 9 ", [1, 2, 3, 9]),
    ("-2-1", [-2, -1, 0, 1]),
    ("4-4", [4]),
    ("1-6x4", [1, 5]),
])
def test_parse_frames(text, frames):
    assert sh.parse_frames(text) == frames


def test_parse_frames_accepts_numbers():
    assert sh.parse_frames(3) == [3]
    assert sh.parse_frames([5, 1, 5, 2]) == [1, 2, 5]
    assert sh.parse_frames(range(1, 4)) == [1, 2, 3]


@pytest.mark.parametrize("text,why", [
    ("1-x", "is not N, A-B or A-BxSTEP"),
    ("", "no frames"),
    ("1,,3", "empty item"),
    ("1-10,", "empty item"),
    ("10-1", "ends before it starts"),
    ("1-10x0", "step 0"),
    ("1-10x", "is not N"),
    ("a", "is not N"),
    ("1.5", "is not N"),
    ("1-99999999", "outside"),
])
def test_parse_frames_errors_name_the_text(text, why):
    with pytest.raises(cumulo.InputError) as e:
        sh.parse_frames(text)
    assert str(e.value).startswith(f"bad frame range '{text}': ")
    assert why in str(e.value)


def test_format_frames_round_trips():
    for text in ("1-48", "1-48x2", "7", "1-10,20,30-40x5", "1,3", "1-2,9"):
        fs = sh.parse_frames(text)
        assert sh.parse_frames(sh.format_frames(fs)) == fs
    assert sh.format_frames([1, 2, 3, 5, 7, 9]) == "1-3,5-9x2"


def test_frame_file_patterns():
    assert sh.frame_file("out/shot01.####.exr", 7) == "out/shot01.0007.exr"
    assert sh.frame_file("out/shot01.#.exr", 123) == "out/shot01.123.exr"
    assert sh.frame_file("out/shot01.%04d.exr", 7) == "out/shot01.0007.exr"
    assert sh.frame_file("out/shot01.%d.exr", 7) == "out/shot01.7.exr"
    assert sh.frame_file("out/a.##.b.####.exr", 3) == "out/a.03.b.####.exr"   # the first token only
    assert sh.frame_file("out/still.exr", 3) == "out/still.exr"
    assert sh.has_frame_token("a.%03d.png") and sh.has_frame_token("a.#.png")
    assert not sh.has_frame_token("a.png") and not sh.has_frame_token(None)


def test_pattern_errors(blob_vdb, tmp_path):
    scene = make_scene(blob_vdb)
    with pytest.raises(cumulo.InputError, match=r"still\.exr: the output has no frame token .* 6 frames"):
        sh.Shot(scene, frames="1-6", exr=tmp_path / "still.exr")
    # one frame needs no token
    assert sh.Shot(scene, frames="3", exr=tmp_path / "still.exr").outputs_for(3)["exr"] == str(tmp_path / "still.exr")
    with pytest.raises(cumulo.InputError, match=r"must end in \.png"):
        sh.Shot(scene, frames="1-2", png=tmp_path / "a.####.exr")
    with pytest.raises(cumulo.InputError, match="no output"):
        sh.Shot(scene, frames="1-2")
    with pytest.raises(cumulo.InputError, match="file name, not the folder"):
        sh.Shot(scene, frames="1-2", exr=tmp_path / "f####" / "a.####.exr")
    # rendering more frames than a token-less shot was made for
    single = sh.Shot(scene, frames="1", exr=tmp_path / "still.exr")
    with pytest.raises(cumulo.InputError, match="no frame token"):
        sh.render_shot(single, frames="1-3")
    assert not (tmp_path / "still.exr").exists()


# ---- per-frame scenes ---------------------------------------------------------------------

class FakeTrack:
    """Duck-typed like cumulo.tracks.Track: .camera / .light per frame."""

    def camera(self, frame, base):
        return dataclasses.replace(base, position=(0.0, 0.3, 5.0 + 0.1 * frame))

    def light(self, frame, base):
        return dataclasses.replace(base, direction=(-0.5, -1.0, -0.3 - 0.05 * frame))


def test_scene_for_copies_sets_frame_and_applies_tracks_then_per_frame(blob_vdb, tmp_path):
    scene = make_scene(blob_vdb)
    seen = []

    def per_frame(s, f):
        seen.append((f, s.settings.frame, s.camera.position))
        s.settings.K = float(f)
    shot = sh.Shot(scene, frames="1-5", exr=tmp_path / "a.####.exr", per_frame=per_frame,
                   camera_track=FakeTrack(), light_tracks={"key": FakeTrack()})
    s4 = shot.scene_for(4)
    assert s4.settings.frame == 4 and s4.settings.K == 4.0
    assert seen == [(4, 4, (0.0, 0.3, 5.4))]                     # per_frame sees the tracked camera
    assert s4.camera.position == (0.0, 0.3, 5.4)
    assert s4.lights[0].direction == (-0.5, -1.0, -0.5)
    assert s4.lights[1].direction == (-4, -1, -4)                 # no track: unchanged
    assert s4.exr == str(tmp_path / "a.0004.exr")
    assert s4.settings.dsm_cache == str(tmp_path / ".dsm_cache")  # shared, next to the outputs
    # the shot's own scene is untouched, and so is the caller's
    assert shot.scene.settings.frame == 1 and shot.scene.settings.K == 4.0
    assert scene.camera.position == (0, 0.3, 6) and scene.settings.dsm_cache is None
    # a per_frame returning a new scene
    other = sh.Shot(scene, frames="1-2", exr=tmp_path / "b.####.exr",
                    per_frame=lambda s, f: dataclasses.replace(s, grid="density"))
    assert other.scene_for(2).settings.frame == 2
    with pytest.raises(cumulo.InputError, match="light track for 'rim'"):
        sh.Shot(scene, frames="1-2", exr=tmp_path / "a.####.exr", light_tracks={"rim": FakeTrack()})
    bad = sh.Shot(scene, frames="1-2", exr=tmp_path / "c.####.exr", per_frame=lambda s, f: 3)
    with pytest.raises(cumulo.InputError, match="per_frame returned int"):
        bad.scene_for(1)

    def broken(s, f):
        return 1 / (f - 2)
    bad = sh.Shot(scene, frames="1-2", exr=tmp_path / "c.####.exr", per_frame=broken)
    with pytest.raises(cumulo.InputError, match=r"frame 2: per_frame: .*test_shot\.py:\d+: ZeroDivisionError"):
        bad.scene_for(2)
    nocache = scene
    nocache.settings.dsm_cache = str(tmp_path / "cache")
    inherited = sh.Shot(nocache, frames="1", exr=tmp_path / "x.exr").scene_for(1).settings.dsm_cache
    assert inherited == str(tmp_path / "cache")
    assert sh.Shot(nocache, frames="1", exr=tmp_path / "x.exr", dsm_cache=False).scene_for(1).settings.dsm_cache is None
    nocache.settings.dsm_cache = None


def test_scene_for_with_a_real_track(blob_vdb, tmp_path):
    tracks = pytest.importorskip("cumulo.tracks")
    track = tracks.Track.from_keys([1, 5], position=[(0, 0.3, 6), (0, 0.3, 4)], aim=[(0, 0, 0), (0, 0, 0)])
    shot = sh.Shot(make_scene(blob_vdb), exr=tmp_path / "a.####.exr", camera_track=track)
    assert shot.frames == [1, 2, 3, 4, 5]                         # the track's range
    assert shot.scene_for(3).camera.position == pytest.approx((0, 0.3, 5))


# ---- rendering and resuming -------------------------------------------------------------------

def test_shot_renders_resumes_and_redoes_missing_and_cut_frames(blob_vdb, tmp_path):
    shot = sh.Shot(make_scene(blob_vdb), frames="1-6", exr=tmp_path / "out" / "s.####.exr",
                   png=tmp_path / "out" / "s.%04d.png", per_frame=orbit)
    calls = []
    rep = sh.render_shot(shot, progress=lambda d, t, r: calls.append((d, t, r.frame, r.status)))
    assert rep.rendered == [1, 2, 3, 4, 5, 6] and rep.skipped == [] and rep.failed == {} and rep.ok
    assert [c[:2] for c in calls] == [(i, 6) for i in range(1, 7)]
    out = tmp_path / "out"
    arrays = []
    for f in range(1, 7):
        img = read(out / f"s.{f:04d}.exr")
        assert (img.width, img.height) == (W, H)
        assert {"R", "G", "B", "A", "key.R", "fill.B", "Z"} <= set(img.channels)
        assert (out / f"s.{f:04d}.png").is_file()
        arrays.append(img.array.copy())
    for a, b in zip(arrays, arrays[1:]):
        assert np.abs(a - b).max() > 1e-3                         # the camera moved
    assert temporaries(out) == []
    mtimes = {p: p.stat().st_mtime_ns for p in out.glob("s.*")}

    again = sh.render_shot(shot)
    assert again.skipped == [1, 2, 3, 4, 5, 6] and again.rendered == []
    assert "6 skipped" in again.summary() and "0 rendered" in again.summary()
    assert {p: p.stat().st_mtime_ns for p in out.glob("s.*")} == mtimes   # nothing rewritten

    (out / "s.0002.exr").unlink()
    png5 = out / "s.0005.png"
    png5.write_bytes(png5.read_bytes()[: png5.stat().st_size // 2])
    exr3 = out / "s.0003.exr"                                     # cut near the end
    exr3.write_bytes(exr3.read_bytes()[:-40])
    assert not valid(shot, 2) and not valid(shot, 3) and not valid(shot, 5)
    third = sh.render_shot(shot)
    assert third.rendered == [2, 3, 5] and third.skipped == [1, 4, 6]
    for f in range(1, 7):
        assert valid(shot, f)
    np.testing.assert_array_equal(read(out / "s.0002.exr").array, arrays[1])   # deterministic per frame

    # a frame of the wrong size is not complete either
    small = sh.Shot(make_scene(blob_vdb, width=40), frames="1-6", exr=out / "s.####.exr", per_frame=orbit)
    assert sh.render_shot(small, frames="4").rendered == [4]
    assert read(out / "s.0004.exr").width == 40
    # --force renders complete frames again
    forced = sh.render_shot(shot, frames="1-2", force=True)
    assert forced.rendered == [1, 2]


def test_force_goes_by_the_file_systems_clock_not_the_submitters(blob_vdb, tmp_path, monkeypatch):
    """On a farm the file server stamps the outputs and the submitting
    machine's clock may be off: --force redoes every frame even when this
    process's clock runs an hour behind (or ahead of) the files'."""
    shot = sh.Shot(make_scene(blob_vdb, width=32), frames="1-2", exr=tmp_path / "f.####.exr")
    assert sh.render_shot(shot).rendered == [1, 2]
    real = time.time
    for skew in (-3600.0, 3600.0):
        monkeypatch.setattr(time, "time", lambda: real() + skew)
        before = {f: (tmp_path / f"f.000{f}.exr").stat().st_mtime_ns for f in (1, 2)}
        forced = sh.render_shot(shot, force=True)
        assert forced.rendered == [1, 2], (skew, forced.summary())
        assert all((tmp_path / f"f.000{f}.exr").stat().st_mtime_ns > before[f] for f in (1, 2))
        # A retried task of the same run finds its frame written and keeps it.
        outs = shot.outputs_for(1)
        began = jobs.folder_clock(str(tmp_path)) - 60.0
        job = jobs.FrameJob(1, shot.scene_for(1), outs, 32, shot.scene.camera.height,
                            newer_than={p: began for p in outs.values()})
        assert jobs.run_job(job).status == "skipped"
    monkeypatch.setattr(time, "time", real)


def test_dsm_cache_is_shared_so_maps_are_built_once_per_shot(blob_vdb, tmp_path):
    shot = sh.Shot(make_scene(blob_vdb, res=96), frames="1-5", exr=tmp_path / "a.####.exr", per_frame=orbit)
    rep = sh.render_shot(shot)
    assert rep.rendered == [1, 2, 3, 4, 5]
    logs = {f: rep.results[f].log for f in rep.rendered}
    for light in ("key", "fill"):
        assert any(f"light '{light}'" in l and "built" in l for l in logs[1])
        for f in range(2, 6):
            lines = [l for l in logs[f] if l.startswith(f"light '{light}'")]
            assert len(lines) == 1 and "read from cache" in lines[0], (f, lines)
    assert len(list((tmp_path / ".dsm_cache").glob("dsm_*.vdb"))) == 2
    first = rep.results[1].seconds
    later = statistics.median(rep.results[f].seconds for f in range(2, 6))
    print(f"\nDSM reuse (2 lights, 96³ frustum DSMs, {W}x{H}): first frame {first:.3f} s, "
          f"later frames {later:.3f} s (median), speed-up x{first / later:.2f}")
    # a light that moves every frame gets a new map every frame
    moving = sh.Shot(make_scene(blob_vdb, lights=1), frames="1-3", exr=tmp_path / "m.####.exr",
                     light_tracks={"key": FakeTrack()})
    rep = sh.render_shot(moving)
    assert all("built" in rep.results[f].log[0] for f in (1, 2, 3))
    # dsm_cache=False: no cache at all
    nocache = sh.Shot(make_scene(blob_vdb, lights=1), frames="1-2", exr=tmp_path / "n.####.exr",
                      dsm_cache=False)
    assert nocache.scene_for(1).settings.dsm_cache is None


def test_gobo_sequence_takes_the_frame_and_a_missing_frame_is_refused_first(blob_vdb, tmp_path):
    from PIL import Image
    gobos = tmp_path / "gobo"
    gobos.mkdir()
    for f in (1, 2):
        a = np.full((16, 16, 4), 255, np.uint8)
        a[:, (f - 1) * 8:f * 8, 3] = 0                             # frame 1 blocks the left, 2 the right
        Image.fromarray(a, "RGBA").save(gobos / f"fish.{f:04d}.png")
    scene = make_scene(blob_vdb, lights=1)
    scene.lights[0].gobo = str(gobos / "fish.####.png")
    out = tmp_path / "out"
    shot = sh.Shot(scene, frames="1-3", exr=out / "g.####.exr")
    with pytest.raises(cumulo.IoError) as e:
        sh.render_shot(shot)
    msg = str(e.value)
    assert "frame 3" in msg and "light 'key' gobo" in msg and "fish.0003.png" in msg
    assert not out.exists() or not list(out.glob("g.*"))          # refused before any frame
    rep = sh.render_shot(shot, frames="1-2")
    assert rep.rendered == [1, 2]
    a1, a2 = read(out / "g.0001.exr").array, read(out / "g.0002.exr").array
    assert np.abs(a1 - a2).max() > 1e-3                            # each frame its own gobo
    # The same sequence named with printf's token (the grammar of outputs) gives the same frames.
    scene.lights[0].gobo = str(gobos / "fish.%04d.png")
    printf = sh.Shot(scene, frames="1-2", exr=out / "p.%04d.exr")
    assert sh.render_shot(printf).rendered == [1, 2]
    for f, a in ((1, a1), (2, a2)):
        assert np.array_equal(read(out / f"p.{f:04d}.exr").array, a)


def test_an_environment_map_sequence_takes_the_frame_and_its_dsms_are_reused(blob_vdb, tmp_path):
    from cumulo import _core
    maps = tmp_path / "sky"
    maps.mkdir()
    for f in (1, 2):
        rgb = np.full((16, 32, 3), 0.2 * f, np.float32)          # frame 2's sky twice as bright
        o = _core.ExrOptions()
        o.half = False
        _core.write_exr(str(maps / f"sky.{f:04d}.exr"), _core.Image(rgb, ["R", "G", "B"]), o)
    scene = make_scene(blob_vdb, lights=1)
    scene.lights = [rn.Light("sky", type="environment", map="sky/sky.####.exr", samples=4, resolution=(32, 32, 32))]
    shot = sh.Shot(scene, frames="1-3", exr=tmp_path / "out" / "e.####.exr", base=str(tmp_path))
    with pytest.raises(cumulo.IoError, match=r"frame 3: light 'sky' map: .*sky.0003.exr: no such file"):
        sh.render_shot(shot)
    rep = sh.render_shot(shot, frames="1-2")
    assert rep.rendered == [1, 2]
    a1, a2 = read(tmp_path / "out" / "e.0001.exr").array, read(tmp_path / "out" / "e.0002.exr").array
    lit = a1[..., 0] > 1e-3
    np.testing.assert_allclose(a2[..., 0][lit], 2 * a1[..., 0][lit], rtol=2e-3)   # its own map per frame
    # A uniform map's regions do not move with its brightness: frame 2 reads frame 1's maps.
    assert "(4 read from cache)" in "\n".join(rep.results[2].log)


def test_in_memory_grid_volume_renders_locally_but_not_in_workers(tmp_path):
    g = io.dense_to_grid(blob(), voxel_size=0.1, origin=(-12, -12, -12))
    scene = make_scene("unused", lights=1)
    scene.volume = g
    shot = sh.Shot(scene, frames="1-2", exr=tmp_path / "a.####.exr", per_frame=orbit)
    assert shot.scene_for(1).volume is g                            # shared, not copied
    assert sh.render_shot(shot).rendered == [1, 2]
    with pytest.raises(cumulo.InputError, match="in-memory Grid"):
        sh.render_shot(shot, workers=2, force=True)


def test_two_local_workers_give_the_same_frames(blob_vdb, tmp_path):
    scene = make_scene(blob_vdb)
    one = sh.Shot(scene, frames="1-4", exr=tmp_path / "one" / "a.####.exr", per_frame=orbit)
    two = sh.Shot(scene, frames="1-4", exr=tmp_path / "two" / "a.####.exr", per_frame=orbit)
    r1 = sh.render_shot(one)
    r2 = sh.render_shot(two, workers=2, journal=tmp_path / "journal.txt")
    assert r1.rendered == r2.rendered == [1, 2, 3, 4]
    me = f":{os.getpid()}"
    assert r2.results[1].worker.endswith(me)     # frame 1 here, with all threads, filling the DSM cache
    assert all(r2.results[f].worker and not r2.results[f].worker.endswith(me) for f in (2, 3, 4))
    for f in range(1, 5):
        np.testing.assert_array_equal(read(tmp_path / "one" / f"a.{f:04d}.exr").array,
                                      read(tmp_path / "two" / f"a.{f:04d}.exr").array)
    lines = (tmp_path / "journal.txt").read_text().splitlines()
    assert sorted(int(l.split("\t")[0]) for l in lines) == [1, 2, 3, 4]
    assert sh.render_shot(two, workers=2).skipped == [1, 2, 3, 4]
    with pytest.raises(cumulo.InputError, match="workers must be >= 1"):
        sh.render_shot(two, workers=0)


def test_clean_temporaries_removes_only_dead_writers(tmp_path):
    target = tmp_path / "a.0001.exr"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True).stdout.strip()
    stale = tmp_path / f".a.0001.exr.tmp{dead}_0"
    live = tmp_path / f".a.0001.exr.tmp{os.getpid()}_3"
    other = tmp_path / f".a.0002.exr.tmp{dead}_0"
    for p in (stale, live, other):
        p.write_bytes(b"half a frame")
    assert sh.clean_temporaries(str(target)) == [str(stale)]
    assert not stale.exists() and live.exists() and other.exists()


# ---- shot scripts -----------------------------------------------------------------------------

SCRIPT = '''\
import math
import cumulo
from cumulo.render import Scene, Camera, Light, RenderSettings
from cumulo.shot import Shot

def orbit(scene, frame):
    a = math.radians(20 * frame)
    scene.camera.position = (6 * math.sin(a), 0.3, 6 * math.cos(a))

scene = Scene(volume={vdb!r},
              camera=Camera(position=(0, 0.3, 6), fov=35, width={w}, height={h}),
              lights=[Light("key", direction=(-0.5, -1, -0.3), resolution=(32, 32, 32))],
              settings=RenderSettings(K=4, step={step}, multiple_scattering="none", phase="isotropic"))
{define}
'''


def write_script(folder: Path, vdb, define="shot = Shot(scene, frames='1-4', exr='out/s.####.exr', "
                 "png='out/s.####.png', per_frame=orbit)", w=W, h=H, step=1.0, name="shot.py") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / name
    p.write_text(SCRIPT.format(vdb=str(vdb), w=w, h=h, step=step, define=define))
    return p


def test_load_shot_script_shot_or_make_shot(blob_vdb, tmp_path):
    p = write_script(tmp_path / "a", blob_vdb)
    shot = sh.load_shot_script(p)
    assert shot.frames == [1, 2, 3, 4]
    assert shot.patterns["exr"] == str(tmp_path / "a" / "out" / "s.####.exr")   # relative to the script
    assert shot.scene_for(2).camera.position == pytest.approx((6 * math.sin(math.radians(40)), 0.3,
                                                              6 * math.cos(math.radians(40))))
    p = write_script(tmp_path / "b", blob_vdb, define="def make_shot():\n"
                     "    return Shot(scene, frames='2-3', exr='o/x.%03d.exr')")
    assert sh.load_shot_script(p).outputs_for(2)["exr"] == str(tmp_path / "b" / "o" / "x.002.exr")
    p = write_script(tmp_path / "c", blob_vdb, define="nothing = 1")
    with pytest.raises(cumulo.InputError, match="defines no shot"):
        sh.load_shot_script(p)
    p = write_script(tmp_path / "d", blob_vdb, define="x = 1\nraise ValueError('boom')")
    with pytest.raises(cumulo.InputError, match=r"shot\.py:15: ValueError: boom"):
        sh.load_shot_script(p)
    p = write_script(tmp_path / "e", blob_vdb, define="shot = Shot(scene, frames='1-x', exr='a.####.exr')")
    with pytest.raises(cumulo.InputError, match=r"shot\.py: bad frame range '1-x'"):
        sh.load_shot_script(p)
    p = write_script(tmp_path / "f", blob_vdb, define="shot = (")
    with pytest.raises(cumulo.ParseError, match=r"shot\.py:\d+"):
        sh.load_shot_script(p)
    with pytest.raises(cumulo.IoError, match="no such file"):
        sh.load_shot_script(tmp_path / "missing.py")


# ---- the CLI ----------------------------------------------------------------------------------

def test_cli_shot_renders_and_resumes(cli, blob_vdb, tmp_path):
    p = write_script(tmp_path, blob_vdb)
    r = cli("shot", p)
    assert r.returncode == 0, r.stderr
    assert "4 frames: 4 rendered, 0 skipped, 0 failed" in r.stdout
    assert "frame 3: rendered" in r.stdout
    assert all((tmp_path / "out" / f"s.{f:04d}.exr").is_file() for f in range(1, 5))
    r = cli("shot", p, "--frames", "1-6", "--workers", "2")
    assert r.returncode == 0, r.stderr
    assert "6 frames: 2 rendered, 4 skipped, 0 failed" in r.stdout
    r = cli("shot", p, "--frames", "2", "--force", "--quiet")
    assert r.returncode == 0 and "1 frame: 1 rendered" in r.stdout


def test_cli_shot_from_settings_xml(cli, blob_vdb, tmp_path):
    xml = tmp_path / "cloud.xml"
    xml.write_text(textwrap.dedent(f"""\
        <render>
          <volume file="{blob_vdb}"/>
          <settings K="4"/>
          <camera position="0 0.3 6" aim="0 0 0" fov="35" width="{W}" height="{H}"/>
          <light name="key" type="distant" direction="-0.5 -1 -0.3" resolution="32 32 32"/>
          <output exr="out/still.exr"/>
        </render>
        """))
    r = cli("shot", xml, "--frames", "1-3", "--exr", "frames/c.####.exr", "--png", "frames/c.####.png",
            "--set", "camera.width=40", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "3 rendered" in r.stdout
    assert read(tmp_path / "frames" / "c.0003.exr").width == 40
    assert (tmp_path / "frames" / "c.0001.png").is_file()
    # one frame into the settings' own (token-less) output
    r = cli("shot", xml, "--quiet", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out" / "still.exr").is_file()


def test_cli_shot_bad_input_is_one_line_exit_2(cli, blob_vdb, tmp_path):
    p = write_script(tmp_path, blob_vdb)
    line = error_line(cli("shot", p, "--frames", "1-x"))
    assert "bad frame range '1-x'" in line
    line = error_line(cli("shot", p, "--exr", "out/still.exr"))
    assert "still.exr: the output has no frame token" in line and "4 frames" in line
    line = error_line(cli("shot", p, "--workers", "0"))
    assert "workers must be >= 1, got 0" in line                  # render_shot's own check
    line = error_line(cli("shot", p, "--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"))
    assert "not both" in line
    line = error_line(cli("shot", tmp_path / "nope.py"))
    assert "nope.py: no such file" in line
    bad = write_script(tmp_path / "bad", blob_vdb, define="shot = Shot(scene, frames='1-2', exr='a.####.exr')\n"
                       "undefined_name")
    line = error_line(cli("shot", bad))
    assert "shot.py:15: NameError" in line
    assert not (tmp_path / "out").exists()


def test_cli_shot_missing_gobo_frame_exit_2_names_the_file(cli, blob_vdb, tmp_path):
    from PIL import Image
    Image.fromarray(np.full((8, 8, 4), 200, np.uint8), "RGBA").save(tmp_path / "fish.0001.png")
    define = ("scene.lights[0].gobo = 'fish.####.png'\n"
              "shot = Shot(scene, frames='1-2', exr='out/g.####.exr')")
    p = write_script(tmp_path, blob_vdb, define=define)
    line = error_line(cli("shot", p))
    assert "light 'key' gobo" in line and "fish.0002.png" in line and "no such file" in line
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").glob("g.*"))
    r = cli("shot", p, "--frames", "1")
    assert r.returncode == 0, r.stderr


# ---- killed mid-sequence -------------------------------------------------------------------------

def test_sigkill_mid_sequence_loses_only_the_frame_in_flight(blob_vdb, tmp_path):
    """The issue's requirement: SIGKILL a `cumulo shot` run after a few frames;
    every frame file that exists is whole, temporary files are not frames,
    and a rerun renders exactly the frames that were not finished."""
    n = 8
    define = f"shot = Shot(scene, frames='1-{n}', exr='out/k.####.exr', png='out/k.####.png', per_frame=orbit)"
    p = write_script(tmp_path, blob_vdb, define=define, w=240, h=160, step=0.25)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "cumulo", "shot", str(p), "--quiet",
                             "--journal", str(tmp_path / "journal.txt")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    done = []
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            done = sorted(out.glob("k.*.png")) if out.is_dir() else []
            if len(done) >= 2:
                break
            time.sleep(0.005)
        assert proc.poll() is None, f"the shot ended before it could be killed: {proc.stderr.read()}"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    shot = sh.load_shot_script(p)
    frame_files = sorted(q.name for q in out.iterdir() if q.name.startswith("k."))
    leftovers = temporaries(out)
    for name in frame_files:                       # every file under a frame's name is whole
        img = read(out / name)
        assert (img.width, img.height) == (240, 160), name
    complete = [f for f in range(1, n + 1) if valid(shot, f)]
    assert 2 <= len(complete) < n, complete
    assert complete == list(range(1, len(complete) + 1))          # in order, none lost
    journal = [int(l.split("\t")[0]) for l in (tmp_path / "journal.txt").read_text().splitlines()]
    assert journal in (complete, complete[:-1])     # killed between the last rename and its journal line
    print(f"\nkilled after {len(complete)} complete frames; {len(frame_files)} frame files, "
          f"temporaries left: {leftovers}")

    missing = [f for f in range(1, n + 1) if f not in complete]
    # What a kill during a write leaves (the kill above usually lands in a
    # render): the killed writer's half-written temporary beside a frame.
    half = out / f".k.{missing[0]:04d}.exr.tmp{proc.pid}_7"
    half.write_bytes((out / f"k.{complete[0]:04d}.exr").read_bytes()[:500])
    assert not valid(shot, missing[0])
    rep = sh.render_shot(shot, journal=tmp_path / "journal.txt")
    assert rep.rendered == missing and rep.skipped == complete and not rep.failed
    assert all(valid(shot, f) for f in range(1, n + 1))
    assert temporaries(out) == []                                  # the killed writer's are cleaned
    journal = [int(l.split("\t")[0]) for l in (tmp_path / "journal.txt").read_text().splitlines()]
    assert sorted(journal) in (list(range(1, n + 1)), [f for f in range(1, n + 1) if f != complete[-1]])
    assert rep.rendered == sorted(journal)[-len(missing):]         # each frame written exactly once


def test_sigterm_ends_a_shot_with_workers_cleanly_and_a_rerun_resumes(blob_vdb, tmp_path):
    """SIGTERM (what a queue manager sends) to `cumulo shot --workers 2`
    while frames render: exit 143 with one line, the workers stopped, no
    temporary file left, every frame file whole; the same command again
    renders only what is missing."""
    n = 6
    define = f"shot = Shot(scene, frames='1-{n}', exr='out/t.####.exr', per_frame=orbit)"
    p = write_script(tmp_path, blob_vdb, define=define, w=320, h=200, step=0.1)
    out = tmp_path / "out"
    proc = popen_cli("shot", p, "--workers", "2")
    try:
        lines = []
        while not any(": rendered in" in line for line in lines):
            line = proc.stdout.readline()
            assert line, (lines, proc.stderr.read())
            lines.append(line)
        assert proc.poll() is None, "the shot ended before SIGTERM"
        proc.send_signal(signal.SIGTERM)
        t0 = time.monotonic()
        _, err = communicate_or_explain(proc, timeout=60)
        stopped_in = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, (proc.returncode, err)
    assert "terminated (SIGTERM) after rendering" in err and "Traceback" not in err, err
    assert stopped_in < 10.0, stopped_in
    assert temporaries(out) == []
    shot = sh.load_shot_script(p)
    complete = [f for f in range(1, n + 1) if valid(shot, f)]
    assert 1 <= len(complete) < n, complete
    for q in out.glob("t.*.exr"):
        assert (read(q).width, read(q).height) == (320, 200), q.name
    rep = sh.render_shot(shot)
    assert rep.skipped == complete and sorted(rep.rendered + rep.skipped) == list(range(1, n + 1))
