"""A pipeline's look-dev check of its own stage, with the hdfx pytest plugin.

    pytest                            # compare with baselines/ (fails with a report on a change)
    pytest --hdfx-update-baselines    # accept the current look: (re)write baselines/
"""
import numpy as np
import pytest


@pytest.mark.hdfx(width=160, quality="final")
def test_shot_looks_as_approved(hdfx_render, hdfx_image):
    frame = hdfx_render("shot.usda", camera="main_cam", aovs=("color", "depth"))
    assert frame.warnings == []                      # hdfx had nothing to warn about
    color, depth = frame.aovs["color"], frame.aovs["depth"][..., 0]
    h, w = depth.shape
    r, g, b = color[h // 3, w // 2, :3]               # the red ball, a third of the way down
    assert depth[h // 3, w // 2] > 0 and r > 2 * g and r > 2 * b
    hdfx_image.check(frame, name="beauty", flip=0.02)
