"""UsdLux DistantLight and SphereLight as numpy light models: for each shading point, the
direction towards the light, the irradiance it delivers (cosine at the surface included) and
how far a shadow ray may travel. The CPU reference for the GLSL lights and for light tests.

What this module must not do: read USD (the caller passes attribute values and the light's
world matrix), touch GL, know about materials (``brdf.shade(params, n, v, s.direction,
s.irradiance)`` combines the two), trace shadows, or apply ShapingAPI / light filters.

Units (the UsdLux "light units" clarification, OpenUSD PR #3182, as hdEmbree implements it)
------------------------------------------------------------------------------------------
* Radiance ``L = intensity * 2^exposure * color`` in nits; a light of intensity 1 seen head-on
  at exposure 0 gives pixel value 1. ``colorTemperature`` is the caller's: multiply it into
  ``color`` first.
* SphereLight, ``normalize`` on: ``L /= A``, A the world-space surface area (transform scale
  included). The emitted power ``pi * L * A`` then equals ``pi * intensity * 2^exposure`` and
  does not change with radius or scale; off, the power grows with A.
  - A non-uniformly scaled sphere is an ellipsoid; its semi-axes are the singular values of
    the light-to-world 3x3 times |radius| and its area is Knud Thomsen's approximation
    ``4 pi ((a^p b^p + a^p c^p + b^p c^p) / 3)^(1/p)``, p = 1.6 (as hdEmbree; within ~1.2 %).
    (hdEmbree takes the lengths of the transformed axes, which equal the singular values
    whenever the scale is applied innermost, the usual translate-rotate-scale order.)
  - It is shaded as the sphere of the same area, centred at the light's origin: the emitted
    power is exact, the shape is approximate.
* DistantLight, ``normalize`` on: ``L /= sizeFactor`` with ``sizeFactor = pi sin^2(t)`` for
  ``t = angle/2 <= 90 deg`` (so intensity is the illuminance in lux on a surface facing the
  light), ``pi (2 - sin^2 t)`` beyond 90 deg, and 1 for angle 0 (UsdLux "Normalizing Distant
  Lights - In Depth"). ``angle`` is the angular diameter, clamped to [0, 360].
  An angle-0 light is a delta light: its normal irradiance is L itself, normalize or not (the
  USD doc's sizeFactor(0) = 1 and hdEmbree's delta branch), so an unnormalised light jumps
  from ``pi sin^2(t) L`` (-> 0) to L as the angle reaches 0; normalised lights are continuous.
  Default intensity 50000 at 0.53 deg, not normalised: normal irradiance 3.36.

Geometry and guards
-------------------
* ``light_to_world`` is a 4x4 for column vectors (``p_world = M @ (p, 1)``): transpose a
  ``Gf.Matrix4d`` (row-vector convention) first. DistantLight shines along its -Z, so the
  direction towards it is the transformed +Z axis.
* Irradiance from a sphere (or a distant light's cone of directions) partly below the receiver's
  horizon is the exact clipped form factor of a cone (Snyder 1996, the closed form in
  Lagarde & de Rousiers 2014, "Moving Frostbite to PBR", sec. 4.7.2); E <= pi L always.
* A point inside the sphere (distance < radius) receives ``pi L`` whatever its normal (the
  limit of a receiver touching the sphere and facing it; physically the one-sided sphere
  emits nothing inwards, but geometry intersecting a light should not turn black). Between
  radius and radius * (1 + SPHERE_EPS) the distance is clamped, so the limit is continuous for a
  receiver facing the light.
* ``treat_as_point``: a point light of the same power as the sphere (radiant intensity
  ``I = L pi r^2``, ``intensity * 2^exposure / 4`` when normalised; radius 0 and not normalised
  gives no light), ``E = I cos / max(d, r, POINT_MIN_DISTANCE)^2``: never above the sphere's own
  pi L, bounded even 1e-6 from a surface. A sphere of radius 0 is the same point light.
* Representative direction: the centre direction, except when the light straddles the horizon;
  then it is raised in the plane of the normal to the middle of the visible elevations (so a
  BRDF evaluated there sees a direction above the horizon while E > 0). For an enclosed point
  it is the normal.
* ``distance``: how far a shadow ray may go: to the sphere's surface (d - r, >= 0), to the
  point light, or inf for a distant light.
* Normals are safe-normalised; an invalid normal takes the direction towards the light.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hdfx.materials.brdf import orthonormal_basis, safe_normalize

ArrayLike = Any

SPHERE_EPS = 1e-4            # relative distance clamp d >= r (1 + eps); fp32-safe for the GLSL twin
POINT_MIN_DISTANCE = 1e-4    # scene units; a radius-0 point light's 1/d^2 bound
ELLIPSOID_P = 1.6            # Knud Thomsen exponent, as hdEmbree


@dataclass(frozen=True)
class LightSample:
    """One light at a batch of shading points.

    direction  (..., 3) unit vector towards the light (representative, see module docstring)
    irradiance (..., 3) E: the radiance-weighted projected solid angle, cosine included, so the
               outgoing radiance is f(v, l) * E (``brdf.shade``)
    distance   (...,)   how far a shadow ray may travel towards the light (inf: distant)
    """

    direction: np.ndarray
    irradiance: np.ndarray
    distance: np.ndarray


def light_radiance(intensity: ArrayLike, exposure: ArrayLike, color: ArrayLike) -> np.ndarray:
    """L = intensity * 2^exposure * color (nits), (..., 3)."""
    i = np.asarray(intensity, dtype=np.float64)
    e = np.asarray(exposure, dtype=np.float64)
    c = np.asarray(color, dtype=np.float64)
    if c.ndim == 0:
        c = np.full(3, float(c))
    return (i * np.exp2(e))[..., None] * c


def cone_irradiance(sin2_sigma: ArrayLike, cos_theta: ArrayLike) -> np.ndarray:
    """Irradiance per unit radiance from a uniform cone of directions of half-angle sigma whose
    axis makes angle theta with the receiver's normal, clipped by the receiver's horizon
    (sigma <= 90 deg): ``pi sin^2(sigma) cos(theta)`` when fully above, 0 when fully below,
    Snyder's closed form in between. Continuous, in [0, pi]."""
    s2 = np.clip(np.nan_to_num(np.asarray(sin2_sigma, dtype=np.float64)), 0.0, 1.0)
    c = np.clip(np.nan_to_num(np.asarray(cos_theta, dtype=np.float64)), -1.0, 1.0)
    s2, c = np.broadcast_arrays(s2, c)
    full = np.pi * s2 * np.maximum(c, 0.0)
    sin_t = np.sqrt(np.maximum(1.0 - c * c, 0.0))
    # cot(sigma); 0 for a half-space (sigma = 90 deg), where arctan2 still gives pi/2.
    x = np.sqrt(np.maximum(1.0 - s2, 0.0)) / np.sqrt(np.maximum(s2, 1e-300))
    with np.errstate(invalid="ignore", divide="ignore"):
        y = np.clip(-x * c / np.where(sin_t > 0.0, sin_t, 1.0), -1.0, 1.0)
    sin_ty = sin_t * np.sqrt(np.maximum(1.0 - y * y, 0.0))
    part = (c * np.arccos(y) - x * sin_ty) * s2 + np.arctan2(sin_ty, x)
    # Strict: at c^2 == s2 both forms agree, and c = s2 = 1 (a half-space seen head-on) would
    # otherwise reach arctan2(0, 0).
    straddles = c * c < s2
    return np.clip(np.where(straddles, part, full), 0.0, np.pi)


