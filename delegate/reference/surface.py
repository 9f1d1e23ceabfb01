"""Material networks evaluated at ray hits: the reference renderer's side of the materials.

Written from the network data (``hdfx.materials.network``) and the UsdPreviewSurface /
UsdUVTexture specs, not from the GLSL: constants, UsdUVTexture (full-resolution texels,
bilinear, wrap black/clamp/repeat/mirror/useMetadata, scale, bias, channel outputs, fallback
for a file that does not load), UsdTransform2d, primvar readers (displayColor/displayOpacity
through the mesh colour; other primvars use the reader's fallback), the normal map in the
tangent frame of the mesh, and the opacity classes (cut-out, presence, and translucent,
whose ``1 - opacity`` the integrator either lets through straight or refracts:
``Shading.glass``).

Differences from the GL effect, on purpose: textures are never mip-filtered or size-capped
(those are GL knobs measured against this), and an external GLSL effect cannot run here: it is
shaded as a default UsdPreviewSurface with the mesh's displayColor (warned once).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hdfx.materials.brdf import SurfaceParams, safe_normalize
from hdfx.materials.network import (PREVIEW_SURFACE_DEFAULTS, SURFACE_FALLBACK,
                                    SURFACE_PREVIEW, MaterialNetwork, TextureNode,
                                    fallback_network)

_CHANNEL = {"r": 0, "g": 1, "b": 2, "a": 3}


def _wrap(x: np.ndarray, n: int, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """Texel index and in-range mask for integer coordinates ``x`` of an axis of ``n``."""
    if mode == "repeat":
        return np.mod(x, n), np.ones(x.shape, bool)
    if mode == "mirror":
        m = np.mod(x, 2 * n)
        return np.where(m < n, m, 2 * n - 1 - m), np.ones(x.shape, bool)
    inside = (x >= 0) & (x < n)
    return np.clip(x, 0, n - 1), inside if mode == "black" else np.ones(x.shape, bool)


def sample_bilinear(img: np.ndarray, s: np.ndarray, t: np.ndarray, wrap_s: str,
                    wrap_t: str) -> np.ndarray:
    """Bilinear lookup (N,4) of an (H,W,4) image whose row 0 is t = 0 (texel centres at
    (i + 0.5) / size, as GL). ``black`` gives transparent black outside [0, 1]."""
    h, w = img.shape[:2]
    x = np.nan_to_num(s, nan=0.0) * w - 0.5
    y = np.nan_to_num(t, nan=0.0) * h - 0.5
    # Keep the integer conversion finite; the wrap modes handle any coordinate in range.
    x = np.clip(x, -1e9, 1e9)
    y = np.clip(y, -1e9, 1e9)
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    out = np.zeros((len(s), 4))
    for dy, wy in ((0, 1.0 - fy), (1, fy)):
        yi, yok = _wrap(y0 + dy, h, wrap_t)
        for dx, wx in ((0, 1.0 - fx), (1, fx)):
            xi, xok = _wrap(x0 + dx, w, wrap_s)
            texel = img[yi, xi].astype(np.float64) * (xok & yok)[:, None]
            out += texel * (wx * wy)
    return out


@dataclass
class Hits:
    """What the integrator knows at a batch of hits (world space)."""

    item: np.ndarray        # (N,) draw item
    normal: np.ndarray      # (N,3) interpolated vertex normal, unit, towards the viewer side
    geo_normal: np.ndarray  # (N,3) geometric normal, towards the viewer side
    front: np.ndarray       # (N,) bool: the front side was hit
    view: np.ndarray        # (N,3) towards the viewer (unit)
    st: np.ndarray          # (N,2)
    color: np.ndarray       # (N,4)
    tangent: np.ndarray     # (N,4)


@dataclass
class Shading:
    """The evaluated surface at hits."""

    params: SurfaceParams   # arrays per hit
    normal: np.ndarray      # (N,3) shading normal (normal map applied)
    emission: np.ndarray    # (N,3)
    alpha: np.ndarray       # (N,) coverage of this layer (0 for a cut-out)
    w_diffuse: np.ndarray   # (N,) opacity weight of diffuse + emission
    w_specular: np.ndarray  # (N,) opacity weight of the specular part
    occlusion: np.ndarray   # (N,) the occlusion input (applied to dome light only)
    glass: np.ndarray | None = None   # (N,) weight of the refracting part (see evaluate)


class MaterialEvaluator:
    """Evaluates the networks of the draw items' materials at hits. Textures are loaded once
    (full resolution) and shared by every material that uses the same node."""

    def __init__(self, index, warn) -> None:
        self.index = index
        self.warn = warn
        self._textures: dict = {}
        self._networks: dict = {}
        self._warned: set[str] = set()

    def network(self, path: str | None) -> MaterialNetwork:
        if path in self._networks:
            return self._networks[path]
        prim = self.index.sprims.get(path) if path else None
        net = getattr(prim, "network", None) or fallback_network(path or "<unbound>")
        if net.surface not in (SURFACE_PREVIEW, SURFACE_FALLBACK):
            self._once(f"{net.path}: the reference renderer cannot run external effect "
                       f"{net.glslfx_source or net.surface!r}; shaded as a default "
                       f"UsdPreviewSurface with displayColor")
            net = fallback_network(net.path)
        self._networks[path] = net
        return net

    def _once(self, msg: str) -> None:
        if msg not in self._warned:
            self._warned.add(msg)
            self.warn(msg)

    # ------------------------------------------------------------------ textures
    def _texture(self, node: TextureNode):
        if node in self._textures:
            return self._textures[node]
        from hdfx.textures.loader import TextureError, TextureRequest, load, to_rgba

        result = None
        try:
            img = load(TextureRequest(node.asset_path, node.anchor, node.source_color_space))
            if isinstance(img, dict):   # <UDIM>: tile -> image
                result = ("udim", {k: (to_rgba(v.pixels), v.wrap_metadata)
                                   for k, v in img.items()})
            else:
                result = ("2d", (to_rgba(img.pixels), img.wrap_metadata))
        except TextureError as exc:
            self._once(f"{node.prim_path}: {exc}; its fallback {node.fallback} is used")
        self._textures[node] = result
        return result

    def _st(self, node: TextureNode, hits: Hits, sel: np.ndarray) -> np.ndarray:
        src = node.st
        if src.primvar:
            st = hits.st[sel].astype(np.float64)
        else:
            st = np.broadcast_to(np.asarray(src.fallback, float), (int(sel.sum()), 2)).copy()
        xf = src.transform
        if xf is not None:
            x, y = st[:, 0] * xf.scale[0], st[:, 1] * xf.scale[1]
            c, s = np.cos(np.radians(xf.rotation)), np.sin(np.radians(xf.rotation))
            st = np.stack([xf.translation[0] + c * x - s * y,
                           xf.translation[1] + s * x + c * y], -1)
        return st

    def texture_rgba(self, node: TextureNode, hits: Hits, sel: np.ndarray) -> np.ndarray:
        """(M,4) UsdUVTexture output at the selected hits: texel * scale + bias, or the authored
        fallback where the file cannot be read (or st is outside every UDIM tile)."""
        tex = self._texture(node)
        m = int(sel.sum())
        fallback = np.broadcast_to(np.asarray(node.fallback, float), (m, 4)).copy()
        if tex is None:     # the spec's fallback, as authored (not through scale and bias)
            return fallback
        st = self._st(node, hits, sel)
        scale, bias = np.asarray(node.scale, float), np.asarray(node.bias, float)
        if tex[0] == "udim":
            out = fallback
            tu, tv = np.floor(st[:, 0]), np.floor(st[:, 1])
            tile = (1001 + tu + 10 * tv).astype(np.int64)
            for k, (img, meta) in tex[1].items():
                here = (tile == k) & (tu >= 0) & (tu < 10)
                if here.any():
                    out[here] = self._lookup(node, img, meta, st[here] - np.stack(
                        [tu[here], tv[here]], -1)) * scale + bias
            return out
        img, meta = tex[1]
        return self._lookup(node, img, meta, st) * scale + bias

    @staticmethod
    def _lookup(node: TextureNode, img, meta, st) -> np.ndarray:
        ws, wt = node.wrap_s, node.wrap_t
        if ws == "useMetadata":
            ws = meta[0] if meta else "black"
        if wt == "useMetadata":
            wt = meta[1] if meta else "black"
        return sample_bilinear(img, st[:, 0], st[:, 1], ws, wt)

    # ------------------------------------------------------------------ inputs
    def _input(self, net: MaterialNetwork, name: str, hits: Hits, sel: np.ndarray
               ) -> np.ndarray:
        """(M, width) value of a preview input at the selected hits."""
        width = len(PREVIEW_SURFACE_DEFAULTS[name])
        m = int(sel.sum())
        inp = net.input(name)
        if net.surface == SURFACE_FALLBACK and name in ("diffuseColor", "opacity"):
            return hits.color[sel, :3] if name == "diffuseColor" else hits.color[sel, 3:4]
        if inp.kind == "texture" and inp.texture is not None:
            rgba = self.texture_rgba(inp.texture, hits, sel)
            if inp.channel == "rgb" or inp.channel == "":
                v = rgba[:, :3]
            else:
                v = rgba[:, _CHANNEL[inp.channel]:_CHANNEL[inp.channel] + 1]
            return v[:, :width] if v.shape[1] >= width else np.repeat(v[:, :1], width, 1)
        if inp.kind == "primvar":
            # The mesh colour carries the diffuseColor / opacity readers' primvars.
            if name == "diffuseColor" and inp.primvar:
                c = hits.color[sel, :3]
                return c if inp.channel != "r" else np.repeat(c[:, :1], 3, 1)
            if name == "opacity" and inp.primvar:
                return hits.color[sel, 3:4]
            self._once(f"{net.path}: {name} reads primvar {inp.primvar!r}; the reference "
                       f"uses the reader's fallback {inp.value}")
        vals = tuple(float(x) for x in inp.value) or PREVIEW_SURFACE_DEFAULTS[name]
        if len(vals) != width:
            vals = PREVIEW_SURFACE_DEFAULTS[name]
        return np.broadcast_to(np.asarray(vals, float), (m, width)).copy()

    def evaluate(self, hits: Hits, materials: list[str | None]) -> Shading:
        """Every hit's surface; ``materials[item]`` is the material path of each draw item."""
        n = len(hits.item)
        vals = {k: np.zeros((n, len(d))) for k, d in PREVIEW_SURFACE_DEFAULTS.items()}
        presence = np.zeros(n, bool)
        for it in np.unique(hits.item):
            sel = hits.item == it
            net = self.network(materials[it])
            for name in vals:
                if name == "displacement":
                    continue
                vals[name][sel] = self._input(net, name, hits, sel)
            presence[sel] = net.opacity_mode == "presence"
        params = SurfaceParams(
            diffuse_color=vals["diffuseColor"], emissive_color=vals["emissiveColor"],
            use_specular_workflow=vals["useSpecularWorkflow"][:, 0],
            specular_color=vals["specularColor"], metallic=vals["metallic"][:, 0],
            roughness=vals["roughness"][:, 0], clearcoat=vals["clearcoat"][:, 0],
            clearcoat_roughness=vals["clearcoatRoughness"][:, 0],
            opacity=vals["opacity"][:, 0], opacity_threshold=vals["opacityThreshold"][:, 0],
            ior=vals["ior"][:, 0], occlusion=vals["occlusion"][:, 0])
        op = np.clip(np.nan_to_num(vals["opacity"][:, 0], nan=1.0), 0.0, 1.0)
        thr = np.clip(np.nan_to_num(vals["opacityThreshold"][:, 0]), 0.0, 1.0)
        masked = thr > 0.0
        alpha = np.where(masked, (op >= thr).astype(float), op)
        w_d = alpha
        w_s = np.where(masked | presence, alpha, 1.0)
        normal = self._normal(hits, vals["normal"], self._has_normal_map(hits, materials))
        emission = np.maximum(np.nan_to_num(vals["emissiveColor"]), 0.0)
        occlusion = np.clip(np.nan_to_num(vals["occlusion"][:, 0], nan=1.0), 0.0, 1.0)
        # Translucent in the default "transparent" mode (not a cut-out, not presence): the
        # 1 - opacity the GL composite lets through straight is, for a renderer that bends
        # light, a clear dielectric interface (spec: "even a fully transparent object still
        # receives lighting as, for example, perfectly clear glass still has a specular
        # response"; ior is "to be used for translucent objects"). The integrator refracts
        # it for bounces > 1 and keeps it straight-through otherwise.
        glass = np.where(masked | presence, 0.0, 1.0 - alpha)
        return Shading(params, normal, emission, alpha, w_d, w_s, occlusion, glass)

    def _has_normal_map(self, hits: Hits, materials) -> np.ndarray:
        def has_map(m) -> bool:
            inp = self.network(m).input("normal")
            if inp.is_constant:
                return False
            # a normal map whose file cannot be read is no normal map (warned once on load)
            return not (inp.kind == "texture" and inp.texture is not None
                        and self._texture(inp.texture) is None)
        mapped = np.array([has_map(m) for m in materials], bool)
        return mapped[hits.item]

    @staticmethod
    def _normal(hits: Hits, nt: np.ndarray, mapped: np.ndarray) -> np.ndarray:
        """The tangent-space normal map in the mesh's tangent frame (per-vertex tangents;
        a zero tangent keeps the interpolated normal); bent back above the viewer's horizon."""
        ng = hits.normal
        n = ng.copy()
        if mapped.any():
            len2 = np.sum(nt * nt, -1)
            t = hits.tangent[:, :3].astype(np.float64)
            t = t - ng * np.sum(ng * t, -1, keepdims=True)
            tl = np.sum(t * t, -1)
            ok = mapped & (len2 > 1e-6) & np.isfinite(len2) & (tl > 1e-12) & np.isfinite(tl)
            t = t / np.sqrt(np.where(tl > 0, tl, 1.0))[:, None]
            sgn = np.where(hits.tangent[:, 3] < 0, -1.0, 1.0) * np.where(hits.front, 1.0, -1.0)
            b = np.cross(ng, t) * sgn[:, None]
            bent, _ = safe_normalize(t * nt[:, :1] + b * nt[:, 1:2] + ng * nt[:, 2:3], ng)
            n = np.where(ok[:, None], bent, ng)
        nv = np.sum(n * hits.view, -1)
        fix = mapped & (nv < 1e-3)      # as the GL effect: only a perturbed normal is bent
        if fix.any():
            n[fix], _ = safe_normalize(n[fix] + hits.view[fix] * (1e-3 - nv[fix])[:, None],
                                       ng[fix])
        return n
