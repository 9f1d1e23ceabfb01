"""The viewer's render service: the engine on its own thread and GL context, on its own copy
of the scene state, fed with the latest view request; frames come back as images.

    service = RenderService("shot.usda", ViewOptions(quality="preview"), on_result)
    service.submit(ViewRequest(time=1, camera="/World/main_cam", width=320, height=240))
    # on_result(ViewResult) is called on the service's thread: hand it to the GUI thread

Threads: ``EngineThread`` (hdfx.engine) owns the GL context; a driver thread takes the newest
request (older ones that were not started are dropped, so the window never queues frames),
applies queued edits and runs the render as one job on the engine thread. The engine thread
opens the stage itself: the window's panels read another ``Usd.Stage`` of the same file, and
every edit (visibility, activation, attribute values) is applied to both stages' session
layers (``apply_edit``), so no USD object is shared between threads.

The refined image is made exactly as ``hdfx render`` makes a PNG at the same settings
(``render_settings`` mirrors the CLI's settings, ``Engine.prepare_range`` is called for the
frame, the GPU colour pass encodes sRGB); tests/test_viewer.py compares them bit for bit.
Interactive frames use a second engine at the draft preset and a reduced image size.
"""
from __future__ import annotations

import math
import threading
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from hdfx.viewer.camera import FreeCamera

AOV_CHOICES = ("color", "depth", "normal", "primId")


@dataclass(frozen=True)
class ViewOptions:
    """What the user picks in the Display menu (the settings of the refined image)."""

    quality: str | None = None            # draft | preview | final | None (the CLI defaults)
    aa: int = 4                           # MSAA samples (the CLI's --aa)
    headlight: bool = True
    dome_visible: bool = False
    purposes: tuple[str, ...] = ("proxy",)
    conform_policy: str | None = None     # from --renderSettingsPrimPath
    complexity: str = "low"               # usdview's Display > Complexity (--complexity)


def render_settings(opts: ViewOptions, fast: bool = False):
    """RenderSettings exactly as ``hdfx render`` builds them from the same flags; ``fast``:
    the interactive setting (the draft preset, no MSAA)."""
    from hdfx.engine import RenderSettings
    from hdfx.quality import apply_preset

    purposes = tuple(p for p in opts.purposes)
    s = RenderSettings(samples=opts.aa, purposes=purposes, headlight=opts.headlight,
                       dome_visible=opts.dome_visible, complexity=opts.complexity)
    if opts.quality:
        keep = frozenset() if opts.aa == 4 else frozenset({"samples"})
        s = apply_preset(s, opts.quality, keep)
    if fast:
        s = apply_preset(s, "draft")
        s = replace(s, samples=1)
    if opts.conform_policy:
        s.conform_policy = opts.conform_policy
    return s


@dataclass(frozen=True)
class ColorChoice:
    mode: str = "sRGB"                    # sRGB | disabled | openColorIO
    config: str | None = None
    display: str | None = None
    view: str | None = None


@dataclass
class ViewRequest:
    time: float | None
    camera: Any                           # a camera prim path, None (framing) or FreeCamera
    width: int
    height: int
    fast: bool = False                    # the interactive setting
    scale: float = 1.0                    # image size factor of a fast frame
    aov: str = "color"
    exposure: float = 0.0                 # stops, applied before the display transform
    color: ColorChoice = ColorChoice()
    selection: str | None = None          # prim path to outline
    pick: tuple[int, int] | None = None   # viewport pixel to identify (x, y)
    reference: dict | None = None         # progressive reference: {"spp", "seed", "pass"}
    first: bool = False                   # the window's first frame: the refined engine at
                                          # the reduced size (the fast engine is not made yet)
    serial: int = 0
    t_submit: float = 0.0


