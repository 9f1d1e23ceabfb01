"""`hdfx view` under QT_QPA_PLATFORM=offscreen with pytest-qt: real windows, the real engine on
its own thread and EGL context, real stages and image files. Tiny viewports keep each test to
a few seconds."""
from __future__ import annotations

import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import numpy as np
import OpenImageIO as oiio
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

from conftest import ROOT, run_cli

SHOT = ROOT / "usd_scenes" / "sample_shot" / "sample_shot.usda"
W, H = 96, 72


def read_png(path) -> np.ndarray:
    """The file's 8-bit values as stored (PNG alpha is straight: no premultiply on read)."""
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    inp = oiio.ImageInput.open(str(path), config)
    assert inp is not None, oiio.geterror()
    try:
        return inp.read_image(oiio.UINT8)
    finally:
        inp.close()


def wait(qapp, win, timeout=120.0):
    from hdfx.viewer.cli import wait_refined

    assert wait_refined(qapp, win, timeout), "the viewer did not refine in time"
    assert win.last.error is None
    return win.last


def open_window(qtbot, stage, **kw):
    from hdfx.viewer.app import ViewerWindow

    kw.setdefault("size", (W, H))
    win = ViewerWindow(str(stage), **kw)
    qtbot.addWidget(win)
    win.viewport.hud = False
    win.show()
    return win


def render_png(tmp_path, stage, *args, name="ref.png") -> np.ndarray:
    from hdfx.cli import main

    out = tmp_path / name
    assert main(["render", str(stage), str(out), "--imageWidth", str(W), "--imageHeight",
                 str(H), "--quiet", *args]) == 0
    return read_png(out)


def over_black(rgba: np.ndarray) -> np.ndarray:
    a = rgba[..., 3:4].astype(np.float64) / 255.0
    return np.floor(rgba[..., :3] * a + 0.5).astype(np.int16)


@pytest.fixture(scope="module")
def shot_window(qapp):
    """One window on the sample shot for the tests below (opening costs the program links)."""
    from hdfx.viewer.app import ViewerWindow

    win = ViewerWindow(str(SHOT), size=(W, H))
    win.viewport.hud = False
    win.show()
    yield win
    win.close()


def test_refined_view_is_hdfx_render_bit_for_bit(qapp, shot_window, tmp_path):
    win = shot_window
    res = wait(qapp, win)
    assert res.camera_path == "/World/main_cam" and (res.width, res.height) == (W, H)
    ref = render_png(tmp_path, SHOT, "--frames", "1")
    assert res.image.shape == ref.shape
    assert np.array_equal(res.image, ref)          # the image handed to the window
    # ... and what the window shows: the viewport's pixels in a grab of the whole window.
    from hdfx.viewer.app import qimage_to_array

    win.viewport.repaint()
    shot = qimage_to_array(win.grab().toImage())
    pos = win.viewport.mapTo(win, win.viewport.rect().topLeft())
    vp = shot[pos.y():pos.y() + H, pos.x():pos.x() + W, :3].astype(np.int16)
    assert np.abs(vp - over_black(ref)).max() <= 1


def test_drag_tumbles_the_camera_and_refines(qapp, qtbot, shot_window):
    from hdfx.viewer.camera import FreeCamera
    from PySide6.QtCore import QPoint, Qt

    win = shot_window
    before = wait(qapp, win).image.copy()
    n = len(win.history)
    vp = win.viewport
    qtbot.mousePress(vp, Qt.MouseButton.LeftButton, pos=QPoint(30, 30))
    for x in range(34, 70, 6):
        qtbot.mouseMove(vp, QPoint(x, 34))
        qapp.processEvents()
    qtbot.mouseRelease(vp, Qt.MouseButton.LeftButton, pos=QPoint(70, 34))
    after = wait(qapp, win)
    assert isinstance(win.camera, FreeCamera) and win.camera.yaw != 0
    new = win.history[n:]
    assert any(h["fast"] for h in new), "no interactive frame while dragging"
    assert not new[-1]["fast"] and new[-1]["size"] == (W, H)
    changed = np.abs(after.image.astype(int) - before.astype(int)).max(axis=2) > 8
    assert changed.mean() > 0.1
    # usdview's bindings: Alt+MMB pans (the centre moves), the wheel dollies (closer).
    from PySide6 import QtCore, QtGui, QtWidgets

    centre, dist = win.camera.centre.copy(), win.camera.distance
    alt = Qt.KeyboardModifier.AltModifier
    qtbot.mousePress(vp, Qt.MouseButton.MiddleButton, alt, QPoint(40, 40))
    for x in range(44, 64, 5):
        qtbot.mouseMove(vp, QPoint(x, 40))
    qtbot.mouseRelease(vp, Qt.MouseButton.MiddleButton, alt, QPoint(64, 40))
    assert np.linalg.norm(win.camera.centre - centre) > 1e-3
    assert win.camera.distance == dist
    wheel = QtGui.QWheelEvent(QtCore.QPointF(40, 40), QtCore.QPointF(40, 40),
                              QtCore.QPoint(0, 0), QtCore.QPoint(0, 240),
                              Qt.MouseButton.NoButton, Qt.KeyboardModifier.NoModifier,
                              Qt.ScrollPhase.NoScrollPhase, False)
    QtWidgets.QApplication.sendEvent(vp, wheel)
    assert win.camera.distance == pytest.approx(dist * 0.81)
    wait(qapp, win)
    # A frames all ('A') goes back to a framing free camera and keeps rendering.
    win.frame_all()
    wait(qapp, win)
    assert win.last.camera_path == "<free camera>"
    win.set_camera("/World/main_cam")
    res = wait(qapp, win)
    assert np.array_equal(res.image, before)


