"""Tests of hdfx.geometry.topology: validation, triangulation, primvars, normals."""

from __future__ import annotations

import numpy as np
import pytest

from hdfx.geometry.topology import (
    TopologyError,
    Triangulation,
    expand_primvar,
    face_normals,
    smooth_normals,
    triangle_areas,
    triangulate,
    validate_topology,
)

# ---------------------------------------------------------------------------
# helpers


def shoelace(poly2d: np.ndarray) -> float:
    x, y = poly2d[:, 0], poly2d[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def inside(poly2d: np.ndarray, pt: np.ndarray) -> bool:
    """Even-odd ray casting."""
    x, y = pt
    result = False
    n = len(poly2d)
    for k in range(n):
        x0, y0 = poly2d[k]
        x1, y1 = poly2d[(k + 1) % n]
        if (y0 > y) != (y1 > y):
            xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
            if xc > x:
                result = not result
    return result


def signed_areas_2d(p2: np.ndarray, tri: np.ndarray) -> np.ndarray:
    ab = p2[tri[:, 1]] - p2[tri[:, 0]]
    ac = p2[tri[:, 2]] - p2[tri[:, 0]]
    return 0.5 * (ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0])


def signed_areas_3d(p3: np.ndarray, tri: np.ndarray, normal: np.ndarray) -> np.ndarray:
    a, b, c = p3[tri[:, 0]], p3[tri[:, 1]], p3[tri[:, 2]]
    return 0.5 * np.cross(b - a, c - a) @ normal


def rotation(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def star(points: int = 5, outer: float = 1.0, inner: float = 0.4) -> np.ndarray:
    k = np.arange(2 * points)
    r = np.where(k % 2 == 0, outer, inner)
    a = 0.5 * np.pi + k * np.pi / points
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


L_SHAPE = np.array([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], float)
U_SHAPE = np.array([(0, 0), (3, 0), (3, 3), (2, 3), (2, 1), (1, 1), (1, 3), (0, 3)], float)
STAR = star()
# a comb: many reflex vertices, and fan triangulation from most vertices overlaps
COMB = np.array(
    [(0, 0), (7, 0), (7, 3), (6, 3), (6, 1), (5, 1), (5, 3), (4, 3), (4, 1), (3, 1), (3, 3),
     (2, 3), (2, 1), (1, 1), (1, 3), (0, 3)],
    float,
)
# an L with extra collinear vertices on its edges and a duplicated vertex
L_COLLINEAR = np.array(
    [(0, 0), (1, 0), (2, 0), (2, 1), (1.5, 1), (1, 1), (1, 1), (1, 2), (0, 2), (0, 1)], float
)

DART = np.array([(0, 0), (2, 1), (0, 2), (0.5, 1)], float)  # a concave quad

CONCAVE = {
    "dart": DART,
    "L": L_SHAPE,
    "U": U_SHAPE,
    "star": STAR,
    "comb": COMB,
    "L-collinear-duplicate": L_COLLINEAR,
    "star-12": star(12, 2.0, 0.5),
}


def check_polygon(poly2d: np.ndarray, seed: int | None, start: int) -> None:
    """Triangulate ``poly2d`` (rotated to start at ``start``, optionally placed in 3D)."""
    poly = np.roll(poly2d, -start, axis=0)
    n = len(poly)
    p3 = np.column_stack([poly, np.zeros(n)])
    normal = np.array([0.0, 0.0, 1.0])
    if seed is not None:
        rot = rotation(seed)
        p3 = p3 @ rot.T + np.array([10.0, -5.0, 3.0])
        normal = rot @ normal
    tri = triangulate([n], np.arange(n), p3)
    assert tri.tri_fv.shape == (n - 2, 3)
    assert tri.tri_fv.dtype == np.int32 and tri.tri_face.dtype == np.int32
    assert np.all(tri.tri_face == 0)
    area = triangle_areas(p3, tri.tri_fv).sum()
    assert area == pytest.approx(shoelace(poly), rel=1e-9)
    signed = signed_areas_3d(p3, tri.tri_fv, normal)
    # CCW w.r.t. the face normal (zero-area slivers at collinear points allowed)
    assert np.all(signed > -1e-9)
    for t, s in zip(tri.tri_fv, signed):
        if s > 1e-9:
            assert inside(poly, poly[t].mean(axis=0)), f"triangle {t} outside the polygon"


# ---------------------------------------------------------------------------
# validation


def test_validate_topology_accepts_good_mesh() -> None:
    validate_topology([3, 4, 0], [0, 1, 2, 0, 2, 3, 1], 4)
    validate_topology([], [], 0)


@pytest.mark.parametrize(
    "counts, indices, n_points, message",
    [
        ([3, -1, 4], [0, 1, 2], 3, "negative"),
        ([3, 3], [0, 1, 2, 0, 1], 3, "sum of faceVertexCounts (6) != len(faceVertexIndices) (5)"),
        ([4], [0, 57, 2, 1], 40, "faceVertexIndices out of range: max 57 >= 40 points"),
        ([3], [0, -2, 1], 3, "faceVertexIndices out of range: min -2 < 0"),
        ([[3]], [0, 1, 2], 3, "one-dimensional"),
    ],
)
def test_validate_topology_errors(counts, indices, n_points, message) -> None:
    with pytest.raises(TopologyError) as err:
        validate_topology(counts, indices, n_points)
    assert message in str(err.value)
    assert isinstance(err.value, ValueError)


def test_triangulate_validates() -> None:
    with pytest.raises(TopologyError, match="max 9 >= 4 points"):
        triangulate([4], [0, 1, 2, 9], np.zeros((4, 3)))


# ---------------------------------------------------------------------------
# triangulation


def test_convex_fan_and_winding() -> None:
    # a CCW hexagon seen from +Z
    a = np.linspace(0, 2 * np.pi, 6, endpoint=False)
    p = np.column_stack([np.cos(a), np.sin(a), np.zeros(6)])
    tri = triangulate([6], np.arange(6), p)
    assert tri.tri_fv.tolist() == [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]]
    assert np.all(signed_areas_3d(p, tri.tri_fv, np.array([0, 0, 1.0])) > 0)
    assert triangle_areas(p, tri.tri_fv).sum() == pytest.approx(1.5 * np.sqrt(3))


