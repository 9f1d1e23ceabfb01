"""The shadow pass: one depth map per shadow-casting spot light, rendered before the main
pass with the same instance tables, culled against the light's frustum.

A map is re-rendered only when something it can see may have changed: the light itself (its
synced state or projection), the layout of the drawn items, or an instance whose world box -
before or after it moved - touches the light's frustum. Static lights over static casters are
therefore rendered once for a whole frame range, and a moving object re-renders only the maps
whose frusta it crosses (and stops doing so once it has left them); each render is counted
under ``shadow_maps``.
"""
from __future__ import annotations

import moderngl
import numpy as np

from hdfx.gl.resource_registry import ResourceRegistry, ShaderKey
from hdfx.index.draw_items import DrawItems
from hdfx.passes.lighting import ShadowView

SHADOW_UNIT0 = 12            # lights.glsl: layout(binding = 12) uniform sampler2DShadow ...


class ShadowPass:
    def __init__(self, registry: ResourceRegistry) -> None:
        self.registry = registry
        self._seen: dict[int, tuple] = {}       # slot -> what the map was rendered from
        self.last_rendered = 0

    def forget(self) -> None:
        """Treat every map as stale (untracked benchmark mode)."""
        self._seen.clear()

    def execute(self, items: DrawItems, shadows: list[ShadowView], light_versions: dict,
                max_slots: int, casters: dict | None = None) -> int:
        """``casters[light]``: per draw item, whether it casts (shadow linking)."""
        casters = casters or {}
        reg = self.registry
        ctx = reg.ctx
        rendered = 0
        for sv in shadows:
            cast = casters.get(sv.light)
            key = (items.layout_version, light_versions.get(sv.light), sv.resolution,
                   sv.view.tobytes(), sv.projection.tobytes(),
                   None if cast is None else cast.tobytes())
            tex, fbo = reg.shadow_map(sv.slot, sv.resolution, (3, 2) if sv.faces else (1, 1))
            seen = self._seen.get(sv.slot)
            if seen is not None and seen[0] == key:
                changed = items.changes_since(seen[1])
                frusta = [_gl_view_proj(sv)] if not sv.faces else [
                    _gl_view_proj(ShadowView(sv.light, sv.slot, v, p, sv.resolution))
                    for v, p in sv.faces]
                if changed is not None and not any(items.frustum_visible(f, changed).any()
                                                   for f in frusta):
                    self._seen[sv.slot] = (key, items.data_version)
                    continue
            self._render(items, sv, fbo, cast)
            self._seen[sv.slot] = (key, items.data_version)
            rendered += 1
        live = {sv.slot for sv in shadows}
        for slot in list(self._seen):
            if slot not in live:
                del self._seen[slot]
        # Bind every slot: a real map where there is one, the dummy elsewhere.
        for slot in range(max_slots):
            tex = reg.shadow_texture(slot) if slot in live else reg.dummy_shadow_map()
            tex.use(location=SHADOW_UNIT0 + slot)
        from OpenGL import GL

        for slot in range(max_slots):
            GL.glBindSampler(SHADOW_UNIT0 + slot, 0)
        reg.counters["shadow_maps"] += rendered
        self.last_rendered = rendered
        ctx.disable(moderngl.CULL_FACE)
        return rendered

    def _render(self, items: DrawItems, sv: ShadowView, fbo, cast=None) -> None:
        if sv.faces:
            fbo.use()
            fbo.viewport = (0, 0, 3 * sv.resolution, 2 * sv.resolution)
            fbo.clear(depth=0.0)
            for k, (view, proj) in enumerate(sv.faces):
                face = ShadowView(sv.light, sv.slot, view, proj, sv.resolution)
                vp = ((k % 3) * sv.resolution, (k // 3) * sv.resolution, sv.resolution,
                      sv.resolution)
                self._render_one(items, face, fbo, cast, viewport=vp, clear=False)
            fbo.viewport = (0, 0, 3 * sv.resolution, 2 * sv.resolution)
            return
        self._render_one(items, sv, fbo, cast)

    def _render_one(self, items: DrawItems, sv: ShadowView, fbo, cast=None, viewport=None,
                    clear: bool = True) -> None:
        reg, ctx = self.registry, self.registry.ctx
        view_proj = sv.projection @ sv.view
        frame = np.zeros(64, np.float32)
        frame[0:16] = sv.view.T.ravel()
        frame[16:32] = sv.projection.T.ravel()
        frame[32:48] = view_proj.T.ravel()
        reg.uniform_buffer("frame", frame.tobytes()).bind_to_uniform_block(0)
        reg.instances.buffer.bind_to_storage_buffer(0)
        fbo.use()
        if clear:
            fbo.clear(depth=0.0)             # reversed-Z, as the camera
        if viewport is not None:
            fbo.viewport = viewport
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
