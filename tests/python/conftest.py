"""Shared fixtures for the cumulo Python tests.

The real input files live in ``shared/data`` next to the repository root
(``<parent of repo>/shared/data``); tests that need them are skipped when a
checkout has no such folder beside it.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Callable, Optional, Sequence, Union

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
SHARED_DATA = REPO_ROOT.parent / "shared" / "data"

CliRunner = Callable[..., "subprocess.CompletedProcess[str]"]


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``shared/data`` beside the repository (real VDB, mesh and EXR files)."""
    if not (SHARED_DATA / "vdb").is_dir():
        pytest.skip(f"shared test data not found at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture(scope="session")
def vdb_dir(shared_data: Path) -> Path:
    return shared_data / "vdb"


def run_cli(*args: Union[str, os.PathLike], cwd: Optional[Union[str, os.PathLike]] = None,
            timeout: float = 120.0) -> "subprocess.CompletedProcess[str]":
    """``python -m cumulo ARGS...`` in a subprocess, output captured as text."""
    cmd = [sys.executable, "-m", "cumulo", *(os.fspath(a) for a in args)]
    return subprocess.run(cmd, cwd=None if cwd is None else os.fspath(cwd), capture_output=True,
                          text=True, timeout=timeout, check=False)


@pytest.fixture
def cli() -> CliRunner:
    """Runs ``[sys.executable, "-m", "cumulo", *args]``; returns the CompletedProcess."""
    return run_cli


def error_line(proc: "subprocess.CompletedProcess[str]") -> str:
    """The single ``cumulo: error: ...`` line of a failed run (asserts exit 2,
    exactly one stderr line, and no traceback)."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, f"expected one stderr line, got {len(lines)}:\n{proc.stderr}"
    assert lines[0].startswith("cumulo: error: "), lines[0]
    assert "Traceback" not in proc.stderr
    return lines[0]


def listing(folder: Union[str, os.PathLike]) -> Sequence[str]:
    """Every name in ``folder``, hidden ones included, sorted."""
    return sorted(os.listdir(folder))


@pytest.fixture
def reset_threads():
    """Puts cumulo's thread limit back to 'no limit' after the test."""
    import cumulo
    yield cumulo.set_threads
    cumulo.set_threads(0)


def soft_ball(n: int, voxel: float, radius: float, edge: float):
    """A ball of density 1 inside radius − edge ramping to 0 at ``radius``
    (world units), on an n³ grid of ``voxel`` centred at the origin: the
    renderer tests' cloud."""
    import numpy as np
    from cumulo import io
    idx = (np.indices((n, n, n), dtype=np.float64) - (n - 1) / 2) * voxel
    r = np.sqrt((idx ** 2).sum(axis=0))
    a = np.clip((radius - r) / edge, 0.0, 1.0).astype(np.float32)
    return io.dense_to_grid(a, voxel_size=voxel, origin=(-n // 2, -n // 2, -n // 2))


def popen_cli(*args: Union[str, os.PathLike], **kw) -> "subprocess.Popen[str]":
    """``python -m cumulo ARGS...`` started, not waited for (stdout and
    stderr piped, text), with Python's faulthandler on in it and in the
    worker processes it spawns, so that :func:`communicate_or_explain` can
    show where a process that does not end is stuck."""
    env = dict(kw.pop("env", None) or os.environ)
    env["PYTHONFAULTHANDLER"] = "1"
    cmd = [sys.executable, "-m", "cumulo", *(os.fspath(a) for a in args)]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, **kw)


def _holding(pipe) -> list:
    """The processes (other than this one) holding the other end of @a pipe:
    the command and whatever it started that inherited its stdout or stderr,
    orphaned or not (from /proc)."""
    link = f"pipe:[{os.fstat(pipe.fileno()).st_ino}]"
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            if any(os.readlink(f) == link for f in (d / "fd").iterdir()):
                out.append(int(d.name))
        except OSError:
            continue
    return sorted(out)


def _describe_process(pid: int) -> str:
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return f"{pid}: gone"
    return f"{pid} [{state}]: {cmd}"


def communicate_or_explain(proc: "subprocess.Popen[str]", timeout: float):
    """``proc.communicate(timeout)``; if it does not end in time, fail with
    what was left running and where each Python process was stuck: every
    process still holding its stderr is listed (spawned workers inherit it,
    so a finished command's pipes stay open while one of them lives), then
    SIGABRT makes faulthandler (see :func:`popen_cli`) print every thread's
    stack to that stderr, and everything left is killed."""
    import signal
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        pass
    holders = _holding(next(f for f in (proc.stderr, proc.stdout) if f is not None and not f.closed))
    listing = "\n".join(_describe_process(p) for p in holders) or "(none)"
    alive = proc.poll() is None
    for p in holders:
        try:
            os.kill(p, signal.SIGABRT)
        except OSError:
            pass
    try:
        out, err = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        for p in holders:
            try:
                os.kill(p, signal.SIGKILL)
            except OSError:
                pass
        out, err = proc.communicate()
    pytest.fail(f"not ended {timeout:.0f} s after it was asked to (the command itself "
                f"{'still running' if alive else f'exited {proc.returncode}'}); holding its stderr:\n{listing}\n"
                f"--- stdout\n{out}\n--- stderr (with faulthandler's stacks)\n{err}", pytrace=False)
