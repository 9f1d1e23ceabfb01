"""The reference renderer against closed forms, within Monte Carlo error bars.

Every expected value is derived here from radiometry, not from hdfx code: a Lambertian
surface of albedo a under normal irradiance E leaves radiance a E / pi; a sphere of radiance L
and radius r seen from distance d under angle theta to the normal (fully above the horizon)
gives E = pi L (r/d)^2 cos(theta); a uniform dome of radiance L gives E = pi L to an unoccluded
plane. Noisy estimates are tested with a z-test on the mean residual (its standard error
estimated from the per-pixel spread, the pixels being independent estimators, as Mitsuba's
render tests do) plus a bound on the bias-free spread; the convergence test checks that the
RMS error falls like N^-1/2.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("embreex")

from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade  # noqa: E402

from hdfx.engine import Engine, RenderSettings  # noqa: E402
from hdfx.materials.brdf import SurfaceParams, albedo_estimate  # noqa: E402
from hdfx.reference.integrator import ReferenceRenderer  # noqa: E402

SIZE = 48
HALF = 2.0          # the orthographic camera sees x, y in [-HALF, HALF]


def _stage(tmp_path, name, albedo=0.5, sphere=None, material=None, tilt=0.0):
    """A plane z = 0 (normal +Z, tilted by ``tilt`` degrees about X) seen straight down by an
    orthographic camera, or instead a sphere (centre, radius); one material on it."""
    path = str(tmp_path / f"{name}.usda")
    st = Usd.Stage.CreateNew(path)
    UsdGeom.SetStageUpAxis(st, "Z")
    cam = UsdGeom.Camera.Define(st, "/main_cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 20))
    cam.GetProjectionAttr().Set("orthographic")
    cam.GetHorizontalApertureAttr().Set(HALF * 20)       # tenths of a scene unit
    cam.GetVerticalApertureAttr().Set(HALF * 20)
    cam.GetClippingRangeAttr().Set(Gf.Vec2f(0.1, 100))
    mat = UsdShade.Material.Define(st, "/Looks/M")
    sh = UsdShade.Shader.Define(st, "/Looks/M/S")
    sh.CreateIdAttr("UsdPreviewSurface")
    values = material or {"diffuseColor": (albedo,) * 3, "useSpecularWorkflow": 1,
                          "specularColor": (0.0, 0.0, 0.0)}
    types = {"diffuseColor": Sdf.ValueTypeNames.Color3f,
             "specularColor": Sdf.ValueTypeNames.Color3f,
             "useSpecularWorkflow": Sdf.ValueTypeNames.Int}
    for k, v in values.items():
        sh.CreateInput(k, types.get(k, Sdf.ValueTypeNames.Float)).Set(v)
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    if sphere is None:
        plane = UsdGeom.Mesh.Define(st, "/World/plane")
        s = 3.0 * HALF if tilt == 0.0 else 15.0
        plane.AddRotateXOp().Set(float(tilt))
        plane.GetPointsAttr().Set([(-s, -s, 0), (s, -s, 0), (s, s, 0), (-s, s, 0)])
        plane.GetFaceVertexCountsAttr().Set([4])
        plane.GetFaceVertexIndicesAttr().Set([0, 1, 2, 3])
        plane.GetSubdivisionSchemeAttr().Set("none")
        UsdShade.MaterialBindingAPI.Apply(plane.GetPrim()).Bind(mat)
    else:
        ball = UsdGeom.Sphere.Define(st, "/World/ball")
        ball.AddTranslateOp().Set(Gf.Vec3d(*sphere[0]))
        ball.GetRadiusAttr().Set(sphere[1])
        UsdShade.MaterialBindingAPI.Apply(ball.GetPrim()).Bind(mat)
    return st, path


def _render(stage, spp, seed=0, aovs=("color",), threads=2, size=SIZE):
    eng = Engine(settings=RenderSettings(samples=1))
    eng.open(stage)
    ref = ReferenceRenderer(eng, threads=threads)
    frame = ref.render(None, width=size, height=size, spp=spp, seed=seed, aovs=aovs)
    eng.close()
    return frame


def _plane_points(size=SIZE):
    """World (x, y) of each pixel centre of the orthographic view (row 0 on top)."""
    c = (np.arange(size) + 0.5) / size
    x = -HALF + 2 * HALF * c
    y = HALF - 2 * HALF * c
    return np.meshgrid(x, y)


def _z(residual: np.ndarray) -> float:
    r = residual.ravel()
    return float(abs(r.mean()) / (r.std(ddof=1) / math.sqrt(r.size) + 1e-12))


def test_delta_distant_light_on_lambert_plane(tmp_path):
    st, _ = _stage(tmp_path, "distant", albedo=0.5)
    light = UsdLux.DistantLight.Define(st, "/L")
    light.AddRotateYOp().Set(60.0)             # 60 degrees off the plane's normal
    light.CreateIntensityAttr(3.0)
    light.CreateAngleAttr(0.0)
    st.Save()
    img = _render(st, spp=4).aovs["color"]
    expected = 0.5 / math.pi * 3.0 * math.cos(math.radians(60.0))
    assert np.allclose(img[..., :3], expected, rtol=1e-3)
    assert np.allclose(img[..., 3], 1.0)


def test_sun_with_angle_normalised_gives_its_lux(tmp_path):
    """A normalised distant light of any angle delivers intensity * cos(theta) while its
    cone stays above the horizon: sampled over the cone, unbiased."""
    st, _ = _stage(tmp_path, "sun", albedo=0.8)
    light = UsdLux.DistantLight.Define(st, "/L")
    light.AddRotateYOp().Set(40.0)
    light.CreateIntensityAttr(2.0)
    light.CreateAngleAttr(20.0)
    light.CreateNormalizeAttr(True)
    st.Save()
    img = _render(st, spp=16).aovs["color"][..., 0]
    expected = 0.8 / math.pi * 2.0 * math.cos(math.radians(40.0))
    assert _z(img - expected) < 4.0
    assert abs(img.mean() / expected - 1.0) < 0.01


def _sphere_light_expected(centre, radius, L, albedo):
    x, y = _plane_points()
    w = np.stack([centre[0] - x, centre[1] - y, np.full_like(x, centre[2])], -1)
    d = np.linalg.norm(w, axis=-1)
    cos_t = w[..., 2] / d
    sin_s = radius / d
    assert np.all(cos_t > sin_s), "the sphere must stay above every pixel's horizon"
    return albedo / math.pi * math.pi * L * sin_s ** 2 * cos_t


def _sphere_light_stage(tmp_path, name="sphere"):
    st, _ = _stage(tmp_path, name, albedo=0.7)
    light = UsdLux.SphereLight.Define(st, "/L")
    light.AddTranslateOp().Set(Gf.Vec3d(0.5, 0.3, 3.0))
    light.CreateRadiusAttr(0.4)
    light.CreateIntensityAttr(5.0)
    st.Save()
    return st, _sphere_light_expected((0.5, 0.3, 3.0), 0.4, 5.0, 0.7)


def test_sphere_light_irradiance_matches_closed_form(tmp_path):
    st, expected = _sphere_light_stage(tmp_path)
    img = _render(st, spp=16).aovs["color"][..., 0]
    residual = img - expected
    assert _z(residual) < 4.0
    assert abs(img.mean() / expected.mean() - 1.0) < 0.01
    assert np.sqrt(np.mean(residual ** 2)) / expected.mean() < 0.05   # sampled by solid angle


def test_convergence_is_n_to_the_minus_half(tmp_path):
    st, expected = _sphere_light_stage(tmp_path, "conv")
    errors = []
    spps = (1, 4, 16)
    for spp in spps:
        img = _render(st, spp=spp, seed=7).aovs["color"][..., 0]
        errors.append(np.sqrt(np.mean((img - expected) ** 2)))
    slope = np.polyfit(np.log(spps), np.log(errors), 1)[0]
    assert -0.65 < slope < -0.35, (errors, slope)


def test_white_furnace_lambert_sphere(tmp_path):
    """A white Lambertian sphere (specular off) under a uniform white dome reflects exactly
    the dome's radiance everywhere: 1 within the noise."""
    st, _ = _stage(tmp_path, "furnace", albedo=1.0, sphere=((0, 0, 0), 1.5))
    UsdLux.DomeLight.Define(st, "/Dome").CreateIntensityAttr(1.0)
    st.Save()
    frame = _render(st, spp=8, aovs=("color", "depth"))
    img, depth = frame.aovs["color"], frame.aovs["depth"][..., 0]
    on = depth > 0
    assert on.sum() > 0.4 * on.size          # pi 1.5^2 / 4^2 = 0.44 of the view
    # Premultiplied: silhouette pixels are partly covered; their colour / alpha is the
    # sphere's radiance.
    straight = img[on, :3] / img[on, 3:4]
    assert abs(straight.mean() - 1.0) < 2e-3
    # Per pixel: a few directions above the smooth shading normal lie below the facet of
    # the tessellated sphere and are (truly) blocked by it: 1/16 at worst at 8 spp.
    assert np.all(np.abs(straight - 1.0) < 0.07)
    assert np.mean(np.abs(straight - 1.0) < 1e-6) > 0.95


