"""Material + scene lights -> one immutable shader key, and the material's constant block.

``surface_features(network)`` classifies a resolved ``MaterialNetwork`` once: which inputs are
textured or read from primvars (and from which texture slot - 2D or UDIM array - or primvar
stream, and which channel), which
features are live (a constant that disables a feature compiles it out: clearcoat 0, emissive
black, normal (0,0,1), opacity 1), and the opacity class (HdSt's rule: threshold > 0 ->
masked; opacity < 1 or connected -> translucent; else opaque). ``effect_key`` adds the scene's
light configuration and the pass, and filters what cannot change the code (three.js
``getProgramCacheKey``, Filament ``filterVariant``). Constant values never enter the key:
they go into ``material_block``, so a value change never recompiles, and texture files never
enter it either, so a texture swap never recompiles.

``primvar_needs(networks)`` decides what a mesh's vertex data carries for the materials drawn
on it (the main st set and up to ``MAX_PRIMVAR_STREAMS`` generic streams); the same streams,
passed back as ``layout``, tell ``surface_features`` which stream each reader reads. External
effect files declare their parameters in ``// @param`` comment lines
(``parse_effect_parameters``; ``effect_parameters(path)`` is the listing API).

Pure Python + numpy: no GL, no USD.
"""
from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass, replace

import numpy as np
from hdfx.materials.network import (
    PREVIEW_SURFACE_DEFAULTS,
    READER_WIDTHS,
    SURFACE_FALLBACK,
    SURFACE_GLSLFX,
    SURFACE_PREVIEW,
    InputValue,
    MaterialNetwork,
    PrimvarNeeds,
    PrimvarStream,
    StSource,
    TextureNode,
    fallback_network,
)

from hdfx.materials import layout as _layout
from hdfx.materials.layout import (MATERIAL_FLOATS, MAX_TEXTURES, SRC_COLOR,  # noqa: F401
                                   SRC_CONST, SRC_OPACITY, SRC_PRIMVAR, SRC_TEX, TEX_2D,
                                   TEX_UDIM, TEXTURE_SLOT_FLOATS)

MAX_PRIMVAR_STREAMS = 4       # generic primvar vertex streams (vec4 attributes a_pv0..a_pv3)
CHANNELS = {"r": 0, "g": 1, "b": 2, "a": 3, "rgb": 4, "": 4}
WRAP = {"black": 0, "clamp": 1, "repeat": 2, "mirror": 3}
# TEX_2D, TEX_UDIM (materials/layout.py): TEX<k>_KIND, the sampler type of texture slot k.
# Texture-capable inputs and the define prefix the GLSL uses for each.
TEXTURABLE = {
    "diffuseColor": "DIFFUSE", "opacity": "OPACITY", "roughness": "ROUGHNESS",
    "metallic": "METALLIC", "specularColor": "SPECULAR", "clearcoat": "CLEARCOAT",
    "clearcoatRoughness": "CLEARCOAT_ROUGHNESS", "ior": "IOR", "emissiveColor": "EMISSIVE",
    "normal": "NORMAL", "occlusion": "OCCLUSION",
}
# Inputs hdfx evaluates as constants only (a connection uses the constant or fallback).
CONSTANT_ONLY = ("opacityThreshold", "useSpecularWorkflow", "displacement")
# MATERIAL_FLOATS, TEXTURE_SLOT_FLOATS: the std430 Material block and one TextureSlot in
# 32-bit words (materials/layout.py, emitted to shaders/material_block.glsl).
_M, _T = _layout.MATERIAL, _layout.TEXTURE_SLOT
_M_DIFFUSE, _M_EMISSIVE, _M_SPECULAR = (_M.at("diffuse_opacity"), _M.at("emissive_occlusion"),
                                        _M.at("specular_workflow"))
_M_PARAMS0, _M_PARAMS1, _M_NORMAL = _M.at("params0"), _M.at("params1"), _M.at("normal")
_M_TEX, _M_TEX_STRIDE = _M.at("tex"), _M.stride("tex")
_T_SCALE, _T_BIAS, _T_FALLBACK = _T.at("scale"), _T.at("bias"), _T.at("fallback")
_T_XF0, _T_XF1, _T_MODE, _T_UDIM = _T.at("xf0"), _T.at("xf1"), _T.at("mode"), _T.at("udim")


