"""Write rendered images to files through OpenImageIO, atomically.

Formats (chosen by the file extension, case-insensitive):

* ``.exr`` — scene-referred: pixels are written as given (linear Rec.709,
  premultiplied alpha).  Default pixel type ``half`` for ``kind="color"``,
  ``float`` for ``kind="data"`` (depth, normal, primId ...).  ``zip``
  compression.  Colour EXRs carry the Rec.709/D65 ``chromaticities``.
* ``.png``, ``.tif``/``.tiff`` — display-referred: pixels must already be
  display-encoded in [0, 1] with STRAIGHT (unassociated) alpha —
  :meth:`hdfx.output.color.ColorCorrection.apply` divides colour by alpha
  before encoding; this module never divides.  Values are clipped to [0, 1]
  and quantised with round-half-up (0.5 -> 128); default ``uint8``,
  ``pixel_type="uint16"`` for 16 bits (TIFF also takes ``half``/``float``).
  The files are tagged ``oiio:UnassociatedAlpha`` so OIIO stores the values
  as given (PNG alpha is straight by definition; TIFF gets ExtraSamples =
  unassociated).
* ``.jpg``/``.jpeg`` — display-referred, ``uint8`` only, quality 95; the
  alpha channel is dropped.

Channel names (override with ``channel_names=``): 4 channels ``R,G,B,A``;
3 channels ``R,G,B`` (also for normals, which each go to their own file, so
every viewer shows them directly); 2 channels ``Y,A``; 1 channel ``Y`` for
colour and ``Z`` for data (the OpenEXR depth name).  :func:`aov_channel_names`
gives the conventional names per AOV (``depth`` -> ``Z``, ``primId`` ->
``primId``).  primId is stored as 32-bit float, which is exact for ids up to
2**24 and keeps the -1 background; OIIO's EXR writer normalises uint32 data,
so integer EXR channels are not offered.

Rows: row 0 of the array is the TOP of the image (the renderer has already
flipped OpenGL's bottom-up rows); arrays are written as they are.

Metadata (``metadata=`` dict) becomes file attributes:

* ``worldToCamera``, ``worldToNDC`` (and any 4x4 array-like or
  ``Gf.Matrix4d`` value): 4x4 float matrices, OIIO type ``matrix``, written
  row-major in the row-vector convention shared by Gf and Imath/OpenEXR;
* ``frame`` -> ``hdfx:frame`` (float), ``camera`` -> ``hdfx:camera``
  (prim path), ``renderer`` -> ``hdfx:renderer``; other keys are written under
  their own names;
* ``str``, ``int``, ``float`` and ``bool`` (as int) values, and flat sequences
  of numbers (``float[n]``); ``None`` values are skipped; anything else is a
  ``TypeError``.  PNG keeps only text chunks, so numbers and matrices are
  written there as text (``hdfx:frame`` = ``"101.5"``, a matrix as 16
  numbers); TIFF and JPEG keep only standard tags, so all entries go into one
  ``ImageDescription`` = ``"hdfx:frame=101.5; hdfx:camera=/cam; ..."`` (unless
  an ``ImageDescription`` entry is given) and ``renderer`` also becomes
  ``Software``.

Atomic and verified: the image goes to ``.<stem>.tmp-<pid><ext>`` in the
destination folder (e.g. ``.shot.0101.tmp-1234.exr``, the extension last so
OIIO picks the format; ``.<stem>.tmp-<pid>.<n><ext>`` when that name is taken,
e.g. by a process with the same PID in another PID namespace).  The temporary
is *claimed*: created with ``O_EXCL`` and held under an exclusive ``flock``
until it has been renamed, so :func:`remove_stale_temporaries` can tell a
live writer's file (locked, in any PID namespace, on any host sharing the
lock) from a dead one's (unlocked) without looking at PIDs.  After OIIO
closes the file it is fsync'ed and *verified* (:func:`verify_image`: the
file is not empty, its header reads back with the size and channels written,
and its pixels decode to the end, which catches a truncated file that a
full disk left behind) and only then ``os.replace``'d onto the final name.
On any failure the temporary file is removed and :class:`OutputError` names
the frame (from ``metadata["frame"]``), the path and the cause.  Missing
parent folders are created first.

This module writes files only: it must not colour-transform, flip or
unpremultiply pixels, and must not decide file names (see ``paths.py``).
"""

