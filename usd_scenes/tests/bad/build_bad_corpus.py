"""Writes the bad-input corpus of issue 15 into this folder: small stages and asset files,
one per way an input can be wrong, and ``expected.json``, the outcome each must have
(``tests/test_bad_corpus.py`` runs every case through the CLI). Special files (FIFOs, devices,
link loops) cannot live in git: tests/test_special_files.py makes them at test time.

Run from anywhere: ``python usd_scenes/tests/bad/build_bad_corpus.py``, or as part of
``usd_scenes/tests/build_test_stages.py`` (which calls ``main(out / "bad")``). Deterministic."""
from __future__ import annotations

import json
from pathlib import Path

HERE = Path(__file__).resolve().parent

SCENE = """#usda 1.0
(
    startTimeCode = 1
    endTimeCode = 3
    upAxis = "Y"
)
def Xform "World"
{{
    def Sphere "Ball" (prepend apiSchemas = ["MaterialBindingAPI"])
    {{
        double radius = 1
        rel material:binding = </Looks/M>
    }}
    def Mesh "Floor"
    {{
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
        point3f[] points = [(-3, -1, 3), (3, -1, 3), (3, -1, -3), (-3, -1, -3)]
        uniform token subdivisionScheme = "none"
    }}
    def DistantLight "Sun"
    {{
        float inputs:intensity = 2
        bool inputs:normalize = 1
        float3 xformOp:rotateXYZ = (-40, 20, 0)
        uniform token[] xformOpOrder = ["xformOp:rotateXYZ"]
    }}
{extra}
}}
def Camera "main_cam"
{{
    float focalLength{focal}
    float horizontalAperture = {haperture}
    float verticalAperture = 24
{clipping}    double3 xformOp:translate = (0, 0, 8)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
def Scope "Looks"
{{
    def Material "M"
    {{
        token outputs:surface.connect = </Looks/M/PS.outputs:surface>
{material}        def Shader "PS"
        {{
            uniform token info:id = "UsdPreviewSurface"
            color3f inputs:diffuseColor{diffuse}
            token outputs:surface
        }}
{texture}    }}
}}
"""


def scene(extra="", focal=" = 35", haperture="24", clipping="", material="", diffuse=" = (0.8, 0.5, 0.2)",
          texture="", head=""):
    text = SCENE.format(extra=extra, focal=focal, haperture=haperture, clipping=clipping,
                        material=material, diffuse=diffuse, texture=texture)
    if head:
        text = text.replace("    upAxis = \"Y\"\n", f"    upAxis = \"Y\"\n    {head}\n", 1)
    return text


def effect_material(path: str) -> str:
    return (f"        token outputs:hdfx:surface.connect = </Looks/M/Fx.outputs:surface>\n"
            f"        def Shader \"Fx\"\n        {{\n"
            f"            uniform token info:implementationSource = \"sourceAsset\"\n"
            f"            asset info:glslfx:sourceAsset = @{path}@\n"
            f"            token outputs:surface\n        }}\n")


def texture_shader(path: str) -> str:
    return ("        def Shader \"Tex\"\n        {\n"
            "            uniform token info:id = \"UsdUVTexture\"\n"
            f"            asset inputs:file = @{path}@\n"
            "            float4 inputs:fallback = (0, 1, 0, 1)\n"
            "            float3 outputs:rgb\n        }\n")


TEX = " .connect = </Looks/M/Tex.outputs:rgb>".replace(" .", ".")
ENTRY = "vec4 hdfx_effect(EffectInput e) {\n    return vec4(0.2, 0.7, 0.3, 1.0);\n}\n"

