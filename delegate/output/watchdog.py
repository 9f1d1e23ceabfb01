"""The frame watchdog: ``hdfx render --frameTimeout SECONDS``, and by default for ranges.

A GL draw cannot be interrupted from inside its process (an effect with an endless loop keeps
llvmpipe busy for as long as it runs, a GPU driver may hang outright), so under the watchdog
the CLI is a supervisor (``Watcher``): it runs the range in a worker process (the same
``hdfx render`` with ``--frameTimeout 0``, ``--frames`` the whole range and ``--planFrames``,
so a replacement worker makes the same range-wide choices) that renders the batches of frame
positions it is sent on a request pipe and reports on a progress pipe when each frame starts
and ends, with the frame's stats record, and when a batch is done. A frame that runs past its
limit is reported as failed, the worker is killed and a fresh one (a fresh GL context) goes
on with the frames after it. Frames already written stay; the run ends with one error line
naming the frames that failed and exits 2. A farm worker keeps its render process across
chunks (farm/dask_farm.py).

The limit (``frame_limit``): ``--frameTimeout SEC`` is a fixed one; without the flag a range
of more than one frame given to the ``hdfx`` command (not on a farm, and not
``hdfx.cli.main(argv)`` called from Python, which renders in its caller's process) runs
under the default, ``HDFX_FRAME_TIMEOUT`` seconds when that is set, else ``auto``: a
worker's first frame may take ``FIRST_FRAME_S``, every later one ``max(FLOOR_S, FACTOR x the
slowest frame so far)``. ``--frameTimeout 0`` (or ``HDFX_FRAME_TIMEOUT=0``) turns the watchdog off.

Workers are forked from the supervisor (before it has imported USD or made a GL context, so
the child starts where a fresh ``hdfx render`` would, without paying a second interpreter's
start-up); from a process that already runs threads (a Dask worker) they are spawned
instead (``python -m hdfx.cli``). A worker dies with its supervisor (``PR_SET_PDEATHSIG``),
and SIGTERM/SIGINT/SIGHUP to the supervisor are passed on to the worker.

``--stats`` is written by the supervisor: the per-frame records as the workers reported them
(a killed worker's frames before the killed one included), the last finished worker's engine
entries, ``frames_failed`` (every failed frame with its reason: the timeout, or what the
worker said) and ``watchdog`` (the limit, workers started, frames timed out).
"""
from __future__ import annotations

import json
import math
import os
import select
import signal
import subprocess
import sys
import tempfile
import threading
import time

__all__ = ["FACTOR", "FIRST_FRAME_S", "FLOOR_S", "PROGRESS_ENV", "default_timeout",
           "frame_limit", "report_frame", "supervise", "watch"]

#: The environment variable that gives a worker the file descriptor of its progress pipe.
PROGRESS_ENV = "HDFX_PROGRESS_FD"
#: The environment variable that gives a worker the read end of its request pipe.
REQUEST_ENV = "HDFX_REQUEST_FD"
#: The environment variable that sets the default timeout of ranges (seconds; 0: off).
DEFAULT_ENV = "HDFX_FRAME_TIMEOUT"
#: The automatic default: the first frame's limit, the later frames' floor and factor.
FIRST_FRAME_S = 600.0
FLOOR_S = 120.0
FACTOR = 10.0

_progress = None


def supervised() -> bool:
    """Whether this process is a watchdog's worker."""
    return bool(os.environ.get(PROGRESS_ENV))


def worker_started() -> None:
    """In a worker, at its start: die with the supervisor (a spawned worker sets this
    itself, ``preexec_fn`` being unsafe in a threaded parent such as a Dask worker)."""
    if supervised():
        _die_with_parent()


def report_frame(event: str, index: int, payload: dict | None = None) -> None:
    """In a worker: tell the supervisor that frame ``index`` of the range ``start``s or is
    ``done``; ``payload`` is the frame's stats record, ``{"skipped": True}`` or
    ``{"failed": reason}``. Does nothing outside a supervised run."""
    global _progress
    fd = os.environ.get(PROGRESS_ENV)
    if not fd:
        return
    if _progress is None:
        _progress = os.fdopen(int(fd), "w", buffering=1)
    text = "" if payload is None else " " + json.dumps(payload, default=_json_default)
    _progress.write(f"{event} {index}{text}\n")


