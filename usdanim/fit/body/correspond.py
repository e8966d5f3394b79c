"""Silhouette fitting (paper section 4.1): correspondences S' and the spreading rule.

Both loops live in one 2D frame (world x, y in metres, y up, after placement)
and run the same way round (counter-clockwise as seen by the camera, see
:mod:`usdanim.fit.body.silhouette`); :func:`orient_like` turns a loop around when
it does not.

An **anchor** pairs a position ``i`` in the silhouette loop ``S`` (0..n-1)
with an arc length ``t`` along the contour loop ``C`` (measured from ``C[0]``,
see :mod:`usdanim.fit.polyline`). Anchors must appear in the same cyclic
order on both loops.

The paper's rule (4.1): between consecutive anchors ``i(p)`` and ``i(p+1)``
every silhouette vertex ``s_j`` is placed so that

    length(s_j, s_{j+1}) = length(s_i(p), s_i(p+1)) / (i(p+1) - i(p)),

i.e. at equal contour length. :func:`spread` implements exactly that
(``spacing="paper"``) and, as an option, spacing in proportion to the
silhouette's own projected arc length (``spacing="length"``), which keeps
unevenly spaced silhouette vertices where they are when the contour is the
template's own outline.

Automatic anchors (:func:`auto_anchors`) come from landmarks found the same
way on both loops - convexity-defect notches (neck, armpits, crotch) and the
tips between consecutive notches (top of the head, hands, feet) - matched in
cyclic order by a small dynamic programme. Hand-written because OpenCV's
``convexityDefects`` needs integer points and rejects some valid loops
("hull indices are not monotonous").
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from usdanim.errors import InputError
from usdanim.fit.polyline import as_loop, cumulative_length, points_at, project_onto, signed_area

__all__ = [
    "TIP",
    "NOTCH",
    "orient_like",
    "find_landmarks",
    "match_landmarks",
    "auto_anchors",
    "register_landmarks",
    "check_anchors",
    "spread",
    "loop_parameters",
    "user_anchors",
]

#: Landmark kinds.
TIP, NOTCH = 1, -1


def orient_like(loop: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, bool]:
    """``loop`` reversed when its orientation differs from ``reference``'s; and whether it was."""
    if (signed_area(loop) > 0) != (signed_area(reference) > 0):
        return np.ascontiguousarray(np.asarray(loop)[::-1]), True
    return np.asarray(loop), False


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    den = float(ab @ ab)
    u = np.clip((p - a) @ ab / den, 0.0, 1.0) if den > 0 else np.zeros(len(p))
    return np.linalg.norm(p - (a + u[:, None] * ab), axis=1)


def _distance_to(a: np.ndarray, b: np.ndarray):
    """Distance of points to the segment ``a b`` (a point when ``a == b``), as a function."""
    return lambda p: _point_segment_distance(p, a, b)


def _along(axis: int, sign: float):
    """Signed coordinate of points along one axis, as a function."""
    return lambda p: sign * p[:, axis]


def _refine(q: np.ndarray, i: int, value, cum: np.ndarray) -> float:
    """Arc length of the maximum of ``value`` near sample ``i`` (parabola through 3 samples).

    Landmarks then sit between samples, so the same curve sampled twice gives
    the same landmark to a fraction of the sample spacing.
    """
    n = len(q)
    v = value(q[[(i - 1) % n, i, (i + 1) % n]])
    den = v[0] - 2 * v[1] + v[2]
    delta = float(np.clip(0.5 * (v[0] - v[2]) / den, -0.5, 0.5)) if den < 0 else 0.0
    j = i if delta >= 0 else (i - 1) % n
    seg = float(np.linalg.norm(q[(j + 1) % n] - q[j]))
    return float(cum[i] + delta * seg)


