"""The numpy UsdPreviewSurface BRDF (hdfx.materials.brdf): energy, reciprocity, limits and the
NUMERICS.md hard cases. Pure numpy, no GL."""
from __future__ import annotations

import numpy as np
import pytest

from hdfx.materials import brdf
from hdfx.materials.brdf import SurfaceParams, albedo_estimate, evaluate

N_UP = np.array([0.0, 0.0, 1.0])
VIEW_DEG = np.array([0.0, 30.0, 54.0, 60.0, 80.0, 85.0, 89.0, 89.9])
ROUGHNESS = np.linspace(0.0, 1.0, 11)
# albedo_estimate's quadrature error at 96x96 is below 2.5e-4 on these cases (checked against
# 384x384); the tolerance on "<= 1" is that error, not slack in the model.
QUAD_SAMPLES = 96
QUAD_TOL = 5e-4


def direction(theta_deg, phi_deg=0.0) -> np.ndarray:
    t = np.radians(np.asarray(theta_deg, dtype=np.float64))
    p = np.radians(np.asarray(phi_deg, dtype=np.float64))
    t, p = np.broadcast_arrays(t, p)
    return np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1)


def furnace(**kw) -> np.ndarray:
    """White-furnace albedo over (roughness, view angle), (11, 8, 3)."""
    params = SurfaceParams(roughness=ROUGHNESS[:, None], **kw)
    return albedo_estimate(params, N_UP, direction(VIEW_DEG)[None], samples=QUAD_SAMPLES)


# Single-scatter GGX cannot gain energy, but the coupled diffuse assumes the specular lobe
# reflects F(n.v); a mid-roughness Schlick lobe averages slightly more (F is convex over the
# visible normals): at most 1.8e-3 (F0 0.02, roughness 0.33, 54 deg; 1.3e-3 for ior 1.5,
# measured at 128x128 over a fine roughness/angle grid). Cases with a dielectric interface get
# that allowance, the others only the quadrature's.
DIELECTRIC_TOL = 2e-3
FURNACE_CASES = {
    "dielectric white": (dict(diffuse_color=1.0), DIELECTRIC_TOL),
    "metal white": (dict(diffuse_color=1.0, metallic=1.0), QUAD_TOL),
    "half metal": (dict(diffuse_color=1.0, metallic=0.5), DIELECTRIC_TOL),
    "specular workflow 0": (dict(diffuse_color=1.0, use_specular_workflow=1,
                                 specular_color=0.0), QUAD_TOL),
    "specular workflow 1": (dict(diffuse_color=1.0, use_specular_workflow=1,
                                 specular_color=1.0), QUAD_TOL),
    "specular workflow 0.02": (dict(diffuse_color=1.0, use_specular_workflow=1,
                                    specular_color=0.02), DIELECTRIC_TOL),
    "clearcoat 1": (dict(diffuse_color=1.0, clearcoat=1.0), DIELECTRIC_TOL),
    "clearcoat 1 rough coat": (dict(diffuse_color=1.0, clearcoat=1.0, clearcoat_roughness=0.8),
                               DIELECTRIC_TOL),
    "clearcoat over metal": (dict(diffuse_color=1.0, metallic=1.0, clearcoat=1.0),
                             DIELECTRIC_TOL),
    "ior 100": (dict(diffuse_color=1.0, ior=100.0), DIELECTRIC_TOL),
}


@pytest.mark.parametrize("case", FURNACE_CASES)
def test_white_furnace_never_exceeds_one(case):
    kw, tol = FURNACE_CASES[case]
    a = furnace(**kw)
    assert np.all(np.isfinite(a)) and np.all(a >= 0.0)
    assert a.max() <= 1.0 + tol, (case, a.max())


def test_smooth_white_dielectric_furnace_is_one_at_normal_incidence():
    # The T_avg renormalisation of the diffuse: no energy lost where nothing can be lost.
    a = furnace(diffuse_color=1.0)
    np.testing.assert_allclose(a[0, :4, 0], 1.0, atol=QUAD_TOL)
    # Grazing: the mirror lobe's G2 shadowing loses a little, never gains.
    assert 0.85 < a[0, -1, 0] < 1.0


