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
- ``materialx_look.usda`` + ``looks.mtlx``: MaterialX looks (see ``build_materialx``).
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade, UsdSkel, Vt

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


# ---------------------------------------------------------------- skinned character
JOINTS = ["Hips", "Hips/Spine", "Hips/Spine/Head", "Hips/Spine/ArmL"]
# rest (local) translations, in the skeleton's space (authored 2x: the Skeleton prim's
# xform scales everything by 0.5, as converted assets often carry the scale there)
REST_T = [(0.0, 1.2, 0.0), (0.0, 1.6, 0.0), (0.0, 1.0, 0.0), (0.7, 0.4, 0.0)]
FRAMES = range(1, 25)


def _world_bind() -> list:
    acc, out = {}, []
    for j, t in zip(JOINTS, REST_T):
        parent = j.rsplit("/", 1)[0] if "/" in j else None
        base = acc[parent] if parent else (0.0, 0.0, 0.0)
        acc[j] = tuple(a + b for a, b in zip(base, t))
        out.append(Gf.Matrix4d().SetTranslate(Gf.Vec3d(*acc[j])))
    return out, acc


def _mesh(stage, path, pts, faces, scheme="none"):
    m = UsdGeom.Mesh.Define(stage, path)
    m.CreatePointsAttr([Gf.Vec3f(*p) for p in pts])
    m.CreateFaceVertexCountsAttr([len(f) for f in faces])
    m.CreateFaceVertexIndicesAttr([i for f in faces for i in f])
    m.CreateSubdivisionSchemeAttr(scheme)
    lo = [min(p[k] for p in pts) for k in range(3)]
    hi = [max(p[k] for p in pts) for k in range(3)]
    m.CreateExtentAttr([Gf.Vec3f(*lo), Gf.Vec3f(*hi)])
    return m


def _tube(y0, y1, rings, sides, radius, axis_y=True, centre=(0.0, 0.0)):
    pts, faces = [], []
    for r in range(rings):
        t = y0 + (y1 - y0) * r / (rings - 1)
        for s in range(sides):
            a = 2 * math.pi * s / sides
            u, v = radius * math.cos(a), radius * math.sin(a)
            pts.append((centre[0] + u, t, centre[1] + v) if axis_y
                       else (t, centre[0] + u, centre[1] + v))
    for r in range(rings - 1):
        for s in range(sides):
            a, b = r * sides + s, r * sides + (s + 1) % sides
            f = [a, a + sides, b + sides, b] if axis_y else [a, b, b + sides, a + sides]
            faces.append(f)
    bottom = list(range(sides))
    top = [(rings - 1) * sides + s for s in range(sides)]
    faces.append(bottom)
    faces.append(top[::-1])
    return pts, faces


def _set_influences(mesh, indices, weights, size, interpolation="vertex"):
    api = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    api.CreateJointIndicesPrimvar(interpolation == "constant", size).Set(Vt.IntArray(indices))
    api.CreateJointWeightsPrimvar(interpolation == "constant", size).Set(
        Vt.FloatArray([round(w, 6) for w in weights]))
    return api


def _smooth(a, b, x):
    t = min(max((x - a) / (b - a), 0.0), 1.0)
    return t * t * (3 - 2 * t)


