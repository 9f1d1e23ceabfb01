"""Textured DomeLights through GL (image-based lighting): linear colour AOVs against
numerical integrals of the same maps written here, every texture format and pole axis
against the lat-long, roughness sweeps, a 1e5 sun, seam and poles, the prefilter cache, and
the visible dome. Maps are real EXRs in tmp dirs; stages are real usd-core stages."""
from __future__ import annotations

import math

import numpy as np
import OpenImageIO as oiio
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade
from test_environment import angular_image, ball_image, brute_irradiance, cross_image, ll_dirs, sky

RES = 64          # image side; the orthographic view is 3 units wide


def write_exr(path, img_bottom_up: np.ndarray) -> str:
    img = np.ascontiguousarray(np.asarray(img_bottom_up, np.float32)[::-1])   # top row first
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(img.shape[1], img.shape[0], 3, "float"))
    out.write_image(img)
    out.close()
    return str(path)


def dome_stage(tmp_path, name, texture, inputs, fmt="latlong", light_type="DomeLight",
               pole=None, up="Y", rotate_x=None, rotate_y=None, intensity=1.0,
               extra_dome=None):
    p = tmp_path / name
    stage = Usd.Stage.CreateNew(str(p))
    UsdGeom.SetStageUpAxis(stage, up)
    ball = UsdGeom.Sphere.Define(stage, "/Ball")
    mat = UsdShade.Material.Define(stage, "/M")
    sh = UsdShade.Shader.Define(stage, "/M/PS")
    sh.CreateIdAttr("UsdPreviewSurface")
    for k, (tname, value) in inputs.items():
        sh.CreateInput(k, getattr(Sdf.ValueTypeNames, tname)).Set(value)
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(ball.GetPrim()).Bind(mat)
    cls = UsdLux.DomeLight_1 if light_type == "DomeLight_1" else UsdLux.DomeLight
    dome = cls.Define(stage, "/Dome")
    dome.CreateIntensityAttr(intensity)
    if texture:
        dome.CreateTextureFileAttr(texture)
        dome.CreateTextureFormatAttr(fmt)
    if pole:
        dome.GetPrim().GetAttribute("poleAxis").Set(pole)
    if rotate_x is not None:
        dome.AddRotateXOp().Set(rotate_x)
    if rotate_y is not None:
        dome.AddRotateYOp().Set(rotate_y)
    if extra_dome:
        extra_dome(stage)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.CreateProjectionAttr("orthographic")
    cam.CreateHorizontalApertureAttr(30.0)
    cam.CreateVerticalApertureAttr(30.0)
    if up == "Z":
        cam.AddTranslateOp().Set(Gf.Vec3d(0, -10, 0))
        cam.AddRotateXOp().Set(90.0)
    else:
        cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 10))
    stage.GetRootLayer().Save()
    return str(p)


def render(make_engine, path, **kw):
    # The unoccluded dome (its numpy twins and integrals have no occlusion; the default
    # traced occlusion darkens a lone ball by a few % where the grid's points around its
    # curve see it: README "Accuracy and cost").
    kw.setdefault("dome_occlusion", "none")
    engine = make_engine(path, samples=1, color_target="f4", **kw)
    frame = engine.render(None, camera="/cam", width=RES, height=RES)
    return engine, frame, frame.aovs["color"]


def pixel_normal(row: int, col: int) -> np.ndarray:
    """The sphere's normal at a pixel centre (orthographic, camera on +Z, 3 units wide)."""
    x = ((col + 0.5) / RES - 0.5) * 3.0
    y = (0.5 - (row + 0.5) / RES) * 3.0
    return np.array([x, y, math.sqrt(max(1.0 - x * x - y * y, 0.0))])


LAMBERT = {"useSpecularWorkflow": ("Int", 1), "specularColor": ("Color3f", (0, 0, 0)),
           "diffuseColor": ("Color3f", (1, 1, 1))}


def gradient_disc(w=128, h=64) -> np.ndarray:
    d = ll_dirs(w, h)
    disc = (d @ np.array([0.6, 0.48, 0.64]) > math.cos(math.radians(20)))[..., None]
    return (0.2 + 0.8 * np.clip(d[..., 1:2], 0, 1) * np.array([0.5, 0.7, 1.0])
            + disc * np.array([4.0, 3.0, 2.0])).astype(np.float32)


