"""One render job: planned from the command line once, then rendered frame by frame.

``RenderPlan.from_args`` checks the flags and composes the USD stage (session layer,
variants, overrides, mask), picks the settings prim and works out every frame's files -
no GL. ``RenderSession(plan)`` opens the engine on that stage, resolves the camera and
makes the range-wide decisions (``Engine.prepare_range`` over ``plan.plan_times``: shadow
map sizes, texture sizes, material specialisation); ``render(t)`` renders one time and
hands its files to the writer. The CLI renders a range through one session; a farm worker
keeps a session per job and renders its chunks through it (farm/dask_farm.py). Both decide
over the same ``plan_times`` (the whole shot, ``--planFrames``), and a session about to
render a frame that does not follow the one it rendered last first replays the frames
before it (``Engine.replay``: sync, commit and shadow plan, no drawing) - the distant
shadow fits and automatic shadow resolutions carried from frame to frame are then those
of a single run - so the frames are the same bits whichever chunk, worker or resumed run
renders them.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

from hdfx.errors import HdfxError


@dataclass
class FileSpec:
    """One file of a frame: an AOV written as colour (display-referred unless EXR) or data."""
    aov: str
    path: str


@dataclass
class RenderPlan:
    args: object
    stage: object                     # Usd.Stage
    stage_warnings: list[str]
    settings: object                  # engine RenderSettings
    color: object                     # output ColorCorrection
    camera: str | None
    width: int | None
    height: int | None
    times: list                       # the times to render (None = default time)
    plan_times: list                  # the range the range-wide decisions are made over
    files: list[list[FileSpec]]       # per time: its files, the colour image last
    aovs: tuple[str, ...]             # every AOV rendered
    settings_prim: object = None      # usd.render_settings.SettingsPrim
    crop: tuple | None = None
    notes: list[str] = field(default_factory=list)     # debug lines: what was decided

    # ------------------------------------------------------------------ from flags
    @classmethod
    def from_args(cls, args) -> RenderPlan:
        from hdfx.output.color import ColorCorrection
        from hdfx.output.frames import parse_frame_spec
        from hdfx.output.paths import OutputPattern
        from hdfx.usd import render_settings as rsx
        from hdfx.usd.stage import open_stage

        pattern = OutputPattern(args.output)
        frames_given = parse_frame_spec(args.frames) if args.frames else None
        plan_given = parse_frame_spec(args.planFrames) if getattr(args, "planFrames",
                                                                  None) else None
        _check_numbers(args)
        crop = _reference_args(args)
        purposes = tuple(p.strip() for p in args.purposes.replace(" ", ",").split(",")
                         if p.strip())
        bad = [p for p in purposes if p not in ("default", "render", "proxy", "guide")]
        if bad:
            raise HdfxError(f"--purposes: unknown purpose {bad[0]!r} (render, proxy, guide)")
        color = ColorCorrection(args.colorCorrectionMode, ocio_config=args.ocioConfig,
                                display=args.ocioDisplay, view=args.ocioView) \
            if args.colorCorrectionMode == "openColorIO" else ColorCorrection(
                args.colorCorrectionMode)
        settings = _engine_settings(args, purposes)

        mask = [m for m in args.mask.replace(" ", ",").split(",") if m.strip()] \
            if args.mask else None
        layer = rsx.session_layer(args.sessionLayer, args.override, args.variant)
        warnings: list[str] = []
        stage = open_stage(args.stage, mask, warnings=warnings, session_layer=layer)
        rsx.check_variants(stage, args.variant)

        notes: list[str] = []
        camera, width, height = args.camera, args.imageWidth, args.imageHeight
        rs_path, rs_source = rsx.settings_prim_path(stage, args.renderSettingsPrimPath,
                                                    args.renderPassPrimPath)
        rs = None
        if rs_path:
            rs = rsx.read_settings(stage, rs_path, rs_source)
            if rs is None and rs_source.startswith("the stage's"):
                warnings.append(f"the stage's renderSettingsPrimPath {rs_path} is not a "
                                f"UsdRender Settings prim; rendering without settings")
            elif rs is None:
                flag = "--renderSettingsPrimPath" if rs_source.startswith("--") else \
                    "--renderPassPrimPath"
                raise HdfxError(f"{flag}: {rs_path} is not a UsdRender Settings prim")
        if rs is not None:
            notes.append(f"render settings {rs.path} (from {rs.source})")
            warnings.extend(rs.warnings)
            first = rs.products[0] if rs.products else None
            camera = camera or (first.camera if first and first.camera else None) or rs.camera
            res = first.resolution if first and first.resolution else rs.resolution
            if res and width is None and height is None:
                width, height = res
            if rs.conform_policy:
                settings.conform_policy = str(rs.conform_policy)
            if len({p.resolution for p in rs.products if p.resolution}) > 1:
                warnings.append(f"render settings {rs.path}: its products ask for different "
                                f"resolutions; all are rendered at {width}x{height}")

        if args.defaultTime:
            times = [None]
        else:
            times = frames_given if frames_given is not None else [stage.GetStartTimeCode()]
        plan_times = plan_given if plan_given is not None else times
        if plan_given is not None and not set(times) <= set(plan_given):
            raise HdfxError(f"--planFrames {args.planFrames} must hold every frame of "
                            f"--frames {args.frames}")

        aov_flags = tuple(dict.fromkeys(["color"] + list(args.aov)))
        products = rs.products if rs is not None and rs.products else None
        files = _frame_files(pattern, args, times, products)
        aovs = tuple(dict.fromkeys(f.aov for fs in files for f in fs)) if products \
            else aov_flags
        return cls(args=args, stage=stage, stage_warnings=warnings, settings=settings,
                   color=color, camera=camera, width=width, height=height, times=times,
                   plan_times=plan_times, files=files, aovs=aovs, settings_prim=rs,
                   crop=crop, notes=notes)

    def is_exr(self, path: str) -> bool:
        return path.lower().endswith(".exr")

    def complete(self, i: int) -> bool:
        """Whether every file of the i-th time is a complete, verified image
        (``--skip-existing``; output/writers.py ``frame_files_done``)."""
        from hdfx.output.writers import frame_files_done

        return frame_files_done({f.aov: f.path for f in self.files[i]}, self.args.imageWidth,
                                self.args.imageHeight)

    def color_file(self, i: int) -> str:
        """The display file of the i-th time (the movie and contact sheet read it)."""
        for f in self.files[i]:
            if f.aov == "color":
                return f.path
        return self.files[i][-1].path


def _frame_files(pattern, args, times, products) -> list[list[FileSpec]]:
    """Per time, its files with the colour image (which marks a frame complete) last."""
    from hdfx.output.paths import OutputPattern, aov_path

    def order(specs: list[FileSpec]) -> list[FileSpec]:
        return [f for f in specs if f.aov != "color"] + [f for f in specs if f.aov == "color"]

    if products is None:
        if args.defaultTime:
            if pattern.has_placeholder:
                raise HdfxError("--defaultTime renders one image: the output path must not "
                                "hold #")
            names = [args.output]
        else:
            pattern.validate(times)
            names = pattern.paths(times)
        aovs = list(dict.fromkeys(["color"] + list(args.aov)))
        return [order([FileSpec(a, n if a == "color" else aov_path(n, a)) for a in aovs])
                for n in names]
    # RenderProducts: productName relative to the OUTPUT argument's folder; a product's
    # first AOV is the file itself, the others go beside it (NAME.AOV.ext).
    folder = os.path.dirname(os.path.abspath(args.output))
    per_time: list[list[FileSpec]] = [[] for _ in times]
    for product in products:
        name = product.name if os.path.isabs(product.name) else os.path.join(folder,
                                                                             product.name)
        pat = OutputPattern(name)
        if times == [None]:
            if pat.has_placeholder:
                raise HdfxError(f"render product {product.path}: productName {product.name} "
                                f"holds # but --defaultTime renders one image")
            names = [name]
        else:
            try:
                pat.validate(times)
            except HdfxError as exc:
                raise HdfxError(f"render product {product.path}: {exc}") from None
            names = pat.paths(times)
        for i, n in enumerate(names):
            for j, aov in enumerate(product.aovs):
                per_time[i].append(FileSpec(aov, n if j == 0 else aov_path(n, aov)))
    seen: set[str] = set()
    for fs in per_time:
        for f in fs:
            if f.path in seen:
                raise HdfxError(f"render products write {f.path} twice; give each product "
                                f"its own productName")
            seen.add(f.path)
    return [order(fs) for fs in per_time]


def _engine_settings(args, purposes):
    from hdfx.engine import RenderSettings

    settings = RenderSettings(samples=args.aa, purposes=purposes,
                              headlight=not (args.no_headlight or args.disableCameraLight),
                              shading=args.shading,
                              anisotropy=args.anisotropy, texture_max_size=args.textureMaxSize,
                              **({} if getattr(args, "textureLodBias", None) is None else
                                 {"texture_lod_bias": args.textureLodBias}),
                              **({} if getattr(args, "shadowTexels", None) is None else
                                 {"shadow_texels": args.shadowTexels}),
                              **({} if getattr(args, "supersample", None) is None else
                                 {"supersample": args.supersample}),
                              **({} if getattr(args, "domeVolumeCells", None) is None else
                                 {"dome_volume_cells": args.domeVolumeCells}),
                              **({} if getattr(args, "domeVolumeDirections", None) is None
                                 else {"dome_volume_directions": args.domeVolumeDirections}),
                              texture_memory=getattr(args, "textureMemory", None),
                              specialisation=args.specialisation,
                              dome_visible=args.enableDomeLightVisibility,
                              transparency=args.transparency, texture_size=args.textureSize,
                              shadow_resolution=args.shadowResolution,
                              shadow_filter=args.shadowFilter,
                              shadow_cascades=args.shadowCascades,
                              dome_occlusion=args.domeOcclusion, dfg=args.dfg,
                              area_lights=args.areaLights, post_aa=args.postAA,
                              complexity=args.complexity)
    if args.quality:
        from hdfx.quality import apply_preset

        given = {"samples": "--aa", "supersample": "--supersample",
                 "shadow_texels": "--shadowTexels", "shadow_filter": "--shadowFilter",
                 "dome_volume_cells": "--domeVolumeCells",
                 "dome_volume_directions": "--domeVolumeDirections",
                 "shadow_resolution": "--shadowResolution", "texture_size": "--textureSize",
                 "texture_max_size": "--textureMaxSize", "dome_occlusion": "--domeOcclusion",
                 "post_aa": "--postAA"}
        keep = frozenset(f for f, flag in given.items() if _flag_given(args, flag))
        settings = apply_preset(settings, args.quality, keep)
    return settings


def _flag_given(args, flag: str) -> bool:
    """Whether ``flag`` was on the command line (argparse defaults cannot tell)."""
    return any(a == flag or a.startswith(flag + "=") for a in getattr(args, "argv", ()))


def _check_numbers(args) -> None:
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


def _reference_args(args) -> tuple | None:
    """Check the reference renderer's flags; the crop window as four fractions or None."""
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