def build_skinned(out: Path) -> None:
    stage = _new_stage(out / "skinned_character.usda", 1, 24)
    stage.SetTimeCodesPerSecond(24)
    _ground(stage, 8.0, 0.0)
    _sun(stage, (-40.0, 35.0, 0.0))
    root = UsdSkel.Root.Define(stage, "/World/Character")
    skel = UsdSkel.Skeleton.Define(stage, "/World/Character/Skel")
    skel.AddScaleOp().Set(Gf.Vec3f(0.5, 0.5, 0.5))
    bind, world = _world_bind()
    skel.CreateJointsAttr(JOINTS)
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray(bind))
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray(
        [Gf.Matrix4d().SetTranslate(Gf.Vec3d(*t)) for t in REST_T]))
    anim = UsdSkel.Animation.Define(stage, "/World/Character/Skel/Anim")
    anim.CreateJointsAttr(JOINTS)
    anim.CreateTranslationsAttr(Vt.Vec3fArray([Gf.Vec3f(*t) for t in REST_T]))
    anim.CreateScalesAttr(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * len(JOINTS)))
    rot = anim.CreateRotationsAttr()
    anim.CreateBlendShapesAttr(["bulge"])
    bsw = anim.CreateBlendShapeWeightsAttr()
    for f in FRAMES:
        ph = 2 * math.pi * (f - 1) / 23.0
        angles = [(Gf.Vec3d(0, 1, 0), 25 * math.sin(ph)),           # hips: sway
                  (Gf.Vec3d(0, 0, 1), 30 * math.sin(0.5 * ph)),     # spine: bend
                  (Gf.Vec3d(1, 0, 0), 20 * math.sin(2 * ph)),       # head: nod
                  (Gf.Vec3d(0, 0, 1), -60 + 90 * math.sin(0.5 * ph))]  # arm: raise
        rot.Set(Vt.QuatfArray([Gf.Quatf(Gf.Rotation(a, d).GetQuat()) for a, d in angles]), f)
        bsw.Set(Vt.FloatArray([round(0.5 - 0.5 * math.cos(ph), 6)]), f)
    UsdSkel.BindingAPI.Apply(root.GetPrim()).CreateSkeletonRel().SetTargets([skel.GetPath()])
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets(
        [anim.GetPath()])
    skin = _material(stage, "/World/Looks/Skin", (0.8, 0.55, 0.4), 0.55)
    cloth = _material(stage, "/World/Looks/Cloth", (0.2, 0.35, 0.7), 0.7)
    # body: a smooth tube over hips and spine (two influences a point), subdivided
    pts, faces = _tube(0.4, 3.6, 9, 8, 0.45)
    body = _mesh(stage, "/World/Character/Body", pts, faces, "catmullClark")
    ji, jw = [], []
    for p in pts:
        w = _smooth(1.4, 2.6, p[1])
        ji += [0, 1]
        jw += [1 - w, w]
    _set_influences(body, ji, jw, 2).CreateSkeletonRel().SetTargets([skel.GetPath()])
    _bind(body, cloth)
    # head: a box authored around the origin, placed by skel:geomBindTransform, rigidly
    # bound (constant influence) to the head through a skel:joints subset, with a blend
    # shape (and an in-between at weight 0.5) pushing its front out
    h = 0.5
    hp = [(x, y, z) for z in (-h, h) for y in (-h, h) for x in (-h, h)]
    hf = [(1, 3, 7, 5), (0, 4, 6, 2), (2, 6, 7, 3), (0, 1, 5, 4), (4, 5, 7, 6), (0, 2, 3, 1)]
    head = _mesh(stage, "/World/Character/Head", hp, [list(f) for f in hf])
    face_n = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
    head.CreateNormalsAttr([Gf.Vec3f(*face_n[k]) for k in range(6) for _ in range(4)])
    head.SetNormalsInterpolation(UsdGeom.Tokens.faceVarying)
    hapi = _set_influences(head, [0], [1.0], 1, "constant")
    hapi.CreateJointsAttr(["Hips/Spine/Head"])
    hapi.CreateGeomBindTransformAttr(Gf.Matrix4d().SetTranslate(Gf.Vec3d(0, 4.15, 0)))
    hapi.CreateBlendShapesAttr(["bulge"])
    shape = UsdSkel.BlendShape.Define(stage, "/World/Character/Head/Bulge")
    front = [4, 5, 6, 7]
    shape.CreateOffsetsAttr(Vt.Vec3fArray([Gf.Vec3f(0, 0, 0.6)] * 4))
    shape.CreatePointIndicesAttr(Vt.IntArray(front))
    half = shape.CreateInbetween("half")
    half.SetWeight(0.5)
    half.SetOffsets(Vt.Vec3fArray([Gf.Vec3f(0.25, 0.2, 0.5)] * 4))
    hapi.CreateBlendShapeTargetsRel().SetTargets([shape.GetPath()])
    _bind(head, skin)
    # arm: a horizontal tube from the shoulder, dual-quaternion skinned over a two-joint
    # subset (spine, arm)
    apts, afaces = _tube(0.45, 2.6, 8, 6, 0.16, axis_y=False, centre=(3.2, 0.0))
    arm = _mesh(stage, "/World/Character/ArmL", apts, afaces, "catmullClark")
    ji, jw = [], []
    for p in apts:
        w = _smooth(0.5, 1.1, p[0])
        ji += [0, 1]
        jw += [1 - w, w]
    aapi = _set_influences(arm, ji, jw, 2)
    aapi.CreateJointsAttr(["Hips/Spine", "Hips/Spine/ArmL"])
    aapi.CreateSkinningMethodAttr("dualQuaternion")
    _bind(arm, skin)
    del world
    _camera(stage, (2.0, 1.9, 4.0), (0.2, 1.05, 0.0), 35.0)
    stage.GetRootLayer().Save()


