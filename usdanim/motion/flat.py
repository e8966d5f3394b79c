"""Motions on a flat character: every bone in the picture plane, parts ordered by depth.

A flat character (``usdanim fit --shape flat``) is the picture's cut-out on a sheet in
the picture plane ``z = plane_z`` (world metres, y up, the camera looking down -z).
A retargeted motion turns its bones in 3D, which would tilt the sheet out of the
plane and foreshorten a limb to a sliver; :func:`flatten_motion` keeps every joint's
skinning transform a rotation about the plane's normal (z):

- a joint with one child takes the direction of its bone as the capture moves it,
  projected on the plane (so an arm swung towards the camera points where its
  projection points, at its full length); where that projection is shorter than
  :data:`SHORT` of the bone (a foot pointing at the camera), the angle is blended
  towards its parent's, so the bone keeps its drawn angle to its parent;
- a joint with none or several children turns by the in-plane rotation closest to
  its whole rotation (the upper-left 2x2 of its skinning rotation, by polar fit);
- the clavicles and hip helpers, and the joints no capture joint drives, turn with
  their parent (:func:`follow_joints`): a drawing's shoulders and pelvis are part of
  its torso, and an undriven joint's rest rotation is the template's, not the drawing's;
- positions follow by forward kinematics with the character's bone offsets, so
  every bone keeps its length and lies in the plane.

Parts keep a front-to-back order that follows the motion: each limb (the subtree
of an upper arm or a thigh, :func:`layer_of`) is moved off the plane by
``LAYER_DEPTH * tanh(dz / LAYER_SCALE)``, ``dz`` the capture's depth of the limb's
joints in front of the torso's (the mean z of each, as retargeted). An arm swung in
front of the chest so draws in front of it; seen through the picture camera
(orthographic) the offsets do not show. Within a limb all joints share the offset,
so its bones stay parallel to the plane; only the bone joining a limb to the torso
(clavicle to upper arm, hips to thigh) leaves it, by at most ``LAYER_DEPTH``.

Rotations are (x, y, z, w) quaternions; matrices row-vector (``p' = p @ M``).
"""

from __future__ import annotations

from collections.abc import Collection

import numpy as np

from usdanim.motion.quat import matrix_quats
from usdanim.skeleton import Motion, Skeleton

__all__ = [
    "LAYER_DEPTH",
    "LAYER_SCALE",
    "SHORT",
    "layer_of",
    "follow_joints",
    "flatten_motion",
    "in_plane_angles",
]

#: The most a limb is moved in front of or behind the torso, metres.
LAYER_DEPTH = 0.01
#: The capture's depth difference (metres) that moves a limb tanh(1) = 76 % of LAYER_DEPTH.
LAYER_SCALE = 0.05
#: Below this share of its length a bone's projection no longer sets its angle alone.
SHORT = 0.25
#: Joint roles whose subtrees are the limbs drawn on their own layer.
LIMB_ROLES = ("upper_arm", "thigh")
#: Joint roles that turn with their parent (part of the drawn torso).
FOLLOW_ROLES = ("clavicle", "hip_joint")


def layer_of(skeleton: Skeleton) -> np.ndarray:
    """(J,) int64: each joint's layer, 0 for the torso (and head), k > 0 for the subtree
    of the k-th joint (in skeleton order) whose role (:func:`usdanim.motion.joint_map.joint_roles`)
    is an upper arm or a thigh."""
    from usdanim.motion.joint_map import joint_roles

    roles = joint_roles(skeleton)
    parents = np.asarray(skeleton.parents)
    layer = np.zeros(skeleton.n_joints, dtype=np.int64)
    k = 0
    for j, name in enumerate(skeleton.names):  # parents come first
        role = roles.get(name, "")
        if role.split(".")[0] in LIMB_ROLES:
            k += 1
            layer[j] = k
        elif parents[j] >= 0:
            layer[j] = layer[parents[j]]
    return layer


def _rot_z(theta: np.ndarray) -> np.ndarray:
    """(..., 3, 3) row-vector rotations by ``theta`` about +z (x towards y)."""
    c, s = np.cos(theta), np.sin(theta)
    out = np.zeros(theta.shape + (3, 3))
    out[..., 0, 0], out[..., 0, 1] = c, s
    out[..., 1, 0], out[..., 1, 1] = -s, c
    out[..., 2, 2] = 1.0
    return out


