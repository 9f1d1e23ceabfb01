"""Lights -> the LightConstants uniform block and the light configuration of the shader key.

Conventions (the UsdLux clarification proposal, as hdEmbree implements it; README "Lights"):
- radiance L = intensity * 2^exposure * color * blackbody(colorTemperature) if enabled, nits;
- SphereLight: ``normalize`` divides L by the world-space surface area (a scaled sphere is an
  ellipsoid, shaded as the sphere of equal area: materials/lights.py); ``treatAsPoint`` (or radius 0) makes it a point of radiant intensity
  I = L * pi r^2 (L / 4 when normalized: the same power as the sphere);
- DistantLight shines along its -Z; its irradiance is L * pi sin^2(angle / 2) (for angles
  beyond 180 degrees L * pi (2 - sin^2)), or L itself (lux) with ``normalize`` or angle 0;
- ShapingAPI cone: zero beyond coneAngle off the light's -Z, smoothstep edge over the outer
  ``coneSoftness`` fraction of the angle; focus: mix(focusTint, 1, cos^focus);
- an invisible light emits nothing;
- the camera headlight (usdview's) when the stage has no supported light: a distant light of
  irradiance pi from the camera, so a white Lambert surface facing the camera shows 1.

Light types the effect cannot evaluate yet (rect, disk, cylinder, dome, geometry, portal) are
reported once and emit nothing: never silently approximated.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hdfx.index.prims import CameraState, Light
from hdfx.materials.effect import LightConfig
from hdfx.materials.lights import sphere_world_area

MAX_DISTANT = 8
MAX_SPHERE = 16
LIGHT_FLOATS = 12       # three vec4 per light
SHAPING_FLOATS = 12     # three extra vec4 per sphere light: axis, cone/focus, focus tint
SHADOW_FLOATS = 24      # shadow colour, shadow params, shadow matrix (mat4)
MAX_SHADOWS = 16        # shadow-mapped sphere lights (map slot = sphere light index)
MAX_RECT = 8
RECT_FLOATS = 24        # six vec4 per rect light
MAX_DISTANT_SHADOWS = 4  # shadow-mapped distant lights (slots 16..19; 32 texture units)
DISTANT_FLOATS = 36     # 3 vec4 + shadow colour, params and matrix (6 vec4)
SHADOW_RESOLUTION = 1024
OMNI_FACE_RESOLUTION = 512


@dataclass(frozen=True)
class ShadowView:
    """One shadow map: the light's view and reversed-Z projection (clip z in [0,1]). An
    omnidirectional light has six ``faces`` (view, projection) laid out 3 x 2 in one atlas of
    3R x 2R texels; ``view``/``projection`` are then those of face 0."""

    light: str
    slot: int
    view: np.ndarray
    projection: np.ndarray
    resolution: int
    faces: tuple = ()


# Cube faces of the omni atlas: the forward axis of face k; the shader picks the same face
# by the major axis of (point - light), in this order: +X, -X, +Y, -Y, +Z, -Z.
CUBE_FORWARD = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]],
                        float)


def cube_face_basis(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(right, up, forward) of face k: right = normalize(forward x ref), up = right x forward,
    with ref = +Y, or +Z for the +-Y faces (shared with shaders/lights.glsl)."""
    f = CUBE_FORWARD[k]
    ref = np.array([0.0, 0.0, 1.0]) if k in (2, 3) else np.array([0.0, 1.0, 0.0])
    r = np.cross(f, ref)
    r /= np.linalg.norm(r)
    return r, np.cross(r, f), f


def _omni_faces(pos: np.ndarray, near: float, far: float) -> tuple:
    proj = _spot_projection(45.0 / 1.05, near, far)     # exactly 90 degrees, no margin
    faces = []
    for k in range(6):
        r, u, f = cube_face_basis(k)
        view = np.eye(4)
        view[0, :3], view[1, :3], view[2, :3] = r, u, -f
        view[:3, 3] = -view[:3, :3] @ pos
        faces.append((view, proj))
    return tuple(faces)


