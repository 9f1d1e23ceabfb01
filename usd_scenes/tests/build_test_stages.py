#!/usr/bin/env python
"""Write the small, analytically checkable hdfx test stages.

Every stage here is tiny and has numbers a test can compute expected pixels
from; ``usd_scenes/tests/README.md`` documents them.  The output is
deterministic (no randomness except a fixed-seed byte pattern for
``bad/corrupt.usda``), so rerunning reproduces the committed files byte for
byte::

    python usd_scenes/tests/build_test_stages.py [--out DIR]

Conventions shared by all stages (unless a stage says otherwise): upAxis Y,
metersPerUnit 1, geometry under ``/World`` (the defaultPrim), cameras at the
root looking down their local -Z, no lights, no materials, a constant
``primvars:displayColor`` on every mesh, ``subdivisionScheme = "none"``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

HERE = Path(__file__).resolve().parent

Color = tuple[float, float, float]
Vec3 = tuple[float, float, float]

RED: Color = (1.0, 0.0, 0.0)
GREEN: Color = (0.0, 1.0, 0.0)
BLUE: Color = (0.0, 0.0, 1.0)
YELLOW: Color = (1.0, 1.0, 0.0)
CYAN: Color = (0.0, 1.0, 1.0)
MAGENTA: Color = (1.0, 0.0, 1.0)
WHITE: Color = (1.0, 1.0, 1.0)
GREY: Color = (0.5, 0.5, 0.5)
ORANGE: Color = (1.0, 0.5, 0.0)
PURPLE: Color = (0.5, 0.0, 1.0)

# A 35 mm "full aperture" square: 20.955 mm (0.825 in), USD's default width.
SQUARE_APERTURE = 20.955


# --------------------------------------------------------------------------
# Geometry helpers
# --------------------------------------------------------------------------

# Cube corner order: bit 0 = +x, bit 1 = +y, bit 2 = +z.
_CUBE_CORNERS = [(x, y, z) for z in (-1, 1) for y in (-1, 1) for x in (-1, 1)]
# Outward, counter-clockwise (rightHanded) faces: +X, -X, +Y, -Y, +Z, -Z.
_CUBE_FACES = [
    (1, 3, 7, 5),
    (0, 4, 6, 2),
    (2, 6, 7, 3),
    (0, 1, 5, 4),
    (4, 5, 7, 6),
    (0, 2, 3, 1),
]


def cube_points(size: float = 1.0, center: Vec3 = (0.0, 0.0, 0.0)) -> list[Vec3]:
    h = size / 2.0
    return [(center[0] + x * h, center[1] + y * h, center[2] + z * h) for x, y, z in _CUBE_CORNERS]


def cube_topology() -> tuple[list[int], list[int]]:
    return [4] * 6, [i for face in _CUBE_FACES for i in face]


def pyramid_geometry(size: float = 1.0) -> tuple[list[Vec3], list[int], list[int]]:
    """Square pyramid: base (y = -size/2) quad plus four triangles to an apex at +y."""
    h = size / 2.0
    pts = [(-h, -h, -h), (h, -h, -h), (h, -h, h), (-h, -h, h), (0.0, h, 0.0)]
    counts = [4, 3, 3, 3, 3]
    indices = [0, 1, 2, 3, 3, 2, 4, 2, 1, 4, 1, 0, 4, 0, 3, 4]
    return pts, counts, indices


def uv_sphere(radius: float, segments: int, rings: int) -> tuple[list[Vec3], list[int], list[int]]:
    """Low-poly UV sphere: quads between rings, triangle fans at the poles."""
    pts: list[Vec3] = [(0.0, -radius, 0.0)]
    for i in range(1, rings):
        phi = -math.pi / 2 + math.pi * i / rings
        for k in range(segments):
            th = 2 * math.pi * k / segments
            pts.append(
                (
                    round(radius * math.cos(phi) * math.cos(th), 6),
                    round(radius * math.sin(phi), 6),
                    round(-radius * math.cos(phi) * math.sin(th), 6),
                )
            )
    pts.append((0.0, radius, 0.0))
    top = len(pts) - 1

    def ring(i: int, k: int) -> int:
        return 1 + (i - 1) * segments + k % segments

    counts: list[int] = []
    indices: list[int] = []
    for k in range(segments):
        counts.append(3)
        indices += [0, ring(1, k + 1), ring(1, k)]
    for i in range(1, rings - 1):
        for k in range(segments):
            counts.append(4)
            indices += [ring(i, k), ring(i, k + 1), ring(i + 1, k + 1), ring(i + 1, k)]
    for k in range(segments):
        counts.append(3)
        indices += [ring(rings - 1, k), ring(rings - 1, k + 1), top]
    return pts, counts, indices


def extent_of(points: Sequence[Vec3]) -> Vt.Vec3fArray:
    finite = [p for p in points if all(math.isfinite(c) for c in p)]
    a = np.asarray(finite, dtype=np.float64)
    return Vt.Vec3fArray([Gf.Vec3f(*a.min(axis=0).tolist()), Gf.Vec3f(*a.max(axis=0).tolist())])


def define_mesh(
    stage: Usd.Stage,
    path: str,
    points: Sequence[Vec3],
    counts: Sequence[int],
    indices: Sequence[int],
    color: Color | None,
    *,
    extent: bool = True,
) -> UsdGeom.Mesh:
    """A polygonal (subdivisionScheme none) mesh with an optional constant displayColor."""
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*p) for p in points]))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray(list(counts)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray(list(indices)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    if extent:
        mesh.CreateExtentAttr(extent_of(points))
    if color is not None:
        mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(
            Vt.Vec3fArray([Gf.Vec3f(*color)])
        )
    return mesh


def define_cube(
    stage: Usd.Stage, path: str, color: Color | None, size: float = 1.0, center: Vec3 = (0, 0, 0)
) -> UsdGeom.Mesh:
    counts, indices = cube_topology()
    return define_mesh(stage, path, cube_points(size, center), counts, indices, color)


def grid_mesh(
    x0: float, y0: float, width: float, height: float, nx: int, ny: int
) -> tuple[list[Vec3], list[int], list[int]]:
    """Quads in the z = 0 plane facing +Z; face i is column i % nx, row i // nx from the bottom."""
    pts = [
        (x0 + width * i / nx, y0 + height * j / ny, 0.0)
        for j in range(ny + 1)
        for i in range(nx + 1)
    ]
    indices: list[int] = []
    for j in range(ny):
        for i in range(nx):
            a = j * (nx + 1) + i
            indices += [a, a + 1, a + nx + 2, a + nx + 1]
    return pts, [4] * (nx * ny), indices


