"""Opening a USD stage with clear errors: missing, unreadable or corrupt files, bad masks.

Payloads are loaded (usdrecord loads everything); a population mask limits composition to
the given paths and their ancestors and descendants.
"""
from __future__ import annotations

import contextlib
import os
import re
import sys
import tempfile

from pxr import Sdf, Tf, Usd

from hdfx.errors import AssetFileError, HdfxError
from hdfx.safe_io import check_regular_file


TF_ERROR_RE = re.compile(r"Error in '.*?' at line \d+ in file .*? : '(.*)'")


def tf_message(exc: Exception) -> str:
    """The first error's own words out of a Tf.ErrorException, without C++ locations."""
    text = str(exc).strip()
    found = TF_ERROR_RE.findall(text)
    if found:
        return found[0].strip()
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return lines[-1] if lines else type(exc).__name__


USD_WARNING_RE = re.compile(r"^Warning: in \S+ at line \d+ of \S+ -- (.*?)(?: \(instantiating stage on "
                            r"stage @.*)?$")


@contextlib.contextmanager
def _captured_stderr(lines: list[str]):
    """Capture what usd-core prints on file descriptor 2 (composition warnings) so that
    hdfx reports it as its own one-line warnings instead of C++ source locations."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            lines.extend(tmp.read().decode("utf-8", "replace").splitlines())


def open_stage(path: str, mask: list[str] | None = None,
               warnings: list[str] | None = None,
               session_layer: Sdf.Layer | None = None) -> Usd.Stage:
    """Open ``path`` (any format usd-core reads) with payloads loaded, over ``session_layer``
    when one is given (usd/render_settings.py). Composition problems (missing references,
    payloads, sublayers) are appended to ``warnings``."""
    if not os.path.lexists(path):
        raise HdfxError(f"stage not found: {path}")
    if os.path.isdir(path):
        raise HdfxError(f"stage is a folder, not a file: {path}")
    try:
        check_regular_file(path, "stage")
    except AssetFileError as exc:
        raise HdfxError(str(exc)) from None
    if not os.access(path, os.R_OK):
        raise HdfxError(f"stage is not readable: {path}")
    try:
        root = Sdf.Layer.FindOrOpen(path)
        if root is None:
            raise HdfxError(f"cannot open stage {path}: not a USD file usd-core can read")
    except Tf.ErrorException as exc:
        raise HdfxError(f"cannot open stage {path}: {tf_message(exc)}") from None
    printed: list[str] = []
    try:
        with _captured_stderr(printed):
            held = check_layer_files(root)      # keeps the checked layers open for _open
            stage = _open(path, mask, session_layer)
            del held
    finally:
        for line in printed:
            m = USD_WARNING_RE.match(line.strip())
            text = m.group(1) if m else line.strip()
            if ".mtlx" in text and "Cannot determine file format" in text:
                continue    # no usdMtlx in the pip usd-core: the material reader reads it
            if text and warnings is not None:
                warnings.append(f"composition: {text}")
            elif text:
                print(line, file=sys.stderr)
    return stage


def check_layer_files(root: Sdf.Layer, limit: int = 10_000) -> list[Sdf.Layer]:
    """Walk the layers ``root`` composes (sublayers, references, payloads, in every
    variant) before usd-core does, so that none is a FIFO, a device, a folder or a link
    loop: usd-core would block reading a FIFO. Each regular local layer is opened here (and
    returned, so it stays open while the stage composes); a missing one is left to
    usd-core's own warning. Raises HdfxError naming the layer and the layer that uses it."""
    seen = {root.identifier}
    held, todo = [root], [root]
    while todo and len(seen) < limit:
        layer = todo.pop()
        for dep in layer.GetCompositionAssetDependencies():
            if not dep:
                continue
            target = layer.ComputeAbsolutePath(dep) if not layer.anonymous else dep
            if not target or target in seen or "://" in target:
                continue
            seen.add(target)
            if Sdf.Layer.IsAnonymousLayerIdentifier(target) or "[" in target:
                continue            # anonymous or inside a package: no file to block on
            if os.path.lexists(target):
                try:
                    check_regular_file(target, "layer")
                except AssetFileError as exc:
                    raise HdfxError(f"{exc} (used by {layer.identifier})") from None
            elif os.path.isabs(target):
                continue            # missing: usd-core warns about it
            try:
                sub = Sdf.Layer.FindOrOpen(target)
            except Tf.ErrorException:
                sub = None          # usd-core reports it while composing
            if sub is not None:
                held.append(sub)
                todo.append(sub)
    return held


def _open(path: str, mask: list[str] | None,
          session_layer: Sdf.Layer | None = None) -> Usd.Stage:
    try:
        if mask:
            pm = Usd.StagePopulationMask()
            for p in mask:
                if not Sdf.Path.IsValidPathString(p) or not p.startswith("/"):
                    raise HdfxError(f"--mask: {p!r} is not an absolute prim path")
                pm.Add(Sdf.Path(p))
            stage = Usd.Stage.OpenMasked(Sdf.Layer.FindOrOpen(path), session_layer, pm,
                                         Usd.Stage.LoadAll) \
                if session_layer is not None else Usd.Stage.OpenMasked(path, pm,
                                                                        Usd.Stage.LoadAll)
        elif session_layer is not None:
            stage = Usd.Stage.Open(Sdf.Layer.FindOrOpen(path), session_layer,
                                   Usd.Stage.LoadAll)
        else:
            stage = Usd.Stage.Open(path, Usd.Stage.LoadAll)
    except Tf.ErrorException as exc:
        raise HdfxError(f"cannot open stage {path}: {tf_message(exc)}") from None
    if stage is None:
        raise HdfxError(f"cannot open stage {path}: usd-core could not read it")
    return stage
