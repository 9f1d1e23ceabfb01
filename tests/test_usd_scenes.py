"""Static checks of the bundled USD scenes under ``usd_scenes/`` (pxr only, no renderer).

Every stage (except the deliberately broken ones in ``usd_scenes/tests/bad/``)
must open and compose without errors and contain the cameras its README
promises.  The facts the READMEs document (projected sizes, areas, counts,
composed colours, the sample shot's statistics) are recomputed here from the
stages themselves, and the build scripts must reproduce the committed files
byte for byte.
"""

from __future__ import annotations

import math
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("pxr")
from pxr import Gf, Pcp, Sdf, Tf, Usd, UsdGeom, UsdLux, UsdRender, UsdShade  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "usd_scenes"
TEST_STAGES = SCENES / "tests"
SHOT_DIR = SCENES / "sample_shot"
SHOT = SHOT_DIR / "sample_shot.usda"

# Every composable stage under usd_scenes/ and the cameras its README promises.
EXPECTED_CAMERAS: dict[str, set[str]] = {
    "sample_shot/sample_shot.usda": {"/World/main_cam"},
    "tests/cube_known.usda": {"/cam_persp", "/cam_ortho"},
    "tests/cube_yup.usda": {"/cam"},
    "tests/cube_zup.usda": {"/cam"},
    "tests/concave_polygon.usda": {"/cam"},
    "tests/holes.usda": {"/cam"},
    "tests/facevarying_seam.usda": {"/cam"},
    "tests/left_handed.usda": {"/cam"},
    "tests/aperture_offset.usda": {"/cam", "/cam_offset"},
    "tests/ortho_footprint.usda": {"/cam"},
    "tests/composition/shot.usda": {"/cam"},
    "tests/composition/layout.usda": {"/cam"},
    "tests/composition/asset.usda": set(),
    "tests/composition/payload_geo.usda": set(),
    "tests/instancing.usda": {"/cam"},
    "tests/visibility_anim.usda": {"/cam"},
    "tests/purposes.usda": {"/cam"},
    "tests/many_prims.usda": {"/cam"},
    "effects/mixed_effects.usda": {"/main_cam"},
    "bench/one_mover.usda": {"/cam"},
    "bench/clearcoat_anim.usda": {"/World/main_cam"},
    "assets/subdiv_creases.usda": {"/main_cam"},
    "assets/skinned_character.usda": {"/main_cam"},
    "assets/curves_points.usda": {"/main_cam"},
    "assets/materialx_look.usda": {"/main_cam"},
    "pytest_example/shot.usda": {"/World/main_cam"},
    "bench/lights_1.usda": {"/World/main_cam"},
    "bench/lights_4.usda": {"/World/main_cam"},
    "bench/lights_16.usda": {"/World/main_cam"},
    "bench/lights_64.usda": {"/World/main_cam"},
    "bench/overdraw_1.usda": {"/World/main_cam"},
    "bench/overdraw_10.usda": {"/World/main_cam"},
}


def composable_stages() -> list[str]:
    return sorted(
        p.relative_to(SCENES).as_posix()
        for p in SCENES.rglob("*.usda")
        # pytest_example/baselines/shot.usda/ is the folder of that stage's baselines.
        if p.is_file() and "bad" not in p.relative_to(SCENES).parts
        # The hard-case corpus breaks the house rules on purpose (metersPerUnit 0.001 and
        # 1000, bare meshes); tests/test_hard_case_corpus.py checks its stages.
        and p.relative_to(SCENES).parts[0] != "hard_cases"
    )


def open_clean(path: Path) -> Usd.Stage:
    """Open a stage, failing on Tf errors or composition errors."""
    mark = Tf.Error.Mark()
    stage = Usd.Stage.Open(str(path))
    assert stage is not None, path
    assert mark.IsClean(), [e.commentary for e in mark.GetErrors()]
    errors = stage.GetCompositionErrors()
    # A reference to a .mtlx document cannot compose with the pip usd-core (no usdMtlx);
    # hdfx reads the document itself (usd/materialx.py).
    errors = [e for e in errors if not (e.errorType == Pcp.ErrorType_InvalidAssetPath
                                        and ".mtlx" in str(stage.GetPrimAtPath(
                                            e.rootSite.path).GetMetadata("references")))]
    assert not errors, [e.errorType for e in errors]
    return stage


def stage_of(rel: str) -> Usd.Stage:
    return open_clean(SCENES / rel)


def all_prims(stage: Usd.Stage) -> Iterator[Usd.Prim]:
    """Every defined, active, non-abstract prim, including native instance proxies."""
    return iter(Usd.PrimRange.Stage(stage, Usd.TraverseInstanceProxies()))


def meshes(stage: Usd.Stage) -> list[UsdGeom.Mesh]:
    return [UsdGeom.Mesh(p) for p in all_prims(stage) if p.IsA(UsdGeom.Mesh)]


