"""What rect, disk and cylinder lights share: one GPU record (layout.RECT, the u_rect array;
emit.w tells the model: 0 rect, 1 disk, 2 cylinder), the ShapingAPI and IES evaluated from
the light's centre towards the point, and a shadow map from the light's centre."""
from __future__ import annotations

import numpy as np

from hdfx.lights import layout
from hdfx.lights.common import (LightModel, ShadowAsk, cone_focus, diffuse_specular, f_,
                                shadow_enabled)

FAMILY = "rect"
SHAPE_CODE = {"rect": 0.0, "disk": 1.0, "cylinder": 2.0}


def area_model(light, kind: str, half_u, half_v, emit, L, shadow_kind: str,
               soft: tuple[float, float], shape: int, notes: list[str]) -> LightModel:
    p, m = light.state.params, light.state.transform
    R = layout.RECT
    rec = np.zeros(R.floats, np.float32)
    rec[R.at("centre"):R.at("centre") + 3] = m[:3, 3]
    rec[R.at("half_u"):R.at("half_u") + 3] = half_u
    rec[R.at("half_v"):R.at("half_v") + 3] = half_v
    o = R.at("emit")
    rec[o:o + 3], rec[o + 3] = emit, SHAPE_CODE[kind]
    rec[R.at("radiance"):R.at("radiance") + 3] = L
    rec[R.at("params"):R.at("params") + 2] = diffuse_specular(p)
    cos_out, cos_in, focus, tint, cone, softness = cone_focus(p, light.path, notes)
    # A one-sided rect or disk emits only where the direction from its centre is within
    # 90 degrees of -Z: a hard cone (or a soft one's inner edge) at 90 or wider cuts
    # nothing, so it stays unshaped and its program unchanged (the schema's fallback cone
    # of 90 whenever ShapingAPI is applied, e.g. for an IES profile only).
    shaped = focus > 0.0 or (cone * (1.0 - softness) < 90.0 if kind != "cylinder"
                             else cone < 180.0)
    if shaped:
        rec[R.at("cone"):R.at("cone") + 4] = cos_out, cos_in, focus, 1.0
        rec[R.at("focus_tint"):R.at("focus_tint") + 3] = tint
    shadow = None
    if shadow_enabled(p):
        from hdfx.passes.shadow_maps import AREA_MAX_CONE

        cone_map = min(float(f_(p, "inputs:shaping:cone:angle", 180.0)), AREA_MAX_CONE)
        shadow = ShadowAsk(shadow_kind, cone_map, soft, shape, m)
    return LightModel(path=light.path, kind=kind, family=FAMILY, record=rec, params=p,
                      transform=m, shadow=shadow, area_shaping=shaped)


def normalized(L, area: float, p: dict):
    if bool(f_(p, "inputs:normalize", False)):
        return L / area if area > 0 else L * 0.0
    return L