def _spot_projection(cone_deg: float, near: float, far: float) -> np.ndarray:
    """A square perspective frustum covering the cone, reversed-Z like the camera."""
    half = math.radians(min(max(cone_deg, 1.0), 89.0)) * 1.05    # a small margin for PCF
    f = 1.0 / math.tan(half)
    p = np.zeros((4, 4))
    p[0, 0] = p[1, 1] = f
    p[2, 2], p[2, 3] = near / (far - near), near * far / (far - near)
    p[3, 2] = -1.0
    return p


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
    shadows: list[ShadowView] = field(default_factory=list)
    unshadowed: list[str] = field(default_factory=list)   # casters past the cap / no method
    notes: list[str] = field(default_factory=list)        # approximations, said once
    dome_radiance: np.ndarray | None = None
    dome_textured: bool = False
    # Light linking: (bit of the light in the per-instance mask, light path) per packed light.
    light_bits: list[tuple[int, str]] = field(default_factory=list)


def pack_lights(lights: list[Light], camera: CameraState, headlight: bool,
                scene_bounds: np.ndarray | None = None, dome_mean=None) -> PackedLights:
    """``dome_mean(light)`` -> (mean radiance rgb of its texture or None, note or None)."""
    distant, sphere, unsupported = [], [], []
    dome = None
    dome_textured = False
    notes: list[str] = []
    rect: list = []
    unshadowed: list[str] = []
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
            tex = p.get("inputs:texture:file")
            if tex is not None and getattr(tex, "path", ""):
                notes.append(f"{light.path}: rect light textures are not used yet; it emits "
                             f"its colour uniformly")
            if bool(_f(p, "inputs:shadow:enable", True)):
                unshadowed.append(f"{light.path}: rect lights do not cast shadows yet")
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
            if bool(_f(p, "inputs:shadow:enable", True)):
                unshadowed.append(f"{light.path}: disk lights do not cast shadows yet")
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
            rect.append((m[:3, 3], half_axis, np.array([r, 0.0, 0.0]), np.zeros(3), L, p, 2.0))
            bits_of.append(("rect", len(rect) - 1, light.path))
            if bool(_f(p, "inputs:shadow:enable", True)):
                unshadowed.append(f"{light.path}: cylinder lights do not cast shadows yet")
        elif light.type_name in ("DomeLight", "DomeLight_1"):
            L = light_radiance(p)
            tex = p.get("inputs:texture:file")
            if tex is not None and getattr(tex, "path", "") and dome_mean is not None:
                mean, note = dome_mean(light)
                if mean is not None:
                    L = L * np.asarray(mean, float)
                if note:
                    notes.append(note)
            textured = tex is not None and bool(getattr(tex, "path", ""))
            if dome is None:
                dome = (L, float(_f(p, "inputs:diffuse", 1.0)),
                        float(_f(p, "inputs:specular", 1.0)))
            else:
                dome = (dome[0] + L, dome[1], dome[2])
            dome_textured = dome_textured or textured
        else:
            unsupported.append(f"{light.path} ({light.type_name})")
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
    dome_offset = MAX_DISTANT * DISTANT_FLOATS + MAX_SPHERE * (LIGHT_FLOATS + SHAPING_FLOATS
                                                               + SHADOW_FLOATS)
    rect = rect[:MAX_RECT]
    block = np.zeros(dome_offset + 8 + MAX_RECT * RECT_FLOATS, np.float32)
    for i, (centre, hu, hv, emit, L, p, disk) in enumerate(rect):
        o = dome_offset + 8 + i * RECT_FLOATS
        block[o:o + 3], block[o + 4:o + 7], block[o + 8:o + 11] = centre, hu, hv
        block[o + 12:o + 15], block[o + 15], block[o + 16:o + 19] = emit, disk, L
        block[o + 20] = float(_f(p, "inputs:diffuse", 1.0))
        block[o + 21] = float(_f(p, "inputs:specular", 1.0))
    if dome is not None:
        block[dome_offset:dome_offset + 3] = dome[0]
        block[dome_offset + 4:dome_offset + 6] = dome[1], dome[2]
    shadows: list[ShadowView] = []
    shadow_mask = 0
    distant_mask = 0
    for i, (toward, half_angle, e, p, path) in enumerate(distant):
        o = i * DISTANT_FLOATS
        block[o:o + 3], block[o + 3] = toward, half_angle
        block[o + 4:o + 7] = e
        block[o + 8] = float(_f(p, "inputs:diffuse", 1.0))
        block[o + 9] = float(_f(p, "inputs:specular", 1.0))
        if not bool(_f(p, "inputs:shadow:enable", True)) or scene_bounds is None:
            continue
        if i >= MAX_DISTANT_SHADOWS:
            unshadowed.append(f"{path}: no shadow (more than {MAX_DISTANT_SHADOWS} shadowed "
                              f"distant lights)")
            continue
        view, proj, texel = _distant_view(toward, scene_bounds, SHADOW_RESOLUTION)
        slot = MAX_SHADOWS + i
        shadows.append(ShadowView(path, slot, view, proj, SHADOW_RESOLUTION))
        distant_mask |= 1 << i
        block[o + 12:o + 15] = np.array(_f(p, "inputs:shadow:color", (0.0, 0.0, 0.0)), float)
        block[o + 15] = float(slot)
        block[o + 16] = texel                    # world size of a map texel
        block[o + 17] = float(SHADOW_RESOLUTION)
        block[o + 20:o + 36] = (proj @ view).T.ravel()
    base = MAX_DISTANT * DISTANT_FLOATS
    stride = LIGHT_FLOATS + SHAPING_FLOATS + SHADOW_FLOATS
    for i, (pos, r, L, p, m, path) in enumerate(sphere):
        o = base + i * stride
        block[o:o + 3], block[o + 3] = pos, r
        block[o + 4:o + 7] = L
        block[o + 8] = float(_f(p, "inputs:diffuse", 1.0))
        block[o + 9] = float(_f(p, "inputs:specular", 1.0))
        axis = -m[:3, 2] / max(np.linalg.norm(m[:3, 2]), 1e-30)       # emission axis -Z
        # Without ShapingAPI there is no cone; with it, the schema's fallback (90) applies.
        cone = min(max(float(_f(p, "inputs:shaping:cone:angle", 180.0)), 0.0), 180.0)
        softness = min(max(float(_f(p, "inputs:shaping:cone:softness", 0.0)), 0.0), 1.0)
        focus = max(float(_f(p, "inputs:shaping:focus", 0.0)), 0.0)
        tint = np.array(_f(p, "inputs:shaping:focusTint", (0.0, 0.0, 0.0)), np.float64)
        shaped = cone < 180.0 or focus > 0.0
        block[o + 12:o + 15] = axis
        block[o + 15] = 1.0 if shaped else 0.0
        block[o + 16] = math.cos(math.radians(cone))
        block[o + 17] = math.cos(math.radians(cone * (1.0 - softness)))
        block[o + 18] = focus
        block[o + 20:o + 23] = tint
        # Shadows: on by default (the ShadowAPI fallback), also without the API applied.
        if not bool(_f(p, "inputs:shadow:enable", True)):
            continue
        if len(shadows) >= MAX_SHADOWS:
            unshadowed.append(f"{path}: no shadow (more than {MAX_SHADOWS} shadowed lights)")
            continue
        slot = i
        if cone > 89.0:
            # Omnidirectional: six 90-degree faces in a 3 x 2 atlas of 512^2 faces.
            res = OMNI_FACE_RESOLUTION
            far = 100.0
            if scene_bounds is not None:
                far = max(float(np.linalg.norm(scene_bounds - pos, axis=1).max()) * 1.8, 1e-2)
            near = max(far * 1e-4, 1e-3)
            faces = _omni_faces(pos, near, far)
            shadows.append(ShadowView(path, slot, faces[0][0], faces[0][1], res, faces))
            shadow_mask |= 1 << i
            block[o + 19] = 1.0                  # cone.w: the omni atlas lookup
            block[o + 24:o + 27] = np.array(_f(p, "inputs:shadow:color", (0.0, 0.0, 0.0)),
                                            float)
            block[o + 27] = float(slot)
            block[o + 28] = 2.0 / res            # texel size per unit distance (90 degrees)
            block[o + 29] = float(res)
            block[o + 30] = near / (far - near)  # reversed-Z: z = B / t - A along the face
            block[o + 31] = near * far / (far - near)
            continue
        view, proj = _spot_view(m, cone, pos, scene_bounds)
        shadows.append(ShadowView(path, slot, view, proj, SHADOW_RESOLUTION))
        shadow_mask |= 1 << i
        block[o + 24:o + 27] = np.array(_f(p, "inputs:shadow:color", (0.0, 0.0, 0.0)), float)
        block[o + 27] = float(slot)
        texel_angle = 2.0 * math.tan(math.radians(cone) * 1.05) / SHADOW_RESOLUTION
        block[o + 28] = texel_angle            # world texel size per unit distance
        block[o + 29] = float(SHADOW_RESOLUTION)
        block[o + 32:o + 48] = (proj @ view).T.ravel()
    return PackedLights(config=LightConfig(distant=len(distant), sphere=len(sphere),
                                           rect=len(rect),
                                           dome=dome is not None, shadow_mask=shadow_mask,
                                           distant_mask=distant_mask),
                        block=block.tobytes(), headlight=used_headlight,
                        unsupported=unsupported, shadows=shadows, unshadowed=unshadowed,
                        notes=notes, dome_radiance=None if dome is None else dome[0],
                        dome_textured=dome_textured,
                        light_bits=[({"distant": 0, "sphere": MAX_DISTANT,
                                      "rect": MAX_DISTANT + MAX_SPHERE}[kind] + i, path)
                                    for kind, i, path in bits_of
                                    if i < {"distant": MAX_DISTANT, "sphere": MAX_SPHERE,
                                            "rect": MAX_RECT}[kind]])


