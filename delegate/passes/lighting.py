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
from hdfx.materials.effect import LightConfig
from hdfx.materials.lights import sphere_world_area
from hdfx.passes.shadow_maps import (AREA_MAX_CONE, CUBE_FORWARD, ShadowRequest,  # noqa: F401
                                     ShadowView, cube_face_basis)

MAX_DISTANT = 8
MAX_SPHERE = 16
LIGHT_FLOATS = 12       # three vec4 per light
SHAPING_FLOATS = 16     # four extra vec4 per sphere light: axis, cone/focus, focus tint, ies
MAX_RECT = 8
RECT_FLOATS = 44        # eleven vec4 per rect light (texture, the IES frame, then shaping)
RECT_TEXTURE_SIZE = 256  # texels per side of a rect light's layer in the texture array
# The dome (15 vec4): uniform radiance, params, textured scale, world -> map rows, SH9.
MAX_DOME_LEVELS = 16    # shaders/lights.glsl: u_dome_poles, two per prefiltered mip
DOME_FLOATS = 60 + 8 * MAX_DOME_LEVELS
DISTANT_FLOATS = 12     # 3 vec4
# The group table at the end of LightConstants (shaders/lights.glsl u_light_group,
# u_light_order): which slots each light loop walks. One ivec4 per group (x: first order
# entry, y: one past the last) and one per slot (x: the light's slot = its link bit and
# shadow record, y: its cascade count).
LIGHT_SLOTS = MAX_DISTANT + MAX_SPHERE + MAX_RECT
MAX_GROUPS = LIGHT_SLOTS
GROUP_TABLE_INTS = 4 * (MAX_GROUPS + LIGHT_SLOTS)
AREA_SHAPES = ("rect", "disk", "cylinder")      # RectLight.emit.w 0, 1, 2
# Shadows live in their own block (shadow_maps.py, shaders/shadows.glsl): ShadowConstants.


def _f(params: dict, name: str, default):
    v = params.get(name)
    return default if v is None else v


def light_radiance(params: dict) -> np.ndarray:
    from pxr import UsdLux

    intensity = float(_f(params, "inputs:intensity", 1.0))
    exposure = float(_f(params, "inputs:exposure", 0.0))
    color = np.array(_f(params, "inputs:color", (1.0, 1.0, 1.0)), np.float64)
    if bool(_f(params, "inputs:enableColorTemperature", False)):
        t = float(_f(params, "inputs:colorTemperature", 6500.0))
        color = color * np.array(UsdLux.BlackbodyTemperatureAsRgb(t), np.float64)
    rad = intensity * (2.0 ** exposure) * color
    return np.where(np.isfinite(rad), np.maximum(rad, 0.0), 0.0)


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
    # apply_light_textures: the IES table (unit 0) and the rect-light texture array (unit 2).
    ies_table: np.ndarray | None = None
    rect_textures: np.ndarray | None = None
    # (slot, kind) per packed light in slot order: kind "distant", "sphere", "rect", "disk"
    # or "cylinder"; light_groups turns them (and the shadow plan) into the group table.
    slots: list[tuple[int, str]] = field(default_factory=list)


GROUP_ORDER = ("distant", "sphere", "rect", "disk", "cylinder")


