#!/usr/bin/env python
"""Build the bundled hdfx sample shot: ``sample_shot.usda`` plus its textures.

The shot is modelled on the test scene of J. Loviscach, "Emulating an Offline
Renderer by 3D Graphics Hardware" (WSCG 2004): a small furnished room seen by
a moving camera, lit by four shadow-casting spot lights and a dim dome light,
about 17,000 polygons (mostly quads) with four UsdPreviewSurface materials.

Everything is generated procedurally and deterministically (seeded numpy, no
timestamps), so rerunning the script reproduces the committed files byte for
byte::

    python usd_scenes/sample_shot/build_sample_shot.py [--out DIR]

Conventions: upAxis Y, metersPerUnit 1, frames 1..22 at 24 fps, lights and
cameras look down their local -Z.  Every mesh carries ``primvars:displayColor``
and ``primvars:st``; hard-surface meshes are ``subdivisionScheme = "none"``
with authored normals, and the vase is left as a Catmull-Clark surface with
no normals (the renderer computes smooth ones).
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdRender, UsdShade, Vt

HERE = Path(__file__).resolve().parent
SEED = 2004
START_FRAME = 1
END_FRAME = 22
FPS = 24.0
RESOLUTION = (640, 480)
TEX_DIR = "textures"
# Decimal places kept for point/normal/st data: keeps the file small and the
# text stable against last-ulp differences in libm.
ROUND = 5


# --------------------------------------------------------------------------
# Mesh construction
# --------------------------------------------------------------------------


@dataclass
class MeshData:
    """Polygon mesh arrays ready to be written to a UsdGeom.Mesh."""

    points: np.ndarray  # (P, 3) float64
    counts: np.ndarray  # (F,) int
    indices: np.ndarray  # (sum(counts),) int
    st: np.ndarray  # (P, 2) for vertex or (sum(counts), 2) for faceVarying
    st_interp: str
    normals: np.ndarray | None = None
    normals_interp: str = UsdGeom.Tokens.vertex


def merge(parts: list[MeshData]) -> MeshData:
    """Concatenate meshes that share the same primvar interpolations."""
    first = parts[0]
    assert all(p.st_interp == first.st_interp for p in parts)
    assert all(p.normals_interp == first.normals_interp for p in parts)
    offsets = np.cumsum([0] + [len(p.points) for p in parts[:-1]])
    normals = None
    if first.normals is not None:
        normals = np.concatenate([p.normals for p in parts])
    return MeshData(
        np.concatenate([p.points for p in parts]),
        np.concatenate([p.counts for p in parts]),
        np.concatenate([p.indices + o for p, o in zip(parts, offsets)]),
        np.concatenate([p.st for p in parts]),
        first.st_interp,
        normals,
        first.normals_interp,
    )


def box(
    size: tuple[float, float, float],
    divs: tuple[int, int, int],
    center: tuple[float, float, float] = (0.0, 0.0, 0.0),
    st_scale: float = 1.0,
) -> MeshData:
    """A watertight, subdivided box of quads.

    Corner points are shared between faces; normals and st are faceVarying
    (flat per side, st proportional to world size times ``st_scale``).
    """
    hx, hy, hz = (s / 2.0 for s in size)
    nx, ny, nz = divs
    ex, ey, ez = np.eye(3)
    # (corner, u axis, v axis, u divisions, v divisions); u x v = outward normal.
    sides = [
        ((hx, -hy, hz), -ez * size[2], ey * size[1], nz, ny),  # +X
        ((-hx, -hy, -hz), ez * size[2], ey * size[1], nz, ny),  # -X
        ((-hx, hy, hz), ex * size[0], -ez * size[2], nx, nz),  # +Y
        ((-hx, -hy, -hz), ex * size[0], ez * size[2], nx, nz),  # -Y
        ((-hx, -hy, hz), ex * size[0], ey * size[1], nx, ny),  # +Z
        ((hx, -hy, -hz), -ex * size[0], ey * size[1], nx, ny),  # -Z
    ]
    all_points, all_idx, all_st, all_n = [], [], [], []
    base = 0
    for corner, u, v, nu, nv in sides:
        c = np.asarray(corner)
        iu, iv = np.meshgrid(np.arange(nu + 1), np.arange(nv + 1), indexing="ij")
        fu, fv = iu / nu, iv / nv
        pts = c + fu[..., None] * u + fv[..., None] * v  # (nu+1, nv+1, 3)
        all_points.append(pts.reshape(-1, 3))
        grid = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1) + base
        quads = np.stack(
            [grid[:-1, :-1], grid[1:, :-1], grid[1:, 1:], grid[:-1, 1:]], axis=-1
        ).reshape(-1, 4)
        all_idx.append(quads)
        uv = np.stack([fu * np.linalg.norm(u), fv * np.linalg.norm(v)], axis=-1)
        uv = uv.reshape(-1, 2) * st_scale
        all_st.append(uv[quads - base].reshape(-1, 2))
        normal = np.cross(u, v)
        normal /= np.linalg.norm(normal)
        all_n.append(np.tile(normal, (quads.size, 1)))
        base += (nu + 1) * (nv + 1)
    points = np.concatenate(all_points)
    quads = np.concatenate(all_idx)
    # Weld coincident points along the box edges.
    keys = np.round(points * 1e6).astype(np.int64)
    uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
    welded = np.zeros((len(uniq), 3))
    welded[inverse.ravel()] = points
    return MeshData(
        welded + np.asarray(center),
        np.full(len(quads), 4),
        inverse.ravel()[quads].reshape(-1),
        np.concatenate(all_st),
        UsdGeom.Tokens.faceVarying,
        np.concatenate(all_n),
        UsdGeom.Tokens.faceVarying,
    )


def grid_plane(
    corner: tuple[float, float, float],
    u: tuple[float, float, float],
    v: tuple[float, float, float],
    divs: tuple[int, int],
    st_scale: float = 1.0,
) -> MeshData:
    """A flat grid of quads spanning ``corner + [0,1]u + [0,1]v``; normal u x v."""
    nu, nv = divs
    c, uu, vv = (np.asarray(a, dtype=np.float64) for a in (corner, u, v))
    iu, iv = np.meshgrid(np.arange(nu + 1), np.arange(nv + 1), indexing="ij")
    fu, fv = iu / nu, iv / nv
    pts = (c + fu[..., None] * uu + fv[..., None] * vv).reshape(-1, 3)
    grid = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    quads = np.stack([grid[:-1, :-1], grid[1:, :-1], grid[1:, 1:], grid[:-1, 1:]], axis=-1)
    st = np.stack([fu * np.linalg.norm(uu), fv * np.linalg.norm(vv)], axis=-1)
    normal = np.cross(uu, vv)
    normal /= np.linalg.norm(normal)
    return MeshData(
        pts,
        np.full(nu * nv, 4),
        quads.reshape(-1),
        st.reshape(-1, 2) * st_scale,
        UsdGeom.Tokens.vertex,
        np.tile(normal, (len(pts), 1)),
        UsdGeom.Tokens.vertex,
    )


def smooth_normals(points: np.ndarray, counts: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals from Newell face normals."""
    normals = np.zeros_like(points)
    for n in np.unique(counts):
        # Group faces by vertex count to stay vectorised.
        mask = counts == n
        starts = np.cumsum(np.concatenate([[0], counts[:-1]]))[mask]
        face_idx = indices[starts[:, None] + np.arange(n)]  # (Fn, n)
        p = points[face_idx]
        q = np.roll(p, -1, axis=1)
        fn = np.cross(p, q).sum(axis=1) / 2.0  # Newell normal, |fn| = area
        for k in range(n):
            np.add.at(normals, face_idx[:, k], fn)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return normals / np.maximum(length, 1e-12)


