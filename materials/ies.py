"""IESNA LM-63 photometric files (the 1986, 1991, 1995 and 2002 revisions) as candela
distributions: ``load(path)`` -> ``IESProfile`` with ``candela(theta, phi)``.

What this module must not do: read USD, touch GL, or decide how a light uses the profile
(materials/lights.py ``ies_factor`` applies UsdLux's ``shaping:ies:angleScale`` and
``shaping:ies:normalize``; passes/lighting.py packs the resampled table for the shader).

The format
----------
Keyword lines (``[TEST]``, ``[MANUFAC]`` ...) up to ``TILT=``; only ``TILT=NONE`` is read
(a lamp-tilt table changes output with the luminaire's tilt, which a scene light does not
have). Then, whitespace-separated in any line breaking: number of lamps, lumens per lamp,
candela multiplier, number of vertical angles, number of horizontal angles, photometric
type, units, width, length, height; ballast factor, ballast-lamp factor (or "future use"),
input watts; the vertical angles; the horizontal angles; the candela values, one run of
vertical values per horizontal angle. Every candela value is multiplied by the candela
multiplier and the ballast factor.

Only type C photometry (type 1, the one luminaire files use) is read. Its angles:
``theta`` (vertical) from the nadir, 0..90 (a downlight), 90..180 or 0..180 degrees;
``phi`` (horizontal) counter-clockwise about the vertical axis. The horizontal set says the
symmetry: one angle (0): rotationally symmetric; 0..90: symmetric in each quadrant; 0..180:
bilaterally symmetric about the 0-180 plane; 90..270: about the 90-270 plane; 0..360: none.
Each is expanded to a full 0..360 table here. Between samples the distribution is bilinear
in (theta, phi); outside the vertical range it is 0.

Errors (a missing file, a malformed one, another photometric type or tilt) raise
``IESError`` with the file named; the caller warns and lights without the profile.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np


class IESError(Exception):
    """An IES file that cannot be read; the message names the file and the reason."""


@dataclass(frozen=True)
class IESProfile:
    """A type C distribution on a full horizontal circle.

    vertical   (V,) degrees, increasing, within [0, 180]
    horizontal (H,) degrees, increasing, from 0 to 360 (H >= 2)
    candela    (H, V) luminous intensity (cd), multiplier and ballast factor applied
    """

    path: str
    vertical: np.ndarray
    horizontal: np.ndarray
    candela: np.ndarray

    def candela_at(self, theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """Intensity towards (theta, phi) in radians: theta from the nadir, phi about the
        vertical axis; bilinear between the file's samples, 0 outside its vertical range."""
        t = np.degrees(np.asarray(theta, np.float64))
        p = np.mod(np.degrees(np.asarray(phi, np.float64)), 360.0)
        t, p = np.broadcast_arrays(t, p)
        v, h, c = self.vertical, self.horizontal, self.candela
        inside = (t >= v[0] - 1e-9) & (t <= v[-1] + 1e-9)
        if len(v) == 1:
            tv = np.zeros_like(t, dtype=np.int64)
            ft = np.zeros_like(t)
            tv1 = tv
        else:
            tv = np.clip(np.searchsorted(v, t, side="right") - 1, 0, len(v) - 2)
            ft = np.clip((t - v[tv]) / (v[tv + 1] - v[tv]), 0.0, 1.0)
            tv1 = tv + 1
        hv = np.clip(np.searchsorted(h, p, side="right") - 1, 0, len(h) - 2)
        fp = np.clip((p - h[hv]) / (h[hv + 1] - h[hv]), 0.0, 1.0)
        top = c[hv, tv] * (1 - ft) + c[hv, tv1] * ft
        bottom = c[hv + 1, tv] * (1 - ft) + c[hv + 1, tv1] * ft
        return np.where(inside, top * (1 - fp) + bottom * fp, 0.0)

    @property
    def hemisphere(self) -> bool:
        """True when the vertical angles span at most a hemisphere (hdEmbree's test: a span
        up to 90 degrees plus a small tolerance)."""
        return float(self.vertical[-1] - self.vertical[0]) <= 90.0 + np.degrees(0.1)

    def mean_intensity(self, n_theta: int = 720, n_phi: int = 720) -> float:
        """The profile's power (integral of I over solid angle) divided by the solid angle
        of the sphere, or of the hemisphere when the profile spans only one (hdEmbree, which
        matches Karma and RenderMan): what ``shaping:ies:normalize`` divides by, so a
        uniform profile normalises to 1. Midpoint rule on a fine grid of the bilinear
        distribution; computed once per grid (the profile is immutable), since the
        reference renderer asks for it with every batch of samples."""
        cache = self.__dict__.setdefault("_mean_cache", {})    # frozen: no setattr
        if (n_theta, n_phi) not in cache:
            cache[(n_theta, n_phi)] = self._mean_intensity(n_theta, n_phi)
        return cache[(n_theta, n_phi)]

    def _mean_intensity(self, n_theta: int, n_phi: int) -> float:
        t = (np.arange(n_theta) + 0.5) / n_theta * np.pi
        p = (np.arange(n_phi) + 0.5) / n_phi * 2.0 * np.pi
        T, P = np.meshgrid(t, p, indexing="ij")
        power = float(np.sum(self.candela_at(T, P) * np.sin(T))
                      * (np.pi / n_theta) * (2.0 * np.pi / n_phi))
        return power / (2.0 * np.pi if self.hemisphere else 4.0 * np.pi)

    def table(self, n_theta: int, n_phi: int) -> np.ndarray:
        """The distribution resampled on a regular grid, (n_phi, n_theta): theta_j =
        pi j / (n_theta - 1) (both poles included), phi_i = 2 pi i / n_phi (periodic).
        lights.ies_table_lookup interpolates it as the shader does."""
        t = np.arange(n_theta) / (n_theta - 1) * np.pi
        p = np.arange(n_phi) / n_phi * 2.0 * np.pi
        T, P = np.meshgrid(t, p, indexing="xy")
        return self.candela_at(T, P)


