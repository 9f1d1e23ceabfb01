"""Baselines and failure reports: linear EXR baselines beside the tests, compared with the
project's HDR-FLIP metrics (``hdfx.reference.metrics``: pinned exposures from the baseline,
99th percentile, relative MSE), and on a mismatch the expected / actual / FLIP heat-map PNGs
and a small HTML page.

A baseline file records what made it (``hdfx:version``, ``hdfx:glRenderer``,
``hdfx:source``, quality, spp, stage, frame, camera): a baseline from another hdfx version
or GL driver is still compared, and the difference is named in the result (a warning when it
passes, part of the message when it fails), never replaced without
``--hdfx-update-baselines``.
"""
from __future__ import annotations

import html
import os
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

DEFAULT_FLIP = 0.02


def safe_name(text: str) -> str:
    """A file-name-safe version of a test or image name."""
    text = text.replace("::", "--")
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "image"


def color_pixels(image) -> np.ndarray:
    """The (H,W,3|4) colour of a Frame (its ``color`` AOV) or of an array."""
    aovs = getattr(image, "aovs", None)
    a = np.asarray(aovs["color"] if aovs is not None else image)
    if a.ndim != 3 or a.shape[2] not in (3, 4) or a.shape[0] < 2 or a.shape[1] < 2:
        raise ValueError(f"hdfx_image.check: expected a Frame or an HxWx3/4 image, got shape "
                         f"{a.shape}")
    return a


@dataclass
class Baseline:
    path: Path
    pixels: np.ndarray
    meta: dict


def read_baseline(path: Path) -> Baseline:
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise ValueError(f"cannot read baseline {path}: {oiio.geterror()}")
    try:
        spec = inp.spec()
        px = inp.read_image(0, 0, 0, spec.nchannels, oiio.FLOAT)
        if px is None:
            raise ValueError(f"cannot read baseline {path}: {inp.geterror()}")
        meta = {a.name: a.value for a in spec.extra_attribs if a.name.startswith("hdfx:")}
    finally:
        inp.close()
    px = np.asarray(px, np.float32).reshape(spec.height, spec.width, spec.nchannels)
    return Baseline(path, px, meta)


def write_baseline(path: Path, pixels: np.ndarray, meta: dict) -> None:
    """Atomic (temporary name + rename, as every hdfx output): two xdist workers never see a
    half-written baseline."""
    from hdfx.output.writers import write_image

    # Half float, as every hdfx colour EXR: the GL colour targets are fp16, so a GL frame
    # round-trips exactly; a reference render keeps 11 bits of mantissa (FLIP-invisible).
    write_image(str(path), np.asarray(pixels, np.float32), kind="color",
                metadata={k: v for k, v in meta.items() if v is not None})


def environment_note(meta: dict, current: dict) -> str:
    """What differs between the baseline's maker and this session ("" when nothing)."""
    notes = []
    if meta.get("hdfx:version") and meta["hdfx:version"] != current.get("hdfx:version"):
        notes.append(f"hdfx {meta['hdfx:version']} (now {current.get('hdfx:version')})")
    if (meta.get("hdfx:source", "gl") == "gl" and meta.get("hdfx:glRenderer")
            and current.get("hdfx:glRenderer")
            and meta["hdfx:glRenderer"] != current["hdfx:glRenderer"]):
        notes.append(f"GL driver {meta['hdfx:glRenderer']!r} (now "
                     f"{current['hdfx:glRenderer']!r})")
    return ("the baseline was made by " + " and ".join(notes)) if notes else ""


@dataclass
class Comparison:
    errors: dict                      # flip_mean, flip_p99, rel_mse
    limits: dict                      # the same keys, None where not checked
    over: list[str] = field(default_factory=list)
    comparer: object = None
    identical: bool = False           # equal at the baseline's precision: FLIP not run
    fmap: np.ndarray | None = None    # the HDR-FLIP error map

    def describe(self) -> str:
        parts = []
        for key, label in (("flip_mean", "FLIP mean"), ("flip_p99", "FLIP p99"),
                           ("rel_mse", "relative MSE")):
            v, lim = self.errors[key], self.limits.get(key)
            if lim is None:
                parts.append(f"{label} {v:.4f}")
            else:
                parts.append(f"{label} {v:.4f} {'>' if key in self.over else '<='} "
                             f"tolerance {lim:g}")
        return ", ".join(parts)


HALF_MAX = 65504.0


def at_baseline_precision(pixels: np.ndarray) -> np.ndarray:
    """``pixels`` rounded to half float, the precision baselines are stored at (finite
    values clipped to the half range, so nothing becomes inf)."""
    a = np.asarray(pixels, np.float32)
    return np.clip(a, -HALF_MAX, HALF_MAX).astype(np.float16).astype(np.float32)


def compare(expected: np.ndarray, actual: np.ndarray, flip: float | None,
            p99: float | None, rel_mse: float | None) -> Comparison:
    """The project's metrics (``hdfx.reference.metrics.Comparer``: HDR-FLIP with the
    exposures pinned from the baseline, its 99th percentile, relative MSE) of ``actual``
    at the baseline's precision against ``expected``. When the two are equal there (a
    deterministic render of an unchanged stage) every error is exactly 0 and FLIP, ~1 s
    per 160 px image on a 2-core llvmpipe machine, is not run."""
    from hdfx.reference.metrics import Comparer
    from hdfx.reference.metrics import rel_mse as metrics_rel_mse

    limits = {"flip_mean": flip, "flip_p99": p99, "rel_mse": rel_mse}
    actual = at_baseline_precision(actual)
    exp = np.asarray(expected, np.float32)
    if exp.shape[:2] == actual.shape[:2] and np.array_equal(exp[..., :3], actual[..., :3]) \
            and (exp.shape[2] < 4 or actual.shape[2] < 4
                 or np.array_equal(exp[..., 3], actual[..., 3])):
        return Comparison({"flip_mean": 0.0, "flip_p99": 0.0, "rel_mse": 0.0}, limits,
                          identical=True)
    # One FLIP evaluation for the errors and the heat map (Comparer.errors' mean and 99th
    # percentile are those of its error map).
    comparer = Comparer(expected)
    fmap = comparer.error_map(actual)
    e = {"flip_mean": float(np.mean(fmap, dtype=np.float64)),
         "flip_p99": float(np.percentile(fmap, 99.0)),
         "rel_mse": metrics_rel_mse(expected, actual)}
    over = [k for k, lim in limits.items() if lim is not None and not e[k] <= lim]
    return Comparison(e, limits, over, comparer, fmap=fmap)


