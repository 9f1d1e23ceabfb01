"""Cascaded shadow maps for distant lights (passes/shadow_maps.py "Cascades"): a long ground
plane seen from a low camera, boards casting shadows near the camera and far away. Expected
shadows come from ray-box geometry per pixel (the ground point each pixel centre sees, traced
towards the light), penumbra widths from the disc-segment profile of the sun's angular
diameter, never from the code under test."""
from __future__ import annotations

import math

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdLux

W, H = 320, 240
TRAVEL = np.array([1.0, -1.0, 0.0]) / math.sqrt(2.0)     # the sun's light travels along this
# Boards standing on the ground: (x centre, z centre, height, depth along z); 0.3 thick in x.
NEAR_BOARD = (-2.0, -8.0, 3.0, 2.0)
FAR_BOARD = (-6.0, -110.0, 12.0, 80.0)
THICK = 0.3


def _ground(stage, far=-300.0):
    m = UsdGeom.Mesh.Define(stage, "/Ground")
    m.CreatePointsAttr([(-20, 0, 10), (20, 0, 10), (20, 0, far), (-20, 0, far)])
    m.CreateFaceVertexCountsAttr([4])
    m.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    m.CreateSubdivisionSchemeAttr("none")


def _board(stage, path, board):
    x0, z0, h, dz = board
    c = UsdGeom.Cube.Define(stage, path)
    c.GetSizeAttr().Set(1.0)
    c.AddTranslateOp().Set(Gf.Vec3d(x0, h / 2, z0))
    c.AddScaleOp().Set(Gf.Vec3f(THICK, h, dz))


def _sun(stage, angle, shadow):
    sun = UsdLux.DistantLight.Define(stage, "/Sun")
    sun.CreateIntensityAttr(1.0)
    sun.CreateNormalizeAttr(True)
    sun.CreateAngleAttr(angle)
    sun.AddRotateXYZOp().Set(Gf.Vec3f(0, -90, -45))          # -Z -> TRAVEL
    UsdLux.ShadowAPI.Apply(sun.GetPrim()).CreateShadowEnableAttr(shadow)


def _camera(stage, positions=((0.0, 5.0, 0.0),), pitch=-18.0, near=1.0):
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateFocalLengthAttr(25.0)
    cam.CreateHorizontalApertureAttr(36.0)
    cam.CreateVerticalApertureAttr(27.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(near, 1000.0))
    op = cam.AddTranslateOp()
    if len(positions) == 1:
        op.Set(Gf.Vec3d(*positions[0]))
    else:
        for t, p in enumerate(positions, start=1):
            op.Set(Gf.Vec3d(*p), Usd.TimeCode(t))
    cam.AddRotateXOp().Set(pitch)


def field_stage(path, angle=0.0, shadow=True, boards=(NEAR_BOARD, FAR_BOARD), **cam):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    _ground(stage)
    for i, b in enumerate(boards):
        _board(stage, f"/Board{i}", b)
    _sun(stage, angle, shadow)
    _camera(stage, **cam)
    stage.GetRootLayer().Save()
    return str(path)


def ground_points(cam) -> np.ndarray:
    """(H, W, 3) world point of the plane y = 0 that each pixel centre's ray meets."""
    inv = np.linalg.inv(cam.projection @ cam.view)
    j, i = np.meshgrid(np.arange(W), np.arange(H))
    ndc = np.stack([(j + 0.5) / W * 2 - 1, 1 - (i + 0.5) / H * 2], -1)

    def unproject(z):
        p = np.concatenate([ndc, np.full((H, W, 1), z), np.ones((H, W, 1))], -1) @ inv.T
        return p[..., :3] / p[..., 3:]

    a, b = unproject(-1.0), unproject(1.0)
    t = a[..., 1] / (a[..., 1] - b[..., 1])
    return a + (b - a) * t[..., None]