def test_specular_workflow_black_specular_is_a_perfect_lambert_furnace():
    a = furnace(diffuse_color=1.0, use_specular_workflow=1, specular_color=0.0)
    np.testing.assert_allclose(a, 1.0, atol=QUAD_TOL)


def test_metal_furnace_documents_single_scatter_loss():
    a = furnace(diffuse_color=1.0, metallic=1.0)
    assert a[0, 0, 0] > 1.0 - QUAD_TOL            # a mirror keeps everything
    assert 0.25 < a[-1, 0, 0] < 0.35              # roughness 1: no Kulla-Conty compensation


def test_albedo_estimate_matches_brute_force_hemisphere_integration():
    # A plain midpoint grid over the hemisphere of l, for lobes wide enough to resolve.
    nt, nph = 800, 400
    t = (np.arange(nt) + 0.5) / nt * (np.pi / 2)
    p = (np.arange(nph) + 0.5) / nph * (2 * np.pi)
    T, P = np.meshgrid(t, p, indexing="ij")
    l_dirs = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], axis=-1)
    d_omega = (np.pi / 2 / nt) * (2 * np.pi / nph) * np.sin(T)
    for kw in (dict(roughness=0.6, diffuse_color=(0.8, 0.5, 0.2)),
               dict(roughness=1.0, metallic=1.0, diffuse_color=0.9),
               dict(roughness=0.7, clearcoat=1.0, clearcoat_roughness=0.6)):
        params = SurfaceParams(**kw)
        for view in (0.0, 50.0, 75.0):
            v = direction(view)
            brute = np.sum(evaluate(params, N_UP, v, l_dirs) * d_omega[..., None], axis=(0, 1))
            est = albedo_estimate(params, N_UP, v, samples=QUAD_SAMPLES)
            np.testing.assert_allclose(est, brute, rtol=2e-3, err_msg=str((kw, view)))


def test_dielectric_furnace_specular_alone_is_f0_at_normal_incidence():
    for ior in (1.33, 1.5, 2.0, 2.5):
        params = SurfaceParams(diffuse_color=0.0, roughness=0.0, ior=ior)
        a = albedo_estimate(params, N_UP, N_UP, samples=QUAD_SAMPLES)
        np.testing.assert_allclose(a, brdf.f0_from_ior(ior), rtol=1e-3)
    # And it rises towards grazing (Fresnel) for a smooth surface, staying <= 1.
    params = SurfaceParams(diffuse_color=0.0, roughness=0.0)
    a = albedo_estimate(params, N_UP, direction(VIEW_DEG[:-1]), samples=QUAD_SAMPLES)[:, 0]
    assert np.all(np.diff(a) > 0.0) and a.max() <= 1.0


def test_reciprocity():
    rng = np.random.default_rng(7)
    n = rng.normal(size=(400, 3))
    v = rng.normal(size=(400, 3))
    l = rng.normal(size=(400, 3))
    v = np.where((np.sum(n * v, -1) < 0)[:, None], -v, v)
    l = np.where((np.sum(n * l, -1) < 0)[:, None], -l, l)
    for kw in (dict(), dict(metallic=1.0, roughness=0.2, diffuse_color=(0.9, 0.6, 0.3)),
               dict(use_specular_workflow=1, specular_color=(0.5, 0.2, 0.9), roughness=0.05),
               dict(clearcoat=0.7, clearcoat_roughness=0.3, roughness=0.9, metallic=0.4),
               dict(roughness=rng.uniform(size=400), metallic=rng.uniform(size=400))):
        params = SurfaceParams(**kw)
        f_vl = brdf.brdf_value(params, n, v, l)
        f_lv = brdf.brdf_value(params, n, l, v)
        assert np.all(f_vl > 0.0)
        np.testing.assert_allclose(f_vl, f_lv, rtol=1e-12, err_msg=str(kw))


def test_lambert_limit_is_exact():
    rng = np.random.default_rng(3)
    v = direction(rng.uniform(0, 89.9, 500), rng.uniform(0, 360, 500))
    l = direction(rng.uniform(0, 120, 500), rng.uniform(0, 360, 500))
    albedo = rng.uniform(size=(500, 3))
    for r in (0.0, 0.5, 1.0):
        params = SurfaceParams(use_specular_workflow=1, specular_color=0.0, diffuse_color=albedo,
                               roughness=r, metallic=1.0, ior=3.0)   # both ignored here
        expected = albedo / np.pi * np.maximum(l[:, 2], 0.0)[:, None]
        np.testing.assert_allclose(evaluate(params, N_UP, v, l), expected, rtol=1e-14,
                                   atol=1e-300)