def translate(prim: Usd.Prim, t: Vec3) -> None:
    UsdGeom.Xformable(prim).AddTranslateOp().Set(Gf.Vec3d(*t))


def define_camera(
    stage: Usd.Stage,
    path: str,
    position: Vec3 = (0.0, 0.0, 10.0),
    *,
    rotate_xyz: Vec3 | None = None,
    focal_length: float = 50.0,
    h_aperture: float = SQUARE_APERTURE,
    v_aperture: float = SQUARE_APERTURE,
    orthographic: bool = False,
    h_offset: float | None = None,
    v_offset: float | None = None,
    clipping: tuple[float, float] = (0.1, 1000.0),
) -> UsdGeom.Camera:
    """A camera at ``position``; with no rotation it looks down -Z with +Y up."""
    cam = UsdGeom.Camera.Define(stage, path)
    cam.CreateProjectionAttr(
        UsdGeom.Tokens.orthographic if orthographic else UsdGeom.Tokens.perspective
    )
    cam.CreateFocalLengthAttr(focal_length)
    cam.CreateHorizontalApertureAttr(h_aperture)
    cam.CreateVerticalApertureAttr(v_aperture)
    if h_offset is not None:
        cam.CreateHorizontalApertureOffsetAttr(h_offset)
    if v_offset is not None:
        cam.CreateVerticalApertureOffsetAttr(v_offset)
    cam.CreateClippingRangeAttr(Gf.Vec2f(*clipping))
    xf = UsdGeom.Xformable(cam)
    xf.AddTranslateOp().Set(Gf.Vec3d(*position))
    if rotate_xyz is not None:
        xf.AddRotateXYZOp().Set(Gf.Vec3f(*rotate_xyz))
    return cam


def new_stage(doc: str, up_axis: str = UsdGeom.Tokens.y, world: bool = True) -> Usd.Stage:
    """An in-memory stage with the shared metadata and (optionally) a /World defaultPrim."""
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, up_axis)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.GetRootLayer().documentation = doc
    if world:
        stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/World").GetPrim())
    return stage


