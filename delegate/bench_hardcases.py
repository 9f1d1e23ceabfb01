"""``hdfx bench hardcases``: the hard-case corpus (usd_scenes/hard_cases) on the GL path at
every ``--quality`` preset and on the reference renderer, one row per case and property.

The corpus is data: ``usd_scenes/hard_cases/build.py`` writes the stages and
``cases.json``, which says for every case what must hold (a closed form, a bound, equality
to a twin stage, continuity across frames, the GL image against the reference within the
preset's FLIP budget, ...). This module renders a case and evaluates those checks; it never
decides what the right answer is. tests/test_hard_case_corpus.py asserts the same rows.

Every case also gets two checks of its own: every AOV finite, and the colour within
[0, half max] as the EXR stores it (written through output/writers.py, read back through
OpenImageIO).
"""
from __future__ import annotations

import json
import math
import os
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

HALF_MAX = 65504.0
RENDERERS = ("draft", "preview", "final", "reference")
AOV_NAMES = ("color", "depth", "normal", "primId")


@dataclass
class Row:
    case: str
    renderer: str
    property: str
    measured: float
    bound: str
    passed: bool
    detail: str = ""

    def message(self) -> str:
        return (f"hard case {self.case!r} on {self.renderer}: property {self.property!r} "
                f"failed: measured {self.measured:.6g}, bound {self.bound}"
                + (f" ({self.detail})" if self.detail else ""))


def corpus_dir(path: str | os.PathLike | None = None) -> Path:
    """The corpus folder: ``path``, else $HDFX_HARDCASES, else the source tree's."""
    if path is None:
        path = os.environ.get("HDFX_HARDCASES")
    if path is None:
        import hdfx
        path = Path(hdfx.__file__).resolve().parents[1] / "usd_scenes" / "hard_cases"
    p = Path(path)
    if not (p / "cases.json").is_file():
        from hdfx.errors import HdfxError
        raise HdfxError(f"{p}: no cases.json (build it with usd_scenes/hard_cases/build.py)")
    return p


def load_cases(path=None) -> list[dict]:
    with open(corpus_dir(path) / "cases.json") as f:
        return json.load(f)["cases"]


