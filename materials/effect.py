"""Material + scene lights -> one immutable shader key, and the material's constant block.

``surface_features(network)`` classifies a resolved ``MaterialNetwork`` once: which inputs are
textured or read from display primvars (and from which texture slot and channel), which
features are live (a constant that disables a feature compiles it out: clearcoat 0, emissive
black, normal (0,0,1), opacity 1), and the opacity class (HdSt's rule: threshold > 0 ->
masked; opacity < 1 or connected -> translucent; else opaque). ``effect_key`` adds the scene's
light configuration and the pass, and filters what cannot change the code (three.js
``getProgramCacheKey``, Filament ``filterVariant``). Constant values never enter the key:
they go into ``material_block``, so a value change never recompiles, and texture files never
enter it either, so a texture swap never recompiles.

Pure Python + numpy: no GL, no USD.
"""
from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass

import numpy as np

from hdfx.materials.network import (
    SURFACE_FALLBACK,
    SURFACE_GLSLFX,
    InputValue,
    MaterialNetwork,
    TextureNode,
    fallback_network,
    PREVIEW_SURFACE_DEFAULTS,
)

MAX_TEXTURES = 8
SRC_CONST, SRC_TEX, SRC_COLOR, SRC_OPACITY = 0, 1, 2, 3
CHANNELS = {"r": 0, "g": 1, "b": 2, "a": 3, "rgb": 4, "": 4}
WRAP = {"black": 0, "clamp": 1, "repeat": 2, "mirror": 3}
# Texture-capable inputs and the define prefix the GLSL uses for each.
TEXTURABLE = {
    "diffuseColor": "DIFFUSE", "opacity": "OPACITY", "roughness": "ROUGHNESS",
    "metallic": "METALLIC", "specularColor": "SPECULAR", "clearcoat": "CLEARCOAT",
    "clearcoatRoughness": "CLEARCOAT_ROUGHNESS", "ior": "IOR", "emissiveColor": "EMISSIVE",
    "normal": "NORMAL", "occlusion": "OCCLUSION",
}
MATERIAL_FLOATS = 24 + MAX_TEXTURES * 24      # std430 Material block, see material.glsl


@dataclass(frozen=True)
class LightConfig:
    """The part of the scene that shapes every surface program."""

    distant: int = 0
    sphere: int = 0
    dome: bool = False
    shadow_mask: int = 0          # bit i: sphere light i samples its shadow map
    distant_mask: int = 0         # bit i: distant light i samples its shadow map
    rect: int = 0

    def defines(self) -> tuple[tuple[str, object], ...]:
        d = [("NUM_DISTANT_LIGHTS", self.distant), ("NUM_SPHERE_LIGHTS", self.sphere)]
        if self.rect:
            d.append(("NUM_RECT_LIGHTS", self.rect))
        if self.shadow_mask:
            d.append(("SPHERE_SHADOW_MASK", self.shadow_mask))
        if self.distant_mask:
            d.append(("DISTANT_SHADOW_MASK", self.distant_mask))
        if self.dome:
            d.append(("HAS_DOME_LIGHT", True))
        return tuple(d)


@dataclass(frozen=True)
class SurfaceFeatures:
    """What defines a material's code (never its values)."""

    sources: tuple[tuple[str, int, int, int], ...]   # (input, SRC_*, slot, channel), non-const
    clearcoat: bool
    emissive: bool
    normal_map: bool
    occlusion: bool
    opacity: str                                    # "opaque" | "masked" | "translucent"
    textures: tuple[TextureNode, ...]               # slot order
    external: tuple[str, str] | None = None         # external effect file: (path, sha1)
    params: tuple[str, ...] = ()                    # external effect parameter names, by index

    def defines(self) -> list[tuple[str, object]]:
        d: list[tuple[str, object]] = []
        if self.external is not None:
            return [(f"PARAM_{name}", i) for i, name in enumerate(self.params)]
        for name, src, slot, ch in self.sources:
            prefix = TEXTURABLE[name]
            d.append((f"{prefix}_SRC", src))
            if src == SRC_TEX:
                d += [(f"{prefix}_TEX", slot), (f"{prefix}_CH", ch)]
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


