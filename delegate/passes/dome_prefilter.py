"""The dome prefilter on the GPU: the GGX-prefiltered lat-long mip chain of a textured dome
(materials/environment.py, whose numpy ``prefilter_levels`` stays the oracle), one full-screen
pass per level into an RGBA32F target, read back for the content cache
(``$HDFX_CACHE_DIR/environments``, as the numpy result) and the registry's dome texture.

Everything the levels are computed from is the numpy twin's own (``prefilter_inputs``): the
box pyramid of the clamped level 0 and its per-level pole means - stacked in one float
texture read by bilinear lookups at mip 0, each level between a row of each pole's mean and
each row with a wrapped column either side, so one lookup is ``_Pyramid._polar`` (llvmpipe
selects one mip per 2 x 2 quad, so per-lane levels read through a mip chain came out wrong
where neighbours' levels differ; the pole rows replaced a uniform-array gather and the blend
arithmetic, 35% of the pass) - the Hammersley GGX sample set of each level
(``lobe_samples``: the tangent-space directions, log2 of each sample's solid angle) and the
bright excess as 4 x 4 sub-directions per texel (``split_bright`` / ``_bright_points``, at
most 256 x 16), both in uniform blocks (storage-buffer reads in the loops cost ~2x the loop).
``shaders/dome_prefilter.frag.glsl`` then evaluates, per output texel, exactly the sum of
``_prefilter_level`` (filtered importance sampling with the same polar blend, plus the
lobe-weighted bright sum) in float32. The SH9 irradiance stays in numpy (a 512 x 256 map
projects in ~40 ms).

GL objects are transient (created and released in :meth:`DomePrefilterPass.levels`),
counted under the registry's ``render_targets`` / ``textures``.
"""
from __future__ import annotations

import math

import moderngl
import numpy as np
from hdfx.errors import HdfxError
from hdfx.gl.resource_registry import ResourceRegistry, ShaderKey
from hdfx.materials.environment import lobe_samples, pole_means, prefilter_inputs

MAX_CHAIN = 16
MAX_SAMPLES = 1024           # GGX samples per texel (RenderSettings.dome_prefilter_samples)
MAX_BRIGHT = 4096            # bright sub-directions: environment.BRIGHT_TEXELS x 4 x 4
PROGRAM = ShaderKey("fullscreen.vert.glsl", "dome_prefilter.frag.glsl",
                    (("MAX_BRIGHT", MAX_BRIGHT), ("MAX_SAMPLES", MAX_SAMPLES)))


