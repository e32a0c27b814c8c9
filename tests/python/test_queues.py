"""Queue managers (cumulo.queues, ``cumulo farm``): an Open Job Description
template validated by openjd-model and run task by task, an OpenCue outline
serialised without a Cuebot and its chunks run as OpenCue would substitute
them, Deadline and Tractor job files; each task's command renders exactly
its frames."""
from __future__ import annotations

import shlex
import subprocess
import sys
import xml.etree.ElementTree as Et
from pathlib import Path

import numpy as np
import pytest

from cumulo import InputError, io, queues
from cumulo.frames import parse_frames

from conftest import error_line

SCRIPT = '''\
from cumulo.render import Scene, Camera, Light, RenderSettings
from cumulo.shot import Shot

def per_frame(scene, frame):
    scene.camera.position = (0.1 * frame, 0.3, 6)

scene = Scene(volume={vdb!r}, camera=Camera(position=(0, 0.3, 6), fov=35, width=24, height=16),
              lights=[Light("key", direction=(-0.5, -1, -0.3), resolution=(24, 24, 24))],
              settings=RenderSettings(K=4, multiple_scattering="none", phase="isotropic"))
shot = Shot(scene, frames={frames!r}, exr="out/q.####.exr", per_frame=per_frame)
'''


@pytest.fixture(scope="module")
def vdb(tmp_path_factory) -> Path:
    n = 16
    idx = np.indices((n, n, n), dtype=np.float64) - (n - 1) / 2
    a = np.exp(-(idx ** 2).sum(axis=0) / 18.0).astype(np.float32)
    a[a < 1e-3] = 0
    p = tmp_path_factory.mktemp("qvol") / "blob.vdb"
    io.write_vdb(p, {"density": io.dense_to_grid(a, voxel_size=0.1, origin=(-8, -8, -8))})
    return p


def script(folder: Path, vdb: Path, frames="1-8") -> Path:
    p = folder / "shot.py"
    p.write_text(SCRIPT.format(vdb=str(vdb), frames=frames))
    return p


def rendered(folder: Path):
    return sorted(int(q.name.split(".")[1]) for q in (folder / "out").glob("q.*.exr")) \
        if (folder / "out").is_dir() else []