def test_timeline_changes_frames_and_counts_the_rebuilds(qapp, shot_window):
    win = shot_window
    first = wait(qapp, win).image.copy()
    win.slider.setValue(12)                    # a scrub: interactive frame, then refined
    res = wait(qapp, win)
    assert res.request.time == 12.0 and win.time == 12.0
    assert res.rebuilt["programs"] == 0 and res.rebuilt["textures"] == 0
    assert not np.array_equal(res.image, first)
    win.step(1)
    res = wait(qapp, win)
    assert res.request.time == 13.0
    assert res.rebuilt["programs"] == 0 and res.rebuilt["textures"] == 0
    # Stepping past the end loops to the start.
    win.set_time(win.end)
    wait(qapp, win)
    win.step(1)
    assert wait(qapp, win).request.time == win.start


def test_click_selects_the_prim_under_the_cursor(qapp, qtbot, shot_window, make_engine):
    from PySide6.QtCore import QPoint, Qt

    win = shot_window
    win.set_camera("/World/main_cam")
    win.set_time(1.0)
    wait(qapp, win)
    # Where is the table top? An independent render of the same view's primId AOV says.
    eng = make_engine(SHOT, samples=4)
    fr = eng.render(1, camera="/World/main_cam", width=W, height=H, aovs=("primId",))
    ids = fr.aovs["primId"][..., 0]
    paths = eng.prim_id_map()
    target = next(p for p in paths.values() if p.endswith("Table/Top"))
    tid = next(i for i, p in paths.items() if p == target)
    ys, xs = np.nonzero(ids == tid)
    assert len(xs) > 4
    k = len(xs) // 2
    qtbot.mouseClick(win.viewport, Qt.MouseButton.LeftButton, pos=QPoint(int(xs[k]),
                                                                         int(ys[k])))
    qtbot.waitUntil(lambda: win.selection == target, timeout=60000)
    res = wait(qapp, win)
    cur = win.tree.currentIndex()
    assert cur.isValid() and win.tree_model.path_of(cur) == target
    # The outline is drawn around the table top's pixels only.
    assert res.outline is not None and res.outline.any()
    assert np.all(ids[res.outline] == tid)
    assert win.attributes.row_of("points") >= 0
    # A natively instanced mesh: the primId names its prototype; the viewer selects the
    # instance under the cursor (its instance-proxy path, in the tree).
    proto = {i: p for i, p in paths.items() if p.startswith("/__Prototype")}
    hits = np.isin(ids, list(proto))
    ys, xs = np.nonzero(hits)
    k = len(xs) // 2
    rel = proto[int(ids[ys[k], xs[k]])].split("/", 2)[2]
    qtbot.mouseClick(win.viewport, Qt.MouseButton.LeftButton, pos=QPoint(int(xs[k]),
                                                                         int(ys[k])))
    qtbot.waitUntil(lambda: win.selection not in (None, target), timeout=60000)
    wait(qapp, win)
    assert win.selection.startswith("/World/") and win.selection.endswith("/" + rel)
    assert win.stage.GetPrimAtPath(win.selection).IsInstanceProxy()
    assert win.tree_model.path_of(win.tree.currentIndex()) == win.selection
    # Its outline stays on the picked instance: fewer outlined pixels than the prototype's
    # pixels over all its instances give, and the clicked pixel's region is outlined.
    res = win.last
    every = __import__("hdfx.viewer.session", fromlist=["x"]).outline_of(
        ids, {int(ids[ys[k], xs[k]])})
    assert res.outline.any() and res.outline.sum() < every.sum()