@dataclass
class ViewResult:
    request: ViewRequest
    image: np.ndarray | None = None       # (H,W,4) uint8, straight alpha, row 0 on top
    color: np.ndarray | None = None       # (H,W,4) float32 linear premultiplied (compare)
    outline: np.ndarray | None = None     # (H,W) bool: the selection's outline
    picked: str | None = None             # pick: the prim path under the pixel
    ms: dict = field(default_factory=dict)
    rebuilt: dict = field(default_factory=dict)
    counters: dict = field(default_factory=dict)
    width: int = 0
    height: int = 0
    camera_path: str = ""
    bounds: np.ndarray | None = None
    error: str | None = None
    warnings: list = field(default_factory=list)
    t_done: float = 0.0
    kind: str = "frame"                   # frame | pick | event


@dataclass
class Edit:
    """One change to the session layer: ``kind`` visibility | active | value."""

    kind: str
    path: str
    value: Any = None
    attr: str | None = None
    time: float | None = None             # value: None = the Default time

    def describe(self) -> str:
        if self.kind == "value":
            return f"{self.path}.{self.attr} = {self.value!r}"
        return f"{self.path} {self.kind} = {self.value!r}"


def apply_edit(stage, edit: Edit) -> None:
    """Write ``edit`` into ``stage``'s session layer (raises HdfxError naming the prim)."""
    from hdfx.errors import HdfxError
    from pxr import Sdf, Usd, UsdGeom

    with Usd.EditContext(stage, stage.GetSessionLayer()):
        prim = stage.GetPrimAtPath(edit.path)
        if edit.kind == "active":
            if not prim and not stage.GetSessionLayer().GetPrimAtPath(edit.path):
                raise HdfxError(f"{edit.path}: no such prim")
            stage.GetSessionLayer()  # make sure the spec exists in the session layer
            spec = Sdf.CreatePrimInLayer(stage.GetSessionLayer(), edit.path)
            spec.active = bool(edit.value)
            return
        if not prim:
            raise HdfxError(f"{edit.path}: no such prim")
        if edit.kind == "visibility":
            img = UsdGeom.Imageable(prim)
            if not img:
                raise HdfxError(f"{edit.path}: not imageable, has no visibility")
            img.CreateVisibilityAttr().Set(UsdGeom.Tokens.inherited if edit.value
                                           else UsdGeom.Tokens.invisible)
            return
        if edit.kind == "value":
            attr = prim.GetAttribute(edit.attr)
            if not attr:
                raise HdfxError(f"{edit.path}: no attribute {edit.attr!r}")
            tc = Usd.TimeCode.Default() if edit.time is None else Usd.TimeCode(edit.time)
            if not attr.Set(edit.value, tc):
                raise HdfxError(f"{edit.path}.{edit.attr}: cannot set {edit.value!r}")
            return
        raise HdfxError(f"unknown edit kind {edit.kind!r}")


def _quantise(pixels: np.ndarray) -> np.ndarray:
    from hdfx.output.writers import _quantise as q

    return q(pixels, "uint8")


def visualise(name: str, arr: np.ndarray) -> np.ndarray:
    """A data AOV as a display image (uint8 RGBA): depth normalised near..far over the hit
    pixels, normals as 0.5 + 0.5 n, primIds as hashed colours (background transparent)."""
    h, w = arr.shape[:2]
    out = np.zeros((h, w, 4), np.uint8)
    if name == "depth":
        d = arr[..., 0]
        hit = d > 0
        if hit.any():
            lo, hi = float(d[hit].min()), float(d[hit].max())
            v = 1.0 - (d - lo) / max(hi - lo, 1e-12)
            g = _quantise(np.clip(v, 0, 1))
            out[..., 0] = out[..., 1] = out[..., 2] = np.where(hit, g, 0)
        out[..., 3] = np.where(hit, 255, 0)
    elif name == "normal":
        n = arr[..., :3]
        hit = np.any(n != 0, axis=-1)
        out[..., :3] = _quantise(np.clip(0.5 + 0.5 * n, 0, 1))
        out[..., 3] = np.where(hit, 255, 0)
    elif name == "primId":
        ids = arr[..., 0].astype(np.int64)
        hit = ids >= 0
        x = (ids * 2654435761) & 0xFFFFFFFF
        out[..., 0] = (x >> 16) & 255
        out[..., 1] = (x >> 8) & 255
        out[..., 2] = x & 255
        out[..., :3] |= 64
        out[..., 3] = np.where(hit, 255, 0)
    return out


