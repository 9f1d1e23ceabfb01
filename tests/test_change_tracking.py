"""Change tracking counts: held keys dirty nothing, a deforming mesh uploads only its own
buffers, a transform-only animation compiles and uploads nothing after frame 1."""
from __future__ import annotations

from pxr import Gf, Usd, UsdGeom, Vt


def build(tmp_path):
    p = tmp_path / "anim.usda"
    stage = Usd.Stage.CreateNew(str(p))
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(10)
    held = UsdGeom.Cube.Define(stage, "/Held")
    op = held.AddTranslateOp()
    for t, x in ((1, -2.0), (5, -2.0), (10, -1.0)):     # held from 1 to 5, moves after
        op.Set(Gf.Vec3d(x, 0, 0), Usd.TimeCode(t))
    static = UsdGeom.Cube.Define(stage, "/Static")
    static.AddTranslateOp().Set(Gf.Vec3d(2, 0, 0))
    wave = UsdGeom.Mesh.Define(stage, "/Wave")
    wave.CreateFaceVertexCountsAttr([4])
    wave.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    pts = wave.CreatePointsAttr()
    for t in range(1, 11):
        h = 0.1 * t
        pts.Set(Vt.Vec3fArray([(-1, -1, 0), (1, -1, 0), (1, 1, h), (-1, 1, 0)]),
                Usd.TimeCode(t))
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 12))
    stage.GetRootLayer().Save()
    return p


def test_counts_per_frame(make_engine, tmp_path):
    engine = make_engine(build(tmp_path), samples=1)
    frames = {t: engine.render(t, camera="/cam", width=32, height=32) for t in range(1, 8)}
    assert frames[1].rebuilt["buffers"] == 3 and frames[1].rebuilt["programs"] >= 1
    for t in range(2, 8):
        f = frames[t]
        # Only the deforming mesh re-uploads its vertex data; nothing compiles.
        assert f.rebuilt == {"programs": 0, "textures": 0, "buffers": 1, "shadow_maps": 0}, t
    # The held cube's rows are not re-uploaded from 2 to 5; from 6 on it moves.
    uploads = {t: frames[t].counters.get("instance_uploads", 0) for t in range(2, 8)}
    assert [uploads[t] for t in (2, 3, 4, 5)] == [0, 0, 0, 0]
    assert [uploads[t] for t in (6, 7)] == [1, 1]


def test_held_key_frames_match_a_fresh_render(make_engine, tmp_path):
    path = build(tmp_path)
    a = make_engine(path, samples=1)
    seq = [a.render(t, camera="/cam", width=32, height=32).aovs["color"] for t in (1, 3, 7)]
    for t, img in zip((1, 3, 7), seq):
        fresh = make_engine(path, samples=1).render(t, camera="/cam", width=32, height=32)
        assert (fresh.aovs["color"] == img).all(), t
