"""Uniform subdivision (geometry/subdivision.py): Catmull-Clark and Loop stencils against a
naive loop-per-point Catmull-Clark written here from the textbook rules, convergence of a
cube to its limit surface, infinitely sharp and semi-sharp creases, corners, holes,
interpolateBoundary, face-varying interpolation, and the engine wiring (complexity,
stencils built once per topology, animated points only re-applied)."""
from __future__ import annotations

import numpy as np
import pytest
from hdfx.errors import HdfxError
from hdfx.geometry.subdivision import Refiner, SubdivisionError, refine_direct
from pxr import Gf, Sdf, Usd, UsdGeom

# A unit cube (points +-1), outward faces; the ring 2-3-5-4 bounds the top (y = 1) face.
CUBE_PTS = np.array([(-1, -1, 1), (1, -1, 1), (-1, 1, 1), (1, 1, 1), (-1, 1, -1), (1, 1, -1),
                     (-1, -1, -1), (1, -1, -1)], float)
CUBE_COUNTS = np.array([4] * 6)
CUBE_IDX = np.array([0, 1, 3, 2, 2, 3, 5, 4, 4, 5, 7, 6, 6, 7, 1, 0, 1, 7, 5, 3, 6, 0, 2, 4])
TOP_RING = dict(crease_indices=[2, 3, 5, 4, 2], crease_lengths=[5])


def naive_catmull_clark(points, faces, sharp_edges=frozenset()):
    """One textbook Catmull-Clark step with Python loops: boundary edges and ``sharp_edges``
    (infinitely sharp) take midpoints; a vertex on two sharp edges the crease rule
    (a + 6v + b) / 8, on more (or a boundary corner of one face) stays. Returns the points
    ordered as hdfx numbers them: vertices, edges by sorted (min, max), faces."""
    edges = {}
    for f, face in enumerate(faces):
        for i, v in enumerate(face):
            e = tuple(sorted((v, face[(i + 1) % len(face)])))
            edges.setdefault(e, []).append(f)
    fp = [np.mean([points[v] for v in face], 0) for face in faces]
    order = sorted(edges)
    sharp = {e for e in order if len(edges[e]) != 2 or e in sharp_edges}
    ep = []
    for e in order:
        if e in sharp:
            ep.append((points[e[0]] + points[e[1]]) / 2)
        else:
            a, b = edges[e]
            ep.append((points[e[0]] + points[e[1]] + fp[a] + fp[b]) / 4)
    vp = []
    for v in range(len(points)):
        inc = [e for e in order if v in e]
        vf = [f for f, face in enumerate(faces) if v in face]
        sh = [e for e in inc if e in sharp]
        n = len(inc)
        if len(sh) > 2 or (len(vf) == 1):
            vp.append(points[v].copy())
        elif len(sh) == 2:
            a, b = [e[0] if e[1] == v else e[1] for e in sh]
            vp.append((points[a] + 6 * points[v] + points[b]) / 8)
        else:
            q = np.mean([fp[f] for f in vf], 0)
            r = np.mean([(points[e[0]] + points[e[1]]) / 2 for e in inc], 0)
            vp.append((q + 2 * r + (n - 3) * points[v]) / n)
    return np.array(vp + ep + fp)


def _faces(counts, idx):
    out, k = [], 0
    for c in counts:
        out.append([int(i) for i in idx[k:k + c]])
        k += c
    return out