def run_task(argv):
    """A task's command line, with `cumulo` as this interpreter's cumulo."""
    assert argv[0] == "cumulo"
    p = subprocess.run([sys.executable, "-m", "cumulo", *argv[1:]], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    return p


@pytest.mark.parametrize("spec,chunk", [("1-48", 10), ("1-48x2", 5), ("1-10,20,30-40x5", 3), ("7", 4)])
def test_chunks_cover_every_frame_once_in_order(spec, chunk):
    frames = parse_frames(spec)
    chunks = queues.frame_chunks(frames, chunk)
    flat = [f for c in chunks for f in parse_frames(c)]
    assert flat == frames
    assert all(len(parse_frames(c)) <= chunk for c in chunks) and len(chunks) == -(-len(frames) // chunk)
    with pytest.raises(InputError, match="--chunk must be >= 1"):
        queues.frame_chunks(frames, 0)


def test_openjd_template_validates_and_its_tasks_render_their_frames(cli, vdb, tmp_path):
    openjd = pytest.importorskip("openjd.model")
    yaml = pytest.importorskip("yaml")
    p = script(tmp_path, vdb, "1-7")
    r = cli("farm", "openjd", p, "--chunk", "3", "-o", tmp_path / "job.yaml")
    assert r.returncode == 0, r.stderr
    assert "7 frames (1-7), 3 tasks" in r.stdout
    template = yaml.safe_load((tmp_path / "job.yaml").read_text())
    job = openjd.create_job(job_template=openjd.decode_job_template(template=template), job_parameter_values={})
    step = job.steps[0]
    tasks = [{k: v.value for k, v in t.items()} for t in openjd.StepParameterSpaceIterator(space=step.parameterSpace)]
    assert [t["Frames"] for t in tasks] == ["1-3", "4-6", "7"]
    params = {k: v.value for k, v in job.parameters.items()}
    assert params["ShotScript"] == str(p)
    action = template["steps"][0]["script"]["actions"]["onRun"]
    assert action["cancelation"]["mode"] == "NOTIFY_THEN_TERMINATE"   # SIGTERM, then SIGKILL
    # Run the second task as a runner would: the format strings resolved.
    subst = {"{{Param.Cumulo}}": params["Cumulo"], "{{Param.ShotScript}}": params["ShotScript"],
             "{{Task.Param.Frames}}": tasks[1]["Frames"]}
    argv = [subst.get(a, a) for a in [action["command"]] + action["args"]]
    run_task(argv)
    assert rendered(tmp_path) == [4, 5, 6]
    # A requeued task renders nothing twice: its frames are complete.
    assert "0 rendered, 3 skipped" in run_task(argv).stdout
    assert rendered(tmp_path) == [4, 5, 6]
    # An invalid template is refused by openjd-model's own rules.
    template["steps"][0]["name"] = ""
    with pytest.raises(InputError, match="invalid Open Job Description template"):
        queues.write_openjd(tmp_path / "bad.yaml", template)
    assert not (tmp_path / "bad.yaml").exists()


def test_openjd_json_and_bad_input(cli, vdb, tmp_path):
    pytest.importorskip("openjd.model")
    p = script(tmp_path, vdb)
    r = cli("farm", "openjd", p, "--frames", "2-5", "-o", tmp_path / "job.json")
    assert r.returncode == 0, r.stderr
    import json
    assert json.loads((tmp_path / "job.json").read_text())["steps"][0]["parameterSpace"][
        "taskParameterDefinitions"][0]["range"] == ["2-5"]
    assert "--chunk must be >= 1" in error_line(cli("farm", "openjd", p, "--chunk", "0", "-o", tmp_path / "j.yaml"))
    assert "no such file" in error_line(cli("farm", "openjd", tmp_path / "nope.py", "-o", tmp_path / "j.yaml"))
    assert ".yaml, .yml or .json" in error_line(cli("farm", "openjd", p, "-o", tmp_path / "j.txt"))
    assert not (tmp_path / "j.yaml").exists() and not (tmp_path / "j.txt").exists()


@pytest.mark.parametrize("spec,chunk,token", [("1-8", 3, "#FRAME_START#-#FRAME_END#"),
                                              ("1-9x2", 2, "#FRAME_START#-#FRAME_END#x2"),
                                              ("1-3,7", 5, "#IFRAME#")])
def test_opencue_outline_without_a_cuebot(vdb, tmp_path, spec, chunk, token):
    pytest.importorskip("outline")
    p = script(tmp_path, vdb, spec)
    frames = parse_frames(spec)
    ol = queues.opencue_outline(p, frames, chunk=chunk)
    spec_xml = queues.opencue_spec(ol, show="clouds", shot="sh010", user="artist")
    layer = Et.fromstring(spec_xml).find("./job/layers/layer")
    cmd, rng, ch = layer.findtext("cmd"), layer.findtext("range"), int(layer.findtext("chunk"))
    assert token in cmd and parse_frames(rng) == frames
    assert ch == (1 if token == "#IFRAME#" else chunk)
    # What OpenCue's RQD runs for the first chunk: the frame set chunked in
    # order, the tokens replaced.
    first = frames[:ch]
    line = (cmd.replace("#FRAME_START#", str(first[0])).replace("#FRAME_END#", str(first[-1]))
            .replace("#IFRAME#", str(first[0])))
    run_task(shlex.split(line))
    assert rendered(tmp_path) == first


def test_opencue_cli_writes_the_spec(cli, vdb, tmp_path):
    pytest.importorskip("outline")
    p = script(tmp_path, vdb)
    r = cli("farm", "opencue", p, "--show", "clouds", "--shot", "sh010", "-o", tmp_path / "job.xml")
    assert r.returncode == 0, r.stderr
    text = (tmp_path / "job.xml").read_text()
    assert "<show>clouds</show>" in text and "<range>1-8</range>" in text and "<chunk>10</chunk>" in text
    assert "give -o job.xml, --submit" in error_line(cli("farm", "opencue", p, "--show", "a", "--shot", "b"))


def test_missing_pyoutline_is_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "outline", None)
    with pytest.raises(InputError, match=r"pip install 'cumulo\[opencue\]'"):
        queues.opencue_outline("shot.py", [1, 2], chunk=1)


def test_deadline_and_tractor_jobs(cli, vdb, tmp_path):
    p = script(tmp_path, vdb, "1-5")
    r = cli("farm", "deadline", p, "--chunk", "2", "-o", tmp_path / "dl")
    assert r.returncode == 0, r.stderr
    job = dict(l.split("=", 1) for l in (tmp_path / "dl" / "job_info.job").read_text().splitlines())
    plug = dict(l.split("=", 1) for l in (tmp_path / "dl" / "plugin_info.job").read_text().splitlines())
    assert (job["Plugin"], job["Frames"], job["ChunkSize"]) == ("CommandLine", "1-5", "2")
    assert plug["Executable"] == "cumulo" and "--frames <STARTFRAME>-<ENDFRAME>" in plug["Arguments"]
    # Deadline's substitution for the task of frames 3-4.
    run_task(["cumulo"] + shlex.split(plug["Arguments"].replace("<STARTFRAME>", "3").replace("<ENDFRAME>", "4")))
    assert rendered(tmp_path) == [3, 4]

    r = cli("farm", "tractor", p, "--chunk", "2", "-o", tmp_path / "job.alf")
    assert r.returncode == 0, r.stderr
    alf = (tmp_path / "job.alf").read_text()
    assert alf.startswith("##AlfredToDo 3.0") and alf.count("Task -title") == 3
    assert "{frames 1-2}" in alf and "{frames 5}" in alf and alf.count("{") == alf.count("}")
    assert f"{{{p}}}" in alf
