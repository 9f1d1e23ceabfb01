"""DomeLight / DomeLight_1: image-based lighting (materials/environment.py is the numpy twin
and the prefilter; lighting.py DomePacking packs its rows of LightConstants, layout
u_dome_*); no record of its own in the light arrays and no shadow request (its occlusion is
passes/ao_pass.py or passes/dome_shadows.py). Reference emitter: :func:`emitter`."""
from __future__ import annotations

TYPE_NAMES = ("DomeLight", "DomeLight_1")
FAMILY = "dome"
model = None      # domes are summed by lighting.py _collect_domes


def emitter(light, L, norm: bool, common: dict, environment_of=None, **_):
    from hdfx.reference.emitters import Emitter

    env = environment_of(light) if environment_of is not None else None
    return [Emitter(kind="dome", radiance=L, environment=env, **common)]