def revolve_grid(
    ring_points: np.ndarray,
    ring_v: np.ndarray,
    segments: int,
    start_pole: np.ndarray | None,
    end_pole: np.ndarray | None,
) -> MeshData:
    """Connect ``R`` rings of ``segments`` points each into quads (seam welded).

    ``ring_points`` is (R, segments, 3); rings run along the profile, points
    along the sweep.  Optional poles close the first/last ring with triangle
    fans.  st is faceVarying: u = k/segments (1.0 on the seam face), v given
    per ring (poles take v = 0 and 1).
    """
    rings = ring_points.shape[0]
    pts = [ring_points.reshape(-1, 3)]
    ring_idx = np.arange(rings * segments).reshape(rings, segments)
    k0 = np.arange(segments)
    k1 = (k0 + 1) % segments
    u0, u1 = k0 / segments, (k0 + 1) / segments
    counts, idx, st = [], [], []
    next_index = rings * segments
    if start_pole is not None:
        pts.append(start_pole[None])
        pole = next_index
        next_index += 1
        for k in range(segments):
            idx.append([pole, ring_idx[0, k1[k]], ring_idx[0, k]])
            um = (u0[k] + u1[k]) / 2
            st.append([[um, 0.0], [u1[k], ring_v[0]], [u0[k], ring_v[0]]])
            counts.append(3)
    for i in range(rings - 1):
        for k in range(segments):
            idx.append(
                [ring_idx[i, k], ring_idx[i, k1[k]], ring_idx[i + 1, k1[k]], ring_idx[i + 1, k]]
            )
            st.append(
                [
                    [u0[k], ring_v[i]],
                    [u1[k], ring_v[i]],
                    [u1[k], ring_v[i + 1]],
                    [u0[k], ring_v[i + 1]],
                ]
            )
            counts.append(4)
    if end_pole is not None:
        pts.append(end_pole[None])
        pole = next_index
        last = rings - 1
        for k in range(segments):
            idx.append([ring_idx[last, k], ring_idx[last, k1[k]], pole])
            um = (u0[k] + u1[k]) / 2
            st.append([[u0[k], ring_v[last]], [u1[k], ring_v[last]], [um, 1.0]])
            counts.append(3)
    points = np.concatenate(pts)
    counts_a = np.asarray(counts)
    indices = np.asarray([i for face in idx for i in face])
    st_a = np.asarray([c for face in st for c in face], dtype=np.float64)
    return MeshData(points, counts_a, indices, st_a, UsdGeom.Tokens.faceVarying)


def lathe(profile: list[tuple[float, float]], segments: int, with_normals: bool = True) -> MeshData:
    """Revolve an (r, y) profile around +Y.  Profile ends with r == 0 become poles."""
    prof = np.asarray(profile, dtype=np.float64)
    start_pole = end_pole = None
    if prof[0, 0] == 0.0:
        start_pole = np.array([0.0, prof[0, 1], 0.0])
        prof_rings = prof[1:]
    else:
        prof_rings = prof
    if prof_rings[-1, 0] == 0.0:
        end_pole = np.array([0.0, prof_rings[-1, 1], 0.0])
        prof_rings = prof_rings[:-1]
    # v runs along the profile's arc length.
    seglen = np.linalg.norm(np.diff(prof, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seglen)]) / seglen.sum()
    ring_v = arc[1 : 1 + len(prof_rings)] if start_pole is not None else arc[: len(prof_rings)]
    theta = 2.0 * math.pi * np.arange(segments) / segments
    r, y = prof_rings[:, 0:1], prof_rings[:, 1:2]
    rings = np.stack(
        [r * np.cos(theta), np.broadcast_to(y, (len(r), segments)), -r * np.sin(theta)], axis=-1
    )
    mesh = revolve_grid(rings, ring_v, segments, start_pole, end_pole)
    if with_normals:
        mesh.normals = smooth_normals(mesh.points, mesh.counts, mesh.indices)
        mesh.normals_interp = UsdGeom.Tokens.vertex
    return mesh


def torus(major: float, minor: float, nu: int, nv: int) -> MeshData:
    """A torus around +Y: ``nu`` sweep segments by ``nv`` tube segments."""
    v = 2.0 * math.pi * np.arange(nv) / nv
    u = 2.0 * math.pi * np.arange(nu) / nu
    # Rings run around the tube (index j), points along the sweep (index k).
    rr = major + minor * np.cos(v)[:, None]
    rings = np.stack(
        [
            rr * np.cos(u)[None, :],
            np.broadcast_to(minor * np.sin(v)[:, None], (nv, nu)),
            -rr * np.sin(u)[None, :],
        ],
        axis=-1,
    )
    # Close the tube: repeat ring 0 at the end by wrapping indices.
    ring_v = np.arange(nv + 1) / nv
    mesh = revolve_grid(np.concatenate([rings, rings[:1]]), ring_v, nu, None, None)
    # Weld the duplicated closing ring onto ring 0.
    n_ring = nv * nu
    mesh.indices = np.where(mesh.indices >= n_ring, mesh.indices - n_ring, mesh.indices)
    mesh.points = mesh.points[:n_ring]
    mesh.normals = smooth_normals(mesh.points, mesh.counts, mesh.indices)
    mesh.normals_interp = UsdGeom.Tokens.vertex
    return mesh


def signed_volume(mesh: MeshData) -> float:
    """Signed volume via fan triangulation; positive for outward-facing closed meshes."""
    total = 0.0
    start = 0
    for n in mesh.counts:
        f = mesh.indices[start : start + n]
        p0 = mesh.points[f[0]]
        for k in range(1, n - 1):
            total += float(np.dot(p0, np.cross(mesh.points[f[k]], mesh.points[f[k + 1]])))
        start += n
    return total / 6.0


def assert_outward(mesh: MeshData, name: str) -> MeshData:
    """Guard against winding mistakes in the generators: closed meshes must face outwards."""
    if signed_volume(mesh) <= 0.0:
        raise AssertionError(f"{name}: faces point inwards")
    return mesh


