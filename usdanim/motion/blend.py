"""Blend joints: helper joints that turn a share of a driver joint's turn.

Linear blend skinning folds a limb where it bends: a vertex weighted half to the
upper arm and half to the chest moves to the chord between where either would
take it, so when the arm turns more than 120 degrees from its bind pose the ring
of skin at the shoulder shrinks under half its size (``|(1 - w) + w e^(i t)|``),
and the inner side of the bend folds over a blend region shorter than the bend
needs. A blend joint ``h`` beside a driver ``c`` (same parent ``p``) turns a share
``f`` of ``c``'s turn from its bind pose about ``c``'s pivot::

    q_h = (q_c q_b^-1)^f q_b,     t_h = (1 - f) t_b + f t_c

(``q_b, t_b`` the driver's bind-local rotation and translation, column-vector
quaternions as :mod:`usdanim.motion.quat`), so a skin ring weighted between
``p`` and ``c`` can follow a chain ``p, h_1 .. h_n, c`` whose neighbours differ by
a fraction of the turn (:func:`usdanim.fit.bind.blend_weights` spreads the
weights over it). This is the game-rig "half joint" (Blender's B-Bone segments do
the same along one bone); it is written here because UsdSkel has no constraints:
the blend joints are ordinary joints of the Skeleton whose SkelAnimation values
:func:`fill_blends` computes from their drivers, so every UsdSkel client plays
them. A motion never drives a blend joint (:func:`core_skeleton` is what joint
mapping sees).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from usdanim.motion.quat import matrix_quats, qconj, qmul
from usdanim.skeleton import BlendJoint, Skeleton, compose

__all__ = [
    "blend_name",
    "add_blend_joints",
    "fill_blends",
    "blend_local",
    "core_skeleton",
    "core_joints",
    "blends_from_bind",
    "with_blend_rows",
    "driver_rows",
]


def blend_name(driver: str, fraction: float) -> str:
    """The blend joint of ``driver`` at ``fraction``: ``LeftArm`` at 1/3 -> ``LeftArm_blend33``."""
    return f"{driver}_blend{int(round(100 * fraction)):02d}"


def _continuous(q: np.ndarray) -> np.ndarray:
    """(F, 4) quaternions with signs chosen so that neighbouring frames agree (the
    first frame's w >= 0): the same rotations, a continuous path in the 3-sphere."""
    q = np.array(q, dtype=np.float64)
    if q.ndim != 2 or not len(q):
        return np.where(q[..., 3:4] < 0, -q, q)
    flips = np.r_[q[0, 3] < 0, np.einsum("ij,ij->i", q[1:], q[:-1]) < 0]
    sign = np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)
    return q * sign[:, None]


def _power(q: np.ndarray, f: float) -> np.ndarray:
    """``q^f`` for (..., 4) unit quaternions: the same axis, ``f`` times the angle
    ``2 atan2(|v|, w)`` (in [0, 2 pi): the sign of ``q`` chooses the way round)."""
    s = np.linalg.norm(q[..., :3], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., 3:4])
    axis = np.divide(q[..., :3], s, out=np.zeros_like(q[..., :3]), where=s > 1e-15)
    return np.concatenate([axis * np.sin(f * angle / 2), np.cos(f * angle / 2)], axis=-1)


def blend_local(blend: BlendJoint, rotations: np.ndarray, translations: np.ndarray):
    """The blend joint's local rotation (..., 4) and translation (..., 3) given its driver's."""
    ref = blend.reference
    q_b = matrix_quats(ref[:3, :3])
    rel = _continuous(qmul(np.asarray(rotations, np.float64), qconj(q_b)))
    q = qmul(_power(rel, blend.fraction), q_b)
    t = (1.0 - blend.fraction) * ref[3, :3] + blend.fraction * np.asarray(translations, np.float64)
    return q / np.linalg.norm(q, axis=-1, keepdims=True), t


def fill_blends(skeleton: Skeleton, rotations: np.ndarray, translations: np.ndarray):
    """(F, J, 4) rotations and (F, J, 3) translations with every blend joint of
    ``skeleton`` filled from its driver (new arrays; the others are copied).

    Along the frames a turn is followed continuously past a half turn from the bind
    pose (no flip of the blend joints where the shortest way round changes side).
    """
    rot = np.array(rotations, dtype=np.float64)
    tra = np.array(translations, dtype=np.float64)
    for b in skeleton.blends:
        rot[..., b.joint, :], tra[..., b.joint, :] = blend_local(
            b, rot[..., b.driver, :], tra[..., b.driver, :]
        )
    return rot, tra


