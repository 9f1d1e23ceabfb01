"""ShapingAPI cone, cone softness, focus and focusTint on RectLight, DiskLight and
CylinderLight in the GL effect: evaluated, as for sphere lights and in the reference renderer,
for the direction from the light's centre to the shading point, scaling both lobes.

A white Lambert plane seen from above (linear colour AOV, one sample at each pixel centre):
outside the cone predicted from the geometry the plane is exactly black; inside it is the
unshaped light (itself checked against the numpy form factors) times the ShapingAPI factor
written out below from the schema's description; focus tints the off-axis region by
mix(focusTint, 1, cos^focus); a tilted, soft-coned cylinder cut by the plane stays finite and
bounded; the reference renderer agrees within its Monte Carlo error; scenes without an
effective area-light cone or focus keep their programs (no HAS_AREA_SHAPING)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

from hdfx.materials.effect import LightConfig
from hdfx.materials.lights import disk_light_irradiance, rect_light_irradiance

N = 80              # pixels per side; the plane spans 10 units
HEIGHT = 2.0
L = 10.0            # the area lights' intensity (nits)


def plane_stage(path, glossy=False) -> Usd.Stage:
    """A white Lambert plane (z = 0, 10 x 10, no specular; ``glossy``: a white specular of
    roughness 0.3 over it) under an orthographic camera /cam looking down from z = 10, 10
    units across the image; the caller adds the light."""
    stage = Usd.Stage.CreateNew(str(path))
    m = UsdGeom.Mesh.Define(stage, "/Plane")
    m.CreatePointsAttr([(-5, -5, 0), (5, -5, 0), (5, 5, 0), (-5, 5, 0)])
    m.CreateFaceVertexCountsAttr([4])
    m.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    m.CreateSubdivisionSchemeAttr("none")
    mat = UsdShade.Material.Define(stage, "/M")
    sh = UsdShade.Shader.Define(stage, "/M/PS")
    sh.CreateIdAttr("UsdPreviewSurface")
    sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set((1, 1, 1))
    sh.CreateInput("useSpecularWorkflow", Sdf.ValueTypeNames.Int).Set(1)
    sh.CreateInput("specularColor", Sdf.ValueTypeNames.Color3f).Set((1, 1, 1) if glossy
                                                                    else (0, 0, 0))
    if glossy:
        sh.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.3)
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(m.GetPrim()).Bind(mat)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(100.0)
    cam.CreateVerticalApertureAttr(100.0)
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 10))
    return stage


def area_stage(tmp_path, name, kind, cone=None, softness=None, focus=None, tint=None,
               centre=(0.0, 0.0, HEIGHT), tilt_x=0.0, apply_shaping=None,
               glossy=False) -> str:
    """plane_stage lit by a rect (1 x 0.5), disk (radius 0.3) or cylinder (length 2, radius
    0.2) light at ``centre``, turned ``tilt_x`` degrees about X (0: rect and disk face down);
    ShapingAPI applied when any shaping input is given (or ``apply_shaping``)."""
    p = tmp_path / name
    stage = plane_stage(p, glossy)
    if kind == "rect":
        light = UsdLux.RectLight.Define(stage, "/Area")
        light.CreateWidthAttr(1.0)
        light.CreateHeightAttr(0.5)
    elif kind == "disk":
        light = UsdLux.DiskLight.Define(stage, "/Area")
        light.CreateRadiusAttr(0.3)
    else:
        light = UsdLux.CylinderLight.Define(stage, "/Area")
        light.CreateLengthAttr(2.0)
        light.CreateRadiusAttr(0.2)
    light.CreateIntensityAttr(L)
    UsdLux.ShadowAPI.Apply(light.GetPrim()).CreateShadowEnableAttr(False)
    light.AddTranslateOp().Set(Gf.Vec3d(*centre))
    light.AddRotateXOp().Set(tilt_x)
    given = [v is not None for v in (cone, softness, focus, tint)]
    if any(given) or apply_shaping:
        shaping = UsdLux.ShapingAPI.Apply(light.GetPrim())
        if cone is not None:
            shaping.CreateShapingConeAngleAttr(cone)
        if softness is not None:
            shaping.CreateShapingConeSoftnessAttr(softness)
        if focus is not None:
            shaping.CreateShapingFocusAttr(focus)
        if tint is not None:
            shaping.CreateShapingFocusTintAttr(Gf.Vec3f(*tint))
    stage.GetRootLayer().Save()
    return str(p)


def pixel_points(n=N) -> np.ndarray:
    c = (np.arange(n) + 0.5) / n * 10.0 - 5.0
    X, Y = np.meshgrid(c, -c)                 # row 0 at the top: +Y
    return np.stack([X, Y, np.zeros_like(X)], axis=-1)


def axis_of(tilt_x: float) -> np.ndarray:
    """The light's -Z in world space after a rotation of tilt_x degrees about X."""
    a = math.radians(tilt_x)
    return np.array([0.0, math.sin(a), -math.cos(a)])


