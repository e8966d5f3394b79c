"""Thickness adjustment (paper section 4.4): depth scaled by per-bone ratios D'/D.

Bones. Skin weights name joints, and a weight on joint ``b`` moves a vertex
with ``b``'s frame, i.e. with the bone that starts at ``b``; its segment runs
from ``b`` to each child (the nearest one counts when ``b`` has several) and is
the single point ``b`` for a joint without children.

Equations (1)-(2): for each bone, over the silhouette loop vertices ``s_i``
with weight ``w_i`` on it,

    D = Σ w_i d_i / N,     d_i = ‖s_i - B‖.

We normalise by ``N = Σ w_i`` (a weighted mean distance, in metres). The
paper's N is "the number of vertices in S"; any N that is the same before and
after the fit cancels in the ratio ``D'/D`` below, so the choice only changes
the stored D, which this way reads as a distance.

``d_i`` is measured in the view plane (x, y): the skin and skeleton fits move
only x and y, silhouette vertices are exactly where the projected surface is
widest, and the picture measures half-widths in that plane. (In 3D the
unchanged depth components would dilute the ratio; for a limb lying in the
picture plane both agree.)

Equation (3): a vertex with weights ``w_b`` gets ``R = Σ w_b D'_b / D_b``
(weights normalised to sum 1) and its depth offset from its bones is scaled by
R. The offset is measured from ``z_ref = Σ w_b z_b(u_b)``, where ``z_b(u_b)``
is the depth of bone b's segment at the parameter of the vertex's nearest
point on it (in the view plane, before the fit); after the fit the same
parameters are read on the re-fitted, re-depthed bones:

    z' = z'_ref + R (z - z_ref).

Joints: "the joint new z value is simply scaled by the ratio D'/D" - depth
has no natural origin, so we scale each joint's depth offset from
``depth_origin`` (default: the depth of the first root joint) by its own ratio,
``z'_j = z_0 + r_j (z_j - z_0)``.

The head (:func:`round_head`): equations (1)-(3) only scale the template
head's depth by the change of its mean silhouette distance, so a big drawn
head becomes a flat disc front to back. After them, the depth of the head's
vertices (their weight on the head joint and its descendants) is scaled
about the head's middle so that it changes as much as the head's drawn size
(the smaller of its drawn width and height: pigtails, ears or a crown widen
or heighten a drawn head, rarely both) did: the template's head proportions
are kept. The scale is blended by that weight so the neck stays continuous.

Guards: a bone with no silhouette vertex, or with ``D`` below ``min_distance``,
has no measured ratio; it inherits its parent's (roots: 1). Ratios are
clamped to ``clamp`` so one bad correspondence cannot blow a limb up.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from usdanim.skeleton import Skeleton

__all__ = [
    "Thickness",
    "segment_parameters",
    "bone_distances",
    "thickness_ratios",
    "adjust_depth",
    "vertex_ratios",
    "head_weights",
    "round_head",
]

#: Limits of the factor :func:`round_head` scales a head's depth by.
HEAD_SCALE_LIMITS = (0.25, 4.0)


@dataclass(frozen=True)
class Thickness:
    """Per-bone record of the thickness step.

    Attributes
    ----------
    before, after : (J,) float64
        D and D' in metres (NaN where no silhouette vertex is weighted to the bone).
    ratio : (J,) float64
        The ratio used for each bone (measured, inherited or clamped).
    measured : (J,) bool
        Whether the ratio was measured (D and D' defined, D above the guard).
    """

    before: np.ndarray
    after: np.ndarray
    ratio: np.ndarray
    measured: np.ndarray


def _children(parents: np.ndarray) -> list[np.ndarray]:
    par = np.asarray(parents, dtype=np.int64)
    return [np.flatnonzero(par == j) for j in range(len(par))]


def segment_parameters(
    points: np.ndarray, bone: int, joints: np.ndarray, children: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest point of each 2D point (N, 2) on bone ``bone``'s segments.

    Returns the child joint index used (N,) (``bone`` itself for a leaf), the
    segment parameter u in [0, 1] (N,) and the distance (N,), all in the view plane.
    """
    q = np.asarray(points, dtype=np.float64)[:, :2]
    a = joints[bone, :2]
    kids = children[bone]
    if not len(kids):
        return (np.full(len(q), bone), np.zeros(len(q)), np.linalg.norm(q - a, axis=1))
    best_d = np.full(len(q), np.inf)
    best_u = np.zeros(len(q))
    best_c = np.full(len(q), kids[0])
    for c in kids:
        ab = joints[c, :2] - a
        den = float(ab @ ab)
        u = np.clip((q - a) @ ab / den, 0.0, 1.0) if den > 0 else np.zeros(len(q))
        d = np.linalg.norm(q - (a + u[:, None] * ab), axis=1)
        better = d < best_d
        best_d[better], best_u[better], best_c[better] = d[better], u[better], c
    return best_c, best_u, best_d


def _pairs(joint_indices: np.ndarray, joint_weights: np.ndarray, rows: np.ndarray):
    """(row, joint, normalised weight) triples of the non-zero influences of ``rows``."""
    idx = np.asarray(joint_indices, dtype=np.int64)
    w = np.asarray(joint_weights, dtype=np.float64)
    if idx.ndim == 1:
        idx, w = idx[:, None], w[:, None]
    idx, w = idx[rows], w[rows]
    total = w.sum(axis=1, keepdims=True)
    w = w / np.where(total > 0, total, 1.0)
    r, k = np.nonzero(w > 0)
    return r, idx[r, k], w[r, k]


def bone_distances(
    silhouette_points: np.ndarray,
    silhouette_vertices: np.ndarray,
    joints: np.ndarray,
    parents: np.ndarray,
    joint_indices: np.ndarray,
    joint_weights: np.ndarray,
) -> np.ndarray:
    """(J,) weighted mean distance D of the silhouette vertices to each bone (eq. 1-2).

    Parameters
    ----------
    silhouette_points : (n, 2|3)
        Positions of the silhouette loop vertices (x, y used).
    silhouette_vertices : (n,) int
        Their template vertex indices (to read their weights).
    joints : (J, 2|3)
        Joint positions (x, y used).
    parents : (J,)
    joint_indices, joint_weights : (V, k)
        Skin influences of all template vertices.

    Returns NaN for bones no silhouette vertex is weighted to.
    """
    jt = np.asarray(joints, dtype=np.float64)
    s = np.asarray(silhouette_points, dtype=np.float64)
    kids = _children(parents)
    r, b, w = _pairs(joint_indices, joint_weights, np.asarray(silhouette_vertices))
    num = np.zeros(len(jt))
    den = np.zeros(len(jt))
    for bone in np.unique(b):
        sel = b == bone
        _, _, d = segment_parameters(s[r[sel]], int(bone), jt, kids)
        num[bone] = np.sum(w[sel] * d)
        den[bone] = np.sum(w[sel])
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / den, np.nan)


