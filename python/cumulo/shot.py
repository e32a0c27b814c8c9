"""Shots: a scene rendered over a frame range to numbered files (docs/shots.md).

A :class:`Shot` is a scene (a :class:`cumulo.render.Scene` or a render
settings XML) plus what changes per frame: camera and light tracks
(:mod:`cumulo.tracks`) and a ``per_frame(scene, frame)`` function::

    def orbit(scene, frame):
        a = math.radians(3 * frame)
        scene.camera.position = (24 * math.sin(a), 3.5, 24 * math.cos(a))

    shot = cumulo.shot.Shot("cloud.xml", frames="1-48", exr="out/shot01.####.exr",
                            png="out/shot01.####.png", per_frame=orbit)
    report = cumulo.shot.render_shot(shot, workers=2)

:func:`render_shot` is resumable: every file is written under a temporary
name and renamed when complete, and a frame whose outputs all exist and read
back whole (at the camera's size) is skipped, so a run that was killed is
finished by running it again — nothing is lost but the frames in flight.
Frames share one DSM cache folder, so maps that do not change are built once
per shot. ``workers=N`` renders N frames at once in local processes;
``scheduler="tcp://HOST:8786"`` sends one task per frame to a Dask cluster
(:mod:`cumulo.farm`).
"""
from __future__ import annotations

import copy
import dataclasses
import os
import runpy
import sys
import time
import traceback
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Union

from . import _core
from . import render as rn
from ._core import Error, Grid, InputError, IoError, ParseError
from .executors import run_local
from .frames import MAX_FRAME, FrameSpec, check_pattern, format_frames, frame_file, has_frame_token, parse_frames
from .jobs import FrameJob, FrameResult, clean_temporaries, cpu_count, folder_clock, outputs_complete, run_job

__all__ = ["parse_frames", "format_frames", "has_frame_token", "frame_file", "Shot", "ShotReport",
           "FrameResult", "render_shot", "load_shot_script", "load_shot", "outputs_complete",
           "MAX_FRAME"]

PathLike = Union[str, os.PathLike]

# ---- the shot ---------------------------------------------------------------------

PerFrame = Callable[[rn.Scene, int], Optional[rn.Scene]]


def _abs(base: str, p: Optional[PathLike]) -> Optional[str]:
    if p is None:
        return None
    p = os.fspath(p)
    return os.path.normpath(p if os.path.isabs(p) else os.path.join(base, p))


def _copy_scene(scene: rn.Scene) -> rn.Scene:
    """A deep copy; an in-memory Grid volume is shared, not copied."""
    memo = {}
    if isinstance(scene.volume, Grid):
        memo[id(scene.volume)] = scene.volume
    return copy.deepcopy(scene, memo)


