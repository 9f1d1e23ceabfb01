"""The deferred path (``RenderSettings.shading_path = "deferred"``): shade once per pixel.

The opaque and cut-out UsdPreviewSurface items are drawn by the main pass with
``gbuffer.frag.glsl``: their material inputs after textures and primvar readers go into the
G-buffer (``shaders/gbuffer_layout.glsl``: three RGBA32UI targets per MSAA sample) beside the
frame's colour (the emitted part and the coverage) and its data AOVs, which are written as the
forward effect writes them, so the resolve picks their nearest sample exactly as before.
Then ``deferred_lighting.frag.glsl`` runs once per pixel: a loop over the distinct surfaces
among the pixel's covered samples (one trip inside a surface), each lit by every light, the
dome and its occlusion through the forward effect's library and weighted by its sample
count, added to every sample of the colour. Translucent items, OIT, external effects and
``--shading unlit`` stay forward-shaded, depth-tested against the G-buffer pass's depth.

On llvmpipe the forward path pays the full lighting for every fragment of every triangle
(whole blocks per triangle, times 1.84 for 4x MSAA), so overdraw and MSAA multiply it; here
they multiply only the material evaluation (README "Frame cost on llvmpipe").
"""
from __future__ import annotations

import moderngl

from hdfx.gl.resource_registry import ResourceRegistry, ShaderKey
from hdfx.passes.light_tiles import LightTiles, can_cut
from hdfx.materials.effect import LightConfig, effect_defines

GBUFFER_FRAG = "gbuffer.frag.glsl"
LIGHTING_FRAG = "deferred_lighting.frag.glsl"
GB_UNIT0 = 16                # deferred_lighting.frag.glsl: u_gb_p, u_gb_a, u_gb_b, u_gb_depth
SHADING_PATHS = ("deferred", "forward")


def deferrable(features) -> bool:
    """Opaque and cut-out standard materials go through the G-buffer."""
    return features.external is None and features.opacity in ("opaque", "masked")


def gbuffer_program_key(features, lights: LightConfig, aovs: tuple[str, ...],
                        msaa: bool) -> ShaderKey:
    """The G-buffer program of a material: its forward key without the lights (the pass
    evaluates none), plus the G-buffer target locations after the colour and AOVs."""
    from hdfx.passes.main_pass import SURFACE_VERT

    light_defs = set(lights.defines())
    d = [x for x in effect_defines(features, lights, aovs, False, False, msaa)
         if x not in light_defs]
    base = 1 + sum(a in aovs for a in ("depth", "normal", "primId"))
    d += [("GB_P", base), ("GB_A", base + 1), ("GB_B", base + 2)]
    return ShaderKey(SURFACE_VERT, GBUFFER_FRAG, tuple(sorted(d)))


def lighting_program_key(lights: LightConfig, samples: int, reversed_z: bool,
                         clearcoat: bool, tile: int = 0) -> ShaderKey:
    """One lighting program per light configuration (and MSAA sample count): it depends on
    the materials only through clearcoat (compiled in when any deferred material has it);
    ``tile`` > 0: the light loops walk per-tile lists of that tile size (light_tiles.py)."""
    d = list(lights.defines()) + [("SAMPLES", int(samples))]
    if tile:
        d.append(("LIGHT_TILES", int(tile)))

    if lights.dome:
        d.append(("HAS_OCCLUSION", True))    # the G-buffer holds 1 where none is authored
    if clearcoat:
        d.append(("HAS_CLEARCOAT", True))
    if reversed_z:
        d.append(("REVERSED_Z", True))
    return ShaderKey("fullscreen.vert.glsl", LIGHTING_FRAG, tuple(sorted(d)))


