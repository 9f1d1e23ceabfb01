"""The material block layout is declared once (materials/layout.py): shaders/material_block.glsl
is what the layout emits, no shader declares the structs itself, the offsets follow the std430
rules of the GLSL spec, and ``material_block`` writes every field where the layout puts it.
No GL."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdShade

from hdfx.materials import layout

SHADERS = Path(layout.__file__).resolve().parents[1] / "shaders"

# std430 (OpenGL 4.6 core, 7.6.2.2): base alignment and size in bytes, written out from the
# spec's rules independently of the module under test.
STD430 = {"float": (4, 4), "int": (4, 4), "uint": (4, 4), "vec2": (8, 8), "vec3": (16, 12),
          "vec4": (16, 16), "ivec4": (16, 16), "uvec4": (16, 16)}


def test_generated_glsl_is_up_to_date():
    assert (SHADERS / "material_block.glsl").read_text() == layout.emit_glsl()
    assert layout.main(["--check"]) == 0


def test_no_shader_declares_the_block_itself():
    for f in SHADERS.glob("*.glsl"):
        if f.name == "material_block.glsl":
            continue
        text = f.read_text()
        for name in ("TextureSlot", "Material"):
            assert not re.search(rf"struct\s+{name}\b", text), (f.name, name)
        assert not re.search(r"buffer\s+(Materials|EffectParams)\b", text), f.name
        for const in ("MAX_TEXTURES", "SRC_CONST", "SRC_TEX", "TEX_2D", "TEX_UDIM",
                      "MAX_EFFECT_PARAMS"):
            assert not re.search(rf"#define\s+{const}\b", text), (f.name, const)
    assert '#include "material_block.glsl"' in (SHADERS / "material.glsl").read_text()
    assert "HDFX_DECLARE_EFFECT_PARAMS" in (SHADERS / "external_surface.frag.glsl").read_text()


def _parse_structs(text: str) -> dict[str, list[tuple[str, str, str | None]]]:
    out = {}
    for name, body in re.findall(r"struct (\w+) \{(.*?)\};", text, re.S):
        out[name] = re.findall(r"^\s*(\w+)\s+(\w+)(?:\[(\w+)\])?;", body, re.M)
    return out


def _std430(structs, name, defines) -> tuple[dict[str, int], int, int]:
    """(member -> byte offset, struct size, struct alignment) by the spec's rules."""
    offsets, o, align = {}, 0, 0
    for t, member, count in structs[name]:
        if t in STD430:
            a, s = STD430[t]
        else:
            _, s, a = _std430(structs, t, defines)
        n = 1 if not count else int(defines.get(count, count))
        stride = -(-s // a) * a
        o = -(-o // a) * a
        offsets[member] = o
        o += stride * n if count else s
        align = max(align, a)
    return offsets, -(-o // align) * align, align


def test_offsets_follow_std430():
    """The emitted GLSL parsed back and laid out by the spec's std430 rules gives the
    layout's word offsets, struct sizes and the material stride the registry uses."""
    text = (SHADERS / "material_block.glsl").read_text()
    defines = dict(re.findall(r"#define (\w+) (\d+)", text))
    structs = _parse_structs(text)
    for s in (layout.TEXTURE_SLOT, layout.MATERIAL):
        assert [m for _, m, _ in structs[s.name]] == [f.name for f in s.fields]
        offsets, size, _ = _std430(structs, s.name, defines)
        for member, byte in offsets.items():
            assert s.at(member) * 4 == byte, (s.name, member)
        assert s.size == size
    assert layout.MATERIAL.stride("tex") * 4 == _std430(structs, "TextureSlot", defines)[1]
    from hdfx.materials.effect import MATERIAL_FLOATS, MAX_TEXTURES

    assert MATERIAL_FLOATS * 4 == layout.MATERIAL.size == 992
    assert int(defines["MAX_TEXTURES"]) == MAX_TEXTURES
    assert re.search(r"layout\(std430, binding = 1\) readonly buffer Materials \{\s*"
                     r"Material materials\[\];", text)


def test_std430_rules_for_mixed_members():
    """The layout's rule engine on members the material block does not use yet (scalars,
    vec2, vec3, a scalar array), against the spec's worked offsets: float a 0, vec3 b 16,
    vec2 c 32, float d[3] 40 (std430: array stride 4), size rounded to 16 -> 64."""
    from hdfx.gl.block_layout import Layout

    rules = Layout("std430", {}, doc_column=33)
    s = layout.Struct(rules, "Mixed", (layout.Field("a", "float"), layout.Field("b", "vec3"),
                                       layout.Field("c", "vec2"), layout.Field("d", "float", 3)))
    assert [s.at(n) * 4 for n in "abcd"] == [0, 16, 32, 40]
    assert s.size == 64 and s.align == 16
    structs = _parse_structs(s.glsl())
    offsets, size, _ = _std430(structs, "Mixed", {})
    assert offsets == {"a": 0, "b": 16, "c": 32, "d": 40} and size == 64


def test_glsl_constants_are_the_packers():
    from hdfx.materials import effect

    text = (SHADERS / "material_block.glsl").read_text()
    defines = {k: int(v) for k, v in re.findall(r"#define (\w+) (\d+)", text)}
    for name in ("SRC_CONST", "SRC_TEX", "SRC_COLOR", "SRC_OPACITY", "SRC_PRIMVAR",
                 "TEX_2D", "TEX_UDIM", "MAX_TEXTURES", "MAX_EFFECT_PARAMS"):
        assert defines[name] == getattr(effect, name), name
    # EffectParams: a runtime-sized vec4 array (std430 stride 16), MAX_EFFECT_PARAMS rows per
    # material slot, as effect_params_block packs them.
    decl = re.search(r"#define HDFX_DECLARE_EFFECT_PARAMS (.*)", text).group(1)
    assert re.fullmatch(r"layout\(std430, binding = 2\) readonly buffer EffectParams "
                        r"\{ vec4 effect_params\[\]; \};", decl)
    assert layout.EFFECT_PARAMS_BYTES == defines["MAX_EFFECT_PARAMS"] * STD430["vec4"][1]


def _material(tmp_path) -> Usd.Stage:
    """A UsdPreviewSurface with a distinct constant per input and two textures (one through
    a UsdTransform2d, one UDIM) so every field of the block has a value of its own."""
    stage = Usd.Stage.CreateNew(str(tmp_path / "m.usda"))
    mat = UsdShade.Material.Define(stage, "/M")
    ps = UsdShade.Shader.Define(stage, "/M/PS")
    ps.CreateIdAttr("UsdPreviewSurface")
    F, C = Sdf.ValueTypeNames.Float, Sdf.ValueTypeNames.Color3f
    for name, v in (("opacity", 0.625), ("occlusion", 0.375), ("useSpecularWorkflow", 1),
                    ("metallic", 0.125), ("clearcoat", 0.25),
                    ("clearcoatRoughness", 0.4375), ("ior", 1.75), ("opacityThreshold", 0.3)):
        typ = Sdf.ValueTypeNames.Int if name == "useSpecularWorkflow" else F
        ps.CreateInput(name, typ).Set(v)
    ps.CreateInput("emissiveColor", C).Set((0.5, 0.25, 0.125))
    ps.CreateInput("specularColor", C).Set((0.75, 0.5, 0.25))
    ps.CreateInput("normal", Sdf.ValueTypeNames.Normal3f).Set((0.0, 0.6, 0.8))
    rd = UsdShade.Shader.Define(stage, "/M/st")
    rd.CreateIdAttr("UsdPrimvarReader_float2")
    rd.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("st")
    xf = UsdShade.Shader.Define(stage, "/M/xf")
    xf.CreateIdAttr("UsdTransform2d")
    xf.CreateInput("in", Sdf.ValueTypeNames.Float2).ConnectToSource(
        rd.CreateOutput("result", Sdf.ValueTypeNames.Float2))
    xf.CreateInput("scale", Sdf.ValueTypeNames.Float2).Set((2.0, 4.0))
    xf.CreateInput("translation", Sdf.ValueTypeNames.Float2).Set((0.5, 0.25))
    for name, file, target, out, st in (
            ("T0", "a.png", "diffuseColor", "rgb", xf.CreateOutput(
                "result", Sdf.ValueTypeNames.Float2)),
            ("T1", "b.<UDIM>.png", "roughness", "r", rd.GetOutput("result"))):
        t = UsdShade.Shader.Define(stage, f"/M/{name}")
        t.CreateIdAttr("UsdUVTexture")
        t.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(file)
        t.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(st)
        t.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set((0.5, 1.5, 2.5, 3.5))
        t.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set((0.1, 0.2, 0.3, 0.4))
        t.CreateInput("fallback", Sdf.ValueTypeNames.Float4).Set((0.9, 0.8, 0.7, 0.6))
        t.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("repeat")
        t.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("mirror")
        typ = Sdf.ValueTypeNames.Float3 if out == "rgb" else F
        ps.CreateInput(target, C if target == "diffuseColor" else F).ConnectToSource(
            t.CreateOutput(out, typ))
    mat.CreateSurfaceOutput().ConnectToSource(ps.CreateOutput("surface",
                                                              Sdf.ValueTypeNames.Token))
    return stage


def test_material_block_writes_where_the_layout_says(tmp_path):
    from hdfx.materials.effect import WRAP, material_block, surface_features, udim_mask
    from hdfx.usd.material_reader import read_material

    stage = _material(tmp_path)
    net = read_material(UsdShade.Material(stage.GetPrimAtPath("/M")))
    feats = surface_features(net)
    assert len(feats.textures) == 2
    udim = next(t for t in feats.textures if t.is_udim)
    plain = next(t for t in feats.textures if not t.is_udim)
    loaded = {plain: (True, None), udim: (False, None, (1001, 1002, 1040))}
    b = material_block(net, feats, loaded)
    words, uwords = b.view(np.int32), b.view(np.uint32)
    M, T = layout.MATERIAL, layout.TEXTURE_SLOT
    assert len(b) == M.words

    def at(name, n=4):
        return b[M.at(name):M.at(name) + n]

    np.testing.assert_allclose(at("diffuse_opacity")[3], 0.625)
    np.testing.assert_allclose(at("emissive_occlusion"), (0.5, 0.25, 0.125, 0.375))
    np.testing.assert_allclose(at("specular_workflow"), (0.75, 0.5, 0.25, 1.0))
    np.testing.assert_allclose(at("params0")[[0, 2, 3]], (0.125, 0.25, 0.4375))
    np.testing.assert_allclose(at("params1", 3), (1.75, 0.3, 0.0), rtol=1e-6)
    np.testing.assert_allclose(at("normal", 3), (0.0, 0.6, 0.8), rtol=1e-6)
    for k, tex in enumerate(feats.textures):
        o = M.at("tex") + k * M.stride("tex")
        np.testing.assert_allclose(b[o + T.at("scale"):][:4], (0.5, 1.5, 2.5, 3.5))
        np.testing.assert_allclose(b[o + T.at("bias"):][:4], (0.1, 0.2, 0.3, 0.4), rtol=1e-6)
        np.testing.assert_allclose(b[o + T.at("fallback"):][:4], (0.9, 0.8, 0.7, 0.6),
                                   rtol=1e-6)
        mode = words[o + T.at("mode"):][:3]
        assert mode.tolist() == [WRAP["repeat"], WRAP["mirror"], 0 if tex is plain else 1]
        xf0, xf1 = b[o + T.at("xf0"):][:3], b[o + T.at("xf1"):][:3]
        if tex is plain:        # UsdTransform2d scale (2, 4), translation (0.5, 0.25)
            np.testing.assert_allclose(xf0, (2.0, 0.0, 0.5), atol=1e-6)
            np.testing.assert_allclose(xf1, (0.0, 4.0, 0.25), atol=1e-6)
            assert not uwords[o + T.at("udim"):][:4].any()
        else:
            np.testing.assert_allclose(xf0, (1.0, 0.0, 0.0))
            np.testing.assert_allclose(xf1, (0.0, 1.0, 0.0))
            assert tuple(uwords[o + T.at("udim"):][:4]) == udim_mask((1001, 1002, 1040))
            assert uwords[o + T.at("udim")] == 0b11 and uwords[o + T.at("udim") + 1] == 1 << 7
    # Slots past the textures stay zero.
    rest = M.at("tex") + len(feats.textures) * M.stride("tex")
    assert not b[rest:].any()
