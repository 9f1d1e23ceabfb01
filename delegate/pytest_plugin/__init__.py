"""hdfx's pytest plugin: render USD stages in a pipeline's own tests and compare them with
baselines kept beside the tests.

Active wherever hdfx is installed (the ``pytest11`` entry point ``hdfx``); ``-p no:hdfx``
turns it off. Nothing here creates a GL context, imports USD or changes a test unless that
test uses a fixture below, or the ``hdfx_stages`` ini option / ``--hdfx-stages`` flag asks
for stage items.

Fixtures
    ``hdfx_engine``   (session) the EngineSession: one GL context for the whole session,
                      engines on it kept per (stage, quality).
    ``hdfx_render``   ``hdfx_render(stage, frame=None, camera=None, width=None, height=None,
                      quality=None, aovs=("color",), renderer="gl", spp=None)`` -> the
                      engine's Frame (``aovs``, ``ms``, ``rebuilt``, ``counters``) plus
                      ``warnings``, ``renderer`` and ``request``.
    ``hdfx_image``    ``hdfx_image.check(frame_or_array, name=None, flip=0.02, p99=None,
                      rel_mse=None)`` against ``baselines/<test>/<name>.exr`` beside the
                      test file.

Marker ``@pytest.mark.hdfx(quality=, width=, height=, camera=, frame=, renderer=, spp=,
baseline="reference", flip=, p99=, rel_mse=)``: per-test defaults of the fixtures' arguments.
Precedence: an explicit argument, then the marker (the closest one), then ``--hdfx-quality`` /
``--hdfx-width``, then the ini options ``hdfx_quality`` / ``hdfx_width``, then ``final`` at
160 px.
"""
from __future__ import annotations

import glob
import os
import warnings
from pathlib import Path

import pytest
from hdfx.pytest_plugin.session import DEFAULT_QUALITY, DEFAULT_WIDTH, QUALITIES

MARKER_KEYS = ("quality", "width", "height", "camera", "frame", "renderer", "spp", "baseline",
               "flip", "p99", "rel_mse", "aovs")
DEFAULT_REPORT_DIR = ".hdfx-report"
DEFAULT_REFERENCE_SPP = 64


class HdfxBaselineWarning(UserWarning):
    """A baseline made by another hdfx version or GL driver was compared (and matched)."""


