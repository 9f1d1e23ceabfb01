"""Specular anti-aliasing (RenderSettings.specular_aa, shaders/material_inputs.glsl): each GGX
lobe's alpha^2 widened by the shading normal's screen-space variance (Tokuyoshi & Kaplanyan
2021, projected-space NDF filtering: 2 sigma^2 (|dn/dx|^2 + |dn/dy|^2), sigma^2 = 1/(2 pi),
clamped at kappa = 0.18).

Checked on GL against that closed form evaluated in numpy from GL's own shading normals (the
normal AOV, differenced over each 2x2 quad as the fragment derivatives are): the roughness the
G-buffer stores is the widened one; on a flat plane (no normal variation) the lobe and the
frame are unchanged; on a curved glossy ball (roughness 0.2) the frame comes closer to the same
frame supersampled 8x8 (GL against GL: the pixel average the reference converges to). Against
the reference itself on the sample shot "on" measures worse (README "Accuracy and cost"), so
it is not the default.
"""
from __future__ import annotations

import numpy as np
import pytest

SIGMA2, KAPPA = 1.0 / (2.0 * np.pi), 0.18


def _stage(tmp_path, shape: str, roughness: float) -> str:
    geom = ('def Sphere "Ball" (prepend apiSchemas = ["MaterialBindingAPI"])\n{\n'
            '    double radius = 1\n    rel material:binding = </Looks/Glossy>\n}\n'
            if shape == "ball" else
            'def Mesh "Plane" (prepend apiSchemas = ["MaterialBindingAPI"])\n{\n'
            '    int[] faceVertexCounts = [4]\n    int[] faceVertexIndices = [0, 1, 2, 3]\n'
            '    point3f[] points = [(-3, -3, 0), (3, -3, 0), (3, 3, 0), (-3, 3, 0)]\n'
            '    normal3f[] normals = [(0, 0, 1), (0, 0, 1), (0, 0, 1), (0, 0, 1)] '
            '(interpolation = "vertex")\n    rel material:binding = </Looks/Glossy>\n}\n')
    text = f"""#usda 1.0
(
    upAxis = "Y"
)
{geom}
def Camera "main_cam"
{{
    float focalLength = 35
    float horizontalAperture = 24
    float verticalAperture = 24
    double3 xformOp:translate = (0, 0, 6)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
def SphereLight "Key"
{{
    float inputs:intensity = 400
    float inputs:radius = 0.02
    double3 xformOp:translate = (1.2, 1.0, 5)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
def Scope "Looks"
{{
    def Material "Glossy"
    {{
        token outputs:surface.connect = </Looks/Glossy/S.outputs:surface>
        def Shader "S"
        {{
            uniform token info:id = "UsdPreviewSurface"
            color3f inputs:diffuseColor = (0.05, 0.05, 0.05)
            float inputs:roughness = {roughness}
            float inputs:metallic = 0
            token outputs:surface
        }}
    }}
}}
"""
    path = tmp_path / f"{shape}_{roughness:g}.usda"
    path.write_text(text)
    return str(path)


def _render(make_engine, stage, mode, size=64):
    eng = make_engine(stage, samples=1, specular_aa=mode, shading_path="deferred")
    f = eng.render(None, camera="/main_cam", width=size, height=size,
                   aovs=("color", "normal", "primId"))
    (targets,) = [t for t in eng.registry._render_targets.values() if "gbuffer" in t]
    tex = targets["gbuffer"]["textures"][1]
    words = np.frombuffer(tex.read(), np.uint32).reshape(size, size, 4)[::-1]
    rough = (words[..., 3] >> 16).astype(np.uint16).view(np.float16).astype(np.float64)
    return f.aovs, rough


