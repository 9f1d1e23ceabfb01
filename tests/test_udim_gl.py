"""``<UDIM>`` textures on the GL path: one 2D array layer per present tile, selected in the
shader from floor(st). Tiles are written with OpenImageIO in tmp_path with distinct colours;
a plate whose st spans several tiles is seen by an orthographic camera in unlit shading, so
each pixel shows the texel of the tile its st falls in (raw colour space: exact values)."""
from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade

from test_textures_gl import write_png

FALLBACK = (0.2, 0.4, 0.6)
RED, GREEN, BLUE, WHITE, YELLOW = ((255, 0, 0), (0, 255, 0), (0, 0, 255), (255, 255, 255),
                                   (255, 255, 0))


def solid(rgb, size=32):
    return np.tile(np.asarray(rgb, np.uint8), (size, size, 1))


def udim_stage(tmp_path, tiles: dict[int, np.ndarray], u_tiles=3, v_tiles=2, name="udim.usda",
               materials=1):
    """A plate of u_tiles x v_tiles scene units whose st runs 0..u_tiles, 0..v_tiles (one
    UDIM tile per scene unit), textured with ``tex.<UDIM>.png``; ``materials`` > 1 splits it
    into that many plates side by side, each with its own material using the same file."""
    for tile, img in tiles.items():
        write_png(tmp_path / f"tex.{tile}.png", img)
    p = tmp_path / name
    stage = Usd.Stage.CreateNew(str(p))
    w, h = float(u_tiles), float(v_tiles)
    for k in range(materials):
        mesh = UsdGeom.Mesh.Define(stage, f"/Plate{k}")
        y0 = -h / 2 + k * (h + 0.5)
        mesh.CreatePointsAttr([(-w / 2, y0, 0), (w / 2, y0, 0), (w / 2, y0 + h, 0),
                               (-w / 2, y0 + h, 0)])
        mesh.CreateFaceVertexCountsAttr([4])
        mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
        mesh.CreateSubdivisionSchemeAttr("none")
        st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                      UsdGeom.Tokens.vertex)
        st.Set([(0, 0), (w, 0), (w, h), (0, h)])
        mat = UsdShade.Material.Define(stage, f"/M{k}")
        ps = UsdShade.Shader.Define(stage, f"/M{k}/PS")
        ps.CreateIdAttr("UsdPreviewSurface")
        tex = UsdShade.Shader.Define(stage, f"/M{k}/Tex")
        tex.CreateIdAttr("UsdUVTexture")
        tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set("./tex.<UDIM>.png")
        tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("raw")
        tex.CreateInput("fallback", Sdf.ValueTypeNames.Float4).Set((*FALLBACK, 1.0))
        reader = UsdShade.Shader.Define(stage, f"/M{k}/St")
        reader.CreateIdAttr("UsdPrimvarReader_float2")
        reader.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("st")
        tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
            reader.CreateOutput("result", Sdf.ValueTypeNames.Float2))
        ps.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
            tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
        ps.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.3 + 0.1 * k)
        mat.CreateSurfaceOutput().ConnectToSource(ps.ConnectableAPI(), "surface")
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateProjectionAttr("orthographic")
    span = max(w, materials * h + (materials - 1) * 0.5)
    cam.CreateHorizontalApertureAttr(10.0 * span)
    cam.CreateVerticalApertureAttr(10.0 * span)
    cy = (materials - 1) * (h + 0.5) / 2
    cam.AddTranslateOp().Set(Gf.Vec3d(0, cy, 10))
    stage.GetRootLayer().Save()
    return p


def render(make_engine, stage, size):
    engine = make_engine(stage, samples=1, shading="unlit", color_target="f4")
    f = engine.render(None, camera="/cam", width=size, height=size)
    return engine, f.aovs["color"][..., :3]


