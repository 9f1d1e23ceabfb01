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
    for name in ("one_mover.usda", "clearcoat_anim.usda"):
        out = (tmp_path / name).read_text().replace("../tests/many_prims.usda", "")
        ref = (BENCH / name).read_text().replace("../tests/many_prims.usda", "")
        assert out == ref, name


def test_one_mover_has_one_moving_prim_among_a_thousand():
    stage = Usd.Stage.Open(str(BENCH / "one_mover.usda"))
    gprims = [p for p in stage.Traverse() if p.IsA(UsdGeom.Gprim)]
    moving = [p for p in gprims if UsdGeom.Xformable(p).TransformMightBeTimeVarying()]
    assert len(gprims) == 1001 and [p.GetName() for p in moving] == ["Mover"]