def project(
    stage: Usd.Stage,
    cam_path: str,
    point: tuple[float, float, float] | Gf.Vec3d,
    width: int,
    height: int,
    time: Usd.TimeCode | float = Usd.TimeCode.Default(),
) -> tuple[float, float]:
    """World point to continuous pixel coordinates (x right, y down from the top-left)."""
    cam = UsdGeom.Camera(stage.GetPrimAtPath(cam_path)).GetCamera(time)
    frustum = cam.frustum
    ndc = (frustum.ComputeViewMatrix() * frustum.ComputeProjectionMatrix()).Transform(
        Gf.Vec3d(*point)
    )
    return ((ndc[0] + 1.0) / 2.0 * width, (1.0 - ndc[1]) / 2.0 * height)


def display_color(prim: Usd.Prim, time: float | Usd.TimeCode = Usd.TimeCode.Default()) -> list:
    pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar("displayColor")
    value = pv.ComputeFlattened(time) if pv else None
    return [tuple(round(c, 4) for c in v) for v in value] if value else []


def shoelace(points: list[tuple[float, float]]) -> float:
    n = len(points)
    return 0.5 * sum(
        points[i][0] * points[(i + 1) % n][1] - points[(i + 1) % n][0] * points[i][1]
        for i in range(n)
    )


def world_points(
    mesh: UsdGeom.Mesh, time: float | Usd.TimeCode = Usd.TimeCode.Default()
) -> list[Gf.Vec3d]:
    m = mesh.ComputeLocalToWorldTransform(time)
    return [m.Transform(Gf.Vec3d(p)) for p in mesh.GetPointsAttr().Get(time)]


# --------------------------------------------------------------------------
# Every stage
# --------------------------------------------------------------------------


def test_every_stage_is_listed() -> None:
    assert set(composable_stages()) == set(EXPECTED_CAMERAS)


@pytest.mark.parametrize("rel", composable_stages())
def test_stage_opens_and_composes(rel: str) -> None:
    stage = stage_of(rel)
    prims = list(all_prims(stage))
    assert prims, f"{rel} has no prims"
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    for prim in prims:
        assert prim.GetPrimIndex().IsValid()


@pytest.mark.parametrize("rel", composable_stages())
def test_stage_cameras(rel: str) -> None:
    stage = stage_of(rel)
    cameras = {str(p.GetPath()) for p in all_prims(stage) if p.IsA(UsdGeom.Camera)}
    assert cameras == EXPECTED_CAMERAS[rel]


@pytest.mark.parametrize("rel", composable_stages())
def test_every_mesh_has_display_color(rel: str) -> None:
    stage = stage_of(rel)
    for mesh in meshes(stage):
        assert display_color(mesh.GetPrim()), mesh.GetPath()
        assert mesh.GetFaceVertexCountsAttr().Get(), mesh.GetPath()


# --------------------------------------------------------------------------
# Small test stages
# --------------------------------------------------------------------------


def test_cube_known() -> None:
    stage = stage_of("tests/cube_known.usda")
    cube = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Cube"))
    assert list(cube.GetFaceVertexCountsAttr().Get()) == [4] * 6
    pts = cube.GetPointsAttr().Get()
    assert {round(c, 6) for p in pts for c in p} == {-1.0, 1.0}
    assert display_color(cube.GetPrim()) == [(1.0, 0.0, 0.0)]

    persp = UsdGeom.Camera(stage.GetPrimAtPath("/cam_persp"))
    assert persp.GetProjectionAttr().Get() == UsdGeom.Tokens.perspective
    assert persp.GetFocalLengthAttr().Get() == pytest.approx(50.0)
    assert persp.GetHorizontalApertureAttr().Get() == pytest.approx(20.955)
    assert persp.GetVerticalApertureAttr().Get() == pytest.approx(20.955)
    lo = project(stage, "/cam_persp", (-1, -1, 1), 200, 200)
    hi = project(stage, "/cam_persp", (1, 1, 1), 200, 200)
    half = 50.0 / 9.0 / 20.955 * 200.0
    assert lo == pytest.approx((100 - half, 100 + half), abs=1e-3)
    assert hi == pytest.approx((100 + half, 100 - half), abs=1e-3)
    assert 100 - half == pytest.approx(46.976, abs=1e-3)

    ortho = UsdGeom.Camera(stage.GetPrimAtPath("/cam_ortho"))
    assert ortho.GetProjectionAttr().Get() == UsdGeom.Tokens.orthographic
    assert ortho.GetHorizontalApertureAttr().Get() == pytest.approx(40.0)
    assert project(stage, "/cam_ortho", (-1, -1, 1), 200, 200) == pytest.approx((50, 150))
    assert project(stage, "/cam_ortho", (1, 1, -1), 200, 200) == pytest.approx((150, 50))
    for cam in (persp, ortho):
        xf = cam.ComputeLocalToWorldTransform(Usd.TimeCode.Default())
        assert xf.ExtractTranslation() == Gf.Vec3d(0, 0, 10)


