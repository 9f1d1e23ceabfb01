"""What a render tells its user on stderr: levels, text or JSON lines, frame progress.

Levels are ``error warning info debug``: ``-q`` is ``warning`` (warnings and errors only),
``-v`` is ``debug``, ``--log-level`` names one. ``--log-format text`` writes
``hdfx: warning: ...`` lines and, per frame, a progress bar with ETA when stderr is a
terminal or one line (``frame 12/22 written 431 ms: shot.0012.png``) when it is not (a farm
log); ``--log-format json`` writes one JSON object per line for every message and frame,
for queues that parse logs. A cluster run feeds its workers' frames through the same
``FrameProgress``, so its output looks like a single run's plus the worker that wrote each
frame.
"""
from __future__ import annotations

import json
import sys
import threading
import time
from typing import Any, TextIO

LEVELS = {"error": 40, "warning": 30, "info": 20, "debug": 10}


class Log:
    """Leveled messages on one stream (stderr), text or JSON lines; thread-safe."""

    def __init__(self, level: str = "info", fmt: str = "text",
                 stream: TextIO | None = None) -> None:
        if level not in LEVELS:
            raise ValueError(f"unknown log level {level!r}")
        self.level, self.fmt = level, fmt
        self.stream = stream if stream is not None else sys.stderr
        self._lock = threading.Lock()
        self._bar_open = False      # a progress bar line is drawn and not ended

    def enabled(self, level: str) -> bool:
        return LEVELS[level] >= LEVELS[self.level]

    def emit(self, level: str, message: str, **fields: Any) -> None:
        if not self.enabled(level):
            return
        if self.fmt == "json":
            record = {"time": round(time.time(), 3), "level": level, "message": message}
            record.update(fields)
            line = json.dumps(record, default=str)
        else:
            line = f"hdfx: {level}: {message}" if level in ("error", "warning") else \
                f"hdfx: {message}"
        self.write_line(line)

    def write_line(self, line: str) -> None:
        with self._lock:
            if self._bar_open:          # a message under the bar: end the bar's line first
                self.stream.write("\n")
                self._bar_open = False
            self.stream.write(line + "\n")
            self.stream.flush()

    def draw_bar(self, text: str, final: bool) -> None:
        with self._lock:
            self.stream.write("\r" + text + ("\n" if final else ""))
            self.stream.flush()
            self._bar_open = not final

    def error(self, message: str, **f: Any) -> None:
        self.emit("error", message, **f)

    def warning(self, message: str, **f: Any) -> None:
        self.emit("warning", message, **f)

    def info(self, message: str, **f: Any) -> None:
        self.emit("info", message, **f)

    def debug(self, message: str, **f: Any) -> None:
        self.emit("debug", message, **f)


def log_from_args(args) -> Log:
    """The Log that ``-v``/``-q``/``--log-level``/``--log-format`` ask for."""
    level = getattr(args, "log_level", None)
    if level is None:
        level = "debug" if getattr(args, "verbose", False) else \
            "warning" if getattr(args, "quiet", False) else "info"
    return Log(level, getattr(args, "log_format", "text") or "text")


class FrameProgress:
    """Frames of one range: ``frame(...)`` per written (or skipped) frame."""

    def __init__(self, log: Log, total: int, tty: bool | None = None) -> None:
        self.log, self.total, self.done = log, total, 0
        self.tty = (log.stream.isatty() if hasattr(log.stream, "isatty") else False) \
            if tty is None else tty
        self.t0 = time.perf_counter()
        self._rendered = 0
        self._render_s = 0.0
        self._lock = threading.Lock()

    def eta_s(self) -> float | None:
        """Seconds left at the rate of the frames rendered so far (skips cost nothing)."""
        if not self._rendered:
            return None
        left = self.total - self.done
        return left * (time.perf_counter() - self.t0) / max(self._rendered, 1)

    def frame(self, time_code: float | None, path: str, ms: float | None,
              skipped: bool = False, worker: str | None = None) -> None:
        with self._lock:
            self.done += 1
            if not skipped:
                self._rendered += 1
            done, eta = self.done, self.eta_s()
        if not self.log.enabled("info"):
            return
        name = path.rsplit("/", 1)[-1]
        if self.log.fmt == "json":
            self.log.emit("info", "frame skipped" if skipped else "frame written",
                          event="frame", done=done, total=self.total,
                          frame=time_code, path=path, skipped=skipped,
                          ms=None if ms is None else round(ms, 1),
                          eta_s=None if eta is None else round(eta, 1),
                          **({"worker": worker} if worker else {}))
            return
        if self.tty:
            width = 30
            filled = int(width * done / max(self.total, 1))
            elapsed = time.perf_counter() - self.t0
            eta_text = "--" if eta is None else f"{eta:5.1f}s"
            self.log.draw_bar(f"[{'#' * filled}{'.' * (width - filled)}] {done}/{self.total} "
                              f"{elapsed:6.1f}s ETA {eta_text} {name}", done >= self.total)
            return
        what = "skipped (exists)" if skipped else "written" + (
            "" if ms is None else f" {ms:.0f} ms")
        self.log.write_line(f"frame {done}/{self.total} {what}: {name}"
                            + (f" [{worker}]" if worker else ""))
