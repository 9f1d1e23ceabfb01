"""Exit codes and messages (issue 15, deliverable 8): every output path is checked before the
first frame, data AOVs are never quantised into 8-bit files, and non-finite or out-of-range
texels are sanitised with one warning per texture."""
from __future__ import annotations

import numpy as np
import OpenImageIO as oiio
import pytest
from conftest import run_cli

from test_texture_budget import QUAD


@pytest.fixture
def stage(tmp_path):
    p = tmp_path / "s.usda"
    p.write_text(QUAD.format(frames=3, file=" = @tex.exr@"))
    d = np.full((8, 8, 3), 0.25, np.float32)
    oiio.ImageBuf(d).write(str(tmp_path / "tex.exr"))
    return p


def one_error(proc) -> str:
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("hdfx: error:")]
    assert len(lines) == 1, proc.stderr
    return lines[0]


@pytest.mark.parametrize("ext", ["png", "jpg", "tif"])
def test_data_aov_into_an_8bit_format_is_refused(stage, tmp_path, ext):
    out = tmp_path / "o"
    line = one_error(run_cli("render", str(stage), str(out / f"f.####.{ext}"), "--frames",
                             "1:2", "--aov", "color", "depth", "--imageWidth", "16", "--quiet"))
    assert "--aov depth" in line and ".exr" in line
    assert not out.exists() or not any(out.iterdir())


def test_bad_stats_path_is_reported_before_the_first_frame(stage, tmp_path):
    (tmp_path / "statsdir").mkdir()
    out = tmp_path / "o"
    for bad in (tmp_path / "statsdir", tmp_path / "s.usda" / "x.json"):
        line = one_error(run_cli("render", str(stage), str(out / "f.####.exr"), "--frames",
                                 "1:3", "--stats", str(bad), "--imageWidth", "16", "--quiet"))
        assert "--stats" in line and str(bad) in line
        assert not out.exists() or not any(out.iterdir()), "no frame before the check"


def test_unwritable_aov_folder_is_reported_before_the_first_frame(stage, tmp_path):
    blocker = tmp_path / "blocked"
    blocker.write_text("a file, not a folder")
    line = one_error(run_cli("render", str(stage), str(blocker / "f.####.exr"), "--frames",
                             "1:2", "--imageWidth", "16", "--quiet"))
    assert str(blocker) in line


def test_non_finite_and_huge_texels_are_sanitised_with_one_warning(stage, tmp_path):
    d = np.full((8, 8, 3), 0.25, np.float32)
    d[:, :4] = np.inf                       # the left half: Inf
    d[0, 7] = 1e30                          # one texel beyond the half-float range
    oiio.ImageBuf(d).write(str(tmp_path / "tex.exr"))
    proc = run_cli("render", str(stage), str(tmp_path / "f.####.exr"), "--frames", "1:3",
                   "--imageWidth", "32", "--shading", "unlit", "--quiet")
    assert proc.returncode == 0, proc.stderr
    warnings = [ln for ln in proc.stderr.splitlines() if "tex.exr" in ln]
    assert len(warnings) == 1, proc.stderr
    assert "32 NaN/Inf texels read as 0" in warnings[0] and "1 texels beyond" in warnings[0]
    px = oiio.ImageBuf(str(tmp_path / "f.0001.exr")).get_pixels(oiio.FLOAT)
    assert np.isfinite(px).all() and px.max() <= 65504
    assert px[16, 6, :3] == pytest.approx([0, 0, 0], abs=1e-6)       # Inf read as 0
    assert px[20, 24, 0] == pytest.approx(0.25, abs=0.02)


def test_unwritable_movie_and_contact_sheet_are_reported_before_the_first_frame(stage,
                                                                                tmp_path):
    blocker = tmp_path / "blocked"
    blocker.write_text("a file, not a folder")
    out = tmp_path / "o"
    for flag, name in (("--movie", "m.mp4"), ("--contactSheet", "c.png")):
        line = one_error(run_cli("render", str(stage), str(out / "f.####.png"), "--frames",
                                 "1:2", flag, str(blocker / name), "--imageWidth", "16",
                                 "--quiet"))
        assert line.startswith(f"hdfx: error: {flag} ") and str(blocker) in line, line
        assert not out.exists() or not any(out.iterdir()), "no frame before the check"


INJECT = ("import sys; from hdfx.farm import session\n"
          "def render(self, i): raise RuntimeError('injected fault at frame %d' % i)\n"
          "session.RenderSession.render = render\n"
          "from hdfx.cli import main; sys.exit(main(sys.argv[1:]))")


@pytest.mark.parametrize("frames", ["1", "1:2"])
def test_internal_error_is_one_line_that_says_how_to_report_it(stage, tmp_path, frames):
    """An internal failure (injected: the frame render raises), in-process (one frame) and
    in a watchdog worker (a range): exit 1, one line naming the exception and HDFX_DEBUG=1;
    with HDFX_DEBUG=1 the traceback."""
    import subprocess
    import sys

    cmd = [sys.executable, "-c", INJECT, "render", str(stage), str(tmp_path / "f.####.exr"),
           "--frames", frames, "--imageWidth", "16", "--quiet"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert lines == ["hdfx: internal error: RuntimeError: injected fault at frame 0 "
                     "(HDFX_DEBUG=1 shows the traceback)"], proc.stderr
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120,
                          env={**__import__("os").environ, "HDFX_DEBUG": "1"})
    assert proc.returncode == 1 and "Traceback" in proc.stderr
    assert "injected fault at frame 0" in proc.stderr
