"""The render summary's clipping note: one warning when more than 5 % of a frame's covered
pixels clip, none for a frame that does not."""
from __future__ import annotations

from pxr import Gf, Usd, UsdGeom, UsdLux


def _stage(path, intensity):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    plate = UsdGeom.Mesh.Define(stage, "/Plate")
    plate.CreatePointsAttr([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)])
    plate.CreateFaceVertexCountsAttr([4])
    plate.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    plate.CreateSubdivisionSchemeAttr("none")
    plate.CreateDisplayColorAttr([(0.8, 0.8, 0.8)])
    sun = UsdLux.DistantLight.Define(stage, "/Sun")
    sun.CreateIntensityAttr(intensity)
    sun.CreateNormalizeAttr(True)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 4))
    stage.GetRootLayer().Save()
    return path


def test_clipping_note_once_when_over_five_percent(make_engine, tmp_path):
    bright = make_engine(_stage(tmp_path / "bright.usda", 20.0), samples=1, color_target="f4")
    for t in (1, 2):
        c = bright.render(t, camera="/cam", width=48, height=48).aovs["color"]
    covered = c[..., 3] > 0
    assert (c[..., :3].max(-1)[covered] > 1).mean() > 0.05
    notes = [w for w in bright.warnings if "clip" in w]
    assert len(notes) == 1 and "README" in notes[0], bright.warnings
    dim = make_engine(_stage(tmp_path / "dim.usda", 0.5), samples=1, color_target="f4")
    c = dim.render(None, camera="/cam", width=48, height=48).aovs["color"]
    assert c[..., :3].max() < 1.0
    assert not [w for w in dim.warnings if "clip" in w]
