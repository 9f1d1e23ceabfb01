"""GeomSubsets of family materialBind split a mesh into per-material draw items."""
from __future__ import annotations

import numpy as np

STAGE = """#usda 1.0
def Mesh "grid" (prepend apiSchemas = ["MaterialBindingAPI"]) {
    int[] faceVertexCounts = [4, 4, 4, 3]
    int[] faceVertexIndices = [0,1,4,3, 1,2,5,4, 3,4,7,6, 4,5,8]
    point3f[] points = [(0,0,0),(1,0,0),(2,0,0),(0,1,0),(1,1,0),(2,1,0),(0,2,0),(1,2,0),(2,2,0)]
    uniform token subdivisionScheme = "none"
    rel material:binding = </Looks/Base>
    uniform token subsetFamily:materialBind:familyType = "partition"
    def GeomSubset "red" (prepend apiSchemas = ["MaterialBindingAPI"]) {
        uniform token elementType = "face"
        uniform token familyName = "materialBind"
        int[] indices = [1, 3]
        rel material:binding = </Looks/Red>
    }
}
def Scope "Looks" {
    def Material "Base" {}
    def Material "Red" {}
}
"""


def test_subsets_become_draw_items(make_engine, tmp_path):
    p = tmp_path / "subsets.usda"
    p.write_text(STAGE)
    engine = make_engine(p, samples=1)
    f = engine.render(None, width=64, height=64)
    items = engine.index.draw_items
    got = sorted(zip(items.item_material, items.item_tri_count.tolist()), key=str)
    # Faces 0 and 2 (two quads: 4 triangles) keep the mesh's material, faces 1 and 3
    # (a quad and a triangle: 3 triangles) take the subset's.
    assert got == [("/Looks/Base", 4), ("/Looks/Red", 3)]
    geo = engine.index.rprims["/grid"].geometry
    first, count = geo.groups[1][1], geo.groups[1][2]
    assert set(geo.tri_face[first:first + count].tolist()) == {1, 3}
    assert f.aovs["color"][..., 3].sum() > 0
    assert np.isfinite(f.aovs["color"]).all()
