"""Benchmark commands: figures printed, never asserted (tests must not time things).

``hdfx bench frames STAGE``  renders a frame range several times in one process and prints the
                             median ms per frame of each run, the per-phase medians, and the
                             first (cold) frame.
``hdfx bench startup STAGE`` process start to the first frame on disk of ``hdfx render``, cold
                             (an empty $HDFX_CACHE_DIR, MESA_SHADER_CACHE_DISABLE=true) and
                             warm (the caches a previous run filled), with the compile / link /
                             first-draw split per program; ``--compare PYTHON`` runs another
                             checkout's interpreter interleaved (the baseline of a change).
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
import os
import statistics
import time


def add_parser(sub) -> None:
    from hdfx.cli import BENCH_HELP

    p = sub.add_parser("bench", help=BENCH_HELP)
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
    f.add_argument("--set", nargs="+", default=[], metavar="FIELD=VALUE",
                   help="RenderSettings fields, e.g. shadow_filter=pcf (what a cost is made of)")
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
    a.add_argument("--budget", action="store_true",
                   help="the error budget instead of the sweep: each light alone, diffuse "
                        "and specular lobes, shadows off, the dome without its occlusion, "
                        "each against its own (cached) reference; writes OUT/budget.md/.json")
    a.add_argument("--quality", default="final",
                   help="--budget: the preset whose GL frames are judged (default final; "
                        "'default': RenderSettings' defaults)")
    a.add_argument("--images", action="store_true",
                   help="--budget: also write OUT/images/<source>.png (GL | reference | "
                        "difference) and <source>_flip.png per source")
    a.add_argument("--reuse-reference", action="store_true",
                   help="reuse OUT/reference_seeds.npz from an earlier run of the same frame")
    a.add_argument("--json", metavar="FILE")
    u = bsub.add_parser("startup", help="process start to the first frame on disk, cold and "
                        "warm, with the compile / link / first-draw split per program")
    u.add_argument("stage")
    u.add_argument("--frame", default=None, help="the frame to render (default: the start)")
    u.add_argument("--imageWidth", type=int, default=640)
    u.add_argument("--aa", type=int, default=4)
    u.add_argument("--runs", type=int, default=1, help="cold + warm pairs per interpreter")
    u.add_argument("--compare", metavar="PYTHON", default=None,
                   help="also time this interpreter's hdfx (another checkout's venv), "
                        "alternating with this one")
    u.add_argument("--modes", nargs="+", default=["cold", "warm"], choices=["cold", "warm"])
    u.add_argument("--timeout", type=float, default=1800.0, help="seconds per render")
    u.add_argument("--json", metavar="FILE")
    i = bsub.add_parser("idle", help="sync + commit of frames in which nothing changed")
    i.add_argument("stage")
    i.add_argument("--repeats", type=int, default=200)
    i.add_argument("--imageWidth", type=int, default=64)
    i.add_argument("--json", metavar="FILE")
    from hdfx.bench_hardcases import add_parser as add_hardcases
    add_hardcases(bsub)
    from hdfx.viewer.bench import add_parser as add_view_bench      # `hdfx bench view`

    add_view_bench(bsub)


def _settings_overrides(pairs: list[str]) -> dict:
    """``FIELD=VALUE`` pairs as RenderSettings keywords, each VALUE parsed as the field's
    default's type (None defaults: int, then float, then the string)."""
    import dataclasses

    from hdfx.engine import RenderSettings
    from hdfx.errors import HdfxError

    fields = {f.name: f for f in dataclasses.fields(RenderSettings)}
    out = {}
    for pair in pairs:
        name, _, raw = pair.partition("=")
        if name not in fields or not _:
            raise HdfxError(f"--set {pair}: expected FIELD=VALUE with a RenderSettings field "
                            f"({', '.join(sorted(fields))})")
        default = fields[name].default
        if isinstance(default, bool):
            out[name] = raw.lower() in ("1", "true", "yes", "on")
        elif isinstance(default, (int, float)) and not isinstance(default, bool):
            out[name] = type(default)(raw)
        elif raw.lower() == "none":
            out[name] = None
        else:
            for cast in (int, float, str):
                try:
                    out[name] = cast(raw)
                    break
                except ValueError:
                    continue
    return out


