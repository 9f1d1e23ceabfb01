"""A 200-frame soak (issue 15, deliverable 9): an animated stage (moving mesh, animated light,
a texture that changes file every frame) rendered for 200 frames on one engine keeps its
resident memory and its GL object counts flat. Slow: ``make test-slow``."""
from __future__ import annotations

import numpy as np
import OpenImageIO as oiio
import pytest

from test_engine_lifetime import gl_object_counts, rss_kb
from test_texture_budget import QUAD

FRAMES = 200


@pytest.mark.slow
def test_200_frames_keep_memory_and_gl_objects_flat(make_engine, tmp_path):
    rng = np.random.default_rng(3)
    for i in range(1, FRAMES + 1):
        oiio.ImageBuf((rng.random((128, 128, 3)) * 255).astype(np.uint8)).write(
            str(tmp_path / f"t{i}.png"))
    samples = ", ".join(f"{i}: @t{i}.png@" for i in range(1, FRAMES + 1))
    text = QUAD.format(frames=FRAMES, file=f".timeSamples = {{{samples}}}")
    text = text.replace('    uniform token subdivisionScheme = "none"\n',
                        '    uniform token subdivisionScheme = "none"\n'
                        f'    float3 xformOp:rotateXYZ.timeSamples = {{1: (0, 0, 0), {FRAMES}: '
                        '(0, 0, 360)}\n    uniform token[] xformOpOrder = ["xformOp:rotateXYZ"]\n')
    text += f"""def SphereLight "lamp"
{{
    float inputs:intensity.timeSamples = {{1: 5, {FRAMES}: 50}}
    double3 xformOp:translate.timeSamples = {{1: (-2, 1, 2), {FRAMES}: (2, 1, 2)}}
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
"""
    stage = tmp_path / "soak.usda"
    stage.write_text(text)
    engine = make_engine(stage, samples=1, texture_memory=4)
    rss, counts = [], []
    for t in range(1, FRAMES + 1):
        frame = engine.render(t, width=48, aovs=("color", "depth"))
        assert np.isfinite(frame.aovs["color"]).all()
        if t > 40:
            rss.append(rss_kb())
            if t % 20 == 0:
                counts.append(gl_object_counts())
    slope = np.polyfit(np.arange(len(rss)), np.asarray(rss, float), 1)[0]
    print(f"\nsoak: RSS {rss[0]} -> {rss[-1]} kB over {len(rss)} frames, slope "
          f"{slope:.2f} kB/frame; GL objects {counts[0]} -> {counts[-1]}")
    assert counts[-1] == counts[0]
    assert slope < 20, f"memory grows {slope:.1f} kB per frame"
