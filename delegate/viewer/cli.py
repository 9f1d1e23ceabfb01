"""``hdfx view STAGE [--camera C] [--frame F] [--quality Q] [--renderSettingsPrimPath P]
[--snapshot OUT.png [--size WxH]]``: the arguments, and the run (PySide6 is imported only
here, so ``hdfx render`` works without the ``viewer`` extra)."""
from __future__ import annotations

import json
import os
import sys
import time


def add_parser(sub) -> None:
    p = sub.add_parser("view", help="open a USD stage in the interactive viewer",
                       description="The usdview-like preview: the same engine as hdfx render, "
                       "on its own thread, in a PySide6 window.")
    p.add_argument("stage", help="USD file (usda/usdc/usdz/usd)")
    p.add_argument("--camera", metavar="C", help="camera prim path or name (default main_cam, "
                   "else the first camera, else the free camera framing the stage)")
    p.add_argument("--frame", type=float, metavar="F", help="time code (default: the start)")
    p.add_argument("--quality", choices=("draft", "preview", "final"),
                   help="quality preset of the refined image (as hdfx render --quality)")
    p.add_argument("--renderSettingsPrimPath", metavar="P",
                   help="UsdRender settings prim: camera, resolution, conform policy")
    p.add_argument("--complexity", "-c", default="low",
                   choices=("low", "medium", "high", "veryhigh"),
                   help="subdivision refinement (usdview's; Display > Complexity, Ctrl+= / "
                        "Ctrl+- in the window)")
    p.add_argument("--mask", metavar="P[,P]", help="population mask: prim paths to compose")
    p.add_argument("--snapshot", metavar="OUT.png",
                   help="open the window, wait for the refined image, save a screenshot of "
                        "the whole window and exit (OUT.png.json: where the viewport is)")
    p.add_argument("--size", metavar="WxH", help="viewport size in pixels (e.g. 640x480)")
    p.add_argument("--hud", action="store_true",
                   help="--snapshot: keep the HUD (fps, ms, rebuilt counters) in the image")
    p.add_argument("--timeout", type=float, default=300.0, metavar="SEC",
                   help="--snapshot: give up after SEC seconds (default 300)")


def parse_size(text: str | None) -> tuple[int, int] | None:
    from hdfx.errors import HdfxError

    if text is None:
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise HdfxError(f"--size {text!r}: expected WxH, e.g. 640x480") from None
    if not (1 <= w <= 16384 and 1 <= h <= 16384):
        raise HdfxError(f"--size {text!r}: width and height must be in 1..16384")
    return w, h


def application(argv: list[str] | None = None):
    """The QApplication (created once per process)."""
    from hdfx.errors import HdfxError

    try:
        from PySide6 import QtWidgets
    except ImportError as exc:
        raise HdfxError(f"hdfx view needs PySide6 (pip install 'hdfx[viewer]'): {exc}") \
            from None
    app = QtWidgets.QApplication.instance()
    if app is None:
        if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY") and \
                not os.environ.get("QT_QPA_PLATFORM"):
            os.environ["QT_QPA_PLATFORM"] = "offscreen"
        app = QtWidgets.QApplication(argv or ["hdfx view"])
    return app


def open_window(args):
    from hdfx.errors import HdfxError
    from hdfx.viewer.app import ViewerWindow

    if not os.path.exists(args.stage):
        raise HdfxError(f"stage {args.stage}: no such file")
    mask = [m.strip() for m in args.mask.split(",")] if getattr(args, "mask", None) else None
    return ViewerWindow(args.stage, camera=args.camera, frame=args.frame,
                        quality=args.quality, render_settings_path=args.renderSettingsPrimPath,
                        size=parse_size(args.size), mask=mask,
                        fixed=bool(getattr(args, "snapshot", None)),
                        complexity=getattr(args, "complexity", "low"))


def wait_refined(app, win, timeout: float) -> bool:
    """Process events until the newest request has come back refined and nothing is queued."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout:
        app.processEvents()
        if win.refined and win.service.idle() and win.last is not None and \
                win.last.request.serial == win.service._serial and \
                not win._settle.isActive():
            app.processEvents()
            return True
        time.sleep(0.01)
    return False


def snapshot(app, win, path: str, timeout: float = 300.0) -> dict:
    """Save a screenshot of the whole window once the image is refined; returns (and writes
    beside it as PATH.json) the viewport's rectangle in the screenshot."""
    from hdfx.errors import HdfxError

    if not wait_refined(app, win, timeout):
        raise HdfxError(f"--snapshot: the image did not refine within {timeout:g} s")
    win.viewport.repaint()
    pix = win.grab()
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    if not pix.save(path):
        raise HdfxError(f"cannot write {path}")
    top_left = win.viewport.mapTo(win, win.viewport.rect().topLeft())
    info = {"viewport": [top_left.x(), top_left.y(), win.viewport.width(),
                         win.viewport.height()],
            "window": [pix.width(), pix.height()], "frame": win.time,
            "camera": win.last.camera_path, "image": [win.last.width, win.last.height]}
    with open(path + ".json", "w") as f:
        json.dump(info, f, indent=1)
    return info


def run_view(args) -> int:
    app = application()
    try:
        win = open_window(args)
    except BaseException:
        if hasattr(app, "shutdown"):
            app.shutdown()              # a clean interpreter exit after a user error
        raise
    if args.snapshot and not args.hud:
        win.viewport.hud = False            # the viewport shows exactly the rendered image
    win.show()
    if args.snapshot:
        try:
            info = snapshot(app, win, args.snapshot, args.timeout)
        finally:
            win.close()
        print(f"hdfx view: wrote {args.snapshot} (viewport {info['viewport'][2]}x"
              f"{info['viewport'][3]} at {info['viewport'][0]},{info['viewport'][1]})",
              file=sys.stderr)
        return 0
    return app.exec()
