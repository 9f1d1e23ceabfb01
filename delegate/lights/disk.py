"""DiskLight: the equal-area 16-gon's clipped form factor (within about 0.3% of the disc),
an LTC specular over the equal-area 12-gon (materials/ltc.py), ``normalize`` by its world area. GPU record: layout.RECT
with emit.w 1 and half_u, half_v its radius vectors (shaders/lights.glsl eval_disk); shadow:
a spot map from its centre, disc kernel; numpy twin materials/lights.py
disk_light_irradiance; reference emitter: :func:`emitter`."""
from __future__ import annotations

import math

import numpy as np

from hdfx.lights.area import area_model, normalized
from hdfx.lights.common import LightModel, f_, light_radiance, unit

TYPE_NAMES = ("DiskLight",)
FAMILY = "rect"


def axes(light) -> tuple[np.ndarray, np.ndarray, float]:
    p, m = light.state.params, light.state.transform
    r = abs(float(f_(p, "inputs:radius", 0.5)))
    ru, rv = m[:3, 0] * r, m[:3, 1] * r
    return ru, rv, math.pi * float(np.linalg.norm(np.cross(ru, rv)))


def model(light, notes: list[str]) -> LightModel:
    p, m = light.state.params, light.state.transform
    ru, rv, area = axes(light)
    L = normalized(light_radiance(p), area, p)
    return area_model(light, "disk", ru, rv, unit(-m[:3, 2]), L, "spot",
                      (float(np.linalg.norm(ru)), float(np.linalg.norm(rv))), 0, notes)


def emitter(light, L, norm: bool, common: dict, warn=None, **_):
    from hdfx.reference.emitters import Emitter, _ies, _shaping

    p, m = light.state.params, light.state.transform
    hu, hv, area = axes(light)
    if area <= 0.0:
        return []
    return [Emitter(kind="disk", radiance=L / area if norm else L, u=hu, v=hv, area=area,
                    shaping=_shaping(p, common["axis"]), texture=None,
                    ies=_ies(p, m, light.path, warn), **common)]


def specular(params, point, normal, view, centre, radius_u, radius_v, L) -> np.ndarray:
    """The numpy twin of the GL specular ("ltc"): both lobes over the equal-area 12-gon of
    the disc, bounded at eval_disk's representative point (shaders/lights.glsl
    eval_disk_ltc), (3,)."""
    from hdfx.materials import ltc

    n = unit(normal)
    v = unit(view)
    u, w = np.asarray(radius_u, float), np.asarray(radius_v, float)
    c = np.asarray(centre, float) - np.asarray(point, float)
    emit = -unit(np.cross(u, w))
    if float(emit @ -c) <= 0.0:
        return np.zeros(3)
    d = ltc.reflect_point_on_plane(c, emit, n, v) - c
    radius, dl = float(np.linalg.norm(u)), float(np.linalg.norm(d))
    cl = c + (d * (radius / dl) if dl > radius else d)
    verts = ltc.ngon(c, u, w)                 # the 12-gon (lights.glsl ltc_disk)
    ff = ltc.polygon_ff(ltc.ngon(c, u, w, 16), n)   # the diffuse 16-gon's (eval_disk)
    return np.asarray(L, float) * ltc.specular(ltc.table(), params, n, v, verts, c, cl, ff)
