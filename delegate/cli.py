"""The ``hdfx`` command line. ``hdfx render STAGE OUTPUT [...]`` follows usdrecord's flags.

User errors (bad files, frame specs, cameras, output folders) print one line
``hdfx: error: ...`` and exit 2; warnings print ``hdfx: warning: ...`` and the render goes
on. Internal failures print one line too, and the traceback only with ``HDFX_DEBUG=1``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

PROCESS_T0 = time.perf_counter()


_AGE_OFFSET = 0.0   # a forked watchdog worker: its supervisor's age at the fork


def _process_age_s() -> float:
    """Seconds since this process (a forked watchdog worker: its supervisor) started
    (Linux /proc), else since this module loaded."""
    return _AGE_OFFSET + _own_age_s()


def _own_age_s() -> float:
    try:
        with open("/proc/self/stat") as f:
            start_ticks = float(f.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/uptime") as f:
            uptime = float(f.read().split()[0])
        return max(0.0, uptime - start_ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return time.perf_counter() - PROCESS_T0


AGE_AT_IMPORT = _process_age_s()


def _render_parser(sub) -> None:
    p = sub.add_parser("render", help="render a USD stage's frames to image files",
                       description="Render frames of a USD stage offscreen (EGL) to images. "
                       "usdrecord's flags (short forms too) mean what they mean there; "
                       "README 'usdrecord flags' lists what hdfx does with each.")
    add_render_arguments(p)
    f = p.add_argument_group("farm (README 'Rendering on a farm')")
    f.add_argument("--scheduler", metavar="local|tcp://HOST:PORT",
                   help="render the range in chunks on Dask: 'local' starts a LocalCluster on "
                   "this machine, tcp://HOST:PORT uses a running cluster's scheduler")
    f.add_argument("--workers", type=int, metavar="N",
                   help="--scheduler local: worker processes (default: the CPU count)")
    f.add_argument("--chunk", type=int, metavar="N",
                   help="frames per task (default: the range over four tasks per worker)")
    f.add_argument("--retries", type=int, default=2, metavar="N",
                   help="re-runs of a chunk that raised (a lost worker's chunk is always "
                   "rescheduled; default 2)")


def add_render_arguments(p) -> None:
    """The flags of one render job (``hdfx render`` and ``hdfx farm plan``)."""
    p.add_argument("stage", help="USD file (usda/usdc/usdz/usd)")
    p.add_argument("output", help="output image path; a run of # is the frame number "
                   "(out/shot.####.exr, ###.## for fractional frames)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--frames", "-f", metavar="SPEC",
                   help="USD FrameSpec: 101:109x2,120; default: the stage's startTimeCode")
    g.add_argument("--defaultTime", "-d", action="store_true",
                   help="render the Default time code (unanimated values)")
    p.add_argument("--planFrames", metavar="SPEC",
                   help="make the range-wide choices (shadow map and texture sizes, animated "
                   "materials' programs) over these frames instead of --frames: a chunk of a "
                   "shot given the whole shot renders the same bits as the whole range")
    p.add_argument("--camera", "-cam", metavar="C", help="camera prim path or name (default main_cam, "
                   "else the first camera, else a camera framing the stage)")
    p.add_argument("--imageWidth", "-w", type=int, metavar="W",
                   help="image width (default: the settings prim's resolution, else 960 scaled "
                   "to the camera's aperture)")
    p.add_argument("--imageHeight", type=int, metavar="H")
    p.add_argument("--renderSettingsPrimPath", "-rs", metavar="P",
                   help="UsdRender settings prim: camera, resolution, conform policy, and its "
                   "RenderProducts' files and AOVs (default: the stage's "
                   "renderSettingsPrimPath metadata)")
    p.add_argument("--renderPassPrimPath", "-rp", metavar="P",
                   help="UsdRender pass prim: its renderSource is the settings prim")
    p.add_argument("--sessionLayer", metavar="LAYER",
                   help="open the stage with this layer as its session layer (strongest)")
    p.add_argument("--variant", action="append", metavar="PRIM:SET=SEL",
                   help="select a variant in the session layer (repeatable), e.g. "
                   "/World/Vase:shape=round")
    p.add_argument("--override", action="append", metavar="FILE.usda",
                   help="a layer of overrides sublayered into the session layer (repeatable, "
                   "the last strongest; --variant is stronger still)")
    p.add_argument("--complexity", "-c", default="low",
                   choices=("low", "medium", "high", "veryhigh"),
                   help="subdivision refinement, as usdrecord (default low = the control "
                   "cage; medium/high/veryhigh = 1/2/3 uniform levels)")
    p.add_argument("--aa", type=int, default=4, metavar="N",
                   help="MSAA samples (1 = none); the driver may round up (default 4)")
    p.add_argument("--supersample", type=int, metavar="N",
                   help="render N x N texels a pixel and box-filter them into it, as the "
                        "reference renderer integrates a pixel (1..4; default 1, "
                        "--quality final: 3); costs about N^2 the per-pixel work")
    p.add_argument("--purposes", default="proxy",
                   help="comma-separated purposes drawn besides 'default': render, proxy, guide "
                   "(default proxy, like usdrecord)")
    p.add_argument("--mask", metavar="P[,P]", help="population mask: prim paths to compose "
                   "(commas and/or spaces)")
    p.add_argument("--colorCorrectionMode", "-color", default="sRGB",
                   choices=("disabled", "sRGB", "openColorIO"),
                   help="display transform for PNG/JPEG/TIFF (EXR stays scene-linear)")
    p.add_argument("--ocioConfig", metavar="C", help="OCIO config file or ocio:// URI "
                   "(default $OCIO, else the pinned built-in studio config)")
    p.add_argument("--ocioDisplay", metavar="D")
    p.add_argument("--ocioView", metavar="V")
    p.add_argument("--aov", nargs="+", default=["color"], metavar="AOV",
                   choices=("color", "depth", "normal", "primId"),
                   help="AOVs to write: color depth normal primId (extra AOVs go beside the "
                   "colour file as NAME.AOV.ext)")
    p.add_argument("--stats", metavar="FILE.json", help="write per-frame timings and counts")
    p.add_argument("--frameTimeout", type=float, metavar="SEC",
                   help="fail a frame that renders longer than SEC seconds and go on with the "
                        "next in a fresh worker process; 0: no watchdog (default for a range: "
                        "$HDFX_FRAME_TIMEOUT, else a worker's first frame 600 s, then 10x "
                        "the slowest frame, at least 120 s; README 'Failure behaviour')")
    p.add_argument("--skip-existing", action="store_true",
                   help="do not re-render frames whose files all exist and verify (resume a "
                        "render)")
    p.add_argument("--anisotropy", type=float, metavar="N",
                   help="anisotropic texture filtering (default 16 on GPUs, 1 on llvmpipe)")
    p.add_argument("--textureLodBias", type=float, metavar="B",
                   help="mip LOD bias of material textures (default -0.5: closest to the "
                        "reference's per-pixel box filter; 0: plain trilinear)")
    p.add_argument("--textureMaxSize", type=int, metavar="PX",
                   help="cap every texture's largest side (faster loads, less memory)")
    p.add_argument("--textureMemory", type=int, metavar="MB",
                   help="texture memory budget in MiB: least recently drawn textures are "
                        "released past it, none is decoded above a quarter of it (default: "
                        "an eighth of the machine's memory, at most 2048; 0: no budget)")
    p.add_argument("--transparency", default="sorted", choices=("sorted", "oit"),
                   help="translucent surfaces: sorted back to front per object (default) or "
                        "weighted blended order-independent transparency")
    p.add_argument("--textureSize", default="full", choices=("full", "auto"),
                   help="texture upload size: the file's (default) or, with auto, the power "
                        "of two of the largest screen size it is seen at over the frames "
                        "(at least 64 px; --textureMaxSize still caps it)")
    p.add_argument("--specialisation", default="union", choices=("union", "segment"),
                   help="animated materials: one program for the union of the range's "
                   "features (default), or a new program where the features change")
    p.add_argument("--shading", default="full", choices=("full", "unlit"),
                   help="full: materials and lights; unlit: surface colours without lighting")
    p.add_argument("--enableDomeLightVisibility", action="store_true",
                   help="show the dome light in the background (alpha 1), like usdrecord")
    p.add_argument("--no-headlight", action="store_true",
                   help="no camera headlight for stages without lights")
    p.add_argument("--disableCameraLight", action="store_true",
                   help="usdrecord's name for --no-headlight")
    p.add_argument("--disableGpu", action="store_true",
                   help="accepted for usdrecord scripts, no effect: hdfx always renders with "
                   "OpenGL on EGL (llvmpipe, on the CPU, where there is no GPU)")
    p.add_argument("--shadowResolution", type=int, metavar="N",
                   help="side of every shadow map (omni: of each face) in texels; default: "
                        "chosen per light from the screen area it affects over the frames")
    p.add_argument("--shadowTexels", type=float, metavar="T",
                   help="the automatic shadow-map size's map texels per screen pixel across "
                        "the receivers (default 4; omni faces half)")
    p.add_argument("--shadowCascades", type=int, metavar="N",
                   help="shadow maps per distant light (1..4, cascaded by view depth); "
                        "default: cascades only where the receivers' depth range needs them")
    p.add_argument("--shadowFilter", default="pcss", choices=("pcss", "pcf"),
                   help="pcss: penumbrae that follow each light's size (default); pcf: hard "
                        "shadows with 2x2 PCF for every light")
    p.add_argument("--domeVolumeCells", type=int, metavar="N",
                   help="--domeOcclusion volume: at most N grid points (default 32768, "
                        "--quality final 131072); cold trace and animated frames' retrace "
                        "scale with points x directions")
    p.add_argument("--domeVolumeDirections", type=int, metavar="K",
                   help="--domeOcclusion volume: dome directions traced per grid point "
                        "(default 64, --quality final 128)")
    p.add_argument("--domeOcclusion", default="volume",
                   choices=("none", "ssao", "shadowmaps", "volume"),
                   help="the dome light's own occlusion: volume (traced with Embree into a "
                        "world-space grid, default), ssao (screen-space), shadowmaps (a few "
                        "shadow maps of the dome's brightest directions) or none")
    p.add_argument("--dfg", default="table", choices=("table", "analytic"),
                   help="the dome's split-sum terms: table (integrated from the BRDF, "
                        "default) or analytic (Karis 2014's fit, no texture lookup)")
    p.add_argument("--areaLights", default="area", choices=("area", "point"),
                   help="sphere lights as areas (exact form factor and representative point, "
                        "default) or as points of the same power (HdStorm's model)")
    p.add_argument("--postAA", default="none", choices=("none", "fxaa"),
                   help="post-process anti-aliasing of the colour after the MSAA resolve: "
                        "none (default) or fxaa")
    p.add_argument("--quality", choices=("draft", "preview", "final"),
                   help="a GL quality preset from the accuracy benchmark (README 'Accuracy "
                        "and cost'); explicit flags still win")
    r = p.add_argument_group("reference renderer (--renderer reference)")
    r.add_argument("--renderer", "-r", default="gl", choices=("gl", "reference"),
                   type=str.lower,
                   help="gl: the single-pass GL effects (default); reference: the CPU Monte "
                        "Carlo renderer on Embree that the GL path is measured against")
    r.add_argument("--spp", type=int, default=64, metavar="N",
                   help="reference: samples per pixel (default 64)")
    r.add_argument("--seed", type=int, default=0, metavar="S", help="reference: random seed")
    r.add_argument("--bounces", type=int, default=1, metavar="B",
                   help="reference: 1 = direct light, the GL transport (default); more add "
                        "interreflections")
    r.add_argument("--timeBudget", type=float, metavar="SEC",
                   help="reference: stop adding samples after SEC seconds per frame")
    r.add_argument("--crop", metavar="X0,Y0,X1,Y1",
                   help="reference: render only this window (fractions of the image, y down)")
    r.add_argument("--threads", type=int, default=os.cpu_count() or 2, metavar="N",
                   help="reference: worker threads (default: all cores)")
    o = p.add_argument_group("logs, movies, contact sheets")
    o.add_argument("--quiet", "-q", action="store_true",
                   help="warnings and errors only (--log-level warning)")
    o.add_argument("--verbose", "-v", action="store_true", help="debug messages too")
    o.add_argument("--log-level", choices=("error", "warning", "info", "debug"),
                   help="the least severe message shown (default info; wins over -q/-v)")
    o.add_argument("--log-format", default="text", choices=("text", "json"),
                   help="text (a progress bar on a terminal, else a line per frame) or one "
                   "JSON object per line")
    o.add_argument("--movie", metavar="OUT.mp4|OUT.mov",
                   help="encode the range's display-referred frames, in frame order, once "
                   "they are all written (H.264 in .mp4, ProRes 422 HQ in .mov)")
    o.add_argument("--movieCodec", choices=("h264", "prores"),
                   help="movie codec (default: h264 for .mp4, prores for .mov)")
    o.add_argument("--fps", type=float, metavar="F",
                   help="movie frame rate (default: the stage's framesPerSecond)")
    o.add_argument("--contactSheet", metavar="OUT.png",
                   help="tile thumbnails of the range's frames with their numbers")
    o.add_argument("--thumbWidth", type=int, default=192, metavar="PX",
                   help="contact sheet thumbnail width (default 192)")


BENCH_HELP = "benchmarks that print figures"


def _command_of(argv: list[str] | None) -> str | None:
    """The sub-command an argument list names (its first word; the top-level parser has no
    options of its own besides --help), None when there is none."""
    for a in argv or ():
        return None if a.startswith("-") else a
    return None


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The whole parser; given the arguments, only the sub-command they name is built in
    full: ``hdfx render`` does not import the bench modules (hdfx.bench, bench_hardcases,
    viewer.bench) at start-up, and ``hdfx bench ...`` / ``hdfx --help`` get them all."""
    parser = argparse.ArgumentParser(prog="hdfx", description="hdfx: USD stages rendered "
                                     "offscreen with single-pass OpenGL effects")
    sub = parser.add_subparsers(dest="command", required=True)
    _render_parser(sub)
    from hdfx.farm.plan import add_parser as add_farm_parser

    command = _command_of(argv) if argv is not None else None
    if command in (None, "bench"):
        from hdfx.bench import add_parser

        add_parser(sub)
    else:
        sub.add_parser("bench", help=BENCH_HELP)
    add_farm_parser(sub)
    from hdfx.viewer.cli import add_parser as add_view_parser    # `hdfx view` (viewer/)

    add_view_parser(sub)
    return parser


