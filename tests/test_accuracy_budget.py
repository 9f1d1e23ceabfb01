"""`hdfx bench accuracy --budget` (reference/budget.py): each error source rendered alone by
both renderers, shares that split the frame's relative squared error, references kept in the
content cache; and the GL side honouring a dome's inputs:shadow:enable as the reference
does."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

pytest.importorskip("embreex")
pytest.importorskip("flip_evaluator")

from pxr import Gf, Usd, UsdGeom, UsdLux  # noqa: E402

from hdfx.reference.budget import shares  # noqa: E402


def test_shares_split_the_weighted_error_exactly():
    rng = np.random.default_rng(3)
    d = [rng.normal(size=(4, 5, 3)) for _ in range(3)]
    w = rng.uniform(0.5, 2.0, size=(4, 5, 3))
    sh, total = shares(d, w)
    assert sum(sh) == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(total, d[0] + d[1] + d[2])
    # Closed form: two equal sources carry half each; a source and its negative cancel.
    sh2, _ = shares([d[0], d[0]], w)
    assert sh2 == pytest.approx([0.5, 0.5])
    sh3, _ = shares([d[0], -d[0]], w)
    assert sh3 == [0.0, 0.0]


def _stage(tmp_path) -> str:
    import sys
    sys.path.insert(0, os.path.dirname(__file__))
    from test_accuracy_bench import _tiny_stage

    path = _tiny_stage(tmp_path)
    st = Usd.Stage.Open(path)
    UsdLux.DomeLight.Define(st, "/Dome").CreateIntensityAttr(0.5)
    wall = UsdGeom.Cube.Define(st, "/World/wall")
    wall.AddTranslateOp().Set(Gf.Vec3d(-1.2, 0.8, -0.5))
    wall.AddScaleOp().Set(Gf.Vec3f(0.1, 0.8, 1.5))
    st.Save()
    return path


def test_budget_of_a_small_stage(tmp_path, monkeypatch):
    from hdfx.cli import main

    monkeypatch.setenv("HDFX_CACHE_DIR", str(tmp_path / "cache"))
    path = _stage(tmp_path)
    out = tmp_path / "budget"
    args = ["bench", "accuracy", path, "--camera", "/main_cam", "--frame", "1",
            "--imageWidth", "48", "--spp", "4", "--budget", "--quality", "preview",
            "--out", str(out)]
    assert main(args) in (0, None)
    data = json.loads((out / "budget.json").read_text())
    rows = {r["name"]: r for r in data["rows"]}
    assert {"L alone", "Dome alone", "diffuse lobes", "specular lobes", "unshadowed lighting",
            "shadowing (frame - unshadowed)", "Dome unoccluded",
            "Dome occlusion (alone - unoccluded)"} <= set(rows)
    for part in ("lights", "lobes", "shadowing"):
        total = sum(r["share"] for r in data["rows"] if r["partition"] == part)
        assert total == pytest.approx(1.0, abs=1e-6), part
    # The dome's split adds up to the dome's own share of the frame.
    split = sum(r["share"] for r in data["rows"] if r["partition"] == "dome")
    assert split == pytest.approx(rows["Dome alone"]["share"], abs=1e-6)
    # Light adds up: the lobes' differences sum to the frame's (no noise between them but
    # the references' own), and every isolated pair has finite errors.
    assert data["residual"]["lobes"] < 0.5
    for r in data["rows"]:
        assert np.isfinite(r["frame_flip_if_exact"]) and r["frame_flip_if_exact"] >= 0
        if r["flip"] is not None:
            assert 0 <= r["flip"] < 1 and r["floor_flip"] > 0
    assert "| lights | Dome alone |" in (out / "budget.md").read_text()
    # The references were kept: a second budget renders none (content-cached).
    cache = tmp_path / "cache" / "reference"
    kept = sorted(os.listdir(cache))
    assert len(kept) == 7                   # frame, 2 lights, 2 lobes, unshadowed, unoccluded
    before = {f: os.path.getmtime(cache / f) for f in kept}
    assert main(args + ["--images"]) in (0, None)
    assert {f: os.path.getmtime(cache / f) for f in sorted(os.listdir(cache))} == before
    # --images: GL | reference | difference per rendered source, the difference alone for a
    # derived one, and a FLIP map whose mean is the source's mean FLIP (8-bit PNG).
    import OpenImageIO as oiio

    def read(name):
        return oiio.ImageBuf(str(out / "images" / name)).get_pixels(oiio.FLOAT)

    frame = read("frame.png")
    h, w3 = frame.shape[:2]
    assert w3 == 3 * 48 and h > 0
    assert read("shadowing_frame_unshadowed.png").shape[:2] == (h, 48)
    data = json.loads((out / "budget.json").read_text())
    for r in data["rows"]:
        if r["flip"] is None:
            continue
        slug = r["name"].lower().replace(" ", "_")
        fmap = read(f"{slug}_flip.png")
        assert fmap.shape[:2] == (h, 48)
        assert float(fmap[..., 0].mean()) == pytest.approx(r["flip"], abs=0.01), r["name"]


def test_dome_shadow_enable_off_leaves_the_dome_unoccluded(tmp_path):
    """The reference traces no occlusion for a dome with inputs:shadow:enable = 0; the GL
    occlusion (volume, shadowmaps, ssao) is then off too: the same image as "none"."""
    from dataclasses import replace

    from hdfx.engine import Engine, RenderSettings
    from hdfx.reference.budget import open_edited

    path = _stage(tmp_path)
    edits = (("deactivate", "/L"), ("set", "/Dome", "inputs:shadow:enable", "Bool", False))
    imgs = {}
    for mode in ("none", "volume", "shadowmaps", "ssao"):
        eng = Engine(settings=replace(RenderSettings(samples=1), dome_occlusion=mode))
        try:
            eng.open(open_edited(path, edits))
            imgs[mode] = eng.render(1.0, camera="/main_cam", width=48, height=36
                                    ).aovs["color"]
        finally:
            eng.close()
    assert imgs["none"][..., :3].mean() > 0.02
    for mode in ("volume", "shadowmaps", "ssao"):
        assert np.array_equal(imgs[mode], imgs["none"]), mode


def test_reference_key_is_the_same_in_another_checkout(tmp_path):
    """The cache key writes the stage's own folder as a placeholder: the same stage in two
    folders (two checkouts) shares its references; different content does not."""
    from hdfx.reference.budget import _content_key, open_edited

    from pxr import Sdf

    keys, paths = [], []
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "tex.txt").write_text("same bytes")
        path = _stage(tmp_path / name)
        st = Usd.Stage.Open(path)      # an asset authored as an absolute path in its folder
        st.GetPrimAtPath("/World").CreateAttribute("hdfx:file", Sdf.ValueTypeNames.Asset).Set(
            Sdf.AssetPath(str(tmp_path / name / "tex.txt")))
        st.Save()
        paths.append(path)
        keys.append(_content_key(open_edited(path), (1.0, 48)))
    assert str(tmp_path / "a") in open_edited(paths[0]).Flatten().ExportToString()
    assert keys[0] == keys[1]
    (tmp_path / "b" / "tex.txt").write_text("other bytes")    # the file's content counts
    assert _content_key(open_edited(paths[1]), (1.0, 48)) != keys[0]
    edited = open_edited(paths[0], (("deactivate", "/L"),))
    assert _content_key(edited, (1.0, 48)) != keys[0]
    assert _content_key(open_edited(paths[0]), (1.0, 96)) != keys[0]
