"""The plugin's cost, as the README reports it: ``python -m hdfx.pytest_plugin.measure``.

``overhead``: one pytest session in a temporary project whose tests alternate a bare
``Engine.render`` (an engine opened once, on the plugin's GL context, as a hand-written
golden test would keep it) with ``hdfx_render`` + ``hdfx_image.check`` of the same frame;
prints the medians per test of the render call, the check, and pytest's whole test
(setup + call + teardown), and the plugin's overhead over the bare render.

``stages``: 20 of the repository's stages collected through ``hdfx_stages`` at 160 px (one
frame each) in a fresh pytest process, against a fresh Python process that opens and renders
the same stages with bare engines on one context; both timed from process start to exit,
interleaved, ``--runs`` times after one uncounted warm-up pair (the driver's shader cache).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCENES = ROOT / "usd_scenes"

STAGES = [  # 20 stages of the repository, relative to usd_scenes/
    "tests/aperture_offset.usda", "tests/concave_polygon.usda", "tests/cube_known.usda",
    "tests/cube_yup.usda", "tests/cube_zup.usda", "tests/facevarying_seam.usda",
    "tests/holes.usda", "tests/instancing.usda", "tests/left_handed.usda",
    "tests/many_prims.usda", "tests/ortho_footprint.usda", "tests/purposes.usda",
    "tests/visibility_anim.usda", "tests/composition/shot.usda",
    "tests/composition/layout.usda", "tests/composition/asset.usda",
    "bench/clearcoat_anim.usda", "bench/one_mover.usda", "sample_shot/sample_shot.usda",
    "pytest_example/shot.usda",
]

OVERHEAD_TESTS = '''
import json, os, time
import pytest
from hdfx.engine import Engine
from hdfx.quality import apply_preset
from hdfx.engine import RenderSettings

STAGE = os.environ["HDFX_MEASURE_STAGE"]
WIDTH = int(os.environ["HDFX_MEASURE_WIDTH"])
TIMES = {"bare": [], "render": [], "check": []}
_bare = {}

@pytest.fixture(scope="module", autouse=True)
def _dump():
    yield
    with open("times.json", "w") as f:
        json.dump(TIMES, f)

def _engine(hdfx_engine):
    if "e" not in _bare:
        with hdfx_engine.current():
            e = Engine(gl=hdfx_engine.gl, settings=apply_preset(RenderSettings(), "final"))
            e.open(STAGE)
            e.render(1, width=WIDTH)                       # warm, as the plugin's is
        _bare["e"] = e
    return _bare["e"]

@pytest.mark.parametrize("i", range(N))
def test_bare(hdfx_engine, i):
    e = _engine(hdfx_engine)
    t = time.perf_counter()
    frame = e.render(1, width=WIDTH)
    TIMES["bare"].append(time.perf_counter() - t)
    assert frame.aovs["color"].shape[1] == WIDTH

@pytest.mark.parametrize("i", range(N))
def test_plugin(hdfx_render, hdfx_image, i):
    t = time.perf_counter()
    frame = hdfx_render(STAGE, frame=1, width=WIDTH)
    t1 = time.perf_counter()
    hdfx_image.check(frame, name="beauty")
    TIMES["render"].append(t1 - t)
    TIMES["check"].append(time.perf_counter() - t1)
'''

CONFTEST = '''
import json
DUR = {}
def pytest_runtest_logreport(report):
    kind = report.nodeid.split("::")[1].split("[")[0]
    DUR.setdefault(report.nodeid, [kind, 0.0])[1] += report.duration
def pytest_sessionfinish(session):
    with open("durations.json", "w") as f:
        json.dump(list(DUR.values()), f)
'''

BARE_STAGES = '''
import os, sys, time
t0 = time.perf_counter()
from hdfx.engine import Engine, RenderSettings
from hdfx.gl.context import create_context
from hdfx.quality import apply_preset
gl = create_context()
n = 0
for path in sys.argv[1:]:
    e = Engine(gl=gl, settings=apply_preset(RenderSettings(), "final"))
    e.open(path)
    st = e.stage
    t = st.GetStartTimeCode() if st.HasAuthoredTimeCodeRange() else None
    f = e.render(t, width=160)
    n += f.aovs["color"].shape[0] > 0
    e.close()
print(n)
'''


def _median_ms(xs) -> float:
    return round(statistics.median(xs) * 1e3, 2)


def overhead(n: int, width: int, stage: str) -> dict:
    with tempfile.TemporaryDirectory(prefix="hdfx-measure-") as tmp:
        tmp = Path(tmp)
        (tmp / "test_overhead.py").write_text(OVERHEAD_TESTS.replace("range(N)",
                                                                     f"range({n})"))
        (tmp / "conftest.py").write_text(CONFTEST)
        (tmp / "pytest.ini").write_text("[pytest]\n")
        env = dict(os.environ, HDFX_MEASURE_STAGE=str(Path(stage).resolve()),
                   HDFX_MEASURE_WIDTH=str(width))
        # Baselines first, then the measured session (interleaved bare / plugin tests).
        args = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p",
                "no:xdist", "-p", "no:randomly"]
        subprocess.run(args + ["--hdfx-update-baselines"], cwd=tmp, env=env, check=True,
                       capture_output=True)
        order = [f"test_overhead.py::{k}[{i}]" for i in range(n) for k in ("test_bare",
                                                                           "test_plugin")]
        r = subprocess.run(args + order, cwd=tmp, env=env, capture_output=True, text=True,
                           check=False)
        if r.returncode:
            raise SystemExit(r.stdout[-3000:] + r.stderr[-3000:])
        times = json.loads((tmp / "times.json").read_text())
        durations = json.loads((tmp / "durations.json").read_text())
    # The first of each kind pays for its own warm-up (opening the stage): left out.
    bare, render, check = times["bare"][1:], times["render"][1:], times["check"][1:]
    d_bare = [d for k, d in durations if k == "test_bare"][1:]
    d_plugin = [d for k, d in durations if k == "test_plugin"][1:]
    out = {"stage": os.path.relpath(stage, ROOT), "width": width, "tests_per_kind": n,
           "bare_render_ms": _median_ms(bare), "hdfx_render_ms": _median_ms(render),
           "hdfx_image_check_ms": _median_ms(check),
           "pytest_test_bare_ms": _median_ms(d_bare),
           "pytest_test_plugin_ms": _median_ms(d_plugin)}
    out["render_overhead_pct"] = round(100 * (statistics.median(render) /
                                              statistics.median(bare) - 1), 1)
    out["test_overhead_pct"] = round(100 * (statistics.median(d_plugin) /
                                            statistics.median(d_bare) - 1), 1)
    return out


def stages(runs: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="hdfx-measure-") as tmp:
        tmp = Path(tmp)
        for folder in ("tests", "bench", "sample_shot", "pytest_example"):
            shutil.copytree(SCENES / folder, tmp / "stages" / folder,
                            ignore=shutil.ignore_patterns("*.py", "baselines", "bad",
                                                          "__pycache__", "pytest.ini"))
        (tmp / "pytest.ini").write_text(
            "[pytest]\nhdfx_stages =\n" + "".join(f"    stages/{s}\n" for s in STAGES)
            + "hdfx_frames = 1\nhdfx_allow_warnings = true\nhdfx_width = 160\n")
        paths = [str(tmp / "stages" / s) for s in STAGES]
        (tmp / "bare.py").write_text(BARE_STAGES)
        plugin_s, bare_s = [], []
        for k in range(runs + 1):       # run 0 warms the driver's shader cache: not counted
            t = time.perf_counter()
            r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                                "-p", "no:xdist", "stages"], cwd=tmp, capture_output=True,
                               text=True, check=False)
            if k:
                plugin_s.append(time.perf_counter() - t)
            if "20 passed" not in r.stdout:
                raise SystemExit(r.stdout[-3000:])
            t = time.perf_counter()
            r = subprocess.run([sys.executable, str(tmp / "bare.py"), *paths], cwd=tmp,
                               capture_output=True, text=True, check=True)
            if k:
                bare_s.append(time.perf_counter() - t)
            assert r.stdout.strip() == "20", r.stdout
    p, b = statistics.median(plugin_s), statistics.median(bare_s)
    return {"stages": len(STAGES), "width": 160, "runs": runs,
            "pytest_session_s": round(p, 2), "bare_process_s": round(b, 2),
            "per_stage_ms": round(p / len(STAGES) * 1e3, 1),
            "session_overhead_pct": round(100 * (p / b - 1), 1),
            "all_runs_pytest_s": [round(x, 2) for x in plugin_s],
            "all_runs_bare_s": [round(x, 2) for x in bare_s]}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m hdfx.pytest_plugin.measure")
    ap.add_argument("what", choices=("overhead", "stages"))
    ap.add_argument("--tests", type=int, default=15, help="tests of each kind (overhead)")
    ap.add_argument("--width", type=int, default=160)
    ap.add_argument("--stage", default=str(SCENES / "pytest_example" / "shot.usda"))
    ap.add_argument("--runs", type=int, default=3, help="interleaved runs (stages)")
    a = ap.parse_args(argv)
    result = overhead(a.tests, a.width, a.stage) if a.what == "overhead" else stages(a.runs)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