class Shot:
    """A scene over a frame range with numbered outputs.

    ``scene``: a :class:`cumulo.render.Scene` or the path of a render settings
    XML. ``frames``: see :func:`parse_frames` (default: the camera track's
    range, else ``settings.frame``). ``exr``/``png``/``deep``: output
    patterns (default: the scene's outputs); ``out/shot01.####.exr`` or
    ``%04d``. ``per_frame(scene, frame)`` gets each frame's copy of the scene
    (after the tracks) and changes it in place or returns a new one.
    ``camera_track`` / ``light_tracks={light name: track}``: objects with
    ``.camera(frame, base_camera)`` / ``.light(frame, base_light)`` (a
    :class:`cumulo.tracks.Track`). ``dsm_cache``: the folder the frames
    share; default the scene's, else ``<first output folder>/.dsm_cache``;
    ``False`` for none. ``overrides``: ``--set`` style assignments applied to
    the scene. Relative paths are relative to ``base`` (default: the current
    folder; a shot script's folder for :func:`load_shot_script`).
    """

    def __init__(self, scene: Union[rn.Scene, PathLike], frames: FrameSpec = None, *,
                 exr: Optional[PathLike] = None, png: Optional[PathLike] = None, deep: Optional[PathLike] = None,
                 per_frame: Optional[PerFrame] = None, camera_track=None, light_tracks: Optional[Mapping] = None,
                 dsm_cache: Union[PathLike, None, bool] = None, overrides: Sequence[str] = (),
                 base: Optional[PathLike] = None, name: Optional[str] = None):
        self.base = os.path.abspath(os.fspath(base)) if base is not None else os.getcwd()
        if isinstance(scene, rn.Scene):
            self.source = None
            base_scene = _copy_scene(scene)
        elif isinstance(scene, (str, os.PathLike)):
            self.source = _abs(self.base, scene)
            base_scene = rn.load_scene(self.source)
        else:
            raise InputError("Shot: scene must be a cumulo.render.Scene or a settings file, "
                             f"not {type(scene).__name__}")
        if overrides:
            base_scene = rn.apply_overrides(base_scene, list(overrides))
        self.scene = base_scene
        self.name = name or (os.path.splitext(os.path.basename(self.source))[0] if self.source else "shot")
        if per_frame is not None and not callable(per_frame):
            raise InputError(f"Shot: per_frame must be a function (scene, frame), not {type(per_frame).__name__}")
        self.per_frame = per_frame
        self.camera_track = camera_track
        self.light_tracks = dict(light_tracks or {})
        names = [L.name for L in base_scene.lights]
        for n in self.light_tracks:
            if n not in names:
                raise InputError(f"Shot: a light track for '{n}', which the scene does not have "
                                 f"(lights: {', '.join(names) or 'none'})")
        patterns = {"exr": exr if exr is not None else base_scene.exr,
                    "png": png if png is not None else base_scene.png,
                    "deep": deep if deep is not None else base_scene.deep}
        self.patterns: Dict[str, str] = {k: _abs(self.base, v) for k, v in patterns.items() if v}
        if not self.patterns:
            raise InputError(f"{self.source or 'Shot'}: no output (give exr=, png= or deep= patterns)")
        if frames is None:
            if camera_track is not None and hasattr(camera_track, "frame_range"):
                frames = list(camera_track.frame_range())
            else:
                frames = [int(base_scene.settings.frame)]
        self.frames = parse_frames(frames)
        self.check_patterns(len(self.frames))
        if dsm_cache is None:
            cache = base_scene.settings.dsm_cache
            if cache is None:
                first = next(iter(self.patterns.values()))
                cache = os.path.join(os.path.dirname(first), ".dsm_cache")
        elif dsm_cache is False:
            cache = None
            base_scene.settings.dsm_cache = None
        else:
            cache = dsm_cache
        self.dsm_cache = _abs(self.base, cache) if cache else None

    def __repr__(self) -> str:
        outs = ", ".join(f"{k}={v!r}" for k, v in self.patterns.items())
        return f"Shot({self.name!r}, frames={format_frames(self.frames)!r}, {outs})"

    def replace(self, *, frames: FrameSpec = None, exr=None, png=None, deep=None) -> "Shot":
        """A copy with other frames or output patterns (the CLI's --frames, --exr, ...)."""
        new = copy.copy(self)
        new.patterns = dict(self.patterns)
        for k, v in (("exr", exr), ("png", png), ("deep", deep)):
            if v is not None:
                new.patterns[k] = _abs(os.getcwd(), v)
        if frames is not None:
            new.frames = parse_frames(frames)
        new.check_patterns(len(new.frames))
        return new

    def check_patterns(self, nframes: int) -> None:
        """InputError when a pattern cannot hold ``nframes`` frames (no frame
        token) or has the wrong extension."""
        for kind, pat in self.patterns.items():
            check_pattern(pat, kind, nframes)

    def outputs_for(self, frame: int) -> Dict[str, str]:
        """``{'exr': ..., 'png': ..., 'deep': ...}`` for ``frame`` (the
        outputs the shot has), plus ``'exr_rgb'`` with ``rgb_pack``."""
        out = {k: frame_file(p, frame) for k, p in self.patterns.items()}
        if "exr" in out and self.scene.settings.rgb_pack:
            stem, ext = os.path.splitext(out["exr"])
            out["exr_rgb"] = stem + "_rgb" + ext
        return out

    def scene_for(self, frame: int) -> rn.Scene:
        """The scene of ``frame``: a deep copy with ``settings.frame = frame``
        (``####`` gobos take it), the tracks applied, then ``per_frame``;
        relative paths made absolute against the shot's base, the shared DSM
        cache and the frame's output names set."""
        frame = int(frame)
        s = _copy_scene(self.scene)
        s.settings.frame = frame
        if self.camera_track is not None:
            s.camera = self.camera_track.camera(frame, s.camera)
        if self.light_tracks:
            s.lights = [self.light_tracks[L.name].light(frame, L) if L.name in self.light_tracks else L
                        for L in s.lights]
        if self.per_frame is not None:
            try:
                r = self.per_frame(s, frame)
            except Error:
                raise
            except Exception as e:
                code = getattr(self.per_frame, "__code__", None)
                where = _script_error(os.path.abspath(code.co_filename), e) if code else InputError(
                    f"{type(e).__name__}: {e}")
                raise InputError(f"frame {frame}: per_frame: {where}") from e
            if r is not None:
                if not isinstance(r, rn.Scene):
                    raise InputError(f"{self.name}: per_frame returned {type(r).__name__} for frame {frame} "
                                     "(return a Scene or None)")
                s = r
            s.settings.frame = frame
        if isinstance(s.volume, (str, os.PathLike)):
            s.volume = _abs(self.base, s.volume)
        for L in s.lights:
            if L.gobo:
                L.gobo = _abs(self.base, L.gobo)
            if L.map:
                L.map = _abs(self.base, L.map)
        if self.dsm_cache and not s.settings.dsm_cache:
            s.settings.dsm_cache = self.dsm_cache
        elif s.settings.dsm_cache:
            s.settings.dsm_cache = _abs(self.base, s.settings.dsm_cache)
        outs = self.outputs_for(frame)
        s.exr, s.png, s.deep = outs.get("exr"), outs.get("png"), outs.get("deep")
        return s


