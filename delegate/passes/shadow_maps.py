"""Shadow-map planning: which shadow-casting lights get a map, at what resolution, where it
lies in the one shared depth atlas, which projection it uses, and the ShadowConstants block
the single-pass effect reads (shaders/shadows.glsl).

``pack_lights`` (lighting.py) turns every light whose ``shadow:enable`` is on into a
``ShadowRequest``; ``plan_shadows`` decides the rest from the scene bounds and the cameras of
the frame range. It must not touch GL (the shadow pass renders the plan) or read USD.

Map kinds
---------
* ``spot``: a perspective map from the light's centre along its -Z (reversed-Z, square),
  covering the cone (sphere lights with a cone up to 89 degrees; rect and disk lights, whose
  emission is a hemisphere, with their cone or at most 75 degrees off -Z: beyond that the
  cosine leaves less than a quarter of the light, and the points outside a map are lit).
* ``omni``: six 90-degree perspective faces laid out 3 x 2 (sphere lights without a cone,
  cylinder lights); face k looks along CUBE_FORWARD[k] (lighting.cube_face_basis).
* ``distant``: an orthographic map along the light. Its footprint is fitted to the receivers
  that matter: the union of the camera frusta of the frame range intersected with the scene
  bounds (an AABB); its depth range reaches from the farthest receiver back to every caster
  in the scene bounds. A fit is kept while the receivers stay inside it and the light does
  not turn; each new fit is counted (``shadow_refits``). Over a long view-depth range:
  2-4 cascades instead (below).

Cascades
--------
A distant light whose receivers are seen over a long view-depth range gets 2-4 cascades:
orthographic maps of view-depth slices of the frame range's cameras, nearest first, sharing
the atlas. One map of side S and R texels gives R p n / S texels per screen pixel at the
receivers' near end n (p n: a pixel's world size there, p = 2 / (P11 H)); when that falls
below CASCADE_TEXELS_PER_PIXEL (0.5) and the receivers' far / near is at least
CASCADE_MIN_RATIO (4), the count is the smallest in 2..4 whose first cascade reaches 0.5
(4 when none does); a previous count is kept while it lies between the fewest that reach
0.5 and the fewest that reach 1.5 times it, so a moving camera does not toggle programs.
Orthographic cameras never cascade automatically (their pixels do not shrink with depth).
``RenderSettings.shadow_cascades`` forces a count (1: the one fitted map above).
* Splits: Zhang et al. 2006's practical scheme, s_i = lambda n (f/n)^(i/N) + (1 - lambda)
  (n + (f - n) i/N) with lambda = 0.75, over [n, f]: the scene bounds' view-depth range
  clipped to the clipping range, the widest over the cameras (inside the bounds n is the
  near clipping plane: set a tight clippingRange).
* Fit: cascade k holds every receiver between s_k minus the band before it and s_k+1 of
  every camera of the range: the slices' corners and their world box cut by the scene
  bounds, projected along the light, intersected. Its square footprint is that rectangle's
  longer side plus 10%, rounded up to a power of 2^(1/4); its centre is snapped to whole
  texels of light space when the resolution is known (CascadeFit.matrices), so a re-fit of
  the same size puts every static caster on the same texels: no swimming. Its depth range
  is the whole scene bounds along the light, the same for every cascade, so linear depths
  (and PCSS penumbrae) agree across cascades. A fit is kept while the light keeps its
  direction, the casters stay inside its bounds, the receivers inside 95% of its footprint
  and the wanted size does not drop two size steps; each new cascade fit is one refit.
* Records: cascade 0 is the light's own record b (its link bit); cascade k >= 1 is record
  48 + 3 b + (k - 1) (``cascade_record``), so the block grows to 72 records only when some
  light cascades; LightConfig.shadow_cascades (bits 2b..2b+1: count - 1) keys the lookup.
  A cascade record's origin holds (the view depth where its slice ends, the blend band
  before it, its PCSS radius cap in uv).
* Lookup (shaders/shadows.glsl shadow_cascaded): the cascade by the point's view depth in
  the frame's camera; within the last CASCADE_BAND (10%) of a slice the result blends
  linearly into the next cascade's. PCF and PCSS run per cascade with that cascade's texel
  size; the PCSS radius cap is 0.08 of the first cascade's side in world units in every
  cascade (0.08 of the map otherwise), so penumbra sizes are continuous across boundaries.
* Scenes with no cascaded light keep exactly the records, block and shader key of one map.

Resolution
----------
Chosen per light from the screen area its receivers cover over the frame range (the
projected box of the cone footprint / scene bounds / fitted region, clipped to the screen,
largest over the cameras): ``RenderSettings.shadow_texels`` map texels (4 by default) per
screen pixel across that area, rounded to the nearest power of two in [256, 2048] (omni:
per face, half of that, [128, 1024]). Without a frame range the current camera decides; a size then shrinks only when the
wanted one falls below a quarter of it (no flicker between two sizes).
``RenderSettings.shadow_resolution`` overrides it (the side of every map or omni face).

Atlas allocation (documented allocator)
---------------------------------------
Every map is one rectangle of the atlas (omni: a 3R x 2R block). Rectangles are packed by a
shelf allocator: sorted by height, then width, descending, placed left to right on shelves as
tall as their first rectangle, in the smallest power-of-two square atlas (1024 .. 4096) that
holds them. When even 4096^2 does not, every map of the largest resolution is halved and the
packing retried (maps never go below 128). At most ``MAX_SHADOWED_LIGHTS`` lights get maps,
chosen by covered screen area (largest first, then scene order); the others light without
shadows, and one warning names them. The dome's own occlusion maps (passes/dome_shadows.py:
records 32.., a fixed ``ShadowRequest.resolution``) share the atlas outside that cap.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from hdfx.index.prims import CameraState

MAX_SHADOWED_LIGHTS = 64
# Records 0-31 = the light-link bits (distant 0-7, sphere 8-23, rect 24-31); 32-47: the dome's
# own occlusion maps (passes/dome_shadows.py, RenderSettings.dome_occlusion "shadowmaps").
MAX_SHADOW_RECORDS = 48
LIGHT_RECORDS = 32
RECORD_FLOATS = 40               # six vec4 + a mat4 (delegate/lights/layout.py SHADOW_RECORD)
ATLAS_MIN, ATLAS_MAX = 1024, 4096
RES_MIN, RES_MAX = 256, 2048
OMNI_RES_MIN, OMNI_RES_MAX = 128, 1024
MAP_MIN = 128
AREA_MAX_CONE = 75.0             # widest half-angle of a rect/disk light's map (degrees)
KIND_CODE = {"spot": 1.0, "omni": 2.0, "distant": 3.0}
PCSS_MAX_UV = 0.08               # widest PCSS search / kernel radius in map uv (shadows.glsl)

# Cascades of distant lights (module docstring "Cascades").
MAX_CASCADES = 4
CASCADE_RECORDS = 48             # cascade k >= 1 of distant record b: 48 + 3 b + (k - 1)
MAX_SHADOW_RECORDS_CASCADED = CASCADE_RECORDS + (MAX_CASCADES - 1) * 8     # 72
# Sphere lights past the 16 with link bits: records 72.. (delegate/lights/layout.py).
EXTRA_LIGHT_RECORDS = MAX_SHADOW_RECORDS_CASCADED
MAX_SHADOW_RECORDS_MANY = EXTRA_LIGHT_RECORDS + 48
CASCADE_LAMBDA = 0.75            # practical split scheme: the logarithmic split's weight
#: RenderSettings.shadow_texels: map texels per screen pixel (across) of the receivers at the
#: automatic resolution. 4 since wave 3: at 2 the sample shot's shelf spot got a 256 map at a
#: 320 px image and lost its thin boards' shadows (README "Accuracy and cost").
DEFAULT_TEXELS = 4.0
CASCADE_TEXELS_PER_PIXEL = 0.5   # wanted map texels per screen pixel at the receivers' near end
CASCADE_MIN_RATIO = 4.0          # receivers' far / near below this: one map
CASCADE_KEEP = 1.5               # hysteresis of the automatic count
CASCADE_BAND = 0.1               # blend band: this fraction of a cascade's depth slice
CASCADE_MARGIN = 0.1             # footprint padding beyond the slice's receivers
CASCADE_SIZE_STEPS = 4           # footprint sides are powers of 2^(1/4)

# Cube faces of the omni atlas: the forward axis of face k; the shader picks the same face
# by the major axis of (point - light), in this order: +X, -X, +Y, -Y, +Z, -Z.
CUBE_FORWARD = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]],
                        float)


@dataclass(frozen=True)
class ShadowRequest:
    """One shadow-casting light as pack_lights sees it."""

    path: str
    record: int                  # its ShadowConstants slot (= its light-link bit)
    kind: str                    # "spot" | "omni" | "distant"
    position: np.ndarray         # centre (world); for distant lights unused
    rotation: np.ndarray         # 3x3 rigid frame of the light (columns x, y, z; emits -z)
    cone: float                  # half-angle of a spot map (degrees)
    soft: tuple[float, float]    # penumbra half-sizes: the emitter's world half-extent along
                                 # its x and y (sphere, disk, rect, cylinder), or tan of the
                                 # angular radius (distant); 0: a point -> hard PCF
    shape: int                   # kernel: 0 disc, 1 rectangle
    color: tuple[float, float, float]
    distance: float              # shadow:distance (<= 0: no limit)
    falloff: float               # shadow:falloff (<= 0: none)
    falloff_gamma: float
    resolution: int | None = None  # a fixed map side (the dome's maps), over any other choice
    weight: float = 0.0            # the dome direction's estimator weight (record origin.w)


@dataclass(frozen=True)
class ShadowView:
    """One map of the plan: the light's view and reversed-Z projection (clip z in [0,1]) and
    its rectangle (x, y, width, height) in atlas texels. An omni light has six ``faces``
    (view, projection) laid out 3 x 2 in its rectangle; ``view``/``projection`` are face 0's."""

    light: str
    slot: int                    # the ShadowConstants record
    view: np.ndarray
    projection: np.ndarray
    resolution: int              # side of the map (of one face for omni)
    faces: tuple = ()
    rect: tuple[int, int, int, int] = (0, 0, 0, 0)
    kind: str = "spot"
    cascade: int = 0             # a cascaded distant light's maps: 0 .. count - 1 (slot differs)


