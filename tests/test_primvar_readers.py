"""UsdPrimvarReader_* on UsdPreviewSurface inputs: generic per-face-vertex primvar streams.

A reader of a constant-valued primvar must shade exactly as the same constant authored on
the input (compared on a lit plate, within 1%); a mesh without the primvar gets the reader's
fallback with one warning; every reader type parses and renders its values (unlit, so a
pixel shows the value fed to diffuseColor), as authored, in object space."""
from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

TYPES = {"float": Sdf.ValueTypeNames.Float, "float2": Sdf.ValueTypeNames.Float2,
         "float3": Sdf.ValueTypeNames.Float3, "float4": Sdf.ValueTypeNames.Float4,
         "int": Sdf.ValueTypeNames.Int, "normal": Sdf.ValueTypeNames.Normal3f,
         "point": Sdf.ValueTypeNames.Point3f, "vector": Sdf.ValueTypeNames.Vector3f}
INPUT_TYPES = {"roughness": Sdf.ValueTypeNames.Float, "metallic": Sdf.ValueTypeNames.Float,
               "clearcoat": Sdf.ValueTypeNames.Float, "opacity": Sdf.ValueTypeNames.Float,
               "ior": Sdf.ValueTypeNames.Float, "occlusion": Sdf.ValueTypeNames.Float,
               "clearcoatRoughness": Sdf.ValueTypeNames.Float,
               "diffuseColor": Sdf.ValueTypeNames.Color3f,
               "emissiveColor": Sdf.ValueTypeNames.Color3f,
               "specularColor": Sdf.ValueTypeNames.Color3f,
               "normal": Sdf.ValueTypeNames.Normal3f,
               "useSpecularWorkflow": Sdf.ValueTypeNames.Int}


def plate_stage(path, inputs: dict, readers: dict | None = None, primvars: dict | None = None,
                lit=True, points=((-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)),
                translate=(0, 0, 0), rotate_z=0.0, faces=1):
    """A plate (one quad, or ``faces`` quads side by side) with a UsdPreviewSurface.

    ``inputs``: constants {name: value}. ``readers``: {input: (reader type, varname,
    fallback or None)}. ``primvars``: {name: (Sdf type, interpolation, values)}. ``lit``: a
    distant light at 40 degrees and a perspective camera (highlights vary across the plate),
    else an orthographic camera for unlit reads."""
    stage = Usd.Stage.CreateNew(str(path))
    mesh = UsdGeom.Mesh.Define(stage, "/Plate")
    if faces == 1:
        mesh.CreatePointsAttr(list(points))
        mesh.CreateFaceVertexCountsAttr([4])
        mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    else:      # faces quads across x in [-1, 1]
        xs = np.linspace(-1, 1, faces + 1)
        pts = [(x, -1, 0) for x in xs] + [(x, 1, 0) for x in xs]
        n = faces + 1
        mesh.CreatePointsAttr(pts)
        mesh.CreateFaceVertexCountsAttr([4] * faces)
        mesh.CreateFaceVertexIndicesAttr([i for f in range(faces)
                                          for i in (f, f + 1, n + f + 1, n + f)])
    mesh.CreateSubdivisionSchemeAttr("none")
    xf = UsdGeom.Xformable(mesh)
    if translate != (0, 0, 0):
        xf.AddTranslateOp().Set(Gf.Vec3d(*translate))
    if rotate_z:
        xf.AddRotateZOp().Set(rotate_z)
    api = UsdGeom.PrimvarsAPI(mesh)
    for name, (tn, interp, values) in (primvars or {}).items():
        api.CreatePrimvar(name, tn, interp).Set(values)
    mat = UsdShade.Material.Define(stage, "/M")
    ps = UsdShade.Shader.Define(stage, "/M/PS")
    ps.CreateIdAttr("UsdPreviewSurface")
    for name, value in inputs.items():
        ps.CreateInput(name, INPUT_TYPES[name]).Set(value)
    for i, (name, (kind, varname, fallback)) in enumerate((readers or {}).items()):
        rd = UsdShade.Shader.Define(stage, f"/M/R{i}")
        rd.CreateIdAttr(f"UsdPrimvarReader_{kind}")
        rd.CreateInput("varname", Sdf.ValueTypeNames.Token).Set(varname)
        if fallback is not None:
            rd.CreateInput("fallback", TYPES[kind]).Set(fallback)
        out = rd.CreateOutput("result", TYPES[kind])
        ps.CreateInput(name, INPUT_TYPES[name]).ConnectToSource(out)
    mat.CreateSurfaceOutput().ConnectToSource(ps.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    if lit:
        cam.AddTranslateOp().Set(Gf.Vec3d(0, -1.5, 3.0))
        cam.AddRotateXOp().Set(27.0)
        cam.CreateFocalLengthAttr(30.0)
        light = UsdLux.DistantLight.Define(stage, "/Sun")
        light.CreateIntensityAttr(3.0)
        light.CreateNormalizeAttr(True)
        light.AddRotateXYZOp().Set(Gf.Vec3f(-40, 10, 0))
    else:
        cam.CreateProjectionAttr("orthographic")
        cam.CreateHorizontalApertureAttr(20.0)
        cam.CreateVerticalApertureAttr(20.0)
        cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 10))
    stage.GetRootLayer().Save()
    return path


