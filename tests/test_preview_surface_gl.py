"""The GL effect against the numpy BRDF (materials/brdf.py, written separately from the
spec): a flat plate under one normalized distant light, seen by an orthographic camera, so
every pixel has the same n, v, l and the linear colour AOV must equal f(v,l) * E * cos."""
from __future__ import annotations

import math

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

from hdfx.materials.brdf import SurfaceParams, evaluate

E_LUX = 2.0


def plate_stage(path, inputs: dict, light_dir_deg: float, view_tilt_deg: float = 0.0,
                extra=None) -> str:
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    mesh = UsdGeom.Mesh.Define(stage, "/World/Plate")
    mesh.CreatePointsAttr([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)])
    mesh.CreateFaceVertexCountsAttr([4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    mesh.CreateSubdivisionSchemeAttr("none")
    mesh.AddRotateXOp().Set(-view_tilt_deg)      # tilt the plate away from the camera
    mat = UsdShade.Material.Define(stage, "/Looks/M")
    sh = UsdShade.Shader.Define(stage, "/Looks/M/PS")
    sh.CreateIdAttr("UsdPreviewSurface")
    for name, (tname, value) in inputs.items():
        sh.CreateInput(name, getattr(Sdf.ValueTypeNames, tname)).Set(value)
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    light = UsdLux.DistantLight.Define(stage, "/World/Sun")
    light.CreateIntensityAttr(E_LUX)
    light.CreateNormalizeAttr(True)
    light.AddRotateYOp().Set(light_dir_deg)       # rotate the -Z beam about Y
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(10.0)
    cam.CreateVerticalApertureAttr(10.0)
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 10))
    if extra:
        extra(stage)
    stage.GetRootLayer().Save()
    return str(path)


def gl_value(make_engine, path) -> np.ndarray:
    engine = make_engine(path, samples=1, color_target="f4")
    f = engine.render(None, camera="/cam", width=16, height=16)
    px = f.aovs["color"][6:10, 6:10].reshape(-1, 4)
    assert (px[:, 3] == 1).all()
    return px[:, :3].mean(axis=0)


def numpy_value(params: SurfaceParams, light_dir_deg: float, view_tilt_deg: float):
    t = math.radians(view_tilt_deg)
    n = np.array([0.0, -math.sin(t), math.cos(t)])        # rotateX(-tilt) of +Z
    v = np.array([0.0, 0.0, 1.0])                          # orthographic camera on +Z
    a = math.radians(light_dir_deg)
    l = np.array([math.sin(a), 0.0, math.cos(a)])           # rotateY(a) of +Z (towards light)
    return evaluate(params, n, v, l) * E_LUX


CASES = [
    # (USD inputs, numpy params, light angle, view tilt)
    ({}, SurfaceParams(), 30, 0),
    ({"roughness": ("Float", 0.2)}, SurfaceParams(roughness=0.2), 10, 10),
    ({"roughness": ("Float", 1.0), "diffuseColor": ("Color3f", (0.8, 0.3, 0.1))},
     SurfaceParams(roughness=1.0, diffuse_color=(0.8, 0.3, 0.1)), 45, 20),
    ({"metallic": ("Float", 1.0), "diffuseColor": ("Color3f", (0.9, 0.6, 0.2)),
      "roughness": ("Float", 0.35)},
     SurfaceParams(metallic=1.0, diffuse_color=(0.9, 0.6, 0.2), roughness=0.35), 20, 5),
    ({"ior": ("Float", 2.5), "roughness": ("Float", 0.4)},
     SurfaceParams(ior=2.5, roughness=0.4), 60, 30),
    ({"useSpecularWorkflow": ("Int", 1), "specularColor": ("Color3f", (0.5, 0.5, 0.5)),
      "roughness": ("Float", 0.3)},
     SurfaceParams(use_specular_workflow=1, specular_color=(0.5, 0.5, 0.5), roughness=0.3),
     25, 0),
    ({"clearcoat": ("Float", 1.0), "clearcoatRoughness": ("Float", 0.1),
      "roughness": ("Float", 0.7)},
     SurfaceParams(clearcoat=1.0, clearcoat_roughness=0.1, roughness=0.7), 15, 8),
    ({"roughness": ("Float", 0.5)}, SurfaceParams(), 75, 40),            # grazing-ish
]


