"""Refraction through translucent UsdPreviewSurfaces in the reference renderer (bounces > 1)
and the dielectric BSDF functions of materials/sampling.py.

Every expectation is derived here, not taken from the code under test: the Fresnel
reflectance in its textbook trigonometric form, Snell's law in vector form, GGX visible
normals written out from Heitz 2018 for an independent quadrature of the transmitted
fraction, the lateral displacement of a ray by a plane-parallel slab (d sin(t - t') /
cos(t')), and rays traced through an ideal sphere with Snell's law for the inverted image of
a ball lens. Scenes are lit by emission only where the exact picture matters (no light, no
dome: a pixel's value does not depend on random numbers but for the Fresnel split), so the
``--bounces 1`` comparison can be bit-exact.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("embreex")

from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade  # noqa: E402

from hdfx.engine import Engine, RenderSettings  # noqa: E402
from hdfx.materials import sampling  # noqa: E402
from hdfx.materials.brdf import f0_from_ior, roughness_to_alpha  # noqa: E402
from hdfx.reference.integrator import ReferenceRenderer  # noqa: E402

IOR = 1.5
GLASS = {"diffuseColor": (0.0, 0.0, 0.0), "opacity": 0.0, "ior": IOR, "roughness": 0.0}


# --------------------------------------------------------------------------- stage helpers
def _new_stage(tmp_path, name, width_units, tilt_deg=0.0, aspect=1.0):
    """An orthographic camera looking at the origin along -Z, turned ``tilt_deg`` about Y
    (its view direction is then (-sin t, 0, -cos t)); the view is ``width_units`` wide and
    ``width_units / aspect`` high (render at that aspect)."""
    path = str(tmp_path / f"{name}.usda")
    st = Usd.Stage.CreateNew(path)
    UsdGeom.SetStageUpAxis(st, "Z")
    cam = UsdGeom.Camera.Define(st, "/main_cam")
    t = math.radians(tilt_deg)
    cam.AddTranslateOp().Set(Gf.Vec3d(20 * math.sin(t), 0, 20 * math.cos(t)))
    cam.AddRotateYOp().Set(float(tilt_deg))
    cam.GetProjectionAttr().Set("orthographic")
    cam.GetHorizontalApertureAttr().Set(width_units * 10)
    cam.GetVerticalApertureAttr().Set(width_units * 10 / aspect)
    cam.GetClippingRangeAttr().Set(Gf.Vec2f(0.1, 100))
    return st, path


def _material(st, name, values):
    mat = UsdShade.Material.Define(st, f"/Looks/{name}")
    sh = UsdShade.Shader.Define(st, f"/Looks/{name}/S")
    sh.CreateIdAttr("UsdPreviewSurface")
    types = {"diffuseColor": Sdf.ValueTypeNames.Color3f,
             "emissiveColor": Sdf.ValueTypeNames.Color3f,
             "specularColor": Sdf.ValueTypeNames.Color3f,
             "useSpecularWorkflow": Sdf.ValueTypeNames.Int}
    for k, v in values.items():
        sh.CreateInput(k, types.get(k, Sdf.ValueTypeNames.Float)).Set(v)
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    return mat


def _quad(st, path, x0, x1, y0, y1, z, mat):
    m = UsdGeom.Mesh.Define(st, path)
    m.GetPointsAttr().Set([(x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z)])
    m.GetFaceVertexCountsAttr().Set([4])
    m.GetFaceVertexIndicesAttr().Set([0, 1, 2, 3])
    m.GetSubdivisionSchemeAttr().Set("none")
    UsdShade.MaterialBindingAPI.Apply(m.GetPrim()).Bind(mat)
    return m


def _emissive_pair(st):
    """A bright (emission 1, nothing else) and a dark (black, no specular) material."""
    off = {"diffuseColor": (0.0, 0.0, 0.0), "useSpecularWorkflow": 1,
           "specularColor": (0.0, 0.0, 0.0)}
    bright = _material(st, "Bright", {**off, "emissiveColor": (1.0, 1.0, 1.0)})
    dark = _material(st, "Dark", off)
    return bright, dark


def _render(path, bounces, size, spp=8, seed=0, deactivate=()):
    eng = Engine(settings=RenderSettings(samples=1))
    stage = Usd.Stage.Open(path)
    with Usd.EditContext(stage, stage.GetSessionLayer()):
        for p in deactivate:
            stage.GetPrimAtPath(p).SetActive(False)
    eng.open(stage)
    ref = ReferenceRenderer(eng, bounces=bounces)
    frame = ref.render(None, width=size[0], height=size[1], spp=spp, seed=seed)
    eng.close()
    return frame.aovs["color"]


# --------------------------------------------------------------------------- BSDF functions
def _fresnel_textbook(theta_i, n):
    """Unpolarised Fresnel reflectance from the trigonometric form (Born & Wolf)."""
    s = math.sin(theta_i) / n
    if s >= 1.0:
        return 1.0
    tt = math.asin(s)
    if theta_i == 0.0:
        return ((n - 1) / (n + 1)) ** 2
    rs = math.sin(tt - theta_i) / math.sin(tt + theta_i)
    rp = math.tan(theta_i - tt) / math.tan(theta_i + tt)
    return 0.5 * (rs * rs + rp * rp)


def test_exact_fresnel_matches_the_textbook_form_and_the_brdf_f0():
    angles = np.radians([0.0, 10.0, 30.0, 45.0, 60.0, 80.0, 89.0])
    for eta in (IOR, 1.0 / IOR, 1.33, 2.4):
        got = sampling.fresnel_dielectric(np.cos(angles), np.full(len(angles), eta))
        want = [_fresnel_textbook(a, eta) for a in angles]
        assert np.allclose(got, want, atol=1e-12)
    # Normal incidence is the F0 of the reflection lobe of brdf.py (consistent lobes).
    assert math.isclose(float(sampling.fresnel_dielectric(1.0, IOR)), float(f0_from_ior(IOR)))
    # Beyond the critical angle from inside: total internal reflection.
    crit = math.asin(1.0 / IOR)
    assert float(sampling.fresnel_dielectric(math.cos(crit + 1e-3), 1.0 / IOR)) == 1.0
    assert float(sampling.fresnel_dielectric(math.cos(crit - 1e-3), 1.0 / IOR)) < 1.0
    # Reciprocity of a refracted pair: F(t_i, eta) = F(t_t, 1 / eta).
    ti = math.radians(50.0)
    tt = math.asin(math.sin(ti) / IOR)
    assert math.isclose(float(sampling.fresnel_dielectric(math.cos(ti), IOR)),
                        float(sampling.fresnel_dielectric(math.cos(tt), 1.0 / IOR)),
                        rel_tol=1e-12)


def _rows(vec, m):
    return np.broadcast_to(np.asarray(vec, float), (m, 3)).copy()


@pytest.mark.parametrize("eta", [IOR, 1.0 / IOR])
@pytest.mark.parametrize("theta", [0.0, 35.0, 70.0])
def test_smooth_samples_obey_snell_and_fresnel(eta, theta):
    """Roughness 0: every transmitted direction satisfies Snell's law in vector form
    (eta * tangential(l) = -tangential(v), l below the surface), every reflected one is the
    mirror direction, and the transmitted share is 1 - F (total internal reflection from
    inside beyond the critical angle)."""
    m = 20000
    t = math.radians(theta)
    n = _rows((0.0, 0.0, 1.0), m)
    v = _rows((math.sin(t), 0.0, math.cos(t)), m)
    alpha = float(roughness_to_alpha(0.0))
    rng = np.random.default_rng(5)
    l, w, _pdf, trans = sampling.dielectric_sample(n, v, alpha, eta, rng.random((m, 3)))
    tang_l = l - n * np.sum(l * n, -1, keepdims=True)
    tang_v = v - n * np.sum(v * n, -1, keepdims=True)
    assert np.allclose(eta * tang_l[trans], -tang_v[trans], atol=1e-12)
    assert np.all(l[trans, 2] < 0.0)
    mirror = 2.0 * np.sum(v * n, -1, keepdims=True) * n - v
    assert np.allclose(l[~trans], mirror[~trans], atol=1e-12)
    assert np.all(w == 1.0)
    f = _fresnel_textbook(t, eta)
    share = trans.mean()
    assert abs(share - (1.0 - f)) <= 4.0 * math.sqrt(f * (1 - f) / m) + 1e-12
    if eta < 1 and math.sin(t) > eta:
        assert not trans.any()


def _polar_grid(axis, k):
    """Midpoint quadrature over the whole sphere of directions in polar coordinates about
    ``axis``, graded towards it (theta = pi s^3): resolves a narrow lobe around ``axis``.
    Returns (dirs (M,3), solid-angle weights (M,))."""
    s = (np.arange(k) + 0.5) / k
    theta = np.pi * s ** 3
    dtheta = 3.0 * np.pi * s ** 2 / k
    phi = 2.0 * np.pi * (np.arange(2 * k) + 0.5) / (2 * k)
    tt, pp = np.meshgrid(theta, phi, indexing="ij")
    wts = (np.sin(tt) * dtheta[:, None] * (2.0 * np.pi / (2 * k))).ravel()
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    t = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    t /= np.linalg.norm(t)
    b = np.cross(a, t)
    st = np.sin(tt)
    dirs = (st * np.cos(pp))[..., None] * t + (st * np.sin(pp))[..., None] * b + \
        np.cos(tt)[..., None] * a
    return dirs.reshape(-1, 3), wts


def _snell(v, eta):
    """-v refracted at the plane z = 0 (normal +z) into relative index eta."""
    c = v[2]
    ct = math.sqrt(1.0 - (1.0 - c * c) / (eta * eta))
    return -np.asarray(v) / eta + (c / eta - ct) * np.array([0.0, 0.0, 1.0])


def _ggx_visible_fraction(v, alpha, eta, k=600):
    """Independent quadrature over microfacet normals h of the GGX distribution of visible
    normals (Heitz 2018: D_v(h) = G1(v) max(v.h, 0) D(h) / v.z, Smith G1 for GGX, D the
    Trowbridge-Reitz NDF): the shares of the visible normals that reflect, F(v.h), and that
    refract into the lower hemisphere, 1 - F (zero under total internal reflection)."""
    # Graded towards the pole, where D peaks: cos(theta_h) = 1 - s^3.
    s = (np.arange(k) + 0.5) / k
    cos_h = 1.0 - s ** 3
    dcos = 3.0 * s ** 2 / k
    phi = 2.0 * np.pi * (np.arange(2 * k) + 0.5) / (2 * k)
    cc, pp = np.meshgrid(cos_h, phi, indexing="ij")
    dd = np.broadcast_to(dcos[:, None], cc.shape) * (2.0 * np.pi / (2 * k))
    sin_h = np.sqrt(1.0 - cc * cc)
    h = np.stack([sin_h * np.cos(pp), sin_h * np.sin(pp), cc], -1)
    a2 = alpha * alpha
    d = a2 / (np.pi * (cc * cc * (a2 - 1.0) + 1.0) ** 2)
    vz = v[2]
    lam = (-1.0 + math.sqrt(1.0 + a2 * (1.0 - vz * vz) / (vz * vz))) / 2.0
    g1 = 1.0 / (1.0 + lam)
    vh = h @ v
    dv = g1 * np.maximum(vh, 0.0) * d / vz
    sin2_t = (1.0 - vh * vh) / (eta * eta)
    ct = np.sqrt(np.maximum(1.0 - sin2_t, 0.0))
    rs = (vh - eta * ct) / (vh + eta * ct)
    rp = (eta * vh - ct) / (eta * vh + ct)
    f = np.where(sin2_t >= 1.0, 1.0, 0.5 * (rs * rs + rp * rp))
    lt = -v[None, None] / eta + (vh / eta - ct)[..., None] * h     # Snell about h
    lr = 2.0 * vh[..., None] * h - v[None, None]
    below = (lt[..., 2] < 0.0) & (sin2_t < 1.0)
    above = lr[..., 2] > 0.0
    return (float(np.sum(dv * f * above * dd)), float(np.sum(dv * (1.0 - f) * below * dd)))


@pytest.mark.parametrize("eta", [IOR, 1.0 / IOR])
@pytest.mark.parametrize("roughness,theta", [(0.3, 0.0), (0.3, 60.0), (0.6, 40.0)])
def test_btdf_pdf_integrates_to_the_transmitted_fraction(eta, roughness, theta):
    """Quadrature of dielectric_pdf over the far hemisphere = the share of GGX visible
    normals that refract (1 - F), from an independent quadrature over h; the near
    hemisphere gives the reflected share. Quadrature of dielectric_eval over the sphere =
    the mean sampler weight (a wrong sampling density would break this equality)."""
    alpha = float(roughness_to_alpha(roughness))
    t = math.radians(theta)
    vv = np.array([math.sin(t), 0.0, math.cos(t)])
    want_r, want_t = _ggx_visible_fraction(vv, alpha, eta)
    integral = {}
    # One grid graded about each lobe's peak (the refracted and the mirror direction).
    tir = math.sin(t) >= eta
    for name, axis, side in (("t", (0, 0, -1) if tir else _snell(vv, eta), -1.0),
                             ("r", (-vv[0], -vv[1], vv[2]), 1.0)):
        dirs, dw = _polar_grid(axis, 600)
        keep = dirs[:, 2] * side > 0
        dirs, dw = dirs[keep], dw[keep]
        m = len(dirs)
        n, v = _rows((0, 0, 1), m), _rows(vv, m)
        f_r, f_t = sampling.dielectric_lobes(n, v, dirs, alpha, eta)
        integral[name] = (float(np.sum(sampling.dielectric_pdf(n, v, dirs, alpha, eta) * dw)),
                          float(np.sum((f_t if name == "t" else f_r) * dw)))
    (p_t, albedo_t), (p_r, albedo_r) = integral["t"], integral["r"]
    assert abs(p_t - want_t) < 5e-4, (p_t, want_t)
    assert abs(p_r - want_r) < 5e-4, (p_r, want_r)
    k = 200000
    rng = np.random.default_rng(11)
    _l, w, _p, trans = sampling.dielectric_sample(_rows((0, 0, 1), k), _rows(vv, k), alpha,
                                                 eta, rng.random((k, 3)))
    se = w.std() / math.sqrt(k)
    assert abs(np.mean(w * trans) - albedo_t) < 4 * se + 1e-3
    assert abs(np.mean(w * ~trans) - albedo_r) < 4 * se + 1e-3
    # Single scattering: never more than what arrives; weights G2/G1 <= 1.
    assert albedo_t + albedo_r <= 1.0 + 3e-3 and w.max() <= 1.0 + 1e-9


# --------------------------------------------------------------------------- renders
def test_white_furnace_of_a_smooth_glass_sphere(tmp_path):
    """A clear glass sphere (ior 1.5, opacity 0, roughness 0) under a uniform white dome:
    reflection and refraction split the light without loss or gain, and every path leaves
    the sphere again (total internal reflection included), so every pixel the sphere covers
    shows the dome's radiance 1."""
    st, path = _new_stage(tmp_path, "furnace", 4.0)
    mat = _material(st, "Glass", GLASS)
    ball = UsdGeom.Sphere.Define(st, "/World/ball")
    ball.GetRadiusAttr().Set(1.5)
    UsdShade.MaterialBindingAPI.Apply(ball.GetPrim()).Bind(mat)
    UsdLux.DomeLight.Define(st, "/Dome").CreateIntensityAttr(1.0)
    st.Save()
    img = _render(path, bounces=16, size=(40, 40), spp=8)
    a = img[..., 3]
    on = a > 0
    assert on.sum() > 0.4 * on.size
    # Premultiplied: a silhouette pixel's colour over its coverage is the sphere's radiance.
    straight = img[on, :3] / a[on, None]
    assert np.all(np.abs(straight - 1.0) < 1e-4), np.abs(straight - 1.0).max()
    # With one bounce the glass is the GL composite's: transparent, nothing covers a pixel.
    flat = _render(path, bounces=1, size=(40, 40), spp=2)
    assert np.all(flat[..., 3] == 0.0)


