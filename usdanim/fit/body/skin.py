"""Skin fitting (paper section 4.2): the T ⇒ I step of Igarashi et al. 2005.

The projected template is treated as a 2D triangle mesh (z kept). Igarashi's
first, "scale-free" step expresses each vertex ``v_a`` of a triangle in the
frame of its opposite edge ``(v_o, v_b)``::

    v_a = v_o + x (v_b - v_o) + y R90 (v_b - v_o)

with ``(x, y)`` taken from the rest shape, and minimises the squared distance
of every vertex to where its two neighbours put it. Writing 2D points as
complex numbers (``R90`` is multiplication by ``i``) the local coordinate is
``c = x + iy = (p_a - p_o) / (p_b - p_o)`` and the error of ``v_a`` is
``|z_a - z_o - c (z_b - z_o)|² = |r_t|² / |p_b - p_o|²`` where

    r_t = (p_2 - p_1) z_0 + (p_0 - p_2) z_1 + (p_1 - p_0) z_2

is the *same* complex residual for all three vertices of the triangle: it is
zero exactly when the deformed triangle is similar (rotated, scaled, moved,
never mirrored) to the rest one. So the energy is rotation- and scale-free and
limbs may grow fatter or thinner, as the paper wants.

Weighting (what the projection forces on us). Igarashi weights the three
vertex errors equally, i.e. triangle ``t`` by ``Σ_k 1/|e_k|²``: triangles seen
edge-on at the silhouette have edges of ~zero projected length and that weight
explodes (NaNs, a singular matrix). We weight vertex ``k``'s error by
``|e_k|² / (48 A'_t)``, ``A'_t = max(|A_t|, area_floor · mean|A|)`` with
``A_t`` the projected area, which turns the triangle's energy into
``|r_t|² / (16 A'_t)``; for ``A'_t = |A_t|`` that is ``|A_t| |∂f/∂z̄|²``, the
area-integrated conformal distortion of the piecewise-linear map. With the
outer silhouette fixed it equals half the Dirichlet energy minus a term that
depends only on the fixed loop and on silhouette edges inside the outline,
so on each sheet it is the cotangent Laplacian: it has linear precision (an
affine move of a convex outline moves the sheet by that affine map) and,
measured on a 10k-vertex ellipsoid fitted to an affinely widened outline,
flips no triangle where Igarashi's equal weights flip 1.1 % and
area-times-equal weights 3.3 % (on the figure of ``benchmarks/bench_fit.py``,
with a harder target, both leave a few dozen edge-on slivers flipped).
Triangles seen exactly edge-on (zero area, e.g. a flat sole seen from the
front) are kept with the floor weight: their residual keeps their vertices
collinear in the same ratios, which ties such vertices to the rest of the
mesh (dropping them left vertices held by the regulariser alone, and needles
amplified 180-pixel target moves into 10^5-pixel ones). Only triangles
collapsed to a point are dropped.

Total energy, minimised over the free vertices with the handle vertices
(the silhouette loop) hard-constrained to their targets::

    E(z) = Σ_t |r_t(z)|² / (16 A'_t)  +  μ Σ_i |z_i - (a p_i + b)|²

where ``a p + b`` is the similarity that best maps the handles' rest
positions to their targets and ``μ`` is a tiny regulariser (relative 1e-9)
that makes the system positive definite even for parts no handle reaches,
while leaving the exact answers untouched: every similarity of the handles is
reproduced exactly by both terms. The solve is for the departure ``δ`` from
``a p + b`` (``(M_ff + μ) δ = -M_fc (z_c - g_c)``, zero for a similarity), with
one step of iterative refinement, because edge-on triangles make the matrix
ill-conditioned.

Front and back sheets of a closed mesh are solved together in this one
system: they share the silhouette loop, and every triangle keeps its own
orientation (a back-facing triangle stays back-facing because the residual
forbids mirroring), so neither sheet folds across the other.

One sparse Hermitian system with one complex unknown per free vertex (x and
y together: the decoupled form of the 2-unknown real system), factorised once
with SuperLU in symmetric mode (the matrix is Hermitian positive definite, so
no pivoting is needed): measured 1.3x to 8x faster than SuperLU's default
partial pivoting depending on the mesh, and 3.4x faster than the equivalent
real 2n x 2n system (``benchmarks/bench_fit.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from scipy.sparse import csc_matrix
    from scipy.sparse.linalg import SuperLU

__all__ = [
    "conformal_matrix",
    "SkinFit",
    "prepare_skin_fit",
    "fit_skin",
    "best_similarity",
    "keep_orientation",
]


def _as_complex(points: np.ndarray) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 2:
        raise ValueError(f"points must have shape (V, 2) or (V, 3), got {p.shape}")
    return p[:, 0] + 1j * p[:, 1]


def conformal_matrix(points: np.ndarray, faces: np.ndarray, *, area_floor: float = 1e-8):
    """Hermitian (V, V) complex csc matrix ``M`` with ``E(z) = z^H M z`` (no regulariser).

    Parameters
    ----------
    points : (V, 2) or (V, 3) float
        Rest positions; only x, y (the projection) are used.
    faces : (F, 3) int
        Triangles.
    area_floor : float
        Projected areas below ``area_floor * mean|A|`` count as that much.

    Returns
    -------
    M : scipy.sparse.csc_matrix, complex128
        Entry ``(i, j)`` sums ``conj(c_ti) c_tj / (16 A'_t)`` over the kept triangles,
        ``c_t = (p_2 - p_1, p_0 - p_2, p_1 - p_0)``.
    kept : (F,) bool
        Which triangles contribute (all but those collapsed to a point).
    """
    import scipy.sparse as sp

    z = _as_complex(points)
    f = np.asarray(faces, dtype=np.int64)
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"faces must have shape (F, 3), got {f.shape}")
    z0, z1, z2 = z[f[:, 0]], z[f[:, 1]], z[f[:, 2]]
    c = np.stack([z2 - z1, z0 - z2, z1 - z0], axis=1)
    area = 0.5 * np.abs(np.imag(np.conj(z1 - z0) * (z2 - z0)))
    mean_area = float(area.mean()) if len(area) else 0.0
    e2 = np.sum(np.abs(c) ** 2, axis=1)
    kept = e2 > 1e-20 * (float(e2.mean()) if len(e2) else 0.0)  # not collapsed to a point
    w = np.zeros(len(f))
    w[kept] = 1.0 / (16.0 * np.maximum(area[kept], area_floor * mean_area))
    ck, fk, wk = c[kept], f[kept], w[kept]
    rows = np.repeat(fk, 3, axis=1).ravel()
    cols = np.tile(fk, (1, 3)).ravel()
    vals = (wk[:, None, None] * np.conj(ck)[:, :, None] * ck[:, None, :]).ravel()
    n = len(z)
    m = sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsc()
    m.sum_duplicates()
    return m, kept


def best_similarity(src: np.ndarray, dst: np.ndarray) -> tuple[complex, complex]:
    """Least-squares similarity ``dst ≈ a * src + b`` of complex points (rotation, scale, shift)."""
    s = np.asarray(src, dtype=np.complex128)
    d = np.asarray(dst, dtype=np.complex128)
    sc, dc = s - s.mean(), d - d.mean()
    den = np.vdot(sc, sc).real
    a = complex(np.vdot(sc, dc) / den) if den > 0 else 1.0 + 0j
    return a, complex(d.mean() - a * s.mean())


@dataclass(frozen=True, eq=False)
class SkinFit:
    """The factorised T ⇒ I system for one mesh and one set of handle vertices.

    Build it with :func:`prepare_skin_fit`; call :meth:`solve` for any number of
    handle targets (precompute once, solve many).

    Attributes
    ----------
    rest : (V, 2) float
        Rest positions (projected), metres.
    handles : (H,) int64
        Constrained vertices (the silhouette loop).
    free : (V - H,) int64
        The other vertices, in increasing order.
    kept : (F,) bool
        Triangles that contribute (all but those collapsed to a point).
    """

    rest: np.ndarray
    handles: np.ndarray
    free: np.ndarray
    kept: np.ndarray
    mu: float
    _lu: SuperLU = field(repr=False)
    _m_fc: csc_matrix = field(repr=False)
    _m_ff: csc_matrix = field(repr=False)

    def solve(self, targets: np.ndarray) -> np.ndarray:
        """(V, 2) fitted positions with ``handles`` exactly at ``targets`` (H, 2)."""
        q = np.asarray(targets, dtype=np.float64)
        if q.shape != (len(self.handles), 2):
            raise ValueError(f"targets must have shape ({len(self.handles)}, 2), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError("targets must be finite")
        zr = self.rest[:, 0] + 1j * self.rest[:, 1]
        zc = q[:, 0] + 1j * q[:, 1]
        a, b = best_similarity(zr[self.handles], zc)
        out = a * zr + b
        if len(self.free):
            # solve for the departure from the best similarity (exactly zero when
            # the handles move by one), then one step of iterative refinement:
            # edge-on triangles make the matrix ill-conditioned
            # (M g = 0 for a similarity g, so the regulariser's pull cancels too)
            rhs = -(self._m_fc @ (zc - out[self.handles]))
            delta = self._lu.solve(rhs)
            delta += self._lu.solve(rhs - self._m_ff @ delta)
            out[self.free] += delta
        out[self.handles] = zc
        return np.stack([out.real, out.imag], axis=1)


def prepare_skin_fit(
    points: np.ndarray,
    faces: np.ndarray,
    handles: np.ndarray,
    *,
    area_floor: float = 1e-8,
    regularization: float = 1e-9,
) -> SkinFit:
    """Assemble and factorise the T ⇒ I system (see the module docstring).

    Parameters
    ----------
    points : (V, 2) or (V, 3) float
        Rest positions, metres (projected: x, y).
    faces : (F, 3) int
        Triangles (front- and back-facing alike).
    handles : (H,) int
        Distinct vertex indices that will be constrained, H >= 2.
    area_floor, regularization
        Relative: projected areas below ``area_floor`` times the mean count as
        that much; ``μ`` is ``regularization`` times the mean diagonal of ``M``.
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    p = np.asarray(points, dtype=np.float64)
    n = len(p)
    h = np.asarray(handles, dtype=np.int64).ravel()
    if len(h) < 2:
        raise ValueError("at least two handle vertices are needed")
    if h.min() < 0 or h.max() >= n:
        raise ValueError("handle indices out of range")
    if len(np.unique(h)) != len(h):
        raise ValueError("handle indices must be distinct")
    m, kept = conformal_matrix(p, faces, area_floor=area_floor)
    is_free = np.ones(n, dtype=bool)
    is_free[h] = False
    free = np.flatnonzero(is_free)
    diag = np.abs(m.diagonal())
    mu = regularization * (float(diag[diag > 0].mean()) if np.any(diag > 0) else 1.0)
    m_rows = m[free]
    m_ff = (m_rows[:, free] + mu * sp.identity(len(free), format="csc")).tocsc()
    m_fc = m_rows[:, h].tocsc()
    lu = None
    if len(free):
        # Hermitian positive definite: symmetric mode, no pivoting, AMD on A^T + A.
        lu = spla.splu(
            m_ff,
            permc_spec="MMD_AT_PLUS_A",
            diag_pivot_thresh=0.0,
            options={"SymmetricMode": True},
        )
    rest = np.ascontiguousarray(p[:, :2])
    for arr in (rest, h, free, kept):
        arr.setflags(write=False)
    return SkinFit(rest, h, free, kept, mu, lu, m_fc, m_ff)


def fit_skin(
    points: np.ndarray, faces: np.ndarray, handles: np.ndarray, targets: np.ndarray, **options
) -> np.ndarray:
    """(V, 3) points with x, y fitted so ``handles`` land on ``targets`` (H, 2); z kept.

    One-shot convenience around :func:`prepare_skin_fit` and :meth:`SkinFit.solve`;
    ``options`` go to :func:`prepare_skin_fit`.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (V, 3), got {p.shape}")
    xy = prepare_skin_fit(p, faces, handles, **options).solve(targets)
    out = p.copy()
    out[:, :2] = xy
    return out


_HANDLE_COST = 10.0  # keep_orientation: a handle's move counts 10 free vertices' moves


def _signed_areas_2d(xy: np.ndarray, faces: np.ndarray) -> np.ndarray:
    a, b, c = (xy[faces[:, k]] for k in range(3))
    u, v = b - a, c - a
    return 0.5 * (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])


def keep_orientation(
    points: np.ndarray,
    rest: np.ndarray,
    faces: np.ndarray,
    handles: np.ndarray,
    *,
    min_area: float,
    max_step: float,
    handle_step: float,
    rounds: int = 10,
) -> tuple[np.ndarray, int]:
    """Nudge vertices so every triangle keeps its rest orientation (with a margin).

    Why a local repair: the solve forbids mirroring only in the least-squares
    sense, and the triangles it flips are edge-on slivers at the silhouette
    (~1e-2 px²), 4 of the 11 measured on the built-in template with all three
    vertices on the silhouette loop, which no re-weighting of the free vertices
    can fix; the signed area is linear in each vertex, so each is repaired by
    the smallest move of one vertex.

    A triangle is *low* when its area times its rest sign is under half its goal
    ``min(|rest area|, min_area)`` (the rest shape meets every goal). For each
    low triangle, its vertices are tried by the length of the single-vertex
    move that would repair it (``2 deficit / |opposite edge|``; a handle's move
    counts 10 times a free vertex's: a sliver whose free vertex sits on a
    handle is repaired by a 1e-3 px move of the handle, not a 7 px move of the
    free vertex); the first whose nearest position keeping *all* its triangles
    at their goals (a 2D convex problem, :func:`_nearest_keeping_many`) is within
    ``max_step`` (``handle_step`` for a handle) moves there. Only triangles
    within one ring of a handle are repaired (farther ones are folds of a hard
    fit, not slivers; trying them cost 0.5 s at 20k vertices for nothing), a
    vertex is skipped when the single-triangle bound already exceeds its step,
    and a triangle is retried only when something around it moved. Up to
    ``rounds`` rounds; a triangle not repaired in two rounds is given up. Measured on the
    built-in template fitted to its own 1024-px picture: 11 front-facing and 16
    back-facing flips -> 0 and 3, free vertices moved <= 0.25 px, handles <= 0.05 px.

    Parameters
    ----------
    points : (V, 2) float
        Fitted positions (same units as ``rest``).
    rest : (V, 2) or (V, 3) float
        Rest positions; only x, y are used, for each triangle's rest sign.
    faces : (F, 3) int
        Triangles; those with zero rest area are left alone.
    handles : (H,) int
        Constrained vertices (the silhouette loop), moved only when a free one cannot.
    min_area
        Margin (area units), chosen well above the rounding of the coordinates
        when they are written as float32.
    max_step, handle_step
        Longest move of a free vertex, of a handle, in one step (length units).

    Returns
    -------
    points : (V, 2) float
        The repaired positions (a copy).
    remaining : int
        Triangles still low after the last round (0 on success).
    """
    xy = np.array(points, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    rest_area = _signed_areas_2d(np.asarray(rest, dtype=np.float64)[:, :2], f)
    sign = np.sign(rest_area)
    goal = np.minimum(np.abs(rest_area), min_area)  # the rest shape meets every goal
    is_handle = np.zeros(len(xy), dtype=bool)
    is_handle[np.asarray(handles, dtype=np.int64)] = True
    active = sign != 0
    tries = np.zeros(len(f), dtype=np.int64)
    rings = _vertex_rings(f, len(xy))
    # The solve's flips are edge-on slivers at the silhouette; triangles one ring or more
    # away from it that are low are folds of a hard fit, which no local move repairs.
    near_handle = np.zeros(len(f), dtype=bool)
    ring = np.zeros(len(xy), dtype=bool)
    ring[f[is_handle[f].any(axis=1)]] = True
    near_handle[ring[f].any(axis=1)] = True
    limit_of = np.where(is_handle, handle_step, max_step)
    touched = np.ones(len(xy), dtype=bool)  # vertices near a move of the last round
    for _ in range(rounds):
        low = np.flatnonzero(active & (sign * _signed_areas_2d(xy, f) < 0.5 * goal))
        if not len(low):
            return xy, 0
        # one that could not be repaired twice is given up
        low = low[(tries[low] < 2) & near_handle[low]]
        # A retry can only succeed if something moved around it since its last try.
        low = low[(tries[low] == 0) | touched[f[low]].any(axis=1)]
        tries[low] += 1
        before = xy.copy()
        _repair_round(xy, f, low, sign, goal, active, is_handle, limit_of, rings)
        moved = np.any(xy != before, axis=1)
        if not moved.any():  # a round that moved nothing: the rest cannot be
            break
        touched = np.zeros(len(xy), dtype=bool)
        touched[f[moved[f].any(axis=1)]] = True
    remaining = int(np.sum(active & (sign * _signed_areas_2d(xy, f) < 0.5 * goal)))
    return xy, remaining


def _vertex_rings(f: np.ndarray, n: int) -> np.ndarray:
    """(V, R) int: each vertex's triangles, padded with -1 (R: the largest valence)."""
    flat = f.ravel()
    order = np.argsort(flat, kind="stable")
    count = np.bincount(flat, minlength=n)
    start = np.concatenate([[0], np.cumsum(count)[:-1]])
    rings = np.full((n, max(int(count.max(initial=0)), 1)), -1, dtype=np.int64)
    slot = np.arange(len(flat)) - np.repeat(start, count)
    rings[flat[order], slot] = order // 3
    return rings


def _repair_round(xy, f, low, sign, goal, active, is_handle, limit_of, rings) -> None:
    """One round of :func:`keep_orientation` over the triangles ``low``, in place.

    Each triangle tries its vertices by the cost of the single-vertex move, cheapest
    first, until one moves. Tries run together on vertices no two of which share a
    triangle; of two that do, the one of the earlier triangle in ``low`` runs first
    and the other waits, so every move sees the moves before it that it depends on, as
    a one-at-a-time loop would (vectorised: 0.4-1.9 s of Python per fit before).
    """
    n_low = len(low)
    choice = np.zeros((n_low, 3), dtype=np.int64)  # vertex slots, cheapest first
    reachable = np.zeros((n_low, 3), dtype=bool)
    stage = np.full(n_low, -1, dtype=np.int64)  # -1: not tried yet; k: its k-th vertex next
    pending = np.ones(n_low, dtype=bool)
    while True:
        fresh = np.flatnonzero(pending & (stage < 0))
        if len(fresh):  # a triangle's costs are taken when its turn first comes
            tri = f[low[fresh]]
            p = xy[tri]
            edges = p[:, [2, 0, 1]] - p[:, [1, 2, 0]]  # edge opposite vertex k
            length2 = np.sum(edges**2, axis=2)
            length = np.sqrt(length2 + 1e-300)
            cost = np.where(is_handle[tri], _HANDLE_COST, 1.0) / length
            u, w = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
            area = 0.5 * (u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0])
            deficit = goal[low[fresh]] - sign[low[fresh]] * area
            # moving vertex k alone by less than 2 deficit / |e_k| cannot reach the goal
            reach = 2.0 * deficit[:, None] / length <= limit_of[tri]
            reachable[fresh] = reach & (length2 > 0).any(axis=1)[:, None]
            choice[fresh] = np.argsort(cost, axis=1, kind="stable")
            stage[fresh] = 0
        while True:  # skip the vertices the single-triangle bound rules out
            open_ = pending & (stage < 3)
            idx = np.flatnonzero(open_)
            skip = idx[~reachable[idx, choice[idx, stage[idx]]]]
            if not len(skip):
                break
            stage[skip] += 1
        pending &= stage < 3
        todo = np.flatnonzero(pending)
        if not len(todo):
            return
        verts = f[low[todo], choice[todo, stage[todo]]]
        around = rings[verts]  # (n, R) the triangles each try's constraints involve
        used = around >= 0
        first = np.full(len(f), n_low, dtype=np.int64)
        np.minimum.at(first, around[used], np.broadcast_to(todo[:, None], around.shape)[used])
        earliest = np.where(used, first[np.where(used, around, 0)], n_low).min(axis=1)
        run = earliest == todo  # no earlier try shares a triangle with it
        t_run, v_run = todo[run], verts[run]
        new, found = _nearest_keeping_many(xy, f, v_run, around[run], sign, goal, active)
        accept = found & (np.linalg.norm(new - xy[v_run], axis=1) <= limit_of[v_run])
        xy[v_run[accept]] = new[accept]
        pending[t_run[accept]] = False
        stage[t_run[~accept]] += 1


