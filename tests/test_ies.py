"""ShapingAPI IES profiles: the LM-63 parser (materials/ies.py) on hand-written profiles, the
GL falloff of an IES-shaped sphere light on a plane against the numpy twin
(materials/lights.py ies_factor_table), angleScale narrowing and widening the beam as
UsdLux defines it, normalize, and a bad file warned once with the light still lit. Rect,
disk and cylinder lights with a profile written here: the GL result against the twin and
the profile's own candela values (from the light's centre), angleScale and normalize, a
bounded cylinder cut by the plane, separate table bands for a sphere and a rect light in one
frame, and the reference renderer agreeing with the GL result within its Monte Carlo error."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

from hdfx.materials import ies
from hdfx.materials.lights import (disk_light_irradiance, ies_angle, ies_factor,
                                   ies_factor_table, ies_table, rect_light_irradiance,
                                   sphere_light)

DOWNLIGHT = Path(__file__).resolve().parents[1] / "usd_scenes" / "tests" / "downlight.ies"
# The shipped profile: theta 0..90 every 10 degrees, multiplier 2, ballast 1.
DOWN_CD = 2.0 * np.array([500, 490, 450, 375, 250, 125, 50, 15, 2.5, 0.0])

QUADRANT = """IESNA:LM-63-1995
[TEST] quadrant symmetric, hand-written
TILT=NONE
1 1000 1.5 3 3 1 1 0 0 0
0.5 1 10
0 45 90
0 45 90
100 80 40
200 160 80
300 240 120
"""


def test_parser_reads_the_shipped_downlight():
    p = ies.load(str(DOWNLIGHT))
    np.testing.assert_allclose(p.vertical, np.arange(0, 91, 10))
    np.testing.assert_allclose(p.horizontal, [0, 360])           # rotationally symmetric
    for phi in (0.0, 1.0, 4.0):
        np.testing.assert_allclose(p.candela_at(np.radians(p.vertical), phi), DOWN_CD)
    # Bilinear between samples, 0 beyond the profile's vertical range (above the horizon).
    assert p.candela_at(math.radians(35.0), 0.0) == pytest.approx((DOWN_CD[3] + DOWN_CD[4]) / 2)
    assert p.candela_at(math.radians(120.0), 0.0) == 0.0
    assert p.hemisphere


def test_parser_expands_quadrant_symmetry():
    p = ies.parse(QUADRANT, "quadrant.ies")
    k = 1.5 * 0.5                                       # candela multiplier x ballast factor
    np.testing.assert_allclose(p.horizontal, [0, 45, 90, 135, 180, 225, 270, 315, 360])
    t = np.radians([0.0, 45.0, 90.0])
    np.testing.assert_allclose(p.candela_at(t, 0.0), k * np.array([100, 80, 40]))
    np.testing.assert_allclose(p.candela_at(t, math.radians(90)), k * np.array([300, 240, 120]))
    # Mirror images in every quadrant: phi, 180 - phi, 180 + phi, 360 - phi.
    for phi in (20.0, 60.0):
        ref = p.candela_at(t, math.radians(phi))
        for other in (180 - phi, 180 + phi, 360 - phi):
            np.testing.assert_allclose(p.candela_at(t, math.radians(other)), ref)
    # Halfway between 0 and 45 degrees: the mean of the two planes.
    assert p.candela_at(0.0, math.radians(22.5)) == pytest.approx(k * 150)


def test_parser_bilateral_90_270_and_errors(tmp_path):
    text = QUADRANT.replace("0 45 90\n100", "90 180 270\n100")
    p = ies.parse(text, "b.ies")                       # symmetric about the 90-270 plane
    k = 0.75
    assert p.candela_at(0.0, math.radians(90)) == pytest.approx(k * 100)
    assert p.candela_at(0.0, math.radians(180)) == pytest.approx(k * 200)
    assert p.candela_at(0.0, 0.0) == pytest.approx(k * 200)       # I(phi) = I(180 - phi)
    assert p.candela_at(0.0, math.radians(300)) == pytest.approx(
        p.candela_at(0.0, math.radians(240)))
    with pytest.raises(ies.IESError, match="TILT=INCLUDE"):
        ies.parse(QUADRANT.replace("TILT=NONE", "TILT=INCLUDE"), "t.ies")
    with pytest.raises(ies.IESError, match="candela values"):
        ies.parse(QUADRANT.rsplit("\n", 2)[0], "short.ies")
    with pytest.raises(ies.IESError, match="type B"):
        ies.parse(QUADRANT.replace("3 3 1 1", "3 3 2 1"), "b.ies")
    with pytest.raises(ies.IESError, match="nowhere.ies"):
        ies.load(str(tmp_path / "nowhere.ies"))


def test_mean_intensity_and_table():
    uniform = ies.parse(QUADRANT.replace("100 80 40\n200 160 80\n300 240 120",
                                         "8 8 8\n8 8 8\n8 8 8"), "u.ies")
    assert uniform.mean_intensity() == pytest.approx(6.0, rel=1e-3)   # 8 x 0.75, hemisphere
    p = ies.load(str(DOWNLIGHT))
    # Hemisphere mean by the trapezoid rule on a fine grid of the piecewise-linear profile.
    th = np.radians(np.linspace(0, 90, 9001))
    f = np.interp(np.degrees(th), np.arange(0, 91, 10), DOWN_CD) * np.sin(th)
    mean = 2 * np.pi * np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(th)) / (2 * np.pi)
    assert p.mean_intensity() == pytest.approx(mean, rel=1e-3)
    # The GL table reproduces the profile between its nodes within the resampling error.
    t = ies_table(p, False)
    theta = np.radians(np.linspace(0, 90, 181))
    from hdfx.materials.lights import ies_table_lookup

    np.testing.assert_allclose(ies_table_lookup(t, theta, 0.3), p.candela_at(theta, 0.3),
                               atol=0.01 * DOWN_CD.max())
    # ... and so does the twin through the table against the twin on the file's samples.
    m = np.eye(4)
    m[:3, 3] = (0, 0, 2.0)
    pts = np.stack([np.linspace(-3, 3, 50), np.zeros(50), np.zeros(50)], axis=-1)
    for s in (0.0, 0.7):
        np.testing.assert_allclose(ies_factor_table(ies_table(p, True), m, pts, s),
                                   ies_factor(p, m, pts, s, True), rtol=0.0, atol=0.01 * 2.5)


def test_angle_scale_follows_usdlux():
    t = np.radians([0.0, 30.0, 90.0, 150.0])
    np.testing.assert_allclose(ies_angle(t, 0.0), t)
    np.testing.assert_allclose(ies_angle(t, 2.0), t / 2)
    np.testing.assert_allclose(ies_angle(t, 0.5), np.minimum(t * 2, np.pi))
    np.testing.assert_allclose(ies_angle(t, -0.5), np.clip((t - np.pi) / 0.5 + np.pi, 0, np.pi))


# ------------------------------------------------------------------------------- GL

HEIGHT = 2.0
INTENSITY = 1e4


def plane_stage(path) -> Usd.Stage:
    """A white Lambert plane (z = 0, 10 x 10) seen from above by an orthographic camera
    /cam (10 units over the image); the caller adds the lights and saves."""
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
    sh.CreateInput("specularColor", Sdf.ValueTypeNames.Color3f).Set((0, 0, 0))
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(m.GetPrim()).Bind(mat)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(100.0)
    cam.CreateVerticalApertureAttr(100.0)
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 10))
    return stage


def apply_ies(light, ies_file=None, angle_scale=None, normalize=None) -> None:
    if ies_file is None:
        return
    shaping = UsdLux.ShapingAPI.Apply(light.GetPrim())
    shaping.CreateShapingIesFileAttr(Sdf.AssetPath(str(ies_file)))
    if angle_scale is not None:
        shaping.CreateShapingIesAngleScaleAttr(angle_scale)
    if normalize is not None:
        shaping.CreateShapingIesNormalizeAttr(normalize)


def ies_stage(tmp_path, name, ies_file=None, angle_scale=None, normalize=None,
              rotate_z=0.0) -> str:
    """plane_stage (80 px) lit by a point-like sphere light HEIGHT above the origin, aimed
    down (its -Z), with an IES profile."""
    p = tmp_path / name
    stage = plane_stage(p)
    light = UsdLux.SphereLight.Define(stage, "/Lamp")
    light.CreateIntensityAttr(INTENSITY)
    light.CreateRadiusAttr(0.01)
    light.CreateTreatAsPointAttr(True)
    UsdLux.ShadowAPI.Apply(light.GetPrim()).CreateShadowEnableAttr(False)
    light.AddTranslateOp().Set(Gf.Vec3d(0, 0, HEIGHT))
    light.AddRotateZOp().Set(rotate_z)
    apply_ies(light, ies_file, angle_scale, normalize)
    stage.GetRootLayer().Save()
    return str(p)


def pixel_points(n=80) -> np.ndarray:
    c = (np.arange(n) + 0.5) / n * 10.0 - 5.0
    X, Y = np.meshgrid(c, -c)                 # row 0 at the top: +Y
    return np.stack([X, Y, np.zeros_like(X)], axis=-1)


def light_matrix(rotate_z=0.0) -> np.ndarray:
    a = math.radians(rotate_z)
    m = np.eye(4)
    m[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    m[:3, 3] = (0, 0, HEIGHT)
    return m


def numpy_image(profile, angle_scale=0.0, normalize=False, rotate_z=0.0) -> np.ndarray:
    m = light_matrix(rotate_z)
    pts = pixel_points()
    s = sphere_light(INTENSITY, 0.0, (1, 1, 1), 0.01, False, True, m, pts, (0.0, 0.0, 1.0))
    factor = ies_factor_table(ies_table(profile, normalize), m, pts, angle_scale)
    return s.irradiance[..., 0] / math.pi * factor


def gl_image(make_engine, path) -> tuple[np.ndarray, object]:
    e = make_engine(path, samples=1, color_target="f4")
    f = e.render(None, camera="/cam", width=80, height=80)
    return f.aovs["color"][..., 0], e


@pytest.mark.parametrize("normalize", [False, True])
def test_gl_falloff_matches_the_numpy_twin(make_engine, tmp_path, normalize):
    path = ies_stage(tmp_path, f"n{normalize}.usda", DOWNLIGHT, normalize=normalize)
    got, e = gl_image(make_engine, path)
    want = numpy_image(ies.load(str(DOWNLIGHT)), normalize=normalize)
    assert want.max() > 1e-4
    np.testing.assert_allclose(got, want, rtol=0.01, atol=1e-3 * want.max())
    assert any(("HAS_IES", True) in k.defines for k in e.registry.programs)
    # The beam: bright under the lamp, nothing past 90 degrees of the profile's range.
    assert got[40, 40] > 20 * got[40, 75]


def test_gl_quadrant_profile_follows_the_light_frame(make_engine, tmp_path):
    """phi follows the light's +X: rotating the light about Z rotates the pattern."""
    f = tmp_path / "quadrant.ies"
    f.write_text(QUADRANT)
    profile = ies.load(str(f))
    for rz in (0.0, 30.0):
        path = ies_stage(tmp_path, f"q{rz}.usda", f, rotate_z=rz)
        got, _ = gl_image(make_engine, path)
        want = numpy_image(profile, rotate_z=rz)
        np.testing.assert_allclose(got, want, rtol=0.01, atol=1e-3 * want.max())
    # Along the light's X (phi 0) dimmer than along its Y (phi 90): 100 vs 300 on axis.
    assert want[40, 60] < want[20, 40]


