"""The viewer's free camera: an orbit (centre, distance, yaw, pitch) around the stage's up
axis, turned into a Gf.Camera so the engine builds its matrices with the same code
(hdfx.camera.camera_state) it uses for stage cameras. Clipping planes are fitted to the
scene bounds each time the camera moves (usdview's auto clipping).

The bindings are usdview's: tumble (Alt+LMB, or plain LMB), pan (Alt+MMB, or MMB / Shift+LMB),
dolly (Alt+RMB, or RMB, and the wheel).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pxr import Gf, UsdGeom

FOV_DEG = 45.0              # vertical field of view of the free camera before a stage camera
TUMBLE_DEG_PER_PX = 0.25
PITCH_LIMIT = 89.0


@dataclass
class FreeCamera:
    centre: np.ndarray
    distance: float
    yaw: float = 0.0          # degrees around the up axis
    pitch: float = 0.0        # degrees above the horizontal plane
    up_axis: str = "Y"
    focal_length: float = 50.0
    vertical_aperture: float = 2 * 50.0 * math.tan(math.radians(FOV_DEG / 2))

    # ---------------------------------------------------------------- frames
    def _axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(up, a, b): the up axis and two horizontal axes (a right-handed frame)."""
        if self.up_axis == UsdGeom.Tokens.z or self.up_axis == "Z":
            return np.array([0.0, 0, 1]), np.array([1.0, 0, 0]), np.array([0.0, -1, 0])
        return np.array([0.0, 1, 0]), np.array([1.0, 0, 0]), np.array([0.0, 0, 1])

    def direction(self) -> np.ndarray:
        """Unit vector from the centre to the eye."""
        up, a, b = self._axes()
        y, p = math.radians(self.yaw), math.radians(self.pitch)
        return math.cos(p) * (math.sin(y) * a + math.cos(y) * b) + math.sin(p) * up

    def eye(self) -> np.ndarray:
        return self.centre + self.direction() * self.distance

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(right, up, back) of the view in world space."""
        back = self.direction()
        up_w = self._axes()[0]
        right = np.cross(up_w, back)
        n = np.linalg.norm(right)
        right = right / n if n > 1e-9 else self._axes()[1]
        return right, np.cross(back, right), back

    # ---------------------------------------------------------------- moves
    def tumble(self, dx: float, dy: float) -> None:
        self.yaw -= dx * TUMBLE_DEG_PER_PX
        self.pitch = max(-PITCH_LIMIT, min(PITCH_LIMIT, self.pitch + dy * TUMBLE_DEG_PER_PX))

    def pan(self, dx: float, dy: float, viewport_height: int) -> None:
        right, up, _ = self.basis()
        half = math.atan(0.5 * self.vertical_aperture / self.focal_length)
        per_px = 2.0 * self.distance * math.tan(half) / max(1, viewport_height)
        self.centre = self.centre - right * dx * per_px + up * dy * per_px

    def dolly(self, steps: float) -> None:
        """``steps`` > 0 moves closer (one wheel notch = 1 step = 10 %)."""
        self.distance = max(1e-4, self.distance * (0.9 ** steps))

    # ---------------------------------------------------------------- framing
    def frame(self, bounds: np.ndarray | None, aspect: float = 1.0) -> None:
        """Centre on ``bounds`` ((2,3) min/max) at a distance that shows all of it."""
        if bounds is None:
            return
        lo, hi = np.asarray(bounds[0], float), np.asarray(bounds[1], float)
        self.centre = 0.5 * (lo + hi)
        radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-3)
        half_v = math.atan(0.5 * self.vertical_aperture / self.focal_length)
        half = min(half_v, math.atan(math.tan(half_v) * aspect))
        self.distance = radius / math.sin(half) * 1.05

    @classmethod
    def framing(cls, bounds: np.ndarray | None, up_axis: str, aspect: float) -> FreeCamera:
        cam = cls(np.zeros(3), 10.0, yaw=16.7, pitch=23.0, up_axis=str(up_axis))
        cam.frame(bounds if bounds is not None else np.array([[-1.0] * 3, [1.0] * 3]), aspect)
        return cam

    @classmethod
    def from_gf(cls, gf: Gf.Camera, bounds: np.ndarray | None, up_axis: str) -> FreeCamera:
        """The free camera that starts where a stage camera is: same eye and direction, the
        centre of interest where the view ray passes the scene's centre."""
        m = np.array(gf.transform, np.float64).T             # column-vector camera-to-world
        eye = m[:3, 3]
        fwd = -m[:3, 2] / max(np.linalg.norm(m[:3, 2]), 1e-12)
        if bounds is not None:
            c = 0.5 * (bounds[0] + bounds[1])
            dist = max(float(np.dot(c - eye, fwd)), 1e-3 * float(np.linalg.norm(
                bounds[1] - bounds[0])) + 1e-3)
        else:
            dist = 5.0
        cam = cls(eye + fwd * dist, dist, up_axis=str(up_axis),
                  focal_length=float(gf.focalLength) or 50.0,
                  vertical_aperture=float(gf.verticalAperture) or 24.0)
        back = -fwd
        up, a, b = cam._axes()
        cam.pitch = math.degrees(math.asin(max(-1.0, min(1.0, float(np.dot(back, up))))))
        cam.pitch = max(-PITCH_LIMIT, min(PITCH_LIMIT, cam.pitch))
        cam.yaw = math.degrees(math.atan2(float(np.dot(back, a)), float(np.dot(back, b))))
        return cam

    def gf_camera(self, aspect: float, bounds: np.ndarray | None) -> Gf.Camera:
        """A perspective Gf.Camera at the orbit, clipping planes fitted to ``bounds``."""
        right, up, back = self.basis()
        eye = self.eye()
        m = np.eye(4)
        m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, up, back, eye
        cam = Gf.Camera()
        cam.projection = Gf.Camera.Perspective
        cam.transform = Gf.Matrix4d(m.T.tolist())
        cam.focalLength = self.focal_length
        cam.verticalAperture = self.vertical_aperture
        cam.horizontalAperture = self.vertical_aperture * max(aspect, 1e-6)
        near, far = auto_clipping(eye, -back, bounds, self.distance)
        cam.clippingRange = Gf.Range1f(near, far)
        return cam


def auto_clipping(eye: np.ndarray, forward: np.ndarray, bounds: np.ndarray | None,
                  distance: float) -> tuple[float, float]:
    """Near/far planes that hold the scene bounds' eight corners (with a margin), the near
    plane at least far/10^4 so depth precision survives (usdview's rule of thumb)."""
    if bounds is None:
        return max(distance * 1e-3, 1e-4), distance * 100.0
    lo, hi = bounds
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    depth = (corners - eye) @ forward
    far = max(float(depth.max()) * 1.05, 1e-3)
    near = float(depth.min()) * 0.95
    near = max(near, far * 1e-4)
    return near, far
