"""The hard-case corpus (usd_scenes/hard_cases, issue 17) on the GL path at every
``--quality`` preset and on the reference renderer.

One test per case and renderer: every AOV finite, the colour within [0, half max] as the
EXR stores it, and the case's own property from cases.json (a closed form, a bound,
equality to a twin stage, continuity across frames, or GL against the reference within
the preset's FLIP budget). The checks themselves live in ``hdfx.bench_hardcases`` so that
``hdfx bench hardcases`` prints exactly what these tests assert; a failure names the case,
the renderer and the property. Cases marked ``slow`` in the corpus (the 1M-triangle mesh)
and the ``preview`` preset (between draft and final: final's shadow filter and programs at
1x MSAA) run under ``-m slow``; ``hdfx bench hardcases`` runs everything. Known findings that need a larger change elsewhere are
``xfail(strict=True)`` with their reason (README of the corpus, "Findings").
"""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from pxr import Tf, Usd

from conftest import SCENES, run_cli
from hdfx.bench_hardcases import RENDERERS, CorpusRunner, load_cases

CORPUS = SCENES / "hard_cases"
CASES = load_cases(CORPUS)

pytest.importorskip("embreex")
pytest.importorskip("flip_evaluator")

# (case, renderer or "*") -> why it fails today; strict, so a fix makes the test fail until
# the entry is removed.
_ZERO_SIZE = ("a zero-size rect/disk/cylinder light with normalize emits nothing on both "
              "renderers (passes/lighting.py: L / area if area > 0 else 0; the reference "
              "drops it), not the limit of the shrinking light - a point emitter of the same "
              "power with the emitter's cosine lobe; needs a point path for area lights in "
              "shaders/lights.glsl and passes/lighting.py (branch lights) and in "
              "reference/emitters.py")
KNOWN: dict[tuple[str, str], str] = {
    ("zero_size_rect", "*"): _ZERO_SIZE,
    ("zero_size_disk", "*"): _ZERO_SIZE,
    ("zero_size_cylinder", "*"): _ZERO_SIZE,
    ("far_origin_1e7", "*"): (
        "1e7 from the origin (fp32 ulp 1.0) the image is destroyed: mean relative "
        "difference 0.99 (draft/preview), 0.76 (final), 0.39 (reference, Embree is fp32) "
        "against the scene at the origin; needs camera-relative rendering (model, light and "
        "shadow matrices offset by the camera position in float64 before the fp32 upload) "
        "across passes/main_pass.py, passes/lighting.py and passes/shadow_pass.py "
        "(branches lights, domecut) and an origin-shifted flatten in reference/scene.py"),
}

# Every hard case of shared/NUMERICS.md and of issue 17's list -> the corpus cases holding it.
COVERAGE = {
    "white furnace, roughness 0..1 sweep": ["furnace_metal", "furnace_dielectric"],
    "dielectric furnace": ["furnace_dielectric"],
    "specular workflow specularColor 0 and 1": ["furnace_specular_workflow"],
    "mirror configuration, roughness 0..0.05": ["mirror_peak"],
    "view and light at 89-90 deg grazing": ["grazing_light", "grazing_view"],
    "normal map forcing NoV < 0": ["normal_map_backfacing"],
    "zero-area / collinear UV triangles with a normal map": ["zero_area_uvs", "collinear_uvs"],
    "normal texels (0.5,0.5,0.5), (0,0,0), NaN": ["normal_texel_half", "normal_texel_zero",
                                                   "normal_texel_nan"],
    "zero-length, unnormalized, NaN authored normals; negative-scale mesh": [
        "normals_zero", "normals_unnormalized", "normals_nan", "negative_scale"],
    "point light 1e-6 above a plane": ["point_light_1e-6"],
    "sphere light touching, intersecting, enclosing": ["sphere_light_through_plate"],
    "sphere light elevation sweep vs the analytic form factor": ["sphere_light_elevation"],
    "rect light straddling the horizon": ["rect_light_horizon"],
    "zero-size rect/disk/cylinder, normalize on/off": ["zero_size_rect", "zero_size_disk",
                                                        "zero_size_cylinder"],
    "distant light angle 0 and 0.53 deg at roughness 0": ["distant_angle_mirror"],
    "intensity 1e6, a 1e5 sun texel in the dome": ["intensity_1e6", "dome_sun_texel"],
    "intensity 1e-6": ["intensity_1e-6"],
    "lat-long seam and poles on a mirror ball": ["latlong_mirror_ball",
                                                 "latlong_pole_mirror_ball"],
    "prefilter sample count sweep": ["prefilter_sweep"],
    "shadow acne at grazing light, bias sweep": ["shadow_grazing"],
    "shadow resolution sweep": ["shadow_resolution_sweep"],
    "spot near 1e-4 / far 1e4": ["spot_near_1e-4", "spot_far_1e4"],
    "object 1e7 from the origin": ["far_origin_1e7"],
    "MSAA edge of a 1e4-nit emitter over black": ["emitter_edge"],
    "ior in {-1, 0, 1, 1.0001, 1.5, 100}": ["ior_extremes"],
    "opacity 0, 1e-6, at the threshold edge": ["opacity_0", "opacity_1e-6",
                                               "opacity_threshold_edge"],
    "clearcoat 1 with clearcoatRoughness 0 over roughness 0": ["furnace_clearcoat",
                                                               "clearcoat_mirror"],
    "grazing checkerboard mip sweep": ["texture_grazing", "texture_minified"],
    "NaN/Inf authored attributes": ["nan_attributes"],
    # issue 17
    "geometry 1e5 and 1e7 from the origin": ["far_origin_1e5", "far_origin_1e7"],
    "metersPerUnit 0.001 and 1000": ["meters_per_unit_0.001", "meters_per_unit_1000"],
    "clipping 1e-4..1e6, surfaces 1e-3 apart at 1e3": ["clip_range_coplanar"],
    "sub-pixel and long thin triangles, T-junctions, big mesh at 64 px": [
        "subpixel_triangles", "thin_triangles", "t_junctions", "big_mesh_64px",
        "big_mesh_1m_64px"],
    "grazing / minified textures, UDIM seams, lat-long poles": [
        "texture_grazing", "texture_minified", "udim_seams", "latlong_pole_mirror_ball"],
    "shadows: light 1e4 and 1e-3 away, casters touching, light moving": [
        "spot_far_1e4", "sphere_near_1e-3", "shadow_contact", "shadow_moving_light"],
    "animated: intensity 0->1e6->0, roughness 0->1, scale through 0": [
        "anim_intensity", "anim_roughness", "anim_scale_through_zero"],
}


