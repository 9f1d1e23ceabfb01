"""The numpy UsdLux light models (hdfx.materials.lights): units, normalize, the sphere form
factor with horizon handling against brute-force integration, and the near-surface guards.
Pure numpy, no GL."""
from __future__ import annotations

import numpy as np
import pytest

from hdfx.materials import lights
from hdfx.materials.lights import distant_light, sphere_light

WHITE = (1.0, 1.0, 1.0)
UP = np.array([0.0, 0.0, 1.0])


def translate(t) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = t
    return m


def scale(s) -> np.ndarray:
    return np.diag([*np.broadcast_to(np.asarray(s, dtype=np.float64), (3,)), 1.0])


def rot_x(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    m = np.eye(4)
    m[1:3, 1:3] = [[c, -s], [s, c]]
    return m


def rot_z(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    m = np.eye(4)
    m[0:2, 0:2] = [[c, -s], [s, c]]
    return m


def tilted_normals(theta_deg) -> np.ndarray:
    t = np.radians(np.asarray(theta_deg, dtype=np.float64))
    return np.stack([np.sin(t), np.zeros_like(t), np.cos(t)], axis=-1)


def brute_cone(axis: np.ndarray, sigma: float, normal: np.ndarray, n: int = 200) -> float:
    """integral over the cone of half-angle sigma around ``axis`` of max(n.w, 0) dw."""
    a = (np.arange(n) + 0.5) / n * sigma
    p = (np.arange(2 * n) + 0.5) / (2 * n) * 2 * np.pi
    A, P = np.meshgrid(a, p, indexing="ij")
    t1 = np.cross(axis, [0.0, 1.0, 0.0] if abs(axis[1]) < 0.9 else [1.0, 0.0, 0.0])
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(axis, t1)
    w = (np.cos(A)[..., None] * axis
         + np.sin(A)[..., None] * (np.cos(P)[..., None] * t1 + np.sin(P)[..., None] * t2))
    integrand = np.maximum(w @ normal, 0.0) * np.sin(A)
    return float(np.sum(integrand) * (sigma / n) * (2 * np.pi / (2 * n)))


# ---------------------------------------------------------------------------------------------
# DistantLight


def test_distant_light_cosine_law_on_a_tilted_plane():
    theta = np.linspace(0.0, 85.0, 18)
    colour = (1.0, 0.5, 0.25)
    for angle in (0.0, 0.53, 2.0):
        s = distant_light(1000.0, 0.0, colour, angle, True, np.eye(4), np.zeros((18, 3)),
                          tilted_normals(theta))
        expected = 1000.0 * np.cos(np.radians(theta))[:, None] * np.array(colour)
        np.testing.assert_allclose(s.irradiance, expected, rtol=1e-9, err_msg=str(angle))
        np.testing.assert_allclose(s.direction, np.broadcast_to(UP, (18, 3)), atol=1e-15)
        assert np.all(np.isinf(s.distance))
    # Facing away: nothing.
    away = distant_light(1000.0, 0.0, WHITE, 0.53, True, np.eye(4), np.zeros(3), -UP)
    assert np.all(away.irradiance == 0.0)


def test_distant_light_shines_along_its_minus_z():
    m = rot_z(30.0) @ rot_x(60.0) @ scale((2.0, 0.5, 3.0))     # scale must not matter
    expected = (m[:3, 2] / np.linalg.norm(m[:3, 2]))
    s = distant_light(10.0, 0.0, WHITE, 0.0, True, m, np.zeros(3), expected)
    np.testing.assert_allclose(s.direction, expected, atol=1e-15)
    np.testing.assert_allclose(s.irradiance, 10.0, rtol=1e-12)


@pytest.mark.parametrize("angle", [1e-6, 0.01, 0.53, 5.0, 45.0, 120.0, 179.9, 180.0])
def test_normalized_distant_light_intensity_is_lux(angle):
    s = distant_light(50000.0, 0.0, WHITE, angle, True, np.eye(4), np.zeros(3), UP)
    np.testing.assert_allclose(s.irradiance, 50000.0, rtol=1e-9)


def test_unnormalized_distant_light_units():
    # Default sun: intensity 50000 nits over a 0.53 deg disc -> 3.36 on a facing surface.
    s = distant_light(50000.0, 0.0, WHITE, 0.53, False, np.eye(4), np.zeros(3), UP)
    expected = 50000.0 * np.pi * np.sin(np.radians(0.53 / 2)) ** 2
    np.testing.assert_allclose(s.irradiance, expected, rtol=1e-12)
    assert abs(expected - 3.36) < 5e-3
    # Angle 0 is a delta light: normal irradiance L, normalize or not.
    for normalize in (False, True):
        s0 = distant_light(7.0, 0.0, WHITE, 0.0, normalize, np.eye(4), np.zeros(3), UP)
        np.testing.assert_allclose(s0.irradiance, 7.0)
    # Beyond a hemisphere of directions a facing surface sees pi L; normalised it follows the
    # USD sizeFactor pi (2 - sin^2), so it is continuous through 180 deg.
    wide = distant_light(1.0, 0.0, WHITE, 270.0, False, np.eye(4), np.zeros(3), UP)
    np.testing.assert_allclose(wide.irradiance, np.pi, rtol=1e-12)
    near = [distant_light(1.0, 0.0, WHITE, a, True, np.eye(4), np.zeros(3), tilted_normals(40.0))
            .irradiance[0] for a in (179.999, 180.001)]
    np.testing.assert_allclose(near[0], near[1], rtol=1e-4)


def test_distant_light_straddling_the_horizon_matches_brute_force():
    angle = 20.0
    sigma = np.radians(angle / 2)
    elev = np.linspace(-15.0, 30.0, 91)
    normals = tilted_normals(90.0 - elev)      # the light (+Z) sits at elevation `elev`
    s = distant_light(1.0, 0.0, WHITE, angle, False, np.eye(4), np.zeros((91, 3)), normals)
    brute = np.array([brute_cone(UP, sigma, n) for n in normals])
    peak = np.pi * np.sin(sigma) ** 2
    np.testing.assert_allclose(s.irradiance[:, 0], brute, atol=2e-4 * peak)
    lit = s.irradiance[:, 0] > 0.0
    assert np.all(np.sum(s.direction[lit] * normals[lit], axis=-1) > 0.0)
    assert np.all(s.irradiance[elev <= -10.0] == 0.0)


# ---------------------------------------------------------------------------------------------
# SphereLight: the form factor


def _sphere_setup(elev_deg, distance, centre=(0.3, -2.0, 5.0)):
    """Points at ``distance`` from the centre, normal +Z, the centre at elevation elev_deg."""
    b = np.radians(np.asarray(elev_deg, dtype=np.float64))
    l_c = np.stack([np.cos(b), np.zeros_like(b), np.sin(b)], axis=-1)
    points = np.asarray(centre) - distance * l_c
    return translate(centre), points, np.broadcast_to(UP, points.shape), l_c


@pytest.mark.parametrize("ratio", [1.02, 1.5, 2.5, 10.0])
def test_sphere_irradiance_matches_brute_force_over_an_elevation_sweep(ratio):
    radius = 0.8
    dist = ratio * radius
    sigma = np.arcsin(1.0 / ratio)
    elev = np.linspace(-np.degrees(sigma) - 5.0, 90.0, 60)
    m, pts, nrm, l_c = _sphere_setup(elev, dist)
    s = sphere_light(1.0, 0.0, WHITE, radius, False, False, m, pts, nrm)
    e = s.irradiance[:, 0]
    brute = np.array([brute_cone(a, sigma, UP) for a in l_c])
    peak = np.pi * np.sin(sigma) ** 2
    # Within 1 % everywhere it matters, and never off by more than 1 % of the peak.
    assert np.all(np.abs(e - brute) <= 0.01 * peak)
    big = brute > 0.01 * peak
    np.testing.assert_allclose(e[big], brute[big], rtol=0.01)
    assert np.all(e[elev < -np.degrees(sigma)] == 0.0)      # fully below the horizon
    assert np.all(e <= np.pi)


def test_sphere_irradiance_is_continuous_through_the_horizon():
    radius, dist = 1.0, 1.7
    sigma = np.arcsin(radius / dist)
    elev = np.arange(-40.0, 90.0, 0.05)
    m, pts, nrm, _ = _sphere_setup(elev, dist)
    e = sphere_light(1.0, 0.0, WHITE, radius, False, False, m, pts, nrm).irradiance[:, 0]
    # |dE/d(elevation)| <= L * solid angle of the sphere, so a step of 0.05 deg is bounded.
    omega = 2 * np.pi * (1 - np.cos(sigma))
    assert np.max(np.abs(np.diff(e))) <= omega * np.radians(0.05) * 1.001
    assert e[0] == 0.0 and e[-1] > 0.9 * np.pi * np.sin(sigma) ** 2


def test_sphere_direction_is_centre_or_raised_above_the_horizon():
    m, pts, nrm, l_c = _sphere_setup(np.linspace(-20.0, 80.0, 41), 2.0)
    s = sphere_light(1.0, 0.0, WHITE, 1.0, False, False, m, pts, nrm)
    lit = s.irradiance[:, 0] > 0.0
    assert np.all(s.direction[lit, 2] > 0.0)
    high = np.degrees(np.arcsin(l_c[:, 2])) >= 30.0 + 1e-9       # sigma = 30 deg
    np.testing.assert_allclose(s.direction[high], l_c[high], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(s.direction, axis=-1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(s.distance, 1.0, rtol=1e-12)      # to the surface


def test_sphere_far_field_is_the_point_light():
    r = 0.1
    m, pts, nrm, _ = _sphere_setup(np.array([90.0, 40.0]), 1000.0 * r)
    area = sphere_light(3.0, 0.0, WHITE, r, False, False, m, pts, nrm).irradiance
    point = sphere_light(3.0, 0.0, WHITE, r, False, True, m, pts, nrm).irradiance
    np.testing.assert_allclose(area, point, rtol=1e-6)


# ---------------------------------------------------------------------------------------------
# SphereLight: touching, intersecting, enclosing, near a surface


def test_point_inside_the_sphere_receives_pi_L():
    L = 2.5
    centre = np.array([1.0, 2.0, 3.0])
    rng = np.random.default_rng(5)
    offsets = rng.normal(size=(50, 3))
    offsets *= (rng.uniform(0.0, 0.999, 50) / np.linalg.norm(offsets, axis=-1))[:, None]
    normals = rng.normal(size=(50, 3))                   # any orientation, facing away too
    s = sphere_light(L, 0.0, WHITE, 1.0, False, False, translate(centre), centre + offsets,
                     normals)
    np.testing.assert_allclose(s.irradiance, np.pi * L, rtol=1e-15)
    np.testing.assert_allclose(s.direction, normals / np.linalg.norm(normals, axis=-1)[:, None])
    at_centre = sphere_light(L, 0.0, WHITE, 1.0, False, False, translate(centre), centre, UP)
    np.testing.assert_allclose(at_centre.irradiance, np.pi * L)


def test_touching_and_intersecting_are_continuous_and_bounded():
    L = 1.0
    heights = np.concatenate([np.linspace(0.5, 0.999999, 50), [1.0],
                              1.0 + np.geomspace(1e-12, 1e-2, 50)])
    pts = np.stack([np.zeros_like(heights), np.zeros_like(heights), -heights], axis=-1)
    s = sphere_light(L, 0.0, WHITE, 1.0, False, False, np.eye(4), pts, UP)
    e = s.irradiance[:, 0]
    assert np.all(np.isfinite(e)) and np.all(e <= np.pi * L)
    # Facing the light from just outside: pi L sin^2 -> pi L, joining the inside value.
    np.testing.assert_allclose(e[50:55], np.pi * L, rtol=3e-4)
    np.testing.assert_allclose(e[-1], np.pi / 1.01 ** 2, rtol=1e-12)


def test_one_micro_unit_above_a_plane_is_bounded():
    L = 1.0
    gap = 1e-6
    # Sphere of radius 1 whose surface is 1e-6 above the shading point.
    s = sphere_light(L, 0.0, WHITE, 1.0, False, False, translate((0, 0, 1 + gap)), np.zeros(3),
                     UP)
    assert np.all(np.isfinite(s.irradiance)) and np.all(s.irradiance <= np.pi * L)
    assert s.irradiance[0] > 0.999 * np.pi * L
    # treatAsPoint at 1e-6: never more than the sphere itself could give.
    p = sphere_light(L, 0.0, WHITE, 0.5, False, True, translate((0, 0, gap)), np.zeros(3), UP)
    np.testing.assert_allclose(p.irradiance, np.pi * L)
    # A radius-0 normalised point light: the 1/d^2 bound.
    z = sphere_light(4.0, 0.0, WHITE, 0.0, True, True, translate((0, 0, gap)), np.zeros(3), UP)
    np.testing.assert_allclose(z.irradiance, 1.0 / lights.POINT_MIN_DISTANCE ** 2)
    assert np.all(np.isfinite(z.irradiance))


def test_zero_radius_sphere():
    # Not normalised: no area, no light. Normalised: the point light of power pi * intensity.
    off = sphere_light(5.0, 0.0, WHITE, 0.0, False, False, np.eye(4), np.array([0, 0, -2.0]), UP)
    assert np.all(off.irradiance == 0.0)
    on = sphere_light(5.0, 0.0, WHITE, 0.0, True, False, np.eye(4), np.array([0, 0, -2.0]), UP)
    np.testing.assert_allclose(on.irradiance, 5.0 / 4.0 / 4.0)


# ---------------------------------------------------------------------------------------------
# Power, normalize, exposure


def plane_flux(intensity, radius, normalize, treat_as_point, m) -> float:
    """Flux through the infinite plane 3 semi-axes below the light, facing it (numerically).

    rho = h tan(psi) makes the integrand ~ sin(psi): smooth, so a midpoint rule is enough."""
    h = 3.0 * max(lights.ellipsoid_semi_axes(radius, m).max(), 1e-3)
    centre = m[:3, 3]
    psi = (np.arange(20000) + 0.5) / 20000 * (np.pi / 2)
    rho = h * np.tan(psi)
    pts = centre + np.stack([rho, np.zeros_like(rho), np.full_like(rho, -h)], axis=-1)
    e = sphere_light(intensity, 0.0, WHITE, radius, normalize, treat_as_point, m, pts,
                     UP).irradiance[:, 0]
    d_area = 2 * np.pi * rho * h / np.cos(psi) ** 2 * (np.pi / 2 / 20000)
    return float(np.sum(e * d_area))


TRANSFORMS = {
    "identity": np.eye(4),
    "uniform x3": translate((1, 2, 3)) @ scale(3.0),
    "non-uniform": translate((0, 0, 1)) @ rot_x(30.0) @ scale((2.0, 1.0, 0.5)),
    "scale then rotate": translate((0, 0, 1)) @ scale((2.0, 1.0, 0.5)) @ rot_z(40.0),
}


@pytest.mark.parametrize("xf", TRANSFORMS)
def test_normalized_sphere_power_is_invariant_to_radius_and_scale(xf):
    m = TRANSFORMS[xf]
    for radius in (0.25, 1.0, 4.0):
        for point in (False, True):
            flux = plane_flux(10.0, radius, True, point, m)
            # Half of all emitted power crosses an infinite plane beside the light; normalised
            # power is pi * intensity.
            np.testing.assert_allclose(2 * flux, np.pi * 10.0, rtol=1e-3,
                                       err_msg=str((xf, radius, point)))


@pytest.mark.parametrize("xf", TRANSFORMS)
def test_unnormalized_sphere_power_grows_with_area(xf):
    m = TRANSFORMS[xf]
    fluxes = []
    for radius in (0.25, 1.0, 4.0):
        area = lights.sphere_world_area(radius, m)
        flux = plane_flux(10.0, radius, False, False, m)
        np.testing.assert_allclose(2 * flux, np.pi * 10.0 * area, rtol=1e-3)
        np.testing.assert_allclose(
            2 * flux, lights.sphere_light_power(10.0, 0.0, WHITE, radius, False, m)[0],
            rtol=1e-3)
        fluxes.append(flux)
    np.testing.assert_allclose(np.array(fluxes[1:]) / fluxes[:-1], 16.0, rtol=1e-3)


def test_world_area_uses_the_transform_scale():
    np.testing.assert_allclose(lights.sphere_world_area(0.5, scale(3.0)), 4 * np.pi * 1.5 ** 2,
                               rtol=1e-14)
    # Ellipsoid: Knud Thomsen's approximation against a numerical surface integral.
    a, b, c = 2.0, 1.0, 0.5
    u = (np.arange(1000) + 0.5) / 1000 * np.pi
    v = (np.arange(2000) + 0.5) / 2000 * 2 * np.pi
    U, V = np.meshgrid(u, v, indexing="ij")
    # |dP/du x dP/dv| for P = (a sin u cos v, b sin u sin v, c cos u).
    cross = np.stack([b * c * np.sin(U) ** 2 * np.cos(V), a * c * np.sin(U) ** 2 * np.sin(V),
                      a * b * np.sin(U) * np.cos(U)], axis=-1)
    exact = np.sum(np.linalg.norm(cross, axis=-1)) * (np.pi / 1000) * (2 * np.pi / 2000)
    approx = lights.sphere_world_area(1.0, scale((a, b, c)))
    np.testing.assert_allclose(approx, exact, rtol=0.015)
    # The semi-axes are the singular values, whatever the order of rotation and scale.
    np.testing.assert_allclose(lights.sphere_world_area(1.0, scale((a, b, c)) @ rot_z(33.0)),
                               approx, rtol=1e-12)
    np.testing.assert_allclose(lights.sphere_world_area(1.0, rot_x(71.0) @ scale((a, b, c))),
                               approx, rtol=1e-12)


def test_exposure_plus_one_doubles():
    pts = np.array([[0.0, 0.0, -3.0], [1.0, 0.0, -0.5]])
    nrm = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    for f in (lambda e: distant_light(3.0, e, WHITE, 0.53, False, rot_x(20), pts, nrm),
              lambda e: sphere_light(3.0, e, WHITE, 0.7, False, False, np.eye(4), pts, nrm),
              lambda e: sphere_light(3.0, e, WHITE, 0.7, True, True, np.eye(4), pts, nrm)):
        np.testing.assert_allclose(f(1.0).irradiance, 2.0 * f(0.0).irradiance, rtol=1e-15)
        np.testing.assert_allclose(f(-2.5).irradiance, 2.0 ** -2.5 * f(0.0).irradiance,
                                   rtol=1e-15)


def test_light_radiance_units():
    np.testing.assert_allclose(lights.light_radiance(1.0, 0.0, WHITE), 1.0)   # 1 nit -> pixel 1
    np.testing.assert_allclose(lights.light_radiance(2.0, 3.0, (0.5, 1.0, 0.0)), [8, 16, 0])


def test_broken_inputs_stay_finite():
    pts = np.array([[0.0, 0.0, -2.0], [np.nan, 0.0, 0.0], [0.0, 0.0, 0.0]])
    nrm = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [np.nan, np.nan, np.nan]])
    for s in (sphere_light(1.0, 0.0, WHITE, 1.0, False, False, np.eye(4), pts, nrm),
              sphere_light(1.0, 0.0, WHITE, 1.0, True, True, np.eye(4), pts, nrm),
              distant_light(1.0, 0.0, WHITE, 0.53, True, np.eye(4), pts, nrm)):
        assert np.all(np.isfinite(s.irradiance)) and np.all(s.irradiance >= 0.0)
        assert np.all(np.isfinite(s.direction))
        assert not np.any(np.isnan(s.distance))
    # An invalid normal faces the light.
    s = sphere_light(1.0, 0.0, WHITE, 1.0, False, False, np.eye(4), pts[0], nrm[0])
    np.testing.assert_allclose(s.irradiance, np.pi * 0.25, rtol=1e-12)
