"""RenderSettings.dome_specular_occlusion: the traced grid's specular visibility along the
reflection vector (passes/dome_volume.py, shaders/shadows.glsl dome_volume_visibility).

"glossy" (the default) reads a narrow lobe's visibility from the grid's order-2 coefficients
deconvolved from the clamped cosine; "cosine" reads every lobe through the cosine around r.
A glossy metal ball in an open box under a uniform dome, against the reference renderer:
the ball's reflection of the walls (which the reference, direct light only, sees black) and
of the open sky is closer with "glossy"."""
from __future__ import annotations

import numpy as np
import pytest

pxr = pytest.importorskip("pxr")

from hdfx.engine import Engine, RenderSettings  # noqa: E402
from hdfx.errors import HdfxError  # noqa: E402
from stages import mesh_quad as _mesh  # noqa: E402
from stages import preview_material_stage, reference_pair  # noqa: E402

W, H, SPP = 96, 72, 32


def _stage(tmp_path) -> str:
    from pxr import Sdf, UsdGeom, UsdLux, UsdShade

    path = tmp_path / "box.usda"
    st, walls, sh = preview_material_stage(path, (0.0, 1.1, 3.2), -14.0, 0.8)
    sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set((0.5, 0.5, 0.5))
    _mesh(st, "/Floor", [(-1.5, 0, -1.5), (-1.5, 0, 1.5), (1.5, 0, 1.5), (1.5, 0, -1.5)],
          walls)
    _mesh(st, "/Back", [(-1.5, 0, -1.5), (1.5, 0, -1.5), (1.5, 1.6, -1.5), (-1.5, 1.6, -1.5)],
          walls)
    _mesh(st, "/Left", [(-1.5, 0, -1.5), (-1.5, 1.6, -1.5), (-1.5, 1.6, 1.5), (-1.5, 0, 1.5)],
          walls)
    _mesh(st, "/Right", [(1.5, 0, -1.5), (1.5, 0, 1.5), (1.5, 1.6, 1.5), (1.5, 1.6, -1.5)],
          walls)
    metal = UsdShade.Material.Define(st, "/Looks/Metal")
    ms = UsdShade.Shader.Define(st, "/Looks/Metal/S")
    ms.CreateIdAttr("UsdPreviewSurface")
    ms.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set((0.9, 0.9, 0.9))
    ms.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(1.0)
    ms.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.28)
    metal.CreateSurfaceOutput().ConnectToSource(ms.ConnectableAPI(), "surface")
    ball = UsdGeom.Sphere.Define(st, "/Ball")
    ball.CreateRadiusAttr(0.45)
    ball.AddTranslateOp().Set((0.0, 0.45, 0.0))
    UsdShade.MaterialBindingAPI.Apply(ball.GetPrim()).Bind(metal)
    UsdLux.DomeLight.Define(st, "/Dome").CreateIntensityAttr(1.0)
    st.Save()
    return str(path)


def _gl(path, mode):
    eng = Engine(settings=RenderSettings(dome_specular_occlusion=mode))
    try:
        eng.open(path)
        f = eng.render(None, width=W, height=H, aovs=("color", "primId"))
        return f, eng.prim_id_map()
    finally:
        eng.close()


def test_glossy_specular_visibility_is_closer_to_the_reference_on_a_metal_ball(tmp_path):
    from hdfx.reference.metrics import Comparer

    path = _stage(tmp_path)
    reference, floor = reference_pair(path, W, H, SPP)
    assert reference[..., :3].mean() > 0.05         # a lit image, not black
    comparer = Comparer(reference)
    (glossy, paths), (cosine, _) = _gl(path, "glossy"), _gl(path, "cosine")
    # The ball: the pixels whose prim is the sphere (the same in both frames).
    ball = np.isin(glossy.aovs["primId"][..., 0],
                   [i for i, p in paths.items() if p == "/Ball"])
    assert ball.sum() > 200
    err = {}
    for name, f in (("glossy", glossy), ("cosine", cosine)):
        img = f.aovs["color"]
        d = (img[..., :3] - reference[..., :3])[ball]
        err[name] = (float(np.abs(d).mean()), comparer.errors(img).flip_mean)
    # On the ball: the mean absolute error of the reflection is smaller, the whole frame's
    # FLIP too (the walls and floor are rough: their lobes keep the cosine form).
    assert err["glossy"][0] < 0.85 * err["cosine"][0], (err, floor)
    assert err["glossy"][1] < err["cosine"][1], (err, floor)


def test_unknown_mode_is_refused():
    with pytest.raises(HdfxError, match="dome_specular_occlusion"):
        Engine(settings=RenderSettings(dome_specular_occlusion="sharp"))
