"""UsdSkel: the skinned character of usd_scenes/assets against ``UsdSkel.BakeSkinning`` of the
same stage (the baked points drawn by hdfx are the oracle), change tracking of skeleton
animation, skinned bounds, and the reference renderer on the same skinned points.

The character covers linear blend skinning (body, two influences a point), dual quaternion
(the arm), a rigid binding through a ``skel:joints`` subset with ``skel:geomBindTransform``
and a blend shape with an in-between (the head), and a Skeleton prim carrying a 0.5 scale."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from hdfx.engine import Engine, RenderSettings
from hdfx.reference.integrator import ReferenceRenderer
from pxr import Gf, Usd, UsdSkel

STAGE = Path(__file__).resolve().parents[1] / "usd_scenes" / "assets" / "skinned_character.usda"
SKINNED = ("/World/Character/Body", "/World/Character/Head", "/World/Character/ArmL")
FRAMES = (1, 7, 13, 20)


@pytest.fixture(scope="module")
def baked(tmp_path_factory):
    """The character with its skinning baked by usd-core, its SkelRoot made a plain Xform
    so that nothing skins it again."""
    d = tmp_path_factory.mktemp("baked")
    path = d / "baked.usda"
    shutil.copy(STAGE, path)
    stage = Usd.Stage.Open(str(path))
    assert UsdSkel.BakeSkinning(UsdSkel.Root(stage.GetPrimAtPath("/World/Character")),
                                Gf.Interval(1, 24))
    stage.GetPrimAtPath("/World/Character").SetTypeName("Xform")
    stage.GetRootLayer().Save()
    return path


def _render(make_engine, path, frames=FRAMES, **kw):
    eng = make_engine(path, samples=1, color_target="f4", **kw)
    out = {}
    for f in frames:
        frame = eng.render(f, camera="main_cam", width=160, height=120)
        out[f] = (frame.aovs["color"], frame.rebuilt, {p: _world(eng, p) for p in SKINNED},
                  _world_normals(eng, "/World/Character/Head"))
    return eng, out


def _world_normals(eng, path):
    mesh = eng.index.rprims[path]
    n = mesh.geometry.normals.astype(np.float64) @ np.linalg.inv(mesh.transform[:3, :3])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _world(eng, path):
    """World positions of a mesh's vertices (a rigid bake moves the prim, not its points)."""
    mesh = eng.index.rprims[path]
    p = mesh.geometry.positions.astype(np.float64)
    return p @ mesh.transform[:3, :3].T + mesh.transform[:3, 3]


def test_skinning_matches_bake_skinning(make_engine, baked):
    _, ours = _render(make_engine, STAGE)
    _, oracle = _render(make_engine, baked)
    for f in FRAMES:
        for p in SKINNED:
            a, b = ours[f][2][p], oracle[f][2][p]
            world = np.abs(b).max()
            assert np.abs(a - b).max() < 1e-5 * max(world, 1.0), (f, p, np.abs(a - b).max())
        # the head's authored normals are skinned (the bake moves its prim instead)
        assert np.abs(ours[f][3] - oracle[f][3]).max() < 1e-5, f
        ca, cb = ours[f][0], oracle[f][0]
        assert ca[..., 3].mean() > 0.3                       # the frame is not empty
        assert np.abs(ca - cb).max() < 2e-3, (f, np.abs(ca - cb).max())


def test_unskinned_bind_pose_differs(make_engine, baked, tmp_path):
    """Sanity: the skinned frames are not the bind pose (what hdfx drew before UsdSkel)."""
    path = tmp_path / "unbound.usda"
    shutil.copy(STAGE, path)
    stage = Usd.Stage.Open(str(path))
    stage.GetPrimAtPath("/World/Character").SetTypeName("Xform")
    stage.GetRootLayer().Save()
    _, bind = _render(make_engine, path, frames=(13,))
    _, ours = _render(make_engine, STAGE, frames=(13,))
    # the skeleton carries a 0.5 scale: unskinned, the body is twice as tall
    h_bind = np.ptp(bind[13][2]["/World/Character/Body"][:, 1])
    h_ours = np.ptp(ours[13][2]["/World/Character/Body"][:, 1])
    assert h_bind > 1.6 * h_ours
    assert np.abs(bind[13][0] - ours[13][0]).max() > 0.2


def test_skeleton_animation_updates_vertex_data_only(make_engine):
    eng, frames = _render(make_engine, STAGE, frames=(1, 2, 3, 4))
    for f in (2, 3, 4):
        rebuilt = frames[f][1]
        assert rebuilt["programs"] == 0 and rebuilt["textures"] == 0, rebuilt
        assert rebuilt["buffers"] == len(SKINNED), rebuilt        # the ground stays
    varying = {p: bits for p, bits in eng.delegate.time_index.items()} \
        if isinstance(eng.delegate.time_index, dict) else {}
    assert all(p in varying for p in SKINNED)
    assert "/World/Ground" not in varying