@pytest.mark.parametrize("name", sorted(CONCAVE))
def test_concave_polygons_in_plane(name: str) -> None:
    poly = CONCAVE[name]
    for start in range(len(poly)):
        check_polygon(poly, None, start)


@pytest.mark.parametrize("name", sorted(CONCAVE))
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_concave_polygons_in_3d(name: str, seed: int) -> None:
    poly = CONCAVE[name]
    for start in range(0, len(poly), 3):
        check_polygon(poly, seed, start)


def test_concave_polygon_clockwise_keeps_winding() -> None:
    # The same L wound clockwise faces -Z: its triangles must too.
    poly = L_SHAPE[::-1]
    for start in range(len(poly)):
        q = np.roll(poly, -start, axis=0)
        p3 = np.column_stack([q, np.zeros(len(q))])
        tri = triangulate([len(q)], np.arange(len(q)), p3)
        s = signed_areas_2d(q, tri.tri_fv)
        assert np.all(s < 0)
        assert -s.sum() == pytest.approx(3.0)


def test_large_concave_polygon() -> None:
    poly = star(100, 3.0, 1.0)
    check_polygon(poly, 7, 1)


def test_mixed_mesh_face_bookkeeping() -> None:
    # faces: tri, quad, degenerate (2), empty, L-hexagon, pentagon
    pts = np.array(
        [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0), (2, 1, 0), (1, 2, 0), (0, 2, 0)],
        float,
    )
    counts = [3, 4, 2, 0, 6, 5]
    indices = [0, 1, 2] + [0, 1, 2, 3] + [0, 1] + [] + [0, 4, 5, 2, 6, 7] + [0, 1, 4, 5, 2]
    tri = triangulate(counts, indices, pts)
    assert tri.face_offsets.tolist() == [0, 3, 7, 9, 9, 15]
    assert tri.face_offsets.dtype == np.int64
    assert tri.tri_face.tolist() == [0, 1, 1, 4, 4, 4, 4, 5, 5, 5]
    assert tri.n_triangles == 10 and tri.n_faces == 6
    # every triangle uses face-vertices of its own face
    for t, f in zip(tri.tri_fv, tri.tri_face):
        lo, hi = tri.face_offsets[f], tri.face_offsets[f] + counts[f]
        assert np.all((t >= lo) & (t < hi))
    pfv = pts[np.asarray(indices)]
    areas = triangle_areas(pfv, tri.tri_fv)
    per_face = np.bincount(tri.tri_face, weights=areas, minlength=6)
    assert per_face.tolist() == pytest.approx([0.5, 1.0, 0.0, 0.0, 3.0, 1.5])
    # the pentagon has a collinear vertex, so one fan triangle has zero area
    assert np.all(signed_areas_3d(pfv, tri.tri_fv, np.array([0, 0, 1.0])) >= 0)