def light_groups(slots: list[tuple[int, str]], records: set[int] | frozenset = frozenset(),
                 modes: dict | None = None, cascades: dict[int, int] | None = None
                 ) -> tuple[tuple[str, ...], bytes]:
    """The light loops of a scene and their table (the tail of LightConstants).

    Each light falls into one group by what its evaluation compiles: its type (rect, disk
    and cylinder lights apart: each group runs one model), whether it samples a shadow map
    (``records``: the plan's mapped records) and how (``modes``: omni / perspective /
    orthographic, PCSS, ShadowAPI distance; distant lights with ``cascades`` apart). The
    groups (codes like ``sphere.spot.pcss``) are the key (LightConfig.groups): the same set
    of types and features gives the same program for any number of lights. Groups run in
    GROUP_ORDER, then by their first slot; inside a group lights run in slot order, so
    a scene with one group per type sums its lights in the same order as before."""
    modes = modes or {}
    cascades = cascades or {}
    members: dict[str, list[tuple[int, int]]] = {}
    for slot, kind in slots:
        code = kind
        if slot in records:
            mode = modes.get(slot)
            if kind == "distant":
                code += ".cascaded" if cascades.get(slot, 1) > 1 else ".ortho"
            else:
                code += ".omni" if mode is not None and mode.omni else ".spot"
            if mode is not None and mode.pcss:
                code += ".pcss"
            if mode is not None and mode.limited:
                code += ".limited"
        members.setdefault(code, []).append((slot, int(cascades.get(slot, 1))))
    codes = sorted(members, key=lambda c: (GROUP_ORDER.index(c.split(".")[0]),
                                           members[c][0][0]))
    table = np.zeros((MAX_GROUPS + LIGHT_SLOTS, 4), np.int32)
    at = 0
    for g, code in enumerate(codes):
        table[g, 0], table[g, 1] = at, at + len(members[code])
        for slot, n in members[code]:
            table[MAX_GROUPS + at, 0], table[MAX_GROUPS + at, 1] = slot, n
            at += 1
    return tuple(codes), table.tobytes()