# --------------------------------------------------------------------------
# Procedural textures
# --------------------------------------------------------------------------


def periodic_noise(rng: np.random.Generator, size: int, cells: int) -> np.ndarray:
    """Tileable value noise in [0, 1], smoothstep-interpolated on a cells x cells lattice."""
    lattice = rng.random((cells, cells))
    coord = (np.arange(size) + 0.5) * cells / size
    i0 = np.floor(coord).astype(int) % cells
    i1 = (i0 + 1) % cells
    t = coord - np.floor(coord)
    t = t * t * (3.0 - 2.0 * t)
    rows = lattice[i0] * (1 - t)[:, None] + lattice[i1] * t[:, None]
    return rows[:, i0] * (1 - t)[None, :] + rows[:, i1] * t[None, :]


def fbm(rng: np.random.Generator, size: int, base_cells: int, octaves: int) -> np.ndarray:
    """Fractal sum of periodic value noise, normalised to [0, 1]."""
    acc = np.zeros((size, size))
    amp, total = 1.0, 0.0
    for o in range(octaves):
        cells = min(base_cells * 2**o, size)
        acc += amp * periodic_noise(rng, size, cells)
        total += amp
        amp *= 0.5
    return acc / total


def height_to_normal(height: np.ndarray, strength: float) -> np.ndarray:
    """Tangent-space (OpenGL, +Y = +v = up in the image) normal map in [0, 1]."""
    # Image row 0 is the top of the texture (v = 1), so +v is -row.
    dh_du = (np.roll(height, -1, axis=1) - np.roll(height, 1, axis=1)) / 2.0
    dh_dv = -(np.roll(height, -1, axis=0) - np.roll(height, 1, axis=0)) / 2.0
    n = np.stack([-dh_du * strength, -dh_dv * strength, np.ones_like(height)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return n * 0.5 + 0.5


def wood_planks(rng: np.random.Generator, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Floor planks: four planks per tile running along u.  Returns (rgb, height)."""
    planks = 4
    rows = np.arange(size)
    cols = np.arange(size)
    plank_of_row = rows * planks // size
    plank_h = size // planks
    within = (rows % plank_h) / plank_h
    grain_noise = fbm(rng, size, 4, 5)
    tints = 0.85 + 0.3 * rng.random(planks)
    shifts = rng.random(planks)
    joints = rng.integers(size // 8, size - size // 8, planks)
    rings = np.sin(
        2 * math.pi * (within[:, None] * 3.0 + shifts[plank_of_row][:, None] + 2.5 * grain_noise)
    )
    grain = 0.5 + 0.5 * rings
    light = np.array([0.62, 0.42, 0.24])
    dark = np.array([0.36, 0.21, 0.11])
    rgb = dark + (light - dark) * grain[..., None]
    rgb *= tints[plank_of_row][:, None, None]
    rgb *= (0.92 + 0.16 * fbm(rng, size, 16, 3))[..., None]
    # Grooves between planks (rows) and at one staggered end joint per plank.
    edge = np.minimum(within, 1.0 - within) * plank_h
    groove = np.clip(edge / 2.0, 0.0, 1.0)[:, None] * np.ones(size)[None, :]
    joint_dist = np.abs(cols[None, :] - joints[plank_of_row][:, None])
    groove = np.minimum(groove, np.clip(joint_dist / 2.0, 0.0, 1.0))
    rgb *= (0.35 + 0.65 * groove)[..., None]
    height = groove * 0.8 + 0.2 * grain
    return np.clip(rgb, 0.0, 1.0), height


def bricks(rng: np.random.Generator, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Running-bond brick wall: 8 courses of 4 bricks per tile.  Returns (rgb, height)."""
    courses, per_course = 8, 4
    bh = size // courses
    bw = size // per_course
    rows = np.arange(size)[:, None]
    cols = np.arange(size)[None, :]
    course = rows // bh
    shifted = (cols + (course % 2) * (bw // 2)) % size
    brick_id = course * per_course + shifted // bw
    dy = np.minimum(rows % bh, bh - 1 - rows % bh)
    dx = np.minimum(shifted % bw, bw - 1 - shifted % bw)
    mortar_w = 3.0
    inside = np.clip((np.minimum(dx, dy) - mortar_w + 1.5) / 2.0, 0.0, 1.0)
    tint = 0.8 + 0.35 * rng.random(courses * per_course)
    hue = rng.random(courses * per_course)
    brick_a = np.array([0.55, 0.24, 0.16])
    brick_b = np.array([0.62, 0.36, 0.24])
    base = brick_a + (brick_b - brick_a) * hue[brick_id][..., None]
    speck = fbm(rng, size, 32, 3)
    brick_rgb = base * tint[brick_id][..., None] * (0.85 + 0.3 * speck)[..., None]
    mortar_rgb = np.array([0.72, 0.7, 0.66]) * (0.9 + 0.2 * speck)[..., None]
    rgb = mortar_rgb + (brick_rgb - mortar_rgb) * inside[..., None]
    height = inside * (0.85 + 0.15 * speck)
    return np.clip(rgb, 0.0, 1.0), height


def ceramic_bands(rng: np.random.Generator, size: int) -> np.ndarray:
    """Four glazed colour bands stacked along v (band 0 at v in [0, 0.25))."""
    band_colors = np.array(
        [
            [0.10, 0.45, 0.50],  # teal    v in [0.00, 0.25)
            [0.86, 0.80, 0.64],  # cream   v in [0.25, 0.50)
            [0.12, 0.20, 0.55],  # cobalt  v in [0.50, 0.75)
            [0.78, 0.52, 0.14],  # ochre   v in [0.75, 1.00)
        ]
    )
    v = 1.0 - (np.arange(size) + 0.5) / size  # image row 0 is v = 1
    band = np.minimum((v * 4).astype(int), 3)
    glaze = fbm(rng, size, 8, 4)
    rgb = band_colors[band][:, None, :] * (0.85 + 0.3 * glaze)[..., None]
    # Thin darker pinstripes at the band borders.
    frac = (v * 4) % 1.0
    stripe = np.clip(np.minimum(frac, 1 - frac) * size / 4 / 2.0, 0.0, 1.0)
    rgb *= (0.6 + 0.4 * stripe)[:, None, None]
    return np.clip(rgb, 0.0, 1.0)


def sky_latlong(width: int, height: int) -> np.ndarray:
    """Linear-light lat-long sky: blue zenith, pale horizon, grey-brown ground."""
    elev = (0.5 - (np.arange(height) + 0.5) / height) * math.pi  # +pi/2 at row 0
    s = np.sin(elev)[:, None]
    zenith = np.array([0.25, 0.42, 0.85])
    horizon = np.array([0.9, 0.92, 0.95])
    ground = np.array([0.22, 0.19, 0.16])
    up = np.clip(s, 0.0, 1.0)[..., None]
    sky = horizon + (zenith - horizon) * np.sqrt(up)
    below = ground + (horizon - ground) * np.exp(8.0 * s)[..., None]
    rgb = np.where(s[..., None] >= 0.0, sky, below)
    return np.broadcast_to(rgb, (height, width, 3)).astype(np.float32)


def write_png(path: Path, rgb: np.ndarray) -> None:
    """Write an 8-bit RGB PNG (rgb in [0, 1], row 0 = top)."""
    data = np.clip(np.round(rgb * 255.0), 0, 255).astype(np.uint8)
    h, w, c = data.shape
    out = oiio.ImageOutput.create(str(path))
    if out is None:
        raise RuntimeError(oiio.geterror())
    out.open(str(path), oiio.ImageSpec(w, h, c, "uint8"))
    out.write_image(np.ascontiguousarray(data))
    out.close()


def write_exr(path: Path, rgb: np.ndarray) -> None:
    """Write a half-float RGB EXR with a fixed DateTime (for reproducible bytes)."""
    h, w, c = rgb.shape
    spec = oiio.ImageSpec(w, h, c, "half")
    spec.attribute("compression", "zip")
    spec.attribute("DateTime", "2004:02:02 00:00:00")
    out = oiio.ImageOutput.create(str(path))
    if out is None:
        raise RuntimeError(oiio.geterror())
    out.open(str(path), spec)
    out.write_image(np.ascontiguousarray(rgb, dtype=np.float32))
    out.close()


def build_textures(out_dir: Path) -> dict[str, str]:
    """Generate all textures; return {name: relative asset path}."""
    tex_dir = out_dir / TEX_DIR
    tex_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(SEED)
    files: dict[str, str] = {}

    wood_rgb, wood_h = wood_planks(rng, 512)
    write_png(tex_dir / "wood_diffuse.png", wood_rgb)
    write_png(tex_dir / "wood_normal.png", height_to_normal(wood_h, 6.0))
    brick_rgb, brick_h = bricks(rng, 512)
    write_png(tex_dir / "brick_diffuse.png", brick_rgb)
    write_png(tex_dir / "brick_normal.png", height_to_normal(brick_h, 4.0))
    write_png(tex_dir / "ceramic_diffuse.png", ceramic_bands(rng, 256))
    write_exr(tex_dir / "dome_sky.exr", sky_latlong(64, 32))
    for name in (
        "wood_diffuse.png",
        "wood_normal.png",
        "brick_diffuse.png",
        "brick_normal.png",
        "ceramic_diffuse.png",
        "dome_sky.exr",
    ):
        files[name.rsplit(".", 1)[0]] = f"./{TEX_DIR}/{name}"
    return files


# --------------------------------------------------------------------------
# USD authoring helpers
# --------------------------------------------------------------------------


class PolyStats:
    """Running polygon statistics, counting instanced geometry once per instance."""

    def __init__(self) -> None:
        self.rows: list[tuple[str, int, int, int, int]] = []

    def add(self, path: str, mesh: MeshData, instances: int = 1) -> None:
        quads = int(np.count_nonzero(mesh.counts == 4))
        tris = int(np.count_nonzero(mesh.counts == 3))
        self.rows.append((path, len(mesh.counts), quads, tris, instances))

    def totals(self) -> tuple[int, int, int]:
        faces = sum(r[1] * r[4] for r in self.rows)
        quads = sum(r[2] * r[4] for r in self.rows)
        tris = sum(r[3] * r[4] for r in self.rows)
        return faces, quads, tris

    def authored_faces(self) -> int:
        return sum(r[1] for r in self.rows)


def vec3f_array(a: np.ndarray) -> Vt.Vec3fArray:
    return Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(np.round(a, ROUND) + 0.0, dtype=np.float32))


def vec2f_array(a: np.ndarray) -> Vt.Vec2fArray:
    return Vt.Vec2fArray.FromNumpy(np.ascontiguousarray(np.round(a, ROUND) + 0.0, dtype=np.float32))


def int_array(a: np.ndarray) -> Vt.IntArray:
    return Vt.IntArray.FromNumpy(np.ascontiguousarray(a, dtype=np.int32))


def define_mesh(
    stage: Usd.Stage,
    path: str,
    mesh: MeshData,
    color: tuple[float, float, float],
    material: UsdShade.Material | None = None,
    subdivision: str = UsdGeom.Tokens.none,
) -> UsdGeom.Mesh:
    """Author a UsdGeom.Mesh with points, topology, normals, st, displayColor and binding."""
    geo = UsdGeom.Mesh.Define(stage, path)
    points = np.round(mesh.points, ROUND)
    geo.CreatePointsAttr(vec3f_array(points))
    geo.CreateFaceVertexCountsAttr(int_array(mesh.counts))
    geo.CreateFaceVertexIndicesAttr(int_array(mesh.indices))
    geo.CreateSubdivisionSchemeAttr(subdivision)
    lo, hi = points.min(axis=0), points.max(axis=0)
    geo.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*lo.tolist()), Gf.Vec3f(*hi.tolist())]))
    if mesh.normals is not None and subdivision == UsdGeom.Tokens.none:
        geo.CreateNormalsAttr(vec3f_array(mesh.normals))
        geo.SetNormalsInterpolation(mesh.normals_interp)
    pv_api = UsdGeom.PrimvarsAPI(geo)
    st = pv_api.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, mesh.st_interp)
    st.Set(vec2f_array(mesh.st))
    geo.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(
        Vt.Vec3fArray([Gf.Vec3f(*color)])
    )
    if material is not None:
        UsdShade.MaterialBindingAPI.Apply(geo.GetPrim()).Bind(material)
    return geo


