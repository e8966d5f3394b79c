"""The template's silhouette loop (paper section 3, Hertzmann's silhouette edges [9]).

Frames and conventions
----------------------
- Input points are world coordinates (metres, y up, right-handed); the picture
  camera is orthographic and looks down -z, so a point projects to its
  ``(x, y)`` and a triangle whose counter-clockwise winding (outward normal,
  USD's default ``rightHanded`` orientation) has ``normal.z > 0`` faces the
  camera ("front-facing"). Its projected signed area is then positive.
- **Orientation of a loop**: counter-clockwise *as seen by the camera*, i.e. a
  positive shoelace area in world ``(x, y)`` with y up. In picture pixels
  (y down) the same loop has a negative shoelace area; it still runs
  counter-clockwise on screen. :func:`signed_area` measures it in whatever
  2D frame it is given.

A silhouette edge separates a front-facing and a back-facing triangle (or is a
boundary edge of an open mesh). Such edges also run inside the projected
shape - under the chin, along the armpits, between the legs - so the *outer*
loop is taken as the silhouette vertices lying on the outer boundary of the
projection: the projection is rasterised (every pixel a triangle touches,
:func:`usdanim.fit.raster.triangle_mask`), its outer boundary traced with
``cv2.findContours``, and the silhouette vertices within ``tolerance`` pixels
of that boundary are ordered by where they project onto it. The result has
each vertex once and is closed implicitly (the last vertex is followed by the
first).
"""

from __future__ import annotations

import logging

import numpy as np

from usdanim.errors import InputError
from usdanim.fit.polyline import signed_area
from usdanim.fit.raster import triangle_mask

__all__ = [
    "projected_signed_areas",
    "silhouette_edges",
    "outer_silhouette_loop",
]

log = logging.getLogger(__name__)


