"""Per-tile light lists of the deferred lighting pass (issue 11: the cost per light).

On llvmpipe an ``if`` around a light's work costs what the work costs, and a loop runs its
body until every lane of the vector has left it, so a light can only be skipped for a pixel by
not being in that pixel's loop. This module chooses on the CPU, per screen tile of
``tile`` x ``tile`` pixels (aligned to llvmpipe's 4x4 blocks and 8-wide vectors), which lights
of each light group can reach the tile; the lighting pass (``LIGHT_TILES``,
shaders/surface_lighting.glsl GROUP_BEGIN) walks only those.

The tile's points are exactly known: ``tile_bounds.frag.glsl`` reduces the G-buffer's
position bits of every covered sample in each 4x4 block (the very values the lighting pass
shades) to a world-space box, read back (about 600 KB at 640x480) and merged into tiles. A light is left out of a tile only where it is
EXACTLY zero at every point of that box (never by an intensity threshold), by the tests its
GLSL model makes itself:

- a shaped light (ShapingAPI cone on a sphere light, or on a rect/disk/cylinder light with
  ``HAS_AREA_SHAPING``): ``cone_focus`` is 0 for a direction from the light's centre more
  than ``coneAngle`` off its axis (the softness edge lies inside the angle; focus only
  tints): the box's bounding sphere misses the cone (closed, widened by ``ANGLE_MARGIN``; an
  exact test of a sphere against a convex cone, so conservative for the box);
- a rect or disk light: ``eval_rect`` / ``eval_disk`` return 0 behind the emitter's plane
  (``dot(emit, p - centre) <= 0``): the box's 8 corners lie behind it.

Distant lights, unshaped sphere lights, cylinders without a cone reach every tile. The numpy
test (tests/test_tiled_lights.py) checks the exactness against the light kinds' own models.
Built vectorised (tiles x lights arrays, no per-tile Python loop) from the read-back boxes,
only when the camera, the lights, the draw items, a mesh's vertices or the materials changed
(:class:`LightTiles`); the upload is skipped when the masks did not change.
"""
from __future__ import annotations

import numpy as np

from hdfx.lights import layout

TILE_SIZES = (0, 8, 16, 32)      # RenderSettings.light_tiles; 0: off (every light, every pixel)
ANGLE_MARGIN = 1e-3              # radians added to a cone's angle (float32 on the GPU side)
GROUP_BITS = 64                  # entries a group's mask holds (two uint words)
BLOCK = 4                        # tile_bounds.frag.glsl: one fragment per 4x4 pixels


def cullers(block: bytes, entries: list[tuple]) -> dict[str, np.ndarray]:
    """What the tile test needs of each order entry (slot, cascades, bit, record): from the
    packed LightConstants floats themselves, so the test sees what the shader sees. Arrays
    over the entries: ``apex`` (3), ``axis`` (3), ``cos_cone`` (nan: unshaped / never cut),
    ``plane`` (3; zero: not one-sided), ``area`` (a rect, disk or cylinder light)."""
    f = np.frombuffer(block, np.float32)
    B, S, R = layout.LIGHT_CONSTANTS, layout.SPHERE, layout.RECT
    n = len(entries)
    apex = np.zeros((n, 3))
    axis = np.zeros((n, 3))
    cos_cone = np.full(n, np.nan)
    plane = np.zeros((n, 3))
    area = np.zeros(n, bool)
    for i, (slot, *_rest) in enumerate(entries):
        if slot < layout.MAX_DISTANT:
            continue                                          # distant: everywhere
        if slot < layout.MAX_DISTANT + layout.MAX_SPHERE:
            o = B.at("u_sphere") + (slot - layout.MAX_DISTANT) * S.floats
            rec = f[o:o + S.floats].astype(np.float64)
            apex[i] = rec[S.at("position"):S.at("position") + 3]
            if rec[S.at("axis") + 3] >= 0.5:
                axis[i] = rec[S.at("axis"):S.at("axis") + 3]
                cos_cone[i] = rec[S.at("cone")]
            continue
        o = B.at("u_rect") + (slot - layout.MAX_DISTANT - layout.MAX_SPHERE) * R.floats
        rec = f[o:o + R.floats].astype(np.float64)
        area[i] = True
        apex[i] = rec[R.at("centre"):R.at("centre") + 3]
        emit = rec[R.at("emit"):R.at("emit") + 3]
        if rec[R.at("emit") + 3] < 1.5:                       # rect (0) or disk (1)
            plane[i] = emit
        if rec[R.at("cone") + 3] >= 0.5:
            axis[i] = emit
            cos_cone[i] = rec[R.at("cone")]
    return {"apex": apex, "axis": axis, "cos_cone": cos_cone, "plane": plane, "area": area}


