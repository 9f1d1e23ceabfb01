"""Builds the hard-case corpus: one small stage per numerically hard case, its textures,
``cases.json`` (what each case must satisfy, read by ``hdfx bench hardcases`` and
tests/test_hard_case_corpus.py) and the case table of README.md.

    .venv/bin/python usd_scenes/hard_cases/build.py [--out DIR]

Every expected value written here is a closed form computed from the scene's own numbers
(Lambert, sphere and polygon form factors, areas), never a value rendered by hdfx.

Conventions shared by most stages: Y up; a 4x4 plate in the XY plane facing +Z; an
orthographic camera ``/cam`` on +Z looking down -Z (aperture 25 = 2.5 units across, or a
45-degree oblique view ``/cam`` where a light would stand in the line of sight); "white
Lambert" is the specular workflow with specularColor 0 and diffuseColor 1 (README:
specularColor 0 is exactly Lambert); a distant light with ``normalize`` and intensity pi
gives a white Lambert plate the radiance cos(theta).
"""
from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade, Vt

HERE = Path(__file__).resolve().parent      # where the output goes (--out changes it)
TEX = HERE / "textures"
CASES: list[dict] = []
HALF_MAX = 65504.0


# ----------------------------------------------------------------------------- helpers
def case(name, stage, prop, why, checks, group="NUMERICS.md", frames=None, width=32,
         height=32, spp=16, ref_frames=None, slow=False, settings=None, camera="/cam"):
    CASES.append({"name": name, "stage": stage, "camera": camera, "property": prop, "why": why,
                  "checks": checks, "group": group, "frames": frames, "width": width,
                  "height": height, "spp": spp, "ref_frames": ref_frames, "slow": slow,
                  "settings": settings or {}})


def new_stage(name: str, start=None, end=None) -> Usd.Stage:
    st = Usd.Stage.CreateNew(str(HERE / name))
    UsdGeom.SetStageUpAxis(st, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(st, 1.0)
    if start is not None:
        st.SetStartTimeCode(start)
        st.SetEndTimeCode(end)
    return st


def save(st: Usd.Stage) -> str:
    st.GetRootLayer().Save()
    return Path(st.GetRootLayer().realPath).name


def set_anim(attr, keys: dict):
    for t, v in keys.items():
        attr.Set(v, t)


def material(st, path, **inputs) -> UsdShade.Material:
    mat = UsdShade.Material.Define(st, path)
    sh = UsdShade.Shader.Define(st, path + "/PS")
    sh.CreateIdAttr("UsdPreviewSurface")
    for k, v in inputs.items():
        keys = v if isinstance(v, dict) else None
        sample = next(iter(keys.values())) if keys else v
        if k == "useSpecularWorkflow":
            typ = Sdf.ValueTypeNames.Int
        elif isinstance(sample, tuple):
            typ = Sdf.ValueTypeNames.Color3f
        else:
            typ = Sdf.ValueTypeNames.Float
        inp = sh.CreateInput(k, typ)
        if keys:
            set_anim(inp.GetAttr(), keys)
        else:
            inp.Set(v)
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    return mat


# The reference's pixels carry Monte Carlo noise: it bounds the ball's mean instead (16 spp
# over the ball's ~800 pixels: a standard error below 0.3 %).
FURNACE_REF = {"ref_stat": "mean", "ref_le": 1.01}

LAMBERT = {"useSpecularWorkflow": 1, "specularColor": (0.0, 0.0, 0.0),
           "diffuseColor": (1.0, 1.0, 1.0)}


def bind(prim, mat):
    UsdShade.MaterialBindingAPI.Apply(prim.GetPrim()).Bind(mat)


def plate(st, path="/World/Plate", size=2.0, z=0.0, mat=None, st_coords=None, x0=None):
    m = UsdGeom.Mesh.Define(st, path)
    a, b = (-size, size) if x0 is None else x0
    m.CreatePointsAttr([(a, -size, z), (b, -size, z), (b, size, z), (a, size, z)])
    m.CreateFaceVertexCountsAttr([4])
    m.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    m.CreateSubdivisionSchemeAttr("none")
    m.CreateExtentAttr([(a, -size, z), (b, size, z)])
    if st_coords is not None:
        UsdGeom.PrimvarsAPI(m).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                             UsdGeom.Tokens.vertex).Set(st_coords)
    if mat is not None:
        bind(m, mat)
    return m


def ortho_cam(st, aperture=25.0, z=10.0, tilt=0.0, path="/cam", far=100.0):
    cam = UsdGeom.Camera.Define(st, path)
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(aperture)
    cam.CreateVerticalApertureAttr(aperture)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, far))
    if tilt:
        cam.AddRotateXOp().Set(tilt)       # rotate first, then the view goes off along +Z
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, z))
    return cam


def oblique_cam(st, aperture=40.0):
    """Orthographic, 45 degrees above the plate from -Y: the line of sight of the plate's
    centre stays 2.8 units away from a light anywhere on the Z axis."""
    cam = UsdGeom.Camera.Define(st, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(aperture)
    cam.CreateVerticalApertureAttr(aperture)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 100))
    cam.AddRotateXOp().Set(45)
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 14))
    return cam


def sun(st, intensity=math.pi, angle_deg=0.0, about_y=0.0, path="/World/Sun", shadow=True,
        size=0.0, about_x=None):
    light = UsdLux.DistantLight.Define(st, path)
    if isinstance(intensity, dict):
        set_anim(light.CreateIntensityAttr(), intensity)
    else:
        light.CreateIntensityAttr(intensity)
    light.CreateNormalizeAttr(True)
    light.CreateAngleAttr(size)
    if about_x is not None:
        light.AddRotateXOp().Set(about_x)
    if isinstance(about_y, dict):
        set_anim(light.AddRotateYOp(), about_y)
    elif about_y:
        light.AddRotateYOp().Set(about_y)
    if not shadow:
        light.GetPrim().CreateAttribute("inputs:shadow:enable", Sdf.ValueTypeNames.Bool).Set(
            False)
    return light


def write_png(path: Path, pixels: np.ndarray):
    path.parent.mkdir(parents=True, exist_ok=True)
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2],
                                       "uint8"))
    out.write_image(np.ascontiguousarray(pixels, np.uint8))
    out.close()


def write_exr(path: Path, pixels: np.ndarray):
    path.parent.mkdir(parents=True, exist_ok=True)
    out = oiio.ImageOutput.create(str(path))
    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2], "float")
    spec.attribute("compression", "zip")
    spec.attribute("DateTime", "2026:01:01 00:00:00")     # reproducible bytes
    out.open(str(path), spec)
    out.write_image(np.ascontiguousarray(pixels, np.float32))
    out.close()


