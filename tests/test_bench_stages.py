"""The benchmark stages are rebuilt byte for byte by their script, and hold what the
change-tracking benchmark needs."""
from __future__ import annotations

import subprocess
import sys

from conftest import SCENES
from pxr import Usd, UsdGeom

BENCH = SCENES / "bench"


def test_rebuild_is_byte_identical(tmp_path):
    subprocess.run([sys.executable, str(BENCH / "build_bench_stages.py"), "--out",
                    str(tmp_path)], check=True)
    names = ["one_mover.usda", "clearcoat_anim.usda", "overdraw_1.usda", "overdraw_10.usda"]
    names += [f"lights_{n}.usda" for n in (1, 4, 16, 64)]
    for name in names:
        out = (tmp_path / name).read_text().replace("../tests/many_prims.usda", "")
        ref = (BENCH / name).read_text().replace("../tests/many_prims.usda", "")
        assert out == ref, name


def test_one_mover_has_one_moving_prim_among_a_thousand():
    stage = Usd.Stage.Open(str(BENCH / "one_mover.usda"))
    gprims = [p for p in stage.Traverse() if p.IsA(UsdGeom.Gprim)]
    moving = [p for p in gprims if UsdGeom.Xformable(p).TransformMightBeTimeVarying()]
    assert len(gprims) == 1001 and [p.GetName() for p in moving] == ["Mover"]


def test_light_sweep_has_n_shadowed_spots():
    """lights_N.usda: N shadow-casting, cone-shaped sphere lights of the same total power."""
    from pxr import UsdLux

    powers = []
    for n in (1, 4, 16, 64):
        stage = Usd.Stage.Open(str(BENCH / f"lights_{n}.usda"))
        lights = [p for p in stage.Traverse() if p.IsA(UsdLux.SphereLight)]
        assert len(lights) == n
        for p in lights:
            assert UsdLux.ShadowAPI(p).GetShadowEnableAttr().Get() is True
            assert UsdLux.ShapingAPI(p).GetShapingConeAngleAttr().Get() == 50.0
        powers.append(sum(UsdLux.SphereLight(p).GetIntensityAttr().Get() for p in lights))
    assert max(powers) - min(powers) < 1e-3 * max(powers)


def test_overdraw_copies_interpenetrate():
    """overdraw_10.usda: ten copies of overdraw_1's geometry, each within 2 cm of it."""
    one = Usd.Stage.Open(str(BENCH / "overdraw_1.usda"))
    ten = Usd.Stage.Open(str(BENCH / "overdraw_10.usda"))
    g1 = [p for p in one.Traverse() if p.IsA(UsdGeom.Gprim)]
    g10 = [p for p in ten.Traverse() if p.IsA(UsdGeom.Gprim)]
    assert len(g10) == 10 * len(g1) == 260
    cache = UsdGeom.XformCache()
    shifts = [cache.GetLocalToWorldTransform(ten.GetPrimAtPath(f"/World/Copy_{c:02d}"))
              .ExtractTranslation() for c in range(10)]
    assert all(max(abs(x) for x in s) <= 0.0101 for s in shifts)
    assert len({tuple(round(x, 6) for x in s) for s in shifts}) == 10
