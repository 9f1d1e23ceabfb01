"""UsdUVTexture on the GL side: orientation, colour spaces, wrap modes, scale/bias, fallback,
UsdTransform2d. Images are written with OpenImageIO in tmp_path; the plate is seen by an
orthographic camera in unlit shading, so each pixel shows the texture's value directly."""
from __future__ import annotations

import numpy as np
import OpenImageIO as oiio
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade


def write_png(path, rgb8):
    """rgb8 (H,W,3) uint8 with row 0 the TOP of the image, as files store it."""
    spec = oiio.ImageSpec(rgb8.shape[1], rgb8.shape[0], 3, "uint8")
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), spec)
    out.write_image(np.ascontiguousarray(rgb8))
    out.close()


def srgb_decode(c):
    c = np.asarray(c, float)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def plate(tmp_path, tex_file, st_range=(0.0, 1.0), name="t.usda", **tex_inputs):
    """A 2x2-unit plate with st from st_range[0] to st_range[1] on both axes."""
    p = tmp_path / name
    stage = Usd.Stage.CreateNew(str(p))
    mesh = UsdGeom.Mesh.Define(stage, "/Plate")
    mesh.CreatePointsAttr([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)])
    mesh.CreateFaceVertexCountsAttr([4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    mesh.CreateSubdivisionSchemeAttr("none")
    a, b = st_range
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                  UsdGeom.Tokens.vertex)
    st.Set([(a, a), (b, a), (b, b), (a, b)])
    mat = UsdShade.Material.Define(stage, "/M")
    ps = UsdShade.Shader.Define(stage, "/M/PS")
    ps.CreateIdAttr("UsdPreviewSurface")
    tex = UsdShade.Shader.Define(stage, "/M/Tex")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(str(tex_file))
    reader = UsdShade.Shader.Define(stage, "/M/St")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("st")
    st_out = reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
    xform = tex_inputs.pop("transform", None)
    if xform is not None:
        t2d = UsdShade.Shader.Define(stage, "/M/Xf")
        t2d.CreateIdAttr("UsdTransform2d")
        t2d.CreateInput("in", Sdf.ValueTypeNames.Float2).ConnectToSource(st_out)
        for k, (tn, v) in xform.items():
            t2d.CreateInput(k, getattr(Sdf.ValueTypeNames, tn)).Set(v)
        st_out = t2d.CreateOutput("result", Sdf.ValueTypeNames.Float2)
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(st_out)
    for k, (tn, v) in tex_inputs.items():
        tex.CreateInput(k, getattr(Sdf.ValueTypeNames, tn)).Set(v)
    rgb = tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    ps.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(rgb)
    mat.CreateSurfaceOutput().ConnectToSource(ps.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(20.0)
    cam.CreateVerticalApertureAttr(20.0)
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 10))
    stage.GetRootLayer().Save()
    return p


@pytest.fixture
def quadrants(tmp_path):
    """Four 32x32 quadrants: top-left red, top-right green, bottom-left blue, bottom-right
    white (big enough that bilinear filtering leaves quadrant interiors exact)."""
    q = np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]], np.uint8)
    img = np.repeat(np.repeat(q, 32, axis=0), 32, axis=1)
    path = tmp_path / "quad.png"
    write_png(path, img)
    return path


def render(make_engine, stage, size=40):
    engine = make_engine(stage, samples=1, shading="unlit", color_target="f4")
    f = engine.render(None, camera="/cam", width=size, height=size)
    return engine, f.aovs["color"][..., :3]


def test_orientation_and_srgb_decode(make_engine, tmp_path, quadrants):
    engine, c = render(make_engine, plate(tmp_path, quadrants, sourceColorSpace=("Token", "auto")))
    # st (0,0) is the image's lower-left: the blue texel; the top-left pixel is red.
    assert np.allclose(c[5, 5], (1, 0, 0), atol=2e-3)
    assert np.allclose(c[5, 34], (0, 1, 0), atol=2e-3)
    assert np.allclose(c[34, 5], (0, 0, 1), atol=2e-3)
    assert np.allclose(c[34, 34], (1, 1, 1), atol=2e-3)
    assert engine.registry.take_counters().get("textures", 0) == 0   # counted at first frame


def test_raw_vs_srgb_mid_grey(make_engine, tmp_path):
    path = tmp_path / "grey.png"
    write_png(path, np.full((4, 4, 3), 128, np.uint8))
    _, raw = render(make_engine, plate(tmp_path, path, name="raw.usda",
                                       sourceColorSpace=("Token", "raw")))
    _, srgb = render(make_engine, plate(tmp_path, path, name="srgb.usda",
                                        sourceColorSpace=("Token", "sRGB")))
    assert raw[20, 20] == pytest.approx([128 / 255] * 3, abs=1e-3)
    assert srgb[20, 20] == pytest.approx([float(srgb_decode(128 / 255))] * 3, abs=1e-3)