@dataclass(frozen=True)
class LightConfig:
    """The part of the scene that shapes every surface program: which light types and
    features it uses, never how many lights (the counts and the lights' order live in the
    light block's group table, delegate/passes/lighting.py light_groups)."""

    distant: int = 0              # counts: data, not in the key
    sphere: int = 0
    dome: bool = False
    rect: int = 0
    dome_texture: bool = False    # the dome lights with its prefiltered map (unit 1) + SH9
    # RenderSettings.dfg "analytic": the dome's split-sum (A, B) from Karis's fit
    # (materials/dfg.py analytic) instead of the table at unit 3.
    dfg_analytic: bool = False
    # RenderSettings.area_lights "point": sphere lights as points of the same power.
    area_as_point: bool = False
    # RenderSettings.area_specular "point": area lights' specular from the representative
    # point (Karis 2013) instead of linearly transformed cosines (materials/ltc.py, unit 20);
    # sphere lights take the LTC only with "ltc" (sphere_specular_ltc), not with "auto".
    area_specular_point: bool = False
    sphere_specular_ltc: bool = False
    # RenderSettings.specular_aa "on": every GGX lobe widened by the screen-space variation
    # of the shading normal (material_inputs.glsl SPECULAR_AA, emitted by effect_defines
    # rather than defines(): it is a material input; README "Accuracy and cost").
    specular_aa: bool = False
    ies: bool = False             # some sphere or area light has an IES profile (u_ies, 0)
    rect_texture: bool = False    # some rect light has texture:file (u_rect_tex, unit 2)
    area_shaping: bool = False    # some rect/disk/cylinder light has a ShapingAPI cone/focus
    # The light groups present, in shading order: one loop each (lighting.py light_groups:
    # light type, shadow map kind, filter, distance limit), e.g. "sphere.spot.pcss".
    groups: tuple[str, ...] = ()
    # Some distant light has cascades (passes/shadow_maps.py "Cascades"): the shadow block
    # grows to 72 records; the counts are per light in the group table.
    shadow_cascades: bool = False
    # Some sphere light past the 16 with link bits has a map: records 72.. (the shadow block
    # grows to 120 records only then).
    shadow_many_records: bool = False
    # The dome's own occlusion from the screen-space pass (RenderSettings.dome_occlusion
    # "ssao", passes/ao_pass.py): its visibility texture at unit 14 darkens the dome.
    dome_occlusion: bool = False
    # The dome's own occlusion from this many shadow maps (RenderSettings.dome_occlusion
    # "shadowmaps", passes/dome_shadows.py: records 32 + k); 0: none.
    dome_shadowmaps: int = 0
    # The dome's own occlusion from the traced grid (RenderSettings.dome_occlusion "volume",
    # passes/dome_volume.py: units 21-24).
    dome_volume: bool = False
    # RenderSettings.dome_specular_occlusion "cosine": the grid's specular visibility read
    # through the clamped cosine around r for every lobe (the model before the glossy one).
    dome_volume_cosine: bool = False

    def defines(self) -> tuple[tuple[str, object], ...]:
        from hdfx.passes.lighting import group_loops

        d = []
        if self.groups:
            d.append(("LIGHT_LOOPS", group_loops(self.groups)))
        if self.dome:
            d.append(("HAS_DOME_LIGHT", True))
            if self.dome_texture:
                d.append(("HAS_DOME_TEXTURE", True))
            if self.dome_occlusion:
                d.append(("HAS_DOME_OCCLUSION", True))
            if self.dome_shadowmaps:
                d.append(("HAS_DOME_SHADOWMAPS", True))
                d.append(("DOME_SHADOW_DIRECTIONS", self.dome_shadowmaps))
            if self.dome_volume:
                d.append(("HAS_DOME_VOLUME", True))
                if self.dome_volume_cosine:
                    d.append(("DOME_VOLUME_COSINE_SPECULAR", True))
            if self.dfg_analytic:
                d.append(("DFG_ANALYTIC", True))
        if self.area_as_point and any(g.startswith("sphere") for g in self.groups):
            d.append(("AREA_LIGHTS_AS_POINTS", True))
        ltc_spheres = self.sphere_specular_ltc and not self.area_specular_point and any(
            g.startswith("sphere") for g in self.groups)
        if ltc_spheres or (not self.area_specular_point and any(
                g.startswith(("rect", "disk", "cylinder")) for g in self.groups)):
            d.append(("AREA_SPECULAR_LTC", True))
        if ltc_spheres:
            d.append(("SPHERE_SPECULAR_LTC", True))
        if self.ies:
            d.append(("HAS_IES", True))
        if self.rect_texture:
            d.append(("HAS_RECT_TEXTURE", True))
        if self.area_shaping:
            d.append(("HAS_AREA_SHAPING", True))
        if self.shadow_cascades:
            d.append(("SHADOW_CASCADES", True))
        if self.shadow_many_records:
            d.append(("SHADOW_MANY_RECORDS", True))
        return tuple(d)


