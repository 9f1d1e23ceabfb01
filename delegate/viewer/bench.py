"""``hdfx bench view STAGE``: the viewer's own figures, measured on a real window (the
offscreen Qt platform when there is no display):

* stage open to first pixel (window created -> first frame painted), cold and warm (a second
  window in the same process: programs, textures and the dome already cached on disk);
* tumbling: a drag step every ``--step-ms`` for ``--seconds``; the latency from each camera
  change to the first displayed frame that includes it (median, p90) and the displayed fps;
* playback in every-frame mode over the stage's range: the displayed fps;
* the window's own cost per frame (result handling + painting) as a share of the frame time.

Figures are printed as one line and, with ``--json FILE``, written as JSON; never asserted.
"""
from __future__ import annotations

import statistics
import time


def add_parser(bsub) -> None:
    v = bsub.add_parser("view", help="the viewer: stage open to first pixel, tumble latency "
                        "and fps, playback fps (a real window, offscreen without a display)")
    v.add_argument("stage")
    v.add_argument("--size", default="640x480", metavar="WxH", help="viewport size")
    v.add_argument("--camera")
    v.add_argument("--quality", choices=("draft", "preview", "final"))
    v.add_argument("--seconds", type=float, default=4.0, help="tumbling time")
    v.add_argument("--step-ms", type=float, default=20.0, help="ms between drag steps")
    v.add_argument("--play-frames", type=int, default=44, help="frames played")
    v.add_argument("--json", metavar="FILE")


def _pump(app, seconds: float) -> None:
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        app.processEvents()
        time.sleep(0.002)


def _open(app, args, size):
    from hdfx.viewer.app import ViewerWindow

    t0 = time.perf_counter()
    win = ViewerWindow(args.stage, camera=args.camera, quality=args.quality, size=size)
    win.show()
    while not win.history:
        app.processEvents()
        time.sleep(0.002)
    first = time.perf_counter() - t0
    return win, first


def bench_view(args) -> dict:
    from hdfx.viewer.cli import application, parse_size, wait_refined

    size = parse_size(args.size)
    app = application()
    win, cold = _open(app, args, size)
    wait_refined(app, win, 600)
    win.close()
    win, warm = _open(app, args, size)
    wait_refined(app, win, 600)
    refined_ms = win.history[-1]["ms"].get("total", 0.0)

    # Tumbling: input events at a steady rate; coalescing drops frames the engine cannot
    # make, so latency = display time - time of the oldest change not yet shown.
    inputs: list[tuple[int, float]] = []
    shown: list[tuple[float, float]] = []        # (display time, latency ms)
    n0 = len(win.history)
    orig = win._on_result

    def on_result(res):
        orig(res)
        now = time.perf_counter()
        pending = [t for s, t in inputs if s <= res.request.serial]
        if pending and res.request.fast:
            shown.append((now, (now - pending[0]) * 1e3))
            inputs[:] = [(s, t) for s, t in inputs if s > res.request.serial]
    win.bridge.result.disconnect()
    win.bridge.result.connect(on_result)
    # The drag runs in a Qt event loop, as a user's does (no polling in this thread).
    from PySide6 import QtCore

    loop = QtCore.QEventLoop()
    timer = QtCore.QTimer()

    def step():
        t = time.perf_counter()
        win.camera_input("tumble", 4.0, 0.5)
        inputs.append((win.service._serial, t))
    timer.timeout.connect(step)
    timer.start(int(args.step_ms))
    QtCore.QTimer.singleShot(int(args.seconds * 1e3), loop.quit)
    loop.exec()
    timer.stop()
    tumble_frames = [h for h in win.history[n0:] if h["fast"]]
    span = (shown[-1][0] - shown[0][0]) if len(shown) > 1 else 0.0
    tumble_fps = (len(shown) - 1) / span if span > 0 else 0.0
    lat = sorted(ms for _, ms in shown)
    wait_refined(app, win, 600)

    # Playback, every frame.
    win.bridge.result.disconnect()
    win.bridge.result.connect(orig)
    n1 = len(win.history)
    win.set_time(win.start)
    wait_refined(app, win, 600)
    n1 = len(win.history)
    t0 = time.perf_counter()
    watch = QtCore.QTimer()
    watch.timeout.connect(lambda: loop.quit() if len(win.history) - n1 >= args.play_frames
                          or time.perf_counter() - t0 > 120 else None)
    watch.start(5)
    win.play_button.setChecked(True)
    loop.exec()
    watch.stop()
    t_play = time.perf_counter() - t0
    played = len(win.history) - n1
    win.play_button.setChecked(False)
    wait_refined(app, win, 600)
    play_frames = [h for h in win.history[n1:n1 + played] if h["fast"]]
    gui = [h["gui_ms"] for h in win.history[n0:] if "gui_ms" in h]
    paint = list(win.viewport.paint_ms)
    frame_ms = 1e3 / tumble_fps if tumble_fps else 0.0
    overhead = (statistics.median(gui) if gui else 0.0) + (statistics.median(paint)
                                                             if paint else 0.0)
    out = {
        "stage": args.stage, "viewport": list(size), "gl_renderer": win.info["gl_renderer"],
        "open_to_first_pixel_s": {"cold": round(cold, 3), "warm": round(warm, 3)},
        "refined_frame_ms": round(refined_ms, 1),
        "tumble": {"fps": round(tumble_fps, 2),
                   "latency_ms_median": round(statistics.median(lat), 1) if lat else None,
                   "latency_ms_p90": round(lat[int(0.9 * (len(lat) - 1))], 1) if lat else None,
                   "frames": len(shown), "inputs": int(args.seconds * 1e3 / args.step_ms),
                   "image_size_median": _median_size(tumble_frames),
                   "engine_ms_median": round(statistics.median(
                       h["ms"].get("total", 0.0) for h in tumble_frames), 1)
                   if tumble_frames else None},
        "playback": {"fps": round(played / t_play, 2) if t_play else 0.0, "frames": played,
                     "image_size_median": _median_size(play_frames),
                     "rebuilt_programs": sum(h["rebuilt"].get("programs", 0)
                                             for h in play_frames),
                     "rebuilt_buffers": sum(h["rebuilt"].get("buffers", 0)
                                            for h in play_frames)},
        "window_ms_per_frame": round(overhead, 2),
        "window_share_of_frame": round(overhead / frame_ms, 4) if frame_ms else None,
    }
    win.close()
    t, p = out["tumble"], out["playback"]
    print(f"hdfx bench view: open->first pixel {cold:.2f} s cold, {warm:.2f} s warm; tumbling "
          f"{t['fps']:.1f} fps, latency median {t['latency_ms_median']} ms (p90 "
          f"{t['latency_ms_p90']}) at {t['image_size_median']}; playback {p['fps']:.1f} fps; "
          f"window {out['window_ms_per_frame']:.1f} ms/frame "
          f"({100 * (out['window_share_of_frame'] or 0):.1f} %) on {out['gl_renderer']}")
    return out


def _median_size(frames) -> list | None:
    if not frames:
        return None
    s = sorted(h["size"] for h in frames)
    return list(s[len(s) // 2])