def reach(lo: np.ndarray, hi: np.ndarray, c: dict[str, np.ndarray],
          area_shaping: bool = True) -> np.ndarray:
    """(ty, tx, entries) bool: whether each entry's light can be non-zero somewhere in
    each tile's box [lo, hi] (ty, tx, 3); a tile with no box (lo > hi) reaches nothing."""
    apex, axis = c["apex"], c["axis"]
    ty, tx = lo.shape[:2]
    empty = np.any(lo > hi, axis=-1)
    out = np.broadcast_to(~empty[..., None], (ty, tx, len(apex))).copy()
    if not len(apex):
        return out
    lo_ = np.where(empty[..., None], 0.0, lo)
    hi_ = np.where(empty[..., None], 0.0, hi)
    centre = 0.5 * (lo_ + hi_)
    radius = 0.5 * np.sqrt(((hi_ - lo_) ** 2).sum(-1))
    # Cone: the sphere is out when its centre lies farther than its radius outside the
    # cone's tangent plane at the centre's azimuth: cos(t) |perp| - sin(t) along > r.
    # Cones of 90 degrees and more are not convex: never cut.
    cos_c = c["cos_cone"]
    shaped = np.isfinite(cos_c)
    if not area_shaping:               # HAS_AREA_SHAPING not compiled in: no area cone
        shaped &= ~c["area"]
    theta = np.arccos(np.clip(np.where(shaped, cos_c, 0.0), -1.0, 1.0)) + ANGLE_MARGIN
    convex = shaped & (theta < 0.5 * np.pi)
    cut = np.zeros((ty, tx, len(apex)), bool)
    if convex.any():
        v = centre[..., None, :] - apex                                   # (ty,tx,L,3)
        along = (v * axis).sum(-1)
        perp = np.sqrt(np.maximum((v * v).sum(-1) - along * along, 0.0))
        dist = np.cos(theta) * perp - np.sin(theta) * along
        scale = np.maximum(np.abs(v).max(-1), radius[..., None])
        cut |= convex & (dist > radius[..., None] + 1e-5 * scale)
    # One-sided emitter: the box's 8 corners on or behind its plane.
    plane = c["plane"]
    one_sided = np.any(plane != 0.0, axis=1)
    if one_sided.any():
        # the box's farthest corner along the plane's normal
        far = np.where(plane > 0.0, hi_[..., None, :], lo_[..., None, :])   # (ty,tx,L,3)
        s = ((far - apex) * plane).sum(-1)
        scale = np.maximum(np.abs(far - apex).max(-1), 1e-30)
        cut |= one_sided & (s < -1e-5 * scale)
    return out & ~cut


def group_masks(reach_: np.ndarray, group_ranges: list[tuple[int, int]]) -> np.ndarray:
    """(groups, ty, tx, 2) uint32: bit k of group g's mask = its k-th entry reaches the
    tile (entries numbered within the group; word 0 bits 0-31, word 1 32-63)."""
    ty, tx = reach_.shape[:2]
    out = np.zeros((max(len(group_ranges), 1), ty, tx, 2), np.uint32)
    for g, (a, b) in enumerate(group_ranges):          # a few groups: not a per-tile loop
        k = np.arange(b - a)
        w = np.where(k < 32, np.uint64(1) << (k % 32).astype(np.uint64), 0).astype(np.uint64)
        w1 = np.where(k >= 32, np.uint64(1) << (k % 32).astype(np.uint64), 0).astype(np.uint64)
        r = reach_[..., a:b].astype(np.uint64)
        out[g, ..., 0] = (r * w).sum(-1).astype(np.uint32)
        out[g, ..., 1] = (r * w1).sum(-1).astype(np.uint32)
    return out


