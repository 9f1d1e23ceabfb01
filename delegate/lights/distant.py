"""DistantLight: shines along its -Z with irradiance L x pi sin^2(angle / 2) (beyond a
hemisphere L x pi (2 - sin^2)), or L itself (lux) with ``normalize`` or angle 0.
GPU record: layout.DISTANT (shaders/lights.glsl, surface_lighting.glsl SHADE_DISTANTS);
shadow: an orthographic (possibly cascaded) map; numpy twin materials/lights.py
distant_light_irradiance; reference emitter: :func:`emitter`."""
from __future__ import annotations

import math

import numpy as np

from hdfx.lights import layout
from hdfx.lights.common import (LightModel, ShadowAsk, diffuse_specular, f_, light_radiance,
                                shadow_enabled)

TYPE_NAMES = ("DistantLight",)
FAMILY = "distant"


def frame_of(toward: np.ndarray) -> np.ndarray:
    """A rigid frame whose +Z points towards the light (the shadow map's)."""
    m = np.eye(4)
    x = np.cross(np.array([0.0, 1.0, 0.0]) if abs(toward[1]) < 0.9
                 else np.array([1.0, 0.0, 0.0]), toward)
    m[:3, 0] = x / np.linalg.norm(x)
    m[:3, 1] = np.cross(toward, m[:3, 0])
    m[:3, 2] = toward
    return m


def model(light, notes: list[str]) -> LightModel:
    p, m = light.state.params, light.state.transform
    toward = m[:3, 2] / max(np.linalg.norm(m[:3, 2]), 1e-30)   # the light shines along -Z
    angle = math.radians(float(f_(p, "inputs:angle", 0.53)))
    L = light_radiance(p)
    half = 0.5 * min(max(angle, 0.0), 2.0 * math.pi)
    s2 = math.sin(half) ** 2
    if bool(f_(p, "inputs:normalize", False)) or half == 0.0:
        e = L        # lux; an angle-0 light is a delta of normal irradiance L
    else:
        # The disc's solid-angle factor; beyond a hemisphere its complement.
        e = L * math.pi * (s2 if half <= 0.5 * math.pi else 2.0 - s2)
    return record(light.path, toward, 0.5 * angle, e, p)


def record(path: str, toward, half_angle: float, e, p: dict) -> LightModel:
    """The model of a distant light from its direction (towards the light), angular radius
    and irradiance (the headlight's too)."""
    D = layout.DISTANT
    rec = np.zeros(D.floats, np.float32)
    o = D.at("direction")
    rec[o:o + 3], rec[o + 3] = toward, half_angle
    rec[D.at("irradiance"):D.at("irradiance") + 3] = e
    rec[D.at("params"):D.at("params") + 2] = diffuse_specular(p)
    shadow = None
    if shadow_enabled(p):
        t = math.tan(min(half_angle, math.radians(89.0)))
        shadow = ShadowAsk("distant", 0.0, (t, t), 0, frame_of(np.asarray(toward, float)))
    return LightModel(path=path, kind="distant", family=FAMILY, record=rec, params=p,
                      transform=np.eye(4), shadow=shadow)


def emitter(light, L, norm: bool, common: dict, **_):
    """The reference renderer's emitter (delegate/reference/emitters.py)."""
    from hdfx.reference.emitters import Emitter

    p = light.state.params
    half = 0.5 * math.radians(min(max(float(f_(p, "inputs:angle", 0.53)), 0.0), 360.0))
    if half == 0.0:
        return [Emitter(kind="distant", radiance=L, delta=True, **common)]
    s2 = math.sin(half) ** 2
    size = math.pi * (s2 if half <= 0.5 * math.pi else 2.0 - s2)
    return [Emitter(kind="distant", radiance=L / size if norm else L, cos_max=math.cos(half),
                    **common)]
