"""Render-index prims: the synced, CPU-side state of each scene object.

Each prim type declares the dirty bits its ``sync()`` reads (``initial_dirty_bits``); a new
prim starts with all of them set. ``sync()`` pulls only what is dirty from the scene delegate
(the only code that reads USD), derives what was not authored (triangles, smooth normals,
face-vertex primvars) and bumps version counters that the resource registry compares to
decide what to (re)upload. Prims never create GL objects.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from hdfx.index.dirty_bits import ALL_DIRTY, MESH_BITS, DirtyBits
from hdfx.materials.network import PrimvarNeeds

if TYPE_CHECKING:  # pragma: no cover
    from hdfx.usd.scene_delegate import SceneDelegate


class Prim:
    """Base of every render-index prim: a path, dirty bits and a sync step."""

    kind: ClassVar[str] = "prim"

    def __init__(self, path: str) -> None:
        self.path = path
        self.dirty: DirtyBits = self.initial_dirty_bits()

    def initial_dirty_bits(self) -> DirtyBits:
        return ALL_DIRTY

    def sync(self, delegate: "SceneDelegate", time: float, dirty: DirtyBits) -> None:
        raise NotImplementedError


# --------------------------------------------------------------------------------- rprims
@dataclass
class MeshGeometry:
    """Triangles in the face-vertex domain, ready for a GPU vertex layout or a ray tracer."""

    positions: np.ndarray   # (K,3) float32 object space, one row per face-vertex
    normals: np.ndarray     # (K,3) float32 object space, unit
    colors: np.ndarray      # (K,4) float32 displayColor rgb + displayOpacity
    st: np.ndarray          # (K,2) float32 primvars:st (zeros when absent)
    tangents: np.ndarray    # (K,4) float32 tangent + handedness (zeros: none usable)
    triangles: np.ndarray   # (T,3) uint32 indices into the rows above, CCW front
    tri_face: np.ndarray    # (T,) int32 source face of each triangle
    local_extent: np.ndarray  # (2,3) float64 min/max of positions
    # Per-face material groups (GeomSubsets of family materialBind): triangles are ordered
    # so each group is contiguous. (material path or None for the mesh's own, first, count)
    groups: tuple[tuple[str | None, int, int], ...] = ()
    # (K, 4*S) float32: the generic primvar streams of PrimvarNeeds.streams, 4 floats each
    # (the reader's width, zero-padded; the reader's fallback where the mesh lacks it)
    primvars: np.ndarray | None = None


class Mesh(Prim):
    """A UsdGeomMesh or a tessellated implicit gprim."""

    kind = "mesh"

    def __init__(self, path: str) -> None:
        super().__init__(path)
        self.geometry: MeshGeometry | None = None
        self.transform = np.eye(4)          # world, column-vector convention, float64
        self.visible = True
        self.double_sided = False
        self.material_id: str | None = None
        self.instancer_id: str | None = None
        self.prototype_index = -1           # which prototype of the instancer this mesh belongs to
        self.proto_relative = np.eye(4)     # transform relative to the prototype root
        self.prim_id = -1                   # assigned by the render index (primId AOV)
        self.error: str | None = None       # why the mesh is not drawn (bad data), warned once
        self.authored_visible = True
        self.bad_transform = False          # non-finite at this frame: hidden, warned once
        self.geometry_version = 0           # bumped when vertex data changes
        self.topology_version = 0           # bumped when vertex/triangle counts may change
        self.transform_version = 0
        self.translucent = False
        self.primvar_needs = PrimvarNeeds()   # what the materials drawn on it read

    def initial_dirty_bits(self) -> DirtyBits:
        return MESH_BITS

    def sync(self, delegate: "SceneDelegate", time: float, dirty: DirtyBits) -> None:
        if dirty & DirtyBits.TRANSFORM:
            # Inside an instancing context the delegate gives the transform relative to the
            # prototype root; the instancer supplies the copies' world transforms.
            m = delegate.get_transform(self.path, time)
            if self.instancer_id is None:
                self.transform = m
            else:
                self.proto_relative = m
            self.transform_version += 1
            # A non-finite transform hides the mesh for this frame (usd/validity.py).
            self.bad_transform = not bool(np.isfinite(m).all())
            if self.bad_transform:
                _warn_bad(self, delegate, time, "transform")
        if dirty & (DirtyBits.VISIBILITY | DirtyBits.PURPOSE):
            self.authored_visible = delegate.get_visible(self.path, time)
        self.visible = self.authored_visible and not self.bad_transform
        if dirty & DirtyBits.DOUBLE_SIDED:
            self.double_sided = delegate.get_double_sided(self.path)
        if dirty & DirtyBits.MATERIAL_ID:
            self.material_id = delegate.get_material_id(self.path)
            # The primvars the bound material (and its GeomSubsets' materials) read - the st
            # set, the primvar readers' streams - decide what the vertex data carries: new
            # needs mean new geometry.
            needs = delegate.material_primvars(self.material_id, self.path)
            if needs != self.primvar_needs:
                self.primvar_needs = needs
                dirty |= DirtyBits.PRIMVARS
        geo_bits = (DirtyBits.POINTS | DirtyBits.NORMALS | DirtyBits.PRIMVARS | DirtyBits.TOPOLOGY)
        if dirty & geo_bits:
            old = self.geometry
            try:
                self.geometry = delegate.get_mesh_geometry(self.path, time, self.primvar_needs)
                self.error = None
            except ValueError as exc:  # TopologyError and non-finite data
                self.geometry = None
                if self.error is None:
                    delegate.warn(f"{self.path}: skipped: {exc}")
                self.error = str(exc)
            geo = self.geometry
            if old is not None and geo is not None and _same_geometry(old, geo):
                self.geometry = old     # a held key: nothing to upload
                return
            if geo is not None:
                self.translucent = self._translucent(geo)
            if (old is None or geo is None or old.positions.shape != geo.positions.shape
                    or old.triangles.shape != geo.triangles.shape):
                self.topology_version += 1
            self.geometry_version += 1

    def _translucent(self, geo: MeshGeometry) -> bool:
        """Whether the opacity the material reads from the mesh falls below 1 anywhere: its
        opacity primvar stream when it has one, else displayOpacity."""
        idx = self.primvar_needs.opacity_streams
        if idx and geo.primvars is not None and geo.primvars.shape[1] >= 4 * (max(idx) + 1):
            return bool(np.any(geo.primvars[:, [4 * k for k in idx]] < 1.0))
        return bool(np.any(geo.colors[:, 3] < 1.0))

    @property
    def drawable(self) -> bool:
        return self.geometry is not None and len(self.geometry.triangles) > 0


def _same_geometry(a: MeshGeometry, b: MeshGeometry) -> bool:
    return (a.groups == b.groups and all(
        np.array_equal(getattr(a, f), getattr(b, f))
        for f in ("triangles", "positions", "normals", "colors", "st", "tangents"))
        and (a.primvars is None) == (b.primvars is None)
        and (a.primvars is None or np.array_equal(a.primvars, b.primvars)))


class Instancer(Prim):
    """A UsdGeomPointInstancer, or the set of native instances of one USD prototype.

    ``transforms[k]`` holds the world transforms (M,4,4) of every drawn copy of prototype k,
    nesting already applied by the scene delegate.
    """

    kind = "instancer"

    def __init__(self, path: str, native: bool = False) -> None:
        super().__init__(path)
        self.native = native
        self.transforms: dict[int, np.ndarray] = {}
        self.version = 0

    def initial_dirty_bits(self) -> DirtyBits:
        return DirtyBits.TRANSFORM | DirtyBits.INSTANCER | DirtyBits.VISIBILITY

    def sync(self, delegate: "SceneDelegate", time: float, dirty: DirtyBits) -> None:
        self.transforms = delegate.get_instance_transforms(self.path, time)
        self.version += 1


# --------------------------------------------------------------------------------- sprims
@dataclass(frozen=True)
class CameraState:
    """A camera as the passes need it. Matrices are column-vector convention, float64."""

    path: str
    view: np.ndarray          # world -> camera
    projection: np.ndarray    # camera -> clip, OpenGL convention (z in [-1,1])
    near: float
    far: float
    orthographic: bool
    exposure_scale: float = 1.0
    window: tuple[float, float, float, float] = (-1.0, 1.0, -1.0, 1.0)  # frustum window l,r,b,t

    @property
    def position(self) -> np.ndarray:
        return np.linalg.inv(self.view)[:3, 3]

    def reversed_z_projection(self) -> np.ndarray:
        """Projection for glClipControl(ZERO_TO_ONE) with near -> 1 and far -> 0."""
        p = self.projection.copy()
        n, f = self.near, self.far
        if self.orthographic:
            p[2, :] = (0.0, 0.0, 1.0 / (f - n), f / (f - n))
        else:
            p[2, :] = (0.0, 0.0, n / (f - n), n * f / (f - n))
        return p


class Camera(Prim):
    kind = "camera"

    def __init__(self, path: str) -> None:
        super().__init__(path)
        self.gf_camera = None   # pxr.Gf.Camera: the aperture/focal-length/clipping description
        self.exposure_scale = 1.0
        self.version = 0

    def initial_dirty_bits(self) -> DirtyBits:
        return DirtyBits.TRANSFORM | DirtyBits.PARAMS

    def sync(self, delegate: "SceneDelegate", time: float, dirty: DirtyBits) -> None:
        self.gf_camera, self.exposure_scale = delegate.get_camera(self.path, time)
        self.version += 1


@dataclass
class LightParams:
    type_name: str
    transform: np.ndarray
    visible: bool
    params: dict = field(default_factory=dict)


_LIGHT_SERIALS = itertools.count(1)
LIGHT_FILE_INPUTS = ("inputs:texture:file", "inputs:shaping:ies:file")


class Light(Prim):
    """A UsdLux light. Its full model arrives with the lights issue; today it records what
    the stage authored so the engine can decide on the headlight fallback."""

    kind = "light"

    def __init__(self, path: str, type_name: str) -> None:
        super().__init__(path)
        self.type_name = type_name
        self.state: LightParams | None = None
        # Bumped by every sync: what the engine's light and shadow caches are keyed by. Never
        # id(state): a state object freed by a sync can hand its address to the next one (a
        # bad prim's replacement state did), and a cache would take it for the old state.
        self.state_serial = 0
        self.links: tuple = (None, None)
        self.file_anchors: dict[str, str | None] = {}

    def initial_dirty_bits(self) -> DirtyBits:
        return DirtyBits.TRANSFORM | DirtyBits.PARAMS | DirtyBits.VISIBILITY

    def sync(self, delegate: "SceneDelegate", time: float, dirty: DirtyBits) -> None:
        from hdfx.usd.validity import light_problem

        self.state = delegate.get_light(self.path, time)
        self.state_serial = next(_LIGHT_SERIALS)
        # The layers the light's file inputs were authored in (relative paths anchor there):
        # what the registry's commit loads them with (textures/light_files.py).
        self.file_anchors = {n: delegate.layer_of(self.path, n) for n in LIGHT_FILE_INPUTS
                             if getattr(self.state.params.get(n), "path", "")}
        self.links = delegate.get_light_links(self.path)   # (light link, shadow link) or None
        bad = light_problem(self.state)
        if bad is not None:         # skipped for this frame: it emits nothing
            _warn_bad(self, delegate, time, bad)
            self.state = LightParams(self.state.type_name, np.eye(4), False, {})

    def linked(self, paths: list[str]) -> tuple[np.ndarray | None, np.ndarray | None]:
        """(lit, casts) over prim ``paths``: whether this light lights each one
        (collection:lightLink) and whether each one casts its shadow (collection:shadowLink);
        None for a collection that includes everything (the default)."""
        from pxr import Sdf

        light_q, shadow_q = self.links if self.links else (None, None)
        return tuple(None if q is None else np.array(
            [q.IsPathIncluded(Sdf.Path(p)) for p in paths], bool) for q in (light_q, shadow_q))


def _warn_bad(prim: Prim, delegate: "SceneDelegate", time: float, attribute: str) -> None:
    """One warning per prim and attribute for a non-finite value, naming the first frame."""
    from hdfx.usd.validity import format_time, nonfinite_xform_attr

    if attribute == "transform":
        usd_prim = delegate.stage.GetPrimAtPath(prim.path)
        attribute = nonfinite_xform_attr(usd_prim, time) or "its world transform"
    warned = prim.__dict__.setdefault("_bad_warned", set())
    if attribute in warned:
        return
    warned.add(attribute)
    delegate.warn(f"{prim.path}: {attribute} is not finite at {format_time(time)}; the "
                  f"{prim.kind} is skipped at every frame where it is not finite")


class Material(Prim):
    """A UsdShade material: its resolved network (hdfx.materials.network), plain data."""

    kind = "material"

    def __init__(self, path: str) -> None:
        super().__init__(path)
        self.network = None
        self.version = 0

    def initial_dirty_bits(self) -> DirtyBits:
        return DirtyBits.PARAMS

    def sync(self, delegate: "SceneDelegate", time: float, dirty: DirtyBits) -> None:
        self.network = delegate.get_material(self.path, time)
        self.version += 1


# --------------------------------------------------------------------------------- bprims
class RenderBuffer(Prim):
    """An AOV target description (name, format); the registry allocates the GL storage."""

    kind = "render_buffer"

    def __init__(self, path: str, aov: str, dtype: str, components: int) -> None:
        super().__init__(path)
        self.aov, self.dtype, self.components = aov, dtype, components

    def sync(self, delegate: "SceneDelegate", time: float, dirty: DirtyBits) -> None:
        pass
