"""Output path patterns: the ``#`` frame placeholder and AOV file names.

A run of ``#`` in the output path is the frame placeholder, like usdrecord:

* ``out/shot.####.exr`` -> ``out/shot.0101.exr`` (integer digits are
  zero-padded to the number of ``#``; wider frames are written in full);
* ``out/shot.###.##.exr`` -> ``out/shot.101.50.exr`` (the ``#`` after the dot
  give the number of decimals);
* negative frames put the sign in front of the padded digits:
  ``###`` with frame -5 -> ``-005`` (usdrecord's ``{frame:03.0f}`` would give
  ``-05``; we keep the digit count the same for every frame instead).

A path may hold at most one placeholder.  A path without one can only be
used for a single frame (:meth:`OutputPattern.validate`), and a frame that
needs more decimals than the placeholder has is an error rather than being
rounded onto another frame's file name.

Extra AOVs are written beside the colour image, the AOV name inserted before
the extension (:func:`aov_path`): ``shot.0101.exr`` -> ``shot.0101.depth.exr``;
the ``color`` AOV uses the path as given.

This module only computes strings: it must not create folders or files.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterable

from ..errors import OutputError

__all__ = ["OutputPattern", "aov_path", "COLOR_AOV"]

#: The AOV written to the output path itself.
COLOR_AOV = "color"

_PLACEHOLDER = re.compile(r"#+(?:\.#+)?")
_AOV_UNSAFE = re.compile(r"[^A-Za-z0-9_.\-]")


class OutputPattern:
    """An output path that may contain one ``#`` frame placeholder."""

    def __init__(self, path: str) -> None:
        path = os.fspath(path)
        if not path:
            raise OutputError("output path is empty")
        matches = list(_PLACEHOLDER.finditer(path))
        if len(matches) > 1:
            found = ", ".join(f"'{m.group(0)}'" for m in matches)
            raise OutputError(
                f"output path {path} has more than one # frame placeholder ({found})"
            )
        self.path: str = path
        self._prefix = path
        self._suffix = ""
        self.placeholder: str | None = None
        self.int_digits: int = 0
        self.frac_digits: int = 0
        if matches:
            match = matches[0]
            self.placeholder = match.group(0)
            self._prefix = path[: match.start()]
            self._suffix = path[match.end() :]
            whole, _, frac = self.placeholder.partition(".")
            self.int_digits = len(whole)
            self.frac_digits = len(frac)

    @property
    def has_placeholder(self) -> bool:
        """True when the path contains a ``#`` frame placeholder."""
        return self.placeholder is not None

    def __repr__(self) -> str:
        return f"OutputPattern({self.path!r})"

    def __str__(self) -> str:
        return self.path

    def format_frame_number(self, frame: float) -> str:
        """The text that replaces the placeholder for ``frame`` (``-005``, ``101.50``)."""
        frame = float(frame)
        if not math.isfinite(frame):
            raise OutputError(f"cannot name an output file for frame {frame!r}")
        scaled = frame * 10**self.frac_digits
        if abs(scaled - round(scaled)) > 1e-6:
            if self.frac_digits == 0:
                raise OutputError(
                    f"frame {frame:g} is fractional but the output path {self.path} has "
                    "no decimals in its frame placeholder (use e.g. ####.## for subframes)"
                )
            raise OutputError(
                f"frame {frame:g} needs more than {self.frac_digits} decimals but the "
                f"frame placeholder '{self.placeholder}' of {self.path} has {self.frac_digits}"
            )
        value = round(scaled) / 10**self.frac_digits
        sign = "-" if value < 0 else ""
        width = self.int_digits + (self.frac_digits + 1 if self.frac_digits else 0)
        return f"{sign}{abs(value):0{width}.{self.frac_digits}f}"

    def format(self, frame: float) -> str:
        """The path for ``frame``; the path itself when it has no placeholder."""
        if not self.has_placeholder:
            return self.path
        return f"{self._prefix}{self.format_frame_number(frame)}{self._suffix}"

    def validate(self, frames: Iterable[float]) -> None:
        """Raise :class:`OutputError` unless every frame gets a file name.

        More than one distinct frame needs a placeholder; fractional frames
        need enough ``.##`` decimals.  Repeated frames (a spec like ``1:3,2``)
        write the same file again and are allowed.
        """
        frames = [float(f) for f in frames]
        if not self.has_placeholder:
            if len(set(frames)) > 1:
                raise OutputError(
                    f"output path {self.path} needs a # frame placeholder to render "
                    f"{len(frames)} frames (e.g. name.####.exr)"
                )
            return
        for frame in frames:
            self.format_frame_number(frame)

    def paths(self, frames: Iterable[float]) -> list[str]:
        """Validate ``frames`` (see :meth:`validate`) and return their paths in order."""
        frames = [float(f) for f in frames]
        self.validate(frames)
        return [self.format(f) for f in frames]


def aov_path(base_path_for_frame: str, aov_name: str) -> str:
    """The file for AOV ``aov_name`` beside the colour image ``base_path_for_frame``.

    ``aov_path("out/shot.0101.exr", "depth")`` is ``"out/shot.0101.depth.exr"``;
    the ``color`` AOV returns the path unchanged.  Characters other than
    letters, digits, ``_``, ``-`` and ``.`` in the AOV name become ``_``
    (``primvars:st`` -> ``primvars_st``).  A path without an extension gets
    the AOV name appended (``out/shot`` -> ``out/shot.depth``).
    """
    base_path_for_frame = os.fspath(base_path_for_frame)
    if not aov_name or not aov_name.strip():
        raise OutputError(f"empty AOV name for output {base_path_for_frame}")
    if aov_name == COLOR_AOV:
        return base_path_for_frame
    safe = _AOV_UNSAFE.sub("_", aov_name.strip()).strip(".")
    if not safe:
        raise OutputError(f"AOV name '{aov_name}' cannot be used in a file name")
    folder, name = os.path.split(base_path_for_frame)
    stem, ext = os.path.splitext(name)
    return os.path.join(folder, f"{stem}.{safe}{ext}") if folder else f"{stem}.{safe}{ext}"