def test_metallic_one_reflects_diffuse_color_at_normal_incidence():
    colour = np.array([0.95, 0.64, 0.54])      # copper-ish
    params = SurfaceParams(diffuse_color=colour, metallic=1.0, roughness=0.3)
    f = evaluate(params, N_UP, N_UP, N_UP)
    alpha = brdf.roughness_to_alpha(0.3)
    dv = brdf.ggx_d(1.0, alpha) * brdf.smith_visibility(1.0, 1.0, alpha)
    np.testing.assert_allclose(f / dv, colour, rtol=1e-12)      # F(v.h = 1) = F0 = diffuseColor
    mirror = albedo_estimate(SurfaceParams(diffuse_color=colour, metallic=1.0, roughness=0.0),
                             N_UP, N_UP, samples=QUAD_SAMPLES)
    np.testing.assert_allclose(mirror, colour, rtol=1e-3)


def test_f0_from_ior_hard_cases_stay_in_unit_interval():
    iors = np.array([-1.0, 0.0, 1.0, 1.0001, 1.5, 100.0, np.nan, np.inf, -np.inf])
    f0 = brdf.f0_from_ior(iors)
    assert np.all(np.isfinite(f0)) and np.all((f0 >= 0.0) & (f0 <= 1.0))
    assert f0[2] == 0.0 and abs(f0[4] - 0.04) < 1e-12 and f0[6] == f0[4]   # NaN -> default 1.5


def _hard_case_geometry():
    """Views and lights including 89-90 deg grazing, mirror pairs, and broken normals."""
    angles = np.array([0.0, 45.0, 89.0, 89.9, 89.999, 90.0, 90.5])
    v = direction(angles)[:, None, None, :]
    l_mirror = direction(angles, 180.0)[None, :, None, :]
    normals = np.array([[0, 0, 1], [0, 0, 0], [np.nan, 0, 1], [0, 0, 1e-300], [0, 0, 1e300],
                        [np.inf, 0, 0], [0.3, -0.2, 5.0]], dtype=np.float64)[None, None]
    return normals, v, l_mirror


HARD_PARAMS = [
    dict(roughness=0.0), dict(roughness=0.01), dict(roughness=0.05), dict(roughness=1.0),
    dict(roughness=0.0, metallic=1.0, diffuse_color=1.0),
    dict(use_specular_workflow=1, specular_color=0.0, roughness=0.0),
    dict(use_specular_workflow=1, specular_color=1.0, roughness=0.0),
    dict(clearcoat=1.0, clearcoat_roughness=0.0, roughness=0.0),
    dict(roughness=np.nan, metallic=np.nan, ior=np.nan, clearcoat=np.inf),
    dict(diffuse_color=(np.nan, -1.0, np.inf), specular_color=(2.0, -1.0, np.nan),
         use_specular_workflow=1),
] + [dict(ior=x, roughness=0.0) for x in (-1.0, 0.0, 1.0, 1.0001, 1.5, 100.0)]


@pytest.mark.parametrize("kw", HARD_PARAMS, ids=[str(i) for i in range(len(HARD_PARAMS))])
def test_hard_cases_finite_and_non_negative(kw):
    params = SurfaceParams(**kw)
    n, v, l = _hard_case_geometry()
    with np.errstate(all="raise"):      # no silent overflow / invalid operation either
        for out in (evaluate(params, n, v, l), brdf.brdf_value(params, n, v, l)):
            assert np.all(np.isfinite(out)) and np.all(out >= 0.0)
    # The mirror peak is bounded by max D * max V = 1 / (pi a^2) * 0.5 / (NOV_FLOOR a) (F <= 1,
    # the coat adds at most as much again).
    f = evaluate(params, N_UP, direction(30.0), direction(30.0, 180.0))
    a_min = brdf.ALPHA_MIN
    assert np.all(f <= 2.0 / (np.pi * a_min ** 2) * 0.5 / (brdf.NOV_FLOOR * a_min))
    a = albedo_estimate(params, N_UP, direction([0.0, 89.9]), samples=32)
    assert np.all(np.isfinite(a)) and np.all(a >= 0.0)


