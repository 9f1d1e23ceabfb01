"""Frames are verified before they count (issue 15, deliverable 1): a write the disk cuts
short is an error naming the frame, never a corrupt file under its final name;
``--skip-existing`` re-renders frames that do not verify; temporaries are claimed with
``flock``, so a live writer's file is never removed, whatever its PID."""
from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import textwrap
import time
import uuid

import numpy as np
import OpenImageIO as oiio
import pytest
from conftest import run_cli

from hdfx.output.writers import (frame_files_done, remove_stale_temporaries, temp_path_for,
                                 verify_image, write_image)

STAGE = """#usda 1.0
(
    startTimeCode = 1
    endTimeCode = 12
)
def Mesh "quad" {
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-1,-1,0), (1,-1,0), (1,1,0), (-1,1,0)]
    uniform token subdivisionScheme = "none"
    color3f[] primvars:displayColor = [(0.2, 0.6, 0.9), (0.9, 0.3, 0.1), (0.1, 0.9, 0.2), (1, 1, 0)] (
        interpolation = "vertex"
    )
    double3 xformOp:rotateXYZ.timeSamples = {1: (0,0,0), 12: (0,0,90)}
    uniform token[] xformOpOrder = ["xformOp:rotateXYZ"]
}
def Camera "main_cam" {
    float focalLength = 35
    float horizontalAperture = 36
    float verticalAperture = 36
    double3 xformOp:translate = (0,0,4)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""


@pytest.fixture
def stage(tmp_path):
    p = tmp_path / "quad.usda"
    p.write_text(STAGE)
    return p


def _complete(path) -> bool:
    buf = oiio.ImageBuf(str(path))
    return not buf.has_error and buf.get_pixels(oiio.FLOAT) is not None and not buf.has_error


def _temporaries(folder):
    return [n for n in os.listdir(folder) if ".tmp-" in n]


@pytest.fixture
def small_tmpfs(tmp_path):
    """A 4 MB tmpfs (root only); skipped where ``mount`` is not allowed."""
    mnt = tmp_path / "tmpfs"
    mnt.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mnt)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


@pytest.mark.parametrize("ext", ["png", "exr"])
def test_disk_full_is_an_error_naming_the_frame_and_resume_repairs(stage, small_tmpfs, ext):
    out = small_tmpfs / "out"
    out.mkdir()
    pattern = str(out / f"f.####.{ext}")
    aovs = ("color", "depth") if ext == "exr" else ("color",)
    args = ("render", str(stage), pattern, "--frames", "1:8", "--imageWidth", "200",
            "--imageHeight", "200", "--aov", *aovs, "--quiet")
    # Fill the disk so that a few frames fit and then one is cut short.
    probe = run_cli("render", str(stage), str(stage.parent / f"probe.{ext}"), "--imageWidth",
                    "200", "--imageHeight", "200", "--aov", *aovs, "--quiet")
    assert probe.returncode == 0, probe.stderr
    frame_bytes = sum(os.path.getsize(stage.parent / n) for n in os.listdir(stage.parent)
                      if n.startswith("probe."))
    free = os.statvfs(small_tmpfs).f_bavail * os.statvfs(small_tmpfs).f_frsize
    filler = small_tmpfs / "filler"
    filler.write_bytes(b"\0" * max(0, free - int(2.5 * frame_bytes)))

    full = run_cli(*args)
    assert full.returncode != 0, full.stderr
    assert "Traceback" not in full.stderr
    errors = [ln for ln in full.stderr.splitlines() if ln.startswith("hdfx: error:")]
    assert len(errors) == 1, full.stderr
    assert "frame " in errors[0] and str(out) in errors[0]
    visible = sorted(p for p in out.iterdir() if not p.name.startswith("."))
    assert len(visible) < 8 * len(aovs), "the disk should have filled before the end of the range"
    for p in visible:                      # nothing corrupt under a final name
        assert _complete(p), p
    assert _temporaries(out) == []

    filler.unlink()                        # space again: the resume completes the range
    stats = small_tmpfs / "s.json"
    resumed = run_cli(*args[:-1], "--skip-existing", "--stats", str(stats))
    assert resumed.returncode == 0, resumed.stderr
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(f"f.{i:04d}{suffix}.{ext}" for i in range(1, 9)
                           for suffix in [""] + [f".{a}" for a in aovs[1:]])
    assert all(_complete(out / n) for n in names)
    s = json.loads(stats.read_text())
    before = {p.name for p in visible}
    done_before = [i for i in range(1, 9)
                   if all(f"f.{i:04d}{suffix}.{ext}" in before
                          for suffix in ([""] + [f".{a}" for a in aovs[1:]]))]
    assert s["frames_skipped"] == len(done_before)
    assert s["frames_rendered"] == 8 - len(done_before)


def _limited_fsize(limit):
    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)    # write() fails with EFBIG instead
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return apply


def test_write_failure_of_a_single_frame_exits_non_zero(stage, tmp_path):
    """A real failed write (the file-size limit cuts the PNG short): with one frame the run
    used to exit 0 with a truncated file under the final name."""
    out = tmp_path / "one.png"
    warm = run_cli("render", str(stage), str(tmp_path / "warm.png"), "--imageWidth", "320",
                   "--quiet")                     # fills the private shader cache first
    assert warm.returncode == 0, warm.stderr
    size = os.path.getsize(tmp_path / "warm.png")
    env = dict(os.environ)
    proc = subprocess.run([sys.executable, "-m", "hdfx.cli", "render", str(stage), str(out),
                           "--imageWidth", "320", "--quiet"], capture_output=True, text=True,
                          env=env, timeout=300, preexec_fn=_limited_fsize(size // 2))
    assert proc.returncode != 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert f"cannot write {out}" in proc.stderr and "frame 1:" in proc.stderr
    assert not out.exists()
    assert _temporaries(tmp_path) == []


def test_verify_image_rejects_truncated_and_foreign_files(tmp_path):
    path = tmp_path / "a.exr"
    pixels = np.random.default_rng(1).random((64, 48, 4)).astype(np.float32)
    write_image(str(path), pixels)
    assert verify_image(str(path), 48, 64, 4) is None
    assert "expected 32x32" in verify_image(str(path), 32, 32, 4)
    assert "3" in verify_image(str(path), 48, 64, 3)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) * 2 // 3])          # cut short like a full disk
    assert verify_image(str(path), 48, 64, 4) is not None
    path.write_bytes(b"")
    assert verify_image(str(path)) == "the file is empty"
    path.write_text("not an image at all")
    assert verify_image(str(path)) is not None


def test_skip_existing_re_renders_frames_that_do_not_verify(stage, tmp_path):
    out = tmp_path / "r"
    pattern = str(out / "f.####.png")
    args = ("render", str(stage), pattern, "--frames", "1:4", "--imageWidth", "96",
            "--imageHeight", "96", "--quiet")
    first = run_cli(*args)
    assert first.returncode == 0, first.stderr
    f2, f3, f4 = (out / f"f.{i:04d}.png" for i in (2, 3, 4))
    data = f2.read_bytes()
    f2.write_bytes(data[: len(data) // 2])                  # truncated
    f3.write_text("garbage")                                # not an image
    small = np.zeros((10, 10, 4), np.float32)
    write_image(str(f4), small)                             # the wrong size
    assert not frame_files_done({"color": str(f2)}, 96, 96)
    assert frame_files_done({"color": str(out / "f.0001.png")}, 96, 96)
    stats = tmp_path / "s.json"
    resumed = run_cli(*args, "--skip-existing", "--stats", str(stats))
    assert resumed.returncode == 0, resumed.stderr
    s = json.loads(stats.read_text())
    assert s["frames_skipped"] == 1 and s["frames_rendered"] == 3
    assert [f["frame"] for f in s["frames"]] == [2.0, 3.0, 4.0]
    for i in range(1, 5):
        assert verify_image(str(out / f"f.{i:04d}.png"), 96, 96, 4) is None


HOLDER = textwrap.dedent("""
    import fcntl, os, sys, time
    fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
    fcntl.flock(fd, fcntl.LOCK_EX)
    os.write(fd, b"in flight")
    print("locked", flush=True)
    sys.stdin.readline()