def test_half_opaque_glass_furnace_converges_to_one_from_below(tmp_path):
    """A sphere half white Lambert (specular off), half clear glass (opacity 0.5) in a white
    furnace: every part conserves energy, so the pixels tend to 1 as bounces grow and never
    pass it - the shadow rays' straight transmission and the refracting paths must not count
    the same light twice (they would: 1.13 at 8 bounces)."""
    st, path = _new_stage(tmp_path, "half", 4.0)
    mat = _material(st, "Half", {"diffuseColor": (1.0, 1.0, 1.0), "opacity": 0.5, "ior": IOR,
                                 "roughness": 0.0, "useSpecularWorkflow": 1,
                                 "specularColor": (0.0, 0.0, 0.0)})
    ball = UsdGeom.Sphere.Define(st, "/World/ball")
    ball.GetRadiusAttr().Set(1.5)
    UsdShade.MaterialBindingAPI.Apply(ball.GetPrim()).Bind(mat)
    UsdLux.DomeLight.Define(st, "/Dome").CreateIntensityAttr(1.0)
    st.Save()
    means = []
    for bounces in (4, 32):
        img = _render(path, bounces=bounces, size=(24, 24), spp=16)
        full = img[..., 3] > 0.999
        vals = img[full, 0]
        means.append(float(vals.mean()))
        se = vals.std(ddof=1) / math.sqrt(vals.size)
        assert means[-1] < 1.0 + 4.0 * se, (bounces, means[-1], se)
    assert means[0] < means[1] and means[1] > 0.97, means


