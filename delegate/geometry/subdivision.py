"""Uniform subdivision of UsdGeomMesh as sparse stencil matrices (pure numpy).

A :class:`Refiner` is built once per topology (counts, indices, creases, corners, holes,
scheme, ``interpolateBoundary``, level) and holds, as :class:`Stencil` matrices over the
control points:

- ``vertex``: the refined points (rows) as weights of the control points (columns), the
  product of one matrix per level;
- ``limit_mask``: the refined points pushed to their limit positions (the scheme's limit
  masks at the last level), used for the normals;
- ``varying``: the same refinement with linear (bilinear / midpoint) rules, for ``varying``
  primvars;
- per face-varying channel (its own index topology), ``fvar_stencil``: linear or smooth as
  ``faceVaryingLinearInterpolation`` says.

Animated points then cost one sparse product per frame (``refine_points``: the composed
``vertex`` stencil, plus the limit masks on its result) and no topology work.

Schemes and rules (DeRose, Kass & Truong 1998 for the sharpness; the masks are the classic
ones):

- ``catmullClark``: any polygons; face points are face centroids, smooth edge points
  (v0 + v1 + f0 + f1) / 4, smooth vertex points ((n - 2) v + sum(e) / n + sum(f) / n) / n.
- ``loop``: triangles only (anything else raises :class:`SubdivisionError`); smooth edge
  points 3/8 (v0 + v1) + 1/8 (opposite vertices), vertex points (1 - n b) v + b sum(e) with
  Loop's b = (5/8 - (3/8 + cos(2 pi / n) / 4)^2) / n.
- ``bilinear``: the linear rules with Catmull-Clark's topology.
- Creases (``creaseIndices/Lengths/Sharpnesses``, one sharpness per crease or per edge) and
  boundary edges: sharp edges take the midpoint; a vertex on exactly two sharp edges takes
  the crease mask (a + 6 v + b) / 8, on more than two (or with a ``cornerSharpness``) stays
  put. Semi-sharp values: an edge of sharpness s < 1 blends its smooth and sharp edge
  points by s; sharpness decreases by one per level; a vertex whose rule changes between a
  level and the next blends the two rules by the mean sharpness (clamped to [0, 1]) of what
  makes it sharp. Sharpness >= 10 is infinite (OpenSubdiv's SHARPNESS_INFINITE).
- ``interpolateBoundary``: ``edgeAndCorner`` (the default) makes boundary vertices of a
  single face corners; ``edgeOnly`` keeps them on the crease rule; ``none`` drops the faces
  touching the boundary from the output (OpenSubdiv tags them as holes).
- ``holeIndices``: the faces refine as usual (their neighbours' surface is unchanged) and
  their children are reported as holes for the caller to drop.
- ``faceVaryingLinearInterpolation``: ``all`` refines face-varying values linearly; ``none``
  smoothly everywhere (seams and boundaries on the crease rule); ``cornersOnly``,
  ``cornersPlus1`` (the default), ``cornersPlus2`` smoothly with the face-varying corners
  (a value on one face only, or where more than two seams meet) kept; ``boundaries``
  linearly along seams and boundaries (every seam vertex kept, seam edges sharp). The
  ``cornersPlus1/2`` distinctions about interior junctions are not modelled beyond that.
- Limit masks (for normals): Catmull-Clark interior (n^2 v + 4 sum(e) + sum(d)) / (n (n + 5))
  with d the diagonal vertex of each quad, Loop interior (1 - n c) v + c sum(e) with
  c = 1 / (n + 3 / (8 b)), creases (a + 4 v + b) / 6, corners v. The normals are the
  area-weighted normals of the limit-projected refined mesh (an approximation of the exact
  limit normal; smooth and stable under animation).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["COMPLEXITY_LEVELS", "INFINITE", "Refiner", "Stencil", "SubdivisionError"]

#: ``RenderSettings.complexity`` -> uniform refinement level (usdrecord's names).
COMPLEXITY_LEVELS = {"low": 0, "medium": 1, "high": 2, "veryhigh": 3}
#: Sharpness at and above this is infinite (OpenSubdiv's ``SHARPNESS_INFINITE``).
INFINITE = 10.0

_BOUNDARY_MODES = ("none", "edgeOnly", "edgeAndCorner")
_FVAR_MODES = ("none", "cornersOnly", "cornersPlus1", "cornersPlus2", "boundaries", "all")


class SubdivisionError(ValueError):
    """Topology the scheme cannot refine (Loop on non-triangles, bad crease data)."""


# ---------------------------------------------------------------------------- sparse
@dataclass
class Stencil:
    """A sparse (rows x cols) matrix in CSR form: row i's weights are
    ``vals[indptr[i]:indptr[i+1]]`` of the columns ``cols[...]``. Every row is non-empty."""

    shape: tuple[int, int]
    indptr: np.ndarray
    cols: np.ndarray
    vals: np.ndarray

    @classmethod
    def from_coo(cls, rows, cols, vals, shape) -> Stencil:
        rows = np.asarray(rows, np.int64)
        cols = np.asarray(cols, np.int64)
        vals = np.asarray(vals, np.float64)
        keep = vals != 0.0
        rows, cols, vals = rows[keep], cols[keep], vals[keep]
        key = rows * shape[1] + cols
        ukey, inv = np.unique(key, return_inverse=True)
        summed = np.bincount(inv, weights=vals, minlength=len(ukey))
        r, c = ukey // shape[1], ukey % shape[1]
        counts = np.bincount(r, minlength=shape[0])
        if len(counts) and counts.min() == 0:
            raise SubdivisionError("a refined point has no stencil weights")
        indptr = np.concatenate([[0], np.cumsum(counts)])
        return cls(shape, indptr, c, summed)

    @property
    def rows(self) -> np.ndarray:
        return np.repeat(np.arange(self.shape[0]), np.diff(self.indptr))

    def apply(self, values: np.ndarray) -> np.ndarray:
        """``self @ values`` for (cols,) or (cols, k) values; float64 out."""
        v = np.asarray(values, np.float64)
        prod = self.vals.reshape((-1,) + (1,) * (v.ndim - 1)) * v[self.cols]
        return np.add.reduceat(prod, self.indptr[:-1], axis=0)

    def __matmul__(self, other: Stencil) -> Stencil:
        if self.shape[1] != other.shape[0]:
            raise ValueError("stencil shapes do not chain")
        lens = np.diff(other.indptr)[self.cols]
        rep = np.repeat(np.arange(len(self.cols)), lens)
        first = np.cumsum(lens) - lens
        pos = other.indptr[self.cols][rep] + (np.arange(len(rep)) - first[rep])
        return Stencil.from_coo(self.rows[rep], other.cols[pos], self.vals[rep] * other.vals[pos],
                                (self.shape[0], other.shape[1]))

    @staticmethod
    def vstack(a: Stencil, b: Stencil) -> Stencil:
        return Stencil((a.shape[0] + b.shape[0], a.shape[1]),
                       np.concatenate([a.indptr, b.indptr[1:] + a.indptr[-1]]),
                       np.concatenate([a.cols, b.cols]), np.concatenate([a.vals, b.vals]))

    def dense(self) -> np.ndarray:
        out = np.zeros(self.shape)
        np.add.at(out, (self.rows, self.cols), self.vals)
        return out


def _identity(n: int) -> Stencil:
    return Stencil((n, n), np.arange(n + 1), np.arange(n), np.ones(n))


# ---------------------------------------------------------------------------- topology
@dataclass
class _Level:
    counts: np.ndarray            # (F,)
    indices: np.ndarray           # (FV,)
    n_points: int
    sharp_keys: np.ndarray        # sorted edge keys (min * n + max) with sharpness > 0
    sharp_vals: np.ndarray        # their sharpness (inf allowed)
    vertex_sharp: np.ndarray      # (n_points,)
    hole: np.ndarray              # (F,) bool
    parent_face: np.ndarray       # (F,) index of the base face


@dataclass
class _Edges:
    starts: np.ndarray            # first face-vertex of each face
    face_of: np.ndarray           # face of each face-vertex
    nxt: np.ndarray               # next face-vertex in the same face
    prv: np.ndarray
    fe: np.ndarray                # edge id of the half-edge fv -> nxt(fv)
    ev: np.ndarray                # (E, 2) end points
    n_faces: np.ndarray           # faces per edge
    sharp: np.ndarray             # (E,) sharpness (inf for boundary / non-manifold)
    crease_s: np.ndarray          # (E,) the authored (decremented) sharpness only


def _edges(level: _Level) -> _Edges:
    c, idx, n = level.counts, level.indices, level.n_points
    fv = len(idx)
    starts = np.cumsum(c) - c
    face_of = np.repeat(np.arange(len(c)), c)
    local = np.arange(fv) - starts[face_of]
    last = local == c[face_of] - 1
    nxt = np.where(last, starts[face_of], np.arange(fv) + 1)
    prv = np.where(local == 0, starts[face_of] + c[face_of] - 1, np.arange(fv) - 1)
    a, b = idx, idx[nxt]
    key = np.minimum(a, b).astype(np.int64) * n + np.maximum(a, b)
    ukey, fe = np.unique(key, return_inverse=True)
    ev = np.stack([ukey // n, ukey % n], 1)
    n_faces = np.bincount(fe, minlength=len(ukey))
    crease = np.zeros(len(ukey))
    if len(level.sharp_keys):
        pos = np.searchsorted(level.sharp_keys, ukey)
        pos = np.minimum(pos, len(level.sharp_keys) - 1)
        hit = level.sharp_keys[pos] == ukey
        crease[hit] = level.sharp_vals[pos[hit]]
    sharp = np.where(n_faces != 2, np.inf, crease)
    return _Edges(starts, face_of, nxt, prv, fe, ev, n_faces, sharp, crease)


def _face_vertex_entries(e: _Edges, c: np.ndarray, half_edges: np.ndarray):
    """For each half-edge h: (h repeated per vertex of its face, those face-vertices)."""
    f = e.face_of[half_edges]
    lens = c[f]
    rep = np.repeat(np.arange(len(half_edges)), lens)
    first = np.cumsum(lens) - lens
    fvs = e.starts[f][rep] + (np.arange(len(rep)) - first[rep])
    return rep, fvs


def _rule(n_sharp: np.ndarray, vsharp: np.ndarray) -> np.ndarray:
    """0 smooth, 1 crease, 2 corner."""
    return np.where((vsharp > 0) | (n_sharp > 2), 2, np.where(n_sharp == 2, 1, 0))


def _vertex_masks(level: _Level, e: _Edges, scheme: str, corner_boundary: bool,
                  linear: bool):
    """COO entries (rows, cols, vals) of the vertex points of one level, rows = vertices."""
    n = level.n_points
    idx = level.indices
    if linear:
        return np.arange(n), np.arange(n), np.ones(n)
    ends = np.concatenate([e.ev[:, 0], e.ev[:, 1]])           # vertex
    other = np.concatenate([e.ev[:, 1], e.ev[:, 0]])          # its neighbour on that edge
    s_e = np.concatenate([e.sharp, e.sharp])
    valence = np.bincount(ends, minlength=n)
    face_count = np.bincount(idx, minlength=n)
    vs = np.where(valence == 0, np.inf, level.vertex_sharp)   # unused points stay put
    if corner_boundary:
        bnd = np.zeros(n, bool)
        bnd[ends[np.concatenate([e.n_faces, e.n_faces]) == 1]] = True
        vs = np.where(bnd & (face_count == 1), np.inf, vs)
    par_sharp = s_e > 0
    chi_sharp = s_e > 1
    n_par = np.bincount(ends, weights=par_sharp, minlength=n)
    n_chi = np.bincount(ends, weights=chi_sharp, minlength=n)
    r_par = _rule(n_par, vs)
    r_chi = _rule(n_chi, vs - 1.0)
    # Blend weight where the rule changes: the mean clamped sharpness of what is sharp.
    w_sum = np.bincount(ends, weights=np.where(par_sharp, np.minimum(s_e, 1.0), 0.0),
                        minlength=n) + np.where(vs > 0, np.minimum(vs, 1.0), 0.0)
    w_cnt = n_par + (vs > 0)
    w = np.where(w_cnt > 0, w_sum / np.maximum(w_cnt, 1), 0.0)
    same = r_par == r_chi
    w = np.where(same, 1.0, w)
    coef = np.zeros((n, 3))
    coef[np.arange(n), r_par] += w
    coef[np.arange(n), r_chi] += 1.0 - w
    a_sm, a_cr, a_co = coef[:, 0], coef[:, 1], coef[:, 2]
    # the crease mask's two neighbours: the child-sharp edges where the child rule is a
    # crease, else the parent-sharp ones
    crease_edge = np.where((r_chi == 1)[ends], chi_sharp, par_sharp)
    nv = np.maximum(valence, 1).astype(np.float64)
    rows, cols, vals = [], [], []
    if scheme == "loop":
        beta = (5.0 / 8.0 - (3.0 / 8.0 + 0.25 * np.cos(2 * np.pi / nv)) ** 2) / nv
        self_w = a_sm * (1 - nv * beta) + a_cr * 0.75 + a_co
        rows += [np.arange(n), ends]
        cols += [np.arange(n), other]
        vals += [self_w, a_sm[ends] * beta[ends] + a_cr[ends] * 0.125 * crease_edge]
    else:
        self_w = a_sm * (nv - 2) / nv + a_cr * 0.75 + a_co
        rows += [np.arange(n), ends]
        cols += [np.arange(n), other]
        vals += [self_w, a_sm[ends] / nv[ends] ** 2 + a_cr[ends] * 0.125 * crease_edge]
        # face points of the incident faces: every face-vertex h of vertex v -> its face
        rep, fvs = _face_vertex_entries(e, level.counts, np.arange(len(idx)))
        v = idx[rep]
        nf = level.counts[e.face_of[rep]]
        rows.append(v)
        cols.append(idx[fvs])
        vals.append(a_sm[v] / nv[v] ** 2 / nf)
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)


def _refine(level: _Level, scheme: str, corner_boundary: bool, linear: bool
            ) -> tuple[Stencil, _Level]:
    """One uniform level: the stencil (child points x parent points) and the child level."""
    e = _edges(level)
    c, idx, n = level.counts, level.indices, level.n_points
    n_e = len(e.ev)
    fv = np.arange(len(idx))
    rows, cols, vals = [], [], []
    vr, vc, vv = _vertex_masks(level, e, scheme, corner_boundary, linear)
    rows.append(vr)
    cols.append(vc)
    vals.append(vv)
    # edge points
    sf = np.where(linear | (e.n_faces != 2), 1.0, np.minimum(e.sharp, 1.0))
    er = n + np.arange(n_e)
    if scheme == "loop":
        end_w = 0.375 + 0.125 * sf
        rows += [er, er]
        cols += [e.ev[:, 0], e.ev[:, 1]]
        vals += [end_w, end_w]
        # opposite vertex of each half-edge's triangle
        opp = idx[e.prv]
        rows.append(n + e.fe)
        cols.append(opp)
        vals.append((1.0 - sf[e.fe]) * 0.125)
    else:
        end_w = 0.25 + 0.25 * sf
        rows += [er, er]
        cols += [e.ev[:, 0], e.ev[:, 1]]
        vals += [end_w, end_w]
        rep, fvs = _face_vertex_entries(e, c, fv)
        h_edge = e.fe[rep]
        rows.append(n + h_edge)
        cols.append(idx[fvs])
        vals.append((1.0 - sf[h_edge]) * 0.25 / c[e.face_of[rep]])
    # children sharpness: both halves of a parent edge, decremented
    s_child = np.where(np.isfinite(e.crease_s), e.crease_s - 1.0, np.inf)
    keep = s_child > 0
    ke = np.flatnonzero(keep)
    if scheme == "loop":
        n_child = n + n_e
        f_tri = len(c)
        h0 = e.starts
        h1, h2 = h0 + 1, h0 + 2
        v0, v1, v2 = idx[h0], idx[h1], idx[h2]
        e0, e1, e2 = n + e.fe[h0], n + e.fe[h1], n + e.fe[h2]
        child = np.stack([np.stack([v0, e0, e2], 1), np.stack([v1, e1, e0], 1),
                          np.stack([v2, e2, e1], 1), np.stack([e0, e1, e2], 1)], 1)
        child_idx = child.reshape(-1)
        child_counts = np.full(4 * f_tri, 3, np.int64)
        parent = np.repeat(np.arange(f_tri), 4)
    else:
        f_off = n + n_e
        n_child = n + n_e + len(c)
        rows.append(f_off + e.face_of)
        cols.append(idx)
        vals.append(1.0 / c[e.face_of])
        child = np.stack([idx, n + e.fe, f_off + e.face_of, n + e.fe[e.prv]], 1)
        child_idx = child.reshape(-1)
        child_counts = np.full(len(idx), 4, np.int64)
        parent = e.face_of
    stencil = Stencil.from_coo(np.concatenate(rows), np.concatenate(cols),
                               np.concatenate(vals), (n_child, n))
    a = np.concatenate([e.ev[ke, 0], e.ev[ke, 1]])
    m = np.concatenate([n + ke, n + ke])
    keys = np.minimum(a, m).astype(np.int64) * n_child + np.maximum(a, m)
    svals = np.concatenate([s_child[ke], s_child[ke]])
    order = np.argsort(keys)
    vsharp = np.zeros(n_child)
    vsharp[:n] = np.maximum(level.vertex_sharp - 1.0, 0.0)
    child_level = _Level(child_counts, child_idx.astype(np.int64), n_child, keys[order],
                         svals[order], vsharp, level.hole[parent], level.parent_face[parent])
    return stencil, child_level


def _limit(level: _Level, scheme: str, corner_boundary: bool) -> Stencil:
    """Limit-position masks of a refined level (all quads for Catmull-Clark)."""
    e = _edges(level)
    n, idx = level.n_points, level.indices
    ends = np.concatenate([e.ev[:, 0], e.ev[:, 1]])
    other = np.concatenate([e.ev[:, 1], e.ev[:, 0]])
    s_e = np.concatenate([e.sharp, e.sharp])
    sharp = s_e > 0
    valence = np.bincount(ends, minlength=n).astype(np.float64)
    vs = np.where(valence == 0, np.inf, level.vertex_sharp)
    if corner_boundary:
        face_count = np.bincount(idx, minlength=n)
        bnd = np.zeros(n, bool)
        bnd[ends[np.concatenate([e.n_faces, e.n_faces]) == 1]] = True
        vs = np.where(bnd & (face_count == 1), np.inf, vs)
    rule = _rule(np.bincount(ends, weights=sharp, minlength=n), vs)
    nv = np.maximum(valence, 1)
    sm, cr, co = (rule == 0), (rule == 1), (rule == 2)
    rows, cols, vals = [np.arange(n)], [np.arange(n)], []
    if scheme == "loop":
        beta = (5.0 / 8.0 - (3.0 / 8.0 + 0.25 * np.cos(2 * np.pi / nv)) ** 2) / nv
        chi = 1.0 / (nv + 3.0 / (8.0 * beta))
        vals.append(np.where(sm, 1 - nv * chi, 0) + np.where(cr, 4 / 6, 0) + co)
        rows.append(ends)
        cols.append(other)
        vals.append(np.where(sm[ends], chi[ends], 0) + np.where(cr[ends] & sharp, 1 / 6, 0))
    else:
        d = nv * (nv + 5)
        vals.append(np.where(sm, nv * nv / d, 0) + np.where(cr, 4 / 6, 0) + co)
        rows.append(ends)
        cols.append(other)
        vals.append(np.where(sm[ends], 4 / d[ends], 0) + np.where(cr[ends] & sharp, 1 / 6, 0))
        quad = level.counts[e.face_of] == 4
        h = np.flatnonzero(quad)
        diag = idx[e.nxt[e.nxt[h]]]
        v = idx[h]
        rows.append(v)
        cols.append(diag)
        vals.append(np.where(sm[v], 1 / d[v], 0))
    return Stencil.from_coo(np.concatenate(rows), np.concatenate(cols), np.concatenate(vals),
                            (n, n))


def _sharpness_table(n_points: int, crease_indices, crease_lengths, crease_sharpnesses):
    ci = np.asarray(crease_indices if crease_indices is not None else [], np.int64)
    cl = np.asarray(crease_lengths if crease_lengths is not None else [], np.int64)
    cs = np.asarray(crease_sharpnesses if crease_sharpnesses is not None else [], np.float64)
    if len(ci) == 0 or len(cl) == 0:
        return np.zeros(0, np.int64), np.zeros(0)
    if cl.sum() != len(ci) or (cl < 2).any():
        raise SubdivisionError(f"creaseLengths (sum {int(cl.sum())}) do not match "
                               f"creaseIndices ({len(ci)})")
    if ci.min() < 0 or ci.max() >= n_points:
        raise SubdivisionError("creaseIndices out of range")
    starts = np.cumsum(cl) - cl
    crease_of = np.repeat(np.arange(len(cl)), cl)
    pair = np.flatnonzero(np.arange(len(ci)) - starts[crease_of] < cl[crease_of] - 1)
    a, b = ci[pair], ci[pair + 1]
    n_edges = len(pair)
    if len(cs) == len(cl):
        s = cs[crease_of[pair]]
    elif len(cs) == n_edges:
        s = cs
    else:
        raise SubdivisionError(f"creaseSharpnesses has {len(cs)} values; expected one per "
                               f"crease ({len(cl)}) or per crease edge ({n_edges})")
    s = np.where(s >= INFINITE, np.inf, np.maximum(s, 0.0))
    keys = np.minimum(a, b) * n_points + np.maximum(a, b)
    uk, inv = np.unique(keys, return_inverse=True)
    sv = np.zeros(len(uk))
    np.maximum.at(sv, inv, s)
    keep = sv > 0
    return uk[keep], sv[keep]


@dataclass
class Refiner:
    """Uniform refinement of one mesh topology; see the module docstring."""

    scheme: str
    level: int
    counts: np.ndarray                 # refined topology
    indices: np.ndarray
    holes: np.ndarray                  # refined faces to drop (holes, boundary "none")
    parent_face: np.ndarray            # base face of each refined face
    n_control: int
    vertex: Stencil                    # refined points x control points
    limit_mask: Stencil                # limit positions x refined points
    _base_counts: np.ndarray
    _varying: Stencil | None = None
    _fvar: dict = field(default_factory=dict)
    _levels: list = field(default_factory=list)

    @classmethod
    def build(cls, counts, indices, n_points: int, scheme: str = "catmullClark",
              level: int = 1, crease_indices=None, crease_lengths=None,
              crease_sharpnesses=None, corner_indices=None, corner_sharpnesses=None,
              hole_indices=None, interpolate_boundary: str = "edgeAndCorner") -> Refiner:
        counts = np.asarray(counts, np.int64)
        indices = np.asarray(indices, np.int64)
        if scheme not in ("catmullClark", "loop", "bilinear"):
            raise SubdivisionError(f"unknown subdivisionScheme {scheme!r}")
        if scheme == "loop" and len(counts) and (counts != 3).any():
            raise SubdivisionError(f"the loop scheme needs triangles; "
                                   f"{int((counts != 3).sum())} faces are not")
        if interpolate_boundary not in _BOUNDARY_MODES:
            interpolate_boundary = "edgeAndCorner"
        keys, vals = _sharpness_table(n_points, crease_indices, crease_lengths,
                                      crease_sharpnesses)
        vsharp = np.zeros(n_points)
        ci = np.asarray(corner_indices if corner_indices is not None else [], np.int64)
        cs = np.asarray(corner_sharpnesses if corner_sharpnesses is not None else [], float)
        if len(ci):
            if len(cs) != len(ci):
                raise SubdivisionError(f"cornerSharpnesses has {len(cs)} values for "
                                       f"{len(ci)} cornerIndices")
            if ci.min() < 0 or ci.max() >= n_points:
                raise SubdivisionError("cornerIndices out of range")
            np.maximum.at(vsharp, ci, np.where(cs >= INFINITE, np.inf, np.maximum(cs, 0)))
        hole = np.zeros(len(counts), bool)
        if hole_indices is not None and len(hole_indices):
            h = np.asarray(hole_indices, np.int64)
            hole[h[(h >= 0) & (h < len(counts))]] = True
        base = _Level(counts, indices, n_points, keys, vals, vsharp, hole,
                      np.arange(len(counts)))
        if interpolate_boundary == "none" and len(counts):
            e = _edges(base)
            bface = np.zeros(len(counts), bool)
            bface[e.face_of[e.n_faces[e.fe] == 1]] = True
            base.hole = hole | bface
        corner_boundary = interpolate_boundary == "edgeAndCorner"
        linear = scheme == "bilinear"
        rule = "loop" if scheme == "loop" else "catmullClark"
        lv = base
        stencil = _identity(n_points)
        levels = [base]
        for _ in range(max(0, int(level))):
            s, lv = _refine(lv, rule, corner_boundary, linear)
            stencil = s @ stencil
            levels.append(lv)
        mask = (_identity(lv.n_points) if linear or level == 0
                else _limit(lv, rule, corner_boundary))
        return cls(scheme, int(level), lv.counts, lv.indices, np.flatnonzero(lv.hole),
                   lv.parent_face, n_points, stencil, mask, counts, _levels=levels)

    fvar_mode: str = "cornersPlus1"    # the mesh's faceVaryingLinearInterpolation

    @property
    def base_counts(self) -> np.ndarray:
        return self._base_counts

    @property
    def n_refined(self) -> int:
        return self.vertex.shape[0]

    @property
    def limit(self) -> Stencil:
        """Limit positions x control points (composed on demand; tests, analysis)."""
        return self.limit_mask @ self.vertex

    def refine_points(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(refined points, their limit positions), float32: one sparse product of the
        composed stencil, then the last level's limit masks (about 9 weights a point)."""
        refined = self.vertex.apply(points)
        return refined.astype(np.float32), self.limit_mask.apply(refined).astype(np.float32)

    @property
    def varying(self) -> Stencil:
        if self._varying is None:
            rule = "loop" if self.scheme == "loop" else "catmullClark"
            lv, s = self._levels[0], _identity(self.n_control)
            for _ in range(self.level):
                st, lv = _refine(lv, rule, False, True)
                s = st @ s
            self._varying = s
        return self._varying

    def fvar_stencil(self, fvar_indices: np.ndarray, n_values: int, mode: str = "cornersPlus1"
                     ) -> tuple[Stencil, np.ndarray]:
        """(stencil over the face-varying values, refined value index per refined
        face-vertex) for one face-varying channel with its own ``fvar_indices``."""
        if mode not in _FVAR_MODES:
            mode = "cornersPlus1"
        fvar_indices = np.asarray(fvar_indices, np.int64)
        key = (fvar_indices.tobytes(), int(n_values), mode)
        got = self._fvar.get(key)
        if got is not None:
            return got
        rule = "loop" if self.scheme == "loop" else "catmullClark"
        linear = mode == "all" or self.scheme == "bilinear"
        lv = _Level(self._base_counts, fvar_indices, int(n_values), np.zeros(0, np.int64),
                    np.zeros(0), np.zeros(int(n_values)), np.zeros(len(self._base_counts), bool),
                    np.arange(len(self._base_counts)))
        if mode == "boundaries" and not linear:
            e = _edges(lv)
            bnd = np.zeros(int(n_values), bool)
            bnd[e.ev[e.n_faces == 1].ravel()] = True
            lv.vertex_sharp = np.where(bnd, np.inf, 0.0)
        corner = mode in ("cornersOnly", "cornersPlus1", "cornersPlus2")
        s = _identity(int(n_values))
        for _ in range(self.level):
            st, lv = _refine(lv, rule, corner, linear)
            s = st @ s
        got = (s, lv.indices)
        self._fvar[key] = got
        return got

    def refine_primvar(self, values: np.ndarray, interpolation: str,
                       element_indices: np.ndarray | None = None,
                       fvar_mode: str = "cornersPlus1"
                       ) -> tuple[np.ndarray, np.ndarray | None]:
        """A primvar's values on the refined mesh: (values, element indices or None), for
        ``topology.expand_primvar`` with the refined counts and indices."""
        v = np.asarray(values)
        if interpolation == "constant":
            return v, element_indices
        if interpolation == "uniform":
            vals = v[element_indices] if element_indices is not None else v
            return vals[self.parent_face], None
        if interpolation in ("vertex", "varying"):
            vals = v[element_indices] if element_indices is not None else v
            st = self.vertex if interpolation == "vertex" else self.varying
            return st.apply(vals).astype(v.dtype), None
        if interpolation == "faceVarying":
            fvi = element_indices if element_indices is not None else np.arange(len(v))
            st, idx = self.fvar_stencil(fvi, len(v), fvar_mode)
            return st.apply(v).astype(v.dtype), idx
        raise SubdivisionError(f"unknown interpolation {interpolation!r}")


