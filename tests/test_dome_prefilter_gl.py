"""The dome prefilter on the GPU (passes/dome_prefilter.py) against its numpy oracle
(materials/environment.py prefilter_levels): every level's mean and per-texel relative error,
the longitude seam and the poles, a 1e5 sun and a patch of bright texels over the excess
cap; the engine uses it by default, caches it by content (apart from the numpy result) and
lights the same image as the numpy prefilter."""
from __future__ import annotations

import numpy as np
import pytest
from test_dome_ibl import RES, dome_stage, write_exr
from test_environment import ll_dirs

from hdfx.materials import environment as E


def hdr_dome(w=256, h=128) -> np.ndarray:
    """A sky gradient with structure at the seam (u = 0 / 1) and both poles, a 1e5 sun and
    a patch of 300 texels 40x the mean (more than the 256 the excess split keeps exact)."""
    d = ll_dirs(w, h)
    img = 0.1 + 0.8 * np.clip(d[..., 1:2], 0, 1) * np.array([0.4, 0.6, 1.0])
    img = img + 0.5 * (d[..., 0:1] < 0) * (d[..., 2:3] < -0.5)        # a step on the seam
    img = img + 2.0 * (d[..., 1:2] > 0.97) + np.array([0.0, 0.3, 0.0]) * (d[..., 1:2] < -0.97)
    img[np.unravel_index(np.argmax(d @ np.array([0.6, 0.5, 0.62])), (h, w))] = 1e5
    img[70:82, 40:65] *= 40.0
    return img.astype(np.float32)


@pytest.fixture(scope="module")
def levels(gl):
    from hdfx.gl.resource_registry import ResourceRegistry
    from hdfx.passes.dome_prefilter import DomePrefilterPass

    level0 = hdr_dome()
    reg = ResourceRegistry(gl)
    try:
        out = DomePrefilterPass(reg).levels(level0, 64)
    finally:
        reg.release()
    return out, E.prefilter_levels(level0, 64)


def test_gl_levels_match_the_numpy_prefilter(levels):
    gpu, ref = levels
    assert len(gpu) == len(ref) == E.level_count(256)
    assert np.array_equal(gpu[0], ref[0])                # level 0 is the map itself
    for k, (a, b) in enumerate(zip(gpu, ref)):
        assert a.shape == b.shape and np.isfinite(a).all()
        lum_a, lum_b = a.astype(np.float64) @ E.LUMA, b.astype(np.float64) @ E.LUMA
        assert abs(lum_a.mean() / lum_b.mean() - 1.0) < 1e-3, k
        rel = np.abs(a - b) / np.maximum(np.abs(b), 1e-3)
        assert np.percentile(rel, 99) < 0.01 and np.median(rel) < 1e-3, (k, rel.max())
        assert rel.max() < 0.15, (k, rel.max())
    # The excess of the sun is in the rough levels (not clamped away): level 1 peaks there.
    assert gpu[1].max() > 100.0 * ref[0][ref[0] < 1e3].max()


def test_gl_levels_keep_seam_and_poles(levels):
    gpu, ref = levels
    for k in range(1, len(gpu)):
        a, b = gpu[k].astype(np.float64), ref[k].astype(np.float64)
        # The seam: first and last columns against the oracle, and their mutual step no
        # larger than the oracle's.
        for col in (0, -1):
            assert np.allclose(a[:, col], b[:, col], rtol=0.02, atol=1e-3), k
        step_a = np.abs(a[:, 0] - a[:, -1]).mean()
        step_b = np.abs(b[:, 0] - b[:, -1]).mean()
        assert step_a <= step_b * 1.05 + 1e-4, (k, step_a, step_b)
        # The poles: the outer rows' means and their spread over longitude.
        for row in (0, -1):
            assert np.allclose(a[row].mean(0), b[row].mean(0), rtol=0.01), k
            assert abs(a[row].std(0) - b[row].std(0)).max() <= 0.02 * b[row].mean() + 1e-4


def test_engine_prefilters_on_gl_caches_it_and_lights_like_numpy(make_engine, tmp_path,
                                                                  monkeypatch):
    monkeypatch.setenv("HDFX_CACHE_DIR", str(tmp_path / "cache"))
    tex = write_exr(tmp_path / "hdr.exr", hdr_dome())
    path = dome_stage(tmp_path, "d.usda", tex, {"roughness": ("Float", 0.3),
                                                "metallic": ("Float", 1.0)})
    imgs, keys = {}, {}
    for method in ("gl", "numpy", "gl"):
        eng = make_engine(path, samples=1, color_target="f4", dome_prefilter=method)
        frame = eng.render(None, camera="/cam", width=RES, height=RES)
        info = eng.dome_prefilter["/Dome"]
        assert info["method"] == method
        if method in imgs:
            assert info["cached"] is True            # the second GL run: from the cache
            assert np.array_equal(frame.aovs["color"], imgs[method])
        else:
            assert info["cached"] is False
        imgs[method] = frame.aovs["color"]
        keys[method] = eng._dome_envs and next(iter(eng._dome_envs.values()))["pre"].key
    assert keys["gl"] != keys["numpy"]                # cached apart
    files = list((tmp_path / "cache" / "environments").glob("*.npz"))
    assert len(files) == 2
    # "auto" (the default): GL for this 256-wide map, numpy for a 64-wide one (where the GL
    # program's cold compile costs more than the numpy prefilter).
    small = write_exr(tmp_path / "small.exr", hdr_dome(64, 32))
    small_path = dome_stage(tmp_path, "s.usda", small, {"roughness": ("Float", 0.3)})
    auto = {}
    for p in (path, small_path):
        eng = make_engine(p)
        eng.render(None, camera="/cam", width=8, height=8)
        auto[p] = eng.dome_prefilter["/Dome"]["method"]
    assert auto == {path: "gl", small_path: "numpy"}
    a, b = imgs["gl"][..., :3], imgs["numpy"][..., :3]
    lit = b.mean(axis=-1) > 1e-3
    assert lit.sum() > 0.3 * lit.size
    assert np.abs(a - b)[lit].max() < 0.01 * b[lit].max()
    assert abs(a[lit].mean() / b[lit].mean() - 1.0) < 1e-3


def test_sample_counts_beyond_the_gl_blocks_fall_back_or_say_so(make_engine, tmp_path,
                                                                  monkeypatch):
    from hdfx.errors import HdfxError
    from hdfx.passes.dome_prefilter import MAX_SAMPLES

    monkeypatch.setenv("HDFX_CACHE_DIR", str(tmp_path / "cache"))
    tex = write_exr(tmp_path / "hdr.exr", hdr_dome(256, 128))
    path = dome_stage(tmp_path, "d.usda", tex, {"roughness": ("Float", 0.5)})
    many = MAX_SAMPLES + 1
    eng = make_engine(path, samples=1, dome_resolution=32, dome_prefilter_samples=many)
    eng.render(None, camera="/cam", width=8, height=8)
    assert eng.dome_prefilter["/Dome"]["method"] == "numpy"        # auto falls back
    eng = make_engine(path, samples=1, dome_resolution=32, dome_prefilter_samples=many,
                      dome_prefilter="gl")
    msg = r"1025 samples.*at most 16, 1024, .*dome_prefilter = 'numpy'"
    with pytest.raises(HdfxError, match=msg):
        eng.render(None, camera="/cam", width=8, height=8)
