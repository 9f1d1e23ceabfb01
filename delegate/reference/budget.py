"""``hdfx bench accuracy STAGE --budget``: the frame's error split by its sources.

Every source is rendered in isolation by both renderers with everything else equal: the same
stage with a few session-layer opinions (the USD an artist would author), the same GL
settings, the same reference sampler:

* **lights**: each light alone (every other light deactivated);
* **lobes**: every light's ``inputs:specular`` = 0 (the diffuse lobes), then every light's
  ``inputs:diffuse`` = 0 (the specular lobes);
* **shadowing**: every light's ``inputs:shadow:enable`` = 0 (the dome's too: no occlusion on
  either side); the shadowing's own error is the frame's minus the unshadowed frame's;
* **the dome unshadowed**: the dome alone without its occlusion (its prefiltered lighting
  against the traced one), which splits the dome's error into lighting and occlusion.

Light is additive, so the error images d_s = GL_s - ref_s of a partition (the lights; the two
lobes; unshadowed + shadowing) sum to the frame's d (up to the reference's noise and the
store clamp). Each source's **share** is its projection on the partition's sum under the
relative-MSE weights of the frame (``metrics.rel_mse``: 1 / (ref^2 + eps) per pixel and
channel): share_s = <d_s, D>_w / <D, D>_w, D = sum_s d_s; the shares of a partition add to
exactly 1 and split the frame's relative MSE. A perceptual view besides: the frame's mean FLIP
**if that source were exact** (the GL frame with GL_s replaced by ref_s), and each isolated
pair's own mean FLIP against its own noise floor.

References are content-cached (``$HDFX_CACHE_DIR/reference``, keyed by the flattened stage
with its opinions, the asset files it names, the frame, camera, size, spp and seed), so a
second budget or sweep of the same frame renders no reference again.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import time
from dataclasses import dataclass, field

import numpy as np

#: Bumped when the reference integrator's answer changes (invalidates cached references).
REFERENCE_CACHE_VERSION = 1


# ---------------------------------------------------------------- stage opinions
def open_edited(stage_path: str, edits: tuple = ()):
    """``stage_path`` opened with ``edits`` in its session layer: ("deactivate", path) or
    ("set", path, attribute, Sdf type name, value)."""
    from hdfx.errors import HdfxError
    from hdfx.usd.stage import open_stage
    from pxr import Sdf, Usd

    st = open_stage(stage_path, None)
    with Usd.EditContext(st, st.GetSessionLayer()):
        for e in edits:
            prim = st.GetPrimAtPath(e[1])
            if not prim:
                raise HdfxError(f"{e[1]} is not a prim of {stage_path}")
            if e[0] == "deactivate":
                prim.SetActive(False)
            elif e[0] == "set":
                attr = prim.GetAttribute(e[2])
                if not attr:
                    attr = prim.CreateAttribute(e[2], getattr(Sdf.ValueTypeNames, e[3]))
                attr.Set(e[4])
            else:
                raise ValueError(f"unknown stage edit {e!r}")
    return st


def stage_lights(stage_path: str) -> list[tuple[str, str]]:
    """(path, type name) of the stage's active UsdLux lights, in stage order."""
    from pxr import Usd, UsdLux

    from hdfx.usd.stage import open_stage

    st = open_stage(stage_path, None)
    return [(str(p.GetPath()), p.GetTypeName()) for p in Usd.PrimRange(st.GetPseudoRoot())
            if p.IsActive() and p.HasAPI(UsdLux.LightAPI)]


def _is_dome(type_name: str) -> bool:
    return type_name.startswith("DomeLight")


# ---------------------------------------------------------------- reference cache
def _content_key(stage, parts: tuple) -> str:
    """The flattened stage with the root layer's folder written as ``<stage dir>`` (so two
    checkouts of the same stage share their references), the contents of the asset files it
    names, and ``parts``."""
    text = stage.Flatten().ExportToString()
    root = os.path.dirname(stage.GetRootLayer().realPath or "")
    portable = text.replace(root + os.sep, "<stage dir>/") if root else text
    h = hashlib.sha256(portable.encode())
    for path in sorted(set(re.findall(r"@([^@\n]+)@", text))):
        if os.path.isfile(path):
            with open(path, "rb") as f:
                h.update(hashlib.sha256(f.read()).digest())
    h.update(repr(parts + (REFERENCE_CACHE_VERSION,)).encode())
    return h.hexdigest()[:32]


