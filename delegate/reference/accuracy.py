"""``hdfx bench accuracy STAGE``: what each GL quality knob costs and buys.

1. The reference: two renders of the frame with different seeds (``spp`` each); their mean
   is the converged answer, their disagreement the noise floor (the error of a single
   ``spp`` render against an independent one: the floor of the mean is ~1/sqrt(2) lower).
2. For each knob, every value with all other knobs at their best: a fresh engine, one
   warm-up render (compiles, uploads), then the median ms of ``runs`` renders of the same
   frame (the frame range prepared as for the CLI), and the errors of its image against the
   reference (mean HDR-FLIP with exposures pinned by the reference, 99th-percentile FLIP,
   relative MSE). The presets of ``hdfx.quality`` are measured the same way.
3. Files: JSON (everything), CSV (one row per setting), a Markdown table, and a PNG plot of
   error against ms (log-log) with the Pareto front marked.

Knobs a machine cannot offer (8x MSAA on llvmpipe) are listed as skipped, never faked.
"""
from __future__ import annotations

import csv
import json
import os
import statistics
import time
from dataclasses import dataclass, field, replace

import numpy as np

#: (knob, RenderSettings field, values swept, best value); "max" = the largest the driver has.
KNOBS: tuple[tuple[str, str, tuple, object], ...] = (
    ("anti-aliasing (MSAA samples)", "samples", (1, 4, 8, 16), "max"),
    # Best at 1 so the sweep stays affordable (each row pays N^2 the per-pixel work); its
    # rows show what 2 and 3 buy, the presets row what `final` (3, without MSAA) does.
    ("supersampling (texels a side per pixel, box-resolved)", "supersample", (1, 2, 3), 1),
    # Best at 1: on llvmpipe 2x-16x anisotropy multiplies a textured frame's cost ~20-600x
    # (README), which would make every other row of the sweep unaffordable; its own rows
    # still show what 2x and 4x buy.
    ("anisotropic filtering", "anisotropy", (1.0, 2.0, 4.0), 1.0),
    # None: the automatic resolution (the presets' choice), sized by shadow_texels.
    ("shadow-map resolution", "shadow_resolution", (None, 256, 512, 1024, 2048, 4096), None),
    ("shadow-map texels per pixel (automatic resolution)", "shadow_texels", (2.0, 4.0),
     4.0),
    ("shadow filter", "shadow_filter", ("pcf", "pcss"), "pcss"),
    ("texture LOD bias", "texture_lod_bias", (0.0, -0.5, -1.0), -0.5),
    ("texture size cap", "texture_max_size", (64, 128, 256, 512, None), None),
    ("texture size", "texture_size", ("auto", "full"), "full"),
    ("dome prefilter samples", "dome_prefilter_samples", (8, 16, 32, 64, 128), 128),
    ("dome prefilter resolution", "dome_resolution", (64, 128, 256, 512), 512),
    ("colour target precision", "color_target", ("f2", "f4"), "f4"),
    ("transparency", "transparency", ("sorted", "oit"), "sorted"),
    ("dome occlusion", "dome_occlusion", ("none", "ssao", "shadowmaps", "volume"), "volume"),
    ("dome shadow-map directions (dome_occlusion shadowmaps)", "dome_shadow_directions",
     (4, 8, 16), 8),
    ("dome volume directions (dome_occlusion volume)", "dome_volume_directions",
     (32, 64, 128), 64),
    ("dome volume points (dome_occlusion volume)", "dome_volume_cells",
     (8192, 32768, 131072), 32768),
    ("dome volume specular visibility (dome_occlusion volume)", "dome_specular_occlusion",
     ("cosine", "glossy"), "glossy"),
    ("split-sum DFG: table lookup vs analytic", "dfg", ("table", "analytic"), "table"),
    ("area-light approximation (sphere lights)", "area_lights", ("area", "point"), "area"),
    ("area-light specular (LTC vs representative point)", "area_specular", ("point", "auto", "ltc"), "ltc"),
    ("post-process anti-aliasing", "post_aa", ("none", "fxaa"), "none"),
    # Best "off": the published kernel over-widens the sample shot's small glossy objects
    # (README "Accuracy and cost", specular anti-aliasing).
    ("specular anti-aliasing (projected-space NDF filtering)", "specular_aa", ("off", "on"),
     "off"),
    ("shading path", "shading_path", ("deferred", "forward"), "forward"),
)

