"""The engine: one Python API for the CLI, the viewer and the tests.

    engine = Engine()                       # owns its GL context (EGL)
    engine.open("shot.usda")                # scene delegate populates the render index
    frame = engine.render(101, camera="main_cam", width=640)
    frame.aovs["color"]                     # (H,W,4) float32, linear Rec.709, premultiplied

Per frame: the delegate marks what the new time dirties -> ``RenderIndex.sync`` pulls it ->
``ResourceRegistry.commit`` uploads it -> passes (main, resolve) -> readback. An engine and
its context belong to the thread that created it: to render on a worker thread, create the
engine on that thread (``EngineThread`` does this). No GL object is made outside the
registry; no USD is read outside the scene delegate.
"""
from __future__ import annotations

import math
import os
import threading
import time as _time
from dataclasses import dataclass, field
from queue import Queue
from typing import Any, Callable

import numpy as np
from pxr import Usd

from hdfx.camera import camera_state, framing_camera, image_size
from hdfx.errors import HdfxError, InvalidPrimError
from hdfx.gl.context import GLContext, create_context
from hdfx.gl.resource_registry import ResourceRegistry
from hdfx.index.prims import Camera, CameraState, Light
from hdfx.index.render_index import RenderIndex
from hdfx.passes.ao_pass import DomeOcclusionPass, default_radius
from hdfx.passes.color_pass import ColorPass
from hdfx.passes.dome_pass import DomeBackgroundPass
from hdfx.passes.lighting import apply_light_textures, light_groups, pack_lights
from hdfx.passes.shadow_maps import EXTRA_LIGHT_RECORDS, MAX_CASCADES, plan_shadows
from hdfx.passes.dome_prefilter import DomePrefilterPass
from hdfx.passes.shadow_pass import ShadowPass
from hdfx.passes.main_pass import MainPass
from hdfx.passes.post_aa_pass import MODES as POST_AA_MODES
from hdfx.passes.post_aa_pass import PostAAPass
from hdfx.passes.resolve_pass import ResolvePass
from hdfx.usd.scene_delegate import DEFAULT_PURPOSES, SceneDelegate
from hdfx.usd.stage import open_stage
from hdfx.usd.validity import camera_problem, format_time

AOVS = ("color", "depth", "normal", "primId")
REBUILT_KEYS = ("programs", "textures", "buffers", "shadow_maps")
# Textured domes whose prefiltered level 0 is wider than this prefilter on GL ("auto").
GL_PREFILTER_MIN_WIDTH = 128


@dataclass
class RenderSettings:
    samples: int = 4                      # MSAA samples asked for (1 = none)
    purposes: tuple[str, ...] = DEFAULT_PURPOSES
    headlight: bool = True                # usdview's camera light when the stage has no lights
    conform_policy: str = "expandAperture"
    color_target: str = "f2"              # fp16 colour targets (fp32: "f4")
    shading: str = "full"                 # "full" | "unlit" (surface colour, no lights)
    # Anisotropic texture filtering. None: 16 on GPU drivers, 1 on llvmpipe, whose software
    # anisotropic filter measured 37 s per sample-shot frame at 4x against 57 ms at 1x.
    anisotropy: float | None = None
    texture_max_size: int | None = None   # cap on a texture's largest side (None: no cap)
    # Texture memory budget in MiB (textures/loader.py, gl/resource_registry.py): past it
    # the least recently drawn textures are released, and no texture is decoded larger than
    # a quarter of it. None: default_texture_memory_mb() (an eighth of the machine's
    # memory, at most 2 GiB); 0: no budget.
    texture_memory: int | None = None
    # "union": an animated material's feature set is decided over the frame range being
    # rendered (one program); "segment": per time (a new program when features change).
    specialisation: str = "union"
    # False: every prim, program, texture, buffer and shadow map is rebuilt each frame
    # (the 2004 paper's behaviour; the baseline of `hdfx bench tracking`).
    change_tracking: bool = True
    dome_visible: bool = False            # usdrecord's --enableDomeLightVisibility
    # Textured domes (materials/environment.py): the width of the prefiltered lat-long's
    # mip 0 (a power of two, no finer than the map) and the GGX samples per texel of each
    # rougher mip; both key the $HDFX_CACHE_DIR/environments cache.
    dome_resolution: int = 512
    dome_prefilter_samples: int = 64
    # Where the GGX levels are computed: "gl" (passes/dome_prefilter.py, a full-screen pass
    # per level), "numpy" (materials/environment.py prefilter_levels, the oracle) or "auto":
    # numpy up to a 128-wide level 0 (the GL program's cold compile, ~0.4 s on llvmpipe,
    # costs more than numpy there), GL above.
    dome_prefilter: str = "auto"
    # Shadow maps: the side of every map (omni: of each face); None = chosen per light from
    # the screen area it affects over the frame range (passes/shadow_maps.py).
    shadow_resolution: int | None = None
    shadow_filter: str = "pcss"           # "pcss" (penumbrae from the light's size) | "pcf"
    # Distant lights: None = cascades where the receivers' depth range needs them, an int in
    # 1..4 forces that many (1: one fitted map; passes/shadow_maps.py "Cascades").
    shadow_cascades: int | None = None
    # Translucent surfaces: "sorted" back to front per instance, or "oit" (weighted blended
    # order-independent transparency, McGuire & Bavoil 2013; passes/main_pass.py).
    transparency: str = "sorted"
    # Texture upload size: "full" (the file, capped by texture_max_size), or "auto": per
    # texture the power of two at or above the largest screen size it is seen at over the
    # frame range given to Engine.prepare_range (at least 64 px; the cap still applies).
    texture_size: str = "full"
    # The dome's own occlusion on the GL side: "volume" (the default: traced with Embree into
    # a world-space grid, passes/dome_volume.py; on the sample shot's accuracy front, README
    # "Accuracy and cost"), "shadowmaps", "ssao" (screen-space, passes/ao_pass.py; only for
    # scenes with a dome) or "none"; the ssao world radius (None: 10% of the scene bounds'
    # diagonal).
    dome_occlusion: str = "volume"
    # "shadowmaps": this many orthographic maps of the dome's brightest directions (1..16,
    # passes/dome_shadows.py), 512 texels a side, rendered when the layout or the dome changes.
    dome_shadow_directions: int = 8
    # "volume": the dome's visibility traced with Embree into a world-space grid of ambient
    # cubes (passes/dome_volume.py): this many dome directions per point, at most this many
    # points; retraced only where geometry moved.
    dome_volume_directions: int = 64
    dome_volume_cells: int = 32768
    dome_occlusion_radius: float | None = None
    # The dome's split-sum terms (A, B): "table" (materials/dfg.py, integrated from the numpy
    # BRDF, one texture lookup) or "analytic" (Karis 2014's closed-form fit, no lookup).
    dfg: str = "table"
    # Sphere lights: "area" (exact horizon-aware form factor + representative point, the
    # default) or "point" (a point of the same power at the centre, as HdStorm lights them).
    area_lights: str = "area"
    # Post-process anti-aliasing of the resolved colour: "none" or "fxaa"
    # (passes/post_aa_pass.py); on top of MSAA when both are asked for.
    post_aa: str = "none"
    # Subdivision surfaces: usdrecord's --complexity, low|medium|high|veryhigh = uniform
    # refinement levels 0-3 (low draws the control cage; geometry/subdivision.py).
    complexity: str = "low"


