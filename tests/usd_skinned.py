"""OpenUSD's own skinning of a stage's meshes, for the interop tests (no usdanim code).

:func:`skinned_points` poses every skinned mesh through ``UsdSkel.Cache`` ->
``SkeletonQuery.ComputeSkinningTransforms`` -> ``SkinningQuery.ComputeSkinnedPoints``
(then the skeleton's world transform), and reads the points of an unskinned mesh (a
point cache) as they are at that time, so the result is the mesh in world space at
each time code, stage units.
"""

from __future__ import annotations

import numpy as np
from pxr import Gf, Usd, UsdGeom, UsdSkel

__all__ = ["skinned_points", "skinned_meshes"]


def skinned_meshes(stage: Usd.Stage) -> list[str]:
    """Paths of the default-purpose meshes of ``stage`` (skinned or not), sorted."""
    out = []
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            purpose = UsdGeom.Imageable(prim).ComputePurpose()
            if purpose in (UsdGeom.Tokens.default_, UsdGeom.Tokens.render):
                out.append(str(prim.GetPath()))
    return sorted(out)


def skinned_points(stage: Usd.Stage, mesh_path: str, times) -> np.ndarray:
    """(T, V, 3) world-space points of the mesh at ``mesh_path`` at each time code."""
    prim = stage.GetPrimAtPath(mesh_path)
    mesh = UsdGeom.Mesh(prim)
    cache = UsdSkel.Cache()
    root = prim.GetParent()
    while root and not root.IsPseudoRoot() and not root.IsA(UsdSkel.Root):
        root = root.GetParent()
    skinning = None
    if root and root.IsA(UsdSkel.Root):
        cache.Populate(UsdSkel.Root(root), Usd.PrimDefaultPredicate)
        skinning = cache.GetSkinningQuery(prim)
    out = []
    for t in times:
        code = Usd.TimeCode(float(t))
        xf = UsdGeom.XformCache(code)
        points = mesh.GetPointsAttr().Get(code)
        if skinning and skinning.HasJointInfluences():
            skel = UsdSkel.BindingAPI(prim).GetInheritedSkeleton()
            query = cache.GetSkelQuery(skel)
            xforms = query.ComputeSkinningTransforms(code)
            points = type(points)(points)  # a copy, skinned in place
            assert skinning.ComputeSkinnedPoints(xforms, points, code)
            to_world = xf.GetLocalToWorldTransform(skel.GetPrim())
        else:
            to_world = xf.GetLocalToWorldTransform(prim)
        pts = np.array(points, dtype=np.float64)
        m = np.array(Gf.Matrix4d(to_world), dtype=np.float64)
        out.append(pts @ m[:3, :3] + m[3, :3])
    return np.array(out)
