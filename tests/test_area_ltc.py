"""Area-light specular by linearly transformed cosines (materials/ltc.py, shaders/lights.glsl
AREA_SPECULAR_LTC): the shipped fit against the numpy BRDF, the LTC integral against brute-
force integration of the BRDF over the light's polygon (a roughness sweep), the GL effect
against its numpy twin (delegate/lights/{rect,disk,sphere}.py ``specular``), and GL against
the reference renderer on small specular stages."""
from __future__ import annotations

import math

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

from hdfx.materials import brdf, ltc

N = 48


# ---------------------------------------------------------------------------------------------
# The table


def test_shipped_table_is_fitted_to_todays_brdf():
    t = ltc.shipped()
    assert t is not None, ("materials/ltc_table.npz was fitted to another brdf.py: run "
                           "`python -m hdfx.materials.ltc` and commit the file")
    assert np.isfinite(t).all()
    # The lobe energies against the BRDF's own furnace quadrature (an independent
    # integration: brdf.albedo_estimate) at specular colour 1 (F0 = F90 = 1: A + B).
    mus, roughs = ltc.coords(ltc.SIZE)
    for i, j in ((0, 0), (8, 4), (16, 16), (24, 28), (31, 10)):
        mu = max(mus[j], 1e-3)
        p = brdf.SurfaceParams(diffuse_color=(0.0, 0.0, 0.0), use_specular_workflow=1,
                               specular_color=(1.0, 1.0, 1.0), roughness=roughs[i])
        v = np.array([math.sqrt(1.0 - mu * mu), 0.0, mu])
        e = brdf.albedo_estimate(p, np.array([0.0, 0.0, 1.0]), v, samples=64)[0]
        assert t[i, j, 4] + t[i, j, 5] == pytest.approx(e, abs=0.01), (i, j)
    # A fresh fit of a few entries gives the same lobe (compared by its integral over
    # polygons, since a warm start can land on an equivalent matrix).
    for i, j in ((10, 3), (20, 20)):
        fresh = ltc.fit_entry(max(mus[j], 1e-3), roughs[i])
        stored = ltc.entry_minv(t[i, j].astype(np.float64))
        for verts in _some_polygons():
            a = ltc.polygon_integral(verts, fresh["minv"])
            b = ltc.polygon_integral(verts, stored)
            assert a == pytest.approx(b, abs=0.01 + 0.02 * a), (i, j)


def _some_polygons():
    yield np.array([[-1.0, -0.5, 1.0], [1.0, -0.5, 1.0], [1.0, 0.5, 1.0], [-1.0, 0.5, 1.0]])
    yield np.array([[-2.0, -0.3, 0.5], [-0.5, -0.3, 0.5], [-0.5, 0.3, 1.5], [-2.0, 0.3, 1.5]])


def test_table_uses_the_shipped_copy_without_a_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HDFX_CACHE_DIR", str(tmp_path))
    assert np.array_equal(ltc.table(), ltc.shipped())
    assert not (tmp_path / "luts").exists(), "the shipped table was fitted again"


# ---------------------------------------------------------------------------------------------
# LTC integral vs brute force (the oracle: the BRDF integrated over the polygon's area)


def _rect(centre, tilt_deg, w, h):
    a = math.radians(tilt_deg)
    u = np.array([1.0, 0.0, 0.0]) * w / 2
    v = np.array([0.0, math.cos(a), math.sin(a)]) * h / 2
    c = np.asarray(centre, float)
    return np.array([c - u - v, c + u - v, c + u + v, c - u + v])


@pytest.mark.parametrize("roughness", [0.1, 0.25, 0.5, 0.8])
def test_ltc_integral_matches_brute_force_near_the_mirror_direction(roughness):
    """A rect light in the lobe's main part (around the mirror direction of views from 0 to
    70 degrees): the LTC polygon integral x the lobe's energy against the lobe integrated over
    the light's area by a 200^2 midpoint rule per triangle."""
    tab = ltc.table()
    alpha = float(brdf.roughness_to_alpha(roughness))
    n = np.array([0.0, 0.0, 1.0])
    worst = 0.0
    for view in (0.0, 30.0, 50.0, 70.0):
        t = math.radians(view)
        v = np.array([math.sin(t), 0.0, math.cos(t)])
        mirror = np.array([-math.sin(t), 0.0, math.cos(t)])
        for size in (0.4, 1.5):
            centre = mirror * 2.0
            verts = _rect(centre, 90.0 - view, size, size * 0.6) if view else \
                _rect(centre, 0.0, size, size * 0.6)
            exact = ltc.brute_force_lobe(n, v, alpha, verts, 200)
            w, a, b = ltc.frame_minv(tab, n, v, alpha)
            approx = (a + b) * ltc.polygon_integral(verts, w)
            worst = max(worst, abs(approx / exact - 1.0))
    assert worst < 0.15, worst


