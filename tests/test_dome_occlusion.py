"""The dome's own occlusion on the GL side (RenderSettings.dome_occlusion = "ssao",
passes/ao_pass.py): contact darkening under a ball on a plane, closer to the reference
renderer's traced dome than without it, no self-occlusion of an open plane or a lone convex
ball, nothing compiled or allocated without a dome or with "none", finite output. Stages are
real usd-core stages in tmp dirs; expected values come from geometry (sphere form factors)
and from the unoccluded ("none") image, never from the pass itself."""
from __future__ import annotations

import math

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade
from stages import distant_light

W, H = 96, 72
BALL_Y, BALL_R = 1.0, 0.8             # the ball's centre height and radius over the plane y=0


def stage(tmp_path, name: str, ball: bool = True, plane: bool = True, light: str = "dome",
          camera=((0.0, 3.0, 6.0), -25.0), ortho: bool = False) -> str:
    path = tmp_path / f"{name}.usda"
    st = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(st, "Y")
    cam = UsdGeom.Camera.Define(st, "/main_cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(*camera[0]))
    cam.AddRotateXOp().Set(camera[1])
    cam.GetFocalLengthAttr().Set(30)
    if ortho:
        cam.CreateProjectionAttr("orthographic")
        cam.CreateHorizontalApertureAttr(80.0)
        cam.CreateVerticalApertureAttr(60.0)
    mat = UsdShade.Material.Define(st, "/Looks/M")
    sh = UsdShade.Shader.Define(st, "/Looks/M/S")
    sh.CreateIdAttr("UsdPreviewSurface")
    sh.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.4)
    sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set((0.6, 0.55, 0.5))
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    prims = []
    if plane:
        pl = UsdGeom.Mesh.Define(st, "/World/plane")
        pl.GetPointsAttr().Set([(-4, 0, -4), (4, 0, -4), (4, 0, 4), (-4, 0, 4)])
        pl.GetFaceVertexCountsAttr().Set([4])
        pl.GetFaceVertexIndicesAttr().Set([0, 3, 2, 1])
        pl.GetSubdivisionSchemeAttr().Set("none")
        prims.append(pl)
    if ball:
        sp = UsdGeom.Sphere.Define(st, "/World/ball")
        sp.AddTranslateOp().Set(Gf.Vec3d(0, BALL_Y, 0))
        sp.GetRadiusAttr().Set(BALL_R)
        prims.append(sp)
    for p in prims:
        UsdShade.MaterialBindingAPI.Apply(p.GetPrim()).Bind(mat)
    if light == "dome":
        UsdLux.DomeLight.Define(st, "/L").CreateIntensityAttr(1.0)
    else:
        distant_light(st, "/L", -50)
    st.Save()
    return str(path)


def render(make_engine, path: str, mode: str, **kw):
    engine = make_engine(path, samples=1, color_target="f4", dome_occlusion=mode, **kw)
    frame = engine.render(None, camera="/main_cam", width=W, height=H)
    img = frame.aovs["color"]
    assert np.isfinite(img).all(), mode
    return engine, frame, img


def pixel(frame, world) -> tuple[int, int]:
    """(row, col) of a world point (row 0 on top)."""
    p = frame.camera.projection @ frame.camera.view @ np.array([*world, 1.0])
    ndc = p[:3] / p[3]
    return int((1.0 - ndc[1]) * 0.5 * H), int((ndc[0] + 1.0) * 0.5 * W)


def patch(img, rc, r: int = 1) -> float:
    row, col = rc
    return float(img[row - r:row + r + 1, col - r:col + r + 1, :3].mean())


def unoccluded_fraction(x: float) -> float:
    """1 - the form factor of the ball from a plane point at horizontal distance x (the ball
    wholly above the horizon: F = (r / D)^2 cos(theta), cos(theta) = h / D)."""
    d2 = x * x + BALL_Y * BALL_Y
    return 1.0 - BALL_R * BALL_R / d2 * BALL_Y / math.sqrt(d2)


