"""``hdfx view``: the PySide6 window around the render service (viewer/session.py).

The window never renders: it sends view requests and paints the images that come back
(``Viewport``), with the selection's outline and the HUD drawn over them. Camera input and
playback send interactive (fast) requests; a short timer after the last input asks for the
refined image at the chosen settings.
"""
from __future__ import annotations

import math
import os
import time as _time
from collections import deque
from dataclasses import replace

import numpy as np
from hdfx.geometry.subdivision import COMPLEXITY_LEVELS
from hdfx.viewer.camera import FreeCamera
from hdfx.viewer.session import (
    AOV_CHOICES,
    ColorChoice,
    Edit,
    RenderService,
    ViewOptions,
    ViewRequest,
    ViewResult,
    adapt_scale,
    apply_edit,
)
from PySide6 import QtCore, QtGui, QtWidgets
from PySide6.QtCore import Qt

COMPLEXITIES = tuple(COMPLEXITY_LEVELS)          # low, medium, high, veryhigh

SETTLE_MS = 350             # input quiet this long -> the refined frame
FAST_TARGET_MS = 80.0       # interactive frame budget (>= 10 fps with the window's share)
BACKGROUND = QtGui.QColor(0, 0, 0)


def to_qimage(image: np.ndarray) -> QtGui.QImage:
    """(H,W,4) uint8 straight-alpha RGBA -> a QImage sharing a copy of the bytes."""
    h, w = image.shape[:2]
    data = np.ascontiguousarray(image)
    q = QtGui.QImage(data.data, w, h, 4 * w, QtGui.QImage.Format.Format_RGBA8888)
    return q.copy()


def qimage_to_array(q: QtGui.QImage) -> np.ndarray:
    """A QImage as (H,W,4) uint8 RGBA."""
    q = q.convertToFormat(QtGui.QImage.Format.Format_RGBA8888)
    w, h = q.width(), q.height()
    buf = np.frombuffer(q.constBits(), np.uint8, count=q.sizeInBytes())
    return buf.reshape(h, q.bytesPerLine())[:, :4 * w].reshape(h, w, 4).copy()


class _Bridge(QtCore.QObject):
    """Carries results from the service's thread to the GUI thread (queued signal)."""

    result = QtCore.Signal(object)
    done = QtCore.Signal(object, object)      # (callback, value)


class Viewport(QtWidgets.QWidget):
    """Paints the latest frame (scaled to the widget when it is a reduced fast frame), the
    selection outline and the HUD; turns mouse input into camera moves."""

    def __init__(self, window: ViewerWindow) -> None:
        super().__init__(window)
        self.win = window
        self.image: QtGui.QImage | None = None
        self.array: np.ndarray | None = None
        self.outline: QtGui.QImage | None = None
        self.compare: QtGui.QImage | None = None     # split / toggle partner
        self.split: float | None = None
        self.hud_lines: list[str] = []
        self.hud = True
        self.paint_ms = deque(maxlen=60)
        self._drag = None
        self.setMinimumSize(16, 16)
        self.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.setAttribute(Qt.WidgetAttribute.WA_OpaquePaintEvent)
        self.setMouseTracking(False)

    def sizeHint(self) -> QtCore.QSize:
        return QtCore.QSize(640, 480)

    # ------------------------------------------------------------ painting
    def paintEvent(self, event) -> None:
        t0 = _time.perf_counter()
        p = QtGui.QPainter(self)
        p.fillRect(self.rect(), BACKGROUND)
        if self.image is not None:
            target = QtCore.QRect(0, 0, self.width(), self.height())
            same = self.image.width() == self.width() and self.image.height() == self.height()
            if not same:       # a reduced interactive frame: filtered, not blocky
                p.setRenderHint(QtGui.QPainter.RenderHint.SmoothPixmapTransform, True)
            p.drawImage(target, self.image)
            if self.compare is not None and self.split is not None:
                x = int(self.split * self.width())
                sx = int(self.split * self.compare.width())
                src = QtCore.QRect(sx, 0, self.compare.width() - sx, self.compare.height())
                p.drawImage(QtCore.QRect(x, 0, self.width() - x, self.height()), self.compare,
                            src)
                p.setPen(QtGui.QPen(QtGui.QColor(255, 255, 0), 1))
                p.drawLine(x, 0, x, self.height())
            if self.outline is not None:
                p.drawImage(target, self.outline)
        if self.hud and self.hud_lines:
            f = p.font()
            f.setPointSize(8)
            p.setFont(f)
            fm = QtGui.QFontMetrics(f)
            h = fm.height()
            wbox = max(fm.horizontalAdvance(s) for s in self.hud_lines) + 8
            p.fillRect(4, 4, wbox, h * len(self.hud_lines) + 6, QtGui.QColor(0, 0, 0, 150))
            p.setPen(QtGui.QColor(230, 230, 230))
            for i, s in enumerate(self.hud_lines):
                p.drawText(8, 6 + fm.ascent() + i * h, s)
        p.end()
        self.paint_ms.append((_time.perf_counter() - t0) * 1e3)

    def show_result(self, res: ViewResult) -> None:
        self.image = getattr(res, "qimage", None) or to_qimage(res.image)
        self.array = res.image
        if res.outline is not None and res.outline.any():
            o = np.zeros(res.outline.shape + (4,), np.uint8)
            o[res.outline] = (255, 160, 0, 255)
            self.outline = to_qimage(o)
        else:
            self.outline = None
        self.update()

    # ------------------------------------------------------------ input
    def mousePressEvent(self, e: QtGui.QMouseEvent) -> None:
        mods = e.modifiers()
        b = e.button()
        mode = None
        if b == Qt.MouseButton.LeftButton:
            mode = "pan" if mods & Qt.KeyboardModifier.ShiftModifier else "tumble"
            if mods & Qt.KeyboardModifier.ControlModifier and not \
                    mods & Qt.KeyboardModifier.AltModifier:
                mode = "pick"
        elif b == Qt.MouseButton.MiddleButton:
            mode = "pan"
        elif b == Qt.MouseButton.RightButton:
            mode = "dolly"
        self._drag = (mode, e.position(), e.position(), False)

    def mouseMoveEvent(self, e: QtGui.QMouseEvent) -> None:
        if self._drag is None or self._drag[0] in (None, "pick"):
            return
        mode, start, last, _ = self._drag
        pos = e.position()
        dx, dy = pos.x() - last.x(), pos.y() - last.y()
        moved = self._drag[3] or (pos - start).manhattanLength() > 3
        self._drag = (mode, start, pos, moved)
        if moved:
            self.win.camera_input(mode, dx, dy)

    def mouseReleaseEvent(self, e: QtGui.QMouseEvent) -> None:
        if self._drag is None:
            return
        mode, start, last, moved = self._drag
        self._drag = None
        if not moved and e.button() == Qt.MouseButton.LeftButton:
            self.win.pick(int(e.position().x()), int(e.position().y()))

    def wheelEvent(self, e: QtGui.QWheelEvent) -> None:
        self.win.camera_input("wheel", 0.0, e.angleDelta().y() / 120.0)

    def resizeEvent(self, e) -> None:
        super().resizeEvent(e)
        if getattr(self.win, "_started", False):
            self.win.request(fast=True, refine_later=True)


