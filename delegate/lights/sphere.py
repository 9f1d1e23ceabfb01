"""SphereLight: an area (exact horizon-aware irradiance, LTC specular over its silhouette disc; materials/ltc.py) or,
with ``treatAsPoint`` / radius 0, a point of the same power; ``normalize`` divides L by the
world area (a scaled sphere is shaded as the sphere of equal area). ShapingAPI cone/focus
and IES. GPU record: layout.SPHERE (shaders/lights.glsl eval_sphere); shadow: a spot map
(cone up to 89 degrees) or six omni faces; numpy twin materials/lights.py
sphere_light_irradiance; reference emitter: :func:`emitter`."""
from __future__ import annotations

import math

import numpy as np

from hdfx.lights import layout
from hdfx.lights.common import (LightModel, ShadowAsk, cone_focus, diffuse_specular, f_,
                                light_radiance, shadow_enabled, unit)
from hdfx.materials.lights import sphere_world_area

TYPE_NAMES = ("SphereLight",)
FAMILY = "sphere"


def model(light, notes: list[str]) -> LightModel:
    p, m = light.state.params, light.state.transform
    area = sphere_world_area(abs(float(f_(p, "inputs:radius", 0.5))), m)
    r = math.sqrt(area / (4.0 * math.pi))
    L = light_radiance(p)
    normalize = bool(f_(p, "inputs:normalize", False))
    if bool(f_(p, "treatAsPoint", False)) or r <= 0.0:
        # Same power as the sphere: radiant intensity I = L * A / 4.
        radius, radiance = 0.0, (L / 4.0 if normalize else L * math.pi * r * r)
    else:
        radius, radiance = r, (L / area if normalize else L)
    S = layout.SPHERE
    rec = np.zeros(S.floats, np.float32)
    o = S.at("position")
    rec[o:o + 3], rec[o + 3] = m[:3, 3], radius
    rec[S.at("radiance"):S.at("radiance") + 3] = radiance
    rec[S.at("params"):S.at("params") + 2] = diffuse_specular(p)
    cos_out, cos_in, focus, tint, cone, _ = cone_focus(p, light.path, notes)
    o = S.at("axis")
    rec[o:o + 3] = unit(-m[:3, 2])                                   # emission axis -Z
    rec[o + 3] = 1.0 if (cone < 180.0 or focus > 0.0) else 0.0
    rec[S.at("cone"):S.at("cone") + 3] = cos_out, cos_in, focus
    rec[S.at("focus_tint"):S.at("focus_tint") + 3] = tint
    shadow = ShadowAsk("omni" if cone > 89.0 else "spot", cone, (radius, radius), 0, m) \
        if shadow_enabled(p) else None
    return LightModel(path=light.path, kind="sphere", family=FAMILY, record=rec, params=p,
                      transform=m, shadow=shadow)


def emitter(light, L, norm: bool, common: dict, warn=None, **_):
    from hdfx.reference.emitters import Emitter, _ies, _shaping

    p, m = light.state.params, light.state.transform
    area = sphere_world_area(abs(float(f_(p, "inputs:radius", 0.5))), m)
    r = math.sqrt(area / (4.0 * math.pi))
    shaping = _shaping(p, common["axis"])
    ies = _ies(p, m, light.path, warn)
    if bool(f_(p, "treatAsPoint", False)) or r <= 0.0:
        i_pt = L / 4.0 if norm else L * math.pi * r * r
        return [Emitter(kind="point", radiance=i_pt, delta=True, radius=r, shaping=shaping,
                        ies=ies, **common)]
    return [Emitter(kind="sphere", radiance=L / area if norm else L, radius=r, area=area,
                    shaping=shaping, ies=ies, **common)]


def specular(params, point, normal, view, centre, radius: float, L) -> np.ndarray:
    """The numpy twin of the GL specular ("ltc"): both lobes over the sphere's silhouette
    disc (materials/ltc.py sphere_polygon; shaders/lights.glsl eval_sphere_ltc), bounded at
    eval_sphere's representative point (the sphere's point closest to the reflected ray),
    the whole lobe inside the sphere, (3,)."""
    from hdfx.materials import ltc
    from hdfx.materials.lights import cone_irradiance

    n = unit(normal)
    v = unit(view)
    c = np.asarray(centre, float) - np.asarray(point, float)
    verts = ltc.sphere_polygon(centre, radius, point)
    tab = ltc.table()
    if verts is None:                       # inside: every direction meets the emitter
        return np.asarray(L, float) * ltc.full_lobes(tab, params, n, v)
    d = float(np.linalg.norm(c))
    refl = 2.0 * float(n @ v) * n - v
    ctr = float(c @ refl) * refl - c
    closest = c + ctr * np.clip(radius / max(float(np.linalg.norm(ctr)), 1e-12), 0.0, 1.0)
    ff = float(cone_irradiance((radius / d) ** 2, float(n @ c) / d))
    return np.asarray(L, float) * ltc.specular(tab, params, n, v, verts, c, closest, ff)