#: Knobs the issue names that hdfx does not have as alternatives yet (reported, not faked).
NOT_AVAILABLE = (
    ("area-light approximation (rect, disk, cylinder)",
     "one model only (exact polygon form factor + representative point); sphere lights have "
     "a point alternative"),
)


@dataclass
class Row:
    knob: str
    field: str
    value: object
    ms: float
    ms_runs: list[float]
    errors: dict
    best: bool = False
    pareto: bool = False
    note: str = ""

    def label(self) -> str:
        return f"{self.field}={self.value}"


@dataclass
class AccuracyReport:
    stage: str
    frame: float | None
    width: int
    height: int
    spp: int
    reference_ms: float
    noise_floor: dict
    best: dict
    rows: list[Row] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)
    gl_renderer: str = ""
    deactivated: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"stage": self.stage, "frame": self.frame, "width": self.width,
                "height": self.height, "reference_spp_per_seed": self.spp,
                "reference_ms_per_seed": self.reference_ms, "noise_floor": self.noise_floor,
                "best": {k: v for k, v in self.best.items()}, "gl_renderer": self.gl_renderer,
                "deactivated": self.deactivated,
                "rows": [r.__dict__ for r in self.rows],
                "skipped": [{"setting": a, "why": b} for a, b in self.skipped]}


def _settings_best(max_samples: int):
    from hdfx.engine import RenderSettings

    best = {}
    for _knob, fld, _values, b in KNOBS:
        best[fld] = max_samples if b == "max" else b
    return RenderSettings(**best)


def _open(stage: str, deactivate: tuple[str, ...]):
    """The stage, with ``deactivate`` prims switched off in its session layer (to isolate
    one error source, e.g. a light the GL path approximates badly)."""
    if not deactivate:
        return stage
    from hdfx.errors import HdfxError
    from hdfx.usd.stage import open_stage
    from pxr import Usd

    st = open_stage(stage, None)
    with Usd.EditContext(st, st.GetSessionLayer()):
        for path in deactivate:
            prim = st.GetPrimAtPath(path)
            if not prim:
                raise HdfxError(f"--deactivate: {path} is not a prim of {stage}")
            prim.SetActive(False)
    return st


def _measure(stage, settings, frame, camera, width, height, runs, deactivate=()):
    """(median ms, all ms, colour) of ``runs`` renders after one warm-up, fresh engine."""
    from hdfx.engine import Engine

    eng = Engine(settings=settings)
    try:
        eng.open(_open(stage, deactivate))
        eng.prepare_range([frame], camera=camera, width=width, height=height)
        eng.render(frame, camera=camera, width=width, height=height)       # warm-up
        ms, img = [], None
        for _ in range(runs):
            t0 = time.perf_counter()
            f = eng.render(frame, camera=camera, width=width, height=height)
            ms.append((time.perf_counter() - t0) * 1e3)
            img = f.aovs["color"]
        return statistics.median(ms), ms, img, eng.gl.renderer, eng.gl.max_samples
    finally:
        eng.close()