def world_points(frame) -> np.ndarray:
    """(H,W,3) world positions of the pixels' hits: the camera ray through each pixel
    centre scaled by the depth AOV (the camera distance; 0 where nothing was hit)."""
    cam = frame.camera
    h, w = frame.height, frame.width
    inv = np.linalg.inv(cam.projection @ cam.view)
    xs = (np.arange(w) + 0.5) / w * 2 - 1
    ys = 1 - (np.arange(h) + 0.5) / h * 2
    nx, ny = np.meshgrid(xs, ys)
    near = np.stack([nx, ny, -np.ones_like(nx), np.ones_like(nx)], -1) @ inv.T
    far = np.stack([nx, ny, np.ones_like(nx), np.ones_like(nx)], -1) @ inv.T
    near, far = near[..., :3] / near[..., 3:], far[..., :3] / far[..., 3:]
    d = far - near
    d /= np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
    eye = np.linalg.inv(cam.view)[:3, 3]
    return eye + d * frame.aovs["depth"][..., :1]


def outline_of(ids: np.ndarray, prim_ids: set[int]) -> np.ndarray:
    """The one-pixel outline (inside edge) of the pixels whose primId is in ``prim_ids``."""
    mask = np.isin(ids, list(prim_ids)) if prim_ids else np.zeros(ids.shape, bool)
    edge = np.zeros_like(mask)
    edge[1:, :] |= mask[1:, :] != mask[:-1, :]
    edge[:-1, :] |= mask[1:, :] != mask[:-1, :]
    edge[:, 1:] |= mask[:, 1:] != mask[:, :-1]
    edge[:, :-1] |= mask[:, 1:] != mask[:, :-1]
    return edge & mask


