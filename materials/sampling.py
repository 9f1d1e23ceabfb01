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
"""
from __future__ import annotations

from typing import Any

import numpy as np

from hdfx.materials.brdf import (ALPHA_MIN, SurfaceParams, _dot, _lambda_root, _resolve,
                                 _sample_vndf, fresnel_schlick, ggx_d, orthonormal_basis,
                                 safe_normalize)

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
