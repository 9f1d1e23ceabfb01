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
import threading
import time as _time
from dataclasses import dataclass, field
from queue import Queue
from typing import Any, Callable

import numpy as np
from pxr import Usd

from hdfx.camera import camera_state, image_size
from hdfx.errors import HdfxError
from hdfx.gl.context import GLContext, create_context
from hdfx.gl.resource_registry import ResourceRegistry
from hdfx.index.prims import Camera, CameraState, Light
from hdfx.index.render_index import RenderIndex
from hdfx.passes.color_pass import ColorPass
from hdfx.passes.lighting import MAX_DISTANT_SHADOWS, MAX_SHADOWS, pack_lights
from hdfx.passes.shadow_pass import ShadowPass
from hdfx.passes.main_pass import MainPass
from hdfx.passes.resolve_pass import ResolvePass
from hdfx.usd.scene_delegate import DEFAULT_PURPOSES, SceneDelegate, framing_camera
from hdfx.usd.stage import open_stage

AOVS = ("color", "depth", "normal", "primId")
REBUILT_KEYS = ("programs", "textures", "buffers", "shadow_maps")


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
    # "union": an animated material's feature set is decided over the frame range being
    # rendered (one program); "segment": per time (a new program when features change).
    specialisation: str = "union"
    # False: every prim, program, texture, buffer and shadow map is rebuilt each frame
    # (the 2004 paper's behaviour; the baseline of `hdfx bench tracking`).
    change_tracking: bool = True
    dome_visible: bool = False            # usdrecord's --enableDomeLightVisibility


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

    @property
    def world_to_ndc(self) -> np.ndarray:
        return self.camera.projection @ self.camera.view


def _time_code(t: float | None) -> float:
    return math.nan if t is None else float(t)


