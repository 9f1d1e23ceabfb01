"""The dome's own occlusion, approximated in screen space (``RenderSettings.dome_occlusion =
"ssao"``, the default).

The GL dome (uniform, or SH9 diffuse + prefiltered specular of a map) lights every surface as
if nothing hid the sky from it, so a ball on a floor casts no contact shadow and interiors are
far too bright. This pass estimates, per pixel, the visible fraction of the cosine lobe over
the normal from the depth buffer, and the main pass multiplies the dome's diffuse by it and
the dome's specular by the specular occlusion derived from it (Lagarde & de Rousiers 2014);
no other light changes, and the material's ``occlusion`` input still multiplies on top.

Per frame, when the scene has a dome (``LightConfig.dome_occlusion``), inside the main pass
after its draw lists are built (so the culling is shared):

1. geometry prepass: every visible opaque, unmasked group at the frame's single-sample size
   into the view depth + view normal targets (``ResourceRegistry.ao_targets``);
2. ``ssao.frag.glsl`` stage 1: horizon-based occlusion (GTAO, Jimenez et al. 2016) with a
   world-space radius (``RenderSettings.dome_occlusion_radius``; None = 10% of the scene
   bounds' diagonal; occluders count fully up to it and fade out by twice it),
   ``SLICES`` x 2 x ``STEPS`` depth samples a pixel and the closed-form cosine-weighted
   slice integral, normalised by the unoccluded one;
3. stage 2: a 4x4 depth-aware blur over the 4x4 rotation pattern;

and the result (RG16F: visibility, view depth) is bound at texture unit ``AO_UNIT`` for the
surface programs. It depends on the camera, so it is recomputed every frame. Limits: only
what the camera sees occludes (off-screen and hidden occluders are missed, occluders beyond
the radius are ignored), every occluder is assumed as thick as it is deep, and cut-out and
translucent surfaces neither occlude nor receive it.
"""
from __future__ import annotations

import moderngl
import numpy as np

from hdfx.gl.resource_registry import ResourceRegistry, ShaderKey
from hdfx.index.prims import CameraState

AO_UNIT = 14                  # texture unit of the visibility in the surface programs
SLICES = 2
STEPS = 4
# Default radius as a fraction of the scene diagonal. A ball over a plane under a uniform dome,
# FLIP against the reference: 0.100 without, 0.098 at 5 %, 0.087 at ~9 %, 0.072 at ~18 %
# (larger radii over-darken beside the ball).
RADIUS_FRACTION = 0.10
MAX_RADIUS_FRACTION = 0.5     # the screen radius is capped at this fraction of the height

FRAGMENT = "ssao.frag.glsl"
PREPASS_KEY = ShaderKey("mesh.vert.glsl", FRAGMENT, (("SSAO_STAGE", 0),))


def default_radius(bounds: np.ndarray | None) -> float:
    """The world radius used without an explicit one: 10% of the bounds' diagonal."""
    if bounds is None:
        return 1.0
    diag = float(np.linalg.norm(np.asarray(bounds[1], np.float64) -
                                np.asarray(bounds[0], np.float64)))
    return RADIUS_FRACTION * diag if np.isfinite(diag) and diag > 0.0 else 1.0


class DomeOcclusionPass:
    """Prepass + occlusion + blur; ``execute`` returns the visibility texture."""

    def __init__(self, registry: ResourceRegistry) -> None:
        self.registry = registry
        self.radius = 1.0               # world units; the engine sets it per frame
        self.frames = 0                 # frames it ran (tests, stats)
        # True: finish the GL queue around each stage and record their ms in ``last_ms``
        # (profiling only: the waits cost pipelining).
        self.profile = False
        self.last_ms: dict[str, float] = {}

    def execute(self, camera: CameraState, width: int, height: int, reversed_z: bool,
                draw_geometry) -> object:
        """Run the three stages for ``camera`` at ``width`` x ``height``;
        ``draw_geometry(program_record)`` draws the opaque groups with the prepass program
        (the main pass's draw lists, already uploaded). Leaves its own framebuffer bound."""
        reg = self.registry
        ctx = reg.ctx
        t = reg.ao_targets(width, height)
        from hdfx.gl import raw as GL

        mark = self._marker()
        # 1. geometry prepass
        fbo = t["prepass_fbo"]
        fbo.use()
        fbo.depth_mask = True
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=0.0 if reversed_z else 1.0)
        GL.glClearBufferfv(GL.GL_COLOR, 1, (0.0, 0.0, 1.0, 0.0))
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = ">" if reversed_z else "<"
        ctx.disable(moderngl.BLEND)
        draw_geometry(reg.program(PREPASS_KEY))
        ctx.disable(moderngl.CULL_FACE)
        ctx.front_face = "ccw"
        ctx.disable(moderngl.DEPTH_TEST)
        mark("prepass")

        # 2. horizon-based occlusion
        defines = (("SSAO_SLICES", SLICES), ("SSAO_STAGE", 1), ("SSAO_STEPS", STEPS))
        rec = reg.program(ShaderKey("fullscreen.vert.glsl", FRAGMENT, defines))
        prog = rec.program
        p = camera.projection
        if camera.orthographic:
            prog["u_proj"].value = (float(p[0, 0]), float(p[1, 1]), float(p[0, 3]),
                                    float(p[1, 3]))
        else:
            prog["u_proj"].value = (float(p[0, 0]), float(p[1, 1]), float(p[0, 2]),
                                    float(p[1, 2]))
        prog["u_params"].value = (float(self.radius), 1.0 if camera.orthographic else 0.0,
                                  MAX_RADIUS_FRACTION * height, 0.0)
        # Inputs on units 14 and 15, which the surface programs leave free (the main pass
        # has bound its own units already).
        for unit, tex in ((AO_UNIT, t["depth"]), (AO_UNIT + 1, t["normal"])):
            tex.use(location=unit)
            GL.glBindSampler(unit, 0)
        t["raw_fbo"].use()
        reg.fullscreen_vao(rec).render(mode=moderngl.TRIANGLES, vertices=3)
        mark("occlusion")

        # 3. depth-aware blur
        rec = reg.program(ShaderKey("fullscreen.vert.glsl", FRAGMENT, (("SSAO_STAGE", 2),)))
        t["raw"].use(location=AO_UNIT + 1)
        GL.glBindSampler(AO_UNIT + 1, 0)
        t["ao_fbo"].use()
        reg.fullscreen_vao(rec).render(mode=moderngl.TRIANGLES, vertices=3)
        mark("blur")
        self.frames += 1
        return t["ao"]

    def _marker(self):
        """A function recording the ms since its last call under a name (``profile``)."""
        if not self.profile:
            return lambda name: None
        import time

        self.registry.ctx.finish()
        last = [time.perf_counter()]
        self.last_ms = {}

        def mark(name: str) -> None:
            self.registry.ctx.finish()
            now = time.perf_counter()
            self.last_ms[name] = (now - last[0]) * 1e3
            last[0] = now
        return mark


__all__ = ["AO_UNIT", "DomeOcclusionPass", "default_radius"]