# ---------------------------------------------------------------- curves and points
def _lcg(seed: int):
    """A tiny deterministic generator (the build must reproduce byte for byte)."""
    state = seed

    def rnd() -> float:
        nonlocal state
        state = (1103515245 * state + 12345) % (1 << 31)
        return state / float(1 << 31)
    return rnd


def build_curves_points(out: Path) -> None:
    stage = _new_stage(out / "curves_points.usda")
    _ground(stage, 8.0, 0.0)
    _sun(stage, (-45.0, -30.0, 0.0), 3.0)
    rnd = _lcg(7)
    # grass: cubic bspline blades, pinned (they start at the ground), widths tapering
    # per vertex, a colour per blade (uniform), a green material multiplying nothing:
    # the diffuseColor comes from displayColor through a primvar reader
    blades, pts, widths, cols = 60, [], [], []
    for b in range(blades):
        x, z = -2.6 + 2.0 * rnd(), -1.2 + 2.4 * rnd()
        lean, h = 0.6 * (rnd() - 0.5), 0.6 + 0.5 * rnd()
        for k in range(5):
            t = k / 4
            pts.append((round(x + lean * t * t, 5), round(h * t, 5), round(z + 0.1 * t, 5)))
            widths.append(round(0.05 * (1 - 0.85 * t), 5))
        g = 0.35 + 0.4 * rnd()
        cols.append((round(0.25 * g, 4), round(g, 4), round(0.12 * g, 4)))
    grass = UsdGeom.BasisCurves.Define(stage, "/World/Grass")
    grass.CreateTypeAttr("cubic")
    grass.CreateBasisAttr("bspline")
    grass.CreateWrapAttr("pinned")
    grass.CreateCurveVertexCountsAttr([5] * blades)
    grass.CreatePointsAttr([Gf.Vec3f(*p) for p in pts])
    grass.CreateWidthsAttr(widths)
    grass.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    pv = grass.CreateDisplayColorPrimvar(UsdGeom.Tokens.uniform)
    pv.Set([Gf.Vec3f(*c) for c in cols])
    mat = UsdShade.Material.Define(stage, "/World/Looks/Grass")
    ps = UsdShade.Shader.Define(stage, "/World/Looks/Grass/PreviewSurface")
    ps.CreateIdAttr("UsdPreviewSurface")
    ps.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.6)
    rd = UsdShade.Shader.Define(stage, "/World/Looks/Grass/Colour")
    rd.CreateIdAttr("UsdPrimvarReader_float3")
    rd.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("displayColor")
    ps.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
        rd.CreateOutput("result", Sdf.ValueTypeNames.Float3))
    mat.CreateSurfaceOutput().ConnectToSource(ps.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(grass.GetPrim()).Bind(mat)
    # ribbons: linear and Catmull-Rom strips with authored normals (oriented), one periodic
    # bezier ring lying flat
    rib = UsdGeom.BasisCurves.Define(stage, "/World/Ribbons")
    rib.CreateTypeAttr("cubic")
    rib.CreateBasisAttr("catmullRom")
    rib.CreateWrapAttr("pinned")
    rpts = [(0.4 + 0.25 * math.sin(1.7 * k), 0.15 + 0.3 * k, 0.2 * math.cos(1.3 * k))
            for k in range(6)]
    rib.CreateCurveVertexCountsAttr([6])
    rib.CreatePointsAttr([Gf.Vec3f(*[round(c, 5) for c in p]) for p in rpts])
    rib.CreateWidthsAttr([0.22])
    rib.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    rib.CreateNormalsAttr([Gf.Vec3f(0, 0, 1)] * 6)
    rib.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    _bind(rib, _material(stage, "/World/Looks/Ribbon", (0.85, 0.2, 0.25), 0.4))
    ring = UsdGeom.BasisCurves.Define(stage, "/World/Ring")
    ring.CreateTypeAttr("cubic")
    ring.CreateBasisAttr("bezier")
    ring.CreateWrapAttr("periodic")
    k = 0.5523
    rp = [(1, 0), (1, k), (k, 1), (0, 1), (-k, 1), (-1, k), (-1, 0), (-1, -k), (-k, -1),
          (0, -1), (k, -1), (1, -k)]
    ring.CreateCurveVertexCountsAttr([12])
    ring.CreatePointsAttr([Gf.Vec3f(1.6 + 0.5 * x, 0.05, 0.6 + 0.5 * y) for x, y in rp])
    ring.CreateWidthsAttr([0.08])
    ring.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    _bind(ring, _material(stage, "/World/Looks/Gold", (0.9, 0.7, 0.3), 0.25, 1.0))
    # points: particles in a helix, widths and colours per point
    ppts, pw, pc = [], [], []
    for i in range(40):
        a = 0.5 * i
        ppts.append((round(-1.6 + 0.35 * math.cos(a), 5), round(0.1 + 0.04 * i, 5),
                     round(0.9 + 0.35 * math.sin(a), 5)))
        pw.append(round(0.05 + 0.002 * i, 5))
        pc.append((round(0.2 + 0.02 * i, 4), 0.3, round(1.0 - 0.02 * i, 4)))
    dots = UsdGeom.Points.Define(stage, "/World/Particles")
    dots.CreatePointsAttr([Gf.Vec3f(*p) for p in ppts])
    dots.CreateWidthsAttr(pw)
    dots.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex).Set([Gf.Vec3f(*c) for c in pc])
    # instancing: a PointInstancer of one hair tuft (three linear curves)
    inst = UsdGeom.PointInstancer.Define(stage, "/World/Tufts")
    proto = UsdGeom.BasisCurves.Define(stage, "/World/Tufts/Prototypes/Tuft")
    proto.CreateTypeAttr("linear")
    proto.CreateCurveVertexCountsAttr([3, 3, 3])
    proto.CreatePointsAttr([(0, 0, 0), (0.05, 0.2, 0), (0.12, 0.35, 0),
                            (0, 0, 0), (-0.02, 0.25, 0.04), (-0.06, 0.4, 0.1),
                            (0, 0, 0), (-0.03, 0.22, -0.05), (-0.02, 0.3, -0.12)])
    proto.CreateWidthsAttr([0.025])
    proto.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    proto.CreateDisplayColorAttr([(0.95, 0.9, 0.8)])
    inst.CreatePrototypesRel().SetTargets([proto.GetPath()])
    inst.CreateProtoIndicesAttr([0] * 5)
    inst.CreatePositionsAttr([Gf.Vec3f(1.0 + 0.3 * i, 0.0, -0.8) for i in range(5)])
    _camera(stage, (0.0, 1.6, 4.6), (0.0, 0.45, 0.0), 35.0)
    stage.GetRootLayer().Save()