def test_up_axis_twins_render_identically() -> None:
    yup = stage_of("tests/cube_yup.usda")
    zup = stage_of("tests/cube_zup.usda")
    assert UsdGeom.GetStageUpAxis(yup) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageUpAxis(zup) == UsdGeom.Tokens.z
    rx90 = Gf.Matrix4d().SetRotate(Gf.Rotation(Gf.Vec3d(1, 0, 0), 90.0))
    paths = [p.GetPath() for p in yup.Traverse() if p.IsA(UsdGeom.Xformable)]
    assert {p.GetPath() for p in zup.Traverse() if p.IsA(UsdGeom.Xformable)} == set(paths)
    boxes = [p for p in paths if p.name.startswith("Box_")]
    assert len(boxes) == 6
    for path in boxes + [Sdf.Path("/cam")]:
        my = UsdGeom.Xformable(yup.GetPrimAtPath(path)).ComputeLocalToWorldTransform(0)
        mz = UsdGeom.Xformable(zup.GetPrimAtPath(path)).ComputeLocalToWorldTransform(0)
        assert Gf.IsClose(my * rx90, mz, 1e-5), path
    for path in boxes:
        my, mz = (UsdGeom.Mesh(s.GetPrimAtPath(path)) for s in (yup, zup))
        assert display_color(my.GetPrim()) == display_color(mz.GetPrim())
        for a, b in zip(world_points(my), world_points(mz)):
            pa = project(yup, "/cam", a, 200, 200)
            pb = project(zup, "/cam", b, 200, 200)
            assert pa == pytest.approx(pb, abs=1e-3)
    # The L is asymmetric: the three arms differ in length or colour.
    colours = {display_color(yup.GetPrimAtPath(p))[0] for p in boxes}
    assert len(colours) == 4
    assert project(yup, "/cam", (0, 0, 0), 200, 200) == pytest.approx((78.665, 124.144), abs=0.01)


def test_concave_polygon() -> None:
    stage = stage_of("tests/concave_polygon.usda")
    (mesh,) = meshes(stage)
    counts = list(mesh.GetFaceVertexCountsAttr().Get())
    assert len(counts) == 1 and counts[0] >= 8
    pts = [mesh.GetPointsAttr().Get()[i] for i in mesh.GetFaceVertexIndicesAttr().Get()]
    assert all(p[2] == 0 for p in pts)
    poly = [(p[0], p[1]) for p in pts]
    assert shoelace(poly) == pytest.approx(4.5)  # positive: CCW seen from +Z
    # Concave: at least one reflex (clockwise) corner.
    n = len(poly)
    turns = [
        (poly[(i + 1) % n][0] - poly[i][0]) * (poly[(i + 2) % n][1] - poly[i][1])
        - (poly[(i + 1) % n][1] - poly[i][1]) * (poly[(i + 2) % n][0] - poly[i][0])
        for i in range(n)
    ]
    assert sum(t < 0 for t in turns) == 3
    cam = UsdGeom.Camera(stage.GetPrimAtPath("/cam"))
    assert cam.GetProjectionAttr().Get() == UsdGeom.Tokens.orthographic
    px = [project(stage, "/cam", (x, y, 0), 200, 200) for x, y in poly]
    assert shoelace(px) == pytest.approx(-7200.0)  # y flips in image space
    xs, ys = [p[0] for p in px], [p[1] for p in px]
    assert (min(xs), max(xs), min(ys), max(ys)) == pytest.approx((20, 180, 40, 160))


def test_holes() -> None:
    stage = stage_of("tests/holes.usda")
    (mesh,) = meshes(stage)
    counts = list(mesh.GetFaceVertexCountsAttr().Get())
    assert counts == [4] * 16
    holes = list(mesh.GetHoleIndicesAttr().Get())
    assert holes == [1, 6, 12]
    pts = mesh.GetPointsAttr().Get()
    idx = list(mesh.GetFaceVertexIndicesAttr().Get())
    area = 0.0
    for f in range(16):
        if f in holes:
            continue
        area += shoelace([(pts[i][0], pts[i][1]) for i in idx[4 * f : 4 * f + 4]])
    assert area == pytest.approx(13.0)
    face12 = [pts[i] for i in idx[48:52]]
    assert {(p[0], p[1]) for p in face12} == {(-2, 1), (-1, 1), (-1, 2), (-2, 2)}
    assert project(stage, "/cam", (-2, 2, 0), 200, 200) == pytest.approx((20, 20))
    assert project(stage, "/cam", (2, -2, 0), 200, 200) == pytest.approx((180, 180))