def uv_texture(st, mat_path, name, file, target, typ, raw=False, scale_bias=None,
               st_reader=None, wrap="repeat", fallback=None):
    ps = UsdShade.Shader(st.GetPrimAtPath(mat_path + "/PS"))
    t = UsdShade.Shader.Define(st, f"{mat_path}/{name}")
    t.CreateIdAttr("UsdUVTexture")
    t.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(file)
    t.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("raw" if raw else "sRGB")
    t.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set(wrap)
    t.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set(wrap)
    if fallback is not None:
        t.CreateInput("fallback", Sdf.ValueTypeNames.Float4).Set(fallback)
    if scale_bias:
        t.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(scale_bias[0])
        t.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set(scale_bias[1])
    if st_reader is not None:
        t.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(st_reader)
    ps.CreateInput(target, typ).ConnectToSource(t.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
    return t


QUAD_ST = [(0, 0), (1, 0), (1, 1), (0, 1)]


# ----------------------------------------------------------------------------- furnaces
def furnaces():
    def ball(name, keys, frames, **mat):
        st = new_stage(name, 1, frames)
        UsdLux.DomeLight.Define(st, "/World/Dome").CreateIntensityAttr(1.0)
        s = UsdGeom.Sphere.Define(st, "/World/Ball")
        s.CreateRadiusAttr(1.0)
        bind(s, material(st, "/Looks/M", **mat, **keys))
        ortho_cam(st)
        return save(st)

    rough = {"roughness": {f: (f - 1) / 10 for f in range(1, 12)}}
    frames = list(range(1, 12))
    for name, mat, what in (
            ("furnace_metal", {"metallic": 1.0, "diffuseColor": (1.0, 1.0, 1.0)}, "white metal"),
            ("furnace_dielectric", {"diffuseColor": (1.0, 1.0, 1.0)}, "white dielectric")):
        case(name, ball(name + ".usda", rough, 11, **mat),
             f"{what} in a white furnace, roughness 0..1 over frames 1-11: every pixel <= 1 "
             "and the ball's mean changes smoothly (step <= 0.05)",
             "energy conservation across the GGX roughness range (single scattering loses "
             "energy at high roughness, the Fresnel-coupled diffuse must not add it back)",
             [{"kind": "bound", "stat": "max", "region": "covered", "le": 1.0 + 2e-3,
           **FURNACE_REF},
              {"kind": "continuity", "stat": "mean", "region": "covered", "max_step": 0.05}],
             frames=frames, ref_frames=[1, 6, 11])
    spec = {"specularColor": {1: (0.0, 0.0, 0.0), 2: (1.0, 1.0, 1.0)}}
    case("furnace_specular_workflow",
         ball("furnace_specular_workflow.usda", spec, 2, useSpecularWorkflow=1,
              diffuseColor=(1.0, 1.0, 1.0), roughness=0.5),
         "specular workflow in a white furnace, specularColor 0 (frame 1) and 1 (frame 2): "
         "every pixel <= 1", "specularColor 1 with a white diffuse is the case where the "
         "diffuse must be attenuated by (1 - F) to stay <= 1",
         [{"kind": "bound", "stat": "max", "region": "covered", "le": 1.0 + 2e-3,
           **FURNACE_REF}],
         frames=[1, 2])
    cc = ball("furnace_clearcoat.usda", {}, 1, diffuseColor=(1.0, 1.0, 1.0), roughness=0.0,
              clearcoat=1.0, clearcoatRoughness=0.0)
    case("furnace_clearcoat", cc, "clearcoat 1 at clearcoatRoughness 0 over a white base "
         "at roughness 0 in a white furnace: every pixel <= 1",
         "two stacked mirror lobes: the base must be attenuated by the coat on the way in "
         "and out", [{"kind": "bound", "stat": "max", "region": "covered", "le": 1.0 + 2e-3,
           **FURNACE_REF}])
    iors = [-1.0, 0.0, 1.0, 1.0001, 1.5, 100.0]
    st = new_stage("ior_extremes.usda", 1, 6)
    UsdLux.DomeLight.Define(st, "/World/Dome").CreateIntensityAttr(1.0)
    s = UsdGeom.Sphere.Define(st, "/World/Ball")
    s.CreateRadiusAttr(1.0)
    bind(s, material(st, "/Looks/M", diffuseColor=(0.0, 0.0, 0.0), roughness=0.3,
                     ior={i + 1: v for i, v in enumerate(iors)}))
    ortho_cam(st)
    case("ior_extremes", save(st), "ior -1, 0, 1, 1.0001, 1.5, 100 (frames 1-6) on a black "
         "dielectric in a white furnace: reflectance in [0, 1]; ior 1 reflects nothing",
         "F0 = ((ior-1)/(ior+1))^2 divides by zero at ior -1 and exceeds 1 for ior < 0",
         [{"kind": "bound", "stat": "max", "region": "covered", "le": 1.0 + 2e-3,
           **FURNACE_REF},
          {"kind": "closed", "stat": "mean", "region": "covered",
           "value": [None, None, 0.0, None, None, None], "atol": 2e-3}],
         frames=list(range(1, 7)))


# ----------------------------------------------------------------------------- mirror peaks
def mirrors():
    st = new_stage("mirror_peak.usda", 1, 4)
    m = material(st, "/Looks/M", diffuseColor=(0.0, 0.0, 0.0),
                 roughness={1: 0.0, 2: 0.01, 3: 0.02, 4: 0.05})
    plate(st, mat=m)
    sun(st, intensity=100.0)
    ortho_cam(st)
    case("mirror_peak", save(st), "mirror configuration (view = light = normal), roughness "
         "0, 0.01, 0.02, 0.05: finite peak, <= half max in the EXR",
         "D = 1/(pi a^2) at the roughness floor overflows fp16 (the peak is ~1e5 here)",
         [{"kind": "bound", "stat": "max", "region": "all", "le": HALF_MAX},
          {"kind": "bound", "stat": "min", "region": "centre", "ge": 1.0}],
         frames=[1, 2, 3, 4])
    st = new_stage("distant_angle_mirror.usda", 1, 2)
    m = material(st, "/Looks/M", diffuseColor=(0.0, 0.0, 0.0), roughness=0.0)
    plate(st, mat=m)
    light = sun(st, intensity=10.0)
    set_anim(light.GetAngleAttr(), {1: 0.0, 2: 0.53})
    ortho_cam(st)
    case("distant_angle_mirror", save(st), "distant light of angle 0 (frame 1) and 0.53 "
         "degrees (frame 2) on a roughness-0 mirror: finite, <= half max, not black",
         "a delta light on the roughness floor: the whole lobe is one pixel",
         [{"kind": "bound", "stat": "max", "region": "all", "le": HALF_MAX},
          {"kind": "bound", "stat": "min", "region": "centre", "ge": 0.1}], frames=[1, 2])
    clear = new_stage("clearcoat_mirror.usda")
    m = material(clear, "/Looks/M", diffuseColor=(1.0, 1.0, 1.0), roughness=0.0,
                 clearcoat=1.0, clearcoatRoughness=0.0)
    plate(clear, mat=m)
    sun(clear, intensity=1000.0)
    ortho_cam(clear)
    case("clearcoat_mirror", save(clear), "clearcoat 1 / clearcoatRoughness 0 over "
         "roughness 0 in the mirror configuration of a 1000-lux sun: finite, <= half max",
         "two mirror peaks add up past fp16",
         [{"kind": "bound", "stat": "max", "region": "all", "le": HALF_MAX}])


# ----------------------------------------------------------------------------- grazing
def grazing():
    frames = list(range(1, 12))
    angles = {f: 80.0 + (f - 1) for f in frames}          # 80 .. 90 degrees from the normal
    st = new_stage("grazing_light.usda", 1, 11)
    m = material(st, "/Looks/M", **LAMBERT)
    plate(st, mat=m)
    sun(st, about_y=angles, shadow=False)
    ortho_cam(st)
    case("grazing_light", save(st), "a sun from 80 to 90 degrees (frames 1-11) on white "
         "Lambert: radiance = cos(theta) (closed form), down to 0 at the horizon",
         "n.l -> 0: clamps and the horizon handling decide the last frames",
         [{"kind": "closed", "stat": "mean", "region": "centre",
           "value": [math.cos(math.radians(a)) for a in angles.values()], "atol": 4e-3}],
         frames=frames, ref_frames=[1, 6, 11])
    st = new_stage("grazing_view.usda")
    m = material(st, "/Looks/M", diffuseColor=(0.8, 0.8, 0.8), roughness=0.3)
    g = UsdGeom.Mesh.Define(st, "/World/Plate")
    g.CreatePointsAttr([(-2, -200, 0), (2, -200, 0), (2, 200, 0), (-2, 200, 0)])
    g.CreateFaceVertexCountsAttr([4])
    g.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    g.CreateSubdivisionSchemeAttr("none")
    g.AddRotateXOp().Set(-89.5)                 # the view meets the plate at 89.5 degrees
    bind(g, m)
    # The mirror side of the view, 89 degrees from the normal: both directions grazing.
    sun(st, intensity=math.pi, about_x=-178.5, shadow=False)
    ortho_cam(st, z=300.0, far=1000.0)          # the whole plate inside the clipping range
    case("grazing_view", save(st), "view at 89.5 and light at 89 degrees from the normal, "
         "near the mirror direction (glossy dielectric, roughness 0.3): finite, >= 0 and "
         "within the preset's FLIP budget of the traced image (the BRDF evaluated exactly)",
         "Smith's visibility divides by n.l n.v ~ 1.5e-4 while Fresnel goes to 1",
         [{"kind": "bound", "stat": "min", "region": "covered", "ge": 0.0},
          {"kind": "reference"}], spp=32)


# ----------------------------------------------------------------------------- normals
def normal_maps():
    def texel_stage(name, texel, st_coords=QUAD_ST, nan=False):
        img = np.broadcast_to(np.asarray(texel, np.float32), (4, 4, 3)).copy()
        if nan:
            img[1, 2] = np.nan
            img[2, 1] = np.inf
        write_exr(TEX / f"{name}.exr", img)
        st = new_stage(name + ".usda")
        m = material(st, "/Looks/M", **LAMBERT)
        uv_texture(st, "/Looks/M", "N", f"./textures/{name}.exr", "normal",
                   Sdf.ValueTypeNames.Normal3f, raw=True,
                   scale_bias=((2, 2, 2, 1), (-1, -1, -1, 0)))
        plate(st, mat=m, st_coords=st_coords)
        sun(st, about_y=30.0, shadow=False)
        ortho_cam(st)
        return save(st)

    c30 = math.cos(math.radians(30))
    flat = [{"kind": "closed", "stat": "mean", "region": "centre", "value": c30,
             "rtol": 3e-3}]
    bounded = [{"kind": "bound", "stat": "max", "region": "all", "le": 1.0 + 3e-3},
               {"kind": "bound", "stat": "min", "region": "all", "ge": 0.0}]
    case("normal_texel_half", texel_stage("normal_texel_half", (0.5, 0.5, 0.5)),
         "normal texel (0.5,0.5,0.5) decodes to ~0: the geometric normal is kept, radiance "
         "= cos 30 (closed form)", "normalize(0)", flat)
    case("normal_texel_zero", texel_stage("normal_texel_zero", (0.0, 0.0, 0.0)),
         "normal texel (0,0,0) decodes to (-1,-1,-1), below the surface: radiance in "
         "[0, 1] (1 = the light's irradiance head-on)", "n.v < 0 and n.l < 0 after the map",
         bounded)
    case("normal_texel_nan", texel_stage("normal_texel_nan", (0.5, 0.5, 1.0), nan=True),
         "a normal map with NaN and Inf texels: finite, radiance in [0, 1]",
         "NaN spreads through mips and filtering unless sanitised on load", bounded)
    case("normal_map_backfacing", texel_stage("normal_map_backfacing", (1.0, 0.5, 0.02)),
         "a normal map tilting the normal 87 degrees away (n.v < 0 for the camera): "
         "radiance in [0, 1]", "perturbed normals facing away from the view", bounded)
    case("zero_area_uvs", texel_stage("zero_area_uvs", (0.8, 0.5, 0.6),
                                      st_coords=[(0.5, 0.5)] * 4),
         "all st equal (zero-area UV triangles) under a tilted normal map: no tangent "
         "frame, so the unmapped result cos 30 (closed form)", "0/0 tangents", flat)
    st = new_stage("collinear_uvs.usda")
    m = material(st, "/Looks/M", **LAMBERT)
    write_exr(TEX / "collinear.exr", np.broadcast_to(np.float32([0.8, 0.5, 0.6]),
                                                       (4, 4, 3)).copy())
    uv_texture(st, "/Looks/M", "N", "./textures/collinear.exr", "normal",
               Sdf.ValueTypeNames.Normal3f, raw=True,
               scale_bias=((2, 2, 2, 1), (-1, -1, -1, 0)))
    plate(st, mat=m, st_coords=[(0, 0), (0.5, 0.5), (1, 1), (0.25, 0.25)])
    sun(st, about_y=30.0, shadow=False)
    ortho_cam(st)
    case("collinear_uvs", save(st), "collinear st (a UV line) under a tilted normal map: "
         "the unmapped result cos 30 (closed form)", "Gram-Schmidt of a degenerate frame",
         flat)

    def authored(name, normals, mirror=False):
        st = new_stage(name + ".usda")
        m = material(st, "/Looks/M", **LAMBERT)
        p = plate(st, mat=m)
        if normals is not None:
            p.CreateNormalsAttr(normals)
            p.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
        if mirror:
            p.AddScaleOp().Set(Gf.Vec3f(-1, 1, 1))
        sun(st, about_y=30.0, shadow=False)
        ortho_cam(st)
        return save(st)

    nan = float("nan")
    for name, normals, what in (
            ("normals_zero", [(0, 0, 0)] * 4, "zero-length"),
            ("normals_unnormalized", [(0, 0, 7.5)] * 4, "unnormalised (length 7.5)"),
            ("normals_nan", [(nan, 0, 1)] * 4, "NaN")):
        case(name, authored(name, normals), f"{what} authored normals: the plate shades "
             "as its geometric normal, radiance cos 30 (closed form)",
             "normalize(0), an unnormalised n in the BRDF, NaN normals", flat)
    case("negative_scale", authored("negative_scale", None, mirror=True),
         "a plate mirrored by scale (-1,1,1): winding and normal flipped back, radiance "
         "cos 30 (closed form)", "a negative-determinant transform turns the normal around "
         "and swaps the front face", flat)


# ----------------------------------------------------------------------------- lights
def polygon_irradiance(points: np.ndarray, p: np.ndarray, n: np.ndarray) -> float:
    """Lambert's polygon form factor times pi: the irradiance of a unit-radiance polygon."""
    v = points - p
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    total = 0.0
    for i in range(len(v)):
        a, b = v[i], v[(i + 1) % len(v)]
        c = np.cross(a, b)
        total += math.acos(max(-1.0, min(1.0, float(a @ b)))) * float(c @ n) / np.linalg.norm(c)
    return abs(0.5 * total)


def lights():
    # A point light 1e-6 above the plate.
    st = new_stage("point_light_1e-6.usda")
    plate(st, mat=material(st, "/Looks/M", **LAMBERT))
    light = UsdLux.SphereLight.Define(st, "/World/Bulb")
    light.CreateIntensityAttr(1.0)
    light.CreateRadiusAttr(0.0)
    light.CreateTreatAsPointAttr(True)
    light.AddTranslateOp().Set(Gf.Vec3d(0, 0, 1e-6))
    oblique_cam(st)
    case("point_light_1e-6", save(st), "a point light 1e-6 above the plate: finite, "
         "<= half max in the EXR", "1/d^2 = 1e12 at the foot of the light",
         [{"kind": "bound", "stat": "max", "region": "all", "le": HALF_MAX}])
    # Sphere light descending through the plate: touching, intersecting, enclosing.
    frames = list(range(1, 17))
    r = 0.5
    heights = {f: 1.5 * (16 - f) / 15 for f in frames}        # 1.5 .. 0
    st = new_stage("sphere_light_through_plate.usda", 1, 16)
    plate(st, mat=material(st, "/Looks/M", **LAMBERT))
    light = UsdLux.SphereLight.Define(st, "/World/Bulb")
    light.CreateIntensityAttr(1.0)
    light.CreateRadiusAttr(r)
    set_anim(light.AddTranslateOp(), {f: Gf.Vec3d(0, 0, h) for f, h in heights.items()})
    oblique_cam(st, aperture=10.0)
    case("sphere_light_through_plate", save(st), "a sphere light (r 0.5, L 1) descending "
         "from 1.5 to 0 through the plate's centre: E/pi = min(1, (r/h)^2) (closed form; 1 "
         "= touching, then inside), never above L", "the horizon-aware form factor at and "
         "inside the sphere; clamp d >= r",
         [{"kind": "closed", "stat": "mean", "region": "centre1",
           "value": [min(1.0, (r / h) ** 2) if h > 0 else 1.0 for h in heights.values()],
           "rtol": 2e-2, "ref_rtol": 5e-2},
          {"kind": "bound", "stat": "max", "region": "all", "le": 1.0 + 5e-3,
           "ref_stat": "mean", "ref_le": 1.0 + 5e-3}],
         frames=frames, ref_frames=[1, 11, 16], width=33, height=33)
    # Elevation sweep of a sphere light against its form factor.
    elevs = [15, 30, 45, 60, 75, 90]
    d, r, L = 4.0, 0.5, 64.0
    st = new_stage("sphere_light_elevation.usda", 1, 6)
    plate(st, mat=material(st, "/Looks/M", **LAMBERT))
    light = UsdLux.SphereLight.Define(st, "/World/Bulb")
    light.CreateIntensityAttr(L)
    light.CreateRadiusAttr(r)
    set_anim(light.AddTranslateOp(), {
        i + 1: Gf.Vec3d(d * math.cos(math.radians(e)), 0, d * math.sin(math.radians(e)))
        for i, e in enumerate(elevs)})
    oblique_cam(st)
    case("sphere_light_elevation", save(st), "a sphere light (r 0.5, d 4, L 64) at "
         "elevation 15..90 degrees: E/pi = L (r/d)^2 sin(elevation) (closed form)",
         "the sphere's cap form factor across elevations",
         [{"kind": "closed", "stat": "mean", "region": "centre4",
           "value": [L * (r / d) ** 2 * math.sin(math.radians(e)) for e in elevs],
           "rtol": 2e-2, "ref_rtol": 5e-2}], frames=list(range(1, 7)), ref_frames=[1, 6])
    # A rect light straddling the horizon of the plate's centre.
    st = new_stage("rect_light_horizon.usda")
    plate(st, mat=material(st, "/Looks/M", **LAMBERT))
    rl = UsdLux.RectLight.Define(st, "/World/Rect")
    rl.CreateWidthAttr(2.0)
    rl.CreateHeightAttr(2.0)
    rl.CreateIntensityAttr(2.0)
    rl.AddTranslateOp().Set(Gf.Vec3d(1.0, 0.0, 0.5))
    rl.AddRotateYOp().Set(90.0)        # emits along -X, spans z in [-0.5, 1.5], y in [-1, 1]
    oblique_cam(st)
    above = np.array([[1, -1, 0], [1, 1, 0], [1, 1, 1.5], [1, -1, 1.5]], float)
    e = polygon_irradiance(above, np.zeros(3), np.array([0, 0, 1.0]))
    case("rect_light_horizon", save(st), "a 2x2 rect light (L 2) standing on the plate's "
         "horizon, a quarter below it: E/pi = L x the form factor of the part above "
         f"(closed form {2 * e / math.pi:.4f})", "the polygon form factor must be clipped "
         "at the horizon, not clamped per point",
         [{"kind": "closed", "stat": "mean", "region": "centre4", "value": 2 * e / math.pi,
           "rtol": 3e-2, "ref_rtol": 0.1}], spp=64)

    # Zero-size rect / disk / cylinder lights, normalize off (frame 1) and on (frame 2).
    def zero_size(name, kind, size):
        st = new_stage(name + ".usda", 1, 2)
        plate(st, mat=material(st, "/Looks/M", **LAMBERT))
        light = getattr(UsdLux, kind).Define(st, f"/World/{kind}")
        if kind == "RectLight":
            light.CreateWidthAttr(size)
            light.CreateHeightAttr(size)
        else:
            light.CreateRadiusAttr(size)
        if kind == "CylinderLight":
            light.CreateLengthAttr(size)
        light.AddTranslateOp().Set(Gf.Vec3d(0, 0.3, 1.5))
        light.CreateIntensityAttr(2.0)
        set_anim(light.CreateNormalizeAttr(), {1: False, 2: True})
        oblique_cam(st)
        return save(st)

    for kind in ("RectLight", "DiskLight", "CylinderLight"):
        short = kind[:-5].lower()
        twin = zero_size(f"zero_size_{short}_twin", kind, 1e-3)
        case(f"zero_size_{short}", zero_size(f"zero_size_{short}", kind, 0.0),
             f"a {short} light of size 0: without normalize (frame 1) it emits nothing "
             "(closed form 0); with normalize (frame 2) it is the limit of size 1e-3 (twin "
             f"{twin}) within 2 %", "power / area = 0/0; a 1/area anywhere gives Inf",
             [{"kind": "closed", "stat": "max", "region": "all", "value": [0.0, None],
               "atol": 1e-6},
              {"kind": "twin", "twin": twin, "stat": "mean_rel", "region": "all",
               "tol": 0.02, "ref_tol": 0.1, "frames": [2]}], frames=[1, 2])

    # Extreme intensities.
    st = new_stage("intensity_1e6.usda")
    plate(st, mat=material(st, "/Looks/M", **LAMBERT))
    sun(st, intensity=1e6, about_y=30.0, shadow=False)
    ortho_cam(st)
    case("intensity_1e6", save(st), "a 1e6-lux sun: finite, <= half max in the EXR (the "
         "exact value 2.8e5 does not fit fp16)", "fp16 targets overflow to Inf past 65504",
         [{"kind": "bound", "stat": "max", "region": "all", "le": HALF_MAX},
          {"kind": "bound", "stat": "min", "region": "centre", "ge": 6.0e4}])
    st = new_stage("intensity_1e-6.usda")
    plate(st, mat=material(st, "/Looks/M", **LAMBERT))
    sun(st, intensity=1e-6 * math.pi, about_y=30.0, shadow=False)
    ortho_cam(st)
    case("intensity_1e-6", save(st), "a 1e-6-lux-scale sun: radiance 1e-6 cos 30 (closed "
         "form) within fp16's subnormal step (6e-8), not flushed to zero",
         "values below fp16's smallest normal (6.1e-5)",
         [{"kind": "closed", "stat": "mean", "region": "centre",
           "value": 1e-6 * math.cos(math.radians(30)), "atol": 1.2e-7}])
    sun_texel = np.full((16, 32, 3), 0.2, np.float32)
    sun_texel[4, 20] = 1e5
    write_exr(TEX / "sun_texel.exr", sun_texel)
    st = new_stage("dome_sun_texel.usda")
    dome = UsdLux.DomeLight.Define(st, "/World/Dome")
    dome.CreateTextureFileAttr("./textures/sun_texel.exr")
    dome.CreateTextureFormatAttr("latlong")
    s = UsdGeom.Sphere.Define(st, "/World/Ball")
    s.CreateRadiusAttr(0.7)
    bind(s, material(st, "/Looks/M", diffuseColor=(0.8, 0.8, 0.8), roughness=0.05))
    plate(st, path="/World/Floor", z=-0.7, mat=material(st, "/Looks/F", **LAMBERT))
    oblique_cam(st)
    case("dome_sun_texel", save(st), "a lat-long dome with one 1e5 texel (a sun) over a "
         "glossy ball: finite, <= half max in the EXR", "the sun through the GGX "
         "prefilter, SH9 and a mirror-ish lobe", [{"kind": "bound", "stat": "max",
                                                   "region": "all", "le": HALF_MAX}])
    # MSAA edge of a 1e4-nit emitter over black.
    st = new_stage("emitter_edge.usda")
    g = UsdGeom.Mesh.Define(st, "/World/Emitter")
    tri = [(-0.83, -0.91, 0), (0.97, -0.37, 0), (-0.21, 0.88, 0)]
    g.CreatePointsAttr(tri)
    g.CreateFaceVertexCountsAttr([3])
    g.CreateFaceVertexIndicesAttr([0, 1, 2])
    g.CreateSubdivisionSchemeAttr("none")
    bind(g, material(st, "/Looks/M", diffuseColor=(0.0, 0.0, 0.0),
                     emissiveColor=(1e4, 1e4, 1e4), useSpecularWorkflow=1,
                     specularColor=(0.0, 0.0, 0.0)))
    ortho_cam(st)
    (ax, ay, _), (bx, by, _), (cx, cy, _) = tri
    area = 0.5 * abs((bx - ax) * (cy - ay) - (cx - ax) * (by - ay))
    px = 2.5 / 32
    case("emitter_edge", save(st), "a 1e4-nit emissive triangle over black: edge pixels "
         "in [0, 1e4] (no ringing, no Inf) and the image's sum = 1e4 x its area in pixels "
         f"({area / px ** 2:.1f}, closed form) within 3 %", "an MSAA resolve of 1e4 next to "
         "0; an Inf sample would make the pixel NaN",
         [{"kind": "bound", "stat": "max", "region": "all", "le": 1e4 * (1 + 1e-3)},
          {"kind": "closed", "stat": "sum", "region": "all", "value": 1e4 * area / px ** 2,
           "rtol": 0.03}])
    # Opacity 0, 1e-6 and at the threshold.
    def veil(name, opacity, threshold=None):
        st = new_stage(name + ".usda")
        plate(st, mat=material(st, "/Looks/B", **LAMBERT))
        inputs = dict(LAMBERT, diffuseColor=(0.0, 0.0, 0.0), opacity=opacity)
        if threshold is not None:
            inputs = dict(LAMBERT, diffuseColor=(0.0, 0.0, 0.0), opacity=opacity,
                          opacityThreshold=threshold)
        if opacity is not None:
            plate(st, path="/World/Veil", z=0.5, size=1.0, mat=material(st, "/Looks/V",
                                                                     **inputs))
        sun(st, about_y=30.0, shadow=False)
        ortho_cam(st)
        return save(st)

    c30 = math.cos(math.radians(30))
    for name, opacity, what in (("opacity_0", 0.0, "0"), ("opacity_1e-6", 1e-6, "1e-6")):
        case(name, veil(name, opacity), f"a black, non-reflecting veil of opacity {what} "
             "over a white Lambert plate: the plate shows through, cos 30 (closed form)",
             "alpha 0 in the blend and in the resolve; a 1/alpha un-premultiply",
             [{"kind": "closed", "stat": "mean", "region": "centre", "value": c30,
               "rtol": 3e-3}, {"kind": "bound", "stat": "min", "region": "all",
                               "ge": 0.0}])
    case("opacity_threshold_edge", veil("opacity_threshold_edge", 0.5, 0.5),
         "a black veil whose opacity equals its opacityThreshold (0.5): kept (the spec "
         "cuts only opacity < threshold), so the centre is black (closed form 0)",
         "the comparison at equality",
         [{"kind": "closed", "stat": "mean", "region": "centre", "value": 0.0,
           "atol": 2e-3}])


# ----------------------------------------------------------------------------- dome
def latlong_direction_texture(w=64, h=32):
    """Texels (0.5 + 0.4 d) of the lat-long direction d: continuous across the seam and at
    both poles, so any seam in the mirror ball is the renderer's."""
    v = (np.arange(h) + 0.5) / h
    u = (np.arange(w) + 0.5) / w
    theta = np.pi * v[:, None]                  # 0 at the top row (+Y pole)
    phi = 2 * np.pi * u[None, :]
    d = np.stack([np.sin(theta) * np.sin(phi) + 0 * phi, np.cos(theta) + 0 * phi,
                  np.sin(theta) * np.cos(phi)], -1)
    return (0.5 + 0.4 * d).astype(np.float32)


def dome_cases():
    write_exr(TEX / "latlong_smooth.exr", latlong_direction_texture())
    for name, pole in (("latlong_mirror_ball", None), ("latlong_pole_mirror_ball", "Z")):
        st = new_stage(name + ".usda")
        dome = UsdLux.DomeLight.Define(st, "/World/Dome")
        dome.CreateTextureFileAttr("./textures/latlong_smooth.exr")
        dome.CreateTextureFormatAttr("latlong")
        if pole:
            # Turned so that a pole and the seam face the camera.
            dome.AddRotateXOp().Set(90.0)
        s = UsdGeom.Sphere.Define(st, "/World/Ball")
        s.CreateRadiusAttr(1.0)
        bind(s, material(st, "/Looks/M", metallic=1.0, diffuseColor=(1.0, 1.0, 1.0),
                         roughness=0.0))
        ortho_cam(st)
        case(name, save(st), "a mirror ball in a smooth lat-long environment (0.5 + 0.4 d)"
             + (" turned so a pole and the seam face the camera" if pole else "") +
             ": no seam or pole spike - the largest second difference inside 0.8 of the "
             "radius <= 0.12 (the smooth map's own is <= 0.05 at this pixel pitch)",
             "atan(0,0) at the poles, the u wrap at the seam, mip selection by derivatives",
             [{"kind": "smooth", "region": "ball0.8", "le": 0.12, "ref_le": 0.3}],
             width=48, height=48)
    # The prefilter's sample count sweep.
    rng = np.random.default_rng(7)
    noisy = (0.2 + 0.8 * rng.random((32, 64, 3))).astype(np.float32)
    noisy[8:10, 40:42] = 40.0
    write_exr(TEX / "latlong_noisy.exr", noisy)
    st = new_stage("prefilter_sweep.usda")
    dome = UsdLux.DomeLight.Define(st, "/World/Dome")
    dome.CreateTextureFileAttr("./textures/latlong_noisy.exr")
    dome.CreateTextureFormatAttr("latlong")
    s = UsdGeom.Sphere.Define(st, "/World/Ball")
    s.CreateRadiusAttr(1.0)
    bind(s, material(st, "/Looks/M", metallic=1.0, diffuseColor=(1.0, 1.0, 1.0),
                     roughness=0.35))
    ortho_cam(st)
    case("prefilter_sweep", save(st), "dome_prefilter_samples 4, 8, 16, 32 against 256: "
         "the RMS error falls (each step <= 1.05 x the last) and the log-log slope <= -0.3 "
         "(Monte Carlo: -0.5)", "the prefilter's importance sampling must converge, not "
         "plateau on a bias", [{"kind": "sweep", "setting": "dome_prefilter_samples",
                                "values": [4, 8, 16, 32], "target": 256, "region": "covered",
                                "slope_le": -0.3}],
         settings={"dome_resolution": 64})


# ----------------------------------------------------------------------------- shadows
def shadow_scene(st, light_kind="sun", caster=True, shadow=True):
    plate(st, mat=material(st, "/Looks/M", **LAMBERT))
    if caster:
        c = UsdGeom.Cube.Define(st, "/World/Caster")
        c.CreateSizeAttr(0.8)
        c.AddTranslateOp().Set(Gf.Vec3d(-0.6, 0, 0.4))       # touching the plate
        bind(c, material(st, "/Looks/C", **LAMBERT))


def shadows():
    # Acne at grazing light: the unoccluded plate equals the shadow-free twin.
    frames = list(range(1, 7))
    angles = {f: 60.0 + 5 * (f - 1) for f in frames}       # 60 .. 85 degrees from the normal
    for name, shadow in (("shadow_grazing", True), ("shadow_grazing_twin", False)):
        st = new_stage(name + ".usda", 1, 6)
        plate(st, mat=material(st, "/Looks/M", **LAMBERT))
        sun(st, about_y=angles, shadow=shadow)
        ortho_cam(st)
        save(st)
    case("shadow_grazing", "shadow_grazing.usda", "a shadowed sun at 60..85 degrees on a "
         "bare plate: equal to the same plate with shadows off (twin) within 1 % - no acne",
         "n.l -> 0 stretches each shadow texel over the receiver: depth bias must grow "
         "with the slope", [{"kind": "twin", "twin": "shadow_grazing_twin.usda",
                             "stat": "max_rel", "region": "all", "tol": 0.01}],
         frames=frames, ref_frames=[1, 6])
    # Shadow resolution sweep against the exact (reference) shadow.
    st = new_stage("shadow_resolution_sweep.usda")
    shadow_scene(st)
    sun(st, about_y=-40.0)
    ortho_cam(st)
    case("shadow_resolution_sweep", save(st), "shadow_resolution 256, 512, 1024, 2048 of a "
         "cube's shadow: mean abs error against the traced shadow non-increasing (each "
         "step <= the last + 0.002)", "a shadow map's error must fall with its resolution",
         [{"kind": "sweep_ref", "setting": "shadow_resolution",
           "values": [256, 512, 1024, 2048], "region": "all", "slack": 0.002}],
         width=48, height=48)
    # Caster touching the receiver: contact shadow, no peter-panning.
    st = new_stage("shadow_contact.usda")
    shadow_scene(st)
    sun(st, about_y=-40.0)
    ortho_cam(st)
    px = 2.5 / 48

    def box(x0, x1, y0, y1):        # world XY on the plate -> image fractions (row 0 top)
        return [(x0 + 1.25) / 2.5, (1.25 - y1) / 2.5, (x1 + 1.25) / 2.5, (1.25 - y0) / 2.5]

    case("shadow_contact", save(st), "a cube standing on the plate, sun at 40 degrees: "
         "the plate one pixel past the cube's shadow-side base is dark (<= 0.1 of the lit "
         "plate) - no gap (peter-panning) wider than a pixel; and the image within the "
         "preset's FLIP budget of the traced one", "bias pushes the shadow away from the "
         "contact", [{"kind": "contact", "box": box(-0.2 + px, -0.2 + 2 * px, -0.3, 0.3),
                      "lit_box": box(0.7, 1.2, -0.3, 0.3), "le": 0.1},
          {"kind": "reference"}], width=48, height=48, spp=32)
    # A light 1e4 away and one 1e-3 away.
    st = new_stage("spot_far_1e4.usda")
    shadow_scene(st)
    spot = UsdLux.SphereLight.Define(st, "/World/Spot")
    spot.CreateRadiusAttr(1.0)
    spot.CreateIntensityAttr(1e8)      # L r^2/d^2 = 1: E/pi = cos(theta)
    sh = UsdLux.ShapingAPI.Apply(spot.GetPrim())
    sh.CreateShapingConeAngleAttr(0.05)
    sh.CreateShapingConeSoftnessAttr(0.0)
    spot.AddTranslateOp().Set(Gf.Vec3d(-1e4 * math.sin(math.radians(40)), 0,
                                       1e4 * math.cos(math.radians(40))))
    spot.AddRotateYOp().Set(-40.0)
    ortho_cam(st)
    case("spot_far_1e4", save(st), "a spot 1e4 away (r 1, cone 0.05 deg) lighting the "
         "cube on the plate at 40 degrees: the lit plate = cos 40 (closed form) and the "
         "image within the preset's FLIP budget of the traced one",
         "the shadow frustum spans 1e4 with a 2-unit footprint: depth precision and bias "
         "in world units", [{"kind": "closed", "stat": "median", "region": "box",
                             "box": [0.8, 0.1, 1.0, 0.9],
                             "value": math.cos(math.radians(40)), "rtol": 0.02,
                             "ref_rtol": 0.05}, {"kind": "reference"}],
         width=48, height=48, spp=32)
    st = new_stage("spot_near_1e-4.usda")
    plate(st, mat=material(st, "/Looks/M", **LAMBERT))
    spot = UsdLux.SphereLight.Define(st, "/World/Spot")
    spot.CreateRadiusAttr(0.0)
    spot.CreateTreatAsPointAttr(True)
    spot.CreateIntensityAttr(1e-8)
    sh = UsdLux.ShapingAPI.Apply(spot.GetPrim())
    sh.CreateShapingConeAngleAttr(80.0)
    spot.AddTranslateOp().Set(Gf.Vec3d(0, 0, 1e-4))
    oblique_cam(st)
    for name, shadow in (("spot_near_1e-4", True), ("spot_near_1e-4_twin", False)):
        if not shadow:
            spot.GetPrim().CreateAttribute("inputs:shadow:enable",
                                           Sdf.ValueTypeNames.Bool).Set(False)
        st.GetRootLayer().Export(str(HERE / (name + ".usda")))
    case("spot_near_1e-4", "spot_near_1e-4.usda", "a shadowed point spot 1e-4 above a "
         "bare plate: equal to the shadow-free twin within 1 % - no acne from a shadow "
         "frustum whose near plane is below 1e-4", "near plane and bias at 1e-4",
         [{"kind": "twin", "twin": "spot_near_1e-4_twin.usda", "stat": "mean_rel",
           "region": "all", "tol": 0.01}])
    st = new_stage("sphere_near_1e-3.usda")
    shadow_scene(st)
    b = UsdLux.SphereLight.Define(st, "/World/Bulb")
    b.CreateRadiusAttr(1e-4)
    b.CreateIntensityAttr(1.0)
    b.AddTranslateOp().Set(Gf.Vec3d(0.6, 0.0, 1e-3))
    oblique_cam(st)
    case("sphere_near_1e-3", save(st), "a shadowed sphere light (r 1e-4) 1e-3 above the "
         "plate beside a cube: finite, <= half max, within the preset's FLIP budget of the "
         "traced image", "an omni shadow map 1e-3 from its receiver",
         [{"kind": "bound", "stat": "max", "region": "all", "le": HALF_MAX},
          {"kind": "reference"}], spp=32)
    # The light moves: the shadow follows continuously.
    frames = list(range(1, 13))
    st = new_stage("shadow_moving_light.usda", 1, 12)
    shadow_scene(st)
    s = sun(st, about_y={f: -60.0 + 5.0 * (f - 1) for f in frames})
    assert s
    ortho_cam(st)
    thetas = [math.radians(60.0 - 5.0 * (f - 1)) for f in frames]
    # Seen from above, the cube's top is lit like the plate; its shadow on the plate is the
    # 0.8 x (0.8 tan theta) rectangle past its base (cut by the 2.5-unit view).
    means = [math.cos(t) * (1 - 0.8 * min(0.8 * math.tan(t), 1.45) / 6.25) for t in thetas]
    case("shadow_moving_light", save(st), "a sun swinging from -60 to -5 degrees over the "
         "cube (frames 1-12): the image mean = cos(theta) (1 - shadow area / view area) "
         "(closed form, +-0.006: one pixel column of shadow) every frame - no popping or "
         "swimming of the shadow map's fit", "refits of the shadow frustum as the light "
         "moves", [{"kind": "closed", "stat": "mean", "region": "all", "value": means,
                    "atol": 0.006, "ref_atol": 0.01},
                   {"kind": "smooth_series", "stat": "mean", "region": "all", "le": 0.02}],
         frames=frames, ref_frames=[1, 12], width=48, height=48)


# ----------------------------------------------------------------------------- geometry
def grid_mesh(st, path, n, size=2.0, z=0.0):
    """An n x n quad grid over [-size, size]^2 (2 n^2 triangles)."""
    xs = np.linspace(-size, size, n + 1)
    gx, gy = np.meshgrid(xs, xs)
    pts = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)], -1)
    i = np.arange(n)
    a = (i[None, :] + (n + 1) * i[:, None]).ravel()
    quads = np.stack([a, a + 1, a + n + 2, a + n + 1], -1).ravel()
    m = UsdGeom.Mesh.Define(st, path)
    m.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    m.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(n * n, 4, np.int32)))
    m.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(quads.astype(np.int32)))
    m.CreateSubdivisionSchemeAttr("none")
    return m


