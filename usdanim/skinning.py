"""Linear blend (LBS) and dual-quaternion (DQS) skinning on numpy arrays, as UsdSkel
evaluates them.

A vertex ``p`` (bind pose, world/skeleton space) influenced by joints ``j_k``
with weights ``w_k`` goes to

    p' = Σ_k w_k · [p, 1] @ S[j_k],   S = inverse(bind_world) @ posed_world

(USD row-vector matrices, see :mod:`usdanim.skeleton`). This is UsdSkel's
``UsdSkelSkinPointsLBS`` with the geomBindTransform already applied to ``p``.

Arithmetic is float64 unless ``dtype=np.float32`` is asked for (about twice as
fast, ~1e-7 relative error, enough for the raster). LBS is linear in the
skinning matrices, so the weights and bind points are folded once into a
(V, 4J) matrix and every block of frames is one BLAS product.

DQS (:func:`skin_points_dq`, UsdSkel's ``skinningMethod = "dualQuaternion"``)
blends each joint's rotation and translation as a unit dual quaternion instead
of blending matrices, so a vertex between two bones turning apart keeps its
distance from the joint (LBS folds it inwards: the "candy wrapper" at a twist,
the collapse at the inner side of a bent knee). Any scale in a skinning matrix
(its symmetric polar factor) is blended linearly first, as UsdSkel does.
"""

from __future__ import annotations

import numpy as np

from usdanim.motion.quat import matrix_quats, qconj, qmul, qrot

__all__ = [
    "SKINNING_METHODS",
    "skinning_matrices",
    "skin_points",
    "skin_frames",
    "blend_matrix",
    "joint_dual_quats",
    "skin_points_dq",
    "skin",
]

#: The skinning methods (``--skinning``): UsdSkel's ``classicLinear`` and ``dualQuaternion``.
SKINNING_METHODS = ("lbs", "dq")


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


def joint_dual_quats(skinning: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split (..., J, 4, 4) row-vector skinning matrices as UsdSkel's DQS does.

    Returns ``(real, dual, scale)``: (..., J, 4) unit rotation quaternions and their
    dual parts ``0.5 * (t, 0) * real`` (translation ``t``), and the (..., J, 3, 3)
    symmetric scale factors ``P`` with ``upper-left 3x3 = P @ U`` (polar decomposition,
    ``U`` the rotation).
    """
    s = np.asarray(skinning, dtype=np.float64)
    a = s[..., :3, :3]
    u_, _, vt = np.linalg.svd(a)
    rot = u_ @ vt
    flip = np.linalg.det(rot) < 0  # a mirror: keep a proper rotation, the sign in the scale
    if np.any(flip):
        u_[flip, :, -1] *= -1
        rot = u_ @ vt
    scale = a @ np.swapaxes(rot, -1, -2)
    real = matrix_quats(rot)
    t = np.concatenate([s[..., 3, :3], np.zeros(s.shape[:-2] + (1,))], axis=-1)
    dual = 0.5 * qmul(t, real)
    return real, dual, scale


def skin_points_dq(
    points: np.ndarray,
    joint_indices: np.ndarray,
    joint_weights: np.ndarray,
    skinning: np.ndarray,
) -> np.ndarray:
    """Dual-quaternion skinning of (V, 3) points, as UsdSkel's ``dualQuaternion`` method.

    Same arguments as :func:`skin_points` (``skinning`` (J, 4, 4) or (T, J, 4, 4),
    row vectors); returns (V, 3) or (T, V, 3) float64. Per vertex, the joints'
    dual quaternions are summed with their weights, each flipped onto the
    hemisphere of the most weighted joint's rotation, normalised by the length
    of the real part, and applied to the point; where any joint's matrix has a
    scale, the point is first moved by the linear blend of the scales (weights
    not renormalised, as in UsdSkel).
    """
    s = np.asarray(skinning, dtype=np.float64)
    single = s.ndim == 3
    if single:
        s = s[None]
    if s.ndim != 4 or s.shape[2:] != (4, 4):
        raise ValueError("skinning matrices must be (J, 4, 4) or (T, J, 4, 4)")
    p = np.asarray(points, dtype=np.float64)
    idx = np.asarray(joint_indices, dtype=np.int64)
    w = np.asarray(joint_weights, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or idx.shape != w.shape or idx.shape[0] != len(p):
        raise ValueError("points (V, 3), joint_indices and joint_weights (V, K) do not match")
    if idx.size and (idx.min() < 0 or idx.max() >= s.shape[1]):
        raise ValueError("joint_indices out of range of the skinning matrices")
    real, dual, scale = joint_dual_quats(s)
    pivot = idx[np.arange(len(idx)), np.argmax(w, axis=1)]  # first of the largest weights
    out = np.empty((len(s), len(p), 3))
    for t in range(len(s)):
        q = real[t][idx]  # (V, K, 4)
        sign = np.where(np.sum(q * real[t][pivot][:, None, :], axis=-1) < 0, -1.0, 1.0)
        ws = (w * sign)[..., None]
        qr = np.sum(ws * q, axis=1)
        qd = np.sum(ws * dual[t][idx], axis=1)
        norm = np.linalg.norm(qr, axis=1, keepdims=True)
        norm[norm == 0] = 1.0
        qr, qd = qr / norm, qd / norm
        sc = scale[t]
        if np.any(np.abs(sc - np.eye(3)) > 1e-6):
            x = np.einsum("vk,vi,vkij->vj", w, p, sc[idx])
        else:
            x = p
        out[t] = qrot(qr, x) + 2.0 * qmul(qd, qconj(qr))[:, :3]
    return out[0] if single else out


def skin(
    points: np.ndarray,
    joint_indices: np.ndarray,
    joint_weights: np.ndarray,
    skinning: np.ndarray,
    method: str = "lbs",
) -> np.ndarray:
    """:func:`skin_points` (``"lbs"``) or :func:`skin_points_dq` (``"dq"``)."""
    if method == "lbs":
        return skin_points(points, joint_indices, joint_weights, skinning)
    if method == "dq":
        return skin_points_dq(points, joint_indices, joint_weights, skinning)
    raise ValueError(f"skinning method must be one of {SKINNING_METHODS}, got {method!r}")
