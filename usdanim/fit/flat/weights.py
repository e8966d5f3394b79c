"""Skin weights for the flat character: bone heat in the picture plane.

Pinocchio's bone heat (Baran and Popović 2007), as :func:`usdanim.template.weights.heat_weights`
computes it for a closed surface, but on the flat sheet, with every bone seen: a
flat cut-out has no occluding surface, so the visibility test (rays from a vertex to
its bone, against the mesh) is left out. For each joint ``j`` the weights ``w_j``
solve

    (L + A H) w_j = A H p_j

with ``L`` the cotangent Laplacian of the sheet, ``A`` the vertices' barycentric
areas, ``H = diag(heat / d_i^2)`` (``d_i`` the distance from vertex ``i`` to its
nearest bone segment) and ``p_j`` 1 where ``j`` owns the nearest bone (shared among
ties). "Nearest" is measured in each bone's own half-width when ``width_at`` is given
(``d / w_b``, ``w_b`` the sheet's half-width along the bone's middle half): a drawn
torso is several times wider than an arm hanging beside it, and by plain distance the
torso's sides belong to the arm (raising the arm then drags the shirt up with it); by
distance over width they belong to the spine. The system is factorised once
(``splu``) and solved for every joint. The bones are the skeleton's segments in the
plane, a joint to each child, a leaf continuing its parent's bone for half its length;
zero-length ones (helpers sitting on their parent) own nothing.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from usdanim.template.model import Bones, joint_bones
from usdanim.template.weights import (
    cotangent_laplacian,
    limit_influences,
    point_segment_distance,
    vertex_areas,
)

__all__ = ["HEAT", "INFLUENCES", "plane_bones", "bone_widths", "flat_weights"]

#: The heat constant on the sheet (measured: the stretch of the walk, module notes of
#: :mod:`usdanim.fit.flat.pipeline`).
HEAT = 1.0
#: Joints per vertex.
INFLUENCES = 4


def plane_bones(joints: np.ndarray, parents: np.ndarray, *, min_length: float = 1e-6) -> Bones:
    """The bone segments of joints (J, 3) with ``parents`` (J,), as
    :func:`usdanim.template.model.bones` makes them for a template without bone tails."""
    return joint_bones(joints, parents, min_length=min_length)


def bone_widths(bone_set: Bones, width_at: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """(B,) each bone's half-width: the median of ``width_at`` over nine points of its
    middle half, at least a hundredth of the longest bone."""
    t = np.linspace(0.25, 0.75, 9)
    pts = bone_set.start[:, None] + t[None, :, None] * (bone_set.end - bone_set.start)[:, None]
    w = np.asarray(width_at(pts.reshape(-1, 3)), dtype=np.float64).reshape(len(bone_set), -1)
    floor = 0.01 * float(np.linalg.norm(bone_set.end - bone_set.start, axis=1).max())
    return np.maximum(np.median(w, axis=1), floor)


def flat_weights(
    points: np.ndarray,
    faces: np.ndarray,
    joints: np.ndarray,
    parents: np.ndarray,
    *,
    heat: float = HEAT,
    influences: int = INFLUENCES,
    width_at: Callable[[np.ndarray], np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Bone-heat weights of the flat sheet ``points`` (V, 3), ``faces`` (F, 3) for the
    joints (J, 3) with ``parents`` (module notes); returns ``(joint_indices,
    joint_weights)`` (V, K), rows summing to 1, sorted descending. ``width_at`` maps
    (N, 3) world points to the sheet's half-width there (N,) (metres), for the bones'
    widths (:func:`bone_widths`)."""
    from scipy import sparse
    from scipy.sparse.linalg import splu

    p = np.asarray(points, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    bone_set = plane_bones(joints, parents)
    if not len(bone_set):
        raise ValueError("no bones to compute weights from (every bone has zero length)")
    dist, _ = point_segment_distance(p, bone_set.start, bone_set.end)
    size = float(np.ptp(p, axis=0).max()) or 1.0
    dist = np.maximum(dist, 1e-4 * size)
    scaled = dist if width_at is None else dist / bone_widths(bone_set, width_at)[None]
    s_min = scaled.min(axis=1)
    tied = scaled <= s_min[:, None] * (1 + 1e-6)
    k = tied.sum(axis=1)
    d_min = np.where(tied, dist, np.inf).min(axis=1)
    h = heat * k / d_min**2
    joints_used, col = np.unique(bone_set.joint[np.nonzero(tied)[1]], return_inverse=True)
    rows = np.nonzero(tied)[0]
    rhs = np.zeros((len(p), len(joints_used)))
    np.add.at(rhs, (rows, col), 1.0 / k[rows])
    area = vertex_areas(p, f)
    area = np.maximum(area, 1e-12 * max(float(area.max()), 1e-300))
    system = (cotangent_laplacian(p, f) + sparse.diags(area * h)).tocsc()
    lu = splu(system, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
              options={"SymmetricMode": True})  # fmt: skip
    w = lu.solve(np.asfortranarray(rhs * (area * h)[:, None]))
    dense = np.zeros((len(p), len(np.asarray(parents))))
    dense[:, joints_used] = w
    nearest = bone_set.joint[np.argmin(scaled, axis=1)]
    return limit_influences(dense, influences, fallback=nearest)
