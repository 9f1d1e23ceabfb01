"""The hard cases of shared/NUMERICS.md on the GL path: every AOV finite, plus the listed
property (equal to the unmapped result, bounded, no flush to zero)."""
from __future__ import annotations

import math

import numpy as np
import OpenImageIO as oiio
import pytest
from pxr import Gf, Sdf, UsdGeom, UsdLux, UsdShade

from test_preview_surface_gl import plate_stage


def write_exr(path, rgb):
    spec = oiio.ImageSpec(rgb.shape[1], rgb.shape[0], 3, "float")
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), spec)
    out.write_image(np.ascontiguousarray(rgb, np.float32))
    out.close()


def normal_mapped(tmp_path, texel, name, st=None) -> str:
    """The plate of test_preview_surface_gl with a normal map of one constant texel."""
    tex = tmp_path / f"{name}.exr"
    write_exr(tex, np.broadcast_to(np.asarray(texel, np.float32), (4, 4, 3)).copy())

    def extra(stage):
        mat = UsdShade.Material(stage.GetPrimAtPath("/Looks/M"))
        ps = UsdShade.Shader(stage.GetPrimAtPath("/Looks/M/PS"))
        t = UsdShade.Shader.Define(stage, "/Looks/M/N")
        t.CreateIdAttr("UsdUVTexture")
        t.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(str(tex))
        t.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("raw")
        t.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set((2, 2, 2, 1))
        t.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set((-1, -1, -1, 0))
        out = t.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
        ps.CreateInput("normal", Sdf.ValueTypeNames.Normal3f).ConnectToSource(out)
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Plate"))
        pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                      UsdGeom.Tokens.vertex)
        pv.Set(st or [(0, 0), (1, 0), (1, 1), (0, 1)])
        assert mat
    return plate_stage(tmp_path / f"{name}.usda", {"roughness": ("Float", 0.4)}, 30, 10,
                       extra=extra)


def centre(make_engine, path):
    engine = make_engine(path, samples=1, color_target="f4")
    f = engine.render(None, camera="/cam", width=16, height=16, aovs=("color", "normal"))
    for a in f.aovs.values():
        assert np.isfinite(a).all()
    return f.aovs["color"][6:10, 6:10, :3].mean(axis=(0, 1))


def test_flat_normal_texel_equals_unmapped(make_engine, tmp_path):
    plain = centre(make_engine, plate_stage(tmp_path / "plain.usda",
                                            {"roughness": ("Float", 0.4)}, 30, 10))
    flat = centre(make_engine, normal_mapped(tmp_path, (0.5, 0.5, 1.0), "flat"))
    assert np.allclose(flat, plain, rtol=2e-3)


@pytest.mark.parametrize("texel", [(0.5, 0.5, 0.5), (0.0, 0.0, 0.0)])
def test_degenerate_normal_texels_stay_finite_and_bounded(make_engine, tmp_path, texel):
    plain = centre(make_engine, plate_stage(tmp_path / "plain.usda",
                                            {"roughness": ("Float", 0.4)}, 30, 10))
    got = centre(make_engine, normal_mapped(tmp_path, texel, "deg"))
    assert (got >= 0).all() and got.max() < 10 * plain.max()
    if texel == (0.5, 0.5, 0.5):          # decodes to ~0: the geometric normal is kept
        assert np.allclose(got, plain, rtol=2e-3)


def test_zero_area_uvs_under_a_normal_map_equal_unmapped(make_engine, tmp_path):
    plain = centre(make_engine, plate_stage(tmp_path / "plain.usda",
                                            {"roughness": ("Float", 0.4)}, 30, 10))
    # All st equal: no tangent frame from the UVs, none from the derivatives either.
    got = centre(make_engine, normal_mapped(tmp_path, (0.8, 0.5, 0.6), "zero_uv",
                                            st=[(0.5, 0.5)] * 4))
    assert np.allclose(got, plain, rtol=2e-3)


