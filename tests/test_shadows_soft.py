"""Shadow atlas, PCSS penumbrae, ShadowAPI distance/falloff/colour, acne and contact, area-light
shadows, the atlas cap and the camera-fitted distant maps. Expected values come from geometry
(similar triangles, the visible fraction of a disc cut by a straight edge) and from the
ShadowAPI definitions, never from the code under test."""
from __future__ import annotations

import math

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdLux

W = 400                       # image width (px); the ortho cameras show 4 x 4 units


def _stage(path):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    return stage


def _quad(stage, path, x0, x1, z0, z1, y):
    m = UsdGeom.Mesh.Define(stage, path)
    m.CreatePointsAttr([(x0, y, z1), (x1, y, z1), (x1, y, z0), (x0, y, z0)])
    m.CreateFaceVertexCountsAttr([4])
    m.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    m.CreateSubdivisionSchemeAttr("none")
    m.CreateDoubleSidedAttr(True)
    return m


def _top_camera(stage, half=2.0, cx=0.0, cz=0.0):
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(20.0 * half)      # tenths of a unit
    cam.CreateVerticalApertureAttr(20.0 * half)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 100))
    cam.AddTranslateOp().Set(Gf.Vec3d(cx, 20, cz))
    cam.AddRotateXOp().Set(-90.0)                      # looking down; image right = +x
    return cam


def disc_fraction(a):
    """Visible fraction of a unit disc beyond the chord at signed offset a (a = -1: all)."""
    a = np.clip(a, -1.0, 1.0)
    return (np.arccos(a) - a * np.sqrt(1.0 - a * a)) / np.pi


def ten_ninety(fraction, lo=0.1, hi=0.9):
    """Width (in units of the profile's parameter) between the fractions lo and hi of a
    monotone profile given as a function of the parameter in [-1, 1]."""
    a = np.linspace(-1.0, 1.0, 200001)
    f = fraction(-a)                      # increasing in a
    return float(np.interp(hi, f, a) - np.interp(lo, f, a))


def transition_width(row, xs, lo=0.1, hi=0.9):
    """10%-90% width (world units) of a rising visibility profile ``row`` sampled at ``xs``."""
    return float(np.interp(hi, row, xs) - np.interp(lo, row, xs))


# ------------------------------------------------------------------ PCSS penumbra
# The plate at height h covers x < 0 (its edge along z at x = 0); the light sits at
# (XL, H), aimed at the edge, so the edge's shadow falls at x = -XL h / (H - h) = 0.5 on the
# floor the camera sees. Along the ray: light -> edge D_L, edge -> floor D_F, and the floor is
# oblique to it by THETA, which stretches widths across the edge by 1 / cos(THETA).
H, HP, XL = 4.0, 1.0, -1.5
D_L, D_F = math.hypot(XL, H - HP), math.hypot(XL, H - HP) * HP / (H - HP)
COS_T = (H - HP) / D_L
AIM = math.degrees(math.atan2(-XL, H - HP))        # rotation about Z after rotateX(-90)
EDGE = -XL * HP / (H - HP)


def edge_stage(tmp_path, name, light, shadow=True):
    """Floor, plate and light as above; camera straight down."""
    stage = _stage(tmp_path / name)
    _quad(stage, "/Floor", -4, 4, -4, 4, 0.0)
    _quad(stage, "/Plate", -6, 0.0, -3, 3, HP)
    prim = light(stage)
    xf = UsdGeom.Xformable(prim)
    xf.AddTranslateOp().Set(Gf.Vec3d(XL, H, 0))
    xf.AddRotateXYZOp().Set(Gf.Vec3f(-90, 0, AIM))       # -Z towards the edge
    UsdLux.ShadowAPI.Apply(prim).CreateShadowEnableAttr(shadow)
    _top_camera(stage)
    stage.GetRootLayer().Save()
    return str(tmp_path / name)


def spot(radius, point=False):
    def make(stage):
        s = UsdLux.SphereLight.Define(stage, "/Light")
        s.CreateIntensityAttr(50.0)
        s.CreateRadiusAttr(radius)
        s.CreateTreatAsPointAttr(point)
        UsdLux.ShapingAPI.Apply(s.GetPrim()).CreateShapingConeAngleAttr(50.0)
        return s.GetPrim()
    return make