class RenderSession:
    """The engine side of a plan: open once, render many times (in any order)."""

    def __init__(self, plan: RenderPlan, gl=None) -> None:
        from hdfx.engine import Engine

        self.plan = plan
        args = plan.args
        self.engine = Engine(gl=gl, settings=plan.settings)
        self.delegate = self.engine.open(plan.stage)
        for w in plan.stage_warnings:
            self.delegate.warn(w)
        if not any(True for _ in self.engine.index.rprims.values()):
            raise HdfxError(f"stage {args.stage} has nothing to render (no meshes or gprims"
                            f"{' under the mask' if args.mask else ''})")
        self.engine.resolve_camera(plan.camera)     # unknown camera -> error before any work
        self.reference = None
        if args.renderer == "reference":
            from hdfx.reference.integrator import ReferenceRenderer

            self.reference = ReferenceRenderer(self.engine, bounces=args.bounces,
                                               threads=args.threads)
        self.specialisation = self.engine.prepare_range(plan.plan_times, camera=plan.camera,
                                                        width=plan.width, height=plan.height)
        color_names = [f.path for fs in plan.files for f in fs if f.aov == "color"]
        is_exr = bool(color_names) and plan.is_exr(color_names[0])
        # 8-bit display-referred files in sRGB/disabled mode: the GPU colour pass encodes them.
        self.gpu_display = args.colorCorrectionMode if (
            not is_exr and self.reference is None and color_names and
            args.colorCorrectionMode in ("sRGB", "disabled")) else None
        self.last_frame = None
        self._next = 0      # the position in plan_times whose frame the engine state is at
        self.replayed = 0   # frames replayed (engine.replay) to reach a chunk's first frame

    def _seek(self, t) -> None:
        """Bring the engine's frame-to-frame state (shadow fits, automatic resolutions) to
        where a single run over ``plan_times`` has it before ``t``: frames do not depend on
        which chunk, worker or resumed run renders them."""
        plan = self.plan
        try:
            pos = plan.plan_times.index(t)
        except ValueError:
            return
        if pos != self._next:
            # forward: continue from the frame after the last one; backward: from the start
            start = self._next if pos > self._next else 0
            self.engine.replay(plan.plan_times[start:pos], camera=plan.camera,
                               width=plan.width, height=plan.height, reset=start == 0)
            self.replayed += pos - start
        self._next = pos + 1

    def render(self, i: int) -> tuple[list, dict, tuple | None, dict]:
        """Render the i-th time of the plan; (write jobs, metadata, sidecar, stats record)
        for ``FrameWriter.submit``."""
        plan, args, engine = self.plan, self.plan.args, self.engine
        t = plan.times[i]
        before = self.replayed
        self._seek(t)
        if self.reference is not None:
            frame = self.reference.render(t, camera=plan.camera, width=plan.width,
                                          height=plan.height, aovs=plan.aovs, spp=args.spp,
                                          seed=args.seed, time_budget=args.timeBudget,
                                          crop=plan.crop)
            label = (f"hdfx reference (Embree, {frame.counters['reference_spp']} spp, "
                     f"{args.bounces} bounce{'s' if args.bounces > 1 else ''}, "
                     f"seed {args.seed})")
        else:
            frame = engine.render(t, camera=plan.camera, width=plan.width, height=plan.height,
                                  aovs=plan.aovs, display=self.gpu_display)
            label = f"hdfx (GL: {engine.gl.renderer})"
        self.last_frame = frame
        meta = {"worldToCamera": frame.camera.view.T, "worldToNDC": frame.world_to_ndc.T,
                "frame": float("nan") if t is None else float(t), "camera": frame.camera.path,
                "renderer": label}
        record = {"frame": None if t is None else t, "ms": {k: round(v, 3) for k, v in
                  frame.ms.items()}, "rebuilt": frame.rebuilt,
                  "counters": frame.counters, "draw_calls": frame.draw_calls,
                  "replayed": self.replayed - before,
                  "instances_drawn": frame.instances_drawn, "shadows": frame.shadows}
        jobs = []
        for f in plan.files[i]:             # colour last: its presence marks the frame complete
            pixels = frame.aovs[f.aov]
            if f.aov == "color":
                if frame.display is not None and not plan.is_exr(f.path):
                    jobs.append((f.path, frame.display, "color", None))
                else:
                    jobs.append((f.path, pixels, "color", None if plan.is_exr(f.path)
                                 else plan.color))
            else:
                jobs.append((f.path, pixels.astype("float32"), "data", None))
        sidecar = None
        prim_files = [f.path for f in plan.files[i] if f.aov == "primId"]
        if prim_files:
            sidecar = (prim_files[0] + ".json",
                       {str(k): v for k, v in engine.prim_id_map().items()})
        return jobs, meta, sidecar, record

    def close(self) -> None:
        self.engine.close()


