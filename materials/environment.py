"""A textured UsdLux DomeLight as an environment: lookups, importance sampling, SH irradiance and
the GGX-prefiltered lat-long mip chain of the GL dome lighting, in numpy.

Frames. Every texture format is read into one *map frame*, the OpenEXR lat-long convention
that UsdLux names (DomeLight docs): +Y is the top pole, latitude 0 / longitude 0 looks along
+Z and longitude +pi/2 along +X, so a direction is ``(cos lat sin lon, sin lat, cos lat cos
lon)``. The dome's world rotation maps the map frame to world: ``to_world = R_dome @ R_pole``,
``R_dome`` the rotation of the light's world transform (scale and shear removed) and
``R_pole`` the DomeLight_1 pole alignment applied to the dome only (identity for poleAxis Y,
and for DomeLight, whose pole is its local +Y; for poleAxis Z - or "scene" on a Z-up stage -
a +90 degree turn about X, so the top pole is +Z and longitude 0 looks along -Y, as the
schema says).

Formats (image coordinates: rows bottom to top as ``hdfx.textures.loader`` gives them, ``a``
to the right and ``b`` up, both in [-1, 1] for the square formats):
  * ``latlong``: u = 0.5 - lon / 2 pi (longitude +pi at the left edge), t = 0.5 + lat / pi.
  * ``mirroredBall``: an orthographic photo of a mirror ball taken from +Z: the ball's
    normal is (a, b, sqrt(1 - a^2 - b^2)) and the direction it reflects is
    2 (N.z) N - z; the centre shows +Z (like the lat-long centre), the rim -Z, +X is right.
  * ``angular``: the same orientation, radius linear in angle: r = acos(d.z) / pi.
  * ``cubeMapVerticalCross``: 3 x 4 faces, the cube unfolded as seen from inside so that the
    middle face (column 1, row 1 from the top) is the lat-long centre +Z: row 1 is
    (+X, +Z, -X), above +Z is +Y, below it -Y and then -Z (upside down, as the unfolding gives).
  * ``automatic``: 2:1 -> latlong, 3:4 -> cubeMapVerticalCross, square -> angular (said once).

API (stable; the CPU reference renderer uses it, world directions in and out):
  * :meth:`Environment.radiance` - bilinear lookup of the source image, full resolution;
  * :meth:`Environment.sample` / :meth:`Environment.pdf` - luminance importance sampling of
    the full-resolution lat-long (the source itself for lat-long maps): rows by a marginal and
    columns by a conditional CDF over texel luminance times texel solid angle, uniform in
    (longitude, cos colatitude) inside a texel, so the density is piecewise constant in solid
    angle and integrates to exactly 1; luminance is floored at 1e-3 of its mean so that no
    direction with radiance has zero density (the estimator stays unbiased);
  * :meth:`Environment.irradiance_sh` - 9 SH coefficients per channel (map frame, cosine
    convolved: E(n) = sum c_i Y_i(n_map)); :meth:`Environment.irradiance` evaluates them;
  * :meth:`Environment.prefiltered` - the lat-long mip chain of GGX-prefiltered radiance
    (:class:`PrefilteredEnvironment`), cached under ``$HDFX_CACHE_DIR/environments`` by
    content.

Prefiltering (split sum, n = v = r; Karis 2013): level k of ``levels`` has perceptual
roughness k / (levels - 1) and half the width of level k - 1; level 0 is the map resampled
(an exact 2x2 box pyramid when the source is a lat-long 2^j times wider, otherwise
supersampled bilinear lookups). Each texel of level k >= 1 averages ``samples`` GGX-sampled
directions (a Hammersley set, weight n.l) read from a box pyramid of level 0 at the level
whose texel solid angle matches the sample's (``0.5 log2(omega_s / omega_p) + 1``: filtered
importance sampling, Krivanek & Colbert 2008), so a 1e5 sun texel spreads over the lobe
instead of landing on a few samples (no fireflies, no banding). Everything is vectorised over
texels x samples.

Pure numpy; no GL, no USD (the engine reads the light's attributes and loads the texture).
"""
from __future__ import annotations

import hashlib
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FORMATS = ("latlong", "mirroredBall", "angular", "cubeMapVerticalCross")
LUMA = np.array([0.2126, 0.7152, 0.0722])       # Rec.709 luminance
PDF_FLOOR = 1e-3                                # of the mean luminance, see sample()
MIN_LEVEL_WIDTH = 8                             # the smallest prefiltered level: 8 x 4
ROUGHNESS_FLOOR = 0.045                         # brdf.ROUGHNESS_FLOOR (GGX alpha floor)
CHUNK = 1 << 18                                 # texel-samples per vectorised block
BRIGHT_TEXELS = 256                             # at most this many texels summed exactly
BRIGHT_RATIO = 16.0                             # ... and only those above 16x the mean

# Real spherical harmonics up to l = 2 and the cosine lobe's band factors (Ramamoorthi &
# Hanrahan 2001): E_lm = A_l L_lm with A = (pi, 2 pi / 3, pi / 4).
SH_BAND = np.array([0, 1, 1, 1, 2, 2, 2, 2, 2])
SH_COSINE = np.array([math.pi, 2.0 * math.pi / 3.0, math.pi / 4.0])[SH_BAND]


