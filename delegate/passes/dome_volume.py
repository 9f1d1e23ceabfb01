"""The dome's own occlusion traced with Embree into a world-space grid
(RenderSettings.dome_occlusion = "volume").

What is stored
--------------
A grid of points over the scene bounds (cells of ``cell`` metres, at most ``max_cells``
points); at each point c, K rays towards directions l_k of the dome (the same set for every
point: a luminance-importance-sampled rank-1 lattice of a textured dome,
passes/dome_shadows.py ``lattice``; a uniform spherical Fibonacci set for a textureless one),
traced against the reference renderer's Embree scene (reference/scene.py ``flatten``). Per
point the **ambient cube** of the dome's visibility (Valve's ambient cube, used here for a
visible fraction instead of a radiance): for each of the six axis directions a,

    V_a(c) = sum_k w_k max(a.l_k, 0) vis_k(c) / sum_k w_k max(a.l_k, 0),

w_k = Y(L(l_k)) / pdf(l_k) as in dome_shadows.py (a ratio estimator: the scale of L cancels).
(The first version stored that ambient cube; a lone convex ball under a sun-like dome then
shadowed itself - 6.5 % of the irradiance against the integral, tests/test_dome_ibl.py - since
a face's hemisphere is not the receiver's: it now stores the order-2 spherical harmonics of
the visible, weighted directions instead, see ``sh_poly``.) Per point the 9 coefficients of
E_occ(n) = sum_k w_k vis_k max(n.l_k, 0) in order-2 SH; the receiver reads
V(n) = E_occ(n) / E_all(n), E_all the same sum with every direction visible (global).
Per colour channel: the weights are w_k L_c(l_k) / Y(L(l_k)) (``direction_chroma``), so V is
a colour, the visible part of the dome's own colours (27 coefficients a point). With one
luminance ratio for all three, the sample shot's walls - which see the blue sky over the
room and none of the brown ground below the floor - came out 5 % too red and 10 % too
little blue (frame 12, dome alone against the reference). The specular read at r takes one
ratio of the channels' luminance instead: at r the order-2 lobe is wider than a glossy lobe,
and a per-channel ratio there tinted the wood floor's reflection towards the sky's blue
(sample shot `final`: FLIP 0.172 per channel, 0.156 with the luminance ratio at r).

Inside geometry a point sees back faces: a point whose rays meet a back face of a
single-sided triangle in more than ``INSIDE_FRACTION`` of its directions is marked invalid
(weight 0), so the filtering never pulls darkness from inside a wall or a crate onto its
surface. The seven RGBA16F 3D textures (``COEFFICIENT_UNITS``) hold the coefficients
premultiplied by the validity, and the validity; the shader
(shaders/shadows.glsl ``dome_volume_visibility``) samples them trilinearly at the receiver
moved half a cell along its geometric normal and divides by the filtered validity. Known
limit: a point less than half a cell behind a *double-sided* surface sees it as an occluder
and stays valid, so it darkens that surface's receivers by up to half a trilinear weight
(single-sided surfaces, the usual case, mark such points invalid). Rays start at their
point, and a ray meeting a surface within 1e-3 cells counts as meeting a back face: a point
lying on a surface (single- or double-sided) is invalid, so the receivers on it read the
points half a cell and more off it (measured on the sample shot:
FLIP 0.226 against 0.262 with rays started 1e-4 cells off their points).
The diffuse part reads V(n); the specular part V(r) at the reflection vector with the axes
blended by |r_i|^8 instead of r_i^2 (a narrower lobe), blended back towards V(n) by alpha^2.

Cost and caching
----------------
A full trace is kept on disk (``$HDFX_CACHE_DIR/dome_volume``, keyed by every item's digest,
the points, the directions and their weights): a second process on the same stage loads it
instead of tracing.
Cold: points x K rays (the default 32k points x 64 directions: 2M rays, 0.3-0.6 s with
Embree on two cores). The grid is cached by the geometry's content (per draw item a digest
of its world triangles): when items move, only the rays that pass through the old or the new
bounds of the moved items are traced again (a vectorised slab test over all rays), so a ball
rolling across the floor retraces a few percent of the rays per frame.
"""
from __future__ import annotations

import hashlib
import math

import numpy as np