def test_facevarying_seam() -> None:
    stage = stage_of("tests/facevarying_seam.usda")
    expected = {
        "/World/SeamFlat": ((1, 0, 0), (0, 0, 1), False),
        "/World/SeamIndexed": ((0, 1, 0), (1, 1, 0), True),
    }
    for path, (col_a, col_b, indexed) in expected.items():
        prim = stage.GetPrimAtPath(path)
        mesh = UsdGeom.Mesh(prim)
        assert list(mesh.GetFaceVertexCountsAttr().Get()) == [4, 4]
        idx = list(mesh.GetFaceVertexIndicesAttr().Get())
        assert set(idx[:4]) & set(idx[4:]) and len(set(idx[:4]) & set(idx[4:])) == 2
        pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar("displayColor")
        assert pv.GetInterpolation() == UsdGeom.Tokens.faceVarying
        assert pv.IsIndexed() == indexed
        colours = display_color(prim)
        assert colours == [col_a] * 4 + [col_b] * 4
        st = UsdGeom.PrimvarsAPI(prim).GetPrimvar("st")
        assert st.GetInterpolation() == UsdGeom.Tokens.faceVarying
        assert st.IsIndexed() == indexed
        flat = st.ComputeFlattened()
        pts = mesh.GetPointsAttr().Get()
        # The same shared point gets different st on either side of the seam.
        shared = next(i for i in idx[:4] if i in idx[4:] and pts[i][1] == min(p[1] for p in pts))
        assert flat[idx.index(shared)] != flat[4 + idx[4:].index(shared)]
    assert project(stage, "/cam", (-1, 1.2, 0), 200, 200) == pytest.approx((50, 40))
    assert project(stage, "/cam", (1, -1.2, 0), 200, 200) == pytest.approx((150, 160))


def test_left_handed() -> None:
    stage = stage_of("tests/left_handed.usda")
    cam = UsdGeom.Camera(stage.GetPrimAtPath("/cam"))
    cam_pos = cam.ComputeLocalToWorldTransform(0).ExtractTranslation()
    facing: dict[str, bool] = {}
    for mesh in meshes(stage):
        assert mesh.GetDoubleSidedAttr().Get() is False
        pts = mesh.GetPointsAttr().Get()
        ccw_from_camera = shoelace([(p[0], p[1]) for p in pts]) > 0  # camera looks down -Z
        assert cam_pos[2] > 0
        left = mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded
        facing[mesh.GetPath().name] = ccw_from_camera != left
    assert facing == {
        "RightHandedCCW": True,
        "RightHandedCW": False,
        "LeftHandedCCW": False,
        "LeftHandedCW": True,
    }


def test_aperture_offset() -> None:
    stage = stage_of("tests/aperture_offset.usda")
    plain = UsdGeom.Camera(stage.GetPrimAtPath("/cam"))
    offset = UsdGeom.Camera(stage.GetPrimAtPath("/cam_offset"))
    assert offset.GetHorizontalApertureOffsetAttr().Get() == pytest.approx(2.0)
    assert offset.GetVerticalApertureOffsetAttr().Get() == pytest.approx(-1.0)
    for name in ("FocalLength", "HorizontalAperture", "VerticalAperture", "Projection"):
        get = f"Get{name}Attr"
        assert getattr(plain, get)().Get() == getattr(offset, get)().Get()
    c0 = project(stage, "/cam", (0, 0, 0), 200, 200)
    c1 = project(stage, "/cam_offset", (0, 0, 0), 200, 200)
    assert c0 == pytest.approx((100, 100))
    dx, dy = c1[0] - c0[0], c1[1] - c0[1]
    assert dx == pytest.approx(-2.0 / 20.955 * 200, abs=1e-3)
    assert dy == pytest.approx(-1.0 / 20.955 * 200, abs=1e-3)
    assert (dx, dy) == pytest.approx((-19.089, -9.544), abs=1e-3)
    lo = project(stage, "/cam_offset", (-0.5, 0.5, 0), 200, 200)
    assert lo == pytest.approx((57.051, 66.595), abs=1e-3)


def test_ortho_footprint() -> None:
    stage = stage_of("tests/ortho_footprint.usda")
    (mesh,) = meshes(stage)
    lo, hi = mesh.GetExtentAttr().Get()
    assert (lo[0], lo[1], hi[0], hi[1]) == (-1, -0.5, 2, 1.5)
    assert project(stage, "/cam", (-1, 1.5, 0), 160, 120) == pytest.approx((60, 30))
    assert project(stage, "/cam", (2, -0.5, 0), 160, 120) == pytest.approx((120, 70))


def arc_types(prim: Usd.Prim) -> set:
    return {arc.GetArcType() for arc in Usd.PrimCompositionQuery(prim).GetCompositionArcs()}


