"""The frame watchdog (issue 15, deliverable 6): with ``--frameTimeout`` a frame that runs
too long (here an effect whose loop count is animated up at frame 2) is reported as failed,
its worker process is replaced, and the range goes on."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import OpenImageIO as oiio
from conftest import run_cli
from stages import SLOW_AT_FRAME_2, effect_stage, slow_effect

STAGE = effect_stage("slow.glsl", inputs=SLOW_AT_FRAME_2,
                     header="startTimeCode = 1\n    endTimeCode = 3")


def test_a_frame_past_the_timeout_fails_and_the_range_goes_on(tmp_path):
    proc, s, wall = _render_slow(tmp_path, "--frames", "1:3", "--frameTimeout", "8")
    assert proc.returncode == 2, proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("hdfx: error:")]
    assert len(errors) == 1 and "frame 2" in errors[0] and "--frameTimeout" in errors[0]
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["f.0001.exr", "f.0003.exr"]
    for name in ("f.0001.exr", "f.0003.exr"):
        px = oiio.ImageBuf(str(tmp_path / "out" / name)).get_pixels(oiio.FLOAT)
        assert px[16, 16, 3] > 0.99 and 0.4 < px[16, 16, 0] < 0.6
    assert [f["frame"] for f in s["frames_failed"]] == [2.0]
    assert "--frameTimeout 8 s" in s["frames_failed"][0]["reason"]
    # frame 1 was rendered by the worker that was killed at frame 2: its record stays
    assert [f["frame"] for f in s["frames"]] == [1.0, 3.0] and s["frames_rendered"] == 2
    assert wall < 120, f"the watchdog should bound the run ({wall:.0f} s)"


def test_frame_timeout_must_be_a_number_of_seconds(tmp_path):
    stage = tmp_path / "s.usda"
    stage.write_text(STAGE)
    for value in ("-1", "nan"):
        proc = run_cli("render", str(stage), str(tmp_path / "o.exr"), "--frameTimeout", value)
        assert proc.returncode == 2 and "--frameTimeout" in proc.stderr, proc.stderr
        assert "Traceback" not in proc.stderr
    proc = run_cli("render", str(stage), str(tmp_path / "f.#.exr"), "--frames", "1:2",
                   env={"HDFX_FRAME_TIMEOUT": "soon"})
    assert proc.returncode == 2 and "HDFX_FRAME_TIMEOUT" in proc.stderr, proc.stderr


def _render_slow(tmp_path, *flags, env=None):
    (tmp_path / "slow.glsl").write_text(slow_effect())
    stage = tmp_path / "s.usda"
    stage.write_text(STAGE)
    stats = tmp_path / "stats.json"
    t0 = time.monotonic()
    proc = run_cli("render", str(stage), str(tmp_path / "out" / "f.####.exr"), "--imageWidth",
                   "32", "--aa", "1", "--quiet", "--stats", str(stats), *flags, env=env,
                   timeout=240)
    return proc, (json.loads(stats.read_text()) if stats.exists() else None), \
        time.monotonic() - t0


def test_a_range_runs_under_the_default_watchdog(tmp_path):
    """Without --frameTimeout a range is supervised (the default: first frame 600 s, then
    10x the slowest frame, at least 120 s); one frame, --frameTimeout 0 and
    HDFX_FRAME_TIMEOUT=0 are not, and the frames are the same bits either way."""
    proc, stats, _ = _render_slow(tmp_path, "--frames", "1,3")
    assert proc.returncode == 0, proc.stderr
    assert stats["watchdog"]["timeout"] == "auto" and stats["watchdog"]["workers"] == 1
    assert [f["frame"] for f in stats["frames"]] == [1.0, 3.0]
    assert stats["frames_failed"] == [] and stats["frames_rendered"] == 2
    supervised = _pixels(tmp_path / "out" / "f.0003.exr")
    for flags, env in ((("--frames", "1,3", "--frameTimeout", "0"), None),
                       (("--frames", "1,3"), {"HDFX_FRAME_TIMEOUT": "0"}),
                       (("--frames", "3"), None)):
        proc, stats, _ = _render_slow(tmp_path, *flags, env=env)
        assert proc.returncode == 0, proc.stderr
        assert "watchdog" not in stats, flags
        assert (_pixels(tmp_path / "out" / "f.0003.exr") == supervised).all()
    assert stats["frames_rendered"] == 1


def _pixels(path):
    return oiio.ImageBuf(str(path)).get_pixels(oiio.FLOAT)


def test_default_timeout_from_the_environment_bounds_a_range(tmp_path):
    """HDFX_FRAME_TIMEOUT sets the default for ranges: no flag given, the runaway frame 2
    fails, the range goes on. The stats keep the frame the killed worker rendered before
    (frame 1) and list frame 2 as failed with its cause."""
    proc, stats, wall = _render_slow(tmp_path, "--frames", "1:3",
                                     env={"HDFX_FRAME_TIMEOUT": "10"})
    assert proc.returncode == 2, proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("hdfx: error:")]
    assert len(errors) == 1 and "frame 2" in errors[0] and "1 of 3" in errors[0], proc.stderr
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["f.0001.exr", "f.0003.exr"]
    assert [f["frame"] for f in stats["frames"]] == [1.0, 3.0]   # frame 1: the killed worker's
    assert all(f["ms"]["total"] > 0 for f in stats["frames"])
    assert [f["frame"] for f in stats["frames_failed"]] == [2.0]
    assert "--frameTimeout 10 s" in stats["frames_failed"][0]["reason"]
    assert stats["watchdog"] == {"timeout": 10.0, "workers": 2, "frames_timed_out": [2.0]}
    assert stats["frames_rendered"] == 2
    assert wall < 120


def test_the_automatic_limit():
    from hdfx.output.watchdog import frame_limit

    assert frame_limit("auto", None) == 600          # the first frame: start-up included
    assert frame_limit("auto", 0.05) == 120          # the floor
    assert frame_limit("auto", 30.0) == 300          # 10x the slowest frame so far
    assert frame_limit("auto", 0.05, first=True) == 600     # a replacement worker's first
    assert frame_limit("auto", 90.0, first=True) == 900
    assert frame_limit(7.5, None) == frame_limit(7.5, 100.0) == 7.5


def test_sigterm_to_the_supervisor_ends_its_worker(tmp_path):
    """A supervised range stopped with SIGTERM leaves no worker behind (it is passed the
    signal; a SIGKILLed supervisor's worker dies by PR_SET_PDEATHSIG)."""
    (tmp_path / "slow.glsl").write_text(slow_effect())
    stage = tmp_path / "s.usda"
    stage.write_text(STAGE.replace("2: 65000", "2: 30000"))
    out = tmp_path / "out"
    for sig in (signal.SIGTERM, signal.SIGKILL):
        proc = subprocess.Popen([sys.executable, "-m", "hdfx.cli", "render", str(stage),
                                 str(out / f"{sig.name}.####.exr"), "--frames", "1:3",
                                 "--imageWidth", "32", "--aa", "1", "--quiet"],
                                stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 120
        while not (out / f"{sig.name}.0001.exr").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        children = _children(proc.pid)
        assert len(children) == 1, children          # the worker, rendering frame 2
        proc.send_signal(sig)
        assert proc.wait(timeout=60) == -sig
        deadline = time.monotonic() + 30
        while os.path.exists(f"/proc/{children[0]}") and time.monotonic() < deadline:
            if _state(children[0]) == "Z":
                break
            time.sleep(0.05)
        assert not os.path.exists(f"/proc/{children[0]}") or _state(children[0]) == "Z"
        assert not (out / f"{sig.name}.0002.exr").exists()


def _children(pid: int) -> list[int]:
    with open(f"/proc/{pid}/task/{pid}/children") as f:
        return [int(p) for p in f.read().split()]


def _state(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "gone"
