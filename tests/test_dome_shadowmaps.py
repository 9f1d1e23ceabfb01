"""The dome's own occlusion from a few shadow maps (RenderSettings.dome_occlusion =
"shadowmaps", passes/dome_shadows.py): contact darkening under a ball on a plane, closer to the
reference renderer's traced dome than without it; a room open at the top whose floor radiance
follows the reference (which "none" misses by far); the direction sets and their weights
against their closed forms; nothing compiled or allocated without a dome or in another mode;
maps rendered once for a static scene. Stages are real usd-core stages in tmp dirs; expected
values come from geometry, the reference renderer or the unoccluded image."""
from __future__ import annotations

import math

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade
from test_dome_occlusion import H, W, patch, pixel, stage, unoccluded_fraction

ROOM, WALL = 3.0, 3.0            # the room's half-width and wall height (open at the top)


def render(make_engine, path: str, mode: str, camera="/main_cam", **kw):
    engine = make_engine(path, samples=1, color_target="f4", dome_occlusion=mode, **kw)
    frame = engine.render(None, camera=camera, width=W, height=H)
    img = frame.aovs["color"]
    assert np.isfinite(img).all(), mode
    return engine, frame, img


def reference(make_engine, path: str, spp: int = 32) -> np.ndarray:
    pytest.importorskip("embreex")
    from hdfx.reference.integrator import ReferenceRenderer

    eng = make_engine(path, samples=1)
    return ReferenceRenderer(eng).render(None, camera="/main_cam", width=W, height=H, spp=spp,
                                         seed=1).aovs["color"]