def test_composition() -> None:
    stage = stage_of("tests/composition/shot.usda")
    layers = [layer.GetDisplayName() for layer in stage.GetLayerStack(includeSessionLayers=False)]
    assert layers == ["shot.usda", "layout.usda"]
    expected = {
        "/World/FromSublayer": (0.5, 0.5, 0.5),
        "/World/AssetRef/Geo": (0, 1, 0),
        "/World/PayloadGeo/Pyramid": (1, 1, 0),
        "/World/InheritedCube": (1, 0.5, 0),
        "/World/SpecializedCube": (0.5, 0, 1),
        "/World/StrengthCube": (1, 0.5, 0),
    }
    visible = {str(m.GetPath()): display_color(m.GetPrim()) for m in meshes(stage)}
    assert visible == {path: [colour] for path, colour in expected.items()}
    asset = stage.GetPrimAtPath("/World/AssetRef")
    assert asset.GetVariantSets().GetVariantSelection("shape") == "box"
    assert set(asset.GetVariantSets().GetVariantSet("shape").GetVariantNames()) == {
        "box",
        "sphere_like",
    }
    assert Pcp.ArcTypeReference in arc_types(asset)
    assert Pcp.ArcTypeVariant in arc_types(asset)
    assert Pcp.ArcTypePayload in arc_types(stage.GetPrimAtPath("/World/PayloadGeo"))
    assert stage.GetPrimAtPath("/World/PayloadGeo").IsLoaded()
    assert Pcp.ArcTypeInherit in arc_types(stage.GetPrimAtPath("/World/InheritedCube"))
    assert Pcp.ArcTypeSpecialize in arc_types(stage.GetPrimAtPath("/World/SpecializedCube"))
    strength = arc_types(stage.GetPrimAtPath("/World/StrengthCube"))
    assert {Pcp.ArcTypeInherit, Pcp.ArcTypeSpecialize} <= strength
    for cls in ("/_Painted", "/_Tinted"):
        assert stage.GetPrimAtPath(cls).IsAbstract()
    for path, colour in expected.items():
        x = UsdGeom.Xformable(stage.GetPrimAtPath(path)).ComputeLocalToWorldTransform(0)
        px = project(stage, "/cam", x.ExtractTranslation(), 200, 200)
        assert px[1] == pytest.approx(100)
    x5 = project(stage, "/cam", (5, 0, 0), 200, 200)
    assert x5[0] == pytest.approx(183.51, abs=0.01)

    # On its own the asset shows its default variant, the blue sphere_like.
    alone = stage_of("tests/composition/asset.usda")
    geo = alone.GetPrimAtPath("/Asset/Geo")
    variants = alone.GetPrimAtPath("/Asset").GetVariantSets()
    assert variants.GetVariantSelection("shape") == "sphere_like"
    assert display_color(geo) == [(0, 0, 1)]
    assert len(UsdGeom.Mesh(geo).GetFaceVertexCountsAttr().Get()) == 12 * 8

    # Unloaded payload: the pyramid disappears.
    unloaded = Usd.Stage.Open(str(TEST_STAGES / "composition" / "shot.usda"), Usd.Stage.LoadNone)
    assert not unloaded.GetPrimAtPath("/World/PayloadGeo/Pyramid")


def test_instancing() -> None:
    stage = stage_of("tests/instancing.usda")
    inst = UsdGeom.PointInstancer(stage.GetPrimAtPath("/World/Instancer"))
    t = Usd.TimeCode.Default()
    assert len(inst.GetPrototypesRel().GetTargets()) == 2
    proto_idx = list(inst.GetProtoIndicesAttr().Get())
    assert len(proto_idx) == 12 and proto_idx == [i % 2 for i in range(12)]
    assert len(inst.GetOrientationsAttr().Get()) == 12
    assert inst.GetOrientationsAttr().GetTypeName() == Sdf.ValueTypeNames.QuathArray
    assert len(inst.GetScalesAttr().Get()) == 12
    assert list(inst.GetInvisibleIdsAttr().Get()) == [5]
    mask = inst.ComputeMaskAtTime(t)
    assert sum(mask) == 11 and not mask[5]
    assert len(inst.ComputeInstanceTransformsAtTime(t, t)) == 11
    all_xf = inst.ComputeInstanceTransformsAtTime(
        t, t, UsdGeom.PointInstancer.IncludeProtoXform, UsdGeom.PointInstancer.IgnoreMask
    )
    assert len(all_xf) == 12
    width = 35.0 / 20.0 / 20.955 * 200.0  # px per unit at depth 20
    screen = []
    for i, xf in enumerate(all_xf):
        pos = xf.ExtractTranslation()
        px = project(stage, "/cam", pos, 200, 200)
        assert px == pytest.approx((100 + width * pos[0], 100 - width * pos[1]), abs=1e-3)
        # Rotation of 30 i degrees about +Z times the uniform scale 0.5 + 0.05 i (quath precision).
        x_axis = xf.TransformDir(Gf.Vec3d(1, 0, 0))
        angle = math.radians(30.0 * i)
        scale = 0.5 + 0.05 * i
        assert tuple(x_axis) == pytest.approx(
            (scale * math.cos(angle), scale * math.sin(angle), 0.0), abs=2e-3
        )
        screen.append(px)
    assert screen[0] == pytest.approx((49.89, 49.89), abs=0.01)
    # Separately visible: centres at least one (scaled, rotated) unit apart on screen.
    for a in range(12):
        for b in range(a + 1, 12):
            assert math.dist(screen[a], screen[b]) > width * 1.5

    natives = [p for p in stage.Traverse() if p.IsInstance()]
    assert len(natives) == 5
    assert len({p.GetPrototype().GetPath() for p in natives}) == 1
    for prim in natives:
        assert prim.IsInstanceable()
        assert Pcp.ArcTypeReference in arc_types(prim)
    xs = sorted(
        UsdGeom.Xformable(p).ComputeLocalToWorldTransform(0).ExtractTranslation()[0]
        for p in natives
    )
    assert xs == [-4, -2, 0, 2, 4]
    native_meshes = [m for m in meshes(stage) if m.GetPrim().IsInstanceProxy()]
    assert len(native_meshes) == 5


