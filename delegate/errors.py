"""User-facing errors of hdfx.

An :class:`HdfxError` is an error the user can act on (a bad frame spec, an
unwritable output path, an unknown OCIO view).  The CLI catches it, prints
``hdfx: error: <message>`` and exits with status 2, without a traceback, so
``str()`` of every instance is a single line.

This module must not import anything beyond the standard library and must not
hold program logic: it only defines the exception types.
"""

from __future__ import annotations

__all__ = ["HdfxError", "FrameSpecError", "OutputError", "ColorConfigError", "AssetFileError",
           "EffectError", "InvalidPrimError"]


def _one_line(message: object) -> str:
    """Collapse ``message`` to one line: stripped lines joined with ``"; "``."""
    parts = [part.strip() for part in str(message).splitlines()]
    return "; ".join(part for part in parts if part)


class HdfxError(Exception):
    """An error reported to the user as a one-line message (no traceback)."""

    def __init__(self, message: object = "") -> None:
        self.message: str = _one_line(message)
        super().__init__(self.message)

    def __str__(self) -> str:
        return self.message


class FrameSpecError(HdfxError):
    """A ``--frames`` FrameSpec that cannot be parsed or is invalid."""


class OutputError(HdfxError):
    """An output path that cannot be formatted or an image that cannot be written."""


class ColorConfigError(HdfxError):
    """A colour-correction setting that cannot be honoured (config, display, view)."""


class AssetFileError(HdfxError):
    """An asset path that is not a readable regular file (a FIFO, a device, a folder, a
    link loop): never opened, so it can never block the render."""


class EffectError(HdfxError):
    """An external GLSL effect that cannot be used: an include outside its allow-list, a
    binary file, a compile error (the message points at the effect's file and line)."""


class InvalidPrimError(HdfxError):
    """A prim whose values make the frame impossible (an invalid camera at a time)."""
