"""Weighted blended order-independent transparency (RenderSettings.transparency = "oit",
McGuire & Bavoil 2013): intersecting translucent quads that no per-object sort can order
render the same whatever their authoring order, one layer over a background is exact
"over" compositing, two layers match the paper's weighted average written out here, MSAA
edges composite per sample, and opaque-only frames are untouched."""
from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade
from stages import mesh_quad

CAM_Z = 10.0


def paper_weight(z: float, a: float) -> float:
    """McGuire & Bavoil 2013, eq. (7), with |z| the view-space depth."""
    d = abs(z)
    return a * min(max(10.0 / (1e-5 + (d / 5.0) ** 2 + (d / 200.0) ** 6), 1e-2), 3e3)


def emitter(stage, path, points, colour, opacity):
    """A black, Fresnel-free (ior 1) quad that only emits ``colour`` at ``opacity``
    (presence: the whole response fades)."""
    mat = UsdShade.Material.Define(stage, path + "_mat")
    sh = UsdShade.Shader.Define(stage, path + "_mat/PS")
    sh.CreateIdAttr("UsdPreviewSurface")
    sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set((0, 0, 0))
    sh.CreateInput("emissiveColor", Sdf.ValueTypeNames.Color3f).Set(colour)
    sh.CreateInput("ior", Sdf.ValueTypeNames.Float).Set(1.0)
    sh.CreateInput("opacity", Sdf.ValueTypeNames.Float).Set(opacity)
    sh.CreateInput("opacityMode", Sdf.ValueTypeNames.Token).Set("presence")
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    mesh_quad(stage, path, points, mat)


def flat(z, s=1.0):
    return [(-s, -s, z), (s, -s, z), (s, s, z), (-s, s, z)]


def stage_of(tmp_path, name, quads) -> str:
    p = tmp_path / name
    stage = Usd.Stage.CreateNew(str(p))
    for q in quads:
        emitter(stage, *q)
    light = UsdLux.DistantLight.Define(stage, "/Sun")
    light.CreateIntensityAttr(1.0)
    light.CreateNormalizeAttr(True)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(30.0)
    cam.CreateVerticalApertureAttr(30.0)
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, CAM_Z))
    stage.GetRootLayer().Save()
    return str(p)


def render(make_engine, path, mode, samples=1, size=30):
    e = make_engine(path, samples=samples, color_target="f4", transparency=mode)
    f = e.render(None, camera="/cam", width=size, height=size)
    return f.aovs["color"], e


# Two quads through the origin, tilted in opposite directions about Y: they cross along
# x = 0, so on one half A is in front and on the other B. Their centres coincide, so a sort
# per object cannot order them.
TILT_A = [(-1, -1, -0.5), (1, -1, 0.5), (1, 1, 0.5), (-1, 1, -0.5)]
TILT_B = [(-1, -1, 0.5), (1, -1, -0.5), (1, 1, -0.5), (-1, 1, 0.5)]
CROSSING = [("/A", TILT_A, (1, 0, 0), 0.5), ("/B", TILT_B, (0, 0, 1), 0.5)]


def test_crossing_quads_are_order_independent(make_engine, tmp_path):
    ab = stage_of(tmp_path, "ab.usda", CROSSING)
    ba = stage_of(tmp_path, "ba.usda", CROSSING[::-1])
    oit_ab, _ = render(make_engine, ab, "oit")
    oit_ba, _ = render(make_engine, ba, "oit")
    np.testing.assert_allclose(oit_ab, oit_ba, rtol=0, atol=1e-6)
    # The sorted path cannot order them: swapping the authoring order changes its image.
    s_ab, _ = render(make_engine, ab, "sorted")
    s_ba, _ = render(make_engine, ba, "sorted")
    assert np.abs(s_ab - s_ba).max() > 0.05
    # OIT on the right half (x > 0, A in front) and the left half (B in front): the
    # weighted average of the two layers covering 1 - 0.5 * 0.5 of the pixel.
    for row, col in ((15, 22), (15, 7)):
        # Pixel centre x (the 3-unit-wide view, 30 px): depths of the two planes there.
        x = (col + 0.5) / 30 * 3.0 - 1.5
        za, zb = 0.5 * x, -0.5 * x
        wa, wb = paper_weight(CAM_Z - za, 0.5), paper_weight(CAM_Z - zb, 0.5)
        red = 0.5 * wa / (0.5 * wa + 0.5 * wb) * 0.75
        blue = 0.5 * wb / (0.5 * wa + 0.5 * wb) * 0.75
        np.testing.assert_allclose(oit_ab[row, col], [red, 0, blue, 0.75], atol=2e-4)
        # And it is near the true over composite (front layer 0.5, back 0.25).
        front_red = za > zb
        true = [0.5, 0, 0.25] if front_red else [0.25, 0, 0.5]
        assert np.abs(oit_ab[row, col, :3] - true).max() < 0.2


