"""Local executors: a shot's frame jobs run in worker processes on this machine.

:func:`run_local` renders :class:`cumulo.jobs.FrameJob` s in N spawned
processes and hands each :class:`cumulo.jobs.FrameResult` to ``emit`` as it
arrives; :mod:`cumulo.farm` does the same on a Dask cluster. Both import
only :mod:`cumulo.jobs`; :mod:`cumulo.shot` chooses between them.
"""
from __future__ import annotations

from typing import Callable, List

from . import _core
from .jobs import FrameJob, FrameResult, clean_temporaries, failed_result, run_job

__all__ = ["run_local"]


def _init_worker(threads: int) -> None:
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the parent handles Ctrl-C
    if threads:
        _core.set_threads(int(threads))


def _noop() -> None:
    return None


def run_local(jobs: List[FrameJob], workers: int, threads: int, emit: Callable[[FrameResult], None],
              prime: bool) -> None:
    """Run ``jobs`` in ``workers`` spawned processes of ``threads`` threads
    each. With ``prime`` the first job runs here, alone, while the workers
    start (it fills the DSM cache the others read). A job whose task raised
    gives a 'failed' result; Ctrl-C (or any exception here) terminates the
    workers and is raised."""
    import concurrent.futures as cf
    import multiprocessing as mp
    before = set(mp.active_children())
    ex = cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                initializer=_init_worker, initargs=(threads,))
    try:
        rest = list(jobs)
        if prime and len(rest) > 1:
            # The workers start (spawn, import cumulo) while this process
            # renders the first frame with all its threads, filling the DSM
            # cache the others read.
            for _ in range(workers):
                ex.submit(_noop)
            emit(run_job(rest.pop(0)))
        futs = {ex.submit(run_job, j): j for j in rest}
        for fut in cf.as_completed(futs):
            try:
                emit(fut.result())
            except Exception as e:
                emit(failed_result(futs[fut], e))
    except BaseException:
        # The pool's own processes: this process's children started since
        # the pool was made (multiprocessing's public view of them).
        mine = set(mp.active_children()) - before
        for p in mine:
            p.terminate()
        # A worker stopped mid-write leaves a temporary file beside its
        # output; once the workers are gone, remove theirs (a rerun would,
        # but a queue manager's SIGTERM should leave a clean folder now).
        for p in mine:
            p.join(timeout=5.0)
        # One that outlived SIGTERM would keep the shot's stdout and stderr
        # open (it inherited them) and keep rendering after the command
        # said it stopped: it is killed.
        for p in mine:
            if p.is_alive():
                p.kill()
                p.join(timeout=5.0)
        for j in jobs:
            for path in j.outputs.values():
                clean_temporaries(path)
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    ex.shutdown(wait=True)