class FrameWriter:
    """Writes frames, on a worker thread while the next frame renders when the machine has
    cores to spare (at most two frames queued, so memory stays bounded). Each file is still
    written atomically; an error stops the render at the next submit. ``record["ms"]["write"]``
    is the time spent writing the frame's files; ``first_on_disk`` the first frame's
    completion. On 2 cores the thread only competes with llvmpipe's render threads: measured
    on the sample shot, 155-174 ms per frame threaded against 150-158 ms in line, so it is
    used only with more than 2 cores."""

    def __init__(self, write_image, write_json, threaded: bool | None = None) -> None:
        import queue
        import threading

        self._write_image, self._write_json = write_image, write_json
        self.error: BaseException | None = None
        self.first_on_disk: float | None = None
        self.threaded = (os.cpu_count() or 1) > 2 if threaded is None else threaded
        self._queue: "queue.Queue" = queue.Queue(maxsize=2)
        self._thread = None
        if self.threaded:
            self._thread = threading.Thread(target=self._run, name="hdfx-writer", daemon=True)
            self._thread.start()

    def _run(self) -> None:
        while True:
            job = self._queue.get()
            if job is None:
                return
            if self.error is not None:
                continue
            self._write(job)

    def _write(self, job) -> None:
        jobs, meta, sidecar, record = job
        t0 = time.perf_counter()
        try:
            for path, pixels, kind, transform in jobs:
                if transform is not None:
                    pixels = transform.apply(pixels)
                self._write_image(path, pixels, kind=kind, metadata=meta)
            if sidecar is not None:
                self._write_json(*sidecar)
        except BaseException as exc:   # handed to the render thread, raised there
            self.error = exc
            return
        record["ms"]["write"] = round((time.perf_counter() - t0) * 1e3, 3)
        if self.first_on_disk is None:
            self.first_on_disk = _process_age_s()

    def submit(self, jobs, meta, sidecar, record) -> None:
        if self.error is not None:
            raise self.error
        if self._thread is None:
            self._write((jobs, meta, sidecar, record))
            if self.error is not None:
                raise self.error
        else:
            self._queue.put((jobs, meta, sidecar, record))

    def close(self) -> None:
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join()
            self._thread = None
        if self.error is not None:
            err, self.error = self.error, None
            raise err