INSIDE_FRACTION = 0.25
#: Texture units of the seven coefficient textures (red, green, blue x c0-3 / c4-7, then
#: c8 x 3 + validity) and of the frame (shaders/shadows.glsl HAS_DOME_VOLUME).
COEFFICIENT_UNITS = (21, 22, 23, 26, 27, 28, 29)
FRAME_UNIT = 24
FRAME_TEXELS = 9
DEFAULT_DIRECTIONS = 64
DEFAULT_MAX_CELLS = 32768
LUMA = np.array([0.2126, 0.7152, 0.0722])


def fibonacci_sphere(k: int) -> np.ndarray:
    i = np.arange(k) + 0.5
    z = 1.0 - 2.0 * i / k
    r = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    phi = math.pi * (3.0 - math.sqrt(5.0)) * i
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def volume_directions(k: int, environment=None) -> tuple[np.ndarray, np.ndarray]:
    """(K,3) unit directions towards the dome and their weights w_k (sum 1)."""
    from hdfx.passes.dome_shadows import environment_directions

    if environment is not None:
        d, w = environment_directions(k, environment)
    else:
        d = fibonacci_sphere(k)
        w = np.ones(k)
    d = np.asarray(d, np.float64)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    total = float(w.sum())
    return d, (w / total if total > 0 else np.full(k, 1.0 / k))


def direction_chroma(dirs: np.ndarray, environment=None) -> np.ndarray:
    """(K,3) each direction's dome colour over its luminance, L_c(l_k) / Y(L(l_k)) (ones for
    a textureless dome, whose colour is the same everywhere, and where Y is 0): the
    luminance weights w_k times this are the per-channel weights, so the grid holds the
    visible dome's colour too - a room open to a blue sky and closed to a brown ground is lit
    blue, which a luminance ratio applied to the whole dome's irradiance tints brown."""
    if environment is None:
        return np.ones((len(dirs), 3))
    rad = np.asarray(environment.radiance(dirs), np.float64).reshape(len(dirs), 3)
    y = rad @ LUMA
    ok = y > 1e-12
    out = np.ones((len(dirs), 3))
    out[ok] = rad[ok] / y[ok, None]
    return out


def sh_poly(d: np.ndarray) -> np.ndarray:
    """(K,9): A_l Y_lm(d) of the real order-2 spherical harmonics, with the clamped cosine's
    convolution weights A = (pi, 2pi/3, pi/4) folded in and grouped as the shader's
    polynomial E(n) = c0 + c1 y + c2 z + c3 x + c4 xy + c5 yz + c6 (3z^2 - 1) + c7 xz
    + c8 (x^2 - y^2) (Ramamoorthi & Hanrahan 2001): the coefficient vector of one direction
    d, so that sum_k w_k vis_k sh_poly(l_k) evaluated at n is the order-2 estimate of
    sum_k w_k vis_k max(n.l_k, 0)."""
    x, y, z = d[:, 0], d[:, 1], d[:, 2]
    a0, a1, a2 = math.pi, 2.0 * math.pi / 3.0, math.pi / 4.0
    k0, k1, k2, k3, k4 = 0.282095, 0.488603, 1.092548, 0.315392, 0.546274
    return np.stack([
        a0 * k0 * k0 * np.ones_like(x),
        a1 * k1 * k1 * y, a1 * k1 * k1 * z, a1 * k1 * k1 * x,
        a2 * k2 * k2 * x * y, a2 * k2 * k2 * y * z, a2 * k3 * k3 * (3 * z * z - 1),
        a2 * k2 * k2 * x * z, a2 * k4 * k4 * (x * x - y * y)], axis=1)


def grid_for(bounds: np.ndarray, max_cells: int) -> tuple[np.ndarray, float, tuple]:
    """(origin of point (0,0,0), cell size, dims (nx, ny, nz)) covering ``bounds`` with one
    cell of margin and at most ``max_cells`` points."""
    lo, hi = np.asarray(bounds[0], float), np.asarray(bounds[1], float)
    ext = np.maximum(hi - lo, 1e-3)
    cell = float(np.cbrt(np.prod(ext) / max_cells))
    for _ in range(20):
        dims = tuple(int(x) for x in np.ceil(ext / cell).astype(int) + 3)
        if np.prod(dims) <= max_cells:
            break
        cell *= 1.05
    origin = lo - cell
    return origin, cell, dims


