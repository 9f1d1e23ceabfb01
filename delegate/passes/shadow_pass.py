"""The shadow pass: renders the maps of the shadow plan (passes/shadow_maps.py) into their
rectangles of the one shared depth atlas, before the main pass, with the same instance
tables, each map culled against its light's frustum; then binds the atlas (units 12 and 13)
and the ShadowConstants block (uniform binding 2) for the main pass.

A map is re-rendered only when something it can see may have changed: the light itself (its
synced state or projection), its rectangle or the atlas, the layout of the drawn items, or an
instance whose world box - before or after it moved - touches the light's frustum. Static
lights over static casters are therefore rendered once for a whole frame range, and a moving
object re-renders only the maps whose frusta it crosses (and stops doing so once it has left
them); each render is counted under ``shadow_maps``.
"""
from __future__ import annotations

import time

import moderngl
import numpy as np
from hdfx.gl.resource_registry import ResourceRegistry, ShaderKey
from hdfx.index.draw_items import DrawItems
from hdfx.passes.shadow_maps import ShadowPlan, ShadowView

SHADOW_UNIT_COMPARE = 12     # shaders/shadows.glsl: sampler2DShadow u_shadow_atlas
SHADOW_UNIT_DEPTH = 13       # shaders/shadows.glsl: sampler2D u_shadow_depth
SHADOW_BLOCK_BINDING = 2     # shaders/shadows.glsl: uniform block ShadowConstants


