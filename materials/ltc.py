"""Linearly transformed cosines (LTC; Heitz, Dupuy, Hill & Neubelt 2016) fitted to hdfx's own
GGX specular lobe (materials/brdf.py: GGX D, height-correlated Smith V, no Fresnel), the
area-light specular model of shaders/lights.glsl (``AREA_SPECULAR_LTC``).

The idea (from the paper, not its code or tables): a clamped cosine D_o(w) = max(w.z, 0) / pi
turned by a 3x3 matrix M into D(w) = D_o(M^-1 w / |M^-1 w|) |det M^-1| / |M^-1 w|^3 keeps
closed-form polygon integrals: the integral of D over a polygon P is the integral of D_o over
M^-1 P, i.e. Lambert's form factor of the transformed, horizon-clipped polygon. For each
(perceptual roughness, n.v) the lobe f(l) = D(h) V(n.v, n.l) (n.l) divided by its energy is
approximated by such a D.

The fit (``fit``, written here from the paper's description; ``python -m hdfx.materials.ltc``
rewrites the shipped table ``ltc_table.npz`` with the hash of brdf.py, as materials/dfg.py):
* the frame: x towards the view's tangent, z the normal; the lobe's mean direction X (from
  stratified visible-normal samples of the BRDF) gives a rotation R about y;
* M = R [[a, 0, b], [0, c, 0], [d, 0, 1]]: a scale in the plane of incidence and across it
  and two shears in the plane (which skew the lobe about its mean direction), 4 parameters
  (log a, log c, b, d) fitted by a small Nelder-Mead per table entry;
* the error is the integral of |f / |f| - D|^3 (as the paper's fits), estimated with fixed
  stratified samples of both the BRDF's visible normals and of D itself, balance-weighted,
  warm-started from the neighbouring entry so the table is smooth.
* stored: M by its parts (a, b, c, d and the mean direction's angle theta, which
  interpolates as a rotation) and the lobe's energy split by Schlick's weight like the
  split-sum table: A = int f (1 - (1 - v.h)^5), B = int f (1 - v.h)^5, so the specular of a
  polygon light of radiance L is L (F0 A + F90 B) I, I the LTC integral over the polygon.

Table layout: (size, size, 8) float32, rows perceptual roughness i / (size - 1), columns
sqrt(1 - n.v) = j / (size - 1) (``coords``; both ends are entries, so normal view is exact
for a mirror-like lobe); channels a, b, c, d, A, B, theta, fit error (``fit``).

The numpy twin of the GLSL (``polygon_integral``, ``rect_specular``, ``disk_specular``,
``sphere_specular``) is here too: delegate/lights/{rect,disk,sphere}.py call it.

Pure numpy; no GL.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from hdfx.materials import brdf

SIZE = 32
#: The texture unit of the table in the surface programs (shaders/lights.glsl LTC_UNIT; the
#: deferred lighting pass binds its G-buffer on 16-19).
GL_UNIT = 20
SHIPPED = Path(__file__).with_name("ltc_table.npz")
#: Fit samples per distribution (a stratified grid of FIT_GRID^2).
FIT_GRID = 20
#: Energy quadrature (visible normals, FIT_GRID_E^2).
ENERGY_GRID = 48


def brdf_digest() -> str:
    """The hash of the numpy BRDF the table was fitted to (the split-sum table's)."""
    from hdfx.materials.dfg import brdf_digest as digest

    return digest()


# ---------------------------------------------------------------------------------------------
# The lobe and the LTC distribution


def _lobe(v: np.ndarray, l: np.ndarray, alpha: float) -> np.ndarray:
    """f(v, l) n.l of the GGX specular lobe without Fresnel (brdf.py's D and V), z = normal."""
    nl = l[..., 2]
    h = v + l
    h = h / np.maximum(np.linalg.norm(h, axis=-1, keepdims=True), 1e-300)
    s2 = h[..., 0] ** 2 + h[..., 1] ** 2
    d = brdf.ggx_d(h[..., 2], alpha, s2)
    vis = brdf.smith_visibility(v[2], nl, alpha)
    return np.where(nl > 0.0, d * vis * nl, 0.0)


def _vndf_samples(v: np.ndarray, alpha: float, grid: int):
    """Stratified visible-normal samples of the lobe: directions l (K, 3), their pdf, and the
    unit-Fresnel weight lobe / pdf and the Schlick weight (1 - v.h)^5."""
    u = (np.arange(grid) + 0.5) / grid
    u1, u2 = (g.ravel() for g in np.meshgrid(u, u, indexing="ij"))
    # Graded towards the GGX tail as brdf.albedo_estimate does.
    u_cap = 1.0 - (1.0 - u2) ** 2
    w_cap = 2.0 * (1.0 - u2)
    h = brdf._sample_vndf(v[None, :], np.array([alpha]), u1, u_cap)[0]
    voh = h @ v
    l = 2.0 * voh[:, None] * h - v
    nv = max(v[2], 1e-300)
    a2 = alpha * alpha
    g1 = 2.0 * nv / (nv + np.sqrt(nv * nv * (1.0 - a2) + a2))
    d = brdf.ggx_d(h[:, 2], alpha, h[:, 0] ** 2 + h[:, 1] ** 2)
    pdf = g1 * d / (4.0 * nv)
    f = _lobe(v, l, alpha)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(pdf > 0.0, f / pdf, 0.0) * w_cap
    x = np.clip(1.0 - voh, 0.0, 1.0)
    return l, pdf, w, x ** 5


def ltc_eval(minv: np.ndarray, w: np.ndarray) -> np.ndarray:
    """D(w) of the LTC with inverse matrix ``minv`` (3, 3) at unit directions w (K, 3)."""
    wo = w @ minv.T
    ln = np.linalg.norm(wo, axis=-1)
    det = abs(np.linalg.det(minv))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(wo[:, 2] > 0.0, wo[:, 2] / ln / np.pi * det / ln ** 3, 0.0)


def _cosine_grid(grid: int) -> np.ndarray:
    u = (np.arange(grid) + 0.5) / grid
    u1, u2 = (g.ravel() for g in np.meshgrid(u, u, indexing="ij"))
    r = np.sqrt(u1)
    phi = 2.0 * np.pi * u2
    return np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(1.0 - u1, 0.0))],
                    axis=-1)