def test_snapshot_cli_writes_the_window_with_the_rendered_viewport(tmp_path):
    out = tmp_path / "snap.png"
    proc = run_cli("view", str(SHOT), "--snapshot", str(out), "--size", f"{W}x{H}",
                   "--frame", "5", env={"QT_QPA_PLATFORM": "offscreen"})
    assert proc.returncode == 0, proc.stderr
    import json

    info = json.loads((tmp_path / "snap.png.json").read_text())
    x, y, w, h = info["viewport"]
    assert (w, h) == (W, H) and info["frame"] == 5.0
    shot = read_png(out)
    assert shot.shape[0] > H and shot.shape[1] > W          # the whole window
    ref = render_png(tmp_path, SHOT, "--frames", "5", name="ref5.png")
    vp = shot[y:y + H, x:x + W, :3].astype(np.int16)
    assert np.abs(vp - over_black(ref)).max() <= 1


def test_view_errors_are_one_line(tmp_path):
    proc = run_cli("view", str(tmp_path / "missing.usda"), "--snapshot", "x.png",
                   env={"QT_QPA_PLATFORM": "offscreen"})
    assert proc.returncode == 2 and proc.stderr.startswith("hdfx: error:")
    assert "missing.usda" in proc.stderr
    proc = run_cli("view", str(SHOT), "--snapshot", "x.png", "--size", "12by4",
                   env={"QT_QPA_PLATFORM": "offscreen"})
    assert proc.returncode == 2 and "--size" in proc.stderr
    proc = run_cli("view", str(SHOT), "--camera", "nope", "--snapshot", "x.png",
                   env={"QT_QPA_PLATFORM": "offscreen"})
    assert proc.returncode == 2 and proc.stderr.strip().splitlines() == [
        "hdfx: error: camera 'nope' not found (/World/main_cam)"]


def build_small(tmp_path, colour=(0.9, 0.1, 0.1)):
    """Three cubes (the middle one with a preview material), a textured plane behind them,
    and a camera (lit by the headlight); the texture is an 8x8 PNG of one colour."""
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade

    write_texture(tmp_path / "tex.png", colour)
    p = tmp_path / "small.usda"
    stage = Usd.Stage.CreateNew(str(p))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    for i, x in enumerate((-2.0, 0.0, 2.0)):
        c = UsdGeom.Cube.Define(stage, f"/W/C{i}")
        c.GetSizeAttr().Set(1.0)
        c.AddTranslateOp().Set(Gf.Vec3d(x, 0, 0))
    plane = UsdGeom.Mesh.Define(stage, "/W/Back")
    plane.GetPointsAttr().Set([(-4, -3, -2), (4, -3, -2), (4, 3, -2), (-4, 3, -2)])
    plane.GetFaceVertexCountsAttr().Set([4])
    plane.GetFaceVertexIndicesAttr().Set([0, 1, 2, 3])
    plane.GetSubdivisionSchemeAttr().Set("none")
    st = UsdGeom.PrimvarsAPI(plane).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                  UsdGeom.Tokens.vertex)
    st.Set([(0, 0), (1, 0), (1, 1), (0, 1)])
    mat = UsdShade.Material.Define(stage, "/Looks/M")
    ps = UsdShade.Shader.Define(stage, "/Looks/M/PS")
    ps.CreateIdAttr("UsdPreviewSurface")
    ps.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set((0.2, 0.6, 0.2))
    ps.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.5)
    mat.CreateSurfaceOutput().ConnectToSource(ps.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(stage.GetPrimAtPath("/W/C1")).Bind(mat)
    tm = UsdShade.Material.Define(stage, "/Looks/T")
    tps = UsdShade.Shader.Define(stage, "/Looks/T/PS")
    tps.CreateIdAttr("UsdPreviewSurface")
    reader = UsdShade.Shader.Define(stage, "/Looks/T/st")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("st")
    tex = UsdShade.Shader.Define(stage, "/Looks/T/Tex")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set("tex.png")
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
        reader.ConnectableAPI(), "result")
    tps.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
        tex.ConnectableAPI(), "rgb")
    tm.CreateSurfaceOutput().ConnectToSource(tps.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(plane.GetPrim()).Bind(tm)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 9))
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(1)
    stage.GetRootLayer().Save()
    return p


def write_texture(path, colour) -> None:
    px = np.empty((8, 8, 3), np.uint8)
    px[:] = np.round(np.asarray(colour) * 255).astype(np.uint8)
    out = oiio.ImageOutput.create(str(path))
    tmp = str(path) + ".tmp.png"
    out.open(tmp, oiio.ImageSpec(8, 8, 3, oiio.UINT8))
    out.write_image(px)
    out.close()
    os.replace(tmp, path)      # as editors save: a new file under the old name


