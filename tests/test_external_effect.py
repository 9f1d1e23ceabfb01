"""External GLSL effect files beside the emulated UsdPreviewSurface in one stage."""
from __future__ import annotations

import shutil

import numpy as np
from conftest import ROOT, SCENES

STAGE = SCENES / "effects" / "mixed_effects.usda"


def prim_pixels(engine, frame, path):
    """The colour of every pixel whose primId is ``path``."""
    ids = {v: k for k, v in engine.prim_id_map().items()}
    mask = frame.aovs["primId"][..., 0] == ids[path]
    return frame.aovs["color"][mask][:, :3]


def test_mixed_stage_uses_both_kinds_of_program(make_engine):
    engine = make_engine(STAGE)
    f = engine.render(None, width=300, aovs=("color", "primId"))
    keys = [rec.key for rec in engine.registry.programs.values()]
    external = [k for k in keys if k.fragment == "external_surface.frag.glsl"]
    preview = [k for k in keys if k.fragment == "preview_surface.frag.glsl"]
    assert len(external) == 1 and len(preview) == 2
    # The effect sees all of the scene's lights in its single pass.
    assert ("NUM_DISTANT_LIGHTS", 1) in external[0].defines
    assert ("NUM_SPHERE_LIGHTS", 1) in external[0].defines
    gooch = prim_pixels(engine, f, "/World/Gooch")
    red = prim_pixels(engine, f, "/World/Plastic")
    assert np.isfinite(gooch).all() and gooch.max() > 0.05
    # The effect's warm/cool tones: blue exceeds red on the cool side and red exceeds blue on
    # the warm side, while the emulated red plastic is red overall.
    cool = (gooch[:, 2] > gooch[:, 0]).mean()
    assert 0.1 < cool < 0.9
    assert len(red) > 50 and np.median(red[:, 0]) > 2 * np.median(red[:, 2])


def test_edit_of_the_effect_file_recompiles_and_params_do_not(make_engine, tmp_path):
    (tmp_path / "scene").mkdir()
    (tmp_path / "materials" / "effects").mkdir(parents=True)
    effect = tmp_path / "materials" / "effects" / "gooch_bands.glsl"
    shutil.copy(ROOT / "materials" / "effects" / "gooch_bands.glsl", effect)
    # The stage references ../../materials/effects/...: keep the same relative layout.
    stage_dir = tmp_path / "a" / "b"
    stage_dir.mkdir(parents=True)
    (tmp_path / "a" / "materials").mkdir()
    shutil.copytree(tmp_path / "materials" / "effects", tmp_path / "a" / "materials" / "effects")
    effect = tmp_path / "a" / "materials" / "effects" / "gooch_bands.glsl"
    stage = stage_dir / "mixed.usda"
    stage.write_text(STAGE.read_text().replace("@../../materials/", "@../../a/materials/"))
    first = make_engine(stage).render(None, width=64)
    assert first.rebuilt["programs"] >= 3
    # New parameter values: same program (values live in the parameter block).
    stage2 = stage_dir / "mixed2.usda"
    stage2.write_text(stage.read_text().replace("float inputs:bands = 4", "float inputs:bands = 2"))
    e1, e2 = make_engine(stage), make_engine(stage2)
    k1 = {r.key for r in (e1.render(None, width=32) and e1.registry.programs.values())}
    k2 = {r.key for r in (e2.render(None, width=32) and e2.registry.programs.values())}
    assert k1 == k2
    # An edited effect file is a new program key.
    effect.write_text(effect.read_text().replace("max(lum, 0.05)", "max(lum, 0.06)"))
    e3 = make_engine(stage)
    e3.render(None, width=32)
    k3 = {r.key for r in e3.registry.programs.values()}
    assert k3 != k1 and len(k3 - k1) == 1


def test_missing_effect_file_warns_and_falls_back(make_engine, tmp_path):
    stage = tmp_path / "m.usda"
    stage.write_text(STAGE.read_text().replace("@../../materials/effects/gooch_bands.glsl@",
                                               "@nowhere/effect.glsl@"))
    engine = make_engine(stage)
    f = engine.render(None, width=64)
    assert any("effect" in w and "/Looks/GoochBands" in w for w in engine.warnings)
    assert np.isfinite(f.aovs["color"]).all()
