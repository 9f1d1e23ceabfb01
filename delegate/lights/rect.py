"""RectLight: the exact, horizon-clipped polygon form factor (Lambert) for its irradiance,
a linearly-transformed-cosine specular (materials/ltc.py; the representative point with
area_specular "point"), ``normalize`` by its world area, ``texture:file``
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


def specular(params, point, normal, view, centre, half_u, half_v, L) -> np.ndarray:
    """The numpy twin of the GL specular (RenderSettings.area_specular "ltc"): both lobes of
    ``params`` (brdf.SurfaceParams) over the rectangle centre +- half_u +- half_v (emitting
    along -(half_u x half_v), the light's -Z) of radiance L at ``point``, (3,)
    (materials/ltc.py; shaders/lights.glsl eval_rect_ltc, the tail bound at eval_rect's
    representative point included)."""
    from hdfx.materials import ltc

    n = unit(normal)
    v = unit(view)
    u, w = np.asarray(half_u, float), np.asarray(half_v, float)
    c = np.asarray(centre, float) - np.asarray(point, float)
    emit = -unit(np.cross(u, w))
    if float(emit @ -c) <= 0.0:
        return np.zeros(3)
    d = ltc.reflect_point_on_plane(c, emit, n, v) - c
    su = np.clip(float(d @ u) / max(float(u @ u), 1e-20), -1.0, 1.0)
    sw = np.clip(float(d @ w) / max(float(w @ w), 1e-20), -1.0, 1.0)
    verts = ltc.rect_polygon(centre, u, w, point)
    return np.asarray(L, float) * ltc.specular(ltc.table(), params, n, v, verts, c,
                                               c + u * su + w * sw, ltc.polygon_ff(verts, n))
