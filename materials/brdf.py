"""The UsdPreviewSurface BRDF on the CPU, in numpy: the reference the GLSL shading is checked
against, and the tool for furnace / reciprocity / hard-case tests.

Written from the UsdPreviewSurface specification (v2.5/2.6), not from any shader, so that an
independently written GLSL twin can be compared with it numerically. Everything is vectorised
over any leading shape, computed in float64, and every output is finite and non-negative for
the hard cases of NUMERICS.md (roughness 0..1, grazing 89-90 deg, ior in {-1, 0, 1, 1.0001,
1.5, 100}, zero/NaN/unnormalised vectors, specularColor 0 and 1).

What this module must not do: read USD, touch GL, know about lights (lights.py turns a light
into a direction + irradiance; :func:`shade` multiplies), apply emission (the renderer adds
``emissiveColor`` once per pixel), apply occlusion (see below) or composite opacity (it only
reports the weights, :func:`opacity_weights`).

The model, every choice written down
------------------------------------
Conventions: ``n`` the shading normal, ``v`` towards the viewer, ``l`` towards the light, all
pointing away from the surface; ``h = normalize(v + l)``. :func:`evaluate` returns
``f(v, l) * max(n.l, 0)``: multiplied by the radiance arriving from ``l`` and integrated over
solid angle it gives outgoing radiance; multiplied by the *normal* irradiance of a delta light it
gives the pixel. :func:`brdf_value` is ``f`` alone, the factor for an irradiance that already
contains the cosine (``lights.LightSample.irradiance``), see :func:`shade`.

Fresnel terms (per colour channel)
  * metallic workflow (``useSpecularWorkflow == 0``): the dielectric reflectance at normal
    incidence is ``F0_d = ((1 - ior) / (1 + ior))^2``; ``F0 = lerp(F0_d, diffuseColor,
    metallic)``, ``F90 = lerp(F90_d, diffuseColor, metallic)``; the diffuse colour is
    ``diffuseColor * (1 - metallic)``. So metallic 1 gives F0 = F90 = diffuseColor.
  * specular workflow: ``F0 = specularColor``, ``F90 = F90(specularColor)``; the diffuse colour
    is ``diffuseColor``; ``metallic`` and ``ior`` do not touch this lobe.
  * ``F90(F0) = clamp(50 * max_channel(F0), 0, 1)`` (:data:`F90_SCALE`). The spec says the edge
    colour is white; this is 1 for every real interface (F0 >= 0.02, i.e. ior outside about
    [0.75, 1.33]) and only differs below 2 % reflectance, where it fades the white grazing rim
    out so that ``specularColor = 0`` is exactly Lambert and ``ior = 1`` (no interface, true
    Fresnel is 0 at every angle) reflects nothing. This is the "specular occlusion" convention
    of Filament / Schueler 2011. Set F90_SCALE to a huge number for the strict reading.
  * ``F = F0 + (F90 - F0) * pow5(clamp(1 - v.h, 0, 1))`` (Schlick, v.h == l.h so reciprocal).
  * ior is sanitised: NaN -> the spec default 1.5, then clamped to [IOR_MIN, IOR_MAX]
    (1e-3, 1e6) so ior = -1 (a division by zero) and ior = 0 give F0 ~ 0.996, not NaN or > 1.

Specular lobe: GGX / Trowbridge-Reitz with ``alpha = max(roughness, ROUGHNESS_FLOOR)^2``.
  * ROUGHNESS_FLOOR = 0.045 (perceptual, Filament's desktop value): alpha >= 0.002025, so the
    mirror peak ``1 / (pi alpha^2)`` is ~7.8e4, finite in fp32 (the GLSL side must still
    clamp or pre-expose before fp16 targets). Below 0.045 the response is constant, above it
    continuous: no jump anywhere in the sweep.
  * ``D = alpha^2 / (pi (NoH^2 alpha^2 + |n x h|^2)^2)``: the textbook
    ``NoH^2 (alpha^2 - 1) + 1`` rewritten with ``1 - NoH^2 = |n x h|^2``, which does not cancel
    near the peak.
  * G: height-correlated Smith (Heitz 2014), used in its visibility form
    ``V = G2 / (4 NoV NoL) = 0.5 / (NoL sqrt(NoV^2 (1 - a^2) + a^2) + NoV sqrt(NoL^2 (1 - a^2) +
    a^2))`` with NoV and NoL both clamped to >= NOV_FLOOR = 1e-4 (both, so f stays reciprocal).
    :func:`smith_g2_height_correlated` returns G2 itself, :func:`smith_visibility` returns V.
  * ``f_spec = D * V * F``.

Diffuse lobe: Lambert, coupled to the interface by the light's Fresnel transmission on the way
in and on the way out (Shirley et al. 1997, "A practitioners' assessment of light reflection
models"; Ashikhmin & Shirley 2000), generalised to Schlick F90 and to the coat layer:
``f_d = diffuse / pi * T(n.v) T(n.l) / T_avg`` with ``T(mu) = (1 - F_t(mu)) (1 - clearcoat *
F_cc(mu))`` and ``T_avg`` its cosine-weighted hemispherical mean (closed form, no table).
  * F_t is the Fresnel of the interface the diffuse light crosses: the dielectric one
    (F0_d, F90_d) in the metallic workflow - a metallic blend is a mix of a dielectric and a
    metal, so its diffuse is not dimmed by the metal's reflectance a second time - and the
    specular colour's in the specular workflow.
  * Why not Storm's ``(1 - F(v.h))``: it is reciprocal but barely dims the diffuse when the
    viewer is at grazing incidence while the mirror lobe reflects ~90 %; measured white furnace
    of a smooth white dielectric at 89 deg with these lobes: 1.84. With the in/out form the
    diffuse albedo seen from v is exactly ``diffuse * T(n.v)``, so a white furnace is at most
    ``1 + (E_spec(v) - F(n.v))``: <= 1 wherever the specular lobe reflects no more than
    F(n.v), and at most 1.8e-3 above 1 where a mid-roughness Schlick lobe averages a little
    more (F is convex over the visible normals; worst at F0 = 0.02, roughness 0.33, 54 deg;
    1.3e-3 for ior 1.5; metals and specularColor 0/1 stay <= 1). Renormalising by T_avg makes
    the smooth white dielectric furnace 1 instead of ~0.92 and renders as bright as Lambert at
    normal incidence (diffuse albedo 0.96 * diffuseColor); without it every dielectric would be
    ~9 % darker than Storm and hdEmbree.
  * Known limitation: single scattering, no multiple-scattering (Kulla-Conty) compensation.
    Rough metals lose energy (white furnace ~0.3 at roughness 1, normal view) and rough
    dielectrics darken at grazing view (F(n.v) is the macro-surface Fresnel; roughness 0.5:
    0.73 at 80 deg, 0.29 at 89 deg).

Clearcoat: a second GGX lobe, white, ``F0_cc = F0(ior)``, ``F90_cc = F90(F0_cc)``, alpha from
``clearcoatRoughness`` with the same floor, weight ``clearcoat``. The base (both lobes) is
attenuated by what the coat reflects at n.v and at n.l: ``f = clearcoat * f_cc + (1 - clearcoat
F_cc(n.v)) (1 - clearcoat F_cc(n.l)) f_spec + f_d`` (the coat's transmission is inside T for
f_d). Storm adds the coat on top without attenuating, which lets a white furnace exceed 1.

Geometry: vectors are safe-normalised (non-finite or zero length -> fallback: ``v`` falls back
to +Z, ``n`` to ``v``; an invalid ``l`` contributes 0). ``l`` or ``v`` at or below the horizon
of ``n`` gives 0 (no NaN) - also when a normal map tilts ``n`` away from ``v``; the renderer may
bend the normal first, this module does not.

Occlusion is not applied here: hdfx multiplies it into indirect (dome) lighting only, as the
spec intends ("ambient occlusion"); Storm also darkens direct light with it.

Inputs are sanitised to their spec ranges (NaN -> the spec default; roughness, metallic,
clearcoat, clearcoatRoughness, opacity, specularColor to [0, 1]; colour channels: non-finite
-> the default, negative -> 0, diffuse above 1 kept) so nothing produces negative or
non-finite output. Authored NaN/Inf should still be reported upstream.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

ArrayLike = Any

ROUGHNESS_FLOOR = 0.045
ALPHA_MIN = ROUGHNESS_FLOOR * ROUGHNESS_FLOOR
NOV_FLOOR = 1e-4
IOR_MIN = 1e-3
IOR_MAX = 1e6
F90_SCALE = 50.0
INV_PI = 1.0 / np.pi

_COLOUR_FIELDS = ("diffuse_color", "emissive_color", "specular_color")


@dataclass(frozen=True)
class SurfaceParams:
    """Every UsdPreviewSurface input that changes the shading response, with the spec defaults.

    Fields may be Python numbers, tuples or numpy arrays broadcastable to the shading points:
    scalar inputs of shape ``S``, colour inputs of shape ``S + (3,)`` (or a scalar grey), where
    ``S`` broadcasts against the leading shape of the direction arrays.
    ``opacity_mode`` is the v2.6 ``opacityMode`` token ("transparent" or "presence").
    """

    diffuse_color: ArrayLike = (0.18, 0.18, 0.18)
    emissive_color: ArrayLike = (0.0, 0.0, 0.0)
    use_specular_workflow: ArrayLike = 0
    specular_color: ArrayLike = (0.0, 0.0, 0.0)
    metallic: ArrayLike = 0.0
    roughness: ArrayLike = 0.5
    clearcoat: ArrayLike = 0.0
    clearcoat_roughness: ArrayLike = 0.01
    opacity: ArrayLike = 1.0
    opacity_threshold: ArrayLike = 0.0
    ior: ArrayLike = 1.5
    occlusion: ArrayLike = 1.0
    opacity_mode: str = "transparent"


_DEFAULTS = SurfaceParams()


# ---------------------------------------------------------------------------------------------
# Small robust vector helpers


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=-1)


def safe_normalize(x: ArrayLike, fallback: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Normalise along the last axis; (result, valid). Zero-length or non-finite vectors take
    ``fallback`` (broadcast) and are reported as not valid. Scales by the largest component
    first so 1e-300 and 1e300 vectors normalise instead of under/overflowing."""
    x = np.asarray(x, dtype=np.float64)
    fb = np.broadcast_to(np.asarray(fallback, dtype=np.float64), np.broadcast_shapes(
        x.shape, np.shape(fallback)))
    x = np.broadcast_to(x, fb.shape)
    finite = np.all(np.isfinite(x), axis=-1)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        m = np.max(np.abs(np.where(finite[..., None], x, 0.0)), axis=-1)
        valid = finite & (m > 0.0)
        y = np.where(valid[..., None], x, 1.0) / np.where(valid, m, 1.0)[..., None]
        length = np.sqrt(_dot(y, y))
        y = y / length[..., None]
    return np.where(valid[..., None], y, fb), valid