@pytest.mark.parametrize("ortho", [False, True], ids=["perspective", "orthographic"])
def test_contact_darkening_under_the_ball(tmp_path, make_engine, ortho):
    path = stage(tmp_path, "ball_plane", ortho=ortho)
    _, _, none = render(make_engine, path, "none")
    eng, f_ao, ao = render(make_engine, path, "ssao")
    near = (0.0, 0.0, 0.55)                 # on the plane, just in front of the contact
    far = (2.5, 0.0, -1.5)                  # on the plane, 2.9 units from the ball
    rc_near, rc_far = pixel(f_ao, near), pixel(f_ao, far)
    # The pixels really are the plane (not the ball): alpha 1 and lit like the open plane
    # without occlusion.
    assert none[rc_near][3] > 0.99 and none[rc_far][3] > 0.99
    assert abs(patch(none, rc_near) - patch(none, rc_far)) < 0.02 * patch(none, rc_far)
    expect_near = unoccluded_fraction(math.hypot(*near[::2]))     # ~0.58 exactly traced
    assert expect_near < 0.7
    ratio_near = patch(ao, rc_near) / patch(none, rc_near)
    ratio_far = patch(ao, rc_far) / patch(none, rc_far)
    # Darker than without, and than far from the ball; not darker than the exact occlusion
    # by more than a little (screen space and the radius only miss occluders).
    assert ratio_near < 0.9, ratio_near
    assert ratio_near > expect_near - 0.05, (ratio_near, expect_near)
    assert patch(ao, rc_near) < 0.9 * patch(ao, rc_far)
    assert ratio_far > unoccluded_fraction(math.hypot(*far[::2])) - 0.01, ratio_far  # 0.978
    progs = [k for k in eng.registry.programs if ("HAS_DOME_OCCLUSION", True) in k.defines]
    assert progs and eng.registry.has_ao_targets


def test_ssao_is_closer_to_the_reference(tmp_path, make_engine):
    pytest.importorskip("embreex")
    pytest.importorskip("flip_evaluator")
    from hdfx.reference.integrator import ReferenceRenderer
    from hdfx.reference.metrics import Comparer

    path = stage(tmp_path, "ref")
    ref_engine = make_engine(path, samples=1)
    ref = ReferenceRenderer(ref_engine).render(None, width=W, height=H, spp=32,
                                               seed=1).aovs["color"]
    _, _, none = render(make_engine, path, "none")
    _, _, ao = render(make_engine, path, "ssao")
    cmp = Comparer(ref)
    flip_none, flip_ao = cmp.errors(none).flip_mean, cmp.errors(ao).flip_mean
    mae_none = float(np.abs(none[..., :3] - ref[..., :3]).mean())
    mae_ao = float(np.abs(ao[..., :3] - ref[..., :3]).mean())
    # The GL dome without occlusion is brighter than the traced one on average.
    assert none[..., :3].mean() > ref[..., :3].mean() * 1.05
    assert flip_ao < flip_none, (flip_ao, flip_none)
    assert mae_ao < mae_none, (mae_ao, mae_none)
    # A radius of the ball's scale (2.5 ball radii) catches most of its contact shadow.
    _, _, wide = render(make_engine, path, "ssao", dome_occlusion_radius=2.0)
    err = cmp.errors(wide)
    assert err.flip_mean < 0.85 * flip_none, (err.flip_mean, flip_none)
    assert float(np.abs(wide[..., :3] - ref[..., :3]).mean()) < 0.8 * mae_none


@pytest.mark.parametrize("camera,ortho", [(((0.0, 3.0, 6.0), -25.0), False),
                                          (((0.0, 0.6, 6.0), -4.0), False),
                                          (((0.0, 3.0, 6.0), -35.0), True)],
                         ids=["oblique", "grazing", "orthographic"])
