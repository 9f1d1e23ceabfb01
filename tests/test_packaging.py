"""The installed package, as a pipeline meets it: the wheel built from this checkout holds every
module, shader and effect file, installs into a fresh virtual environment outside the checkout,
and renders the sample shot from another working directory.

The fast test installs the wheel without its dependencies into a new venv whose interpreter can
also see this test environment's site-packages *after* its own (a ``.pth`` line): no hdfx module
can come from the checkout - the editable finder's ``.pth`` is not processed there - and the test
checks where every loaded ``hdfx`` module lives. The ``slow`` test installs the wheel with its
dependencies from the package index into a venv that sees nothing else.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHOT = ROOT / "usd_scenes" / "sample_shot" / "sample_shot.usda"
# Import package -> folder in the checkout, as pyproject.toml's package-dir maps them.
SOURCE_ROOTS = {"hdfx": ROOT / "delegate", "hdfx.materials": ROOT / "materials",
                "hdfx.shaders": ROOT / "shaders"}


def _source_files() -> set[str]:
    """Every file the installed package must hold, as its path inside the wheel."""
    out = set()
    for pkg, folder in SOURCE_ROOTS.items():
        prefix = pkg.replace(".", "/")
        for f in folder.rglob("*"):
            if not f.is_file() or "__pycache__" in f.parts or f.suffix not in (".py", ".glsl", ".npz"):
                continue
            rel = f.relative_to(folder)
            # hdfx's own tree must not claim the files of the two remapped packages.
            if pkg == "hdfx" and rel.parts[0] in ("materials", "shaders"):
                continue
            out.add(f"{prefix}/{rel.as_posix()}")
    return out


def test_pyproject_lists_every_source_package():
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())
    listed = set(conf["tool"]["setuptools"]["packages"])
    found = set()
    for pkg, folder in SOURCE_ROOTS.items():
        for init in folder.rglob("__init__.py"):
            rel = init.parent.relative_to(folder)
            found.add(".".join([pkg, *rel.parts]) if rel.parts else pkg)
    assert found - listed == set(), "packages missing from pyproject.toml"
    assert listed - found == set(), "pyproject.toml lists packages that do not exist"
    # The licence is an SPDX expression, not the deprecated table form.
    assert isinstance(conf["project"]["license"], str)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out),
                           str(ROOT)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "deprecated" not in proc.stderr.lower(), proc.stderr[-3000:]
    wheels = list(out.glob("hdfx-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


def test_wheel_holds_every_module_shader_and_effect(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    missing = sorted(_source_files() - names)
    assert missing == [], f"not in the wheel: {missing[:20]}"
    assert any(n.endswith("entry_points.txt") and "hdfx.cli:main" in
               zipfile.ZipFile(wheel).read(n).decode() for n in names)


def _make_venv(path: Path, system_deps: bool) -> Path:
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(path)], check=True,
                   timeout=120)
    py = path / "bin" / "python"
    if system_deps:
        site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()"
                               "['purelib'])"], capture_output=True, text=True, check=True)
        # Appended after the venv's own site-packages: the wheel's hdfx wins, the test
        # environment lends only the dependencies.
        deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
        (Path(site.stdout.strip()) / "_hdfx_test_deps.pth").write_text("\n".join(sorted(deps)) + "\n")
    return py


def _render_from_elsewhere(venv: Path, where: Path):
    where.mkdir(parents=True, exist_ok=True)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
    env["HDFX_CACHE_DIR"] = str(where / "cache")
    hdfx = venv / "bin" / "hdfx"
    assert hdfx.exists(), "the wheel installed no hdfx script"
    proc = subprocess.run([str(hdfx), "render", str(SHOT), "frames/shot.####.png", "--frames", "1:2",
                           "--imageWidth", "160", "--renderSettingsPrimPath", "/Render/Settings",
                           "--stats", "stats.json"],
                          cwd=where, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    # Every hdfx module that ran came from the installed wheel, none from the checkout.
    probe = subprocess.run([str(venv / "bin" / "python"), "-c",
                            "import json, sys, hdfx.cli, hdfx.engine, hdfx.reference.integrator;"
                            "print(json.dumps(sorted({m.__file__ for n, m in sys.modules.items()"
                            " if n.startswith('hdfx') and getattr(m, '__file__', None)})))"],
                           cwd=where, env=env, capture_output=True, text=True, timeout=120)
    assert probe.returncode == 0, probe.stderr
    files = json.loads(probe.stdout)
    assert files and all(str(venv.resolve()) in str(Path(f).resolve()) for f in files), files
    for n in (1, 2):
        img = oiio.ImageBuf(str(where / "frames" / f"shot.{n:04d}.png"))
        assert not img.has_error, img.geterror()
        px = img.get_pixels(oiio.FLOAT)
        assert px.shape[:2] == (120, 160)
        rgb = px[..., :3]
        # A lit room, not a black or washed-out frame.
        assert 0.05 < float(rgb.mean()) < 0.9
        assert float(rgb.std()) > 0.05
        assert np.isfinite(rgb).all()
    stats = json.loads((where / "stats.json").read_text())
    assert stats["frames_rendered"] == 2 and stats["resolution"] == [160, 120]
    assert stats["warnings"] == []


def test_wheel_installs_and_renders_outside_checkout(wheel, tmp_path):
    venv = tmp_path / "fresh-venv"
    py = _make_venv(venv, system_deps=True)
    proc = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q",
                           "--no-deps", str(wheel)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    _render_from_elsewhere(venv, tmp_path / "elsewhere")


@pytest.mark.slow
def test_wheel_with_dependencies_from_the_index(wheel, tmp_path):
    venv = tmp_path / "bare-venv"
    py = _make_venv(venv, system_deps=False)
    proc = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q",
                           str(wheel)], capture_output=True, text=True, timeout=1800)
    assert proc.returncode == 0, proc.stderr[-3000:]
    _render_from_elsewhere(venv, tmp_path / "elsewhere")