def in_plane_angles(
    world: np.ndarray,
    bind_world: np.ndarray,
    parents: np.ndarray,
    follow: np.ndarray | None = None,
) -> np.ndarray:
    """(F, J) the angle (radians, counter-clockwise about +z) each joint turns in the plane.

    ``world`` (F, J, 4, 4) the joints' world transforms as retargeted, ``bind_world``
    (J, 4, 4) the flat character's (joints in the plane), ``follow`` (J,) bool the
    joints that turn with their parent (see the module notes).
    """
    w = np.asarray(world, dtype=np.float64)
    b = np.asarray(bind_world, dtype=np.float64)
    par = np.asarray(parents)
    fol = np.zeros(len(par), dtype=bool) if follow is None else np.asarray(follow, dtype=bool)
    skin = np.linalg.inv(b[:, :3, :3])[None] @ w[..., :3, :3]  # (F, J, 3, 3)
    theta = np.arctan2(skin[..., 0, 1] - skin[..., 1, 0], skin[..., 0, 0] + skin[..., 1, 1])
    pos = b[:, 3, :3]
    for j in range(len(par)):
        p = int(par[j])
        if fol[j] and p >= 0:
            theta[:, j] = theta[:, p]
            continue
        kids = np.flatnonzero(par == j)
        if len(kids) != 1:
            continue
        bone = pos[kids[0]] - pos[j]
        length = float(np.linalg.norm(bone[:2]))
        if length < 1e-9:
            continue
        moved = bone @ skin[:, j]  # (F, 3): the capture's bone
        q = moved[:, :2]
        along = np.arctan2(
            bone[0] * q[:, 1] - bone[1] * q[:, 0], bone[0] * q[:, 0] + bone[1] * q[:, 1]
        )
        share = np.linalg.norm(q, axis=1) / max(float(np.linalg.norm(moved[0])), length)
        t = np.clip(share / SHORT, 0.0, 1.0)
        base = theta[:, p] if p >= 0 else theta[:, j]
        theta[:, j] = base + t * np.angle(np.exp(1j * (along - base)))
    return theta


def follow_joints(skeleton: Skeleton, driven: Collection[str] | None = None) -> np.ndarray:
    """(J,) bool: the joints that turn with their parent on a flat character - the
    clavicles and hip helpers (roles ``clavicle``, ``hip_joint``: a drawing's shoulders
    and pelvis are part of its torso) and, when ``driven`` names the joints a capture
    drives, every other one (an undriven joint keeps its drawn angle to its parent)."""
    from usdanim.motion.joint_map import joint_roles

    roles = joint_roles(skeleton)
    out = np.zeros(skeleton.n_joints, dtype=bool)
    for j, name in enumerate(skeleton.names):
        torso = roles.get(name, "").split(".")[0] in FOLLOW_ROLES
        out[j] = torso or (driven is not None and name not in driven)
    out[np.asarray(skeleton.parents) < 0] = False
    return out


def flatten_motion(
    motion: Motion,
    bind_world: np.ndarray,
    plane_z: float,
    layers: np.ndarray | None = None,
    follow: np.ndarray | None = None,
) -> Motion:
    """``motion`` (on the flat character's skeleton) with every bone in the plane ``z =
    plane_z`` and limbs ordered front to back by the capture's depth (module notes).

    ``bind_world`` (J, 4, 4) is the flat character's bind pose (joints at ``plane_z``),
    ``layers`` (J,) :func:`layer_of` (None: one layer, no depth order), ``follow`` (J,)
    :func:`follow_joints` (None: none). Bone offsets are the bind pose's; the root's x
    and y are the motion's.
    """
    sk = motion.skeleton
    par = np.asarray(sk.parents)
    b = np.asarray(bind_world, dtype=np.float64)
    n_j = sk.n_joints
    if b.shape != (n_j, 4, 4):
        raise ValueError(f"bind_world must be ({n_j}, 4, 4), got {b.shape}")
    world = motion.world_matrices()
    theta = in_plane_angles(world, b, par, follow)
    rz = _rot_z(theta)  # (F, J, 3, 3)
    pos_b = b[:, 3, :3]
    n_f = motion.n_frames
    pos = np.zeros((n_f, n_j, 3))
    for j in range(n_j):
        p = int(par[j])
        if p < 0:
            pos[:, j, :2] = world[:, j, 3, :2]
        else:
            pos[:, j] = pos[:, p] + np.einsum("k,fkl->fl", pos_b[j] - pos_b[p], rz[:, p])
    pos[..., 2] = plane_z
    if layers is not None:
        lay = np.asarray(layers)
        depth = world[..., 3, 2]
        torso = depth[:, lay == 0].mean(axis=1) if np.any(lay == 0) else 0.0
        for k in np.unique(lay[lay > 0]):
            dz = depth[:, lay == k].mean(axis=1) - torso
            pos[:, lay == k, 2] += (LAYER_DEPTH * np.tanh(dz / LAYER_SCALE))[:, None]
    rot = b[None, :, :3, :3] @ rz  # world rotations (F, J, 3, 3)
    local_rot = rot.copy()
    local_pos = pos.copy()
    for j in range(n_j):
        p = int(par[j])
        if p >= 0:
            inv = np.swapaxes(rot[:, p], -1, -2)  # orthonormal
            local_rot[:, j] = rot[:, j] @ inv
            local_pos[:, j] = np.einsum("fk,fkl->fl", pos[:, j] - pos[:, p], inv)
    return Motion(sk, matrix_quats(local_rot), local_pos, motion.frame_time)