@pytest.mark.parametrize("case", ["cube", "crease", "open_mixed"])
def test_stencils_agree_with_naive_refinement(case):
    if case == "open_mixed":
        # a 3x2 grid of quads with a triangle and a pentagon: boundaries, corners, n-gons
        pts = np.array([(x, y, 0.3 * np.sin(x + 2 * y)) for y in range(3) for x in range(4)],
                       float)
        faces = [[0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7], [2, 7, 6], [4, 5, 9, 8],
                 [5, 6, 10, 9], [6, 7, 11, 10]]
        counts = np.array([len(f) for f in faces])
        idx = np.array(sum(faces, []))
        kw, sharp = {}, frozenset()
    else:
        pts, counts, idx = CUBE_PTS, CUBE_COUNTS, CUBE_IDX
        kw = dict(TOP_RING, crease_sharpnesses=[10.0]) if case == "crease" else {}
        sharp = frozenset({(2, 3), (3, 5), (4, 5), (2, 4)}) if case == "crease" else frozenset()
    ref = Refiner.build(counts, idx, len(pts), "catmullClark", 1, **kw)
    want = naive_catmull_clark(pts, _faces(counts, idx), sharp)
    assert np.allclose(ref.vertex.apply(pts), want, atol=1e-12)
    # composed stencils (levels 1-3) agree with applying each level in turn
    for level in (2, 3):
        ref = Refiner.build(counts, idx, len(pts), "catmullClark", level, **kw)
        direct, c, i = refine_direct(counts, idx, pts, "catmullClark", level, **kw)
        assert np.allclose(ref.vertex.apply(pts), direct, atol=1e-12)
        assert np.array_equal(ref.counts, c) and np.array_equal(ref.indices, i)
    # two naive steps agree with level 2 on the closed cases (the topology is all quads)
    if case != "open_mixed":
        ref1 = Refiner.build(counts, idx, len(pts), "catmullClark", 1, **kw)
        p1 = naive_catmull_clark(pts, _faces(counts, idx), sharp)
        sharp2 = frozenset()
        if sharp:   # the crease's child edges stay infinitely sharp
            n, e_sorted = len(pts), sorted({tuple(sorted((f[k], f[(k + 1) % 4])))
                                            for f in _faces(counts, idx) for k in range(4)})
            sharp2 = frozenset(tuple(sorted((v, n + e_sorted.index(e)))) for e in sharp
                               for v in e)
        p2 = naive_catmull_clark(p1, _faces(ref1.counts, ref1.indices), sharp2)
        ref2 = Refiner.build(counts, idx, len(pts), "catmullClark", 2, **kw)
        assert np.allclose(ref2.vertex.apply(pts), p2, atol=1e-12)


def test_cube_converges_towards_its_limit_surface():
    # The limit position of a cube corner, from the limit mask at level 1, against the
    # corner refined seven times (the refined points converge to the limit, not the mask).
    deep, _, _ = refine_direct(CUBE_COUNTS, CUBE_IDX, CUBE_PTS, "catmullClark", 7)
    gaps = []
    for level in (1, 2, 3, 4):
        ref = Refiner.build(CUBE_COUNTS, CUBE_IDX, 8, "catmullClark", level)
        pts, lim = ref.vertex.apply(CUBE_PTS), ref.limit.apply(CUBE_PTS)
        assert np.allclose(lim[:8], deep[:8], atol=2e-4)     # the corners' limit positions
        gaps.append(np.abs(pts - lim).max())
    # each level brings the refined points about 4x closer to the limit surface
    ratios = np.array(gaps[:-1]) / np.array(gaps[1:])
    assert np.all(ratios > 3.0), ratios
    # the limit surface of a cube is inside it and rounder than it
    radius = np.linalg.norm(lim, axis=1)
    assert radius.max() < np.sqrt(3) * 0.6 and radius.min() > 0.75


def _ring_vertex(sharpness, level=3):
    """Where the top ring's vertex 3 lands after ``level`` refinements."""
    kw = dict(TOP_RING, crease_sharpnesses=[sharpness]) if sharpness else {}
    ref = Refiner.build(CUBE_COUNTS, CUBE_IDX, 8, "catmullClark", level, **kw)
    return ref.vertex.apply(CUBE_PTS), ref


def test_infinitely_sharp_crease_keeps_its_edge_and_semi_sharp_lies_between():
    heights = {s: _ring_vertex(s)[0][3, 1] for s in (0.0, 0.5, 1.0, 2.0, 10.0)}
    sharp, ref = _ring_vertex(10.0)
    # the crease stays in the top face's plane, and the top face stays flat
    assert heights[10.0] == pytest.approx(1.0, abs=1e-12)
    assert sharp[:, 1].max() == pytest.approx(1.0, abs=1e-12)
    assert (sharp[:, 1] > 1 - 1e-9).sum() > 40
    # the creased ring is the cubic B-spline of the square: its vertices at (a + 6v + b)/8
    # repeatedly, i.e. x and z tend to 2/3 of the corner's
    assert np.allclose(np.abs(sharp[3, [0, 2]]), 2 / 3, atol=0.02)
    h = [heights[s] for s in (0.0, 0.5, 1.0, 2.0, 10.0)]
    assert all(a < b for a, b in zip(h, h[1:])), h      # semi-sharp lies between
    smooth = _ring_vertex(0.0)[0]
    assert smooth[:, 1].max() < 0.9


