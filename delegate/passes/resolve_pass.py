"""The resolve pass: the main pass's multisampled and/or supersampled targets -> the frame's
single-sample AOVs.

Each frame pixel gathers ``supersample`` x ``supersample`` texels of the main targets
(RenderSettings.supersample), each with its MSAA samples. Colour averages the finite samples:
a box filter over the pixel, the reference renderer's pixel filter (reference/integrator.py:
stratified samples over the pixel, summed with equal weights). Depth, normal and primId take
the sample nearest to the camera (a data AOV must never blend two surfaces). Without MSAA or
supersampling the main pass renders into the resolved targets directly and the resolve
itself does nothing.

With order-independent transparency (``transparency = "oit"``) the translucent layers sit in
the weighted blended OIT targets after the main pass; they are composited over the opaque
colour first, **per sample** (a per-sample-shaded full-screen pass blending into the
multisampled colour), and the colour is resolved afterwards, so each sample composites its
own layers over its own opaque surface. Frames without translucent surfaces skip this.
"""
from __future__ import annotations

import moderngl

from hdfx.gl.resource_registry import ResourceRegistry, ShaderKey


class ResolvePass:
    def __init__(self, registry: ResourceRegistry) -> None:
        self.registry = registry

    def execute(self, targets: dict) -> None:
        if targets.get("oit_active"):
            self._composite_oit(targets)
        msaa = targets["samples"] > 1
        if not msaa and targets["supersample"] <= 1:
            return
        names = targets["names"]
        defines = [("SAMPLES", targets["actual_samples"] if msaa else 1),
                   ("MSAA", int(msaa)), ("SUPERSAMPLE", targets["supersample"])]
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

    def _composite_oit(self, targets: dict) -> None:
        """The OIT layers over the opaque colour: premultiplied, blend ONE,
        ONE_MINUS_SRC_ALPHA, one fragment per sample under MSAA (gl_SampleID)."""
        reg = self.registry
        oit = targets["oit"]
        samples = targets["actual_samples"] if targets["samples"] > 1 else 1
        key = ShaderKey("fullscreen.vert.glsl", "oit_composite.frag.glsl",
                        (("SAMPLES", samples),))
        rec = reg.program(key)
        vao = reg.fullscreen_vao(rec)
        oit["accum"].use(location=0)
        oit["reveal"].use(location=1)
        rec.program["u_oit_accum"].value = 0
        rec.program["u_oit_reveal"].value = 1
        ctx = reg.ctx
        oit["composite_fbo"].use()
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE)
        ctx.enable(moderngl.BLEND)
        ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
        vao.render(mode=moderngl.TRIANGLES, vertices=3)
        ctx.disable(moderngl.BLEND)
