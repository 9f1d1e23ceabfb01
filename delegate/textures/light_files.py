"""The files lights read, loaded once per content in the resource registry's commit:
IES profiles (ShapingAPI ``shaping:ies:file``), RectLight ``texture:file`` images and
textured domes (``texture:file`` of a DomeLight: the environment, its mean and, for the dome
that lights by its map, the prefiltered mip chain).

:meth:`LightFiles.update` runs in ``ResourceRegistry.commit`` when a light changed: it
decodes what the synced lights refer to and is not loaded yet, prefilters the dome that
lights by its map, and drops (evicts) the files no light refers to any more. Every decode is
counted (``light_files`` in the registry's counters; ``light_files_evicted`` for drops), so
an unchanged file is never read again and a changed one is read once. Light packing
(passes/lighting.py) only reads what is here; the registry uploads the tables packing builds
from it (``ResourceRegistry.commit_lights``).

A record is keyed by what decides its data (the file as authored and its anchor layer, or
the resolved IES path), not by the light, so lights sharing a file share one load; a dome's
record also carries its light's path (its notes name it). CPU only: no GL, no USD reading
(the anchor layers come from the synced Light prims).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

IES_TYPES = ("SphereLight", "RectLight", "DiskLight", "CylinderLight")
DOME_TYPES = ("DomeLight", "DomeLight_1")         # lights/dome.py TYPE_NAMES
RECT_TEXTURE_SIZE = 256  # texels per side of a rect light's layer in the texture array
# Textured domes whose prefiltered level 0 is wider than this prefilter on GL ("auto").
GL_PREFILTER_MIN_WIDTH = 128


def asset_file(value) -> str:
    """An asset attribute's file: the resolved path, else the path as authored."""
    if value is None:
        return ""
    return getattr(value, "resolvedPath", "") or getattr(value, "path", "") or ""


