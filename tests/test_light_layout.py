"""The light and shadow block layouts are declared once (delegate/lights/layout.py): the GLSL
in shaders/light_records.glsl is what the layout emits, the shaders use it instead of their
own declarations, and the packers write every field where the layout puts it. No GL."""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from hdfx.gl.block_layout import TYPES
from hdfx.lights import layout

SHADERS = Path(layout.__file__).resolve().parents[2] / "shaders"


def test_generated_glsl_is_up_to_date():
    assert (SHADERS / "light_records.glsl").read_text() == layout.emit_glsl()


def test_no_shader_declares_the_blocks_itself():
    """Only the generated file declares the structs and blocks; lights.glsl includes it."""
    for f in SHADERS.glob("*.glsl"):
        if f.name == "light_records.glsl":
            continue
        text = f.read_text()
        for name in ("DistantLight", "SphereLight", "RectLight", "ShadowRecord"):
            assert not re.search(rf"struct\s+{name}\b", text), (f.name, name)
        for block in ("LightConstants", "ShadowConstants"):
            assert not re.search(rf"uniform\s+{block}\b", text), (f.name, block)
    assert '#include "light_records.glsl"' in (SHADERS / "lights.glsl").read_text()


def _glsl_struct_rows(text: str, name: str) -> list[tuple[str, str]]:
    body = re.search(rf"struct {name} \{{(.*?)\}};", text, re.S).group(1)
    return re.findall(r"^\s*(\w+)\s+(\w+)(?:\[[^\]]*\])?;", body, re.M)


def test_emitted_structs_follow_the_declared_fields():
    """Parsing the emitted GLSL back gives the fields in the layout's order and sizes, so
    std140 offsets (running sums of 16-byte rows) agree with Struct.at."""
    text = (SHADERS / "light_records.glsl").read_text()
    for s in (layout.DISTANT, layout.SPHERE, layout.RECT, layout.SHADOW_RECORD):
        rows = _glsl_struct_rows(text, s.name)
        assert [n for _, n in rows] == [f.name for f in s.fields]
        offset = 0
        for (t, n) in rows:
            assert s.at(n) == offset
            offset += TYPES[t][1] // 4
        assert offset == s.floats
    from hdfx.passes import lighting, shadow_maps

    assert shadow_maps.RECORD_FLOATS == layout.SHADOW_RECORD.floats == 40
    assert shadow_maps.MAX_SHADOW_RECORDS == layout.MAX_SHADOW_RECORDS
    assert lighting.GROUP_TABLE_INTS == 4 * 2 * layout.LIGHT_SLOTS
    assert layout.LIGHT_CONSTANTS.at("u_light_group") * 4 + 4 * lighting.GROUP_TABLE_INTS \
        == layout.LIGHT_CONSTANTS.floats * 4


class _State:
    def __init__(self, params, m, visible=True):
        self.params, self.transform, self.visible = params, m, visible


class _Light:
    def __init__(self, path, type_name, params, m):
        self.path, self.type_name, self.state = path, type_name, _State(params, m)


def test_pack_lights_writes_where_the_layout_says():
    """One light of each kind with distinct values: each value is read back from the
    packed LightConstants bytes at the layout's offset."""
    from hdfx.index.prims import CameraState  # noqa: F401 - the packer's camera type
    from hdfx.passes.lighting import pack_lights

    def xf(t):
        m = np.eye(4)
        m[:3, 3] = t
        return m

    lights = [
        _Light("/d", "DistantLight", {"inputs:intensity": 2.0, "inputs:angle": 0.0,
                                      "inputs:diffuse": 0.25}, np.eye(4)),
        _Light("/s", "SphereLight", {"inputs:intensity": 3.0, "inputs:radius": 0.5,
                                     "inputs:specular": 0.75,
                                     "inputs:shaping:cone:angle": 60.0}, xf((1, 2, 3))),
        _Light("/r", "RectLight", {"inputs:intensity": 5.0, "inputs:width": 2.0,
                                   "inputs:height": 4.0}, xf((4, 5, 6))),
        _Light("/k", "DiskLight", {"inputs:intensity": 7.0, "inputs:radius": 0.5},
               xf((7, 8, 9))),
    ]
    packed = pack_lights(lights, None, headlight=False)
    f = np.frombuffer(packed.block, np.float32)
    B = layout.LIGHT_CONSTANTS
    assert len(f) == B.floats
    d0 = B.at("u_distant")
    assert f[d0 + layout.DISTANT.at("irradiance")] == 2.0
    assert f[d0 + layout.DISTANT.at("params")] == 0.25
    np.testing.assert_allclose(f[d0 + layout.DISTANT.at("direction"):][:3], (0, 0, 1))
    s0 = B.at("u_sphere")
    np.testing.assert_allclose(f[s0 + layout.SPHERE.at("position"):][:4], (1, 2, 3, 0.5))
    assert f[s0 + layout.SPHERE.at("params") + 1] == 0.75
    assert f[s0 + layout.SPHERE.at("axis") + 3] == 1.0
    assert math.isclose(f[s0 + layout.SPHERE.at("cone")], math.cos(math.radians(60)),
                        rel_tol=1e-6)
    r0, r1 = B.at("u_rect"), B.at("u_rect") + layout.RECT.floats
    np.testing.assert_allclose(f[r0 + layout.RECT.at("centre"):][:3], (4, 5, 6))
    np.testing.assert_allclose(f[r0 + layout.RECT.at("half_u"):][:3], (1, 0, 0))
    np.testing.assert_allclose(f[r0 + layout.RECT.at("half_v"):][:3], (0, 2, 0))
    assert f[r0 + layout.RECT.at("radiance")] == 5.0 and f[r0 + layout.RECT.at("emit") + 3] == 0
    np.testing.assert_allclose(f[r1 + layout.RECT.at("centre"):][:3], (7, 8, 9))
    assert f[r1 + layout.RECT.at("radiance")] == 7.0 and f[r1 + layout.RECT.at("emit") + 3] == 1
    table = np.frombuffer(packed.block, np.int32)[B.at("u_light_group"):].reshape(-1, 4)
    assert packed.config.groups == ("distant", "sphere", "rect", "disk")
    assert table[:4, :2].tolist() == [[0, 1], [1, 2], [2, 3], [3, 4]]
    # (slot, cascades, link bit, shadow record): rect slots follow the 64 sphere slots, their
    # link bits and records stay 24..
    assert table[layout.LIGHT_SLOTS:layout.LIGHT_SLOTS + 4].tolist() == [
        [0, 1, 0, 0], [8, 1, 8, 8], [72, 1, 24, 24], [73, 1, 25, 25]]