def reference_cache_dir() -> str:
    from hdfx.gl.context import cache_dir

    return str(cache_dir() / "reference")


def cached_reference(stage_path: str, edits: tuple, frame, camera, width: int,
                     height: int | None, spp: int, seed: int = 0, log=print):
    """(seed a, seed b, ms per seed) of the reference at ``frame``, from the content cache
    or rendered (and kept) now."""
    from hdfx.engine import Engine, RenderSettings
    from hdfx.reference.integrator import ReferenceRenderer

    stage = open_edited(stage_path, edits)
    key = _content_key(stage, (frame, camera, width, height, spp, seed))
    path = os.path.join(reference_cache_dir(), f"{key}.npz")
    if os.path.exists(path):
        z = np.load(path)
        return z["a"], z["b"], float(z["ms"])
    eng = Engine(settings=RenderSettings())
    try:
        eng.open(stage)
        ref = ReferenceRenderer(eng, threads=os.cpu_count() or 2)
        t0 = time.perf_counter()
        a = ref.render(frame, camera=camera, width=width, height=height, spp=spp,
                       seed=seed).aovs["color"]
        ms = (time.perf_counter() - t0) * 1e3
        b = ref.render(frame, camera=camera, width=width, height=height, spp=spp,
                       seed=seed + 1).aovs["color"]
    finally:
        eng.close()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = path + f".{os.getpid()}.tmp.npz"
    np.savez_compressed(tmp, a=a, b=b, ms=ms, spp=spp)
    os.replace(tmp, path)
    log(f"  reference {spp} spp x 2 at {a.shape[1]}x{a.shape[0]}: {ms / 1e3:.1f} s per seed")
    return a, b, ms


# ---------------------------------------------------------------- the budget
@dataclass
class Source:
    name: str
    partition: str          # "frame", "lights", "lobes", "shadowing", "dome"
    edits: tuple
    derived: tuple = ()     # (a, b): d = d_a - d_b of two rendered sources
    of: str = ""            # the source whose share a "dome" partition splits


def budget_sources(stage_path: str) -> list[Source]:
    lights = stage_lights(stage_path)
    paths = [p for p, _ in lights]
    out = [Source("frame", "frame", ())]
    for p, t in lights:
        out.append(Source(f"{os.path.basename(p)} alone", "lights",
                          tuple(("deactivate", q) for q in paths if q != p)))
    out.append(Source("diffuse lobes", "lobes",
                      tuple(("set", p, "inputs:specular", "Float", 0.0) for p in paths)))
    out.append(Source("specular lobes", "lobes",
                      tuple(("set", p, "inputs:diffuse", "Float", 0.0) for p in paths)))
    off = tuple(("set", p, "inputs:shadow:enable", "Bool", False) for p in paths)
    out.append(Source("unshadowed lighting", "shadowing", off))
    out.append(Source("shadowing (frame - unshadowed)", "shadowing", (),
                      derived=("frame", "unshadowed lighting")))
    for p, t in lights:
        if _is_dome(t):
            name = os.path.basename(p)
            alone = tuple(("deactivate", q) for q in paths if q != p)
            out.append(Source(f"{name} unoccluded", "dome",
                              alone + (("set", p, "inputs:shadow:enable", "Bool", False),),
                              of=f"{name} alone"))
            out.append(Source(f"{name} occlusion (alone - unoccluded)", "dome", (),
                              derived=(f"{name} alone", f"{name} unoccluded"),
                              of=f"{name} alone"))
    return out


@dataclass
class BudgetRow:
    name: str
    partition: str
    floor_flip: float | None
    flip: float | None
    share: float | None
    frame_flip_if_exact: float
    rel_mse: float | None
    notes: str = ""