def grid(nx: int, ny: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    xs, ys = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1), indexing="ij")
    pts = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)]).astype(np.float32)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    i, j = i.ravel(), j.ravel()

    def vid(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return a * (ny + 1) + b

    quads = np.stack([vid(i, j), vid(i + 1, j), vid(i + 1, j + 1), vid(i, j + 1)], axis=1)
    return pts, np.full(len(quads), 4, np.int32), quads.ravel().astype(np.int32)


def test_many_concave_quads() -> None:
    # a strip of darts, each rotated so that the reflex corner moves around
    rng = np.random.default_rng(5)
    pts, counts, indices = [], [], []
    for k in range(200):
        start = k % 4
        q = np.roll(DART, -start, axis=0) * rng.uniform(0.5, 2.0) + [3.0 * k, 0.0]
        indices.extend(range(len(pts) * 4, len(pts) * 4 + 4))
        pts.append(np.column_stack([q, np.zeros(4)]))
        counts.append(4)
    p3 = np.concatenate(pts) @ rotation(3).T
    tri = triangulate(counts, indices, p3)
    normal = rotation(3)[:, 2]
    s = signed_areas_3d(p3, tri.tri_fv, normal)
    assert np.all(s > 0)
    area = np.bincount(tri.tri_face, weights=triangle_areas(p3, tri.tri_fv))
    expected = [shoelace(np.concatenate(pts)[4 * f : 4 * f + 4, :2]) for f in range(200)]
    np.testing.assert_allclose(area, expected, rtol=1e-9)


def test_hole_indices() -> None:
    pts, counts, indices = grid(4, 4)
    full = triangulate(counts, indices, pts)
    assert triangle_areas(pts[indices], full.tri_fv).sum() == pytest.approx(16.0)
    holes = [0, 5, 7, 99, -1]  # out-of-range entries are ignored
    tri = triangulate(counts, indices, pts, hole_indices=holes)
    assert triangle_areas(pts[indices], tri.tri_fv).sum() == pytest.approx(13.0)
    assert tri.n_triangles == 26
    assert not np.isin(tri.tri_face, [0, 5, 7]).any()
    assert tri.face_offsets.shape == (16,)


def test_flip_reverses_winding_keeps_area() -> None:
    pts, counts, indices = grid(3, 2)
    counts = np.concatenate([counts, [6]])
    l_pts = np.column_stack([L_SHAPE + 10.0, np.zeros(6)])
    pts = np.concatenate([pts, l_pts]).astype(np.float64)
    indices = np.concatenate([indices, np.arange(12, 18)])
    a = triangulate(counts, indices, pts)
    b = triangulate(counts, indices, pts, flip=True)
    pfv = pts[indices]
    z = np.array([0.0, 0.0, 1.0])
    sa, sb = signed_areas_3d(pfv, a.tri_fv, z), signed_areas_3d(pfv, b.tri_fv, z)
    assert np.all(sa > 0) and np.all(sb < 0)
    np.testing.assert_allclose(sb, -sa)
    assert triangle_areas(pfv, b.tri_fv).sum() == pytest.approx(6.0 + 3.0)
    np.testing.assert_array_equal(np.sort(a.tri_fv, axis=1), np.sort(b.tri_fv, axis=1))
    np.testing.assert_array_equal(a.tri_face, b.tri_face)


@pytest.mark.parametrize(
    "poly",
    [
        np.array([(0, 0), (1, 0), (2, 0), (3, 0), (1.5, 0)], float),  # all collinear
        np.zeros((6, 2)),  # all the same point
        np.array([(0, 0), (1, 1), (1, 0), (0, 1)], float),  # bow tie
        np.array([(0, 0), (2, 0), (2, 0), (2, 2), (1, 1), (1, 1), (0, 2)], float),  # duplicates
        np.array([(0, 0), (2, 0), (2, 2), (1, 2), (1, 3), (1, 2), (0, 2)], float),  # spike
        np.array([(0, 0), (4, 0), (4, 4), (0, 4), (0, 0), (1, 1), (1, 3), (3, 3), (3, 1), (1, 1)],
                 float),  # square with a square hole through a bridge (CW inner loop)
    ],
)
def test_degenerate_polygons_terminate(poly: np.ndarray) -> None:
    n = len(poly)
    p3 = np.column_stack([poly, np.zeros(n)])
    tri = triangulate([n], np.arange(n), p3)
    assert tri.tri_fv.shape == (n - 2, 3)
    assert tri.tri_fv.min() >= 0 and tri.tri_fv.max() < n
    assert np.all(np.isfinite(triangle_areas(p3, tri.tri_fv)))


def test_keyhole_polygon_area() -> None:
    # outer square 4x4 minus inner square 2x2, joined by a zero-width bridge
    poly = np.array(
        [(0, 0), (4, 0), (4, 4), (0, 4), (0, 0), (1, 1), (1, 3), (3, 3), (3, 1), (1, 1)], float
    )
    n = len(poly)
    p3 = np.column_stack([poly, np.zeros(n)])
    tri = triangulate([n], np.arange(n), p3)
    s = signed_areas_3d(p3, tri.tri_fv, np.array([0, 0, 1.0]))
    assert s.sum() == pytest.approx(12.0)
    assert np.all(s > -1e-9)


def test_non_finite_points_do_not_crash() -> None:
    pts, counts, indices = grid(2, 2)
    pts = pts.astype(np.float64)
    pts[4] = [np.nan, 0.0, np.inf]
    tri = triangulate(counts, indices, pts)
    assert tri.n_triangles == 8
    n = smooth_normals(pts, counts, indices)
    assert np.all(np.isfinite(n))
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, rtol=1e-6)
    # the corner point 0 only touches the face with the bad point: default normal
    np.testing.assert_allclose(n[0], [0, 0, 1])
    fn = face_normals(pts, counts, indices)
    assert np.all(np.isfinite(fn))


