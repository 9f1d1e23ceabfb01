"""Stages as test items (``hdfx_stages = shots/**/*.usda``): one item per stage, ``render``,
that opens it and renders its frames at the session's width and quality.

The item fails, with every problem listed, when the stage does not open, has nothing to
render, a frame has non-finite pixels or is empty (nothing covered, or all black), hdfx
warned (unless ``hdfx_allow_warnings``), opening and rendering took longer than
``hdfx_time_budget`` seconds, or a frame differs from its baseline
(``<stage folder>/baselines/<stage file>/frame_<frame>.exr``, compared where it exists;
``--hdfx-update-baselines`` writes them). Nothing is opened at collection time, so a broken
stage is one failing item, never a collection error that stops the session.
"""
from __future__ import annotations

import os
import time as _time

import numpy as np
import pytest
from hdfx.pytest_plugin import checks, images


class StageFailure(Exception):
    """A collected stage's problems, reported without a Python traceback."""


def frame_label(t: float | None) -> str:
    if t is None:
        return "default"
    return f"{int(t):04d}" if float(t).is_integer() else f"{t:g}"


def sample_frames(spec: str, start: float, end: float, authored: bool) -> list:
    """The frames of a stage to render: ``all`` (its authored range, every frame), ``N``
    (N frames spread evenly over it, ends included), or a FrameSpec."""
    spec = (spec or "all").strip()
    if not authored and (spec == "all" or spec.isdigit()):
        return [None]
    if spec == "all":
        n = int(np.floor(end - start + 1e-9)) + 1
        return [float(start + i) for i in range(max(n, 1))]
    if spec.isdigit():
        n = max(1, int(spec))
        if n == 1 or end <= start:
            return [float(start)]
        return list(dict.fromkeys(float(round(v, 6)) for v in np.linspace(start, end, n)))
    from hdfx.output.frames import parse_frame_spec

    return [float(f) for f in parse_frame_spec(spec)]


class StageFile(pytest.File):
    def collect(self):
        yield StageItem.from_parent(self, name="render")


class StageItem(pytest.Item):
    def reportinfo(self):
        return self.path, None, f"hdfx stage {self.path.name}"

    def repr_failure(self, excinfo, style=None):
        if isinstance(excinfo.value, StageFailure):
            return str(excinfo.value)
        return super().repr_failure(excinfo, style)

    def _ini(self, name: str):
        return self.config.getini(name)

    def runtest(self) -> None:
        from hdfx.errors import HdfxError
        from hdfx.pytest_plugin import _command, _state

        state = _state(self.config)
        session = state.engine_session()
        shown = os.path.relpath(self.path, self.config.invocation_params.dir)
        width, quality = state.width, state.quality
        try:
            flip = float(self._ini("hdfx_flip") or images.DEFAULT_FLIP)
            budget = float(self._ini("hdfx_time_budget")) if self._ini("hdfx_time_budget") \
                else None
        except ValueError as exc:
            raise pytest.UsageError(f"hdfx_flip / hdfx_time_budget: {exc}") from None
        allow_warnings = bool(self._ini("hdfx_allow_warnings"))
        t0 = _time.perf_counter()
        engine = session.new_engine(quality)
        try:
            with session.current():
                problems = self._run(engine, session, state, shown, width, quality, flip,
                                     allow_warnings, _command(self), HdfxError)
        finally:
            with session.current():
                engine.close()
        took = _time.perf_counter() - t0
        self.user_properties.append(("hdfx_stage_seconds", f"{took:.3f}"))
        if budget is not None and took > budget:
            problems.append(f"took {took:.2f} s to open and render, over the budget of "
                            f"hdfx_time_budget = {budget:g} s")
        if problems:
            raise StageFailure(f"hdfx: stage {shown}:\n  " + "\n  ".join(problems))

    def _run(self, engine, session, state, shown, width, quality, flip, allow_warnings,
             command, HdfxError) -> list[str]:
        from hdfx.pytest_plugin.session import refresh_layers

        refresh_layers()
        try:
            engine.open(str(self.path))
        except HdfxError as exc:
            return [f"does not open: {exc}"]
        except Exception as exc:  # noqa: BLE001 - usd-core's own (Tf.ErrorException, ...)
            return [f"does not open: {type(exc).__name__}: {str(exc).strip().splitlines()[-1]}"
                    if str(exc).strip() else f"does not open: {type(exc).__name__}"]
        if not engine.index.rprims:
            return ["has nothing to render (no meshes or gprims)"]
        stage = engine.stage
        try:
            frames = sample_frames(self._ini("hdfx_frames"), stage.GetStartTimeCode(),
                                   stage.GetEndTimeCode(), stage.HasAuthoredTimeCodeRange())
        except HdfxError as exc:
            return [f"hdfx_frames = {self._ini('hdfx_frames')!r}: {exc}"]
        problems: list[str] = []
        ctx = checks.CheckContext(self.nodeid, command, state.update, state.report_dir,
                                  self.user_properties, state.environment())
        import hdfx

        for t in frames:
            label = frame_label(t)
            try:
                frame = engine.render(t, width=width)
            except HdfxError as exc:
                problems.append(f"frame {label}: does not render: {exc}")
                continue
            color = frame.aovs["color"]
            bad = int(np.count_nonzero(~np.isfinite(color)))
            if bad:
                problems.append(f"frame {label}: {bad} non-finite pixel value(s)")
                continue
            covered = int(np.count_nonzero(color[..., 3] > 0))
            if covered == 0 or not np.any(color[..., :3] > 0):
                problems.append(f"frame {label}: the image is empty ("
                                + ("nothing covered" if covered == 0 else "all black") + ")")
                continue
            baseline = self.path.parent / "baselines" / self.path.name / f"frame_{label}.exr"
            if not (state.update or baseline.exists()):
                continue
            meta = {"hdfx:version": hdfx.__version__, "hdfx:source": "gl",
                    "hdfx:glRenderer": session.gl.renderer, "hdfx:quality": quality,
                    "hdfx:stage": os.path.relpath(self.path, baseline.parent),
                    "renderer": f"hdfx (GL: {session.gl.renderer})",
                    "frame": float("nan") if t is None else float(t),
                    "camera": frame.camera.path}
            msg = checks.check(ctx, color, baseline, f"frame_{label}", flip=flip, p99=None,
                               rel_mse=None, meta=meta,
                               display_baseline=os.path.relpath(
                                   baseline, self.config.invocation_params.dir))
            if msg:
                problems.append(f"frame {label}: {msg}")
        if engine.warnings and not allow_warnings:
            listed = "; ".join(engine.warnings[:5])
            more = f" (+{len(engine.warnings) - 5} more)" if len(engine.warnings) > 5 else ""
            problems.append(f"{len(engine.warnings)} hdfx warning(s): {listed}{more} "
                            f"(hdfx_allow_warnings = true accepts them)")
        from hdfx.pytest_plugin import HdfxBaselineWarning

        for note in ctx.notes:
            self.warn(HdfxBaselineWarning(f"hdfx: {shown} {note}"))
        self.user_properties.append(("hdfx_frames", " ".join(frame_label(t) for t in frames)))
        return problems
