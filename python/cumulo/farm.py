"""Rendering a shot on many machines with a Dask distributed cluster.

Start a scheduler and, on every render machine (with cumulo installed and
the shot's files on a shared filesystem at the same paths), a worker::

    dask scheduler                                   # listens on tcp://HOST:8786
    dask worker tcp://HOST:8786 --nworkers 1 --nthreads 1

then ``cumulo shot shot.py --scheduler tcp://HOST:8786`` (or
``render_shot(shot, scheduler=...)``). The client prepares each frame's
scene (tracks and ``per_frame`` run here, not on the workers) and submits
one task per frame (``pure=False``, ``retries=2``). A task first checks
whether its frame is already complete, so a retried or rescheduled frame is
rendered at most once more and written exactly once (atomic rename).
"""
from __future__ import annotations

import asyncio
import concurrent.futures
import re
import uuid
from typing import Callable, List

from ._core import InputError, IoError
from .jobs import cpu_count, failed_result, run_job

__all__ = ["check_address", "connect", "run_jobs", "DEFAULT_TIMEOUT"]

DEFAULT_TIMEOUT = 10.0
_ADDRESS = re.compile(r"(tcp|tls|ws|wss|ucx)://(\[[0-9a-fA-F:.]+\]|[A-Za-z0-9_.\-]+):(\d{1,5})\Z")


def check_address(address: str) -> str:
    """``tcp://HOST:PORT`` (``HOST:PORT`` gets ``tcp://``); InputError otherwise."""
    a = str(address).strip()
    if "://" not in a:
        a = "tcp://" + a
    m = _ADDRESS.match(a)
    if not m or not (0 < int(m.group(3)) < 65536):
        raise InputError(f"scheduler '{address}': expected tcp://HOST:PORT (e.g. tcp://render01:8786)")
    return a


def _import_distributed():
    try:
        import distributed
    except ImportError as e:  # pragma: no cover - the optional 'farm' extra
        raise InputError("--scheduler needs Dask's 'distributed' package "
                         f"(pip install \"cumulo[farm]\"): {e}") from None
    return distributed


async def _probe(address: str, timeout: float) -> None:
    from distributed.comm import connect as comm_connect
    comm = await comm_connect(address, timeout=timeout)
    try:
        await comm.write({"op": "identity", "reply": True})
        reply = await comm.read()
        if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
            raise OSError(f"not a Dask scheduler (it answered {str(reply)[:60]!r})")
    finally:
        comm.abort()


def connect(address: str, timeout: float = DEFAULT_TIMEOUT):
    """A ``distributed.Client`` on the scheduler at ``address``, or
    :class:`cumulo.IoError` within about ``timeout`` seconds when it cannot be
    reached (no hang)."""
    address = check_address(address)
    distributed = _import_distributed()
    timeout = float(timeout)
    if not timeout > 0:
        raise InputError(f"scheduler timeout must be > 0 s, got {timeout}")
    # A bare probe first: a failing Client constructor leaves an object whose
    # finaliser blocks for 2 x timeout and prints a traceback.
    try:
        # In a thread of its own: the caller may be running an event loop (Jupyter).
        with concurrent.futures.ThreadPoolExecutor(1) as ex:
            ex.submit(asyncio.run, asyncio.wait_for(_probe(address, timeout), timeout + 1.0)).result()
    except (asyncio.TimeoutError, TimeoutError):
        raise IoError(f"scheduler {address}: no answer within {timeout:g} s") from None
    except MemoryError:
        raise IoError(f"scheduler {address}: what answers there does not speak the Dask protocol") from None
    except Exception as e:
        raise IoError(f"scheduler {address}: cannot connect: {e}") from None
    try:
        return distributed.Client(address, timeout=timeout, set_as_default=False)
    except Exception as e:
        raise IoError(f"scheduler {address}: cannot connect: {e}") from None


def _task(job):
    """The Dask task: render one frame (cumulo.jobs.run_job), the thread
    limit set from the worker's thread count unless the job gives one."""
    if not job.threads:
        try:
            from distributed import get_worker
            nthreads = int(get_worker().state.nthreads)
        except Exception:
            nthreads = 1
        job.threads = max(1, cpu_count() // max(nthreads, 1))
    return run_job(job)


def run_jobs(jobs: List, address: str, emit: Callable, *, timeout: float = DEFAULT_TIMEOUT,
             prime: bool = True, threads: int = 0) -> None:
    """Submit one task per :class:`cumulo.jobs.FrameJob` to the cluster at
    ``address`` and ``emit`` each :class:`cumulo.jobs.FrameResult` as it
    arrives (a task that raised after its retries, or whose workers kept
    dying, gives a 'failed' result). With ``prime`` the first frame runs
    alone so the DSM cache is filled once."""
    client = connect(address, timeout)
    distributed = _import_distributed()
    futures = []
    try:
        try:
            client.wait_for_workers(1, timeout=timeout)
        except Exception:
            raise IoError(f"scheduler {check_address(address)}: no workers joined within {timeout:g} s "
                          "(start them with: dask worker " + check_address(address) + ")") from None
        token = uuid.uuid4().hex[:8]
        for j in jobs:
            j.threads = int(threads or 0)

        def submit(job):
            return client.submit(_task, job, key=f"cumulo-frame-{job.frame}-{token}", pure=False, retries=2)

        def collect(fut, job):
            try:
                emit(fut.result())
            except Exception as e:
                emit(failed_result(job, e))

        rest = list(jobs)
        if prime and len(rest) > 1:
            first = rest.pop(0)
            fut = submit(first)
            futures.append(fut)
            collect(fut, first)
        by_key = {}
        for job in rest:
            fut = submit(job)
            futures.append(fut)
            by_key[fut.key] = job
        for fut in distributed.as_completed([f for f in futures if f.key in by_key], loop=client.loop):
            collect(fut, by_key[fut.key])
    except BaseException:
        try:
            client.cancel(futures)
        except Exception:
            pass
        raise
    finally:
        try:
            client.close(timeout=timeout)
        except Exception:
            pass