def test_glass_sample_hard_cases_stay_finite_and_bounded():
    """translucent_sample over the NUMERICS.md ior list, the roughness range, grazing views,
    both sides, sheets, metallic and the specular workflow: weights finite in [0, 1], unit
    directions on the side their event chose; ior 1 passes straight through."""
    from hdfx.materials.brdf import SurfaceParams

    rng = np.random.default_rng(2)
    m = 4000
    th = np.radians(rng.uniform(0.0, 89.95, m))
    ph = rng.uniform(0.0, 2 * np.pi, m)
    v = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
    n = _rows((0, 0, 1), m)
    for ior in (-1.0, 0.0, 1.0, 1.0001, 1.5, 100.0, float("nan")):
        for rough in (0.0, 0.045, 0.5, 1.0):
            for metallic, spec in ((0.0, 0), (0.5, 0), (1.0, 1)):
                params = SurfaceParams(
                    diffuse_color=np.full((m, 3), 0.7), roughness=np.full(m, rough),
                    metallic=np.full(m, metallic), ior=np.full(m, ior),
                    use_specular_workflow=np.full(m, spec), opacity=np.zeros(m))
                entering = rng.random(m) < 0.5
                thin = rng.random(m) < 0.2
                l, w, trans = sampling.translucent_sample(params, n, v, entering, thin,
                                                          rng.random((m, 4)))
                assert np.all(np.isfinite(l)) and np.all(np.isfinite(w))
                assert np.all((w >= 0.0) & (w <= 1.0 + 1e-9))
                assert np.allclose(np.linalg.norm(l, axis=-1), 1.0)
                live = w.max(-1) > 0
                assert np.all(l[live & trans, 2] < 0) and np.all(l[live & ~trans, 2] > 0)
                if ior == 1.0 and metallic == 0.0:
                    assert np.allclose(l[trans], -v[trans])