# ---------------------------------------------------------------------- report files
def _display(rgb: np.ndarray) -> np.ndarray:
    from hdfx.output.color import srgb_encode

    return srgb_encode(np.asarray(rgb, np.float64)[..., :3])


def _heat(fmap: np.ndarray) -> np.ndarray:
    from matplotlib import colormaps

    f = np.asarray(fmap, np.float64)
    f = f.reshape(f.shape[:2])                  # flip-evaluator's map is (H, W, 1)
    return np.asarray(colormaps["magma"](np.clip(f, 0.0, 1.0))[..., :3], np.float32)


def shown(path: Path) -> str:
    """``path`` relative to the working folder when it lies inside it (messages), else as
    it is; JUnit properties keep the absolute paths."""
    try:
        rel = os.path.relpath(path)
    except ValueError:
        return str(path)
    return str(path) if rel.startswith("..") else rel


@dataclass
class ReportFiles:
    expected: Path | None
    actual: Path
    flip: Path | None
    page: Path

    def listing(self) -> str:
        parts = [f"expected {shown(self.expected)}" if self.expected else None,
                 f"actual {shown(self.actual)}",
                 f"FLIP map {shown(self.flip)}" if self.flip else None,
                 f"page {shown(self.page)}"]
        return ", ".join(p for p in parts if p)

    def properties(self, name: str) -> list[tuple[str, str]]:
        out = [(f"hdfx_report[{name}]", str(self.page)), (f"hdfx_actual[{name}]", str(self.actual))]
        if self.expected:
            out.append((f"hdfx_expected[{name}]", str(self.expected)))
        if self.flip:
            out.append((f"hdfx_flip_map[{name}]", str(self.flip)))
        return out


def write_report(folder: Path, name: str, title: str, message: str, actual: np.ndarray,
                 expected: np.ndarray | None = None, comparison: Comparison | None = None,
                 details: dict | None = None) -> ReportFiles:
    """PNGs (sRGB, composited over black) and ``<name>.html`` in ``folder``."""
    from hdfx.output.writers import write_image

    folder.mkdir(parents=True, exist_ok=True)
    stem = safe_name(name)
    files = ReportFiles(None, folder / f"{stem}.actual.png", None, folder / f"{stem}.html")
    write_image(str(files.actual), _display(actual), kind="color")
    if expected is not None:
        files.expected = folder / f"{stem}.expected.png"
        write_image(str(files.expected), _display(expected), kind="color")
    if comparison is not None and comparison.fmap is not None:
        files.flip = folder / f"{stem}.flip.png"
        write_image(str(files.flip), _heat(comparison.fmap), kind="color")
    h, w = actual.shape[:2]
    scale = max(1, min(4, 480 // max(w, 1)))
    style = (f"img{{width:{w * scale}px;height:{h * scale}px;image-rendering:pixelated;"
             f"border:1px solid #888}}td{{padding:4px;vertical-align:top}}"
             f"body{{font-family:sans-serif}}pre{{white-space:pre-wrap}}")
    cells = []
    for label, p in (("expected (baseline)", files.expected), ("actual", files.actual),
                     ("HDR-FLIP error (magma, 0..1)", files.flip)):
        if p is not None:
            cells.append(f"<td><div>{html.escape(label)}</div><img src=\"{html.escape(p.name)}\">"
                         f"</td>")
    rows = "".join(f"<tr><th align=left>{html.escape(str(k))}</th><td>{html.escape(str(v))}"
                   f"</td></tr>" for k, v in (details or {}).items())
    files.page.write_text(
        f"<!doctype html><meta charset=utf-8><title>{html.escape(title)}</title>"
        f"<style>{style}</style><h1>{html.escape(title)}</h1><pre>{html.escape(message)}</pre>"
        f"<table><tr>{''.join(cells)}</tr></table><table>{rows}</table>\n", encoding="utf-8")
    return files


def clear_folder(folder: Path) -> None:
    """Remove one test's report folder (its files from an earlier run)."""
    if folder.is_dir():
        shutil.rmtree(folder, ignore_errors=True)


def write_index(report_dir: Path, pages: list[tuple[str, str, str]]) -> Path:
    """``index.html``: one line per failing image of the session (test id, name, page)."""
    report_dir.mkdir(parents=True, exist_ok=True)
    rows = "".join(
        f"<li><a href=\"{html.escape(os.path.relpath(page, report_dir))}\">"
        f"{html.escape(test)} [{html.escape(name)}]</a></li>" for test, name, page in pages)
    index = report_dir / "index.html"
    index.write_text(f"<!doctype html><meta charset=utf-8><title>hdfx image report</title>"
                     f"<h1>hdfx: {len(pages)} failing image(s)</h1><ul>{rows}</ul>\n",
                     encoding="utf-8")
    return index
