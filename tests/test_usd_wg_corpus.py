"""Every stage of the shared usd-wg corpus renders without an error (skipped where the corpus
is absent: a user's clone does not have it). Files that usd-core itself refuses to open must
give hdfx's one-line error naming the file, never a traceback."""
from __future__ import annotations

import pytest
from conftest import USD_WG
from pxr import Sdf, Tf

FILES = sorted(p for p in USD_WG.rglob("*") if p.suffix in (".usd", ".usda", ".usdc", ".usdz")) \
    if USD_WG.is_dir() else []


def usd_core_opens(path) -> bool:
    try:
        return Sdf.Layer.FindOrOpen(str(path)) is not None
    except Tf.ErrorException:
        return False


@pytest.mark.skipif(not FILES, reason="../shared/usd-wg is not present")
def test_corpus_renders(make_engine):
    from hdfx.errors import HdfxError

    rendered, refused, drawn = 0, 0, 0
    for path in FILES:
        engine = make_engine(samples=4)
        if not usd_core_opens(path):
            with pytest.raises(HdfxError, match=path.name):
                engine.open(str(path))
            refused += 1
            continue
        engine.open(str(path))
        frame = engine.render(engine.delegate.frame_range()[0], width=64, aovs=("color",))
        color = frame.aovs["color"]
        assert color.shape[1] == 64 and (color == color).all(), path   # finite, no NaN
        assert color.min() >= 0.0, path
        rendered += 1
        drawable = [m for m in engine.index.rprims.values() if m.kind == "mesh" and m.drawable]
        if drawable:            # a stage with geometry must show it (4x MSAA at 64 px wide)
            assert color[..., 3].max() > 0, path
            drawn += 1
    assert rendered >= 150
    assert refused <= 5
    assert drawn >= 140