def gbuffer_targets(registry: ResourceRegistry, targets: dict) -> dict:
    """The G-buffer beside ``targets`` (created at the first deferred frame at this size,
    released with ``targets``): its three RGBA32UI targets at the frame's sample count, a
    framebuffer of colour + data AOVs + G-buffer over the main depth, and a colour-only
    framebuffer the lighting pass adds into."""
    gb = targets.get("gbuffer")
    if gb is not None:
        return gb
    registry._bind_default_framebuffer()
    ctx = registry.ctx
    color = targets["ms"]["color"]
    w, h = color.size
    samples = targets["samples"] if targets["samples"] > 1 else 0
    texs = [ctx.texture((w, h), 4, dtype="u4", samples=samples) for _ in range(3)]
    if not samples:
        for t in texs:
            t.filter = (moderngl.NEAREST, moderngl.NEAREST)
        depth = targets["depth"]
        depth.compare_func = ""          # read as values by the lighting pass
    attachments = [targets["ms"][n] for n in targets["names"]] + texs
    fbo = ctx.framebuffer(color_attachments=attachments, depth_attachment=targets["depth"])
    light_fbo = ctx.framebuffer(color_attachments=[color])
    gb = {"textures": texs, "fbo": fbo, "light_fbo": light_fbo}
    targets["release"] += [fbo, light_fbo] + texs
    targets["gbuffer"] = gb
    registry.counters["render_targets"] += 1
    return gb


class DeferredLighting:
    """The once-per-pixel lighting pass over the G-buffer."""

    def __init__(self, registry: ResourceRegistry) -> None:
        self.registry = registry
        # RenderSettings.light_tiles: the tile size of the per-tile light lists (0: off,
        # every pixel walks every light of each group).
        self.tile = 16
        self.tiles = LightTiles(registry)
        self._cut_key, self._cut = None, (False, False)

    def execute(self, targets: dict, lights: LightConfig, reversed_z: bool,
                clearcoat: bool, draw_program, light_block: bytes | None = None,
                scene_key=None) -> ShaderKey:
        """Add the lit part of every covered pixel to the colour; ``draw_program(rec, fn)``
        runs ``fn`` (the draw), timing a program's first draw. With ``self.tile`` and a
        scene with light groups, the loops walk per-tile lists (light_tiles.py) of the
        lights in ``light_block`` (the planned block); ``scene_key``: what the G-buffer's
        positions depend on (LightTiles.update). Returns the program's key."""
        from hdfx.gl import raw as GL

        reg = self.registry
        ctx = reg.ctx
        gb = gbuffer_targets(reg, targets)
        samples = targets["actual_samples"] if targets["samples"] > 1 else 1
        tile = self.tile if (self.tile and lights.groups and light_block is not None) else 0
        if tile:
            cut_key = (light_block, len(lights.groups), lights.area_shaping)
            if self._cut_key != cut_key:
                self._cut = can_cut(light_block, len(lights.groups), bool(lights.area_shaping))
                self._cut_key = cut_key
            tile = tile if self._cut[0] else 0
        key = lighting_program_key(lights, samples, reversed_z, clearcoat, tile)
        rec = reg.program(key)
        vao = reg.fullscreen_vao(rec)
        for i, tex in enumerate(gb["textures"] + [targets["depth"]]):
            tex.use(location=GB_UNIT0 + i)
            GL.glBindSampler(GB_UNIT0 + i, 0)
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE)
        if tile:
            tex = self.tiles.update(targets, light_block, len(lights.groups), tile, samples,
                                    reversed_z, bool(lights.area_shaping), draw_program,
                                    scene_key, self._cut[1])
            tex.use(location=LightTiles.UNIT)
            GL.glBindSampler(LightTiles.UNIT, 0)
            st = self.tiles.stats            # --stats counters: what the lists kept this frame
            if st:
                reg.counters["light_tiles_covered"] += st["tiles_covered"]
                reg.counters["light_tile_entries_kept"] += st["light_tiles_kept"]
                reg.counters["light_tile_entries_total"] += st["light_tiles_total"]
        gb["light_fbo"].use()
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE)
        ctx.enable(moderngl.BLEND)
        ctx.blend_func = moderngl.ONE, moderngl.ONE
        draw_program(rec, lambda: vao.render(mode=moderngl.TRIANGLES, vertices=3))
        ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
        ctx.disable(moderngl.BLEND)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = ">" if reversed_z else "<"
        targets["fbo"].use()
        return key