def _json_default(o):
    from hdfx.cli import _json_default as default     # numpy values as the CLI's stats

    return default(o)


def default_timeout(flag: float | None, frames: int, default: bool) -> float | str | None:
    """The watchdog's limit for a run: ``flag`` (``--frameTimeout``; 0 = off) when given,
    else, where a ``default`` applies (the ``hdfx`` command, not on a farm) to a range of
    more than one frame, ``HDFX_FRAME_TIMEOUT`` or ``"auto"``; ``None``: no watchdog.
    ``ValueError`` for a negative or non-numeric value."""
    def check(value: float, what: str) -> float:
        if not (value >= 0 and math.isfinite(value)):
            raise ValueError(f"{what} must be a number of seconds >= 0 (0: no watchdog), "
                             f"got {value:g}")
        return value

    if flag is not None:
        return check(flag, "--frameTimeout") or None
    if not default or frames < 2:
        return None
    env = os.environ.get(DEFAULT_ENV, "").strip()
    if env:
        if env == "auto":
            return "auto"
        try:
            value = float(env)
        except ValueError:
            raise ValueError(f"{DEFAULT_ENV}={env!r}: expected seconds (0: no watchdog) or "
                             f"auto") from None
        return check(value, DEFAULT_ENV) or None
    return "auto"


def frame_limit(timeout: float | str, slowest: float | None, first: bool = False) -> float:
    """Seconds the next frame may take: ``timeout`` when fixed; ``auto``: the ``first``
    frame of a worker (it pays the start-up: program links, texture decodes) and any frame
    before one was measured ``FIRST_FRAME_S``, every frame ``max(FLOOR_S, FACTOR *
    slowest)`` at least."""
    if timeout != "auto":
        return float(timeout)
    limit = FIRST_FRAME_S if first or slowest is None else FLOOR_S
    return max(limit, FACTOR * slowest) if slowest is not None else limit


def describe(timeout: float | str) -> str:
    if timeout == "auto":
        return (f"the default frame timeout (a worker's first frame {FIRST_FRAME_S:g} s, then "
                f"{FACTOR:g}x the slowest frame, at least {FLOOR_S:g} s; --frameTimeout SEC "
                f"sets one, 0 turns it off)")
    return f"--frameTimeout {timeout:g} s"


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


def can_fork() -> bool:
    """Whether a worker can be forked from this process: one Python thread, and neither
    USD (its TBB thread pool) nor a GL context (moderngl) loaded - the CLI before its first
    frame. A process that has them (a Dask worker, a test session that called
    ``hdfx.cli.main``) spawns its workers."""
    return threading.active_count() == 1 and not any(
        m in sys.modules for m in ("pxr", "moderngl", "glcontext"))


class _Forked:
    """A forked worker, with the part of ``subprocess.Popen``'s interface used here."""

    def __init__(self, pid: int) -> None:
        self.pid, self.returncode = pid, None

    def poll(self):
        if self.returncode is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self):
        if self.returncode is None:
            _, status = os.waitpid(self.pid, 0)
            self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def send_signal(self, sig) -> None:
        if self.returncode is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


