"""Mesh topology for hdfx: validation, triangulation and face-vertex expansion.

The scene delegate reads a UsdGeomMesh (``faceVertexCounts``,
``faceVertexIndices``, ``points``, ``holeIndices``, primvars) as numpy arrays
and hands them to the functions here, which turn them into GPU-ready data.

The renderer draws in the *face-vertex domain*: every entry of
``faceVertexIndices`` becomes one GPU vertex and triangles index
face-vertices.  Every primvar interpolation (constant, uniform, vertex,
varying, faceVarying) is therefore expanded to one value per face-vertex by
:func:`expand_primvar`, and :func:`triangulate` returns triangles as
face-vertex indices.

Winding: USD's default orientation (``rightHanded``) is counter-clockwise =
front, and the triangles returned keep each face's winding.  ``flip=True``
reverses every triangle; the caller passes it for ``leftHanded`` meshes XOR
negative-determinant transforms so that output triangles are always CCW-front.

This module is pure numpy.  It must not import pxr, OpenGL or any other part
of the renderer, and it must not log or warn: bad input raises
:class:`TopologyError` (a ``ValueError``) with a message saying what is wrong,
and the caller decides whether to warn, drop a primvar or skip the prim.
Non-finite points never make these functions crash, and :func:`smooth_normals`
never returns NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "TopologyError",
    "Triangulation",
    "validate_topology",
    "triangulate",
    "expand_primvar",
    "smooth_normals",
    "face_normals",
    "triangle_areas",
    "INTERPOLATIONS",
]

#: The primvar interpolations :func:`expand_primvar` understands.
INTERPOLATIONS = ("constant", "uniform", "vertex", "varying", "faceVarying")

# A corner is concave when sin(turn angle) < -_CONCAVE_SIN relative to the
# face normal; tiny negative values (collinear vertices, float noise) are not.
_CONCAVE_SIN = 1e-6
# Relative tolerance for the 2D ear-clipping predicates (scaled by the face size).
_EAR_EPS = 1e-12
# Ear tests check the reflex vertices with numpy once there are more than this.
_EAR_VECTOR_MIN = 48

_DEFAULT_NORMAL = np.array([0.0, 0.0, 1.0])


class TopologyError(ValueError):
    """Mesh topology or primvar data that cannot be used; the message says why."""


@dataclass(frozen=True, eq=False)
class Triangulation:
    """Triangles of a mesh in the face-vertex domain.

    Attributes:
        tri_fv: ``(T, 3)`` int32 indices into the face-vertex domain
            (``0 .. len(faceVertexIndices) - 1``); counter-clockwise is front.
        tri_face: ``(T,)`` int32, the source face of each triangle.  Triangles
            are ordered by face, and a face with ``n >= 3`` vertices that is not
            a hole always yields exactly ``n - 2`` triangles.
        face_offsets: ``(F,)`` int64, the start of each face in
            ``faceVertexIndices`` (exclusive cumulative sum of the counts).
    """

    tri_fv: np.ndarray
    tri_face: np.ndarray
    face_offsets: np.ndarray

    @property
    def n_triangles(self) -> int:
        """The number of triangles."""
        return int(self.tri_fv.shape[0])

    @property
    def n_faces(self) -> int:
        """The number of source faces (including empty faces and holes)."""
        return int(self.face_offsets.shape[0])


# ---------------------------------------------------------------------------
# input coercion


def _index_array(values: ArrayLike, what: str) -> np.ndarray:
    """``values`` as a 1D int64 array; TopologyError if it is not one."""
    arr = np.asarray(values)
    if arr.size == 0:
        return np.zeros(0, dtype=np.int64)
    if arr.ndim != 1:
        raise TopologyError(f"{what} must be one-dimensional, got shape {arr.shape}")
    if arr.dtype.kind in "iub":
        return arr.astype(np.int64, copy=False)
    if arr.dtype.kind == "f":
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise TopologyError(f"{what} must hold integers")
        return arr.astype(np.int64)
    raise TopologyError(f"{what} must hold integers, got dtype {arr.dtype}")


def _points_array(points: ArrayLike) -> np.ndarray:
    """``points`` as an ``(N, 3)`` float64 array; TopologyError otherwise."""
    arr = np.asarray(points, dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, 3), dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise TopologyError(f"points must have shape (N, 3), got {arr.shape}")
    return arr


def _offsets(counts: np.ndarray) -> np.ndarray:
    """Exclusive cumulative sum of ``counts`` (int64)."""
    offsets = np.zeros(counts.shape[0], dtype=np.int64)
    if counts.shape[0] > 1:
        np.cumsum(counts[:-1], out=offsets[1:])
    return offsets


@dataclass(frozen=True, eq=False)
class _Rings:
    """Per face-vertex bookkeeping: owning face, next and previous face-vertex."""

    face: np.ndarray  # (K,) int64
    nxt: np.ndarray  # (K,) int64
    prv: np.ndarray  # (K,) int64
    offsets: np.ndarray  # (F,) int64


def _rings(counts: np.ndarray) -> _Rings:
    n_faces = counts.shape[0]
    n_fv = int(counts.sum())
    offsets = _offsets(counts)
    face = np.repeat(np.arange(n_faces, dtype=np.int64), counts)
    nxt = np.arange(1, n_fv + 1, dtype=np.int64)
    prv = np.arange(-1, n_fv - 1, dtype=np.int64)
    nonempty = counts > 0
    first = offsets[nonempty]
    last = first + counts[nonempty] - 1
    nxt[last] = first
    prv[first] = last
    return _Rings(face=face, nxt=nxt, prv=prv, offsets=offsets)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (length 3) of two arrays."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


# Faces of equal size are processed as (3, n, F_n) blocks when a mesh has at
# most this many distinct face sizes; otherwise through the per-face-vertex
# ring arrays, which handle any mix of sizes but are about twice as slow.
_MAX_GROUPS = 16


def _groups(counts: np.ndarray, mask: np.ndarray) -> list[tuple[int, np.ndarray]] | None:
    """``(n, faces)`` for each face size among the masked faces, or None if too many."""
    faces = np.flatnonzero(mask)
    if faces.size == 0:
        return []
    sizes = counts[faces]
    lo, hi = int(sizes.min()), int(sizes.max())
    if lo == hi:
        return [(lo, faces)]
    unique = np.unique(sizes)
    if unique.shape[0] > _MAX_GROUPS:
        return None
    return [(int(n), faces[sizes == n]) for n in unique]


def _block(
    points_t: np.ndarray, indices: np.ndarray, offsets: np.ndarray, n: int, faces: np.ndarray
) -> np.ndarray:
    """Positions of the given faces of size ``n``, component-major ``(3, n, F_n)``.

    ``points_t`` is the ``(3, N)`` transposed (contiguous) points array; the
    layout keeps the arithmetic and the reductions over corners on long
    contiguous rows.
    """
    fv = offsets[faces][None, :] + np.arange(n, dtype=np.int64)[:, None]
    return points_t[:, indices[fv]]


def _cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the first axis (length 3) of component-major arrays."""
    return np.stack(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def _block_newell(block: np.ndarray) -> np.ndarray:
    """Unnormalised Newell normals of a ``(3, n, F)`` block of faces, ``(F, 3)``."""
    rel = block - block[:, :1]
    return _cross3(rel, np.roll(rel, -1, axis=1)).sum(axis=1).T


def _ring_newell(points_fv: np.ndarray, rings: _Rings, n_faces: int) -> np.ndarray:
    """Unnormalised Newell normals through the ring arrays, ``(F, 3)``."""
    out = np.zeros((n_faces, 3), dtype=np.float64)
    if points_fv.shape[0] == 0:
        return out
    rel = points_fv - points_fv[rings.offsets[rings.face]]
    cr = _cross(rel, rel[rings.nxt])
    for k in range(3):
        out[:, k] = np.bincount(rings.face, weights=cr[:, k], minlength=n_faces)
    return out


def _newell(
    points: np.ndarray, counts: np.ndarray, indices: np.ndarray, offsets: np.ndarray
) -> np.ndarray:
    """Unnormalised Newell normal of every face, ``(F, 3)`` float64.

    Its length is twice the face's area for planar faces (0 for faces with
    fewer than 3 vertices).  Each face is taken relative to its first vertex,
    which gives the textbook vector without cancellation far from the origin.
    """
    n_faces = counts.shape[0]
    groups = _groups(counts, counts >= 3)
    if groups is None:
        return _ring_newell(points[indices], _rings(counts), n_faces)
    out = np.zeros((n_faces, 3), dtype=np.float64)
    points_t = np.ascontiguousarray(points.T)
    for n, faces in groups:
        out[faces] = _block_newell(_block(points_t, indices, offsets, n, faces))
    return out


def _unit_rows(vectors: np.ndarray) -> np.ndarray:
    """Normalise rows; zero-length or non-finite rows become (0, 0, 1)."""
    length = np.sqrt(np.einsum("ij,ij->i", vectors, vectors))
    good = np.isfinite(length) & (length > 0.0)
    out = np.empty_like(vectors)
    out[:] = _DEFAULT_NORMAL
    out[good] = vectors[good] / length[good, None]
    return out


# ---------------------------------------------------------------------------
# validation


def validate_topology(counts: ArrayLike, indices: ArrayLike, n_points: int) -> None:
    """Check a mesh's ``faceVertexCounts``/``faceVertexIndices`` against its points.

    Raises:
        TopologyError: negative counts, ``sum(counts) != len(indices)``, or an
            index ``< 0`` or ``>= n_points``.
    """
    c = _index_array(counts, "faceVertexCounts")
    i = _index_array(indices, "faceVertexIndices")
    n_points = int(n_points)
    if c.size and int(c.min()) < 0:
        bad = int(np.flatnonzero(c < 0)[0])
        raise TopologyError(
            f"faceVertexCounts has negative entries: counts[{bad}] = {int(c[bad])}"
        )
    total = int(c.sum())
    if total != i.size:
        raise TopologyError(
            f"sum of faceVertexCounts ({total}) != len(faceVertexIndices) ({i.size})"
        )
    if i.size:
        lo, hi = int(i.min()), int(i.max())
        if lo < 0:
            raise TopologyError(f"faceVertexIndices out of range: min {lo} < 0")
        if hi >= n_points:
            raise TopologyError(
                f"faceVertexIndices out of range: max {hi} >= {n_points} points"
            )


# ---------------------------------------------------------------------------
# triangulation


def triangulate(
    counts: ArrayLike,
    indices: ArrayLike,
    points: ArrayLike,
    hole_indices: ArrayLike | None = None,
    flip: bool = False,
) -> Triangulation:
    """Triangulate a polygon mesh into face-vertex triangles.

    Faces with fewer than 3 vertices and faces listed in ``hole_indices``
    (UsdGeomMesh ``holeIndices``: indices of whole faces; out-of-range entries
    are ignored) produce no triangles.  Convex faces are fan-triangulated
    (vectorised); concave faces, detected by the sign of each corner's cross
    product against the face's Newell normal, are ear-clipped in the face's
    plane.  Degenerate faces (collinear or duplicate points) never loop
    forever: ear clipping falls back to a fan when it gets stuck.

    Triangles keep the winding of their face; ``flip=True`` reverses all of
    them.

    Raises:
        TopologyError: as :func:`validate_topology`, or malformed arrays.
    """
    c = _index_array(counts, "faceVertexCounts")
    i = _index_array(indices, "faceVertexIndices")
    p = _points_array(points)
    validate_topology(c, i, p.shape[0])

    n_faces = c.shape[0]
    offsets = _offsets(c)
    ntri = np.maximum(c - 2, 0)
    if hole_indices is not None:
        holes = np.asarray(hole_indices).ravel()
        if holes.size:
            holes = holes.astype(np.int64)
            holes = holes[(holes >= 0) & (holes < n_faces)]
            ntri[holes] = 0

    n_tri = int(ntri.sum())
    tri_face = np.repeat(np.arange(n_faces, dtype=np.int64), ntri)
    tri_start = _offsets(ntri)
    corner = np.arange(n_tri, dtype=np.int64) - tri_start[tri_face] + 1
    base = offsets[tri_face]
    tri = np.empty((n_tri, 3), dtype=np.int64)
    tri[:, 0] = base
    tri[:, 1] = base + corner
    tri[:, 2] = base + corner + 1

    candidates = ntri >= 2  # quads and larger can be concave
    if candidates.any():
        ear_faces, quads, corner = _concave_faces(p, c, i, offsets, candidates)
        if quads.size:
            # a concave quad fans correctly from its reflex corner
            o, s = offsets[quads][:, None], tri_start[quads]
            ring = o + (corner[:, None] + np.arange(4)) % 4
            tri[s] = ring[:, [0, 1, 2]]
            tri[s + 1] = ring[:, [0, 2, 3]]
        if ear_faces.size:
            xs, ys, sub_offsets = _project_faces(p, c, i, offsets, ear_faces)
            for f, so in zip(ear_faces.tolist(), sub_offsets.tolist()):
                n, o, s = int(c[f]), int(offsets[f]), int(tri_start[f])
                tri[s : s + n - 2] = _ear_clip_2d(xs[so : so + n], ys[so : so + n]) + o

    if flip:
        tri = tri[:, [0, 2, 1]]
    return Triangulation(
        tri_fv=np.ascontiguousarray(tri, dtype=np.int32),
        tri_face=tri_face.astype(np.int32),
        face_offsets=offsets,
    )


def _concave_faces(
    points: np.ndarray,
    counts: np.ndarray,
    indices: np.ndarray,
    offsets: np.ndarray,
    candidates: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The candidate faces a fan would get wrong (vectorised).

    These are the faces with a concave corner (the cross product of its
    incoming and outgoing edges points against the face's Newell normal by
    more than a relative tolerance; collinear corners do not count) and, with
    five or more vertices, a degenerate corner that could hide one (see
    :func:`_concave_corners`).  Faces whose normal is zero or non-finite are
    left to the fan.

    Returns ``(ear_faces, quads, corner)``: the faces to ear-clip, and the
    concave quads with the index (0-3) of their reflex corner, from which a
    fan is right.
    """
    n_faces = counts.shape[0]
    none = np.zeros(0, dtype=np.int64)
    with np.errstate(invalid="ignore", over="ignore"):
        groups = _groups(counts, candidates)
        if groups is None:
            rings = _rings(counts)
            pfv = points[indices]
            normal = _ring_newell(pfv, rings, n_faces)
            e_out = (pfv[rings.nxt] - pfv).T
            e_in = e_out[:, rings.prv]
            corner_normal = normal[rings.face].T
            bad = np.where(
                counts[rings.face] >= 5,
                _concave_corners(e_in, e_out, corner_normal, degenerate=True),
                _concave_corners(e_in, e_out, corner_normal, degenerate=False),
            )
            concave = np.bincount(rings.face, weights=bad, minlength=n_faces) > 0
            concave &= candidates & _usable(normal)
            return np.flatnonzero(concave), none, none
        ear_faces, quads, corners = [none], [none], [none]
        points_t = np.ascontiguousarray(points.T)
        for n, faces in groups:
            block = _block(points_t, indices, offsets, n, faces)
            normal = _block_newell(block)
            e_out = np.roll(block, -1, axis=1) - block
            e_in = np.roll(e_out, 1, axis=1)
            bad = _concave_corners(e_in, e_out, normal.T[:, None, :], degenerate=n >= 5)
            concave = bad.any(axis=0) & _usable(normal)
            if n == 4:
                quads.append(faces[concave])
                corners.append(np.argmax(bad[:, concave], axis=0).astype(np.int64))
            else:
                ear_faces.append(faces[concave])
    return np.concatenate(ear_faces), np.concatenate(quads), np.concatenate(corners)


def _concave_corners(
    e_in: np.ndarray, e_out: np.ndarray, normal: np.ndarray, degenerate: bool
) -> np.ndarray:
    """Boolean mask of the corners that rule out a fan.

    Arrays are component-major (the first axis holds x, y, z) and broadcast
    over the remaining axes.  A corner is concave when its turn points against
    the face normal by more than a relative tolerance; collinear corners
    (straight on) are fine.  With ``degenerate`` set, corners whose turn is
    hidden (a zero-length edge from a duplicate point, or a spike turning back
    on itself) are flagged too: they can mask a concave corner in faces with
    five or more vertices (a quad with a duplicate point is a triangle, for
    which a fan is always right).
    """
    turn = (_cross3(e_in, e_out) * normal).sum(axis=0)
    if not degenerate:
        bad = turn < 0.0
        if bad.any():
            shape = (3,) + turn.shape
            e_in, e_out, nb = (np.broadcast_to(v, shape)[:, bad] for v in (e_in, e_out, normal))
            scale = (e_in * e_in).sum(0) * (e_out * e_out).sum(0) * (nb * nb).sum(0)
            t = turn[bad]
            bad[bad] = t * t > (_CONCAVE_SIN**2) * scale
        return bad
    scale = (e_in * e_in).sum(0) * (e_out * e_out).sum(0) * (normal * normal).sum(0)
    small = turn * turn <= (_CONCAVE_SIN**2) * scale
    convex = (turn > 0.0) & ~small
    straight = small & ((e_in * e_out).sum(0) > 0.0)
    return ~(convex | straight)


def _usable(normal: np.ndarray) -> np.ndarray:
    """Faces whose Newell normal is finite and non-zero."""
    return np.all(np.isfinite(normal), axis=-1) & np.any(normal != 0.0, axis=-1)


def _fan(n: int) -> np.ndarray:
    j = np.arange(1, n - 1, dtype=np.int64)
    return np.stack([np.zeros_like(j), j, j + 1], axis=1)


def _project_faces(
    points: np.ndarray,
    counts: np.ndarray,
    indices: np.ndarray,
    offsets: np.ndarray,
    faces: np.ndarray,
) -> tuple[list[float], list[float], np.ndarray]:
    """2D coordinates of the given faces' vertices in their own planes.

    Each face is projected onto an orthonormal basis ``(u, v)`` of the plane
    perpendicular to its Newell normal ``w`` with ``u x v = w``, so the face
    is counter-clockwise in 2D and triangles found there keep its winding.
    Returns the x and y lists (all faces concatenated) and each face's start.
    """
    sub_counts = counts[faces]
    sub_offsets = _offsets(sub_counts)
    n_sub = int(sub_counts.sum())
    fv = np.repeat(offsets[faces] - sub_offsets, sub_counts) + np.arange(n_sub)
    pfv = points[indices[fv]]
    rings = _rings(sub_counts)
    centre = np.stack(
        [np.bincount(rings.face, weights=pfv[:, k]) for k in range(3)], axis=1
    ) / sub_counts[:, None]
    q = pfv - centre[rings.face]
    w = _ring_newell(q, rings, faces.shape[0])
    w /= np.maximum(np.sqrt(np.einsum("ij,ij->i", w, w)), 1e-300)[:, None]
    helper = np.zeros_like(w)
    x_ok = np.abs(w[:, 0]) < 0.9
    helper[x_ok, 0] = 1.0
    helper[~x_ok, 1] = 1.0
    u = helper - np.einsum("ij,ij->i", helper, w)[:, None] * w
    u /= np.sqrt(np.einsum("ij,ij->i", u, u))[:, None]
    v = _cross(w, u)
    xs = np.einsum("ij,ij->i", q, u[rings.face])
    ys = np.einsum("ij,ij->i", q, v[rings.face])
    return xs.tolist(), ys.tolist(), sub_offsets


def _ear_clip_2d(x: list[float], y: list[float]) -> np.ndarray:
    """Ear-clip a counter-clockwise simple polygon; ``(n - 2, 3)`` local indices.

    Collinear and duplicate vertices are clipped as zero-area triangles once no
    proper ear is left; if even that is impossible (self-intersecting input)
    the rest is fanned.  Always returns exactly ``n - 2`` triangles.
    """
    n = len(x)
    extent = max(max(x) - min(x), max(y) - min(y))
    if not math.isfinite(extent) or extent == 0.0:
        return _fan(n)
    eps = _EAR_EPS * extent * extent  # tolerance on cross products (areas)
    eps_dist2 = eps  # two points closer than sqrt(eps) count as one

    nxt = [(k + 1) % n for k in range(n)]
    prv = [(k - 1) % n for k in range(n)]

    def turn(k: int) -> float:
        a, c = prv[k], nxt[k]
        return (x[k] - x[a]) * (y[c] - y[k]) - (y[k] - y[a]) * (x[c] - x[k])

    # Vertices that are not strictly convex: only these can lie inside an ear.
    reflex = {k for k in range(n) if turn(k) <= eps}

    def same(k: int, m: int) -> bool:
        return (x[k] - x[m]) ** 2 + (y[k] - y[m]) ** 2 <= eps_dist2

    # the same set as a mask, for the vectorised test of large polygons
    reflex_mask = np.zeros(n, dtype=bool)
    reflex_mask[list(reflex)] = True
    xa, ya = np.asarray(x), np.asarray(y)

    def is_ear(b: int) -> bool:
        if b in reflex:
            return False
        a, c = prv[b], nxt[b]
        ax, ay, bx, by, cx, cy = x[a], y[a], x[b], y[b], x[c], y[c]
        if len(reflex) > _EAR_VECTOR_MIN:
            k = np.flatnonzero(reflex_mask)
            px, py = xa[k], ya[k]
            hit = (
                ((bx - ax) * (py - ay) - (by - ay) * (px - ax) >= -eps)
                & ((cx - bx) * (py - by) - (cy - by) * (px - bx) >= -eps)
                & ((ax - cx) * (py - cy) - (ay - cy) * (px - cx) >= -eps)
            )
            if not hit.any():
                return True
            k, px, py = k[hit], px[hit], py[hit]
            ignore = (k == a) | (k == c)
            for qx, qy in ((ax, ay), (bx, by), (cx, cy)):
                ignore |= (px - qx) ** 2 + (py - qy) ** 2 <= eps_dist2
            return bool(ignore.all())
        for k in reflex:
            if k == a or k == c or same(k, a) or same(k, b) or same(k, c):
                continue
            px, py = x[k], y[k]
            if (
                (bx - ax) * (py - ay) - (by - ay) * (px - ax) >= -eps
                and (cx - bx) * (py - by) - (cy - by) * (px - bx) >= -eps
                and (ax - cx) * (py - cy) - (ay - cy) * (px - cx) >= -eps
            ):
                return False
        return True

    def clip(b: int) -> int:
        a, c = prv[b], nxt[b]
        tris.append((a, b, c))
        nxt[a], prv[c] = c, a
        reflex.discard(b)
        reflex_mask[b] = False
        for k in (a, c):
            is_reflex = turn(k) <= eps
            reflex_mask[k] = is_reflex
            if is_reflex:
                reflex.add(k)
            else:
                reflex.discard(k)
        return a

    tris: list[tuple[int, int, int]] = []
    remaining = n
    cur = 0
    misses = 0
    while remaining > 3:
        if is_ear(cur):
            cur = clip(cur)
            remaining -= 1
            misses = 0
            continue
        cur = nxt[cur]
        misses += 1
        if misses < remaining:
            continue
        # A full lap without a proper ear: clip a degenerate (collinear or
        # duplicate) vertex if there is one, else give up and fan the rest.
        degenerate = next((k for k in _walk(cur, nxt, remaining) if abs(turn(k)) <= eps), None)
        if degenerate is not None:
            cur = clip(degenerate)
            remaining -= 1
            misses = 0
            continue
        ring = _walk(cur, nxt, remaining)
        tris.extend((ring[0], ring[j], ring[j + 1]) for j in range(1, remaining - 1))
        remaining = 0
    if remaining == 3:
        tris.append((prv[cur], cur, nxt[cur]))
    return np.asarray(tris, dtype=np.int64).reshape(-1, 3)


def _walk(start: int, nxt: list[int], count: int) -> list[int]:
    ring = [start]
    for _ in range(count - 1):
        ring.append(nxt[ring[-1]])
    return ring


# ---------------------------------------------------------------------------
# primvars


def expand_primvar(
    values: ArrayLike,
    interpolation: str,
    counts: ArrayLike,
    indices: ArrayLike,
    tri: Triangulation,
    element_indices: ArrayLike | None = None,
) -> np.ndarray:
    """Expand a primvar to the face-vertex domain: ``(len(indices), C)``.

    ``values`` is ``(M,)`` (scalars, returned with ``C = 1``) or ``(M, ...)``
    (flattened to ``(M, C)``).  Integer and bool primvars come back as int32,
    everything else as float32.  ``element_indices`` (an indexed primvar's
    ``primvars:<name>:indices``) are applied first.

    * ``constant``: exactly one element, broadcast;
    * ``uniform``: one element per face, repeated by the face's count;
    * ``vertex`` / ``varying``: one element per point, gathered by
      ``faceVertexIndices`` (extra elements are ignored);
    * ``faceVarying``: one element per face-vertex, returned as is.

    Raises:
        TopologyError: unknown interpolation, wrong element count for the
            interpolation, or out-of-range ``element_indices``.
    """
    c = _index_array(counts, "faceVertexCounts")
    i = _index_array(indices, "faceVertexIndices")
    n_fv = i.shape[0]
    if tri.face_offsets.shape[0] != c.shape[0]:
        raise TopologyError(
            f"triangulation has {tri.face_offsets.shape[0]} faces but "
            f"faceVertexCounts has {c.shape[0]}"
        )

    arr = np.asarray(values)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        arr = arr.reshape(-1, 1)
    elif arr.ndim > 2:
        arr = arr.reshape(arr.shape[0], -1)
    if arr.dtype.kind in "iub":
        arr = arr.astype(np.int32, copy=False)
    else:
        try:
            arr = arr.astype(np.float32, copy=False)
        except (TypeError, ValueError) as exc:
            raise TopologyError(f"primvar values are not numeric (dtype {arr.dtype})") from exc

    if element_indices is not None:
        ei = _index_array(element_indices, "primvar indices")
        if ei.size:
            lo, hi = int(ei.min()), int(ei.max())
            if lo < 0 or hi >= arr.shape[0]:
                raise TopologyError(
                    f"primvar indices out of range: [{lo}, {hi}] for {arr.shape[0]} values"
                )
        arr = arr[ei]

    m = arr.shape[0]
    if interpolation == "constant":
        if m != 1:
            raise TopologyError(f"constant primvar needs 1 element, got {m}")
        return np.repeat(arr, n_fv, axis=0)
    if interpolation == "uniform":
        if m != c.shape[0]:
            raise TopologyError(
                f"uniform primvar needs {c.shape[0]} elements (one per face), got {m}"
            )
        return np.repeat(arr, c, axis=0)
    if interpolation in ("vertex", "varying"):
        if n_fv:
            lo, hi = int(i.min()), int(i.max())
            if lo < 0 or hi >= m:
                raise TopologyError(
                    f"{interpolation} primvar has {m} elements but faceVertexIndices "
                    f"reference point {hi if hi >= m else lo}"
                )
        return arr[i]
    if interpolation == "faceVarying":
        if m != n_fv:
            raise TopologyError(
                f"faceVarying primvar needs {n_fv} elements (one per face-vertex), got {m}"
            )
        return arr.copy() if element_indices is None else arr
    raise TopologyError(
        f"unknown primvar interpolation {interpolation!r} "
        f"(expected one of {', '.join(INTERPOLATIONS)})"
    )


# ---------------------------------------------------------------------------
# normals and areas


def face_normals(
    points: ArrayLike, counts: ArrayLike, indices: ArrayLike, flip: bool = False
) -> np.ndarray:
    """Unit Newell normal of every face, ``(F, 3)`` float32.

    Degenerate faces (zero area, fewer than 3 vertices, non-finite points)
    get (0, 0, 1).  ``flip`` negates.
    """
    c = _index_array(counts, "faceVertexCounts")
    i = _index_array(indices, "faceVertexIndices")
    p = _points_array(points)
    validate_topology(c, i, p.shape[0])
    with np.errstate(invalid="ignore", over="ignore"):
        normal = _unit_rows(_newell(p, c, i, _offsets(c)))
    if flip:
        normal = -normal
    return normal.astype(np.float32)


def smooth_normals(
    points: ArrayLike, counts: ArrayLike, indices: ArrayLike, flip: bool = False
) -> np.ndarray:
    """Area-weighted smooth normal of every point, ``(n_points, 3)`` float32.

    Each point gets the normalised sum of the unnormalised Newell normals
    (twice the area times the unit normal) of the faces using it.  Points with
    a zero sum (unused, degenerate neighbourhood) get (0, 0, 1); faces with
    non-finite points are left out, so the result is never NaN.  ``flip``
    negates.
    """
    c = _index_array(counts, "faceVertexCounts")
    i = _index_array(indices, "faceVertexIndices")
    p = _points_array(points)
    validate_topology(c, i, p.shape[0])
    n_points = p.shape[0]
    with np.errstate(invalid="ignore", over="ignore"):
        normal = _newell(p, c, i, _offsets(c))
        normal[~np.all(np.isfinite(normal), axis=1)] = 0.0
        per_fv = np.repeat(normal, c, axis=0)
        acc = np.empty((n_points, 3), dtype=np.float64)
        for k in range(3):
            acc[:, k] = np.bincount(i, weights=per_fv[:, k], minlength=n_points)
        out = _unit_rows(acc)
    if flip:
        out = -out
    return out.astype(np.float32)


def triangle_areas(points_fv: ArrayLike, tri_fv: ArrayLike) -> np.ndarray:
    """Area of each triangle, ``(T,)`` float64.

    ``points_fv`` are positions in the face-vertex domain (``points[indices]``)
    and ``tri_fv`` the triangles of a :class:`Triangulation`.
    """
    pts = _points_array(points_fv)
    t = np.asarray(tri_fv, dtype=np.int64).reshape(-1, 3)
    if t.shape[0] == 0:
        return np.zeros(0, dtype=np.float64)
    a = pts[t[:, 0]]
    cr = _cross(pts[t[:, 1]] - a, pts[t[:, 2]] - a)
    return 0.5 * np.sqrt(np.einsum("ij,ij->i", cr, cr))
