"""The main pass: every opaque draw item in a few indirect multi-draws, then the translucent
ones: sorted back to front per instance (``transparency = "sorted"``, the default), or in any
order into weighted blended OIT targets (``"oit"``, McGuire & Bavoil 2013) that the resolve
pass composites over the opaque result, per MSAA sample.

Each draw item's material maps to one single-pass effect (``hdfx.materials.effect``): the
program key holds the material's feature set and the scene's light configuration, so one
program evaluates every light. Items are grouped by (program, bound textures, face culling,
winding); materials that share a program and differ only in constants share a group, since
their values come from the material storage buffer by slot.

Per frame only vectorised work happens: frustum-cull all instance boxes, compact visible slots
per item, write one 5-integer indirect command per item. Grouping is recomputed only when the
layout, a material or the light configuration changes.

With ``shading_path = "deferred"`` (passes/deferred.py) the opaque and cut-out standard
materials draw into a G-buffer instead and one lighting pass shades each pixel once; the
other items (external effects, translucent ones, ``--shading unlit``) are drawn forward after
it, as here.
"""
from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from hdfx.gl.resource_registry import ResourceRegistry, ShaderKey
from hdfx.index.draw_items import DrawItems
from hdfx.index.prims import CameraState
from hdfx.materials.effect import LightConfig, effect_defines
from hdfx.passes.deferred import (GBUFFER_FRAG, DeferredLighting, deferrable,
                                  gbuffer_program_key, gbuffer_targets)

SURFACE_VERT = "mesh.vert.glsl"
SURFACE_FRAG = "preview_surface.frag.glsl"
TEXTURE_UNIT0 = 4          # material.glsl: texture slot k on unit 4 + k (u_tex<k>)


EXTERNAL_FRAG = "external_surface.frag.glsl"
OIT_FRAG = "oit_surface.frag.glsl"
TRANSPARENCY_MODES = ("sorted", "oit")


def surface_program_key(features, lights: LightConfig, aovs: tuple[str, ...],
                        translucent_pass: bool, unlit: bool, msaa: bool = False) -> ShaderKey:
    """The program of one material in one pass: the emulated standard material, or the host
    of an external effect file (its path and content hash in the key)."""
    defines = effect_defines(features, lights, aovs, translucent_pass, unlit, msaa)
    if features.external is not None and not unlit:
        path, digest = features.external
        return ShaderKey(SURFACE_VERT, EXTERNAL_FRAG, defines,
                         (("hdfx_user_effect.glsl", path, digest),))
    return ShaderKey(SURFACE_VERT, SURFACE_FRAG, defines)


def oit_program_key(features, lights: LightConfig, unlit: bool) -> ShaderKey:
    """A translucent material in the OIT pass: the same effect wrapped by
    ``oit_surface.frag.glsl``, colour only (data AOVs keep the opaque surface behind)."""
    defines = effect_defines(features, lights, ("color",), True, unlit, False)
    return ShaderKey(SURFACE_VERT, OIT_FRAG, tuple(sorted(defines + (("OIT_PASS", True),))))


@dataclass
class DrawStats:
    items: int = 0
    instances_visible: int = 0
    draw_calls: int = 0


@dataclass
class Group:
    start: int                 # first command of the group in its section
    count: int
    key: ShaderKey
    textures: tuple
    cull: bool
    mirrored: bool