@pytest.mark.parametrize("roughness", [0.1, 0.3, 0.6])
def test_back_scatter_tail_is_capped_at_the_representative_point(roughness):
    """A rect light behind the far end of a glossy floor's grazing view (on the viewer's side):
    the fitted cosine's tail is 1.3-10x the lobe there; capped by the lobe's value at the
    representative point times the projected solid angle (lights.glsl ltc_bounded) it is
    within 5 % of the brute-force integral, and the cap does not bind at the mirror
    direction."""
    tab = ltc.table()
    alpha = float(brdf.roughness_to_alpha(roughness))
    a = math.radians(-60.0)
    hu = np.array([0.75, 0.0, 0.0])
    hv = np.array([0.0, math.cos(a), math.sin(a)]) * 0.4
    centre = np.array([0.0, 2.0, -1.5])
    emit = -np.cross(hu, hv) / np.linalg.norm(np.cross(hu, hv))
    n, cam = np.array([0.0, 1.0, 0.0]), np.array([0.0, 3.0, 6.0])
    for z, capped in ((-3.0, True), (-3.8, True), (1.0, False)):
        p = np.array([0.0, 0.0, z])
        v = (cam - p) / np.linalg.norm(cam - p)
        c = centre - p
        verts = ltc.rect_polygon(centre, hu, hv, p)
        exact = ltc.brute_force_lobe(n, v, alpha, verts, 120)
        w, ea, eb = ltc.frame_minv(tab, n, v, alpha)
        raw = (ea + eb) * ltc.polygon_integral(verts, w)
        d = ltc.reflect_point_on_plane(c, emit, n, v) - c
        su = np.clip(d @ hu / (hu @ hu), -1, 1)
        sw = np.clip(d @ hv / (hv @ hv), -1, 1)
        bound = ltc.tail_bound(n, v, alpha, c + hu * su + hv * sw, ltc.polygon_ff(verts, n))
        if capped:
            assert raw > 1.3 * exact                       # the cosine's tail, uncapped
            assert min(raw, bound) == pytest.approx(exact, rel=0.05), (z, raw, bound, exact)
        else:
            assert bound > raw                             # no cap near the mirror direction


# ---------------------------------------------------------------------------------------------
# GL vs numpy twin and vs the reference


def _stage(path, kind: str, roughness: float, view: float, coat: bool = False,
           specular_only: bool = True) -> dict:
    st = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(st, UsdGeom.Tokens.z)
    pl = UsdGeom.Mesh.Define(st, "/Plane")
    pl.CreatePointsAttr([(-4, -4, 0), (4, -4, 0), (4, 4, 0), (-4, 4, 0)])
    pl.CreateFaceVertexCountsAttr([4])
    pl.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    pl.CreateSubdivisionSchemeAttr("none")
    mat = UsdShade.Material.Define(st, "/M")
    sh = UsdShade.Shader.Define(st, "/M/PS")
    sh.CreateIdAttr("UsdPreviewSurface")
    ins = {"useSpecularWorkflow": ("Int", 1),
           "diffuseColor": ("Color3f", (0, 0, 0) if specular_only else (0.4, 0.4, 0.4)),
           "specularColor": ("Color3f", (0.5, 0.5, 0.5)), "roughness": ("Float", roughness)}
    if coat:
        ins.update({"clearcoat": ("Float", 1.0), "clearcoatRoughness": ("Float", 0.1)})
    for k, (tname, value) in ins.items():
        sh.CreateInput(k, getattr(Sdf.ValueTypeNames, tname)).Set(value)
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(pl.GetPrim()).Bind(mat)
    t = math.radians(view)
    if kind == "rect":
        lt = UsdLux.RectLight.Define(st, "/L")
        lt.CreateWidthAttr(1.2)
        lt.CreateHeightAttr(0.6)
    elif kind == "disk":
        lt = UsdLux.DiskLight.Define(st, "/L")
        lt.CreateRadiusAttr(0.4)
    else:
        lt = UsdLux.SphereLight.Define(st, "/L")
        lt.CreateRadiusAttr(0.3)
    # Above the plane's centre at the mirror direction of the view, facing the centre.
    lt.AddTranslateOp().Set(Gf.Vec3d(0, 1.5 * math.sin(t), 1.5 * math.cos(t)))
    lt.AddRotateXOp().Set(-view)
    lt.CreateIntensityAttr(4.0)
    UsdLux.ShadowAPI.Apply(lt.GetPrim()).CreateShadowEnableAttr(False)
    cam = UsdGeom.Camera.Define(st, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(30.0)        # 3 units across
    cam.CreateVerticalApertureAttr(30.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 100))
    cam.AddTranslateOp().Set(Gf.Vec3d(0, -10 * math.sin(t), 10 * math.cos(t)))
    cam.AddRotateXOp().Set(view)
    st.GetRootLayer().Save()
    return {"centre": np.array([0.0, 1.5 * math.sin(t), 1.5 * math.cos(t)]),
            "u": np.array([1.0, 0.0, 0.0]), "v": np.array([0.0, math.cos(t), -math.sin(t)])}


