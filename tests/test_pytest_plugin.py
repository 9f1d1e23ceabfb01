"""The pytest plugin (hdfx.pytest_plugin) as a pipeline meets it: pytester sessions in a
temporary project with tiny stages (48 px), real GL renders, real EXR baselines and PNG
reports read back with OpenImageIO.

Sessions run in-process (the plugin's context switching keeps this session's GL context
current); only the xdist run and the "inert plugin" run are subprocesses.
"""
from __future__ import annotations

import os
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

# Imported here, before any pytester snapshot of sys.modules, so that the in-process
# sessions find them loaded (pytester drops the modules a session imported; usd-core and
# PyOpenGL cannot be imported a second time). PyOpenGL's platform is EGL, as
# hdfx.gl.context sets it before its first import.
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
import flip_evaluator  # noqa: F401
import hdfx.engine
import hdfx.output.frames
import hdfx.pytest_plugin.checks
import hdfx.pytest_plugin.stages
import hdfx.quality
import hdfx.reference.integrator  # noqa: F401
import matplotlib.colors  # noqa: F401
import moderngl  # noqa: F401
import OpenGL.EGL
import OpenGL.error
import OpenGL.GL  # noqa: F401
from matplotlib import colormaps  # noqa: F401

pytest_plugins = ["pytester"]

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "usd_scenes" / "pytest_example"
BAD = ROOT / "usd_scenes" / "tests" / "bad"


def stage_text(color=(0.8, 0.1, 0.1), frames: int = 1, extra: str = "") -> str:
    """A cube (size 2) with a UsdPreviewSurface, a distant light and a camera; with ``frames``
    > 1 the cube moves along x over frames 1..frames."""
    motion = ""
    if frames > 1:
        keys = ", ".join(f"{i + 1}: ({0.3 * i:g}, 0, 0)" for i in range(frames))
        motion = (f"        double3 xformOp:translate.timeSamples = {{ {keys} }}\n"
                  f"        uniform token[] xformOpOrder = [\"xformOp:translate\"]\n")
    r, g, b = color
    return f"""#usda 1.0
(
    defaultPrim = "World"
    startTimeCode = 1
    endTimeCode = {frames}
    upAxis = "Y"
)
def Xform "World"
{{
    def Cube "Cube" (
        prepend apiSchemas = ["MaterialBindingAPI"]
    )
    {{
        double size = 2
        rel material:binding = </World/Look>
{motion}    }}
    def Material "Look"
    {{
        token outputs:surface.connect = </World/Look/Surface.outputs:surface>
        def Shader "Surface"
        {{
            uniform token info:id = "UsdPreviewSurface"
            color3f inputs:diffuseColor = ({r}, {g}, {b})
            float inputs:roughness = 0.5
            token outputs:surface
        }}
    }}
    def DistantLight "Sun"
    {{
        float inputs:intensity = 3
        bool inputs:normalize = 1
        float xformOp:rotateX = -30
        float xformOp:rotateY = 20
        uniform token[] xformOpOrder = ["xformOp:rotateY", "xformOp:rotateX"]
    }}
{extra}}}
def Camera "main_cam"
{{
    float2 clippingRange = (0.1, 100)
    float focalLength = 50
    float horizontalAperture = 20.955
    float verticalAperture = 20.955
    double3 xformOp:translate = (0, 0, 10)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
"""


TEST_FILE = """
import pytest

@pytest.mark.hdfx(width=48)
def test_cube(hdfx_render, hdfx_image):
    frame = hdfx_render("cube.usda")
    assert frame.aovs["color"].shape == (48, 48, 4)
    hdfx_image.check(frame, name="beauty")
"""


def read_png(path: Path) -> np.ndarray:
    buf = oiio.ImageBuf(str(path))
    assert not buf.has_error, buf.geterror()
    return np.asarray(buf.get_pixels(oiio.FLOAT))


def read_exr(path: Path) -> tuple[np.ndarray, dict]:
    buf = oiio.ImageBuf(str(path))
    assert not buf.has_error, buf.geterror()
    spec = buf.spec()
    return (np.asarray(buf.get_pixels(oiio.FLOAT)),
            {a.name: a.value for a in spec.extra_attribs})


def junit_properties(path: Path) -> dict[str, dict[str, str]]:
    out = {}
    for case in ET.parse(path).getroot().iter("testcase"):
        props = {p.get("name"): p.get("value") for p in case.iter("property")}
        out[f"{case.get('classname')}::{case.get('name')}"] = props
    return out


