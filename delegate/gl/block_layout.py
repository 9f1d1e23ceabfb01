"""GPU block layouts declared once in Python and emitted as GLSL: the rule engine behind
``lights/layout.py`` (std140 uniform blocks: the light and shadow records) and
``materials/layout.py`` (the std430 material storage buffer).

A ``Layout`` holds the rules (``"std140"`` or ``"std430"``), the array-size constants the
GLSL names and the structs declared so far; ``Struct`` and ``Block`` give member offsets in
32-bit words (``at``), sizes and strides, and their GLSL declaration with each member's doc
as a trailing comment. The packers write at ``at(...)`` and the generated shader includes
are ``emit`` of the same objects, so the two cannot disagree (tests/test_light_layout.py,
tests/test_material_layout.py check the emitted files are current, without GL).

Offsets follow OpenGL 4.6 section 7.6.2.2: a scalar aligns to 4 bytes, a vec2 to 8, a vec3
or vec4 to 16, a mat4 is four vec4 columns; an array's stride is its element's size rounded
up to the element's alignment; a struct aligns to its largest member's alignment and its size
rounds up to that. std140 further rounds the alignment of arrays and structs (and so the
array stride) up to that of a vec4 (rules 4 and 9).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

WORD = 4
VEC4_ALIGN = 16
# (base alignment, size) in bytes.
TYPES = {"float": (4, 4), "int": (4, 4), "uint": (4, 4),
         "vec2": (8, 8), "ivec2": (8, 8), "uvec2": (8, 8),
         "vec3": (16, 12), "ivec3": (16, 12), "uvec3": (16, 12),
         "vec4": (16, 16), "ivec4": (16, 16), "uvec4": (16, 16),
         "mat4": (16, 64)}


def round_up(n: int, a: int) -> int:
    return (n + a - 1) // a * a


@dataclass(frozen=True)
class Field:
    name: str
    type: str                   # a TYPES name or a Struct's name in the same Layout
    count: int | str = 1        # 1, an int, or a name of the Layout's constants
    doc: str = ""


class Layout:
    """The rules, constants and structs of one family of blocks."""

    def __init__(self, rules: str, constants: dict[str, int], doc_column: int) -> None:
        if rules not in ("std140", "std430"):
            raise ValueError(f"unknown block layout rules {rules!r}")
        self.rules = rules
        self.constants = constants
        self.doc_column = doc_column
        self.structs: dict[str, Struct] = {}

    def length(self, f: Field) -> int:
        return f.count if isinstance(f.count, int) else self.constants[f.count]

    def align_size(self, type_name: str) -> tuple[int, int]:
        """(base alignment, size) in bytes of one element of ``type_name``."""
        if type_name in TYPES:
            return TYPES[type_name]
        s = self.structs[type_name]
        return s.align, s.size

    def stride(self, type_name: str, array: bool) -> tuple[int, int]:
        """(alignment, stride) of ``type_name`` as a member: an array element's stride rounds
        its size up to its alignment (std140: also to a vec4's)."""
        a, s = self.align_size(type_name)
        if self.rules == "std140" and (array or type_name in self.structs):
            a = round_up(a, VEC4_ALIGN)
        return a, round_up(s, a)

    def members(self, head: str, fields: tuple[Field, ...]) -> str:
        lines = [head]
        for f in fields:
            decl = f"    {f.type} {f.name}" + ("" if f.count == 1 else f"[{f.count}]") + ";"
            doc = f.doc.split("\n") if f.doc else []
            if not doc:
                lines.append(decl)
                continue
            pad = max(len(decl) + 1, self.doc_column)
            lines.append(f"{decl:<{pad}}// {doc[0]}")
            lines.extend(" " * pad + f"// {d}" for d in doc[1:])
        return "\n".join(lines) + "\n"


class Struct:
    """A struct of ``layout``'s rules (registered there under ``name``)."""

    def __init__(self, layout: Layout, name: str, fields: tuple[Field, ...]) -> None:
        self.layout, self.name, self.fields = layout, name, fields
        self._placed = self._place()
        layout.structs[name] = self

    def _place(self) -> list[tuple[Field, int, int]]:
        """(field, byte offset, byte size of all its elements)."""
        out, o = [], 0
        for f in self.fields:
            array = f.count != 1
            a, stride = self.layout.stride(f.type, array)
            o = round_up(o, a)
            size = stride * self.layout.length(f) if array else self.layout.align_size(f.type)[1]
            out.append((f, o, size))
            o += size
        return out

    @property
    def align(self) -> int:
        a = max(self.layout.stride(f.type, f.count != 1)[0] for f in self.fields)
        return round_up(a, VEC4_ALIGN) if self.layout.rules == "std140" else a

    @property
    def size(self) -> int:
        """Bytes of one struct (the array stride of an array of it)."""
        _f, o, s = self._placed[-1]
        return round_up(o + s, self.align)

    @property
    def words(self) -> int:
        return self.size // WORD

    floats = words      # the light packers count float32 words

    def at(self, name: str) -> int:
        """The 32-bit word offset of member ``name``."""
        for f, o, _s in self._placed:
            if f.name == name:
                return o // WORD
        raise KeyError(f"{self.name} has no member {name}")

    def stride(self, name: str) -> int:
        """The word stride of array member ``name``."""
        f = next(f for f in self.fields if f.name == name)
        return self.layout.stride(f.type, True)[1] // WORD

    def glsl(self) -> str:
        return self.layout.members(f"struct {self.name} {{", self.fields) + "};\n"


class Block(Struct):
    """A uniform block or a storage buffer at ``binding`` (not a struct others can hold)."""

    def __init__(self, layout: Layout, name: str, binding: int, fields: tuple[Field, ...],
                 storage: bool = False) -> None:
        self.binding, self.storage = binding, storage
        self.layout, self.name, self.fields = layout, name, fields
        self._placed = self._place()

    def glsl(self) -> str:
        kind = "readonly buffer" if self.storage else "uniform"
        head = f"layout({self.layout.rules}, binding = {self.binding}) {kind} {self.name} {{"
        return self.layout.members(head, self.fields) + "};\n"


def generated_banner(module: str, source: str, about: list[str], guard: str) -> list[str]:
    """The opening lines of a generated include: where it comes from, what it holds, and its
    include guard (closed by the caller's ``#endif``)."""
    return [f"// GENERATED by {module} ({source}) - do not edit here:",
            f"// edit the layout there and run `python -m {module}`."] + \
        [f"// {line}" for line in about] + [f"#ifndef {guard}", f"#define {guard}"]


def write_generated(text: str, target: Path, argv: list[str] | None) -> int:
    """A layout module's ``main``: rewrite its generated include, or with ``--check`` say
    whether it is current (exit 1 when stale)."""
    if argv and "--check" in argv:
        same = target.exists() and target.read_text() == text
        print(f"{target.name}: {'up to date' if same else 'stale'}")
        return 0 if same else 1
    target.write_text(text)
    print(f"wrote {target}")
    return 0


def shader_path(name: str) -> Path:
    """A file of the hdfx.shaders package (the source tree's in an editable install)."""
    import hdfx.shaders

    return Path(hdfx.shaders.__file__).resolve().parent / name