@pytest.mark.parametrize("opacity", [0.3, 0.005, 0.0])
def test_one_layer_over_a_background_is_exact_over(make_engine, tmp_path, opacity):
    """One layer: the weights cancel, so OIT is the premultiplied over operator exactly
    (also below OIT_MIN_ALPHA, where part of the colour takes the additive path)."""
    path = stage_of(tmp_path, f"one{opacity}.usda", [
        ("/Back", flat(-1.0, 1.0), (0, 1, 0), 1.0),
        ("/Layer", flat(0.5, 0.5), (1, 0, 0), opacity)])
    img, _ = render(make_engine, path, "oit")
    want = np.array([opacity, 1.0 - opacity, 0.0, 1.0])
    np.testing.assert_allclose(img[15, 15], want, atol=1e-4)
    np.testing.assert_allclose(img[15, 8], [0, 1, 0, 1], atol=1e-6)   # background only
    sorted_img, _ = render(make_engine, path, "sorted")
    np.testing.assert_allclose(img[15, 15], sorted_img[15, 15], atol=1e-4)


def test_two_parallel_layers_follow_the_paper_weights(make_engine, tmp_path):
    path = stage_of(tmp_path, "two.usda", [("/Near", flat(1.0), (1, 0, 0), 0.5),
                                           ("/Far", flat(0.0), (0, 0, 1), 0.5)])
    img, _ = render(make_engine, path, "oit")
    wn, wf = paper_weight(CAM_Z - 1.0, 0.5), paper_weight(CAM_Z, 0.5)
    total = 0.5 * wn + 0.5 * wf
    want = [0.5 * wn / total * 0.75, 0.0, 0.5 * wf / total * 0.75, 0.75]
    np.testing.assert_allclose(img[15, 15], want, atol=2e-4)


def test_msaa_edge_composites_per_sample(make_engine, tmp_path):
    """Under 4x MSAA a layer's edge pixel is the mean of composited and uncovered samples:
    it lies on the segment from the background to the fully covered colour."""
    # Half-size 0.55: the edge x = 0.55 halves pixel column 20 (x in [0.5, 0.6]).
    path = stage_of(tmp_path, "edge.usda", [("/Back", flat(-1.0, 1.0), (0, 1, 0), 1.0),
                                            ("/Layer", flat(0.5, 0.55), (1, 0, 0), 0.4)])
    img, e = render(make_engine, path, "oit", samples=4)
    assert e.registry.actual_samples == 4
    back, full = np.array([0, 1, 0, 1.0]), np.array([0.4, 0.6, 0, 1.0])
    np.testing.assert_allclose(img[15, 15], full, atol=1e-4)
    edge = img[15, 20]
    t = float(np.dot(edge - back, full - back) / np.dot(full - back, full - back))
    assert 0.05 < t < 0.95
    np.testing.assert_allclose(edge, back + t * (full - back), atol=1e-4)


def test_opaque_scene_is_unchanged_and_compiles_nothing_more(make_engine, tmp_path):
    path = stage_of(tmp_path, "opaque.usda", [("/Back", flat(-1.0, 1.0), (0, 1, 0), 1.0),
                                              ("/Front", flat(0.5, 0.5), (1, 0, 0), 1.0)])
    for samples in (1, 4):
        a, ea = render(make_engine, path, "sorted", samples)
        b, eb = render(make_engine, path, "oit", samples)
        assert np.array_equal(a, b)
        assert set(ea.registry.programs) == set(eb.registry.programs)
        assert "oit" not in next(iter(eb.registry._render_targets.values()))


def test_unknown_transparency_mode_is_an_error(make_engine):
    from hdfx.errors import HdfxError

    with pytest.raises(HdfxError, match="transparency"):
        make_engine(None, transparency="depth-peeling")
