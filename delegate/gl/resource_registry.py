"""The resource registry: the only code in hdfx that creates GL objects or uploads data.

Sync queues work on prims; ``commit()`` turns it into GPU state: mesh vertex/index data into
shared pools (one vertex buffer and one index buffer for every mesh, so a pass draws a whole
batch with one indirect call), per-instance constants into a storage buffer, programs into a
cache keyed by an immutable ``ShaderKey``. Every creation and upload goes through a counter
here, so the per-frame ``rebuilt`` statistics cannot miss anything.
"""
from __future__ import annotations

import os
import time
from collections import Counter
from dataclasses import dataclass, field

import moderngl
import numpy as np

from hdfx.gl.context import GLContext
from hdfx.errors import EffectError
from hdfx.gl.shader_source import (AssembledSource, ShaderSourceError, assemble,
                                   effect_compile_error, format_compile_error)
from hdfx.textures.loader import to_half, to_rgba

VERTEX_FLOATS = 16          # position 3, normal 3, color 4, st 2, tangent 4
VERTEX_BYTES = VERTEX_FLOATS * 4
VERTEX_LAYOUT = (("3f", "a_position"), ("3f", "a_normal"), ("4f", "a_color"), ("2f", "a_st"),
                 ("4f", "a_tangent"))
PRIMVAR_STREAMS = 4         # hdfx.materials.effect.MAX_PRIMVAR_STREAMS vec4 per vertex
PRIMVAR_BYTES = PRIMVAR_STREAMS * 16
INSTANCE_BYTES = 144        # mat4 model, mat4 normal matrix, uvec4 ids (std430)
FLAG_SINGLE_SIDED = 1
FLAG_MIRRORED = 2




def _fit_tile(pixels: np.ndarray, w: int, h: int) -> np.ndarray:
    """A UDIM tile resized to the array's (w, h) (OIIO, Blackman-Harris: smaller tiles are
    magnified so every layer covers its whole tile)."""
    if pixels.shape[1] == w and pixels.shape[0] == h:
        return pixels
    import OpenImageIO as oiio

    c = pixels.shape[2]
    src = oiio.ImageBuf(np.ascontiguousarray(pixels, np.float32))
    dst = oiio.ImageBufAlgo.resize(src, "blackman-harris", roi=oiio.ROI(0, w, 0, h, 0, 1, 0, c))
    if dst.has_error:     # nearest texel instead (never seen; kept so a tile never fails)
        ys = (np.arange(h) * pixels.shape[0]) // h
        xs = (np.arange(w) * pixels.shape[1]) // w
        return np.ascontiguousarray(pixels[ys][:, xs])
    out = dst.get_pixels(oiio.FLOAT).reshape(h, w, c)
    return np.clip(out, pixels.min(axis=(0, 1)), pixels.max(axis=(0, 1)))


#: Bytes per texel of an uploaded texture file (half-float RGBA).
TEXEL_BYTES = 8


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
    link_ms: float                      # the driver's compile + link (ctx.program)
    first_draw_ms: float | None = None
    # $HDFX_TIME_COMPILE=1 (`hdfx bench startup`): both stages compiled once more on their
    # own beforehand, timed, so the bench can split link_ms into compile and link.
    compile_ms: float | None = None
    refcount: int = 0