def complexity_level(complexity: str) -> int:
    """``RenderSettings.complexity`` -> the uniform subdivision level."""
    from hdfx.geometry.subdivision import COMPLEXITY_LEVELS

    if complexity not in COMPLEXITY_LEVELS:
        raise HdfxError(f"unknown complexity {complexity!r}; one of "
                        f"{', '.join(COMPLEXITY_LEVELS)}")
    return COMPLEXITY_LEVELS[complexity]


@dataclass
class Frame:
    """One rendered time: AOV arrays (row 0 = top of the image) plus what it cost."""

    time: float
    camera: CameraState
    width: int
    height: int
    aovs: dict[str, np.ndarray]
    ms: dict[str, float]
    rebuilt: dict[str, int]
    counters: dict[str, int] = field(default_factory=dict)
    draw_calls: int = 0
    instances_drawn: int = 0
    display: np.ndarray | None = None     # (H,W,4) uint8 from the GPU colour pass
    # Per shadow map: light, kind, resolution, filter, rendered (this frame) and its ms.
    shadows: list[dict] = field(default_factory=list)

    @property
    def world_to_ndc(self) -> np.ndarray:
        return self.camera.projection @ self.camera.view


def _time_code(t: float | None) -> float:
    return math.nan if t is None else float(t)