def test_attribute_edit_rerenders_through_live_edits_only(qapp, qtbot, tmp_path):
    win = open_window(qtbot, build_small(tmp_path), camera="/cam")
    wait(qapp, win)
    win.select("/Looks/M")       # a material: the meshes drawn with it are outlined
    sel = wait(qapp, win)
    ids = win.service.call(lambda w: w.fine.render(
        None, camera="/cam", width=W, height=H, aovs=("primId",)).aovs["primId"][..., 0])
    c1 = next(i for i, p in win.service.call(lambda w: w.fine.prim_id_map()).items()
              if p == "/W/C1")
    assert sel.outline is not None and sel.outline.any() and np.all(ids[sel.outline] == c1)
    win.select("/Looks/M/PS")
    before = wait(qapp, win)     # (a selection adds the primId AOV: its programs link here)
    row = win.attributes.row_of("inputs:diffuseColor")
    assert row >= 0 and win.attributes.item(row, 2).text() == "(0.2, 0.6, 0.2)"
    win.attributes.item(row, 2).setText("(0.9, 0.1, 0.8)")      # typed into the inspector
    qtbot.waitUntil(lambda: win.service._serial > before.request.serial, timeout=5000)
    res = wait(qapp, win)
    assert res.rebuilt == {"programs": 0, "textures": 0, "buffers": 0, "shadow_maps": 0}
    assert res.counters.get("material_updates", 0) == 1
    changed = np.abs(res.image.astype(int) - before.image.astype(int)).max(axis=2) > 10
    # Only the middle cube's pixels change (its primId from the same frame's AOV).
    eng_ids = win.service.call(lambda w: w.fine.render(
        None, camera="/cam", width=W, height=H, aovs=("primId",)).aovs["primId"][..., 0])
    paths = win.service.call(lambda w: w.fine.prim_id_map())
    c1 = next(i for i, p in paths.items() if p == "/W/C1")
    assert changed.any() and np.all(eng_ids[changed] == c1)
    # Both stages hold the edit in their session layers, the file does not.
    from pxr import Usd

    assert win.stage.GetSessionLayer().GetAttributeAtPath(
        "/Looks/M/PS.inputs:diffuseColor") is not None
    assert "0.9, 0.1, 0.8" not in (tmp_path / "small.usda").read_text()
    v = win.service.call(lambda w: w.stage.GetAttributeAtPath(
        "/Looks/M/PS.inputs:diffuseColor").Get(Usd.TimeCode.Default()))
    assert tuple(round(x, 3) for x in v) == (0.9, 0.1, 0.8)