def test_below_horizon_is_zero_and_broken_normals_fall_back_to_view():
    params = SurfaceParams(roughness=0.3)
    v, l = direction(40.0), direction(20.0, 180.0)
    assert np.all(evaluate(params, N_UP, v, direction(90.5)) == 0.0)
    assert np.all(evaluate(params, N_UP, direction(91.0), l) == 0.0)
    assert np.all(evaluate(params, N_UP, v, np.array([np.nan, 0.0, 1.0])) == 0.0)
    for broken in ([0.0, 0.0, 0.0], [np.nan, np.nan, np.nan], [np.inf, 1.0, 0.0]):
        np.testing.assert_array_equal(evaluate(params, np.array(broken), v, l),
                                      evaluate(params, v, v, l))
    # Unnormalised inputs are normalised, not used as-is.
    np.testing.assert_allclose(evaluate(params, 7 * N_UP, 3 * v, 0.1 * l),
                               evaluate(params, N_UP, v, l), rtol=1e-14)


def test_grazing_is_continuous():
    # Approaching the horizon the response goes to 0 without spikes.
    params = SurfaceParams(roughness=0.2)
    angles = np.linspace(80.0, 90.0, 2001)
    f = evaluate(params, N_UP, direction(60.0), direction(angles, 180.0))[:, 0]
    assert f[-1] < 1e-12 * f.max()          # cos(90 deg) is 6e-17 in floating point
    assert np.max(np.abs(np.diff(f))) < 0.01 * f.max()


def test_roughness_sweep_has_no_jumps():
    r = np.round(np.arange(0.0, 1.0001, 0.01), 10)
    # Directional albedo: smooth in roughness.
    a = albedo_estimate(SurfaceParams(roughness=r[:, None], diffuse_color=0.5, metallic=0.5),
                        N_UP, direction([0.0, 60.0, 85.0])[None], samples=64)[..., 0]
    rel = np.abs(np.diff(a, axis=0)) / a[1:]
    assert rel.max() < 0.02, rel.max()
    # Point evaluations: |d log f / d log alpha| <= 3 (2 from D, 1 from V), alpha = r^2, so a
    # step can change log f by at most 6 |d log r_eff|; anything more is a jump.
    r_eff = np.maximum(r, brdf.ROUGHNESS_FLOOR)
    bound = 6.0 * np.abs(np.diff(np.log(r_eff))) + 1e-9
    configs = [(direction(0.0), direction(0.0)), (direction(30.0), direction(30.0, 180.0)),
               (direction(30.0), direction(60.0, 150.0)), (direction(89.0), direction(89.0, 180.0))]
    for v, l in configs:
        f = evaluate(SurfaceParams(roughness=r, metallic=1.0, diffuse_color=1.0), N_UP, v, l)[:, 0]
        step = np.abs(np.diff(np.log(f)))
        assert np.all(step <= bound), (v, l, np.max(step - bound))
    # The floor: roughness below 0.045 is exactly the floor's response.
    below = evaluate(SurfaceParams(roughness=r[:5]), N_UP, direction(30.0), direction(30.0, 180))
    np.testing.assert_array_equal(below, np.broadcast_to(below[0], below.shape))


def test_ggx_d_is_normalised_and_uses_the_cross_product_form():
    theta = np.concatenate([[0.0], np.geomspace(1e-9, np.pi / 2, 400001)])
    for alpha in (brdf.ALPHA_MIN, 0.01, 0.25, 1.0):
        # integral of D(h) (n.h) over the hemisphere of h is 1.
        g = 2 * np.pi * brdf.ggx_d(np.cos(theta), alpha) * np.cos(theta) * np.sin(theta)
        np.testing.assert_allclose(np.trapezoid(g, theta), 1.0, rtol=1e-6)
    # Near the peak, the |n x h|^2 form keeps full precision where 1 - (n.h)^2 cancels.
    h = np.array([1e-9, 0.0, 1.0]) / np.sqrt(1 + 1e-18)
    s2 = np.sum(np.cross(N_UP, h) ** 2)
    exact = 0.01 ** 2 / (np.pi * (h[2] ** 2 * 0.01 ** 2 + s2) ** 2)
    np.testing.assert_allclose(brdf.ggx_d(h[2], 0.01, s2), exact, rtol=1e-15)


