"""``hdfx render ... --scheduler local|tcp://HOST:PORT``: a range in chunks on Dask.

The client plans the job (farm/session.py, no GL), drops the frames ``--skip-existing``
finds complete, cuts the rest into chunks of ``--chunk`` frames and submits one task per
chunk. A worker keeps one open ``RenderSession`` per job (keyed by the job's flags) on a
thread of its own - GL contexts belong to the thread that made them - so the engine's
startup (context, programs, textures, shadow-map plan) is paid once per worker, not per
chunk. Every session plans over the whole range (``plan_times``), so a frame's bits do not
depend on which chunk or worker rendered it. Frames are written atomically (a temporary
file renamed into place), so a worker killed mid-chunk leaves only whole frames; the
scheduler reschedules a lost worker's chunk on another worker (Dask's
``distributed.scheduler.allowed-failures`` times), ``--retries`` re-runs a chunk that
raised. Workers report each frame on the ``hdfx-progress`` event topic; the client feeds
them into the same progress output as a single-process run.

With ``--frameTimeout SEC`` the job's session is a render process below the worker (a
watchdog ``Watcher``, kept across chunks) instead of an engine: a frame over the timeout
fails and the chunk goes on in a fresh process (no retry: the frame would run away again);
a render process that dies otherwise makes the task raise, so ``--retries`` re-runs the
chunk. The client counts the failed frames into the run's exit status.
"""
from __future__ import annotations

import copy
import logging
import math
import os
import queue
import threading
import time
from typing import Any

from hdfx.errors import HdfxError

TOPIC = "hdfx-progress"
# LocalCluster workers as plain render processes: no MALLOC_TRIM_THRESHOLD_/thread-count
# environment (glibc then returns every large frame buffer to the kernel and faults it back)
# and no memory monitor pausing or restarting a worker that holds a GL context.
LOCAL_CONFIG = {
    "distributed.nanny.pre-spawn-environ": {},
    "distributed.worker.memory.target": False,
    "distributed.worker.memory.spill": False,
    "distributed.worker.memory.pause": False,
    "distributed.worker.memory.terminate": False,
}
_FILE_FLAGS = ("stage", "output", "sessionLayer")


# --------------------------------------------------------------------------- worker side
class _Job:
    """A worker's open job: its render session and frame writer."""

    def __init__(self, ns) -> None:
        from hdfx.cli import FrameWriter, _write_json_atomic
        from hdfx.farm.session import RenderPlan, RenderSession
        from hdfx.output.writers import write_image

        self.session = RenderSession(RenderPlan.from_args(ns))
        self.writer = FrameWriter(write_image, _write_json_atomic, threaded=False)

    def close(self) -> None:
        self.session.close()


class _WatchedJob:
    """A worker's open job under ``--frameTimeout``: a watchdog ``Watcher`` whose render
    process (spawned on the session's thread, which it dies with) renders the chunks, kept
    from chunk to chunk until a frame runs past the timeout."""

    def __init__(self, ns) -> None:
        import tempfile

        from hdfx.output.watchdog import Watcher

        self.scratch = tempfile.mkdtemp(prefix="hdfx-watchdog-")
        cwd = ns.watch_cwd if os.path.isdir(ns.watch_cwd) else None
        self.watcher = Watcher(ns.watch_argv, ns.watch_times, ns.frameTimeout, self.scratch,
                               plan=ns.planFrames, fork=False, capture=True, cwd=cwd,
                               crash_fails_frame=False)
        self.watcher.paths = ns.watch_paths

    def close(self) -> None:
        import shutil

        try:
            self.watcher.close()
        finally:
            shutil.rmtree(self.scratch, ignore_errors=True)


def _session_thread(ns):
    """A ``_Job`` living on its own thread (``hdfx.engine.EngineThread``: GL contexts belong
    to the thread that made them); ``call(fn)`` runs ``fn(job)`` there, ``open_ms`` is what
    opening the job took."""
    from hdfx.engine import EngineThread

    class SessionThread(EngineThread):
        def _make(self, settings):
            t0 = time.perf_counter()
            job = _WatchedJob(ns) if getattr(ns, "frameTimeout", None) else _Job(ns)
            self.open_ms = (time.perf_counter() - t0) * 1e3
            return job

    return SessionThread(name="hdfx-farm-session")


_SESSIONS: dict[str, Any] = {}     # per worker process: job key -> session
_SESSIONS_LOCK = threading.Lock()
MAX_SESSIONS = 2                              # open jobs a worker keeps (oldest closed)


def job_key(ns) -> str:
    """What makes two tasks the same job (their session can be shared)."""
    return repr(sorted((k, v) for k, v in vars(ns).items() if k != "argv"))


