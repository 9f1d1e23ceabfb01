"""Which prim values make a frame impossible, found per prim and time.

A light, an xform or a mesh with a non-finite value at a time is *skipped for that frame*
(index/prims.py asks here after a sync): it emits or draws nothing, and one warning names the
prim, the attribute and the first frame it was seen at. A camera whose values are invalid
(non-finite, ``focalLength <= 0``, an aperture ``<= 0``, a clipping range other than
``0 < near < far``) cannot render a frame at all: :func:`camera_problem` says why, and the
engine turns it into an :class:`~hdfx.errors.InvalidPrimError` naming the camera and the
frame, so the other frames of a range still render.

The checks run on values already synced (numpy arrays, a few floats per light), never per
vertex; the attribute search (:func:`nonfinite_xform_attr`) runs only when a composed
transform is already known to be non-finite.
"""
from __future__ import annotations

import math

import numpy as np
from pxr import Usd, UsdGeom

__all__ = ["nonfinite_value", "light_problem", "nonfinite_xform_attr", "camera_problem",
           "format_time"]


def format_time(time: float) -> str:
    """``frame 2`` / ``frame 2.5`` / ``the default time`` for a USD time code value."""
    t = float(time)
    if math.isnan(t) or Usd.TimeCode(t).IsDefault():
        return "the default time"
    return f"frame {t:g}"


def nonfinite_value(value) -> bool:
    """Whether a numeric value (scalar, Gf vector/matrix, array) holds NaN or Inf; False for
    anything that is not numeric (tokens, strings, asset paths)."""
    if value is None or isinstance(value, (str, bytes, bool)):
        return False
    if isinstance(value, (int, float)):
        return not math.isfinite(value)
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return bool(array.size) and not bool(np.isfinite(array).all())


def nonfinite_xform_attr(prim: Usd.Prim, time: float) -> str | None:
    """``/path.xformOp:...`` of the first xformOp of ``prim`` or an ancestor whose value at
    ``time`` is not finite (None when none is: the product overflowed)."""
    tc = Usd.TimeCode(time)
    while prim and prim.IsValid() and not prim.IsPseudoRoot():
        xformable = UsdGeom.Xformable(prim)
        if xformable:
            for op in xformable.GetOrderedXformOps():
                if nonfinite_value(op.Get(tc)):
                    return f"{prim.GetPath()}.{op.GetOpName()}"
        prim = prim.GetParent()
    return None


def light_problem(state) -> str | None:
    """The first attribute of a synced light (LightParams) that is not finite: one of its
    ``inputs:``, or ``transform`` when its world transform is not. ShapingAPI inputs are
    left out: the light models ignore a non-finite cone or focus (said once, naming the prim)
    and the light still shines, unshaped - a softer fallback than losing the whole light."""
    for name, value in state.params.items():
        if name.startswith(("shaping:", "inputs:shaping:")):
            continue
        if nonfinite_value(value):
            return name
    if not np.isfinite(state.transform).all():
        return "transform"
    return None


def camera_problem(gf_camera) -> str | None:
    """Why a Gf.Camera cannot render a frame, or None."""
    values = {"focalLength": gf_camera.focalLength,
              "horizontalAperture": gf_camera.horizontalAperture,
              "verticalAperture": gf_camera.verticalAperture,
              "horizontalApertureOffset": gf_camera.horizontalApertureOffset,
              "verticalApertureOffset": gf_camera.verticalApertureOffset}
    for name, value in values.items():
        if not math.isfinite(value):
            return f"{name} is not finite ({value})"
    clip = gf_camera.clippingRange
    near, far = clip.min, clip.max
    if not (math.isfinite(near) and math.isfinite(far)):
        return f"clippingRange is not finite ({near:g}, {far:g})"
    if not np.isfinite(np.array(gf_camera.transform, np.float64)).all():
        return "its transform is not finite"
    perspective = gf_camera.projection == gf_camera.Perspective
    if perspective and values["focalLength"] <= 0:
        return f"focalLength must be > 0, not {values['focalLength']:g}"
    for name in ("horizontalAperture", "verticalAperture"):
        if values[name] <= 0:
            return f"{name} must be > 0, not {values[name]:g}"
    if not 0 < near < far:
        return f"clippingRange must have 0 < near < far, not ({near:g}, {far:g})"
    return None
