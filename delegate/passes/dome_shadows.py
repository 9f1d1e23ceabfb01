"""The dome light's own occlusion from a few shadow maps (RenderSettings.dome_occlusion =
"shadowmaps"): K directions chosen once per dome, each an orthographic hard-PCF map of the
shadow atlas (records DOME_RECORD_BASE + k, passes/shadow_maps.py), and the weights the effect
(shaders/preview_surface.frag.glsl, HAS_DOME_SHADOWMAPS) combines their visibilities with.

Estimator
---------
The dome's diffuse irradiance at p with normal n is E(n) = int L(w) max(n.w, 0) V(p, w) dw.
Drawing K directions w_k with solid-angle density pdf(w_k), the Monte Carlo estimate is
E ~ 1/K sum_k L(w_k) max(n.w_k, 0) V_k / pdf(w_k). The effect keeps its prefiltered
(unoccluded) irradiance and only scales it by the visible fraction, estimated with the same
samples in the numerator and the denominator (a ratio estimator, so the scale of L cancels):

    V(p, n) = sum_k w_k max(n.l_k, 0) vis_k / sum_k w_k max(n.l_k, 0),   w_k = Y(L(l_k)) / pdf(l_k)

with Y the luminance (one scalar visibility for all three channels) and vis_k = 1 - the
shadow amount of map k at p. ``w_k`` is normalised to sum to 1 (it cancels anyway).

* Textured dome: l_k = Environment.sample(u1_k, u2_k) (luminance importance sampling), so
  Y(L)/pdf is the dome's total luminance power wherever the sampling pdf is proportional to
  the luminance: the weights are equal except in texels under the sampler's pdf floor. The
  (u1, u2) are a rank-1 lattice ((k + 1/2)/K, frac(k phi)): stratified in the marginal (rows)
  and spread in the columns.
* Uniform dome: a stratified cosine-weighted set around the stage up axis (the same lattice
  through Malley's method), pdf = cos(theta_up)/pi, so w_k ~ 1 / cos(theta_up, k): for an
  up-facing receiver w_k max(n.l_k, 0) is constant and V is the plain fraction of visible
  directions. The lower hemisphere carries no direction; a receiver facing down (all
  n.l_k <= 0) keeps V = 1.

Where the sum of weights vanishes (no direction above the receiver's horizon), V = 1.
The specular part uses the same directions weighted by the GGX-like lobe around the
reflection vector r: s_k = w_k max(n.l_k, 0) max(r.l_k, 0)^e, e = 2 / alpha^2 - 2 (Blinn-
Phong's equivalent of alpha, Walter et al. 2007) clamped to [0, 8]: with at most 16 directions a
narrower lobe sees one direction at a time and glossy surfaces show each occluded direction
as a dark spot (seen on the sample shot's metal ball at e <= 64); blended with V by a prior
weight 0.05 sum_k w_k max(n.l_k, 0): V_spec = (sum s_k vis_k + c V) / (sum s_k + c), so a
sharp lobe missing every direction falls back smoothly to the diffuse visibility.
"""
from __future__ import annotations

import math

import numpy as np
from hdfx.passes.shadow_maps import ShadowRequest

DOME_RECORD_BASE = 32            # records 32 .. 32 + K - 1 (after the light-link bits)
MAX_DOME_DIRECTIONS = 16
DOME_MAP_RESOLUTION = 512
GOLDEN = 0.6180339887498949
LUMA = np.array([0.2126, 0.7152, 0.0722])


def lattice(k: int) -> tuple[np.ndarray, np.ndarray]:
    """(u1, u2) of a K-point rank-1 lattice in [0, 1)^2: u1 stratified, u2 = frac(i phi)."""
    i = np.arange(k, dtype=np.float64)
    return (i + 0.5) / k, np.mod(i * GOLDEN + 0.5, 1.0)


def up_vector(up_axis: str) -> np.ndarray:
    return np.array([0.0, 0.0, 1.0]) if str(up_axis).upper() == "Z" else np.array([0.0, 1.0, 0.0])


