"""Display transforms for display-referred outputs (PNG, JPEG, TIFF).

hdfx renders scene-linear Rec.709 with premultiplied alpha.  A
:class:`ColorCorrection` turns that into display-encoded values in [0, 1]:

* ``disabled`` — clip to [0, 1] only (the values are written as they are);
* ``sRGB`` — the exact piecewise sRGB encoding (IEC 61966-2-1):
  ``12.92 * x`` for ``x <= 0.0031308``, else ``1.055 * x**(1/2.4) - 0.055``,
  on colours clipped to [0, 1] first;
* ``openColorIO`` — an OCIO display/view transform.  The config is
  ``ocio_config`` if given, else ``$OCIO`` if set, else the PINNED built-in
  ``ocio://studio-config-v4.0.0_aces-v2.0_ocio-v2.5`` (never a ``-latest``
  alias, so images do not change when OCIO is upgraded).  ``display`` and
  ``view`` default to the config's default display and its default view.

The OCIO source colour space (the space hdfx renders in, linear Rec.709) is
chosen by this rule, first match wins:

1. ``source_space`` when given (must exist in the config);
2. role ``scene_linear``, then role ``rendering``, if that space is *verified*
   to be linear Rec.709: its interop id is ``lin_rec709_scene``, or its
   conversion to the ``aces_interchange`` role is the Rec.709 -> ACES2065-1
   matrix;
3. a colour space named (or aliased) ``lin_rec709_scene``,
   ``Linear Rec.709 (sRGB)``, ``lin_rec709_srgb``, ``lin_rec709``,
   ``lin_srgb``, ``Utility - Linear - sRGB`` or ``Utility - Linear - Rec.709``,
   or with interop id ``lin_rec709_scene``, unless verification proves it is
   not Rec.709 — in the studio config this is ``Linear Rec.709 (sRGB)``
   (its ``scene_linear`` role is ACEScg, so step 2 skips it);
4. role ``scene_linear`` then ``rendering`` when the config has no
   ``aces_interchange`` role to verify against: it is *assumed* to be linear
   Rec.709 and :meth:`ColorCorrection.describe` reports
   ``source_space_verified: False``;
5. otherwise :class:`ColorConfigError`.

A bad config, an unknown display, view or source space raise
:class:`ColorConfigError` (an :class:`HdfxError`) listing the valid names;
nothing falls back silently.

Alpha: :meth:`ColorCorrection.apply` divides colour by alpha (where alpha > 0)
before the transform and returns STRAIGHT alpha, which is what PNG stores and
what ``writers.py`` expects for display formats; ``straight_alpha=False``
transforms the premultiplied colour instead (the image composited over
black), for formats that drop alpha such as JPEG.

This module only transforms arrays: it must not read or write image files and
must not be used for EXR output, which stays scene-linear.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from ..errors import ColorConfigError


class _LazyOCIO:
    """PyOpenColorIO, imported on first use: only the openColorIO mode needs it, and its
    import is ~20 ms of every start (README "Start-up and light count")."""

    def __getattr__(self, name: str):
        import PyOpenColorIO

        globals()["ocio"] = PyOpenColorIO
        return getattr(PyOpenColorIO, name)


ocio: Any = _LazyOCIO()

__all__ = [
    "ColorCorrection",
    "srgb_encode",
    "MODES",
    "DEFAULT_OCIO_CONFIG",
]

#: The colour-correction modes (as usdrecord's ``--colorCorrectionMode``).
MODES: tuple[str, ...] = ("disabled", "sRGB", "openColorIO")

#: The built-in config used when neither ``ocio_config`` nor ``$OCIO`` is set.
DEFAULT_OCIO_CONFIG = "ocio://studio-config-v4.0.0_aces-v2.0_ocio-v2.5"

# Largest finite value fed to a transform (+Inf becomes this): the half max.
_LARGE = 65504.0

_REC709_NAMES = (
    "lin_rec709_scene",
    "Linear Rec.709 (sRGB)",
    "lin_rec709_srgb",
    "lin_rec709",
    "lin_srgb",
    "Utility - Linear - sRGB",
    "Utility - Linear - Rec.709",
)
_REC709_INTEROP_ID = "lin_rec709_scene"

# Linear Rec.709 (D65) -> ACES2065-1 (AP0, D60), Bradford adaptation, as in
# the ACES reference configs; columns are the images of R, G and B.
_REC709_TO_AP0 = np.array(
    [
        [0.4397010, 0.3829780, 0.1773350],
        [0.0897923, 0.8134230, 0.0967616],
        [0.0175440, 0.1115440, 0.8707040],
    ]
)
_MATRIX_TOLERANCE = 2e-3


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """The exact piecewise sRGB OETF on values clipped to [0, 1] (NaN -> 0)."""
    x = np.nan_to_num(np.asarray(linear, dtype=np.float64), nan=0.0, posinf=1.0, neginf=0.0)
    x = np.clip(x, 0.0, 1.0)
    encoded = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
    return np.clip(encoded, 0.0, 1.0).astype(np.float32)


def _canonical_mode(mode: str) -> str:
    for known in MODES:
        if str(mode).lower() == known.lower():
            return known
    raise ColorConfigError(f"unknown colour correction mode '{mode}' (use one of: {', '.join(MODES)})")


def _interop_id(colorspace: Any) -> str:
    getter = getattr(colorspace, "getInteropID", None)
    try:
        return getter() if getter else ""
    except Exception:  # older OCIO without interop ids
        return ""


class ColorCorrection:
    """A display transform from linear Rec.709 premultiplied RGBA to display values.

    Build it once per render; :meth:`apply` is then called for every frame
    (the OCIO processor is built in the constructor).
    """

    def __init__(
        self,
        mode: str = "sRGB",
        ocio_config: str | None = None,
        display: str | None = None,
        view: str | None = None,
        source_space: str | None = None,
    ) -> None:
        self.mode: str = _canonical_mode(mode)
        self.config_source: str | None = None
        self.config_name: str | None = None
        self.display: str | None = None
        self.view: str | None = None
        self.source_space: str | None = None
        self.source_space_verified: bool | None = None  # set for openColorIO only
        self._cpu: Any = None

        if self.mode != "openColorIO":
            given = [name for name, value in (("ocio_config", ocio_config), ("display", display),
                                              ("view", view), ("source_space", source_space))
                     if value is not None]
            if given:
                raise ColorConfigError(
                    f"{', '.join(given)} only apply to colour correction mode 'openColorIO', "
                    f"not '{self.mode}'"
                )
            return

        if ocio_config is None:
            env = os.environ.get("OCIO", "").strip()
            ocio_config = env if env else DEFAULT_OCIO_CONFIG
        self.config_source = str(ocio_config)
        if not self.config_source.startswith("ocio://"):
            from ..errors import AssetFileError
            from ..safe_io import check_regular_file

            try:       # never hand OCIO a FIFO or a device: it would block on the read
                check_regular_file(self.config_source, "OCIO config")
            except AssetFileError as exc:
                raise ColorConfigError(f"cannot load {exc}") from None
        try:
            config = ocio.Config.CreateFromFile(self.config_source)
        except Exception as exc:
            raise ColorConfigError(f"cannot load OCIO config '{self.config_source}': {exc}") from None
        self._config = config
        self.config_name = config.getName() or os.path.basename(self.config_source)

        displays = list(config.getDisplays())
        if not displays:
            raise ColorConfigError(f"OCIO config '{self.config_source}' defines no displays")
        if display is None:
            display = config.getDefaultDisplay()
        if display not in displays:
            raise ColorConfigError(
                f"unknown OCIO display '{display}' in config '{self.config_name}' "
                f"(displays: {', '.join(displays)})"
            )
        views = list(config.getViews(display))
        if view is None:
            view = config.getDefaultView(display)
        if view not in views:
            raise ColorConfigError(
                f"unknown OCIO view '{view}' for display '{display}' in config "
                f"'{self.config_name}' (views: {', '.join(views)})"
            )
        self.display = display
        self.view = view
        self.source_space, verdict = self._find_source_space(config, source_space)
        self.source_space_verified = verdict is True

        try:
            processor = config.getProcessor(
                self.source_space, display, view, ocio.TRANSFORM_DIR_FORWARD
            )
            self._cpu = processor.getDefaultCPUProcessor()
        except Exception as exc:
            raise ColorConfigError(
                f"cannot build the OCIO transform '{self.source_space}' -> "
                f"'{display}' / '{view}': {exc}"
            ) from None

    # -- source colour space -------------------------------------------------

    def _is_rec709(self, config: Any, name: str) -> bool | None:
        """True/False when ``name`` can be checked against linear Rec.709, None if not."""
        colorspace = config.getColorSpace(name)
        if colorspace is None:
            return False
        if _interop_id(colorspace) == _REC709_INTEROP_ID:
            return True
        interchange = config.getRoleColorSpace(ocio.ROLE_INTERCHANGE_SCENE) if config.hasRole(
            ocio.ROLE_INTERCHANGE_SCENE) else ""
        if not interchange or config.getColorSpace(interchange) is None:
            return None
        try:
            cpu = config.getProcessor(name, interchange).getDefaultCPUProcessor()
            probe = np.ascontiguousarray(
                np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [2, 0, 0], [0, 0.5, 0]], dtype=np.float32)
            )
            cpu.applyRGB(probe)
        except Exception:
            return None
        matrix = probe[:3].T.astype(np.float64)  # columns = images of R, G, B
        linear = np.allclose(probe[3], 2 * probe[0], atol=1e-4) and np.allclose(
            probe[4], 0.5 * probe[1], atol=1e-4)
        return bool(linear and np.allclose(matrix, _REC709_TO_AP0, atol=_MATRIX_TOLERANCE))

    def _find_source_space(self, config: Any, requested: str | None) -> tuple[str, bool | None]:
        if requested is not None:
            colorspace = config.getColorSpace(requested)
            if colorspace is None:
                names = [cs.getName() for cs in config.getColorSpaces()]
                raise ColorConfigError(
                    f"unknown OCIO colour space '{requested}' in config '{self.config_name}' "
                    f"(colour spaces: {', '.join(names)})"
                )
            return colorspace.getName(), self._is_rec709(config, colorspace.getName())

        roles = []
        for role in (ocio.ROLE_SCENE_LINEAR, ocio.ROLE_RENDERING):
            if config.hasRole(role):
                name = config.getRoleColorSpace(role)
                if name and config.getColorSpace(name) is not None:
                    roles.append(config.getColorSpace(name).getName())

        for name in roles:  # rule 2: a verified role
            if self._is_rec709(config, name):
                return name, True

        candidates = []
        for name in _REC709_NAMES:  # rule 3: a known name or alias, or the interop id
            colorspace = config.getColorSpace(name)
            if colorspace is not None:
                candidates.append(colorspace.getName())
        for colorspace in config.getColorSpaces():
            if _interop_id(colorspace) == _REC709_INTEROP_ID:
                candidates.append(colorspace.getName())
        for name in dict.fromkeys(candidates):
            verdict = self._is_rec709(config, name)
            if verdict is not False:
                return name, verdict

        for name in roles:  # rule 4: an unverifiable role, assumed Rec.709
            if self._is_rec709(config, name) is None:
                return name, None

        raise ColorConfigError(
            f"OCIO config '{self.config_name}' has no linear Rec.709 colour space "
            f"(looked for roles scene_linear/rendering and the names {', '.join(_REC709_NAMES)}); "
            "name one explicitly"
        )

    # -- transform -------------------------------------------------------------

    def apply(self, rgba: np.ndarray, *, straight_alpha: bool = True) -> np.ndarray:
        """Display-encode ``rgba`` (H, W, 4 or 3; premultiplied linear Rec.709).

        Returns a new float32 array of the same shape with values in [0, 1]:
        colour divided by alpha where alpha > 0 (unless ``straight_alpha`` is
        False), transformed, alpha clipped to [0, 1] and otherwise kept.
        NaN becomes 0 and +/-Inf a large finite value before the transform,
        so the result is always finite.
        """
        array = np.asarray(rgba)
        if array.ndim != 3 or array.shape[2] not in (3, 4):
            raise ValueError(f"expected an (H, W, 3|4) array, got shape {array.shape}")
        pixels = np.nan_to_num(array.astype(np.float32, copy=True), nan=0.0, posinf=_LARGE, neginf=-_LARGE)
        pixels = np.clip(pixels, -_LARGE, _LARGE)
        rgb = pixels[:, :, :3]
        alpha = None
        if pixels.shape[2] == 4:
            alpha = np.clip(pixels[:, :, 3], 0.0, 1.0)
            if straight_alpha:
                covered = alpha > 0.0
                safe = np.where(covered, alpha, 1.0)
                rgb = np.where(covered[:, :, np.newaxis], rgb / safe[:, :, np.newaxis], rgb)

        if self.mode == "disabled":
            encoded = np.clip(rgb, 0.0, 1.0)
        elif self.mode == "sRGB":
            encoded = srgb_encode(rgb)
        else:
            buffer = np.ascontiguousarray(rgb, dtype=np.float32).copy()
            self._cpu.applyRGB(buffer)
            encoded = np.clip(np.nan_to_num(buffer, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)

        out = np.empty(pixels.shape, dtype=np.float32)
        out[:, :, :3] = encoded
        if alpha is not None:
            out[:, :, 3] = alpha
        return out

    def describe(self) -> dict[str, Any]:
        """A summary for render statistics: mode, config, display, view, source space."""
        info: dict[str, Any] = {"mode": self.mode}
        if self.mode == "openColorIO":
            info.update(
                config=self.config_name,
                config_source=self.config_source,
                display=self.display,
                view=self.view,
                source_space=self.source_space,
                source_space_verified=self.source_space_verified,
            )
        return info

    def __repr__(self) -> str:
        return f"ColorCorrection({self.describe()!r})"