@pytest.mark.parametrize("inputs,params,light,tilt", CASES)
def test_gl_matches_numpy_brdf(make_engine, tmp_path, inputs, params, light, tilt):
    path = plate_stage(tmp_path / "p.usda", inputs, light, tilt)
    got = gl_value(make_engine, path)
    want = numpy_value(params, light, tilt)
    assert want.max() > 1e-3
    assert np.allclose(got, want, rtol=0.01, atol=1e-4), (got, want)


def test_roughness_sweep_is_bounded_and_smooth(make_engine, tmp_path):
    """Roughness 0..1 near the mirror direction: finite, bounded, no jumps between steps."""
    values = []
    for i, r in enumerate(np.linspace(0.0, 1.0, 11)):
        path = plate_stage(tmp_path / f"r{i}.usda", {"roughness": ("Float", float(r))}, 0, 0)
        values.append(gl_value(make_engine, path).mean())
    values = np.array(values)
    assert np.isfinite(values).all() and (values >= 0).all()
    assert values.max() < 65000          # the fp16-safe clamp is never needed at E = 2
    want = np.array([numpy_value(SurfaceParams(roughness=float(r)), 0, 0).mean()
                     for r in np.linspace(0.0, 1.0, 11)])
    assert np.allclose(values, want, rtol=0.02)


@pytest.mark.parametrize("ior", [-1.0, 0.0, 1.0, 1.0001, 100.0])
def test_extreme_ior_is_finite(make_engine, tmp_path, ior):
    path = plate_stage(tmp_path / "i.usda", {"ior": ("Float", ior)}, 30, 10)
    got = gl_value(make_engine, path)
    assert np.isfinite(got).all() and (got >= 0).all() and got.max() < 10


def sphere_stage(path, elevation_deg: float, distance: float, radius: float) -> str:
    """A Lambert plate (specular workflow, specularColor 0) under a normalized sphere light
    at ``elevation_deg`` above the plate's horizon."""
    def extra(stage):
        stage.RemovePrim("/World/Sun")
        light = UsdLux.SphereLight.Define(stage, "/World/Bulb")
        light.CreateIntensityAttr(3.0)
        light.CreateRadiusAttr(radius)
        light.CreateNormalizeAttr(True)
        # The irradiance model alone: a shadow map from the centre would (rightly, for a
        # point) hide a light below the plate's horizon.
        UsdLux.ShadowAPI.Apply(light.GetPrim()).CreateShadowEnableAttr(False)
        e = math.radians(elevation_deg)
        light.AddTranslateOp().Set(Gf.Vec3d(distance * math.cos(e), 0, distance * math.sin(e)))
    return plate_stage(path, {"useSpecularWorkflow": ("Int", 1),
                              "specularColor": ("Color3f", (0, 0, 0)),
                              "diffuseColor": ("Color3f", (1, 1, 1))}, 0, 0, extra=extra)


@pytest.mark.parametrize("elevation", [90, 45, 10, 2, 0, -3])
def test_sphere_light_irradiance_matches_numpy(make_engine, tmp_path, elevation):
    """Horizon-aware sphere irradiance: GL equals the numpy light model, also while the
    sphere sinks below the plate's horizon (elevation <= angular radius)."""
    from hdfx.materials.lights import sphere_light

    path = sphere_stage(tmp_path / "s.usda", elevation, 1.0, 0.1)
    engine = make_engine(path, samples=1, color_target="f4")
    f = engine.render(None, camera="/cam", width=16, height=16)
    got = f.aovs["color"][8, 8, :3]       # the pixel at the plate's centre (0,0,0) +- 1/3 px
    e = math.radians(elevation)
    m = np.eye(4)
    m[:3, 3] = (math.cos(e), 0, math.sin(e))
    # The orthographic view is 1 unit wide: pixel (8, 8) is centred at x = -y = 1/32.
    x = (8.5 / 16 - 0.5) * 1.0
    s = sphere_light(3.0, 0.0, (1, 1, 1), 0.1, True, False, m,
                     np.array([x, -x, 0.0]), np.array([0.0, 0.0, 1.0]))
    want = s.irradiance / math.pi
    assert np.allclose(got, want, rtol=0.02, atol=1e-5), (got, want)