def read_groups(block: bytes, n_groups: int) -> tuple[list[tuple[int, int]], list[tuple]]:
    """The group table's ranges and its order entries (the tail of the light block)."""
    from hdfx.passes.lighting import GROUP_TABLE_INTS, MAX_GROUPS

    t = np.frombuffer(block[len(block) - 4 * GROUP_TABLE_INTS:], np.int32).reshape(-1, 4)
    ranges = [(int(t[g, 0]), int(t[g, 1])) for g in range(n_groups)]
    end = max((b for _, b in ranges), default=0)
    entries = [tuple(int(x) for x in t[MAX_GROUPS + j]) for j in range(end)]
    return ranges, entries


def can_cut(block: bytes, n_groups: int, area_shaping: bool = True) -> tuple[bool, bool]:
    """(tiled, useful): whether the block has a light that can be left out of some tile (a
    convex cone or a one-sided emitter: a light feature, so the lighting program takes
    tile lists whatever the light count), and whether the lists can save anything: some
    group of two or more lights holds one. A group of one light runs one trip in every tile
    whatever its list (llvmpipe runs a loop's body at least once), so without such a group
    the masks are all set and the bounds pass is skipped."""
    ranges, entries = read_groups(block, n_groups)
    c = cullers(block, entries)
    shaped = np.isfinite(c["cos_cone"])
    if not area_shaping:
        shaped &= ~c["area"]
    cos_c = np.where(shaped, c["cos_cone"], -1.0)
    convex = shaped & (np.arccos(np.clip(cos_c, -1.0, 1.0)) + ANGLE_MARGIN < 0.5 * np.pi)
    cut = convex | np.any(c["plane"] != 0.0, axis=1)
    return bool(cut.any()), any(b - a >= 2 and cut[a:b].any() for a, b in ranges)


def tile_boxes(lo: np.ndarray, hi: np.ndarray, k: int, ty: int, tx: int):
    """Merge the bounds pass's 4x4-block boxes (by, bx, 4: xyz and the covered samples) into
    boxes of k x k blocks (ty, tx, 3); a tile with no covered sample gets lo = inf, hi = -inf."""
    by, bx = lo.shape[:2]
    cov = lo[..., 3] > 0
    blo = np.where(cov[..., None], lo[..., :3], np.inf)
    bhi = np.where(cov[..., None], hi[..., :3], -np.inf)
    pad = ((0, ty * k - by), (0, tx * k - bx), (0, 0))
    blo = np.pad(blo, pad, constant_values=np.inf).reshape(ty, k, tx, k, 3)
    bhi = np.pad(bhi, pad, constant_values=-np.inf).reshape(ty, k, tx, k, 3)
    return (blo.min(axis=(1, 3)).astype(np.float64), bhi.max(axis=(1, 3)).astype(np.float64))


def build_masks(block: bytes, n_groups: int, lo: np.ndarray, hi: np.ndarray,
                area_shaping: bool = True):
    """The per-tile masks of a frame from the tiles' boxes: (groups, ty, tx, 2) uint32, the
    reach (ty, tx, entries) and the stats (tile-entries kept of those with a box)."""
    ranges, entries = read_groups(block, n_groups)
    r = reach(lo, hi, cullers(block, entries), area_shaping)
    masks = group_masks(r, ranges)
    covered = ~np.any(lo > hi, axis=-1)
    return masks, r, {"tiles": int(r.shape[0] * r.shape[1]),
                      "tiles_covered": int(covered.sum()),
                      "light_tiles_kept": int(r.sum()),
                      "light_tiles_total": int(covered.sum()) * r.shape[2]}


