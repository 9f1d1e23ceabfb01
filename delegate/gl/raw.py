"""The few raw GL calls moderngl does not offer, through ctypes on the system's GL library.

moderngl hides the GL names of its samplers and has no per-draw-buffer blend, clear or colour
mask, no sampler mirror modes, no clip control and no alpha-to-coverage switch. These calls
used to go through PyOpenGL, whose ``OpenGL.GL`` import alone cost about 0.2 s of every cold
start (README "Start-up and light count"); here each entry point is looked up once, on first
use, in GLVND's ``libOpenGL.so.0`` (the dispatch library: the call goes to the context
current on the calling thread, the EGL context moderngl made), else ``libGL.so.1``, else
``eglGetProcAddress``. Nothing here creates a context or checks errors: a missing entry
point raises ``GLMissing`` (an ``OSError``) on its first call.
"""
from __future__ import annotations

import ctypes
from ctypes import POINTER, c_float, c_int, c_uint, c_void_p

# The GL enums the callers use (values from the Khronos registry, gl.xml).
GL_FALSE = 0
GL_TRUE = 1
GL_ZERO = 0
GL_ONE = 1
GL_NONE = 0
GL_ONE_MINUS_SRC_ALPHA = 0x0303
GL_COLOR = 0x1800
GL_DEPTH_BUFFER_BIT = 0x00000100
GL_NEAREST = 0x2600
GL_LINEAR = 0x2601
GL_LINEAR_MIPMAP_LINEAR = 0x2703
GL_TEXTURE_MAG_FILTER = 0x2800
GL_TEXTURE_MIN_FILTER = 0x2801
GL_TEXTURE_WRAP_S = 0x2802
GL_TEXTURE_WRAP_T = 0x2803
GL_TEXTURE_BORDER_COLOR = 0x1004
GL_CLAMP_TO_EDGE = 0x812F
GL_TEXTURE_MAX_ANISOTROPY = 0x84FE
GL_TEXTURE_LOD_BIAS = 0x8501
GL_TEXTURE_COMPARE_MODE = 0x884C
GL_TEXTURE_COMPARE_FUNC = 0x884D
GL_COMPARE_REF_TO_TEXTURE = 0x884E
GL_GEQUAL = 0x0206
GL_SAMPLE_ALPHA_TO_COVERAGE = 0x809E
GL_SAMPLE_ALPHA_TO_ONE = 0x809F
GL_SAMPLES = 0x80A9
GL_READ_FRAMEBUFFER = 0x8CA8
GL_DRAW_FRAMEBUFFER = 0x8CA9
GL_LOWER_LEFT = 0x8CA1
GL_ZERO_TO_ONE = 0x935F
GL_FRAGMENT_SHADER = 0x8B30
GL_VERTEX_SHADER = 0x8B31
GL_COMPILE_STATUS = 0x8B81
GL_NO_ERROR = 0


class GLMissing(OSError):
    """No GL library or no such entry point on this machine."""


_libs: list | None = None
_fns: dict = {}

# name -> (result type, argument types)
_SIGNATURES = {
    "glBindSampler": (None, (c_uint, c_uint)),
    "glGenSamplers": (None, (c_int, POINTER(c_uint))),
    "glDeleteSamplers": (None, (c_int, POINTER(c_uint))),
    "glSamplerParameteri": (None, (c_uint, c_uint, c_int)),
    "glSamplerParameterf": (None, (c_uint, c_uint, c_float)),
    "glSamplerParameterfv": (None, (c_uint, c_uint, POINTER(c_float))),
    "glClearBufferfv": (None, (c_uint, c_int, POINTER(c_float))),
    "glClearBufferuiv": (None, (c_uint, c_int, POINTER(c_uint))),
    "glBlendFunci": (None, (c_uint, c_uint, c_uint)),
    "glBlendFuncSeparatei": (None, (c_uint, c_uint, c_uint, c_uint, c_uint)),
    "glEnable": (None, (c_uint,)),
    "glDisable": (None, (c_uint,)),
    "glColorMaski": (None, (c_uint, ctypes.c_ubyte, ctypes.c_ubyte, ctypes.c_ubyte,
                            ctypes.c_ubyte)),
    "glBindFramebuffer": (None, (c_uint, c_uint)),
    "glBlitFramebuffer": (None, (c_int,) * 8 + (c_uint, c_uint)),
    "glGetIntegerv": (None, (c_uint, POINTER(c_int))),
    "glGetError": (c_uint, ()),
    "glFinish": (None, ()),
    "glClipControl": (None, (c_uint, c_uint)),
    "glCreateShader": (c_uint, (c_uint,)),
    "glShaderSource": (None, (c_uint, c_int, POINTER(ctypes.c_char_p), POINTER(c_int))),
    "glCompileShader": (None, (c_uint,)),
    "glGetShaderiv": (None, (c_uint, c_uint, POINTER(c_int))),
    "glDeleteShader": (None, (c_uint,)),
}


def _libraries() -> list:
    global _libs
    if _libs is None:
        _libs = []
        for name in ("libOpenGL.so.0", "libGL.so.1"):
            try:
                _libs.append(ctypes.CDLL(name))
            except OSError:
                pass
    return _libs