@dataclass
class Budget:
    stage: str
    frame: float
    width: int
    height: int
    spp: int
    settings: dict
    frame_flip: float
    frame_floor: float
    frame_rel_mse: float
    rows: list[BudgetRow] = field(default_factory=list)
    residual: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "rows"} | {
            "rows": [r.__dict__ for r in self.rows]}


def _weights(ref: np.ndarray) -> np.ndarray:
    from hdfx.reference.metrics import REL_MSE_EPS

    r = np.maximum(np.nan_to_num(ref[..., :3].astype(np.float64)), 0.0)
    return 1.0 / (r * r + REL_MSE_EPS)


def shares(diffs: list[np.ndarray], w: np.ndarray) -> tuple[list[float], np.ndarray]:
    """share_s = <d_s, D>_w / <D, D>_w with D = sum d_s (they add to 1), and D."""
    total = np.sum(diffs, axis=0)
    den = float(np.sum(w * total * total))
    if den <= 0.0:
        return [0.0 for _ in diffs], total
    return [float(np.sum(w * d * total)) / den for d in diffs], total


def run_budget(stage: str, settings, frame: float, camera: str | None, width: int,
               height: int | None, spp: int, out_dir: str, log=print,
               images: bool = False) -> Budget:
    from hdfx.reference.accuracy import _measure
    from hdfx.reference.metrics import Comparer, rel_mse

    os.makedirs(out_dir, exist_ok=True)
    sources = budget_sources(stage)
    gl, ref, floor = {}, {}, {}
    for s in sources:
        if s.derived:
            continue
        a, b, _ms = cached_reference(stage, s.edits, frame, camera, width, height, spp,
                                     log=log)
        r = 0.5 * (a.astype(np.float64) + b)
        ref[s.name] = r
        floor[s.name] = Comparer(a).errors(b).flip_mean
        _med, _all, img, _renderer, _ = _measure(open_edited(stage, s.edits), settings,
                                                 frame, camera, a.shape[1], a.shape[0], 1)
        gl[s.name] = img.astype(np.float64)
        log(f"  {s.name:40s} floor {floor[s.name]:.4f}")
    frame_ref, frame_gl = ref["frame"], gl["frame"]
    h, w_ = frame_ref.shape[:2]
    comparer = Comparer(frame_ref)
    frame_err = comparer.errors(frame_gl)
    wts = _weights(frame_ref)
    d = {n: (gl[n] - ref[n])[..., :3] for n in gl}
    for s in sources:
        if s.derived:
            d[s.name] = d[s.derived[0]] - d[s.derived[1]]
    report = Budget(stage, frame, w_, h, spp, dict(settings.__dict__), frame_err.flip_mean,
                    floor["frame"], frame_err.rel_mse)
    share_of: dict[str, float] = {}
    groups: dict[tuple, list[Source]] = {}
    for s in sources:
        if s.partition != "frame":
            groups.setdefault((s.partition, s.of), []).append(s)
    for (part, of), members in groups.items():
        names = [s.name for s in members]
        whole = d[of] if of else d["frame"]
        sh, total = shares([d[n] for n in names], wts)
        scale = share_of.get(of, 1.0) if of else 1.0      # a split of that source's share
        sh = [x * scale for x in sh]
        report.residual[part] = float(np.sum(wts * (total - whole) ** 2)) / max(
            float(np.sum(wts * whole ** 2)), 1e-30)
        for n, x in zip(names, sh):
            share_of[n] = x
            fixed = frame_gl.copy()
            fixed[..., :3] -= d[n]
            is_img = n in gl
            row = BudgetRow(n, part, floor.get(n), Comparer(ref[n]).errors(gl[n]).flip_mean
                            if is_img else None, x, comparer.errors(fixed).flip_mean,
                            rel_mse(ref[n], gl[n]) if is_img else None)
            report.rows.append(row)
            log(f"  {n:40s} share {x:6.1%}  frame FLIP if exact "
                f"{row.frame_flip_if_exact:.4f}" + (f"  alone FLIP {row.flip:.4f} vs floor "
                                                    f"{row.floor_flip:.4f}" if is_img else ""))
    write_budget(report, out_dir)
    if images:
        write_images(out_dir, gl, ref, d, comparer)
    return report


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", name).strip("_").lower()