@pytest.mark.parametrize("elevation", [90, 45, 10, 0])
def test_point_approximation_of_sphere_lights(make_engine, tmp_path, elevation):
    """RenderSettings.area_lights "point" (the accuracy bench's area-light alternative): a
    point of the same power, E = pi r^2 L cos(theta) / d^2 in closed form; it agrees with the
    exact area model high above the horizon and loses the light that the sphere's upper part
    still sends while its centre sinks towards the horizon."""
    from hdfx.materials.lights import sphere_light

    r, d = 0.1, 1.0
    path = sphere_stage(tmp_path / "p.usda", elevation, d, r)
    engine = make_engine(path, samples=1, color_target="f4", area_lights="point")
    got = engine.render(None, camera="/cam", width=16, height=16).aovs["color"][8, 8, :3]
    assert ("AREA_LIGHTS_AS_POINTS", True) in engine._variant_config[1].defines()
    e = math.radians(elevation)
    x = (8.5 / 16 - 0.5) * 1.0
    q = np.array([x, -x, 0.0])
    c = np.array([d * math.cos(e), 0.0, d * math.sin(e)])
    to_c = c - q
    L = 3.0 / (4.0 * math.pi * r * r)            # normalized: intensity / area
    want = math.pi * r * r * L * max(to_c[2], 0.0) / np.linalg.norm(to_c) ** 3 / math.pi
    assert np.allclose(got, want, rtol=0.02, atol=1e-6), (got, want)
    m = np.eye(4)
    m[:3, 3] = c
    exact = sphere_light(3.0, 0.0, (1, 1, 1), r, True, False, m, q,
                         np.array([0.0, 0.0, 1.0])).irradiance / math.pi
    if elevation >= 45:
        assert np.allclose(got, exact, rtol=0.01)
    elif elevation == 0:        # half the sphere (angular radius ~5.7 deg) is above the
        assert exact[0] > 1e-3 and got[0] < 1e-6     # horizon: the point is on it


def dome_sphere(tmp_path, name, inputs, dome_color=(1.0, 1.0, 1.0)):
    p = tmp_path / name
    stage = Usd.Stage.CreateNew(str(p))
    ball = UsdGeom.Sphere.Define(stage, "/Ball")
    mat = UsdShade.Material.Define(stage, "/M")
    sh = UsdShade.Shader.Define(stage, "/M/PS")
    sh.CreateIdAttr("UsdPreviewSurface")
    for k, (tname, value) in inputs.items():
        sh.CreateInput(k, getattr(Sdf.ValueTypeNames, tname)).Set(value)
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(ball.GetPrim()).Bind(mat)
    dome = UsdLux.DomeLight.Define(stage, "/Dome")
    dome.CreateColorAttr(Gf.Vec3f(*dome_color))
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(30.0)
    cam.CreateVerticalApertureAttr(30.0)
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 10))
    stage.GetRootLayer().Save()
    return str(p)


def test_uniform_white_dome_white_lambert_sphere_is_one(make_engine, tmp_path):
    """The issue's furnace: specular off (specular workflow, specularColor 0): 1 within 2%."""
    path = dome_sphere(tmp_path, "furnace.usda", {
        "useSpecularWorkflow": ("Int", 1), "specularColor": ("Color3f", (0, 0, 0)),
        "diffuseColor": ("Color3f", (1, 1, 1))})
    f = make_engine(path, samples=1, color_target="f4").render(None, camera="/cam", width=30,
                                                                height=30)
    assert f.aovs["color"][15, 15, :3] == pytest.approx([1.0, 1.0, 1.0], rel=0.02)