def half_max_angle(img: np.ndarray) -> float:
    """The off-axis angle (degrees) where the profile seen on the plane falls to half its
    on-axis value: the image divided by the point light's cos^3 / h^2 geometry."""
    x = (np.arange(40, 80) + 0.5) / 80 * 10.0 - 5.0          # the centre row, x >= 0
    theta = np.degrees(np.arctan(x / HEIGHT))
    geometry = np.cos(np.radians(theta)) ** 3
    profile = img[39:41, 40:80].mean(axis=0) / geometry
    profile = profile / profile[0]
    k = int(np.argmax(profile < 0.5))
    return float(np.interp(0.5, [profile[k], profile[k - 1]], [theta[k], theta[k - 1]]))


def test_angle_scale_narrows_and_widens_the_beam(make_engine, tmp_path):
    widths = {}
    for s in (0.5, 1.0, 1.5):
        got, _ = gl_image(make_engine, ies_stage(tmp_path, f"s{s}.usda", DOWNLIGHT,
                                                 angle_scale=s))
        want = numpy_image(ies.load(str(DOWNLIGHT)), angle_scale=s)
        np.testing.assert_allclose(got, want, rtol=0.01, atol=1e-3 * want.max())
        widths[s] = half_max_angle(got)
    # The profile halves at 40 degrees (500 -> 250 candela); angleScale s moves that to
    # 40 s (UsdLux: theta_ies = theta / s). Pixel-row sampling: within a degree.
    for s, w in widths.items():
        assert w == pytest.approx(40.0 * s, abs=1.0), widths
    assert widths[0.5] < widths[1.0] < widths[1.5]