def test_visibility_anim() -> None:
    stage = stage_of("tests/visibility_anim.usda")
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1, 8)
    blinker = UsdGeom.Imageable(stage.GetPrimAtPath("/World/Blinker/Cube"))
    static = UsdGeom.Imageable(stage.GetPrimAtPath("/World/Static"))
    assert not blinker.GetVisibilityAttr().HasAuthoredValue()
    assert stage.GetPrimAtPath("/World/Blinker").GetAttribute("visibility").GetNumTimeSamples() > 0
    for frame in range(1, 9):
        expected = UsdGeom.Tokens.invisible if 3 <= frame <= 5 else UsdGeom.Tokens.inherited
        assert blinker.ComputeVisibility(frame) == expected, frame
        assert static.ComputeVisibility(frame) == UsdGeom.Tokens.inherited
    assert blinker.ComputeVisibility(5.5) == UsdGeom.Tokens.invisible


def test_purposes() -> None:
    stage = stage_of("tests/purposes.usda")
    purposes = {
        m.GetPath().name: (UsdGeom.Imageable(m).ComputePurpose(), display_color(m.GetPrim())[0])
        for m in meshes(stage)
    }
    assert purposes == {
        "Default": ("default", (1, 1, 1)),
        "Render": ("render", (0, 1, 0)),
        "Proxy": ("proxy", (0, 0, 1)),
        "Guide": ("guide", (1, 1, 0)),
    }


def test_many_prims() -> None:
    stage = stage_of("tests/many_prims.usda")
    cubes = meshes(stage)
    assert len(cubes) == 1000
    assert all(list(c.GetFaceVertexCountsAttr().Get()) == [4] * 6 for c in cubes)
    for prim in stage.Traverse():
        for attr in prim.GetAttributes():
            assert attr.GetNumTimeSamples() == 0, attr.GetPath()
    corner = project(stage, "/cam", (19.5, 12, 0), 300, 200)
    assert corner == pytest.approx((276.39, 22.22), abs=0.01)


def test_bad_stages() -> None:
    bad = TEST_STAGES / "bad"
    stage = Usd.Stage.Open(str(bad / "nan_points.usda"))
    pts = UsdGeom.Mesh(stage.GetPrimAtPath("/World/NanPoints")).GetPointsAttr().Get()
    assert any(math.isnan(c) for p in pts for c in p)
    assert stage.GetPrimAtPath("/World/Good")

    stage = Usd.Stage.Open(str(bad / "bad_indices.usda"))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/BadIndices"))
    assert max(mesh.GetFaceVertexIndicesAttr().Get()) >= len(mesh.GetPointsAttr().Get())
    assert stage.GetPrimAtPath("/World/Good")

    stage = Usd.Stage.Open(str(bad / "empty.usda"))
    assert list(stage.Traverse()) == []

    with pytest.raises(Tf.ErrorException):
        Usd.Stage.Open(str(bad / "corrupt.usda"))


# --------------------------------------------------------------------------
# Sample shot
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def shot() -> Usd.Stage:
    return open_clean(SHOT)


def rendered_faces(stage: Usd.Stage) -> tuple[int, int, int]:
    """(polygons, quads, triangles) as rendered: instanced geometry counted per instance."""
    prototypes: dict[Sdf.Path, int] = {}
    for prim in all_prims(stage):
        if prim.IsA(UsdGeom.PointInstancer):
            inst = UsdGeom.PointInstancer(prim)
            targets = inst.GetPrototypesRel().GetTargets()
            mask = inst.ComputeMaskAtTime(Usd.TimeCode.Default()) or [True] * len(
                inst.GetProtoIndicesAttr().Get()
            )
            for k, visible in zip(inst.GetProtoIndicesAttr().Get(), mask):
                prototypes[targets[k]] = prototypes.get(targets[k], 0) + int(visible)
    faces = quads = tris = 0
    for mesh in meshes(stage):
        path = mesh.GetPath()
        roots = [p for p in prototypes if path.HasPrefix(p)]
        weight = prototypes[roots[0]] if roots else 1
        counts = list(mesh.GetFaceVertexCountsAttr().Get())
        faces += weight * len(counts)
        quads += weight * counts.count(4)
        tris += weight * counts.count(3)
    return faces, quads, tris