def look_at_euler(eye: np.ndarray, target: np.ndarray) -> tuple[float, float, float]:
    """rotateXYZ angles (degrees) turning local -Z towards ``target`` with no roll."""
    d = np.asarray(target, dtype=np.float64) - np.asarray(eye, dtype=np.float64)
    d /= np.linalg.norm(d)
    pitch = math.degrees(math.asin(float(np.clip(d[1], -1.0, 1.0))))
    yaw = math.degrees(math.atan2(-d[0], -d[2]))
    return (round(pitch, 4), round(yaw, 4), 0.0)


def set_xform(
    prim: Usd.Prim,
    translate: tuple[float, float, float] | None = None,
    rotate_xyz: tuple[float, float, float] | None = None,
    scale: tuple[float, float, float] | None = None,
) -> None:
    """Author static translate / rotateXYZ / scale ops (in that order)."""
    xf = UsdGeom.Xformable(prim)
    if translate is not None:
        xf.AddTranslateOp().Set(Gf.Vec3d(*translate))
    if rotate_xyz is not None:
        xf.AddRotateXYZOp().Set(Gf.Vec3f(*rotate_xyz))
    if scale is not None:
        xf.AddScaleOp().Set(Gf.Vec3f(*scale))


def frames() -> range:
    return range(START_FRAME, END_FRAME + 1)