def _params():
    out = []
    for case in CASES:
        for renderer in RENDERERS:
            # preview shares final's shadow filter and programs (1x MSAA, screen-sized
            # textures, a coarser dome): slow, to keep the default run near two minutes.
            marks = [pytest.mark.slow] if case["slow"] or renderer == "preview" else []
            why = KNOWN.get((case["name"], renderer)) or KNOWN.get((case["name"], "*"))
            if why:
                marks.append(pytest.mark.xfail(strict=True, reason=why))
            out.append(pytest.param(case, renderer, marks=marks,
                                    id=f"{case['name']}-{renderer}"))
    return out


@pytest.fixture(scope="module")
def runner(gl):
    r = CorpusRunner(CORPUS, gl=gl)
    yield r
    r.close()


@pytest.mark.parametrize("case,renderer", _params())
def test_hard_case(runner, case, renderer):
    rows = runner.run(case, renderer)
    assert {r.property for r in rows} >= {"every AOV finite", "EXR colour in [0, half max]"}
    assert len(rows) > 2 or renderer == "reference", f"{case['name']}: no property checked"
    failed = [r for r in rows if not r.passed]
    assert not failed, "\n".join([r.message() for r in failed]
                                 + [f"case property: {case['property']}"])


def test_corpus_covers_every_listed_case():
    names = {c["name"] for c in CASES}
    missing = {k: [n for n in v if n not in names] for k, v in COVERAGE.items()}
    assert not any(missing.values()), missing
    # Every stage the cases name exists, and every case checks something of its own.
    for c in CASES:
        assert (CORPUS / c["stage"]).is_file(), c["name"]
        for check in c["checks"]:
            if "twin" in check:
                assert (CORPUS / check["twin"]).is_file(), (c["name"], check["twin"])
        assert c["checks"], c["name"]


def test_bench_hardcases_prints_the_table(tmp_path):
    out = tmp_path / "hard.json"
    r = run_cli("bench", "hardcases", "--cases", "normal_texel_half", "intensity_1e6",
                "--renderers", "draft", "--json", str(out))
    assert r.returncode == 0, r.stderr
    assert "| case | renderer | property | measured | bound | pass |" in r.stdout
    data = json.loads(out.read_text())
    rows = data["rows"]
    assert {row["case"] for row in rows} == {"normal_texel_half", "intensity_1e6"}
    assert all(row["renderer"] == "draft" for row in rows)
    closed = [row for row in rows if row["case"] == "normal_texel_half"
              and row["property"].startswith("closed form")]
    assert len(closed) == 1 and closed[0]["passed"] and closed[0]["measured"] < 3e-3
    peak = [row for row in rows if row["case"] == "intensity_1e6"
            and row["property"] == "bound max"]
    assert peak and 6e4 <= peak[0]["measured"] <= 65504
    assert data["passed"] == sum(bool(row["passed"]) for row in rows)
    assert np.isfinite([row["measured"] for row in rows]).all()


def test_stages_open_cleanly():
    stages = sorted(CORPUS.glob("*.usda"))
    assert len(stages) >= len(CASES)
    for path in stages:
        mark = Tf.Error.Mark()
        stage = Usd.Stage.Open(str(path))
        assert stage is not None and mark.IsClean(), path.name
        assert not stage.GetCompositionErrors(), path.name


def test_build_reproduces_the_committed_corpus(tmp_path):
    subprocess.run([sys.executable, str(CORPUS / "build.py"), "--out", str(tmp_path)],
                   check=True, capture_output=True, timeout=300)
    built = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    assert len(built) > len(CASES)
    for rel in built:
        assert (CORPUS / rel).read_bytes() == (tmp_path / rel).read_bytes(), f"{rel} differs"
    committed = {p.relative_to(CORPUS) for p in CORPUS.rglob("*") if p.is_file()
                 and p.suffix in (".usda", ".png", ".exr", ".json")
                 and p.name != "spot_far_1e4_fix.png"}
    assert committed == set(built)
