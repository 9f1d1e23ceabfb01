"""The frame watchdog: ``hdfx render --frameTimeout SECONDS``.

A GL draw cannot be interrupted from inside its process (an effect with an endless loop keeps
llvmpipe busy for as long as it runs, a GPU driver may hang outright), so with a timeout the
CLI becomes a supervisor: it runs the range in a worker process (the same ``hdfx render``
without ``--frameTimeout``, told the frames still to do) that reports on a pipe when each frame
starts and ends. A frame that runs past the timeout is reported as failed, the worker is killed
and a fresh one (a fresh GL context) goes on with the frames after it. Frames already written
stay; the run ends with one error line naming the frames that failed and exits 2.

``--stats`` is written by the supervisor: the workers' per-frame records joined, with
``frames_failed``. Without ``--frameTimeout`` nothing here runs (the in-process path).
"""
from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import tempfile
import time

__all__ = ["report_frame", "supervise", "PROGRESS_ENV"]

#: The environment variable that gives a worker the file descriptor of its progress pipe.
PROGRESS_ENV = "HDFX_PROGRESS_FD"

_progress = None


def report_frame(event: str, index: int) -> None:
    """In a worker: tell the supervisor that frame ``index`` of the range ``start``s or is
    ``done`` (rendered, skipped or failed). Does nothing outside a supervised run."""
    global _progress
    fd = os.environ.get(PROGRESS_ENV)
    if not fd:
        return
    if _progress is None:
        _progress = os.fdopen(int(fd), "w", buffering=1)
    _progress.write(f"{event} {index}\n")


def _strip(argv: list[str], flags: dict[str, int]) -> list[str]:
    """``argv`` without ``flags`` (flag -> number of values it takes), ``--f=v`` forms too."""
    out, skip = [], 0
    for a in argv:
        if skip:
            skip -= 1
            continue
        name = a.split("=", 1)[0]
        if name in flags:
            skip = 0 if "=" in a else flags[name]
            continue
        out.append(a)
    return out


def _frame_text(t: float) -> str:
    return format(float(t), ".12g")


def supervise(argv: list[str], times: list, timeout: float, stats_path: str | None,
              quiet: bool) -> int:
    """Render ``times`` (the expanded ``--frames``; ``[None]`` for ``--defaultTime``) with
    ``argv`` (the user's ``render ...`` arguments) in worker processes under ``timeout``
    seconds per frame. Returns the exit status."""
    from hdfx.errors import OutputError
    from hdfx.output.frames import FrameFailures
    from hdfx.output.writers import write_json

    base = _strip(argv, {"--frameTimeout": 1, "--frames": 1, "--stats": 1})
    remaining = list(range(len(times)))
    failures = FrameFailures()
    worker_stats: list[dict] = []
    status = 0
    with tempfile.TemporaryDirectory(prefix="hdfx-watchdog-") as scratch:
        runs = 0
        while remaining:
            runs += 1
            frames = [times[i] for i in remaining]
            cmd = [sys.executable, "-m", "hdfx.cli", *base]
            if frames != [None]:
                cmd += ["--frames", ",".join(_frame_text(t) for t in frames)]
            stats_file = os.path.join(scratch, f"stats{runs}.json")
            cmd += ["--stats", stats_file]
            read_fd, write_fd = os.pipe()
            env = dict(os.environ, **{PROGRESS_ENV: str(write_fd)})
            proc = subprocess.Popen(cmd, env=env, pass_fds=(write_fd,))
            os.close(write_fd)
            current, started, buffer, done = None, None, b"", set()
            timed_out = False
            try:
                while True:
                    wait = 0.5 if started is None else max(0.05, timeout - (time.monotonic()
                                                                              - started))
                    ready, _, _ = select.select([read_fd], [], [], min(wait, 0.5))
                    if ready:
                        chunk = os.read(read_fd, 4096)
                        if not chunk:
                            break                       # the worker closed the pipe: it ended
                        buffer += chunk
                        *lines, buffer = buffer.split(b"\n")
                        for line in lines:
                            event, _, k = line.decode().partition(" ")
                            k = int(k)
                            if event == "start":
                                current, started = k, time.monotonic()
                            elif event == "done":
                                done.add(k)
                                current = started = None
                    if started is not None and time.monotonic() - started > timeout:
                        timed_out = True
                        proc.send_signal(signal.SIGKILL)
                        break
                rc = proc.wait()
            finally:
                os.close(read_fd)
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
            if os.path.exists(stats_file):
                with open(stats_file) as f:
                    worker_stats.append(json.load(f))
            if timed_out:
                index = remaining[current]
                note = failures.add(times[index], f"the frame ran longer than --frameTimeout "
                                                  f"{timeout:g} s; its worker was replaced")
                if note:
                    print(f"hdfx: warning: {note}", file=sys.stderr)
                remaining = remaining[current + 1:]
                continue
            status = max(status, rc)
            if rc != 0 and len(done) < len(remaining):
                break               # the worker stopped on an error of its own (printed)
            remaining = []
    if stats_path:
        merged = dict(worker_stats[-1]) if worker_stats else {}
        merged["frames"] = [r for s in worker_stats for r in s.get("frames", [])]
        merged["frames_rendered"] = sum(s.get("frames_rendered", 0) for s in worker_stats)
        merged["frames_skipped"] = sum(s.get("frames_skipped", 0) for s in worker_stats)
        merged["frames_failed"] = [{"frame": f, "reason": r} for f, r in failures.failed]
        merged["workers"] = len(worker_stats)
        try:
            write_json(stats_path, merged)
        except OutputError as exc:
            print(f"hdfx: error: {exc}", file=sys.stderr)
            return 2
    if failures:
        print(f"hdfx: error: {failures.summary(len(times))}", file=sys.stderr)
        return 2
    return status
