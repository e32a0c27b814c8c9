"""A frame's job: what one worker does with one frame, wherever it runs.

:func:`run_job` renders a :class:`FrameJob` unless its outputs are already
complete, writes every output atomically and appends to the shot's journal;
:func:`outputs_complete` is the test of "complete"; :func:`clean_temporaries`
removes what a killed writer left. The executors (:mod:`cumulo.executors`
for local processes, :mod:`cumulo.farm` for Dask) import only this module;
:mod:`cumulo.shot` builds the jobs.
"""
from __future__ import annotations

import dataclasses
import glob
import os
import re
import socket
import tempfile
import time
from typing import Dict, List, Mapping, Optional, Tuple

from . import _core
from . import render as rn
from ._core import Error, IoError

__all__ = ["FrameJob", "FrameResult", "run_job", "failed_result", "outputs_complete", "clean_temporaries",
           "cpu_count", "worker_name"]

_PNG_END = b"\x00\x00\x00\x00IEND\xaeB`\x82"


def _read_size(path: str, kind: str) -> Tuple[int, int]:
    from . import _imageio  # OIIO reads every kind back whole
    if kind == "png":
        # A cut PNG lacks its IEND trailer: refuse it without libpng (which
        # prints its complaint on stderr).
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            if f.tell() < len(_PNG_END):
                raise IoError(f"{path}: truncated PNG")
            f.seek(-len(_PNG_END), os.SEEK_END)
            if f.read() != _PNG_END:
                raise IoError(f"{path}: truncated PNG (no IEND chunk at the end)")
    img = _imageio.read_deep(path) if kind == "deep" else _imageio.read_image(path)
    return int(img.width), int(img.height)


def folder_clock(folder: str) -> float:
    """The time now by the clock of the file system holding ``folder``: the
    modification time of a file made there (then removed). On a farm the
    file server stamps what the workers write, and its clock need not be
    the submitting machine's; --force compares against this, not
    time.time()."""
    fd, path = tempfile.mkstemp(prefix=".cumulo_clock_", dir=folder or ".")
    try:
        return os.fstat(fd).st_mtime
    finally:
        os.close(fd)
        os.unlink(path)


def outputs_complete(outputs: Mapping[str, str], width: int, height: int,
                     newer_than: Optional[Mapping[str, float]] = None) -> Tuple[bool, str]:
    """(True, '') when every output exists, reads back whole and is
    ``width`` × ``height`` (and, with ``newer_than``, a time per output
    path by its folder's clock (folder_clock), was written after it); else
    (False, why)."""
    for kind, path in outputs.items():
        try:
            st = os.stat(path)
        except OSError:
            return False, f"{path}: missing"
        # Not after the run's start: redone. Both times are the file
        # system's, whose clock ticks coarsely (a few ms), so a file of this
        # run written in its first tick may be redone on a retry; never is
        # an older one kept.
        if newer_than is not None and st.st_mtime <= newer_than[path]:
            return False, f"{path}: older than this run (--force)"
        try:
            w, h = _read_size(path, kind)
        except (Error, OSError) as e:
            return False, f"{path}: unreadable ({e})"
        if (w, h) != (int(width), int(height)):
            return False, f"{path}: {w}x{h}, the camera is {width}x{height}"
    return True, ""


_TMP = re.compile(r"\.tmp(\d+)_\d+\Z")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_temporaries(path: str, max_age: float = 3600.0) -> List[str]:
    """Remove the temporary files (``.<name>.tmp<pid>_<n>``) a killed writer
    left beside ``path``: those whose process is gone from this machine or
    that are older than ``max_age`` seconds. Returns what was removed."""
    folder, name = os.path.split(path)
    removed = []
    for tmp in glob.glob(os.path.join(glob.escape(folder or "."), glob.escape("." + name) + ".tmp*")):
        m = _TMP.search(tmp)
        if not m:
            continue
        try:
            age = time.time() - os.stat(tmp).st_mtime
        except OSError:
            continue
        if not _pid_alive(int(m.group(1))) or age > max_age:
            try:
                os.remove(tmp)
                removed.append(tmp)
            except OSError:
                pass
    return removed


@dataclasses.dataclass
class FrameJob:
    frame: int
    scene: rn.Scene
    outputs: Dict[str, str]
    width: int
    height: int
    newer_than: Optional[Dict[str, float]] = None  # --force: per output, older than this (its folder's clock) is redone
    journal: Optional[str] = None        # a line is appended here when the frame is written
    threads: int = 0                     # 0: leave the thread limit alone


@dataclasses.dataclass
class FrameResult:
    frame: int
    status: str                          # rendered | skipped | failed
    seconds: float = 0.0
    log: List[str] = dataclasses.field(default_factory=list)
    written: List[str] = dataclasses.field(default_factory=list)
    error: str = ""
    reason: str = ""                     # why a frame was skipped
    worker: str = ""                     # host:pid that ran it


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _append_journal(path: str, line: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, (line.rstrip("\n") + "\n").encode())
    finally:
        os.close(fd)


def run_job(job: FrameJob) -> FrameResult:
    """Render one frame unless its outputs are already complete (checked
    again here, so a retried task does not write a frame twice), write every
    output atomically, append to the journal. Bad input (cumulo.Error) gives
    a 'failed' result; anything else is raised (a Dask task is retried)."""
    t0 = time.perf_counter()
    if job.threads:
        _core.set_threads(int(job.threads))
    done, why = outputs_complete(job.outputs, job.width, job.height, job.newer_than)
    if done:
        return FrameResult(job.frame, "skipped", reason="complete", worker=worker_name())
    try:
        result = rn.render(job.scene, want_deep="deep" in job.outputs)
        written = rn.write_outputs(result, exr=job.outputs.get("exr"), png=job.outputs.get("png"),
                                   deep=job.outputs.get("deep"))
    except Error as e:
        return FrameResult(job.frame, "failed", seconds=time.perf_counter() - t0, error=str(e),
                           worker=worker_name())
    seconds = time.perf_counter() - t0
    if job.journal:
        try:
            _append_journal(job.journal, f"{job.frame}\t{worker_name()}\t{time.time():.3f}\t{seconds:.3f}\t"
                                         + " ".join(written))
        except OSError:
            pass
    return FrameResult(job.frame, "rendered", seconds=seconds, log=list(result.log), written=written,
                       worker=worker_name())


def cpu_count() -> int:
    """The cores this process may run on (its affinity), for sizing workers."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1



def failed_result(job: FrameJob, e: BaseException) -> FrameResult:
    """The 'failed' result of a job whose task raised ``e``."""
    return FrameResult(job.frame, "failed", error=f"{type(e).__name__}: {e}" if not isinstance(e, Error) else str(e))