def test_corners_holes_and_interpolate_boundary():
    # an open 3x3 grid: edgeAndCorner pins its four corners, edgeOnly does not
    pts = np.array([(x, y, 0.0) for y in range(4) for x in range(4)], float)
    faces = [[y * 4 + x, y * 4 + x + 1, y * 4 + x + 5, y * 4 + x + 4]
             for y in range(3) for x in range(3)]
    counts, idx = np.full(9, 4), np.array(sum(faces, []))
    corner = Refiner.build(counts, idx, 16, "catmullClark", 2,
                           interpolate_boundary="edgeAndCorner")
    edge = Refiner.build(counts, idx, 16, "catmullClark", 2, interpolate_boundary="edgeOnly")
    assert np.allclose(corner.limit.apply(pts)[0], pts[0])
    assert not np.allclose(edge.limit.apply(pts)[0], pts[0])
    none = Refiner.build(counts, idx, 16, "catmullClark", 1, interpolate_boundary="none")
    assert set(none.parent_face[none.holes]) == {0, 1, 2, 3, 5, 6, 7, 8}   # all but the centre
    # a corner sharpness pins an interior vertex of a cube
    c = Refiner.build(CUBE_COUNTS, CUBE_IDX, 8, "catmullClark", 2, corner_indices=[3],
                      corner_sharpnesses=[10.0])
    assert np.allclose(c.vertex.apply(CUBE_PTS)[3], CUBE_PTS[3])
    # hole faces refine (their neighbours unchanged) and report their children
    h = Refiner.build(CUBE_COUNTS, CUBE_IDX, 8, "catmullClark", 2, hole_indices=[1])
    full = Refiner.build(CUBE_COUNTS, CUBE_IDX, 8, "catmullClark", 2)
    assert np.allclose(h.vertex.apply(CUBE_PTS), full.vertex.apply(CUBE_PTS))
    assert len(h.holes) == 16 and set(h.parent_face[h.holes]) == {1}


def test_loop_scheme():
    # an octahedron: Loop's limit of it is smooth, its refined points converge
    pts = np.array([(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)],
                   float)
    faces = [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5],
             [0, 3, 5]]
    counts, idx = np.full(8, 3), np.array(sum(faces, []))
    deep, _, _ = refine_direct(counts, idx, pts, "loop", 6)
    gaps = []
    for level in (1, 2, 3):
        ref = Refiner.build(counts, idx, 6, "loop", level)
        assert len(ref.counts) == 8 * 4 ** level and set(ref.counts) == {3}
        p, lim = ref.vertex.apply(pts), ref.limit.apply(pts)
        assert np.allclose(lim[:6], deep[:6], atol=1e-3)
        gaps.append(np.abs(p - lim).max())
        # stencil rows are affine combinations
        assert np.allclose(np.bincount(ref.vertex.rows, ref.vertex.vals), 1.0)
    assert gaps[0] > gaps[1] > gaps[2]
    # one level by hand: an edge point of a regular interior edge
    ref = Refiner.build(counts, idx, 6, "loop", 1)
    e = sorted({tuple(sorted((f[k], f[(k + 1) % 3]))) for f in faces for k in range(3)})
    k = e.index((0, 2))
    assert np.allclose(ref.vertex.apply(pts)[6 + k],
                       0.375 * (pts[0] + pts[2]) + 0.125 * (pts[4] + pts[5]))
    with pytest.raises(SubdivisionError):
        Refiner.build(CUBE_COUNTS, CUBE_IDX, 8, "loop", 1)


def test_face_varying_linear_and_smooth():
    """st on a cube with one seam per face (every face its own uv square): "all" keeps the
    refined uvs on the bilinear grid of each square; "none" pulls them inwards."""
    fvar = np.arange(24)
    uv = np.tile(np.array([(0, 0), (1, 0), (1, 1), (0, 1)], float), (6, 1))
    ref = Refiner.build(CUBE_COUNTS, CUBE_IDX, 8, "catmullClark", 2)
    lin, lin_idx = ref.fvar_stencil(fvar, 24, "all")
    smooth, _ = ref.fvar_stencil(fvar, 24, "none")
    corners, _ = ref.fvar_stencil(fvar, 24, "cornersPlus1")
    v = lin.apply(uv)[lin_idx]
    assert len(lin_idx) == len(ref.indices)
    assert np.allclose(np.sort(np.unique(np.round(v[:, 0], 9))), np.arange(5) / 4)
    s = smooth.apply(uv)
    assert s.min() > 0.0 and s.max() < 1.0               # corners pulled in
    c = corners.apply(uv)
    assert c.min() == pytest.approx(0.0) and c.max() == pytest.approx(1.0)   # corners kept
    # uniform values follow the parent face
    vals, _ = ref.refine_primvar(np.arange(6.0)[:, None], "uniform")
    assert np.array_equal(vals[:, 0], ref.parent_face.astype(float))