class Engine:
    def __init__(self, gl: GLContext | None = None, settings: RenderSettings | None = None):
        for name, allowed in (("transparency", ("sorted", "oit")),
                              ("texture_size", ("full", "auto")),
                              ("shadow_filter", ("pcss", "pcf")),
                              ("dome_occlusion", ("none", "ssao", "shadowmaps", "volume")),
                              ("dfg", ("table", "analytic")),
                              ("dome_prefilter", ("auto", "gl", "numpy")),
                              ("area_lights", ("area", "point")),
                              ("post_aa", POST_AA_MODES)):
            value = getattr(settings or RenderSettings(), name)
            if value not in allowed:
                raise HdfxError(f"RenderSettings.{name} must be one of {', '.join(allowed)}, "
                                f"not {value!r}")
        tms = (settings or RenderSettings()).texture_max_size
        if tms is not None and not (isinstance(tms, int) and tms >= 1):
            raise HdfxError(f"texture max size (--textureMaxSize) must be a positive number "
                            f"of texels, not {tms!r}")
        tmem = (settings or RenderSettings()).texture_memory
        if tmem is not None and not (isinstance(tmem, int) and tmem >= 0):
            raise HdfxError(f"texture memory (--textureMemory) must be a number of MiB >= 0 "
                            f"(0: no budget), not {tmem!r}")
        radius = (settings or RenderSettings()).dome_occlusion_radius
        if radius is not None and not (math.isfinite(radius) and radius > 0):
            raise HdfxError(f"RenderSettings.dome_occlusion_radius must be a positive world "
                            f"distance or None, not {radius!r}")
        c = (settings or RenderSettings()).shadow_cascades
        if c is not None and not (isinstance(c, int) and not isinstance(c, bool)
                                  and 1 <= c <= MAX_CASCADES):
            raise HdfxError(f"RenderSettings.shadow_cascades must be None (automatic) or an "
                            f"integer in 1..{MAX_CASCADES}, not {c!r}")
        k = (settings or RenderSettings()).dome_shadow_directions
        if not (isinstance(k, int) and 1 <= k <= 16):
            raise HdfxError(f"RenderSettings.dome_shadow_directions must be an integer in "
                            f"1..16, not {k!r}")
        bound_heap()
        self._owns_gl = gl is None
        self.gl = gl or create_context()
        self.gl.make_current()
        self.settings = settings or RenderSettings()
        self._closed = False
        self._fresh_state()

    def _fresh_state(self) -> None:
        """Everything that belongs to one stage: the registry (every GL object but the
        context), the passes and their caches, the index. ``open()`` on a used engine
        releases the previous set (``_release_state``) and starts from here again."""
        self.registry = ResourceRegistry(self.gl)
        software = any(k in self.gl.renderer.lower() for k in ("llvmpipe", "softpipe", "swrast"))
        self.registry.anisotropy = float(self.settings.anisotropy if self.settings.anisotropy
                                         is not None else (1.0 if software else 16.0))
        self.registry.texture_max_size = self.settings.texture_max_size
        mb = self.settings.texture_memory
        mb = default_texture_memory_mb() if mb is None else mb
        self.registry.texture_budget = int(mb) * 2**20 if mb else None
        self.main_pass = MainPass(self.registry)
        self.main_pass.transparency = self.settings.transparency
        self.resolve_pass = ResolvePass(self.registry)
        self.post_aa_pass = PostAAPass(self.registry)
        self.color_pass = ColorPass(self.registry)
        self.shadow_pass = ShadowPass(self.registry)
        self.dome_prefilter_pass = DomePrefilterPass(self.registry)
        self.ao_pass = DomeOcclusionPass(self.registry)
        self._ao_config: tuple | None = None       # (planned config, with occlusion on)
        self._vol_config: tuple | None = None      # (config, with the dome volume on)
        self._dome_volume = None                   # passes/dome_volume.DomeVolume
        self._dome_volume_key = None
        # (planned config, with DFG_ANALYTIC / AREA_LIGHTS_AS_POINTS as the settings ask)
        self._variant_config: tuple | None = None
        self.index: RenderIndex | None = None
        self.delegate: SceneDelegate | None = None
        self.stage: Usd.Stage | None = None
        self.populate_report = None
        self._light_prims = None
        self._light_index_version = -1
        self._packed = None
        self._packed_key = None
        self._packed_view = None
        self._dome_envs: dict = {}                 # (light, file, format) -> environment
        self._dome_ms = 0.0                        # prefilter ms not yet reported in a frame
        # Per textured dome: {"ms", "cached", "resolution", "samples"} of its prefiltering.
        self.dome_prefilter: dict[str, dict] = {}
        self.dome_pass = DomeBackgroundPass(self.registry)
        self._links_key = None
        self._casters: dict = {}
        self._shadow_range: tuple | None = None    # (times, camera, width, height)
        self._shadow_cams: tuple | None = None     # (key, [CameraState] of the range)
        self._shadow_fits: dict = {}               # distant light -> DistantFit, CascadeSet
        self._shadow_res: dict = {}                # light -> its last automatic resolution
        self._dome_dirs: tuple | None = None       # (key, [ShadowRequest]) of the dome's maps
        self._plan = None
        self._plan_key = None
        self._planned = None
        self._planned_config = None

    # ------------------------------------------------------------------ stage
    def open(self, stage: str | Usd.Stage, mask: list[str] | None = None) -> SceneDelegate:
        """Open ``stage`` (a path or a Usd.Stage). On an engine that already had a stage,
        everything of the previous stage is released first (GL objects, caches, the index,
        the change listener), so an engine can open any number of stages in turn."""
        if self._closed:
            raise HdfxError("the engine is closed")
        self.gl.make_current()
        opened: list[str] = []
        if isinstance(stage, str):
            stage = open_stage(stage, mask, warnings=opened)
        if self.index is not None:
            self._release_state()
            self._fresh_state()
        self.stage = stage
        self.index = RenderIndex()
        self.delegate = SceneDelegate(stage, self.index, purposes=self.settings.purposes)
        self.delegate.refine_level = complexity_level(self.settings.complexity)
        for w in opened:
            self.delegate.warn(w)
        self.populate_report = self.delegate.populate()
        self.delegate.listen()
        return self.delegate

    @property
    def warnings(self) -> list[str]:
        own = self.delegate.warnings if self.delegate else []
        return own + [w for w in self.registry.warnings if w not in own]

    @property
    def samples(self) -> int:
        n = max(1, int(self.settings.samples))
        return min(n, self.gl.max_samples) if n > 1 else 1

    def prepare_range(self, times: list[float | None], camera: Any = None,
                      width: int | None = None, height: int | None = None) -> list[dict]:
        """Decide, once for the frame range ``times``, what must not change within it:
        animated materials' feature sets (settings.specialisation) and, with
        ``texture_size = "auto"``, every texture's upload size for the ``camera`` and image
        size the range is rendered with. Returns the ``specialisation`` stats entries, one
        per animated material."""
        from hdfx.index.prims import Material

        self.gl.make_current()

        self._shadow_range = (list(times), camera, width, height)
        entries = []
        animated = [p for p in self.index.prims_of(Material)
                    if self.delegate.time_index.get(p.path)]
        for prim in animated:
            mode = self.settings.specialisation
            if mode == "union" and len(times) > 1:
                self.registry.range_networks[prim.path] = [
                    self.delegate.get_material(prim.path, _time_code(t)) for t in times]
            else:
                self.registry.range_networks.pop(prim.path, None)
            entries.append({"material": prim.path, "mode": mode if len(times) > 1 else
                            "single frame", "times": len(times)})
        self.registry._features.clear()
        self.registry.materials_version += 1        # the main pass re-plans its programs
        if self.settings.texture_size == "auto" and times:
            self._decide_texture_sizes(times, camera, width, height)
        return entries

    def _decide_texture_sizes(self, times: list[float | None], camera: Any,
                              width: int | None, height: int | None) -> None:
        """``texture_size = "auto"``: per texture file, the power of two at or above the
        largest screen size it is seen at over ``times`` (at least AUTO_TEXTURE_MIN px), so
        camera motion within the range never re-uploads. The screen size of a draw item is
        the pixel extent of its world box projected by each frame's camera (a box reaching
        behind the camera: the full file), times the UV span of its mesh's st and the
        texture's UsdTransform2d scale (the texels per box width). Syncs each time of the
        range (no GL work), then commits once, so the textures load at their sizes."""
        rows: list[tuple] = []      # per frame: (world boxes, global item index) of instances
        cams: list[tuple] = []      # per frame: (view-projection, width, height)
        pairs: list[tuple] = []     # (global item, texture key id, texels per item width)
        keys: dict[tuple, int] = {}
        pending: dict[int, object] = {}
        base = 0
        layout_seen, frame_pairs = None, None
        for t in times:
            report, _ = self.sync(t)
            pending.update((id(p), p) for p in report.changed)
            try:
                cam, w, h = self._camera(camera, width, height)
            except InvalidPrimError:
                continue            # that frame fails when it renders

            items = self.index.draw_items
            if items.layout_version != layout_seen:
                frame_pairs = self._texture_pairs(items, keys)
                layout_seen = items.layout_version
            rows.append((items.aabbs.copy(), base + items.instance_item))
            cams.append((cam.projection @ cam.view, w, h))
            pairs.append((frame_pairs[0] + base, frame_pairs[1], frame_pairs[2]))
            base += len(items)
        sizes = _texture_screen_sizes(rows, cams, base, pairs, len(keys))
        auto = {}
        for key, k in keys.items():
            px = sizes[k]
            if np.isfinite(px):
                auto[key] = int(max(AUTO_TEXTURE_MIN, 2 ** math.ceil(math.log2(max(px, 1.0)))))
        self.registry.set_texture_auto_sizes(auto)
        self.registry.commit(self.index, list(pending.values()))

    def _texture_pairs(self, items, keys: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(item, texture key id, UV span) for every textured draw item: the span is the
        largest extent of the mesh's st times the texture's Transform2d scale (1 without
        UVs). Runs when the layout changes, not per frame."""
        from hdfx.materials.effect import surface_features

        out_i, out_k, out_s = [], [], []
        spans: dict[int, float] = {}
        for i, (mesh, mat) in enumerate(zip(items.meshes, items.item_material)):
            prim = self.index.get(mat) if mat else None
            network = getattr(prim, "network", None)
            if network is None:
                continue
            for node in surface_features(network).textures:
                if id(mesh) not in spans:
                    st = np.nan_to_num(np.asarray(mesh.geometry.st, np.float64))
                    ext = float((st.max(0) - st.min(0)).max()) if len(st) else 0.0
                    spans[id(mesh)] = ext if ext > 0 else 1.0
                xf = node.st.transform
                scale = max(abs(xf.scale[0]), abs(xf.scale[1])) if xf is not None else 1.0
                out_i.append(i)
                out_k.append(keys.setdefault((node.asset_path, node.anchor), len(keys)))
                out_s.append(spans[id(mesh)] * (scale if scale > 0 else 1.0))
        return (np.asarray(out_i, np.int64), np.asarray(out_k, np.int64),
                np.asarray(out_s, np.float64))

    # ------------------------------------------------------------------ camera
    def resolve_camera(self, camera: str | None) -> str | None:
        path = self.delegate.resolve_camera(camera)
        if camera and path is None:
            cams = self.delegate.camera_paths()
            listing = ", ".join(cams) if cams else "the stage has no cameras"
            raise HdfxError(f"camera {camera!r} not found ({listing})")
        return path

    def _camera(self, camera, width, height) -> tuple[CameraState, int, int]:
        if isinstance(camera, CameraState):
            if width is None or height is None:
                raise HdfxError("an explicit camera needs both width and height")
            return camera, int(width), int(height)
        if isinstance(camera, tuple):          # (view, projection) matrices
            view, proj = (np.asarray(m, np.float64) for m in camera)
            near, far = _near_far_from_projection(proj)
            state = CameraState("<explicit>", view, proj, near, far,
                                orthographic=abs(proj[3, 3] - 1.0) < 1e-9)
            return self._camera(state, width, height)
        path = self.resolve_camera(camera)
        if path is None:
            aspect = (width / height) if width and height else 4.0 / 3.0
            items = self.index.draw_items
            gf = framing_camera(items.aabbs if len(items.aabbs) else None, aspect,
                                self.delegate.up_axis)
            w, h = image_size(gf, width, height)
            return camera_state(gf, w, h, "<framing camera>", self.settings.conform_policy), w, h
        prim: Camera = self.index.sprims[path]
        problem = camera_problem(prim.gf_camera)
        if problem is not None:
            raise InvalidPrimError(f"camera {path}: {problem}")
        w, h = image_size(prim.gf_camera, width, height)
        return camera_state(prim.gf_camera, w, h, path, self.settings.conform_policy,
                            prim.exposure_scale), w, h

    # ------------------------------------------------------------------ render
    def sync(self, time: float | None) -> tuple:
        t = _time_code(time)
        self.delegate.apply_edits()
        self.delegate.set_time(t)
        if not self.settings.change_tracking:
            for table in (self.index.rprims, self.index.sprims):
                for prim in table.values():
                    self.index.mark_dirty(prim.path, prim.initial_dirty_bits())
            self.index.draw_items.invalidate()
            self.registry.drop_caches()
            self.shadow_pass.forget()
        report = self.index.sync(self.delegate, t)
        return report, t

    def replay(self, times: list[float | None], camera: Any = None, width: int | None = None,
               height: int | None = None, reset: bool = True) -> None:
        """Bring the state frames carry to the next (distant shadow fits, cascade counts
        and automatic shadow resolutions, kept while they still hold) to where rendering
        ``times`` in order would leave it, without drawing: sync, commit and the shadow plan
        per time; ``reset`` first forgets that state (a fresh engine's), else ``times``
        continue from the frame rendered last. A farm worker whose chunk does not follow
        the frame it rendered last replays the range's frames in between, so its frames are
        a single run's bits."""
        if reset:
            self._shadow_fits.clear()
            self._shadow_res.clear()
        self._plan_key = None
        for t in times:
            report, _ = self.sync(t)
            self.registry.commit(self.index, report.changed)
            cam, w, h = self._camera(camera, width, height)
            self._shadow_plan(self._lights(cam), cam, w, h)

    def render(self, time: float | None = None, camera: Any = None, width: int | None = None,
               height: int | None = None, aovs: tuple[str, ...] = ("color",),
               display: str | None = None) -> Frame:
        """Render ``time`` (None: the Default time code). ``display`` ("sRGB" or "disabled")
        also runs the GPU colour pass: ``frame.display`` is then (H,W,4) uint8, straight
        alpha, for 8-bit display-referred files."""
        if self._closed:
            raise HdfxError("the engine is closed")
        if self.delegate is None:
            raise HdfxError("no stage is open")
        self.gl.make_current()
        unknown = [a for a in aovs if a not in AOVS]
        if unknown:
            raise HdfxError(f"unknown AOV {unknown[0]!r}; one of {', '.join(AOVS)}")
        aovs = tuple(a for a in AOVS if a in aovs or a == "color")
        internal = aovs
        if ("normal" in aovs or "primId" in aovs) and "depth" not in aovs:
            internal = tuple(a for a in AOVS if a in aovs or a == "depth")
        ms: dict[str, float] = {}
        t0 = _time.perf_counter()
        report, t = self.sync(time)
        t1 = _time.perf_counter()
        ms["sync"] = (t1 - t0) * 1e3
        self.registry.commit(self.index, report.changed)
        t2 = _time.perf_counter()
        ms["commit"] = (t2 - t1) * 1e3
        try:
            cam, w, h = self._camera(camera, width, height)
        except InvalidPrimError as exc:     # this frame only: the others still render
            raise InvalidPrimError(f"{format_time(t)}: {exc}") from None
        packed = self._lights(cam)
        ms["dome_prefilter"], self._dome_ms = self._dome_ms, 0.0
        ts = _time.perf_counter()
        packed = self._shadow_plan(packed, cam, w, h)
        casters = self._apply_links(packed)
        shadow_stats: list[dict] = []
        if self.settings.shading != "unlit":
            versions = {p.path: p.state_serial for p in self._light_prims or []}
            self.shadow_pass.execute(self.index.draw_items, self._plan, versions, casters)
            self.gl.ctx.finish()
            done = self.shadow_pass.last_ms
            shadow_stats = [dict(e, rendered=e["light"] in done,
                                 ms=round(done.get(e["light"], 0.0), 3))
                            for e in self._plan.info]
        ms["shadows"] = (_time.perf_counter() - ts) * 1e3
        targets = self.registry.render_targets(w, h, self.samples, internal,
                                               self.settings.color_target)
        t3 = _time.perf_counter()
        config = self._dome_occlusion(packed.config)
        config, volume_textures = self._dome_volume_config(config, packed)
        ms["dome_volume"] = self._dome_volume.last_ms if volume_textures else 0.0
        stats = self.main_pass.execute(self.index.draw_items, cam, targets, internal,
                                       self.gl.clip_control, config, packed.block,
                                       self.registry.materials_version,
                                       unlit=self.settings.shading == "unlit",
                                       background=(0.0, 0.0, 0.0, 0.0),
                                       light_textures={**self._light_textures(packed),
                                                       **volume_textures},
                                       dome_occlusion=self.ao_pass
                                       if config.dome_occlusion else None)
        self._background(packed, cam, targets)
        self.gl.ctx.finish()
        t4 = _time.perf_counter()
        ms["draw"] = (t4 - t3) * 1e3
        self.resolve_pass.execute(targets)
        self.post_aa_pass.execute(targets, self.settings.post_aa)
        self.gl.ctx.finish()
        t5 = _time.perf_counter()
        ms["resolve"] = (t5 - t4) * 1e3
        out = self._read_back(targets, aovs, w, h)
        if "color" in out:
            self._note_clipping(out["color"], t)
        display_px = self.color_pass.execute(targets, display) if display else None
        t6 = _time.perf_counter()
        ms["readback"] = (t6 - t5) * 1e3
        ms["total"] = (t6 - t0) * 1e3
        counters = self.registry.take_counters()
        rebuilt = {k: int(counters.get(k, 0)) for k in REBUILT_KEYS}
        return Frame(time=t, camera=cam, width=w, height=h, aovs=out, ms=ms, rebuilt=rebuilt,
                     counters=dict(counters), draw_calls=stats.draw_calls,
                     instances_drawn=stats.instances_visible, display=display_px,
                     shadows=shadow_stats)

    CLIP_NOTE_FRACTION = 0.05

    def _note_clipping(self, color: np.ndarray, t) -> None:
        """One warning per engine when more than 5 % of a frame's covered pixels clip (a
        channel above 1 before any view transform; every 4th pixel a side is looked at)."""
        if getattr(self, "_clip_noted", False) or self.delegate is None:
            return
        c = color[::4, ::4]
        covered = c[..., 3] > 0
        n = int(covered.sum())
        if n == 0:
            return
        frac = float((c[..., :3].max(-1)[covered] > 1.0).sum()) / n
        if frac > self.CLIP_NOTE_FRACTION:
            self._clip_noted = True
            self.delegate.warn(f"{100 * frac:.0f}% of the pixels clip at frame {t} (UsdLux "
                               f"lights read physically, as hdEmbree; usdview's Storm images "
                               f"of the same lights are often darker: README, Exposure)")

    def _dome_occlusion(self, config):
        """The light configuration with the analytic split-sum when ``dfg`` is "analytic"
        and point sphere lights when ``area_lights`` is "point",
        and with the dome's screen-space occlusion switched on when
        the scene has a dome, ``dome_occlusion`` is "ssao" and shading is full (the same
        object while ``config`` is, so the main pass keeps its plan), and the pass's world
        radius for this frame."""
        from dataclasses import replace

        analytic = config.dome and self.settings.dfg == "analytic"
        point = config.sphere > 0 and self.settings.area_lights == "point"
        if analytic or point:
            if self._variant_config is None or self._variant_config[0] is not config:
                self._variant_config = (config, replace(config, dfg_analytic=analytic,
                                                    area_as_point=point))
            config = self._variant_config[1]
        if not (config.dome and self.settings.dome_occlusion == "ssao"
                and self.settings.shading != "unlit" and self._dome_casts()):
            return config
        r = self.settings.dome_occlusion_radius
        self.ao_pass.radius = float(r) if r is not None else default_radius(
            self.index.draw_items.scene_bounds())
        if self._ao_config is None or self._ao_config[0] is not config:
            self._ao_config = (config, replace(config, dome_occlusion=True))
        return self._ao_config[1]

    def _lights(self, cam: CameraState):
        """The packed light block, rebuilt only when a light changed (or, for the camera
        headlight, the camera moved)."""
        lights = self._light_prims
        if lights is None or self.index.version != self._light_index_version:
            lights = self._light_prims = list(self.index.prims_of(Light))
            self._light_index_version = self.index.version
        key = (tuple(p.state_serial for p in lights), self.settings.headlight,
               self.index.draw_items.layout_version)
        if self._packed is not None and key == self._packed_key and not (
                self._packed.headlight and not np.array_equal(self._packed_view, cam.view)):
            return self._packed
        packed = pack_lights(lights, cam, self.settings.headlight,
                             self.index.draw_items.scene_bounds(), self._dome_environment)
        packed = apply_light_textures(packed, lights, self._rect_light_image)
        if packed.dome is not None and packed.dome.textured:
            pre = packed.dome.texture.prefiltered
            self.registry.set_dome_environment(pre.key, pre.levels)
        for note in packed.notes:
            self.delegate.warn(note)
        for u in packed.unsupported:
            self.delegate.warn(f"{u}: this light type is not shaded yet; it emits nothing")
        for u in packed.unshadowed:
            self.delegate.warn(u)
        self._packed, self._packed_key, self._packed_view = packed, key, cam.view.copy()
        return packed

    def _rect_light_image(self, light) -> np.ndarray:
        """A RectLight's texture:file as linear pixels (row 0 at t = 0), at most
        RECT_TEXTURE_SIZE texels a side (apply_light_textures resamples it); raises
        TextureError (the caller warns once, naming the light and the file)."""
        from hdfx.passes.lighting import RECT_TEXTURE_SIZE
        from hdfx.textures.loader import TextureRequest, load

        tex = light.state.params.get("inputs:texture:file")
        img = load(TextureRequest(tex.path, self.delegate.layer_of(light.path,
                                                                  "inputs:texture:file"),
                                  "auto", RECT_TEXTURE_SIZE))
        if isinstance(img, dict):
            raise HdfxError("<UDIM> textures are not supported on lights")
        return img.pixels

    def _light_textures(self, packed) -> dict:
        """Texture unit -> texture of the packed lights' files: the IES table (0), the
        rect-light texture array (2); empty for scenes without them."""
        out = {}
        if packed.ies_table is not None:
            out[0] = self.registry.light_texture("ies", packed.ies_table)
        if packed.rect_textures is not None:
            out[2] = self.registry.light_texture("rect", packed.rect_textures)
        return out

    def _shadow_cameras(self, cam: CameraState, width: int, height: int) -> list[CameraState]:
        """The cameras of the frame range given to ``prepare_range`` (the same camera and
        image size as this render), or this frame's camera alone."""
        rng = self._shadow_range
        if rng is None or cam.path.startswith("<") or len(rng[0]) < 2:
            return [cam]
        times = rng[0]
        key = (cam.path, width, height, tuple(times))
        if self._shadow_cams is None or self._shadow_cams[0] != key:
            from hdfx.camera import camera_state

            prim = self.index.sprims.get(cam.path)
            if prim is None:
                return [cam]
            cams = []
            for t in times:
                gf, scale = self.delegate.get_camera(cam.path, _time_code(t))
                if camera_problem(gf) is not None:
                    continue        # that frame fails on its own; it frames no shadow
                cams.append(camera_state(gf, width, height, cam.path,
                                         self.settings.conform_policy, scale))
            cams = cams or [cam]
            self._shadow_cams = (key, cams)
        return self._shadow_cams[1]

    def _shadow_plan(self, packed, cam: CameraState, width: int, height: int):
        """The shadow plan (passes/shadow_maps.py: maps, resolutions, atlas rectangles,
        distant fits) and the light block's shader configuration with the shadowed lights'
        bits. Re-planned when the lights or the layout changed, or a distant fit no longer
        holds this frame's receivers."""
        from dataclasses import replace

        bounds = self.index.draw_items.scene_bounds()
        cams = self._shadow_cameras(cam, width, height)
        key = (id(packed), self.settings.shadow_resolution, self.settings.shadow_filter,
               self.settings.shadow_cascades,
               id(cams) if len(cams) > 1 else cam.view.tobytes() + cam.projection.tobytes(),
               width, height, None if bounds is None else bounds.tobytes())
        if key == self._plan_key:
            return self._planned
        dome_reqs = self._dome_shadow_requests(packed)
        plan = plan_shadows(list(packed.shadow_requests) + dome_reqs, bounds, cams, width,
                            height,
                            self.settings.shadow_resolution, self.settings.shadow_filter,
                            self._shadow_fits, self._shadow_res,
                            self.settings.shadow_cascades)
        for u in plan.unshadowed:
            self.delegate.warn(u)
        groups, table = light_groups(packed.slots, plan.records, plan.modes, plan.cascades)
        config = replace(packed.config, groups=groups, shadow_cascades=bool(plan.cascades),
                         shadow_many_records=any(r >= EXTRA_LIGHT_RECORDS
                                                 for r in plan.records),
                         dome_shadowmaps=len(dome_reqs) if all(
                             q.record in plan.records for q in dome_reqs) else 0)
        block = packed.block[:len(packed.block) - len(table)] + table
        planned = replace(packed, config=config, shadows=plan.views, shadow_block=plan.block,
                          block=block)
        if config == self._planned_config:
            planned = replace(planned, config=self._planned_config)
        self._plan, self._plan_key, self._planned = plan, key, planned
        self._planned_config = config
        return planned

    def _dome_volume_config(self, config, packed):
        """(config with HAS_DOME_VOLUME, texture unit -> texture) when dome_occlusion is
        "volume" (passes/dome_volume.py): the grid is traced again only for what moved since
        the last frame (the draw items' world triangles), else ``(config, {})``."""
        from dataclasses import replace

        if not (config.dome and self.settings.dome_occlusion == "volume"
                and self.settings.shading != "unlit" and self._dome_casts()):
            return config, {}
        from hdfx.passes.dome_volume import DomeVolume, flatten_positions

        items = self.index.draw_items
        key = (items.layout_version, items.data_version)
        if self._dome_volume is None:
            self._dome_volume = DomeVolume(self.settings.dome_volume_directions,
                                           self.settings.dome_volume_cells)
        vol = self._dome_volume
        vol.last_ms = 0.0
        if key != self._dome_volume_key:
            t0 = _time.perf_counter()
            data = flatten_positions(items, vol.flat_cache)
            dome = packed.dome
            env = dome.texture.environment if dome.texture is not None else None
            env_key = None if env is None else (id(env.pixels), env.to_world.tobytes())
            if vol.update(data, env, env_key):
                vol.upload(self.gl.ctx)
            vol.last_ms = (_time.perf_counter() - t0) * 1e3
            self._dome_volume_key = key
        textures = vol.bindings()
        if not textures:
            return config, {}
        if self._vol_config is None or self._vol_config[0] is not config:
            self._vol_config = (config, replace(config, dome_volume=True))
        return self._vol_config[1], textures

    def _dome_casts(self) -> bool:
        """Whether a dome of the stage keeps ``inputs:shadow:enable`` on (the fallback): a
        dome with it off is unoccluded, as the reference renderer traces it."""
        from hdfx.lights.common import shadow_enabled

        domes = [p for p in self._light_prims or [] if p.type_name.startswith("DomeLight")
                 and p.state is not None and p.state.visible]
        return not domes or any(shadow_enabled(p.state.params) for p in domes)

    def _dome_shadow_requests(self, packed) -> list:
        """The dome's own occlusion maps (dome_occlusion "shadowmaps", full shading, a dome in
        the scene): one hard orthographic request per direction of passes/dome_shadows.py,
        the directions chosen again only when the dome (its map, orientation) or K changes."""
        from hdfx.passes.dome_shadows import dome_directions, dome_requests

        dome = packed.dome
        if dome is None or self.settings.dome_occlusion != "shadowmaps" or \
                self.settings.shading == "unlit" or not self._dome_casts():
            return []
        env = dome.texture.environment if dome.texture is not None else None
        path = dome.texture.path if dome.texture is not None else next(
            (p.path for p in self._light_prims or [] if p.type_name == "DomeLight"), "/dome")
        key = (path, self.settings.dome_shadow_directions, str(self.delegate.up_axis),
               None if env is None else (id(env.pixels), env.to_world.tobytes()))
        if self._dome_dirs is None or self._dome_dirs[0] != key:
            dirs, weights = dome_directions(self.settings.dome_shadow_directions, env,
                                            str(self.delegate.up_axis))
            self._dome_dirs = (key, dome_requests(path, dirs, weights))
        return self._dome_dirs[1]

    def _apply_links(self, packed) -> dict:
        """Light linking and shadow linking (the lights' collection:lightLink and
        collection:shadowLink): per-item light masks for the instance rows, and per-light
        caster masks for the shadow pass. Computed only when a light or the layout changes,
        and only for lights whose collections are not the default (everything)."""
        items = self.index.draw_items
        key = (id(packed), items.layout_version)
        if key == self._links_key:
            return self._casters
        lights = {p.path: p for p in self._light_prims or []}
        masks = np.full(len(items), 0xFFFFFFFF, np.uint32)
        casters: dict[str, np.ndarray] = {}
        paths = [m.path for m in items.meshes]
        for bit, path in packed.light_bits:
            lit, cast = lights[path].linked(paths) if path in lights else (None, None)
            if lit is not None:
                masks[~lit] &= np.uint32(~np.uint32(1 << bit))
            if cast is not None:
                casters[path] = cast
        with_bits = {path for _, path in packed.light_bits}
        for slot, kind, bit, _, path in packed.slots:
            if bit < 0 and path not in with_bits and path in lights and any(
                    x is not None for x in lights[path].linked(paths)):
                self.delegate.warn(f"{path}: light and shadow linking cover the first 16 sphere "
                                   f"lights; its collections are ignored (it lights and "
                                   f"shadows everything)")
        if self.registry.set_light_masks(masks):
            self.registry.commit_instances(items)       # this frame already sees them
        self._links_key, self._casters = key, casters
        return casters

    def _background(self, packed, cam: CameraState, targets: dict) -> None:
        """With a visible dome (--enableDomeLightVisibility), the dome under everything drawn:
        its uniform radiance plus, for a textured dome, mip 0 of its map, exposure-scaled,
        at alpha 1 (passes/dome_pass.py); otherwise the background stays transparent."""
        if self.settings.dome_visible and packed.dome is not None and \
                self.settings.shading != "unlit":
            self.dome_pass.execute(targets, cam, packed.dome)

    def _dome_environment(self, light, prefilter: bool) -> tuple:
        """(DomeTexture or None, note or None) of a textured dome: its texture loaded at full
        resolution (once per file and format), oriented by the light's transform and poleAxis
        and, when ``prefilter``, prefiltered (or loaded from $HDFX_CACHE_DIR/environments);
        the time it took goes into the frame's ``ms["dome_prefilter"]`` and
        ``self.dome_prefilter``."""
        from hdfx.materials.environment import Environment, dome_to_world
        from hdfx.passes.lighting import DomeTexture
        from hdfx.textures.loader import TextureError, TextureRequest, load

        p = light.state.params
        tex = p.get("inputs:texture:file")
        fmt = str(p.get("inputs:texture:format") or "automatic")
        key = (light.path, getattr(tex, "resolvedPath", "") or getattr(tex, "path", ""), fmt)
        rec = self._dome_envs.get(key)
        note = None
        if rec is None:
            rec = self._dome_envs[key] = {"env": None, "pre": None, "mean": None}
            try:
                img = load(TextureRequest(tex.path, self.delegate.layer_of(
                    light.path, "inputs:texture:file"), "raw"))
                if isinstance(img, dict):
                    raise TextureError(f"{tex.path}: <UDIM> is not a dome texture")
                env = Environment(img.pixels, fmt, name=light.path)
                rec["env"], rec["mean"] = env, env.mean_radiance()
                note = "; ".join(env.notes) or None
            except TextureError as exc:
                return None, f"{light.path}: {exc}; the dome lights with its colour only"
        if rec["env"] is None:
            return None, None
        env = rec["env"].oriented(dome_to_world(light.state.transform, light.type_name,
                                                p.get("poleAxis"), str(self.delegate.up_axis)))
        if prefilter and rec["pre"] is None:
            method = self.settings.dome_prefilter
            if method == "auto":
                from hdfx.passes.dome_prefilter import MAX_SAMPLES

                wide = env.level0_width(self.settings.dome_resolution) > GL_PREFILTER_MIN_WIDTH
                fits = self.settings.dome_prefilter_samples <= MAX_SAMPLES
                method = "gl" if wide and fits else "numpy"
            pre = rec["pre"] = env.prefiltered(
                self.settings.dome_resolution, self.settings.dome_prefilter_samples,
                levels_fn=self.dome_prefilter_pass.levels if method == "gl" else None,
                method=method)
            self._dome_ms += pre.ms
            self.dome_prefilter[light.path] = {
                "ms": round(pre.ms, 3), "cached": pre.cached,
                "resolution": int(pre.levels[0].shape[1]), "levels": len(pre.levels),
                "samples": int(self.settings.dome_prefilter_samples),
                "method": method}
        return DomeTexture(light.path, env, rec["pre"] if prefilter else None,
                           rec["mean"]), note

    def _read_back(self, targets: dict, aovs: tuple[str, ...], w: int, h: int) -> dict:
        out = {}
        for name in aovs:
            tex = targets["resolved"][name]
            comps = tex.components
            dtype = {"f1": np.uint8, "f2": np.float16, "f4": np.float32, "u4": np.uint32}[
                tex.dtype]
            arr = np.frombuffer(tex.read(), dtype).reshape(h, w, comps)[::-1]
            if name == "primId":
                arr = arr.astype(np.int64)
                arr = np.where(arr == 0, -1, arr).astype(np.int32)
            elif name == "normal":
                arr = arr[..., :3].astype(np.float32)
            else:
                arr = arr.astype(np.float32)
            out[name] = np.ascontiguousarray(arr)
        return out

    def prim_id_map(self) -> dict[int, str]:
        return dict(self.index.prim_id_paths)

    def _release_state(self) -> None:
        """Release what ``_fresh_state`` made: the passes' own GL objects, the registry's,
        and the previous stage's change listener."""
        listener = getattr(self.delegate, "_listener", None)
        if listener is not None:
            listener.Revoke()
            self.delegate._listener = None
        self.shadow_pass.forget()
        self.post_aa_pass.release()
        if getattr(self, "_dome_volume", None) is not None:
            self._dome_volume.release()
            self._dome_volume = None
        self.registry.release()
        self._dome_envs.clear()
        self.index = self.delegate = self.stage = None

    def close(self) -> None:
        """Release the GL resources; the context too when this engine created it. Safe to
        call more than once."""
        if self._closed:
            return
        self._closed = True
        self.gl.make_current()
        self._release_state()
        if self._owns_gl:
            self.gl.release()


AUTO_TEXTURE_MIN = 64       # px: the smallest automatic texture size


_HEAP_BOUNDED = False


def bound_heap() -> None:
    """Fix glibc's mmap threshold at 128 KiB (once per process). By default glibc raises the
    threshold to the largest block freed so far, after which every per-frame image buffer
    (readbacks, decoded textures) comes from the heap and its freed space is kept: a 200-frame
    soak grew 140 kB per frame that way; with the fixed threshold large buffers are mapped and
    returned to the system when freed (3 kB per frame, tests/test_soak.py)."""
    global _HEAP_BOUNDED
    if _HEAP_BOUNDED:
        return
    _HEAP_BOUNDED = True
    try:
        import ctypes

        libc = ctypes.CDLL(None)
        libc.mallopt(-3, 128 * 1024)      # M_MMAP_THRESHOLD
    except (OSError, AttributeError):
        pass                              # not glibc: nothing to do


def default_texture_memory_mb() -> int:
    """The default texture budget: an eighth of the machine's physical memory, between
    256 MiB and 2 GiB (so with 2 GiB a single texture is decoded at 4096 texels a side at
    most)."""
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        total = 8 * 2**30
    return int(min(2048, max(256, total // 8 // 2**20)))


def _texture_screen_sizes(rows: list[tuple], cams: list[tuple], n_items: int,
                          pairs: list[tuple], n_keys: int) -> np.ndarray:
    """The largest on-screen size (px) per texture key over all frames, vectorised over
    frames and instances at once: each instance box's 8 corners projected by its frame's
    camera, the larger pixel extent of their bounding rectangle (inf when a corner lies
    behind the camera), 0 when the box is outside the frustum; per item the maximum, then per
    texture the item's size times its texels per item width."""
    if not rows or n_keys == 0:
        return np.zeros(n_keys)
    boxes = np.concatenate([r[0] for r in rows])                      # (R,2,3)
    item = np.concatenate([r[1] for r in rows])                       # (R,)
    frame = np.concatenate([np.full(len(r[0]), f) for f, r in enumerate(rows)])
    vp = np.stack([c[0] for c in cams])                               # (F,4,4)
    half_px = np.array([(c[1] * 0.5, c[2] * 0.5) for c in cams])      # (F,2)
    corner = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)])
    pts = np.stack([boxes[:, corner[:, 0], 0], boxes[:, corner[:, 1], 1],
                    boxes[:, corner[:, 2], 2], np.ones((len(boxes), 8))], axis=-1)
    clip = np.einsum("rij,rkj->rki", vp[frame], pts)                  # (R,8,4)
    # Frustum test of the box (the GL clip planes; any corner inside each plane's half).
    planes = np.stack([vp[:, 3] + vp[:, 0], vp[:, 3] - vp[:, 0], vp[:, 3] + vp[:, 1],
                       vp[:, 3] - vp[:, 1], vp[:, 3] + vp[:, 2], vp[:, 3] - vp[:, 2]], 1)
    d = np.einsum("rkj,rpj->rpk", pts, planes[frame])                 # (R,6,8)
    visible = np.all(d.max(axis=2) >= 0, axis=1)
    w = clip[..., 3]
    in_front = np.all(w > 1e-9, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc = clip[..., :2] / np.where(w > 1e-9, w, 1.0)[..., None]
    extent = (ndc.max(axis=1) - ndc.min(axis=1)) * half_px[frame]     # (R,2) px
    size = np.where(in_front, extent.max(axis=1), np.inf)
    size = np.where(visible, size, 0.0)
    per_item = np.zeros(n_items)
    np.maximum.at(per_item, item, size)
    needed = np.zeros(n_keys)
    p_item = np.concatenate([p[0] for p in pairs])
    p_key = np.concatenate([p[1] for p in pairs])
    p_span = np.concatenate([p[2] for p in pairs])
    if len(p_item):
        np.maximum.at(needed, p_key, per_item[p_item] * p_span)
    return needed


def _near_far_from_projection(p: np.ndarray) -> tuple[float, float]:
    a, b = p[2, 2], p[2, 3]
    if abs(p[3, 3] - 1.0) < 1e-9:      # orthographic: z_ndc = a z + b
        return (b + 1) / a, (b - 1) / a
    return b / (a - 1), b / (a + 1)


class EngineThread:
    """An engine living on its own worker thread; calls are queued and run there."""

    def __init__(self, settings: RenderSettings | None = None) -> None:
        self._jobs: Queue = Queue()
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, args=(settings,), daemon=True,
                                        name="hdfx-engine")
        self._thread.start()
        self._ready.wait()
        if self._error:
            raise self._error

    def _run(self, settings) -> None:
        try:
            self.engine = Engine(settings=settings)
        except BaseException as exc:  # reported to the creating thread
            self._error = exc
            self._ready.set()
            return
        self._ready.set()
        while True:
            fn, done = self._jobs.get()
            if fn is None:
                self.engine.close()
                done.put((None, None))
                return
            try:
                done.put((fn(self.engine), None))
            except BaseException as exc:
                done.put((None, exc))

    def call(self, fn: Callable[[Engine], Any]) -> Any:
        done: Queue = Queue()
        self._jobs.put((fn, done))
        result, exc = done.get()
        if exc is not None:
            raise exc
        return result

    def close(self) -> None:
        done: Queue = Queue()
        self._jobs.put((None, done))
        done.get()
        self._thread.join()


__all__ = ["AOVS", "Engine", "EngineThread", "Frame", "RenderSettings"]
