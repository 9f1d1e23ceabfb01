"""Reload on file changes: every layer of the layer stack (and every layer the stage uses),
every texture and every external effect file the stage's attributes name are watched; a
change reloads the stage in the window and in the engine's copy, keeping camera, time and
selection. A file that disappears or no longer parses is a status-bar message."""
from __future__ import annotations

import os

from PySide6 import QtCore

DEBOUNCE_MS = 250


def watched_files(stage) -> list[str]:
    """The files on disk that the stage's rendering depends on."""
    from pxr import Sdf, Usd

    files: set[str] = set()
    for layer in stage.GetUsedLayers():
        p = layer.realPath
        if p and os.path.isfile(p):
            files.add(os.path.abspath(p))
    for prim in Usd.PrimRange.Stage(stage, Usd.PrimAllPrimsPredicate):
        for attr in prim.GetAttributes():
            if attr.GetTypeName() != Sdf.ValueTypeNames.Asset:
                continue
            v = attr.Get()
            resolved = getattr(v, "resolvedPath", "") if v is not None else ""
            if resolved and os.path.isfile(resolved):
                files.add(os.path.abspath(resolved))
            elif v is not None and "<UDIM>" in getattr(v, "path", ""):
                anchor = prim.GetStage().GetRootLayer().realPath
                folder = os.path.dirname(os.path.join(os.path.dirname(anchor), v.path))
                if os.path.isdir(folder):
                    files.add(folder)
    return sorted(files)


class Watcher(QtCore.QObject):
    def __init__(self, window) -> None:
        super().__init__(window)
        self.win = window
        self.fs = QtCore.QFileSystemWatcher(self)
        self.fs.fileChanged.connect(self._changed)
        self.fs.directoryChanged.connect(self._changed)
        self._timer = QtCore.QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.timeout.connect(self.reload_now)
        self.reloads = 0
        self.last_reloaded: list[str] = []
        self.changed: set[str] = set()
        self._watch()

    def _watch(self) -> None:
        old = self.fs.files() + self.fs.directories()
        if old:
            self.fs.removePaths(old)
        files = watched_files(self.win.stage)
        if files:
            self.fs.addPaths(files)
        self.files = files

    def _changed(self, path: str) -> None:
        self.changed.add(path)
        self._timer.start(DEBOUNCE_MS)

    def reload_now(self) -> None:
        changed = sorted(self.changed)
        missing = [p for p in changed if not os.path.exists(p)]
        self.changed.clear()
        win = self.win
        self.reloads += 1
        self.last_reloaded = changed
        # The engine thread reloads the layers while this thread waits (they are shared
        # with the window's stage, which must not be read meanwhile), then rebuilds.

        def done(r):
            win.bridge.done.emit(self._reloaded, (r, missing))
        win.service.reload(changed, done)
        win.request(refine_later=False)

    def _reloaded(self, args) -> None:
        r, missing = args
        win = self.win
        if isinstance(r, BaseException):
            win.status.showMessage(f"reload failed: {r}")
        elif missing:
            win.status.showMessage("missing after change: " + ", ".join(
                os.path.basename(m) for m in missing))
        else:
            win.status.showMessage(f"reloaded ({self.reloads})")
        win.refresh_tree()
        win.attributes.refresh()
        self._watch()
