"""Soak (issue 20 item 7): a long shot on a loopback Dask cluster whose
workers keep dying. A scheduler and 2 workers (``dask scheduler``, ``dask
worker --no-nanny``: separate processes, as on a farm) render a shot; every
``--kill-every`` seconds one worker, in turn, is killed with SIGKILL (as the
OOM killer or a pre-empted node does) and a new one started. The shot is
rendered with a journal and resumed until complete (a frame whose task was on
a killed worker more often than Dask allows fails, and a resume renders it).

Checks, and prints for BENCHMARKS.md:
- every frame's EXR and PNG exist and read back whole at the camera's size;
- every frame was renamed into place once: its journal has at most one line
  (a worker killed between its rename and its journal line leaves a complete
  frame without a line, which every later pass finds complete and skips);
- the memory of the processes that live through the whole run (the
  scheduler, the client) stays flat: resident size over the first and the
  last fifth of the run; and the workers' size when killed, against their age.

    .venv/bin/python bench/soak.py [--frames 200] [--kill-every 4] [--res 96x54]

Exits 1 if a frame is missing or invalid, written twice, or memory grows by
more than --max-growth (default 25 %).
"""
from __future__ import annotations

import argparse
import collections
import math
import os
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from cumulo import io  # noqa: E402
from cumulo import render as rn  # noqa: E402
from cumulo import shot as sh  # noqa: E402

DASK = os.path.join(os.path.dirname(sys.executable), "dask")