# ---------------------------------------------------------------- MaterialX looks
LOOKS_MTLX = """<?xml version="1.0"?>
<materialx version="1.39">
  <!-- A brick look for hdfx's MaterialX reader (usd_scenes/assets/materialx_look.usda
       references it; the pip usd-core cannot compose .mtlx, hdfx reads it itself). -->
  <image name="brick_colour" type="color3">
    <input name="file" type="filename" value="../sample_shot/textures/brick_diffuse.png"
           colorspace="srgb_texture" />
  </image>
  <image name="brick_normal_map" type="vector3">
    <input name="file" type="filename" value="../sample_shot/textures/brick_normal.png" />
  </image>
  <normalmap name="brick_normal" type="vector3">
    <input name="in" type="vector3" nodename="brick_normal_map" />
  </normalmap>
  <standard_surface name="Brick_SS" type="surfaceshader">
    <input name="base" type="float" value="0.9" />
    <input name="base_color" type="color3" nodename="brick_colour" />
    <input name="specular_roughness" type="float" value="0.55" />
    <input name="normal" type="vector3" nodename="brick_normal" />
  </standard_surface>
  <surfacematerial name="Brick" type="material">
    <input name="surfaceshader" type="surfaceshader" nodename="Brick_SS" />
  </surfacematerial>
</materialx>
"""


def _mx_shader(stage, path, sid, **inputs):
    sh = UsdShade.Shader.Define(stage, path)
    sh.CreateIdAttr(sid)
    for name, (tn, value) in inputs.items():
        inp = sh.CreateInput(name, getattr(Sdf.ValueTypeNames, tn))
        if isinstance(value, UsdShade.Shader):
            inp.ConnectToSource(value.ConnectableAPI(), "out")
        else:
            inp.Set(value)
    return sh


def _mx_material(stage, path, surface) -> UsdShade.Material:
    mat = UsdShade.Material.Define(stage, path)
    mat.CreateSurfaceOutput("mtlx").ConnectToSource(surface.ConnectableAPI(), "out")
    return mat