def _sanitize(x: ArrayLike, default: float, lo: float, hi: float) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    return np.clip(np.where(np.isnan(a), default, a), lo, hi)


def _colour(x: ArrayLike, default: ArrayLike, hi: float = np.inf) -> np.ndarray:
    # Non-finite channels take the spec default (an Inf albedo has no meaningful clamp);
    # negative ones are 0. Albedo above 1 is the author's choice and kept.
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(3, float(a))
    d = np.asarray(default, dtype=np.float64)
    return np.clip(np.where(np.isfinite(a), a, d), 0.0, hi)


def _lerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    return a + (b - a) * t


# ---------------------------------------------------------------------------------------------
# The BRDF building blocks (public so the GLSL twin can be compared term by term)


def f0_from_ior(ior: ArrayLike) -> np.ndarray:
    """Normal-incidence reflectance ((1 - ior) / (1 + ior))^2 of an ior/1 interface.

    NaN -> the spec default 1.5; then clamped to [IOR_MIN, IOR_MAX] so ior <= 0 (ior = -1 is a
    division by zero) gives ~0.996 rather than NaN or > 1. Always in [0, 1)."""
    ior = _sanitize(ior, 1.5, IOR_MIN, IOR_MAX)
    r = (1.0 - ior) / (1.0 + ior)
    return r * r