def geometry():
    def lit(st):
        sun(st, about_y=30.0, shadow=False)
        ortho_cam(st, aperture=50.0)

    st = new_stage("one_quad_twin.usda")
    plate(st, mat=material(st, "/Looks/M", **LAMBERT))
    lit(st)
    save(st)
    c30 = math.cos(math.radians(30))
    twin = [{"kind": "twin", "twin": "one_quad_twin.usda", "stat": "max_abs",
             "region": "all", "tol": 0.01}]
    # Sub-pixel triangles: 40 x 40 quads over a plate that covers 26 x 26 pixels.
    st = new_stage("subpixel_triangles.usda")
    m = grid_mesh(st, "/World/Plate", 40)
    bind(m, material(st, "/Looks/M", **LAMBERT))
    lit(st)
    case("subpixel_triangles", save(st), "a plate of 3,200 triangles of 0.2 pixel each: "
         "the same image as one quad (twin), max difference <= 0.01 - coverage stable, no "
         "cracks", "sub-pixel triangles are missed or double-hit at shared edges",
         twin)
    # Long thin triangles: a fan of 200 slivers (aspect ~ 1000:1).
    st = new_stage("thin_triangles.usda")
    n = 200
    ys = np.linspace(-2, 2, n + 1)
    pts = [(-2.0, -2.0, 0.0)] + [(2.0, float(y), 0.0) for y in ys] + [(-2.0, 2.0, 0.0)]
    counts, idx = [], []
    for k in range(n):
        counts.append(3)
        idx += [0, k + 1, k + 2]
    counts.append(3)
    idx += [0, n + 1, n + 2]
    g = UsdGeom.Mesh.Define(st, "/World/Plate")
    g.CreatePointsAttr(pts)
    g.CreateFaceVertexCountsAttr(counts)
    g.CreateFaceVertexIndicesAttr(idx)
    g.CreateSubdivisionSchemeAttr("none")
    bind(g, material(st, "/Looks/M", **LAMBERT))
    lit(st)
    case("thin_triangles", save(st), "a plate as a fan of 200 long slivers (4 x 0.02 "
         "units, aspect 200:1, meeting at one vertex): the same image as one quad (twin) "
         "within 0.01", "slivers and a 200-valent vertex: cracks along shared edges",
         twin)
    # T-junctions along a slanted seam.
    st = new_stage("t_junctions.usda")
    k = 9
    left_top, left_bot = (-0.3, 2.0), (0.3, -2.0)
    pts = [(-2, -2, 0), left_bot + (0,), left_top + (0,), (-2, 2, 0)]
    seam = [(left_bot[0] + (left_top[0] - left_bot[0]) * j / k,
             left_bot[1] + (left_top[1] - left_bot[1]) * j / k, 0.0) for j in range(k + 1)]
    right = [(2.0, -2 + 4 * j / k, 0.0) for j in range(k + 1)]
    base = len(pts)
    pts += seam + right
    counts, idx = [4], [0, 1, 2, 3]
    for j in range(k):
        counts.append(4)
        idx += [base + j, base + k + 1 + j, base + k + 2 + j, base + j + 1]
    g = UsdGeom.Mesh.Define(st, "/World/Plate")
    g.CreatePointsAttr(pts)
    g.CreateFaceVertexCountsAttr(counts)
    g.CreateFaceVertexIndicesAttr(idx)
    g.CreateSubdivisionSchemeAttr("none")
    bind(g, material(st, "/Looks/M", **LAMBERT))
    lit(st)
    case("t_junctions", save(st), "a coarse quad meeting 9 fine quads along a slanted "
         "seam with 8 T-junction vertices: the same image as one quad (twin) within 0.01 "
         "- no cracks", "T-vertices do not lie exactly on the long edge in float: pixels "
         "along the seam can fall between both", twin)
    # A big mesh at 64 px: a PointInstancer of 32 x 32-quad tiles.
    for name, tiles, slow in (("big_mesh_64px", 8, False), ("big_mesh_1m_64px", 22, True)):
        st = new_stage(name + ".usda")
        inst = UsdGeom.PointInstancer.Define(st, "/World/Tiles")
        proto = grid_mesh(st, "/World/Tiles/Protos/Tile", 32, size=2.0 / tiles)
        bind(proto, material(st, "/Looks/M", **LAMBERT))
        inst.CreatePrototypesRel().SetTargets([proto.GetPath()])
        c = (np.arange(tiles) + 0.5) * (4.0 / tiles) - 2.0
        gx, gy = np.meshgrid(c, c)
        pos = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], -1).astype(np.float32)
        inst.CreatePositionsAttr(Vt.Vec3fArray.FromNumpy(pos))
        inst.CreateProtoIndicesAttr(Vt.IntArray.FromNumpy(np.zeros(len(pos), np.int32)))
        lit(st)
        tris = tiles * tiles * 2 * 32 * 32
        case(name, save(st), f"{tiles}x{tiles} instances of a 2,048-triangle tile "
             f"({tris:,} triangles) tiling the plate at 64 px: the same image as one quad "
             "(twin) within 0.01 - full coverage, no cracks between tiles",
             "many triangles per pixel and instance seams in float",
             [dict(twin[0])], width=64, height=64, group="issue 17", slow=slow, spp=4)
    del c30


