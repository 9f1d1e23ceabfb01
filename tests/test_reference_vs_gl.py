"""The GL path against the reference renderer on small stages: one per light type, a
textured + normal-mapped material, and shadows. Each GL quality preset must stay within
its documented FLIP budget (``hdfx.quality.FLIP_BUDGET``) above the reference's own noise
floor, measured here by comparing two reference seeds."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("embreex")
pytest.importorskip("flip_evaluator")

from pxr import Gf, Sdf, UsdGeom, UsdLux, UsdShade  # noqa: E402

from hdfx.engine import Engine, RenderSettings  # noqa: E402
from hdfx.quality import FLIP_BUDGET, apply_preset  # noqa: E402
from hdfx.reference.metrics import Comparer  # noqa: E402
from stages import preview_material_stage, reference_pair  # noqa: E402

W, H, SPP = 96, 72, 32
IES_FILE = Path(__file__).resolve().parents[1] / "usd_scenes" / "tests" / "downlight.ies"


def _write_texture(path, pixels):
    import OpenImageIO as oiio

    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2],
                                       "uint8"))
    out.write_image(pixels)
    out.close()


def _stage(tmp_path, light: str, textured: bool = False, ball: bool = True):
    path = tmp_path / f"{light}{'_tex' if textured else ''}.usda"
    st, mat, sh = preview_material_stage(path, (0, 3, 6), -25, 0.4)
    if textured:
        # A checker diffuse map and a bumpy normal map (tangent-space, scale 2 bias -1).
        n = 64
        yy, xx = np.mgrid[0:n, 0:n]
        check = (((xx // 8) + (yy // 8)) % 2).astype(np.float64)
        diff = np.stack([0.2 + 0.6 * check, 0.3 + 0.3 * check, np.full_like(check, 0.5)], -1)
        _write_texture(tmp_path / "diff.png", (diff * 255).astype(np.uint8))
        ang = 2 * np.pi * xx / 16.0
        nt = np.stack([0.4 * np.sin(ang), np.zeros_like(ang), np.ones_like(ang)], -1)
        nt /= np.linalg.norm(nt, axis=-1, keepdims=True)
        _write_texture(tmp_path / "normal.png", ((nt * 0.5 + 0.5) * 255).astype(np.uint8))
        reader = UsdShade.Shader.Define(st, "/Looks/M/st")
        reader.CreateIdAttr("UsdPrimvarReader_float2")
        reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
        for name, file, cs, out, typ in (
                ("diffuseColor", "diff.png", "sRGB", "rgb", Sdf.ValueTypeNames.Color3f),
                ("normal", "normal.png", "raw", "rgb", Sdf.ValueTypeNames.Normal3f)):
            tex = UsdShade.Shader.Define(st, f"/Looks/M/{name}_tex")
            tex.CreateIdAttr("UsdUVTexture")
            tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(f"./{file}")
            tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set(cs)
            tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("repeat")
            tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("repeat")
            tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
                reader.ConnectableAPI(), "result")
            if name == "normal":
                tex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set((2, 2, 2, 1))
                tex.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set((-1, -1, -1, 0))
            src = tex.CreateOutput(out, Sdf.ValueTypeNames.Float3)
            sh.CreateInput(name, typ).ConnectToSource(src)
    else:
        sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set((0.6, 0.55, 0.5))
    prims = []
    if light != "dome":
        pl = UsdGeom.Mesh.Define(st, "/World/plane")
        pl.GetPointsAttr().Set([(-4, 0, -4), (4, 0, -4), (4, 0, 4), (-4, 0, 4)])
        pl.GetFaceVertexCountsAttr().Set([4])
        pl.GetFaceVertexIndicesAttr().Set([0, 3, 2, 1])
        pl.GetSubdivisionSchemeAttr().Set("none")
        st_pv = UsdGeom.PrimvarsAPI(pl).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                      UsdGeom.Tokens.vertex)
        st_pv.Set([(0, 0), (4, 0), (4, 4), (0, 4)])
        prims.append(pl)
    if ball:
        sp = UsdGeom.Sphere.Define(st, "/World/ball")
        sp.AddTranslateOp().Set(Gf.Vec3d(0, 1, 0))
        sp.GetRadiusAttr().Set(0.8)
        prims.append(sp)
    for p in prims:
        UsdShade.MaterialBindingAPI.Apply(p.GetPrim()).Bind(mat)
    if light == "distant":
        lt = UsdLux.DistantLight.Define(st, "/L")
        lt.AddRotateXOp().Set(-50)
        lt.CreateIntensityAttr(2.0)
        lt.CreateAngleAttr(5)
        lt.CreateNormalizeAttr(True)
    elif light == "sphere":
        lt = UsdLux.SphereLight.Define(st, "/L")
        lt.AddTranslateOp().Set(Gf.Vec3d(1.5, 3, 1))
        lt.CreateRadiusAttr(0.3)
        lt.CreateIntensityAttr(30)
        lt.CreateNormalizeAttr(True)
    elif light == "spot":
        lt = UsdLux.SphereLight.Define(st, "/L")
        lt.AddTranslateOp().Set(Gf.Vec3d(0, 4, 0))
        lt.AddRotateXOp().Set(-90)
        lt.CreateRadiusAttr(0.1)
        lt.CreateIntensityAttr(60)
        lt.CreateNormalizeAttr(True)
        shaping = UsdLux.ShapingAPI.Apply(lt.GetPrim())
        shaping.CreateShapingConeAngleAttr(30)
        shaping.CreateShapingConeSoftnessAttr(0.3)
    elif light in ("rect", "disk"):
        lt = (UsdLux.RectLight if light == "rect" else UsdLux.DiskLight).Define(st, "/L")
        lt.AddTranslateOp().Set(Gf.Vec3d(0, 3, 1))
        lt.AddRotateXOp().Set(-70)
        if light == "rect":
            lt.CreateWidthAttr(1.5)
            lt.CreateHeightAttr(0.8)
        else:
            lt.CreateRadiusAttr(0.6)
        lt.CreateIntensityAttr(8)
    elif light == "cylinder":
        lt = UsdLux.CylinderLight.Define(st, "/L")
        lt.AddTranslateOp().Set(Gf.Vec3d(0, 2.6, 1))
        lt.CreateLengthAttr(2)
        lt.CreateRadiusAttr(0.1)
        lt.CreateIntensityAttr(8)
    elif light == "ies":
        lt = UsdLux.SphereLight.Define(st, "/L")
        lt.AddTranslateOp().Set(Gf.Vec3d(0.5, 3.5, 0.5))
        lt.AddRotateXOp().Set(-90)                   # -Z (the profile's nadir) points down
        lt.CreateRadiusAttr(0.05)
        lt.CreateIntensityAttr(400)
        lt.CreateNormalizeAttr(True)
        shaping = UsdLux.ShapingAPI.Apply(lt.GetPrim())
        shaping.CreateShapingIesFileAttr().Set(str(IES_FILE))
        shaping.CreateShapingIesNormalizeAttr().Set(True)
    elif light == "rect_tex":
        half = np.zeros((8, 16, 3), np.uint8)
        half[:, :8] = (230, 40, 30)
        half[:, 8:] = (30, 200, 60)
        _write_texture(path.parent / "emit.png", half)
        lt = UsdLux.RectLight.Define(st, "/L")
        lt.AddTranslateOp().Set(Gf.Vec3d(0, 3, 1))
        lt.AddRotateXOp().Set(-70)
        lt.CreateWidthAttr(2.0)
        lt.CreateHeightAttr(0.8)
        lt.CreateIntensityAttr(8)
        lt.CreateTextureFileAttr().Set("./emit.png")
    elif light == "dome":
        UsdLux.DomeLight.Define(st, "/L").CreateIntensityAttr(1.0)
    st.Save()
    return str(path)


_REFERENCES: dict = {}


def _reference(path):
    if path not in _REFERENCES:
        _REFERENCES[path] = reference_pair(path, W, H, SPP)
    return _REFERENCES[path]


def _gl(path, preset):
    eng = Engine(settings=apply_preset(RenderSettings(), preset))
    eng.open(path)
    eng.prepare_range([None], width=W, height=H)
    img = eng.render(None, width=W, height=H).aovs["color"]
    eng.close()
    return img


CASES = [("distant", False), ("sphere", False), ("spot", False), ("rect", False),
         ("disk", False), ("cylinder", False), ("sphere", True)]


@pytest.mark.parametrize("light,textured", CASES)
@pytest.mark.parametrize("preset", ["draft", "preview", "final"])
def test_gl_preset_within_budget_of_reference(tmp_path_factory, light, textured, preset):
    path = _stage(tmp_path_factory.mktemp(f"{light}{textured}"), light, textured)
    reference, floor = _reference(path)
    assert reference[..., :3].mean() > 0.02          # a lit image, not black
    err = Comparer(reference).errors(_gl(path, preset))
    assert err.flip_mean <= floor + FLIP_BUDGET[preset], (err, floor)


def test_uniform_dome_on_a_convex_sphere_matches(tmp_path):
    """Without occluders the GL dome (split-sum + SH, no occlusion) agrees with the traced
    dome; with the ball on a plane it does not (the GL dome casts no shadow: reported in the
    accuracy bench), which the preset budgets do not cover."""
    path = _stage(tmp_path, "dome", ball=True)
    reference, floor = _reference(path)
    err = Comparer(reference).errors(_gl(path, "final"))
    assert err.flip_mean <= floor + FLIP_BUDGET["final"], (err, floor)


@pytest.mark.parametrize("light", ["ies", "rect_tex"])
def test_ies_and_rect_texture_agree_with_the_reference(tmp_path, light):
    """The reference emits the full-resolution IES profile and the rect light's texture
    (materials/lights.py twins). The IES light agrees with the GL effect's resampled table
    within the final budget. For the textured rect light the GL diffuse is the texture's mean
    times the form factor (exact only far from the light, README): the mean radiance agrees
    within 5 %, while the reference shows the red half of the texture (its +X side, per the
    schema's orientation) lighting the +X side of the floor."""
    path = _stage(tmp_path, light)
    reference, floor = _reference(path)
    gl = _gl(path, "final")
    assert reference[..., :3].mean() > 0.01
    ratio = gl[..., :3].mean() / reference[..., :3].mean()
    assert abs(ratio - 1.0) < 0.05, ratio
    if light == "ies":
        err = Comparer(reference).errors(gl)
        assert err.flip_mean <= floor + FLIP_BUDGET["final"], (err, floor)
    else:
        left, right = reference[:, : W // 2], reference[:, W // 2:]
        red_green = [float(h[..., 0].sum() / h[..., 1].sum()) for h in (left, right)]
        assert red_green[1] > 1.2 * red_green[0], red_green
