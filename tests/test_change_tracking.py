"""Change tracking counts: held keys dirty nothing, a deforming mesh uploads only its own
buffers, a transform-only animation compiles and uploads nothing after frame 1."""
from __future__ import annotations

import numpy as np
import pytest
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


def material_stage(tmp_path, name, fill):
    from pxr import Sdf, UsdShade

    p = tmp_path / name
    stage = Usd.Stage.CreateNew(str(p))
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(22)
    mesh = UsdGeom.Mesh.Define(stage, "/Plate")
    mesh.CreatePointsAttr([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)])
    mesh.CreateFaceVertexCountsAttr([4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                            UsdGeom.Tokens.vertex).Set(
        [(0, 0), (1, 0), (1, 1), (0, 1)])
    mat = UsdShade.Material.Define(stage, "/M")
    ps = UsdShade.Shader.Define(stage, "/M/PS")
    ps.CreateIdAttr("UsdPreviewSurface")
    fill(stage, ps)
    mat.CreateSurfaceOutput().ConnectToSource(ps.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 6))
    stage.GetRootLayer().Save()
    return p


def surface_programs(engine):
    """The material programs: forward effects, or G-buffer ones on the deferred path."""
    return [r for r in engine.registry.programs.values()
            if r.key.fragment in ("preview_surface.frag.glsl", "gbuffer.frag.glsl")]




@pytest.mark.parametrize("mode,programs", [("union", 1), ("segment", 2)])
def test_animated_clearcoat_specialisation(make_engine, tmp_path, mode, programs):
    from pxr import Sdf

    def fill(stage, ps):
        cc = ps.CreateInput("clearcoat", Sdf.ValueTypeNames.Float)
        cc.Set(0.0, Usd.TimeCode(1))
        cc.Set(0.5, Usd.TimeCode(5))
        ps.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.3)
    engine = make_engine(material_stage(tmp_path, f"cc_{mode}.usda", fill), samples=1,
                         specialisation=mode)
    times = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    entries = engine.prepare_range(times)
    assert entries == [{"material": "/M", "mode": mode, "times": 6}]
    for t in times:
        engine.render(t, camera="/cam", width=24, height=24)
    progs = surface_programs(engine)
    assert len(progs) == programs
    if mode == "union":          # clearcoat compiled in from frame 1 on
        assert ("HAS_CLEARCOAT", True) in progs[0].key.defines


def test_animated_roughness_recompiles_nothing(make_engine, tmp_path):
    from pxr import Sdf

    def fill(stage, ps):
        r = ps.CreateInput("roughness", Sdf.ValueTypeNames.Float)
        for t in range(1, 23):
            r.Set(t / 22.0, Usd.TimeCode(t))
    engine = make_engine(material_stage(tmp_path, "rough.usda", fill), samples=1)
    frames = [engine.render(t, camera="/cam", width=24, height=24) for t in range(1, 23)]
    assert sum(f.rebuilt["programs"] for f in frames[1:]) == 0
    assert all(f.counters.get("material_updates", 0) == 1 for f in frames[1:])
    assert not np.array_equal(frames[0].aovs["color"], frames[-1].aovs["color"])


def test_texture_sequence_loads_each_file_once(make_engine, tmp_path):
    import OpenImageIO as oiio
    from pxr import Sdf, UsdShade

    for i in range(11):
        img = np.full((4, 4, 3), 20 * i, np.uint8)
        out = oiio.ImageOutput.create(str(tmp_path / f"seq.{i:02d}.png"))
        out.open(str(tmp_path / f"seq.{i:02d}.png"), oiio.ImageSpec(4, 4, 3, "uint8"))
        out.write_image(img)
        out.close()

    def fill(stage, ps):
        tex = UsdShade.Shader.Define(stage, "/M/Tex")
        tex.CreateIdAttr("UsdUVTexture")
        f = tex.CreateInput("file", Sdf.ValueTypeNames.Asset)
        for t in range(1, 23):          # a new file every second frame: 11 files
            f.Set(Sdf.AssetPath(str(tmp_path / f"seq.{(t - 1) // 2:02d}.png")),
                  Usd.TimeCode(t))
        ps.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
            tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
    engine = make_engine(material_stage(tmp_path, "seq.usda", fill), samples=1)
    frames = [engine.render(t, camera="/cam", width=24, height=24) for t in range(1, 23)]
    assert sum(f.rebuilt["textures"] for f in frames) == 11
    assert [f.rebuilt["textures"] for f in frames[:4]] == [1, 0, 1, 0]
    assert sum(f.rebuilt["programs"] for f in frames[1:]) == 0


def test_untracked_mode_rebuilds_everything_and_matches(make_engine, tmp_path):
    """The benchmark's baseline: the same images, with every buffer re-uploaded and every
    program rebuilt each frame."""
    path = build(tmp_path)
    tracked = make_engine(path, samples=1)
    untracked = make_engine(path, samples=1, change_tracking=False)
    for t in (1, 2, 3):
        a = tracked.render(t, camera="/cam", width=32, height=32)
        b = untracked.render(t, camera="/cam", width=32, height=32)
        assert np.array_equal(a.aovs["color"], b.aovs["color"]), t
        assert b.rebuilt["buffers"] == 3 and b.rebuilt["programs"] >= 1
