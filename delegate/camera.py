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


def _centre(x: np.ndarray, depth: np.ndarray, a: float, b: float, t_ez: float) -> float:
    """The lateral eye offset e that centres the projections (x - e) / depth."""
    lo, hi = -b - t_ez - 1.0, a + t_ez + 1.0
    lo, hi = min(lo, float(x.min())), max(hi, float(x.max()))
    for _ in range(60):
        e = 0.5 * (lo + hi)
        p = (x - e) / depth
        if p.max() + p.min() > 0:
            lo = e
        else:
            hi = e
    return 0.5 * (lo + hi)


# usdview's frameFit: the framed points fill 1 / FRAME_FIT of the frame.
FRAME_FIT = 1.1


def framing_camera(bounds: np.ndarray | None, aspect: float, up_axis: str,
                   fov_deg: float = 30.0) -> Gf.Camera:
    """A perspective camera framing ``bounds`` from usdview's default direction (front,
    slightly above, the stage's up axis respected), like usdview's frame-all.

    ``bounds`` is one box (2,3) or many (N,2,3) (the draw items' world boxes). The camera is
    placed so that the projection of every box corner fits the frame, each image axis
    centred on the corners' projected extent, with usdview's 1.1 frame fit: the tightest
    frustum of that orientation, not a bounding sphere, so a large flat ground plane (whose
    sphere would be as wide as its diagonal) does not push the subject into the distance.
    ``fov_deg`` is the field of view of the narrower image axis."""
    if bounds is None or np.size(bounds) == 0:
        bounds = np.array([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]])
    boxes = np.asarray(bounds, np.float64).reshape(-1, 2, 3)
    boxes = boxes[np.all(np.isfinite(boxes), axis=(1, 2))]
    if len(boxes) == 0:
        boxes = np.array([[[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]]])
    lo, hi = boxes[:, 0].min(0), boxes[:, 1].max(0)
    size = max(float(np.max(hi - lo)), 1e-3)
    sel = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)], bool)
    corners = np.where(sel[None], boxes[:, 1:2], boxes[:, 0:1]).reshape(-1, 3)
    cam = Gf.Camera()
    cam.projection = Gf.Camera.Perspective
    cam.horizontalAperture = 36.0
    cam.verticalAperture = 36.0 / max(aspect, 1e-6)
    half = np.radians(fov_deg) * 0.5
    cam.focalLength = 0.5 * min(cam.horizontalAperture, cam.verticalAperture) / np.tan(half)
    tx = 0.5 * cam.horizontalAperture / cam.focalLength / FRAME_FIT   # tan of the half fovs
    ty = 0.5 * cam.verticalAperture / cam.focalLength / FRAME_FIT
    if up_axis == "Z":
        back, up_v = np.array([0.3, -1.0, 0.45]), np.array([0.0, 0.0, 1.0])
    else:
        back, up_v = np.array([0.3, 0.45, 1.0]), np.array([0.0, 1.0, 0.0])
    fwd = -back / np.linalg.norm(back)
    right = np.cross(fwd, up_v)
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    x, y, z = corners @ right, corners @ up, corners @ fwd
    # A corner is inside when |x - ex| <= tx (z - ez) (and so for y): the tightest eye per
    # image axis solves the two side planes of that axis; the farther of the two wins.
    a, b = np.max(x - tx * z), np.max(-x - tx * z)
    c, d = np.max(y - ty * z), np.max(-y - ty * z)
    ez = min(-(a + b) / (2 * tx), -(c + d) / (2 * ty))
    ez -= max(0.0, 1e-3 * size - float((z - ez).min()))  # never inside the framed points
    depth = z - ez
    # On the looser axis, centre the projected extent: max + min of the projected
    # coordinates is monotone in the eye's offset, so bisect (vectorised, 60 steps).
    eye_b = np.array([_centre(x, depth, a, b, tx * ez), _centre(y, depth, c, d, ty * ez), ez])
    eye = right * eye_b[0] + up * eye_b[1] + fwd * eye_b[2]
    target = eye + fwd * max(float(np.median(depth)), 1e-3)
    view = Gf.Matrix4d().SetLookAt(Gf.Vec3d(*eye), Gf.Vec3d(*target), Gf.Vec3d(*up_v))
    cam.transform = view.GetInverse()
    near = max(float(depth.min()) * 0.5, float(depth.max()) * 1e-4, 1e-4)
    cam.clippingRange = Gf.Range1f(near, float(depth.max()) * 1.05 + 1e-3)
    return cam
