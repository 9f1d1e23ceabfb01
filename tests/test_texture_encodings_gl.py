"""Texture packaging and encodings on the GL path: a texture inside a .usdz package renders
its texels (read through the asset resolver, the loose file deleted), and one normal map in
three encodings (8-bit with scale 2 / bias -1, float with scale 1 / bias 0, 16-bit with
scale 4 / bias -2) gives the same lit image."""
from __future__ import annotations

import numpy as np
import OpenImageIO as oiio
from pxr import Sdf, Usd, UsdGeom, UsdShade, UsdUtils

from test_primvar_readers import INPUT_TYPES, plate_stage
from test_textures_gl import plate, render, write_png


def test_usdz_packaged_texture_renders_its_texels(make_engine, tmp_path):
    src = tmp_path / "src"
    (src / "textures").mkdir(parents=True)
    q = np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]], np.uint8)
    write_png(src / "textures" / "quad.png", np.repeat(np.repeat(q, 32, axis=0), 32, axis=1))
    layer = plate(src, "./textures/quad.png", sourceColorSpace=("Token", "raw"))
    package = tmp_path / "plate.usdz"
    assert UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(layer)), str(package))
    (src / "textures" / "quad.png").unlink()         # only the packaged copy remains
    layer.unlink()
    engine, c = render(make_engine, package)
    assert np.allclose(c[5, 5], (1, 0, 0), atol=2e-3)
    assert np.allclose(c[5, 34], (0, 1, 0), atol=2e-3)
    assert np.allclose(c[34, 5], (0, 0, 1), atol=2e-3)
    assert np.allclose(c[34, 34], (1, 1, 1), atol=2e-3)
    assert not any("quad.png" in w for w in engine.warnings)


def normal_field(size=64) -> np.ndarray:
    """(H, W, 3) unit tangent-space normals, row 0 at the top as files store them."""
    y, x = np.mgrid[0:size, 0:size] + 0.5
    n = np.stack([0.5 * np.sin(2 * np.pi * x / size), 0.3 * np.cos(2 * np.pi * y / size),
                  np.ones_like(x)], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def write(path, pixels, fmt):
    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], 3, fmt)
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), spec)
    out.write_image(np.ascontiguousarray(pixels))
    out.close()


def normal_mapped(tmp_path, name, file, scale, bias):
    st = {"st": (Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex,
                 [(0, 0), (1, 0), (1, 1), (0, 1)])}
    path = plate_stage(tmp_path / f"{name}.usda", {"roughness": 0.35}, primvars=st)
    stage = Usd.Stage.Open(str(path))
    t = UsdShade.Shader.Define(stage, "/M/N")
    t.CreateIdAttr("UsdUVTexture")
    t.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(str(file))
    t.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("raw")
    # The field is periodic: repeat (the default, black, would differ at the border by
    # design: the border is black *before* scale and bias).
    for wrap in ("wrapS", "wrapT"):
        t.CreateInput(wrap, Sdf.ValueTypeNames.Token).Set("repeat")
    t.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set((*scale, 1.0))
    t.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set((*bias, 0.0))
    UsdShade.Shader(stage.GetPrimAtPath("/M/PS")).CreateInput(
        "normal", INPUT_TYPES["normal"]).ConnectToSource(
        t.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
    stage.GetRootLayer().Save()
    return path


def test_three_encodings_of_one_normal_map_give_the_same_image(make_engine, tmp_path):
    n = normal_field()
    write(tmp_path / "n8.png", np.round((n * 0.5 + 0.5) * 255).astype(np.uint8), "uint8")
    write(tmp_path / "nf.exr", n.astype(np.float32), "float")
    write(tmp_path / "n16.png", np.round((n * 0.25 + 0.5) * 65535).astype(np.uint16), "uint16")
    images = []
    for name, file, scale, bias in (("n8", "n8.png", (2, 2, 2), (-1, -1, -1)),
                                    ("nf", "nf.exr", (1, 1, 1), (0, 0, 0)),
                                    ("n16", "n16.png", (4, 4, 4), (-2, -2, -2))):
        engine = make_engine(normal_mapped(tmp_path, name, tmp_path / file, scale, bias),
                             samples=1, color_target="f4")
        c = engine.render(None, camera="/cam", width=64, height=64).aovs["color"][..., :3]
        assert np.isfinite(c).all() and not any(file in w for w in engine.warnings)
        images.append(c)
    flat = make_engine(plate_stage(tmp_path / "flat.usda", {"roughness": 0.35}), samples=1,
                       color_target="f4").render(None, camera="/cam", width=64,
                                                 height=64).aovs["color"][..., :3]
    peak = images[1].max()
    assert np.abs(images[1] - flat).max() > 0.1 * peak          # the map changes the image
    # 8 bits quantize the normal by up to 1/255 (about 0.2 degrees), which moves the
    # roughness-0.35 highlight by a few percent at its steepest; 16 bits (uploaded as half
    # floats) by ~1e-3. Measured: 8-bit max 2.9% / mean 0.08%, 16-bit max 0.6% / mean 0.02%.
    for other, max_tol in ((images[0], 0.04), (images[2], 0.01)):
        assert np.abs(other - images[1]).max() < max_tol * peak
        assert np.abs(other - images[1]).mean() < 0.002 * peak