from __future__ import annotations

import errno
import fcntl
import json
import math
import os
import re
import stat
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import OpenImageIO as oiio

from ..errors import OutputError

__all__ = [
    "write_image",
    "write_json",
    "check_output_writable",
    "check_run_outputs",
    "verify_image",
    "expected_channels",
    "frame_files_done",
    "claim_temp",
    "remove_stale_temporaries",
    "quantise",
    "aov_channel_names",
    "default_channel_names",
    "temp_path_for",
    "image_format",
    "ImageFormat",
    "SUPPORTED_EXTENSIONS",
]

Kind = Literal["color", "data"]
PixelType = Literal["half", "float", "uint8", "uint16"]

# Rec.709 primaries and D65 white: red xy, green xy, blue xy, white xy.
_REC709_CHROMATICITIES = (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290)

_METADATA_RENAMES = {
    "frame": "hdfx:frame",
    "camera": "hdfx:camera",
    "renderer": "hdfx:renderer",
}
_MATRIX_KEYS = {"worldtocamera", "worldtondc"}


@dataclass(frozen=True)
class ImageFormat:
    """What hdfx writes for one file extension."""

    name: str  # OIIO format name
    scene_referred: bool  # True: linear data as given; False: display-encoded [0,1]
    pixel_types: tuple[str, ...]  # allowed pixel types; the first is the default
    data_pixel_type: str  # default for kind="data"
    keeps_alpha: bool
    metadata_style: str  # "typed": EXR attributes; "text": PNG text; "description": one ImageDescription


_EXR = ImageFormat("openexr", True, ("half", "float"), "float", True, "typed")
_PNG = ImageFormat("png", False, ("uint8", "uint16"), "uint8", True, "text")
_TIFF = ImageFormat("tiff", False, ("uint8", "uint16", "half", "float"), "uint8", True, "description")
_JPEG = ImageFormat("jpeg", False, ("uint8",), "uint8", False, "description")

_FORMATS: dict[str, ImageFormat] = {
    ".exr": _EXR,
    ".png": _PNG,
    ".tif": _TIFF,
    ".tiff": _TIFF,
    ".jpg": _JPEG,
    ".jpeg": _JPEG,
}

#: File extensions :func:`write_image` accepts.
SUPPORTED_EXTENSIONS: tuple[str, ...] = tuple(_FORMATS)

_AOV_CHANNELS: dict[str, tuple[str, ...]] = {
    "color": ("R", "G", "B", "A"),
    "depth": ("Z",),
    "normal": ("R", "G", "B"),
    "Neye": ("R", "G", "B"),
    "primId": ("primId",),
    "instanceId": ("instanceId",),
    "elementId": ("elementId",),
}


