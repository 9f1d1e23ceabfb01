"""Importance sampling of the UsdPreviewSurface BRDF (materials/brdf.py), for the CPU
reference renderer's Monte Carlo estimators.

One point per row: every function takes (N,...) arrays and returns one direction / density
per point. The sampler is a mixture of the three lobes of :mod:`hdfx.materials.brdf`:

* diffuse: cosine-weighted hemisphere (Malley), pdf ``n.l / pi``;
* base specular and clearcoat: GGX visible normals of ``v`` (Dupuy & Benyoub 2023, the
  spherical-cap construction: ``brdf._sample_vndf`` with one sample per row), reflected:
  ``pdf(l) = G1(v) D(h) / (4 n.v)``.

Lobe probabilities follow each lobe's rough albedo at ``v``: the diffuse colour times the
interface transmission, the Schlick reflectance at ``n.v`` of the base (damped by the coat) and
the coat's own; each has a floor so no lobe with a non-zero value is ever unsampled (the
estimator stays unbiased). :func:`pdf` is the mixture density of exactly what :func:`sample`
draws, so MIS weights are exact.

The dielectric interface (refraction through translucent surfaces) lives here too, its
evaluation, sampling and density side by side - the reference renderer's only user, and the
BTDF is meaningless without its sampler. ``brdf.py`` is not touched by it:

* :func:`fresnel_dielectric`: the exact unpolarised Fresnel reflectance of an interface of
  relative index ``eta`` (1 at and beyond total internal reflection). At normal incidence it
  equals ``brdf.f0_from_ior``.
* :func:`dielectric_lobes` / :func:`dielectric_eval`: GGX reflection and the rough dielectric
  BTDF of Walter et al. 2007 ("Microfacet Models for Refraction through Rough Surfaces",
  eq. 21), both times ``|n.l|``, with height-correlated Smith G2 and ``brdf``'s alpha mapping.
* :func:`dielectric_sample` / :func:`dielectric_pdf`: a GGX visible normal of ``v`` (the
  spherical caps of ``_sample_vndf``), then reflection with probability F(v.h), else
  refraction about that normal; a direction that ends on the wrong side of ``n`` is dropped
  (weight 0). ``pdf`` is the density of exactly the kept samples.
* Smooth limit: at ``brdf``'s alpha floor (roughness <= 0.045) the interface is a perfect
  one (mirror reflection with probability F(n.v), else Snell's refraction, weight 1). The
  floor exists for the GL path's fp32/fp16 peak, which a delta sampler does not have; the
  spec calls roughness 0 "a perfectly specular surface"; and the long GGX tails of alpha =
  0.002 refract a few grazing entries into the whispering-gallery orbits of a sphere (total
  internal reflection at every hit), where the light stays until the bounce limit: a white
  furnace glass sphere lost 0.25 % of its light that way at 64 bounces, none when smooth.
  Above the floor the lobes are the rough ones; the step at the floor is from a delta to a
  GGX lobe of alpha 0.002, which no image resolves.
* :func:`translucent_sample`: the UsdPreviewSurface glass part built on them (metallic mix,
  thin sheets); see its docstring for the model.

Conventions: ``v`` towards the viewer, ``l`` the sampled direction, ``n`` on ``v``'s side,
``eta = eta_l / eta_v`` the index on ``l``'s side of the interface over the index on ``v``'s
side (``ior`` when entering an object, ``1 / ior`` when leaving it). The BTDF is Walter's
eq. 21 with the viewer's side as his ``i``: the adjoint form, without the ``(eta_v /
eta_l)^2`` radiance factor. For a camera and lights outside closed objects every path enters
and leaves as often, so the factors would cancel; without them a path that meets an
inconsistent side (a smooth-shaded facet) cannot gain ``eta^2`` energy, and the transmitted
albedo is plainly the Fresnel transmission.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from hdfx.materials.brdf import (ALPHA_MIN, IOR_MAX, IOR_MIN, SurfaceParams, _colour, _dot,
                                 _lambda_root, _resolve, _sample_vndf, _sanitize,
                                 fresnel_schlick, ggx_d, orthonormal_basis, roughness_to_alpha,
                                 safe_normalize, smith_g2_height_correlated)

ArrayLike = Any
LOBE_FLOOR = 0.02      # smallest probability of a lobe that has any weight


def _lum(c: np.ndarray) -> np.ndarray:
    return c @ np.array([0.2126, 0.7152, 0.0722])


def cosine_hemisphere(n: np.ndarray, u1: np.ndarray, u2: np.ndarray) -> np.ndarray:
    """Cosine-weighted directions around unit normals ``n`` (N,3), pdf ``n.l / pi``."""
    t, b = orthonormal_basis(n)
    r = np.sqrt(u1)
    phi = 2.0 * np.pi * u2
    z = np.sqrt(np.maximum(1.0 - u1, 0.0))
    return (r * np.cos(phi))[:, None] * t + (r * np.sin(phi))[:, None] * b + z[:, None] * n


def lobe_probabilities(params: SurfaceParams, n: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N,3) probabilities of picking the diffuse, base specular and clearcoat lobe."""
    r = _resolve(params)
    nov = np.clip(_dot(n, v), 1e-4, 1.0)[..., None]
    f_base = fresnel_schlick(r.f0, r.f90, nov)
    f_cc = r.clearcoat * fresnel_schlick(r.f0_cc, r.f90_cc, nov)
    t = (1.0 - fresnel_schlick(r.f0_t, r.f90_t, nov)) * (1.0 - f_cc)
    w_d = _lum(np.broadcast_to(r.diffuse * t, f_base.shape))
    w_s = _lum(np.broadcast_to(f_base * (1.0 - f_cc), f_base.shape))
    w_c = np.broadcast_to(f_cc[..., 0], w_s.shape)
    w = np.stack([w_d, w_s, w_c], axis=-1)
    w = np.where(w > 0.0, np.maximum(w, LOBE_FLOOR * w.sum(-1, keepdims=True) + 1e-12), 0.0)
    total = w.sum(-1, keepdims=True)
    return np.where(total > 0.0, w / np.where(total > 0.0, total, 1.0), np.array([1.0, 0, 0]))