def _slab_stage(tmp_path, tilt, d, edges):
    """Stripes of emission on the plane z = 0 (bright where x < edges[0] or x > edges[1]),
    under a glass slab from z = 1 to 1 + d much wider than the view; seen at ``tilt``."""
    st, path = _new_stage(tmp_path, "slab", 4.0, tilt, aspect=8.0)
    bright, dark = _emissive_pair(st)
    glass = _material(st, "Glass", GLASS)
    _quad(st, "/World/bg0", -30, edges[0], -30, 30, 0.0, bright)
    _quad(st, "/World/bg1", edges[0], edges[1], -30, 30, 0.0, dark)
    _quad(st, "/World/bg2", edges[1], 30, -30, 30, 0.0, bright)
    slab = UsdGeom.Cube.Define(st, "/World/slab")
    slab.GetSizeAttr().Set(1.0)
    slab.AddTranslateOp().Set(Gf.Vec3d(0, 0, 1.0 + d / 2))
    slab.AddScaleOp().Set(Gf.Vec3f(40.0, 40.0, d))
    UsdShade.MaterialBindingAPI.Apply(slab.GetPrim()).Bind(glass)
    st.Save()
    return path


def _edges(profile):
    """Sub-pixel columns (pixel centres at c + 0.5) where a bright-dark-bright profile
    crosses half its bright level, falling then rising."""
    level = 0.5 * np.median(profile[np.r_[0:6, -6:0]])
    x = np.arange(len(profile)) + 0.5
    out = []
    for i in range(len(profile) - 1):
        a, b = profile[i] - level, profile[i + 1] - level
        if a == 0 or a * b < 0:
            out.append(x[i] + a / (a - b))
    return out