@pytest.fixture(autouse=True)
def _not_in_ci(monkeypatch):
    """The inner sessions print the same wherever the suite runs: pytest does not shorten its
    short test summary when $CI or $BUILD_NUMBER is set, which doubles every message counted
    in the output (CI runs .ci/run with CI=true)."""
    monkeypatch.delenv("CI", raising=False)
    monkeypatch.delenv("BUILD_NUMBER", raising=False)


@pytest.fixture
def project(pytester):
    pytester.makefile(".usda", cube=stage_text())
    pytester.makepyfile(test_cube=TEST_FILE)
    return pytester


def test_missing_update_pass_and_fail_with_report(project, make_engine):
    pytester = project
    baseline = pytester.path / "baselines" / "test_cube" / "beauty.exr"

    # 1. No baseline: the test fails and names the command that creates it.
    r = pytester.runpytest("-p", "no:cacheprovider")
    r.assert_outcomes(failed=1)
    r.stdout.fnmatch_lines([("*no baseline for image 'beauty'*baselines/test_cube/beauty.exr "
                             "does not exist. Create it with: pytest --hdfx-update-baselines "
                             "test_cube.py::test_cube*")])
    assert not baseline.exists()

    # 2. --hdfx-update-baselines writes it and says which.
    r = pytester.runpytest("-p", "no:cacheprovider", "--hdfx-update-baselines")
    r.assert_outcomes(passed=1)
    r.stdout.fnmatch_lines(["*hdfx baselines*", "wrote 1 new baseline(s):",
                            "  baselines/test_cube/beauty.exr"])
    pixels, meta = read_exr(baseline)
    assert meta["hdfx:source"] == "gl" and meta["hdfx:quality"] == "final"
    assert meta["hdfx:stage"] == "../../cube.usda"          # relative: no machine paths
    # The baseline is what a bare engine renders of the stage's first frame.
    engine = make_engine(pytester.path / "cube.usda", **_final())
    bare = engine.render(1, width=48)
    assert pixels.shape == (48, 48, 4)
    assert np.abs(pixels - bare.aovs["color"]).max() < 2e-3
    assert pixels[24, 24, 0] > 4 * pixels[24, 24, 2] > 0     # the red cube in the middle

    # An update of an unchanged image keeps the file as it is.
    before = baseline.read_bytes()
    r = pytester.runpytest("-p", "no:cacheprovider", "--hdfx-update-baselines")
    r.stdout.fnmatch_lines(["kept 1 unchanged baseline(s)*"])
    assert baseline.read_bytes() == before

    # 3. Unchanged: it passes; the measured errors are JUnit properties.
    r = pytester.runpytest("-p", "no:cacheprovider", "--junitxml=out.xml")
    r.assert_outcomes(passed=1)
    props = junit_properties(pytester.path / "out.xml")["test_cube::test_cube"]
    assert float(props["hdfx_flip_mean[beauty]"]) < 0.005

    # 4. The material changes: it fails with the error, the tolerance and three images.
    (pytester.path / "cube.usda").write_text(stage_text(color=(0.1, 0.2, 0.8)))
    r = pytester.runpytest("-p", "no:cacheprovider", "--junitxml=out.xml",
                           "--hdfx-report-dir=rep")
    r.assert_outcomes(failed=1)
    text = r.stdout.str()
    assert "image 'beauty' differs from its baseline baselines/test_cube/beauty.exr" in text
    mean = float(text.split("FLIP mean ")[1].split()[0])
    assert mean > 0.02 and "> tolerance 0.02" in text
    folder = pytester.path / "rep" / "test_cube.py--test_cube"
    for name in ("beauty.expected.png", "beauty.actual.png", "beauty.flip.png", "beauty.html"):
        assert (folder / name).is_file() and f"rep/test_cube.py--test_cube/{name}" in text
    expected, actual = read_png(folder / "beauty.expected.png"), read_png(folder / "beauty.actual.png")
    heat = read_png(folder / "beauty.flip.png")
    assert expected[24, 24, 0] > expected[24, 24, 2]          # red before
    assert actual[24, 24, 2] > actual[24, 24, 0]              # blue now
    assert heat[24, 24].sum() > 4 * heat[1, 1].sum()          # the error is on the cube
    page = (folder / "beauty.html").read_text()
    assert all(f'src="beauty.{k}.png"' in page for k in ("expected", "actual", "flip"))
    props = junit_properties(pytester.path / "out.xml")["test_cube::test_cube"]
    assert props["hdfx_flip_map[beauty]"] == str(folder / "beauty.flip.png")
    assert props["hdfx_expected[beauty]"] == str(folder / "beauty.expected.png")
    assert abs(float(props["hdfx_flip_mean[beauty]"]) - mean) < 1e-3
    assert (pytester.path / "rep" / "index.html").is_file()
    # The baseline was not touched by the failing run.
    assert np.array_equal(read_exr(baseline)[0], pixels)