def _numbers(tokens: list[str], n: int, what: str, path: str) -> np.ndarray:
    if len(tokens) < n:
        raise IESError(f"{path}: the file ends inside the {what}")
    try:
        values = np.array([float(x) for x in tokens[:n]], np.float64)
    except ValueError as exc:
        raise IESError(f"{path}: a non-number in the {what} ({exc})") from None
    del tokens[:n]
    if not np.all(np.isfinite(values)):
        raise IESError(f"{path}: a non-finite number in the {what}")
    return values


def _expand_horizontal(h: np.ndarray, c: np.ndarray, path: str
                       ) -> tuple[np.ndarray, np.ndarray]:
    """The horizontal symmetry cases of type C -> a full 0..360 table."""
    if len(h) == 1:
        return np.array([0.0, 360.0]), np.repeat(c, 2, axis=0)
    first, last = h[0], h[-1]

    def mirror(h, c, about):
        # h covers [first, about]; the mirror image covers [about, 2 about - first].
        return (np.concatenate([h, 2.0 * about - h[::-1][1:]]),
                np.concatenate([c, c[::-1][1:]]))

    if first == 0.0 and last == 90.0:
        h, c = mirror(*mirror(h, c, 90.0), 180.0)
    elif first == 0.0 and last == 180.0:
        h, c = mirror(h, c, 180.0)
    elif first == 90.0 and last == 270.0:
        # Symmetric about the 90-270 plane: I(phi) = I(180 - phi).
        low = h <= 180.0
        high = h >= 180.0
        hh = np.concatenate([180.0 - h[low][::-1], h, 540.0 - h[high][::-1]])
        cc = np.concatenate([c[low][::-1], c, c[high][::-1]])
        h, idx = np.unique(hh, return_index=True)
        c = cc[idx]
    elif not (first == 0.0 and last == 360.0):
        raise IESError(f"{path}: horizontal angles {first:g}..{last:g} are not a type C "
                       f"symmetry (0, 0-90, 0-180, 90-270 or 0-360)")
    return h, c


def parse(text: str, path: str = "<ies>") -> IESProfile:
    """An LM-63 file's text -> its profile (see the module docstring)."""
    lines = text.splitlines()
    tilt = None
    for i, line in enumerate(lines):
        if line.strip().upper().startswith("TILT"):
            tilt = i
            break
    if tilt is None:
        raise IESError(f"{path}: no TILT= line (not an IESNA LM-63 file)")
    mode = lines[tilt].split("=", 1)[1].strip().upper() if "=" in lines[tilt] else ""
    if mode != "NONE":
        raise IESError(f"{path}: TILT={mode or '?'} is not supported (only TILT=NONE)")
    tokens = " ".join(lines[tilt + 1:]).replace(",", " ").split()
    head = _numbers(tokens, 10, "header", path)
    _lamps, _lumens, multiplier, n_v, n_h, ptype = head[:6]
    ballast = _numbers(tokens, 3, "ballast line", path)[0]
    if int(ptype) != 1:
        raise IESError(f"{path}: photometric type {int(ptype)} (type "
                       f"{ {2: 'B', 3: 'A'}.get(int(ptype), '?') }) is not supported; only "
                       f"type C")
    n_v, n_h = int(n_v), int(n_h)
    if n_v < 1 or n_h < 1 or n_v * n_h > 10_000_000:
        raise IESError(f"{path}: {n_v} vertical x {n_h} horizontal angles")
    v = _numbers(tokens, n_v, "vertical angles", path)
    h = _numbers(tokens, n_h, "horizontal angles", path)
    c = _numbers(tokens, n_v * n_h, "candela values", path).reshape(n_h, n_v)
    if np.any(np.diff(v) <= 0) or np.any(np.diff(h) <= 0):
        raise IESError(f"{path}: the angles must increase")
    if v[0] < 0 or v[-1] > 180:
        raise IESError(f"{path}: vertical angles outside 0..180 degrees")
    c = np.maximum(c, 0.0) * multiplier * (ballast if ballast > 0 else 1.0)
    h, c = _expand_horizontal(h, c, path)
    return IESProfile(path=path, vertical=v, horizontal=h, candela=c)


@lru_cache(maxsize=64)
def _load_cached(path: str, mtime_ns: int, size: int) -> IESProfile:
    try:
        with open(path, encoding="latin-1") as f:
            text = f.read()
    except OSError as exc:
        raise IESError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    return parse(text, path)


def load(path: str) -> IESProfile:
    """Read and parse ``path`` (cached by path, size and modification time)."""
    from hdfx.errors import AssetFileError
    from hdfx.safe_io import check_regular_file

    try:
        st = check_regular_file(path, "IES profile")      # a FIFO would block the read
    except AssetFileError as exc:
        raise IESError(str(exc)) from None
    return _load_cached(path, st.st_mtime_ns, st.st_size)


__all__ = ["IESError", "IESProfile", "load", "parse"]