def smoothstep(t: float) -> float:
    return t * t * (3.0 - 2.0 * t)


# --------------------------------------------------------------------------
# Materials
# --------------------------------------------------------------------------


def _texture(
    stage: Usd.Stage,
    mat_path: str,
    name: str,
    file: str,
    st_reader: UsdShade.Shader,
    color_space: str,
    normal_map: bool = False,
) -> UsdShade.Shader:
    tex = UsdShade.Shader.Define(stage, f"{mat_path}/{name}")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(file))
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
        st_reader.ConnectableAPI(), "result"
    )
    tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("repeat")
    tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("repeat")
    tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set(color_space)
    if normal_map:
        tex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(2, 2, 2, 1))
        tex.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(-1, -1, -1, 0))
        tex.CreateInput("fallback", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(0.5, 0.5, 1, 1))
    tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    return tex


def define_material(
    stage: Usd.Stage,
    path: str,
    params: dict[str, tuple[Sdf.ValueTypeName, object]],
    diffuse_tex: str | None = None,
    normal_tex: str | None = None,
) -> UsdShade.Material:
    """A UsdPreviewSurface material with optional diffuse and normal textures."""
    mat = UsdShade.Material.Define(stage, path)
    surf = UsdShade.Shader.Define(stage, f"{path}/PreviewSurface")
    surf.CreateIdAttr("UsdPreviewSurface")
    for name, (type_name, value) in params.items():
        surf.CreateInput(name, type_name).Set(value)
    if diffuse_tex or normal_tex:
        reader = UsdShade.Shader.Define(stage, f"{path}/stReader")
        reader.CreateIdAttr("UsdPrimvarReader_float2")
        reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
        reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
        if diffuse_tex:
            tex = _texture(stage, path, "DiffuseTexture", diffuse_tex, reader, "sRGB")
            surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
                tex.ConnectableAPI(), "rgb"
            )
        if normal_tex:
            tex = _texture(stage, path, "NormalTexture", normal_tex, reader, "raw", True)
            surf.CreateInput("normal", Sdf.ValueTypeNames.Normal3f).ConnectToSource(
                tex.ConnectableAPI(), "rgb"
            )
    surf.CreateOutput("surface", Sdf.ValueTypeNames.Token)
    mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
    return mat


def build_materials(stage: Usd.Stage, tex: dict[str, str]) -> dict[str, UsdShade.Material]:
    """The four shot materials: Wood, Brick, Ceramic (specular workflow), Metal."""
    F, C, I = Sdf.ValueTypeNames.Float, Sdf.ValueTypeNames.Color3f, Sdf.ValueTypeNames.Int
    UsdGeom.Scope.Define(stage, "/World/Looks")
    return {
        "Wood": define_material(
            stage,
            "/World/Looks/Wood",
            {"roughness": (F, 0.45), "metallic": (F, 0.0), "ior": (F, 1.5)},
            tex["wood_diffuse"],
            tex["wood_normal"],
        ),
        "Brick": define_material(
            stage,
            "/World/Looks/Brick",
            {"roughness": (F, 0.9), "metallic": (F, 0.0)},
            tex["brick_diffuse"],
            tex["brick_normal"],
        ),
        "Ceramic": define_material(
            stage,
            "/World/Looks/Ceramic",
            {
                "useSpecularWorkflow": (I, 1),
                "specularColor": (C, Gf.Vec3f(0.25, 0.25, 0.25)),
                "roughness": (F, 0.12),
                "clearcoat": (F, 0.5),
                "clearcoatRoughness": (F, 0.05),
            },
            tex["ceramic_diffuse"],
        ),
        "Metal": define_material(
            stage,
            "/World/Looks/Metal",
            {
                "diffuseColor": (C, Gf.Vec3f(0.95, 0.64, 0.54)),
                "metallic": (F, 1.0),
                "roughness": (F, 0.28),
            },
        ),
    }


# --------------------------------------------------------------------------
# Scene content
# --------------------------------------------------------------------------

WOOD_COLOR = (0.5, 0.32, 0.18)
BRICK_COLOR = (0.58, 0.32, 0.22)
METAL_COLOR = (0.95, 0.64, 0.54)


def build_room(stage: Usd.Stage, mats: dict[str, UsdShade.Material], stats: PolyStats) -> None:
    """Floor (x in [-4, 4], z in [-3, 3]) and three 3 m brick walls; open front and top."""
    UsdGeom.Xform.Define(stage, "/World/Room")
    parts = {
        # Floor: normal +Y.  Texture tile = 0.5 m (four 12.5 cm planks).
        "Floor": (grid_plane((-4, 0, 3), (8, 0, 0), (0, 0, -6), (56, 42), 2.0), "Wood", WOOD_COLOR),
        # Back wall at z = -3, normal +Z.  Brick tile = 1 m.
        "BackWall": (grid_plane((-4, 0, -3), (8, 0, 0), (0, 3, 0), (40, 15)), "Brick", BRICK_COLOR),
        # Left wall at x = -4, normal +X.
        "LeftWall": (grid_plane((-4, 0, 3), (0, 0, -6), (0, 3, 0), (30, 15)), "Brick", BRICK_COLOR),
        # Right wall at x = +4, normal -X.
        "RightWall": (grid_plane((4, 0, -3), (0, 0, 6), (0, 3, 0), (30, 15)), "Brick", BRICK_COLOR),
    }
    for name, (mesh, mat, color) in parts.items():
        path = f"/World/Room/{name}"
        define_mesh(stage, path, mesh, color, mats[mat])
        stats.add(path, mesh)


TABLE_CENTER = (0.0, 0.0, -0.3)
TABLE_TOP_Y = 0.765  # top surface height


def table_leg_profile() -> list[tuple[float, float]]:
    """A turned table leg, 0.74 m tall, from floor to the underside of the top."""
    return [
        (0.0, 0.0), (0.022, 0.0), (0.026, 0.01), (0.024, 0.04), (0.02, 0.12),
        (0.018, 0.25), (0.022, 0.34), (0.03, 0.37), (0.022, 0.40), (0.02, 0.5),
        (0.024, 0.6), (0.032, 0.63), (0.032, 0.7), (0.03, 0.74), (0.0, 0.74),
    ]  # fmt: skip