def cos_off_axis(points, centre=(0.0, 0.0, HEIGHT), tilt_x=0.0) -> np.ndarray:
    """cos of the angle between the light's -Z and the direction from its centre."""
    d = np.asarray(points, float) - np.asarray(centre, float)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    return d @ axis_of(tilt_x)


def shaping(c, cone=180.0, softness=0.0, focus=0.0, tint=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The UsdLux ShapingAPI factor (..., 3) for cos c off the axis, as the schema describes
    it and hdfx documents it (README "Lights"): zero beyond coneAngle, a smoothstep edge over
    the outer ``softness`` fraction of the angle, focus tinting by mix(tint, 1, cos^focus)."""
    c = np.asarray(c, float)
    c_out, c_in = math.cos(math.radians(cone)), math.cos(math.radians(cone * (1.0 - softness)))
    if c_in > c_out + 1e-6:
        x = np.clip((c - c_out) / (c_in - c_out), 0.0, 1.0)
        k = x * x * (3.0 - 2.0 * x)
    else:
        k = (c >= c_out).astype(float)
    out = np.repeat(k[..., None], 3, -1)
    if focus > 0.0:
        w = np.maximum(c, 0.0)[..., None] ** focus
        out = out * (np.asarray(tint, float) + (1.0 - np.asarray(tint, float)) * w)
    return out


def render(make_engine, path, width=N):
    e = make_engine(path, samples=1, color_target="f4")
    f = e.render(None, camera="/cam", width=width, height=width)
    return f.aovs["color"][..., :3].astype(np.float64), e


def keys_of(e) -> set:
    return set(e.registry.programs)


def shaped_defines(e) -> bool:
    return any(("HAS_AREA_SHAPING", True) in k.defines for k in e.registry.programs)


@pytest.mark.parametrize("kind", ["rect", "disk"])
def test_cone_cuts_area_light_from_its_centre(make_engine, tmp_path, kind):
    cone, soft = 30.0, 0.2
    got, e = render(make_engine, area_stage(tmp_path, f"{kind}.usda", kind, cone, soft))
    plain, e0 = render(make_engine, area_stage(tmp_path, f"{kind}_plain.usda", kind))
    assert shaped_defines(e) and not shaped_defines(e0)
    assert np.all(np.isfinite(got))
    pts = pixel_points()
    c = cos_off_axis(pts)
    theta = np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))
    # The geometry: beyond 30 degrees from the centre (2 tan 30 = 1.155 units out) black.
    outside = theta > cone + 0.5
    assert outside.sum() > 0.9 * N * N and (plain[outside] > 0).sum() > 0.5 * outside.sum()
    assert np.all(got[outside] == 0.0)
    # Inside: the unshaped light times the factor (1 inside 24 degrees, smoothstep to 30).
    want = plain * shaping(c, cone, soft)
    np.testing.assert_allclose(got, want, rtol=0.02, atol=2e-3 * got.max())
    inner = theta < cone * (1.0 - soft) - 0.5
    assert inner.sum() > 100
    np.testing.assert_allclose(got[inner], plain[inner], rtol=1e-4)
    edge = (theta > 26.0) & (theta < 29.0)
    assert edge.sum() > 20
    ratio = got[edge][:, 0] / plain[edge][:, 0]
    assert ratio.min() > 0.0 and ratio.max() < 0.8
    # The unshaped light is the numpy form factor, so the chain is the analytic one.
    half_u = np.array([0.5, 0.0, 0.0]) if kind == "rect" else np.array([0.3, 0.0, 0.0])
    half_v = np.array([0.0, 0.25, 0.0]) if kind == "rect" else np.array([0.0, 0.3, 0.0])
    twin = rect_light_irradiance if kind == "rect" else disk_light_irradiance
    for row, col in ((40, 40), (35, 44), (44, 37), (40, 45)):
        e_plain = twin(L, (0.0, 0.0, HEIGHT), half_u, half_v, (0, 0, -1), pts[row, col],
                       (0, 0, 1))
        want_px = e_plain / math.pi * shaping(c[row, col], cone, soft)[0]
        assert got[row, col, 0] == pytest.approx(want_px, rel=0.02), (row, col)


@pytest.mark.parametrize("kind", ["rect", "disk"])
def test_focus_tints_the_off_axis_region(make_engine, tmp_path, kind):
    focus, tint = 4.0, (1.0, 0.25, 0.0)
    # ShapingAPI's fallback cone (90 degrees) cuts nothing of a one-sided emitter.
    got, e = render(make_engine, area_stage(tmp_path, "f.usda", kind, focus=focus,
                                            tint=tint))
    plain, _ = render(make_engine, area_stage(tmp_path, "p.usda", kind))
    assert shaped_defines(e)
    c = cos_off_axis(pixel_points())
    want = plain * shaping(c, 90.0, 0.0, focus, tint)
    np.testing.assert_allclose(got, want, rtol=0.02, atol=2e-3 * got.max())
    # Red (tint 1) is untouched; green goes to a quarter far off the axis, blue to nothing.
    np.testing.assert_allclose(got[..., 0], plain[..., 0], rtol=1e-4)
    lit = plain[..., 0] > 1e-3 * plain[..., 0].max()
    g = got[..., 1][lit] / got[..., 0][lit]
    b = got[..., 2][lit] / got[..., 0][lit]
    cl = c[lit]
    np.testing.assert_allclose(g, 0.25 + 0.75 * cl ** 4, rtol=0.02, atol=2e-3)
    np.testing.assert_allclose(b, cl ** 4, rtol=0.02, atol=2e-3)
    # 45 degrees off the axis (2 units out): cos^4 = 1/4, so green 0.4375 and blue 0.25 of red.
    row, col = N // 2 - 1, round((HEIGHT + 5.0) / 10.0 * N - 0.5)
    assert abs(c[row, col] - math.cos(math.radians(45.0))) < 0.02
    assert got[row, col, 1] / got[row, col, 0] == pytest.approx(0.4375, abs=0.03)
    assert got[row, col, 2] / got[row, col, 0] == pytest.approx(0.25, abs=0.03)


def test_cone_scales_the_specular_lobe_too(make_engine, tmp_path):
    """A glossy plane (the rect's highlight at the image centre): the one factor from the
    light's centre scales both lobes, so the shaped image is the unshaped one times it."""
    kw = dict(cone=30.0, softness=0.2, glossy=True)
    got, _ = render(make_engine, area_stage(tmp_path, "g.usda", "rect", **kw))
    plain, _ = render(make_engine, area_stage(tmp_path, "gp.usda", "rect", glossy=True))
    lambert, _ = render(make_engine, area_stage(tmp_path, "lp.usda", "rect"))
    centre = (N // 2, N // 2)
    assert plain[centre][0] > 1.5 * lambert[centre][0]       # the highlight is there
    c = cos_off_axis(pixel_points())
    np.testing.assert_allclose(got, plain * shaping(c, 30.0, 0.2), rtol=0.02,
                               atol=2e-3 * got.max())


def test_tilted_cylinder_cone_is_finite_and_bounded(make_engine, tmp_path):
    """A cylinder 0.5 above the plane, its -Z tilted 30 degrees towards +Y, a soft 50 degree
    cone with focus: finite, never above the unshaped light, the factor from its centre
    about the tilted axis, black beyond the cone (mostly the side the axis tilts away from)."""
    centre, tilt = (0.0, 0.0, 0.5), 30.0
    kw = dict(cone=50.0, softness=0.3, focus=1.0, tint=(0.5, 0.5, 0.5))
    got, e = render(make_engine, area_stage(tmp_path, "cyl.usda", "cylinder", centre=centre,
                                            tilt_x=tilt, **kw))
    plain, _ = render(make_engine, area_stage(tmp_path, "cyl_p.usda", "cylinder",
                                              centre=centre, tilt_x=tilt))
    assert shaped_defines(e)
    assert np.all(np.isfinite(got)) and got.min() >= 0.0
    assert np.all(got <= plain * (1.0 + 1e-4) + 1e-7)
    assert got.max() > 0.1 * plain.max()
    c = cos_off_axis(pixel_points(), centre, tilt)
    np.testing.assert_allclose(got, plain * shaping(c, **kw), rtol=0.02,
                               atol=2e-3 * got.max())
    outside = np.degrees(np.arccos(np.clip(c, -1, 1))) > 50.5
    assert (plain[outside] > 1e-3 * plain.max()).sum() > 100
    assert np.all(got[outside] == 0.0)
    # The tilt moves the lit region towards +Y (image top): more light above the centre row.
    assert got[: N // 2].sum() > 2.0 * got[N // 2:].sum()


def test_reference_agrees_with_gl_for_a_shaped_rect_light(make_engine, tmp_path):
    """The reference renderer (delegate/reference: the rect sampled by area, the shaping
    from the light's centre) against the GL result on the same stage: per channel a z-test
    on the mean relative residual over the lit pixels, and the totals within 2 %."""
    pytest.importorskip("embreex")
    from hdfx.reference.integrator import ReferenceRenderer

    path = area_stage(tmp_path, "ref.usda", "rect", cone=50.0, softness=0.3, focus=2.0,
                      tint=(0.3, 0.6, 1.0))
    e = make_engine(path, samples=1, color_target="f4")
    gl = e.render(None, camera="/cam", width=48, height=48).aovs["color"][..., :3]
    ref = ReferenceRenderer(e, threads=2).render(None, camera="/cam", width=48, height=48,
                                                spp=16, seed=5).aovs["color"][..., :3]
    for ch in range(3):
        g, r = gl[..., ch].astype(np.float64), ref[..., ch].astype(np.float64)
        # The z-test leaves out the cone's outer tail (below a tenth of the peak), where the
        # reference's pixel-area average of the convex smoothstep tail sits above the GL
        # value at the pixel centre (+0.6 % on the mean relative residual when it is kept).
        lit = g > 0.1 * g.max()
        assert lit.sum() > 200
        res = (r - g)[lit] / g[lit]
        z = abs(res.mean()) / (res.std(ddof=1) / math.sqrt(res.size))
        assert z < 4.0, (ch, z, res.mean())
        lit = g > 0.02 * g.max()
        assert r[lit].sum() / g[lit].sum() == pytest.approx(1.0, abs=0.02), ch
    # Beyond the cone both are black (the reference's samples spread over each pixel,
    # about 1.7 degrees of the angle from the centre here: a 3 degree margin).
    theta = np.degrees(np.arccos(np.clip(cos_off_axis(pixel_points(48)), -1, 1)))
    assert np.all(gl[theta > 51.0] == 0.0) and np.all(ref[theta > 53.0] == 0.0)


def test_unshaped_scenes_keep_their_programs(make_engine, tmp_path):
    """No ShapingAPI, or ShapingAPI with its fallbacks (a 90 degree hard cone, focus 0: it
    cuts nothing of a one-sided rect), compiles the same programs as before the area-light
    shaping existed: no HAS_AREA_SHAPING; the images are identical."""
    from hdfx.passes.lighting import group_loops

    assert LightConfig(rect=1, groups=("rect",)).defines() == (
        ("LIGHT_LOOPS", group_loops(("rect",))), ("AREA_SPECULAR_LTC", True))
    assert ("HAS_AREA_SHAPING", True) in LightConfig(rect=1, groups=("rect",),
                                                     area_shaping=True).defines()
    plain, e0 = render(make_engine, area_stage(tmp_path, "p.usda", "rect"))
    api, e1 = render(make_engine, area_stage(tmp_path, "a.usda", "rect", apply_shaping=True))
    wide, e2 = render(make_engine, area_stage(tmp_path, "w.usda", "disk", cone=120.0))
    assert not shaped_defines(e0) and not shaped_defines(e1) and not shaped_defines(e2)
    assert keys_of(e0) == keys_of(e1)
    np.testing.assert_array_equal(api, plain)
    # A soft cone whose inner edge is inside 90 degrees does shape, even at coneAngle 120.
    _, e3 = render(make_engine, area_stage(tmp_path, "s.usda", "disk", cone=120.0,
                                           softness=0.5))
    assert shaped_defines(e3)


def test_non_finite_shaping_is_said_and_ignored(make_engine, tmp_path):
    path = area_stage(tmp_path, "nan.usda", "rect", cone=float("nan"), focus=float("inf"))
    got, e = render(make_engine, path)
    e.render(None, camera="/cam", width=N, height=N)
    plain, _ = render(make_engine, area_stage(tmp_path, "p.usda", "rect"))
    said = [w for w in e.warnings if "shaping" in w]
    assert len(said) == 1 and "/Area" in said[0] and "cone:angle" in said[0], said
    np.testing.assert_array_equal(got, plain)


def test_reference_shapes_cylinder_lights_as_gl_does(make_engine, tmp_path):
    """The reference's cylinder emitter takes the light's shaping too: black beyond the cone
    where the unshaped cylinder lights the plane, and the fraction of the light the cone
    keeps equal to GL's (the shaping alone: each renderer against its own unshaped image)."""
    pytest.importorskip("embreex")
    from hdfx.reference.integrator import ReferenceRenderer

    centre = (0.0, 0.0, 0.5)
    kw = dict(cone=50.0, softness=0.3, focus=1.0, tint=(0.5, 0.5, 0.5))
    out = {}
    for name, shape in (("shaped", kw), ("plain", {})):
        e = make_engine(area_stage(tmp_path, f"rc_{name}.usda", "cylinder", centre=centre,
                                   **shape), samples=1, color_target="f4")
        gl = e.render(None, camera="/cam", width=48, height=48).aovs["color"][..., :3]
        ref = ReferenceRenderer(e, threads=2).render(None, camera="/cam", width=48, height=48,
                                                    spp=16, seed=3).aovs["color"][..., :3]
        out[name] = (gl.astype(np.float64), ref.astype(np.float64))
    (gs, rs), (gp, rp) = out["shaped"], out["plain"]
    theta = np.degrees(np.arccos(np.clip(cos_off_axis(pixel_points(48), centre), -1, 1)))
    beyond = theta > 53.0
    assert (rp[beyond] > 1e-3 * rp.max()).sum() > 100
    assert np.all(rs[beyond] == 0.0)
    kept_gl = gs.sum() / gp.sum()
    kept_ref = rs.sum() / rp.sum()
    assert 0.05 < kept_gl < 0.95
    assert kept_ref == pytest.approx(kept_gl, rel=0.03)
