"""Render the shot from the viewer: ``hdfx render`` for a frame range in a separate process
(QProcess), a progress bar and a strip of thumbnails of the frames as they land on disk (the
2004 paper's thumbnail window); the viewer stays interactive meanwhile."""
from __future__ import annotations

import os
import sys
import tempfile

from PySide6 import QtCore, QtGui, QtWidgets

THUMB = 96


#: The prim the viewer's free camera becomes in the session layer of a range render.
FREE_CAMERA_PATH = "/HdfxViewCamera"


def render_command(stage: str, out_dir: str, start: float, end: float, camera: str | None,
                   quality: str | None, width: int | None, complexity: str = "low",
                   session_layer: str | None = None) -> list[str]:
    cmd = [sys.executable, "-m", "hdfx.cli", "render", stage,
           os.path.join(out_dir, "frame.####.png"), "--frames", f"{start:g}:{end:g}", "--quiet"]
    if session_layer:
        cmd += ["--sessionLayer", session_layer]
    if camera:
        cmd += ["--camera", camera]
    if quality:
        cmd += ["--quality", quality]
    if width:
        cmd += ["--imageWidth", str(width)]
    if complexity != "low":
        cmd += ["--complexity", complexity]
    return cmd


def write_free_camera_layer(path: str, gf_camera) -> str:
    """A session layer holding the viewer's free camera as a Camera prim at
    ``FREE_CAMERA_PATH`` (transform, lens, apertures, clipping), so ``hdfx render`` sees the
    view the user framed rather than the stage's default camera."""
    from pxr import Sdf, Usd, UsdGeom

    layer = Sdf.Layer.CreateAnonymous(".usda")
    stage = Usd.Stage.Open(layer)
    UsdGeom.Camera.Define(stage, FREE_CAMERA_PATH).SetFromCamera(gf_camera,
                                                                  Usd.TimeCode.Default())
    tmp = path + ".tmp"
    layer.Export(tmp)
    os.replace(tmp, path)
    return path


def output_folder_problem(out: str) -> str | None:
    """Why frames cannot be written into ``out`` (created when missing), or None. Raises
    OSError when it cannot be created."""
    if not out:
        return "no output folder given"
    if os.path.exists(out) and not os.path.isdir(out):
        return f"{out!r} is not a folder"
    os.makedirs(out, exist_ok=True)
    if not os.access(out, os.W_OK | os.X_OK):
        return f"cannot write to the folder {out!r}: permission denied"
    return None


class RenderDialog(QtWidgets.QDialog):
    def __init__(self, window) -> None:
        super().__init__(window)
        self.win = window
        self.setWindowTitle("Render range")
        lay = QtWidgets.QVBoxLayout(self)
        form = QtWidgets.QFormLayout()
        self.start = QtWidgets.QSpinBox()
        self.end = QtWidgets.QSpinBox()
        for b, v in ((self.start, window.start), (self.end, window.end)):
            b.setRange(-100000, 100000)
            b.setValue(int(v))
        self.folder = QtWidgets.QLineEdit(tempfile.mkdtemp(prefix="hdfx-view-render-"))
        self.width_box = QtWidgets.QSpinBox()
        self.width_box.setRange(16, 8192)
        self.width_box.setValue(320)
        form.addRow("First frame", self.start)
        form.addRow("Last frame", self.end)
        form.addRow("Image width", self.width_box)
        form.addRow("Folder", self.folder)
        lay.addLayout(form)
        self.progress = QtWidgets.QProgressBar()
        lay.addWidget(self.progress)
        strip = QtWidgets.QWidget()
        self.strip = QtWidgets.QHBoxLayout(strip)
        self.strip.addStretch(1)
        scroll = QtWidgets.QScrollArea()
        scroll.setWidget(strip)
        scroll.setWidgetResizable(True)
        scroll.setMinimumHeight(THUMB + 30)
        lay.addWidget(scroll)
        self.message = QtWidgets.QLabel()
        self.message.setWordWrap(True)
        lay.addWidget(self.message)
        self.button = QtWidgets.QPushButton("Render")
        self.button.clicked.connect(self.start_render)
        lay.addWidget(self.button)
        self.proc: QtCore.QProcess | None = None
        self.seen: set[str] = set()
        self.thumbs: list[str] = []
        self.poll = QtCore.QTimer(self)
        self.poll.timeout.connect(self._poll)
        self.resize(520, 260)

    def start_render(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            return
        out = self.folder.text().strip()
        if self.end.value() < self.start.value():
            self._refuse(f"the last frame {self.end.value()} is before the first "
                         f"{self.start.value()}")
            return
        session = None
        try:
            problem = output_folder_problem(out)
            if problem:
                self._refuse(problem)
                return
            if isinstance(self.win.camera, str):
                cam = self.win.camera
            else:
                # The free camera: written into a session layer so the frames show this
                # view, at the viewport's aspect ratio.
                free = self.win.current_free_camera()
                gf = free.gf_camera(self.win._aspect(), self.win.bounds)
                session = write_free_camera_layer(os.path.join(out, "hdfx_view_camera.usda"),
                                                  gf)
                cam = FREE_CAMERA_PATH
        except OSError as exc:
            self._refuse(f"cannot write to the folder {out!r}: {exc.strerror or exc}")
            return
        self.message.clear()
        cmd = render_command(self.win.stage_path, out, self.start.value(), self.end.value(),
                             cam, self.win.opts.quality, self.width_box.value(),
                             self.win.opts.complexity, session)
        self.total = self.end.value() - self.start.value() + 1
        self.progress.setRange(0, self.total)
        self.progress.setValue(0)
        self.proc = QtCore.QProcess(self)
        self.proc.setProcessChannelMode(QtCore.QProcess.ProcessChannelMode.MergedChannels)
        self.proc.finished.connect(self._finished)
        self.proc.start(cmd[0], cmd[1:])
        self.button.setText("Cancel")
        self.poll.start(300)

    def _refuse(self, why: str) -> None:
        """Start nothing; say why in the dialog and the status bar."""
        text = f"render not started: {why}"
        self.message.setText(text)
        self.win.status.showMessage(text)
        self.exit_code = None

    def _poll(self) -> None:
        out = self.folder.text()
        try:
            names = sorted(n for n in os.listdir(out) if n.startswith("frame.")
                           and n.endswith(".png"))
        except OSError:
            return
        for n in names:
            if n in self.seen:
                continue
            self.seen.add(n)
            path = os.path.join(out, n)
            pix = QtGui.QPixmap(path)
            if pix.isNull():
                self.seen.discard(n)      # still being renamed into place
                continue
            label = QtWidgets.QLabel()
            label.setPixmap(pix.scaledToHeight(THUMB, QtCore.Qt.TransformationMode.
                                               SmoothTransformation))
            label.setToolTip(n)
            self.strip.insertWidget(self.strip.count() - 1, label)
            self.thumbs.append(path)
        self.progress.setValue(len(self.seen))

    def _finished(self, code, status) -> None:
        self._poll()
        self.poll.stop()
        text = bytes(self.proc.readAll()).decode(errors="replace").strip()
        self.proc = None
        self.button.setText("Render")
        msg = f"render finished: {len(self.seen)}/{self.total} frames in {self.folder.text()}"
        if code != 0:
            msg = f"render failed ({code}): {text.splitlines()[-1] if text else ''}"
        self.win.status.showMessage(msg)
        self.exit_code = code
