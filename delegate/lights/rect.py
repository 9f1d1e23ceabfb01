"""RectLight: the exact, horizon-clipped polygon form factor (Lambert) for its irradiance,
a representative-point specular, ``normalize`` by its world area, ``texture:file``
(lighting.py apply_light_textures). GPU record: layout.RECT with emit.w 0 (shaders/lights.glsl
eval_rect); shadow: a spot map from its centre with a rectangular PCSS kernel; numpy twin
materials/lights.py rect_light_irradiance; reference emitter: :func:`emitter`."""
from __future__ import annotations

import numpy as np

from hdfx.lights.area import area_model, normalized
from hdfx.lights.common import LightModel, f_, light_radiance, unit

TYPE_NAMES = ("RectLight",)
FAMILY = "rect"


def axes(light) -> tuple[np.ndarray, np.ndarray, float]:
    p, m = light.state.params, light.state.transform
    hu = m[:3, 0] * 0.5 * abs(float(f_(p, "inputs:width", 1.0)))
    hv = m[:3, 1] * 0.5 * abs(float(f_(p, "inputs:height", 1.0)))
    return hu, hv, 4.0 * float(np.linalg.norm(np.cross(hu, hv)))


def model(light, notes: list[str]) -> LightModel:
    p, m = light.state.params, light.state.transform
    hu, hv, area = axes(light)
    L = normalized(light_radiance(p), area, p)
    return area_model(light, "rect", hu, hv, unit(-m[:3, 2]), L, "spot",
                      (float(np.linalg.norm(hu)), float(np.linalg.norm(hv))), 1, notes)


def emitter(light, L, norm: bool, common: dict, warn=None, texture_of=None, **_):
    from hdfx.reference.emitters import Emitter, _ies, _shaping

    p, m = light.state.params, light.state.transform
    hu, hv, area = axes(light)
    if area <= 0.0:
        return []
    tex = texture_of(light) if texture_of is not None else None
    return [Emitter(kind="rect", radiance=L / area if norm else L, u=hu, v=hv, area=area,
                    shaping=_shaping(p, common["axis"]), texture=tex,
                    ies=_ies(p, m, light.path, warn), **common)]
