"""The GPU block layouts of the lights, declared once: the light records, the LightConstants
block (records, the dome, the group table) and the shadow records with ShadowConstants.

The packing code takes its offsets from here (``DISTANT.at("irradiance")``) and the GLSL
declarations are emitted from here into ``shaders/light_records.glsl`` (committed, so the
shader sources stay plain files; ``python -m hdfx.lights.layout`` rewrites it, and
tests/test_light_layout.py checks without GL that the file is what this module emits and
that the packers write where the layout says). Every member is a vec4, ivec4 or mat4, so
std140 offsets (gl/block_layout.py, shared with the material block) are plain running sums
of 16-byte rows.
"""
from __future__ import annotations

import sys
from pathlib import Path

from hdfx.gl.block_layout import (Block, Field, Layout, Struct, generated_banner, shader_path,
                                  write_generated)

MAX_DISTANT = 8
MAX_SPHERE = 64
MAX_RECT = 8
MAX_DOME_LEVELS = 16
LIGHT_SLOTS = MAX_DISTANT + MAX_SPHERE + MAX_RECT
# Shadow records: 0-31 the lights with link bits (distant 0-7, the first 16 sphere lights
# 8-23, rect/disk/cylinder 24-31), 32-47 the dome's occlusion maps, 48-71 the extra
# cascades of distant lights (only when some light cascades), 72-119 sphere lights 16-63
# (only when one of those has a map).
LINKED_SPHERES = 16
MAX_SHADOW_RECORDS = 48
MAX_SHADOW_RECORDS_CASCADED = 72
EXTRA_LIGHT_RECORDS = 72
MAX_SHADOW_RECORDS_MANY = EXTRA_LIGHT_RECORDS + MAX_SPHERE - LINKED_SPHERES


CONSTANTS = {"MAX_DISTANT_LIGHTS": MAX_DISTANT, "MAX_SPHERE_LIGHTS": MAX_SPHERE,
             "MAX_RECT_LIGHTS": MAX_RECT, "MAX_DOME_LEVELS": MAX_DOME_LEVELS,
             "MAX_LIGHT_SLOTS": LIGHT_SLOTS, "2 * MAX_DOME_LEVELS": 2 * MAX_DOME_LEVELS,
             "MAX_SHADOW_RECORDS": MAX_SHADOW_RECORDS}


LAYOUT = Layout("std140", CONSTANTS, doc_column=24)


# Fields that several records share, declared once.
MULTIPLIERS = Field("params", "vec4", doc="x: diffuse multiplier, y: specular multiplier")
IES_FRAME = Field("ies", "vec4",
                  doc="xyz: the light's +X axis (world, unit; phi = 0), w: angleScale")

DISTANT = Struct(LAYOUT, "DistantLight", (
    Field("direction", "vec4", doc="xyz: unit vector towards the light (world); w: angular "
                                   "radius (rad)"),
    Field("irradiance", "vec4", doc="rgb: irradiance on a surface facing the light"),
    MULTIPLIERS,
))

SPHERE = Struct(LAYOUT, "SphereLight", (
    Field("position", "vec4", doc="xyz: centre (world); w: radius (0: a point)"),
    Field("radiance", "vec4", doc="rgb: radiance L of the surface (nits, normalize already\n"
                                  "applied); for a point: its radiant intensity"),
    MULTIPLIERS,
    Field("axis", "vec4", doc="xyz: emission axis (the light's -Z, world); w: 1 if shaped"),
    Field("cone", "vec4", doc="x: cos(coneAngle), y: cos(coneAngle * (1 - softness)),\n"
                              "z: focus"),
    Field("focus_tint", "vec4", doc="rgb: focusTint; w: IES profile: 0 none, else\n"
                                    "+-(band + 1), band its rows of u_ies (the light's slot),\n"
                                    "negative: a mirrored frame"),
    IES_FRAME,
))

RECT = Struct(LAYOUT, "RectLight", (
    Field("centre", "vec4", doc="xyz: centre (world)"),
    Field("half_u", "vec4", doc="xyz: half the width along the light's X (world, scaled);\n"
                                "cylinder: half the length along its axis"),
    Field("half_v", "vec4", doc="xyz: half the height along the light's Y; cylinder: x the "
                                "radius"),
    Field("emit", "vec4", doc="xyz: the light's -Z (world, unit): the emission direction of\n"
                              "a rect or disk, the shaping axis of all three; w: 0 rect,\n"
                              "1 disk, 2 cylinder"),
    Field("radiance", "vec4", doc="rgb: radiance L (normalize applied)"),
    MULTIPLIERS,
    Field("texture", "vec4", doc="RectLight texture:file: rgb its mean, w: array layer + 1\n"
                                 "(0: none)"),
    Field("ies_axis", "vec4", doc="IES profile: xyz the light's -Z (world, unit; theta = 0),\n"
                                  "w: 0 none, else +-(band + 1), band its rows of u_ies,\n"
                                  "negative: mirrored frame"),
    IES_FRAME,
    Field("cone", "vec4", doc="ShapingAPI: x cos(coneAngle), y cos(coneAngle (1 -\n"
                              "softness)), z focus, w 1 if shaped"),
    Field("focus_tint", "vec4", doc="rgb: focusTint"),
))