def test_empty_mesh() -> None:
    tri = triangulate([], [], np.zeros((0, 3)))
    assert tri.tri_fv.shape == (0, 3) and tri.tri_face.shape == (0,)
    assert smooth_normals(np.zeros((2, 3)), [], []).tolist() == [[0, 0, 1], [0, 0, 1]]


def test_many_quads_vectorised_matches_general_path() -> None:
    # more distinct face sizes than the grouped path handles -> ring path
    rng = np.random.default_rng(0)
    sizes = np.arange(3, 23)
    polys = []
    for n in sizes:
        a = np.sort(rng.uniform(0, 2 * np.pi, n))
        r = rng.uniform(0.3, 1.0, n)  # random star-shaped (often concave)
        polys.append(np.column_stack([r * np.cos(a), r * np.sin(a)]))
    pts = np.concatenate([np.column_stack([p, np.zeros(len(p))]) for p in polys])
    counts = np.array([len(p) for p in polys])
    tri = triangulate(counts, np.arange(len(pts)), pts)
    areas = np.bincount(tri.tri_face, weights=triangle_areas(pts, tri.tri_fv), minlength=len(polys))
    np.testing.assert_allclose(areas, [shoelace(p) for p in polys], rtol=1e-9)
    s = signed_areas_3d(pts, tri.tri_fv, np.array([0, 0, 1.0]))
    assert np.all(s > -1e-12)


# ---------------------------------------------------------------------------
# primvars

