"""Automatic skin weights by bone heat diffusion (Baran & Popović 2007, "Automatic
rigging and animation of 3D characters", reference [2] of the paper).

For every joint ``i`` the weights ``w_i`` over the mesh vertices solve

    (-Δ + H) w_i = H p_i

where ``Δ`` is the cotangent Laplacian (``Δ = -A⁻¹ L`` with ``L`` the
positive semi-definite cotangent stiffness matrix and ``A`` the barycentric
vertex areas), ``H`` is diagonal with ``H_jj = k c / d_j²`` for the distance
``d_j`` from vertex ``j`` to its nearest *visible* bone (``k`` bones tied at
that distance), and ``p_i[j]`` is ``1/k`` if one of joint ``i``'s bones is among
them, else 0. Multiplying by ``A`` gives the symmetric positive definite
system ``(L + A H) w_i = A H p_i``, factorised once (scipy ``splu``) and solved
for all joints at once. Since the ``p_i`` sum to 1 and ``L`` annihilates
constants, the weights of a vertex sum to 1 before truncation to the
strongest ``max_influences``.

Visibility (an approximation, documented here): the segment from a vertex to
its closest point on a bone is sampled at ``_SAMPLES`` = 10 evenly spaced points
(the last one the bone point itself); a sample is *outside* when it lies beyond
the tangent plane of its nearest mesh vertex (the pseudo-normal sign test of
signed distance, with the nearest vertex standing for the nearest surface
point). It costs one k-d tree query per sample instead of ray-mesh
intersections and works on open meshes. The bone counts as visible when at most
``_MAX_OUTSIDE`` = 4 of the 10 samples (40 %) are outside. The strict test (no
sample outside, as in Pinocchio) treats the thin gaps between fingers and the
mouth cavity as occluders, so finger and jaw vertices lose the bone inside
their own finger or head to one across the gap; a segment that only crosses
such a gap is mostly inside. A bone reached mostly through air (a chest vertex
and the upper arm across the armpit; tests/test_weights.py puts a bone outside
a capsule) stays hidden. On the MakeHuman mesh with its CMU rig
this raises agreement with the artist's dominant bone from 69.3 % to 76.9 %, and
keeps the built-in body's nearest-bone agreement at 96 %. Up to ``_CANDIDATES``
nearest bones are tested per vertex, the next one only where the nearer ones
are hidden (or tied in distance with the nearest visible one).
"""

from __future__ import annotations

import logging

import numpy as np

from usdanim.template.model import Bones

__all__ = [
    "cotangent_laplacian",
    "vertex_areas",
    "vertex_normals",
    "point_segment_distance",
    "heat_weights",
    "limit_influences",
]

logger = logging.getLogger(__name__)

_SAMPLES = 10  # evenly spaced samples along vertex -> bone (the last at the bone) for visibility
_MAX_OUTSIDE = 4  # a bone stays visible with at most this many samples outside (40 %)
_CANDIDATES = 4  # nearest bones tested for visibility per vertex
_TIE = 1e-6  # relative distance tolerance for bones at the same distance


