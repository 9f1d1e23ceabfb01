"""Presets of several checkouts against one reference, interleaved: the before/after table
and plot of README "Accuracy and cost".

    python usd_scenes/accuracy/presets_ab.py --side NAME=CHECKOUT ... --out DIR
        [--stage S] [--frame F] [--width W] [--spp N] [--runs R] [--rounds K]
        [--presets draft preview final default] [--only NAME:PRESET ...]

Each CHECKOUT is a checkout of hdfx with its own ``.venv``; every measurement is one fresh
process of that checkout's interpreter (``hdfx.reference.accuracy._measure``: a warm-up
render, then the median of ``--runs``), the sides alternating preset by preset so a slow
moment of the machine falls on all of them. The references (two seeds, whole shot and
without the dome) come from this checkout's ``cached_reference`` ($HDFX_CACHE_DIR). Writes
``presets_ab.json`` (every run's ms, mean HDR-FLIP, relative MSE) and ``presets_ab.png``
(error against time, one marker per side and preset, both shots).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

WORKER = r"""
import json, sys
import numpy as np
from dataclasses import replace
from hdfx.engine import RenderSettings
from hdfx.quality import apply_preset
from hdfx.reference.accuracy import _measure
stage, frame, cam, w, h, runs, preset, deact, out = sys.argv[1:10]
st = RenderSettings() if preset == "default" else apply_preset(RenderSettings(), preset)
med, ms, img, _r, _ = _measure(stage, st, float(frame), cam or None, int(w), int(h),
                               int(runs), tuple(d for d in [deact] if d))
np.save(out, img)
print(json.dumps({"median_ms": med, "ms": ms}))
"""

SHOTS = (("whole shot", ""), ("without the dome", "/World/Lights/Dome"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--side", action="append", default=[], metavar="NAME=CHECKOUT")
    ap.add_argument("--out", required=True)
    ap.add_argument("--stage", default="usd_scenes/sample_shot/sample_shot.usda")
    ap.add_argument("--frame", type=float, default=12.0)
    ap.add_argument("--camera", default="/World/main_cam")
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--spp", type=int, default=48)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--presets", nargs="+", default=["draft", "preview", "final", "default"])
    ap.add_argument("--only", nargs="*", default=None, metavar="NAME:PRESET",
                    help="measure only these side:preset pairs after round 1")
    ap.add_argument("--plot", metavar="JSON", help="only plot an earlier run's rows")
    a = ap.parse_args(argv)
    if a.plot:
        with open(a.plot) as f:
            _plot(json.load(f), os.path.join(a.out, "presets_ab.png"))
        return 0
    if not a.side:
        ap.error("give at least one --side NAME=CHECKOUT (or --plot JSON)")
    import numpy as np

    from hdfx.reference.budget import cached_reference
    from hdfx.reference.metrics import Comparer

    sides = [s.split("=", 1) for s in a.side]
    os.makedirs(a.out, exist_ok=True)
    stage = os.path.abspath(a.stage)
    rows = []
    for shot, deact in SHOTS:
        ra, rb, _ms = cached_reference(stage, (("deactivate", deact),) if deact else (),
                                       a.frame, a.camera, a.width, a.height, a.spp)
        comparer = Comparer(0.5 * (ra + rb))
        floor = Comparer(ra).errors(rb)
        for k in range(a.rounds):
            for preset in a.presets:
                for name, checkout in sides:
                    if k and a.only is not None and f"{name}:{preset}" not in a.only:
                        continue
                    img = os.path.join(a.out, f"{name}_{preset}_{len(rows)}.npy")
                    py = os.path.join(checkout, ".venv", "bin", "python")
                    res = subprocess.run(
                        [py, "-c", WORKER, stage, str(a.frame), a.camera, str(a.width),
                         str(a.height), str(a.runs), preset, deact, img],
                        cwd=checkout, capture_output=True, text=True, check=True)
                    got = json.loads(res.stdout.strip().splitlines()[-1])
                    e = comparer.errors(np.load(img))
                    rows.append({"shot": shot, "side": name, "preset": preset, "round": k,
                                 "median_ms": got["median_ms"], "ms": got["ms"],
                                 "flip": e.flip_mean, "rel_mse": e.rel_mse,
                                 "floor": floor.flip_mean})
                    print(f"{shot:17s} {name:8s} {preset:8s} {got['median_ms']:7.1f} ms  "
                          f"FLIP {e.flip_mean:.4f} ({e.flip_mean / floor.flip_mean:.2f}x "
                          f"the floor)  rel. MSE {e.rel_mse:.5f}", flush=True)
    with open(os.path.join(a.out, "presets_ab.json"), "w") as f:
        json.dump(rows, f, indent=1)
    _plot(rows, os.path.join(a.out, "presets_ab.png"))
    return 0


def _plot(rows, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    markers = "osD^v"
    sides = list(dict.fromkeys(r["side"] for r in rows))
    for ax, (shot, _d) in zip(axes, SHOTS):
        sub = [r for r in rows if r["shot"] == shot]
        if not sub:
            continue
        for i, side in enumerate(sides):
            pts = {}
            for r in sub:
                if r["side"] == side:
                    pts.setdefault(r["preset"], []).append(r)
            for preset, rs in pts.items():
                x = statistics.median(r["median_ms"] for r in rs)
                y = rs[0]["flip"]
                ax.scatter([x], [y], marker=markers[i % len(markers)], s=40, color=f"C{i}",
                           label=side if preset == next(iter(pts)) else None)
                ax.annotate(preset, (x, y), fontsize=7, xytext=(3, 3),
                            textcoords="offset points")
        fl = sub[0]["floor"]
        ax.axhline(2 * fl, ls="--", lw=0.8, color="grey")
        ax.text(ax.get_xlim()[0], 2 * fl, " 2x noise floor", fontsize=7, va="bottom")
        ax.set_xscale("log")
        ax.set_xlabel("GL ms per frame (median, 320x240, llvmpipe)")
        ax.set_ylabel("mean HDR-FLIP against the reference")
        ax.set_title(shot)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    sys.exit(main())
