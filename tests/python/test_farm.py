"""Shots on a Dask distributed cluster (cumulo.farm) over loopback: a
LocalCluster of two worker processes renders a shot, one worker is killed
with SIGKILL mid-shot and every frame still completes, written exactly once;
an unreachable scheduler is an error within the timeout, not a hang."""
from __future__ import annotations

import collections
import math
import os
import shutil
import signal
import subprocess
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

import cumulo
from cumulo import _imageio, io
from cumulo import render as rn
from cumulo import shot as sh
from cumulo import farm

from conftest import error_line


def orbit(scene, frame):
    a = math.radians(20 * frame)
    scene.camera.position = (6 * math.sin(a), 0.3, 6 * math.cos(a))


@pytest.fixture(scope="module")
def blob_vdb(tmp_path_factory) -> Path:
    n = 24
    idx = np.indices((n, n, n), dtype=np.float64) - (n - 1) / 2
    a = np.exp(-(idx ** 2).sum(axis=0) / (2 * 4.0 ** 2)).astype(np.float32)
    a[a < 1e-3] = 0.0
    path = tmp_path_factory.mktemp("vol") / "blob.vdb"
    io.write_vdb(path, {"density": io.dense_to_grid(a, voxel_size=0.1, origin=(-12, -12, -12))})
    return path


def make_shot(vdb, out: Path, frames="1-6", width=48, height=32, step=1.0) -> sh.Shot:
    scene = rn.Scene(volume=str(vdb), camera=rn.Camera(position=(0, 0.3, 6), fov=35, width=width, height=height),
                     lights=[rn.Light("key", direction=(-0.5, -1, -0.3), resolution=(32, 32, 32)),
                             rn.Light("fill", type="spot", position=(4, 1, 4), direction=(-4, -1, -4), cone=25,
                                      resolution=(32, 32, 32))],
                     settings=rn.RenderSettings(K=4.0, step=step, **rn.THESIS_LOOK))
    return sh.Shot(scene, frames=frames, exr=out / "f.####.exr", png=out / "f.####.png", per_frame=orbit)


def journal_frames(path: Path):
    return [int(l.split("\t")[0]) for l in path.read_text().splitlines()]


def all_valid(shot: sh.Shot) -> bool:
    for f in shot.frames:
        s = shot.scene_for(f)
        if not sh.outputs_complete(shot.outputs_for(f), s.camera.width, s.camera.height)[0]:
            return False
    return True


@pytest.fixture(scope="module")
def cluster():
    c = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                 dashboard_address=None)
    try:
        yield c
    finally:
        c.close()


def test_cluster_renders_a_shot_like_one_process(cluster, blob_vdb, tmp_path):
    shot = make_shot(blob_vdb, tmp_path / "farm")
    t0 = time.perf_counter()
    rep = sh.render_shot(shot, scheduler=cluster.scheduler_address, journal=tmp_path / "journal.txt")
    print(f"\nLocalCluster, 2 workers: {rep.summary()} ({time.perf_counter() - t0:.2f} s)")
    assert rep.rendered == [1, 2, 3, 4, 5, 6] and rep.ok
    assert len({r.worker for r in rep.results.values()}) >= 1
    assert sorted(journal_frames(tmp_path / "journal.txt")) == [1, 2, 3, 4, 5, 6]
    assert all_valid(shot)
    # the frames are the ones a single process renders
    local = make_shot(blob_vdb, tmp_path / "local", frames="2,5")
    sh.render_shot(local)
    for f in (2, 5):
        np.testing.assert_array_equal(_imageio.read_image(str(tmp_path / "farm" / f"f.{f:04d}.exr")).array,
                                      _imageio.read_image(str(tmp_path / "local" / f"f.{f:04d}.exr")).array)
    # resumed on the cluster: nothing to do
    again = sh.render_shot(shot, scheduler=cluster.scheduler_address)
    assert again.skipped == [1, 2, 3, 4, 5, 6] and again.rendered == []


