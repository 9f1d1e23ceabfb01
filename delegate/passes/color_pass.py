"""The colour pass: the resolved linear colour -> display-encoded 8-bit RGBA on the GPU, for
PNG/JPEG/TIFF in the ``sRGB`` and ``disabled`` modes (straight alpha, as those files store).
``openColorIO`` mode and 16-bit output use the CPU transform in ``hdfx.output.color``, which is
also the reference this pass is tested against."""
from __future__ import annotations

import moderngl
import numpy as np

from hdfx.gl.resource_registry import ResourceRegistry, ShaderKey

MODES = ("disabled", "sRGB")


class ColorPass:
    def __init__(self, registry: ResourceRegistry) -> None:
        self.registry = registry

    def execute(self, targets: dict, mode: str) -> np.ndarray:
        if mode not in MODES:
            raise ValueError(f"the GPU colour pass handles {MODES}, not {mode!r}")
        reg = self.registry
        key = ShaderKey("fullscreen.vert.glsl", "display_encode.frag.glsl",
                        (("DISPLAY_SRGB", mode == "sRGB"),))
        rec = reg.program(key)
        vao = reg.fullscreen_vao(rec)
        color = targets["resolved"]["color"]
        w, h = color.size
        fbo = reg.display_target(w, h)
        color.use(location=0)
        rec.program["u_color"].value = 0
        fbo.use()
        ctx = reg.ctx
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.BLEND)
        ctx.disable(moderngl.CULL_FACE)
        vao.render(mode=moderngl.TRIANGLES, vertices=3)
        data = fbo.color_attachments[0].read()
        return np.frombuffer(data, np.uint8).reshape(h, w, 4)[::-1]
