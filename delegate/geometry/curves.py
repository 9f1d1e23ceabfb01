"""BasisCurves and Points tessellated into triangles (pure numpy), so that they go through
the mesh path unchanged: UsdPreviewSurface materials, primvars, shadows, instancing and the
reference renderer all see the same triangles.

Curves (UsdGeomBasisCurves):

- ``linear`` curves are polylines through their points; ``cubic`` curves are evaluated per
  segment with the ``bezier`` (vstep 3), ``bspline`` or ``catmullRom`` (vstep 1) basis
  matrices at ``steps`` samples a segment; ``wrap``: ``nonperiodic``, ``periodic`` (closed,
  the segments wrap around) and ``pinned`` (bspline / catmullRom pass through their end
  points: phantom points 2 P0 - P1 and 2 Pn-1 - Pn-2, as the schema describes).
- Each sample's parameters (widths, normals, displayColor, any primvar) come from a sparse
  stencil over the authored values: ``vertex`` by the curve's basis, ``varying`` linearly
  between segment ends, ``uniform`` per curve, ``constant``.
- With ``normals`` the curve is an **oriented ribbon**: a flat strip of the sample's width
  across the curve, perpendicular to the normal, shaded with it. Without normals the curve
  is drawn as a **round tube** of ``sides`` facets (6) of the sample's width: it shows the
  same silhouette as a camera-facing ribbon to every camera, the shadow-map views included,
  and shades round as Storm's camera-facing ribbons do (their normals imitate a cylinder),
  at the cost of 3x the triangles of a flat ribbon. (A view-dependent ribbon would have to be
  rebuilt per view - main camera and every shadow map.)
- ``widths`` fallback 1 (the schema's "if widths is not authored, 1.0 is assumed").

Points (UsdGeomPoints) become small lat-long spheres of their ``widths`` (diameter; 8 x 5
facets): discs facing every camera and light. st runs around (u) and along (v) each
curve; on points it is the sphere's own.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from hdfx.geometry.subdivision import Stencil

__all__ = ["CurveError", "CurveTessellation", "tessellate_curves", "tessellate_points"]

_BASIS = {
    "bezier": np.array([[-1, 3, -3, 1], [3, -6, 3, 0], [-3, 3, 0, 0], [1, 0, 0, 0]], float),
    "bspline": np.array([[-1, 3, -3, 1], [3, -6, 3, 0], [-3, 0, 3, 0], [1, 4, 1, 0]],
                        float) / 6.0,
    "catmullRom": np.array([[-1, 3, -3, 1], [2, -5, 4, -1], [-1, 0, 1, 0], [0, 2, 0, 0]],
                           float) / 2.0,
}


class CurveError(ValueError):
    """Curve data that cannot be tessellated; the message says why."""


@dataclass
class CurveTessellation:
    points: np.ndarray          # (N,3) float32 tessellated vertices
    normals: np.ndarray         # (N,3) float32
    st: np.ndarray              # (N,2) float32
    counts: np.ndarray          # (F,) faces (quads and triangles)
    indices: np.ndarray         # (K,) point index per face-vertex
    sample_of_point: np.ndarray  # (N,) the curve sample (or point) each vertex belongs to
    vertex: Stencil             # samples x control points ("vertex" primvars)
    varying: Stencil            # samples x varying values
    curve_of_sample: np.ndarray  # (S,) curve index ("uniform" primvars)
    n_varying: int              # how many varying values the curves take

    def primvar(self, values: np.ndarray, interpolation: str) -> np.ndarray:
        """Per tessellated vertex values of a primvar given at ``interpolation``."""
        v = np.asarray(values, np.float64)
        v = v.reshape(len(v), -1)
        if interpolation == "constant" or len(v) == 1:
            per_sample = np.repeat(v[:1], len(self.curve_of_sample), 0)
        elif interpolation == "uniform":
            if len(v) <= self.curve_of_sample.max(initial=0):
                raise CurveError(f"uniform primvar has {len(v)} values")
            per_sample = v[self.curve_of_sample]
        elif interpolation == "varying":
            if len(v) != self.n_varying:
                raise CurveError(f"varying primvar has {len(v)} values, expected "
                                 f"{self.n_varying}")
            per_sample = self.varying.apply(v)
        else:   # vertex (and faceVarying, which curves do not have: treated as vertex)
            if len(v) != self.vertex.shape[1]:
                raise CurveError(f"vertex primvar has {len(v)} values, expected "
                                 f"{self.vertex.shape[1]}")
            per_sample = self.vertex.apply(v)
        return per_sample[self.sample_of_point]


_STENCILS: dict[tuple, tuple] = {}


def _curve_stencils(counts: np.ndarray, type_: str, basis: str, wrap: str, steps: int):
    """The sample stencils of a curve topology, cached (animated points re-apply them)."""
    counts = np.asarray(counts, np.int64)
    key = (counts.tobytes(), type_, basis, wrap, steps)
    got = _STENCILS.get(key)
    if got is None:
        if len(_STENCILS) > 64:
            _STENCILS.clear()
        got = _STENCILS[key] = _build_curve_stencils(counts, type_, basis, wrap, steps)
    return got


def _build_curve_stencils(counts: np.ndarray, type_: str, basis: str, wrap: str, steps: int):
    n_ctrl = int(counts.sum())
    starts = np.cumsum(counts) - counts
    rows_v, cols_v, vals_v = [], [], []
    rows_y, cols_y, vals_y = [], [], []
    curve_of_sample, v_along, first = [], [], []
    n_samples = 0
    n_varying = 0
    cubic = type_ == "cubic"
    if cubic and basis not in _BASIS:
        raise CurveError(f"unknown basis {basis!r}")
    m = _BASIS.get(basis)
    vstep = 3 if basis == "bezier" else 1
    # Curves are grouped by vertex count so each group is one vectorised evaluation.
    for n in np.unique(counts):
        sel = np.flatnonzero(counts == n)
        s0 = starts[sel]                                    # (C,)
        c_n = len(sel)
        if not cubic:
            ext = np.arange(n)
            if wrap == "periodic":
                ext = np.append(ext, 0)
            n_seg = len(ext) - 1
            if n_seg < 1:
                raise CurveError(f"a linear curve needs 2 points, has {n}")
            k = len(ext)                                     # samples = points (+ closing)
            rows = n_samples + np.arange(c_n)[:, None] * k + np.arange(k)[None]
            rows_v.append(rows.ravel())
            cols_v.append((s0[:, None] + ext[None]).ravel())
            vals_v.append(np.ones(rows.size))
            # varying = vertex for linear curves
            rows_y.append(rows.ravel())
            cols_y.append((s0[:, None] + ext[None]).ravel())
            vals_y.append(np.ones(rows.size))
            along = np.arange(k) / max(k - 1, 1)
            n_var_curve = n
        else:
            # extended control rows as (index, weight) pairs: phantom points for pinned
            ext_idx = [[i] for i in range(n)]
            ext_w = [[1.0] for _ in range(n)]
            if wrap == "pinned" and basis != "bezier":
                if n < 2:
                    raise CurveError("a pinned curve needs 2 points")
                ext_idx = [[0, 1]] + ext_idx + [[n - 1, n - 2]]
                ext_w = [[2.0, -1.0]] + ext_w + [[2.0, -1.0]]
            elif wrap == "periodic":
                extra = 1 if basis == "bezier" else 3
                ext_idx = ext_idx + [[i % n] for i in range(extra)]
                ext_w = ext_w + [[1.0]] * extra
            n_ext = len(ext_idx)
            n_seg = (n_ext - 4) // vstep + 1
            if n_ext < 4 or n_seg < 1:
                raise CurveError(f"a cubic {basis} curve with {n} points has no segment")
            t = np.linspace(0.0, 1.0, steps + 1)
            tt = np.stack([t ** 3, t ** 2, t, np.ones_like(t)], 1) @ m      # (steps+1, 4)
            # samples: every segment's t < 1, plus the last t = 1
            seg = np.repeat(np.arange(n_seg), steps)
            step = np.tile(np.arange(steps), n_seg)
            seg = np.append(seg, n_seg - 1)
            step = np.append(step, steps)
            k = len(seg)
            w4 = tt[step]                                                   # (k, 4)
            ext_of = seg[:, None] * vstep + np.arange(4)[None]             # (k, 4)
            # expand the extended rows into control-point entries
            r_l, c_l, v_l = [], [], []
            for j in range(4):
                for kk in range(2):
                    idx = np.array([e[kk] if kk < len(e) else -1 for e in ext_idx])
                    wv = np.array([w[kk] if kk < len(w) else 0.0 for w in ext_w])
                    ci = idx[ext_of[:, j]]
                    ok = ci >= 0
                    r_l.append(np.flatnonzero(ok))
                    c_l.append(ci[ok])
                    v_l.append(w4[ok, j] * wv[ext_of[ok, j]])
            r1, c1, v1 = (np.concatenate(a) for a in (r_l, c_l, v_l))
            rows = (n_samples + np.arange(c_n)[:, None] * k + r1[None]).ravel()
            rows_v.append(rows)
            cols_v.append((s0[:, None] + c1[None]).ravel())
            vals_v.append(np.tile(v1, c_n))
            # varying: one value per segment end (periodic: per segment), linear in t
            n_var_curve = n_seg if wrap == "periodic" else n_seg + 1
            tl = step / steps
            a = seg
            b = (seg + 1) % n_var_curve if wrap == "periodic" else seg + 1
            vbase = n_varying + np.arange(c_n)[:, None] * n_var_curve
            r2 = n_samples + np.arange(c_n)[:, None] * k + np.arange(k)[None]
            rows_y += [r2.ravel(), r2.ravel()]
            cols_y += [(vbase + a[None]).ravel(), (vbase + b[None]).ravel()]
            vals_y += [np.tile(1 - tl, c_n), np.tile(tl, c_n)]
            along = np.arange(k) / max(k - 1, 1)
        curve_of_sample.append(np.repeat(sel, k))
        v_along.append(np.tile(along, c_n))
        first.append(n_samples + np.arange(c_n) * k)
        n_samples += c_n * k
        n_varying += c_n * n_var_curve
    # samples are grouped by vertex count; reorder them by curve so curves stay in order
    cos = np.concatenate(curve_of_sample)
    order = np.argsort(cos, kind="stable")
    inv = np.empty_like(order)
    inv[order] = np.arange(len(order))
    vertex = Stencil.from_coo(inv[np.concatenate(rows_v)], np.concatenate(cols_v),
                              np.concatenate(vals_v), (n_samples, n_ctrl))
    # varying values are numbered per curve in curve order: renumber likewise
    var_curve = np.concatenate([np.repeat(np.flatnonzero(counts == n),
                                          _n_var(n, type_, basis, wrap))
                                for n in np.unique(counts)])
    vorder = np.argsort(var_curve, kind="stable")
    vinv = np.empty_like(vorder)
    vinv[vorder] = np.arange(len(vorder))
    varying = Stencil.from_coo(inv[np.concatenate(rows_y)], vinv[np.concatenate(cols_y)],
                               np.concatenate(vals_y), (n_samples, n_varying))
    return vertex, varying, cos[order], np.concatenate(v_along)[order], n_varying


def _n_var(n: int, type_: str, basis: str, wrap: str) -> int:
    if type_ != "cubic":
        return int(n)
    n_ext = n + (2 if wrap == "pinned" and basis != "bezier" else 0) + \
        ((1 if basis == "bezier" else 3) if wrap == "periodic" else 0)
    n_seg = (n_ext - 4) // (3 if basis == "bezier" else 1) + 1
    return int(n_seg if wrap == "periodic" else n_seg + 1)


def _unit(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    ok = n[..., 0] > 1e-12
    out = np.where(ok[..., None], v / np.where(n > 1e-12, n, 1.0), fallback)
    return out


def tessellate_curves(points, counts, type_: str = "cubic", basis: str = "bezier",
                      wrap: str = "nonperiodic", widths=None, widths_interp: str = "vertex",
                      normals=None, normals_interp: str = "vertex", steps: int = 8,
                      sides: int = 6) -> CurveTessellation:
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    counts = np.asarray(counts, np.int64)
    if counts.sum() != len(pts):
        raise CurveError(f"curveVertexCounts sum to {int(counts.sum())} but there are "
                         f"{len(pts)} points")
    if type_ not in ("linear", "cubic"):
        raise CurveError(f"unknown curve type {type_!r}")
    if wrap not in ("nonperiodic", "periodic", "pinned"):
        raise CurveError(f"unknown wrap {wrap!r}")
    vertex, varying, curve_of, along, n_var = _curve_stencils(counts, type_, basis, wrap,
                                                              max(1, steps))
    base = _Interp(vertex, varying, curve_of, n_var)
    p = vertex.apply(pts)                                       # (S,3)
    s = len(p)
    w = base.values(widths, widths_interp, 1.0)[:, 0] if widths is not None and \
        len(widths) else np.ones(s)
    # tangents by differences inside each curve
    nxt = np.minimum(np.arange(s) + 1, s - 1)
    prv = np.maximum(np.arange(s) - 1, 0)
    same_n = curve_of[nxt] == curve_of
    same_p = curve_of[prv] == curve_of
    tan = np.where(same_n[:, None], p[nxt], p) - np.where(same_p[:, None], p[prv], p)
    # per curve reference axis: the world axis least aligned with the curve's chord
    n_curves = len(counts)
    first = np.searchsorted(curve_of, np.arange(n_curves))
    last = np.searchsorted(curve_of, np.arange(n_curves), side="right") - 1
    chord = p[last] - p[first]
    axis = np.eye(3)[np.argmin(np.abs(_unit(chord, np.array([0.0, 0.0, 1.0]))), 1)]
    tan = _unit(tan, _unit(chord, np.array([0.0, 0.0, 1.0]))[curve_of])
    ref = axis[curve_of]
    if normals is not None and len(normals):
        nrm = base.values(normals, normals_interp, None)
        nrm = _unit(nrm - tan * np.sum(nrm * tan, -1, keepdims=True),
                    _unit(np.cross(tan, ref), ref))
        side = _unit(np.cross(tan, nrm), ref)
        ring = np.stack([p - side * (w / 2)[:, None], p + side * (w / 2)[:, None]], 1)
        ring_n = np.stack([nrm, nrm], 1)
        k = 2
        closed_ring = False
        u = np.array([0.0, 1.0])
    else:
        a = _unit(np.cross(tan, ref), _unit(np.cross(tan, np.roll(ref, 1, -1)), ref))
        b = np.cross(tan, a)
        ang = 2 * np.pi * np.arange(sides) / sides
        dirs = np.cos(ang)[None, :, None] * a[:, None] + np.sin(ang)[None, :, None] * b[:, None]
        ring = p[:, None] + dirs * (w / 2)[:, None, None]
        ring_n = dirs
        k = sides
        closed_ring = True
        u = np.arange(sides) / sides
    verts = ring.reshape(-1, 3)
    vnorm = ring_n.reshape(-1, 3)
    sample_of_point = np.repeat(np.arange(s), k)
    st = np.stack([np.tile(u, s), np.repeat(along, k)], 1)
    # quads between consecutive samples of the same curve
    seg = np.flatnonzero(curve_of[:-1] == curve_of[1:])
    j = np.arange(k if closed_ring else k - 1)
    j1 = (j + 1) % k
    i0 = seg[:, None] * k
    i1 = (seg + 1)[:, None] * k
    # counter-clockwise seen from outside the tube / from the ribbon's normal side
    quads = np.stack([i0 + j[None], i0 + j1[None], i1 + j1[None], i1 + j[None]], -1)
    quads = quads.reshape(-1, 4)
    return CurveTessellation(verts.astype(np.float32), _unit(vnorm, np.array([0, 0, 1.0]))
                             .astype(np.float32), st.astype(np.float32),
                             np.full(len(quads), 4, np.int64), quads.reshape(-1),
                             sample_of_point, vertex, varying, curve_of, n_var)


@dataclass
class _Interp:
    vertex: Stencil
    varying: Stencil
    curve_of: np.ndarray
    n_var: int

    def values(self, values, interp: str, fallback) -> np.ndarray:
        v = np.asarray(values, np.float64)
        v = v.reshape(len(v), -1)
        if interp == "constant" or len(v) == 1:
            return np.repeat(v[:1], len(self.curve_of), 0)
        if interp == "uniform":
            return v[np.minimum(self.curve_of, len(v) - 1)]
        if interp == "varying" and len(v) == self.n_var:
            return self.varying.apply(v)
        if len(v) == self.vertex.shape[1]:
            return self.vertex.apply(v)
        raise CurveError(f"{len(v)} {interp} values match neither the points "
                         f"({self.vertex.shape[1]}) nor the varying count ({self.n_var})")


def tessellate_points(points, widths=None, widths_interp: str = "vertex",
                      around: int = 8, rings: int = 5) -> CurveTessellation:
    """Each point as a lat-long sphere of its width (diameter)."""
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    n = len(pts)
    if n == 0:
        raise CurveError("no points")
    ident = Stencil((n, n), np.arange(n + 1), np.arange(n), np.ones(n))
    if widths is not None and len(widths):
        wv = np.asarray(widths, np.float64).reshape(-1)
        w = np.full(n, wv[0]) if (widths_interp == "constant" or len(wv) == 1) else wv
        if len(w) != n:
            raise CurveError(f"widths has {len(wv)} values for {n} points")
    else:
        w = np.ones(n)
    lat = np.pi * np.arange(1, rings) / rings
    lon = 2 * np.pi * np.arange(around) / around
    ring = np.stack([np.sin(lat)[:, None] * np.cos(lon)[None],
                     np.cos(lat)[:, None] * np.ones(around)[None],
                     np.sin(lat)[:, None] * np.sin(lon)[None]], -1).reshape(-1, 3)
    unit = np.concatenate([[[0.0, 1.0, 0.0]], ring, [[0.0, -1.0, 0.0]]])   # (V,3)
    nv = len(unit)
    faces = []
    for j in range(around):                                   # a fixed template, once
        j1 = (j + 1) % around
        faces.append([0, 1 + j1, 1 + j])
        for r in range(rings - 2):
            a, b = 1 + r * around, 1 + (r + 1) * around
            faces.append([a + j, a + j1, b + j1, b + j])
        last = 1 + (rings - 2) * around
        faces.append([last + j, last + j1, nv - 1])
    counts1 = np.array([len(f) for f in faces])
    idx1 = np.concatenate([np.array(f) for f in faces])
    verts = pts[:, None] + unit[None] * (w / 2)[:, None, None]
    idx = (np.arange(n)[:, None] * nv + idx1[None]).reshape(-1)
    st1 = np.stack([np.arctan2(unit[:, 2], unit[:, 0]) / (2 * np.pi) % 1.0,
                    0.5 - 0.5 * unit[:, 1]], 1)
    return CurveTessellation(verts.reshape(-1, 3).astype(np.float32),
                             np.tile(unit, (n, 1)).astype(np.float32),
                             np.tile(st1, (n, 1)).astype(np.float32),
                             np.tile(counts1, n), idx, np.repeat(np.arange(n), nv),
                             ident, ident, np.zeros(n, np.int64), n)