def test_bad_ies_file_warns_once_and_the_light_still_shines(make_engine, tmp_path):
    bad = tmp_path / "broken.ies"
    bad.write_text("IESNA:LM-63-2002\nTILT=NONE\n1 2 3\n")
    plain, _ = gl_image(make_engine, ies_stage(tmp_path, "plain.usda"))
    for f in (bad, tmp_path / "missing.ies"):
        path = ies_stage(tmp_path, f"bad_{f.stem}.usda", f)
        e = make_engine(path, samples=1, color_target="f4")
        got = e.render(None, camera="/cam", width=80, height=80).aovs["color"][..., 0]
        e.render(None, camera="/cam", width=80, height=80)
        said = [w for w in e.warnings if "IES" in w]
        assert len(said) == 1 and "/Lamp" in said[0] and f.name in said[0], said
        np.testing.assert_array_equal(got, plain)
        assert not any(("HAS_IES", True) in k.defines for k in e.registry.programs)


# ------------------------------------------------------------------------ area lights
# Rect, disk and cylinder lights take the profile in the direction from their centre to the
# shading point (the Karma / RenderMan preview approximation): the irradiance with the
# profile is the plain area light's irradiance times the candela value in that direction.

AREA_IES = """IESNA:LM-63-2002
[TEST] hand-written, quadrant symmetric, two planes
TILT=NONE
1 1000 1 4 2 1 1 0 0 0
1 1 10
0 30 60 90
0 90
400 300 100 0
400 200 50 0
"""
AREA_THETA = np.array([0.0, 30.0, 60.0, 90.0])
AREA_CD = {0: np.array([400.0, 300.0, 100.0, 0.0]), 90: np.array([400.0, 200.0, 50.0, 0.0])}
AREA_L = 0.01
AREA_ROTATE_Z = 30.0