def _session_for(ns) -> tuple[Any, bool]:
    key = job_key(ns)
    with _SESSIONS_LOCK:
        st = _SESSIONS.get(key)
        if st is not None:
            return st, False
        while len(_SESSIONS) >= MAX_SESSIONS:
            _SESSIONS.pop(next(iter(_SESSIONS))).close()
        if not _SESSIONS:
            _quiet_exit()
        st = _SESSIONS[key] = _session_thread(ns)
        return st, True


def _quiet_exit() -> None:
    """At a worker's exit, silence what extension modules print while Python tears them
    down (nanobind's leak report for OpenImageIO) - the client's log is the job's log."""
    import atexit

    def silence() -> None:
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 2)
        except OSError:
            pass

    atexit.register(silence)


def render_chunk(ns, indices: list[int], chunk: int) -> dict:
    """A Dask task: render the plan's times at ``indices`` on this worker's session (with
    ``--frameTimeout``: under the watchdog, ``_watched_chunk``)."""
    from distributed import get_worker
    from hdfx.farm.session import engine_stats, render_range

    worker = get_worker()
    name, pid = str(worker.name), os.getpid()
    worker.log_event(TOPIC, {"event": "start", "chunk": chunk, "worker": name, "pid": pid,
                             "indices": list(indices)})

    def on_frame(i, path, ms, skipped):
        worker.log_event(TOPIC, {"event": "frame", "chunk": chunk, "index": i, "path": path,
                                 "ms": ms, "worker": name, "pid": pid})

    if getattr(ns, "frameTimeout", None):
        st, _ = _session_for(ns)
        return st.call(lambda job: _watched_chunk(job.watcher, indices, chunk, worker, name,
                                                  pid))
    try:
        st, opened = _session_for(ns)
        records, _ = st.call(lambda j: render_range(j.session, indices, j.writer,
                                                    on_frame=on_frame))
        info = st.call(lambda j: engine_stats(j.session))
    except HdfxError as exc:    # a user error (camera, files): the same on every worker,
        return {"chunk": chunk, "error": str(exc), "worker": name, "pid": pid}  # no retry
    return {"chunk": chunk, "records": records, "engine": info, "worker": name, "pid": pid,
            "open_ms": round(st.open_ms, 1) if opened else None}


class ChunkWorkerDied(RuntimeError):
    """A watched chunk's render process ended without finishing (not a timeout): the task
    raises, and ``--retries`` re-runs the chunk."""


def _watched_chunk(watcher, indices: list[int], chunk: int, worker, name: str,
                   pid: int) -> dict:
    """A chunk under the frame watchdog (output/watchdog.py), on the job's session thread:
    the job's render process renders its frames and is killed past ``--frameTimeout``; that
    frame fails and a fresh process goes on with the chunk's next frames. The chunk returns
    its frames' records and failures; a render process that dies otherwise fails the task
    (``--retries``), a user error stops the job (no retry)."""
    from hdfx.output.watchdog import WatchResult

    paths = watcher.paths

    def on_frame(i, payload):
        if "failed" in payload or payload.get("skipped"):
            return
        worker.log_event(TOPIC, {"event": "frame", "chunk": chunk, "index": i,
                                 "path": paths[i], "ms": payload.get("ms", {}).get("total"),
                                 "worker": name, "pid": pid})

    res, before = WatchResult(), watcher.workers
    watcher.render(indices, res, on_frame=on_frame)
    if res.unfinished:
        errors, watcher.errors = watcher.errors, []
        if res.status == 2 and errors:          # a user error: no retry
            return {"chunk": chunk, "error": errors[-1].removeprefix("hdfx: error: "),
                    "worker": name, "pid": pid}
        raise ChunkWorkerDied(f"chunk {chunk}: its render process ended with status "
                              f"{res.status} before frame "
                              f"{watcher.times[res.unfinished[0]]}: "
                              f"{'; '.join(errors) or 'no message'}")
    info = {k: (res.engine or {}).get(k, v) for k, v in _no_engine().items()}
    started = watcher.workers - before      # render processes this chunk started
    return {"chunk": chunk, "records": res.records, "engine": info, "worker": name,
            "pid": pid, "open_ms": info["startup_ms"] if started else None,
            "failed": [list(f) for f in res.failures.failed],
            "failed_indices": list(res.failed_indices),
            "processes": started}


