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

from conftest import ROOT, run_cli  # noqa: E402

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
    from PySide6.QtCore import QPoint, Qt

    from hdfx.viewer.camera import FreeCamera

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
