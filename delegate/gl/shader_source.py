"""GLSL assembly: ``#version``, then ``#define`` lines, then the source with ``#include``s
resolved, each file introduced by ``#line 1 <file-number>`` so compiler errors point at
real files and lines. Defines are prepended, never substituted into the text.

Unknown includes raise, include cycles raise, and ``format_compile_error`` turns a driver
log into the offending lines with context. No GL calls here.

Include confinement (README "Failure behaviour"): hdfx's own files include only files of
hdfx's shader library (``shaders/``). An external effect file, and any file it includes from
its folder, may include only (1) files in the effect file's own folder or below it and
(2) hdfx's shader library - after resolving ``..`` and symbolic links; an absolute path, a
path that leaves both, a missing file or anything but a regular text file is a
:class:`ShaderSourceError` naming the include and the including file and line, and never
quoting the target's content. :func:`effect_compile_error` turns a driver log of a program
that hosts an effect into one line at the effect's file and line, quoting only the effect's
own GLSL.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

INCLUDE_RE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$')
GLSL_VERSION = "#version 450 core"


class ShaderSourceError(Exception):
    """A shader file that cannot be assembled (missing file or include, include cycle, an
    include outside the allow-list, a file that is not regular text)."""

    def __init__(self, message: str, effect: bool = False) -> None:
        super().__init__(message)
        self.effect = effect        # True: the fault is in an external effect (a user error)


def shader_dir() -> Path:
    return Path(str(resources.files("hdfx.shaders")))


@dataclass
class AssembledSource:
    text: str
    files: list[str] = field(default_factory=list)   # file-number -> name
    effect_files: set[int] = field(default_factory=set)   # file numbers of effect GLSL

    def line_of(self, file_no: int, line_no: int) -> tuple[str, str]:
        name = self.files[file_no] if 0 <= file_no < len(self.files) else "?"
        try:
            lines = (shader_dir() / name).read_text().splitlines()
            return name, lines[line_no - 1] if 0 < line_no <= len(lines) else ""
        except OSError:
            return name, ""


#: Lines of effect file number k are numbered from EFFECT_LINE_BASE * (k + 1) + 1.
EFFECT_LINE_BASE = 1_000_000


def effect_line_base(file_no: int) -> int:
    return EFFECT_LINE_BASE * (file_no + 1)


def _inside(path: Path, folder: Path) -> bool:
    try:
        path.relative_to(folder)
        return True
    except ValueError:
        return False


def _read_glsl(path: Path, shown: str, effect: bool) -> str:
    from hdfx.errors import AssetFileError
    from hdfx.safe_io import read_regular_file

    try:
        data = read_regular_file(str(path), "shader file")
    except AssetFileError as exc:
        raise ShaderSourceError(str(exc), effect) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        text = None
    if text is None or "\0" in text:
        raise ShaderSourceError(f"{shown} is not a GLSL text file (binary content)", effect)
    return text


def assemble(name: str, defines: dict[str, object] | None = None,
             root: Path | None = None,
             externals: dict[str, str] | None = None) -> AssembledSource:
    """``externals`` maps include names to files outside shaders/ (external effect files:
    ``#include "hdfx_user_effect.glsl"`` pulls in the material's own GLSL). Includes are
    confined as the module docstring says."""
    root = Path(os.path.realpath(root or shader_dir()))
    externals = externals or {}
    out = AssembledSource(text="")
    parts = [GLSL_VERSION]
    for key, value in sorted((defines or {}).items()):
        if value is True:
            parts.append(f"#define {key} 1")
        elif value is False or value is None:
            continue
        else:
            parts.append(f"#define {key} {value}")

    def resolve(fname: str, includer: tuple | None) -> tuple[Path, str, Path | None]:
        """(file, shown name, effect folder or None) of an include."""
        where = f" (included from {includer[0]}:{includer[1]})" if includer else ""
        if includer is None or includer[2] is None:          # hdfx's own file
            if fname in externals:
                path = Path(externals[fname])
                folder = Path(os.path.realpath(path.parent))
                return path, str(path), folder
            target = Path(os.path.realpath(root / fname))
            if Path(fname).is_absolute() or not _inside(target, root):
                raise ShaderSourceError(f"shader include {fname!r}{where} is outside hdfx's "
                                        f"shader library")
            if not target.exists():
                raise ShaderSourceError(f"unknown shader file {fname!r}{where}")
            return target, fname, None
        folder = includer[2]                                  # an effect's file
        if Path(fname).is_absolute():
            raise ShaderSourceError(f"effect include {fname!r}{where} is an absolute path; "
                                    f"effects may include only files in their own folder "
                                    f"({folder}) or hdfx's shader library", True)
        local = Path(os.path.realpath(folder / fname))
        if _inside(local, folder) and os.path.lexists(local):
            return local, str(local), folder
        lexical = Path(os.path.normpath(folder / fname))
        if _inside(lexical, folder) and os.path.lexists(lexical):
            raise ShaderSourceError(f"effect include {fname!r}{where} is a link that leads "
                                    f"outside the effect's folder ({folder}) and hdfx's "
                                    f"shader library", True)
        library = Path(os.path.realpath(root / fname))
        if _inside(library, root) and library.exists():
            return library, fname, None
        if not _inside(local, folder) and not _inside(library, root):
            raise ShaderSourceError(f"effect include {fname!r}{where} is outside the effect's "
                                    f"folder ({folder}) and hdfx's shader library", True)
        raise ShaderSourceError(f"unknown shader file {fname!r}{where}: not in the effect's "
                                f"folder ({folder}) nor in hdfx's shader library", True)

    def include(fname: str, includer: tuple | None, stack: tuple[str, ...]) -> None:
        path, shown, folder = resolve(fname, includer)
        key = str(path)
        if key in stack:
            names = [os.path.relpath(k, root) if _inside(Path(k), root) else k
                     for k in stack + (key,)]
            raise ShaderSourceError("include cycle: " + " -> ".join(names), folder is not None)
        text = _read_glsl(path, shown, folder is not None)
        file_no = len(out.files)
        out.files.append(shown)
        if folder is not None:
            out.effect_files.add(file_no)
        # Effect files number their lines from a base of their own: Mesa reports every error
        # as source string 0, so the line number alone must say which file it is in.
        base = effect_line_base(file_no) if folder is not None else 0
        parts.append(f"#line {base + 1} {file_no}")
        for i, line in enumerate(text.splitlines(), start=1):
            m = INCLUDE_RE.match(line)
            if m:
                include(m.group(1), (shown, i, folder), stack + (key,))
                parts.append(f"#line {base + i + 1} {file_no}")
            elif line.lstrip().startswith("#version"):
                parts.append("")   # the assembler owns the version line
            else:
                parts.append(line)

    include(name, None, ())
    out.text = "\n".join(parts) + "\n"
    return out


ERROR_RE = re.compile(r"(\d+):(\d+)\(\d+\)")   # Mesa: "0:12(3): error: ..."
ERROR_RE_NV = re.compile(r"^(\d+)\((\d+)\)")   # NVIDIA: "0(12) : error ..."


def format_compile_error(log: str, sources: dict[str, AssembledSource], context: int = 2) -> str:
    """The driver's log plus, for each error location, the source lines around it."""
    lines = [log.strip()]
    seen = set()
    for m in list(ERROR_RE.finditer(log)) + [ERROR_RE_NV.match(x) for x in log.splitlines()]:
        if not m:
            continue
        file_no, line_no = int(m.group(1)), int(m.group(2))
        for stage, src in sources.items():
            if (stage, file_no, line_no) in seen or file_no >= len(src.files):
                continue
            seen.add((stage, file_no, line_no))
            name = src.files[file_no]
            try:
                text = (Path(name) if Path(name).is_absolute() else shader_dir() / name
                        ).read_text().splitlines()
            except OSError:
                continue
            lo, hi = max(1, line_no - context), min(len(text), line_no + context)
            lines.append(f"--- {stage}: {name}:{line_no}")
            for n in range(lo, hi + 1):
                mark = ">>" if n == line_no else "  "
                lines.append(f"{mark} {n:4d} | {text[n - 1]}")
    return "\n".join(lines)


ERROR_TEXT_RE = re.compile(r"^\s*(?:\d+:\d+\(\d+\)|\d+\(\d+\))\s*:?\s*(.*)$")


def effect_compile_error(log: str, sources: dict[str, AssembledSource],
                         effect_path: str) -> str:
    """One line for a program hosting the effect ``effect_path`` that fails to compile:
    the first driver error inside the effect's own GLSL as ``FILE:LINE: message | source
    line``; when every error lies in hdfx's host shader (e.g. the effect does not define
    ``hdfx_effect``), the effect file and the driver's first message, without quoting any
    file. Never quotes a file that is not the effect's own GLSL."""
    first_host = None
    for raw in log.splitlines():
        m = ERROR_RE.search(raw) or ERROR_RE_NV.match(raw.strip())
        if not m:
            continue
        file_no, line_no = int(m.group(1)), int(m.group(2))
        if line_no > EFFECT_LINE_BASE:
            file_no, line_no = line_no // EFFECT_LINE_BASE - 1, line_no % EFFECT_LINE_BASE
        text = ERROR_TEXT_RE.match(raw.strip())
        message = " ".join((text.group(1) if text else raw).split())[:300]
        for src in sources.values():
            if file_no in src.effect_files and file_no < len(src.files):
                name = src.files[file_no]
                try:
                    lines = Path(name).read_text(errors="replace").splitlines()
                    quoted = lines[line_no - 1].strip() if 0 < line_no <= len(lines) else ""
                except OSError:
                    quoted = ""
                tail = f" | {quoted[:160]}" if quoted else ""
                if "undeclared" in message and ("PARAM_" in message or "TEXTURE_" in message):
                    from hdfx.materials.effect import MAX_EFFECT_PARAMS, MAX_TEXTURES

                    tail += (f" (an effect binds at most {MAX_EFFECT_PARAMS - 1} numeric and "
                             f"{MAX_TEXTURES} texture parameters, in declaration order)")
                return f"effect {name}:{line_no}: {message}{tail}"
        if first_host is None:
            first_host = message
    if first_host is None:
        first_host = " ".join(log.split())[:300] or "the driver gave no log"
    return (f"effect {effect_path} does not compile with hdfx's host shader: {first_host} "
            f"(the effect must define vec4 hdfx_effect(EffectInput e); see "
            f"shaders/external_surface.frag.glsl)")