@pytest.mark.parametrize("roughness", [0.1, 0.5, 0.9])
def test_dome_metal_matches_numpy_albedo(make_engine, tmp_path, roughness):
    from hdfx.materials.brdf import albedo_estimate

    color = (0.9, 0.6, 0.3)
    path = dome_sphere(tmp_path, f"metal{roughness}.usda", {
        "metallic": ("Float", 1.0), "roughness": ("Float", roughness),
        "diffuseColor": ("Color3f", color)})
    f = make_engine(path, samples=1, color_target="f4").render(None, camera="/cam", width=30,
                                                                height=30)
    got = f.aovs["color"][15, 15, :3]          # the sphere's centre faces the camera
    from hdfx.materials.environment import split_sum

    want = albedo_estimate(SurfaceParams(metallic=1.0, roughness=roughness,
                                         diffuse_color=color), np.array([0, 0, 1.0]),
                           np.array([0, 0, 1.0]), samples=64)
    # Plus the dome's multiple-scattering compensation (Fdez-Aguera 2019, numpy twin).
    want = want + split_sum(np.array(color), np.array(color), 1.0, roughness)[1]
    assert np.allclose(got, want, rtol=0.02), (got, want)


def test_visible_dome_fills_the_background_with_alpha_one(make_engine, tmp_path):
    path = dome_sphere(tmp_path, "visible.usda", {}, dome_color=(0.25, 0.5, 1.0))
    hidden = make_engine(path, samples=1).render(None, camera="/cam", width=20, height=20)
    shown = make_engine(path, samples=1, dome_visible=True).render(None, camera="/cam",
                                                                    width=20, height=20)
    assert hidden.aovs["color"][0, 0, 3] == 0
    assert shown.aovs["color"][0, 0] == pytest.approx([0.25, 0.5, 1.0, 1.0], abs=1e-3)
    assert (shown.aovs["color"][..., 3] == 1).all()


@pytest.mark.parametrize("tilt", [0.0, 50.0, 80.0, 100.0])
def test_rect_light_irradiance_matches_numpy(make_engine, tmp_path, tilt):
    """A 1x0.5 rect light 0.6 above a Lambert plate, tilted about X so that it straddles and
    then crosses the plate's horizon: GL equals the numpy polygon form factor."""
    from hdfx.materials.lights import rect_light_irradiance

    def extra(stage):
        stage.RemovePrim("/World/Sun")
        light = UsdLux.RectLight.Define(stage, "/World/Panel")
        light.CreateIntensityAttr(2.0)
        light.CreateWidthAttr(1.0)
        light.CreateHeightAttr(0.5)
        light.AddTranslateOp().Set(Gf.Vec3d(0.3, 0.0, 0.6))
        light.AddRotateXOp().Set(tilt)
    path = plate_stage(tmp_path / f"rect{tilt}.usda", {
        "useSpecularWorkflow": ("Int", 1), "specularColor": ("Color3f", (0, 0, 0)),
        "diffuseColor": ("Color3f", (1, 1, 1))}, 0, 0, extra=extra)
    engine = make_engine(path, samples=1, color_target="f4")
    got = engine.render(None, camera="/cam", width=16, height=16).aovs["color"][8, 8, :3]
    x = (8.5 / 16 - 0.5) * 1.0
    t = math.radians(tilt)
    rot = np.array([[1, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]])
    e = rect_light_irradiance(2.0, (0.3, 0.0, 0.6), rot @ [0.5, 0, 0], rot @ [0, 0.25, 0],
                              -(rot @ [0, 0, 1.0]), (x, -x, 0.0), (0, 0, 1.0))
    assert np.allclose(got, e / math.pi, rtol=0.01, atol=1e-5), (got, e / math.pi)


