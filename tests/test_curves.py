"""BasisCurves and Points (geometry/curves.py): the cubic bases against their closed forms,
wrap modes, widths, oriented ribbons, and on the engine: colours and materials, shadows,
instancing and the reference renderer drawing the same triangles."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hdfx.engine import Engine, RenderSettings
from hdfx.geometry.curves import CurveError, tessellate_curves, tessellate_points
from hdfx.reference.integrator import ReferenceRenderer
from pxr import Gf, Usd, UsdGeom

STAGE = Path(__file__).resolve().parents[1] / "usd_scenes" / "assets" / "curves_points.usda"
P4 = np.array([(0, 0, 0), (1, 2, 0), (3, 2, 1), (4, 0, 1)], float)


def _samples(t, pts):
    return t.vertex.apply(pts)


def test_bezier_segment_is_the_bernstein_cubic():
    t = tessellate_curves(P4, [4], "cubic", "bezier", steps=4)
    s = _samples(t, P4)
    assert len(s) == 5
    for k, u in enumerate(np.linspace(0, 1, 5)):
        b = ((1 - u) ** 3, 3 * u * (1 - u) ** 2, 3 * u * u * (1 - u), u ** 3)
        assert np.allclose(s[k], np.tensordot(b, P4, 1))


def test_bspline_catmull_rom_and_wraps():
    pts = np.array([(np.cos(a), np.sin(a), 0.0) for a in np.linspace(0, 5, 6)])
    # a uniform cubic B-spline segment starts at (P0 + 4 P1 + P2) / 6
    t = tessellate_curves(pts, [6], "cubic", "bspline", steps=3)
    s = _samples(t, pts)
    assert len(s) == 3 * 3 + 1
    assert np.allclose(s[0], (pts[0] + 4 * pts[1] + pts[2]) / 6)
    # pinned: it starts and ends on the end points
    t = tessellate_curves(pts, [6], "cubic", "bspline", "pinned", steps=3)
    s = _samples(t, pts)
    assert np.allclose(s[0], pts[0]) and np.allclose(s[-1], pts[-1])
    # Catmull-Rom interpolates its inner points at the segment joints
    t = tessellate_curves(pts, [6], "cubic", "catmullRom", steps=4)
    s = _samples(t, pts)
    assert np.allclose(s[::4], pts[1:5])
    # periodic: closed, one segment per point
    t = tessellate_curves(pts, [6], "cubic", "bspline", "periodic", steps=2)
    s = _samples(t, pts)
    assert len(s) == 6 * 2 + 1 and np.allclose(s[0], s[-1])
    # linear periodic closes too
    t = tessellate_curves(pts, [6], "linear", wrap="periodic")
    s = _samples(t, pts)
    assert np.allclose(s[0], s[-1]) and len(s) == 7
    with pytest.raises(CurveError):
        tessellate_curves(pts, [5], "cubic", "bspline")       # counts do not match


def test_tube_radius_is_half_the_width_and_ribbons_follow_their_normals():
    w = np.array([0.2, 0.4, 0.6, 0.8])
    t = tessellate_curves(P4, [4], "linear", widths=w, steps=1, sides=6)
    centre = _samples(t, P4)[t.sample_of_point]
    r = np.linalg.norm(t.points - centre, axis=1)
    assert np.allclose(r, (w / 2)[t.sample_of_point], atol=1e-6)
    # outward normals, faces counter-clockwise seen from outside
    assert np.all(np.sum(t.normals * (t.points - centre), 1) > 0)
    q = t.points[t.indices].reshape(-1, 4, 3)
    fn = np.cross(q[:, 1] - q[:, 0], q[:, 3] - q[:, 0])
    qc = centre[t.indices].reshape(-1, 4, 3).mean(1)
    assert np.all(np.sum(fn * (q.mean(1) - qc), 1) > 0)
    # oriented ribbon: flat strip perpendicular to the authored normal, of the width
    flat = np.array([(0, 0, 0), (1, 0, 0), (2, 0.5, 0), (3, 0, 0)], float)
    n = np.tile([0.0, 0.0, 1.0], (4, 1))
    rb = tessellate_curves(flat, [4], "cubic", "catmullRom", "pinned", widths=[0.3],
                           widths_interp="constant", normals=n, steps=5)
    assert np.allclose(rb.points[:, 2], 0.0, atol=1e-6)
    assert np.allclose(rb.normals, (0, 0, 1))
    pairs = rb.points.reshape(-1, 2, 3)
    assert np.allclose(np.linalg.norm(pairs[:, 1] - pairs[:, 0], axis=1), 0.3, atol=1e-5)


def test_primvar_interpolations_and_points():
    pts = np.vstack([P4, P4 + 5])
    t = tessellate_curves(pts, [4, 4], "cubic", "bezier", steps=4)
    uni = t.primvar(np.array([[1.0], [2.0]]), "uniform")
    assert set(uni[:, 0]) == {1.0, 2.0}
    var = t.primvar(np.array([[0.0], [1.0], [10.0], [20.0]]), "varying")  # 2 per curve
    assert var.min() == 0.0 and var.max() == 20.0
    with pytest.raises(CurveError):
        t.primvar(np.zeros((3, 1)), "varying")
    p = tessellate_points(P4, [0.5, 1.0, 1.5, 2.0])
    d = np.linalg.norm(p.points - P4[p.sample_of_point], axis=1)
    assert np.allclose(d, np.array([0.25, 0.5, 0.75, 1.0])[p.sample_of_point])


# ------------------------------------------------------------------ engine
def _render(make_engine, path, **kw):
    eng = make_engine(path, samples=1, color_target="f4", **kw)
    f = eng.render(None, camera="main_cam", width=160, height=120, aovs=("color", "primId"))
    return eng, f.aovs["color"], f.aovs["primId"][..., 0]


def test_curves_and_points_render_with_materials_colours_and_instancing(make_engine):
    eng, c, ids = _render(make_engine, STAGE)
    names = eng.prim_id_map()
    inv = {p: i for i, p in names.items()}
    for p in ("/World/Grass", "/World/Ribbons", "/World/Ring", "/World/Particles"):
        assert (ids == inv[p]).sum() > 20, p
    grass = c[ids == inv["/World/Grass"], :3].mean(0)
    assert grass[1] > 2 * grass[0] and grass[1] > 2 * grass[2]     # displayColor via reader
    ribbon = c[ids == inv["/World/Ribbons"], :3].mean(0)
    assert ribbon[0] > 2 * ribbon[1]                                # its red material
    # the particles' vertex colours run from blue to pink
    part = c[ids == inv["/World/Particles"], :3]
    assert part[:, 2].max() > part[:, 0].max() * 0.5 and part[:, 0].max() > 0.1
    # five instances of the tuft prototype
    tuft = [i for p, i in inv.items() if "Tuft" in p]
    assert tuft and (np.isin(ids, tuft)).sum() > 20
    items = eng.index.draw_items
    k = [i for i, m in enumerate(items.meshes) if m.path == "/World/Tufts/Prototypes/Tuft"]
    assert len(k) == 1 and int(items.item_count[k[0]]) == 5    # one buffer, five instances


def test_curves_cast_shadows(make_engine, tmp_path):
    _, with_curves, ids = _render(make_engine, STAGE)
    path = tmp_path / "hidden.usda"
    stage = Usd.Stage.Open(str(STAGE))
    stage.GetRootLayer().Export(str(path))
    stage = Usd.Stage.Open(str(path))
    UsdGeom.Imageable(stage.GetPrimAtPath("/World/Ribbons")).MakeInvisible()
    stage.GetRootLayer().Save()
    eng, without, ids2 = _render(make_engine, path)
    ground = eng.prim_id_map()
    gid = [i for i, p in ground.items() if p == "/World/Ground"][0]
    both = (ids == gid) & (ids2 == gid)
    darker = (without[..., :3].sum(-1) - with_curves[..., :3].sum(-1))[both]
    assert (darker > 0.05).sum() > 10          # the ribbon's shadow on the ground


def test_reference_renderer_draws_the_same_triangles():
    eng = Engine(settings=RenderSettings(samples=1))
    eng.open(str(STAGE))
    try:
        gl = eng.render(None, camera="main_cam", width=80, height=60).aovs["color"]
        ref = ReferenceRenderer(eng).render(None, camera="main_cam", width=80, height=60,
                                            spp=1, seed=1).aovs["color"]
    finally:
        eng.close()
    # coverage of everything but the ground plane (which covers most of the frame anyway)
    a, b = gl[..., 3] > 0.5, ref[..., 3] > 0.5
    assert (a & b).sum() / max((a | b).sum(), 1) > 0.97
    assert np.abs(gl[..., :3].mean() - ref[..., :3].mean()) < 0.5 * gl[..., :3].mean()


def test_bad_curves_are_skipped_with_a_warning(make_engine, tmp_path):
    path = tmp_path / "bad.usda"
    stage = Usd.Stage.CreateNew(str(path))
    bc = UsdGeom.BasisCurves.Define(stage, "/Bad")
    bc.CreatePointsAttr([(0, 0, 0), (1, 0, 0)])
    bc.CreateCurveVertexCountsAttr([3])
    good = UsdGeom.BasisCurves.Define(stage, "/Good")
    good.CreateTypeAttr("linear")
    good.CreatePointsAttr([(0, 0, 0), (0, 1, 0)])
    good.CreateCurveVertexCountsAttr([2])
    good.CreateWidthsAttr([0.2])
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0.5, 3))
    stage.GetRootLayer().Save()
    eng = make_engine(path, samples=1)
    c = eng.render(None, camera="/cam", width=40, height=40).aovs["color"]
    assert any("/Bad" in w and "curveVertexCounts" in w for w in eng.warnings), eng.warnings
    assert c[..., 3].sum() > 5