# --------------------------------------------------------------------------- client side
def worker_namespace(args, plan) -> Any:
    """The job as a worker plans it: absolute paths, the whole range as plan, no farm or
    client-only flags."""
    ns = copy.copy(args)
    for flag in _FILE_FLAGS:
        if getattr(ns, flag, None):
            setattr(ns, flag, os.path.abspath(getattr(ns, flag)))
    if ns.override:
        ns.override = [os.path.abspath(p) for p in ns.override]
    if ns.ocioConfig and os.path.exists(ns.ocioConfig):
        ns.ocioConfig = os.path.abspath(ns.ocioConfig)
    if ns.frames and not ns.planFrames:
        ns.planFrames = ns.frames
    for flag in ("scheduler", "workers", "chunk", "movie", "contactSheet", "stats"):
        setattr(ns, flag, None)
    ns.skip_existing = False
    ns.argv = [a for a in getattr(args, "argv", ()) if a.startswith("-")]
    if getattr(ns, "frameTimeout", None):     # the watchdog's render processes: hdfx render
        from hdfx.output.watchdog import _strip  # as given, in the client's folder

        ns.watch_argv = _strip(list(getattr(args, "argv", ())), _CLIENT_FLAGS)
        ns.watch_cwd = os.getcwd()
        ns.watch_times = list(plan.times)
        ns.watch_paths = [plan.color_file(i) for i in range(len(plan.times))]
    return ns


#: Flags a chunk's render process is not given (the client's; --frames: the chunk's own).
_CLIENT_FLAGS = {"--scheduler": 1, "--workers": 1, "--chunk": 1, "--retries": 1,
                 "--movie": 1, "--contactSheet": 1, "--stats": 1, "--skip-existing": 0,
                 "--frames": 1, "-f": 1, "--planFrames": 1, "--frameTimeout": 1}


def default_chunk(frames: int, workers: int) -> int:
    """Four tasks per worker: late chunks balance the load, a retry repeats few frames."""
    return max(1, math.ceil(frames / max(1, 4 * workers)))


def _connect(args, log):
    from distributed import Client, LocalCluster

    spec = args.scheduler
    if spec == "local":
        n = args.workers or os.cpu_count() or 2
        if n < 1:
            raise HdfxError(f"--workers must be >= 1, got {n}")
        log.debug(f"starting a LocalCluster of {n} worker process(es)")
        import warnings

        import dask

        with warnings.catch_warnings(), dask.config.set(LOCAL_CONFIG):
            warnings.simplefilter("ignore")     # "port 8787 in use" and the like: not ours
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
        return Client(cluster), cluster
    if not spec.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
        raise HdfxError(f"--scheduler {spec!r}: expected 'local' or a scheduler address "
                        f"such as tcp://HOST:8786")
    if args.workers:
        raise HdfxError("--workers is for --scheduler local; a running cluster has its own")
    try:
        return Client(spec, timeout=20), None
    except (OSError, TimeoutError) as exc:
        raise HdfxError(f"--scheduler {spec}: cannot reach the scheduler ({exc})") from None