TWO_QUADS_COUNTS = np.array([4, 4])
TWO_QUADS_INDICES = np.array([0, 1, 4, 3, 1, 2, 5, 4])
TWO_QUADS_POINTS = np.array(
    [(0, 0, 0), (1, 0, 0), (2, 0, 0), (0, 1, 0), (1, 1, 0), (2, 1, 0)], float
)


@pytest.fixture
def two_quads() -> Triangulation:
    return triangulate(TWO_QUADS_COUNTS, TWO_QUADS_INDICES, TWO_QUADS_POINTS)


def expand(values, interpolation, tri, element_indices=None):
    return expand_primvar(
        values, interpolation, TWO_QUADS_COUNTS, TWO_QUADS_INDICES, tri, element_indices
    )


def test_expand_constant(two_quads) -> None:
    out = expand([[0.25, 0.5, 0.75]], "constant", two_quads)
    assert out.shape == (8, 3) and out.dtype == np.float32
    assert np.all(out == np.float32([0.25, 0.5, 0.75]))
    out = expand([7.0, 3.0], "constant", two_quads, element_indices=[1])
    assert out.shape == (8, 1) and np.all(out == 3.0)


def test_expand_uniform(two_quads) -> None:
    out = expand([[1, 0, 0], [0, 1, 0]], "uniform", two_quads)
    assert out.dtype == np.int32
    assert out.tolist() == [[1, 0, 0]] * 4 + [[0, 1, 0]] * 4
    out = expand(np.array([10.0, 20.0, 30.0]), "uniform", two_quads, element_indices=[2, 0])
    assert out[:, 0].tolist() == [30.0] * 4 + [10.0] * 4


@pytest.mark.parametrize("interpolation", ["vertex", "varying"])
def test_expand_vertex(two_quads, interpolation) -> None:
    out = expand(TWO_QUADS_POINTS, interpolation, two_quads)
    assert out.shape == (8, 3) and out.dtype == np.float32
    np.testing.assert_array_equal(out, TWO_QUADS_POINTS[TWO_QUADS_INDICES])
    # indexed: 6 points share 2 values
    out = expand([0.0, 1.0], interpolation, two_quads, element_indices=[0, 0, 0, 1, 1, 1])
    assert out[:, 0].tolist() == [0, 0, 1, 1, 0, 0, 1, 1]


def test_expand_face_varying(two_quads) -> None:
    uv = np.arange(16, dtype=np.float64).reshape(8, 2)
    out = expand(uv, "faceVarying", two_quads)
    assert out.dtype == np.float32
    np.testing.assert_array_equal(out, uv)
    out[0, 0] = -1.0  # the result is not a view of the input
    assert uv[0, 0] == 0.0
    out = expand([5.0, 6.0], "faceVarying", two_quads, element_indices=[0, 1] * 4)
    assert out[:, 0].tolist() == [5, 6] * 4


def test_expand_scalar_and_matrix_shapes(two_quads) -> None:
    assert expand(np.arange(6), "vertex", two_quads).shape == (8, 1)
    assert expand(np.float32(2.0), "constant", two_quads).shape == (8, 1)
    mats = np.stack([np.eye(4) * k for k in range(6)])
    out = expand(mats, "vertex", two_quads)
    assert out.shape == (8, 16) and out[2, 0] == 4.0
    assert expand([True, False], "uniform", two_quads).dtype == np.int32


@pytest.mark.parametrize(
    "values, interpolation, element_indices, message",
    [
        ([1.0, 2.0], "constant", None, "constant primvar needs 1 element, got 2"),
        ([1.0, 2.0, 3.0], "uniform", None, "uniform primvar needs 2 elements"),
        ([1.0] * 5, "vertex", None, "vertex primvar has 5 elements"),
        ([1.0] * 4, "varying", None, "varying primvar has 4 elements"),
        ([1.0] * 7, "faceVarying", None, "faceVarying primvar needs 8 elements"),
        ([1.0, 2.0], "faceVarying", [0, 1] * 3, "faceVarying primvar needs 8 elements"),
        ([1.0, 2.0], "vertex", [0, 1, 2, 0, 1, 0], "primvar indices out of range"),
        ([1.0, 2.0], "uniform", [0, -1], "primvar indices out of range"),
        ([1.0], "perPoint", None, "unknown primvar interpolation 'perPoint'"),
        (["a"], "constant", None, "not numeric"),
    ],
)
def test_expand_errors(two_quads, values, interpolation, element_indices, message) -> None:
    with pytest.raises(TopologyError) as err:
        expand(values, interpolation, two_quads, element_indices)
    assert message in str(err.value)