def test_shadow_records_pack_where_the_layout_says():
    from hdfx.passes.shadow_maps import ShadowRequest, _record

    req = ShadowRequest(path="/s", record=8, kind="spot", position=np.array([1.0, 2.0, 3.0]),
                        rotation=np.eye(3), cone=40.0, soft=(0.5, 0.25), shape=1,
                        color=(0.1, 0.2, 0.3), distance=4.0, falloff=1.0, falloff_gamma=2.0)
    m = np.arange(16, dtype=float).reshape(4, 4)
    rec, mode = _record(req, "spot", m, (0.5, 7.0, 0.125), 512, (0.1, 0.2, 0.3, 0.4), True)
    R = layout.SHADOW_RECORD
    np.testing.assert_allclose(rec[R.at("color"):][:4], (0.1, 0.2, 0.3, 1.0), rtol=1e-6)
    np.testing.assert_allclose(rec[R.at("rect"):][:4], (0.1, 0.2, 0.3, 0.4), rtol=1e-6)
    np.testing.assert_allclose(rec[R.at("depth"):][:4], (0.5, 7.0, 0.125, 512.0))
    np.testing.assert_allclose(rec[R.at("soft"):][:4], (0.5, 0.25, 1.0, 1.0))
    np.testing.assert_allclose(rec[R.at("falloff"):][:4], (4.0, 1.0, 2.0, 0.0))
    np.testing.assert_allclose(rec[R.at("origin"):][:3], (1.0, 2.0, 3.0))
    # mat4 columns (GLSL column-major): element [row, col] of the matrix at col * 4 + row.
    got = rec[R.at("matrix"):R.at("matrix") + 16].reshape(4, 4).T
    np.testing.assert_allclose(got, m)
    assert mode.pcss and mode.limited and not mode.omni


def test_std140_rules_of_the_shared_engine():
    """gl/block_layout.py under std140 (the light blocks' rules) on members the light records
    do not use, against the spec's rules worked by hand: float a 0, vec2 b 8, vec3 c 16,
    float d[2] 32 with stride 16 (rule 4: array elements round up to a vec4), then a vec3
    e at 64 and a float f packed into its last word at 76; size 80 (rule 9: a struct
    rounds up to a vec4). std430 packs d at 28 with stride 4, e at 48, f at 60; size 64."""
    from hdfx.gl.block_layout import Field, Layout, Struct

    fields = (Field("a", "float"), Field("b", "vec2"), Field("c", "vec3"),
              Field("d", "float", 2), Field("e", "vec3"), Field("f", "float"))
    s140 = Struct(Layout("std140", {}, doc_column=24), "Mixed", fields)
    assert [s140.at(n) * 4 for n in "abcdef"] == [0, 8, 16, 32, 64, 76]
    assert s140.stride("d") == 4 and s140.size == 80
    s430 = Struct(Layout("std430", {}, doc_column=24), "Mixed", fields)
    assert [s430.at(n) * 4 for n in "abcdef"] == [0, 8, 16, 28, 48, 60]
    assert s430.stride("d") == 1 and s430.size == 64
