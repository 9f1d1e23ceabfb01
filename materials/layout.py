"""The GPU layout of the material block, declared once: the ``TextureSlot`` and ``Material``
structs of the std430 ``Materials`` storage buffer (binding 1), the external effects'
``EffectParams`` buffer (binding 2: MAX_EFFECT_PARAMS vec4 per material slot; declared by
``HDFX_DECLARE_EFFECT_PARAMS`` where a program reads it) and the constants the shaders share
with the packer (MAX_TEXTURES, the SRC_* input sources, the TEX_* slot kinds).

``materials/effect.py material_block`` packs at the offsets this module gives
(``MATERIAL.at("params0")``, ``TEXTURE_SLOT.at("mode")``) and the GLSL declarations are
emitted from here into ``shaders/material_block.glsl`` (committed, so the shader sources stay
plain files; material.glsl includes it; ``python -m hdfx.materials.layout`` rewrites it,
``--check`` says whether it is current). tests/test_material_layout.py checks without GL
that the file is what this module emits, that the offsets follow the std430 rules and that
the packer writes every field where the layout puts it.

Offsets follow std430 (OpenGL 4.6 section 7.6.2.2, rules 1-4 and 9-10; the rule engine is
gl/block_layout.py, shared with the light records): a scalar aligns to 4 bytes, a vec2 to 8,
a vec3 or vec4 to 16; an array's stride is its element's size rounded up to the element's
alignment; a struct aligns to its largest member's alignment and its size rounds up to that.
(std140 would also round structs and arrays up to 16 bytes: the same here, since every
member is a 16-byte row.)
"""
from __future__ import annotations

import sys
from pathlib import Path

from hdfx.gl.block_layout import (TYPES, Field, Layout, Struct, generated_banner, shader_path,
                                  write_generated)

# Shared with the shaders (emitted as #defines).
MAX_TEXTURES = 8
MAX_EFFECT_PARAMS = 16        # vec4 parameters per material slot of an external effect
SRC_CONST, SRC_TEX, SRC_COLOR, SRC_OPACITY, SRC_PRIMVAR = 0, 1, 2, 3, 4
TEX_2D, TEX_UDIM = 1, 2

CONSTANTS = {"MAX_TEXTURES": MAX_TEXTURES}
LAYOUT = Layout("std430", CONSTANTS, doc_column=33)

TEXTURE_SLOT = Struct(LAYOUT, "TextureSlot", (
    Field("scale", "vec4", doc="UsdUVTexture scale"),
    Field("bias", "vec4", doc="UsdUVTexture bias"),
    Field("fallback", "vec4", doc="the authored fallback (a failed file, st outside UDIM "
                                  "tiles)"),
    Field("xf0", "vec4", doc="st' = (xf0.x * s + xf0.y * t + xf0.z,"),
    Field("xf1", "vec4", doc="       xf1.x * s + xf1.y * t + xf1.z)"),
    Field("mode", "ivec4", doc="z: 1 = the file failed, use the fallback (x, y: wrap, for\n"
                               "reference)"),
    Field("udim", "uvec4", doc="UDIM: bit (tile - 1001) set per present tile; layers in tile\n"
                               "order"),
))

MATERIAL = Struct(LAYOUT, "Material", (
    Field("diffuse_opacity", "vec4", doc="diffuseColor, opacity"),
    Field("emissive_occlusion", "vec4", doc="emissiveColor, occlusion"),
    Field("specular_workflow", "vec4", doc="specularColor, useSpecularWorkflow"),
    Field("params0", "vec4", doc="metallic, roughness, clearcoat, clearcoatRoughness"),
    Field("params1", "vec4", doc="ior, opacityThreshold, opacityMode presence (1) or not"),
    Field("normal", "vec4", doc="the constant tangent-space normal"),
    Field("tex", "TextureSlot", "MAX_TEXTURES"),
))

MATERIAL_BINDING = 1
EFFECT_PARAMS_BINDING = 2
EFFECT_PARAMS_BYTES = MAX_EFFECT_PARAMS * TYPES["vec4"][1]   # per material slot
MATERIAL_FLOATS = MATERIAL.words               # 32-bit words per material (the buffer stride)
TEXTURE_SLOT_FLOATS = TEXTURE_SLOT.words


def generated_path() -> Path:
    return shader_path("material_block.glsl")


def emit_glsl() -> str:
    """The text of shaders/material_block.glsl."""
    out = generated_banner(
        "hdfx.materials.layout", "materials/layout.py",
        ["The material block: one Material per material slot (std430), indexed by the",
         "instance's material slot, and the constants the packer shares with the shaders."],
        "HDFX_MATERIAL_BLOCK")
    out += ["#ifndef MAX_TEXTURES", f"#define MAX_TEXTURES {MAX_TEXTURES}", "#endif",
            f"#define SRC_CONST {SRC_CONST}",
            f"#define SRC_TEX {SRC_TEX}",
            f"#define SRC_COLOR {SRC_COLOR}      // the displayColor primvar (vertex attribute "
            f"a_color.rgb)",
            f"#define SRC_OPACITY {SRC_OPACITY}    // the displayOpacity primvar (a_color.a)",
            f"#define SRC_PRIMVAR {SRC_PRIMVAR}    // a generic primvar stream (v_pv<k>, the "
            f"shader key's X_PV define)",
            f"#define TEX_2D {TEX_2D}", f"#define TEX_UDIM {TEX_UDIM}", ""]
    out.append(TEXTURE_SLOT.glsl())
    out.append(MATERIAL.glsl())
    out.append(f"layout(std430, binding = {MATERIAL_BINDING}) readonly buffer Materials {{\n"
               f"    Material materials[];\n}};\n")
    out += ["// External effects (external_surface.frag.glsl): MAX_EFFECT_PARAMS vec4 per "
            "material slot,",
            "// effect_params[slot * MAX_EFFECT_PARAMS + i]; declared where a program reads it.",
            f"#define MAX_EFFECT_PARAMS {MAX_EFFECT_PARAMS}",
            f"#define HDFX_DECLARE_EFFECT_PARAMS layout(std430, binding = "
            f"{EFFECT_PARAMS_BINDING}) readonly buffer EffectParams {{ vec4 effect_params[]; }};",
            ""]
    out.append("#endif")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    return write_generated(emit_glsl(), generated_path(), argv)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
