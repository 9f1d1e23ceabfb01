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

Offsets follow std430 (OpenGL 4.6 section 7.6.2.2, rules 1-4 and 9-10): a scalar aligns to
4 bytes, a vec2 to 8, a vec3 or vec4 to 16; an array's stride is its element's size rounded
up to the element's alignment; a struct aligns to its largest member's alignment and its size
rounds up to that. (std140 would also round structs and arrays up to 16 bytes: the same here,
since every member is a 16-byte row.)
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

# Shared with the shaders (emitted as #defines).
MAX_TEXTURES = 8
MAX_EFFECT_PARAMS = 16        # vec4 parameters per material slot of an external effect
SRC_CONST, SRC_TEX, SRC_COLOR, SRC_OPACITY, SRC_PRIMVAR = 0, 1, 2, 3, 4
TEX_2D, TEX_UDIM = 1, 2

# (base alignment, size) in bytes of the GLSL types the material block uses (std430).
SCALAR_TYPES = {"float": (4, 4), "int": (4, 4), "uint": (4, 4),
                "vec2": (8, 8), "ivec2": (8, 8), "uvec2": (8, 8),
                "vec3": (16, 12), "ivec3": (16, 12), "uvec3": (16, 12),
                "vec4": (16, 16), "ivec4": (16, 16), "uvec4": (16, 16)}
WORD = 4


def _round_up(n: int, a: int) -> int:
    return (n + a - 1) // a * a


@dataclass(frozen=True)
class Field:
    name: str
    type: str                   # a SCALAR_TYPES name or a Struct's name
    count: int | str = 1        # 1, an int, or a name of CONSTANTS (the GLSL array size)
    doc: str = ""

    @property
    def length(self) -> int:
        return self.count if isinstance(self.count, int) else CONSTANTS[self.count]


@dataclass(frozen=True)
class Struct:
    """A std430 struct; ``at`` gives a member's offset in 32-bit words."""

    name: str
    fields: tuple[Field, ...]

    @property
    def align(self) -> int:
        return max(_align_size(f.type)[0] for f in self.fields)

    def _offsets(self) -> list[tuple[Field, int, int]]:
        """(field, byte offset, byte size of all its elements)."""
        out, o = [], 0
        for f in self.fields:
            a, s = _align_size(f.type)
            stride = _round_up(s, a)
            o = _round_up(o, a)
            size = stride * f.length if f.count != 1 else s
            out.append((f, o, size))
            o += size
        return out

    @property
    def size(self) -> int:
        """Bytes of one struct (the array stride of an array of it)."""
        f, o, s = self._offsets()[-1]
        return _round_up(o + s, self.align)

    @property
    def words(self) -> int:
        return self.size // WORD

    def at(self, name: str) -> int:
        """The 32-bit word offset of member ``name`` inside one struct."""
        for f, o, _s in self._offsets():
            if f.name == name:
                return o // WORD
        raise KeyError(f"{self.name} has no field {name}")

    def stride(self, name: str) -> int:
        """The word stride of array member ``name``."""
        f = next(f for f in self.fields if f.name == name)
        a, s = _align_size(f.type)
        return _round_up(s, a) // WORD

    def glsl(self) -> str:
        lines = [f"struct {self.name} {{"]
        for f in self.fields:
            decl = f"    {f.type} {f.name}" + ("" if f.count == 1 else f"[{f.count}]") + ";"
            doc = f.doc.split("\n") if f.doc else []
            if not doc:
                lines.append(decl)
                continue
            pad = max(len(decl) + 1, 33)
            lines.append(f"{decl:<{pad}}// {doc[0]}")
            lines.extend(" " * pad + f"// {d}" for d in doc[1:])
        return "\n".join(lines) + "\n};\n"


def _align_size(type_name: str) -> tuple[int, int]:
    if type_name in SCALAR_TYPES:
        return SCALAR_TYPES[type_name]
    s = STRUCTS[type_name]
    return s.align, s.size


CONSTANTS = {"MAX_TEXTURES": MAX_TEXTURES}

TEXTURE_SLOT = Struct("TextureSlot", (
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

MATERIAL = Struct("Material", (
    Field("diffuse_opacity", "vec4", doc="diffuseColor, opacity"),
    Field("emissive_occlusion", "vec4", doc="emissiveColor, occlusion"),
    Field("specular_workflow", "vec4", doc="specularColor, useSpecularWorkflow"),
    Field("params0", "vec4", doc="metallic, roughness, clearcoat, clearcoatRoughness"),
    Field("params1", "vec4", doc="ior, opacityThreshold, opacityMode presence (1) or not"),
    Field("normal", "vec4", doc="the constant tangent-space normal"),
    Field("tex", "TextureSlot", "MAX_TEXTURES"),
))

STRUCTS = {s.name: s for s in (TEXTURE_SLOT, MATERIAL)}
MATERIAL_BINDING = 1
EFFECT_PARAMS_BINDING = 2
EFFECT_PARAMS_BYTES = MAX_EFFECT_PARAMS * SCALAR_TYPES["vec4"][1]   # per material slot
MATERIAL_FLOATS = MATERIAL.words               # 32-bit words per material (the buffer stride)
TEXTURE_SLOT_FLOATS = TEXTURE_SLOT.words


def generated_path() -> Path:
    """shaders/material_block.glsl of the hdfx.shaders package (the source tree's in an
    editable install)."""
    import hdfx.shaders

    return Path(hdfx.shaders.__file__).resolve().parent / "material_block.glsl"


def emit_glsl() -> str:
    """The text of shaders/material_block.glsl."""
    out = ["// GENERATED by hdfx.materials.layout (materials/layout.py) - do not edit here:",
           "// edit the layout there and run `python -m hdfx.materials.layout`. The material",
           "// block: one Material per material slot (std430), indexed by the instance's",
           "// material slot, and the constants the packer shares with the shaders.",
           "#ifndef HDFX_MATERIAL_BLOCK", "#define HDFX_MATERIAL_BLOCK",
           "#ifndef MAX_TEXTURES", f"#define MAX_TEXTURES {MAX_TEXTURES}", "#endif",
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
    text = emit_glsl()
    target = generated_path()
    if argv and "--check" in argv:
        same = target.exists() and target.read_text() == text
        print(f"{target.name}: {'up to date' if same else 'stale'}")
        return 0 if same else 1
    target.write_text(text)
    print(f"wrote {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
