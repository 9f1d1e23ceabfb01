"""Builds the dome-prefilter benchmark (deterministic): hdr_dome.exr, a 512 x 256 lat-long HDR
sky (gradient, a 5e4 sun of 2 x 2 texels, a bright cloud band, a dark ground) and
hdr_dome.usda, a rough metal ball and a floor under a DomeLight with that map.

Run: python usd_scenes/bench/build_hdr_dome.py [--out DIR]
Bench (cold: an empty $HDFX_CACHE_DIR each run): see README "Dome prefiltering".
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


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE / "hdr_dome")
    print(build(ap.parse_args().out))
