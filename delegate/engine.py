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
from hdfx.index.prims import Camera, CameraState
from hdfx.index.render_index import RenderIndex
from hdfx.passes.ao_pass import DomeOcclusionPass
from hdfx.passes.color_pass import ColorPass
from hdfx.passes.dome_pass import DomeBackgroundPass
from hdfx.passes.lighting import LightLinks, LightPacking
from hdfx.passes.shadow_maps import MAX_CASCADES, ShadowPlanner
from hdfx.passes.dome_prefilter import DomePrefilterPass
from hdfx.passes.shadow_pass import ShadowPass
from hdfx.passes.main_pass import MainPass
from hdfx.passes.post_aa_pass import MODES as POST_AA_MODES
from hdfx.passes.post_aa_pass import PostAAPass
from hdfx.passes.resolve_pass import ResolvePass
from hdfx.usd.scene_delegate import DEFAULT_PURPOSES, SceneDelegate
from hdfx.usd.stage import open_stage
from hdfx.textures.auto_size import (AUTO_TEXTURE_MIN, auto_sizes,  # noqa: F401
                                     texture_pairs, texture_screen_sizes)
from hdfx.usd.validity import camera_problem, format_time

AOVS = ("color", "depth", "normal", "primId")
MAX_SUPERSAMPLE = 4
REBUILT_KEYS = ("programs", "textures", "buffers", "shadow_maps")
# Textured domes whose prefiltered level 0 is wider than this prefilter on GL ("auto";
# textures/light_files.py, where the registry's commit prefilters).
from hdfx.textures.light_files import GL_PREFILTER_MIN_WIDTH  # noqa: E402,F401