def render_range(session: RenderSession, indices, writer, on_frame=None,
                 skip_existing: bool = False, failures=None,
                 warn=None) -> tuple[list[dict], int]:
    """Render the plan's times at ``indices`` in order through ``writer``; ``on_frame(i,
    path, ms, skipped)`` after each. Returns (stats records, frames skipped). With
    ``failures`` (output/frames.py FrameFailures), a frame that cannot render (an invalid
    camera at that time) is recorded there, said through ``warn`` and the range goes on;
    without, it raises."""
    from hdfx.errors import InvalidPrimError
    from hdfx.output.watchdog import report_frame

    records, skipped = [], 0
    plan = session.plan
    for i in indices:
        report_frame("start", i)            # to a watchdog supervisor, if any
        if skip_existing and plan.complete(i):
            skipped += 1
            if on_frame:
                on_frame(i, plan.color_file(i), None, True)
            report_frame("done", i, {"skipped": True})
            continue
        t0 = time.perf_counter()
        try:
            jobs, meta, sidecar, record = session.render(i)
        except InvalidPrimError as exc:
            if failures is None:
                raise
            note = failures.add(plan.times[i], str(exc))
            if note and warn is not None:
                warn(note)
            report_frame("done", i, {"failed": failures.failed[-1][1]})
            continue
        tw = time.perf_counter()
        writer.submit(jobs, meta, sidecar, record)
        record["ms"]["total"] = round((time.perf_counter() - tw) * 1e3 +
                                      record["ms"].get("total", 0.0), 3)
        records.append(record)
        if on_frame:
            on_frame(i, plan.color_file(i), (time.perf_counter() - t0) * 1e3, False)
        report_frame("done", i, record)     # with the writer in line: on the disk now
    return records, skipped


