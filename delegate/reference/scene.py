"""Draw items flattened into world-space triangles, and the Embree scene over them.

Every drawn copy of every draw item (``index.draw_items``: mesh x material group x winding,
instances included) becomes world triangles with their face-vertex attributes (normal, st,
colour, tangent) in world space, so a hit's attributes are one barycentric blend away. Built
once per layout / data version of the draw items: a frame where nothing moved reuses it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hdfx.errors import HdfxError


def _embree():
    try:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh
    except ImportError as exc:    # pragma: no cover - the package is a declared dependency
        raise HdfxError("the reference renderer needs the 'embreex' package "
                        "(make setup installs it)") from exc
    return rtcore_scene, TriangleMesh


@dataclass
class FlatScene:
    """World triangles (T,3,3) and per-corner attributes, plus per-triangle ids."""

    positions: np.ndarray     # (T,3,3) float64 world
    normals: np.ndarray       # (T,3,3) float32 world (not normalised: blended then normalised)
    st: np.ndarray            # (T,3,2) float32
    colors: np.ndarray        # (T,3,4) float32 displayColor rgb + displayOpacity
    tangents: np.ndarray      # (T,3,4) float32 world xyz + handedness
    geo_normals: np.ndarray   # (T,3) float64 unit geometric normal, towards the front side
    item: np.ndarray          # (T,) int64 draw item of each triangle
    prim_id: np.ndarray       # (T,) int64 primId of each triangle
    double_sided: np.ndarray  # (T,) bool
    scene: object = None      # embreex EmbreeScene
    bounds: np.ndarray | None = None   # (2,3)

    @property
    def triangle_count(self) -> int:
        return len(self.item)

    def interpolate(self, tri: np.ndarray, u: np.ndarray, v: np.ndarray, name: str
                    ) -> np.ndarray:
        """A per-corner attribute at barycentrics (u, v) of triangles ``tri``."""
        a = getattr(self, name)[tri]
        w0 = (1.0 - u - v)[:, None]
        return a[:, 0] * w0 + a[:, 1] * u[:, None] + a[:, 2] * v[:, None]

    def trace(self, origins: np.ndarray, dirs: np.ndarray, tmax: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Closest hits: (triangle or -1, t, u, v)."""
        n = len(origins)
        if n == 0 or self.scene is None:
            return (np.full(n, -1, np.int64), np.full(n, np.inf), np.zeros(n), np.zeros(n))
        kw = {} if tmax is None else {"dists": np.minimum(tmax, 3e38).astype(np.float32)}
        r = self.scene.run(origins.astype(np.float32), dirs.astype(np.float32), output=1, **kw)
        tri = r["primID"].astype(np.int64)
        t = np.where(tri >= 0, r["tfar"].astype(np.float64), np.inf)
        return tri, t, r["u"].astype(np.float64), r["v"].astype(np.float64)

    def occluded(self, origins: np.ndarray, dirs: np.ndarray, tmax: np.ndarray) -> np.ndarray:
        """Any hit before ``tmax`` (bool per ray)."""
        n = len(origins)
        if n == 0 or self.scene is None:
            return np.zeros(n, bool)
        r = self.scene.run(origins.astype(np.float32), dirs.astype(np.float32),
                           dists=np.minimum(tmax, 3e38).astype(np.float32), query="OCCLUDED")
        return np.asarray(r) >= 0


def flatten(draw_items) -> FlatScene:
    """World triangles of every drawn instance of every draw item (vectorised per item)."""
    pos, nrm, st, col, tan, gn, item, pid, ds = [], [], [], [], [], [], [], [], []
    for i, mesh in enumerate(draw_items.meshes):
        geo = mesh.geometry
        first, count = int(draw_items.item_first[i]), int(draw_items.item_count[i])
        t0, tc = int(draw_items.item_tri_first[i]), int(draw_items.item_tri_count[i])
        tris = geo.triangles[t0:t0 + tc].astype(np.int64)
        if len(tris) == 0 or count == 0:
            continue
        models = draw_items.models[first:first + count]              # (C,4,4)
        prim = draw_items.prim_ids[first:first + count].astype(np.int64)
        # A copy scaled to zero (or with a non-finite transform) covers nothing, and its
        # normal matrix does not exist.
        with np.errstate(invalid="ignore"):
            vol = np.linalg.det(models[:, :3, :3])
        keep = np.isfinite(vol) & (vol != 0.0)
        if not keep.all():
            models, prim = models[keep], prim[keep]
            if len(models) == 0:
                continue
        rot = models[:, :3, :3]
        normal_m = np.linalg.inv(rot).transpose(0, 2, 1)             # inverse transpose
        det = np.sign(np.linalg.det(rot))
        p = geo.positions[tris].astype(np.float64)                  # (T,3,3)
        wp = np.einsum("cij,tkj->ctki", rot, p) + models[:, None, None, :3, 3]
        wn = np.einsum("cij,tkj->ctki", normal_m, geo.normals[tris].astype(np.float64))
        tg = geo.tangents[tris]
        wt = np.einsum("cij,tkj->ctki", rot, tg[..., :3].astype(np.float64))
        hand = tg[None, ..., 3:4] * det[:, None, None, None]
        c_n = len(models)
        e1, e2 = wp[:, :, 1] - wp[:, :, 0], wp[:, :, 2] - wp[:, :, 0]
        g = np.cross(e1, e2) * det[:, None, None]       # a mirroring copy reverses the winding
        g /= np.maximum(np.linalg.norm(g, axis=-1, keepdims=True), 1e-300)
        pos.append(wp.reshape(-1, 3, 3))
        nrm.append(wn.reshape(-1, 3, 3).astype(np.float32))
        st.append(np.broadcast_to(geo.st[tris], (c_n,) + geo.st[tris].shape).reshape(-1, 3, 2))
        col.append(np.broadcast_to(geo.colors[tris], (c_n,) + geo.colors[tris].shape)
                   .reshape(-1, 3, 4))
        tan.append(np.concatenate([wt, np.broadcast_to(hand, wt.shape[:-1] + (1,))], -1)
                   .reshape(-1, 3, 4).astype(np.float32))
        gn.append(g.reshape(-1, 3))
        n_tri = c_n * len(tris)
        item.append(np.full(n_tri, i, np.int64))
        pid.append(np.repeat(prim, len(tris)))
        ds.append(np.full(n_tri, bool(mesh.double_sided)))
    if not pos:
        z = np.zeros((0, 3, 3))
        return FlatScene(z, z.astype(np.float32), np.zeros((0, 3, 2), np.float32),
                         np.zeros((0, 3, 4), np.float32), np.zeros((0, 3, 4), np.float32),
                         np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(0, np.int64),
                         np.zeros(0, bool))
    flat = FlatScene(np.concatenate(pos), np.concatenate(nrm), np.concatenate(st).astype(
        np.float32), np.concatenate(col).astype(np.float32), np.concatenate(tan),
        np.concatenate(gn), np.concatenate(item), np.concatenate(pid), np.concatenate(ds))
    finite = np.isfinite(flat.positions).all(axis=(1, 2))
    tris = np.where(finite[:, None, None], flat.positions, 0.0).astype(np.float32)
    rtcore_scene, TriangleMesh = _embree()
    flat.scene = rtcore_scene.EmbreeScene()
    TriangleMesh(flat.scene, tris)
    pts = flat.positions[finite].reshape(-1, 3)
    flat.bounds = np.stack([pts.min(0), pts.max(0)]) if len(pts) else None
    return flat
