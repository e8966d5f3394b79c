"""What OpenUSD itself computes from a UsdSkel file, for tests (no usdanim code).

Joint world positions come from ``UsdSkel.Cache`` + ``SkeletonQuery.
ComputeJointWorldTransforms`` with a ``UsdGeom.XformCache`` at each time, so
the Skeleton prim's own transform and its ancestors' are included.
"""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

__all__ = ["skeleton_query", "world_positions", "joint_names", "frame_strides"]


def skeleton_query(stage: Usd.Stage, path: str | None = None) -> UsdSkel.SkeletonQuery:
    """The query of the Skeleton at ``path`` (default: the first Skeleton of the stage)."""
    if path is None:
        path = next(p.GetPath() for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton))
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(path))
    cache = UsdSkel.Cache()
    for prim in stage.Traverse():
        if prim.IsA(UsdSkel.Root):
            cache.Populate(UsdSkel.Root(prim), Usd.PrimDefaultPredicate)
    query = cache.GetSkelQuery(skel)
    assert query, f"OpenUSD cannot build a SkeletonQuery for {path}"
    return query


def world_positions(query: UsdSkel.SkeletonQuery, times) -> np.ndarray:
    """(T, J, 3) joint world positions at each time code, in stage units."""
    out = []
    for t in times:
        code = Usd.TimeCode(float(t))
        xf = UsdGeom.XformCache(code)
        mats = query.ComputeJointWorldTransforms(xf)  # evaluated at the cache's time
        out.append(np.array(mats, dtype=np.float64).reshape(-1, 4, 4)[:, 3, :3])
    return np.array(out)


def joint_names(stage: Usd.Stage, query: UsdSkel.SkeletonQuery) -> list[str]:
    """The original joint names usdanim stores (``usdanim:originalJointNames``)."""
    attr = query.GetPrim().GetAttribute("usdanim:originalJointNames")
    return list(attr.Get())


def frame_strides(n_frames: int, *, every: int = 10, full_below: int = 600) -> np.ndarray:
    """All frames of short takes; every ``every``-th plus the last of long ones."""
    if n_frames <= full_below:
        return np.arange(n_frames)
    return np.unique(np.append(np.arange(0, n_frames, every), n_frames - 1))
