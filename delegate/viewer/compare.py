"""Compare the preview with the offline renderer: after each refined GL frame the same view is
rendered with the reference renderer (``--renderer reference``) progressively, 4 samples per
pixel per pass, the passes averaged, until REFERENCE_PASSES passes or any input (a new
request replaces the next pass). Modes: ``reference`` (the accumulating reference in the
viewport), ``split`` (GL left, reference right), ``toggle`` (T switches) and ``flip`` (the
HDR-FLIP error map of GL against the reference, reference/metrics.py; mean in the HUD)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
from hdfx.viewer.session import ViewRequest

REFERENCE_PASSES = 16
SPP_PER_PASS = 4


def set_compare(win, mode: str | None) -> None:
    if mode == "toggle" and win.compare_mode == "toggle":
        win.toggle_reference = not getattr(win, "toggle_reference", True)
        _show(win)
        return
    win.compare_mode = mode
    win.toggle_reference = True
    win.viewport.compare = None
    win.viewport.split = None
    win.reference = None
    win.request(refine_later=False)


def update_compare(win, res) -> None:
    """A refined GL frame arrived: keep it and start the reference at the same view."""
    win.gl_result = res
    win.reference = None
    req: ViewRequest = replace(res.request, pick=None, selection=None,
                               reference={"spp": SPP_PER_PASS, "pass": 0})
    win._reference_serial = win.service.submit(req)


def continue_reference(win, res) -> None:
    if win.compare_mode is None or res.request.serial != getattr(win, "_reference_serial",
                                                                   None):
        return
    win.reference = res
    _show(win)
    n = res.request.reference["pass"] + 1
    if n < REFERENCE_PASSES:
        req = replace(res.request, reference={"spp": SPP_PER_PASS, "pass": n})
        win._reference_serial = win.service.submit(req)


def flip_heat_map(reference: np.ndarray, test: np.ndarray) -> tuple[np.ndarray, float]:
    """(RGBA uint8 heat map, mean FLIP) of ``test`` against ``reference`` (linear colour)."""
    from hdfx.reference.metrics import Comparer

    comp = Comparer(reference)
    fmap = comp.error_map(test)
    e = float(np.mean(fmap))
    import matplotlib

    rgba = matplotlib.colormaps["magma"](np.clip(fmap, 0.0, 1.0))
    return (rgba * 255 + 0.5).astype(np.uint8), e


def _show(win) -> None:
    from hdfx.viewer.app import to_qimage

    ref, gl = win.reference, getattr(win, "gl_result", None)
    vp = win.viewport
    if ref is None:
        return
    mode = win.compare_mode
    vp.compare, vp.split = None, None
    if mode == "reference" or (mode == "toggle" and win.toggle_reference) or gl is None:
        vp.image = to_qimage(ref.image)
    elif mode == "toggle":
        vp.image = to_qimage(gl.image)
    elif mode == "split":
        vp.image = to_qimage(gl.image)
        vp.compare = to_qimage(ref.image)
        vp.split = 0.5
    elif mode == "flip":
        heat, e = flip_heat_map(ref.color, gl.color)
        win.flip_mean = e
        vp.image = to_qimage(heat)
        win.status.showMessage(f"FLIP (GL vs reference, {ref.counters['reference_spp']} spp):"
                               f" mean {e:.3f}")
    vp.outline = None
    vp.update()