def export(stage: Usd.Stage, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(stage.GetRootLayer().ExportToString())


# --------------------------------------------------------------------------
# Stages
# --------------------------------------------------------------------------


def build_cube_known(out: Path) -> None:
    stage = new_stage("Size-2 red cube at the origin; perspective and orthographic cameras.")
    define_cube(stage, "/World/Cube", RED, size=2.0)
    define_camera(stage, "/cam_persp", (0, 0, 10), focal_length=50.0)
    define_camera(
        stage, "/cam_ortho", (0, 0, 10), h_aperture=40.0, v_aperture=40.0, orthographic=True
    )
    export(stage, out / "cube_known.usda")


# The L: (unit-cube centre in Y-up coordinates, colour).
L_BOXES: list[tuple[Vec3, Color]] = [
    ((0.0, 0.0, 0.0), WHITE),
    ((1.0, 0.0, 0.0), RED),
    ((2.0, 0.0, 0.0), RED),
    ((0.0, 1.0, 0.0), GREEN),
    ((0.0, 2.0, 0.0), GREEN),
    ((0.0, 0.0, -1.0), BLUE),
]
L_CAM_EYE: Vec3 = (4.0, 3.5, 6.0)
L_CAM_TARGET: Vec3 = (0.5, 0.7, -0.3)


def yup_to_zup(p: Vec3) -> Vec3:
    """Rotate +90 degrees about X: Y-up (x, y, z) -> Z-up (x, -z, y)."""
    return (p[0], -p[2] + 0.0, p[1])


def look_at_euler(eye: Vec3, target: Vec3) -> Vec3:
    """rotateXYZ angles (degrees) turning -Z towards target with no roll, +Y up."""
    d = np.subtract(target, eye).astype(np.float64)
    d /= np.linalg.norm(d)
    pitch = math.degrees(math.asin(float(d[1])))
    yaw = math.degrees(math.atan2(-d[0], -d[2]))
    return (round(pitch, 4), round(yaw, 4), 0.0)


def build_up_axis_twins(out: Path) -> None:
    """cube_yup.usda and cube_zup.usda: the same L of boxes, rigidly rotated for Z-up."""
    pitch, yaw, _ = look_at_euler(L_CAM_EYE, L_CAM_TARGET)
    for up in (UsdGeom.Tokens.y, UsdGeom.Tokens.z):
        zup = up == UsdGeom.Tokens.z
        stage = new_stage(
            f"L of six unit cubes authored {'Z' if zup else 'Y'}-up; "
            "renders identically to its twin.",
            up_axis=up,
        )
        UsdGeom.Xform.Define(stage, "/World/L")
        for i, (center, color) in enumerate(L_BOXES):
            mesh = define_cube(stage, f"/World/L/Box_{i}", color)
            xf = UsdGeom.Xformable(mesh)
            if zup:
                xf.AddTranslateOp().Set(Gf.Vec3d(*yup_to_zup(center)))
                xf.AddRotateXOp().Set(90.0)
            else:
                xf.AddTranslateOp().Set(Gf.Vec3d(*center))
        if zup:
            define_camera(
                stage,
                "/cam",
                yup_to_zup(L_CAM_EYE),
                rotate_xyz=(round(pitch + 90.0, 4), 0.0, yaw),
                focal_length=35.0,
                h_aperture=24.0,
                v_aperture=24.0,
            )
        else:
            define_camera(
                stage,
                "/cam",
                L_CAM_EYE,
                rotate_xyz=(pitch, yaw, 0.0),
                focal_length=35.0,
                h_aperture=24.0,
                v_aperture=24.0,
            )
        export(stage, out / f"cube_{'z' if zup else 'y'}up.usda")


# Arrow pointing +X with a notched tail, counter-clockwise seen from +Z. Area 4.5.
ARROW: list[Vec3] = [
    (-2.0, -0.5, 0.0),
    (0.5, -0.5, 0.0),
    (0.5, -1.5, 0.0),
    (2.0, 0.0, 0.0),
    (0.5, 1.5, 0.0),
    (0.5, 0.5, 0.0),
    (-2.0, 0.5, 0.0),
    (-1.5, 0.0, 0.0),
]


def ortho_cam_5units(stage: Usd.Stage) -> None:
    """Orthographic /cam at (0, 0, 10), 5 x 5 units (apertures 50 tenths)."""
    define_camera(stage, "/cam", (0, 0, 10), h_aperture=50.0, v_aperture=50.0, orthographic=True)


def build_concave_polygon(out: Path) -> None:
    stage = new_stage("One concave 8-gon (arrow), area 4.5, in the z = 0 plane.")
    define_mesh(stage, "/World/Arrow", ARROW, [len(ARROW)], list(range(len(ARROW))), ORANGE)
    ortho_cam_5units(stage)
    export(stage, out / "concave_polygon.usda")


HOLE_INDICES = [1, 6, 12]


def build_holes(out: Path) -> None:
    stage = new_stage("4 x 4 unit-quad grid over [-2, 2]^2 with faces 1, 6, 12 as holes.")
    pts, counts, indices = grid_mesh(-2.0, -2.0, 4.0, 4.0, 4, 4)
    mesh = define_mesh(stage, "/World/Grid", pts, counts, indices, GREEN)
    mesh.CreateHoleIndicesAttr(Vt.IntArray(HOLE_INDICES))
    ortho_cam_5units(stage)
    export(stage, out / "holes.usda")


def build_facevarying_seam(out: Path) -> None:
    stage = new_stage("Two quad pairs with faceVarying displayColor/st discontinuous at the seam.")
    # Faces: A = x in [-1, 0], B = x in [0, 1]; shared edge x = 0.
    topo_counts = [4, 4]
    topo_indices = [0, 1, 4, 3, 1, 2, 5, 4]
    face_st = [(0, 0), (1, 0), (1, 1), (0, 1)]
    for name, y0, indexed in (("SeamFlat", 0.2, False), ("SeamIndexed", -1.2, True)):
        pts = [(x, y, 0.0) for y in (y0, y0 + 1.0) for x in (-1.0, 0.0, 1.0)]
        mesh = define_mesh(stage, f"/World/{name}", pts, topo_counts, topo_indices, None)
        pv = UsdGeom.PrimvarsAPI(mesh)
        color = pv.CreatePrimvar(
            "displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.faceVarying
        )
        st = pv.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying)
        if indexed:
            color.Set(Vt.Vec3fArray([Gf.Vec3f(*GREEN), Gf.Vec3f(*YELLOW)]))
            color.SetIndices(Vt.IntArray([0, 0, 0, 0, 1, 1, 1, 1]))
            st.Set(Vt.Vec2fArray([Gf.Vec2f(*c) for c in face_st]))
            st.SetIndices(Vt.IntArray([0, 1, 2, 3, 0, 1, 2, 3]))
        else:
            color.Set(Vt.Vec3fArray([Gf.Vec3f(*RED)] * 4 + [Gf.Vec3f(*BLUE)] * 4))
            st.Set(Vt.Vec2fArray([Gf.Vec2f(*c) for c in face_st * 2]))
    define_camera(stage, "/cam", (0, 0, 10), h_aperture=40.0, v_aperture=40.0, orthographic=True)
    export(stage, out / "facevarying_seam.usda")


