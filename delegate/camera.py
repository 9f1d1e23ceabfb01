"""Camera math: a Gf.Camera (USD's aperture, focal length, offsets, clipping) plus an image
size and a conform policy -> the view and projection matrices the passes use.

The conform policies are UsdRender's ``aspectRatioConformPolicy``: when the image aspect
differs from the aperture aspect, ``expandAperture`` (the default, as in UsdRender) grows the
aperture to fit, ``cropAperture`` shrinks it, ``adjustApertureWidth`` / ``Height`` change one
side, ``adjustPixelAspectRatio`` keeps the apertures and stretches pixels. Aperture offsets
are kept as authored. Pure math: no USD reads, no GL.
"""
from __future__ import annotations

import numpy as np
from pxr import Gf

from hdfx.errors import HdfxError
from hdfx.index.prims import CameraState

POLICIES = ("expandAperture", "cropAperture", "adjustApertureWidth", "adjustApertureHeight",
            "adjustPixelAspectRatio")


def conform(h_ap: float, v_ap: float, aspect: float, policy: str) -> tuple[float, float]:
    if policy not in POLICIES:
        raise HdfxError(f"unknown aspectRatioConformPolicy {policy!r}; one of {', '.join(POLICIES)}")
    cam_aspect = h_ap / v_ap if v_ap > 0 else aspect
    if abs(cam_aspect - aspect) < 1e-9 or policy == "adjustPixelAspectRatio":
        return h_ap, v_ap
    if policy == "adjustApertureWidth":
        return v_ap * aspect, v_ap
    if policy == "adjustApertureHeight":
        return h_ap, h_ap / aspect
    wider = aspect > cam_aspect
    if (policy == "expandAperture") == wider:
        return v_ap * aspect, v_ap
    return h_ap, h_ap / aspect


def image_size(gf_cam: Gf.Camera, width: int | None, height: int | None,
               default_width: int = 960) -> tuple[int, int]:
    """usdrecord's rule: height = width * vAperture / hAperture when only the width is given."""
    h_ap, v_ap = gf_cam.horizontalAperture, gf_cam.verticalAperture
    ratio = v_ap / h_ap if h_ap > 0 and v_ap > 0 else 1.0
    if width is None and height is None:
        width = default_width
    if width is None:
        width = max(1, round(height / ratio))
    if height is None:
        height = max(1, round(width * ratio))
    return int(width), int(height)


def camera_state(gf_cam: Gf.Camera, width: int, height: int, path: str,
                 policy: str = "expandAperture", exposure_scale: float = 1.0) -> CameraState:
    cam = Gf.Camera(gf_cam)
    h, v = conform(cam.horizontalAperture, cam.verticalAperture, width / height, policy)
    cam.horizontalAperture, cam.verticalAperture = h, v
    frustum = cam.frustum
    near, far = frustum.GetNearFar().min, frustum.GetNearFar().max
    if not (np.isfinite(near) and np.isfinite(far)) or near <= 0 or far <= near:
        raise HdfxError(f"{path}: invalid clippingRange ({near}, {far})")
    view = np.array(frustum.ComputeViewMatrix(), np.float64).T
    proj = np.array(frustum.ComputeProjectionMatrix(), np.float64).T
    win = frustum.window
    ortho = cam.projection == Gf.Camera.Orthographic
    if not np.isfinite(view).all() or not np.isfinite(proj).all():
        raise HdfxError(f"{path}: camera transform or projection is not finite")
    return CameraState(path=path, view=view, projection=proj, near=float(near), far=float(far),
                       orthographic=ortho, exposure_scale=float(exposure_scale),
                       window=(win.min[0], win.max[0], win.min[1], win.max[1]))
