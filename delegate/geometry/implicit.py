"""Tessellation of the UsdGeom implicit prims for hdfx.

Sphere, Cube, Cylinder (and Cylinder_1), Cone, Capsule (and Capsule_1) and
Plane are turned into polygon meshes (:class:`MeshData`) that go through the
same path as UsdGeomMesh data (:mod:`hdfx.geometry.topology`).  The shapes
follow the UsdGeom schemas: centred at the origin, spine along ``axis``
("X", "Y" or "Z"), cone apex towards +axis, capsule ``height`` excluding the
caps, and Capsule_1 caps that are spheres tangent to the tapered body, so the
bounds equal the schemas' computed extents.

Faces are wound counter-clockwise seen from outside (rightHanded, USD's
default orientation).  ``normals_fv`` holds one normal per face-vertex:
smooth on curved parts, sharp at caps and cube edges.  Points are shared
between faces wherever positions coincide (the normals carry the creases), so
closed shapes are watertight by point index.

The local frame of an axis is a cyclic permutation of XYZ (Z: x, y, z;
X: y, z, x; Y: z, x, y), which keeps it right-handed.

This module is pure numpy: it must not import pxr or OpenGL, and does not read
USD; the caller passes the attribute values.  Negative or non-finite
dimensions raise ``ValueError`` (the caller warns and skips the prim).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "MeshData",
    "tessellate_sphere",
    "tessellate_cube",
    "tessellate_cylinder",
    "tessellate_cone",
    "tessellate_capsule",
    "tessellate_plane",
]

# world component of the local (u, v, w) axes, w being the prim's spine
_FRAMES = {"X": (1, 2, 0), "Y": (2, 0, 1), "Z": (0, 1, 2)}


@dataclass(frozen=True, eq=False)
class MeshData:
    """A tessellated prim.

    Attributes:
        points: ``(N, 3)`` float32 positions.
        counts: ``(F,)`` int32 vertices per face (faceVertexCounts).
        indices: ``(K,)`` int32 point index of each face-vertex (faceVertexIndices).
        normals_fv: ``(K, 3)`` float32 unit normal of each face-vertex.
    """

    points: np.ndarray
    counts: np.ndarray
    indices: np.ndarray
    normals_fv: np.ndarray


# ---------------------------------------------------------------------------
# helpers


def _dim(value: float, name: str) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0.0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return v


def _count(value: int, name: str, minimum: int) -> int:
    v = int(value)
    if v < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value!r}")
    return v


def _frame(axis: str) -> tuple[int, int, int]:
    key = str(axis).upper()
    if key not in _FRAMES:
        raise ValueError(f"axis must be 'X', 'Y' or 'Z', got {axis!r}")
    return _FRAMES[key]


class _Builder:
    """Accumulates points and faces in the local (u, v, w) frame."""

    def __init__(self) -> None:
        self._points: list[np.ndarray] = []
        self._n_points = 0
        self._faces: list[np.ndarray] = []  # (F, k) point indices
        self._normals: list[np.ndarray] = []  # (F, k, 3)

    def points(self, pts: np.ndarray) -> int:
        """Add ``(m, 3)`` points; returns the index of the first."""
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
        start = self._n_points
        self._points.append(pts)
        self._n_points += pts.shape[0]
        return start

    def faces(self, idx: np.ndarray, normals: np.ndarray) -> None:
        """Add faces of equal size: ``idx (F, k)``, ``normals (F, k, 3)``."""
        idx = np.asarray(idx, dtype=np.int64)
        self._faces.append(idx.reshape(idx.shape[0], -1))
        self._normals.append(np.asarray(normals, dtype=np.float64).reshape(idx.shape[0], -1, 3))

    def build(self, axis: str) -> MeshData:
        frame = _frame(axis)
        if not self._faces:  # e.g. a cylinder of radius 0: nothing to draw
            return MeshData(
                points=np.zeros((0, 3), np.float32),
                counts=np.zeros(0, np.int32),
                indices=np.zeros(0, np.int32),
                normals_fv=np.zeros((0, 3), np.float32),
            )
        local = np.concatenate(self._points)
        counts = np.concatenate(
            [np.full(f.shape[0], f.shape[1], dtype=np.int32) for f in self._faces]
        )
        indices = np.concatenate([f.ravel() for f in self._faces]).astype(np.int32)
        local_n = np.concatenate([n.reshape(-1, 3) for n in self._normals])
        local_n /= np.linalg.norm(local_n, axis=1, keepdims=True)
        points = np.empty_like(local)
        normals = np.empty_like(local_n)
        for j, world in enumerate(frame):
            points[:, world] = local[:, j]
            normals[:, world] = local_n[:, j]
        return MeshData(
            points=points.astype(np.float32),
            counts=counts,
            indices=indices,
            normals_fv=normals.astype(np.float32),
        )


def _latitudes(lo: float, hi: float, bands: int) -> np.ndarray:
    """``bands + 1`` angles from ``lo`` to ``hi``, one of them 0 if 0 is inside.

    Sampling the equator keeps the tessellation's bounds equal to the extent.
    """
    a = np.linspace(lo, hi, bands + 1)
    if lo < 0.0 < hi:
        if bands >= 2:
            j = 1 + int(np.argmin(np.abs(a[1:-1])))
            a[j] = 0.0
        else:
            a = np.array([lo, 0.0, hi])
    return a


def _revolve(
    b: _Builder,
    r: np.ndarray,
    w: np.ndarray,
    nr: np.ndarray,
    nw: np.ndarray,
    slices: int,
) -> list[np.ndarray]:
    """Add a surface of revolution about +w; returns each row's point indices.

    Row ``j`` of the profile is the circle of radius ``r[j]`` at height
    ``w[j]`` with outward profile normal ``(nr[j], nw[j])``; rows go from
    bottom to top.  A first or last row of radius 0 is a pole (one point, and
    triangles whose pole normal is taken at the triangle's mid angle).
    """
    phi = 2.0 * math.pi * np.arange(slices) / slices
    cos, sin = np.cos(phi), np.sin(phi)
    mid = phi + math.pi / slices
    cos_m, sin_m = np.cos(mid), np.sin(mid)
    last = len(r) - 1

    def is_pole(j: int) -> bool:
        return (j == 0 or j == last) and r[j] == 0.0

    rows: list[np.ndarray] = []
    for j in range(len(r)):
        if is_pole(j):
            rows.append(np.array([b.points(np.array([[0.0, 0.0, w[j]]]))]))
        else:
            ring = np.stack([r[j] * cos, r[j] * sin, np.full(slices, w[j])], axis=1)
            start = b.points(ring)
            rows.append(np.arange(start, start + slices))

    def ring_normals(j: int) -> np.ndarray:
        return np.stack([nr[j] * cos, nr[j] * sin, np.full(slices, nw[j])], axis=1)

    def pole_normals(j: int) -> np.ndarray:
        return np.stack([nr[j] * cos_m, nr[j] * sin_m, np.full(slices, nw[j])], axis=1)

    k0 = np.arange(slices)
    k1 = (k0 + 1) % slices
    for j in range(last):
        lo, hi = rows[j], rows[j + 1]
        if is_pole(j) and is_pole(j + 1):
            continue
        if is_pole(j):
            n_up = ring_normals(j + 1)
            idx = np.stack([np.full(slices, lo[0]), hi[k1], hi[k0]], axis=1)
            nrm = np.stack([pole_normals(j), n_up[k1], n_up[k0]], axis=1)
        elif is_pole(j + 1):
            n_lo = ring_normals(j)
            idx = np.stack([lo[k0], lo[k1], np.full(slices, hi[0])], axis=1)
            nrm = np.stack([n_lo[k0], n_lo[k1], pole_normals(j + 1)], axis=1)
        else:
            n_lo, n_up = ring_normals(j), ring_normals(j + 1)
            idx = np.stack([lo[k0], lo[k1], hi[k1], hi[k0]], axis=1)
            nrm = np.stack([n_lo[k0], n_lo[k1], n_up[k1], n_up[k0]], axis=1)
        b.faces(idx, nrm)
    return rows


def _cap(b: _Builder, ring: np.ndarray, w: float, top: bool) -> None:
    """Close ``ring`` at height ``w`` with a flat fan facing +w (top) or -w."""
    slices = ring.shape[0]
    centre = b.points(np.array([[0.0, 0.0, w]]))
    k0 = np.arange(slices)
    k1 = (k0 + 1) % slices
    c = np.full(slices, centre)
    idx = np.stack([c, ring[k0], ring[k1]] if top else [c, ring[k1], ring[k0]], axis=1)
    nrm = np.broadcast_to(np.array([0.0, 0.0, 1.0 if top else -1.0]), (slices, 3, 3))
    b.faces(idx, nrm)


# ---------------------------------------------------------------------------
# the prims


def tessellate_sphere(
    radius: float, axis: str = "Z", slices: int = 32, stacks: int = 16
) -> MeshData:
    """UsdGeomSphere: a UV sphere of ``radius`` centred at the origin.

    UsdGeomSphere has no axis attribute; ``axis`` only picks the poles' axis.
    ``stacks`` latitude bands (triangles at the poles) by ``slices`` longitudes.
    """
    radius = _dim(radius, "radius")
    slices = _count(slices, "slices", 3)
    stacks = _count(stacks, "stacks", 2)
    alpha = _latitudes(-0.5 * math.pi, 0.5 * math.pi, stacks)
    nr, nw = np.cos(alpha), np.sin(alpha)
    nr[0] = nr[-1] = 0.0
    nw[0], nw[-1] = -1.0, 1.0
    b = _Builder()
    _revolve(b, radius * nr, radius * nw, nr, nw, slices)
    return b.build(axis)


def tessellate_cube(size: float) -> MeshData:
    """UsdGeomCube: 6 quads, centred at the origin, edge length ``size``."""
    h = 0.5 * _dim(size, "size")
    corner = np.array(
        [[(k & 1) * 2 - 1, ((k >> 1) & 1) * 2 - 1, ((k >> 2) & 1) * 2 - 1] for k in range(8)],
        dtype=np.float64,
    )
    faces = np.array(
        [
            [1, 3, 7, 5],  # +X
            [0, 4, 6, 2],  # -X
            [2, 6, 7, 3],  # +Y
            [0, 1, 5, 4],  # -Y
            [4, 5, 7, 6],  # +Z
            [0, 2, 3, 1],  # -Z
        ]
    )
    normals = np.array(
        [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.float64
    )
    b = _Builder()
    b.points(corner * h)
    b.faces(faces, np.repeat(normals[:, None, :], 4, axis=1))
    return b.build("Z")


def tessellate_cylinder(
    radius_bottom: float,
    radius_top: float,
    height: float,
    axis: str = "Z",
    slices: int = 32,
    caps: bool = True,
) -> MeshData:
    """UsdGeomCylinder / Cylinder_1: a (tapered) cylinder along ``axis``.

    The bottom circle (``radius_bottom``) is at ``-height / 2``, the top one
    at ``+height / 2``.  For UsdGeomCylinder pass ``radius`` twice.  The side
    is smooth, the caps flat with sharp edges; an end of radius 0 is a point
    (no cap), as for a cone.
    """
    rb = _dim(radius_bottom, "radius_bottom")
    rt = _dim(radius_top, "radius_top")
    h = _dim(height, "height")
    slices = _count(slices, "slices", 3)
    theta = math.atan2(rb - rt, h)  # tilt of the side's normal towards +w
    r = np.array([rb, rt])
    w = np.array([-0.5 * h, 0.5 * h])
    nr = np.full(2, math.cos(theta))
    nw = np.full(2, math.sin(theta))
    b = _Builder()
    rows = _revolve(b, r, w, nr, nw, slices)
    if caps:
        if rb > 0.0:
            _cap(b, rows[0], -0.5 * h, top=False)
        if rt > 0.0:
            _cap(b, rows[1], 0.5 * h, top=True)
    return b.build(axis)


def tessellate_cone(radius: float, height: float, axis: str = "Z", slices: int = 32) -> MeshData:
    """UsdGeomCone: apex at ``+height / 2`` along ``axis``, base at ``-height / 2``."""
    return tessellate_cylinder(radius, 0.0, height, axis=axis, slices=slices, caps=True)


def tessellate_capsule(
    radius_bottom: float,
    radius_top: float,
    height: float,
    axis: str = "Z",
    slices: int = 32,
    stacks: int = 8,
) -> MeshData:
    """UsdGeomCapsule / Capsule_1: a body of length ``height`` between two caps.

    For UsdGeomCapsule pass ``radius`` twice: hemispheres on a cylinder.  For
    Capsule_1 with different radii the body tapers from ``radius_bottom`` at
    ``-height / 2`` to ``radius_top`` at ``+height / 2`` and each cap is the
    part of the sphere tangent to the body at its rim (so the larger cap is
    more than a hemisphere), as in UsdGeom's extent computation.  ``stacks``
    latitude bands per cap; the whole surface is smooth.
    """
    rb = _dim(radius_bottom, "radius_bottom")
    rt = _dim(radius_top, "radius_top")
    h = _dim(height, "height")
    slices = _count(slices, "slices", 3)
    stacks = _count(stacks, "stacks", 1)
    # tilt of the body's normal; a zero-length body has plain hemispheres
    theta = math.atan((rb - rt) / h) if h > 0.0 else 0.0
    sec = 1.0 / math.cos(theta)
    sphere_b, sphere_t = rb * sec, rt * sec
    centre_b = -0.5 * h - sphere_b * math.sin(theta)
    centre_t = 0.5 * h - sphere_t * math.sin(theta)

    a_b = _latitudes(-0.5 * math.pi, theta, stacks)
    a_t = _latitudes(theta, 0.5 * math.pi, stacks)
    nr = np.concatenate([np.cos(a_b), np.cos(a_t)])
    nw = np.concatenate([np.sin(a_b), np.sin(a_t)])
    nr[0] = nr[-1] = 0.0
    nw[0], nw[-1] = -1.0, 1.0
    n_b = a_b.shape[0]  # rows of the bottom cap, its rim last
    radius = np.where(np.arange(nr.shape[0]) < n_b, sphere_b, sphere_t)
    centre = np.where(np.arange(nr.shape[0]) < n_b, centre_b, centre_t)
    r = radius * nr
    w = centre + radius * nw
    # the rims: exactly the body's ends
    r[n_b - 1], w[n_b - 1] = rb, -0.5 * h
    r[n_b], w[n_b] = rt, 0.5 * h
    b = _Builder()
    _revolve(b, r, w, nr, nw, slices)
    return b.build(axis)


def tessellate_plane(
    width: float, length: float, axis: str = "Z", double_sided: bool = False
) -> MeshData:
    """UsdGeomPlane: one quad facing +axis, centred at the origin.

    As in the schema, ``width`` runs along X for axis Z or Y and along Z for
    axis X; ``length`` runs along Y for axis Z or X and along Z for axis Y.

    ``double_sided=True`` adds a second, reversed quad (normals -axis) so the
    plane shows from both sides even with back-face culling.  The delegate
    normally renders the prim's ``doubleSided`` by not culling (as for any
    gprim) and should then leave this False, which avoids two coincident
    faces.
    """
    wd = _dim(width, "width")
    ln = _dim(length, "length")
    key = str(axis).upper()
    _frame(key)
    w_axis = {"Z": 0, "Y": 0, "X": 2}[key]
    l_axis = {"Z": 1, "X": 1, "Y": 2}[key]
    n_axis = "XYZ".index(key)
    e_w, e_l, e_n = np.eye(3)[w_axis], np.eye(3)[l_axis], np.eye(3)[n_axis]
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
    pts = (corners[:, :1] * 0.5 * wd) * e_w + (corners[:, 1:] * 0.5 * ln) * e_l
    order = np.arange(4)
    if np.dot(np.cross(e_w, e_l), e_n) < 0.0:
        order = order[::-1]
    counts = [4]
    indices = list(order)
    normals = [e_n] * 4
    if double_sided:
        counts.append(4)
        indices.extend(order[::-1])
        normals.extend([-e_n] * 4)
    return MeshData(
        points=pts.astype(np.float32),
        counts=np.asarray(counts, dtype=np.int32),
        indices=np.asarray(indices, dtype=np.int32),
        normals_fv=np.asarray(normals, dtype=np.float32),
    )