class PrimTreeModel(QtCore.QAbstractItemModel):
    """A lazy model over the window's stage: children are listed when the view asks for
    them. Columns: name, type, visibility (check), active (check)."""

    COLUMNS = ("Prim", "Type", "Vis", "Active")

    def __init__(self, stage, window: ViewerWindow) -> None:
        super().__init__()
        self.stage, self.win = stage, window
        self._paths: list[str] = []
        self._ids: dict[str, int] = {}
        self._children: dict[int, list[int]] = {}

    def _id(self, path: str) -> int:
        if path not in self._ids:
            self._ids[path] = len(self._paths)
            self._paths.append(path)
        return self._ids[path]

    def _kids(self, node: int) -> list[int]:
        if node not in self._children:
            from pxr import Usd

            prim = self.stage.GetPrimAtPath(self._paths[node]) if node >= 0 else \
                self.stage.GetPseudoRoot()
            kids = prim.GetFilteredChildren(Usd.TraverseInstanceProxies(
                Usd.PrimAllPrimsPredicate)) if prim else []
            self._children[node] = [self._id(str(c.GetPath())) for c in kids]
        return self._children[node]

    def reset(self, stage=None) -> None:
        self.beginResetModel()
        if stage is not None:
            self.stage = stage
        self._paths.clear()
        self._ids.clear()
        self._children.clear()
        self.endResetModel()

    def index(self, row, column, parent=QtCore.QModelIndex()):
        node = parent.internalId() if parent.isValid() else -1
        kids = self._kids(node)
        if 0 <= row < len(kids):
            return self.createIndex(row, column, kids[row])
        return QtCore.QModelIndex()

    def parent(self, index):
        if not index.isValid():
            return QtCore.QModelIndex()
        path = self._paths[index.internalId()]
        parent = path.rsplit("/", 1)[0]
        if not parent:
            return QtCore.QModelIndex()
        pid = self._id(parent)
        grand = parent.rsplit("/", 1)[0]
        row = self._kids(self._id(grand) if grand else -1).index(pid)
        return self.createIndex(row, 0, pid)

    def rowCount(self, parent=QtCore.QModelIndex()):
        if parent.column() > 0:
            return 0
        return len(self._kids(parent.internalId() if parent.isValid() else -1))

    def hasChildren(self, parent=QtCore.QModelIndex()):
        if not parent.isValid():
            return True
        from pxr import Usd

        prim = self.stage.GetPrimAtPath(self._paths[parent.internalId()])
        return bool(prim) and any(True for _ in prim.GetFilteredChildren(
            Usd.TraverseInstanceProxies(Usd.PrimAllPrimsPredicate)))

    def columnCount(self, parent=QtCore.QModelIndex()):
        return len(self.COLUMNS)

    def headerData(self, section, orientation, role=Qt.ItemDataRole.DisplayRole):
        if orientation == Qt.Orientation.Horizontal and role == Qt.ItemDataRole.DisplayRole:
            return self.COLUMNS[section]
        return None

    def prim(self, index):
        return self.stage.GetPrimAtPath(self._paths[index.internalId()])

    def path_of(self, index) -> str:
        return self._paths[index.internalId()]

    def data(self, index, role=Qt.ItemDataRole.DisplayRole):
        if not index.isValid():
            return None
        from pxr import UsdGeom

        prim = self.prim(index)
        col = index.column()
        if role == Qt.ItemDataRole.DisplayRole:
            if col == 0:
                return prim.GetName()
            if col == 1:
                return str(prim.GetTypeName())
        if role == Qt.ItemDataRole.CheckStateRole:
            if col == 2:
                img = UsdGeom.Imageable(prim)
                if not img:
                    return None
                vis = img.GetVisibilityAttr().Get(self.win.time_code())
                return Qt.CheckState.Unchecked if vis == UsdGeom.Tokens.invisible \
                    else Qt.CheckState.Checked
            if col == 3:
                return Qt.CheckState.Checked if prim.IsActive() else Qt.CheckState.Unchecked
        if role == Qt.ItemDataRole.ForegroundRole and not prim.IsActive():
            return QtGui.QColor(128, 128, 128)
        return None

    def flags(self, index):
        f = Qt.ItemFlag.ItemIsEnabled | Qt.ItemFlag.ItemIsSelectable
        if index.column() in (2, 3):
            f |= Qt.ItemFlag.ItemIsUserCheckable
        return f

    def setData(self, index, value, role=Qt.ItemDataRole.EditRole):
        if role != Qt.ItemDataRole.CheckStateRole or index.column() not in (2, 3):
            return False
        on = Qt.CheckState(value) == Qt.CheckState.Checked
        kind = "visibility" if index.column() == 2 else "active"
        ok = self.win.edit(Edit(kind, self.path_of(index), on))
        if ok and kind == "active":
            self.win.refresh_tree()
        else:
            self.dataChanged.emit(index, index)
        return ok

    def index_of(self, path: str):
        """The model index of ``path`` (its ancestors' children loaded on the way)."""
        parts = [p for p in path.split("/") if p]
        parent = QtCore.QModelIndex()
        cur = ""
        for name in parts:
            cur += "/" + name
            kids = self._kids(parent.internalId() if parent.isValid() else -1)
            pid = self._ids.get(cur)
            if pid is None or pid not in kids:
                return QtCore.QModelIndex()
            parent = self.createIndex(kids.index(pid), 0, pid)
        return parent