def _nearest_keeping_many(xy, f, verts, rings, sign, goal, active):
    """For each vertex ``verts[i]`` (its triangles ``rings[i]``, padded with -1), the
    position nearest to it at which each active triangle around it has ``sign * area >=
    min(goal, its current value)`` and those below ``goal / 2`` reach ``goal``: a 2D
    convex problem (half-planes), solved by enumerating the vertex's position, its
    projections on the lines and their pairwise intersections. Returns ``(positions
    (n, 2), found (n,) bool)``; where nothing satisfies all, ``found`` is False."""
    n, r = rings.shape
    x0 = xy[verts]
    valid = rings >= 0
    ring = np.where(valid, rings, 0)
    valid &= active[ring]
    tri = f[ring]  # (n, R, 3)
    j = np.argmax(tri == verts[:, None, None], axis=2)
    p = xy[np.take_along_axis(tri, ((j + 1) % 3)[..., None], axis=2)[..., 0]]
    q = xy[np.take_along_axis(tri, ((j + 2) % 3)[..., None], axis=2)[..., 0]]
    e = q - p
    nn = (sign[ring] * 0.5 * valid)[..., None] * np.stack([-e[..., 1], e[..., 0]], axis=-1)
    now = np.sum(nn * (x0[:, None] - p), axis=-1)  # sign * area = n . (x - p)
    g = goal[ring]
    need = np.where(now < 0.5 * g, g, np.minimum(g, now))
    b = np.where(valid, need + np.sum(nn * p, axis=-1), 0.0)  # n . x >= b (0 >= 0 if unused)
    tol = 1e-12 * np.maximum(np.abs(b).max(axis=1), 1e-300)
    n2 = np.sum(nn**2, axis=-1)
    ok = n2 > 0
    lift = np.maximum(b - np.sum(nn * x0[:, None], axis=-1), 0.0) / np.where(ok, n2, 1.0)
    proj = x0[:, None] + lift[..., None] * nn  # (n, R, 2)
    i, k = np.triu_indices(r, 1)
    det = nn[:, i, 0] * nn[:, k, 1] - nn[:, i, 1] * nn[:, k, 0]
    good = ok[:, i] & ok[:, k] & (np.abs(det) > 1e-12 * np.sqrt(n2[:, i] * n2[:, k]))
    d = np.where(good, det, 1.0)
    cross = np.stack([(b[:, i] * nn[:, k, 1] - b[:, k] * nn[:, i, 1]) / d,
                      (nn[:, i, 0] * b[:, k] - nn[:, k, 0] * b[:, i]) / d], axis=-1)  # fmt: skip
    cands = np.concatenate([x0[:, None], proj, cross], axis=1)  # (n, 1 + R + P, 2)
    usable = np.concatenate([np.ones((n, 1), dtype=bool), ok, good], axis=1)
    feasible = usable & np.all(
        np.einsum("ncd,nrd->ncr", cands, nn) >= (b - tol[:, None])[:, None, :], axis=2
    )
    dist = np.where(feasible, np.sum((cands - x0[:, None]) ** 2, axis=-1), np.inf)
    best = np.argmin(dist, axis=1)
    found = np.isfinite(dist[np.arange(n), best])
    return np.where(found[:, None], cands[np.arange(n), best], x0), found