def test_expand_rejects_mismatched_triangulation(two_quads) -> None:
    with pytest.raises(TopologyError, match="faces"):
        expand_primvar([1.0], "constant", [4, 4, 3], TWO_QUADS_INDICES, two_quads)


# ---------------------------------------------------------------------------
# normals

CUBE_POINTS = np.array(
    [[(k & 1) * 2 - 1, ((k >> 1) & 1) * 2 - 1, ((k >> 2) & 1) * 2 - 1] for k in range(8)], float
)
CUBE_FACES = np.array(
    [[1, 3, 7, 5], [0, 4, 6, 2], [2, 6, 7, 3], [0, 1, 5, 4], [4, 5, 7, 6], [0, 2, 3, 1]]
)


def test_smooth_normals_cube_corners() -> None:
    n = smooth_normals(CUBE_POINTS, [4] * 6, CUBE_FACES.ravel())
    assert n.shape == (8, 3) and n.dtype == np.float32
    np.testing.assert_allclose(n, CUBE_POINTS / np.sqrt(3.0), atol=1e-6)
    flipped = smooth_normals(CUBE_POINTS, [4] * 6, CUBE_FACES.ravel(), flip=True)
    np.testing.assert_allclose(flipped, -n)


def test_face_normals_cube() -> None:
    fn = face_normals(CUBE_POINTS * 5.0, [4] * 6, CUBE_FACES.ravel())
    expected = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
    np.testing.assert_allclose(fn, expected, atol=1e-7)
    np.testing.assert_allclose(
        face_normals(CUBE_POINTS, [4] * 6, CUBE_FACES.ravel(), flip=True), -np.array(expected)
    )


def test_smooth_normals_flat_grid() -> None:
    pts, counts, indices = grid(5, 3)
    rot = rotation(11)
    tilted = pts @ rot.T + 100.0
    n = smooth_normals(tilted, counts, indices)
    np.testing.assert_allclose(n, np.tile(rot[:, 2], (len(pts), 1)), atol=1e-5)


def test_smooth_normals_area_weighted() -> None:
    # a big triangle in z=0 and a small one in x=0 share the edge (0,0,0)-(0,1,0)
    pts = np.array([(0, 0, 0), (0, 1, 0), (-3, 0, 0), (0, 0, 1)], float)
    counts, indices = [3, 3], [0, 1, 2, 0, 1, 3]
    fn = face_normals(pts, counts, indices)
    np.testing.assert_allclose(fn, [[0, 0, 1], [1, 0, 0]], atol=1e-7)
    n = smooth_normals(pts, counts, indices)
    expected = np.array([1.0 * 0.5, 0.0, 3.0 * 0.5])
    np.testing.assert_allclose(n[0], expected / np.linalg.norm(expected), atol=1e-6)
    np.testing.assert_allclose(n[2], [0, 0, 1], atol=1e-7)
    np.testing.assert_allclose(n[3], [1, 0, 0], atol=1e-7)


def test_smooth_normals_degenerate() -> None:
    pts = np.ones((4, 3)) * 3.0
    n = smooth_normals(pts, [4], [0, 1, 2, 3])
    assert np.all(np.isfinite(n))
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)
    # unused point, lines and points as faces
    n = smooth_normals(TWO_QUADS_POINTS, [2, 1], [0, 1, 2])
    np.testing.assert_allclose(n, np.tile([0, 0, 1.0], (6, 1)))


def test_triangle_areas() -> None:
    p = np.array([(0, 0, 0), (2, 0, 0), (0, 3, 0), (0, 0, 4)], float)
    np.testing.assert_allclose(triangle_areas(p, [[0, 1, 2], [0, 1, 3], [0, 0, 1]]), [3, 4, 0])
    assert triangle_areas(p, np.zeros((0, 3), int)).shape == (0,)
