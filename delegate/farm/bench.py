"""Farm throughput: ``python -m hdfx.farm.bench [--reps N] [--frames 1:22] OUT_DIR``.

Renders the sample shot's range (``--renderSettingsPrimPath /Render/Settings``) four ways,
interleaved rep by rep so that the machine's load drifts over all of them alike: one
process; ``--scheduler local --workers 2``; ``hdfx farm plan --chunk N`` piped into
``xargs -P2``; and ``--scheduler tcp://...`` on a 2-worker cluster started before the
timing (a new output folder, so a new job, each rep). Prints each arrangement's wall-clock seconds per rep, the medians, frames per
second and the ratio to the best, whether every arrangement wrote the same bytes as the
single process, and the movie encoding cost per frame (H.264 and ProRes) of the frames.
"""
from __future__ import annotations

import argparse
import filecmp
import json
import os
import shlex
import shutil
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SHOT = os.path.join(ROOT, "usd_scenes", "sample_shot", "sample_shot.usda")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hdfx.farm.bench")
    ap.add_argument("out")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--frames", default="1:22")
    ap.add_argument("--chunk", type=int, default=11, help="xargs chunk size (default 11)")
    a = ap.parse_args(argv)
    hdfx = [sys.executable, "-m", "hdfx.cli"]
    common = ["--frames", a.frames, "--renderSettingsPrimPath", "/Render/Settings", "-q"]

    def out(name):
        return os.path.join(a.out, name, "s.####.png")

    arrangements = {
        "one process": lambda: [hdfx + ["render", SHOT, out("single")] + common],
        "LocalCluster 2 workers": lambda: [hdfx + ["render", SHOT, out("cluster")] + common +
                                           ["--scheduler", "local", "--workers", "2"]],
        f"xargs -P2 chunks of {a.chunk}": lambda: [
            "sh", "-c", shlex.join(hdfx + ["farm", "plan", SHOT, out("xargs"), "--chunk",
                                           str(a.chunk), "--hdfx", shlex.join(hdfx)] +
                                   common) + " | xargs -P2 -d '\\n' -n1 sh -c"],
    }
    # A cluster that is already running (started here, outside the timing, as a farm's would
    # be): each rep a new output folder, so a new job whose engines the workers open anew.
    import logging

    import dask
    from distributed import LocalCluster

    from hdfx.farm.dask_farm import LOCAL_CONFIG

    with dask.config.set(LOCAL_CONFIG):
        running = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
    rep_box = [0]
    arrangements["running cluster tcp:// 2 workers"] = lambda: [
        hdfx + ["render", SHOT, out(f"tcp{rep_box[0]}")] + common +
        ["--scheduler", running.scheduler_address]]
    folders = {"one process": "single", "LocalCluster 2 workers": "cluster",
               "running cluster tcp:// 2 workers": "tcp"}
    times: dict[str, list[float]] = {k: [] for k in arrangements}
    for rep in range(a.reps):
        rep_box[0] = rep
        for name, cmd in arrangements.items():
            folder = os.path.join(a.out, folders.get(name, "xargs"))
            if name.startswith("running"):
                folder += str(rep)
            shutil.rmtree(folder, ignore_errors=True)
            argv_ = cmd()
            t0 = time.perf_counter()
            if argv_[0] == "sh":
                proc = subprocess.run(argv_, capture_output=True, text=True)
            else:
                proc = subprocess.run(argv_[0], capture_output=True, text=True)
            dt = time.perf_counter() - t0
            if proc.returncode != 0:
                print(proc.stderr, file=sys.stderr)
                return 1
            times[name].append(dt)
            print(f"rep {rep + 1} {name}: {dt:.2f} s", flush=True)
    single = os.path.join(a.out, "single")
    names = sorted(os.listdir(single))
    running.close()
    same = {f: all(filecmp.cmp(os.path.join(single, n), os.path.join(a.out, f, n),
                               shallow=False) for n in names)
            for f in ["cluster", "xargs"] + [f"tcp{r}" for r in range(a.reps)]}
    med = {k: statistics.median(v) for k, v in times.items()}
    best = min(med.values())
    n = len(names)
    result = {"frames": n, "reps": a.reps, "seconds": times, "median_s": med,
              "frames_per_s": {k: n / v for k, v in med.items()},
              "vs_best": {k: v / best for k, v in med.items()},
              "vs_one_process": {k: med["one process"] / v for k, v in med.items()},
              "identical_to_one_process": same}
    from hdfx.output.movie import encode_movie

    paths = [os.path.join(single, p) for p in names]
    result["movie"] = {c: encode_movie(paths, os.path.join(a.out, f"m.{ext}"), 24.0, c)
                       for c, ext in (("h264", "mp4"), ("prores", "mov"))}
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
