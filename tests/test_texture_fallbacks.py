"""A UsdUVTexture whose file cannot be read returns its ``fallback`` as authored (the spec:
"fallback value used when texture can not be read"; not through scale and bias as Storm
does), and a normal map that cannot be read is no normal map - on the GL path and in the
reference renderer, with the one warning naming the file.

Each check renders a stage twice with real files and compares against a second stage that
says the same thing directly (a constant colour, no normal input), so the expected pixels
come from the renderer itself, not from this file."""
from __future__ import annotations

import numpy as np
import OpenImageIO as oiio
import pytest
from hdfx.engine import Engine, RenderSettings
from hdfx.reference.integrator import ReferenceRenderer
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

FALLBACK = (0.2, 0.4, 0.6, 1.0)


def _write_png(path, rgb8):
    spec = oiio.ImageSpec(rgb8.shape[1], rgb8.shape[0], 3, "uint8")
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), spec)
    out.write_image(np.ascontiguousarray(rgb8))
    out.close()


def _stage(path, colour: str = "const", normal: str = "none", light: bool = False):
    """A plate facing the camera. colour: "const" (FALLBACK as diffuseColor), "missing"
    (a texture with a missing file, fallback FALLBACK, scale 0.5 and bias 0.25);
    normal: "none", "missing" (a normal map texture with a missing file and the usual
    2/-1 scale and bias, default fallback) or "flat" (a real flat normal map)."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    mesh = UsdGeom.Mesh.Define(stage, "/Plate")
    mesh.CreatePointsAttr([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)])
    mesh.CreateFaceVertexCountsAttr([4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    mesh.CreateSubdivisionSchemeAttr("none")
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                             UsdGeom.Tokens.vertex).Set(
        [(0, 0), (1, 0), (1, 1), (0, 1)])
    mat = UsdShade.Material.Define(stage, "/M")
    ps = UsdShade.Shader.Define(stage, "/M/PS")
    ps.CreateIdAttr("UsdPreviewSurface")
    ps.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.6)
    reader = UsdShade.Shader.Define(stage, "/M/St")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("st")
    st_out = reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
    if colour == "const":
        ps.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*FALLBACK[:3]))
    else:
        tex = UsdShade.Shader.Define(stage, "/M/Colour")
        tex.CreateIdAttr("UsdUVTexture")
        tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set("./no_such_colour.png")
        tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(st_out)
        tex.CreateInput("fallback", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*FALLBACK))
        tex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(0.5, 0.5, 0.5, 1))
        tex.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(0.25, 0.25, 0.25, 0))
        ps.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
            tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
    if normal != "none":
        if normal == "flat":
            _write_png(path.parent / "flat_n.png", np.full((8, 8, 3), (128, 128, 255), np.uint8))
        nt = UsdShade.Shader.Define(stage, "/M/Normal")
        nt.CreateIdAttr("UsdUVTexture")
        nt.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(
            "./flat_n.png" if normal == "flat" else "./no_such_normal.png")
        nt.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("raw")
        nt.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(st_out)
        nt.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(2, 2, 2, 1))
        nt.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(-1, -1, -1, 0))
        ps.CreateInput("normal", Sdf.ValueTypeNames.Normal3f).ConnectToSource(
            nt.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
    mat.CreateSurfaceOutput().ConnectToSource(ps.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateFocalLengthAttr(35.0)
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 4))
    if light:
        lt = UsdLux.DistantLight.Define(stage, "/Sun")
        lt.AddRotateXYZOp().Set(Gf.Vec3f(-30, 20, 0))
        lt.CreateIntensityAttr(2.0)
        lt.CreateNormalizeAttr(True)
    stage.GetRootLayer().Save()
    return path


def _gl(make_engine, path, shading="full"):
    engine = make_engine(path, samples=1, shading=shading, color_target="f4")
    return engine, engine.render(None, camera="/cam", width=48, height=48).aovs["color"]


def test_missing_texture_returns_the_authored_fallback_gl(make_engine, tmp_path):
    engine, missing = _gl(make_engine, _stage(tmp_path / "m.usda", colour="missing"), "unlit")
    _, const = _gl(make_engine, _stage(tmp_path / "c.usda", colour="const"), "unlit")
    centre = missing[24, 24, :3]
    # not 0.5 * fallback + 0.25 (Storm's reading): the fallback itself
    assert np.allclose(centre, FALLBACK[:3], atol=2e-3), centre
    assert np.allclose(missing, const, atol=1e-5)
    warned = [w for w in engine.warnings if "no_such_colour.png" in w]
    # the material reader's "not found" and the texture load's "its fallback is used"
    assert len(warned) == 2 and any("fallback" in w for w in warned), engine.warnings


def test_missing_normal_map_is_no_normal_map_gl(make_engine, tmp_path):
    engine, missing = _gl(make_engine, _stage(tmp_path / "m.usda", normal="missing",
                                              light=True))
    _, plain = _gl(make_engine, _stage(tmp_path / "p.usda", light=True))
    _, flat = _gl(make_engine, _stage(tmp_path / "f.usda", normal="flat", light=True))
    lit = plain[24, 24, :3]
    assert lit.mean() > 0.05                               # a lit plate, not black
    # the missing map's fallback (0,0,0,1) through 2x-1 would be (-1,-1,-1): into the surface
    assert np.allclose(missing[..., :3], plain[..., :3], atol=1e-4)
    # a real flat map agrees inside the plate (its edges filter against the black border)
    assert np.allclose(flat[8:40, 8:40, :3], plain[8:40, 8:40, :3], atol=2e-2)
    warned = [w for w in engine.warnings if "no_such_normal.png" in w]
    # the same warnings as any missing texture, none added for the normal map
    assert len(warned) == 2, engine.warnings


def _reference(path):
    eng = Engine(settings=RenderSettings(samples=1))
    eng.open(str(path))
    try:
        frame = ReferenceRenderer(eng).render(None, camera="/cam", width=24, height=24,
                                              spp=4, seed=3)
        return frame.aovs["color"], list(eng.warnings)
    finally:
        eng.close()


@pytest.mark.parametrize("colour,normal", [("missing", "none"), ("const", "missing")])
def test_reference_follows_the_same_fallbacks(tmp_path, colour, normal):
    img, warnings = _reference(_stage(tmp_path / "a.usda", colour=colour, normal=normal,
                                      light=True))
    want, _ = _reference(_stage(tmp_path / "b.usda", light=True))
    assert want[..., :3].mean() > 0.02
    assert np.allclose(img, want, atol=1e-6)
    name = "no_such_colour.png" if colour == "missing" else "no_such_normal.png"
    assert any(name in w for w in warnings), warnings
