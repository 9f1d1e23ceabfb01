"""The automatic shadow-map resolution's texels per screen pixel
(RenderSettings.shadow_texels, passes/shadow_maps.py): the planner's closed form, and thin
casters against the reference renderer - the sample shot's bookshelf boards, a few texels of
a two-texels-per-pixel map thick, lose part of their shadows to the normal-offset bias."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hdfx.engine import RenderSettings
from hdfx.errors import HdfxError


def _spot_request(path="/L", record=8):
    from hdfx.passes.shadow_maps import ShadowRequest

    rot = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])     # -Z looks down
    return ShadowRequest(path, record, "spot", np.array([0.0, 3.0, 0.0]), rot, 30.0,
                         (0.1, 0.1), 0, (0.0, 0.0, 0.0), -1.0, -1.0, 1.0)


def test_the_wanted_side_follows_texels_per_pixel():
    """Without cameras every pixel of the image is a receiver's: the side is the power of
    two nearest texels x sqrt(width x height) over the map's covered fraction, in
    [256, 2048]; doubling the texels doubles it below the cap."""
    from hdfx.passes.shadow_maps import plan_shadows

    bounds = np.array([[-5.0, 0.0, -5.0], [5.0, 4.0, 5.0]])
    sides = {}
    for texels in (1.0, 2.0, 4.0, 8.0):
        plan = plan_shadows([_spot_request()], bounds, [], 320, 240, texels=texels)
        (view,) = plan.views
        sides[texels] = view.resolution
    assert sides[1.0] >= 256 and all(s <= 2048 for s in sides.values())
    for lo, hi in ((1.0, 2.0), (2.0, 4.0)):
        assert sides[hi] == min(2 * sides[lo], 2048) or sides[lo] == 256
    assert sides[4.0] == 2 * sides[2.0]
    assert sides[8.0] == min(2 * sides[4.0], 2048)
    # A fixed resolution ignores the texels.
    plan = plan_shadows([_spot_request()], bounds, [], 320, 240, resolution=512, texels=8.0)
    assert plan.views[0].resolution == 512


SHOT = Path(__file__).resolve().parents[1] / "usd_scenes" / "sample_shot" / "sample_shot.usda"


@pytest.mark.slow
def test_the_shelf_spot_keeps_its_boards_shadows_at_the_default():
    """The sample shot's SpotShelf alone (the other lights deactivated), frame 12, 320x240,
    `final`: at two texels per pixel its map is 256 texels and the bookshelf's thin boards
    lose part of their shadows (GL 4-6 % too bright against the reference); the default's
    map keeps more of them: energy, relative MSE and FLIP all closer to the reference."""
    pytest.importorskip("embreex")
    pytest.importorskip("flip_evaluator")
    from hdfx.quality import apply_preset
    from hdfx.reference.accuracy import _measure
    from hdfx.reference.budget import cached_reference
    from hdfx.reference.metrics import Comparer

    others = ("/World/Lights/Dome", "/World/Lights/SpotKey", "/World/Lights/SpotCrates",
              "/World/Lights/SpotSweep")
    a, b, _ms = cached_reference(str(SHOT), tuple(("deactivate", p) for p in others), 12.0,
                                 "/World/main_cam", 320, None, 32, log=lambda *x: None)
    reference = 0.5 * (a + b)
    lit = reference[..., :3].mean()
    assert lit > 0.002 and (reference[..., :3] > 4 * lit).mean() > 0.05   # a lit spot, not black
    got = {}
    for texels in (2.0, RenderSettings().shadow_texels):
        # `final`'s own setting (8 texels) is replaced, so the two runs differ by the texels.
        settings = replace(apply_preset(RenderSettings(), "final"), shadow_texels=texels)
        _med, _runs, img, _r, _ = _measure(str(SHOT), settings, 12.0, "/World/main_cam", 320,
                                           240, 1, others)
        err = Comparer(reference).errors(img)
        got[texels] = (float(img[..., :3].mean() / lit), err.rel_mse, err.flip_mean)
    print(f"noise floor {Comparer(a).errors(b).flip_mean:.4f}; energy / relMSE / FLIP: {got}")
    two, default = got[2.0], got[RenderSettings().shadow_texels]
    assert two[0] > 1.03                    # the lost shadows: too bright
    assert abs(default[0] - 1.0) < abs(two[0] - 1.0)
    assert default[1] < two[1] and default[2] < two[2]


@pytest.mark.parametrize("bad", [0.0, float("inf"), 40.0, "4", True])
def test_a_bad_texel_count_is_refused_by_name(bad):
    from hdfx.engine import Engine

    with pytest.raises(HdfxError, match="shadow_texels"):
        Engine(settings=RenderSettings(shadow_texels=bad))
