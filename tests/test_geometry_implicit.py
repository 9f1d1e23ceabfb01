"""Tests of hdfx.geometry.implicit against the UsdGeom schemas' extents."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from hdfx.geometry.implicit import (
    MeshData,
    tessellate_capsule,
    tessellate_cone,
    tessellate_cube,
    tessellate_cylinder,
    tessellate_plane,
    tessellate_sphere,
)
from hdfx.geometry.topology import face_normals, triangle_areas, triangulate

pxr = pytest.importorskip("pxr")
from pxr import Usd, UsdGeom  # noqa: E402

AXES = ["X", "Y", "Z"]


# ---------------------------------------------------------------------------
# helpers


def usd_extent(schema: str, **attrs: object) -> np.ndarray:
    """The extent UsdGeom computes for an implicit prim with these attributes."""
    stage = Usd.Stage.CreateInMemory()
    prim = getattr(UsdGeom, schema).Define(stage, "/p")
    for name, value in attrs.items():
        prim.GetPrim().GetAttribute(name).Set(value)
    extent = UsdGeom.Boundable.ComputeExtentFromPlugins(prim, Usd.TimeCode.Default())
    assert extent is not None
    return np.array([list(extent[0]), list(extent[1])], dtype=np.float64)


def bounds(mesh: MeshData) -> np.ndarray:
    return np.stack([mesh.points.min(axis=0), mesh.points.max(axis=0)]).astype(np.float64)


def check_mesh_arrays(mesh: MeshData) -> None:
    assert mesh.points.dtype == np.float32 and mesh.points.shape[1] == 3
    assert mesh.counts.dtype == np.int32 and mesh.indices.dtype == np.int32
    assert mesh.normals_fv.dtype == np.float32
    assert mesh.normals_fv.shape == (mesh.indices.shape[0], 3)
    assert int(mesh.counts.sum()) == mesh.indices.shape[0]
    assert mesh.indices.min() >= 0 and mesh.indices.max() < mesh.points.shape[0]
    np.testing.assert_allclose(np.linalg.norm(mesh.normals_fv, axis=1), 1.0, atol=1e-6)


def surface_area(mesh: MeshData) -> float:
    tri = triangulate(mesh.counts, mesh.indices, mesh.points)
    return float(triangle_areas(mesh.points[mesh.indices], tri.tri_fv).sum())


def signed_volume(mesh: MeshData) -> float:
    tri = triangulate(mesh.counts, mesh.indices, mesh.points)
    p = mesh.points[mesh.indices].astype(np.float64)
    a, b, c = p[tri.tri_fv[:, 0]], p[tri.tri_fv[:, 1]], p[tri.tri_fv[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def assert_watertight(mesh: MeshData) -> None:
    """Every directed edge appears once and its reverse once: closed, consistently wound."""
    edges: Counter[tuple[int, int]] = Counter()
    start = 0
    for n in mesh.counts:
        face = mesh.indices[start : start + n].tolist()
        start += n
        for k in range(n):
            edges[(face[k], face[(k + 1) % n])] += 1
    assert all(v == 1 for v in edges.values()), "an edge is used twice in one direction"
    assert all(edges[(b, a)] == 1 for (a, b) in edges), "an edge has no opposite"


def assert_outward(mesh: MeshData, centre_of) -> None:
    """Face windings and face-vertex normals point away from the interior."""
    fn = face_normals(mesh.points, mesh.counts, mesh.indices).astype(np.float64)
    face = np.repeat(np.arange(len(mesh.counts)), mesh.counts)
    pfv = mesh.points[mesh.indices].astype(np.float64)
    tri = triangulate(mesh.counts, mesh.indices, mesh.points)
    area = np.bincount(
        tri.tri_face, weights=triangle_areas(pfv, tri.tri_fv), minlength=len(mesh.counts)
    )
    real = area[face] > 1e-9
    # the face-vertex normals agree with the winding
    assert np.all(np.einsum("ij,ij->i", fn[face], mesh.normals_fv)[real] > 0.0)
    # and point outwards
    outward = pfv - centre_of(pfv)
    assert np.all(np.einsum("ij,ij->i", mesh.normals_fv, outward) > 0.0)


def origin(p: np.ndarray) -> np.ndarray:
    return np.zeros_like(p)


def axis_vector(axis: str) -> np.ndarray:
    return np.eye(3)[AXES.index(axis)]


# ---------------------------------------------------------------------------
# sphere


@pytest.mark.parametrize("axis", AXES)
def test_sphere_bounds_match_extent(axis: str) -> None:
    mesh = tessellate_sphere(1.7, axis=axis)
    check_mesh_arrays(mesh)
    np.testing.assert_allclose(bounds(mesh), usd_extent("Sphere", radius=1.7), atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(mesh.points, axis=1), 1.7, rtol=1e-6)


def test_sphere_area_volume_and_normals() -> None:
    r = 2.5
    mesh = tessellate_sphere(r)
    assert surface_area(mesh) == pytest.approx(4.0 * math.pi * r * r, rel=0.02)
    assert signed_volume(mesh) == pytest.approx(4.0 / 3.0 * math.pi * r**3, rel=0.03)
    assert_watertight(mesh)
    assert_outward(mesh, origin)
    # smooth everywhere: normals are the unit position vectors
    pfv = mesh.points[mesh.indices]
    np.testing.assert_allclose(mesh.normals_fv, pfv / r, atol=1e-5)
    assert len(mesh.counts) == 32 * 16
    assert sorted(set(mesh.counts.tolist())) == [3, 4]


def test_sphere_odd_stacks_keeps_equator() -> None:
    mesh = tessellate_sphere(1.0, slices=12, stacks=5)
    np.testing.assert_allclose(bounds(mesh), [[-1, -1, -1], [1, 1, 1]], atol=1e-6)
    assert_watertight(mesh)


def test_sphere_axis_moves_poles() -> None:
    mesh = tessellate_sphere(1.0, axis="X", slices=8, stacks=4)
    valence = np.bincount(mesh.indices, minlength=len(mesh.points))
    poles = mesh.points[valence == 8]
    np.testing.assert_allclose(np.sort(poles[:, 0]), [-1, 1], atol=1e-6)


# ---------------------------------------------------------------------------
# cube


def test_cube() -> None:
    mesh = tessellate_cube(3.0)
    check_mesh_arrays(mesh)
    assert mesh.counts.tolist() == [4] * 6
    np.testing.assert_allclose(bounds(mesh), usd_extent("Cube", size=3.0), atol=1e-6)
    assert surface_area(mesh) == pytest.approx(54.0)
    assert signed_volume(mesh) == pytest.approx(27.0)
    assert_watertight(mesh)
    assert_outward(mesh, origin)
    # sharp: each face's four normals equal its Newell normal
    fn = face_normals(mesh.points, mesh.counts, mesh.indices)
    np.testing.assert_allclose(mesh.normals_fv, np.repeat(fn, 4, axis=0), atol=1e-7)


# ---------------------------------------------------------------------------
# cylinder and cone


@pytest.mark.parametrize("axis", AXES)
def test_cylinder_bounds_match_extent(axis: str) -> None:
    mesh = tessellate_cylinder(0.8, 0.8, 2.5, axis=axis)
    check_mesh_arrays(mesh)
    ext = usd_extent("Cylinder", radius=0.8, height=2.5, axis=axis)
    np.testing.assert_allclose(bounds(mesh), ext, atol=1e-6)


@pytest.mark.parametrize("axis", AXES)
@pytest.mark.parametrize("rb, rt", [(0.7, 0.3), (0.2, 1.1)])
def test_cylinder_1_bounds_match_extent(axis: str, rb: float, rt: float) -> None:
    mesh = tessellate_cylinder(rb, rt, 2.0, axis=axis)
    check_mesh_arrays(mesh)
    ext = usd_extent("Cylinder_1", radiusBottom=rb, radiusTop=rt, height=2.0, axis=axis)
    np.testing.assert_allclose(bounds(mesh), ext, atol=1e-6)
    # the bottom ring really has radius_bottom
    w = axis_vector(axis)
    along = mesh.points @ w
    radial = np.linalg.norm(mesh.points - np.outer(along, w), axis=1)
    assert radial[np.isclose(along, -1.0)].max() == pytest.approx(rb, rel=1e-6)
    assert radial[np.isclose(along, 1.0)].max() == pytest.approx(rt, rel=1e-6)


@pytest.mark.parametrize("axis", AXES)
def test_cylinder_shape_and_normals(axis: str) -> None:
    r, h = 0.8, 2.5
    mesh = tessellate_cylinder(r, r, h, axis=axis)
    assert surface_area(mesh) == pytest.approx(2 * math.pi * r * h + 2 * math.pi * r * r, rel=0.02)
    assert signed_volume(mesh) == pytest.approx(math.pi * r * r * h, rel=0.02)
    assert_watertight(mesh)
    w = axis_vector(axis)
    assert_outward(mesh, lambda p: np.outer(np.clip(p @ w, -h / 2 + 1e-3, h / 2 - 1e-3), w))
    # sharp caps: the cap face-vertices have exactly +-axis normals
    pfv = mesh.points[mesh.indices].astype(np.float64)
    along = pfv @ w
    nw = mesh.normals_fv @ w
    cap = np.abs(nw) > 0.5
    np.testing.assert_allclose(np.abs(nw[cap]), 1.0, atol=1e-7)
    np.testing.assert_allclose(np.sign(nw[cap]), np.sign(along[cap]))
    # smooth side: radial normals
    side = ~cap
    radial = pfv[side] - np.outer(along[side], w)
    np.testing.assert_allclose(mesh.normals_fv[side], radial / r, atol=1e-5)
    # the rim points are shared by side and cap with different normals
    assert cap.sum() == 2 * 32 * 3 and side.sum() == 32 * 4


def test_cylinder_without_caps_is_open() -> None:
    mesh = tessellate_cylinder(1.0, 1.0, 2.0, caps=False, slices=16)
    assert mesh.counts.tolist() == [4] * 16
    assert surface_area(mesh) == pytest.approx(2 * math.pi * 2.0, rel=0.02)


@pytest.mark.parametrize("axis", AXES)
def test_cone(axis: str) -> None:
    r, h = 0.9, 2.2
    mesh = tessellate_cone(r, h, axis=axis)
    check_mesh_arrays(mesh)
    ext = usd_extent("Cone", radius=r, height=h, axis=axis)
    np.testing.assert_allclose(bounds(mesh), ext, atol=1e-6)
    w = axis_vector(axis)
    # the apex is at +height/2 and is a single point
    apex = mesh.points[np.argmax(mesh.points @ w)]
    np.testing.assert_allclose(apex, w * h / 2, atol=1e-6)
    assert np.sum(np.isclose(mesh.points @ w, h / 2)) == 1
    assert_watertight(mesh)
    assert_outward(mesh, lambda p: np.outer(np.full(len(p), -h / 4), w))
    slant = math.hypot(r, h)
    assert surface_area(mesh) == pytest.approx(math.pi * r * (r + slant), rel=0.02)
    assert signed_volume(mesh) == pytest.approx(math.pi * r * r * h / 3, rel=0.02)
    # smooth side normals tilt towards the apex by atan(r / h)
    side = (mesh.normals_fv @ w) > -0.5
    np.testing.assert_allclose(mesh.normals_fv[side] @ w, r / slant, atol=1e-6)


# ---------------------------------------------------------------------------
# capsule


@pytest.mark.parametrize("axis", AXES)
def test_capsule_bounds_match_extent(axis: str) -> None:
    mesh = tessellate_capsule(0.5, 0.5, 1.0, axis=axis)
    check_mesh_arrays(mesh)
    ext = usd_extent("Capsule", radius=0.5, height=1.0, axis=axis)
    np.testing.assert_allclose(bounds(mesh), ext, atol=1e-6)


@pytest.mark.parametrize("axis", AXES)
@pytest.mark.parametrize(
    "rb, rt, h", [(0.7, 0.3, 2.0), (0.3, 0.7, 2.0), (1.0, 0.0, 0.1), (0.4, 0.9, 0.0)]
)
def test_capsule_1_bounds_match_extent(axis: str, rb: float, rt: float, h: float) -> None:
    mesh = tessellate_capsule(rb, rt, h, axis=axis)
    check_mesh_arrays(mesh)
    ext = usd_extent("Capsule_1", radiusBottom=rb, radiusTop=rt, height=h, axis=axis)
    np.testing.assert_allclose(bounds(mesh), ext, atol=1e-5)


def test_capsule_shape_and_normals() -> None:
    r, h = 0.5, 1.0
    mesh = tessellate_capsule(r, r, h)
    expected_area = 2 * math.pi * r * h + 4 * math.pi * r * r
    expected_volume = math.pi * r * r * h + 4 / 3 * math.pi * r**3
    assert surface_area(mesh) == pytest.approx(expected_area, rel=0.02)
    assert signed_volume(mesh) == pytest.approx(expected_volume, rel=0.03)
    assert_watertight(mesh)
    z = np.array([0.0, 0.0, 1.0])
    assert_outward(mesh, lambda p: np.outer(np.clip(p @ z, -h / 2 + 1e-3, h / 2 - 1e-3), z))
    # smooth normals: from the nearest point of the spine segment
    pfv = mesh.points[mesh.indices].astype(np.float64)
    expected_n = (pfv - np.outer(np.clip(pfv @ z, -h / 2, h / 2), z)) / r
    np.testing.assert_allclose(mesh.normals_fv, expected_n, atol=1e-5)


def assert_smooth(mesh: MeshData, ignore: np.ndarray | None = None) -> None:
    """All face-vertices of a point share one normal (except the ignored points)."""
    for p in range(len(mesh.points)):
        if ignore is not None and ignore[p]:
            continue
        n = mesh.normals_fv[mesh.indices == p]
        np.testing.assert_allclose(n, np.broadcast_to(n[0], n.shape), atol=1e-6)


@pytest.mark.parametrize("rb, rt", [(0.7, 0.3), (0.3, 0.7)])
def test_capsule_1_is_smooth_and_tangent(rb: float, rt: float) -> None:
    h = 2.0
    mesh = tessellate_capsule(rb, rt, h, slices=16, stacks=6)
    assert_watertight(mesh)
    assert_smooth(mesh)
    assert signed_volume(mesh) > 0
    # each cap point lies on its sphere, whose normal is the face-vertex normal
    theta = math.atan((rb - rt) / h)
    for r, c, sign in [(rb, -h / 2 - rb / math.cos(theta) * math.sin(theta), -1),
                       (rt, h / 2 - rt / math.cos(theta) * math.sin(theta), 1)]:
        big = r / math.cos(theta)
        centre = np.array([0.0, 0.0, c])
        pfv = mesh.points[mesh.indices].astype(np.float64)
        on_cap = (pfv[:, 2] - (sign * h / 2)) * sign > 1e-6
        d = pfv[on_cap] - centre
        np.testing.assert_allclose(np.linalg.norm(d, axis=1), big, rtol=1e-5)
        np.testing.assert_allclose(mesh.normals_fv[on_cap], d / big, atol=1e-5)


# ---------------------------------------------------------------------------
# plane


@pytest.mark.parametrize("axis", AXES)
def test_plane(axis: str) -> None:
    mesh = tessellate_plane(3.0, 5.0, axis=axis)
    check_mesh_arrays(mesh)
    assert mesh.counts.tolist() == [4]
    ext = usd_extent("Plane", width=3.0, length=5.0, axis=axis)
    np.testing.assert_allclose(bounds(mesh), ext, atol=1e-6)
    w = axis_vector(axis)
    fn = face_normals(mesh.points, mesh.counts, mesh.indices)
    np.testing.assert_allclose(fn[0], w, atol=1e-7)
    np.testing.assert_allclose(mesh.normals_fv, np.tile(w, (4, 1)))
    assert surface_area(mesh) == pytest.approx(15.0)


def test_plane_double_sided() -> None:
    mesh = tessellate_plane(2.0, 2.0, axis="Y", double_sided=True)
    check_mesh_arrays(mesh)
    assert mesh.counts.tolist() == [4, 4]
    fn = face_normals(mesh.points, mesh.counts, mesh.indices)
    np.testing.assert_allclose(fn, [[0, 1, 0], [0, -1, 0]], atol=1e-7)
    np.testing.assert_allclose(mesh.normals_fv[4:], np.tile([0, -1, 0], (4, 1)))
    assert_watertight(mesh)


# ---------------------------------------------------------------------------
# argument checking


@pytest.mark.parametrize(
    "call",
    [
        lambda: tessellate_sphere(-1.0),
        lambda: tessellate_sphere(float("nan")),
        lambda: tessellate_sphere(1.0, slices=2),
        lambda: tessellate_cube(-2.0),
        lambda: tessellate_cylinder(1.0, 1.0, 2.0, axis="W"),
        lambda: tessellate_cone(1.0, -1.0),
        lambda: tessellate_capsule(1.0, 1.0, 1.0, stacks=0),
        lambda: tessellate_plane(1.0, float("inf")),
    ],
)
def test_bad_arguments_raise(call) -> None:
    with pytest.raises(ValueError):
        call()


def test_zero_sizes_do_not_produce_nan() -> None:
    for mesh in [
        tessellate_sphere(0.0),
        tessellate_cube(0.0),
        tessellate_cylinder(0.0, 0.0, 0.0),
        tessellate_cone(0.0, 1.0),
        tessellate_capsule(0.0, 0.0, 0.0),
        tessellate_plane(0.0, 0.0),
    ]:
        assert np.all(np.isfinite(mesh.points)) and np.all(np.isfinite(mesh.normals_fv))
