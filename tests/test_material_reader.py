"""UsdShade material reading: hdfx.usd.material_reader -> hdfx.materials.network.

Every stage is built here (usda text in tmp_path or in memory); the only external file is the
usd-wg Teapot, and that test is skipped when the asset is absent.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdShade

from hdfx.materials.network import (
    PREVIEW_SURFACE_DEFAULTS, InputValue, MaterialNetwork, StSource, Transform2d,
)
from hdfx.usd.material_reader import (
    MATERIALX_WARNING, bound_material, read_material, subset_materials, time_varying_inputs,
)

TEAPOT = Path(__file__).resolve().parents[2] / "shared" / "usd-wg" / "full_assets" / "Teapot"
HEADER = "#usda 1.0\n"


def stage_from(text: str, tmp_path: Path | None = None, name: str = "scene.usda") -> Usd.Stage:
    """A stage from usda text: in memory, or as a file under tmp_path (real identifiers)."""
    if tmp_path is None:
        layer = Sdf.Layer.CreateAnonymous(".usda")
        assert layer.ImportFromString(HEADER + text)
        return Usd.Stage.Open(layer)
    path = tmp_path / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(HEADER + text)
    return Usd.Stage.Open(str(path))


def material(stage: Usd.Stage, path: str = "/M") -> UsdShade.Material:
    mat = UsdShade.Material(stage.GetPrimAtPath(path))
    assert mat
    return mat


def read(stage: Usd.Stage, path: str = "/M", time=Usd.TimeCode.Default()) -> MaterialNetwork:
    return read_material(material(stage, path), time)


def has_warning(net: MaterialNetwork, *fragments: str) -> bool:
    return any(all(f in w for f in fragments) for w in net.warnings)


def preview(body: str, extra: str = "", mat_body: str = "") -> str:
    """A Material /M whose universal surface is the UsdPreviewSurface /M/PS."""
    return f'''
def Material "M"
{{
    token outputs:surface.connect = </M/PS.outputs:surface>
{mat_body}
    def Shader "PS"
    {{
        uniform token info:id = "UsdPreviewSurface"
{body}
        token outputs:surface
    }}
{extra}
}}
'''


# ----------------------------------------------------------------------------- basics
def test_defaults_filled_for_an_empty_preview_surface():
    net = read(stage_from(preview("")))
    assert net.surface == "UsdPreviewSurface"
    assert net.surface_prim == "/M/PS"
    assert net.render_context == ""
    assert net.warnings == ()
    names = [name for name, _ in net.inputs]
    assert names == sorted(PREVIEW_SURFACE_DEFAULTS) and len(names) == 14
    for name, value in net.inputs:
        assert value == InputValue.constant(PREVIEW_SURFACE_DEFAULTS[name])
    assert net.input("diffuseColor").value == (0.18, 0.18, 0.18)
    assert net.input("clearcoatRoughness").value == (0.01,)
    assert net.input("ior").value == (1.5,)
    assert net.input("normal").value == (0.0, 0.0, 1.0)
    assert net.input("occlusion").value == (1.0,)
    assert net.opacity_mode == "transparent"
    with pytest.raises(KeyError):
        net.input("notAnInput")
    hash(net)   # frozen and hashable: usable as a cache key


def test_constants():
    net = read(stage_from(preview('''
        color3f inputs:diffuseColor = (1, 0.5, 0.25)
        color3f inputs:emissiveColor = (2, 3, 4)
        float inputs:roughness = 0.3
        float inputs:metallic = 1
        int inputs:useSpecularWorkflow = 1
        color3f inputs:specularColor = (0.04, 0.05, 0.06)
        float inputs:ior = 1.33
        float inputs:opacity = 0.4
        float inputs:opacityThreshold = 0.2
        normal3f inputs:normal = (0, 1, 0)
        token inputs:opacityMode = "presence"
''')))
    assert net.warnings == ()
    assert net.input("diffuseColor").value == (1.0, 0.5, 0.25)
    assert net.input("emissiveColor").value == (2.0, 3.0, 4.0)
    assert net.input("roughness").value == pytest.approx((0.3,))
    assert net.input("metallic").value == (1.0,)
    assert net.input("useSpecularWorkflow").value == (1.0,)
    assert net.input("specularColor").value == pytest.approx((0.04, 0.05, 0.06))
    assert net.input("ior").value == pytest.approx((1.33,))
    assert net.input("opacity").value == pytest.approx((0.4,))
    assert net.input("opacityThreshold").value == pytest.approx((0.2,))
    assert net.input("normal").value == (0.0, 1.0, 0.0)
    assert net.opacity_mode == "presence"
    assert all(isinstance(v, float) for _n, iv in net.inputs for v in iv.value)


def test_bad_constants_are_sanitized_with_warnings():
    stage = stage_from(preview('''
        color3f inputs:diffuseColor = (-1, 0.5, 2)
        float inputs:roughness = 1.5
        float inputs:metallic = -0.5
        float inputs:ior = -2
        int inputs:useSpecularWorkflow = 7
        normal3f inputs:normal = (0, 0, 0)
        token inputs:opacityMode = "ghostly"
        float inputs:diffuse = 1
        float inputs:clearcoat = 0.5
'''))
    stage.GetPrimAtPath("/M/PS").CreateAttribute(
        "inputs:opacity", Sdf.ValueTypeNames.Float).Set(float("nan"))
    stage.GetPrimAtPath("/M/PS").CreateAttribute(
        "inputs:emissiveColor", Sdf.ValueTypeNames.Float).Set(0.5)   # scalar for a colour
    net = read(stage)
    assert net.input("diffuseColor").value == (0.0, 0.5, 2.0)
    assert net.input("roughness").value == (1.0,)
    assert net.input("metallic").value == (0.0,)
    assert net.input("ior").value == (1.5,)
    assert net.input("useSpecularWorkflow").value == (1.0,)
    assert net.input("normal").value == (0.0, 0.0, 1.0)
    assert net.input("opacity").value == (1.0,)
    assert net.input("emissiveColor").value == (0.5, 0.5, 0.5)
    assert net.input("clearcoat").value == (0.5,)           # legal values are untouched
    assert net.opacity_mode == "transparent"
    assert has_warning(net, "/M/PS.inputs:diffuseColor", "negative")
    assert has_warning(net, "/M/PS.inputs:roughness", "clamped")
    assert has_warning(net, "/M/PS.inputs:ior", "not positive")
    assert has_warning(net, "/M/PS.inputs:opacity", "non-finite")
    assert has_warning(net, "/M/PS.inputs:normal", "zero-length")
    assert has_warning(net, "opacityMode", "ghostly")
    assert has_warning(net, "/M/PS.inputs:diffuse", "not a UsdPreviewSurface input")
    assert has_warning(net, "/M/PS.inputs:emissiveColor", "broadcast")
    assert not has_warning(net, "clearcoat")


# ----------------------------------------------------------------------------- connections
TEXTURE_VIA_INTERFACE = '''
def Material "M"
{
    asset inputs:diffuseTex = @./tex/diffuse.png@
    float inputs:rough = 0.25
    token inputs:wrap = "repeat"
    token outputs:surface.connect = </M/NG.outputs:surface>

    def NodeGraph "NG"
    {
        float inputs:r.connect = </M.inputs:rough>
        token outputs:surface.connect = </M/NG/PS.outputs:surface>
        color3f outputs:rgb.connect = </M/NG/Tex.outputs:rgb>

        def Shader "PS"
        {
            uniform token info:id = "UsdPreviewSurface"
            color3f inputs:diffuseColor.connect = </M/NG.outputs:rgb>
            float inputs:roughness = 0.9
            float inputs:roughness.connect = </M/NG.inputs:r>
            float inputs:opacity.connect = </M/NG/Tex.outputs:a>
            token outputs:surface
        }

        def Shader "Tex"
        {
            uniform token info:id = "UsdUVTexture"
            asset inputs:file.connect = </M.inputs:diffuseTex>
            token inputs:wrapS.connect = </M.inputs:wrap>
            token inputs:wrapT = "mirror"
            token inputs:sourceColorSpace = "sRGB"
            float4 inputs:scale = (2, 2, 2, 1)
            float4 inputs:bias = (-1, -1, -1, 0)
            float4 inputs:fallback = (1, 0, 1, 1)
            float2 inputs:st.connect = </M/NG/Reader.outputs:result>
            float3 outputs:rgb
            float outputs:a
        }

        def Shader "Reader"
        {
            uniform token info:id = "UsdPrimvarReader_float2"
            string inputs:varname = "uvSet2"
            float2 inputs:fallback = (0.5, 0.25)
            float2 outputs:result
        }
    }
}
'''


def test_texture_through_interface_input_and_nodegraph(tmp_path):
    stage = stage_from(TEXTURE_VIA_INTERFACE, tmp_path)
    net = read(stage)
    assert net.warnings == ("/M/NG/Tex: texture file './tex/diffuse.png' (from "
                            "/M.inputs:diffuseTex) not found",)
    assert net.surface == "UsdPreviewSurface" and net.surface_prim == "/M/NG/PS"
    diffuse = net.input("diffuseColor")
    assert diffuse.kind == "texture" and diffuse.channel == "rgb"
    tex = diffuse.texture
    assert tex.prim_path == "/M/NG/Tex"
    assert tex.asset_path == "./tex/diffuse.png"
    assert tex.anchor == stage.GetRootLayer().identifier
    assert tex.resolved_path == str(tmp_path / "tex" / "diffuse.png")
    assert (tex.wrap_s, tex.wrap_t) == ("repeat", "mirror")
    assert tex.source_color_space == "sRGB"
    assert tex.scale == (2.0, 2.0, 2.0, 1.0)
    assert tex.bias == (-1.0, -1.0, -1.0, 0.0)
    assert tex.fallback == (1.0, 0.0, 1.0, 1.0)
    assert tex.st == StSource(primvar="uvSet2", fallback=(0.5, 0.25))
    # the interface value wins over the shader's own authored 0.9
    assert net.input("roughness") == InputValue.constant((0.25,))
    opacity = net.input("opacity")
    assert opacity.kind == "texture" and opacity.channel == "a" and opacity.texture == tex
    assert net.textures() == (tex,)
    assert net.primvars() == ("uvSet2",)


def test_unauthored_interface_input_falls_back_to_the_consumer_value():
    net = read(stage_from(preview('''
        float inputs:roughness = 0.7
        float inputs:roughness.connect = </M.inputs:r>
        float inputs:metallic.connect = </M.inputs:m>
''', mat_body="    float inputs:r\n    float inputs:m\n")))
    # USD's value-producing semantics: the consumer's own authored value, else the default
    assert net.input("roughness").value == pytest.approx((0.7,))
    assert net.input("metallic").value == (0.0,)
    assert net.warnings == ()


def test_primvar_reader_varname():
    net = read(stage_from(preview('''
        color3f inputs:diffuseColor.connect = </M/DC.outputs:result>
        float inputs:roughness.connect = </M/R.outputs:result>
''', extra='''
    def Shader "DC"
    {
        uniform token info:id = "UsdPrimvarReader_float3"
        string inputs:varname = "displayColor"
        float3 inputs:fallback = (0.1, 0.2, 0.3)
        float3 outputs:result
    }
    def Shader "R"
    {
        uniform token info:id = "UsdPrimvarReader_float"
        token inputs:varname.connect = </M.inputs:roughName>
        float outputs:result
    }
''', mat_body='    token inputs:roughName = "roughMap"\n')))
    assert net.warnings == ()
    dc = net.input("diffuseColor")
    assert dc.kind == "primvar" and dc.primvar == "displayColor" and dc.primvar_type == "float3"
    assert dc.value == pytest.approx((0.1, 0.2, 0.3)) and dc.channel == ""
    r = net.input("roughness")
    assert (r.kind, r.primvar, r.primvar_type, r.value) == ("primvar", "roughMap", "float", (0.0,))
    assert net.primvars() == ("displayColor", "roughMap")


def test_transform2d():
    net = read(stage_from(preview('''
        color3f inputs:diffuseColor.connect = </M/Tex.outputs:rgb>
''', extra='''
    def Shader "Tex"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @/nonexistent/<UDIM>.exr@
        float2 inputs:st.connect = </M/Xf.outputs:result>
    }
    def Shader "Xf"
    {
        uniform token info:id = "UsdTransform2d"
        float2 inputs:in.connect = </M/St.outputs:result>
        float inputs:rotation = 90
        float2 inputs:scale = (2, 3)
        float2 inputs:translation.connect = </M.inputs:offset>
        float2 outputs:result
    }
    def Shader "St"
    {
        uniform token info:id = "UsdPrimvarReader_float2"
        string inputs:varname = "st"
    }
''', mat_body="    float2 inputs:offset = (0.5, 0.25)\n")))
    tex = net.input("diffuseColor").texture
    assert tex.is_udim and tex.asset_path == "/nonexistent/<UDIM>.exr"
    assert tex.st.primvar == "st"
    assert tex.st.transform == Transform2d(translation=(0.5, 0.25), rotation=90.0, scale=(2.0, 3.0))
    x, y = tex.st.transform.apply((1.0, 0.0))            # scale -> (2,0), R90 -> (0,2), +t
    assert (x, y) == pytest.approx((0.5, 2.25))
    # UDIM paths are not "missing"; undeclared outputs are accepted with a warning
    assert not has_warning(net, "not found")
    assert has_warning(net, "/M/PS.inputs:diffuseColor", "does not declare")


def test_width_mismatch_takes_the_first_channel():
    net = read(stage_from(preview('''
        float inputs:roughness.connect = </M/Tex.outputs:rgb>
        color3f inputs:diffuseColor.connect = </M/Tex.outputs:g>
        float inputs:metallic.connect = </M/P.outputs:result>
''', extra='''
    def Shader "Tex"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @tex.png@
        float2 inputs:st = (0.5, 0.5)
        float3 outputs:rgb
        float outputs:g
    }
    def Shader "P"
    {
        uniform token info:id = "UsdPrimvarReader_float3"
        string inputs:varname = "pv"
        float3 outputs:result
    }
''')))
    assert net.input("roughness").channel == "r"
    assert has_warning(net, "/M/Tex", "rgb output", "roughness", "first channel")
    assert net.input("diffuseColor").channel == "g"          # scalar -> broadcast
    assert has_warning(net, "/M/Tex", "diffuseColor", "broadcast")
    metallic = net.input("metallic")
    assert (metallic.kind, metallic.channel, metallic.value) == ("primvar", "r", (0.0,))
    # an authored, unconnected st is a constant coordinate
    assert net.input("roughness").texture.st == StSource(primvar="", fallback=(0.5, 0.5))


# ----------------------------------------------------------------------------- render contexts
def contexts_stage(hdfx: bool, glslfx: bool, universal: bool, broken_hdfx: bool = False):
    outputs = []
    if hdfx:
        outputs.append("    token outputs:hdfx:surface.connect = </M/H.outputs:surface>")
    if broken_hdfx:
        outputs.append("    token outputs:hdfx:surface.connect = </M/Gone.outputs:surface>")
    if glslfx:
        outputs.append("    token outputs:glslfx:surface.connect = </M/G.outputs:surface>")
    if universal:
        outputs.append("    token outputs:surface.connect = </M/U.outputs:surface>")
    shaders = "".join(f'''
    def Shader "{n}"
    {{
        uniform token info:id = "UsdPreviewSurface"
        float inputs:roughness = {r}
        token outputs:surface
    }}''' for n, r in (("H", 0.1), ("G", 0.2), ("U", 0.3)))
    return stage_from('def Material "M"\n{\n' + "\n".join(outputs) + shaders + "\n}\n")


@pytest.mark.parametrize("flags, context, prim, roughness", [
    ((True, True, True), "hdfx", "/M/H", 0.1),
    ((True, False, True), "hdfx", "/M/H", 0.1),
    ((False, True, True), "glslfx", "/M/G", 0.2),
    ((False, False, True), "", "/M/U", 0.3),
    ((True, True, False), "hdfx", "/M/H", 0.1),
])
def test_render_context_priority(flags, context, prim, roughness):
    net = read(contexts_stage(*flags))
    assert (net.render_context, net.surface_prim) == (context, prim)
    assert net.input("roughness").value == pytest.approx((roughness,))
    assert net.warnings == ()


def test_broken_render_context_falls_through_to_the_next():
    net = read(contexts_stage(False, True, True, broken_hdfx=True))
    assert (net.render_context, net.surface_prim) == ("glslfx", "/M/G")
    assert has_warning(net, "missing prim /M/Gone")
    assert has_warning(net, "/M:", "outputs:hdfx:surface does not reach a shader")


def test_universal_matches_usd_compute_surface_source():
    stage = contexts_stage(False, False, True)
    shader, _name, _kind = material(stage).ComputeSurfaceSource()
    assert read(stage).surface_prim == shader.GetPath().pathString


def test_glslfx_external_effect(tmp_path):
    (tmp_path / "fx").mkdir()
    (tmp_path / "fx" / "toon.glslfx").write_text("-- glslfx version 0.1\n")
    stage = stage_from('''
def Material "M"
{
    token outputs:glslfx:surface.connect = </M/Toon.outputs:surface>
    token outputs:surface.connect = </M/PS.outputs:surface>
    float inputs:bands = 4
    def Shader "Toon"
    {
        uniform token info:implementationSource = "sourceAsset"
        uniform asset info:glslfx:sourceAsset = @./fx/toon.glslfx@
        float inputs:bands.connect = </M.inputs:bands>
        color3f inputs:tint = (1, 0.5, 0)
        string inputs:label = "x"
        color3f inputs:base.connect = </M/Tex.outputs:rgb>
        token outputs:surface
    }
    def Shader "Tex"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @./fx/toon.glslfx@
        float2 inputs:st.connect = </M/St.outputs:result>
        float3 outputs:rgb
    }
    def Shader "St"
    {
        uniform token info:id = "UsdPrimvarReader_float2"
        string inputs:varname = "st"
        float2 outputs:result
    }
    def Shader "PS"
    {
        uniform token info:id = "UsdPreviewSurface"
        token outputs:surface
    }
}
''', tmp_path)
    net = read(stage)
    assert net.warnings == ()
    assert (net.surface, net.render_context, net.surface_prim) == ("glslfx", "glslfx", "/M/Toon")
    assert net.glslfx_source == str(tmp_path / "fx" / "toon.glslfx")
    names = [n for n, _ in net.glslfx_params]
    assert names == ["bands", "base", "label", "tint"]
    assert net.param("bands") == InputValue.constant((4.0,))
    assert net.param("tint").value == (1.0, 0.5, 0.0)
    assert net.param("label").value == ("x",)
    assert net.param("base").kind == "texture" and net.param("base").channel == "rgb"
    assert net.input("roughness").value == (0.5,)   # preview inputs stay at defaults


# ----------------------------------------------------------------------------- fallbacks
def test_unmapped_materialx_surface_is_fallback_with_warning():
    net = read(stage_from('''
def Material "M"
{
    token outputs:mtlx:surface.connect = </M/SS.outputs:out>
    def Shader "SS"
    {
        uniform token info:id = "ND_gltf_pbr_surfaceshader"
        token outputs:out
    }
}
'''))
    assert net.surface == "fallback"
    assert has_warning(net, "/M", MATERIALX_WARNING)
    assert MATERIALX_WARNING == "MaterialX is not supported yet; displayColor is used"
    assert net.input("diffuseColor").value == (0.18, 0.18, 0.18)


def test_materialx_standard_surface_maps_to_preview_defaults():
    """An unauthored standard_surface is its MaterialX defaults in the preview model (base
    0.8 x 1, specular_roughness 0.2, coat_roughness 0.1), not displayColor."""
    net = read(stage_from('''
def Material "M"
{
    token outputs:mtlx:surface.connect = </M/SS.outputs:out>
    def Shader "SS"
    {
        uniform token info:id = "ND_standard_surface_surfaceshader"
        token outputs:out
    }
}
'''))
    assert net.surface == "UsdPreviewSurface"
    assert net.input("diffuseColor").value == pytest.approx((0.8, 0.8, 0.8))
    assert net.input("roughness").value == pytest.approx((0.2,))
    assert net.input("clearcoatRoughness").value == pytest.approx((0.1,))
    assert net.warnings == ()


def test_materialx_preview_surface_on_the_universal_output_is_exact():
    net = read(stage_from('''
def Material "M"
{
    token outputs:surface.connect = </M/SS.outputs:out>
    def Shader "SS"
    {
        uniform token info:id = "ND_UsdPreviewSurface_surfaceshader"
        color3f inputs:diffuseColor = (0.1, 0.2, 0.3)
        float inputs:metallic = 0.7
        token outputs:out
    }
}
'''))
    assert net.surface == "UsdPreviewSurface"
    assert net.input("diffuseColor").value == pytest.approx((0.1, 0.2, 0.3))
    assert net.input("metallic").value == pytest.approx((0.7,))


def test_material_without_surface_is_fallback():
    net = read(stage_from('def Material "M"\n{\n    token outputs:ri:surface.connect = '
                          '</M/P.outputs:out>\n    def Shader "P"\n    {\n        uniform token '
                          'info:id = "PxrSurface"\n    }\n}\n'))
    assert net.surface == "fallback"
    assert has_warning(net, "/M", "found only ri:surface", "displayColor is used")


def test_unknown_shader_id_input_falls_back_with_warning():
    net = read(stage_from(preview('''
        float inputs:roughness = 0.3
        float inputs:roughness.connect = </M/Noise.outputs:out>
        float inputs:metallic.connect = </M/Noise.outputs:out>
''', extra='''
    def Shader "Noise"
    {
        uniform token info:id = "MyStudioNoise"
        float outputs:out
    }
''')))
    assert net.surface == "UsdPreviewSurface"
    assert net.input("metallic") == InputValue.constant((0.0,))
    assert net.input("roughness").value == pytest.approx((0.3,))   # its own authored value
    assert has_warning(net, "/M/Noise", "unknown shader id 'MyStudioNoise'", "metallic")


def test_unknown_surface_shader_id_is_fallback():
    net = read(stage_from(preview("").replace('"UsdPreviewSurface"', '"MySurface"')))
    assert net.surface == "fallback"
    assert has_warning(net, "/M/PS", "unknown surface shader id 'MySurface'")


def test_connection_cycle_is_detected():
    stage = stage_from(preview('''
        float inputs:roughness.connect = </M.inputs:a>
        color3f inputs:diffuseColor.connect = </M/NG.outputs:x>
''', mat_body='''
    float inputs:a.connect = </M.inputs:b>
    float inputs:b.connect = </M.inputs:a>
    def NodeGraph "NG"
    {
        color3f outputs:x.connect = </M/NG.outputs:y>
        color3f outputs:y.connect = </M/NG.outputs:x>
    }
'''))
    net = read(stage)    # must terminate
    assert net.input("roughness").value == (0.5,)
    assert net.input("diffuseColor").value == (0.18, 0.18, 0.18)
    assert has_warning(net, "/M.inputs:b", "cycle")
    assert has_warning(net, "/M/NG.outputs:y", "cycle")


def test_missing_connection_target():
    net = read(stage_from(preview('''
        color3f inputs:diffuseColor = (0, 1, 0)
        color3f inputs:diffuseColor.connect = </M/Gone.outputs:rgb>
        float inputs:roughness.connect = </M.inputs:nothing>
        float inputs:metallic.connect = </M/PS.inputs:roughness>
''')))
    assert net.input("diffuseColor").value == (0.0, 1.0, 0.0)
    assert net.input("roughness").value == (0.5,)
    assert net.input("metallic").value == (0.0,)
    assert has_warning(net, "/M/PS.inputs:diffuseColor", "missing prim /M/Gone")
    assert has_warning(net, "/M/PS.inputs:roughness", "missing property /M.inputs:nothing")
    assert has_warning(net, "/M/PS.inputs:metallic", "shader input")


def test_texture_without_st_or_file_warns():
    net = read(stage_from(preview('''
        color3f inputs:diffuseColor.connect = </M/Tex.outputs:rgb>
''', extra='''
    def Shader "Tex"
    {
        uniform token info:id = "UsdUVTexture"
        token inputs:wrapS = "bogus"
        float3 outputs:rgb
    }
''')))
    tex = net.input("diffuseColor").texture
    assert tex.asset_path == "" and tex.anchor is None and tex.wrap_s == "useMetadata"
    assert tex.st == StSource()
    assert has_warning(net, "/M/Tex", "no file")
    assert has_warning(net, "/M/Tex.inputs:st", "primvar 'st' is assumed")
    assert has_warning(net, "/M/Tex.inputs:wrapS", "bogus")


def test_bad_argument_raises():
    stage = stage_from('def Xform "X"\n{\n}\n')
    with pytest.raises(ValueError):
        read_material(UsdShade.Material(stage.GetPrimAtPath("/X")))
    with pytest.raises(TypeError):
        read_material("/X")


# ----------------------------------------------------------------------------- anchors
def test_relative_texture_anchored_in_referenced_layer(tmp_path):
    asset_dir = tmp_path / "assets" / "chair"
    (asset_dir / "tex").mkdir(parents=True)
    (asset_dir / "tex" / "wood.png").write_bytes(b"\x89PNG\r\n")
    (tmp_path / "shot" / "tex").mkdir(parents=True)
    (tmp_path / "shot" / "tex" / "paint.png").write_bytes(b"\x89PNG\r\n")
    (asset_dir / "chair.usda").write_text(HEADER + '''
def Xform "Chair"
{
    def Material "M"
    {
        token outputs:surface.connect = </Chair/M/PS.outputs:surface>
        def Shader "PS"
        {
            uniform token info:id = "UsdPreviewSurface"
            color3f inputs:diffuseColor.connect = </Chair/M/Wood.outputs:rgb>
            float inputs:roughness.connect = </Chair/M/Paint.outputs:r>
            token outputs:surface
        }
        def Shader "Wood"
        {
            uniform token info:id = "UsdUVTexture"
            asset inputs:file = @./tex/wood.png@
            float2 inputs:st.connect = </Chair/M/St.outputs:result>
            float3 outputs:rgb
        }
        def Shader "Paint"
        {
            uniform token info:id = "UsdUVTexture"
            asset inputs:file = @./tex/wood.png@
            float2 inputs:st.connect = </Chair/M/St.outputs:result>
            float outputs:r
        }
        def Shader "St"
        {
            uniform token info:id = "UsdPrimvarReader_float2"
            string inputs:varname = "st"
            float2 outputs:result
        }
    }
}
''')
    stage = stage_from('''
def Xform "Set"
{
    def "Chair1" (references = @../assets/chair/chair.usda@</Chair>)
    {
        over "M"
        {
            over "Paint"
            {
                asset inputs:file = @./tex/paint.png@
            }
        }
    }
}
''', tmp_path / "shot")
    net = read(stage, "/Set/Chair1/M")
    assert net.warnings == ()
    chair_layer = Sdf.Layer.Find(str(asset_dir / "chair.usda"))
    assert chair_layer is not None
    wood = net.input("diffuseColor").texture
    assert wood.asset_path == "./tex/wood.png"
    assert wood.anchor == chair_layer.identifier
    assert os.path.realpath(wood.anchor) == os.path.realpath(asset_dir / "chair.usda")
    assert wood.resolved_path == str(asset_dir / "tex" / "wood.png")
    assert wood.prim_path == "/Set/Chair1/M/Wood"
    paint = net.input("roughness").texture
    assert paint.anchor == stage.GetRootLayer().identifier      # the stronger opinion's layer
    assert paint.resolved_path == str(tmp_path / "shot" / "tex" / "paint.png")


# ----------------------------------------------------------------------------- time
def test_time_varying_inputs_and_values_at_time(tmp_path):
    stage = stage_from(preview('''
        float inputs:roughness.connect = </M.inputs:rough>
        float inputs:metallic = 0.5
        color3f inputs:diffuseColor.connect = </M/Tex.outputs:rgb>
        float inputs:clearcoat.connect = </M/Tex2.outputs:r>
        float inputs:opacity.connect = </M/Tex.outputs:a>
        color3f inputs:emissiveColor.timeSamples = { 1: (0, 0, 0), 2: (1, 1, 1) }
''', extra='''
    def Shader "Tex"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file.timeSamples = { 1: @a.png@, 2: @b.png@ }
        float2 inputs:st.connect = </M/St.outputs:result>
        float3 outputs:rgb
        float outputs:a
    }
    def Shader "Tex2"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @c.png@
        float4 inputs:scale.timeSamples = { 1: (1, 1, 1, 1), 2: (2, 2, 2, 1) }
        float2 inputs:st.connect = </M/St.outputs:result>
        float outputs:r
    }
    def Shader "St"
    {
        uniform token info:id = "UsdPrimvarReader_float2"
        string inputs:varname = "st"
        float2 outputs:result
    }
''', mat_body="    float inputs:rough.timeSamples = { 1: 0.2, 2: 0.8 }\n"), tmp_path)
    varying = time_varying_inputs(material(stage))
    # opacity reads the same (cached) texture node as diffuseColor
    assert varying == {"roughness", "diffuseColor", "opacity", "clearcoat", "emissiveColor",
                       "/M/Tex"}
    assert "metallic" not in varying and "/M/Tex2" not in varying
    n1, n2 = read(stage, time=1), read(stage, time=Usd.TimeCode(2))
    assert n1.input("roughness").value == pytest.approx((0.2,))
    assert n2.input("roughness").value == pytest.approx((0.8,))
    assert n1.input("diffuseColor").texture.asset_path == "a.png"
    assert n2.input("diffuseColor").texture.asset_path == "b.png"
    assert n1.input("diffuseColor").texture.anchor == stage.GetRootLayer().identifier
    assert n2.input("clearcoat").texture.scale == (2.0, 2.0, 2.0, 1.0)
    assert n2.input("emissiveColor").value == (1.0, 1.0, 1.0)
    assert n1 != n2


def test_static_material_has_no_time_varying_inputs():
    assert time_varying_inputs(material(stage_from(TEXTURE_VIA_INTERFACE))) == set()


# ----------------------------------------------------------------------------- binding
BINDING_LOOKS = '''
def Scope "Looks"
{
    def Material "A" {}
    def Material "B" {}
    def Material "C" {}
}
'''


def test_preview_purpose_vs_all_purpose():
    stage = stage_from(BINDING_LOOKS + '''
def Mesh "both" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    rel material:binding = </Looks/A>
    rel material:binding:preview = </Looks/B>
    rel material:binding:full = </Looks/C>
}
def Mesh "allOnly" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    rel material:binding = </Looks/A>
}
def Mesh "fullOnly" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    rel material:binding:full = </Looks/C>
}
def Mesh "none" {}
''')
    both = stage.GetPrimAtPath("/both")
    assert bound_material(both) == "/Looks/B"
    assert bound_material(both, "full") == "/Looks/C"
    assert bound_material(both, "") == "/Looks/A"
    assert bound_material(stage.GetPrimAtPath("/allOnly")) == "/Looks/A"   # preview -> all
    assert bound_material(stage.GetPrimAtPath("/fullOnly")) is None
    assert bound_material(stage.GetPrimAtPath("/none")) is None


def test_collection_binding():
    stage = stage_from(BINDING_LOOKS + '''
def Xform "World" (
    prepend apiSchemas = ["MaterialBindingAPI", "CollectionAPI:shiny"]
)
{
    uniform token collection:shiny:expansionRule = "expandPrims"
    rel collection:shiny:includes = </World/a>
    rel material:binding:collection:Shiny = [</World.collection:shiny>, </Looks/B>]

    def Mesh "a" (prepend apiSchemas = ["MaterialBindingAPI"])
    {
        rel material:binding = </Looks/A>
    }
    def Mesh "b" (prepend apiSchemas = ["MaterialBindingAPI"])
    {
        rel material:binding = </Looks/A>
    }
}
''')
    # a collection binding on an ancestor beats a direct binding on a descendant only with
    # strongerThanDescendants
    assert bound_material(stage.GetPrimAtPath("/World/a")) == "/Looks/A"
    assert bound_material(stage.GetPrimAtPath("/World/b")) == "/Looks/A"
    world = stage.GetPrimAtPath("/World")
    rel = world.GetRelationship("material:binding:collection:Shiny")
    rel.SetMetadata("bindMaterialAs", "strongerThanDescendants")
    assert bound_material(stage.GetPrimAtPath("/World/a")) == "/Looks/B"
    assert bound_material(stage.GetPrimAtPath("/World/b")) == "/Looks/A"


def test_collection_binding_without_direct_binding():
    stage = Usd.Stage.CreateInMemory()
    looks = UsdShade.Material.Define(stage, "/Looks/Glass")
    world = UsdGeom.Xform.Define(stage, "/World").GetPrim()
    for name in ("a", "b"):
        UsdGeom.Mesh.Define(stage, f"/World/{name}")
    coll = Usd.CollectionAPI.Apply(world, "glassy")
    coll.GetIncludesRel().AddTarget("/World/b")
    UsdShade.MaterialBindingAPI.Apply(world).Bind(coll, looks, "glass")
    assert bound_material(stage.GetPrimAtPath("/World/b")) == "/Looks/Glass"
    assert bound_material(stage.GetPrimAtPath("/World/a")) is None


def test_collection_binding_beats_direct_binding_on_the_same_prim():
    stage = stage_from(BINDING_LOOKS + '''
def Mesh "m" (prepend apiSchemas = ["MaterialBindingAPI", "CollectionAPI:self"])
{
    rel collection:self:includes = </m>
    rel material:binding = </Looks/A>
    rel material:binding:collection:S = [</m.collection:self>, </Looks/C>]
}
''')
    assert bound_material(stage.GetPrimAtPath("/m")) == "/Looks/C"


def test_stronger_than_descendants():
    stage = stage_from(BINDING_LOOKS + '''
def Xform "Strong" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    rel material:binding = </Looks/B> (bindMaterialAs = "strongerThanDescendants")
    def Mesh "m" (prepend apiSchemas = ["MaterialBindingAPI"])
    {
        rel material:binding = </Looks/A>
    }
}
def Xform "Weak" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    rel material:binding = </Looks/B>
    def Mesh "m" (prepend apiSchemas = ["MaterialBindingAPI"])
    {
        rel material:binding = </Looks/A>
    }
    def Mesh "inherits" {}
}
''')
    assert bound_material(stage.GetPrimAtPath("/Strong/m")) == "/Looks/B"
    assert bound_material(stage.GetPrimAtPath("/Weak/m")) == "/Looks/A"
    assert bound_material(stage.GetPrimAtPath("/Weak/inherits")) == "/Looks/B"


def test_geom_subset_materials():
    stage = stage_from(BINDING_LOOKS + '''
def Mesh "m" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    int[] faceVertexCounts = [4, 4, 4, 4, 4]
    int[] faceVertexIndices = [0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3]
    point3f[] points = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]
    rel material:binding = </Looks/C>
    uniform token subsetFamily:materialBind:familyType = "nonOverlapping"

    def GeomSubset "top" (prepend apiSchemas = ["MaterialBindingAPI"])
    {
        uniform token elementType = "face"
        uniform token familyName = "materialBind"
        int[] indices = [0, 1, 9]
        rel material:binding = </Looks/A>
    }
    def GeomSubset "bottom" (prepend apiSchemas = ["MaterialBindingAPI"])
    {
        uniform token elementType = "face"
        uniform token familyName = "materialBind"
        int[] indices = [1, 2, 3]
        rel material:binding:preview = </Looks/B>
    }
    def GeomSubset "plain"
    {
        uniform token elementType = "face"
        uniform token familyName = "materialBind"
        int[] indices = [4]
    }
    def GeomSubset "other"
    {
        uniform token elementType = "face"
        uniform token familyName = "uvIslands"
        int[] indices = [4]
    }
}
''')
    notes: list[str] = []
    subsets = subset_materials(stage.GetPrimAtPath("/m"), warnings=notes)
    assert [(p, m) for p, _i, m in subsets] == [
        ("/m/top", "/Looks/A"), ("/m/bottom", "/Looks/B"), ("/m/plain", "/Looks/C")]
    faces = {p: i for p, i, _m in subsets}
    assert faces["/m/top"].tolist() == [0, 1] and faces["/m/top"].dtype == np.int32
    assert faces["/m/bottom"].tolist() == [2, 3]
    assert faces["/m/plain"].tolist() == [4]
    assert any("/m/top" in n and "outside" in n for n in notes)
    assert any("/m/bottom" in n and "earlier" in n for n in notes)
    # the preview binding of "bottom" does not count for the full purpose
    full = subset_materials(stage.GetPrimAtPath("/m"), purpose="full")
    assert [m for _p, _i, m in full] == ["/Looks/A", "/Looks/C", "/Looks/C"]


# ----------------------------------------------------------------------------- real asset
@pytest.mark.skipif(not (TEAPOT / "Teapot.usd").exists(), reason="usd-wg Teapot not present")
@pytest.mark.parametrize("variant", ["Utah", "Fancy"])
def test_teapot_asset(variant):
    stage = Usd.Stage.Open(str(TEAPOT / "Teapot.usd"))
    stage.GetPrimAtPath("/Teapot").GetVariantSets().SetSelection("modelVariant", variant)
    mats = [UsdShade.Material(p) for p in stage.Traverse() if p.IsA(UsdShade.Material)]
    assert {m.GetPath().name for m in mats} == {"PorcelainFlowers", "Ceramic"}
    nets = {m.GetPath().name: read_material(m) for m in mats}
    for net in nets.values():
        assert net.warnings == ()
        assert net.surface == "UsdPreviewSurface" and net.render_context == ""
    ceramic = nets["Ceramic"]
    assert ceramic.input("diffuseColor").kind == "primvar"
    assert ceramic.input("diffuseColor").primvar == "displayColor"
    assert ceramic.input("roughness").value == pytest.approx((0.125,))
    assert ceramic.input("ior").value == pytest.approx((1.327,))
    flowers = nets["PorcelainFlowers"]
    diffuse = flowers.input("diffuseColor")
    assert diffuse.kind == "texture" and diffuse.channel == "rgb"
    assert diffuse.texture.asset_path == "./textures/tea_set_01_diff_2k.jpg"
    assert os.path.realpath(diffuse.texture.anchor) == \
        os.path.realpath(TEAPOT / "Teapot_Materials.usd")
    assert os.path.exists(diffuse.texture.resolved_path)
    assert diffuse.texture.st.primvar == "st"
    # the connection beats the authored roughness 0.125; ARM packs r/g/b
    assert [flowers.input(n).channel for n in ("occlusion", "roughness", "metallic")] == \
        ["r", "g", "b"]
    arm = flowers.input("roughness").texture
    assert arm.source_color_space == "raw" and arm == flowers.input("metallic").texture
    assert len(flowers.textures()) == 2
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    expected = "/Teapot/Materials/Ceramic" if variant == "Utah" else \
        "/Teapot/Materials/PorcelainFlowers"
    assert meshes and all(bound_material(p) == expected for p in meshes)
    assert time_varying_inputs(UsdShade.Material(stage.GetPrimAtPath(expected))) == set()