def run_accuracy(stage: str, frame: float | None = None, camera: str | None = None,
                 width: int = 320, height: int | None = None, spp: int = 64, runs: int = 3,
                 out_dir: str = "accuracy", knobs: tuple | None = None, seed: int = 0,
                 presets: bool = True, log=print, reference: tuple | None = None,
                 deactivate: tuple[str, ...] = ()) -> AccuracyReport:
    from hdfx.engine import Engine, RenderSettings
    from hdfx.quality import PRESETS, apply_preset
    from hdfx.reference.metrics import Comparer

    os.makedirs(out_dir, exist_ok=True)
    eng = Engine(settings=RenderSettings())
    try:
        eng.open(_open(stage, deactivate))
        if camera is None:      # the stage's render settings camera, like the CLI's flag
            path = eng.stage.GetMetadata("renderSettingsPrimPath") or "/Render/Settings"
            rs = eng.delegate.render_settings(path)
            if rs and rs.get("camera"):
                camera = rs["camera"]
        if frame is None:
            frame = eng.delegate.frame_range()[0]
        max_samples = eng.gl.max_samples
    finally:
        eng.close()
    if reference is None:       # content-cached under $HDFX_CACHE_DIR/reference
        from hdfx.reference.budget import cached_reference

        a, b, ref_ms = cached_reference(stage, tuple(("deactivate", p) for p in deactivate),
                                        frame, camera, width, height, spp, seed, log=log)
        np.savez_compressed(os.path.join(out_dir, "reference_seeds.npz"), a=a, b=b,
                            ms=ref_ms, spp=spp)
    else:       # (seed a, seed b, ms per seed): a reference kept from an earlier run
        a, b, ref_ms = reference
    height, width = a.shape[:2]
    reference = 0.5 * (a + b)
    comparer = Comparer(reference)
    floor = Comparer(a).errors(b).as_dict()
    log(f"reference: {spp} spp x 2 seeds at {width}x{height}, {ref_ms / 1e3:.1f} s per seed; "
        f"noise floor (seed vs seed) FLIP {floor['flip_mean']:.4f}")
    _write_exr(os.path.join(out_dir, "reference.exr"), reference)

    best = _settings_best(max_samples)
    report = AccuracyReport(stage, frame, width, height, spp, ref_ms, floor,
                            dict(best.__dict__), gl_renderer="", deactivated=list(deactivate))
    chosen = KNOBS if knobs is None else tuple(k for k in KNOBS if k[1] in knobs)
    measured: dict = {}
    for knob, fld, values, b in chosen:
        best_value = max_samples if b == "max" else b
        for value in values:
            if fld == "samples" and value > max_samples:
                report.skipped.append((f"{fld}={value}", f"the driver offers at most "
                                                         f"{max_samples} samples"))
                continue
            settings = replace(best, **{fld: value})
            key = tuple(sorted(settings.__dict__.items(), key=lambda kv: kv[0]))
            if key in measured:
                med, all_ms, errs = measured[key]
            else:
                med, all_ms, img, renderer, _ = _measure(stage, settings, frame, camera,
                                                         width, height, runs, deactivate)
                errs = comparer.errors(img).as_dict()
                measured[key] = (med, all_ms, errs)
                report.gl_renderer = renderer
            report.rows.append(Row(knob, fld, value, med, all_ms, errs,
                                   best=value == best_value))
            log(f"  {fld}={value!s:8} {med:8.1f} ms  FLIP {errs['flip_mean']:.4f}  "
                f"p99 {errs['flip_p99']:.3f}  relMSE {errs['rel_mse']:.4g}")
    if presets:
        for name in PRESETS:
            settings = apply_preset(RenderSettings(), name)
            med, all_ms, img, _r, _ = _measure(stage, settings, frame, camera, width, height,
                                               runs, deactivate)
            errs = comparer.errors(img).as_dict()
            report.rows.append(Row("quality preset", "quality", name, med, all_ms, errs))
            log(f"  quality={name:8} {med:8.1f} ms  FLIP {errs['flip_mean']:.4f}")
        # The RenderSettings defaults (no --quality), measured the same way.
        med, all_ms, img, _r, _ = _measure(stage, RenderSettings(), frame, camera, width,
                                           height, runs, deactivate)
        errs = comparer.errors(img).as_dict()
        report.rows.append(Row("quality preset", "quality", "default", med, all_ms, errs))
        log(f"  quality=default  {med:8.1f} ms  FLIP {errs['flip_mean']:.4f}")
    report.skipped += list(NOT_AVAILABLE)
    _mark_pareto(report.rows)
    write_report(report, out_dir)
    return report


def _mark_pareto(rows: list[Row]) -> None:
    """A setting is on the front when no other is both faster and more accurate."""
    pts = [(r.ms, r.errors["flip_mean"]) for r in rows]
    for r, (ms, err) in zip(rows, pts):
        r.pareto = not any((m <= ms and e <= err) and (m < ms or e < err) for m, e in pts)


def _write_exr(path: str, rgba: np.ndarray) -> None:
    from hdfx.output.writers import write_image

    write_image(path, rgba.astype(np.float32), kind="color")


