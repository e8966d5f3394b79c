"""Extents and normals authored the way OpenUSD and its validators compute them.

Every ``extent`` we author is ``UsdGeom.Boundable.ComputeExtentFromPlugins`` at that time
code: for a mesh the points' box, for curves and points the box padded by half of each
width, for a SkelRoot UsdSkel's own per-time bound (the skeleton's joints padded by the
skinned points' reach, :func:`author_skel_root_extent`). So a client that checks or trusts
extents (NVIDIA's ``ExtentsChecker``, Hydra's culling) sees what OpenUSD would compute.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel, Vt

__all__ = ["vertex_normals", "set_computed_extent", "author_skel_root_extent"]


def vertex_normals(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) float64 unit vertex normals of a triangle mesh, area weighted.

    ``points`` (V, 3) any units; ``faces`` (F, 3) counter-clockwise seen from outside
    (USD's rightHanded orientation). A vertex on no face, or whose faces cancel, gets +y.
    """
    p = np.asarray(points, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    out = np.zeros_like(p)
    if len(f):
        a, b, c = p[f[:, 0]], p[f[:, 1]], p[f[:, 2]]
        area_normal = np.cross(b - a, c - a)  # length = twice the area
        for k in range(3):
            np.add.at(out, f[:, k], area_normal)
    length = np.linalg.norm(out, axis=-1, keepdims=True)
    ok = length[:, 0] > 1e-30
    out[ok] /= length[ok]
    out[~ok] = (0.0, 1.0, 0.0)
    return out


def set_computed_extent(
    prim: Usd.Prim | UsdGeom.Boundable, time: Usd.TimeCode | float | None = None
) -> Vt.Vec3fArray:
    """Author (and return) ``prim``'s extent at ``time`` (default: the default time) as OpenUSD
    computes it.

    Raises ValueError when OpenUSD computes none (a Points prim with constant widths, say).
    """
    boundable = UsdGeom.Boundable(prim)
    if time is None:
        code = Usd.TimeCode.Default()
    else:
        code = time if isinstance(time, Usd.TimeCode) else Usd.TimeCode(float(time))
    extent = UsdGeom.Boundable.ComputeExtentFromPlugins(boundable, code)
    if extent is None or len(extent) != 2:
        raise ValueError(f"OpenUSD computes no extent for {boundable.GetPath()}")
    if not np.all(np.isfinite(np.asarray(extent, dtype=np.float64))):
        raise ValueError(f"the extent of {boundable.GetPath()} is not finite")
    boundable.CreateExtentAttr().Set(extent, code)
    return extent


def author_skel_root_extent(root: UsdSkel.Root, times: Iterable[float]) -> np.ndarray:
    """Author the SkelRoot's extent at every one of ``times``, and at the default time.

    Each time sample is UsdSkel's bound at that time (``ComputeExtentFromPlugins`` on the
    SkelRoot: the joints padded by the skinned points' reach); the default value is their
    union, a box for the whole take. Authored at the current edit target (inside a
    variant, say). Returns the (T, 2, 3) extents at ``times``.
    """
    times = [float(t) for t in times]
    boundable = UsdGeom.Boundable(root)
    attr = boundable.CreateExtentAttr()
    boxes = _skel_root_extents(root, times)
    if boxes is None:  # the plugin itself at every time
        boxes = np.empty((len(times), 2, 3), np.float32)
        for i, t in enumerate(times):
            extent = UsdGeom.Boundable.ComputeExtentFromPlugins(boundable, Usd.TimeCode(t))
            if extent is None or len(extent) != 2:
                raise ValueError(f"OpenUSD computes no extent for {boundable.GetPath()}")
            boxes[i] = np.asarray(extent, dtype=np.float32)
    if not np.isfinite(boxes).all():
        raise ValueError(f"the extent of {boundable.GetPath()} is not finite")
    target = root.GetPrim().GetStage().GetEditTarget()
    if target.GetMapFunction().timeOffset.IsIdentity():  # samples straight into the layer
        layer, spec = target.GetLayer(), target.MapToSpecPath(attr.GetPath())
        with Sdf.ChangeBlock():
            for t, box in zip(times, boxes, strict=True):
                layer.SetTimeSample(spec, t, Vt.Vec3fArray.FromNumpy(box))
    else:
        for t, box in zip(times, boxes, strict=True):
            attr.Set(Vt.Vec3fArray.FromNumpy(box), Usd.TimeCode(t))
    boxes = boxes.astype(np.float64)
    if len(boxes):
        union = np.stack([boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)]).astype(np.float32)
        attr.Set(Vt.Vec3fArray.FromNumpy(union))
    return boxes