def ray_hits_boxes(o: np.ndarray, d: np.ndarray, boxes: list[np.ndarray]) -> np.ndarray:
    """(P,K) bool, conservative: the ray from point p along direction k passes within the
    bounding sphere of one of the (2,3) boxes (one (P,3) x (3,K) product per box, float32).
    ``o`` (P,3), ``d`` (K,3) unit."""
    out = np.zeros((len(o), len(d)), bool)
    o32, d32 = o.astype(np.float32), d.astype(np.float32)
    for box in boxes:
        c = (0.5 * (box[0] + box[1])).astype(np.float32)
        r2 = np.float32((0.5 * np.linalg.norm(box[1] - box[0]) * 1.001 + 1e-6) ** 2)
        cp = c[None, :] - o32                                   # (P,3)
        cp2 = np.einsum("ij,ij->i", cp, cp)[:, None] - r2       # (P,1)
        along = cp @ d32.T                                      # (P,K)
        out |= ((along > 0.0) & (along * along >= cp2)) | (cp2 <= 0.0)
    return out


class FlatCache(dict):
    """``flatten_positions``' memory between calls: digest -> item data (the items that did
    not change keep theirs), and the draw items' versions and result of the last call, so a
    call after a change digests and transforms only the items whose instance rows or points
    changed since (the draw items' change log, index/draw_items.py), not every item again."""

    def __init__(self) -> None:
        super().__init__()
        self.items = None           # the DrawItems of the last call
        self.layout_version = None
        self.data_version = None
        self.out: dict = {}
        self.digested = 0           # items digested by the last call (what it cost)


def _flatten_item(draw_items, i: int, cache: dict):
    """(digest, world triangles, unit geometric normals, world bounds, double-sided) of item
    ``i``, or None when it has no triangles or no invertible instance."""
    mesh = draw_items.meshes[i]
    geo = mesh.geometry
    first, count = int(draw_items.item_first[i]), int(draw_items.item_count[i])
    t0, tc = int(draw_items.item_tri_first[i]), int(draw_items.item_tri_count[i])
    if tc == 0 or count == 0:
        return None
    models = draw_items.models[first:first + count]
    h = hashlib.sha1(np.ascontiguousarray(models).tobytes())
    h.update(np.ascontiguousarray(geo.positions).tobytes())
    h.update(np.ascontiguousarray(geo.triangles[t0:t0 + tc]).tobytes())
    h.update(repr((i, bool(mesh.double_sided))).encode())
    key = h.digest()
    got = cache.get(key)
    if got is not None:
        return got
    tris = geo.triangles[t0:t0 + tc].astype(np.int64)
    with np.errstate(invalid="ignore"):
        vol = np.linalg.det(models[:, :3, :3])
    m = models[np.isfinite(vol) & (vol != 0.0)]
    if len(m) == 0:
        return None
    rot = m[:, :3, :3]
    det = np.sign(np.linalg.det(rot))
    p = geo.positions[tris].astype(np.float64)
    wp = np.einsum("cij,tkj->ctki", rot, p) + m[:, None, None, :3, 3]
    g = np.cross(wp[:, :, 1] - wp[:, :, 0], wp[:, :, 2] - wp[:, :, 0]) * det[:, None, None]
    g /= np.maximum(np.linalg.norm(g, axis=-1, keepdims=True), 1e-300)
    wp = wp.reshape(-1, 3, 3)
    wp = np.where(np.isfinite(wp).all(axis=(1, 2))[:, None, None], wp, 0.0)
    q = wp.reshape(-1, 3)
    return (key, wp, g.reshape(-1, 3), np.stack([q.min(0), q.max(0)]), bool(mesh.double_sided))