@pytest.mark.parametrize("material", [
    {"diffuseColor": (0.0, 0.0, 0.0), "metallic": 0.0, "roughness": 0.3},       # dielectric
    {"diffuseColor": (0.9, 0.9, 0.9), "metallic": 1.0, "roughness": 0.6},       # rough metal
    {"diffuseColor": (0.5, 0.5, 0.5), "roughness": 0.2, "clearcoat": 1.0,
     "clearcoatRoughness": 0.1},
])
@pytest.mark.parametrize("tilt", [0.0, 70.0])
def test_furnace_of_glossy_plane_matches_albedo_quadrature(tmp_path, material, tilt):
    """Under a uniform dome an unoccluded plane shows its directional albedo at n.v =
    cos(tilt): compared with the deterministic quadrature of materials/brdf.py (independent
    of the sampler and the MIS weights under test). A plane, not a sphere: a tessellated
    sphere truly shadows itself near its terminator, which the albedo does not know."""
    st, _ = _stage(tmp_path, "glossy", material=material, tilt=tilt)
    UsdLux.DomeLight.Define(st, "/Dome").CreateIntensityAttr(1.0)
    st.Save()
    img = _render(st, spp=16, size=16).aovs["color"][..., 0]
    t = math.radians(tilt)
    params = SurfaceParams(
        diffuse_color=material["diffuseColor"], metallic=material.get("metallic", 0.0),
        roughness=material["roughness"], clearcoat=material.get("clearcoat", 0.0),
        clearcoat_roughness=material.get("clearcoatRoughness", 0.01))
    n = np.array([0.0, -math.sin(t), math.cos(t)])
    expected = float(albedo_estimate(params, n, np.array([0.0, 0.0, 1.0]), samples=128)[0])
    assert _z(img - expected) < 4.0
    assert abs(img.mean() / expected - 1.0) < 0.02


