"""What every light kind shares: reading inputs with their schema fallbacks, the radiance
of the UsdLux clarification proposal, ShapingAPI cone/focus, ShadowAPI inputs and the
typed model a kind's ``model`` builds once per light state."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def f_(params: dict, name: str, default):
    """An input's value, or ``default`` when it is unauthored (None)."""
    v = params.get(name)
    return default if v is None else v


def light_radiance(params: dict) -> np.ndarray:
    """L = intensity x 2^exposure x color (x blackbody(colorTemperature) when enabled), nits;
    non-finite or negative parts are 0."""
    from pxr import UsdLux

    intensity = float(f_(params, "inputs:intensity", 1.0))
    exposure = float(f_(params, "inputs:exposure", 0.0))
    color = np.array(f_(params, "inputs:color", (1.0, 1.0, 1.0)), np.float64)
    if bool(f_(params, "inputs:enableColorTemperature", False)):
        t = float(f_(params, "inputs:colorTemperature", 6500.0))
        color = color * np.array(UsdLux.BlackbodyTemperatureAsRgb(t), np.float64)
    rad = intensity * (2.0 ** exposure) * color
    return np.where(np.isfinite(rad), np.maximum(rad, 0.0), 0.0)


def unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / max(float(np.linalg.norm(v)), 1e-30)


def cone_focus(p: dict, path: str = "", notes: list[str] | None = None
               ) -> tuple[float, float, float, np.ndarray, float, float]:
    """ShapingAPI cone and focus as shaders/lights.glsl ``cone_focus`` takes them: (cos of
    coneAngle, cos of its inner edge coneAngle (1 - softness), focus, focusTint, coneAngle in
    degrees, softness), clamped to the schema's ranges. Without ShapingAPI there is no cone
    (180); with it the schema's fallback (90) arrives among the light's inputs. A non-finite
    value takes the unshaped default, said in ``notes`` with the light's path."""
    raw = {"cone:angle": float(f_(p, "inputs:shaping:cone:angle", 180.0)),
           "cone:softness": float(f_(p, "inputs:shaping:cone:softness", 0.0)),
           "focus": float(f_(p, "inputs:shaping:focus", 0.0))}
    tint = np.array(f_(p, "inputs:shaping:focusTint", (0.0, 0.0, 0.0)), np.float64)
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


@dataclass
class ShadowAsk:
    """What a light asks of the shadow plan (passes/shadow_maps.py ShadowRequest without
    its record, which the slot gives): the map kind, the cone of a spot map, the penumbra
    half-sizes of the emitter and the kernel shape (0 disc, 1 rectangle), in the light's
    rigid frame ``frame`` (a 4x4 whose scale is removed by the request)."""

    kind: str
    cone: float
    soft: tuple[float, float]
    shape: int
    frame: np.ndarray


@dataclass
class LightModel:
    """One light as every renderer path sees it, built once per light state by its kind
    (delegate/lights/registry.py): the GPU record of its family's array (the layout of
    delegate/lights/layout.py), the group kind its loop runs (lighting.py light_groups), its
    shadow request and whether its ShapingAPI can cut or tint an area light."""

    path: str
    kind: str                       # registry name: distant, sphere, rect, disk, cylinder
    family: str                     # the LightConstants array: distant, sphere, rect
    record: np.ndarray              # float32, the family's struct (layout.py)
    params: dict
    transform: np.ndarray
    shadow: ShadowAsk | None = None  # None: shadow:enable off
    area_shaping: bool = False
    notes: list[str] = field(default_factory=list)


def shadow_enabled(p: dict) -> bool:
    """Shadows: on by default (the ShadowAPI fallback), also without the API applied."""
    return bool(f_(p, "inputs:shadow:enable", True))


def diffuse_specular(p: dict) -> tuple[float, float]:
    return float(f_(p, "inputs:diffuse", 1.0)), float(f_(p, "inputs:specular", 1.0))


def dome_casts(light_prims) -> bool:
    """Whether a dome of the stage keeps ``inputs:shadow:enable`` on (the fallback): a dome
    with it off is unoccluded on the GL side (every dome-occlusion mode), as the reference
    renderer traces it."""
    domes = [p for p in light_prims or [] if p.type_name.startswith("DomeLight")
             and p.state is not None and p.state.visible]
    return not domes or any(shadow_enabled(p.state.params) for p in domes)
