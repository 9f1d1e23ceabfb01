"""Interleaved A/B draw timing of bench stages on two checkouts (issue 11's light sweep).

Each round runs one worker process per interpreter (``--python``, e.g. this checkout's
venv and a baseline commit's); a worker opens every stage in its own Engine (all on one GL
context), renders each
once (compiles, shadow maps), then renders the stages in turn, ``--frames`` times each, so
load on a shared machine hits every stage alike. Prints per interpreter and stage the
minimum and median ``ms.draw`` / ``ms.total`` over all rounds (the minimum is the figure
least disturbed by other processes), and the per-light slope between the first and the
last stage when ``--lights`` gives their light counts.

A ``--python`` entry may carry RenderSettings fields as JSON after ``@``, so one checkout
runs as several variants (the deferred and forward shading paths against a baseline):
``--python .venv/bin/python@'{"shading_path": "forward"}' .venv/bin/python B/.venv/bin/python``.
``--cpu`` also reports the process CPU time of the main pass (llvmpipe's threads included):
on a machine shared with other jobs it moves far less than the wall-clock ``ms.draw``.
``--lighting-pass`` adds the process CPU time of the deferred lighting pass alone
(``ctx.finish()`` before and after it; 0 where a frame has none).

Run: python usd_scenes/bench/ab_draw.py --python A/.venv/bin/python B/.venv/bin/python
         --stages usd_scenes/bench/lights_1.usda usd_scenes/bench/lights_16.usda
         --lights 1 16 [--rounds 2] [--frames 3] [--imageWidth 640] [--aa 4] [--cpu]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import tempfile

WORKER = r"""
import json, sys, time
from hdfx.engine import Engine, RenderSettings
from hdfx.gl.context import create_context
stages, width, aa, frames, extra, lighting, at = json.loads(sys.argv[1])
gl = create_context()           # one context for every engine (as the tests share one)
engines = []
def cpu_timed(run, e, attr):
    # run, with the process CPU time of each call (llvmpipe's threads included, the driver
    # finished on both sides) stored as e.<attr> in ms
    def timed(*a, **k):
        e.gl.ctx.finish()
        t0 = time.process_time()
        r = run(*a, **k)
        e.gl.ctx.finish()
        setattr(e, attr, (time.process_time() - t0) * 1e3)
        return r
    return timed
for s in stages:
    e = Engine(gl=gl, settings=RenderSettings(samples=aa, **extra))
    e.open(s)
    e.render(at, width=width)
    mp = e.main_pass
    mp.execute = cpu_timed(mp.execute, e, "cpu_ms")
    e.lp_ms = 0.0
    if lighting:                # the deferred lighting pass alone (finish() around it)
        mp.deferred.execute = cpu_timed(mp.deferred.execute, e, "lp_ms")
    engines.append(e)
out = {s: [] for s in stages}
for _ in range(frames):
    for s, e in zip(stages, engines):
        f = e.render(at, width=width)
        out[s].append((f.ms["draw"], f.ms["total"], e.cpu_ms, e.lp_ms))
print(json.dumps(out))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--python", nargs="+", required=True)
    ap.add_argument("--stages", nargs="+", required=True)
    ap.add_argument("--lights", nargs="+", type=int)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--frames", type=int, default=3)
    ap.add_argument("--imageWidth", type=int, default=640)
    ap.add_argument("--aa", type=int, default=4)
    ap.add_argument("--cpu", action="store_true")
    ap.add_argument("--lighting-pass", action="store_true",
                    help="also the process CPU ms of the deferred lighting pass alone "
                         "(ctx.finish() before and after DeferredLighting.execute)")
    ap.add_argument("--time", type=float, help="the time code rendered (default: the "
                                               "stage's default time)")
    ap.add_argument("--json")
    args = ap.parse_args()
    stages = [os.path.abspath(s) for s in args.stages]
    got = {py: {s: [] for s in stages} for py in args.python}
    caches = {py: tempfile.mkdtemp(prefix="hdfx-ab-") for py in args.python}
    for r in range(args.rounds):
        for py in args.python:
            env = dict(os.environ, HDFX_CACHE_DIR=caches[py])
            exe, _, extra = py.partition("@")
            res = subprocess.run([exe, "-c", WORKER, json.dumps([stages, args.imageWidth,
                                                                args.aa, args.frames,
                                                                json.loads(extra or "{}"),
                                                                args.lighting_pass,
                                                                args.time])],
                                 capture_output=True, text=True, env=env, check=True)
            for s, v in json.loads(res.stdout.strip().splitlines()[-1]).items():
                got[py][s].extend(v)
            print(f"round {r + 1} {py} done", flush=True)
    report = {}
    for py in args.python:
        report[py] = {}
        for s in stages:
            draws = [v[0] for v in got[py][s]]
            totals = [v[1] for v in got[py][s]]
            cpus = [v[2] for v in got[py][s]]
            lps = [v[3] for v in got[py][s]]
            report[py][s] = {"draw_min": min(draws), "draw_median": statistics.median(draws),
                             "total_min": min(totals),
                             "total_median": statistics.median(totals),
                             "cpu_min": min(cpus), "cpu_median": statistics.median(cpus),
                             "lighting_cpu_min": min(lps),
                             "lighting_cpu_median": statistics.median(lps)}
            x = report[py][s]
            cpu = (f", main-pass CPU min {x['cpu_min']:.0f} median {x['cpu_median']:.0f} ms"
                   if args.cpu else "")
            if args.lighting_pass:
                cpu += (f", lighting-pass CPU min {x['lighting_cpu_min']:.0f} median "
                        f"{x['lighting_cpu_median']:.0f} ms")
            print(f"{py}  {os.path.basename(s)}: draw min {x['draw_min']:.0f} median "
                  f"{x['draw_median']:.0f} ms, total min {x['total_min']:.0f} median "
                  f"{x['total_median']:.0f} ms{cpu}")
        if args.lights and len(args.lights) == len(stages) and len(stages) > 1:
            a, b = report[py][stages[0]], report[py][stages[-1]]
            n = args.lights[-1] - args.lights[0]
            for k in ("draw_min", "draw_median") + (("cpu_median",) if args.cpu else ()) + (
                    ("lighting_cpu_median",) if args.lighting_pass else ()):
                print(f"{py}  per extra light ({k}): {(b[k] - a[k]) / n:.1f} ms")
            report[py]["per_light_draw_min_ms"] = (b["draw_min"] - a["draw_min"]) / n
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