def _die_with_parent() -> None:
    """In a worker: be killed when the supervisor dies (Linux ``PR_SET_PDEATHSIG``). It
    fires when the *thread* that started the worker ends: ``watch`` keeps that thread
    waiting on the worker for the worker's whole life (which is also why a farm's render
    process is not kept across chunks, whose tasks may run on other threads)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)      # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):              # pragma: no cover - not Linux
        pass


def _start_worker(cmd: list[str], fds: tuple[int, int, int, int], fork: bool, capture: bool,
                  cwd: str | None = None):
    """Start a worker running ``hdfx`` ``cmd``; ``fds``: (progress read end, progress write
    end, request read end, request write end) - the worker keeps the write end of the
    progress pipe and the read end of the request pipe (a spawned one runs in ``cwd`` and
    sets its own PR_SET_PDEATHSIG: ``worker_started``)."""
    progress_r, progress_w, request_r, request_w = fds
    if not fork:
        env = dict(os.environ, **{PROGRESS_ENV: str(progress_w), REQUEST_ENV: str(request_r)})
        return subprocess.Popen([sys.executable, "-m", "hdfx.cli", *cmd], env=env,
                                pass_fds=(progress_w, request_r), cwd=cwd,
                                stdout=subprocess.DEVNULL if capture else None,
                                stderr=subprocess.PIPE if capture else None, text=True)
    from hdfx import cli

    age = cli._process_age_s()
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid:
        return _Forked(pid)
    rc = 1
    try:                                            # the worker: a fresh hdfx render
        os.close(progress_r)
        os.close(request_w)
        _die_with_parent()
        for sig in (signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)   # "hdfx: interrupted"
        os.environ[PROGRESS_ENV] = str(progress_w)
        os.environ[REQUEST_ENV] = str(request_r)
        cli._AGE_OFFSET = age       # the render's start-up counts from the supervisor's start
        rc = cli.main(cmd)
    except SystemExit as exc:
        rc = exc.code if isinstance(exc.code, int) else 1
    except BaseException:                          # noqa: BLE001 - HDFX_DEBUG=1: main()
        import traceback                           # re-raised; show it as Python would

        traceback.print_exc()
        rc = 1
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(rc)


class _PassSignals:
    """While supervising: SIGTERM/SIGINT/SIGHUP go to the worker; after it ended, the
    supervisor ends as the signal says (the exit status of a killed render), or for SIGINT
    with the worker's status (130, "hdfx: interrupted")."""

    SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)

    def __init__(self) -> None:
        self.proc, self.received, self._old = None, None, {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, sig, frame) -> None:
        self.received = sig
        if self.proc is not None:
            self.proc.send_signal(sig)

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        if self.received not in (None, signal.SIGINT):     # SIGINT: the worker said it
            signal.signal(self.received, signal.SIG_DFL)
            os.kill(os.getpid(), self.received)


class WatchResult:
    """What a watch saw: per-frame records, failures, the last engine entries."""

    def __init__(self) -> None:
        from hdfx.output.frames import FrameFailures

        self.records: list[dict] = []
        self.skipped = 0
        self.failures = FrameFailures()
        self.timed_out: list[int] = []          # positions in ``times`` of timed-out frames
        self.failed_indices: list[int] = []     # ... of every failed frame
        self.unfinished: list[int] = []         # ... of frames a worker that ended left
        self.status = 0
        self.engine: dict | None = None         # the worker's engine entries after a batch
        self.interrupted = False                # a signal ended the watch