def predicted_shadow(points: np.ndarray, boards) -> np.ndarray:
    """Whether the ray from each point towards the sun hits a board (slab test)."""
    hit = np.zeros(points.shape[:2], bool)
    d = -TRAVEL
    for x0, z0, h, dz in boards:
        lo = np.array([x0 - THICK / 2, 0.0, z0 - dz / 2])
        hi = np.array([x0 + THICK / 2, h, z0 + dz / 2])
        t_lo, t_hi = np.full(points.shape[:2], 1e-6), np.full(points.shape[:2], np.inf)
        for a in range(3):
            if abs(d[a]) < 1e-12:
                inside = (points[..., a] >= lo[a]) & (points[..., a] <= hi[a])
                t_hi = np.where(inside, t_hi, -np.inf)
                continue
            t1, t2 = (lo[a] - points[..., a]) / d[a], (hi[a] - points[..., a]) / d[a]
            t_lo, t_hi = np.maximum(t_lo, np.minimum(t1, t2)), np.minimum(t_hi, np.maximum(t1, t2))
        hit |= t_hi >= t_lo
    return hit


def near_edges(mask: np.ndarray, px: int) -> np.ndarray:
    """Pixels within ``px`` pixels (chessboard distance) of a boundary of ``mask``."""
    edge = np.zeros_like(mask)
    edge[:, 1:] |= mask[:, 1:] != mask[:, :-1]
    edge[1:, :] |= mask[1:, :] != mask[:-1, :]
    for _ in range(px):
        grown = edge.copy()
        grown[1:] |= edge[:-1]
        grown[:-1] |= edge[1:]
        grown[:, 1:] |= edge[:, :-1]
        grown[:, :-1] |= edge[:, 1:]
        edge = grown
    return edge


def render(make_engine, path, aovs=("color",), **settings):
    engine = make_engine(path, samples=1, **settings)
    f = engine.render(None, camera="/cam", width=W, height=H, aovs=aovs)
    return engine, f


def visibility(make_engine, tmp_path, name, angle=0.0, **settings):
    """(shadowed / unshadowed radiance, ground pixels, frame, engine) of the field scene."""
    lit_path = field_stage(tmp_path / f"{name}_off.usda", angle, shadow=False)
    _, off = render(make_engine, lit_path)
    engine, f = render(make_engine, field_stage(tmp_path / f"{name}.usda", angle),
                       aovs=("color", "primId"), **settings)
    ids = {p: i for i, p in engine.prim_id_map().items()}
    ground = f.aovs["primId"][..., 0] == ids["/Ground"]
    ratio = f.aovs["color"][..., :3].mean(-1) / np.maximum(off.aovs["color"][..., :3].mean(-1),
                                                           1e-9)
    return ratio, ground, f, engine


