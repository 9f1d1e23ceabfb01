"""The ``hdfx`` command line. ``hdfx render STAGE OUTPUT [...]`` follows usdrecord's flags.

User errors (bad files, frame specs, cameras, output folders) print one line
``hdfx: error: ...`` and exit 2; warnings print ``hdfx: warning: ...`` and the render goes
on. Internal failures print one line too, and the traceback only with ``HDFX_DEBUG=1``.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

PROCESS_T0 = time.perf_counter()


def _process_age_s() -> float:
    """Seconds since this process started (Linux /proc), else since this module loaded."""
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
                       description="Render frames of a USD stage offscreen (EGL) to images.")
    p.add_argument("stage", help="USD file (usda/usdc/usdz/usd)")
    p.add_argument("output", help="output image path; a run of # is the frame number "
                   "(out/shot.####.exr, ###.## for fractional frames)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--frames", metavar="SPEC",
                   help="USD FrameSpec: 101:109x2,120; default: the stage's startTimeCode")
    g.add_argument("--defaultTime", action="store_true",
                   help="render the Default time code (unanimated values)")
    p.add_argument("--camera", metavar="C", help="camera prim path or name (default main_cam, "
                   "else the first camera, else a camera framing the stage)")
    p.add_argument("--imageWidth", type=int, metavar="W")
    p.add_argument("--imageHeight", type=int, metavar="H")
    p.add_argument("--renderSettingsPrimPath", metavar="P",
                   help="UsdRender settings prim: camera, resolution, conform policy")
    p.add_argument("--aa", type=int, default=4, metavar="N",
                   help="MSAA samples (1 = none); the driver may round up (default 4)")
    p.add_argument("--purposes", default="proxy",
                   help="comma-separated purposes drawn besides 'default': render, proxy, guide "
                   "(default proxy, like usdrecord)")
    p.add_argument("--mask", metavar="P[,P]", help="population mask: prim paths to compose")
    p.add_argument("--colorCorrectionMode", default="sRGB",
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
    p.add_argument("--skip-existing", action="store_true",
                   help="do not re-render frames whose files all exist (resume a render)")
    p.add_argument("--anisotropy", type=float, metavar="N",
                   help="anisotropic texture filtering (default 16 on GPUs, 1 on llvmpipe)")
    p.add_argument("--textureMaxSize", type=int, metavar="PX",
                   help="cap every texture's largest side (faster loads, less memory)")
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
    p.add_argument("--shadowResolution", type=int, metavar="N",
                   help="side of every shadow map (omni: of each face) in texels; default: "
                        "chosen per light from the screen area it affects over the frames")
    p.add_argument("--shadowCascades", type=int, metavar="N",
                   help="shadow maps per distant light (1..4, cascaded by view depth); "
                        "default: cascades only where the receivers' depth range needs them")
    p.add_argument("--shadowFilter", default="pcss", choices=("pcss", "pcf"),
                   help="pcss: penumbrae that follow each light's size (default); pcf: hard "
                        "shadows with 2x2 PCF for every light")
    p.add_argument("--domeOcclusion", default="ssao", choices=("none", "ssao", "shadowmaps"),
                   help="the dome light's own occlusion: ssao (screen-space, default), "
                        "shadowmaps (a few shadow maps of the dome's brightest directions) "
                        "or none")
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
    r.add_argument("--renderer", default="gl", choices=("gl", "reference"),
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
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hdfx", description="hdfx: USD stages rendered "
                                     "offscreen with single-pass OpenGL effects")
    sub = parser.add_subparsers(dest="command", required=True)
    _render_parser(sub)
    from hdfx.bench import add_parser

    add_parser(sub)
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


class Progress:
    """A one-line progress bar on a terminal; silent otherwise."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.done = total, 0
        self.enabled = enabled and sys.stderr.isatty()
        self.t0 = time.perf_counter()

    def step(self, label: str) -> None:
        self.done += 1
        if not self.enabled:
            return
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        elapsed = time.perf_counter() - self.t0
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} "
                         f"{label} {elapsed:6.1f}s")
        sys.stderr.flush()
        if self.done == self.total:
            sys.stderr.write("\n")


def _median(values: list[float]) -> float:
    v = sorted(values)
    if not v:
        return 0.0
    n = len(v)
    return v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])