class _State:
    """Per pytest config (an in-process ``pytester`` run has its own)."""

    def __init__(self, config) -> None:
        self.config = config
        self._session = None
        self.written: list[str] = []
        self.replaced: list[str] = []
        self.unchanged: list[str] = []
        self.pages: list[tuple[str, str, str]] = []
        self.stage_paths: set[Path] | None = None
        self.stage_globs: list[str] = []
        self.stages_collected = 0

    # -------------------------------------------------------------- options
    def option(self, flag: str, ini: str):
        value = self.config.getoption(flag)
        if value is None or value == []:
            value = self.config.getini(ini) or None
        return value

    @property
    def update(self) -> bool:
        return bool(self.config.getoption("hdfx_update_baselines"))

    @property
    def quality(self) -> str:
        q = self.option("hdfx_quality", "hdfx_quality") or DEFAULT_QUALITY
        if q not in QUALITIES:
            raise pytest.UsageError(f"hdfx_quality: {q!r} is not one of {', '.join(QUALITIES)}")
        return q

    @property
    def width(self) -> int:
        w = self.option("hdfx_width", "hdfx_width")
        try:
            w = int(w) if w else DEFAULT_WIDTH
        except ValueError:
            raise pytest.UsageError(f"hdfx_width: {w!r} is not a number of pixels") from None
        if w < 2:
            raise pytest.UsageError(f"hdfx_width: {w} is too small (at least 2 px)")
        return w

    @property
    def report_dir(self) -> Path:
        value = self.config.getoption("hdfx_report_dir") or self.config.getini(
            "hdfx_report_dir") or DEFAULT_REPORT_DIR
        p = Path(value).expanduser()
        return p if p.is_absolute() else Path(self.config.invocation_params.dir) / p

    def engine_session(self):
        if self._session is None:
            from hdfx.pytest_plugin.session import EngineSession

            self._session = EngineSession()
        return self._session

    def environment(self) -> dict:
        import hdfx

        gl = self._session._gl if self._session is not None else None
        return {"hdfx:version": hdfx.__version__,
                "hdfx:glRenderer": gl.renderer if gl is not None else None}

    def close(self) -> None:
        if self._session is not None:
            self._session.close()
            self._session = None

    # -------------------------------------------------------------- hooks of this config
    # (registered per config in pytest_configure: an in-process pytester session inside a
    # test session keeps its own lists)
    def pytest_runtest_logreport(self, report) -> None:
        if report.when != "teardown":
            return
        from hdfx.pytest_plugin.checks import REPLACED, UNCHANGED, WRITTEN

        for key, value in report.user_properties:
            if key == WRITTEN:
                self.written.append(value)
            elif key == REPLACED:
                self.replaced.append(value)
            elif key == UNCHANGED:
                self.unchanged.append(value)
            elif key.startswith("hdfx_report["):
                self.pages.append((report.nodeid, key[len("hdfx_report["):-1], value))

    def pytest_sessionfinish(self, session) -> None:
        self.close()
        if self.pages and not hasattr(session.config, "workerinput"):
            from hdfx.pytest_plugin.images import write_index

            self.index = write_index(self.report_dir, self.pages)

    def pytest_terminal_summary(self, terminalreporter, config) -> None:
        tr = terminalreporter
        if self.written or self.replaced or self.unchanged:
            tr.section("hdfx baselines")
            if self.written:
                tr.write_line(f"wrote {len(self.written)} new baseline(s):")
                for line in sorted(self.written):
                    tr.write_line(f"  {line}")
            if self.replaced:
                tr.write_line(f"replaced {len(self.replaced)} baseline(s):")
                for line in sorted(self.replaced):
                    tr.write_line(f"  {line}")
            if self.unchanged:
                tr.write_line(f"kept {len(self.unchanged)} unchanged baseline(s) (identical "
                              f"pixels, same maker; not rewritten)")
        if self.pages:
            tr.write_line(f"hdfx: {len(self.pages)} failing image(s); report: "
                          f"{getattr(self, 'index', None) or self.report_dir}")
        if (self.stage_paths and not self.stages_collected
                and not config.invocation_params.args):
            tr.write_line(f"hdfx: hdfx_stages matched {len(self.stage_paths)} stage(s) that "
                          f"pytest did not walk to (outside its arguments / testpaths); name "
                          f"their folder on the command line or in testpaths")

    # -------------------------------------------------------------- stages
    def stages(self) -> set[Path]:
        if self.stage_paths is None:
            config = self.config
            ini_base = Path(config.inipath).parent if config.inipath else Path(config.rootpath)
            patterns = [(Path(config.invocation_params.dir), g)
                        for g in config.getoption("hdfx_stages") or []]
            patterns += [(ini_base, g) for g in config.getini("hdfx_stages")]
            found: set[Path] = set()
            for base, pattern in patterns:
                full = pattern if os.path.isabs(pattern) else str(base / pattern)
                self.stage_globs.append(pattern)
                found.update(Path(p).resolve() for p in glob.glob(full, recursive=True)
                             if os.path.isfile(p))
            self.stage_paths = found
        return self.stage_paths


_STATE = pytest.StashKey[_State]()


def _state(config) -> _State:
    return config.stash[_STATE]


# ---------------------------------------------------------------------- hooks
def pytest_addoption(parser) -> None:
    group = parser.getgroup("hdfx", "hdfx rendering checks (the hdfx USD render delegate)")
    group.addoption("--hdfx-update-baselines", action="store_true", default=False,
                    help="write or replace the baselines of the checked images (and of the "
                         "collected stages) instead of comparing; lists what was written")
    group.addoption("--hdfx-report-dir", default=None, metavar="DIR",
                    help=f"where failing image checks write expected/actual/FLIP PNGs and "
                         f"HTML pages (default {DEFAULT_REPORT_DIR}/, or ini hdfx_report_dir)")
    group.addoption("--hdfx-quality", default=None, choices=QUALITIES,
                    help=f"render quality preset of hdfx_render and the collected stages "
                         f"(default {DEFAULT_QUALITY}; a test's hdfx marker wins)")
    group.addoption("--hdfx-width", default=None, type=int, metavar="PX",
                    help=f"image width of hdfx_render and the collected stages (default "
                         f"{DEFAULT_WIDTH}; a test's hdfx marker wins)")
    group.addoption("--hdfx-stages", action="append", default=[], metavar="GLOB",
                    help="collect every stage matching GLOB (relative to the working folder, "
                         "** allowed) as a test item; adds to the ini option hdfx_stages")
    parser.addini("hdfx_stages", type="linelist", default=[],
                  help="globs (relative to the ini file) of stages collected as test items")
    parser.addini("hdfx_frames", default="all",
                  help="frames of a collected stage: 'all' (its time range), N (N frames "
                       "spread over it) or a FrameSpec such as 101:109x4,120")
    parser.addini("hdfx_allow_warnings", type="bool", default=False,
                  help="collected stages may render with hdfx warnings")
    parser.addini("hdfx_time_budget", default="",
                  help="seconds a collected stage may take to open and render its frames")
    parser.addini("hdfx_flip", default="",
                  help=f"mean HDR-FLIP tolerance of collected stages against their baselines "
                       f"(default {0.02})")
    parser.addini("hdfx_quality", default="", help="default quality preset (draft, preview, "
                                                   "final)")
    parser.addini("hdfx_width", default="", help="default image width in pixels")
    parser.addini("hdfx_report_dir", default="", help="default --hdfx-report-dir")


