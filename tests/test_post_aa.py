"""Post-process anti-aliasing (RenderSettings.post_aa "fxaa", passes/post_aa_pass.py): on a
hard slanted edge rendered without MSAA, FXAA brings the edge pixels closer to the exact area
coverage of each pixel (computed here by supersampling the half-plane), leaves flat regions
untouched, and keeps the data AOVs one surface per pixel."""
from __future__ import annotations

import math

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade

N = 96
SLOPE = math.tan(math.radians(20.0))     # the edge: y = SLOPE * x + 0.1 (world = image units)


def edge_stage(tmp_path) -> str:
    p = tmp_path / "edge.usda"
    st = Usd.Stage.CreateNew(str(p))
    UsdGeom.SetStageUpAxis(st, UsdGeom.Tokens.y)
    m = UsdGeom.Mesh.Define(st, "/Half")
    # Everything below the edge line, well beyond the 2 x 2 view.
    x0, x1 = -3.0, 3.0
    m.CreatePointsAttr([(x0, SLOPE * x0 + 0.1, 0), (x1, SLOPE * x1 + 0.1, 0), (x1, -3, 0),
                        (x0, -3, 0)])
    m.CreateFaceVertexCountsAttr([4])
    m.CreateFaceVertexIndicesAttr([0, 3, 2, 1])
    m.CreateSubdivisionSchemeAttr("none")
    m.CreateDoubleSidedAttr(True)
    mat = UsdShade.Material.Define(st, "/M")
    sh = UsdShade.Shader.Define(st, "/M/PS")
    sh.CreateIdAttr("UsdPreviewSurface")
    sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(1, 1, 1))
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(m.GetPrim()).Bind(mat)
    cam = UsdGeom.Camera.Define(st, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(20.0)        # 2 units across
    cam.CreateVerticalApertureAttr(20.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 100))
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 10))
    st.GetRootLayer().Save()
    return str(p)


def coverage() -> np.ndarray:
    """Exact-enough pixel coverage of the half-plane below the edge: 16 x 16 samples per
    pixel. Row 0 is the top of the image."""
    s = 16
    f = (np.arange(s) + 0.5) / s
    px = (np.arange(N)[:, None] + f[None, :]).ravel() / N * 2 - 1          # x, left to right
    py = 1 - (np.arange(N)[:, None] + f[None, :]).ravel() / N * 2          # y, top to bottom
    inside = py[:, None] < SLOPE * px[None, :] + 0.1                       # (rows*s, cols*s)
    return inside.reshape(N, s, N, s).mean(axis=(1, 3))


def render(make_engine, path, **kw):
    e = make_engine(path, color_target="f4", shading="unlit", **kw)
    f = e.render(None, camera="/cam", width=N, height=N, aovs=("color", "primId"))
    return e, f


def test_fxaa_brings_edge_pixels_towards_their_coverage(make_engine, tmp_path):
    path = edge_stage(tmp_path)
    cov = coverage()
    edge = (cov > 0.02) & (cov < 0.98)
    near = np.zeros_like(edge)
    for dy in (-2, -1, 0, 1, 2):
        near |= np.roll(edge, dy, axis=0)
    flat = ~near
    assert edge.sum() > 80
    _, plain = render(make_engine, path, samples=1)
    _, fx = render(make_engine, path, samples=1, post_aa="fxaa")
    _, msaa = render(make_engine, path, samples=4)
    a, b, c = (f.aovs["color"][..., 0].astype(np.float64) for f in (plain, fx, msaa))
    err_plain = np.abs(a - cov)[edge].mean()
    err_fxaa = np.abs(b - cov)[edge].mean()
    err_msaa = np.abs(c - cov)[edge].mean()
    # Without AA the pixels are 0 or 1: error ~ 0.25 on a slanted edge; FXAA must remove a
    # good part of it (measured about a half here); 4x MSAA is the yardstick.
    assert err_fxaa < 0.75 * err_plain, (err_plain, err_fxaa, err_msaa)
    assert err_msaa < err_plain
    # Flat regions are untouched, alpha follows the colour (premultiplied), all finite.
    np.testing.assert_array_equal(b[flat], a[flat])
    assert np.isfinite(fx.aovs["color"]).all()
    np.testing.assert_allclose(fx.aovs["color"][..., 3], fx.aovs["color"][..., 0], atol=1e-6)
    # Data AOVs keep one surface per pixel.
    np.testing.assert_array_equal(fx.aovs["primId"], plain.aovs["primId"])


def test_fxaa_on_top_of_msaa_and_bad_mode(make_engine, tmp_path):
    from hdfx.errors import HdfxError

    path = edge_stage(tmp_path)
    cov = coverage()
    edge = (cov > 0.02) & (cov < 0.98)
    _, m4 = render(make_engine, path, samples=4)
    _, m4f = render(make_engine, path, samples=4, post_aa="fxaa")
    e4 = np.abs(m4.aovs["color"][..., 0] - cov)[edge].mean()
    e4f = np.abs(m4f.aovs["color"][..., 0] - cov)[edge].mean()
    assert np.isfinite(m4f.aovs["color"]).all() and e4f < 1.5 * e4 + 0.02
    with pytest.raises(HdfxError, match="post_aa"):
        make_engine(path, post_aa="smaa")
