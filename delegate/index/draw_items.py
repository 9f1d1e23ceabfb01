"""Draw items: every drawn copy of every mesh, flattened into contiguous numpy tables.

A draw item is one material group of one mesh (GeomSubsets split a mesh) with one winding
(copies whose world transform mirrors are grouped apart, because mirroring swaps the front
face). Its instances occupy a contiguous slot range
of the instance tables, so a GPU pass can draw it with one indirect command and the CPU
reference renderer can flatten it into world-space triangles.

Rebuilding the layout loops over meshes, but only when the set of drawn meshes, their
visibility or their instance counts changed; a pure transform or point change rewrites the
affected slots in place. A frame in which nothing changed does no work here at all.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from hdfx.index.prims import Mesh
    from hdfx.index.render_index import RenderIndex


def world_aabbs(models: np.ndarray, extent: np.ndarray) -> np.ndarray:
    """World-space AABBs (N,2,3) of a local box ``extent`` (2,3) under ``models`` (N,4,4)."""
    centre = 0.5 * (extent[0] + extent[1])
    half = 0.5 * (extent[1] - extent[0])
    rot = models[:, :3, :3]
    c = np.einsum("nij,j->ni", rot, centre) + models[:, :3, 3]
    h = np.einsum("nij,j->ni", np.abs(rot), half)
    return np.stack([c - h, c + h], axis=1)


class DrawItems:
    def __init__(self) -> None:
        self.meshes: list[Mesh] = []          # the mesh of each item
        self.item_first = np.zeros(0, np.int64)
        self.item_count = np.zeros(0, np.int64)
        self.item_mirrored = np.zeros(0, bool)
        self.item_tri_first = np.zeros(0, np.int64)   # the group's triangles in the mesh
        self.item_tri_count = np.zeros(0, np.int64)
        self.item_material: list[str | None] = []
        self.instance_item = np.zeros(0, np.int64)
        self.models = np.zeros((0, 4, 4), np.float64)
        self.prim_ids = np.zeros(0, np.uint32)
        self.aabbs = np.zeros((0, 2, 3), np.float64)
        self.layout_version = 0   # bumped when item ranges change
        self.data_version = 0     # bumped when any instance row changes
        # World boxes (before and after) of the instances changed since the layout, per data
        # version, with their slots: a shadow map re-renders only if one of them touches its
        # frustum, and then only those slots over its cached static casters.
        self.change_log: list[tuple[int, np.ndarray, np.ndarray]] = []
        self.dirty_slots: set[int] | None = None  # None = everything
        self._valid = False
        self._slots_of: dict[str, list[np.ndarray]] = {}
        self._mirror_of: dict[str, list[bool]] = {}
        self._signatures: dict[str, tuple | None] = {}
        self._geometry_seen: dict[str, int] = {}

    def invalidate(self) -> None:
        self._valid = False

    def __len__(self) -> int:
        return len(self.meshes)

    @property
    def instance_count(self) -> int:
        return len(self.models)

    # ------------------------------------------------------------------ update
    def update(self, index: "RenderIndex", changed: list["Mesh"], instancers_changed: bool) -> bool:
        """Bring the tables up to date; returns True when the layout was rebuilt."""
        needs_layout = not self._valid or instancers_changed
        copies_of = {}
        if not needs_layout:
            for mesh in changed:
                copies = self._copies(index, mesh) if mesh.drawable else None
                copies_of[mesh.path] = copies
                if self._signature(mesh, copies) != self._signatures.get(mesh.path):
                    needs_layout = True
                    break
        if needs_layout:
            self._rebuild(index)
            return True
        for mesh in changed:
            slots = self._slots_of.get(mesh.path)
            if slots is None:
                continue
            copies = copies_of[mesh.path]
            mirrored = np.linalg.det(copies[:, :3, :3]) < 0
            same_shape = self._geometry_seen.get(mesh.path) == mesh.geometry_version
            same_place = all(np.array_equal(self.models[s], copies[mirrored == m])
                             for s, m in zip(slots, self._mirror_of[mesh.path]))
            if same_shape and same_place:
                continue        # a held key: sampled, but equal to what is drawn
            self._geometry_seen[mesh.path] = mesh.geometry_version
            for s, m in zip(slots, self._mirror_of[mesh.path]):
                sel = copies[mirrored == m]
                before = self.aabbs[s].copy()
                self.aabbs[s] = world_aabbs(sel, mesh.geometry.local_extent)
                self.change_log.append((self.data_version + 1,
                                        np.concatenate([before, self.aabbs[s]]),
                                        np.concatenate([s, s])))
                if not same_place:      # a deformation alone moves boxes, not instance rows
                    self.models[s] = sel
                    if self.dirty_slots is not None:
                        self.dirty_slots.update(s.tolist())
            self.data_version += 1
        del self.change_log[:-256]      # bounded: older entries force a full re-render
        return False

    @staticmethod
    def _signature(mesh: "Mesh", copies: np.ndarray | None) -> tuple | None:
        """What the layout depends on: drawn or not, copy counts per winding, groups."""
        if copies is None or not mesh.visible or len(copies) == 0:
            return None
        mirrored = int((np.linalg.det(copies[:, :3, :3]) < 0).sum())
        return (len(copies), mirrored, mesh.geometry.groups, mesh.material_id)

    def take_dirty_slots(self) -> np.ndarray | None:
        """Slots changed since the last call (None: all of them). Used by the GL upload."""
        slots = self.dirty_slots
        self.dirty_slots = set()
        if slots is None:
            return None
        return np.fromiter(sorted(slots), np.int64, len(slots))

    @staticmethod
    def _copies(index: "RenderIndex", mesh: "Mesh") -> np.ndarray:
        if mesh.instancer_id is None:
            return mesh.transform[None]
        inst = index.rprims.get(mesh.instancer_id)
        base = inst.transforms.get(mesh.prototype_index) if inst is not None else None
        if base is None or len(base) == 0:
            return np.zeros((0, 4, 4))
        return base @ mesh.proto_relative

    def _rebuild(self, index: "RenderIndex") -> None:
        from hdfx.index.prims import Mesh

        meshes, firsts, counts, mirrors, models, ids, boxes = [], [], [], [], [], [], []
        groups, mats = [], []
        self._slots_of, self._mirror_of, self._signatures = {}, {}, {}
        self._geometry_seen: dict[str, int] = {}
        start = 0
        for mesh in index.rprims.values():
            if not isinstance(mesh, Mesh) or not (mesh.drawable and mesh.visible):
                continue
            copies = self._copies(index, mesh)
            if len(copies) == 0:
                continue
            self._signatures[mesh.path] = self._signature(mesh, copies)
            self._geometry_seen[mesh.path] = mesh.geometry_version
            mirrored = np.linalg.det(copies[:, :3, :3]) < 0
            for material, tri_first, tri_count in mesh.geometry.groups:
                for m in (False, True):
                    sel = copies[mirrored == m]
                    if len(sel) == 0 or tri_count == 0:
                        continue
                    n = len(sel)
                    meshes.append(mesh)
                    firsts.append(start)
                    counts.append(n)
                    mirrors.append(m)
                    groups.append((tri_first, tri_count))
                    mats.append(material if material is not None else mesh.material_id)
                    models.append(sel)
                    ids.append(np.full(n, mesh.prim_id, np.uint32))
                    boxes.append(world_aabbs(sel, mesh.geometry.local_extent))
                    self._slots_of.setdefault(mesh.path, []).append(np.arange(start, start + n))
                    self._mirror_of.setdefault(mesh.path, []).append(m)
                    start += n
        self.meshes = meshes
        self.item_first = np.asarray(firsts, np.int64)
        self.item_count = np.asarray(counts, np.int64)
        self.item_mirrored = np.asarray(mirrors, bool)
        self.item_tri_first = np.asarray([g[0] for g in groups], np.int64)
        self.item_tri_count = np.asarray([g[1] for g in groups], np.int64)
        self.item_material = mats
        self.instance_item = np.repeat(np.arange(len(meshes)), self.item_count)
        self.models = np.concatenate(models) if models else np.zeros((0, 4, 4))
        self.prim_ids = np.concatenate(ids) if ids else np.zeros(0, np.uint32)
        self.aabbs = np.concatenate(boxes) if boxes else np.zeros((0, 2, 3))
        self.layout_version += 1
        self.change_log = []
        self.data_version += 1
        self.dirty_slots = None
        self._valid = True

    # ------------------------------------------------------------------ queries
    def scene_bounds(self) -> np.ndarray | None:
        if len(self.aabbs) == 0:
            return None
        return np.stack([self.aabbs[:, 0].min(0), self.aabbs[:, 1].max(0)])

    def changes_since(self, data_version: int) -> np.ndarray | None:
        """World boxes (N,2,3) changed after ``data_version`` (None: unknown, assume all)."""
        got = self.changed_slots_since(data_version)
        return None if got is None else got[0]

    def changed_slots_since(self, data_version: int) -> tuple[np.ndarray, np.ndarray] | None:
        """(world boxes (N,2,3), instance slots (N,)) changed after ``data_version``: each
        changed slot twice, with its box before and after the change (None: unknown, assume
        every slot)."""
        if data_version == self.data_version:
            return np.zeros((0, 2, 3)), np.zeros(0, np.int64)
        entries = [(b, s) for v, b, s in self.change_log if v > data_version]
        if not self.change_log or self.change_log[0][0] > data_version + 1:
            return None
        if not entries:
            return np.zeros((0, 2, 3)), np.zeros(0, np.int64)
        return (np.concatenate([b for b, _ in entries]),
                np.concatenate([s for _, s in entries]).astype(np.int64))

    def frustum_visible(self, view_proj: np.ndarray, boxes: np.ndarray | None = None
                        ) -> np.ndarray:
        """Boolean mask over instances (or ``boxes``) whose world AABB intersects the clip
        volume."""
        boxes = self.aabbs if boxes is None else boxes
        if len(boxes) == 0:
            return np.zeros(0, bool)
        m = view_proj
        planes = np.stack([m[3] + m[0], m[3] - m[0], m[3] + m[1], m[3] - m[1],
                           m[3] + m[2], m[3] - m[2]])          # (6,4) GL clip planes
        lo, hi = boxes[:, 0], boxes[:, 1]
        n = planes[:, :3]
        # The AABB corner farthest along each plane normal.
        p = np.where(n[None] >= 0, hi[:, None, :], lo[:, None, :])   # (N,6,3)
        d = np.einsum("npk,pk->np", p, n) + planes[:, 3]
        return np.all(d >= 0, axis=1)
