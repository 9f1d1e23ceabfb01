"""Rect-light penumbrae at the automatic shadow-map resolution (issue 18): an unconed rect
light's map is a spot map over AREA_MAX_CONE, most of whose area falls outside the screen, so
the screen-footprint rule (two texels per screen pixel) counts the map's texels over the part
the visible receivers take (passes/shadow_maps.py spot_map_fraction). Against the closed form
of tests/test_shadows_soft.py (a square rect light of width w behind a straight edge: a box
kernel, 10-90 % width 0.8 w D_F / D_L / cos THETA) in a small 96 px image, where the map was
256 texels and every penumbra came out ~0.21 units wide whatever the light's size."""
from __future__ import annotations

import pytest
from pxr import UsdLux

import test_shadows_soft as soft


def _rect(width):
    def make(stage):
        r = UsdLux.RectLight.Define(stage, "/Light")
        r.CreateIntensityAttr(20.0)
        r.CreateWidthAttr(width)
        r.CreateHeightAttr(width)
        return r.GetPrim()
    return make


@pytest.fixture
def small_image(monkeypatch):
    monkeypatch.setattr(soft, "W", 96)


@pytest.mark.parametrize("width", [0.3, 0.6])
def test_rect_penumbra_at_the_automatic_resolution(make_engine, tmp_path, small_image, width):
    xs, vis = soft.visibility_profile(make_engine, tmp_path, _rect(width), f"rect{width}")
    predicted = 0.8 * width * soft.D_F / soft.D_L / soft.COS_T
    got = soft.transition_width(vis, xs)
    # The image's own pixel (4 units / 96 px = 0.042) blurs the smaller one a little.
    assert got == pytest.approx(predicted, rel=0.2, abs=0.015), (got, predicted)
    xs4, vis4 = soft.visibility_profile(make_engine, tmp_path, _rect(width), f"r4k{width}",
                                        shadow_resolution=4096)
    assert got == pytest.approx(soft.transition_width(vis4, xs4), rel=0.15)


def test_map_fraction_counts_only_the_visible_receivers():
    import numpy as np

    from hdfx.passes.shadow_maps import MIN_MAP_FRACTION, ShadowRequest, spot_map_fraction

    rot = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])   # -Z (the axis) = world -Y
    bounds = np.array([[-50.0, -1.0, -50.0], [50.0, 0.0, 50.0]])
    req = ShadowRequest("/Light", 0, "spot", np.array([0.0, 4.0, 0.0]), rot, 45.0,
                        (0.1, 0.1), 1, (0.0, 0.0, 0.0), 0.0, 0.0, 1.0)
    # A floor patch 2 x 2 under the light at depth 4 (+1 for the bounds' floor at -1: the
    # box's far corners at depth 5): its corners reach tan = 1/4 of the 45-degree frustum.
    region = np.array([[-1.0, -1.0, -1.0], [1.0, 0.0, 1.0]])
    f = 1.0 / np.tan(np.radians(45.0) * 1.05)
    expected = (f * 1.0 / 4.0) ** 2               # (half-extent in ndc)^2 = area / 4
    assert spot_map_fraction(req, bounds, region, bounds) == pytest.approx(expected, rel=1e-6)
    # Everything visible: the whole map; a speck: the floor fraction.
    assert spot_map_fraction(req, bounds, bounds, bounds) == pytest.approx(1.0)
    speck = np.array([[0.0, -1.0, 0.0], [1e-3, 0.0, 1e-3]])
    assert spot_map_fraction(req, bounds, speck, bounds) == MIN_MAP_FRACTION