class LightTiles:
    """The lighting pass's tile masks: the tile-bounds pass (its RGBA32F pair of tx x ty
    targets) read back, the masks built, their texture (unit UNIT, an RG32UI array, one
    layer per group) written when they changed. GL objects made beside the render targets
    and released with them."""

    UNIT = 25                    # shaders/surface_lighting.glsl u_light_tiles
    BOUNDS_FRAG = "tile_bounds.frag.glsl"

    def __init__(self, registry) -> None:
        self.registry = registry
        self.masks: np.ndarray | None = None
        self.reach: np.ndarray | None = None
        self.boxes: tuple | None = None        # the last frame's (lo, hi), (ty, tx, 3)
        self.block: bytes | None = None
        self.n_groups = 0
        self.stats: dict = {}
        self.uploads = 0
        self.reused = 0                 # frames that kept the last masks (nothing moved)
        self.ms = 0.0
        self._key = None

    def _objects(self, targets: dict, blocks: tuple[int, int], tiles: tuple[int, int],
                 groups: int) -> dict:
        import moderngl

        ctx = self.registry.ctx
        got = targets.get("light_tiles")
        (bx, by), (tx, ty) = blocks, tiles
        if got is not None and got["size"] == (bx, by, tx, ty, groups):
            return got
        if got is not None:
            for o in got["release"]:
                targets["release"].remove(o)
                o.release()
        lo = ctx.texture((bx, by), 4, dtype="f4")
        hi = ctx.texture((bx, by), 4, dtype="f4")
        fbo = ctx.framebuffer(color_attachments=[lo, hi])
        tex = ctx.texture_array((tx, ty, groups), 2, dtype="u4")
        tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        got = {"size": (bx, by, tx, ty, groups), "fbo": fbo, "masks": tex,
               "release": [fbo, lo, hi, tex], "written": None}
        targets["release"] += got["release"]
        targets["light_tiles"] = got
        return got

    def update(self, targets: dict, block: bytes, n_groups: int, tile: int, samples: int,
               reversed_z: bool, area_shaping: bool, draw_program, scene_key=None,
               useful: bool = True):
        """Run the bounds pass over the G-buffer (bound at units 16-19), build the masks and
        return their texture. ``scene_key`` (the camera, the draw items' and materials'
        versions: what the G-buffer's positions depend on): the same key as the last frame's
        at the same targets keeps the masks without a bounds pass. Not ``useful``
        (can_cut): every mask set, no bounds pass (its program is still made, so the
        program set does not depend on the light count)."""
        import time

        import moderngl

        from hdfx.gl.resource_registry import ShaderKey

        t0 = time.perf_counter()
        reg = self.registry
        w, h = targets["ms"]["color"].size
        tx, ty = -(-w // tile), -(-h // tile)
        bx, by = -(-w // BLOCK), -(-h // BLOCK)
        obj = self._objects(targets, (bx, by), (tx, ty), max(n_groups, 1))
        key = (block, n_groups, tile, samples, area_shaping, scene_key)
        if scene_key is not None and key == self._key and obj["written"] is not None:
            self.ms = (time.perf_counter() - t0) * 1e3
            self.reused += 1
            return obj["masks"]
        d = [("SAMPLES", int(samples))]
        if reversed_z:
            d.append(("REVERSED_Z", True))
        rec = reg.program(ShaderKey("fullscreen.vert.glsl", self.BOUNDS_FRAG, tuple(sorted(d))))
        if not useful:
            ranges, _ = read_groups(block, n_groups)
            masks = group_masks(np.ones((ty, tx, max((b for _, b in ranges), default=0)),
                                        bool), ranges)          # every entry of each group
            data = masks.tobytes()
            if data != obj["written"]:
                obj["masks"].write(data)
                obj["written"] = data
                self.uploads += 1
            self.masks, self.reach, self.boxes, self.stats = masks, None, None, {}
            self._key = None
            self.ms = (time.perf_counter() - t0) * 1e3
            return obj["masks"]
        vao = reg.fullscreen_vao(rec)
        obj["fbo"].use()
        draw_program(rec, lambda: vao.render(mode=moderngl.TRIANGLES, vertices=3))
        lo = np.frombuffer(obj["fbo"].read(components=4, dtype="f4", attachment=0),
                           np.float32).reshape(by, bx, 4)
        hi = np.frombuffer(obj["fbo"].read(components=4, dtype="f4", attachment=1),
                           np.float32).reshape(by, bx, 4)
        box_lo, box_hi = tile_boxes(lo, hi, tile // BLOCK, ty, tx)
        self.masks, self.reach, self.stats = build_masks(block, n_groups, box_lo, box_hi,
                                                         area_shaping)
        self.boxes, self.block, self.n_groups = (box_lo, box_hi), block, n_groups
        reg.counters["light_tile_builds"] += 1
        data = np.ascontiguousarray(self.masks).tobytes()
        if data != obj["written"]:
            obj["masks"].write(data)
            obj["written"] = data
            self.uploads += 1
        self._key = key
        self.ms = (time.perf_counter() - t0) * 1e3
        return obj["masks"]
