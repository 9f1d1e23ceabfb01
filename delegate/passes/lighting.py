"""Lights -> the LightConstants uniform block and the light configuration of the shader key.

Conventions (the UsdLux clarification proposal, as hdEmbree implements it; README "Lights"):
- radiance L = intensity * 2^exposure * color * blackbody(colorTemperature) if enabled, nits;
- SphereLight: ``normalize`` divides L by the world-space surface area (a scaled sphere is an
  ellipsoid, shaded as the sphere of equal area: materials/lights.py); ``treatAsPoint`` (or radius 0) makes it a point of radiant intensity
  I = L * pi r^2 (L / 4 when normalized: the same power as the sphere);
- DistantLight shines along its -Z; its irradiance is L * pi sin^2(angle / 2) (for angles
  beyond 180 degrees L * pi (2 - sin^2)), or L itself (lux) with ``normalize`` or angle 0;
- ShapingAPI cone: zero beyond coneAngle off the light's -Z, smoothstep edge over the outer
  ``coneSoftness`` fraction of the angle; focus: mix(focusTint, 1, cos^focus); for sphere,
  rect, disk and cylinder lights alike, towards the point from the light's origin;
- an invisible light emits nothing;
- the camera headlight (usdview's) when the stage has no supported light: a distant light of
  irradiance pi from the camera, so a white Lambert surface facing the camera shows 1.

Light types the effect cannot evaluate yet (geometry, portal) are reported once and emit
nothing: never silently approximated.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hdfx.index.prims import CameraState, Light
from hdfx.lights import layout
from hdfx.materials.effect import LightConfig
from hdfx.materials.lights import sphere_world_area  # noqa: F401 - re-exported
from hdfx.passes.shadow_maps import (AREA_MAX_CONE, CUBE_FORWARD, ShadowRequest,  # noqa: F401
                                     ShadowView, cube_face_basis)

MAX_DISTANT = layout.MAX_DISTANT
MAX_SPHERE = layout.MAX_SPHERE
MAX_RECT = layout.MAX_RECT
# Texels per side of a rect light's layer in the texture array (textures/light_files.py).
from hdfx.textures.light_files import IES_TYPES, RECT_TEXTURE_SIZE  # noqa: E402,F401
from hdfx.textures.light_files import asset_file as _asset_file  # noqa: E402,F401
from hdfx.textures.light_files import resample as _resample  # noqa: E402,F401
MAX_DOME_LEVELS = layout.MAX_DOME_LEVELS   # u_dome_poles: two per prefiltered mip
# The dome's rows of LightConstants: u_dome_radiance .. u_dome_poles.
DOME_FLOATS = layout.LIGHT_CONSTANTS.at("u_rect") - layout.LIGHT_CONSTANTS.at("u_dome_radiance")
# The group table at the end of LightConstants (shaders/lights.glsl u_light_group,
# u_light_order): which slots each light loop walks. One ivec4 per group (x: first order
# entry, y: one past the last) and one per slot (x: the light's slot, y: its cascade count,
# z: its light-link bit or -1, w: its shadow record).
LIGHT_SLOTS = layout.LIGHT_SLOTS
MAX_GROUPS = LIGHT_SLOTS
GROUP_TABLE_INTS = 4 * (MAX_GROUPS + LIGHT_SLOTS)
AREA_SHAPES = ("rect", "disk", "cylinder")      # RectLight.emit.w 0, 1, 2
# Shadows live in their own block (shadow_maps.py, shaders/shadows.glsl): ShadowConstants.


def _f(params: dict, name: str, default):
    v = params.get(name)
    return default if v is None else v


def light_radiance(params: dict) -> np.ndarray:
    """L = intensity x 2^exposure x color (x blackbody) in nits (delegate/lights/common.py)."""
    from hdfx.lights.common import light_radiance as radiance

    return radiance(params)


@dataclass
class PackedLights:
    config: LightConfig
    block: bytes
    headlight: bool
    unsupported: list[str]
    shadows: list[ShadowView] = field(default_factory=list)      # set by the shadow plan
    unshadowed: list[str] = field(default_factory=list)   # casters past the cap / no method
    shadow_requests: list[ShadowRequest] = field(default_factory=list)
    shadow_block: bytes = b""                             # ShadowConstants (the plan's)
    notes: list[str] = field(default_factory=list)        # approximations, said once
    dome_radiance: np.ndarray | None = None               # the uniform part (rgb)
    dome_textured: bool = False
    dome: DomePacking | None = None                       # the dome as packed (IBL included)
    # Light linking: (bit of the light in the per-instance mask, light path) per packed light.
    light_bits: list[tuple[int, str]] = field(default_factory=list)
    # apply_light_textures: the IES table (unit 0) and the rect-light texture array (unit 2),
    # each with its content key (the files in each band or layer; the registry uploads a
    # table again only when its key changes, ResourceRegistry.commit_lights).
    ies_table: np.ndarray | None = None
    rect_textures: np.ndarray | None = None
    ies_key: tuple | None = None
    rect_key: tuple | None = None
    # (slot, kind, link bit or -1, shadow record, path) per packed light in slot order: kind
    # "distant", "sphere", "rect", "disk" or "cylinder"; light_groups turns them (and the
    # shadow plan) into the group table. Slots: distant 0-7, sphere 8-71, rect/disk/cylinder
    # 72-79; link bits: distant 0-7, the first 16 sphere lights 8-23, rect 24-31.
    slots: list[tuple] = field(default_factory=list)


GROUP_ORDER = ("distant", "sphere", "rect", "disk", "cylinder")


def link_bit(family: str, i: int) -> int:
    """The light-link bit of entry i of a family (the per-instance mask has 32): distant
    0-7, the first 16 sphere lights 8-23, rect/disk/cylinder 24-31; -1: always linked."""
    if family == "distant":
        return i
    if family == "sphere":
        return 8 + i if i < layout.LINKED_SPHERES else -1
    return 24 + i


def shadow_record(family: str, i: int) -> int:
    """The ShadowConstants record of entry i of a family: its link bit, or for sphere
    lights past the linked ones 72 + (i - 16) (layout.py EXTRA_LIGHT_RECORDS)."""
    bit = link_bit(family, i)
    return bit if bit >= 0 else layout.EXTRA_LIGHT_RECORDS + i - layout.LINKED_SPHERES


def light_groups(slots: list[tuple], records: set[int] | frozenset = frozenset(),
                 modes: dict | None = None, cascades: dict[int, int] | None = None
                 ) -> tuple[tuple[str, ...], bytes]:
    """The light loops of a scene and their table (the tail of LightConstants).

    Each light falls into one group by what its evaluation compiles: its type (rect, disk
    and cylinder lights apart: each group runs one model), whether it samples a shadow map
    (``records``: the plan's mapped shadow records) and how (``modes``: omni / perspective /
    orthographic, PCSS, ShadowAPI distance; distant lights with ``cascades`` apart). The
    groups (codes like ``sphere.spot.pcss``) are the key (LightConfig.groups): the same set
    of types and features gives the same program for any number of lights. Groups run in
    GROUP_ORDER, then by their first slot; inside a group lights run in slot order, so
    a scene with one group per type sums its lights in the same order as before."""
    modes = modes or {}
    cascades = cascades or {}
    members: dict[str, list[tuple[int, int, int, int]]] = {}
    for slot, kind, bit, record, *_ in slots:
        code = kind
        if record in records:
            mode = modes.get(record)
            if kind == "distant":
                code += ".cascaded" if cascades.get(record, 1) > 1 else ".ortho"
            else:
                code += ".omni" if mode is not None and mode.omni else ".spot"
            if mode is not None and mode.pcss:
                code += ".pcss"
            if mode is not None and mode.limited:
                code += ".limited"
        members.setdefault(code, []).append((slot, int(cascades.get(record, 1)), bit, record))
    codes = sorted(members, key=lambda c: (GROUP_ORDER.index(c.split(".")[0]),
                                           members[c][0][0]))
    table = np.zeros((MAX_GROUPS + LIGHT_SLOTS, 4), np.int32)
    at = 0
    for g, code in enumerate(codes):
        table[g, 0], table[g, 1] = at, at + len(members[code])
        for entry in members[code]:
            table[MAX_GROUPS + at] = entry
            at += 1
    return tuple(codes), table.tobytes()


def read_group_table(block: bytes, codes: tuple[str, ...]) -> dict[str, list[tuple[int, int]]]:
    """The group table at the end of a light block, back as {group code: [(slot, cascade
    count), ...]} (for tests and the stats); :func:`read_group_entries` adds link bits and
    shadow records."""
    return {c: [e[:2] for e in v] for c, v in read_group_entries(block, codes).items()}


def read_group_entries(block: bytes, codes: tuple[str, ...]) -> dict[str, list[tuple]]:
    """{group code: [(slot, cascade count, link bit, shadow record), ...]}."""
    t = np.frombuffer(block[len(block) - 4 * GROUP_TABLE_INTS:], np.int32).reshape(-1, 4)
    return {code: [tuple(int(x) for x in t[MAX_GROUPS + j]) for j in range(t[g, 0], t[g, 1])]
            for g, code in enumerate(codes)}


def group_loops(codes: tuple[str, ...]) -> str:
    """The LIGHT_LOOPS define: one loop macro of shaders/surface_lighting.glsl per group, its
    index into u_light_group and its compile-time choices (shadowed, map kind, filter)."""
    def b(x: bool) -> str:
        return "true" if x else "false"

    calls = []
    for g, code in enumerate(codes):
        kind, *flags = code.split(".")
        shadowed = bool(flags)
        pcss, limited = "pcss" in flags, "limited" in flags
        if kind == "distant":
            calls.append(f"SHADE_DISTANTS({g},{b(shadowed)},{b('cascaded' in flags)},"
                         f"{b(pcss)},{b(limited)})")
        elif kind == "sphere":
            calls.append(f"SHADE_SPHERES({g},{b(shadowed)},{b('omni' in flags)},"
                         f"{b(pcss)},{b(limited)})")
        else:
            calls.append(f"SHADE_AREAS({g},eval_{kind},{b(shadowed)},{b('omni' in flags)},"
                         f"{b(pcss)},{b(limited)})")
    return " ".join(calls)


def pack_lights(lights: list[Light], camera: CameraState, headlight: bool,
                scene_bounds: np.ndarray | None = None, dome_environment=None) -> PackedLights:
    """The LightConstants block of the visible lights: each light's typed model (its kind's
    module under delegate/lights/, found through the registry, built once per light state)
    in the slot of its family's array, the domes summed, the group table, the shadow
    requests. ``dome_environment(light, prefilter)`` -> (DomeTexture or None, note or None):
    a textured dome's environment (prefiltered when ``prefilter``), see
    :func:`_collect_domes`."""
    from hdfx.lights import distant as distant_kind
    from hdfx.lights.registry import kind_of, model_of

    dome_lights: list[Light] = []
    unsupported: list[str] = []
    notes: list[str] = []
    family: dict[str, list] = {"distant": [], "sphere": [], "rect": []}
    for light in lights:
        st = light.state
        if st is None or not st.visible:
            continue
        kind = kind_of(light.type_name)
        if kind is None:
            unsupported.append(f"{light.path} ({light.type_name})")
        elif kind.FAMILY == "dome":
            dome_lights.append(light)
        else:
            family[kind.FAMILY].append(model_of(light, notes))
    dome = _collect_domes(dome_lights, dome_environment, notes)
    dome_textured = dome is not None and dome.textured
    real = [m for lst in family.values() for m in lst]
    used_headlight = False
    if not real and dome is None and headlight:
        cam_to_world = np.linalg.inv(camera.view)
        toward = cam_to_world[:3, 2] / np.linalg.norm(cam_to_world[:3, 2])
        family["distant"].append(distant_kind.record(
            "<headlight>", toward, 0.0, np.array([math.pi] * 3),
            {"inputs:shadow:enable": False}))
        used_headlight = True
    caps = {"distant": MAX_DISTANT, "sphere": MAX_SPHERE, "rect": MAX_RECT}
    for name, lst in family.items():
        cap = caps[name]
        if len(lst) > cap:
            kind = "rect/disk/cylinder" if name == "rect" else name
            dropped = (", ".join(m.path for m in lst[cap:]) if name != "rect"
                       else f"{len(lst) - cap} lights")
            notes.append(f"more than {cap} {kind} lights: the single-pass effect evaluates the "
                         f"first {cap}; ignored: {dropped}")
        del lst[cap:]
    B = layout.LIGHT_CONSTANTS
    base = {"distant": B.at("u_distant"), "sphere": B.at("u_sphere"), "rect": B.at("u_rect")}
    first = {"distant": 0, "sphere": MAX_DISTANT, "rect": MAX_DISTANT + MAX_SPHERE}
    block = np.zeros(B.at("u_light_group"), np.float32)
    slots: list[tuple] = []
    slot_of: dict[int, tuple[int, int, int]] = {}          # model -> (slot, bit, record)
    for name in ("distant", "sphere", "rect"):
        for i, m in enumerate(family[name]):
            o = base[name] + i * m.record.size
            block[o:o + m.record.size] = m.record
            bit, record = link_bit(name, i), shadow_record(name, i)
            slots.append((first[name] + i, m.kind, bit, record, m.path))
            slot_of[id(m)] = (first[name] + i, bit, record)
    if dome is not None:
        o = B.at("u_dome_radiance")
        block[o:o + DOME_FLOATS] = dome.floats()
    requests = [_shadow_request(m.path, slot_of[id(m)][2], m.shadow.kind, m.shadow.frame,
                                m.params, m.shadow.cone, m.shadow.soft, m.shadow.shape)
                for name in ("rect", "distant", "sphere") for m in family[name]
                if m.shadow is not None]
    groups, table = light_groups(slots)
    packed_models = {id(m) for lst in family.values() for m in lst}
    light_bits = [(slot_of[id(m)][1], m.path) for m in real
                  if id(m) in packed_models and slot_of[id(m)][1] >= 0]
    return PackedLights(config=LightConfig(distant=len(family["distant"]),
                                           sphere=len(family["sphere"]),
                                           rect=len(family["rect"]),
                                           area_shaping=any(m.area_shaping
                                                            for m in family["rect"]),
                                           dome=dome is not None,
                                           dome_texture=dome_textured, groups=groups),
                        block=block.tobytes() + table, headlight=used_headlight, slots=slots,
                        unsupported=unsupported, unshadowed=[],
                        shadow_requests=requests,
                        notes=notes, dome_radiance=None if dome is None else dome.uniform,
                        dome_textured=dome_textured, dome=dome, light_bits=light_bits)


def _cone_focus(p: dict, path: str = "", notes: list[str] | None = None):
    """ShapingAPI cone and focus (delegate/lights/common.py cone_focus)."""
    from hdfx.lights.common import cone_focus

    return cone_focus(p, path, notes)


def _shadow_request(path: str, record: int, kind: str, m: np.ndarray, p: dict, cone: float,
                    soft: tuple[float, float], shape: int) -> ShadowRequest:
    """A shadow-casting light for the shadow plan (shadow_maps.py): its rigid frame (scale
    removed), the penumbra half-sizes of its emitter and its ShadowAPI inputs."""
    rot = m[:3, :3] / np.maximum(np.linalg.norm(m[:3, :3], axis=0), 1e-30)
    color = tuple(float(c) for c in _f(p, "inputs:shadow:color", (0.0, 0.0, 0.0)))
    return ShadowRequest(
        path=path, record=record, kind=kind, position=np.array(m[:3, 3], float), rotation=rot,
        cone=float(cone), soft=(max(float(soft[0]), 0.0), max(float(soft[1]), 0.0)),
        shape=shape, color=color,
        distance=float(_f(p, "inputs:shadow:distance", -1.0)),
        falloff=float(_f(p, "inputs:shadow:falloff", -1.0)),
        falloff_gamma=float(_f(p, "inputs:shadow:falloffGamma", 1.0)))


@dataclass
class DomeTexture:
    """A textured dome as the engine prepares it: its environment (oriented in world space),
    the prefiltered mip chain + SH (None when only the mean is wanted) and its mean radiance
    (the map's, before the light's intensity and colour)."""

    path: str
    environment: object                 # hdfx.materials.environment.Environment
    prefiltered: object | None          # hdfx.materials.environment.PrefilteredEnvironment
    mean: np.ndarray


@dataclass
class DomePacking:
    """Every dome of the stage as the effect sees it: ``uniform`` (the radiance of the
    textureless domes plus the means of textured domes past the first) and at most one
    textured dome: ``scale`` (its intensity x exposure x colour), ``texture``."""

    uniform: np.ndarray
    diffuse: float
    specular: float
    texture: DomeTexture | None = None
    scale: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def textured(self) -> bool:
        return self.texture is not None and self.texture.prefiltered is not None

    def floats(self) -> np.ndarray:
        """The DOME_FLOATS of LightConstants (shaders/lights.glsl): u_dome_radiance,
        u_dome_params (diffuse, specular, max lod, textured), u_dome_scale, u_dome_to_map[3]
        (rows of world -> map), u_dome_sh[9], u_dome_poles[2 MAX_DOME_LEVELS] (per mip the
        mean of its bottom and top rows)."""
        out = np.zeros(DOME_FLOATS, np.float32)
        out[0:3] = self.uniform
        out[4], out[5] = self.diffuse, self.specular
        if self.textured:
            pre = self.texture.prefiltered
            out[6] = float(len(pre.levels) - 1)
            out[7] = 1.0
            out[8:11] = self.scale
            to_map = np.asarray(self.texture.environment.to_world, np.float64).T
            for r in range(3):
                out[12 + 4 * r:15 + 4 * r] = to_map[r]
            sh = np.asarray(pre.sh, np.float64)
            for k in range(9):
                out[24 + 4 * k:27 + 4 * k] = sh[k]
            from hdfx.materials.environment import pole_means

            poles = pole_means(pre.levels)[:MAX_DOME_LEVELS].reshape(-1, 3)
            for j, c in enumerate(poles):
                out[60 + 4 * j:63 + 4 * j] = c
        return out


def _collect_domes(domes: list[Light], dome_environment, notes: list[str]) -> DomePacking | None:
    """Sum the stage's domes: the first textured dome whose texture loads is image-based
    lighting; other textured domes add their mean radiance (said once), textureless domes
    their colour; a texture that fails to load leaves the dome lighting with its colour."""
    if not domes:
        return None
    first = domes[0].state.params
    packing = DomePacking(np.zeros(3), float(_f(first, "inputs:diffuse", 1.0)),
                          float(_f(first, "inputs:specular", 1.0)))
    extra: list[str] = []
    for light in domes:
        p = light.state.params
        L = light_radiance(p)
        tex = p.get("inputs:texture:file")
        if tex is None or not getattr(tex, "path", "") or dome_environment is None:
            packing.uniform = packing.uniform + L
            continue
        want_ibl = packing.texture is None
        record, note = dome_environment(light, want_ibl)
        if note:
            notes.append(note)
        if record is None:
            packing.uniform = packing.uniform + L
        elif want_ibl:
            packing.texture, packing.scale = record, L
        else:
            packing.uniform = packing.uniform + L * np.asarray(record.mean, float)
            extra.append(light.path)
    if extra:
        notes.append(f"more than one textured dome light: {packing.texture.path} lights with "
                     f"its map; {', '.join(extra)} add their mean radiance only")
    return packing


# ---------------------------------------------------------------------------------------------
# Light textures: IES profiles (sphere, rect, disk, cylinder lights) and RectLight texture:file

def ies_band(bit: int) -> int:
    """The row band of the IES table (IES_PHI_SAMPLES rows each) that the light with link
    bit ``bit`` takes: sphere slot i -> band i (as before area lights had profiles), rect /
    disk / cylinder slot i -> band MAX_SPHERE + i; every IES-shaped light has its own."""
    return bit - MAX_DISTANT


def apply_light_textures(packed: PackedLights, lights: list[Light],
                         files=None) -> PackedLights:
    """Add what the lights' files say to a packed block: ShapingAPI IES profiles of sphere,
    rect, disk and cylinder lights (materials/ies.py, resampled by materials/lights.py
    ``ies_table`` into one band of rows per light, ``ies_band``; a sphere's shaping floats,
    an area light's IES frame (its vec4 7 and 8) get the band, the light's -Z and +X axes and
    angleScale; area lights evaluate the profile from their origin, shaders/lights.glsl
    area_ies) and RectLight ``texture:file`` (its layer resampled to RECT_TEXTURE_SIZE, one
    layer per rect slot; the rect floats get the mean and the layer). The files come loaded
    from ``files`` (textures/light_files.py LightFiles, brought up to date in the registry's
    commit): nothing is read here. A file that fails is said once in ``notes`` (light and
    file named) and the light works without it. Scenes without such files come back
    unchanged, so their programs and blocks are the same as before."""
    from dataclasses import replace

    from hdfx.materials.lights import IES_PHI_SAMPLES, IES_THETA_SAMPLES
    from hdfx.textures.light_files import LightFiles

    files = files if files is not None else LightFiles()
    ies_keys: dict[int, tuple] = {}
    rect_keys: dict[int, tuple] = {}

    by_path = {light.path: light for light in lights}
    block = None
    notes = list(packed.notes)
    bands: dict[int, np.ndarray] = {}
    layers: dict[int, np.ndarray] = {}
    B, S, R = layout.LIGHT_CONSTANTS, layout.SPHERE, layout.RECT
    sphere_base, rect_base = B.at("u_sphere"), B.at("u_rect")
    for slot, _kind, _bit, _record, path in packed.slots:
        bit = slot            # the slot numbers the IES bands and rect layers
        light = by_path.get(path)
        if light is None or light.state is None:
            continue
        p, m = light.state.params, light.state.transform
        ies_file = _asset_file(p.get("inputs:shaping:ies:file"))
        if ies_file and light.type_name not in IES_TYPES:
            notes.append(f"{path}: IES profiles shape sphere, rect, disk and cylinder lights "
                         f"only; {ies_file} is ignored")
        profile = None
        if ies_file and light.type_name in IES_TYPES:
            ies_key, profile, error = files.ies(ies_file)
            if error is not None:
                notes.append(f"{path}: IES profile {error}; the light shines without it")
        if profile is not None:
            band = ies_band(bit)
            if block is None:
                block = np.frombuffer(packed.block, np.float32).copy()
            if light.type_name == "SphereLight":
                o = sphere_base + (bit - MAX_DISTANT) * S.floats
                # focus_tint.w, ies (the axis: the cone's)
                code_at, x_at = o + S.at("focus_tint") + 3, o + S.at("ies")
            else:
                o = rect_base + (bit - MAX_DISTANT - MAX_SPHERE) * R.floats
                code_at, x_at = o + R.at("ies_axis") + 3, o + R.at("ies")
                block[o + R.at("ies_axis"):o + R.at("ies_axis") + 3] = \
                    -m[:3, 2] / max(np.linalg.norm(m[:3, 2]), 1e-30)
            mirrored = np.linalg.det(m[:3, :3]) < 0
            block[code_at] = -(band + 1.0) if mirrored else (band + 1.0)
            block[x_at:x_at + 3] = m[:3, 0] / max(np.linalg.norm(m[:3, 0]), 1e-30)
            block[x_at + 3] = float(_f(p, "inputs:shaping:ies:angleScale", 0.0))
            normalize = bool(_f(p, "inputs:shaping:ies:normalize", False))
            bands[band] = files.ies_table(ies_file, normalize)
            ies_keys[band] = (ies_key, normalize)
        tex_file = _asset_file(p.get("inputs:texture:file"))
        if tex_file and light.type_name == "RectLight":
            i = bit - MAX_DISTANT - MAX_SPHERE
            rect_key, mean, layer, error = files.rect(light)
            if error is not None:
                notes.append(f"{path}: texture {tex_file}: {error}; it emits its colour "
                             f"uniformly")
                continue
            if block is None:
                block = np.frombuffer(packed.block, np.float32).copy()
            o = rect_base + i * R.floats + R.at("texture")
            block[o:o + 3] = mean
            block[o + 3] = i + 1.0
            layers[i] = layer
            rect_keys[i] = rect_key
    if block is None:
        return replace(packed, notes=notes) if notes != packed.notes else packed
    # The tables, each keyed by its content (which file in which band or layer): the same
    # content as the last packing's gives back the same array (nothing to build or upload).
    table = ies_key = None
    if bands:
        n_bands = MAX_SPHERE if max(bands) < MAX_SPHERE else MAX_SPHERE + MAX_RECT
        ies_key = (n_bands, tuple(sorted(ies_keys.items())))
        table = files.table("ies", ies_key)
        if table is None:
            table = np.zeros((n_bands * IES_PHI_SAMPLES, IES_THETA_SAMPLES), np.float32)
            for i, t in bands.items():
                table[i * IES_PHI_SAMPLES:(i + 1) * IES_PHI_SAMPLES] = t
            files.keep_table("ies", ies_key, table)
    array = rect_key = None
    if layers:
        rect_key = (max(layers) + 1, tuple(sorted(rect_keys.items())))
        array = files.table("rect", rect_key)
        if array is None:
            array = np.zeros((max(layers) + 1, RECT_TEXTURE_SIZE, RECT_TEXTURE_SIZE, 4),
                             np.float32)
            for i, layer in layers.items():
                array[i, ..., :3] = layer
                array[i, ..., 3] = 1.0
            files.keep_table("rect", rect_key, array)
    config = replace(packed.config, ies=bool(bands), rect_texture=bool(layers))
    return replace(packed, config=config, block=block.tobytes(), notes=notes,
                   ies_table=table, rect_textures=array, ies_key=ies_key, rect_key=rect_key)


# ---------------------------------------------------------------------------------------------
# The lights of a stage between frames (was Engine's): the packed block and its variants, and
# the light-link masks.

class LightPacking:
    """The packed light block of a stage, rebuilt only when a light changed (or, for the
    camera headlight, the camera moved); the light files it reads were loaded by the
    registry's commit, and the tables it builds are uploaded by the registry
    (``ResourceRegistry.commit_lights``) before any pass binds them. Also keeps the shader
    configuration's variants (``shader_config``) so a pass's plan sees the same object
    while nothing changed."""

    def __init__(self, registry) -> None:
        self.registry = registry
        self.light_prims: list | None = None
        self._index_version = -1
        self.packed: PackedLights | None = None
        self._key = None
        self._view = None
        # (planned config, with DFG_ANALYTIC / AREA_LIGHTS_AS_POINTS as the settings ask)
        self.variant_config: tuple | None = None
        self._ao_config: tuple | None = None       # (planned config, with occlusion on)

    def lights(self, index) -> list:
        """The stage's Light prims (listed again when prims came or went)."""
        if self.light_prims is None or index.version != self._index_version:
            self.light_prims = list(index.prims_of(Light))
            self._index_version = index.version
        return self.light_prims

    def pack(self, index, cam: CameraState, headlight: bool, dome_environment, warn
             ) -> PackedLights:
        lights = self.lights(index)
        key = (tuple(p.state_serial for p in lights), headlight,
               index.draw_items.layout_version)
        if self.packed is not None and key == self._key and not (
                self.packed.headlight and not np.array_equal(self._view, cam.view)):
            return self.packed
        packed = pack_lights(lights, cam, headlight, index.draw_items.scene_bounds(),
                             dome_environment)
        packed = apply_light_textures(packed, lights, self.registry.light_files)
        self.registry.commit_lights(packed)
        for note in packed.notes:
            warn(note)
        for u in packed.unsupported:
            warn(f"{u}: this light type is not shaded yet; it emits nothing")
        for u in packed.unshadowed:
            warn(u)
        self.packed, self._key, self._view = packed, key, cam.view.copy()
        return packed

    def shader_config(self, config: LightConfig, settings, ao_pass, scene_bounds,
                      dome_casts: bool = True) -> LightConfig:
        """The light configuration with the analytic split-sum when ``dfg`` is "analytic",
        point sphere lights when ``area_lights`` is "point", the area-light specular model of
        ``area_specular`` (LTC for rect / disk / cylinder under "auto", for spheres too under
        "ltc", the representative point everywhere under "point"), the lobes widened by the
        normal's screen-space variation when ``specular_aa`` is "on", the grid's cosine
        specular visibility when ``dome_specular_occlusion`` is "cosine", and with the dome's
        screen-space occlusion switched on when the scene has a dome, ``dome_occlusion`` is
        "ssao" and shading is full (the same object while ``config`` is, so the main pass
        keeps its plan), setting the occlusion pass's world radius for this frame."""
        from dataclasses import replace

        from hdfx.passes.ao_pass import default_radius

        analytic = config.dome and settings.dfg == "analytic"
        point = config.sphere > 0 and settings.area_lights == "point"
        spec_point = settings.area_specular == "point"
        sphere_ltc = settings.area_specular == "ltc"
        spec_aa = getattr(settings, "specular_aa", "off") == "on"
        cosine = getattr(settings, "dome_specular_occlusion", "glossy") == "cosine"
        if analytic or point or spec_point or sphere_ltc or spec_aa or cosine:
            if self.variant_config is None or self.variant_config[0] is not config:
                self.variant_config = (config, replace(config, dfg_analytic=analytic,
                                                       area_as_point=point,
                                                       area_specular_point=spec_point,
                                                       sphere_specular_ltc=sphere_ltc,
                                                       specular_aa=spec_aa,
                                                       dome_volume_cosine=cosine))
            config = self.variant_config[1]
        if not (config.dome and settings.dome_occlusion == "ssao"
                and settings.shading != "unlit" and dome_casts):
            return config
        r = settings.dome_occlusion_radius
        ao_pass.radius = float(r) if r is not None else default_radius(scene_bounds())
        if self._ao_config is None or self._ao_config[0] is not config:
            self._ao_config = (config, replace(config, dome_occlusion=True))
        return self._ao_config[1]


