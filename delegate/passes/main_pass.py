"""The main pass: every opaque draw item in a few indirect multi-draws, then the translucent
ones sorted back to front in one more.

Per frame it does only vectorised work: frustum-cull all instance boxes, compact the visible
slots per draw item, and write one 5-integer indirect command per item. Draw items are
grouped by fixed-function state (face culling on/off, front-face winding), so the number of
GL draw calls is the number of groups, not of prims.
"""
from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from hdfx.gl.resource_registry import ResourceRegistry, ShaderKey
from hdfx.index.draw_items import DrawItems
from hdfx.index.prims import CameraState

AOV_LOCATIONS = {"depth": 1, "normal": 2, "primId": 3}


def surface_key(aovs: tuple[str, ...], translucent: bool) -> ShaderKey:
    defines = []
    names = ["color"] + [a for a in ("depth", "normal", "primId") if a in aovs]
    for i, name in enumerate(names[1:], start=1):
        defines.append((f"AOV_{name.upper()}", i))
    if translucent:
        defines.append(("TRANSLUCENT_PASS", True))
    return ShaderKey("mesh.vert.glsl", "fallback_surface.frag.glsl", tuple(sorted(defines)))


@dataclass
class DrawStats:
    items: int = 0
    instances_visible: int = 0
    draw_calls: int = 0


class MainPass:
    def __init__(self, registry: ResourceRegistry) -> None:
        self.registry = registry
        self._order_key = None
        self._opaque_order = np.zeros(0, np.int64)
        self._groups: list[tuple[int, int, bool, bool]] = []   # (start, count, cull, mirrored)
        self._translucent = np.zeros(0, np.int64)

    def _group(self, items: DrawItems) -> None:
        key = items.layout_version
        if key == self._order_key:
            return
        n = len(items)
        translucent = np.array([m.translucent for m in items.meshes], bool) if n else \
            np.zeros(0, bool)
        cull = np.array([not m.double_sided for m in items.meshes], bool) if n else \
            np.zeros(0, bool)
        opaque = np.flatnonzero(~translucent)
        gkey = cull[opaque].astype(np.int64) * 2 + items.item_mirrored[opaque]
        order = opaque[np.argsort(gkey, kind="stable")]
        self._opaque_order = order
        self._groups = []
        gk = cull[order].astype(np.int64) * 2 + items.item_mirrored[order]
        if len(order):
            starts = np.flatnonzero(np.r_[True, gk[1:] != gk[:-1]])
            ends = np.r_[starts[1:], len(order)]
            for s, e in zip(starts, ends):
                self._groups.append((int(s), int(e - s), bool(gk[s] >= 2), bool(gk[s] & 1)))
        self._translucent = np.flatnonzero(translucent)
        self._order_key = key

    def execute(self, items: DrawItems, camera: CameraState, targets: dict,
                aovs: tuple[str, ...], reversed_z: bool) -> DrawStats:
        reg = self.registry
        ctx = reg.ctx
        stats = DrawStats(items=len(items))
        self._group(items)
        proj = camera.reversed_z_projection() if reversed_z else camera.projection
        view_proj = proj @ camera.view
        cam_to_world = np.linalg.inv(camera.view)
        view_dir = -cam_to_world[:3, 2]
        frame = np.zeros(64, np.float32)
        frame[0:16] = camera.view.T.ravel()
        frame[16:32] = proj.T.ravel()
        frame[32:48] = view_proj.T.ravel()
        frame[48:51] = cam_to_world[:3, 3]
        frame[52] = camera.exposure_scale
        frame[53] = 1.0 if camera.orthographic else 0.0
        frame[56:59] = view_dir
        ubo = reg.uniform_buffer("frame", frame.tobytes())
        ubo.bind_to_uniform_block(0)
        reg.instances.buffer.bind_to_storage_buffer(0)

        fbo = targets["fbo"]
        fbo.use()
        fbo.depth_mask = True
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=0.0 if reversed_z else 1.0)
        if "primId" in targets["names"]:
            from OpenGL import GL

            GL.glClearBufferuiv(GL.GL_COLOR, targets["names"].index("primId"), (0, 0, 0, 0))
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = ">" if reversed_z else "<"
        ctx.disable(moderngl.BLEND)

        # Cull every instance box against the standard GL clip volume.
        visible = items.frustum_visible(camera.projection @ camera.view)
        n_items = len(items)
        if n_items == 0:
            return stats
        item_of = items.instance_item
        order = np.concatenate([self._opaque_order, self._translucent])
        rank = np.empty(n_items, np.int64)
        rank[order] = np.arange(n_items)
        vis_slots = np.flatnonzero(visible)
        vis_slots = vis_slots[np.argsort(rank[item_of[vis_slots]], kind="stable")]
        counts = np.bincount(item_of[vis_slots], minlength=n_items)
        stats.instances_visible = int(len(vis_slots))

        n_opaque = len(self._opaque_order)
        opaque_count = counts[self._opaque_order]
        base_instance = np.concatenate([[0], np.cumsum(opaque_count)[:-1]]) if n_opaque else \
            np.zeros(0, np.int64)
        cmds = np.zeros((n_opaque, 5), np.uint32)
        if n_opaque:
            o = self._opaque_order
            cmds[:, 0] = reg.item_index_count[o]
            cmds[:, 1] = opaque_count
            cmds[:, 2] = reg.item_first_index[o]
            cmds[:, 3] = reg.item_base_vertex[o]
            cmds[:, 4] = base_instance
        # Translucent instances: one command each, farthest first.
        n_opaque_inst = int(opaque_count.sum())
        t_slots = vis_slots[n_opaque_inst:]
        if len(t_slots):
            centre = 0.5 * (items.aabbs[t_slots, 0] + items.aabbs[t_slots, 1])
            cam_pos = cam_to_world[:3, 3]
            dist = np.einsum("ij,ij->i", centre - cam_pos, centre - cam_pos)
            far_first = np.argsort(-dist, kind="stable")
            t_slots = t_slots[far_first]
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
            slots_all = vis_slots
        reg.upload_slots(slots_all)
        reg.upload_commands(cmds)

        rec = reg.program(surface_key(aovs, translucent=False))
        vao = reg.mesh_vao(rec)
        for start, count, cull, mirrored in self._groups:
            if cull:
                ctx.enable(moderngl.CULL_FACE)
                ctx.cull_face = "back"
            else:
                ctx.disable(moderngl.CULL_FACE)
            ctx.front_face = "cw" if mirrored else "ccw"
            vao.render_indirect(reg.command_buffer, mode=moderngl.TRIANGLES, count=count,
                                first=start)
            stats.draw_calls += 1
        ctx.front_face = "ccw"
        if len(t_slots):
            trec = reg.program(surface_key(aovs, translucent=True))
            tvao = reg.mesh_vao(trec)
            ctx.disable(moderngl.CULL_FACE)
            ctx.enable(moderngl.BLEND)
            ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
            fbo.depth_mask = False
            tvao.render_indirect(reg.command_buffer, mode=moderngl.TRIANGLES,
                                 count=len(t_slots), first=n_opaque)
            fbo.depth_mask = True
            ctx.disable(moderngl.BLEND)
            stats.draw_calls += 1
        ctx.disable(moderngl.CULL_FACE)
        return stats
