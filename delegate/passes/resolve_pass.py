"""The resolve pass: multisampled targets -> single-sample AOVs.

Colour averages the finite samples; depth, normal and primId take the sample nearest to the
camera (a data AOV must never blend two surfaces). Without MSAA the main pass renders into
the resolved targets directly and this pass does nothing.
"""
from __future__ import annotations

import moderngl

from hdfx.gl.resource_registry import ResourceRegistry, ShaderKey


class ResolvePass:
    def __init__(self, registry: ResourceRegistry) -> None:
        self.registry = registry

    def execute(self, targets: dict) -> None:
        if targets["samples"] <= 1:
            return
        names = targets["names"]
        defines = [("SAMPLES", targets["actual_samples"])]
        for i, name in enumerate(names[1:], start=1):
            defines.append((f"RESOLVE_{name.upper()}", i))
        key = ShaderKey("fullscreen.vert.glsl", "resolve.frag.glsl", tuple(sorted(defines)))
        rec = self.registry.program(key)
        prog = rec.program
        vao = self.registry.fullscreen_vao(rec)
        ctx = self.registry.ctx
        uniform = {"color": "u_color", "depth": "u_depth", "normal": "u_normal",
                   "primId": "u_prim_id"}
        for unit, name in enumerate(names):
            targets["ms"][name].use(location=unit)
            prog[uniform[name]].value = unit
        targets["resolve_fbo"].use()
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.BLEND)
        ctx.disable(moderngl.CULL_FACE)
        vao.render(mode=moderngl.TRIANGLES, vertices=3)