def f90_from_f0(f0: ArrayLike) -> np.ndarray:
    """Grazing reflectance clamp(F90_SCALE * f0, 0, 1), elementwise: 1 for any real interface,
    fading to 0 below 2 % reflectance (module docstring). Colours use their largest channel."""
    return np.clip(F90_SCALE * np.asarray(f0, dtype=np.float64), 0.0, 1.0)


def _f90_colour(f0: np.ndarray) -> np.ndarray:
    # One F90 for all channels: a tinted specular colour still has a white edge (spec).
    return f90_from_f0(np.max(f0, axis=-1))[..., None]


def fresnel_schlick(f0: ArrayLike, f90: ArrayLike, v_dot_h: ArrayLike) -> np.ndarray:
    """Schlick: f0 + (f90 - f0) (1 - v.h)^5 with the base clamped to [0, 1] (pow of a negative
    base is undefined in GLSL; v.h > 1 by rounding must not give a negative power).
    Plain numpy broadcasting: pass ``v_dot_h[..., None]`` for colour f0."""
    f0 = np.asarray(f0, dtype=np.float64)
    f90 = np.asarray(f90, dtype=np.float64)
    x = np.clip(1.0 - np.asarray(v_dot_h, dtype=np.float64), 0.0, 1.0)
    x2 = x * x
    return f0 + (f90 - f0) * (x2 * x2 * x)