class _Worker:
    """State that lives on the engine thread only: the stage copy and the engines."""

    def __init__(self, holder, path: str, mask, opts: ViewOptions) -> None:
        from hdfx.usd.stage import open_stage

        self.holder = holder
        self.path, self.mask = path, mask
        self.opened_warnings: list[str] = []
        self.stage = open_stage(path, mask, warnings=self.opened_warnings)
        self.opts = opts
        self.fine = None
        self.fast = None
        self.reference = None
        self._prepared = {}          # engine id -> (time, camera key, w, h)
        self._colors: dict = {}
        self._make_fine()

    def _new_engine(self, fast: bool):
        from hdfx.engine import Engine

        engine = Engine(gl=self.holder.gl, settings=render_settings(self.opts, fast))
        engine.open(self.stage)
        for w in self.opened_warnings:
            engine.delegate.warn(w)
        return engine

    def _make_fine(self) -> None:
        if self.fine is not None:
            self.fine.close()
        self.fine = self._new_engine(False)
        self.reference = None
        self._prepared.pop("fine", None)

    def set_options(self, opts: ViewOptions) -> None:
        if opts == self.opts:
            return
        self.opts = opts
        self._make_fine()
        if self.fast is not None:
            self.fast.close()
            self.fast = None
            self._prepared.pop("fast", None)

    def reload_layers(self, changed: list[str] | None = None) -> None:
        """Reload the layers from disk (``changed`` files forced: a file rewritten within
        its modification time's resolution still reloads). The layers are shared with the
        window's stage, which recomposes too: the window waits for this call (the only
        time both threads' stages change together)."""
        import os

        changed_set = {os.path.realpath(p) for p in changed or ()}
        for layer in self.stage.GetUsedLayers():
            p = layer.realPath
            if p and os.path.realpath(p) in changed_set:
                layer.Reload(force=True)
        self.stage.Reload()

    def reload(self, changed: list[str] | None = None) -> list[str]:
        """``reload_layers`` and rebuild the engines (textures and effect files are read
        again)."""
        self.reload_layers(changed)
        self.rebuild()
        return []

    def rebuild(self) -> None:
        """New engines on the (reloaded) stage: every texture and effect file read again."""
        self._make_fine()
        if self.fast is not None:
            self.fast.close()
            self.fast = None
        self._prepared.clear()
        return []

    def apply(self, edit: Edit) -> None:
        """``edit`` on this thread's stage; the engines' scene delegates turn the notice into
        dirty bits (a first session-layer opinion on an attribute is a value change there,
        never a resync of the prim)."""
        apply_edit(self.stage, edit)

    def ensure_fast(self) -> None:
        """Make the interactive engine (on the same stage) if there is none yet."""
        if self.fast is None:
            self.fast = self._new_engine(True)
            self._prepared.pop("fast", None)

    def info(self) -> dict:
        eng = self.fine
        d = eng.delegate
        start, end = d.frame_range()
        return {"cameras": d.camera_paths(), "frame_range": (start, end),
                "up_axis": str(d.up_axis), "bounds": eng.index.draw_items.scene_bounds(),
                "fps": float(self.stage.GetFramesPerSecond() or 24.0),
                "prims": len(eng.index.rprims), "warnings": list(eng.warnings),
                "gl_renderer": eng.gl.renderer,
                "has_time_samples": bool(d.time_index)}

    def close(self) -> None:
        for e in (self.fine, self.fast):
            if e is not None:
                e.close()

    def _color(self, c: ColorChoice):
        from hdfx.output.color import ColorCorrection

        if c not in self._colors:
            self._colors[c] = ColorCorrection(c.mode, ocio_config=c.config, display=c.display,
                                              view=c.view) if c.mode == "openColorIO" \
                else ColorCorrection(c.mode)
        return self._colors[c]

    def _camera_for(self, engine, req: ViewRequest, w: int, h: int):
        if isinstance(req.camera, FreeCamera):
            from hdfx.camera import camera_state

            bounds = engine.index.draw_items.scene_bounds()
            gf = req.camera.gf_camera(w / h, bounds)
            return camera_state(gf, w, h, "<free camera>", engine.settings.conform_policy)
        return req.camera

    def render(self, req: ViewRequest) -> ViewResult:
        t0 = _time.perf_counter()
        if req.fast and self.fast is None and not req.first:
            self.ensure_fast()
        engine = self.fast if req.fast and not req.first else self.fine
        key = "fast" if engine is self.fast else "fine"
        w = max(1, int(round(req.width * (req.scale if req.fast else 1.0))))
        h = max(1, int(round(req.height * (req.scale if req.fast else 1.0))))
        cam = self._camera_for(engine, req, w, h)
        cam_key = ("free", cam.view.tobytes(), cam.projection.tobytes()) \
            if not isinstance(cam, (str, type(None))) else cam
        prep = (req.time, cam_key, w, h)
        if req.first:
            pass                    # a first look; the refined frame prepares its range
        elif not req.fast and self._prepared.get(key) != prep:
            # What `hdfx render --frames F` does before rendering F (texture sizes, shadow
            # planning over the range, material specialisation).
            engine.prepare_range([req.time], camera=cam, width=w, height=h)
            self._prepared[key] = prep
        elif req.fast and key not in self._prepared:
            engine.prepare_range([req.time], camera=cam, width=w, height=h)
            self._prepared[key] = prep
        aovs = ["color"]
        if req.aov != "color":
            aovs.append(req.aov)
        if (req.selection or req.pick) and "primId" not in aovs:
            aovs.append("primId")
        instanced = bool(req.selection) and self._is_instance_proxy(req.selection)
        if (req.pick or instanced) and "depth" not in aovs:
            aovs.append("depth")
        color = self._color(req.color)
        gpu = req.color.mode if (req.color.mode in ("sRGB", "disabled") and req.exposure == 0
                                 and req.aov == "color") else None
        if req.reference is not None:
            return self._reference(req, engine, cam, w, h, color, t0)
        frame = engine.render(req.time, camera=cam, width=w, height=h, aovs=tuple(aovs),
                              display=gpu)
        t1 = _time.perf_counter()
        if req.aov != "color":
            image = visualise(req.aov, frame.aovs[req.aov])
        elif gpu is not None:
            image = frame.display
        else:
            px = frame.aovs["color"]
            if req.exposure:
                px = px.copy()
                px[..., :3] *= 2.0 ** req.exposure
            image = _quantise(color.apply(px))
        res = ViewResult(request=req, image=np.ascontiguousarray(image),
                         color=frame.aovs["color"], ms=dict(frame.ms),
                         rebuilt=dict(frame.rebuilt), counters=dict(frame.counters),
                         width=w, height=h, camera_path=frame.camera.path,
                         bounds=engine.index.draw_items.scene_bounds(),
                         warnings=list(engine.warnings))
        if "primId" in frame.aovs:
            ids = frame.aovs["primId"][..., 0]
            if req.pick is not None:
                x = min(max(int(req.pick[0] * w / max(req.width, 1)), 0), w - 1)
                y = min(max(int(req.pick[1] * h / max(req.height, 1)), 0), h - 1)
                pid = int(ids[y, x])
                res.picked = engine.prim_id_map().get(pid) if pid >= 0 else ""
                if res.picked and "__Prototype" in res.picked.split("/")[1]:
                    res.picked = self._instance_of(res.picked, frame, x, y, w, h,
                                                   req.time) or res.picked
                res.kind = "pick"
            selection = res.picked if req.pick is not None else req.selection
            if selection:
                sel = selection.rstrip("/") + "/"
                wanted = {i for i, p in engine.prim_id_map().items()
                          if p == selection or p.startswith(sel)}
                region = None
                if not wanted:
                    # A material: the meshes drawn with it (GeomSubsets included).
                    items = engine.index.draw_items
                    wanted = {int(m.prim_id) for m, mat in zip(items.meshes,
                                                               items.item_material)
                              if mat == selection and m.prim_id >= 0}
                if not wanted and self._is_instance_proxy(selection):
                    # An instance: its prototype's pixels inside the instance's world box.
                    wanted, region = self._instance_pixels(selection, frame, engine,
                                                           req.time)
                res.outline = outline_of(np.where(region, ids, -1) if region is not None
                                         else ids, wanted)
        res.ms["display"] = (_time.perf_counter() - t1) * 1e3
        res.ms["service"] = (_time.perf_counter() - t0) * 1e3
        return res

    def _is_instance_proxy(self, path: str) -> bool:
        prim = self.stage.GetPrimAtPath(path)
        return bool(prim) and prim.IsInstanceProxy()

    def _instance_pixels(self, path: str, frame, engine, time):
        """(prototype prim ids under ``path``, mask of the pixels whose hit point lies in
        the instance's world box)."""
        from pxr import Usd, UsdGeom

        prim = self.stage.GetPrimAtPath(path)
        proto = prim
        while proto and proto.IsInstanceProxy():
            proto = proto.GetParent()
        # proto is now the instance prim; the prototype-side path of `path`:
        rel = path[len(str(proto.GetPath())):]
        proto_root = str(proto.GetPrototype().GetPath())
        target = proto_root + rel
        sel = target.rstrip("/") + "/"
        wanted = {i for i, p in engine.prim_id_map().items()
                  if p == target or p.startswith(sel)}
        tc = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)
        cache = UsdGeom.BBoxCache(tc, [UsdGeom.Tokens.default_, UsdGeom.Tokens.proxy,
                                       UsdGeom.Tokens.render])
        box = cache.ComputeWorldBound(prim).ComputeAlignedRange()
        pts = world_points(frame)
        lo, hi = np.array(box.GetMin()), np.array(box.GetMax())
        pad = 1e-3 * max(float(np.linalg.norm(hi - lo)), 1e-6)
        inside = np.all((pts >= lo - pad) & (pts <= hi + pad), axis=-1)
        return wanted, inside

    def _instance_of(self, proto_path: str, frame, x: int, y: int, w: int, h: int,
                     time: float | None) -> str | None:
        """A picked prototype mesh (native instancing draws one prototype for all its
        instances, and the primId AOV names the prototype): the instance whose world box
        holds the hit point (from the depth AOV), as its instance-proxy path."""
        from pxr import Usd, UsdGeom

        if not float(frame.aovs["depth"][y, x, 0]) > 0:
            return None
        hit = world_points(frame)[y, x]
        parts = proto_path.split("/")
        root, rel = "/".join(parts[:2]), "/".join(parts[2:])
        proto = self.stage.GetPrimAtPath(root)
        if not proto:
            return None
        tc = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)
        cache = UsdGeom.BBoxCache(tc, [UsdGeom.Tokens.default_, UsdGeom.Tokens.proxy,
                                       UsdGeom.Tokens.render])
        best, best_d = None, math.inf
        for inst in proto.GetInstances():
            path = str(inst.GetPath()) + ("/" + rel if rel else "")
            prim = self.stage.GetPrimAtPath(path)
            if not prim:
                continue
            box = cache.ComputeWorldBound(prim).ComputeAlignedRange()
            if box.IsEmpty():
                continue
            lo, hi = np.array(box.GetMin()), np.array(box.GetMax())
            dist = float(np.linalg.norm(np.maximum(0, np.maximum(lo - hit, hit - hi))))
            if dist < best_d:
                best, best_d = path, dist
        return best

    def _reference(self, req, engine, cam, w, h, color, t0) -> ViewResult:
        """One pass of the progressive reference render (``req.reference["spp"]`` more
        samples of seed ``pass``), accumulated over the passes of the same view."""
        from hdfx.reference.integrator import ReferenceRenderer

        if self.reference is None or self.reference[0] is not engine:
            self.reference = (engine, ReferenceRenderer(engine, bounces=1, threads=2), None)
        rr = self.reference[1]
        ref = req.reference
        frame = rr.render(req.time, camera=cam, width=w, height=h, spp=int(ref["spp"]),
                          seed=int(ref.get("pass", 0)))
        acc = self.reference[2]
        view_key = (req.time, cam.view.tobytes() if not isinstance(cam, (str, type(None)))
                    else cam, w, h)
        if acc is None or acc[0] != view_key or ref.get("pass", 0) == 0:
            acc = (view_key, frame.aovs["color"].astype(np.float64), 1)
        else:
            acc = (view_key, acc[1] + frame.aovs["color"], acc[2] + 1)
        self.reference = (engine, rr, acc)
        mean = (acc[1] / acc[2]).astype(np.float32)
        px = mean.copy()
        if req.exposure:
            px[..., :3] *= 2.0 ** req.exposure
        image = _quantise(color.apply(px))
        res = ViewResult(request=req, image=image, color=mean, ms=dict(frame.ms),
                         rebuilt=dict(frame.rebuilt), width=w, height=h,
                         camera_path=frame.camera.path, kind="reference",
                         counters={"reference_passes": acc[2],
                                   "reference_spp": acc[2] * int(ref["spp"])})
        res.ms["service"] = (_time.perf_counter() - t0) * 1e3
        return res


