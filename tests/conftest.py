"""Shared fixtures: one real headless GL context per test session (EGL; llvmpipe on CPU
machines), engines that borrow it, and paths to the bundled and shared stages."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "usd_scenes"
TEST_SCENES = SCENES / "tests"
USD_WG = ROOT.parent / "shared" / "usd-wg"


@pytest.fixture(scope="session", autouse=True)
def _cache_dir(tmp_path_factory):
    # A private cache per test session: tests never depend on a warm user cache.
    if "HDFX_CACHE_DIR" not in os.environ:
        os.environ["HDFX_CACHE_DIR"] = str(tmp_path_factory.mktemp("hdfx-cache"))
    yield


@pytest.fixture(scope="session")
def gl():
    from hdfx.gl.context import create_context

    ctx = create_context()
    yield ctx
    ctx.release()


@pytest.fixture
def make_engine(gl):
    """``make_engine(stage_path, **settings)`` -> an Engine on the shared context."""
    from hdfx.engine import Engine, RenderSettings

    engines = []

    def factory(stage=None, mask=None, **kw):
        engine = Engine(gl=gl, settings=RenderSettings(**kw))
        if stage is not None:
            engine.open(str(stage), mask)
        engines.append(engine)
        return engine

    yield factory
    for e in engines:
        e.close()


def run_cli(*args: str, env: dict | None = None, timeout: float = 300):
    """Run ``hdfx`` in a subprocess, as a user would; returns CompletedProcess."""
    import subprocess

    full_env = dict(os.environ)
    full_env.update(env or {})
    return subprocess.run([sys.executable, "-m", "hdfx.cli", *args], capture_output=True,
                          text=True, env=full_env, timeout=timeout)