""")


def _dead_pid() -> int:
    pid = 4_000_000
    while True:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return pid
        except PermissionError:
            pass
        pid -= 1


def test_live_writer_in_another_pid_namespace_keeps_its_temporary(stage, tmp_path):
    """A writer whose PID means nothing here (another container) holds its temporary's
    flock: neither the clean-up nor a render into the same folder may delete it; once it
    is gone, the next clean-up removes the stale file."""
    out = tmp_path / "shared"
    out.mkdir()
    temp = out / f".f.0001.tmp-{_dead_pid()}.exr"       # that PID is not alive here
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(temp)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert remove_stale_temporaries(str(out)) == 0
        proc = run_cli("render", str(stage), str(out / "f.####.exr"), "--frames", "1:2",
                       "--imageWidth", "64", "--quiet")
        assert proc.returncode == 0, proc.stderr
        assert temp.read_bytes() == b"in flight"
    finally:
        holder.stdin.write("\n")
        holder.stdin.close()
        holder.wait(timeout=30)
    assert remove_stale_temporaries(str(out)) == 1          # its writer is gone: stale
    assert not temp.exists()
    os.mkfifo(out / ".g.tmp-1.exr")                          # a FIFO of that name: left alone
    assert remove_stale_temporaries(str(out)) == 0


def test_two_concurrent_renders_of_one_pattern(stage, tmp_path):
    """Two processes render the same frames into one folder at once: every frame is a
    complete image and no temporary is left."""
    out = tmp_path / "both"
    cmd = [sys.executable, "-m", "hdfx.cli", "render", str(stage), str(out / "f.####.exr"),
           "--frames", "1:6", "--imageWidth", "64", "--quiet"]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    assert sorted(os.listdir(out)) == [f"f.{i:04d}.exr" for i in range(1, 7)]
    for i in range(1, 7):
        assert verify_image(str(out / f"f.{i:04d}.exr"), 64, 64, 4) is None


def test_sigterm_mid_range_then_resume(stage, tmp_path):
    out = tmp_path / "term"
    pattern = str(out / "f.####.png")
    cmd = [sys.executable, "-m", "hdfx.cli", "render", str(stage), pattern, "--frames", "1:12",
           "--imageWidth", "96", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while time.time() < deadline:
        if out.exists() and len([p for p in out.iterdir() if not p.name.startswith(".")]) >= 2:
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=60)
    assert proc.returncode != 0
    done = [p for p in out.iterdir() if not p.name.startswith(".")]
    assert 2 <= len(done) < 12
    assert all(_complete(p) for p in done)
    resumed = run_cli(*cmd[3:], "--skip-existing")
    assert resumed.returncode == 0, resumed.stderr
    assert sorted(os.listdir(out)) == [f"f.{i:04d}.png" for i in range(1, 13)]
    assert all(_complete(out / f"f.{i:04d}.png") for i in range(1, 13))


def test_temporaries_are_claimed_exclusively(tmp_path):
    from hdfx.output.writers import claim_temp

    path = str(tmp_path / f"x{uuid.uuid4().hex[:6]}.exr")
    first, fd1 = claim_temp(path)
    second, fd2 = claim_temp(path)
    try:
        assert first == temp_path_for(path) and second != first
        assert remove_stale_temporaries(str(tmp_path)) == 0     # both held
    finally:
        os.close(fd1)
        os.close(fd2)
    assert remove_stale_temporaries(str(tmp_path)) == 2