def test_smith_forms_agree_and_g2_is_bounded():
    mu = np.linspace(1e-4, 1.0, 50)
    nv, nl = np.meshgrid(mu, mu, indexing="ij")
    for a in (brdf.ALPHA_MIN, 0.3, 1.0):
        g2 = brdf.smith_g2_height_correlated(nv, nl, a)
        assert np.all((g2 > 0.0) & (g2 <= 1.0 + 1e-15))
        np.testing.assert_allclose(brdf.smith_visibility(nv, nl, a) * 4 * nv * nl, g2,
                                   rtol=1e-13)
        # Heitz 2014: G2 = 1 / (1 + Lambda(v) + Lambda(l)).
        lam = lambda m: (-1 + np.sqrt(1 + a * a * (1 - m * m) / (m * m))) / 2  # noqa: E731
        np.testing.assert_allclose(g2, 1 / (1 + lam(nv) + lam(nl)), rtol=1e-12)


def test_fresnel_schlick_clamps_its_base():
    f = brdf.fresnel_schlick(0.04, 1.0, np.array([-0.5, 0.0, 0.5, 1.0, 1.0 + 1e-7]))
    np.testing.assert_allclose(f, [1.0, 1.0, 0.04 + 0.96 / 32, 0.04, 0.04])


def test_clearcoat_attenuates_the_base_and_adds_a_white_lobe():
    v, l = direction(45.0), direction(45.0, 180.0)
    base = SurfaceParams(diffuse_color=(0.8, 0.1, 0.1), roughness=0.6)
    coated = SurfaceParams(diffuse_color=(0.8, 0.1, 0.1), roughness=0.6, clearcoat=1.0,
                           clearcoat_roughness=0.05)
    d0, _ = brdf.evaluate_lobes(base, N_UP, v, l)
    d1, s1 = brdf.evaluate_lobes(coated, N_UP, v, l)
    assert np.all(d1 < d0)                              # base sees less light under the coat
    _, s_off = brdf.evaluate_lobes(coated, N_UP, v, direction(45.0, 90.0))
    coat_peak = s1 - s_off
    assert np.ptp(coat_peak) < 1e-3 * coat_peak.mean()  # the coat lobe is white


def test_opacity_weights():
    a, wd, ws = brdf.opacity_weights(SurfaceParams(opacity=np.array([0.0, 0.3, 1.0])))
    np.testing.assert_array_equal(a, [0.0, 0.3, 1.0])
    np.testing.assert_array_equal(wd, a)
    np.testing.assert_array_equal(ws, [1.0, 1.0, 1.0])   # glass keeps its specular
    a, wd, ws = brdf.opacity_weights(SurfaceParams(opacity=np.array([0.0, 0.3, 1.0]),
                                                   opacity_mode="presence"))
    np.testing.assert_array_equal(ws, [0.0, 0.3, 1.0])
    a, wd, ws = brdf.opacity_weights(SurfaceParams(opacity=np.array([1e-6, 0.499, 0.5, 0.9]),
                                                   opacity_threshold=0.5))
    np.testing.assert_array_equal(a, [0.0, 0.0, 1.0, 1.0])
    np.testing.assert_array_equal(wd, ws)
    with pytest.raises(ValueError):
        brdf.opacity_weights(SurfaceParams(opacity_mode="bogus"))


def test_vectorised_params_match_scalar_calls():
    rng = np.random.default_rng(11)
    r = rng.uniform(size=(4, 5))
    dc = rng.uniform(size=(4, 5, 3))
    v = direction(rng.uniform(0, 80, (4, 5)), rng.uniform(0, 360, (4, 5)))
    l = direction(rng.uniform(0, 80, (4, 5)), rng.uniform(0, 360, (4, 5)))
    out = evaluate(SurfaceParams(roughness=r, diffuse_color=dc, clearcoat=0.5), N_UP, v, l)
    assert out.shape == (4, 5, 3)
    for i, j in ((0, 0), (3, 4), (2, 1)):
        one = evaluate(SurfaceParams(roughness=r[i, j], diffuse_color=dc[i, j], clearcoat=0.5),
                       N_UP, v[i, j], l[i, j])
        np.testing.assert_allclose(out[i, j], one, rtol=1e-14)