# ------------------------------------------------------------------ engine
def _stage(path, animated=False):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(3)
    mesh = UsdGeom.Mesh.Define(stage, "/Cube")
    mesh.CreateFaceVertexCountsAttr(CUBE_COUNTS.tolist())
    mesh.CreateFaceVertexIndicesAttr(CUBE_IDX.tolist())
    pa = mesh.CreatePointsAttr()
    if animated:
        for t in (1, 2, 3):
            pa.Set([Gf.Vec3f(*(p * (1 + 0.1 * t))) for p in CUBE_PTS], t)
    else:
        pa.Set([Gf.Vec3f(*p) for p in CUBE_PTS])
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray,
                                            UsdGeom.Tokens.uniform).Set(
        [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (0, 1, 1), (1, 0, 1)])
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 8))
    stage.GetRootLayer().Save()
    return path


def test_engine_complexity_refines_and_keeps_stencils(make_engine, tmp_path):
    path = _stage(tmp_path / "cube.usda", animated=True)
    low = make_engine(path, samples=1)
    med = make_engine(path, samples=1, complexity="medium")
    a = low.render(1, camera="/cam", width=64, height=64).aovs["color"]
    b = med.render(1, camera="/cam", width=64, height=64).aovs["color"]
    geo = med.index.rprims["/Cube"].geometry if hasattr(med.index, "rprims") else None
    # the refined cube is rounder: it covers less of the frame than its cage
    assert (b[..., 3] > 0.5).sum() < 0.93 * (a[..., 3] > 0.5).sum()
    # uniform colours follow the base faces: the front face's red stays pure red
    r, g, bl = b[32, 32, :3]
    assert g < 0.2 * r and abs(g - bl) < 1e-3, b[32, 32]
    assert med.delegate.refiner_builds == 1
    for t in (2, 3):   # points-only animation: the stencils are re-applied, not rebuilt
        f = med.render(t, camera="/cam", width=64, height=64)
        assert f.rebuilt["buffers"] >= 1 and f.rebuilt["programs"] == 0
    assert med.delegate.refiner_builds == 1
    del geo
    # a topology edit rebuilds them
    stage = med.stage
    UsdGeom.Mesh(stage.GetPrimAtPath("/Cube")).CreateHoleIndicesAttr([0])
    med.render(3, camera="/cam", width=64, height=64)
    assert med.delegate.refiner_builds == 2


def test_engine_rejects_an_unknown_complexity(make_engine, tmp_path):
    with pytest.raises(HdfxError, match="complexity"):
        make_engine(_stage(tmp_path / "c.usda"), complexity="ultra")


def test_engine_refines_face_varying_st_and_keeps_geom_subsets(make_engine, tmp_path):
    from pxr import UsdShade

    path = _stage(tmp_path / "fv.usda")
    stage = Usd.Stage.Open(str(path))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Cube"))
    uv = [(0, 0), (1, 0), (1, 1), (0, 1)]
    pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                 UsdGeom.Tokens.faceVarying)
    pv.Set(uv)
    pv.SetIndices([0, 1, 2, 3] * 6)
    mesh.CreateFaceVaryingLinearInterpolationAttr("all")
    # the front (+z) face, base face 0, in a subset with its own material
    mat = UsdShade.Material.Define(stage, "/Front")
    ps = UsdShade.Shader.Define(stage, "/Front/PS")
    ps.CreateIdAttr("UsdPreviewSurface")
    ps.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(1, 1, 1))
    mat.CreateSurfaceOutput().ConnectToSource(ps.ConnectableAPI(), "surface")
    sub = UsdGeom.Subset.Define(stage, "/Cube/front")
    sub.CreateElementTypeAttr("face")
    sub.CreateIndicesAttr([0])
    sub.CreateFamilyNameAttr("materialBind")
    UsdShade.MaterialBindingAPI.Apply(sub.GetPrim()).Bind(mat)
    stage.GetRootLayer().Save()
    eng = make_engine(path, samples=1, complexity="high", color_target="f4")
    c = eng.render(1, camera="/cam", width=64, height=64).aovs["color"]
    geo = eng.index.rprims["/Cube"].geometry
    # linear face-varying st: the refined values sit on the 1/4 grid of each face's square
    grid = np.round(geo.st * 4) / 4
    assert np.allclose(geo.st, grid, atol=1e-5) and geo.st.min() >= 0 and geo.st.max() <= 1
    # the subset keeps base face 0's 16 refined faces (32 triangles) in its own group
    groups = {m: n for m, _first, n in geo.groups}
    assert groups.get("/Front") == 2 * 16
    r, g, b = c[32, 32, :3]
    assert min(r, g, b) > 0.5 * max(r, g, b)           # the white subset material, not red
