"""External GLSL effect files beside the emulated UsdPreviewSurface in one stage."""
from __future__ import annotations

import shutil

import numpy as np
from conftest import ROOT, SCENES

EFFECT = ROOT / "materials" / "effects" / "gooch_bands.glsl"

STAGE = SCENES / "effects" / "mixed_effects.usda"


def prim_pixels(engine, frame, path):
    """The colour of every pixel whose primId is ``path``."""
    ids = {v: k for k, v in engine.prim_id_map().items()}
    mask = frame.aovs["primId"][..., 0] == ids[path]
    return frame.aovs["color"][mask][:, :3]


def test_mixed_stage_uses_both_kinds_of_program(make_engine):
    engine = make_engine(STAGE)
    f = engine.render(None, width=300, aovs=("color", "primId"))
    keys = [rec.key for rec in engine.registry.programs.values()]
    external = [k for k in keys if k.fragment == "external_surface.frag.glsl"]
    # The emulated materials: forward programs, or G-buffer ones on the deferred path.
    preview = [k for k in keys if k.fragment in ("preview_surface.frag.glsl", "gbuffer.frag.glsl")]
    assert len(external) == 1 and len(preview) == 2
    # The effect sees all of the scene's lights in its single pass.
    loops = dict(external[0].defines)["LIGHT_LOOPS"]
    assert loops.count("SHADE_DISTANTS(") == 1 and loops.count("SHADE_SPHERES(") == 1
    gooch = prim_pixels(engine, f, "/World/Gooch")
    red = prim_pixels(engine, f, "/World/Plastic")
    assert np.isfinite(gooch).all() and gooch.max() > 0.05
    # The effect's warm/cool tones: blue exceeds red on the cool side and red exceeds blue on
    # the warm side, while the emulated red plastic is red overall.
    cool = (gooch[:, 2] > gooch[:, 0]).mean()
    assert 0.1 < cool < 0.9
    assert len(red) > 50 and np.median(red[:, 0]) > 2 * np.median(red[:, 2])


def test_edit_of_the_effect_file_recompiles_and_params_do_not(make_engine, tmp_path):
    (tmp_path / "scene").mkdir()
    (tmp_path / "materials" / "effects").mkdir(parents=True)
    effect = tmp_path / "materials" / "effects" / "gooch_bands.glsl"
    shutil.copy(ROOT / "materials" / "effects" / "gooch_bands.glsl", effect)
    # The stage references ../../materials/effects/...: keep the same relative layout.
    stage_dir = tmp_path / "a" / "b"
    stage_dir.mkdir(parents=True)
    (tmp_path / "a" / "materials").mkdir()
    shutil.copytree(tmp_path / "materials" / "effects", tmp_path / "a" / "materials" / "effects")
    effect = tmp_path / "a" / "materials" / "effects" / "gooch_bands.glsl"
    stage = stage_dir / "mixed.usda"
    stage.write_text(STAGE.read_text().replace("@../../materials/", "@../../a/materials/"))
    first = make_engine(stage).render(None, width=64)
    assert first.rebuilt["programs"] >= 3
    # New parameter values: same program (values live in the parameter block).
    stage2 = stage_dir / "mixed2.usda"
    stage2.write_text(stage.read_text().replace("float inputs:bands = 4", "float inputs:bands = 2"))
    e1, e2 = make_engine(stage), make_engine(stage2)
    k1 = {r.key for r in (e1.render(None, width=32) and e1.registry.programs.values())}
    k2 = {r.key for r in (e2.render(None, width=32) and e2.registry.programs.values())}
    assert k1 == k2
    # An edited effect file is a new program key.
    effect.write_text(effect.read_text().replace("max(lum, 0.05)", "max(lum, 0.06)"))
    e3 = make_engine(stage)
    e3.render(None, width=32)
    k3 = {r.key for r in e3.registry.programs.values()}
    assert k3 != k1 and len(k3 - k1) == 1


def test_missing_effect_file_warns_and_falls_back(make_engine, tmp_path):
    stage = tmp_path / "m.usda"
    stage.write_text(STAGE.read_text().replace("@../../materials/effects/gooch_bands.glsl@",
                                               "@nowhere/effect.glsl@"))
    engine = make_engine(stage)
    f = engine.render(None, width=64)
    assert any("effect" in w and "/Looks/GoochBands" in w for w in engine.warnings)
    assert np.isfinite(f.aovs["color"]).all()