def sh_basis(d: np.ndarray) -> np.ndarray:
    """(..., 9) real SH basis at unit directions d (..., 3): Y00, Y1-1 (y), Y10 (z), Y11 (x),
    Y2-2 (xy), Y2-1 (yz), Y20 (3z^2 - 1), Y21 (xz), Y22 (x^2 - y^2). shaders/lights.glsl
    dome_sh_irradiance uses the same order and constants."""
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    return np.stack([
        np.full_like(x, 0.282095),
        0.488603 * y, 0.488603 * z, 0.488603 * x,
        1.092548 * x * y, 1.092548 * y * z, 0.315392 * (3.0 * z * z - 1.0),
        1.092548 * x * z, 0.546274 * (x * x - y * y)], axis=-1)


# ------------------------------------------------------------------------------ frames
def pole_rotation(type_name: str, pole_axis: str | None, stage_up_axis: str = "Y") -> np.ndarray:
    """R_pole: the dome-only alignment of DomeLight_1's poleAxis (identity for DomeLight)."""
    axis = "Y"
    if type_name == "DomeLight_1":
        axis = str(pole_axis or "scene")
        if axis == "scene":
            axis = str(stage_up_axis or "Y").upper()
    if axis == "Z":
        return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])   # +Y -> +Z
    return np.eye(3)


def rotation_of(transform: np.ndarray) -> np.ndarray:
    """The rotation part of a 4x4 column-vector transform: the orthogonal polar factor of its
    3x3 (scale and shear removed; a mirroring transform keeps its mirror)."""
    m = np.asarray(transform, np.float64)[:3, :3]
    if not np.isfinite(m).all() or abs(np.linalg.det(m)) < 1e-30:
        return np.eye(3)
    u, _, vt = np.linalg.svd(m)
    return u @ vt


def dome_to_world(transform: np.ndarray, type_name: str, pole_axis: str | None,
                  stage_up_axis: str = "Y") -> np.ndarray:
    """Map frame -> world: R_dome @ R_pole."""
    return rotation_of(transform) @ pole_rotation(type_name, pole_axis, stage_up_axis)


def latlong_directions(width: int, height: int) -> np.ndarray:
    """(height, width, 3) map-frame directions of lat-long texel centres, rows bottom to top."""
    u = (np.arange(width) + 0.5) / width
    t = (np.arange(height) + 0.5) / height
    lon = math.pi * (1.0 - 2.0 * u)
    lat = math.pi * (t - 0.5)
    cl = np.cos(lat)[:, None]
    return np.stack([cl * np.sin(lon)[None, :], np.broadcast_to(np.sin(lat)[:, None],
                                                                (height, width)),
                     cl * np.cos(lon)[None, :]], axis=-1)


def latlong_solid_angles(width: int, height: int) -> np.ndarray:
    """(height,) exact solid angle of one texel per row (rows bottom to top)."""
    edges = np.sin(math.pi * (np.arange(height + 1) / height - 0.5))
    return (2.0 * math.pi / width) * np.diff(edges)


