"""RenderSettings.supersample: N x N texels a pixel, box-filtered into it by the resolve pass
(passes/resolve_pass.py), the reference renderer's pixel filter.

Checked against a closed form (a triangle's exact coverage of each pixel, from the pinhole
projection of its corners, integrated at 32 x 32 points a pixel), for the data AOVs (never a
blend of two surfaces), against the reference renderer on the per-light stages of
test_reference_vs_gl.py, and for bad values."""
from __future__ import annotations

import numpy as np
import pytest

pxr = pytest.importorskip("pxr")

from hdfx.engine import Engine, RenderSettings  # noqa: E402
from hdfx.errors import HdfxError  # noqa: E402
from stages import camera, quad  # noqa: E402

N = 40                           # image side
CAM_Z = 6.0
SCALE = 35.0 / 12.0              # focal length / half the aperture (tests/stages.py camera)
# A thin slanted triangle: three edges at slopes no pixel grid lines up with.
TRIANGLE = [(-1.13, -0.87, 0.0), (1.21, -0.31, 0.0), (-0.29, 1.17, 0.0)]


def _triangle_stage(tmp_path) -> str:
    from pxr import Sdf, Usd, UsdGeom, UsdShade

    path = tmp_path / "triangle.usda"
    st = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(st, "Y")
    st.GetRootLayer().ImportFromString("#usda 1.0\n" + camera(CAM_Z))
    m = UsdGeom.Mesh.Define(st, "/Tri")
    m.CreatePointsAttr(TRIANGLE)
    m.CreateFaceVertexCountsAttr([3])
    m.CreateFaceVertexIndicesAttr([0, 1, 2])
    m.CreateSubdivisionSchemeAttr("none")
    m.CreateDoubleSidedAttr(True)
    mat = UsdShade.Material.Define(st, "/M")
    sh = UsdShade.Shader.Define(st, "/M/S")
    sh.CreateIdAttr("UsdPreviewSurface")
    sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set((1.0, 1.0, 1.0))
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(m.GetPrim()).Bind(mat)
    st.Save()
    return str(path)


def _coverage(n: int = N, sub: int = 32) -> np.ndarray:
    """Each pixel's exact covered fraction (row 0 at the top), integrated at sub x sub points."""
    p = np.array(TRIANGLE)
    # Pinhole: NDC = SCALE * xy / distance; pixel = (NDC + 1) / 2 * n, y downwards.
    px = (SCALE * p[:, 0] / (CAM_Z - p[:, 2]) + 1.0) * 0.5 * n
    py = (1.0 - SCALE * p[:, 1] / (CAM_Z - p[:, 2])) * 0.5 * n
    t = (np.arange(n * sub) + 0.5) / sub
    x, y = np.meshgrid(t, t)
    inside = np.ones_like(x, dtype=bool)
    sign = np.sign((px[1] - px[0]) * (py[2] - py[0]) - (py[1] - py[0]) * (px[2] - px[0]))
    for i in range(3):
        j = (i + 1) % 3
        e = (px[j] - px[i]) * (y - py[i]) - (py[j] - py[i]) * (x - px[i])
        inside &= sign * e >= 0
    return inside.reshape(n, sub, n, sub).mean(axis=(1, 3))


def _render(path, aovs=("color",), **kw):
    eng = Engine(settings=RenderSettings(shading="unlit", headlight=False, **kw))
    try:
        eng.open(path)
        return eng.render(None, camera="/main_cam", width=N, height=N, aovs=aovs)
    finally:
        eng.close()


def test_supersampled_coverage_converges_to_the_exact_box_filter(tmp_path):
    path = _triangle_stage(tmp_path)
    exact = _coverage()
    edge = (exact > 0.0) & (exact < 1.0)
    assert edge.sum() > 60                      # the triangle's edges cross many pixels
    errors = {}
    for ss, samples in ((1, 1), (2, 1), (3, 1), (4, 1), (1, 4), (2, 4)):
        f = _render(path, supersample=ss, samples=samples)
        got = f.aovs["color"]
        assert got.shape == (N, N, 4)           # the frame's size, not the targets'
        assert np.allclose(got[..., 0], got[..., 3], atol=1e-3)     # white, premultiplied
        assert np.allclose(got[exact == 1.0, 3], 1.0, atol=1e-3)    # interior: covered
        assert np.allclose(got[exact == 0.0, 3], 0.0, atol=1e-3)    # outside: empty
        errors[(ss, samples)] = float(np.abs(got[..., 3] - exact)[edge].mean())
    # 1 sample a pixel: coverage 0 or 1 (0.18 here); N x N samples a pixel:
    # the error of an N^2-point quadrature of a straight edge (about 1 / (4 N)).
    assert errors[(1, 1)] > 0.12, errors
    assert errors[(1, 1)] > errors[(2, 1)] > errors[(3, 1)] > errors[(4, 1)], errors
    assert errors[(4, 1)] < 0.07, errors
    assert errors[(2, 4)] < errors[(1, 4)], errors      # on top of MSAA too
    assert errors[(2, 4)] < 0.06, errors


