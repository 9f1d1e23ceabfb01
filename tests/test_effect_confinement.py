"""Effect includes are confined and effect errors are user errors (issue 15, deliverable 3):
an effect includes only files of its own folder and hdfx's shader library; an include
outside is an error naming the path that never prints the target's content; compile errors
point at the effect's file and line and exit 2."""
from __future__ import annotations

import os

import OpenImageIO as oiio
import pytest
from conftest import run_cli
from stages import effect_stage

from hdfx.gl.shader_source import ShaderSourceError, assemble

STAGE = effect_stage("fx/effect.glsl")

EFFECT = """// @param float gain = 1
{include}
vec4 hdfx_effect(EffectInput e) {{
    return vec4({body}, 1.0);
}}
"""


def make(tmp_path, include="", body="vec3(0.2, 0.9, 0.1)", text=None):
    (tmp_path / "fx").mkdir(exist_ok=True)
    effect = tmp_path / "fx" / "effect.glsl"
    effect.write_text(text if text is not None else EFFECT.format(include=include, body=body))
    stage = tmp_path / "s.usda"
    stage.write_text(STAGE)
    return stage, effect


def render(tmp_path, stage, **env):
    return run_cli("render", str(stage), str(tmp_path / "out.exr"), "--imageWidth", "48",
                   "--quiet", env=env)


def one_error(proc) -> str:
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and "internal error" not in proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("hdfx: error:")]
    assert len(errors) == 1, proc.stderr
    return errors[0]


def test_include_from_the_effect_folder_renders(tmp_path):
    (tmp_path / "fx").mkdir()
    (tmp_path / "fx" / "lib").mkdir()
    (tmp_path / "fx" / "lib" / "tone.glsl").write_text("vec3 fx_tone() { return vec3(0.1, 0.8, 0.3); }\n")
    stage, _ = make(tmp_path, include='#include "lib/tone.glsl"', body="fx_tone()")
    proc = render(tmp_path, stage)
    assert proc.returncode == 0, proc.stderr
    px = oiio.ImageBuf(str(tmp_path / "out.exr")).get_pixels(oiio.FLOAT)
    centre = px[24, 24]
    assert centre[3] == pytest.approx(1.0, abs=0.01)
    assert centre[:3] == pytest.approx([0.1, 0.8, 0.3], abs=0.01)


@pytest.mark.parametrize("target", ["/etc/passwd", "../../../../../../../../etc/passwd",
                                    "/proc/self/environ"])
def test_include_outside_is_an_error_that_leaks_nothing(tmp_path, target):
    stage, effect = make(tmp_path, include=f'#include "{target}"')
    secret = "hdfx-secret-value-8d1f"
    proc = render(tmp_path, stage, HDFX_TEST_SECRET=secret)
    line = one_error(proc)
    assert target in line and str(effect) in line
    assert "outside" in line or "absolute" in line
    assert secret not in proc.stderr
    with open("/etc/passwd") as f:
        first = f.readline().strip()
    assert first not in proc.stderr and "root:" not in proc.stderr


def test_symlink_in_the_effect_folder_cannot_escape(tmp_path):
    (tmp_path / "fx").mkdir()
    os.symlink("/etc/hostname", tmp_path / "fx" / "host.glsl")
    stage, effect = make(tmp_path, include='#include "host.glsl"')
    line = one_error(render(tmp_path, stage))
    assert "host.glsl" in line and "outside" in line
    with open("/etc/hostname") as f:
        hostname = f.read().strip()
    if hostname:
        assert hostname not in line


def test_hdfx_own_shaders_cannot_include_outside_the_library(tmp_path):
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "a.glsl").write_text('#include "../secret.glsl"\n')
    (tmp_path / "secret.glsl").write_text("float s;\n")
    with pytest.raises(ShaderSourceError, match="outside hdfx's shader library"):
        assemble("a.glsl", root=tmp_path / "lib")
    (tmp_path / "lib" / "b.glsl").write_text('#include "/etc/passwd"\n')
    with pytest.raises(ShaderSourceError, match="outside"):
        assemble("b.glsl", root=tmp_path / "lib")


def test_compile_error_points_at_the_effect_line(tmp_path):
    text = EFFECT.format(include="", body="vec3(0.2, 0.9, 0.1)").replace(
        "    return vec4(", "    float broken = undefined_symbol_xyz;\n    return vec4(")
    stage, effect = make(tmp_path, text=text)
    line = one_error(render(tmp_path, stage))
    expected = text.splitlines().index("    float broken = undefined_symbol_xyz;") + 1
    assert f"{effect}:{expected}:" in line
    assert "undefined_symbol_xyz" in line
    assert "external_surface.frag.glsl" not in line and "preview_surface" not in line


def test_effect_without_its_entry_point_is_a_user_error(tmp_path):
    stage, effect = make(tmp_path, text="// nothing here\nfloat unused_fx = 1.0;\n")
    line = one_error(render(tmp_path, stage))
    assert str(effect) in line and "hdfx_effect" in line


def test_binary_effect_file_is_a_user_error(tmp_path):
    stage, effect = make(tmp_path, text="")
    effect.write_bytes(bytes(range(256)) * 4)
    line = one_error(render(tmp_path, stage))
    assert str(effect) in line and "not a GLSL text file" in line


def test_too_many_parameters_is_one_line_at_the_effect(tmp_path):
    params = "\n".join(f"// @param float p{i} = {i}" for i in range(40))
    uses = " + ".join(f"hdfx_param(PARAM_p{i}).x" for i in range(40))
    text = f"{params}\nvec4 hdfx_effect(EffectInput e) {{\n    return vec4(vec3({uses}) * 0.0, 1.0);\n}}\n"
    stage, effect = make(tmp_path, text=text)
    proc = render(tmp_path, stage)
    line = one_error(proc)
    assert f"{effect}:42:" in line and "PARAM_p15" in line
    assert len([ln for ln in proc.stderr.splitlines() if ln.strip()]) <= 3   # not 34 lines
    assert "at most 15 numeric" in line