def write_images(out_dir: str, gl: dict, ref: dict, d: dict, comparer) -> list[str]:
    """Per source: ``images/<source>.png``, GL | reference | signed difference side by side
    (both images as x / (1 + x) in sRGB at the frame reference's exposure; the difference as
    red = GL too bright, blue = too dark, scaled so that the frame's 99th-percentile |d| is
    full), and ``<source>_flip.png``, the source's FLIP map against its own reference."""
    from hdfx.output.writers import write_image
    from hdfx.reference.metrics import Comparer

    folder = os.path.join(out_dir, "images")
    os.makedirs(folder, exist_ok=True)

    def tone(x):
        x = np.maximum(np.nan_to_num(x[..., :3]), 0.0)
        y = x / (1.0 + x)
        return np.where(y <= 0.0031308, 12.92 * y, 1.055 * np.power(y, 1 / 2.4) - 0.055)

    scale = float(np.percentile(np.abs(d["frame"]).sum(-1), 99)) or 1.0
    written = []
    for name in d:
        lum = d[name].sum(-1) / scale
        diff = np.stack([np.clip(lum, 0, 1), np.zeros_like(lum), np.clip(-lum, 0, 1)], -1)
        panels = [tone(gl[name]), tone(ref[name])] if name in gl else []
        row = np.concatenate(panels + [diff], axis=1).astype(np.float32)
        rgba = np.concatenate([row, np.ones(row.shape[:2] + (1,), np.float32)], -1)
        path = os.path.join(folder, f"{_slug(name)}.png")
        write_image(path, rgba, kind="color")
        written.append(path)
        if name in gl:
            fmap = Comparer(ref[name]).error_map(gl[name]).astype(np.float32)
            fmap = fmap.reshape(fmap.shape[0], fmap.shape[1], -1)[..., :1]
            fm = np.repeat(fmap, 3, -1)
            write_image(os.path.join(folder, f"{_slug(name)}_flip.png"),
                        np.concatenate([fm, np.ones_like(fm[..., :1])], -1), kind="color")
    return written


def markdown(report: Budget) -> str:
    lines = [f"Error budget of `{os.path.basename(report.stage)}`, frame {report.frame}, "
             f"{report.width}x{report.height}, reference {report.spp} spp x 2 seeds. GL "
             f"frame: mean FLIP {report.frame_flip:.4f} against a noise floor of "
             f"{report.frame_floor:.4f}, rel. MSE {report.frame_rel_mse:.4g}. Share: the "
             f"source's part of the frame's relative squared error (a partition's shares "
             f"add to 1); 'if exact': the frame's mean FLIP with that source replaced by the "
             f"reference's; 'alone': the source rendered alone against its own reference "
             f"and noise floor.", "",
             "| partition | source | share of frame error | frame FLIP if exact | "
             "alone: FLIP | alone: noise floor |", "|---|---|---:|---:|---:|---:|"]
    for r in report.rows:
        f = "" if r.flip is None else f"{r.flip:.4f}"
        fl = "" if r.floor_flip is None else f"{r.floor_flip:.4f}"
        lines.append(f"| {r.partition} | {r.name} | {r.share:.1%} | "
                     f"{r.frame_flip_if_exact:.4f} | {f} | {fl} |")
    lines += ["", "Residual of each partition (|sum of its differences - the frame's|^2 / "
              "|the frame's|^2, weighted; reference noise and clamping): " +
              ", ".join(f"{k} {v:.3f}" for k, v in report.residual.items())]
    return "\n".join(lines) + "\n"


def write_budget(report: Budget, out_dir: str) -> None:
    with open(os.path.join(out_dir, "budget.json"), "w") as f:
        json.dump(report.as_dict(), f, indent=1, default=str)
    with open(os.path.join(out_dir, "budget.md"), "w") as f:
        f.write(markdown(report))