class Watcher:
    """Worker processes rendering positions of ``times`` under the watchdog. A worker is
    started with ``--frames`` all of ``times`` (and ``--planFrames plan``) and renders the
    batches of positions it is sent on its request pipe (``requests``); it is kept across
    ``render`` calls (a farm worker's chunks) until it is killed past the limit, dies, or
    ``close()`` lets it finish. ``capture``: workers' stdout dropped and stderr kept
    (``errors``); ``crash_fails_frame=False``: a worker that dies in a frame ends the batch
    with status 1 (a farm task then raises and is retried) instead of failing that frame."""

    def __init__(self, base: list[str], times: list, timeout: float | str, scratch: str, *,
                 plan: str | None = None, fork: bool | None = None, capture: bool = False,
                 cwd: str | None = None, crash_fails_frame: bool = True,
                 signals: _PassSignals | None = None) -> None:
        self.base, self.times, self.timeout, self.scratch = list(base), times, timeout, scratch
        self.plan, self.capture, self.cwd = plan, capture, cwd
        self.fork = can_fork() if fork is None else fork
        self.crash_fails_frame, self.signals = crash_fails_frame, signals
        self.proc = None
        self.workers = 0
        self.slowest: float | None = None
        self.worker_stats: list[dict] = []
        self.errors: list[str] = []
        self.no_movie = False

    # ------------------------------------------------------------------ one worker
    def _start(self) -> None:
        self.workers += 1
        cmd = self.base + ["--frameTimeout", "0"]
        if self.no_movie:                   # a movie of part of the range: not made
            cmd = _strip(cmd, {"--movie": 1, "--contactSheet": 1})
        if self.times != [None]:
            cmd += ["--frames", ",".join(_frame_text(t) for t in self.times)]
            if self.plan:
                cmd += ["--planFrames", self.plan]
        self.stats_file = os.path.join(self.scratch, f"stats{self.workers}.json")
        cmd += ["--stats", self.stats_file]
        progress_r, progress_w = os.pipe()
        request_r, request_w = os.pipe()
        self.proc = _start_worker(cmd, (progress_r, progress_w, request_r, request_w),
                                  self.fork, self.capture, self.cwd)
        os.close(progress_w)
        os.close(request_r)
        self.progress_fd, self.buffer, self.done_here = progress_r, b"", 0
        self.request = os.fdopen(request_w, "w", buffering=1)
        if self.signals is not None:
            self.signals.proc = self.proc
        self._stderr: list[str] = []
        self._reader = None
        if self.capture and self.proc.stderr is not None:
            self._reader = threading.Thread(target=self._stderr.extend,
                                            args=(self.proc.stderr,), daemon=True)
            self._reader.start()

    def _end(self, kill: bool) -> int:
        """End the current worker (killed, or told there is no more and left to finish);
        its exit status."""
        proc = self.proc
        try:
            self.request.close()
        except OSError:                     # it is gone already
            pass
        if kill:
            proc.kill()
        try:
            while not kill and os.read(self.progress_fd, 65536):
                pass                        # to its end (its last frames' lines: said)
            rc = proc.wait()
        finally:
            os.close(self.progress_fd)
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            if self.signals is not None:
                self.signals.proc = None
            if self._reader is not None:
                self._reader.join(5)
            self.proc = None
        self.errors += [ln.rstrip("\n") for ln in self._stderr if ln.startswith("hdfx: error:")]
        if os.path.exists(self.stats_file):
            with open(self.stats_file) as f:
                self.worker_stats.append(json.load(f))
        return rc

    # ------------------------------------------------------------------ batches
    def render(self, positions, result: WatchResult, warn=None, on_frame=None) -> None:
        """Render ``times`` at ``positions`` into ``result``; ``warn(text)`` says a failure
        as it happens, ``on_frame(position, payload)`` follows each frame."""
        remaining = list(positions)
        while remaining:
            if self.proc is None:
                self._start()
            try:
                self.request.write(",".join(str(k) for k in remaining) + "\n")
            except OSError:                 # the worker is gone: its end is read below
                pass
            current, started, done, ended, timed_out = None, None, set(), False, False
            while not ended:
                limit = frame_limit(self.timeout, self.slowest, first=self.done_here == 0)
                wait = 0.5 if started is None else max(0.05, limit - (time.monotonic() -
                                                                      started))
                ready, _, _ = select.select([self.progress_fd], [], [], min(wait, 0.5))
                if ready:
                    chunk = os.read(self.progress_fd, 65536)
                    if not chunk:
                        break                           # the worker ended
                    self.buffer += chunk
                    *lines, self.buffer = self.buffer.split(b"\n")
                    for line in lines:
                        event, _, rest = line.decode().partition(" ")
                        k, _, payload = rest.partition(" ")
                        k, payload = int(k), json.loads(payload) if payload else {}
                        if event == "start":
                            current, started = k, time.monotonic()
                        elif event == "done":
                            took = time.monotonic() - started if started else 0.0
                            done.add(k)
                            self.done_here += 1
                            self._frame_done(result, k, took, payload, warn, on_frame)
                            current = started = None
                        elif event == "end":
                            result.engine, ended = payload, True
                if started is not None and time.monotonic() - started > limit and not (
                        self.signals is not None and self.signals.received is not None):
                    timed_out = True
                    break
            if ended:
                return
            rc = self._end(kill=timed_out)
            if self.signals is not None and self.signals.received is not None:
                result.status = max(result.status, rc if rc > 0 else 1)
                result.interrupted = True
                return
            if timed_out or (rc < 0 and current is not None and self.crash_fails_frame):
                result.failed_indices.append(current)
                if timed_out:
                    result.timed_out.append(current)
                    self.no_movie = True
                    reason = (f"the frame ran longer than {describe(self.timeout)}; its "
                              f"worker was replaced")
                else:
                    reason = f"its worker died ({signal.Signals(-rc).name}); it was replaced"
                note = result.failures.add(self.times[current], reason)
                if note and warn is not None:
                    warn(note)
                if on_frame is not None:
                    on_frame(current, {"failed": "timeout" if timed_out else "crash"})
                remaining = remaining[remaining.index(current) + 1:]
                continue
            result.status = max(result.status, rc if rc >= 0 else 1)
            result.unfinished = [k for k in remaining if k not in done]
            return

    def _frame_done(self, result: WatchResult, k: int, took: float, payload: dict, warn,
                    on_frame) -> None:
        if "failed" in payload:
            result.failed_indices.append(k)
            note = result.failures.add(self.times[k], payload["failed"])
            if note and warn is not None:
                warn(note)
        elif payload.get("skipped"):
            result.skipped += 1
        else:
            if payload:
                result.records.append(payload)
            self.slowest = took if self.slowest is None else max(self.slowest, took)
        if on_frame is not None:
            on_frame(k, payload)

    def close(self, result: WatchResult | None = None) -> None:
        """Let the current worker finish (its summary, stats file); its status into
        ``result``."""
        if self.proc is not None:
            rc = self._end(kill=False)
            if result is not None:
                result.status = max(result.status, rc if rc >= 0 else 1)


