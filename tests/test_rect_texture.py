"""RectLight inputs:texture:file: a rect light whose texture is red on its left half and
green on its right. The diffuse irradiance of a Lambert plate is the texture's mean times
the rect form factor (the numpy twin, materials/lights.py), and a glossy metal plate seen
straight down reflects, under each point, the texel right above it: red where the light's
+X side is (the schema puts st (0, 0) at the light's +X, +Y corner)."""
from __future__ import annotations

import math

import numpy as np
import OpenImageIO as oiio
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux
from stages import quad

from hdfx.materials.lights import (rect_texture_st, rect_texture_texel,
                                   textured_rect_light_irradiance)

H = 1.0          # the light's height above the plate


def half_texture(path) -> np.ndarray:
    """64 x 32: columns s < 0.5 red, s >= 0.5 green; returned with row 0 at t = 0."""
    px = np.zeros((32, 64, 3), np.float32)
    px[:, :32, 0] = 1.0
    px[:, 32:, 1] = 1.0
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(64, 32, 3, "uint8"))
    out.write_image((px * 255).astype(np.uint8))
    out.close()
    return px[::-1]


def stage(tmp_path, name, inputs, texture) -> str:
    p = tmp_path / name
    st = Usd.Stage.CreateNew(str(p))
    quad(st, "/Plate", -2, 2, -2, 2, 0, inputs)
    light = UsdLux.RectLight.Define(st, "/Panel")
    light.CreateIntensityAttr(2.0)
    light.CreateWidthAttr(1.0)
    light.CreateHeightAttr(0.5)
    if texture is not None:
        light.CreateTextureFileAttr(Sdf.AssetPath(str(texture)))
    UsdLux.ShadowAPI.Apply(light.GetPrim()).CreateShadowEnableAttr(False)
    light.AddTranslateOp().Set(Gf.Vec3d(0, 0, H))       # unrotated: emits along -Z, down
    cam = UsdGeom.Camera.Define(st, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(20.0)
    cam.CreateVerticalApertureAttr(20.0)
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 10))
    st.GetRootLayer().Save()
    return str(p)


def pixel_xy(col, row, n=40):
    return ((col + 0.5) / n * 2.0 - 1.0, 1.0 - (row + 0.5) / n * 2.0)


def test_rect_light_texture(make_engine, tmp_path):
    tex = tmp_path / "halves.png"
    pixels = half_texture(tex)
    lambert = {"useSpecularWorkflow": ("Int", 1), "specularColor": ("Color3f", (0, 0, 0)),
               "diffuseColor": ("Color3f", (1, 1, 1))}
    e = make_engine(stage(tmp_path, "d.usda", lambert, tex), samples=1, color_target="f4")
    img = e.render(None, camera="/cam", width=40, height=40).aovs["color"]
    assert not [w for w in e.warnings if "halves.png" in w]
    for col, row in ((20, 20), (5, 12), (33, 30)):
        x, y = pixel_xy(col, row)
        want = textured_rect_light_irradiance(2.0, pixels, (0, 0, H), (0.5, 0, 0),
                                              (0, 0.25, 0), (0, 0, -1), (x, y, 0), (0, 0, 1))
        np.testing.assert_allclose(img[row, col, :3], want / math.pi, rtol=0.01, atol=1e-5)
    assert img[20, 20, 2] == 0 and img[20, 20, 0] > 0.05
    # Without the texture: the same form factor at full radiance (the mean was 0.5 0.5 0).
    plain = make_engine(stage(tmp_path, "p.usda", lambert, None), samples=1,
                        color_target="f4").render(None, camera="/cam", width=40,
                                                  height=40).aovs["color"]
    np.testing.assert_allclose(img[20, 20, :2], 0.5 * plain[20, 20, :2], rtol=1e-3)

    # Specular: a glossy metal plate; the orthographic view's mirror ray goes straight up,
    # so a point under the light reflects the texel above it.
    metal = {"metallic": ("Float", 1.0), "roughness": ("Float", 0.3),
             "diffuseColor": ("Color3f", (1, 1, 1))}
    spec = make_engine(stage(tmp_path, "s.usda", metal, tex), samples=1,
                       color_target="f4").render(None, camera="/cam", width=40,
                                                 height=40).aovs["color"]
    for col in (12, 16, 24, 28):                      # x = -0.375, -0.175, 0.225, 0.425
        x, y = pixel_xy(col, 20)
        texel = rect_texture_texel(pixels, rect_texture_st((0, 0, H), (0.5, 0, 0),
                                                           (0, 0.25, 0), (x, y, H)))
        got = spec[20, col, :3]
        assert got.max() > 1e-3
        # Red above x > 0 (the light's +X: s < 0.5), green above x < 0.
        assert np.argmax(got) == np.argmax(texel) == (0 if x > 0 else 1), (x, got, texel)
        assert got[1 - np.argmax(texel)] < 0.02 * got.max()    # filtering: a trace