def cosine_directions(k: int, up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, 3) unit directions cosine-distributed around ``up`` (stratified) and their pdf."""
    u1, u2 = lattice(k)
    r, phi = np.sqrt(u1), 2.0 * math.pi * u2
    x, y = r * np.cos(phi), r * np.sin(phi)
    z = np.sqrt(np.maximum(1.0 - u1, 0.0))
    t = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t = t - up * float(t @ up)
    t /= np.linalg.norm(t)
    b = np.cross(up, t)
    d = x[:, None] * t + y[:, None] * b + z[:, None] * up
    return d, z / math.pi


def environment_directions(k: int, environment) -> tuple[np.ndarray, np.ndarray]:
    """K importance samples of a textured dome's ``environment`` on the rank-1 lattice and
    their unnormalised weights (luminance over pdf; 0 where the pdf is)."""
    u1, u2 = lattice(k)
    d, pdf = environment.sample(u1, u2)
    lum = environment.radiance(d) @ LUMA
    return d, np.where(pdf > 0.0, lum / np.maximum(pdf, 1e-300), 0.0)


def dome_directions(k: int, environment=None, up_axis: str = "Y"
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(directions (K, 3) towards the dome, weights (K,) summing to 1) of the module
    docstring: importance samples of a textured dome's ``environment``, else the
    cosine-weighted set around the stage up axis."""
    k = int(min(max(k, 1), MAX_DOME_DIRECTIONS))
    if environment is not None:
        d, w = environment_directions(k, environment)
    else:
        d, pdf = cosine_directions(k, up_vector(up_axis))
        w = 1.0 / np.maximum(pdf, 1e-12)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    total = float(w.sum())
    w = w / total if total > 0.0 else np.full(k, 1.0 / k)
    return d, w


def _frame(toward: np.ndarray) -> np.ndarray:
    """A rigid frame whose z column is ``toward`` (a distant light emits along -z)."""
    z = toward / np.linalg.norm(toward)
    ref = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(ref, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def dome_requests(path: str, directions: np.ndarray, weights: np.ndarray,
                  resolution: int = DOME_MAP_RESOLUTION) -> list[ShadowRequest]:
    """One hard orthographic ShadowRequest per direction (record DOME_RECORD_BASE + k). The
    record's origin carries (l_k, w_k) for the effect (distant maps do not use it)."""
    return [ShadowRequest(f"{path}#dome_shadow{k}", DOME_RECORD_BASE + k, "distant",
                          np.asarray(d, np.float64), _frame(np.asarray(d, np.float64)), 0.0,
                          (0.0, 0.0), 0, (0.0, 0.0, 0.0), -1.0, -1.0, 1.0,
                          resolution=int(resolution), weight=float(w))
            for k, (d, w) in enumerate(zip(directions, weights))]


class DomeShadowDirections:
    """The dome's own occlusion maps of a stage (dome_occlusion "shadowmaps", full shading,
    a dome in the scene): one hard orthographic request per direction, the directions
    chosen again only when the dome (its map, orientation), K or the up axis changes. Kept
    by the shadow planner (shadow_maps.py ShadowPlanner); was Engine._dome_shadow_requests."""

    def __init__(self) -> None:
        self._cached: tuple | None = None         # (key, [ShadowRequest])

    def requests(self, packed, directions: int, dome_occlusion: str, shading: str,
                 light_prims, up_axis: str) -> list:
        from hdfx.lights.common import dome_casts

        dome = packed.dome
        if dome is None or dome_occlusion != "shadowmaps" or shading == "unlit" or \
                not dome_casts(light_prims):
            return []
        env = dome.texture.environment if dome.texture is not None else None
        path = dome.texture.path if dome.texture is not None else next(
            (p.path for p in light_prims or [] if p.type_name == "DomeLight"), "/dome")
        key = (path, directions, up_axis,
               None if env is None else (id(env.pixels), env.to_world.tobytes()))
        if self._cached is None or self._cached[0] != key:
            dirs, weights = dome_directions(directions, env, up_axis)
            self._cached = (key, dome_requests(path, dirs, weights))
        return self._cached[1]