# ----------------------------------------------------------------------------- regions
def region_mask(case: dict, check: dict, color: np.ndarray) -> np.ndarray:
    h, w = color.shape[:2]
    name = check.get("region", "all")
    m = np.zeros((h, w), bool)
    if name == "all":
        m[:] = True
    elif name == "centre":
        m[h * 3 // 8:h * 5 // 8, w * 3 // 8:w * 5 // 8] = True
    elif name == "centre1":                 # the middle pixel of an odd-sized image
        m[h // 2, w // 2] = True
    elif name == "centre4":
        m[h // 2 - 1:h // 2 + 1, w // 2 - 1:w // 2 + 1] = True
    elif name == "covered":
        m = color[..., 3] > 0.999
    elif name.startswith("ball"):           # inside that fraction of a unit ball's radius
        frac = float(name[4:])
        yy, xx = np.mgrid[0:h, 0:w]
        r_px = w / 2.5                      # the corpus' orthographic camera: 2.5 units
        m = np.hypot(xx + 0.5 - w / 2, yy + 0.5 - h / 2) <= frac * r_px
    elif name == "box":
        x0, y0, x1, y1 = check["box"]
        m[int(round(y0 * h)):int(round(y1 * h)), int(round(x0 * w)):int(round(x1 * w))] = True
    else:
        raise ValueError(f"case {case['name']}: unknown region {name!r}")
    return m


def statistic(stat: str, color: np.ndarray, mask: np.ndarray) -> float:
    rgb = color[..., :3].astype(np.float64)
    if stat == "coverage":
        return float(color[..., 3].astype(np.float64)[mask].sum())
    if stat == "maxdev":                       # returned with the value subtracted later
        return float("nan")
    v = rgb[mask]
    if v.size == 0:
        return float("nan")
    lum = v.mean(axis=1)
    return float({"mean": lum.mean, "max": lambda: v.max(), "min": lambda: v.min(),
                  "median": lambda: np.median(lum), "std": lum.std,
                  "sum": lum.sum}[stat]())


# ----------------------------------------------------------------------------- renders
class CorpusRunner:
    """Renders corpus cases on one GL context; reference renders are cached per stage."""

    def __init__(self, corpus=None, gl=None, threads: int = 2):
        self.corpus = corpus_dir(corpus)
        self._own_gl = gl is None
        if gl is None:
            from hdfx.gl.context import create_context
            gl = create_context()
        self.gl = gl
        self.threads = threads
        self._ref: dict = {}
        self._tmp = tempfile.TemporaryDirectory(prefix="hdfx-hardcases-")
        self.warnings: dict[str, list[str]] = {}

    def close(self) -> None:
        self._tmp.cleanup()
        if self._own_gl:
            self.gl.release()

    def _settings(self, case, renderer, extra=None):
        from hdfx.engine import RenderSettings
        from hdfx.quality import apply_preset

        base = RenderSettings(**{**case.get("settings", {}), **(extra or {})})
        if renderer == "reference":
            from dataclasses import replace
            return replace(base, samples=1)
        keep = frozenset((extra or {}).keys()) | frozenset(case.get("settings", {}).keys())
        return apply_preset(base, renderer, keep=keep)

    def frames_of(self, case, renderer) -> list:
        frames = case.get("frames") or [None]
        if renderer == "reference" and case.get("ref_frames"):
            frames = case["ref_frames"]
        return frames

    def render(self, case, renderer, stage=None, extra=None, seed=1, frames=None) -> list[dict]:
        """AOV dicts of the case's frames (or ``frames``)."""
        from hdfx.engine import Engine

        stage = str(self.corpus / (stage or case["stage"]))
        frames = frames if frames is not None else self.frames_of(case, renderer)
        key = (stage, renderer, json.dumps(extra, sort_keys=True), seed, tuple(frames),
               case["width"], case["height"], case.get("camera", "/cam"), case["spp"])
        if renderer == "reference" and key in self._ref:
            return self._ref[key]
        w, h, cam = case["width"], case["height"], case.get("camera", "/cam")
        engine = Engine(gl=self.gl, settings=self._settings(case, renderer, extra))
        try:
            engine.open(stage)
            out = []
            if renderer == "reference":
                from hdfx.reference.integrator import ReferenceRenderer
                ref = ReferenceRenderer(engine, threads=self.threads)
                for t in frames:
                    out.append(ref.render(t, camera=cam, width=w, height=h, spp=case["spp"],
                                          seed=seed, aovs=AOV_NAMES).aovs)
            else:
                engine.prepare_range(frames, camera=cam, width=w, height=h)
                for t in frames:
                    out.append(engine.render(t, camera=cam, width=w, height=h,
                                             aovs=AOV_NAMES).aovs)
            self.warnings[stage] = list(engine.warnings)
        finally:
            engine.close()
        if renderer == "reference":
            self._ref[key] = out
        return out

    # ------------------------------------------------------------------- checks
    def run(self, case: dict, renderer: str) -> list[Row]:
        imgs = self.render(case, renderer)
        frames = self.frames_of(case, renderer)
        rows = [self._finite(case, renderer, imgs), self._exr_range(case, renderer, imgs)]
        for check in case["checks"]:
            row = self._check(case, renderer, check, imgs, frames)
            if row is not None:
                rows.append(row)
        return rows

    def _finite(self, case, renderer, imgs) -> Row:
        bad = sum(int((~np.isfinite(a)).sum()) for im in imgs for a in im.values())
        return Row(case["name"], renderer, "every AOV finite", bad, "== 0", bad == 0,
                   "non-finite values over " + ", ".join(AOV_NAMES))

    def _exr_range(self, case, renderer, imgs) -> Row:
        import OpenImageIO as oiio

        from hdfx.output.writers import write_image

        lo, hi, bad = math.inf, -math.inf, 0
        path = os.path.join(self._tmp.name, f"{case['name']}.{renderer}.exr")
        for im in imgs:
            write_image(path, im["color"], kind="color")
            buf = oiio.ImageBuf(path)
            px = buf.get_pixels(oiio.FLOAT)
            if px is None:
                raise RuntimeError(f"cannot read back {path}: {oiio.geterror()}")
            rgb = px[..., :3]
            bad += int((~np.isfinite(rgb)).sum())
            finite = rgb[np.isfinite(rgb)]
            if finite.size:
                lo, hi = min(lo, float(finite.min())), max(hi, float(finite.max()))
        measured = hi if bad == 0 else math.inf
        ok = bad == 0 and lo >= 0.0 and hi <= HALF_MAX
        return Row(case["name"], renderer, "EXR colour in [0, half max]", measured,
                   "in [0, 65504]", ok, f"min {lo:.3g}, {bad} non-finite half values")

    def _series(self, check, case, imgs) -> list[float]:
        out = []
        for im in imgs:
            c = im["color"]
            out.append(statistic(check.get("stat", "mean"), c, region_mask(case, check, c)))
        return out

    def _check(self, case, renderer, check, imgs, frames) -> Row | None:
        kind = check["kind"]
        name, ref = case["name"], renderer == "reference"
        prop = case["property"]
        if kind in ("sweep", "sweep_ref", "reference") and ref:
            return None
        if kind in ("continuity", "smooth_series", "symmetric") and ref \
                and case.get("ref_frames"):
            return None                      # a few frames: no series to judge
        if kind == "closed":
            values = check["value"]
            all_frames = case.get("frames") or [None]
            if not isinstance(values, list):
                values = [values] * len(all_frames)
            by_frame = dict(zip([str(f) for f in all_frames], values))
            rtol = check.get("ref_rtol", check.get("rtol", 0.0)) if ref else check.get("rtol", 0.0)
            atol = check.get("ref_atol", check.get("atol", 0.0)) if ref else check.get("atol", 0.0)
            worst, worst_txt, ok, worst_err, worst_allowed = -1.0, "", True, 0.0, 0.0
            for f, im in zip(frames, imgs):
                v = by_frame.get(str(f))
                if v is None:
                    continue
                c = im["color"]
                mask = region_mask(case, check, c)
                if check.get("stat") == "maxdev":
                    m = float(np.abs(c[..., :3][mask] - v).max()) if mask.any() else math.inf
                    err, allowed = m, atol
                    got = m
                else:
                    got = statistic(check.get("stat", "mean"), c, mask)
                    err, allowed = abs(got - v), atol + rtol * abs(v)
                rel = err / allowed if allowed > 0 else (0.0 if err == 0 else math.inf)
                if not np.isfinite(got) or rel > 1:
                    ok = False
                if not np.isfinite(rel) or rel >= worst:
                    worst = rel if np.isfinite(rel) else math.inf
                    worst_err, worst_allowed = (err if np.isfinite(err) else math.inf), allowed
                    worst_txt = f"frame {f}: {got:.6g} vs closed form {v:.6g}"
            return Row(name, renderer, f"closed form ({check.get('stat', 'mean')}), abs. error",
                       worst_err, f"<= {worst_allowed:.3g}", ok, worst_txt)
        if kind == "bound":
            if ref:     # Monte Carlo noise: the reference may bound another statistic
                check = dict(check, **{k[4:]: v for k, v in check.items()
                                       if k.startswith("ref_")})
            sel = check.get("frames")
            series = [s for f, s in zip(frames, self._series(check, case, imgs))
                      if sel is None or f in sel]
            if not series:
                return None
            if "le" in check:
                m = max(series) if all(np.isfinite(series)) else math.inf
                return Row(name, renderer, f"bound {check['stat']}", m,
                           f"<= {check['le']:g}", m <= check["le"])
            m = min(series) if all(np.isfinite(series)) else -math.inf
            return Row(name, renderer, f"bound {check['stat']}", m, f">= {check['ge']:g}",
                       m >= check["ge"])
        if kind == "twin":
            other = self.render(case, renderer, stage=check["twin"])
            tol = check.get("ref_tol", check["tol"]) if ref else check["tol"]
            worst = 0.0
            sel = check.get("frames")
            for f, a, b in zip(frames, imgs, other):
                if sel is not None and f not in sel:
                    continue
                ca, cb = a["color"], b["color"]
                mask = region_mask(case, check, cb)
                da = np.abs(ca[..., :4].astype(np.float64) - cb[..., :4])[mask]
                ref_v = np.abs(cb[..., :4].astype(np.float64))[mask]
                stat = check["stat"]
                if stat == "max_abs":
                    m = float(da.max())
                elif stat == "mean_rel":
                    m = float(da[:, :3].mean() / max(ref_v[:, :3].mean(), 1e-12))
                else:
                    m = float(da[:, :3].max() / max(ref_v[:, :3].max(), 1e-12))
                worst = max(worst, m) if np.isfinite(m) else math.inf
            return Row(name, renderer, f"equal to twin {check['twin']} ({check['stat']})",
                       worst, f"<= {tol:g}", worst <= tol)
        if kind == "continuity":
            s = np.asarray(self._series(check, case, imgs))
            steps = np.abs(np.diff(s)) / max(np.abs(s).max(), 1e-12)
            m = float(steps.max()) if np.isfinite(steps).all() else math.inf
            return Row(name, renderer, "continuous across frames (max step / peak)", m,
                       f"<= {check['max_step']:g}", m <= check["max_step"],
                       f"at frame {frames[int(np.argmax(steps)) + 1]}"
                       if np.isfinite(steps).all() else "")
        if kind == "smooth_series":
            s = np.asarray(self._series(check, case, imgs))
            d2 = np.abs(s[:-2] - 2 * s[1:-1] + s[2:])
            m = float(d2.max()) if np.isfinite(d2).all() else math.inf
            return Row(name, renderer, "smooth across frames (max 2nd difference)", m,
                       f"<= {check['le']:g}", m <= check["le"])
        if kind == "symmetric":
            s = np.asarray(self._series(check, case, imgs))
            d = np.abs(s - s[::-1]) / max(np.abs(s).max(), 1e-12)
            m = float(d.max()) if np.isfinite(d).all() else math.inf
            return Row(name, renderer, "frame f equals frame N+1-f (/ peak)", m,
                       f"<= {check['tol']:g}", m <= check["tol"])
        if kind == "smooth":
            worst = 0.0
            for im in imgs:
                c = im["color"][..., :3].astype(np.float64)
                mask = region_mask(case, check, im["color"])
                dx = np.abs(c[:, :-2] - 2 * c[:, 1:-1] + c[:, 2:]).max(axis=-1)
                dy = np.abs(c[:-2] - 2 * c[1:-1] + c[2:]).max(axis=-1)
                mx = mask[:, :-2] & mask[:, 1:-1] & mask[:, 2:]
                my = mask[:-2] & mask[1:-1] & mask[2:]
                m = max(float(dx[mx].max(initial=0)), float(dy[my].max(initial=0)))
                worst = max(worst, m) if np.isfinite(m) else math.inf
            le = check.get("ref_le", check["le"]) if ref else check["le"]
            return Row(name, renderer, "no seam (max 2nd difference inside)", worst,
                       f"<= {le:g}", worst <= le)
        if kind == "contact":
            c = imgs[0]["color"]
            near = statistic("mean", c, region_mask(case, {"region": "box",
                                                           "box": check["box"]}, c))
            lit = statistic("mean", c, region_mask(case, {"region": "box",
                                                          "box": check["lit_box"]}, c))
            m = near / max(lit, 1e-12)
            return Row(name, renderer, "contact shadow (next to the base / lit)", m,
                       f"<= {check['le']:g}", m <= check["le"])
        if kind == "zfight":
            worst = 0.0
            for im in imgs:
                c = im["color"]
                cov = c[..., 3] > 0.5
                m = float((c[..., 1] > c[..., 0])[cov].mean()) if cov.any() else 1.0
                worst = max(worst, m)
            return Row(name, renderer, "no z-fighting (fraction of back surface)", worst,
                       f"<= {check['le']:g}", worst <= check["le"])
        if kind == "warns":
            warnings = self.warnings.get(str(self.corpus / case["stage"]), [])
            missing = [p for p in check["prims"] if not any(p in w for w in warnings)]
            return Row(name, renderer, "a warning names each bad prim", len(missing), "== 0",
                       not missing, "missing: " + ", ".join(missing) if missing else "")
        if kind == "reference":
            from hdfx.quality import FLIP_BUDGET
            from hdfx.reference.metrics import Comparer

            a = self.render(case, "reference", seed=1, frames=frames[:1])[0]["color"]
            b = self.render(case, "reference", seed=2, frames=frames[:1])[0]["color"]
            mean = 0.5 * (a + b)
            floor = Comparer(mean).errors(b).flip_mean
            err = Comparer(mean).errors(imgs[0]["color"]).flip_mean
            budget = floor + FLIP_BUDGET[renderer]
            return Row(name, renderer, "GL within the preset's FLIP budget of the reference",
                       err, f"<= floor {floor:.3f} + {FLIP_BUDGET[renderer]:g}",
                       err <= budget)
        if kind == "sweep":
            setting = check["setting"]
            target = self.render(case, renderer, extra={setting: check["target"]})
            errs = []
            for v in check["values"]:
                im = self.render(case, renderer, extra={setting: v})
                c, t = im[0]["color"], target[0]["color"]
                mask = region_mask(case, check, t)
                errs.append(float(np.sqrt(np.mean((c[..., :3] - t[..., :3])[mask] ** 2))))
            e = np.asarray(errs)
            if not np.isfinite(e).all() or (e <= 0).any():
                slope = math.inf if not np.isfinite(e).all() else -math.inf
            else:
                slope = float(np.polyfit(np.log(check["values"]), np.log(e), 1)[0])
            mono = bool(np.all(e[1:] <= 1.05 * e[:-1]))
            return Row(name, renderer, f"{setting} sweep: error falls, log-log slope", slope,
                       f"<= {check['slope_le']:g} and each step <= 1.05 x",
                       slope <= check["slope_le"] and mono,
                       "errors " + ", ".join(f"{x:.4g}" for x in errs))
        if kind == "sweep_ref":
            setting = check["setting"]
            r = self.render(case, "reference", frames=frames[:1])[0]["color"]
            errs = []
            for v in check["values"]:
                c = self.render(case, renderer, extra={setting: v}, frames=frames[:1])[0]
                mask = region_mask(case, check, r)
                errs.append(float(np.abs(c["color"][..., :3] - r[..., :3])[mask].mean()))
            e = np.asarray(errs)
            rise = float(np.max(e[1:] - e[:-1])) if np.isfinite(e).all() else math.inf
            return Row(name, renderer, f"{setting} sweep: error vs reference non-increasing "
                       "(largest rise)", rise, f"<= {check['slack']:g}",
                       rise <= check["slack"], "errors " + ", ".join(f"{x:.4g}" for x in errs))
        raise ValueError(f"case {name}: unknown check kind {kind!r}")


# ----------------------------------------------------------------------------- bench
def markdown(rows: list[Row]) -> str:
    out = ["| case | renderer | property | measured | bound | pass |",
           "|---|---|---|---:|---|---|"]
    for r in rows:
        out.append(f"| `{r.case}` | {r.renderer} | {r.property} | {r.measured:.4g} | "
                   f"{r.bound} | {'yes' if r.passed else '**NO**'} |")
    return "\n".join(out)


def summary_markdown(rows: list[Row]) -> str:
    """One line per case and property, the measured value per renderer (x: failed)."""
    renderers = [r for r in RENDERERS if any(row.renderer == r for row in rows)]
    table: dict[tuple[str, str], dict[str, Row]] = {}
    for row in rows:
        if row.property in ("every AOV finite", "EXR colour in [0, half max]") and row.passed:
            continue                   # shown as a count below the table
        table.setdefault((row.case, row.property), {})[row.renderer] = row
    out = ["| case | property | bound | " + " | ".join(renderers) + " |",
           "|---|---|---|" + "---:|" * len(renderers)]
    for (case, prop), by in table.items():
        bound = next(iter(by.values())).bound
        cells = []
        for r in renderers:
            row = by.get(r)
            cells.append("" if row is None else
                         f"{row.measured:.3g}" + ("" if row.passed else " **x**"))
        out.append(f"| `{case}` | {prop} | {bound} | " + " | ".join(cells) + " |")
    universal = [r for r in rows if r.property in ("every AOV finite",
                                                   "EXR colour in [0, half max]")]
    out.append("")
    out.append(f"Every AOV finite and the EXR colour in [0, 65504]: "
               f"{sum(r.passed for r in universal)} of {len(universal)} case/renderer pairs "
               "(failures are listed in the table).")
    return "\n".join(out)


def run_corpus(corpus=None, renderers=RENDERERS, cases=None, slow=False, gl=None,
               log=print) -> dict:
    runner = CorpusRunner(corpus, gl=gl)
    rows: list[Row] = []
    seconds: dict[str, float] = {}
    try:
        for case in load_cases(corpus):
            if cases and case["name"] not in cases:
                continue
            if case["slow"] and not slow and not cases:
                continue
            for renderer in renderers:
                t0 = time.perf_counter()
                try:
                    got = runner.run(case, renderer)
                except Exception as exc:          # one broken case must not hide the rest
                    got = [Row(case["name"], renderer, "renders without error", math.nan,
                               "no exception", False, f"{type(exc).__name__}: {exc}")]
                seconds[f"{case['name']}/{renderer}"] = time.perf_counter() - t0
                rows += got
                failed = [r for r in got if not r.passed]
                if log:
                    log(f"{case['name']} {renderer}: {len(got) - len(failed)}/{len(got)} pass"
                        f" ({seconds[case['name'] + '/' + renderer]:.1f} s)")
        renderer_name = runner.gl.renderer
    finally:
        runner.close()
    return {"gl_renderer": renderer_name, "rows": [asdict(r) for r in rows],
            "seconds": seconds, "passed": sum(r.passed for r in rows), "total": len(rows),
            "markdown": markdown(rows), "summary": summary_markdown(rows)}


def add_parser(bsub) -> None:
    p = bsub.add_parser("hardcases", help="run the hard-case corpus (usd_scenes/hard_cases) "
                        "on every GL preset and the reference: a table of case, property, "
                        "measured value, bound and pass")
    p.add_argument("--corpus", help="corpus folder (default: usd_scenes/hard_cases)")
    p.add_argument("--renderers", nargs="+", choices=RENDERERS, default=list(RENDERERS))
    p.add_argument("--cases", nargs="+", metavar="NAME", help="only these cases")
    p.add_argument("--slow", action="store_true", help="also the cases marked slow")
    p.add_argument("--markdown", metavar="FILE", help="also write the Markdown table here")
    p.add_argument("--json", metavar="FILE", help="write the rows as JSON ('-': stdout)")


def bench_hardcases(args) -> dict:
    out = run_corpus(args.corpus, renderers=tuple(args.renderers), cases=args.cases,
                     slow=args.slow, log=lambda s: print(s, flush=True))
    print()
    print(out["markdown"])
    print()
    print(out["summary"])
    print(f"\n{out['passed']}/{out['total']} rows pass on {out['gl_renderer']} "
          "(GL presets) and the reference renderer")
    if args.markdown:
        Path(args.markdown).write_text(out["markdown"] + "\n\n" + out["summary"] + "\n")
    data = {k: v for k, v in out.items() if k not in ("markdown", "summary")}
    if args.json == "-":
        print(json.dumps(data, indent=1))
        args.json = None
    return data
