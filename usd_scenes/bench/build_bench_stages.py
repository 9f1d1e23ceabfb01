"""Builds the benchmark stages of the change-tracking issue (deterministic):

- one_mover.usda: the 1,000 static cubes of ../tests/many_prims.usda (as a sublayer) plus one
  cube that moves over 22 frames, lit by a shadow-casting spot light: "one moving object
  among many static ones".
- clearcoat_anim.usda: a sphere whose clearcoat animates from 0 to 0.5 over 22 frames, for
  the specialisation trade-off (one program for the union vs a new one per segment).
- lights_1/4/16/64.usda: the light-count sweep of issue 11: one scene (a floor and 16 boxes
  and balls) lit by N shadow-casting spot lights (sphere lights with a 50-degree cone) on a
  grid above it, the total power the same for every N; 5 static frames.
- overdraw_1/10.usda: the overdraw stage of issue 11: a shot of 25 balls on a floor under
  two shadowed spots, once and as 10 interpenetrating copies (each copy shifted by up to
  2 cm), so the visible pixels stay the same and only the depth complexity grows.

Run: python usd_scenes/bench/build_bench_stages.py [--out DIR]
"""
from __future__ import annotations

import argparse
from pathlib import Path

from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

HERE = Path(__file__).resolve().parent


def one_mover(path: Path) -> None:
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(22)
    stage.SetTimeCodesPerSecond(24)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    # The sublayer is added last, so what is authored here does not depend on whether it
    # resolves while the file is written (the rebuild test writes it elsewhere).
    UsdGeom.Xform.Define(stage, "/World")
    mover = UsdGeom.Cube.Define(stage, "/World/Mover")
    mover.GetSizeAttr().Set(1.5)
    UsdGeom.PrimvarsAPI(mover).CreatePrimvar(
        "displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.constant).Set(
        [(1.0, 1.0, 1.0)])
    op = mover.AddTranslateOp()
    for t in range(1, 23):
        op.Set(Gf.Vec3d(-18.0 + 36.0 * (t - 1) / 21.0, 0.0, 2.0), Usd.TimeCode(t))
    spot = UsdLux.SphereLight.Define(stage, "/World/Spot")
    spot.CreateIntensityAttr(3000.0)
    spot.CreateNormalizeAttr(True)
    spot.CreateRadiusAttr(0.2)
    spot.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, 30.0))
    UsdLux.ShapingAPI.Apply(spot.GetPrim()).CreateShapingConeAngleAttr(40.0)
    UsdLux.ShadowAPI.Apply(spot.GetPrim()).CreateShadowEnableAttr(True)
    stage.SetDefaultPrim(stage.GetPrimAtPath("/World"))
    stage.GetRootLayer().subLayerPaths.append("../tests/many_prims.usda")
    stage.GetRootLayer().Save()


def clearcoat_anim(path: Path) -> None:
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(22)
    stage.SetTimeCodesPerSecond(24)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    world = UsdGeom.Xform.Define(stage, "/World")
    ball = UsdGeom.Sphere.Define(stage, "/World/Ball")
    UsdGeom.PrimvarsAPI(ball).CreatePrimvar(
        "displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.constant).Set(
        [(0.8, 0.1, 0.1)])
    mat = UsdShade.Material.Define(stage, "/World/Looks/Coat")
    ps = UsdShade.Shader.Define(stage, "/World/Looks/Coat/PS")
    ps.CreateIdAttr("UsdPreviewSurface")
    ps.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set((0.8, 0.1, 0.1))
    ps.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.4)
    cc = ps.CreateInput("clearcoat", Sdf.ValueTypeNames.Float)
    cc.Set(0.0, Usd.TimeCode(1))
    cc.Set(0.0, Usd.TimeCode(11))
    cc.Set(0.5, Usd.TimeCode(22))
    mat.CreateSurfaceOutput().ConnectToSource(ps.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(ball.GetPrim()).Bind(mat)
    light = UsdLux.DistantLight.Define(stage, "/World/Sun")
    light.CreateIntensityAttr(3.0)
    light.CreateNormalizeAttr(True)
    light.AddRotateXYZOp().Set(Gf.Vec3f(-40, 30, 0))
    cam = UsdGeom.Camera.Define(stage, "/World/main_cam")
    cam.CreateFocalLengthAttr(50.0)
    cam.CreateHorizontalApertureAttr(36.0)
    cam.CreateVerticalApertureAttr(27.0)
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 6))
    stage.SetDefaultPrim(world.GetPrim())
    stage.GetRootLayer().Save()


