"""ShapingAPI IES profiles: the LM-63 parser (materials/ies.py) on hand-written profiles, the
GL falloff of an IES-shaped sphere light on a plane against the numpy twin
(materials/lights.py ies_factor_table), angleScale narrowing and widening the beam as
UsdLux defines it, normalize, and a bad file warned once with the light still lit."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

from hdfx.materials import ies
from hdfx.materials.lights import (ies_angle, ies_factor, ies_factor_table, ies_table,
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


def ies_stage(tmp_path, name, ies_file=None, angle_scale=None, normalize=None,
              rotate_z=0.0) -> str:
    """A white Lambert plane (z = 0, 10 x 10) seen from above by an orthographic camera
    (10 units over 80 px), lit by a point-like sphere light HEIGHT above the origin, aimed
    down (its -Z), with an IES profile."""
    p = tmp_path / name
    stage = Usd.Stage.CreateNew(str(p))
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
    light = UsdLux.SphereLight.Define(stage, "/Lamp")
    light.CreateIntensityAttr(INTENSITY)
    light.CreateRadiusAttr(0.01)
    light.CreateTreatAsPointAttr(True)
    UsdLux.ShadowAPI.Apply(light.GetPrim()).CreateShadowEnableAttr(False)
    light.AddTranslateOp().Set(Gf.Vec3d(0, 0, HEIGHT))
    light.AddRotateZOp().Set(rotate_z)
    if ies_file is not None:
        shaping = UsdLux.ShapingAPI.Apply(light.GetPrim())
        shaping.CreateShapingIesFileAttr(Sdf.AssetPath(str(ies_file)))
        if angle_scale is not None:
            shaping.CreateShapingIesAngleScaleAttr(angle_scale)
        if normalize is not None:
            shaping.CreateShapingIesNormalizeAttr(normalize)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(100.0)
    cam.CreateVerticalApertureAttr(100.0)
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 10))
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
