"""Several GL contexts on one thread: every engine makes its own context current on entry, so an
engine keeps working after another context (a second engine's, a pytest plugin session's) was
made current or released in between."""
from __future__ import annotations

import numpy as np
from conftest import TEST_SCENES


def test_engines_on_two_contexts_interleave(make_engine):
    from hdfx.engine import Engine, RenderSettings

    stage = str(TEST_SCENES / "cube_known.usda")
    shared = make_engine(stage, samples=1)
    first = shared.render(None, camera="/cam_persp", width=64).aovs["color"]
    assert first[..., 3].mean() > 0.05          # the cube covers part of the frame
    own = Engine(settings=RenderSettings(samples=1))     # creates (and makes current) its own
    own.open(stage)
    theirs = own.render(None, camera="/cam_persp", width=64).aovs["color"]
    again = shared.render(None, camera="/cam_persp", width=64).aovs["color"]
    own.close()                                  # releases the context that was current last
    after = shared.render(None, camera="/cam_persp", width=64).aovs["color"]
    late = make_engine(stage, samples=1)         # a new engine on the shared context
    fresh = late.render(None, camera="/cam_persp", width=64).aovs["color"]
    np.testing.assert_array_equal(theirs, first)
    np.testing.assert_array_equal(again, first)
    np.testing.assert_array_equal(after, first)
    np.testing.assert_array_equal(fresh, first)