# ----------------------------------------------------------------------------- textures
TEXTURE_EFFECT = """// A test effect: its texture parameter's texels, times a gain.
// @param texture tex = (0.2, 0.4, 0.6, 1): the map
// @param float gain = 1 range(0, 4)
vec4 hdfx_effect(EffectInput e) {
    return vec4(hdfx_texture(TEXTURE_tex, e.st).rgb * hdfx_param(PARAM_gain).x, 1.0);
}
"""


def effect_plate(tmp_path, tex_line: str, extra: str = "", name="fx.usda"):
    """The textures test plate (st 0..1, orthographic camera) with an external effect whose
    ``tex`` input is ``tex_line``; rendered lit, the effect ignores lights."""
    (tmp_path / "tex_effect.glsl").write_text(TEXTURE_EFFECT)
    p = tmp_path / name
    p.write_text(f'''#usda 1.0
def Mesh "Plate" (prepend apiSchemas = ["MaterialBindingAPI"])
{{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)]
    texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")
    uniform token subdivisionScheme = "none"
    rel material:binding = </M>
}}
def Camera "cam"
{{
    token projection = "orthographic"
    float horizontalAperture = 20
    float verticalAperture = 20
    double3 xformOp:translate = (0, 0, 10)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
def Material "M"
{{
    token outputs:surface.connect = </M/Fx.outputs:surface>
    def Shader "Fx"
    {{
        uniform token info:implementationSource = "sourceAsset"
        asset info:glslfx:sourceAsset = @./tex_effect.glsl@
        {tex_line}
        token outputs:surface
    }}
    {extra}
}}
''')
    return p


def effect_render(make_engine, stage):
    engine = make_engine(stage, samples=1, color_target="f4")
    f = engine.render(None, camera="/cam", width=40, height=40)
    return engine, f.aovs["color"][..., :3]


def test_effect_texture_input_shows_its_texels(make_engine, tmp_path):
    from test_textures_gl import srgb_decode, write_png

    q = np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]], np.uint8)
    write_png(tmp_path / "quad.png", np.repeat(np.repeat(q, 32, axis=0), 32, axis=1))
    write_png(tmp_path / "grey.png", np.full((8, 8, 3), 128, np.uint8))
    engine, c = effect_render(make_engine, effect_plate(
        tmp_path, 'asset inputs:tex = @./quad.png@ (colorSpace = "raw")\n'
                  '        float inputs:gain = 0.5'))
    # st (0,0) is the image's lower-left (blue); the parameter block scales by 0.5.
    assert np.allclose(c[5, 5], (0.5, 0, 0), atol=2e-3)
    assert np.allclose(c[5, 34], (0, 0.5, 0), atol=2e-3)
    assert np.allclose(c[34, 5], (0, 0, 0.5), atol=2e-3)
    assert np.allclose(c[34, 34], (0.5, 0.5, 0.5), atol=2e-3)
    assert engine.warnings == []
    keys = [r.key for r in engine.registry.programs.values()]
    assert any(("TEXTURE_tex", 0) in k.defines and ("TEX0_KIND", 1) in k.defines
               for k in keys)
    # Colour space from the input's colorSpace metadata: sRGB decodes, raw does not.
    for space, expect in (("sRGB", float(srgb_decode(128 / 255))), ("raw", 128 / 255)):
        _, c = effect_render(make_engine, effect_plate(
            tmp_path, f'asset inputs:tex = @./grey.png@ (colorSpace = "{space}")',
            name=f"{space}.usda"))
        assert np.allclose(c[20, 20], expect, atol=1e-3), space


def test_effect_texture_from_a_uvtexture_and_its_fallback(make_engine, tmp_path):
    from test_textures_gl import write_png

    write_png(tmp_path / "white.png", np.full((8, 8, 3), 255, np.uint8))
    uv = '''def Shader "T"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @./white.png@
        float4 inputs:scale = (0.25, 0.5, 0.75, 1)
        float3 outputs:rgb
    }'''
    _, c = effect_render(make_engine, effect_plate(
        tmp_path, "color3f inputs:tex.connect = </M/T.outputs:rgb>", uv))
    assert np.allclose(c[20, 20], (0.25, 0.5, 0.75), atol=2e-3)    # UsdUVTexture scale
    # No value: the declared default is the texture's fallback (and the gain's default, 1).
    engine, c = effect_render(make_engine, effect_plate(tmp_path, "", name="none.usda"))
    assert np.allclose(c[20, 20], (0.2, 0.4, 0.6), atol=2e-3)
    # A missing file: the fallback too, warned once naming the input.
    engine, c = effect_render(make_engine, effect_plate(
        tmp_path, "asset inputs:tex = @./nope.png@", name="missing.usda"))
    assert np.allclose(c[20, 20], (0.2, 0.4, 0.6), atol=2e-3)
    assert sum("nope.png" in w for w in engine.warnings) >= 1