def _kernel(normals: np.ndarray) -> np.ndarray:
    """The published kernel from the normal AOV differenced over each 2x2 quad (image rows
    top-down; quads start at even GL rows/columns = even columns and, for an even height,
    even image rows). Returns per quad the (top, bottom) row choices' kernels as a range."""
    n = normals.astype(np.float64)
    h, w = n.shape[:2]
    q = n.reshape(h // 2, 2, w // 2, 2, 3)
    dx = q[:, :, :, 1] - q[:, :, :, 0]          # per quad row: (h/2, 2, w/2, 3)
    dy = q[:, 0] - q[:, 1]                      # per quad column (GL y is up)
    kx = (dx * dx).sum(-1)                      # (h/2, 2, w/2)
    ky = (dy * dy).sum(-1)                      # (h/2, w/2, 2)
    lo = 2 * SIGMA2 * (kx.min(1) + ky.min(-1))
    hi = 2 * SIGMA2 * (kx.max(1) + ky.max(-1))
    return np.minimum(lo, KAPPA), np.minimum(hi, KAPPA)


def test_gbuffer_roughness_is_the_published_widening(make_engine, tmp_path):
    r0 = 0.2
    stage = _stage(tmp_path, "ball", r0)
    aovs, rough = _render(make_engine, stage, "on")
    _, rough_off = _render(make_engine, stage, "off")
    ball = aovs["primId"][..., 0] >= 0 if aovs["primId"].ndim == 3 else aovs["primId"] >= 0
    h, w = ball.shape
    whole = ball.reshape(h // 2, 2, w // 2, 2).all((1, 3))   # quads wholly on the ball
    lo, hi = _kernel(aovs["normal"])
    got = rough.reshape(h // 2, 2, w // 2, 2)[:, 0, :, 0] ** 4 - r0 ** 4
    off = rough_off.reshape(h // 2, 2, w // 2, 2)[:, 0, :, 0]
    assert whole.sum() > 150
    np.testing.assert_allclose(off[whole], r0, atol=2e-4)     # off: the authored roughness
    inside = whole & (hi < KAPPA)
    assert inside.sum() > 100
    tol = 0.03 * hi[inside] + 2e-4                            # half floats in the G-buffer
    ok = (got[inside] >= lo[inside] - tol) & (got[inside] <= hi[inside] + tol)
    mid = 0.5 * (lo[inside] + hi[inside])
    # Quads astride a triangle edge differ (GL differences each triangle's own fragments,
    # helpers included; the AOV holds the neighbour's): most quads within the bracket, the
    # median on the closed form (a kernel twice or half as wide would be off by 2x).
    assert ok.mean() > 0.75, ok.mean()
    assert 0.95 < np.median(got[inside] / mid) < 1.05
    # The widening is large (about twice the authored alpha^2 over the ball), and never
    # beyond the clamp.
    assert np.median(got[inside]) > 1.5 * r0 ** 4
    assert got[whole].max() <= KAPPA + 2e-3


def test_flat_plane_unchanged(make_engine, tmp_path):
    stage = _stage(tmp_path, "plane", 0.1)
    on, rough_on = _render(make_engine, stage, "on")
    off, rough_off = _render(make_engine, stage, "off")
    lit = on["color"][..., :3].sum(-1) > 0
    assert lit.mean() > 0.9
    np.testing.assert_array_equal(rough_on, rough_off)
    np.testing.assert_allclose(on["color"], off["color"], rtol=1e-6, atol=1e-7)


def test_ball_highlight_against_supersampling(make_engine, tmp_path):
    """A glossy ball (roughness 0.2) under a small sphere light, 48 px: against the same
    frame rendered at 8x8 the resolution and box-filtered (what the reference's pixel
    average converges to), specular_aa "on" brings the highlight's energy and the L1 error
    closer. (At roughness 0.1 the two are level, at 0.05 "on" is 28 % too bright where "off"
    is 6 % dark, at 0.3 both are within 1 %: README "Accuracy and cost".)"""
    stage = _stage(tmp_path, "ball", 0.2)
    on, _ = _render(make_engine, stage, "on", size=48)
    off, _ = _render(make_engine, stage, "off", size=48)
    ss, _ = _render(make_engine, stage, "off", size=384)
    truth = ss["color"][..., :3].reshape(48, 8, 48, 8, 3).mean((1, 3)).sum(-1)
    y_on, y_off = on["color"][..., :3].sum(-1), off["color"][..., :3].sum(-1)
    e_on = np.abs(y_on - truth).sum() / truth.sum()
    e_off = np.abs(y_off - truth).sum() / truth.sum()
    assert abs(y_on.sum() / truth.sum() - 1.0) < 0.05
    assert abs(y_off.sum() / truth.sum() - 1.0) > 0.07       # the point-sampled highlight
    assert e_on < 0.7 * e_off, (e_on, e_off)
    assert y_on.max() < y_off.max()                           # a lower, wider peak


def test_forward_effect_widens_as_the_gbuffer_does(make_engine, tmp_path):
    """One library (material_inputs.glsl): the forward effect's frame with specular_aa on
    matches the deferred one, and differs from its own frame without it."""
    stage = _stage(tmp_path, "ball", 0.2)
    frames = {}
    for path in ("forward", "deferred"):
        for mode in ("off", "on"):
            eng = make_engine(stage, samples=1, specular_aa=mode, shading_path=path)
            frames[path, mode] = eng.render(None, camera="/main_cam", width=48,
                                            height=48).aovs["color"][..., :3].astype(float)
    def l1(a, b):
        return np.abs(a - b).sum() / np.abs(b).sum()
    change = l1(frames["forward", "on"], frames["forward", "off"])
    assert change > 0.05
    assert l1(frames["forward", "on"], frames["deferred", "on"]) < 0.1 * change
