"""UsdSkel for the scene delegate, through usd-core's own ``UsdSkel.Cache``: which meshes a
skeleton deforms, and their points per time.

Per skinned mesh and time (``SkelAdapter.skin``):

1. blend shapes: the animation's ``blendShapeWeights`` remapped to the mesh's
   ``skel:blendShapes`` order, ``UsdSkel.BlendShapeQuery.ComputeSubShapeWeights`` (in-betweens
   included) and ``ComputeDeformedPoints``;
2. skinning: ``SkeletonQuery.ComputeSkinningTransforms`` and
   ``SkinningQuery.ComputeSkinnedPoints`` (linear blend or dual quaternion as the mesh's
   ``skel:skinningMethod`` says; ``skel:joints`` subsets and ``skel:geomBindTransform``
   handled by the query), or for a rigidly bound mesh (constant joint influences)
   ``ComputeSkinnedTransform`` applied to the points;
3. the result, in skeleton space, is brought into the mesh's local space with
   skelLocalToWorld * inverse(meshLocalToWorld) - what ``UsdSkel.BakeSkinning`` writes - so
   the mesh keeps its own transform in the render index.

The skinned points then go through the usual mesh path (subdivision, normals computed from
the deformed points, bounds for culling and framing from them).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel, Vt


@dataclass
class _Bound:
    skel: UsdSkel.SkeletonQuery
    skinning: UsdSkel.SkinningQuery
    blend: UsdSkel.BlendShapeQuery | None
    blend_static: tuple | None          # (point indices, sub-shape offsets), per topology
    skel_path: str


class SkelAdapter:
    """The skinned meshes under the stage's SkelRoots (``add_root`` as populate meets them)."""

    def __init__(self, warn) -> None:
        self.cache = UsdSkel.Cache()
        self.bound: dict[str, _Bound] = {}
        self.warn = warn

    def add_root(self, prim: Usd.Prim) -> None:
        root = UsdSkel.Root(prim)
        pred = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
        self.cache.Populate(root, pred)
        for binding in self.cache.ComputeSkelBindings(root, pred):
            skel = binding.GetSkeleton()
            query = self.cache.GetSkelQuery(skel)
            if not query:
                self.warn(f"{skel.GetPath()}: invalid skeleton; its meshes are not skinned")
                continue
            for sq in binding.GetSkinningTargets():
                p = sq.GetPrim()
                if not p.IsA(UsdGeom.Mesh):
                    continue
                blend = None
                static = None
                if sq.HasBlendShapes():
                    blend = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(p))
                    if blend.GetNumBlendShapes() == 0:
                        blend = None
                    else:
                        static = (blend.ComputeBlendShapePointIndices(),
                                  blend.ComputeSubShapePointOffsets())
                if not sq.HasJointInfluences() and blend is None:
                    continue
                self.bound[p.GetPath().pathString] = _Bound(query, sq, blend, static,
                                                            skel.GetPath().pathString)

    def is_skinned(self, path: str) -> bool:
        return path in self.bound

    def might_vary(self, path: str, xform_varies) -> bool:
        """Whether the mesh's skinned points may change over time: animated joints or blend
        shape weights, or a moving skeleton (its world transform relative to the mesh)."""
        b = self.bound[path]
        anim = b.skel.GetAnimQuery()
        if anim and (anim.JointTransformsMightBeTimeVarying()
                     or anim.BlendShapeWeightsMightBeTimeVarying()):
            return True
        if b.skinning.GetGeomBindTransformAttr().ValueMightBeTimeVarying():
            return True
        stage = b.skel.GetPrim().GetStage()
        return bool(xform_varies(stage.GetPrimAtPath(b.skel_path))
                    or xform_varies(b.skinning.GetPrim()))

    def skin(self, path: str, points: np.ndarray, time: float,
             xf_cache: UsdGeom.XformCache) -> np.ndarray:
        """The mesh's points deformed at ``time``, in the mesh's local space (float32)."""
        b = self.bound[path]
        tc = Usd.TimeCode(time)
        pts = Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(points, np.float32))
        anim = b.skel.GetAnimQuery()
        if b.blend is not None and anim:
            weights = anim.ComputeBlendShapeWeights(tc)
            mapper = b.skinning.GetBlendShapeMapper()
            if mapper is not None and weights is not None and not mapper.IsNull():
                weights = mapper.Remap(weights)
            if weights is not None and len(weights):
                sub_w, bs_idx, sub_idx = b.blend.ComputeSubShapeWeights(weights)
                b.blend.ComputeDeformedPoints(sub_w, bs_idx, sub_idx, b.blend_static[0],
                                              b.blend_static[1], pts)
        if not b.skinning.HasJointInfluences():      # blend shapes only: mesh space
            return np.asarray(pts, np.float32).copy()
        xforms = b.skel.ComputeSkinningTransforms(tc)
        if xforms is None:
            self.warn(f"{path}: skeleton {b.skel_path} gives no skinning transforms; "
                      f"drawn unskinned")
            return np.asarray(pts, np.float32).copy()
        if b.skinning.IsRigidlyDeformed():
            m = np.array(b.skinning.ComputeSkinnedTransform(xforms, tc), np.float64)
            p = np.asarray(pts, np.float64)
            pts = Vt.Vec3fArray.FromNumpy((p @ m[:3, :3] + m[3, :3]).astype(np.float32))
        elif not b.skinning.ComputeSkinnedPoints(xforms, pts, tc):
            self.warn(f"{path}: skinning failed (joint influences do not match the points); "
                      f"drawn unskinned")
            return np.asarray(points, np.float32).copy()
        skel_prim = b.skel.GetPrim()
        to_local = (xf_cache.GetLocalToWorldTransform(skel_prim)
                    * xf_cache.GetLocalToWorldTransform(b.skinning.GetPrim()).GetInverse())
        m = np.array(to_local, np.float64)
        p = np.asarray(pts, np.float64)
        return (p @ m[:3, :3] + m[3, :3]).astype(np.float32)

    def skin_normals(self, path: str, normals_fv: np.ndarray, point_of_fv: np.ndarray,
                     time: float, xf_cache: UsdGeom.XformCache) -> np.ndarray:
        """Authored (bind-pose) normals, one per face-vertex, skinned as UsdSkel skins them
        (``UsdSkelSkinNormalsLBS``): the weighted sum of the normal through the inverse
        transpose of each joint's skinning transform, after skel:geomBindTransform's; rigid
        bindings through the skinned transform; then into the mesh's space. Dual-quaternion
        meshes take the same linear blend (an approximation for their normals)."""
        b = self.bound[path]
        if not b.skinning.HasJointInfluences():
            return normals_fv
        tc = Usd.TimeCode(time)
        xforms = b.skel.ComputeSkinningTransforms(tc)
        if xforms is None:
            return normals_fv
        def inv_t(m):   # row vectors: p' = p A  ->  n' = n (A^-1)^T
            return np.swapaxes(np.linalg.inv(m), -1, -2)

        to_local = (xf_cache.GetLocalToWorldTransform(b.skel.GetPrim())
                    * xf_cache.GetLocalToWorldTransform(b.skinning.GetPrim()).GetInverse())
        local_t = inv_t(np.array(to_local, np.float64)[:3, :3])
        n = np.asarray(normals_fv, np.float64)
        if b.skinning.IsRigidlyDeformed():
            m = np.array(b.skinning.ComputeSkinnedTransform(xforms, tc), np.float64)[:3, :3]
            n = n @ inv_t(m) @ local_t
        else:
            # UsdSkel's rule: the weighted sum of the normal through each joint's inverse
            # transpose, after the geomBindTransform's
            x = np.array(xforms, np.float64)[:, :3, :3]
            order = b.skinning.GetJointOrder()
            if order:
                skel_order = {j: i for i, j in enumerate(b.skel.GetJointOrder())}
                x = x[[skel_order.get(j, 0) for j in order]]
            idx, w = b.skinning.ComputeJointInfluences(tc)
            k = b.skinning.GetNumInfluencesPerComponent()
            idx = np.asarray(idx, np.int64).reshape(-1, k)[point_of_fv]
            w = np.asarray(w, np.float64).reshape(-1, k)[point_of_fv]
            g = np.array(b.skinning.GetGeomBindTransform(tc), np.float64)[:3, :3]
            blend = np.einsum("pk,pkij->pij", w, inv_t(x)[np.clip(idx, 0, len(x) - 1)])
            n = np.einsum("pi,pij->pj", n @ inv_t(g), blend) @ local_t
        length = np.linalg.norm(n, axis=1, keepdims=True)
        return (n / np.where(length > 1e-20, length, 1.0)).astype(np.float32)