def run_render(args) -> int:
    from hdfx.errors import HdfxError
    from hdfx.output.color import ColorCorrection
    from hdfx.output.frames import parse_frame_spec
    from hdfx.output.paths import OutputPattern, aov_path
    from hdfx.output.writers import check_output_writable, write_image

    pattern = OutputPattern(args.output)
    frames_given = parse_frame_spec(args.frames) if args.frames else None
    for flag in ("imageWidth", "imageHeight"):
        v = getattr(args, flag)
        if v is not None and not (1 <= v <= 16384):
            raise HdfxError(f"--{flag} must be between 1 and 16384, got {v}")
    if args.aa < 1:
        raise HdfxError(f"--aa must be >= 1, got {args.aa}")
    if args.shadowResolution is not None and not (16 <= args.shadowResolution <= 4096):
        raise HdfxError(f"--shadowResolution must be between 16 and 4096, got "
                        f"{args.shadowResolution}")
    if args.shadowCascades is not None and not (1 <= args.shadowCascades <= 4):
        raise HdfxError(f"--shadowCascades must be between 1 and 4, got {args.shadowCascades}")
    crop = _reference_args(args)
    purposes = tuple(p.strip() for p in args.purposes.split(",") if p.strip())
    bad = [p for p in purposes if p not in ("default", "render", "proxy", "guide")]
    if bad:
        raise HdfxError(f"--purposes: unknown purpose {bad[0]!r} (render, proxy, guide)")
    color = ColorCorrection(args.colorCorrectionMode, ocio_config=args.ocioConfig,
                            display=args.ocioDisplay, view=args.ocioView) \
        if args.colorCorrectionMode == "openColorIO" else ColorCorrection(
            args.colorCorrectionMode)

    from hdfx.engine import Engine, RenderSettings

    settings = RenderSettings(samples=args.aa, purposes=purposes,
                              headlight=not args.no_headlight, shading=args.shading,
                              anisotropy=args.anisotropy, texture_max_size=args.textureMaxSize,
                              specialisation=args.specialisation,
                              dome_visible=args.enableDomeLightVisibility,
                              transparency=args.transparency, texture_size=args.textureSize,
                              shadow_resolution=args.shadowResolution,
                              shadow_filter=args.shadowFilter,
                              shadow_cascades=args.shadowCascades,
                              dome_occlusion=args.domeOcclusion, dfg=args.dfg,
                              area_lights=args.areaLights, post_aa=args.postAA)
    if args.quality:
        from hdfx.quality import apply_preset

        given = {"samples": "--aa", "shadow_filter": "--shadowFilter",
                 "shadow_resolution": "--shadowResolution", "texture_size": "--textureSize",
                 "texture_max_size": "--textureMaxSize", "dome_occlusion": "--domeOcclusion",
                 "post_aa": "--postAA"}
        keep = frozenset(f for f, flag in given.items() if _flag_given(args, flag))
        settings = apply_preset(settings, args.quality, keep)
    mask = [m.strip() for m in args.mask.split(",")] if args.mask else None
    engine = Engine(settings=settings)
    delegate = engine.open(args.stage, mask)
    if not any(True for _ in engine.index.rprims.values()):
        raise HdfxError(f"stage {args.stage} has nothing to render (no meshes or gprims"
                        f"{' under the mask' if mask else ''})")

    camera, width, height = args.camera, args.imageWidth, args.imageHeight
    if args.renderSettingsPrimPath:
        rs = delegate.render_settings(args.renderSettingsPrimPath)
        if rs is None:
            raise HdfxError(f"--renderSettingsPrimPath: {args.renderSettingsPrimPath} is not a "
                            f"UsdRender Settings prim")
        camera = camera or rs["camera"]
        if rs["resolution"] and width is None and height is None:
            width, height = rs["resolution"]
        if rs["aspectRatioConformPolicy"]:
            settings.conform_policy = str(rs["aspectRatioConformPolicy"])
    engine.resolve_camera(camera)     # unknown camera -> error before any work
    reference = None
    if args.renderer == "reference":
        from hdfx.reference.integrator import ReferenceRenderer

        reference = ReferenceRenderer(engine, bounces=args.bounces, threads=args.threads)

    if args.defaultTime:
        if pattern.has_placeholder:
            raise HdfxError("--defaultTime renders one image: the output path must not hold #")
        times, names = [None], [args.output]
    else:
        frames = frames_given if frames_given is not None else [delegate.frame_range()[0]]
        pattern.validate(frames)
        times, names = frames, pattern.paths(frames)
    specialisation = engine.prepare_range(times, camera=camera, width=width, height=height)
    aovs = tuple(dict.fromkeys(["color"] + list(args.aov)))
    check_output_writable(names[0])
    _remove_stale_temporaries(os.path.dirname(os.path.abspath(names[0])))

    # 8-bit display-referred files in sRGB/disabled mode: the GPU colour pass encodes them.
    is_exr = names[0].lower().endswith(".exr")
    gpu_display = args.colorCorrectionMode if (not is_exr and reference is None and
                                               args.colorCorrectionMode in ("sRGB",
                                                                            "disabled")) else None
    progress = Progress(len(times), not args.quiet)
    records, skipped = [], 0
    writer = FrameWriter(write_image, _write_json_atomic)
    try:
        for t, path in zip(times, names):
            files = {a: (path if a == "color" else aov_path(path, a)) for a in aovs}
            if args.skip_existing and all(os.path.exists(f) for f in files.values()):
                skipped += 1
                progress.step(f"skip {os.path.basename(path)}")
                continue
            if reference is not None:
                frame = reference.render(t, camera=camera, width=width, height=height,
                                         aovs=aovs, spp=args.spp, seed=args.seed,
                                         time_budget=args.timeBudget, crop=crop)
                label = (f"hdfx reference (Embree, {frame.counters['reference_spp']} spp, "
                         f"{args.bounces} bounce{'s' if args.bounces > 1 else ''}, "
                         f"seed {args.seed})")
            else:
                frame = engine.render(t, camera=camera, width=width, height=height, aovs=aovs,
                                      display=gpu_display)
                label = f"hdfx (GL: {engine.gl.renderer})"
            tw = time.perf_counter()
            meta = {"worldToCamera": frame.camera.view.T, "worldToNDC": frame.world_to_ndc.T,
                    "frame": float("nan") if t is None else float(t), "camera": frame.camera.path,
                    "renderer": label}
            record = {"frame": None if t is None else t, "ms": {k: round(v, 3) for k, v in
                      frame.ms.items()}, "rebuilt": frame.rebuilt,
                      "counters": frame.counters, "draw_calls": frame.draw_calls,
                      "instances_drawn": frame.instances_drawn, "shadows": frame.shadows}
            jobs = []
            for aov in reversed(aovs):      # colour last: its presence marks the frame complete
                pixels = frame.aovs[aov]
                if aov == "color":
                    if frame.display is not None:
                        jobs.append((files[aov], frame.display, "color", None))
                    else:
                        jobs.append((files[aov], pixels, "color", None if is_exr else color))
                else:
                    jobs.append((files[aov], pixels.astype("float32"), "data", None))
            sidecar = None
            if "primId" in aovs:
                sidecar = (files["primId"] + ".json",
                           {str(k): v for k, v in engine.prim_id_map().items()})
            writer.submit(jobs, meta, sidecar, record)
            record["ms"]["total"] = round((time.perf_counter() - tw) * 1e3 + frame.ms["total"], 3)
            records.append(record)
            progress.step(os.path.basename(path))
    finally:
        writer.close()      # frames already rendered still reach the disk
    first_on_disk = writer.first_on_disk
    for w in engine.warnings:
        print(f"hdfx: warning: {w}", file=sys.stderr)
    totals = [r["ms"]["total"] for r in records]
    samples = engine.registry.actual_samples
    stats = {
        "gl_renderer": engine.gl.renderer,
        "gl_version": engine.gl.version,
        "aa_samples": int(samples or (1 if args.aa == 1 else args.aa)),
        "aa_requested": args.aa,
        "reversed_z": engine.gl.clip_control,
        "startup_ms": round(first_on_disk * 1e3, 1) if first_on_disk is not None else None,
        "process_age_at_import_ms": round(AGE_AT_IMPORT * 1e3, 1),
        "stage": args.stage,
        "renderer": args.renderer,
        "up_axis": str(delegate.up_axis),
        "meters_per_unit": delegate.meters_per_unit,
        "camera": records and frame.camera.path,
        "resolution": [width, height] if records else None,
        "color": color.describe(),
        "prims": engine.populate_report.prims,
        "time_varying_prims": engine.populate_report.time_varying,
        "frames_rendered": len(records),
        "frames_skipped": skipped,
        "median_ms_per_frame": round(_median(totals), 3),
        "dome_prefilter_ms": engine.dome_prefilter,
        "warnings": engine.warnings,
        "specialisation": specialisation,
        "programs": [{"key": rec.key.describe(), "link_ms": round(rec.link_ms, 2),
                      "compile_ms": None if rec.compile_ms is None
                      else round(rec.compile_ms, 2),
                      "first_draw_ms": None if rec.first_draw_ms is None
                      else round(rec.first_draw_ms, 2)}
                     for rec in engine.registry.programs.values()],
        "shader_cache_dir": engine.gl.shader_cache_dir,
        "frames": records,
    }
    if records:
        stats["resolution"] = [frame.width, frame.height]
    if args.stats:
        _write_json_atomic(args.stats, stats)
    if not args.quiet:
        rebuilt = {k: sum(r["rebuilt"][k] for r in records) for k in
                   ("programs", "textures", "buffers", "shadow_maps")}
        print(f"hdfx: {len(records)} frame(s) rendered, {skipped} skipped; "
              f"{stats['resolution'][0]}x{stats['resolution'][1]} " if records else
              f"hdfx: 0 frames rendered, {skipped} skipped; ", end="", file=sys.stderr)
        if records:
            print(f"median {stats['median_ms_per_frame']:.1f} ms/frame, startup "
                  f"{stats['startup_ms']:.0f} ms, {stats['aa_samples']}x AA on "
                  f"{engine.gl.renderer}; rebuilt {rebuilt}", file=sys.stderr)
        else:
            print("nothing to do", file=sys.stderr)
    engine.close()
    return 0


