"""Builds the benchmark stages of the change-tracking issue (deterministic):

- one_mover.usda: the 1,000 static cubes of ../tests/many_prims.usda (as a sublayer) plus one
  cube that moves over 22 frames, lit by a shadow-casting spot light: "one moving object
  among many static ones".
- clearcoat_anim.usda: a sphere whose clearcoat animates from 0 to 0.5 over 22 frames, for
  the specialisation trade-off (one program for the union vs a new one per segment).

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name, fn in (("one_mover.usda", one_mover), ("clearcoat_anim.usda", clearcoat_anim)):
        target = args.out / name
        if target.exists():
            target.unlink()
        fn(target)


if __name__ == "__main__":
    main()
