"""`hdfx bench startup`: fresh processes, cold (empty cache, driver cache off) then warm,
with the compile / link / first-draw split per program (figures are printed, not asserted;
this checks that they are there and consistent)."""
from __future__ import annotations

import json
import subprocess
import sys

from conftest import SCENES


def test_startup_reports_cold_and_warm_programs(tmp_path):
    out = tmp_path / "s.json"
    res = subprocess.run([sys.executable, "-m", "hdfx.cli", "bench", "startup",
                          str(SCENES / "bench" / "lights_1.usda"), "--imageWidth", "32",
                          "--json", str(out)], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    d = json.loads(out.read_text())
    for mode in ("cold", "warm"):
        (run,) = d["runs"]["this"][mode]
        assert run["startup_ms"] > 0 and run["wall_ms"] >= run["startup_ms"] * 0.5
        # The program holding the light loops: the forward effect or the deferred lighting.
        surface = [p for p in run["programs"]
                   if "preview_surface" in p["key"] or "deferred_lighting" in p["key"]]
        assert len(surface) == 1 and "LIGHT_LOOPS=SHADE_SPHERES(" in surface[0]["key"]
        p = surface[0]
        assert p["compile_ms"] > 0 and p["link_ms"] >= 0 and p["first_draw_ms"] > 0
        assert abs(p["link_ms"] - max(p["compile_link_ms"] - p["compile_ms"], 0.0)) < 0.05
    assert "this cold: median startup" in res.stdout and "first draw" in res.stdout
