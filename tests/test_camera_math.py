"""Camera math against Gf.Camera: conform policies, usdrecord's image size, offsets."""
from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf

from hdfx.camera import camera_state, conform, image_size
from hdfx.errors import HdfxError


def cam(h=36.0, v=24.0, focal=50.0, ortho=False):
    c = Gf.Camera()
    c.horizontalAperture, c.verticalAperture, c.focalLength = h, v, focal
    c.clippingRange = Gf.Range1f(0.1, 100)
    if ortho:
        c.projection = Gf.Camera.Orthographic
    return c


def test_image_size_follows_aperture_ratio():
    assert image_size(cam(36, 24), 960, None) == (960, 640)
    assert image_size(cam(36, 27), None, 480) == (640, 480)
    assert image_size(cam(36, 24), 300, 300) == (300, 300)


@pytest.mark.parametrize("policy,expected", [
    ("expandAperture", (36.0, 36.0)),        # square image, wide aperture: grow the height
    ("cropAperture", (24.0, 24.0)),
    ("adjustApertureWidth", (24.0, 24.0)),
    ("adjustApertureHeight", (36.0, 36.0)),
    ("adjustPixelAspectRatio", (36.0, 24.0)),
])
def test_conform_policies(policy, expected):
    assert conform(36.0, 24.0, 1.0, policy) == pytest.approx(expected)


def test_unknown_policy_is_a_user_error():
    with pytest.raises(HdfxError, match="aspectRatioConformPolicy"):
        conform(36, 24, 1.0, "stretch")


def test_projection_matches_gf_frustum_and_reversed_z():
    c = cam()
    state = camera_state(c, 360, 240, "/cam")
    ref = np.array(c.frustum.ComputeProjectionMatrix()).T
    assert np.allclose(state.projection, ref)
    rz = state.reversed_z_projection()
    for z, want in ((-0.1, 1.0), (-100.0, 0.0)):
        clip = rz @ np.array([0.0, 0.0, z, 1.0])
        assert clip[2] / clip[3] == pytest.approx(want, abs=1e-6)


def test_invalid_clipping_range_is_reported():
    c = cam()
    c.clippingRange = Gf.Range1f(0.0, 10)
    with pytest.raises(HdfxError, match="clippingRange"):
        camera_state(c, 10, 10, "/bad")
