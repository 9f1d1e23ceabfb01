"""The engine API: explicit cameras, worker threads, and no work on unchanged frames."""
from __future__ import annotations

import numpy as np
import pytest

STAGE = """#usda 1.0
(
    startTimeCode = 1
    endTimeCode = 10
    upAxis = "Y"
)
def Xform "W" {
    def Cube "static_a" { double size = 1
        double3 xformOp:translate = (-2,0,0)
        uniform token[] xformOpOrder = ["xformOp:translate"] }
    def Cube "mover" { double size = 1
        color3f[] primvars:displayColor = [(0,0,1)]
        double3 xformOp:translate.timeSamples = {1: (0,0,0), 10: (0,2,0)}
        uniform token[] xformOpOrder = ["xformOp:translate"] }
    def Cube "static_b" { double size = 1
        double3 xformOp:translate = (2,0,0)
        uniform token[] xformOpOrder = ["xformOp:translate"] }
}
def Camera "main_cam" {
    float focalLength = 30
    float horizontalAperture = 36
    float verticalAperture = 36
    double3 xformOp:translate = (0,0,12)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""


@pytest.fixture
def stage_path(tmp_path):
    p = tmp_path / "s.usda"
    p.write_text(STAGE.replace(" { double size = 1\n", " {\n double size = 1\n").replace(
        '"] }', '"]\n }'))
    return p


def test_only_time_varying_prims_are_synced(make_engine, stage_path):
    engine = make_engine(stage_path)
    f1 = engine.render(1, width=64)
    assert f1.rebuilt["buffers"] == 3           # three meshes uploaded once
    report, _ = engine.sync(2)
    assert report.prims == {"mesh": 1}          # only the mover, only its transform
    assert report.bits == {"TRANSFORM": 1}
    engine.registry.commit(engine.index, report.changed)
    assert engine.registry.take_counters().get("buffers", 0) == 0
    report, _ = engine.sync(2)                  # same time again: nothing at all
    assert report.total == 0


def test_explicit_view_projection_equals_stage_camera(make_engine, stage_path):
    engine = make_engine(stage_path)
    a = engine.render(1, width=64, height=64)
    cam = a.camera
    b = engine.render(1, camera=(cam.view, cam.projection), width=64, height=64)
    assert np.abs(a.aovs["color"] - b.aovs["color"]).max() < 1e-6
    assert a.aovs["color"][..., 3].mean() > 0.01


def test_engine_on_a_worker_thread(stage_path):
    import threading

    from hdfx.engine import EngineThread

    worker = EngineThread()
    try:
        worker.call(lambda e: e.open(str(stage_path)))
        frame = worker.call(lambda e: e.render(5, width=48))
        ident = worker.call(lambda e: threading.get_ident())
    finally:
        worker.close()
    assert ident != threading.get_ident()
    assert frame.aovs["color"][..., 3].max() == 1.0


def test_time_order_does_not_matter(make_engine, stage_path):
    fwd = make_engine(stage_path)
    rev = make_engine(stage_path)
    frames = [1, 4, 7, 10]
    a = {t: fwd.render(t, width=48).aovs["color"] for t in frames}
    b = {t: rev.render(t, width=48).aovs["color"] for t in reversed(frames + [3, 9])}
    for t in frames:
        assert np.array_equal(a[t], b[t]), t
    assert not np.array_equal(a[1], a[10])


def test_unknown_aov_is_an_error(make_engine, stage_path):
    from hdfx.errors import HdfxError

    engine = make_engine(stage_path)
    with pytest.raises(HdfxError, match="albedo"):
        engine.render(1, width=16, aovs=("color", "albedo"))


def test_msaa_reports_driver_samples(make_engine, stage_path, gl):
    engine = make_engine(stage_path, samples=2)
    engine.render(1, width=32)
    assert engine.registry.actual_samples >= 2
    if "llvmpipe" in gl.renderer:
        assert engine.registry.actual_samples == 4    # llvmpipe rounds 1-4 up to 4


@pytest.mark.parametrize("mode", ["sRGB", "disabled"])
def test_gpu_colour_pass_matches_cpu_transform(make_engine, stage_path, mode):
    from hdfx.output.color import ColorCorrection
    from hdfx.output.writers import quantise

    engine = make_engine(stage_path)          # 4x MSAA: edges carry fractional alpha
    f = engine.render(1, width=96, display=mode)
    cpu = quantise(ColorCorrection(mode).apply(f.aovs["color"]))
    assert f.display.dtype == np.uint8 and f.display.shape == cpu.shape
    diff = np.abs(f.display.astype(int) - cpu.astype(int))
    assert diff.max() <= 1
    assert (f.display[..., 3] > 0).sum() > 100 and (f.display[..., 3] < 255).sum() > 100


def test_camera_exposure_scales_linearly(make_engine, tmp_path):
    src = (tmp_path / "s.usda")
    src.write_text(STAGE.replace(" { double size = 1\n", " {\n double size = 1\n").replace(
        '"] }', '"]\n }').replace("float focalLength = 30", "float focalLength = 30\n"
                                   "    float exposure = 1"))
    f = make_engine(src).render(1, width=64)
    ref_path = tmp_path / "r.usda"
    ref_path.write_text(src.read_text().replace("float exposure = 1", "float exposure = 0"))
    g = make_engine(ref_path).render(1, width=64)
    assert f.camera.exposure_scale == pytest.approx(2.0)
    lit = g.aovs["color"][..., 3] == 1
    ratio = f.aovs["color"][..., :3][lit].sum() / g.aovs["color"][..., :3][lit].sum()
    assert ratio == pytest.approx(2.0, rel=2e-3)


def test_population_mask_limits_the_stage(make_engine):
    from conftest import TEST_SCENES

    engine = make_engine(TEST_SCENES / "composition" / "shot.usda",
                         mask=["/World/AssetRef", "/cam"])
    assert set(engine.index.rprims) == {"/World/AssetRef/Geo"}
    f = engine.render(None, camera="/cam", width=100, height=100)
    assert 0 < (f.aovs["color"][..., 3] > 0.5).sum() < 400


def test_render_settings_prim_drives_camera_and_resolution(tmp_path):
    from conftest import SCENES, run_cli

    out = tmp_path / "f.png"
    stats = tmp_path / "s.json"
    proc = run_cli("render", str(SCENES / "sample_shot" / "sample_shot.usda"), str(out),
                   "--renderSettingsPrimPath", "/Render/Settings", "--stats", str(stats))
    assert proc.returncode == 0, proc.stderr
    import json

    s = json.loads(stats.read_text())
    assert s["resolution"] == [640, 480] and s["camera"] == "/World/main_cam"


def test_normal_aov_is_world_space(make_engine):
    from conftest import TEST_SCENES

    engine = make_engine(TEST_SCENES / "cube_known.usda", samples=1)
    f = engine.render(None, camera="/cam_ortho", width=100, height=100,
                      aovs=("color", "normal"))
    n = f.aovs["normal"]
    # The +Z face faces the camera; the cube has no authored normals, so they are smooth
    # (corner normals (+-1,+-1,1)/sqrt(3) interpolated): exactly +Z only at the face centre.
    assert np.allclose(n[50, 50], (0, 0, 1), atol=0.03)
    assert n[30, 70, 0] > 0.1 and n[30, 70, 1] > 0.1        # toward the (+x,+y) corner
    assert np.allclose(n[2, 2], 0)                          # background
