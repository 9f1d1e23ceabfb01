"""The resource registry: the only code in hdfx that creates GL objects or uploads data.

Sync queues work on prims; ``commit()`` turns it into GPU state: mesh vertex/index data into
shared pools (one vertex buffer and one index buffer for every mesh, so a pass draws a whole
batch with one indirect call), per-instance constants into a storage buffer, programs into a
cache keyed by an immutable ``ShaderKey``. Every creation and upload goes through a counter
here, so the per-frame ``rebuilt`` statistics cannot miss anything.
"""
from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field

import moderngl
import numpy as np

from hdfx.gl.context import GLContext
from hdfx.gl.shader_source import AssembledSource, assemble, format_compile_error

VERTEX_FLOATS = 16          # position 3, normal 3, color 4, st 2, tangent 4
VERTEX_BYTES = VERTEX_FLOATS * 4
VERTEX_LAYOUT = (("3f", "a_position"), ("3f", "a_normal"), ("4f", "a_color"), ("2f", "a_st"),
                 ("4f", "a_tangent"))
INSTANCE_BYTES = 144        # mat4 model, mat4 normal matrix, uvec4 ids (std430)
FLAG_SINGLE_SIDED = 1
FLAG_MIRRORED = 2


class ShaderError(Exception):
    """A program failed to compile or link; the message names the key and source lines."""


@dataclass(frozen=True)
class ShaderKey:
    """Everything that defines a program's code; nothing else may influence the source."""

    vertex: str
    fragment: str
    defines: tuple[tuple[str, object], ...] = ()
    # External effect files: (include name, path, sha1 of the content) - the hash makes an
    # edited effect file a new program.
    externals: tuple[tuple[str, str, str], ...] = ()

    def describe(self) -> str:
        d = ",".join(f"{k}={v}" for k, v in self.defines)
        return f"{self.vertex}+{self.fragment}[{d}]"


@dataclass
class ProgramRecord:
    program: object
    key: ShaderKey
    link_ms: float
    first_draw_ms: float | None = None
    refcount: int = 0


class RangeAllocator:
    """First-fit allocation of element ranges inside a growable buffer."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.free: list[tuple[int, int]] = [(0, capacity)] if capacity else []

    def alloc(self, n: int) -> int | None:
        for i, (start, size) in enumerate(self.free):
            if size >= n:
                if size == n:
                    self.free.pop(i)
                else:
                    self.free[i] = (start + n, size - n)
                return start
        return None

    def release(self, start: int, n: int) -> None:
        if n <= 0:
            return
        self.free.append((start, n))
        self.free.sort()
        merged: list[tuple[int, int]] = []
        for s, z in self.free:
            if merged and merged[-1][0] + merged[-1][1] == s:
                merged[-1] = (merged[-1][0], merged[-1][1] + z)
            else:
                merged.append((s, z))
        self.free = merged

    def grow(self, new_capacity: int) -> None:
        self.release(self.capacity, new_capacity - self.capacity)
        self.capacity = new_capacity


class GrowableBuffer:
    """A GL buffer of fixed-size elements with range allocation; grows by GPU-side copy."""

    def __init__(self, registry: "ResourceRegistry", element_bytes: int, capacity: int,
                 name: str) -> None:
        self.registry = registry
        self.element_bytes = element_bytes
        self.name = name
        self.alloc = RangeAllocator(capacity)
        self.buffer = registry.ctx.buffer(reserve=max(capacity, 1) * element_bytes)
        self.version = 0     # bumped on reallocation: VAOs must be rebuilt

    def allocate(self, n: int) -> int:
        start = self.alloc.alloc(n)
        if start is None:
            new_cap = max(self.alloc.capacity * 2, self.alloc.capacity + n, 1024)
            ctx = self.registry.ctx
            new = ctx.buffer(reserve=new_cap * self.element_bytes)
            used = self.alloc.capacity * self.element_bytes
            if used:
                ctx.copy_buffer(new, self.buffer, size=used)
            self.buffer.release()
            self.buffer = new
            self.alloc.grow(new_cap)
            self.version += 1
            self.registry.counters["buffer_reallocations"] += 1
            start = self.alloc.alloc(n)
        return start

    def write(self, start: int, data: bytes) -> None:
        self.buffer.write(data, offset=start * self.element_bytes)


@dataclass
class MeshResource:
    """Where one mesh's data lives in the shared pools."""

    vertex_start: int = -1
    vertex_count: int = 0
    index_start: int = -1
    index_count: int = 0
    geometry_version: int = -1
    topology_version: int = -1
    owner: int = 0              # id() of the Mesh prim the data came from