def ggx_d(n_dot_h: ArrayLike, alpha: ArrayLike, sin2_nh: ArrayLike | None = None) -> np.ndarray:
    """GGX normal distribution D(h), normalised so that integral D (n.h) dh = 1.

    ``alpha`` is floored at ALPHA_MIN (0.045^2). ``sin2_nh`` is ``1 - (n.h)^2``; pass
    ``|n x h|^2`` where the vectors are known (no cancellation near the peak); without it
    ``1 - (n.h)^2`` is used. D is 0 for n.h <= 0."""
    noh = np.asarray(n_dot_h, dtype=np.float64)
    a = np.maximum(np.nan_to_num(np.asarray(alpha, dtype=np.float64), nan=ALPHA_MIN), ALPHA_MIN)
    if sin2_nh is None:
        s2 = np.clip(1.0 - noh * noh, 0.0, 1.0)
    else:
        s2 = np.clip(np.asarray(sin2_nh, dtype=np.float64), 0.0, 1.0)
    a2 = a * a
    c = np.clip(noh, 0.0, 1.0)
    # Rewritten denominator: NoH^2 (a^2 - 1) + 1 == NoH^2 a^2 + (1 - NoH^2); >= min(a^2, 1) > 0.
    k = c * c * a2 + s2
    return np.where(noh > 0.0, a2 / (np.pi * k * k), 0.0)


def _lambda_root(mu: np.ndarray, a2: np.ndarray) -> np.ndarray:
    # sqrt(mu^2 (1 - a^2) + a^2) = mu * sqrt(1 + a^2 tan^2): the Smith Lambda term times 2 mu, + mu.
    return np.sqrt(np.maximum(mu * mu * (1.0 - a2) + a2, 0.0))


def smith_g2_height_correlated(n_dot_v: ArrayLike, n_dot_l: ArrayLike,
                               alpha: ArrayLike) -> np.ndarray:
    """Height-correlated Smith masking-shadowing G2 = 1 / (1 + Lambda(v) + Lambda(l)) for GGX,
    in [0, 1]. Returned as G2 itself; :func:`smith_visibility` gives G2 / (4 NoV NoL).
    NoV and NoL are clamped to >= NOV_FLOOR; alpha is floored at ALPHA_MIN."""
    nv = np.clip(np.asarray(n_dot_v, dtype=np.float64), NOV_FLOOR, 1.0)
    nl = np.clip(np.asarray(n_dot_l, dtype=np.float64), NOV_FLOOR, 1.0)
    a = np.maximum(np.asarray(alpha, dtype=np.float64), ALPHA_MIN)
    a2 = a * a
    return 2.0 * nv * nl / (nl * _lambda_root(nv, a2) + nv * _lambda_root(nl, a2))


def smith_visibility(n_dot_v: ArrayLike, n_dot_l: ArrayLike, alpha: ArrayLike) -> np.ndarray:
    """V = G2 / (4 NoV NoL) = 0.5 / (NoL sqrt(NoV^2(1-a^2)+a^2) + NoV sqrt(NoL^2(1-a^2)+a^2)),
    with the same clamps as :func:`smith_g2_height_correlated`; bounded by 0.5 / (NOV_FLOOR a)."""
    nv = np.clip(np.asarray(n_dot_v, dtype=np.float64), NOV_FLOOR, 1.0)
    nl = np.clip(np.asarray(n_dot_l, dtype=np.float64), NOV_FLOOR, 1.0)
    a = np.maximum(np.asarray(alpha, dtype=np.float64), ALPHA_MIN)
    a2 = a * a
    return 0.5 / (nl * _lambda_root(nv, a2) + nv * _lambda_root(nl, a2))


def roughness_to_alpha(roughness: ArrayLike) -> np.ndarray:
    """alpha = max(roughness, ROUGHNESS_FLOOR)^2; NaN -> the spec default 0.5; clamped to 1."""
    r = np.maximum(_sanitize(roughness, 0.5, 0.0, 1.0), ROUGHNESS_FLOOR)
    return r * r


