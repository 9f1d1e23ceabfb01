"""Small stages shared by tests (one text, used by several test files)."""
from __future__ import annotations


def camera(z: float) -> str:
    """``main_cam``: a 35 mm lens, a 24 mm square aperture, on +Z at ``z`` looking down -Z."""
    return f"""def Camera "main_cam"
{{
    float focalLength = 35
    float horizontalAperture = 24
    float verticalAperture = 24
    double3 xformOp:translate = (0, 0, {z:g})
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
"""


def effect_stage(asset: str, inputs: str = "", header: str = 'upAxis = "Y"') -> str:
    """A unit sphere in front of ``main_cam`` (35 mm lens, 24 mm square aperture, 6 units
    away) bound to an external GLSL effect ``asset``; ``inputs`` are extra lines of the
    effect shader (its ``inputs:...``), ``header`` the layer metadata."""
    extra = "".join(f"            {line.strip()}\n" for line in inputs.splitlines()
                    if line.strip())
    return f"""#usda 1.0
(
    {header}
)
def Sphere "Ball" (prepend apiSchemas = ["MaterialBindingAPI"])
{{
    double radius = 1
    rel material:binding = </Looks/Fx>
}}
{camera(6)}def Scope "Looks"
{{
    def Material "Fx"
    {{
        token outputs:hdfx:surface.connect = </Looks/Fx/Effect.outputs:surface>
        def Shader "Effect"
        {{
            uniform token info:implementationSource = "sourceAsset"
            asset info:glslfx:sourceAsset = @{asset}@
{extra}            token outputs:surface
        }}
    }}
}}
"""


#: An effect input for ``slow_effect``: its loop runs 65000 times at frame 2 only.
SLOW_AT_FRAME_2 = "float inputs:n.timeSamples = {1: 1, 2: 65000, 3: 1}"


def slow_effect() -> str:
    """An effect whose loop runs ``n`` times (a runaway frame on llvmpipe at n = 65000:
    about a minute for 32x32 pixels)."""
    # llvmpipe caps a loop at 65535 iterations: the cost is in the body (150 dependent sins)
    body = " ".join(f"acc = sin(acc * 1.0001 + 0.{k % 9 + 1});" for k in range(150))
    return ("// @param float n = 1\nvec4 hdfx_effect(EffectInput e) {\n"
            "    float acc = e.position.x;\n    int count = int(hdfx_param(PARAM_n).x);\n"
            f"    for (int i = 0; i < count; i++) {{ {body} }}\n"
            "    return vec4(vec3(0.5 + 0.01 * acc), 1.0);\n}\n")


def preview_material_stage(path, cam_translate, cam_rotate_x: float, roughness: float,
                           cam_path: str = "/main_cam"):
    """A new Y-up stage at ``path`` with a camera (30 mm lens) at ``cam_translate`` tilted by
    ``cam_rotate_x`` degrees and a UsdPreviewSurface material /Looks/M of ``roughness``:
    (stage, material, its surface shader), for the caller to add prims and lights."""
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade

    st = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(st, "Y")
    cam = UsdGeom.Camera.Define(st, cam_path)
    cam.AddTranslateOp().Set(Gf.Vec3d(*cam_translate))
    cam.AddRotateXOp().Set(cam_rotate_x)
    cam.GetFocalLengthAttr().Set(30)
    mat = UsdShade.Material.Define(st, "/Looks/M")
    sh = UsdShade.Shader.Define(st, "/Looks/M/S")
    sh.CreateIdAttr("UsdPreviewSurface")
    sh.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(roughness)
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    return st, mat, sh


def reference_pair(path: str, width: int, height: int, spp: int):
    """The reference renderer's converged answer (the mean of seeds 1 and 2) of ``path``'s
    default camera, and its noise floor (the two seeds' FLIP)."""
    from hdfx.engine import Engine, RenderSettings
    from hdfx.reference.integrator import ReferenceRenderer
    from hdfx.reference.metrics import Comparer

    eng = Engine(settings=RenderSettings(samples=1))
    eng.open(path)
    ref = ReferenceRenderer(eng)
    a = ref.render(None, width=width, height=height, spp=spp, seed=1).aovs["color"]
    b = ref.render(None, width=width, height=height, spp=spp, seed=2).aovs["color"]
    eng.close()
    return 0.5 * (a + b), Comparer(a).errors(b).flip_mean


def quad(stage, path, x0, x1, y0, y1, z, inputs, ramp=False):
    """A quad over [x0, x1] x [y0, y1] at depth z bound to its own UsdPreviewSurface
    (``inputs``: name -> (Sdf type name, value)); ``ramp``: opacity 0 -> 1 across x from
    displayOpacity through a primvar reader."""
    from pxr import Sdf, UsdGeom, UsdShade

    m = UsdGeom.Mesh.Define(stage, path)
    m.CreatePointsAttr([(x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z)])
    m.CreateFaceVertexCountsAttr([4])
    m.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    m.CreateSubdivisionSchemeAttr("none")
    mat = UsdShade.Material.Define(stage, path + "_mat")
    sh = UsdShade.Shader.Define(stage, path + "_mat/PS")
    sh.CreateIdAttr("UsdPreviewSurface")
    for name, (tname, value) in inputs.items():
        sh.CreateInput(name, getattr(Sdf.ValueTypeNames, tname)).Set(value)
    if ramp:        # opacity 0 -> 1 across x from displayOpacity through a primvar reader
        pv = UsdGeom.PrimvarsAPI(m).CreatePrimvar("displayOpacity", Sdf.ValueTypeNames.FloatArray,
                                                  UsdGeom.Tokens.vertex)
        pv.Set([0.0, 1.0, 1.0, 0.0])
        rd = UsdShade.Shader.Define(stage, path + "_mat/Op")
        rd.CreateIdAttr("UsdPrimvarReader_float")
        rd.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("displayOpacity")
        out = rd.CreateOutput("result", Sdf.ValueTypeNames.Float)
        sh.CreateInput("opacity", Sdf.ValueTypeNames.Float).ConnectToSource(out)
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(m.GetPrim()).Bind(mat)


def mesh_quad(stage, path, points, material=None, double_sided=True):
    """A one-face mesh through the four ``points`` (subdivision none), double-sided unless
    told, bound to ``material`` when given."""
    from pxr import UsdGeom, UsdShade

    m = UsdGeom.Mesh.Define(stage, path)
    m.CreatePointsAttr(points)
    m.CreateFaceVertexCountsAttr([4])
    m.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    m.CreateSubdivisionSchemeAttr("none")
    m.CreateDoubleSidedAttr(double_sided)
    if material is not None:
        UsdShade.MaterialBindingAPI.Apply(m.GetPrim()).Bind(material)
    return m


def distant_light(stage, path, rotate_x: float, intensity: float = 2.0):
    """A normalized UsdLux distant light at ``path``, tilted by ``rotate_x`` degrees."""
    from pxr import UsdLux

    lt = UsdLux.DistantLight.Define(stage, path)
    lt.AddRotateXOp().Set(rotate_x)
    lt.CreateIntensityAttr(intensity)
    lt.CreateNormalizeAttr(True)
    return lt