def test_tree_visibility_toggle_hides_the_prim(qapp, qtbot, tmp_path):
    from PySide6.QtCore import Qt

    win = open_window(qtbot, build_small(tmp_path), camera="/cam")
    before = wait(qapp, win)
    idx = win.tree_model.index_of("/W/C0").siblingAtColumn(2)
    assert idx.isValid() and idx.data(Qt.ItemDataRole.CheckStateRole) == Qt.CheckState.Checked
    assert win.tree_model.setData(idx, Qt.CheckState.Unchecked.value,
                                  Qt.ItemDataRole.CheckStateRole)
    res = wait(qapp, win)
    assert res.rebuilt["programs"] == 0 and res.rebuilt["buffers"] == 0
    changed = np.abs(res.image.astype(int) - before.image.astype(int)).max(axis=2) > 10
    assert changed[:, : W // 3].sum() > 20 and changed[:, W // 2:].sum() == 0
    # Deactivating the plane behind removes it from the image too (a session-layer edit).
    idx = win.tree_model.index_of("/W/Back").siblingAtColumn(3)
    assert win.tree_model.setData(idx, Qt.CheckState.Unchecked.value,
                                  Qt.ItemDataRole.CheckStateRole)
    res2 = wait(qapp, win)
    assert res2.image[..., 3].astype(int).sum() < res.image[..., 3].astype(int).sum() * 0.6
    assert not win.stage.GetPrimAtPath("/W/Back").IsActive()


def test_touching_a_texture_file_reloads_it(qapp, qtbot, tmp_path):
    stage = build_small(tmp_path, colour=(0.9, 0.1, 0.1))
    win = open_window(qtbot, stage, camera="/cam")
    before = wait(qapp, win)
    assert str(tmp_path / "tex.png") in win.watcher.files
    corner = before.image[2:10, 2:10, :3].astype(float).mean(axis=(0, 1))
    assert corner[0] > corner[2] + 20                # red plane behind the cubes
    write_texture(tmp_path / "tex.png", (0.1, 0.1, 0.9))
    qtbot.waitUntil(lambda: win.watcher.reloads >= 1, timeout=10000)
    res = wait(qapp, win)
    after = res.image[2:10, 2:10, :3].astype(float).mean(axis=(0, 1))
    assert after[2] > after[0] + 20                  # now blue
    # A layer change reloads too, keeping the camera and the time.
    text = stage.read_text().replace("(0, 0, 9)", "(0, 0, 12)")
    stage.write_text(text)
    qtbot.waitUntil(lambda: str(stage) in win.watcher.last_reloaded, timeout=10000)
    res2 = wait(qapp, win)
    assert res2.camera_path == "/cam"
    def green_px(img):                               # the middle cube's material
        c = img[..., :3].astype(int)
        return int(((c[..., 1] > c[..., 0] + 30) & (c[..., 1] > c[..., 2] + 30)).sum())
    assert green_px(res2.image) < 0.75 * green_px(res.image)    # seen from farther away


def test_moving_an_instanced_scene_prim_rebuilds_no_buffers(qapp, shot_window):
    """A transform typed for one prop of the sample shot (a stage with native instancing):
    its transform only, no mesh upload, no program."""
    from hdfx.viewer.session import Edit

    win = shot_window
    win.set_camera("/World/main_cam")
    win.set_time(1.0)
    before = wait(qapp, win)
    assert win.edit(Edit("value", "/World/Props/Torus", (0.35, 1.15, -0.2),
                         attr="xformOp:translate"))
    res = wait(qapp, win)
    assert res.rebuilt["buffers"] == 0 and res.rebuilt["programs"] == 0
    assert res.counters.get("instance_uploads", 0) >= 1
    assert not np.array_equal(res.image, before.image)


def test_effect_parameter_gui_from_its_declarations(qapp, qtbot):
    """The external effect's panel is built from its // @param lines; a slider edit
    re-renders without a new program."""
    from hdfx.materials.effect import effect_parameters
    from PySide6 import QtWidgets

    stage = ROOT / "usd_scenes" / "effects" / "mixed_effects.usda"
    win = open_window(qtbot, stage)
    wait(qapp, win)
    win.select("/Looks/GoochBands")
    before = wait(qapp, win)
    file = ROOT / "materials" / "effects" / "gooch_bands.glsl"
    declared = [p.name for p in effect_parameters(str(file))]
    assert list(win.effects.widgets) == declared
    assert isinstance(win.effects.widgets["warmColor"], QtWidgets.QPushButton)   # colour
    slider = win.effects.widgets["scale"]
    assert isinstance(slider, QtWidgets.QSlider) and tuple(slider.property("range")) == (0.0, 4.0)
    slider.setValue(1000)                       # the top of the declared range(0, 4)
    slider.sliderReleased.emit()
    qtbot.waitUntil(lambda: win.service._serial > before.request.serial, timeout=5000)
    res = wait(qapp, win)
    from pxr import Usd

    assert win.stage.GetAttributeAtPath("/Looks/GoochBands/Effect.inputs:scale").Get(
        Usd.TimeCode(1)) == 4.0
    assert res.rebuilt["programs"] == 0 and res.rebuilt["buffers"] == 0
    assert np.abs(res.image.astype(int) - before.image.astype(int)).max() > 10


def test_compare_with_the_reference_renderer(qapp, qtbot, tmp_path, monkeypatch):
    """The reference accumulates pass by pass at the GL frame's view; split and FLIP."""
    from hdfx.viewer import compare

    monkeypatch.setattr(compare, "REFERENCE_PASSES", 3)
    win = open_window(qtbot, build_small(tmp_path), camera="/cam", size=(48, 36))
    gl = wait(qapp, win)
    win.set_compare("reference")
    qtbot.waitUntil(lambda: win.reference is not None and
                    win.reference.counters["reference_passes"] == 3 and
                    win.service.idle(), timeout=120000)
    ref = win.reference
    assert ref.counters["reference_spp"] == 3 * compare.SPP_PER_PASS
    assert (ref.width, ref.height) == (gl.width, gl.height)
    from hdfx.viewer.app import qimage_to_array

    shown = qimage_to_array(win.viewport.image)
    assert np.array_equal(shown, ref.image)                # the viewport shows the reference
    # Both renderers see the same scene: the images agree broadly.
    diff = np.abs(ref.image[..., :3].astype(int) - gl.image[..., :3].astype(int))
    assert np.median(diff) < 40
    win.set_compare("flip")
    qtbot.waitUntil(lambda: getattr(win, "flip_mean", None) is not None and
                    win.reference is not None and
                    win.reference.counters["reference_passes"] == 3 and
                    win.service.idle(), timeout=120000)
    from hdfx.reference.metrics import Comparer

    expect = float(np.mean(Comparer(win.reference.color).error_map(win.gl_result.color)))
    assert abs(win.flip_mean - expect) < 1e-6 and 0.0 < win.flip_mean < 0.5
    win.set_compare("split")
    qtbot.waitUntil(lambda: win.viewport.split == 0.5 and win.service.idle() and
                    win.reference.counters["reference_passes"] == 3, timeout=120000)
    # What the window shows: GL on the left half, the reference on the right half.
    win.viewport.repaint()
    grab = qimage_to_array(win.viewport.grab().toImage())[..., :3].astype(int)
    gl_over = over_black(win.gl_result.image)
    ref_over = over_black(win.reference.image)
    assert np.abs(grab[:, :22] - gl_over[:, :22]).max() <= 1
    assert np.abs(grab[:, 26:] - ref_over[:, 26:]).max() <= 1
    win.set_compare(None)
    wait(qapp, win)
    assert win.viewport.compare is None


def test_render_range_dialog_runs_hdfx_render_beside_the_viewer(qapp, qtbot, tmp_path):
    from hdfx.viewer.render_dialog import RenderDialog

    win = open_window(qtbot, build_small(tmp_path), camera="/cam")
    wait(qapp, win)
    dlg = RenderDialog(win)
    qtbot.addWidget(dlg)
    dlg.folder.setText(str(tmp_path / "range"))
    dlg.start.setValue(1)
    dlg.end.setValue(2)
    dlg.width_box.setValue(32)
    dlg.start_render()
    # The viewer stays interactive meanwhile: a new frame is served while it renders.
    win.set_exposure(1.0)
    wait(qapp, win)
    assert win.last.request.exposure == 1.0
    qtbot.waitUntil(lambda: dlg.proc is None, timeout=180000)
    assert dlg.exit_code == 0
    files = sorted((tmp_path / "range").glob("frame.*.png"))
    assert [f.name for f in files] == ["frame.0001.png", "frame.0002.png"]
    assert len(dlg.thumbs) == 2 and dlg.progress.value() == 2
    assert read_png(files[0]).shape[1] == 32


def test_render_dialog_refuses_an_unusable_folder_with_a_message(qapp, qtbot, tmp_path):
    """A folder that cannot hold frames (under a file, a file itself) or a reversed range
    starts no render and says why, naming the folder, in the dialog and the status bar."""
    from hdfx.viewer.render_dialog import RenderDialog

    win = open_window(qtbot, build_small(tmp_path), camera="/cam")
    wait(qapp, win)
    dlg = RenderDialog(win)
    qtbot.addWidget(dlg)
    blocker = tmp_path / "a_file.txt"
    blocker.write_text("not a folder")
    dlg.start.setValue(1)
    dlg.end.setValue(2)
    for folder, words in ((blocker / "frames", "cannot write to the folder"),
                          (blocker, "is not a folder")):
        dlg.folder.setText(str(folder))
        dlg.start_render()
        assert dlg.proc is None and dlg.exit_code is None
        assert words in dlg.message.text() and str(folder) in dlg.message.text()
        assert dlg.message.text() == win.status.currentMessage()
        assert dlg.button.text() == "Render"
    dlg.folder.setText(str(tmp_path / "range"))
    dlg.start.setValue(3)
    dlg.end.setValue(2)
    dlg.start_render()
    assert dlg.proc is None and "before the first" in dlg.message.text()
    assert not (tmp_path / "range").exists()


def test_a_broken_layer_on_disk_is_a_status_message(qapp, qtbot, tmp_path):
    stage = build_small(tmp_path)
    win = open_window(qtbot, stage, camera="/cam")
    before = wait(qapp, win)
    good = stage.read_text()
    stage.write_text(good[:len(good) // 2])            # a half-written file
    qtbot.waitUntil(lambda: str(stage) in win.watcher.last_reloaded, timeout=10000)
    qtbot.waitUntil(lambda: "reload failed" in win.status.currentMessage(), timeout=30000)
    assert "small.usda" in win.status.currentMessage()
    res = wait(qapp, win)                                # still rendering the last good state
    assert np.array_equal(res.image, before.image)
    win.watcher.last_reloaded = []
    stage.write_text(good.replace("(0.2, 0.6, 0.2)", "(0.6, 0.2, 0.2)"))
    qtbot.waitUntil(lambda: str(stage) in win.watcher.last_reloaded, timeout=10000)
    qtbot.waitUntil(lambda: win.status.currentMessage().startswith("reloaded"), timeout=30000)
    res = wait(qapp, win)
    assert not np.array_equal(res.image, before.image)


def test_display_settings_match_hdfx_render(qapp, qtbot, tmp_path):
    """Quality preset, MSAA and an OCIO display/view in the Display menu give the image
    `hdfx render` writes with the same flags; exposure brightens it."""
    from hdfx.viewer.session import ColorChoice

    stage = build_small(tmp_path)
    win = open_window(qtbot, stage, camera="/cam")
    base = wait(qapp, win).image.copy()
    win.set_options(quality="draft", aa=1)
    res = wait(qapp, win)
    assert np.array_equal(res.image, render_png(tmp_path, stage, "--camera", "/cam",
                                                "--quality", "draft", "--aa", "1",
                                                name="draft.png"))
    win.set_options(quality=None, aa=4)
    assert np.array_equal(wait(qapp, win).image, base)
    view = "ACES 2.0 - SDR 100 nits (Rec.709)"
    win.set_color(ColorChoice("openColorIO", None, "sRGB - Display", view))
    res = wait(qapp, win)
    assert np.array_equal(res.image, render_png(
        tmp_path, stage, "--camera", "/cam", "--colorCorrectionMode", "openColorIO",
        "--ocioDisplay", "sRGB - Display", "--ocioView", view, name="ocio.png"))
    win.set_color(ColorChoice())
    win.set_exposure(1.0)
    bright = wait(qapp, win).image
    lit = base[..., 3] == 255
    assert bright[..., :3][lit].astype(float).mean() > base[..., :3][lit].astype(float).mean() + 10


def test_playback_every_frame_then_refines(qapp, qtbot, shot_window):
    win = shot_window
    win.select(None)                   # (a selection adds the primId AOV's programs once)
    win.set_camera("/World/main_cam")
    win.set_time(3.0)
    wait(qapp, win)
    n = len(win.history)
    win.play_button.setChecked(True)
    qtbot.waitUntil(lambda: sum(h["fast"] for h in win.history[n:]) >= 4, timeout=60000)
    win.play_button.setChecked(False)
    res = wait(qapp, win)
    played = [h["time"] for h in win.history[n:] if h["fast"]]
    assert played[:4] == [4.0, 5.0, 6.0, 7.0]             # every frame, in order
    assert all(h["rebuilt"]["programs"] == 0 for h in win.history[n:])
    assert not res.request.fast and res.request.time == win.time


def test_light_list_intensity_is_a_parameter_edit(qapp, shot_window):
    win = shot_window
    win.set_camera("/World/main_cam")
    win.set_time(1.0)
    before = wait(qapp, win)
    rows = [win.lights.item(r, 0).text() for r in range(win.lights.rowCount())]
    spin = win.lights.cellWidget(rows.index("SpotKey"), 2)
    assert spin.value() == 1314.3
    spin.setValue(300.0)
    spin.editingFinished.emit()                           # as typed + Enter
    res = wait(qapp, win)
    assert res.rebuilt == {"programs": 0, "textures": 0, "buffers": 0,
                           "shadow_maps": res.rebuilt["shadow_maps"]}
    assert res.image[..., :3].astype(float).mean() < before.image[..., :3].astype(float).mean()
    spin.setValue(1314.3)
    spin.editingFinished.emit()
    assert np.array_equal(wait(qapp, win).image, before.image)


@pytest.mark.slow          # switching a light off re-specialises the programs (light counts)
def test_light_list_switches_a_light(qapp, shot_window):
    win = shot_window
    win.set_camera("/World/main_cam")
    win.set_time(1.0)
    before = wait(qapp, win)
    rows = [win.lights.item(r, 0).text() for r in range(win.lights.rowCount())]
    assert rows == ["SpotKey", "SpotShelf", "SpotCrates", "SpotSweep", "Dome"]
    box = win.lights.cellWidget(rows.index("SpotKey"), 1)
    box.setChecked(False)                                 # as a click on the check box
    res = wait(qapp, win)
    # Invisible = off (UsdLux); the light counts are part of the program key, so the
    # programs specialise again, but no mesh is uploaded.
    assert res.rebuilt["buffers"] == 0
    lum = lambda im: im[..., :3].astype(float).mean()
    assert lum(res.image) < lum(before.image) - 1.0
    box.setChecked(True)
    assert np.array_equal(wait(qapp, win).image, before.image)


def test_save_the_current_view(qapp, shot_window, tmp_path):
    win = shot_window
    res = wait(qapp, win)
    win.save_image(str(tmp_path / "view.png"))
    assert np.array_equal(read_png(tmp_path / "view.png"), res.image)
    win.save_image(str(tmp_path / "view.exr"))
    exr = oiio.ImageBuf(str(tmp_path / "view.exr")).get_pixels(oiio.FLOAT)
    assert np.allclose(exr, res.color, rtol=1e-3, atol=1e-3)      # half float, linear


def test_real_time_playback_follows_the_clock(qapp, qtbot, shot_window):
    """Real time: each frame shown is the one the wall clock says at its request (frames
    that are not ready are skipped), not the next frame."""
    win = shot_window
    win.select(None)
    win.set_time(1.0)
    wait(qapp, win)
    win.realtime_box.setChecked(True)
    n = len(win.history)
    # A clock far faster than any frame (4 ms a frame), so frames must be skipped however
    # fast the draft frames render on this machine (at the stage's 24 fps an idle machine
    # keeps up and no frame is skipped).
    fps, win.fps = win.fps, 240.0
    try:
        win.play_button.setChecked(True)
        qtbot.waitUntil(lambda: len([h for h in win.history[n:] if h["fast"]]) >= 4,
                        timeout=60000)
        win.play_button.setChecked(False)
    finally:
        win.fps_used, win.fps = win.fps, fps
    win.realtime_box.setChecked(False)
    wait(qapp, win)
    shown = [h for h in win.history[n:] if h["fast"]]
    span = win.end - win.start + 1
    steps = []
    for a, b in zip(shown, shown[1:]):
        clock = (b["t_submit"] - a["t_submit"]) * win.fps_used   # frames the clock moved
        moved = (b["time"] - a["time"]) % span
        assert abs(moved - clock % span) <= 1.01 or abs(moved - clock % span) >= span - 1.01
        steps.append(moved)
    assert max(steps) > 1                     # frames were skipped to keep up with the clock


def test_complexity_menu_refines_subdivision_as_hdfx_render(qapp, qtbot, tmp_path):
    """Display > Complexity (usdview's Ctrl+= / Ctrl+-) refines the subdivision surfaces:
    the image is the one `hdfx render --complexity` writes, and it differs from the cage."""
    stage = ROOT / "usd_scenes" / "assets" / "subdiv_creases.usda"
    win = open_window(qtbot, stage, camera="/main_cam")
    low = wait(qapp, win).image.copy()
    assert np.array_equal(low, render_png(tmp_path, stage, "--camera", "/main_cam",
                                          name="low.png"))
    win.step_complexity(1)
    assert win.opts.complexity == "medium"
    medium = wait(qapp, win).image
    assert np.array_equal(medium, render_png(tmp_path, stage, "--camera", "/main_cam",
                                             "--complexity", "medium", name="medium.png"))
    changed = np.abs(medium.astype(int) - low.astype(int)).max(axis=-1) > 8
    assert changed.sum() > 0.01 * changed.size         # the rounded cages cover other pixels
    win.step_complexity(-1)
    win.step_complexity(-1)                              # clamped at low
    assert win.opts.complexity == "low"
    assert np.array_equal(wait(qapp, win).image, low)


def test_render_dialog_renders_the_free_camera_view(qapp, qtbot, tmp_path):
    """A range rendered from the free camera shows the view the user framed (the camera goes
    to `hdfx render` in a session layer), not the stage's own camera."""
    from hdfx.viewer.render_dialog import RenderDialog

    stage = build_small(tmp_path)
    win = open_window(qtbot, stage, camera="/cam")
    at_cam = wait(qapp, win).image.copy()
    win.set_camera(None)                                 # the free camera, where /cam is
    win.camera_input("tumble", 60.0, -25.0)
    view = wait(qapp, win).image.copy()
    assert np.abs(view.astype(int) - at_cam.astype(int)).max() > 40
    dlg = RenderDialog(win)
    qtbot.addWidget(dlg)
    dlg.folder.setText(str(tmp_path / "range"))
    dlg.start.setValue(1)
    dlg.end.setValue(1)
    dlg.width_box.setValue(W)
    dlg.start_render()
    qtbot.waitUntil(lambda: dlg.proc is None, timeout=180000)
    assert dlg.exit_code == 0
    frame = read_png(tmp_path / "range" / "frame.0001.png")
    assert frame.shape == view.shape
    diff = np.abs(frame.astype(int) - view.astype(int))
    assert diff.max() <= 2 and diff.mean() < 0.1
