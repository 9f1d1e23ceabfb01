"""``texture_size = "auto"`` (Engine.prepare_range): per texture file, the power of two at or
above the largest screen size it is seen at over a frame range. The engine syncs each time of
the range and collects the draw items' boxes and cameras; these functions turn them into
sizes (vectorised over frames and instances), which the registry applies at its next commit
(``ResourceRegistry.set_texture_auto_sizes``). No GL, no USD.
"""
from __future__ import annotations

import math

import numpy as np

AUTO_TEXTURE_MIN = 64       # px: the smallest automatic texture size


def auto_sizes(keys: dict, sizes: np.ndarray) -> dict:
    """(asset path, anchor) -> upload size: the power of two at or above the screen size
    (at least AUTO_TEXTURE_MIN); keys seen reaching behind the camera (inf) are left out
    (the full file)."""
    auto = {}
    for key, k in keys.items():
        px = sizes[k]
        if np.isfinite(px):
            auto[key] = int(max(AUTO_TEXTURE_MIN, 2 ** math.ceil(math.log2(max(px, 1.0)))))
    return auto


def texture_pairs(index, items, keys: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(item, texture key id, UV span) for every textured draw item: the span is the
    largest extent of the mesh's st times the texture's Transform2d scale (1 without
    UVs). Runs when the layout changes, not per frame."""
    from hdfx.materials.effect import surface_features

    out_i, out_k, out_s = [], [], []
    spans: dict[int, float] = {}
    for i, (mesh, mat) in enumerate(zip(items.meshes, items.item_material)):
        prim = index.get(mat) if mat else None
        network = getattr(prim, "network", None)
        if network is None:
            continue
        for node in surface_features(network).textures:
            if id(mesh) not in spans:
                st = np.nan_to_num(np.asarray(mesh.geometry.st, np.float64))
                ext = float((st.max(0) - st.min(0)).max()) if len(st) else 0.0
                spans[id(mesh)] = ext if ext > 0 else 1.0
            xf = node.st.transform
            scale = max(abs(xf.scale[0]), abs(xf.scale[1])) if xf is not None else 1.0
            out_i.append(i)
            out_k.append(keys.setdefault((node.asset_path, node.anchor), len(keys)))
            out_s.append(spans[id(mesh)] * (scale if scale > 0 else 1.0))
    return (np.asarray(out_i, np.int64), np.asarray(out_k, np.int64),
            np.asarray(out_s, np.float64))


def texture_screen_sizes(rows: list[tuple], cams: list[tuple], n_items: int,
                         pairs: list[tuple], n_keys: int) -> np.ndarray:
    """The largest on-screen size (px) per texture key over all frames, vectorised over
    frames and instances at once: each instance box's 8 corners projected by its frame's
    camera, the larger pixel extent of their bounding rectangle (inf when a corner lies
    behind the camera), 0 when the box is outside the frustum; per item the maximum, then per
    texture the item's size times its texels per item width."""
    if not rows or n_keys == 0:
        return np.zeros(n_keys)
    boxes = np.concatenate([r[0] for r in rows])                      # (R,2,3)
    item = np.concatenate([r[1] for r in rows])                       # (R,)
    frame = np.concatenate([np.full(len(r[0]), f) for f, r in enumerate(rows)])
    vp = np.stack([c[0] for c in cams])                               # (F,4,4)
    half_px = np.array([(c[1] * 0.5, c[2] * 0.5) for c in cams])      # (F,2)
    corner = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)])
    pts = np.stack([boxes[:, corner[:, 0], 0], boxes[:, corner[:, 1], 1],
                    boxes[:, corner[:, 2], 2], np.ones((len(boxes), 8))], axis=-1)
    clip = np.einsum("rij,rkj->rki", vp[frame], pts)                  # (R,8,4)
    # Frustum test of the box (the GL clip planes; any corner inside each plane's half).
    planes = np.stack([vp[:, 3] + vp[:, 0], vp[:, 3] - vp[:, 0], vp[:, 3] + vp[:, 1],
                       vp[:, 3] - vp[:, 1], vp[:, 3] + vp[:, 2], vp[:, 3] - vp[:, 2]], 1)
    d = np.einsum("rkj,rpj->rpk", pts, planes[frame])                 # (R,6,8)
    visible = np.all(d.max(axis=2) >= 0, axis=1)
    w = clip[..., 3]
    in_front = np.all(w > 1e-9, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc = clip[..., :2] / np.where(w > 1e-9, w, 1.0)[..., None]
    extent = (ndc.max(axis=1) - ndc.min(axis=1)) * half_px[frame]     # (R,2) px
    size = np.where(in_front, extent.max(axis=1), np.inf)
    size = np.where(visible, size, 0.0)
    per_item = np.zeros(n_items)
    np.maximum.at(per_item, item, size)
    needed = np.zeros(n_keys)
    p_item = np.concatenate([p[0] for p in pairs])
    p_key = np.concatenate([p[1] for p in pairs])
    p_span = np.concatenate([p[2] for p in pairs])
    if len(p_item):
        np.maximum.at(needed, p_key, per_item[p_item] * p_span)
    return needed
