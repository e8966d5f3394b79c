"""Linear blend skinning (LBS) on numpy arrays, as UsdSkel evaluates it.

A vertex ``p`` (bind pose, world/skeleton space) influenced by joints ``j_k``
with weights ``w_k`` goes to

    p' = Σ_k w_k · [p, 1] @ S[j_k],   S = inverse(bind_world) @ posed_world

(USD row-vector matrices, see :mod:`usdanim.skeleton`). This is UsdSkel's
``UsdSkelSkinPointsLBS`` with the geomBindTransform already applied to ``p``.

Arithmetic is float64 unless ``dtype=np.float32`` is asked for (about twice as
fast, ~1e-7 relative error, enough for the raster). The work is accumulated
per influence slot: K gathers of (V, 4, 3) matrices, no (V, J) dense weights.
"""

from __future__ import annotations

import numpy as np

__all__ = ["skinning_matrices", "skin_points", "skin_frames"]


def skinning_matrices(bind_world: np.ndarray, posed_world: np.ndarray) -> np.ndarray:
    """``inverse(bind_world) @ posed_world``.

    Parameters
    ----------
    bind_world : (J, 4, 4) float64
        Joint world transforms at bind time.
    posed_world : (J, 4, 4) or (T, J, 4, 4) float64
        Joint world transforms of the pose(s).

    Returns
    -------
    (J, 4, 4) or (T, J, 4, 4) float64
    """
    inv_bind = np.linalg.inv(np.asarray(bind_world, dtype=np.float64))
    return inv_bind @ np.asarray(posed_world, dtype=np.float64)


def skin_points(
    points: np.ndarray,
    joint_indices: np.ndarray,
    joint_weights: np.ndarray,
    skinning: np.ndarray,
    *,
    dtype: type = np.float64,
) -> np.ndarray:
    """Skin (V, 3) points with (J, 4, 4) skinning matrices (row vectors).

    Parameters
    ----------
    points : (V, 3)
        Bind-pose points.
    joint_indices : (V, K) int
    joint_weights : (V, K) float
        Need not be normalised (UsdSkel does not renormalise either).
    skinning : (J, 4, 4) or (T, J, 4, 4)
        From :func:`skinning_matrices`; a leading frame axis gives (T, V, 3).
    dtype : numpy float type
        Arithmetic precision (float64 or float32).

    Returns
    -------
    (V, 3) or (T, V, 3) array of ``dtype``.
    """
    s = np.asarray(skinning)
    if s.ndim == 4:
        return skin_frames(points, joint_indices, joint_weights, s, dtype=dtype)
    p = np.asarray(points, dtype=dtype)
    idx = np.asarray(joint_indices)
    w = np.asarray(joint_weights, dtype=dtype)
    if p.ndim != 2 or p.shape[1] != 3 or idx.shape != w.shape or idx.shape[0] != len(p):
        raise ValueError("points (V, 3), joint_indices and joint_weights (V, K) do not match")
    if s.ndim != 3 or s.shape[1:] != (4, 4):
        raise ValueError("skinning matrices must be (J, 4, 4) or (T, J, 4, 4)")
    rot = np.ascontiguousarray(s[:, :3, :3], dtype=dtype)
    tra = np.ascontiguousarray(s[:, 3, :3], dtype=dtype)
    out = np.zeros_like(p)
    for k in range(idx.shape[1]):
        j = idx[:, k]
        wk = w[:, k : k + 1]
        out += wk * (np.einsum("vi,vij->vj", p, rot[j]) + tra[j])
    return out


def skin_frames(
    points: np.ndarray,
    joint_indices: np.ndarray,
    joint_weights: np.ndarray,
    skinning: np.ndarray,
    *,
    dtype: type = np.float64,
) -> np.ndarray:
    """(T, J, 4, 4) skinning matrices -> (T, V, 3) points, one frame at a time."""
    s = np.asarray(skinning)
    if s.ndim != 4:
        raise ValueError("skin_frames needs (T, J, 4, 4) skinning matrices")
    out = np.empty((s.shape[0], len(points), 3), dtype=dtype)
    for t in range(s.shape[0]):
        out[t] = skin_points(points, joint_indices, joint_weights, s[t], dtype=dtype)
    return out