def test_slab_shifts_but_does_not_deflect(tmp_path):
    """Seen through a plane-parallel glass slab of thickness d at incidence t, every ray
    leaves parallel to itself, displaced sideways by d sin(t - t') / cos(t') (t' from
    Snell): both edges of a background stripe move by that much in the image, the stripe
    keeps its width."""
    tilt, d, edges = 45.0, 1.0, (0.0, 1.2)
    path = _slab_stage(tmp_path, tilt, d, edges)
    w, h = 64, 8
    px = 4.0 / w
    through = _render(path, bounces=4, size=(w, h), spp=16).mean(axis=0)[:, 0]
    t = math.radians(tilt)
    tp = math.asin(math.sin(t) / IOR)
    shift = d * math.sin(t - tp) / math.cos(tp)
    # Image coordinate s of a ground point x: s = x cos t straight; the slab shortens the
    # rays' travel along -x by d (tan t - tan t'), so a point appears at s - shift.
    want = [w / 2 + (x * math.cos(t) - shift) / px for x in edges]
    got = _edges(through)
    assert len(got) == 2, got
    assert np.all(np.abs(np.array(got) - want) < 1.0), (got, want)
    width_straight = (edges[1] - edges[0]) * math.cos(t) / px
    assert abs((got[1] - got[0]) - width_straight) < 0.5
    # Two smooth interfaces transmit (1 - F)^2 / (1 - F^2) of the bright background.
    f = _fresnel_textbook(t, IOR)
    bright = np.median(through[:6])
    assert abs(bright - (1 - f) ** 2 / (1 - f * f)) < 0.03