def image_format(path: str) -> ImageFormat:
    """The :class:`ImageFormat` for ``path``'s extension, or :class:`OutputError`."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    fmt = _FORMATS.get(ext)
    if fmt is None:
        shown = f"'{ext}'" if ext else "no extension"
        raise OutputError(
            f"cannot write {path}: unsupported image format ({shown}); "
            f"use one of {', '.join(SUPPORTED_EXTENSIONS)}"
        )
    return fmt


def default_channel_names(nchannels: int, kind: Kind = "color") -> tuple[str, ...]:
    """Channel names used when none are given (see the module docstring)."""
    if nchannels == 1:
        return ("Y",) if kind == "color" else ("Z",)
    if nchannels == 2:
        return ("Y", "A")
    if nchannels == 3:
        return ("R", "G", "B")
    if nchannels == 4:
        return ("R", "G", "B", "A")
    return tuple(f"c{i}" for i in range(nchannels))


def aov_channel_names(aov_name: str, nchannels: int) -> tuple[str, ...]:
    """Conventional channel names for AOV ``aov_name`` with ``nchannels`` channels.

    ``color`` -> R,G,B(,A); ``depth`` -> Z; ``normal`` -> R,G,B; id AOVs take
    their own name (``primId``); other 1-channel AOVs take their name, others
    the defaults of :func:`default_channel_names` for data.
    """
    names = _AOV_CHANNELS.get(aov_name)
    if names is not None and len(names) >= nchannels:
        return names[:nchannels]
    if nchannels == 1:
        return (aov_name,)
    return default_channel_names(nchannels, "data")


def temp_path_for(path: str) -> str:
    """The temporary name used while writing ``path``: ``.<stem>.tmp-<pid><ext>``."""
    folder, name = os.path.split(os.fspath(path))
    stem, ext = os.path.splitext(name)
    return os.path.join(folder, f".{stem}.tmp-{os.getpid()}{ext}")


#: Names of hdfx temporaries: ``.<name>.tmp-<pid>[.<n>][<ext>]`` (and the probe files).
TEMP_NAME_RE = re.compile(r"^\..+\.tmp-\d+")


def claim_temp(path: str) -> tuple[str, int]:
    """Create and lock a fresh temporary for ``path``: ``(temp_path, fd)``.

    The file is created with ``O_EXCL`` (never another process's file) and held under an
    exclusive ``flock`` on ``fd`` until the caller closes it (after the rename).  When the
    lock is taken the name is checked to still be that file: a cleaner that removed it in
    between makes us try again.  ``OSError`` when the folder cannot take a file."""
    base = temp_path_for(path)
    stem, ext = os.path.splitext(base)
    for n in range(64):
        candidate = base if n == 0 else f"{stem}.{n}{ext}"
        try:
            fd = os.open(candidate, os.O_RDWR | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o644)
        except FileExistsError:
            continue            # another writer's (or a stale) file: never touched here
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            if os.stat(candidate).st_ino == os.fstat(fd).st_ino:
                return candidate, fd
        except OSError:
            pass
        os.close(fd)            # removed by a cleaner before we locked it: next name
    raise OSError(errno.EEXIST, f"no free temporary name beside {path}")


def _release_temp(fd: int | None) -> None:
    if fd is not None:
        try:
            os.close(fd)        # drops the flock
        except OSError:
            pass


def remove_stale_temporaries(folder: str) -> int:
    """Delete hdfx temporaries in ``folder`` that no live process holds; the count.

    A temporary is stale when its ``flock`` can be taken: a live writer holds it from
    creation to rename, whatever its PID namespace.  Only regular files matching
    :data:`TEMP_NAME_RE` are considered (opened without following links and without
    blocking, so a FIFO of that name is left alone)."""
    removed = 0
    try:
        entries = os.listdir(folder or ".")
    except OSError:
        return 0
    for name in entries:
        if not TEMP_NAME_RE.match(name):
            continue
        full = os.path.join(folder, name)
        try:
            fd = os.open(full, os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW | os.O_CLOEXEC)
        except OSError:
            continue
        try:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode):
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                continue        # held: a live writer's file
            try:
                if os.lstat(full).st_ino == st.st_ino:
                    os.unlink(full)
                    removed += 1
            except OSError:
                pass
        finally:
            os.close(fd)
    return removed


def _make_parent(path: str) -> None:
    folder = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as exc:
        raise OutputError(
            f"cannot write {path}: cannot create folder {folder}: {exc.strerror or exc}"
        ) from None
    if not os.path.isdir(folder):
        raise OutputError(f"cannot write {path}: {folder} is not a folder")


def _remove_quietly(path: str) -> None:
    try:
        os.remove(path)
    except FileNotFoundError:
        pass
    except OSError:
        pass


def _fsync_folder(folder: str) -> None:
    try:
        fd = os.open(folder or ".", os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # not every file system can fsync a folder
    finally:
        os.close(fd)


def check_output_writable(path: str) -> None:
    """Up-front check that ``path`` can be written; raises :class:`OutputError`.

    Checks that the format is supported, creates missing parent folders, and
    creates and removes a probe file (the same temporary name a write uses)
    in the destination folder.  ``path`` must be a concrete path (no ``#``).
    """
    path = os.fspath(path)
    image_format(path)
    if os.path.isdir(path):
        raise OutputError(f"cannot write {path}: it is a folder")
    _make_parent(path)
    probe = temp_path_for(path) + ".probe"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        os.close(fd)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    finally:
        _remove_quietly(probe)


#: AOVs that hold data (distances, directions, ids), not display colour.
DATA_AOVS = ("depth", "normal", "primId", "Neye", "instanceId", "elementId")


def check_run_outputs(color_paths: Sequence[str], aovs: Sequence[str] = ("color",),
                      stats: str | None = None) -> None:
    """Before the first frame of a run: every file it will write can be written.

    Every distinct folder of the frames' files (colour and AOVs) is created and probed
    (:func:`check_output_writable`); a data AOV (depth, normal, primId) into a format that
    stores 8-bit display values is refused (it would be clipped to [0, 1] and quantised);
    the ``--stats`` path must be a file that can be created. Raises :class:`OutputError`
    naming the path or the flag."""
    from .paths import aov_path

    if not color_paths:
        return
    first = os.fspath(color_paths[0])
    for aov in aovs:
        if aov in DATA_AOVS:
            fmt = image_format(aov_path(first, aov))
            if not fmt.scene_referred:
                raise OutputError(
                    f"--aov {aov}: {os.path.splitext(first)[1] or 'this'} files hold 8-bit "
                    f"display values, and {aov} is data (it would be clipped to 0..1 and "
                    f"quantised); write the frames as .exr")
    seen: set[str] = set()
    for path in color_paths:
        folder = os.path.dirname(os.path.abspath(os.fspath(path)))
        if folder in seen:
            continue
        seen.add(folder)
        for aov in aovs:
            check_output_writable(aov_path(os.fspath(path), aov))
    if stats is not None:
        check_file_path(stats)


def check_file_path(stats: str, flag: str = "--stats") -> None:
    """The path given to ``flag`` (``--stats``, ``--movie``, ``--contactSheet``) is a file
    that can be created; :class:`OutputError` naming the flag if not."""
    stats = os.fspath(stats)
    if os.path.isdir(stats):
        raise OutputError(f"{flag} {stats}: it is a folder")
    try:
        _make_parent(stats)
    except OutputError as exc:
        raise OutputError(f"{flag} {exc}") from None
    try:
        temp, fd = claim_temp(stats)
    except OSError as exc:
        raise OutputError(f"{flag} {stats}: cannot write: {exc.strerror or exc}") from None
    _remove_quietly(temp)
    _release_temp(fd)


def _matrix_values(name: str, value: Any) -> tuple[float, ...] | None:
    """16 row-major floats when ``value`` is a 4x4 matrix, else None."""
    if isinstance(value, (str, bytes, int, float, bool)):
        return None
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if array.shape == (4, 4) or (array.shape == (16,) and name.lower() in _MATRIX_KEYS):
        return tuple(float(v) for v in array.reshape(16))
    if name.lower() in _MATRIX_KEYS:
        raise TypeError(f"metadata {name!r} must be a 4x4 matrix, got shape {array.shape}")
    return None


def _format_number(value: float) -> str:
    return repr(float(value)) if not float(value).is_integer() else str(int(value))


def _set_attribute(spec: oiio.ImageSpec, key: str, value: Any, text_only: bool) -> None:
    name = _METADATA_RENAMES.get(key, key)
    if value is None:
        return
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, str):
        spec.attribute(name, value)
        return
    if isinstance(value, bool):
        value = int(value)
    if isinstance(value, int):
        if name == "hdfx:frame":
            value = float(value)
        elif not -(2**31) <= value < 2**31:
            spec.attribute(name, str(value))
            return
    if isinstance(value, (int, float)):
        if text_only:
            spec.attribute(name, _format_number(value))
        elif isinstance(value, int):
            spec.attribute(name, int(value))
        else:
            spec.attribute(name, float(value))
        return
    matrix = _matrix_values(name, value)
    if matrix is not None:
        if text_only:
            spec.attribute(name, " ".join(_format_number(v) for v in matrix))
        else:
            spec.attribute(name, oiio.TypeDesc("matrix"), matrix)
        return
    if isinstance(value, Sequence) and not isinstance(value, (bytes, bytearray)):
        try:
            floats = tuple(float(v) for v in value)
        except (TypeError, ValueError):
            floats = None
        if floats:
            if text_only:
                spec.attribute(name, " ".join(_format_number(v) for v in floats))
            else:
                spec.attribute(name, oiio.TypeDesc(f"float[{len(floats)}]"), floats)
            return
    raise TypeError(f"metadata {key!r}: cannot store a {type(value).__name__} as an image attribute")


def _set_metadata(spec: oiio.ImageSpec, metadata: Mapping[str, Any], style: str) -> None:
    if style != "description":
        for key, value in metadata.items():
            _set_attribute(spec, str(key), value, style == "text")
        return
    # TIFF and JPEG keep only standard tags: one "key=value; ..." description.
    scratch = oiio.ImageSpec()
    for key, value in metadata.items():
        _set_attribute(scratch, str(key), value, True)  # validates and renders as text
    entries = [(a.name, str(a.value)) for a in scratch.extra_attribs]
    given = dict(entries)
    if "ImageDescription" in given:
        spec.attribute("ImageDescription", given["ImageDescription"])
    elif entries:
        spec.attribute("ImageDescription", "; ".join(f"{k}={v}" for k, v in entries))
    if "hdfx:renderer" in given:
        spec.attribute("Software", given["hdfx:renderer"])


def _quantise(pixels: np.ndarray, pixel_type: str) -> np.ndarray:
    top = 255.0 if pixel_type == "uint8" else 65535.0
    dtype = np.uint8 if pixel_type == "uint8" else np.uint16
    values = np.nan_to_num(pixels.astype(np.float64), nan=0.0, posinf=1.0, neginf=0.0)
    values = np.clip(values, 0.0, 1.0)
    return np.floor(values * top + 0.5).astype(dtype)


def expected_channels(path: str, aov: str = "color") -> int:
    """How many channels hdfx writes for AOV ``aov`` into ``path``'s format."""
    n = {"color": 4, "depth": 1, "normal": 3, "primId": 1}.get(aov, 1)
    if aov == "color" and not image_format(path).keeps_alpha:
        n = 3
    return n


def verify_image(path: str, width: int | None = None, height: int | None = None,
                 nchannels: int | None = None, *, pixels: bool = True) -> str | None:
    """Why the image file at ``path`` is not a complete image, or None when it is.

    Checks that it is a non-empty regular file, that OIIO reads its header (with the
    given size and channel count, where given) and, with ``pixels``, that every pixel
    decodes (a file cut short by a full disk fails here even when its header is whole)."""
    try:
        st = os.stat(path)
    except OSError as exc:
        return exc.strerror or str(exc)
    if not stat.S_ISREG(st.st_mode):
        return "not a regular file"
    if st.st_size == 0:
        return "the file is empty"
    inp = oiio.ImageInput.open(path)
    if inp is None:
        return f"its header does not read back ({_oiio_message(oiio.geterror())})"
    try:
        spec = inp.spec()
        if width is not None and height is not None and (spec.width, spec.height) != (
                width, height):
            return f"it is {spec.width}x{spec.height}, expected {width}x{height}"
        if nchannels is not None and spec.nchannels != nchannels:
            return f"it has {spec.nchannels} channels, expected {nchannels}"
        if pixels:
            data = inp.read_image(0, 0, 0, spec.nchannels, oiio.UNKNOWN)
            if data is None or inp.has_error:
                return f"its pixels do not read back ({_oiio_message(inp.geterror())})"
    finally:
        inp.close()
    return None


def _oiio_message(text: str) -> str:
    text = " ".join((text or "").split())
    return text[:200] or "unreadable"


def frame_files_done(files: Mapping[str, str], width: int | None = None,
                     height: int | None = None) -> bool:
    """``--skip-existing``: whether frame files ``{aov: path}`` are all complete images.

    Each must verify (:func:`verify_image`: readable header, the channels hdfx writes for
    that AOV, all pixels decodable, ``width``x``height`` where given) and all must have
    one size.  A missing, empty, truncated or foreign file makes the frame render again."""
    sizes = set()
    for aov, path in files.items():
        try:
            channels = expected_channels(path, aov)
        except OutputError:
            return False
        if verify_image(path, width, height, channels) is not None:
            return False
        inp = oiio.ImageInput.open(path)
        if inp is None:
            return False
        sizes.add((inp.spec().width, inp.spec().height))
        inp.close()
    return len(sizes) <= 1


def _frame_label(metadata: Mapping[str, Any] | None) -> str:
    frame = (metadata or {}).get("frame")
    try:
        value = float(frame)
    except (TypeError, ValueError):
        return ""
    if not math.isfinite(value):
        return "frame (default time): "
    return f"frame {value:g}: "


def write_json(path: str, data: Any, default=None) -> None:
    """Write ``data`` as JSON to ``path`` atomically (claimed temporary, fsync, read back
    as JSON, rename); :class:`OutputError` names the path and the cause."""
    path = os.fspath(path)
    _make_parent(path)
    text = json.dumps(data, indent=1, default=default).encode()

    def fill(temp: str, fd: int) -> None:
        view = memoryview(text)
        while view:
            written = os.write(fd, view)
            view = view[written:]
        os.fsync(fd)
        if os.path.getsize(temp) != len(text):
            raise OutputError(f"cannot write {path}: only {os.path.getsize(temp)} of "
                              f"{len(text)} bytes reached the disk")

    _write_claimed(path, fill)


def _write_claimed(path: str, fill, label: str = "") -> None:
    """Claim a locked temporary for ``path`` (``claim_temp``), let ``fill(temp, fd)`` write
    and check it, and rename it into place. An ``OSError`` becomes an :class:`OutputError`
    naming ``path`` (after ``label``); on any failure the temporary is removed; the lock is
    released either way."""
    temp, fd = None, None
    try:
        temp, fd = claim_temp(path)
        fill(temp, fd)
        os.replace(temp, path)
        temp = None
    except OSError as exc:
        raise OutputError(f"{label}cannot write {path}: {exc.strerror or exc}") from None
    finally:
        if temp is not None:
            _remove_quietly(temp)
        _release_temp(fd)


def write_image(
    path: str,
    pixels: np.ndarray,
    *,
    kind: Kind = "color",
    metadata: Mapping[str, Any] | None = None,
    pixel_type: PixelType | None = None,
    channel_names: Sequence[str] | None = None,
) -> None:
    """Write ``pixels`` (H, W, C), row 0 at the top, to ``path`` atomically.

    ``kind`` is ``"color"`` or ``"data"`` (it picks the default EXR pixel type
    and the 1-channel name).  EXR takes scene-linear premultiplied pixels;
    PNG/TIFF/JPEG take display-encoded [0, 1] pixels with straight alpha.
    Raises :class:`OutputError` when the file cannot be written (the message
    names ``path`` and OIIO's error), ``ValueError``/``TypeError`` for
    arguments that are wrong whatever the file system does.
    """
    path = os.fspath(path)
    if kind not in ("color", "data"):
        raise ValueError(f"kind must be 'color' or 'data', not {kind!r}")
    fmt = image_format(path)

    array = np.asarray(pixels)
    if array.ndim == 2:
        array = array[:, :, np.newaxis]
    if array.ndim != 3 or array.shape[0] < 1 or array.shape[1] < 1 or array.shape[2] < 1:
        raise ValueError(f"pixels must have shape (H, W, C), got {np.shape(pixels)}")
    if not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)):
        raise ValueError(f"pixels must be numeric, got {array.dtype}")
    height, width, nchannels = array.shape

    names = tuple(channel_names) if channel_names is not None else default_channel_names(nchannels, kind)
    if len(names) != nchannels:
        raise ValueError(f"{len(names)} channel names given for {nchannels} channels")

    if not fmt.keeps_alpha and "A" in names:
        keep = [i for i, n in enumerate(names) if n != "A"]
        array = array[:, :, keep]
        names = tuple(names[i] for i in keep)
        nchannels = len(names)
    if not fmt.scene_referred and nchannels > 4:
        raise OutputError(f"cannot write {path}: {fmt.name} takes at most 4 channels, not {nchannels}")

    if pixel_type is None:
        pixel_type = fmt.pixel_types[0] if kind == "color" else fmt.data_pixel_type
    if pixel_type not in fmt.pixel_types:
        raise OutputError(
            f"cannot write {path}: pixel type '{pixel_type}' is not available for "
            f"{fmt.name} (use {', '.join(fmt.pixel_types)})"
        )

    if pixel_type in ("uint8", "uint16") and array.dtype == np.dtype(pixel_type):
        data = array            # already quantised (the GPU colour pass gives uint8)
    elif pixel_type in ("uint8", "uint16"):
        data = _quantise(array, pixel_type)
    else:
        data = array.astype(np.float32)
    data = np.ascontiguousarray(data)

    spec = oiio.ImageSpec(width, height, nchannels, oiio.TypeDesc(pixel_type))
    spec.channelnames = names
    spec.alpha_channel = names.index("A") if "A" in names else -1
    spec.z_channel = names.index("Z") if "Z" in names else -1
    if fmt.name == "openexr":
        spec.attribute("compression", "zip")
        if kind == "color":
            spec.attribute("chromaticities", oiio.TypeDesc("float[8]"), _REC709_CHROMATICITIES)
    elif fmt.name == "tiff":
        spec.attribute("compression", "zip")
    elif fmt.name == "jpeg":
        spec.attribute("Compression", "jpeg:95")
    elif fmt.name == "png":
        # Frame ranges are written on the hot path. A 640x480 sample-shot frame, medians of
        # 7 writes: libpng's adaptive filters with zlib 4: 48 ms, 355 kB; the SUB filter with
        # zlib 1: 18 ms, 413 kB (+16 %); zlib 6: 82-104 ms.
        spec.attribute("png:compressionLevel", 1)
        spec.attribute("png:filter", 16)          # PNG_FILTER_SUB
    if not fmt.scene_referred and spec.alpha_channel >= 0:
        spec.attribute("oiio:UnassociatedAlpha", 1)
    _set_metadata(spec, metadata or {}, fmt.metadata_style)

    _make_parent(path)
    if os.path.isdir(path):
        raise OutputError(f"cannot write {path}: it is a folder")
    label = _frame_label(metadata)

    def fill(temp: str, fd: int) -> None:
        out = oiio.ImageOutput.create(temp)
        if out is None:
            raise OutputError(f"{label}cannot write {path}: "
                              f"{oiio.geterror() or 'no writer for this format'}")
        try:
            if not out.open(temp, spec):
                raise OutputError(f"{label}cannot write {path}: {out.geterror() or 'open failed'}")
            ok = out.write_image(data)
            error = "" if ok else (out.geterror() or "write failed")
        finally:
            closed = out.close()
        if not ok:
            raise OutputError(f"{label}cannot write {path}: {error}")
        if not closed:
            raise OutputError(f"{label}cannot write {path}: {out.geterror() or 'close failed'}")
        os.fsync(fd)
        if os.stat(temp).st_ino != os.fstat(fd).st_ino:
            raise OutputError(f"{label}cannot write {path}: its temporary {temp} was replaced "
                              "while it was written")
        problem = verify_image(temp, width, height, nchannels)
        if problem is not None:
            raise OutputError(f"{label}cannot write {path}: the written file does not verify "
                              f"({problem}; is the disk full?)")

    _write_claimed(path, fill, label)
    _fsync_folder(os.path.dirname(os.path.abspath(path)))


def quantise(pixels: np.ndarray, pixel_type: Literal["uint8", "uint16"] = "uint8") -> np.ndarray:
    """Clip to [0, 1] (NaN -> 0) and round half up to ``uint8``/``uint16``."""
    if pixel_type not in ("uint8", "uint16"):
        raise ValueError(f"pixel_type must be 'uint8' or 'uint16', not {pixel_type!r}")
    return _quantise(np.asarray(pixels), pixel_type)