def _rot_y(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _matrix(x: np.ndarray, rot: np.ndarray) -> np.ndarray:
    a, c, b, d = np.exp(x[0]), np.exp(x[1]), x[2], x[3]
    return rot @ np.array([[a, 0.0, b], [0.0, c, 0.0], [d, 0.0, 1.0]])


def _nelder_mead(fun, x0: np.ndarray, step: np.ndarray, iters: int = 200,
                 tol: float = 1e-9) -> tuple[np.ndarray, float]:
    """A plain Nelder-Mead (reflection 1, expansion 2, contraction 0.5, shrink 0.5)."""
    n = len(x0)
    pts = [x0] + [x0 + step * np.eye(n)[i] for i in range(n)]
    vals = [fun(p) for p in pts]
    for _ in range(iters):
        order = np.argsort(vals)
        pts = [pts[i] for i in order]
        vals = [vals[i] for i in order]
        if abs(vals[-1] - vals[0]) <= tol * (abs(vals[0]) + 1e-30):
            break
        centre = np.mean(pts[:-1], axis=0)
        xr = centre + (centre - pts[-1])
        fr = fun(xr)
        if fr < vals[0]:
            xe = centre + 2.0 * (centre - pts[-1])
            fe = fun(xe)
            pts[-1], vals[-1] = (xe, fe) if fe < fr else (xr, fr)
        elif fr < vals[-2]:
            pts[-1], vals[-1] = xr, fr
        else:
            xc = centre + 0.5 * (pts[-1] - centre)
            fc = fun(xc)
            if fc < vals[-1]:
                pts[-1], vals[-1] = xc, fc
            else:
                for i in range(1, n + 1):
                    pts[i] = pts[0] + 0.5 * (pts[i] - pts[0])
                    vals[i] = fun(pts[i])
    i = int(np.argmin(vals))
    return pts[i], vals[i]


def fit_entry(mu: float, roughness: float, x0: np.ndarray | None = None,
              grid: int = FIT_GRID, power: float = 3.0) -> dict:
    """Fit one table entry. Returns {"minv", "x", "A", "B", "error", "mean_dir"}."""
    alpha = float(brdf.roughness_to_alpha(roughness))
    mu = float(np.clip(mu, 1e-4, 1.0))
    v = np.array([np.sqrt(max(1.0 - mu * mu, 0.0)), 0.0, mu])
    l_e, _, w_e, s_e = _vndf_samples(v, alpha, ENERGY_GRID)
    n_e = len(w_e)
    energy = float(np.sum(w_e)) / n_e
    fres = float(np.sum(w_e * s_e)) / n_e
    a_term, b_term = energy - fres, fres
    mean = np.sum(w_e[:, None] * l_e, axis=0)
    mean[1] = 0.0
    mean /= max(np.linalg.norm(mean), 1e-300)
    theta = float(np.arctan2(mean[0], mean[2]))
    rot = _rot_y(theta)

    l_b, p_b, _, _ = _vndf_samples(v, alpha, grid)
    g_b = _lobe(v, l_b, alpha) / max(energy, 1e-300)
    cos_s = _cosine_grid(grid)
    k = len(p_b)

    def err(x: np.ndarray) -> float:
        m = _matrix(x, rot)
        try:
            minv = np.linalg.inv(m)
        except np.linalg.LinAlgError:
            return 1e30
        # samples of the LTC itself
        l_l = cos_s @ m.T
        l_l /= np.linalg.norm(l_l, axis=-1, keepdims=True)
        d_l = ltc_eval(minv, l_l)
        g_l = _lobe(v, l_l, alpha) / max(energy, 1e-300)
        h = v + l_l
        h /= np.maximum(np.linalg.norm(h, axis=-1, keepdims=True), 1e-300)
        nv = v[2]
        a2 = alpha * alpha
        g1 = 2.0 * nv / (nv + np.sqrt(nv * nv * (1.0 - a2) + a2))
        voh = np.maximum(h @ v, 0.0)
        pb_l = g1 * brdf.ggx_d(h[:, 2], alpha, h[:, 0] ** 2 + h[:, 1] ** 2) * voh / nv \
            / np.maximum(4.0 * voh, 1e-300)
        d_b = ltc_eval(minv, l_b)
        if power > 0:
            e1 = np.abs(g_b - d_b) ** power / np.maximum(p_b + d_b, 1e-300)
            e2 = np.abs(g_l - d_l) ** power / np.maximum(pb_l + d_l, 1e-300)
        else:   # a chi-square-like relative error: (g - D)^2 / (g + D)
            e1 = (g_b - d_b) ** 2 / np.maximum(g_b + d_b, 1e-300) / np.maximum(p_b + d_b, 1e-300)
            e2 = (g_l - d_l) ** 2 / np.maximum(g_l + d_l, 1e-300) / np.maximum(pb_l + d_l, 1e-300)
        e = (np.sum(e1) + np.sum(e2)) / k
        return float(e) if np.isfinite(e) else 1e30

    guesses = [np.array([np.log(alpha), np.log(alpha), 0.0, 0.0])]
    if x0 is not None:
        guesses.append(np.asarray(x0, float))
    x_best = min(guesses, key=err)
    x, e = _nelder_mead(err, x_best, np.array([0.15, 0.15, 0.05 + 0.1 * alpha, 0.1]))
    x, e = _nelder_mead(err, x, np.array([0.03, 0.03, 0.01 + 0.02 * alpha, 0.02]), iters=80)
    minv = np.linalg.inv(_matrix(x, rot))
    minv = minv / minv[1, 1]
    return {"minv": minv, "x": x, "A": a_term, "B": b_term, "error": e, "mean_dir": mean,
            "theta": theta}


def coords(size: int = SIZE) -> tuple[np.ndarray, np.ndarray]:
    """The table's grid: columns x = sqrt(1 - n.v) = j / (size - 1) (normal view to grazing,
    both ends included: a smooth lobe's direction moves with the view angle, not with n.v),
    rows perceptual roughness i / (size - 1); returns (n.v per column, roughness per row)."""
    x = np.arange(size) / (size - 1)
    return 1.0 - x * x, np.arange(size) / (size - 1)


def fit(size: int = SIZE, grid: int = FIT_GRID, verbose: bool = False) -> np.ndarray:
    """The (size, size, 8) table (rows roughness, columns sqrt(1 - n.v), see ``coords``):
    a, b, c, d (M = R(theta) [[a, 0, b], [0, c, 0], [d, 0, 1]]), A, B, theta (the rotation
    of the lobe's mean direction about the tangent frame's y) and the fit's error. Rough rows
    first (the lobe is near a cosine), each row from normal view towards grazing, each entry
    warm-started from its neighbour. The matrix is stored by its parts, not as M^-1, so that
    interpolating between entries rotates a smooth lobe with the view instead of blending two
    lobes pointing in different directions."""
    t0 = time.perf_counter()
    out = np.zeros((size, size, 8), np.float64)
    xs = np.zeros((size, size, 4))
    mus, roughs = coords(size)
    for i in reversed(range(size)):
        for j in range(size):
            x0 = xs[i, j - 1] if j > 0 else (xs[i + 1, j] if i + 1 < size else None)
            r = fit_entry(max(mus[j], 1e-3), roughs[i], x0, grid)
            xs[i, j] = r["x"]
            x = r["x"]
            out[i, j] = (np.exp(x[0]), x[2], np.exp(x[1]), x[3], r["A"], r["B"], r["theta"],
                         r["error"])
        if verbose:
            print(f"row {i} done ({time.perf_counter() - t0:.1f} s)", flush=True)
    return out.astype(np.float32)


def shipped(size: int = SIZE) -> np.ndarray | None:
    """The shipped table, if it was fitted to this brdf.py at ``size``."""
    from hdfx.materials.dfg import shipped_lut

    return shipped_lut(SHIPPED, (size, size, 8))


def _cache_path(size: int) -> Path:
    from hdfx.materials.dfg import lut_cache_path

    return lut_cache_path("ltc", size)


def table(size: int = SIZE) -> np.ndarray:
    """The shipped table, or one fitted once for a changed brdf.py and cached under
    ``$HDFX_CACHE_DIR/luts`` (about a minute on 2 cores)."""
    from hdfx.materials.dfg import cached_lut

    t = shipped(size)
    if t is not None:
        return t
    return cached_lut(_cache_path(size), (size, size, 8), lambda: fit(size))


def write_shipped(verbose: bool = True) -> Path:
    np.savez(SHIPPED, table=fit(SIZE, verbose=verbose), digest=np.array(brdf_digest()))
    return SHIPPED


# ---------------------------------------------------------------------------------------------
# Lookup and polygon integration: the numpy twin of shaders/lights.glsl (AREA_SPECULAR_LTC)


def lookup(tab: np.ndarray, mu: float, roughness: float) -> np.ndarray:
    """Bilinear lookup at (n.v, roughness) as GL's LINEAR filter with clamp-to-edge does at
    the coordinates lights.glsl ltc_lobe gives it, (8,)."""
    size = tab.shape[0]

    def coord(x):
        u = float(np.clip(x, 0.0, 1.0)) * (size - 1)
        i0 = min(int(np.floor(u)), size - 2)
        return i0, i0 + 1, u - i0

    j0, j1, fu = coord(np.sqrt(max(1.0 - float(np.clip(mu, 0.0, 1.0)), 0.0)))
    i0, i1, fv = coord(roughness)
    t = tab.astype(np.float64)
    a = t[i0, j0] * (1 - fu) + t[i0, j1] * fu
    b = t[i1, j0] * (1 - fu) + t[i1, j1] * fu
    return a * (1 - fv) + b * fv


def entry_minv(e: np.ndarray) -> np.ndarray:
    """M^-1 of a (looked-up) entry, in the tangent frame: S^-1 R(theta)^T."""
    a, b, c, d, theta = e[0], e[1], e[2], e[3], e[6]
    det = a - b * d
    s_inv = np.array([[1.0 / det, 0.0, -b / det], [0.0, 1.0 / c, 0.0], [-d / det, 0.0, a / det]])
    return s_inv @ _rot_y(theta).T


def frame_minv(tab: np.ndarray, n, v, alpha: float) -> tuple[np.ndarray, float, float]:
    """The world -> LTC-space matrix M^-1 T^T (T the tangent frame: x towards v's tangent,
    z = n) and the lobe's A, B for a surface of GGX ``alpha`` (roughness sqrt(alpha))."""
    n = np.asarray(n, float) / np.linalg.norm(n)
    v = np.asarray(v, float) / np.linalg.norm(v)
    mu = float(np.dot(n, v))
    t = v - n * mu
    if np.linalg.norm(t) < 1e-7:
        t = np.cross(n, [0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.cross(n, [1.0, 0.0, 0.0])
    t = t / np.linalg.norm(t)
    b = np.cross(n, t)
    e = lookup(tab, mu, np.sqrt(alpha))
    return entry_minv(e) @ np.stack([t, b, n]), float(e[4]), float(e[5])


def polygon_integral(verts: np.ndarray, w: np.ndarray) -> float:
    """The LTC integral over a polygon (K, 3) relative to the shading point: Lambert's form
    factor (/ pi) of the polygon turned by ``w`` and clipped to z >= 0."""
    from hdfx.materials.lights import clip_polygon_to_hemisphere, polygon_form_factor

    q = np.asarray(verts, float) @ np.asarray(w, float).T
    z = np.array([0.0, 0.0, 1.0])
    return polygon_form_factor(clip_polygon_to_hemisphere(q, z), z) / np.pi


def tail_bound(n, v, alpha: float, l_rep, ff: float) -> float:
    """The lobe's value D V at the representative direction l_rep times the emitter's
    projected solid angle ff: the bound lights.glsl ltc_bounded puts on E I (inf where it
    does not apply: l_rep below the horizon, ff 0)."""
    if l_rep is None or ff is None or ff <= 0.0:
        return np.inf
    n, v = np.asarray(n, float), np.asarray(v, float)
    l_rep = np.asarray(l_rep, float) / np.linalg.norm(l_rep)
    nl = float(n @ l_rep)
    if nl <= 0.0:
        return np.inf
    h = v + l_rep
    h = h / np.linalg.norm(h)
    c = np.cross(n, h)
    d = float(brdf.ggx_d(float(n @ h), alpha, float(c @ c)))
    return d * float(brdf.smith_visibility(float(n @ v), nl, alpha)) * ff


def lobe_factor(tab, n, v, alpha, f0, f90, verts, l_rep=None, ff=None) -> np.ndarray:
    """(F0 A + F90 B) I of one GGX lobe over a polygon: the specular radiance per unit light
    radiance, (3,); I bounded by ``tail_bound`` / (A + B) when l_rep and ff are given."""
    if float(np.dot(n, v)) <= 0.0:
        return np.zeros(3)
    w, a, b = frame_minv(tab, n, v, alpha)
    i = polygon_integral(verts, w)
    i = min(i, tail_bound(n, v, alpha, l_rep, ff) / max(a + b, 1e-6))
    return (np.asarray(f0, float) * a + np.asarray(f90, float) * b) * i


#: The LTC's disc and sphere silhouette: an equal-area 12-gon (lights.glsl LTC_DISK_SIDES).
DISK_SIDES = 12


def ngon(centre, e1, e2, sides: int = DISK_SIDES) -> np.ndarray:
    """The regular polygon of ``sides`` of the same area as the ellipse centre + e1 cos +
    e2 sin (circumradius scaled by sqrt(2 pi / (N sin(2 pi / N))), as lights.glsl)."""
    k = np.sqrt(2.0 * np.pi / (sides * np.sin(2.0 * np.pi / sides)))
    a = 2.0 * np.pi * np.arange(1, sides + 1) / sides
    return (np.asarray(centre, float) + k * (np.cos(a)[:, None] * np.asarray(e1, float)
                                             + np.sin(a)[:, None] * np.asarray(e2, float)))


def rect_polygon(centre, half_u, half_v, point) -> np.ndarray:
    c = np.asarray(centre, float) - np.asarray(point, float)
    u, w = np.asarray(half_u, float), np.asarray(half_v, float)
    return np.array([c - u - w, c + u - w, c + u + w, c - u + w])


def sphere_polygon(centre, radius: float, point, sides: int = DISK_SIDES
                   ) -> np.ndarray | None:
    """The sphere's silhouette as seen from ``point`` (the disc bounding the visible cap, so
    it subtends exactly the sphere's solid angle), as an equal-area ``sides``-gon; None when
    the point is inside the sphere."""
    c = np.asarray(centre, float) - np.asarray(point, float)
    d = float(np.linalg.norm(c))
    if d <= radius:
        return None
    lc = c / d
    rho = radius * np.sqrt(d * d - radius * radius) / d
    base = lc * (d - radius * radius / d)
    t = np.cross(lc, [0.0, 0.0, 1.0]) if abs(lc[2]) < 0.9 else np.cross(lc, [1.0, 0.0, 0.0])
    t /= np.linalg.norm(t)
    b = np.cross(lc, t)
    return ngon(base, t * rho, b * rho, sides)


def specular(tab, params: brdf.SurfaceParams, n, v, verts, towards_light=None, l_rep=None,
             ff=None) -> np.ndarray:
    """The specular lobes (base and clearcoat, each its own LTC) of a UsdPreviewSurface over a
    polygon light of unit radiance, (3,): the twin of lights.glsl ltc_lobes. The base lobe is
    dimmed by the coat's transmission at n.v and at the light's centre direction."""
    r = brdf._resolve(params)
    n = np.asarray(n, float) / np.linalg.norm(n)
    v = np.asarray(v, float) / np.linalg.norm(v)
    mu = float(np.dot(n, v))
    if mu <= 0.0:
        return np.zeros(3)
    base = lobe_factor(tab, n, v, float(r.alpha[..., 0]), r.f0, r.f90, verts, l_rep, ff)
    cc = float(r.clearcoat[..., 0])
    if cc > 0.0:
        lc = np.mean(verts, axis=0) if towards_light is None else np.asarray(towards_light, float)
        lc = lc / max(np.linalg.norm(lc), 1e-30)
        nl = float(np.clip(np.dot(n, lc), 0.0, 1.0))
        f0c, f90c = float(r.f0_cc[..., 0]), float(r.f90_cc[..., 0])

        def t_cc(m):
            return 1.0 - cc * float(brdf.fresnel_schlick(f0c, f90c, m))

        base = base * t_cc(mu) * t_cc(nl)
        base = base + cc * lobe_factor(tab, n, v, float(r.alpha_cc[..., 0]),
                                       np.full(3, f0c), np.full(3, f90c), verts, l_rep, ff)
    return base


def full_lobes(tab, params: brdf.SurfaceParams, n, v) -> np.ndarray:
    """Both lobes' whole energy (a light filling the hemisphere: LTC integral 1), (3,)."""
    r = brdf._resolve(params)
    n = np.asarray(n, float) / np.linalg.norm(n)
    v = np.asarray(v, float) / np.linalg.norm(v)
    mu = float(np.dot(n, v))
    if mu <= 0.0:
        return np.zeros(3)
    e = lookup(tab, mu, float(np.sqrt(r.alpha[..., 0])))
    base = np.asarray(r.f0, float) * e[4] + np.asarray(r.f90, float) * e[5]
    cc = float(r.clearcoat[..., 0])
    if cc > 0.0:
        ec = lookup(tab, mu, float(np.sqrt(r.alpha_cc[..., 0])))
        f0c, f90c = float(r.f0_cc[..., 0]), float(r.f90_cc[..., 0])
        t = 1.0 - cc * float(brdf.fresnel_schlick(f0c, f90c, mu))
        base = base * t * (1.0 - cc * float(brdf.fresnel_schlick(f0c, f90c, 1.0))) \
            + cc * (f0c * ec[4] + f90c * ec[5])
    return base


def reflect_point_on_plane(c, emit, n, v) -> np.ndarray:
    """Where the reflected view ray meets the light's plane (the centre c, relative to the
    point, when it runs parallel or away), as lights.glsl eval_rect / eval_disk."""
    r = 2.0 * float(n @ v) * n - v
    denom = float(r @ emit)
    return r * (float(c @ emit) / denom) if denom < -1e-6 else c


def polygon_ff(verts, n) -> float:
    from hdfx.materials.lights import clip_polygon_to_hemisphere, polygon_form_factor

    return polygon_form_factor(clip_polygon_to_hemisphere(np.asarray(verts, float), n), n)


def brute_force_lobe(n, v, alpha: float, verts: np.ndarray, samples: int = 256) -> float:
    """The oracle: the integral of the unit-Fresnel lobe f(v, l) n.l over a planar polygon
    (K, 3; convex, relative to the shading point) by a midpoint rule over its area
    (fan triangles, samples^2 / 2 points each): int f n.l cos_light / d^2 dA."""
    n = np.asarray(n, float) / np.linalg.norm(n)
    v = np.asarray(v, float) / np.linalg.norm(v)
    t = v - n * np.dot(n, v)
    t = t / np.linalg.norm(t) if np.linalg.norm(t) > 1e-7 else (
        np.cross(n, [0, 0, 1.0]) if abs(n[2]) < 0.9 else np.cross(n, [1.0, 0, 0]))
    t = t / np.linalg.norm(t)
    frame = np.stack([t, np.cross(n, t), n])
    v_loc = frame @ v
    verts = np.asarray(verts, float)
    normal = np.cross(verts[1] - verts[0], verts[2] - verts[0])
    normal /= np.linalg.norm(normal)
    u = (np.arange(samples) + 0.5) / samples
    uu, ww = np.meshgrid(u, u, indexing="ij")
    keep = uu + ww < 1.0
    # midpoints of a square grid folded onto the triangle (points beyond the diagonal mirrored)
    uu = np.where(keep, uu, 1.0 - uu).ravel()
    ww = np.where(keep, ww, 1.0 - ww).ravel()
    total = 0.0
    for k in range(1, len(verts) - 1):
        a, b, c = verts[0], verts[k], verts[k + 1]
        area = 0.5 * np.linalg.norm(np.cross(b - a, c - a))
        pts = a + uu[:, None] * (b - a) + ww[:, None] * (c - a)
        d2 = np.sum(pts * pts, axis=1)
        l = pts / np.sqrt(d2)[:, None]
        cos_light = np.abs(l @ normal)
        f = _lobe(v_loc, l @ frame.T, alpha)
        total += area * float(np.mean(f * cos_light / d2))
    return total


if __name__ == "__main__":
    t0 = time.perf_counter()
    path = write_shipped()
    print(f"wrote {path} (brdf.py {brdf_digest()}) in {time.perf_counter() - t0:.0f} s")