def sphere_irradiance(L: ArrayLike, radius: ArrayLike, distance: ArrayLike,
                      cos_theta: ArrayLike) -> np.ndarray:
    """Irradiance from a uniform sphere of radiance L, ``radius``, centre at ``distance`` whose
    direction makes angle theta with the receiver's normal. Horizon handled (cone form
    factor); distance clamped to >= radius (1 + SPHERE_EPS); an enclosed point (distance <
    radius) gets pi L. numpy broadcasting of L against the geometry arguments."""
    r = np.abs(np.asarray(radius, dtype=np.float64))
    d = np.asarray(distance, dtype=np.float64)
    inside = d < r
    d_c = np.maximum(d, r * (1.0 + SPHERE_EPS))
    with np.errstate(invalid="ignore", divide="ignore"):
        s2 = np.where(d_c > 0.0, (r / np.where(d_c > 0.0, d_c, 1.0)) ** 2, 0.0)
    factor = np.where(inside, np.pi, cone_irradiance(s2, cos_theta))
    return np.asarray(L, dtype=np.float64) * factor


def ellipsoid_semi_axes(radius: ArrayLike, light_to_world: ArrayLike) -> np.ndarray:
    """World-space semi-axes (3,) of a sphere of ``radius`` under ``light_to_world``."""
    m = np.asarray(light_to_world, dtype=np.float64)[:3, :3]
    return np.linalg.svd(m, compute_uv=False) * abs(float(radius))


