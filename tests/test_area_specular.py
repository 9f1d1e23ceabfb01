"""The specular lobes of the representative-point area-light model against the reference
renderer's exact integration: a smooth clearcoat (and a smooth base lobe) under a sphere
light whose reflected disc is much wider than the lobe. Each lobe must take its own
energy normalisation (alpha / (alpha + widen))^2; a coat normalised with the base lobe's
roughness kept its narrow peak over the whole disc (the sample shot's ceramic vase came out
4.4x the reference)."""
from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

N = 64


def stage(tmp_path, inputs: dict) -> str:
    p = tmp_path / "coat.usda"
    st = Usd.Stage.CreateNew(str(p))
    UsdGeom.SetStageUpAxis(st, UsdGeom.Tokens.z)
    plane = UsdGeom.Mesh.Define(st, "/Plane")
    plane.CreatePointsAttr([(-2, -2, 0), (2, -2, 0), (2, 2, 0), (-2, 2, 0)])
    plane.CreateFaceVertexCountsAttr([4])
    plane.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    plane.CreateSubdivisionSchemeAttr("none")
    mat = UsdShade.Material.Define(st, "/M")
    sh = UsdShade.Shader.Define(st, "/M/PS")
    sh.CreateIdAttr("UsdPreviewSurface")
    for k, (tname, value) in inputs.items():
        sh.CreateInput(k, getattr(Sdf.ValueTypeNames, tname)).Set(value)
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(plane.GetPrim()).Bind(mat)
    light = UsdLux.SphereLight.Define(st, "/Bulb")
    light.CreateIntensityAttr(10.0)
    light.CreateRadiusAttr(0.5)
    light.AddTranslateOp().Set(Gf.Vec3d(0, 0, 2))
    cam = UsdGeom.Camera.Define(st, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(30.0)         # 3 units across
    cam.CreateVerticalApertureAttr(30.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 100))
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 10))   # looking down -Z at the plane
    st.GetRootLayer().Save()
    return str(p)


COAT = {"useSpecularWorkflow": ("Int", 1), "diffuseColor": ("Color3f", (0, 0, 0)),
        "specularColor": ("Color3f", (0, 0, 0)), "clearcoat": ("Float", 1.0),
        "clearcoatRoughness": ("Float", 0.05)}
BASE = {"useSpecularWorkflow": ("Int", 1), "diffuseColor": ("Color3f", (0, 0, 0)),
        "specularColor": ("Color3f", (0.5, 0.5, 0.5)), "roughness": ("Float", 0.05)}


@pytest.mark.parametrize("inputs", [COAT, BASE], ids=["clearcoat", "base"])
def test_smooth_lobes_under_a_large_sphere_light_match_the_reference(make_engine, tmp_path,
                                                                    inputs):
    pytest.importorskip("embreex")
    from hdfx.reference.integrator import ReferenceRenderer

    e = make_engine(stage(tmp_path, inputs), samples=1, color_target="f4")
    gl = e.render(None, camera="/cam", width=N, height=N).aovs["color"][..., 0]
    ref = ReferenceRenderer(e, threads=2).render(None, camera="/cam", width=N, height=N,
                                                spp=16, seed=2).aovs["color"][..., 0]
    gl, ref = gl.astype(np.float64), ref.astype(np.float64)
    assert np.isfinite(gl).all() and ref.max() > 0
    # The mirror image of the light seen straight down: the disc of points within the
    # light's radius of its foot (0.5 of 1.5 half-width: 21 px), where the exact radiance is
    # L F(1); the lobe's halo beyond it is small for a smooth lobe.
    yy, xx = np.mgrid[0:N, 0:N]
    r = np.hypot((xx + 0.5) / N * 3 - 1.5, (yy + 0.5) / N * 3 - 1.5)
    disc = r < 0.45
    assert gl[disc].sum() / ref[disc].sum() == pytest.approx(1.0, abs=0.15)
    # The total reflected energy over the plane, halo included.
    assert gl.sum() / ref.sum() == pytest.approx(1.0, abs=0.2)


@pytest.mark.parametrize("view", [45.0, 60.0, 75.0])
def test_smooth_lobe_seen_at_an_angle_keeps_the_mirror_energy(make_engine, tmp_path, view):
    """The same smooth lobe seen at ``view`` degrees from the normal, the light at the mirror
    direction: the reflected energy is L F whatever n.v (the mirror limit); Karis's factor
    alone gave 1 / n.v of it (1.41 / 1.99 / 3.86 here), the n.v blend of preview_brdf.glsl
    widened_norm brings it within 10 %."""
    import math

    pytest.importorskip("embreex")
    from hdfx.reference.integrator import ReferenceRenderer

    p = stage(tmp_path, BASE)
    st = Usd.Stage.Open(p)
    t = math.radians(view)
    cam = UsdGeom.Xformable(st.GetPrimAtPath("/cam"))
    cam.ClearXformOpOrder()
    cam.AddTranslateOp().Set(Gf.Vec3d(0, -10 * math.sin(t), 10 * math.cos(t)))
    cam.AddRotateXOp().Set(view)
    bulb = UsdGeom.Xformable(st.GetPrimAtPath("/Bulb"))
    bulb.ClearXformOpOrder()
    bulb.AddTranslateOp().Set(Gf.Vec3d(0, 2 * math.sin(t), 2 * math.cos(t)))
    st.GetRootLayer().Save()
    e = make_engine(p, samples=1, color_target="f4")
    gl = e.render(None, camera="/cam", width=48, height=48).aovs["color"][..., 0]
    ref = ReferenceRenderer(e, threads=2).render(None, camera="/cam", width=48, height=48,
                                                spp=16, seed=2).aovs["color"][..., 0]
    assert ref.sum() > 0 and np.isfinite(gl).all()
    assert gl.astype(np.float64).sum() / ref.astype(np.float64).sum() == pytest.approx(
        1.0, abs=0.1)