def area_candela(theta_deg, phi_deg) -> np.ndarray:
    """AREA_IES written out: piecewise linear in theta on each plane (0 beyond 90 degrees),
    linear in phi between the 0 and 90 degree planes, mirrored into every quadrant."""
    theta_deg, phi_deg = np.broadcast_arrays(np.asarray(theta_deg, float),
                                             np.asarray(phi_deg, float))
    q = np.mod(phi_deg, 180.0)
    w = np.where(q <= 90.0, q, 180.0 - q) / 90.0
    c0 = np.interp(theta_deg, AREA_THETA, AREA_CD[0], right=0.0)
    c90 = np.interp(theta_deg, AREA_THETA, AREA_CD[90], right=0.0)
    return np.where(theta_deg <= 90.0, (1 - w) * c0 + w * c90, 0.0)


def area_mean_candela() -> float:
    """The profile's mean over its hemisphere, in closed form: the phi weight averages 1/2,
    and each plane's piecewise-linear I(theta) integrates against sin(theta) exactly."""
    def plane(cd):
        # On [a, b] I = c + s x; its antiderivative against sin x: -c cos x + s (sin x - x cos x).
        total = 0.0
        t = np.radians(AREA_THETA)
        for a, b, ca, cb in zip(t[:-1], t[1:], cd[:-1], cd[1:], strict=True):
            s = (cb - ca) / (b - a)
            c = ca - s * a
            for x, sign in ((b, 1.0), (a, -1.0)):
                total += sign * (-c * math.cos(x) + s * (math.sin(x) - x * math.cos(x)))
        return total
    return 0.5 * (plane(AREA_CD[0]) + plane(AREA_CD[90]))


