"""A resolved material network: plain, frozen data (no pxr here).

``hdfx.usd.material_reader`` turns a ``UsdShade.Material`` into a :class:`MaterialNetwork`;
everything downstream (effect specialisation, texture loading, the CPU BRDF) works from this
data only. All classes are frozen and hashable (tuples, never lists), so a network can key a
cache of compiled effects.

A network always lists *every* UsdPreviewSurface input (spec defaults filled in), whatever the
surface kind, so ``network.input("roughness")`` never fails for a known input name.

Conventions
- Constant values are tuples of floats, scalars as 1-tuples (``useSpecularWorkflow`` as
  ``(0.0,)``/``(1.0,)``). Only ``glslfx_params`` may hold a 1-tuple of ``str`` for string or
  token parameters; asset parameters are textures (``kind == "texture"``).
- ``InputValue.channel`` names the components taken from the source: for a texture one of the
  UsdUVTexture outputs ``r|g|b|a|rgb``; for a primvar ``""`` (the reader's full value, its width
  matches the input), ``"r"`` (the first component) or ``"rgb"`` (the first three). A 1-wide
  channel feeding a 3-wide input (``diffuseColor`` <- ``r``) is broadcast to all three.
- For ``kind == "primvar"``, ``value`` is the reader's fallback, already fitted to the input's
  width (the material constant when no vertex stream carries the primvar);
  ``primvar_fallback`` is the reader's own fallback at the reader's width (what a mesh that
  lacks the primvar carries in its stream).
- Reader values are the primvar's values as authored: USD and the UsdPreviewSurface spec give
  readers no space conversion, so ``point``/``normal``/``vector`` readers return object-space
  values, untransformed (as Storm does).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

#: Every UsdPreviewSurface (spec 2.5/2.6) numeric input and its spec default, as float tuples.
PREVIEW_SURFACE_DEFAULTS: Mapping[str, tuple[float, ...]] = MappingProxyType({
    "clearcoat": (0.0,),
    "clearcoatRoughness": (0.01,),
    "diffuseColor": (0.18, 0.18, 0.18),
    "displacement": (0.0,),
    "emissiveColor": (0.0, 0.0, 0.0),
    "ior": (1.5,),
    "metallic": (0.0,),
    "normal": (0.0, 0.0, 1.0),
    "occlusion": (1.0,),
    "opacity": (1.0,),
    "opacityThreshold": (0.0,),
    "roughness": (0.5,),
    "specularColor": (0.0, 0.0, 0.0),
    "useSpecularWorkflow": (0.0,),
})

#: The token input ``opacityMode`` (kept apart from the numeric inputs) and its legal values.
OPACITY_MODE_DEFAULT = "transparent"
OPACITY_MODES = ("transparent", "presence")

#: UsdUVTexture token inputs: legal values (the first is the default).
WRAP_MODES = ("useMetadata", "black", "clamp", "repeat", "mirror")
SOURCE_COLOR_SPACES = ("auto", "raw", "sRGB")
TEXTURE_CHANNELS = ("r", "g", "b", "a", "rgb")

#: Surface kinds of a network.
SURFACE_PREVIEW = "UsdPreviewSurface"
SURFACE_GLSLFX = "glslfx"
SURFACE_FALLBACK = "fallback"


@dataclass(frozen=True)
class Transform2d:
    """UsdTransform2d: ``result = translation + R(rotation) * (scale * st)``, degrees CCW."""

    translation: tuple[float, float] = (0.0, 0.0)
    rotation: float = 0.0
    scale: tuple[float, float] = (1.0, 1.0)

    def apply(self, st: tuple[float, float]) -> tuple[float, float]:
        """The transformed coordinate (pure Python, for tests and the CPU path)."""
        x, y = self.scale[0] * st[0], self.scale[1] * st[1]
        c, s = math.cos(math.radians(self.rotation)), math.sin(math.radians(self.rotation))
        return (self.translation[0] + c * x - s * y, self.translation[1] + s * x + c * y)


@dataclass(frozen=True)
class StSource:
    """Where a texture's ``st`` comes from.

    ``primvar`` is the primvar reader's varname; ``""`` means no primvar: the constant
    ``fallback`` is the coordinate (an authored, unconnected ``st`` value). ``fallback`` is also
    the reader's fallback where the primvar is missing. ``transform`` is applied after reading.
    """

    primvar: str = "st"
    transform: Transform2d | None = None
    fallback: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class TextureNode:
    """A UsdUVTexture. ``asset_path`` is the file as authored; ``anchor`` is the identifier of
    the layer holding the winning opinion (relative paths resolve against it);
    ``resolved_path`` is what the USD resolver gave, else the path anchored to ``anchor``
    (``<UDIM>`` kept), ``""`` without a file."""

    prim_path: str
    asset_path: str
    anchor: str | None
    wrap_s: str = "useMetadata"
    wrap_t: str = "useMetadata"
    source_color_space: str = "auto"
    fallback: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    scale: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    bias: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    st: StSource = field(default_factory=StSource)
    resolved_path: str = ""

    @property
    def is_udim(self) -> bool:
        return "<UDIM>" in self.asset_path


@dataclass(frozen=True)
class InputValue:
    """The value feeding one shader input: a constant, a texture channel or a primvar."""

    kind: str                       # "constant" | "texture" | "primvar"
    value: tuple = ()               # constant value / primvar fallback (floats)
    texture: TextureNode | None = None
    channel: str = ""               # texture: r|g|b|a|rgb; primvar: ""|r|rgb
    primvar: str = ""               # primvar reader varname
    primvar_type: str = ""          # float|float2|float3|float4|int|normal|point|vector
    primvar_fallback: tuple = ()    # the reader's fallback at the reader's width

    @classmethod
    def constant(cls, value: tuple) -> "InputValue":
        return cls(kind="constant", value=tuple(value))

    @property
    def is_constant(self) -> bool:
        return self.kind == "constant"


@dataclass(frozen=True)
class MaterialNetwork:
    """A material resolved for hdfx: which surface, and every input's value."""

    path: str
    surface: str                    # "UsdPreviewSurface" | "glslfx" | "fallback"
    surface_prim: str = ""
    render_context: str = ""        # chosen output: "hdfx" | "glslfx" | "" (universal)
    inputs: tuple[tuple[str, InputValue], ...] = ()   # every preview input, sorted by name
    opacity_mode: str = OPACITY_MODE_DEFAULT
    glslfx_source: str = ""         # resolved path of the effect file (surface == "glslfx")
    glslfx_params: tuple[tuple[str, InputValue], ...] = ()
    warnings: tuple[str, ...] = ()

    def input(self, name: str) -> InputValue:
        """The value of a preview-surface input; KeyError for a name that is not one."""
        for key, value in self.inputs:
            if key == name:
                return value
        if name in PREVIEW_SURFACE_DEFAULTS:   # a hand-built network without that input
            return InputValue.constant(PREVIEW_SURFACE_DEFAULTS[name])
        raise KeyError(f"{name!r} is not a UsdPreviewSurface input")

    def param(self, name: str) -> InputValue:
        """A glslfx parameter by name; KeyError when absent."""
        for key, value in self.glslfx_params:
            if key == name:
                return value
        raise KeyError(name)

    def textures(self) -> tuple[TextureNode, ...]:
        """The distinct textures used (preview inputs, then glslfx params), in order."""
        seen: dict[TextureNode, None] = {}
        for _name, value in self.inputs + self.glslfx_params:
            if value.texture is not None:
                seen.setdefault(value.texture, None)
        return tuple(seen)

    def primvars(self) -> tuple[str, ...]:
        """Sorted primvar names the network reads (readers and texture coordinates)."""
        names = set()
        for _name, value in self.inputs + self.glslfx_params:
            if value.kind == "primvar" and value.primvar:
                names.add(value.primvar)
            if value.texture is not None and value.texture.st.primvar:
                names.add(value.texture.st.primvar)
        return tuple(sorted(names))


