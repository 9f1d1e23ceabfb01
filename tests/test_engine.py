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
    t = next(iter(engine.registry._render_targets.values()))
    assert t["actual_samples"] >= 2
    if "llvmpipe" in gl.renderer:
        assert t["actual_samples"] == 4          # llvmpipe rounds 1-4 up to 4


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