# ---------------------------------------------------------------------------------------------
# Resolved material (the per-point constants of the two workflows)


@dataclass(frozen=True)
class _Resolved:
    diffuse: np.ndarray      # (..., 3) Lambert albedo entering the diffuse lobe
    f0: np.ndarray           # (..., 3) specular lobe
    f90: np.ndarray          # (..., 3)
    f0_t: np.ndarray         # (..., 3) the interface the diffuse light crosses
    f90_t: np.ndarray        # (..., 3)
    alpha: np.ndarray        # (..., 1)
    clearcoat: np.ndarray    # (..., 1)
    alpha_cc: np.ndarray     # (..., 1)
    f0_cc: np.ndarray        # (..., 1)
    f90_cc: np.ndarray       # (..., 1)


def _resolve(p: SurfaceParams) -> _Resolved:
    # Scalars get a trailing axis so every term is (..., 3)-shaped against the colours.
    dc = _colour(p.diffuse_color, _DEFAULTS.diffuse_color)
    sc = _colour(p.specular_color, _DEFAULTS.specular_color, hi=1.0)
    use_spec = np.nan_to_num(np.asarray(p.use_specular_workflow, dtype=np.float64))[..., None] != 0
    metallic = _sanitize(p.metallic, 0.0, 0.0, 1.0)[..., None]
    f0_d = f0_from_ior(p.ior)[..., None]
    f90_d = f90_from_f0(f0_d)

    f0_metal = _lerp(f0_d, np.minimum(dc, 1.0), metallic)
    f90_metal = _lerp(f90_d, np.minimum(dc, 1.0), metallic)
    kd_metal = dc * (1.0 - metallic)

    f0 = np.where(use_spec, sc, f0_metal)
    f90 = np.where(use_spec, _f90_colour(np.broadcast_to(sc, np.broadcast_shapes(
        sc.shape, use_spec.shape))), f90_metal)
    kd = np.where(use_spec, dc, kd_metal)
    # The diffuse body sits under the dielectric interface only: a metallic blend is a mix of
    # a dielectric and a metal, so its diffuse must not be attenuated by the metal's F too.
    f0_t = np.where(use_spec, f0, f0_d)
    f90_t = np.where(use_spec, f90, f90_d)

    return _Resolved(
        diffuse=kd, f0=f0, f90=f90, f0_t=f0_t, f90_t=f90_t,
        alpha=roughness_to_alpha(p.roughness)[..., None],
        clearcoat=_sanitize(p.clearcoat, 0.0, 0.0, 1.0)[..., None],
        alpha_cc=roughness_to_alpha(_sanitize(p.clearcoat_roughness, 0.01, 0.0, 1.0))[..., None],
        f0_cc=f0_d, f90_cc=f90_d,
    )


# ---------------------------------------------------------------------------------------------
# Evaluation


def _geometry(n: ArrayLike, v: ArrayLike, l: ArrayLike):
    v_hat, _ = safe_normalize(v, (0.0, 0.0, 1.0))
    n_hat, _ = safe_normalize(n, v_hat)
    shape = np.broadcast_shapes(n_hat.shape, v_hat.shape, np.shape(l))
    n_hat = np.broadcast_to(n_hat, shape)
    v_hat = np.broadcast_to(v_hat, shape)
    l_hat, l_ok = safe_normalize(np.broadcast_to(np.asarray(l, dtype=np.float64), shape), n_hat)
    nov = _dot(n_hat, v_hat)
    nol = _dot(n_hat, l_hat)
    lit = l_ok & (nov > 0.0) & (nol > 0.0)
    # v = -l cannot be lit (both above the horizon); the fallback only keeps the maths finite.
    h, _ = safe_normalize(v_hat + l_hat, n_hat)
    noh = _dot(n_hat, h)
    c = np.cross(n_hat, h)
    sin2 = _dot(c, c)
    voh = np.clip(_dot(v_hat, h), 0.0, 1.0)
    return lit, np.clip(nov, 0.0, 1.0), np.clip(nol, 0.0, 1.0), noh, sin2, voh


