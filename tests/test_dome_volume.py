"""The dome's occlusion traced into a world-space grid (RenderSettings.dome_occlusion =
"volume", passes/dome_volume.py): a closed form (the form factor of a square roof over a
floor point), the reference renderer (a ball and a wall under a textureless dome: closer than
the shadow-map occlusion and within a budget), and the incremental update (moving one item
retraces only the rays near it, and gives the same grid as tracing everything again)."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("embreex")

from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade  # noqa: E402

from hdfx.engine import Engine, RenderSettings  # noqa: E402


def _material(st, path, color=(0.8, 0.8, 0.8)):
    mat = UsdShade.Material.Define(st, path)
    sh = UsdShade.Shader.Define(st, path + "/S")
    sh.CreateIdAttr("UsdPreviewSurface")
    sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(color)
    sh.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(1.0)
    sh.CreateInput("useSpecularWorkflow", Sdf.ValueTypeNames.Int).Set(1)
    sh.CreateInput("specularColor", Sdf.ValueTypeNames.Color3f).Set((0.0, 0.0, 0.0))
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    return mat


def _quad(st, path, pts, mat, double_sided=True):
    m = UsdGeom.Mesh.Define(st, path)
    m.GetPointsAttr().Set(pts)
    m.GetFaceVertexCountsAttr().Set([4])
    m.GetFaceVertexIndicesAttr().Set([0, 1, 2, 3])
    m.CreateDoubleSidedAttr(double_sided)
    UsdShade.MaterialBindingAPI.Apply(m.GetPrim()).Bind(mat)
    return m


def _roof_stage(tmp_path, a: float, h: float) -> str:
    """A white floor (y = 0, 20 m wide), a square roof of half-size ``a`` at height ``h``
    (facing down), a uniform dome, a camera between them looking straight down."""
    path = str(tmp_path / "roof.usda")
    st = Usd.Stage.CreateNew(path)
    UsdGeom.SetStageUpAxis(st, "Y")
    mat = _material(st, "/Looks/White")
    _quad(st, "/World/floor", [(-10, 0, -10), (-10, 0, 10), (10, 0, 10), (10, 0, -10)], mat,
          False)
    _quad(st, "/World/roof", [(-a, h, -a), (a, h, -a), (a, h, a), (-a, h, a)], mat, False)
    cam = UsdGeom.Camera.Define(st, "/cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0.5 * h, 0))
    cam.AddRotateXOp().Set(-90)
    cam.CreateFocalLengthAttr(50)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.01, 100.0))
    dome = UsdLux.DomeLight.Define(st, "/Dome")
    dome.CreateIntensityAttr(1.0)
    st.SetStartTimeCode(1)
    st.SetEndTimeCode(1)
    st.Save()
    return path


def _centre(settings, path) -> float:
    eng = Engine(settings=settings)
    try:
        eng.open(path)
        img = eng.render(1.0, camera="/cam", width=32, height=32).aovs["color"]
    finally:
        eng.close()
    return float(np.mean(img[14:18, 14:18, :3]))


def _corner_form_factor(x: float, y: float) -> float:
    """Point at a corner under a parallel rectangle x by y (in units of its height)."""
    a, b = 1.0 / math.sqrt(1 + x * x), 1.0 / math.sqrt(1 + y * y)
    return (x * a * math.atan(y * a) + y * b * math.atan(x * b)) / (2 * math.pi)


def test_roof_occlusion_matches_the_form_factor(tmp_path):
    a, h = 1.0, 1.0
    path = _roof_stage(tmp_path, a, h)
    base = RenderSettings(samples=1)
    open_ = _centre(replace(base, dome_occlusion="none"), path)
    vol = _centre(replace(base, dome_occlusion="volume", dome_volume_directions=128,
                          dome_volume_cells=65536), path)
    # The shader reads the grid half a cell above the floor; the points lying on the floor
    # are invalid (their rays leave through its back), so the value read is the
    # visibility between half a cell and a cell above it (passes/dome_volume.py).
    from hdfx.passes.dome_volume import grid_for

    cell = grid_for(np.array([[-10, 0, -10], [10, h, 10]]), 65536)[1]
    lo = 1.0 - 4.0 * _corner_form_factor(a / (h - cell), a / (h - cell))
    hi = 1.0 - 4.0 * _corner_form_factor(a / (h - 0.5 * cell), a / (h - 0.5 * cell))
    assert 0.25 < lo < hi < 0.5 and open_ > 0.0
    assert lo - 0.03 <= vol / open_ <= hi + 0.03


def _ball_wall_stage(tmp_path) -> str:
    path = str(tmp_path / "ballwall.usda")
    st = Usd.Stage.CreateNew(path)
    UsdGeom.SetStageUpAxis(st, "Y")
    mat = _material(st, "/Looks/M", (0.7, 0.6, 0.5))
    _quad(st, "/World/floor", [(-3, 0, -3), (-3, 0, 3), (3, 0, 3), (3, 0, -3)], mat)
    ball = UsdGeom.Sphere.Define(st, "/World/ball")
    ball.AddTranslateOp().Set(Gf.Vec3d(0.3, 0.6, 0))
    ball.GetRadiusAttr().Set(0.6)
    wall = UsdGeom.Cube.Define(st, "/World/wall")
    wall.AddTranslateOp().Set(Gf.Vec3d(-1.2, 0.8, -0.5))
    wall.AddScaleOp().Set(Gf.Vec3f(0.1, 0.8, 1.5))
    for p in (ball, wall):
        UsdShade.MaterialBindingAPI.Apply(p.GetPrim()).Bind(mat)
    cam = UsdGeom.Camera.Define(st, "/main_cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 2.5, 5))
    cam.AddRotateXOp().Set(-25)
    UsdLux.DomeLight.Define(st, "/Dome").CreateIntensityAttr(0.8)
    st.Save()
    return path


def test_volume_against_the_reference(tmp_path, monkeypatch):
    pytest.importorskip("flip_evaluator")
    from hdfx.reference.accuracy import run_accuracy

    monkeypatch.setenv("HDFX_CACHE_DIR", str(tmp_path / "cache"))
    rep = run_accuracy(_ball_wall_stage(tmp_path), camera="/main_cam", width=80, spp=16,
                       runs=1, out_dir=str(tmp_path / "acc"), knobs=("dome_occlusion",),
                       presets=False, log=lambda *_: None)
    err = {r.value: r.errors for r in rep.rows}
    floor = rep.noise_floor["flip_mean"]
    # Measured (llvmpipe, 80x59, 2 x 16 spp): mean FLIP none 0.276, ssao 0.237, shadowmaps
    # 0.163, volume 0.092 against a floor of 0.055; relative MSE 0.89 / 0.41 / 0.35 / 0.13.
    assert err["volume"]["flip_mean"] < 0.75 * err["shadowmaps"]["flip_mean"]
    assert err["volume"]["rel_mse"] < 0.5 * err["shadowmaps"]["rel_mse"]
    assert err["volume"]["flip_mean"] < 2.0 * floor


def test_incremental_update_equals_a_full_trace(tmp_path):
    from hdfx.passes.dome_volume import DomeVolume, flatten_positions

    path = _ball_wall_stage(tmp_path)
    eng = Engine(settings=RenderSettings())
    try:
        eng.open(path)
        eng.sync(1.0)
        vol = DomeVolume(32, 4096)
        assert vol.update(flatten_positions(eng.index.draw_items, vol.flat_cache), None, None)
        full = vol.rays_traced
        assert full == len(vol.points) * 32
        assert not vol.update(flatten_positions(eng.index.draw_items, vol.flat_cache), None,
                              None)              # nothing moved: nothing traced
        ball = eng.stage.GetPrimAtPath("/World/ball")
        UsdGeom.Xformable(ball).GetOrderedXformOps()[0].Set(Gf.Vec3d(1.0, 0.6, 0.5))
        eng.sync(1.0)
        assert vol.update(flatten_positions(eng.index.draw_items, vol.flat_cache), None, None)
        assert 0 < vol.rays_traced < 0.6 * full
        fresh = DomeVolume(32, 4096)
        fresh.grid = vol.grid                    # the same points
        fresh.update(flatten_positions(eng.index.draw_items), None, None)
        assert np.array_equal(fresh.vis, vol.vis) and np.array_equal(fresh.back, vol.back)
        v1, ok1 = vol.sh()
        v2, ok2 = fresh.sh()
        assert np.array_equal(ok1, ok2) and np.allclose(v1, v2)
    finally:
        eng.close()


def test_a_second_process_loads_the_grid_from_the_cache(tmp_path, monkeypatch):
    """A full trace is kept under $HDFX_CACHE_DIR/dome_volume: a fresh engine on the same
    stage traces nothing and renders the same image; a moved item makes a new entry."""
    monkeypatch.setenv("HDFX_CACHE_DIR", str(tmp_path / "cache"))
    path = _ball_wall_stage(tmp_path)
    s = RenderSettings(samples=1, dome_occlusion="volume", dome_volume_cells=4096)
    out = []
    for _ in range(2):
        eng = Engine(settings=s)
        try:
            eng.open(path)
            img = eng.render(1.0, camera="/main_cam", width=40, height=30).aovs["color"]
            out.append((eng._dome_volume.rays_traced, img))
        finally:
            eng.close()
    assert out[0][0] > 0 and out[1][0] == 0
    assert np.array_equal(out[0][1], out[1][1])
    assert len(list((tmp_path / "cache" / "dome_volume").iterdir())) == 1


def test_the_grid_keeps_the_visible_domes_colour(tmp_path, monkeypatch):
    """A box open at the top under a dome that is blue above the horizon and brown below: its
    walls see the sky and none of the ground (the floor hides it), so they are lit blue. The
    grid's visibility is per colour channel (passes/dome_volume.py ``direction_chroma``):
    the wall's colour (each channel over the three's sum) is within 4 % of the reference's;
    one luminance ratio on the whole dome's irradiance (the grid before, ``direction_chroma``
    all ones) tints it brown: its blue share falls short by more."""
    import OpenImageIO as oiio

    from stages import reference_pair

    h, w = 32, 64
    sky = np.zeros((h, w, 3), np.float32)
    sky[: h // 2] = (0.15, 0.35, 0.9)               # rows 0..15: above the horizon (+Y)
    sky[h // 2:] = (0.45, 0.25, 0.08)
    tex = tmp_path / "sky.exr"
    out = oiio.ImageOutput.create(str(tex))
    out.open(str(tex), oiio.ImageSpec(w, h, 3, "float"))
    out.write_image(sky)
    out.close()
    path = str(tmp_path / "box.usda")
    st = Usd.Stage.CreateNew(path)
    UsdGeom.SetStageUpAxis(st, "Y")
    mat = _material(st, "/Looks/White")
    s = 1.5
    _quad(st, "/World/floor", [(-s, 0, -s), (-s, 0, s), (s, 0, s), (s, 0, -s)], mat)
    _quad(st, "/World/back", [(-s, 0, -s), (s, 0, -s), (s, 2, -s), (-s, 2, -s)], mat)
    _quad(st, "/World/left", [(-s, 0, -s), (-s, 2, -s), (-s, 2, s), (-s, 0, s)], mat)
    _quad(st, "/World/right", [(s, 0, -s), (s, 0, s), (s, 2, s), (s, 2, -s)], mat)
    _quad(st, "/World/front", [(-s, 0, s), (-s, 2, s), (s, 2, s), (s, 0, s)], mat)
    cam = UsdGeom.Camera.Define(st, "/cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 1.0, 1.2))
    cam.CreateFocalLengthAttr(24)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.01, 100.0))
    dome = UsdLux.DomeLight.Define(st, "/Dome")
    dome.CreateIntensityAttr(1.0)
    dome.CreateTextureFileAttr(Sdf.AssetPath("./sky.exr"))
    dome.CreateTextureFormatAttr("latlong")
    st.SetStartTimeCode(1)
    st.SetEndTimeCode(1)
    st.Save()
    reference, _floor = reference_pair(path, 48, 36, 32)
    wall = (slice(4, 16), slice(12, 36))        # the back wall, above the floor's edge

    def gl_wall():
        eng = Engine(settings=RenderSettings(dome_occlusion="volume", samples=1))
        try:
            eng.open(path)
            img = eng.render(1.0, camera="/cam", width=48, height=36).aovs["color"]
        finally:
            eng.close()
        return img[wall][..., :3].reshape(-1, 3).mean(0)

    r = reference[wall][..., :3].reshape(-1, 3).mean(0)
    g = gl_wall()
    assert r.sum() > 0.05 and r[2] > r[0]           # lit, and blue: it sees the sky only
    share_r, share_g = r / r.sum(), g / g.sum()
    assert np.allclose(share_g, share_r, rtol=0.04), (share_g, share_r)
    assert 0.85 < g.sum() / r.sum() < 1.15, (g, r)
    import hdfx.passes.dome_volume as dv

    monkeypatch.setattr(dv, "direction_chroma", lambda d, env=None: np.ones((len(d), 3)))
    lum = gl_wall()
    share_l = lum / lum.sum()
    assert share_l[2] < share_r[2] * 0.96, (share_l, share_r)
    assert np.abs(share_l - share_r).max() > np.abs(share_g - share_r).max()