def flatten_positions(draw_items, cache: dict | None = None) -> dict:
    """Per draw item i: (digest, world triangles (T,3,3), unit geometric normals (T,3),
    world bounds (2,3), double-sided) - the triangles the grid is traced against, as
    reference/scene.py ``flatten`` builds them but without the shading attributes. The
    digest covers the item's mesh points and triangles and its instance transforms;
    ``cache`` (digest -> data; a ``FlatCache`` also remembers the last call) keeps the items
    that did not change from one call to the next, so only moved or edited items are
    transformed again - and with a ``FlatCache`` on the same layout only the items the draw
    items' change log names are digested again (the others cost nothing per call)."""
    cache = {} if cache is None else cache
    flat = cache if isinstance(cache, FlatCache) else None
    todo = range(len(draw_items.meshes))
    out: dict = {}
    if flat is not None and flat.items is draw_items \
            and flat.layout_version == draw_items.layout_version:
        got = draw_items.changed_slots_since(flat.data_version)
        if got is not None:                 # else: unknown, every item again
            todo = [int(x) for x in np.unique(draw_items.instance_item[got[1]])]
            skip = set(todo)
            out = {i: d for i, d in flat.out.items() if i not in skip}
    keep = {d[0]: d for d in out.values()}
    for i in todo:
        got = _flatten_item(draw_items, i, cache)
        if got is not None:
            keep[got[0]] = got
            out[i] = got
    out = dict(sorted(out.items()))
    cache.clear()
    cache.update(keep)
    if flat is not None:
        flat.items, flat.out, flat.digested = draw_items, out, len(todo)
        flat.layout_version = draw_items.layout_version
        flat.data_version = draw_items.data_version
    return out