def engine_stats(session: RenderSession) -> dict:
    """The stats entries that come from the engine (the CLI's --stats file)."""
    engine, frame = session.engine, session.last_frame
    return {
        "gl_renderer": engine.gl.renderer,
        "gl_version": engine.gl.version,
        "aa_samples": engine.registry.actual_samples,
        "aa_requested": int(engine.settings.samples),
        "supersample": int(engine.settings.supersample),
        "reversed_z": engine.gl.clip_control,
        "startup_ms": None,
        "up_axis": str(session.delegate.up_axis),
        "meters_per_unit": session.delegate.meters_per_unit,
        "camera": frame.camera.path if frame is not None else None,
        "resolution": [frame.width, frame.height] if frame is not None else None,
        "prims": engine.populate_report.prims,
        "time_varying_prims": engine.populate_report.time_varying,
        "dome_prefilter_ms": engine.dome_prefilter,
        "warnings": list(engine.warnings),
        "specialisation": session.specialisation,
        "programs": [{"key": rec.key.describe(), "link_ms": round(rec.link_ms, 2),
                      "compile_ms": None if getattr(rec, "compile_ms", None) is None
                      else round(rec.compile_ms, 2),
                      "first_draw_ms": None if rec.first_draw_ms is None
                      else round(rec.first_draw_ms, 2)}
                     for rec in engine.registry.programs.values()],
        "shader_cache_dir": engine.gl.shader_cache_dir,
    }
