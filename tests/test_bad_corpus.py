"""The bad-input corpus (issue 15, deliverable 9): every case of usd_scenes/tests/bad/
expected.json runs through the CLI (in process, as ``hdfx.cli.main``) and is classified

* clean: the expected exit status, no traceback, at most one error line, every expected
  word in the report;
* poor: the right exit status, but a word missing or more than one error line;
* bad: a wrong exit status, a traceback or internal error, or a leak (a ``never`` word).

The suite requires every case clean; the figures are printed (``-s``) for the report. A
bounded hypothesis generator of malformed stages checks the same promise on stages nobody
wrote by hand: a render either gives a finite image or raises a one-line HdfxError."""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from conftest import TEST_SCENES

from hdfx.cli import main

BAD = TEST_SCENES / "bad"
CASES = json.loads((BAD / "expected.json").read_text())


def run_case(case, tmp_path, capsys) -> tuple[str, str]:
    out = tmp_path / "out" / case.get("output", "f.####.exr")
    argv = ["render", str(BAD / case["stage"]), str(out), "--imageWidth", "24", "--quiet"]
    if "frames" in case:
        argv += ["--frames", case["frames"]]
    if "--imageWidth" in case.get("args", []):
        argv = argv[:4] + argv[6:]
    argv += case.get("args", [])
    try:
        code = main(argv)
    except SystemExit as exc:            # argparse's own usage errors
        code = exc.code
    except BaseException as exc:         # noqa: BLE001 - an escape is a "bad" outcome
        captured = capsys.readouterr()
        return "bad", f"escaped {type(exc).__name__}: {exc} {captured.err}"
    err = capsys.readouterr().err
    errors = [ln for ln in err.splitlines() if ln.startswith("hdfx: error:")]
    if code != case["exit"] or "Traceback" in err or "internal error" in err:
        return "bad", f"exit {code} (expected {case['exit']}): {err.strip()}"
    if any(word in err for word in case.get("never", [])):
        return "bad", f"leaked: {err.strip()}"
    missing = [w for w in case["stderr"] if w not in err]
    if missing or len(errors) > 1:
        return "poor", f"missing {missing} / {len(errors)} error lines: {err.strip()}"
    return "clean", err.strip()


def test_bad_input_corpus(tmp_path, capsys):
    outcomes = {"clean": [], "poor": [], "bad": []}
    for i, case in enumerate(CASES):
        folder = tmp_path / f"c{i}"
        folder.mkdir()
        kind, detail = run_case(case, folder, capsys)
        outcomes[kind].append((case["stage"], case.get("args", []), detail))
    with capsys.disabled():
        print(f"\nbad-input corpus: tried {len(CASES)}, clean {len(outcomes['clean'])}, "
              f"poor {len(outcomes['poor'])}, bad {len(outcomes['bad'])}")
        for kind in ("poor", "bad"):
            for stage, args, detail in outcomes[kind]:
                print(f"  {kind}: {stage} {args}: {detail[:300]}")
    assert not outcomes["bad"] and not outcomes["poor"]


# ------------------------------------------------------------------ generated stages
hypothesis = pytest.importorskip("hypothesis")
st = hypothesis.strategies

WEIRD = st.sampled_from(["nan", "inf", "-inf", "0", "-1", "1e30", "-1e30", "1e-30", "2"])

GENERATED = """#usda 1.0
def Mesh "m"
{{
    int[] faceVertexCounts = [{counts}]
    int[] faceVertexIndices = [{indices}]
    point3f[] points = [(-1, -1, 0), ({px}, -1, 0), (1, 1, {pz}), (-1, 1, 0)]
    uniform token subdivisionScheme = "none"
    double3 xformOp:translate = ({tx}, 0, 0)
    float3 xformOp:scale = ({sx}, 1, 1)
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:scale"]
}}
def {light} "l"
{{
    float inputs:intensity = {intensity}
    float inputs:exposure = {exposure}
    color3f inputs:color = ({cr}, 1, 1)
    float3 xformOp:rotateXYZ = ({rx}, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:rotateXYZ"]
}}
def Camera "main_cam"
{{
    float focalLength = {focal}
    float horizontalAperture = {hap}
    float verticalAperture = {vap}
    float2 clippingRange = ({near}, {far})
    double3 xformOp:translate = (0, 0, {cz})
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
"""


@st.composite
def malformed_stage(draw):
    n = draw(st.integers(0, 3))
    counts = draw(st.lists(st.integers(-1, 5), min_size=0, max_size=3))
    indices = draw(st.lists(st.integers(-2, 6), min_size=0, max_size=8))
    fields = {k: draw(WEIRD) for k in ("px", "pz", "tx", "sx", "intensity", "exposure", "cr",
                                       "rx", "focal", "hap", "vap", "near", "far", "cz")}
    fields["light"] = draw(st.sampled_from(["SphereLight", "DistantLight", "RectLight",
                                            "DiskLight", "CylinderLight"]))
    if n:                                # a valid quad most of the time: the mesh is drawn
        counts, indices = [4], [0, 1, 2, 3]
    return GENERATED.format(counts=", ".join(map(str, counts)),
                            indices=", ".join(map(str, indices)), **fields)


@hypothesis.settings(max_examples=30, deadline=None, derandomize=True, database=None,
                     suppress_health_check=list(hypothesis.HealthCheck))
@hypothesis.given(text=malformed_stage())
def test_generated_malformed_stages_never_crash(make_engine, tmp_path_factory, text):
    from hdfx.errors import HdfxError

    folder = tmp_path_factory.mktemp("gen")
    path = folder / "g.usda"
    path.write_text(text)
    try:
        engine = make_engine(path, samples=1)
        frame = engine.render(None, width=16)
    except HdfxError as exc:
        assert "\n" not in str(exc) and str(exc)
        return
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    assert np.isfinite(frame.aovs["color"]).all()
    assert np.isfinite(frame.aovs["color"]).all() and frame.aovs["color"].shape[-1] == 4
