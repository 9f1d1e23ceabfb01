"""Farm rendering: a 2-worker Dask cluster (worker processes, one killed mid-chunk), a
resumed LocalCluster run with a movie, and `hdfx farm plan`'s chunk commands and Open Job
Description template - each compared bit for bit with one single-process render."""
from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
import threading

import numpy as np
import OpenImageIO as oiio
import pytest
from conftest import run_cli
from stages import SLOW_AT_FRAME_2, effect_stage, slow_effect

pytest.importorskip("distributed")

CUBE = """#usda 1.0
(
    startTimeCode = 1
    endTimeCode = 12
    framesPerSecond = 12
)
def Mesh "cube" {
    int[] faceVertexCounts = [4,4,4,4,4,4]
    int[] faceVertexIndices = [0,1,3,2, 2,3,5,4, 4,5,7,6, 6,7,1,0, 1,7,5,3, 6,0,2,4]
    point3f[] points = [(-1,-1,1),(1,-1,1),(-1,1,1),(1,1,1),(-1,1,-1),(1,1,-1),(-1,-1,-1),(1,-1,-1)]
    uniform token subdivisionScheme = "none"
    color3f[] primvars:displayColor = [(0.9,0.3,0.1)]
    double3 xformOp:rotateXYZ.timeSamples = {1: (0,0,0), 12: (30,120,0)}
    uniform token[] xformOpOrder = ["xformOp:rotateXYZ"]
}
def DistantLight "sun" {
    float inputs:intensity = 2
    float inputs:angle = 2
    bool inputs:normalize = 1
    float3 xformOp:rotateXYZ = (-40, 30, 0)
    uniform token[] xformOpOrder = ["xformOp:rotateXYZ"]
}
def Camera "main_cam" {
    float focalLength = 35
    float horizontalAperture = 36
    float verticalAperture = 27
    double3 xformOp:translate = (0,0,8)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""
FRAMES = list(range(1, 13))
WIDTH = "96"


def pixels(path) -> np.ndarray:
    buf = oiio.ImageBuf(str(path))
    assert not buf.has_error, buf.geterror()
    return buf.get_pixels(oiio.UINT8)


@pytest.fixture(scope="module")
def single_run(tmp_path_factory):
    """The reference: one process renders 1:12 (and its movie)."""
    root = tmp_path_factory.mktemp("farm")
    stage = root / "cube.usda"
    stage.write_text(CUBE)
    out = root / "single"
    proc = run_cli("render", str(stage), str(out / "f.####.png"), "--frames", "1:12", "-w",
                   WIDTH, "--movie", str(out / "m.mp4"), "-q")
    assert proc.returncode == 0, proc.stderr
    return stage, out


def assert_same_frames(a, b):
    for f in FRAMES:
        pa, pb = pixels(a / f"f.{f:04d}.png"), pixels(b / f"f.{f:04d}.png")
        assert pa.shape == (72, 96, 4)
        assert np.array_equal(pa, pb), f"frame {f} differs"
    # a lit cube (not a black frame), and not one picture: the cube turns
    assert pixels(a / "f.0001.png")[..., :3].max() > 100
    assert not np.array_equal(pixels(a / "f.0001.png"), pixels(a / "f.0012.png"))


def test_cluster_with_a_worker_killed_mid_chunk_matches_a_single_run(single_run, tmp_path):
    from distributed import Client, LocalCluster

    stage, ref = single_run
    out = tmp_path / "farm"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        killed: list[dict] = []
        lock = threading.Lock()

        def on_event(event):
            msg = event[1]
            with lock:
                # the first frame written of a chunk with frames still to go: kill its worker
                if not killed and msg.get("event") == "frame":
                    killed.append(msg)
                    os.kill(msg["pid"], signal.SIGKILL)

        client.subscribe_topic("hdfx-progress", on_event)
        proc = subprocess.run(
            [sys.executable, "-m", "hdfx.cli", "render", str(stage), str(out / "f.####.png"),
             "--frames", "1:12", "-w", WIDTH, "--scheduler", cluster.scheduler_address,
             "--chunk", "4", "--stats", str(tmp_path / "s.json")],
            capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert killed, "no frame event reached the test's client"
    stats = json.loads((tmp_path / "s.json").read_text())
    assert stats["farm"]["chunks"] == 3 and stats["farm"]["workers"] == 2
    assert stats["farm"]["chunks_restarted"] >= 1, proc.stderr
    assert "restarted on worker" in proc.stderr
    # every frame reported once, in the same per-frame line format as a single run
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("frame ")]
    assert len(lines) == 12 and lines[-1].startswith("frame 12/12 written")
    assert stats["frames_rendered"] >= 12
    assert_same_frames(ref, out)
    assert [p.name for p in out.iterdir() if ".tmp-" in p.name] == []


def test_resumed_local_cluster_run_gives_the_single_runs_frames_and_movie(single_run,
                                                                          tmp_path):
    from hdfx.output.movie import decode_movie

    stage, ref = single_run
    out = tmp_path / "resumed"
    out.mkdir()
    for f in FRAMES[::3]:           # frames 1, 4, 7, 10 "survived" an earlier run
        (out / f"f.{f:04d}.png").write_bytes((ref / f"f.{f:04d}.png").read_bytes())
    proc = run_cli("render", str(stage), str(out / "f.####.png"), "--frames", "1:12", "-w",
                   WIDTH, "--scheduler", "local", "--workers", "2", "--skip-existing",
                   "--movie", str(out / "m.mp4"), "--stats", str(tmp_path / "s.json"),
                   "--log-format", "json")
    assert proc.returncode == 0, proc.stderr
    stats = json.loads((tmp_path / "s.json").read_text())
    assert stats["frames_skipped"] == 4 and stats["frames_rendered"] == 8
    events = [json.loads(ln) for ln in proc.stderr.splitlines() if ln.startswith("{")]
    frames = [e for e in events if e.get("event") == "frame"]
    assert len(frames) == 12 and sum(e["skipped"] for e in frames) == 4
    assert all(e["worker"] for e in frames if not e["skipped"])
    assert_same_frames(ref, out)
    a, b = decode_movie(str(ref / "m.mp4")), decode_movie(str(out / "m.mp4"))
    assert len(a) == len(b) == 12
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert (ref / "m.mp4").read_bytes() == (out / "m.mp4").read_bytes()
    # the movie shows the frames: close to the PNGs (lossy, but not another picture)
    png = pixels(ref / "f.0006.png")[..., :3].astype(float)
    mse = ((a[5].astype(float) - png) ** 2).mean()
    assert 10 * np.log10(255 ** 2 / mse) > 30
    assert stats["movie"]["fps"] == 12.0       # the stage's framesPerSecond


def test_farm_plan_prints_chunk_commands_and_a_valid_openjd_template(single_run, tmp_path):
    from openjd.model import create_job, decode_job_template

    stage, ref = single_run
    out = tmp_path / "plan"
    template = tmp_path / "job.json"
    hdfx = f"{sys.executable} -m hdfx.cli"
    proc = run_cli("farm", "plan", str(stage), str(out / "f.####.png"), "--frames", "1:12",
                   "--chunk", "5", "-w", WIDTH, "--template", str(template), "--hdfx", hdfx)
    assert proc.returncode == 0, proc.stderr
    commands = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    assert len(commands) == 3
    specs = [shlex.split(c)[shlex.split(c).index("--frames") + 1] for c in commands]
    assert specs == ["1:5", "6:10", "11:12"]
    assert not list(out.glob("*.png")) if out.exists() else True     # nothing rendered
    doc = json.loads(template.read_text())
    job = create_job(job_template=decode_job_template(template=doc), job_parameter_values={})
    step = job.steps[0]
    task_params = step.parameterSpace.taskParameterDefinitions
    assert list(task_params["Frames"].range) == specs
    # the middle chunk alone renders the single run's bits for its frames
    cmd = shlex.split(commands[1])
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    rendered = sorted(p.name for p in out.glob("f.*.png"))
    assert rendered == [f"f.{f:04d}.png" for f in range(6, 11)]
    for f in range(6, 11):
        assert np.array_equal(pixels(ref / f"f.{f:04d}.png"), pixels(out / f"f.{f:04d}.png"))


def test_default_chunk_and_worker_namespace(tmp_path):
    from hdfx.cli import build_parser
    from hdfx.farm.dask_farm import default_chunk, job_key, worker_namespace

    assert default_chunk(22, 2) == 3 and default_chunk(3, 4) == 1 and default_chunk(100, 1) == 25
    args = build_parser().parse_args(["render", "s.usda", "out/f.#.png", "-f", "1:9",
                                      "--scheduler", "local", "--chunk", "2", "--movie",
                                      "m.mp4", "--override", "o.usda"])
    ns = worker_namespace(args, None)
    assert os.path.isabs(ns.stage) and os.path.isabs(ns.output) and os.path.isabs(
        ns.override[0])
    assert ns.planFrames == "1:9" and ns.scheduler is None and ns.movie is None
    assert args.scheduler == "local"            # the client's flags are left alone
    assert job_key(ns) == job_key(worker_namespace(args, None))


def test_farm_flag_errors(single_run, tmp_path, capsys):
    from hdfx.cli import main

    stage, _ = single_run
    for flags, words in ((["--scheduler", "foo"], "expected 'local' or a scheduler address"),
                         (["--scheduler", "local", "--chunk", "0"], "--chunk must be >= 1"),
                         (["--scheduler", "tcp://127.0.0.1:1", "--workers", "2"],
                          "--workers is for --scheduler local")):
        rc = main(["render", str(stage), str(tmp_path / "f.####.png"), "-f", "1:3", *flags])
        err = capsys.readouterr().err
        assert rc == 2 and words in err, err


def test_farm_chunks_run_under_the_frame_watchdog(tmp_path):
    """--frameTimeout on a farm: a chunk renders its frames under the watchdog; the runaway
    frame 2 fails, the chunk goes on with frames 3 and 4 (no retry of the chunk: a timeout
    is the frame's failure), the run names the frame and exits 2, and --stats keeps every
    rendered frame's record and the failed frame with its cause."""
    (tmp_path / "slow.glsl").write_text(slow_effect())
    stage = tmp_path / "s.usda"
    stage.write_text(effect_stage("slow.glsl", inputs=SLOW_AT_FRAME_2,
                                  header="startTimeCode = 1\n    endTimeCode = 4"))
    stats = tmp_path / "s.json"
    out = tmp_path / "out"
    proc = run_cli("render", str(stage), str(out / "f.####.exr"), "--frames", "1:4",
                   "--imageWidth", "32", "--aa", "1", "--scheduler", "local", "--workers", "1",
                   "--chunk", "4", "--frameTimeout", "10", "--stats", str(stats), timeout=300)
    assert proc.returncode == 2, proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("hdfx: error:")]
    assert len(errors) == 1 and "1 of 4" in errors[0] and "frame 2" in errors[0], proc.stderr
    assert "--frameTimeout 10 s" in errors[0]
    assert "Traceback" not in proc.stderr and "restarted" not in proc.stderr
    written = [ln for ln in proc.stderr.splitlines() if ln.startswith("frame ")]
    assert len(written) == 3 and not any("f.0002" in ln for ln in written), proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["f.0001.exr", "f.0003.exr", "f.0004.exr"]
    for name in ("f.0001.exr", "f.0004.exr"):
        px = oiio.ImageBuf(str(out / name)).get_pixels(oiio.FLOAT)
        assert px[16, 16, 3] > 0.99 and 0.4 < px[16, 16, 0] < 0.6
    s = json.loads(stats.read_text())
    assert [f["frame"] for f in s["frames"]] == [1.0, 3.0, 4.0]
    assert [f["frame"] for f in s["farm"]["frames_failed"]] == [2.0]
    assert s["farm"]["chunks"] == 1 and s["farm"]["chunks_restarted"] == 0
    assert s["farm"]["render_processes"] == 2         # the killed one and its replacement
    assert s["gl_renderer"]


