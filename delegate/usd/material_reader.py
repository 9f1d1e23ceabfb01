"""UsdShade -> :class:`hdfx.materials.network.MaterialNetwork` (with the scene delegate, the only
code that reads USD).

Public API
- ``read_material(material, time)`` -> ``MaterialNetwork``
- ``time_varying_inputs(material)`` -> ``set[str]``: preview-surface input names (and glslfx
  parameter names) whose value might vary with time through any attribute consulted to read
  it, plus the prim paths of textures whose ``file`` might vary.
- ``bound_material(prim, purpose="preview")`` -> material path or ``None``
- ``subset_materials(mesh_prim, purpose="preview", time=..., warnings=None)`` ->
  ``[(subset_path, face_indices int32 array, material_path or None)]``

Surface choice: ``outputs:hdfx:surface``, then ``outputs:glslfx:surface``, then
``outputs:surface``; an output counts only when it has a connection that reaches a supported
shader (UsdPreviewSurface, or an external ``.glsl``/``.glslfx`` effect via
``info:implementationSource = "sourceAsset"``); otherwise the next context is tried. (The
Python binding of ``UsdShadeMaterial.ComputeSurfaceSource`` in usd-core 26.11 takes a single
render context and silently falls back to universal, so the walk is done here.)

Connections are followed by this module, not by ``GetValueProducingAttributes``, so that cycles,
missing targets and undeclared outputs can be reported; the value semantics are USD's: an input
connected to an interface input (``inputs:*`` on a Material or NodeGraph) takes that input's
value, through any number of NodeGraph inputs/outputs; where the chain ends without a value, or
breaks, the deepest authored value met on the way is used (the consumer's own value included),
else the spec default.

Fallback rules (each adds a warning ``"<prim path>: <message>"``; nothing here raises for bad
content):
- no usable surface in any of the contexts -> surface ``"fallback"`` (displayColor).
  MaterialX (``outputs:mtlx:surface`` or an ``ND_*`` terminal, usd/materialx.py): the USD
  preview nodes under their ``ND_`` names are exact, ``standard_surface`` and
  ``open_pbr_surface`` are mapped (losses warned once), a ``.mtlx`` reference is read with
  the ``materialx`` package; any other MaterialX surface warns
  ``"MaterialX is not supported yet; displayColor is used"``.
- a connection to a missing prim or property, a connection cycle, several connections on one
  input (the first is used), a connection to a shader *input* or to a non-shading prim ->
  treated as unconnected (deepest authored value, else default).
- a connection to an output a shader does not declare -> accepted (warned: USD itself drops
  such connections).
- a source shader of unknown id (or a MaterialX node other than image, tiledimage,
  normalmap, geompropvalue, constant, dot, multiply, add; UsdTransform2d, a string/matrix
  reader, a texture output other than r/g/b/a/rgb) feeding an input -> as unconnected.
- width mismatches: a texture ``rgb`` (or a 3/4-wide primvar) into a scalar input -> first
  channel (``"r"``); a scalar channel into a colour input -> broadcast; a float4 primvar into a
  colour -> ``"rgb"``; a float2 primvar into a colour -> as unconnected. Constants: a scalar
  into a colour is broadcast, a wider value truncated, a narrower one -> default.
- constants: non-numeric (string, array) -> default; NaN/inf -> default; colours clamped to
  >= 0; metallic, roughness, clearcoat, clearcoatRoughness, opacity, opacityThreshold and
  occlusion clamped to [0, 1]; ior <= 0 -> 1.5; useSpecularWorkflow other than 0/1 -> 1 if
  nonzero; a zero-length constant normal -> (0, 0, 1). Unknown ``opacityMode`` -> transparent.
- UsdUVTexture: unknown wrapS/wrapT -> useMetadata, unknown sourceColorSpace -> auto,
  non-finite scale/bias/fallback -> their defaults (a 3-wide value is padded: scale/fallback
  alpha 1, bias alpha 0); no file -> ``asset_path ""`` (the renderer uses ``fallback``); a
  file that does not resolve (not UDIM) is warned and kept; ``st`` neither connected nor
  authored -> primvar ``"st"`` is assumed; ``st`` with an authored constant -> that coordinate
  (``StSource(primvar="")``); ``st`` fed by anything but a primvar reader or a UsdTransform2d
  (whose ``in`` follows the same rules) -> primvar ``"st"``.
- primvar reader without a varname -> as unconnected.
- unknown authored UsdPreviewSurface inputs are ignored (warned).
- glslfx: an effect file that does not resolve is warned and its anchored path kept. An
  asset-valued effect input becomes a texture (repeat wrap, colour space from its
  ``colorSpace`` metadata: sRGB spaces -> sRGB, raw/linear Rec.709 -> raw, others warned ->
  auto; none -> auto); an effect input connected to a UsdUVTexture output is that texture.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Iterable

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade

from hdfx.usd import materialx as mtlx
from hdfx.materials.network import (
    OPACITY_MODE_DEFAULT, OPACITY_MODES, PREVIEW_SURFACE_DEFAULTS, SOURCE_COLOR_SPACES,
    SURFACE_GLSLFX, SURFACE_PREVIEW, TEXTURE_CHANNELS, WRAP_MODES, InputValue, MaterialNetwork,
    StSource, TextureNode, Transform2d, fallback_network,
)

__all__ = ["read_material", "time_varying_inputs", "bound_material", "subset_materials",
           "RENDER_CONTEXTS", "MATERIALX_WARNING"]

#: Surface outputs in priority order ("" is the universal ``outputs:surface``).
RENDER_CONTEXTS = ("hdfx", "glslfx", "")
MATERIALX_WARNING = "MaterialX is not supported yet; displayColor is used"

PREVIEW_ID = "UsdPreviewSurface"
TEXTURE_ID = "UsdUVTexture"
TRANSFORM_ID = "UsdTransform2d"
READER_PREFIX = "UsdPrimvarReader_"
READER_WIDTHS = {"float": 1, "float2": 2, "float3": 3, "float4": 4, "int": 1,
                 "normal": 3, "point": 3, "vector": 3}
READER_UNSUPPORTED = ("string", "matrix")
EFFECT_EXTENSIONS = (".glsl", ".glslfx")

COLOR_INPUTS = ("diffuseColor", "emissiveColor", "specularColor")
UNIT_INPUTS = ("metallic", "roughness", "clearcoat", "clearcoatRoughness", "opacity",
               "opacityThreshold", "occlusion")

TEX_SCALE = (1.0, 1.0, 1.0, 1.0)
TEX_BIAS = (0.0, 0.0, 0.0, 0.0)
TEX_FALLBACK = (0.0, 0.0, 0.0, 1.0)


def _as_time(time) -> Usd.TimeCode:
    if isinstance(time, Usd.TimeCode):
        return time
    if time is None:
        return Usd.TimeCode.Default()
    return Usd.TimeCode(float(time))


def _flatten(value) -> list:
    out = []
    for item in value:
        if isinstance(item, (int, float, bool)):
            out.append(float(item))
        else:
            out.extend(_flatten(item))
    return out


def _to_floats(value) -> tuple[float, ...] | None:
    """A scalar, Gf vector or Gf matrix as floats; ``None`` for anything else."""
    if isinstance(value, bool):
        return (1.0 if value else 0.0,)
    if isinstance(value, (int, float)):
        return (float(value),)
    if isinstance(value, (str, Sdf.AssetPath)) or value is None:
        return None
    if isinstance(value, (Gf.Quatd, Gf.Quatf, Gf.Quath)):
        return (float(value.GetReal()),) + tuple(float(c) for c in value.GetImaginary())
    typename = type(value).__name__
    if typename.startswith(("Vec", "Matrix")) and type(value).__module__.startswith("pxr"):
        try:
            return tuple(_flatten(value))
        except TypeError:
            return None
    return None


def _mx_floats(value) -> tuple[float, ...] | None:
    """A MaterialX value (number, bool, Color3/Vector2/... or sequence) as floats."""
    if isinstance(value, bool):
        return (1.0 if value else 0.0,)
    if isinstance(value, (int, float)):
        return (float(value),)
    if hasattr(value, "asTuple"):
        value = value.asTuple()
    if isinstance(value, (tuple, list)):
        try:
            return tuple(float(x) for x in value)
        except (TypeError, ValueError):
            return None
    return None


def _finite(values: Iterable[float]) -> bool:
    return all(math.isfinite(v) for v in values)


@dataclass
class _Source:
    """Where a chain of connections ends.

    kind "output": ``shader``'s output ``output`` (``value_attr`` is the fallback: the deepest
    authored value on the way). kind "value": ``value_attr`` holds the value. kind "none": no
    authored value anywhere (use the default).
    """

    kind: str
    value_attr: Usd.Attribute | None = None
    shader: Usd.Prim | None = None
    output: str = ""


@dataclass
class _Reader:
    material: UsdShade.Material
    time: Usd.TimeCode
    warnings: list[str] = field(default_factory=list)
    input_attrs: dict[str, list[Usd.Attribute]] = field(default_factory=dict)
    file_attrs: dict[str, list[Usd.Attribute]] = field(default_factory=dict)
    _consulted: list[Usd.Attribute] = field(default_factory=list)
    _textures: dict[str, tuple[TextureNode, list[Usd.Attribute]]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.prim = self.material.GetPrim()
        self.stage = self.prim.GetStage()
        self.path = self.prim.GetPath().pathString

    # ------------------------------------------------------------------ messages
    def warn(self, where, message: str) -> None:
        where = where.pathString if isinstance(where, Sdf.Path) else str(where)
        text = f"{where}: {message}"
        if text not in self.warnings:
            self.warnings.append(text)

    # ------------------------------------------------------------------ connections
    def resolve(self, attr: Usd.Attribute) -> _Source:
        """Follow ``attr``'s connections through interface inputs and NodeGraph outputs."""
        visited: set[Sdf.Path] = set()
        fallback: Usd.Attribute | None = None
        current = attr
        while True:
            self._consulted.append(current)
            here = current.GetPath()
            visited.add(here)
            if current.HasAuthoredValue():
                fallback = current
            targets = current.GetConnections()
            if not targets:
                break
            if len(targets) > 1:
                self.warn(here, f"has {len(targets)} connections; only the first, "
                                f"{targets[0]}, is used")
            target = targets[0]
            if not target.IsPropertyPath():
                self.warn(here, f"connection target {target} is not a property; ignored")
                break
            if target in visited:
                self.warn(here, f"connection cycle through {target}; the connection is ignored")
                break
            prim = self.stage.GetPrimAtPath(target.GetPrimPath())
            if not prim or not prim.IsValid():
                self.warn(here, f"connection to missing prim {target.GetPrimPath()}; ignored")
                break
            name = target.name
            if prim.IsA(UsdShade.Shader):
                if not name.startswith("outputs:"):
                    self.warn(here, f"connects to {target}, a shader input, not an output; "
                                    "ignored")
                    break
                if not prim.GetAttribute(name):
                    self.warn(here, f"connects to {target}, which the shader does not "
                                    "declare; accepted")
                return _Source("output", fallback, prim, name[len("outputs:"):])
            if prim.IsA(UsdShade.NodeGraph):   # Material is a NodeGraph
                nxt = prim.GetAttribute(name)
                if not nxt or not (name.startswith("inputs:") or name.startswith("outputs:")):
                    self.warn(here, f"connection to missing property {target}; ignored")
                    break
                current = nxt
                continue
            self.warn(here, f"connects to {target} on a {prim.GetTypeName() or 'typeless'} "
                            "prim, which is not a shading node; ignored")
            break
        return _Source("value", fallback) if fallback is not None else _Source("none")

    def resolve_input(self, prim: Usd.Prim, name: str) -> _Source:
        attr = prim.GetAttribute(f"inputs:{name}")
        if not attr:
            return _Source("none")
        return self.resolve(attr)

    # ------------------------------------------------------------------ values
    def get(self, attr: Usd.Attribute):
        try:
            return attr.Get(self.time)
        except Exception as exc:  # noqa: BLE001 - a corrupt value must not stop a render
            self.warn(attr.GetPath(), f"value cannot be read ({exc}); default used")
            return None

    def floats(self, src: _Source, width: int, default: tuple[float, ...],
               where: Sdf.Path) -> tuple[float, ...]:
        """The constant of ``src`` fitted to ``width`` floats (``default`` when unusable)."""
        attr = src.value_attr
        if attr is None:
            return default
        if attr.GetTypeName().isArray:
            self.warn(attr.GetPath(), "is an array, not a shader value; default used")
            return default
        raw = self.get(attr)
        if raw is None:
            return default
        values = _to_floats(raw)
        if values is None:
            self.warn(attr.GetPath(), f"value {raw!r} is not numeric; default used")
            return default
        if len(values) == width:
            return values
        if len(values) == 1:
            self.warn(attr.GetPath(), f"scalar value for a {width}-wide input {where}; "
                                      "broadcast")
            return values * width
        if len(values) > width:
            self.warn(attr.GetPath(), f"{len(values)}-wide value for a {width}-wide input "
                                      f"{where}; the first {width} used")
            return values[:width]
        self.warn(attr.GetPath(), f"{len(values)}-wide value for a {width}-wide input {where}; "
                                  "default used")
        return default

    def text(self, src: _Source) -> str | None:
        """A string or token constant of ``src``."""
        if src.value_attr is None:
            return None
        raw = self.get(src.value_attr)
        if raw is None:
            return None
        if isinstance(raw, str):
            return raw
        self.warn(src.value_attr.GetPath(), f"value {raw!r} is not a string or token; ignored")
        return None

    def token(self, prim: Usd.Prim, name: str, legal: tuple[str, ...], default: str) -> str:
        src = self.resolve_input(prim, name)
        where = prim.GetPath().AppendProperty(f"inputs:{name}")
        if src.kind == "output":
            self.warn(where, f"is connected to a shader output; {default!r} used")
            src = _Source("value", src.value_attr) if src.value_attr else _Source("none")
        value = self.text(src)
        if value is None:
            return default
        if value not in legal:
            self.warn(where, f"unknown value {value!r} (expected one of {', '.join(legal)}); "
                             f"{default!r} used")
            return default
        return value

    def const_input(self, prim: Usd.Prim, name: str, width: int,
                    default: tuple[float, ...]) -> tuple[float, ...]:
        """A numeric input that must be a constant (texture and transform parameters)."""
        src = self.resolve_input(prim, name)
        where = prim.GetPath().AppendProperty(f"inputs:{name}")
        if src.kind == "output":
            self.warn(where, "is connected to a shader output, which hdfx does not evaluate "
                             "here; treated as unconnected")
        values = self.floats(src, width, default, where) if src.value_attr else default
        if not _finite(values):
            self.warn(where, f"non-finite value {values}; default used")
            return default
        return values

    def anchor_of(self, attr: Usd.Attribute) -> str | None:
        """Identifier of the layer holding ``attr``'s winning value opinion."""
        source = attr.GetResolveInfo(self.time).GetSource()
        sampled = source in (Usd.ResolveInfoSourceTimeSamples, Usd.ResolveInfoSourceValueClips)
        for spec in attr.GetPropertyStack(self.time):
            if sampled:
                if spec.layer.GetNumTimeSamplesForPath(spec.path) > 0:
                    return spec.layer.identifier
            elif spec.HasDefaultValue():
                return spec.layer.identifier
        return None

    def asset(self, attr: Usd.Attribute, what: str,
              owner: Usd.Prim | None = None) -> tuple[str, str | None, str]:
        """(authored path, anchor layer, resolved path) of an asset-valued attribute; a
        missing file is warned on ``owner`` (the texture or effect) when given."""
        raw = self.get(attr)
        if raw is None:
            return "", None, ""
        if isinstance(raw, Sdf.AssetPath):
            authored, resolved = raw.path, raw.resolvedPath
        elif isinstance(raw, str):
            authored, resolved = raw, ""
        else:
            self.warn(attr.GetPath(), f"{what} value {raw!r} is not an asset path; ignored")
            return "", None, ""
        if not authored:
            return "", None, ""
        anchor = self.anchor_of(attr)
        if not resolved:
            layer = Sdf.Layer.Find(anchor) if anchor else None
            resolved = (Sdf.ComputeAssetPathRelativeToLayer(layer, authored) if layer
                        else authored)
            if "<UDIM>" not in authored:
                if owner is None or owner.GetPath() == attr.GetPath().GetPrimPath():
                    self.warn(attr.GetPath(), f"{what} {authored!r} not found")
                else:
                    self.warn(owner.GetPath(), f"{what} {authored!r} (from {attr.GetPath()}) "
                                               "not found")
        return authored, anchor, resolved

    # ------------------------------------------------------------------ nodes
    @staticmethod
    def shader_id(prim: Usd.Prim) -> str:
        shader = UsdShade.Shader(prim)
        if shader.GetImplementationSource() != UsdShade.Tokens.id:
            return ""
        sid = shader.GetShaderId() or ""
        return mtlx.ALIASES.get(sid, sid)     # MaterialX's own USD preview nodes

    def varname(self, reader: Usd.Prim) -> str:
        name = self.text(self.resolve_input(reader, "varname"))
        if not name:
            self.warn(reader.GetPath(), "primvar reader has no varname")
            return ""
        return name

    def reader_info(self, reader: Usd.Prim, sid: str) -> tuple[str, int, str] | None:
        """(varname, width, type) of a primvar reader, or None (warned) when unusable."""
        kind = sid[len(READER_PREFIX):]
        if kind not in READER_WIDTHS:
            what = "not supported" if kind in READER_UNSUPPORTED else "unknown"
            self.warn(reader.GetPath(), f"primvar reader type {sid} is {what} for shading "
                                        "inputs; treated as unconnected")
            return None
        name = self.varname(reader)
        if not name:
            return None
        return name, READER_WIDTHS[kind], kind

    def st_source(self, prim: Usd.Prim, name: str, allow_transform: bool) -> StSource:
        """The coordinate source of a texture's ``st`` (or a transform's ``in``)."""
        where = prim.GetPath().AppendProperty(f"inputs:{name}")
        src = self.resolve_input(prim, name)
        if src.kind == "value":
            return StSource(primvar="", fallback=self.floats(src, 2, (0.0, 0.0), where))
        if src.kind == "none":
            self.warn(where, "is not connected; primvar 'st' is assumed")
            return StSource()
        sid = self.shader_id(src.shader)
        if sid.startswith(READER_PREFIX):
            info = self.reader_info(src.shader, sid)
            if info is not None:
                varname, width, _kind = info
                if width != 2:
                    self.warn(src.shader.GetPath(), f"{sid} feeds {where}; its first two "
                                                    "components are used")
                fb = self.const_input(src.shader, "fallback", width, (0.0,) * width)
                fb2 = (fb + (0.0, 0.0))[:2]
                return StSource(primvar=varname, fallback=fb2)
        elif sid == TRANSFORM_ID and allow_transform:
            xf = src.shader
            inner = self.st_source(xf, "in", allow_transform=False)
            rotation = self.const_input(xf, "rotation", 1, (0.0,))[0]
            scale = self.const_input(xf, "scale", 2, (1.0, 1.0))
            translation = self.const_input(xf, "translation", 2, (0.0, 0.0))
            return replace(inner, transform=Transform2d(translation=translation,
                                                        rotation=rotation, scale=scale))
        else:
            self.warn(where, f"is fed by {src.shader.GetPath()} ({sid or 'no id'}), not a "
                             "primvar reader or UsdTransform2d; primvar 'st' is assumed")
        return StSource()

    def texture(self, prim: Usd.Prim) -> TextureNode:
        path = prim.GetPath().pathString
        cached = self._textures.get(path)
        if cached is not None:
            self._consulted.extend(cached[1])
            return cached[0]
        outer, self._consulted = self._consulted, []
        file_src = self.resolve_input(prim, "file")
        file_chain = list(self._consulted)
        if file_src.kind == "output":
            self.warn(prim.GetPath().AppendProperty("inputs:file"),
                      "is connected to a shader output; treated as unconnected")
        authored, anchor, resolved = ("", None, "")
        if file_src.value_attr is not None:
            authored, anchor, resolved = self.asset(file_src.value_attr, "texture file", prim)
        if not authored:
            self.warn(prim.GetPath(), "UsdUVTexture has no file; its fallback is used")
        self.file_attrs[path] = file_chain
        node = TextureNode(
            prim_path=path, asset_path=authored, anchor=anchor, resolved_path=resolved,
            wrap_s=self.token(prim, "wrapS", WRAP_MODES, "useMetadata"),
            wrap_t=self.token(prim, "wrapT", WRAP_MODES, "useMetadata"),
            source_color_space=self.token(prim, "sourceColorSpace", SOURCE_COLOR_SPACES, "auto"),
            fallback=self.vec4(prim, "fallback", TEX_FALLBACK),
            scale=self.vec4(prim, "scale", TEX_SCALE),
            bias=self.vec4(prim, "bias", TEX_BIAS),
            st=self.st_source(prim, "st", allow_transform=True),
        )
        mine = self._consulted
        self._consulted = outer + mine
        self._textures[path] = (node, mine)
        return node

    def vec4(self, prim: Usd.Prim, name: str, default: tuple[float, ...]) -> tuple[float, ...]:
        src = self.resolve_input(prim, name)
        attr = src.value_attr
        if attr is not None and not attr.GetTypeName().isArray:
            values = _to_floats(self.get(attr))
            if values is not None and len(values) == 3:   # float3 authored for a float4
                self.warn(attr.GetPath(), f"3-wide value for float4 input {name}; padded")
                values = values + default[3:]
                return values if _finite(values) else default
        return self.const_input(prim, name, 4, default)

    def from_output(self, src: _Source, width: int | None, where: Sdf.Path) -> InputValue | None:
        """The InputValue of a shader output feeding a ``width``-wide input (None = unusable,
        already warned). ``width`` None (glslfx parameters) skips the width rules."""
        shader = src.shader
        sid = self.shader_id(shader)
        spath = shader.GetPath()
        if sid == TEXTURE_ID:
            channel = src.output
            if channel not in TEXTURE_CHANNELS:
                self.warn(spath, f"UsdUVTexture has no output {channel!r} (feeding {where}); "
                                 "treated as unconnected")
                return None
            node = self.texture(shader)
            if width == 1 and channel == "rgb":
                self.warn(spath, f"rgb output feeds the scalar input {where}; its first "
                                 "channel (r) is used")
                channel = "r"
            elif width is not None and width > 1 and channel != "rgb":
                self.warn(spath, f"scalar output {channel} feeds the {width}-wide input "
                                 f"{where}; broadcast")
            return InputValue(kind="texture", texture=node, channel=channel)
        if sid.startswith(READER_PREFIX):
            info = self.reader_info(shader, sid)
            if info is None:
                return None
            varname, rwidth, kind = info
            fb = self.const_input(shader, "fallback", rwidth, (0.0,) * rwidth)
            reader_fb = fb
            channel = ""
            if width is not None and width != rwidth:
                if width == 1:
                    channel, fb = "r", fb[:1]
                elif width == 3 and rwidth == 4:
                    channel, fb = "rgb", fb[:3]
                elif width == 3 and rwidth == 1:
                    channel, fb = "r", fb * 3
                else:
                    self.warn(spath, f"{sid} cannot feed the {width}-wide input {where}; "
                                     "treated as unconnected")
                    return None
                self.warn(spath, f"{sid} feeds the {width}-wide input {where}; channel "
                                 f"{channel!r} used" + (" (broadcast)" if rwidth == 1 else ""))
            return InputValue(kind="primvar", value=fb, primvar=varname, primvar_type=kind,
                              channel=channel, primvar_fallback=reader_fb)
        if sid == TRANSFORM_ID:
            self.warn(spath, f"UsdTransform2d feeds {where}; it can only feed a texture's st; "
                             "treated as unconnected")
        elif sid.startswith("ND_"):
            value = self.mx_node(shader, sid, src.output, width, where)
            if value is not None:
                return value
            self.warn(spath, f"MaterialX node {sid} feeds {where}; not supported, treated as "
                             "unconnected")
        else:
            self.warn(spath, f"unknown shader id {sid or '(none)'!r} feeds {where}; treated as "
                             "unconnected")
        return None

    # ------------------------------------------------------------------ preview surface
    def sanitize(self, where: Sdf.Path, name: str, values: tuple[float, ...],
                 fallback_of_primvar: bool = False) -> tuple:
        """Clamp/replace meaningless values of preview input ``name`` (warned)."""
        default = PREVIEW_SURFACE_DEFAULTS[name]
        if not _finite(values):
            self.warn(where, f"non-finite value {values}; default {default} used")
            return default
        if name in COLOR_INPUTS and min(values) < 0.0:
            fixed = tuple(max(v, 0.0) for v in values)
            self.warn(where, f"negative colour {values} clamped to {fixed}")
            return fixed
        if name in UNIT_INPUTS and not 0.0 <= values[0] <= 1.0:
            fixed = (min(max(values[0], 0.0), 1.0),)
            self.warn(where, f"value {values[0]} outside [0, 1]; clamped to {fixed[0]}")
            return fixed
        if name == "ior" and values[0] <= 0.0:
            self.warn(where, f"ior {values[0]} is not positive; {default[0]} used")
            return default
        if name == "useSpecularWorkflow" and values[0] not in (0.0, 1.0):
            fixed = (1.0 if values[0] != 0.0 else 0.0,)
            self.warn(where, f"value {values[0]} is not 0 or 1; {int(fixed[0])} used")
            return fixed
        if name == "normal" and not any(values) and not fallback_of_primvar:
            self.warn(where, f"zero-length normal; {default} used")
            return default
        return values

    def preview_input(self, shader: Usd.Prim, name: str) -> InputValue:
        default = PREVIEW_SURFACE_DEFAULTS[name]
        width = len(default)
        where = shader.GetPath().AppendProperty(f"inputs:{name}")
        src = self.resolve_input(shader, name)
        if src.kind == "output":
            value = self.from_output(src, width, where)
            if value is not None:
                if value.kind == "primvar":
                    value = replace(value, value=self.sanitize(where, name, value.value,
                                                               fallback_of_primvar=True))
                return value
        values = self.floats(src, width, default, where) if src.value_attr else default
        return InputValue.constant(self.sanitize(where, name, values))

    def read_preview(self, shader: Usd.Prim) -> tuple[tuple[tuple[str, InputValue], ...], str]:
        inputs = []
        for name in sorted(PREVIEW_SURFACE_DEFAULTS):
            self._consulted = []
            inputs.append((name, self.preview_input(shader, name)))
            self.input_attrs[name] = self._consulted
        self._consulted = []
        mode = self.token(shader, "opacityMode", OPACITY_MODES, OPACITY_MODE_DEFAULT)
        self.input_attrs["opacityMode"] = self._consulted
        self._consulted = []
        for inp in UsdShade.Shader(shader).GetInputs():
            base = inp.GetBaseName()
            if base not in PREVIEW_SURFACE_DEFAULTS and base != "opacityMode":
                self.warn(inp.GetAttr().GetPath(), "is not a UsdPreviewSurface input; ignored")
        return tuple(inputs), mode

    # ------------------------------------------------------------------ glslfx
    def effect_source(self, shader: Usd.Prim) -> Usd.Attribute | None:
        """The effect-file attribute of a sourceAsset shader, when it names a .glsl(fx)."""
        if UsdShade.Shader(shader).GetImplementationSource() != UsdShade.Tokens.sourceAsset:
            return None
        for name in ("info:glslfx:sourceAsset", "info:sourceAsset"):
            attr = shader.GetAttribute(name)
            if attr and attr.HasAuthoredValue():
                raw = self.get(attr)
                path = raw.path if isinstance(raw, Sdf.AssetPath) else str(raw or "")
                if path.lower().endswith(EFFECT_EXTENSIONS):
                    return attr
        return None

    def glslfx_params(self, shader: Usd.Prim) -> tuple[tuple[str, InputValue], ...]:
        params = []
        for inp in sorted(UsdShade.Shader(shader).GetInputs(), key=lambda i: i.GetBaseName()):
            name = inp.GetBaseName()
            where = inp.GetAttr().GetPath()
            self._consulted = []
            src = self.resolve(inp.GetAttr())
            value: InputValue | None = None
            if src.kind == "output":
                value = self.from_output(src, None, where)
            if value is None and src.value_attr is not None:
                attr = src.value_attr
                raw = self.get(attr)
                if isinstance(raw, Sdf.AssetPath):
                    value = self.effect_texture(inp.GetAttr(), attr, shader)
                elif isinstance(raw, str):
                    value = InputValue.constant((raw,))
                elif raw is not None:
                    floats = None if attr.GetTypeName().isArray else _to_floats(raw)
                    if floats is None:
                        self.warn(attr.GetPath(), f"value {raw!r} is not supported as an "
                                                  "effect parameter; ignored")
                    else:
                        value = InputValue.constant(floats)
            if value is not None:
                params.append((name, value))
            # Recorded even without a value here: an input with time samples only has none
            # at the default time, yet varies.
            self.input_attrs[name] = self._consulted
        self._consulted = []
        return tuple(params)

    def effect_texture(self, attr: Usd.Attribute, value_attr: Usd.Attribute,
                       shader: Usd.Prim) -> InputValue:
        """An asset-valued effect input: a texture sampled with repeat wrap, its colour
        space from the ``colorSpace`` metadata of the input (or of the interface input that
        holds the value), else auto."""
        authored, anchor, resolved = self.asset(value_attr, "texture file", shader)
        space = "auto"
        for a in (attr, value_attr):
            if a.HasColorSpace():
                space = self.color_space(a)
                break
        node = TextureNode(prim_path=attr.GetPath().pathString, asset_path=authored,
                           anchor=anchor, resolved_path=resolved, wrap_s="repeat",
                           wrap_t="repeat", source_color_space=space,
                           st=StSource(primvar="st"))
        return InputValue(kind="texture", texture=node, channel="")

    def color_space(self, attr: Usd.Attribute) -> str:
        """``colorSpace`` metadata as a UsdUVTexture sourceColorSpace: sRGB-encoded spaces ->
        sRGB, raw/data and linear Rec.709 -> raw; anything else warns and uses auto."""
        name = str(attr.GetColorSpace() or "")
        low = name.lower().replace(" ", "_").replace("-", "_")
        if low in ("raw", "data", "utility___raw", "lin_rec709", "lin_rec709_scene",
                   "lin_srgb", "linear", "linear_rec.709_(srgb)", "scene_linear"):
            return "raw"
        if "srgb" in low and not low.startswith("lin"):
            return "sRGB"
        self.warn(attr.GetPath(), f"colorSpace {name!r} is not supported for textures; "
                                  "auto is used")
        return "auto"

    # ------------------------------------------------------------------ MaterialX
    def mx_input(self, prim: Usd.Prim, name: str, width: int,
                 default: tuple[float, ...] | None) -> InputValue | None:
        """A MaterialX node input as an InputValue (a connection, else its constant, else
        ``default``; None when neither)."""
        where = prim.GetPath().AppendProperty(f"inputs:{name}")
        src = self.resolve_input(prim, name)
        if src.kind == "output":
            value = self.from_output(src, width, where)
            if value is not None:
                return value
        if src.value_attr is not None:
            return InputValue.constant(self.floats(src, width, default or (0.0,) * width,
                                                   where))
        return None if default is None else InputValue.constant(default)

    def mx_texcoord(self, prim: Usd.Prim) -> StSource:
        src = self.resolve_input(prim, "texcoord")
        if src.kind != "output":
            return StSource()                 # MaterialX's default: texcoord index 0
        sid = self.shader_id(src.shader)
        if sid.startswith("ND_geompropvalue"):
            name = self.text(self.resolve_input(src.shader, "geomprop")) or "st"
            return StSource(primvar=name)
        if sid.startswith(READER_PREFIX) or sid == TRANSFORM_ID:
            return self.st_source(prim, "texcoord", allow_transform=True)
        return StSource()

    def mx_texture(self, prim: Usd.Prim, sid: str) -> TextureNode:
        path = prim.GetPath().pathString
        cached = self._textures.get(path)
        if cached is not None:
            return cached[0]
        file_src = self.resolve_input(prim, "file")
        authored, anchor, resolved = "", None, ""
        space = "raw"           # MaterialX: no colour space = the document's (linear)
        if file_src.value_attr is not None:
            authored, anchor, resolved = self.asset(file_src.value_attr, "texture file", prim)
            for a in (prim.GetAttribute("inputs:file"), file_src.value_attr):
                if a and a.HasColorSpace():
                    space = self.color_space(a)
                    break
        if not authored:
            self.warn(prim.GetPath(), f"{sid} has no file; its default is used")
        dflt = self.const_input(prim, "default", 4, (0.0, 0.0, 0.0, 1.0)) \
            if prim.GetAttribute("inputs:default") else (0.0, 0.0, 0.0, 1.0)
        wrap = [mtlx.ADDRESS.get(self.text(self.resolve_input(prim, k)) or "periodic", "repeat")
                for k in ("uaddressmode", "vaddressmode")]
        st = self.mx_texcoord(prim)
        if sid.startswith("ND_tiledimage"):
            tiling = self.const_input(prim, "uvtiling", 2, (1.0, 1.0))
            offset = self.const_input(prim, "uvoffset", 2, (0.0, 0.0))
            st = replace(st, transform=Transform2d(translation=(-offset[0], -offset[1]),
                                                   scale=tiling))
        node = TextureNode(prim_path=path, asset_path=authored, anchor=anchor,
                           resolved_path=resolved, wrap_s=wrap[0], wrap_t=wrap[1],
                           source_color_space=space, fallback=tuple(dflt), st=st)
        self._textures[path] = (node, [])
        return node

    def mx_node(self, prim: Usd.Prim, sid: str, output: str, width: int | None,
                where: Sdf.Path) -> InputValue | None:
        """MaterialX pattern nodes in a flattened network: images (textures), normal maps,
        geometric properties (primvars), constants and constant-folded math."""
        w = width or 3
        kind = sid.rsplit("_", 1)[-1]
        if sid.startswith(("ND_image_", "ND_tiledimage_")):
            channel = "r" if kind in ("float",) or w == 1 else "rgb"
            return InputValue(kind="texture", texture=self.mx_texture(prim, sid), channel=channel)
        if sid.startswith("ND_normalmap"):
            inner = self.mx_input(prim, "in", 3, None)
            if inner is not None and inner.kind == "texture":
                tex = replace(inner.texture, scale=(2.0, 2.0, 2.0, 1.0),
                              bias=(-1.0, -1.0, -1.0, 0.0))
                return replace(inner, texture=tex, channel="rgb")
            return None
        if sid.startswith("ND_geompropvalue_"):
            name = self.text(self.resolve_input(prim, "geomprop")) or ""
            rw = {"float": 1, "vector2": 2, "color3": 3, "vector3": 3, "color4": 4,
                  "vector4": 4}.get(kind, w)
            fb = self.const_input(prim, "default", rw, (0.0,) * rw) \
                if prim.GetAttribute("inputs:default") else (0.0,) * rw
            ptype = {1: "float", 2: "float2", 3: "float3", 4: "float4"}[rw]
            channel = "" if rw == w else ("r" if w == 1 else "rgb")
            return InputValue(kind="primvar", value=fb[:w] if rw >= w else fb * w,
                              primvar=name, primvar_type=ptype, channel=channel,
                              primvar_fallback=fb)
        if sid.startswith("ND_constant_"):
            return self.mx_input(prim, "value", w, (0.0,) * w)
        if sid.startswith("ND_dot_"):
            return self.mx_input(prim, "in", w, (0.0,) * w)
        if sid.startswith(("ND_multiply_", "ND_add_")):
            a = self.mx_input(prim, "in1", w, (0.0,) * w)
            b = self.mx_input(prim, "in2", w, (1.0 if "multiply" in sid else 0.0,) * w)
            return self.mx_fold(a, b, "mul" if "multiply" in sid else "add", prim.GetPath())
        return None

    def mx_fold(self, a: InputValue | None, b: InputValue | None, op: str,
                where) -> InputValue | None:
        """a * b or a + b with at most one non-constant side (its texture's scale or bias
        absorbs the constant); two connected sides keep the first (warned)."""
        if a is None or b is None:
            return a if b is None else b
        if a.kind == "constant" and b.kind == "constant":
            va, vb = a.value, b.value
            n = max(len(va), len(vb))
            va, vb = (va * n)[:n] if len(va) == 1 else va, (vb * n)[:n] if len(vb) == 1 else vb
            return InputValue.constant(tuple(x * y if op == "mul" else x + y
                                             for x, y in zip(va, vb)))
        tex, const = (a, b) if a.kind != "constant" else (b, a)
        if const.kind != "constant":
            self.warn(where, f"MaterialX {op} of two connected inputs; only the first is kept")
            return a
        if tex.kind != "texture":
            self.warn(where, f"MaterialX {op} of a primvar by the constant {const.value} is "
                             "not folded; the constant is dropped")
            return tex
        c = tuple(const.value) if len(const.value) >= 3 else tuple(const.value) * 3
        c4 = (c[0], c[1], c[2], 1.0)
        node = tex.texture
        if op == "mul":
            node = replace(node, scale=tuple(s * k for s, k in zip(node.scale, c4)),
                           bias=tuple(s * k for s, k in zip(node.bias, c4)))
        else:
            node = replace(node, bias=tuple(s + k for s, k in zip(node.bias,
                                                                    (c[0], c[1], c[2], 0.0))))
        return replace(tex, texture=node)

    def read_pbr(self, shader: Usd.Prim, sid: str) -> tuple[tuple[str, InputValue], ...]:
        """standard_surface / open_pbr_surface mapped to UsdPreviewSurface inputs
        (``materialx.py`` documents the mapping); what it loses is warned once."""

        def get(name, width, default):
            self._consulted = []
            return self.mx_input(shader, name, width, default)

        def lost_away(name, default):
            attr = shader.GetAttribute(f"inputs:{name}")
            if not attr:
                return False
            if UsdShade.Input(attr).HasConnectedSource():
                return True
            raw = self.get(attr)
            if raw is None:
                return False
            if isinstance(default, bool):
                return bool(raw) != default
            vals = _to_floats(raw)
            want = default if isinstance(default, tuple) else (default,)
            return vals is not None and any(abs(x - y) > 1e-6 for x, y in zip(vals, want))

        inputs = self.map_pbr(sid, get, shader.GetPath())
        lost = [n for n, d in mtlx.PBR_LOST[sid].items() if lost_away(n, d)]
        if lost:
            self.warn(shader.GetPath(), f"{sid} mapped to UsdPreviewSurface loses "
                                        f"{', '.join(lost)}")
        return inputs

    def map_pbr(self, sid: str, get, where) -> tuple[tuple[str, InputValue], ...]:
        spec = mtlx.PBR_MAP[sid]
        out = []
        for name in sorted(PREVIEW_SURFACE_DEFAULTS):
            default = PREVIEW_SURFACE_DEFAULTS[name]
            if name not in spec:
                out.append((name, InputValue.constant(default)))
                continue
            cname, cdef, wname, wdef = spec[name]
            if cdef is None:                      # normal: a normal map or nothing
                v = get(cname, 3, None)
                out.append((name, v if v is not None and v.kind == "texture"
                            else InputValue.constant(default)))
                continue
            v = get(cname, len(cdef), cdef)
            if name == "opacity" and v.kind == "constant" and len(v.value) == 3:
                v = InputValue.constant((sum(v.value) / 3.0,))
            elif name == "opacity" and v.kind == "texture":
                v = replace(v, channel="r")
            if wname is not None:
                v = self.mx_fold(v, get(wname, 1, (wdef,)), "mul", where)
            if v.kind == "constant":
                vals = tuple(v.value)
                vals = vals * len(default) if len(vals) == 1 else vals[:len(default)]
                v = InputValue.constant(self.sanitize(where, name, vals))
            out.append((name, v))
        return tuple(out)

    def read_mtlx_document(self, authored: str, resolved: str, prim_path: str
                           ) -> MaterialNetwork | None:
        """A material whose USD reference to a ``.mtlx`` file did not compose: the document
        read with the ``materialx`` package, its surface mapped like a flattened network."""
        import os

        where = self.path
        if not os.path.isfile(resolved):
            self.warn(where, f"MaterialX document {authored!r} not found")
            return None
        try:
            doc = mtlx.MtlxDocument.load(resolved)
        except Exception as exc:  # noqa: BLE001 - the package raises its own exceptions
            self.warn(where, f"MaterialX document {authored!r} cannot be read: {exc}")
            return None
        if doc.problem:
            self.warn(where, f"MaterialX document {authored!r} is invalid: {doc.problem}")
        mat = doc.material(prim_path)
        shader = doc.surface_shader(mat) if mat is not None else None
        if shader is None:
            self.warn(where, f"MaterialX document {authored!r} has no surface material "
                             f"{prim_path or ''}".rstrip())
            return None
        sid = mtlx.CATEGORY_IDS.get(shader.getCategory())
        if sid is None:
            self.warn(where, f"MaterialX surface {shader.getCategory()!r} in {authored!r} is "
                             "not one hdfx maps; displayColor is used")
            return None

        def value_of(node, name, width, default):
            inp = node.getInput(name)
            if inp is None:
                return None if default is None else InputValue.constant(default)
            up = inp.getConnectedNode()
            if up is not None:
                return node_value(up, width)
            v = inp.getValue()
            if v is None:
                return None if default is None else InputValue.constant(default)
            vals = _mx_floats(v)
            if vals is None:
                return None if default is None else InputValue.constant(default)
            if len(vals) == 1 and width > 1:
                vals = vals * width
            return InputValue.constant(vals[:width] if len(vals) >= width else
                                       (default or vals))

        def text_of(node, name, default=""):
            inp = node.getInput(name)
            return inp.getValueString() if inp is not None else default

        def node_value(node, width):
            cat = node.getCategory()
            if cat in ("image", "tiledimage"):
                file_in = node.getInput("file")
                path = doc.file_path(file_in) if file_in is not None else ""
                cs = (file_in.getColorSpace() if file_in is not None else "") or \
                    doc.doc.getColorSpace()
                space = "sRGB" if "srgb" in cs.lower() and not cs.lower().startswith("lin") \
                    else "raw"
                dv = value_of(node, "default", 4, (0.0, 0.0, 0.0, 1.0))
                fb = tuple(dv.value) + (0.0, 0.0, 0.0, 1.0)[len(dv.value):] \
                    if dv is not None and dv.kind == "constant" else (0.0, 0.0, 0.0, 1.0)
                st = StSource()
                tc = node.getInput("texcoord")
                up = tc.getConnectedNode() if tc is not None else None
                if up is not None and up.getCategory() == "geompropvalue":
                    st = StSource(primvar=text_of(up, "geomprop", "st"))
                if cat == "tiledimage":
                    t = value_of(node, "uvtiling", 2, (1.0, 1.0)).value
                    o = value_of(node, "uvoffset", 2, (0.0, 0.0)).value
                    st = replace(st, transform=Transform2d(translation=(-o[0], -o[1]),
                                                           scale=tuple(t)))
                wrap = [mtlx.ADDRESS.get(text_of(node, k, "periodic"), "repeat")
                        for k in ("uaddressmode", "vaddressmode")]
                tnode = TextureNode(prim_path=f"{resolved}:{node.getNamePath()}",
                                    asset_path=path, anchor=None, resolved_path=path,
                                    wrap_s=wrap[0], wrap_t=wrap[1], source_color_space=space,
                                    fallback=fb[:4], st=st)
                if "<UDIM>" not in path and not os.path.isfile(path):
                    self.warn(where, f"texture file {path!r} (from {authored}) not found")
                return InputValue(kind="texture", texture=tnode,
                                  channel="r" if node.getType() == "float" or width == 1
                                  else "rgb")
            if cat == "UsdUVTexture":
                file_in = node.getInput("file")
                path = doc.file_path(file_in) if file_in is not None else ""
                cs = text_of(node, "sourceColorSpace", "auto")

                def vec4(name, dflt):
                    v = value_of(node, name, 4, dflt)
                    return tuple(v.value) if v is not None and v.kind == "constant" else dflt

                st = StSource()
                sti = node.getInput("st")
                up = sti.getConnectedNode() if sti is not None else None
                if up is not None and up.getCategory().startswith("UsdPrimvarReader"):
                    st = StSource(primvar=text_of(up, "varname", "st"))
                tnode = TextureNode(
                    prim_path=f"{resolved}:{node.getNamePath()}", asset_path=path, anchor=None,
                    resolved_path=path, wrap_s=text_of(node, "wrapS", "useMetadata"),
                    wrap_t=text_of(node, "wrapT", "useMetadata"),
                    source_color_space=cs if cs in SOURCE_COLOR_SPACES else "auto",
                    fallback=vec4("fallback", TEX_FALLBACK), scale=vec4("scale", TEX_SCALE),
                    bias=vec4("bias", TEX_BIAS), st=st)
                return InputValue(kind="texture", texture=tnode,
                                  channel="r" if width == 1 else "rgb")
            if cat == "normalmap":
                inner = value_of(node, "in", 3, None)
                if inner is not None and inner.kind == "texture":
                    tex = replace(inner.texture, scale=(2.0, 2.0, 2.0, 1.0),
                                  bias=(-1.0, -1.0, -1.0, 0.0))
                    return replace(inner, texture=tex, channel="rgb")
                return None
            if cat == "constant":
                return value_of(node, "value", width, (0.0,) * width)
            if cat == "dot":
                return value_of(node, "in", width, (0.0,) * width)
            if cat in ("multiply", "add"):
                a = value_of(node, "in1", width, (0.0,) * width)
                b = value_of(node, "in2", width, ((1.0 if cat == "multiply" else 0.0),) * width)
                return self.mx_fold(a, b, "mul" if cat == "multiply" else "add", where)
            if cat == "geompropvalue":
                name = text_of(node, "geomprop")
                return InputValue(kind="primvar", value=(0.0,) * width, primvar=name,
                                  primvar_type={1: "float", 2: "float2", 3: "float3"}.get(
                                      width, "float3"), primvar_fallback=(0.0,) * width)
            self.warn(where, f"MaterialX node {cat!r} ({node.getNamePath()}) in {authored} is "
                             "not supported; the input's default is used")
            return None

        if sid == "ND_UsdPreviewSurface_surfaceshader":
            inputs = tuple((name, value_of(shader, name, len(d), d) or InputValue.constant(d))
                           for name, d in sorted(PREVIEW_SURFACE_DEFAULTS.items()))
            inputs = tuple((n, v if v.kind != "constant" else InputValue.constant(
                self.sanitize(where, n, tuple(v.value)))) for n, v in inputs)
        else:
            inputs = self.map_pbr(sid, lambda n, w, d: value_of(shader, n, w, d), where)
            lost = []
            for n, d in mtlx.PBR_LOST[sid].items():
                inp = shader.getInput(n)
                if inp is None:
                    continue
                if inp.getConnectedNode() is not None:
                    lost.append(n)
                    continue
                got = _mx_floats(inp.getValue()) or ()
                want = d if isinstance(d, tuple) else (float(d),)
                if any(abs(x - float(y)) > 1e-6 for x, y in zip(got, want)):
                    lost.append(n)
            if lost:
                self.warn(where, f"{shader.getCategory()} ({authored}) mapped to "
                                 f"UsdPreviewSurface loses {', '.join(lost)}")
        return MaterialNetwork(path=self.path, surface=SURFACE_PREVIEW,
                               surface_prim=f"{authored}:{shader.getNamePath()}",
                               render_context="mtlx", inputs=inputs,
                               opacity_mode=OPACITY_MODE_DEFAULT, warnings=tuple(self.warnings))

    # ------------------------------------------------------------------ material
    def read(self) -> MaterialNetwork:
        materialx = False
        for context in RENDER_CONTEXTS + ("mtlx",):
            output = self.material.GetSurfaceOutput(context)
            if not output or not output.GetAttr().HasAuthoredConnections():
                continue
            label = f"outputs:{context}:surface" if context else "outputs:surface"
            self._consulted = []
            src = self.resolve(output.GetAttr())
            self._consulted = []
            if src.kind != "output":
                self.warn(self.path, f"{label} does not reach a shader; ignored")
                continue
            shader = src.shader
            sid = self.shader_id(shader)
            spath = shader.GetPath().pathString
            effect = self.effect_source(shader)
            if effect is not None:
                _authored, _anchor, resolved = self.asset(effect, "effect file", shader)
                params = self.glslfx_params(shader)
                base = fallback_network(self.path)
                return replace(base, surface=SURFACE_GLSLFX, surface_prim=spath,
                               render_context=context, glslfx_source=resolved,
                               glslfx_params=params, warnings=tuple(self.warnings))
            if sid == PREVIEW_ID:
                inputs, mode = self.read_preview(shader)
                return MaterialNetwork(path=self.path, surface=SURFACE_PREVIEW,
                                       surface_prim=spath, render_context=context,
                                       inputs=inputs, opacity_mode=mode,
                                       warnings=tuple(self.warnings))
            if sid in mtlx.PBR_IDS:
                inputs = self.read_pbr(shader, sid)
                return MaterialNetwork(path=self.path, surface=SURFACE_PREVIEW,
                                       surface_prim=spath, render_context=context,
                                       inputs=inputs, opacity_mode=OPACITY_MODE_DEFAULT,
                                       warnings=tuple(self.warnings))
            if sid.startswith("ND_") or shader.GetAttribute("info:mtlx:sourceAsset"):
                materialx = True
                self.warn(spath, f"MaterialX surface {sid or '(sourceAsset)'} is not one "
                                 "hdfx maps (UsdPreviewSurface, standard_surface, "
                                 "open_pbr_surface)")
                continue
            kind = UsdShade.Shader(shader).GetImplementationSource()
            what = f"unknown surface shader id {sid!r}" if sid else \
                f"unsupported surface shader (implementationSource {kind!r})"
            self.warn(spath, f"{what} behind {label}; ignored")
        refs = mtlx.mtlx_references(self.material.GetPrim())
        if refs:
            got = self.read_mtlx_document(*refs[0])
            if got is not None:
                return got
        out_mtlx = self.material.GetSurfaceOutput("mtlx")
        if materialx or (out_mtlx and out_mtlx.GetAttr().HasAuthoredConnections()):
            self.warn(self.path, MATERIALX_WARNING)
        else:
            others = sorted({o.GetBaseName() for o in self.material.GetSurfaceOutputs()}
                            - {"surface", "hdfx:surface", "glslfx:surface"})
            found = f" (found only {', '.join(others)})" if others else ""
            self.warn(self.path, f"no usable hdfx, glslfx or universal surface{found}; "
                                 "displayColor is used")
        return fallback_network(self.path, tuple(self.warnings))