# (name, centre, orientation, counter-clockwise seen from the camera?, colour)
HANDEDNESS_QUADS: list[tuple[str, tuple[float, float], str, bool, Color]] = [
    ("RightHandedCCW", (-1.0, 1.0), UsdGeom.Tokens.rightHanded, True, RED),
    ("RightHandedCW", (1.0, 1.0), UsdGeom.Tokens.rightHanded, False, MAGENTA),
    ("LeftHandedCCW", (-1.0, -1.0), UsdGeom.Tokens.leftHanded, True, CYAN),
    ("LeftHandedCW", (1.0, -1.0), UsdGeom.Tokens.leftHanded, False, GREEN),
]


def build_left_handed(out: Path) -> None:
    stage = new_stage("Winding x orientation: four single-sided quads, two front-facing.")
    for name, (cx, cy), orientation, ccw, color in HANDEDNESS_QUADS:
        h = 0.8
        square = ((-1, -1), (1, -1), (1, 1), (-1, 1))
        corners = [(cx + sx * h, cy + sy * h, 0.0) for sx, sy in square]
        if not ccw:
            corners = corners[::-1]
        mesh = define_mesh(stage, f"/World/{name}", corners, [4], [0, 1, 2, 3], color)
        mesh.CreateOrientationAttr(orientation)
        mesh.CreateDoubleSidedAttr(False)
    define_camera(stage, "/cam", (0, 0, 10), h_aperture=40.0, v_aperture=40.0, orthographic=True)
    export(stage, out / "left_handed.usda")