def read_group_table(block: bytes, codes: tuple[str, ...]) -> dict[str, list[tuple[int, int]]]:
    """The group table at the end of a light block, back as {group code: [(slot, cascade
    count), ...]} (for tests and the stats)."""
    t = np.frombuffer(block[len(block) - 4 * GROUP_TABLE_INTS:], np.int32).reshape(-1, 4)
    return {code: [(int(t[MAX_GROUPS + j, 0]), int(t[MAX_GROUPS + j, 1]))
                   for j in range(t[g, 0], t[g, 1])] for g, code in enumerate(codes)}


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
    """``dome_environment(light, prefilter)`` -> (DomeTexture or None, note or None): a
    textured dome's environment (prefiltered when ``prefilter``), see :func:`_collect_domes`."""
    dome_lights: list[Light] = []
    distant, sphere, unsupported = [], [], []
    notes: list[str] = []
    rect: list = []
    unshadowed: list[str] = []
    rect_casters: list = []      # per rect entry: (path, transform, kind, soft, shape) or None
    bits_of: list[tuple[str, int, str]] = []
    for light in lights:
        st = light.state
        if st is None or not st.visible:
            continue
        p = st.params
        m = st.transform
        if light.type_name == "DistantLight":
            toward = m[:3, 2] / max(np.linalg.norm(m[:3, 2]), 1e-30)   # the light shines along -Z
            angle = math.radians(float(_f(p, "inputs:angle", 0.53)))
            L = light_radiance(p)
            half = 0.5 * min(max(angle, 0.0), 2.0 * math.pi)
            s2 = math.sin(half) ** 2
            if bool(_f(p, "inputs:normalize", False)) or half == 0.0:
                e = L        # lux; an angle-0 light is a delta of normal irradiance L
            else:
                # The disc's solid-angle factor; beyond a hemisphere its complement.
                e = L * math.pi * (s2 if half <= 0.5 * math.pi else 2.0 - s2)
            distant.append((toward, 0.5 * angle, e, p, light.path))
            bits_of.append(("distant", len(distant) - 1, light.path))
        elif light.type_name == "SphereLight":
            # A scaled sphere is an ellipsoid: shaded as the sphere of the same world area
            # (the numpy twin's rule, so power is exact under any scale).
            area = sphere_world_area(abs(float(_f(p, "inputs:radius", 0.5))), m)
            r = math.sqrt(area / (4.0 * math.pi))
            L = light_radiance(p)
            normalize = bool(_f(p, "inputs:normalize", False))
            point = bool(_f(p, "treatAsPoint", False)) or r <= 0.0
            if point:
                # Same power as the sphere: radiant intensity I = L * A / 4.
                intensity = L / 4.0 if normalize else L * math.pi * r * r
                sphere.append((m[:3, 3], 0.0, intensity, p, m, light.path))
            else:
                sphere.append((m[:3, 3], r, L / area if normalize else L, p, m, light.path))
            bits_of.append(("sphere", len(sphere) - 1, light.path))
        elif light.type_name == "RectLight":
            w = abs(float(_f(p, "inputs:width", 1.0)))
            h = abs(float(_f(p, "inputs:height", 1.0)))
            half_u, half_v = m[:3, 0] * 0.5 * w, m[:3, 1] * 0.5 * h
            area = 4.0 * float(np.linalg.norm(np.cross(half_u, half_v)))
            L = light_radiance(p)
            if bool(_f(p, "inputs:normalize", False)):
                L = L / area if area > 0 else L * 0.0
            emit = -m[:3, 2] / max(np.linalg.norm(m[:3, 2]), 1e-30)
            rect.append((m[:3, 3], half_u, half_v, emit, L, p, 0.0))
            bits_of.append(("rect", len(rect) - 1, light.path))
            rect_casters.append((light.path, m, "spot", (float(np.linalg.norm(half_u)),
                                 float(np.linalg.norm(half_v))), 1))
        elif light.type_name == "DiskLight":
            r = abs(float(_f(p, "inputs:radius", 0.5)))
            ru, rv = m[:3, 0] * r, m[:3, 1] * r
            area = math.pi * float(np.linalg.norm(np.cross(ru, rv)))
            L = light_radiance(p)
            if bool(_f(p, "inputs:normalize", False)):
                L = L / area if area > 0 else L * 0.0
            emit = -m[:3, 2] / max(np.linalg.norm(m[:3, 2]), 1e-30)
            rect.append((m[:3, 3], ru, rv, emit, L, p, 1.0))
            bits_of.append(("rect", len(rect) - 1, light.path))
            rect_casters.append((light.path, m, "spot", (float(np.linalg.norm(ru)),
                                 float(np.linalg.norm(rv))), 0))
        elif light.type_name == "CylinderLight":
            length = abs(float(_f(p, "inputs:length", 1.0)))
            r0 = abs(float(_f(p, "inputs:radius", 0.5)))
            half_axis = m[:3, 0] * 0.5 * length
            # The radius scales with the mean of the cross-axis scales.
            r = r0 * 0.5 * float(np.linalg.norm(m[:3, 1]) + np.linalg.norm(m[:3, 2]))
            area = 2.0 * math.pi * r * 2.0 * float(np.linalg.norm(half_axis))
            L = light_radiance(p)
            if bool(_f(p, "inputs:normalize", False)):
                L = L / area if area > 0 else L * 0.0
            if bool(_f(p, "treatAsLine", False)):
                notes.append(f"{light.path}: treatAsLine is shaded with the light's radius")
            axis = -m[:3, 2] / max(np.linalg.norm(m[:3, 2]), 1e-30)    # the shaping axis
            rect.append((m[:3, 3], half_axis, np.array([r, 0.0, 0.0]), axis, L, p, 2.0))
            bits_of.append(("rect", len(rect) - 1, light.path))
            # Penumbrae of the disc with the silhouette's area (length x diameter).
            rho = math.sqrt(max(2.0 * r * 2.0 * float(np.linalg.norm(half_axis)), 0.0) / math.pi)
            rect_casters.append((light.path, m, "omni", (rho, rho), 0))
        elif light.type_name in ("DomeLight", "DomeLight_1"):
            dome_lights.append(light)
        else:
            unsupported.append(f"{light.path} ({light.type_name})")
    dome = _collect_domes(dome_lights, dome_environment, notes)
    dome_textured = dome is not None and dome.textured
    used_headlight = False
    if not distant and not sphere and not rect and dome is None and headlight:
        cam_to_world = np.linalg.inv(camera.view)
        toward = cam_to_world[:3, 2] / np.linalg.norm(cam_to_world[:3, 2])
        distant.append((toward, 0.0, np.array([math.pi] * 3), {"inputs:shadow:enable": False},
                        "<headlight>"))
        used_headlight = True
    for kind, lst, cap in (("distant", distant, MAX_DISTANT), ("sphere", sphere, MAX_SPHERE),
                           ("rect/disk/cylinder", rect, MAX_RECT)):
        if len(lst) > cap:
            # Distant and sphere entries end with their light's path; area entries do not.
            dropped = (", ".join(str(x[-1]) for x in lst[cap:])
                       if kind != "rect/disk/cylinder" else f"{len(lst) - cap} lights")
            notes.append(f"more than {cap} {kind} lights: the single-pass effect evaluates the "
                         f"first {cap}; ignored: {dropped}")
    distant = distant[:MAX_DISTANT]
    sphere = sphere[:MAX_SPHERE]
    dome_offset = MAX_DISTANT * DISTANT_FLOATS + MAX_SPHERE * (LIGHT_FLOATS + SHAPING_FLOATS)
    rect = rect[:MAX_RECT]
    block = np.zeros(dome_offset + DOME_FLOATS + MAX_RECT * RECT_FLOATS, np.float32)
    slots = ([(i, "distant") for i in range(len(distant))]
             + [(MAX_DISTANT + i, "sphere") for i in range(len(sphere))]
             + [(MAX_DISTANT + MAX_SPHERE + i, AREA_SHAPES[int(r[6])])
                for i, r in enumerate(rect)])
    groups, table = light_groups(slots)
    area_shaping = False
    for i, (centre, hu, hv, emit, L, p, disk) in enumerate(rect):
        o = dome_offset + DOME_FLOATS + i * RECT_FLOATS
        block[o:o + 3], block[o + 4:o + 7], block[o + 8:o + 11] = centre, hu, hv
        block[o + 12:o + 15], block[o + 15], block[o + 16:o + 19] = emit, disk, L
        block[o + 20] = float(_f(p, "inputs:diffuse", 1.0))
        block[o + 21] = float(_f(p, "inputs:specular", 1.0))
        cos_out, cos_in, focus, tint, cone, softness = _cone_focus(p, rect_casters[i][0],
                                                                   notes)
        # A one-sided rect or disk emits only where the direction from its centre is within
        # 90 degrees of -Z: a hard cone (or a soft one's inner edge) at 90 or wider cuts
        # nothing, so it stays unshaped and its program unchanged (the schema's fallback cone
        # of 90 whenever ShapingAPI is applied, e.g. for an IES profile only).
        if focus > 0.0 or (cone * (1.0 - softness) < 90.0 if disk < 1.5 else cone < 180.0):
            area_shaping = True
            block[o + 36:o + 40] = cos_out, cos_in, focus, 1.0
            block[o + 40:o + 43] = tint
    if dome is not None:
        block[dome_offset:dome_offset + DOME_FLOATS] = dome.floats()
    requests: list[ShadowRequest] = []
    for i, caster in enumerate(rect_casters[:MAX_RECT]):
        path, m, kind, soft, shape = caster
        p = rect[i][5]
        if bool(_f(p, "inputs:shadow:enable", True)):
            cone = min(float(_f(p, "inputs:shaping:cone:angle", 180.0)), AREA_MAX_CONE)
            requests.append(_shadow_request(path, MAX_DISTANT + MAX_SPHERE + i, kind, m, p,
                                            cone, soft, shape))
    for i, (toward, half_angle, e, p, path) in enumerate(distant):
        o = i * DISTANT_FLOATS
        block[o:o + 3], block[o + 3] = toward, half_angle
        block[o + 4:o + 7] = e
        block[o + 8] = float(_f(p, "inputs:diffuse", 1.0))
        block[o + 9] = float(_f(p, "inputs:specular", 1.0))
        if bool(_f(p, "inputs:shadow:enable", True)):
            m = np.eye(4)
            x = np.cross(np.array([0.0, 1.0, 0.0]) if abs(toward[1]) < 0.9
                         else np.array([1.0, 0.0, 0.0]), toward)
            m[:3, 0] = x / np.linalg.norm(x)
            m[:3, 1] = np.cross(toward, m[:3, 0])
            m[:3, 2] = toward
            t = math.tan(min(half_angle, math.radians(89.0)))
            requests.append(_shadow_request(path, i, "distant", m, p, 0.0, (t, t), 0))
    base = MAX_DISTANT * DISTANT_FLOATS
    stride = LIGHT_FLOATS + SHAPING_FLOATS
    for i, (pos, r, L, p, m, path) in enumerate(sphere):
        o = base + i * stride
        block[o:o + 3], block[o + 3] = pos, r
        block[o + 4:o + 7] = L
        block[o + 8] = float(_f(p, "inputs:diffuse", 1.0))
        block[o + 9] = float(_f(p, "inputs:specular", 1.0))
        axis = -m[:3, 2] / max(np.linalg.norm(m[:3, 2]), 1e-30)       # emission axis -Z
        cos_out, cos_in, focus, tint, cone, _ = _cone_focus(p, path, notes)
        shaped = cone < 180.0 or focus > 0.0
        block[o + 12:o + 15] = axis
        block[o + 15] = 1.0 if shaped else 0.0
        block[o + 16], block[o + 17], block[o + 18] = cos_out, cos_in, focus
        block[o + 20:o + 23] = tint
        # Shadows: on by default (the ShadowAPI fallback), also without the API applied.
        if bool(_f(p, "inputs:shadow:enable", True)):
            requests.append(_shadow_request(path, MAX_DISTANT + i, "omni" if cone > 89.0
                                            else "spot", m, p, cone, (r, r), 0))
    return PackedLights(config=LightConfig(distant=len(distant), sphere=len(sphere),
                                           rect=len(rect), area_shaping=area_shaping,
                                           dome=dome is not None,
                                           dome_texture=dome_textured, groups=groups),
                        block=block.tobytes() + table, headlight=used_headlight, slots=slots,
                        unsupported=unsupported, unshadowed=unshadowed,
                        shadow_requests=requests,
                        notes=notes, dome_radiance=None if dome is None else dome.uniform,
                        dome_textured=dome_textured, dome=dome,
                        light_bits=[({"distant": 0, "sphere": MAX_DISTANT,
                                      "rect": MAX_DISTANT + MAX_SPHERE}[kind] + i, path)
                                    for kind, i, path in bits_of
                                    if i < {"distant": MAX_DISTANT, "sphere": MAX_SPHERE,
                                            "rect": MAX_RECT}[kind]])