class RenderService:
    """The engine thread plus a driver thread that keeps only the newest request."""

    def __init__(self, path: str, opts: ViewOptions, on_result: Callable[[ViewResult], None],
                 mask: list[str] | None = None) -> None:
        from hdfx.engine import EngineThread

        self.on_result = on_result
        self._et = EngineThread()
        self._worker: _Worker | None = None
        self._et.call(lambda e: setattr(self, "_worker", _Worker(e, path, mask, opts)))
        self.info = self._et.call(lambda e: self._worker.info())
        self._cond = threading.Condition()
        self._pending: ViewRequest | None = None
        self._ops: list[tuple[Callable, Callable | None]] = []
        self._closing = False
        self._serial = 0
        self.busy = False
        self._thread = threading.Thread(target=self._drive, name="hdfx-view-driver",
                                        daemon=True)
        self._thread.start()

    # ------------------------------------------------------------ requests
    def submit(self, req: ViewRequest) -> int:
        with self._cond:
            self._serial += 1
            req.serial = self._serial
            req.t_submit = _time.perf_counter()
            self._pending = req
            self._cond.notify()
            return req.serial

    def run(self, fn: Callable, done: Callable | None = None) -> None:
        """Queue ``fn(worker)`` before the next render; ``done(result or exception)`` is
        called on the driver thread."""
        with self._cond:
            self._ops.append((fn, done))
            self._cond.notify()

    def edit(self, edit: Edit, done: Callable | None = None) -> None:
        self.run(lambda w: w.apply(edit), done)

    def set_options(self, opts: ViewOptions, done: Callable | None = None) -> None:
        self.run(lambda w: w.set_options(opts), done)

    def reload(self, changed: list[str] | None = None, done: Callable | None = None) -> None:
        """Reload the changed layers with the calling (window) thread waiting, so that no
        thread reads a stage while the shared layers change; then rebuild the engines
        without waiting (``done`` gets None or the exception)."""
        try:
            self.call(lambda w: w.reload_layers(changed))
        except BaseException as exc:
            if done is not None:
                done(exc)
            return
        self.run(lambda w: w.rebuild(), done)

    def call(self, fn: Callable) -> Any:
        """Run ``fn(worker)`` now and wait for it (for tests and the bench)."""
        box: dict = {}
        ev = threading.Event()

        def done(r):
            box["r"] = r
            ev.set()
        self.run(fn, done)
        ev.wait()
        if isinstance(box["r"], BaseException):
            raise box["r"]
        return box["r"]

    def idle(self) -> bool:
        with self._cond:
            return self._pending is None and not self._ops and not self.busy

    def _drive(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._ops and not self._closing:
                    self._cond.wait()
                if self._closing:
                    return
                ops, self._ops = self._ops, []
                req, self._pending = (None, self._pending) if ops else (self._pending, None)
                self.busy = True
            try:
                for fn, done in ops:
                    try:
                        r = self._et.call(lambda e, fn=fn: fn(self._worker))
                    except BaseException as exc:       # reported, never raised here
                        r = exc
                    if done is not None:
                        done(r)
                if req is not None:
                    try:
                        res = self._et.call(lambda e, req=req: self._worker.render(req))
                    except Exception as exc:
                        res = ViewResult(request=req, error=_message(exc))
                    res.t_done = _time.perf_counter()
                    self.on_result(res)
            finally:
                with self._cond:
                    self.busy = False

    def close(self) -> None:
        with self._cond:
            self._closing = True
            self._cond.notify()
        self._thread.join(timeout=30)
        try:
            self._et.call(lambda e: self._worker.close())
        finally:
            self._et.close()


def _message(exc: BaseException) -> str:
    from hdfx.errors import HdfxError

    if isinstance(exc, HdfxError):
        return str(exc)
    return f"{type(exc).__name__}: {exc}"


def adapt_scale(scale: float, ms: float, target_ms: float = 80.0) -> float:
    """The next fast frame's image size factor: frame cost grows with the pixel count, so
    scale by sqrt(target / measured), within MIN_SCALE..1."""
    if ms <= 0 or not math.isfinite(ms):
        return scale
    return float(min(1.0, max(MIN_SCALE, scale * math.sqrt(target_ms / ms))))


# The smallest interactive image, as a fraction of the viewport side. On the sample shot
# (llvmpipe, 2 loaded cores) a draft frame took 35 / 52 / 93 / 322 ms at 32x24 / 64x48 /
# 128x96 / 256x192: the cost follows the pixels, so a small floor is what keeps 10 fps.
MIN_SCALE = 0.125