class ShadowPass:
    def __init__(self, registry: ResourceRegistry) -> None:
        self.registry = registry
        self._seen: dict[str, tuple] = {}       # light -> what its map was rendered from
        self._block: bytes | None = None
        self._counted_plan = None
        self.last_rendered = 0
        self.last_ms: dict[str, float] = {}     # light -> ms of its render this frame

    def forget(self) -> None:
        """Treat every map as stale (untracked benchmark mode)."""
        self._seen.clear()
        self._block = None

    def execute(self, items: DrawItems, plan: ShadowPlan, light_versions: dict,
                casters: dict | None = None) -> int:
        """``casters[light]``: per draw item, whether it casts (shadow linking)."""
        casters = casters or {}
        reg = self.registry
        ctx = reg.ctx
        rendered = 0
        self.last_ms = {}
        fbo = None
        if plan.views:
            _tex, fbo = reg.shadow_atlas(plan.atlas_size)
        for sv in plan.views:
            cast = casters.get(sv.light)
            key = (items.layout_version, light_versions.get(sv.light), sv.rect,
                   reg.shadow_atlas_version,
                   sv.view.tobytes(), sv.projection.tobytes(),
                   None if cast is None else cast.tobytes())
            seen = self._seen.get(sv.light)
            if seen is not None and seen[0] == key:
                changed = items.changes_since(seen[1])
                if changed is not None and not any(items.frustum_visible(f, changed).any()
                                                   for f in _frusta(sv)):
                    self._seen[sv.light] = (key, items.data_version)
                    continue
            t0 = time.perf_counter()
            self._render(items, sv, fbo, cast)
            ctx.finish()
            self.last_ms[sv.light] = (time.perf_counter() - t0) * 1e3
            self._seen[sv.light] = (key, items.data_version)
            rendered += 1
        live = {sv.light for sv in plan.views}
        for light in list(self._seen):
            if light not in live:
                del self._seen[light]
        if plan.block != self._block:
            reg.uniform_buffer("shadows", plan.block)
            self._block = plan.block
        reg.uniform_buffers["shadows"].bind_to_uniform_block(SHADOW_BLOCK_BINDING)
        reg.bind_shadow_atlas(SHADOW_UNIT_COMPARE, SHADOW_UNIT_DEPTH)
        reg.counters["shadow_maps"] += rendered
        if plan is not self._counted_plan:           # a plan's fits are counted once
            reg.counters["shadow_refits"] += plan.refits
            self._counted_plan = plan
        self.last_rendered = rendered
        ctx.disable(moderngl.CULL_FACE)
        ctx.scissor = None
        return rendered

    def _render(self, items: DrawItems, sv: ShadowView, fbo, cast=None) -> None:
        x, y, w, h = sv.rect
        fbo.use()
        fbo.clear(depth=0.0, viewport=(x, y, w, h))      # reversed-Z, as the camera
        if sv.faces:
            r = sv.resolution
            for k, (view, proj) in enumerate(sv.faces):
                face = ShadowView(sv.light, sv.slot, view, proj, r)
                self._render_one(items, face, fbo, cast,
                                 (x + (k % 3) * r, y + (k // 3) * r, r, r))
            return
        self._render_one(items, sv, fbo, cast, (x, y, w, h))

    def _render_one(self, items: DrawItems, sv: ShadowView, fbo, cast, viewport) -> None:
        reg, ctx = self.registry, self.registry.ctx
        view_proj = sv.projection @ sv.view
        frame = np.zeros(64, np.float32)
        frame[0:16] = sv.view.T.ravel()
        frame[16:32] = sv.projection.T.ravel()
        frame[32:48] = view_proj.T.ravel()
        reg.uniform_buffer("frame", frame.tobytes()).bind_to_uniform_block(0)
        reg.instances.buffer.bind_to_storage_buffer(0)
        fbo.use()
        fbo.viewport = viewport
        ctx.scissor = viewport                 # nothing spills into a neighbour's rectangle
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = ">"
        ctx.disable(moderngl.BLEND)
        # Both faces cast: single-sided walls must not leak light.
        ctx.disable(moderngl.CULL_FACE)
        n_items = len(items)
        if n_items == 0:
            return
        visible = items.frustum_visible(_gl_view_proj(sv))
        opaque = np.array([not m.translucent for m in items.meshes], bool)
        if cast is not None:
            opaque &= cast
        visible &= opaque[items.instance_item]
        slots = np.flatnonzero(visible)
        if len(slots) == 0:
            return
        counts = np.bincount(items.instance_item[slots], minlength=n_items)
        cmds = np.zeros((n_items, 5), np.uint32)
        cmds[:, 0] = reg.item_index_count
        cmds[:, 1] = counts
        cmds[:, 2] = reg.item_first_index
        cmds[:, 3] = reg.item_base_vertex
        cmds[:, 4] = np.concatenate([[0], np.cumsum(counts)[:-1]])
        reg.upload_slots(slots)
        reg.upload_commands(cmds)
        rec = reg.program(ShaderKey("mesh.vert.glsl", "depth_only.frag.glsl"))
        reg.mesh_vao(rec).render_indirect(reg.command_buffer, mode=moderngl.TRIANGLES,
                                          count=n_items, first=0)


def _frusta(sv: ShadowView) -> list[np.ndarray]:
    if not sv.faces:
        return [_gl_view_proj(sv)]
    return [_gl_view_proj(ShadowView(sv.light, sv.slot, v, p, sv.resolution))
            for v, p in sv.faces]


def _gl_view_proj(sv: ShadowView) -> np.ndarray:
    """The light's frustum as a standard GL clip volume (z in [-1,1]) for culling."""
    p = sv.projection
    gl_proj = p.copy()
    if abs(p[3, 3] - 1.0) < 1e-12:          # orthographic (distant lights)
        a, b = p[2, 2], p[2, 3]              # 1/(f-n), f/(f-n)
        f = b / a
        n = f - 1.0 / a
        gl_proj[2, :] = (0.0, 0.0, -2.0 / (f - n), -(f + n) / (f - n))
    else:
        n, f = _near_far(p)
        gl_proj[2, :] = (0.0, 0.0, -(f + n) / (f - n), -2.0 * f * n / (f - n))
    return gl_proj @ sv.view


def _near_far(p: np.ndarray) -> tuple[float, float]:
    # Reversed-Z perspective: p[2,2] = n/(f-n), p[2,3] = n f/(f-n).
    a, b = p[2, 2], p[2, 3]
    f = b / a
    n = a * f / (1.0 + a)
    return n, f
