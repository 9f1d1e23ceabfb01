"""The material textures' mip LOD bias (RenderSettings.texture_lod_bias) against the
reference renderer, which point-samples the full-size texture and averages each pixel (a box
filter), on a textured floor seen from a low camera, where trilinear filtering at the
pixel's LOD (anisotropy 1 on llvmpipe) blurs detail that the reference still resolves.
On a texture with a natural 1/f spectrum (wood, brick, the sample shot's maps) the default
bias must be closer to the reference than plain trilinear (0); on the worst case for a
negative bias, a checker of 2-texel squares (all its energy at the finest level's Nyquist
frequency), it aliases where trilinear blurs to the mean, and must still stay within the
final preset's FLIP budget above the reference's noise floor."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("embreex")
pytest.importorskip("flip_evaluator")

from pxr import Sdf, UsdGeom, UsdShade  # noqa: E402

from hdfx.engine import Engine, RenderSettings  # noqa: E402
from hdfx.errors import HdfxError  # noqa: E402
from hdfx.quality import FLIP_BUDGET, apply_preset  # noqa: E402
from hdfx.reference.metrics import Comparer  # noqa: E402
from stages import distant_light, preview_material_stage, reference_pair  # noqa: E402

W, H, SPP = 96, 72, 32


def _texture(kind: str) -> np.ndarray:
    """128x128 sRGB codes: 1/f noise (random phases, amplitude 1/f) or a 2-texel checker."""
    n = 128
    if kind == "checker":
        yy, xx = np.mgrid[0:n, 0:n]
        v = (((xx // 2) + (yy // 2)) % 2).astype(np.float64)
    else:
        rng = np.random.default_rng(7)
        f = np.hypot(*np.meshgrid(np.fft.fftfreq(n), np.fft.fftfreq(n)))
        spec = np.where(f > 0, 1.0 / np.maximum(f, 1e-9), 0.0) * np.exp(
            2j * np.pi * rng.random((n, n)))
        v = np.fft.ifft2(spec).real
        lo, hi = np.percentile(v, [2, 98])
        v = np.clip((v - lo) / (hi - lo), 0.0, 1.0)
    return np.stack([0.15 + 0.7 * v, 0.15 + 0.5 * v, 0.1 + 0.3 * v], -1)


def _floor_stage(tmp_path, kind: str) -> str:
    import OpenImageIO as oiio

    n = 128
    rgb = _texture(kind)
    out = oiio.ImageOutput.create(str(tmp_path / "check.png"))
    out.open(str(tmp_path / "check.png"), oiio.ImageSpec(n, n, 3, "uint8"))
    out.write_image((rgb * 255 + 0.5).astype(np.uint8))
    out.close()
    path = tmp_path / "floor.usda"
    st, mat, sh = preview_material_stage(path, (0, 1.2, 6), -14, 0.9, "/cam")
    reader = UsdShade.Shader.Define(st, "/Looks/M/st")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    tex = UsdShade.Shader.Define(st, "/Looks/M/tex")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set("./check.png")
    tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
    for w in ("wrapS", "wrapT"):
        tex.CreateInput(w, Sdf.ValueTypeNames.Token).Set("repeat")
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
        reader.ConnectableAPI(), "result")
    sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
        tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
    pl = UsdGeom.Mesh.Define(st, "/World/floor")
    pl.GetPointsAttr().Set([(-8, 0, -14), (8, 0, -14), (8, 0, 4), (-8, 0, 4)])
    pl.GetFaceVertexCountsAttr().Set([4])
    pl.GetFaceVertexIndicesAttr().Set([0, 3, 2, 1])
    pl.GetSubdivisionSchemeAttr().Set("none")
    UsdGeom.PrimvarsAPI(pl).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                          UsdGeom.Tokens.vertex).Set(
        [(0, 0), (3, 0), (3, 3.4), (0, 3.4)])
    UsdShade.MaterialBindingAPI.Apply(pl.GetPrim()).Bind(mat)
    distant_light(st, "/L", -60)
    st.Save()
    return str(path)


def _gl(path: str, bias: float) -> np.ndarray:
    eng = Engine(settings=apply_preset(RenderSettings(texture_lod_bias=bias), "final"))
    eng.open(path)
    img = eng.render(None, width=W, height=H).aovs["color"]
    eng.close()
    return img


@pytest.mark.parametrize("kind", ["noise", "checker"])
def test_default_bias_against_the_reference(tmp_path, kind):
    path = _floor_stage(tmp_path, kind)
    reference, floor = reference_pair(path, W, H, SPP)
    # The checks are resolved near the camera and fine far off: a picture with contrast.
    assert reference[..., :3].mean() > 0.05 and reference[H // 2:, :, 1].std() > 0.02
    cmp = Comparer(reference)
    plain = cmp.errors(_gl(path, 0.0))
    default = cmp.errors(_gl(path, RenderSettings().texture_lod_bias))
    print(f"{kind}: floor {floor:.4f}; FLIP / relMSE bias 0: {plain.flip_mean:.4f} / "
          f"{plain.rel_mse:.5f}, default: {default.flip_mean:.4f} / {default.rel_mse:.5f}")
    if kind == "noise":
        assert default.flip_mean < plain.flip_mean
        assert default.rel_mse < plain.rel_mse
    assert default.flip_mean - floor <= FLIP_BUDGET["final"]


@pytest.mark.parametrize("bad", [float("nan"), 9.0, "x", True])
def test_a_bad_bias_is_refused_by_name(bad):
    with pytest.raises(HdfxError, match="texture LOD bias"):
        Engine(settings=RenderSettings(texture_lod_bias=bad))
