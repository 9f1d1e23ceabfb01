"""Spot-light shadow maps: the shadow lands where geometry predicts, shadow:enable off renders
no map, shadow:color tints, and a static scene renders its maps once."""
from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdLux


def build(tmp_path, shadow=True, color=None, name="s.usda") -> str:
    p = tmp_path / name
    stage = Usd.Stage.CreateNew(str(p))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    floor = UsdGeom.Mesh.Define(stage, "/Floor")
    floor.CreatePointsAttr([(-3, 0, 3), (3, 0, 3), (3, 0, -3), (-3, 0, -3)])
    floor.CreateFaceVertexCountsAttr([4])
    floor.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    floor.CreateSubdivisionSchemeAttr("none")
    box = UsdGeom.Cube.Define(stage, "/Box")        # size 1: y in [0.5, 1.5] after the move
    box.GetSizeAttr().Set(1.0)
    box.AddTranslateOp().Set(Gf.Vec3d(0, 1.0, 0))
    spot = UsdLux.SphereLight.Define(stage, "/Spot")
    spot.CreateIntensityAttr(500.0)
    spot.CreateNormalizeAttr(True)
    spot.CreateRadiusAttr(0.01)
    spot.AddTranslateOp().Set(Gf.Vec3d(0, 5, 0))
    spot.AddRotateXOp().Set(-90.0)                  # -Z now points down
    shaping = UsdLux.ShapingAPI.Apply(spot.GetPrim())
    shaping.CreateShapingConeAngleAttr(45.0)
    sh = UsdLux.ShadowAPI.Apply(spot.GetPrim())
    sh.CreateShadowEnableAttr(shadow)
    if color is not None:
        sh.CreateShadowColorAttr(Gf.Vec3f(*color))
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(40.0)
    cam.CreateVerticalApertureAttr(40.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 100))
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 10, 0))
    cam.AddRotateXOp().Set(-90.0)                   # looking straight down
    stage.GetRootLayer().Save()
    return str(p)


def floor_row(frame):
    """Luminance along the floor's x axis through z = 0 (image row 100 of 200)."""
    return frame.aovs["color"][100, :, :3].mean(axis=1)


def px(x):
    return int(100 + 50 * x)        # 4 units across 200 px, x = 0 at the centre


def test_shadow_lands_where_geometry_predicts(make_engine, tmp_path):
    engine = make_engine(build(tmp_path), samples=1)
    f = engine.render(None, camera="/cam", width=200, height=200)
    assert f.rebuilt["shadow_maps"] == 1
    row = floor_row(f)
    # The box top (y = 1.5, half-width 0.5) shadows the floor out to 0.5 * 5 / 3.5 = 0.714
    # from a light 5 above the floor; its bottom edge to 0.556. Seen from above the box hides
    # |x| < 0.5, so the floor shows shadow for 0.5 < |x| < 0.714 and light beyond.
    shadow = row[px(0.6)], row[px(-0.6)]
    lit = row[px(0.85)], row[px(-0.85)]
    assert max(shadow) < 0.05 * min(lit)
    assert min(lit) > 0.1
    edge = np.flatnonzero(row[px(0.52):px(1.0)] > 0.5 * min(lit))[0] / 50 + 0.52
    assert edge == pytest.approx(0.714, abs=0.05)


def test_shadow_disabled_renders_no_map(make_engine, tmp_path):
    engine = make_engine(build(tmp_path, shadow=False), samples=1)
    f = engine.render(None, camera="/cam", width=200, height=200)
    assert f.rebuilt["shadow_maps"] == 0
    row = floor_row(f)
    assert row[px(0.6)] > 0.5 * row[px(0.85)]        # lit where the shadow would be


def test_shadow_color_tints(make_engine, tmp_path):
    engine = make_engine(build(tmp_path, color=(1.0, 0.0, 0.0)), samples=1)
    f = engine.render(None, camera="/cam", width=200, height=200)
    c = f.aovs["color"][100, px(0.6), :3]
    assert c[0] > 5 * max(c[1], c[2], 1e-6)            # the shadow is red, not black