def render(make_engine, stage, size=48, lit=True):
    engine = make_engine(stage, samples=1, color_target="f4",
                         shading="full" if lit else "unlit")
    f = engine.render(None, camera="/cam", width=size, height=size)
    return engine, f.aovs["color"]


def constant_primvar(name, sdf_type, value, n=4):
    return {name: (sdf_type, UsdGeom.Tokens.vertex, [value] * n)}


# (input, value, extra constants that make the input visible)
CASES = [
    ("roughness", 0.15, {"metallic": 0.0}),
    ("metallic", 0.8, {"diffuseColor": (0.9, 0.6, 0.3), "roughness": 0.3}),
    ("emissiveColor", (0.3, 0.6, 0.1), {}),
    ("clearcoat", 0.7, {"roughness": 0.8, "clearcoatRoughness": 0.1}),
    ("clearcoatRoughness", 0.35, {"clearcoat": 1.0, "roughness": 0.9}),
    ("ior", 2.2, {"roughness": 0.2}),
    ("specularColor", (0.8, 0.3, 0.1), {"useSpecularWorkflow": 1, "roughness": 0.25}),
    ("diffuseColor", (0.2, 0.7, 0.4), {}),
    ("opacity", 0.5, {}),
]


@pytest.mark.parametrize("name,value,extra", CASES, ids=[c[0] for c in CASES])
def test_constant_primvar_shades_as_the_constant(make_engine, tmp_path, name, value, extra):
    wide = isinstance(value, tuple)
    ref = plate_stage(tmp_path / "const.usda", {**extra, name: value})
    kind, sdf = ("float3", Sdf.ValueTypeNames.Color3fArray) if wide else \
        ("float", Sdf.ValueTypeNames.FloatArray)
    # A fallback far from the value: the reader must read the primvar, not its fallback.
    fb = (0.0, 0.0, 0.0) if wide else 0.95
    test = plate_stage(tmp_path / "pv.usda", extra, {name: (kind, "myValue", fb)},
                       constant_primvar("myValue", sdf, value))
    _, a = render(make_engine, ref)
    e_pv, b = render(make_engine, test)
    assert np.isfinite(b).all()
    assert a[..., :3].max() > 0.02
    err = np.abs(a - b).max() / max(a[..., :3].max(), 1e-6)
    assert err < 0.01, err
    # The reader's input is compiled as a primvar stream, not folded into a constant.
    keys = [r.key for r in e_pv.registry.programs.values()]
    assert any(("PV0", True) in k.defines for k in keys)
    assert not any("primvar" in w for w in e_pv.warnings)


