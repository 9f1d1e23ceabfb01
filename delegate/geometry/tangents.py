"""Per-vertex tangent frames from UVs, for tangent-space normal maps.

MikkTSpace-compatible in the ways that matter for baked maps: per-triangle tangents from the
position/st derivatives are accumulated (angle-weighted) over the vertices that share a
point, an st and a normal, Gram-Schmidt-orthogonalised against the vertex normal, and carry a
handedness sign in w (mirrored UVs give -1). Degenerate st (zero-area UV triangles) or
non-finite data give (0,0,0,0): the shader then falls back to a screen-derivative frame and,
failing that, to the unperturbed normal. Pure numpy; no USD, no GL.
"""
from __future__ import annotations

import numpy as np


def vertex_tangents(positions: np.ndarray, normals: np.ndarray, st: np.ndarray,
                    triangles: np.ndarray, point_index: np.ndarray | None = None) -> np.ndarray:
    """(K,4) float32 tangents for face-vertex data; ``point_index`` (K,) welds face-vertices
    that share a USD point (plus equal st and normal) so the frame is smooth across faces."""
    k = len(positions)
    out = np.zeros((k, 4), np.float32)
    if k == 0 or len(triangles) == 0:
        return out
    p = positions.astype(np.float64)
    uv = st.astype(np.float64)
    n = normals.astype(np.float64)
    tri = triangles.astype(np.int64)
    e1 = p[tri[:, 1]] - p[tri[:, 0]]
    e2 = p[tri[:, 2]] - p[tri[:, 0]]
    d1 = uv[tri[:, 1]] - uv[tri[:, 0]]
    d2 = uv[tri[:, 2]] - uv[tri[:, 0]]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    ok = np.isfinite(det) & (np.abs(det) > 1e-20)
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    t = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * inv[:, None]
    b = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * inv[:, None]
    t[~ok] = 0.0
    b[~ok] = 0.0
    # Corner angles weight each triangle's contribution (MikkTSpace weights by angle too).
    corners = np.zeros((len(tri), 3))
    for c in range(3):
        a = p[tri[:, (c + 1) % 3]] - p[tri[:, c]]
        bb = p[tri[:, (c + 2) % 3]] - p[tri[:, c]]
        la = np.linalg.norm(a, axis=1) * np.linalg.norm(bb, axis=1)
        cosang = np.einsum("ij,ij->i", a, bb) / np.where(la > 0, la, 1.0)
        corners[:, c] = np.arccos(np.clip(cosang, -1.0, 1.0))
    if point_index is not None:
        key = np.column_stack([point_index.astype(np.float64), np.round(uv, 6),
                               np.round(n, 4)])
        _, weld = np.unique(key, axis=0, return_inverse=True)
        weld = weld.ravel()
    else:
        weld = np.arange(k)
    nw = int(weld.max()) + 1
    acc_t = np.zeros((nw, 3))
    acc_b = np.zeros((nw, 3))
    for c in range(3):
        idx = weld[tri[:, c]]
        w = corners[:, c:c + 1]
        np.add.at(acc_t, idx, t * w)
        np.add.at(acc_b, idx, b * w)
    tv = acc_t[weld]
    bv = acc_b[weld]
    # Gram-Schmidt against the vertex normal; handedness from the bitangent.
    tv = tv - n * np.einsum("ij,ij->i", n, tv)[:, None]
    length = np.linalg.norm(tv, axis=1)
    good = np.isfinite(length) & (length > 1e-12)
    tv = np.where(good[:, None], tv / np.where(good, length, 1.0)[:, None], 0.0)
    sign = np.where(np.einsum("ij,ij->i", np.cross(n, tv), bv) < 0.0, -1.0, 1.0)
    out[:, :3] = tv
    out[:, 3] = np.where(good, sign, 0.0)
    return out
