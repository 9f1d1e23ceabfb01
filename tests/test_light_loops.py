"""Compile once per light set (issue 11, deliverable 2): light records are iterated in loops
per light group, so a program depends on the light types and shadow features a scene uses,
not on how many lights it has; and an N-light image is the sum of its one-light images
(the lights are independent in the effect, so the sum is an oracle that does not come from
the loop code: each single-light render runs a one-light loop)."""
from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

from hdfx.passes.lighting import group_loops, light_groups, read_group_table

W = 96


def _scene(path, lights: list[tuple[str, dict]]) -> str:
    """A floor with a box and a ball under the given lights: (kind, {translate, rotate,
    shadow, cone, intensity, radius}) each."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.Xform.Define(stage, "/W")
    floor = UsdGeom.Mesh.Define(stage, "/W/Floor")
    floor.CreatePointsAttr([(-5, 0, -5), (5, 0, -5), (5, 0, 5), (-5, 0, 5)])
    floor.CreateFaceVertexCountsAttr([4])
    floor.CreateFaceVertexIndicesAttr([0, 3, 2, 1])
    box = UsdGeom.Cube.Define(stage, "/W/Box")
    box.AddTranslateOp().Set(Gf.Vec3d(-1.0, 0.5, 0.0))
    ball = UsdGeom.Sphere.Define(stage, "/W/Ball")
    ball.GetRadiusAttr().Set(0.6)
    ball.AddTranslateOp().Set(Gf.Vec3d(1.2, 0.6, 0.5))
    mat = UsdShade.Material.Define(stage, "/Looks/M")
    ps = UsdShade.Shader.Define(stage, "/Looks/M/PS")
    ps.CreateIdAttr("UsdPreviewSurface")
    ps.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set((0.7, 0.6, 0.5))
    ps.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.4)
    mat.CreateSurfaceOutput().ConnectToSource(ps.ConnectableAPI(), "surface")
    for prim in (floor, box, ball):
        UsdShade.MaterialBindingAPI.Apply(prim.GetPrim()).Bind(mat)
    for i, (kind, o) in enumerate(lights):
        cls = {"sphere": UsdLux.SphereLight, "distant": UsdLux.DistantLight,
               "rect": UsdLux.RectLight, "disk": UsdLux.DiskLight,
               "cylinder": UsdLux.CylinderLight}[kind]
        light = cls.Define(stage, f"/W/L{i}")
        light.CreateIntensityAttr(o.get("intensity", 30.0))
        if "radius" in o:
            light.CreateRadiusAttr(o["radius"])
        xf = UsdGeom.Xformable(light)
        xf.AddTranslateOp().Set(Gf.Vec3d(*o.get("translate", (0.0, 4.0, 0.0))))
        xf.AddRotateXYZOp().Set(Gf.Vec3f(*o.get("rotate", (-90.0, 0.0, 0.0))))
        if o.get("point"):
            light.CreateTreatAsPointAttr(True)
        if "cone" in o:
            UsdLux.ShapingAPI.Apply(light.GetPrim()).CreateShapingConeAngleAttr(o["cone"])
        UsdLux.ShadowAPI.Apply(light.GetPrim()).CreateShadowEnableAttr(o.get("shadow", True))
    cam = UsdGeom.Camera.Define(stage, "/W/main_cam")
    cam.CreateFocalLengthAttr(30.0)
    cam.AddTransformOp().Set(Gf.Matrix4d().SetLookAt(
        Gf.Vec3d(0, 5, 8), Gf.Vec3d(0, 0, 0), Gf.Vec3d(0, 1, 0)).GetInverse())
    stage.GetRootLayer().Save()
    return str(path)


def _spots(n: int) -> list[tuple[str, dict]]:
    return [("sphere", {"translate": (-3.0 + 1.5 * k, 4.0, 0.5 * k), "cone": 45.0,
                        "radius": 0.1, "intensity": 60.0}) for k in range(n)]


def _surface_keys(engine) -> list:
    # The programs holding the light loops: the forward effect, or the deferred path's
    # lighting pass.
    return [rec.key for rec in engine.registry.programs.values()
            if rec.key.fragment in ("preview_surface.frag.glsl", "deferred_lighting.frag.glsl")]


def test_one_and_five_lights_of_a_type_share_one_program(make_engine, tmp_path):
    """One engine renders a stage with one shadowed spot, then the same stage with four more
    added live: the second frame compiles no program, the surface program is the same one
    (no light count in its key), and the four new lights do light the frame."""
    path = _scene(tmp_path / "one.usda", _spots(1))
    engine = make_engine(path, shadow_resolution=256)
    f1 = engine.render(None, width=W, aovs=("color",))
    keys1 = _surface_keys(engine)
    assert len(keys1) == 1 and f1.rebuilt["programs"] >= 1
    stage = engine.stage
    for k in range(1, 5):
        kind, o = _spots(5)[k]
        light = UsdLux.SphereLight.Define(stage, f"/W/L{k}")
        light.CreateIntensityAttr(o["intensity"])
        light.CreateRadiusAttr(o["radius"])
        UsdGeom.Xformable(light).AddTranslateOp().Set(Gf.Vec3d(*o["translate"]))
        UsdGeom.Xformable(light).AddRotateXYZOp().Set(Gf.Vec3f(-90.0, 0.0, 0.0))
        UsdLux.ShapingAPI.Apply(light.GetPrim()).CreateShapingConeAngleAttr(45.0)
        UsdLux.ShadowAPI.Apply(light.GetPrim()).CreateShadowEnableAttr(True)
    f5 = engine.render(None, width=W, aovs=("color",))
    assert f5.rebuilt["programs"] == 0
    assert _surface_keys(engine) == keys1
    cfg = engine._planned.config
    assert cfg.sphere == 5 and len(cfg.groups) == 1
    assert [s for s, _ in read_group_table(engine._planned.block, cfg.groups)[cfg.groups[0]]] \
        == [8, 9, 10, 11, 12]
    assert f5.aovs["color"][..., :3].sum() > 1.5 * f1.aovs["color"][..., :3].sum()


def test_keys_hold_light_types_and_features_not_counts():
    """The group codes: a type and its shadow choices; counts only in the table."""
    def s(slot, kind):           # (slot, kind, link bit, shadow record) as pack_lights makes
        bit = slot if slot < 24 else slot - 48
        return (slot, kind, bit, bit)

    one, t1 = light_groups([s(8, "sphere")], {8}, {8: _Mode(False, False, True, False)})
    five, t5 = light_groups([s(8 + i, "sphere") for i in range(5)], set(range(8, 13)),
                            {8 + i: _Mode(False, False, True, False) for i in range(5)})
    assert one == five == ("sphere.spot.pcss",) and t1 != t5
    assert group_loops(one) == group_loops(five)
    mixed, table = light_groups([s(0, "distant"), s(8, "sphere"), s(9, "sphere"),
                                 s(72, "rect"), s(73, "disk"), s(74, "rect")], {0, 9},
                                {0: _Mode(False, True, False, True),
                                 9: _Mode(True, False, False, False)}, {0: 3})
    assert mixed == ("distant.cascaded.limited", "sphere", "sphere.omni", "rect", "disk")
    got = read_group_table(b"\0" * 64 + table, mixed)
    assert got == {"distant.cascaded.limited": [(0, 3)], "sphere": [(8, 1)],
                   "sphere.omni": [(9, 1)], "rect": [(72, 1), (74, 1)], "disk": [(73, 1)]}


class _Mode:
    def __init__(self, omni, ortho, pcss, limited):
        self.omni, self.ortho, self.pcss, self.limited = omni, ortho, pcss, limited


MIXED = [
    ("sphere", {"translate": (-2.0, 4.0, 1.0), "cone": 50.0, "radius": 0.2}),   # spot, PCSS
    ("sphere", {"translate": (2.0, 4.0, -1.0), "cone": 40.0, "radius": 0.1,
                "point": True}),                                              # spot, hard
    ("sphere", {"translate": (0.0, 2.5, 2.0), "radius": 0.1, "intensity": 8.0}),  # omni
    ("distant", {"rotate": (-60.0, 30.0, 0.0), "intensity": 15000.0}),
    ("rect", {"translate": (-1.0, 3.0, -2.0), "rotate": (-70.0, 0.0, 0.0),
              "intensity": 5.0}),
    ("disk", {"translate": (1.5, 3.0, 2.5), "rotate": (-110.0, 0.0, 0.0),
              "intensity": 5.0, "radius": 0.4, "shadow": False}),
]


@pytest.mark.parametrize("aa", [1])
def test_n_lights_equal_the_sum_of_single_light_renders(make_engine, tmp_path, aa):
    """Six lights of five groups (PCSS spot, hard spot, omni sphere, distant, rect,
    unshadowed disk) in one render equal the sum of six renders with one light each, within
    float rounding; every light contributes."""
    size = dict(width=W, aovs=("color",))
    engine = make_engine(_scene(tmp_path / "all.usda", MIXED), samples=aa,
                         shadow_resolution=256)
    full = engine.render(None, **size)
    assert engine._planned.config.groups == ("distant.ortho.pcss", "sphere.spot.pcss",
                                             "sphere.spot", "sphere.omni.pcss", "rect.spot.pcss",
                                             "disk")
    parts = []
    for i, light in enumerate(MIXED):
        e = make_engine(_scene(tmp_path / f"only{i}.usda", [light]), samples=aa,
                        shadow_resolution=256)
        parts.append(e.render(None, **size).aovs["color"][..., :3].astype(np.float64))
        assert parts[-1].max() > 1e-3, f"light {i} gives nothing"
    total = np.sum(parts, axis=0)
    got = full.aovs["color"][..., :3].astype(np.float64)
    assert np.abs(got - total).max() <= 2e-5 * max(total.max(), 1.0) + 1e-6


def test_lights_past_the_link_bits_shade_and_shadow(make_engine, tmp_path):
    """20 shadowed spots: sphere lights 16-19 have no link bit and shadow records 72-75 (the
    shadow block grows to 120 records); the 20-light image is the 19-light image plus the
    image of light 19 alone, and light 19's shadow is in it (its own map)."""
    spots = [("sphere", {"translate": (-3.0 + 0.3 * k, 4.0, -1.0 + 0.1 * k), "cone": 45.0,
                         "radius": 0.1, "intensity": 20.0}) for k in range(20)]
    size = dict(width=W, aovs=("color",))
    e20 = make_engine(_scene(tmp_path / "s20.usda", spots), samples=1, shadow_resolution=256)
    f20 = e20.render(None, **size)
    plan = e20._plan
    assert {72, 73, 74, 75} <= plan.records and len(plan.block) == 120 * 160
    assert ("SHADOW_MANY_RECORDS", True) in e20._planned.config.defines()
    f19 = make_engine(_scene(tmp_path / "s19.usda", spots[:19]), samples=1,
                      shadow_resolution=256).render(None, **size)
    only = [dict(spots[19][1])]
    e1 = make_engine(_scene(tmp_path / "s1.usda", [("sphere", only[0])]), samples=1,
                     shadow_resolution=256)
    f1 = e1.render(None, **size)
    a = f20.aovs["color"][..., :3].astype(np.float64)
    b = f19.aovs["color"][..., :3].astype(np.float64) + f1.aovs["color"][..., :3]
    assert np.abs(a - b).max() <= 2e-5 * max(b.max(), 1.0) + 1e-6
    unshadowed = make_engine(_scene(tmp_path / "u.usda", [("sphere", dict(only[0],
                                                                          shadow=False))]),
                             samples=1).render(None, **size).aovs["color"][..., :3]
    u, s = unshadowed.sum(-1), f1.aovs["color"][..., :3].sum(-1)
    assert ((u - s > 0.3 * u) & (u > 1e-3)).sum() > 20      # the box's and ball's shadows