def _final() -> dict:
    from hdfx.quality import PRESETS
    return dict(PRESETS["final"])


def test_other_driver_baseline_is_compared_and_reported(project):
    pytester = project
    pytester.runpytest("-p", "no:cacheprovider", "--hdfx-update-baselines").assert_outcomes(
        passed=1)
    baseline = pytester.path / "baselines" / "test_cube" / "beauty.exr"
    pixels, meta = read_exr(baseline)
    from hdfx.output.writers import write_image

    meta = {k: v for k, v in meta.items() if k.startswith("hdfx:")}
    meta["hdfx:glRenderer"] = "Some GPU/PCIe/SSE2"
    write_image(str(baseline), pixels, kind="color", metadata=meta)
    before = baseline.read_bytes()
    r = pytester.runpytest("-p", "no:cacheprovider", "-W", "default")
    r.assert_outcomes(passed=1)
    r.stdout.fnmatch_lines([("*HdfxBaselineWarning*the baseline was made by GL driver "
                             "'Some GPU/PCIe/SSE2' (now *")])
    assert baseline.read_bytes() == before                    # compared, not replaced


def test_markers_options_and_reference_source(pytester):
    pytester.makefile(".usda", cube=stage_text())
    pytester.makepyfile(test_opts="""
import pytest

def test_flag_width(hdfx_render):
    frame = hdfx_render("cube.usda")
    assert (frame.width, frame.request.quality) == (40, "draft")

@pytest.mark.hdfx(width=32, quality="preview")
def test_marker_wins(hdfx_render, hdfx_engine):
    frame = hdfx_render("cube.usda")
    assert (frame.width, frame.height, frame.request.quality) == (32, 32, "preview")
    assert hdfx_engine.open("cube.usda", "preview").settings.texture_size == "auto"
    assert hdfx_render("cube.usda", width=36).width == 36     # an argument beats both
    from pxr import Usd
    frame = hdfx_render(Usd.Stage.Open("cube.usda"), width=20)  # a composed stage object
    assert frame.width == 20 and frame.aovs["color"][10, 10, 3] == 1.0

@pytest.mark.hdfx(width=32, renderer="reference", spp=4)
def test_reference(hdfx_render):
    frame = hdfx_render("cube.usda")
    assert frame.counters["reference_spp"] == 4 and frame.renderer.startswith("hdfx reference")

@pytest.mark.hdfx(width=32, quality="final", baseline="reference", spp=16)
def test_gl_against_reference(hdfx_render, hdfx_image):
    frame = hdfx_render("cube.usda")
    assert frame.request.renderer == "gl"
    hdfx_image.check(frame, flip=0.1)    # MSAA edges against the converging reference
""")
    r = pytester.runpytest("-p", "no:cacheprovider", "--hdfx-width=40", "--hdfx-quality=draft",
                           "--hdfx-update-baselines")
    r.assert_outcomes(passed=4)
    _, meta = read_exr(pytester.path / "baselines" / "test_gl_against_reference" /
                       "image.exr")
    assert meta["hdfx:source"] == "reference" and meta["hdfx:spp"] == 16
    assert "hdfx:glRenderer" not in meta
    # The GL frame passes against the reference's image within the documented tolerance.
    r = pytester.runpytest("-p", "no:cacheprovider", "--hdfx-width=40", "--hdfx-quality=draft",
                           "--junitxml=out.xml", "-k", "reference")
    r.assert_outcomes(passed=2)
    props = junit_properties(pytester.path / "out.xml")
    gl_vs_ref = float(props["test_opts::test_gl_against_reference"]["hdfx_flip_mean[image]"])
    assert 0.0 < gl_vs_ref < 0.1