def thickness_ratios(
    before: np.ndarray,
    after: np.ndarray,
    parents: np.ndarray,
    *,
    min_distance: float,
    clamp: tuple[float, float] = (0.25, 4.0),
) -> Thickness:
    """Per-bone ratios D'/D with the guards of the module docstring.

    ``min_distance`` (metres) is the smallest D that is trusted.
    """
    d0 = np.asarray(before, dtype=np.float64)
    d1 = np.asarray(after, dtype=np.float64)
    par = np.asarray(parents, dtype=np.int64)
    measured = np.isfinite(d0) & np.isfinite(d1) & (d0 > min_distance)
    ratio = np.ones(len(d0))
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio[measured] = np.clip(d1[measured] / d0[measured], *clamp)
    for j in range(len(d0)):  # topological order: parents first
        if not measured[j] and par[j] >= 0:
            ratio[j] = ratio[par[j]]
    for arr in (d0, d1, ratio, measured):
        arr.setflags(write=False)
    return Thickness(d0, d1, ratio, measured)


def adjust_depth(
    points: np.ndarray,
    fitted_xy: np.ndarray,
    joints: np.ndarray,
    fitted_joints_xy: np.ndarray,
    parents: np.ndarray,
    joint_indices: np.ndarray,
    joint_weights: np.ndarray,
    ratio: np.ndarray,
    *,
    depth_origin: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """New (V, 3) points and (J, 3) joints with depth scaled by the ratios (eq. 3).

    Parameters
    ----------
    points : (V, 3)
        Template before the fit (world metres).
    fitted_xy : (V, 2)
        Skin-fitted x, y.
    joints : (J, 3)
        Joints before the fit.
    fitted_joints_xy : (J, 2)
        Skeleton-fitted x, y.
    ratio : (J,)
        Per-bone ratio (:attr:`Thickness.ratio`).
    depth_origin
        Depth about which joint depths are scaled; default the first root's.
    """
    p = np.asarray(points, dtype=np.float64)
    jt = np.asarray(joints, dtype=np.float64)
    par = np.asarray(parents, dtype=np.int64)
    r = np.asarray(ratio, dtype=np.float64)
    kids = _children(par)
    z0 = float(jt[int(np.flatnonzero(par < 0)[0]), 2]) if depth_origin is None else depth_origin
    new_jz = z0 + r * (jt[:, 2] - z0)
    rows, bones, w = _pairs(joint_indices, joint_weights, np.arange(len(p)))
    z_ref = np.zeros(len(p))
    z_ref_new = np.zeros(len(p))
    big_r = np.zeros(len(p))
    for bone in np.unique(bones):
        sel = bones == bone
        v = rows[sel]
        child, u, _ = segment_parameters(p[v], int(bone), jt, kids)
        zb = (1 - u) * jt[bone, 2] + u * jt[child, 2]
        zb_new = (1 - u) * new_jz[bone] + u * new_jz[child]
        np.add.at(z_ref, v, w[sel] * zb)
        np.add.at(z_ref_new, v, w[sel] * zb_new)
        np.add.at(big_r, v, w[sel] * r[bone])
    weighted = np.zeros(len(p), dtype=bool)
    weighted[rows] = True
    big_r[~weighted] = 1.0
    z_ref[~weighted] = p[~weighted, 2]
    z_ref_new[~weighted] = p[~weighted, 2]
    out = np.empty_like(p)
    out[:, :2] = np.asarray(fitted_xy, dtype=np.float64)[:, :2]
    out[:, 2] = z_ref_new + big_r * (p[:, 2] - z_ref)
    new_joints = np.empty_like(jt)
    new_joints[:, :2] = np.asarray(fitted_joints_xy, dtype=np.float64)[:, :2]
    new_joints[:, 2] = new_jz
    return out, new_joints


def vertex_ratios(
    joint_indices: np.ndarray, joint_weights: np.ndarray, ratio: np.ndarray
) -> np.ndarray:
    """(V,) R of equation (3): ``Σ w_b r_b`` per vertex (weights normalised), 1 without weights.

    The factor :func:`adjust_depth` scales each vertex's depth offset by.
    """
    idx = np.asarray(joint_indices, dtype=np.int64)
    rows, bones, w = _pairs(idx, joint_weights, np.arange(len(idx)))
    out = np.zeros(len(idx))
    np.add.at(out, rows, w * np.asarray(ratio, dtype=np.float64)[bones])
    weighted = np.zeros(len(idx), dtype=bool)
    weighted[rows] = True
    out[~weighted] = 1.0
    return out


def head_weights(
    skeleton: Skeleton, joint_indices: np.ndarray, joint_weights: np.ndarray
) -> np.ndarray | None:
    """(V,) each vertex's skin weight on the head joint (its ``head`` role) and its descendants.

    None when the skeleton has no joint with the head role.
    """
    from usdanim.motion.joint_map import joint_roles

    roles = joint_roles(skeleton)
    names = [n for n, r in roles.items() if r == "head"]
    if not names:
        return None
    inside = np.zeros(skeleton.n_joints, dtype=bool)
    inside[list(skeleton.names).index(names[0])] = True
    parents = np.asarray(skeleton.parents)
    for j in range(skeleton.n_joints):  # parents come first
        if parents[j] >= 0 and inside[parents[j]]:
            inside[j] = True
    idx = np.asarray(joint_indices, dtype=np.int64)
    w = np.asarray(joint_weights, dtype=np.float64)
    return (w * inside[idx]).sum(axis=1)


def round_head(
    points: np.ndarray,
    head_weight: np.ndarray,
    reference: np.ndarray | None = None,
    *,
    core: float = 0.5,
) -> np.ndarray:
    """(V, 3) points whose head depth follows its drawn size (see the module notes).

    ``points`` (V, 3) world metres after the fit; ``head_weight`` (V,) from
    :func:`head_weights`; ``reference`` (V, 3) the template before the fit.
    A head's drawn size is the smaller of the x and y extents, its depth the
    z extent, of the vertices with a head weight of at least ``core``. The
    depth becomes the reference's depth times the change of the drawn size
    (the template's head proportions kept; a template fitted to its own
    projection is unchanged), or, without a reference, the drawn size (a
    round head). Each vertex's depth offset from the middle of the head's
    depth range is scaled by ``1 + weight * (k - 1)`` (``k`` the depth's
    factor, clamped to :data:`HEAD_SCALE_LIMITS`). Unchanged when there is no
    such vertex.
    """
    p = np.array(points, dtype=np.float64)
    w = np.clip(np.asarray(head_weight, dtype=np.float64), 0.0, 1.0)
    sel = w >= core
    if sel.sum() < 4:
        return p

    def extents(q: np.ndarray) -> tuple[float, float]:
        # pigtails, ears or a crown widen or heighten a drawn head, rarely both
        return min(float(np.ptp(q[sel, 0])), float(np.ptp(q[sel, 1]))), float(np.ptp(q[sel, 2]))

    size, depth = extents(p)
    target = size
    if reference is not None:
        ref_size, ref_depth = extents(np.asarray(reference, dtype=np.float64))
        if ref_size <= 0 or ref_depth <= 0:
            return p
        target = ref_depth * size / ref_size
    if size <= 0 or depth <= 0:
        return p
    k = float(np.clip(target / depth, *HEAD_SCALE_LIMITS))
    middle = (p[sel, 2].min() + p[sel, 2].max()) / 2.0
    p[:, 2] = middle + (p[:, 2] - middle) * (1.0 + w * (k - 1.0))
    return p
