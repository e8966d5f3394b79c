"""Retargeting: a source motion (any BVH skeleton) onto a target character's skeleton.

World rotations below are in the column-vector convention (``G_j = G_parent ·
L_j``, scipy's order; :mod:`usdanim.skeleton`'s row-vector matrices are their
transposes, ``W_j = L_j @ W_parent``). docs/DESIGN.md's formula, for a target joint
``j`` driven by source joint ``s``::

    T_t(j) = S_t(s) · S_0(s)⁻¹ · Q(j) · T_0(j)

with ``S_t`` the source's world rotation at frame t, ``S_0`` at its rest (all
channels zero), ``T_0`` the target's rest world rotation and ``Q(j)`` a smallest
rotation taking the target's rest bone direction to the source's. We write
``Q(j) = S_0(s) · R(s)⁻¹``, so ``T_t(j) = S_t(s) · R(s)⁻¹ · T_0(j)``, where ``R``
is the *reference pose*: the source posed into the target's rest shape, built
top-down. Each source joint starts from its parent's reference rotation (with
its own rest local rotation), then turns by the smallest rotation taking its
bone onto the target's rest bone: ``Q`` is then the smallest rotation relative
to the parent, which is the design's world-space one when the parent's rest
matches. The pelvis also turns about its bone so that the thighs' left-right
line matches the target's. A source whose rest is not a standing figure (the
median angle of its bones, turned rigidly with the reference pelvis, from the
target's exceeds 45°, as in Rokoko and Bandai-Namco files whose bones lie along
their local x axes) says nothing about the bones' roll at rest: there each
bone's reference also turns about the bone so that the twist of its target
joint averages zero over the motion. Otherwise the twist is the source's.

A joint's *bone* runs to its nearest mapped descendant ``c`` (driven by a
source descendant ``s_c`` of ``s``; zero-length segments, like CMU's Hips →
LowerBack, are looked through), the one that best continues the chain (the
spine, not a clavicle, for the chest). A mapped joint with no bone keeps the
reference its parent carries. When the source has joints between ``s`` and
``s_c`` that map to nothing (a three-joint spine driving a two-joint one),
``T_t(j)`` is turned by the smallest rotation taking its bone onto the source's
segment ``s → s_c`` (when that bone is rigid with ``j``: no mapped target
joint between them); for one-to-one chains that rotation is the identity.

Local rotations follow from the parent's world rotation; unmapped joints keep
their local rest rotation; every bone keeps the target's rest length. The root
moves by the source pelvis' displacement since the first frame, scaled by the
ratio of leg lengths (thigh + shin, else hip height), horizontally zeroed for
``in_place``; a constant vertical offset puts the lowest foot joint, over the
whole motion, at the ground (``ground``, default the target's lowest rest
point) plus the feet's rest clearance above it. First of all the source is
turned by one rotation ``C`` taking its up axis to +y (the median direction
from its feet to its head over the motion, snapped to an axis) and its facing
over the take to +z (the median of the per-frame directions from the thighs'
left-right line, snapped), unless ``up``/``facing`` are given.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from usdanim.errors import InputError
from usdanim.motion.blend import fill_blends
from usdanim.motion.joint_map import JointMap
from usdanim.motion.orient import AXES, detect_orientation, source_rotation
from usdanim.motion.quat import (
    forward_kinematics,
    qbetween,
    qconj,
    qmul,
    qrot,
    rest_rotations,
)
from usdanim.motion.quat import unit as _unit
from usdanim.skeleton import Motion, Skeleton, descends

__all__ = [
    "AXES",
    "RetargetOptions",
    "Retargeted",
    "retarget",
    "source_rotation",
]

log = logging.getLogger(__name__)

_EPS = 1e-9
# A foot joint (fallback without roles): rest height within this share of the
# figure's height above its lowest joint.
_FOOT_BAND = 0.12
# A source rest whose bones point (median) further than this from the target's
# is not a standing figure, and not trusted for the bones' roll.
_TRUST_REST_DEG = 45.0


# -- options and result ---------------------------------------------------------


@dataclass(frozen=True)
class RetargetOptions:
    """How :func:`retarget` places the motion (validated on creation).

    Attributes
    ----------
    up, facing : str
        The source's up axis and the direction its figure faces over the take,
        as a key of :data:`AXES` (``x`` means ``+x``), or ``"auto"`` (the
        default: found from the motion). The source is turned so that these
        become +y and +z.
    in_place : bool
        Remove the root's horizontal travel (keep its height).
    ground : float or None
        World height of the ground; None: the target's lowest rest point.
    leg_ratio : float or None
        Root-travel scale; None: target leg length / source leg length.
    """

    up: str = "auto"
    facing: str = "auto"
    in_place: bool = False
    ground: float | None = None
    leg_ratio: float | None = None

    def __post_init__(self) -> None:
        for name in ("up", "facing"):
            value = str(getattr(self, name)).lower()
            if value in ("x", "y", "z"):
                value = "+" + value
            if value != "auto" and value not in AXES:
                raise InputError(
                    f"{name} must be auto or one of {', '.join(AXES)}, got {value!r}", element=name
                )
            object.__setattr__(self, name, value)
        if "auto" not in (self.up, self.facing) and (
            abs(np.dot(AXES[self.up], AXES[self.facing])) > 0.5
        ):
            raise InputError(
                f"up ({self.up}) and facing ({self.facing}) must be different axes",
                element="facing",
            )
        if self.ground is not None and not np.isfinite(self.ground):
            raise InputError("ground must be a finite height", element="ground")
        if self.leg_ratio is not None and not (np.isfinite(self.leg_ratio) and self.leg_ratio > 0):
            raise InputError("leg_ratio must be a positive number", element="leg_ratio")


@dataclass(frozen=True)
class Retargeted:
    """A retargeted motion and how it was made.

    Attributes
    ----------
    motion : Motion
        On the target skeleton: local rotations; translations are the
        target's rest translations except the root's.
    source_rotation : (3, 3) float64
        ``C``, the column-vector rotation applied to the source first.
    leg_ratio : float
        Scale of the root travel.
    ground_offset : float
        The constant vertical offset added to the root.
    pelvis : tuple of (str, str)
        The target and source joints whose displacement moves the root.
    bones : dict
        Target joint → (its bone's end joint, the source joint, the source end
        joint) for every mapped joint that has a bone.
    feet : tuple of str
        Target joints the ground offset was measured on.
    up, facing : str
        The source's up axis and facing (keys of :data:`AXES`) that ``C`` turns
        to +y and +z.
    rest_is_pose : bool
        Whether the source's rest was taken for the bones' roll (see the module
        notes); False: each bone's roll was estimated from the motion.
    """

    motion: Motion
    source_rotation: np.ndarray
    leg_ratio: float
    ground_offset: float
    pelvis: tuple[str, str]
    bones: dict[str, tuple[str, str, str]] = field(default_factory=dict)
    feet: tuple[str, ...] = ()
    up: str = "+y"
    facing: str = "+z"
    rest_is_pose: bool = True


# -- retargeting ----------------------------------------------------------------


def _bones(target: Skeleton, source: Skeleton, drive: np.ndarray, t_rest: np.ndarray):
    """Per target joint: its bone's end joint (see the module notes), or -1.

    The end is a mapped descendant ``c`` driven by a descendant of the joint's
    source, with both segments of non-zero length (zero-length ones, like
    CMU's Hips → LowerBack, are looked through); among several, the one that
    best continues the chain from the parent (for a root: points up).
    """
    rest_q, rest_t = rest_rotations(source)
    s_rest = forward_kinematics(rest_q[None], rest_t[None], source.parents)[1][0]
    n = target.n_joints
    children = [target.children(j) for j in range(n)]
    ends = np.full(n, -1, dtype=np.int64)
    for j in range(n):
        s = int(drive[j])
        if s < 0:
            continue
        candidates = []
        stack = list(children[j])
        while stack:
            c = stack.pop()
            sc = int(drive[c])
            if sc >= 0 and descends(source.parents, sc, s):
                long_enough = (
                    np.linalg.norm(t_rest[c] - t_rest[j]) > _EPS
                    and np.linalg.norm(s_rest[sc] - s_rest[s]) > _EPS
                )
                if long_enough:
                    candidates.append(c)
                    continue
            if sc < 0 or descends(source.parents, sc, s):
                stack.extend(children[c])
        p = int(target.parents[j])
        ref = t_rest[j] - t_rest[p] if p >= 0 else np.zeros(3)
        if np.linalg.norm(ref) < _EPS:
            ref = np.array([0.0, 1.0, 0.0])
        best, best_score = -1, -np.inf
        for c in sorted(candidates):
            score = float(np.dot(_unit(t_rest[c] - t_rest[j]), _unit(ref)))
            if score > best_score + 1e-12:
                best, best_score = c, score
        ends[j] = best
    return ends


def _chain_length(rest: np.ndarray, chain: Sequence[int]) -> float:
    return float(sum(np.linalg.norm(rest[b] - rest[a]) for a, b in itertools.pairwise(chain)))


def _leg_ratio(t_role, s_role, t_rest, s_rest, pelvis) -> float:
    """Target leg length / source leg length (thigh → shin → foot), else hip heights."""
    ratios = []
    for side in ("L", "R"):
        keys = [f"thigh.{side}", f"shin.{side}", f"foot.{side}"]
        if all(k in t_role and k in s_role for k in keys):
            lt = _chain_length(t_rest, [t_role[k] for k in keys])
            ls = _chain_length(s_rest, [s_role[k] for k in keys])
            if lt > _EPS and ls > _EPS:
                ratios.append(lt / ls)
    if ratios:
        return float(np.mean(ratios))
    # No legs found: the pelvis' height above the lowest joint, both at the target's rest.
    tp, sp = pelvis
    ht = t_rest[tp, 1] - t_rest[:, 1].min()
    hs = s_rest[sp, 1] - s_rest[:, 1].min()
    if ht > _EPS and hs > _EPS:
        return float(ht / hs)
    log.warning("cannot measure leg lengths; root travel is not scaled")
    return 1.0


def _feet(t_role, target: Skeleton, t_rest: np.ndarray) -> list[int]:
    """Target joints of the feet (foot and toe roles and below), else the lowest joints."""
    tops = [j for r, j in t_role.items() if r.split(".")[0] in ("foot", "toe")]
    feet: set[int] = set()
    for top in tops:
        feet.add(top)
        feet.update(j for j in range(target.n_joints) if descends(target.parents, j, top))
    if feet:
        return sorted(feet)
    low = t_rest[:, 1].min()
    height = max(float(np.ptp(t_rest[:, 1])), _EPS)
    return [int(j) for j in np.flatnonzero(t_rest[:, 1] - low <= _FOOT_BAND * height)]


def _twist(q: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Twist angle (radians, in (-pi, pi]) of (..., 4) rotations about unit ``axis``."""
    angle = 2.0 * np.arctan2(q[..., :3] @ axis, q[..., 3])
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def _about(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = _unit(np.asarray(axis, np.float64))
    return np.concatenate([axis * np.sin(angle / 2.0), [np.cos(angle / 2.0)]])


class _Solver:
    """The arrays of one retargeting, and the per-frame world rotation of a target joint."""

    def __init__(self, source, target, drive, ends, S, P, T0, X0, t_rest_q):
        self.source, self.target = source, target
        self.drive, self.ends = drive, ends
        # The bone j -> ends[j] is rigid with j when no mapped joint lies between them.
        self.rigid = np.zeros(len(ends), dtype=bool)
        for j, c in enumerate(ends):
            a = int(target.parents[c]) if c >= 0 else -1
            while a >= 0 and a != j and drive[a] < 0:
                a = int(target.parents[a])
            self.rigid[j] = c >= 0 and a == j
        self.S, self.P, self.T0, self.X0, self.t_rest_q = S, P, T0, X0, t_rest_q
        self.n_frames = S.shape[0]

    def joint_world(self, j: int, ref: np.ndarray, parent_world: np.ndarray | None) -> np.ndarray:
        """(F, 4) world rotation of target joint ``j`` (see the module notes)."""
        s, c = int(self.drive[j]), int(self.ends[j])
        if s < 0:
            rest = self.t_rest_q[j]
            return (
                np.broadcast_to(rest, (self.n_frames, 4)).copy()
                if parent_world is None
                else (qmul(parent_world, rest))
            )
        delta = qmul(self.S[:, s], qconj(ref[s]))
        g = qmul(delta, self.T0[j])
        if c >= 0 and self.rigid[j]:
            along = qrot(delta, self.X0[c] - self.X0[j])
            segment = self.P[:, int(self.drive[c])] - self.P[:, s]
            ok = (np.linalg.norm(segment, axis=-1) > _EPS) & (np.linalg.norm(along, axis=-1) > _EPS)
            turn = np.tile([0.0, 0.0, 0.0, 1.0], (self.n_frames, 1))
            turn[ok] = qbetween(along[ok], segment[ok])
            g = qmul(turn, g)
        return g

    def chain_world(self, j: int, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """World rotations of ``j`` and of its parent, computed down from the root."""
        chain = []
        a = j
        while a >= 0:
            chain.append(a)
            a = int(self.target.parents[a])
        parent = None
        world = None
        for a in reversed(chain):
            parent, world = world, self.joint_world(a, ref, world)
        assert world is not None  # the chain holds j itself
        return world, parent

    def reference_pose(self, c_quat, swings, pelvis_source, roll_from) -> tuple:
        """The source posed into the target's rest shape.

        Returns (Js, 4) world rotations and (Js, 3) positions. Top-down, each
        source joint starts from its parent's reference rotation (zero local
        rotation, the source turned by ``c_quat``); a joint in ``swings``
        (source joint → (target joint, bone end, target direction, pelvis
        roll)) is then turned by the smallest rotation taking its bone onto the
        target's direction. The pelvis is also turned about that bone so that
        its left-right line matches the target's.

        When the source's rest is not a standing figure (the median angle
        between its bones at rest and the target's exceeds ``roll_from``
        radians, as in files whose bones lie along their local axes), its rest
        says nothing about the bones' roll: each bone (but the pelvis) is then
        also turned about itself so that its target joint's twist averages zero
        over the motion.
        """
        world, pos = self._pose(c_quat, swings, pelvis_source, estimate_roll=False)
        # The rest as a rigid whole, turned like the reference pelvis, against the target.
        rest_q, rest_t = rest_rotations(self.source)
        zero_q, zero_p = forward_kinematics(rest_q[None], rest_t[None], self.source.parents)
        rigid = qmul(world[pelvis_source], qconj(zero_q[0, pelvis_source]))
        angles = [
            np.arccos(
                np.clip(np.dot(_unit(qrot(rigid, zero_p[0, e] - zero_p[0, s])), _unit(d)), -1, 1)
            )
            for s, (_, e, d, _) in swings.items()
            if s != pelvis_source
        ]
        self.rest_is_pose = not angles or float(np.median(angles)) <= roll_from
        self.rolled: dict[int, float] = {}
        if self.rest_is_pose:
            return world, pos
        return self._pose(c_quat, swings, pelvis_source, estimate_roll=True)

    def _pose(self, c_quat, swings, pelvis_source, *, estimate_roll: bool) -> tuple:
        """One top-down pass of :meth:`reference_pose`."""
        skeleton = self.source
        rest_q, rest_t = rest_rotations(skeleton)
        zero_q, zero_p = forward_kinematics(rest_q[None], rest_t[None], skeleton.parents)
        zero_q, zero_p = zero_q[0], zero_p[0]
        n = skeleton.n_joints
        world = np.empty((n, 4))
        pos = np.empty((n, 3))
        for s, p in enumerate(skeleton.parents):
            if p < 0:
                world[s] = qmul(c_quat, rest_q[s])
                pos[s] = qrot(c_quat, rest_t[s])
            else:
                world[s] = qmul(world[p], rest_q[s])
                pos[s] = pos[p] + qrot(world[p], rest_t[s])
            if s not in swings:
                continue
            j, end, direction, roll = swings[s]
            inverse = qconj(zero_q[s])
            bone = qrot(world[s], qrot(inverse, zero_p[end] - zero_p[s]))
            world[s] = qmul(qbetween(bone, direction), world[s])
            axis = _unit(direction)
            if roll is not None:
                left, right, target_left = roll
                now = qrot(world[s], qrot(inverse, zero_p[left] - zero_p[right]))
                a = now - np.dot(now, axis) * axis
                b = target_left - np.dot(target_left, axis) * axis
                if np.linalg.norm(a) > _EPS and np.linalg.norm(b) > _EPS:
                    angle = np.arctan2(np.dot(np.cross(a, b), axis), np.dot(a, b))
                    world[s] = qmul(_about(axis, angle), world[s])
            elif s != pelvis_source and estimate_roll:
                joint_world, parent_world = self.chain_world(j, world)
                rest_local = self.t_rest_q[j]
                local = (
                    joint_world if parent_world is None else qmul(qconj(parent_world), joint_world)
                )
                deviation = qmul(qconj(rest_local), local)
                twist = _twist(deviation, _unit(qrot(qconj(self.T0[j]), direction)))
                mean = float(np.arctan2(np.sin(twist).mean(), np.cos(twist).mean()))
                world[s] = qmul(_about(axis, mean), world[s])
                self.rolled[s] = mean
        return world, pos


def retarget(
    source: Motion,
    target: Skeleton,
    joint_map: JointMap,
    options: RetargetOptions | None = None,
    *,
    rest_lowest: float | None = None,
) -> Retargeted:
    """Retarget ``source`` onto ``target`` (see the module notes).

    Parameters
    ----------
    source
        The motion, in its own units and axes; its skeleton's rest pose (all
        channels zero for a BVH) may be any shape (T pose, A pose, or bones
        along their local axes as in Rokoko and Bandai-Namco files).
    target
        The character's skeleton; its ``rest_local`` is the rest pose ``T_0``
        and gives every bone length (target units, normally metres), the
        character y up and facing +z.
    joint_map
        Target joint → source joint pairs (:func:`usdanim.motion.joint_map.map_joints`)
        and the roles of both skeletons (legs, feet, hips, head).
    rest_lowest
        Lowest point of the character's mesh at rest (target units); the feet
        keep their rest clearance above it. Default: the lowest foot joint.

    Returns
    -------
    Retargeted
        Its ``motion`` has the source's frames and frame time.
    """
    options = options or RetargetOptions()
    t_names, s_names = list(target.names), list(source.skeleton.names)
    if source.n_frames == 0:
        raise InputError("the motion has no frames")
    drive = np.full(target.n_joints, -1, dtype=np.int64)
    pairs = []
    for t, s in joint_map.pairs:
        if t not in t_names or s not in s_names:
            raise InputError(f"the joint map pairs {t!r} with {s!r}, not joints of these skeletons")
        ti, si = t_names.index(t), s_names.index(s)
        drive[ti] = si
        pairs.append((ti, si))
    if not pairs:
        raise InputError("no joint of the motion maps to the character")
    t_role = {r: t_names.index(n) for n, r in joint_map.target_roles.items() if n in t_names}
    s_role = {r: s_names.index(n) for n, r in joint_map.source_roles.items() if n in s_names}

    tp = t_role.get("hips", -1)
    tp = tp if tp >= 0 and drive[tp] >= 0 else min(t for t, _ in pairs)
    pelvis = (tp, int(drive[tp]))

    # The source at every frame (its own axes), then turned by C.
    S, P = forward_kinematics(source.rotations, source.translations, source.skeleton.parents)
    up, facing = detect_orientation(P, s_role, options.up, options.facing)
    C = source_rotation(up, facing)
    c_quat = Rotation.from_matrix(C).as_quat()
    S, P = qmul(c_quat, S), qrot(c_quat, P)

    # Target rest, and the source posed into it (the reference pose).
    t_rest_q, t_rest_t = rest_rotations(target)
    T0, X0 = forward_kinematics(t_rest_q[None], t_rest_t[None], target.parents)
    T0, X0 = T0[0], X0[0]
    ends = _bones(target, source.skeleton, drive, X0)
    swings: dict[int, tuple] = {}
    bones: dict[str, tuple[str, str, str]] = {}
    for j in range(target.n_joints):
        sj, c = int(drive[j]), int(ends[j])
        if sj >= 0 and c >= 0 and sj not in swings:
            swings[sj] = (j, int(drive[c]), X0[c] - X0[j], None)
            bones[t_names[j]] = (t_names[c], s_names[sj], s_names[int(drive[c])])
    legs = ("thigh.L", "thigh.R")
    if pelvis[1] in swings and all(k in t_role and k in s_role for k in legs):
        sl, sr = s_role[legs[0]], s_role[legs[1]]
        parents = source.skeleton.parents
        if descends(parents, sl, pelvis[1]) and descends(parents, sr, pelvis[1]):
            j, end, direction, _ = swings[pelvis[1]]
            left = X0[t_role[legs[0]]] - X0[t_role[legs[1]]]
            swings[pelvis[1]] = (j, end, direction, (sl, sr, left))
    solver = _Solver(source.skeleton, target, drive, ends, S, P, T0, X0, t_rest_q)
    W_ref, P_ref = solver.reference_pose(c_quat, swings, pelvis[1], np.radians(_TRUST_REST_DEG))

    n_frames = source.n_frames
    world = np.empty((n_frames, target.n_joints, 4))
    local = np.empty((n_frames, target.n_joints, 4))
    for j in range(target.n_joints):
        p = int(target.parents[j])
        world[:, j] = solver.joint_world(j, W_ref, None if p < 0 else world[:, p])
        local[:, j] = world[:, j] if p < 0 else qmul(qconj(world[:, p]), world[:, j])
    local /= np.linalg.norm(local, axis=-1, keepdims=True)

    # Root travel: the source pelvis' displacement, scaled, plus the ground offset.
    if options.leg_ratio is not None:
        k = float(options.leg_ratio)
    else:
        k = _leg_ratio(t_role, s_role, X0, P_ref, pelvis)
    travel = k * (P[:, pelvis[1]] - P[0, pelvis[1]])
    if options.in_place:
        travel[:, [0, 2]] = 0.0
    root = tp
    while target.parents[root] >= 0:
        root = int(target.parents[root])
    translations = np.tile(t_rest_t, (n_frames, 1, 1))
    translations[:, root] += travel

    feet = _feet(t_role, target, X0)
    _, X = forward_kinematics(local, translations, target.parents)
    lowest_rest = float(X0[feet, 1].min())
    base = lowest_rest if rest_lowest is None else float(rest_lowest)
    desired = (base if options.ground is None else options.ground) + (lowest_rest - base)
    offset = desired - float(X[:, feet, 1].min())
    translations[:, root, 1] += offset

    if target.blends:  # no source joint drives them: they follow their drivers
        local, translations = fill_blends(target, local, translations)
    motion = Motion(target, local, translations, source.frame_time)
    log.info(
        "retargeted %d frames: %d of %d target joints driven; source up %s, facing %s; "
        "leg ratio %.4g, ground offset %.4g; %s",
        n_frames,
        len(pairs),
        target.n_joints,
        up,
        facing,
        k,
        offset,
        "bone roll from the source's rest"
        if solver.rest_is_pose
        else "the source's rest is not a standing pose: bone roll estimated from the motion",
    )
    return Retargeted(
        motion,
        C,
        k,
        offset,
        (t_names[pelvis[0]], s_names[pelvis[1]]),
        bones,
        tuple(t_names[f] for f in feet),
        up,
        facing,
        solver.rest_is_pose,
    )