def _spec_pdf(n: np.ndarray, v: np.ndarray, l: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    h, ok = safe_normalize(v + l, n)
    nov = np.clip(_dot(n, v), 1e-4, 1.0)
    a = np.maximum(alpha, ALPHA_MIN)
    g1 = 2.0 * nov / (nov + _lambda_root(nov, a * a))
    c = np.cross(n, h)
    d = ggx_d(_dot(n, h), a, _dot(c, c))
    return np.where(ok & (_dot(n, l) > 0.0), g1 * d / (4.0 * nov), 0.0)


def pdf(params: SurfaceParams, n: np.ndarray, v: np.ndarray, l: np.ndarray,
        probs: np.ndarray | None = None) -> np.ndarray:
    """(N,) solid-angle density with which :func:`sample` draws ``l``."""
    r = _resolve(params)
    probs = lobe_probabilities(params, n, v) if probs is None else probs
    nol = _dot(n, l)
    p = probs[:, 0] * np.maximum(nol, 0.0) / np.pi
    p = p + probs[:, 1] * _spec_pdf(n, v, l, np.broadcast_to(r.alpha[..., 0], nol.shape))
    p = p + probs[:, 2] * _spec_pdf(n, v, l, np.broadcast_to(r.alpha_cc[..., 0], nol.shape))
    return np.where(nol > 0.0, p, 0.0)


def sample(params: SurfaceParams, n: np.ndarray, v: np.ndarray, u: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """Draw one direction per row with ``u`` (N,3) uniforms: (l (N,3), pdf (N,)). A
    direction below the horizon has pdf 0 (the caller drops it)."""
    r = _resolve(params)
    probs = lobe_probabilities(params, n, v)
    lobe = np.where(u[:, 0] < probs[:, 0], 0, np.where(u[:, 0] < probs[:, 0] + probs[:, 1],
                                                        1, 2))
    l_d = cosine_hemisphere(n, u[:, 1], u[:, 2])
    # GGX visible normals, base or coat roughness (one point per row: a grid of one).
    t, b = orthonormal_basis(n)
    v_loc = np.stack([_dot(t, v), _dot(b, v), _dot(n, v)], -1)
    alpha = np.where(lobe == 2, np.broadcast_to(r.alpha_cc[..., 0], lobe.shape),
                     np.broadcast_to(r.alpha[..., 0], lobe.shape))
    h_loc = _sample_vndf(v_loc, alpha, u[:, 1:2], u[:, 2:3])[:, 0]
    h = h_loc[:, :1] * t + h_loc[:, 1:2] * b + h_loc[:, 2:3] * n
    l_s = 2.0 * _dot(v, h)[:, None] * h - v
    l = np.where((lobe == 0)[:, None], l_d, l_s)
    l, _ = safe_normalize(l, n)
    return l, pdf(params, n, v, l, probs)


# ---------------------------------------------------------------------------------------------
# The dielectric interface: refraction (module docstring, second part)

THIN_ETA = 1e-3     # |ior - 1| below this there is nothing to bend at: straight, as a sheet


def fresnel_dielectric(cos_i: ArrayLike, eta: ArrayLike) -> np.ndarray:
    """Exact unpolarised Fresnel reflectance (the mean of the s and p parts) for light
    meeting an interface under ``cos_i = |v.h|`` from the side of index ``eta_i``, the other
    side having ``eta * eta_i``. 1 at and beyond total internal reflection (sin_t >= 1, only
    for eta < 1). ``eta`` must be positive (callers sanitise ior to [IOR_MIN, IOR_MAX])."""
    c = np.clip(np.abs(np.nan_to_num(np.asarray(cos_i, dtype=np.float64))), 0.0, 1.0)
    eta = np.asarray(eta, dtype=np.float64)
    s2 = (1.0 - c * c) / (eta * eta)
    tir = s2 >= 1.0
    ct = np.sqrt(np.maximum(1.0 - s2, 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        rs = (c - eta * ct) / (c + eta * ct)
        rp = (eta * c - ct) / (eta * c + ct)
        f = 0.5 * (rs * rs + rp * rp)
    return np.where(tir | ~np.isfinite(f), 1.0, np.clip(f, 0.0, 1.0))


def interface_reflectance(ior: ArrayLike, cos_i: ArrayLike, entering: ArrayLike
                          ) -> np.ndarray:
    """:func:`fresnel_dielectric` of an authored ``ior`` (sanitised as ``brdf`` does: NaN ->
    1.5, clamped to [IOR_MIN, IOR_MAX]) for light entering the medium (eta = ior) or leaving
    it (eta = 1 / ior, total internal reflection possible)."""
    ior = _sanitize(ior, 1.5, IOR_MIN, IOR_MAX)
    return fresnel_dielectric(cos_i, np.where(np.asarray(entering, bool), ior, 1.0 / ior))


def is_smooth(alpha: ArrayLike) -> np.ndarray:
    """Rows whose GGX alpha is at ``brdf``'s floor (roughness <= ROUGHNESS_FLOOR): the
    interface is taken as its limit, perfectly smooth (module docstring)."""
    return np.asarray(alpha, dtype=np.float64) <= ALPHA_MIN * (1.0 + 1e-9)


def _refract(v: np.ndarray, h: np.ndarray, eta: np.ndarray) -> np.ndarray:
    """The ray arriving along ``-v`` refracted at the (micro)normal ``h`` (v.h > 0) into the
    side of relative index ``eta``: Snell, sin_t = sin_v / eta (callers rule TIR out)."""
    c = _dot(v, h)
    ct = np.sqrt(np.maximum(1.0 - (1.0 - c * c) / (eta * eta), 0.0))
    return -v / eta[:, None] + (c / eta - ct)[:, None] * h


def _normal_for(n: np.ndarray, v: np.ndarray, alpha: np.ndarray, u1: np.ndarray,
                u2: np.ndarray) -> np.ndarray:
    """One GGX visible normal of ``v`` per row (world space, density D_v(h)); ``n`` itself
    on smooth rows."""
    t, b = orthonormal_basis(n)
    v_loc = np.stack([_dot(t, v), _dot(b, v), _dot(n, v)], -1)
    h = _sample_vndf(v_loc, alpha, u1[:, None], u2[:, None])[:, 0]
    h = h[:, :1] * t + h[:, 1:2] * b + h[:, 2:3] * n
    return np.where(is_smooth(alpha)[:, None], n, h)


def _g1(nov: np.ndarray, a: np.ndarray) -> np.ndarray:
    return 2.0 * nov / (nov + _lambda_root(nov, a * a))


def _halves(n, v, l, alpha, eta):
    """Everything the two rough lobes and their densities share at (v, l)."""
    # A half vector at -n (D's denominator 0) is masked out by the lobes' validity.
    with np.errstate(divide="ignore", invalid="ignore"):
        return _halves_raw(n, v, l, alpha, eta)


def _halves_raw(n, v, l, alpha, eta):
    m = len(n)
    a = np.broadcast_to(np.maximum(np.nan_to_num(np.asarray(alpha, dtype=np.float64),
                                                 nan=ALPHA_MIN), ALPHA_MIN), (m,))
    eta = np.broadcast_to(np.asarray(eta, dtype=np.float64), (m,))
    rough = ~is_smooth(a)
    nv, nl = _dot(n, v), _dot(n, l)
    nvc = np.clip(nv, 1e-4, 1.0)
    # Reflection: h = normalize(v + l).
    hr, okr = safe_normalize(v + l, n)
    cr = np.cross(n, hr)
    vhr = _dot(v, hr)
    refl = rough & okr & (nv > 0.0) & (nl > 0.0) & (vhr > 0.0)
    d_r = ggx_d(_dot(n, hr), a, _dot(cr, cr))
    f_r = fresnel_dielectric(vhr, eta)
    # Transmission: h = -(v + eta l), turned to n's side (Walter eq. 16).
    ht = -(v + eta[:, None] * l)
    ht = ht * np.where(_dot(ht, n) < 0.0, -1.0, 1.0)[:, None]
    ht, okt = safe_normalize(ht, n)
    ct = np.cross(n, ht)
    vh, lh = _dot(v, ht), _dot(l, ht)
    denom2 = (vh + eta * lh) ** 2
    trans = (rough & okt & (nv > 0.0) & (nl < 0.0) & (vh > 0.0) & (lh < 0.0)
             & (denom2 > 1e-12))
    d_t = ggx_d(_dot(n, ht), a, _dot(ct, ct))
    f_t = fresnel_dielectric(vh, eta)
    jac = np.where(trans, eta * eta * np.abs(lh) / np.where(trans, denom2, 1.0), 0.0)
    return a, nl, nvc, refl, d_r, f_r, trans, d_t, f_t, vh, jac


def dielectric_lobes(n: np.ndarray, v: np.ndarray, l: np.ndarray, alpha: ArrayLike,
                     eta: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """(reflection, transmission) of a rough dielectric interface at (v, l), each BSDF times
    ``|n.l|``, (N,) and colourless. ``n`` on ``v``'s side, ``eta = eta_l / eta_v``.

    * reflection (l on v's side): ``D(h) G2 F(v.h) / (4 n.v)``, h = normalize(v + l) - the
      GGX lobe of ``brdf.py`` with the exact Fresnel in place of Schlick's;
    * transmission (l on the far side): ``|v.h| |l.h| eta^2 (1 - F(v.h)) G2 D(h) /
      (n.v (v.h + eta l.h)^2)``, h = -(v + eta l) - Walter eq. 21 with the viewer's side as
      his i (the module docstring says why there is no radiance factor).

    G2 is the height-correlated Smith term at (n.v, |n.l|). 0 where v is below the horizon,
    a half vector is on the wrong side, or the row is smooth (:func:`is_smooth`: its lobes are
    deltas, only :func:`dielectric_sample` draws them). Without the cosine: divide by |n.l|."""
    a, nl, nvc, refl, d_r, f_r, trans, d_t, f_t, vh, jac = _halves(n, v, l, alpha, eta)
    g2 = smith_g2_height_correlated(nvc, np.abs(nl), a)
    lobe_r = np.where(refl, d_r * g2 * f_r / (4.0 * nvc), 0.0)
    lobe_t = np.where(trans, vh * (1.0 - f_t) * g2 * d_t * jac / nvc, 0.0)
    return lobe_r, lobe_t


def dielectric_eval(n: np.ndarray, v: np.ndarray, l: np.ndarray, alpha: ArrayLike,
                    eta: ArrayLike) -> np.ndarray:
    """The whole rough interface, BSDF times |n.l|: :func:`dielectric_lobes` summed."""
    r, t = dielectric_lobes(n, v, l, alpha, eta)
    return r + t


def dielectric_pdf(n: np.ndarray, v: np.ndarray, l: np.ndarray, alpha: ArrayLike,
                   eta: ArrayLike) -> np.ndarray:
    """(N,) solid-angle density of :func:`dielectric_sample` at ``l`` on rough rows: a
    visible normal (``D_v(h) = G1(v) (v.h) D(h) / n.v``) kept for reflection with probability
    F(v.h) (``dh/dl = 1 / (4 v.h)``) or for refraction with 1 - F (``dh/dl = eta^2 |l.h| /
    (v.h + eta l.h)^2``). Over the far hemisphere it integrates to the mean of 1 - F over the
    visible normals whose refracted ray does reach that side. 0 on smooth rows (deltas)."""
    a, _, nvc, refl, d_r, f_r, trans, d_t, f_t, vh, jac = _halves(n, v, l, alpha, eta)
    g1 = _g1(nvc, a)
    p_r = np.where(refl, f_r * g1 * d_r / (4.0 * nvc), 0.0)
    p_t = np.where(trans, (1.0 - f_t) * g1 * vh * d_t / nvc * jac, 0.0)
    return p_r + p_t


def dielectric_sample(n: np.ndarray, v: np.ndarray, alpha: ArrayLike, eta: ArrayLike,
                      u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Draw one direction per row with ``u`` (N,3) uniforms: (l, weight, pdf, transmitted).

    Rough rows: a visible normal h, reflection with probability F(v.h) (always under total
    internal reflection), else refraction about h; ``weight = dielectric_eval /
    dielectric_pdf`` (= G2 / G1(v) <= 1), 0 where l lands on the wrong side of ``n``.
    Smooth rows (:func:`is_smooth`): the same about ``n`` itself - mirror reflection with
    probability F(n.v), else Snell's refraction - weight 1, pdf ``inf`` (a delta).
    ``n`` on ``v``'s side with n.v > 0."""
    m = len(n)
    alpha = np.broadcast_to(np.asarray(alpha, dtype=np.float64), (m,))
    eta = np.broadcast_to(np.asarray(eta, dtype=np.float64), (m,))
    h = _normal_for(n, v, alpha, u[:, 0], u[:, 1])
    vh = _dot(v, h)
    reflect = u[:, 2] < fresnel_dielectric(vh, eta)
    l = np.where(reflect[:, None], 2.0 * vh[:, None] * h - v, _refract(v, h, eta))
    l, _ = safe_normalize(l, -v)
    # A lobe's sample on the other lobe's side is dropped, not weighed by that lobe.
    side = np.where(reflect, 1.0, -1.0) * _dot(n, l) > 0.0
    f = dielectric_eval(n, v, l, alpha, eta)
    pdf = np.where(side, dielectric_pdf(n, v, l, alpha, eta), 0.0)
    smooth = is_smooth(alpha)
    with np.errstate(invalid="ignore", divide="ignore"):
        weight = np.where(pdf > 0.0, f / np.where(pdf > 0.0, pdf, 1.0), 0.0)
    return l, np.where(smooth, 1.0, weight), np.where(smooth, np.inf, pdf), ~reflect


def translucent_sample(params: SurfaceParams, n: np.ndarray, v: np.ndarray,
                       entering: np.ndarray, thin: np.ndarray, u: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The glass part of a translucent UsdPreviewSurface, sampled: (l, weight (N,3),
    transmitted). One row per hit; ``u`` (N,4) uniforms; ``n`` on ``v``'s side, n.v > 0.

    The part is a mix, by ``metallic`` (0 in the specular workflow), of a metal - the GGX
    reflection of ``brdf.py`` at metallic 1, F = diffuseColor - and a clear dielectric of
    index ``ior`` (:func:`dielectric_sample`), both with the material's GGX alpha
    (``brdf.roughness_to_alpha``; at its floor the interface is smooth, :func:`is_smooth`).
    ``ior`` is the dielectric's in both workflows: the spec gives it to "translucent objects
    and objects with specular components". ``eta`` is ``ior`` where ``entering`` (the ray
    meets the front of the geometric normal) and ``1 / ior`` where leaving. ``thin`` rows (an
    open mesh, or |ior - 1| < THIN_ETA) are a sheet: the same reflection, eta = ior from
    either side, and straight transmission (direction -v, weight 1: the microfacet's
    1 - F(v.h) is the probability of taking it). The lobes are picked with their own
    weights, so each weight is that lobe's f / pdf: at most 1 (white), the metal's tinted by
    its Fresnel."""
    m = len(n)
    use_spec = np.broadcast_to(np.nan_to_num(np.asarray(params.use_specular_workflow,
                                                        dtype=np.float64)) != 0, (m,))
    metallic = np.where(use_spec, 0.0, np.broadcast_to(_sanitize(params.metallic, 0.0, 0.0,
                                                                 1.0), (m,)))
    tint = np.broadcast_to(np.minimum(_colour(params.diffuse_color, (0.18, 0.18, 0.18)), 1.0),
                           (m, 3))
    alpha = np.broadcast_to(roughness_to_alpha(params.roughness), (m,))
    ior = np.broadcast_to(_sanitize(params.ior, 1.5, IOR_MIN, IOR_MAX), (m,))
    thin = np.asarray(thin, bool) | (np.abs(ior - 1.0) < THIN_ETA)
    eta = np.where(thin | np.asarray(entering, bool), ior, 1.0 / ior)

    h = _normal_for(n, v, alpha, u[:, 1], u[:, 2])
    vh = _dot(v, h)
    metal = u[:, 0] < metallic
    reflect = metal | (u[:, 3] < fresnel_dielectric(vh, eta))
    l_t = np.where(thin[:, None], -v, _refract(v, h, eta))
    l = np.where(reflect[:, None], 2.0 * vh[:, None] * h - v, l_t)
    l, _ = safe_normalize(l, -v)

    side = np.where(reflect, 1.0, -1.0) * _dot(n, l) > 0.0
    f = dielectric_eval(n, v, l, alpha, eta)
    pdf = np.where(side, dielectric_pdf(n, v, l, alpha, eta), 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(pdf > 0.0, f / np.where(pdf > 0.0, pdf, 1.0), 0.0)
    # The metal: f cos = D G2 F / (4 n.v), pdf = G1 D / (4 n.v) (the same visible normal).
    nv = np.clip(_dot(n, v), 1e-4, 1.0)
    nl = _dot(n, l)
    a = np.maximum(alpha, ALPHA_MIN)
    w_metal = np.where(nl > 0.0, smith_g2_height_correlated(nv, nl, a) / _g1(nv, a), 0.0)
    smooth = is_smooth(alpha)
    w = np.where(metal, np.where(smooth, 1.0, w_metal),
                 np.where((thin & ~reflect) | smooth, 1.0, w))
    weight = np.where(metal[:, None], tint, 1.0) * w[:, None]
    return l, weight, ~reflect