def test_static_scene_renders_maps_once(make_engine, tmp_path):
    engine = make_engine(build(tmp_path), samples=1)
    counts = [engine.render(t, camera="/cam", width=64, height=64).rebuilt["shadow_maps"]
              for t in (1, 2, 3)]
    assert counts == [1, 0, 0]


def test_moving_object_rerenders_only_the_maps_it_crosses(make_engine, tmp_path):
    p = tmp_path / "mover.usda"
    stage = Usd.Stage.CreateNew(str(p))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    floor = UsdGeom.Mesh.Define(stage, "/Floor")
    floor.CreatePointsAttr([(-30, 0, 5), (30, 0, 5), (30, 0, -5), (-30, 0, -5)])
    floor.CreateFaceVertexCountsAttr([4])
    floor.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    box = UsdGeom.Cube.Define(stage, "/Mover")
    box.GetSizeAttr().Set(1.0)
    op = box.AddTranslateOp()
    for t, x in ((1, -2.0), (2, -2.5), (3, 20.0), (4, 21.0), (5, 22.0)):
        op.Set(Gf.Vec3d(x, 1.0, 0), Usd.TimeCode(t))
    for name, x in (("Left", -2.0), ("Right", 2.0)):
        spot = UsdLux.SphereLight.Define(stage, f"/{name}")
        spot.CreateIntensityAttr(500.0)
        spot.CreateNormalizeAttr(True)
        spot.CreateRadiusAttr(0.01)
        spot.AddTranslateOp().Set(Gf.Vec3d(x, 5, 0))
        spot.AddRotateXOp().Set(-90.0)
        UsdLux.ShapingAPI.Apply(spot.GetPrim()).CreateShapingConeAngleAttr(15.0)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 3, 15))
    stage.GetRootLayer().Save()
    engine = make_engine(p, samples=1)
    counts = [engine.render(t, camera="/cam", width=32, height=32).rebuilt["shadow_maps"]
              for t in (1, 2, 3, 4, 5)]
    # Both maps at first; then only the left one while the box moves under it; once more
    # as it leaves (its old box is in the frustum); none while it moves far away.
    assert counts == [2, 1, 1, 0, 0]


def test_deforming_caster_rerenders_its_light_map(make_engine, tmp_path):
    """Points animate, the transform does not: the map must still follow the caster."""
    from pxr import Vt

    p = build(tmp_path, name="deform.usda")
    stage = Usd.Stage.Open(p)
    blob = UsdGeom.Mesh.Define(stage, "/Blob")
    blob.CreateFaceVertexCountsAttr([4])
    blob.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    pts = blob.CreatePointsAttr()
    for t in (1, 2, 3):
        s = 0.2 * t
        pts.Set(Vt.Vec3fArray([(-s, 2, -s), (s, 2, -s), (s, 2, s), (-s, 2, s)]), Usd.TimeCode(t))
    stage.GetRootLayer().Save()
    engine = make_engine(p, samples=1)
    counts = [engine.render(t, camera="/cam", width=32, height=32).rebuilt["shadow_maps"]
              for t in (1, 2, 3)]
    assert counts == [1, 1, 1]


def distant_stage(tmp_path, name="d.usda"):
    p = tmp_path / name
    stage = Usd.Stage.CreateNew(str(p))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    floor = UsdGeom.Mesh.Define(stage, "/Floor")
    floor.CreatePointsAttr([(-3, 0, 3), (3, 0, 3), (3, 0, -3), (-3, 0, -3)])
    floor.CreateFaceVertexCountsAttr([4])
    floor.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    box = UsdGeom.Cube.Define(stage, "/Box")
    box.GetSizeAttr().Set(1.0)
    box.AddTranslateOp().Set(Gf.Vec3d(0, 1.0, 0))
    sun = UsdLux.DistantLight.Define(stage, "/Sun")
    sun.CreateIntensityAttr(2.0)
    sun.CreateNormalizeAttr(True)
    # Toward the light: +Z rotated -45 degrees about Z after -90 about X: (sin45, cos45, 0)...
    sun.AddRotateXYZOp().Set(Gf.Vec3f(-90, 0, -45))
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(60.0)
    cam.CreateVerticalApertureAttr(60.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 100))
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 10, 0))
    cam.AddRotateXOp().Set(-90.0)
    stage.GetRootLayer().Save()
    return str(p)