def _check_mesh(points: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(points, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"points must have shape (V, 3) or (V, 2), got {p.shape}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"faces must have shape (F, 3), got {f.shape}")
    if f.size and (f.min() < 0 or f.max() >= len(p)):
        raise ValueError("faces index points that do not exist")
    return p, f


def projected_signed_areas(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) signed area of each triangle projected on the view plane, metres².

    Positive for triangles facing the camera (normal.z > 0 for counter-clockwise
    winding); this is ``normal.z`` times half the triangle's 3D area.
    """
    p, f = _check_mesh(points, faces)
    a, b, c = p[f[:, 0], :2], p[f[:, 1], :2], p[f[:, 2], :2]
    u, v = b - a, c - a
    return 0.5 * (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])


def silhouette_edges(points: np.ndarray, faces: np.ndarray, *, edge_on: float = 1e-9) -> np.ndarray:
    """(E, 2) int64 edges ``(i, j)``, ``i < j``, sorted: Hertzmann's silhouette edges.

    An edge is a silhouette edge when its triangles are not all strictly
    front-facing nor all strictly back-facing: a front-facing next to a
    back-facing triangle, or any triangle seen edge-on (projected area at most
    ``edge_on`` times the mean, which marching-cubes and extruded meshes have
    exactly at their outline), or a single triangle (the boundary of an open
    mesh, always part of its outline).
    """
    p, f = _check_mesh(points, faces)
    if not len(f):
        return np.zeros((0, 2), dtype=np.int64)
    area = projected_signed_areas(p, f)
    eps = edge_on * float(np.mean(np.abs(area)))
    side = np.where(area > eps, 1, np.where(area < -eps, -1, 0))
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e.sort(axis=1)
    sd = np.tile(side, 3)
    key = e[:, 0] * len(p) + e[:, 1]
    order = np.argsort(key, kind="stable")
    key, sd, e = key[order], sd[order], e[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    count = np.diff(np.r_[starts, len(key)])
    n_front = np.add.reduceat((sd > 0).astype(np.int64), starts)
    n_back = np.add.reduceat((sd < 0).astype(np.int64), starts)
    keep = (n_front < count) & (n_back < count) | (count == 1)
    return e[starts[keep]]


def _outer_contour(mask: np.ndarray) -> np.ndarray:
    """(K, 2) float (col, row) of the largest external contour of a mask."""
    import cv2

    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 2))
    best = max(contours, key=cv2.contourArea)
    return best.reshape(-1, 2).astype(np.float64)


def _project_on_polyline(points: np.ndarray, poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of each point to a closed polyline and the arc length of its foot point."""
    from scipy.spatial import cKDTree

    nxt = np.roll(poly, -1, axis=0)
    seg = nxt - poly
    seg_len = np.linalg.norm(seg, axis=1)
    arc = np.r_[0.0, np.cumsum(seg_len)[:-1]]
    _, k = cKDTree(poly).query(points)
    best_d = np.full(len(points), np.inf)
    best_t = np.zeros(len(points))
    for s in (k - 1) % len(poly), k:  # the two segments around the nearest sample
        d2 = np.maximum(seg_len[s] ** 2, 1e-300)
        u = np.clip(np.einsum("ij,ij->i", points - poly[s], seg[s]) / d2, 0.0, 1.0)
        foot = poly[s] + u[:, None] * seg[s]
        d = np.linalg.norm(points - foot, axis=1)
        better = d < best_d
        best_d[better] = d[better]
        best_t[better] = arc[s[better]] + u[better] * seg_len[s[better]]
    return best_d, best_t


def _on_outline(cand: np.ndarray, xy: np.ndarray, f: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """(C,) bool: the projected vertex is not interior to the union of projected triangles.

    A vertex is interior when a triangle not incident to it contains it
    strictly, or when its own incident triangles' wedges cover all directions.
    """
    from scipy.spatial import cKDTree

    keep = np.ones(len(cand), dtype=bool)
    if not len(cand):
        return keep
    tri = xy[f]
    cen = tri.mean(axis=1)
    rad = np.max(np.linalg.norm(tri - cen[:, None, :], axis=2), axis=1) * (1 + 1e-9)
    tree = cKDTree(xy[cand])
    near = np.flatnonzero(tree.query(cen)[0] <= rad)  # triangles that reach a candidate
    lists = tree.query_ball_point(cen[near], rad[near])
    counts = np.fromiter((len(x) for x in lists), dtype=np.int64, count=len(lists))
    ti = np.repeat(near, counts)
    ci = np.fromiter((c for x in lists for c in x), dtype=np.int64, count=int(counts.sum()))
    v = cand[ci]
    fi = f[ti]
    incident = np.any(fi == v[:, None], axis=1)
    # (1) strictly inside a triangle that does not use the vertex
    o = ~incident
    a, b, c = tri[ti[o], 0], tri[ti[o], 1], tri[ti[o], 2]
    p = xy[v[o]]

    def cross(u, w):
        return u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]

    d = cross(b - a, c - a)
    ok = np.abs(d) > 0
    d = np.where(ok, d, 1.0)
    l1 = cross(p - a, c - a) / d
    l2 = cross(b - a, p - a) / d
    inside = ok & (l1 > eps) & (l2 > eps) & (1 - l1 - l2 > eps)
    keep[ci[o][inside]] = False
    # (2) the vertex's own triangles cover every direction around it (triangles
    # seen edge-on cover nothing and have no defined wedge)
    tri_area = 0.5 * np.abs(cross(tri[ti, 1] - tri[ti, 0], tri[ti, 2] - tri[ti, 0]))
    inc = incident & keep[ci] & (tri_area > 1e-9 * float(np.mean(tri_area)))
    ci_i, fi_i = ci[inc], fi[inc]
    others = fi_i[fi_i != cand[ci_i][:, None]].reshape(-1, 2)
    dirs = xy[others] - xy[cand[ci_i]][:, None, :]
    ang = np.arctan2(dirs[..., 1], dirs[..., 0])
    lo = np.minimum(ang[:, 0], ang[:, 1])
    hi = np.maximum(ang[:, 0], ang[:, 1])
    wrap = (hi - lo) > np.pi  # the wedge (always < pi) crosses the -pi/pi cut
    order = np.lexsort((lo, ci_i))
    # only a vertex whose wedges add up to a full turn can be surrounded
    total = np.bincount(
        ci_i, weights=np.where(wrap, 2 * np.pi - (hi - lo), hi - lo), minlength=len(cand)
    )
    for k in np.flatnonzero(total >= 2 * np.pi - 1e-6):
        sel = order[ci_i[order] == k]
        iv = []
        for s, e, w in zip(lo[sel], hi[sel], wrap[sel], strict=True):
            iv.extend([(e, np.pi), (-np.pi, s)] if w else [(s, e)])
        iv.sort()
        reach, gap = -np.pi, False
        for s, e in iv:
            if s > reach + eps:
                gap = True
                break
            reach = max(reach, e)
        if not gap and reach >= np.pi - eps:
            keep[k] = False
    return keep


def outer_silhouette_loop(
    points: np.ndarray,
    faces: np.ndarray,
    *,
    pixel: float | None = None,
    tolerance: float = 2.0,
    max_side: int = 4096,
) -> np.ndarray:
    """Ordered template vertex indices along the outer boundary of the projection.

    Parameters
    ----------
    points : (V, 3) float
        World positions, metres (only x, y are used: orthographic view down -z).
    faces : (F, 3) int
        Triangles, counter-clockwise = outward. Pass a subset of the faces for
        the loop of one part.
    pixel : float, optional
        Raster pixel size, metres. Default: a third of the median projected
        silhouette-edge length or 1/512 of the projection's larger side,
        whichever is smaller, limited so the raster's longer side is at most
        ``max_side`` pixels.
    tolerance : float
        How close to the traced outer boundary (in raster pixels) a silhouette
        vertex must project to be a candidate. The traced boundary runs through
        the centres of the outermost covered pixels, so vertices on the true
        outline are within about one pixel of it. Candidates interior to the
        projection (inside a triangle that does not use them, or surrounded by
        their own triangles) are then dropped, so every loop vertex lies on the
        outline itself.

    Returns
    -------
    (n,) int64
        Vertex indices, each once, counter-clockwise as seen by the camera
        (positive :func:`signed_area` of ``points[loop, :2]``); the loop closes
        from the last vertex back to the first.

    Raises
    ------
    InputError
        When no triangle faces the camera or the projection has no area.
    """
    p, f = _check_mesh(points, faces)
    areas = projected_signed_areas(p, f)
    if not np.any(areas > 0):
        raise InputError(
            "the template has no front-facing triangle seen from the picture camera "
            "(looking down -z); check its orientation and winding",
            element="faces",
        )
    edges = silhouette_edges(p, f)
    sil = np.unique(edges)
    xy = p[:, :2]
    used = np.unique(f)
    lo, hi = xy[used].min(axis=0), xy[used].max(axis=0)
    extent = float(np.max(hi - lo))
    if not extent > 0:
        raise InputError("the template's projection has no extent", element="points")
    if pixel is None:
        lengths = np.linalg.norm(xy[edges[:, 0]] - xy[edges[:, 1]], axis=1)
        med = float(np.median(lengths[lengths > 0])) if np.any(lengths > 0) else extent / 256
        pixel = min(med / 3.0, extent / 512)
    pixel = max(float(pixel), extent / (max_side - 8))
    margin = 4
    origin = np.array([lo[0] - margin * pixel, hi[1] + margin * pixel])
    shape = (
        int(np.ceil((hi[1] - lo[1]) / pixel)) + 2 * margin + 1,
        int(np.ceil((hi[0] - lo[0]) / pixel)) + 2 * margin + 1,
    )
    # raster frame: column (x - origin x) / pixel, row (origin y - y) / pixel, centres at integers
    col = (p[:, 0] - origin[0]) / pixel
    row = (origin[1] - p[:, 1]) / pixel
    mask = triangle_mask(np.stack([col, row], axis=1), f, shape, touched=True, centre=0.0)
    contour_px = _outer_contour(mask.astype(np.uint8))
    if len(contour_px) < 3:
        raise InputError("the template's projection is too small to trace", element="points")
    # back to world x, y (the raster's rows grow downwards)
    contour = np.stack(
        [origin[0] + contour_px[:, 0] * pixel, origin[1] - contour_px[:, 1] * pixel], axis=1
    )
    dist, t = _project_on_polyline(xy[sil], contour)
    near = dist <= tolerance * pixel
    cand, t = sil[near], t[near]
    on = _on_outline(cand, xy, f)
    cand, t = cand[on], t[on]
    loop = cand[np.lexsort((cand, t))]
    if len(loop) < 3:
        raise InputError(
            "fewer than three silhouette vertices lie on the outline of the template's projection",
            element="faces",
        )
    if signed_area(xy[loop]) < 0:
        loop = loop[::-1].copy()
    log.debug(
        "silhouette: %d edges, %d on the outer loop (raster %dx%d, pixel %.3g m)",
        len(edges),
        len(loop),
        shape[1],
        shape[0],
        pixel,
    )
    return loop.astype(np.int64)
