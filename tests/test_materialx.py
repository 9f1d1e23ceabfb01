"""MaterialX looks (usd/materialx.py): the .mtlx document referenced from USD and the same
look flattened in USD give the same network and the same pixels; both equal the
UsdPreviewSurface written by hand from the documented mapping, on the GL path and in the
reference renderer; losses are warned once; a broken document is warned."""
from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hdfx.engine import Engine, RenderSettings
from hdfx.reference.integrator import ReferenceRenderer
from hdfx.usd.material_reader import read_material
from pxr import Gf, Sdf, Usd, UsdShade

ASSETS = Path(__file__).resolve().parents[1] / "usd_scenes" / "assets"
STAGE = ASSETS / "materialx_look.usda"
LOOKS = "/World/Looks"


def _copy(tmp_path) -> Path:
    """The look stage, its .mtlx and the textures it points at, in tmp_path."""
    d = tmp_path / "assets"
    shutil.copytree(ASSETS, d, ignore=shutil.ignore_patterns("*.py"))
    shutil.copytree(ASSETS.parent / "sample_shot" / "textures",
                    tmp_path / "sample_shot" / "textures")
    return d / "materialx_look.usda"


def _strip(value):
    """An InputValue without the prim paths that name where it came from."""
    if value.kind == "texture":
        t = value.texture
        return replace(value, texture=replace(t, prim_path="", anchor=None,
                                              asset_path=str(Path(t.resolved_path).resolve()),
                                              resolved_path=""))
    return value


def _net(stage, path):
    return read_material(UsdShade.Material(stage.GetPrimAtPath(path)))


def test_document_and_flattened_networks_agree_with_the_mapping():
    stage = Usd.Stage.Open(str(STAGE))
    doc, flat = _net(stage, LOOKS + "/BrickDoc"), _net(stage, LOOKS + "/BrickFlat")
    assert doc.surface == flat.surface == "UsdPreviewSurface"
    assert doc.warnings == () and flat.warnings == ()
    for name, value in flat.inputs:
        assert _strip(doc.input(name)) == _strip(value), name
    base = flat.input("diffuseColor")
    assert base.kind == "texture" and base.texture.scale == pytest.approx((0.9, 0.9, 0.9, 1))
    assert base.texture.source_color_space == "sRGB"
    n = flat.input("normal")
    assert n.kind == "texture" and n.texture.scale[:3] == (2, 2, 2) and n.texture.bias[0] == -1
    assert flat.input("roughness").value == pytest.approx((0.55,))
    blue = _net(stage, LOOKS + "/BlueMetal")
    assert blue.input("diffuseColor").value == pytest.approx((0.25, 0.45, 0.9))
    assert blue.input("metallic").value == pytest.approx((1.0,))
    assert blue.input("clearcoat").value == pytest.approx((0.6,))
    assert blue.input("clearcoatRoughness").value == pytest.approx((0.05,))
    gold = _net(stage, LOOKS + "/Gold")
    assert gold.input("diffuseColor").value == pytest.approx((0.9, 0.65, 0.25))


def _hand_written_preview(stage):
    """The documented mapping of the brick look, written as a UsdPreviewSurface."""
    mat = UsdShade.Material.Define(stage, LOOKS + "/BrickPreview")
    ps = UsdShade.Shader.Define(stage, LOOKS + "/BrickPreview/PS")
    ps.CreateIdAttr("UsdPreviewSurface")
    rd = UsdShade.Shader.Define(stage, LOOKS + "/BrickPreview/St")
    rd.CreateIdAttr("UsdPrimvarReader_float2")
    rd.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("st")
    st = rd.CreateOutput("result", Sdf.ValueTypeNames.Float2)
    for name, f, space, scale, bias in (
            ("Colour", "brick_diffuse.png", "sRGB", (0.9, 0.9, 0.9, 1), (0, 0, 0, 0)),
            ("Normal", "brick_normal.png", "raw", (2, 2, 2, 1), (-1, -1, -1, 0))):
        t = UsdShade.Shader.Define(stage, f"{LOOKS}/BrickPreview/{name}")
        t.CreateIdAttr("UsdUVTexture")
        t.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(f"../sample_shot/textures/{f}")
        t.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set(space)
        t.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("repeat")
        t.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("repeat")
        t.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*scale))
        t.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*bias))
        t.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(st)
        out = t.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
        target = "diffuseColor" if name == "Colour" else "normal"
        ps.CreateInput(target, Sdf.ValueTypeNames.Color3f if name == "Colour"
                       else Sdf.ValueTypeNames.Normal3f).ConnectToSource(out)
    ps.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.55)
    ps.CreateInput("ior", Sdf.ValueTypeNames.Float).Set(1.5)
    mat.CreateSurfaceOutput().ConnectToSource(ps.ConnectableAPI(), "surface")
    return mat


