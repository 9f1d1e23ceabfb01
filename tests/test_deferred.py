"""The deferred shading path (RenderSettings.shading_path, passes/deferred.py) against the
forward one it replaces for opaque and cut-out UsdPreviewSurface materials: the same pictures
within noise, the same data AOVs, edges and cut-outs keeping their coverage, translucent
surfaces composited over the deferred opaque ones, and frames the deferred path leaves to the
forward one unchanged."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import SCENES
from pxr import Gf, Usd, UsdGeom, UsdLux

from hdfx.errors import HdfxError
from hdfx.reference.metrics import Comparer
from stages import quad

# The accuracy bench's seed-vs-seed FLIP of the reference on the sample shot (no dome) is
# 0.033: two renders closer than a third of that are the same picture for every purpose the
# bench can measure. Deferred vs forward differ only in fp16/snorm16 storage of the material
# inputs and normals (measured 0.001 on the sample shot at 640x480).
FLIP_LIMIT = 0.011


def render_both(make_engine, stage, aovs=("color", "depth", "normal", "primId"), **kw):
    t = kw.pop("time", None)
    size = kw.pop("size", {"width": 320})
    out = {}
    for path in ("forward", "deferred"):
        e = make_engine(stage, shading_path=path, **kw)
        out[path] = (e, e.render(t, aovs=aovs, **size))
    return out


def edge_pixels(prim_id: np.ndarray) -> np.ndarray:
    """Pixels whose primId differs from a 4-neighbour's (or that touch the image border)."""
    p = np.pad(prim_id, 1, mode="edge")
    c = p[1:-1, 1:-1]
    e = (c != p[:-2, 1:-1]) | (c != p[2:, 1:-1]) | (c != p[1:-1, :-2]) | (c != p[1:-1, 2:])
    return e


def assert_data_aovs_match(fwd, dfr):
    edges = edge_pixels(fwd.aovs["primId"][..., 0])
    inner = ~edges
    assert (fwd.aovs["primId"][inner] == dfr.aovs["primId"][inner]).all()
    assert np.array_equal(fwd.aovs["depth"][inner], dfr.aovs["depth"][inner])
    assert np.array_equal(fwd.aovs["normal"][inner], dfr.aovs["normal"][inner])
    # Even at edges the nearest sample is the same surface's (never a blend).
    assert (fwd.aovs["primId"] != dfr.aovs["primId"]).mean() < 0.002


def programs(engine, fragment):
    return [k for k in engine.main_pass.programs_used if k.fragment == fragment]


@pytest.mark.slow
def test_sample_shot_frame_12_deferred_matches_forward(make_engine):
    got = render_both(make_engine, SCENES / "sample_shot" / "sample_shot.usda", time=12.0)
    (fe, fwd), (de, dfr) = got["forward"], got["deferred"]
    # Every opaque item of the shot went through the G-buffer, lit by one lighting program.
    assert programs(de, "gbuffer.frag.glsl") and not programs(de, "preview_surface.frag.glsl")
    assert len(programs(de, "deferred_lighting.frag.glsl")) == 1
    assert not programs(fe, "gbuffer.frag.glsl")
    flip = Comparer(fwd.aovs["color"]).errors(dfr.aovs["color"])
    assert flip.flip_mean < FLIP_LIMIT, flip
    assert np.abs(fwd.aovs["color"][..., 3] - dfr.aovs["color"][..., 3]).max() < 1e-3
    assert_data_aovs_match(fwd, dfr)


def test_effects_scene_deferred_matches_forward(make_engine):
    got = render_both(make_engine, SCENES / "effects" / "mixed_effects.usda",
                      size={"width": 160})
    (_, fwd), (de, dfr) = got["forward"], got["deferred"]
    # The external effect stays forward, drawn after the lighting pass over the same depth.
    assert programs(de, "external_surface.frag.glsl") and programs(de, "gbuffer.frag.glsl")
    flip = Comparer(fwd.aovs["color"]).errors(dfr.aovs["color"])
    assert flip.flip_mean < FLIP_LIMIT, flip
    assert_data_aovs_match(fwd, dfr)


# ---- small stages built here ---------------------------------------------------------------

