"""Benchmark commands: figures printed, never asserted (tests must not time things).

``hdfx bench frames STAGE``  renders a frame range several times in one process and prints the
                             median ms per frame of each run, the per-phase medians, and the
                             first (cold) frame.
``hdfx bench idle STAGE``    renders one frame, then syncs and commits many further time codes
                             and prints the median sync + commit ms per time code: on a static
                             stage, a frame in which nothing changed (the "1,000 static prims
                             in 5 ms" target).

Medians over repeated runs, reported with the GL renderer, because these machines are shared
and noisy.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time


def add_parser(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks that print figures")
    bsub = p.add_subparsers(dest="bench", required=True)
    f = bsub.add_parser("frames", help="median ms per frame over a range, several runs")
    f.add_argument("stage")
    f.add_argument("--frames", help="FrameSpec (default: the stage's start:end)")
    f.add_argument("--runs", type=int, default=3)
    f.add_argument("--imageWidth", type=int, default=640)
    f.add_argument("--imageHeight", type=int)
    f.add_argument("--camera")
    f.add_argument("--aa", type=int, default=4)
    f.add_argument("--aov", nargs="+", default=["color"])
    f.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    k = bsub.add_parser("tracking", help="median ms per frame with change tracking and "
                        "with everything rebuilt each frame (the 2004 paper), and the ratio")
    k.add_argument("stage")
    k.add_argument("--frames", help="FrameSpec (default: the stage's start:end)")
    k.add_argument("--runs", type=int, default=2)
    k.add_argument("--imageWidth", type=int, default=640)
    k.add_argument("--imageHeight", type=int)
    k.add_argument("--aa", type=int, default=4)
    k.add_argument("--json", metavar="FILE")
    a = bsub.add_parser("accuracy", help="sweep each GL quality knob against the reference "
                        "renderer: median ms and FLIP / relative MSE per setting, with a "
                        "table and a plot")
    a.add_argument("stage")
    a.add_argument("--frame", type=float, help="time code (default: the stage's start)")
    a.add_argument("--camera")
    a.add_argument("--imageWidth", type=int, default=320)
    a.add_argument("--imageHeight", type=int)
    a.add_argument("--spp", type=int, default=64, help="reference samples per pixel per seed")
    a.add_argument("--runs", type=int, default=3, help="timed GL renders per setting")
    a.add_argument("--knobs", nargs="+", metavar="FIELD",
                   help="only these RenderSettings fields (default: every knob)")
    a.add_argument("--no-presets", action="store_true", help="do not measure the presets")
    a.add_argument("--out", default="accuracy", metavar="DIR",
                   help="folder for accuracy.json/.csv/.md/.png and reference.exr")
    a.add_argument("--deactivate", nargs="+", default=[], metavar="PRIM",
                   help="deactivate these prims first (isolate an error source)")
    a.add_argument("--reuse-reference", action="store_true",
                   help="reuse OUT/reference_seeds.npz from an earlier run of the same frame")
    a.add_argument("--json", metavar="FILE")
    i = bsub.add_parser("idle", help="sync + commit of frames in which nothing changed")
    i.add_argument("stage")
    i.add_argument("--repeats", type=int, default=200)
    i.add_argument("--imageWidth", type=int, default=64)
    i.add_argument("--json", metavar="FILE")
    from hdfx.bench_hardcases import add_parser as add_hardcases
    add_hardcases(bsub)
    from hdfx.viewer.bench import add_parser as add_view_bench      # `hdfx bench view`

    add_view_bench(bsub)


def _engine(args):
    from hdfx.engine import Engine, RenderSettings

    engine = Engine(settings=RenderSettings(samples=getattr(args, "aa", 4)))
    engine.open(args.stage)
    return engine


def bench_frames(args) -> dict:
    from hdfx.output.frames import parse_frame_spec

    t_start = time.perf_counter()
    engine = _engine(args)
    if args.frames:
        frames = parse_frame_spec(args.frames)
    else:
        s, e = engine.delegate.frame_range()
        frames = [float(x) for x in range(int(s), int(e) + 1)]
    runs = []
    first_frame_ms = None
    for r in range(args.runs):
        per_frame, phases = [], {}
        for t in frames:
            fr = engine.render(t, camera=args.camera, width=args.imageWidth,
                               height=args.imageHeight, aovs=tuple(args.aov))
            if first_frame_ms is None:
                first_frame_ms = (time.perf_counter() - t_start) * 1e3
            per_frame.append(fr.ms["total"])
            for k, v in fr.ms.items():
                phases.setdefault(k, []).append(v)
        runs.append({"median_ms": statistics.median(per_frame),
                     "phases_median_ms": {k: statistics.median(v) for k, v in phases.items()},
                     "max_ms": max(per_frame)})
        print(f"run {r + 1}: {len(frames)} frames {fr.width}x{fr.height}, median "
              f"{runs[-1]['median_ms']:.1f} ms/frame (max {runs[-1]['max_ms']:.1f}); phases "
              + ", ".join(f"{k} {v:.1f}" for k, v in runs[-1]["phases_median_ms"].items()))
    out = {"stage": args.stage, "gl_renderer": engine.gl.renderer, "frames": len(frames),
           "resolution": [fr.width, fr.height], "aa_samples": engine.samples,
           "first_frame_ms_from_engine_start": first_frame_ms, "runs": runs,
           "median_of_runs_ms": statistics.median(r["median_ms"] for r in runs)}
    print(f"median over {args.runs} runs: {out['median_of_runs_ms']:.1f} ms/frame on "
          f"{engine.gl.renderer}; first frame {first_frame_ms:.0f} ms after engine start")
    engine.close()
    return out


def bench_idle(args) -> dict:
    engine = _engine(args)
    engine.render(engine.delegate.frame_range()[0], width=args.imageWidth)
    idx, reg, dlg = engine.index, engine.registry, engine.delegate
    start = dlg.frame_range()[0]
    samples = []
    for k in range(args.repeats):
        t = start + 1 + k          # a new time each repeat: only time-varying prims get dirty
        t0 = time.perf_counter()
        dlg.set_time(t)
        report = idx.sync(dlg, t)
        reg.commit(idx, report.changed)
        samples.append((time.perf_counter() - t0) * 1e3)
    meshes = sum(1 for p in idx.rprims.values() if p.kind == "mesh")
    varying = len(dlg.time_index)
    out = {"stage": args.stage, "meshes": meshes, "time_varying_prims": varying,
           "repeats": args.repeats,
           "median_sync_commit_ms": statistics.median(samples),
           "p90_sync_commit_ms": sorted(samples)[int(0.9 * len(samples))]}
    what = "an unchanged frame" if varying == 0 else f"a new time ({varying} time-varying prims)"
    print(f"{meshes} meshes: sync+commit of {what}: median "
          f"{out['median_sync_commit_ms']:.4f} ms, p90 {out['p90_sync_commit_ms']:.4f} ms "
          f"over {args.repeats} repeats")
    engine.close()
    return out


def bench_tracking(args) -> dict:
    """Both modes in one process, alternating runs, so machine noise hits both alike."""
    from hdfx.engine import Engine, RenderSettings
    from hdfx.output.frames import parse_frame_spec

    medians: dict[str, list[float]] = {"tracked": [], "untracked": []}
    renderer = ""
    for r in range(args.runs):
        for mode in ("tracked", "untracked"):
            engine = Engine(settings=RenderSettings(samples=args.aa,
                                                    change_tracking=mode == "tracked"))
            engine.open(args.stage)
            if args.frames:
                frames = parse_frame_spec(args.frames)
            else:
                s, e = engine.delegate.frame_range()
                frames = [float(x) for x in range(int(s), int(e) + 1)]
            engine.prepare_range(frames)
            per = [engine.render(t, width=args.imageWidth, height=args.imageHeight).ms["total"]
                   for t in frames]
            medians[mode].append(statistics.median(per[1:] if len(per) > 1 else per))
            renderer = engine.gl.renderer
            engine.close()
            print(f"run {r + 1} {mode}: median {medians[mode][-1]:.1f} ms/frame over "
                  f"{len(frames)} frames (first frame excluded)")
    t, u = statistics.median(medians["tracked"]), statistics.median(medians["untracked"])
    print(f"tracked {t:.1f} ms/frame, untracked {u:.1f} ms/frame: untracked/tracked = "
          f"{u / t:.2f}x on {renderer}")
    return {"stage": args.stage, "gl_renderer": renderer, "tracked_ms": t, "untracked_ms": u,
            "ratio": u / t, "runs": medians}


def bench_accuracy(args) -> dict:
    import os

    import numpy as np

    from hdfx.reference.accuracy import run_accuracy

    reference = None
    kept = os.path.join(args.out, "reference_seeds.npz")
    if args.reuse_reference and os.path.exists(kept):
        z = np.load(kept)
        reference = (z["a"], z["b"], float(z["ms"]))
    report = run_accuracy(args.stage, frame=args.frame, camera=args.camera,
                          width=args.imageWidth, height=args.imageHeight, spp=args.spp,
                          runs=args.runs, out_dir=args.out, knobs=args.knobs,
                          presets=not args.no_presets, reference=reference,
                          deactivate=tuple(args.deactivate))
    print(f"wrote {args.out}/accuracy.json, .csv, .md, .png")
    return report.as_dict()


def bench_hardcases(args) -> dict:
    from hdfx.bench_hardcases import bench_hardcases as run
    return run(args)


def _bench_view(args) -> dict:
    from hdfx.viewer.bench import bench_view

    return bench_view(args)


def run_bench(args: argparse.Namespace) -> int:
    out = {"frames": bench_frames, "idle": bench_idle, "tracking": bench_tracking,
           "accuracy": bench_accuracy, "hardcases": bench_hardcases,
           "view": _bench_view}[args.bench](args)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0