def _transmission_average(f0: np.ndarray, f90: np.ndarray, cc: np.ndarray, f0_cc: np.ndarray,
                          f90_cc: np.ndarray) -> np.ndarray:
    """Cosine-weighted hemispherical mean of T(mu) = (1 - F(mu)) (1 - cc F_cc(mu)), Schlick F.

    With x = 1 - mu: T = (a0 - a1 x^5)(b0 - b1 x^5) and 2 int x^k mu dmu = 1/21 (k = 5),
    1/66 (k = 10)."""
    a0, a1 = 1.0 - f0, f90 - f0
    b0, b1 = 1.0 - cc * f0_cc, cc * (f90_cc - f0_cc)
    return a0 * b0 - (a0 * b1 + a1 * b0) / 21.0 + a1 * b1 / 66.0


def _lobes(params: SurfaceParams, n: ArrayLike, v: ArrayLike, l: ArrayLike,
           cosine: bool = True):
    """(diffuse, base specular, coat, resolved material), the lobes (..., 3) each f or (with
    ``cosine``) f * max(n.l, 0), and 0 where l or v is at/below the horizon."""
    r = _resolve(params)
    lit, nov, nol, noh, sin2, voh = _geometry(n, v, l)
    nov1, nol1, noh1, sin21, voh1 = (x[..., None] for x in (nov, nol, noh, sin2, voh))

    f = fresnel_schlick(r.f0, r.f90, voh1)
    spec = ggx_d(noh1, r.alpha, sin21) * smith_visibility(nov1, nol1, r.alpha) * f

    f_cc = fresnel_schlick(r.f0_cc, r.f90_cc, voh1)
    coat = r.clearcoat * ggx_d(noh1, r.alpha_cc, sin21) * smith_visibility(
        nov1, nol1, r.alpha_cc) * f_cc
    # What the coat reflects on the way in and on the way out never reaches the base.
    cc_v = 1.0 - r.clearcoat * fresnel_schlick(r.f0_cc, r.f90_cc, nov1)
    cc_l = 1.0 - r.clearcoat * fresnel_schlick(r.f0_cc, r.f90_cc, nol1)

    # Diffuse: light crosses the interface(s) on the way in (n.l) and out (n.v); the product
    # is renormalised by its hemispherical mean so a smooth white dielectric furnace is 1
    # (module docstring, "Diffuse lobe"). Reciprocal: symmetric in n.v and n.l.
    t_v = (1.0 - fresnel_schlick(r.f0_t, r.f90_t, nov1)) * cc_v
    t_l = (1.0 - fresnel_schlick(r.f0_t, r.f90_t, nol1)) * cc_l
    t_avg = _transmission_average(r.f0_t, r.f90_t, r.clearcoat, r.f0_cc, r.f90_cc)
    with np.errstate(invalid="ignore", divide="ignore"):
        diff = r.diffuse * INV_PI * np.where(t_avg > 1e-12, t_v * t_l / t_avg, 0.0)
    base = cc_v * cc_l

    w = np.where(lit, nol if cosine else 1.0, 0.0)[..., None]
    return diff * w, spec * base * w, coat * w, r