def find_landmarks(
    loop: np.ndarray, *, min_depth: float = 0.04
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Landmarks of a closed, counter-clockwise 2D loop.

    Notches are the deepest point of each pocket between consecutive convex
    hull vertices, kept when deeper than ``min_depth`` times the loop's larger
    bounding-box side. Tips are, between consecutive notches, the point
    farthest from the segment joining them (with a single notch: farthest from
    it). Without two notches (a blob) the tips are the extreme points up,
    left, down and right.

    Returns
    -------
    index : (K,) int64
        Loop positions (the nearest sample), increasing.
    kind : (K,) int64
        :data:`TIP` or :data:`NOTCH` for each.
    arc : (K,) float64
        Arc length of each landmark refined between samples.
    """
    from scipy.spatial import ConvexHull

    q = as_loop(loop)
    n = len(q)
    cum, _ = cumulative_length(q)
    size = float(np.max(np.ptp(q, axis=0)))
    hull = np.sort(ConvexHull(q).vertices)
    found: dict[int, tuple[int, float]] = {}
    notches = []
    for k, h0 in enumerate(hull):
        h1 = hull[(k + 1) % len(hull)]
        span = (h1 - h0) % n
        if span < 2:
            continue
        idx = (h0 + np.arange(1, span)) % n
        depth = _point_segment_distance(q[idx], q[h0], q[h1])
        best = int(np.argmax(depth))
        if depth[best] > min_depth * size:
            i = int(idx[best])
            notches.append(i)
            found[i] = (NOTCH, _refine(q, i, _distance_to(q[h0], q[h1]), cum))
    notches.sort()
    if len(notches) >= 2:
        for k, a in enumerate(notches):
            b = notches[(k + 1) % len(notches)]
            span = (b - a) % n
            idx = (a + np.arange(1, span)) % n
            if len(idx):
                d = _point_segment_distance(q[idx], q[a], q[b])
                i = int(idx[int(np.argmax(d))])
                found.setdefault(i, (TIP, _refine(q, i, _distance_to(q[a], q[b]), cum)))
    elif len(notches) == 1:
        a = q[notches[0]]
        i = int(np.argmax(np.linalg.norm(q - a, axis=1)))
        found.setdefault(i, (TIP, _refine(q, i, _distance_to(a, a), cum)))
    else:
        for axis, sign in ((1, 1.0), (0, -1.0), (1, -1.0), (0, 1.0)):  # up, left, down, right
            i = int(np.argmax(sign * q[:, axis]))
            found.setdefault(i, (TIP, _refine(q, i, _along(axis, sign), cum)))
    index = np.array(sorted(found), dtype=np.int64)
    kind = np.array([found[i][0] for i in index], dtype=np.int64)
    arc = np.array([found[i][1] for i in index], dtype=np.float64)
    return index, kind, arc


def match_landmarks(
    a_xy: np.ndarray,
    a_kind: np.ndarray,
    b_xy: np.ndarray,
    b_kind: np.ndarray,
    *,
    scale: float,
    skip_cost: float = 0.2,
    notch_skip_cost: float | None = None,
) -> np.ndarray:
    """Cyclic-order-preserving matching of two landmark sequences.

    Minimises ``Σ |a - b| / scale`` over matched pairs (same kind only) plus
    ``skip_cost`` per unmatched tip and ``notch_skip_cost`` (default: the
    same) per unmatched notch, over every monotone matching of the two
    cycles (each rotation of ``b`` aligned by dynamic programming).

    Returns
    -------
    (P, 2) int64
        Pairs ``(index into a, index into b)``, increasing in ``a`` and cyclically in ``b``.
    """
    na, nb = len(a_xy), len(b_xy)
    if na == 0 or nb == 0:
        return np.zeros((0, 2), dtype=np.int64)
    cost = np.linalg.norm(a_xy[:, None, :] - b_xy[None, :, :], axis=2) / scale
    cost[a_kind[:, None] != b_kind[None, :]] = np.inf
    ns = skip_cost if notch_skip_cost is None else notch_skip_cost
    skip_a = np.where(np.asarray(a_kind) == NOTCH, ns, skip_cost)
    skip_b_all = np.where(np.asarray(b_kind) == NOTCH, ns, skip_cost)
    best_total, best_pairs = np.inf, []
    for r in range(nb):
        order = (r + np.arange(nb)) % nb
        c = cost[:, order]
        skip_b = skip_b_all[order]
        dp = np.zeros((na + 1, nb + 1))
        dp[1:, 0] = np.cumsum(skip_a)
        dp[0, 1:] = np.cumsum(skip_b)
        move = np.zeros((na + 1, nb + 1), dtype=np.int8)
        move[1:, 0], move[0, 1:] = 1, 2
        for i in range(1, na + 1):
            for j in range(1, nb + 1):
                options = (
                    dp[i - 1, j - 1] + c[i - 1, j - 1],
                    dp[i - 1, j] + skip_a[i - 1],
                    dp[i, j - 1] + skip_b[j - 1],
                )
                m = int(np.argmin(options))
                dp[i, j], move[i, j] = options[m], m
        if dp[na, nb] < best_total - 1e-12:
            pairs, i, j = [], na, nb
            while i > 0 or j > 0:
                m = move[i, j]
                if m == 0:
                    pairs.append((i - 1, int(order[j - 1])))
                    i, j = i - 1, j - 1
                elif m == 1:
                    i -= 1
                else:
                    j -= 1
            best_total, best_pairs = dp[na, nb], pairs[::-1]
    return np.array(best_pairs, dtype=np.int64).reshape(-1, 2)


def check_anchors(
    n: int,
    positions: np.ndarray,
    arcs: np.ndarray,
    contour_length: float,
    *,
    names: Sequence[str] | None = None,
    path: str | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Validate anchors and return them sorted by loop position.

    Raises :class:`InputError` (naming the entry) for a position outside
    ``0..n-1``, a repeated silhouette vertex or contour point, or anchors whose
    cyclic order on the contour differs from their order on the silhouette.
    """
    pos = np.asarray(positions, dtype=np.int64).ravel()
    arc = np.mod(np.asarray(arcs, dtype=np.float64).ravel(), contour_length)
    labels = list(names) if names is not None else [f"anchor {k}" for k in range(len(pos))]
    if len(pos) == 0:
        raise InputError("no correspondences: give at least one", path=path)
    for k, p in enumerate(pos):
        if not 0 <= p < n:
            raise InputError(
                f"loop position {p} is outside the loop (0..{n - 1})", path=path, element=labels[k]
            )
    order = np.argsort(pos, kind="stable")
    pos, arc = pos[order], arc[order]
    labels = [labels[k] for k in order]
    for k in range(1, len(pos)):
        if pos[k] == pos[k - 1]:
            raise InputError(
                "this silhouette vertex is given twice; keep one entry",
                path=path,
                element=labels[k],
            )
    rel = np.mod(arc - arc[0], contour_length)
    for k in range(1, len(pos)):
        if rel[k] <= rel[k - 1] or rel[k] <= 0.0:
            raise InputError(
                f"out of cyclic order: along the silhouette it follows {labels[k - 1]}, "
                "but along the contour it does not; the correspondences must run round "
                "both loops in the same order",
                path=path,
                element=labels[k],
            )
    return pos, arc


def loop_parameters(
    silhouette: np.ndarray, outline: np.ndarray | None = None
) -> tuple[np.ndarray, float]:
    """Arc-length parameter of each silhouette loop vertex, and its period.

    Without ``outline``: the cumulative length of the silhouette polyline.
    With ``outline`` (a dense closed polyline of the template's projected
    outline, same orientation): the arc length of each vertex's foot point on
    it, unwrapped along the loop (each step the shorter way round, so a
    vertex a hair behind its predecessor keeps its own foot point), and the
    period is the outline's length when the loop goes round once. The second
    form measures the silhouette the way the contour is measured, which is what
    makes a template fitted to its own outline stay put.
    """
    s = np.asarray(silhouette, dtype=np.float64)
    if outline is None:
        return cumulative_length(s)
    o = as_loop(outline, "outline")
    _, total = cumulative_length(o)
    _, foot = project_onto(s, o)
    # unwrap: each step is the shorter way round (vertices a hair behind their
    # predecessor keep their true foot point; the loop goes round once)
    step = np.mod(np.diff(foot) + total / 2, total) - total / 2
    par = foot[0] + np.r_[0.0, np.cumsum(step)]
    closing = np.mod(foot[0] - foot[-1] + total / 2, total) - total / 2
    return par, float(par[-1] - par[0] + closing)


def spread(
    n: int,
    positions: np.ndarray,
    arcs: np.ndarray,
    contour: np.ndarray,
    *,
    spacing: str = "paper",
    parameters: tuple[np.ndarray, float] | None = None,
) -> np.ndarray:
    """Targets on the contour for all ``n`` silhouette vertices (paper 4.1).

    Parameters
    ----------
    n
        Number of silhouette loop vertices.
    positions, arcs : (m,)
        Anchors: loop positions (distinct) and contour arc lengths, in the same
        cyclic order (checked by :func:`check_anchors`). One anchor is enough:
        the whole loop is then one interval.
    contour : (N, 2)
        The contour loop C.
    spacing
        ``"paper"``: equal contour length between consecutive silhouette
        vertices of each interval (the paper's constraint, exactly).
        ``"length"``: contour length in proportion to the silhouette's own
        arc length ``parameters`` (from :func:`loop_parameters`).

    Returns
    -------
    (n, 2) float
        Target position of each silhouette vertex, anchors exactly at theirs.
    """
    c = as_loop(contour, "contour")
    _, total = cumulative_length(c)
    pos, arc = check_anchors(n, positions, arcs, total)
    s_par, s_total = np.zeros(n), 0.0  # the silhouette's parameters (spacing="length")
    if spacing == "length":
        if parameters is None:
            raise ValueError('spacing="length" needs the silhouette parameters')
        s_par, s_total = np.asarray(parameters[0], dtype=np.float64), float(parameters[1])
        if s_par.shape != (n,):
            raise ValueError(f"parameters must have shape ({n},)")
    elif spacing != "paper":
        raise ValueError(f'spacing must be "paper" or "length", got {spacing!r}')
    t = np.empty(n)
    m = len(pos)
    for p in range(m):
        i0, t0 = pos[p], arc[p]
        i1 = pos[(p + 1) % m] + (n if p == m - 1 else 0)
        t1 = arc[(p + 1) % m]
        t1 = t0 + (np.mod(t1 - t0, total) or total)  # forward; a lone anchor spans the loop
        j = np.arange(i0, i1)
        if spacing == "paper":
            frac = (j - i0) / (i1 - i0)
        else:
            # the parameters continued periodically past the end of the loop
            sj = s_par[j % n] + (j // n) * s_total
            s0, s1 = sj[0], s_par[i1 % n] + (i1 // n) * s_total
            if not s1 > s0:
                raise ValueError("silhouette parameters must increase between anchors")
            frac = (sj - s0) / (s1 - s0)
        t[j % n] = t0 + frac * (t1 - t0)
    return points_at(c, t)


def register_landmarks(
    ref: np.ndarray,
    ref_arcs: np.ndarray,
    contour: np.ndarray,
    arcs: np.ndarray,
    *,
    window: float = 0.03,
    search: float = 0.015,
) -> np.ndarray:
    """Refine matched contour landmark arcs by aligning the curves around them.

    For each pair, the offset ``δ`` (within ``search`` times the contour's
    length) is chosen that best superimposes the contour around ``t + δ`` on
    the reference around ``r`` (``±window`` times the reference length,
    stretched by ``λ``, the ratio of the loops' lengths), with translation not
    counting: the sum of the squared differences of the curve points relative
    to the landmark point, and relative to the window's mean. It is found on a
    grid through ``δ = 0`` and kept refined by a parabola when that is better.
    A deepest or farthest point is ill-defined along a flat stretch and lands
    on different samples of two tracings of one curve; the local shape does
    not, so the same outline traced twice gets the same anchors.

    Returns the refined arcs (K,).
    """
    r = as_loop(ref, "reference")
    c = as_loop(contour, "contour")
    _, r_total = cumulative_length(r)
    _, c_total = cumulative_length(c)
    lam = c_total / r_total
    u = np.linspace(-window, window, 41) * r_total
    step = c_total / len(c) / 2
    half = int(np.ceil(search * c_total / step))
    deltas = step * np.arange(-half, half + 1)  # 0 (the landmark itself) is on the grid
    out = np.asarray(arcs, dtype=np.float64).copy()
    for k, (ra, ca) in enumerate(zip(ref_arcs, arcs, strict=True)):
        rp = points_at(r, ra + u)
        r_rel = lam * (rp - points_at(r, np.array([ra])))
        r_mean = lam * (rp - rp.mean(axis=0))

        def cost(d: np.ndarray, ca=ca, r_rel=r_rel, r_mean=r_mean) -> np.ndarray:
            cp = points_at(c, (ca + d[:, None] + lam * u[None, :]).ravel()).reshape(
                len(d), len(u), 2
            )
            rel = cp - points_at(c, ca + d)[:, None, :] - r_rel[None]
            mean = cp - cp.mean(axis=1, keepdims=True) - r_mean[None]
            return np.sum(rel**2, axis=(1, 2)) + np.sum(mean**2, axis=(1, 2))

        values = cost(deltas)
        i = int(np.argmin(values))
        delta = deltas[i]
        if 0 < i < len(deltas) - 1:
            den = values[i - 1] - 2 * values[i] + values[i + 1]
            if den > 0:
                refined = delta + step * 0.5 * (values[i - 1] - values[i + 1]) / den
                if cost(np.array([refined]))[0] < values[i]:  # keep it only if it is better
                    delta = refined
        out[k] = ca + delta
    return out


def auto_anchors(
    silhouette: np.ndarray,
    contour: np.ndarray,
    *,
    outline: np.ndarray | None = None,
    min_depth: float = 0.04,
    skip_cost: float = 0.2,
    notch_skip_cost: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Automatic anchors between a projected silhouette loop and a contour loop.

    Parameters
    ----------
    silhouette : (n, 2)
        Projected silhouette loop points (world x, y), counter-clockwise.
    contour : (N, 2)
        Contour loop in the same frame and orientation.
    outline : (K, 2), optional
        The template's projected outline traced the way the contour was
        (same orientation). Landmarks are then found on it rather than on the
        silhouette polyline, so that like is compared with like, and each
        anchor's contour position is corrected by how far its silhouette
        vertex lies from the landmark along the outline (without it, along the
        silhouette polyline).

    Returns
    -------
    positions : (m,) int64, arcs : (m,) float
        Anchors in loop order, m >= 1. Falls back to one anchor pairing the
        topmost points when no landmark matches.
    """
    s = np.asarray(silhouette, dtype=np.float64)
    c = as_loop(contour, "contour")
    ref = s if outline is None else as_loop(outline, "outline")
    for what, loop in (("silhouette", s), ("outline", ref)):
        if (signed_area(loop) > 0) != (signed_area(c) > 0):
            raise ValueError(f"{what} and contour run in opposite directions (see orient_like)")
    cum, total = cumulative_length(c)
    r_cum, r_total = cumulative_length(ref)
    par, period = loop_parameters(s, None if outline is None else ref)
    ri, rk, ra = find_landmarks(ref, min_depth=min_depth)
    ci, ck, ca = find_landmarks(c, min_depth=min_depth)
    scale = float(np.max(np.ptp(c, axis=0)))
    pairs = match_landmarks(ref[ri], rk, c[ci], ck, scale=scale, skip_cost=skip_cost,
                            notch_skip_cost=notch_skip_cost)  # fmt: skip
    if len(pairs) == 0:
        lm_ref = np.array([r_cum[int(np.argmax(ref[:, 1]))]])
        lm_c = np.array([cum[int(np.argmax(c[:, 1]))]])
    else:
        lm_ref, lm_c = ra[pairs[:, 0]], ca[pairs[:, 1]]
        lm_c = register_landmarks(ref, lm_ref, c, lm_c)
    # the loop vertex nearest (in arc) to each landmark of the reference loop
    gap = np.abs(np.mod(par[None, :] - lm_ref[:, None] + period / 2, period) - period / 2)
    pos = np.argmin(gap, axis=1)
    # the anchor vertex sits a little off its landmark: move its contour point alike
    offset = np.mod(par[pos] - lm_ref + period / 2, period) - period / 2
    arc = lm_c + offset * (total / period)
    pos, keep = np.unique(pos, return_index=True)
    return check_anchors(len(s), pos, arc[keep], total)


def user_anchors(
    loop: np.ndarray,
    contour: np.ndarray,
    vertices: Sequence[int],
    points: np.ndarray,
    *,
    tolerance: float | None = None,
    names: Sequence[str] | None = None,
    path: str | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Anchors from user correspondences: template vertex ids and their contour positions.

    Parameters
    ----------
    loop : (n,) int
        The silhouette loop (template vertex indices).
    contour : (N, 2)
        Contour loop, same frame as ``points``.
    vertices : (m,) int
        Template vertex index of each correspondence.
    points : (m, 2)
        Where each should go; snapped to the nearest contour point.
    tolerance
        Largest accepted distance of a point from the contour (same units);
        ``None`` accepts any.
    names
        How to name each entry in errors (default ``correspondence k``).

    Raises
    ------
    InputError
        A vertex not on the loop, a point too far from the contour, repeats,
        or an order that differs between the loops - naming the entry.
    """
    lp = np.asarray(loop, dtype=np.int64)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    verts = [int(v) for v in vertices]
    labels = list(names) if names is not None else [f"correspondence {k}" for k in range(len(pts))]
    if len(verts) != len(pts):
        raise ValueError("vertices and points must have the same length")
    where = {int(v): k for k, v in enumerate(lp)}
    pos = []
    for k, v in enumerate(verts):
        if v not in where:
            raise InputError(
                f"vertex {v} is not on the silhouette loop; use one of the loop's vertices "
                "(the fitting record's silhouette loop lists them)",
                path=path,
                element=labels[k],
            )
        pos.append(where[v])
    c = as_loop(contour, "contour")
    dist, arc = project_onto(pts, c)
    if tolerance is not None:
        for k in map(int, np.flatnonzero(dist > tolerance)):
            raise InputError(
                f"point {tuple(float(x) for x in pts[k])} is {dist[k]:.3g} from the contour "
                f"(more than {tolerance:.3g}); place it on the character's outline",
                path=path,
                element=labels[k],
            )
    return check_anchors(
        len(lp), np.array(pos), arc, cumulative_length(c)[1], names=labels, path=path
    )


def joint_anchors(
    positions: np.ndarray,
    arcs: np.ndarray,
    contour: np.ndarray,
    loop_xy: np.ndarray,
    rings: Sequence[np.ndarray],
    joints_xy: np.ndarray,
    goals_xy: np.ndarray,
    *,
    displace: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Anchors ``(positions, arcs)`` with one more per side of each given joint's ring.

    ``rings`` are loop positions (into ``loop_xy``, the silhouette loop's points as
    posed, world x, y) of each joint's ring of skin (where its weights split
    with its parent's); ``joints_xy`` (K, 2) the joints as posed, ``goals_xy``
    (K, 2) where they are given. Each run of consecutive ring positions along the
    loop (one per side of the limb) gets its middle vertex anchored at the
    contour point nearest to the given joint plus the vertex's offset from its
    joint as posed: the ring's sides land beside the drawn joint, not wherever
    the arc lengths between the tip and notch landmarks put them. A new anchor
    is kept only where it keeps the cyclic order of the anchors before it
    (tried in order) and is not on an anchored vertex. With ``displace`` > 0 a
    landmark anchor (one of ``positions``, which come first) that a side on the
    outline would cross gives way to it when the two lie more than ``displace``
    times the side's offset from its joint apart along the contour: the joint is
    given, a landmark that far off was paired with the wrong tip or notch (a
    hand lying along a coat's side); closer, it is a tie (an armpit notch a few
    vertices from the armpit's side of the shoulder's ring) and the landmark stays.
    A side hidden inside the outline (its nearest contour point farther from it
    than it is from its joint) displaces nothing.
    """
    c = as_loop(contour, "contour")
    cum, total = cumulative_length(c)
    n = len(loop_xy)
    pos = [int(p) for p in np.asarray(positions).ravel()]
    arc = [float(a) % total for a in np.asarray(arcs).ravel()]
    n_auto = len(pos)  # the first n_auto anchors are the landmarks'
    for ring, joint, goal in zip(rings, joints_xy, goals_xy, strict=True):
        r = np.unique(np.asarray(ring, dtype=np.int64))
        if not len(r):
            continue
        # runs of consecutive loop positions (cyclically)
        breaks = np.flatnonzero(np.diff(r) > 1)
        runs = np.split(r, breaks + 1)
        if len(runs) > 1 and r[0] == 0 and r[-1] == n - 1:
            runs = [np.r_[runs[-1], runs[0]]] + runs[1:-1]
        for run in runs:
            m = int(run[len(run) // 2])
            want = np.asarray(goal) + loop_xy[m] - np.asarray(joint)
            k = int(np.argmin(np.sum((c - want) ** 2, axis=1)))
            a = float(cum[k])
            if m in pos:
                continue
            offset2 = float(np.sum((want - goal) ** 2))
            hidden = float(np.sum((c[k] - want) ** 2)) > offset2
            for _ in range(3):  # at most two landmarks give way
                order = np.argsort(pos)
                p_sorted = np.array(pos)[order]
                a_sorted = np.array(arc)[order]
                i = int(np.searchsorted(p_sorted, m))
                before, after = a_sorted[i - 1], a_sorted[i % len(p_sorted)]
                # cyclically strictly between its neighbours' arcs
                span = (after - before) % total or total
                if 0 < (a - before) % total < span:
                    pos.append(m)
                    arc.append(a)
                    break
                if displace > 0 and not hidden:
                    # the neighbour it overshoots gives way if it is a landmark far off
                    nearer_before = (before - a) % total < (a - after) % total
                    j = int(order[i - 1] if nearer_before else order[i % len(p_sorted)])
                    gap = abs((arc[j] - a + total / 2) % total - total / 2)
                    if j < n_auto and len(pos) > 1 and gap > displace * float(np.sqrt(offset2)):
                        del pos[j], arc[j]
                        n_auto -= 1
                        continue
                break
    return check_anchors(n, np.array(pos), np.array(arc), total)