def area_angles(points, centre=(0.0, 0.0, HEIGHT), rotate_z=AREA_ROTATE_Z):
    """(theta, phi) in degrees of the direction from the light's centre to ``points`` in a
    light frame turned by ``rotate_z`` about Z (theta from -Z, phi from +X towards +Y)."""
    d = np.asarray(points, float) - np.asarray(centre, float)
    a = math.radians(rotate_z)
    x = d[..., 0] * math.cos(a) + d[..., 1] * math.sin(a)
    y = -d[..., 0] * math.sin(a) + d[..., 1] * math.cos(a)
    r = np.linalg.norm(d, axis=-1)
    return np.degrees(np.arccos(-d[..., 2] / r)), np.degrees(np.arctan2(y, x))


def area_stage(tmp_path, name, kind, ies_file=None, angle_scale=None, normalize=None,
               centre=(0.0, 0.0, HEIGHT), sphere_ies=None) -> str:
    """plane_stage lit by a rect (1 x 0.5), disk (radius 0.3) or cylinder (length 2, radius
    0.2) light at ``centre``, turned AREA_ROTATE_Z about Z and otherwise unrotated (rect and
    disk emit along -Z, down); optionally also the point-like IES sphere light of
    ies_stage with profile ``sphere_ies``."""
    p = tmp_path / name
    stage = plane_stage(p)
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
    light.CreateIntensityAttr(AREA_L)
    UsdLux.ShadowAPI.Apply(light.GetPrim()).CreateShadowEnableAttr(False)
    light.AddTranslateOp().Set(Gf.Vec3d(*centre))
    light.AddRotateZOp().Set(AREA_ROTATE_Z)
    apply_ies(light, ies_file, angle_scale, normalize)
    if sphere_ies is not None:
        lamp = UsdLux.SphereLight.Define(stage, "/Lamp")
        lamp.CreateIntensityAttr(INTENSITY * 6e-4)      # as bright as the area light
        lamp.CreateRadiusAttr(0.01)
        lamp.CreateTreatAsPointAttr(True)
        UsdLux.ShadowAPI.Apply(lamp.GetPrim()).CreateShadowEnableAttr(False)
        lamp.AddTranslateOp().Set(Gf.Vec3d(2.0, 0.0, HEIGHT))
        apply_ies(lamp, sphere_ies)
    stage.GetRootLayer().Save()
    return str(p)


def area_matrix(centre=(0.0, 0.0, HEIGHT)) -> np.ndarray:
    m = light_matrix(AREA_ROTATE_Z)
    m[:3, 3] = centre
    return m


@pytest.fixture
def area_profile(tmp_path):
    f = tmp_path / "area.ies"
    f.write_text(AREA_IES)
    return f, ies.load(str(f))


