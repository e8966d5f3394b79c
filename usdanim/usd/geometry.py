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
from pxr import Usd, UsdGeom, UsdSkel, Vt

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
    boxes = np.array(
        [np.asarray(set_computed_extent(root, float(t)), dtype=np.float64) for t in times]
    ).reshape(-1, 2, 3)
    if len(boxes):
        union = np.stack([boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)]).astype(np.float32)
        UsdGeom.Boundable(root).CreateExtentAttr().Set(Vt.Vec3fArray.FromNumpy(union))
    return boxes
