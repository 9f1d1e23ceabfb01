"""GLSL assembly: ``#version``, then ``#define`` lines, then the source with ``#include``s
resolved, each file introduced by ``#line 1 <file-number>`` so compiler errors point at
real files and lines. Defines are prepended, never substituted into the text.

Unknown includes raise, include cycles raise, and ``format_compile_error`` turns a driver
log into the offending lines with context. No GL calls here.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

INCLUDE_RE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$')
GLSL_VERSION = "#version 450 core"


class ShaderSourceError(Exception):
    """A shader file that cannot be assembled (missing file or include, include cycle)."""


def shader_dir() -> Path:
    return Path(str(resources.files("hdfx.shaders")))


@dataclass
class AssembledSource:
    text: str
    files: list[str] = field(default_factory=list)   # file-number -> name

    def line_of(self, file_no: int, line_no: int) -> tuple[str, str]:
        name = self.files[file_no] if 0 <= file_no < len(self.files) else "?"
        try:
            lines = (shader_dir() / name).read_text().splitlines()
            return name, lines[line_no - 1] if 0 < line_no <= len(lines) else ""
        except OSError:
            return name, ""


def assemble(name: str, defines: dict[str, object] | None = None,
             root: Path | None = None,
             externals: dict[str, str] | None = None) -> AssembledSource:
    """``externals`` maps include names to files outside shaders/ (external effect files:
    ``#include "hdfx_user_effect.glsl"`` pulls in the material's own GLSL)."""
    root = root or shader_dir()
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

    def include(fname: str, stack: tuple[str, ...]) -> None:
        if fname in stack:
            raise ShaderSourceError("include cycle: " + " -> ".join(stack + (fname,)))
        path = Path(externals[fname]) if fname in externals else root / fname
        if not path.is_file():
            where = f" (included from {stack[-1]})" if stack else ""
            raise ShaderSourceError(f"unknown shader file {fname!r}{where}")
        file_no = len(out.files)
        out.files.append(str(path) if fname in externals else fname)
        parts.append(f"#line 1 {file_no}")
        for i, line in enumerate(path.read_text().splitlines(), start=1):
            m = INCLUDE_RE.match(line)
            if m:
                include(m.group(1), stack + (fname,))
                parts.append(f"#line {i + 1} {file_no}")
            elif line.lstrip().startswith("#version"):
                parts.append("")   # the assembler owns the version line
            else:
                parts.append(line)

    include(name, ())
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