def _pixel_points(view: float):
    """World points of the plane z = 0 under each pixel centre of the tilted orthographic
    camera, and the (constant) direction towards the viewer."""
    t = math.radians(view)
    cam = np.array([0.0, -10 * math.sin(t), 10 * math.cos(t)])
    up = np.array([0.0, math.cos(t), math.sin(t)])
    d = np.array([0.0, math.sin(t), -math.cos(t)])
    j, i = np.meshgrid(np.arange(N), np.arange(N))
    x = ((j + 0.5) / N - 0.5) * 3.0
    y = (0.5 - (i + 0.5) / N) * 3.0
    o = cam + x[..., None] * np.array([1.0, 0.0, 0.0]) + y[..., None] * up
    return o + (-o[..., 2] / d[2])[..., None] * d, -d


@pytest.mark.parametrize("kind,roughness,coat", [("rect", 0.2, False), ("rect", 0.6, False),
                                                 ("disk", 0.3, False), ("sphere", 0.3, False),
                                                 ("rect", 0.5, True)])
def test_gl_matches_the_numpy_twin(make_engine, tmp_path, kind, roughness, coat):
    from hdfx.lights import disk, rect, sphere

    view = 40.0
    g = _stage(tmp_path / "s.usda", kind, roughness, view, coat)
    e = make_engine(str(tmp_path / "s.usda"), samples=1, color_target="f4", area_specular="ltc")
    gl = e.render(None, camera="/cam", width=N, height=N).aovs["color"][..., 0]
    pts, v = _pixel_points(view)
    params = brdf.SurfaceParams(diffuse_color=(0, 0, 0), use_specular_workflow=1,
                                specular_color=(0.5, 0.5, 0.5), roughness=roughness,
                                clearcoat=1.0 if coat else 0.0, clearcoat_roughness=0.1)
    n = np.array([0.0, 0.0, 1.0])
    got, want = [], []
    for i in range(1, N, 4):
        for j in range(1, N, 4):
            p = pts[i, j]
            if kind == "rect":
                s = rect.specular(params, p, n, v, g["centre"], g["u"] * 0.6, g["v"] * 0.3, 4.0)
            elif kind == "disk":
                s = disk.specular(params, p, n, v, g["centre"], g["u"] * 0.4, g["v"] * 0.4, 4.0)
            else:
                s = sphere.specular(params, p, n, v, g["centre"], 0.3, 4.0)
            got.append(float(gl[i, j]))
            want.append(float(s[0]))
    got, want = np.array(got), np.array(want)
    assert want.max() > 0.05                       # the highlight is in the samples
    assert np.abs(got - want).max() <= 0.01 * want.max() + 1e-4, np.abs(got - want).max()


def _gl_and_reference(make_engine, path, spp=24):
    from hdfx.reference.integrator import ReferenceRenderer

    out = {}
    for mode in ("ltc", "point"):
        e = make_engine(str(path), samples=1, color_target="f4", area_specular=mode)
        out[mode] = e.render(None, camera="/cam", width=N, height=N).aovs["color"]
        if mode == "ltc":
            ref = ReferenceRenderer(e, threads=2)
            a = ref.render(None, camera="/cam", width=N, height=N, spp=spp, seed=1)
            b = ref.render(None, camera="/cam", width=N, height=N, spp=spp, seed=2)
            out["ref"], out["ref2"] = a.aovs["color"], b.aovs["color"]
    return out


@pytest.mark.parametrize("kind", ["rect", "disk", "sphere"])
@pytest.mark.parametrize("roughness", [0.15, 0.5])
def test_ltc_agrees_with_the_reference_better_than_the_point(make_engine, tmp_path, kind,
                                                             roughness):
    """A glossy plane (specular only) under each area light seen at 40 degrees: the LTC
    reflection holds the reference's energy within 10 % and its HDR-FLIP stays within the
    final preset's budget above the reference's own noise floor; the representative point
    (the model before, area_specular "point") is measurably worse."""
    pytest.importorskip("embreex")
    pytest.importorskip("flip_evaluator")
    from hdfx.quality import FLIP_BUDGET
    from hdfx.reference.metrics import Comparer

    _stage(tmp_path / "s.usda", kind, roughness, 40.0)
    out = _gl_and_reference(make_engine, tmp_path / "s.usda")
    ref = 0.5 * (out["ref"] + out["ref2"])
    c = Comparer(ref)
    floor = Comparer(out["ref"]).errors(out["ref2"]).flip_mean
    err = {m: c.errors(out[m]).flip_mean for m in ("ltc", "point")}
    ratio = {m: float(out[m][..., 0].sum() / ref[..., 0].sum()) for m in ("ltc", "point")}
    assert ref[..., 0].max() > 0.05
    assert abs(ratio["ltc"] - 1.0) < 0.10, ratio
    assert err["ltc"] <= floor + FLIP_BUDGET["final"], (err, floor)
    assert err["ltc"] < err["point"], err
