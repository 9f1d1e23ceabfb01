"""Dirty bits: which parts of a prim's state must be pulled again at the next sync.

A prim is created with all of its bits set (creation is "everything dirty"), so creating and
updating are one code path. The scene delegate marks bits when the time changes or USD
notices arrive; ``sync()`` clears the bits it consumed.
"""
from __future__ import annotations

import enum


class DirtyBits(enum.IntFlag):
    CLEAN = 0
    TRANSFORM = enum.auto()
    VISIBILITY = enum.auto()
    POINTS = enum.auto()
    NORMALS = enum.auto()
    PRIMVARS = enum.auto()
    TOPOLOGY = enum.auto()
    DOUBLE_SIDED = enum.auto()
    MATERIAL_ID = enum.auto()
    INSTANCER = enum.auto()       # instance transforms / indices / visibility of an instancer
    PARAMS = enum.auto()          # camera, light, material, texture parameters
    PURPOSE = enum.auto()
    EXTENT = enum.auto()

    @classmethod
    def all(cls) -> "DirtyBits":
        bits = cls.CLEAN
        for b in cls:
            bits |= b
        return bits


ALL_DIRTY = DirtyBits.all()
MESH_BITS = (DirtyBits.TRANSFORM | DirtyBits.VISIBILITY | DirtyBits.POINTS | DirtyBits.NORMALS
             | DirtyBits.PRIMVARS | DirtyBits.TOPOLOGY | DirtyBits.DOUBLE_SIDED
             | DirtyBits.MATERIAL_ID | DirtyBits.PURPOSE | DirtyBits.EXTENT)