@dataclass(frozen=True)
class EffectParameter:
    """One parameter an external effect file declares (``// @param`` lines, see
    ``parse_effect_parameters``): what the viewer builds its GUI from."""

    name: str
    type: str                                   # EFFECT_TYPES key
    default: tuple[float, ...]                  # texture: its fallback rgba
    range: tuple[float, float] | None = None
    doc: str = ""

    @property
    def is_texture(self) -> bool:
        return self.type == "texture"

    @property
    def width(self) -> int:
        return EFFECT_TYPES[self.type]


@dataclass(frozen=True)
class SurfaceFeatures:
    """What defines a material's code (never its values)."""

    sources: tuple[tuple[str, int, int, int], ...]   # (input, SRC_*, slot/stream, channel)
    clearcoat: bool
    emissive: bool
    normal_map: bool
    occlusion: bool
    opacity: str                                    # "opaque" | "masked" | "translucent"
    textures: tuple[TextureNode, ...]               # slot order
    external: tuple[str, str] | None = None         # external effect file: (path, sha1)
    params: tuple[str, ...] = ()                    # external effect parameter names, by index
    tex_st: tuple[int, ...] = ()                    # per slot: st stream, -1 the main st
    texture_params: tuple[str, ...] = ()            # external effect: sampler name per slot
    declared: tuple[EffectParameter, ...] = ()      # external effect: its declarations

    def _texture_defines(self, slots) -> list[tuple[str, object]]:
        d: list[tuple[str, object]] = []
        for k in sorted(slots):
            d.append((f"TEX{k}_KIND", TEX_UDIM if self.textures[k].is_udim else TEX_2D))
            st = self.tex_st[k] if k < len(self.tex_st) else -1
            if st >= 0:
                d.append((f"TEX{k}_ST", st))
        return d

    def defines(self, inputs: set[str] | None = None) -> list[tuple[str, object]]:
        """The key's material defines; ``inputs`` limits the sources to those inputs (the
        unlit mode) and drops the feature flags."""
        d: list[tuple[str, object]] = []
        if self.external is not None:
            if inputs is not None:
                return d
            d += [(f"PARAM_{name}", i) for i, name in enumerate(self.params)]
            d += [(f"TEXTURE_{name}", k) for k, name in enumerate(self.texture_params)]
            return d + self._texture_defines(range(len(self.textures)))
        slots, streams = set(), set()
        for name, src, slot, ch in self.sources:
            if inputs is not None and name not in inputs:
                continue
            prefix = TEXTURABLE[name]
            d.append((f"{prefix}_SRC", src))
            if src == SRC_TEX:
                d += [(f"{prefix}_TEX", slot), (f"{prefix}_CH", ch)]
                slots.add(slot)
            elif src == SRC_PRIMVAR:
                d += [(f"{prefix}_PV", slot), (f"{prefix}_CH", ch)]
                streams.add(slot)
        d += self._texture_defines(slots)
        streams |= {self.tex_st[k] for k in slots if k < len(self.tex_st) and self.tex_st[k] >= 0}
        d += [(f"PV{k}", True) for k in sorted(streams)]
        if inputs is not None:
            return d
        if self.clearcoat:
            d.append(("HAS_CLEARCOAT", True))
        if self.emissive:
            d.append(("HAS_EMISSIVE", True))
        if self.normal_map:
            d.append(("HAS_NORMAL_MAP", True))
        if self.occlusion:
            d.append(("HAS_OCCLUSION", True))
        if self.opacity == "masked":
            d.append(("OPACITY_MASKED", True))
        elif self.opacity == "translucent":
            d.append(("OPACITY_TRANSLUCENT", True))
        return d


def _const(inp: InputValue, name: str = "") -> tuple[float, ...]:
    """A constant's value; for a connected input its fallback value (primvar readers) or
    the spec default (textures carry none), so the block always has a number."""
    default = PREVIEW_SURFACE_DEFAULTS.get(name, (0.0,))
    vals = tuple(float(x) for x in inp.value if isinstance(x, (int, float)))
    return vals if len(vals) == len(default) or not name else default


# ------------------------------------------------------------------ primvar streams
_WIDTH_TYPES = {1: "float", 2: "float2", 3: "float3", 4: "float4"}


def _pad4(values) -> tuple[float, float, float, float]:
    v = tuple(float(x) for x in values)[:4]
    return v + (0.0,) * (4 - len(v))


def input_stream(inp: InputValue) -> PrimvarStream:
    """The vertex stream a primvar-reader input reads: the primvar at the reader's type, with
    the reader's fallback (what a mesh without the primvar carries)."""
    kind = inp.primvar_type if inp.primvar_type in READER_WIDTHS else \
        _WIDTH_TYPES.get(len(inp.value), "float4")
    return PrimvarStream(inp.primvar, kind, _pad4(inp.primvar_fallback or inp.value))


