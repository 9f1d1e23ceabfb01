"""Engine lifetime (issue 15, deliverable 7): ``open()`` on a used engine releases everything
of the previous stage - its meshes never reach the next stage's images, and GL object counts
and memory stay flat over 50 stages opened in turn; ``close()`` is idempotent.

GL objects are counted by the driver, not by hdfx: every name 1..N is asked with glIs*."""
from __future__ import annotations

import resource

import numpy as np
import pytest
from stages import camera

from hdfx.errors import HdfxError

STAGE = """#usda 1.0
def Sphere "ball_{i}" (prepend apiSchemas = ["MaterialBindingAPI"])
{{
    double radius = {radius}
    double3 xformOp:translate = ({x}, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
    rel material:binding = </Looks/M{i}>
}}
def DistantLight "sun"
{{
    float inputs:intensity = 2
    bool inputs:normalize = 1
    float3 xformOp:rotateXYZ = (-30, {i}, 0)
    uniform token[] xformOpOrder = ["xformOp:rotateXYZ"]
}}
def Scope "Looks"
{{
    def Material "M{i}"
    {{
        token outputs:surface.connect = </Looks/M{i}/PS.outputs:surface>
        def Shader "PS"
        {{
            uniform token info:id = "UsdPreviewSurface"
            color3f inputs:diffuseColor = ({r}, 0.5, 0.2)
            token outputs:surface
        }}
    }}
}}
{camera}"""


def write(tmp_path, i, x=0.0, radius=1.0):
    path = tmp_path / f"s{i}.usda"
    path.write_text(STAGE.format(camera=camera(8), i=i, x=x, radius=radius,
                                 r=round(0.2 + 0.015 * i, 3)))
    return path


def gl_object_counts(limit: int = 4096) -> dict[str, int]:
    """The GL objects of the context current on this thread, by kind, among the ``limit``
    names below the next one the driver hands out (Mesa numbers objects upwards and does not
    reuse freed names at once, so in a long-lived shared context - a full test run - the
    live objects of a test sit far above the first thousands). Asked through libglvnd's
    libOpenGL directly, dispatched to the current (EGL) context."""
    import ctypes

    gl = ctypes.CDLL("libOpenGL.so.0")

    def fn(name, *args, res=None):
        f = getattr(gl, name)
        f.argtypes, f.restype = list(args), res
        return f

    u, pu = ctypes.c_uint, ctypes.POINTER(ctypes.c_uint)
    kinds = {"buffers": "Buffer", "textures": "Texture", "vertex_arrays": "VertexArray",
             "framebuffers": "Framebuffer", "samplers": "Sampler",
             "renderbuffers": "Renderbuffer"}
    out = {}
    for k, name in kinds.items():
        plural = name + "s" if name != "VertexArray" else "VertexArrays"
        probe = u(0)
        fn(f"glGen{plural}", ctypes.c_int, pu)(1, ctypes.byref(probe))
        top = probe.value
        fn(f"glDelete{plural}", ctypes.c_int, pu)(1, ctypes.byref(probe))
        is_ = fn(f"glIs{name}", u, res=ctypes.c_ubyte)
        out[k] = sum(1 for n in range(max(1, top - limit), top) if is_(n))
    top = fn("glCreateProgram", res=u)()
    fn("glDeleteProgram", u)(top)
    is_ = fn("glIsProgram", u, res=ctypes.c_ubyte)
    out["programs"] = sum(1 for n in range(max(1, top - limit), top) if is_(n))
    return out


def rss_kb() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() // 1024


def test_reopen_draws_only_the_new_stage(make_engine, tmp_path):
    left = write(tmp_path, 1, x=-2.0, radius=0.8)
    right = write(tmp_path, 2, x=2.0, radius=0.8)
    engine = make_engine(left)
    a = engine.render(None, width=64, aovs=("color", "primId"))
    engine.open(str(right))
    b = engine.render(None, width=64, aovs=("color", "primId"))
    engine.open(str(left))
    c = engine.render(None, width=64, aovs=("color", "primId"))      # the third render
    cover_a, cover_b = a.aovs["color"][..., 3] > 0.5, b.aovs["color"][..., 3] > 0.5
    assert cover_a[:, :32].sum() > 50 and cover_a[:, 32:].sum() == 0
    assert cover_b[:, 32:].sum() > 50 and cover_b[:, :32].sum() == 0    # no old ball left
    np.testing.assert_allclose(c.aovs["color"], a.aovs["color"], atol=1e-4)
    assert set(engine.prim_id_map().values()) == {"/ball_1"}


def test_fifty_stages_in_turn_keep_gl_objects_and_memory_flat(gl, tmp_path):
    from hdfx.engine import Engine, RenderSettings

    stages = [write(tmp_path, i, x=(i % 5) - 2.0) for i in range(50)]
    engine = Engine(gl=gl, settings=RenderSettings(samples=1))
    counts, memory = [], []
    try:
        for i, stage in enumerate(stages):
            engine.open(str(stage))
            frame = engine.render(None, width=32)
            assert frame.aovs["color"][..., 3].max() > 0.99
            if i >= 4:                      # after the first stages have warmed every cache
                counts.append(gl_object_counts())
                memory.append(rss_kb())
    finally:
        engine.close()
    first, last = counts[0], counts[-1]
    assert last == first, f"GL objects grew from {first} to {last}"
    slope = np.polyfit(np.arange(len(memory)), np.asarray(memory, float), 1)[0]
    assert slope < 150, f"memory grows {slope:.0f} kB per stage ({memory[0]} -> {memory[-1]} kB)"


def test_bundled_stages_in_turn_match_fresh_engines(make_engine):
    """One engine opening the bundled test stages in turn renders each exactly as a fresh
    engine does (before: the 4th open failed with 'out of range offset')."""
    from conftest import TEST_SCENES

    names = ["aperture_offset", "concave_polygon", "cube_known", "cube_yup", "instancing",
             "left_handed", "many_prims", "purposes"]
    shared = make_engine()
    for name in names:
        stage = str(TEST_SCENES / f"{name}.usda")
        shared.open(stage)
        got = shared.render(None, width=40).aovs["color"]
        want = make_engine(stage).render(None, width=40).aovs["color"]
        assert want[..., 3].sum() > 5, name
        np.testing.assert_allclose(got, want, atol=1e-4, err_msg=name)


def test_close_is_idempotent_and_releases_everything(gl, tmp_path):
    from hdfx.engine import Engine

    before = gl_object_counts()
    engine = Engine(gl=gl)
    engine.open(str(write(tmp_path, 0)))
    engine.render(None, width=32)
    assert sum(gl_object_counts().values()) > sum(before.values())
    engine.close()
    engine.close()
    assert gl_object_counts() == before
    with pytest.raises(HdfxError, match="closed"):
        engine.render(None, width=32)
    with pytest.raises(HdfxError, match="closed"):
        engine.open(str(write(tmp_path, 1)))