def _camera(stage, path: str, eye, target) -> None:
    cam = UsdGeom.Camera.Define(stage, path)
    cam.CreateFocalLengthAttr(35.0)
    cam.CreateHorizontalApertureAttr(36.0)
    cam.CreateVerticalApertureAttr(27.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 200.0))
    m = Gf.Matrix4d().SetLookAt(Gf.Vec3d(*eye), Gf.Vec3d(*target), Gf.Vec3d(0, 1, 0))
    cam.AddTransformOp().Set(m.GetInverse())


def _grey(stage, path: str, color, roughness: float) -> UsdShade.Material:
    mat = UsdShade.Material.Define(stage, path)
    ps = UsdShade.Shader.Define(stage, path + "/PS")
    ps.CreateIdAttr("UsdPreviewSurface")
    ps.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(color)
    ps.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(roughness)
    mat.CreateSurfaceOutput().ConnectToSource(ps.ConnectableAPI(), "surface")
    return mat


def _static_stage(path: Path, frames: int = 5):
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(frames)
    stage.SetTimeCodesPerSecond(24)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    return stage


def _floor(stage, path: str, half: float, mat) -> None:
    floor = UsdGeom.Mesh.Define(stage, path)
    floor.CreatePointsAttr([(-half, 0, -half), (half, 0, -half), (half, 0, half),
                            (-half, 0, half)])
    floor.CreateFaceVertexCountsAttr([4])
    floor.CreateFaceVertexIndicesAttr([0, 3, 2, 1])
    floor.CreateNormalsAttr([(0, 1, 0)] * 4)
    floor.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    UsdGeom.PrimvarsAPI(floor).CreatePrimvar(
        "displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.constant).Set(
        [(0.6, 0.6, 0.6)])
    UsdShade.MaterialBindingAPI.Apply(floor.GetPrim()).Bind(mat)