def rss_mb(pid: int) -> float:
    """Resident size of a process (MiB), 0 when it is gone."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_port(port: int, timeout: float = 60.0) -> None:
    t = time.time()
    while time.time() - t < timeout:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1):
                return
        except OSError:
            time.sleep(0.2)
    raise RuntimeError(f"the scheduler did not listen on {port} within {timeout:g} s")


def orbit(scene, frame):
    a = math.radians(1.8 * frame)
    scene.camera.position = (6 * math.sin(a), 0.3, 6 * math.cos(a))


def blob(path: str) -> None:
    n = 32
    idx = np.indices((n, n, n), dtype=np.float64) - (n - 1) / 2
    a = np.exp(-(idx ** 2).sum(axis=0) / (2 * 5.0 ** 2)).astype(np.float32)
    a[a < 1e-3] = 0.0
    io.write_vdb(path, {"density": io.dense_to_grid(a, voxel_size=0.08, origin=(-16, -16, -16))})


class Cluster:
    """A scheduler and N workers as separate processes; a worker can be killed
    and replaced; every process's resident size is sampled each second."""

    def __init__(self, n: int, logdir: str):
        self.port = free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.logdir = logdir
        self.scheduler = subprocess.Popen(
            [DASK, "scheduler", "--host", "127.0.0.1", "--port", str(self.port), "--no-dashboard"],
            stdout=subprocess.DEVNULL, stderr=open(os.path.join(logdir, "scheduler.log"), "w"))
        wait_for_port(self.port)
        self.started = 0
        self.workers = [self._worker() for _ in range(n)]
        self.born = {w.pid: time.time() for w in self.workers}
        self.samples = []          # (time, role, pid, MiB)
        self.killed = []           # (pid, age s, MiB at the kill)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._sampler = threading.Thread(target=self._sample, daemon=True)
        self._sampler.start()

    def _worker(self) -> subprocess.Popen:
        self.started += 1
        log = open(os.path.join(self.logdir, f"worker{self.started}.log"), "w")
        return subprocess.Popen([DASK, "worker", self.address, "--nthreads", "1", "--no-nanny", "--memory-limit", "0",
                                 "--no-dashboard", "--name", f"soak-{self.started}"],
                                stdout=subprocess.DEVNULL, stderr=log)

    def _sample(self) -> None:
        while not self._stop.wait(1.0):
            now = time.time()
            with self._lock:
                procs = [("scheduler", self.scheduler.pid), ("client", os.getpid())]
                procs += [("worker", w.pid) for w in self.workers]
            for role, pid in procs:
                self.samples.append((now, role, pid, rss_mb(pid)))

    def kill_one(self, i: int) -> None:
        with self._lock:
            w = self.workers[i]
            mb = rss_mb(w.pid)
            w.send_signal(signal.SIGKILL)
            w.wait()
            self.killed.append((w.pid, time.time() - self.born.pop(w.pid), mb))
            self.workers[i] = self._worker()
            self.born[self.workers[i].pid] = time.time()

    def close(self) -> None:
        self._stop.set()
        for p in self.workers + [self.scheduler]:
            p.terminate()
        for p in self.workers + [self.scheduler]:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--kill-every", type=float, default=4.0, help="seconds between worker kills")
    ap.add_argument("--res", default="96x54")
    ap.add_argument("--max-growth", type=float, default=0.25)
    ap.add_argument("--keep", help="folder to keep the frames, journal and logs in")
    a = ap.parse_args()
    w, h = (int(v) for v in a.res.split("x"))
    tmp = a.keep or tempfile.mkdtemp(prefix="cumulo_soak_")
    os.makedirs(tmp, exist_ok=True)
    vdb = os.path.join(tmp, "blob.vdb")
    blob(vdb)
    scene = rn.Scene(volume=vdb, camera=rn.Camera(position=(0, 0.3, 6), fov=35, width=w, height=h),
                     lights=[rn.Light("key", direction=(-0.5, -1, -0.3), resolution=(48, 48, 48)),
                             rn.Light("fill", direction=(0.6, -0.2, -0.5), intensity=0.3, resolution=(48, 48, 48))],
                     settings=rn.RenderSettings(K=4.0, dsm_cache=os.path.join(tmp, "dsm_cache"), **rn.THESIS_LOOK))
    out = os.path.join(tmp, "frames")
    shot = sh.Shot(scene, frames=f"1-{a.frames}", exr=os.path.join(out, "f.####.exr"),
                   png=os.path.join(out, "f.####.png"), per_frame=orbit)
    journal = os.path.join(tmp, "journal.txt")
    cluster = Cluster(2, tmp)
    stop = threading.Event()

    def killer():
        i = 0
        while not stop.wait(a.kill_every):
            cluster.kill_one(i % 2)
            i += 1

    passes = []
    t0 = time.time()
    kt = threading.Thread(target=killer, daemon=True)
    kt.start()
    try:
        for _ in range(5):
            rep = sh.render_shot(shot, scheduler=cluster.address, journal=journal, timeout=60.0)
            passes.append((len(rep.rendered), len(rep.skipped), len(rep.failed)))
            if rep.ok:
                break
    finally:
        stop.set()
        kt.join()
        wall = time.time() - t0
        cluster.close()

    frames = list(range(1, a.frames + 1))
    valid = [f for f in frames if sh.outputs_complete(shot.outputs_for(f), w, h)[0]]
    with open(journal) as f:
        counts = collections.Counter(int(line.split("\t")[0]) for line in f if line.strip())
    twice = sorted(f for f, c in counts.items() if c > 1)
    unlogged = sorted(set(frames) - set(counts))

    def span(role):
        s = sorted((t, mb) for t, r, _, mb in cluster.samples if r == role and mb > 0)
        if len(s) < 10:
            return float("nan"), float("nan")
        k = max(1, len(s) // 5)
        return statistics.median(mb for _, mb in s[:k]), statistics.median(mb for _, mb in s[-k:])

    ok = len(valid) == a.frames and not twice
    print(f"\nsoak: {a.frames} frames at {w}x{h}, 2 workers, one killed every {a.kill_every:g} s: "
          f"{wall:.0f} s, {len(cluster.killed)} workers killed, passes (rendered, skipped, failed): {passes}")
    print("\n| check | result |\n|---|---|")
    print(f"| frames whose EXR and PNG read back whole | {len(valid)} of {a.frames} |")
    print(f"| frames renamed into place twice (journal) | {len(twice)} {twice[:10] if twice else ''} |")
    print(f"| complete frames without a journal line (killed between rename and line) | {len(unlogged)} |")
    print(f"| workers killed (SIGKILL) and restarted | {len(cluster.killed)} |")
    for role in ("scheduler", "client"):
        first, last = span(role)
        growth = (last - first) / first if first > 0 else float("nan")
        print(f"| {role} resident size, first fifth → last fifth (median) | {first:.0f} → {last:.0f} MiB "
              f"({100 * growth:+.1f} %) |")
        if not (growth <= a.max_growth):
            ok = False
    if cluster.killed:
        ages = [age for _, age, _ in cluster.killed]
        mbs = [mb for _, _, mb in cluster.killed if mb > 0]
        old = [mb for _, age, mb in cluster.killed if age >= statistics.median(ages) and mb > 0]
        young = [mb for _, age, mb in cluster.killed if age < statistics.median(ages) and mb > 0]
        print(f"| worker resident size at its kill (median; younger / older than {statistics.median(ages):.0f} s) | "
              f"{statistics.median(mbs):.0f} MiB ({statistics.median(young or [0]):.0f} / "
              f"{statistics.median(old or [0]):.0f}) |")
    print(f"\nfolder: {tmp}")
    if not a.keep:
        shutil.rmtree(tmp, ignore_errors=True)
    print("soak: " + ("ok" if ok else "FAILED"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
