"""A texture memory budget (issue 15, deliverable 4): textures are decoded at the size they
are used (a 16k^2 PNG never exists at full size in memory), least recently drawn textures are
released past ``--textureMemory``, and a 16k^2 texture renders within 2 GB peak by default."""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import OpenImageIO as oiio
import pytest
from stages import camera

from hdfx.textures.loader import TextureRequest, load

QUAD = """#usda 1.0
(
    startTimeCode = 1
    endTimeCode = {frames}
)
def Mesh "quad" (prepend apiSchemas = ["MaterialBindingAPI"])
{{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)]
    texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")
    uniform token subdivisionScheme = "none"
    rel material:binding = </Looks/M>
}}
{camera}def Scope "Looks"
{{
    def Material "M"
    {{
        token outputs:surface.connect = </Looks/M/PS.outputs:surface>
        def Shader "PS"
        {{
            uniform token info:id = "UsdPreviewSurface"
            color3f inputs:diffuseColor.connect = </Looks/M/Tex.outputs:rgb>
            token outputs:surface
        }}
        def Shader "Tex"
        {{
            uniform token info:id = "UsdUVTexture"
            asset inputs:file{file}
            float3 outputs:rgb
        }}
    }}
}}
"""
QUAD = QUAD.replace("{camera}", camera(3.5).replace("{", "{{").replace("}", "}}"))


def write_big_png(path, side: int) -> None:
    """A ``side``^2 RGB PNG written band by band: left half red, right half blue, a green
    bar across the top eighth (so orientation and reduction can be checked)."""
    out = oiio.ImageOutput.create(str(path))
    spec = oiio.ImageSpec(side, side, 3, oiio.UINT8)
    spec.attribute("png:compressionLevel", 9)
    assert out.open(str(path), spec)
    rows = 256
    band = np.zeros((rows, side, 3), np.uint8)
    band[:, : side // 2, 0] = 255
    band[:, side // 2:, 2] = 255
    top = band.copy()
    top[..., 1] = 255
    for y in range(0, side, rows):
        assert out.write_scanlines(y, y + rows, 0, top if y < side // 8 else band)
    out.close()


@pytest.fixture(scope="module")
def png16k(tmp_path_factory):
    path = tmp_path_factory.mktemp("big") / "big16k.png"
    write_big_png(path, 16384)
    return path


def test_capped_decode_reduces_while_reading(tmp_path):
    path = tmp_path / "b.png"
    write_big_png(path, 2048)
    image = load(TextureRequest(str(path), None, "auto", 256))
    assert image.pixels.shape == (256, 256, 3)
    px = image.pixels[::-1]                          # rows bottom first: flip to top first
    assert px[4, 10] == pytest.approx([1, 1, 0], abs=1e-5)       # the top bar: red + green
    assert px[200, 10] == pytest.approx([1, 0, 0], abs=1e-5)
    assert px[200, 250] == pytest.approx([0, 0, 1], abs=1e-5)
    full = load(TextureRequest(str(path), None, "auto", None)).pixels
    # the same result as decoding it whole and halving it (exact 2x2 averages)
    reduced = full.reshape(256, 8, 256, 8, 3).mean(axis=(1, 3))
    np.testing.assert_allclose(image.pixels, reduced, atol=1e-6)


def peak_rss_mb(cmd, env=None) -> tuple[int, float, str]:
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    _, status, usage = os.wait4(proc.pid, 0)
    err = proc.stderr.read().decode()
    proc.stdout.close()
    proc.stderr.close()
    proc.returncode = os.waitstatus_to_exitcode(status)
    return proc.returncode, usage.ru_maxrss / 1024.0, err


@pytest.mark.slow
def test_16k_png_renders_within_2gb_by_default(png16k, tmp_path):
    stage = tmp_path / "s.usda"
    stage.write_text(QUAD.format(frames=1, file=f" = @{png16k}@"))
    out = tmp_path / "out.exr"
    rc, peak, err = peak_rss_mb([sys.executable, "-m", "hdfx.cli", "render", str(stage),
                                 str(out), "--imageWidth", "64", "--shading", "unlit",
                                 "--quiet"])
    assert rc == 0, err
    print(f"peak RSS {peak:.0f} MB")
    assert peak < 2048, f"peak RSS {peak:.0f} MB"
    px = oiio.ImageBuf(str(out)).get_pixels(oiio.FLOAT)
    assert px[40, 12, 0] > 0.9 and px[40, 12, 2] < 0.05         # left: red
    assert px[40, 52, 2] > 0.9 and px[40, 52, 0] < 0.05         # right: blue


def test_distinct_textures_are_evicted_past_the_budget(make_engine, tmp_path):
    from test_engine_lifetime import gl_object_counts

    frames = 36
    rng = np.random.default_rng(7)
    for i in range(1, frames + 1):
        img = (rng.random((256, 256, 3)) * 255).astype(np.uint8)
        img[..., 0] = i * 7                               # each frame its own file
        oiio.ImageBuf(img).write(str(tmp_path / f"t{i}.png"))
    samples = ", ".join(f"{i}: @t{i}.png@" for i in range(1, frames + 1))
    stage = tmp_path / "seq.usda"
    stage.write_text(QUAD.format(frames=frames, file=f".timeSamples = {{{samples}}}"))

    def run(texture_memory):
        engine = make_engine(stage, texture_memory=texture_memory, shading="unlit")
        resident, textures = [], []
        for t in range(1, frames + 1):
            f = engine.render(t, width=32)
            red = f.aovs["color"][16, 16, 0]
            resident.append(engine.registry.texture_bytes())
            engine.gl.make_current()                # counted in the engine's context
            textures.append(gl_object_counts()["textures"])
            want = ((t * 7) / 255.0 + 0.055) / 1.055
            assert red == pytest.approx(want ** 2.4, rel=0.05, abs=2e-3), t   # this frame's file
        engine.close()
        return resident, textures

    budget_mb = 2
    resident, textures = run(budget_mb)
    assert max(resident) <= budget_mb * 2**20
    # 128^2 decodes (a quarter of the budget at most): 12 fit, then one goes per new one
    assert min(textures) > 0, textures                     # counted in the right context
    assert textures[-1] == textures[-12], textures         # flat GL texture count
    unbounded, grown = run(0)                              # no budget: the old behaviour
    assert unbounded[-1] > 20 * unbounded[0] and grown[-1] > textures[-1] + 20


def test_bad_texture_flags_are_user_errors(tmp_path):
    from conftest import run_cli

    stage = tmp_path / "s.usda"
    stage.write_text(QUAD.format(frames=1, file=" = @none.png@"))
    for flag, value in (("--textureMaxSize", "0"), ("--textureMemory", "-1")):
        proc = run_cli("render", str(stage), str(tmp_path / "o.exr"), flag, value, "--quiet")
        assert proc.returncode == 2, proc.stderr
        lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("hdfx: error:")]
        assert len(lines) == 1 and flag in lines[0], proc.stderr