def main_st(network: MaterialNetwork) -> StSource | None:
    """The texture coordinate set the mesh's ``st`` attribute carries for a material: the
    normal map's (so tangents are built from it), else the first texture's that reads a
    primvar; ``None`` without textures."""
    normal = network.input("normal") if network.surface == SURFACE_PREVIEW else None
    if normal is not None and normal.kind == "texture" and normal.texture.st.primvar:
        return normal.texture.st
    for tex in network.textures():
        if tex.st.primvar:
            return tex.st
    return None


def material_streams(network: MaterialNetwork, main: str | None = None
                     ) -> tuple[PrimvarStream, ...]:
    """Generic streams a material reads, in a deterministic order: the primvar readers on its
    inputs (TEXTURABLE order), then the st sets of textures other than the ``main`` set
    (default: the material's own, ``main_st``). Uncapped."""
    if network.surface != SURFACE_PREVIEW:
        return ()
    if main is None:
        st = main_st(network)
        main = st.primvar if st is not None else "st"
    out: list[PrimvarStream] = []
    for name in TEXTURABLE:
        inp = network.input(name)
        if inp.kind == "primvar" and inp.primvar:
            s = input_stream(inp)
            if s not in out:
                out.append(s)
    for name in TEXTURABLE:
        inp = network.input(name)
        tex = inp.texture if inp.kind == "texture" else None
        if tex is not None and tex.st.primvar and tex.st.primvar != main:
            s = PrimvarStream(tex.st.primvar, "float2", _pad4(tex.st.fallback))
            if s not in out:
                out.append(s)
    return tuple(out)


def primvar_needs(networks: list[MaterialNetwork], warn=None, where: str = ""
                  ) -> PrimvarNeeds:
    """What a mesh drawn with ``networks`` (its own material, then its GeomSubsets') must
    carry: the first material's main st set, and the union of their streams, at most
    ``MAX_PRIMVAR_STREAMS`` (later ones warned: their inputs use the reader's fallback)."""
    st = next((s for s in map(main_st, networks) if s is not None), None)
    main = st.primvar if st is not None else "st"
    streams: list[PrimvarStream] = []
    for net in networks:
        for s in material_streams(net, main):
            if s in streams:
                continue
            if len(streams) == MAX_PRIMVAR_STREAMS:
                if warn:
                    warn(f"{where or net.path}: more than {MAX_PRIMVAR_STREAMS} primvar streams; "
                         f"{net.path} reading {s.name!r} uses the reader's fallback")
                continue
            streams.append(s)
    feeding = {input_stream(n.input("opacity")) for n in networks
               if n.surface == SURFACE_PREVIEW and n.input("opacity").kind == "primvar"}
    return PrimvarNeeds(st=main, st_fallback=tuple(st.fallback) if st is not None else (0.0, 0.0),
                        streams=tuple(streams),
                        opacity_streams=tuple(i for i, s in enumerate(streams) if s in feeding))


