"""One image against its baseline: update, missing, size, metrics, report. Shared by
``hdfx_image.check`` and the collected stages."""
from __future__ import annotations

import shlex
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from hdfx.pytest_plugin import images

WRITTEN = "hdfx_baseline_written"       # user_properties keys the terminal summary reads
REPLACED = "hdfx_baseline_replaced"
UNCHANGED = "hdfx_baseline_unchanged"
MISMATCH = "hdfx_baseline_environment"


@dataclass
class CheckContext:
    """Per test item: where reports go, how to name the update command, what to record."""

    nodeid: str
    command: str                      # the pytest command that regenerates this test's baselines
    update: bool
    report_dir: Path
    properties: list                  # the item's user_properties (JUnit XML, xdist-safe)
    environment: dict                 # hdfx:version, hdfx:glRenderer of this session
    notes: list = field(default_factory=list)   # environment notes of passing checks
    last: dict | None = None                    # the errors of the latest comparison
    cleared: bool = False

    @property
    def item_report_dir(self) -> Path:
        return self.report_dir / images.safe_name(self.nodeid)

    def report_folder(self) -> Path:
        folder = self.item_report_dir
        if not self.cleared:
            images.clear_folder(folder)
            self.cleared = True
        return folder


def update_command(nodeid_from_cwd: str) -> str:
    return f"pytest --hdfx-update-baselines {shlex.quote(nodeid_from_cwd)}"


def check(ctx: CheckContext, pixels: np.ndarray, baseline: Path, name: str, *,
          flip: float | None, p99: float | None, rel_mse: float | None, meta: dict,
          baseline_pixels=None, display_baseline: str | None = None) -> str | None:
    """Compare (or with ``ctx.update`` write) one image. Returns None when it passes, else
    the failure message (report files written, properties recorded). ``baseline_pixels``:
    a callable giving the pixels to store instead of ``pixels`` when updating (the
    reference renderer as the baseline source)."""
    shown = display_baseline or str(baseline)
    ctx.last = None
    pixels = np.asarray(pixels, np.float32)
    bad = int(np.count_nonzero(~np.isfinite(pixels)))
    if bad:
        msg = (f"hdfx: image {name!r} has {bad} non-finite pixel value(s) (NaN/inf); "
               f"nothing is compared with {shown}")
        files = images.write_report(ctx.report_folder(), name, f"{ctx.nodeid} [{name}]", msg,
                                    pixels)
        ctx.properties.extend(files.properties(name))
        return f"{msg}; report: {files.listing()}"
    if ctx.update:
        store = pixels if baseline_pixels is None else np.asarray(baseline_pixels(), np.float32)
        existed = baseline.exists()
        was = ""
        if existed:
            try:
                old = images.read_baseline(baseline)
                if old.pixels.shape[:2] == store.shape[:2]:
                    c = images.compare(old.pixels, store, None, None, None)
                    same_maker = all(old.meta.get(k) == meta.get(k) for k in
                                     ("hdfx:version", "hdfx:glRenderer", "hdfx:source"))
                    if c.identical and same_maker:
                        # Not rewritten: the file (and its DateTime) stays as committed.
                        ctx.properties.append((UNCHANGED, shown))
                        return None
                    was = (" (same pixels, new maker)" if c.identical else
                           f" (it differed by FLIP mean {c.errors['flip_mean']:.4f})")
                else:
                    was = (f" (it was {old.pixels.shape[1]}x{old.pixels.shape[0]}, now "
                           f"{store.shape[1]}x{store.shape[0]})")
            except ValueError as exc:
                was = f" ({exc})"
        images.write_baseline(baseline, store, meta)
        ctx.properties.append((REPLACED if existed else WRITTEN, f"{shown}{was}"))
        return None
    if not baseline.exists():
        msg = (f"hdfx: no baseline for image {name!r}: {shown} does not exist. Create it "
               f"with: {ctx.command}")
        files = images.write_report(ctx.report_folder(), name, f"{ctx.nodeid} [{name}]", msg,
                                    pixels, details={"baseline": shown,
                                                     "create with": ctx.command})
        ctx.properties.extend(files.properties(name))
        return f"{msg} (the actual image: {images.shown(files.actual)})"
    try:
        base = images.read_baseline(baseline)
    except ValueError as exc:
        return f"hdfx: {exc}; regenerate it with: {ctx.command}"
    note = images.environment_note(base.meta, ctx.environment)
    details = {"baseline": shown, "baseline made by": base.meta.get("hdfx:renderer", "?"),
               "baseline hdfx version": base.meta.get("hdfx:version", "?"),
               "this session": f"hdfx {ctx.environment.get('hdfx:version')}, GL "
                               f"{ctx.environment.get('hdfx:glRenderer') or '-'}",
               "regenerate with": ctx.command}
    if base.pixels.shape[:2] != pixels.shape[:2]:
        msg = (f"hdfx: image {name!r} is {pixels.shape[1]}x{pixels.shape[0]}, its baseline "
               f"{shown} is {base.pixels.shape[1]}x{base.pixels.shape[0]}"
               + (f"; {note}" if note else "") + f". Regenerate with: {ctx.command}")
        files = images.write_report(ctx.report_folder(), name, f"{ctx.nodeid} [{name}]", msg,
                                    pixels, base.pixels, details=details)
        ctx.properties.extend(files.properties(name))
        return f"{msg}; report: {files.listing()}"
    result = images.compare(base.pixels, pixels, flip, p99, rel_mse)
    ctx.last = dict(result.errors)
    for key, value in result.errors.items():
        ctx.properties.append((f"hdfx_{key}[{name}]", f"{value:.6g}"))
    if result.identical:
        ctx.properties.append((f"hdfx_identical[{name}]", "true"))
    if note:
        ctx.properties.append((f"{MISMATCH}[{name}]", note))
    if not result.over:
        if note:
            ctx.notes.append(f"{name}: {note}; compared anyway ({result.describe()})")
        return None
    msg = (f"hdfx: image {name!r} differs from its baseline {shown}: {result.describe()}"
           + (f"; {note}" if note else ""))
    details.update({k: f"{v:.6g}" for k, v in result.errors.items()})
    files = images.write_report(ctx.report_folder(), name, f"{ctx.nodeid} [{name}]", msg,
                                pixels, base.pixels, result, details)
    ctx.properties.extend(files.properties(name))
    return (f"{msg}\n  report: {files.listing()}\n  if the new image is right, regenerate "
            f"with: {ctx.command}")