def test_cluster_task_rechecks_so_a_frame_is_not_written_twice(cluster, blob_vdb, tmp_path):
    """A task whose frame was finished meanwhile (a retry, a rescheduled
    task) skips it: the worker-side check."""
    shot = make_shot(blob_vdb, tmp_path / "out", frames="1-2")
    sh.render_shot(shot)
    job = sh.FrameJob(1, shot.scene_for(1), shot.outputs_for(1), 48, 32, journal=str(tmp_path / "j.txt"))
    with distributed.Client(cluster.scheduler_address, set_as_default=False) as c:
        r = c.submit(farm._task, job, pure=False).result()
    assert r.status == "skipped" and not (tmp_path / "j.txt").exists()


def test_a_worker_killed_mid_shot_loses_no_frame_and_writes_each_once(cluster, blob_vdb, tmp_path):
    n = 8
    # Frames of ~0.3 s: long enough that both workers are seen at work
    # before one is killed (at 0.1 s a frame, one worker could finish the
    # first two while the other still held its first).
    shot = make_shot(blob_vdb, tmp_path / "out", frames=f"1-{n}", width=320, height=200, step=0.1)
    journal = tmp_path / "journal.txt"
    killed = {}
    seen = set()
    with distributed.Client(cluster.scheduler_address, set_as_default=False) as c:
        pids = c.run(os.getpid)

        def progress(done, total, r):
            if r.status == "rendered":
                seen.add(r.worker)
            # Kill once both workers have rendered a frame, or by mid-shot.
            if killed or r.status != "rendered" or done < 2 or (len(seen) < 2 and done < n // 2):
                return
            busy = {w: ks for w, ks in c.processing().items() if ks and w in pids}
            victim = next(iter(busy), None) or next(iter(pids))
            os.kill(pids[victim], signal.SIGKILL)
            killed.update(worker=victim, pid=pids[victim], tasks=list(busy.get(victim, [])), after=done)

        rep = sh.render_shot(shot, scheduler=cluster.scheduler_address, journal=journal, progress=progress)
    print(f"\nkilled {killed}; {rep.summary()}")
    assert killed, "no worker was killed"
    assert rep.ok and sorted(rep.rendered + rep.skipped) == list(range(1, n + 1)), rep.failed
    counts = collections.Counter(journal_frames(journal))
    assert set(counts.values()) == {1}, counts                     # exactly one rename per frame
    # (a worker killed between its rename and its journal line leaves a frame
    # without a line; the rescheduled task then finds it complete and skips it)
    unlogged = set(range(1, n + 1)) - set(counts)
    assert len(unlogged) <= 1 and unlogged <= set(rep.skipped), (unlogged, rep.skipped)
    assert all_valid(shot)
    assert len({r.worker for r in rep.results.values()}) >= 2


def test_unreachable_scheduler_errors_within_the_timeout(blob_vdb, tmp_path):
    shot = make_shot(blob_vdb, tmp_path / "out")
    t0 = time.monotonic()
    with pytest.raises(cumulo.IoError, match=r"scheduler tcp://127\.0\.0\.1:1: "):
        sh.render_shot(shot, scheduler="tcp://127.0.0.1:1", timeout=1.5)
    assert time.monotonic() - t0 < 6
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").glob("f.*"))
    with pytest.raises(cumulo.InputError, match="expected tcp://HOST:PORT"):
        sh.render_shot(shot, scheduler="tcp://nohost")
    assert farm.check_address("render01:8786") == "tcp://render01:8786"


def test_cli_unreachable_scheduler_exit_2(cli, blob_vdb, tmp_path):
    script = tmp_path / "shot.py"
    script.write_text(
        "from cumulo.render import Scene, Camera, Light\nfrom cumulo.shot import Shot\n"
        f"shot = Shot(Scene(volume={str(blob_vdb)!r}, camera=Camera(width=48, height=32),\n"
        "                 lights=[Light('key', resolution=(32, 32, 32))]), frames='1-3', exr='out/a.####.exr')\n")
    t0 = time.monotonic()
    line = error_line(cli("shot", script, "--scheduler", "tcp://127.0.0.1:1", "--timeout", "2"))
    elapsed = time.monotonic() - t0
    assert "scheduler tcp://127.0.0.1:1: cannot connect" in line
    assert elapsed < 10, elapsed
    line = error_line(cli("shot", script, "--scheduler", "http://x:1"))
    assert "expected tcp://HOST:PORT" in line


# ---- a farm only its owners can use: TLS ------------------------------------------------


def _openssl(*args):
    subprocess.run(["openssl", *args], check=True, capture_output=True)


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    """A CA, and one certificate it signs for 127.0.0.1 (scheduler, workers
    and client alike), made with the openssl CLI; plus a second CA's
    certificate the cluster does not trust."""
    if shutil.which("openssl") is None:
        pytest.skip("openssl not found")
    d = tmp_path_factory.mktemp("tls")
    for ca in ("ca", "rogue_ca"):
        _openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj", f"/CN=cumulo test {ca}",
                 "-keyout", str(d / f"{ca}.key"), "-out", str(d / f"{ca}.pem"))
    (d / "san.cnf").write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n")
    for name, ca in (("node", "ca"), ("rogue", "rogue_ca")):
        _openssl("req", "-newkey", "rsa:2048", "-nodes", "-subj", "/CN=127.0.0.1", "-keyout", str(d / f"{name}.key"),
                 "-out", str(d / f"{name}.csr"))
        _openssl("x509", "-req", "-in", str(d / f"{name}.csr"), "-CA", str(d / f"{ca}.pem"), "-CAkey",
                 str(d / f"{ca}.key"), "-CAcreateserial", "-days", "2", "-extfile", str(d / "san.cnf"),
                 "-out", str(d / f"{name}.pem"))
    return d


