"""Edits through the USD API (Usd.Notice.ObjectsChanged) reach the next render with only the
work they need."""
from __future__ import annotations

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade


def build(tmp_path):
    p = tmp_path / "live.usda"
    stage = Usd.Stage.CreateNew(str(p))
    for i, x in enumerate((-2.0, 0.0, 2.0)):
        c = UsdGeom.Cube.Define(stage, f"/W/C{i}")
        c.GetSizeAttr().Set(1.0)
        c.AddTranslateOp().Set(Gf.Vec3d(x, 0, 0))
    mat = UsdShade.Material.Define(stage, "/Looks/M")
    ps = UsdShade.Shader.Define(stage, "/Looks/M/PS")
    ps.CreateIdAttr("UsdPreviewSurface")
    ps.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.5)
    mat.CreateSurfaceOutput().ConnectToSource(ps.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(stage.GetPrimAtPath("/W/C1")).Bind(mat)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 10))
    stage.GetRootLayer().Save()
    return p


def test_edits_rebuild_only_their_target(make_engine, tmp_path):
    engine = make_engine(build(tmp_path), samples=1)
    stage = engine.stage
    first = engine.render(None, camera="/cam", width=48, height=48)
    assert first.rebuilt["buffers"] == 3
    # Move one cube: its transform only.
    UsdGeom.Xformable(stage.GetPrimAtPath("/W/C0")).GetOrderedXformOps()[0].Set(
        Gf.Vec3d(-3, 0, 0))
    report, _ = engine.sync(None)
    assert report.prims == {"mesh": 1} and report.bits == {"TRANSFORM": 1}
    engine.registry.commit(engine.index, report.changed)
    c = engine.registry.take_counters()
    assert c.get("buffers", 0) == 0 and c.get("instance_uploads", 0) == 1
    # A material value: its block only, never a program.
    UsdShade.Shader(stage.GetPrimAtPath("/Looks/M/PS")).GetInput("roughness").Set(0.1)
    f = engine.render(None, camera="/cam", width=48, height=48)
    assert f.rebuilt == {"programs": 0, "textures": 0, "buffers": 0, "shadow_maps": 0}
    assert f.counters.get("material_updates", 0) == 1
    # Points of one mesh: that mesh's buffers only.
    UsdGeom.Cube(stage.GetPrimAtPath("/W/C2")).GetSizeAttr().Set(1.5)
    f = engine.render(None, camera="/cam", width=48, height=48)
    assert f.rebuilt["buffers"] == 1 and f.rebuilt["programs"] == 0


def test_added_and_removed_prims(make_engine, tmp_path):
    engine = make_engine(build(tmp_path), samples=1)
    stage = engine.stage
    before = engine.render(None, camera="/cam", width=48, height=48)
    new = UsdGeom.Cube.Define(stage, "/W/New")
    new.GetSizeAttr().Set(1.0)
    new.AddTranslateOp().Set(Gf.Vec3d(0, 2.5, 0))
    f = engine.render(None, camera="/cam", width=48, height=48)
    assert "/W/New" in engine.index.rprims and f.rebuilt["buffers"] == 1
    assert f.aovs["color"][..., 3].sum() > before.aovs["color"][..., 3].sum()
    stage.RemovePrim("/W/New")
    g = engine.render(None, camera="/cam", width=48, height=48)
    assert "/W/New" not in engine.index.rprims and "/W/New" not in engine.registry.meshes
    assert np.array_equal(g.aovs["color"], before.aovs["color"])


def test_layer_reloaded_from_disk_updates_the_next_render(make_engine, tmp_path):
    path = build(tmp_path)
    engine = make_engine(path, samples=1)
    before = engine.render(None, camera="/cam", width=48, height=48)
    text = path.read_text().replace("(2, 0, 0)", "(2, 2, 0)")     # move /W/C2 up on disk
    assert text != path.read_text()
    path.write_text(text)
    engine.stage.Reload()
    after = engine.render(None, camera="/cam", width=48, height=48)
    assert not np.array_equal(before.aovs["color"], after.aovs["color"])
    assert after.rebuilt["programs"] == 0
    fresh = make_engine(path, samples=1).render(None, camera="/cam", width=48, height=48)
    assert np.array_equal(after.aovs["color"], fresh.aovs["color"])


def test_first_session_layer_opinion_is_a_value_change(make_engine, tmp_path):
    """A first opinion on an existing attribute in another layer (the session layer, as a
    viewer writes edits) creates its spec, which USD reports as a resync of the *property*
    path. That is a value change of that prim: on a natively instanced stage it must not
    repopulate the index."""
    p = tmp_path / "inst.usda"
    stage = Usd.Stage.CreateNew(str(p))
    proto = UsdGeom.Xform.Define(stage, "/Proto")
    UsdGeom.Cube.Define(stage, "/Proto/Box").GetSizeAttr().Set(0.5)
    for i in range(3):
        inst = UsdGeom.Xform.Define(stage, f"/W/I{i}")
        inst.AddTranslateOp().Set(Gf.Vec3d(-2.0 + 2.0 * i, 1.5, 0))
        inst.GetPrim().GetReferences().AddInternalReference(proto.GetPath())
        inst.GetPrim().SetInstanceable(True)
    plain = UsdGeom.Cube.Define(stage, "/W/Plain")
    plain.GetSizeAttr().Set(1.0)
    plain.AddTranslateOp().Set(Gf.Vec3d(0, -1, 0))
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 10))
    stage.GetRootLayer().Save()

    engine = make_engine(p, samples=1)
    stage = engine.stage
    before = engine.render(None, camera="/cam", width=48, height=48).aovs["color"]
    stage.SetEditTarget(Usd.EditTarget(stage.GetSessionLayer()))
    UsdGeom.Cube(stage.GetPrimAtPath("/W/Plain")).GetSizeAttr().Set(1.8)
    report, _ = engine.sync(None)
    # The edited mesh alone (instancers re-check their copies on any such edit); a resync
    # would repopulate every mesh and the camera.
    assert report.prims.get("mesh") == 1 and "camera" not in report.prims, report.prims
    engine.registry.commit(engine.index, report.changed)
    after = engine.render(None, camera="/cam", width=48, height=48)
    assert after.rebuilt["programs"] == 0
    # The bigger cube covers more of the frame.
    assert (after.aovs["color"][..., 3] > 0.5).sum() > (before[..., 3] > 0.5).sum()