SHADOW_RECORD = Struct(LAYOUT, "ShadowRecord", (
    Field("color", "vec4", doc="rgb: shadow:color; w: kind (0 none, 1 perspective, 2 omni\n"
                               "3x2, 3 ortho)"),
    Field("rect", "vec4", doc="xy: atlas uv of the map's (omni: face 0's) lower-left\n"
                              "corner; zw: uv size of one map (face)"),
    Field("depth", "vec4", doc="x, y: stored z -> linear depth d (perspective and omni:\n"
                               "d = y / (z + x); orthographic: d = y - z x); z: world size of\n"
                               "the map's uv unit per unit depth (orthographic: the constant\n"
                               "world size); w: texels across one map (face)"),
    Field("soft", "vec4", doc="xy: penumbra half-sizes (world half-extents of the emitter\n"
                              "along the light's x and y; distant: tan of the angular\n"
                              "radius); z: 1 rectangle kernel; w: 1 PCSS, 0 hard PCF"),
    Field("falloff", "vec4", doc="x: shadow:distance (0: no limit); y: shadow:falloff;\n"
                                 "z: falloffGamma; w: 1 if the limit is the distance to the\n"
                                 "light (distance unset)"),
    Field("origin", "vec4", doc="xyz: the light's centre (world; unused for distant lights);\n"
                                "w: the dome direction's weight. A cascade record: x its\n"
                                "slice's far view depth, y the blend band, z its PCSS cap"),
    Field("matrix", "mat4", doc="world -> the map's reversed-Z clip space (unused for omni)"),
))

LIGHT_CONSTANTS = Block(LAYOUT, "LightConstants", 1, (
    Field("u_distant", "DistantLight", "MAX_DISTANT_LIGHTS"),
    Field("u_sphere", "SphereLight", "MAX_SPHERE_LIGHTS"),
    Field("u_dome_radiance", "vec4", doc="The dome (passes/lighting.py DomePacking.floats).\n"
                                         "rgb: uniform radiance (textureless domes, means of\n"
                                         "extra maps)"),
    Field("u_dome_params", "vec4", doc="x: diffuse multiplier, y: specular multiplier,\n"
                                       "z: the prefiltered map's last mip, w: 1 with a map"),
    Field("u_dome_scale", "vec4", doc="rgb: the textured dome's intensity x exposure x "
                                      "colour"),
    Field("u_dome_to_map", "vec4", 3, doc="rows: world -> the map frame (OpenEXR lat-long,\n"
                                          "+Y pole)"),
    Field("u_dome_sh", "vec4", 9, doc="rgb: cosine-convolved SH9 of the map (map frame),\n"
                                      "E = sum c Y"),
    Field("u_dome_poles", "vec4", "2 * MAX_DOME_LEVELS",
          doc="rgb: per mip, the mean of its -Y and +Y rows"),
    Field("u_rect", "RectLight", "MAX_RECT_LIGHTS"),
    Field("u_light_group", "ivec4", "MAX_LIGHT_SLOTS",
          doc="The group table (lighting.py light_groups): group g walks\n"
              "u_light_order[x, y) of u_light_group[g]"),
    Field("u_light_order", "ivec4", "MAX_LIGHT_SLOTS",
          doc="x: the light's slot (its index in u_distant, u_sphere, u_rect\n"
              "counted on), y: its cascade count, z: its light-link bit\n"
              "(-1: none, always linked), w: its shadow record"),
))

SHADOW_CONSTANTS = Block(LAYOUT, "ShadowConstants", 2, (
    Field("u_shadow_rec", "ShadowRecord", "MAX_SHADOW_RECORDS"),
))



def generated_path() -> Path:
    return shader_path("light_records.glsl")


def emit_glsl() -> str:
    """The text of shaders/light_records.glsl."""
    out = generated_banner(
        "hdfx.lights.layout", "delegate/lights/layout.py",
        ["The light records, LightConstants, the shadow records and ShadowConstants (std140,",
         "vec4 rows)."], "HDFX_LIGHT_RECORDS")
    for name in ("MAX_DISTANT_LIGHTS", "MAX_SPHERE_LIGHTS", "MAX_RECT_LIGHTS",
                 "MAX_DOME_LEVELS"):
        out += [f"#ifndef {name}", f"#define {name} {CONSTANTS[name]}", "#endif"]
    out.append("#define MAX_LIGHT_SLOTS (MAX_DISTANT_LIGHTS + MAX_SPHERE_LIGHTS + "
               "MAX_RECT_LIGHTS)")
    out += ["// Records 32..47: the dome's own occlusion maps (HAS_DOME_SHADOWMAPS); 48..71:",
            "// the extra cascades of distant lights (SHADOW_CASCADES); 72..: sphere lights",
            f"// {LINKED_SPHERES} and up (SHADOW_MANY_RECORDS).",
            "#ifndef MAX_SHADOW_RECORDS", "#if defined(SHADOW_MANY_RECORDS)",
            f"#define MAX_SHADOW_RECORDS {MAX_SHADOW_RECORDS_MANY}",
            "#elif defined(SHADOW_CASCADES)",
            f"#define MAX_SHADOW_RECORDS {MAX_SHADOW_RECORDS_CASCADED}", "#else",
            f"#define MAX_SHADOW_RECORDS {MAX_SHADOW_RECORDS}", "#endif", "#endif", ""]
    for s in (DISTANT, SPHERE, RECT, SHADOW_RECORD):
        out.append(s.glsl())
    out.append(LIGHT_CONSTANTS.glsl())
    out.append(SHADOW_CONSTANTS.glsl())
    out.append("#endif")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    return write_generated(emit_glsl(), generated_path(), argv)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