#: Width of each UsdPrimvarReader_<type> result.
READER_WIDTHS: Mapping[str, int] = MappingProxyType({
    "float": 1, "float2": 2, "float3": 3, "float4": 4, "int": 1,
    "normal": 3, "point": 3, "vector": 3})


@dataclass(frozen=True)
class PrimvarStream:
    """One generic per-face-vertex primvar stream (a vec4 vertex attribute): the primvar
    ``name`` as a ``UsdPrimvarReader_<type>`` reads it (int converted to float), and the
    ``fallback`` (padded to 4 with zeros) a mesh without that primvar carries instead."""

    name: str
    type: str
    fallback: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    @property
    def width(self) -> int:
        return READER_WIDTHS.get(self.type, 4)


@dataclass(frozen=True)
class PrimvarNeeds:
    """What a mesh's vertex data carries for the materials drawn on it: the main texture
    coordinate set (``st`` stream, with its reader's fallback) and the generic streams in
    attribute order; ``opacity_streams`` are the streams feeding an ``opacity`` input (their
    first component decides whether the mesh is translucent)."""

    st: str = "st"
    st_fallback: tuple[float, float] = (0.0, 0.0)
    streams: tuple[PrimvarStream, ...] = ()
    opacity_streams: tuple[int, ...] = ()


def default_inputs() -> tuple[tuple[str, InputValue], ...]:
    """Every preview-surface input at its spec default, sorted by name."""
    return tuple((name, InputValue.constant(PREVIEW_SURFACE_DEFAULTS[name]))
                 for name in sorted(PREVIEW_SURFACE_DEFAULTS))


def fallback_network(path: str, warnings: tuple[str, ...] = ()) -> MaterialNetwork:
    """The network used when no supported surface exists: displayColor shading."""
    return MaterialNetwork(path=path, surface=SURFACE_FALLBACK, inputs=default_inputs(),
                           warnings=tuple(warnings))
