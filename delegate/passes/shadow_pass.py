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

Static/dynamic split: when a map must change only because instances moved through it (its
light, rectangle and the layout unchanged), those instances join the map's dynamic set; the
map's static casters are rendered once into the same rectangle of a second, static atlas, and
each such frame copies that rectangle into the atlas and draws only the dynamic set over it
(counted under ``shadow_maps`` and ``shadow_maps_partial``). A new mover re-renders the static
rectangle once;
when most instances move, the map is redrawn whole.

Cut-outs: items whose material is of the "masked" opacity class (``opacityThreshold`` > 0)
are drawn with an alpha-tested variant of the depth program (``depth_only.frag.glsl`` with
``OPACITY_MASKED`` and the material's opacity source defines, its textures bound as in the
main pass), so the map holds the cut-out; every other caster keeps the plain depth-only
program and a scene without masked casters renders its maps exactly as before (one
multi-draw, the same program). With masked casters present a material edit re-renders the
maps (their key holds the registry's materials version).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import moderngl
import numpy as np
from hdfx.gl import raw as GL
from hdfx.gl.resource_registry import ResourceRegistry, ShaderKey
from hdfx.index.draw_items import DrawItems
from hdfx.passes.shadow_maps import ShadowPlan, ShadowView

SHADOW_UNIT_COMPARE = 12     # shaders/shadows.glsl: sampler2DShadow u_shadow_atlas
SHADOW_UNIT_DEPTH = 13       # shaders/shadows.glsl: sampler2D u_shadow_depth
SHADOW_BLOCK_BINDING = 2     # shaders/shadows.glsl: uniform block ShadowConstants
DEPTH_KEY = ShaderKey("mesh.vert.glsl", "depth_only.frag.glsl")
TEXTURE_UNIT0 = 4            # material.glsl: texture slot k on unit 4 + k


def masked_depth_key(features) -> ShaderKey | None:
    """The alpha-tested depth program of a material of the masked opacity class (its opacity
    inputs only), or None: the plain depth-only program (opaque, translucent, external)."""
    if features.opacity != "masked" or features.external is not None:
        return None
    defines = features.defines(inputs={"opacity"}) + [("OPACITY_MASKED", True)]
    return ShaderKey("mesh.vert.glsl", "depth_only.frag.glsl", tuple(sorted(defines)))


@dataclass
class _CasterPlan:
    """The draw order of the shadow casters: plain items first (one multi-draw), then one
    group per (masked program, bound textures)."""

    key: tuple                          # layout and materials versions it was built for
    order: np.ndarray                   # item indices in command order
    groups: list                        # (start, count, ShaderKey, textures), masked only
    casts: np.ndarray                   # per item: whether it casts at all


@dataclass
class _MapState:
    """What one light's map in the atlas was rendered from."""

    key: tuple                          # light, projection, rectangle, atlas, layout, casters
    version: int                        # items.data_version the map reflects
    dynamic: np.ndarray                 # per instance slot: seen moving into this map
    snapshot_valid: bool = False        # its rectangle of the static atlas holds its static
                                        # casters alone


class ShadowPass:
    #: Above this fraction of the instances moving through a map, it is simply redrawn whole.
    DYNAMIC_FRACTION = 0.5

    def __init__(self, registry: ResourceRegistry) -> None:
        self.registry = registry
        self._maps: dict[str, _MapState] = {}
        # The static casters of maps with movers, each at its own rectangle (the same as in
        # the atlas: a viewport offset changes the rasteriser's rounding, so a snapshot
        # rendered elsewhere would not copy back bit for bit).
        self._static: tuple | None = None
        self._block: bytes | None = None
        self._counted_plan = None
        self.last_rendered = 0
        self.last_partial = 0
        self.last_ms: dict[str, float] = {}     # light -> ms of its render this frame
        self._casters: _CasterPlan | None = None
        self.programs_used: set[ShaderKey] = set()

    def forget(self) -> None:
        """Treat every map as stale (untracked benchmark mode)."""
        self._maps.clear()
        self._release_static()
        self._block = None

    def execute(self, items: DrawItems, plan: ShadowPlan, light_versions: dict,
                casters: dict | None = None) -> int:
        """``casters[light]``: per draw item, whether it casts (shadow linking)."""
        casters = casters or {}
        reg = self.registry
        ctx = reg.ctx
        rendered = partial = 0
        self.last_ms = {}
        fbo = None
        if plan.views:
            _tex, fbo = reg.shadow_atlas(plan.atlas_size)
            self._plan_casters(items)
        masked = self._casters is not None and bool(self._casters.groups)
        for sv in plan.views:
            cast = casters.get(sv.light)
            key = (items.layout_version, light_versions.get(sv.light), sv.rect,
                   reg.shadow_atlas_version,
                   sv.view.tobytes(), sv.projection.tobytes(),
                   None if cast is None else cast.tobytes(),
                   reg.materials_version if masked else None)
            mid = (sv.light, sv.slot)          # a distant light's cascades share its path
            state = self._maps.get(mid)
            t0 = time.perf_counter()
            if state is not None and state.key == key:
                got = items.changed_slots_since(state.version)
                if got is not None:
                    boxes, slots = got
                    touch = np.zeros(len(slots), bool)
                    for f in _frusta(sv):
                        touch |= items.frustum_visible(f, boxes)
                    state.version = items.data_version
                    if not touch.any():
                        continue
                    if self._update_dynamic(items, sv, fbo, cast, state, slots[touch]):
                        GL.glFinish()     # gl/raw.py: without the GIL
                        self.last_ms[sv.light] = self.last_ms.get(sv.light, 0.0) + (
                            time.perf_counter() - t0) * 1e3
                        rendered += 1
                        partial += 1
                        continue
            # The whole map: the light, its rectangle or the layout changed (or the moving
            # instances are most of the scene).
            self._render(items, sv, fbo, cast, (sv.rect[0], sv.rect[1]))
            GL.glFinish()
            self.last_ms[sv.light] = self.last_ms.get(sv.light, 0.0) + (
                time.perf_counter() - t0) * 1e3
            if state is None or state.key != key:
                state = _MapState(key, items.data_version, np.zeros(items.instance_count, bool))
                self._maps[mid] = state
            state.version = items.data_version
            state.snapshot_valid = False
            rendered += 1
        live = {(sv.light, sv.slot) for sv in plan.views}
        for mid in list(self._maps):
            if mid not in live:
                del self._maps[mid]
        if plan.block != self._block:
            reg.uniform_buffer("shadows", plan.block)
            self._block = plan.block
        reg.uniform_buffers["shadows"].bind_to_uniform_block(SHADOW_BLOCK_BINDING)
        reg.bind_shadow_atlas(SHADOW_UNIT_COMPARE, SHADOW_UNIT_DEPTH)
        reg.counters["shadow_maps"] += rendered
        reg.counters["shadow_maps_partial"] += partial
        if plan is not self._counted_plan:           # a plan's fits are counted once
            reg.counters["shadow_refits"] += plan.refits
            self._counted_plan = plan
        self.last_rendered = rendered
        self.last_partial = partial
        ctx.disable(moderngl.CULL_FACE)
        ctx.scissor = None
        return rendered

    def _plan_casters(self, items: DrawItems) -> None:
        """Which items cast through an alpha-tested program, grouped by (program, textures);
        rebuilt only when the layout or a material changes."""
        reg = self.registry
        key = (items.layout_version, reg.materials_version)
        if self._casters is not None and self._casters.key == key:
            return
        n = len(items)
        groups: dict = {}
        plain = []
        # Meshes drawn translucent (display opacity below 1, or opacity from a primvar) do
        # not cast - unless their material is masked: then its cut-out casts.
        casts = np.array([not m.translucent for m in items.meshes], bool)
        for i in range(n):
            layout = items.meshes[i].primvar_needs.streams
            mat, disp = items.item_material[i], items.meshes[i].translucent
            pkey = masked_depth_key(reg.features(mat, disp, layout))
            if pkey is None:
                plain.append(i)
                continue
            casts[i] = True
            tex = reg.textures_of(mat, disp, layout)
            k = (pkey, tuple((id(t), sm) for t, sm in tex))
            groups.setdefault(k, (pkey, tex, []))[2].append(i)
        order = list(plain)
        out = []
        for pkey, tex, members in groups.values():
            out.append((len(order), len(members), pkey, tex))
            order += members
        self._casters = _CasterPlan(key, np.asarray(order, np.int64), out, casts)

    def _update_dynamic(self, items: DrawItems, sv: ShadowView, fbo, cast,
                        state: _MapState, movers: np.ndarray) -> bool:
        """Static/dynamic split of a map whose light did not change but instances moved
        through it: the movers join the map's dynamic set; the static casters are rendered
        once into the map's rectangle of the static atlas (again only when a new mover
        joins), copied into the atlas, and the dynamic ones drawn over them. False: redraw the whole map instead."""
        new = ~state.dynamic[movers]
        state.dynamic[movers] = True
        if state.dynamic.sum() > self.DYNAMIC_FRACTION * max(len(state.dynamic), 1):
            state.snapshot_valid = False
            return False
        x, y, w, h = sv.rect
        static = self._static_atlas(fbo.size)
        if new.any() or not state.snapshot_valid:
            self._render(items, sv, static, cast, (x, y), select=~state.dynamic)
            state.snapshot_valid = True
        _blit_depth(self.registry.ctx, static, fbo, (x, y, w, h))
        self._render(items, sv, fbo, cast, (x, y), select=state.dynamic, clear=False)
        return True

    def _static_atlas(self, size: tuple[int, int]):
        """The framebuffer of the static-caster atlas, the shadow atlas's size."""
        ctx = self.registry.ctx
        if self._static is None or self._static[0].size != tuple(size):
            self._release_static()
            tex = ctx.depth_texture(tuple(size))
            self._static = (tex, ctx.framebuffer(depth_attachment=tex))
            self.registry.counters["render_targets"] += 1
            for state in self._maps.values():
                state.snapshot_valid = False
        return self._static[1]

    def _release_static(self) -> None:
        if self._static is not None:
            self.registry._bind_default_framebuffer()
            self._static[1].release()
            self._static[0].release()
            self._static = None

    def _render(self, items: DrawItems, sv: ShadowView, fbo, cast, origin: tuple[int, int],
                select: np.ndarray | None = None, clear: bool = True) -> None:
        """The map of ``sv`` into ``fbo`` with its lower left corner at ``origin``: the
        casting instances (those in ``select`` only, when given)."""
        x, y = origin
        w, h = sv.rect[2], sv.rect[3]
        fbo.use()
        if clear:
            fbo.clear(depth=0.0, viewport=(x, y, w, h))      # reversed-Z, as the camera
        if sv.faces:
            r = sv.resolution
            for k, (view, proj) in enumerate(sv.faces):
                face = ShadowView(sv.light, sv.slot, view, proj, r)
                self._render_one(items, face, fbo, cast,
                                 (x + (k % 3) * r, y + (k // 3) * r, r, r), select)
            return
        self._render_one(items, sv, fbo, cast, (x, y, w, h), select)

    def _render_one(self, items: DrawItems, sv: ShadowView, fbo, cast, viewport,
                    select: np.ndarray | None = None) -> None:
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
        if select is not None:
            visible &= select
        opaque = self._casters.casts.copy()
        if cast is not None:
            opaque &= cast
        visible &= opaque[items.instance_item]
        slots = np.flatnonzero(visible)
        if len(slots) == 0:
            return
        plan = self._casters
        if plan is None or not plan.groups:
            # Opaque casters only: every item in one multi-draw of the depth-only program.
            counts = np.bincount(items.instance_item[slots], minlength=n_items)
            cmds = np.zeros((n_items, 5), np.uint32)
            cmds[:, 0] = reg.item_index_count
            cmds[:, 1] = counts
            cmds[:, 2] = reg.item_first_index
            cmds[:, 3] = reg.item_base_vertex
            cmds[:, 4] = np.concatenate([[0], np.cumsum(counts)[:-1]])
            reg.upload_slots(slots)
            reg.upload_commands(cmds)
            rec = reg.program(DEPTH_KEY)
            self.programs_used.add(DEPTH_KEY)
            reg.mesh_vao(rec).render_indirect(reg.command_buffer, mode=moderngl.TRIANGLES,
                                              count=n_items, first=0)
            return
        # Masked casters: the commands in the plan's order (plain items, then each group).
        o = plan.order
        rank = np.empty(n_items, np.int64)
        rank[o] = np.arange(n_items)
        slots = slots[np.argsort(rank[items.instance_item[slots]], kind="stable")]
        counts = np.bincount(items.instance_item[slots], minlength=n_items)[o]
        cmds = np.zeros((n_items, 5), np.uint32)
        cmds[:, 0] = reg.item_index_count[o]
        cmds[:, 1] = counts
        cmds[:, 2] = reg.item_first_index[o]
        cmds[:, 3] = reg.item_base_vertex[o]
        cmds[:, 4] = np.concatenate([[0], np.cumsum(counts)[:-1]])
        reg.upload_slots(slots)
        reg.upload_commands(cmds)
        n_plain = plan.groups[0][0]
        if n_plain and counts[:n_plain].any():
            rec = reg.program(DEPTH_KEY)
            self.programs_used.add(DEPTH_KEY)
            reg.mesh_vao(rec).render_indirect(reg.command_buffer, mode=moderngl.TRIANGLES,
                                              count=n_plain, first=0)
        if any(counts[start:start + count].any() for start, count, _k, _t in plan.groups):
            reg.material_buffer.bind_to_storage_buffer(1)
        for start, count, pkey, textures in plan.groups:
            if not counts[start:start + count].any():
                continue
            rec = reg.program(pkey)
            self.programs_used.add(pkey)
            self._bind_textures(textures)
            reg.mesh_vao(rec).render_indirect(reg.command_buffer, mode=moderngl.TRIANGLES,
                                              count=count, first=start)
            reg.counters["shadow_masked_draws"] += 1

    @staticmethod
    def _bind_textures(textures: tuple) -> None:
        from hdfx.gl import raw as GL

        for i, (tex, smp) in enumerate(textures):
            tex.use(location=TEXTURE_UNIT0 + i)
            GL.glBindSampler(TEXTURE_UNIT0 + i, smp)


def _blit_depth(ctx, src, dst, rect) -> None:
    """Copy a depth rectangle between framebuffers of the same depth format and size."""
    from hdfx.gl import raw as GL

    dst.use()
    ctx.scissor = None          # the scissor test clips blits too: the whole destination
    x, y, w, h = rect
    GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, src.glo)
    GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, dst.glo)
    GL.glBlitFramebuffer(x, y, x + w, y + h, x, y, x + w, y + h,
                         GL.GL_DEPTH_BUFFER_BIT, GL.GL_NEAREST)
    dst.use()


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