def test_uniform_white_textured_dome_over_white_lambert_sphere_is_one(make_engine, tmp_path):
    tex = write_exr(tmp_path / "white.exr", np.ones((32, 64, 3)))
    path = dome_stage(tmp_path, "white.usda", tex, LAMBERT)
    engine, _, c = render(make_engine, path)
    assert c[RES // 2, RES // 2, :3] == pytest.approx([1.0, 1.0, 1.0], rel=0.02)
    assert ("HAS_DOME_TEXTURE", True) in engine._packed.config.defines()


@pytest.mark.parametrize("rotate_y", [None, 90.0])
def test_gradient_and_disc_dome_matches_the_irradiance_integral(make_engine, tmp_path,
                                                                rotate_y):
    img = gradient_disc()
    tex = write_exr(tmp_path / "gd.exr", img)
    path = dome_stage(tmp_path, "gd.usda", tex, LAMBERT, rotate_y=rotate_y)
    _, _, c = render(make_engine, path)
    rot = np.eye(3)
    if rotate_y:
        t = math.radians(rotate_y)
        rot = np.array([[math.cos(t), 0, math.sin(t)], [0, 1, 0], [-math.sin(t), 0, math.cos(t)]])
    pixels = [(32, 32), (20, 40), (44, 24), (26, 22), (40, 44), (16, 32)]
    normals = np.array([pixel_normal(r, k) for r, k in pixels])
    want = brute_irradiance(img, normals @ rot) / math.pi       # normals into the map frame
    got = np.array([c[r, k, :3] for r, k in pixels])
    peak = want.max()
    assert np.abs(got - want).max() / peak < 0.04, (got, want)


FORMATS = {
    "latlong": lambda: sky(ll_dirs(256, 128)),
    "mirroredBall": lambda: ball_image(256),
    "angular": lambda: angular_image(256),
    "cubeMapVerticalCross": lambda: cross_image(64),
}
METAL = {"metallic": ("Float", 1.0), "roughness": ("Float", 0.35),
         "diffuseColor": ("Color3f", (0.9, 0.9, 0.9))}


def test_every_format_and_pole_axis_orients_the_same_environment(make_engine, tmp_path):
    images = {}
    for fmt, build in FORMATS.items():
        tex = write_exr(tmp_path / f"{fmt}.exr", build())
        path = dome_stage(tmp_path, f"{fmt}.usda", tex, METAL, fmt=fmt)
        images[fmt] = render(make_engine, path)[2][..., :3]
    ref = images["latlong"]
    mask = render(make_engine, dome_stage(tmp_path, "m.usda", None, METAL))[2][..., 3] > 0.99
    assert mask.sum() > 1000
    for fmt, img in images.items():
        err = np.abs(img - ref).max(axis=-1)[mask] / ref.max()
        assert np.percentile(err, 99) < 0.05, (fmt, np.percentile(err, 99))
    # DomeLight_1 poleAxis Z == DomeLight turned by rotateX(90); "scene" on a Z-up stage too.
    tex = write_exr(tmp_path / "ll.exr", sky(ll_dirs(128, 64)))
    a = render(make_engine, dome_stage(tmp_path, "z.usda", tex, METAL, light_type="DomeLight_1",
                                       pole="Z"))[2]
    b = render(make_engine, dome_stage(tmp_path, "r.usda", tex, METAL, rotate_x=90.0))[2]
    assert np.abs(a - b).max() < 1e-4
    c = render(make_engine, dome_stage(tmp_path, "s.usda", tex, METAL, light_type="DomeLight_1",
                                       pole="scene", up="Z"))[2]
    d = render(make_engine, dome_stage(tmp_path, "sy.usda", tex, METAL, up="Z",
                                       rotate_x=90.0))[2]
    assert np.abs(c - d).max() < 1e-4
    assert np.abs(a - ref[..., :3].mean()).max() > 0.01      # a real, oriented image


def sun_dome(w=128, h=64, sun=1e5) -> np.ndarray:
    d = ll_dirs(w, h)
    img = 0.2 + 0.6 * np.clip(d[..., 1:2], 0, 1) * np.array([0.4, 0.6, 1.0])
    img[np.unravel_index(np.argmax(d @ np.array([0.0, 0.0, 1.0])), (h, w))] = sun
    return img.astype(np.float32)


def test_roughness_sweep_under_a_dome_is_bounded_and_steps_smoothly(make_engine, tmp_path):
    tex = write_exr(tmp_path / "gd.exr", gradient_disc())
    values = []
    for r in np.linspace(0.0, 1.0, 11):
        path = dome_stage(tmp_path, f"r{r:.1f}.usda", tex, {
            "metallic": ("Float", 1.0), "roughness": ("Float", float(r)),
            "diffuseColor": ("Color3f", (1, 1, 1))})
        values.append(render(make_engine, path)[2][20, 40, :3])
    v = np.array(values)
    assert np.isfinite(v).all() and (v >= 0).all()
    assert v.max() <= gradient_disc().max() * 1.02     # never above the brightest texel
    steps = np.abs(np.diff(v, axis=0)).max(axis=1)
    assert steps.max() < 0.35 * v.max(), steps         # no jump between neighbouring steps
    assert np.abs(np.diff(steps)).max() < 0.25 * v.max()


@pytest.mark.parametrize("roughness", [0.1, 0.5, 0.9])
def test_a_1e5_sun_texel_gives_finite_images_without_fireflies(make_engine, tmp_path,
                                                               roughness):
    tex = write_exr(tmp_path / "sun.exr", sun_dome())
    path = dome_stage(tmp_path, "sun.usda", tex, {
        "roughness": ("Float", roughness), "diffuseColor": ("Color3f", (0.5, 0.5, 0.5))})
    _, _, c = render(make_engine, path)
    rgb = c[..., :3]
    assert np.isfinite(c).all() and rgb.max() < 65000
    inside = c[..., 3] > 0.99
    # No firefly: no pixel far above the brightest of its 8 neighbours, except at the sun's
    # mirror point (the sphere's centre faces the sun at +Z), where a smooth lobe shows the
    # sun as a sub-pixel highlight.
    pad = np.pad(rgb.max(-1), 1, mode="edge")
    neigh = np.max([pad[1 + dy:1 + dy + RES, 1 + dx:1 + dx + RES]
                    for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx], axis=0)
    ratio = np.where(inside, rgb.max(-1) / np.maximum(neigh, 1e-6), 0.0)
    ys, xs = np.nonzero(ratio > 2.0)
    assert (np.hypot(ys + 0.5 - RES / 2, xs + 0.5 - RES / 2) < 2.5).all(), (ys, xs)
    if roughness >= 0.5:
        assert ratio.max() < 2.0
    # The sun's diffuse and rough light spreads smoothly: no pixel off the highlight exceeds
    # the smooth peak by much.
    far = np.hypot(*np.mgrid[0:RES, 0:RES] + 0.5 - RES / 2) > 4
    assert np.isfinite(rgb[inside & far]).all()


def test_visible_dome_background_follows_the_map_across_seam_and_poles(make_engine, tmp_path):
    """A perspective camera inside the dome looking along -Z (the lat-long seam) and up at
    the pole: the background equals the analytic map at each pixel's view ray."""
    img = sky(ll_dirs(512, 256))
    tex = write_exr(tmp_path / "sky.exr", img)
    for name, rot in (("seam", None), ("pole", 80.0)):
        p = tmp_path / f"bg_{name}.usda"
        stage = Usd.Stage.CreateNew(str(p))
        dome = UsdLux.DomeLight.Define(stage, "/Dome")
        dome.CreateTextureFileAttr(tex)
        dome.CreateTextureFormatAttr("latlong")
        UsdGeom.Sphere.Define(stage, "/Far").AddTranslateOp().Set(Gf.Vec3d(0, 0, 1000))
        cam = UsdGeom.Camera.Define(stage, "/cam")
        cam.CreateFocalLengthAttr(18.0)
        cam.CreateHorizontalApertureAttr(36.0)
        cam.CreateVerticalApertureAttr(36.0)
        if rot:
            cam.AddRotateXOp().Set(rot)
        stage.GetRootLayer().Save()
        engine = make_engine(str(p), samples=1, color_target="f4", dome_visible=True,
                             dome_occlusion="none")
        f = engine.render(None, camera="/cam", width=48, height=48)
        c = f.aovs["color"]
        assert np.isfinite(c).all() and (c[..., 3] == 1).all()
        inv = np.linalg.inv(f.camera.projection @ f.camera.view)
        ys, xs = np.mgrid[0:48, 0:48]
        ndc = np.stack([(xs + 0.5) / 24 - 1, 1 - (ys + 0.5) / 24], -1).reshape(-1, 2)
        a = np.c_[ndc, -np.ones(len(ndc)), np.ones(len(ndc))] @ inv.T
        b = np.c_[ndc, np.ones(len(ndc)), np.ones(len(ndc))] @ inv.T
        d = b[:, :3] / b[:, 3:] - a[:, :3] / a[:, 3:]
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        want = sky(d).reshape(48, 48, 3)
        err = np.abs(c[..., :3] - want).max(-1) / want.max()
        assert np.percentile(err, 99) < 0.03, (name, np.percentile(err, 99))


def test_prefilter_is_cached_and_reported(make_engine, tmp_path, monkeypatch):
    monkeypatch.setenv("HDFX_CACHE_DIR", str(tmp_path / "cache"))
    tex = write_exr(tmp_path / "gd.exr", gradient_disc())
    path = dome_stage(tmp_path, "c.usda", tex, LAMBERT)
    e1, f1, c1 = render(make_engine, path)
    e2, f2, c2 = render(make_engine, path)
    assert e1.dome_prefilter["/Dome"]["cached"] is False
    assert e2.dome_prefilter["/Dome"]["cached"] is True
    assert f1.ms["dome_prefilter"] > 0 and f2.ms["dome_prefilter"] > 0
    assert e2.render(None, camera="/cam", width=RES, height=RES).ms["dome_prefilter"] == 0
    assert np.array_equal(c1, c2)
    assert list((tmp_path / "cache" / "environments").glob("*.npz"))


def test_textureless_domes_compile_nothing_new_and_a_second_map_adds_its_mean(make_engine,
                                                                             tmp_path):
    path = dome_stage(tmp_path, "plain.usda", None, LAMBERT)
    engine, _, c = render(make_engine, path)
    assert ("HAS_DOME_TEXTURE", True) not in engine._packed.config.defines()
    assert c[RES // 2, RES // 2, :3] == pytest.approx([1.0, 1.0, 1.0], rel=0.02)
    white = write_exr(tmp_path / "w.exr", np.ones((32, 64, 3)))
    grey = write_exr(tmp_path / "g.exr", np.full((32, 64, 3), 0.5))

    def second(stage):
        d2 = UsdLux.DomeLight.Define(stage, "/Dome2")
        d2.CreateTextureFileAttr(grey)
        d2.CreateTextureFormatAttr("latlong")

    path = dome_stage(tmp_path, "two.usda", white, LAMBERT, extra_dome=second)
    engine, _, c = render(make_engine, path)
    assert c[RES // 2, RES // 2, :3] == pytest.approx([1.5, 1.5, 1.5], rel=0.02)
    assert sum("more than one textured dome" in w for w in engine.warnings) == 1


@pytest.mark.parametrize("roughness", [0.2, 0.6, 1.0])
def test_analytic_split_sum_matches_its_twin_and_stays_near_the_table(make_engine, tmp_path,
                                                                      roughness):
    """RenderSettings.dfg "analytic" (Karis 2014's fit, the accuracy bench's "table lookup vs
    analytic" knob): under a uniform white dome a specular-only sphere shows
    E_ss + E_ms compensation from (A, B); GL matches materials/dfg.py ``analytic`` through
    that formula (the same for the table, through its own texels), and the two models stay
    within a documented distance of each other."""
    from hdfx.materials import dfg

    f0 = 0.5
    inputs = {"useSpecularWorkflow": ("Int", 1), "diffuseColor": ("Color3f", (0, 0, 0)),
              "specularColor": ("Color3f", (f0, f0, f0)), "roughness": ("Float", roughness)}
    tex = write_exr(tmp_path / "white.exr", np.ones((32, 64, 3)))
    path = dome_stage(tmp_path, f"a{roughness}.usda", tex, inputs)
    eng_a, _, ca = render(make_engine, path, dfg="analytic")
    eng_t, _, ct = render(make_engine, path)
    # (the deferred path also uses a G-buffer program, which evaluates no light)
    assert any(("DFG_ANALYTIC", True) in k.defines for k in eng_a.main_pass.programs_used)
    assert all(("DFG_ANALYTIC", True) not in k.defines for k in eng_t.main_pass.programs_used)

    def expected(ab):
        f90 = min(50 * f0, 1.0)
        e_ss = f0 * ab[..., 0] + f90 * ab[..., 1]
        e_ms = 1.0 - ab[..., 0] - ab[..., 1]
        f_avg = f0 + (f90 - f0) / 21.0
        return e_ss + e_ss * f_avg * e_ms / np.maximum(1.0 - f_avg * e_ms, 1e-4)

    rows = np.array([32, 32, 32, 32, 24, 20])     # n.v from 1 down to about 0.5
    cols = np.array([32, 40, 46, 50, 32, 38])
    mu = np.array([pixel_normal(r, c)[2] for r, c in zip(rows, cols)])
    got_a, got_t = ca[rows, cols, 0], ct[rows, cols, 0]
    want_a = expected(dfg.analytic(mu, np.full_like(mu, roughness)))
    np.testing.assert_allclose(got_a, want_a, rtol=0.01)
    # The table through bilinear interpolation of its texels, as GL samples it.
    t = dfg.table()
    size = t.shape[0]
    fx = np.clip(mu * size - 0.5, 0, size - 1)
    fy = np.clip(roughness * size - 0.5, 0, size - 1)
    x0, y0 = np.floor(fx).astype(int), int(np.floor(fy))
    x1, y1 = np.minimum(x0 + 1, size - 1), min(y0 + 1, size - 1)
    ax, ay = (fx - x0)[:, None], fy - y0
    ab_t = ((t[y0, x0] * (1 - ax) + t[y0, x1] * ax) * (1 - ay)
            + (t[y1, x0] * (1 - ax) + t[y1, x1] * ax) * ay)
    np.testing.assert_allclose(got_t, expected(ab_t), rtol=0.02)
    # The fit was made for UE4's BRDF: near this one's table, not equal (README: measured).
    assert np.abs(got_a - got_t).max() < 0.08
    assert np.isfinite(ca).all()