def _material_of(material) -> UsdShade.Material:
    if isinstance(material, Usd.Prim):
        material = UsdShade.Material(material)
    if not isinstance(material, UsdShade.Material):
        raise TypeError(f"expected a UsdShade.Material, got {type(material).__name__}")
    prim = material.GetPrim()
    if not prim or not prim.IsValid():
        raise ValueError("read_material needs a valid material prim")
    if not prim.IsA(UsdShade.Material):
        raise ValueError(f"{prim.GetPath()} is a {prim.GetTypeName() or 'typeless'} prim, "
                         "not a Material")
    return material


def read_material(material: UsdShade.Material,
                  time: Usd.TimeCode | float = Usd.TimeCode.Default()) -> MaterialNetwork:
    """Resolve ``material`` (a ``UsdShade.Material`` or its prim) at ``time``.

    Never raises for bad content (see the module docstring for every fallback); raises
    ``TypeError``/``ValueError`` for a non-material argument.
    """
    return _Reader(_material_of(material), _as_time(time)).read()


def read_mtlx_material(path: str, authored: str, resolved: str,
                       name: str) -> MaterialNetwork:
    """A material that exists only in a referenced ``.mtlx`` document (its USD prim did not
    compose): document material ``name`` mapped like any MaterialX surface, at ``path``."""
    reader = _Reader.__new__(_Reader)
    reader.warnings, reader.input_attrs, reader.file_attrs = [], {}, {}
    reader._consulted, reader._textures = [], {}
    reader.path = path
    got = reader.read_mtlx_document(authored, resolved, f"/MaterialX/Materials/{name}")
    return got if got is not None else fallback_network(path, tuple(reader.warnings))