def build_table(stage: Usd.Stage, mats: dict[str, UsdShade.Material], stats: PolyStats) -> None:
    """Table: 1.6 x 0.9 m top on four lathe-turned legs."""
    root = UsdGeom.Xform.Define(stage, "/World/Furniture/Table")
    set_xform(root.GetPrim(), translate=TABLE_CENTER)
    top = box((1.6, 0.025, 0.9), (24, 2, 14), (0, TABLE_TOP_Y - 0.0125, 0), st_scale=2.0)
    define_mesh(stage, "/World/Furniture/Table/Top", top, WOOD_COLOR, mats["Wood"])
    stats.add("/World/Furniture/Table/Top", top)
    leg = assert_outward(lathe(table_leg_profile(), 16), "table leg")
    for i, (x, z) in enumerate([(-0.7, -0.37), (0.7, -0.37), (0.7, 0.37), (-0.7, 0.37)]):
        path = f"/World/Furniture/Table/Leg_{i}"
        define_mesh(stage, path, leg, WOOD_COLOR, mats["Wood"])
        set_xform(stage.GetPrimAtPath(path), translate=(x, 0.0, z))
        stats.add(path, leg)


def chair_parts() -> dict[str, MeshData]:
    """Chair prototype pieces (sitter faces -Z, back rest at +Z, seat top at 0.47 m)."""
    legs = merge(
        [
            box((0.04, 0.43, 0.04), (2, 8, 2), (x, 0.215, z), st_scale=2.0)
            for x in (-0.19, 0.19)
            for z in (-0.19, 0.19)
        ]
    )
    seat = box((0.46, 0.04, 0.46), (10, 1, 10), (0, 0.45, 0), st_scale=2.0)
    posts = merge(
        [box((0.04, 0.5, 0.04), (2, 10, 2), (x, 0.72, 0.19), st_scale=2.0) for x in (-0.19, 0.19)]
    )
    rest = box((0.42, 0.18, 0.025), (10, 4, 1), (0, 0.85, 0.19), st_scale=2.0)
    return {"Legs": legs, "Seat": seat, "Back": merge([posts, rest])}


CHAIRS = [
    # (translate, rotateY degrees): rotateY turns the sitter's -Z facing.
    ((-1.15, 0.0, -0.3), -90.0),  # left of the table, facing +X
    ((1.15, 0.0, -0.3), 90.0),  # right, facing -X
    ((0.0, 0.0, -1.15), 180.0),  # behind the table, facing +Z
    ((0.85, 0.0, 0.75), -25.0),  # pulled out in front, turned slightly
]


def build_chairs(stage: Usd.Stage, mats: dict[str, UsdShade.Material], stats: PolyStats) -> None:
    """A chair prototype (class prim) and four instanceable references to it."""
    proto_root = "/Prototypes/Chair"
    stage.CreateClassPrim("/Prototypes")
    UsdGeom.Xform.Define(stage, proto_root).GetPrim().SetSpecifier(Sdf.SpecifierClass)
    parts = chair_parts()
    for name, mesh in parts.items():
        define_mesh(stage, f"{proto_root}/{name}", mesh, WOOD_COLOR, mats["Wood"])
        stats.add(f"{proto_root}/{name}", mesh, instances=len(CHAIRS))
    for i, (pos, yaw) in enumerate(CHAIRS):
        chair = UsdGeom.Xform.Define(stage, f"/World/Furniture/Chair_{i}").GetPrim()
        chair.GetReferences().AddInternalReference(proto_root)
        chair.SetInstanceable(True)
        set_xform(chair, translate=pos, rotate_xyz=(0.0, yaw, 0.0))


SHELF_ORIGIN = (1.2, 0.0, -2.83)  # left end, floor, depth centre
SHELF_WIDTH = 2.4
BOARD_YS = (0.1, 0.6, 1.1, 1.6)  # board centres; boards are 2.5 cm thick
BOOKS = {
    # name: (width x, height y, depth z, colour, ceramic band index)
    "BookA": (0.04, 0.26, 0.18, (0.1, 0.45, 0.5), 0),
    "BookB": (0.03, 0.22, 0.16, (0.86, 0.8, 0.64), 1),
    "BookC": (0.055, 0.3, 0.2, (0.12, 0.2, 0.55), 2),
}


def build_shelf(stage: Usd.Stage, mats: dict[str, UsdShade.Material], stats: PolyStats) -> None:
    """Book shelf against the back wall with a PointInstancer of books on three boards."""
    root = "/World/Furniture/Shelf"
    UsdGeom.Xform.Define(stage, root)
    set_xform(stage.GetPrimAtPath(root), translate=SHELF_ORIGIN)
    sides = merge(
        [
            box((0.03, 1.8, 0.3), (1, 12, 2), (x, 0.9, 0.0), st_scale=2.0)
            for x in (0.015, SHELF_WIDTH - 0.015)
        ]
    )
    boards = merge(
        [
            box((SHELF_WIDTH - 0.06, 0.025, 0.3), (16, 1, 2), (SHELF_WIDTH / 2, y, 0.0), 2.0)
            for y in BOARD_YS
        ]
    )
    for name, mesh in (("Sides", sides), ("Boards", boards)):
        define_mesh(stage, f"{root}/{name}", mesh, WOOD_COLOR, mats["Wood"])
        stats.add(f"{root}/{name}", mesh)

    inst_path = f"{root}/Books"
    inst = UsdGeom.PointInstancer.Define(stage, inst_path)
    UsdGeom.Scope.Define(stage, f"{inst_path}/Prototypes")
    proto_paths = []
    for name, (w, h, d, color, band) in BOOKS.items():
        book = box((w, h, d), (1, 3, 2), (0.0, h / 2, 0.0), st_scale=1.0)
        # Squeeze st into one colour band of the ceramic texture.
        st = book.st / np.maximum(book.st.max(axis=0), 1e-9)
        book.st = np.stack([st[:, 0], (band + 0.15 + 0.7 * st[:, 1]) / 4.0], axis=-1)
        path = f"{inst_path}/Prototypes/{name}"
        define_mesh(stage, path, book, color, mats["Ceramic"])
        proto_paths.append((path, book))

    rng = np.random.default_rng(SEED + 1)
    proto_idx, positions, orients, scales = [], [], [], []
    widths = [b[0] for b in BOOKS.values()]
    for row, board_y in enumerate(BOARD_YS[:3]):
        x = 0.06 + 0.25 * row
        count = 0
        while count < 34 and x < SHELF_WIDTH - 0.12:
            if rng.random() < 0.08:
                x += 0.05 + 0.1 * rng.random()  # a gap in the row
                continue
            k = int(rng.integers(len(BOOKS)))
            x += widths[k] / 2
            yaw = float(rng.uniform(-5.0, 5.0))
            proto_idx.append(k)
            z = round(float(rng.uniform(-0.02, 0.02)), 4)
            positions.append((round(x, 4), board_y + 0.0125, z))
            half = math.radians(yaw) / 2
            orients.append(Gf.Quath(math.cos(half), 0.0, math.sin(half), 0.0))
            scales.append((1.0, round(float(rng.uniform(0.9, 1.06)), 3), 1.0))
            x += widths[k] / 2 + 0.002
            count += 1
    inst.CreatePrototypesRel().SetTargets([Sdf.Path(p) for p, _ in proto_paths])
    inst.CreateProtoIndicesAttr(Vt.IntArray(proto_idx))
    inst.CreatePositionsAttr(Vt.Vec3fArray([Gf.Vec3f(*p) for p in positions]))
    inst.CreateOrientationsAttr(Vt.QuathArray(orients))
    inst.CreateScalesAttr(Vt.Vec3fArray([Gf.Vec3f(*s) for s in scales]))
    inst.CreateIdsAttr(Vt.Int64Array(list(range(len(proto_idx)))))
    counts = np.bincount(proto_idx, minlength=len(BOOKS))
    for (path, book), n in zip(proto_paths, counts):
        stats.add(path, book, instances=int(n))
    extent = inst.ComputeExtentAtTime(Usd.TimeCode.Default(), Usd.TimeCode.Default())
    inst.CreateExtentAttr(extent)