def surface_features(network: MaterialNetwork, display_translucent: bool = False,
                     warn=None, layout: tuple[PrimvarStream, ...] | None = None
                     ) -> SurfaceFeatures:
    """Classify ``network``. A fallback network reads displayColor/displayOpacity; its
    opacity class then comes from the mesh (``display_translucent``), as does that of an
    opacity read from a primvar. ``layout`` is the mesh's stream layout (``PrimvarNeeds
    .streams``; default: the material's own): a reader whose stream the mesh does not carry
    uses its fallback constant."""
    if network.surface == SURFACE_GLSLFX:
        return _external_features(network, warn)
    if network.surface == SURFACE_FALLBACK:
        return SurfaceFeatures(
            sources=(("diffuseColor", SRC_COLOR, -1, 4), ("opacity", SRC_OPACITY, -1, 0)),
            clearcoat=False, emissive=False, normal_map=False, occlusion=False,
            opacity="translucent" if display_translucent else "opaque", textures=())
    if layout is None:
        layout = material_streams(network)[:MAX_PRIMVAR_STREAMS]
    slots: dict[TextureNode, int] = {}
    sources = []
    for name in TEXTURABLE:
        inp = network.input(name)
        if inp.kind == "texture" and inp.texture is not None:
            if inp.texture not in slots:
                if len(slots) >= MAX_TEXTURES:
                    if warn:
                        warn(f"{network.path}: more than {MAX_TEXTURES} textures; {name} uses "
                             f"its fallback value")
                    continue
                slots[inp.texture] = len(slots)
            ch = CHANNELS.get(inp.channel, 4)
            sources.append((name, SRC_TEX, slots[inp.texture], ch))
        elif inp.kind == "primvar" and inp.primvar:
            stream = input_stream(inp)
            if stream in layout:
                wide = len(PREVIEW_SURFACE_DEFAULTS[name]) == 3
                ch = (0 if inp.channel == "r" else 4) if wide else 0
                sources.append((name, SRC_PRIMVAR, layout.index(stream), ch))
    for name in CONSTANT_ONLY:
        if name in PREVIEW_SURFACE_DEFAULTS and not network.input(name).is_constant and warn:
            warn(f"{network.path}: {name} is connected; hdfx evaluates it as a constant, "
                 f"its fallback/default {_const(network.input(name), name)} is used")
    tex_st = []
    for tex in slots:
        k = -1
        for i, s in enumerate(layout):
            if s.type == "float2" and s.name == tex.st.primvar and tex.st.primvar:
                k = i if s.fallback[:2] == tuple(tex.st.fallback) or k < 0 else k
        tex_st.append(k)
    live = {n for n, *_ in sources}

    def const_is(name, test) -> bool:
        return name not in live and test(_const(network.input(name), name))

    clearcoat = not const_is("clearcoat", lambda v: v[0] <= 0.0)
    emissive = not const_is("emissiveColor", lambda v: max(v) <= 0.0)
    normal_map = "normal" in live
    occlusion = "occlusion" in live or not const_is("occlusion", lambda v: v[0] >= 1.0)
    threshold = _const(network.input("opacityThreshold"), "opacityThreshold")[0]
    if threshold > 0.0:
        opacity = "masked"
    elif "opacity" in live or _const(network.input("opacity"), "opacity")[0] < 1.0:
        src = {n: s for n, s, *_ in sources}.get("opacity")
        mesh_decides = src in (SRC_OPACITY, SRC_PRIMVAR)
        opacity = "translucent" if not mesh_decides or display_translucent else "opaque"
    else:
        opacity = "opaque"
    return SurfaceFeatures(sources=tuple(sources), clearcoat=clearcoat, emissive=emissive,
                           normal_map=normal_map, occlusion=occlusion, opacity=opacity,
                           textures=tuple(slots), tex_st=tuple(tex_st))


OPACITY_ORDER = ("opaque", "masked", "translucent")


def union_features(features: list[SurfaceFeatures]) -> SurfaceFeatures:
    """The feature set that serves every sample of an animated material over a frame range:
    a feature is compiled in if any sample needs it (clearcoat animated from 0 to 0.5 is
    compiled in from the first frame). Connections do not animate, so sources and textures
    are those of the first sample."""
    base = features[0]
    return replace(base,
                   clearcoat=any(f.clearcoat for f in features),
                   emissive=any(f.emissive for f in features),
                   normal_map=any(f.normal_map for f in features),
                   occlusion=any(f.occlusion for f in features),
                   opacity=max((f.opacity for f in features), key=OPACITY_ORDER.index))


# ------------------------------------------------------------------ external effects
MAX_EFFECT_PARAMS = _layout.MAX_EFFECT_PARAMS    # materials/layout.py (EffectParams)
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
#: Parameter types an effect file may declare, and their widths (texture: a sampler).
EFFECT_TYPES = {"float": 1, "float2": 2, "float3": 3, "float4": 4, "color3f": 3,
                "color4f": 4, "int": 1, "bool": 1, "texture": 0}
_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_PARAM_RE = re.compile(r"^\s*//\s*@param\b(.*)$")
_DECL_RE = re.compile(
    rf"^\s+(?P<type>\w+)\s+(?P<name>[A-Za-z_]\w*)"
    rf"(?:\s*=\s*(?P<default>\(\s*{_NUM}(?:\s*,\s*{_NUM})*\s*\)|{_NUM}))?"
    rf"(?:\s+range\s*\(\s*(?P<lo>{_NUM})\s*,\s*(?P<hi>{_NUM})\s*\))?"
    rf"\s*(?::\s*(?P<doc>.*))?$")


class EffectDeclarationError(ValueError):
    """A malformed ``// @param`` line; the message names the file and line."""