# ----------------------------------------------------------------------------- textures
def textures():
    n = 64
    yy, xx = np.mgrid[0:n, 0:n]
    check = ((xx // 4 + yy // 4) % 2 * 255).astype(np.uint8)
    write_png(TEX / "checker.png", np.stack([check] * 3, -1))
    # Minification sweep through an animated UsdTransform2d scale.
    frames = [1, 2, 3, 4, 5]
    scales = {1: 0.25, 2: 1.0, 3: 4.0, 4: 16.0, 5: 64.0}
    st = new_stage("texture_minified.usda", 1, 5)
    m = material(st, "/Looks/M", **LAMBERT)
    rd = UsdShade.Shader.Define(st, "/Looks/M/st")
    rd.CreateIdAttr("UsdPrimvarReader_float2")
    rd.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    tr = UsdShade.Shader.Define(st, "/Looks/M/T2d")
    tr.CreateIdAttr("UsdTransform2d")
    tr.CreateInput("in", Sdf.ValueTypeNames.Float2).ConnectToSource(
        rd.CreateOutput("result", Sdf.ValueTypeNames.Float2))
    set_anim(tr.CreateInput("scale", Sdf.ValueTypeNames.Float2).GetAttr(),
             {f: Gf.Vec2f(s, s) for f, s in scales.items()})
    uv_texture(st, "/Looks/M", "D", "./textures/checker.png", "diffuseColor",
               Sdf.ValueTypeNames.Color3f,
               st_reader=tr.CreateOutput("result", Sdf.ValueTypeNames.Float2))
    plate(st, mat=m, st_coords=QUAD_ST)
    sun(st, intensity=math.pi, shadow=False)
    ortho_cam(st, aperture=40.0)
    case("texture_minified", save(st), "a 4-texel checker (black/white) at 1/4..64 "
         "repeats over 32 px (frames 1-5, up to 128 texels a pixel): the mean stays 0.5 "
         "(closed form, +-0.03) and, from 16 repeats on, no sparkles (pixel std <= 0.05)",
         "mip selection under extreme minification", [
             {"kind": "closed", "stat": "mean", "region": "centre",
              "value": [None, 0.5, 0.5, 0.5, 0.5], "atol": 0.03},
             {"kind": "bound", "stat": "std", "region": "centre", "le": 0.05,
              "frames": [4, 5], "ref_le": 0.5 / math.sqrt(16) * 1.3}], frames=frames, ref_frames=[5], group="issue 17")
    st = new_stage("texture_grazing.usda")
    m = material(st, "/Looks/M", **LAMBERT)
    uv_texture(st, "/Looks/M", "D", "./textures/checker.png", "diffuseColor",
               Sdf.ValueTypeNames.Color3f)
    g = UsdGeom.Mesh.Define(st, "/World/Plate")
    g.CreatePointsAttr([(-100, -2, 0), (100, -2, 0), (100, 2, 0), (-100, 2, 0)])
    g.CreateFaceVertexCountsAttr([4])
    g.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    g.CreateSubdivisionSchemeAttr("none")
    UsdGeom.PrimvarsAPI(g).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                         UsdGeom.Tokens.vertex).Set(
        [(0, 0), (200, 0), (200, 4), (0, 4)])
    g.AddRotateYOp().Set(85.0)            # the view meets the plate at 85 degrees
    bind(g, m)
    sun(st, intensity=math.pi, shadow=False, about_y=85.0)     # along the plate's normal
    ortho_cam(st)
    case("texture_grazing", save(st), "the checker on a plate seen at 85 degrees (each "
         "pixel column spans ~12 texels along the view), lit along its normal: the mean "
         "0.5 (closed form) +-0.05, no sparkles (pixel std over the plate <= 0.08)",
         "anisotropic footprints: isotropic mips over-blur, no mips alias",
         [{"kind": "closed", "stat": "mean", "region": "covered", "value": 0.5,
           "atol": 0.05, "ref_atol": 0.05},
          {"kind": "bound", "stat": "std", "region": "covered", "le": 0.08,
           "ref_le": 0.5 / math.sqrt(16) * 1.3}],
         group="issue 17")
    # UDIM seams: ten tiles of the same grey, sampled across every seam.
    grey = np.full((16, 16, 3), 128, np.uint8)
    for t in range(1001, 1011):
        write_png(TEX / f"udim_grey.{t}.png", grey)
    st = new_stage("udim_seams.usda")
    m = material(st, "/Looks/M", **LAMBERT)
    uv_texture(st, "/Looks/M", "D", "./textures/udim_grey.<UDIM>.png", "diffuseColor",
               Sdf.ValueTypeNames.Color3f, fallback=(1.0, 0.0, 0.0, 1.0))
    plate(st, mat=m, st_coords=[(0, 0), (10, 0), (10, 1), (0, 1)])
    sun(st, intensity=math.pi, shadow=False)
    ortho_cam(st, aperture=40.0)
    g128 = ((128 / 255 + 0.055) / 1.055) ** 2.4
    case("udim_seams", save(st), "ten UDIM tiles (1001-1010) of one grey across a 32-px "
         "plate (3 px a tile): every covered pixel = the grey's linear value "
         f"{g128:.4f} (closed form) within 0.01 - no fallback red, no black seam",
         "floor(st) at tile edges, per-tile clamping and mip selection across tiles",
         [{"kind": "closed", "stat": "maxdev", "region": "covered", "value": g128,
           "atol": 0.01}], group="issue 17")


# ----------------------------------------------------------------------------- placement
def placed_scene(name, offset=0.0, s=1.0, mpu=1.0):
    """Plate, ball and a shadowed sphere light seen by a perspective camera, all moved by
    ``offset`` along X and Z and scaled by ``s`` (with metersPerUnit ``mpu``)."""
    st = new_stage(name)
    UsdGeom.SetStageMetersPerUnit(st, mpu)
    o = Gf.Vec3d(offset, 0, offset)
    world = UsdGeom.Xform.Define(st, "/World")
    world.AddTranslateOp().Set(o)
    g = UsdGeom.Mesh.Define(st, "/World/Plate")
    g.CreatePointsAttr([(-2 * s, -2 * s, 0), (2 * s, -2 * s, 0), (2 * s, 2 * s, 0),
                        (-2 * s, 2 * s, 0)])
    g.CreateFaceVertexCountsAttr([4])
    g.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    g.CreateSubdivisionSchemeAttr("none")
    bind(g, material(st, "/Looks/M", **LAMBERT))
    b = UsdGeom.Sphere.Define(st, "/World/Ball")
    b.CreateRadiusAttr(0.5 * s)
    b.AddTranslateOp().Set(Gf.Vec3d(0.2 * s, 0.1 * s, 0.5 * s))
    bind(b, material(st, "/Looks/B", diffuseColor=(0.7, 0.5, 0.3), roughness=0.3))
    light = UsdLux.SphereLight.Define(st, "/World/Bulb")
    light.CreateRadiusAttr(0.2 * s)
    light.CreateIntensityAttr(30.0)
    light.AddTranslateOp().Set(Gf.Vec3d(-1.5 * s, -1.0 * s, 2.5 * s))
    cam = UsdGeom.Camera.Define(st, "/World/cam")
    cam.CreateFocalLengthAttr(35.0)
    cam.CreateHorizontalApertureAttr(36.0)
    cam.CreateVerticalApertureAttr(36.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.5 * s, 50 * s))
    cam.AddTranslateOp().Set(Gf.Vec3d(0, -6 * s, 5 * s))
    cam.AddRotateXOp().Set(50.0)
    return save(st)


