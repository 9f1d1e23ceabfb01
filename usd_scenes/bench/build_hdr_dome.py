"""Builds the dome-prefilter benchmark (deterministic): hdr_dome.exr, a 512 x 256 lat-long HDR
sky (gradient, a 5e4 sun of 2 x 2 texels, a bright cloud band, a dark ground) and
hdr_dome.usda, a rough metal ball and a floor under a DomeLight with that map.

Run: python usd_scenes/bench/build_hdr_dome.py [--out DIR]
Bench: python usd_scenes/bench/build_hdr_dome.py --bench 5 [--stage STAGE]: per repetition,
for each of RenderSettings.dome_prefilter = numpy, gl (interleaved), a fresh process opens the
stage and renders one 320x240 frame, cold: an empty $HDFX_CACHE_DIR (so an empty driver
shader cache too) and MESA_SHADER_CACHE_DISABLE=true; prints the frame's
ms["dome_prefilter"] and the process's wall time to the first frame, medians last.
``--warm-shaders``: the driver shader cache (and DFG table) warm, only the prefilter cold.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

HERE = Path(__file__).resolve().parent


def sky(w: int = 512, h: int = 256) -> np.ndarray:
    """(h, w, 3) float32, rows bottom to top (the map frame of materials/environment.py)."""
    u = (np.arange(w) + 0.5) / w
    t = (np.arange(h) + 0.5) / h
    lat = math.pi * (t - 0.5)[:, None]
    lon = math.pi * (1.0 - 2.0 * u)[None, :]
    up = np.sin(lat) * np.ones_like(lon)
    img = np.where(up[..., None] > 0, 0.3 + 1.2 * up[..., None] * np.array([0.3, 0.5, 1.0]),
                   0.05 + 0.1 * np.array([0.5, 0.4, 0.3]) * (1 + up[..., None]))
    band = np.exp(-((lat - 0.35) / 0.05) ** 2) * (0.5 + 0.5 * np.cos(3 * lon))
    img = img + 8.0 * band[..., None]
    row, col = int(0.75 * h), int(0.3 * w)
    img[row:row + 2, col:col + 2] = 5e4
    return img.astype(np.float32)


def build(out: Path) -> Path:
    import OpenImageIO as oiio

    out.mkdir(parents=True, exist_ok=True)
    exr = out / "hdr_dome.exr"
    img = np.ascontiguousarray(sky()[::-1])           # top row first in the file
    o = oiio.ImageOutput.create(str(exr))
    o.open(str(exr), oiio.ImageSpec(img.shape[1], img.shape[0], 3, "half"))
    o.write_image(img)
    o.close()
    path = out / "hdr_dome.usda"
    st = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(st, "Y")
    ball = UsdGeom.Sphere.Define(st, "/World/Ball")
    ball.AddTranslateOp().Set(Gf.Vec3d(0, 1, 0))
    floor = UsdGeom.Mesh.Define(st, "/World/Floor")
    floor.CreatePointsAttr([(-4, 0, 4), (4, 0, 4), (4, 0, -4), (-4, 0, -4)])
    floor.CreateFaceVertexCountsAttr([4])
    floor.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    for prim, (metal, rough) in ((ball, (1.0, 0.3)), (floor, (0.0, 0.8))):
        name = prim.GetPrim().GetName()
        mat = UsdShade.Material.Define(st, f"/Looks/{name}")
        sh = UsdShade.Shader.Define(st, f"/Looks/{name}/S")
        sh.CreateIdAttr("UsdPreviewSurface")
        sh.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(metal)
        sh.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(rough)
        mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
        UsdShade.MaterialBindingAPI.Apply(prim.GetPrim()).Bind(mat)
    dome = UsdLux.DomeLight.Define(st, "/Dome")
    dome.CreateTextureFileAttr("./hdr_dome.exr")
    dome.CreateTextureFormatAttr("latlong")
    cam = UsdGeom.Camera.Define(st, "/cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 2, 6))
    cam.AddRotateXOp().Set(-12)
    st.GetRootLayer().Save()
    return path


_CHILD = """
import json, sys, time
t0 = time.perf_counter()
from hdfx.engine import Engine, RenderSettings
e = Engine(settings=RenderSettings(dome_prefilter=sys.argv[2], samples=1))
e.open(sys.argv[1])
f = e.render(None, width=320, height=240)
print(json.dumps({"prefilter_ms": f.ms["dome_prefilter"],
                  "first_frame_ms": (time.perf_counter() - t0) * 1e3,
                  "method": next(iter(e.dome_prefilter.values()), {}).get("method")}))
"""


def bench(stage: Path, reps: int, methods=("numpy", "gl"), warm_shaders: bool = False) -> dict:
    """``warm_shaders``: one $HDFX_CACHE_DIR for all runs (a warm driver shader cache and
    DFG table, after one untimed run per method) with only its ``environments/`` emptied
    before each run: the prefilter cold, the shader compiles not."""
    import json
    import os
    import shutil
    import statistics
    import subprocess
    import sys
    import tempfile

    out: dict = {m: [] for m in methods}
    shared = tempfile.mkdtemp(prefix="hdfx-dome-bench-") if warm_shaders else None

    def one(m: str) -> dict:
        with tempfile.TemporaryDirectory(prefix="hdfx-dome-bench-") as cache:
            if shared:
                shutil.rmtree(Path(shared) / "environments", ignore_errors=True)
                env = dict(os.environ, HDFX_CACHE_DIR=shared)
                env.pop("MESA_SHADER_CACHE_DISABLE", None)
            else:
                env = dict(os.environ, HDFX_CACHE_DIR=cache, MESA_SHADER_CACHE_DISABLE="true")
            run = subprocess.run([sys.executable, "-c", _CHILD, str(stage), m], env=env,
                                 capture_output=True, text=True, check=True)
        return json.loads(run.stdout.strip().splitlines()[-1])

    if shared:
        for m in methods:
            one(m)
    for _ in range(reps):
        for m in methods:
            rec = one(m)
            out[m].append(rec)
            print(m, {k: round(v) if isinstance(v, float) else v for k, v in rec.items()},
                  flush=True)
    for m, recs in out.items():
        print(f"{m}: median prefilter {statistics.median(r['prefilter_ms'] for r in recs):.0f} "
              f"ms, first frame {statistics.median(r['first_frame_ms'] for r in recs):.0f} ms")
    if shared:
        shutil.rmtree(shared, ignore_errors=True)
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE / "hdr_dome")
    ap.add_argument("--bench", type=int, default=0, metavar="REPS")
    ap.add_argument("--warm-shaders", action="store_true",
                    help="keep the driver shader cache warm (the prefilter stays cold)")
    ap.add_argument("--stage", type=Path, default=None,
                    help="bench this stage instead of the built one")
    a = ap.parse_args()
    built = build(a.out) if a.stage is None else a.stage
    print(built)
    if a.bench:
        bench(built, a.bench, warm_shaders=a.warm_shaders)
