"""The frame watchdog (issue 15, deliverable 6): with ``--frameTimeout`` a frame that runs
too long (here an effect whose loop count is animated up at frame 2) is reported as failed,
its worker process is replaced, and the range goes on."""
from __future__ import annotations

import json
import time

import OpenImageIO as oiio
from conftest import run_cli
from stages import effect_stage

STAGE = effect_stage("slow.glsl", inputs="float inputs:n.timeSamples = {1: 1, 2: 65000, 3: 1}",
                     header="startTimeCode = 1\n    endTimeCode = 3")


def slow_effect() -> str:
    # llvmpipe caps a loop at 65535 iterations: the cost is in the body (150 dependent sins)
    body = " ".join(f"acc = sin(acc * 1.0001 + 0.{k % 9 + 1});" for k in range(150))
    return ("// @param float n = 1\nvec4 hdfx_effect(EffectInput e) {\n"
            "    float acc = e.position.x;\n    int count = int(hdfx_param(PARAM_n).x);\n"
            f"    for (int i = 0; i < count; i++) {{ {body} }}\n"
            "    return vec4(vec3(0.5 + 0.01 * acc), 1.0);\n}\n")


def test_a_frame_past_the_timeout_fails_and_the_range_goes_on(tmp_path):
    (tmp_path / "slow.glsl").write_text(slow_effect())
    stage = tmp_path / "s.usda"
    stage.write_text(STAGE)
    stats = tmp_path / "stats.json"
    t0 = time.monotonic()
    proc = run_cli("render", str(stage), str(tmp_path / "out" / "f.####.exr"), "--frames",
                   "1:3", "--imageWidth", "32", "--aa", "1", "--frameTimeout", "8", "--quiet",
                   "--stats", str(stats), timeout=240)
    wall = time.monotonic() - t0
    assert proc.returncode == 2, proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("hdfx: error:")]
    assert len(errors) == 1 and "frame 2" in errors[0] and "--frameTimeout" in errors[0]
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["f.0001.exr", "f.0003.exr"]
    for name in ("f.0001.exr", "f.0003.exr"):
        px = oiio.ImageBuf(str(tmp_path / "out" / name)).get_pixels(oiio.FLOAT)
        assert px[16, 16, 3] > 0.99 and 0.4 < px[16, 16, 0] < 0.6
    s = json.loads(stats.read_text())
    assert [f["frame"] for f in s["frames_failed"]] == [2.0]
    assert 3.0 in [f["frame"] for f in s["frames"]]
    assert wall < 120, f"the watchdog should bound the run ({wall:.0f} s)"


def test_frame_timeout_must_be_positive(tmp_path):
    stage = tmp_path / "s.usda"
    stage.write_text(STAGE)
    proc = run_cli("render", str(stage), str(tmp_path / "o.exr"), "--frameTimeout", "0")
    assert proc.returncode == 2 and "--frameTimeout" in proc.stderr
