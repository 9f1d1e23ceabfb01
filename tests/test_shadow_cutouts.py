"""Cut-outs in shadow maps: a card of the masked opacity class (a checker opacity texture
through a UsdTransform2d, opacityThreshold 0.5) casts the shadow of its holes onto a floor,
for every kind of map (distant, sphere/spot omni and cone maps, rect/disk area maps, the
dome's shadow-map directions), matched against the reference renderer's exactly traced
shadow rays; opaque-only scenes keep the plain depth-only program and their maps."""
from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

W = H = 192
CARD_Y = 1.2          # the card's height over the floor
CELLS = 4             # checker cells per side of the texture, doubled by the UsdTransform2d


def _write_texture(path, pixels):
    import OpenImageIO as oiio

    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2],
                                       "uint8"))
    out.write_image(pixels)
    out.close()


def _quad(st, path, half, y, material):
    m = UsdGeom.Mesh.Define(st, path)
    m.CreatePointsAttr([(-half, y, half), (half, y, half), (half, y, -half), (-half, y, -half)])
    m.CreateFaceVertexCountsAttr([4])
    m.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    m.CreateSubdivisionSchemeAttr("none")
    m.CreateDoubleSidedAttr(True)
    pv = UsdGeom.PrimvarsAPI(m).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                              UsdGeom.Tokens.vertex)
    pv.Set([(0, 0), (1, 0), (1, 1), (0, 1)])
    UsdShade.MaterialBindingAPI.Apply(m.GetPrim()).Bind(material)


def _material(st, path, tex=None, threshold=0.0, primvar=None):
    mat = UsdShade.Material.Define(st, path)
    sh = UsdShade.Shader.Define(st, path + "/S")
    sh.CreateIdAttr("UsdPreviewSurface")
    sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set((0.8, 0.8, 0.8))
    sh.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(1.0)
    if primvar is not None:
        reader = UsdShade.Shader.Define(st, path + "/op")
        reader.CreateIdAttr("UsdPrimvarReader_float")
        reader.CreateInput("varname", Sdf.ValueTypeNames.Token).Set(primvar)
        out = reader.CreateOutput("result", Sdf.ValueTypeNames.Float)
        sh.CreateInput("opacity", Sdf.ValueTypeNames.Float).ConnectToSource(out)
        sh.CreateInput("opacityThreshold", Sdf.ValueTypeNames.Float).Set(threshold)
    if tex is not None:
        reader = UsdShade.Shader.Define(st, path + "/st")
        reader.CreateIdAttr("UsdPrimvarReader_float2")
        reader.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("st")
        xf = UsdShade.Shader.Define(st, path + "/xf")
        xf.CreateIdAttr("UsdTransform2d")
        xf.CreateInput("in", Sdf.ValueTypeNames.Float2).ConnectToSource(
            reader.ConnectableAPI(), "result")
        xf.CreateInput("scale", Sdf.ValueTypeNames.Float2).Set((2.0, 2.0))
        t = UsdShade.Shader.Define(st, path + "/tex")
        t.CreateIdAttr("UsdUVTexture")
        t.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(str(tex))
        t.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("repeat")
        t.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("repeat")
        t.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(xf.ConnectableAPI(),
                                                                       "result")
        t.CreateOutput("r", Sdf.ValueTypeNames.Float)
        sh.CreateInput("opacity", Sdf.ValueTypeNames.Float).ConnectToSource(
            t.ConnectableAPI(), "r")
        sh.CreateInput("opacityThreshold", Sdf.ValueTypeNames.Float).Set(threshold)
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    return mat


def _light(st, kind):
    """A near-hard light up and to the left, tilted towards the card, so that the card's
    shadow falls beside it (floor x = 1.43 x_card + 1.29 for the local lights, x_card + 1.43
    for the distant one; the card covers |x| <= 0.5)."""
    if kind == "dome":
        li = UsdLux.DomeLight.Define(st, "/L")
        li.CreateIntensityAttr(1.0)
        return li
    if kind == "distant":
        li = UsdLux.DistantLight.Define(st, "/L")
        li.CreateAngleAttr(0.0)
        li.AddRotateZOp().Set(50.0)
        li.AddRotateXOp().Set(-90.0)      # -Z turned down, then towards +X
        li.CreateIntensityAttr(2.0)
        return li
    if kind in ("sphere", "spot"):
        li = UsdLux.SphereLight.Define(st, "/L")
        li.CreateRadiusAttr(0.01)
        li.CreateTreatAsPointAttr(True)
        if kind == "spot":
            UsdLux.ShapingAPI.Apply(li.GetPrim()).CreateShapingConeAngleAttr(40.0)
    elif kind == "rect":
        li = UsdLux.RectLight.Define(st, "/L")
        li.CreateWidthAttr(0.1)
        li.CreateHeightAttr(0.1)
    else:
        li = UsdLux.DiskLight.Define(st, "/L")
        li.CreateRadiusAttr(0.05)
    li.AddTranslateOp().Set(Gf.Vec3d(-3.0, 4.0, 0.0))
    li.AddRotateZOp().Set(47.0)           # -Z (the emitting side) aimed at the card
    li.AddRotateXOp().Set(-90.0)
    li.CreateNormalizeAttr(True)
    li.CreateIntensityAttr(40.0)
    return li


