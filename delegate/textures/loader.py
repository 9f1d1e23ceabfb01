"""CPU side of texture loading: a UsdUVTexture ``inputs:file`` asset path in, float pixels out.

What it does, in order:

1. **Resolve** (:func:`resolve`).  The authored path is anchored to the layer it was authored
   in (``TextureRequest.anchor``) and resolved through the USD asset resolver (``pxr.Ar``),
   so search paths, custom resolvers and package-relative paths all work.  Relative paths
   authored in a ``.usdz`` (anchor ``pkg.usdz`` or ``pkg.usdz[scene.usdc]``) anchor *inside*
   the package, giving ``pkg.usdz[textures/a.png]``, as Sdf does.  ``<UDIM>`` is replaced by
   every tile 1001..1100 (tile = 1001 + u + 10*v) and the tiles that resolve are kept.
   Callers whose stage uses a resolver context resolve inside
   ``Ar.ResolverContextBinder(stage.GetPathResolverContext())``.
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
   linear): exact 2x2 averages while the image is at least twice the target, then OIIO's
   ``ImageBufAlgo.resize`` with the non-negative Blackman-Harris filter for the rest, which
   cannot ring outside the input range (no negative radiance, no values above 1).

Scanline files are decoded in row bands on a worker thread while the main thread converts the
previous band (OIIO releases the GIL while decoding), and the file is hashed on a second
worker: a 2048x2048 8-bit RGBA PNG loads in 0.12-0.16 s on two cores, of which libpng
decoding alone takes ~0.12 s.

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
import io
import logging
import os
import posixpath
import tempfile
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import numpy as np
import OpenImageIO as oiio
from OpenImageIO import ImageBufAlgo
from pxr import Ar, Sdf

from ..errors import AssetFileError, HdfxError
from ..safe_io import check_regular_file

__all__ = [
    "TextureError",
    "TextureRequest",
    "TextureImage",
    "resolve",
    "load",
    "srgb_to_linear",
    "to_rgba",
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
_BAND_ROWS = 128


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


class _Anchor:
    """Anchors authored asset paths to one layer; the anchor is looked at once.

    Relative paths inside a package anchor inside it (``pkg.usdz[dir/scene.usdc]`` +
    ``tex/a.png`` -> ``pkg.usdz[dir/tex/a.png]``): the default resolver's
    ``CreateIdentifier`` does not know packages, Sdf does, so without an open layer to hand
    to ``Sdf.ComputeAssetPathRelativeToLayer`` this does what Sdf does.
    """

    def __init__(self, anchor: str | None) -> None:
        self.resolver = Ar.GetResolver()
        self.anchor = anchor if anchor and not anchor.startswith("anon:") else None
        self.layer = Sdf.Layer.Find(self.anchor) if self.anchor else None
        self.resolved = ""
        self.package: tuple[str, str] | None = None  # (package path, member dir inside it)
        if self.anchor and self.layer is None:
            self.resolved = str(self.resolver.Resolve(self.anchor)) or self.anchor
            if Ar.IsPackageRelativePath(self.resolved):
                package, inner = Ar.SplitPackageRelativePathInner(self.resolved)
                self.package = (package, posixpath.dirname(inner))
            elif _is_package_extension(self.resolver.GetExtension(self.resolved)):
                self.package = (self.resolved, "")  # its root layer sits at the package root

    def identifier(self, asset_path: str) -> str:
        if self.anchor is None:
            return self.resolver.CreateIdentifier(asset_path)
        if Ar.IsPackageRelativePath(asset_path):
            # "sub.usdz[a.png]" authored relatively: anchor the outer package path only.
            outer, inner = Ar.SplitPackageRelativePathOuter(asset_path)
            return Ar.JoinPackageRelativePath(self.identifier(outer), inner)
        if self.layer is not None:
            return Sdf.ComputeAssetPathRelativeToLayer(self.layer, asset_path)
        if self.package is not None and _is_relative(asset_path):
            package, member_dir = self.package
            member = posixpath.normpath(posixpath.join(member_dir, asset_path))
            return Ar.JoinPackageRelativePath(package, member)
        return self.resolver.CreateIdentifier(asset_path, Ar.ResolvedPath(self.resolved))


def _describe(request: TextureRequest) -> str:
    where = f" (authored in {request.anchor})" if request.anchor else ""
    return f"'{request.asset_path}'{where}"


def resolve(request: TextureRequest) -> list[tuple[int | None, str]]:
    """Resolve ``request.asset_path`` through Ar: ``[(udim_tile or None, resolved path)]``.

    A ``<UDIM>`` path yields every tile 1001..1100 that resolves, in tile order.  Raises
    :class:`TextureError` when nothing resolves (missing file, no tiles).
    """
    anchor = _Anchor(request.anchor)
    resolver = anchor.resolver
    path = request.asset_path
    if UDIM_TOKEN in path:
        found: list[tuple[int | None, str]] = []
        for tile in UDIM_TILES:
            resolved = str(resolver.Resolve(anchor.identifier(path.replace(UDIM_TOKEN,
                                                                           str(tile)))))
            if resolved:
                found.append((tile, resolved))
        if not found:
            example = anchor.identifier(path.replace(UDIM_TOKEN, "1001"))
            raise TextureError(f"texture {_describe(request)}: no UDIM tile 1001-1100 resolves "
                               f"(looked for e.g. '{example}')")
        return found
    ident = anchor.identifier(path)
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

    # "u8", "u16", "float" (half/float/double) or "int" (other integer types, which OIIO
    # normalises to float: [0, 1] unsigned, [-1, 1] signed)
    kind: str
    channels: int
    channel_kinds: tuple[str, ...]  # per channel: "raw" or "sRGB"

    @property
    def read_format(self) -> str:
        return {"u8": "uint8", "u16": "uint16"}.get(self.kind, "float")

    @property
    def is_float(self) -> bool:
        return self.kind == "float"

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
    elif base in (oiio.HALF, oiio.FLOAT, oiio.DOUBLE):
        kind = "float"
    else:
        kind = "int"
    if color_space == "auto":
        decision = "sRGB" if kind == "u8" and channels in (3, 4) else "raw"
    else:
        decision = color_space
    alpha = _alpha_index(spec, channels)
    kinds = tuple("raw" if decision == "raw" or c == alpha else "sRGB" for c in range(channels))
    return _Plan(kind, channels, kinds), decision


def _convert_u8(src: np.ndarray, dst: np.ndarray, kinds: tuple[str, ...]) -> None:
    """uint8 (h, w, c) -> float32 ``dst`` (h, w, c).

    One paired-table gather over whole rows in the majority channel kind (two samples per
    lookup), then the odd channels out (alpha under sRGB) are redone on their own: a strided
    paired gather per channel pair costs twice as much as this.
    """
    h, w, c = src.shape
    main = max(set(kinds), key=kinds.count)
    if (w * c) % 2 == 0:
        np.take(_lut8_pair(main, main), src.reshape(h, w * c).view(np.uint16),
                out=dst.reshape(h, w * c).view(np.uint64), mode="clip")
    else:
        np.take(_lut8(main), src, out=dst, mode="clip")
    for ch, kind in enumerate(kinds):
        if kind == main:
            continue
        if kind == "raw":  # exact float32 v/255, the same values as _lut8("raw")
            np.divide(src[:, :, ch], np.float32(255.0), out=dst[:, :, ch], dtype=np.float32)
        else:
            np.take(_lut8(kind), src[:, :, ch], out=dst[:, :, ch], mode="clip")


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


HALF_MAX = 65504.0


def to_half(pixels: np.ndarray) -> tuple[np.ndarray, int]:
    """float16 texels for the upload and the count of texels outside the half-float range
    (clipped to +-65504 rather than becoming Inf on the GPU)."""
    px = np.asarray(pixels, np.float32)
    over = np.abs(px) > HALF_MAX
    count = int(np.count_nonzero(over.reshape(-1, px.shape[-1]).any(axis=-1))) if over.any() \
        else 0
    if count:
        px = np.clip(px, -HALF_MAX, HALF_MAX)
    return px.astype(np.float16), count


def to_rgba(pixels: np.ndarray) -> np.ndarray:
    """(H, W, C) texels as RGBA by the UsdUVTexture channel rules: grey -> rgb, alpha 1."""
    px = np.ascontiguousarray(pixels, np.float32)
    h, w, c = px.shape
    rgba = np.empty((h, w, 4), np.float32)
    if c == 1:            # grey: rgb = value, a = 1
        rgba[..., :3], rgba[..., 3] = px[..., :1], 1.0
    elif c == 2:          # grey + alpha
        rgba[..., :3], rgba[..., 3] = px[..., :1], px[..., 1]
    elif c == 3:
        rgba[..., :3], rgba[..., 3] = px, 1.0
    else:
        rgba[:] = px[..., :4]
    return rgba


def _sanitize(pixels: np.ndarray) -> int:
    """Replace NaN/Inf with 0 in place; return the number of texels that held any."""
    # A float64 sum of float32 values cannot overflow, so it is finite iff every value is.
    with np.errstate(invalid="ignore"):  # inf + -inf in the sum is expected here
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
        """Dimensions of every MIP level of subimage 0 (one entry for unmipped files)."""
        specs: list[oiio.ImageSpec] = []
        while True:
            dims = self.inp.spec_dimensions(0, len(specs))
            if dims.width <= 0 or dims.height <= 0:
                break
            specs.append(dims)
        self.inp.geterror()  # probing past the last level may leave a message behind
        if not specs:
            raise self.fail("no image in file")
        return specs

    def read_level(self, level: int, spec: oiio.ImageSpec, plan: _Plan) -> np.ndarray:
        """Decode one MIP level into (H, W, C) float32, bottom row first, display window."""
        full = (spec.full_x, spec.full_y, spec.full_width, spec.full_height)
        windowed = full != (spec.x, spec.y, spec.width, spec.height)
        out = np.empty((spec.height, spec.width, plan.channels), dtype=np.float32)
        if level == 0 and spec.tile_width == 0 and not windowed:
            self._read_bands(spec, plan, out)
        else:
            data = self.inp.read_image(0, level, 0, plan.channels, plan.read_format)
            if data is None or self.inp.has_error:
                raise self.fail("corrupt or truncated image data")
            _convert(np.asarray(data).reshape(out.shape), out, plan)
        if windowed:
            out = _place_in_display_window(out, spec)
        return out

    def read_reduced(self, spec: oiio.ImageSpec, plan: _Plan,
                     factor: int) -> tuple[np.ndarray, int]:
        """Decode level 0 straight to 1/``factor`` of its size: bands of rows (scanlines, or
        rows of tiles) are decoded, converted and box-averaged over ``factor`` x ``factor``
        blocks (exactly the 2x2 halvings ``_resize`` would do, ``factor`` = 2**k) before the
        next band is read, so a 16k^2 file never exists in memory at full size. Returns
        (pixels bottom row first, texels that held NaN/Inf and were zeroed)."""
        h, w, c = spec.height, spec.width, plan.channels
        out = np.empty((h // factor, w // factor, c), dtype=np.float32)
        step = max(factor, spec.tile_height or 1)
        rows = step * max(1, 128 // step)
        rows -= rows % factor
        band = np.empty((rows, w, c), dtype=np.float32)
        bad = 0
        for y0 in range(0, h, rows):
            y1 = min(y0 + rows, h)
            if spec.tile_width:
                data = self.inp.read_tiles(0, 0, spec.x, spec.x + w, spec.y + y0, spec.y + y1,
                                           spec.z, spec.z + max(spec.depth, 1), 0, c,
                                           plan.read_format)
            else:
                data = self.inp.read_scanlines(0, 0, spec.y + y0, spec.y + y1, 0, 0, c,
                                               plan.read_format)
            if data is None or self.inp.has_error:
                raise self.fail("corrupt or truncated image data")
            part = band[: y1 - y0]
            _convert(np.asarray(data).reshape(y1 - y0, w, c), part, plan)
            if plan.is_float:
                bad += _sanitize(part)
            n = (y1 - y0) // factor
            out[(h - y1) // factor: (h - y0) // factor] = part.reshape(
                n, factor, w // factor, factor, c).mean(axis=(1, 3), dtype=np.float32)
        return out, bad

    def _read_bands(self, spec: oiio.ImageSpec, plan: _Plan, out: np.ndarray) -> None:
        """Decode row bands on a worker while this thread converts the previous band.

        OIIO releases the GIL while it decodes.  The ImageInput is only touched by the
        worker while a band is pending (its methods take a lock, so a call from here would
        serialise the pipeline).
        """
        height, pool = spec.height, _pool()

        def read(y0: int) -> tuple[np.ndarray | None, str]:
            y1 = min(y0 + _BAND_ROWS, height)
            data = self.inp.read_scanlines(0, 0, spec.y + y0, spec.y + y1, 0, 0, plan.channels,
                                           plan.read_format)
            # OIIO keeps error messages per thread: collect them on the thread that read.
            error = _oiio_message(self.inp) if data is None or self.inp.has_error else ""
            return data, error

        pending: Future | None = pool.submit(read, 0)
        try:
            for y0 in range(0, height, _BAND_ROWS):
                y1 = min(y0 + _BAND_ROWS, height)
                data, error = pending.result()
                pending = pool.submit(read, y1) if not error and y1 < height else None
                if error:
                    raise TextureError(f"{self.label}: corrupt or truncated image data ({error})")
                band = np.asarray(data).reshape(y1 - y0, spec.width, plan.channels)
                _convert(band, out[height - y1: height - y0], plan)
        finally:
            if pending is not None:
                wait([pending])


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


def _halve(pixels: np.ndarray) -> np.ndarray:
    """Exact 2x2 area average of an (even H, even W, C) array."""
    h, w, c = pixels.shape
    rows = pixels.reshape(h // 2, 2, w * c)
    pairs = (rows[:, 0] + rows[:, 1]).reshape(h // 2, w // 2, 2, c)
    out = pairs[:, :, 0] + pairs[:, :, 1]
    out *= np.float32(0.25)
    return out


def _stream_factor(specs: list, max_size: int | None) -> int:
    """The power of two by which a file without MIP levels can be reduced while it is
    read: the 2x2 halvings ``_resize`` would make of the full image (1: read it whole)."""
    if max_size is None or len(specs) != 1:
        return 1
    spec = specs[0]
    if (spec.full_x, spec.full_y, spec.full_width, spec.full_height) != (
            spec.x, spec.y, spec.width, spec.height) or spec.depth > 1:
        return 1
    h, w = spec.height, spec.width
    scale = max_size / max(w, h)
    nw, nh = max(1, round(w * scale)), max(1, round(h * scale))
    factor = 1
    while h % 2 == 0 and w % 2 == 0 and h // 2 >= nh and w // 2 >= nw:
        h, w, factor = h // 2, w // 2, factor * 2
    if spec.tile_width and (spec.tile_height % factor and factor % spec.tile_height):
        return 1
    return factor


def _resize(pixels: np.ndarray, max_size: int) -> np.ndarray:
    """Downsample so the largest side is ``max_size``, in the (linear) float data.

    While the image is at least twice the target it is halved by exact 2x2 averages (the
    box filter of a MIP chain, ~10x faster than a wide 2D kernel); the remaining factor, if
    any, goes through ``ImageBufAlgo.resize`` with Blackman-Harris at its default width
    (sharp, like Lanczos, but with non-negative weights, so no result leaves the per-channel
    range of its inputs; content near the source Nyquist rate aliases by up to ~17% of its
    amplitude at a 0.6x reduction, the price of that sharpness).
    """
    h, w, c = pixels.shape
    scale = max_size / max(w, h)
    nw, nh = max(1, round(w * scale)), max(1, round(h * scale))
    while h % 2 == 0 and w % 2 == 0 and h // 2 >= nh and w // 2 >= nw:
        pixels = _halve(pixels)
        h, w = h // 2, w // 2
    if (h, w) == (nh, nw):
        return np.ascontiguousarray(pixels)
    pixels = np.ascontiguousarray(pixels)
    src = oiio.ImageBuf(pixels)
    dst = ImageBufAlgo.resize(src, "blackman-harris", roi=oiio.ROI(0, nw, 0, nh, 0, 1, 0, c))
    if dst.has_error:
        raise TextureError(f"cannot downsample texture to {nw}x{nh} ({dst.geterror()})")
    out = np.ascontiguousarray(dst.get_pixels(oiio.FLOAT).reshape(nh, nw, c))
    # The weights are non-negative but their float sum is not exactly 1: clip the last ulp.
    lo, hi = pixels.min(axis=(0, 1)), pixels.max(axis=(0, 1))
    np.clip(out, lo, hi, out=out)
    return out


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


def _jpeg_has_adobe_marker(stream: BinaryIO) -> bool:
    """Whether a JPEG carries an Adobe APP14 marker before its first scan.

    Reads only the segment headers (and skips over payloads such as ICC profiles).
    """
    if stream.read(2) != b"\xff\xd8":
        return False
    while True:
        head = stream.read(4)
        if len(head) < 4 or head[0] != 0xFF:
            return False
        if head[1] == 0xFF:  # a fill byte before the marker
            stream.seek(-3, io.SEEK_CUR)
            continue
        marker, length = head[1], int.from_bytes(head[2:4], "big")
        if marker == 0xDA or length < 2:  # start of scan: no more header segments
            return False
        if marker == 0xEE:
            if stream.read(5) == b"Adobe":
                return True
            stream.seek(length - 7, io.SEEK_CUR)
        else:
            stream.seek(length - 2, io.SEEK_CUR)


# --------------------------------------------------------------------------------------------
# Bytes and hashing


def _sha1_file(path: str) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha1").hexdigest()


def _has_adobe_marker(path: str) -> bool:
    with open(path, "rb") as f:
        return _jpeg_has_adobe_marker(f)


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
_POOL_LOCK = threading.Lock()


def _pool() -> ThreadPoolExecutor:
    # Two workers: one decodes bands, one hashes the file; the caller converts.  Workers never
    # wait on other jobs, so concurrent loads sharing them cannot deadlock.
    global _POOL
    with _POOL_LOCK:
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
    hash_future: Future[str] | None = None
    digest = ""
    if not Ar.IsPackageRelativePath(resolved) and os.path.lexists(resolved):
        try:        # a FIFO, device or folder is never opened: it could block the render
            check_regular_file(resolved, "file")
        except AssetFileError as exc:
            raise TextureError(f"{label}: {exc}") from None
    if not Ar.IsPackageRelativePath(resolved) and os.path.isfile(resolved):
        decode_path = resolved
        hash_future = _pool().submit(_sha1_file, resolved)
    else:
        asset = resolver.OpenAsset(Ar.ResolvedPath(resolved))
        if asset is None:
            raise TextureError(f"{label}: the asset resolver cannot open it")
        data = asset.GetBuffer()
        if data is None:
            raise TextureError(f"{label}: the asset resolver returned no bytes")
        data = bytes(data)
        digest = hashlib.sha1(data).hexdigest()
        decode_path = _materialise(data, digest, resolver.GetExtension(resolved), label)

    reader = _Reader(decode_path, label)
    warnings: list[str] = []
    try:
        specs = reader.levels()
        spec0 = reader.inp.spec(0, 0)  # with metadata, unlike the level dimensions
        wrap = _wrap_metadata(spec0)
        channels = spec0.nchannels
        if channels < 1:
            raise reader.fail("image has no channels")
        if channels > 4:
            warnings.append(f"{label}: has {channels} channels "
                            f"({', '.join(spec0.channelnames)}); using the first 4")
            channels = 4
        if (reader.inp.format_name() == "jpeg"
                and spec0.getattribute("jpeg:ColorSpace") == "CMYK"  # YCCK implies Adobe
                and not _has_adobe_marker(decode_path)):
            warnings.append(f"{label}: CMYK JPEG without an Adobe marker; OpenImageIO assumes "
                            f"inverted CMYK samples, so its colours are likely inverted")
        plan, decision = _plan(spec0, channels, request.source_color_space)
        first = 0
        if request.max_size is not None and len(specs) > 1:
            fitting = [i for i, s in enumerate(specs)
                       if max(s.full_width, s.full_height) <= request.max_size]
            first = fitting[0] if fitting else len(specs) - 1
        factor = _stream_factor(specs, request.max_size)
        streamed = 0
        if factor > 1:      # decode at the used size: never the whole image
            reduced, streamed = reader.read_reduced(specs[0], plan, factor)
            levels = [reduced]
        else:
            levels = [reader.read_level(i, specs[i], plan) for i in range(first, len(specs))]
    finally:
        reader.close()

    pixels = levels[0]
    sanitized = streamed
    if plan.is_float:  # integer samples cannot hold NaN or Inf
        sanitized += _sanitize(pixels)
        for level in levels[1:]:
            _sanitize(level)
    if request.max_size is not None and max(pixels.shape[:2]) > request.max_size:
        pixels = _resize(pixels, int(request.max_size))
        levels = [pixels]
    mips = levels if len(specs) > 1 and len(levels) > 1 else None
    if hash_future is not None:
        try:
            digest = hash_future.result()
        except OSError as exc:
            raise TextureError(f"{label}: cannot read file ({exc.strerror or exc})") from exc
    for text in warnings:
        _log.warning("%s", text)
    return TextureImage(
        pixels=pixels,
        channels=channels,
        linear=plan.decodes_srgb or plan.is_float,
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