def test_distant_light_shadow_falls_away_from_the_light(make_engine, tmp_path):
    engine = make_engine(distant_stage(tmp_path), samples=1)
    f = engine.render(None, camera="/cam", width=200, height=200)
    assert f.rebuilt["shadow_maps"] == 1
    toward = engine._light_prims[0].state.transform[:3, 2]
    # The box (y 0.5..1.5) casts onto the floor along -toward: the shadow centre lies at
    # -(toward_x, toward_z) / toward_y * 1.0 from the box's foot, on the side away from the
    # light; the side facing the light stays lit.
    dx, dz = -toward[0] / toward[1], -toward[2] / toward[1]
    c = f.aovs["color"][..., :3].mean(axis=2)

    def pix(x, z):          # 6 units across 200 px, looking down -Y (image up = -Z)
        return c[int(100 + z * 200 / 6), int(100 + x * 200 / 6)]

    shadow = pix(1.2 * dx, 1.2 * dz)
    lit = pix(-1.2 * dx, -1.2 * dz)
    assert lit > 0.05 and shadow < 0.1 * lit


def test_external_effect_receives_a_shadow(make_engine, tmp_path):
    """The example effect shades the floor; the box's shadow must darken it there."""
    from conftest import ROOT
    from pxr import Sdf, UsdShade

    results = []
    for on in (True, False):
        p = distant_stage(tmp_path, name=f"fx_{on}.usda")
        stage = Usd.Stage.Open(p)
        mat = UsdShade.Material.Define(stage, "/Looks/Gooch")
        fx = UsdShade.Shader.Define(stage, "/Looks/Gooch/Effect")
        fx.GetImplementationSourceAttr().Set(UsdShade.Tokens.sourceAsset)
        fx.GetPrim().CreateAttribute("info:glslfx:sourceAsset", Sdf.ValueTypeNames.Asset).Set(
            str(ROOT / "materials" / "effects" / "gooch_bands.glsl"))
        for n, v in (("warmColor", (1.0, 0.6, 0.2)), ("coolColor", (0.1, 0.2, 0.6))):
            fx.CreateInput(n, Sdf.ValueTypeNames.Color3f).Set(v)
        fx.CreateInput("bands", Sdf.ValueTypeNames.Float).Set(4.0)
        fx.CreateInput("scale", Sdf.ValueTypeNames.Float).Set(1.0)
        out = fx.CreateOutput("surface", Sdf.ValueTypeNames.Token)
        mat.CreateSurfaceOutput("hdfx").ConnectToSource(out)
        UsdShade.MaterialBindingAPI.Apply(stage.GetPrimAtPath("/Floor")).Bind(mat)
        UsdLux.ShadowAPI.Apply(stage.GetPrimAtPath("/Sun")).CreateShadowEnableAttr(on)
        stage.GetRootLayer().Save()
        engine = make_engine(p, samples=1)
        f = engine.render(None, camera="/cam", width=200, height=200)
        assert any(r.key.fragment == "external_surface.frag.glsl"
                   for r in engine.registry.programs.values())
        toward = engine._light_prims[0].state.transform[:3, 2]
        dx, dz = -toward[0] / toward[1], -toward[2] / toward[1]
        c = f.aovs["color"][..., :3].mean(axis=2)
        results.append(c[int(100 + 1.2 * dz * 200 / 6), int(100 + 1.2 * dx * 200 / 6)])
    shadowed, unshadowed = results
    assert unshadowed > 0.02 and shadowed < 0.8 * unshadowed


