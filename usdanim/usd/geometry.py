"""Extents and normals authored the way OpenUSD and its validators compute them.

Every ``extent`` we author is ``UsdGeom.Boundable.ComputeExtentFromPlugins`` at that time
code: for a mesh the points' box, for curves and points the box padded by half of each
width, for a SkelRoot UsdSkel's own per-time bound (the skeleton's joints padded by the
skinned points' reach, :func:`author_skel_root_extent`). So a client that checks or trusts
extents (NVIDIA's ``ExtentsChecker``, Hydra's culling) sees what OpenUSD would compute.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

__all__ = [
    "vertex_normals",
    "set_computed_extent",
    "author_skel_root_extent",
    "JointValues",
    "skel_space_transforms",
]


class JointValues(NamedTuple):
    """A SkelAnimation's values as authored, at each of T times, in its skeleton's joint order.

    Attributes
    ----------
    translations : (T, J, 3) float32
        Joint-local translations (the stage's units).
    rotations : (T, J, 4) float32
        Joint-local rotations as ``(x, y, z, w)`` rows (``Gf.Quatf``'s memory layout), as
        authored (UsdSkel does not renormalise them).
    scales : (J, 3) float16
        Joint-local scales, the same at every time.
    """

    translations: np.ndarray
    rotations: np.ndarray
    scales: np.ndarray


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


def author_skel_root_extent(
    root: UsdSkel.Root, times: Iterable[float], *, joint_values: JointValues | None = None
) -> np.ndarray:
    """Author the SkelRoot's extent at every one of ``times``, and at the default time.

    Each time sample is UsdSkel's bound at that time (``ComputeExtentFromPlugins`` on the
    SkelRoot: the joints padded by the skinned points' reach); the default value is their
    union, a box for the whole take. Authored at the current edit target (inside a
    variant, say). Returns the (T, 2, 3) extents at ``times``.

    ``joint_values``: the values the skeleton's animation holds at ``times`` (what
    :func:`usdanim.usd.anim.define_skel_animation` authored), in the skeleton's joint
    order; with them the joints' skeleton-space transforms at every time are computed
    in one vectorised pass (:func:`skel_space_transforms`) instead of one UsdSkel query
    per time. Either way the result is checked against UsdSkel (below).
    """
    times = [float(t) for t in times]
    boundable = UsdGeom.Boundable(root)
    attr = boundable.CreateExtentAttr()
    boxes = _skel_root_extents(root, times, joint_values)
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


def _skel_root_extents(
    root: UsdSkel.Root, times: list[float], joint_values: JointValues | None
) -> np.ndarray | None:
    """(T, 2, 3) float32: the SkelRoot extent plugin's values at ``times`` from one
    UsdSkel.Cache, or None (then the plugin itself is called per time).

    The plugin (OpenUSD's ``usdSkel/root.cpp``) populates a new cache on every call
    (about a millisecond), then bounds the skeleton-space joint transforms at the time,
    padded by the skinning targets' ``ComputeExtentsPadding`` of the rest pose, through
    the skeleton's transform relative to the root; a root with no skinned prim gets its
    skeleton's joints' box. Here that is done for the simple case - one skeleton, a
    rest pose and transforms that do not vary - and checked against the plugin at the
    first, middle and last time: any difference, and the plugin is used throughout.
    The joint transforms are :func:`skel_space_transforms` of ``joint_values`` when
    given (checked against ``SkeletonQuery.ComputeJointSkelTransforms`` at those three
    times, bit for bit; any difference, and the query is used at every time).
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
    checked = sorted({0, len(times) // 2, len(times) - 1})
    boxes = None
    if joint_values is not None:
        boxes = _bulk_joint_boxes(query, times, checked, joint_values, padding, to_root)
    if boxes is None:
        ranges = []
        for t in times:
            xforms = query.ComputeJointSkelTransforms(Usd.TimeCode(t))
            if xforms is None or not len(xforms):
                return None
            ranges.append(UsdSkel.ComputeJointsExtent(xforms, padding, to_root))
        boxes = np.array([(r.GetMin(), r.GetMax()) for r in ranges], dtype=np.float32)
    boundable = UsdGeom.Boundable(root)
    for i in checked:
        theirs = UsdGeom.Boundable.ComputeExtentFromPlugins(boundable, Usd.TimeCode(times[i]))
        if theirs is None or not _same_bits(np.asarray(theirs, dtype=np.float32), boxes[i]):
            return None
    return boxes


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal bit for bit (so -0.0 differs from 0.0, as in the written file)."""
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _bulk_joint_boxes(
    query: UsdSkel.SkeletonQuery,
    times: list[float],
    checked: list[int],
    values: JointValues,
    padding: float,
    to_root: Gf.Matrix4d,
) -> np.ndarray | None:
    """(T, 2, 3) float32 ``UsdSkel.ComputeJointsExtent`` of the skeleton-space joint
    transforms of ``values`` at every time, or None when ``values`` are not what the
    query computes from (not one per joint and time, an animation whose joint order is
    not the skeleton's, a difference at one of the ``checked`` times)."""
    topology = query.GetTopology()
    anim = query.GetAnimQuery()
    n = len(topology)
    if not anim or not query.GetMapper().IsIdentity():
        return None
    if (
        values.translations.shape != (len(times), n, 3)
        or values.rotations.shape != (len(times), n, 4)
        or values.scales.shape != (n, 3)
    ):
        return None
    parents = np.asarray(topology.GetParentIndices(), dtype=np.int64)
    m = np.array(to_root, dtype=np.float64).reshape(4, 4)
    pad = np.float32(padding)
    boxes = np.empty((len(times), 2, 3), dtype=np.float32)
    # a few thousand times at a time: the working arrays stay a few megabytes, reused
    for t0 in range(0, len(times), _TIMES_PER_PASS):
        t1 = min(t0 + _TIMES_PER_PASS, len(times))
        part = JointValues(values.translations[t0:t1], values.rotations[t0:t1], values.scales)
        rs, tr = _skel_space_planar(parents, part)
        for i in (i for i in checked if t0 <= i < t1):
            theirs = np.asarray(query.ComputeJointSkelTransforms(Usd.TimeCode(times[i])))
            mine = np.zeros((n, 4, 4))
            mine[:, :3, :3], mine[:, 3, :3] = rs[..., i - t0], tr[..., i - t0]
            mine[:, 3, 3] = 1.0
            if not _same_bits(np.ascontiguousarray(theirs, dtype=np.float64), mine):
                return None
        # UsdSkelComputeJointsExtent: GfVec3f(translation), to_root.TransformAffine (double,
        # summed left to right, then float), a GfRange3f of them, minus/plus the padding
        p0, p1, p2 = (tr[:, k].astype(np.float32).astype(np.float64) for k in range(3))
        for j in range(3):
            points = (p0 * m[0, j] + p1 * m[1, j] + p2 * m[2, j] + m[3, j]).astype(np.float32)
            boxes[t0:t1, 0, j] = points.min(axis=0) - pad
            boxes[t0:t1, 1, j] = points.max(axis=0) + pad
    return boxes


#: Times per pass of :func:`_bulk_joint_boxes` (each pass's arrays: ~100 KB per joint).
_TIMES_PER_PASS = 1024


def skel_space_transforms(
    parents: np.ndarray, values: JointValues
) -> tuple[np.ndarray, np.ndarray]:
    """The skeleton-space joint transforms UsdSkel computes from ``values`` at every time.

    ``parents`` (J,): each joint's parent index, -1 for a root, parents before children
    (``UsdSkel.Topology``'s order). Returns ``(rotate_scale, translate)``, (T, J, 3, 3)
    and (T, J, 3) float64: the upper 3x3 block and the last row of each row-vector
    ``Gf.Matrix4d`` of ``SkeletonQuery.ComputeJointSkelTransforms`` at that time (the
    last column is (0, 0, 0, 1)); units those of ``values``.

    OpenUSD's arithmetic is repeated operation by operation, in the same precision and
    order, so the result is the same bit for bit (``_bulk_joint_boxes`` checks it):
    ``UsdSkelMakeTransform`` (``GfMatrix3f(GfQuatf)``: products and sums of the
    quaternion in float, ``1 - 2 s`` / ``2 s`` in double, stored as float; each row times
    the half scale in float) and ``UsdSkelConcatJointTransforms`` (joint local x parent's
    skeleton-space matrix, each ``GfMatrix4d`` entry summed left to right over its four
    terms, zero terms included: they decide the sign of a zero). numpy's element-wise
    float32/float64 operations are IEEE ones, never fused.
    """
    rs, tr = _skel_space_planar(parents, values)
    return rs.transpose(3, 0, 1, 2), tr.transpose(2, 0, 1)


def _skel_space_planar(parents: np.ndarray, values: JointValues) -> tuple[np.ndarray, np.ndarray]:
    """:func:`skel_space_transforms` as (J, 3, 3, T) and (J, 3, T) float64 (time last, so
    every product below runs over long contiguous rows), filled level by level: the
    roots, then their children, and so on."""
    parents = np.asarray(parents, dtype=np.int64)
    depth = np.zeros(len(parents), dtype=np.int64)
    for j, p in enumerate(parents):
        if p >= j:
            raise ValueError("parents must come before their children")
        depth[j] = 0 if p < 0 else depth[p] + 1
    q = np.ascontiguousarray(np.asarray(values.rotations, dtype=np.float32).transpose(1, 2, 0))
    t = np.ascontiguousarray(np.asarray(values.translations, dtype=np.float32).transpose(1, 2, 0))
    scale = np.asarray(values.scales).astype(np.float32)
    n_joints, _, n_times = q.shape
    rs = np.empty((n_joints, 3, 3, n_times))
    tr = np.empty((n_joints, 3, n_times))
    for level in range(int(depth.max(initial=-1)) + 1):
        joints = np.flatnonzero(depth == level)
        a = _local_rotate_scale(q[joints], scale[joints])  # (n, 3, 3, T)
        a_t = t[joints].astype(np.float64)  # (n, 3, T)
        if level == 0:
            rs[joints], tr[joints] = a, a_t
            continue
        b, b_t = rs[parents[joints]], tr[parents[joints]]
        # rows 0-2: a[i][0] b[0][j] + a[i][1] b[1][j] + a[i][2] b[2][j] + 0 b[3][j]
        rs[joints] = (
            a[:, :, 0, None] * b[:, None, 0]
            + a[:, :, 1, None] * b[:, None, 1]
            + a[:, :, 2, None] * b[:, None, 2]
            + (0.0 * b_t)[:, None]
        )
        # row 3: t0 b[0][j] + t1 b[1][j] + t2 b[2][j] + 1 b[3][j]
        tr[joints] = (
            a_t[:, 0, None] * b[:, 0] + a_t[:, 1, None] * b[:, 1] + a_t[:, 2, None] * b[:, 2] + b_t
        )
    return rs, tr


def _local_rotate_scale(q: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """The upper 3x3 of ``UsdSkelMakeTransform`` of (n, 4, T) float32 quaternions
    (x, y, z, w) and (n, 3) float32 scales: (n, 3, 3, T) float64."""
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]

    def one_minus_twice(a: np.ndarray) -> np.ndarray:
        return (1.0 - 2.0 * a.astype(np.float64)).astype(np.float32)

    def twice(a: np.ndarray) -> np.ndarray:
        return (2.0 * a.astype(np.float64)).astype(np.float32)

    rot = np.stack(
        [
            np.stack(
                [one_minus_twice(y * y + z * z), twice(x * y + z * w), twice(z * x - y * w)], 1
            ),
            np.stack(
                [twice(x * y - z * w), one_minus_twice(z * z + x * x), twice(y * z + x * w)], 1
            ),
            np.stack(
                [twice(z * x + y * w), twice(y * z - x * w), one_minus_twice(y * y + x * x)], 1
            ),
        ],
        1,
    )  # (n, 3, 3, T) float32
    return (rot * scale[:, :, None, None]).astype(np.float64)  # each row times its scale, in float