def _egl_proc(name: str):
    try:
        egl = ctypes.CDLL("libEGL.so.1")
    except OSError:
        return None
    get = egl.eglGetProcAddress
    get.restype, get.argtypes = c_void_p, (ctypes.c_char_p,)
    addr = get(name.encode())
    return addr or None


def fn(name: str):
    """The ctypes function ``name`` with its signature (looked up once)."""
    f = _fns.get(name)
    if f is not None:
        return f
    res, args = _SIGNATURES[name]
    for lib in _libraries():
        try:
            f = getattr(lib, name)
        except AttributeError:
            continue
        break
    else:
        addr = _egl_proc(name)
        if addr is None:
            raise GLMissing(f"no GL entry point {name} (libOpenGL.so.0 / libGL.so.1 / "
                            f"eglGetProcAddress)")
        f = ctypes.CFUNCTYPE(res, *args)(addr)
    f.restype, f.argtypes = res, args
    _fns[name] = f
    return f


# ------------------------------------------------------------ the calls hdfx makes
# Shaped as PyOpenGL's (``from hdfx.gl import raw as GL`` where ``from OpenGL import GL``
# was): Python numbers and sequences in, Python numbers out.
def glBindSampler(unit: int, sampler: int) -> None:
    fn("glBindSampler")(unit, int(sampler))


def glGenSamplers(n: int):
    """One name as an int for n = 1 (as PyOpenGL), else a list."""
    out = (c_uint * n)()
    fn("glGenSamplers")(n, out)
    names = [int(x) for x in out]
    return names[0] if n == 1 else names


def glDeleteSamplers(n: int, names) -> None:
    names = [int(x) for x in names][:n]
    if names:
        fn("glDeleteSamplers")(len(names), (c_uint * len(names))(*names))


def glSamplerParameteri(sampler: int, pname: int, value: int) -> None:
    fn("glSamplerParameteri")(int(sampler), pname, int(value))


def glSamplerParameterf(sampler: int, pname: int, value: float) -> None:
    fn("glSamplerParameterf")(int(sampler), pname, float(value))


def glSamplerParameterfv(sampler: int, pname: int, values) -> None:
    v = [float(x) for x in values]
    fn("glSamplerParameterfv")(int(sampler), pname, (c_float * len(v))(*v))


def glClearBufferfv(buffer: int, drawbuffer: int, values) -> None:
    v = [float(x) for x in values]
    fn("glClearBufferfv")(buffer, drawbuffer, (c_float * len(v))(*v))


def glClearBufferuiv(buffer: int, drawbuffer: int, values) -> None:
    v = [int(x) for x in values]
    fn("glClearBufferuiv")(buffer, drawbuffer, (c_uint * len(v))(*v))


def glBlendFunci(buf: int, src: int, dst: int) -> None:
    fn("glBlendFunci")(buf, src, dst)


def glBlendFuncSeparatei(buf: int, src_rgb: int, dst_rgb: int, src_a: int,
                         dst_a: int) -> None:
    fn("glBlendFuncSeparatei")(buf, src_rgb, dst_rgb, src_a, dst_a)


def glEnable(cap: int) -> None:
    fn("glEnable")(cap)


def glDisable(cap: int) -> None:
    fn("glDisable")(cap)


def glColorMaski(buf: int, r, g, b, a) -> None:
    fn("glColorMaski")(buf, int(bool(r)), int(bool(g)), int(bool(b)), int(bool(a)))


def glBindFramebuffer(target: int, name: int) -> None:
    fn("glBindFramebuffer")(target, int(name))


def glBlitFramebuffer(x0, y0, x1, y1, u0, v0, u1, v1, mask: int, filt: int) -> None:
    fn("glBlitFramebuffer")(*(int(x) for x in (x0, y0, x1, y1, u0, v0, u1, v1)), mask, filt)


def glGetIntegerv(pname: int) -> int:
    """One integer (the queries hdfx makes return one)."""
    out = c_int(0)
    fn("glGetIntegerv")(pname, ctypes.byref(out))
    return int(out.value)


def glFinish() -> None:
    """glFinish through ctypes, which lets go of the GIL while the driver's threads finish
    (moderngl's ``finish`` keeps it): a Python worker thread (the dome grid's trace) runs
    meanwhile."""
    fn("glFinish")()


def glGetError() -> int:
    return int(fn("glGetError")())


def glCreateShader(kind: int) -> int:
    return int(fn("glCreateShader")(kind))


def glShaderSource(shader: int, source: str) -> None:
    src = ctypes.c_char_p(source.encode())
    fn("glShaderSource")(shader, 1, ctypes.byref(src), None)


def glCompileShader(shader: int) -> None:
    fn("glCompileShader")(shader)


def glGetShaderiv(shader: int, pname: int) -> int:
    out = c_int(0)
    fn("glGetShaderiv")(shader, pname, ctypes.byref(out))
    return int(out.value)


def glDeleteShader(shader: int) -> None:
    fn("glDeleteShader")(shader)


def clip_control(origin: int, depth: int) -> bool:
    """glClipControl; False when the entry point is missing or the call set a GL error (as
    PyOpenGL raised one)."""
    try:
        glGetError()                    # drop an older error
        fn("glClipControl")(origin, depth)
        return glGetError() == GL_NO_ERROR
    except GLMissing:
        return False