def _local_filled(skeleton: Skeleton, local: np.ndarray) -> np.ndarray:
    """(J, 4, 4) local transforms with the blend joints filled from their drivers."""
    local = np.array(local, dtype=np.float64)
    if not skeleton.blends:
        return local
    q = matrix_quats(local[:, :3, :3])
    rot, tra = fill_blends(skeleton, q[None], local[None, :, 3, :3])
    blend = [b.joint for b in skeleton.blends]
    local[blend] = compose(rot[0, blend], tra[0, blend])
    return local


def add_blend_joints(
    skeleton: Skeleton,
    bind_world: np.ndarray,
    drivers: Sequence[str],
    fractions: Sequence[float],
) -> tuple[Skeleton, np.ndarray]:
    """``skeleton`` with blend joints for each of ``drivers`` at each of ``fractions``,
    appended after its joints, and the (J', 4, 4) bind transforms (world) with theirs.

    ``bind_world`` (J, 4, 4) is the pose the mesh is bound in: turns are measured from
    it, and a blend joint's bind transform is its driver's. Its rest transform is the
    rest pose's blend (``skeleton.rest_local`` filled). Drivers must not be roots.
    """
    bind = np.asarray(bind_world, dtype=np.float64)
    names, parents = list(skeleton.names), list(int(p) for p in skeleton.parents)
    blends = list(skeleton.blends)
    bind_out = [bind[j] for j in range(len(names))]
    for name in drivers:
        c = skeleton.index(name)
        p = parents[c]
        if p < 0:
            raise ValueError(f"blend joints need a driver with a parent; {name!r} is a root")
        reference = bind[c] @ np.linalg.inv(bind[p])
        for f in fractions:
            blends.append(BlendJoint(len(names), c, f, reference))
            names.append(blend_name(name, f))
            parents.append(p)
            bind_out.append(bind[c])
    added = np.tile(np.eye(4), (len(names) - skeleton.n_joints, 1, 1))
    rest = np.concatenate([skeleton.rest_local, added])
    out = Skeleton(tuple(names), np.array(parents), rest, tuple(blends))
    filled = Skeleton(out.names, out.parents, _local_filled(out, rest), out.blends)
    return filled, np.stack(bind_out)


def blends_from_bind(
    parents: np.ndarray, bind_world: np.ndarray, joints: Sequence[int], drivers: Sequence[int],
    fractions: Sequence[float],
) -> tuple[BlendJoint, ...]:  # fmt: skip
    """Blend joints read back from a stage: the reference is the driver's bind-local transform."""
    bind = np.asarray(bind_world, dtype=np.float64)
    out = []
    for j, c, f in zip(joints, drivers, fractions, strict=True):
        p = int(parents[c])
        ref = bind[c] if p < 0 else bind[c] @ np.linalg.inv(bind[p])
        out.append(BlendJoint(j, c, f, ref))
    return tuple(out)


def core_joints(skeleton: Skeleton) -> np.ndarray:
    """(J_core,) indices of the joints that are not blend joints, in order."""
    blend = np.zeros(skeleton.n_joints, dtype=bool)
    blend[[b.joint for b in skeleton.blends]] = True
    return np.flatnonzero(~blend)


def core_skeleton(skeleton: Skeleton) -> Skeleton:
    """``skeleton`` without its blend joints (they are leaves, so the rest keeps its order)."""
    if not skeleton.blends:
        return skeleton
    keep = core_joints(skeleton)
    new = np.full(skeleton.n_joints, -1, dtype=np.int64)
    new[keep] = np.arange(len(keep))
    parents = np.array([new[p] if p >= 0 else -1 for p in skeleton.parents[keep]])
    return Skeleton(tuple(skeleton.names[j] for j in keep), parents, skeleton.rest_local[keep])


def with_blend_rows(skeleton: Skeleton, core_local: np.ndarray) -> np.ndarray:
    """(J, 4, 4) local transforms of ``skeleton`` from (J_core, 4, 4) ones of its other
    joints (:func:`core_joints` order), the blend joints filled from their drivers."""
    out = np.tile(np.eye(4), (skeleton.n_joints, 1, 1))
    out[core_joints(skeleton)] = np.asarray(core_local, dtype=np.float64)
    return _local_filled(skeleton, out)


def driver_rows(skeleton: Skeleton, core_rows: np.ndarray) -> np.ndarray:
    """(J, ...) per-joint values from (J_core, ...) ones: a blend joint takes its driver's."""
    core = core_joints(skeleton)
    rows = np.asarray(core_rows)
    out = np.empty((skeleton.n_joints,) + rows.shape[1:], dtype=rows.dtype)
    out[core] = rows
    for b in skeleton.blends:
        out[b.joint] = out[b.driver]
    return out