def vase_profile() -> list[tuple[float, float]]:
    """Outer wall bottom -> lip, then the inner wall back down: a closed solid."""
    ys = np.linspace(0.0, 0.42, 22)
    t = ys / 0.42
    outer_r = 0.06 + 0.07 * np.sin(math.pi * np.clip(t * 1.15, 0, 1)) ** 1.5 + 0.025 * t**4
    outer = [(0.0, 0.0)] + [(round(float(r), 5), round(float(y), 5)) for r, y in zip(outer_r, ys)]
    rim = float(outer_r[-1])
    lip = [(round(rim - 0.004, 5), 0.424), (round(rim - 0.008, 5), 0.42)]
    inner_ys = np.linspace(0.41, 0.03, 12)
    inner_t = inner_ys / 0.42
    inner_r = (
        0.06 + 0.07 * np.sin(math.pi * np.clip(inner_t * 1.15, 0, 1)) ** 1.5 + 0.025 * inner_t**4
    ) - 0.008
    inner = [(round(float(r), 5), round(float(y), 5)) for r, y in zip(inner_r, inner_ys)]
    return outer + lip + inner + [(0.0, 0.03)]


def build_props(stage: Usd.Stage, mats: dict[str, UsdShade.Material], stats: PolyStats) -> None:
    """Vase (Catmull-Clark), spinning torus, metal ball and painted crates."""
    UsdGeom.Xform.Define(stage, "/World/Props")
    # Vase on the table (subdivision surface, no authored normals).
    vase = assert_outward(lathe(vase_profile(), 32, with_normals=False), "vase")
    define_mesh(
        stage, "/World/Props/Vase", vase, (0.86, 0.8, 0.64), mats["Ceramic"],
        subdivision=UsdGeom.Tokens.catmullClark,
    )  # fmt: skip
    set_xform(stage.GetPrimAtPath("/World/Props/Vase"), translate=(0.35, TABLE_TOP_Y, -0.45))
    stats.add("/World/Props/Vase", vase)

    # Torus standing on its rim on the table, spinning about +Y (animated).
    ring = assert_outward(torus(0.14, 0.045, 72, 28), "torus")
    path = "/World/Props/Torus"
    define_mesh(stage, path, ring, METAL_COLOR, mats["Metal"])
    xf = UsdGeom.Xformable(stage.GetPrimAtPath(path))
    xf.AddTranslateOp().Set(Gf.Vec3d(-0.35, TABLE_TOP_Y + 0.14 + 0.045, -0.2))
    spin = xf.AddRotateYOp()
    for f in frames():
        spin.Set(round(15.0 * (f - START_FRAME), 4), Usd.TimeCode(f))
    xf.AddRotateXOp().Set(90.0)
    stats.add(path, ring)

    # Polished ball on the floor.
    n_rings = 24
    phis = np.linspace(-math.pi / 2, math.pi / 2, n_rings + 1)
    profile = [(0.0, -0.28)] + [
        (round(0.28 * math.cos(p), 6), round(0.28 * math.sin(p), 6)) for p in phis[1:-1]
    ] + [(0.0, 0.28)]
    ball = assert_outward(lathe(profile, 48), "ball")
    define_mesh(stage, "/World/Props/Ball", ball, METAL_COLOR, mats["Metal"])
    set_xform(stage.GetPrimAtPath("/World/Props/Ball"), translate=(1.6, 0.28, 0.9))
    stats.add("/World/Props/Ball", ball)

    # Painted crates stacked in the back-left corner.
    crates = [
        ("Crate_0", 0.6, 8, (-3.25, 0.3, -2.35), 0.0, (0.1, 0.45, 0.5)),
        ("Crate_1", 0.5, 8, (-2.55, 0.25, -2.45), 12.0, (0.78, 0.52, 0.14)),
        ("Crate_2", 0.4, 6, (-3.2, 0.8, -2.3), 20.0, (0.12, 0.2, 0.55)),
    ]
    UsdGeom.Xform.Define(stage, "/World/Props/Crates")
    for name, size, div, pos, yaw, color in crates:
        mesh = assert_outward(box((size,) * 3, (div,) * 3, st_scale=1.0 / size), name)
        path = f"/World/Props/Crates/{name}"
        define_mesh(stage, path, mesh, color, mats["Ceramic"])
        set_xform(stage.GetPrimAtPath(path), translate=pos, rotate_xyz=(0.0, yaw, 0.0))
        stats.add(path, mesh)


# --------------------------------------------------------------------------
# Lights, camera, render settings
# --------------------------------------------------------------------------

SPOT_RADIUS = 0.08
SPOTS = [
    # name, position, aim point, cone angle, softness, colour, target illuminance
    ("SpotKey", (0.8, 2.9, 1.6), (0.0, TABLE_TOP_Y, -0.3), 28.0, 0.25, None, 3.0),
    ("SpotShelf", (1.6, 2.8, -0.8), (2.4, 0.8, -2.8), 32.0, 0.4, (1.0, 0.95, 0.85), 2.0),
    ("SpotCrates", (-1.8, 2.9, -0.5), (-3.0, 0.4, -2.3), 30.0, 0.3, (0.85, 0.9, 1.0), 1.6),
    ("SpotSweep", (-0.8, 2.9, 2.2), (-2.2, 0.0, 1.2), 20.0, 0.2, (1.0, 0.85, 0.7), 2.5),
]


def spot_intensity(distance: float, illuminance: float) -> float:
    """Radiance (nits) of a sphere light of SPOT_RADIUS giving ``illuminance`` at ``distance``.

    For a small sphere of radius r and radiance L, E = L * pi * r^2 / d^2.
    """
    return round(illuminance * distance**2 / (math.pi * SPOT_RADIUS**2), 1)


