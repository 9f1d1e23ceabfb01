"""Pure-numpy geometry for hdfx: mesh topology and implicit-prim tessellation.

:mod:`hdfx.geometry.topology` validates and triangulates UsdGeomMesh data and
expands primvars to the face-vertex domain the renderer draws in;
:mod:`hdfx.geometry.implicit` tessellates the UsdGeom implicit prims (Sphere,
Cube, Cylinder, Cone, Capsule, Plane).  Nothing in this package imports pxr or
OpenGL: the scene delegate reads USD and hands numpy arrays in.
"""

from __future__ import annotations

from .implicit import (
    MeshData,
    tessellate_capsule,
    tessellate_cone,
    tessellate_cube,
    tessellate_cylinder,
    tessellate_plane,
    tessellate_sphere,
)
from .topology import (
    TopologyError,
    Triangulation,
    expand_primvar,
    face_normals,
    smooth_normals,
    triangle_areas,
    triangulate,
    validate_topology,
)

__all__ = [
    "MeshData",
    "TopologyError",
    "Triangulation",
    "expand_primvar",
    "face_normals",
    "smooth_normals",
    "tessellate_capsule",
    "tessellate_cone",
    "tessellate_cube",
    "tessellate_cylinder",
    "tessellate_plane",
    "tessellate_sphere",
    "triangle_areas",
    "triangulate",
    "validate_topology",
]