def refine_direct(counts, indices, points, scheme="catmullClark", level=1, **kw):
    """Refined points computed level by level, applying each level's stencil to the points
    (no composed matrix): what the composed stencils are checked against."""
    pts = np.asarray(points, np.float64)
    ref = Refiner.build(counts, indices, len(pts), scheme, 0, **kw)
    lv = ref._levels[0]
    kwb = kw.get("interpolate_boundary", "edgeAndCorner")
    rule = "loop" if scheme == "loop" else "catmullClark"
    for _ in range(level):
        s, lv = _refine(lv, rule, kwb == "edgeAndCorner", scheme == "bilinear")
        pts = s.apply(pts)
    return pts, lv.counts, lv.indices


def _torus(n: int = 32) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An n x n quad torus (closed, all valence 4): the benchmark mesh."""
    u, v = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a, b = 2 * np.pi * u / n, 2 * np.pi * v / n
    pts = np.stack([(2 + np.cos(b)) * np.cos(a), (2 + np.cos(b)) * np.sin(a), np.sin(b)],
                   -1).reshape(-1, 3)
    i = u * n + v
    i1 = ((u + 1) % n) * n + v
    faces = np.stack([i, i1, ((u + 1) % n) * n + (v + 1) % n, u * n + (v + 1) % n], -1)
    return pts, np.full(n * n, 4), faces.reshape(-1)


def bench(n: int = 32, levels=(1, 2, 3), repeats: int = 5) -> list[dict]:
    """Cost per level on an n x n quad torus: stencil build (once per topology) and the
    per-frame sparse product (refined + limit points), medians of ``repeats`` runs."""
    import time

    pts, counts, idx = _torus(n)
    rows = []
    for level in levels:
        build, apply = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            ref = Refiner.build(counts, idx, len(pts), "catmullClark", level)
            t1 = time.perf_counter()
            ref.refine_points(pts)
            t2 = time.perf_counter()
            build.append(t1 - t0)
            apply.append(t2 - t1)
        rows.append({"level": level, "control_faces": len(counts),
                     "refined_faces": len(ref.counts), "refined_points": ref.n_refined,
                     "stencil_weights": len(ref.vertex.vals),
                     "build_ms": 1e3 * float(np.median(build)),
                     "apply_ms": 1e3 * float(np.median(apply))})
    return rows


if __name__ == "__main__":   # python -m hdfx.geometry.subdivision [N]
    import sys

    for row in bench(int(sys.argv[1]) if len(sys.argv) > 1 else 32):
        print(" ".join(f"{k}={v:.2f}" if isinstance(v, float) else f"{k}={v}"
                       for k, v in row.items()))
