"""Linear blend skinning (LBS) on numpy arrays, as UsdSkel evaluates it.

A vertex ``p`` (bind pose, world/skeleton space) influenced by joints ``j_k``
with weights ``w_k`` goes to

    p' = Σ_k w_k · [p, 1] @ S[j_k],   S = inverse(bind_world) @ posed_world

(USD row-vector matrices, see :mod:`usdanim.skeleton`). This is UsdSkel's
``UsdSkelSkinPointsLBS`` with the geomBindTransform already applied to ``p``.

Arithmetic is float64 unless ``dtype=np.float32`` is asked for (about twice as
fast, ~1e-7 relative error, enough for the raster). LBS is linear in the
skinning matrices, so the weights and bind points are folded once into a
(V, 4J) matrix and every block of frames is one BLAS product.
"""

from __future__ import annotations

import numpy as np

__all__ = ["skinning_matrices", "skin_points", "skin_frames", "blend_matrix"]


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
    if s.ndim != 3 or s.shape[1:] != (4, 4):
        raise ValueError("skinning matrices must be (J, 4, 4) or (T, J, 4, 4)")
    return skin_frames(points, joint_indices, joint_weights, s[None], dtype=dtype)[0]


def blend_matrix(
    points: np.ndarray,
    joint_indices: np.ndarray,
    joint_weights: np.ndarray,
    n_joints: int,
    *,
    dtype: type = np.float64,
) -> np.ndarray:
    """The (V, 4J) matrix ``Q`` with ``skinned = Q @ S.reshape(4J, 3)`` for any pose.

    Row ``v`` holds ``w_vk · [p_v, 1]`` in the four columns of joint ``j_vk``
    (summed where a joint repeats). LBS is linear in the skinning matrices, so
    one dense product per block of frames does all the work in BLAS; with the
    few tens of joints of a character, dense beats sparse here.
    """
    p = np.asarray(points, dtype=np.float64)
    idx = np.asarray(joint_indices, dtype=np.int64)
    w = np.asarray(joint_weights, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or idx.shape != w.shape or idx.shape[0] != len(p):
        raise ValueError("points (V, 3), joint_indices and joint_weights (V, K) do not match")
    if idx.size and (idx.min() < 0 or idx.max() >= n_joints):
        raise ValueError("joint_indices out of range of the skinning matrices")
    hom = np.concatenate([p, np.ones((len(p), 1))], axis=1)  # (V, 4)
    q = np.zeros((len(p), 4 * n_joints))
    rows = np.repeat(np.arange(len(p)), idx.shape[1] * 4)
    cols = (4 * idx[:, :, None] + np.arange(4)).reshape(-1)
    vals = (w[:, :, None] * hom[:, None, :]).reshape(-1)
    np.add.at(q, (rows, cols), vals)
    return q.astype(dtype, copy=False)


def skin_frames(
    points: np.ndarray,
    joint_indices: np.ndarray,
    joint_weights: np.ndarray,
    skinning: np.ndarray,
    *,
    dtype: type = np.float64,
    block: int = 64,
) -> np.ndarray:
    """(T, J, 4, 4) skinning matrices -> (T, V, 3) points.

    Frames are done ``block`` at a time as one BLAS product
    ``Q (V, 4J) @ S (4J, 3·block)`` (see :func:`blend_matrix`).
    """
    s = np.asarray(skinning)
    if s.ndim != 4 or s.shape[2:] != (4, 4):
        raise ValueError("skin_frames needs (T, J, 4, 4) skinning matrices")
    n_frames, n_joints = s.shape[:2]
    q = blend_matrix(points, joint_indices, joint_weights, n_joints, dtype=dtype)
    out: np.ndarray = np.empty((n_frames, len(q), 3), dtype=dtype)
    for t0 in range(0, n_frames, block):
        chunk: np.ndarray = s[t0 : t0 + block, :, :, :3].astype(dtype, copy=False)  # (b, J, 4, 3)
        b = len(chunk)
        stacked = chunk.transpose(1, 2, 0, 3).reshape(4 * n_joints, 3 * b)
        out[t0 : t0 + b] = (q @ stacked).reshape(len(q), b, 3).transpose(1, 0, 2)
    return out
