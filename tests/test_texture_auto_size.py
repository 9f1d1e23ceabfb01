"""RenderSettings.texture_size = "auto": each texture is uploaded at the power of two at or
above the largest screen size it is seen at over the frame range (>= 64 px, never above the
file, under the explicit cap), decided once per range so camera motion does not re-upload."""
from __future__ import annotations

import math

import numpy as np
import OpenImageIO as oiio
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

FOCAL, H_AP, WIDTH = 50.0, 20.0, 200
TEX = 1024


def write_texture(path) -> None:
    rng = np.random.default_rng(3)
    px = (rng.random((TEX, TEX, 3)) * 255).astype(np.uint8)
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(TEX, TEX, 3, "uint8"))
    out.write_image(px)
    out.close()


def textured_quad_stage(tmp_path, name, distances: dict[float, float]) -> str:
    """A 2x2 quad at the origin facing +Z, textured once over its st range, seen by a
    perspective camera on +Z at ``distances`` (time -> distance)."""
    tex = tmp_path / "checker.png"
    if not tex.exists():
        write_texture(tex)
    p = tmp_path / name
    stage = Usd.Stage.CreateNew(str(p))
    m = UsdGeom.Mesh.Define(stage, "/Quad")
    m.CreatePointsAttr([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)])
    m.CreateFaceVertexCountsAttr([4])
    m.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    m.CreateSubdivisionSchemeAttr("none")
    st = UsdGeom.PrimvarsAPI(m).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                               UsdGeom.Tokens.vertex)
    st.Set([(0, 0), (1, 0), (1, 1), (0, 1)])
    mat = UsdShade.Material.Define(stage, "/M")
    ps = UsdShade.Shader.Define(stage, "/M/PS")
    ps.CreateIdAttr("UsdPreviewSurface")
    tx = UsdShade.Shader.Define(stage, "/M/Tex")
    tx.CreateIdAttr("UsdUVTexture")
    tx.CreateInput("file", Sdf.ValueTypeNames.Asset).Set("checker.png")
    rd = UsdShade.Shader.Define(stage, "/M/St")
    rd.CreateIdAttr("UsdPrimvarReader_float2")
    rd.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("st")
    tx.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
        rd.CreateOutput("result", Sdf.ValueTypeNames.Float2))
    ps.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
        tx.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
    mat.CreateSurfaceOutput().ConnectToSource(ps.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(m.GetPrim()).Bind(mat)
    UsdLux.DistantLight.Define(stage, "/Sun").CreateIntensityAttr(3.0)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateFocalLengthAttr(FOCAL)
    cam.CreateHorizontalApertureAttr(H_AP)
    cam.CreateVerticalApertureAttr(H_AP)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.01, 1000.0))
    op = cam.AddTranslateOp()
    for t, d in distances.items():
        op.Set(Gf.Vec3d(0, 0, d), t)
    stage.SetStartTimeCode(min(distances))
    stage.SetEndTimeCode(max(distances))
    stage.GetRootLayer().Save()
    return str(p)


def expected_size(distance: float) -> int:
    """The quad's on-screen width: 2 units at ``distance`` through a pinhole of focal
    length FOCAL over the aperture H_AP spread on WIDTH pixels; then the power of two."""
    px = 2.0 / distance * FOCAL / H_AP * WIDTH
    return min(TEX, max(64, 2 ** math.ceil(math.log2(px))))


def uploads(engine) -> list[tuple[int, int]]:
    return [rec["texture"].size for rec in engine.registry._texture_files.values()
            if rec.get("texture") is not None]


def render_range(make_engine, path, times, **kw):
    e = make_engine(path, samples=1, texture_size="auto", **kw)
    e.prepare_range(times, camera="/cam", width=WIDTH)
    frames = [e.render(t, camera="/cam", width=WIDTH) for t in times]
    return e, frames


@pytest.mark.parametrize("distance", [100.0, 3.0, 0.8])
def test_upload_follows_the_screen_size(make_engine, tmp_path, distance):
    path = textured_quad_stage(tmp_path, f"d{distance}.usda", {1.0: distance})
    e, frames = render_range(make_engine, path, [1.0])
    size = expected_size(distance)
    assert uploads(e) == [(size, size)]
    assert frames[0].rebuilt["textures"] == 1
    if distance == 100.0:
        assert size == 64                     # ~10 px on screen: the 64 px floor
    if distance == 0.8:
        assert size == TEX                    # larger than the file: the file itself


def test_full_mode_keeps_the_file_size(make_engine, tmp_path):
    path = textured_quad_stage(tmp_path, "full.usda", {1.0: 100.0})
    e = make_engine(path, samples=1)
    e.prepare_range([1.0], camera="/cam", width=WIDTH)
    e.render(1.0, camera="/cam", width=WIDTH)
    assert uploads(e) == [(TEX, TEX)]


def test_explicit_cap_applies_on_top(make_engine, tmp_path):
    path = textured_quad_stage(tmp_path, "cap.usda", {1.0: 0.8})
    e, _ = render_range(make_engine, path, [1.0], texture_max_size=128)
    assert uploads(e) == [(128, 128)]


def test_camera_motion_within_the_range_does_not_reupload(make_engine, tmp_path):
    # The camera moves in from 100 to 3 units: the size of the nearest frame, uploaded once.
    path = textured_quad_stage(tmp_path, "move.usda", {1.0: 100.0, 5.0: 3.0})
    times = [1.0, 2.0, 3.0, 4.0, 5.0]
    e, frames = render_range(make_engine, path, times)
    size = expected_size(3.0)
    assert size > 64
    assert uploads(e) == [(size, size)]
    assert [f.rebuilt["textures"] for f in frames] == [1, 0, 0, 0, 0]


def test_off_screen_texture_gets_the_floor(make_engine, tmp_path):
    # The camera looks away (+Z axis, quad behind it): never seen, 64 px.
    path = textured_quad_stage(tmp_path, "away.usda", {1.0: -5.0})
    e, _ = render_range(make_engine, path, [1.0])
    assert uploads(e) == [(64, 64)]