def _variant(tmp_path, name, look):
    """The look stage with every ball bound to ``look``."""
    src = _copy(tmp_path / name)
    stage = Usd.Stage.Open(str(src))
    if look == "BrickPreview":
        _hand_written_preview(stage)
    mat = UsdShade.Material(stage.GetPrimAtPath(f"{LOOKS}/{look}"))
    for ball in ("BallDoc", "BallFlat", "BallOpenPBR", "BallPreview"):
        UsdShade.MaterialBindingAPI(stage.GetPrimAtPath(f"/World/{ball}")).Bind(mat)
    stage.GetRootLayer().Save()
    return src


@pytest.mark.parametrize("renderer", ["gl", "reference"])
def test_mapped_looks_render_like_the_hand_written_preview_surface(tmp_path, renderer):
    images = {}
    for look in ("BrickDoc", "BrickFlat", "BrickPreview"):
        eng = Engine(settings=RenderSettings(samples=1, color_target="f4"))
        eng.open(str(_variant(tmp_path, look, look)))
        try:
            if renderer == "gl":
                img = eng.render(None, camera="main_cam", width=96, height=64).aovs["color"]
            else:
                img = ReferenceRenderer(eng).render(None, camera="main_cam", width=48,
                                                    height=32, spp=2, seed=5).aovs["color"]
            assert not [w for w in eng.warnings if "MaterialX" in w or "mtlx" in w], \
                eng.warnings
        finally:
            eng.close()
        images[look] = img
    assert images["BrickPreview"][..., :3].std() > 0.02       # a textured image
    for look in ("BrickDoc", "BrickFlat"):
        assert np.abs(images[look] - images["BrickPreview"]).max() < 1e-4, look


def test_losses_are_warned_once_per_material(make_engine, tmp_path):
    src = _copy(tmp_path)
    stage = Usd.Stage.Open(str(src))
    ss = UsdShade.Shader(stage.GetPrimAtPath(LOOKS + "/BrickFlat/Brick_SS"))
    ss.CreateInput("transmission", Sdf.ValueTypeNames.Float).Set(0.4)
    ss.CreateInput("sheen", Sdf.ValueTypeNames.Float).Set(0.2)
    stage.GetRootLayer().Save()
    eng = make_engine(src, samples=1)
    for t in (1, 2):
        eng.render(t, camera="main_cam", width=32, height=24)
    lost = [w for w in eng.warnings if "loses" in w]
    assert len(lost) == 1 and "transmission" in lost[0] and "sheen" in lost[0], lost


def test_broken_document_is_warned_and_falls_back(tmp_path):
    src = _copy(tmp_path)
    (src.parent / "looks.mtlx").write_text("<materialx version=\"1.39\"><image name=")
    stage = Usd.Stage.Open(str(src))
    net = _net(stage, LOOKS + "/BrickDoc")
    assert net.surface == "fallback"
    assert any("looks.mtlx" in w and "cannot be read" in w for w in net.warnings), net.warnings


def test_pattern_nodes_fold_into_textures_and_primvars(tmp_path):
    text = '''#usda 1.0
def Material "M"
{
    token outputs:mtlx:surface.connect = </M/SS.outputs:out>
    def Shader "SS"
    {
        uniform token info:id = "ND_standard_surface_surfaceshader"
        color3f inputs:base_color.connect = </M/Mul.outputs:out>
        float inputs:specular_roughness.connect = </M/Rough.outputs:out>
        color3f inputs:emission_color.connect = </M/Geo.outputs:out>
        float inputs:emission = 2
        token outputs:out
    }
    def Shader "Tile"
    {
        uniform token info:id = "ND_tiledimage_color3"
        asset inputs:file = @tile.png@
        float2 inputs:uvtiling = (4, 2)
        string inputs:uaddressmode = "mirror"
        color3f outputs:out
    }
    def Shader "Mul"
    {
        uniform token info:id = "ND_multiply_color3"
        color3f inputs:in1.connect = </M/Tile.outputs:out>
        color3f inputs:in2 = (0.5, 0.25, 1)
        color3f outputs:out
    }
    def Shader "Rough"
    {
        uniform token info:id = "ND_constant_float"
        float inputs:value = 0.7
        float outputs:out
    }
    def Shader "Geo"
    {
        uniform token info:id = "ND_geompropvalue_color3"
        string inputs:geomprop = "displayColor"
        color3f outputs:out
    }
}
'''
    (tmp_path / "m.usda").write_text(text)
    net = _net(Usd.Stage.Open(str(tmp_path / "m.usda")), "/M")
    base = net.input("diffuseColor")
    assert base.kind == "texture"
    assert base.texture.scale == pytest.approx((0.5, 0.25, 1.0, 1.0))   # 0.8 x ... folded
    assert base.texture.st.transform.scale == pytest.approx((4, 2))
    assert base.texture.wrap_s == "mirror" and base.texture.wrap_t == "repeat"
    assert net.input("roughness").value == pytest.approx((0.7,))
    em = net.input("emissiveColor")
    assert em.kind == "primvar" and em.primvar == "displayColor"


