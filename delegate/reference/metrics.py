"""Image error metrics of a GL frame against the reference: HDR-FLIP (NVIDIA's
``flip-evaluator``), its 99th percentile, and relative MSE.

Inputs are the engines' colour AOVs: linear Rec.709, premultiplied RGBA, row 0 on top. They
are composited over black (the alpha is part of the picture: a missing object is an error),
made finite and non-negative, and passed as float32 C-contiguous HxWx3, as the FLIP API needs
(RGBA is silently misread, bad arguments exit the process: ``_checked`` validates first).
HDR-FLIP picks its exposure range from the reference; :class:`Comparer` pins the range of the
first reference it sees so that every setting of a sweep is judged under the same exposures.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

REL_MSE_EPS = 1e-2      # relative MSE: mean((x - r)^2 / (r^2 + eps)), per channel


def _checked(img: np.ndarray, what: str) -> np.ndarray:
    a = np.asarray(img)
    if a.ndim != 3 or a.shape[2] not in (3, 4) or a.shape[0] < 2 or a.shape[1] < 2:
        raise ValueError(f"{what}: expected an HxWx3/4 image, got shape {a.shape}")
    rgb = a[..., :3].astype(np.float64)
    rgb = np.where(np.isfinite(rgb), np.maximum(rgb, 0.0), 0.0)
    return np.ascontiguousarray(rgb, dtype=np.float32)


@dataclass(frozen=True)
class Errors:
    flip_mean: float
    flip_p99: float
    rel_mse: float

    def as_dict(self) -> dict:
        return {"flip_mean": self.flip_mean, "flip_p99": self.flip_p99,
                "rel_mse": self.rel_mse}


def rel_mse(reference: np.ndarray, test: np.ndarray) -> float:
    r, t = _checked(reference, "reference"), _checked(test, "test")
    if r.shape != t.shape:
        raise ValueError(f"image sizes differ: reference {r.shape}, test {t.shape}")
    r64, t64 = r.astype(np.float64), t.astype(np.float64)
    return float(np.mean((t64 - r64) ** 2 / (r64 ** 2 + REL_MSE_EPS)))


class Comparer:
    """Compares images against one reference with pinned HDR-FLIP exposures."""

    def __init__(self, reference: np.ndarray, ppd: float = 67.0) -> None:
        import flip_evaluator as flip

        self._flip = flip
        self.reference = _checked(reference, "reference")
        self.parameters: dict = {"ppd": float(ppd)}
        _, _, used = flip.evaluate(self.reference, self.reference, "HDR", applyMagma=False,
                                   parameters=dict(self.parameters))
        for k in ("startExposure", "stopExposure", "numExposures", "tonemapper"):
            if k in used:
                self.parameters[k] = used[k]

    def errors(self, test: np.ndarray) -> Errors:
        t = _checked(test, "test")
        if t.shape != self.reference.shape:
            raise ValueError(f"image sizes differ: reference {self.reference.shape}, "
                             f"test {t.shape}")
        fmap, mean, _ = self._flip.evaluate(self.reference, t, "HDR", applyMagma=False,
                                            parameters=dict(self.parameters))
        fmap = np.asarray(fmap, np.float64)
        return Errors(flip_mean=float(mean), flip_p99=float(np.percentile(fmap, 99.0)),
                      rel_mse=rel_mse(self.reference, t))

    def error_map(self, test: np.ndarray) -> np.ndarray:
        fmap, _, _ = self._flip.evaluate(self.reference, _checked(test, "test"), "HDR",
                                         applyMagma=False, parameters=dict(self.parameters))
        return np.asarray(fmap, np.float32)