def parse_effect_parameters(text: str, source: str = "<effect>"
                            ) -> tuple[EffectParameter, ...]:
    """The parameters an effect file declares, one comment line each::

        // @param color3f warmColor = (0.95, 0.6, 0.2) range(0, 1): tone of the lit side
        // @param float bands = 4 range(1, 16)
        // @param texture pattern = (1, 1, 1, 1): multiplied into both tones

    ``type`` is one of ``EFFECT_TYPES``; the default is optional (zeros; a texture's is its
    fallback, default (0, 0, 0, 1)) and a scalar default of a vector is broadcast. The
    lines are comments, so the file stays plain GLSL."""
    out: list[EffectParameter] = []
    for no, line in enumerate(text.splitlines(), start=1):
        m = _PARAM_RE.match(line)
        if not m:
            continue
        d = _DECL_RE.match(m.group(1))
        where = f"{source}:{no}"
        if not d:
            raise EffectDeclarationError(f"{where}: cannot parse {line.strip()!r} (expected "
                                         "'// @param TYPE NAME [= DEFAULT] [range(LO, HI)]"
                                         " [: DOC]')")
        kind, name = d.group("type"), d.group("name")
        if kind not in EFFECT_TYPES:
            raise EffectDeclarationError(f"{where}: unknown parameter type {kind!r} (one of "
                                         f"{', '.join(EFFECT_TYPES)})")
        if any(p.name == name for p in out):
            raise EffectDeclarationError(f"{where}: parameter {name!r} declared twice")
        width = EFFECT_TYPES[kind] or 4
        raw = d.group("default")
        if raw is None:
            default = (0.0, 0.0, 0.0, 1.0) if kind == "texture" else (0.0,) * width
        else:
            default = tuple(float(x) for x in re.findall(_NUM, raw))
            if len(default) == 1:
                default = default * width
            if kind == "texture" and len(default) == 3:
                default = default + (1.0,)
            if len(default) != width:
                raise EffectDeclarationError(f"{where}: default of {kind} {name!r} has "
                                             f"{len(default)} components, expected {width}")
        rng = None
        if d.group("lo") is not None:
            rng = (float(d.group("lo")), float(d.group("hi")))
        out.append(EffectParameter(name, kind, default, rng, (d.group("doc") or "").strip()))
    return tuple(out)


_DECLARED: dict[str, tuple[EffectParameter, ...]] = {}


def _declarations(data: bytes, digest: str, source: str) -> tuple[EffectParameter, ...]:
    cached = _DECLARED.get(digest)
    if cached is None:
        cached = parse_effect_parameters(data.decode("utf-8", "replace"), source)
        _DECLARED[digest] = cached
    return cached


def effect_parameters(path: str) -> tuple[EffectParameter, ...]:
    """The parameter-listing API: every parameter the effect file at ``path`` declares, with
    type, default, range and doc, in declaration order (the viewer builds its GUI from it).
    Raises ``OSError`` for an unreadable file, ``EffectDeclarationError`` for a bad line."""
    from hdfx.errors import AssetFileError
    from hdfx.safe_io import read_regular_file

    try:
        data = read_regular_file(path, "effect file")
    except AssetFileError as exc:
        raise OSError(str(exc)) from None
    return _declarations(data, hashlib.sha1(data).hexdigest(), path)


def _fit_param(value: InputValue, param: EffectParameter) -> tuple[float, ...] | None:
    """An authored effect input fitted to its declared type (None: unusable)."""
    if value.kind != "constant" or not value.value or \
            not all(isinstance(x, (int, float)) for x in value.value):
        return None
    v = tuple(float(x) for x in value.value)
    if len(v) == param.width:
        return v
    if len(v) == 1:
        return v * param.width
    return None


def _external_features(network: MaterialNetwork, warn) -> SurfaceFeatures:
    """An external effect file: its content hash is part of the key (an edit recompiles);
    its numeric parameters are named by index (PARAM_<name>) and live in a data block; its
    texture parameters take texture slots (TEXTURE_<name>). A file that declares parameters
    (``// @param``) binds exactly those; one that declares none binds every numeric input
    by name (no textures)."""
    from hdfx.errors import AssetFileError
    from hdfx.safe_io import read_regular_file

    path = network.glslfx_source
    try:
        data = read_regular_file(path, "effect file")     # never blocks on a FIFO
        digest = hashlib.sha1(data).hexdigest()
    except AssetFileError as exc:
        if warn:
            warn(f"{network.path}: {exc}; displayColor is used")
        return surface_features(fallback_network(network.path))
    try:
        declared = _declarations(data, digest, path)
    except EffectDeclarationError as exc:
        if warn:
            warn(f"{network.path}: {exc}; its parameter declarations are ignored")
        declared = ()
    if not declared:
        return _legacy_external(network, path, digest, warn)
    values = dict(network.glslfx_params)
    names: list[str] = []
    nodes: list[TextureNode] = []
    tex_names: list[str] = []
    for p in declared:
        value = values.pop(p.name, None)
        if p.is_texture:
            node = value.texture if value is not None and value.kind == "texture" else None
            if value is not None and node is None and warn:
                warn(f"{network.path}: effect texture {p.name!r} is given a non-asset value; "
                     f"its fallback {p.default} is used")
            if node is None:
                node = TextureNode(prim_path=f"{network.surface_prim}.inputs:{p.name}",
                                   asset_path="", anchor=None, fallback=p.default)
            elif value.channel == "":        # a plain asset input: the declared fallback
                node = replace(node, fallback=p.default)
            if len(nodes) == MAX_TEXTURES:
                if warn:
                    warn(f"{network.path}: more than {MAX_TEXTURES} effect textures; "
                         f"{p.name!r} is not bound")
                continue
            nodes.append(node)
            tex_names.append(p.name)
            continue
        if len(names) == MAX_EFFECT_PARAMS - 1:
            if warn:
                warn(f"{network.path}: more than {MAX_EFFECT_PARAMS - 1} effect parameters; "
                     f"{p.name!r} and later ones are ignored")
            break
        names.append(p.name)
        if value is not None and _fit_param(value, p) is None and warn:
            warn(f"{network.path}: effect parameter {p.name!r} ({p.type}) gets "
                 f"{value.value!r}; its default {p.default} is used")
    for name in sorted(values):
        if warn:
            warn(f"{network.path}: input {name!r} is not a parameter {path} declares; ignored")
    return SurfaceFeatures(sources=(), clearcoat=False, emissive=False, normal_map=False,
                           occlusion=False, opacity="opaque", textures=tuple(nodes),
                           external=(path, digest), params=tuple(names),
                           tex_st=(-1,) * len(nodes), texture_params=tuple(tex_names),
                           declared=declared)