def test_undeclared_effect_input_is_warned(make_engine, tmp_path):
    engine, _ = effect_render(make_engine, effect_plate(
        tmp_path, "float inputs:gian = 2"))
    assert any("'gian'" in w and "/M" in w and "declare" in w for w in engine.warnings)


def test_parameter_listing_api():
    from hdfx.materials.effect import effect_parameters

    params = {p.name: p for p in effect_parameters(str(EFFECT))}
    assert list(params) == ["warmColor", "coolColor", "bands", "scale", "pattern", "tiling",
                            "spin"]
    assert params["warmColor"].type == "color3f" and params["warmColor"].width == 3
    assert params["warmColor"].default == (0.9, 0.55, 0.2)
    assert params["bands"].range == (1.0, 16.0) and params["bands"].default == (4.0,)
    assert params["pattern"].is_texture and params["pattern"].default == (1, 1, 1, 1)
    assert params["spin"].doc.startswith("rotation of the pattern")


def test_bad_declaration_names_file_and_line(tmp_path):
    import pytest
    from hdfx.materials.effect import EffectDeclarationError, parse_effect_parameters

    with pytest.raises(EffectDeclarationError, match=r"fx\.glsl:2: unknown parameter type"):
        parse_effect_parameters("// x\n// @param colour c = 1\n", "fx.glsl")
    with pytest.raises(EffectDeclarationError, match=r"fx\.glsl:1: default of float3"):
        parse_effect_parameters("// @param float3 c = (1, 2)\n", "fx.glsl")


def test_example_effect_uses_texture_animated_input_and_lights(make_engine, tmp_path):
    """The shipped example: the pattern texture shows (pixels differ from the same effect
    with the texture's fallback), the animated ``spin`` changes the effect's pixels between
    frames 1 and 48 while the emulated materials stay identical, and the effect sees the
    scene's lights (every light off: only its 0.05 floor remains)."""
    engine = make_engine(STAGE)
    f1 = engine.render(1, width=160, aovs=("color", "primId"))
    f48 = engine.render(48, width=160, aovs=("color", "primId"))
    g1, g48 = prim_pixels(engine, f1, "/World/Gooch"), prim_pixels(engine, f48, "/World/Gooch")
    assert len(g1) > 200 and np.abs(g1 - g48).mean() > 0.05 * g1.mean()
    r1, r48 = prim_pixels(engine, f1, "/World/Plastic"), prim_pixels(engine, f48,
                                                                      "/World/Plastic")
    assert np.array_equal(r1, r48)
    assert f1.rebuilt["textures"] >= 1
    plain = tmp_path / "plain.usda"
    plain.write_text(STAGE.read_text().replace("@textures/pattern.png@", "@missing.png@")
                     .replace("@../../materials/", f"@{ROOT}/materials/"))
    e2 = make_engine(plain)
    p1 = prim_pixels(e2, e2.render(1, width=160, aovs=("color", "primId")), "/World/Gooch")
    assert np.abs(p1 - g1).mean() > 0.05 * g1.mean()
    dark = tmp_path / "dark.usda"
    dark.write_text(STAGE.read_text().replace("float inputs:intensity = 2",
                                              "float inputs:intensity = 0")
                    .replace("float inputs:intensity = 30", "float inputs:intensity = 0")
                    .replace("@../../materials/", f"@{ROOT}/materials/")
                    .replace("@textures/", f"@{SCENES}/effects/textures/"))
    e3 = make_engine(dark)
    d1 = prim_pixels(e3, e3.render(1, width=160, aovs=("color", "primId")), "/World/Gooch")
    assert d1.max() <= 0.05 * 1.0 + 1e-3 < g1.max()
