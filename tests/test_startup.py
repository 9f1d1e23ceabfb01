"""Cold start (issue 11): what a render imports, the parser without the bench modules, the
dome grid traced on a worker thread beside the GL work (the same frames as tracing in line),
the raw GL calls through ctypes, and flatten_positions digesting only what changed."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, UsdGeom

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "usd_scenes" / "sample_shot" / "sample_shot.usda"


def _python(code: str, tmp_path, *args: str) -> dict:
    """Run ``code`` in a fresh interpreter (a private cache folder); its last stdout line is
    JSON."""
    env = dict(os.environ, HDFX_CACHE_DIR=str(tmp_path / "cache"), HDFX_FRAME_TIMEOUT="0")
    proc = subprocess.run([sys.executable, "-c", code, *args], env=env, capture_output=True,
                          text=True, timeout=300, cwd=str(tmp_path), check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


MODULES = ("import json, sys; print(json.dumps(sorted(m for m in sys.modules "
           "if m.split('.')[0] in ('OpenGL', 'hdfx'))))")


def test_engine_import_does_not_load_pyopengl(tmp_path):
    mods = _python("import hdfx.engine; " + MODULES, tmp_path)
    assert "hdfx.engine" in mods and "hdfx.gl.resource_registry" in mods
    assert not [m for m in mods if m.startswith("OpenGL")]


def test_a_render_loads_neither_pyopengl_nor_the_bench(tmp_path):
    """A whole `hdfx render` of the sample shot (textures, samplers, shadow maps, the
    G-buffer, the dome grid, an sRGB PNG on disk): no PyOpenGL, bench or PyOpenColorIO
    module was imported, and the frame has pixels."""
    out = tmp_path / "f.png"
    code = ("import sys, json\nfrom hdfx.cli import main\n"
            "rc = main(sys.argv[1:])\n"
            "print(json.dumps({'rc': rc, 'mods': sorted(m for m in sys.modules "
            "if m.split('.')[0] in ('OpenGL', 'hdfx', 'PyOpenColorIO'))}))")
    got = _python(code, tmp_path, "render", str(SAMPLE), str(out), "--imageWidth", "96",
                  "--aa", "1", "--frames", "1", "--quiet", "--stats",
                  str(tmp_path / "s.json"))
    assert got["rc"] == 0
    mods = got["mods"]
    assert not [m for m in mods if m.startswith("OpenGL")]
    assert not {"hdfx.bench", "hdfx.bench_hardcases", "hdfx.viewer.bench"} & set(mods)
    assert "PyOpenColorIO" not in mods      # an sRGB PNG needs no OCIO
    assert "hdfx.gl.raw" in mods and "hdfx.passes.dome_volume" in mods
    import OpenImageIO as oiio

    px = oiio.ImageBuf(str(out)).get_pixels(oiio.FLOAT)
    assert px.shape[:2] == (72, 96) and px[..., :3].std() > 0.02
    stats = json.loads((tmp_path / "s.json").read_text())
    assert stats["frames"][0]["ms"]["dome_volume"] > 0      # the grid was traced


def test_parser_builds_without_the_bench_modules(tmp_path):
    code = ("import json, sys\nfrom hdfx.cli import build_parser\n"
            "a = build_parser(['render', 's.usda', 'o.png']).parse_args("
            "['render', 's.usda', 'o.png', '--aa', '1'])\n"
            "before = sorted(m for m in sys.modules if 'bench' in m)\n"
            "b = build_parser(['bench', 'startup', 's.usda']).parse_args("
            "['bench', 'startup', 's.usda', '--runs', '3'])\n"
            "full = build_parser().format_help()\n"
            "print(json.dumps({'before': before, 'aa': a.aa, 'runs': b.runs, 'full': full,"
            " 'after': sorted(m for m in sys.modules if 'bench' in m)}))")
    got = _python(code, tmp_path)
    assert got["before"] == [] and got["aa"] == 1
    assert got["runs"] == 3 and "hdfx.bench" in got["after"]
    assert "bench" in got["full"] and "render" in got["full"] and "view" in got["full"]


def test_raw_gl_sampler_and_queries():
    """delegate/gl/raw.py on a real context: a sampler object's parameters read back through
    moderngl's own GL (the same driver), the sample count of a 4x framebuffer."""
    import ctypes

    from hdfx.gl import raw
    from hdfx.gl.context import create_context

    gl = create_context()
    try:
        gl.make_current()
        smp = raw.glGenSamplers(1)
        assert smp > 0
        raw.glSamplerParameteri(smp, raw.GL_TEXTURE_MIN_FILTER, raw.GL_NEAREST)
        out = ctypes.c_int(0)
        f = raw._libraries()[0].glGetSamplerParameteriv
        f.argtypes = (ctypes.c_uint, ctypes.c_uint, ctypes.POINTER(ctypes.c_int))
        f(smp, raw.GL_TEXTURE_MIN_FILTER, ctypes.byref(out))
        assert out.value == raw.GL_NEAREST
        raw.glDeleteSamplers(1, [smp])
        assert raw.glGetError() == raw.GL_NO_ERROR
        ctx = gl.ctx
        rb = ctx.renderbuffer((8, 8), 4, samples=4)
        fbo = ctx.framebuffer(color_attachments=[rb])
        fbo.use()
        assert raw.glGetIntegerv(raw.GL_SAMPLES) == 4
        fbo.release()
        rb.release()
    finally:
        gl.release()


