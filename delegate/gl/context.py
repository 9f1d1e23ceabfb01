"""Headless OpenGL through EGL, created once and passed explicitly (never a global).

The driver's shader disk cache is pointed into ``$HDFX_CACHE_DIR`` before the driver loads,
so that an empty cache folder really means a cold start.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from hdfx.errors import HdfxError

INSTALL_HINT = ("install Mesa's EGL and llvmpipe (Debian: apt-get install libegl1 libegl-mesa0 "
                "libgl1-mesa-dri libgbm1), or run on a machine with a GPU driver that provides EGL")


def cache_dir() -> Path:
    root = os.environ.get("HDFX_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache",
                                                            "hdfx")
    return Path(root)


def _point_driver_caches() -> str:
    shader_cache = cache_dir() / "driver_shader_cache"
    shader_cache.mkdir(parents=True, exist_ok=True)
    # Mesa (llvmpipe and hardware drivers) and NVIDIA's driver read these at load time.
    os.environ["MESA_SHADER_CACHE_DIR"] = str(shader_cache)
    os.environ.setdefault("MESA_SHADER_CACHE_MAX_SIZE", "1G")
    os.environ["__GL_SHADER_DISK_CACHE_PATH"] = str(shader_cache)
    os.environ["__GL_SHADER_DISK_CACHE"] = "1"
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    return str(shader_cache)


@dataclass
class GLContext:
    """A moderngl context plus the facts the passes need about it."""

    ctx: object
    renderer: str
    version: str
    vendor: str
    max_samples: int
    clip_control: bool
    shader_cache_dir: str = ""

    def make_current(self) -> None:
        """Make this context current on the calling thread. Engines call it on every entry
        (construction, open, prepare_range, render, close), so several contexts on one thread
        (a pytest plugin session beside a test's own, the viewer's, a user's) never draw into
        each other's - GL calls go to whatever context is current, and EGL keeps one per thread."""
        self.ctx.mglo.__enter__()

    def finish(self) -> None:
        """glFinish without holding the GIL (gl/raw.py): worker threads run while it waits."""
        from hdfx.gl import raw

        raw.glFinish()

    def release(self) -> None:
        self.ctx.release()


def create_context(require: int = 450) -> GLContext:
    shader_cache = _point_driver_caches()
    try:
        import moderngl
    except ImportError as exc:  # pragma: no cover - dependency missing
        raise HdfxError(f"moderngl is not installed ({exc}); run `make setup`") from None
    try:
        ctx = moderngl.create_standalone_context(backend="egl", require=require)
    except Exception as exc:  # moderngl raises plain Exception for EGL failures
        raise HdfxError(f"no OpenGL {require // 100}.{require % 100 // 10} context through EGL "
                        f"({str(exc).strip().splitlines()[0] if str(exc) else exc}): "
                        f"{INSTALL_HINT}") from None
    info = ctx.info
    clip = "GL_ARB_clip_control" in ctx.extensions or ctx.version_code >= 450
    if clip:
        from hdfx.gl import raw

        # no entry point / a GL error: standard depth (reported as reversed_z = false)
        clip = raw.clip_control(raw.GL_LOWER_LEFT, raw.GL_ZERO_TO_ONE)
    return GLContext(ctx=ctx, renderer=info.get("GL_RENDERER", "?"),
                     version=info.get("GL_VERSION", "?"), vendor=info.get("GL_VENDOR", "?"),
                     max_samples=int(ctx.max_samples), clip_control=clip,
                     shader_cache_dir=shader_cache)
