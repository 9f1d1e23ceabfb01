"""Per-tile light lists of the deferred lighting pass (RenderSettings.light_tiles,
passes/light_tiles.py): the same pictures with and without them, lights really left out of
tiles their cones or emitters cannot reach, and every light left out of a tile exactly zero
there by the light kinds' own numpy models (the reference emitters of delegate/lights/)."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import SCENES
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

from hdfx.errors import HdfxError
from hdfx.passes import light_tiles


def _box(stage, path, lo, hi, color):
    cube = UsdGeom.Mesh.Define(stage, path)
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    pts = [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0),
           (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)]
    faces = [0, 3, 2, 1, 4, 5, 6, 7, 0, 1, 5, 4, 2, 3, 7, 6, 1, 2, 6, 5, 0, 4, 7, 3]
    cube.CreatePointsAttr(pts)
    cube.CreateFaceVertexCountsAttr([4] * 6)
    cube.CreateFaceVertexIndicesAttr(faces)
    cube.CreateSubdivisionSchemeAttr("none")
    mat = UsdShade.Material.Define(stage, path + "_mat")
    sh = UsdShade.Shader.Define(stage, path + "_mat/PS")
    sh.CreateIdAttr("UsdPreviewSurface")
    sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*color))
    sh.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.35)
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(cube.GetPrim()).Bind(mat)


def _spot(stage, path, pos, angle, intensity, radius=0.05, softness=0.0, focus=0.0,
          shadow=True, point=False):
    s = UsdLux.SphereLight.Define(stage, path)
    s.CreateIntensityAttr(intensity)
    s.CreateRadiusAttr(radius)
    if point:
        s.CreateTreatAsPointAttr(True)
    s.AddTranslateOp().Set(Gf.Vec3d(*pos))       # looking down -Z (Z up scene)
    sh = UsdLux.ShapingAPI.Apply(s.GetPrim())
    sh.CreateShapingConeAngleAttr(angle)
    sh.CreateShapingConeSoftnessAttr(softness)
    if focus:
        sh.CreateShapingFocusAttr(focus)
        sh.CreateShapingFocusTintAttr(Gf.Vec3f(0.2, 0.1, 0.05))
    UsdLux.ShadowAPI.Apply(s.GetPrim()).CreateShadowEnableAttr(shadow)
    return s


def build_stage(tmp_path) -> str:
    """A Z-up floor with boxes seen in perspective from above at an angle, lit by a distant
    light, three narrow spots (soft + focus and shadowed, a hard point, a soft unshadowed
    one), a wide 100-degree spot (never cut: its cone is not convex), a rect light whose
    plane cuts the floor (the half behind it is dark) and a shaped disk light."""
    p = tmp_path / "tiles.usda"
    stage = Usd.Stage.CreateNew(str(p))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    _box(stage, "/Floor", (-6, -6, -0.1), (6, 6, 0.0), (0.7, 0.7, 0.7))
    _box(stage, "/BoxA", (-2.5, -1.0, 0.0), (-1.5, 0.0, 1.2), (0.8, 0.3, 0.2))
    _box(stage, "/BoxB", (1.0, 1.0, 0.0), (2.2, 2.0, 0.8), (0.2, 0.5, 0.8))
    sun = UsdLux.DistantLight.Define(stage, "/Sun")
    sun.CreateIntensityAttr(0.3)
    sun.AddRotateXYZOp().Set(Gf.Vec3f(30, 10, 0))
    _spot(stage, "/SpotSoft", (-2.0, -0.5, 4.0), 14.0, 60.0, softness=0.4, focus=3.0)
    _spot(stage, "/SpotPoint", (2.0, 2.5, 3.0), 10.0, 30.0, point=True, shadow=False)
    _spot(stage, "/SpotEdge", (3.5, -3.0, 2.5), 18.0, 40.0, softness=0.2, shadow=False)
    _spot(stage, "/SpotWide", (0.0, 0.0, 5.0), 100.0, 2.0, shadow=False)
    rect = UsdLux.RectLight.Define(stage, "/Rect")
    rect.CreateIntensityAttr(3.0)
    rect.CreateWidthAttr(1.0)
    rect.CreateHeightAttr(0.5)
    rect.AddTranslateOp().Set(Gf.Vec3d(0.0, -1.5, 1.0))
    rect.AddRotateXYZOp().Set(Gf.Vec3f(0, 70, 0))    # -Z tilted towards +X, plane cuts floor
    disk = UsdLux.DiskLight.Define(stage, "/Disk")
    disk.CreateIntensityAttr(20.0)
    disk.CreateRadiusAttr(0.2)
    disk.AddTranslateOp().Set(Gf.Vec3d(-3.0, 3.0, 3.0))
    UsdLux.ShapingAPI.Apply(disk.GetPrim()).CreateShapingConeAngleAttr(20.0)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateFocalLengthAttr(24.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 100.0))
    cam.AddTranslateOp().Set(Gf.Vec3d(0.0, -9.0, 8.0))
    cam.AddRotateXYZOp().Set(Gf.Vec3f(45, 0, 0))
    stage.GetRootLayer().Save()
    return str(p)


SIZE = {"camera": "/cam", "width": 256, "height": 192}


def _render(make_engine, stage, tiles, time=None, size=SIZE, **kw):
    e = make_engine(stage, light_tiles=tiles, samples=4, **kw)
    return e, e.render(time, **size)


def _entry_paths(engine) -> list[str]:
    """The light path of each order entry the tiles were built for."""
    t = engine.main_pass.deferred.tiles
    _, entries = light_tiles.read_groups(t.block, t.n_groups)
    path_of = {slot: path for slot, _k, _b, _r, path in engine.lighting.packed.slots}
    return [path_of[e[0]] for e in entries]


def assert_same_picture(a: np.ndarray, b: np.ndarray):
    scale = max(float(np.abs(a).max()), 1e-6)
    assert float(np.abs(a - b).max()) <= 1e-5 * scale


def test_tiles_leave_lights_out_and_change_nothing(make_engine, tmp_path):
    stage = build_stage(tmp_path)
    _, off = _render(make_engine, stage, 0)
    for size in (8, 16):
        e, on = _render(make_engine, stage, size)
        assert_same_picture(off.aovs["color"], on.aovs["color"])
        t = e.main_pass.deferred.tiles
        paths = _entry_paths(e)
        covered = ~np.any(t.boxes[0] > t.boxes[1], axis=-1)
        kept = t.reach[covered].mean(0)            # per entry: fraction of covered tiles
        frac = dict(zip(paths, kept))
        # Narrow cones, the rect's back half-space and the disk's cone leave most tiles out.
        for path in ("/SpotSoft", "/SpotPoint", "/SpotEdge", "/Disk"):
            assert frac[path] < 0.5, (size, path, frac[path])
        assert frac["/Rect"] < 0.9, frac["/Rect"]
        # Lights with no exact cut reach every covered tile: the sun, the 100-degree cone.
        assert frac["/Sun"] == 1.0 and frac["/SpotWide"] == 1.0
        # Uncovered tiles (the sky above the floor) reach nothing.
        assert not t.reach[~covered].any()
    # The lists are the lighting program's: one more define, the forward path untouched.
    keys = [k for k in e.main_pass.programs_used if k.fragment == "deferred_lighting.frag.glsl"]
    assert keys and all(("LIGHT_TILES", 16) in k.defines for k in keys)


def test_lights_left_out_are_exactly_zero_by_the_numpy_models(make_engine, tmp_path):
    """The conservative cut: for every (tile, light) left out, the light's reference emitter
    (its kind's numpy model, delegate/lights/ emitter) sends exactly nothing to points
    spread over the tile's box (and over random boxes across the scene, tested the same)."""
    from hdfx.reference.emitters import build_emitters

    stage = build_stage(tmp_path)
    e, _ = _render(make_engine, stage, 16)
    t = e.main_pass.deferred.tiles
    paths = _entry_paths(e)
    emitters = {em.path: em for em in build_emitters(e.lighting.light_prims, None, False)}
    rng = np.random.default_rng(7)
    lo, hi = t.boxes
    covered = ~np.any(lo > hi, axis=-1)
    # Random boxes over the scene, small and large, beside the frame's own.
    centre = rng.uniform((-6, -6, -0.5), (6, 6, 4), (400, 3))
    half = rng.uniform(0.01, 1.5, (400, 3))
    r_lo = np.concatenate([lo[covered], centre - half])[:, None]
    r_hi = np.concatenate([hi[covered], centre + half])[:, None]
    cullers = light_tiles.cullers(t.block, light_tiles.read_groups(t.block, t.n_groups)[1])
    reach = light_tiles.reach(r_lo, r_hi, cullers)[:, 0]          # (boxes, entries)
    assert np.array_equal(reach[:covered.sum()], t.reach[covered])
    left_out = 0
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    for j, path in enumerate(paths):
        em = emitters[path]
        boxes = np.flatnonzero(~reach[:, j])
        if not len(boxes):
            continue
        left_out += len(boxes)
        b_lo, b_hi = r_lo[boxes, 0], r_hi[boxes, 0]
        f = np.concatenate([np.broadcast_to(corners, (len(boxes), 8, 3)),
                            rng.uniform(0, 1, (len(boxes), 56, 3))], 1)
        pts = (b_lo[:, None] + f * (b_hi - b_lo)[:, None]).reshape(-1, 3)
        nrm = rng.normal(size=pts.shape)
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        for _ in range(4):                     # area lights: several points on the emitter
            _wi, _d, rad, _pdf = em.sample(pts, nrm, rng.uniform(0, 1, (len(pts), 2)))
            assert not np.any(rad), (path, int(np.count_nonzero(rad.any(-1))))
    # Not vacuous: most of what the spots and area lights could lose was lost.
    assert left_out > 1000


@pytest.mark.slow
def test_sample_shot_frame_12_same_with_tiles(make_engine):
    """The sample shot's four spots: the picture within float noise with and without the
    tile lists (in practice bit-identical: the same lights summed in the same order), most
    (tile, spot) pairs left out."""
    stage = SCENES / "sample_shot" / "sample_shot.usda"
    size = {"width": 320}
    _, off = _render(make_engine, stage, 0, time=12.0, size=size)
    e, on = _render(make_engine, stage, 16, time=12.0, size=size)
    assert_same_picture(off.aovs["color"], on.aovs["color"])
    st = e.main_pass.deferred.tiles.stats
    assert st["light_tiles_kept"] < 0.5 * st["light_tiles_total"], st


def test_masks_follow_the_group_table():
    """group_masks: bit k of group g set where its k-th entry reaches, words 0 and 1."""
    reach = np.zeros((2, 3, 40), bool)
    reach[0, 0, [0, 5, 31]] = True
    reach[1, 2, [32, 39]] = True
    reach[0, 1, 2] = True
    m = light_tiles.group_masks(reach, [(0, 3), (3, 40)])
    assert m[0, 0, 0, 0] == 1 and m[0, 0, 1, 0] == 4
    assert m[1, 0, 0, 0] == (1 << 2) | (1 << 28) and m[1, 0, 0, 1] == 0
    assert m[1, 1, 2, 0] == (1 << 29) and m[1, 1, 2, 1] == (1 << 4)


def test_bad_tile_size_is_a_clear_error(make_engine):
    with pytest.raises(HdfxError, match="light_tiles"):
        make_engine(None, light_tiles=12)


def test_lists_rebuilt_only_when_something_moved(make_engine, tmp_path):
    """The same frame again keeps the masks without a bounds pass; a light edit rebuilds."""
    stage = build_stage(tmp_path)
    e, first = _render(make_engine, stage, 16)
    t = e.main_pass.deferred.tiles
    assert (t.reused, t.uploads) == (0, 1)
    assert first.counters["light_tile_builds"] == 1
    assert 0 < first.counters["light_tile_entries_kept"] < \
        first.counters["light_tile_entries_total"]
    again = e.render(None, **SIZE)
    assert t.reused == 1 and "light_tile_builds" not in again.counters
    assert again.counters["light_tile_entries_kept"] == first.counters["light_tile_entries_kept"]
    assert np.array_equal(first.aovs["color"], again.aovs["color"])
    prim = e.stage.GetPrimAtPath("/SpotSoft")
    UsdLux.ShapingAPI(prim).GetShapingConeAngleAttr().Set(30.0)
    wider = e.render(None, **SIZE)
    assert t.reused == 1 and t.uploads == 2
    assert not np.array_equal(wider.aovs["color"], first.aovs["color"])


def test_one_light_per_group_skips_the_bounds_pass(make_engine, tmp_path):
    """A group of one light runs one trip in every tile anyway: its masks are all set and
    no bounds pass runs, with the same lighting program as for more spots (a program
    depends on light features, never on counts)."""
    def one_spot(stage):
        _box(stage, "/Floor", (-3, -3, -0.1), (3, 3, 0.0), (0.7, 0.7, 0.7))
        _spot(stage, "/Spot", (0.0, 0.0, 3.0), 15.0, 20.0)
    p = tmp_path / "one.usda"
    stage = Usd.Stage.CreateNew(str(p))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    one_spot(stage)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0.0, -5.0, 5.0))
    cam.AddRotateXYZOp().Set(Gf.Vec3f(45, 0, 0))
    stage.GetRootLayer().Save()
    e, one = _render(make_engine, str(p), 16)
    keys = [k for k in e.main_pass.programs_used if k.fragment == "deferred_lighting.frag.glsl"]
    assert keys and all(("LIGHT_TILES", 16) in k.defines for k in keys)
    t = e.main_pass.deferred.tiles
    assert t.uploads == 1 and t.boxes is None
    assert (t.masks[0, ..., 0] == 1).all() and not t.masks[0, ..., 1].any()
    _, off = _render(make_engine, str(p), 0)
    assert_same_picture(off.aovs["color"], one.aovs["color"])