def test_thin_sheet_transmits_straight(tmp_path):
    """An open mesh (a single quad) of glass is a thin sheet: the stripe behind it does not
    move, and a smooth sheet passes 1 - F of the light."""
    st, path = _new_stage(tmp_path, "sheet", 4.0, 45.0, aspect=8.0)
    bright, dark = _emissive_pair(st)
    glass = _material(st, "Glass", GLASS)
    _quad(st, "/World/bg0", -30, 0.0, -30, 30, 0.0, bright)
    _quad(st, "/World/bg1", 0.0, 1.2, -30, 30, 0.0, dark)
    _quad(st, "/World/bg2", 1.2, 30, -30, 30, 0.0, bright)
    _quad(st, "/World/sheet", -30, 30, -30, 30, 1.0, glass)
    st.Save()
    w = 64
    prof = _render(path, bounces=4, size=(w, 8), spp=16).mean(axis=0)[:, 0]
    t = math.radians(45.0)
    want = [w / 2 + x * math.cos(t) / (4.0 / w) for x in (0.0, 1.2)]
    assert np.all(np.abs(np.array(_edges(prof)) - want) < 0.5)
    assert abs(np.median(prof[:6]) - (1 - _fresnel_textbook(t, IOR))) < 0.03


def _ball_stage(tmp_path, radius=1.0, centre_z=2.0):
    """A glass ball above a plane whose emission is bright but for the quadrant x > 0,
    y > 0, seen straight down."""
    st, path = _new_stage(tmp_path, "ball", 3.0)
    bright, dark = _emissive_pair(st)
    glass = _material(st, "Glass", GLASS)
    _quad(st, "/World/q1", 0, 30, 0, 30, 0.0, dark)
    _quad(st, "/World/q2", -30, 0, 0, 30, 0.0, bright)
    _quad(st, "/World/q3", -30, 0, -30, 0, 0.0, bright)
    _quad(st, "/World/q4", 0, 30, -30, 0, 0.0, bright)
    ball = UsdGeom.Sphere.Define(st, "/World/ball")
    ball.GetRadiusAttr().Set(radius)
    ball.AddTranslateOp().Set(Gf.Vec3d(0, 0, centre_z))
    UsdShade.MaterialBindingAPI.Apply(ball.GetPrim()).Bind(glass)
    st.Save()
    return path


