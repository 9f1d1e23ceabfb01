"""The test session's renderer: one GL context, engines on it, and the render call the
fixtures and the collected stages share.

The context is created on the first render of the session (never at import, collection or
for a test that does not ask for it) and released when the session ends. Every call makes
it current for its duration and gives the thread's previous EGL context back afterwards, so
a session running inside another one (``pytester``), or a test that holds a context of its
own, keeps working.

Engines are kept per (stage, quality): a test that renders the same stage at the same
quality as an earlier one reuses the opened stage, its compiled programs and textures; a
new stage gets a new engine on the same context (an engine's shadow, light and dome caches
belong to one stage), and the least recently used engines beyond ``KEEP_ENGINES`` close.
"""
from __future__ import annotations

import contextlib
import ctypes
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

KEEP_ENGINES = 4
DEFAULT_WIDTH = 160
DEFAULT_QUALITY = "final"
QUALITIES = ("draft", "preview", "final")


class _EGLCurrent:
    """The calling thread's current EGL display/surfaces/context (PyOpenGL's EGL binding of
    the same libEGL the driver loaded), to restore what was current before a call."""

    def __init__(self) -> None:
        # PyOpenGL picks its platform on first import: EGL, as hdfx.gl.context sets it.
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
        try:
            from OpenGL import EGL
        except Exception:  # noqa: BLE001 - no EGL binding: nothing to switch (one context)
            EGL = None
        self.EGL = EGL

    def get(self):
        E = self.EGL
        if E is None:
            return None
        return (E.eglGetCurrentDisplay(), E.eglGetCurrentSurface(E.EGL_DRAW),
                E.eglGetCurrentSurface(E.EGL_READ), E.eglGetCurrentContext())

    @staticmethod
    def same(a, b) -> bool:
        if a is None or b is None:
            return a is b
        return _address(a[3]) == _address(b[3])

    def set(self, state) -> bool:
        """Make ``state`` current; False (and nothing changed) when nothing was current or
        that context no longer exists (a released one of an earlier session)."""
        if self.EGL is None or state is None or not _address(state[0]) \
                or not _address(state[3]):
            return False
        from OpenGL.error import Error as GLError

        try:
            return bool(self.EGL.eglMakeCurrent(*state))
        except GLError:               # EGL_BAD_CONTEXT: a released context
            return False

    def release(self, state) -> None:
        """Make no context current on ``state``'s display (after ours was released)."""
        E = self.EGL
        if E is None or state is None or not _address(state[0]):
            return
        from OpenGL.error import Error as GLError

        with contextlib.suppress(GLError):
            E.eglMakeCurrent(state[0], E.EGL_NO_SURFACE, E.EGL_NO_SURFACE, E.EGL_NO_CONTEXT)


def _address(handle) -> int:
    try:
        return int(ctypes.cast(handle, ctypes.c_void_p).value or 0)
    except (TypeError, ctypes.ArgumentError):
        return 0


@dataclass
class RenderRequest:
    """What a frame was rendered from: enough to render it again (for instance with the
    reference renderer, as a baseline source) and to describe it in a baseline file."""

    stage: str
    frame: float | None
    camera: Any
    width: int | None
    height: int | None
    quality: str
    renderer: str
    spp: int | None
    seed: int
    source: Any = None                # the path or Usd.Stage given (rendered again as is)