FILES: dict[str, str | bytes] = {
    "light_nan_translate.usda": scene(extra="""    def SphereLight "Lamp"
    {
        float inputs:intensity = 30
        double3 xformOp:translate = (nan, 2, 2)
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }"""),
    "light_nan_intensity.usda": scene(extra="""    def SphereLight "Lamp"
    {
        float inputs:intensity = nan
        double3 xformOp:translate = (1, 2, 2)
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }"""),
    "light_inf_color.usda": scene(extra="""    def RectLight "Panel"
    {
        color3f inputs:color = (inf, 1, 1)
        double3 xformOp:translate = (0, 3, 0)
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }"""),
    "distant_nan_rotation.usda": scene(extra="""    def DistantLight "Tilted"
    {
        float inputs:intensity = 2
        float3 xformOp:rotateXYZ = (nan, 0, 0)
        uniform token[] xformOpOrder = ["xformOp:rotateXYZ"]
    }"""),
    "xform_inf.usda": scene(extra="""    def Xform "Far"
    {
        double3 xformOp:translate = (inf, 0, 0)
        uniform token[] xformOpOrder = ["xformOp:translate"]
        def Sphere "Moon"
        {
            double radius = 0.3
        }
    }"""),
    "xform_nan_scale_at_frame_2.usda": scene(extra="""    def Xform "Pulse"
    {
        float3 xformOp:scale.timeSamples = {1: (1, 1, 1), 2: (nan, 1, 1), 3: (1, 1, 1)}
        uniform token[] xformOpOrder = ["xformOp:scale"]
        def Cube "Box"
        {
            double size = 0.5
        }
    }"""),
    "camera_focal_zero.usda": scene(focal=" = 0"),
    "camera_negative_aperture.usda": scene(haperture="-24"),
    "camera_clipping_inverted.usda": scene(clipping="    float2 clippingRange = (100, 1)\n"),
    "camera_nan_at_frame_2.usda": scene(focal=".timeSamples = {1: 35, 2: nan, 3: 35}"),
    "missing_reference.usda": scene(extra="""    def Xform "Ref" (prepend references = @./does_not_exist.usda@)
    {
    }"""),
    "sublayer_cycle_a.usda": scene(head="subLayers = [@./sublayer_cycle_b.usda@]"),
    "sublayer_cycle_b.usda": "#usda 1.0\n(\n    subLayers = [@./sublayer_cycle_a.usda@]\n)\n",
    "self_reference.usda": scene(extra="""    def Xform "Loop" (prepend references = @./self_reference.usda@</World>)
    {
    }"""),
    "effects/include_passwd.glsl": '#include "/etc/passwd"\n' + ENTRY,
    "effects/include_dotdot.glsl": '#include "../../../../../../../../../etc/hostname"\n' + ENTRY,
    "effects/include_proc_environ.glsl": '#include "/proc/self/environ"\n' + ENTRY,
    "effects/compile_error.glsl": "// @param float gain = 1\nvec4 hdfx_effect(EffectInput e) {\n"
                                  "    float x = not_declared_anywhere;\n"
                                  "    return vec4(x);\n}\n",
    "effects/no_entry_point.glsl": "float unused_function() { return 1.0; }\n",
    "effects/binary.glsl": bytes(range(256)) * 8,
    "effects/too_many_params.glsl": "".join(f"// @param float p{i} = {i}\n" for i in range(24))
    + "vec4 hdfx_effect(EffectInput e) {\n    return vec4(vec3("
    + " + ".join(f"hdfx_param(PARAM_p{i}).x" for i in range(24)) + ") * 0.0, 1.0);\n}\n",
    "effect_include_passwd.usda": scene(material=effect_material("effects/include_passwd.glsl")),
    "effect_include_dotdot.usda": scene(material=effect_material("effects/include_dotdot.glsl")),
    "effect_include_environ.usda": scene(material=effect_material(
        "effects/include_proc_environ.glsl")),
    "effect_compile_error.usda": scene(material=effect_material("effects/compile_error.glsl")),
    "effect_no_entry_point.usda": scene(material=effect_material("effects/no_entry_point.glsl")),
    "effect_binary.usda": scene(material=effect_material("effects/binary.glsl")),
    "effect_too_many_params.usda": scene(material=effect_material(
        "effects/too_many_params.glsl")),
    "effect_missing.usda": scene(material=effect_material("effects/not_there.glsl")),
    "texture_missing.usda": scene(diffuse=TEX, texture=texture_shader("textures/not_there.png")),
    "texture_corrupt.usda": scene(diffuse=TEX, texture=texture_shader("textures/corrupt.png")),
    "textures/corrupt.png": b"\x89PNG\r\n\x1a\n" + bytes((i * 37) % 251 for i in range(300)),
    "texture_inf.usda": scene(diffuse=TEX, texture=texture_shader("textures/inf.exr")),
    "ies_garbage.usda": scene(extra="""    def SphereLight "Spot" (prepend apiSchemas = ["ShapingAPI"])
    {
        float inputs:intensity = 30
        asset inputs:shaping:ies:file = @textures/garbage.ies@
        double3 xformOp:translate = (0, 3, 0)
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }"""),
    "textures/garbage.ies": "IESNA:LM-63-2002\nTILT=NONE\n1 1000 1 banana\n",
    "good.usda": scene(),
}

