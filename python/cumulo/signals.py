"""SIGTERM ends a command like Ctrl-C.

Queue managers (OpenCue, Deadline, Tractor, Open Job Description runners)
stop a task with SIGTERM, then SIGKILL a few seconds later. The ``cumulo``
command line installs :func:`install`: SIGTERM raises :class:`Terminated`,
a KeyboardInterrupt, so everything that cleans up after Ctrl-C does so after
SIGTERM too — the march is cancelled within 50 ms (the render binding polls
for signals), the frame in flight is abandoned, temporary files are
removed, local worker processes are stopped — and the exit code says which
signal it was (:func:`exit_code`: 130 for SIGINT, 143 for SIGTERM, the
shell's 128 + signal number), at once: the command exits without the
interpreter's teardown (cumulo.cli.run), which could wait on what other
libraries left running. A rerun resumes (complete frames are skipped).
"""
from __future__ import annotations

import signal
import threading

__all__ = ["Terminated", "install", "exit_code", "describe", "EXIT_CODES"]

#: The exit codes of a command a signal stopped (exit_code's values).
EXIT_CODES = (128 + signal.SIGINT, 128 + signal.SIGTERM)


class Terminated(KeyboardInterrupt):
    """SIGTERM was received (raised by the handler :func:`install` sets)."""


def _raise_terminated(signum, frame):
    raise Terminated()


def install() -> bool:
    """Make SIGTERM raise :class:`Terminated` in the main thread. Returns
    False (and changes nothing) off the main thread, where Python cannot set
    handlers, or where SIGTERM is ignored (a parent that means it)."""
    if threading.current_thread() is not threading.main_thread():
        return False
    if signal.getsignal(signal.SIGTERM) is signal.SIG_IGN:
        return False
    signal.signal(signal.SIGTERM, _raise_terminated)
    return True


def exit_code(e: BaseException) -> int:
    """128 + the signal's number: 143 for SIGTERM, 130 for Ctrl-C."""
    return 128 + (signal.SIGTERM if isinstance(e, Terminated) else signal.SIGINT)


def describe(e: BaseException) -> str:
    return "terminated (SIGTERM)" if isinstance(e, Terminated) else "interrupted"