def test_stage_glob_collection(pytester):
    shots = pytester.path / "shots"
    (shots / "seq").mkdir(parents=True)
    (shots / "good.usda").write_text(stage_text())
    (shots / "seq" / "moving.usda").write_text(stage_text(frames=5))
    shutil.copy(BAD / "corrupt.usda", shots / "seq" / "corrupt.usda")
    shutil.copy(BAD / "nan_points.usda", shots / "nan_points.usda")
    (shots / "empty.usda").write_text('#usda 1.0\n(\n    defaultPrim = "World"\n)\n'
                                      'def Xform "World"\n{\n}\n')
    (shots / "notes.txt").write_text("not a stage")
    pytester.makeini("[pytest]\nhdfx_stages =\n    shots/**/*.usda\nhdfx_width = 32\n"
                     "hdfx_frames = 3\n")
    r = pytester.runpytest("-p", "no:cacheprovider", "--collect-only", "-q")
    r.stdout.fnmatch_lines(["shots/empty.usda::render", "shots/good.usda::render",
                            "shots/nan_points.usda::render", "shots/seq/corrupt.usda::render",
                            "shots/seq/moving.usda::render", "5 tests collected*"])
    # The flag instead of the ini option (relative to the working folder).
    r = pytester.runpytest("-p", "no:cacheprovider", "--collect-only", "-q", "-o",
                           "hdfx_stages=", "--hdfx-stages", "shots/seq/*.usda")
    r.stdout.fnmatch_lines(["shots/seq/corrupt.usda::render", "shots/seq/moving.usda::render",
                            "2 tests collected*"])
    r = pytester.runpytest("-p", "no:cacheprovider", "--junitxml=out.xml")
    # The broken stages are failing items; the session ran all five.
    r.assert_outcomes(passed=2, failed=3)
    text = r.stdout.str()
    assert "hdfx: stage shots/seq/corrupt.usda:\n  does not open:" in text
    assert "hdfx: stage shots/empty.usda:\n  has nothing to render" in text
    assert "hdfx: stage shots/nan_points.usda:" in text and "hdfx warning(s):" in text
    props = junit_properties(pytester.path / "out.xml")
    assert props["shots.seq.moving.usda::render"]["hdfx_frames"] == "0001 0003 0005"
    assert props["shots.good.usda::render"]["hdfx_frames"] == "0001"

    # Baselines for the collected stages; a changed stage then fails on its frames; a time
    # budget no stage can meet fails every stage that renders.
    r = pytester.runpytest("-p", "no:cacheprovider", "--hdfx-update-baselines", "-k",
                           "good or moving")
    r.assert_outcomes(passed=2, deselected=3)
    r.stdout.fnmatch_lines(["wrote 4 new baseline(s):",
                            "  shots/baselines/good.usda/frame_0001.exr",
                            "  shots/seq/baselines/moving.usda/frame_0001.exr", "*",
                            "  shots/seq/baselines/moving.usda/frame_0005.exr"])
    (shots / "seq" / "moving.usda").write_text(stage_text(frames=5, color=(0.1, 0.8, 0.1)))
    r = pytester.runpytest("-p", "no:cacheprovider", "-k", "good or moving",
                           "-o", "hdfx_time_budget=0.001")
    r.assert_outcomes(failed=2, deselected=3)
    text = r.stdout.str()
    assert text.count("differs from its baseline shots/seq/baselines/moving.usda/") == 3
    assert text.count("over the budget of hdfx_time_budget = 0.001 s") == 2
    r = pytester.runpytest("-p", "no:cacheprovider", "-k", "nan_points",
                           "-o", "hdfx_allow_warnings=true")
    r.assert_outcomes(passed=1)