def _cone_focus(p: dict, path: str = "", notes: list[str] | None = None
                ) -> tuple[float, float, float, np.ndarray, float, float]:
    """ShapingAPI cone and focus as shaders/lights.glsl ``cone_focus`` takes them: (cos of
    coneAngle, cos of its inner edge coneAngle (1 - softness), focus, focusTint, coneAngle in
    degrees, softness), clamped to the schema's ranges. Without ShapingAPI there is no cone
    (180); with it the schema's fallback (90) arrives among the light's inputs. A non-finite
    value takes the unshaped default, said in ``notes`` with the light's path."""
    raw = {"cone:angle": float(_f(p, "inputs:shaping:cone:angle", 180.0)),
           "cone:softness": float(_f(p, "inputs:shaping:cone:softness", 0.0)),
           "focus": float(_f(p, "inputs:shaping:focus", 0.0))}
    tint = np.array(_f(p, "inputs:shaping:focusTint", (0.0, 0.0, 0.0)), np.float64)
    bad = [k for k, v in raw.items() if not math.isfinite(v)]
    if not np.all(np.isfinite(tint)):
        bad.append("focusTint")
        tint = np.nan_to_num(tint, nan=0.0, posinf=0.0, neginf=0.0)
    if bad and notes is not None:
        notes.append(f"{path}: non-finite shaping:{', shaping:'.join(bad)} ignored")
    cone = raw["cone:angle"] if math.isfinite(raw["cone:angle"]) else 180.0
    softness = raw["cone:softness"] if math.isfinite(raw["cone:softness"]) else 0.0
    focus = raw["focus"] if math.isfinite(raw["focus"]) else 0.0
    cone, softness = min(max(cone, 0.0), 180.0), min(max(softness, 0.0), 1.0)
    focus = max(focus, 0.0)
    return (math.cos(math.radians(cone)), math.cos(math.radians(cone * (1.0 - softness))),
            focus, tint, cone, softness)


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

