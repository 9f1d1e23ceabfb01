"""The command line as a user meets it: errors are one line and a non-zero exit, frames
land atomically, and a killed render resumes with --skip-existing."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import OpenImageIO as oiio
import pytest
from conftest import run_cli

CUBE = """#usda 1.0
(
    startTimeCode = 1
    endTimeCode = 40
)
def Mesh "cube" {
    int[] faceVertexCounts = [4,4,4,4,4,4]
    int[] faceVertexIndices = [0,1,3,2, 2,3,5,4, 4,5,7,6, 6,7,1,0, 1,7,5,3, 6,0,2,4]
    point3f[] points = [(-1,-1,1),(1,-1,1),(-1,1,1),(1,1,1),(-1,1,-1),(1,1,-1),(-1,-1,-1),(1,-1,-1)]
    uniform token subdivisionScheme = "none"
    color3f[] primvars:displayColor = [(1,0,0)]
    double3 xformOp:rotateXYZ.timeSamples = {1: (0,0,0), 40: (0,180,0)}
    uniform token[] xformOpOrder = ["xformOp:rotateXYZ"]
}
def Camera "main_cam" {
    float focalLength = 35
    float horizontalAperture = 36
    float verticalAperture = 36
    double3 xformOp:translate = (0,0,8)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""


@pytest.fixture
def cube_stage(tmp_path):
    p = tmp_path / "cube.usda"
    p.write_text(CUBE)
    return p


def one_error_line(proc):
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    errors = [ln for ln in lines if ln.startswith("hdfx: error:")]
    assert len(errors) == 1, proc.stderr
    return errors[0]


def test_missing_stage(tmp_path):
    line = one_error_line(run_cli("render", str(tmp_path / "nope.usda"), str(tmp_path / "o.png")))
    assert "nope.usda" in line and "not found" in line


def test_corrupt_stage(tmp_path):
    bad = tmp_path / "corrupt.usda"
    bad.write_text("#usda 1.0\ndef Mesh \"m\" {\n  int[] faceVertexCounts = [4,\n")
    line = one_error_line(run_cli("render", str(bad), str(tmp_path / "o.png")))
    assert "corrupt.usda" in line


def test_binary_garbage_stage(tmp_path):
    bad = tmp_path / "garbage.usdc"
    bad.write_bytes(os.urandom(512))
    line = one_error_line(run_cli("render", str(bad), str(tmp_path / "o.png")))
    assert "garbage.usdc" in line


def test_bad_frame_spec(cube_stage, tmp_path):
    line = one_error_line(run_cli("render", str(cube_stage), str(tmp_path / "o.####.png"),
                                  "--frames", "1:5x0"))
    assert "1:5x0" in line


def test_frames_need_a_placeholder(cube_stage, tmp_path):
    line = one_error_line(run_cli("render", str(cube_stage), str(tmp_path / "o.png"),
                                  "--frames", "1:3"))
    assert "#" in line


def test_unknown_camera_lists_cameras(cube_stage, tmp_path):
    line = one_error_line(run_cli("render", str(cube_stage), str(tmp_path / "o.png"),
                                  "--camera", "nocam"))
    assert "nocam" in line and "/main_cam" in line


def test_empty_stage(tmp_path):
    empty = tmp_path / "empty.usda"
    empty.write_text("#usda 1.0\n")
    line = one_error_line(run_cli("render", str(empty), str(tmp_path / "o.png")))
    assert "nothing to render" in line


def test_unwritable_output(cube_stage, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")          # a folder path through a regular file (root ignores chmod)
    line = one_error_line(run_cli("render", str(cube_stage), str(blocker / "o.png")))
    assert str(blocker) in line


def test_bad_mesh_is_skipped_with_a_warning(tmp_path):
    stage = tmp_path / "nan.usda"
    stage.write_text(CUBE + """
def Mesh "broken" {
    int[] faceVertexCounts = [3]
    int[] faceVertexIndices = [0,1,7]
    point3f[] points = [(0,0,0),(1,0,0),(nan,1,0)]
}
""")
    out = tmp_path / "o.png"
    proc = run_cli("render", str(stage), str(out), "--imageWidth", "64")
    assert proc.returncode == 0, proc.stderr
    warnings = [ln for ln in proc.stderr.splitlines() if ln.startswith("hdfx: warning:")]
    assert any("/broken" in w for w in warnings), proc.stderr
    assert sum("/broken" in w for w in warnings) == 1
    img = oiio.ImageBuf(str(out)).get_pixels(oiio.FLOAT)
    assert (img[..., 0] > 0.3).mean() > 0.05      # the good cube still renders red


def test_exr_metadata_and_stats(cube_stage, tmp_path):
    out = tmp_path / "r" / "shot.####.exr"
    stats = tmp_path / "stats.json"
    proc = run_cli("render", str(cube_stage), str(out), "--frames", "1,2", "--imageWidth",
                   "80", "--aov", "color", "depth", "primId", "--stats", str(stats))
    assert proc.returncode == 0, proc.stderr
    f1 = tmp_path / "r" / "shot.0001.exr"
    inp = oiio.ImageInput.open(str(f1))
    spec = inp.spec()
    assert spec.format == oiio.HALF and spec.channelnames == ("R", "G", "B", "A")
    w2c = np.array(spec.getattribute("worldToCamera"), float).reshape(4, 4)
    # Camera at z=8: world origin sits 8 units in front of the camera (row-vector matrix).
    assert np.allclose(np.array([0, 0, 0, 1.0]) @ w2c, [0, 0, -8, 1], atol=1e-5)
    assert spec.getattribute("hdfx:frame") == 1.0
    assert spec.getattribute("hdfx:camera") == "/main_cam"
    px = inp.read_image(oiio.FLOAT)
    inp.close()
    assert px[..., 3].max() == 1.0 and px[..., 3].min() == 0.0     # coverage alpha
    # Premultiplied: nothing where nothing was covered (speculars may exceed alpha: HDR).
    assert np.all(px[..., :3][px[..., 3] == 0] == 0)
    depth = oiio.ImageBuf(str(tmp_path / "r" / "shot.0001.depth.exr")).get_pixels(oiio.FLOAT)
    hit = depth[..., 0] > 0
    # The cube's front face is at z=1: camera distance 7 at the centre.
    assert depth[40, 40, 0] == pytest.approx(7.0, abs=0.05)
    assert hit.sum() == (px[..., 3] > 0.5).sum() or abs(int(hit.sum()) - int(
        (px[..., 3] > 0.5).sum())) < 80
    ids = json.loads((tmp_path / "r" / "shot.0001.primId.exr.json").read_text())
    assert "/cube" in ids.values()
    s = json.loads(stats.read_text())
    assert s["gl_renderer"] and s["aa_samples"] >= 1 and s["startup_ms"] > 0
    assert [f["frame"] for f in s["frames"]] == [1.0, 2.0]
    for f in s["frames"]:
        assert set(f["ms"]) >= {"sync", "commit", "shadows", "draw", "resolve", "readback",
                                "write", "total"}
        assert set(f["rebuilt"]) == {"programs", "textures", "buffers", "shadow_maps"}
    first, second = s["frames"]
    assert first["rebuilt"]["programs"] >= 1 and first["rebuilt"]["buffers"] == 1
    # Only the transform animates: frame 2 compiles and uploads nothing.
    assert second["rebuilt"] == {"programs": 0, "textures": 0, "buffers": 0, "shadow_maps": 0}


def test_killed_render_leaves_no_partial_frame_and_resumes(cube_stage, tmp_path):
    out_dir = tmp_path / "frames"
    pattern = str(out_dir / "f.####.exr")
    cmd = [sys.executable, "-m", "hdfx.cli", "render", str(cube_stage), pattern,
           "--frames", "1:40", "--imageWidth", "160", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while time.time() < deadline:
        done = list(out_dir.glob("f.*.exr")) if out_dir.exists() else []
        if len(done) >= 3:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    finished = sorted(p.name for p in out_dir.glob("f.*.exr"))
    assert 3 <= len(finished) < 40, "the render should have been killed mid-range"
    for name in finished:                # every visible frame is complete and readable
        buf = oiio.ImageBuf(str(out_dir / name))
        assert not buf.has_error and buf.get_pixels(oiio.FLOAT).shape == (160, 160, 4)
    mtimes = {n: (out_dir / n).stat().st_mtime_ns for n in finished}
    resumed = run_cli("render", str(cube_stage), pattern, "--frames", "1:40", "--imageWidth",
                      "160", "--skip-existing", "--stats", str(tmp_path / "s.json"))
    assert resumed.returncode == 0, resumed.stderr
    assert sorted(p.name for p in out_dir.glob("f.*.exr")) == [f"f.{i:04d}.exr"
                                                               for i in range(1, 41)]
    assert all((out_dir / n).stat().st_mtime_ns == m for n, m in mtimes.items())
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["frames_skipped"] == len(finished)
    assert s["frames_rendered"] == 40 - len(finished)
    leftovers = [p.name for p in out_dir.iterdir() if ".tmp-" in p.name]
    assert leftovers == []


def test_frame_spec_and_fractional_names(cube_stage, tmp_path):
    proc = run_cli("render", str(cube_stage), str(tmp_path / "o.###.##.png"), "--frames",
                   "1:2x0.5", "--imageWidth", "32", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in tmp_path.glob("o.*.png")) == [
        "o.001.00.png", "o.001.50.png", "o.002.00.png"]


@pytest.mark.parametrize("threaded", [True, False])
def test_frame_writer_writes_every_frame_and_reports_errors(tmp_path, threaded):
    from hdfx.cli import FrameWriter, _write_json_atomic
    from hdfx.errors import OutputError
    from hdfx.output.writers import write_image

    writer = FrameWriter(write_image, _write_json_atomic, threaded=threaded)
    records = []
    for i in range(4):
        px = np.full((8, 8, 4), i / 4, np.float32)
        rec = {"ms": {}}
        writer.submit([(str(tmp_path / f"f{i}.exr"), px, "color", None)], {}, None, rec)
        records.append(rec)
    writer.close()
    for i, rec in enumerate(records):
        got = oiio.ImageBuf(str(tmp_path / f"f{i}.exr")).get_pixels(oiio.FLOAT)
        assert np.allclose(got, i / 4, atol=1e-3) and rec["ms"]["write"] > 0
    assert writer.first_on_disk is not None
    bad = FrameWriter(write_image, _write_json_atomic, threaded=threaded)
    blocker = tmp_path / "blocker"
    blocker.write_text("x")
    with pytest.raises(OutputError):
        bad.submit([(str(blocker / "x.exr"), np.zeros((2, 2, 4), np.float32), "color", None)],
                   {}, None, {"ms": {}})
        bad.close()