def _engine(args):
    from hdfx.engine import Engine, RenderSettings

    engine = Engine(settings=RenderSettings(samples=getattr(args, "aa", 4),
                                            **_settings_overrides(getattr(args, "set", []))))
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

    if args.budget:
        return _bench_budget(args)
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


def _bench_budget(args) -> dict:
    from hdfx.engine import Engine, RenderSettings
    from hdfx.errors import HdfxError
    from hdfx.quality import PRESETS, apply_preset
    from hdfx.reference.budget import run_budget

    if args.quality != "default" and args.quality not in PRESETS:
        raise HdfxError(f"--quality: one of default, {', '.join(PRESETS)}")
    settings = (RenderSettings() if args.quality == "default"
                else apply_preset(RenderSettings(), args.quality))
    frame, camera = args.frame, args.camera
    eng = Engine(settings=RenderSettings())
    try:
        eng.open(args.stage)
        if camera is None:
            path = eng.stage.GetMetadata("renderSettingsPrimPath") or "/Render/Settings"
            rs = eng.delegate.render_settings(path)
            camera = rs.get("camera") if rs else None
        if frame is None:
            frame = eng.delegate.frame_range()[0]
    finally:
        eng.close()
    report = run_budget(args.stage, settings, frame, camera, args.imageWidth,
                        args.imageHeight, args.spp, args.out,
                        images=getattr(args, "images", False))
    print(f"wrote {args.out}/budget.md, budget.json")
    return report.as_dict()


def bench_hardcases(args) -> dict:
    from hdfx.bench_hardcases import bench_hardcases as run
    return run(args)


def _bench_view(args) -> dict:
    from hdfx.viewer.bench import bench_view

    return bench_view(args)