def room_stage(tmp_path) -> str:
    """A 6 x 6 floor with four 3-unit walls, open at the top, under a uniform dome; the camera
    looks straight down through the opening and sees only floor (|x| < 2.5, |z| < 1.9)."""
    path = tmp_path / "room.usda"
    st = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(st, "Y")
    cam = UsdGeom.Camera.Define(st, "/main_cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0.0, 7.0, 0.0))
    cam.AddRotateXOp().Set(-90.0)
    cam.GetFocalLengthAttr().Set(30)
    mat = UsdShade.Material.Define(st, "/Looks/M")
    sh = UsdShade.Shader.Define(st, "/Looks/M/S")
    sh.CreateIdAttr("UsdPreviewSurface")
    sh.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.6)
    sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set((0.5, 0.5, 0.5))
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    a, h = ROOM, WALL
    pts = [(-a, 0, -a), (a, 0, -a), (a, 0, a), (-a, 0, a),
           (-a, h, -a), (a, h, -a), (a, h, a), (-a, h, a)]
    # Floor facing up; walls facing inwards.
    quads = [[0, 3, 2, 1], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
    m = UsdGeom.Mesh.Define(st, "/World/room")
    m.GetPointsAttr().Set(pts)
    m.GetFaceVertexCountsAttr().Set([4] * len(quads))
    m.GetFaceVertexIndicesAttr().Set([i for q in quads for i in q])
    m.GetSubdivisionSchemeAttr().Set("none")
    UsdShade.MaterialBindingAPI.Apply(m.GetPrim()).Bind(mat)
    UsdLux.DomeLight.Define(st, "/L").CreateIntensityAttr(1.0)
    st.Save()
    return str(path)


def square_view_factor(a: float, b: float, h: float) -> float:
    """View factor from a point to a parallel a x b rectangle at height h with one corner
    straight above it (Howell's catalogue, C-10)."""
    x, y = a / h, b / h
    return (x / math.sqrt(1 + x * x) * math.atan(y / math.sqrt(1 + x * x))
            + y / math.sqrt(1 + y * y) * math.atan(x / math.sqrt(1 + y * y))) / (2 * math.pi)


# ------------------------------------------------------------------ direction sets
def test_uniform_dome_directions_are_cosine_weighted():
    from hdfx.passes.dome_shadows import dome_directions

    for up_axis, up in (("Y", np.array([0.0, 1.0, 0.0])), ("Z", np.array([0.0, 0.0, 1.0]))):
        d, w = dome_directions(8, None, up_axis)
        assert d.shape == (8, 3) and np.allclose(np.linalg.norm(d, axis=1), 1.0)
        cos = d @ up
        assert cos.min() > 0.0
        # Stratified in cos^2 (Malley): cos^2 = 1 - (k + 1/2) / K, each once.
        assert np.allclose(np.sort(cos ** 2), np.sort(1.0 - (np.arange(8) + 0.5) / 8))
        # w ~ 1 / pdf = pi / cos: an up-facing receiver weighs every direction alike.
        assert abs(w.sum() - 1.0) < 1e-12
        assert np.allclose(w * cos, (w * cos).mean())


def test_textured_dome_directions_follow_its_luminance():
    from hdfx.materials.environment import Environment
    from hdfx.passes.dome_shadows import dome_directions

    px = np.full((64, 128, 3), 0.01, np.float32)
    px[48:, :, :] = 10.0                       # rows bottom to top: the top quarter is bright
    env = Environment(px, "latlong")
    d, w = dome_directions(8, env, "Y")
    # The bright band is latitude > 45 degrees (sin > 0.707); it holds > 99% of the power.
    assert (d[:, 1] > math.sin(math.radians(45.0)) - 1e-9).all(), d[:, 1]
    # Equal weights where the pdf is proportional to the luminance (to the filtered radiance
    # lookup's blend with the dark row for a sample at the band's edge).
    assert np.allclose(w, 1.0 / 8, rtol=0.02), w


# ------------------------------------------------------------------ images
def test_contact_darkening_and_closer_to_the_reference(tmp_path, make_engine):
    pytest.importorskip("flip_evaluator")
    from hdfx.reference.metrics import Comparer

    path = stage(tmp_path, "ball_plane")
    _, _, none = render(make_engine, path, "none")
    eng, f, sm = render(make_engine, path, "shadowmaps")
    near, far = (0.0, 0.0, 0.55), (2.5, 0.0, -1.5)
    rc_near, rc_far = pixel(f, near), pixel(f, far)
    assert none[rc_near][3] > 0.99 and none[rc_far][3] > 0.99
    ratio_near = patch(sm, rc_near) / patch(none, rc_near)
    ratio_far = patch(sm, rc_far) / patch(none, rc_far)
    assert patch(sm, rc_near) < 0.7 * patch(sm, rc_far), (ratio_near, ratio_far)
    # Eight directions resolve the ball's form factor coarsely: within 0.15 of exact.
    expect_near = unoccluded_fraction(math.hypot(*near[::2]))
    assert abs(ratio_near - expect_near) < 0.15, (ratio_near, expect_near)
    ref = reference(make_engine, path)
    cmp = Comparer(ref)
    flip_none, flip_sm = cmp.errors(none).flip_mean, cmp.errors(sm).flip_mean
    mae_none = float(np.abs(none[..., :3] - ref[..., :3]).mean())
    mae_sm = float(np.abs(sm[..., :3] - ref[..., :3]).mean())
    assert flip_sm < flip_none, (flip_sm, flip_none)
    assert mae_sm < mae_none, (mae_sm, mae_none)
    assert abs(patch(sm, rc_near, 2) - patch(ref, rc_near, 2)) < \
        abs(patch(none, rc_near, 2) - patch(ref, rc_near, 2))
    progs = [k for k in eng.registry.programs if ("HAS_DOME_SHADOWMAPS", True) in k.defines]
    assert progs and ("DOME_SHADOW_DIRECTIONS", 8) in progs[0].defines
    assert all(("HAS_DOME_OCCLUSION", True) not in k.defines for k in eng.registry.programs)
    assert not eng.registry.has_ao_targets           # the alternative to ssao, not both


def test_room_floor_follows_the_reference(tmp_path, make_engine):
    path = room_stage(tmp_path)
    _, _, none = render(make_engine, path, "none")
    _, _, sm = render(make_engine, path, "shadowmaps")
    assert (none[..., 3] > 0.99).all()               # only floor in view
    ref = reference(make_engine, path)
    floor_ref = float(ref[..., :3].mean())
    floor_none = float(none[..., :3].mean())
    floor_sm = float(sm[..., :3].mean())
    # The opening's view factor from the floor's centre (direct sky only; the reference adds
    # the walls' bounce): the traced floor is well below the unoccluded one.
    sky = 4.0 * square_view_factor(ROOM, ROOM, WALL)              # 0.554
    assert floor_ref < 0.8 * floor_none
    assert abs(floor_none / floor_ref - 1.0) > 0.30, (floor_none, floor_ref)
    assert abs(floor_sm / floor_ref - 1.0) < 0.15, (floor_sm, floor_ref, sky)
    centre = (H // 2, W // 2)
    assert abs(patch(sm, centre, 2) / patch(none, centre, 2) - sky) < 0.12


@pytest.mark.parametrize("light,mode", [("distant", "shadowmaps"), ("dome", "none"),
                                        ("dome", "ssao")])
def test_nothing_compiled_or_allocated_without_it(tmp_path, make_engine, light, mode):
    path = stage(tmp_path, f"{light}_{mode}", light=light)
    eng, f, img = render(make_engine, path, mode)
    assert img[..., :3].max() > 0.05
    for key in eng.registry.programs:
        assert ("HAS_DOME_SHADOWMAPS", True) not in key.defines, key.describe()
    assert not any("#dome_shadow" in s["light"] for s in f.shadows)
    maps = 1 if light == "distant" else 0            # the distant light's own map
    assert f.rebuilt["shadow_maps"] == maps, f.rebuilt


def test_static_scene_renders_the_maps_once(tmp_path, make_engine):
    path = stage(tmp_path, "static")
    eng = make_engine(path, samples=1, color_target="f4", dome_occlusion="shadowmaps",
                      dome_shadow_directions=5)
    counts = [eng.render(None, camera="/main_cam", width=W, height=H).rebuilt["shadow_maps"]
              for _ in range(3)]
    assert counts == [5, 0, 0], counts
    f = eng.render(None, camera="/main_cam", width=W, height=H)
    dome = [s for s in f.shadows if "#dome_shadow" in s["light"]]
    assert len(dome) == 5 and all(s["resolution"] == 512 and s["filter"] == "pcf"
                                  for s in dome)


def test_bad_direction_count(tmp_path, make_engine):
    from hdfx.errors import HdfxError

    path = stage(tmp_path, "bad")
    for k in (0, 17):
        with pytest.raises(HdfxError, match="dome_shadow_directions"):
            make_engine(path, dome_occlusion="shadowmaps", dome_shadow_directions=k)
