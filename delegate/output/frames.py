"""Parse USD FrameSpecs (the ``--frames`` argument) into a list of frames.

The syntax and semantics follow OpenUSD's ``UsdUtils.TimeCodeRange``
FrameSpec as used by ``usdrecord --frames`` (usdAppUtils ``framesArgs``):

* the spec is a comma-separated list of items;
* an item is ``F`` (one frame), ``A:B`` (``A`` to ``B`` inclusive) or
  ``A:BxS`` (stride ``S``, may be fractional: ``1:2x0.25``);
* without a stride, ``A:B`` steps by ``+1`` when ``B >= A`` and by ``-1``
  when ``B < A`` (``5:1`` -> 5, 4, 3, 2, 1);
* an explicit stride must not be zero and its sign must match the direction
  of the range: ``1:5x2`` and ``5:1x-2`` are valid, ``1:5x-1`` and ``5:1x1``
  are errors (exactly as ``UsdUtilsTimeCodeRange`` rejects them);
* frames are ``A + i*S`` for ``i = 0, 1, ...`` while they do not pass ``B``.

Deliberate differences from ``UsdUtilsTimeCodeRange``:

* the end is inclusive within a small epsilon (1e-9 of a stride), so
  ``0:0.7x0.1`` includes 0.7 (USD's ``floor`` drops it through float
  rounding); computed frames are rounded to 9 decimals (``0.30000000000000004``
  becomes ``0.3``) and the last frame snaps to ``B`` when it lands on it;
* blanks around items and numbers are allowed (``"1, 5:7"``);
* non-finite numbers (``nan``, ``inf``) are rejected;
* a spec yielding more than :data:`MAX_FRAMES` frames is rejected.

Order is kept as given and duplicates are KEPT, like usdrecord (which simply
chains the ranges): ``1:3,2`` gives ``[1, 2, 3, 2]``.

Errors raise :class:`hdfx.errors.FrameSpecError` whose message quotes the
offending item.  This module only parses numbers (and, in :class:`FrameFailures`,
collects which frames failed): it must not touch the stage, the file system or
output paths.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable

from ..errors import FrameSpecError

__all__ = ["parse_frame_spec", "frame_digits", "FrameFailures", "MAX_FRAMES", "MAX_FRAC_DIGITS"]

#: Upper bound on the number of frames one spec may expand to.
MAX_FRAMES = 1_000_000

#: The most decimal places :func:`frame_digits` will report.
MAX_FRAC_DIGITS = 6

_ITEM_SEPARATOR = ","
_RANGE_SEPARATOR = ":"
_STRIDE_SEPARATOR = "x"

# A plain decimal number, optionally signed, optionally with an exponent.
# (Python's float() would also accept "1_0", "nan", "infinity": we do not.)
_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")

# Relative tolerance (in strides) for the inclusive end of a range.
_END_EPSILON = 1e-9
_ROUND_DECIMALS = 9


def _parse_number(text: str, item: str, what: str) -> float:
    text = text.strip()
    if not _NUMBER.fullmatch(text):
        if text == "":
            raise FrameSpecError(f"invalid frame spec item '{item}': missing {what}")
        raise FrameSpecError(f"invalid frame spec item '{item}': {what} '{text}' is not a number")
    value = float(text)
    if not math.isfinite(value):
        raise FrameSpecError(f"invalid frame spec item '{item}': {what} '{text}' is not finite")
    return value


def _expand_item(item: str) -> list[float]:
    """Expand one FrameSpec item (``F``, ``A:B`` or ``A:BxS``) into frames."""
    text = item.strip()
    if text == "":
        raise FrameSpecError(f"invalid frame spec item '{item}': empty item")

    if _RANGE_SEPARATOR not in text:
        if _STRIDE_SEPARATOR in text:
            raise FrameSpecError(
                f"invalid frame spec item '{item}': a stride needs a range (use A:BxS)"
            )
        return [_parse_number(text, item, "frame")]

    start_text, _, rest = text.partition(_RANGE_SEPARATOR)
    if _RANGE_SEPARATOR in rest:
        raise FrameSpecError(f"invalid frame spec item '{item}': more than one ':'")
    end_text, has_stride, stride_text = rest.partition(_STRIDE_SEPARATOR)
    if _STRIDE_SEPARATOR in stride_text:
        raise FrameSpecError(f"invalid frame spec item '{item}': more than one 'x'")

    start = _parse_number(start_text, item, "start frame")
    end = _parse_number(end_text, item, "end frame")
    if has_stride:
        stride = _parse_number(stride_text, item, "stride")
        if stride == 0.0:
            raise FrameSpecError(f"invalid frame spec item '{item}': stride must not be zero")
        if stride > 0.0 and end < start:
            raise FrameSpecError(
                f"invalid frame spec item '{item}': end is before start, "
                "so the stride must be negative"
            )
        if stride < 0.0 and end > start:
            raise FrameSpecError(
                f"invalid frame spec item '{item}': a negative stride needs end <= start"
            )
    else:
        stride = 1.0 if end >= start else -1.0

    steps = (end - start) / stride  # >= 0 by the checks above
    count = math.floor(steps + _END_EPSILON) + 1
    if count > MAX_FRAMES:
        raise FrameSpecError(
            f"invalid frame spec item '{item}': {count} frames is more than the limit of {MAX_FRAMES}"
        )

    frames = [start]
    for i in range(1, count):
        frames.append(round(start + stride * i, _ROUND_DECIMALS))
    # Land exactly on the end frame when the last step reaches it.
    if count > 1 and abs(frames[-1] - end) <= _END_EPSILON * abs(stride) + 1e-12:
        frames[-1] = end
    return frames


def parse_frame_spec(spec: str) -> list[float]:
    """Expand a FrameSpec such as ``"101:109x2,120"`` into frames, in order.

    Duplicates are kept.  Raises :class:`FrameSpecError` on an empty spec, an
    empty item, a malformed number, a zero stride or a stride whose sign does
    not match the range direction; the message quotes the bad item.
    """
    if not isinstance(spec, str):
        raise FrameSpecError(f"invalid frame spec {spec!r}: not a string")
    if spec.strip() == "":
        raise FrameSpecError("invalid frame spec '': no frames given")

    frames: list[float] = []
    for item in spec.split(_ITEM_SEPARATOR):
        frames.extend(_expand_item(item))
        if len(frames) > MAX_FRAMES:
            raise FrameSpecError(
                f"invalid frame spec '{spec}': more than the limit of {MAX_FRAMES} frames"
            )
    return frames


def _decimals_needed(frame: float) -> int:
    """Smallest number of decimals (<= MAX_FRAC_DIGITS) that writes ``frame`` exactly."""
    for digits in range(MAX_FRAC_DIGITS + 1):
        scaled = frame * 10**digits
        if abs(scaled - round(scaled)) <= 1e-6:
            return digits
    return MAX_FRAC_DIGITS


def frame_digits(frames: Iterable[float]) -> tuple[int, int]:
    """Digits needed to write every frame: ``(int_digits, frac_digits)``.

    ``int_digits`` is the widest integer part of ``abs(frame)`` (at least 1, the
    sign is not counted); ``frac_digits`` is the fewest decimal places that
    write every frame exactly (0 for whole frames, capped at
    :data:`MAX_FRAC_DIGITS`).  ``frame_digits([101, 101.25])`` is ``(3, 2)``;
    ``frame_digits([-5])`` is ``(1, 0)``; an empty list gives ``(1, 0)``.
    """
    int_digits = 1
    frac_digits = 0
    for frame in frames:
        frame = float(frame)
        if not math.isfinite(frame):
            raise FrameSpecError(f"frame {frame!r} is not finite")
        frac = _decimals_needed(frame)
        frac_digits = max(frac_digits, frac)
        whole = f"{abs(frame):.{frac}f}".split(".")[0]
        int_digits = max(int_digits, len(whole))
    return int_digits, frac_digits


class FrameFailures:
    """Frames of a range that could not be rendered (an invalid camera at that frame, a
    watchdog timeout): the range goes on, the run's exit status says some failed.

    ``add`` returns the warning to print now (only when the reason differs from the
    previous failure's, so a camera invalid at every frame is reported once);
    ``summary`` is the one-line error for the end of the run."""

    _PREFIX = re.compile(r"^(?:frame [-+0-9.e]+|the default time): ")

    def __init__(self) -> None:
        self.failed: list[tuple[float | None, str]] = []

    def __bool__(self) -> bool:
        return bool(self.failed)

    def add(self, frame: float | None, message: str) -> str | None:
        reason = self._PREFIX.sub("", str(message))
        previous = self.failed[-1][1] if self.failed else None
        self.failed.append((frame, reason))
        if reason == previous:
            return None
        return f"{_frame_name(frame)} failed: {reason}"

    def summary(self, total: int) -> str:
        by_reason: dict[str, list[float | None]] = {}
        for frame, reason in self.failed:
            by_reason.setdefault(reason, []).append(frame)
        parts = []
        for reason, frames in by_reason.items():
            shown = ", ".join(_frame_name(f).removeprefix("frame ") for f in frames[:8])
            more = f" and {len(frames) - 8} more" if len(frames) > 8 else ""
            label = "frame" if len(frames) == 1 else "frames"
            parts.append(f"{reason} ({label} {shown}{more})")
        return f"{len(self.failed)} of {total} frame(s) failed: " + "; ".join(parts)


def _frame_name(frame: float | None) -> str:
    return "the default time" if frame is None else f"frame {float(frame):g}"