@dataclass
class CommitReport:
    meshes_uploaded: int = 0
    instances_uploaded: int = 0
    layout_rebuilt: bool = False
    counters: Counter = field(default_factory=Counter)


class ResourceRegistry:
    """GPU objects by key, with counters of what was created or uploaded."""

    def __init__(self, gl: GLContext) -> None:
        self.gl = gl
        self.ctx = gl.ctx
        self.counters: Counter = Counter()
        self.programs: dict[ShaderKey, ProgramRecord] = {}
        self.vertices = GrowableBuffer(self, VERTEX_BYTES, 0, "vertices")
        self.indices = GrowableBuffer(self, 4, 0, "indices")
        self.instances = GrowableBuffer(self, INSTANCE_BYTES, 0, "instances")
        self.meshes: dict[str, MeshResource] = {}
        self._vaos: dict[tuple, object] = {}
        self._mesh_layout_version = 0      # bumped when any mesh's pool range moves
        self._item_range_key: tuple | None = None
        self._instance_layout_version = -1
        self.item_first_index = np.zeros(0, np.uint32)
        self.item_index_count = np.zeros(0, np.uint32)
        self.item_base_vertex = np.zeros(0, np.uint32)
        self.item_material_slot = np.zeros(0, np.uint32)
        self.item_light_mask = np.zeros(0, np.uint32)     # light linking, per draw item
        self.slot_buffer = self.ctx.buffer(reserve=4)
        self._slot_capacity = 1
        self.command_buffer = self.ctx.buffer(reserve=20)
        self._command_capacity = 1
        self.uniform_buffers: dict[str, object] = {}
        self._render_targets: dict[tuple, dict] = {}
        self._default_fbo = None
        self._display_targets: dict[tuple, object] = {}
        from hdfx.materials.effect import MATERIAL_FLOATS

        self._material_bytes = MATERIAL_FLOATS * 4
        self._material_slots: dict[str | None, int] = {}
        self._material_dirty: set = set()
        self._material_capacity = 1
        self.material_buffer = self.ctx.buffer(reserve=self._material_bytes)
        self._effect_bytes = 16 * 16
        self.effect_param_buffer = self.ctx.buffer(reserve=self._effect_bytes)
        self._networks: dict = {}
        self._features: dict = {}
        self._texture_files: dict = {}
        self._texture_records: dict = {}
        self._dummy = None
        self._samplers: dict = {}
        # Specialisation over a frame range: path -> the material's networks at every time of
        # the range (animated materials only); their union of features is compiled once.
        self.range_networks: dict[str | None, list] = {}
        self._shadow_maps: dict[int, tuple] = {}
        self._dummy_shadow = None
        self._dfg = None
        self.texture_max_size: int | None = None
        self.materials_version = 0
        self.anisotropy = 16.0
        self.warnings: list[str] = []
        self.material_slot(None)

    def _bind_default_framebuffer(self) -> None:
        # moderngl re-binds "the bound framebuffer" after creating one; if that is a
        # released object, GL reports INVALID_OPERATION. Bind name 0 before releasing.
        if self._default_fbo is None:
            self._default_fbo = self.ctx.detect_framebuffer(0)
        self._default_fbo.use()

    def drop_caches(self) -> None:
        """Forget every program, texture and mesh upload (the untracked mode of the change
        tracking benchmark: rebuild everything each frame, as the 2004 paper did)."""
        self._bind_default_framebuffer()
        for rec in self.programs.values():
            rec.program.release()
        for vao in self._vaos.values():
            vao.release()
        self.programs.clear()
        self._vaos.clear()
        for rec in self._texture_files.values():
            if rec.get("texture") is not None:
                rec["texture"].release()
        self._texture_files.clear()
        self._texture_records.clear()
        for path in list(self.meshes):
            self._release_mesh(path)
        self._material_dirty.update(self._material_slots)
        self._features.clear()
        self._instance_layout_version = -1
        self._item_range_key = None
        self.materials_version += 1

    def _warn(self, message: str) -> None:
        if message not in self.warnings:
            self.warnings.append(message)

    def release(self) -> None:
        self._bind_default_framebuffer()
        for rec in self._texture_files.values():
            if rec.get("texture") is not None:
                rec["texture"].release()
        self._texture_files.clear()
        if self._dummy is not None:
            self._dummy.release()
        for tex, fbo in self._shadow_maps.values():
            fbo.release()
            tex.release()
        self._shadow_maps.clear()
        if self._dummy_shadow is not None:
            self._dummy_shadow.release()
        if self._dfg is not None:
            self._dfg.release()
        if self._samplers:
            from OpenGL import GL

            GL.glDeleteSamplers(len(self._samplers), list(self._samplers.values()))
        self._samplers.clear()
        self.material_buffer.release()
        self.effect_param_buffer.release()
        for rec in self.programs.values():
            rec.program.release()
        for vao in self._vaos.values():
            vao.release()
        for t in self._render_targets.values():
            for obj in t["release"]:
                obj.release()
        for buf in [self.vertices.buffer, self.indices.buffer, self.instances.buffer,
                    self.slot_buffer, self.command_buffer, *self.uniform_buffers.values()]:
            buf.release()
        for fbo in self._display_targets.values():
            fbo.color_attachments[0].release()
            fbo.release()
        self._display_targets.clear()
        self.programs.clear()
        self._vaos.clear()
        self._render_targets.clear()
        self.uniform_buffers.clear()

    # ------------------------------------------------------------------ counters
    def take_counters(self) -> Counter:
        c, self.counters = self.counters, Counter()
        return c

    # ------------------------------------------------------------------ programs
    def program(self, key: ShaderKey) -> ProgramRecord:
        rec = self.programs.get(key)
        if rec is not None:
            return rec
        defines = dict(key.defines)
        ext = {name: path for name, path, _ in key.externals}
        sources: dict[str, AssembledSource] = {
            "vertex": assemble(key.vertex, defines, externals=ext),
            "fragment": assemble(key.fragment, defines, externals=ext),
        }
        t0 = time.perf_counter()
        try:
            prog = self.ctx.program(vertex_shader=sources["vertex"].text,
                                    fragment_shader=sources["fragment"].text)
        except Exception as exc:  # moderngl.Error carries the driver's log
            raise ShaderError(f"program {key.describe()} failed:\n"
                              f"{format_compile_error(str(exc), sources)}") from None
        link_ms = (time.perf_counter() - t0) * 1e3
        rec = ProgramRecord(program=prog, key=key, link_ms=link_ms)
        self.programs[key] = rec
        self.counters["programs"] += 1
        return rec

    # ------------------------------------------------------------------ buffers
    def uniform_buffer(self, name: str, data: bytes) -> object:
        buf = self.uniform_buffers.get(name)
        if buf is None or buf.size != len(data):
            if buf is not None:
                buf.release()
            buf = self.ctx.buffer(data)
            self.uniform_buffers[name] = buf
        else:
            buf.write(data)
        self.counters["uniform_updates"] += 1
        return buf

    def _release_mesh(self, path: str) -> None:
        res = self.meshes.pop(path, None)
        if res is None:
            return
        self.vertices.alloc.release(res.vertex_start, res.vertex_count)
        self.indices.alloc.release(res.index_start, res.index_count)

    def commit(self, index, changed: list) -> CommitReport:
        """Upload what the last sync changed: mesh data of ``changed`` meshes, instance rows."""
        from hdfx.index.prims import Mesh

        report = CommitReport()
        for prim in changed:
            if not isinstance(prim, Mesh):
                continue
            if index.rprims.get(prim.path) is not prim:
                res = self.meshes.get(prim.path)
                if res is not None and res.owner == id(prim):     # a removed prim's data
                    self._release_mesh(prim.path)
                continue
            if not prim.drawable:
                self._release_mesh(prim.path)
                continue
            res = self.meshes.get(prim.path)
            if res is not None and res.owner != id(prim):         # re-created at this path
                self._release_mesh(prim.path)
                res = None
            geo = prim.geometry
            nv, ni = len(geo.positions), int(geo.triangles.size)
            if res is not None and res.geometry_version == prim.geometry_version:
                continue
            if res is None or res.vertex_count != nv or res.index_count != ni:
                self._release_mesh(prim.path)
                res = MeshResource(vertex_start=self.vertices.allocate(nv), vertex_count=nv,
                                   index_start=self.indices.allocate(ni), index_count=ni,
                                   owner=id(prim))
                self.meshes[prim.path] = res
                self._mesh_layout_version += 1
                self.indices.write(res.index_start, geo.triangles.astype(np.uint32).tobytes())
            elif prim.topology_version != res.topology_version:
                self.indices.write(res.index_start, geo.triangles.astype(np.uint32).tobytes())
            res.topology_version = prim.topology_version
            data = np.empty((nv, VERTEX_FLOATS), np.float32)
            data[:, 0:3] = geo.positions
            data[:, 3:6] = geo.normals
            data[:, 6:10] = geo.colors
            data[:, 10:12] = geo.st
            data[:, 12:16] = geo.tangents
            self.vertices.write(res.vertex_start, data.tobytes())
            res.geometry_version = prim.geometry_version
            self.counters["buffers"] += 1
            report.meshes_uploaded += 1
        self._refresh_item_ranges(index.draw_items)
        self._commit_materials(index, changed)
        report.instances_uploaded = self._commit_instances(index.draw_items)
        report.counters = Counter(self.counters)
        return report

    def _commit_instances(self, items) -> int:
        if items.layout_version != self._instance_layout_version:
            slots = None
            n = items.instance_count
            if n > self.instances.alloc.capacity:
                self.instances.alloc = RangeAllocator(0)
                self.instances.buffer.release()
                self.instances.buffer = self.ctx.buffer(reserve=max(n, 1) * INSTANCE_BYTES)
                self.instances.alloc.grow(max(n, 1))
                self.instances.version += 1
            self._instance_layout_version = items.layout_version
            items.take_dirty_slots()
        else:
            slots = items.take_dirty_slots()
            if slots is not None and len(slots) == 0:
                return 0
        rows = self._instance_rows(items, slots)
        if slots is None:
            if len(rows):
                self.instances.write(0, rows.tobytes())
            self.counters["instance_uploads"] += 1
            return len(rows)
        # Contiguous runs of changed slots, one write each.
        breaks = np.flatnonzero(np.diff(slots) != 1) + 1
        for run_idx, run in zip(np.split(np.arange(len(slots)), breaks), np.split(slots, breaks)):
            self.instances.write(int(run[0]), rows[run_idx].tobytes())
        self.counters["instance_uploads"] += 1
        return len(slots)

    def set_light_masks(self, masks: np.ndarray) -> bool:
        """Per-item light-link masks; a change re-uploads the instance rows."""
        masks = np.asarray(masks, np.uint32)
        uploaded = self.item_light_mask if len(self.item_light_mask) == len(masks) else \
            np.full(len(masks), 0xFFFFFFFF, np.uint32)    # what rows without masks carry
        self.item_light_mask = masks
        if not np.array_equal(masks, uploaded):
            self._instance_layout_version = -1
            return True
        return False

    def commit_instances(self, items) -> int:
        """Re-upload instance rows now (after a light-link mask change in this frame)."""
        return self._commit_instances(items)

    def _instance_rows(self, items, slots: np.ndarray | None) -> np.ndarray:
        sel = slice(None) if slots is None else slots
        models = items.models[sel]
        n = len(models)
        rows = np.zeros((n, INSTANCE_BYTES // 4), np.float32)
        if n == 0:
            return rows
        m3 = models[:, :3, :3]
        det = np.linalg.det(m3)
        ok = np.abs(det) > 1e-30
        normal = np.repeat(np.eye(3)[None], n, axis=0)
        if ok.any():
            normal[ok] = np.transpose(np.linalg.inv(m3[ok]), (0, 2, 1))
        n4 = np.zeros((n, 4, 4))
        n4[:, :3, :3] = normal
        n4[:, 3, 3] = 1.0
        # GL reads mat4 column-major: a C-order transpose of the numpy matrix.
        rows[:, 0:16] = np.transpose(models, (0, 2, 1)).reshape(n, 16)
        rows[:, 16:32] = np.transpose(n4, (0, 2, 1)).reshape(n, 16)
        ids = rows[:, 32:36].view(np.uint32)
        item = items.instance_item[sel]
        ids[:, 0] = items.prim_ids[sel]
        single = np.array([not m.double_sided for m in items.meshes], bool)[item] \
            if len(items.meshes) else np.zeros(n, bool)
        ids[:, 1] = single * FLAG_SINGLE_SIDED + items.item_mirrored[item] * FLAG_MIRRORED
        ids[:, 2] = self.item_material_slot[item] if len(self.item_material_slot) else 0
        ids[:, 3] = self.item_light_mask[item] if len(self.item_light_mask) == len(
            items.meshes) else 0xFFFFFFFF
        return rows

    def _refresh_item_ranges(self, items) -> None:
        key = (items.layout_version, self._mesh_layout_version)
        if key == self._item_range_key:
            return
        res = [self.meshes[m.path] for m in items.meshes]
        start = np.array([r.index_start for r in res], np.int64)
        self.item_first_index = (start + 3 * items.item_tri_first).astype(np.uint32)
        self.item_index_count = (3 * items.item_tri_count).astype(np.uint32)
        self.item_base_vertex = np.array([r.vertex_start for r in res], np.uint32)
        self.item_material_slot = np.array([self.material_slot(m) for m in items.item_material],
                                           np.uint32)
        self._item_range_key = key

    # ------------------------------------------------------------------ materials
    def material_slot(self, path: str | None) -> int:
        slot = self._material_slots.get(path)
        if slot is None:
            slot = len(self._material_slots)
            self._material_slots[path] = slot
            self._material_dirty.add(path)
        return slot

    def features(self, path: str | None, display_translucent: bool):
        """The effect features of a material (cached until the material changes)."""
        from hdfx.materials.effect import surface_features
        from hdfx.materials.network import fallback_network

        key = (path, display_translucent)
        f = self._features.get(key)
        if f is None:
            network = self._networks.get(path) or fallback_network(path or "<none>")
            f = surface_features(network, display_translucent, warn=self._warn)
            samples = self.range_networks.get(path)
            if samples:
                from hdfx.materials.effect import union_features

                f = union_features([f] + [surface_features(n, display_translucent)
                                          for n in samples])
            self._features[key] = f
        return f

    def textures_of(self, path: str | None, display_translucent: bool) -> tuple:
        """(texture, sampler) per slot of a material (a dummy texture for failed ones); the
        sampler carries the slot's wrap modes (useMetadata: the file's own, else black)."""
        f = self.features(path, display_translucent)
        out = []
        for n in f.textures:
            rec = self._texture_records.get(n)
            tex = rec["texture"] if rec is not None else None
            meta = rec["wrap"] if rec is not None else None
            ws = n.wrap_s if n.wrap_s != "useMetadata" else ((meta or ("black",))[0] or "black")
            wt = n.wrap_t if n.wrap_t != "useMetadata" else ((meta or (None, "black"))[1]
                                                             or "black")
            out.append((tex if tex is not None else self._dummy_texture(),
                        self.sampler(ws, wt)))
        return tuple(out)

    WRAP_GL = {"black": 0x812D, "clamp": 0x812F, "repeat": 0x2901, "mirror": 0x8370}

    def sampler(self, wrap_s: str, wrap_t: str):
        """A sampler object per wrap pair: trilinear, the registry's anisotropy, and the
        UsdUVTexture wrap modes as GL wrap modes (black: clamp to a transparent border)."""
        key = (wrap_s, wrap_t, self.anisotropy)
        smp = self._samplers.get(key)
        if smp is None:
            from OpenGL import GL

            # moderngl's Sampler cannot mirror and hides its GL name: a GL sampler object.
            smp = int(GL.glGenSamplers(1))
            GL.glSamplerParameteri(smp, GL.GL_TEXTURE_MIN_FILTER, GL.GL_LINEAR_MIPMAP_LINEAR)
            GL.glSamplerParameteri(smp, GL.GL_TEXTURE_MAG_FILTER, GL.GL_LINEAR)
            GL.glSamplerParameterf(smp, 0x84FE, float(self.anisotropy))  # MAX_ANISOTROPY
            GL.glSamplerParameterfv(smp, GL.GL_TEXTURE_BORDER_COLOR, (0.0, 0.0, 0.0, 0.0))
            for axis, mode in ((GL.GL_TEXTURE_WRAP_S, wrap_s), (GL.GL_TEXTURE_WRAP_T, wrap_t)):
                GL.glSamplerParameteri(smp, axis, self.WRAP_GL.get(mode, 0x812D))
            self._samplers[key] = smp
        return smp

    def _dummy_texture(self):
        if self._dummy is None:
            self._dummy = self.ctx.texture((1, 1), 4, np.zeros(4, np.float32).tobytes(),
                                           dtype="f4")
        return self._dummy

    def _load_texture(self, node) -> dict:
        """Decode (OIIO via hdfx.textures) and upload one UsdUVTexture file, once per file
        and colour space; every upload is counted under ``textures``."""
        from hdfx.textures.loader import TextureError, TextureRequest, load

        key = (node.asset_path, node.anchor, node.source_color_space, self.texture_max_size)
        rec = self._texture_files.get(key)
        if rec is not None:
            return rec
        rec = {"texture": None, "ok": False, "wrap": None}
        if not node.asset_path:
            self._texture_files[key] = rec
            return rec
        try:
            img = load(TextureRequest(node.asset_path, node.anchor, node.source_color_space,
                                      self.texture_max_size))
        except TextureError as exc:
            self._warn(f"{node.prim_path}: {exc}; its fallback is used")
            self._texture_files[key] = rec
            return rec
        if isinstance(img, dict):
            self._warn(f"{node.prim_path}: <UDIM> textures are not drawn by the GL path yet; "
                       f"its fallback is used")
            self._texture_files[key] = rec
            return rec
        for w in getattr(img, "warnings", []) or []:
            self._warn(f"{node.prim_path}: {w}")
        px = np.ascontiguousarray(img.pixels, np.float32)
        h, w, c = px.shape
        rgba = np.empty((h, w, 4), np.float32)
        if c == 1:            # grey: rgb = value, a = 1 (UsdUVTexture channel rules)
            rgba[..., :3], rgba[..., 3] = px[..., :1], 1.0
        elif c == 2:          # grey + alpha
            rgba[..., :3], rgba[..., 3] = px[..., :1], px[..., 1]
        elif c == 3:
            rgba[..., :3], rgba[..., 3] = px, 1.0
        else:
            rgba[:] = px[..., :4]
        tex = self.ctx.texture((w, h), 4, rgba.astype(np.float16).tobytes(), dtype="f2")
        tex.build_mipmaps()
        tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        tex.anisotropy = self.anisotropy
        tex.repeat_x = tex.repeat_y = True
        rec = {"texture": tex, "ok": True, "wrap": img.wrap_metadata, "ms": img.load_ms,
               "path": img.resolved_path}
        self._texture_files[key] = rec
        self.counters["textures"] += 1
        return rec

    def _commit_materials(self, index, changed) -> None:
        from hdfx.index.prims import Material
        from hdfx.materials.effect import material_block

        for prim in changed:
            if isinstance(prim, Material):
                self._networks[prim.path] = prim.network
                self._features = {k: v for k, v in self._features.items() if k[0] != prim.path}
                self._material_dirty.add(prim.path)
        if not self._material_dirty:
            return
        self.materials_version += 1
        n = len(self._material_slots)
        if n > self._material_capacity:
            self._material_capacity = max(n, 2 * self._material_capacity)
            data = self.material_buffer.read() if self.material_buffer.size else b""
            self.material_buffer.release()
            self.material_buffer = self.ctx.buffer(reserve=self._material_capacity *
                                                   self._material_bytes)
            if data:
                self.material_buffer.write(data)
            params = self.effect_param_buffer.read()
            self.effect_param_buffer.release()
            self.effect_param_buffer = self.ctx.buffer(reserve=self._material_capacity *
                                                       self._effect_bytes)
            self.effect_param_buffer.write(params)
        from hdfx.materials.effect import effect_params_block
        from hdfx.materials.network import fallback_network

        for path in sorted(self._material_dirty, key=str):
            slot = self._material_slots.get(path)
            if slot is None:
                continue
            network = self._networks.get(path) or fallback_network(path or "<none>")
            feats = self.features(path, False)
            loaded = {}
            for node in feats.textures:
                rec = self._load_texture(node)
                self._texture_records[node] = rec
                loaded[node] = (rec["ok"], rec["wrap"])
            block = material_block(network, feats, loaded)
            self.material_buffer.write(block.tobytes(), offset=slot * self._material_bytes)
            if feats.external is not None:
                self.effect_param_buffer.write(effect_params_block(network, feats).tobytes(),
                                               offset=slot * self._effect_bytes)
            self.counters["material_updates"] += 1
        self._material_dirty.clear()

    # ------------------------------------------------------------------ per-draw data
    def upload_slots(self, slots: np.ndarray) -> None:
        data = slots.astype(np.uint32)
        if len(data) > self._slot_capacity:
            self.slot_buffer.release()
            self._slot_capacity = max(len(data), 2 * self._slot_capacity)
            self.slot_buffer = self.ctx.buffer(reserve=self._slot_capacity * 4)
            self._vaos.clear()
        if len(data):
            self.slot_buffer.write(data.tobytes())
        self.counters["draw_list_uploads"] += 1

    def upload_commands(self, commands: np.ndarray) -> None:
        if len(commands) > self._command_capacity:
            self.command_buffer.release()
            self._command_capacity = max(len(commands), 2 * self._command_capacity)
            self.command_buffer = self.ctx.buffer(reserve=self._command_capacity * 20)
        if len(commands):
            self.command_buffer.write(np.ascontiguousarray(commands, np.uint32).tobytes())

    def mesh_vao(self, rec: ProgramRecord) -> object:
        key = (rec.key, self.vertices.version, self.indices.version, self._slot_capacity,
               id(self.vertices.buffer), id(self.indices.buffer), id(self.slot_buffer))
        vao = self._vaos.get(key)
        if vao is None:
            for k in [k for k in self._vaos if k[0] == rec.key and len(k) > 2]:
                self._vaos.pop(k).release()
            # Attributes a program does not use are optimised out: skip their bytes.
            fmt, names = [], []
            for f, name in VERTEX_LAYOUT:
                if name in rec.program:
                    fmt.append(f)
                    names.append(name)
                else:
                    fmt.append(f"{f[0]}x4")
            vao = self.ctx.vertex_array(
                rec.program,
                [(self.vertices.buffer, " ".join(fmt), *names),
                 (self.slot_buffer, "1u4/i", "a_slot")],
                index_buffer=self.indices.buffer, index_element_size=4)
            self._vaos[key] = vao
        return vao

    def fullscreen_vao(self, rec: ProgramRecord) -> object:
        """A buffer-less VAO for a full-screen-triangle program (resolve, colour passes)."""
        key = ("fullscreen", rec.key)
        vao = self._vaos.get(key)
        if vao is None:
            vao = self.ctx.vertex_array(rec.program, [])
            self._vaos[key] = vao
        return vao

    # ------------------------------------------------------------------ targets
    def render_targets(self, width: int, height: int, samples: int,
                       aovs: tuple[str, ...], color_dtype: str = "f2") -> dict:
        """MSAA targets for the main pass plus single-sample resolve targets, cached."""
        key = (width, height, samples, aovs, color_dtype)
        t = self._render_targets.get(key)
        if t is not None:
            return t
        self._bind_default_framebuffer()
        for old in self._render_targets.values():
            for obj in old["release"]:
                obj.release()
        self._render_targets.clear()
        ctx = self.ctx
        formats = {"color": (4, color_dtype), "depth": (1, "f4"), "normal": (4, "f2"),
                   "primId": (1, "u4")}
        ms, rs, release = {}, {}, []
        names = ["color"] + [a for a in ("depth", "normal", "primId") if a in aovs]
        msaa = samples > 1
        for name in names:
            comps, dtype = formats[name]
            rs[name] = ctx.texture((width, height), comps,
                                   dtype="f4" if name == "color" else dtype)
            rs[name].filter = (moderngl.NEAREST, moderngl.NEAREST)
            release.append(rs[name])
            if msaa:
                ms[name] = ctx.texture((width, height), comps, dtype=dtype, samples=samples)
                release.append(ms[name])
            else:               # no MSAA: the main pass renders into the resolved targets
                ms[name] = rs[name]
        depth = ctx.depth_texture((width, height), samples=samples if msaa else 0)
        release.append(depth)
        fbo = ctx.framebuffer(color_attachments=[ms[n] for n in names], depth_attachment=depth)
        resolve_fbo = ctx.framebuffer(color_attachments=[rs[n] for n in names]) if msaa else fbo
        release += [fbo, resolve_fbo] if msaa else [fbo]
        t = {"fbo": fbo, "resolve_fbo": resolve_fbo, "ms": ms, "resolved": rs, "names": names,
             "depth": depth, "release": release, "samples": samples,
             "actual_samples": self._actual_samples(fbo, samples)}
        self._render_targets[key] = t
        self.counters["render_targets"] += 1
        return t

    def display_target(self, width: int, height: int) -> object:
        """An RGBA8 framebuffer for the colour pass, cached by size."""
        fbo = self._display_targets.get((width, height))
        if fbo is None:
            self._bind_default_framebuffer()
            for old in self._display_targets.values():
                old.color_attachments[0].release()
                old.release()
            self._display_targets.clear()
            tex = self.ctx.texture((width, height), 4, dtype="f1")
            fbo = self.ctx.framebuffer(color_attachments=[tex])
            self._display_targets[(width, height)] = fbo
            self.counters["render_targets"] += 1
        return fbo

    def shadow_map(self, slot: int, resolution: int, atlas: tuple[int, int] = (1, 1)):
        """(depth texture, framebuffer) of a shadow slot, comparison-sampled (GEQUAL: with
        reversed-Z a point is lit when it is at least as near the light as the map);
        ``atlas`` faces across and down (an omni light: 3 x 2)."""
        rec = self._shadow_maps.get(slot)
        size = (resolution * atlas[0], resolution * atlas[1])
        if rec is None or rec[0].size != size:
            if rec is not None:
                self._bind_default_framebuffer()
                rec[1].release()
                rec[0].release()
            tex = self.ctx.depth_texture(size)
            tex.compare_func = ">="
            tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
            tex.repeat_x = tex.repeat_y = False
            fbo = self.ctx.framebuffer(depth_attachment=tex)
            rec = (tex, fbo)
            self._shadow_maps[slot] = rec
            self.counters["render_targets"] += 1
        return rec

    def dfg_texture(self):
        """The split-sum table (materials/dfg.py) as an RG32F texture, built once."""
        if self._dfg is None:
            from hdfx.materials import dfg

            t = dfg.table()
            tex = self.ctx.texture((t.shape[1], t.shape[0]), 2,
                                   np.ascontiguousarray(t, np.float32).tobytes(), dtype="f4")
            tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
            tex.repeat_x = tex.repeat_y = False
            self._dfg = tex
            self.counters["luts"] += 1
        return self._dfg

    def shadow_texture(self, slot: int):
        return self._shadow_maps[slot][0]

    def dummy_shadow_map(self):
        if self._dummy_shadow is None:
            tex = self.ctx.depth_texture((1, 1), np.zeros(1, np.float32).tobytes())
            tex.compare_func = ">="
            self._dummy_shadow = tex
        return self._dummy_shadow

    @property
    def actual_samples(self) -> int | None:
        """The MSAA sample count of the current render targets (None before a render)."""
        t = next(iter(self._render_targets.values()), None)
        return None if t is None else t["actual_samples"]

    def _actual_samples(self, fbo, requested: int) -> int:
        """The sample count the driver really allocated (llvmpipe rounds 1-4 up to 4)."""
        if requested <= 1:
            return 1
        from OpenGL import GL

        fbo.use()
        return int(np.asarray(GL.glGetIntegerv(GL.GL_SAMPLES)).ravel()[0])
