"""The split-sum table ships with the package: a fresh node (empty $HDFX_CACHE_DIR) pays nothing
for it, and the shipped table is exactly what materials/dfg.py integrates from today's brdf.py."""
from __future__ import annotations

import numpy as np

from hdfx.materials import dfg


def test_shipped_table_is_todays_brdf():
    t = dfg.shipped()
    assert t is not None, ("materials/dfg_table.npz was integrated from another brdf.py: "
                           "run `python -m hdfx.materials.dfg` and commit the file")
    fresh = dfg.compute(dfg.SIZE)
    np.testing.assert_allclose(t, fresh, rtol=0, atol=1e-6)
    # A and B are energies of the lobe: in [0, 1], summing to at most 1.
    assert t.min() >= 0.0 and (t.sum(axis=-1) <= 1.0 + 1e-5).all()


def test_table_uses_the_shipped_copy_without_a_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HDFX_CACHE_DIR", str(tmp_path))
    t = dfg.table()
    assert np.array_equal(t, dfg.shipped())
    assert not (tmp_path / "luts").exists(), "the shipped table was integrated again"


def test_a_changed_brdf_integrates_and_caches(tmp_path, monkeypatch):
    monkeypatch.setenv("HDFX_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(dfg, "brdf_digest", lambda: "0123456789ab")
    assert dfg.shipped() is None
    t = dfg.table()
    assert (tmp_path / "luts" / "dfg_32_0123456789ab.npy").is_file()
    np.testing.assert_allclose(t, dfg.compute(dfg.SIZE), rtol=0, atol=1e-6)