def build(tmp_path, fill, name="d.usda", spot=True) -> str:
    """An orthographic view of [-1.5, 1.5]^2 lit by a distant light and (``spot``) a shadowed
    spot light, so both light loops and a shadow map are in the lighting pass."""
    p = tmp_path / name
    stage = Usd.Stage.CreateNew(str(p))
    fill(stage)
    sun = UsdLux.DistantLight.Define(stage, "/Sun")
    sun.CreateIntensityAttr(0.7)
    sun.AddRotateXYZOp().Set(Gf.Vec3f(20, -15, 0))
    if spot:
        s = UsdLux.SphereLight.Define(stage, "/Spot")
        s.CreateIntensityAttr(40.0)
        s.CreateRadiusAttr(0.1)
        s.AddTranslateOp().Set(Gf.Vec3d(0.4, 0.3, 4.0))
        shaping = UsdLux.ShapingAPI.Apply(s.GetPrim())
        shaping.CreateShapingConeAngleAttr(25.0)
        UsdLux.ShadowAPI.Apply(s.GetPrim()).CreateShadowEnableAttr(True)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(30.0)
    cam.CreateVerticalApertureAttr(30.0)
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 10))
    stage.GetRootLayer().Save()
    return str(p)


SMALL = {"camera": "/cam", "width": 96, "height": 96}


def test_edge_pixels_weight_each_surface_by_its_samples(make_engine, tmp_path):
    """A red plate over a green one, edges off the pixel grid: the edge pixels are blends of
    the two lit surfaces (one lighting trip each), weighted as forward's samples are."""
    def fill(s):
        quad(s, "/Back", -1.2, 1.2, -1.2, 1.2, 0.0, {"diffuseColor": ("Color3f", (0.1, 0.8, 0.1)),
                                                    "roughness": ("Float", 0.4)})
        quad(s, "/Front", -0.517, 0.613, -0.731, 0.389, 0.5,
             {"diffuseColor": ("Color3f", (0.9, 0.1, 0.1)), "roughness": ("Float", 0.3),
              "metallic": ("Float", 0.5)})
    got = render_both(make_engine, build(tmp_path, fill), size=SMALL, samples=4,
                      color_target="f4")
    fwd, dfr = got["forward"][1].aovs, got["deferred"][1].aovs
    c_f, c_d = fwd["color"], dfr["color"]
    edges = edge_pixels(fwd["primId"][..., 0])
    red_f, green_f = c_f[..., 0], c_f[..., 1]
    # Forward's edge pixels hold both surfaces: neither pure red nor pure green.
    mixed = edges & (red_f > 0.02) & (green_f > 0.02) & (c_f[..., 3] > 0.99)
    assert mixed.sum() > 20
    # The lit plates differ by far more than the tolerance, and the deferred blend matches.
    assert np.abs(c_f - c_d)[..., :3].max() < 2e-3 * max(1.0, float(c_f[..., :3].max()))
    assert np.abs(c_f[..., 3] - c_d[..., 3]).max() < 1e-6
    # The plates' own shading varies (the spot's falloff and shadow edge run across them).
    assert np.ptp(c_f[..., 0][fwd["primId"][..., 0] == fwd["primId"][48, 48, 0]]) > 0.05


def test_cutout_edges_keep_their_coverage(make_engine, tmp_path):
    """A cut-out ramp under 4x MSAA: the deferred frame keeps alpha-to-coverage's fractional
    edge and the lit colour over it."""
    def fill(s):
        quad(s, "/Ramp", -1.0, 1.0, -1.0, 1.0, 0.0, {"opacityThreshold": ("Float", 0.508),
                                                    "diffuseColor": ("Color3f", (0.7, 0.6, 0.2))},
             ramp=True)
    got = render_both(make_engine, build(tmp_path, fill), size={"camera": "/cam", "width": 90,
                                                                 "height": 90},
                      samples=4, color_target="f4")
    (fe, fwd), (de, dfr) = got["forward"], got["deferred"]
    key = programs(de, "gbuffer.frag.glsl")[0]
    assert ("ALPHA_TO_COVERAGE", True) in key.defines
    a_f, a_d = fwd.aovs["color"][..., 3], dfr.aovs["color"][..., 3]
    fractional = (a_d > 0.05) & (a_d < 0.95)
    assert fractional[15:75, 43:47].any() and not fractional[15:75, 50:75].any()
    assert np.array_equal(a_f, a_d)
    d = np.abs(fwd.aovs["color"][..., :3] - dfr.aovs["color"][..., :3])
    assert d.max() < 2e-3 and fwd.aovs["color"][15:75, 50:75, :3].min() > 3e-3


