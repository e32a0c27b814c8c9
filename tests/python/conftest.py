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