@dataclass
class ShadowPlan:
    views: list[ShadowView]
    block: bytes                          # ShadowConstants (MAX_SHADOW_RECORDS records)
    atlas_size: int                       # side of the atlas in texels (0: no maps)
    records: set[int]                     # records that sample a map
    unshadowed: list[str] = field(default_factory=list)
    refits: int = 0                       # distant fits (one per cascade) made by this plan
    info: list[dict] = field(default_factory=list)   # per light, for the stats
    # Per record: the lookup the shader key compiles for it (see RecordMode).
    modes: dict[int, "RecordMode"] = field(default_factory=dict)
    # Distant record -> its cascade count (only lights with 2 or more; LightConfig
    # shadow_cascades).
    cascades: dict[int, int] = field(default_factory=dict)


@dataclass(frozen=True)
class RecordMode:
    """How record ``r`` is looked up: its map is an omni 3x2 block / orthographic; PCSS
    (else hard PCF); ShadowAPI distance/falloff applies. LightConfig's SHADOW_*_MASK bits."""

    omni: bool
    ortho: bool
    pcss: bool
    limited: bool


def cube_face_basis(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(right, up, forward) of face k: right = normalize(forward x ref), up = right x forward,
    with ref = +Y, or +Z for the +-Y faces (shared with shaders/shadows.glsl)."""
    f = CUBE_FORWARD[k]
    ref = np.array([0.0, 0.0, 1.0]) if k in (2, 3) else np.array([0.0, 1.0, 0.0])
    r = np.cross(f, ref)
    r /= np.linalg.norm(r)
    return r, np.cross(r, f), f


def perspective(half_deg: float, near: float, far: float, margin: float = 1.05) -> np.ndarray:
    """A square reversed-Z perspective frustum of the given half-angle (plus a small margin
    for the filter kernels), z = B / d - A with A = n/(f-n), B = n f/(f-n)."""
    half = math.radians(min(max(half_deg, 0.01), 89.0)) * margin
    f = 1.0 / math.tan(half)
    p = np.zeros((4, 4))
    p[0, 0] = p[1, 1] = f
    p[2, 2], p[2, 3] = near / (far - near), near * far / (far - near)
    p[3, 2] = -1.0
    return p


def _corners(box: np.ndarray) -> np.ndarray:
    return np.array([[x, y, z] for x in box[:, 0] for y in box[:, 1] for z in box[:, 2]])


def _near_far(pos: np.ndarray, axis: np.ndarray | None, bounds: np.ndarray | None
              ) -> tuple[float, float]:
    """Depth range of the scene bounds seen from ``pos`` (along ``axis``, or radially). The
    near plane is 1/500 of the far one, or the bounds' nearest depth when that is farther:
    the maps are 24-bit, and reversed-Z depth resolution is ~6e-8 d^2 / near (a light 1e4
    away with near = far / 500 resolved 0.3 units, and its shadows vanished)."""
    far, nearest = 100.0, 0.0
    if bounds is not None:
        c = _corners(bounds) - pos
        depth = c @ axis if axis is not None else np.linalg.norm(c, axis=1)
        far = max(float(depth.max()) * 1.01, 1e-2)
        if axis is not None:        # depth along the axis is linear: least at a corner
            nearest = float(depth.min())
        else:                       # a cube face's depth is at least 1/sqrt(3) of the radius
            gap = np.maximum(np.maximum(bounds[0] - pos, pos - bounds[1]), 0.0)
            nearest = float(np.linalg.norm(gap)) / math.sqrt(3.0)
    return max(far * 2e-3, 0.99 * nearest, 1e-4), far


def _bounds_half_angle(pos: np.ndarray, axis: np.ndarray, bounds: np.ndarray | None
                       ) -> float | None:
    """Half-angle (degrees) about ``axis`` of the cone from ``pos`` holding the scene bounds
    (exact: a convex box lies in a cone when its corners do); None when they reach behind."""
    if bounds is None:
        return None
    c = _corners(bounds) - pos
    d = c @ axis
    if not np.isfinite(c).all() or (d <= 0).any():
        return None
    lateral = np.linalg.norm(c - np.outer(d, axis), axis=1)
    return math.degrees(math.atan(float((lateral / d).max())))


def light_view(pos: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    to_world = np.eye(4)
    to_world[:3, :3], to_world[:3, 3] = rotation, pos
    return np.linalg.inv(to_world)


def omni_faces(pos: np.ndarray, near: float, far: float) -> tuple:
    proj = perspective(45.0, near, far, margin=1.0)        # exactly 90 degrees
    faces = []
    for k in range(6):
        r, u, f = cube_face_basis(k)
        view = np.eye(4)
        view[0, :3], view[1, :3], view[2, :3] = r, u, -f
        view[:3, 3] = -view[:3, :3] @ pos
        faces.append((view, proj))
    return tuple(faces)


# ------------------------------------------------------------------ receiver regions
def frustum_box(cam: CameraState, bounds: np.ndarray | None) -> np.ndarray:
    """World AABB of a camera frustum whose far plane is pulled in to the farthest corner of
    the scene bounds (nothing beyond can receive a visible shadow)."""
    inv = np.linalg.inv(cam.projection @ cam.view)
    ndc = np.array([[x, y, z, 1.0] for z in (-1.0, 1.0) for x in (-1.0, 1.0)
                    for y in (-1.0, 1.0)])
    pts = ndc @ inv.T
    pts = pts[:, :3] / pts[:, 3:4]
    near_pts, far_pts = pts[:4], pts[4:]
    if bounds is not None:
        fwd = -cam.view[2, :3]
        eye = cam.position
        reach = float(((_corners(bounds) - eye) @ fwd).max())
        d_near = (near_pts - eye) @ fwd
        d_far = (far_pts - eye) @ fwd
        t = np.clip((reach - d_near) / np.maximum(d_far - d_near, 1e-12), 0.0, 1.0)[:, None]
        far_pts = near_pts + (far_pts - near_pts) * t
    pts = np.concatenate([near_pts, far_pts])
    return np.stack([pts.min(0), pts.max(0)])


def receiver_region(cameras: list[CameraState], bounds: np.ndarray | None) -> np.ndarray | None:
    """The union of the frusta of ``cameras`` intersected with the scene bounds (an AABB), or
    the scene bounds alone without cameras; None when nothing is there."""
    if bounds is None:
        return None
    if not cameras:
        return bounds.copy()
    boxes = np.stack([frustum_box(c, bounds) for c in cameras])
    box = np.stack([np.maximum(boxes[:, 0].min(0), bounds[0]),
                    np.minimum(boxes[:, 1].max(0), bounds[1])])
    if np.any(box[1] < box[0]):
        return None
    return box


def cone_box(pos: np.ndarray, axis: np.ndarray, half_deg: float,
             bounds: np.ndarray) -> np.ndarray:
    """AABB of a cone (apex ``pos``, unit ``axis``) as deep along its axis as the farthest
    scene corner, intersected with the scene bounds: the receivers a spot can light."""
    reach = max(float(((_corners(bounds) - pos) @ axis).max()), 1e-6)
    t = math.tan(math.radians(min(half_deg, 89.0)))
    centre = pos + axis * reach
    rad = reach * t * np.sqrt(np.maximum(1.0 - axis * axis, 0.0))
    lo = np.minimum(pos, centre - rad)
    hi = np.maximum(pos, centre + rad)
    return np.stack([np.maximum(lo, bounds[0]), np.minimum(hi, bounds[1])])


def screen_pixels(box: np.ndarray, cameras: list[CameraState], width: int, height: int
                  ) -> float:
    """Largest screen area (pixels) the box covers over ``cameras``: the projected corners'
    bounding rectangle clipped to the image; a box reaching behind a camera covers it all."""
    if not cameras or np.any(box[1] < box[0]):
        return float(width * height) if not cameras else 0.0
    corners = np.concatenate([_corners(box), np.ones((8, 1))], axis=1)
    vp = np.stack([c.projection @ c.view for c in cameras])          # (C,4,4)
    clip = np.einsum("cij,kj->cki", vp, corners)                     # (C,8,4)
    best = 0.0
    for c in clip:
        if np.any(c[:, 3] <= 1e-9):
            return float(width * height)
        ndc = c[:, :2] / c[:, 3:4]
        lo = np.clip(ndc.min(0), -1.0, 1.0)
        hi = np.clip(ndc.max(0), -1.0, 1.0)
        best = max(best, float(np.prod(hi - lo)) * 0.25 * width * height)
    return best


#: The least fraction of a spot map's area counted as seen (at most 8x the texels across).
MIN_MAP_FRACTION = 1.0 / 64.0


def spot_map_fraction(req, box: np.ndarray, region: np.ndarray | None,
                      bounds: np.ndarray | None) -> float:
    """The fraction of a spot map's square (the frustum ``plan_shadows`` gives it) that the
    receivers seen by the cameras (``box``, the cone's receivers, cut to ``region``) cover:
    their corners projected into the map, clipped to it; 1 when they reach behind the light,
    at least MIN_MAP_FRACTION."""
    vis = box if region is None else np.stack([np.maximum(box[0], region[0]),
                                               np.minimum(box[1], region[1])])
    if np.any(vis[1] < vis[0]):
        return 1.0
    axis = -req.rotation[:, 2]
    fitted = _bounds_half_angle(req.position, axis, bounds)
    half = req.cone if fitted is None else min(req.cone, fitted)
    f = 1.0 / math.tan(math.radians(min(max(half, 0.01), 89.0)) * 1.05)   # perspective()
    c = (_corners(vis) - req.position) @ req.rotation                     # light space
    depth = -c[:, 2]
    if not np.isfinite(c).all() or (depth <= 1e-9).any():
        return 1.0
    ndc = f * c[:, :2] / depth[:, None]
    lo = np.clip(ndc.min(0), -1.0, 1.0)
    hi = np.clip(ndc.max(0), -1.0, 1.0)
    return float(min(max(np.prod(hi - lo) / 4.0, MIN_MAP_FRACTION), 1.0))


def _pow2(x: float, lo: int, hi: int) -> int:
    """The power of two nearest to x (in log scale), clamped to [lo, hi]."""
    return int(min(max(2 ** round(math.log2(max(x, 1.0))), lo), hi))


# ------------------------------------------------------------------ distant fitting
def light_basis(toward: np.ndarray) -> np.ndarray:
    """World -> light axes (rows x, y, z) of an orthographic map along ``toward`` (the same
    frame fit_distant builds)."""
    z = toward / max(np.linalg.norm(toward), 1e-30)
    up = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z])


@dataclass
class DistantFit:
    """An orthographic fit: the light direction, the receiver box it covers and the
    scene bounds it was made for."""

    toward: np.ndarray
    region: np.ndarray
    bounds: np.ndarray
    view: np.ndarray
    projection: np.ndarray
    radius: float


def fit_distant(toward: np.ndarray, region: np.ndarray, bounds: np.ndarray) -> DistantFit:
    """Orthographic map along ``toward`` (unit, towards the light) whose square footprint
    holds the receiver region and whose depth range reaches from the farthest receiver back
    past every caster of the scene bounds (reversed-Z: near -> 1)."""
    rot = light_basis(toward)                         # world -> light axes (rows)
    z = rot[2]
    rc = _corners(region) @ rot.T
    bc = _corners(bounds) @ rot.T
    lo, hi = rc.min(0), rc.max(0)
    centre_xy = 0.5 * (lo[:2] + hi[:2])
    radius = max(0.5 * float(np.max(hi[:2] - lo[:2])), 1e-3) * 1.02
    top = float(bc[:, 2].max())                       # the caster nearest the light
    bottom = float(rc[:, 2].min())                    # the farthest receiver
    span = max(top - bottom, 1e-3)
    eye_l = np.array([centre_xy[0], centre_xy[1], top + 0.05 * span])
    view = np.eye(4)
    view[:3, :3] = rot
    view[:3, 3] = -eye_l
    near, far = 0.025 * span, 1.1 * span
    p = np.zeros((4, 4))
    p[0, 0] = p[1, 1] = 1.0 / radius
    p[2, 2], p[2, 3] = 1.0 / (far - near), far / (far - near)   # z_view -near -> 1, -far -> 0
    p[3, 3] = 1.0
    return DistantFit(z.copy(), region.copy(), bounds.copy(), view, p, radius)


def fit_still_valid(fit: DistantFit | None, toward: np.ndarray, region: np.ndarray,
                    bounds: np.ndarray) -> bool:
    """A fit is kept while the light keeps its direction, the receivers stay inside the fitted
    region and the casters inside the bounds it was made for (so re-fits are rare)."""
    if fit is None or not np.allclose(fit.toward, toward / np.linalg.norm(toward), atol=1e-9):
        return False
    eps = 1e-6 * max(float(np.abs(bounds).max()), 1.0)
    inside = lambda a, b: bool(np.all(a[0] >= b[0] - eps) and np.all(a[1] <= b[1] + eps))
    # A region shrinking by more than half re-fits too: the map would waste its texels.
    shrunk = np.prod(np.maximum(region[1] - region[0], 1e-9)) < 0.5 * np.prod(
        np.maximum(fit.region[1] - fit.region[0], 1e-9))
    return inside(region, fit.region) and inside(bounds, fit.bounds) and not shrunk


# ------------------------------------------------------------------ distant cascades
@dataclass(frozen=True)
class ReceiverDepths:
    """The view-depth range [near, far] over which the cameras see the scene bounds (the
    widest over the cameras) and ``pixel``: the smallest world size of one pixel at a
    camera's own near end (None without a perspective camera: an orthographic pixel does
    not shrink with depth)."""

    near: float
    far: float
    pixel: float | None


def receiver_depths(cameras: list[CameraState], bounds: np.ndarray, height: int
                    ) -> ReceiverDepths | None:
    near, far, pixel = math.inf, 0.0, math.inf
    corners = _corners(bounds)
    for cam in cameras:
        fwd = -cam.view[2, :3]
        d = (corners - cam.position) @ fwd
        n_c, f_c = max(float(cam.near), float(d.min())), min(float(cam.far), float(d.max()))
        if f_c <= n_c:
            continue
        near, far = min(near, n_c), max(far, f_c)
        if not cam.orthographic:
            # A pixel spans 2 d / (P11 H) world units at view depth d.
            pixel = min(pixel, 2.0 * n_c / (abs(cam.projection[1, 1]) * max(height, 1)))
    if far <= near:
        return None
    return ReceiverDepths(near, far, pixel if math.isfinite(pixel) else None)


def practical_splits(near: float, far: float, count: int,
                     lam: float = 0.75) -> np.ndarray:
    """Zhang et al. 2006 practical split scheme: count + 1 view depths from near to far,
    lam x the logarithmic split + (1 - lam) x the uniform one."""
    i = np.arange(count + 1) / count
    s = lam * near * (far / near) ** i + (1.0 - lam) * (near + (far - near) * i)
    s[0], s[-1] = near, far
    return s


def slice_points(cam: CameraState, a: float, b: float) -> np.ndarray:
    """The 8 corners of ``cam``'s frustum between view depths a and b (world)."""
    inv = np.linalg.inv(cam.projection @ cam.view)
    ndc = np.array([[x, y, z, 1.0] for z in (-1.0, 1.0) for x in (-1.0, 1.0)
                    for y in (-1.0, 1.0)])
    pts = ndc @ inv.T
    pts = pts[:, :3] / pts[:, 3:4]
    p0, p1 = pts[:4], pts[4:]
    fwd = -cam.view[2, :3]
    d0, d1 = (p0 - cam.position) @ fwd, (p1 - cam.position) @ fwd
    dd = np.maximum(d1 - d0, 1e-12)[:, None]
    return np.concatenate([p0 + (p1 - p0) * ((a - d0)[:, None] / dd),
                           p0 + (p1 - p0) * ((b - d0)[:, None] / dd)])


def slice_rect(cameras: list[CameraState], a: float, b: float, rot: np.ndarray,
               bounds: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The light-space xy rectangle (lo, hi) holding every receiver between view depths a
    and b of any camera: the slices' corners and their world box cut by the scene bounds,
    both projected, intersected (each holds the receivers)."""
    pts = np.concatenate([slice_points(c, a, b) for c in cameras])
    box = np.stack([np.maximum(pts.min(0), bounds[0]), np.minimum(pts.max(0), bounds[1])])
    if np.any(box[1] < box[0]):
        return None
    lp = pts @ rot[:2].T
    bp = _corners(box) @ rot[:2].T
    lo, hi = np.maximum(lp.min(0), bp.min(0)), np.minimum(lp.max(0), bp.max(0))
    if np.any(hi < lo):
        return None
    return lo, hi


def cascade_size(lo: np.ndarray, hi: np.ndarray) -> float:
    """Side of a cascade's square footprint: the rectangle's longer side plus
    CASCADE_MARGIN, rounded up to a power of 2^(1/CASCADE_SIZE_STEPS) (so refits keep the
    texel size, and texel snapping then keeps every texel where it was)."""
    ext = max(float(np.max(hi - lo)) * (1.0 + CASCADE_MARGIN), 1e-3)
    return float(2.0 ** (math.ceil(math.log2(ext) * CASCADE_SIZE_STEPS - 1e-9)
                         / CASCADE_SIZE_STEPS))


@dataclass
class CascadeFit:
    """One cascade's orthographic map: a square of side ``size`` around ``centre`` (light
    xy, snapped to the texel grid when the resolution is known) holding the receiver
    rectangle (lo, hi) it was made for; its depth reaches over the whole scene bounds, the
    same for every cascade of the light (so PCSS depths agree across cascades)."""

    toward: np.ndarray
    rot: np.ndarray
    centre: np.ndarray
    size: float
    lo: np.ndarray
    hi: np.ndarray
    bounds: np.ndarray
    top: float
    span: float

    def matrices(self, res: int) -> tuple[np.ndarray, np.ndarray]:
        """(view, reversed-Z orthographic projection) for a map of ``res`` texels: the
        centre snapped to whole texels of light space, so a re-fit of the same size
        rasterises every static caster onto the same texels (no swimming)."""
        t = self.size / max(res, 1)
        c = np.round(self.centre / t) * t
        view = np.eye(4)
        view[:3, :3] = self.rot
        view[:3, 3] = -np.array([c[0], c[1], self.top + 0.05 * self.span])
        near, far = 0.025 * self.span, 1.1 * self.span
        p = np.zeros((4, 4))
        p[0, 0] = p[1, 1] = 2.0 / self.size
        p[2, 2], p[2, 3] = 1.0 / (far - near), far / (far - near)
        p[3, 3] = 1.0
        return view, p


def fit_cascade(toward: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                bounds: np.ndarray) -> CascadeFit:
    rot = light_basis(toward)
    bz = _corners(bounds) @ rot[2]
    top = float(bz.max())
    return CascadeFit(rot[2].copy(), rot, 0.5 * (lo + hi), cascade_size(lo, hi), lo.copy(),
                      hi.copy(), bounds.copy(), top, max(top - float(bz.min()), 1e-3))


def cascade_still_valid(fit: CascadeFit | None, toward: np.ndarray, lo: np.ndarray,
                        hi: np.ndarray, bounds: np.ndarray) -> bool:
    """Kept while the light keeps its direction, the casters stay inside the bounds it was
    made for, the receivers inside 95% of its footprint (the rest is the filter's and the
    snap's room) and the wanted size stays above half its area."""
    if fit is None or not np.allclose(fit.toward, toward / np.linalg.norm(toward), atol=1e-9):
        return False
    eps = 1e-6 * max(float(np.abs(bounds).max()), 1.0)
    if np.any(bounds[0] < fit.bounds[0] - eps) or np.any(bounds[1] > fit.bounds[1] + eps):
        return False
    half = 0.5 * 0.95 * fit.size
    if np.any(lo < fit.centre - half) or np.any(hi > fit.centre + half):
        return False
    return cascade_size(lo, hi) > fit.size * 2.0 ** (-2.0 / CASCADE_SIZE_STEPS) * (1 + 1e-9)


@dataclass
class CascadeSet:
    """A distant light's cascades: ``count`` maps, the view depths ``splits`` (count + 1)
    between them and their fits."""

    count: int
    splits: np.ndarray
    fits: list[CascadeFit]

    def band(self, k: int) -> float:
        """Width (view depth) of the blend band at the far end of cascade k."""
        return CASCADE_BAND * float(self.splits[k + 1] - self.splits[k])

    def depth_range(self, k: int) -> tuple[float, float]:
        """The view depths cascade k must hold: its slice plus the band before it."""
        a = float(self.splits[k]) - (self.band(k - 1) if k > 0 else 0.0)
        return a, float(self.splits[k + 1])


def cascade_record(record: int, k: int) -> int:
    """The ShadowConstants record of cascade k of the distant light with record ``record``
    (k = 0: the light's own record; shaders/shadows.glsl shadow_cascade_record)."""
    return record if k == 0 else CASCADE_RECORDS + (MAX_CASCADES - 1) * record + k - 1


def _cascade_rects(cameras, splits, toward, bounds) -> list | None:
    rot = light_basis(toward)
    out = []
    trial = CascadeSet(len(splits) - 1, splits, [])
    for k in range(trial.count):
        rect = slice_rect(cameras, *trial.depth_range(k), rot, bounds)
        if rect is None:
            return None
        out.append(rect)
    return out


def plan_cascades(req: ShadowRequest, single: DistantFit, cameras: list[CameraState],
                  bounds: np.ndarray, height: int, res: int, forced: int | None,
                  previous: CascadeSet | None) -> tuple[CascadeSet | None, int]:
    """(the light's cascades or None for one map, the cascade fits computed). Automatic
    (``forced`` None): cascades when the receivers' far/near is at least
    CASCADE_MIN_RATIO and the one map gives fewer than CASCADE_TEXELS_PER_PIXEL texels per
    pixel at the near end; then the fewest cascades (2..MAX_CASCADES) whose first one
    reaches that density, keeping the previous count while it lies between that and the
    fewest that reach CASCADE_KEEP times it."""
    if req.record >= LIGHT_RECORDS or forced == 1 or not cameras:
        return None, 0
    depths = receiver_depths(cameras, bounds, height)
    if depths is None:
        return None, 0
    toward = req.rotation[:, 2]
    rects: dict[int, list] = {}

    def density(n: int) -> float:
        if n == 1:
            return depths.pixel * res / (2.0 * single.radius)
        if n not in rects:
            rects[n] = _cascade_rects(cameras, practical_splits(depths.near, depths.far, n,
                                                                CASCADE_LAMBDA), toward, bounds)
        if rects[n] is None:
            return 0.0
        return depths.pixel * res / cascade_size(*rects[n][0])

    if forced is not None:
        count = int(forced)
    else:
        if depths.pixel is None or depths.far < CASCADE_MIN_RATIO * depths.near:
            return None, 0
        target = CASCADE_TEXELS_PER_PIXEL
        n_up = next((n for n in range(1, MAX_CASCADES + 1) if density(n) >= target),
                    MAX_CASCADES)
        n_down = next((n for n in range(n_up, MAX_CASCADES + 1)
                       if density(n) >= CASCADE_KEEP * target), MAX_CASCADES)
        prev = previous.count if previous is not None else 1
        count = prev if n_up <= prev <= n_down else (n_up if prev < n_up else n_down)
    if count < 2:
        return None, 0
    splits = practical_splits(depths.near, depths.far, count, CASCADE_LAMBDA)
    if count not in rects:
        rects[count] = _cascade_rects(cameras, splits, toward, bounds)
    if rects[count] is None:
        return None, 0
    fits, refits = [], 0
    for k, (lo, hi) in enumerate(rects[count]):
        old = previous.fits[k] if previous is not None and previous.count == count else None
        if not cascade_still_valid(old, toward, lo, hi, bounds):
            old = fit_cascade(toward, lo, hi, bounds)
            refits += 1
        fits.append(old)
    return CascadeSet(count, splits, fits), refits


# ------------------------------------------------------------------ atlas
def shelf_pack(sizes: list[tuple[int, int]], side: int) -> list[tuple[int, int]] | None:
    """Place rectangles (w, h) in a side x side square: sorted by height then width,
    descending, left to right on shelves as tall as their first rectangle. Returns the
    lower-left corners in the input order, or None when they do not fit."""
    order = sorted(range(len(sizes)), key=lambda i: (-sizes[i][1], -sizes[i][0], i))
    out: list[tuple[int, int] | None] = [None] * len(sizes)
    x = y = shelf_h = 0
    for i in order:
        w, h = sizes[i]
        if w > side or h > side:
            return None
        if x + w > side:
            y += shelf_h
            x = shelf_h = 0
        if y + h > side:
            return None
        out[i] = (x, y)
        x += w
        shelf_h = max(shelf_h, h)
    return out  # type: ignore[return-value]


def allocate(resolutions: list[int], omni: list[bool]
             ) -> tuple[int, list[int], list[tuple[int, int]]]:
    """(atlas side, final resolutions, corners) for maps of the wanted resolutions: the
    smallest power-of-two atlas that holds them, halving the largest maps when 4096^2 does
    not (the documented allocator of the module docstring)."""
    res = list(resolutions)
    if not res:
        return 0, [], []
    while True:
        sizes = [(3 * r, 2 * r) if o else (r, r) for r, o in zip(res, omni)]
        area = sum(w * h for w, h in sizes)
        side = int(min(max(2 ** math.ceil(math.log2(math.sqrt(area))), ATLAS_MIN), ATLAS_MAX))
        while side <= ATLAS_MAX:
            corners = shelf_pack(sizes, side)
            if corners is not None:
                return side, res, corners
            side *= 2
        top = max(res)
        if top <= MAP_MIN:
            raise ValueError("shadow maps do not fit the atlas even at the minimum size")
        res = [r // 2 if r == top else r for r in res]


# ------------------------------------------------------------------ the plan
def _record(req: ShadowRequest, kind: str, matrix: np.ndarray, depth: tuple, res: int,
            rect_uv: tuple, pcss: bool) -> tuple[np.ndarray, RecordMode]:
    r = np.zeros(RECORD_FLOATS, np.float32)
    r[0:3], r[3] = req.color, KIND_CODE[kind]
    r[4:8] = rect_uv
    r[8:12] = (*depth, float(res))
    soft = req.soft if pcss else (0.0, 0.0)
    hard = not (soft[0] > 0.0 or soft[1] > 0.0)
    r[12:16] = (soft[0], soft[1], float(req.shape), 0.0 if hard else 1.0)
    dist = float(req.distance)
    fall = float(req.falloff)
    use_light_distance = dist <= 0.0 and fall > 0.0 and kind != "distant"
    r[16:20] = (max(0.0, dist), max(fall, 0.0), max(float(req.falloff_gamma), 1e-6),
                1.0 if use_light_distance else 0.0)
    r[20:23] = req.position
    r[23] = req.weight
    r[24:40] = matrix.T.ravel()
    return r, RecordMode(omni=kind == "omni", ortho=kind == "distant", pcss=not hard,
                         limited=dist > 0.0 or use_light_distance)


def plan_shadows(requests: list[ShadowRequest], bounds: np.ndarray | None,
                 cameras: list[CameraState], width: int, height: int,
                 resolution: int | None = None, shadow_filter: str = "pcss",
                 fits: dict | None = None, previous: dict | None = None,
                 cascades: int | None = None, texels: float = DEFAULT_TEXELS) -> ShadowPlan:
    """The plan for this frame. ``cameras``: the frame range's (or the current one);
    ``fits`` (light path -> DistantFit, (light path, "cascades") -> CascadeSet) carries
    distant fits between frames and is updated; ``previous`` (light path -> resolution)
    keeps automatic resolutions steady unless the wanted size moves by more than a factor
    of two; ``cascades``: None chooses each distant light's cascade count, an int in
    1..MAX_CASCADES forces it; ``texels``: the automatic resolution's map texels per
    screen pixel across the receivers (RenderSettings.shadow_texels; omni faces get half)."""
    fits = {} if fits is None else fits
    previous = {} if previous is None else previous
    pcss = shadow_filter == "pcss"
    block = np.zeros((MAX_SHADOW_RECORDS_MANY, RECORD_FLOATS), np.float32)
    region = receiver_region(cameras, bounds)
    refits = 0
    entries = []          # (priority, order, request, wanted res, CascadeSet or None)
    for order, req in enumerate(requests):
        if req.kind == "distant":
            if region is None:
                continue
            fit = fits.get(req.path)
            single_refit = not fit_still_valid(fit, req.rotation[:, 2], region, bounds)
            if single_refit:
                fit = fit_distant(req.rotation[:, 2], region, bounds)
                fits[req.path] = fit
            box = fit.region
        elif bounds is None:
            box = None
        elif req.kind == "spot":
            box = cone_box(req.position, -req.rotation[:, 2], req.cone, bounds)
        else:
            box = bounds
        px = screen_pixels(box, cameras, width, height) if box is not None else float(
            width * height)
        if req.kind == "omni":
            want = resolution or _pow2(0.5 * texels * math.sqrt(px), OMNI_RES_MIN,
                                       OMNI_RES_MAX)
        elif req.kind == "spot" and box is not None:
            # ``texels`` per screen pixel over the part of the map the visible receivers
            # take: a wide frustum (an unconed rect or disk light's AREA_MAX_CONE) spends
            # most of its texels outside the screen.
            frac = spot_map_fraction(req, box, region, bounds)
            want = resolution or _pow2(texels * math.sqrt(px / frac), RES_MIN, RES_MAX)
        else:
            want = resolution or _pow2(texels * math.sqrt(px), RES_MIN, RES_MAX)
        if req.resolution:
            want = int(req.resolution)
        prev = previous.get(req.path)
        if resolution is None and prev is not None and prev / 2 <= want <= prev * 2 and \
                want != prev:
            want = max(want, prev)     # grow promptly, shrink only 4x below
        casc = None
        if req.kind == "distant":
            casc, n_fits = plan_cascades(req, fit, cameras, bounds, height, want, cascades,
                                         fits.get((req.path, "cascades")))
            if casc is None:
                fits.pop((req.path, "cascades"), None)
                refits += int(single_refit)
            else:
                fits[(req.path, "cascades")] = casc
                refits += n_fits
        entries.append((px, order, req, want, casc))
    # The dome's maps (records past the light bits) do not count against the lights' cap.
    dome = [e for e in entries if LIGHT_RECORDS <= e[2].record < CASCADE_RECORDS]
    entries = [e for e in entries if not LIGHT_RECORDS <= e[2].record < CASCADE_RECORDS]
    entries.sort(key=lambda e: (-e[0], e[1]))
    unshadowed = []
    if len(entries) > MAX_SHADOWED_LIGHTS:
        dropped = sorted(entries[MAX_SHADOWED_LIGHTS:], key=lambda e: e[1])
        unshadowed.append(
            f"more than {MAX_SHADOWED_LIGHTS} shadow-casting lights: these light without "
            f"shadows (the smallest on screen): " + ", ".join(e[2].path for e in dropped))
        entries = entries[:MAX_SHADOWED_LIGHTS]
    entries.sort(key=lambda e: e[1])
    entries += dome
    # One atlas rectangle per map: a cascaded light has one per cascade (equal sizes, so
    # the allocator halves them together).
    maps = [(e, k) for e in entries for k in range(e[4].count if e[4] is not None else 1)]
    side, res, corners = allocate([e[3] for e, _k in maps],
                                  [e[2].kind == "omni" for e, _k in maps])
    views: list[ShadowView] = []
    info: list[dict] = []
    records: set[int] = set()
    modes: dict[int, RecordMode] = {}
    cascaded: dict[int, int] = {}
    for ((px, _o, req, want, casc), k), r, (x, y) in zip(maps, res, corners):
        previous[req.path] = r
        face_uv = r / side
        rect_uv = (x / side, y / side, face_uv, face_uv)
        slot = req.record
        if casc is not None:
            cf = casc.fits[k]
            v, p = cf.matrices(r)
            near, far = _ortho_near_far(p)
            depth = (far - near, far, cf.size)
            matrix = p @ v
            slot = cascade_record(req.record, k)
            view = ShadowView(req.path, slot, v, p, r, rect=(x, y, r, r), kind="distant",
                              cascade=k)
        elif req.kind == "distant":
            fit = fits[req.path]
            near, far = _ortho_near_far(fit.projection)
            depth = (far - near, far, 2.0 * fit.radius)
            matrix = fit.projection @ fit.view
            view = ShadowView(req.path, req.record, fit.view, fit.projection, r,
                              rect=(x, y, r, r), kind="distant")
        elif req.kind == "omni":
            near, far = _near_far(req.position, None, bounds)
            faces = omni_faces(req.position, near, far)
            p = faces[0][1]
            depth = (p[2, 2], p[2, 3], 2.0)
            matrix = np.eye(4)
            matrix[:3, 3] = req.position
            view = ShadowView(req.path, req.record, faces[0][0], p, r, faces,
                              rect=(x, y, 3 * r, 2 * r), kind="omni")
        else:
            v = light_view(req.position, req.rotation)
            near, far = _near_far(req.position, -req.rotation[:, 2], bounds)
            # A spot far from the scene: a frustum of its cone spends the map on empty space
            # (1e4 away with a 0.5-degree cone: 0.7 units a texel, no shadow of a 0.8 cube).
            fitted = _bounds_half_angle(req.position, -req.rotation[:, 2], bounds)
            p = perspective(req.cone if fitted is None else min(req.cone, fitted), near, far)
            depth = (p[2, 2], p[2, 3], 2.0 / p[0, 0])
            matrix = p @ v
            view = ShadowView(req.path, req.record, v, p, r, rect=(x, y, r, r), kind="spot")
        block[slot], modes[slot] = _record(req, req.kind, matrix, depth, r, rect_uv, pcss)
        if casc is not None:
            # origin: (far end of this cascade's slice, its blend band, the PCSS radius cap
            # in this map's uv: one world size for every cascade, the first one's).
            last = k == casc.count - 1
            block[slot, 20:23] = (3e38 if last else float(casc.splits[k + 1]),
                                  0.0 if last else casc.band(k),
                                  PCSS_MAX_UV * casc.fits[0].size / casc.fits[k].size)
        views.append(view)
        records.add(slot)
        if k == 0:
            entry = {"light": req.path, "kind": req.kind, "resolution": r,
                     "screen_pixels": int(px),
                     "filter": "pcss" if modes[slot].pcss else "pcf"}
            if casc is not None:
                cascaded[req.record] = casc.count
                entry["cascades"] = casc.count
                entry["splits"] = [round(float(s), 6) for s in casc.splits]
            info.append(entry)
    n_records = (MAX_SHADOW_RECORDS_MANY if any(r >= EXTRA_LIGHT_RECORDS for r in records)
                 else MAX_SHADOW_RECORDS_CASCADED if cascaded else MAX_SHADOW_RECORDS)
    return ShadowPlan(views, block[:n_records].tobytes(), side, records, unshadowed, refits,
                      info, modes, cascaded)


def _ortho_near_far(p: np.ndarray) -> tuple[float, float]:
    a, b = p[2, 2], p[2, 3]              # 1/(f-n), f/(f-n)
    f = b / a
    return f - 1.0 / a, f


class ShadowPlanner:
    """What the shadow plan carries between frames of a stage (was Engine's): the frame
    range given to ``Engine.prepare_range`` and its cameras, the distant fits and cascade
    sets, the automatic resolutions, the dome's own directions (dome_shadows.py) and the
    last plan with the light block it produced. ``plan`` re-plans only when the lights or
    the layout changed, or a distant fit no longer holds this frame's receivers."""

    def __init__(self) -> None:
        from hdfx.passes.dome_shadows import DomeShadowDirections

        self.range: tuple | None = None          # (times, camera, width, height)
        self._cams: tuple | None = None          # (key, [CameraState] of the range)
        self.fits: dict = {}                     # distant light -> DistantFit, CascadeSet
        self.resolutions: dict = {}              # light -> its last automatic resolution
        self.dome_directions = DomeShadowDirections()
        self.plan: ShadowPlan | None = None
        self.key = None
        self.planned = None                      # the PackedLights of the last plan
        self._planned_config = None

    def reset(self, carried: bool = True) -> None:
        """Re-plan at the next frame; ``carried``: also forget the fits and resolutions
        frames carry (a fresh engine's state, Engine.replay)."""
        if carried:
            self.fits.clear()
            self.resolutions.clear()
        self.key = None

    def cameras(self, cam: CameraState, width: int, height: int, index, delegate,
                conform_policy: str) -> list[CameraState]:
        """The cameras of the frame range given to ``prepare_range`` (the same camera and
        image size as this render), or this frame's camera alone."""
        rng = self.range
        if rng is None or cam.path.startswith("<") or len(rng[0]) < 2:
            return [cam]
        times = rng[0]
        key = (cam.path, width, height, tuple(times))
        if self._cams is None or self._cams[0] != key:
            from hdfx.camera import camera_state
            from hdfx.usd.validity import camera_problem

            prim = index.sprims.get(cam.path)
            if prim is None:
                return [cam]
            cams = []
            for t in times:
                gf, scale = delegate.get_camera(cam.path, math.nan if t is None else float(t))
                if camera_problem(gf) is not None:
                    continue        # that frame fails on its own; it frames no shadow
                cams.append(camera_state(gf, width, height, cam.path, conform_policy, scale))
            cams = cams or [cam]
            self._cams = (key, cams)
        return self._cams[1]

    def plan_for(self, packed, cam: CameraState, width: int, height: int, index, delegate,
                 settings, light_prims):
        """The shadow plan (maps, resolutions, atlas rectangles, distant fits) and the light
        block's shader configuration with the shadowed lights' bits."""
        from dataclasses import replace

        from hdfx.passes.lighting import light_groups

        bounds = index.draw_items.scene_bounds()
        cams = self.cameras(cam, width, height, index, delegate, settings.conform_policy)
        key = (id(packed), settings.shadow_resolution, settings.shadow_filter,
               settings.shadow_cascades, settings.shadow_texels,
               id(cams) if len(cams) > 1 else cam.view.tobytes() + cam.projection.tobytes(),
               width, height, None if bounds is None else bounds.tobytes())
        if key == self.key:
            return self.planned
        dome_reqs = self.dome_directions.requests(
            packed, settings.dome_shadow_directions, settings.dome_occlusion, settings.shading,
            light_prims, str(delegate.up_axis))
        plan = plan_shadows(list(packed.shadow_requests) + dome_reqs, bounds, cams, width,
                            height, settings.shadow_resolution, settings.shadow_filter,
                            self.fits, self.resolutions, settings.shadow_cascades,
                            settings.shadow_texels)
        for u in plan.unshadowed:
            delegate.warn(u)
        groups, table = light_groups(packed.slots, plan.records, plan.modes, plan.cascades)
        config = replace(packed.config, groups=groups, shadow_cascades=bool(plan.cascades),
                         shadow_many_records=any(r >= EXTRA_LIGHT_RECORDS
                                                 for r in plan.records),
                         dome_shadowmaps=len(dome_reqs) if all(
                             q.record in plan.records for q in dome_reqs) else 0)
        block = packed.block[:len(packed.block) - len(table)] + table
        planned = replace(packed, config=config, shadows=plan.views, shadow_block=plan.block,
                          block=block)
        if config == self._planned_config:
            planned = replace(planned, config=self._planned_config)
        self.plan, self.key, self.planned = plan, key, planned
        self._planned_config = config
        return planned