class LightLinks:
    """Light linking and shadow linking (the lights' collection:lightLink and
    collection:shadowLink): per-item light masks for the instance rows (uploaded through the
    registry), and per-light caster masks for the shadow pass. Computed only when a light or
    the layout changes, and only for lights whose collections are not the default."""

    def __init__(self, registry) -> None:
        self.registry = registry
        self._key = None
        self.casters: dict[str, np.ndarray] = {}

    def apply(self, packed: PackedLights, light_prims, items, warn) -> dict:
        key = (id(packed), items.layout_version)
        if key == self._key:
            return self.casters
        lights = {p.path: p for p in light_prims or []}
        masks = np.full(len(items), 0xFFFFFFFF, np.uint32)
        casters: dict[str, np.ndarray] = {}
        paths = [m.path for m in items.meshes]
        for bit, path in packed.light_bits:
            lit, cast = lights[path].linked(paths) if path in lights else (None, None)
            if lit is not None:
                masks[~lit] &= np.uint32(~np.uint32(1 << bit))
            if cast is not None:
                casters[path] = cast
        with_bits = {path for _, path in packed.light_bits}
        for slot, kind, bit, _, path in packed.slots:
            if bit < 0 and path not in with_bits and path in lights and any(
                    x is not None for x in lights[path].linked(paths)):
                warn(f"{path}: light and shadow linking cover the first 16 sphere "
                     f"lights; its collections are ignored (it lights and "
                     f"shadows everything)")
        if self.registry.set_light_masks(masks):
            self.registry.commit_instances(items)       # this frame already sees them
        self._key, self.casters = key, casters
        return casters