# ---- shot scripts -------------------------------------------------------------------

def _script_error(path: str, e: BaseException) -> InputError:
    line = None
    for fs in reversed(traceback.extract_tb(e.__traceback__)):
        if os.path.abspath(fs.filename) == path:
            line = fs.lineno
            break
    where = f"{path}:{line}" if line else path
    return InputError(f"{where}: {type(e).__name__}: {e}")


def load_shot_script(path: PathLike) -> Shot:
    """Run a Python shot script (``runpy``) and return its Shot: a
    module-level ``shot`` or what ``make_shot()`` returns. The script runs in
    its own folder (relative paths in it are relative to the script).
    Errors in the script become :class:`cumulo.InputError`
    ``script.py:LINE: ExceptionType: message``."""
    path = os.path.abspath(os.fspath(path))
    if not os.path.isfile(path):
        raise IoError(f"{path}: no such file")
    folder = os.path.dirname(path)
    old_cwd = os.getcwd()
    sys.path.insert(0, folder)
    os.chdir(folder)
    try:
        try:
            ns = runpy.run_path(path, run_name="__cumulo_shot__")
            shot = ns.get("shot")
            if shot is None and callable(ns.get("make_shot")):
                shot = ns["make_shot"]()
        except SyntaxError as e:
            raise ParseError(f"{path}:{e.lineno}: {e.msg}") from None
        except Error as e:
            raise type(e)(f"{path}: {e}") from None
        except Exception as e:
            raise _script_error(path, e) from None
    finally:
        os.chdir(old_cwd)
        try:
            sys.path.remove(folder)
        except ValueError:
            pass
    if not isinstance(shot, Shot):
        what = "nothing" if shot is None else type(shot).__name__
        raise InputError(f"{path}: defines no shot: give a module-level 'shot = cumulo.shot.Shot(...)' "
                         f"or a make_shot() function returning one (got {what})")
    return shot