IES_TYPES = ("SphereLight", "RectLight", "DiskLight", "CylinderLight")


def ies_band(bit: int) -> int:
    """The row band of the IES table (IES_PHI_SAMPLES rows each) that the light with link
    bit ``bit`` takes: sphere slot i -> band i (as before area lights had profiles), rect /
    disk / cylinder slot i -> band MAX_SPHERE + i; every IES-shaped light has its own."""
    return bit - MAX_DISTANT


def _asset_file(value) -> str:
    """An asset attribute's file: the resolved path, else the path as authored."""
    if value is None:
        return ""
    return getattr(value, "resolvedPath", "") or getattr(value, "path", "") or ""


def apply_light_textures(packed: PackedLights, lights: list[Light],
                         rect_image=None) -> PackedLights:
    """Add what the lights' files say to a packed block: ShapingAPI IES profiles of sphere,
    rect, disk and cylinder lights (materials/ies.py, resampled by materials/lights.py
    ``ies_table`` into one band of rows per light, ``ies_band``; a sphere's shaping floats,
    an area light's IES frame (its vec4 7 and 8) get the band, the light's -Z and +X axes and
    angleScale; area lights evaluate the profile from their origin, shaders/lights.glsl
    area_ies) and RectLight ``texture:file`` (``rect_image(light)`` -> (H, W, >=3) linear
    pixels, row 0 at st t = 0; resampled to one layer per rect slot; the rect floats get the
    mean and the layer). A file that fails is said once in ``notes`` (light and file named)
    and the light works without it. Scenes without such files come back unchanged, so
    their programs and blocks are the same as before."""
    from dataclasses import replace

    from hdfx.materials import ies as ies_files
    from hdfx.materials.lights import IES_PHI_SAMPLES, IES_THETA_SAMPLES, ies_table

    by_path = {light.path: light for light in lights}
    block = None
    notes = list(packed.notes)
    bands: dict[int, np.ndarray] = {}
    layers: dict[int, np.ndarray] = {}
    sphere_base = MAX_DISTANT * DISTANT_FLOATS
    rect_base = sphere_base + MAX_SPHERE * (LIGHT_FLOATS + SHAPING_FLOATS) + DOME_FLOATS
    for bit, path in packed.light_bits:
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
            try:
                profile = ies_files.load(ies_file)
            except ies_files.IESError as exc:
                notes.append(f"{path}: IES profile {exc}; the light shines without it")
        if profile is not None:
            band = ies_band(bit)
            if block is None:
                block = np.frombuffer(packed.block, np.float32).copy()
            if light.type_name == "SphereLight":
                o = sphere_base + (bit - MAX_DISTANT) * (LIGHT_FLOATS + SHAPING_FLOATS)
                code_at, x_at = o + 23, o + 24       # focus_tint.w, ies (axis: the cone's)
            else:
                o = rect_base + (bit - MAX_DISTANT - MAX_SPHERE) * RECT_FLOATS
                code_at, x_at = o + 31, o + 32       # ies_axis.w, ies
                block[o + 28:o + 31] = -m[:3, 2] / max(np.linalg.norm(m[:3, 2]), 1e-30)
            mirrored = np.linalg.det(m[:3, :3]) < 0
            block[code_at] = -(band + 1.0) if mirrored else (band + 1.0)
            block[x_at:x_at + 3] = m[:3, 0] / max(np.linalg.norm(m[:3, 0]), 1e-30)
            block[x_at + 3] = float(_f(p, "inputs:shaping:ies:angleScale", 0.0))
            bands[band] = ies_table(profile, bool(_f(p, "inputs:shaping:ies:normalize",
                                                    False)))
        tex_file = _asset_file(p.get("inputs:texture:file"))
        if tex_file and light.type_name == "RectLight" and rect_image is not None:
            i = bit - MAX_DISTANT - MAX_SPHERE
            try:
                px = rect_image(light)
            except Exception as exc:  # noqa: BLE001 - TextureError and decode failures alike
                notes.append(f"{path}: texture {tex_file}: {exc}; it emits its colour "
                             f"uniformly")
                continue
            px = np.asarray(px, np.float64)
            rgb = np.repeat(px[..., :1], 3, axis=2) if px.shape[2] < 3 else px[..., :3]
            rgb = np.maximum(np.nan_to_num(rgb, nan=0.0, posinf=0.0), 0.0)
            if block is None:
                block = np.frombuffer(packed.block, np.float32).copy()
            o = rect_base + i * RECT_FLOATS
            block[o + 24:o + 27] = rgb.mean(axis=(0, 1))
            block[o + 27] = i + 1.0
            layers[i] = _resample(rgb, RECT_TEXTURE_SIZE)
    if block is None:
        return replace(packed, notes=notes) if notes != packed.notes else packed
    table = None
    if bands:
        n_bands = MAX_SPHERE if max(bands) < MAX_SPHERE else MAX_SPHERE + MAX_RECT
        table = np.zeros((n_bands * IES_PHI_SAMPLES, IES_THETA_SAMPLES), np.float32)
        for i, t in bands.items():
            table[i * IES_PHI_SAMPLES:(i + 1) * IES_PHI_SAMPLES] = t
    array = None
    if layers:
        array = np.zeros((max(layers) + 1, RECT_TEXTURE_SIZE, RECT_TEXTURE_SIZE, 4),
                         np.float32)
        for i, layer in layers.items():
            array[i, ..., :3] = layer
            array[i, ..., 3] = 1.0
    config = replace(packed.config, ies=bool(bands), rect_texture=bool(layers))
    return replace(packed, config=config, block=block.tobytes(), notes=notes,
                   ies_table=table, rect_textures=array)


def _resample(px: np.ndarray, size: int) -> np.ndarray:
    """Bilinear resampling of (H, W, C) onto (size, size, C) at texel centres: the layer a
    rect light's texture takes in the array (its mean is taken before, from the file)."""
    h, w = px.shape[:2]
    y = np.clip((np.arange(size) + 0.5) / size * h - 0.5, 0.0, h - 1.0)
    x = np.clip((np.arange(size) + 0.5) / size * w - 0.5, 0.0, w - 1.0)
    y0, x0 = np.floor(y).astype(int), np.floor(x).astype(int)
    y1, x1 = np.minimum(y0 + 1, h - 1), np.minimum(x0 + 1, w - 1)
    fy, fx = (y - y0)[:, None, None], (x - x0)[None, :, None]
    top = px[y0][:, x0] * (1 - fx) + px[y0][:, x1] * fx
    bottom = px[y1][:, x0] * (1 - fx) + px[y1][:, x1] * fx
    return top * (1 - fy) + bottom * fy