def visibility_profile(make_engine, tmp_path, light, name, **settings):
    """Shadowed / unshadowed floor radiance along x (averaged over the rows of z in
    [-1, 1], away from the plate's ends) for x in (0, 2)."""
    rows = []
    for shadow in (True, False):
        p = edge_stage(tmp_path, f"{name}_{shadow}.usda", light, shadow=shadow)
        f = make_engine(p, samples=1, **settings).render(None, camera="/cam", width=W,
                                                         height=W)
        rows.append(f.aovs["color"][W // 4:3 * W // 4, :, :3].mean(axis=2).mean(axis=0))
    ratio = rows[0] / np.maximum(rows[1], 1e-9)
    xs = (np.arange(W) + 0.5) / W * 4.0 - 2.0
    keep = xs > 0.02
    return xs[keep], ratio[keep]


def test_pcss_penumbra_widens_with_the_light_radius(make_engine, tmp_path):
    """Similar triangles: a disc light of radius R casts, behind an edge D_L from it, a
    penumbra of half-width R D_F / D_L at D_F past the edge (perpendicular to the ray; on the
    oblique floor / cos THETA); across it the visible fraction of the light is the disc
    segment beyond the edge's projection, so the 10%-90% width is ten_ninety(disc) times
    that half-width."""
    widths = {}
    for R in (0.3, 0.6):
        xs, vis = visibility_profile(make_engine, tmp_path, spot(R), f"r{R}",
                                     shadow_resolution=2048)
        assert vis[-20:].mean() == pytest.approx(1.0, abs=0.02)     # lit beyond the penumbra
        assert vis[:10].mean() < 0.02                                # umbra next to the plate
        widths[R] = transition_width(vis, xs)
        predicted = ten_ninety(disc_fraction) * R * D_F / D_L / COS_T
        assert widths[R] == pytest.approx(predicted, rel=0.15), (R, widths[R], predicted)
        centre = float(np.interp(0.5, vis, xs))
        assert centre == pytest.approx(EDGE, abs=0.03)
    assert widths[0.6] / widths[0.3] == pytest.approx(2.0, rel=0.1)


def test_point_light_and_pcf_filter_stay_hard(make_engine, tmp_path):
    """treatAsPoint (and --shadowFilter pcf for a big light) keep the hard 2x2 PCF edge:
    its 10%-90% width stays within two map texels at the floor (plus a pixel)."""
    res = 2048
    texel = 2.0 * math.tan(math.radians(50.0) * 1.05) * (D_L + D_F) / res / COS_T
    for light, name, kw in ((spot(0.5, point=True), "pt", {}),
                            (spot(0.5), "pcf", {"shadow_filter": "pcf"})):
        xs, vis = visibility_profile(make_engine, tmp_path, light, name,
                                     shadow_resolution=res, **kw)
        assert transition_width(vis, xs) < 2.0 * texel + 4.0 / W, name


def test_distant_light_penumbra_follows_its_angle(make_engine, tmp_path):
    """A distant light of angular diameter A along the same ray: half-width
    D_F tan(A/2) / cos THETA, disc-segment shaped."""
    angle = 12.0

    def sun(stage):
        s = UsdLux.DistantLight.Define(stage, "/Light")
        s.CreateIntensityAttr(1.0)
        s.CreateNormalizeAttr(True)
        s.CreateAngleAttr(angle)
        return s.GetPrim()

    xs, vis = visibility_profile(make_engine, tmp_path, sun, "sun", shadow_resolution=2048)
    predicted = ten_ninety(disc_fraction) * D_F * math.tan(math.radians(angle / 2)) / COS_T
    assert transition_width(vis, xs) == pytest.approx(predicted, rel=0.15)


def test_rect_light_penumbra_is_linear_across_its_width(make_engine, tmp_path):
    """A rect light of width w across the edge has a box kernel: the visible fraction rises
    linearly over w D_F / D_L / cos THETA, so its 10%-90% width is 0.8 of that."""
    width = 1.2

    def rect(stage):
        r = UsdLux.RectLight.Define(stage, "/Light")
        r.CreateIntensityAttr(20.0)
        r.CreateWidthAttr(width)
        r.CreateHeightAttr(0.4)
        return r.GetPrim()

    xs, vis = visibility_profile(make_engine, tmp_path, rect, "rect", shadow_resolution=2048)
    predicted = 0.8 * width * D_F / D_L / COS_T
    assert transition_width(vis, xs) == pytest.approx(predicted, rel=0.15)


# ------------------------------------------------------------------ ShadowAPI
def test_shadow_distance_falloff_and_colour_follow_the_formula(make_engine, tmp_path):
    """Three plates, each over its own strip of floor, a hard distant light at 45 degrees with
    shadow:distance 2, falloff 1, falloffGamma 2 and a coloured shadow. UsdLux: an occluder
    t away from the receiver (along the ray) casts fully up to distance - falloff, fades as
    ((distance - t) / falloff)^gamma to none at the distance and casts nothing beyond; the
    shadowed part of the light is tinted by shadow:color."""
    rays, D, F, G = (0.7, 1.5, 2.5), 2.0, 1.0, 2.0
    color = np.array([0.2, 0.4, 0.6])
    images = []
    for on in (True, False):
        stage = _stage(tmp_path / f"dist_{on}.usda")
        _quad(stage, "/Floor", -4, 4, -4, 4, 0.0)
        for k, t in enumerate(rays):
            z0 = -1.6 + 1.2 * k
            _quad(stage, f"/Plate{k}", -1.8, -1.0, z0, z0 + 0.8, t / math.sqrt(2.0))
        sun = UsdLux.DistantLight.Define(stage, "/Sun")
        sun.CreateIntensityAttr(1.0)
        sun.CreateNormalizeAttr(True)
        sun.CreateAngleAttr(0.0)
        sun.AddRotateXYZOp().Set(Gf.Vec3f(-90, 0, 45))     # travels along (+x, -y) / sqrt 2
        api = UsdLux.ShadowAPI.Apply(sun.GetPrim())
        api.CreateShadowEnableAttr(on)
        api.CreateShadowColorAttr(Gf.Vec3f(*color))
        api.CreateShadowDistanceAttr(D)
        api.CreateShadowFalloffAttr(F)
        api.CreateShadowFalloffGammaAttr(G)
        _top_camera(stage)
        stage.GetRootLayer().Save()
        f = make_engine(str(tmp_path / f"dist_{on}.usda"), samples=1).render(
            None, camera="/cam", width=W, height=W)
        images.append(f.aovs["color"][..., :3].astype(np.float64))
    shadowed, lit = images
    for k, t in enumerate(rays):
        y = t / math.sqrt(2.0)
        x0, x1 = max(-1.0, -1.8 + y), -1.0 + y          # the shadow's part not under a plate
        zc = -1.6 + 1.2 * k + 0.4
        col, row = int(((x0 + x1) / 2 + 2.0) / 4.0 * W), int((zc + 2.0) / 4.0 * W)
        patch = (slice(row - 8, row + 8), slice(col - 8, col + 8))
        ratio = shadowed[patch].mean(axis=(0, 1)) / lit[patch].mean(axis=(0, 1))
        w = 1.0 if t <= D - F else (0.0 if t > D else ((D - t) / F) ** G)
        expected = 1.0 - w * (1.0 - color)
        assert ratio == pytest.approx(expected, abs=0.03), (t, ratio, expected)


# ------------------------------------------------------------------ acne and contact
def grazing_stage(tmp_path, name, light, shadow):
    """A floor tilted 20 degrees about a skew axis (nothing above it) under a light grazing
    it; camera straight down."""
    stage = _stage(tmp_path / name)
    floor = _quad(stage, "/Floor", -3, 3, -3, 3, 0.0)
    floor.AddRotateXYZOp().Set(Gf.Vec3f(20, 0, 12))
    prim = light(stage)
    UsdLux.ShadowAPI.Apply(prim).CreateShadowEnableAttr(shadow)
    _top_camera(stage)
    stage.GetRootLayer().Save()
    return str(tmp_path / name)


def grazing_sun(angle):
    def make(stage):
        s = UsdLux.DistantLight.Define(stage, "/Light")
        s.CreateIntensityAttr(1.0)
        s.CreateNormalizeAttr(True)
        s.CreateAngleAttr(angle)
        s.AddRotateXYZOp().Set(Gf.Vec3f(-8, 35, 0))      # about 10-20 degrees above the plane
        return s.GetPrim()
    return make


def grazing_spot(radius):
    def make(stage):
        s = UsdLux.SphereLight.Define(stage, "/Light")
        s.CreateIntensityAttr(200.0)
        s.CreateRadiusAttr(radius or 0.05)
        s.CreateTreatAsPointAttr(radius == 0.0)
        s.AddTranslateOp().Set(Gf.Vec3d(-4.5, 0.6, 0.0))
        s.AddRotateXYZOp().Set(Gf.Vec3f(-7.6, -90, 0))   # -Z towards the floor's centre
        UsdLux.ShapingAPI.Apply(s.GetPrim()).CreateShapingConeAngleAttr(40.0)
        return s.GetPrim()
    return make


@pytest.mark.parametrize("light,name", [(grazing_sun(0.0), "sun_hard"),
                                        (grazing_sun(2.0), "sun_soft"),
                                        (grazing_spot(0.0), "spot_hard"),
                                        (grazing_spot(0.3), "spot_soft")])
def test_lit_plane_at_grazing_light_has_no_acne(make_engine, tmp_path, light, name):
    """Nothing occludes the floor, so every lit pixel must keep its unshadowed value: the
    fraction of floor pixels darker than 90% of it stays below 0.5%."""
    images = []
    for shadow in (True, False):
        p = grazing_stage(tmp_path, f"{name}_{shadow}.usda", light, shadow)
        f = make_engine(p, samples=1).render(None, camera="/cam", width=W, height=W)
        images.append(f.aovs["color"][..., :3].mean(axis=2))
    shadowed, lit = images
    floor = lit > 1e-3 * lit.max()
    assert floor.mean() > 0.3                                   # the light reaches the floor
    wrong = (shadowed[floor] < 0.9 * lit[floor]).mean()
    assert wrong < 0.005, wrong


def test_contact_shadow_starts_at_the_caster(make_engine, tmp_path):
    """A unit box standing on the floor under a hard distant light travelling along
    (+x, -y) at 45 degrees: its shadow covers x in [0.5, 1.5] next to it. The lit gap between
    the box and its shadow, and the error of the far edge, stay within two map texels."""
    stage = _stage(tmp_path / "contact.usda")
    _quad(stage, "/Floor", -4, 4, -4, 4, 0.0)
    box = UsdGeom.Cube.Define(stage, "/Box")
    box.GetSizeAttr().Set(1.0)
    box.AddTranslateOp().Set(Gf.Vec3d(0, 0.5, 0))
    sun = UsdLux.DistantLight.Define(stage, "/Sun")
    sun.CreateIntensityAttr(1.0)
    sun.CreateNormalizeAttr(True)
    sun.CreateAngleAttr(0.0)
    sun.AddRotateXYZOp().Set(Gf.Vec3f(-90, 0, 45))
    _top_camera(stage)
    stage.GetRootLayer().Save()
    engine = make_engine(str(tmp_path / "contact.usda"), samples=1, shadow_resolution=1024)
    f = engine.render(None, camera="/cam", width=W, height=W, aovs=("color", "depth"))
    view = engine._plan.views[0]
    texel = 2.0 / view.projection[0, 0] / view.resolution      # world size of a map texel
    c = f.aovs["color"][W // 2 - 20:W // 2 + 20, :, :3].mean(axis=(0, 2))
    depth = f.aovs["depth"].reshape(W, W, -1)[W // 2 - 20:W // 2 + 20, :, 0].mean(axis=0)
    xs = (np.arange(W) + 0.5) / W * 4.0 - 2.0
    floor = depth > 19.5                      # the box top is 1 nearer the camera
    lit = np.median(c[floor & (xs > 1.8)])
    dark = floor & (c < 0.5 * lit) & (xs > 0.5)
    first, last = xs[dark].min(), xs[dark].max()
    px = 4.0 / W
    assert first - 0.5 <= 2.0 * texel + px, (first, texel)
    assert abs(last - 1.5) <= 2.0 * texel + px, (last, texel)
    assert (c[floor & (xs > 0.55) & (xs < 1.45)] < 0.05 * lit).all()


# ------------------------------------------------------------------ area / omni lights
def test_cylinder_and_disk_lights_cast_shadows(make_engine, tmp_path):
    """A box on the floor under a cylinder light (omni map) and, separately, a disk light
    (perspective map): the floor right behind the box, away from the light, is darker than
    with shadow:enable off; the floor far from the box is not."""
    def make(kind):
        def light(stage):
            if kind == "cylinder":
                lt = UsdLux.CylinderLight.Define(stage, "/Light")
                lt.CreateLengthAttr(0.6)
                lt.CreateRadiusAttr(0.05)
            else:
                lt = UsdLux.DiskLight.Define(stage, "/Light")
                lt.CreateRadiusAttr(0.2)
            lt.CreateIntensityAttr(30.0)
            xf = UsdGeom.Xformable(lt.GetPrim())
            xf.AddTranslateOp().Set(Gf.Vec3d(-1.0, 3.0, 0))
            xf.AddRotateXOp().Set(-90.0)
            return lt.GetPrim()
        return light

    for kind in ("cylinder", "disk"):
        values = []
        for shadow in (True, False):
            stage = _stage(tmp_path / f"{kind}_{shadow}.usda")
            _quad(stage, "/Floor", -4, 4, -4, 4, 0.0)
            box = UsdGeom.Cube.Define(stage, "/Box")
            box.GetSizeAttr().Set(0.6)
            box.AddTranslateOp().Set(Gf.Vec3d(0.3, 0.3, 0))
            prim = make(kind)(stage)
            UsdLux.ShadowAPI.Apply(prim).CreateShadowEnableAttr(shadow)
            _top_camera(stage)
            stage.GetRootLayer().Save()
            engine = make_engine(str(tmp_path / f"{kind}_{shadow}.usda"), samples=1)
            f = engine.render(None, camera="/cam", width=W, height=W)
            assert f.rebuilt["shadow_maps"] == (1 if shadow else 0)
            assert not [w for w in engine.warnings if "shadow" in w]
            c = f.aovs["color"][..., :3].mean(axis=2)
            # The box (x 0..0.6, top 0.6) from a light at x = -1, height 3: its shadow on the
            # floor reaches x = 0.6 + 1.6 * 0.6 / 2.4 = 1.0.
            behind = c[W // 2 - 5:W // 2 + 5, int((0.8 + 2) / 4 * W)].mean()
            away = c[W // 2 - 5:W // 2 + 5, int((-1.5 + 2) / 4 * W)].mean()
            values.append((behind, away))
        (b_on, a_on), (b_off, a_off) = values
        assert b_on < 0.3 * b_off, kind
        assert a_on == pytest.approx(a_off, rel=0.02), kind


# ------------------------------------------------------------------ atlas, cap, fitting
def _request(path, record, kind="spot", pos=(0.0, 3.0, 0.0)):
    from hdfx.passes.shadow_maps import ShadowRequest

    rot = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])     # -Z looks down
    return ShadowRequest(path, record, kind, np.array(pos, float), rot, 30.0, (0.1, 0.1), 0,
                         (0.0, 0.0, 0.0), -1.0, -1.0, 1.0)


def test_atlas_rectangles_never_overlap_and_the_cap_names_the_rest():
    """68 shadow casters (some omni): 64 get maps whose rectangles lie inside the atlas and
    are pairwise disjoint; one warning names the 4 that light without shadows."""
    from hdfx.passes.shadow_maps import MAX_SHADOWED_LIGHTS, plan_shadows

    bounds = np.array([[-5.0, 0.0, -5.0], [5.0, 4.0, 5.0]])
    from hdfx.passes.lighting import shadow_record

    records = [shadow_record("sphere", i) for i in range(60)] + \
        [shadow_record("rect", i) for i in range(8)]
    reqs = [_request(f"/L{i}", records[i], "omni" if i % 5 == 0 else "spot",
                     (0.15 * i - 5.0, 3.0, 0.0)) for i in range(68)]
    plan = plan_shadows(reqs, bounds, [], 640, 480, resolution=1024)
    assert len(plan.views) == MAX_SHADOWED_LIGHTS == 64
    assert len(plan.unshadowed) == 1
    named = {p for p in (r.path for r in reqs) if p + "," in plan.unshadowed[0] + ","}
    assert len(named) == 4 and not named & {v.light for v in plan.views}
    rects = np.array([v.rect for v in plan.views])
    assert (rects[:, :2] >= 0).all() and (rects[:, :2] + rects[:, 2:] <= plan.atlas_size).all()
    for i in range(len(rects)):
        for j in range(i + 1, len(rects)):
            a, b = rects[i], rects[j]
            overlap = (a[0] < b[0] + b[2] and b[0] < a[0] + a[2] and a[1] < b[1] + b[3]
                       and b[1] < a[1] + a[3])
            assert not overlap, (a, b)
    # Omni maps are 3 x 2 faces of their resolution.
    omni = [v for v in plan.views if v.faces]
    assert omni and all(v.rect[2] == 3 * v.resolution and v.rect[3] == 2 * v.resolution
                        for v in omni)


def test_automatic_resolution_follows_screen_area_and_can_be_overridden(make_engine,
                                                                         tmp_path):
    """A spot whose cone footprint fills the image gets a larger map than one whose footprint
    is a small patch of it; RenderSettings.shadow_resolution sets every map exactly."""
    stage = _stage(tmp_path / "res.usda")
    _quad(stage, "/Floor", -20, 20, -20, 20, 0.0)
    for name, x, cone in (("Wide", 0.0, 60.0), ("Narrow", 1.5, 3.0)):
        s = UsdLux.SphereLight.Define(stage, f"/{name}")
        s.CreateIntensityAttr(10.0)
        s.AddTranslateOp().Set(Gf.Vec3d(x, 3, 0))
        s.AddRotateXOp().Set(-90.0)
        UsdLux.ShapingAPI.Apply(s.GetPrim()).CreateShapingConeAngleAttr(cone)
    _top_camera(stage)
    stage.GetRootLayer().Save()
    f = make_engine(str(tmp_path / "res.usda"), samples=1).render(None, camera="/cam",
                                                                  width=W, height=W)
    res = {e["light"]: e["resolution"] for e in f.shadows}
    assert res["/Wide"] >= 4 * res["/Narrow"]
    f = make_engine(str(tmp_path / "res.usda"), samples=1, shadow_resolution=300).render(
        None, camera="/cam", width=W, height=W)
    assert {e["resolution"] for e in f.shadows} == {300}
    assert all(e["rendered"] and e["ms"] > 0 for e in f.shadows)


def test_distant_map_fits_the_range_frusta_and_refits_only_when_needed(make_engine,
                                                                        tmp_path):
    """A 200 x 200 floor with a box, a camera moving over a 6-unit patch: the distant map is
    fitted once for the whole range (one refit, one render), its texels are far finer than a
    scene-bounds fit's (200 / resolution) and the box's shadow still lands."""
    stage = _stage(tmp_path / "fit.usda")
    _quad(stage, "/Floor", -100, 100, -100, 100, 0.0)
    box = UsdGeom.Cube.Define(stage, "/Box")
    box.GetSizeAttr().Set(1.0)
    box.AddTranslateOp().Set(Gf.Vec3d(0, 1.0, 0))
    sun = UsdLux.DistantLight.Define(stage, "/Sun")
    sun.CreateIntensityAttr(1.0)
    sun.CreateNormalizeAttr(True)
    sun.CreateAngleAttr(0.0)
    sun.AddRotateXYZOp().Set(Gf.Vec3f(-90, 0, 45))
    cam = _top_camera(stage, half=3.0)
    op = cam.GetPrim().GetAttribute("xformOp:translate")
    for t, x in ((1, 0.0), (2, 0.5), (3, 1.0)):
        op.Set(Gf.Vec3d(x, 20, 0), Usd.TimeCode(t))
    stage.GetRootLayer().Save()
    engine = make_engine(str(tmp_path / "fit.usda"), samples=1)
    engine.prepare_range([1, 2, 3], camera="/cam", width=W, height=W)
    frames = [engine.render(t, camera="/cam", width=W, height=W) for t in (1, 2, 3)]
    assert sum(f.counters.get("shadow_refits", 0) for f in frames) == 1
    assert [f.rebuilt["shadow_maps"] for f in frames] == [1, 0, 0]
    view = engine._plan.views[0]
    texel = 2.0 / view.projection[0, 0] / view.resolution
    assert texel < 0.1 * 200.0 / view.resolution
    # Shadow of the box top (y 0.5..1.5) lands on x in [0.5, 2.0] at frame 1 (camera x = 0).
    c = frames[0].aovs["color"][W // 2, :, :3].mean(axis=1)
    xs = (np.arange(W) + 0.5) / W * 6.0 - 3.0
    assert c[np.argmin(np.abs(xs - 1.2))] < 0.1 * c[np.argmin(np.abs(xs - 2.5))]