APERTURE_OFFSET = (2.0, -1.0)


def build_aperture_offset(out: Path) -> None:
    stage = new_stage(
        "Unit square at the origin; /cam and /cam_offset differ only in aperture offsets."
    )
    define_mesh(
        stage,
        "/World/Square",
        [(-0.5, -0.5, 0.0), (0.5, -0.5, 0.0), (0.5, 0.5, 0.0), (-0.5, 0.5, 0.0)],
        [4],
        [0, 1, 2, 3],
        WHITE,
    )
    define_camera(stage, "/cam", (0, 0, 10), focal_length=50.0)
    define_camera(
        stage,
        "/cam_offset",
        (0, 0, 10),
        focal_length=50.0,
        h_offset=APERTURE_OFFSET[0],
        v_offset=APERTURE_OFFSET[1],
    )
    export(stage, out / "aperture_offset.usda")


def build_ortho_footprint(out: Path) -> None:
    stage = new_stage(
        "Orthographic 8 x 6 unit view of a 3 x 2 plane at x in [-1, 2], y in [-0.5, 1.5]."
    )
    pts, counts, indices = grid_mesh(-1.0, -0.5, 3.0, 2.0, 6, 4)
    define_mesh(stage, "/World/Plane", pts, counts, indices, CYAN)
    define_camera(stage, "/cam", (0, 0, 10), h_aperture=80.0, v_aperture=60.0, orthographic=True)
    export(stage, out / "ortho_footprint.usda")


INSTANCE_POSITIONS: list[Vec3] = [
    (x, y, 0.0) for y in (3.0, 1.0, -1.0) for x in (-3.0, -1.0, 1.0, 3.0)
]
INVISIBLE_IDS = [5]
NATIVE_POSITIONS: list[Vec3] = [(x, -3.0, 0.0) for x in (-4.0, -2.0, 0.0, 2.0, 4.0)]


def build_instancing(out: Path) -> None:
    stage = new_stage(
        "PointInstancer (2 prototypes, 12 instances, id 5 invisible) + 5 native instances."
    )
    inst = UsdGeom.PointInstancer.Define(stage, "/World/Instancer")
    UsdGeom.Scope.Define(stage, "/World/Instancer/Prototypes")
    define_cube(stage, "/World/Instancer/Prototypes/Cube", RED)
    pts, counts, indices = pyramid_geometry()
    define_mesh(stage, "/World/Instancer/Prototypes/Pyramid", pts, counts, indices, BLUE)
    inst.CreatePrototypesRel().SetTargets(
        [Sdf.Path(f"/World/Instancer/Prototypes/{name}") for name in ("Cube", "Pyramid")]
    )
    n = len(INSTANCE_POSITIONS)
    inst.CreateProtoIndicesAttr(Vt.IntArray([i % 2 for i in range(n)]))
    inst.CreateIdsAttr(Vt.Int64Array(list(range(n))))
    inst.CreatePositionsAttr(Vt.Vec3fArray([Gf.Vec3f(*p) for p in INSTANCE_POSITIONS]))
    quats = []
    for i in range(n):
        half = math.radians(30.0 * i) / 2.0
        quats.append(Gf.Quath(math.cos(half), 0.0, 0.0, math.sin(half)))
    inst.CreateOrientationsAttr(Vt.QuathArray(quats))
    inst.CreateScalesAttr(Vt.Vec3fArray([Gf.Vec3f(0.5 + 0.05 * i) for i in range(n)]))
    inst.CreateInvisibleIdsAttr(Vt.Int64Array(INVISIBLE_IDS))
    inst.CreateExtentAttr(inst.ComputeExtentAtTime(Usd.TimeCode.Default(), Usd.TimeCode.Default()))

    # Native instancing: a class prototype and five instanceable references.
    stage.CreateClassPrim("/NativeProto")
    define_cube(stage, "/NativeProto/Geo", GREEN, size=0.8)
    for i, pos in enumerate(NATIVE_POSITIONS):
        prim = UsdGeom.Xform.Define(stage, f"/World/Native_{i}").GetPrim()
        prim.GetReferences().AddInternalReference("/NativeProto")
        prim.SetInstanceable(True)
        translate(prim, pos)
    define_camera(stage, "/cam", (0, 0, 20), focal_length=35.0)
    export(stage, out / "instancing.usda")


