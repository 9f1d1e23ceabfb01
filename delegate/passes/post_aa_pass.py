"""Post-process anti-aliasing of the resolved colour (``RenderSettings.post_aa``).

``"fxaa"``: shaders/fxaa.frag.glsl (FXAA after Lottes 2009) reads the resolved linear colour
with bilinear filtering into a scratch target of the same size and format, which is then
copied back, so the readback, the colour pass and the writers see the anti-aliased colour and
nothing downstream changes. Colour only: the data AOVs (depth, normal, primId) keep one
surface per pixel. ``"none"`` (the default) does nothing. It runs after the MSAA resolve, so
it can also smooth what 4x MSAA leaves (the accuracy benchmark measures both).
"""
from __future__ import annotations

import moderngl

from hdfx.gl.resource_registry import ResourceRegistry, ShaderKey

MODES = ("none", "fxaa")


class PostAAPass:
    def __init__(self, registry: ResourceRegistry) -> None:
        self.registry = registry
        self._scratch: tuple | None = None      # (size, dtype, texture, framebuffer)

    def execute(self, targets: dict, mode: str) -> None:
        if mode == "none":
            return
        if mode not in MODES:
            raise ValueError(f"post-process AA is one of {MODES}, not {mode!r}")
        reg = self.registry
        ctx = reg.ctx
        color = targets["resolved"]["color"]
        fbo = self._target(color.size, color.dtype)
        rec = reg.program(ShaderKey("fullscreen.vert.glsl", "fxaa.frag.glsl"))
        vao = reg.fullscreen_vao(rec)
        filt = color.filter
        color.filter = (moderngl.LINEAR, moderngl.LINEAR)
        color.repeat_x = color.repeat_y = False
        color.use(location=0)
        rec.program["u_color"].value = 0
        fbo.use()
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.BLEND)
        ctx.disable(moderngl.CULL_FACE)
        vao.render(mode=moderngl.TRIANGLES, vertices=3)
        color.filter = filt
        ctx.copy_framebuffer(color, fbo)

    def _target(self, size: tuple[int, int], dtype: str):
        if self._scratch is None or self._scratch[0] != (size, dtype):
            reg = self.registry
            if self._scratch is not None:
                reg._bind_default_framebuffer()
                self._scratch[3].release()
                self._scratch[2].release()
            tex = reg.ctx.texture(size, 4, dtype=dtype)
            self._scratch = ((size, dtype), dtype, tex,
                             reg.ctx.framebuffer(color_attachments=[tex]))
            reg.counters["render_targets"] += 1
        return self._scratch[3]

    def release(self) -> None:
        if self._scratch is not None:
            self.registry._bind_default_framebuffer()
            self._scratch[3].release()
            self._scratch[2].release()
            self._scratch = None