def test_missing_primvar_uses_the_reader_fallback_with_one_warning(make_engine, tmp_path):
    ref = plate_stage(tmp_path / "const.usda", {"roughness": 0.2, "metallic": 1.0,
                                                "diffuseColor": (0.9, 0.9, 0.9)})
    test = plate_stage(tmp_path / "pv.usda", {"metallic": 1.0, "diffuseColor": (0.9, 0.9, 0.9)},
                       {"roughness": ("float", "rough", 0.2)})
    _, a = render(make_engine, ref)
    engine, b = render(make_engine, test)
    assert np.abs(a - b).max() / a[..., :3].max() < 0.01
    notes = [w for w in engine.warnings if "'rough'" in w]
    assert len(notes) == 1 and "/Plate" in notes[0] and "fallback" in notes[0]
    engine.render(None, camera="/cam", width=48, height=48)       # a second frame
    assert len([w for w in engine.warnings if "'rough'" in w]) == 1


def test_normal_reader_perturbs_like_the_same_normal_map(make_engine, tmp_path):
    """A tangent-space normal from a primvar matches a normal map of the same (constant)
    value: both are the UsdPreviewSurface normal input, in the tangent frame of st."""
    import OpenImageIO as oiio

    n = np.array([0.35, -0.2, 0.9])
    n /= np.linalg.norm(n)
    st = {"st": (Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex,
                 [(0, 0), (1, 0), (1, 1), (0, 1)])}
    pv = plate_stage(tmp_path / "pv.usda", {"roughness": 0.3},
                     {"normal": ("normal", "bump", None)},
                     {**st, **constant_primvar("bump", Sdf.ValueTypeNames.Normal3fArray,
                                               tuple(n))})
    tex = tmp_path / "n.exr"
    spec = oiio.ImageSpec(4, 4, 3, "float")
    out = oiio.ImageOutput.create(str(tex))
    out.open(str(tex), spec)
    out.write_image(np.tile(n.astype(np.float32), (4, 4, 1)))
    out.close()
    mapped = plate_stage(tmp_path / "map.usda", {"roughness": 0.3}, primvars=st)
    stage = Usd.Stage.Open(str(mapped))
    t = UsdShade.Shader.Define(stage, "/M/N")
    t.CreateIdAttr("UsdUVTexture")
    t.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(str(tex))
    t.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("raw")
    UsdShade.Shader(stage.GetPrimAtPath("/M/PS")).CreateInput(
        "normal", Sdf.ValueTypeNames.Normal3f).ConnectToSource(
        t.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
    stage.GetRootLayer().Save()
    flat = plate_stage(tmp_path / "flat.usda", {"roughness": 0.3}, primvars=st)
    _, a = render(make_engine, mapped)
    _, b = render(make_engine, pv)
    _, c = render(make_engine, flat)
    assert np.abs(a - b).max() / a[..., :3].max() < 0.01
    assert np.abs(a - c).max() / a[..., :3].max() > 0.05        # the normal does something


def unlit_value(make_engine, tmp_path, name, kind, primvars, fallback=None, **plate):
    stage = plate_stage(tmp_path / f"{name}.usda", {}, {"diffuseColor": (kind, name, fallback)},
                        primvars, lit=False, **plate)
    engine, c = render(make_engine, stage, size=40, lit=False)
    return engine, c[..., :3]


@pytest.mark.parametrize("kind,sdf,value,expect", [
    ("float", Sdf.ValueTypeNames.FloatArray, 0.3, (0.3, 0.3, 0.3)),
    ("float3", Sdf.ValueTypeNames.Float3Array, (0.2, 0.5, 0.8), (0.2, 0.5, 0.8)),
    ("float4", Sdf.ValueTypeNames.Float4Array, (0.2, 0.5, 0.8, 0.1), (0.2, 0.5, 0.8)),
    ("vector", Sdf.ValueTypeNames.Vector3fArray, (0.4, 0.1, 0.7), (0.4, 0.1, 0.7)),
])
def test_reader_types_render_their_values(make_engine, tmp_path, kind, sdf, value, expect):
    engine, c = unlit_value(make_engine, tmp_path, "v", kind,
                            constant_primvar("v", sdf, value))
    assert np.allclose(c[20, 20], expect, atol=1e-3)
    assert not engine.warnings or not any("'v'" in w for w in engine.warnings)


def test_int_reader_converts_to_float_per_face(make_engine, tmp_path):
    ints = {"id": (Sdf.ValueTypeNames.IntArray, UsdGeom.Tokens.uniform, [1, 3])}
    _, c = unlit_value(make_engine, tmp_path, "id", "int", ints, faces=2)
    assert np.allclose(c[20, 10], 1.0, atol=1e-3) and np.allclose(c[20, 30], 3.0, atol=1e-3)


def test_normal_and_point_readers_are_object_space_untransformed(make_engine, tmp_path):
    """USD gives readers no space conversion: a normal primvar on a rotated mesh reads as
    authored, and Hydra's ``points`` are the object-space positions."""
    nrm = constant_primvar("n", Sdf.ValueTypeNames.Normal3fArray, (0.1, 0.6, 0.3))
    _, c = unlit_value(make_engine, tmp_path, "n", "normal", nrm, rotate_z=90.0)
    assert np.allclose(c[20, 20], (0.1, 0.6, 0.3), atol=1e-3)
    # Object-space points in [0, 2] x [0, 2], moved to the centre by the transform: the
    # colour at a pixel is the object-space position there, not the world one.
    _, c = unlit_value(make_engine, tmp_path, "points", "point", None,
                       points=((0, 0, 0), (2, 0, 0), (2, 2, 0), (0, 2, 0)),
                       translate=(-1, -1, 0))
    # 40 px over 2 units: pixel (row, col) centre at world x = (col + .5)/20 - 1,
    # y = 1 - (row + .5)/20; object = world + 1.
    for row, col in ((10, 10), (30, 25), (5, 35)):
        obj = ((col + 0.5) / 20, 2 - (row + 0.5) / 20, 0.0)
        assert np.allclose(c[row, col], obj, atol=2e-3)


def test_float2_reader_as_a_second_st_set(make_engine, tmp_path):
    """Two coordinate sets: the normal map reads ``st`` (the mesh's main set), the diffuse
    texture ``uv2`` (mirrored in u) through a float2 primvar stream."""
    from test_textures_gl import write_png

    q = np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]], np.uint8)
    write_png(tmp_path / "quad.png", np.repeat(np.repeat(q, 16, axis=0), 16, axis=1))
    write_png(tmp_path / "flat.png", np.full((4, 4, 3), (128, 128, 255), np.uint8))
    uv = [(0, 0), (1, 0), (1, 1), (0, 1)]
    pv = {"st": (Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex, uv),
          "uv2": (Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex,
                  [(1 - s, t) for s, t in uv])}
    path = plate_stage(tmp_path / "two.usda", {}, primvars=pv, lit=False)
    stage = Usd.Stage.Open(str(path))
    ps = UsdShade.Shader(stage.GetPrimAtPath("/M/PS"))
    for tex_name, file, st_name, target, out_name in (
            ("D", "quad.png", "uv2", "diffuseColor", "rgb"),
            ("N", "flat.png", "st", "normal", "rgb")):
        rd = UsdShade.Shader.Define(stage, f"/M/St{tex_name}")
        rd.CreateIdAttr("UsdPrimvarReader_float2")
        rd.CreateInput("varname", Sdf.ValueTypeNames.Token).Set(st_name)
        t = UsdShade.Shader.Define(stage, f"/M/{tex_name}")
        t.CreateIdAttr("UsdUVTexture")
        t.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(str(tmp_path / file))
        t.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("raw")
        t.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
            rd.CreateOutput("result", Sdf.ValueTypeNames.Float2))
        ps.CreateInput(target, INPUT_TYPES[target]).ConnectToSource(
            t.CreateOutput(out_name, Sdf.ValueTypeNames.Float3))
    stage.GetRootLayer().Save()
    for shading in ("unlit", "full"):
        engine = make_engine(path, samples=1, color_target="f4", shading=shading)
        c = engine.render(None, camera="/cam", width=40, height=40).aovs["color"][..., :3]
        keys = [r.key for r in engine.registry.programs.values()]
        assert any(("TEX0_ST", 0) in k.defines for k in keys)
        if shading == "unlit":
            assert np.allclose(c[5, 34], (1, 0, 0), atol=2e-3)    # red: top-right (mirrored)
            assert np.allclose(c[34, 5], (1, 1, 1), atol=2e-3)
        else:
            assert np.isfinite(c).all()