def quadrants(size=32):
    """Tile 1001's own image: top-left red, top-right green, bottom-left blue, bottom-right
    white (as stored: row 0 is the top)."""
    q = np.array([[RED, GREEN], [BLUE, WHITE]], np.uint8)
    return np.repeat(np.repeat(q, size // 2, axis=0), size // 2, axis=1)


def test_tiles_land_where_st_falls_and_a_missing_tile_gives_the_fallback(make_engine,
                                                                         tmp_path):
    # Tiles 1001 (quadrants), 1002 green, 1011 blue, 1012 white (smaller: resized to the
    # common size), 1013 yellow; 1003 is missing.
    tiles = {1001: quadrants(), 1002: solid(GREEN), 1011: solid(BLUE), 1012: solid(WHITE, 8),
             1013: solid(YELLOW)}
    engine, c = render(make_engine, udim_stage(tmp_path, tiles), size=60)
    assert np.isfinite(c).all()
    # 60 px over 3 units: 20 px per tile (the plate is 3 x 2 units, centred: rows 10..50).
    # Pixel (row, col) -> st u = col / 20, v = (50 - row) / 20.

    def at(u, v):
        return c[int(50 - v * 20), int(u * 20)]

    # Tile 1001 (u 0..1, v 0..1) shows its own quadrants the right way up.
    assert np.allclose(at(0.25, 0.75), (1, 0, 0), atol=2e-3)
    assert np.allclose(at(0.75, 0.75), (0, 1, 0), atol=2e-3)
    assert np.allclose(at(0.25, 0.25), (0, 0, 1), atol=2e-3)
    assert np.allclose(at(0.75, 0.25), (1, 1, 1), atol=2e-3)
    assert np.allclose(at(1.5, 0.5), (0, 1, 0), atol=2e-3)       # 1002
    assert np.allclose(at(2.5, 0.5), FALLBACK, atol=2e-3)        # 1003 missing
    assert np.allclose(at(0.5, 1.5), (0, 0, 1), atol=2e-3)       # 1011
    assert np.allclose(at(1.5, 1.5), (1, 1, 1), atol=2e-3)       # 1012 (8x8 -> 32x32)
    assert np.allclose(at(2.5, 1.5), (1, 1, 0), atol=2e-3)       # 1013
    # Clamped inside each tile: the texel next to a tile seam is that tile's own colour.
    assert np.allclose(at(1.97, 0.5), (0, 1, 0), atol=2e-3)
    assert np.allclose(at(2.03, 1.5), (1, 1, 0), atol=2e-3)
    assert not any("UDIM" in w for w in engine.warnings)


def test_minified_tiles_stay_their_own_colour(make_engine, tmp_path):
    """Mip-mapping is per layer: at about 3 px per tile (a 32-texel tile minified ~10x),
    tile interiors keep their colour instead of blending with the neighbouring tiles."""
    tiles = {1001: solid(RED), 1002: solid(GREEN), 1003: solid(BLUE), 1011: solid(WHITE),
             1012: solid(YELLOW), 1013: solid(RED)}
    _, c = render(make_engine, udim_stage(tmp_path, tiles), size=10)
    # 10 px over 3 units (0.3 per pixel); the plate's v runs 0..2 over y -1..1, the image
    # covers y -1.5..1.5.
    expected = {(0, 0): RED, (1, 0): GREEN, (2, 0): BLUE, (0, 1): WHITE, (1, 1): YELLOW,
                (2, 1): RED}
    checked = 0
    for row in range(10):
        for col in range(10):
            u, v = (col + 0.5) * 0.3, 2.5 - (row + 0.5) * 0.3
            if not (0 < u < 3 and 0 < v < 2):
                continue
            fu, fv = u - np.floor(u), v - np.floor(v)
            if min(fu, 1 - fu, fv, 1 - fv) < 0.16:       # the pixel's footprint spans a seam
                continue
            want = np.asarray(expected[(int(u), int(v))], float) / 255
            assert np.allclose(c[row, col], want, atol=2e-3), (row, col, c[row, col], want)
            checked += 1
    assert checked >= 6


def test_udim_is_uploaded_once_and_shared(make_engine, tmp_path):
    tiles = {1001: solid(RED), 1002: solid(GREEN)}
    engine = make_engine(udim_stage(tmp_path, tiles, u_tiles=2, v_tiles=1, materials=2),
                         samples=1, shading="unlit", color_target="f4")
    f = engine.render(None, camera="/cam", width=40, height=40)
    assert f.rebuilt["textures"] == 1
    assert np.isfinite(f.aovs["color"]).all()


def test_udim_without_any_tile_warns_and_uses_the_fallback(make_engine, tmp_path):
    engine, c = render(make_engine, udim_stage(tmp_path, {}), size=30)
    assert np.allclose(c[15, 15], FALLBACK, atol=2e-3)
    assert sum("UDIM" in w and "/M0/Tex" in w for w in engine.warnings) == 1


def test_udim_flag_is_in_the_shader_key(tmp_path):
    from hdfx.materials.effect import LightConfig, effect_defines, surface_features
    from hdfx.materials.network import InputValue, MaterialNetwork, TextureNode, default_inputs

    def net(path):
        tex = TextureNode(prim_path="/M/T", asset_path=path, anchor=None)
        inputs = dict(default_inputs())
        inputs["diffuseColor"] = InputValue(kind="texture", texture=tex, channel="rgb")
        return MaterialNetwork(path="/M", surface="UsdPreviewSurface",
                               inputs=tuple(sorted(inputs.items())))

    keys = [effect_defines(surface_features(net(p)), LightConfig(), ("color",), False)
            for p in ("a.png", "a.<UDIM>.png")]
    assert ("TEX0_KIND", 1) in keys[0] and ("TEX0_KIND", 2) in keys[1]


@pytest.mark.parametrize("tiles,mask", [((1001,), (1, 0, 0, 0)),
                                        ((1001, 1033, 1100), (1, 1 << 0, 0, 1 << 3))])
def test_udim_mask_bits(tiles, mask):
    from hdfx.materials.effect import udim_mask

    # tile 1033 -> bit 32 (word 1, bit 0); tile 1100 -> bit 99 (word 3, bit 3)
    assert udim_mask(tiles) == mask