def load_shot(path: PathLike, frames: FrameSpec = None, exr=None, png=None, deep=None,
              overrides: Sequence[str] = ()) -> Shot:
    """A shot from a ``.py`` shot script or a render settings ``.xml`` (with
    ``frames`` and output patterns), as ``cumulo shot`` reads it."""
    p = os.fspath(path)
    if p.endswith(".py"):
        shot = load_shot_script(p)
        if overrides:
            shot = copy.copy(shot)
            shot.scene = rn.apply_overrides(shot.scene, list(overrides))
        return shot.replace(frames=frames, exr=exr, png=png, deep=deep)
    if not os.path.isfile(p):
        raise IoError(f"{p}: no such file")
    return Shot(p, frames=frames, exr=exr, png=png, deep=deep, overrides=overrides, base=os.getcwd())


# ---- the report ------------------------------------------------------------------------

@dataclasses.dataclass
class ShotReport:
    frames: List[int]
    results: Dict[int, FrameResult] = dataclasses.field(default_factory=dict)
    seconds: float = 0.0
    workers: int = 1
    scheduler: Optional[str] = None

    def _with(self, status: str) -> List[int]:
        return sorted(f for f, r in self.results.items() if r.status == status)

    @property
    def rendered(self) -> List[int]:
        return self._with("rendered")

    @property
    def skipped(self) -> List[int]:
        return self._with("skipped")

    @property
    def failed(self) -> Dict[int, str]:
        return {f: self.results[f].error for f in self._with("failed")}

    @property
    def ok(self) -> bool:
        return not self.failed and len(self.results) == len(self.frames)

    @property
    def frames_per_minute(self) -> float:
        n = len(self.rendered)
        return 60.0 * n / self.seconds if self.seconds > 0 and n else 0.0

    def summary(self) -> str:
        n = len(self.frames)
        s = (f"{n} frame{'' if n == 1 else 's'}: {len(self.rendered)} rendered, {len(self.skipped)} skipped, "
             f"{len(self.failed)} failed in {self.seconds:.1f} s")
        if self.rendered:
            s += f" ({self.frames_per_minute:.1f} frames/min)"
        return s

    __str__ = summary


# ---- rendering a shot ------------------------------------------------------------------

def _precheck(frame: int, scene: rn.Scene) -> None:
    """What can be refused before any frame is rendered: the volume file, the
    gobo frames and the environment maps' frames."""
    if isinstance(scene.volume, str):
        path = rn.frame_path(scene.volume, scene.settings.frame)   # a sequence: the frame's file
        if not os.path.isfile(path):
            raise IoError(f"frame {frame}: {path}: no such file")
    for L in scene.lights:
        if L.gobo:
            path = rn.frame_path(L.gobo, scene.settings.frame)
            if not os.path.isfile(path):
                raise IoError(f"frame {frame}: light '{L.name}' gobo: {path}: no such file")
        if L.map:
            path = rn.frame_path(L.map, scene.settings.frame)
            if not os.path.isfile(path):
                raise IoError(f"frame {frame}: light '{L.name}' map: {path}: no such file")


