"""Light files (RectLight texture:file, IES profiles, dome maps) load in the registry's commit,
once per content (textures/light_files.py), and upload only when the content a table holds
changes (ResourceRegistry.commit_lights): an animated intensity reads and uploads nothing
after frame 1, a texture switch reads the new file once and uploads the array once, and
the frames match a fresh engine's."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import OpenImageIO as oiio
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux
from stages import quad

DOWNLIGHT = Path(__file__).resolve().parents[1] / "usd_scenes" / "tests" / "downlight.ies"


def write_exr(path, px):
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(px.shape[1], px.shape[0], 3, "float"))
    out.write_image(np.asarray(px, np.float32))
    out.close()


def build(tmp_path, shared=False, dome=False):
    """A Lambert plate under a textured rect light (red texture at frames 1-2, blue from
    3), an IES sphere light, both with animated intensity; ``shared``: a second rect light
    with the same file; ``dome``: a textured dome with animated intensity."""
    red = np.zeros((8, 8, 3))
    red[..., 0] = 1.0
    blue = np.zeros((8, 8, 3))
    blue[..., 2] = 1.0
    write_exr(tmp_path / "red.exr", red)
    write_exr(tmp_path / "blue.exr", blue)
    p = tmp_path / "lights.usda"
    st = Usd.Stage.CreateNew(str(p))
    quad(st, "/Plate", -2, 2, -2, 2, 0, {"roughness": ("Float", 1.0)})
    for i, name in enumerate(("/Panel", "/Panel2") if shared else ("/Panel",)):
        r = UsdLux.RectLight.Define(st, name)
        r.CreateWidthAttr(1.0)
        r.CreateHeightAttr(1.0)
        f = r.CreateTextureFileAttr()
        f.Set(Sdf.AssetPath(str(tmp_path / "red.exr")), Usd.TimeCode(1))
        if not shared:
            f.Set(Sdf.AssetPath(str(tmp_path / "blue.exr")), Usd.TimeCode(3))
        for t in (1, 2, 3, 4):
            r.CreateIntensityAttr().Set(2.0 + t, Usd.TimeCode(t))
        UsdLux.ShadowAPI.Apply(r.GetPrim()).CreateShadowEnableAttr(False)
        r.AddTranslateOp().Set(Gf.Vec3d(i, 0, 1))
    s = UsdLux.SphereLight.Define(st, "/Lamp")
    s.CreateRadiusAttr(0.05)
    for t in (1, 2, 3, 4):
        s.CreateIntensityAttr().Set(2.0 + 0.1 * t, Usd.TimeCode(t))
    UsdLux.ShapingAPI.Apply(s.GetPrim()).CreateShapingIesFileAttr(
        Sdf.AssetPath(str(DOWNLIGHT)))
    UsdLux.ShadowAPI.Apply(s.GetPrim()).CreateShadowEnableAttr(False)
    s.AddTranslateOp().Set(Gf.Vec3d(1, 1, 2))
    if dome:
        sky = np.random.default_rng(1).random((16, 32, 3))
        write_exr(tmp_path / "sky.exr", sky)
        d = UsdLux.DomeLight.Define(st, "/Dome")
        d.CreateTextureFileAttr(Sdf.AssetPath(str(tmp_path / "sky.exr")))
        for t in (1, 2, 3, 4):
            d.CreateIntensityAttr().Set(0.1 * t, Usd.TimeCode(t))
    cam = UsdGeom.Camera.Define(st, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(40.0)
    cam.CreateVerticalApertureAttr(40.0)
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 10))
    st.GetRootLayer().Save()
    return p


def test_files_load_in_commit_once_and_upload_on_change(make_engine, tmp_path):
    path = build(tmp_path)
    engine = make_engine(path, samples=1, color_target="f4")
    # Commit alone (no pass has run) has read both files.
    report, _ = engine.sync(1)
    engine.registry.commit(engine.index, report.changed)
    counters = engine.registry.take_counters()
    assert counters["light_files"] == 2
    kinds = sorted(k[0] for k in engine.registry.light_files.records)
    assert kinds == ["ies", "rect"]
    frames = [engine.render(t, camera="/cam", width=24, height=24) for t in (1, 2, 3, 4)]
    loads = [f.counters.get("light_files", 0) for f in frames]
    uploads = [f.rebuilt["textures"] for f in frames]
    # Frame 1: the IES table and the rect array upload (the files were read above);
    # 2 and 4 only change intensities; 3 switches the rect texture: one read, one upload,
    # the red file evicted.
    assert loads == [0, 0, 1, 0]
    assert uploads == [2, 0, 1, 0]
    assert frames[2].counters.get("light_files_evicted", 0) == 1
    assert frames[1].rebuilt["programs"] == frames[3].rebuilt["programs"] == 0
    c = [f.aovs["color"][12, 12, :3] for f in frames]
    assert c[1][0] > 3 * c[1][2] and c[2][2] > 3 * c[2][0]      # red light, then blue
    assert c[3][2] > c[2][2]                                    # intensity went on rising
    # The same frames from a fresh engine at each time: the cache changes no pixel.
    for t, f in zip((2, 3), frames[1:3]):
        fresh = make_engine(path, samples=1, color_target="f4")
        np.testing.assert_array_equal(fresh.render(t, camera="/cam", width=24,
                                                   height=24).aovs["color"], f.aovs["color"])


def test_shared_file_loads_once_and_domes_prefilter_once(make_engine, tmp_path):
    path = build(tmp_path, shared=True, dome=True)
    engine = make_engine(path, samples=1, color_target="f4", dome_prefilter="numpy",
                         dome_resolution=32, dome_prefilter_samples=8)
    frames = [engine.render(t, camera="/cam", width=16, height=16) for t in (1, 2, 3)]
    # rect (one file for both lights), IES, the dome map.
    assert frames[0].counters["light_files"] == 3
    assert sorted(k[0] for k in engine.registry.light_files.records) == ["dome", "ies",
                                                                         "rect"]
    assert [f.counters.get("light_files", 0) for f in frames[1:]] == [0, 0]
    assert [f.rebuilt["textures"] for f in frames[1:]] == [0, 0]
    assert frames[0].ms["dome_prefilter"] > 0
    assert frames[1].ms["dome_prefilter"] == frames[2].ms["dome_prefilter"] == 0
    assert engine.dome_prefilter["/Dome"]["resolution"] == 32
    assert frames[2].aovs["color"][8, 8, :3].sum() > frames[1].aovs["color"][8, 8, :3].sum()


def test_removed_light_evicts_its_file(make_engine, tmp_path):
    path = build(tmp_path)
    engine = make_engine(path, samples=1, color_target="f4")
    engine.render(1, camera="/cam", width=16, height=16)
    engine.stage.RemovePrim("/Lamp")
    f = engine.render(1, camera="/cam", width=16, height=16)
    assert [k[0] for k in engine.registry.light_files.records] == ["rect"]
    assert f.counters.get("light_files_evicted", 0) == 1
    assert 0 not in engine.registry.light_textures()       # the IES table is released
    assert f.counters.get("light_files", 0) == 0


def test_untracked_mode_reads_the_files_every_frame(make_engine, tmp_path):
    """change_tracking False (the 2004 paper's behaviour): every frame reads the IES and
    rect files again and uploads both tables, and draws the tracked engine's pixels."""
    path = build(tmp_path)
    tracked = make_engine(path, samples=1, color_target="f4")
    untracked = make_engine(path, samples=1, color_target="f4", change_tracking=False)
    for t in (1, 2):
        a = tracked.render(t, camera="/cam", width=16, height=16)
        b = untracked.render(t, camera="/cam", width=16, height=16)
        assert b.counters["light_files"] == 2 and b.rebuilt["textures"] >= 2
        np.testing.assert_array_equal(a.aovs["color"], b.aovs["color"])
