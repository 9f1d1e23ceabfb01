"""The light kinds, found by USD type name: one module each (distant, sphere, rect, disk,
cylinder, dome), every module owning its GPU record packing (``model``), its shadow
request (LightModel.shadow) and its reference emitter (``emitter``), with a pointer to its
numpy twin in its docstring. The GL packer (passes/lighting.py pack_lights) and the
reference renderer (reference/emitters.py build_emitters) both dispatch through
:func:`kind_of` instead of chains of type-name tests."""
from __future__ import annotations

from types import ModuleType

from hdfx.lights import cylinder, disk, distant, dome, rect, sphere

KINDS: tuple[ModuleType, ...] = (distant, sphere, rect, disk, cylinder, dome)
BY_TYPE: dict[str, ModuleType] = {t: k for k in KINDS for t in k.TYPE_NAMES}


def kind_of(type_name: str) -> ModuleType | None:
    """The module of a USD light type, or None for a type no renderer path shades yet."""
    return BY_TYPE.get(type_name)


def model_of(light, notes: list[str]):
    """The typed model of a light prim (None for domes and unsupported types), built once
    per light state (the prim's state object is replaced whenever sync changes it)."""
    kind = kind_of(light.type_name)
    if kind is None or kind.model is None:
        return None
    cached = getattr(light, "_hdfx_model", None)
    if cached is not None and cached[0] is light.state:
        notes.extend(cached[1].notes)
        return cached[1]
    own: list[str] = []
    m = kind.model(light, own)
    m.notes = own
    notes.extend(own)
    try:
        light._hdfx_model = (light.state, m)
    except AttributeError:          # slotted prims: no cache, built per pack
        pass
    return m