def test_seeded_deterministic_and_thread_independent(tmp_path):
    st, _ = _sphere_light_stage(tmp_path, "seed")
    a = _render(st, spp=4, seed=3, threads=2).aovs["color"]
    b = _render(st, spp=4, seed=3, threads=1).aovs["color"]
    c = _render(st, spp=4, seed=4, threads=2).aovs["color"]
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_occluder_shadow_is_exact(tmp_path):
    """A point light straight above a sphere: the plane inside the shadow's cone is black,
    outside it gets I cos / d^2 (a delta light: no noise)."""
    st, _ = _stage(tmp_path, "shadow", albedo=1.0)
    ball = UsdGeom.Sphere.Define(st, "/World/ball")
    ball.AddTranslateOp().Set(Gf.Vec3d(0, 0, 1.0))
    ball.GetRadiusAttr().Set(0.5)
    light = UsdLux.SphereLight.Define(st, "/L")
    light.AddTranslateOp().Set(Gf.Vec3d(0, 0, 4.0))
    light.CreateRadiusAttr(0.1)
    light.CreateTreatAsPointAttr(True)
    light.CreateIntensityAttr(10.0)
    st.Save()
    img = _render(st, spp=1).aovs["color"][..., 0]
    x, y = _plane_points()
    # Shadow radius on the plane by similar triangles (the sphere's tangent cone).
    sin_a = 0.5 / 3.0
    r_shadow = 4.0 * sin_a / math.sqrt(1 - sin_a ** 2)
    rr = np.hypot(x, y)
    # The ball hides rr < 0.5 from the camera: the ring between it and the shadow edge.
    ring = (rr > 0.55) & (rr < r_shadow - 0.05)
    assert ring.sum() > 10 and np.all(img[ring] == 0.0)
    outside = rr > r_shadow + 0.05
    d = np.sqrt(rr ** 2 + 16.0)
    intensity = 10.0 * math.pi * 0.1 ** 2          # a point of the sphere's power
    expected = 1.0 / math.pi * intensity * (4.0 / d) / d ** 2
    # The camera ray is jittered inside its pixel: E varies by up to ~2% across one.
    assert np.allclose(img[outside], expected[outside], rtol=0.03)


def test_reference_texture_wraps_far_outside_the_unit_square():
    """UsdUVTexture wrap modes on the reference side, far from [0,1] (a floor tiled 50x):
    repeat is periodic, mirror reflects, clamp holds the edge texel, black is transparent."""
    from hdfx.reference.surface import sample_bilinear

    img = np.zeros((2, 4, 4), np.float32)
    img[..., 0] = np.arange(4)[None, :]         # texel column index in red
    img[..., 3] = 1.0
    s = np.array([0.125, 50.375, -49.625, 0.875])   # texel centres of columns 0,1,1,3
    t = np.full(4, 0.25)
    rep = sample_bilinear(img, s, t, "repeat", "repeat")[:, 0]
    assert np.allclose(rep, [0, 1, 1, 3])
    # mirror: 1.125 lies in the reflected copy, at column 3 (period 2)
    mir = sample_bilinear(img, np.array([1.125, 2.125, 50.875]), t[:3], "mirror", "mirror")
    assert np.allclose(mir[:, 0], [3, 0, 3])
    cl = sample_bilinear(img, np.array([-30.0, 30.0]), t[:2], "clamp", "clamp")[:, 0]
    assert np.allclose(cl, [0, 3])
    bl = sample_bilinear(img, np.array([-30.0, 0.5, 30.0]), t[:3], "black", "black")
    assert np.allclose(bl[[0, 2]], 0.0) and bl[1, 3] == 1.0