def directions_to_latlong(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(u, t) in [0, 1] of map-frame unit directions (t from the bottom; atan2 guarded at the
    poles, where longitude is arbitrary)."""
    horiz = m[..., 0] ** 2 + m[..., 2] ** 2
    lon = np.where(horiz > 1e-24, np.arctan2(m[..., 0], m[..., 2]), 0.0)
    lat = np.arcsin(np.clip(m[..., 1], -1.0, 1.0))
    return (0.5 - lon / (2.0 * math.pi)) % 1.0, 0.5 + lat / math.pi


def _normalize(d: np.ndarray) -> np.ndarray:
    d = np.asarray(d, np.float64)
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    ok = np.isfinite(n) & (n > 1e-30)
    return np.where(ok, d / np.where(ok, n, 1.0), np.array([0.0, 1.0, 0.0]))


def bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray, wrap_x: bool = False) -> np.ndarray:
    """Bilinear lookup of img (H, W, C) at continuous texel coordinates (texel i's centre at
    i + 0.5, row 0 the bottom); x wraps (lat-long longitude) or clamps, y clamps."""
    h, w = img.shape[:2]
    fx = x - 0.5
    fy = y - 0.5
    x0 = np.floor(fx)
    y0 = np.floor(fy)
    ax = (fx - x0)[..., None]
    ay = (fy - y0)[..., None]
    x0 = x0.astype(np.int64)
    y0 = y0.astype(np.int64)
    if wrap_x:
        x0, x1 = x0 % w, (x0 + 1) % w
    else:
        x0, x1 = np.clip(x0, 0, w - 1), np.clip(x0 + 1, 0, w - 1)
    y0, y1 = np.clip(y0, 0, h - 1), np.clip(y0 + 1, 0, h - 1)
    flat = img.reshape(h * w, -1)
    top = flat[y1 * w + x0] * (1.0 - ax) + flat[y1 * w + x1] * ax
    bot = flat[y0 * w + x0] * (1.0 - ax) + flat[y0 * w + x1] * ax
    return bot * (1.0 - ay) + top * ay


# Cube faces of the vertical cross: (column, row from the top, centre, right, up), seen from
# inside; adjacent cells share their edges (see the module docstring).
CROSS_FACES = (
    (1, 0, (0, 1, 0), (-1, 0, 0), (0, 0, -1)),     # +Y
    (0, 1, (1, 0, 0), (0, 0, 1), (0, 1, 0)),       # +X
    (1, 1, (0, 0, 1), (-1, 0, 0), (0, 1, 0)),      # +Z (the centre)
    (2, 1, (-1, 0, 0), (0, 0, -1), (0, 1, 0)),     # -X
    (1, 2, (0, -1, 0), (-1, 0, 0), (0, 0, 1)),     # -Y
    (1, 3, (0, 0, -1), (-1, 0, 0), (0, -1, 0)),    # -Z
)


def detect_format(width: int, height: int) -> str:
    """``automatic``: the layout its aspect ratio implies."""
    if width == 2 * height:
        return "latlong"
    if 4 * width == 3 * height:
        return "cubeMapVerticalCross"
    if width == height:
        return "angular"
    return "latlong"


# ------------------------------------------------------------------------------ results
@dataclass
class PrefilteredEnvironment:
    """The GL dome's data: ``levels`` lat-long (H, W, 3) float32 arrays in the map frame, rows
    bottom to top, level k of perceptual roughness ``roughness[k]`` (k / (n - 1)); ``sh`` the
    (9, 3) cosine-convolved SH coefficients (map frame); ``ms`` what computing (or loading)
    took, ``cached`` whether it came from the cache; ``key`` the content key."""

    levels: list[np.ndarray]
    roughness: np.ndarray
    sh: np.ndarray
    key: str
    ms: float = 0.0
    cached: bool = False

    def lookup(self, m: np.ndarray, roughness: np.ndarray | float) -> np.ndarray:
        """The GL lookup's twin: trilinear (lod = roughness * (n - 1)) at map-frame dirs."""
        m = _normalize(m)
        lod = np.clip(np.broadcast_to(np.asarray(roughness, np.float64), m.shape[:-1]), 0, 1) \
            * (len(self.levels) - 1)
        return _trilinear(self.levels, m, lod)


class _Pyramid:
    """Lat-long levels in one flat array for vectorised trilinear lookups (each sample its
    own level pair): u wraps, v clamps, as the GL sampler does."""

    def __init__(self, levels: list[np.ndarray]) -> None:
        self.count = len(levels)
        self.w = np.array([lv.shape[1] for lv in levels], np.int64)
        self.h = np.array([lv.shape[0] for lv in levels], np.int64)
        self.offset = np.concatenate([[0], np.cumsum(self.w * self.h)[:-1]]).astype(np.int64)
        self.flat = np.concatenate([np.asarray(lv, np.float32).reshape(-1, lv.shape[2])
                                    for lv in levels])
        self.poles = pole_means(levels)

    def _level(self, k: np.ndarray, u: np.ndarray, t: np.ndarray) -> np.ndarray:
        w, h, off = self.w[k], self.h[k], self.offset[k]
        fx = u * w - 0.5
        fy = t * h - 0.5
        x0 = np.floor(fx)
        y0 = np.floor(fy)
        ax = (fx - x0)[..., None]
        ay = (fy - y0)[..., None]
        x0 = x0.astype(np.int64)
        y0 = y0.astype(np.int64)
        x1 = (x0 + 1) % w
        x0 = x0 % w
        y1 = np.minimum(np.maximum(y0 + 1, 0), h - 1)
        y0 = np.minimum(np.maximum(y0, 0), h - 1)
        f = self.flat
        r0 = off + y0 * w
        r1 = off + y1 * w
        return ((f[r0 + x0] * (1.0 - ax) + f[r0 + x1] * ax) * (1.0 - ay)
                + (f[r1 + x0] * (1.0 - ax) + f[r1 + x1] * ax) * ay)

    def _polar(self, k: np.ndarray, u: np.ndarray, t: np.ndarray) -> np.ndarray:
        """One level, continuous over the poles: beyond the outer rows' centres the clamped
        lookup blends into the mean of that outer row (``pole_means``), the same value from
        every longitude. lights.glsl dome_level does the same (the means in u_dome_poles)."""
        c = self._level(k, u, t)
        edge = 0.5 / self.h[k]
        over = np.clip(np.maximum(t - (1.0 - edge), edge - t) / edge, 0.0, 1.0)
        pole = self.poles[k, (t > 0.5).astype(np.int64)]
        return c + (pole - c) * over[..., None]

    def lookup(self, m: np.ndarray, lod: np.ndarray) -> np.ndarray:
        u, t = directions_to_latlong(m)
        lod = np.clip(lod, 0.0, self.count - 1)
        l0 = np.minimum(np.floor(lod).astype(np.int64), self.count - 1)
        l1 = np.minimum(l0 + 1, self.count - 1)
        frac = (lod - l0)[..., None]
        return self._polar(l0, u, t) * (1.0 - frac) + self._polar(l1, u, t) * frac


def pole_means(levels: list[np.ndarray]) -> np.ndarray:
    """(levels, 2, C): per level the mean of its bottom row (the -Y pole, row 0) and of its
    top row (+Y): what a lookup converges to at each pole from every longitude."""
    return np.stack([np.stack([np.asarray(lv[0], np.float64).mean(axis=0),
                               np.asarray(lv[-1], np.float64).mean(axis=0)])
                     for lv in levels]).astype(np.float32)


def _trilinear(levels: list[np.ndarray], m: np.ndarray, lod: np.ndarray) -> np.ndarray:
    return _Pyramid(levels).lookup(m, lod).astype(np.float64)


def _cache_root() -> Path:
    root = os.environ.get("HDFX_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache",
                                                            "hdfx")
    return Path(root) / "environments"


_CODE_VERSION = hashlib.sha1(Path(__file__).read_bytes()).hexdigest()[:12]


# ------------------------------------------------------------------------------ environment
@dataclass
class Environment:
    """A dome texture in one of the UsdLux formats, oriented in world space by ``to_world``
    (map frame -> world, :func:`dome_to_world`). ``pixels`` (H, W, 3) float, rows bottom to
    top (hdfx.textures.loader's order), linear radiance before the light's intensity/colour."""

    pixels: np.ndarray
    format: str = "latlong"
    to_world: np.ndarray = field(default_factory=lambda: np.eye(3))
    name: str = ""
    notes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        px = np.asarray(self.pixels, np.float32)
        if px.ndim == 2:
            px = px[..., None]
        if px.shape[2] == 1 or px.shape[2] == 2:
            px = np.repeat(px[..., :1], 3, axis=2)
        px = np.ascontiguousarray(px[..., :3])
        self.pixels = np.where(np.isfinite(px), np.maximum(px, 0.0), 0.0).astype(np.float32)
        h, w = self.pixels.shape[:2]
        if self.format == "automatic":
            self.format = detect_format(w, h)
            self.notes.append(f"{self.name}: texture:format automatic read as {self.format} "
                              f"({w}x{h})")
        if self.format not in FORMATS:
            self.notes.append(f"{self.name}: unknown texture:format {self.format!r}; read "
                              f"as latlong")
            self.format = "latlong"
        self.to_world = np.asarray(self.to_world, np.float64)
        self._latlong: np.ndarray | None = None
        self._dist: tuple | None = None
        self._sh: np.ndarray | None = None

    # -------------------------------------------------------------- construction
    @classmethod
    def from_light(cls, pixels: np.ndarray, texture_format: str | None,
                   transform: np.ndarray, type_name: str = "DomeLight",
                   pole_axis: str | None = None, stage_up_axis: str = "Y",
                   name: str = "") -> Environment:
        """A dome light's environment from its decoded texture and attributes."""
        return cls(pixels, str(texture_format or "automatic"),
                   dome_to_world(transform, type_name, pole_axis, stage_up_axis), name)

    def oriented(self, to_world: np.ndarray) -> Environment:
        """The same map (sharing its pixels and derived tables) under another rotation."""
        env = Environment.__new__(Environment)
        env.__dict__.update(self.__dict__)
        env.to_world = np.asarray(to_world, np.float64)
        env.notes = []
        return env

    # -------------------------------------------------------------- lookups
    def to_map(self, dirs: np.ndarray) -> np.ndarray:
        """World directions -> unit map-frame directions."""
        return _normalize(np.asarray(dirs, np.float64) @ self.to_world)

    def radiance(self, dirs: np.ndarray) -> np.ndarray:
        """(N, 3) bilinear radiance of the source image at world directions (N, 3)."""
        m = self.to_map(dirs)
        return self.radiance_map(m)

    def radiance_map(self, m: np.ndarray) -> np.ndarray:
        """(N, 3) bilinear radiance at unit map-frame directions."""
        img = self.pixels
        h, w = img.shape[:2]
        f = self.format
        if f == "latlong":
            u, t = directions_to_latlong(m)
            return bilinear(img, u * w, t * h, wrap_x=True)
        if f == "mirroredBall":
            nrm = _normalize(m + np.array([0.0, 0.0, 1.0]))
            back = (m[..., 2] < -1.0 + 1e-12)[..., None]
            a = np.where(back[..., 0], 1.0, nrm[..., 0])
            b = np.where(back[..., 0], 0.0, nrm[..., 1])
            return bilinear(img, (a + 1.0) * 0.5 * w, (b + 1.0) * 0.5 * h)
        if f == "angular":
            s = np.sqrt(m[..., 0] ** 2 + m[..., 1] ** 2)
            r = np.arccos(np.clip(m[..., 2], -1.0, 1.0)) / math.pi
            k = np.where(s > 1e-12, r / np.maximum(s, 1e-12), 0.0)
            a, b = m[..., 0] * k, m[..., 1] * k
            return bilinear(img, (a + 1.0) * 0.5 * w, (b + 1.0) * 0.5 * h)
        return self._cross_lookup(m)

    def _cross_lookup(self, m: np.ndarray) -> np.ndarray:
        img = self.pixels
        h, w = img.shape[:2]
        fs_x, fs_y = w / 3.0, h / 4.0
        out = np.zeros(m.shape[:-1] + (3,), np.float64)
        dots = np.stack([m @ np.asarray(c, float) for _, _, c, _, _ in CROSS_FACES], axis=-1)
        face = np.argmax(dots, axis=-1)
        for k, (col, row, c, r, up) in enumerate(CROSS_FACES):
            sel = face == k
            if not sel.any():
                continue
            d = m[sel]
            dc = np.maximum(d @ np.asarray(c, float), 1e-12)
            a = np.clip(d @ np.asarray(r, float) / dc, -1.0, 1.0)
            b = np.clip(d @ np.asarray(up, float) / dc, -1.0, 1.0)
            # Inside the face, half a texel in from its edges (no bleeding into neighbours).
            x = np.clip((a + 1.0) * 0.5 * fs_x, 0.5, fs_x - 0.5) + col * fs_x
            y_top = np.clip((1.0 - b) * 0.5 * fs_y, 0.5, fs_y - 0.5) + row * fs_y
            out[sel] = bilinear(img, x, h - y_top)
        return out

    # -------------------------------------------------------------- lat-long resampling
    def latlong(self) -> np.ndarray:
        """The full-resolution lat-long of the map frame (H, W, 3) float32, rows bottom to top:
        the source itself for lat-long maps; the resampling that sampling and SH use."""
        if self._latlong is None:
            h, w = self.pixels.shape[:2]
            if self.format == "latlong":
                self._latlong = self.pixels
            else:
                width = 4 * round(w / 3.0) if self.format == "cubeMapVerticalCross" \
                    else 2 * max(w, h)
                self._latlong = self.resample(max(width - width % 2, 4), supersample=2)
        return self._latlong

    def resample(self, width: int, supersample: int = 1) -> np.ndarray:
        """A (width/2, width, 3) float32 lat-long of this map: supersample^2 bilinear lookups
        per texel (a box filter when the source is finer)."""
        height = width // 2
        ss = max(int(supersample), 1)
        acc = np.zeros((height, width, 3), np.float64)
        for i in range(ss):
            for j in range(ss):
                u = (np.arange(width) + (i + 0.5) / ss) / width
                t = (np.arange(height) + (j + 0.5) / ss) / height
                lon = math.pi * (1.0 - 2.0 * u)
                lat = math.pi * (t - 0.5)
                cl = np.cos(lat)[:, None]
                d = np.stack([cl * np.sin(lon)[None, :],
                              np.broadcast_to(np.sin(lat)[:, None], (height, width)),
                              cl * np.cos(lon)[None, :]], axis=-1)
                acc += self.radiance_map(d.reshape(-1, 3)).reshape(height, width, 3)
        return (acc / (ss * ss)).astype(np.float32)

    def mean_radiance(self) -> np.ndarray:
        """Solid-angle weighted mean radiance (rgb): a uniform dome of the same power."""
        ll = self.latlong()
        w = latlong_solid_angles(ll.shape[1], ll.shape[0])
        return (ll.astype(np.float64) * w[:, None, None]).sum(axis=(0, 1)) / (
            w.sum() * ll.shape[1])

    # -------------------------------------------------------------- importance sampling
    def _distribution(self) -> tuple:
        if self._dist is None:
            ll = self.latlong().astype(np.float64)
            h, w = ll.shape[:2]
            lum = ll @ LUMA
            lum = np.maximum(lum, PDF_FLOOR * max(float(lum.mean()), 1e-30))
            weights = lum * latlong_solid_angles(w, h)[:, None]
            row_sum = weights.sum(axis=1)
            total = row_sum.sum()
            marginal = np.concatenate([[0.0], np.cumsum(row_sum)]) / total
            conditional = np.concatenate([np.zeros((h, 1)), np.cumsum(weights, axis=1)],
                                         axis=1) / row_sum[:, None]
            prob = weights / total
            self._dist = (marginal, conditional, prob)
        return self._dist

    def sample(self, u1: np.ndarray, u2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Directions (N, 3, world) and their solid-angle pdf (N,) for uniform u1, u2 in [0,1):
        u1 picks the row (marginal CDF), u2 the column in it, both remapped inside the texel
        to a uniform (longitude, cos colatitude)."""
        marginal, conditional, prob = self._distribution()
        h, w = prob.shape
        u1 = np.clip(np.asarray(u1, np.float64), 0.0, 1.0 - 1e-12)
        u2 = np.clip(np.asarray(u2, np.float64), 0.0, 1.0 - 1e-12)
        row = np.clip(np.searchsorted(marginal, u1, side="right") - 1, 0, h - 1)
        span = np.maximum(marginal[row + 1] - marginal[row], 1e-300)
        fy = np.clip((u1 - marginal[row]) / span, 0.0, 1.0)
        # Per-row search in one call: row r's CDF shifted to [r, r + 1] keeps it monotone.
        flat = (conditional + np.arange(h)[:, None]).ravel()
        idx = np.searchsorted(flat, u2 + row, side="right") - 1
        col = np.clip(idx - row * (w + 1), 0, w - 1)
        c0, c1 = conditional[row, col], conditional[row, col + 1]
        fx = np.clip((u2 - c0) / np.maximum(c1 - c0, 1e-300), 0.0, 1.0)
        u = (col + fx) / w
        # Uniform in sin(latitude) between the row's edges: constant density in solid angle.
        s0 = np.sin(math.pi * (row / h - 0.5))
        s1 = np.sin(math.pi * ((row + 1) / h - 0.5))
        sy = np.clip(s0 + fy * (s1 - s0), -1.0, 1.0)
        lon = math.pi * (1.0 - 2.0 * u)
        cl = np.sqrt(np.maximum(1.0 - sy * sy, 0.0))
        m = np.stack([cl * np.sin(lon), sy, cl * np.cos(lon)], axis=-1)
        pdf = prob[row, col] / latlong_solid_angles(w, h)[row]
        return m @ self.to_world.T, pdf

    def pdf(self, dirs: np.ndarray) -> np.ndarray:
        """Solid-angle density of :meth:`sample` at world directions (N, 3)."""
        _, _, prob = self._distribution()
        h, w = prob.shape
        u, t = directions_to_latlong(self.to_map(dirs))
        col = np.clip((u * w).astype(np.int64), 0, w - 1)
        row = np.clip((t * h).astype(np.int64), 0, h - 1)
        return prob[row, col] / latlong_solid_angles(w, h)[row]

    # -------------------------------------------------------------- diffuse
    def irradiance_sh(self) -> np.ndarray:
        """(9, 3) cosine-convolved SH coefficients in the map frame (E(n) = sum_i c_i Y_i(n_map),
        Y in :func:`sh_basis` order), projected exactly from the full-resolution lat-long."""
        if self._sh is None:
            ll = self.latlong().astype(np.float64)
            h, w = ll.shape[:2]
            d = latlong_directions(w, h)
            basis = sh_basis(d) * latlong_solid_angles(w, h)[:, None, None]
            coeffs = np.einsum("hwk,hwc->kc", basis, ll)
            self._sh = coeffs * SH_COSINE[:, None]
        return self._sh

    def irradiance(self, normals: np.ndarray) -> np.ndarray:
        """(N, 3) irradiance from the SH9 approximation at world normals (clamped >= 0)."""
        return np.maximum(sh_basis(self.to_map(normals)) @ self.irradiance_sh(), 0.0)

    # -------------------------------------------------------------- specular
    def content_key(self, resolution: int, samples: int, method: str = "numpy") -> str:
        """The cache key: the pixels, the format and every parameter that changes the result
        (not the rotation: the cached data lives in the map frame)."""
        h = hashlib.blake2b(digest_size=16)
        h.update(np.ascontiguousarray(self.pixels).tobytes())
        h.update(repr((self.pixels.shape, self.format, int(resolution), int(samples),
                       _CODE_VERSION, method)).encode())
        return h.hexdigest()

    def prefiltered(self, resolution: int = 256, samples: int = 64,
                    cache: bool = True, levels_fn=None,
                    method: str = "numpy") -> PrefilteredEnvironment:
        """The GGX-prefiltered lat-long mip chain (level 0 ``resolution`` wide, capped at the
        next power of two of the source's lat-long width) and the SH, from the cache under
        ``$HDFX_CACHE_DIR/environments`` when there (``cached``), else computed and stored.
        ``levels_fn(level0, samples)`` computes the chain instead of :func:`prefilter_levels`
        (the GL prefilter, hdfx.passes.dome_prefilter); ``method`` names it in the key."""
        t0 = time.perf_counter()
        width = self.level0_width(resolution)
        key = self.content_key(width, samples, method)
        path = _cache_root() / f"{key}.npz"
        if cache and path.is_file():
            try:
                with np.load(path) as z:
                    n = int(z["n"])
                    levels = [z[f"level{k}"] for k in range(n)]
                    sh = z["sh"]
                if all(np.isfinite(lv).all() for lv in levels) and sh.shape == (9, 3):
                    self._sh = sh
                    return PrefilteredEnvironment(levels, np.linspace(0.0, 1.0, n), sh, key,
                                                  (time.perf_counter() - t0) * 1e3, True)
            except (OSError, ValueError, KeyError):
                pass
        levels = (levels_fn or prefilter_levels)(self.level0(width), samples)
        sh = self.irradiance_sh()
        if cache:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{key}.{os.getpid()}.tmp.npz")
            np.savez(tmp, n=len(levels), sh=sh, **{f"level{k}": lv for k, lv in
                                                   enumerate(levels)})
            os.replace(tmp, path)
        return PrefilteredEnvironment(levels, np.linspace(0.0, 1.0, len(levels)), sh, key,
                                      (time.perf_counter() - t0) * 1e3, False)

    def level0_width(self, resolution: int) -> int:
        """Level-0 width: ``resolution`` rounded to a power of two, no finer than the source's
        lat-long (next power of two), at least 32."""
        want = 1 << max(math.ceil(math.log2(max(int(resolution), 2))), 1)
        src = self.latlong().shape[1]
        have = 1 << math.ceil(math.log2(max(src, 2)))
        return max(min(want, have), 32)

    def level0(self, width: int) -> np.ndarray:
        """The map as a ``width``-wide lat-long: an exact box pyramid of a lat-long source
        2^j times wider, else supersampled lookups."""
        ll = self.latlong()
        src_w = ll.shape[1]
        if src_w == width and ll.shape[0] * 2 == src_w:
            return ll.astype(np.float32)
        if src_w > width and src_w % width == 0 and ll.shape[0] * 2 == src_w and \
                (src_w // width) & (src_w // width - 1) == 0:
            img = ll.astype(np.float64)
            while img.shape[1] > width:
                img = _halve(img)
            return img.astype(np.float32)
        ss = int(min(max(math.ceil(src_w / width), 1), 4))
        return self.resample(width, supersample=ss)


def _halve(img: np.ndarray) -> np.ndarray:
    h, w = img.shape[:2]
    return 0.25 * (img[0:h:2, 0:w:2] + img[1:h:2, 0:w:2] + img[0:h:2, 1:w:2]
                   + img[1:h:2, 1:w:2])


def hammersley(n: int) -> tuple[np.ndarray, np.ndarray]:
    """n points of the 2D Hammersley set: (i + 0.5) / n and the base-2 radical inverse."""
    i = np.arange(n, dtype=np.uint64)
    bits = i.copy()
    bits = ((bits << np.uint64(16)) | (bits >> np.uint64(16))) & np.uint64(0xFFFFFFFF)
    bits = ((bits & np.uint64(0x55555555)) << np.uint64(1)) | ((bits & np.uint64(0xAAAAAAAA))
                                                                >> np.uint64(1))
    bits = ((bits & np.uint64(0x33333333)) << np.uint64(2)) | ((bits & np.uint64(0xCCCCCCCC))
                                                                >> np.uint64(2))
    bits = ((bits & np.uint64(0x0F0F0F0F)) << np.uint64(4)) | ((bits & np.uint64(0xF0F0F0F0))
                                                                >> np.uint64(4))
    bits = ((bits & np.uint64(0x00FF00FF)) << np.uint64(8)) | ((bits & np.uint64(0xFF00FF00))
                                                                >> np.uint64(8))
    return (np.arange(n) + 0.5) / n, bits.astype(np.float64) / 2.0 ** 32


def level_count(width: int) -> int:
    """Levels from ``width`` down to MIN_LEVEL_WIDTH (at least 2)."""
    return max(int(math.log2(max(width // MIN_LEVEL_WIDTH, 1))) + 1, 2)


def split_bright(level0: np.ndarray, max_texels: int = BRIGHT_TEXELS,
                 ratio: float = BRIGHT_RATIO) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split level 0 into a clamped map (luminance at most tau) and the excess of its
    brightest texels: tau = max(ratio x the mean luminance, the luminance of the
    (max_texels + 1)-th brightest texel). Returns (clamped map, excess texel flat indices,
    excess rgb per texel); the excess keeps the texel's colour."""
    h, w = level0.shape[:2]
    px = level0.reshape(-1, 3).astype(np.float64)
    lum = px @ LUMA
    omega = np.repeat(latlong_solid_angles(w, h), w)
    mean = float((lum * omega).sum() / omega.sum())
    tau = ratio * max(mean, 1e-30)
    if len(lum) > max_texels:
        tau = max(tau, float(np.partition(lum, len(lum) - max_texels - 1)[
            len(lum) - max_texels - 1]))
    idx = np.flatnonzero(lum > tau)
    scale = np.ones(len(lum))
    scale[idx] = tau / lum[idx]
    excess = px[idx] * (1.0 - scale[idx])[:, None]
    clamped = (px * scale[:, None]).reshape(h, w, 3)
    return clamped, idx, excess


@dataclass
class PrefilterInputs:
    """What every prefiltered level is computed from (numpy and GL alike): level 0, the box
    pyramid of its clamped map (down to one row), the bright excess as sub-directions and
    their radiance x solid angle, and per output level k >= 1 its (width, height, alpha)."""

    level0: np.ndarray
    chain: list[np.ndarray]
    bright: tuple[np.ndarray, np.ndarray]
    levels: list[tuple[int, int, float]]
    u1: np.ndarray
    u2: np.ndarray


def prefilter_inputs(level0: np.ndarray, samples: int) -> PrefilterInputs:
    level0 = np.asarray(level0, np.float32)
    h0, w0 = level0.shape[:2]
    n = level_count(w0)
    clamped, bright_idx, excess = split_bright(level0)
    chain = [clamped]
    while chain[-1].shape[1] > 1 and chain[-1].shape[0] > 1:
        chain.append(_halve(chain[-1]))
    bright = _bright_points(w0, h0, bright_idx, excess)
    u1, u2 = hammersley(max(int(samples), 1))
    levels = [(max(w0 >> k, 2), max(h0 >> k, 1), max(k / (n - 1), ROUGHNESS_FLOOR) ** 2)
              for k in range(1, n)]
    return PrefilterInputs(level0, chain, bright, levels, u1, u2)


def prefilter_levels(level0: np.ndarray, samples: int) -> list[np.ndarray]:
    """The GGX mip chain of a lat-long level 0 (see the module docstring): filtered
    importance sampling of the clamped map plus the exact lobe-weighted sum over the excess
    of the brightest texels (each as 4 x 4 sub-directions), so a sun of 1e5 costs a few
    hundred texel terms instead of fireflies. The numpy oracle of the GL prefilter
    (hdfx.passes.dome_prefilter)."""
    inp = prefilter_inputs(level0, samples)
    pyramid = _Pyramid(inp.chain)
    out = [inp.level0]
    for w, h, alpha in inp.levels:
        out.append(_prefilter_level(pyramid, w, h, alpha, inp.u1, inp.u2,
                                    inp.bright).astype(np.float32))
    return out


def _bright_points(w0: int, h0: int, idx: np.ndarray, excess: np.ndarray,
                   sub: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """(directions (B sub^2, 3), radiance x solid angle (B sub^2, 3)) of excess texels split
    into sub x sub parts of equal solid angle (uniform in longitude and sin latitude)."""
    if len(idx) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    row, col = idx // w0, idx % w0
    f = (np.arange(sub) + 0.5) / sub
    fu, fv = np.meshgrid(f, f, indexing="xy")
    u = (col[:, None] + fu.ravel()[None, :]) / w0
    s0 = np.sin(math.pi * (row / h0 - 0.5))[:, None]
    s1 = np.sin(math.pi * ((row + 1) / h0 - 0.5))[:, None]
    sy = s0 + fv.ravel()[None, :] * (s1 - s0)
    lon = math.pi * (1.0 - 2.0 * u)
    cl = np.sqrt(np.maximum(1.0 - sy * sy, 0.0))
    dirs = np.stack([cl * np.sin(lon), sy, cl * np.cos(lon)], axis=-1).reshape(-1, 3)
    omega = latlong_solid_angles(w0, h0)[row] / (sub * sub)
    energy = np.repeat(excess * omega[:, None], sub * sub, axis=0)
    return dirs, energy


def _lobe_norm(alpha: float, steps: int = 65536) -> float:
    """int (n.l) D(h) / 4 dl over the hemisphere for n = v: with dl = 4 (v.h) dh, the
    integral of (2 cos^2 - 1) D cos over half vectors within 45 degrees (midpoint rule in
    cos theta_h, exact to ~1e-6 for every alpha >= the floor's)."""
    a2 = alpha * alpha
    c = math.sqrt(0.5) + (1.0 - math.sqrt(0.5)) * (np.arange(steps) + 0.5) / steps
    dd = a2 / (math.pi * ((a2 - 1.0) * c * c + 1.0) ** 2)
    return float(((2.0 * c * c - 1.0) * dd * c).sum() * 2.0 * math.pi
                 * (1.0 - math.sqrt(0.5)) / steps)


def lobe_samples(alpha: float, u1: np.ndarray, u2: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """The GGX lobe's sample directions of one level (tangent space, n = v = +z): (lx, ly,
    lz) of the reflected directions kept (lz > 1e-6), each sample's solid angle omega_s
    (1 / (S pdf), S counting every sample) and the lobe's normalisation E[n.l]; the numpy
    prefilter and the GL one (passes/dome_prefilter.py) use the same set."""
    a2 = alpha * alpha
    # Tangent-space half vectors (GGX D(h) (n.h) sampling) and reflected directions.
    cos_h = np.sqrt((1.0 - u1) / (1.0 + (a2 - 1.0) * u1))
    sin_h = np.sqrt(np.maximum(1.0 - cos_h * cos_h, 0.0))
    phi = 2.0 * math.pi * u2
    hx, hy = sin_h * np.cos(phi), sin_h * np.sin(phi)
    lx, ly, lz = 2.0 * cos_h * hx, 2.0 * cos_h * hy, 2.0 * cos_h * cos_h - 1.0
    keep = lz > 1e-6
    lx, ly, lz, ch = lx[keep], ly[keep], lz[keep], cos_h[keep]
    s_all = len(u1)
    norm = _lobe_norm(alpha)                 # E[n.l] under the sampling density, exactly
    # pdf of l with n = v: D(h) / 4; the sample's solid angle against a level-0 texel's.
    d = a2 / (math.pi * ((a2 - 1.0) * ch * ch + 1.0) ** 2)
    omega_s = 1.0 / (s_all * d / 4.0)
    return lx, ly, lz, omega_s, norm


def _prefilter_level(pyramid: _Pyramid, w: int, h: int, alpha: float,
                     u1: np.ndarray, u2: np.ndarray,
                     bright: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """One output level: per texel direction n (= v), sum_i L(l_i) (n.l_i) / sum_i (n.l_i)
    over GGX-sampled half vectors, each read at its pdf's source level; plus the bright
    excess, weighted by the density the samples follow (D / 4) times n.l and its solid
    angle, over the same normalisation."""
    a2 = alpha * alpha
    lx, ly, lz, omega_s, norm = lobe_samples(alpha, u1, u2)
    h0, w0 = int(pyramid.h[0]), int(pyramid.w[0])
    texel0 = 2.0 * math.pi * math.pi / (w0 * h0)        # times sin(colatitude) at the sample

    dirs = latlong_directions(w, h).reshape(-1, 3)
    # Branchless orthonormal basis around each n (Duff et al. 2017).
    nx, ny, nz = dirs[:, 0], dirs[:, 1], dirs[:, 2]
    sign = np.where(nz >= 0.0, 1.0, -1.0)
    a = -1.0 / (sign + nz)
    b = nx * ny * a
    t = np.stack([1.0 + sign * nx * nx * a, sign * b, -sign * nx], axis=-1)
    bt = np.stack([b, sign + ny * ny * a, -ny], axis=-1)
    out = np.zeros((len(dirs), 3), np.float64)
    per = max(CHUNK // max(len(lz), 1), 1)
    for start in range(0, len(dirs), per):
        sl = slice(start, start + per)
        l = (t[sl, None, :] * lx[None, :, None] + bt[sl, None, :] * ly[None, :, None]
             + dirs[sl, None, :] * lz[None, :, None])
        sin_c = np.sqrt(np.maximum(1.0 - l[..., 1] ** 2, 0.0))
        omega_p = texel0 * np.maximum(sin_c, math.pi / h0)
        lod = 0.5 * np.log2(omega_s[None, :] / omega_p)
        val = pyramid.lookup(l.reshape(-1, 3), lod.reshape(-1)).reshape(l.shape)
        out[sl] = (val * lz[None, :, None]).sum(axis=1) / lz.sum()
    b_dirs, b_energy = bright
    if len(b_dirs):
        per = max(CHUNK // len(b_dirs), 1)
        for start in range(0, len(dirs), per):
            n_ = dirs[start:start + per]
            nl = n_ @ b_dirs.T
            hv = n_[:, None, :] + b_dirs[None, :, :]
            hl2 = np.maximum((hv * hv).sum(axis=-1), 1e-30)
            nh2 = np.maximum((hv * n_[:, None, :]).sum(axis=-1), 0.0) ** 2 / hl2
            dd = a2 / (math.pi * ((a2 - 1.0) * nh2 + 1.0) ** 2)
            wgt = np.where(nl > 0.0, dd * 0.25 * nl, 0.0)
            out[start:start + per] += (wgt @ b_energy) / norm
    return out.reshape(h, w, 3)


# ------------------------------------------------------------------------------ shading twin
def split_sum(f0: np.ndarray, f90: np.ndarray, n_dot_v: np.ndarray, roughness: np.ndarray,
              table: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The dome specular weights of shaders/lights.glsl ``dome_response``: single scattering
    F0 A + F90 B from the split-sum table (materials/dfg.py, bilinear at its texel centres as
    GL samples it) and the multiple-scattering compensation of Fdez-Aguera 2019
    (E_ms = 1 - (A + B), F_avg = F0 + (F90 - F0) / 21, ms = E_ss F_avg E_ms / (1 - F_avg E_ms)),
    which multiplies irradiance / pi, as the multiply-scattered light is nearly diffuse.
    Returns (single, multiple), each shaped like f0 (..., 3)."""
    if table is None:
        from hdfx.materials import dfg

        table = dfg.table()
    size_r, size_mu = table.shape[:2]
    mu = np.clip(np.asarray(n_dot_v, np.float64), 1e-4, 1.0)
    r = np.clip(np.asarray(roughness, np.float64), 0.0, 1.0)
    ab = bilinear(table.astype(np.float64), np.atleast_1d(mu * size_mu),
                  np.atleast_1d(r * size_r)).reshape(np.shape(mu) + (2,))
    f0 = np.asarray(f0, np.float64)
    f90 = np.asarray(f90, np.float64)
    single = f0 * ab[..., :1] + f90 * ab[..., 1:2]
    e_ms = 1.0 - (ab[..., :1] + ab[..., 1:2])
    f_avg = f0 + (f90 - f0) / 21.0
    multiple = single * f_avg * e_ms / np.maximum(1.0 - f_avg * e_ms, 1e-4)
    return single, multiple
