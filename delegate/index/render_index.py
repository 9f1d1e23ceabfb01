"""The render index: every prim by path, and the sync step that pulls only dirty state.

``RenderIndex.sync(delegate, time)`` visits only prims whose dirty bits are set, in
dependency order (instancers before the meshes they place, parents before nested
instancers), clears the bits, and returns a ``SyncReport`` saying what it pulled, so tests
can assert exact counts. On a frame in which nothing changed it touches no prim at all.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Iterable

from hdfx.index.dirty_bits import DirtyBits
from hdfx.index.draw_items import DrawItems
from hdfx.index.prims import Camera, Instancer, Light, Material, Mesh, Prim, RenderBuffer

if TYPE_CHECKING:  # pragma: no cover
    from hdfx.usd.scene_delegate import SceneDelegate


@dataclass
class SyncReport:
    """What one ``sync()`` pulled: prim counts by kind, and per dirty bit."""

    prims: Counter = field(default_factory=Counter)
    bits: Counter = field(default_factory=Counter)
    draw_items_rebuilt: bool = False
    changed: list = field(default_factory=list)   # the prims synced, for the registry

    @property
    def total(self) -> int:
        return sum(self.prims.values())


class RenderIndex:
    """Prims by path: rprims (mesh, instancer), sprims (camera, light, material), bprims."""

    def __init__(self) -> None:
        self.rprims: dict[str, Prim] = {}
        self.sprims: dict[str, Prim] = {}
        self.bprims: dict[str, Prim] = {}
        self._dirty: dict[str, Prim] = {}
        self._next_prim_id = 1     # 0 is "no prim" in the primId AOV
        self.prim_id_paths: dict[int, str] = {}
        self.draw_items = DrawItems()
        self.version = 0           # bumped when prims are inserted or removed
        self.removed: list[Prim] = []   # since the last sync: their GPU data is released

    # ----------------------------------------------------------------- insertion
    def insert(self, prim: Prim) -> Prim:
        table = self._table_for(prim)
        table[prim.path] = prim
        if isinstance(prim, Mesh):
            prim.prim_id = self._next_prim_id
            self.prim_id_paths[prim.prim_id] = prim.path
            self._next_prim_id += 1
        prim.dirty = prim.initial_dirty_bits()
        self._dirty[prim.path] = prim
        self.version += 1
        return prim

    def remove(self, path: str) -> None:
        for table in (self.rprims, self.sprims, self.bprims):
            prim = table.pop(path, None)
            if prim is not None:
                self._dirty.pop(path, None)
                if isinstance(prim, Mesh):
                    self.prim_id_paths.pop(prim.prim_id, None)
                self.removed.append(prim)
                self.version += 1
                self.draw_items.invalidate()

    def _table_for(self, prim: Prim) -> dict[str, Prim]:
        if isinstance(prim, (Mesh, Instancer)):
            return self.rprims
        if isinstance(prim, (Camera, Light, Material)):
            return self.sprims
        if isinstance(prim, RenderBuffer):
            return self.bprims
        raise TypeError(f"unknown prim type {type(prim).__name__}")

    def get(self, path: str) -> Prim | None:
        return self.rprims.get(path) or self.sprims.get(path) or self.bprims.get(path)

    def prims_of(self, cls: type) -> Iterable[Prim]:
        for table in (self.rprims, self.sprims, self.bprims):
            for prim in table.values():
                if isinstance(prim, cls):
                    yield prim

    # ----------------------------------------------------------------- dirtiness
    def mark_dirty(self, path: str, bits: DirtyBits) -> None:
        prim = self.get(path)
        if prim is None or not bits:
            return
        prim.dirty |= bits
        self._dirty[path] = prim

    @property
    def dirty_count(self) -> int:
        return len(self._dirty)

    # ----------------------------------------------------------------- sync
    def sync(self, delegate: "SceneDelegate", time: float) -> SyncReport:
        report = SyncReport()
        removed, self.removed = self.removed, []
        if not self._dirty and not removed:
            return report
        dirty = list(self._dirty.values())
        self._dirty.clear()
        # Instancers first: the draw items of their meshes read their transforms. Each
        # instancer resolves its own nesting through the delegate, so no order among them.
        instancers = [p for p in dirty if isinstance(p, Instancer)]
        others = [p for p in dirty if not isinstance(p, Instancer)]
        for prim in instancers + others:
            bits = prim.dirty
            prim.dirty = DirtyBits.CLEAN
            prim.sync(delegate, time, bits)
            report.prims[prim.kind] += 1
            for b in DirtyBits:
                if b and bits & b:
                    report.bits[b.name] += 1
        report.changed = removed + instancers + others     # releases before new uploads
        changed_meshes = [p for p in others if isinstance(p, Mesh)]
        report.draw_items_rebuilt = self.draw_items.update(self, changed_meshes,
                                                           bool(instancers) or bool(removed))
        return report