def test_shot_polygon_count(shot: Usd.Stage) -> None:
    faces, quads, tris = rendered_faces(shot)
    assert 15_000 <= faces <= 20_000
    assert quads / faces > 0.9
    data = shot.GetRootLayer().customLayerData
    assert (data["hdfx:polygonCount"], data["hdfx:quadCount"], data["hdfx:triangleCount"]) == (
        faces,
        quads,
        tris,
    )
    assert SHOT.stat().st_size < 10 * 1024 * 1024


def test_shot_stage_metadata(shot: Usd.Stage) -> None:
    assert UsdGeom.GetStageUpAxis(shot) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(shot) == 1.0
    assert (shot.GetStartTimeCode(), shot.GetEndTimeCode()) == (1, 22)
    assert shot.GetTimeCodesPerSecond() == 24
    assert shot.GetDefaultPrim().GetPath() == Sdf.Path("/World")


def test_shot_render_settings_and_camera(shot: Usd.Stage) -> None:
    settings = UsdRender.Settings(shot.GetPrimAtPath("/Render/Settings"))
    assert settings
    assert tuple(settings.GetResolutionAttr().Get()) == (640, 480)
    (cam_path,) = settings.GetCameraRel().GetTargets()
    assert cam_path.name == "main_cam"
    assert shot.GetMetadata("renderSettingsPrimPath") == "/Render/Settings"
    cam = UsdGeom.Camera(shot.GetPrimAtPath(cam_path))
    assert cam.GetHorizontalApertureAttr().Get() == pytest.approx(36.0)
    assert cam.GetVerticalApertureAttr().Get() == pytest.approx(27.0)
    assert 10.0 <= cam.GetFocalLengthAttr().Get() <= 100.0
    xf_attrs = [op.GetAttr() for op in cam.GetOrderedXformOps()]
    assert any(a.GetNumTimeSamples() == 22 for a in xf_attrs)
    m1 = cam.ComputeLocalToWorldTransform(1)
    m22 = cam.ComputeLocalToWorldTransform(22)
    assert (m1.ExtractTranslation() - m22.ExtractTranslation()).GetLength() > 1.0


def test_shot_lights(shot: Usd.Stage) -> None:
    spheres = [p for p in all_prims(shot) if p.IsA(UsdLux.SphereLight)]
    domes = [p for p in all_prims(shot) if p.IsA(UsdLux.DomeLight)]
    assert len(spheres) == 4
    assert len(domes) == 1
    animated = 0
    for prim in spheres:
        assert prim.HasAPI(UsdLux.ShapingAPI)
        assert prim.HasAPI(UsdLux.ShadowAPI)
        assert UsdLux.ShadowAPI(prim).GetShadowEnableAttr().Get() is True
        angle = UsdLux.ShapingAPI(prim).GetShapingConeAngleAttr().Get()
        assert 5.0 < angle < 90.0
        intensity = UsdLux.SphereLight(prim).GetIntensityAttr().Get()
        assert 10.0 < intensity < 1e5
        # The cone points at something below the light.
        m = UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(1)
        assert m.TransformDir(Gf.Vec3d(0, 0, -1))[1] < -0.3
        ops = UsdGeom.Xformable(prim).GetOrderedXformOps()
        animated += any(op.GetAttr().GetNumTimeSamples() > 1 for op in ops)
    assert animated >= 1
    dome = UsdLux.DomeLight(domes[0])
    assert dome.GetIntensityAttr().Get() < 1.0
    tex = dome.GetTextureFileAttr().Get()
    assert tex and Path(tex.resolvedPath).is_file()


