"""usdrecord parity: short flags, settings prims (the stage's metadata, passes, products and
vars), session layers, variants and overrides, the camera light switch, --complexity; and the
render's log: a line per frame off a terminal, a bar with ETA on one, JSON lines, levels."""
from __future__ import annotations

import io
import json

import numpy as np
import OpenImageIO as oiio
import pytest
from hdfx.cli import main

STAGE = """#usda 1.0
(
    startTimeCode = 1
    endTimeCode = 3
    renderSettingsPrimPath = "/Render/Main"
)
def Mesh "cube" (
    variants = { string look = "red" }
    prepend variantSets = "look"
)
{
    int[] faceVertexCounts = [4,4,4,4,4,4]
    int[] faceVertexIndices = [0,1,3,2, 2,3,5,4, 4,5,7,6, 6,7,1,0, 1,7,5,3, 6,0,2,4]
    point3f[] points = [(-1,-1,1),(1,-1,1),(-1,1,1),(1,1,1),(-1,1,-1),(1,1,-1),(-1,-1,-1),(1,-1,-1)]
    uniform token subdivisionScheme = "none"
    double3 xformOp:rotateXYZ.timeSamples = {1: (10,20,0), 3: (10,50,0)}
    uniform token[] xformOpOrder = ["xformOp:rotateXYZ"]
    variantSet "look" = {
        "red" {
            color3f[] primvars:displayColor = [(0.9,0.05,0.05)]
        }
        "blue" {
            color3f[] primvars:displayColor = [(0.05,0.05,0.9)]
        }
    }
}
def Camera "main_cam" {
    float focalLength = 35
    float horizontalAperture = 36
    float verticalAperture = 27
    double3 xformOp:translate = (0,0,8)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
def Camera "side_cam" {
    float focalLength = 50
    float horizontalAperture = 36
    float verticalAperture = 27
    double3 xformOp:rotateXYZ = (0, 90, 0)
    double3 xformOp:translate = (9,0,0)
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateXYZ"]
}
def Scope "Render" {
    def RenderSettings "Main" {
        rel camera = </side_cam>
        uniform int2 resolution = (48, 36)
    }
    def RenderSettings "Products" {
        rel camera = </main_cam>
        uniform int2 resolution = (64, 48)
        rel products = [</Render/Beauty>, </Render/Aux>]
    }
    def RenderProduct "Beauty" {
        uniform token productName = "beauty.####.png"
        rel orderedVars = [</Render/Vars/color>, </Render/Vars/albedo>]
    }
    def RenderProduct "Aux" {
        uniform token productName = "aux.####.exr"
        uniform int2 resolution = (64, 48)
        rel orderedVars = [</Render/Vars/depth>, </Render/Vars/N>, </Render/Vars/albedo>]
    }
    def RenderPass "Pass" {
        rel renderSource = </Render/Products>
    }
    def Scope "Vars" {
        def RenderVar "color" {
            uniform string sourceName = "Ci"
        }
        def RenderVar "depth" {
            uniform string sourceName = "depth"
        }
        def RenderVar "N" {
        }
        def RenderVar "albedo" {
            uniform string sourceName = "diffuse_albedo"
        }
    }
}
"""

GREEN = """#usda 1.0
over "cube" {
    color3f[] primvars:displayColor = [(0.05,0.9,0.05)]
}
"""


@pytest.fixture
def stage(tmp_path):
    p = tmp_path / "shot.usda"
    p.write_text(STAGE)
    return p


def hdfx(capsys, *args) -> tuple[int, str]:
    rc = main([str(a) for a in args])
    return rc, capsys.readouterr().err


def px(path) -> np.ndarray:
    buf = oiio.ImageBuf(str(path))
    assert not buf.has_error, buf.geterror()
    return buf.get_pixels(oiio.FLOAT)