def write_report(report: AccuracyReport, out_dir: str) -> dict:
    """accuracy.json, accuracy.csv, accuracy.md and accuracy.png in ``out_dir``."""
    paths = {k: os.path.join(out_dir, f"accuracy.{k}") for k in ("json", "csv", "md", "png")}
    with open(paths["json"] + ".tmp", "w") as f:
        json.dump(report.as_dict(), f, indent=1, default=str)
    os.replace(paths["json"] + ".tmp", paths["json"])
    with open(paths["csv"] + ".tmp", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["knob", "setting", "value", "median_ms", "flip_mean", "flip_p99",
                    "rel_mse", "best", "pareto"])
        for r in report.rows:
            w.writerow([r.knob, r.field, r.value, f"{r.ms:.2f}", f"{r.errors['flip_mean']:.5f}",
                        f"{r.errors['flip_p99']:.5f}", f"{r.errors['rel_mse']:.6g}", r.best,
                        r.pareto])
    os.replace(paths["csv"] + ".tmp", paths["csv"])
    with open(paths["md"] + ".tmp", "w") as f:
        f.write(markdown_table(report))
    os.replace(paths["md"] + ".tmp", paths["md"])
    plot(report, paths["png"])
    return paths


def markdown_table(report: AccuracyReport) -> str:
    fl = report.noise_floor
    off = (f" with {', '.join(report.deactivated)} deactivated" if report.deactivated
           else "")
    lines = [f"Stage `{os.path.basename(report.stage)}`{off}, frame {report.frame}, "
             f"{report.width}x{report.height}, GL: {report.gl_renderer}. Reference: "
             f"{report.spp} spp x 2 seeds ({report.reference_ms / 1e3:.1f} s per seed); "
             f"noise floor FLIP {fl['flip_mean']:.4f} (p99 {fl['flip_p99']:.3f}, relMSE "
             f"{fl['rel_mse']:.3g}). Each row: that setting, every other knob at its best "
             f"(**bold**); * = on the Pareto front.", "",
             "| knob | setting | median ms | mean FLIP | p99 FLIP | rel. MSE |",
             "|---|---|---:|---:|---:|---:|"]
    for r in report.rows:
        v = f"**{r.value}**" if r.best else str(r.value)
        star = " *" if r.pareto else ""
        lines.append(f"| {r.knob} | {r.field} = {v}{star} | {r.ms:.1f} | "
                     f"{r.errors['flip_mean']:.4f} | {r.errors['flip_p99']:.3f} | "
                     f"{r.errors['rel_mse']:.4g} |")
    if report.skipped:
        lines += ["", "Not measured:"] + [f"- {a}: {b}" for a, b in report.skipped]
    return "\n".join(lines) + "\n"


def plot(report: AccuracyReport, path: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5.5), dpi=110)
    knobs = list(dict.fromkeys(r.knob for r in report.rows))
    cmap = plt.get_cmap("tab20")
    markers = "osD^vP*X<>"
    for k, knob in enumerate(knobs):
        rs = [r for r in report.rows if r.knob == knob]
        ax.scatter([r.ms for r in rs], [r.errors["flip_mean"] for r in rs], s=28,
                   color=cmap(k % 20), marker=markers[k % len(markers)], label=knob,
                   zorder=3)
        for r in rs:
            ax.annotate(str(r.value), (r.ms, r.errors["flip_mean"]), fontsize=6,
                        xytext=(3, 2), textcoords="offset points")
    front = sorted((r for r in report.rows if r.pareto), key=lambda r: r.ms)
    if front:
        ax.plot([r.ms for r in front], [r.errors["flip_mean"] for r in front], "k--", lw=1,
                label="Pareto front", zorder=2)
    floor = report.noise_floor["flip_mean"]
    ax.axhline(floor, color="grey", lw=0.8, ls=":", label="reference noise floor")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("median ms per frame (GL)")
    ax.set_ylabel("mean HDR-FLIP vs reference")
    ax.set_title(f"{os.path.basename(report.stage)}: accuracy vs cost")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path + ".tmp.png")
    plt.close(fig)
    os.replace(path + ".tmp.png", path)