def sweep_state(frame: int) -> tuple[np.ndarray, np.ndarray]:
    """Position and aim point of the animated SpotSweep at ``frame``."""
    s = smoothstep((frame - START_FRAME) / (END_FRAME - START_FRAME))
    pos = np.array([-0.8 + 1.6 * s, 2.9, 2.2])
    aim = np.array([-2.2 + 4.4 * s, 0.0, 1.2])
    return pos, aim


def build_lights(stage: Usd.Stage, tex: dict[str, str]) -> None:
    """Four shaped, shadowed sphere lights (one animated) and a dim textured dome."""
    UsdGeom.Xform.Define(stage, "/World/Lights")
    for name, pos, aim, angle, softness, color, lux in SPOTS:
        light = UsdLux.SphereLight.Define(stage, f"/World/Lights/{name}")
        light.CreateRadiusAttr(SPOT_RADIUS)
        light.CreateTreatAsPointAttr(False)
        distance = float(np.linalg.norm(np.subtract(aim, pos)))
        light.CreateIntensityAttr(spot_intensity(distance, lux))
        light.CreateExposureAttr(0.0)
        if color is None:
            light.CreateEnableColorTemperatureAttr(True)
            light.CreateColorTemperatureAttr(3400.0)
        else:
            light.CreateColorAttr(Gf.Vec3f(*color))
        shaping = UsdLux.ShapingAPI.Apply(light.GetPrim())
        shaping.CreateShapingConeAngleAttr(angle)
        shaping.CreateShapingConeSoftnessAttr(softness)
        shadow = UsdLux.ShadowAPI.Apply(light.GetPrim())
        shadow.CreateShadowEnableAttr(True)
        shadow.CreateShadowColorAttr(Gf.Vec3f(0.0, 0.0, 0.0))
        xf = UsdGeom.Xformable(light)
        t_op, r_op = xf.AddTranslateOp(), xf.AddRotateXYZOp()
        if name == "SpotSweep":
            for f in frames():
                p, a = sweep_state(f)
                t_op.Set(Gf.Vec3d(*p.round(5).tolist()), Usd.TimeCode(f))
                r_op.Set(Gf.Vec3f(*look_at_euler(p, a)), Usd.TimeCode(f))
        else:
            t_op.Set(Gf.Vec3d(*pos))
            r_op.Set(Gf.Vec3f(*look_at_euler(np.array(pos), np.array(aim))))

    dome = UsdLux.DomeLight.Define(stage, "/World/Lights/Dome")
    dome.CreateIntensityAttr(0.3)
    dome.CreateTextureFileAttr(Sdf.AssetPath(tex["dome_sky"]))
    dome.CreateTextureFormatAttr(UsdLux.Tokens.latlong)


CAM_PATH = "/World/main_cam"


def camera_state(frame: int) -> tuple[np.ndarray, np.ndarray]:
    """Eye and look-at point of main_cam: a slow dolly from front-left to front-right."""
    s = smoothstep((frame - START_FRAME) / (END_FRAME - START_FRAME))
    eye = np.array([-1.5, 1.5, 3.4]) + s * np.array([2.8, -0.15, -0.5])
    target = np.array([-0.3, 0.9, -0.6]) + s * np.array([0.7, -0.05, -0.3])
    return eye, target


def build_camera(stage: Usd.Stage) -> None:
    """main_cam: 24 mm lens on a 36 x 27 mm (4:3) back, animated over frames 1..22."""
    cam = UsdGeom.Camera.Define(stage, CAM_PATH)
    cam.CreateProjectionAttr(UsdGeom.Tokens.perspective)
    cam.CreateFocalLengthAttr(24.0)
    cam.CreateHorizontalApertureAttr(36.0)
    cam.CreateVerticalApertureAttr(27.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.05, 100.0))
    cam.CreateFStopAttr(0.0)
    cam.CreateFocusDistanceAttr(5.0)
    xf = UsdGeom.Xformable(cam)
    t_op, r_op = xf.AddTranslateOp(), xf.AddRotateXYZOp()
    for f in frames():
        eye, target = camera_state(f)
        t_op.Set(Gf.Vec3d(*eye.round(5).tolist()), Usd.TimeCode(f))
        r_op.Set(Gf.Vec3f(*look_at_euler(eye, target)), Usd.TimeCode(f))


def build_render_settings(stage: Usd.Stage) -> None:
    UsdGeom.Scope.Define(stage, "/Render")
    settings = UsdRender.Settings.Define(stage, "/Render/Settings")
    settings.CreateResolutionAttr(Gf.Vec2i(*RESOLUTION))
    settings.CreatePixelAspectRatioAttr(1.0)
    settings.CreateCameraRel().SetTargets([Sdf.Path(CAM_PATH)])
    stage.SetMetadata("renderSettingsPrimPath", "/Render/Settings")


# --------------------------------------------------------------------------
# Driver
# --------------------------------------------------------------------------


def build(out_dir: Path) -> PolyStats:
    """Write sample_shot.usda and its textures into ``out_dir``; return polygon stats."""
    out_dir.mkdir(parents=True, exist_ok=True)
    tex = build_textures(out_dir)
    usda = out_dir / "sample_shot.usda"
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetStartTimeCode(START_FRAME)
    stage.SetEndTimeCode(END_FRAME)
    stage.SetTimeCodesPerSecond(FPS)
    stage.SetFramesPerSecond(FPS)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    UsdGeom.Xform.Define(stage, "/World/Furniture")

    stats = PolyStats()
    mats = build_materials(stage, tex)
    build_room(stage, mats, stats)
    build_table(stage, mats, stats)
    build_chairs(stage, mats, stats)
    build_shelf(stage, mats, stats)
    build_props(stage, mats, stats)
    build_lights(stage, tex)
    build_camera(stage)
    build_render_settings(stage)

    faces, quads, tris = stats.totals()
    layer = stage.GetRootLayer()
    layer.documentation = (
        "hdfx sample shot, after Loviscach (WSCG 2004). Generated by "
        "build_sample_shot.py; do not edit by hand."
    )
    layer.customLayerData = {
        "hdfx:polygonCount": faces,
        "hdfx:quadCount": quads,
        "hdfx:triangleCount": tris,
        "hdfx:authoredPolygonCount": stats.authored_faces(),
    }
    usda.write_text(layer.ExportToString())
    return stats


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE, help="output folder (default: here)")
    args = parser.parse_args(argv)
    stats = build(args.out)
    faces, quads, tris = stats.totals()
    for path, n, q, t, inst in stats.rows:
        suffix = f" x {inst} instances" if inst != 1 else ""
        print(f"  {path:48s} {n:6d} faces ({q} quads, {t} tris){suffix}")
    print(
        f"sample_shot: {faces} polygons as rendered ({quads} quads, {tris} triangles, "
        f"{faces - quads - tris} other); {stats.authored_faces()} authored"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