def pixel_of(x, y, n=80) -> tuple[int, int]:
    """(row, col) of the pixel whose centre is nearest to world (x, y) (pixel_points)."""
    return round((5.0 - y) / 10.0 * n - 0.5), round((x + 5.0) / 10.0 * n - 0.5)


@pytest.mark.parametrize("kind", ["rect", "disk"])
def test_area_light_ies_follows_the_profile(make_engine, tmp_path, area_profile, kind):
    f, profile = area_profile
    got, e = gl_image(make_engine, area_stage(tmp_path, f"{kind}.usda", kind, f))
    plain, _ = gl_image(make_engine, area_stage(tmp_path, f"{kind}_plain.usda", kind))
    assert any(("HAS_IES", True) in k.defines for k in e.registry.programs)
    assert not [w for w in e.warnings if "IES" in w]
    pts = pixel_points()
    m = area_matrix()
    # The whole image: the plain light times the twin's factor through the GL table.
    factor = ies_factor_table(ies_table(profile, False), m, pts)
    np.testing.assert_allclose(got, plain * factor, rtol=0.01, atol=1e-3 * got.max())
    # The plain light is the numpy form factor (sampled pixels), so the chain is the twin's.
    half_u = m[:3, 0] * (0.5 if kind == "rect" else 0.3)
    half_v = m[:3, 1] * (0.25 if kind == "rect" else 0.3)
    twin = rect_light_irradiance if kind == "rect" else disk_light_irradiance
    theta, phi = area_angles(pts)
    for row, col in ((40, 40), (30, 47), (52, 25), (40, 60)):
        e_plain = twin(AREA_L, m[:3, 3], half_u, half_v, (0, 0, -1), pts[row, col], (0, 0, 1))
        want = e_plain / math.pi * area_candela(theta[row, col], phi[row, col])
        assert got[row, col] == pytest.approx(want, rel=0.03, abs=1e-4 * float(got.max()))
    # Ratios between points: the analytic candela ratio of the written profile (the plain
    # light's own falloff divided out). Along the world's +Y the light frame's phi is 60
    # degrees (nearer the dimmer 90-degree plane), along -X 150 (nearer the 0 plane, by the
    # quadrant symmetry): the same theta, different candela values.
    a = pixel_of(0.0, 0.0)
    for x, y in ((0.0, 2.0), (-2.0, 0.0), (1.2, 1.2)):
        b = pixel_of(x, y)
        ratio = (got[b] / got[a]) / (plain[b] / plain[a])
        want = area_candela(theta[b], phi[b]) / area_candela(theta[a], phi[a])
        assert ratio == pytest.approx(want, rel=0.03), (x, y)
    t1, p1 = theta[pixel_of(0.0, 2.0)], phi[pixel_of(0.0, 2.0)]
    t2, p2 = theta[pixel_of(-2.0, 0.0)], phi[pixel_of(-2.0, 0.0)]
    assert abs(t1 - t2) < 1.0 and area_candela(t2, p2) > 1.1 * area_candela(t1, p1)