def _render_frames(threaded: bool, frames, width: int) -> list[np.ndarray]:
    from hdfx.engine import Engine, RenderSettings
    from hdfx.passes import dome_volume

    old = dome_volume.DomeVolume.threaded
    dome_volume.DomeVolume.threaded = threaded
    eng = Engine(settings=RenderSettings())
    try:
        eng.open(str(SAMPLE))
        out = []
        for f in frames:
            fr = eng.render(f, width=width, aovs=("color", "depth"))
            assert fr.ms["dome_volume_wait"] >= 0.0
            out.append((fr.aovs["color"], fr.aovs["depth"], eng._dome_volume.rays_traced))
        return out
    finally:
        eng.close()
        dome_volume.DomeVolume.threaded = old


def test_threaded_trace_gives_the_same_frames(tmp_path, monkeypatch):
    """The sample shot's frames 1, 2 and 12 (a full trace, then the moving items' rays) with
    the grid traced on the worker thread and in line (the old order): bit-identical colour
    and depth, the same rays traced."""
    monkeypatch.setenv("HDFX_CACHE_DIR", str(tmp_path / "cache"))
    frames = (1.0, 2.0, 12.0)
    threaded = _render_frames(True, frames, 80)
    monkeypatch.setenv("HDFX_CACHE_DIR", str(tmp_path / "cache2"))   # trace again, not load
    inline = _render_frames(False, frames, 80)
    for (c1, d1, r1), (c2, d2, r2) in zip(threaded, inline):
        assert r1 == r2
        assert np.array_equal(c1, c2) and np.array_equal(d1, d2)
    assert threaded[0][2] > 0 and threaded[0][0][..., 3].max() > 0.99


@pytest.mark.parametrize("part", ["main_pass", "shadow_pass"])
def test_a_failed_frame_joins_the_trace_and_forgets_the_grid(tmp_path, monkeypatch, part):
    """An error while the grid is being traced (in the main pass: joined at once; in the
    shadow pass, before the main pass: joined by the next frame): the grid is dropped, the
    next frame traces it again and renders as a fresh engine does, and no worker is left."""
    import threading

    from hdfx.engine import Engine, RenderSettings

    monkeypatch.setenv("HDFX_CACHE_DIR", str(tmp_path / "cache"))
    eng = Engine(settings=RenderSettings())
    try:
        eng.open(str(SAMPLE))
        obj = getattr(eng, part)
        real = obj.execute

        def boom(*a, **k):
            raise RuntimeError("injected")

        obj.execute = boom
        with pytest.raises(RuntimeError, match="injected"):
            eng.render(1.0, width=48)
        left = eng._dome_volume
        if part == "main_pass":
            assert left is None and eng._dome_volume_key is None
        obj.execute = real
        img = eng.render(1.0, width=48).aovs["color"]
        # a new grid (traced again, or loaded from the failed frame's disk entry), uploaded
        assert eng._dome_volume is not None and eng._dome_volume is not left
        assert eng._dome_volume.textures is not None
        assert not [t for t in threading.enumerate() if t.name == "hdfx-dome-volume"]
    finally:
        eng.close()
    fresh = Engine(settings=RenderSettings())
    try:
        fresh.open(str(SAMPLE))
        ref = fresh.render(1.0, width=48).aovs["color"]
    finally:
        fresh.close()
    assert np.array_equal(img, ref)


def test_flatten_positions_digests_only_what_changed(tmp_path):
    """With a FlatCache, a call after one item moved digests that item only, and the result
    equals a fresh flatten of every item (digests and triangles)."""
    from hdfx.engine import Engine, RenderSettings
    from hdfx.passes.dome_volume import FlatCache, flatten_positions
    from test_dome_volume import _ball_wall_stage

    eng = Engine(settings=RenderSettings())
    try:
        eng.open(_ball_wall_stage(tmp_path))
        eng.sync(1.0)
        items = eng.index.draw_items
        cache = FlatCache()
        first = flatten_positions(items, cache)
        n = len(first)
        assert n >= 3 and cache.digested == len(items.meshes)
        again = flatten_positions(items, cache)
        assert cache.digested == 0 and again.keys() == first.keys()
        ball = eng.stage.GetPrimAtPath("/World/ball")
        UsdGeom.Xformable(ball).GetOrderedXformOps()[0].Set(Gf.Vec3d(1.0, 0.6, 0.5))
        eng.sync(1.0)
        moved = flatten_positions(items, cache)
        assert cache.digested == 1
        fresh = flatten_positions(items)
        assert list(moved) == list(fresh)
        changed = [i for i in moved if moved[i][0] != first[i][0]]
        assert len(changed) == 1
        for i in fresh:
            assert moved[i][0] == fresh[i][0]
            assert np.array_equal(moved[i][1], fresh[i][1])
            assert np.array_equal(moved[i][3], fresh[i][3])
    finally:
        eng.close()
