"""Closed 2D polylines: arc length, points at arc length, foot points, orientation.

A closed polyline is an ``(N, 2)`` float array of distinct consecutive points;
the segment from the last point back to the first is implied. Arc length is
measured from point 0 along increasing index, in the points' own units.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "as_loop",
    "signed_area",
    "cumulative_length",
    "points_at",
    "project_onto",
    "resample",
]


def as_loop(points: np.ndarray, what: str = "loop") -> np.ndarray:
    """(N, 2) float64 copy of a closed polyline; a repeated closing point is dropped."""
    q = np.array(points, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 2:
        raise ValueError(f"{what} must have shape (N, 2), got {q.shape}")
    if len(q) > 1 and np.array_equal(q[0], q[-1]):
        q = q[:-1]
    if len(q) < 3:
        raise ValueError(f"{what} needs at least 3 points, got {len(q)}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{what} has non-finite coordinates")
    return q


def signed_area(loop: np.ndarray) -> float:
    """Shoelace area of a closed polyline; > 0 means counter-clockwise when y points up."""
    q = np.asarray(loop, dtype=np.float64)
    x, y = q[:, 0], q[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def cumulative_length(loop: np.ndarray) -> tuple[np.ndarray, float]:
    """Arc length at each point (N,) (starting at 0) and the total length of the loop."""
    q = np.asarray(loop, dtype=np.float64)
    seg = np.linalg.norm(np.roll(q, -1, axis=0) - q, axis=1)
    return np.r_[0.0, np.cumsum(seg)[:-1]], float(seg.sum())


def points_at(loop: np.ndarray, arc: np.ndarray) -> np.ndarray:
    """(K, 2) points of the closed polyline at arc lengths ``arc`` (K,) (taken modulo length)."""
    q = np.asarray(loop, dtype=np.float64)
    cum, total = cumulative_length(q)
    t = np.mod(np.asarray(arc, dtype=np.float64), total)
    k = np.clip(np.searchsorted(cum, t, side="right") - 1, 0, len(q) - 1)
    nxt = np.roll(q, -1, axis=0)
    seg = np.linalg.norm(nxt - q, axis=1)
    u = np.where(seg[k] > 0, (t - cum[k]) / np.where(seg[k] > 0, seg[k], 1.0), 0.0)
    return q[k] + u[:, None] * (nxt[k] - q[k])


def project_onto(points: np.ndarray, loop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of each point (K, 2) to the closed polyline and the arc length of its foot.

    Exact: the foot lies on a segment with an end within ``d + L/2`` of the
    point (``d`` the distance to the nearest polyline point, ``L`` the longest
    segment), and only those segments are tried (a KD-tree finds them).
    """
    from scipy.spatial import cKDTree

    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    q = np.asarray(loop, dtype=np.float64)
    n = len(q)
    cum, _ = cumulative_length(q)
    seg = np.roll(q, -1, axis=0) - q
    seg_len = np.linalg.norm(seg, axis=1)
    tree = cKDTree(q)
    d_near, _ = tree.query(p)
    lists = tree.query_ball_point(p, d_near + 0.5 * float(seg_len.max()) + 1e-12)
    counts = np.fromiter((len(x) for x in lists), dtype=np.int64, count=len(lists))
    pi = np.repeat(np.arange(len(p)), counts)
    vi = np.fromiter((v for x in lists for v in x), dtype=np.int64, count=int(counts.sum()))
    # each nearby vertex stands for the segments that start and end at it
    pi = np.r_[pi, pi]
    si = np.r_[vi, (vi - 1) % n]
    s2 = np.maximum(seg_len[si] ** 2, 1e-300)
    u = np.clip(np.einsum("ij,ij->i", p[pi] - q[si], seg[si]) / s2, 0.0, 1.0)
    d = np.linalg.norm(p[pi] - (q[si] + u[:, None] * seg[si]), axis=1)
    order = np.lexsort((d, pi))
    first = order[np.r_[True, pi[order][1:] != pi[order][:-1]]]
    dist = np.empty(len(p))
    arc = np.empty(len(p))
    dist[pi[first]] = d[first]
    arc[pi[first]] = cum[si[first]] + u[first] * seg_len[si[first]]
    return dist, arc


def resample(loop: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points at equal arc length starting at point 0, and their arc lengths."""
    _, total = cumulative_length(loop)
    arc = np.arange(n) * (total / n)
    return points_at(loop, arc), arc
