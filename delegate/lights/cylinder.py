"""CylinderLight: emits from its side along its X axis, shaded as its silhouette rectangle
(length x diameter, facing the point; the caps do not emit), ``normalize`` by the side's
area. GPU record: layout.RECT with emit.w 2, half_u half the length along the axis,
half_v.x the radius (shaders/lights.glsl eval_cylinder); shadow: six omni faces, the disc
of the silhouette's area as penumbra; numpy twin materials/lights.py
cylinder_light_irradiance; reference emitter: :func:`emitter`."""
from __future__ import annotations

import math

import numpy as np

from hdfx.lights.area import area_model, normalized
from hdfx.lights.common import LightModel, f_, light_radiance, unit

TYPE_NAMES = ("CylinderLight",)
FAMILY = "rect"


def axes(light) -> tuple[np.ndarray, float, float]:
    p, m = light.state.params, light.state.transform
    length = abs(float(f_(p, "inputs:length", 1.0)))
    # The radius scales with the mean of the cross-axis scales.
    r = abs(float(f_(p, "inputs:radius", 0.5))) * 0.5 * float(
        np.linalg.norm(m[:3, 1]) + np.linalg.norm(m[:3, 2]))
    half_axis = m[:3, 0] * 0.5 * length
    return half_axis, r, 2.0 * math.pi * r * 2.0 * float(np.linalg.norm(half_axis))


def model(light, notes: list[str]) -> LightModel:
    p, m = light.state.params, light.state.transform
    half_axis, r, area = axes(light)
    L = normalized(light_radiance(p), area, p)
    if bool(f_(p, "treatAsLine", False)):
        notes.append(f"{light.path}: treatAsLine is shaded with the light's radius")
    # Penumbrae of the disc with the silhouette's area (length x diameter).
    rho = math.sqrt(max(2.0 * r * 2.0 * float(np.linalg.norm(half_axis)), 0.0) / math.pi)
    return area_model(light, "cylinder", half_axis, np.array([r, 0.0, 0.0]), unit(-m[:3, 2]),
                      L, "omni", (rho, rho), 0, notes)


def emitter(light, L, norm: bool, common: dict, warn=None, **_):
    from hdfx.reference.emitters import Emitter, _ies, _shaping

    p, m = light.state.params, light.state.transform
    half_axis, r, area = axes(light)
    if area <= 0.0:
        return []
    return [Emitter(kind="cylinder", radiance=L / area if norm else L, u=half_axis, radius=r,
                    area=area, ies=_ies(p, m, light.path, warn),
                    shaping=_shaping(p, common["axis"]), **common)]


def specular(params, point, normal, view, centre, half_axis, radius: float, L) -> np.ndarray:
    """The numpy twin of the GL specular ("ltc"), an approximation: both lobes over the
    silhouette rectangle (length x diameter, facing the point; shaders/lights.glsl
    eval_cylinder_ltc), bounded at the axis point closest to the reflected ray, (3,)."""
    from hdfx.materials import ltc

    n = unit(normal)
    v = unit(view)
    c = np.asarray(centre, float) - np.asarray(point, float)
    a = np.asarray(half_axis, float)
    a_hat = unit(a)
    w = c - a_hat * float(a_hat @ c)
    if float(np.linalg.norm(w)) <= radius:
        return np.asarray(L, float) * ltc.full_lobes(ltc.table(), params, n, v)
    side = unit(np.cross(a_hat, w)) * radius
    r = 2.0 * float(n @ v) * n - v
    rr = float(r @ a_hat)
    den = 1.0 - rr * rr
    t = (float(c @ r) * rr - float(c @ a_hat)) / den if den > 1e-6 else -float(c @ a_hat)
    t = float(np.clip(t, -np.linalg.norm(a), np.linalg.norm(a)))
    verts = ltc.rect_polygon(centre, a, side, point)
    return np.asarray(L, float) * ltc.specular(ltc.table(), params, n, v, verts, c,
                                               c + a_hat * t, ltc.polygon_ff(verts, n))
