"""Rendering a shot on many machines with a Dask distributed cluster.

Start a scheduler and, on every render machine (with cumulo installed and
the shot's files on a shared filesystem at the same paths), a worker::

    dask scheduler                                   # listens on tcp://HOST:8786
    dask worker tcp://HOST:8786 --nworkers 1 --nthreads 1

then ``cumulo shot shot.py --scheduler tcp://HOST:8786`` (or
``render_shot(shot, scheduler=...)``).

On a network others can reach, use TLS: a Dask task is a pickle, so anyone
who can connect to a plain ``tcp://`` scheduler can run code on every
worker. Give the scheduler, workers and client certificates signed by your
CA (``dask scheduler --tls-ca-file ca.pem --tls-cert sched.pem --tls-key
sched.key``, the same options for ``dask worker tls://HOST:8786``) and
``cumulo shot ... --scheduler tls://HOST:8786 --tls-ca ca.pem --tls-cert
me.pem --tls-key me.key`` (``security(ca, cert, key)`` in Python; without
them a ``tls://`` address takes Dask's ``distributed.comm.tls`` config). A
``tcp://`` address that is not the loopback gives a warning. The client prepares each frame's
scene (tracks and ``per_frame`` run here, not on the workers) and submits
one task per frame (``pure=False``, ``retries=2``). A task first checks
whether its frame is already complete, so a retried or rescheduled frame is
rendered at most once more and written exactly once (atomic rename).
"""
from __future__ import annotations

import asyncio
import concurrent.futures
import ipaddress
import os
import re
import uuid
import warnings
from typing import Callable, List, Optional

from ._core import InputError, IoError
from .jobs import cpu_count, failed_result, run_job

__all__ = ["check_address", "security", "connect", "run_jobs", "DEFAULT_TIMEOUT", "OpenSchedulerWarning"]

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


class OpenSchedulerWarning(UserWarning):
    """A plain tcp:// scheduler beyond the loopback: whoever reaches it can
    run code on the workers (tasks are pickles)."""


def _is_loopback(host: str) -> bool:
    host = host.strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def warn_if_open(address: str) -> None:
    """Warns (OpenSchedulerWarning) when ``address`` is plain tcp:// to a
    host other than the loopback."""
    m = _ADDRESS.match(check_address(address))
    if m and m.group(1) == "tcp" and not _is_loopback(m.group(2)):
        warnings.warn(f"scheduler {address}: plain tcp:// lets anyone who can reach it run code on the workers; "
                      "on a shared network use tls:// with --tls-ca/--tls-cert/--tls-key (cumulo.farm)",
                      OpenSchedulerWarning, stacklevel=3)


def security(ca: Optional[str] = None, cert: Optional[str] = None, key: Optional[str] = None):
    """Dask's ``Security`` for a ``tls://`` scheduler: the CA that signed the
    cluster's certificates and this client's certificate and key (all three,
    PEM files), encryption required. None of them: None (Dask's own config
    applies to a tls:// address)."""
    given = {"ca": ca, "cert": cert, "key": key}
    if not any(given.values()):
        return None
    missing = [k for k, v in given.items() if not v]
    if missing:
        raise InputError(f"TLS needs --tls-ca, --tls-cert and --tls-key together (missing: {', '.join(missing)})")
    for k, v in given.items():
        if not os.path.isfile(os.fspath(v)):
            raise IoError(f"{v}: no such file (the TLS {k})")
    _import_distributed()
    from distributed.security import Security
    return Security(tls_ca_file=os.fspath(ca), tls_client_cert=os.fspath(cert), tls_client_key=os.fspath(key),
                    require_encryption=True)


def _import_distributed():
    try:
        import distributed
    except ImportError as e:  # pragma: no cover - the optional 'farm' extra
        raise InputError("--scheduler needs Dask's 'distributed' package "
                         f"(pip install \"cumulo[farm]\"): {e}") from None
    return distributed


async def _probe(address: str, timeout: float, sec=None) -> None:
    from distributed.comm import connect as comm_connect
    kw = sec.get_connection_args("client") if sec is not None else {}
    comm = await comm_connect(address, timeout=timeout, **kw)
    try:
        await comm.write({"op": "identity", "reply": True})
        reply = await comm.read()
        if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
            raise OSError(f"not a Dask scheduler (it answered {str(reply)[:60]!r})")
    finally:
        comm.abort()


def connect(address: str, timeout: float = DEFAULT_TIMEOUT, security=None):
    """A ``distributed.Client`` on the scheduler at ``address``, or
    :class:`cumulo.IoError` within about ``timeout`` seconds when it cannot be
    reached (no hang). ``security``: see :func:`security` (tls://)."""
    address = check_address(address)
    warn_if_open(address)
    distributed = _import_distributed()
    if security is None and address.startswith("tls://"):
        from distributed.security import Security
        security = Security()  # Dask's distributed.comm.tls config
    timeout = float(timeout)
    if not timeout > 0:
        raise InputError(f"scheduler timeout must be > 0 s, got {timeout}")
    # A bare probe first: a failing Client constructor leaves an object whose
    # finaliser blocks for 2 x timeout and prints a traceback.
    try:
        # In a thread of its own: the caller may be running an event loop (Jupyter).
        with concurrent.futures.ThreadPoolExecutor(1) as ex:
            ex.submit(asyncio.run, asyncio.wait_for(_probe(address, timeout, security), timeout + 1.0)).result()
    except (asyncio.TimeoutError, TimeoutError):
        raise IoError(f"scheduler {address}: no answer within {timeout:g} s") from None
    except MemoryError:
        raise IoError(f"scheduler {address}: what answers there does not speak the Dask protocol") from None
    except Exception as e:
        raise IoError(f"scheduler {address}: cannot connect: {e}") from None
    try:
        return distributed.Client(address, timeout=timeout, set_as_default=False, security=security)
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
             prime: bool = True, threads: int = 0, security=None) -> None:
    """Submit one task per :class:`cumulo.jobs.FrameJob` to the cluster at
    ``address`` and ``emit`` each :class:`cumulo.jobs.FrameResult` as it
    arrives (a task that raised after its retries, or whose workers kept
    dying, gives a 'failed' result). With ``prime`` the first frame runs
    alone so the DSM cache is filled once."""
    client = connect(address, timeout, security)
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