def build_visibility_anim(out: Path) -> None:
    stage = new_stage(
        "Two cubes; /World/Blinker (parent Xform) is invisible at frames 3..5 of 1..8."
    )
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(8)
    stage.SetTimeCodesPerSecond(24)
    stage.SetFramesPerSecond(24)
    define_cube(stage, "/World/Static", GREEN, center=(-1.25, 0.0, 0.0))
    blinker = UsdGeom.Xform.Define(stage, "/World/Blinker")
    translate(blinker.GetPrim(), (1.25, 0.0, 0.0))
    vis = blinker.CreateVisibilityAttr()
    vis.Set(UsdGeom.Tokens.inherited, 1)
    vis.Set(UsdGeom.Tokens.invisible, 3)
    vis.Set(UsdGeom.Tokens.inherited, 6)
    define_cube(stage, "/World/Blinker/Cube", RED)
    define_camera(stage, "/cam", (0, 0, 10), focal_length=50.0)
    export(stage, out / "visibility_anim.usda")


PURPOSE_CUBES: list[tuple[str, str, float, Color]] = [
    ("Default", UsdGeom.Tokens.default_, -3.0, WHITE),
    ("Render", UsdGeom.Tokens.render, -1.0, GREEN),
    ("Proxy", UsdGeom.Tokens.proxy, 1.0, BLUE),
    ("Guide", UsdGeom.Tokens.guide, 3.0, YELLOW),
]


def build_purposes(out: Path) -> None:
    stage = new_stage("Four unit cubes with purpose default, render, proxy and guide.")
    for name, purpose, x, color in PURPOSE_CUBES:
        mesh = define_cube(stage, f"/World/{name}", color, center=(x, 0.0, 0.0))
        mesh.CreatePurposeAttr(purpose)
    define_camera(stage, "/cam", (0, 0, 15), focal_length=35.0)
    export(stage, out / "purposes.usda")


MANY_GRID = (40, 25)  # columns x rows = 1,000 cubes


def build_many_prims(out: Path) -> None:
    stage = new_stage("1,000 static 0.6-unit cubes on a 40 x 25 grid (sync benchmark).")
    UsdGeom.Xform.Define(stage, "/World/Cubes")
    cols, rows = MANY_GRID
    counts, indices = cube_topology()
    points = cube_points(0.6)
    for j in range(rows):
        for i in range(cols):
            x, y = i - (cols - 1) / 2.0, j - (rows - 1) / 2.0
            color = (round(i / (cols - 1), 4), round(j / (rows - 1), 4), 0.5)
            path = f"/World/Cubes/Cube_{j:02d}_{i:02d}"
            mesh = define_mesh(stage, path, points, counts, indices, color)
            translate(mesh.GetPrim(), (x, y, 0.0))
    define_camera(stage, "/cam", (0, 0, 45), focal_length=35.0, h_aperture=36.0, v_aperture=24.0)
    export(stage, out / "many_prims.usda")