class EngineSession:
    """The session-scoped engine behind ``hdfx_engine``: one GL context, reused by every
    test and collected stage of the session.

    ``session.open(stage, quality)`` gives an ``hdfx.engine.Engine`` with the stage open
    (call its API inside ``with session.current():``); ``session.render(...)`` renders a
    frame the way ``hdfx_render`` does."""

    def __init__(self) -> None:
        self._gl = None
        self._egl = _EGLCurrent()
        self._ours = None
        self._before = None
        self._engines: dict[tuple, Any] = {}      # (stage, mtime, quality, renderer) -> Engine
        self._references: dict[int, Any] = {}     # id(engine) -> ReferenceRenderer

    # ------------------------------------------------------------------ context
    @property
    def gl(self):
        """The session's GLContext (created on first use)."""
        if self._gl is None:
            from hdfx.gl.context import create_context

            self._before = self._egl.get()
            self._gl = create_context()
            self._ours = self._egl.get()
            self._egl.set(self._before)
        return self._gl

    @property
    def gl_renderer(self) -> str:
        return self.gl.renderer

    @contextlib.contextmanager
    def current(self):
        """The session's context is current inside the block; the previous one after it."""
        gl = self.gl
        before = self._egl.get()
        switch = not self._egl.same(before, self._ours)
        if switch:
            self._egl.set(self._ours)
        try:
            yield gl
        finally:
            if switch:
                self._egl.set(before)

    def close(self) -> None:
        if self._gl is None:
            return
        before = self._egl.get()
        self._egl.set(self._ours)
        for engine in self._engines.values():
            engine.close()
        self._engines.clear()
        self._references.clear()
        self._gl.release()
        # Give back what was current before, else leave nothing current (never a
        # released context).
        if self._egl.same(before, self._ours) or not self._egl.set(before):
            self._egl.release(self._ours)
        self._gl = None

    # ------------------------------------------------------------------ engines
    @staticmethod
    def settings_for(quality: str | None):
        from hdfx.engine import RenderSettings
        from hdfx.quality import apply_preset

        q = quality or DEFAULT_QUALITY
        if q not in QUALITIES:
            from hdfx.errors import HdfxError
            raise HdfxError(f"unknown hdfx quality {q!r}; one of {', '.join(QUALITIES)}")
        return apply_preset(RenderSettings(), q)

    def new_engine(self, quality: str | None = None):
        """A fresh Engine on the session context (the caller closes it, context current)."""
        from hdfx.engine import Engine

        settings = self.settings_for(quality)
        with self.current():
            return Engine(gl=self.gl, settings=settings)

    def open(self, stage, quality: str | None = None, renderer: str = "gl"):
        """An Engine with ``stage`` (a path or a ``Usd.Stage``) open, kept for later tests
        that render the same stage (same file modification time) at the same quality.
        The reference renderer gets engines of its own: it syncs the render index without
        the GL commit, which a GL render of the same engine would then miss."""
        quality = quality or DEFAULT_QUALITY
        if isinstance(stage, (str, os.PathLike)):
            path = os.path.abspath(os.fspath(stage))
            try:
                stamp = os.stat(path).st_mtime_ns
            except OSError:
                stamp = None
            key = ("path", path, stamp, quality, renderer)
        else:
            path, key = stage, ("stage", id(stage), None, quality, renderer)
        engine = self._engines.pop(key, None)
        if engine is None:
            refresh_layers()
            engine = self.new_engine(quality)
            try:
                with self.current():
                    engine.open(path if isinstance(path, str) else stage)
            except BaseException:
                with self.current():
                    engine.close()
                raise
        self._engines[key] = engine                 # most recently used last
        while len(self._engines) > KEEP_ENGINES:
            old_key = next(iter(self._engines))
            old = self._engines.pop(old_key)
            self._references.pop(id(old), None)
            with self.current():
                old.close()
        return engine

    def reference_for(self, engine):
        from hdfx.reference.integrator import ReferenceRenderer

        ref = self._references.get(id(engine))
        if ref is None:
            ref = ReferenceRenderer(engine, bounces=1, threads=max(1, min(4, os.cpu_count()
                                                                        or 1)))
            self._references[id(engine)] = ref
        return ref

    # ------------------------------------------------------------------ render
    def render(self, stage, frame=None, camera=None, width: int | None = None,
               height: int | None = None, quality: str | None = None,
               aovs: tuple[str, ...] = ("color",), renderer: str = "gl",
               spp: int | None = None, seed: int = 0, first_frame: bool = True):
        """One frame of ``stage``. ``frame`` None: the start of the stage's authored time
        range (``first_frame``), else the Default time code. Returns the engine's Frame
        with ``warnings`` (the stage's hdfx warnings so far), ``renderer`` (a label) and
        ``request`` (a RenderRequest) added."""
        from hdfx.errors import HdfxError

        if renderer not in ("gl", "reference"):
            raise HdfxError(f"renderer must be 'gl' or 'reference', not {renderer!r}")
        quality = quality or DEFAULT_QUALITY
        engine = self.open(stage, quality, renderer)
        if frame is None and first_frame and engine.stage.HasAuthoredTimeCodeRange():
            frame = engine.stage.GetStartTimeCode()
        aovs = tuple(aovs)
        with self.current():
            if renderer == "reference":
                n = int(spp or 16)
                out = self.reference_for(engine).render(frame, camera=camera, width=width,
                                                        height=height, spp=n, seed=seed,
                                                        aovs=aovs)
                label = f"hdfx reference (Embree, {out.counters['reference_spp']} spp, seed {seed})"
            else:
                n = None
                out = engine.render(frame, camera=camera, width=width, height=height,
                                    aovs=aovs)
                label = f"hdfx (GL: {self.gl.renderer})"
        out.warnings = list(engine.warnings)
        out.renderer = label
        name = stage if isinstance(stage, str) else os.fspath(stage) if isinstance(
            stage, os.PathLike) else getattr(stage.GetRootLayer(), "identifier", "<stage>")
        out.request = RenderRequest(stage=name, frame=frame, camera=camera, width=width,
                                    height=height, quality=quality, renderer=renderer,
                                    spp=n, seed=seed, source=stage)
        return out

    def render_request(self, request: RenderRequest, renderer: str | None = None,
                       spp: int | None = None):
        """Render ``request`` again, optionally with another renderer / sample count."""
        return self.render(request.source if request.source is not None else request.stage,
                           request.frame, request.camera, request.width,
                           request.height, request.quality, renderer=renderer or
                           request.renderer, spp=spp or request.spp, seed=request.seed,
                           first_frame=False)


def refresh_layers() -> None:
    """usd-core keeps every layer that is still referenced in its registry, and opening the
    same file again reuses it as it was read: reload the file-backed layers whose file changed
    on disk (Sdf.Layer.Reload does nothing for unchanged ones; ~20 us a layer), so a stage
    edited between two renders of a session (or between in-process sessions) is read anew."""
    from pxr import Sdf, Tf

    for layer in Sdf.Layer.GetLoadedLayers():
        if not layer.anonymous and layer.realPath:
            # A file that no longer parses stays as it was: opening it reports the error.
            with contextlib.suppress(Tf.ErrorException):
                layer.Reload()


def resolve_stage(stage, test_dir: Path | None) -> Any:
    """A relative stage path is looked up beside the test file first, then in the working
    folder; a ``Usd.Stage`` passes through."""
    if not isinstance(stage, (str, os.PathLike)):
        return stage
    p = Path(os.fspath(stage))
    if p.is_absolute():
        return str(p)
    if test_dir is not None and (test_dir / p).exists():
        return str(test_dir / p)
    if p.exists():
        return str(p.resolve())
    from hdfx.errors import HdfxError
    where = f"{test_dir} or {Path.cwd()}" if test_dir is not None else str(Path.cwd())
    raise HdfxError(f"stage not found: {stage} (looked in {where})")

