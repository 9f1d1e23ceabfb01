"""`hdfx bench accuracy` on a tiny stage: it writes its JSON, CSV, Markdown and plot, every
row carries finite errors, knobs the driver cannot offer are listed as skipped, and the
Pareto front is consistent with the measured figures. And `hdfx render --renderer
reference` / `--quality` from the command line."""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

pytest.importorskip("embreex")
pytest.importorskip("flip_evaluator")
pytest.importorskip("matplotlib")

from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade  # noqa: E402

from hdfx.cli import main  # noqa: E402
from hdfx.reference.accuracy import run_accuracy  # noqa: E402


def _tiny_stage(tmp_path) -> str:
    path = str(tmp_path / "tiny.usda")
    st = Usd.Stage.CreateNew(path)
    UsdGeom.SetStageUpAxis(st, "Y")
    cam = UsdGeom.Camera.Define(st, "/main_cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 2.5, 5))
    cam.AddRotateXOp().Set(-25)
    pl = UsdGeom.Mesh.Define(st, "/World/plane")
    pl.GetPointsAttr().Set([(-3, 0, -3), (3, 0, -3), (3, 0, 3), (-3, 0, 3)])
    pl.GetFaceVertexCountsAttr().Set([4])
    pl.GetFaceVertexIndicesAttr().Set([0, 3, 2, 1])
    ball = UsdGeom.Sphere.Define(st, "/World/ball")
    ball.AddTranslateOp().Set(Gf.Vec3d(0, 0.8, 0))
    ball.GetRadiusAttr().Set(0.6)
    mat = UsdShade.Material.Define(st, "/Looks/M")
    sh = UsdShade.Shader.Define(st, "/Looks/M/S")
    sh.CreateIdAttr("UsdPreviewSurface")
    sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set((0.7, 0.6, 0.5))
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    for p in (pl, ball):
        UsdShade.MaterialBindingAPI.Apply(p.GetPrim()).Bind(mat)
    light = UsdLux.SphereLight.Define(st, "/L")
    light.AddTranslateOp().Set(Gf.Vec3d(1, 3, 1))
    light.CreateRadiusAttr(0.3)
    light.CreateIntensityAttr(20)
    light.CreateNormalizeAttr(True)
    st.Save()
    return path


def test_accuracy_bench_writes_its_files(tmp_path):
    out = tmp_path / "acc"
    report = run_accuracy(_tiny_stage(tmp_path), width=64, spp=8, runs=1, out_dir=str(out),
                          knobs=("samples", "shadow_filter"), log=lambda *_: None)
    data = json.loads((out / "accuracy.json").read_text())
    rows = data["rows"]
    # shadow_filter x2, samples 1 and the driver's maximum, three presets and the default.
    fields = [r["field"] for r in rows]
    assert fields.count("shadow_filter") == 2 and fields.count("quality") == 4
    assert 1 <= fields.count("samples") <= 4
    for r in rows:
        assert r["ms"] > 0 and all(math.isfinite(v) and v >= 0 for v in r["errors"].values())
    assert data["noise_floor"]["flip_mean"] > 0
    # The front: no row both faster and more accurate than a front row.
    front = [r for r in rows if r["pareto"]]
    assert front
    for f in front:
        assert not any(o["ms"] < f["ms"] and o["errors"]["flip_mean"] < f["errors"]["flip_mean"]
                       for o in rows)
    # Samples the driver does not offer are listed, not faked.
    offered = {r["value"] for r in rows if r["field"] == "samples"}
    skipped = {s["setting"] for s in data["skipped"]}
    assert {f"samples={n}" for n in (1, 4, 8, 16) if n not in offered} <= skipped
    with open(out / "accuracy.csv") as f:
        assert len(list(csv.DictReader(f))) == len(rows)
    md = (out / "accuracy.md").read_text()
    assert md.count("\n|") >= len(rows) + 1 and "noise floor" in md
    import OpenImageIO as oiio

    plot = oiio.ImageBuf(str(out / "accuracy.png"))
    px = plot.get_pixels(oiio.FLOAT)
    assert plot.spec().width > 400 and px[..., :3].std() > 0.05     # a drawn plot, not blank
    assert report.rows and (out / "reference.exr").exists()
    # Each row really renders its setting: the soft light's PCSS and PCF images differ.
    errs = {r["value"]: r["errors"]["flip_mean"] for r in rows if r["field"] == "shadow_filter"}
    assert set(errs) == {"pcf", "pcss"} and errs["pcf"] != errs["pcss"]


def test_render_reference_from_the_cli(tmp_path):
    stage = _tiny_stage(tmp_path)
    out = tmp_path / "ref.exr"
    rc = main(["render", stage, str(out), "--defaultTime", "--renderer", "reference",
               "--spp", "4", "--imageWidth", "48", "--quiet", "--aov", "color", "depth",
               "--stats", str(tmp_path / "s.json")])
    assert rc == 0
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(str(out))
    assert "reference" in buf.spec().get_string_attribute("hdfx:renderer")
    px = buf.get_pixels(oiio.FLOAT)
    # Height from the default 35 mm aperture (20.955 x 15.2908): 48 x 0.7297 = 35.
    assert px.shape[:2] == (35, 48) and px[..., :3].mean() > 0.01
    assert (tmp_path / "ref.depth.exr").exists()
    stats = json.loads((tmp_path / "s.json").read_text())
    assert stats["renderer"] == "reference"
    assert stats["frames"][0]["counters"]["reference_spp"] == 4


def test_cli_crop_renders_only_the_window(tmp_path):
    stage = _tiny_stage(tmp_path)
    out = tmp_path / "crop.exr"
    assert main(["render", stage, str(out), "--defaultTime", "--renderer", "reference",
                 "--spp", "2", "--imageWidth", "40", "--crop", "0.5,0,1,0.5", "--quiet"]) == 0
    import OpenImageIO as oiio

    px = oiio.ImageBuf(str(out)).get_pixels(oiio.FLOAT)
    h, w = px.shape[:2]
    x0, y1 = math.floor(0.5 * w), math.ceil(0.5 * h)      # the window's pixel bounds
    assert np.all(px[:, :x0] == 0) and np.all(px[y1:] == 0)
    assert px[:y1, x0:, 3].max() > 0


@pytest.mark.parametrize("flags,message", [
    (["--crop", "0.5,0.5,0.2,1"], "--crop"),
    (["--spp", "0"], "--spp"),
    (["--bounces", "0"], "--bounces"),
])
def test_cli_bad_reference_flags_are_one_line_errors(tmp_path, capsys, flags, message):
    stage = _tiny_stage(tmp_path)
    rc = main(["render", stage, str(tmp_path / "x.exr"), "--defaultTime", "--renderer",
               "reference", "--quiet"] + flags)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and message in err[0]


def test_quality_preset_applies_and_explicit_flags_win(tmp_path):
    from hdfx.engine import RenderSettings
    from hdfx.quality import PRESETS, apply_preset

    s = apply_preset(RenderSettings(), "draft")
    assert s.samples == PRESETS["draft"]["samples"]
    assert s.shadow_filter == PRESETS["draft"]["shadow_filter"]
    kept = apply_preset(RenderSettings(samples=4), "draft", frozenset({"samples"}))
    assert kept.samples == 4
    stage = _tiny_stage(tmp_path)
    stats = tmp_path / "s.json"
    assert main(["render", stage, str(tmp_path / "q.png"), "--defaultTime", "--quality",
                 "draft", "--imageWidth", "48", "--quiet", "--stats", str(stats)]) == 0
    assert json.loads(stats.read_text())["aa_samples"] == 1
    assert main(["render", stage, str(tmp_path / "q2.png"), "--defaultTime", "--quality",
                 "draft", "--aa", "4", "--imageWidth", "48", "--quiet", "--stats",
                 str(stats)]) == 0
    assert json.loads(stats.read_text())["aa_samples"] == 4