def _flag_given(args, flag: str) -> bool:
    """Whether ``flag`` was on the command line (argparse defaults cannot tell)."""
    return any(a == flag or a.startswith(flag + "=") for a in getattr(args, "argv", ()))


def _reference_args(args) -> tuple | None:
    """Check the reference renderer's flags; the crop window as four fractions or None."""
    from hdfx.errors import HdfxError

    if args.spp < 1:
        raise HdfxError(f"--spp must be >= 1, got {args.spp}")
    if args.bounces < 1:
        raise HdfxError(f"--bounces must be >= 1, got {args.bounces}")
    if args.threads < 1:
        raise HdfxError(f"--threads must be >= 1, got {args.threads}")
    if args.timeBudget is not None and not args.timeBudget > 0:
        raise HdfxError(f"--timeBudget must be a positive number of seconds, got "
                        f"{args.timeBudget}")
    if args.crop is None:
        return None
    try:
        crop = tuple(float(c) for c in args.crop.split(","))
    except ValueError:
        crop = ()
    if len(crop) != 4 or not (0.0 <= crop[0] < crop[2] <= 1.0 and
                              0.0 <= crop[1] < crop[3] <= 1.0):
        raise HdfxError(f"--crop {args.crop!r}: expected X0,Y0,X1,Y1 fractions of the image in "
                        f"[0,1] with X0 < X1 and Y0 < Y1")
    return crop