class _Part:
    """An Embree scene of some items' triangles, with their normals and sidedness; built on
    its first trace (a grid loaded from the disk cache traces nothing until an item moves,
    and the build is ~70 ms of a warm start on the sample shot)."""

    def __init__(self, data: list) -> None:
        self._data = data or None
        self._scene = None

    @property
    def scene(self):
        if self._data is not None:
            from hdfx.reference.scene import _embree

            data, self._data = self._data, None
            tris = np.concatenate([d[1] for d in data]).astype(np.float32)
            self.normals = np.concatenate([d[2] for d in data])
            self.double_sided = np.concatenate([np.full(len(d[1]), d[4]) for d in data])
            rtcore_scene, TriangleMesh = _embree()
            self._scene = rtcore_scene.EmbreeScene()
            TriangleMesh(self._scene, tris)
        return self._scene

    @property
    def empty(self) -> bool:
        return self._data is None and self._scene is None

    def trace(self, o32: np.ndarray, d32: np.ndarray, k: np.ndarray, dirs: np.ndarray,
              touch: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t or inf, hit, inside) per ray (``o32``/``d32`` float32 origins and directions,
        ``k`` each ray's index into ``dirs``, the float64 directions the facing test uses);
        inside: a back face of a single-sided triangle met first, or any surface met within
        ``touch`` (the point lies on it). The facing test runs on the hits only."""
        n = len(o32)
        if n == 0 or self.scene is None:
            return np.full(n, np.inf), np.zeros(n, bool), np.zeros(n, bool)
        r = self.scene.run(o32, d32, output=1)
        tri = r["primID"]
        hit = tri >= 0
        t = np.where(hit, r["tfar"].astype(np.float64), np.inf)
        hi = np.flatnonzero(hit)
        back = np.zeros(n, bool)
        back[hi] = np.sum(self.normals[tri[hi]] * dirs[k[hi]], -1) > 0.0
        return t, hit, back | (hit & (t < touch))


class VolumeUpdate:
    """``DomeVolume.update`` running on a worker thread (``DomeVolume.start``). The trace
    needs no GL: Embree's ``run`` releases the GIL, so it proceeds while the calling thread
    draws (moderngl keeps the GIL inside a draw; the worker then waits only for its numpy
    steps between the traced chunks). ``join`` waits for it and re-raises its error."""

    def __init__(self, vol: "DomeVolume", items: dict, environment, env_key,
                 threaded: bool = True) -> None:
        import threading

        self.vol = vol
        self.changed = False
        self.wait_ms = 0.0          # how long ``join`` waited (0: the trace was hidden)
        self._error: BaseException | None = None
        self._thread = None
        if not threaded:            # the sequential path (DomeVolume.threaded = False)
            self._run(items, environment, env_key)
            return
        self._thread = threading.Thread(target=self._run, args=(items, environment, env_key),
                                        name="hdfx-dome-volume", daemon=True)
        self._thread.start()

    def _run(self, items, environment, env_key) -> None:
        try:
            self.changed = self.vol.update(items, environment, env_key)
        except BaseException as exc:        # re-raised on the calling thread by join
            self._error = exc

    def join(self) -> bool:
        """True when the grid's values changed (upload them)."""
        import time

        if self._thread is not None:
            t0 = time.perf_counter()
            self._thread.join()
            self.wait_ms = (time.perf_counter() - t0) * 1e3
            self._thread = None
        if self._error is not None:
            err, self._error = self._error, None
            raise err
        return bool(self.changed)


class DomeVolume:
    """The traced grid and its GL textures (created on the engine's context)."""

    threaded = True     # ``start`` traces on a worker thread (False: in line, as before)

    def __init__(self, directions: int = DEFAULT_DIRECTIONS,
                 max_cells: int = DEFAULT_MAX_CELLS) -> None:
        self.k = int(directions)
        self.max_cells = int(max_cells)
        self.key = None             # (grid, directions) the rays were traced for
        self.item_digest: dict = {}
        self.item_bounds: dict = {}
        self.vis = None             # (P,K) bool visible
        self.back = None            # (P,K) bool ray met a back face first
        self.points = None
        self.chroma = None          # (K,3) direction_chroma
        self.grid = None
        self.textures = None
        self.rays_traced = 0        # last update
        self.flat_cache = FlatCache()   # flatten_positions' per-item triangles
        self.item_digest: dict = {}
        self.item_bounds: dict = {}
        self.dynamic: set = set()   # items that moved since the grid was traced
        self.static = self.moving = None
        self.packed = None          # (2, P, 4) float16 texels of the two textures
        self.changed = None         # points the last update traced again (None: all)
        self.last_ms = 0.0

    # ------------------------------------------------------------- CPU part
    def start(self, items: dict, environment, env_key) -> VolumeUpdate:
        """``update`` on a worker thread; nothing else may touch this object until the
        returned handle's ``join``."""
        return VolumeUpdate(self, items, environment, env_key, self.threaded)

    def update(self, items: dict, environment, env_key) -> bool:
        """Trace what changed since the last call (``items``: flatten_positions); True when
        the grid's values changed. Items that have moved once are kept in a second, small
        Embree scene rebuilt per update; the static scene is built again only when an item
        leaves it."""
        import time

        t0 = time.perf_counter()
        boxes = {i: d[3] for i, d in items.items()}
        if not boxes:
            return False
        bounds = np.stack([np.min([b[0] for b in boxes.values()], 0),
                           np.max([b[1] for b in boxes.values()], 0)])
        grid = self.grid
        if grid is None or not self._covers(bounds):
            grid = grid_for(bounds, self.max_cells)
        key = (grid[0].tobytes(), grid[1], grid[2], self.k, env_key)
        digests = {i: d[0] for i, d in items.items()}
        if key != self.key:
            origin, cell, dims = grid
            nx, ny, nz = dims
            iz, iy, ix = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx),
                                     indexing="ij")
            self.points = origin + cell * np.stack([ix, iy, iz], -1).reshape(-1, 3)
            self.dirs, self.weights = volume_directions(self.k, environment)
            self.chroma = direction_chroma(self.dirs, environment)
            self.grid, self.key = grid, key
            self.dynamic = set()
            self.static = _Part(list(items.values()))
            self.static_digest = dict(digests)
            self.moving = _Part([])
            rows = np.ones((len(self.points), self.k), bool)
            full = True
            self.packed = None
            disk = self._disk_path(digests)
            if disk is not None and self._load(disk, rows.shape):
                self.item_digest, self.item_bounds = digests, boxes
                self.rays_traced, self.changed = 0, None
                self.last_ms = (time.perf_counter() - t0) * 1e3
                return True
        else:
            moved = {h for h, dg in digests.items() if self.item_digest.get(h) != dg}
            moved |= {h for h in self.item_digest if h not in digests}
            if not moved:
                self.rays_traced = 0
                self.last_ms = (time.perf_counter() - t0) * 1e3
                return False
            if moved - self.dynamic:           # an item leaves the static scene (once)
                self.dynamic |= moved
                self.static = _Part([d for i, d in items.items() if i not in self.dynamic])
            self.moving = _Part([d for i, d in items.items() if i in self.dynamic])
            near = []
            for h in moved:           # the union of the old and the new bounds
                bs = [b for b in (boxes.get(h), self.item_bounds.get(h)) if b is not None]
                near.append(np.stack([np.min([b[0] for b in bs], 0),
                                      np.max([b[1] for b in bs], 0)]))
            rows = ray_hits_boxes(self.points, self.dirs, near)
            full = False
        self._trace(rows)
        if full:
            self._save(self._disk_path(digests))
        self.item_digest, self.item_bounds = digests, boxes
        self.rays_traced = int(rows.sum())
        self.changed = None if full else np.flatnonzero(rows.any(1))
        self.last_ms = (time.perf_counter() - t0) * 1e3
        return True

    def _disk_path(self, digests: dict) -> str | None:
        """$HDFX_CACHE_DIR/dome_volume/<key>.npz: the traced grid of this geometry (every
        item's digest), these points and these directions and weights (so the dome's map and
        orientation), for the next process (a farm node's next task, the next session)."""
        import os

        from hdfx.gl.context import cache_dir

        h = hashlib.sha1(repr(sorted((k, v.hex()) for k, v in digests.items())).encode())
        for a in (self.grid[0], np.asarray(self.grid[2]), self.dirs, self.weights):
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(repr((self.grid[1], INSIDE_FRACTION, 1)).encode())
        try:
            return os.path.join(str(cache_dir()), "dome_volume", h.hexdigest() + ".npz")
        except Exception:       # pragma: no cover - no usable cache folder
            return None

    def _load(self, path: str, shape) -> bool:
        import os

        if not os.path.exists(path):
            return False
        try:
            z = np.load(path)
            n = shape[0] * shape[1]
            vis = np.unpackbits(z["vis"])[:n].astype(bool).reshape(shape)
            back = np.unpackbits(z["back"])[:n].astype(bool).reshape(shape)
        except Exception:       # a damaged entry: trace again (and overwrite it)
            return False
        self.vis, self.back = vis, back
        return True

    def _save(self, path: str | None) -> None:
        import os

        if path is None:
            return
        try:
            os.makedirs(os.path.dirname(path), exist_ok=True)
            tmp = f"{path}.{os.getpid()}.tmp.npz"
            np.savez_compressed(tmp, vis=np.packbits(self.vis), back=np.packbits(self.back))
            os.replace(tmp, path)
        except OSError:         # a read-only cache: keep it in memory only
            pass

    def _covers(self, bounds) -> bool:
        """The current grid still holds ``bounds`` (with half a cell to spare): geometry
        moving inside it keeps the grid, and only its rays are traced again."""
        origin, cell, dims = self.grid
        hi = origin + cell * (np.asarray(dims) - 1)
        return bool(np.all(bounds[0] >= origin + 0.5 * cell) and
                    np.all(bounds[1] <= hi - 0.5 * cell))

    def _trace(self, rows: np.ndarray) -> None:
        """Trace the rays ``rows`` (P,K) marks. A full grid (every ray) is made in float32
        by repeating the points and tiling the directions, in chunks of whole points, with
        no (P*K)-long index arrays; an empty scene of moved items is not traced at all."""
        if self.vis is None or self.vis.shape != rows.shape:
            self.vis = np.ones(rows.shape, bool)
            self.back = np.zeros(rows.shape, bool)
        n_p, n_k = rows.shape
        full = bool(rows.all())
        if full:
            n = n_p * n_k
        else:
            p_idx, k_idx = np.nonzero(rows)
            n = len(p_idx)
        if n == 0:
            return
        pts32 = self.points.astype(np.float32)
        dirs32 = self.dirs.astype(np.float32)
        vis = np.empty(n, bool)
        back = np.empty(n, bool)
        touch = 1e-3 * self.grid[1]
        moving = not self.moving.empty
        chunk = max(1, (1 << 20) // n_k) * n_k
        k_all = np.tile(np.arange(n_k), chunk // n_k) if full else None
        for s in range(0, n, chunk):
            e = min(n, s + chunk)
            if full:
                p0, p1 = s // n_k, e // n_k
                oc = np.repeat(pts32[p0:p1], n_k, axis=0)
                dc = np.tile(dirs32, (p1 - p0, 1))
                kc = k_all[:e - s]
            else:
                kc = k_idx[s:e]
                oc, dc = pts32[p_idx[s:e]], dirs32[kc]
            t1, _h1, b1 = self.static.trace(oc, dc, kc, self.dirs, touch)
            if moving:
                t2, _h2, b2 = self.moving.trace(oc, dc, kc, self.dirs, touch)
                t = np.minimum(t1, t2)
                b1 = np.where(t2 < t1, b2, b1)
            else:
                t = t1
            back[s:e] = b1
            vis[s:e] = ~np.isfinite(t)
        if full:
            self.vis[:] = vis.reshape(n_p, n_k)
            self.back[:] = back.reshape(n_p, n_k)
        else:
            self.vis[p_idx, k_idx] = vis
            self.back[p_idx, k_idx] = back

    def sh(self, points: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """((P,3,9) per colour channel the occluded irradiance's order-2 SH as the shader
        evaluates it, (P,) validity) of the module docstring (of ``points`` only when given:
        the rows an update traced again)."""
        vis = self.vis if points is None else self.vis[points]
        back = self.back if points is None else self.back[points]
        coef = np.einsum("pk,ckj->pcj", vis.astype(np.float32), self.basis)   # (P,3,9)
        valid = (back.mean(1) <= INSIDE_FRACTION).astype(np.float32)
        return coef, valid

    @property
    def basis(self) -> np.ndarray:
        """(3,K,9) per colour channel c: w_k chroma_kc A_l Y_lm(l_k), in the shader's
        polynomial form."""
        chroma = self.chroma if self.chroma is not None else np.ones((len(self.dirs), 3))
        w = self.weights[None, :] * chroma.T                    # (3,K)
        return (w[:, :, None] * sh_poly(self.dirs)[None]).astype(np.float32)

    # ------------------------------------------------------------- GL part
    def upload(self, ctx) -> dict:
        """Texture unit -> texture: the per-channel SH coefficients in 21, 22 (red c0-3,
        c4-7), 23, 26 (green), 27, 28 (blue) and 29 (c8 of red, green, blue, validity), 24
        the grid frame and the unoccluded dome's coefficients (16-19 are the deferred
        lighting pass's G-buffer, 20 the LTC table, 25 the tile masks)."""
        nx, ny, nz = self.grid[2]
        if self.packed is None or self.changed is None:
            c, valid = self.sh()
            self.packed = np.zeros((7, len(c), 4), np.float16)
            rows = slice(None)
        else:
            rows = self.changed
            c, valid = self.sh(rows)
        cv = c * valid[:, None, None]
        for ch in range(3):
            self.packed[2 * ch, rows] = cv[:, ch, 0:4]
            self.packed[2 * ch + 1, rows] = cv[:, ch, 4:8]
        self.packed[6, rows, 0:3] = cv[:, :, 8]
        self.packed[6, rows, 3] = valid
        frame = np.zeros((1, FRAME_TEXELS, 4), np.float32)
        frame[0, 0, :3], frame[0, 0, 3] = self.grid[0], self.grid[1]
        frame[0, 1, :3] = 1.0 / np.array([nx, ny, nz], np.float64)
        full = self.basis.sum(1)                    # (3,9) every direction visible
        for ch in range(3):
            frame[0, 2 + 2 * ch], frame[0, 3 + 2 * ch] = full[ch, 0:4], full[ch, 4:8]
        frame[0, 8, :3] = full[:, 8]
        data = [self.packed[i].tobytes() for i in range(len(self.packed))]
        if self.textures is None or self.textures[0].size != (nx, ny, nz):
            self.release()
            texs = []
            for b in data:
                t = ctx.texture3d((nx, ny, nz), 4, b, dtype="f2")
                t.repeat_x = t.repeat_y = t.repeat_z = False
                texs.append(t)
            f = ctx.texture((FRAME_TEXELS, 1), 4, frame.tobytes(), dtype="f4")
            f.filter = (ctx.NEAREST, ctx.NEAREST)
            self.textures = (*texs, f)
        else:
            for t, b in zip(self.textures[:-1], data):
                t.write(b)
            self.textures[-1].write(frame.tobytes())
        return self.bindings()

    def bindings(self) -> dict:
        if self.textures is None:
            return {}
        out = dict(zip(COEFFICIENT_UNITS, self.textures[:-1]))
        out[FRAME_UNIT] = self.textures[-1]
        return out

    def release(self) -> None:
        if self.textures is not None:
            for t in self.textures:
                t.release()
        self.textures = None