def sphere_world_area(radius: ArrayLike, light_to_world: ArrayLike) -> float:
    """World-space surface area of the (possibly ellipsoidal) sphere light; exact for a sphere."""
    a, b, c = ellipsoid_semi_axes(radius, light_to_world)
    p = ELLIPSOID_P
    if np.isclose(a, c, rtol=1e-12, atol=0.0):
        return float(4.0 * np.pi * a * a)
    return float(4.0 * np.pi * (((a * b) ** p + (a * c) ** p + (b * c) ** p) / 3.0) ** (1.0 / p))


def _representative_direction(n: np.ndarray, l_c: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """The centre direction, raised (in the plane of n and l_c) to the middle of the visible
    elevations when the cone of half-angle sigma straddles the horizon."""
    beta = np.arcsin(np.clip(np.sum(n * l_c, axis=-1), -1.0, 1.0))
    beta_rep = np.minimum(np.maximum(beta, 0.5 * (beta + sigma)), 0.5 * np.pi)
    t0, _ = orthonormal_basis(n)
    t, _ = safe_normalize(l_c - n * np.sum(n * l_c, axis=-1)[..., None], t0)
    raised = n * np.sin(beta_rep)[..., None] + t * np.cos(beta_rep)[..., None]
    return np.where((beta >= sigma)[..., None], l_c, raised)


def _points_normals(points: ArrayLike, normals: ArrayLike, towards: np.ndarray):
    p = np.asarray(points, dtype=np.float64)
    n, _ = safe_normalize(np.broadcast_to(np.asarray(normals, dtype=np.float64),
                                          np.broadcast_shapes(p.shape, np.shape(normals))),
                          towards)
    return p, n


def distant_light(intensity: ArrayLike, exposure: ArrayLike, color: ArrayLike,
                  angle_deg: ArrayLike, normalize: bool, light_to_world: ArrayLike,
                  points: ArrayLike, normals: ArrayLike) -> LightSample:
    """A UsdLux DistantLight at ``points`` (..., 3) with ``normals`` (..., 3)."""
    m = np.asarray(light_to_world, dtype=np.float64)
    d, _ = safe_normalize(m[:3, 2], (0.0, 0.0, 1.0))
    p = np.asarray(points, dtype=np.float64)
    lead = np.broadcast_shapes(p.shape, np.shape(normals))[:-1]
    towards = np.broadcast_to(d, lead + (3,))
    _, n = _points_normals(p, normals, towards)
    cos_t = np.sum(n * towards, axis=-1)

    half = np.radians(np.clip(np.asarray(angle_deg, dtype=np.float64), 0.0, 360.0)) * 0.5
    s2 = np.sin(half) ** 2
    wide = half > 0.5 * np.pi
    # Beyond a hemisphere the cone's complement (half-angle pi - t around -d) is subtracted.
    factor = np.where(wide, np.pi - cone_irradiance(s2, -cos_t), cone_irradiance(s2, cos_t))
    factor = np.where(half > 0.0, factor, np.maximum(cos_t, 0.0))
    if normalize:
        size = np.where(half > 0.0, np.where(wide, np.pi * (2.0 - s2), np.pi * s2), 1.0)
        # Tiny positive angles: factor / size -> cos(theta), computed without 0/0.
        with np.errstate(invalid="ignore", divide="ignore"):
            factor = np.where(size > 1e-300, factor / np.where(size > 0.0, size, 1.0),
                              np.maximum(cos_t, 0.0))
    irr = light_radiance(intensity, exposure, color) * factor[..., None]
    direction = _representative_direction(n, towards, np.broadcast_to(half, cos_t.shape))
    return LightSample(direction=direction, irradiance=irr,
                       distance=np.full(cos_t.shape, np.inf))


def sphere_light(intensity: ArrayLike, exposure: ArrayLike, color: ArrayLike,
                 radius: ArrayLike, normalize: bool, treat_as_point: bool,
                 light_to_world: ArrayLike, points: ArrayLike,
                 normals: ArrayLike) -> LightSample:
    """A UsdLux SphereLight at ``points`` (..., 3) with ``normals`` (..., 3)."""
    m = np.asarray(light_to_world, dtype=np.float64)
    centre = m[:3, 3]
    area = sphere_world_area(radius, m)
    r = np.sqrt(area / (4.0 * np.pi))
    L0 = light_radiance(intensity, exposure, color)

    p = np.asarray(points, dtype=np.float64)
    w = centre - p
    # A non-finite point is unlit (and reports shadow distance 0), never NaN.
    dist = np.nan_to_num(np.sqrt(np.sum(w * w, axis=-1)), nan=np.inf, posinf=np.inf)
    lead = np.broadcast_shapes(p.shape, np.shape(normals))[:-1]
    n_raw = np.asarray(normals, dtype=np.float64)
    n_try, n_ok = safe_normalize(np.broadcast_to(n_raw, lead + (3,)), (0.0, 0.0, 1.0))
    l_c, _ = safe_normalize(np.broadcast_to(w, lead + (3,)), n_try)
    n = np.where(n_ok[..., None], n_try, l_c)
    dist = np.broadcast_to(dist, lead)
    cos_t = np.sum(n * l_c, axis=-1)

    if treat_as_point or r <= 0.0:
        # Radiant intensity of the sphere (L pi r^2); normalised it is L0 / 4 for any r.
        i_point = L0 / 4.0 if normalize else L0 * (np.pi * r * r)
        d_min = max(r, POINT_MIN_DISTANCE)
        e = i_point * (np.maximum(cos_t, 0.0) / np.maximum(dist, d_min) ** 2)[..., None]
        return LightSample(direction=l_c, irradiance=e,
                           distance=np.where(np.isfinite(dist), dist, 0.0))

    L = L0 / area if normalize else L0
    factor = sphere_irradiance(1.0, r, dist, cos_t)
    inside = dist < r
    d_c = np.maximum(dist, r * (1.0 + SPHERE_EPS))
    sigma = np.arcsin(np.clip(r / d_c, 0.0, 1.0))
    direction = np.where(inside[..., None], n, _representative_direction(n, l_c, sigma))
    return LightSample(direction=direction, irradiance=L * factor[..., None],
                       distance=np.where(np.isfinite(dist), np.maximum(dist - r, 0.0), 0.0))


def sphere_light_power(intensity: ArrayLike, exposure: ArrayLike, color: ArrayLike,
                       radius: ArrayLike, normalize: bool, light_to_world: ArrayLike) -> np.ndarray:
    """Emitted power (flux, 'watts' of the nit scale) of a sphere light, (3,): pi L A."""
    area = sphere_world_area(radius, light_to_world)
    L0 = light_radiance(intensity, exposure, color)
    return np.pi * (L0 if normalize else L0 * area)


# ---------------------------------------------------------------------------------------------
# Rect lights: the exact irradiance of a polygon (Lambert's form factor), horizon-clipped


def clip_polygon_to_hemisphere(verts: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman clip of a polygon (K,3), relative to the shading point, against
    the plane n.x >= 0. Returns (M,3), M possibly 0."""
    out = []
    k = len(verts)
    for i in range(k):
        a, b = verts[i], verts[(i + 1) % k]
        da, db = float(np.dot(n, a)), float(np.dot(n, b))
        if da >= 0.0:
            out.append(a)
        if (da >= 0.0) != (db >= 0.0):
            t = da / (da - db)
            out.append(a + t * (b - a))
    return np.asarray(out, dtype=np.float64).reshape(-1, 3)


def polygon_form_factor(verts: np.ndarray, n: np.ndarray) -> float:
    """pi times the form factor of a polygon seen from the origin, for a receiver with normal
    n (Lambert): E / L = 1/2 sum_i acos(u_i . u_{i+1}) n . normalize(u_i x u_{i+1}), u the unit
    vectors to the vertices, counter-clockwise as seen from the receiver... either winding:
    the absolute value is taken."""
    m = len(verts)
    if m < 3:
        return 0.0
    u = verts / np.maximum(np.linalg.norm(verts, axis=1, keepdims=True), 1e-30)
    total = 0.0
    for i in range(m):
        a, b = u[i], u[(i + 1) % m]
        c = np.cross(a, b)
        s = np.linalg.norm(c)
        if s < 1e-15:
            continue
        theta = np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))
        total += theta * float(np.dot(n, c / s))
    return abs(0.5 * total)


def rect_light_irradiance(L: float, centre: ArrayLike, half_u: ArrayLike, half_v: ArrayLike,
                          emit_dir: ArrayLike, point: ArrayLike, normal: ArrayLike) -> float:
    """Irradiance from a one-sided rectangle (UsdLux RectLight: emits along ``emit_dir``, its
    -Z) of radiance L at a point with normal ``normal``; 0 behind the light."""
    c = np.asarray(centre, float) - np.asarray(point, float)
    u, v = np.asarray(half_u, float), np.asarray(half_v, float)
    if np.dot(np.asarray(emit_dir, float), -c) <= 0.0:       # the point is behind the light
        return 0.0
    verts = np.array([c - u - v, c + u - v, c + u + v, c - u + v])
    n = np.asarray(normal, float)
    n = n / max(np.linalg.norm(n), 1e-30)
    return L * polygon_form_factor(clip_polygon_to_hemisphere(verts, n), n)


DISK_SIDES = 16


def disk_light_irradiance(L: float, centre: ArrayLike, radius_u: ArrayLike, radius_v: ArrayLike,
                          emit_dir: ArrayLike, point: ArrayLike, normal: ArrayLike) -> float:
    """Irradiance from a one-sided disc (UsdLux DiskLight) as the regular 16-gon of equal area,
    horizon-clipped (within about 0.3% of the disc; see disk_on_axis_irradiance)."""
    c = np.asarray(centre, float) - np.asarray(point, float)
    if np.dot(np.asarray(emit_dir, float), -c) <= 0.0:
        return 0.0
    k = np.sqrt(2.0 * np.pi / (DISK_SIDES * np.sin(2.0 * np.pi / DISK_SIDES)))
    a = 2.0 * np.pi * np.arange(DISK_SIDES) / DISK_SIDES
    verts = (c + np.outer(np.cos(a), np.asarray(radius_u, float) * k)
             + np.outer(np.sin(a), np.asarray(radius_v, float) * k))
    n = np.asarray(normal, float)
    n = n / max(np.linalg.norm(n), 1e-30)
    return L * polygon_form_factor(clip_polygon_to_hemisphere(verts, n), n)


def disk_on_axis_irradiance(L: float, radius: float, distance: float) -> float:
    """The exact irradiance on the axis of a disc facing the receiver: pi L r^2 / (r^2 + d^2)."""
    return float(np.pi * L * radius * radius / (radius * radius + distance * distance))


def cylinder_light_irradiance(L: float, centre: ArrayLike, half_axis: ArrayLike,
                              radius: float, point: ArrayLike, normal: ArrayLike) -> float:
    """Irradiance from a CylinderLight's side as its silhouette from ``point``: the rectangle
    through the axis, length x diameter, facing the point (the GLSL's model); pi L inside."""
    c = np.asarray(centre, float) - np.asarray(point, float)
    axis = np.asarray(half_axis, float)
    a = axis / max(np.linalg.norm(axis), 1e-30)
    w = c - a * np.dot(a, c)
    if np.linalg.norm(w) <= radius:
        return float(np.pi * L)
    side = np.cross(a, w)
    side = side / max(np.linalg.norm(side), 1e-30) * radius
    verts = np.array([c - axis - side, c + axis - side, c + axis + side, c - axis + side])
    n = np.asarray(normal, float)
    n = n / max(np.linalg.norm(n), 1e-30)
    return L * polygon_form_factor(clip_polygon_to_hemisphere(verts, n), n)


# ---------------------------------------------------------------------------------------------
# ShapingAPI IES profiles (materials/ies.py parses the file)
#
# UsdLux (ShapingAPI doc, as hdEmbree): the emission direction in the light's local space
# gives theta_light, measured here from the light's -Z (the emission axis the cone and focus
# use, and the nadir of a type C profile) and phi counter-clockwise from its +X towards +Y;
# ``angleScale`` maps theta_light to the profile's theta (> 0: theta / s, about the nadir;
# < 0: (theta - pi) / -s + pi, about the zenith; 0: unchanged), clamped to [0, pi]; the
# candela value scales the radiance, divided by the profile's mean intensity over its
# (hemi)sphere with ``normalize`` (IESProfile.mean_intensity: a uniform profile gives 1).
# Without normalize the raw candela value is the factor, as the UsdLux formula writes it.
# One twin for every light that carries the profile (sphere, rect, disk, cylinder): the
# direction is the one from the light's origin to the shading point. For area lights that is
# the approximation Karma's and RenderMan's previews make (the profile is not integrated over
# the emitter): exact in the far field, and the factor scales the light's whole radiance.

IES_THETA_SAMPLES = 128      # the GL table: columns over theta in [0, pi], poles included
IES_PHI_SAMPLES = 32         # rows per light over phi in [0, 2 pi), periodic


def ies_angle(theta: ArrayLike, angle_scale: float) -> np.ndarray:
    """UsdLux ``shaping:ies:angleScale``: theta_light -> theta_ies, clamped to [0, pi]."""
    t = np.asarray(theta, dtype=np.float64)
    s = float(angle_scale)
    if s > 0.0:
        t = t / s
    elif s < 0.0:
        t = (t - np.pi) / -s + np.pi
    return np.clip(t, 0.0, np.pi)


def ies_light_angles(light_to_world: ArrayLike, points: ArrayLike
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(theta, phi) of the emission direction from the light's origin towards ``points`` in
    the light's frame (scale removed): theta from -Z, phi from +X towards +Y."""
    m = np.asarray(light_to_world, dtype=np.float64)
    axes = m[:3, :3] / np.maximum(np.linalg.norm(m[:3, :3], axis=0), 1e-30)
    d = np.asarray(points, dtype=np.float64) - m[:3, 3]
    local = np.einsum("ij,...i->...j", axes, d)      # (dot with X, Y, Z)
    dn, _ = safe_normalize(local, (0.0, 0.0, -1.0))
    theta = np.arccos(np.clip(-dn[..., 2], -1.0, 1.0))
    phi = np.mod(np.arctan2(dn[..., 1], dn[..., 0]), 2.0 * np.pi)
    return theta, phi


def ies_factor(profile, light_to_world: ArrayLike, points: ArrayLike,
               angle_scale: float = 0.0, normalize: bool = False) -> np.ndarray:
    """The radiance scale of an IES-shaped light (sphere, rect, disk or cylinder) towards
    ``points`` (...,): the profile's candela value in the direction from the light's origin
    (materials/ies.py, bilinear in the file's samples)."""
    theta, phi = ies_light_angles(light_to_world, points)
    value = profile.candela_at(ies_angle(theta, angle_scale), phi)
    if normalize:
        mean = profile.mean_intensity()
        value = value / mean if mean > 0 else value * 0.0
    return value


def ies_table(profile, normalize: bool) -> np.ndarray:
    """The profile as the GL shader samples it: (IES_PHI_SAMPLES, IES_THETA_SAMPLES),
    normalisation folded in."""
    t = profile.table(IES_THETA_SAMPLES, IES_PHI_SAMPLES)
    if normalize:
        mean = profile.mean_intensity()
        t = t / mean if mean > 0 else t * 0.0
    return t


def ies_table_lookup(table: np.ndarray, theta: ArrayLike, phi: ArrayLike) -> np.ndarray:
    """Bilinear lookup in an ``ies_table`` exactly as shaders/lights.glsl ``ies_lookup``:
    theta on the column nodes (poles included), phi periodic over the rows."""
    n_phi, n_theta = table.shape
    u = np.clip(np.asarray(theta, np.float64) / np.pi, 0.0, 1.0) * (n_theta - 1)
    v = np.mod(np.asarray(phi, np.float64), 2.0 * np.pi) / (2.0 * np.pi) * n_phi
    j0 = np.minimum(np.floor(u).astype(np.int64), n_theta - 2)
    fu = u - j0
    i0 = np.floor(v).astype(np.int64) % n_phi
    fv = v - np.floor(v)
    i1 = (i0 + 1) % n_phi
    a = table[i0, j0] * (1 - fu) + table[i0, j0 + 1] * fu
    b = table[i1, j0] * (1 - fu) + table[i1, j0 + 1] * fu
    return a * (1 - fv) + b * fv


def ies_factor_table(table: np.ndarray, light_to_world: ArrayLike, points: ArrayLike,
                     angle_scale: float = 0.0) -> np.ndarray:
    """``ies_factor`` through the resampled GL table (the GL-vs-numpy twin)."""
    theta, phi = ies_light_angles(light_to_world, points)
    return ies_table_lookup(table, ies_angle(theta, angle_scale), phi)


# ------------------------------------------------------------------ ShadowAPI
def shadow_distance_weight(delta: ArrayLike, distance: float, falloff: float,
                           falloff_gamma: float = 1.0) -> np.ndarray:
    """How much of a shadow survives the ShadowAPI distance limit, for an occluder ``delta``
    away from the receiver (along the ray towards the light). UsdLux: ``shadow:distance``
    is the largest occluder-receiver distance that still casts (<= 0: no limit);
    ``shadow:falloff`` is a zone inside it that fades from full shadow at ``distance -
    falloff`` to none at ``distance`` (<= 0: a hard cut; never wider than the distance);
    ``shadow:falloffGamma`` is the exponent of the fade over the linear position in the zone:
    ``w = ((distance - delta) / falloff) ^ gamma``. twin: shaders/shadows.glsl."""
    d = np.asarray(delta, np.float64)
    if distance <= 0.0:
        return np.ones_like(d)
    f = min(falloff, distance)
    if f <= 0.0:
        return np.where(d > distance, 0.0, 1.0)
    x = np.clip((distance - d) / f, 0.0, 1.0)
    return np.where(d > distance, 0.0, x ** max(float(falloff_gamma), 1e-6))


def shadow_transmission(visibility: ArrayLike, weight: ArrayLike, color: ArrayLike
                        ) -> np.ndarray:
    """The factor a shadow-mapped light's contribution is multiplied by: ``shadow:color``
    where shadowed, 1 where lit, ``visibility`` the unoccluded fraction of the light (1 lit)
    and ``weight`` the distance weight above."""
    amount = (1.0 - np.asarray(visibility, np.float64)) * np.asarray(weight, np.float64)
    c = np.asarray(color, np.float64)
    return 1.0 + (c - 1.0) * np.asarray(amount)[..., None]


# ---------------------------------------------------------------------------------------------
# RectLight texture:file
#
# The schema: in the light's default position the texture's min st (0, 0) is at the light's
# (+X, +Y) corner and (1, 1) at (-X, -Y). hdfx's GL model (shaders/lights.glsl eval_rect):
# the diffuse irradiance is the texture's mean times the rect's exact form factor (exact when
# every texel subtends the same projected solid angle, i.e. for a receiver far from the light;
# the radiance-weighted form factor otherwise), the specular lobe takes the texel at the
# representative point.


def rect_texture_st(centre: ArrayLike, half_u: ArrayLike, half_v: ArrayLike,
                    point_on_light: ArrayLike) -> np.ndarray:
    """st of a point on the rect light (world), per the schema's orientation."""
    d = np.asarray(point_on_light, float) - np.asarray(centre, float)
    u, v = np.asarray(half_u, float), np.asarray(half_v, float)
    su = np.clip(d @ u / max(float(u @ u), 1e-30), -1.0, 1.0)
    sv = np.clip(d @ v / max(float(v @ v), 1e-30), -1.0, 1.0)
    return np.stack([0.5 - 0.5 * su, 0.5 - 0.5 * sv], axis=-1)


def rect_texture_texel(pixels: np.ndarray, st: ArrayLike) -> np.ndarray:
    """The texel of (H, W, C) ``pixels`` (row 0 at t = 0) at ``st``: nearest texel."""
    h, w = pixels.shape[:2]
    st = np.asarray(st, float)
    col = np.clip((st[..., 0] * w).astype(int), 0, w - 1)
    row = np.clip((st[..., 1] * h).astype(int), 0, h - 1)
    return pixels[row, col]


def textured_rect_light_irradiance(L: ArrayLike, pixels: np.ndarray, centre: ArrayLike,
                                   half_u: ArrayLike, half_v: ArrayLike, emit_dir: ArrayLike,
                                   point: ArrayLike, normal: ArrayLike) -> np.ndarray:
    """The diffuse irradiance (rgb) of a textured RectLight: L x the texture's mean x the
    rect's form factor (rect_light_irradiance with unit radiance)."""
    mean = np.asarray(pixels, float)[..., :3].reshape(-1, 3).mean(axis=0)
    ff = rect_light_irradiance(1.0, centre, half_u, half_v, emit_dir, point, normal)
    return np.asarray(L, float) * mean * ff