def test_a_watched_chunk_whose_render_process_dies_is_retried(single_run, tmp_path):
    """Under --frameTimeout a chunk renders in a render process below the Dask worker; one
    SIGKILLed (a crash, not a timeout) fails the task and --retries re-runs the chunk: every
    frame is written, bit for bit those of a single run, exit 0."""
    import time

    from distributed import Client, LocalCluster

    stage, ref = single_run
    out = tmp_path / "farm"
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        worker_pid = list(client.run(os.getpid).values())[0]
        killed: list[int] = []

        def kill_the_first_render_process():
            deadline = time.monotonic() + 120
            while not killed and time.monotonic() < deadline:
                kids = []
                try:
                    for task in os.listdir(f"/proc/{worker_pid}/task"):   # any thread's
                        with open(f"/proc/{worker_pid}/task/{task}/children") as f:
                            kids += f.read().split()
                except OSError:
                    pass
                for child in kids:
                    try:
                        with open(f"/proc/{child}/cmdline", "rb") as c:
                            if b"hdfx.cli" not in c.read():
                                continue
                        os.kill(int(child), signal.SIGKILL)
                        killed.append(int(child))
                    except OSError:
                        pass
                time.sleep(0.01)

        killer = threading.Thread(target=kill_the_first_render_process, daemon=True)
        killer.start()
        proc = subprocess.run(
            [sys.executable, "-m", "hdfx.cli", "render", str(stage), str(out / "f.####.png"),
             "--frames", "1:12", "-w", WIDTH, "--scheduler", cluster.scheduler_address,
             "--chunk", "12", "--frameTimeout", "120", "--stats", str(tmp_path / "s.json")],
            capture_output=True, text=True, timeout=300)
        killer.join(5)
    assert proc.returncode == 0, proc.stderr
    stats = json.loads((tmp_path / "s.json").read_text())
    assert len(killed) == 1, killed
    assert stats["farm"]["chunks_restarted"] == 1 and "restarted on worker" in proc.stderr
    assert stats["farm"]["frames_failed"] == [] and stats["frames_rendered"] == 12
    assert_same_frames(ref, out)