def run_farm(args, plan, log, progress) -> dict:
    """Render ``plan`` on Dask; the records, skips, engine stats and a farm summary."""
    if args.chunk is not None and args.chunk < 1:
        raise HdfxError(f"--chunk must be >= 1, got {args.chunk}")
    if args.retries < 0:
        raise HdfxError(f"--retries must be >= 0, got {args.retries}")
    if args.renderer == "reference":
        log.warning("--scheduler with --renderer reference: each worker also runs "
                    f"--threads {args.threads} threads")
    n = len(plan.times)
    todo, skipped = [], 0
    for i in range(n):
        if args.skip_existing and plan.complete(i):
            skipped += 1
            progress.frame(plan.times[i], plan.color_file(i), None, skipped=True)
        else:
            todo.append(i)
    summary: dict[str, Any] = {"scheduler": args.scheduler, "chunks": 0, "chunk_size": None,
                               "workers": 0, "chunks_restarted": 0, "worker_open_ms": {}}
    if not todo:
        return {"records": [], "skipped": skipped, "engine": _no_engine(), "summary": summary}
    for name in ("distributed", "distributed.nanny", "distributed.scheduler",
                 "distributed.worker", "distributed.core"):
        logging.getLogger(name).setLevel(logging.CRITICAL if not log.enabled("debug")
                                         else logging.WARNING)
    client, cluster = _connect(args, log)
    events: queue.Queue = queue.Queue()
    try:
        workers = len(client.scheduler_info().get("workers", {}))
        if workers == 0:
            client.wait_for_workers(1, timeout=60)
            workers = len(client.scheduler_info().get("workers", {}))
        size = args.chunk or default_chunk(len(todo), workers)
        chunks = [todo[k:k + size] for k in range(0, len(todo), size)]
        summary.update(chunks=len(chunks), chunk_size=size, workers=workers)
        log.debug(f"{len(todo)} frame(s) in {len(chunks)} chunk(s) of {size} on {workers} "
                  f"worker(s) at {client.scheduler.address}")
        client.subscribe_topic(TOPIC, lambda event: events.put(event[1]))
        ns = worker_namespace(args, plan)
        token = f"{os.getpid()}-{time.time_ns()}"
        futures = [client.submit(render_chunk, ns, c, k, key=f"hdfx-chunk-{k}-{token}",
                                 retries=args.retries, pure=False)
                   for k, c in enumerate(chunks)]
        results = _follow(client, futures, events, plan, progress, log, summary, chunks)
    finally:
        try:
            client.unsubscribe_topic(TOPIC)
        except Exception:   # noqa: BLE001 - closing anyway
            pass
        client.close()
        if cluster is not None:
            cluster.close()
    failed = [tuple(f) for res in sorted(results, key=lambda r: r["chunk"])
              for f in res.get("failed", [])]
    summary["frames_failed"] = [{"frame": f, "reason": r} for f, r in failed]
    if "processes" in results[0]:
        summary["render_processes"] = sum(res["processes"] for res in results)
    records = [r for res in sorted(results, key=lambda r: r["chunk"]) for r in res["records"]]
    engine = dict(results[0]["engine"])
    engine["warnings"] = list(dict.fromkeys(w for res in results
                                            for w in res["engine"]["warnings"]))
    opens = [res["open_ms"] for res in results if res["open_ms"] is not None]
    engine["startup_ms"] = round(sorted(opens)[len(opens) // 2], 1) if opens else None
    summary["frames_replayed"] = sum(r.get("replayed", 0) for r in records)
    summary["worker_open_ms"] = {res["worker"]: res["open_ms"] for res in results
                                 if res["open_ms"] is not None}
    return {"records": records, "skipped": skipped, "engine": engine, "summary": summary}


def _follow(client, futures, events, plan, progress, log, summary, chunks) -> list[dict]:
    """Wait for the chunks, reporting frames as workers write them."""
    from distributed import wait
    from distributed.scheduler import KilledWorker

    started: dict[int, int] = {}
    reported: set[int] = set()

    def drain() -> None:
        while True:
            try:
                msg = events.get_nowait()
            except queue.Empty:
                return
            if msg.get("event") == "start":
                k = msg["chunk"]
                started[k] = started.get(k, 0) + 1
                if started[k] > 1:
                    summary["chunks_restarted"] += 1
                    c = chunks[k]
                    log.warning(f"chunk {k} (frames {_span(plan, c)}) restarted on worker "
                                f"{msg['worker']} (attempt {started[k]})", event="restart",
                                chunk=k, worker=msg["worker"])
                else:
                    log.debug(f"chunk {k} (frames {_span(plan, chunks[k])}) on worker "
                              f"{msg['worker']} (pid {msg['pid']})")
            elif msg.get("event") == "frame" and msg["index"] not in reported:
                reported.add(msg["index"])
                progress.frame(plan.times[msg["index"]], msg["path"], msg["ms"],
                               worker=str(msg["worker"]))

    pending = set(futures)
    try:
        while pending:
            try:
                _, pending = wait(pending, timeout=0.2, return_when="FIRST_COMPLETED")
            except TimeoutError:
                pass
            drain()
            for f in futures:
                if f.status == "error":
                    f.result()              # raises the task's exception here
                if f.status == "finished" and "error" in f.result():
                    client.cancel(list(pending))
                    raise HdfxError(f.result()["error"])
        results = [f.result() for f in futures]
    except KilledWorker as exc:
        raise HdfxError(f"a chunk lost its worker too many times ({exc}); see the "
                        f"workers' logs") from None
    time.sleep(0.3)                         # the last frame events may trail the results
    drain()
    for res in results:                     # frames whose events never arrived
        failed = set(res.get("failed_indices", ()))
        for i in chunks[res["chunk"]]:
            if i not in reported and i not in failed:
                reported.add(i)
                progress.frame(plan.times[i], plan.color_file(i), None)
    return results


def _span(plan, indices: list[int]) -> str:
    a, b = plan.times[indices[0]], plan.times[indices[-1]]
    fmt = (lambda t: "default" if t is None else f"{t:g}")
    return fmt(a) if len(indices) == 1 else f"{fmt(a)}-{fmt(b)}"


def _no_engine() -> dict:
    return {"gl_renderer": None, "gl_version": None, "aa_samples": None, "reversed_z": None,
            "startup_ms": None, "up_axis": None, "meters_per_unit": None, "camera": None,
            "resolution": None, "prims": None, "time_varying_prims": None,
            "dome_prefilter_ms": {}, "warnings": [], "specialisation": [], "programs": [],
            "shader_cache_dir": None}