def test_open_plane_is_not_self_occluded(tmp_path, make_engine, camera, ortho):
    path = stage(tmp_path, "plane", ball=False, camera=camera, ortho=ortho)
    _, _, none = render(make_engine, path, "none")
    _, _, ao = render(make_engine, path, "ssao")
    on = none[..., 3] > 0.99
    assert on.sum() > 0.2 * W * H
    ratio = ao[..., :3][on].mean(axis=-1) / none[..., :3][on].mean(axis=-1)
    assert ratio.min() > 0.98 and ratio.max() < 1.0 + 1e-3, (ratio.min(), ratio.max())


def test_lone_ball_is_not_self_occluded(tmp_path, make_engine):
    """A convex object alone hides no sky from itself (perspective view)."""
    path = stage(tmp_path, "ball", plane=False)
    _, f, none = render(make_engine, path, "none")
    _, _, ao = render(make_engine, path, "ssao")
    on = none[..., 3] > 0.99
    ratio = ao[..., :3][on].mean(axis=-1) / none[..., :3][on].mean(axis=-1)
    centre = pixel(f, (0.0, BALL_Y, 0.0))
    assert abs(patch(ao, centre) / patch(none, centre) - 1.0) < 0.01
    assert ratio.mean() > 0.98 and ratio.min() > 0.9, (ratio.mean(), ratio.min())


@pytest.mark.parametrize("light,mode", [("distant", "ssao"), ("dome", "none")])
def test_nothing_compiled_or_allocated_without_it(tmp_path, make_engine, light, mode):
    path = stage(tmp_path, f"{light}_{mode}", light=light)
    eng, _, img = render(make_engine, path, mode)
    assert img[..., :3].max() > 0.05                       # lit
    for key in eng.registry.programs:
        assert ("HAS_DOME_OCCLUSION", True) not in key.defines, key.describe()
        assert key.fragment != "ssao.frag.glsl", key.describe()
    assert not eng.registry.has_ao_targets
    assert eng.ao_pass.frames == 0


def test_unlit_and_msaa_and_bad_radius(tmp_path, make_engine):
    from hdfx.errors import HdfxError

    path = stage(tmp_path, "modes")
    eng = make_engine(path, samples=4, shading="unlit")
    eng.render(None, camera="/main_cam", width=W, height=H)
    assert not eng.registry.has_ao_targets
    # MSAA: the single-sample visibility is read per pixel; finite and still darkening.
    eng4 = make_engine(path, samples=4, dome_occlusion="ssao")
    f4 = eng4.render(None, camera="/main_cam", width=W, height=H)
    eng1 = make_engine(path, samples=4, dome_occlusion="none")
    f1 = eng1.render(None, camera="/main_cam", width=W, height=H)
    assert np.isfinite(f4.aovs["color"]).all()
    rc = pixel(f4, (0.0, 0.0, 0.55))
    assert patch(f4.aovs["color"], rc) < 0.9 * patch(f1.aovs["color"], rc)
    with pytest.raises(HdfxError, match="dome_occlusion_radius"):
        make_engine(path, dome_occlusion_radius=-1.0)
    with pytest.raises(HdfxError, match="dome_occlusion"):
        make_engine(path, dome_occlusion="gtao")


def test_explicit_radius_reaches_further(tmp_path, make_engine):
    """A larger world radius catches more of the ball from a plane point 0.9 from it."""
    path = stage(tmp_path, "radius")
    _, f, none = render(make_engine, path, "none")
    _, _, small = render(make_engine, path, "ssao", dome_occlusion_radius=0.3)
    _, _, large = render(make_engine, path, "ssao", dome_occlusion_radius=2.0)
    rc = pixel(f, (0.0, 0.0, 1.2))
    exact = unoccluded_fraction(1.2)
    r_small = patch(small, rc) / patch(none, rc)
    r_large = patch(large, rc) / patch(none, rc)
    assert r_large < r_small - 0.05, (r_large, r_small)
    assert r_large > exact - 0.05, (r_large, exact)