def build_bad(out: Path) -> None:
    """Deliberately broken inputs for error handling (not expected to render cleanly)."""
    quad = [(-0.5, -0.5, 0.0), (0.5, -0.5, 0.0), (0.5, 0.5, 0.0), (-0.5, 0.5, 0.0)]

    def shifted(dx: float) -> list[Vec3]:
        return [(x + dx, y, z) for x, y, z in quad]

    stage = new_stage("A good quad and a quad whose points contain NaN.")
    define_mesh(stage, "/World/Good", shifted(-1.0), [4], [0, 1, 2, 3], GREEN)
    nan = float("nan")
    bad_pts = shifted(1.0)
    bad_pts[2] = (nan, nan, nan)
    define_mesh(stage, "/World/NanPoints", bad_pts, [4], [0, 1, 2, 3], RED)
    define_camera(stage, "/cam", (0, 0, 10), h_aperture=40.0, v_aperture=40.0, orthographic=True)
    export(stage, out / "bad" / "nan_points.usda")

    stage = new_stage("A good quad and a mesh whose faceVertexIndices run out of range.")
    define_mesh(stage, "/World/Good", shifted(-1.0), [4], [0, 1, 2, 3], GREEN)
    define_mesh(stage, "/World/BadIndices", shifted(1.0), [4, 3], [0, 1, 2, 3, 0, 2, 99], RED)
    define_camera(stage, "/cam", (0, 0, 10), h_aperture=40.0, v_aperture=40.0, orthographic=True)
    export(stage, out / "bad" / "bad_indices.usda")

    (out / "bad").mkdir(parents=True, exist_ok=True)
    (out / "bad" / "empty.usda").write_text("#usda 1.0\n")
    garbage = np.random.default_rng(1234).integers(0, 256, 96, dtype=np.uint8).tobytes()
    (out / "bad" / "corrupt.usda").write_bytes(
        b'#usda 1.0\n(\n    defaultPrim = "World"\n)\n\ndef Xform "World" {\n'
        b"    point3f[] points = [(0, 0, 0), (1, }}} ]] \n" + garbage + b"\n"
    )
    # The bad-input corpus of issue 15 (its own script, so it can be read on its own).
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "build_bad_corpus", Path(__file__).resolve().parent / "bad" / "build_bad_corpus.py")
    corpus = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(corpus)
    corpus.main(out / "bad")


# --------------------------------------------------------------------------
# Composition (hand-readable text; written verbatim)
# --------------------------------------------------------------------------


def _fmt_points(points: Sequence[Vec3]) -> str:
    return ", ".join(f"({x:g}, {y:g}, {z:g})" for x, y, z in points)


def _mesh_text(name: str, points: Sequence[Vec3], counts: Sequence[int], indices: Sequence[int],
               color: Color | None, indent: str, extra: str = "", meta: str = "") -> str:
    ext = extent_of(points)
    lines = [
        f'{indent}def Mesh "{name}"{meta}',
        f"{indent}{{",
        f"{indent}    float3[] extent = [{_fmt_points([tuple(ext[0]), tuple(ext[1])])}]",
        f"{indent}    int[] faceVertexCounts = [{', '.join(map(str, counts))}]",
        f"{indent}    int[] faceVertexIndices = [{', '.join(map(str, indices))}]",
        f"{indent}    point3f[] points = [{_fmt_points(points)}]",
    ]
    if color is not None:
        rgb = ", ".join(f"{c:g}" for c in color)
        lines.append(f"{indent}    color3f[] primvars:displayColor = [({rgb})]")
    lines.append(f'{indent}    uniform token subdivisionScheme = "none"')
    if extra:
        lines.append(extra)
    lines.append(f"{indent}}}")
    return "\n".join(lines)


def _cube_text(name: str, color: Color | None, indent: str, x: float = 0.0, meta: str = "") -> str:
    counts, indices = cube_topology()
    extra = ""
    if x:
        extra = (
            f"{indent}    double3 xformOp:translate = ({x:g}, 0, 0)\n"
            f'{indent}    uniform token[] xformOpOrder = ["xformOp:translate"]'
        )
    return _mesh_text(name, cube_points(1.0), counts, indices, color, indent, extra, meta)


COMPOSITION_X = {
    "FromSublayer": -5.0,
    "AssetRef": -3.0,
    "PayloadGeo": -1.0,
    "InheritedCube": 1.0,
    "SpecializedCube": 3.0,
    "StrengthCube": 5.0,
}