def placement():
    placed_scene("placed_origin.usda")
    for name, off in (("far_origin_1e5", 1e5), ("far_origin_1e7", 1e7)):
        case(name, placed_scene(name + ".usda", offset=off),
             f"plate, ball, shadowed sphere light and camera moved {off:.0e} along X and Z: "
             "the same image as at the origin (twin placed_origin.usda), mean relative "
             "difference <= 1 %", "fp32 ulp at 1e5 is 0.008, at 1e7 1.0: positions, "
             "normals, shadow depths and the depth buffer", [
                 {"kind": "twin", "twin": "placed_origin.usda", "stat": "mean_rel",
                  "region": "all", "tol": 0.01, "ref_tol": 0.03}],
             group="issue 17", width=48, height=48, spp=16, camera="/World/cam")
    for name, mpu, s in (("meters_per_unit_0.001", 0.001, 1000.0),
                         ("meters_per_unit_1000", 1000.0, 0.001)):
        case(name, placed_scene(name + ".usda", s=s, mpu=mpu),
             f"the placed scene in units of {mpu} m (every length x {s:g}): the same image "
             "(twin placed_origin.usda), mean relative difference <= 1 %",
             "biases, epsilons and clip planes in absolute scene units", [
                 {"kind": "twin", "twin": "placed_origin.usda", "stat": "mean_rel",
                  "region": "all", "tol": 0.01, "ref_tol": 0.03}],
             group="issue 17", width=48, height=48, spp=16, camera="/World/cam")
    # Clipping 1e-4 .. 1e6 with surfaces 1e-3 apart at 1e3.
    st = new_stage("clip_range_coplanar.usda")
    red = material(st, "/Looks/Red", useSpecularWorkflow=1, specularColor=(0.0, 0.0, 0.0),
                   diffuseColor=(1.0, 0.0, 0.0))
    green = material(st, "/Looks/Green", useSpecularWorkflow=1,
                     specularColor=(0.0, 0.0, 0.0), diffuseColor=(0.0, 1.0, 0.0))
    plate(st, path="/World/Front", size=600.0, z=-1000.0, mat=red)
    plate(st, path="/World/Back", size=600.0, z=-1000.001, mat=green)
    sun(st, shadow=False)
    cam = UsdGeom.Camera.Define(st, "/cam")
    cam.CreateFocalLengthAttr(35.0)
    cam.CreateHorizontalApertureAttr(36.0)
    cam.CreateVerticalApertureAttr(36.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(1e-4, 1e6))
    cam.AddRotateXOp().Set(20.0)
    case("clip_range_coplanar", save(st), "clippingRange 1e-4..1e6, a red plate 1e-3 in "
         "front of a green one at 1e3 (seen at 20 degrees): every covered pixel red "
         "(fraction green = 0) - no z-fighting", "a near/far ratio of 1e10: only reversed-Z "
         "with a float depth buffer separates 1e-6 relative depth",
         [{"kind": "zfight", "le": 0.0}], group="issue 17")


