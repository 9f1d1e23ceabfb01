#!/usr/bin/env python
"""Write the production-asset stages of issue 16 (deterministic: a rebuild reproduces the
committed files byte for byte; ``tests/test_usd_scenes.py`` checks it)::

    python usd_scenes/assets/build_assets.py [--out DIR]

- ``subdiv_creases.usda``: four Catmull-Clark cubes whose top rings carry creases of
  sharpness 0, 1, 2 and infinite, a Loop-scheme octahedron, a cube with a corner and a hole,
  on a ground plane under a distant light; camera ``/main_cam``. Render it with
  ``--complexity high`` (at ``low``, the default, the control cages are drawn).
- ``skinned_character.usda``: a small skinned character (see ``build_skinned``).
- ``curves_points.usda``: BasisCurves and Points (see ``build_curves_points``).
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade, Vt

HERE = Path(__file__).resolve().parent

CUBE_PTS = [(-1, -1, 1), (1, -1, 1), (-1, 1, 1), (1, 1, 1), (-1, 1, -1), (1, 1, -1),
            (-1, -1, -1), (1, -1, -1)]
CUBE_COUNTS = [4] * 6
CUBE_IDX = [0, 1, 3, 2, 2, 3, 5, 4, 4, 5, 7, 6, 6, 7, 1, 0, 1, 7, 5, 3, 6, 0, 2, 4]


def _new_stage(path: Path, start: float = 1, end: float = 1) -> Usd.Stage:
    layer = Sdf.Layer.CreateNew(str(path))
    stage = Usd.Stage.Open(layer)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetStartTimeCode(start)
    stage.SetEndTimeCode(end)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    return stage


def _material(stage, path: str, colour, roughness=0.45, metallic=0.0) -> UsdShade.Material:
    mat = UsdShade.Material.Define(stage, path)
    ps = UsdShade.Shader.Define(stage, path + "/PreviewSurface")
    ps.CreateIdAttr("UsdPreviewSurface")
    ps.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*colour))
    ps.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(roughness)
    ps.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(metallic)
    mat.CreateSurfaceOutput().ConnectToSource(ps.ConnectableAPI(), "surface")
    return mat


def _bind(gprim, mat) -> None:
    """Bind ``mat`` and give the gprim its diffuse colour as displayColor too."""
    prim = gprim.GetPrim()
    UsdShade.MaterialBindingAPI.Apply(prim).Bind(mat)
    colour = UsdShade.Shader(mat.GetPrim().GetChild("PreviewSurface")).GetInput(
        "diffuseColor").Get()
    UsdGeom.Gprim(prim).CreateDisplayColorAttr([colour])


def _ground(stage, size=12.0, y=-1.0) -> None:
    g = UsdGeom.Mesh.Define(stage, "/World/Ground")
    s = size / 2
    g.CreatePointsAttr([(-s, y, -s), (s, y, -s), (s, y, s), (-s, y, s)])
    g.CreateFaceVertexCountsAttr([4])
    g.CreateFaceVertexIndicesAttr([0, 3, 2, 1])
    g.CreateSubdivisionSchemeAttr("none")
    g.CreateExtentAttr([(-s, y, -s), (s, y, s)])
    _bind(g, _material(stage, "/World/Looks/Ground", (0.5, 0.5, 0.5), 0.8))


def _sun(stage, rot=(-50.0, 30.0, 0.0), intensity=2.5) -> None:
    sun = UsdLux.DistantLight.Define(stage, "/World/Sun")
    sun.AddRotateXYZOp().Set(Gf.Vec3f(*rot))
    sun.CreateIntensityAttr(intensity)
    sun.CreateNormalizeAttr(True)
    sun.CreateAngleAttr(2.0)
    dome = UsdLux.DomeLight.Define(stage, "/World/Sky")
    dome.CreateIntensityAttr(0.35)


def _camera(stage, eye, target, focal=35.0, path="/main_cam") -> None:
    cam = UsdGeom.Camera.Define(stage, path)
    view = Gf.Matrix4d().SetLookAt(Gf.Vec3d(*eye), Gf.Vec3d(*target), Gf.Vec3d(0, 1, 0))
    cam.AddTransformOp().Set(view.GetInverse())
    cam.CreateFocalLengthAttr(focal)
    cam.CreateHorizontalApertureAttr(36.0)
    cam.CreateVerticalApertureAttr(24.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 100.0))


def _cube(stage, path, x, z=0.0, **attrs) -> UsdGeom.Mesh:
    m = UsdGeom.Mesh.Define(stage, path)
    m.CreatePointsAttr([Gf.Vec3f(*p) for p in CUBE_PTS])
    m.CreateFaceVertexCountsAttr(CUBE_COUNTS)
    m.CreateFaceVertexIndicesAttr(CUBE_IDX)
    m.CreateSubdivisionSchemeAttr("catmullClark")
    m.CreateExtentAttr([(-1, -1, -1), (1, 1, 1)])
    for k, v in attrs.items():
        getattr(m, f"Create{k}Attr")(v)
    m.AddTranslateOp().Set(Gf.Vec3d(x, 0.0, z))
    m.AddScaleOp().Set(Gf.Vec3f(0.8, 0.8, 0.8))
    return m


def build_subdiv(out: Path) -> None:
    stage = _new_stage(out / "subdiv_creases.usda")
    _ground(stage, y=-0.8)
    _sun(stage)
    red = _material(stage, "/World/Looks/Clay", (0.75, 0.32, 0.2), 0.5)
    blue = _material(stage, "/World/Looks/Blue", (0.2, 0.4, 0.75), 0.35)
    ring = [2, 3, 5, 4, 2]          # the top face's boundary
    for k, s in enumerate((0.0, 1.0, 2.0, 10.0)):
        kw = {} if s == 0 else dict(CreaseIndices=ring, CreaseLengths=[5],
                                    CreaseSharpnesses=[s])
        c = _cube(stage, f"/World/Crease_{['smooth', 's1', 's2', 'inf'][k]}",
                  -3.3 + 2.2 * k, -1.2, **kw)
        _bind(c, red)
    corner = _cube(stage, "/World/CornerHole", -1.1, 1.4, CornerIndices=[3],
                   CornerSharpnesses=[10.0], HoleIndices=[0])
    corner.CreateDoubleSidedAttr(True)
    _bind(corner, blue)
    octa = UsdGeom.Mesh.Define(stage, "/World/LoopOcta")
    octa.CreatePointsAttr([(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1),
                           (0, 0, -1)])
    octa.CreateFaceVertexCountsAttr([3] * 8)
    octa.CreateFaceVertexIndicesAttr([0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5,
                                      3, 1, 5, 0, 3, 5])
    octa.CreateSubdivisionSchemeAttr("loop")
    octa.CreateExtentAttr([(-1, -1, -1), (1, 1, 1)])
    octa.AddTranslateOp().Set(Gf.Vec3d(1.6, 0.0, 1.4))
    octa.AddScaleOp().Set(Gf.Vec3f(0.8, 0.8, 0.8))
    _bind(octa, blue)
    _camera(stage, (0.0, 4.2, 8.5), (0.0, -0.2, 0.0), 30.0)
    stage.GetRootLayer().Save()


BUILDERS = [build_subdiv]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for b in BUILDERS:
        b(args.out)


if __name__ == "__main__":
    main()