def build_composition(out: Path) -> None:
    """asset.usda (variants), payload_geo.usda, layout.usda (sublayer) and shot.usda."""
    comp = out / "composition"
    comp.mkdir(parents=True, exist_ok=True)
    sphere_pts, sphere_counts, sphere_idx = uv_sphere(0.5, 12, 8)

    asset = f'''#usda 1.0
(
    defaultPrim = "Asset"
    doc = "Asset with a 'shape' variantSet: box (green) or sphere_like (blue, the default)."
    metersPerUnit = 1
    upAxis = "Y"
)

def Xform "Asset" (
    variants = {{
        string shape = "sphere_like"
    }}
    prepend variantSets = "shape"
)
{{
    variantSet "shape" = {{
        "box" {{
{_cube_text("Geo", GREEN, "            ")}

        }}
        "sphere_like" {{
{_mesh_text("Geo", sphere_pts, sphere_counts, sphere_idx, BLUE, "            ")}

        }}
    }}
}}
'''
    pyr_pts, pyr_counts, pyr_idx = pyramid_geometry()
    payload = f'''#usda 1.0
(
    defaultPrim = "Geo"
    doc = "Payload geometry: a yellow unit pyramid."
    metersPerUnit = 1
    upAxis = "Y"
)

def Xform "Geo"
{{
{_mesh_text("Pyramid", pyr_pts, pyr_counts, pyr_idx, YELLOW, "    ")}
}}
'''
    layout = f'''#usda 1.0
(
    doc = "Sublayer of shot.usda: the camera and a grey cube."
    metersPerUnit = 1
    upAxis = "Y"
)

def Xform "World"
{{
{_cube_text("FromSublayer", GREY, "    ", COMPOSITION_X["FromSublayer"])}
}}

def Camera "cam"
{{
    float2 clippingRange = (0.1, 1000)
    float focalLength = 35
    float horizontalAperture = {SQUARE_APERTURE:g}
    token projection = "perspective"
    float verticalAperture = {SQUARE_APERTURE:g}
    double3 xformOp:translate = (0, 0, 20)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
'''

    def placed(name: str) -> str:
        return (
            f"        double3 xformOp:translate = ({COMPOSITION_X[name]:g}, 0, 0)\n"
            '        uniform token[] xformOpOrder = ["xformOp:translate"]'
        )

    cube_counts, cube_idx = cube_topology()
    cube_pts = cube_points(1.0)

    def arc_cube(name: str, arcs: list[str]) -> str:
        meta = " (\n" + "".join(f"        {a}\n" for a in arcs) + "    )"
        return _mesh_text(name, cube_pts, cube_counts, cube_idx, None, "    ", placed(name), meta)

    inherited = arc_cube("InheritedCube", ["prepend inherits = </_Painted>"])
    specialized = arc_cube("SpecializedCube", ["prepend specializes = </_Tinted>"])
    strength = arc_cube(
        "StrengthCube", ["prepend inherits = </_Painted>", "prepend specializes = </_Tinted>"]
    )
    shot = f'''#usda 1.0
(
    defaultPrim = "World"
    doc = "Composition test: sublayer, reference + variant, payload, inherits, specializes."
    metersPerUnit = 1
    subLayers = [
        @./layout.usda@
    ]
    upAxis = "Y"
)

class "_Painted"
{{
    color3f[] primvars:displayColor = [(1, 0.5, 0)]
}}

class "_Tinted"
{{
    color3f[] primvars:displayColor = [(0.5, 0, 1)]
}}

def Xform "World"
{{
    def Xform "AssetRef" (
        prepend references = @./asset.usda@
        variants = {{
            string shape = "box"
        }}
    )
    {{
{placed("AssetRef")}
    }}

    def Xform "PayloadGeo" (
        prepend payload = @./payload_geo.usda@
    )
    {{
{placed("PayloadGeo")}
    }}

{inherited}

{specialized}

{strength}
}}
'''
    for name, text in (
        ("asset.usda", asset),
        ("payload_geo.usda", payload),
        ("layout.usda", layout),
        ("shot.usda", shot),
    ):
        # Round-trip through Sdf so the committed files are canonical .usda.
        layer = Sdf.Layer.CreateAnonymous(".usda")
        if not layer.ImportFromString(text):
            raise RuntimeError(f"generated {name} does not parse")
        (comp / name).write_text(layer.ExportToString())


# --------------------------------------------------------------------------
# Driver
# --------------------------------------------------------------------------

BUILDERS: list[Callable[[Path], None]] = [
    build_cube_known,
    build_up_axis_twins,
    build_concave_polygon,
    build_holes,
    build_facevarying_seam,
    build_left_handed,
    build_aperture_offset,
    build_ortho_footprint,
    build_composition,
    build_instancing,
    build_visibility_anim,
    build_purposes,
    build_bad,
    build_many_prims,
]


def build(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for builder in BUILDERS:
        builder(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE, help="output folder (default: here)")
    args = parser.parse_args(argv)
    build(args.out)
    for path in sorted(args.out.rglob("*.usda")):
        print(path.relative_to(args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
