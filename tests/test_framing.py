"""Framing without a camera: the projection of the draw items' boxes fits the frame (usdview's
frame-all with its 1.1 frame fit), so a large ground plane does not shrink the subject to a
few pixels as a bounding sphere did."""
from __future__ import annotations

import numpy as np
from hdfx.camera import FRAME_FIT, camera_state, framing_camera
from pxr import Gf, Usd, UsdGeom


def _ndc(state, pts):
    h = np.c_[pts, np.ones(len(pts))] @ (state.projection @ state.view).T
    return h[:, :3] / h[:, 3:4], h[:, 3]


def _corners(boxes):
    sel = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)], bool)
    return np.where(sel[None], boxes[:, 1:2], boxes[:, 0:1]).reshape(-1, 3)


def _sphere_distance(bounds, fov=30.0):
    """What the old sphere framing gave: radius / sin(half fov) * 1.05."""
    r = 0.5 * np.linalg.norm(bounds[1] - bounds[0])
    return r / np.sin(np.radians(fov) / 2) * 1.05


def test_corners_fit_tightly_with_the_frame_fit():
    rng = np.random.default_rng(4)
    for up in ("Y", "Z"):
        for aspect in (0.5, 1.0, 16 / 9):
            lo = rng.uniform(-5, 5, (6, 3))
            boxes = np.stack([lo, lo + rng.uniform(0.1, 4, (6, 3))], 1)
            w, h = (int(round(200 * aspect)), 200)
            state = camera_state(framing_camera(boxes, w / h, up), w, h, "<f>")
            ndc, wclip = _ndc(state, _corners(boxes))
            assert np.all(wclip > 0)                       # all in front of the camera
            assert np.all(np.abs(ndc[:, :2]) <= 1 / FRAME_FIT + 1e-6)
            assert np.all((ndc[:, 2] > -1) & (ndc[:, 2] < 1))   # inside near/far
            # tight: on one image axis the extreme corners touch the fitted frame both sides
            ext = [max(ndc[:, k].max(), -ndc[:, k].min()) for k in (0, 1)]
            k = int(np.argmax(ext))
            assert abs(ndc[:, k].max() - 1 / FRAME_FIT) < 1e-3
            assert abs(ndc[:, k].min() + 1 / FRAME_FIT) < 1e-3


def _old_sphere_camera(bounds, aspect):
    """The framing hdfx had before: a bounding sphere at radius / sin(half fov) * 1.05."""
    centre = 0.5 * (bounds[0] + bounds[1])
    radius = 0.5 * np.linalg.norm(bounds[1] - bounds[0])
    cam = Gf.Camera()
    cam.horizontalAperture, cam.verticalAperture = 36.0, 36.0 / aspect
    half = np.radians(min(30.0, 30.0 * aspect)) * 0.5
    cam.focalLength = 0.5 * min(36.0, 36.0 / aspect) / np.tan(half)
    dist = radius / np.sin(half) * 1.05
    d = np.array([0.3, 0.45, 1.0]) / np.linalg.norm([0.3, 0.45, 1.0])
    view = Gf.Matrix4d().SetLookAt(Gf.Vec3d(*(centre + d * dist)), Gf.Vec3d(*centre),
                                   Gf.Vec3d(0, 1, 0))
    cam.transform = view.GetInverse()
    cam.clippingRange = Gf.Range1f(dist * 0.01, dist * 3)
    return cam


def test_ground_plane_no_longer_dominates(make_engine, tmp_path):
    """A 40 x 40 ground plane with a 2-unit cube: the cube covers over twice the pixels
    of the old sphere framing, and the plane still fits the frame."""
    path = tmp_path / "ground.usda"
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    ground = UsdGeom.Mesh.Define(stage, "/Ground")
    ground.CreatePointsAttr([(-20, 0, -20), (20, 0, -20), (20, 0, 20), (-20, 0, 20)])
    ground.CreateFaceVertexCountsAttr([4])
    ground.CreateFaceVertexIndicesAttr([0, 3, 2, 1])
    ground.CreateSubdivisionSchemeAttr("none")
    cube = UsdGeom.Cube.Define(stage, "/Cube")
    cube.AddTranslateOp().Set(Gf.Vec3d(0, 1, 0))
    stage.GetRootLayer().Save()
    engine = make_engine(path, samples=1)
    w, h = 160, 120
    ids = engine.render(None, width=w, height=h, aovs=("primId",)).aovs["primId"][..., 0]
    names = engine.prim_id_map()
    cube_id = [i for i, p in names.items() if p == "/Cube"][0]
    ground_id = [i for i, p in names.items() if p == "/Ground"][0]
    old = camera_state(_old_sphere_camera(engine.index.draw_items.scene_bounds(), w / h),
                       w, h, "<old>")
    old_ids = engine.render(None, camera=(old.view, old.projection), width=w, height=h,
                            aovs=("primId",)).aovs["primId"][..., 0]
    new_px, old_px = int((ids == cube_id).sum()), int((old_ids == cube_id).sum())
    assert old_px > 0 and new_px > 2 * old_px, (new_px, old_px)
    # the whole plane is in frame: a margin of empty pixels on the left and right
    cols = np.flatnonzero((ids == ground_id).any(0))
    assert cols.min() > 0 and cols.max() < w - 1
    assert cols.max() - cols.min() > 0.8 * w            # and it spans the frame (tight)