def light_count(path: Path, n: int) -> None:
    """N shadowed spot lights over one scene (the total power kept for every N)."""
    stage = _static_stage(path)
    world = UsdGeom.Xform.Define(stage, "/World")
    floor_mat = _grey(stage, "/World/Looks/Floor", (0.6, 0.6, 0.6), 0.6)
    obj_mat = _grey(stage, "/World/Looks/Objects", (0.7, 0.4, 0.2), 0.35)
    _floor(stage, "/World/Floor", 10.0, floor_mat)
    for i in range(16):
        x, z = -4.5 + 3.0 * (i % 4), -4.5 + 3.0 * (i // 4)
        if i % 2 == 0:
            prim = UsdGeom.Cube.Define(stage, f"/World/Box_{i:02d}")
            prim.GetSizeAttr().Set(1.2)
            prim.AddTranslateOp().Set(Gf.Vec3d(x, 0.6, z))
        else:
            prim = UsdGeom.Sphere.Define(stage, f"/World/Ball_{i:02d}")
            prim.GetRadiusAttr().Set(0.7)
            prim.AddTranslateOp().Set(Gf.Vec3d(x, 0.7, z))
        UsdShade.MaterialBindingAPI.Apply(prim.GetPrim()).Bind(obj_mat)
    side = max(1, int(round(n ** 0.5)))
    rows = (n + side - 1) // side
    for k in range(n):
        light = UsdLux.SphereLight.Define(stage, f"/World/Lights/Spot_{k:02d}")
        light.CreateIntensityAttr(1500.0 / n)
        light.CreateNormalizeAttr(True)
        light.CreateRadiusAttr(0.15)
        light.CreateColorAttr(Gf.Vec3f(1.0, 0.9 + 0.1 * (k % 2), 0.8 + 0.2 * (k % 3) / 2))
        x = 0.0 if side == 1 else -6.0 + 12.0 * (k % side) / (side - 1)
        z = 0.0 if rows == 1 else -6.0 + 12.0 * (k // side) / (rows - 1)
        xf = UsdGeom.Xformable(light)
        xf.AddTranslateOp().Set(Gf.Vec3d(x, 9.0, z))
        xf.AddRotateXYZOp().Set(Gf.Vec3f(-90.0 + 0.5 * x, 0.0, 0.5 * z))
        UsdLux.ShapingAPI.Apply(light.GetPrim()).CreateShapingConeAngleAttr(50.0)
        UsdLux.ShapingAPI(light.GetPrim()).CreateShapingConeSoftnessAttr(0.2)
        UsdLux.ShadowAPI.Apply(light.GetPrim()).CreateShadowEnableAttr(True)
    _camera(stage, "/World/main_cam", (0.0, 9.0, 15.0), (0.0, 0.0, 0.0))
    stage.SetDefaultPrim(world.GetPrim())
    stage.GetRootLayer().Save()


def overdraw(path: Path, copies: int) -> None:
    """25 balls on a floor, drawn as ``copies`` interpenetrating copies (deterministic
    shifts of at most 2 cm): the same visible pixels, ``copies`` times the depth complexity."""
    stage = _static_stage(path)
    world = UsdGeom.Xform.Define(stage, "/World")
    floor_mat = _grey(stage, "/World/Looks/Floor", (0.6, 0.6, 0.6), 0.6)
    obj_mat = _grey(stage, "/World/Looks/Objects", (0.3, 0.5, 0.7), 0.3)
    for c in range(copies):
        shift = Gf.Vec3d(0.02 * ((c * 7) % 10) / 9.0 - 0.01, 0.02 * ((c * 3) % 10) / 9.0 - 0.01,
                         0.02 * ((c * 5) % 10) / 9.0 - 0.01) if copies > 1 else Gf.Vec3d(0)
        copy = UsdGeom.Xform.Define(stage, f"/World/Copy_{c:02d}")
        copy.AddTranslateOp().Set(shift)
        _floor(stage, f"/World/Copy_{c:02d}/Floor", 8.0, floor_mat)
        for i in range(25):
            ball = UsdGeom.Sphere.Define(stage, f"/World/Copy_{c:02d}/Ball_{i:02d}")
            ball.GetRadiusAttr().Set(0.6)
            ball.AddTranslateOp().Set(Gf.Vec3d(-5.0 + 2.5 * (i % 5), 0.6, -5.0 + 2.5 * (i // 5)))
            UsdShade.MaterialBindingAPI.Apply(ball.GetPrim()).Bind(obj_mat)
    for k, (x, z) in enumerate(((-4.0, 3.0), (4.0, -2.0))):
        light = UsdLux.SphereLight.Define(stage, f"/World/Lights/Spot_{k}")
        light.CreateIntensityAttr(700.0)
        light.CreateNormalizeAttr(True)
        light.CreateRadiusAttr(0.2)
        xf = UsdGeom.Xformable(light)
        xf.AddTranslateOp().Set(Gf.Vec3d(x, 10.0, z))
        xf.AddRotateXYZOp().Set(Gf.Vec3f(-90.0 + 2.0 * z, 0.0, 2.0 * x))
        UsdLux.ShapingAPI.Apply(light.GetPrim()).CreateShapingConeAngleAttr(60.0)
        UsdLux.ShadowAPI.Apply(light.GetPrim()).CreateShadowEnableAttr(True)
    _camera(stage, "/World/main_cam", (0.0, 8.0, 13.0), (0.0, 0.0, 0.0))
    stage.SetDefaultPrim(world.GetPrim())
    stage.GetRootLayer().Save()


STAGES = {"one_mover.usda": one_mover, "clearcoat_anim.usda": clearcoat_anim}
STAGES.update({f"lights_{n}.usda": (lambda p, n=n: light_count(p, n)) for n in (1, 4, 16, 64)})
STAGES.update({f"overdraw_{n}.usda": (lambda p, n=n: overdraw(p, n)) for n in (1, 10)})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE)
    ap.add_argument("names", nargs="*", help="only these stages (default: all)")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name, fn in STAGES.items():
        if args.names and name not in args.names:
            continue
        target = args.out / name
        if target.exists():
            target.unlink()
        fn(target)


if __name__ == "__main__":
    main()
