"""Bad prims are skipped, never fatal (issue 15, deliverable 5): a light, xform or mesh with
a non-finite value at a time is skipped for that frame with one warning naming the prim, the
attribute and the frame; an invalid camera fails its frames (naming camera and frame) while
the other frames render and the exit status says some failed. The oracle of every image test
is the same stage rendered without the bad prim."""
from __future__ import annotations

import json

import numpy as np
import OpenImageIO as oiio
import pytest
from conftest import run_cli

from hdfx.errors import InvalidPrimError

BASE = """#usda 1.0
(
    startTimeCode = 1
    endTimeCode = 3
)
def Sphere "ball"
{
    double radius = 1
}
def Mesh "floor"
{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-3, -1, 3), (3, -1, 3), (3, -1, -3), (-3, -1, -3)]
    uniform token subdivisionScheme = "none"
}
def DistantLight "good"
{
    float inputs:intensity = 2
    bool inputs:normalize = 1
    float3 xformOp:rotateXYZ = (-40, 20, 0)
    uniform token[] xformOpOrder = ["xformOp:rotateXYZ"]
}
BAD
def Camera "main_cam"
{
    float focalLength FOCAL
    float horizontalAperture = 24
    float verticalAperture = 24
    double3 xformOp:translate = (0, 0, 8)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""

BAD_PRIMS = {
    "sphere_light_nan_translate": """def SphereLight "bad"
{
    float inputs:intensity = 30
    bool inputs:normalize = 1
    double3 xformOp:translate.timeSamples = {1: (0, 2, 2), 2: (nan, 2, 2), 3: (0, 2, 2)}
    uniform token[] xformOpOrder = ["xformOp:translate"]
}""",
    "distant_light_nan_rotation": """def DistantLight "bad"
{
    float inputs:intensity = 3
    bool inputs:normalize = 1
    float3 xformOp:rotateXYZ.timeSamples = {1: (-80, 0, 0), 2: (nan, 0, 0), 3: (-80, 0, 0)}
    uniform token[] xformOpOrder = ["xformOp:rotateXYZ"]
}""",
    "light_nan_intensity": """def SphereLight "bad"
{
    float inputs:intensity.timeSamples = {1: 20, 2: nan, 3: 20}
    bool inputs:normalize = 1
    double3 xformOp:translate = (1, 2, 2)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}""",
    "xform_inf_translate": """def Xform "bad"
{
    double3 xformOp:translate.timeSamples = {1: (1.5, 0, 0), 2: (inf, 0, 0), 3: (1.5, 0, 0)}
    uniform token[] xformOpOrder = ["xformOp:translate"]
    def Sphere "child"
    {
        double radius = 0.5
    }
}""",
}
ATTRIBUTE = {"sphere_light_nan_translate": "/bad.xformOp:translate",
             "distant_light_nan_rotation": "/bad.xformOp:rotateXYZ",
             "light_nan_intensity": "inputs:intensity",
             "xform_inf_translate": "/bad.xformOp:translate"}


def stage_text(bad: str = "", focal: str = "= 35") -> str:
    return BASE.replace("BAD", bad).replace("FOCAL", focal)


@pytest.mark.parametrize("case", sorted(BAD_PRIMS))
def test_bad_prim_is_skipped_for_its_frame_only(make_engine, tmp_path, case):
    with_bad = tmp_path / "bad.usda"
    with_bad.write_text(stage_text(BAD_PRIMS[case]))
    without = tmp_path / "ref.usda"
    without.write_text(stage_text())
    engine = make_engine(with_bad)
    frames = {t: engine.render(t, width=48) for t in (1, 2, 3)}
    ref = make_engine(without).render(2, width=48).aovs["color"]
    good = frames[1].aovs["color"]
    # Frame 2 renders as if the bad prim were not there; frames 1 and 3 keep it.
    assert np.isfinite(frames[2].aovs["color"]).all()
    np.testing.assert_allclose(frames[2].aovs["color"], ref, atol=2e-3)
    assert ref[..., :3].mean() > 0.02, "the reference should be lit"
    assert np.abs(good - ref).max() > 0.02, "the prim should matter where it is valid"
    np.testing.assert_allclose(frames[3].aovs["color"], good, atol=2e-3)
    warnings = [w for w in engine.warnings if "not finite" in w]
    assert len(warnings) == 1, engine.warnings
    assert ATTRIBUTE[case] in warnings[0] and "frame 2" in warnings[0] and "/bad" in warnings[0]


def test_bad_light_through_the_cli_prints_no_numpy_noise(tmp_path):
    stage = tmp_path / "s.usda"
    stage.write_text(stage_text(BAD_PRIMS["xform_inf_translate"]).replace(
        ".timeSamples = {1: (1.5, 0, 0), 2: (inf, 0, 0), 3: (1.5, 0, 0)}", " = (inf, 0, 0)"))
    proc = run_cli("render", str(stage), str(tmp_path / "f.####.exr"), "--frames", "1:2",
                   "--imageWidth", "32", "--quiet")
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("hdfx: warning:"), lines
    assert "RuntimeWarning" not in proc.stderr


@pytest.mark.parametrize("focal,message", [
    ("= 0", "focalLength must be > 0"),
    ("= -5", "focalLength must be > 0"),
])
def test_invalid_static_camera_fails_every_frame_with_one_error(tmp_path, focal, message):
    stage = tmp_path / "s.usda"
    stage.write_text(stage_text(focal=focal))
    proc = run_cli("render", str(stage), str(tmp_path / "f.####.png"), "--frames", "1:3",
                   "--imageWidth", "32", "--quiet")
    assert proc.returncode == 2, proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("hdfx: error:")]
    assert len(errors) == 1 and "/main_cam" in errors[0] and message in errors[0]
    assert "3 of 3" in errors[0]
    assert not list(tmp_path.glob("f.*.png"))


@pytest.mark.parametrize("attr,value,message", [
    ("horizontalAperture", "-24", "horizontalAperture must be > 0"),
    ("verticalAperture", "0", "verticalAperture must be > 0"),
    ("clippingRange", "(10, 1)", "0 < near < far"),
    ("clippingRange", "(0, 100)", "0 < near < far"),
])
def test_invalid_camera_values_are_errors_naming_the_camera(make_engine, tmp_path, attr, value,
                                                            message):
    text = stage_text()
    if attr == "clippingRange":
        text = text.replace("float focalLength = 35",
                            f"float focalLength = 35\n    float2 clippingRange = {value}")
    else:
        text = text.replace(f"float {attr} = 24", f"float {attr} = {value}")
    stage = tmp_path / "s.usda"
    stage.write_text(text)
    engine = make_engine(stage)
    with pytest.raises(InvalidPrimError) as info:
        engine.render(1, width=32)
    assert "camera /main_cam" in str(info.value) and message in str(info.value)
    assert "frame 1" in str(info.value)


def test_animated_camera_nan_fails_only_that_frame(tmp_path):
    stage = tmp_path / "s.usda"
    stage.write_text(stage_text(focal=".timeSamples = {1: 35, 2: nan, 3: 35}"))
    stats = tmp_path / "stats.json"
    proc = run_cli("render", str(stage), str(tmp_path / "f.####.exr"), "--frames", "1:3",
                   "--imageWidth", "32", "--quiet", "--stats", str(stats))
    assert proc.returncode == 2, proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("hdfx: error:")]
    assert len(errors) == 1
    assert "1 of 3" in errors[0] and "/main_cam" in errors[0] and "frame 2" in errors[0]
    assert "focalLength" in errors[0]
    assert sorted(p.name for p in tmp_path.glob("f.*.exr")) == ["f.0001.exr", "f.0003.exr"]
    for name in ("f.0001.exr", "f.0003.exr"):
        px = oiio.ImageBuf(str(tmp_path / name)).get_pixels(oiio.FLOAT)
        assert px[..., 3].max() > 0.99                      # the ball is there
    s = json.loads(stats.read_text())
    assert [f["frame"] for f in s["frames"]] == [1.0, 3.0]


def test_skipped_light_never_reuses_a_stale_light_block(make_engine, tmp_path):
    """A bad light's replacement state is a new object made right after its valid state of
    the previous frame was freed - it can get that object's address. The engine's light and
    shadow caches are keyed by a sync serial, not id(): across many frame changes the bad
    frame always renders without the light."""
    with_bad = tmp_path / "bad.usda"
    with_bad.write_text(stage_text(BAD_PRIMS["light_nan_intensity"]))
    without = tmp_path / "ref.usda"
    without.write_text(stage_text())
    ref = make_engine(without).render(2, width=32).aovs["color"]
    engine = make_engine(with_bad)
    for _ in range(12):
        for t in (1, 2, 3):
            f = engine.render(t, width=32).aovs["color"]
            if t == 2:
                np.testing.assert_allclose(f, ref, atol=2e-3)