def _startup_once(python: str, args, cache: str, cold: bool, out_dir: str) -> dict:
    """One ``hdfx render`` process of ``python``: wall time to exit, its stats' startup_ms
    (process start to the first frame on disk) and per program compile / link / first draw."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, HDFX_CACHE_DIR=cache, HDFX_TIME_COMPILE="1")
    env.pop("MESA_SHADER_CACHE_DIR", None)
    if cold:
        env["MESA_SHADER_CACHE_DISABLE"] = "true"
    else:
        env.pop("MESA_SHADER_CACHE_DISABLE", None)
    stats = os.path.join(out_dir, "stats.json")
    cmd = [python, "-c", "import sys; from hdfx.cli import main; sys.exit(main())", "render",
           args.stage, os.path.join(out_dir, "frame.png"), "--imageWidth",
           str(args.imageWidth), "--aa", str(args.aa), "--stats", stats, "--quiet"]
    cmd += ["--frames", str(args.frame)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=args.timeout)
    wall = (time.perf_counter() - t0) * 1e3
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr[-2000:])
        raise RuntimeError(f"{python}: hdfx render exited {proc.returncode}")
    with open(stats) as f:
        st = json.load(f)
    programs = []
    for p in st.get("programs", []):
        c = p.get("compile_ms")
        programs.append({"key": p["key"], "compile_ms": c,
                         # a driver-cache hit at link can make the separate compile the
                         # slower one: then the split says link 0
                         "link_ms": max(p["link_ms"] - c, 0.0) if c is not None else None,
                         "compile_link_ms": p["link_ms"], "first_draw_ms": p["first_draw_ms"]})
    # The extra timed compiles are not part of a normal start: taken off the startup.
    extra = sum(p["compile_ms"] or 0.0 for p in programs)
    frame_ms = st["frames"][0]["ms"] if st.get("frames") else None
    startup = st.get("startup_ms") - extra
    return {"wall_ms": wall, "startup_ms": startup,
            "startup_with_timing_ms": st.get("startup_ms"), "programs": programs,
            "frame_ms": frame_ms,
            # the interpreter, imports, context, stage and the write: not the frame
            "outside_frame_ms": startup - (frame_ms["total"] - extra) if frame_ms else None}


def _program_label(key: str) -> str:
    frag = key.split("+", 1)[-1].split("[", 1)[0]
    return frag.replace(".frag.glsl", "")


def bench_startup(args) -> dict:
    """Cold and warm start of ``hdfx render STAGE`` in fresh processes. Cold: an empty cache
    folder and Mesa's shader cache off; warm: a second process on the caches of an untimed
    run with the driver cache on. With ``--compare``, the other interpreter runs between
    each of ours, so machine noise hits both alike."""
    import shutil
    import statistics as stats_
    import sys
    import tempfile

    pythons = [("this", sys.executable)] + ([("compare", args.compare)] if args.compare else [])
    results: dict[str, dict[str, list]] = {label: {m: [] for m in args.modes}
                                           for label, _ in pythons}
    if args.frame is None:
        from pxr import Usd

        stage = Usd.Stage.Open(args.stage)
        args.frame = str(int(stage.GetStartTimeCode()))
    for r in range(args.runs):
        for label, python in pythons:
            root = tempfile.mkdtemp(prefix="hdfx-startup-")
            try:
                cache = os.path.join(root, "cache")
                for mode in args.modes:
                    if mode == "warm":
                        # a cold run keeps the driver cache off: fill the caches, untimed
                        _startup_once(python, args, cache, False, root)
                    res = _startup_once(python, args, cache, mode == "cold", root)
                    results[label][mode].append(res)
                    out = res["outside_frame_ms"]
                    print(f"run {r + 1} {label} {mode}: startup {res['startup_ms']:.0f} ms "
                          f"(process wall {res['wall_ms']:.0f} ms"
                          + (f"; outside the frame {out:.0f} ms" if out is not None else "")
                          + ")")
                    for p in res["programs"]:
                        c = "-" if p["compile_ms"] is None else f"{p['compile_ms']:.0f}"
                        lk = "-" if p["link_ms"] is None else f"{p['link_ms']:.0f}"
                        fd = "-" if p["first_draw_ms"] is None else f"{p['first_draw_ms']:.0f}"
                        print(f"    {_program_label(p['key']):<24} compile {c:>6} link {lk:>6} "
                              f"(compile+link {p['compile_link_ms']:.0f}) first draw {fd:>6} ms")
            finally:
                shutil.rmtree(root, ignore_errors=True)
    summary = {}
    for label, modes in results.items():
        for mode, runs in modes.items():
            if not runs:
                continue
            worst = [max([(p["compile_link_ms"] or 0.0) + (p["first_draw_ms"] or 0.0)
                          for p in run["programs"]] or [0.0]) for run in runs]
            outside = [x["outside_frame_ms"] for x in runs if x.get("outside_frame_ms")
                       is not None]
            summary[f"{label}_{mode}"] = {
                "startup_ms": stats_.median(x["startup_ms"] for x in runs),
                "outside_frame_ms": stats_.median(outside) if outside else None,
                "worst_program_ms": stats_.median(worst),
                "programs": len(runs[-1]["programs"])}
            s = summary[f"{label}_{mode}"]
            print(f"{label} {mode}: median startup {s['startup_ms']:.0f} ms, {s['programs']} "
                  f"programs, the slowest program's compile+link+first draw "
                  f"{s['worst_program_ms']:.0f} ms"
                  + (f", outside the frame {s['outside_frame_ms']:.0f} ms"
                     if s["outside_frame_ms"] is not None else ""))
    return {"stage": args.stage, "frame": args.frame, "width": args.imageWidth,
            "aa": args.aa, "runs": results, "summary": summary}


def run_bench(args: argparse.Namespace) -> int:
    out = {"frames": bench_frames, "idle": bench_idle, "tracking": bench_tracking,
           "accuracy": bench_accuracy, "hardcases": bench_hardcases,
           "view": _bench_view, "startup": bench_startup}[args.bench](args)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0