def _time_compile(sources: dict) -> float | None:
    """Milliseconds the driver takes to compile the program's two stages alone (glCompileShader,
    no link), for `hdfx bench startup`'s compile / link split; None when GL is unavailable."""
    from hdfx.gl import raw as GL

    t0 = time.perf_counter()
    for kind, stage in ((GL.GL_VERTEX_SHADER, "vertex"), (GL.GL_FRAGMENT_SHADER, "fragment")):
        sh = GL.glCreateShader(kind)
        GL.glShaderSource(sh, sources[stage].text)
        GL.glCompileShader(sh)
        GL.glGetShaderiv(sh, GL.GL_COMPILE_STATUS)
        GL.glDeleteShader(sh)
    return (time.perf_counter() - t0) * 1e3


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
        from hdfx.materials.layout import EFFECT_PARAMS_BYTES, MATERIAL_FLOATS

        self._material_bytes = MATERIAL_FLOATS * 4
        self._material_slots: dict[str | None, int] = {}
        self._material_dirty: set = set()
        self._material_capacity = 1
        self.material_buffer = self.ctx.buffer(reserve=self._material_bytes)
        self._effect_bytes = EFFECT_PARAMS_BYTES
        self.effect_param_buffer = self.ctx.buffer(reserve=self._effect_bytes)
        self._networks: dict = {}
        self._features: dict = {}
        self._texture_files: dict = {}
        self._texture_records: dict = {}
        self._dummy = None
        self._dummy_array = None
        self._samplers: dict = {}
        # Generic primvar streams (effect.MAX_PRIMVAR_STREAMS vec4 per vertex), parallel to
        # the vertex pool (same element index), created when a mesh first carries one.
        self.primvar_pool = None
        self._primvar_capacity = 0
        # Specialisation over a frame range: path -> the material's networks at every time of
        # the range (animated materials only); their union of features is compiled once.
        self.range_networks: dict[str | None, list] = {}
        self._shadow_atlas: tuple | None = None        # (depth texture, framebuffer)
        self._shadow_samplers: tuple[int, int] | None = None   # (comparison, raw depth)
        self.shadow_atlas_version = 0                  # bumped when the atlas is replaced
        self._dfg = None
        self._ltc = None
        self._dome_env = None          # (content key, texture) of the textured dome
        self._ao_targets: dict | None = None           # dome occlusion (ao_targets)
        self.texture_max_size: int | None = None
        # --textureMemory: bytes of texture uploads kept resident (None: no limit); the
        # least recently drawn textures are released past it (_evict_textures) and every
        # texture is decoded at no more than texture_budget_cap() texels a side.
        self.texture_budget: int | None = None
        self._frame = 0                 # bumped per commit: the "recently used" clock
        # --textureSize auto: (asset path, anchor) -> the size decided for the frame range
        # (Engine.prepare_range); the explicit cap above still applies on top.
        self.texture_auto_sizes: dict[tuple, int] = {}
        self._light_textures: dict[str, tuple] = {}     # kind -> (content key, texture)
        # The files lights read (IES, rect textures, dome maps; textures/light_files.py),
        # loaded in commit when a light changed; _light_files_version: the index version
        # they were last brought up to date at.
        from hdfx.textures.light_files import LightFiles

        self.light_files = LightFiles()
        self.light_files.count = self._count
        self._light_files_version = None
        self.materials_version = 0
        self.geometry_uploads = 0          # meshes' vertex uploads so far (never reset)
        self.anisotropy = 16.0
        self.lod_bias = 0.0          # RenderSettings.texture_lod_bias (material samplers)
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
        self.light_files.drop()
        self._light_files_version = None
        for _key, tex in self._light_textures.values():
            tex.release()
        self._light_textures.clear()
        for path in list(self.meshes):
            self._release_mesh(path)
        self._material_dirty.update(self._material_slots)
        self._features.clear()
        self._instance_layout_version = -1
        self._item_range_key = None
        self.materials_version += 1

    def _count(self, name: str, n: int = 1) -> None:
        self.counters[name] += n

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
        if self._dummy_array is not None:
            self._dummy_array.release()
        if self.primvar_pool is not None:
            self.primvar_pool.release()
            self.primvar_pool = None
        if self._shadow_atlas is not None:
            self._shadow_atlas[1].release()
            self._shadow_atlas[0].release()
            self._shadow_atlas = None
        if self._shadow_samplers is not None:
            from hdfx.gl import raw as GL

            GL.glDeleteSamplers(2, list(self._shadow_samplers))
            self._shadow_samplers = None
        if self._dfg is not None:
            self._dfg.release()
        if self._ltc is not None:
            self._ltc.release()
            self._ltc = None
        for _key, tex in self._light_textures.values():
            tex.release()
        self._light_textures.clear()
        self.light_files.clear()
        if self._dome_env is not None:
            self._dome_env[1].release()
            self._dome_env = None
        if self._samplers:
            from hdfx.gl import raw as GL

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
        self._release_ao_targets()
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
        try:
            sources: dict[str, AssembledSource] = {
                "vertex": assemble(key.vertex, defines, externals=ext),
                "fragment": assemble(key.fragment, defines, externals=ext),
            }
        except ShaderSourceError as exc:
            if exc.effect:          # a fault of the user's effect file: a user error
                raise EffectError(str(exc)) from None
            raise
        compile_ms = _time_compile(sources) if os.environ.get("HDFX_TIME_COMPILE") else None
        t0 = time.perf_counter()
        try:
            prog = self.ctx.program(vertex_shader=sources["vertex"].text,
                                    fragment_shader=sources["fragment"].text)
        except Exception as exc:  # moderngl.Error carries the driver's log
            if key.externals:       # the user's effect: one line at its file and line
                raise EffectError(effect_compile_error(str(exc), sources,
                                                       key.externals[0][1])) from None
            raise ShaderError(f"program {key.describe()} failed:\n"
                              f"{format_compile_error(str(exc), sources)}") from None
        link_ms = (time.perf_counter() - t0) * 1e3
        rec = ProgramRecord(program=prog, key=key, link_ms=link_ms, compile_ms=compile_ms)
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
        self._frame += 1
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
            if geo.primvars is not None and geo.primvars.shape[1]:
                self._write_primvar_streams(res.vertex_start, geo.primvars)
            res.geometry_version = prim.geometry_version
            self.counters["buffers"] += 1
            self.geometry_uploads += 1       # (passes/light_tiles.py: positions moved)
            report.meshes_uploaded += 1
        self._refresh_item_ranges(index.draw_items)
        self._commit_materials(index, changed)
        self._commit_light_files(index, changed)
        report.instances_uploaded = self._commit_instances(index.draw_items)
        report.counters = Counter(self.counters)
        return report

    def _write_primvar_streams(self, start: int, streams: np.ndarray) -> None:
        """A mesh's generic primvar streams into the pool parallel to the vertex pool (grown
        to the vertex pool's capacity by a GPU-side copy when the range lies beyond it)."""
        n = len(streams)
        if start + n > self._primvar_capacity:
            cap = max(self.vertices.alloc.capacity, start + n)
            new = self.ctx.buffer(reserve=cap * PRIMVAR_BYTES)
            if self.primvar_pool is not None:
                self.ctx.copy_buffer(new, self.primvar_pool,
                                     size=self._primvar_capacity * PRIMVAR_BYTES)
                self.primvar_pool.release()
            self.primvar_pool, self._primvar_capacity = new, cap
            self.counters["buffer_reallocations"] += 1
        data = np.zeros((n, PRIMVAR_BYTES // 4), np.float32)
        data[:, :streams.shape[1]] = streams
        self.primvar_pool.write(data.tobytes(), offset=start * PRIMVAR_BYTES)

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

    def features(self, path: str | None, display_translucent: bool, layout: tuple | None = None):
        """The effect features of a material (cached until the material changes) drawn on a
        mesh whose primvar streams are ``layout`` (``PrimvarNeeds.streams``; None: the
        material's own)."""
        from hdfx.materials.effect import surface_features
        from hdfx.materials.network import fallback_network

        key = (path, display_translucent, layout)
        f = self._features.get(key)
        if f is None:
            network = self._networks.get(path) or fallback_network(path or "<none>")
            f = surface_features(network, display_translucent, warn=self._warn, layout=layout)
            samples = self.range_networks.get(path)
            if samples:
                from hdfx.materials.effect import union_features

                f = union_features([f] + [surface_features(n, display_translucent, layout=layout)
                                          for n in samples])
            self._features[key] = f
        return f

    def textures_of(self, path: str | None, display_translucent: bool,
                    layout: tuple | None = None) -> tuple:
        """(texture, sampler) per slot of a material (a dummy texture for failed ones); the
        sampler carries the slot's wrap modes (useMetadata: the file's own, else black). A
        UDIM slot is a 2D array clamped to its edges inside each tile (Storm's UDIM sampler:
        wrapS/wrapT do not apply; outside the present tiles the shader gives the fallback)."""
        f = self.features(path, display_translucent, layout)
        out = []
        for n in f.textures:
            rec = self._texture_records.get(n)
            if rec is not None and rec.get("evicted"):     # released for the budget: again
                rec = self._texture_records[n] = self._load_texture(n)
            if rec is not None:
                rec["used"] = self._frame
            tex = rec["texture"] if rec is not None else None
            if n.is_udim:
                out.append((tex if tex is not None else self._dummy_texture_array(),
                            self.sampler("clamp", "clamp")))
                continue
            meta = rec["wrap"] if rec is not None else None
            ws = n.wrap_s if n.wrap_s != "useMetadata" else ((meta or ("black",))[0] or "black")
            wt = n.wrap_t if n.wrap_t != "useMetadata" else ((meta or (None, "black"))[1]
                                                             or "black")
            out.append((tex if tex is not None else self._dummy_texture(),
                        self.sampler(ws, wt)))
        return tuple(out)

    WRAP_GL = {"black": 0x812D, "clamp": 0x812F, "repeat": 0x2901, "mirror": 0x8370}

    def sampler(self, wrap_s: str, wrap_t: str):
        """A sampler object per wrap pair: trilinear, the registry's anisotropy and LOD bias,
        and the UsdUVTexture wrap modes as GL wrap modes (black: clamp to a transparent
        border)."""
        key = (wrap_s, wrap_t, self.anisotropy, self.lod_bias)
        smp = self._samplers.get(key)
        if smp is None:
            from hdfx.gl import raw as GL

            # moderngl's Sampler cannot mirror and hides its GL name: a GL sampler object.
            smp = int(GL.glGenSamplers(1))
            GL.glSamplerParameteri(smp, GL.GL_TEXTURE_MIN_FILTER, GL.GL_LINEAR_MIPMAP_LINEAR)
            GL.glSamplerParameteri(smp, GL.GL_TEXTURE_MAG_FILTER, GL.GL_LINEAR)
            GL.glSamplerParameterf(smp, GL.GL_TEXTURE_MAX_ANISOTROPY, float(self.anisotropy))
            GL.glSamplerParameterf(smp, GL.GL_TEXTURE_LOD_BIAS, float(self.lod_bias))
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

    def texture_size_cap(self, node) -> int | None:
        """The largest side a texture file is uploaded at: the explicit cap and the
        automatic size of the range, whichever is smaller (None: the file's own)."""
        caps = [c for c in (self.texture_max_size,
                            self.texture_auto_sizes.get((node.asset_path, node.anchor)),
                            self.texture_budget_cap())
                if c is not None]
        return min(caps) if caps else None

    def texture_budget_cap(self) -> int | None:
        """The largest power-of-two side whose upload (half-float RGBA with MIP levels)
        takes at most a quarter of ``texture_budget``: no single texture can take the
        whole budget, and the decode stays near that size (textures/loader.py reduces
        while it reads)."""
        if self.texture_budget is None:
            return None
        side = 1
        while TEXEL_BYTES * (2 * side) ** 2 * 4 // 3 <= self.texture_budget // 4:
            side *= 2
        return max(side, 16)

    def texture_bytes(self) -> int:
        """Bytes of the texture files resident on the GPU (with their MIP levels)."""
        return sum(r.get("bytes", 0) for r in self._texture_files.values()
                   if r.get("texture") is not None)

    def _evict_textures(self) -> int:
        """Release the least recently drawn textures until the resident ones fit
        ``texture_budget``; textures drawn in the last frame or loaded now stay. An evicted
        texture is decoded again when a material draws it. Returns the count released."""
        if self.texture_budget is None:
            return 0
        total = self.texture_bytes()
        if total <= self.texture_budget:
            return 0
        evicted = 0
        order = sorted(((r.get("used", -1), k) for k, r in self._texture_files.items()
                        if r.get("texture") is not None), key=lambda e: e[0])
        for used, key in order:
            if total <= self.texture_budget or used >= self._frame - 1:
                break
            rec = self._texture_files.pop(key)
            total -= rec.get("bytes", 0)
            rec["texture"].release()
            rec["texture"] = None
            rec["evicted"] = True
            evicted += 1
        self.counters["textures_evicted"] += evicted
        if total > self.texture_budget:
            self._warn(f"the textures drawn in one frame take {total / 2**20:.0f} MB, more "
                       f"than --textureMemory {self.texture_budget / 2**20:.0f} MB")
        return evicted

    def set_texture_auto_sizes(self, sizes: dict[tuple, int]) -> bool:
        """New automatic sizes (once per frame range); materials whose textures change size
        are re-committed, so their textures re-upload at the next commit. True if any did."""
        if sizes == self.texture_auto_sizes:
            return False
        changed = {k for k in set(sizes) | set(self.texture_auto_sizes)
                   if sizes.get(k) != self.texture_auto_sizes.get(k)}
        self.texture_auto_sizes = dict(sizes)
        for path in self._material_slots:
            feats = self.features(path, False)
            if any((n.asset_path, n.anchor) in changed for n in feats.textures):
                self._material_dirty.add(path)
        return True

    def _load_texture(self, node) -> dict:
        """Decode (OIIO via hdfx.textures) and upload one UsdUVTexture file, once per file
        and colour space; every upload is counted under ``textures``."""
        from hdfx.textures.loader import TextureError, TextureRequest, load

        max_size = self.texture_size_cap(node)
        key = (node.asset_path, node.anchor, node.source_color_space, max_size)
        rec = self._texture_files.get(key)
        if rec is not None:
            return rec
        rec = {"texture": None, "ok": False, "wrap": None}
        if not node.asset_path:
            self._texture_files[key] = rec
            return rec
        try:
            img = load(TextureRequest(node.asset_path, node.anchor, node.source_color_space,
                                      max_size))
        except TextureError as exc:
            self._warn(f"{node.prim_path}: {exc}; its fallback is used")
            self._texture_files[key] = rec
            return rec
        if isinstance(img, dict):
            rec = self._upload_udim(node, img)
            self._texture_files[key] = rec
            return rec
        for w in getattr(img, "warnings", []) or []:
            self._warn(f"{node.prim_path}: {w}")
        rgba = to_rgba(img.pixels)
        h, w = rgba.shape[:2]
        half, clipped = to_half(rgba)
        if img.sanitized or clipped:        # one warning per texture file
            parts = ([f"{img.sanitized} NaN/Inf texels read as 0"] if img.sanitized else []) \
                + ([f"{clipped} texels beyond the half-float range clipped to +-65504"]
                   if clipped else [])
            self._warn(f"{node.prim_path}: texture {img.resolved_path}: {'; '.join(parts)}")
        tex = self.ctx.texture((w, h), 4, half.tobytes(), dtype="f2")
        tex.build_mipmaps()
        tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        tex.anisotropy = self.anisotropy
        tex.repeat_x = tex.repeat_y = True
        rec = {"texture": tex, "ok": True, "wrap": img.wrap_metadata, "ms": img.load_ms,
               "path": img.resolved_path, "bytes": TEXEL_BYTES * w * h * 4 // 3,
               "used": self._frame}
        self._texture_files[key] = rec
        self.counters["textures"] += 1
        return rec

    def _upload_udim(self, node, tiles: dict) -> dict:
        """A ``<UDIM>`` texture as one 2D array texture: the present tiles in increasing tile
        order, one layer each (the shader's tile -> layer lookup counts the tiles below, see
        ``hdfx.materials.effect.udim_mask``), resized to the largest tile's size, mip-mapped
        per layer. Counted once under ``textures``."""
        order = sorted(tiles)
        w = max(tiles[t].width for t in order)
        h = max(tiles[t].height for t in order)
        layers = np.empty((len(order), h, w, 4), np.float32)
        for i, t in enumerate(order):
            img = tiles[t]
            for text in getattr(img, "warnings", []) or []:
                self._warn(f"{node.prim_path}: {text}")
            layers[i] = to_rgba(_fit_tile(img.pixels, w, h))
        tex = self.ctx.texture_array((w, h, len(order)), 4,
                                     layers.astype(np.float16).tobytes(), dtype="f2")
        tex.build_mipmaps()
        tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        self.counters["textures"] += 1
        return {"texture": tex, "ok": True, "wrap": None, "tiles": tuple(order),
                "ms": sum(tiles[t].load_ms for t in order),
                "path": tiles[order[0]].resolved_path,
                "bytes": TEXEL_BYTES * w * h * len(order) * 4 // 3, "used": self._frame}

    def _dummy_texture_array(self):
        if self._dummy_array is None:
            self._dummy_array = self.ctx.texture_array((1, 1, 1), 4, np.zeros(
                4, np.float32).tobytes(), dtype="f4")
        return self._dummy_array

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
                loaded[node] = (rec["ok"], rec["wrap"], rec.get("tiles"))
            block = material_block(network, feats, loaded)
            self.material_buffer.write(block.tobytes(), offset=slot * self._material_bytes)
            if feats.external is not None:
                self.effect_param_buffer.write(effect_params_block(network, feats).tobytes(),
                                               offset=slot * self._effect_bytes)
            self.counters["material_updates"] += 1
        self._material_dirty.clear()
        self._evict_textures()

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
        streams = [f"a_pv{k}" for k in range(PRIMVAR_STREAMS) if f"a_pv{k}" in rec.program]
        if streams and self.primvar_pool is None:     # no mesh carries streams: zeros
            self._write_primvar_streams(0, np.zeros((1, 4), np.float32))
        key = (rec.key, self.vertices.version, self.indices.version, self._slot_capacity,
               id(self.vertices.buffer), id(self.indices.buffer), id(self.slot_buffer),
               id(self.primvar_pool) if streams else 0)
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
            content = [(self.vertices.buffer, " ".join(fmt), *names),
                       (self.slot_buffer, "1u4/i", "a_slot")]
            if streams:
                pv_fmt = " ".join("4f" if f"a_pv{k}" in streams else "4x4"
                                  for k in range(PRIMVAR_STREAMS))
                content.append((self.primvar_pool, pv_fmt, *streams))
            vao = self.ctx.vertex_array(rec.program, content,
                                        index_buffer=self.indices.buffer,
                                        index_element_size=4)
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
                       aovs: tuple[str, ...], color_dtype: str = "f2",
                       supersample: int = 1) -> dict:
        """Targets for the main pass at ``supersample`` x the frame's size in each direction
        (``samples`` MSAA samples) plus the frame-sized single-sample targets the resolve
        pass writes (passes/resolve_pass.py), cached. Without MSAA and supersampling the main
        pass renders into the resolved targets directly."""
        key = (width, height, samples, aovs, color_dtype, supersample)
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
        resolving = msaa or supersample > 1
        size = (width * supersample, height * supersample)
        for name in names:
            comps, dtype = formats[name]
            rs[name] = ctx.texture((width, height), comps,
                                   dtype="f4" if name == "color" else dtype)
            rs[name].filter = (moderngl.NEAREST, moderngl.NEAREST)
            release.append(rs[name])
            if msaa:
                ms[name] = ctx.texture(size, comps, dtype=dtype, samples=samples)
                release.append(ms[name])
            elif resolving:     # supersampled, one sample a texel
                ms[name] = ctx.texture(size, comps, dtype=dtype)
                ms[name].filter = (moderngl.NEAREST, moderngl.NEAREST)
                release.append(ms[name])
            else:               # the main pass renders into the resolved targets
                ms[name] = rs[name]
        depth = ctx.depth_texture(size, samples=samples if msaa else 0)
        release.append(depth)
        fbo = ctx.framebuffer(color_attachments=[ms[n] for n in names], depth_attachment=depth)
        resolve_fbo = ctx.framebuffer(color_attachments=[rs[n] for n in names]) \
            if resolving else fbo
        release += [fbo, resolve_fbo] if resolving else [fbo]
        t = {"fbo": fbo, "resolve_fbo": resolve_fbo, "ms": ms, "resolved": rs, "names": names,
             "depth": depth, "release": release, "samples": samples,
             "supersample": supersample,
             "actual_samples": self._actual_samples(fbo, samples)}
        self._render_targets[key] = t
        self.counters["render_targets"] += 1
        return t

    # ------------------------------------------------------------------ light files
    def _commit_light_files(self, index, changed) -> None:
        """Load the files of the lights (textures/light_files.py: IES profiles, rect-light
        textures, dome maps and the dome's prefilter) when a light changed or lights came or
        went, once per content; files no light refers to any more are dropped."""
        from hdfx.index.prims import Light

        if self._light_files_version == index.version and not any(
                isinstance(p, Light) for p in changed):
            return
        self._light_files_version = index.version
        self.light_files.update(list(index.prims_of(Light)))

    def commit_lights(self, packed) -> None:
        """Upload what light packing (passes/lighting.py) built from the loaded light files:
        the IES table (``packed.ies_table``), the rect-light texture array
        (``packed.rect_textures``) and the textured dome's prefiltered chain, each only when
        its content key changed; a table the lights no longer use is released."""
        for kind, data, key in (("ies", packed.ies_table, packed.ies_key),
                                ("rect", packed.rect_textures, packed.rect_key)):
            if data is None:
                rec = self._light_textures.pop(kind, None)
                if rec is not None:
                    rec[1].release()
                    self.counters["textures_evicted"] += 1
            else:
                self._light_texture(kind, data, key)
        if packed.dome is not None and packed.dome.textured:
            pre = packed.dome.texture.prefiltered
            self.set_dome_environment(pre.key, pre.levels)

    def light_textures(self) -> dict:
        """Texture unit -> texture of the lights' files as the last :meth:`commit_lights`
        left them: the IES table (0), the rect-light texture array (2)."""
        units = {"ies": 0, "rect": 2}
        return {units[k]: rec[1] for k, rec in self._light_textures.items()}

    def light_texture(self, kind: str, data: np.ndarray, key=None):
        """The texture of a light table: ``"ies"`` (rows, columns) float -> R32F 2D, read
        with texelFetch; ``"rect"`` (layers, H, W, 4) -> an RGBA16F mip-mapped 2D array.
        Uploaded when ``key`` (the table's content: which file in which band or layer; the
        array itself when None) differs from the last upload, kept otherwise."""
        return self._light_texture(kind, data, key)

    def _light_texture(self, kind: str, data: np.ndarray, key=None):
        rec = self._light_textures.get(kind)
        if rec is not None and (rec[0] is data if key is None else rec[0] == key):
            return rec[1]
        if rec is not None:
            rec[1].release()
        arr = np.ascontiguousarray(data, np.float32)
        if kind == "ies":
            tex = self.ctx.texture((arr.shape[1], arr.shape[0]), 1, arr.tobytes(), dtype="f4")
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        else:
            n, h, w, _ = arr.shape
            tex = self.ctx.texture_array((w, h, n), 4, np.minimum(arr, 65000.0).astype(
                np.float16).tobytes(), dtype="f2")
            tex.build_mipmaps()
            tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
            tex.repeat_x = tex.repeat_y = False
        self._light_textures[kind] = (data if key is None else key, tex)
        self.counters["textures"] += 1
        return tex

    def oit_targets(self, targets: dict) -> dict:
        """Weighted blended OIT targets beside ``targets`` (created at the first translucent
        draw in OIT mode, so opaque-only frames allocate nothing): accumulation and
        revealage, RGBA32F (HDR weights overflow fp16), with the main depth buffer attached
        for the depth test, plus a framebuffer over the (multisampled) colour to composite
        into. Released with ``targets``."""
        oit = targets.get("oit")
        if oit is not None:
            return oit
        self._bind_default_framebuffer()
        ctx = self.ctx
        w, h = targets["ms"]["color"].size
        samples = targets["samples"] if targets["samples"] > 1 else 0
        accum = ctx.texture((w, h), 4, dtype="f4", samples=samples)
        reveal = ctx.texture((w, h), 4, dtype="f4", samples=samples)
        if not samples:
            for t in (accum, reveal):
                t.filter = (moderngl.NEAREST, moderngl.NEAREST)
        fbo = ctx.framebuffer(color_attachments=[accum, reveal],
                              depth_attachment=targets["depth"])
        composite = ctx.framebuffer(color_attachments=[targets["ms"]["color"]])
        oit = {"fbo": fbo, "accum": accum, "reveal": reveal, "composite_fbo": composite}
        targets["release"] += [fbo, composite, accum, reveal]
        targets["oit"] = oit
        self.counters["render_targets"] += 1
        return oit

    def ao_targets(self, width: int, height: int) -> dict:
        """The dome-occlusion targets (passes/ao_pass.py) at the frame's single-sample size,
        created at the first frame that needs them (scenes without a dome, or with
        ``dome_occlusion = "none"``, allocate nothing) and cached by size: the geometry
        prepass (R32F view depth + RGBA16F view normal + its own depth buffer), the raw
        occlusion and the blurred occlusion (RG16F: visibility, view depth), each with its
        framebuffer."""
        t = self._ao_targets
        if t is not None and t["size"] == (width, height):
            return t
        self._bind_default_framebuffer()
        self._release_ao_targets()
        ctx = self.ctx
        depth = ctx.texture((width, height), 1, dtype="f4")
        normal = ctx.texture((width, height), 4, dtype="f2")
        zbuf = ctx.depth_texture((width, height))
        raw = ctx.texture((width, height), 2, dtype="f2")
        ao = ctx.texture((width, height), 2, dtype="f2")
        for tex in (depth, normal, raw, ao):
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            tex.repeat_x = tex.repeat_y = False
        prepass = ctx.framebuffer(color_attachments=[depth, normal], depth_attachment=zbuf)
        raw_fbo = ctx.framebuffer(color_attachments=[raw])
        ao_fbo = ctx.framebuffer(color_attachments=[ao])
        self._ao_targets = t = {
            "size": (width, height), "prepass_fbo": prepass, "depth": depth, "normal": normal,
            "raw": raw, "raw_fbo": raw_fbo, "ao": ao, "ao_fbo": ao_fbo,
            "release": [prepass, raw_fbo, ao_fbo, depth, normal, zbuf, raw, ao]}
        self.counters["render_targets"] += 1
        return t

    @property
    def has_ao_targets(self) -> bool:
        """Whether the dome-occlusion targets exist (tests: no dome, no allocation)."""
        return self._ao_targets is not None

    def _release_ao_targets(self) -> None:
        if self._ao_targets is not None:
            for obj in self._ao_targets["release"]:
                obj.release()
            self._ao_targets = None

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

    def shadow_atlas(self, side: int):
        """(depth texture, framebuffer) of the one shadow atlas every shadow map lives in
        (passes/shadow_maps.py allocates its rectangles), ``side`` x ``side`` texels; a new
        size replaces it (the shadow pass then re-renders every map). 24-bit depth,
        reversed-Z like the camera."""
        side = max(int(side), 1)
        rec = self._shadow_atlas
        if rec is None or rec[0].size != (side, side):
            if rec is not None:
                self._bind_default_framebuffer()
                rec[1].release()
                rec[0].release()
            tex = self.ctx.depth_texture((side, side))
            tex.repeat_x = tex.repeat_y = False
            fbo = self.ctx.framebuffer(depth_attachment=tex)
            rec = self._shadow_atlas = (tex, fbo)
            self.shadow_atlas_version += 1
            self.counters["render_targets"] += 1
        return rec

    def bind_shadow_atlas(self, unit_compare: int, unit_depth: int) -> None:
        """Bind the atlas (a 1-texel one before any map exists) to two units: comparison
        sampling (GEQUAL: with reversed-Z a point is lit when it is at least as near the light
        as the map; bilinear, i.e. 2 x 2 PCF per tap) and plain nearest depth reads."""
        from hdfx.gl import raw as GL

        tex = self.shadow_atlas(1)[0] if self._shadow_atlas is None else self._shadow_atlas[0]
        if self._shadow_samplers is None:
            cmp_s, raw_s = (int(x) for x in GL.glGenSamplers(2))
            for smp, filt in ((cmp_s, GL.GL_LINEAR), (raw_s, GL.GL_NEAREST)):
                GL.glSamplerParameteri(smp, GL.GL_TEXTURE_MIN_FILTER, filt)
                GL.glSamplerParameteri(smp, GL.GL_TEXTURE_MAG_FILTER, filt)
                GL.glSamplerParameteri(smp, GL.GL_TEXTURE_WRAP_S, GL.GL_CLAMP_TO_EDGE)
                GL.glSamplerParameteri(smp, GL.GL_TEXTURE_WRAP_T, GL.GL_CLAMP_TO_EDGE)
            GL.glSamplerParameteri(cmp_s, GL.GL_TEXTURE_COMPARE_MODE,
                                   GL.GL_COMPARE_REF_TO_TEXTURE)
            GL.glSamplerParameteri(cmp_s, GL.GL_TEXTURE_COMPARE_FUNC, GL.GL_GEQUAL)
            GL.glSamplerParameteri(raw_s, GL.GL_TEXTURE_COMPARE_MODE, GL.GL_NONE)
            self._shadow_samplers = (cmp_s, raw_s)
        for unit, smp in zip((unit_compare, unit_depth), self._shadow_samplers):
            tex.use(location=unit)
            GL.glBindSampler(unit, smp)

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

    def ltc_texture(self):
        """The LTC table (materials/ltc.py) as an RGBA32F 2D array, built once: layer 0 the
        matrices' parts (a, b, c, d), layer 1 the lobe energies (A, B), theta and the fit
        error."""
        if self._ltc is None:
            from hdfx.materials import ltc

            t = ltc.table()
            layers = np.stack([t[..., 0:4], t[..., 4:8]])
            tex = self.ctx.texture_array((t.shape[1], t.shape[0], 2), 4,
                                         np.ascontiguousarray(layers).tobytes(), dtype="f4")
            tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
            tex.repeat_x = tex.repeat_y = False
            self._ltc = tex
            self.counters["luts"] += 1
        return self._ltc

    def set_dome_environment(self, key: str, levels: list) -> bool:
        """Upload a textured dome's prefiltered lat-long mip chain (materials/environment.py:
        level k is mip k, rows bottom to top) as one RGBA32F texture with explicit mips,
        linear-mip-linear, repeat in u, clamp in v; once per content key (counted under
        ``textures``). Returns whether it uploaded."""
        if self._dome_env is not None and self._dome_env[0] == key:
            return False
        if self._dome_env is not None:
            self._dome_env[1].release()
            self._dome_env = None
        h, w = levels[0].shape[:2]
        tex = self.ctx.texture((w, h), 4, self._rgba(levels[0]), dtype="f4")
        tex.build_mipmaps(0, len(levels) - 1)
        for k, lv in enumerate(levels[1:], start=1):
            tex.write(self._rgba(lv), level=k)
        tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        tex.repeat_x, tex.repeat_y = True, False
        self._dome_env = (key, tex)
        self.counters["textures"] += 1
        return True

    @staticmethod
    def _rgba(rgb) -> bytes:
        rgb = np.asarray(rgb, np.float32)
        out = np.ones(rgb.shape[:2] + (4,), np.float32)
        out[..., :3] = rgb[..., :3]
        return out.tobytes()

    def dome_environment_texture(self):
        """The texture of the last :meth:`set_dome_environment` (bound to unit 1)."""
        if self._dome_env is None:
            raise RuntimeError("no dome environment was uploaded")
        return self._dome_env[1]

    @property
    def actual_samples(self) -> int | None:
        """The MSAA sample count of the current render targets (None before a render)."""
        t = next(iter(self._render_targets.values()), None)
        return None if t is None else t["actual_samples"]

    def _actual_samples(self, fbo, requested: int) -> int:
        """The sample count the driver really allocated (llvmpipe rounds 1-4 up to 4)."""
        if requested <= 1:
            return 1
        from hdfx.gl import raw as GL

        fbo.use()
        return int(GL.glGetIntegerv(GL.GL_SAMPLES))