def edge_width_px(ratio, points, ground, x_edge, z_range, x_range):
    """Median over the rows whose ground z lies in ``z_range`` of the 10%-90% width, in
    pixels, of the rise from shadow to light across the edge at world x = ``x_edge``."""
    widths = []
    for r in range(H):
        if not (z_range[0] < points[r, W // 2, 2] < z_range[1]):
            continue
        xs = points[r, :, 0]
        cols = np.flatnonzero((xs > x_range[0]) & (xs < x_range[1]) & ground[r])
        if len(cols) < 4:
            continue
        prof = np.maximum.accumulate(np.clip(ratio[r, cols], 0.0, 1.0))
        widths.append(np.interp(0.9, prof, cols) - np.interp(0.1, prof, cols))
    assert len(widths) >= 5
    return float(np.median(widths))


def test_shadows_land_where_geometry_predicts_and_cascades_sharpen_the_near_edge(
        make_engine, tmp_path):
    """Hard sun at 45 degrees across a 310-unit ground plane seen from 5 units up. With the
    automatic choice the light cascades; every shadow pixel, near (8 units away) and far
    (70-150 away), agrees with the traced shadow except within 3 px of a predicted edge;
    the near shadow's far edge rises over fewer than half the pixels it takes with one
    map forced; lit ground stays lit (no acne, no seams at the cascade boundaries)."""
    boards = (NEAR_BOARD, FAR_BOARD)
    ratio, ground, f, engine = visibility(make_engine, tmp_path, "auto")
    one, ground1, f1, engine1 = visibility(make_engine, tmp_path, "one", shadow_cascades=1)
    (entry,) = f.shadows
    assert entry["cascades"] >= 2 and len(engine._plan.views) == entry["cascades"]
    assert "cascades" not in f1.shadows[0] and len(engine1._plan.views) == 1
    from hdfx.passes.lighting import read_group_table

    defines = dict(engine._planned.config.defines())
    assert defines["SHADOW_CASCADES"] is True
    cfg = engine._planned.config
    table = read_group_table(engine._planned.block, cfg.groups)
    assert [n for code, m in table.items() if ".cascaded" in code for _, n in m] == \
        [entry["cascades"]]
    assert "SHADOW_CASCADES" not in dict(engine1._planned.config.defines())

    points = ground_points(f.camera)
    pred = predicted_shadow(points, boards) & ground
    got = (ratio < 0.5) & ground
    edges = near_edges(pred, 3)
    far = points[..., 2] < -60.0
    assert pred[far].sum() > 100 and pred[~far].sum() > 1000     # both shadows are in view
    wrong = (pred != got) & ground & ~edges
    assert wrong[far].sum() == 0 and wrong[~far].sum() == 0, (wrong[far].sum(),
                                                             wrong[~far].sum())
    # The near board's top edge shadows up to x = x0 + THICK/2 + h (the sun is at 45 deg).
    x_edge = NEAR_BOARD[0] + THICK / 2 + NEAR_BOARD[2]
    z_rows = (NEAR_BOARD[1] - 0.7, NEAR_BOARD[1] + 0.7)
    w_casc = edge_width_px(ratio, points, ground, x_edge, z_rows, (x_edge - 1.5, x_edge + 1.5))
    w_one = edge_width_px(one, points, ground1, x_edge, z_rows, (x_edge - 1.5, x_edge + 1.5))
    assert w_casc < 0.5 * w_one and w_casc < 4.0, (w_casc, w_one)
    # Acne / seams: predicted-lit ground away from edges keeps 90% of its light.
    lit = ground & ~pred & ~edges
    assert ((ratio < 0.9) & lit).sum() / lit.sum() < 0.002


def wall_stage(path, angle, shadow=True, h=4.0):
    """A 110-unit wall of height h along -z, 4 units left of the camera: its top edge's
    shadow on the ground is a straight edge at x = -4 + THICK/2 + h running into the
    distance, through every cascade, its occluder always h * sqrt(2) away along the ray."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    _ground(stage)
    _board(stage, "/Wall", (-4.0, -60.0, h, 110.0))
    _sun(stage, angle, shadow)
    _camera(stage, positions=((0.0, 3.0, 0.0),), pitch=-12.0)
    stage.GetRootLayer().Save()
    return str(path)


def test_penumbra_size_is_continuous_across_cascade_boundaries(make_engine, tmp_path):
    """A 6-degree sun (PCSS): the penumbra across the wall's shadow edge has the constant
    world width 4 h tan(A/2) (10-90%: the disc-segment profile), measured in world units
    along the ground in each depth band: within 20% of it in every band the cascades
    resolve, and within 15% across each cascade boundary."""
    angle, h = 6.0, 4.0
    _, off = render(make_engine, wall_stage(tmp_path / "wall_off.usda", angle, False, h))
    engine, f = render(make_engine, wall_stage(tmp_path / "wall.usda", angle, True, h))
    ratio = f.aovs["color"][..., :3].mean(-1) / np.maximum(off.aovs["color"][..., :3].mean(-1),
                                                           1e-9)
    (entry,) = f.shadows
    splits = entry["splits"]
    assert entry["cascades"] >= 3
    a = np.linspace(-1.0, 1.0, 200001)
    frac = (np.arccos(-a) + a * np.sqrt(1.0 - a * a)) / np.pi        # visible disc, rising
    half = 2.0 * h * math.tan(math.radians(angle / 2))               # half the full width
    predicted = (np.interp(0.9, frac, a) - np.interp(0.1, frac, a)) * half
    points = ground_points(f.camera)
    x_edge = -4.0 + THICK / 2 + h
    rows = []
    for r in range(H):
        xs = points[r, :, 0]
        sel = (xs > x_edge - 3 * half) & (xs < x_edge + 3 * half)
        if sel.sum() < 4:
            continue
        prof = np.maximum.accumulate(np.clip(ratio[r, sel], 0.0, 1.0))
        depth = float(-points[r, W // 2, 2] * math.cos(math.radians(12.0))
                      + 3.0 * math.sin(math.radians(12.0)))             # view depth
        rows.append((depth, np.interp(0.9, prof, xs[sel]) - np.interp(0.1, prof, xs[sel])))
    rows = np.array(rows)

    def band(lo, hi):
        sel = (rows[:, 0] >= lo) & (rows[:, 0] < hi)
        assert sel.sum() >= 3, (lo, hi)
        return float(np.median(rows[sel, 1]))

    for lo, hi in ((4, 8), (8, 14), (14, 20), (24, 32), (32, 45)):
        assert band(lo, hi) == pytest.approx(predicted, rel=0.2), (lo, hi)
    for s in splits[1:3]:
        # Each side of the boundary, clear of the blend band before it.
        before = band(s - 0.35 * (s - splits[0]), s - 0.1 * s)
        after = band(s, s + 0.35 * s)
        assert after == pytest.approx(before, rel=0.15), (s, before, after)


def _cascade_views(engine):
    return sorted((v for v in engine._plan.views if v.kind == "distant"),
                  key=lambda v: v.cascade)


def _texel_coords(view, points):
    """Map texel coordinates (uv x resolution) of world points in a cascade's map."""
    m = view.projection @ view.view
    clip = np.concatenate([points, np.ones((len(points), 1))], 1) @ m.T
    return (clip[:, :2] * 0.5 + 0.5) * view.resolution


def test_static_camera_does_not_refit_and_a_moving_one_refits_snapped(make_engine, tmp_path):
    """Frames 1-3 with a static camera while the sun's intensity animates (the plan is made
    again each frame): the cascades are fitted once. A camera walking forward without a
    prepared range: each frame counts exactly the cascades whose map moved, and a moved map
    of the same size keeps the texel grid, so the boards' corners sit on the same fractions
    of a texel (static casters rasterise identically: no swimming)."""
    path = field_stage(tmp_path / "static.usda")
    stage = Usd.Stage.Open(path)
    sun = UsdLux.DistantLight(stage.GetPrimAtPath("/Sun"))
    for t, v in ((1, 1.0), (2, 1.5), (3, 2.0)):
        sun.GetIntensityAttr().Set(v, Usd.TimeCode(t))
    stage.GetRootLayer().Save()
    engine = make_engine(path, samples=1)
    frames = [engine.render(t, camera="/cam", width=W, height=H) for t in (1, 2, 3)]
    count = frames[0].shadows[0]["cascades"]
    assert count >= 2
    assert [f.counters.get("shadow_refits", 0) for f in frames] == [count, 0, 0]

    walk = [(0.0, 5.0, -z) for z in np.linspace(0.0, 6.0, 7)]
    engine = make_engine(field_stage(tmp_path / "walk.usda", positions=walk), samples=1)
    corners = np.array([[x0 + sx * THICK / 2, y, z0 + sz * dz / 2]
                        for x0, z0, h, dz in (NEAR_BOARD, FAR_BOARD)
                        for sx in (-1, 1) for sz in (-1, 1) for y in (0.0, h)])
    before, moved_total = None, 0
    for t in range(1, len(walk) + 1):
        f = engine.render(t, camera="/cam", width=W, height=H)
        views = _cascade_views(engine)
        assert len(views) == f.shadows[0]["cascades"]
        for v in views:      # whole texels of light space from the map's centre
            texel = 2.0 / v.projection[0, 0] / v.resolution
            assert np.allclose(v.view[:2, 3] / texel, np.round(v.view[:2, 3] / texel),
                               atol=1e-6)
        if before is not None and len(before) == len(views):
            moved = 0
            for a, b in zip(before, views):
                if a.view.tobytes() + a.projection.tobytes() == \
                        b.view.tobytes() + b.projection.tobytes():
                    continue
                moved += 1
                if np.isclose(a.projection[0, 0], b.projection[0, 0]) and \
                        a.resolution == b.resolution:
                    fa, fb = _texel_coords(a, corners), _texel_coords(b, corners)
                    assert np.allclose(fa - np.round(fa), fb - np.round(fb), atol=1e-4)
            assert f.counters.get("shadow_refits", 0) == moved
            moved_total += moved
        before = views
    assert moved_total >= 1                      # the walk did move some cascade


def test_range_fit_holds_every_frame_of_a_moving_camera(make_engine, tmp_path):
    """With the range prepared, the cascades are fitted once for the union of the range's
    frusta; the near and far shadows still land where traced (within 4 px) at the last
    frame."""
    walk = [(0.0, 5.0, -z) for z in (0.0, 1.0, 2.0)]
    path = field_stage(tmp_path / "range.usda", positions=walk)
    engine = make_engine(path, samples=1)
    engine.prepare_range([1, 2, 3], camera="/cam", width=W, height=H)
    frames = [engine.render(t, camera="/cam", width=W, height=H, aovs=("color", "primId"))
              for t in (1, 2, 3)]
    count = frames[0].shadows[0]["cascades"]
    assert count >= 2
    assert [f.counters.get("shadow_refits", 0) for f in frames] == [count, 0, 0]
    off = make_engine(field_stage(tmp_path / "range_off.usda", shadow=False, positions=walk),
                      samples=1).render(3, camera="/cam", width=W, height=H)
    f = frames[-1]
    ids = {p: i for i, p in engine.prim_id_map().items()}
    ground = f.aovs["primId"][..., 0] == ids["/Ground"]
    ratio = f.aovs["color"][..., :3].mean(-1) / np.maximum(off.aovs["color"][..., :3].mean(-1),
                                                           1e-9)
    pred = predicted_shadow(ground_points(f.camera), (NEAR_BOARD, FAR_BOARD)) & ground
    # 4 px: the camera is 2 units nearer than in the first test (finer pixels) and the
    # normal-offset bias moves edges by ~1.6 texels of the 32-unit first cascade here.
    wrong = (pred != ((ratio < 0.5) & ground)) & ground & ~near_edges(pred, 4)
    assert pred.sum() > 1000 and wrong.sum() == 0, wrong.sum()


def small_stage(path):
    """A 6 x 6 floor with a box under a sun and a shadowed spot, seen in perspective from
    about 14 units: the receivers' far / near is below 2."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    m = UsdGeom.Mesh.Define(stage, "/Floor")
    m.CreatePointsAttr([(-3, 0, 3), (3, 0, 3), (3, 0, -3), (-3, 0, -3)])
    m.CreateFaceVertexCountsAttr([4])
    m.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    m.CreateSubdivisionSchemeAttr("none")
    box = UsdGeom.Cube.Define(stage, "/Box")
    box.AddTranslateOp().Set(Gf.Vec3d(0, 1.0, 0))
    _sun(stage, 0.53, True)
    spot = UsdLux.SphereLight.Define(stage, "/Spot")
    spot.CreateIntensityAttr(20.0)
    spot.CreateRadiusAttr(0.1)
    spot.AddTranslateOp().Set(Gf.Vec3d(-2, 4, 1))
    spot.AddRotateXOp().Set(-90.0)
    UsdLux.ShapingAPI.Apply(spot.GetPrim()).CreateShapingConeAngleAttr(40.0)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateFocalLengthAttr(35.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(1.0, 100.0))
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 8, 12))
    cam.AddRotateXOp().Set(-33.7)                     # looking at the origin
    stage.GetRootLayer().Save()
    return str(path)


def test_small_depth_range_keeps_one_map_and_its_exact_records(make_engine, tmp_path):
    """Automatic cascades leave a scene whose depth range is small exactly as one map: the
    same views, records, ShadowConstants bytes (48 records) and shader key; forcing 3
    cascades there gives the sun records 0, 48, 49 (the spot keeps 8), a 72-record block,
    and the same image within the map's texels."""
    path = small_stage(tmp_path / "small.usda")
    auto_e, auto = render(make_engine, path)
    one_e, one = render(make_engine, path, shadow_cascades=1)
    for e in (auto_e, one_e):
        assert len(e._plan.views) == 2 and e._plan.records == {0, 8} and not e._plan.cascades
        assert len(e._plan.block) == 48 * 160
    assert auto_e._plan.block == one_e._plan.block
    assert auto_e._planned.config == one_e._planned.config
    assert "SHADOW_CASCADES" not in dict(auto_e._planned.config.defines())
    assert [dict(e, ms=0) for e in auto.shadows] == [dict(e, ms=0) for e in one.shadows]
    assert np.array_equal(auto.aovs["color"], one.aovs["color"])

    three_e, three = render(make_engine, path, shadow_cascades=3)
    assert three_e._plan.records == {0, 8, 48, 49} and three_e._plan.cascades == {0: 3}
    assert len(three_e._plan.block) == 72 * 160
    from hdfx.passes.lighting import read_group_table

    assert dict(three_e._planned.config.defines())["SHADOW_CASCADES"] is True
    cfg3 = three_e._planned.config
    table3 = read_group_table(three_e._planned.block, cfg3.groups)
    assert [m for c, m in table3.items() if c.startswith("distant.cascaded")] == [[(0, 3)]]
    a = one.aovs["color"][..., :3].mean(-1)
    b = three.aovs["color"][..., :3].mean(-1)
    shadowed_a, shadowed_b = a < 0.5 * np.median(a[a > 0]), b < 0.5 * np.median(a[a > 0])
    assert shadowed_a.sum() > 200
    assert (shadowed_a != shadowed_b).sum() <= 0.05 * shadowed_a.sum()


def test_cascade_setting_is_checked_and_reaches_the_command_line(tmp_path):
    from conftest import run_cli
    from hdfx.engine import Engine, RenderSettings
    from hdfx.errors import HdfxError

    for bad in (0, 5, 2.0, True):
        with pytest.raises(HdfxError, match="shadow_cascades"):
            Engine(gl=object(), settings=RenderSettings(shadow_cascades=bad))
    path = small_stage(tmp_path / "cli.usda")
    proc = run_cli("render", path, str(tmp_path / "x.png"), "--shadowCascades", "9")
    assert proc.returncode == 2 and "--shadowCascades" in proc.stderr, proc.stderr
    stats = tmp_path / "stats.json"
    proc = run_cli("render", path, str(tmp_path / "y.png"), "--camera", "/cam", "--imageWidth",
                   "64", "--aa", "1", "--shadowCascades", "2", "--stats", str(stats))
    assert proc.returncode == 0, proc.stderr
    import json

    entry = {e["light"]: e for e in json.loads(stats.read_text())["frames"][0]["shadows"]}
    assert entry["/Sun"]["cascades"] == 2 and "cascades" not in entry["/Spot"]


def test_static_cascades_render_once(make_engine, tmp_path):
    engine = make_engine(field_stage(tmp_path / "once.usda"), samples=1)
    frames = [engine.render(t, camera="/cam", width=W, height=H) for t in (1, 2, 3)]
    count = frames[0].shadows[0]["cascades"]
    assert [f.rebuilt["shadow_maps"] for f in frames] == [count, 0, 0]