def test_translucent_composites_over_deferred_opaque(make_engine, tmp_path):
    """A translucent emitter (forward, sorted) over a lit opaque plate (deferred): the same
    'over' as forward's, and the layer does show."""
    def fill(s, glass=True):
        quad(s, "/Plate", -1.2, 1.2, -1.2, 1.2, 0.0, {"diffuseColor": ("Color3f", (0.8, 0.8, 0.8))})
        if glass:
            quad(s, "/Glass", -0.6, 0.7, -0.6, 0.7, 1.0,
                 {"emissiveColor": ("Color3f", (0, 0, 1)), "diffuseColor": ("Color3f", (0, 0, 0)),
                  "ior": ("Float", 1.0), "opacity": ("Float", 0.4),
                  "opacityMode": ("Token", "presence")})
    for mode in ("sorted", "oit"):
        got = render_both(make_engine, build(tmp_path, fill, name=f"t_{mode}.usda"), size=SMALL,
                          samples=4, color_target="f4", transparency=mode)
        fwd, dfr = got["forward"][1].aovs["color"], got["deferred"][1].aovs["color"]
        assert np.abs(fwd - dfr).max() < 2e-3, mode
        plain = make_engine(build(tmp_path, lambda s: fill(s, False), name=f"p_{mode}.usda"),
                            shading_path="deferred", samples=4,
                            color_target="f4").render(None, **SMALL).aovs["color"]
        centre = (slice(40, 56), slice(40, 56))
        # The glass shows (0.4 of its blue emitter), the plate outside it is untouched.
        assert (dfr[centre][..., 2] > plain[centre][..., 2] + 0.3).all()
        assert np.abs(dfr[:, :12] - plain[:, :12]).max() < 1e-5 and plain[:, :12].max() > 0.01


def test_frames_left_to_the_forward_path_are_unchanged(make_engine, tmp_path):
    """--shading unlit and a frame with only translucent items: bit-identical either way, no
    G-buffer program."""
    def fill(s):
        quad(s, "/Plate", -1.2, 1.2, -1.2, 1.2, 0.0, {"diffuseColor": ("Color3f", (0.5, 0.3, 0.2))})
    path = build(tmp_path, fill)
    got = render_both(make_engine, path, size=SMALL, shading="unlit")
    assert np.array_equal(got["forward"][1].aovs["color"], got["deferred"][1].aovs["color"])
    assert not programs(got["deferred"][0], "gbuffer.frag.glsl")

    def glass(s):
        quad(s, "/Glass", -0.6, 0.7, -0.6, 0.7, 1.0, {"diffuseColor": ("Color3f", (0.2, 0.4, 0.9)),
                                                    "opacity": ("Float", 0.5)})
    got = render_both(make_engine, build(tmp_path, glass, name="g.usda"), size=SMALL)
    (de, dfr), (_, fwd) = got["deferred"], got["forward"]
    assert not programs(de, "gbuffer.frag.glsl") and programs(de, "preview_surface.frag.glsl")
    assert np.array_equal(fwd.aovs["color"], dfr.aovs["color"])
    assert fwd.aovs["color"][..., 3].max() > 0.4


def test_one_lighting_program_for_many_materials(make_engine, tmp_path):
    """Materials of different features share the lighting pass: one lighting program per
    light configuration, clearcoat compiled in when a material has it."""
    def fill(s):
        quad(s, "/A", -1.2, 0.0, -1.2, 1.2, 0.0, {"diffuseColor": ("Color3f", (0.5, 0.3, 0.2))})
        quad(s, "/B", 0.0, 1.2, -1.2, 1.2, 0.0, {"diffuseColor": ("Color3f", (0.2, 0.3, 0.5)),
                                                "clearcoat": ("Float", 1.0),
                                                "emissiveColor": ("Color3f", (0.1, 0.0, 0.0))})
    got = render_both(make_engine, build(tmp_path, fill), size=SMALL)
    de = got["deferred"][0]
    assert len(programs(de, "gbuffer.frag.glsl")) == 2
    (light,) = programs(de, "deferred_lighting.frag.glsl")
    assert ("HAS_CLEARCOAT", True) in light.defines
    assert "LIGHT_LOOPS" in dict(light.defines)
    flip = Comparer(got["forward"][1].aovs["color"]).errors(got["deferred"][1].aovs["color"])
    assert flip.flip_mean < FLIP_LIMIT


def test_bad_shading_path_is_a_clear_error(make_engine):
    with pytest.raises(HdfxError, match="shading_path must be one of deferred, forward"):
        make_engine(None, shading_path="tiled")