@pytest.mark.parametrize("mode", ["repeat", "mirror", "clamp", "black"])
def test_wrap_modes(make_engine, tmp_path, quadrants, mode):
    """st from -1 to 2: three tiles across; the centre tile is the image itself."""
    stage = plate(tmp_path, quadrants, st_range=(-1.0, 2.0), name=f"{mode}.usda",
                  wrapS=("Token", mode), wrapT=("Token", mode),
                  sourceColorSpace=("Token", "raw"))
    _, c = render(make_engine, stage, size=60)
    assert np.isfinite(c).all()
    # 60 px for st -1..2: 20 px per tile. Pixel (5, 5) is st (-0.725, 1.725), in the
    # top-left tile; pixel (25, 25) is st (0.275, 0.725), the image's own top-left quadrant.
    tl = c[5, 5]
    mid_tl = c[25, 25]
    if mode == "repeat":
        assert np.allclose(tl, mid_tl, atol=1e-3)
    elif mode == "mirror":
        # Mirrored: u -0.725 -> 0.725 (right half), v 1.725 -> 0.275 (bottom half): white.
        assert np.allclose(tl, (1, 1, 1), atol=1e-3)
    elif mode == "clamp":
        assert np.allclose(tl, (1, 0, 0), atol=1e-3)      # clamped to the corner: red
    else:
        assert np.allclose(tl, 0, atol=1e-3)              # outside [0,1]: transparent black
    assert np.allclose(mid_tl, (1, 0, 0), atol=1e-3)


def test_scale_bias_and_missing_file_fallback(make_engine, tmp_path, quadrants):
    stage = plate(tmp_path, quadrants, sourceColorSpace=("Token", "raw"),
                  scale=("Float4", (0.5, 0.5, 0.5, 1)), bias=("Float4", (0.25, 0.0, 0.0, 0)))
    _, c = render(make_engine, stage)
    assert np.allclose(c[34, 34], (0.75, 0.5, 0.5), atol=2e-3)     # white * 0.5 + bias
    missing = plate(tmp_path, tmp_path / "nope.png", name="missing.usda",
                    fallback=("Float4", (0.2, 0.4, 0.6, 1)))
    engine, c = render(make_engine, missing)
    assert np.allclose(c[20, 20], (0.2, 0.4, 0.6), atol=1e-3)
    assert any("nope.png" in w for w in engine.warnings)


def test_transform2d_rotates_st(make_engine, tmp_path, quadrants):
    """Rotating st by 90 degrees about the origin then translating by (1, 0) maps the plate's
    lower-left corner region onto the image's lower-right texel (white)."""
    stage = plate(tmp_path, quadrants, sourceColorSpace=("Token", "raw"),
                  transform={"rotation": ("Float", 90.0), "translation": ("Float2", (1.0, 0.0))})
    _, c = render(make_engine, stage)
    # st' = (1 - t, s): at st (0.125, 0.125) -> (0.875, 0.125): bottom-right texel = white.
    assert np.allclose(c[34, 5], (1, 1, 1), atol=2e-3)
    # at st (0.875, 0.875) -> (0.125, 0.875): top-left texel = red.
    assert np.allclose(c[5, 34], (1, 0, 0), atol=2e-3)


def test_custom_st_and_colour_primvars(make_engine, tmp_path, quadrants):
    """A texture reading st from primvar 'uv1' and a diffuseColor reader of primvar 'tint':
    the vertex data carries what the bound material reads."""
    stage_path = plate(tmp_path, quadrants, sourceColorSpace=("Token", "raw"))
    stage = Usd.Stage.Open(str(stage_path))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Plate"))
    api = UsdGeom.PrimvarsAPI(mesh)
    st = api.GetPrimvar("st").Get()
    api.RemovePrimvar("st")
    # uv1 mirrors u: the red quadrant moves to the top-right.
    api.CreatePrimvar("uv1", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex).Set(
        [(1 - s, t) for s, t in st])
    UsdShade.Shader(stage.GetPrimAtPath("/M/St")).GetInput("varname").Set("uv1")
    stage.GetRootLayer().Save()
    _, c = render(make_engine, stage_path)
    assert np.allclose(c[5, 34], (1, 0, 0), atol=2e-3)        # red, now top-right
    # A second material: diffuseColor from primvar 'tint' (uniform per face: green).
    p2 = tmp_path / "tint.usda"
    st2 = Usd.Stage.CreateNew(str(p2))
    m = UsdGeom.Mesh.Define(st2, "/Plate")
    m.CreatePointsAttr([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)])
    m.CreateFaceVertexCountsAttr([4])
    m.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    UsdGeom.PrimvarsAPI(m).CreatePrimvar("tint", Sdf.ValueTypeNames.Color3fArray,
                                         UsdGeom.Tokens.uniform).Set([(0.0, 1.0, 0.0)])
    mat = UsdShade.Material.Define(st2, "/M")
    ps = UsdShade.Shader.Define(st2, "/M/PS")
    ps.CreateIdAttr("UsdPreviewSurface")
    rd = UsdShade.Shader.Define(st2, "/M/Tint")
    rd.CreateIdAttr("UsdPrimvarReader_float3")
    rd.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("tint")
    ps.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
        rd.CreateOutput("result", Sdf.ValueTypeNames.Float3))
    mat.CreateSurfaceOutput().ConnectToSource(ps.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(m.GetPrim()).Bind(mat)
    cam = UsdGeom.Camera.Define(st2, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(20.0)
    cam.CreateVerticalApertureAttr(20.0)
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 10))
    st2.GetRootLayer().Save()
    _, c2 = render(make_engine, p2)
    assert np.allclose(c2[20, 20], (0, 1, 0), atol=1e-3)