# ----------------------------------------------------------------------------- animation
def animation():
    frames = list(range(1, 22))
    keys = {1: 0.0, 11: 1e6, 21: 0.0}
    st = new_stage("anim_intensity.usda", 1, 21)
    plate(st, mat=material(st, "/Looks/M", **LAMBERT))
    sun(st, intensity=keys, shadow=False)
    ortho_cam(st)
    vals = [1e6 * (1 - abs(f - 11) / 10) / math.pi for f in frames]
    case("anim_intensity", save(st), "a sun's intensity keyed 0 -> 1e6 -> 0 over frames "
         "1-21 on white Lambert: E/pi (closed form, 1 %) while it fits fp16 (frames 1-3, "
         "19-21), clamped within [6e4, half max] above, frames f and 22-f equal",
         "the ramp crosses fp16's range; the shadow/no-shadow code and caches must not "
         "keep a frame's value", [
             {"kind": "closed", "stat": "mean", "region": "centre",
              "value": [v if v < 6e4 else None for v in vals], "rtol": 1e-2, "atol": 1e-4},
             {"kind": "bound", "stat": "min", "region": "centre", "ge": 6e4,
              "frames": [f for f, v in zip(frames, vals) if v >= 6.5e4]},
             {"kind": "bound", "stat": "max", "region": "all", "le": HALF_MAX},
             {"kind": "symmetric", "stat": "mean", "region": "centre", "tol": 1e-3}],
         frames=frames, ref_frames=[1, 2, 11], group="issue 17")
    st = new_stage("anim_roughness.usda", 1, 21)
    s = UsdGeom.Sphere.Define(st, "/World/Ball")
    s.CreateRadiusAttr(1.0)
    bind(s, material(st, "/Looks/M", diffuseColor=(0.2, 0.3, 0.6),
                     roughness={1: 0.0, 21: 1.0}))
    b = UsdLux.SphereLight.Define(st, "/World/Bulb")
    b.CreateRadiusAttr(0.2)
    b.CreateIntensityAttr(40.0)
    b.AddTranslateOp().Set(Gf.Vec3d(1.5, 1.5, 3.0))
    ortho_cam(st)
    case("anim_roughness", save(st), "roughness keyed 0 -> 1 over frames 1-21 on a ball "
         "under a sphere light: the ball's mean changes smoothly (each step <= 5 % of the "
         "largest mean)", "the roughness floor, the lobe's energy factor and the "
         "representative point across the whole range",
         [{"kind": "continuity", "stat": "mean", "region": "covered", "max_step": 0.05}],
         frames=frames, ref_frames=[1, 11, 21], group="issue 17")
    frames = list(range(1, 12))
    scales = {f: 1.0 - 0.2 * (f - 1) for f in frames}      # 1 .. 0 .. -1
    st = new_stage("anim_scale_through_zero.usda", 1, 11)
    s = UsdGeom.Sphere.Define(st, "/World/Ball")
    s.CreateRadiusAttr(1.0)
    set_anim(s.AddScaleOp(), {f: Gf.Vec3f(v, v, v) for f, v in scales.items()})
    bind(s, material(st, "/Looks/M", diffuseColor=(0.8, 0.8, 0.8), roughness=0.4))
    sun(st, about_y=20.0)
    ortho_cam(st)
    rpx = 32 / 2.5
    case("anim_scale_through_zero", save(st), "a ball scaled 1 -> 0 -> -1 (frames 1-11): "
         "its coverage = pi (r s)^2 pixels (closed form, 5 % + 3 px), nothing at s = 0, and "
         "frames f and 12-f equal (a sphere is point-symmetric)",
         "a singular transform (normal matrix 1/0) and a mirrored one",
         [{"kind": "closed", "stat": "coverage", "region": "all",
           "value": [math.pi * (rpx * v) ** 2 for v in scales.values()], "rtol": 0.05,
           "atol": 3.0},
          {"kind": "symmetric", "stat": "mean", "region": "all", "tol": 2e-3}],
         frames=frames, ref_frames=[1, 6, 11], group="issue 17")