class DomePrefilterPass:
    def __init__(self, registry: ResourceRegistry) -> None:
        self.registry = registry
        self.last_ms: dict[str, float] = {}

    def levels(self, level0: np.ndarray, samples: int) -> list[np.ndarray]:
        """The prefiltered lat-long levels of ``level0`` (H, W, 3), rows bottom to top, as
        ``materials.environment.prefilter_levels`` returns them."""
        import time

        from hdfx.gl import raw as GL

        t0 = time.perf_counter()
        reg = self.registry
        ctx = reg.ctx
        inp = prefilter_inputs(level0, samples)
        chain = inp.chain
        if len(chain) > MAX_CHAIN or len(inp.u1) > MAX_SAMPLES or \
                len(inp.bright[0]) > MAX_BRIGHT:
            raise HdfxError(f"dome prefilter on GL: {len(chain)} pyramid levels, "
                            f"{len(inp.u1)} samples, {len(inp.bright[0])} bright directions "
                            f"(at most {MAX_CHAIN}, {MAX_SAMPLES}, {MAX_BRIGHT}); use "
                            f"RenderSettings.dome_prefilter = 'numpy'")
        h0, w0 = chain[0].shape[:2]
        # The levels stacked bottom to top in one float texture (bilinear at mip 0), each
        # between a row of its -Y and one of its +Y pole mean, each row with its last column
        # copied left of it and its first right of it (the u wrap).
        poles = pole_means(chain)
        rows = [0]
        for k, lv in enumerate(chain):
            if lv.shape[:2] != (h0 >> k, w0 >> k) or w0 != 2 * h0:
                raise HdfxError(f"dome prefilter: pyramid level {k} is {lv.shape[1]}x"
                                f"{lv.shape[0]}, not {w0 >> k}x{h0 >> k}")
            rows.append(rows[-1] + lv.shape[0] + 2)
        atlas = np.zeros((rows[-1], w0 + 2, 3), np.float32)
        for k, lv in enumerate(chain):
            h, w = lv.shape[:2]
            block = atlas[rows[k]:rows[k + 1]]
            block[1:h + 1, 1:w + 1] = lv
            block[0, :w + 2] = poles[k, 0]
            block[h + 1, :w + 2] = poles[k, 1]
            block[1:h + 1, 0] = lv[:, -1]
            block[1:h + 1, w + 1] = lv[:, 0]
        src = ctx.texture((w0 + 2, atlas.shape[0]), 4, _rgba(atlas), dtype="f4")
        src.filter = (moderngl.LINEAR, moderngl.LINEAR)
        src.repeat_x = src.repeat_y = False
        reg.counters["textures"] += 1
        dirs, energy = inp.bright
        block = np.zeros((2, MAX_BRIGHT, 4), np.float32)
        block[0, :len(dirs), :3] = dirs
        block[1, :len(dirs), :3] = energy
        bright_bufs = [ctx.buffer(block[0].tobytes()), ctx.buffer(block[1].tobytes())]
        rec = reg.program(PROGRAM)
        prog = rec.program
        prog["u_h0"].value = h0
        prog["u_atlas_inv"].value = (1.0 / (w0 + 2), 1.0 / atlas.shape[0])
        prog["u_chain"].value = len(chain)
        prog["u_bright_n"].value = len(dirs)
        prog["u_texel0"].value = 2.0 * math.pi * math.pi / (w0 * h0)
        prog["u_min_sin"].value = math.pi / h0
        vao = reg.fullscreen_vao(rec)
        out = [inp.level0]
        sample_buf = ctx.buffer(reserve=MAX_SAMPLES * 16)
        t_setup = time.perf_counter()
        try:
            src.use(location=0)
            GL.glBindSampler(0, 0)
            bright_bufs[0].bind_to_uniform_block(1)
            bright_bufs[1].bind_to_uniform_block(2)
            ctx.disable(moderngl.DEPTH_TEST)
            ctx.disable(moderngl.BLEND)
            ctx.disable(moderngl.CULL_FACE)
            ctx.scissor = None
            for w, h, alpha in inp.levels:
                lx, ly, lz, omega_s, norm = lobe_samples(alpha, inp.u1, inp.u2)
                table = np.stack([lx, ly, lz, np.log2(omega_s)], axis=-1).astype(np.float32)
                if table.nbytes:
                    sample_buf.write(table.tobytes())
                sample_buf.bind_to_uniform_block(0)
                prog["u_size"].value = (float(w), float(h))
                prog["u_samples_n"].value = len(lz)
                prog["u_a2"].value = float(alpha * alpha)
                prog["u_inv_lz"].value = float(1.0 / lz.sum()) if len(lz) else 0.0
                prog["u_inv_norm"].value = float(1.0 / norm)
                tex = ctx.texture((w, h), 4, dtype="f4")
                fbo = ctx.framebuffer(color_attachments=[tex])
                reg.counters["render_targets"] += 1
                try:
                    fbo.use()
                    fbo.viewport = (0, 0, w, h)
                    vao.render(mode=moderngl.TRIANGLES, vertices=3)
                    data = np.frombuffer(fbo.read(components=4, dtype="f4"), np.float32)
                    out.append(np.ascontiguousarray(data.reshape(h, w, 4)[..., :3]))
                finally:
                    reg._bind_default_framebuffer()
                    fbo.release()
                    tex.release()
        finally:
            sample_buf.release()
            for buf in bright_bufs:
                buf.release()
            src.release()
        self.last_ms = {"setup": (t_setup - t0) * 1e3,
                        "levels": (time.perf_counter() - t_setup) * 1e3}
        return out


def _rgba(rgb) -> bytes:
    rgb = np.asarray(rgb, np.float32)
    out = np.ones(rgb.shape[:2] + (4,), np.float32)
    out[..., :3] = rgb[..., :3]
    return out.tobytes()