def stage(tmp_path, kind, masked=True, card=True, name=None, primvar=None):
    tex = tmp_path / "checker.png"
    if not tex.exists():
        n = 64
        yy, xx = np.mgrid[0:n, 0:n]
        check = (((xx // (n // CELLS)) + (yy // (n // CELLS))) % 2).astype(np.uint8) * 255
        _write_texture(tex, np.repeat(check[..., None], 3, axis=2))
    path = tmp_path / (name or f"{kind}_{masked}_{card}.usda")
    st = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(st, "Y")
    cam = UsdGeom.Camera.Define(st, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(50.0)
    cam.CreateVerticalApertureAttr(50.0)
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 5, 0))
    cam.AddRotateXOp().Set(-90.0)
    floor = _material(st, "/Looks/Floor")
    _quad(st, "/Floor", 2.5, 0.0, floor)
    if card and primvar:
        # Opacity from a primvar reader of ``primvar``: a ramp 0 -> 1 across x, so the half
        # x > 0 casts.
        cut = _material(st, "/Looks/Card", None, 0.5, primvar=primvar)
        _quad(st, "/Card", 0.5, CARD_Y, cut)
        UsdGeom.PrimvarsAPI(st.GetPrimAtPath("/Card")).CreatePrimvar(
            primvar, Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex).Set(
            [0.0, 1.0, 1.0, 0.0])
    elif card:
        cut = _material(st, "/Looks/Card", tex if masked else None, 0.5)
        _quad(st, "/Card", 0.5, CARD_Y, cut)
    light = _light(st, kind)
    UsdLux.ShadowAPI.Apply(light.GetPrim()).CreateShadowEnableAttr(True)
    st.GetRootLayer().Save()
    return str(path)


SETTINGS = dict(samples=1, shadow_resolution=1024, shadow_filter="pcf")
_REF: dict = {}


def _gl(path, size=W, **kw):
    from hdfx.engine import Engine, RenderSettings

    eng = Engine(settings=RenderSettings(**dict(SETTINGS, **kw)))
    eng.open(path)
    frame = eng.render(None, camera="/cam", width=size, height=size)
    img = frame.aovs["color"][..., :3]
    used = set(eng.shadow_pass.programs_used)
    programs = set(eng.registry.programs)
    draws = frame.counters.get("shadow_masked_draws", 0)
    eng.close()
    return img.astype(np.float64), used, programs, draws


def _reference(path, spp=4, size=W):
    if path not in _REF:
        from hdfx.engine import Engine, RenderSettings
        from hdfx.reference.integrator import ReferenceRenderer

        eng = Engine(settings=RenderSettings(**SETTINGS))
        eng.open(path)
        _REF[path] = ReferenceRenderer(eng).render(None, camera="/cam", width=size, height=size,
                                                   spp=spp, seed=3).aovs["color"][..., :3]
        eng.close()
    return _REF[path].astype(np.float64)


def _shadow_mask(img, lit):
    """Lit pixels (at least 5% of the brightest) at less than half their unshadowed (no
    card) luminance."""
    y, lum = img.mean(axis=-1), lit.mean(axis=-1)
    return (lum > 0.05 * lum.max()) & (y < 0.5 * lum)


def _near_edge(mask, r=2):
    """Pixels within r of a pixel of the other value (the mask's edges, r px wide)."""
    pad = np.pad(mask, r, mode="edge")
    any_on = np.zeros_like(mask)
    all_on = np.ones_like(mask)
    for dy in range(2 * r + 1):
        for dx in range(2 * r + 1):
            win = pad[dy:dy + mask.shape[0], dx:dx + mask.shape[1]]
            any_on |= win
            all_on &= win
    return any_on & ~all_on


def _cells(mask, n=2 * CELLS):
    """The shadow's n x n checker cells sampled at their centres, over the mask's bounding
    box (the card's footprint: its corner cells are shadowed)."""
    ys, xs = np.nonzero(mask)
    cy = ys.min() + (np.arange(n) + 0.5) / n * (ys.max() + 1 - ys.min())
    cx = xs.min() + (np.arange(n) + 0.5) / n * (xs.max() + 1 - xs.min())
    return mask[cy.astype(int)[:, None], cx.astype(int)[None, :]]


@pytest.mark.parametrize("kind", ["distant", "sphere", "spot", "rect", "disk"])
def test_cutout_shadow_matches_the_reference(tmp_path_factory, kind):
    pytest.importorskip("embreex")
    from hdfx.passes.shadow_pass import DEPTH_KEY

    tmp = tmp_path_factory.mktemp(f"cut_{kind}")
    masked, bare = stage(tmp, kind), stage(tmp, kind, card=False)
    img, used, _programs, draws = _gl(masked)
    lit = _gl(bare)[0]
    gl_mask = _shadow_mask(img, lit)
    ref_mask = _shadow_mask(_reference(masked), _reference(bare))
    assert ref_mask.sum() > 400 and gl_mask.sum() > 400
    # The holes where the reference has them: the same cells of the 8 x 8 checker shadowed,
    # half of them (a solid card would shadow all 64).
    ref_cells, gl_cells = _cells(ref_mask), _cells(gl_mask)
    assert ref_cells.sum() == 32 and (ref_cells[0, 0] ^ ref_cells[0, 1])
    assert np.array_equal(gl_cells, ref_cells), (kind, gl_cells.astype(int))
    if kind in ("distant", "sphere", "spot"):
        # Pixel for pixel: where the two disagree, it is within one pixel (about one texel
        # of the map, one eighth of a checker cell) of an edge of the reference's mask.
        diff = gl_mask != ref_mask
        assert not (diff & ~_near_edge(ref_mask, 1)).any(), (kind, int(diff.sum()))
        assert diff.sum() < 0.4 * ref_mask.sum(), (kind, int(diff.sum()))
    # Only the card's item used the alpha-tested program; the floor the plain one.
    masked_keys = [k for k in used if ("OPACITY_MASKED", True) in k.defines]
    assert DEPTH_KEY in used and len(masked_keys) == 1 and draws >= 1
    assert ("OPACITY_SRC", 1) in masked_keys[0].defines      # read from the texture


def test_primvar_reader_opacity_cuts_the_shadow(tmp_path):
    """Opacity from a UsdPrimvarReader_float (a vertex ramp across the card, threshold 0.5):
    only its half at x > 0 casts - displayOpacity as in the reference (within a pixel of its
    edges), a generic primvar stream exactly as displayOpacity. Such meshes are drawn as
    translucent ones, which cast nothing; a masked material casts its cut-out."""
    pytest.importorskip("embreex")
    bare = stage(tmp_path, "distant", card=False)
    lit = _gl(bare)[0]
    full = _shadow_mask(_gl(stage(tmp_path, "distant", masked=False))[0], lit)
    masks, srcs = {}, {}
    for pv in ("displayOpacity", "cutout"):
        img, used, _programs, draws = _gl(stage(tmp_path, "distant", primvar=pv,
                                                name=f"{pv}.usda"))
        masks[pv] = _shadow_mask(img, lit)
        keys = [k for k in used if ("OPACITY_MASKED", True) in k.defines]
        assert len(keys) == 1 and draws >= 1
        srcs[pv] = dict(keys[0].defines)["OPACITY_SRC"]
    assert set(srcs.values()) == {4}                      # SRC_PRIMVAR: a primvar stream
    ref_mask = _shadow_mask(_reference(str(tmp_path / "displayOpacity.usda")),
                            _reference(bare))
    assert 0.4 < ref_mask.sum() / full.sum() < 0.6        # half the card's shadow
    diff = masks["displayOpacity"] != ref_mask
    assert not (diff & ~_near_edge(ref_mask, 1)).any(), int(diff.sum())
    assert np.array_equal(masks["cutout"], masks["displayOpacity"])


@pytest.mark.parametrize("kind", ["distant", "sphere"])
def test_opaque_casters_keep_the_depth_only_program(tmp_path, kind):
    from hdfx.passes.shadow_pass import DEPTH_KEY

    opaque = stage(tmp_path, kind, masked=False)
    img, used, programs, draws = _gl(opaque)
    lit = _gl(stage(tmp_path, kind, card=False))[0]
    assert used == {DEPTH_KEY} and draws == 0
    assert not any(k.fragment == "depth_only.frag.glsl" and k.defines for k in programs)
    # The opaque card casts a solid square: its whole footprint is in shadow.
    mask = _shadow_mask(img, lit)
    ys, xs = np.nonzero(mask)
    assert mask.sum() > 300
    assert mask[ys.min() + 1:ys.max(), xs.min() + 1:xs.max()].all()


def test_dome_shadowmaps_see_the_cutouts(tmp_path):
    """The dome's shadow-map directions draw the card through its alpha test: the floor
    under it loses about half of what the opaque card takes (the reference: the same
    fraction within 0.15)."""
    pytest.importorskip("embreex")
    paths = {name: stage(tmp_path, "dome", **kw) for name, kw in
             (("masked", {}), ("opaque", {"masked": False}), ("bare", {"card": False}))}
    n = 96
    gl = {k: _gl(p, n, dome_occlusion="shadowmaps")[0].mean(axis=-1) for k, p in paths.items()}
    ref = {k: _reference(p, 8, n).mean(axis=-1) for k, p in paths.items()}
    # The floor just outside the card's footprint on all sides, where its occlusion is the
    # strongest yet the card does not hide the floor from the camera (x, z in 0.5..0.9).
    u = (np.arange(n) + 0.5) / n * 5.0 - 2.5
    ring = (np.abs(u)[None, :] < 0.9) & (np.abs(u)[:, None] < 0.9) & ~(
        (np.abs(u)[None, :] < 0.55) & (np.abs(u)[:, None] < 0.55))

    def lost(d, name):
        return (d["bare"][ring] - d[name][ring]).mean()

    gl_frac = lost(gl, "masked") / lost(gl, "opaque")
    ref_frac = lost(ref, "masked") / lost(ref, "opaque")
    assert lost(gl, "opaque") > 0.02 * gl["bare"][ring].mean()
    assert 0.25 < gl_frac < 0.75 and abs(gl_frac - ref_frac) < 0.15, (gl_frac, ref_frac)


def test_cutout_shadow_through_distant_cascades(make_engine, tmp_path):
    """The cascades of a distant light (tests/test_shadow_cascades.py's field: a 45-degree
    sun over a long ground seen from a low camera) carry the cut-out too: the checker card
    standing in the plane x = -2 (z in [-10, -6], up to y = 3) shadows exactly the ground
    points whose ray towards the sun passes through an opaque cell (traced here from the
    texture's layout), except within 4 px (Manhattan) of a predicted edge
    (test_shadow_cascades.py allows 3 for its 0.3-thick opaque boards)."""
    from test_shadow_cascades import (TRAVEL, _camera, _ground, _sun, ground_points,
                                      near_edges, render)

    stage(tmp_path, "distant", card=False, name="unused.usda")     # writes checker.png
    tex = tmp_path / "checker.png"

    def field(name, shadow):
        path = tmp_path / name
        st = Usd.Stage.CreateNew(str(path))
        UsdGeom.SetStageUpAxis(st, UsdGeom.Tokens.y)
        _ground(st)
        m = UsdGeom.Mesh.Define(st, "/Card")
        m.CreatePointsAttr([(-2, 0, -10), (-2, 0, -6), (-2, 3, -6), (-2, 3, -10)])
        m.CreateFaceVertexCountsAttr([4])
        m.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
        m.CreateSubdivisionSchemeAttr("none")
        m.CreateDoubleSidedAttr(True)
        UsdGeom.PrimvarsAPI(m).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                             UsdGeom.Tokens.vertex).Set(
            [(0, 0), (1, 0), (1, 1), (0, 1)])
        UsdShade.MaterialBindingAPI.Apply(m.GetPrim()).Bind(
            _material(st, "/Looks/Card", tex, 0.5))
        _sun(st, 0.0, shadow)
        _camera(st)
        st.GetRootLayer().Save()
        return str(path)

    _, off = render(make_engine, field("off.usda", False))
    engine, f = render(make_engine, field("on.usda", True), aovs=("color", "primId"))
    (entry,) = f.shadows
    assert entry["cascades"] >= 2
    ids = {p: i for i, p in engine.prim_id_map().items()}
    ground = f.aovs["primId"][..., 0] == ids["/Ground"]
    ratio = f.aovs["color"][..., :3].mean(-1) / np.maximum(
        off.aovs["color"][..., :3].mean(-1), 1e-9)
    # The ray from ground point p towards the sun (-TRAVEL = (-1, 1, 0)/sqrt 2) meets the
    # card's plane at height y = p.x + 2, z = p.z; its (s, t) = ((z + 10) / 4, y / 3), scaled
    # by 2 (the UsdTransform2d) into the checker of CELLS x CELLS cells (image rows top down).
    assert np.allclose(-TRAVEL, np.array([-1.0, 1.0, 0.0]) / np.sqrt(2.0))
    p = ground_points(f.camera)
    y, z = p[..., 0] + 2.0, p[..., 2]
    inside = (y >= 0) & (y <= 3) & (z >= -10) & (z <= -6)
    s, t = np.mod(2.0 * (z + 10.0) / 4.0, 1.0), np.mod(2.0 * y / 3.0, 1.0)
    opaque = (np.floor(s * CELLS) + np.floor((1.0 - t) * CELLS)) % 2 == 1
    pred = inside & opaque & ground
    got = (ratio < 0.5) & ground
    assert pred.sum() > 500 and (inside & ground & ~opaque).sum() > 500
    wrong = (pred != got) & ground & ~near_edges(pred, 4)
    assert wrong.sum() == 0, int(wrong.sum())
