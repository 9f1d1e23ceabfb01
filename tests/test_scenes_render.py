"""Renders of the analytic test stages in usd_scenes/tests, checked against the numbers their
README derives from the camera formulas (not from hdfx). No MSAA, so every pixel is sampled
at its centre and coverage counts are exact up to pixels on an edge."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import TEST_SCENES


def render(make_engine, name, size=(200, 200), camera=None, t=None, aovs=("color",), **kw):
    kw.setdefault("samples", 1)
    kw.setdefault("shading", "unlit")     # exact authored colours: geometry checks
    engine = make_engine(TEST_SCENES / name, **kw)
    frame = engine.render(t, camera=camera, width=size[0], height=size[1], aovs=aovs)
    return engine, frame


def covered(frame):
    return frame.aovs["color"][..., 3] > 0.5


def colour_mask(frame, rgb, tol=0.02):
    c = frame.aovs["color"]
    a = np.maximum(c[..., 3:4], 1e-6)
    straight = c[..., :3] / a
    return covered(frame) & (np.abs(straight - np.asarray(rgb, float)).max(axis=2) < tol)


def bbox(mask):
    ys, xs = np.nonzero(mask)
    return xs.min(), xs.max() + 1, ys.min(), ys.max() + 1


def test_known_cube_perspective_and_ortho(make_engine):
    _, persp = render(make_engine, "cube_known.usda", camera="/cam_persp")
    m = covered(persp)
    # x, y in [46.976, 153.024]: pixel centres 47.5 .. 152.5 inside -> 106 x 106.
    assert bbox(m) == (47, 153, 47, 153)
    assert m.sum() == 106 * 106
    _, ortho = render(make_engine, "cube_known.usda", camera="/cam_ortho")
    m = covered(ortho)
    assert bbox(m) == (50, 150, 50, 150) and m.sum() == 10000


def test_depth_aov_is_camera_distance(make_engine):
    _, f = render(make_engine, "cube_known.usda", camera="/cam_persp", aovs=("color", "depth"))
    d = f.aovs["depth"][..., 0]
    # The front face is the plane z=1, 9 units in front of the camera at (0,0,10):
    # distance = 9 / cos(angle off axis) at each pixel.
    ys, xs = np.nonzero(covered(f))
    half = 20.955 / 2 / 50
    u = ((xs + 0.5) / 200 * 2 - 1) * half
    v = (1 - (ys + 0.5) / 200 * 2) * half
    want = 9 * np.sqrt(1 + u * u + v * v)
    assert np.abs(d[ys, xs] - want).max() < 2e-3
    assert (d[~covered(f)] == 0).all()


def test_zup_equals_yup_twin(make_engine):
    _, y = render(make_engine, "cube_yup.usda")
    _, z = render(make_engine, "cube_zup.usda")
    assert covered(y).sum() > 2000
    assert np.abs(y.aovs["color"] - z.aovs["color"]).max() < 2e-3


def test_concave_polygon_area(make_engine):
    _, f = render(make_engine, "concave_polygon.usda")
    m = covered(f)
    # The arrow tip and head corners touch pixel edges exactly: allow one pixel there.
    assert np.abs(np.subtract(bbox(m), (20, 180, 40, 160))).max() <= 1
    assert abs(int(m.sum()) - 7200) <= 40       # edge pixels of the slanted head
    # The tail notch at (-2,0)..(-1.5,0) is empty: pixel (25, 100) is world (-1.875, 0).
    assert not m[100, 25]
    # A naive fan from vertex 0 would cover the region beside the neck; it must be empty.
    assert not m[40 + 5, 100 + 5]


def test_holes_area_and_positions(make_engine):
    _, f = render(make_engine, "holes.usda")
    m = covered(f)
    assert m.sum() == 20800
    for x0, x1, y0, y1 in ((60, 100, 140, 180), (100, 140, 100, 140), (20, 60, 20, 60)):
        assert not m[y0:y1, x0:x1].any()


def test_facevarying_seam_is_sharp(make_engine):
    _, f = render(make_engine, "facevarying_seam.usda")
    regions = {"red": ((50, 100, 40, 90), (1, 0, 0)), "blue": ((100, 150, 40, 90), (0, 0, 1)),
               "green": ((50, 100, 110, 160), (0, 1, 0)),
               "yellow": ((100, 150, 110, 160), (1, 1, 0))}
    for name, ((x0, x1, y0, y1), rgb) in regions.items():
        assert colour_mask(f, rgb)[y0:y1, x0:x1].all(), name


def test_left_handed_winding_with_culling(make_engine):
    _, f = render(make_engine, "left_handed.usda")
    m = covered(f)
    assert m[10:90, 10:90].all()                # RightHandedCCW, red
    assert m[110:190, 110:190].all()            # LeftHandedCW, green
    assert not m[10:90, 110:190].any()          # RightHandedCW culled
    assert not m[110:190, 10:90].any()          # LeftHandedCCW culled
    assert colour_mask(f, (0, 1, 0))[110:190, 110:190].all()


def test_aperture_offset_shifts_image(make_engine):
    _, a = render(make_engine, "aperture_offset.usda", camera="/cam")
    _, b = render(make_engine, "aperture_offset.usda", camera="/cam_offset")

    def centre(f):
        ys, xs = np.nonzero(covered(f))
        return xs.mean() + 0.5, ys.mean() + 0.5

    (ax, ay), (bx, by) = centre(a), centre(b)
    assert ax == pytest.approx(100, abs=0.5) and ay == pytest.approx(100, abs=0.5)
    assert bx - ax == pytest.approx(-19.089, abs=0.6)
    assert by - ay == pytest.approx(-9.544, abs=0.6)
    assert covered(a).sum() == covered(b).sum() or abs(
        int(covered(a).sum()) - int(covered(b).sum())) < 100


def test_orthographic_footprint(make_engine):
    _, f = render(make_engine, "ortho_footprint.usda", size=(160, 120))
    m = covered(f)
    assert bbox(m) == (60, 120, 30, 70) and m.sum() == 2400
    # Only the width given: the height follows the aperture ratio (80 x 60 -> 4:3).
    engine = make_engine(TEST_SCENES / "ortho_footprint.usda", samples=1)
    g = engine.render(None, width=320)
    assert (g.width, g.height) == (320, 240)
    assert covered(g).sum() == 2400 * 4


def test_composition_reference_payload_variant_inherits(make_engine):
    engine, f = render(make_engine, "composition/shot.usda")
    paths = set(engine.index.rprims)
    assert "/World/AssetRef/Geo" in paths and "/World/PayloadGeo/Pyramid" in paths
    checks = [(16.49, (0.5, 0.5, 0.5)), (49.89, (0, 1, 0)), (83.30, (1, 1, 0)),
              (116.70, (1, 0.5, 0)), (150.11, (0.5, 0, 1)), (183.51, (1, 0.5, 0))]
    for px, rgb in checks:
        x, y = int(px), 100
        assert colour_mask(f, rgb, tol=0.05)[y - 3:y + 3, x - 3:x + 3].all(), (px, rgb)


def test_point_instancer_and_native_instances(make_engine):
    engine, f = render(make_engine, "instancing.usda", aovs=("color", "primId"))
    items = engine.index.draw_items
    # 11 visible PointInstancer copies + 5 native instances, from 3 meshes' buffers.
    assert items.instance_count == 16
    assert len(engine.registry.meshes) == 3
    assert f.rebuilt["buffers"] == 3
    m = covered(f)
    centres = [(49.89, 49.89), (83.30, 49.89), (116.70, 49.89), (150.11, 49.89),
               (49.89, 83.30), (116.70, 83.30), (150.11, 83.30), (49.89, 116.70),
               (83.30, 116.70), (116.70, 116.70), (150.11, 116.70)]
    for x, y in centres:
        assert m[int(y), int(x)], (x, y)
    assert not m[83, 83]                          # id 5 is in invisibleIds
    ids = f.aovs["primId"][..., 0]
    names = engine.prim_id_map()
    cube = {k for k, v in names.items() if v.endswith("Prototypes/Cube")}
    pyramid = {k for k, v in names.items() if v.endswith("Prototypes/Pyramid")}
    assert ids[49, 49] in cube and ids[49, 83] in pyramid
    native_y = int(100 + 16.704 * 3)
    for x in (33.19, 66.60, 100.0, 133.40, 166.81):
        assert colour_mask(f, (0, 1, 0))[native_y, int(x)], x


def test_instance_rotation_and_scale(make_engine):
    """Instance 10 (cube, scale 1.0, 300 deg about Z) at (1,-1): its screen footprint is a
    rotated square of side 16.704 px: area 279 px, and its corners sit off the axes."""
    _, f = render(make_engine, "instancing.usda", size=(400, 400))
    m = covered(f)
    cx, cy = 2 * 116.70, 2 * 116.70
    win = m[int(cy) - 25:int(cy) + 25, int(cx) - 25:int(cx) + 25]
    side = 2 * 16.704 * 1.0 * 20 / 19.5        # front face at z=+0.5: slightly closer
    assert abs(win.sum() - side * side) < 0.06 * side * side
    ys, xs = np.nonzero(win)
    # A square rotated by 300 deg (= -60) spans side*(cos30+sin30) in x.
    span = xs.max() - xs.min() + 1
    assert abs(span - side * (np.cos(np.radians(30)) + np.sin(np.radians(30)))) < 2.5


def test_visibility_animation(make_engine):
    engine = make_engine(TEST_SCENES / "visibility_anim.usda", samples=1, shading="unlit")
    for t in range(1, 9):
        f = engine.render(t, width=200, height=200)
        red = colour_mask(f, (1, 0, 0))[75:125, 140:185].mean()
        green = colour_mask(f, (0, 1, 0))[75:125, 15:60].mean()
        assert green > 0.95
        assert (red > 0.95) if t not in (3, 4, 5) else (red == 0), t


@pytest.mark.parametrize("purposes,visible", [
    (("render",), {"white", "green"}),
    (("proxy",), {"white", "blue"}),
    (("render", "proxy", "guide"), {"white", "green", "blue", "yellow"}),
])
def test_purpose_filtering(make_engine, purposes, visible):
    _, f = render(make_engine, "purposes.usda", purposes=purposes)
    colours = {"white": (33.19, (1, 1, 1)), "green": (77.73, (0, 1, 0)),
               "blue": (122.27, (0, 0, 1)), "yellow": (166.81, (1, 1, 0))}
    shown = {n for n, (x, rgb) in colours.items() if colour_mask(f, rgb)[100, int(x)]}
    assert shown == visible


def test_bad_meshes_are_skipped_and_named(make_engine):
    for name, bad in (("bad/nan_points.usda", "/World/NanPoints"),
                      ("bad/bad_indices.usda", "/World/BadIndices")):
        engine, f = render(make_engine, name)
        assert sum(bad in w for w in engine.warnings) == 1, engine.warnings
        assert np.isfinite(f.aovs["color"]).all()
        assert colour_mask(f, (0, 1, 0)).sum() > 1000      # the good quad renders
        assert not colour_mask(f, (1, 0, 0)).any()


def test_many_static_prims_do_no_work_when_nothing_changed(make_engine):
    engine = make_engine(TEST_SCENES / "many_prims.usda", samples=1)
    first = engine.render(1, width=300, height=200)
    assert first.rebuilt["buffers"] == 1000
    assert engine.index.draw_items.instance_count == 1000
    for t in (2, 3, 10):
        f = engine.render(t, width=300, height=200)
        assert f.rebuilt == {"programs": 0, "textures": 0, "buffers": 0, "shadow_maps": 0}
        assert f.counters.get("instance_uploads", 0) == 0
    report, _ = engine.sync(11)
    assert report.total == 0
    assert f.draw_calls == 1          # 1,000 prims in one indirect multi-draw