def _distant_view(toward: np.ndarray, bounds: np.ndarray,
                  resolution: int) -> tuple[np.ndarray, np.ndarray, float]:
    """An orthographic map along the light, fitted to the scene bounds (reversed-Z); returns
    (view, projection, world size of a texel). Re-fitted whenever the bounds change."""
    centre = 0.5 * (bounds[0] + bounds[1])
    radius = max(0.5 * float(np.linalg.norm(bounds[1] - bounds[0])), 1e-3)
    z = toward / max(np.linalg.norm(toward), 1e-30)          # camera looks along -z = -toward
    up = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    eye = centre + z * radius * 2.0
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = x, y, z
    view[:3, 3] = -view[:3, :3] @ eye
    near, far = radius * 0.5, radius * 3.5
    p = np.zeros((4, 4))
    p[0, 0] = p[1, 1] = 1.0 / radius
    p[2, 2], p[2, 3] = 1.0 / (far - near), far / (far - near)     # z_view -near -> 1, -far -> 0
    p[3, 3] = 1.0
    return view, p, 2.0 * radius / resolution


def _spot_view(m: np.ndarray, cone: float, pos: np.ndarray,
               bounds: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The light's rigid view (scale removed) and a projection whose near/far enclose the
    scene bounds seen from the light."""
    rot = m[:3, :3] / np.maximum(np.linalg.norm(m[:3, :3], axis=0), 1e-30)
    to_world = np.eye(4)
    to_world[:3, :3], to_world[:3, 3] = rot, pos
    view = np.linalg.inv(to_world)
    far = 100.0
    if bounds is not None:
        corners = np.array([[x, y, z] for x in bounds[:, 0] for y in bounds[:, 1]
                            for z in bounds[:, 2]])
        depth = -(corners @ view[:3, :3].T + view[:3, 3])[:, 2]
        far = max(float(depth.max()) * 1.01, 1e-3)
    near = max(far * 1e-4, 1e-3)
    return view, _spot_projection(cone, near, far)