def test_area_light_angle_scale_and_normalize(make_engine, tmp_path, area_profile):
    f, profile = area_profile
    plain, _ = gl_image(make_engine, area_stage(tmp_path, "plain.usda", "rect"))
    raw, _ = gl_image(make_engine, area_stage(tmp_path, "raw.usda", "rect", f))
    pts = pixel_points()
    theta, phi = area_angles(pts)
    lit = plain > 1e-3 * plain.max()
    # normalize divides by the profile's mean candela over its hemisphere (closed form).
    mean = area_mean_candela()
    assert profile.mean_intensity() == pytest.approx(mean, rel=1e-3)
    norm, _ = gl_image(make_engine, area_stage(tmp_path, "norm.usda", "rect", f,
                                               normalize=True))
    on = lit & (raw > 1e-3 * raw.max())
    np.testing.assert_allclose(norm[on] / raw[on], 1.0 / mean, rtol=2e-3)
    # angleScale s: the profile's theta = theta / s (UsdLux), so 0.5 halves the beam.
    scaled = {}
    for s in (0.5, 2.0):
        got, _ = gl_image(make_engine, area_stage(tmp_path, f"s{s}.usda", "rect", f,
                                                  angle_scale=s))
        scaled[s] = got
        factor = ies_factor_table(ies_table(profile, False), area_matrix(), pts, s)
        np.testing.assert_allclose(got, plain * factor, rtol=0.01, atol=1e-3 * got.max())
        for x, y in ((0.5, 0.5), (0.0, 1.5), (-1.0, -1.7)):
            b = pixel_of(x, y)
            want = area_candela(min(theta[b] / s, 180.0), phi[b])
            assert got[b] / plain[b] == pytest.approx(want, rel=0.03, abs=2.0), (s, x, y)
    # 46 degrees off the axis (phi 240) the raw profile gives ~145 cd; with angleScale 0.5 it
    # reads the profile at 92 degrees (nothing), with 2 at 23 degrees (~270 cd).
    b = pixel_of(0.0, -HEIGHT)
    assert raw[b] / plain[b] > 100.0
    assert scaled[0.5][b] / plain[b] < 0.1 * raw[b] / plain[b]
    assert scaled[2.0][b] / plain[b] > 1.5 * raw[b] / plain[b]


def test_cylinder_light_ies_is_finite_and_bounded(make_engine, tmp_path, area_profile):
    """A cylinder light 0.1 above the plane (its radius 0.2: the plane cuts the tube, and
    points near its axis are inside the emitter): every value finite, at most L x the
    profile's peak (a Lambert white's radiance under a hemisphere of radiance L x cd), the
    inside points exactly L x the candela value towards them."""
    f, profile = area_profile
    centre = (0.0, 0.0, 0.1)
    got, _ = gl_image(make_engine, area_stage(tmp_path, "cyl.usda", "cylinder", f,
                                              centre=centre))
    plain, _ = gl_image(make_engine, area_stage(tmp_path, "cyl_plain.usda", "cylinder",
                                                centre=centre))
    assert np.all(np.isfinite(got)) and got.min() >= 0.0
    assert got.max() <= AREA_L * 400.0 * 1.001
    assert got.max() > 0.1 * AREA_L * 400.0
    pts = pixel_points()
    factor = ies_factor_table(ies_table(profile, False), area_matrix(centre), pts)
    np.testing.assert_allclose(got, plain * factor, rtol=0.01, atol=1e-3 * got.max())
    theta, phi = area_angles(pts, centre)
    row, col = pixel_of(0.0, 0.0)       # 0.09 from the axis, inside the tube
    assert plain[row, col] == pytest.approx(AREA_L, rel=1e-3)
    assert got[row, col] == pytest.approx(AREA_L * area_candela(theta[row, col],
                                                                phi[row, col]), rel=0.03)


def test_sphere_and_area_lights_take_their_own_bands(make_engine, tmp_path, area_profile):
    """The shipped downlight on the sphere and the written profile on the rect, in one
    frame: the sum of the two lights alone (each checked above against its own profile)."""
    f, _ = area_profile
    both, _ = gl_image(make_engine, area_stage(tmp_path, "both.usda", "rect", f,
                                               sphere_ies=DOWNLIGHT))
    rect, _ = gl_image(make_engine, area_stage(tmp_path, "rect_only.usda", "rect", f))
    stage = Usd.Stage.Open(area_stage(tmp_path, "lamp_only.usda", "rect", f,
                                      sphere_ies=DOWNLIGHT))
    stage.RemovePrim("/Area")
    stage.GetRootLayer().Save()
    lamp, _ = gl_image(make_engine, stage.GetRootLayer().realPath)
    assert rect.max() > 0.1 * both.max() and lamp.max() > 0.1 * both.max()
    np.testing.assert_allclose(both, rect + lamp, rtol=1e-4, atol=1e-6 * both.max())