def test_light_linking_and_shadow_linking(make_engine, tmp_path):
    """collection:lightLink limits what a light lights; collection:shadowLink what casts."""
    p = build(tmp_path, name="links.usda")
    stage = Usd.Stage.Open(p)
    other = UsdGeom.Mesh.Define(stage, "/Other")           # a second floor patch, far right
    other.CreatePointsAttr([(3.5, 0, 1), (5.5, 0, 1), (5.5, 0, -1), (3.5, 0, -1)])
    other.CreateFaceVertexCountsAttr([4])
    other.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    fill = UsdLux.DistantLight.Define(stage, "/Fill")
    fill.CreateIntensityAttr(1.0)
    fill.CreateNormalizeAttr(True)
    fill.AddRotateXOp().Set(-90.0)                          # straight down
    UsdLux.ShadowAPI.Apply(fill.GetPrim()).CreateShadowEnableAttr(False)
    links = UsdLux.LightAPI(fill.GetPrim()).GetLightLinkCollectionAPI()
    links.GetIncludeRootAttr().Set(False)
    links.GetIncludesRel().AddTarget("/Other")              # the fill lights /Other only
    shadows = UsdLux.LightAPI(stage.GetPrimAtPath("/Spot")).GetShadowLinkCollectionAPI()
    shadows.GetExcludesRel().AddTarget("/Box")              # the box casts no spot shadow
    stage.GetRootLayer().Save()
    engine = make_engine(p, samples=1)
    cam = engine.stage.GetPrimAtPath("/cam")
    assert cam
    f = engine.render(None, camera="/cam", width=200, height=200)
    row = floor_row(f)
    # The spot's shadow of the box is gone (the box is excluded from its shadow link).
    assert row[px(0.6)] > 0.5 * row[px(0.85)]
    # The fill light reaches /Other (x > 3.5, outside the spot's cone) but not /Floor.
    engine2 = make_engine(p, samples=1)
    wide = engine2.render(None, camera=None, width=160, height=120)
    assert np.isfinite(wide.aovs["color"]).all()
    masks = engine.registry.item_light_mask
    items = engine.index.draw_items
    by_path = {m.path: int(masks[i]) for i, m in enumerate(items.meshes)}
    fill_bit = 1 << 0                                        # the only distant light
    assert by_path["/Other"] & fill_bit and not by_path["/Floor"] & fill_bit
    assert by_path["/Box"] & fill_bit == 0
    # In the image: with the link, the floor gets the spot only; unlinked, the fill adds to it.
    links.GetIncludeRootAttr().Set(True)
    links.GetIncludesRel().ClearTargets(True)
    stage.GetRootLayer().Save()
    unlinked = make_engine(p, samples=1).render(None, camera="/cam", width=200, height=200)
    assert floor_row(unlinked)[px(-1.5)] > floor_row(f)[px(-1.5)] + 0.01


def test_omnidirectional_light_casts_shadows(make_engine, tmp_path):
    """A sphere light without a cone: its 3 x 2 atlas of 90-degree maps shadows the floor
    under the box exactly like the spot does (same geometry as the spot test)."""
    p = build(tmp_path, name="omni.usda")
    stage = Usd.Stage.Open(p)
    stage.GetPrimAtPath("/Spot").RemoveAPI(UsdLux.ShapingAPI)
    for attr in ("inputs:shaping:cone:angle",):
        stage.GetPrimAtPath("/Spot").RemoveProperty(attr)
    stage.GetRootLayer().Save()
    engine = make_engine(p, samples=1)
    f = engine.render(None, camera="/cam", width=200, height=200)
    assert f.rebuilt["shadow_maps"] == 1
    assert not any("omnidirectional" in w for w in engine.warnings)
    row = floor_row(f)
    shadow = row[px(0.6)], row[px(-0.6)]
    lit = row[px(0.85)], row[px(-0.85)]
    assert max(shadow) < 0.05 * min(lit) and min(lit) > 0.05
    edge = np.flatnonzero(row[px(0.52):px(1.0)] > 0.5 * min(lit))[0] / 50 + 0.52
    assert edge == pytest.approx(0.714, abs=0.05)
    # Faces other than -Y see the box too: a wall beside the light would be shadowed the
    # same way; here every part of the floor outside the shadow stays lit (no seams).
    far = row[px(-1.9):px(-1.0)]
    assert far.min() > 0.3 * far.max()