def time_varying_inputs(material: UsdShade.Material) -> set[str]:
    """Inputs whose value might change over time, through connections.

    Holds preview-surface input names (``"roughness"``, ``"opacityMode"``; glslfx parameter
    names for a glslfx surface) for which any consulted attribute (the input, interface inputs,
    texture/reader/transform parameters behind it) ``ValueMightBeTimeVarying``, and the prim
    path of each texture whose ``file`` might vary (``"/Mat/Tex"``: the texture must reload).
    """
    reader = _Reader(_material_of(material), Usd.TimeCode.Default())
    reader.read()
    varying = {name for name, attrs in reader.input_attrs.items()
               if any(a.ValueMightBeTimeVarying() for a in attrs)}
    varying |= {path for path, attrs in reader.file_attrs.items()
                if any(a.ValueMightBeTimeVarying() for a in attrs)}
    return varying


def bound_material(prim: Usd.Prim, purpose: str = "preview") -> str | None:
    """Path of the material bound to ``prim`` for ``purpose`` (``"preview"``, ``"full"`` or
    ``""`` for all-purpose), or ``None``.

    ``ComputeBoundMaterial`` resolves inherited, collection-based and
    ``strongerThanDescendants`` bindings and, for a specific purpose, falls back to the
    all-purpose binding (verified in the tests for usd-core 26.11).
    """
    if not prim or not prim.IsValid():
        raise ValueError("bound_material needs a valid prim")
    mat, _rel = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial(materialPurpose=purpose)
    if not mat or not mat.GetPrim().IsValid():
        return None
    return mat.GetPath().pathString