ASYMMETRIC_IES = """IESNA:LM-63-2002
[TEST] hand-written, no horizontal symmetry
TILT=NONE
1 1000 1 3 5 1 1 0 0 0
1 1 10
0 45 90
0 90 180 270 360
400 300 0
400 100 0
400 200 0
400 50 0
400 300 0
"""


def test_mirrored_area_light_keeps_its_frame(make_engine, tmp_path):
    """A disk light scaled by -1 along X (a mirrored frame: its +X is the world's -X, +Y
    stays): a profile without symmetry follows the mirrored axes, as the twin's frame."""
    f = tmp_path / "asym.ies"
    f.write_text(ASYMMETRIC_IES)
    profile = ies.load(str(f))
    images = {}
    for sx in (1.0, -1.0):
        path = area_stage(tmp_path, f"m{sx}.usda", "disk", f)
        stage = Usd.Stage.Open(path)
        UsdGeom.Xformable(stage.GetPrimAtPath("/Area")).AddScaleOp().Set(Gf.Vec3f(sx, 1, 1))
        stage.GetRootLayer().Save()
        got, _ = gl_image(make_engine, path)
        plain_path = area_stage(tmp_path, f"mp{sx}.usda", "disk")
        plain, _ = gl_image(make_engine, plain_path)
        m = area_matrix()
        m[:3, 0] *= sx
        factor = ies_factor_table(ies_table(profile, False), m, pixel_points())
        np.testing.assert_allclose(got, plain * factor, rtol=0.01, atol=1e-3 * got.max())
        images[sx] = got
    # The pattern is mirrored about the light's Y axis: world +X' (phi 0 unmirrored, 300 cd
    # at 45 degrees) becomes phi 180 (200 cd).
    a = math.radians(AREA_ROTATE_Z)
    b = pixel_of(HEIGHT * math.cos(a), HEIGHT * math.sin(a))
    assert images[-1.0][b] / images[1.0][b] == pytest.approx(200.0 / 300.0, rel=0.05)


def test_area_light_bad_ies_file_warns_once(make_engine, tmp_path):
    plain, _ = gl_image(make_engine, area_stage(tmp_path, "plain.usda", "disk"))
    path = area_stage(tmp_path, "bad.usda", "disk", tmp_path / "missing.ies")
    e = make_engine(path, samples=1, color_target="f4")
    got = e.render(None, camera="/cam", width=80, height=80).aovs["color"][..., 0]
    e.render(None, camera="/cam", width=80, height=80)
    said = [w for w in e.warnings if "IES" in w]
    assert len(said) == 1 and "/Area" in said[0] and "missing.ies" in said[0], said
    np.testing.assert_array_equal(got, plain)


def test_reference_agrees_with_gl_for_an_ies_rect_light(make_engine, tmp_path, area_profile):
    """The reference renderer (delegate/reference: the full-resolution profile from the
    light's centre, the rect sampled by area) against the GL result on the same stage: a
    z-test on the mean residual over the lit pixels, and the totals within 2 %."""
    pytest.importorskip("embreex")
    from hdfx.reference.integrator import ReferenceRenderer

    f, _ = area_profile
    path = area_stage(tmp_path, "ref.usda", "rect", f, angle_scale=0.8)
    e = make_engine(path, samples=1, color_target="f4")
    gl = e.render(None, camera="/cam", width=40, height=40).aovs["color"][..., 0]
    ref = ReferenceRenderer(e, threads=2).render(None, camera="/cam", width=40, height=40,
                                                spp=16, seed=3).aovs["color"][..., 0]
    lit = gl > 0.02 * gl.max()
    assert lit.sum() > 200
    r = (ref - gl)[lit] / gl[lit]
    z = abs(r.mean()) / (r.std(ddof=1) / math.sqrt(r.size))
    assert z < 4.0, (z, r.mean())
    assert ref[lit].sum() / gl[lit].sum() == pytest.approx(1.0, abs=0.02)