def test_static_dynamic_split_matches_whole_redraws(make_engine, tmp_path):
    """Instances moving through a map are drawn over a snapshot of its static casters: each
    frame must equal the same frame with every map redrawn whole, also when a second mover
    joins later, for a cone (spot) map and a cube (omni) map."""
    from pxr import Vt

    p = tmp_path / "split.usda"
    stage = Usd.Stage.CreateNew(str(p))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    floor = UsdGeom.Mesh.Define(stage, "/Floor")
    floor.CreatePointsAttr([(-6, 0, 6), (6, 0, 6), (6, 0, -6), (-6, 0, -6)])
    floor.CreateFaceVertexCountsAttr([4])
    floor.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    for i, x in enumerate((-2.0, 0.0, 2.0)):          # static casters
        post = UsdGeom.Cube.Define(stage, f"/Post{i}")
        post.GetSizeAttr().Set(0.6)
        post.AddTranslateOp().Set(Gf.Vec3d(x, 0.8, -1.5))
    mover = UsdGeom.Sphere.Define(stage, "/Mover")
    mover.GetRadiusAttr().Set(0.5)
    op = mover.AddTranslateOp()
    for t in range(1, 7):
        op.Set(Gf.Vec3d(-2.0 + 0.7 * t, 1.2, 0.5), Usd.TimeCode(t))
    late = UsdGeom.Cube.Define(stage, "/Late")          # still until frame 4, then moves
    late.GetSizeAttr().Set(0.5)
    lop = late.AddTranslateOp()
    for t, z in ((1, 1.5), (4, 1.5), (5, 2.0), (6, 2.6)):
        lop.Set(Gf.Vec3d(1.0, 1.0, z), Usd.TimeCode(t))
    blob = UsdGeom.Mesh.Define(stage, "/Blob")           # deforms in place
    blob.CreateFaceVertexCountsAttr([4])
    blob.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    pts = blob.CreatePointsAttr()
    for t in range(1, 7):
        s = 0.15 + 0.08 * t
        pts.Set(Vt.Vec3fArray([(-2.5 - s, 1.5, 2 - s), (-2.5 + s, 1.5, 2 - s),
                               (-2.5 + s, 1.5, 2 + s), (-2.5 - s, 1.5, 2 + s)]),
                Usd.TimeCode(t))
    spot = UsdLux.SphereLight.Define(stage, "/Spot")
    spot.CreateIntensityAttr(300.0)
    spot.CreateNormalizeAttr(True)
    spot.CreateRadiusAttr(0.2)
    spot.AddTranslateOp().Set(Gf.Vec3d(0, 6, 0))
    spot.AddRotateXOp().Set(-90.0)
    UsdLux.ShapingAPI.Apply(spot.GetPrim()).CreateShapingConeAngleAttr(60.0)
    omni = UsdLux.SphereLight.Define(stage, "/Omni")
    omni.CreateIntensityAttr(60.0)
    omni.CreateNormalizeAttr(True)
    omni.CreateRadiusAttr(0.05)
    omni.AddTranslateOp().Set(Gf.Vec3d(1.5, 3.5, 1.0))
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(130.0)
    cam.CreateVerticalApertureAttr(130.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 100))
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 10, 0))
    cam.AddRotateXOp().Set(-90.0)
    stage.GetRootLayer().Save()

    tracked = make_engine(p, samples=1)
    whole = make_engine(p, samples=1)
    partial, frames = [], []
    for t in range(1, 7):
        a = tracked.render(t, camera="/cam", width=96, height=96)
        whole.shadow_pass.forget()
        b = whole.render(t, camera="/cam", width=96, height=96)
        assert b.counters.get("shadow_maps_partial", 0) == 0
        partial.append(a.counters.get("shadow_maps_partial", 0))
        np.testing.assert_array_equal(a.aovs["color"], b.aovs["color"], err_msg=f"frame {t}")
        frames.append(a.aovs["color"][..., :3].mean(axis=2))
    assert partial[0] == 0 and all(n == 2 for n in partial[1:]), partial
    # One of the two maps sits away from the atlas origin (a copy there must be exact too).
    assert any(sv.rect[0] or sv.rect[1] for sv in tracked._plan.views)
    # The shadows do move (the test compares something): the floor changes between frames.
    assert np.abs(frames[0] - frames[-1]).max() > 0.05 * frames[0].max()