def subset_materials(mesh_prim: Usd.Prim, purpose: str = "preview",
                     time: Usd.TimeCode | float = Usd.TimeCode.Default(),
                     warnings: list[str] | None = None,
                     ) -> list[tuple[str, np.ndarray, str | None]]:
    """Per-face materials of a mesh from its ``materialBind`` GeomSubsets.

    Returns ``(subset_path, face_indices (int32), material_path or None)`` per face subset, in
    the order USD lists them. A subset without its own binding reports the material inherited
    from the mesh (what ``ComputeBoundMaterial`` gives). Fallbacks (warnings appended to
    ``warnings`` when given): non-face subsets are skipped; indices outside the mesh's faces are
    dropped; a face claimed by several subsets stays with the first.
    """
    if not mesh_prim or not mesh_prim.IsValid():
        raise ValueError("subset_materials needs a valid prim")
    t = _as_time(time)
    notes: list[str] = warnings if warnings is not None else []
    counts = UsdGeom.Mesh(mesh_prim).GetFaceVertexCountsAttr().Get(t) \
        if mesh_prim.IsA(UsdGeom.Mesh) else None
    nfaces = len(counts) if counts is not None else None
    claimed = np.zeros(nfaces or 0, dtype=bool)
    result = []
    for subset in UsdShade.MaterialBindingAPI(mesh_prim).GetMaterialBindSubsets():
        spath = subset.GetPath().pathString
        element = subset.GetElementTypeAttr().Get()
        if element != UsdGeom.Tokens.face:
            notes.append(f"{spath}: materialBind subset of element type {element!r}; skipped")
            continue
        raw = subset.GetIndicesAttr().Get(t)
        indices = np.asarray(raw if raw is not None else [], dtype=np.int64).reshape(-1)
        if nfaces is not None:
            bad = (indices < 0) | (indices >= nfaces)
            if bad.any():
                notes.append(f"{spath}: {int(bad.sum())} face indices outside 0..{nfaces - 1}; "
                             "dropped")
                indices = indices[~bad]
            taken = claimed[indices]
            if taken.any():
                notes.append(f"{spath}: {int(taken.sum())} faces already in an earlier "
                             "materialBind subset; they keep the earlier material")
                indices = indices[~taken]
            claimed[indices] = True
        result.append((spath, indices.astype(np.int32), bound_material(subset.GetPrim(), purpose)))
    return result