def test_nan_texels_are_sanitised(make_engine, tmp_path):
    tex = tmp_path / "nan.exr"
    img = np.full((4, 4, 3), 0.5, np.float32)
    img[1, 2] = np.nan
    img[2, 1] = np.inf
    write_exr(tex, img)

    def extra(stage):
        ps = UsdShade.Shader(stage.GetPrimAtPath("/Looks/M/PS"))
        t = UsdShade.Shader.Define(stage, "/Looks/M/D")
        t.CreateIdAttr("UsdUVTexture")
        t.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(str(tex))
        ps.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
            t.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Plate"))
        UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                UsdGeom.Tokens.vertex).Set(
            [(0, 0), (1, 0), (1, 1), (0, 1)])
    engine = make_engine(plate_stage(tmp_path / "n.usda", {}, 30, 0, extra=extra), samples=4)
    f = engine.render(None, camera="/cam", width=32, height=32)
    assert np.isfinite(f.aovs["color"]).all() and (f.aovs["color"] >= 0).all()


@pytest.mark.parametrize("intensity", [1e6, 1e-6])
def test_extreme_intensities(make_engine, tmp_path, intensity):
    def extra(stage):
        UsdLux.DistantLight(stage.GetPrimAtPath("/World/Sun")).GetIntensityAttr().Set(intensity)
    engine = make_engine(plate_stage(tmp_path / "i.usda", {}, 30, 0, extra=extra), samples=4)
    c = engine.render(None, camera="/cam", width=16, height=16).aovs["color"]
    assert np.isfinite(c).all()
    if intensity > 1:
        assert c[..., :3].max() <= 65000            # clamped below fp16 overflow, no Inf
    else:
        assert c[8, 8, :3].min() > 0                # no flush to zero


def sphere_over_plate(tmp_path, height, radius, name):
    def extra(stage):
        stage.RemovePrim("/World/Sun")
        light = UsdLux.SphereLight.Define(stage, "/World/Bulb")
        light.CreateIntensityAttr(1.0)
        light.CreateRadiusAttr(radius)
        light.CreateTreatAsPointAttr(radius == 0.0)
        light.AddTranslateOp().Set(Gf.Vec3d(0, 0, height))
    return plate_stage(tmp_path / name, {"useSpecularWorkflow": ("Int", 1),
                                         "specularColor": ("Color3f", (0, 0, 0)),
                                         "diffuseColor": ("Color3f", (1, 1, 1))}, 0, 0,
                       extra=extra)


@pytest.mark.parametrize("height,radius,bound", [
    (1e-6, 0.0, 1e9),            # a point light 1e-6 above the plane: bounded (1/d^2 floor)
    (0.1, 0.1, math.pi),         # touching the shading point: E <= pi L
    (0.05, 0.1, math.pi),        # intersecting
    (0.0, 0.2, math.pi),         # enclosing
])
def test_lights_near_surfaces_are_bounded(make_engine, tmp_path, height, radius, bound):
    path = sphere_over_plate(tmp_path, height, radius, f"s{height}_{radius}.usda")
    engine = make_engine(path, samples=1, color_target="f4")
    c = engine.render(None, camera="/cam", width=16, height=16).aovs["color"]
    assert np.isfinite(c).all() and (c >= 0).all()
    # The white Lambert plate shows E / pi; E <= pi L for a sphere of radiance L = 1.
    assert c[..., :3].max() * math.pi <= bound * (1 + 1e-3)
    if radius > 0 and height < radius:
        assert c[8, 8, 0] == pytest.approx(1.0, rel=1e-3)    # inside: the hemisphere glows


def test_too_many_lights_are_reported_not_silently_dropped(make_engine, tmp_path):
    def extra(stage):
        stage.RemovePrim("/World/Sun")
        for i in range(66):
            light = UsdLux.SphereLight.Define(stage, f"/World/L{i}")
            light.CreateIntensityAttr(0.1)
            light.AddTranslateOp().Set(Gf.Vec3d(0.03 * i - 0.9, 0, 2))
    engine = make_engine(plate_stage(tmp_path / "many.usda", {}, 0, 0, extra=extra), samples=1)
    c = engine.render(None, camera="/cam", width=16, height=16).aovs["color"]
    assert np.isfinite(c).all() and c[..., :3].max() > 0
    notes = [w for w in engine.warnings if "more than 64 sphere lights" in w]
    assert len(notes) == 1 and "/World/L64" in notes[0] and "/World/L65" in notes[0]
    assert "/World/L63," not in notes[0]