class Engine:
    def __init__(self, gl: GLContext | None = None, settings: RenderSettings | None = None):
        self._owns_gl = gl is None
        self.gl = gl or create_context()
        self.settings = settings or RenderSettings()
        self.registry = ResourceRegistry(self.gl)
        software = any(k in self.gl.renderer.lower() for k in ("llvmpipe", "softpipe", "swrast"))
        self.registry.anisotropy = float(self.settings.anisotropy if self.settings.anisotropy
                                         is not None else (1.0 if software else 16.0))
        self.registry.texture_max_size = self.settings.texture_max_size
        self.main_pass = MainPass(self.registry)
        self.resolve_pass = ResolvePass(self.registry)
        self.color_pass = ColorPass(self.registry)
        self.shadow_pass = ShadowPass(self.registry)
        self.index: RenderIndex | None = None
        self.delegate: SceneDelegate | None = None
        self.stage: Usd.Stage | None = None
        self.populate_report = None
        self._light_prims = None
        self._light_index_version = -1
        self._packed = None
        self._packed_key = None
        self._packed_view = None
        self._dome_means: dict = {}
        self._links_key = None
        self._casters: dict = {}

    # ------------------------------------------------------------------ stage
    def open(self, stage: str | Usd.Stage, mask: list[str] | None = None) -> SceneDelegate:
        opened: list[str] = []
        if isinstance(stage, str):
            stage = open_stage(stage, mask, warnings=opened)
        self.stage = stage
        self.index = RenderIndex()
        self.delegate = SceneDelegate(stage, self.index, purposes=self.settings.purposes)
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

    def prepare_range(self, times: list[float | None]) -> list[dict]:
        """Decide animated materials' feature sets over ``times`` (settings.specialisation);
        returns the ``specialisation`` stats entries, one per animated material."""
        from hdfx.index.prims import Material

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
        return entries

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
            gf = framing_camera(self.index.draw_items.scene_bounds(), aspect,
                                self.delegate.up_axis)
            w, h = image_size(gf, width, height)
            return camera_state(gf, w, h, "<framing camera>", self.settings.conform_policy), w, h
        prim: Camera = self.index.sprims[path]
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

    def render(self, time: float | None = None, camera: Any = None, width: int | None = None,
               height: int | None = None, aovs: tuple[str, ...] = ("color",),
               display: str | None = None) -> Frame:
        """Render ``time`` (None: the Default time code). ``display`` ("sRGB" or "disabled")
        also runs the GPU colour pass: ``frame.display`` is then (H,W,4) uint8, straight
        alpha, for 8-bit display-referred files."""
        if self.delegate is None:
            raise HdfxError("no stage is open")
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
        cam, w, h = self._camera(camera, width, height)
        packed = self._lights(cam)
        casters = self._apply_links(packed)
        ts = _time.perf_counter()
        if self.settings.shading != "unlit":
            versions = {p.path: id(p.state) for p in self._light_prims or []}
            self.shadow_pass.execute(self.index.draw_items, packed.shadows, versions,
                                     MAX_SHADOWS + MAX_DISTANT_SHADOWS, casters)
            self.gl.ctx.finish()
        ms["shadows"] = (_time.perf_counter() - ts) * 1e3
        targets = self.registry.render_targets(w, h, self.samples, internal,
                                               self.settings.color_target)
        t3 = _time.perf_counter()
        stats = self.main_pass.execute(self.index.draw_items, cam, targets, internal,
                                       self.gl.clip_control, packed.config, packed.block,
                                       self.registry.materials_version,
                                       unlit=self.settings.shading == "unlit",
                                       background=self._background(packed, cam))
        self.gl.ctx.finish()
        t4 = _time.perf_counter()
        ms["draw"] = (t4 - t3) * 1e3
        self.resolve_pass.execute(targets)
        self.gl.ctx.finish()
        t5 = _time.perf_counter()
        ms["resolve"] = (t5 - t4) * 1e3
        out = self._read_back(targets, aovs, w, h)
        display_px = self.color_pass.execute(targets, display) if display else None
        t6 = _time.perf_counter()
        ms["readback"] = (t6 - t5) * 1e3
        ms["total"] = (t6 - t0) * 1e3
        counters = self.registry.take_counters()
        rebuilt = {k: int(counters.get(k, 0)) for k in REBUILT_KEYS}
        return Frame(time=t, camera=cam, width=w, height=h, aovs=out, ms=ms, rebuilt=rebuilt,
                     counters=dict(counters), draw_calls=stats.draw_calls,
                     instances_drawn=stats.instances_visible, display=display_px)

    def _lights(self, cam: CameraState):
        """The packed light block, rebuilt only when a light changed (or, for the camera
        headlight, the camera moved)."""
        lights = self._light_prims
        if lights is None or self.index.version != self._light_index_version:
            lights = self._light_prims = list(self.index.prims_of(Light))
            self._light_index_version = self.index.version
        key = (tuple(id(p.state) for p in lights), self.settings.headlight,
               self.index.draw_items.layout_version)
        if self._packed is not None and key == self._packed_key and not (
                self._packed.headlight and not np.array_equal(self._packed_view, cam.view)):
            return self._packed
        packed = pack_lights(lights, cam, self.settings.headlight,
                             self.index.draw_items.scene_bounds(), self._dome_mean)
        for note in packed.notes:
            self.delegate.warn(note)
        for u in packed.unsupported:
            self.delegate.warn(f"{u}: this light type is not shaded yet; it emits nothing")
        for u in packed.unshadowed:
            self.delegate.warn(u)
        self._packed, self._packed_key, self._packed_view = packed, key, cam.view.copy()
        return packed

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
        from pxr import Sdf

        for bit, path in packed.light_bits:
            light_q, shadow_q = lights[path].links if path in lights else (None, None)
            if light_q is not None:
                off = np.array([not light_q.IsPathIncluded(Sdf.Path(p)) for p in paths], bool)
                masks[off] &= np.uint32(~np.uint32(1 << bit))
            if shadow_q is not None:
                casters[path] = np.array([shadow_q.IsPathIncluded(Sdf.Path(p)) for p in paths],
                                         bool)
        if self.registry.set_light_masks(masks):
            self.registry.commit_instances(items)       # this frame already sees them
        self._links_key, self._casters = key, casters
        return casters

    def _background(self, packed, cam: CameraState) -> tuple:
        """Transparent black, or with a visible dome its radiance at alpha 1 (a textureless
        dome only: a textured one is not drawn until the environment map lands)."""
        if not self.settings.dome_visible or packed.dome_radiance is None:
            return (0.0, 0.0, 0.0, 0.0)
        if packed.dome_textured:
            self.delegate.warn("a visible textured dome is not drawn yet (its map is not "
                               "prefiltered); the background stays transparent")
            return (0.0, 0.0, 0.0, 0.0)
        c = np.minimum(np.asarray(packed.dome_radiance, float) * cam.exposure_scale, 65000.0)
        return (float(c[0]), float(c[1]), float(c[2]), 1.0)

    def _dome_mean(self, light) -> tuple:
        """A textured dome's mean radiance (solid-angle weighted lat-long mean), until the
        prefiltered environment lands; said once as an approximation, never silently."""
        from hdfx.textures.loader import TextureError, TextureRequest, load

        tex = light.state.params.get("inputs:texture:file")
        key = (light.path, getattr(tex, "resolvedPath", "") or getattr(tex, "path", ""))
        if key in self._dome_means:
            return self._dome_means[key]
        try:
            img = load(TextureRequest(tex.path, self.delegate.layer_of(light.path,
                                                                     "inputs:texture:file"),
                                      "raw"))
            px = img.pixels[..., :3] if img.pixels.shape[2] >= 3 else np.repeat(
                img.pixels[..., :1], 3, axis=2)
            h = px.shape[0]
            lat = (np.arange(h) + 0.5) / h * np.pi - 0.5 * np.pi
            w = np.cos(lat)[:, None, None]
            mean = (px * w).sum(axis=(0, 1)) / (w.sum() * px.shape[1])
            result = (mean, f"{light.path}: dome texture prefiltering is not implemented yet; "
                            f"lit uniformly with the map's mean radiance {np.round(mean, 3)}")
        except TextureError as exc:
            result = (None, f"{light.path}: {exc}; the dome lights with its colour only")
        self._dome_means[key] = result
        return result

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

    def close(self) -> None:
        """Release the GL resources; the context too when this engine created it."""
        self.registry.release()
        if self._owns_gl:
            self.gl.release()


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
