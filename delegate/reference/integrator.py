"""The reference renderer: unbiased Monte Carlo over the synced scene, on Embree.

Per pixel sample (stratified jitter, seeded): a camera ray; at each surface it meets,
stochastic transparency decides between passing through (probability 1 - alpha: cut-outs,
translucency, back faces of single-sided meshes, which the GL path culls) and shading the
surface with the opacity weights divided by alpha - unbiased for the GL path's
premultiplied "over" composite. A shaded point gets every light by next-event estimation
(the emitter's own sampling) and by one BRDF-sampled ray, combined with the power heuristic
(delta lights: light sampling only); shadow rays are traced exactly (cut-outs and
translucent occluders transmit, ShadowAPI colour / distance / falloff applied, shadow
linking: only the light's casters occlude) and light linking drops unlinked lights.

``bounces = 1`` is the GL effects' transport (direct light only, emission seen directly,
the dome's occlusion traced; translucent surfaces straight-through, as the GL composite).
More bounces continue the path along the BRDF sample (interreflections, mirror reflections;
emissive surfaces then light others) and refract through translucent surfaces.

Refraction (bounces > 1)
------------------------
The UsdPreviewSurface spec (v2.5) says of ``opacity``: "When opacity is 1.0 then the gprim
is fully opaque, if it is smaller than 1.0 then the prim is translucent, when it is 0 the
gprim is transparent. Note that even a fully transparent object still receives lighting as,
for example, perfectly clear glass still has a specular response", and of ``ior``: "Index of
Refraction to be used for translucent objects". So a translucent surface (opacity < 1,
opacityMode "transparent", no opacityThreshold; ``Shading.glass``) is read as a stochastic
mix: with probability ``opacity`` the surface as the GL path shades it (every lobe of
``brdf.py``, weights 1: the translucency is no longer a composite), with ``1 - opacity`` a
clear interface of index ``ior`` (``sampling.translucent_sample``): GGX reflection and the
rough dielectric BTDF of Walter et al. 2007 with the material's roughness, split by the
exact Fresnel, total internal reflection included. In expectation the BSDF is
``opacity * f_surface + (1 - opacity) * f_glass``: the transmitted weight is ``(1 - opacity)
(1 - metallic) (1 - F)``, the specular reflection stays weighted 1 as in the GL composite
(``opacity`` of it Schlick's, ``1 - opacity`` the exact Fresnel the transmission pairs with,
so a clear dielectric conserves energy exactly), and diffuse and emission keep their weight
``opacity``. Roughness: ``brdf``'s alpha mapping, the floor (roughness <= 0.045) being a
perfectly smooth interface (``sampling.is_smooth``). The spec says besides that "the
transmissive lobe (if any) always assumes roughness 0.0"; here, deliberately, the
transmission is as rough as the reflection (Walter's BTDF), as frosted glass is authored.

Media are entered and left by the geometric normal's side: a ray meeting the front of a
closed mesh (every welded edge shared by two triangles) goes from index 1 into ``ior``, the
back of one leaves it (so back faces of single-sided refracting closed meshes are not
culled here); there are no nested media. An open mesh (a plane) is a thin sheet: the same
reflection, transmission straight through, not bent. A glass event counts as a bounce:
seeing through a closed object takes two, so ``--bounces 3`` is the least that shows what
lies behind a glass and lights it directly.

Glass events do no next-event estimation: the sampled ray collects the UsdLux emitters it
meets before any surface (weight 1; delta lights are never met), and continues. Shadow rays
keep their treatment - translucent occluders transmit, unbent: caustics are not sampled by
NEE - with one change that keeps the two estimators apart: the glass part transmits
``(1 - opacity) (1 - F)`` instead of ``1 - opacity`` (``_glass_reflectance``). A path that
left a shaded point collects no emitter while its glass events since have all been
transmissions (the shadow ray counted that light, straight), and collects again once one
reflects (light the shadow ray's ``1 - F`` left out). Without the ``F`` a white furnace with
a half-opaque white glass sphere gained energy (1.13 at 8 bounces, growing); with it it
converges to 1 from below. Surfaces seen through glass are found by the paths as usual.
Light linking applies to emitters collected at a glass event by the glass's item; shadow
linking and ShadowAPI do not apply to them (the ray stops at the first surface), nor does
``occlusion``. A glass event met by a camera ray covers its pixel (alpha 1). Near
silhouettes a sampled direction on the wrong side of the facet is mirrored across it
(``_keep_side``); paths may pass ``MAX_SEGMENTS`` surfaces besides their bounces.

Work is split into tiles x passes; each unit draws from its own generator seeded by
(seed, pass, tile), so images are identical whatever the thread count. Passes run until
``spp`` or the time budget is reached.
"""
from __future__ import annotations