def _remove_stale_temporaries(folder: str) -> int:
    """Delete temporary files left by a killed hdfx (``.name.tmp-PID.ext``, PID gone)."""
    import re

    removed = 0
    try:
        entries = os.listdir(folder)
    except OSError:
        return 0
    for name in entries:
        m = re.match(r"^\..+\.tmp-(\d+)", name)
        if not m:
            continue
        pid = int(m.group(1))
        if pid == os.getpid():
            continue
        try:
            os.kill(pid, 0)
            continue            # still running: another render's file
        except ProcessLookupError:
            pass
        except PermissionError:
            continue
        try:
            os.unlink(os.path.join(folder, name))
            removed += 1
        except OSError:
            pass
    return removed


def _write_json_atomic(path: str, data) -> None:
    from hdfx.errors import OutputError

    folder = os.path.dirname(os.path.abspath(path))
    tmp = os.path.join(folder, f".{os.path.basename(path)}.tmp-{os.getpid()}")
    try:
        os.makedirs(folder, exist_ok=True)
        with open(tmp, "w") as f:
            json.dump(data, f, indent=1, default=_json_default)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None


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
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    try:
        from hdfx.errors import HdfxError
    except ImportError as exc:  # pragma: no cover
        print(f"hdfx: error: {exc}", file=sys.stderr)
        return 2
    try:
        if args.command == "render":
            return run_render(args)
        if args.command == "bench":
            from hdfx.bench import run_bench

            return run_bench(args)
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
