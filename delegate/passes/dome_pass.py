"""The visible dome (``--enableDomeLightVisibility``): the dome drawn under everything the main
pass drew, into the colour target only.

One full-screen triangle per frame, composited *under* the premultiplied image (blend
``ONE_MINUS_DST_ALPHA, ONE``), per MSAA sample, so antialiased and translucent edges blend
with the dome exactly as if it had been drawn first; data AOVs (depth, normal, primId) keep
their cleared "nothing hit" values. Radiance: the dome's uniform part plus, for a textured
dome, mip 0 of its prefiltered lat-long (registry unit 1) at the view ray, times the light's
intensity/colour and the camera exposure, clamped to the fp16 range, alpha 1.
"""
from __future__ import annotations

import moderngl
import numpy as np
from hdfx.gl.resource_registry import ResourceRegistry, ShaderKey
from hdfx.index.prims import CameraState


class DomeBackgroundPass:
    def __init__(self, registry: ResourceRegistry) -> None:
        self.registry = registry

    def execute(self, targets: dict, camera: CameraState, dome) -> None:
        """Composite ``dome`` (lighting.DomePacking) under the main pass's colour target."""
        from hdfx.gl import raw as GL

        reg = self.registry
        textured = dome.textured
        defines = (("DOME_TEXTURE", True),) if textured else ()
        rec = reg.program(ShaderKey("fullscreen.vert.glsl", "dome_background.frag.glsl",
                                    defines))
        prog = rec.program
        if textured:     # (the uniform-only shader has no view ray)
            inv = np.linalg.inv(camera.projection @ camera.view)
            prog["u_inv_view_proj"].write(inv.T.astype(np.float32).tobytes())
        prog["u_uniform"].value = tuple(float(x) for x in np.asarray(dome.uniform, float))
        prog["u_exposure"].value = float(camera.exposure_scale)
        if textured:
            to_map = np.asarray(dome.texture.environment.to_world, np.float64).T
            # GLSL mat3 is column-major: upload the transpose's rows.
            prog["u_to_map"].write(to_map.T.astype(np.float32).tobytes())
            prog["u_scale"].value = tuple(float(x) for x in np.asarray(dome.scale, float))
            reg.dome_environment_texture().use(location=1)
            GL.glBindSampler(1, 0)
        ctx = reg.ctx
        targets["fbo"].use()
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE)
        ctx.enable(moderngl.BLEND)
        ctx.blend_func = moderngl.ONE_MINUS_DST_ALPHA, moderngl.ONE
        n = len(targets["names"])
        for i in range(1, n):
            GL.glColorMaski(i, GL.GL_FALSE, GL.GL_FALSE, GL.GL_FALSE, GL.GL_FALSE)
        reg.fullscreen_vao(rec).render(mode=moderngl.TRIANGLES, vertices=3)
        for i in range(1, n):
            GL.glColorMaski(i, GL.GL_TRUE, GL.GL_TRUE, GL.GL_TRUE, GL.GL_TRUE)
        ctx.disable(moderngl.BLEND)
        ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