def test_every_reader_type_parses(tmp_path):
    from hdfx.materials.effect import surface_features
    from hdfx.usd.material_reader import read_material

    for kind in TYPES:
        target = "roughness"
        path = plate_stage(tmp_path / f"{kind}.usda", {}, {target: (kind, "x", None)})
        stage = Usd.Stage.Open(str(path))
        net = read_material(UsdShade.Material(stage.GetPrimAtPath("/M")))
        inp = net.input(target)
        assert inp.kind == "primvar" and inp.primvar == "x" and inp.primvar_type == kind
        f = surface_features(net)
        assert ("roughness", 4, 0, 0) in f.sources, (kind, f.sources)


def test_more_streams_than_the_limit_warn(tmp_path):
    from hdfx.materials.effect import MAX_PRIMVAR_STREAMS, primvar_needs
    from hdfx.usd.material_reader import read_material

    names = ["roughness", "metallic", "clearcoat", "ior", "occlusion"]
    path = plate_stage(tmp_path / "many.usda", {},
                       {n: ("float", f"p{i}", None) for i, n in enumerate(names)})
    stage = Usd.Stage.Open(str(path))
    net = read_material(UsdShade.Material(stage.GetPrimAtPath("/M")))
    notes = []
    needs = primvar_needs([net], warn=notes.append, where="/Plate")
    assert len(needs.streams) == MAX_PRIMVAR_STREAMS
    assert len(notes) == 1 and "/Plate" in notes[0] and "'p4'" in notes[0]


def test_constant_st_reads_one_texel(make_engine, tmp_path):
    """A texture whose st is an authored constant (no reader) samples that one coordinate
    (through its UsdTransform2d) everywhere on the surface."""
    from test_textures_gl import write_png

    q = np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]], np.uint8)
    write_png(tmp_path / "quad.png", np.repeat(np.repeat(q, 16, axis=0), 16, axis=1))
    path = plate_stage(tmp_path / "cst.usda", {}, lit=False)
    stage = Usd.Stage.Open(str(path))
    t = UsdShade.Shader.Define(stage, "/M/T")
    t.CreateIdAttr("UsdUVTexture")
    t.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(str(tmp_path / "quad.png"))
    t.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("raw")
    t.CreateInput("st", Sdf.ValueTypeNames.Float2).Set((0.25, 0.75))      # red quadrant
    UsdShade.Shader(stage.GetPrimAtPath("/M/PS")).CreateInput(
        "diffuseColor", INPUT_TYPES["diffuseColor"]).ConnectToSource(
        t.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
    stage.GetRootLayer().Save()
    _, c = render(make_engine, path, size=40, lit=False)
    assert np.allclose(c[5:35, 5:35, :3], (1, 0, 0), atol=2e-3)