class MainPass:
    def __init__(self, registry: ResourceRegistry) -> None:
        self.registry = registry
        self._plan_key = None
        self._opaque_order = np.zeros(0, np.int64)
        self._translucent = np.zeros(0, np.int64)
        self._opaque_groups: list[Group] = []
        self._translucent_groups: list[Group] = []     # OIT: grouped like the opaque ones
        self._item_keys: list[ShaderKey] = []
        self._item_textures: list[tuple] = []
        self.programs_used: set[ShaderKey] = set()
        # A depth pre-pass measured slower on llvmpipe for the sample shot (146.6 vs 135.0 ms
        # draw at 4x MSAA, medians of 5): off by default, a knob for the accuracy bench.
        self.depth_prepass = False
        self.transparency = "sorted"      # RenderSettings.transparency: "sorted" | "oit"
        self.shading_path = "forward"     # RenderSettings.shading_path: "deferred" | "forward"
        self.deferred = DeferredLighting(registry)
        self._deferred_clearcoat = False

    def _plan(self, items: DrawItems, lights: LightConfig, aovs: tuple[str, ...],
              materials_version: int, unlit: bool, msaa: bool) -> None:
        key = (items.layout_version, lights, aovs, materials_version, unlit, msaa,
               self.transparency, self.shading_path)
        if key == self._plan_key:
            return
        reg = self.registry
        n = len(items)
        # The mesh's primvar streams are part of a material's features (which stream each
        # primvar reader reads): see hdfx.materials.effect.primvar_needs.
        layouts = [items.meshes[i].primvar_needs.streams for i in range(n)]
        feats = [reg.features(items.item_material[i], items.meshes[i].translucent, layouts[i])
                 for i in range(n)]
        translucent = np.array([f.opacity == "translucent" for f in feats], bool)
        self._item_keys = [surface_program_key(f, lights, aovs, bool(t), unlit, msaa)
                           for f, t in zip(feats, translucent)]
        self._deferred_clearcoat = False
        if self.shading_path == "deferred" and not unlit:
            for i, f in enumerate(feats):
                if not translucent[i] and deferrable(f):
                    self._item_keys[i] = gbuffer_program_key(f, lights, aovs, msaa)
                    self._deferred_clearcoat |= f.clearcoat
        self._item_textures = [reg.textures_of(items.item_material[i],
                                               items.meshes[i].translucent, layouts[i])
                               for i in range(n)]
        cull = np.array([not m.double_sided for m in items.meshes], bool)
        order, self._opaque_groups = self._group(np.flatnonzero(~translucent), cull,
                                                 items.item_mirrored)
        self._opaque_order = np.asarray(order, np.int64)
        self._translucent = np.flatnonzero(translucent)
        self._translucent_groups = []
        if self.transparency == "oit" and len(self._translucent):
            # Order does not matter: one multi-draw per (program, textures); the translucent
            # pass draws both faces (the shader discards single-sided back faces).
            for i in self._translucent:
                self._item_keys[i] = oit_program_key(feats[i], lights, unlit)
            t_order, self._translucent_groups = self._group(
                self._translucent, np.zeros(n, bool), np.zeros(n, bool))
            self._translucent = np.asarray(t_order, np.int64)
        self._plan_key = key

    def _group(self, members: np.ndarray, cull: np.ndarray, mirrored: np.ndarray
               ) -> tuple[list[int], list[Group]]:
        """Items grouped by (program, bound textures, culling, winding): the order and the
        groups (start, count) within it."""
        sort_keys: dict = {}
        for i in members:
            k = (self._item_keys[i], tuple((id(t), sm) for t, sm in self._item_textures[i]),
                 bool(cull[i]), bool(mirrored[i]))
            sort_keys.setdefault(k, []).append(int(i))
        order, groups = [], []
        for (pkey, _tex, c, mir), group in sort_keys.items():
            groups.append(Group(len(order), len(group), pkey, self._item_textures[group[0]],
                                c, mir))
            order += group
        return order, groups

    def execute(self, items: DrawItems, camera: CameraState, targets: dict,
                aovs: tuple[str, ...], reversed_z: bool, lights: LightConfig,
                light_block: bytes, materials_version: int, unlit: bool = False,
                background: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
                light_textures: dict | None = None, dome_occlusion=None,
                late_textures=None) -> DrawStats:
        """``light_textures``: texture unit -> texture of the lights' files (the IES table
        at unit 0, the rect-light texture array at unit 2), bound for every program.
        ``late_textures``: a callable returning more of them (the dome grid, whose trace runs
        on a worker thread meanwhile), called after the G-buffer draws, before the first
        program that lights.
        ``dome_occlusion`` (passes/ao_pass.DomeOcclusionPass, with
        ``lights.dome_occlusion``): run on this frame's draw lists before the opaque draws,
        its visibility texture bound at unit 14."""
        reg = self.registry
        ctx = reg.ctx
        stats = DrawStats(items=len(items))
        self._plan(items, lights, aovs, materials_version, unlit, targets["samples"] > 1)
        proj = camera.reversed_z_projection() if reversed_z else camera.projection
        view_proj = proj @ camera.view
        cam_to_world = np.linalg.inv(camera.view)
        frame = np.zeros(64, np.float32)
        frame[0:16] = camera.view.T.ravel()
        frame[16:32] = proj.T.ravel()
        frame[32:48] = view_proj.T.ravel()
        frame[48:51] = cam_to_world[:3, 3]
        frame[52] = camera.exposure_scale
        frame[53] = 1.0 if camera.orthographic else 0.0
        frame[56:59] = -cam_to_world[:3, 2]
        reg.uniform_buffer("frame", frame.tobytes()).bind_to_uniform_block(0)
        reg.uniform_buffer("lights", light_block).bind_to_uniform_block(1)
        if lights.dome:
            from hdfx.gl import raw as GL

            reg.dfg_texture().use(location=3)
            GL.glBindSampler(3, 0)
            if lights.dome_texture:
                reg.dome_environment_texture().use(location=1)
                GL.glBindSampler(1, 0)
        if light_textures:
            from hdfx.gl import raw as GL

            for unit, tex in light_textures.items():
                tex.use(location=unit)
                GL.glBindSampler(unit, 0)
        reg.instances.buffer.bind_to_storage_buffer(0)
        reg.material_buffer.bind_to_storage_buffer(1)
        reg.effect_param_buffer.bind_to_storage_buffer(2)

        fbo = targets["fbo"]
        fbo.use()
        fbo.depth_mask = True
        fbo.clear(*background, depth=0.0 if reversed_z else 1.0)
        if "primId" in targets["names"]:
            from hdfx.gl import raw as GL

            GL.glClearBufferuiv(GL.GL_COLOR, targets["names"].index("primId"), (0, 0, 0, 0))
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = ">" if reversed_z else "<"
        ctx.disable(moderngl.BLEND)
        n_items = len(items)
        if n_items == 0:
            return stats

        # Cull every instance box against the standard GL clip volume.
        visible = items.frustum_visible(camera.projection @ camera.view)
        item_of = items.instance_item
        order = np.concatenate([self._opaque_order, self._translucent])
        rank = np.empty(n_items, np.int64)
        rank[order] = np.arange(n_items)
        vis_slots = np.flatnonzero(visible)
        vis_slots = vis_slots[np.argsort(rank[item_of[vis_slots]], kind="stable")]
        counts = np.bincount(item_of[vis_slots], minlength=n_items)
        stats.instances_visible = int(len(vis_slots))

        o = self._opaque_order
        n_opaque = len(o)
        opaque_count = counts[o]
        cmds = np.zeros((n_opaque, 5), np.uint32)
        if n_opaque:
            cmds[:, 0] = reg.item_index_count[o]
            cmds[:, 1] = opaque_count
            cmds[:, 2] = reg.item_first_index[o]
            cmds[:, 3] = reg.item_base_vertex[o]
            cmds[:, 4] = np.concatenate([[0], np.cumsum(opaque_count)[:-1]])
        n_opaque_inst = int(opaque_count.sum())
        t_slots = vis_slots[n_opaque_inst:]
        targets["oit_active"] = False
        oit = self.transparency == "oit" and len(t_slots) > 0
        if oit:
            # OIT: one command per translucent item, grouped like the opaque ones.
            tr = self._translucent
            t_count = counts[tr]
            tcmds = np.zeros((len(tr), 5), np.uint32)
            tcmds[:, 0] = reg.item_index_count[tr]
            tcmds[:, 1] = t_count
            tcmds[:, 2] = reg.item_first_index[tr]
            tcmds[:, 3] = reg.item_base_vertex[tr]
            tcmds[:, 4] = n_opaque_inst + np.concatenate([[0], np.cumsum(t_count)[:-1]])
            cmds = np.concatenate([cmds, tcmds])
            slots_all = vis_slots
            t_item = np.zeros(0, np.int64)
        elif len(t_slots):
            # Translucent instances: one command each, farthest first.
            centre = 0.5 * (items.aabbs[t_slots, 0] + items.aabbs[t_slots, 1])
            d = centre - cam_to_world[:3, 3]
            t_slots = t_slots[np.argsort(-np.einsum("ij,ij->i", d, d), kind="stable")]
            t_item = item_of[t_slots]
            tcmds = np.zeros((len(t_slots), 5), np.uint32)
            tcmds[:, 0] = reg.item_index_count[t_item]
            tcmds[:, 1] = 1
            tcmds[:, 2] = reg.item_first_index[t_item]
            tcmds[:, 3] = reg.item_base_vertex[t_item]
            tcmds[:, 4] = n_opaque_inst + np.arange(len(t_slots))
            slots_all = np.concatenate([vis_slots[:n_opaque_inst], t_slots])
            cmds = np.concatenate([cmds, tcmds])
        else:
            t_item = np.zeros(0, np.int64)
            slots_all = vis_slots
        reg.upload_slots(slots_all)
        reg.upload_commands(cmds)
        if dome_occlusion is not None and lights.dome_occlusion:
            self._dome_occlusion(dome_occlusion, camera, targets, reversed_z, opaque_count)

        if self.depth_prepass and self._opaque_groups:
            self._prepass(fbo, opaque_count)
            ctx.depth_func = ">=" if reversed_z else "<="
        live = [g for g in self._opaque_groups if opaque_count[g.start:g.start + g.count].any()]
        gbuffer = [g for g in live if g.key.fragment == GBUFFER_FRAG]
        if gbuffer:
            # The deferred path: the G-buffer under the frame's MSAA, then one lighting pass.
            gbuffer_targets(reg, targets)["fbo"].use()
            self._draw_opaque(gbuffer, stats)
            ctx.front_face = "ccw"
        if late_textures is not None:
            self._bind_units(late_textures())
        if gbuffer:
            key = self.deferred.execute(targets, lights, reversed_z, self._deferred_clearcoat,
                                        self._draw_once, light_block,
                                        (camera.view.tobytes(), proj.tobytes(),
                                         items.layout_version, items.data_version,
                                         reg.geometry_uploads, materials_version))
            self.programs_used.add(key)      # a full-screen pass: not a draw call of items
        self._draw_opaque([g for g in live if g.key.fragment != GBUFFER_FRAG], stats)
        ctx.front_face = "ccw"
        if oit:
            self._draw_oit(targets, t_count, n_opaque, stats)
        elif len(t_slots):
            ctx.disable(moderngl.CULL_FACE)
            ctx.enable(moderngl.BLEND)
            ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
            fbo.depth_mask = False
            # Runs of consecutive commands sharing a program and textures: one call each,
            # the back-to-front order kept.
            start = 0
            for i in range(1, len(t_item) + 1):
                if i < len(t_item) and self._item_keys[t_item[i]] == self._item_keys[
                        t_item[start]] and self._item_textures[t_item[i]] == \
                        self._item_textures[t_item[start]]:
                    continue
                it = t_item[start]
                rec = reg.program(self._item_keys[it])
                self.programs_used.add(self._item_keys[it])
                self._bind_textures(self._item_textures[it])
                self._draw(rec, i - start, n_opaque + start)
                stats.draw_calls += 1
                start = i
            fbo.depth_mask = True
            ctx.disable(moderngl.BLEND)
        ctx.disable(moderngl.CULL_FACE)
        return stats

    def _draw_opaque(self, groups: list[Group], stats: DrawStats) -> None:
        reg = self.registry
        for g in groups:
            rec = reg.program(g.key)
            self.programs_used.add(g.key)
            self._bind_textures(g.textures)
            self._face_state(g)
            # The G-buffer program writes its coverage as gl_SampleMask (gbuffer.frag.glsl).
            a2c = ("ALPHA_TO_COVERAGE", True) in g.key.defines and \
                g.key.fragment != GBUFFER_FRAG
            if a2c:
                self._alpha_to_coverage(True)
            self._draw(rec, g.count, g.start)
            if a2c:
                self._alpha_to_coverage(False)
            stats.draw_calls += 1

    def _draw_oit(self, targets: dict, t_count: np.ndarray, first: int,
                  stats: DrawStats) -> None:
        """The translucent groups into the OIT accumulation targets (registry.oit_targets),
        depth-tested against the opaque depth, not writing it; the resolve pass composites."""
        from hdfx.gl import raw as GL

        reg = self.registry
        ctx = reg.ctx
        oit = reg.oit_targets(targets)
        fbo = oit["fbo"]
        fbo.use()
        GL.glClearBufferfv(GL.GL_COLOR, 0, (0.0, 0.0, 0.0, 0.0))
        GL.glClearBufferfv(GL.GL_COLOR, 1, (0.0, 0.0, 0.0, 1.0))
        fbo.depth_mask = False
        ctx.disable(moderngl.CULL_FACE)
        ctx.enable(moderngl.BLEND)
        GL.glBlendFunci(0, GL.GL_ONE, GL.GL_ONE)
        GL.glBlendFuncSeparatei(1, GL.GL_ONE, GL.GL_ONE, GL.GL_ZERO, GL.GL_ONE_MINUS_SRC_ALPHA)
        for g in self._translucent_groups:
            if not t_count[g.start:g.start + g.count].any():
                continue
            rec = reg.program(g.key)
            self.programs_used.add(g.key)
            self._bind_textures(g.textures)
            self._draw(rec, g.count, first + g.start)
            stats.draw_calls += 1
        fbo.depth_mask = True
        ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA    # every draw buffer
        ctx.disable(moderngl.BLEND)
        targets["fbo"].use()
        targets["oit_active"] = True

    @staticmethod
    def _alpha_to_coverage(on: bool) -> None:
        from hdfx.gl import raw as GL

        for cap in (GL.GL_SAMPLE_ALPHA_TO_COVERAGE, GL.GL_SAMPLE_ALPHA_TO_ONE):
            (GL.glEnable if on else GL.glDisable)(cap)

    def _face_state(self, g: Group) -> None:
        ctx = self.registry.ctx
        if g.cull:
            ctx.enable(moderngl.CULL_FACE)
            ctx.cull_face = "back"
        else:
            ctx.disable(moderngl.CULL_FACE)
        ctx.front_face = "cw" if g.mirrored else "ccw"

    def _prepass(self, fbo, opaque_count: np.ndarray) -> None:
        """Depth of every opaque, unmasked group, colour writes off."""
        reg = self.registry
        fbo.color_mask = (False, False, False, False)
        rec = reg.program(ShaderKey(SURFACE_VERT, "depth_only.frag.glsl"))
        for g in self._opaque_groups:
            if ("OPACITY_MASKED", True) in g.key.defines:
                continue
            if not opaque_count[g.start:g.start + g.count].any():
                continue
            self._face_state(g)
            self._draw(rec, g.count, g.start)
        fbo.color_mask = (True, True, True, True)

    def _dome_occlusion(self, ao_pass, camera: CameraState, targets: dict, reversed_z: bool,
                        opaque_count: np.ndarray) -> None:
        """The dome-occlusion pass on this frame's opaque, unmasked groups (their commands are
        uploaded), then the main framebuffer and its state back, the visibility at unit 14."""
        from hdfx.passes.ao_pass import AO_UNIT
        from hdfx.gl import raw as GL

        def draw(rec) -> None:
            for g in self._opaque_groups:
                if ("OPACITY_MASKED", True) in g.key.defines:
                    continue
                if not opaque_count[g.start:g.start + g.count].any():
                    continue
                self._face_state(g)
                self._draw(rec, g.count, g.start)

        w, h = targets["ms"]["color"].size      # the main targets' (supersampled) size
        tex = ao_pass.execute(camera, w, h, reversed_z, draw)
        tex.use(location=AO_UNIT)
        GL.glBindSampler(AO_UNIT, 0)
        ctx = self.registry.ctx
        targets["fbo"].use()
        targets["fbo"].depth_mask = True
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = ">" if reversed_z else "<"
        ctx.disable(moderngl.BLEND)

    def _draw(self, rec, count: int, first: int) -> None:
        """One indirect multi-draw."""
        reg = self.registry
        vao = reg.mesh_vao(rec)
        self._draw_once(rec, lambda: vao.render_indirect(
            reg.command_buffer, mode=moderngl.TRIANGLES, count=count, first=first))

    def _draw_once(self, rec, draw) -> None:
        """Run ``draw`` with ``rec``'s program. A program's first draw is timed on its own:
        on llvmpipe (and many drivers) that is when the real compile happens."""
        if rec.first_draw_ms is None:
            import time

            from hdfx.gl import raw as GL

            GL.glFinish()       # ctypes: without the GIL, so the dome grid's trace runs
            t0 = time.perf_counter()
            draw()
            GL.glFinish()
            rec.first_draw_ms = (time.perf_counter() - t0) * 1e3
        else:
            draw()

    @staticmethod
    def _bind_units(textures: dict) -> None:
        from hdfx.gl import raw as GL

        for unit, tex in textures.items():
            tex.use(location=unit)
            GL.glBindSampler(unit, 0)

    def _bind_textures(self, textures: tuple) -> None:
        from hdfx.gl import raw as GL

        for i, (tex, smp) in enumerate(textures):
            tex.use(location=TEXTURE_UNIT0 + i)
            GL.glBindSampler(TEXTURE_UNIT0 + i, smp)
