"""The scene delegate: the only code in hdfx that reads USD.

It opens nothing itself (see ``hdfx.usd.stage``); given a composed stage it
1. populates the render index with one prim per renderable USD prim (meshes and implicit
   gprims, point instancers and native-instance prototypes, cameras, lights, materials),
2. records, per prim, which dirty bits can change over time (the time index: attributes that
   ``ValueMightBeTimeVarying``, inherited through ancestors for transforms and visibility),
3. answers the prims' ``sync()`` queries at a time code with numpy data.

It must not create GL objects, and nothing else may call into pxr.Usd* for scene data.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from pxr import Usd, UsdGeom, UsdLux, UsdShade, UsdSkel

from hdfx.geometry import curves, implicit, subdivision, topology
from hdfx.geometry.tangents import vertex_tangents
from hdfx.index.dirty_bits import DirtyBits
from hdfx.index.prims import Camera, Instancer, LightParams, Light, Material, Mesh, MeshGeometry
from hdfx.index.render_index import RenderIndex
from hdfx.materials.effect import primvar_needs
from hdfx.materials.network import PrimvarNeeds, PrimvarStream
from hdfx.usd import material_reader
from hdfx.usd.skinning import SkelAdapter

IMPLICIT_TYPES = ("Sphere", "Cube", "Cylinder", "Cylinder_1", "Cone", "Capsule", "Capsule_1",
                  "Plane")
DEFAULT_PURPOSES = ("default", "proxy")


def gf_to_np(m) -> np.ndarray:
    """Gf.Matrix4d (row-vector convention) -> numpy float64, column-vector convention."""
    return np.array(m, dtype=np.float64).T


def _vt(value, dtype, shape_tail=()) -> np.ndarray:
    if value is None:
        return np.zeros((0,) + shape_tail, dtype)
    arr = np.asarray(value, dtype=dtype)
    if shape_tail:
        arr = arr.reshape((-1,) + shape_tail)
    return arr


@dataclass
class TimeIndexEntry:
    """Which dirty bits of one prim may change with time."""

    bits: DirtyBits = DirtyBits.CLEAN


@dataclass
class PopulateReport:
    prims: dict = field(default_factory=dict)
    time_varying: int = 0


class SceneDelegate:
    """Reads a composed ``Usd.Stage`` into a ``RenderIndex``."""

    def __init__(self, stage: Usd.Stage, index: RenderIndex,
                 purposes: tuple[str, ...] = DEFAULT_PURPOSES) -> None:
        self.stage = stage
        self.index = index
        self.purposes = tuple(dict.fromkeys(("default",) + tuple(purposes)))
        self.warnings: list[str] = []
        self._warned: set[str] = set()
        self.time_index: dict[str, DirtyBits] = {}
        self._proto_roots: dict[str, tuple[str, int]] = {}   # PI prototype root -> (PI, k)
        self._native_protos: dict[str, list[str]] = {}       # prototype path -> instance paths
        self._xform_cache = UsdGeom.XformCache()
        self._cache_time: float | None = None
        self._time: float | None = None
        self._primvar_needs: dict[str, object] = {}     # material -> network (primvar needs)
        self._pi_memo: dict[tuple[str, float], dict[int, np.ndarray]] = {}
        self.up_axis = UsdGeom.GetStageUpAxis(stage)
        self.meters_per_unit = UsdGeom.GetStageMetersPerUnit(stage)
        # Uniform subdivision level of subdivision surfaces (RenderSettings.complexity), and
        # the stencils per mesh, rebuilt only when its topology signature changes.
        self.refine_level = 0
        self._refiners: dict[str, tuple[bytes, subdivision.Refiner | None]] = {}
        self._refiners_by_sig: dict[bytes, tuple[subdivision.Refiner | None, str]] = {}
        self.refiner_builds = 0
        self.skel = SkelAdapter(self.warn)     # UsdSkel: the skinned meshes and their points
        # materials that exist only in a referenced .mtlx document (no usdMtlx in the pip
        # usd-core): path -> (authored file, resolved file, document material name)
        self._mtlx_materials: dict[str, tuple[str, str, str]] = {}

    # ------------------------------------------------------------------ messages
    def warn(self, message: str) -> None:
        if message not in self._warned:
            self._warned.add(message)
            self.warnings.append(message)

    # ------------------------------------------------------------------ populate
    def populate(self) -> PopulateReport:
        report = PopulateReport()
        stage = self.stage
        varying_xform: dict[str, bool] = {}
        varying_vis: dict[str, bool] = {}

        def inherited(prim, memo, own) -> bool:
            path = prim.GetPath().pathString
            if path in memo:
                return memo[path]
            parent = prim.GetParent()
            value = own(prim) or (bool(parent) and not parent.IsPseudoRoot()
                                  and inherited(parent, memo, own))
            memo[path] = value
            return value

        def xform_varies(prim) -> bool:
            x = UsdGeom.Xformable(prim)
            return bool(x) and x.TransformMightBeTimeVarying()

        def vis_varies(prim) -> bool:
            im = UsdGeom.Imageable(prim)
            return bool(im) and im.GetVisibilityAttr().ValueMightBeTimeVarying()

        self._xform_varies = lambda p: inherited(p, varying_xform, xform_varies)
        self._vis_varies = lambda p: inherited(p, varying_vis, vis_varies)

        # Point-instancer prototype roots first, so the walk can route their meshes.
        for prim in stage.Traverse():
            if prim.IsA(UsdGeom.PointInstancer):
                targets = UsdGeom.PointInstancer(prim).GetPrototypesRel().GetForwardedTargets()
                for k, t in enumerate(targets):
                    self._proto_roots[t.pathString] = (prim.GetPath().pathString, k)

        roots = [stage.GetPseudoRoot()] + list(stage.GetPrototypes())
        for root in roots:
            self._visit_subtree(root)
        for proto, instances in self._native_protos.items():
            inst = Instancer(proto, native=True)
            self.index.insert(inst)
            bits = DirtyBits.CLEAN
            for ip in instances:
                p = stage.GetPrimAtPath(ip)
                if self._xform_varies(p) or self._chain_varies(p) or self._vis_varies(p):
                    bits |= DirtyBits.INSTANCER
            self._set_varying(proto, bits)
        for kind in ("mesh", "instancer", "camera", "light", "material"):
            report.prims[kind] = 0
        for table in (self.index.rprims, self.index.sprims):
            for prim in table.values():
                report.prims[prim.kind] = report.prims.get(prim.kind, 0) + 1
        report.time_varying = len(self.time_index)
        return report

    def _visit_subtree(self, root) -> None:
        it = iter(Usd.PrimRange(root))
        for prim in it:
            if prim.IsInstance():
                proto = prim.GetPrototype().GetPath().pathString
                self._native_protos.setdefault(proto, []).append(prim.GetPath().pathString)
                continue  # children live in the prototype, visited from the roots
            if prim.IsA(UsdSkel.Root):
                self.skel.add_root(prim)       # before its meshes: PrimRange is pre-order
            if prim.IsA(UsdShade.Material):
                self._insert_material(prim)
                it.PruneChildren()
                continue
            if prim.HasAuthoredReferences():
                self._insert_mtlx_materials(prim)
            if self._is_light(prim):
                self._insert_light(prim)
                continue
            if prim.IsA(UsdGeom.Camera):
                self._insert_camera(prim)
                continue
            if prim.IsA(UsdGeom.PointInstancer):
                self._insert_point_instancer(prim)
                continue
            if prim.IsA(UsdGeom.Gprim):
                self._insert_mesh(prim)

    # ------------------------------------------------------------------ live edits
    GEOMETRY_PROPS = {"points", "normals", "faceVertexCounts", "faceVertexIndices",
                      "holeIndices", "orientation", "subdivisionScheme", "radius", "size",
                      "height", "axis", "width", "length", "radiusTop", "radiusBottom",
                      "extent", "creaseIndices", "creaseLengths", "creaseSharpnesses",
                      "cornerIndices", "cornerSharpnesses", "interpolateBoundary",
                      "faceVaryingLinearInterpolation", "triangleSubdivisionRule"}

    def listen(self) -> None:
        """Feed Usd.Notice.ObjectsChanged into the dirty bits: edits through the USD API (or
        a reloaded layer) reach the next render with only the work they need."""
        import threading

        from pxr import Tf

        self._edit_lock = threading.Lock()
        self._pending_resync: list[str] = []
        self._pending_info: list[str] = []
        self._listener = Tf.Notice.Register(Usd.Notice.ObjectsChanged, self._on_objects_changed,
                                            self.stage)

    def _on_objects_changed(self, notice, sender) -> None:
        # A resynced *property* path (a property spec added or removed in some layer: the
        # first opinion on an attribute in the session layer, say) changes that property's
        # value, not the prim's composition: it goes the info-only way, so an edit on a
        # natively instanced stage does not repopulate the index.
        resynced = notice.GetResyncedPaths()
        with self._edit_lock:
            self._pending_resync += [p.pathString for p in resynced if not p.IsPropertyPath()]
            self._pending_info += [p.pathString for p in resynced if p.IsPropertyPath()]
            self._pending_info += [p.pathString for p in notice.GetChangedInfoOnlyPaths()]

    def _under(self, path: str) -> list[str]:
        """Index prim paths at or below ``path``."""
        if path == "/":
            return [p for t in (self.index.rprims, self.index.sprims) for p in t]
        prefix = path.rstrip("/") + "/"
        return [p for t in (self.index.rprims, self.index.sprims) for p in t
                if p == path or p.startswith(prefix)]

    def apply_edits(self) -> int:
        """Turn the notices received since the last call into dirty bits (or a repopulated
        subtree for resyncs); returns the number of index prims touched."""
        lock = getattr(self, "_edit_lock", None)
        if lock is None:
            return 0
        with lock:
            resync, info = self._pending_resync, self._pending_info
            self._pending_resync, self._pending_info = [], []
        if not resync and not info:
            return 0
        self._xform_cache.Clear()          # the transform cache holds pre-edit values
        self._cache_time = None
        self._pi_memo.clear()
        touched = 0
        for path in sorted(set(resync), key=len):
            if any(path.startswith(r.rstrip("/") + "/") for r in resync if r != path):
                continue
            prim = self.stage.GetPrimAtPath(path)
            instancing = bool(self._native_protos or self._proto_roots) or (
                prim and (prim.IsInstance() or prim.IsA(UsdGeom.PointInstancer)))
            for p in self._under(path):
                self.index.remove(p)
                self.time_index.pop(p, None)
                touched += 1
            if instancing:
                # Instancing contexts span the stage: rebuild them whole (rare in practice).
                for p in self._under("/"):
                    self.index.remove(p)
                self.time_index.clear()
                self._native_protos.clear()
                self._proto_roots.clear()
                self.populate()
                return touched + len(self._under("/"))
            if prim and prim.IsActive():
                self._visit_subtree(prim)
                touched += len(self._under(path))
        for prop_path in info:
            prim_path, _, prop = prop_path.partition(".")
            touched += self._dirty_for_property(prim_path, prop)
        touched += self._skel_edits(resync, info)
        return touched

    def _skel_edits(self, resync: list[str], info: list[str]) -> int:
        """An edit on a Skeleton, SkelAnimation or BlendShape (or a skinned mesh's skel:
        properties): the UsdSkel cache is rebuilt and the meshes it skins re-skinned."""
        if not self.skel.bound and not resync:
            return 0
        paths = set(resync) | {p.partition(".")[0] for p in info}
        hit = False
        for path in paths:
            prim = self.stage.GetPrimAtPath(path)
            if prim and (prim.IsA(UsdSkel.Skeleton) or prim.IsA(UsdSkel.Animation)
                         or prim.IsA(UsdSkel.BlendShape) or prim.IsA(UsdSkel.Root)
                         or path in self.skel.bound):
                hit = True
                break
        if not hit:
            return 0
        old = set(self.skel.bound)
        self.skel = SkelAdapter(self.warn)
        for prim in self.stage.Traverse():
            if prim.IsA(UsdSkel.Root):
                self.skel.add_root(prim)
        bits = DirtyBits.POINTS | DirtyBits.NORMALS
        touched = 0
        for path in old | set(self.skel.bound):
            if self.index.get(path) is not None:
                self.index.mark_dirty(path, bits)
                if path in self.skel.bound and self.skel.might_vary(path, self._xform_varies):
                    self._set_varying(path, self.time_index.get(path, DirtyBits.CLEAN) | bits)
                touched += 1
        return touched

    def _dirty_for_property(self, prim_path: str, prop: str) -> int:
        idx = self.index
        prim = idx.get(prim_path)
        # A shader or node input under a material: that material's parameters.
        if prim is None:
            p = self.stage.GetPrimAtPath(prim_path)
            while p and not p.IsPseudoRoot():
                if p.IsA(UsdShade.Material) and idx.get(p.GetPath().pathString):
                    idx.mark_dirty(p.GetPath().pathString, DirtyBits.PARAMS)
                    self._primvar_needs.pop(p.GetPath().pathString, None)
                    return 1
                p = p.GetParent()
        if prop.startswith("xformOp") or prop == "xformOpOrder":
            bits, subtree = DirtyBits.TRANSFORM, True
        elif prop in ("visibility", "purpose"):
            bits, subtree = DirtyBits.VISIBILITY | DirtyBits.PURPOSE, True
        elif prop.startswith("material:binding"):
            bits, subtree = DirtyBits.MATERIAL_ID, True
        elif prop == "doubleSided":
            bits, subtree = DirtyBits.DOUBLE_SIDED, False
        elif prop in self.GEOMETRY_PROPS or prop.startswith("primvars:"):
            bits = DirtyBits.POINTS | DirtyBits.NORMALS | DirtyBits.PRIMVARS | DirtyBits.TOPOLOGY
            subtree = prop.startswith("primvars:")      # constant primvars inherit
        else:
            bits, subtree = DirtyBits.PARAMS | DirtyBits.TRANSFORM | DirtyBits.INSTANCER, False
        paths = self._under(prim_path) if subtree else ([prim_path] if prim else [])
        for p in paths:
            target = idx.get(p)
            if target is not None:
                idx.mark_dirty(p, bits & target.initial_dirty_bits())
        if bits & (DirtyBits.TRANSFORM | DirtyBits.VISIBILITY):
            for inst in idx.prims_of(Instancer):      # their copies may sit under the edit
                idx.mark_dirty(inst.path, DirtyBits.INSTANCER)
        return len(paths)

    def _set_varying(self, path: str, bits: DirtyBits) -> None:
        if bits:
            self.time_index[path] = bits

    def _container(self, prim) -> tuple[str, str, int, Usd.Prim] | None:
        """The nearest instancing context of a prim: ('pi', instancer, k, root) for a
        point-instancer prototype, ('native', prototype, 0, root) inside a USD prototype."""
        p = prim
        while p and not p.IsPseudoRoot():
            path = p.GetPath().pathString
            if path in self._proto_roots:
                pi, k = self._proto_roots[path]
                return ("pi", pi, k, p)
            if p.IsPrototype():
                return ("native", path, 0, p)
            p = p.GetParent()
        return None

    def _chain_varies(self, prim) -> bool:
        c = self._container(prim)
        if c is None:
            return False
        return bool(self.time_index.get(c[1], DirtyBits.CLEAN) & DirtyBits.INSTANCER) or \
            self._xform_varies(prim)

    def _purpose_ok(self, prim) -> bool:
        return UsdGeom.Imageable(prim).ComputePurpose() in self.purposes

    def _insert_mesh(self, prim) -> None:
        type_name = prim.GetTypeName()
        if not (prim.IsA(UsdGeom.Mesh) or type_name in IMPLICIT_TYPES
                or prim.IsA(UsdGeom.BasisCurves) or prim.IsA(UsdGeom.Points)):
            self.warn(f"{prim.GetPath()}: {type_name} is not supported yet; not drawn")
            return
        path = prim.GetPath().pathString
        mesh = Mesh(path)
        container = self._container(prim)
        if container is not None:
            mesh.instancer_id = container[1]
            mesh.prototype_index = container[2]
        self.index.insert(mesh)
        bits = DirtyBits.CLEAN
        if self._xform_varies(prim):
            bits |= DirtyBits.TRANSFORM
        if self._vis_varies(prim):
            bits |= DirtyBits.VISIBILITY
        geo_attrs = self._geometry_attributes(prim)
        if self.skel.is_skinned(path) and self.skel.might_vary(path, self._xform_varies):
            # animated skinning: the vertex data changes, never the topology or materials
            bits |= DirtyBits.POINTS | DirtyBits.NORMALS
        if any(a.ValueMightBeTimeVarying() for a in geo_attrs):
            bits |= DirtyBits.POINTS | DirtyBits.NORMALS | DirtyBits.PRIMVARS
            if prim.IsA(UsdGeom.Mesh):
                m = UsdGeom.Mesh(prim)
                if (m.GetFaceVertexCountsAttr().ValueMightBeTimeVarying()
                        or m.GetFaceVertexIndicesAttr().ValueMightBeTimeVarying()):
                    bits |= DirtyBits.TOPOLOGY
        self._set_varying(path, bits)

    def _geometry_attributes(self, prim) -> list:
        attrs = []
        if prim.IsA(UsdGeom.Mesh):
            m = UsdGeom.Mesh(prim)
            attrs += [m.GetPointsAttr(), m.GetNormalsAttr(), m.GetFaceVertexCountsAttr(),
                      m.GetFaceVertexIndicesAttr(), m.GetHoleIndicesAttr(),
                      m.GetCreaseSharpnessesAttr(), m.GetCornerSharpnessesAttr()]
        else:
            attrs += [a for a in prim.GetAttributes() if not a.GetName().startswith("primvars:")
                      and not a.GetName().startswith("xformOp")]
        api = UsdGeom.PrimvarsAPI(prim)
        for pv in api.GetPrimvars():
            attrs.append(pv.GetAttr())
            if pv.IsIndexed():
                attrs.append(pv.GetIndicesAttr())
        return attrs

    def _insert_material(self, prim) -> None:
        path = prim.GetPath().pathString
        self.index.insert(Material(path))
        if material_reader.time_varying_inputs(UsdShade.Material(prim)):
            self._set_varying(path, DirtyBits.PARAMS)

    def _insert_mtlx_materials(self, prim) -> None:
        """The materials of ``.mtlx`` documents referenced by a non-material prim (usdMtlx
        would compose them beneath it), as render-index materials at the paths bindings
        name."""
        from hdfx.usd import materialx as mtlx

        for authored, resolved, doc_path in mtlx.mtlx_references(prim):
            try:
                doc = mtlx.MtlxDocument.load(resolved)
            except Exception as exc:  # noqa: BLE001 - missing file or the package's errors
                self.warn(f"{prim.GetPath()}: MaterialX document {authored!r} cannot be read: "
                          f"{exc}")
                continue
            for node in doc.doc.getMaterialNodes():
                vpath = mtlx.virtual_path(prim.GetPath().pathString, doc_path, node.getName())
                if vpath and self.index.get(vpath) is None and \
                        not self.stage.GetPrimAtPath(vpath):
                    self._mtlx_materials[vpath] = (authored, resolved, node.getName())
                    self.index.insert(Material(vpath))

    def get_material(self, path: str, time: float):
        if path in self._mtlx_materials:
            network = material_reader.read_mtlx_material(path, *self._mtlx_materials[path])
            for w in network.warnings:
                self.warn(w)
            return network
        network = material_reader.read_material(UsdShade.Material(self._prim(path)),
                                                Usd.TimeCode(time))
        for w in network.warnings:
            self.warn(w)
        return network

    def _insert_point_instancer(self, prim) -> None:
        path = prim.GetPath().pathString
        self.index.insert(Instancer(path))
        pi = UsdGeom.PointInstancer(prim)
        attrs = [pi.GetPositionsAttr(), pi.GetOrientationsAttr(), pi.GetScalesAttr(),
                 pi.GetProtoIndicesAttr(), pi.GetInvisibleIdsAttr(), pi.GetIdsAttr(),
                 pi.GetVelocitiesAttr(), pi.GetAngularVelocitiesAttr()]
        if pi.GetOrientationsfAttr():
            attrs.append(pi.GetOrientationsfAttr())
        varies = any(a and a.ValueMightBeTimeVarying() for a in attrs)
        varies = varies or self._xform_varies(prim) or self._chain_varies(prim)
        self._set_varying(path, DirtyBits.INSTANCER if varies else DirtyBits.CLEAN)

    def _insert_camera(self, prim) -> None:
        path = prim.GetPath().pathString
        self.index.insert(Camera(path))
        varies = self._xform_varies(prim) or any(
            a.ValueMightBeTimeVarying() for a in prim.GetAttributes())
        self._set_varying(path, (DirtyBits.TRANSFORM | DirtyBits.PARAMS) if varies
                          else DirtyBits.CLEAN)

    @staticmethod
    def _is_light(prim) -> bool:
        if hasattr(UsdLux, "LightAPI") and prim.HasAPI(UsdLux.LightAPI):
            return True
        return prim.GetTypeName().endswith("Light") or prim.GetTypeName() == "DomeLight_1"

    def _insert_light(self, prim) -> None:
        path = prim.GetPath().pathString
        self.index.insert(Light(path, prim.GetTypeName()))
        varies = self._xform_varies(prim) or self._vis_varies(prim) or any(
            a.ValueMightBeTimeVarying() for a in prim.GetAttributes())
        self._set_varying(path, (DirtyBits.TRANSFORM | DirtyBits.PARAMS | DirtyBits.VISIBILITY)
                          if varies else DirtyBits.CLEAN)

    # ------------------------------------------------------------------ time
    def set_time(self, time: float) -> int:
        """Mark the time-varying prims dirty for ``time``; returns how many were marked."""
        same = self._time is not None and (time == self._time or (
            math.isnan(time) and math.isnan(self._time)))
        if same:
            return 0
        first = self._time is None
        self._time = time
        if first:
            return 0      # everything is dirty from creation
        for path, bits in self.time_index.items():
            self.index.mark_dirty(path, bits)
        return len(self.time_index)

    def _xf(self, time: float) -> UsdGeom.XformCache:
        if self._cache_time != time:
            self._xform_cache.SetTime(Usd.TimeCode(time))
            self._cache_time = time
            self._pi_memo.clear()
        return self._xform_cache

    # ------------------------------------------------------------------ queries
    def _prim(self, path: str) -> Usd.Prim:
        return self.stage.GetPrimAtPath(path)

    def get_transform(self, path: str, time: float) -> np.ndarray:
        """World transform; for a prim inside an instancing context, the transform relative to
        its prototype root (the instancer supplies the rest)."""
        prim = self._prim(path)
        c = self._container(prim)
        xf = self._xf(time)
        if c is None:
            return gf_to_np(xf.GetLocalToWorldTransform(prim))
        kind, _, _, root = c
        if kind == "native":
            return gf_to_np(xf.GetLocalToWorldTransform(prim))  # prototypes are root prims
        rel, _reset = xf.ComputeRelativeTransform(prim, root)
        return gf_to_np(rel)

    def get_visible(self, path: str, time: float) -> bool:
        prim = self._prim(path)
        im = UsdGeom.Imageable(prim)
        if im.ComputeVisibility(Usd.TimeCode(time)) == UsdGeom.Tokens.invisible:
            return False
        return self._purpose_ok(prim)

    def get_double_sided(self, path: str) -> bool:
        prim = self._prim(path)
        if prim.IsA(UsdGeom.BasisCurves):
            return True      # ribbons have two sides (Storm draws curves unculled)
        g = UsdGeom.Gprim(prim)
        return bool(g.GetDoubleSidedAttr().Get()) if g else False

    def get_material_id(self, path: str) -> str | None:
        prim = self._prim(path)
        mat, _rel = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial(
            materialPurpose=UsdShade.Tokens.preview)
        if mat:
            return mat.GetPath().pathString
        if self._mtlx_materials:     # a direct binding to a material of a .mtlx document
            p = prim
            while p and not p.IsPseudoRoot():
                api = UsdShade.MaterialBindingAPI(p)
                for purpose in (UsdShade.Tokens.preview, UsdShade.Tokens.allPurpose):
                    rel = api.GetDirectBindingRel(purpose)
                    for t in (rel.GetTargets() if rel else []):
                        if t.pathString in self._mtlx_materials:
                            return t.pathString
                p = p.GetParent()
        return None

    def get_camera(self, path: str, time: float):
        prim = self._prim(path)
        cam = UsdGeom.Camera(prim)
        gf_cam = cam.GetCamera(Usd.TimeCode(time))
        scale = 1.0
        if hasattr(cam, "ComputeLinearExposureScale"):
            scale = float(cam.ComputeLinearExposureScale(Usd.TimeCode(time)))
        return gf_cam, scale

    def get_light_links(self, path: str):
        """(light-link query, shadow-link query) of a light; None where the collection is
        the default (everything included), so the common case costs nothing."""
        prim = self._prim(path)
        api = UsdLux.LightAPI(prim)
        out = []
        for coll in (api.GetLightLinkCollectionAPI(), api.GetShadowLinkCollectionAPI()):
            default = (coll.GetIncludeRootAttr().Get() is not False
                       and not coll.GetIncludesRel().GetTargets()
                       and not coll.GetExcludesRel().GetTargets()
                       and not (coll.GetMembershipExpressionAttr()
                                and coll.GetMembershipExpressionAttr().HasAuthoredValue()))
            out.append(None if default else coll.ComputeMembershipQuery())
        return tuple(out)

    def layer_of(self, path: str, attr_name: str) -> str | None:
        """The identifier of the strongest layer with an opinion on an attribute (the anchor
        for relative asset paths)."""
        attr = self._prim(path).GetAttribute(attr_name)
        stack = attr.GetPropertyStack(Usd.TimeCode.Default()) if attr else []
        return stack[0].layer.identifier if stack else None

    def get_light(self, path: str, time: float) -> LightParams:
        prim = self._prim(path)
        params = {}
        for attr in prim.GetAttributes():
            name = attr.GetName()
            if not name.startswith(("collection:", "xformOp", "extent")):
                params[name] = attr.Get(Usd.TimeCode(time))
        visible = UsdGeom.Imageable(prim).ComputeVisibility(
            Usd.TimeCode(time)) != UsdGeom.Tokens.invisible if UsdGeom.Imageable(prim) else True
        return LightParams(prim.GetTypeName(), gf_to_np(self._xf(time).GetLocalToWorldTransform(
            prim)), bool(visible), params)

    # -------------------------------------------------------------- instancing
    def get_instance_transforms(self, path: str, time: float) -> dict[int, np.ndarray]:
        prim = self._prim(path)
        if prim.IsPrototype():
            copies = [self._copies(self._prim(ip), time) for ip in self._native_protos[path]]
            copies = [c for c in copies if len(c)]
            return {0: np.concatenate(copies) if copies else np.zeros((0, 4, 4))}
        return self._point_instances(prim, time)

    def _point_instances(self, prim, time: float) -> dict[int, np.ndarray]:
        """Per-prototype world transforms of a point instancer at ``time``, memoised for that
        time (nested instancing contexts ask for the same instancer once per copy)."""
        key = (prim.GetPath().pathString, time)
        hit = self._pi_memo.get(key)
        if hit is None:
            hit = self._pi_memo[key] = self._compute_point_instances(prim, time)
        return hit

    def _compute_point_instances(self, prim, time: float) -> dict[int, np.ndarray]:
        pi = UsdGeom.PointInstancer(prim)
        tc = Usd.TimeCode(time)
        if UsdGeom.Imageable(prim).ComputeVisibility(tc) == UsdGeom.Tokens.invisible:
            return {}
        n_protos = len(pi.GetPrototypesRel().GetForwardedTargets())
        proto_indices = _vt(pi.GetProtoIndicesAttr().Get(tc), np.int64)
        ids = _vt(pi.GetIdsAttr().Get(tc), np.int64)
        if len(ids) != len(proto_indices):
            ids = np.arange(len(proto_indices))
        xforms = pi.ComputeInstanceTransformsAtTime(tc, tc)
        inst = np.array([np.array(m) for m in xforms], np.float64).reshape(-1, 4, 4)
        inst = np.transpose(inst, (0, 2, 1))
        if len(inst) != len(proto_indices):
            # usd-core applied the mask (inactive ids, and invisibleIds in recent releases):
            # select the surviving instances' attributes the same way.
            mask = np.asarray(pi.ComputeMaskAtTime(tc) or [True] * len(proto_indices), bool)
            if len(mask) == len(proto_indices) and len(inst) == mask.sum():
                proto_indices, ids = proto_indices[mask], ids[mask]
            else:
                self.warn(f"{prim.GetPath()}: instance arrays disagree in length; not drawn")
                return {}
        keep = np.ones(len(proto_indices), bool)
        invisible = _vt(pi.GetInvisibleIdsAttr().Get(tc), np.int64)
        if len(invisible):
            keep &= ~np.isin(ids, invisible)
        bad = (proto_indices < 0) | (proto_indices >= n_protos)
        if bad.any():
            self.warn(f"{prim.GetPath()}: {int(bad.sum())} protoIndices out of range; skipped")
            keep &= ~bad
        finite = np.isfinite(inst).all(axis=(1, 2))
        if not finite.all():
            self.warn(f"{prim.GetPath()}: {int((~finite).sum())} instances with non-finite "
                      f"transforms; skipped")
            keep &= finite
        base = self._copies(prim, time)           # (C,4,4) world transforms of the instancer
        out = {}
        for k in range(n_protos):
            sel = inst[keep & (proto_indices == k)]
            out[k] = (base[:, None] @ sel[None]).reshape(-1, 4, 4)
        return out

    def _copies(self, prim, time: float) -> np.ndarray:
        """World transforms (N,4,4) of every drawn copy of ``prim``."""
        c = self._container(prim)
        xf = self._xf(time)
        if c is None:
            return gf_to_np(xf.GetLocalToWorldTransform(prim))[None]
        kind, owner, k, root = c
        if kind == "native":
            local = gf_to_np(xf.GetLocalToWorldTransform(prim))
            parts = []
            for ip in self._native_protos.get(owner, []):
                inst = self._prim(ip)
                if UsdGeom.Imageable(inst).ComputeVisibility(
                        Usd.TimeCode(time)) == UsdGeom.Tokens.invisible:
                    continue
                parts.append(self._copies(inst, time))
            if not parts:
                return np.zeros((0, 4, 4))
            return np.concatenate(parts) @ local
        rel, _ = xf.ComputeRelativeTransform(prim, root)
        base = self._point_instances(self._prim(owner), time).get(k, np.zeros((0, 4, 4)))
        return base @ gf_to_np(rel)

    # -------------------------------------------------------------- geometry
    def _primvar_network(self, material_path: str):
        """The material's network at the default time, for its primvar needs (connections do
        not animate); cached per material, dropped when the material is edited."""
        cache = self._primvar_needs
        if material_path not in cache:
            if material_path in self._mtlx_materials:
                cache[material_path] = material_reader.read_mtlx_material(
                    material_path, *self._mtlx_materials[material_path])
                return cache[material_path]
            prim = self._prim(material_path)
            cache[material_path] = material_reader.read_material(UsdShade.Material(prim)) \
                if prim and prim.IsA(UsdShade.Material) else None
        return cache[material_path]

    def material_primvars(self, material_path: str | None,
                          mesh_path: str | None = None) -> PrimvarNeeds:
        """What a mesh's vertex data must carry for ``material_path`` and, given the mesh,
        the materials of its materialBind GeomSubsets: the main st set and the generic
        primvar streams their readers read (``hdfx.materials.effect.primvar_needs``)."""
        paths = [material_path] if material_path else []
        prim = self._prim(mesh_path) if mesh_path else None
        if prim and prim.IsA(UsdGeom.Mesh):
            for sub in UsdShade.MaterialBindingAPI(prim).GetMaterialBindSubsets():
                mat, _ = UsdShade.MaterialBindingAPI(sub.GetPrim()).ComputeBoundMaterial(
                    materialPurpose=UsdShade.Tokens.preview)
                if mat and mat.GetPath().pathString not in paths:
                    paths.append(mat.GetPath().pathString)
        networks = [n for n in map(self._primvar_network, paths) if n is not None]
        if not networks:
            return PrimvarNeeds()
        return primvar_needs(networks, warn=self.warn, where=mesh_path or "")

    def get_mesh_geometry(self, path: str, time: float,
                          needs: PrimvarNeeds | None = None) -> MeshGeometry:
        needs = needs or PrimvarNeeds()
        prim = self._prim(path)
        tc = Usd.TimeCode(time)
        if prim.IsA(UsdGeom.BasisCurves) or prim.IsA(UsdGeom.Points):
            return self._curve_geometry(prim, tc, needs)
        if prim.IsA(UsdGeom.Mesh):
            m = UsdGeom.Mesh(prim)
            points = _vt(m.GetPointsAttr().Get(tc), np.float32, (3,))
            counts = _vt(m.GetFaceVertexCountsAttr().Get(tc), np.int32)
            indices = _vt(m.GetFaceVertexIndicesAttr().Get(tc), np.int32)
            holes = _vt(m.GetHoleIndicesAttr().Get(tc), np.int32)
            if not np.isfinite(points).all():
                raise ValueError(f"points contain {int((~np.isfinite(points)).any(1).sum())} "
                                 f"NaN/Inf values")
            topology.validate_topology(counts, indices, len(points))
            skinned = self.skel.is_skinned(path)
            if skinned:
                points = self.skel.skin(path, points, time, self._xf(time))
            flip = m.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded
            ref = self._refiner(path, m, tc, counts, indices, holes, len(points))
            if ref is not None:
                # Subdivision: the refined points by the cached stencils (one sparse product
                # for points and limit positions); the rest of the pipeline sees the refined
                # mesh. Normals: smooth, of the limit-projected refined mesh.
                points, limit = ref.refine_points(points)
                counts, indices, holes = ref.counts, ref.indices, ref.holes
            tri = topology.triangulate(counts, indices, points, hole_indices=holes, flip=flip)
            positions = points[indices] if len(indices) else np.zeros((0, 3), np.float32)
            if ref is not None:
                normals_fv = topology.smooth_normals(limit, counts, indices, flip)[indices]
            elif skinned:
                # authored normals (scheme none) are bind-pose: skinned like the points;
                # otherwise smooth normals of the deformed points
                normals_fv = self._mesh_normals(prim, m, tc, points, counts, indices, tri, flip)
                if self._has_authored_normals(prim, m):
                    normals_fv = self.skel.skin_normals(path, normals_fv, indices, time,
                                                        self._xf(time))
            else:
                normals_fv = self._mesh_normals(prim, m, tc, points, counts, indices, tri, flip)
        else:
            ref = None
            data = self._tessellate(prim, tc)
            counts, indices, points = data.counts, data.indices, data.points
            tri = topology.triangulate(counts, indices, points)
            positions = points[indices]
            normals_fv = data.normals_fv
        colors = np.ones((len(indices), 4), np.float32)
        colors[:, :3] = self._primvar_fv(prim, "displayColor", tc, counts, indices, tri, 3,
                                         (0.5, 0.5, 0.5), ref=ref)
        colors[:, 3:] = self._primvar_fv(prim, "displayOpacity", tc, counts, indices, tri, 1,
                                         (1.0,), ref=ref)
        st = self._primvar_fv(prim, needs.st, tc, counts, indices, tri, 2, needs.st_fallback,
                              ref=ref)
        has_st = bool(UsdGeom.PrimvarsAPI(prim).FindPrimvarWithInheritance(needs.st))
        streams = None
        if needs.streams:
            streams = np.zeros((len(indices), 4 * len(needs.streams)), np.float32)
            for k, stream in enumerate(needs.streams):
                streams[:, 4 * k:4 * k + stream.width] = self._stream_fv(
                    prim, stream, tc, counts, indices, tri, positions, normals_fv, ref=ref)
        tangents = vertex_tangents(positions, normals_fv, st, tri.tri_fv, indices) if has_st \
            else np.zeros((len(indices), 4), np.float32)
        if ref is not None:     # triangles name their base (control) face
            tri = dataclasses.replace(tri, tri_face=ref.parent_face[tri.tri_face].astype(
                tri.tri_face.dtype))
        triangles, tri_face, groups = self._material_groups(
            prim, tri, len(counts) if ref is None else len(ref.base_counts))
        if len(positions):
            extent = np.stack([positions.min(0), positions.max(0)]).astype(np.float64)
        else:
            extent = np.zeros((2, 3))
        return MeshGeometry(positions=np.ascontiguousarray(positions, np.float32),
                            normals=np.ascontiguousarray(normals_fv, np.float32),
                            colors=colors, st=st, tangents=tangents, triangles=triangles,
                            tri_face=tri_face,
                            local_extent=extent, groups=groups, primvars=streams)

    def _curve_geometry(self, prim, tc, needs: PrimvarNeeds) -> MeshGeometry:
        """BasisCurves as ribbons or tubes, Points as spheres (geometry/curves.py), with
        their primvars interpolated by the curves' own stencils."""
        api = UsdGeom.PrimvarsAPI(prim)
        pb = UsdGeom.PointBased(prim)
        points = _vt(pb.GetPointsAttr().Get(tc), np.float32, (3,))
        if not np.isfinite(points).all():
            raise ValueError("points contain NaN/Inf values")

        def pv_values(name):
            pv = api.FindPrimvarWithInheritance(name)
            if pv and pv.HasValue():
                v = pv.ComputeFlattened(tc)
                if v is not None and len(v):
                    return np.asarray(v, np.float64), pv.GetInterpolation()
            return None, None

        def attr_or_pv(name, getter, interp_getter):
            v, interp = pv_values(name)
            if v is None:
                a = getter()
                raw = a.Get(tc) if a else None
                if raw is not None and len(raw):
                    v, interp = np.asarray(raw, np.float64), interp_getter()
            return v, interp

        widths_of = UsdGeom.Curves(prim) if prim.IsA(UsdGeom.Curves) else UsdGeom.Points(prim)
        widths, w_interp = attr_or_pv("widths", widths_of.GetWidthsAttr,
                                      widths_of.GetWidthsInterpolation)
        try:
            if prim.IsA(UsdGeom.Points):
                data = curves.tessellate_points(points, widths, w_interp or "vertex")
            else:
                bc = UsdGeom.BasisCurves(prim)
                counts = _vt(bc.GetCurveVertexCountsAttr().Get(tc), np.int64)
                normals, n_interp = attr_or_pv("normals", bc.GetNormalsAttr,
                                               bc.GetNormalsInterpolation)
                data = curves.tessellate_curves(
                    points, counts, bc.GetTypeAttr().Get() or "cubic",
                    bc.GetBasisAttr().Get() or "bezier", bc.GetWrapAttr().Get() or "nonperiodic",
                    widths, w_interp or "vertex", normals, n_interp or "vertex",
                    steps=6 + 4 * max(self.refine_level, 0))
        except curves.CurveError as exc:
            raise ValueError(str(exc)) from exc
        idx = data.indices
        tri = topology.triangulate(data.counts, idx, data.points)

        def per_fv(name, width, fallback):
            v, interp = pv_values(name)
            if v is not None:
                v = v.reshape(len(v), -1)
                if v.shape[1] == width:
                    try:
                        return data.primvar(v, interp)[idx].astype(np.float32)
                    except curves.CurveError as exc:
                        self.warn(f"{prim.GetPath()}: primvars:{name} ignored: {exc}")
            return None if fallback is None else np.tile(np.asarray(fallback, np.float32),
                                                         (len(idx), 1))

        colors = np.ones((len(idx), 4), np.float32)
        colors[:, :3] = per_fv("displayColor", 3, (0.5, 0.5, 0.5))
        colors[:, 3:] = per_fv("displayOpacity", 1, (1.0,))
        st = per_fv(needs.st, 2, None)
        if st is None:
            st = data.st[idx]
        streams = None
        if needs.streams:
            streams = np.zeros((len(idx), 4 * len(needs.streams)), np.float32)
            for k, stream in enumerate(needs.streams):
                w = stream.width
                got = per_fv(stream.name, w, None)
                if got is None:
                    if stream.name == "points" and w == 3:
                        got = data.points[idx]
                    elif stream.name == "normals" and w == 3:
                        got = data.normals[idx]
                    else:
                        got = np.tile(np.asarray(stream.fallback[:w], np.float32),
                                      (len(idx), 1))
                streams[:, 4 * k:4 * k + w] = got
        positions = data.points[idx]
        extent = np.stack([positions.min(0), positions.max(0)]).astype(np.float64) \
            if len(positions) else np.zeros((2, 3))
        triangles = tri.tri_fv.astype(np.uint32)
        return MeshGeometry(positions=np.ascontiguousarray(positions, np.float32),
                            normals=np.ascontiguousarray(data.normals[idx], np.float32),
                            colors=colors, st=np.ascontiguousarray(st, np.float32),
                            tangents=np.zeros((len(idx), 4), np.float32),
                            triangles=triangles, tri_face=tri.tri_face, local_extent=extent,
                            groups=((None, 0, len(triangles)),), primvars=streams)

    def _stream_fv(self, prim, stream: PrimvarStream, tc, counts, indices, tri, positions,
                   normals_fv, ref=None) -> np.ndarray:
        """One generic primvar stream, face-varying, at the reader's width: the primvar (int
        converted to float; values as authored, object space, no transform), Hydra's
        ``points``/``normals`` for those names when no such primvar is authored (positions,
        and the shading normals), else the reader's fallback with one warning naming the mesh
        and the primvar."""
        w = stream.width
        pv = UsdGeom.PrimvarsAPI(prim).FindPrimvarWithInheritance(stream.name)
        if pv and pv.HasValue():
            return self._primvar_fv(prim, stream.name, tc, counts, indices, tri, w,
                                    stream.fallback[:w], ref=ref)
        if stream.name in ("points", "normals") and w == 3:
            return positions if stream.name == "points" else normals_fv
        self.warn(f"{prim.GetPath()}: has no primvar {stream.name!r} (read by a "
                  f"UsdPrimvarReader_{stream.type}); the reader's fallback "
                  f"{tuple(stream.fallback[:w])} is used")
        return np.tile(np.asarray(stream.fallback[:w], np.float32), (len(indices), 1))

    def _material_groups(self, prim, tri, n_faces):
        """Triangles reordered by GeomSubset (familyName materialBind) material groups."""
        triangles = tri.tri_fv.astype(np.uint32)
        tri_face = tri.tri_face
        subsets = UsdShade.MaterialBindingAPI(prim).GetMaterialBindSubsets() \
            if prim.IsA(UsdGeom.Mesh) else []
        if not subsets:
            return triangles, tri_face, ((None, 0, len(triangles)),)
        face_group = np.full(n_faces, -1, np.int64)    # -1: the mesh's own material
        materials: list[str | None] = []
        for i, sub in enumerate(subsets):
            faces = _vt(sub.GetIndicesAttr().Get(), np.int64)
            faces = faces[(faces >= 0) & (faces < n_faces)]
            taken = face_group[faces] >= 0
            if taken.any():
                self.warn(f"{sub.GetPath()}: {int(taken.sum())} faces already belong to another "
                          f"materialBind subset; the first subset keeps them")
            face_group[faces[~taken]] = i
            mat, _ = UsdShade.MaterialBindingAPI(sub.GetPrim()).ComputeBoundMaterial(
                materialPurpose=UsdShade.Tokens.preview)
            materials.append(mat.GetPath().pathString if mat else None)
        tri_group = face_group[tri_face]
        order = np.argsort(tri_group, kind="stable")
        triangles, tri_face, tri_group = triangles[order], tri_face[order], tri_group[order]
        groups = []
        for g in np.unique(tri_group):
            idx = np.flatnonzero(tri_group == g)
            # None: the mesh's own binding (resolved by the draw items, so a rebinding does
            # not need new geometry).
            groups.append((None if g < 0 else materials[g], int(idx[0]), len(idx)))
        return triangles, tri_face, tuple(groups)

    @staticmethod
    def _has_authored_normals(prim, m) -> bool:
        if m.GetSubdivisionSchemeAttr().Get() != UsdGeom.Tokens.none:
            return False
        pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar("normals")
        return bool((pv and pv.HasAuthoredValue()) or m.GetNormalsAttr().HasAuthoredValue())

    def _mesh_normals(self, prim, m, tc, points, counts, indices, tri, flip) -> np.ndarray:
        """Authored normals when subdivisionScheme is "none" (Storm's rule), else smooth."""
        scheme = m.GetSubdivisionSchemeAttr().Get()
        if scheme == UsdGeom.Tokens.none:
            api = UsdGeom.PrimvarsAPI(prim)
            pv = api.GetPrimvar("normals")
            values, interp, elem = None, None, None
            if pv and pv.HasAuthoredValue():
                values, interp = pv.Get(tc), pv.GetInterpolation()
                elem = _vt(pv.GetIndices(tc), np.int64) if pv.IsIndexed() else None
            elif m.GetNormalsAttr().HasAuthoredValue():
                values, interp = m.GetNormalsAttr().Get(tc), m.GetNormalsInterpolation()
            if values is not None:
                try:
                    n = topology.expand_primvar(_vt(values, np.float32, (3,)), interp, counts,
                                                indices, tri, element_indices=elem)
                    bad = ~np.isfinite(n).all(1) | (np.einsum("ij,ij->i", n, n) < 1e-20)
                    if bad.any():
                        self.warn(f"{prim.GetPath()}: {int(bad.sum())} authored normals are "
                                  f"zero or NaN; replaced by computed ones")
                        smooth = topology.smooth_normals(points, counts, indices, flip)[indices]
                        n[bad] = smooth[bad]
                    n = n / np.linalg.norm(n, axis=1, keepdims=True)
                    return -n if flip else n
                except topology.TopologyError as exc:
                    self.warn(f"{prim.GetPath()}: normals ignored: {exc}")
        if len(indices) == 0:
            return np.zeros((0, 3), np.float32)
        return topology.smooth_normals(points, counts, indices, flip)[indices]

    def _refiner(self, path: str, m: UsdGeom.Mesh, tc, counts, indices, holes,
                 n_points: int) -> subdivision.Refiner | None:
        """The subdivision stencils of a mesh at ``refine_level`` (None: drawn as its cage),
        cached by topology: points-only changes reuse them."""
        scheme = m.GetSubdivisionSchemeAttr().Get() or UsdGeom.Tokens.catmullClark
        if self.refine_level <= 0 or scheme == UsdGeom.Tokens.none or len(counts) == 0:
            return None

        def arr(attr, dtype):
            return _vt(attr.Get(tc), dtype)

        creases = (arr(m.GetCreaseIndicesAttr(), np.int64), arr(m.GetCreaseLengthsAttr(),
                   np.int64), arr(m.GetCreaseSharpnessesAttr(), np.float64))
        corners = (arr(m.GetCornerIndicesAttr(), np.int64),
                   arr(m.GetCornerSharpnessesAttr(), np.float64))
        boundary = m.GetInterpolateBoundaryAttr().Get() or "edgeAndCorner"
        fvar = m.GetFaceVaryingLinearInterpolationAttr().Get() or "cornersPlus1"
        sig = b"|".join([str((scheme, boundary, fvar, self.refine_level, n_points)).encode(),
                         counts.tobytes(), indices.tobytes(), holes.tobytes(),
                         *(a.tobytes() for a in creases + corners)])
        got = self._refiners.get(path)
        if got is not None and got[0] == sig:
            return got[1]
        # meshes of the same topology (referenced copies of an asset) share the stencils
        shared = self._refiners_by_sig.get(sig)
        if shared is not None:
            self._refiners[path] = (sig, shared[0])
            if shared[1]:
                self.warn(f"{path}: not subdivided ({shared[1]}); drawn as its control cage")
            return shared[0]
        problem = ""
        try:
            ref = subdivision.Refiner.build(
                counts, indices, n_points, scheme, self.refine_level, *creases, *corners,
                hole_indices=holes, interpolate_boundary=boundary)
            ref.fvar_mode = fvar
            self.refiner_builds += 1
        except subdivision.SubdivisionError as exc:
            problem = str(exc)
            self.warn(f"{path}: not subdivided ({exc}); drawn as its control cage")
            ref = None
        if len(self._refiners_by_sig) > 256:
            self._refiners_by_sig.clear()
        self._refiners_by_sig[sig] = (ref, problem)
        self._refiners[path] = (sig, ref)
        return ref

    def _primvar_fv(self, prim, name, tc, counts, indices, tri, width, fallback,
                    ref=None) -> np.ndarray:
        n = len(indices)
        api = UsdGeom.PrimvarsAPI(prim)
        pv = api.FindPrimvarWithInheritance(name)
        if pv and pv.HasValue():
            value = pv.Get(tc)
            if value is not None and len(value):
                arr = np.asarray(value, np.float32).reshape(len(value), -1)
                elem = _vt(pv.GetIndices(tc), np.int64) if pv.IsIndexed() else None
                interp = pv.GetInterpolation()
                if ref is not None and arr.shape[1] == width:
                    try:
                        arr, elem = ref.refine_primvar(arr, interp, elem, ref.fvar_mode)
                    except (ValueError, IndexError) as exc:
                        self.warn(f"{prim.GetPath()}: primvars:{name} ignored: {exc}")
                        return np.tile(np.asarray(fallback, np.float32), (n, 1))
                if arr.shape[1] != width:
                    self.warn(f"{prim.GetPath()}: primvars:{name} has {arr.shape[1]} components, "
                              f"expected {width}; ignored")
                else:
                    try:
                        out = topology.expand_primvar(arr, interp, counts, indices, tri,
                                                      element_indices=elem)
                        if not np.isfinite(out).all():
                            self.warn(f"{prim.GetPath()}: primvars:{name} has NaN/Inf values; "
                                      f"replaced by the fallback")
                            out = np.where(np.isfinite(out), out, np.float32(fallback[0]))
                        return out.astype(np.float32)
                    except topology.TopologyError as exc:
                        self.warn(f"{prim.GetPath()}: primvars:{name} ignored: {exc}")
        return np.tile(np.asarray(fallback, np.float32), (n, 1))

    def _tessellate(self, prim, tc):
        t = prim.GetTypeName()

        def get(name, default):
            a = prim.GetAttribute(name)
            v = a.Get(tc) if a else None
            return default if v is None else v

        axis = get("axis", "Z")
        if t == "Sphere":
            return implicit.tessellate_sphere(float(get("radius", 1.0)), axis=axis)
        if t == "Cube":
            return implicit.tessellate_cube(float(get("size", 2.0)))
        if t in ("Cylinder", "Cylinder_1"):
            r = float(get("radius", 1.0))
            rb, rt = (float(get("radiusBottom", r)), float(get("radiusTop", r))) \
                if t == "Cylinder_1" else (r, r)
            return implicit.tessellate_cylinder(rb, rt, float(get("height", 2.0)), axis=axis)
        if t == "Cone":
            return implicit.tessellate_cone(float(get("radius", 1.0)), float(get("height", 2.0)),
                                            axis=axis)
        if t in ("Capsule", "Capsule_1"):
            r = float(get("radius", 0.5))
            rb, rt = (float(get("radiusBottom", r)), float(get("radiusTop", r))) \
                if t == "Capsule_1" else (r, r)
            return implicit.tessellate_capsule(rb, rt, float(get("height", 1.0)), axis=axis)
        if t == "Plane":
            return implicit.tessellate_plane(float(get("width", 2.0)), float(get("length", 2.0)),
                                             axis=axis)
        raise ValueError(f"cannot tessellate {t}")

    # -------------------------------------------------------------- cameras
    def camera_paths(self) -> list[str]:
        return [p.path for p in self.index.prims_of(Camera)]

    def resolve_camera(self, spec: str | None) -> str | None:
        """usdrecord's rule: a path, or a prim name; default main_cam, else the first camera."""
        cams = self.camera_paths()
        if spec:
            if spec.startswith("/"):
                return spec if spec in cams else None
            named = [c for c in cams if c.rsplit("/", 1)[-1] == spec]
            return named[0] if named else None
        named = [c for c in cams if c.rsplit("/", 1)[-1] == "main_cam"]
        if named:
            return named[0]
        return cams[0] if cams else None

    def frame_range(self) -> tuple[float, float]:
        return self.stage.GetStartTimeCode(), self.stage.GetEndTimeCode()

    def render_settings(self, path: str) -> dict | None:
        from pxr import UsdRender

        prim = self._prim(path)
        if not prim or not prim.IsA(UsdRender.Settings):
            return None
        s = UsdRender.Settings(prim)
        cams = s.GetCameraRel().GetForwardedTargets()
        res = s.GetResolutionAttr().Get()
        return {
            "camera": cams[0].pathString if cams else None,
            "resolution": (int(res[0]), int(res[1])) if res is not None else None,
            "aspectRatioConformPolicy": s.GetAspectRatioConformPolicyAttr().Get(),
            "pixelAspectRatio": s.GetPixelAspectRatioAttr().Get(),
        }