# ----------------------------------------------------------------------------- bad values
def bad_values():
    st = new_stage("nan_attributes.usda")
    plate(st, mat=material(st, "/Looks/M", **LAMBERT))
    bad = UsdGeom.Mesh.Define(st, "/World/BadPoints")
    bad.CreatePointsAttr([(0, 0, 1), (float("nan"), 0, 1), (0, 1, 1)])
    bad.CreateFaceVertexCountsAttr([3])
    bad.CreateFaceVertexIndicesAttr([0, 1, 2])
    x = UsdGeom.Sphere.Define(st, "/World/InfBall")
    x.CreateRadiusAttr(0.3)
    x.AddTranslateOp().Set(Gf.Vec3d(float("inf"), 0, 1))
    r = UsdGeom.Sphere.Define(st, "/World/NanRough")
    r.CreateRadiusAttr(0.2)
    r.AddTranslateOp().Set(Gf.Vec3d(5.0, 5.0, 0.5))
    bind(r, material(st, "/Looks/N", roughness=float("nan"), metallic=float("nan")))
    light = UsdLux.SphereLight.Define(st, "/World/NanLight")
    light.CreateIntensityAttr(float("nan"))
    light.AddTranslateOp().Set(Gf.Vec3d(0, 0, 2))
    sun(st, about_y=30.0, shadow=False)
    ortho_cam(st)
    case("nan_attributes", save(st), "NaN points, an Inf translate, NaN roughness/metallic "
         "and a NaN light intensity beside a white Lambert plate: the plate = cos 30 "
         "(closed form) and a warning names each bad prim",
         "NaN/Inf authored attributes spread through bounds, shadow fits and the BRDF",
         [{"kind": "closed", "stat": "mean", "region": "centre",
           "value": math.cos(math.radians(30)), "rtol": 3e-3},
          {"kind": "warns", "prims": ["/World/BadPoints", "/World/InfBall",
                                      "/World/NanLight", "/Looks/N"]}])