def cotangent_laplacian(points: np.ndarray, faces: np.ndarray):
    """Cotangent stiffness matrix ``L`` (V, V) scipy CSR, symmetric positive semi-definite.

    ``L_ij = -(cot α_ij + cot β_ij) / 2`` for an edge ``ij`` and ``L_ii = -Σ_j L_ij``,
    so ``wᵀ L w`` is the Dirichlet energy of the piecewise-linear function ``w``.
    Cotangents of degenerate triangles are bounded (their area is floored).
    """
    from scipy import sparse

    p = np.asarray(points, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = len(p)
    rows, cols, vals = [], [], []
    for k in range(3):
        i, j, o = f[:, (k + 1) % 3], f[:, (k + 2) % 3], f[:, k]
        u, v = p[i] - p[o], p[j] - p[o]
        cross = np.linalg.norm(np.cross(u, v), axis=1)
        dot = np.einsum("ij,ij->i", u, v)
        scale = np.einsum("ij,ij->i", u, u) + np.einsum("ij,ij->i", v, v)
        cot = dot / np.maximum(cross, 1e-12 * np.maximum(scale, 1e-300))
        w = 0.5 * cot
        rows += [i, j]
        cols += [j, i]
        vals += [-w, -w]
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    v = np.concatenate(vals)
    off = sparse.coo_matrix((v, (r, c)), shape=(n, n)).tocsr()
    diag = -np.asarray(off.sum(axis=1)).ravel()
    return (off + sparse.diags(diag)).tocsr()


def vertex_areas(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V,) barycentric vertex areas: a third of the area of each incident triangle."""
    tri = np.asarray(points, dtype=np.float64)[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    out = np.zeros(len(points))
    np.add.at(out, np.asarray(faces).ravel(), np.repeat(area / 3.0, 3))
    return out


def vertex_normals(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) unit area-weighted vertex normals (zero for unreferenced vertices)."""
    tri = np.asarray(points, dtype=np.float64)[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    out = np.zeros((len(points), 3))
    for k in range(3):
        np.add.at(out, np.asarray(faces)[:, k], fn)
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return np.divide(out, norm, out=np.zeros_like(out), where=norm > 0)


def point_segment_distance(
    points: np.ndarray, start: np.ndarray, end: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Distances and closest points from (V, 3) points to (B, 3) segments.

    Returns
    -------
    distance : (V, B) float64
    closest : (V, B, 3) float64
    """
    p = np.asarray(points, dtype=np.float64)[:, None, :]
    a = np.asarray(start, dtype=np.float64)[None]
    ab = np.asarray(end, dtype=np.float64)[None] - a
    denom = np.maximum(np.einsum("ijk,ijk->ij", ab, ab), 1e-300)
    t = np.clip(np.einsum("ijk,ijk->ij", p - a, ab) / denom, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.linalg.norm(p - closest, axis=2), closest


def _visible(points, normals, tree, which, closest, tol) -> np.ndarray:
    """(N,) bool: does the segment from vertex ``which[i]`` to ``closest[i]`` stay mostly inside.

    Visible when at most ``_MAX_OUTSIDE`` of ``_SAMPLES`` points along it lie outside
    the tangent plane of their nearest vertex (module docstring).
    """
    start = points[which]
    s = np.arange(1, _SAMPLES + 1) / _SAMPLES
    q = start[:, None, :] + s[None, :, None] * (closest - start)[:, None, :]  # (N, S, 3)
    q = q.reshape(-1, 3)
    _, near = tree.query(q)
    side = np.einsum("ij,ij->i", q - points[near], normals[near]).reshape(len(which), _SAMPLES)
    return np.count_nonzero(side > tol, axis=1) <= _MAX_OUTSIDE


def heat_weights(
    points: np.ndarray,
    faces: np.ndarray,
    bone_set: Bones,
    *,
    n_joints: int,
    max_influences: int = 4,
    heat: float = 4.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Bone-heat skin weights (see the module docstring for the equations).

    Parameters
    ----------
    points : (V, 3) float64
        Bind-pose vertices, world units.
    faces : (F, 3) int64
        Triangles.
    bone_set : Bones
        Segments and the joint each belongs to (:func:`usdanim.template.model.bones`).
    n_joints : int
        Number of joints J (joints without bones get no weight).
    max_influences : int
        K, the most joints kept per vertex.
    heat : float
        The constant ``c`` of ``H_jj = c / d_j²`` in this system's scaling (our
        ``L`` is the half-cotangent stiffness and ``A`` barycentric areas; the
        paper's ``c = 1`` in Pinocchio's own discretisation corresponds to about
        3 here). We use 4: with the tolerant visibility more vertices see their
        own bone, and the stronger pull keeps the short CMU hip and lower-back
        bones from being washed out by their long neighbours (built-in body
        nearest-bone agreement 96.0 %, MakeHuman artist agreement 76.9 %; c = 2 gives
        94.4 % and 76.2 %).

    Returns
    -------
    joint_indices : (V, K) int64
    joint_weights : (V, K) float64
        Sorted descending, each row summing to 1 (unused slots have weight 0).
    """
    from scipy import sparse
    from scipy.sparse.csgraph import connected_components
    from scipy.sparse.linalg import splu
    from scipy.spatial import cKDTree

    p = np.asarray(points, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n, n_bones = len(p), len(bone_set)
    if n_bones == 0:
        raise ValueError("no bones to compute weights from (every bone has zero length)")
    dist, closest = point_segment_distance(p, bone_set.start, bone_set.end)
    size = float(np.ptp(p, axis=0).max()) or 1.0
    dist = np.maximum(dist, 1e-4 * size)

    # Nearest visible bone among the closest few.
    n_cand = min(_CANDIDATES, n_bones)
    order = np.argsort(dist, axis=1, kind="stable")[:, :n_cand]
    cand_d = np.take_along_axis(dist, order, axis=1)
    cand_q = np.take_along_axis(closest, order[..., None], axis=1)
    normals = vertex_normals(p, f)
    tree = cKDTree(p)
    vis = np.zeros(order.shape, dtype=bool)
    d_seen = np.full(n, np.inf)  # distance of the nearest visible bone found so far
    for c in range(n_cand):
        # Test the next-nearest bone only where the nearer ones are hidden, or where it
        # ties with the nearest visible one (a shared joint point).
        rows = np.flatnonzero(cand_d[:, c] <= d_seen * (1 + _TIE))
        vis[rows, c] = _visible(p, normals, tree, rows, cand_q[rows, c], 1e-3 * size)
        d_seen = np.where(vis[:, c], np.minimum(d_seen, cand_d[:, c]), d_seen)
    masked = np.where(vis, cand_d, np.inf)
    d_min = masked.min(axis=1)
    seen = np.isfinite(d_min)

    # Components of the mesh that see no bone at all take the nearest bones instead.
    adj = sparse.coo_matrix((np.ones(f.size), (f.ravel(), np.roll(f, 1, axis=1).ravel())), (n, n))
    _, label = connected_components(adj, directed=False)
    lit = np.bincount(label, weights=seen.astype(float), minlength=label.max() + 1) > 0
    blind = ~lit[label]
    masked[blind] = cand_d[blind]
    d_min[blind] = cand_d[blind, 0]
    tied = masked <= d_min[:, None] * (1 + _TIE)
    k = tied.sum(axis=1)
    h = np.where(k > 0, heat * k / d_min**2, 0.0)
    h[~np.isfinite(h)] = 0.0

    # p_i: 1/k on the tied nearest visible bones, summed per owning joint.
    owner = bone_set.joint[order]
    joints, col = np.unique(owner[tied], return_inverse=True)
    rhs = np.zeros((n, len(joints)))
    rows = np.nonzero(tied)[0]
    np.add.at(rhs, (rows, col), 1.0 / k[rows])

    area = vertex_areas(p, f)
    area = np.maximum(area, 1e-12 * max(area.max(), 1e-300))
    system = (cotangent_laplacian(p, f) + sparse.diags(area * h)).tocsc()
    # A symmetric positive definite system: minimum degree on A + A^T, no pivoting.
    lu = splu(
        system,
        permc_spec="MMD_AT_PLUS_A",
        diag_pivot_thresh=0.0,
        options={"SymmetricMode": True},
    )
    weights = lu.solve(np.asfortranarray(rhs * (area * h)[:, None]))
    logger.debug("heat weights: %d vertices, %d bones, %d joints", n, n_bones, len(joints))

    dense = np.zeros((n, n_joints))
    dense[:, joints] = weights
    return limit_influences(dense, max_influences, fallback=bone_set.joint[order[:, 0]])


def limit_influences(
    dense: np.ndarray, max_influences: int = 4, *, fallback: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Keep each row's strongest ``max_influences`` weights, normalised and sorted.

    Parameters
    ----------
    dense : (V, J) float
        Weights; negative values are clipped to 0.
    max_influences : int
        K.
    fallback : (V,) int, optional
        Joint given weight 1 where a row has no positive weight (else ValueError).

    Returns
    -------
    joint_indices : (V, K) int64, joint_weights : (V, K) float64
    """
    w = np.clip(np.asarray(dense, dtype=np.float64), 0.0, None)
    n, j = w.shape
    kk = min(max_influences, j)
    top = np.argsort(-w, axis=1, kind="stable")[:, :kk]
    tw = np.take_along_axis(w, top, axis=1)
    total = tw.sum(axis=1)
    empty = total <= 0
    if np.any(empty):
        if fallback is None:
            raise ValueError(f"{int(empty.sum())} vertices have no weight")
        top[empty, 0] = np.asarray(fallback)[empty]
        top[empty, 1:] = 0
        tw[empty] = 0.0
        tw[empty, 0] = 1.0
        total = tw.sum(axis=1)
    tw = tw / total[:, None]
    top = np.where(tw > 0, top, 0)
    if kk < max_influences:
        top = np.pad(top, ((0, 0), (0, max_influences - kk)))
        tw = np.pad(tw, ((0, 0), (0, max_influences - kk)))
    return top.astype(np.int64), tw
