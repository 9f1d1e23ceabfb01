"""The viewer's free camera (delegate/viewer/camera.py): pure math, no window."""
from __future__ import annotations

import math

import numpy as np
import pytest
from pxr import Gf

from hdfx.camera import camera_state
from hdfx.viewer.camera import FreeCamera, auto_clipping

BOUNDS = np.array([[-2.0, 0.0, -3.0], [2.0, 2.5, 1.0]])


def corners(b):
    return np.array([[x, y, z] for x in b[:, 0] for y in b[:, 1] for z in b[:, 2]])


def test_a_stage_camera_becomes_a_free_camera_at_the_same_place():
    gf = Gf.Camera()
    gf.focalLength, gf.verticalAperture, gf.horizontalAperture = 35.0, 24.0, 36.0
    look = Gf.Matrix4d().SetLookAt(Gf.Vec3d(3, 1.7, 4), Gf.Vec3d(0, 1, -1), Gf.Vec3d(0, 1, 0))
    gf.transform = look.GetInverse()
    free = FreeCamera.from_gf(gf, BOUNDS, "Y")
    again = free.gf_camera(36.0 / 24.0, BOUNDS)
    a = np.array(gf.transform, float).T
    b = np.array(again.transform, float).T
    assert np.allclose(a[:3, 3], b[:3, 3], atol=1e-6)                  # same eye
    assert np.allclose(a[:3, 2], b[:3, 2], atol=1e-6)                  # same direction
    assert np.allclose(a[:3, 1], b[:3, 1], atol=1e-6)                  # same up (no roll)
    assert again.focalLength == pytest.approx(35.0)


def test_clipping_planes_hold_the_scene_and_keep_precision():
    cam = FreeCamera.framing(BOUNDS, "Y", 4 / 3)
    gf = cam.gf_camera(4 / 3, BOUNDS)
    near, far = gf.clippingRange.min, gf.clippingRange.max
    _, _, back = cam.basis()
    depth = (corners(BOUNDS) - cam.eye()) @ -back
    assert near <= depth.min() and far >= depth.max()
    assert near >= far * 1e-4 - 1e-9
    # Inside the bounds the near plane stops at far/10^4, not at 0 or behind the camera.
    n, f = auto_clipping(np.zeros(3), np.array([0.0, 0.0, -1.0]), BOUNDS, 1.0)
    assert n == pytest.approx(f * 1e-4) and f > 3.0


def test_frame_all_shows_every_corner():
    cam = FreeCamera.framing(BOUNDS, "Z", 16 / 9)
    cam.tumble(120, -40)
    cam.frame(BOUNDS, 16 / 9)
    st = camera_state(cam.gf_camera(16 / 9, BOUNDS), 160, 90, "<free camera>")
    p = np.c_[corners(BOUNDS), np.ones(8)] @ (st.projection @ st.view).T
    ndc = p[:, :3] / p[:, 3:]
    assert np.all(np.abs(ndc[:, :2]) <= 1.0) and np.all(p[:, 3] > 0)


def test_tumble_pan_dolly():
    cam = FreeCamera.framing(BOUNDS, "Y", 1.0)
    eye, centre, dist = cam.eye(), cam.centre.copy(), cam.distance
    cam.tumble(40, 0)                                   # orbit: same distance to the centre
    assert np.linalg.norm(cam.eye() - cam.centre) == pytest.approx(dist)
    assert not np.allclose(cam.eye(), eye)
    cam.tumble(0, 10000)                                # the pitch stops short of the pole
    assert cam.pitch < 90 and np.isfinite(cam.basis()[0]).all()
    right, up, _ = cam.basis()
    cam.pan(10, 0, 100)                                 # drag right: the scene follows
    assert np.dot(cam.centre - centre, right) < 0
    cam.dolly(1)
    assert cam.distance == pytest.approx(dist * 0.9)
    assert math.isclose(np.linalg.norm(right), 1.0) and math.isclose(np.linalg.norm(up), 1.0)