def _skel_root_extents(root: UsdSkel.Root, times: list[float]) -> np.ndarray | None:
    """(T, 2, 3) float32: the SkelRoot extent plugin's values at ``times`` from one
    UsdSkel.Cache, or None (then the plugin itself is called per time).

    The plugin (OpenUSD's ``usdSkel/root.cpp``) populates a new cache on every call
    (about a millisecond), then bounds the skeleton-space joint transforms at the time,
    padded by the skinning targets' ``ComputeExtentsPadding`` of the rest pose, through
    the skeleton's transform relative to the root; a root with no skinned prim gets its
    skeleton's joints' box. Here that is done for the simple case - one skeleton, a
    rest pose and transforms that do not vary - and checked against the plugin at the
    first, middle and last time: any difference, and the plugin is used throughout.
    """
    if not times:
        return None
    cache = UsdSkel.Cache()
    traversal = Usd.TraverseInstanceProxies()
    cache.Populate(root, traversal)
    bindings = cache.ComputeSkelBindings(root, traversal)
    if len(bindings) == 1:
        skeleton, targets = bindings[0].GetSkeleton(), list(bindings[0].GetSkinningTargets())
    elif not bindings:
        skeletons = [p for p in Usd.PrimRange(root.GetPrim(), traversal) if p.IsA(UsdSkel.Skeleton)]
        if len(skeletons) != 1:
            return None
        skeleton, targets = UsdSkel.Skeleton(skeletons[0]), []
    else:
        return None
    query = cache.GetSkelQuery(skeleton)
    if not query or skeleton.GetRestTransformsAttr().ValueMightBeTimeVarying():
        return None
    prim = skeleton.GetPrim()
    while prim and prim != root.GetPrim():
        if prim.IsA(UsdGeom.Xformable) and UsdGeom.Xformable(prim).TransformMightBeTimeVarying():
            return None
        prim = prim.GetParent()
    to_root, reset = UsdGeom.XformCache().ComputeRelativeTransform(
        skeleton.GetPrim(), root.GetPrim()
    )
    rest = query.ComputeJointSkelTransforms(Usd.TimeCode.Default(), True)
    if reset or rest is None:
        return None
    padding = 0.0
    for target in targets:
        reach = target.ComputeExtentsPadding(rest, UsdGeom.Boundable(target.GetPrim()))
        padding = max(padding, reach)
    ranges = []
    for t in times:
        xforms = query.ComputeJointSkelTransforms(Usd.TimeCode(t))
        if xforms is None or not len(xforms):
            return None
        ranges.append(UsdSkel.ComputeJointsExtent(xforms, padding, to_root))
    boxes = np.array([(r.GetMin(), r.GetMax()) for r in ranges], dtype=np.float32)
    boundable = UsdGeom.Boundable(root)
    for i in sorted({0, len(times) // 2, len(times) - 1}):
        theirs = UsdGeom.Boundable.ComputeExtentFromPlugins(boundable, Usd.TimeCode(times[i]))
        if theirs is None or not np.array_equal(np.asarray(theirs, dtype=np.float32), boxes[i]):
            return None
    return boxes