def pytest_configure(config) -> None:
    config.addinivalue_line(
        "markers", "hdfx(quality=None, width=None, height=None, camera=None, frame=None, "
                   "renderer=None, spp=None, baseline=None, flip=None, p99=None, "
                   "rel_mse=None): defaults of the hdfx_render / hdfx_image fixtures for a "
                   "test (baseline='reference': --hdfx-update-baselines stores the reference "
                   "renderer's image of the same frame)")
    state = _State(config)
    config.stash[_STATE] = state
    config.pluginmanager.register(state, f"hdfx-state-{id(config)}")


def pytest_unconfigure(config) -> None:
    state = config.stash.get(_STATE, None)
    if state is not None:
        state.close()
        config.pluginmanager.unregister(state)


def pytest_collect_file(file_path: Path, parent):
    state = _state(parent.config)
    if not (parent.config.getoption("hdfx_stages") or parent.config.getini("hdfx_stages")):
        return None
    if file_path.resolve() in state.stages():
        from hdfx.pytest_plugin.stages import StageFile

        state.stages_collected += 1
        return StageFile.from_parent(parent, path=file_path)
    return None


# ---------------------------------------------------------------------- fixtures
def _marker_defaults(node) -> dict:
    out: dict = {}
    for mark in reversed(list(node.iter_markers("hdfx"))):
        if mark.args:
            pytest.fail(f"hdfx: @pytest.mark.hdfx takes keyword arguments only "
                        f"({', '.join(MARKER_KEYS)})", pytrace=False)
        unknown = [k for k in mark.kwargs if k not in MARKER_KEYS]
        if unknown:
            pytest.fail(f"hdfx: unknown @pytest.mark.hdfx argument {unknown[0]!r}; one of "
                        f"{', '.join(MARKER_KEYS)}", pytrace=False)
        out.update(mark.kwargs)
    return out


def _command(node) -> str:
    from hdfx.pytest_plugin.checks import update_command

    nodeid = node.nodeid
    rest = nodeid[nodeid.index("::"):] if "::" in nodeid else ""
    here = Path(node.config.invocation_params.dir)
    rel = os.path.relpath(node.path, here)
    return update_command(rel + rest)


class HdfxRender:
    """``hdfx_render(stage, ...)``: one frame, with the test's marker defaults. A relative
    stage path is looked up beside the test file, then in the working folder."""

    def __init__(self, node, state: _State) -> None:
        self._node = node
        self._state = state
        self._marker = _marker_defaults(node)

    def __call__(self, stage, frame=None, camera=None, width=None, height=None,
                 quality=None, aovs=None, renderer=None, spp=None, seed: int = 0):
        from hdfx.errors import HdfxError
        from hdfx.pytest_plugin.session import resolve_stage

        m = self._marker
        frame = frame if frame is not None else m.get("frame")
        camera = camera if camera is not None else m.get("camera")
        if width is None and height is None:
            width, height = m.get("width"), m.get("height")
            if width is None and height is None:
                width = self._state.width
        quality = quality or m.get("quality") or self._state.quality
        renderer = renderer or m.get("renderer") or "gl"
        spp = spp or m.get("spp")
        aovs = tuple(aovs or m.get("aovs") or ("color",))
        try:
            path = resolve_stage(stage, Path(self._node.path).parent)
            return self._state.engine_session().render(
                path, frame, camera, width, height, quality, aovs, renderer, spp, seed)
        except HdfxError as exc:
            pytest.fail(f"hdfx: {exc}", pytrace=False)