@dataclass
class RenderSettings:
    samples: int = 4                      # MSAA samples asked for (1 = none)
    # Supersampling: the main pass renders N x N texels a frame pixel (each with `samples`
    # MSAA samples) and the resolve box-filters them into the pixel, as the reference
    # renderer integrates a pixel (passes/resolve_pass.py). 1..4; costs about N^2 the
    # per-pixel work. Shadow maps and texture sizes stay planned for the frame's pixels.
    supersample: int = 1
    purposes: tuple[str, ...] = DEFAULT_PURPOSES
    headlight: bool = True                # usdview's camera light when the stage has no lights
    conform_policy: str = "expandAperture"
    color_target: str = "f2"              # fp16 colour targets (fp32: "f4")
    shading: str = "full"                 # "full" | "unlit" (surface colour, no lights)
    # Anisotropic texture filtering. None: 16 on GPU drivers, 1 on llvmpipe, whose software
    # anisotropic filter measured 37 s per sample-shot frame at 4x against 57 ms at 1x.
    anisotropy: float | None = None
    # Mip LOD bias of the material textures. The reference box-filters each pixel (point
    # samples of the full-size texture averaged over it) while trilinear filtering at the
    # pixel's LOD blends wider than that - more so at grazing angles with anisotropy 1:
    # -0.5 measured closest to it (README "Accuracy and cost", texture LOD bias).
    texture_lod_bias: float = -0.5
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
    # The automatic resolution's map texels per screen pixel across the receivers
    # (passes/shadow_maps.py DEFAULT_TEXELS; omni faces half).
    shadow_texels: float = 4.0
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
    # "volume": the specular visibility along the reflection vector r. "glossy" (default):
    # for lobes narrower than alpha 0.3 the grid's order-2 coefficients deconvolved from the
    # clamped cosine (sharper along r; shaders/shadows.glsl); "cosine": read through the
    # clamped cosine around r for every lobe (the model before; README "Accuracy and cost").
    dome_specular_occlusion: str = "glossy"
    # The dome's split-sum terms (A, B): "table" (materials/dfg.py, integrated from the numpy
    # BRDF, one texture lookup) or "analytic" (Karis 2014's closed-form fit, no lookup).
    dfg: str = "table"
    # Sphere lights: "area" (exact horizon-aware form factor + representative point, the
    # default) or "point" (a point of the same power at the centre, as HdStorm lights them).
    area_lights: str = "area"
    # Area lights' specular: "auto" (linearly transformed cosines fitted to the BRDF,
    # materials/ltc.py, for rect, disk and cylinder lights; sphere lights keep the
    # representative point, 8x cheaper per light on llvmpipe), "ltc" (the LTC for sphere
    # lights too) or "point" (Karis's representative point for all, the model before).
    area_specular: str = "auto"
    # Post-process anti-aliasing of the resolved colour: "none" or "fxaa"
    # (passes/post_aa_pass.py); on top of MSAA when both are asked for.
    post_aa: str = "none"
    # Specular anti-aliasing: "on" widens every GGX lobe by the screen-space variation of the
    # shading normal (Tokuyoshi & Kaplanyan 2021, shaders/material_inputs.glsl), "off" shades
    # the lobe as authored; README "Accuracy and cost" for the measurements.
    specular_aa: str = "off"
    # Subdivision surfaces: usdrecord's --complexity, low|medium|high|veryhigh = uniform
    # refinement levels 0-3 (low draws the control cage; geometry/subdivision.py).
    complexity: str = "low"
    # Opaque and cut-out UsdPreviewSurface materials: "deferred" (a G-buffer under MSAA, then
    # one lighting pass per pixel; passes/deferred.py) or "forward" (every fragment lit, the
    # A/B baseline). Translucent items, OIT, external effects and unlit shading are forward
    # either way.
    shading_path: str = "deferred"
    # The deferred lighting pass's per-tile light lists (passes/light_tiles.py): the tile
    # size in pixels (8, 16 or 32), or 0 for none (every pixel walks every light).
    light_tiles: int = 16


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
                              ("shading_path", ("deferred", "forward")),
                              ("area_specular", ("auto", "ltc", "point")),
                              ("specular_aa", ("off", "on")),
                              ("dome_specular_occlusion", ("glossy", "cosine")),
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
        tx = (settings or RenderSettings()).shadow_texels
        if not (isinstance(tx, (int, float)) and not isinstance(tx, bool)
                and math.isfinite(tx) and 0.25 <= tx <= 16.0):
            raise HdfxError(f"shadow_texels (--shadowTexels) must be a number of map texels per "
                            f"screen pixel in 0.25..16, not {tx!r}")
        bias = (settings or RenderSettings()).texture_lod_bias
        if not (isinstance(bias, (int, float)) and not isinstance(bias, bool)
                and math.isfinite(bias) and -4.0 <= bias <= 4.0):
            raise HdfxError(f"texture LOD bias (--textureLodBias) must be a number of mip "
                            f"levels in -4..4, not {bias!r}")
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
        ss = (settings or RenderSettings()).supersample
        if not (isinstance(ss, int) and not isinstance(ss, bool) and 1 <= ss <= MAX_SUPERSAMPLE):
            raise HdfxError(f"supersample (--supersample) must be an integer in "
                            f"1..{MAX_SUPERSAMPLE} (texels a side per pixel), not {ss!r}")
        for name, flag, lo, hi in (("dome_volume_cells", "--domeVolumeCells", 512, 1 << 22),
                                    ("dome_volume_directions", "--domeVolumeDirections", 8,
                                     512)):
            v = getattr(settings or RenderSettings(), name)
            if not (isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi):
                raise HdfxError(f"{name} ({flag}) must be an integer in {lo}..{hi}, "
                                f"not {v!r}")
        lt = (settings or RenderSettings()).light_tiles
        if lt not in (0, 8, 16, 32) or isinstance(lt, bool):
            raise HdfxError(f"RenderSettings.light_tiles must be 0 (off), 8, 16 or 32 pixels, "
                            f"not {lt!r}")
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
        self.registry.lod_bias = float(self.settings.texture_lod_bias)
        mb = self.settings.texture_memory
        mb = default_texture_memory_mb() if mb is None else mb
        self.registry.texture_budget = int(mb) * 2**20 if mb else None
        self.main_pass = MainPass(self.registry)
        self.main_pass.transparency = self.settings.transparency
        self.main_pass.shading_path = self.settings.shading_path
        self.main_pass.deferred.tile = self.settings.light_tiles
        self.resolve_pass = ResolvePass(self.registry)
        self.post_aa_pass = PostAAPass(self.registry)
        self.color_pass = ColorPass(self.registry)
        self.shadow_pass = ShadowPass(self.registry)
        self.dome_prefilter_pass = DomePrefilterPass(self.registry)
        files = self.registry.light_files        # loaded in commit (textures/light_files.py)
        files.dome_resolution = self.settings.dome_resolution
        files.dome_samples = self.settings.dome_prefilter_samples
        files.dome_method = self.settings.dome_prefilter
        files.gl_levels = self.dome_prefilter_pass.levels
        self.ao_pass = DomeOcclusionPass(self.registry)
        self._vol_config: tuple | None = None      # (config, with the dome volume on)
        self._dome_volume = None                   # passes/dome_volume.DomeVolume
        self._dome_volume_key = None
        self._volume_on = False                    # this frame uses the dome grid
        self._volume_flatten_ms = 0.0
        self._volume_pending = None                # a started trace not yet joined
        self.index: RenderIndex | None = None
        self.delegate: SceneDelegate | None = None
        self.stage: Usd.Stage | None = None
        self.populate_report = None
        # What frames carry, each in the part it belongs to: the packed lights and their
        # shader-config variants (passes/lighting.py), the light-link masks, the shadow plan
        # with its fits, resolutions, range cameras and the dome's directions
        # (passes/shadow_maps.py, passes/dome_shadows.py); light files: the registry.
        self.lighting = LightPacking(self.registry)
        self.links = LightLinks(self.registry)
        self.shadow_planner = ShadowPlanner()
        self.dome_pass = DomeBackgroundPass(self.registry)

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
        self.registry.light_files.up_axis = str(self.delegate.up_axis)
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

    def _supersample(self, w: int, h: int) -> int:
        """RenderSettings.supersample, checked against the driver's largest target."""
        n = self.settings.supersample
        limit = self.gl.ctx.info["GL_MAX_TEXTURE_SIZE"]
        if n > 1 and max(w, h) * n > limit:
            raise HdfxError(f"supersample {n} at {w}x{h} needs {w * n}x{h * n} targets; this "
                            f"driver allows at most {limit} texels a side (lower "
                            f"--supersample or the image size)")
        return n

    def prepare_range(self, times: list[float | None], camera: Any = None,
                      width: int | None = None, height: int | None = None) -> list[dict]:
        """Decide, once for the frame range ``times``, what must not change within it:
        animated materials' feature sets (settings.specialisation) and, with
        ``texture_size = "auto"``, every texture's upload size for the ``camera`` and image
        size the range is rendered with. Returns the ``specialisation`` stats entries, one
        per animated material."""
        from hdfx.index.prims import Material

        self.gl.make_current()

        self.shadow_planner.range = (list(times), camera, width, height)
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
                frame_pairs = texture_pairs(self.index, items, keys)
                layout_seen = items.layout_version
            rows.append((items.aabbs.copy(), base + items.instance_item))
            cams.append((cam.projection @ cam.view, w, h))
            pairs.append((frame_pairs[0] + base, frame_pairs[1], frame_pairs[2]))
            base += len(items)
        sizes = texture_screen_sizes(rows, cams, base, pairs, len(keys))
        self.registry.set_texture_auto_sizes(auto_sizes(keys, sizes))
        self.registry.commit(self.index, list(pending.values()))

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
        self.shadow_planner.reset(carried=reset)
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
        # The dome grid's trace (Embree, no GL) starts on a worker thread here and runs
        # beside the shadow maps and the G-buffer draws (on llvmpipe a program's first draw
        # is its code generation, on this thread); the main pass joins it just before the
        # first program that reads the grid. ms["dome_volume"]: its update (overlapped),
        # ms["dome_volume_wait"]: what the draw waited for it.
        volume = self._dome_volume_begin(packed)
        ts = _time.perf_counter()
        packed = self._shadow_plan(packed, cam, w, h)
        casters = self._apply_links(packed)
        shadow_stats: list[dict] = []
        if self.settings.shading != "unlit":
            versions = {p.path: p.state_serial for p in self._light_prims or []}
            self.shadow_pass.execute(self.index.draw_items, self._plan, versions, casters)
            self.gl.finish()           # without the GIL: the dome grid's trace runs
            done = self.shadow_pass.last_ms
            shadow_stats = [dict(e, rendered=e["light"] in done,
                                 ms=round(done.get(e["light"], 0.0), 3))
                            for e in self._plan.info]
        ms["shadows"] = (_time.perf_counter() - ts) * 1e3
        targets = self.registry.render_targets(w, h, self.samples, internal,
                                               self.settings.color_target,
                                               self._supersample(w, h))
        t3 = _time.perf_counter()
        config = self._dome_occlusion(packed.config)
        config, late_textures = self._dome_volume_config(config, volume)
        try:
            stats = self.main_pass.execute(self.index.draw_items, cam, targets, internal,
                                           self.gl.clip_control, config, packed.block,
                                           self.registry.materials_version,
                                           unlit=self.settings.shading == "unlit",
                                           background=(0.0, 0.0, 0.0, 0.0),
                                           light_textures=self._light_textures(packed),
                                           late_textures=late_textures,
                                           dome_occlusion=self.ao_pass
                                           if config.dome_occlusion else None)
            if late_textures is not None:
                late_textures()         # joined and uploaded even if no program read it
        except BaseException:
            self._dome_volume_abandon(volume)
            raise
        ms["dome_volume"] = self._dome_volume.last_ms if late_textures is not None else 0.0
        ms["dome_volume_wait"] = volume.wait_ms if volume is not None else 0.0
        self._background(packed, cam, targets)
        self.gl.finish()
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
        """The light configuration of the main pass (passes/lighting.py
        ``LightPacking.shader_config``: the dfg / area-light variants and the dome's
        screen-space occlusion)."""
        return self.lighting.shader_config(config, self.settings, self.ao_pass,
                                           self.index.draw_items.scene_bounds,
                                           dome_casts=self._dome_casts())

    def _lights(self, cam: CameraState):
        """The packed light block (passes/lighting.py ``LightPacking``), rebuilt only when a
        light changed (or, for the camera headlight, the camera moved)."""
        return self.lighting.pack(self.index, cam, self.settings.headlight,
                                  self._dome_environment, self.delegate.warn)

    def _light_textures(self, packed) -> dict:
        """Texture unit -> texture of the packed lights' files: the IES table (0), the
        rect-light texture array (2); empty for scenes without them."""
        out = self.registry.light_textures()
        mode = self.settings.area_specular
        if (mode != "point" and packed.config.rect) or (mode == "ltc" and packed.config.sphere):
            from hdfx.materials.ltc import GL_UNIT

            out[GL_UNIT] = self.registry.ltc_texture()      # AREA_SPECULAR_LTC's table
        return out

    def _shadow_plan(self, packed, cam: CameraState, width: int, height: int):
        """The shadow plan and the light block's configuration with the shadowed lights'
        bits (passes/shadow_maps.py ``ShadowPlanner.plan_for``)."""
        return self.shadow_planner.plan_for(packed, cam, width, height, self.index,
                                            self.delegate, self.settings, self._light_prims)

    def _dome_volume_begin(self, packed):
        """When dome_occlusion is "volume" (passes/dome_volume.py): the grid's update for
        what moved since the last frame (the draw items' world triangles) started on a
        worker thread (``DomeVolume.start``), or None when nothing changed. Sets
        ``_volume_on`` for ``_dome_volume_config``. A trace that a failed frame left behind
        (an error between this call and the main pass) is joined and its grid dropped."""
        if self._volume_pending is not None:
            self._dome_volume_abandon(self._volume_pending)
        self._volume_on = (packed.config.dome and self.settings.dome_occlusion == "volume"
                           and self.settings.shading != "unlit" and self._dome_casts())
        if not self._volume_on:
            return None
        from hdfx.passes.dome_volume import DomeVolume, flatten_positions

        items = self.index.draw_items
        key = (items.layout_version, items.data_version)
        if self._dome_volume is None:
            self._dome_volume = DomeVolume(self.settings.dome_volume_directions,
                                           self.settings.dome_volume_cells)
        vol = self._dome_volume
        vol.last_ms = 0.0
        if key == self._dome_volume_key:
            return None
        t0 = _time.perf_counter()
        data = flatten_positions(items, vol.flat_cache)
        self._volume_flatten_ms = (_time.perf_counter() - t0) * 1e3
        if not data:                    # nothing to trace: update() would change nothing
            self._dome_volume_key = key
            return None
        dome = packed.dome
        env = dome.texture.environment if dome.texture is not None else None
        env_key = None if env is None else (id(env.pixels), env.to_world.tobytes())
        pending = vol.start(data, env, env_key)
        pending.key = key
        self._volume_pending = pending
        return pending

    def _dome_volume_config(self, config, pending):
        """(config with HAS_DOME_VOLUME, a callable that joins ``pending``, uploads the grid
        when it changed and returns texture unit -> texture) when the grid is in use, else
        ``(config, None)``. Whether the frame has the grid is known before the trace ends:
        it has once a grid was uploaded or the trace has triangles to meet."""
        from dataclasses import replace

        if not self._volume_on:
            return config, None
        vol = self._dome_volume
        if vol.textures is None and pending is None:
            return config, None
        done = []

        def textures() -> dict:
            if pending is not None and not done:
                done.append(True)
                self._volume_pending = None
                changed = pending.join()
                t0 = _time.perf_counter()
                if changed:
                    vol.upload(self.gl.ctx)
                vol.last_ms += self._volume_flatten_ms + (_time.perf_counter() - t0) * 1e3
                self._dome_volume_key = pending.key
            return vol.bindings()

        if self._vol_config is None or self._vol_config[0] is not config:
            self._vol_config = (config, replace(config, dome_volume=True))
        return self._vol_config[1], textures

    def _dome_volume_abandon(self, pending) -> None:
        """A frame that failed while the grid was being traced: wait for the worker and drop
        the grid (the next frame traces it again), so no half-known state is kept."""
        if pending is None:
            return
        self._volume_pending = None
        try:
            pending.join()
        except BaseException:   # the frame's own error is the one that propagates
            pass
        if self._dome_volume is not None:
            self._dome_volume.release()
        self._dome_volume = None
        self._dome_volume_key = None

    def _dome_casts(self) -> bool:
        """Whether a dome of the stage keeps ``inputs:shadow:enable`` on (the fallback): a
        dome with it off is unoccluded, as the reference renderer traces it."""
        from hdfx.lights.common import dome_casts

        return dome_casts(self._light_prims)

    def _apply_links(self, packed) -> dict:
        """Light and shadow linking: per-item light masks uploaded, per-light caster masks
        for the shadow pass (passes/lighting.py ``LightLinks``)."""
        return self.links.apply(packed, self._light_prims, self.index.draw_items,
                                self.delegate.warn)

    # Read-only views of the parts' state, for the tests and tools that look at it.
    @property
    def _light_prims(self) -> list | None:
        return self.lighting.light_prims

    @property
    def _packed(self):
        return self.lighting.packed

    @property
    def _variant_config(self) -> tuple | None:
        return self.lighting.variant_config

    @property
    def _plan(self):
        return self.shadow_planner.plan

    @property
    def _planned(self):
        return self.shadow_planner.planned

    def _background(self, packed, cam: CameraState, targets: dict) -> None:
        """With a visible dome (--enableDomeLightVisibility), the dome under everything drawn:
        its uniform radiance plus, for a textured dome, mip 0 of its map, exposure-scaled,
        at alpha 1 (passes/dome_pass.py); otherwise the background stays transparent."""
        if self.settings.dome_visible and packed.dome is not None and \
                self.settings.shading != "unlit":
            self.dome_pass.execute(targets, cam, packed.dome)

    def _dome_environment(self, light, prefilter: bool) -> tuple:
        """(DomeTexture or None, note or None) of a textured dome, as the registry's commit
        loaded (and prefiltered) it: textures/light_files.py ``LightFiles.dome``."""
        return self.registry.light_files.dome(light, prefilter)

    @property
    def dome_prefilter(self) -> dict[str, dict]:
        """Per textured dome: {"ms", "cached", "resolution", "levels", "samples",
        "method"} of its prefiltering (done in the registry's commit)."""
        return self.registry.light_files.dome_prefilter

    @property
    def _dome_envs(self) -> dict:
        """(light, file, format) -> {"env", "pre", "mean", "note"} of the loaded domes."""
        return self.registry.light_files.domes

    @property
    def _dome_ms(self) -> float:
        """Prefilter ms not yet reported in a frame's ``ms["dome_prefilter"]``."""
        return self.registry.light_files.dome_ms

    @_dome_ms.setter
    def _dome_ms(self, value: float) -> None:
        self.registry.light_files.dome_ms = value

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
        if getattr(self, "_volume_pending", None) is not None:
            self._dome_volume_abandon(self._volume_pending)     # a failed frame's trace
        if getattr(self, "_dome_volume", None) is not None:
            self._dome_volume.release()
            self._dome_volume = None
        self.registry.release()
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


def _near_far_from_projection(p: np.ndarray) -> tuple[float, float]:
    a, b = p[2, 2], p[2, 3]
    if abs(p[3, 3] - 1.0) < 1e-9:      # orthographic: z_ndc = a z + b
        return (b + 1) / a, (b - 1) / a
    return b / (a - 1), b / (a + 1)


class EngineThread:
    """An engine living on its own worker thread; calls are queued and run there."""

    def __init__(self, settings: RenderSettings | None = None, name: str = "hdfx-engine") -> None:
        self._jobs: Queue = Queue()
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, args=(settings,), daemon=True,
                                        name=name)
        self._thread.start()
        self._ready.wait()
        if self._error:
            raise self._error

    def _run(self, settings) -> None:
        try:
            self.engine = self._make(settings)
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

    def _make(self, settings):
        """What lives on the thread (``call``'s argument; ``close()`` at the end): an
        Engine here, a farm worker's render session in farm/dask_farm.py."""
        return Engine(settings=settings)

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