def test_data_aovs_take_one_surface_never_a_blend(tmp_path):
    """Two quads at depths 0 and -2 overlapping: at supersample 3 with MSAA the depth AOV
    holds one of the two camera distances (or nothing) in every pixel, primId one of the two
    prims, normals unit length."""
    from pxr import Usd, UsdGeom

    path = tmp_path / "two.usda"
    st = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(st, "Y")
    st.GetRootLayer().ImportFromString("#usda 1.0\n" + camera(CAM_Z))
    lit = {"diffuseColor": ("Color3f", (0.5, 0.5, 0.5))}
    quad(st, "/Near", -1.03, 0.37, -0.91, 0.53, 0.0, lit)
    quad(st, "/Far", -0.21, 1.9, -0.37, 1.9, -2.0, lit)
    st.Save()
    f = _render(str(path), aovs=("color", "depth", "normal", "primId"), supersample=3,
                samples=4)
    depth, prim, normal = f.aovs["depth"][..., 0], f.aovs["primId"][..., 0], f.aovs["normal"]
    assert depth.shape == (N, N) and prim.shape == (N, N)
    hit = prim >= 0
    assert len(set(prim[hit].tolist())) == 2
    assert hit.sum() > 300
    # The planes lie 6 and 8 from the camera (view depth; along a pixel's ray at most 12 %
    # more inside this field of view): a blend of the two would fall between.
    near = (depth > 5.9) & (depth < 6.9)
    far = (depth > 7.9) & (depth < 9.1)
    assert (near | far)[hit].all(), np.unique(np.round(depth[hit & ~(near | far)], 2))[:10]
    assert near.sum() > 100 and far.sum() > 100
    assert np.allclose(np.linalg.norm(normal[hit], axis=-1), 1.0, atol=2e-3)
    # Each surface keeps its own depth: one prim id a depth class.
    assert len(set(prim[near].tolist())) == 1 and len(set(prim[far].tolist())) == 1
    assert set(prim[near].tolist()) != set(prim[far].tolist())


@pytest.mark.parametrize("value", [0, 5, 2.5, True, "2"])
def test_bad_supersample_values_are_refused_with_the_flag_named(value):
    with pytest.raises(HdfxError, match="--supersample"):
        Engine(settings=RenderSettings(supersample=value))


def test_targets_past_the_driver_limit_are_refused(tmp_path):
    path = _triangle_stage(tmp_path)
    eng = Engine(settings=RenderSettings(supersample=4, samples=1, shading="unlit"))
    try:
        eng.open(path)
        limit = eng.gl.ctx.info["GL_MAX_TEXTURE_SIZE"]
        side = limit // 4 + 8
        with pytest.raises(HdfxError, match="supersample 4"):
            eng.render(None, camera="/main_cam", width=side, height=8)
    finally:
        eng.close()


@pytest.mark.parametrize("light,textured", [("spot", False), ("sphere", True)])
def test_supersampling_brings_gl_closer_to_the_reference(tmp_path, light, textured):
    """The per-light stages of test_reference_vs_gl (plane + ball; the textured one with a
    checker and a normal map): 3 x 3 supersampling without MSAA is closer to the reference
    than 4x MSAA alone, in mean FLIP and relative MSE."""
    from hdfx.reference.metrics import Comparer
    from test_reference_vs_gl import H, W, _reference, _stage

    path = _stage(tmp_path, light, textured)
    reference, floor = _reference(path)
    assert reference[..., :3].mean() > 0.02
    comparer = Comparer(reference)
    errs = {}
    for ss, samples in ((1, 4), (3, 1)):
        eng = Engine(settings=RenderSettings(supersample=ss, samples=samples))
        try:
            eng.open(path)
            img = eng.render(None, width=W, height=H).aovs["color"]
        finally:
            eng.close()
        errs[ss] = comparer.errors(img)
    assert errs[3].flip_mean < errs[1].flip_mean, (errs, floor)
    assert errs[3].rel_mse < errs[1].rel_mse, (errs, floor)


def test_flags_reach_the_settings_and_win_over_the_preset():
    """--supersample, --domeVolumeCells and --domeVolumeDirections set RenderSettings; with
    --quality final explicit flags win over the preset's values."""
    from hdfx.cli import build_parser
    from hdfx.farm.session import _engine_settings
    from hdfx.quality import PRESETS

    def settings(*flags):
        argv = ["render", "s.usda", "o.png", *flags]
        args = build_parser().parse_args(argv)
        args.argv = argv
        return _engine_settings(args, ("default",))

    assert settings().supersample == 1
    final = settings("--quality", "final")
    assert (final.supersample, final.samples) == (PRESETS["final"]["supersample"], 1)
    assert final.dome_volume_cells == PRESETS["final"]["dome_volume_cells"]
    s = settings("--quality", "final", "--supersample", "2", "--domeVolumeCells", "8192",
                 "--domeVolumeDirections", "32")
    assert (s.supersample, s.dome_volume_cells, s.dome_volume_directions) == (2, 8192, 32)


@pytest.mark.parametrize("flags,message", [
    (["--supersample", "9"], "--supersample"),
    (["--domeVolumeCells", "10"], "--domeVolumeCells"),
    (["--domeVolumeDirections", "4096"], "--domeVolumeDirections")])
def test_bad_flag_values_exit_with_the_flag_named(tmp_path, capsys, flags, message):
    from hdfx.cli import main

    path = _triangle_stage(tmp_path)
    rc = main(["render", path, str(tmp_path / "o.png"), "--camera", "/main_cam", *flags])
    err = capsys.readouterr().err
    assert rc != 0 and message in err and "Traceback" not in err, err
    assert not (tmp_path / "o.png").exists()