class HdfxImage:
    """``hdfx_image.check(image, name=None, flip=0.02, p99=None, rel_mse=None)``."""

    def __init__(self, node, state: _State) -> None:
        self._node = node
        self._state = state
        self._marker = _marker_defaults(node)
        self._names: set[str] = set()
        self._ctx = None
        self.last: dict | None = None      # the errors of the latest comparison

    def baseline_path(self, name: str) -> Path:
        from hdfx.pytest_plugin.images import safe_name

        nodeid = self._node.nodeid
        test = nodeid.split("::", 1)[1] if "::" in nodeid else self._node.name
        return Path(self._node.path).parent / "baselines" / safe_name(test) / \
            f"{safe_name(name)}.exr"

    def _context(self):
        from hdfx.pytest_plugin.checks import CheckContext

        if self._ctx is None:
            self._ctx = CheckContext(self._node.nodeid, _command(self._node), self._state.update,
                                     self._state.report_dir, self._node.user_properties,
                                     self._state.environment())
        self._ctx.environment = self._state.environment()
        return self._ctx

    def check(self, image, name: str | None = None, flip: float | None = None,
              p99: float | None = None, rel_mse: float | None = None) -> None:
        from hdfx.pytest_plugin import checks, images

        m = self._marker
        if name is None:
            name, k = "image", 2
            while name in self._names:
                name, k = f"image_{k}", k + 1
        if name in self._names:
            pytest.fail(f"hdfx: hdfx_image.check name {name!r} used twice in one test (each "
                        f"check of a test needs its own name: its baseline file)", pytrace=False)
        self._names.add(name)
        flip = flip if flip is not None else m.get("flip", images.DEFAULT_FLIP)
        p99 = p99 if p99 is not None else m.get("p99")
        rel_mse = rel_mse if rel_mse is not None else m.get("rel_mse")
        try:
            pixels = images.color_pixels(image)
        except ValueError as exc:
            pytest.fail(f"hdfx: {exc}", pytrace=False)
        baseline = self.baseline_path(name)
        request = getattr(image, "request", None)
        meta, source = self._meta(image, baseline), None
        if (request is not None and m.get("baseline") == "reference"
                and request.renderer == "gl"):
            spp = m.get("spp") or DEFAULT_REFERENCE_SPP

            def source():          # only called by --hdfx-update-baselines
                ref = self._state.engine_session().render_request(request, "reference", spp)
                meta.clear()
                meta.update(self._meta(ref, baseline))
                return ref.aovs["color"]
        elif m.get("baseline") not in (None, "reference", "gl"):
            pytest.fail(f"hdfx: @pytest.mark.hdfx(baseline=...) is 'reference' or 'gl', not "
                        f"{m.get('baseline')!r}", pytrace=False)
        rel = os.path.relpath(baseline, self._node.config.invocation_params.dir)
        ctx = self._context()
        msg = checks.check(ctx, pixels, baseline, name, flip=flip, p99=p99, rel_mse=rel_mse,
                           meta=meta, baseline_pixels=source, display_baseline=rel)
        self.last = ctx.last
        while ctx.notes:
            warnings.warn(HdfxBaselineWarning(f"hdfx: {ctx.notes.pop(0)}"), stacklevel=2)
        if msg:
            pytest.fail(msg, pytrace=False)

    def _meta(self, image, baseline: Path) -> dict:
        import hdfx

        req = getattr(image, "request", None)
        env = self._state.environment()
        meta = {"hdfx:version": hdfx.__version__, "hdfx:source": "array",
                "renderer": getattr(image, "renderer", None)}
        if req is not None:
            stage = req.stage
            if isinstance(stage, str) and os.path.isabs(stage):
                stage = os.path.relpath(stage, baseline.parent)     # no machine paths
            meta.update({"hdfx:source": req.renderer, "hdfx:quality": req.quality,
                         "hdfx:spp": req.spp, "hdfx:stage": stage,
                         "frame": float("nan") if req.frame is None else float(req.frame),
                         "camera": getattr(getattr(image, "camera", None), "path", None)})
            if req.renderer == "gl":
                meta["hdfx:glRenderer"] = env["hdfx:glRenderer"]
        return meta


@pytest.fixture(scope="session")
def hdfx_engine(request):
    """The session's EngineSession (one GL context, created on first render)."""
    return _state(request.config).engine_session()


@pytest.fixture
def hdfx_render(request, hdfx_engine):
    """``hdfx_render(stage, frame=None, camera=None, width=None, height=None, quality=None,
    aovs=("color",), renderer="gl", spp=None)`` -> Frame."""
    return HdfxRender(request.node, _state(request.config))


@pytest.fixture
def hdfx_image(request):
    """``hdfx_image.check(frame_or_array, name=None, flip=0.02, p99=None, rel_mse=None)``."""
    return HdfxImage(request.node, _state(request.config))
