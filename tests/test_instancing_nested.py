"""Nested instancing: a PointInstancer inside another's prototype, and a prototype that is a
native instance. Expected world positions are composed by hand from the authored values."""
from __future__ import annotations

import numpy as np
from pxr import Gf, Usd, UsdGeom, Vt


def build(path):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    outer = UsdGeom.PointInstancer.Define(stage, "/World/Outer")
    outer.AddTranslateOp().Set(Gf.Vec3d(0, 10, 0))
    protos = stage.DefinePrim("/World/Outer/Protos")
    # Prototype 0: an inner instancer placing a cube at x = 0 and x = 1.
    inner = UsdGeom.PointInstancer.Define(stage, "/World/Outer/Protos/Row")
    cube = UsdGeom.Cube.Define(stage, "/World/Outer/Protos/Row/Protos/Cube")
    cube.GetSizeAttr().Set(0.2)
    inner.CreatePrototypesRel().SetTargets([cube.GetPath()])
    inner.CreateProtoIndicesAttr(Vt.IntArray([0, 0]))
    inner.CreatePositionsAttr(Vt.Vec3fArray([(0, 0, 0), (1, 0, 0)]))
    # Prototype 1: a native instance of a class prim (a sphere offset by +0.5 in y).
    cls = stage.CreateClassPrim("/Proto")
    sphere = UsdGeom.Sphere.Define(stage, "/Proto/Ball")
    sphere.GetRadiusAttr().Set(0.1)
    sphere.AddTranslateOp().Set(Gf.Vec3d(0, 0.5, 0))
    inst = stage.DefinePrim("/World/Outer/Protos/Native", "Xform")
    inst.GetReferences().AddInternalReference(cls.GetPath())
    inst.SetInstanceable(True)
    outer.CreatePrototypesRel().SetTargets([inner.GetPath(), inst.GetPath()])
    outer.CreateProtoIndicesAttr(Vt.IntArray([0, 0, 1]))
    outer.CreatePositionsAttr(Vt.Vec3fArray([(0, 0, 0), (0, 0, 5), (3, 0, 0)]))
    stage.GetRootLayer().Save()
    assert protos
    return path


def test_nested_point_instancers_and_native_prototype(make_engine, tmp_path):
    engine = make_engine(build(tmp_path / "nested.usda"))
    engine.render(None, width=32, height=32)
    items = engine.index.draw_items
    centres = {}
    for i, mesh in enumerate(items.meshes):
        sl = slice(items.item_first[i], items.item_first[i] + items.item_count[i])
        centres.setdefault(mesh.path.rsplit("/", 1)[-1], []).extend(
            map(tuple, np.round(items.models[sl][:, :3, 3], 5)))
    # Cubes: outer instances 0 and 1 (z = 0, 5), each placing the inner row x = 0, 1.
    assert sorted(centres["Cube"]) == [(0, 10, 0), (0, 10, 5), (1, 10, 0), (1, 10, 5)]
    # The native prototype's sphere: outer instance 2 at x = 3, plus its own +0.5 in y.
    assert centres["Ball"] == [(3, 10.5, 0)]
    assert items.instance_count == 5