def _legacy_external(network: MaterialNetwork, path: str, digest: str,
                     warn) -> SurfaceFeatures:
    """An effect file without declarations: every numeric input by name, no textures."""
    names = []
    for name, value in network.glslfx_params:
        numeric = value.kind == "constant" and all(isinstance(x, (int, float))
                                                   for x in value.value)
        if not numeric or not _IDENT.match(name):
            if warn:
                warn(f"{network.path}: effect parameter {name!r} is not a number or vector "
                     f"(the effect declares no texture parameters); ignored")
            continue
        if len(names) == MAX_EFFECT_PARAMS - 1:      # the last slot stays zero (default)
            if warn:
                warn(f"{network.path}: more than {MAX_EFFECT_PARAMS - 1} effect parameters; "
                     f"{name!r} and later ones are ignored")
            break
        names.append(name)
    return SurfaceFeatures(sources=(), clearcoat=False, emissive=False, normal_map=False,
                           occlusion=False, opacity="opaque", textures=(),
                           external=(path, digest), params=tuple(names))


def effect_params_block(network: MaterialNetwork, features: SurfaceFeatures) -> np.ndarray:
    """(MAX_EFFECT_PARAMS, 4) float32: an external effect's parameters by index (a declared
    parameter without a usable authored value takes its declared default)."""
    block = np.zeros((MAX_EFFECT_PARAMS, 4), np.float32)
    values = dict(network.glslfx_params)
    declared = {p.name: p for p in features.declared}
    for i, name in enumerate(features.params):
        p = declared.get(name)
        if p is not None:
            v = _fit_param(values[name], p) if name in values else None
            v = p.default if v is None else v
        else:
            v = [float(x) for x in values[name].value]
        block[i, :len(v[:4])] = v[:4]
    return block


def effect_defines(features: SurfaceFeatures, lights: LightConfig, aovs: tuple[str, ...],
                   translucent_pass: bool, unlit: bool = False,
                   msaa: bool = False) -> tuple[tuple[str, object], ...]:
    """Every define of a surface program, filtered: nothing that cannot change the code.
    ``unlit`` (the ``--shading unlit`` mode) shows the surface colour without lights, so the
    light configuration and the lighting features drop out of the key."""
    names = ["color"] + [a for a in ("depth", "normal", "primId") if a in aovs]
    if unlit:
        d = features.defines(inputs={"diffuseColor", "opacity"})
        if features.opacity == "masked":
            d.append(("OPACITY_MASKED", True))
        elif features.opacity == "translucent":
            d.append(("OPACITY_TRANSLUCENT", True))
        d.append(("SHADING_UNLIT", True))
        if msaa and features.opacity == "masked":
            d.append(("ALPHA_TO_COVERAGE", True))
        d += [(f"AOV_{n.upper()}", i) for i, n in enumerate(names[1:], start=1)]
        if translucent_pass:
            d.append(("TRANSLUCENT_PASS", True))
        return tuple(sorted(d))
    d = features.defines() + list(lights.defines())
    if lights.specular_aa:
        # A material-input define (material_inputs.glsl), not a light one: the G-buffer
        # program keeps it (passes/deferred.py drops lights.defines() only).
        d.append(("SPECULAR_AA", True))
    if msaa and features.opacity == "masked":
        d.append(("ALPHA_TO_COVERAGE", True))
    if not lights.dome:
        # Occlusion only darkens indirect (dome) light in hdfx: without a dome it is inert.
        d = [x for x in d if x[0] != "HAS_OCCLUSION"]
    d += [(f"AOV_{n.upper()}", i) for i, n in enumerate(names[1:], start=1)]
    if translucent_pass:
        d.append(("TRANSLUCENT_PASS", True))
    return tuple(sorted(d))