def _median(values: list[float]) -> float:
    v = sorted(values)
    if not v:
        return 0.0
    n = len(v)
    return v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])


def run_render(args) -> int:
    from hdfx.errors import HdfxError
    from hdfx.farm.session import RenderPlan, RenderSession, engine_stats, render_range
    from hdfx.output.frames import FrameFailures, parse_frame_spec
    from hdfx.output.progress import FrameProgress, log_from_args
    from hdfx.errors import OutputError
    from hdfx.output.writers import (DATA_AOVS, check_output_writable, check_run_outputs,
                                     image_format, write_image)

    from hdfx.output import watchdog

    frames_given = parse_frame_spec(args.frames) if args.frames else None
    try:
        # the default: for the hdfx command; main(argv) from Python renders in its process
        timeout = watchdog.default_timeout(
            args.frameTimeout, len(frames_given or [None]),
            default=getattr(args, "command_line", False) and not args.scheduler)
    except ValueError as exc:
        raise HdfxError(str(exc)) from None
    log = log_from_args(args)
    if timeout is not None and not args.scheduler:     # a supervisor of worker processes
        return watchdog.supervise(args.argv, frames_given or [None], timeout, args.stats,
                                  args.quiet, plan=args.planFrames or args.frames,
                                  warn=log.warning)
    supervised = watchdog.supervised()
    watchdog.worker_started()
    if args.disableGpu:
        log.debug("--disableGpu has no effect: hdfx renders with OpenGL on EGL (llvmpipe "
                  "where there is no GPU)")
    if args.movie or args.contactSheet:
        from hdfx.output.movie import check_movie_args

        check_movie_args(args)
        from hdfx.output.writers import check_file_path

        for flag, path in (("--movie", args.movie), ("--contactSheet", args.contactSheet)):
            if path:
                check_file_path(path, flag)     # before the first frame, not after the last
    plan = RenderPlan.from_args(args)
    for note in plan.notes:
        log.debug(note)
    folders = list(dict.fromkeys(os.path.dirname(os.path.abspath(f.path))
                                 for f in plan.files[0]))
    for f in plan.files[0]:
        check_output_writable(f.path)
    # Every output path (all frames' folders, data AOVs not into 8-bit files, --stats),
    # before any frame.
    for f in plan.files[0]:
        if f.aov in DATA_AOVS and not image_format(f.path).scene_referred:
            what = f"--aov {f.aov}" if plan.settings_prim is None or \
                not plan.settings_prim.products else f"{f.path} ({f.aov})"
            raise OutputError(
                f"{what}: {os.path.splitext(f.path)[1] or 'this'} files hold 8-bit display "
                f"values, and {f.aov} is data (it would be clipped to 0..1 and quantised); "
                f"write the frames as .exr")
    check_run_outputs([plan.color_file(i) for i in range(len(plan.times))], ("color",),
                      args.stats)
    for folder in folders:
        _remove_stale_temporaries(folder)
    failures = FrameFailures()

    progress = FrameProgress(log, len(plan.times))
    farm = None
    if args.scheduler:
        from hdfx.farm.dask_farm import run_farm

        farm = run_farm(args, plan, log, progress)
        records, skipped, info = farm["records"], farm["skipped"], farm["engine"]
        for f in farm["summary"].get("frames_failed", []):     # --frameTimeout on workers
            note = failures.add(f["frame"], f["reason"])
            if note:
                log.warning(note)
        for folder in folders:          # a lost worker's temporaries
            _remove_stale_temporaries(folder)
    else:
        session = RenderSession(plan)
        # a watchdog's worker writes in line: a frame it reports done is on the disk
        writer = FrameWriter(write_image, _write_json_atomic,
                             threaded=False if supervised else None)
        # a watchdog's worker renders the batches its supervisor sends (output/watchdog.py)
        batches = watchdog.requests() or [range(len(plan.times))]
        records, skipped = [], 0
        try:
            for batch in batches:
                done, skips = render_range(
                    session, batch, writer, skip_existing=args.skip_existing,
                    on_frame=lambda i, path, ms, sk: progress.frame(plan.times[i], path, ms,
                                                                    sk),
                    failures=failures, warn=None if supervised else log.warning)
                records += done
                skipped += skips
                if supervised:
                    first = writer.first_on_disk
                    watchdog.batch_done(dict(engine_stats(session), startup_ms=None if first
                                             is None else round(first * 1e3, 1)))
        finally:
            writer.close()      # frames already rendered still reach the disk
        info = engine_stats(session)
        info["startup_ms"] = round(writer.first_on_disk * 1e3, 1) \
            if writer.first_on_disk is not None else None
    for w in info["warnings"]:
        log.warning(w)
    totals = [r["ms"]["total"] for r in records]
    stats = {
        "gl_renderer": info["gl_renderer"],
        "gl_version": info["gl_version"],
        "aa_samples": int(info["aa_samples"] or (1 if args.aa == 1 else args.aa)),
        "aa_requested": info.get("aa_requested", args.aa),
        "supersample": info.get("supersample", 1),
        "reversed_z": info["reversed_z"],
        "startup_ms": info["startup_ms"],
        "process_age_at_import_ms": round(AGE_AT_IMPORT * 1e3, 1),
        "stage": args.stage,
        "renderer": args.renderer,
        "render_settings": plan.settings_prim.path if plan.settings_prim else None,
        "complexity": args.complexity,
        "up_axis": info["up_axis"],
        "meters_per_unit": info["meters_per_unit"],
        "camera": info["camera"] if records else None,
        "resolution": info["resolution"] if records else None,
        "color": plan.color.describe(),
        "prims": info["prims"],
        "time_varying_prims": info["time_varying_prims"],
        "frames_rendered": len(records),
        "frames_skipped": skipped,
        "median_ms_per_frame": round(_median(totals), 3),
        "dome_prefilter_ms": info["dome_prefilter_ms"],
        "warnings": info["warnings"],
        "specialisation": info["specialisation"],
        "programs": info["programs"],
        "shader_cache_dir": info["shader_cache_dir"],
        "frames": records,
    }
    if farm is not None:
        stats["farm"] = farm["summary"]
    if args.movie or args.contactSheet:
        from hdfx.output.movie import write_outputs

        stats.update(write_outputs(args, plan, log))
    if args.stats:
        _write_json_atomic(args.stats, stats)
    rebuilt = {k: sum(r["rebuilt"][k] for r in records) for k in
               ("programs", "textures", "buffers", "shadow_maps")}
    if records:
        log.info(f"{len(records)} frame(s) rendered, {skipped} skipped; "
                 f"{stats['resolution'][0]}x{stats['resolution'][1]} median "
                 f"{stats['median_ms_per_frame']:.1f} ms/frame, startup "
                 f"{stats['startup_ms'] or 0:.0f} ms, {stats['aa_samples']}x AA"
                 f"{_supersampled(stats['supersample'])} on "
                 f"{stats['gl_renderer']}; rebuilt {rebuilt}", event="summary",
                 frames_rendered=len(records), frames_skipped=skipped)
    else:
        log.info(f"0 frames rendered, {skipped} skipped; nothing to do", event="summary",
                 frames_rendered=0, frames_skipped=skipped)
    if farm is None:
        session.close()
    if failures:
        if supervised:      # the supervisor said each and sums up the whole range
            return 2
        raise HdfxError(failures.summary(len(plan.times)))
    return 0