class LightFiles:
    """Loaded light files by content key, and the dome prefilter's bookkeeping."""

    def __init__(self) -> None:
        self.records: dict[tuple, dict] = {}
        self.count: Callable[[str, int], None] | None = None   # the registry's counters
        self.up_axis = "Y"                        # the stage's (orients dome maps)
        # Dome prefiltering (RenderSettings dome_resolution, dome_prefilter_samples,
        # dome_prefilter) and the GL prefilter (passes/dome_prefilter.py levels).
        self.dome_resolution = 512
        self.dome_samples = 64
        self.dome_method = "auto"
        self.gl_levels: Callable | None = None
        self.dome_ms = 0.0                        # prefilter ms not yet reported in a frame
        # Per textured dome: {"ms", "cached", "resolution", "levels", "samples", "method"}.
        self.dome_prefilter: dict[str, dict] = {}
        # The last IES table and rect-light array packing assembled: kind -> (key, array).
        self._tables: dict[str, tuple] = {}

    def table(self, kind: str, key) -> np.ndarray | None:
        """The table of ``kind`` ("ies" or "rect") last assembled for content ``key``."""
        rec = self._tables.get(kind)
        return rec[1] if rec is not None and rec[0] == key else None

    def keep_table(self, kind: str, key, array: np.ndarray) -> None:
        self._tables[kind] = (key, array)

    def _count(self, name: str, n: int = 1) -> None:
        if self.count is not None and n:
            self.count(name, n)

    # ------------------------------------------------------------------ commit
    def update(self, lights) -> None:
        """Load what ``lights`` (the index's Light prims, synced) refer to, prefilter the
        dome that lights by its map (the first visible textured dome whose file loads, as
        ``pack_lights`` picks it), evict records no light refers to."""
        used: set[tuple] = set()
        ibl = False
        for light in lights:
            st = light.state
            if st is None:
                continue
            p = st.params
            if light.type_name in IES_TYPES:
                f = asset_file(p.get("inputs:shaping:ies:file"))
                if f:
                    used.add(self._ies(f)[0])
            if light.type_name == "RectLight" and asset_file(p.get("inputs:texture:file")):
                used.add(self._rect(light)[0])
            if light.type_name in DOME_TYPES:
                tex = p.get("inputs:texture:file")
                if tex is None or not getattr(tex, "path", ""):
                    continue
                key, rec = self._dome(light)
                used.add(key)
                if st.visible and not ibl and rec["env"] is not None:
                    ibl = True
                    self._prefilter(light, rec)
        stale = [k for k in self.records if k not in used]
        for k in stale:
            del self.records[k]
        if stale:
            self._tables.clear()
        self._count("light_files_evicted", len(stale))

    def clear(self) -> None:
        """Forget everything (the registry's release)."""
        self.records.clear()
        self._tables.clear()

    def drop(self) -> None:
        """The untracked mode (RenderSettings.change_tracking False): IES and rect files are
        read again at the next commit; domes keep their loaded map and prefilter (as their
        $HDFX_CACHE_DIR/environments entry would give it back anyway)."""
        for k in [k for k in self.records if k[0] != "dome"]:
            del self.records[k]
        self._tables.clear()

    # ------------------------------------------------------------------ IES
    def _ies(self, file: str) -> tuple[tuple, dict]:
        key = ("ies", file)
        rec = self.records.get(key)
        if rec is None:
            from hdfx.materials import ies as ies_files

            rec = {"profile": None, "error": None, "tables": {}}
            try:
                rec["profile"] = ies_files.load(file)
            except ies_files.IESError as exc:
                rec["error"] = str(exc)
            self.records[key] = rec
            self._count("light_files")
        return key, rec

    def ies(self, file: str) -> tuple[tuple, object | None, str | None]:
        """(content key, IESProfile or None, the error or None) of an IES file."""
        key, rec = self._ies(file)
        return key, rec["profile"], rec["error"]

    def ies_table(self, file: str, normalize: bool) -> np.ndarray:
        """The light's rows of the IES table (materials/lights.py ``ies_table``), made once
        per file and ``normalize``."""
        from hdfx.materials.lights import ies_table

        _key, rec = self._ies(file)
        t = rec["tables"].get(normalize)
        if t is None:
            t = rec["tables"][normalize] = ies_table(rec["profile"], normalize)
        return t

    # ------------------------------------------------------------------ rect textures
    def _rect(self, light) -> tuple[tuple, dict]:
        tex = light.state.params.get("inputs:texture:file")
        anchor = getattr(light, "file_anchors", {}).get("inputs:texture:file")
        key = ("rect", tex.path, anchor)
        rec = self.records.get(key)
        if rec is None:
            rec = {"mean": None, "layer": None, "error": None}
            try:
                px = self._rect_pixels(tex.path, anchor)
                px = np.asarray(px, np.float64)
                rgb = np.repeat(px[..., :1], 3, axis=2) if px.shape[2] < 3 else px[..., :3]
                rgb = np.maximum(np.nan_to_num(rgb, nan=0.0, posinf=0.0), 0.0)
                rec["mean"] = rgb.mean(axis=(0, 1))
                rec["layer"] = resample(rgb, RECT_TEXTURE_SIZE)
            except Exception as exc:  # noqa: BLE001 - TextureError and decode failures alike
                rec["error"] = str(exc)
            self.records[key] = rec
            self._count("light_files")
        return key, rec

    @staticmethod
    def _rect_pixels(path: str, anchor: str | None) -> np.ndarray:
        """A RectLight's texture:file as linear pixels (row 0 at t = 0), at most
        RECT_TEXTURE_SIZE texels a side; raises TextureError (packing warns once, naming the
        light and the file)."""
        from hdfx.errors import HdfxError
        from hdfx.textures.loader import TextureRequest, load

        img = load(TextureRequest(path, anchor, "auto", RECT_TEXTURE_SIZE))
        if isinstance(img, dict):
            raise HdfxError("<UDIM> textures are not supported on lights")
        return img.pixels

    def rect(self, light) -> tuple[tuple, np.ndarray | None, np.ndarray | None, str | None]:
        """(content key, mean rgb, the RECT_TEXTURE_SIZE^2 layer, the error or None) of a
        RectLight's texture:file."""
        key, rec = self._rect(light)
        return key, rec["mean"], rec["layer"], rec["error"]

    # ------------------------------------------------------------------ domes
    def _dome(self, light) -> tuple[tuple, dict]:
        from hdfx.materials.environment import Environment
        from hdfx.textures.loader import TextureError, TextureRequest, load

        p = light.state.params
        tex = p.get("inputs:texture:file")
        fmt = str(p.get("inputs:texture:format") or "automatic")
        key = ("dome", light.path, asset_file(tex), fmt)
        rec = self.records.get(key)
        if rec is None:
            rec = self.records[key] = {"env": None, "pre": None, "mean": None, "note": None}
            anchor = getattr(light, "file_anchors", {}).get("inputs:texture:file")
            try:
                img = load(TextureRequest(tex.path, anchor, "raw"))
                if isinstance(img, dict):
                    raise TextureError(f"{tex.path}: <UDIM> is not a dome texture")
                env = Environment(img.pixels, fmt, name=light.path)
                rec["env"], rec["mean"] = env, env.mean_radiance()
                rec["note"] = "; ".join(env.notes) or None
            except TextureError as exc:
                rec["note"] = f"{light.path}: {exc}; the dome lights with its colour only"
            self._count("light_files")
        return key, rec

    def _prefilter(self, light, rec: dict) -> None:
        if rec["pre"] is not None:
            return
        env = rec["env"]
        method = self.dome_method
        if method == "auto":
            from hdfx.passes.dome_prefilter import MAX_SAMPLES

            wide = env.level0_width(self.dome_resolution) > GL_PREFILTER_MIN_WIDTH
            fits = self.dome_samples <= MAX_SAMPLES
            method = "gl" if wide and fits else "numpy"
        pre = rec["pre"] = env.prefiltered(
            self.dome_resolution, self.dome_samples,
            levels_fn=self.gl_levels if method == "gl" else None, method=method)
        self.dome_ms += pre.ms
        self.dome_prefilter[light.path] = {
            "ms": round(pre.ms, 3), "cached": pre.cached,
            "resolution": int(pre.levels[0].shape[1]), "levels": len(pre.levels),
            "samples": int(self.dome_samples), "method": method}

    def dome(self, light, prefilter: bool) -> tuple:
        """(DomeTexture or None, note or None) of a textured dome: its loaded map oriented by
        the light's transform and poleAxis and, when ``prefilter``, its prefiltered chain
        (made in commit; here only for a dome commit did not pick, e.g. the reference's)."""
        from hdfx.materials.environment import dome_to_world
        from hdfx.passes.lighting import DomeTexture

        _key, rec = self._dome(light)
        if rec["env"] is None:
            return None, rec["note"]
        p = light.state.params
        env = rec["env"].oriented(dome_to_world(light.state.transform, light.type_name,
                                                p.get("poleAxis"), self.up_axis))
        if prefilter:
            self._prefilter(light, rec)
        return DomeTexture(light.path, env, rec["pre"] if prefilter else None,
                           rec["mean"]), rec["note"]

    @property
    def domes(self) -> dict:
        """(light, file, format) -> {"env", "pre", "mean", "note"} of the loaded domes."""
        return {k[1:]: v for k, v in self.records.items() if k[0] == "dome"}


def resample(px: np.ndarray, size: int) -> np.ndarray:
    """Bilinear resampling of (H, W, C) onto (size, size, C) at texel centres: the layer a
    rect light's texture takes in the array (its mean is taken before, from the file)."""
    h, w = px.shape[:2]
    y = np.clip((np.arange(size) + 0.5) / size * h - 0.5, 0.0, h - 1.0)
    x = np.clip((np.arange(size) + 0.5) / size * w - 0.5, 0.0, w - 1.0)
    y0, x0 = np.floor(y).astype(int), np.floor(x).astype(int)
    y1, x1 = np.minimum(y0 + 1, h - 1), np.minimum(x0 + 1, w - 1)
    fy, fx = (y - y0)[:, None, None], (x - x0)[None, :, None]
    top = px[y0][:, x0] * (1 - fx) + px[y0][:, x1] * fx
    bottom = px[y1][:, x0] * (1 - fx) + px[y1][:, x1] * fx
    return top * (1 - fy) + bottom * fy