def disk_plate(tmp_path, name, translate, tilt):
    def extra(stage):
        stage.RemovePrim("/World/Sun")
        light = UsdLux.DiskLight.Define(stage, "/World/Disk")
        light.CreateIntensityAttr(2.0)
        light.CreateRadiusAttr(0.4)
        light.AddTranslateOp().Set(Gf.Vec3d(*translate))
        light.AddRotateXOp().Set(tilt)
    return plate_stage(tmp_path / name, {
        "useSpecularWorkflow": ("Int", 1), "specularColor": ("Color3f", (0, 0, 0)),
        "diffuseColor": ("Color3f", (1, 1, 1))}, 0, 0, extra=extra)


def test_disk_light_on_axis_matches_the_closed_form(make_engine, tmp_path):
    from hdfx.materials.lights import disk_on_axis_irradiance

    engine = make_engine(disk_plate(tmp_path, "disk_axis.usda", (0, 0, 0.5), 0.0), samples=1,
                         color_target="f4")
    c = engine.render(None, camera="/cam", width=16, height=16).aovs["color"]
    got = c[7:9, 7:9, 0].mean()                   # the four pixels around the axis
    want = disk_on_axis_irradiance(2.0, 0.4, 0.5) / math.pi
    assert got == pytest.approx(want, rel=0.01)


@pytest.mark.parametrize("tilt", [30.0, 80.0, 95.0])
def test_disk_light_matches_numpy_across_the_horizon(make_engine, tmp_path, tilt):
    from hdfx.materials.lights import disk_light_irradiance

    engine = make_engine(disk_plate(tmp_path, f"disk{tilt}.usda", (0.2, 0, 0.3), tilt),
                         samples=1, color_target="f4")
    got = engine.render(None, camera="/cam", width=16, height=16).aovs["color"][8, 8, :3]
    x = (8.5 / 16 - 0.5) * 1.0
    t = math.radians(tilt)
    rot = np.array([[1, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]])
    e = disk_light_irradiance(2.0, (0.2, 0, 0.3), rot @ [0.4, 0, 0], rot @ [0, 0.4, 0],
                              -(rot @ [0, 0, 1.0]), (x, -x, 0.0), (0, 0, 1.0))
    assert np.allclose(got, e / math.pi, rtol=0.01, atol=1e-5), (got, e / math.pi)


@pytest.mark.parametrize("height,angle", [(0.5, 0.0), (0.3, 60.0), (0.1, 0.0)])
def test_cylinder_light_matches_numpy(make_engine, tmp_path, height, angle):
    """A cylinder light lying above the plate (its axis along X, turned about Z): GL equals
    the silhouette model of the numpy twin, also when it nearly touches the plate."""
    from hdfx.materials.lights import cylinder_light_irradiance

    def extra(stage):
        stage.RemovePrim("/World/Sun")
        light = UsdLux.CylinderLight.Define(stage, "/World/Tube")
        light.CreateIntensityAttr(2.0)
        light.CreateLengthAttr(1.0)
        light.CreateRadiusAttr(0.05)
        light.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.1, height))
        light.AddRotateZOp().Set(angle)
    path = plate_stage(tmp_path / f"cyl{height}_{angle}.usda", {
        "useSpecularWorkflow": ("Int", 1), "specularColor": ("Color3f", (0, 0, 0)),
        "diffuseColor": ("Color3f", (1, 1, 1))}, 0, 0, extra=extra)
    engine = make_engine(path, samples=1, color_target="f4")
    got = engine.render(None, camera="/cam", width=16, height=16).aovs["color"][8, 8, :3]
    x = (8.5 / 16 - 0.5) * 1.0
    a = math.radians(angle)
    e = cylinder_light_irradiance(2.0, (0.0, 0.1, height), (0.5 * math.cos(a), 0.5 * math.sin(a),
                                                             0.0), 0.05, (x, -x, 0.0),
                                  (0, 0, 1.0))
    assert e > 0
    assert np.allclose(got, e / math.pi, rtol=0.01, atol=1e-5), (got, e / math.pi)
