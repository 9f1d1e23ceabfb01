"""GLSL assembly without GL: defines prepended, includes resolved, errors located."""
from __future__ import annotations

import pytest

from hdfx.gl.shader_source import ShaderSourceError, assemble, format_compile_error


def write(tmp_path, name, text):
    (tmp_path / name).write_text(text)


def test_defines_prepended_and_includes_resolved(tmp_path):
    write(tmp_path, "a.glsl", '#include "b.glsl"\nvoid main() {}\n')
    write(tmp_path, "b.glsl", "float f() { return 1.0; }\n")
    src = assemble("a.glsl", {"HAS_X": True, "N": 3, "OFF": False}, root=tmp_path)
    lines = src.text.splitlines()
    assert lines[0] == "#version 450 core"
    assert lines[1:3] == ["#define HAS_X 1", "#define N 3"]
    assert "OFF" not in src.text
    assert src.files == ["a.glsl", "b.glsl"]
    # b's text sits between a '#line 1 1' marker and the return to a's line 2.
    i = lines.index("#line 1 1")
    assert lines[i + 1] == "float f() { return 1.0; }"
    assert lines[i + 2] == "#line 2 0"


def test_unknown_include_raises_naming_the_includer(tmp_path):
    write(tmp_path, "a.glsl", '#include "missing.glsl"\n')
    with pytest.raises(ShaderSourceError, match="missing.glsl.*included from a.glsl"):
        assemble("a.glsl", root=tmp_path)


def test_include_cycle_detected(tmp_path):
    write(tmp_path, "a.glsl", '#include "b.glsl"\n')
    write(tmp_path, "b.glsl", '#include "a.glsl"\n')
    with pytest.raises(ShaderSourceError, match="cycle: a.glsl -> b.glsl -> a.glsl"):
        assemble("a.glsl", root=tmp_path)


def test_real_shaders_assemble():
    for name in ("mesh.vert.glsl", "preview_surface.frag.glsl", "resolve.frag.glsl"):
        src = assemble(name, {"SAMPLES": 4})
        assert "#include" not in src.text
        assert src.text.count("#version") == 1


def test_compile_error_shows_source_lines(gl):
    """A real driver error maps back to the file and line through the #line markers."""
    from hdfx.gl.resource_registry import ResourceRegistry, ShaderError, ShaderKey

    reg = ResourceRegistry(gl)
    key = ShaderKey("mesh.vert.glsl", "preview_surface.frag.glsl", (("AOV_DEPTH", "oops"),
                                                                   ("NUM_DISTANT_LIGHTS", 1)))
    with pytest.raises(ShaderError) as info:
        reg.program(key)
    text = str(info.value)
    assert "preview_surface.frag.glsl" in text and ">>" in text
    reg.release()


def test_format_compile_error_context():
    src = assemble("preview_surface.frag.glsl")
    file_no = src.files.index("preview_surface.frag.glsl")
    out = format_compile_error(f"{file_no}:5(1): error: boom", {"fragment": src})
    assert "preview_surface.frag.glsl:5" in out
    assert sum(1 for ln in out.splitlines() if ln.startswith(">>")) == 1