# expected outcomes: exit status and words every report must contain ({dir}: this folder)
CASES = [
    {"stage": "nan_points.usda", "exit": 0, "stderr": ["warning", "/World/NanPoints"]},
    {"stage": "bad_indices.usda", "exit": 0, "stderr": ["warning", "/World/BadIndices"]},
    {"stage": "empty.usda", "exit": 2, "stderr": ["nothing to render"]},
    {"stage": "corrupt.usda", "exit": 2, "stderr": ["cannot open stage", "corrupt.usda"]},
    {"stage": "light_nan_translate.usda", "exit": 0,
     "stderr": ["/World/Lamp", "xformOp:translate", "frame 1"]},
    {"stage": "light_nan_intensity.usda", "exit": 0, "stderr": ["/World/Lamp", "inputs:intensity"]},
    {"stage": "light_inf_color.usda", "exit": 0, "stderr": ["/World/Panel", "inputs:color"]},
    {"stage": "distant_nan_rotation.usda", "exit": 0,
     "stderr": ["/World/Tilted", "xformOp:rotateXYZ"]},
    {"stage": "xform_inf.usda", "exit": 0, "stderr": ["/World/Far/Moon", "xformOp:translate"]},
    {"stage": "xform_nan_scale_at_frame_2.usda", "frames": "1:3", "exit": 0,
     "stderr": ["/World/Pulse/Box", "xformOp:scale", "frame 2"]},
    {"stage": "camera_focal_zero.usda", "exit": 2, "stderr": ["/main_cam", "focalLength"]},
    {"stage": "camera_negative_aperture.usda", "exit": 2,
     "stderr": ["/main_cam", "horizontalAperture"]},
    {"stage": "camera_clipping_inverted.usda", "exit": 2, "stderr": ["/main_cam", "near < far"]},
    {"stage": "camera_nan_at_frame_2.usda", "frames": "1:3", "exit": 2,
     "stderr": ["/main_cam", "frame 2", "1 of 3"]},
    {"stage": "missing_reference.usda", "exit": 0, "stderr": ["warning", "does_not_exist.usda"]},
    {"stage": "sublayer_cycle_a.usda", "exit": 0, "stderr": []},
    {"stage": "self_reference.usda", "exit": 0, "stderr": ["warning"]},
    {"stage": "effect_include_passwd.usda", "exit": 2,
     "stderr": ["/etc/passwd", "include_passwd.glsl"], "never": ["root:"]},
    {"stage": "effect_include_dotdot.usda", "exit": 2,
     "stderr": ["etc/hostname", "outside"]},
    {"stage": "effect_include_environ.usda", "exit": 2,
     "stderr": ["/proc/self/environ"], "never": ["PATH="]},
    {"stage": "effect_compile_error.usda", "exit": 2,
     "stderr": ["compile_error.glsl:3:", "not_declared_anywhere"],
     "never": ["external_surface.frag.glsl:"]},
    {"stage": "effect_no_entry_point.usda", "exit": 2, "stderr": ["no_entry_point.glsl",
                                                                  "hdfx_effect"]},
    {"stage": "effect_binary.usda", "exit": 2, "stderr": ["binary.glsl", "not a GLSL text file"]},
    {"stage": "effect_too_many_params.usda", "exit": 2,
     "stderr": ["too_many_params.glsl", "at most 15 numeric"]},
    {"stage": "effect_missing.usda", "exit": 0, "stderr": ["warning", "not_there.glsl"]},
    {"stage": "texture_missing.usda", "exit": 0, "stderr": ["warning", "not_there.png"]},
    {"stage": "texture_corrupt.usda", "exit": 0, "stderr": ["warning", "corrupt.png"]},
    {"stage": "texture_inf.usda", "exit": 0, "stderr": ["warning", "NaN/Inf texels"]},
    {"stage": "ies_garbage.usda", "exit": 0, "stderr": ["warning", "garbage.ies"]},
    {"stage": "good.usda", "args": ["--camera", "/nope"], "exit": 2, "stderr": ["/nope",
                                                                             "not found"]},
    {"stage": "good.usda", "frames": "1:5x-1", "exit": 2, "stderr": ["1:5x-1"]},
    {"stage": "good.usda", "output": "f.####.png", "args": ["--aov", "color", "depth"],
     "exit": 2, "stderr": ["--aov depth"]},
    {"stage": "good.usda", "args": ["--textureMaxSize", "0"], "exit": 2,
     "stderr": ["--textureMaxSize"]},
    {"stage": "good.usda", "args": ["--mask", "World"], "exit": 2, "stderr": ["--mask"]},
    {"stage": "good.usda", "args": ["--imageWidth", "0"], "exit": 2, "stderr": ["--imageWidth"]},
    {"stage": "good.usda", "output": "f.exr", "frames": "1:3", "exit": 2,
     "stderr": ["placeholder"]},
    {"stage": "good.usda", "output": "f.####.bmp", "exit": 2, "stderr": [".bmp"]},
    {"stage": "good.usda", "args": ["--colorCorrectionMode", "openColorIO", "--ocioView",
                                    "NoSuchView"], "output": "f.####.png", "exit": 2,
     "stderr": ["NoSuchView"]},
    {"stage": "does_not_exist.usda", "exit": 2, "stderr": ["does_not_exist.usda", "not found"]},
]


def main(out: Path = HERE) -> None:
    for name, content in FILES.items():
        path = out / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
    import numpy as np
    import OpenImageIO as oiio

    inf = np.full((8, 8, 3), 0.5, np.float32)
    inf[:, :4] = np.inf
    writer = oiio.ImageOutput.create(str(out / "textures" / "inf.exr"))
    spec = oiio.ImageSpec(8, 8, 3, oiio.FLOAT)
    spec.attribute("compression", "none")
    spec.attribute("DateTime", "2026:01:01 00:00:00")     # fixed: the file is reproducible
    writer.open(str(out / "textures" / "inf.exr"), spec)
    writer.write_image(inf)
    writer.close()
    (out / "expected.json").write_text(json.dumps(CASES, indent=1) + "\n")


if __name__ == "__main__":
    main()