class ViewerWindow(QtWidgets.QMainWindow):
    def __init__(self, stage_path: str, camera: str | None = None, frame: float | None = None,
                 quality: str | None = None, render_settings_path: str | None = None,
                 size: tuple[int, int] | None = None, mask: list[str] | None = None,
                 fixed: bool = False, complexity: str = "low") -> None:
        """``size``: a fixed viewport size; else the render settings' resolution, fixed
        when ``fixed`` (snapshots), the initial size otherwise."""
        super().__init__()
        from hdfx.errors import HdfxError
        from hdfx.usd.stage import open_stage

        self.stage_path = stage_path
        self.setWindowTitle(f"hdfx view - {os.path.basename(stage_path)}")
        self.bridge = _Bridge()
        self.bridge.result.connect(self._on_result)
        self.bridge.done.connect(lambda cb, v: cb(v))
        self.stage = open_stage(stage_path, mask)         # the window's copy (panels)
        width = height = None
        policy = None
        if render_settings_path:
            from hdfx.index.render_index import RenderIndex
            from hdfx.usd.scene_delegate import SceneDelegate

            rs = SceneDelegate(self.stage, RenderIndex()).render_settings(render_settings_path)
            if rs is None:
                raise HdfxError(f"--renderSettingsPrimPath: {render_settings_path} is not a "
                                f"UsdRender Settings prim")
            camera = camera or rs["camera"]
            if rs["resolution"]:
                width, height = rs["resolution"]
            policy = str(rs["aspectRatioConformPolicy"]) if rs["aspectRatioConformPolicy"] \
                else None
        if complexity not in COMPLEXITIES:
            raise HdfxError(f"--complexity: {complexity!r} is not one of "
                            f"{', '.join(COMPLEXITIES)}")
        self.opts = ViewOptions(quality=quality, conform_policy=policy, complexity=complexity)
        self.service = RenderService(stage_path, self.opts, self._deliver, mask)
        info = self.service.info
        self.info = info
        self.bounds = info["bounds"]
        self.up_axis = info["up_axis"]
        start, end = info["frame_range"]
        self.start, self.end = float(start), float(end)
        self.time = float(frame) if frame is not None else self.start
        self.fps = info["fps"]
        # The camera: a stage camera path, or the free camera.
        try:
            cam_path = self.service.call(lambda w: w.fine.resolve_camera(camera))
        except BaseException:
            self.service.close()        # no engine thread left behind on a user error
            raise
        self.camera: str | FreeCamera | None = cam_path
        self.free: FreeCamera | None = None
        if cam_path is None:
            self.free = FreeCamera.framing(self.bounds, self.up_axis, 4 / 3)
            self.camera = self.free
        self.selection: str | None = None
        self.aov = "color"
        self.exposure = 0.0
        self.color = ColorChoice()
        self.scale = 0.5
        self.interacting = False
        self.playing = False
        self.every_frame = True
        self.loop = True
        self.last: ViewResult | None = None
        self.refined = False
        self.frame_times: deque = deque(maxlen=30)
        self.latencies: deque = deque(maxlen=60)
        self.history: list[dict] = []                # per displayed frame (tests, bench)
        self.picked: str | None = None
        self.compare_mode: str | None = None          # None | "split" | "toggle" | "flip"
        self.reference: ViewResult | None = None
        self.reference_pass = 0
        self.reference_target = 0
        self._pending_pick = None
        self._play_t0 = 0.0
        self._play_start = self.start

        self.viewport = Viewport(self)
        if not size and width and height:
            size = (int(width), int(height))        # the render settings' resolution
            self.fixed_size = fixed
        else:
            self.fixed_size = bool(size)
        if size and self.fixed_size:
            self.viewport.setFixedSize(*size)
        elif size:
            self.viewport.resize(*size)
        self.setCentralWidget(self.viewport)
        self._settle = QtCore.QTimer(self)
        self._settle.setSingleShot(True)
        self._settle.timeout.connect(self._refine)
        self._play_timer = QtCore.QTimer(self)
        self._play_timer.timeout.connect(self._play_tick)
        self._build_timeline()
        self._build_menus()
        self._build_panels()
        self.status = self.statusBar()
        self.status.showMessage(f"{info['prims']} prims on {info['gl_renderer']}")
        for w in info["warnings"]:
            self.status.showMessage(w)
        from hdfx.viewer.reload import Watcher

        self.watcher = Watcher(self)
        self._prewarmed = False
        self._started = False
        if size:
            self.resize(size[0] + 540, max(size[1] + 110, 500))     # room for the panels
            if not self.fixed_size:
                self.viewport.setMinimumSize(*size)
                QtCore.QTimer.singleShot(0, lambda: self.viewport.setMinimumSize(16, 16))
        else:
            self.resize(1200, 760)

    def showEvent(self, e) -> None:
        super().showEvent(e)
        if not self._started:
            self._started = True
            # First pixel early: a reduced frame of the refined engine, then the refined one
            # (once the layout has given the viewport its size).
            QtCore.QTimer.singleShot(0, lambda: self.request(fast=True, refine_later=True,
                                                             first=True))

    def _deliver(self, res: ViewResult) -> None:
        """On the service's thread: the frame as a QImage in the backing store's format
        (premultiplied ARGB32), so the GUI thread only paints it."""
        if res.image is not None:
            res.qimage = to_qimage(res.image).convertToFormat(
                QtGui.QImage.Format.Format_ARGB32_Premultiplied)
        self.bridge.result.emit(res)

    # ------------------------------------------------------------ building
    def _build_timeline(self) -> None:
        bar = QtWidgets.QToolBar("Timeline", self)
        bar.setObjectName("timeline")
        bar.setMovable(False)
        self.addToolBar(Qt.ToolBarArea.BottomToolBarArea, bar)
        self.play_button = QtWidgets.QToolButton(text="Play")
        self.play_button.setCheckable(True)
        self.play_button.toggled.connect(self.set_playing)
        back = QtWidgets.QToolButton(text="<")
        back.clicked.connect(lambda: self.step(-1))
        fwd = QtWidgets.QToolButton(text=">")
        fwd.clicked.connect(lambda: self.step(1))
        self.slider = QtWidgets.QSlider(Qt.Orientation.Horizontal)
        self.slider.setRange(int(math.floor(self.start)), int(math.ceil(self.end)))
        self.slider.setValue(int(round(self.time)))
        self.slider.valueChanged.connect(lambda v: self.set_time(float(v), fast=True))
        self.slider.sliderReleased.connect(lambda: self.request(refine_later=False))
        self.frame_box = QtWidgets.QDoubleSpinBox()
        self.frame_box.setDecimals(1)
        self.frame_box.setRange(-1e6, 1e6)
        self.frame_box.setValue(self.time)
        self.frame_box.editingFinished.connect(lambda: self.set_time(self.frame_box.value()))
        self.loop_box = QtWidgets.QCheckBox("Loop")
        self.loop_box.setChecked(True)
        self.loop_box.toggled.connect(lambda v: setattr(self, "loop", v))
        self.realtime_box = QtWidgets.QCheckBox("Real time")
        self.realtime_box.toggled.connect(lambda v: setattr(self, "every_frame", not v))
        bar.addWidget(QtWidgets.QLabel(f" {self.start:g} "))
        bar.addWidget(back)
        bar.addWidget(self.play_button)
        bar.addWidget(fwd)
        bar.addWidget(self.slider)
        bar.addWidget(QtWidgets.QLabel(f" {self.end:g} "))
        bar.addWidget(self.frame_box)
        bar.addWidget(self.loop_box)
        bar.addWidget(self.realtime_box)

    def _build_menus(self) -> None:
        mb = self.menuBar()
        f = mb.addMenu("&File")
        f.addAction("Save image...", self.save_image_dialog, QtGui.QKeySequence("Ctrl+S"))
        f.addAction("Render range...", self.render_range_dialog)
        f.addAction("Reload", self.reload, QtGui.QKeySequence("Ctrl+R"))
        f.addSeparator()
        f.addAction("Quit", self.close, QtGui.QKeySequence("Ctrl+Q"))
        v = mb.addMenu("&View")
        self._viewport_key(v.addAction("Frame all", self.frame_all, QtGui.QKeySequence("A")))
        self._viewport_key(v.addAction("Frame selection", self.frame_selection,
                                       QtGui.QKeySequence("F")))
        hud = v.addAction("HUD", lambda on: self._set_hud(on), QtGui.QKeySequence("H"))
        self._viewport_key(hud)
        hud.setCheckable(True)
        hud.setChecked(True)
        self.camera_menu = v.addMenu("Camera")
        self._fill_camera_menu()
        d = mb.addMenu("&Display")
        aov = d.addMenu("AOV")
        g = QtGui.QActionGroup(self)
        for name in AOV_CHOICES:
            a = aov.addAction(name, lambda n=name: self.set_aov(n))
            a.setCheckable(True)
            a.setChecked(name == "color")
            g.addAction(a)
        q = d.addMenu("Quality")
        g = QtGui.QActionGroup(self)
        for name in ("default", "draft", "preview", "final"):
            a = q.addAction(name, lambda n=name: self.set_options(
                quality=None if n == "default" else n))
            a.setCheckable(True)
            a.setChecked((self.opts.quality or "default") == name)
            g.addAction(a)
        m = d.addMenu("MSAA")
        g = QtGui.QActionGroup(self)
        for n in (1, 4):
            a = m.addAction(f"{n}x", lambda n=n: self.set_options(aa=n))
            a.setCheckable(True)
            a.setChecked(self.opts.aa == n)
            g.addAction(a)
        cx = d.addMenu("Complexity")
        g = QtGui.QActionGroup(self)
        self.complexity_actions = {}
        for name in COMPLEXITIES:
            a = cx.addAction(name, lambda n=name: self.set_complexity(n))
            a.setCheckable(True)
            a.setChecked(self.opts.complexity == name)
            g.addAction(a)
            self.complexity_actions[name] = a
        cx.addSeparator()
        # usdview's keys: Ctrl++ / Ctrl+- step the refinement up and down.
        cx.addAction("Increase", lambda: self.step_complexity(1),
                     QtGui.QKeySequence("Ctrl+="))
        cx.addAction("Decrease", lambda: self.step_complexity(-1),
                     QtGui.QKeySequence("Ctrl+-"))
        a = d.addAction("Headlight", lambda on: self.set_options(headlight=on))
        a.setCheckable(True)
        a.setChecked(self.opts.headlight)
        a = d.addAction("Dome visible", lambda on: self.set_options(dome_visible=on))
        a.setCheckable(True)
        a.setChecked(self.opts.dome_visible)
        e = d.addMenu("Exposure")
        for stops in (-2, -1, 0, 1, 2):
            e.addAction(f"{stops:+d} stops" if stops else "0", lambda s=stops:
                        self.set_exposure(float(s)))
        c = d.addMenu("Colour")
        g = QtGui.QActionGroup(self)
        for mode in ("sRGB", "disabled"):
            a = c.addAction(mode, lambda m=mode: self.set_color(ColorChoice(m)))
            a.setCheckable(True)
            a.setChecked(mode == "sRGB")
            g.addAction(a)
        self._ocio_menu(c, g)
        cmp_ = mb.addMenu("&Compare")
        cmp_.addAction("Reference (progressive)", lambda: self.set_compare("reference"))
        cmp_.addAction("Split GL | reference", lambda: self.set_compare("split"))
        self._viewport_key(cmp_.addAction("Toggle GL / reference",
                                          lambda: self.set_compare("toggle"),
                                          QtGui.QKeySequence("T")))
        cmp_.addAction("FLIP heat map", lambda: self.set_compare("flip"))
        cmp_.addAction("Off", lambda: self.set_compare(None))

    def _viewport_key(self, action) -> None:
        """A one-letter shortcut (usdview's A, F, ...) that acts only while the viewport has
        the keyboard focus, so typing into the panels never frames the camera."""
        action.setShortcutContext(Qt.ShortcutContext.WidgetShortcut)
        self.viewport.addAction(action)

    def _ocio_menu(self, menu, group) -> None:
        """OCIO display / view choices of $OCIO or the pinned built-in config (the writers'
        ColorCorrection decides the config the same way)."""
        try:
            import PyOpenColorIO as ocio
            from hdfx.output.color import DEFAULT_OCIO_CONFIG

            src = os.environ.get("OCIO", "").strip() or DEFAULT_OCIO_CONFIG
            cfg = ocio.Config.CreateFromFile(src)
        except Exception as exc:
            menu.addAction(f"OCIO unavailable: {exc}").setEnabled(False)
            return
        sub = menu.addMenu("OpenColorIO")
        for disp in cfg.getDisplays():
            dm = sub.addMenu(disp)
            for view in cfg.getViews(disp):
                a = dm.addAction(view, lambda d=disp, v=view: self.set_color(
                    ColorChoice("openColorIO", None, d, v)))
                a.setCheckable(True)
                group.addAction(a)

    def _fill_camera_menu(self) -> None:
        self.camera_menu.clear()
        g = QtGui.QActionGroup(self)
        a = self.camera_menu.addAction("Free camera", lambda: self.set_camera(None))
        a.setCheckable(True)
        a.setChecked(isinstance(self.camera, FreeCamera))
        g.addAction(a)
        for path in self.info["cameras"]:
            a = self.camera_menu.addAction(path, lambda p=path: self.set_camera(p))
            a.setCheckable(True)
            a.setChecked(self.camera == path)
            g.addAction(a)

    def _build_panels(self) -> None:
        from hdfx.viewer.panels import AttributePanel, EffectPanel, LightPanel

        self.tree_model = PrimTreeModel(self.stage, self)
        self.tree = QtWidgets.QTreeView()
        self.tree.setModel(self.tree_model)
        self.tree.setUniformRowHeights(True)
        self.tree.header().setStretchLastSection(False)
        self.tree.selectionModel().currentChanged.connect(
            lambda cur, prev: self.select(self.tree_model.path_of(cur) if cur.isValid()
                                          else None, from_tree=True))
        self._dock("Prims", self.tree, Qt.DockWidgetArea.LeftDockWidgetArea)
        self.attributes = AttributePanel(self)
        self._dock("Attributes", self.attributes, Qt.DockWidgetArea.RightDockWidgetArea)
        self.lights = LightPanel(self)
        self._dock("Lights", self.lights, Qt.DockWidgetArea.RightDockWidgetArea)
        self.effects = EffectPanel(self)
        effect = self._dock("Effect", self.effects, Qt.DockWidgetArea.RightDockWidgetArea)
        left = self.findChild(QtWidgets.QDockWidget, "Prims")
        self.resizeDocks([left, effect], [230, 300], Qt.Orientation.Horizontal)
        self.tree.setColumnWidth(0, 130)
        self.tree.setColumnWidth(1, 60)
        self.tree.setColumnWidth(2, 28)

    def _dock(self, title, widget, area) -> QtWidgets.QDockWidget:
        d = QtWidgets.QDockWidget(title, self)
        d.setObjectName(title)
        d.setWidget(widget)
        self.addDockWidget(area, d)
        return d

    # ------------------------------------------------------------ state
    def time_code(self):
        from pxr import Usd

        return Usd.TimeCode(self.time)

    def set_time(self, t: float, fast: bool = False) -> None:
        if t == self.time and not fast:
            self.request(refine_later=False)
            return
        self.time = float(t)
        for w, v in ((self.slider, int(round(t))), (self.frame_box, t)):
            w.blockSignals(True)
            w.setValue(v)
            w.blockSignals(False)
        self.attributes.refresh()
        self.request(fast=fast or self.playing, refine_later=True)

    def step(self, n: int) -> None:
        t = self.time + n
        if t > self.end:
            t = self.start if self.loop else self.end
        if t < self.start:
            t = self.end if self.loop else self.start
        self.set_time(t)

    def set_playing(self, on: bool) -> None:
        self.playing = on
        self.play_button.setText("Pause" if on else "Play")
        if on:
            self._play_t0 = _time.perf_counter()
            self._play_start = self.time
            if not self.every_frame:
                self._play_timer.start(int(1000 / max(self.fps, 1)))
            else:
                self._advance_play()
        else:
            self._play_timer.stop()
            self.request(refine_later=False)

    def _advance_play(self) -> None:
        t = self.time + 1
        if t > self.end:
            if not self.loop:
                self.play_button.setChecked(False)
                return
            t = self.start
        self.set_time(t, fast=True)

    def _play_tick(self) -> None:
        """Real-time playback: the frame the wall clock says, skipping what did not render."""
        span = self.end - self.start + 1
        el = (_time.perf_counter() - self._play_t0) * self.fps
        t = self._play_start + math.floor(el)
        if t > self.end:
            if not self.loop:
                self.play_button.setChecked(False)
                return
            t = self.start + (t - self.start) % span
        if t != self.time:
            self.set_time(t, fast=True)

    def set_camera(self, path: str | None) -> None:
        if path is None:
            if not isinstance(self.camera, FreeCamera):
                self.camera = self._free_from_current()
        else:
            self.camera = path
        self._fill_camera_menu()
        self.request(refine_later=False)

    def current_free_camera(self) -> FreeCamera:
        """The free camera in use, or the one that starts where the current view is."""
        return self.camera if isinstance(self.camera, FreeCamera) else self._free_from_current()

    def _free_from_current(self) -> FreeCamera:
        from pxr import UsdGeom

        if isinstance(self.camera, str):
            prim = self.stage.GetPrimAtPath(self.camera)
            if prim and prim.IsA(UsdGeom.Camera):
                gf = UsdGeom.Camera(prim).GetCamera(self.time_code())
                return FreeCamera.from_gf(gf, self.bounds, self.up_axis)
        if isinstance(self.camera, FreeCamera):
            return self.camera
        return FreeCamera.framing(self.bounds, self.up_axis, self._aspect())

    def _aspect(self) -> float:
        return self.viewport.width() / max(1, self.viewport.height())

    def camera_input(self, mode: str, dx: float, dy: float) -> None:
        if not isinstance(self.camera, FreeCamera):
            self.camera = self._free_from_current()
            self._fill_camera_menu()
        cam = self.camera
        if mode == "tumble":
            cam.tumble(dx, dy)
        elif mode == "pan":
            cam.pan(dx, dy, self.viewport.height())
        elif mode == "dolly":
            cam.dolly(-(dx + dy) / 40.0)
        elif mode == "wheel":
            cam.dolly(dy)
        self.interacting = True
        self.request(fast=True, refine_later=True)

    def frame_all(self) -> None:
        cam = self._free_from_current()
        cam.frame(self.bounds, self._aspect())
        self.camera = cam
        self._fill_camera_menu()
        self.request(refine_later=False)

    def frame_selection(self) -> None:
        if not self.selection:
            return self.frame_all()
        from pxr import UsdGeom

        prim = self.stage.GetPrimAtPath(self.selection)
        if not prim:
            return
        cache = UsdGeom.BBoxCache(self.time_code(), [UsdGeom.Tokens.default_,
                                                     UsdGeom.Tokens.proxy])
        box = cache.ComputeWorldBound(prim).ComputeAlignedRange()
        if box.IsEmpty():
            self.status.showMessage(f"{self.selection}: no bounds to frame")
            return
        cam = self._free_from_current()
        cam.frame(np.array([list(box.GetMin()), list(box.GetMax())]), self._aspect())
        self.camera = cam
        self._fill_camera_menu()
        self.request(refine_later=False)

    def set_aov(self, name: str) -> None:
        self.aov = name
        self.request(refine_later=False)

    def set_exposure(self, stops: float) -> None:
        self.exposure = stops
        self.request(refine_later=False)

    def set_color(self, choice: ColorChoice) -> None:
        self.color = choice
        self.request(refine_later=False)

    def set_options(self, **changes) -> None:
        self.opts = replace(self.opts, **changes)
        self.service.set_options(self.opts)
        self.request(refine_later=False)

    def set_complexity(self, name: str) -> None:
        """Display > Complexity: subdivision surfaces refined to usdrecord's levels."""
        if name not in COMPLEXITIES:
            raise ValueError(f"unknown complexity {name!r}; one of {', '.join(COMPLEXITIES)}")
        self.complexity_actions[name].setChecked(True)
        if name != self.opts.complexity:
            self.set_options(complexity=name)
            self.status.showMessage(f"complexity: {name}")

    def step_complexity(self, step: int) -> None:
        i = COMPLEXITIES.index(self.opts.complexity) + step
        self.set_complexity(COMPLEXITIES[max(0, min(len(COMPLEXITIES) - 1, i))])

    def _set_hud(self, on: bool) -> None:
        self.viewport.hud = on
        self.viewport.update()

    # ------------------------------------------------------------ selection, edits
    def select(self, path: str | None, from_tree: bool = False,
               from_pick: bool = False) -> None:
        """Select ``path`` (tree, inspector, effect panel, outline). A pick's frame already
        carries the outline, so it needs no new frame."""
        if path == self.selection:
            return
        self.selection = path
        if not from_tree and path:
            idx = self.tree_model.index_of(path)
            if idx.isValid():
                self.tree.blockSignals(True)
                self.tree.selectionModel().setCurrentIndex(
                    idx, QtCore.QItemSelectionModel.SelectionFlag.ClearAndSelect |
                    QtCore.QItemSelectionModel.SelectionFlag.Rows)
                self.tree.blockSignals(False)
                self.tree.scrollTo(idx)
        self.attributes.show_prim(path)
        self.effects.show_prim(path)
        if not from_pick:
            self.request(refine_later=False)

    def pick(self, x: int, y: int) -> None:
        """Identify the prim under viewport pixel (x, y) through the primId AOV."""
        self._pending_pick = (x, y)
        self.request(refine_later=False, pick=(x, y))

    def edit(self, edit: Edit) -> bool:
        """Apply ``edit`` to the window's stage (the check) and the engine's copy."""
        try:
            apply_edit(self.stage, edit)
        except Exception as exc:
            from hdfx.usd.stage import tf_message

            self.status.showMessage(f"edit refused: {edit.describe()}: {tf_message(exc)}")
            return False
        self.service.edit(edit, lambda r: self.bridge.done.emit(self._edit_done, (edit, r)))
        self.request(refine_later=False)
        return True

    def _edit_done(self, args) -> None:
        edit, r = args
        if isinstance(r, BaseException):
            self.status.showMessage(f"edit failed: {r}")
        else:
            self.status.showMessage(f"edit: {edit.describe()}")

    def refresh_tree(self) -> None:
        self.tree_model.reset()
        if self.selection:
            idx = self.tree_model.index_of(self.selection)
            if idx.isValid():
                self.tree.setCurrentIndex(idx)
        self.lights.refresh()

    # ------------------------------------------------------------ frames
    def request(self, fast: bool = False, refine_later: bool = False, pick=None,
                first: bool = False) -> int:
        w, h = max(1, self.viewport.width()), max(1, self.viewport.height())
        cam = self.camera
        if isinstance(cam, FreeCamera):
            cam = replace(cam, centre=cam.centre.copy())
        req = ViewRequest(time=self.time, camera=cam, width=w, height=h, fast=fast,
                          scale=self.scale, aov=self.aov, exposure=self.exposure,
                          color=self.color, selection=self.selection, pick=pick,
                          first=first)
        if first:
            req.scale = 0.25
        self.refined = False
        serial = self.service.submit(req)
        if fast and refine_later:
            self._settle.start(SETTLE_MS)
        elif not fast:
            self._settle.stop()
        return serial

    def _refine(self) -> None:
        self.interacting = False
        if not self.playing:
            self.request(refine_later=False)

    def _on_result(self, res: ViewResult) -> None:
        now = _time.perf_counter()
        self._handle_result(res, now)
        if self.history:
            self.history[-1]["gui_ms"] = (_time.perf_counter() - now) * 1e3

    def _handle_result(self, res: ViewResult, now: float) -> None:
        if res.error:
            self.status.showMessage(f"render failed: {res.error}")
            return
        if res.kind == "pick":
            self._pending_pick = None
            self.picked = res.picked
            self.select(res.picked or None, from_pick=True)
            self.status.showMessage(f"picked {res.picked or 'nothing'}")
        if res.kind == "reference":
            self._continue_reference(res)
            self._update_hud(res)
            return
        self.last = res
        self.viewport.show_result(res)
        self.frame_times.append(now)
        self.latencies.append((now - res.request.t_submit) * 1e3)
        if res.request.fast:
            self.scale = adapt_scale(self.scale, res.ms.get("total", 0.0), FAST_TARGET_MS)
        self.refined = not res.request.fast and res.request.reference is None
        if self.refined and not self._prewarmed:
            # Once the refined image is up, make the interactive engine (and link its
            # programs) so that the first drag does not wait for it.
            self._prewarmed = True
            req = replace(res.request, fast=True, scale=self.scale, pick=None,
                          selection=None)
            self.service.run(lambda w: w.render(req))
        self.history.append({"serial": res.request.serial, "time": res.request.time,
                             "fast": res.request.fast, "size": (res.width, res.height),
                             "ms": res.ms, "rebuilt": res.rebuilt, "counters": res.counters,
                             "latency_ms": self.latencies[-1], "kind": res.kind,
                             "t_submit": res.request.t_submit})
        if self.compare_mode and self.refined and res.kind != "pick":
            from hdfx.viewer.compare import update_compare

            update_compare(self, res)
        self._update_hud(res)
        if res.request.first and self.last is res and not self.refined:
            self._settle.stop()
            self.request(refine_later=False)           # the first look came: refine now
        if self.playing and self.every_frame and res.request.fast:
            QtCore.QTimer.singleShot(0, self._advance_play)

    def _continue_reference(self, res: ViewResult) -> None:
        from hdfx.viewer.compare import continue_reference

        continue_reference(self, res)

    def set_compare(self, mode: str | None) -> None:
        from hdfx.viewer.compare import set_compare

        set_compare(self, mode)

    def _update_hud(self, res: ViewResult) -> None:
        # Displayed frames per second over the last second (a refined frame before a drag
        # must not dilute the drag's rate).
        ft = [t for t in self.frame_times if t > self.frame_times[-1] - 1.0]
        fps = (len(ft) - 1) / (ft[-1] - ft[0]) if len(ft) > 1 and ft[-1] > ft[0] else 0.0
        ms = res.ms
        paint = float(np.median(self.viewport.paint_ms)) if self.viewport.paint_ms else 0.0
        rb = res.rebuilt
        lines = [f"{'interactive' if res.request.fast else 'refined'} {res.width}x{res.height}"
                 f"  {fps:4.1f} fps  latency {self.latencies[-1]:.0f} ms",
                 "ms: " + " ".join(f"{k} {ms[k]:.0f}" for k in
                                   ("sync", "commit", "shadows", "draw") if k in ms),
                 "    " + " ".join(f"{k} {ms[k]:.0f}" for k in
                                   ("resolve", "readback", "total") if k in ms) +
                 f"  window {paint:.1f}",
                 f"rebuilt: programs {rb.get('programs', 0)} textures {rb.get('textures', 0)}"
                 f" buffers {rb.get('buffers', 0)} shadow_maps {rb.get('shadow_maps', 0)}",
                 f"t={res.request.time:g}  {res.camera_path}  {self.aov}"]
        if res.kind == "reference":
            lines.append(f"reference {res.counters.get('reference_spp', 0)} spp")
        self.viewport.hud_lines = lines

    # ------------------------------------------------------------ files
    def save_image_dialog(self) -> None:
        path, _ = QtWidgets.QFileDialog.getSaveFileName(self, "Save image", "view.png",
                                                        "Images (*.png *.exr *.jpg *.tif)")
        if path:
            self.save_image(path)

    def save_image(self, path: str) -> None:
        """The current view at full quality through the writers (EXR: scene-linear)."""
        from hdfx.output.writers import write_image

        res = self.last
        if res is None:
            return
        if path.lower().endswith(".exr"):
            write_image(path, res.color, kind="color")
        else:
            write_image(path, res.image, kind="color")
        self.status.showMessage(f"saved {path}")

    def render_range_dialog(self) -> None:
        from hdfx.viewer.render_dialog import RenderDialog

        dlg = RenderDialog(self)
        dlg.show()
        self._render_dialog = dlg

    def reload(self) -> None:
        self.watcher.reload_now()

    def closeEvent(self, e) -> None:
        self._settle.stop()
        self._play_timer.stop()
        self.service.close()
        super().closeEvent(e)