def surface_features(network: MaterialNetwork, display_translucent: bool = False,
                     warn=None) -> SurfaceFeatures:
    """Classify ``network``. A fallback network reads displayColor/displayOpacity; its
    opacity class then comes from the mesh (``display_translucent``)."""
    if network.surface == SURFACE_GLSLFX:
        return _external_features(network, warn)
    if network.surface == SURFACE_FALLBACK:
        return SurfaceFeatures(
            sources=(("diffuseColor", SRC_COLOR, -1, 4), ("opacity", SRC_OPACITY, -1, 0)),
            clearcoat=False, emissive=False, normal_map=False, occlusion=False,
            opacity="translucent" if display_translucent else "opaque", textures=())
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
        elif inp.kind == "primvar":
            # The mesh's vertex colour carries whatever primvar the diffuseColor reader names
            # (and its alpha the opacity reader's): see SceneDelegate.material_primvars.
            if name == "diffuseColor" and inp.primvar:
                sources.append((name, SRC_COLOR, -1, 4))
            elif name == "opacity" and inp.primvar:
                sources.append((name, SRC_OPACITY, -1, 0))
            elif warn:
                warn(f"{network.path}: {name} reads primvar {inp.primvar!r}; primvar readers "
                     f"are supported on diffuseColor and opacity only, its fallback is used")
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
        src = dict((n, s) for n, s, *_ in sources).get("opacity")
        opacity = "translucent" if src != SRC_OPACITY or display_translucent else "opaque"
    else:
        opacity = "opaque"
    return SurfaceFeatures(sources=tuple(sources), clearcoat=clearcoat, emissive=emissive,
                           normal_map=normal_map, occlusion=occlusion, opacity=opacity,
                           textures=tuple(slots))


OPACITY_ORDER = ("opaque", "masked", "translucent")


def union_features(features: list[SurfaceFeatures]) -> SurfaceFeatures:
    """The feature set that serves every sample of an animated material over a frame range:
    a feature is compiled in if any sample needs it (clearcoat animated from 0 to 0.5 is
    compiled in from the first frame). Connections do not animate, so sources and textures
    are those of the first sample."""
    base = features[0]
    from dataclasses import replace

    return replace(base,
                   clearcoat=any(f.clearcoat for f in features),
                   emissive=any(f.emissive for f in features),
                   normal_map=any(f.normal_map for f in features),
                   occlusion=any(f.occlusion for f in features),
                   opacity=max((f.opacity for f in features), key=OPACITY_ORDER.index))


MAX_EFFECT_PARAMS = 16
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _external_features(network: MaterialNetwork, warn) -> SurfaceFeatures:
    """An external effect file: its content hash is part of the key (an edit recompiles);
    its numeric parameters are named by index (PARAM_<name>) and live in a data block."""
    path = network.glslfx_source
    try:
        with open(path, "rb") as f:
            digest = hashlib.sha1(f.read()).hexdigest()
    except OSError as exc:
        if warn:
            warn(f"{network.path}: effect file {path!r} cannot be read ({exc.strerror or exc}); "
                 f"displayColor is used")
        return surface_features(fallback_network(network.path))
    names = []
    for name, value in network.glslfx_params:
        numeric = value.kind == "constant" and all(isinstance(x, (int, float))
                                                   for x in value.value)
        if not numeric or not _IDENT.match(name):
            if warn:
                warn(f"{network.path}: effect parameter {name!r} is not a number or vector; "
                     f"ignored")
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
    """(MAX_EFFECT_PARAMS, 4) float32: an external effect's parameters by index."""
    block = np.zeros((MAX_EFFECT_PARAMS, 4), np.float32)
    values = dict(network.glslfx_params)
    for i, name in enumerate(features.params):
        v = [float(x) for x in values[name].value][:4]
        block[i, :len(v)] = v
    return block