def centre(path) -> np.ndarray:
    p = px(path)
    h, w = p.shape[:2]
    return p[h // 2 - 2:h // 2 + 3, w // 2 - 2:w // 2 + 3, :3].mean(axis=(0, 1))


def test_short_flags_mean_the_long_ones(stage, tmp_path, capsys):
    rc, err = hdfx(capsys, "render", stage, tmp_path / "s.#.png", "-f", "1:2", "-w", "40",
                   "-cam", "/main_cam", "-c", "high", "-color", "disabled", "-r", "GL",
                   "-rs", "/Render/Main", "--disableGpu", "--stats", tmp_path / "s.json")
    assert rc == 0, err
    rc, err = hdfx(capsys, "render", stage, tmp_path / "l.#.png", "--frames", "1:2",
                   "--imageWidth", "40", "--camera", "/main_cam", "--complexity", "high",
                   "--colorCorrectionMode", "disabled", "--renderer", "gl",
                   "--renderSettingsPrimPath", "/Render/Main")
    assert rc == 0, err
    for f in (1, 2):
        a, b = px(tmp_path / f"s.{f}.png"), px(tmp_path / f"l.{f}.png")
        assert a.shape == (30, 40, 4) and np.array_equal(a, b)
        assert a[..., 3].max() == 1.0        # the cube is in the picture
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["complexity"] == "high" and s["render_settings"] == "/Render/Main"


def test_complexity_reaches_the_engine_settings_and_is_checked(stage, tmp_path, capsys):
    from hdfx.cli import build_parser
    from hdfx.engine import RenderSettings
    from hdfx.farm.session import _engine_settings

    assert RenderSettings().complexity == "low"
    args = build_parser().parse_args(["render", "s.usda", "o.png", "-c", "veryhigh"])
    assert _engine_settings(args, ("default",)).complexity == "veryhigh"
    with pytest.raises(SystemExit) as exc:
        main(["render", str(stage), str(tmp_path / "o.png"), "--complexity", "ultra"])
    assert exc.value.code == 2
    assert "invalid choice: 'ultra'" in capsys.readouterr().err


def test_the_stages_settings_prim_is_the_default(stage, tmp_path, capsys):
    rc, err = hdfx(capsys, "render", stage, tmp_path / "meta.png", "-v")
    assert rc == 0, err
    assert "render settings /Render/Main (from the stage's renderSettingsPrimPath" in err
    meta = px(tmp_path / "meta.png")
    assert meta.shape == (36, 48, 4)                     # the settings' resolution
    rc, err = hdfx(capsys, "render", stage, tmp_path / "rs.png", "-rs", "/Render/Main")
    assert rc == 0, err
    assert np.array_equal(meta, px(tmp_path / "rs.png"))
    rc, err = hdfx(capsys, "render", stage, tmp_path / "front.png", "-cam", "/main_cam")
    assert rc == 0, err
    front = px(tmp_path / "front.png")
    assert front.shape == meta.shape and not np.array_equal(front, meta)   # side_cam


def test_products_and_vars_drive_files_resolution_and_aovs(stage, tmp_path, capsys):
    out = tmp_path / "out"
    rc, err = hdfx(capsys, "render", stage, out / "ignored.####.png", "-rp", "/Render/Pass",
                   "-f", "1:2")
    assert rc == 0, err
    names = sorted(p.name for p in out.iterdir())
    assert names == ["aux.0001.exr", "aux.0001.normal.exr", "aux.0002.exr",
                     "aux.0002.normal.exr", "beauty.0001.png", "beauty.0002.png"]
    warnings = [ln for ln in err.splitlines() if "/Render/Vars/albedo" in ln]
    assert len(warnings) == 1 and warnings[0].startswith("hdfx: warning: render var")
    assert "diffuse_albedo" in warnings[0]
    beauty, depth = px(out / "beauty.0001.png"), px(out / "aux.0001.exr")
    assert beauty.shape == (48, 64, 4) and depth.shape[:2] == (48, 64)
    assert depth.shape[2] == 1 and oiio.ImageBuf(str(out / "aux.0001.exr")).spec().format \
        == oiio.FLOAT
    # the depth var is hdfx's depth AOV: the same values --aov depth writes
    rc, err = hdfx(capsys, "render", stage, tmp_path / "ref.####.exr", "-f", "1",
                   "-cam", "/main_cam", "-w", "64", "--aov", "depth", "normal")
    assert rc == 0, err
    assert np.array_equal(depth, px(tmp_path / "ref.0001.depth.exr"))
    assert np.array_equal(px(out / "aux.0001.normal.exr"),
                          px(tmp_path / "ref.0001.normal.exr"))
    # the cube in the middle is nearer than the background
    c, corner = depth[24, 32, 0], depth[1, 1, 0]
    assert np.isfinite(c) and c != corner


def test_settings_and_pass_errors(stage, tmp_path, capsys):
    rc, err = hdfx(capsys, "render", stage, tmp_path / "o.png", "-rs", "/Render/Main",
                   "-rp", "/Render/Pass")
    assert rc == 2 and "cannot give both --renderSettingsPrimPath and --renderPassPrimPath" \
        in err
    rc, err = hdfx(capsys, "render", stage, tmp_path / "o.png", "-rp", "/Render/Main")
    assert rc == 2 and "/Render/Main is not a UsdRender Pass prim" in err
    rc, err = hdfx(capsys, "render", stage, tmp_path / "o.png", "-rs", "/cube")
    assert rc == 2 and "/cube is not a UsdRender Settings prim" in err


def test_variants_overrides_and_session_layers(stage, tmp_path, capsys):
    def render(name, *flags):
        rc, err = hdfx(capsys, "render", stage, tmp_path / name, "-cam", "/main_cam",
                       "-w", "48", *flags)
        assert rc == 0, err
        return centre(tmp_path / name)

    red = render("red.png")
    assert red[0] > 2 * red[2]
    blue = render("blue.png", "--variant", "/cube:look=blue")
    assert blue[2] > 2 * blue[0]
    (tmp_path / "green.usda").write_text(GREEN)
    green = render("green.png", "--override", tmp_path / "green.usda")
    assert green[1] > 2 * max(green[0], green[2])
    session = render("session.png", "--sessionLayer", tmp_path / "green.usda")
    assert np.allclose(session, green)
    # --variant is authored in the session layer itself: it wins over an override's sublayer
    both = render("both.png", "--variant", "/cube:look=blue")
    assert np.allclose(both, blue)
    for spec, words in (("/cube:look=green", ["'look'", "/cube", "blue, red"]),
                        ("/cube:shape=round", ["no variant set 'shape'", "look"]),
                        ("/nowhere:look=red", ["no prim /nowhere"]),
                        ("cube=blue", ["PRIM:SET=SELECTION"])):
        rc, err = hdfx(capsys, "render", stage, tmp_path / "x.png", "--variant", spec)
        assert rc == 2, err
        line = [ln for ln in err.splitlines() if ln.startswith("hdfx: error:")][0]
        assert all(w in line for w in words), line
    rc, err = hdfx(capsys, "render", stage, tmp_path / "x.png", "--override",
                   tmp_path / "missing.usda")
    assert rc == 2 and "--override: layer not found" in err


def test_disable_camera_light_is_no_headlight(stage, tmp_path, capsys):
    common = ("-cam", "/main_cam", "-w", "48")
    for name, flags in (("lit.png", ()), ("off.png", ("--disableCameraLight",)),
                        ("nohl.png", ("--no-headlight",))):
        rc, err = hdfx(capsys, "render", stage, tmp_path / name, *common, *flags)
        assert rc == 0, err
    off = px(tmp_path / "off.png")
    assert np.array_equal(off, px(tmp_path / "nohl.png"))
    assert centre(tmp_path / "lit.png").sum() > 2 * centre(tmp_path / "off.png").sum()


def test_log_lines_levels_and_json(stage, tmp_path, capsys):
    out = tmp_path / "f.####.png"
    rc, err = hdfx(capsys, "render", stage, out, "-f", "1:3", "-w", "32", "-cam", "/main_cam")
    assert rc == 0, err
    lines = [ln for ln in err.splitlines() if ln.startswith("frame ")]
    assert [ln.split(" written ")[0] for ln in lines] == ["frame 1/3", "frame 2/3",
                                                          "frame 3/3"]
    assert all(ln.split(" written ")[1].split(" ms: ")[0].isdigit() for ln in lines)
    assert lines[0].endswith("f.0001.png") and "3 frame(s) rendered" in err
    rc, err = hdfx(capsys, "render", stage, out, "-f", "1:3", "-w", "32", "-q",
                   "--skip-existing")
    assert rc == 0 and err.strip() == ""
    rc, err = hdfx(capsys, "render", stage, out, "-f", "1:4", "-w", "32", "-cam",
                   "/main_cam", "--skip-existing", "--log-format", "json")
    assert rc == 0, err
    events = [json.loads(ln) for ln in err.splitlines() if ln.strip()]
    frames = [e for e in events if e.get("event") == "frame"]
    assert [e["skipped"] for e in frames] == [True, True, True, False]
    assert frames[-1]["done"] == 4 and frames[-1]["total"] == 4 and frames[-1]["ms"] > 0
    assert events[-1]["event"] == "summary" and events[-1]["frames_rendered"] == 1
    rc, err = hdfx(capsys, "render", stage, out, "-f", "1:4", "-w", "32", "--skip-existing",
                   "--log-level", "error")
    assert rc == 0 and err.strip() == ""


def test_progress_bar_with_eta_on_a_terminal():
    from hdfx.output.progress import FrameProgress, Log

    class Tty(io.StringIO):
        def isatty(self):
            return True

    stream = Tty()
    log = Log("info", "text", stream)
    bar = FrameProgress(log, 4)
    assert bar.tty
    for i in range(4):
        bar.frame(i + 1, f"/x/f.{i + 1}.png", 10.0)
        if i == 1:
            log.warning("something")          # ends the bar's line, then the warning
    text = stream.getvalue()
    assert text.count("\r") == 4 and "ETA" in text and "4/4" in text
    assert "\nhdfx: warning: something\n" in text and text.endswith("\n")


def test_complexity_flag_refines_subdivision_surfaces(tmp_path, capsys):
    """--complexity reaches the subdivision of geometry/subdivision.py: the creased cubes of
    usd_scenes/assets lose their cage silhouette at `high`, and `low` draws the cage."""
    from pathlib import Path

    stage = Path(__file__).resolve().parents[1] / "usd_scenes" / "assets" / "subdiv_creases.usda"
    out = {}
    for level in ("low", "high"):
        rc, err = hdfx(capsys, "render", stage, tmp_path / f"{level}.png", "-w", "96",
                       "-c", level, "--colorCorrectionMode", "disabled", "--aa", "1")
        assert rc == 0, err
        out[level] = px(tmp_path / f"{level}.png")
    cov_low, cov_high = (out[k][..., 3] > 0.5 for k in ("low", "high"))
    # Rounded corners cover fewer pixels than the cage's; the images differ well beyond noise.
    changed = np.abs(out["low"][..., :3] - out["high"][..., :3]).max(axis=-1) > 0.05
    assert changed.mean() > 0.01, changed.mean()
    assert cov_high.sum() != cov_low.sum()