def _remove_stale_temporaries(folder: str) -> int:
    """Delete temporaries left by a killed hdfx (unlocked ones: see output/writers.py)."""
    from hdfx.output.writers import remove_stale_temporaries

    return remove_stale_temporaries(folder)


def _supersampled(n) -> str:
    """The summary line's note of RenderSettings.supersample."""
    return f", {n}x{n} supersampling" if n and n > 1 else ""


def _write_json_atomic(path: str, data) -> None:
    from hdfx.output.writers import write_json

    write_json(path, data, default=_json_default)


def _json_default(o):
    try:
        import numpy as np

        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
    except ImportError:  # pragma: no cover
        pass
    return str(o)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser(list(sys.argv[1:] if argv is None else argv))
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    args.command_line = argv is None        # the hdfx command (the watchdog's default)
    try:
        from hdfx.errors import HdfxError
    except ImportError as exc:  # pragma: no cover
        print(f"hdfx: error: {exc}", file=sys.stderr)
        return 2
    try:
        if args.command == "render":
            return run_render(args)
        if args.command == "farm":
            from hdfx.farm.plan import run_plan

            return run_plan(args)
        if args.command == "bench":
            from hdfx.bench import run_bench

            return run_bench(args)
        if args.command == "view":
            from hdfx.viewer.cli import run_view

            return run_view(args)
        parser.error(f"unknown command {args.command}")
    except HdfxError as exc:
        print(f"hdfx: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hdfx: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # an internal failure: one line, traceback on request
        if os.environ.get("HDFX_DEBUG"):
            raise
        print(f"hdfx: internal error: {type(exc).__name__}: {exc} (HDFX_DEBUG=1 shows the "
              f"traceback)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