def test_xdist_baselines(pytester):
    """Two xdist workers write the baselines of four tests and two stages side by side;
    a plain session then compares against all of them."""
    pytester.makefile(".usda", cube=stage_text(), blue=stage_text(color=(0.1, 0.2, 0.9)))
    pytester.makepyfile(test_par="""
import pytest

@pytest.mark.hdfx(width=32)
@pytest.mark.parametrize("stage", ["cube.usda", "blue.usda"])
@pytest.mark.parametrize("camera", ["main_cam", None])
def test_par(hdfx_render, hdfx_image, stage, camera):
    hdfx_image.check(hdfx_render(stage, camera=camera))
""")
    pytester.makeini("[pytest]\nhdfx_stages = *.usda\nhdfx_width = 32\n")
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-n", "2",
                                      "--hdfx-update-baselines")
    r.assert_outcomes(passed=6)
    r.stdout.fnmatch_lines(["wrote 6 new baseline(s):"])
    written = sorted(p.relative_to(pytester.path).as_posix()
                     for p in pytester.path.rglob("*.exr"))
    assert written == ["baselines/blue.usda/frame_0001.exr", "baselines/cube.usda/frame_0001.exr",
                       "baselines/test_par_None-blue.usda/image.exr",
                       "baselines/test_par_None-cube.usda/image.exr",
                       "baselines/test_par_main_cam-blue.usda/image.exr",
                       "baselines/test_par_main_cam-cube.usda/image.exr"]
    assert not list(pytester.path.rglob(".*.tmp-*"))          # no temporary left behind
    r = pytester.runpytest("-p", "no:cacheprovider")        # in-process: compare them all
    r.assert_outcomes(passed=6)
    red = read_exr(pytester.path / "baselines" / "test_par_main_cam-cube.usda" / "image.exr")[0]
    blue = read_exr(pytester.path / "baselines" / "test_par_main_cam-blue.usda" / "image.exr")[0]
    assert red[16, 16, 0] > red[16, 16, 2] and blue[16, 16, 2] > blue[16, 16, 0]


def test_plugin_is_inert_unless_used_and_can_be_disabled(pytester):
    pytester.makepyfile(test_plain="""
import sys

def test_nothing_loaded():
    heavy = [m for m in ("pxr", "moderngl", "OpenImageIO", "hdfx.engine") if m in sys.modules]
    assert heavy == []

def test_fixture(hdfx_render):
    pass
""")
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-k", "nothing_loaded")
    r.assert_outcomes(passed=1, deselected=1)
    r = pytester.runpytest("-p", "no:cacheprovider", "-p", "no:hdfx", "-k", "fixture")
    r.assert_outcomes(errors=1, deselected=1)
    r.stdout.fnmatch_lines(["*fixture 'hdfx_render' not found*"])


def test_example_project_passes(pytester):
    """usd_scenes/pytest_example as a user runs it: its test and its collected stage pass
    against the committed baselines."""
    for f in EXAMPLE.rglob("*"):
        if f.is_file() and "__pycache__" not in f.parts and ".hdfx-report" not in f.parts:
            dest = pytester.path / f.relative_to(EXAMPLE)
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(f, dest)
    r = pytester.runpytest("-p", "no:cacheprovider", "-v")
    r.assert_outcomes(passed=2)
    r.stdout.fnmatch_lines(["shot.usda::render PASSED*",
                            "test_shot.py::test_shot_looks_as_approved PASSED*"])
    assert os.path.getsize(pytester.path / "baselines" / "test_shot_looks_as_approved" /
                           "beauty.exr") > 1000


def test_array_checks_size_and_non_finite(pytester, monkeypatch):
    """hdfx_image on plain arrays (no render, no GL context): a size change and NaN pixels
    fail with their own messages."""
    pytester.makepyfile(test_arr="""
import os
import numpy as np

def test_square(hdfx_image):
    n = int(os.environ.get("SIDE", "16"))
    img = np.zeros((n, n, 4), np.float32)
    img[4:12, 4:12] = (1.0, 0.5, 0.25, 1.0)
    if os.environ.get("NAN"):
        img[5, 5, 0] = np.nan
    hdfx_image.check(img, name="square")
""")
    pytester.runpytest("-p", "no:cacheprovider", "--hdfx-update-baselines").assert_outcomes(
        passed=1)
    pixels, meta = read_exr(pytester.path / "baselines" / "test_square" / "square.exr")
    assert meta["hdfx:source"] == "array" and "hdfx:glRenderer" not in meta
    assert pixels.shape == (16, 16, 4) and tuple(pixels[8, 8]) == (1.0, 0.5, 0.25, 1.0)
    monkeypatch.setenv("SIDE", "20")
    r = pytester.runpytest("-p", "no:cacheprovider")
    r.assert_outcomes(failed=1)
    r.stdout.fnmatch_lines([("*image 'square' is 20x20, its baseline "
                             "baselines/test_square/square.exr is 16x16*")])
    assert (pytester.path / ".hdfx-report" / "test_arr.py--test_square" /
            "square.expected.png").is_file()
    monkeypatch.setenv("SIDE", "16")
    monkeypatch.setenv("NAN", "1")
    r = pytester.runpytest("-p", "no:cacheprovider")
    r.assert_outcomes(failed=1)
    r.stdout.fnmatch_lines(["*image 'square' has 1 non-finite pixel value(s)*"])
