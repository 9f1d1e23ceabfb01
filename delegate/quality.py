"""Quality presets of the GL path: ``hdfx render --quality draft|preview|final``.

Each preset is a set of RenderSettings values, chosen from the Pareto front of
``hdfx bench accuracy`` on the sample shot (README "Accuracy and cost": the table, the plot
and the figures behind each choice). Explicit flags given with ``--quality`` still win.
"""
from __future__ import annotations

from dataclasses import replace

PRESETS: dict[str, dict] = {
    # Fastest frames that still show every light, shadow and texture: no MSAA, hard PCF
    # shadows at 512, textures sized to the screen and capped at 256, a coarse dome, the
    # dome unoccluded (no grid to trace when geometry moves).
    "draft": {"samples": 1, "shadow_filter": "pcf", "shadow_resolution": 512,
              "texture_size": "auto", "texture_max_size": 256, "dome_resolution": 128,
              "dome_prefilter_samples": 16, "dome_occlusion": "none"},
    # Interactive look development: soft shadows at the automatic resolution, no MSAA,
    # textures sized to the screen, the dome occluded by the traced grid
    # (passes/dome_volume.py; README "Accuracy and cost" for the figures).
    "preview": {"samples": 1, "shadow_filter": "pcss", "shadow_resolution": None,
                "texture_size": "auto", "texture_max_size": None, "dome_resolution": 256,
                "dome_prefilter_samples": 32, "dome_occlusion": "volume"},
    # Frames to ship: 3 x 3 supersampling box-resolved like the reference's pixel filter and
    # no MSAA (on the sample shot closer than 4x MSAA, 2 x 2 with or without MSAA), shadow
    # maps at 8 texels a frame pixel, soft shadows, full textures, the full dome prefilter,
    # the dome occluded by the traced grid at 131k points x 128 directions (4x the points
    # and 2x the directions of the default: FLIP 0.156 -> 0.145 on the sample shot; a cold
    # trace of 16.8M rays, kept on disk, and 4x-8x the default's retrace on animated
    # frames). README "Accuracy and cost" for every figure and what it costs.
    "final": {"samples": 1, "supersample": 3, "shadow_texels": 8.0, "shadow_filter": "pcss",
              "shadow_resolution": None, "texture_size": "full", "texture_max_size": None,
              "dome_resolution": 512, "dome_prefilter_samples": 64,
              "dome_occlusion": "volume", "dome_volume_cells": 131072,
              "dome_volume_directions": 128},
}


def apply_preset(settings, name: str, keep: frozenset[str] = frozenset()):
    """``settings`` with preset ``name`` applied, except the fields in ``keep`` (given
    explicitly by the user)."""
    if name not in PRESETS:
        from hdfx.errors import HdfxError
        raise HdfxError(f"unknown quality preset {name!r}; one of {', '.join(PRESETS)}")
    values = {k: v for k, v in PRESETS[name].items() if k not in keep}
    return replace(settings, **values)


#: The documented error budget of each preset: the mean HDR-FLIP a preset may show against
#: the reference above the reference's own noise floor (seed against seed) on the small
#: per-light stages of tests/test_reference_vs_gl.py (one light type each, plane + ball,
#: plain and textured + normal-mapped). Set from the errors measured there (closing note of
#: issue 6) with a margin for llvmpipe/GPU differences; a GL change that breaks a light model
#: or a preset shows up as a budget overrun.
#: Measured there (llvmpipe, 96x72, reference 2 x 32 spp): the largest excess was draft 0.100
#: (textured sphere light), preview 0.082, final 0.078; the budgets add about 25 %.
FLIP_BUDGET: dict[str, float] = {"draft": 0.13, "preview": 0.11, "final": 0.10}