def main(argv: list[str] | None = None) -> None:
    global HERE, TEX
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", help="write the corpus here (default: beside this script; "
                    "the README table is only updated there)")
    args = ap.parse_args(argv)
    in_place = args.out is None
    if not in_place:
        HERE = Path(args.out).resolve()
        TEX = HERE / "textures"
    HERE.mkdir(parents=True, exist_ok=True)
    for p in HERE.glob("*.usda"):
        p.unlink()
    TEX.mkdir(exist_ok=True)
    for p in TEX.glob("*"):
        p.unlink()
    os.chdir(HERE)
    for build in (furnaces, mirrors, grazing, normal_maps, lights, dome_cases, shadows,
                  geometry, textures, placement, animation, bad_values):
        build()
    names = [c["name"] for c in CASES]
    assert len(names) == len(set(names)), "duplicate case names"
    with open(HERE / "cases.json", "w") as f:
        json.dump({"cases": CASES}, f, indent=1)
        f.write("\n")
    if in_place:
        write_readme_table()
    print(f"{len(CASES)} cases, {len(list(HERE.glob('*.usda')))} stages")


def write_readme_table() -> None:
    readme = HERE / "README.md"
    rows = ["| case | group | property that must hold | why it is hard |", "|---|---|---|---|"]
    for c in CASES:
        rows.append(f"| `{c['name']}`{' (slow)' if c['slow'] else ''} | {c['group']} | "
                    f"{c['property']} | {c['why']} |")
    table = "\n".join(rows)
    text = readme.read_text() if readme.exists() else "<!-- cases -->\n<!-- /cases -->\n"
    text = re.sub(r"<!-- cases -->.*<!-- /cases -->",
                  lambda _m: f"<!-- cases -->\n{table}\n<!-- /cases -->", text, flags=re.S)
    readme.write_text(text)


if __name__ == "__main__":
    main()