def _wrap_mode(mode: str, metadata: str | None) -> int:
    if mode == "useMetadata":
        mode = metadata or "black"   # the spec: the file's own mode, else black
    return WRAP.get(mode, 0)


def _xf(tex: TextureNode) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """The slot's st transform rows. A constant st (no primvar) is folded in: the rows map
    any interpolated st to that coordinate (transformed)."""
    t = tex.st.transform
    if not tex.st.primvar:
        u, v = t.apply(tex.st.fallback) if t is not None else tex.st.fallback
        return (0.0, 0.0, float(u)), (0.0, 0.0, float(v))
    if t is None:
        return (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)
    c, s = math.cos(math.radians(t.rotation)), math.sin(math.radians(t.rotation))
    sx, sy = t.scale
    return (c * sx, -s * sy, t.translation[0]), (s * sx, c * sy, t.translation[1])


def udim_mask(tiles) -> tuple[int, int, int, int]:
    """The four 32-bit words of a UDIM slot's tile mask: bit (tile - 1001) set for each
    present tile (1001..1100); the shader's layer of a tile is the number of set bits below
    it, so the array layers must be the present tiles in increasing order."""
    words = [0, 0, 0, 0]
    for tile in tiles:
        t = int(tile) - 1001
        if 0 <= t < 100:
            words[t >> 5] |= 1 << (t & 31)
    return tuple(words)


def material_block(network: MaterialNetwork, features: SurfaceFeatures,
                   loaded: dict[TextureNode, tuple] | None = None) -> np.ndarray:
    """The std430 ``Material`` block (materials/layout.py, shaders/material_block.glsl) as
    float32 words, each value at the offset the layout gives it.

    ``loaded[node] = (ok, (wrapS, wrapT) from the file's metadata or None[, udim tiles])``; a
    texture that failed to load uses its fallback, as does st outside a UDIM texture's
    present tiles."""
    if network.surface == SURFACE_FALLBACK:
        network = fallback_network(network.path)
    b = np.zeros(MATERIAL_FLOATS, np.float32)
    get = lambda n: _const(network.input(n), n)  # noqa: E731
    d, e, sp = _M_DIFFUSE, _M_EMISSIVE, _M_SPECULAR
    b[d:d + 3], b[d + 3] = get("diffuseColor"), get("opacity")[0]
    b[e:e + 3], b[e + 3] = get("emissiveColor"), get("occlusion")[0]
    b[sp:sp + 3], b[sp + 3] = get("specularColor"), get("useSpecularWorkflow")[0]
    b[_M_PARAMS0:_M_PARAMS0 + 4] = (get("metallic")[0], get("roughness")[0],
                                    get("clearcoat")[0], get("clearcoatRoughness")[0])
    b[_M_PARAMS1:_M_PARAMS1 + 3] = (get("ior")[0], get("opacityThreshold")[0],
                                    1.0 if network.opacity_mode == "presence" else 0.0)
    b[_M_NORMAL:_M_NORMAL + 3] = get("normal")
    words = b.view(np.int32)
    uwords = b.view(np.uint32)
    for slot, tex in enumerate(features.textures):
        o = _M_TEX + slot * _M_TEX_STRIDE
        b[o + _T_SCALE:o + _T_SCALE + 4] = tex.scale
        b[o + _T_BIAS:o + _T_BIAS + 4] = tex.bias
        b[o + _T_FALLBACK:o + _T_FALLBACK + 4] = tex.fallback
        r0, r1 = _xf(tex)
        b[o + _T_XF0:o + _T_XF0 + 3], b[o + _T_XF1:o + _T_XF1 + 3] = r0, r1
        entry = (loaded or {}).get(tex, (False, None))
        ok, meta = entry[0], entry[1]
        m = o + _T_MODE
        words[m] = _wrap_mode(tex.wrap_s, meta[0] if meta else None)
        words[m + 1] = _wrap_mode(tex.wrap_t, meta[1] if meta else None)
        words[m + 2] = 0 if ok else 1
        if tex.is_udim and len(entry) > 2:
            uwords[o + _T_UDIM:o + _T_UDIM + 4] = udim_mask(entry[2] or ())
    return b
