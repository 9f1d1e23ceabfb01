"""CPU side of texture loading: a UsdUVTexture ``inputs:file`` asset path in, float pixels out.

What it does, in order:

1. **Resolve** (:func:`resolve`).  The authored path is anchored to the layer it was authored
   in (``TextureRequest.anchor``) and resolved through the USD asset resolver (``pxr.Ar``),
   so search paths, custom resolvers and package-relative paths all work.  Relative paths
   authored in a ``.usdz`` (anchor ``pkg.usdz`` or ``pkg.usdz[scene.usdc]``) anchor *inside*
   the package, giving ``pkg.usdz[textures/a.png]``, as Sdf does.  ``<UDIM>`` is replaced by
   every tile 1001..1100 (tile = 1001 + u + 10*v) and the tiles that resolve are kept.
2. **Read**.  A resolved path that is a plain file is decoded by OpenImageIO directly.
   Anything else (a packaged ``pkg.usdz[member]`` or a non-filesystem resolver) is read through
   ``Ar.GetResolver().OpenAsset(...).GetBuffer()``.  OIIO's Python binding (3.2) cannot decode
   from memory (IOProxy/IOMemReader are C++ only), so those bytes are written once to a
   content-addressed file ``$HDFX_CACHE_DIR/textures/<sha1><ext>`` (default
   ``~/.cache/hdfx/textures``) and decoded from there.  ``content_hash`` is the sha1 of the
   bytes read, in both cases.
3. **Decode to float32**, rows flipped so that row 0 is the image's bottom row (USD st (0,0) is
   the lower-left corner).  Alpha is read unassociated (as stored in PNG/TIFF: OIIO would
   otherwise premultiply it).  Colour space: ``auto`` is sRGB for 8-bit 3/4-channel images and
   raw otherwise; sRGB applies the exact piecewise inverse sRGB EOTF to colour channels only,
   never to alpha.  8-bit data goes through 256-entry tables (paired into 65536-entry tables
   so one gather decodes two samples), 16-bit data is ``v / 65535``, float data is kept.
4. **Sanitise** NaN/Inf to 0 (float sources only; counted per texel), so they cannot spread
   through mips and filtering.
5. **Cap** the largest side at ``max_size``: files that carry MIP levels (``.tx``, mipmapped
   ``.exr``) start at the first level that fits; others are downsampled after decoding (in
   linear) with OIIO's ``ImageBufAlgo.resize`` and the non-negative Blackman-Harris filter,
   which cannot ring outside the input range (no negative radiance, no values above 1).

Scanline files are decoded in row bands on a worker thread while the main thread converts the
previous band (OIIO releases the GIL while decoding), and the file is hashed on a second
worker: a 2048x2048 8-bit RGBA PNG loads in about 0.13 s on two cores.

Formats are whatever this OIIO build reads (PNG, JPEG, TIFF/TX, OpenEXR, Radiance HDR, ...).
Notes on what OIIO gives:

* CMYK and YCCK JPEGs arrive as 3-channel RGB: OIIO computes R = C*K, G = M*K, B = Y*K on the
  stored samples, which is the correct (naive, profile-less) inversion for Adobe-style CMYK
  JPEGs, whose samples are stored inverted (Photoshop, libjpeg and every common writer add
  the Adobe APP14 marker).  An embedded CMYK ICC profile is ignored, and OIIO offers no raw
  CMYK path, so a profile conversion is not possible here.  A 4-component JPEG *without* an
  Adobe marker stores ink values uninverted; OIIO cannot be told, its RGB is then wrong and
  unrecoverable, and the image carries a warning.
* Files with more than 4 channels keep the first 4 (with a warning).
* An EXR whose data window differs from its display window is placed in the display window,
  zeros outside.
* EXIF/TIFF ``Orientation`` is not applied (Storm does not apply it either).
* ``wrap_metadata`` comes from OIIO's ``wrapmodes`` attribute (maketx writes it into
  ``.tx``/``.exr``), translated to UsdUVTexture tokens: black, clamp, periodic -> repeat,
  mirror; ``None`` when absent or when an axis is ``default``.

Errors: a missing, unresolvable, unreadable or corrupt file raises :class:`TextureError`,
whose one-line message names the file and says why; OIIO failures never escape as
tracebacks.  (libpng may still print its own ``libpng error:`` line to stderr.)

This module must not read USD scene data (it only resolves and opens asset paths through
``pxr.Ar``, and anchors with ``Sdf.ComputeAssetPathRelativeToLayer`` when the anchor layer
is already open), must not touch OpenGL (the resource registry uploads), and must not cache
decoded pixels: ``content_hash`` is the key callers use for that.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import posixpath
import tempfile
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
from OpenImageIO import ImageBufAlgo
from pxr import Ar, Sdf

from ..errors import HdfxError

__all__ = [
    "TextureError",
    "TextureRequest",
    "TextureImage",
    "resolve",
    "load",
    "srgb_to_linear",
    "texture_cache_dir",
    "UDIM_TOKEN",
    "UDIM_TILES",
]

_log = logging.getLogger(__name__)

UDIM_TOKEN = "<UDIM>"
#: Tiles searched for ``<UDIM>``: 1001 + u + 10*v for u, v in 0..9.
UDIM_TILES = range(1001, 1101)

_COLOR_SPACES = ("raw", "sRGB", "auto")
# OIIO "wrapmodes" tokens -> UsdUVTexture wrapS/wrapT tokens.
_WRAP_TOKENS = {"black": "black", "clamp": "clamp", "periodic": "repeat", "mirror": "mirror"}
# Rows per band when decoding scanline files (large enough to amortise the per-call cost).
_BAND_ROWS = 256


class TextureError(HdfxError):
    """A texture that cannot be loaded: missing, unresolvable, unreadable or corrupt.

    The message is one line and names the file (as authored and, when known, as resolved).
    """


@dataclass(frozen=True)
class TextureRequest:
    """What to load.

    ``asset_path`` is the UsdUVTexture ``inputs:file`` value as authored (may hold ``<UDIM>``,
    may be relative); ``anchor`` is the identifier of the layer it was authored in.
    ``source_color_space`` is ``raw``, ``sRGB`` or ``auto``; ``max_size`` caps the largest
    side in texels.
    """

    asset_path: str
    anchor: str | None = None
    source_color_space: str = "auto"
    max_size: int | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.asset_path, str) or not self.asset_path:
            raise TextureError(f"texture request has an empty asset path "
                               f"(authored in {self.anchor or 'no layer'})")
        if self.source_color_space not in _COLOR_SPACES:
            raise ValueError(f"source_color_space must be one of {_COLOR_SPACES}, "
                             f"got {self.source_color_space!r}")
        if self.max_size is not None and int(self.max_size) < 1:
            raise ValueError(f"max_size must be a positive texel count, got {self.max_size!r}")


@dataclass
class TextureImage:
    """Decoded texels ready for upload.

    ``pixels`` is (H, W, C) float32, C-contiguous, row 0 = the image's bottom row.
    ``mip_levels`` (when the file carries its own MIP chain) starts with ``pixels`` itself and
    halves down to 1x1; ``None`` means the uploader should generate mips.  ``sanitized`` counts
    the texels of ``pixels`` that held a NaN or Inf in any channel (mip levels are sanitised
    too, but not counted).  ``warnings`` are one-line notes for the user (e.g. a CMYK JPEG
    whose colours OIIO cannot decode correctly).
    """

    pixels: np.ndarray
    channels: int
    linear: bool
    source_color_space: str
    wrap_metadata: tuple[str, str] | None
    resolved_path: str
    content_hash: str
    sanitized: int
    mip_levels: list[np.ndarray] | None
    load_ms: float
    warnings: list[str] = field(default_factory=list)

    @property
    def width(self) -> int:
        return int(self.pixels.shape[1])

    @property
    def height(self) -> int:
        return int(self.pixels.shape[0])


# --------------------------------------------------------------------------------------------
# Resolution


def texture_cache_dir() -> Path:
    """``$HDFX_CACHE_DIR/textures`` (default ``~/.cache/hdfx/textures``); not created here."""
    root = os.environ.get("HDFX_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache",
                                                            "hdfx")
    return Path(root) / "textures"


def _has_scheme(path: str) -> bool:
    head = path.split("/", 1)[0]
    return head.endswith(":") and len(head) > 2 and "[" not in head


def _is_relative(path: str) -> bool:
    """A filesystem-style relative path (not absolute, no URI scheme, not package-relative)."""
    return not (os.path.isabs(path) or _has_scheme(path) or Ar.IsPackageRelativePath(path))


@functools.lru_cache(maxsize=64)
def _is_package_extension(ext: str) -> bool:
    if not ext:
        return False
    fmt = Sdf.FileFormat.FindByExtension(ext)
    return bool(fmt is not None and fmt.IsPackage())


def _anchored_identifier(asset_path: str, anchor: str | None) -> str:
    """The identifier of ``asset_path`` anchored to the layer ``anchor``.

    Relative paths inside a package anchor inside it (``pkg.usdz[dir/scene.usdc]`` +
    ``tex/a.png`` -> ``pkg.usdz[dir/tex/a.png]``); the default resolver's
    ``CreateIdentifier`` does not know packages, Sdf does, so this mirrors Sdf.
    """
    resolver = Ar.GetResolver()
    if not anchor or anchor.startswith("anon:"):
        return resolver.CreateIdentifier(asset_path)
    if Ar.IsPackageRelativePath(asset_path):
        # "sub.usdz[a.png]" authored relatively: anchor the outer package path only.
        outer, inner = Ar.SplitPackageRelativePathOuter(asset_path)
        return Ar.JoinPackageRelativePath(_anchored_identifier(outer, anchor), inner)
    layer = Sdf.Layer.Find(anchor)
    if layer is not None:
        return Sdf.ComputeAssetPathRelativeToLayer(layer, asset_path)
    resolved_anchor = str(resolver.Resolve(anchor)) or anchor
    if _is_relative(asset_path):
        if Ar.IsPackageRelativePath(resolved_anchor):
            package, inner = Ar.SplitPackageRelativePathInner(resolved_anchor)
        elif _is_package_extension(resolver.GetExtension(resolved_anchor)):
            package, inner = resolved_anchor, ""  # the package's root layer sits at its root
        else:
            package = None
        if package is not None:
            member = posixpath.normpath(posixpath.join(posixpath.dirname(inner), asset_path))
            return Ar.JoinPackageRelativePath(package, member)
    return resolver.CreateIdentifier(asset_path, Ar.ResolvedPath(resolved_anchor))


def _describe(request: TextureRequest) -> str:
    where = f" (authored in {request.anchor})" if request.anchor else ""
    return f"'{request.asset_path}'{where}"


def resolve(request: TextureRequest) -> list[tuple[int | None, str]]:
    """Resolve ``request.asset_path`` through Ar: ``[(udim_tile or None, resolved path)]``.

    A ``<UDIM>`` path yields every tile 1001..1100 that resolves, in tile order.  Raises
    :class:`TextureError` when nothing resolves (missing file, no tiles).
    """
    resolver = Ar.GetResolver()
    path = request.asset_path
    if UDIM_TOKEN in path:
        found: list[tuple[int | None, str]] = []
        for tile in UDIM_TILES:
            ident = _anchored_identifier(path.replace(UDIM_TOKEN, str(tile)), request.anchor)
            resolved = str(resolver.Resolve(ident))
            if resolved:
                found.append((tile, resolved))
        if not found:
            raise TextureError(f"texture {_describe(request)}: no UDIM tile 1001-1100 resolves "
                               f"(looked for e.g. "
                               f"'{_anchored_identifier(path.replace(UDIM_TOKEN, '1001'), request.anchor)}')")
        return found
    ident = _anchored_identifier(path, request.anchor)
    resolved = str(resolver.Resolve(ident))
    if not resolved:
        raise TextureError(f"texture {_describe(request)}: file not found or unresolvable "
                           f"(resolver identifier '{ident}')")
    return [(None, resolved)]


# --------------------------------------------------------------------------------------------
# Colour tables


def srgb_to_linear(values: np.ndarray) -> np.ndarray:
    """The exact piecewise inverse sRGB EOTF (IEC 61966-2-1), odd-extended below zero.

    Computed in float64; returns float64.
    """
    v = np.asarray(values, dtype=np.float64)
    a = np.abs(v)
    lin = np.where(a <= 0.04045, a / 12.92, ((a + 0.055) / 1.055) ** 2.4)
    return np.copysign(lin, v)


@functools.lru_cache(maxsize=None)
def _lut8(kind: str) -> np.ndarray:
    """256-entry float32 table for 8-bit samples: 'raw' (v/255) or 'sRGB'."""
    codes = np.arange(256, dtype=np.float32)
    raw = codes / np.float32(255.0)  # float32 division: correctly rounded v/255
    if kind == "raw":
        return raw
    return srgb_to_linear(np.arange(256, dtype=np.float64) / 255.0).astype(np.float32)


@functools.lru_cache(maxsize=None)
def _lut8_pair(first: str, second: str) -> np.ndarray:
    """65536-entry table of float32 pairs, viewed as uint64, indexed by two bytes as uint16.

    One gather then decodes two samples; index = byte0 + 256 * byte1 (little-endian).
    """
    if np.little_endian is False:  # pragma: no cover - every supported platform is LE
        raise RuntimeError("paired texture tables assume a little-endian machine")
    pair = np.empty((65536, 2), dtype=np.float32)
    pair[:, 0] = np.tile(_lut8(first), 256)
    pair[:, 1] = np.repeat(_lut8(second), 256)
    return pair.view(np.uint64).reshape(65536)


@functools.lru_cache(maxsize=None)
def _lut16_srgb() -> np.ndarray:
    return srgb_to_linear(np.arange(65536, dtype=np.float64) / 65535.0).astype(np.float32)


# --------------------------------------------------------------------------------------------
# Decoding


@dataclass(frozen=True)
class _Plan:
    """How the samples of one file become float32 texels."""

    kind: str  # "u8" | "u16" | "float" (float: OIIO converts any other type to float)
    channels: int
    channel_kinds: tuple[str, ...]  # per channel: "raw" or "sRGB"

    @property
    def read_format(self) -> str:
        return {"u8": "uint8", "u16": "uint16"}.get(self.kind, "float")

    @property
    def decodes_srgb(self) -> bool:
        return "sRGB" in self.channel_kinds


def _alpha_index(spec: oiio.ImageSpec, channels: int) -> int | None:
    if 0 <= spec.alpha_channel < channels:
        return spec.alpha_channel
    names = [n.upper() for n in spec.channelnames[:channels]]
    if "A" in names:
        return names.index("A")
    return {2: 1, 4: 3}.get(channels)


def _plan(spec: oiio.ImageSpec, channels: int, color_space: str) -> tuple[_Plan, str]:
    base = spec.format.basetype
    if base == oiio.UINT8:
        kind = "u8"
    elif base == oiio.UINT16:
        kind = "u16"
    else:
        kind = "float"
    if color_space == "auto":
        decision = "sRGB" if kind == "u8" and channels in (3, 4) else "raw"
    else:
        decision = color_space
    alpha = _alpha_index(spec, channels)
    kinds = tuple("raw" if decision == "raw" or c == alpha else "sRGB" for c in range(channels))
    return _Plan(kind, channels, kinds), decision


def _convert_u8(src: np.ndarray, dst: np.ndarray, kinds: tuple[str, ...]) -> None:
    """uint8 (h, w, c) -> float32 ``dst`` (h, w, c), via (paired) tables."""
    h, w, c = src.shape
    if len(set(kinds)) == 1 and (w * c) % 2 == 0:
        idx = src.reshape(h, w * c).view(np.uint16)
        np.take(_lut8_pair(kinds[0], kinds[0]), idx, out=dst.reshape(h, w * c).view(np.uint64),
                mode="clip")
    elif c % 2 == 0:
        idx = src.view(np.uint16)  # (h, w, c/2): channel pairs (0,1), (2,3)
        out = dst.view(np.uint64)
        for p in range(c // 2):
            np.take(_lut8_pair(kinds[2 * p], kinds[2 * p + 1]), idx[:, :, p], out=out[:, :, p],
                    mode="clip")
    else:
        for ch in range(c):
            np.take(_lut8(kinds[ch]), src[:, :, ch], out=dst[:, :, ch], mode="clip")


def _convert(src: np.ndarray, dst: np.ndarray, plan: _Plan) -> None:
    """Decode a band of file samples (top-down rows) into ``dst`` (bottom-up rows)."""
    src = src[::-1]
    if plan.kind == "u8":
        _convert_u8(src, dst, plan.channel_kinds)
    elif plan.kind == "u16":
        np.divide(src, np.float32(65535.0), out=dst, dtype=np.float32)
        if plan.decodes_srgb:
            lut = _lut16_srgb()
            for ch, k in enumerate(plan.channel_kinds):
                if k == "sRGB":
                    np.take(lut, src[:, :, ch], out=dst[:, :, ch], mode="clip")
    else:
        dst[...] = src
        if plan.decodes_srgb:
            for ch, k in enumerate(plan.channel_kinds):
                if k == "sRGB":
                    dst[:, :, ch] = srgb_to_linear(dst[:, :, ch])


def _sanitize(pixels: np.ndarray) -> int:
    """Replace NaN/Inf with 0 in place; return the number of texels that held any."""
    # A float64 sum of float32 values cannot overflow, so it is finite iff every value is.
    if np.isfinite(pixels.sum(dtype=np.float64)):
        return 0
    bad = ~np.isfinite(pixels)
    count = int(np.count_nonzero(bad.any(axis=-1)))
    pixels[bad] = 0.0
    return count


def _oiio_message(inp: oiio.ImageInput | None = None) -> str:
    parts = []
    if inp is not None:
        parts.append(inp.geterror())
    parts.append(oiio.geterror())
    text = "; ".join(p.strip() for p in parts if p and p.strip())
    return " ".join(text.split()) or "unknown OpenImageIO error"


class _Reader:
    """One open OIIO ImageInput with the band pipeline; closes itself."""

    def __init__(self, path: str, label: str) -> None:
        self.path = path
        self.label = label
        config = oiio.ImageSpec()
        # PNG/TIFF alpha is stored unassociated; OIIO would premultiply it on read.
        config.attribute("oiio:UnassociatedAlpha", 1)
        inp = oiio.ImageInput.open(path, config)
        if inp is None:
            raise TextureError(f"{label}: cannot read image ({_oiio_message()})")
        self.inp = inp

    def close(self) -> None:
        self.inp.close()
        oiio.geterror()  # drop anything pending so OIIO does not print it at exit

    def fail(self, what: str) -> TextureError:
        return TextureError(f"{self.label}: {what} ({_oiio_message(self.inp)})")

    def levels(self) -> list[oiio.ImageSpec]:
        specs = []
        while self.inp.seek_subimage(0, len(specs)):
            specs.append(self.inp.spec_dimensions(0, len(specs)))
        if not specs:
            raise self.fail("no image in file")
        return specs

    def read_level(self, level: int, spec: oiio.ImageSpec, plan: _Plan,
                   pool: ThreadPoolExecutor | None) -> np.ndarray:
        """Decode one MIP level into (H, W, C) float32, bottom row first, display window."""
        if not self.inp.seek_subimage(0, level):
            raise self.fail(f"cannot seek to MIP level {level}")
        full = (spec.full_x, spec.full_y, spec.full_width, spec.full_height)
        windowed = full != (spec.x, spec.y, spec.width, spec.height)
        out = np.empty((spec.height, spec.width, plan.channels), dtype=np.float32)
        if pool is not None and spec.tile_width == 0 and not windowed:
            for y0, y1, band in self._bands(spec, plan, pool):
                _convert(band, out[spec.height - y1: spec.height - y0], plan)
        else:
            data = self.inp.read_image(0, level, 0, plan.channels, plan.read_format)
            if data is None or self.inp.has_error:
                raise self.fail("corrupt or truncated image data")
            _convert(np.asarray(data).reshape(out.shape), out, plan)
        if windowed:
            out = _place_in_display_window(out, spec)
        return out

    def _bands(self, spec: oiio.ImageSpec, plan: _Plan,
               pool: ThreadPoolExecutor) -> Iterator[tuple[int, int, np.ndarray]]:
        """Row bands (y0, y1, top-down samples), the next one decoding while one is used."""
        height = spec.height

        def read(y0: int) -> np.ndarray | None:
            y1 = min(y0 + _BAND_ROWS, height)
            return self.inp.read_scanlines(0, 0, spec.y + y0, spec.y + y1, 0, 0, plan.channels,
                                           plan.read_format)

        pending: Future = pool.submit(read, 0)
        for y0 in range(0, height, _BAND_ROWS):
            data = pending.result()
            y1 = min(y0 + _BAND_ROWS, height)
            if data is None or self.inp.has_error:
                raise self.fail("corrupt or truncated image data")
            if y1 < height:
                pending = pool.submit(read, y1)
            yield y0, y1, np.asarray(data).reshape(y1 - y0, spec.width, plan.channels)


def _place_in_display_window(pixels: np.ndarray, spec: oiio.ImageSpec) -> np.ndarray:
    """Put data-window texels (bottom-up rows) into the display window, zeros elsewhere."""
    full = np.zeros((spec.full_height, spec.full_width, pixels.shape[2]), dtype=np.float32)
    # Work top-down in display coordinates, then flip back.
    top = pixels[::-1]
    x0, y0 = spec.x - spec.full_x, spec.y - spec.full_y
    sx0, sy0 = max(0, -x0), max(0, -y0)
    dx0, dy0 = max(0, x0), max(0, y0)
    w = min(spec.width - sx0, spec.full_width - dx0)
    h = min(spec.height - sy0, spec.full_height - dy0)
    if w > 0 and h > 0:
        full[::-1][dy0:dy0 + h, dx0:dx0 + w] = top[sy0:sy0 + h, sx0:sx0 + w]
    return full


def _resize(pixels: np.ndarray, max_size: int) -> np.ndarray:
    h, w, c = pixels.shape
    scale = max_size / max(w, h)
    nw, nh = max(1, round(w * scale)), max(1, round(h * scale))
    src = oiio.ImageBuf(np.ascontiguousarray(pixels))
    dst = ImageBufAlgo.resize(src, "blackman-harris", roi=oiio.ROI(0, nw, 0, nh, 0, 1, 0, c))
    if dst.has_error:
        raise TextureError(f"cannot downsample texture to {nw}x{nh} ({dst.geterror()})")
    return np.ascontiguousarray(dst.get_pixels(oiio.FLOAT).reshape(nh, nw, c))


def _wrap_metadata(spec: oiio.ImageSpec) -> tuple[str, str] | None:
    value = spec.getattribute("wrapmodes")
    if not isinstance(value, str) or not value:
        return None
    parts = [p.strip().lower() for p in value.split(",")]
    if len(parts) == 1:
        parts *= 2
    tokens = [_WRAP_TOKENS.get(p) for p in parts[:2]]
    if None in tokens:
        return None
    return tokens[0], tokens[1]


def _jpeg_cmyk_without_adobe_marker(head: bytes) -> bool:
    """True for a 4-component JPEG with no Adobe APP14 marker (samples stored uninverted)."""
    if head[:2] != b"\xff\xd8":
        return False
    i, adobe, components = 2, False, 0
    while i + 4 <= len(head) and head[i] == 0xFF:
        marker = head[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        length = int.from_bytes(head[i + 2:i + 4], "big")
        if marker == 0xEE and head[i + 4:i + 9] == b"Adobe":
            adobe = True
        elif 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            components = head[i + 9] if i + 9 < len(head) else 0
        elif marker == 0xDA:
            break
        i += 2 + length
    return components == 4 and not adobe


# --------------------------------------------------------------------------------------------
# Bytes and hashing


def _sha1_file(path: str) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha1").hexdigest()


def _file_head(path: str, size: int = 1 << 16) -> bytes:
    with open(path, "rb") as f:
        return f.read(size)


def _materialise(data: bytes, digest: str, extension: str, label: str) -> str:
    """Write ``data`` to the content-addressed cache (once) and return that path."""
    folder = texture_cache_dir()
    target = folder / f"{digest}.{extension.lower() or 'bin'}"
    if target.is_file() and target.stat().st_size == len(data):
        return str(target)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{digest}.", suffix=target.suffix, dir=folder)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            os.replace(tmp, target)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    except OSError as exc:
        raise TextureError(f"{label}: cannot write its decoded copy to the texture cache "
                           f"'{folder}' ({exc.strerror or exc})") from exc
    return str(target)


# --------------------------------------------------------------------------------------------
# Loading


_POOL: ThreadPoolExecutor | None = None


def _pool() -> ThreadPoolExecutor:
    # Two workers: one decodes bands, one hashes the file; the caller converts.
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=2, thread_name_prefix="hdfx-texture")
    return _POOL


def _load_one(request: TextureRequest, resolved: str, tile: int | None) -> TextureImage:
    start = time.perf_counter()
    label = f"texture {_describe(request)}"
    if tile is not None:
        label += f" tile {tile}"
    label += f" -> '{resolved}'"
    resolver = Ar.GetResolver()
    pool = _pool()
    hash_future: Future[str] | None = None
    head = b""
    if not Ar.IsPackageRelativePath(resolved) and os.path.isfile(resolved):
        decode_path = resolved
        try:
            head = _file_head(resolved)
        except OSError as exc:
            raise TextureError(f"{label}: cannot read file ({exc.strerror or exc})") from exc
        hash_future = pool.submit(_sha1_file, resolved)
    else:
        asset = resolver.OpenAsset(Ar.ResolvedPath(resolved))
        if asset is None:
            raise TextureError(f"{label}: the asset resolver cannot open it")
        data = asset.GetBuffer()
        if data is None:
            raise TextureError(f"{label}: the asset resolver returned no bytes")
        data = bytes(data)
        digest = hashlib.sha1(data).hexdigest()
        head = data[: 1 << 16]
        decode_path = _materialise(data, digest, resolver.GetExtension(resolved), label)

    reader = _Reader(decode_path, label)
    warnings: list[str] = []
    try:
        specs = reader.levels()
        spec0 = specs[0]
        channels = spec0.nchannels
        if channels < 1:
            raise reader.fail("image has no channels")
        if channels > 4:
            warnings.append(f"{label}: has {channels} channels "
                            f"({', '.join(spec0.channelnames)}); using the first 4")
            channels = 4
        if (reader.inp.format_name() == "jpeg" and channels == 3
                and spec0.getattribute("jpeg:ColorSpace") in ("CMYK", "YCbCrK")
                and _jpeg_cmyk_without_adobe_marker(head)):
            warnings.append(f"{label}: CMYK JPEG without an Adobe marker; OpenImageIO assumes "
                            f"inverted CMYK samples, so its colours are likely inverted")
        plan, decision = _plan(spec0, channels, request.source_color_space)
        first = 0
        if request.max_size is not None and len(specs) > 1:
            fitting = [i for i, s in enumerate(specs)
                       if max(s.full_width, s.full_height) <= request.max_size]
            first = fitting[0] if fitting else len(specs) - 1
        levels = [reader.read_level(i, specs[i], plan, pool) for i in range(first, len(specs))]
        wrap = _wrap_metadata(spec0)
    finally:
        reader.close()

    pixels = levels[0]
    sanitized = 0
    if plan.kind == "float":
        sanitized = _sanitize(pixels)
        for level in levels[1:]:
            _sanitize(level)
    if request.max_size is not None and max(pixels.shape[:2]) > request.max_size:
        pixels = _resize(pixels, int(request.max_size))
        levels = [pixels]
    mips = levels if len(specs) > 1 and len(levels) > 1 else None
    digest = hash_future.result() if hash_future is not None else digest
    for text in warnings:
        _log.warning("%s", text)
    return TextureImage(
        pixels=pixels,
        channels=channels,
        linear=plan.decodes_srgb or plan.kind == "float",
        source_color_space=decision,
        wrap_metadata=wrap,
        resolved_path=resolved,
        content_hash=digest,
        sanitized=sanitized,
        mip_levels=mips,
        load_ms=(time.perf_counter() - start) * 1000.0,
        warnings=warnings,
    )


def load(request: TextureRequest) -> TextureImage | dict[int, TextureImage]:
    """Resolve and decode ``request``; a dict keyed by UDIM tile when the path holds <UDIM>."""
    tiles = resolve(request)
    if UDIM_TOKEN in request.asset_path:
        return {int(tile): _load_one(request, path, tile) for tile, path in tiles
                if tile is not None}
    (_, path), = tiles
    return _load_one(request, path, None)


LoadFunction = Callable[[TextureRequest], "TextureImage | dict[int, TextureImage]"]