def _uv_sphere(stage, path, radius, around=32, rings=16) -> UsdGeom.Mesh:
    """A lat-long sphere mesh with st (u around, v from the bottom), seams split."""
    pts, st, faces = [], [], []
    for r in range(rings + 1):
        lat = math.pi * r / rings
        for a in range(around + 1):
            lon = 2 * math.pi * a / around
            pts.append((round(radius * math.sin(lat) * math.cos(lon), 6),
                        round(radius * math.cos(lat), 6),
                        round(-radius * math.sin(lat) * math.sin(lon), 6)))
            st.append((round(2 * a / around, 6), round(1 - r / rings, 6)))
    for r in range(rings):
        for a in range(around):
            i = r * (around + 1) + a
            faces.append([i, i + around + 1, i + around + 2, i + 1])
    m = _mesh(stage, path, pts, faces, "catmullClark")
    UsdGeom.PrimvarsAPI(m).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                         UsdGeom.Tokens.vertex).Set(
        [Gf.Vec2f(*p) for p in st])
    return m


def build_materialx(out: Path) -> None:
    (out / "looks.mtlx").write_text(LOOKS_MTLX)
    stage = _new_stage(out / "materialx_look.usda")
    _ground(stage, 8.0, 0.0)
    _sun(stage, (-40.0, 25.0, 0.0), 3.0)
    looks = "/World/Looks"
    # 1. the .mtlx document, referenced (hdfx reads it with the materialx package)
    doc_mat = UsdShade.Material.Define(stage, looks + "/BrickDoc")
    doc_mat.GetPrim().GetReferences().AddReference("./looks.mtlx", "/MaterialX/Materials/Brick")
    # 2. the same look as a flattened network in USD
    img = _mx_shader(stage, looks + "/BrickFlat/colour", "ND_image_color3",
                     file=("Asset", Sdf.AssetPath("../sample_shot/textures/brick_diffuse.png")))
    img.GetInput("file").GetAttr().SetColorSpace("srgb_texture")
    nimg = _mx_shader(stage, looks + "/BrickFlat/normal_map", "ND_image_vector3",
                      file=("Asset", Sdf.AssetPath("../sample_shot/textures/brick_normal.png")))
    nmap = _mx_shader(stage, looks + "/BrickFlat/normal", "ND_normalmap", **{"in": ("Float3",
                                                                                  nimg)})
    ss = _mx_shader(stage, looks + "/BrickFlat/Brick_SS", "ND_standard_surface_surfaceshader",
                    base=("Float", 0.9), base_color=("Color3f", img),
                    specular_roughness=("Float", 0.55), normal=("Float3", nmap))
    flat = _mx_material(stage, looks + "/BrickFlat", ss)
    # 3. open_pbr_surface: a blue metal with a coat
    op = _mx_shader(stage, looks + "/BlueMetal/SS", "ND_open_pbr_surface_surfaceshader",
                    base_color=("Color3f", Gf.Vec3f(0.25, 0.45, 0.9)),
                    base_metalness=("Float", 1.0), specular_roughness=("Float", 0.3),
                    coat_weight=("Float", 0.6), coat_roughness=("Float", 0.05))
    blue = _mx_material(stage, looks + "/BlueMetal", op)
    # 4. ND_UsdPreviewSurface: exactly a UsdPreviewSurface
    pv = _mx_shader(stage, looks + "/Gold/SS", "ND_UsdPreviewSurface_surfaceshader",
                    diffuseColor=("Color3f", Gf.Vec3f(0.9, 0.65, 0.25)),
                    metallic=("Float", 1.0), roughness=("Float", 0.35))
    gold = _mx_material(stage, looks + "/Gold", pv)
    for k, (name, mat) in enumerate((("BallDoc", doc_mat), ("BallFlat", flat),
                                     ("BallOpenPBR", blue), ("BallPreview", gold))):
        ball = _uv_sphere(stage, f"/World/{name}", 0.5)
        ball.AddTranslateOp().Set(Gf.Vec3d(-1.8 + 1.2 * k, 0.5, 0.0))
        ball.CreateDisplayColorAttr([(0.5, 0.5, 0.5)])
        UsdShade.MaterialBindingAPI.Apply(ball.GetPrim()).Bind(mat)
    _camera(stage, (0.0, 1.6, 4.2), (0.0, 0.45, 0.0), 35.0)
    stage.GetRootLayer().Save()


BUILDERS = [build_subdiv, build_skinned, build_curves_points, build_materialx]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for b in BUILDERS:
        b(args.out)


if __name__ == "__main__":
    main()