def _trace_ideal_ball(x, y, radius, cz):
    """Where vertical rays (0, 0, -1) through (x, y) meet z = 0 after refracting in and out
    of an ideal sphere (Snell at its true normals); NaN where they miss the sphere."""
    d = np.array([0.0, 0.0, -1.0])
    p = np.stack([x, y, np.full_like(x, cz + 5.0)], -1)
    c = np.array([0.0, 0.0, cz])

    def refract(i, nrm, eta):
        cos_i = -np.sum(i * nrm, -1, keepdims=True)
        k = 1 - (1 - cos_i ** 2) / eta ** 2
        return i / eta + (cos_i / eta - np.sqrt(k)) * nrm

    oc = p - c
    b = np.sum(oc * d, -1)
    disc = b * b - (np.sum(oc * oc, -1) - radius ** 2)
    hit = disc > 0
    t0 = -b - np.sqrt(np.where(hit, disc, 0.0))
    q = p + d * t0[..., None]
    nin = (q - c) / radius
    d1 = refract(np.broadcast_to(d, q.shape), nin, IOR)
    b1 = np.sum((q - c) * d1, -1)
    q2 = q + d1 * (-2.0 * b1)[..., None]                         # the chord's far end
    nout = (q2 - c) / radius
    d2 = refract(d1, -nout, 1.0 / IOR)
    s = -q2[..., 2] / d2[..., 2]
    g = q2 + d2 * s[..., None]
    g[~hit] = np.nan
    return g[..., 0], g[..., 1]


def test_glass_ball_inverts_the_background(tmp_path):
    """A glass ball focuses the camera's parallel rays 0.5 r behind itself (focal length
    n r / (2 (n - 1)) from its centre); the plane lies beyond that focus, so the ball's centre
    shows the background turned by 180 degrees and shrunk: the dark quadrant (x > 0, y > 0)
    appears at x < 0, y < 0. Pixel by pixel the render agrees with rays traced through an
    ideal sphere, wherever those land clear of the quadrant edges."""
    radius, cz, size = 1.0, 2.0, 48
    path = _ball_stage(tmp_path, radius, cz)
    img = _render(path, bounces=4, size=(size, size), spp=8)[..., 0]
    c = (np.arange(size) + 0.5) / size
    xx, yy = np.meshgrid(-1.5 + 3.0 * c, 1.5 - 3.0 * c)
    gx, gy = _trace_ideal_ball(xx, yy, radius, cz)
    centre = np.hypot(xx, yy) < 0.6 * radius
    clear = centre & (np.abs(gx) > 0.04) & (np.abs(gy) > 0.04)
    assert clear.sum() > 80
    ideal_dark = (gx > 0) & (gy > 0)
    seen_dark = img < 0.4
    assert np.mean(seen_dark[clear] == ideal_dark[clear]) > 0.98
    # The inversion itself: inside the centre the dark quadrant is the bottom-left one,
    # outside the ball (straight view) the top-right one.
    bl, tr = centre & (xx < -0.1) & (yy < -0.1), centre & (xx > 0.1) & (yy > 0.1)
    assert seen_dark[bl].mean() > 0.95 and seen_dark[tr].mean() < 0.05
    out = np.hypot(xx, yy) > 1.1 * radius
    assert np.all(seen_dark[out & (xx > 0.05) & (yy > 0.05)])
    assert not np.any(seen_dark[out & ((xx < -0.05) | (yy < -0.05))])


def test_one_bounce_is_the_straight_through_composite(tmp_path):
    """``--bounces 1`` keeps the GL transport: the clear ball is straight-through (the image
    is bit-for-bit the one without the ball), while more bounces refract."""
    path = _ball_stage(tmp_path)
    with_ball = _render(path, bounces=1, size=(32, 32), spp=4)
    without = _render(path, bounces=1, size=(32, 32), spp=4, deactivate=("/World/ball",))
    assert np.array_equal(with_ball, without)
    bent = _render(path, bounces=4, size=(32, 32), spp=4)
    assert np.abs(bent - without)[12:20, 12:20].max() > 0.5