def evaluate_lobes(params: SurfaceParams, n: ArrayLike, v: ArrayLike,
                   l: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """(diffuse, specular) parts of :func:`evaluate`, each (..., 3) and already times
    max(n.l, 0). The specular part holds the base GGX lobe and the clearcoat; the coat's
    attenuation of the base is folded into both. Opacity weights apply per part
    (:func:`opacity_weights`)."""
    d, s, c, _ = _lobes(params, n, v, l)
    return d, s + c


def evaluate(params: SurfaceParams, n: ArrayLike, v: ArrayLike, l: ArrayLike) -> np.ndarray:
    """BRDF times cosine, f(v, l) * max(n.l, 0), shape (..., 3): the outgoing radiance per unit
    radiance arriving from direction ``l`` per steradian (or per unit normal irradiance of a
    delta light from ``l``). 0 for ``l`` or ``v`` at/below the horizon. Emission, occlusion
    and opacity are not applied."""
    d, s = evaluate_lobes(params, n, v, l)
    return d + s


def brdf_value(params: SurfaceParams, n: ArrayLike, v: ArrayLike, l: ArrayLike) -> np.ndarray:
    """f(v, l) alone (no cosine), (..., 3); 0 at/below the horizon. Symmetric in v and l."""
    d, s, c, _ = _lobes(params, n, v, l, cosine=False)
    return d + s + c


def shade(params: SurfaceParams, n: ArrayLike, v: ArrayLike, l: ArrayLike,
          irradiance: ArrayLike) -> np.ndarray:
    """Outgoing radiance from one light sample, f(v, l) * E, (..., 3), where ``irradiance`` E
    already holds the cosine at the surface (``lights.LightSample.irradiance``)."""
    return brdf_value(params, n, v, l) * np.asarray(irradiance, dtype=np.float64)


def opacity_weights(params: SurfaceParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(alpha, diffuse_weight, specular_weight) per the spec's opacity rules, for a
    premultiplied-alpha composite ``C = w_d * diffuse + w_s * specular + emission * w_d``
    over ``(1 - alpha) * background``:

    * opacityThreshold > 0 (masked): opacity < threshold -> discarded (all 0), else opaque (1).
    * opacityMode "transparent" (default): alpha = w_d = opacity, w_s = 1 - a fully
      transparent surface keeps its specular (clear glass).
    * opacityMode "presence": everything scales by opacity.
    """
    op = _sanitize(params.opacity, 1.0, 0.0, 1.0)
    thr = _sanitize(params.opacity_threshold, 0.0, 0.0, 1.0)
    op, thr = np.broadcast_arrays(op, thr)
    masked = thr > 0.0
    keep = (op >= thr).astype(np.float64)
    if params.opacity_mode == "presence":
        alpha, wd, ws = op, op, op
    elif params.opacity_mode == "transparent":
        alpha, wd, ws = op, op, np.ones_like(op)
    else:
        raise ValueError(f"opacityMode must be 'transparent' or 'presence', "
                         f"not {params.opacity_mode!r}")
    return (np.where(masked, keep, alpha), np.where(masked, keep, wd), np.where(masked, keep, ws))


# ---------------------------------------------------------------------------------------------
# Directional albedo by deterministic importance-sampled quadrature


def orthonormal_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tangent and bitangent for unit ``n`` without a singularity (Duff et al. 2017)."""
    x, y, z = n[..., 0], n[..., 1], n[..., 2]
    s = np.where(z >= 0.0, 1.0, -1.0)
    a = -1.0 / (s + z)
    b = x * y * a
    t = np.stack([1.0 + s * x * x * a, s * b, -s * x], axis=-1)
    bt = np.stack([b, s + y * y * a, -y], axis=-1)
    return t, bt


def _expand(params: SurfaceParams) -> SurfaceParams:
    # Insert a sample axis before the colour axis / at the end of scalar fields.
    out: dict[str, Any] = {}
    for fld in fields(SurfaceParams):
        val = getattr(params, fld.name)
        if fld.name == "opacity_mode":
            out[fld.name] = val
            continue
        a = np.asarray(val, dtype=np.float64)
        if fld.name in _COLOUR_FIELDS:
            a = np.full(3, float(a)) if a.ndim == 0 else a
            out[fld.name] = a[..., None, :]
        else:
            out[fld.name] = a[..., None]
    return SurfaceParams(**out)


def albedo_estimate(params: SurfaceParams, n: ArrayLike, v: ArrayLike,
                    samples: int = 64) -> np.ndarray:
    """Directional albedo: integral of evaluate(v, l) over the hemisphere of l, (..., 3) - the
    white furnace value (uniform unit radiance from everywhere) seen from ``v``.

    Deterministic quadrature, one ``samples x samples`` midpoint grid per lobe, each mapped
    through that lobe's own distribution: uniform in (n.l, phi) for the diffuse lobe, GGX
    visible normals of ``v`` (Dupuy & Benyoub 2023) for the base specular and for the coat.
    Each lobe divided by its own pdf is a smooth function of the grid coordinates (the
    visible-normal map also makes it go to 0 continuously at the horizon), so the estimate
    holds from roughness 0 (the floor) to 1 and from normal to grazing view: about 1e-3 at
    64x64 and better than 2e-4 at 128x128 in the furnace tests. No MIS: a coarse grid
    resolves the weights' transitions badly."""
    v_hat, _ = safe_normalize(v, (0.0, 0.0, 1.0))
    n_hat, _ = safe_normalize(n, v_hat)
    shape = np.broadcast_shapes(n_hat.shape, v_hat.shape)
    n_hat = np.broadcast_to(n_hat, shape)
    v_hat = np.broadcast_to(v_hat, shape)
    r = _resolve(params)
    lead = shape[:-1]

    u = (np.arange(samples) + 0.5) / samples
    u1, u2 = (g.ravel() for g in np.meshgrid(u, u, indexing="ij"))
    phi = 2.0 * np.pi * u2
    t, b = orthonormal_basis(n_hat)
    t, b, nn, vv = (x[..., None, :] for x in (t, b, n_hat, v_hat))

    def to_world(cos_t: np.ndarray, sin_t: np.ndarray) -> np.ndarray:
        return ((sin_t * np.cos(phi))[..., None] * t + (sin_t * np.sin(phi))[..., None] * b
                + cos_t[..., None] * nn)

    ex = _expand(params)

    # Diffuse: a midpoint grid in (n.l, phi), uniform in solid angle (pdf 1 / 2pi). The
    # lobe is a polynomial in n.l there, so the rule is O(samples^-2); a cosine map would put
    # a sqrt singularity at the horizon into the integrand.
    mu = 1.0 - u1
    l_hemi = to_world(mu, np.sqrt(np.maximum(1.0 - mu * mu, 0.0)))
    d = _lobes(ex, nn, vv, l_hemi)[0]
    total = 2.0 * np.pi * np.mean(d, axis=-2)

    v_loc = np.stack([_dot(t, vv), _dot(b, vv), _dot(nn, vv)], axis=-1)[..., 0, :]
    nov = np.maximum(v_loc[..., 2], 1e-300)[..., None]
    # The cap coordinate is graded towards 1 - the GGX tail, where l crosses the horizon at
    # 1 - u ~ alpha^2 for a normal view: u = 1 - (1 - s)^4, weight du/ds, so that crossing is
    # resolved for every roughness instead of falling inside the last uniform cell.
    u_cap = 1.0 - (1.0 - u1) ** 4
    w_cap = 4.0 * (1.0 - u1) ** 3
    for alpha, which in ((r.alpha, 1), (r.alpha_cc, 2)):
        a = np.broadcast_to(alpha[..., 0], np.broadcast_shapes(alpha.shape[:-1], lead))
        h = _to_world_local(_sample_vndf(v_loc, a, u2, u_cap), t, b, nn)
        voh = _dot(vv, h)
        l_dir = 2.0 * voh[..., None] * h - vv
        lobe = _lobes(ex, nn, vv, l_dir)[which]
        # pdf(l) = D_v(h) / (4 v.h) = G1(v) D(h) / (4 n.v); lobe / pdf = 4 n.v V F (n.l) / G1(v)
        # is smooth in the grid coordinates and goes to 0 continuously at the horizon.
        a1 = a[..., None]
        g1 = 2.0 * nov / (nov + _lambda_root(nov, a1 * a1))
        c = np.cross(nn, h)
        pdf = g1 * ggx_d(_dot(nn, h), a1, _dot(c, c)) / (4.0 * nov)
        with np.errstate(invalid="ignore", divide="ignore"):
            contrib = np.where((pdf > 0.0)[..., None], lobe / pdf[..., None], 0.0)
        total = total + np.mean(contrib * w_cap[:, None], axis=-2)
    return total


def _to_world_local(x: np.ndarray, t: np.ndarray, b: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Local (tangent, bitangent, normal) coordinates -> world."""
    return x[..., 0:1] * t + x[..., 1:2] * b + x[..., 2:3] * n


def _sample_vndf(v_loc: np.ndarray, alpha: np.ndarray, u1: np.ndarray,
                 u2: np.ndarray) -> np.ndarray:
    """GGX visible normals in the local frame (z = normal) by the spherical-cap construction
    of Dupuy & Benyoub 2023; density D_v(h) = G1(v) max(v.h, 0) D(h) / n.v.

    v_loc (..., 3) and alpha (...) per point, u1 u2 (M,) grid -> h (..., M, 3)."""
    a = np.maximum(alpha, ALPHA_MIN)[..., None]
    xy = v_loc[..., 0:2] * a
    z = np.broadcast_to(v_loc[..., 2:3], xy.shape[:-1] + (1,))
    vs, _ = safe_normalize(np.concatenate([xy, z], axis=-1), (0.0, 0.0, 1.0))
    vs = vs[..., None, :]
    phi = 2.0 * np.pi * u1
    cz = (1.0 - u2) * (1.0 + vs[..., 2]) - vs[..., 2]
    sin_t = np.sqrt(np.clip(1.0 - cz * cz, 0.0, 1.0))
    hs = np.stack(np.broadcast_arrays(sin_t * np.cos(phi), sin_t * np.sin(phi), cz),
                  axis=-1) + vs
    h, _ = safe_normalize(np.concatenate([hs[..., 0:2] * a[..., None], hs[..., 2:3]], axis=-1),
                          (0.0, 0.0, 1.0))
    return h