def test_skinned_bounds_follow_the_pose(make_engine):
    eng = make_engine(STAGE, samples=1)
    boxes = []
    for f in (1, 13):
        eng.render(f, camera="main_cam", width=80, height=60)
        mesh = eng.index.rprims["/World/Character/ArmL"]
        items = eng.index.draw_items
        lo, hi = mesh.geometry.local_extent
        assert np.all(mesh.geometry.positions >= lo - 1e-6)
        assert np.all(mesh.geometry.positions <= hi + 1e-6)
        boxes.append(items.scene_bounds().copy())
    assert not np.allclose(boxes[0], boxes[1])          # the raised arm moves the bounds


def test_subdivided_skinned_mesh_reuses_its_stencils(make_engine):
    eng, frames = _render(make_engine, STAGE, frames=(1, 2, 3), complexity="medium")
    builds = eng.delegate.refiner_builds
    assert builds == 2                          # body and arm, once each
    assert frames[3][1]["programs"] == 0
    # refined: four times the quads of the cage
    assert len(eng.index.rprims["/World/Character/Body"].geometry.triangles) > 4 * 2 * 64


def test_reference_renderer_draws_the_skinned_points(tmp_path):
    eng = Engine(settings=RenderSettings(samples=1))
    eng.open(str(STAGE))
    try:
        gl = eng.render(13, camera="main_cam", width=64, height=48).aovs["color"]
        ref = ReferenceRenderer(eng).render(13, camera="main_cam", width=64, height=48,
                                            spp=1, seed=1).aovs["color"]
    finally:
        eng.close()
    a, b = gl[..., 3] > 0.5, ref[..., 3] > 0.5
    assert (a & b).sum() / max((a | b).sum(), 1) > 0.97


def test_authored_normals_are_skinned_like_bake_skinning(make_engine, tmp_path):
    """The body with authored vertex normals (subdivisionScheme none): its linear-blend
    skinned normals against the ones UsdSkel.BakeSkinning writes."""
    from pxr import UsdGeom, Vt

    src = tmp_path / "normals.usda"
    shutil.copy(STAGE, src)
    stage = Usd.Stage.Open(str(src))
    body = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Character/Body"))
    body.CreateSubdivisionSchemeAttr("none")
    pts = np.array(body.GetPointsAttr().Get(), np.float64)
    radial = pts * np.array([1.0, 0.0, 1.0])
    radial[:, 1] = 0.3                                   # tilted, not plain radial
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    body.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(radial.astype(np.float32)))
    body.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    stage.GetRootLayer().Save()
    baked = tmp_path / "normals_baked.usda"
    shutil.copy(src, baked)
    bstage = Usd.Stage.Open(str(baked))
    assert UsdSkel.BakeSkinning(UsdSkel.Root(bstage.GetPrimAtPath("/World/Character")),
                                Gf.Interval(1, 24))
    bstage.GetPrimAtPath("/World/Character").SetTypeName("Xform")
    bstage.GetRootLayer().Save()
    ours = make_engine(src, samples=1)
    oracle = make_engine(baked, samples=1)
    for f in (7, 20):
        for e in (ours, oracle):
            e.render(f, camera="main_cam", width=32, height=24)
        a = _world_normals(ours, "/World/Character/Body")
        b = _world_normals(oracle, "/World/Character/Body")
        assert np.abs(a - b).max() < 1e-4, (f, np.abs(a - b).max())
        # and they moved: not the bind-pose normals
        assert np.abs(a - radial[np.asarray(body.GetFaceVertexIndicesAttr().Get())]).max() > 0.1


def test_live_edit_of_the_animation_reskins(make_engine, tmp_path):
    """A USD-API edit of the SkelAnimation reaches the next render as vertex data of the
    skinned meshes only."""
    from pxr import Vt

    src = tmp_path / "live.usda"
    shutil.copy(STAGE, src)
    eng = make_engine(src, samples=1)
    eng.render(5, camera="main_cam", width=48, height=36)
    before = _world(eng, "/World/Character/ArmL").copy()
    anim = UsdSkel.Animation(eng.stage.GetPrimAtPath("/World/Character/Skel/Anim"))
    rot = list(anim.GetRotationsAttr().Get(5))
    rot[3] = Gf.Quatf(1, 0, 0, 0)                        # the arm back to rest
    anim.GetRotationsAttr().Set(Vt.QuatfArray(rot), 5)
    f = eng.render(5, camera="main_cam", width=48, height=36)
    after = _world(eng, "/World/Character/ArmL")
    assert np.abs(after - before).max() > 0.05
    assert f.rebuilt["programs"] == 0 and f.rebuilt["textures"] == 0
    assert 1 <= f.rebuilt["buffers"] <= len(SKINNED)