def test_shot_materials(shot: Usd.Stage) -> None:
    materials = [UsdShade.Material(p) for p in all_prims(shot) if p.IsA(UsdShade.Material)]
    assert len(materials) == 4
    surfaces = {}
    for mat in materials:
        shader = mat.ComputeSurfaceSource()[0]
        assert shader.GetIdAttr().Get() == "UsdPreviewSurface"
        surfaces[mat.GetPath().name] = shader
    textured_diffuse = normal_mapped = 0
    for shader in surfaces.values():
        diffuse = shader.GetInput("diffuseColor")
        if diffuse and diffuse.HasConnectedSource():
            tex = diffuse.GetConnectedSources()[0][0].source
            tex = UsdShade.Shader(tex.GetPrim())
            assert tex.GetIdAttr().Get() == "UsdUVTexture"
            assert tex.GetInput("sourceColorSpace").Get() == "sRGB"
            assert Path(tex.GetInput("file").Get().resolvedPath).is_file()
            st_source = tex.GetInput("st").GetConnectedSources()[0][0].source
            reader = UsdShade.Shader(st_source.GetPrim())
            assert reader.GetIdAttr().Get() == "UsdPrimvarReader_float2"
            assert reader.GetInput("varname").Get() == "st"
            textured_diffuse += 1
        normal = shader.GetInput("normal")
        if normal and normal.HasConnectedSource():
            tex = UsdShade.Shader(normal.GetConnectedSources()[0][0].source.GetPrim())
            assert tex.GetInput("sourceColorSpace").Get() == "raw"
            assert tuple(tex.GetInput("scale").Get()) == (2, 2, 2, 1)
            assert tuple(tex.GetInput("bias").Get()) == (-1, -1, -1, 0)
            assert Path(tex.GetInput("file").Get().resolvedPath).is_file()
            normal_mapped += 1
    assert textured_diffuse >= 3 and normal_mapped >= 2

    def value(shader: UsdShade.Shader, name: str) -> object:
        inp = shader.GetInput(name)
        return inp.Get() if inp else None

    assert any(value(s, "metallic") == 1.0 for s in surfaces.values())
    assert any(value(s, "useSpecularWorkflow") == 1 for s in surfaces.values())
    roughness = {value(s, "roughness") for s in surfaces.values()}
    assert len(roughness) == 4

    # Every rendered mesh is bound to one of the four materials.
    paths = {m.GetPath() for m in materials}
    for mesh in meshes(shot):
        bound, _ = UsdShade.MaterialBindingAPI(mesh.GetPrim()).ComputeBoundMaterial()
        assert bound and bound.GetPath() in paths, mesh.GetPath()


def test_shot_meshes(shot: Usd.Stage) -> None:
    all_meshes = meshes(shot)
    assert len(all_meshes) >= 20
    for mesh in all_meshes:
        prim = mesh.GetPrim()
        st = UsdGeom.PrimvarsAPI(prim).GetPrimvar("st")
        assert st and st.GetInterpolation() in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.faceVarying)
        assert len(st.ComputeFlattened()) in (
            len(mesh.GetPointsAttr().Get()),
            len(mesh.GetFaceVertexIndicesAttr().Get()),
        )
        if mesh.GetNormalsAttr().HasAuthoredValue():
            assert mesh.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none
        indices = mesh.GetFaceVertexIndicesAttr().Get()
        assert max(indices) < len(mesh.GetPointsAttr().Get())
        assert sum(mesh.GetFaceVertexCountsAttr().Get()) == len(indices)
    hard = [m for m in all_meshes if m.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none]
    assert len(hard) >= len(all_meshes) - 1


def test_shot_instancing_and_animation(shot: Usd.Stage) -> None:
    instancers = [p for p in all_prims(shot) if p.IsA(UsdGeom.PointInstancer)]
    assert len(instancers) == 1
    inst = UsdGeom.PointInstancer(instancers[0])
    assert len(inst.GetProtoIndicesAttr().Get()) > 50
    natives = [p for p in shot.Traverse() if p.IsInstance()]
    assert len(natives) >= 2
    assert len({p.GetPrototype().GetPath() for p in natives}) == 1
    # At least one non-camera, non-light object transform is animated.
    animated = [
        p
        for p in all_prims(shot)
        if p.IsA(UsdGeom.Gprim)
        and any(
            op.GetAttr().GetNumTimeSamples() > 1
            for op in UsdGeom.Xformable(p).GetOrderedXformOps()
        )
    ]
    assert animated


# --------------------------------------------------------------------------
# Reproducibility
# --------------------------------------------------------------------------

BUILDERS = [
    (SHOT_DIR / "build_sample_shot.py", SHOT_DIR),
    (TEST_STAGES / "build_test_stages.py", TEST_STAGES),
    (SCENES / "assets" / "build_assets.py", SCENES / "assets"),
]


@pytest.mark.parametrize("script,committed", BUILDERS,
                         ids=["sample_shot", "test_stages", "assets"])
def test_build_scripts_reproduce_committed_files(
    script: Path, committed: Path, tmp_path: Path
) -> None:
    subprocess.run(
        [sys.executable, str(script), "--out", str(tmp_path)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    built = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    assert built, "the build wrote nothing"
    for rel in built:
        target = committed / rel
        assert target.is_file(), f"{rel} is built but not committed"
        assert target.read_bytes() == (tmp_path / rel).read_bytes(), f"{rel} differs"
    generated_suffixes = {".usda", ".png", ".exr", ".mtlx"}
    committed_files = {
        p.relative_to(committed)
        for p in committed.rglob("*")
        if p.is_file() and p.suffix in generated_suffixes
    }
    # (the bad-input corpus also builds .glsl/.json/.ies files: each checked above)
    assert committed_files == {p for p in built if p.suffix in generated_suffixes}
