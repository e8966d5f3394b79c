"""Pose to the picture (fitting step 2): 2D inverse kinematics in the view plane.

Section 3 of the paper: "modify the template model's pose if it differs too
much from the character pose in the image". Given 2D targets for some joints
(world x, y after placement: the camera looks down -z), each bone is turned
about the view axis (z) through its joint so that it points at its child's
target; the mesh follows by linear blend skinning (:mod:`usdanim.skinning`).

Rules, in topological order (parents first, so each joint is aimed after
everything above it has moved):

- A joint is turned only if at least one child (through zero-length helper
  joints, which CMU-style skeletons have at the hips) has a target. With
  several such children the turn is their length-weighted mean angle.
- The turn aims the bone from the joint's *current* position at the child's
  target (an "aim" step rather than copying the target direction, so a joint
  that could not reach its own target still points the right way).
- Roots are not turned: the global placement is step 1's.
- A joint without a target of its own below one with a target (CMU's
  ``Neck1``) is not turned by more than ``max_free_turn`` toward a child's
  target.
- By default only directions change; bone lengths stay the template's.
  With ``stretch`` (what the fit uses) each bone aimed at exactly one child
  is then also lengthened or shortened along itself so the child's projection
  lands on its target (the factor clamped to [1/2, 2]): the mesh follows by
  a scale along the bone in the skinning of that bone's vertices
  (:func:`stretch_bones`), so the template's elbow is at the drawn elbow
  *before* the skin fit, and the fit's correspondences see limbs of the
  drawn proportions.

Two passes are made; the second corrects for children whose own turn moved
grandchildren that were aimed at.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

import numpy as np

from usdanim.skinning import skin_points, skinning_matrices

__all__ = [
    "rotate_about_z",
    "aim_in_view_plane",
    "stretch_bones",
    "stretched_skinning",
    "pose_template",
]

#: Bones are stretched at most by this factor (or shrunk by its inverse).
MAX_STRETCH = 2.0


def rotate_about_z(angle: float, pivot: np.ndarray) -> np.ndarray:
    """(4, 4) row-vector matrix turning points by ``angle`` (radians, counter-clockwise
    seen from +z) about the line through ``pivot`` (3,) parallel to z."""
    c, s = np.cos(angle), np.sin(angle)
    rot = np.eye(4)
    rot[:2, :2] = [[c, s], [-s, c]]
    to = np.eye(4)
    to[3, :3] = -np.asarray(pivot, dtype=np.float64)
    back = np.eye(4)
    back[3, :3] = pivot
    return to @ rot @ back


def _subtrees(parents: np.ndarray) -> list[np.ndarray]:
    n = len(parents)
    desc = [[j] for j in range(n)]
    for j in range(n - 1, -1, -1):  # children after parents: gather bottom-up
        p = parents[j]
        if p >= 0:
            desc[p].extend(desc[j])
    return [np.array(sorted(d), dtype=np.int64) for d in desc]


def _aim_children(parents: np.ndarray, world: np.ndarray, has_target: np.ndarray,
                  min_length: float) -> list[list[int]]:  # fmt: skip
    """For each joint, the nearest descendants with a target along each child branch,
    skipping zero-length helper bones."""
    n = len(parents)
    kids: list[list[int]] = [[] for _ in range(n)]
    for c in range(n):
        if parents[c] >= 0:
            kids[parents[c]].append(c)
    pos = world[:, 3, :2]
    out: list[list[int]] = [[] for _ in range(n)]
    for j in range(n):
        stack = list(kids[j])
        while stack:
            c = stack.pop()
            if np.linalg.norm(pos[c] - pos[j]) < min_length:
                stack.extend(kids[c])  # a helper sitting on j: look through it
            elif has_target[c]:
                out[j].append(c)
    return out


def aim_in_view_plane(
    world: np.ndarray,
    parents: np.ndarray,
    targets: Mapping[int, np.ndarray],
    *,
    passes: int = 2,
    min_length: float = 1e-6,
    max_free_turn: float = np.pi,
) -> np.ndarray:
    """(J, 4, 4) world transforms with bones turned about z to aim at the targets.

    Parameters
    ----------
    world : (J, 4, 4)
        Joint world transforms to start from (USD row-vector convention).
    parents : (J,)
    targets : {joint index: (2,) world x, y}
    max_free_turn
        Radians: a joint without a target of its own whose parent has one
        (it sits the template's bone length from a drawn joint: CMU's
        ``Neck1`` below the drawn ``Neck``) is not turned toward a child's
        target that would turn it by more than this (the child's target lies
        behind it: the template's bone above it is longer than the drawn one, as
        a short drawn neck under a big head, and turned it would hang the
        child's subtree upside down). ``pi`` turns always.
    """
    w = np.array(world, dtype=np.float64)
    par = np.asarray(parents, dtype=np.int64)
    has = np.zeros(len(par), dtype=bool)
    goal = np.zeros((len(par), 2))
    for j, t in targets.items():
        has[int(j)] = True
        goal[int(j)] = np.asarray(t, dtype=np.float64)[:2]
    subtree = _subtrees(par)
    for _ in range(passes):
        aims = _aim_children(par, w, has, min_length)
        for j in range(len(par)):
            if par[j] < 0 or not aims[j]:
                continue
            pj = w[j, 3, :3]
            angles, weights = [], []
            for c in aims[j]:
                cur = w[c, 3, :2] - pj[:2]
                want = goal[c] - pj[:2]
                if np.linalg.norm(cur) < min_length or np.linalg.norm(want) < min_length:
                    continue
                d = np.arctan2(want[1], want[0]) - np.arctan2(cur[1], cur[0])
                d = float(np.arctan2(np.sin(d), np.cos(d)))
                if not has[j] and has[par[j]] and abs(d) > max_free_turn:
                    continue  # a joint not given turned past the target's back
                angles.append(d)
                weights.append(np.linalg.norm(cur))
            if not angles:
                continue
            z = np.sum(np.array(weights) * np.exp(1j * np.array(angles)))
            m = rotate_about_z(float(np.angle(z)), pj)
            sub = subtree[j]
            w[sub] = w[sub] @ m
    return w


def stretch_bones(
    world: np.ndarray,
    parents: np.ndarray,
    targets: Mapping[int, np.ndarray],
    *,
    min_length: float = 1e-6,
    limit: float = MAX_STRETCH,
) -> tuple[np.ndarray, np.ndarray]:
    """Lengthen or shorten bones along themselves so aimed children reach their targets.

    Parents first; a joint with exactly one aimed child (:func:`aim_in_view_plane`'s
    rule, through zero-length helpers) gets the factor ``s`` = target distance /
    current distance in the view plane (clamped to ``[1/limit, limit]``); the
    child's subtree moves by ``(s - 1)`` times the bone's 3D vector, so its
    projection lands on the target when unclamped (a bone turned to aim at it
    is parallel to it in the view plane).

    Returns ``(world (J, 4, 4), scale (J, 3, 3))``: the moved world transforms
    and, per joint, the scale along its bone in its own (local) frame (identity
    for joints not stretched), for :func:`stretched_skinning`.
    """
    w = np.array(world, dtype=np.float64)
    par = np.asarray(parents, dtype=np.int64)
    n = len(par)
    has = np.zeros(n, dtype=bool)
    goal = np.zeros((n, 2))
    for j, t in targets.items():
        has[int(j)] = True
        goal[int(j)] = np.asarray(t, dtype=np.float64)[:2]
    subtree = _subtrees(par)
    scale = np.tile(np.eye(3), (n, 1, 1))
    for j in range(n):
        aims = _aim_children(par, w, has, min_length)[j]
        if par[j] < 0 or len(aims) != 1:
            continue
        c = aims[0]
        bone = w[c, 3, :3] - w[j, 3, :3]
        cur = float(np.linalg.norm(bone[:2]))
        want = float(np.linalg.norm(goal[c] - w[j, 3, :2]))
        if cur < min_length or want < min_length:
            continue
        s = float(np.clip(want / cur, 1.0 / limit, limit))
        w[subtree[c], 3, :3] += (s - 1.0) * bone
        d = bone @ np.linalg.inv(w[j, :3, :3])  # the bone in j's frame (row vectors)
        d /= np.linalg.norm(d)
        scale[j] = np.eye(3) + (s - 1.0) * np.outer(d, d)
    return w, scale


def stretched_skinning(bind_world: np.ndarray, posed_world: np.ndarray,
                       scale: np.ndarray) -> np.ndarray:  # fmt: skip
    """(J, 4, 4) ``inverse(bind) @ S @ posed``: LBS matrices with each joint's bone scale."""
    s4 = np.tile(np.eye(4), (len(scale), 1, 1))
    s4[:, :3, :3] = scale
    return np.linalg.inv(np.asarray(bind_world, dtype=np.float64)) @ s4 @ posed_world


def pose_template(template, targets: Mapping[str, np.ndarray], *, stretch: bool = False,
                  **options):  # fmt: skip
    """The template re-posed (bind pose = the picture's pose) to aim at 2D joint targets.

    Parameters
    ----------
    template
        A :class:`usdanim.template.Template`.
    targets
        ``{joint name: (x, y) world}`` (after placement); unknown names are
        the caller's to report.
    stretch
        Also change bone lengths so the targets are reached (:func:`stretch_bones`).
    options
        Passed to :func:`aim_in_view_plane`.

    Returns
    -------
    Template
        Same skeleton, weights and UVs; ``points`` skinned by LBS and
        ``bind_world`` the posed joint transforms.
    """
    names = list(template.skeleton.names)
    by_index = {names.index(n): np.asarray(t, dtype=np.float64) for n, t in targets.items()}
    parents = template.skeleton.parents
    posed = aim_in_view_plane(template.bind_world, parents, by_index, **options)
    if stretch:
        posed, scale = stretch_bones(posed, parents, by_index)
        skin = stretched_skinning(template.bind_world, posed, scale)
    else:
        skin = skinning_matrices(template.bind_world, posed)
    points = skin_points(template.points, template.joint_indices, template.joint_weights, skin)
    return replace(template, points=points, bind_world=posed)