def watch(base: list[str], times: list, timeout: float | str, *, plan: str | None = None,
          fork: bool | None = None, warn=None, on_frame=None) -> tuple[WatchResult, Watcher]:
    """Render all of ``times`` (``[None]``: the worker's own default frame) with the ``hdfx``
    arguments ``base`` under the watchdog, with signals passed on to the worker: the CLI's
    supervisor. (result, the watcher: its workers and their stats files)."""
    result = WatchResult()
    with _PassSignals() as signals, \
            tempfile.TemporaryDirectory(prefix="hdfx-watchdog-") as scratch:
        watcher = Watcher(base, times, timeout, scratch, plan=plan, fork=fork,
                          signals=signals)
        try:
            watcher.render(range(len(times)), result, warn=warn, on_frame=on_frame)
        finally:
            watcher.close(result)
    return result, watcher


def requests():
    """In a worker: the batches of frame positions (of its ``--frames``) the supervisor
    sends, until it closes the request pipe; None outside a supervised run."""
    fd = os.environ.get(REQUEST_ENV)
    if not fd:
        return None
    pipe = os.fdopen(int(fd), "r")
    return ([int(k) for k in line.split(",") if k.strip()] for line in pipe)


def batch_done(engine: dict) -> None:
    """In a worker: a batch is rendered; ``engine``: its engine entries (``engine_stats``)."""
    report_frame("end", -1, engine)


def supervise(argv: list[str], times: list, timeout: float | str, stats_path: str | None,
              quiet: bool, plan: str | None = None, warn=None) -> int:
    """Render ``times`` (the expanded ``--frames``; ``[None]`` for the worker's default)
    with ``argv`` (the user's ``render ...`` arguments) in worker processes under
    ``timeout`` per frame (seconds or ``auto``); ``plan``: the ``--planFrames`` spec;
    ``warn(text)`` says a failed frame (the run's log; default: a ``hdfx: warning:`` line).
    Returns the exit status."""
    if warn is None:
        def warn(note: str) -> None:
            print(f"hdfx: warning: {note}", file=sys.stderr)
    from hdfx.errors import OutputError
    from hdfx.output.writers import check_file_path, write_json

    if stats_path:
        check_file_path(stats_path)             # before any frame
    base = _strip(argv, {"--frameTimeout": 1, "--frames": 1, "-f": 1, "--stats": 1,
                         "--planFrames": 1})
    res, watcher = watch(base, times, timeout, plan=plan, warn=warn)
    if res.timed_out and any(a.split("=", 1)[0] in ("--movie", "--contactSheet")
                             for a in argv):
        warn("--movie/--contactSheet not written: frames of the range failed")
    if stats_path:
        merged = dict(watcher.worker_stats[-1]) if watcher.worker_stats else {}
        merged["frames"] = sorted(res.records, key=lambda r: (r.get("frame") is None,
                                                               r.get("frame") or 0))
        merged["frames_rendered"] = len(res.records)
        merged["frames_skipped"] = res.skipped
        merged["frames_failed"] = [{"frame": f, "reason": r} for f, r in res.failures.failed]
        merged["watchdog"] = {"timeout": timeout, "workers": watcher.workers,
                              "frames_timed_out": [times[i] for i in res.timed_out]}
        merged["workers"] = watcher.workers
        try:
            write_json(stats_path, merged, default=_json_default)
        except OutputError as exc:
            print(f"hdfx: error: {exc}", file=sys.stderr)
            return 2
    if res.failures:
        print(f"hdfx: error: {res.failures.summary(len(times))}", file=sys.stderr)
        return 2
    return res.status