USD_WG_MTLX = (Path(__file__).resolve().parents[2] / "shared" / "usd-wg" / "test_assets"
               / "TextureCoordinateTest" / "TextureCoordinateTestMaterialX.usda")


@pytest.mark.skipif(not USD_WG_MTLX.is_file(), reason="usd-wg corpus not present")
def test_usd_wg_materialx_scope_reference(make_engine):
    """The corpus asset references a whole .mtlx Materials scope; its meshes bind materials
    that exist only in the document (usdMtlx would compose them): they are read from it."""
    eng = make_engine(USD_WG_MTLX, samples=1, color_target="f4")
    c = eng.render(None, width=120, height=90, aovs=("color", "primId"))
    mats = {p.path: p.network for p in eng.index.prims_of(
        __import__("hdfx.index.prims", fromlist=["Material"]).Material)}
    back = mats["/Asset/Materials/MaterialX/Materials/BackPlaneMat"]
    assert back.surface == "UsdPreviewSurface"
    assert back.input("diffuseColor").value == pytest.approx((0.16, 0.16, 0.16), abs=1e-6)
    top = mats["/Asset/Materials/MaterialX/Materials/TopLeftMat"]
    assert top.input("diffuseColor").kind == "texture"
    assert not [w for w in eng.warnings if "mtlx" in w.lower() or "MaterialX" in w]
    # the cards show the white template, not their yellow/red/blue/green displayColor
    ids = c.aovs["primId"][..., 0]
    names = eng.prim_id_map()
    card = [i for i, p in names.items() if "TopLeft" in p]
    px = c.aovs["color"][np.isin(ids, card), :3]
    assert len(px) > 50
    med = np.median(px, 0)
    assert med.min() > 0.5 * med.max()                 # neutral, not displayColor yellow


def test_usd_preview_nodes_inside_a_document(tmp_path):
    """A .mtlx document made of MaterialX's own UsdPreviewSurface / UsdUVTexture /
    UsdPrimvarReader definitions maps one to one (and validates clean)."""
    tex = ASSETS.parent / "sample_shot" / "textures" / "brick_diffuse.png"
    (tmp_path / "uv.mtlx").write_text(f'''<?xml version="1.0"?>
<materialx version="1.39">
  <UsdPrimvarReader name="st_reader" type="vector2">
    <input name="varname" type="string" value="uv" />
  </UsdPrimvarReader>
  <UsdUVTexture name="tex" type="multioutput">
    <input name="file" type="filename" value="{tex}" />
    <input name="st" type="vector2" nodename="st_reader" />
    <input name="scale" type="color4" value="0.5, 0.25, 1, 1" />
    <input name="wrapS" type="string" value="mirror" />
  </UsdUVTexture>
  <UsdPreviewSurface name="PS" type="surfaceshader">
    <input name="diffuseColor" type="color3" nodename="tex" output="rgb" />
    <input name="roughness" type="float" value="0.3" />
  </UsdPreviewSurface>
  <surfacematerial name="M" type="material">
    <input name="surfaceshader" type="surfaceshader" nodename="PS" />
  </surfacematerial>
</materialx>
''')
    (tmp_path / "s.usda").write_text('#usda 1.0\ndef Material "M" (references = '
                                     '@./uv.mtlx@</MaterialX/Materials/M>)\n{\n}\n')
    net = _net(Usd.Stage.Open(str(tmp_path / "s.usda")), "/M")
    assert net.warnings == (), net.warnings
    d = net.input("diffuseColor")
    assert d.kind == "texture" and d.texture.scale == pytest.approx((0.5, 0.25, 1, 1))
    assert d.texture.wrap_s == "mirror" and d.texture.st.primvar == "uv"
    assert net.input("roughness").value == pytest.approx((0.3,))
