"""Assets are read as regular files only (issue 15, deliverable 2): a named pipe, a device,
a folder or a link loop as the stage, a layer, a texture, an IES profile, the OCIO config or
an effect is a clear error or a warning with a fallback - never a hang. Real FIFOs
(``os.mkfifo``) and a subprocess timeout: a hang fails the test instead of blocking it."""
from __future__ import annotations

import os

import numpy as np
import OpenImageIO as oiio
import pytest
from conftest import run_cli
from stages import camera

TIMEOUT = 120

STAGE = """#usda 1.0
(
    upAxis = "Y"
    {sublayers}
)
def Mesh "quad" (prepend apiSchemas = ["MaterialBindingAPI"])
{{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-1,-1,0), (1,-1,0), (1,1,0), (-1,1,0)]
    texCoord2f[] primvars:st = [(0,0), (1,0), (1,1), (0,1)] (interpolation = "vertex")
    uniform token subdivisionScheme = "none"
    rel material:binding = </Looks/M>
}}
{extra}
def SphereLight "lamp" (prepend apiSchemas = ["ShapingAPI"])
{{
    float inputs:intensity = 5
    {ies}
    double3 xformOp:translate = (0, 0, 3)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
{camera}def Scope "Looks"
{{
    def Material "M"
    {{
        token outputs:surface.connect = </Looks/M/PS.outputs:surface>
        {effect}
        def Shader "PS"
        {{
            uniform token info:id = "UsdPreviewSurface"
            color3f inputs:diffuseColor.connect = </Looks/M/Tex.outputs:rgb>
            token outputs:surface
        }}
        def Shader "Tex"
        {{
            uniform token info:id = "UsdUVTexture"
            asset inputs:file = @{texture}@
            float4 inputs:fallback = (0, 1, 0, 1)
            float3 outputs:rgb
        }}
    }}
}}
"""

EFFECT_BLOCK = """token outputs:hdfx:surface.connect = </Looks/M/Fx.outputs:surface>
        def Shader "Fx"
        {
            uniform token info:implementationSource = "sourceAsset"
            asset info:glslfx:sourceAsset = @fx.glsl@
            token outputs:surface
        }"""


def write_stage(tmp_path, texture="missing.png", sublayers="", extra="", ies="", effect=""):
    path = tmp_path / "s.usda"
    path.write_text(STAGE.format(camera=camera(5), texture=texture, sublayers=sublayers, extra=extra,
                                 ies=ies,
                                 effect=effect))
    return path


def render(tmp_path, stage, *flags):
    return run_cli("render", str(stage), str(tmp_path / "out.exr"), "--imageWidth", "32",
                   "--quiet", *flags, timeout=TIMEOUT)


def error_line(proc) -> str:
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("hdfx: error:")]
    assert len(lines) == 1, proc.stderr
    return lines[0]


def centre(tmp_path):
    return oiio.ImageBuf(str(tmp_path / "out.exr")).get_pixels(oiio.FLOAT)[16, 16]


def test_fifo_as_the_stage(tmp_path):
    fifo = tmp_path / "stage.usda"
    os.mkfifo(fifo)
    line = error_line(render(tmp_path, fifo))
    assert str(fifo) in line and "named pipe" in line


def test_link_loop_as_the_stage(tmp_path):
    a, b = tmp_path / "a.usda", tmp_path / "b.usda"
    os.symlink(b, a)
    os.symlink(a, b)
    line = error_line(render(tmp_path, a))
    assert str(a) in line and "symbolic links" in line


def test_device_as_the_stage(tmp_path):
    line = error_line(render(tmp_path, "/dev/zero"))
    assert "/dev/zero" in line and "device" in line


@pytest.mark.parametrize("arc", ["sublayer", "reference", "payload"])
def test_fifo_as_a_layer(tmp_path, arc):
    fifo = tmp_path / "layer.usda"
    os.mkfifo(fifo)
    if arc == "sublayer":
        stage = write_stage(tmp_path, sublayers="subLayers = [@./layer.usda@]")
    else:
        kind = "references" if arc == "reference" else "payload"
        stage = write_stage(tmp_path, extra=f'def Xform "arc" (prepend {kind} = @./layer.usda@) {{}}')
    line = error_line(render(tmp_path, stage))
    assert str(fifo) in line and "named pipe" in line and str(stage) in line


@pytest.mark.parametrize("kind", ["fifo", "device", "folder"])
def test_special_texture_warns_and_uses_the_fallback(tmp_path, kind):
    if kind == "fifo":
        target = tmp_path / "tex.png"
        os.mkfifo(target)
    elif kind == "device":
        target = "/dev/zero"
    else:
        target = tmp_path / "texdir.png"
        target.mkdir()
    stage = write_stage(tmp_path, texture=str(target))
    proc = render(tmp_path, stage, "--shading", "unlit")
    assert proc.returncode == 0, proc.stderr
    warnings = [ln for ln in proc.stderr.splitlines() if ln.startswith("hdfx: warning:")]
    assert any(str(target) in w for w in warnings), proc.stderr
    r, g, b, a = centre(tmp_path)
    assert g > 0.5 and r < 0.1 and b < 0.1 and a > 0.99     # the (0, 1, 0) fallback


def test_fifo_as_the_ies_profile_warns(tmp_path):
    fifo = tmp_path / "lamp.ies"
    os.mkfifo(fifo)
    stage = write_stage(tmp_path, ies=f"asset inputs:shaping:ies:file = @{fifo}@")
    proc = render(tmp_path, stage)
    assert proc.returncode == 0, proc.stderr
    assert any(str(fifo) in ln for ln in proc.stderr.splitlines()
               if ln.startswith("hdfx: warning:")), proc.stderr
    assert np.isfinite(centre(tmp_path)).all()


def test_fifo_as_the_ocio_config(tmp_path):
    fifo = tmp_path / "config.ocio"
    os.mkfifo(fifo)
    stage = write_stage(tmp_path)
    proc = run_cli("render", str(stage), str(tmp_path / "out.png"), "--imageWidth", "32",
                   "--colorCorrectionMode", "openColorIO", "--ocioConfig", str(fifo), "--quiet",
                   timeout=TIMEOUT)
    line = error_line(proc)
    assert str(fifo) in line and "named pipe" in line
    env_proc = run_cli("render", str(stage), str(tmp_path / "out.png"), "--imageWidth", "32",
                       "--colorCorrectionMode", "openColorIO", "--quiet",
                       env={"OCIO": str(fifo)}, timeout=TIMEOUT)
    assert str(fifo) in error_line(env_proc)


def test_fifo_as_the_effect_warns_and_falls_back(tmp_path):
    os.mkfifo(tmp_path / "fx.glsl")
    stage = write_stage(tmp_path, effect=EFFECT_BLOCK)
    proc = render(tmp_path, stage)
    assert proc.returncode == 0, proc.stderr
    assert any("fx.glsl" in ln and "named pipe" in ln for ln in proc.stderr.splitlines()
               if ln.startswith("hdfx: warning:")), proc.stderr


def test_fifo_included_by_an_effect_is_an_error(tmp_path):
    (tmp_path / "fx.glsl").write_text('#include "pipe.glsl"\n'
                                      'vec4 hdfx_effect(EffectInput e) { return vec4(1.0); }\n')
    os.mkfifo(tmp_path / "pipe.glsl")
    stage = write_stage(tmp_path, effect=EFFECT_BLOCK)
    line = error_line(render(tmp_path, stage))
    assert "pipe.glsl" in line and "named pipe" in line