def effect_defines(features: SurfaceFeatures, lights: LightConfig, aovs: tuple[str, ...],
                   translucent_pass: bool, unlit: bool = False,
                   msaa: bool = False) -> tuple[tuple[str, object], ...]:
    """Every define of a surface program, filtered: nothing that cannot change the code.
    ``unlit`` (the ``--shading unlit`` mode) shows the surface colour without lights, so the
    light configuration and the lighting features drop out of the key."""
    if unlit:
        keep = {"DIFFUSE", "OPACITY"}
        d = [x for x in features.defines() if x[0].split("_")[0] in keep
             or x[0] in ("OPACITY_MASKED", "OPACITY_TRANSLUCENT")]
        d.append(("SHADING_UNLIT", True))
        if msaa and features.opacity == "masked":
            d.append(("ALPHA_TO_COVERAGE", True))
        names = ["color"] + [a for a in ("depth", "normal", "primId") if a in aovs]
        d += [(f"AOV_{n.upper()}", i) for i, n in enumerate(names[1:], start=1)]
        if translucent_pass:
            d.append(("TRANSLUCENT_PASS", True))
        return tuple(sorted(d))
    d = features.defines() + list(lights.defines())
    if msaa and features.opacity == "masked":
        d.append(("ALPHA_TO_COVERAGE", True))
    if not lights.dome:
        # Occlusion only darkens indirect (dome) light in hdfx: without a dome it is inert.
        d = [x for x in d if x[0] != "HAS_OCCLUSION"]
    names = ["color"] + [a for a in ("depth", "normal", "primId") if a in aovs]
    d += [(f"AOV_{n.upper()}", i) for i, n in enumerate(names[1:], start=1)]
    if translucent_pass:
        d.append(("TRANSLUCENT_PASS", True))
    return tuple(sorted(d))


def _wrap_mode(mode: str, metadata: str | None) -> int:
    if mode == "useMetadata":
        mode = metadata or "black"   # the spec: the file's own mode, else black
    return WRAP.get(mode, 0)


def _xf(tex: TextureNode) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    t = tex.st.transform
    if t is None:
        return (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)
    c, s = math.cos(math.radians(t.rotation)), math.sin(math.radians(t.rotation))
    sx, sy = t.scale
    return (c * sx, -s * sy, t.translation[0]), (s * sx, c * sy, t.translation[1])


def material_block(network: MaterialNetwork, features: SurfaceFeatures,
                   loaded: dict[TextureNode, tuple[bool, tuple[str, str] | None]] | None = None
                   ) -> np.ndarray:
    """The std430 ``Material`` block (material.glsl) as float32 words.

    ``loaded[node] = (ok, (wrapS, wrapT) from the file's metadata or None)``; a texture that
    failed to load uses its fallback."""
    if network.surface == SURFACE_FALLBACK:
        network = fallback_network(network.path)
    b = np.zeros(MATERIAL_FLOATS, np.float32)
    get = lambda n: _const(network.input(n), n)  # noqa: E731
    b[0:3], b[3] = get("diffuseColor"), get("opacity")[0]
    b[4:7], b[7] = get("emissiveColor"), get("occlusion")[0]
    b[8:11], b[11] = get("specularColor"), get("useSpecularWorkflow")[0]
    b[12:16] = (get("metallic")[0], get("roughness")[0], get("clearcoat")[0],
                get("clearcoatRoughness")[0])
    b[16:19] = (get("ior")[0], get("opacityThreshold")[0],
                1.0 if network.opacity_mode == "presence" else 0.0)
    b[20:23] = get("normal")
    words = b.view(np.int32)
    for slot, tex in enumerate(features.textures):
        o = 24 + slot * 24
        b[o:o + 4], b[o + 4:o + 8], b[o + 8:o + 12] = tex.scale, tex.bias, tex.fallback
        r0, r1 = _xf(tex)
        b[o + 12:o + 15], b[o + 16:o + 19] = r0, r1
        ok, meta = (loaded or {}).get(tex, (False, None))
        words[o + 20] = _wrap_mode(tex.wrap_s, meta[0] if meta else None)
        words[o + 21] = _wrap_mode(tex.wrap_t, meta[1] if meta else None)
        words[o + 22] = 0 if ok else 1
    return b