import math
import time as _time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from hdfx.materials import sampling
from hdfx.materials.brdf import SurfaceParams, evaluate_lobes, safe_normalize
from hdfx.reference.emitters import FAR, Emitter, build_emitters
from hdfx.reference.scene import FlatScene, flatten
from hdfx.reference.surface import Hits, MaterialEvaluator, Shading

TILE = 32
MAX_SEGMENTS = 24          # surfaces a path may pass through (plus its bounces)
MAX_OCCLUDERS = 16         # translucent / unlinked occluders a shadow ray may cross


@dataclass
class ReferenceStats:
    spp: int
    passes: int
    rays: int
    ms: float
    triangles: int
    threads: int


def _sub(params: SurfaceParams, sel: np.ndarray) -> SurfaceParams:
    """The rows ``sel`` of a per-hit SurfaceParams."""
    kw = {}
    for k, v in params.__dict__.items():
        kw[k] = v if isinstance(v, str) or np.ndim(v) == 0 else np.asarray(v)[sel]
    return SurfaceParams(**kw)


class ReferenceRenderer:
    """Renders an :class:`hdfx.engine.Engine`'s synced scene on the CPU.

    The engine does the syncing (the same render index the GL passes draw); nothing here
    reads USD. ``render`` returns an ``hdfx.engine.Frame`` like ``Engine.render``."""

    def __init__(self, engine, bounces: int = 1, threads: int = 2) -> None:
        if bounces < 1:
            raise ValueError("bounces must be at least 1")
        self.engine = engine
        self.bounces = int(bounces)
        self.threads = max(1, int(threads))
        self._flat: FlatScene | None = None
        self._flat_key = None
        self._closed: dict[str, tuple] = {}
        self.stats: ReferenceStats | None = None

    def _closed_items(self, items, opaque_item: np.ndarray) -> np.ndarray:
        """Per draw item (+1 for the miss row): its mesh is closed (refraction enters and
        leaves it) rather than a sheet. Only items that can be translucent are looked at; the
        answer is kept per mesh until its geometry object changes."""
        out = np.ones(len(items.meshes) + 1, bool)
        for i, mesh in enumerate(items.meshes):
            if opaque_item[i]:
                continue
            geo = mesh.geometry
            held = self._closed.get(mesh.path)
            if held is None or held[0] is not geo:
                held = (geo, _is_closed(geo))
                self._closed[mesh.path] = held
            out[i] = held[1]
        return out

    # ------------------------------------------------------------------ scene
    def _scene(self) -> FlatScene:
        items = self.engine.index.draw_items
        key = (items.layout_version, items.data_version)
        if self._flat is None or key != self._flat_key:
            self._flat = flatten(items)
            self._flat_key = key
        return self._flat

    def _environment_of(self, light):
        """The dome's environment (full-resolution map, world orientation) as the engine
        prepares it for the GL path: the same texture, format and pole axis."""
        fn = getattr(self.engine, "_dome_environment", None)
        file = light.state.params.get("inputs:texture:file")
        if fn is None or not getattr(file, "path", ""):
            return None
        tex, _note = fn(light, False)
        return None if tex is None else tex.environment

    def _texture_of(self, light):
        """A rect light's texture:file at full resolution (linear, RGBA), or None."""
        from hdfx.textures.loader import TextureError, TextureRequest, load, to_rgba

        file = light.state.params.get("inputs:texture:file")
        if not getattr(file, "path", ""):
            return None
        try:
            img = load(TextureRequest(file.path, self.engine.delegate.layer_of(
                light.path, "inputs:texture:file"), "auto"))
        except TextureError as exc:
            self.engine.delegate.warn(f"{light.path}: {exc}; the reference emits its colour")
            return None
        if isinstance(img, dict):
            return None
        return to_rgba(img.pixels)

    def _links(self, emitters: list[Emitter], items) -> tuple[list, list]:
        """Per emitter: which draw items it lights and which cast its shadow (None: all)."""
        lights = {p.path: p for p in self.engine.index.prims_of(type(self)._light_type())}
        paths = [m.path for m in items.meshes]
        pairs = [lights[em.path].linked(paths) if em.path in lights else (None, None)
                 for em in emitters]
        return [p[0] for p in pairs], [p[1] for p in pairs]

    @staticmethod
    def _light_type():
        from hdfx.index.prims import Light
        return Light

    # ------------------------------------------------------------------ render
    def render(self, time: float | None = None, camera=None, width: int | None = None,
               height: int | None = None, spp: int = 16, seed: int = 0,
               time_budget: float | None = None, crop: tuple | None = None,
               aovs: tuple[str, ...] = ("color",), spp_per_pass: int = 4):
        from hdfx.engine import REBUILT_KEYS, Frame

        eng = self.engine
        t0 = _time.perf_counter()
        _report, t = eng.sync(time)
        cam, w, h = eng._camera(camera, width, height)
        flat = self._scene()
        items = eng.index.draw_items
        lights = list(eng.index.prims_of(self._light_type()))
        emitters = build_emitters(lights, cam.view, eng.settings.headlight,
                                  self._environment_of, eng.delegate.warn, self._texture_of)
        lit, casters = self._links(emitters, items)
        evaluator = MaterialEvaluator(eng.index, eng.delegate.warn)
        materials = list(items.item_material)
        nets = [evaluator.network(m) for m in materials]
        opaque_item = np.array([
            not mesh.translucent and net.input("opacity").is_constant
            and float(net.input("opacity").value[0]) >= 1.0
            and float(net.input("opacityThreshold").value[0]) <= 0.0
            for mesh, net in zip(items.meshes, nets)] + [True], bool)
        diag = 1.0 if flat.bounds is None else float(np.linalg.norm(flat.bounds[1] -
                                                                    flat.bounds[0]))
        closed = (self._closed_items(items, opaque_item) if self.bounces > 1
                  else np.ones(len(opaque_item), bool))
        ctx = _Context(flat, emitters, lit, casters, evaluator, materials, opaque_item,
                       ~np.asarray([m.double_sided for m in items.meshes] + [True], bool),
                       self.bounces, 1e-6 * max(diag, 1e-6), eng.settings.dome_visible,
                       cam.exposure_scale, closed)
        x0, y0, x1, y1 = _crop_pixels(crop, w, h)
        tiles = [(ty, min(ty + TILE, y1), tx, min(tx + TILE, x1))
                 for ty in range(y0, y1, TILE) for tx in range(x0, x1, TILE)]
        inv_vp = np.linalg.inv(cam.projection @ cam.view)
        accum = np.zeros((h, w, 4))
        done_spp = 0
        passes = 0
        rays = [0]
        per = max(1, int(spp_per_pass))
        with ThreadPoolExecutor(self.threads) as pool:
            while done_spp < spp:
                n = min(per, spp - done_spp)
                jobs = [pool.submit(self._tile, ctx, inv_vp, w, h, tile, n, seed, passes, k,
                                    done_spp, spp) for k, tile in enumerate(tiles)]
                for job, (ya, yb, xa, xb) in zip(jobs, tiles):
                    px, nr = job.result()
                    accum[ya:yb, xa:xb] += px
                    rays[0] += nr
                done_spp += n
                passes += 1
                if time_budget is not None and _time.perf_counter() - t0 >= time_budget:
                    break
        color = (accum / max(done_spp, 1)).astype(np.float32)
        # The GL path's store clamp (shaders/safe_math.glsl): colour beyond fp16 would be
        # written to a half EXR as Inf.
        color[..., :3] = np.clip(color[..., :3], 0.0, 65000.0)
        out = {"color": color}
        if any(a in aovs for a in ("depth", "normal", "primId")):
            out.update(self._aovs(ctx, inv_vp, w, h, cam))
        ms = (_time.perf_counter() - t0) * 1e3
        self.stats = ReferenceStats(done_spp, passes, rays[0], ms, flat.triangle_count,
                                    self.threads)
        aov_out = {a: out[a] for a in ("color", "depth", "normal", "primId") if a in aovs
                   or a == "color"}
        return Frame(time=t, camera=cam, width=w, height=h, aovs=aov_out,
                     ms={"total": ms, "draw": ms},
                     rebuilt={k: 0 for k in REBUILT_KEYS}, counters={
                         "reference_spp": done_spp, "reference_rays": rays[0]})

    def _tile(self, ctx, inv_vp, w, h, tile, n, seed, pass_index, tile_index, first, total):
        ya, yb, xa, xb = tile
        rng = np.random.default_rng([int(seed), int(pass_index), int(tile_index)])
        th, tw = yb - ya, xb - xa
        ys, xs = np.mgrid[ya:yb, xa:xb]
        ys = np.repeat(ys.ravel(), n)
        xs = np.repeat(xs.ravel(), n)
        # Stratified jitter: sample k of ``total`` falls in stratum k of a sqrt grid.
        side = max(1, int(math.isqrt(total)))
        k = np.tile(np.arange(first, first + n), th * tw) % (side * side)
        jit = rng.random((len(xs), 2))
        jx = ((k % side) + jit[:, 0]) / side
        jy = ((k // side) + jit[:, 1]) / side
        o, d = _camera_rays(inv_vp, (xs + jx) / w, (ys + jy) / h)
        rgba, nrays = ctx.radiance(o, d, rng)
        px = rgba.reshape(th, tw, n, 4).sum(axis=2)
        return px, nrays

    def _aovs(self, ctx, inv_vp, w, h, cam) -> dict:
        ys, xs = np.mgrid[0:h, 0:w]
        o, d = _camera_rays(inv_vp, (xs.ravel() + 0.5) / w, (ys.ravel() + 0.5) / h)
        depth = np.zeros(len(o))
        normal = np.zeros((len(o), 3))
        prim = np.full(len(o), -1, np.int64)
        alive = np.arange(len(o))
        oo, travelled = o.copy(), np.zeros(len(o))
        for _ in range(MAX_SEGMENTS):
            if len(alive) == 0:
                break
            tri, t, u, v = ctx.flat.trace(oo[alive], d[alive])
            hit = tri >= 0
            alive, tri, t, u, v = alive[hit], tri[hit], t[hit], u[hit], v[hit]
            if len(alive) == 0:
                break
            hits = ctx.hits(tri, u, v, d[alive])
            sh = ctx.evaluator.evaluate(hits, ctx.materials)
            stop = (sh.alpha > 0) & ~(ctx.culled(tri, hits))
            s = alive[stop]
            depth[s] = travelled[s] + t[stop]
            normal[s] = sh.normal[stop]
            prim[s] = ctx.flat.prim_id[tri[stop]]
            go = ~stop
            step = t[go] + ctx.eps(oo[alive[go]])
            travelled[alive[go]] += step
            oo[alive[go]] += d[alive[go]] * step[:, None]
            alive = alive[go]
        # Camera distance: the rays start on the near plane.
        cam_pos = cam.position
        pts = o + d * depth[:, None]
        dist = np.where(depth > 0, np.linalg.norm(pts - cam_pos, axis=-1), 0.0)
        return {"depth": dist.reshape(h, w, 1).astype(np.float32),
                "normal": normal.reshape(h, w, 3).astype(np.float32),
                "primId": prim.reshape(h, w, 1).astype(np.int32)}


def _crop_pixels(crop, w, h):
    if crop is None:
        return 0, 0, w, h
    x0, y0, x1, y1 = (float(c) for c in crop)
    if not (0.0 <= x0 < x1 <= 1.0 and 0.0 <= y0 < y1 <= 1.0):
        raise ValueError(f"crop window {crop} must be x0,y0,x1,y1 within [0,1] with x0<x1, "
                         f"y0<y1 (fractions of the image, y down)")
    return (int(math.floor(x0 * w)), int(math.floor(y0 * h)), int(math.ceil(x1 * w)),
            int(math.ceil(y1 * h)))


def _is_closed(geo) -> bool:
    """Whether every edge of the mesh's triangles, welded by position (the face-vertex rows
    repeat shared points), is shared by exactly two triangles: a closed surface that bounds a
    medium. Degenerate edges are skipped."""
    if geo is None or len(geo.triangles) == 0:
        return False
    pos = np.asarray(geo.positions, np.float64)
    finite = np.isfinite(pos).all(axis=1)
    if not finite.any():
        return False
    size = float(np.max(np.ptp(pos[finite], axis=0)))
    key = np.round(np.where(finite[:, None], pos, 0.0) / max(size * 1e-7, 1e-30))
    _, vid = np.unique(key.astype(np.int64), axis=0, return_inverse=True)
    t = vid.reshape(-1)[np.asarray(geo.triangles, np.int64)]
    e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    e = np.sort(e[e[:, 0] != e[:, 1]], axis=1)
    if len(e) == 0:
        return False
    _, counts = np.unique(e, axis=0, return_counts=True)
    return bool(np.all(counts == 2))


def _facing(n: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The shading normal bent just above the viewer's horizon where a smooth normal of a
    tessellated silhouette turns away from it (the BSDF samplers need n.v > 0)."""
    nv = np.sum(n * v, -1)
    fix = nv < 1e-3
    if not fix.any():
        return n
    n = n.copy()
    n[fix], _ = safe_normalize(n[fix] + v[fix] * (1e-3 - nv[fix])[:, None], v[fix])
    return n


def _keep_side(l: np.ndarray, ng: np.ndarray, side: np.ndarray) -> np.ndarray:
    """Directions ``l`` mirrored across the facet plane where they leave on the wrong side
    of the geometric normal ``ng`` (``side`` +1: reflected, above; -1: transmitted, below).
    Near silhouettes the smooth shading normal and the facet disagree: a reflection off the
    smooth normal may dive under the facet and then creep along the inside of the mesh by
    total internal reflection forever. Mirrored, it stays where its event sent it, with its
    weight: no energy is lost or trapped, at the cost of a small change of direction there."""
    lg = np.sum(l * ng, -1)
    wrong = lg * side < 1e-4
    if not wrong.any():
        return l
    l = l.copy()
    fix = (2.0 * lg[wrong] - side[wrong] * 1e-3)[:, None] * ng[wrong]
    l[wrong], _ = safe_normalize(l[wrong] - fix, ng[wrong] * side[wrong, None])
    return l


def _camera_rays(inv_vp: np.ndarray, fx: np.ndarray, fy: np.ndarray):
    """World rays through image fractions (x right, y down) from the near plane."""
    nx, ny = 2.0 * fx - 1.0, 1.0 - 2.0 * fy
    m = len(nx)
    near = np.stack([nx, ny, -np.ones(m), np.ones(m)], -1) @ inv_vp.T
    far = np.stack([nx, ny, np.ones(m), np.ones(m)], -1) @ inv_vp.T
    a = near[:, :3] / near[:, 3:4]
    b = far[:, :3] / far[:, 3:4]
    d, _ = safe_normalize(b - a, (0.0, 0.0, -1.0))
    return a, d


class _Context:
    """Everything one render shares across tiles (read-only but for the texture cache, whose
    worst race loads a texture twice)."""

    def __init__(self, flat, emitters, lit, casters, evaluator, materials, opaque_item,
                 single_sided, bounces, eps_scene, dome_visible, exposure, closed_item):
        self.flat, self.emitters, self.lit, self.casters = flat, emitters, lit, casters
        self.evaluator, self.materials = evaluator, materials
        self.opaque_item, self.single_sided = opaque_item, single_sided
        self.bounces, self.eps_scene = bounces, eps_scene
        self.dome_visible, self.exposure = dome_visible, exposure
        self.all_opaque = bool(opaque_item.all())
        self.closed_item = closed_item
        # Refraction only changes anything where a surface can be translucent.
        self.refract = bounces > 1 and not self.all_opaque

    def eps(self, p: np.ndarray) -> np.ndarray:
        return self.eps_scene + 2e-6 * np.max(np.abs(p), axis=-1)

    def culled(self, tri: np.ndarray, hits: Hits) -> np.ndarray:
        return ~hits.front & self.single_sided[self.flat.item[tri]]

    def hits(self, tri, u, v, d) -> Hits:
        f = self.flat
        ng = f.geo_normals[tri]
        front = np.sum(ng * d, -1) < 0
        side = np.where(front, 1.0, -1.0)[:, None]
        n, _ = safe_normalize(f.interpolate(tri, u, v, "normals").astype(np.float64), ng)
        view = -d
        return Hits(item=f.item[tri], normal=n * side, geo_normal=ng * side, front=front,
                    view=view, st=f.interpolate(tri, u, v, "st"),
                    color=f.interpolate(tri, u, v, "colors"),
                    tangent=f.interpolate(tri, u, v, "tangents"))

    # ------------------------------------------------------------------ shadows
    def transmittance(self, em_index: int, p: np.ndarray, d: np.ndarray, tmax: np.ndarray,
                      ng: np.ndarray) -> tuple[np.ndarray, int]:
        """(N,3) shadow factor of emitter ``em_index`` along the rays, and rays traced."""
        em = self.emitters[em_index]
        n = len(p)
        if not em.shadow or n == 0:
            return np.ones((n, 3)), 0
        o = p + ng * self.eps(p)[:, None] * np.sign(np.sum(ng * d, -1))[:, None]
        casters = self.casters[em_index]
        limited = em.shadow_distance > 0.0
        if self.all_opaque and casters is None and not limited:
            blocked = self.flat.occluded(o, d, tmax * (1.0 - 1e-6))
            amount = blocked.astype(float)
            return 1.0 + (em.shadow_color[None] - 1.0) * amount[:, None], n
        from hdfx.materials.lights import shadow_distance_weight

        keep = np.ones(n)            # product of (1 - alpha_i w_i)
        alive = np.arange(n)
        oo, left, travelled = o.copy(), tmax * (1.0 - 1e-6), np.zeros(n)
        traced = 0
        entered = np.zeros(n, np.int64)   # closed glass fronts crossed, not yet left
        for _ in range(MAX_OCCLUDERS):
            if len(alive) == 0:
                break
            tri, t, u, v = self.flat.trace(oo[alive], d[alive], left[alive])
            traced += len(alive)
            hit = (tri >= 0) & (t < left[alive])
            alive, tri, t, u, v = alive[hit], tri[hit], t[hit], u[hit], v[hit]
            if len(alive) == 0:
                break
            item = self.flat.item[tri]
            alpha = np.ones(len(alive))
            soft = ~self.opaque_item[item]
            if soft.any():
                hs = self.hits(tri[soft], u[soft], v[soft], d[alive[soft]])
                sh = self.evaluator.evaluate(hs, self.materials)
                alpha[soft] = sh.alpha
                if self.refract:
                    alpha[soft] += self._glass_reflectance(hs, sh, d[alive[soft]],
                                                           entered, alive[soft])
            if casters is not None:
                alpha = alpha * casters[item]
            if limited:
                delta = travelled[alive] + t
                alpha = alpha * shadow_distance_weight(delta, em.shadow_distance,
                                                       em.shadow_falloff, em.shadow_gamma)
            keep[alive] *= 1.0 - alpha
            step = t + self.eps(oo[alive])
            oo[alive] += d[alive] * step[:, None]
            left[alive] -= step
            travelled[alive] += step
            alive = alive[(keep[alive] > 1e-6) & (left[alive] > 0)]
        amount = 1.0 - keep
        return 1.0 + (em.shadow_color[None] - 1.0) * amount[:, None], traced

    def _glass_reflectance(self, hs: Hits, sh: Shading, d: np.ndarray, entered: np.ndarray,
                           rows: np.ndarray) -> np.ndarray:
        """What a shadow ray loses at the glass part of a translucent occluder when paths
        refract (bounces > 1): ``glass * F``. The ray is not bent, but the light that a
        refracting path finds by reflecting there (collected after that reflection) must
        not be counted again by the shadow ray. A front face, and the back face of a closed
        mesh the ray entered, take F(cos, ior): along a straight chord of a sphere the
        pair's (1 - F(t))^2 is the refracted path's (1 - F(t)) (1 - F(t', 1/ior)) exactly.
        A back face the ray did not enter (it started inside) takes F(cos, 1/ior), total
        internal reflection included. Updates ``entered`` of the shadow rays ``rows``."""
        glass = sh.glass
        closed = self.closed_item[hs.item] & (glass > 0)
        cos = np.abs(np.sum(d * sh.normal, -1))
        leaving = closed & ~hs.front & (entered[rows] == 0)
        f = sampling.interface_reflectance(sh.params.ior, cos, ~leaving)
        entered[rows] += (closed & hs.front).astype(np.int64)
        entered[rows] -= (closed & ~hs.front & (entered[rows] > 0)).astype(np.int64)
        return glass * f

    # ------------------------------------------------------------------ shading
    def direct(self, p, hits: Hits, sh: Shading, rng) -> tuple[np.ndarray, int, tuple]:
        """Light arriving directly at the shaded points, (M,3) radiance before the opacity
        weights are applied as diffuse/specular parts; returns (diffuse, specular) via the
        tuple and the BRDF sample (l, pdf, f_d, f_s) for the path continuation."""
        m = len(p)
        n, v, ng = sh.normal, hits.view, hits.geo_normal
        params = sh.params
        out_d = np.zeros((m, 3))
        out_s = np.zeros((m, 3))
        traced = 0
        # One BRDF sample, shared by every light's MIS half and the path continuation.
        lb, pdf_b = sampling.sample(params, n, v, rng.random((m, 3)))
        fd_b, fs_b = evaluate_lobes(params, n, v, lb)
        ok_b = pdf_b > 0
        for j, em in enumerate(self.emitters):
            link = self.lit[j]
            on = np.ones(m, bool) if link is None else link[hits.item]
            if not on.any():
                continue
            occ = sh.occlusion if em.kind == "dome" else 1.0
            scale_d = em.diffuse * (occ if np.ndim(occ) == 0 else occ[:, None])
            scale_s = em.specular * (occ if np.ndim(occ) == 0 else occ[:, None])
            # Light sampling.
            wi, dist, le, pdf_l = em.sample(p, n, rng.random((m, 2)))
            good = on & (pdf_l > 0) & np.isfinite(dist) & (np.sum(le, -1) > 0)
            if good.any():
                fd, fs = evaluate_lobes(_sub(params, good), n[good], v[good], wi[good])
                tr, k = self.transmittance(j, p[good], wi[good], dist[good], ng[good])
                traced += k
                if em.delta:
                    w = np.ones(int(good.sum()))
                else:
                    pb = sampling.pdf(_sub(params, good), n[good], v[good], wi[good])
                    pl = pdf_l[good]
                    w = pl * pl / (pl * pl + pb * pb)
                c = le[good] * tr * (w / pdf_l[good])[:, None]
                out_d[good] += fd * c * _rows(scale_d, good)
                out_s[good] += fs * c * _rows(scale_s, good)
            if em.delta:
                continue
            # BRDF sampling towards this light.
            t_l, le_b, pdf_lb = em.intersect(p, lb)
            # pdf -1: the light samples these rows by the cosine at their own normal (a
            # textureless dome; a point inside a sphere light).
            pdf_lb = np.where(pdf_lb < 0, np.maximum(np.sum(lb * n, -1), 0.0) / np.pi, pdf_lb)
            hit = on & ok_b & np.isfinite(t_l) & (np.sum(le_b, -1) > 0)
            if hit.any():
                tr, k = self.transmittance(j, p[hit], lb[hit], np.minimum(t_l[hit], FAR),
                                           ng[hit])
                traced += k
                pb, pl = pdf_b[hit], pdf_lb[hit]
                w = pb * pb / (pb * pb + pl * pl)
                c = le_b[hit] * tr * (w / pb)[:, None]
                out_d[hit] += fd_b[hit] * c * _rows(scale_d, hit)
                out_s[hit] += fs_b[hit] * c * _rows(scale_s, hit)
        return (out_d, out_s), traced, (lb, pdf_b, fd_b, fs_b)

    def radiance(self, o: np.ndarray, d: np.ndarray, rng) -> tuple[np.ndarray, int]:
        """(N,4) premultiplied RGBA (exposure applied) of camera rays, and rays traced."""
        n = len(o)
        out = np.zeros((n, 4))
        through = np.ones((n, 3))
        alive = np.arange(n)
        depth = np.zeros(n, np.int64)     # bounces taken so far
        oo, dd = o.copy(), d.copy()
        traced = 0
        refract = self.refract
        if refract:
            pick = np.zeros(n, bool)        # the segment ahead collects emitters (after glass)
            pick_item = np.zeros(n, np.int64)
            after_nee = np.zeros(n, bool)   # shaded, then only transmissions (module doc)
            final = np.zeros(n, bool)       # the segment ahead only collects emitters
        # Pass-throughs are bounded by MAX_SEGMENTS, bounces by ``bounces`` (24 for 1 bounce).
        for _ in range(MAX_SEGMENTS + self.bounces - 1):
            if len(alive) == 0:
                break
            tri, t, u, v = self.flat.trace(oo[alive], dd[alive])
            traced += len(alive)
            if refract:
                self._collect(out, through, alive, oo, dd, t, pick, pick_item)
            miss = tri < 0
            if miss.any() and self.dome_visible:
                cam_miss = alive[miss & (depth[alive] == 0)]
                if len(cam_miss):
                    sky = np.zeros((len(cam_miss), 3))
                    for em in self.emitters:
                        if em.kind == "dome":
                            sky += em.intersect(oo[cam_miss], dd[cam_miss])[1]
                    out[cam_miss, :3] += through[cam_miss] * sky
                    out[cam_miss, 3] = 1.0
            keep = ~miss
            alive, tri, t, u, v = alive[keep], tri[keep], t[keep], u[keep], v[keep]
            if len(alive) == 0:
                break
            hits = self.hits(tri, u, v, dd[alive])
            sh = self.evaluator.evaluate(hits, self.materials)
            p = oo[alive] + dd[alive] * t[:, None]
            culled = self.culled(tri, hits)
            if refract:
                # The back of a refracting closed mesh is where the ray leaves the medium.
                culled &= ~((sh.glass > 0) & self.closed_item[hits.item])
            alpha = np.where(culled, 0.0, sh.alpha)
            stop = rng.random(len(alive)) < alpha
            go = ~stop
            glass = np.zeros(len(alive), bool)
            if refract:
                glass = go & ~culled & (sh.glass > 0)
                go &= ~glass
                ends = final[alive]          # an emitter-collecting segment ends here
                stop &= ~ends
                glass &= ~ends
            # Pass through (cut-outs, presence, culled back faces; translucency when
            # nothing refracts).
            if go.any():
                g = alive[go]
                oo[g] = p[go] + dd[g] * self.eps(p[go])[:, None]
            shaded = alive[stop]
            sc = shaded[:0]
            if len(shaded):
                s = stop
                hs = _hits_rows(hits, s)
                ss = _shading_rows(sh, s)
                a = alpha[s]
                first = depth[shaded] == 0
                out[shaded[first], 3] = 1.0
                (ld, ls), k, (lb, pdf_b, fd_b, fs_b) = self.direct(p[s], hs, ss, rng)
                traced += k
                wd = (ss.w_diffuse / a)[:, None]
                ws = (ss.w_specular / a)[:, None]
                if refract:
                    # The glass part carries its own reflection: the surface part is whole.
                    ws = np.where((ss.glass > 0)[:, None], wd, ws)
                    pick[shaded] = False
                    after_nee[shaded] = True
                c = (ld + ss.emission) * wd + ls * ws
                out[shaded, :3] += through[shaded] * c
                # Continue the path (bounces > 1) along the BRDF sample.
                cont = (depth[shaded] + 1 < self.bounces) & (pdf_b > 0)
                if cont.any():
                    f = (fd_b * wd + fs_b * ws)[cont] / pdf_b[cont][:, None]
                    sc = shaded[cont]
                    through[sc] *= f
                    depth[sc] += 1
                    pc = p[s][cont]
                    ngc = hs.geo_normal[cont]
                    dd[sc] = lb[cont]
                    oo[sc] = pc + ngc * self.eps(pc)[:, None] * np.sign(
                        np.sum(ngc * lb[cont], -1))[:, None]
                # Emission met after a bounce is added where that path is shaded next.
            gc = alive[:0]
            if glass.any():
                gc = self._glass_event(alive[glass], _hits_rows(hits, glass),
                                       _shading_rows(sh, glass), p[glass], rng, out, through,
                                       depth, oo, dd, pick, pick_item, after_nee, final)
            alive = np.concatenate([alive[go], sc, gc])
        out[:, :3] *= self.exposure
        return out, traced

    # ------------------------------------------------------------------ refraction
    def _glass_event(self, gi, hs: Hits, ss: Shading, p, rng, out, through, depth, oo, dd,
                     pick, pick_item, after_nee, final) -> np.ndarray:
        """Reflect or refract the paths ``gi`` at the glass part of their surfaces (module
        docstring); returns the paths that go on."""
        out[gi[depth[gi] == 0], 3] = 1.0
        n = _facing(ss.normal, hs.view)
        thin = ~self.closed_item[hs.item]
        l, weight, transmitted = sampling.translucent_sample(
            ss.params, n, hs.view, hs.front, thin, rng.random((len(gi), 4)))
        through[gi] *= weight
        after_nee[gi] &= transmitted
        pick[gi] = ~after_nee[gi]
        pick_item[gi] = hs.item
        cont = depth[gi] + 1 < self.bounces
        depth[gi] += 1
        final[gi] = ~cont
        ng = hs.geo_normal
        l = _keep_side(l, ng, np.where(transmitted, -1.0, 1.0))
        dd[gi] = l
        oo[gi] = p + ng * self.eps(p)[:, None] * np.sign(np.sum(ng * l, -1))[:, None]
        return gi[(np.max(weight, -1) > 0) & (cont | pick[gi])]

    def _collect(self, out, through, alive, oo, dd, t, pick, pick_item) -> None:
        """Emitters met by the rays ``alive`` (hit distance ``t``, inf for a miss) before the
        surface, for the paths whose last glass event asked for it: weight 1, as a glass
        event samples no light. Delta lights cannot be met."""
        k = pick[alive]
        if not k.any():
            return
        rows, th = alive[k], t[k]
        o, d = oo[rows], dd[rows]
        for j, em in enumerate(self.emitters):
            if em.delta:
                continue
            link = self.lit[j]
            on = np.ones(len(rows), bool) if link is None else link[pick_item[rows]]
            if not on.any():
                continue
            t_l, le, _ = em.intersect(o, d)
            hit = on & (t_l < th)
            if hit.any():
                out[rows[hit], :3] += through[rows[hit]] * le[hit] * em.specular


def _rows(x, sel):
    return x if np.ndim(x) == 0 else x[sel]


def _hits_rows(h: Hits, s: np.ndarray) -> Hits:
    return Hits(**{k: v[s] for k, v in h.__dict__.items()})


def _shading_rows(sh: Shading, s: np.ndarray) -> Shading:
    return Shading(params=_sub(sh.params, s), normal=sh.normal[s], emission=sh.emission[s],
                   alpha=sh.alpha[s], w_diffuse=sh.w_diffuse[s], w_specular=sh.w_specular[s],
                   occlusion=sh.occlusion[s], glass=None if sh.glass is None else sh.glass[s])
