"""materials/environment.py without GL: lookups of every texture format and pole axis against an
analytic environment (the images built here from the formats' definitions), importance
sampling (pdf integrates to 1, sample matches pdf, unbiased estimates), SH irradiance and
the prefiltered mip chain against brute-force integrals written here, a 1e5 sun, the seam and
poles, the content cache, and the split-sum energy compensation."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hdfx.materials import environment as E

RNG = np.random.default_rng(7)


# -------------------------------------------------------------------- an analytic environment
def sky(d: np.ndarray) -> np.ndarray:
    """Smooth rgb radiance of map-frame directions: a vertical gradient plus soft lobes that
    mark +X (red), +Y (green) and +Z (blue), so a wrong axis or mirror shows."""
    d = np.asarray(d, float)
    base = 0.3 + 0.2 * d[..., 1:2]
    lobes = np.stack([np.exp(4.0 * (d[..., 0] - 1.0)), np.exp(4.0 * (d[..., 1] - 1.0)),
                      np.exp(4.0 * (d[..., 2] - 1.0))], axis=-1)
    return base + lobes


def ll_dirs(w: int, h: int) -> np.ndarray:
    """The OpenEXR lat-long convention, written from the UsdLux docs: row 0 at the bottom
    (latitude -pi/2), longitude +pi at the left edge; lon 0 -> +Z, lon pi/2 -> +X."""
    lon = math.pi * (1.0 - 2.0 * (np.arange(w) + 0.5) / w)
    lat = math.pi * ((np.arange(h) + 0.5) / h - 0.5)
    lo, la = np.meshgrid(lon, lat)
    return np.stack([np.cos(la) * np.sin(lo), np.sin(la), np.cos(la) * np.cos(lo)], -1)


def ll_solid_angle(w: int, h: int) -> np.ndarray:
    edges = np.sin(math.pi * (np.arange(h + 1) / h - 0.5))
    return np.repeat(((2 * math.pi / w) * np.diff(edges))[:, None], w, axis=1)


def square_ab(n: int) -> tuple[np.ndarray, np.ndarray]:
    c = (np.arange(n) + 0.5) / n * 2.0 - 1.0
    return np.meshgrid(c, c)          # a right, b up (row 0 at the bottom)


def ball_image(n: int) -> np.ndarray:
    a, b = square_ab(n)
    r2 = np.minimum(a * a + b * b, 1.0)
    nz = np.sqrt(1.0 - r2)
    d = np.stack([2 * nz * a, 2 * nz * b, 2 * nz * nz - 1], -1)     # reflect (0,0,-1) about N
    return sky(d)


def angular_image(n: int) -> np.ndarray:
    a, b = square_ab(n)
    r = np.minimum(np.sqrt(a * a + b * b), 1.0)
    phi = math.pi * r
    k = np.where(r > 1e-9, np.sin(phi) / np.maximum(r, 1e-9), 0.0)
    return sky(np.stack([a * k, b * k, np.cos(phi)], -1))


def cross_image(f: int) -> np.ndarray:
    """3 x 4 faces seen from inside, centre +Z; row 1 = (+X, +Z, -X); +Y above, -Y and -Z
    below (the unfolding keeps shared edges)."""
    faces = {(1, 0): ((0, 1, 0), (-1, 0, 0), (0, 0, -1)), (0, 1): ((1, 0, 0), (0, 0, 1), (0, 1, 0)),
             (1, 1): ((0, 0, 1), (-1, 0, 0), (0, 1, 0)), (2, 1): ((-1, 0, 0), (0, 0, -1), (0, 1, 0)),
             (1, 2): ((0, -1, 0), (-1, 0, 0), (0, 0, 1)), (1, 3): ((0, 0, -1), (-1, 0, 0), (0, -1, 0))}
    img = np.zeros((4 * f, 3 * f, 3))                    # row 0 = the top here
    c = (np.arange(f) + 0.5) / f * 2.0 - 1.0
    a, b_top = np.meshgrid(c, c)
    for (col, row), (cen, right, up) in faces.items():
        d = (np.asarray(cen, float) + a[..., None] * np.asarray(right, float)
             - b_top[..., None] * np.asarray(up, float))
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        img[row * f:(row + 1) * f, col * f:(col + 1) * f] = sky(d)
    return img[::-1]                                      # rows bottom to top


def random_dirs(n: int) -> np.ndarray:
    d = RNG.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.mark.parametrize("fmt,image,tol", [
    ("latlong", lambda: sky(ll_dirs(256, 128)), 0.01),
    ("mirroredBall", lambda: ball_image(256), 0.03),
    ("angular", lambda: angular_image(256), 0.02),
    ("cubeMapVerticalCross", lambda: cross_image(64), 0.02),
])
def test_every_format_gives_the_same_environment(fmt, image, tol):
    env = E.Environment(image().astype(np.float32), fmt)
    d = random_dirs(4000)
    if fmt == "mirroredBall":
        d = d[d[:, 2] > -0.9]          # the ball's rim (-Z) is a singular circle
    got = env.radiance(d)
    assert np.isfinite(got).all()
    err = np.abs(got - sky(d)).max(axis=1) / sky(d).max(axis=1)
    assert np.percentile(err, 99) < tol, np.percentile(err, 99)
    # Axis semantics, from the docs: +X is red's lobe, +Y green's, +Z blue's.
    for axis in range(3):
        v = np.zeros((1, 3))
        v[0, axis] = 1.0
        assert np.argmax(env.radiance(v)[0] - 0.3) == axis


def test_automatic_format_reads_the_aspect_ratio():
    assert E.Environment(np.ones((32, 64, 3), np.float32), "automatic").format == "latlong"
    assert E.Environment(np.ones((64, 48, 3), np.float32), "automatic").format == \
        "cubeMapVerticalCross"


def test_pole_axis_orients_the_dome():
    img = sky(ll_dirs(128, 64)).astype(np.float32)
    rot_x90 = np.eye(4)
    rot_x90[1:3, 1:3] = [[0.0, -1.0], [1.0, 0.0]]                  # rotateX(90): +Y -> +Z
    d = random_dirs(500)
    dome_rotated = E.Environment.from_light(img, "latlong", rot_x90, "DomeLight")
    pole_z = E.Environment.from_light(img, "latlong", np.eye(4), "DomeLight_1", "Z")
    scene_z = E.Environment.from_light(img, "latlong", np.eye(4), "DomeLight_1", "scene", "Z")
    pole_y = E.Environment.from_light(img, "latlong", np.eye(4), "DomeLight_1", "Y", "Z")
    plain = E.Environment(img, "latlong")
    assert np.allclose(pole_z.radiance(d), dome_rotated.radiance(d))
    assert np.allclose(scene_z.radiance(d), pole_z.radiance(d))
    assert np.allclose(pole_y.radiance(d), plain.radiance(d))
    # The schema: with poleAxis Z the top pole is +Z and lat 0 / lon 0 looks along -Y.
    assert np.allclose(pole_z.radiance(np.array([[0, 0, 1.0]])), sky(np.array([[0, 1.0, 0]])),
                       rtol=0.01)
    assert np.allclose(pole_z.radiance(np.array([[0, -1.0, 0]])),
                       sky(np.array([[0, 0, 1.0]])), rtol=0.01)
    # A dome's own scale does not change its orientation.
    scaled = np.diag([3.0, 3.0, 3.0, 1.0])
    assert np.allclose(E.Environment.from_light(img, "latlong", scaled).radiance(d),
                       plain.radiance(d))


def sun_map(w: int = 128, h: int = 64, sun: float = 1e5) -> tuple[np.ndarray, tuple]:
    d = ll_dirs(w, h)
    img = 0.2 + 0.6 * np.clip(d[..., 1:2], 0.0, 1.0) * np.array([0.4, 0.6, 1.0])
    target = np.array([0.4, 0.7, 0.59])
    idx = np.unravel_index(np.argmax(d @ (target / np.linalg.norm(target))), (h, w))
    img[idx] = sun
    return img.astype(np.float32), idx


def test_pdf_integrates_to_one_and_sample_matches_pdf():
    img, _ = sun_map(64, 32, 50.0)
    rot = np.eye(4)
    rot[:3, :3] = E.rotation_of(np.array([[0.36, 0.48, -0.8], [-0.8, 0.6, 0.0],
                                          [0.48, 0.64, 0.6]]).T)
    env = E.Environment.from_light(img, "latlong", rot)
    # Quadrature on a grid 8x finer than the map: pdf is constant per map texel.
    q = ll_dirs(512, 256).reshape(-1, 3) @ env.to_world.T
    total = (env.pdf(q) * ll_solid_angle(512, 256).ravel()).sum()
    assert total == pytest.approx(1.0, abs=2e-3)
    u1, u2 = RNG.random(200_000), RNG.random(200_000)
    dirs, pdf = env.sample(u1, u2)
    assert np.allclose(np.linalg.norm(dirs, axis=1), 1.0)
    assert np.allclose(env.pdf(dirs), pdf, rtol=1e-6)
    # Unbiased estimates of integrals known in closed form.
    assert np.mean(1.0 / pdf) == pytest.approx(4.0 * math.pi, rel=0.01)
    up = env.to_world[:, 1]
    assert np.mean(np.maximum(dirs @ up, 0.0) / pdf) == pytest.approx(math.pi, rel=0.02)
    # Samples follow luminance: the sun texel's share of the weights.
    lum = img @ np.array([0.2126, 0.7152, 0.0722])
    share = lum * ll_solid_angle(64, 32)
    frac = share.max() / share.sum()
    sun_dir = env.to_world @ ll_dirs(64, 32).reshape(-1, 3)[np.argmax(share)]
    near = np.mean(dirs @ sun_dir > math.cos(math.radians(4.0)))
    assert near == pytest.approx(frac, rel=0.1)


def brute_irradiance(img: np.ndarray, normals: np.ndarray) -> np.ndarray:
    h, w = img.shape[:2]
    d = ll_dirs(w, h).reshape(-1, 3)
    wgt = np.maximum(normals @ d.T, 0.0) * ll_solid_angle(w, h).ravel()
    return wgt @ img.reshape(-1, 3).astype(float)


def test_sh_irradiance_matches_the_integral():
    d = ll_dirs(128, 64)
    disc = (d @ np.array([0.6, 0.48, 0.64]) > math.cos(math.radians(20)))[..., None]
    img = (0.2 + 0.8 * np.clip(d[..., 1:2], 0, 1) * np.array([0.5, 0.7, 1.0])
           + disc * np.array([4.0, 3.0, 2.0])).astype(np.float32)
    env = E.Environment(img, "latlong")
    n = random_dirs(64)
    want = brute_irradiance(img, n)
    got = env.irradiance(n)
    # Order-2 SH: the cosine kernel's truncation, a few percent of the peak.
    assert np.abs(got - want).max() / want.max() < 0.04
    uniform = E.Environment(np.full((32, 64, 3), 0.7, np.float32), "latlong")
    assert np.allclose(uniform.irradiance(n), math.pi * 0.7, rtol=1e-3)


def brute_prefilter(img: np.ndarray, n: np.ndarray, alpha: float, sun_idx=None,
                    sub: int = 8) -> np.ndarray:
    """The split-sum lobe average int L D (n.l) / int D (n.l) with n = v over every texel (a
    sun texel split into sub x sub parts, as its lobe is narrower than the texel)."""
    h, w = img.shape[:2]
    d = ll_dirs(w, h).reshape(-1, 3)
    om = ll_solid_angle(w, h).ravel()
    L = img.reshape(-1, 3).astype(float).copy()
    a2 = alpha * alpha

    def lobe(dirs):
        nl = n @ dirs.T
        hv = n[:, None, :] + dirs[None]
        nh = (hv * n[:, None, :]).sum(-1) / np.maximum(np.linalg.norm(hv, axis=-1), 1e-12)
        return a2 / (math.pi * ((a2 - 1) * nh * nh + 1) ** 2) * np.maximum(nl, 0) / 4.0

    extra = 0.0
    if sun_idx is not None:
        r, c = sun_idx
        k = r * w + c
        sun = L[k].copy()
        L[k] = 0.0
        lon = math.pi * (1 - 2 * (c + (np.arange(sub) + 0.5) / sub) / w)
        s = np.sin(math.pi * (r / h - 0.5)) + (np.arange(sub) + 0.5) / sub * (
            np.sin(math.pi * ((r + 1) / h - 0.5)) - np.sin(math.pi * (r / h - 0.5)))
        lo, sy = np.meshgrid(lon, s)
        cl = np.sqrt(1 - sy * sy)
        sd = np.stack([cl * np.sin(lo), sy, cl * np.cos(lo)], -1).reshape(-1, 3)
        extra = lobe(sd).sum(1, keepdims=True) * om[k] / sub ** 2 * sun
    wgt = lobe(d) * om
    # Normalise by the lobe's full integral, int D/4 (n.l) dl = int D (n.l) (n.h) dh (a fine
    # quadrature over half vectors within 45 degrees of n).
    c = np.linspace(math.sqrt(0.5), 1.0, 200001)
    dd = a2 / (math.pi * ((a2 - 1) * c * c + 1) ** 2)
    norm = np.trapezoid((2 * c * c - 1) * dd * c, c) * 2 * math.pi
    return (wgt @ L + extra) / norm


def test_prefiltered_levels_match_brute_force_with_a_1e5_sun():
    img, sun = sun_map(128, 64, 1e5)
    env = E.Environment(img, "latlong")
    pre = env.prefiltered(128, 64, cache=False)
    assert len(pre.levels) == 5 and pre.levels[0].shape == (64, 128, 3)
    assert np.array_equal(pre.levels[0], img)           # roughness 0: the map itself
    for k, lv in enumerate(pre.levels[1:], start=1):
        assert np.isfinite(lv).all() and (lv >= 0).all()
        h, w = lv.shape[:2]
        n = ll_dirs(w, h).reshape(-1, 3)
        alpha = max(pre.roughness[k], 0.045) ** 2
        ref = brute_prefilter(img, n, alpha, sun)
        got = lv.reshape(-1, 3)
        rel = np.abs(got - ref).sum(1) / ref.sum(1)
        # No fireflies or banding: every texel within 25% of the true lobe average, the
        # typical one within 3%.
        assert np.median(rel) < 0.03, (k, np.median(rel))
        assert rel.max() < 0.25, (k, rel.max())
        # The sun's energy is where the lobe puts it: total over the level within 2%.
        om = ll_solid_angle(w, h).ravel()[:, None]
        assert (got * om).sum() == pytest.approx((ref * om).sum(), rel=0.02)


def test_seam_and_poles_are_finite_and_continuous():
    env = E.Environment(sky(ll_dirs(128, 64)).astype(np.float32), "latlong")
    pre = env.prefiltered(128, 32, cache=False)
    t = np.linspace(-1.0, 1.0, 2001)
    # Across the seam (longitude +-pi, direction -Z) and over both poles.
    seam = np.stack([np.sin(0.3 * t), 0.1 * t, -np.cos(0.3 * t)], -1)
    pole = np.stack([np.sin(2.0 * t), np.cos(2.0 * t), np.zeros_like(t)], -1)
    pole2 = np.stack([1e-9 * t, -np.ones_like(t), 1e-9 * t], -1)
    for path in (seam, pole, pole2):
        for r in (0.0, 0.3, 1.0):
            v = pre.lookup(path, r)
            assert np.isfinite(v).all()
            assert np.abs(np.diff(v, axis=0)).max() < 0.02
        assert np.abs(np.diff(env.radiance(path), axis=0)).max() < 0.02
    assert np.allclose(env.radiance(pole2), env.radiance(pole2[:1]), atol=0.01)


def test_prefiltered_cache_is_hit_on_the_second_run(tmp_path, monkeypatch):
    monkeypatch.setenv("HDFX_CACHE_DIR", str(tmp_path))
    img, _ = sun_map(64, 32, 100.0)
    cold = E.Environment(img, "latlong").prefiltered(64, 16)
    warm = E.Environment(img.copy(), "latlong").prefiltered(64, 16)
    assert not cold.cached and warm.cached and cold.key == warm.key
    assert list((tmp_path / "environments").glob("*.npz"))
    for a, b in zip(cold.levels, warm.levels):
        assert np.array_equal(a, b)
    assert np.array_equal(cold.sh, warm.sh)
    other = E.Environment(img, "latlong").prefiltered(64, 32)     # a parameter changes it
    assert not other.cached and other.key != cold.key


def test_split_sum_multiple_scattering_conserves_energy():
    """A white metal (F0 = F90 = 1) reflects all of a uniform dome with the compensation;
    specularColor 0 gets none of it."""
    mu, r = np.meshgrid(np.linspace(0.05, 1, 8), np.linspace(0, 1, 8))
    single, multiple = E.split_sum(np.ones(mu.shape + (3,)), np.ones(mu.shape + (3,)), mu, r)
    assert np.allclose(single + multiple, 1.0, atol=2e-3)
    assert (multiple[-1] > 0.1).all()                 # rough metal: a real gain
    s0, m0 = E.split_sum(np.zeros(mu.shape + (3,)), np.zeros(mu.shape + (3,)), mu, r)
    assert np.allclose(s0, 0) and np.allclose(m0, 0)