def render_shot(shot: Shot, frames: FrameSpec = None, workers: int = 1, scheduler: Optional[str] = None,
                progress: Optional[Callable[[int, int, FrameResult], None]] = None, *, force: bool = False,
                journal: Optional[PathLike] = None, threads: Optional[int] = None,
                timeout: float = 10.0, prime_cache: bool = True, security=None) -> ShotReport:
    """Render ``shot`` (or ``frames`` of it), resumably.

    Frames whose outputs all exist and read back whole at the camera's size
    are skipped (unless ``force``); the others are rendered and each output
    written under a temporary name, then renamed. ``workers=N``: N local
    processes (spawned), each limited to ``cores / N`` threads (or
    ``threads``); ``scheduler="tcp://HOST:8786"``: one Dask task per frame
    (:mod:`cumulo.farm`; ``timeout`` bounds reaching the scheduler;
    ``security``: :func:`cumulo.farm.security` for a ``tls://`` one). With a
    DSM cache the first frame is rendered alone so the others read its maps.
    ``progress(done, total, result)`` is called as each frame finishes;
    ``journal``: a file that gets one line per frame written (frame, worker,
    time). Returns a :class:`ShotReport`; frames that failed are in
    ``report.failed``. Refusable input — frame syntax, patterns, missing
    volume or gobo frames — raises before anything is rendered.
    """
    t0 = time.perf_counter()
    frame_list = shot.frames if frames is None else parse_frames(frames)
    shot.check_patterns(len(frame_list))
    workers = int(workers)
    if workers < 1:
        raise InputError(f"workers must be >= 1, got {workers}")
    if scheduler is not None and workers != 1:
        raise InputError("give either workers (local processes) or a scheduler (a Dask cluster), not both")
    if scheduler is not None:
        from . import farm
        farm.check_address(scheduler)
    report = ShotReport(frames=list(frame_list), workers=workers, scheduler=scheduler)
    total = len(frame_list)

    def emit(r: FrameResult) -> None:
        report.results[r.frame] = r
        if progress is not None:
            progress(len(report.results), total, r)

    journal = os.path.abspath(os.fspath(journal)) if journal else None
    pending: List[FrameJob] = []
    skipped: List[FrameResult] = []
    for f in frame_list:
        scene = shot.scene_for(f)
        outs = shot.outputs_for(f)
        job = FrameJob(f, scene, outs, int(scene.camera.width), int(scene.camera.height), journal=journal)
        if not force:
            done, _ = outputs_complete(outs, job.width, job.height)
            if done:
                skipped.append(FrameResult(f, "skipped", reason="complete"))
                continue
        pending.append(job)
    # Everything that can be refused, before anything is rendered.
    remote = workers > 1 or scheduler is not None
    for job in pending:
        _precheck(job.frame, job.scene)
        if remote and isinstance(job.scene.volume, Grid):
            raise InputError(f"frame {job.frame}: the volume is an in-memory Grid, which cannot be sent to "
                             "worker processes; write it with cumulo.io.write_vdb and give the path")
    out_folders = {os.path.dirname(p) for job in pending for p in job.outputs.values()}
    folders = set(out_folders)
    if pending and shot.dsm_cache:
        folders.add(shot.dsm_cache)
    for d in sorted(folders):
        try:
            os.makedirs(d, exist_ok=True)
        except OSError as e:
            raise IoError(f"{d}: cannot create the output folder: {e.strerror or e}") from None
        if not os.access(d, os.W_OK):
            raise IoError(f"{d}: the output folder is not writable")
    for job in pending:
        for p in job.outputs.values():
            clean_temporaries(p)
    if force and pending:
        # --force: an output is this run's only if written after this
        # instant, by the clock of the file system it is on (a farm's file
        # server stamps what the workers write; the submitting machine's
        # clock may be minutes off). No slack before it: a frame the
        # previous run wrote 0.5 ms earlier was taken for this run's and
        # skipped (test_evolution, a 3-frame shot).
        clocks = {d: folder_clock(d) for d in sorted(out_folders)}
        for job in pending:
            job.newer_than = {p: clocks[os.path.dirname(p)] for p in job.outputs.values()}
    for r in skipped:
        emit(r)
    prime = bool(prime_cache and any(j.scene.settings.dsm_cache for j in pending))
    if pending and scheduler is not None:
        from . import farm
        farm.run_jobs(pending, scheduler, emit, timeout=timeout, prime=prime, threads=threads or 0, security=security)
    elif workers > 1 and len(pending) > 1:
        per = int(threads) if threads else max(1, cpu_count() // workers)
        for j in pending:
            j.threads = 0                      # set once per process by the initializer
        run_local(pending, min(workers, len(pending)), per, emit, prime)
    elif pending:
        if threads:
            _core.set_threads(int(threads))
        for job in pending:
            emit(run_job(job))
    report.seconds = time.perf_counter() - t0
    return report
