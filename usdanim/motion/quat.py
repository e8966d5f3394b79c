"""Quaternion and forward-kinematics helpers on numpy arrays (shared by retargeting).

Quaternions are scalar-last ``(x, y, z, w)`` like scipy, in the column-vector
convention: ``qmul(a, b)`` rotates by ``b`` then by ``a``, and a joint's world
rotation is ``qmul(world[parent], local)`` (the transpose of
:mod:`usdanim.skeleton`'s row-vector ``local @ world[parent]``). The products
are written out in numpy, rather than through ``scipy.spatial.transform``
objects, so that every frame of a joint is one vectorised step with no
per-call object overhead.
"""

from __future__ import annotations

import numpy as np

from usdanim.skeleton import Skeleton

__all__ = [
    "qmul",
    "qconj",
    "qrot",
    "qbetween",
    "unit",
    "matrix_quats",
    "rest_rotations",
    "forward_kinematics",
]

EPS = 1e-9


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a · b`` of (..., 4) quaternions: rotate by b, then by a."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, np.float64), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, np.float64), -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def qconj(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion), (..., 4)."""
    out = np.array(q, dtype=np.float64, copy=True)
    out[..., :3] *= -1.0
    return out


def qrot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate (..., 3) vectors by (..., 4) unit quaternions (column convention)."""
    q = np.asarray(q, np.float64)
    v = np.asarray(v, np.float64)
    u, w = q[..., :3], q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def qbetween(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The smallest rotation taking directions ``u`` to ``v`` (..., 3) → (..., 4).

    Opposite directions give a half turn about an axis perpendicular to ``u``.
    """
    u = unit(np.asarray(u, np.float64))
    v = unit(np.asarray(v, np.float64))
    u, v = np.broadcast_arrays(u, v)
    dot = np.sum(u * v, axis=-1, keepdims=True)
    q = np.concatenate([np.cross(u, v), 1.0 + dot], axis=-1)
    opposite = (1.0 + dot[..., 0]) < 1e-12
    if np.any(opposite):
        uo = u[opposite]
        helper = np.where(np.abs(uo[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        axis = unit(np.cross(uo, helper))
        q[opposite] = np.concatenate([axis, np.zeros((len(axis), 1))], axis=-1)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > EPS, n, 1.0)


def matrix_quats(rot: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (x, y, z, w) of (..., 3, 3) row-vector rotations.

    A row-vector matrix (``p' = p @ R``) is the transpose of the column-vector
    rotation; scipy orthonormalises it.
    """
    from scipy.spatial.transform import Rotation  # lazy: bvh2usd's up-axis check needs no scipy

    rot = np.asarray(rot, dtype=np.float64)
    col = np.swapaxes(rot, -1, -2).reshape(-1, 3, 3)
    return np.asarray(Rotation.from_matrix(col).as_quat()).reshape(rot.shape[:-2] + (4,))


def rest_rotations(skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray]:
    """(J, 4) local rest rotations (x, y, z, w) and (J, 3) translations of ``skeleton``
    (:func:`matrix_quats` of each row-vector ``rest_local``)."""
    return matrix_quats(skeleton.rest_local[:, :3, :3]), skeleton.rest_local[:, 3, :3].copy()


def forward_kinematics(
    rotations: np.ndarray, translations: np.ndarray, parents: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (F, J, 4) and positions (F, J, 3) from local ones, roots in world."""
    rot = np.empty(rotations.shape, np.float64)
    pos = np.empty(translations.shape, np.float64)
    for j, p in enumerate(np.asarray(parents)):
        if p < 0:
            rot[:, j] = rotations[:, j]
            pos[:, j] = translations[:, j]
        else:
            rot[:, j] = qmul(rot[:, p], rotations[:, j])
            pos[:, j] = pos[:, p] + qrot(rot[:, p], translations[:, j])
    return rot, pos