def test_a_tls_cluster_renders_for_a_client_with_a_certificate_and_refuses_others(certs, blob_vdb, tmp_path):
    from distributed.security import Security
    ca, cert, key = str(certs / "ca.pem"), str(certs / "node.pem"), str(certs / "node.key")
    sec = Security(tls_ca_file=ca, tls_scheduler_cert=cert, tls_scheduler_key=key, tls_worker_cert=cert,
                   tls_worker_key=key, tls_client_cert=cert, tls_client_key=key, require_encryption=True)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  protocol="tls://", security=sec, dashboard_address=":0") as c:
        address = c.scheduler_address
        assert address.startswith("tls://")
        shot = make_shot(blob_vdb, tmp_path, frames="1-2")
        rep = sh.render_shot(shot, scheduler=address, security=farm.security(ca, cert, key))
        assert rep.rendered == [1, 2] and all_valid(shot)
        # A certificate from another CA, or none at all, does not get in.
        with pytest.raises(cumulo.IoError, match="cannot connect"):
            farm.connect(address, timeout=5, security=farm.security(ca, str(certs / "rogue.pem"),
                                                                     str(certs / "rogue.key")))
        with pytest.raises(cumulo.IoError):
            farm.connect(address.replace("tls://", "tcp://"), timeout=5)


def test_tls_options_go_together_and_name_a_missing_file(certs):
    with pytest.raises(cumulo.InputError, match="missing: key"):
        farm.security(str(certs / "ca.pem"), str(certs / "node.pem"))
    with pytest.raises(cumulo.IoError, match="nope.pem: no such file"):
        farm.security(str(certs / "ca.pem"), "nope.pem", str(certs / "node.key"))


def test_a_plain_tcp_scheduler_beyond_the_loopback_gives_a_warning():
    with pytest.warns(farm.OpenSchedulerWarning, match="tls://"):
        farm.warn_if_open("tcp://10.1.2.3:8786")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        farm.warn_if_open("tcp://127.0.0.1:8786")
        farm.warn_if_open("tcp://localhost:8786")
        farm.warn_if_open("tls://10.1.2.3:8786")
