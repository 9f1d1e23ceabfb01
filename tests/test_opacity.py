"""Opacity classes: masked cut-outs (alpha-to-coverage under MSAA), translucent surfaces
sorted back to front, and opacityMode transparent vs presence."""
from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdLux

import stages


def quad(stage, path, z, inputs, opacity_ramp=False, size=1.0):
    """A centred square of half-size ``size`` (stages.quad)."""
    return stages.quad(stage, path, -size, size, -size, size, z, inputs, opacity_ramp)


def build(tmp_path, fill, name="o.usda") -> str:
    p = tmp_path / name
    stage = Usd.Stage.CreateNew(str(p))
    fill(stage)
    light = UsdLux.DistantLight.Define(stage, "/Sun")
    light.CreateIntensityAttr(1.0)
    light.CreateNormalizeAttr(True)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(30.0)
    cam.CreateVerticalApertureAttr(30.0)
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 10))
    stage.GetRootLayer().Save()
    return str(p)


def test_masked_constant_opacity(make_engine, tmp_path):
    path = build(tmp_path, lambda s: (
        quad(s, "/Cut", 0, {"opacity": ("Float", 0.3), "opacityThreshold": ("Float", 0.5)},
             size=0.5),
        quad(s, "/Kept", 1, {"opacity": ("Float", 0.7), "opacityThreshold": ("Float", 0.5)},
             size=0.25)))
    f = make_engine(path, samples=1).render(None, camera="/cam", width=60, height=60)
    a = f.aovs["color"][..., 3]
    assert set(np.unique(a)) <= {0.0, 1.0}        # masked: never partially transparent
    # /Kept covers [-0.25, 0.25] of the 3-unit view: 10 x 10 px, fully opaque; /Cut vanishes.
    assert (a == 1).sum() == 100


def test_masked_ramp_antialiased_with_alpha_to_coverage(make_engine, tmp_path):
    # Threshold 0.508: the cut runs through the centre of pixel column 45, so that pixel's
    # coverage is fractional (at exactly 0.5 the centres straddle it at 0 and 1).
    path = build(tmp_path, lambda s: quad(s, "/Ramp", 0, {"opacityThreshold": ("Float", 0.508)},
                                          opacity_ramp=True))
    hard = make_engine(path, samples=1).render(None, camera="/cam", width=90, height=90)
    soft = make_engine(path, samples=4).render(None, camera="/cam", width=90, height=90)
    a1, a4 = hard.aovs["color"][..., 3], soft.aovs["color"][..., 3]
    # Opacity runs 0 -> 1 across x in [-1, 1]: the cut is at x = 0, the image centre.
    row = a1[45]
    assert row[:44].max() == 0 and row[47:75].min() == 1
    assert set(np.unique(a1)) <= {0.0, 1.0}
    fractional = (a4 > 0.05) & (a4 < 0.95)
    assert fractional[15:75, 43:47].any()          # the edge column gets partial coverage
    assert not fractional[15:75, 50:75].any()      # the inside stays solid


def test_translucent_sorted_back_to_front(make_engine, tmp_path):
    """Two translucent emitters over black: the composite must be the 'over' of the near one
    on the far one, whatever order the prims are authored in."""
    def fill(stage):
        quad(stage, "/Near", 1.0, {"emissiveColor": ("Color3f", (1, 0, 0)),
                                   "diffuseColor": ("Color3f", (0, 0, 0)), "ior": ("Float", 1.0),
                                   "opacity": ("Float", 0.5), "opacityMode": ("Token", "presence")})
        quad(stage, "/Far", 0.0, {"emissiveColor": ("Color3f", (0, 0, 1)),
                                  "diffuseColor": ("Color3f", (0, 0, 0)), "ior": ("Float", 1.0),
                                  "opacity": ("Float", 0.5), "opacityMode": ("Token", "presence")})
    path = build(tmp_path, fill)
    f = make_engine(path, samples=1, color_target="f4").render(None, camera="/cam", width=30,
                                                                height=30)
    c = f.aovs["color"][15, 15]
    # Near over far, premultiplied: red 0.5*1, blue 0.5*(1-0.5)*1, alpha 0.75.
    assert c[3] == pytest.approx(0.75, abs=1e-3)
    assert c[0] == pytest.approx(0.5, abs=5e-3)
    assert c[2] == pytest.approx(0.25, abs=5e-3)


def test_opacity_mode_transparent_keeps_specular(make_engine, tmp_path):
    def fill(stage, mode):
        quad(stage, "/Glass", 0, {"opacity": ("Float", 0.0), "roughness": ("Float", 0.3),
                                  "diffuseColor": ("Color3f", (1, 1, 1)),
                                  "opacityMode": ("Token", mode)})
    results = {}
    for mode in ("transparent", "presence"):
        path = build(tmp_path, lambda s, m=mode: fill(s, m), name=f"{mode}.usda")
        # The distant light shines along -Z onto the plate: the mirror direction is the view.
        f = make_engine(path, samples=1, color_target="f4").render(None, camera="/cam",
                                                                    width=20, height=20)
        results[mode] = f.aovs["color"][10, 10]
    assert results["presence"][:3].max() == 0 and results["presence"][3] == 0
    assert results["transparent"][3] == 0
    assert results["transparent"][:3].min() > 0.01        # glass still reflects the light
