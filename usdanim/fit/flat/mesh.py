"""The flat character's mesh: the cut-out triangulated in the picture plane.

:func:`triangulate_loop` triangulates one contour loop (picture pixels, x right, y
down, pixel centres at +0.5) with interior points at even spacing: the loop
resampled at ``boundary`` pixels, a hexagonal grid of points ``spacing`` apart
inside it (those nearer the loop than half a spacing dropped), then a Delaunay
triangulation of them all (``scipy.spatial.Delaunay``, Qhull) keeping the triangles
whose centroid lies inside the loop. A Delaunay triangulation need not contain
every edge of the loop; each missing one is split at its midpoint and the
triangulation redone (a conforming Delaunay triangulation by edge splitting,
Shewchuk's "Delaunay refinement" without the quality step), until every loop edge is
an edge of the mesh. scipy is chosen over a constrained triangulator (shapely's
``constrained_delaunay_triangles`` adds no interior points; Shewchuk's ``triangle``
forbids commercial use) because it is already a dependency and the edge check
makes the result a conforming one.

:func:`cutout_mesh` does every loop of a cut-out (parts cut out separately each get
their own mesh, one ``part`` index per vertex, so they keep their own layers).
Faces wind counter-clockwise in the world (y up), facing the picture camera.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from usdanim.fit.polyline import as_loop, cumulative_length, points_at, signed_area

__all__ = ["FlatMesh", "triangulate_loop", "cutout_mesh", "default_spacing"]

log = logging.getLogger(__name__)

#: Vertices a cut-out's mesh aims at (the interior spacing follows from its area).
TARGET_VERTICES = 2500
#: The loop's spacing, pixels, at most (finer than the interior: the outline stays exact).
BOUNDARY_SPACING = 2.0
_MAX_SPLITS = 12


@dataclass(frozen=True, eq=False)
class FlatMesh:
    """A triangulated cut-out, picture pixels.

    Attributes
    ----------
    pixels : (V, 2) float64
        Vertices, picture pixels (x right, y down).
    faces : (F, 3) int64
        Triangles, counter-clockwise with y up (clockwise on screen).
    part : (V,) int64
        Which loop (part) each vertex belongs to.
    boundary : tuple of (n,) int64
        Each part's loop as vertex indices, in order.
    """

    pixels: np.ndarray
    faces: np.ndarray
    part: np.ndarray
    boundary: tuple[np.ndarray, ...]


def default_spacing(loops: Sequence[np.ndarray], target: int = TARGET_VERTICES) -> float:
    """Interior spacing (pixels) that gives about ``target`` vertices to the loops' area
    (a hexagonal grid of spacing h has 2 / (sqrt(3) h^2) points per unit area)."""
    area = sum(abs(signed_area(as_loop(lp))) for lp in loops)
    return max(1.0, float(np.sqrt(2.0 * area / (np.sqrt(3.0) * target))))


def _inside(points: np.ndarray, loop: np.ndarray) -> np.ndarray:
    """(N,) bool: points strictly inside the closed polygon ``loop`` (even-odd rule)."""
    x, y = points[:, 0:1], points[:, 1:2]
    a, b = loop, np.roll(loop, -1, axis=0)
    ya, yb = a[None, :, 1], b[None, :, 1]
    crosses = (ya > y) != (yb > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = a[None, :, 0] + (y - ya) * (b[None, :, 0] - a[None, :, 0]) / (yb - ya)
    return np.count_nonzero(crosses & (x < xs), axis=1) % 2 == 1


def _hex_grid(lo: np.ndarray, hi: np.ndarray, h: float) -> np.ndarray:
    dy = h * np.sqrt(3.0) / 2.0
    rows = np.arange(lo[1], hi[1] + dy, dy)
    out = []
    for r, y in enumerate(rows):
        xs = np.arange(lo[0] + (h / 2 if r % 2 else 0.0), hi[0] + h, h)
        out.append(np.column_stack([xs, np.full(len(xs), y)]))
    return np.vstack(out) if out else np.zeros((0, 2))


def _edge_keys(faces: np.ndarray, n: int) -> np.ndarray:
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.sort(e, axis=1)
    return e[:, 0] * n + e[:, 1]


def triangulate_loop(
    loop: np.ndarray, spacing: float, *, boundary: float | None = None
) -> tuple[np.ndarray, np.ndarray, int]:
    """Triangulate the closed loop ``loop`` (N, 2) pixels (module notes).

    Returns ``(pixels (V, 2), faces (F, 3), n_boundary)``: the first ``n_boundary``
    vertices are the loop's, in order; faces counter-clockwise with y up.
    ValueError when the loop encloses no area.
    """
    from scipy.spatial import Delaunay, cKDTree

    q = as_loop(loop, "contour loop")
    if abs(signed_area(q)) < 1e-9:
        raise ValueError("the contour loop encloses no area")
    h = float(spacing)
    hb = min(h, BOUNDARY_SPACING) if boundary is None else float(boundary)
    _, total = cumulative_length(q)
    n_b = max(8, int(np.ceil(total / hb)))
    arc = np.arange(n_b) * (total / n_b)
    dense = points_at(q, np.arange(int(np.ceil(total / (h / 8)))) * (h / 8))
    grid = _hex_grid(q.min(axis=0), q.max(axis=0), h)
    if len(grid):
        grid = grid[_inside(grid, q)]
        dist, _ = cKDTree(dense).query(grid)
        grid = grid[dist > 0.5 * h]
    have = np.zeros(0, dtype=bool)
    ring = pts = faces = np.zeros((0, 2))
    for attempt in range(_MAX_SPLITS + 1):
        ring = points_at(q, arc)
        pts = np.vstack([ring, grid])
        faces = np.asarray(Delaunay(pts).simplices, dtype=np.int64)
        tri = pts[faces]
        area = 0.5 * ((tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1])
                      - (tri[:, 2, 0] - tri[:, 0, 0]) * (tri[:, 1, 1] - tri[:, 0, 1]))  # fmt: skip
        keep = (np.abs(area) > 1e-9 * h * h) & _inside(tri.mean(axis=1), ring)
        faces, area = faces[keep], area[keep]
        # counter-clockwise with y up = clockwise in pixels (negative area here)
        flip = area > 0
        faces[flip] = faces[flip][:, [0, 2, 1]]
        n = len(pts)
        have = np.isin(
            np.minimum(np.arange(len(ring)), np.roll(np.arange(len(ring)), -1)) * n
            + np.maximum(np.arange(len(ring)), np.roll(np.arange(len(ring)), -1)),
            _edge_keys(faces, n),
        )
        if have.all() or attempt == _MAX_SPLITS:
            break
        seg = np.diff(np.r_[arc, total])
        arc = np.sort(np.r_[arc, arc[~have] + seg[~have] / 2])
    if not have.all():
        log.warning("%d contour edges are not mesh edges after %d splits", int((~have).sum()),
                    _MAX_SPLITS)  # fmt: skip
    used = np.zeros(len(pts), dtype=bool)
    used[faces.ravel()] = True
    used[: len(ring)] = True
    remap = np.cumsum(used) - 1
    return pts[used], remap[faces], len(ring)


def cutout_mesh(loops: Sequence[np.ndarray], spacing: float | None = None) -> FlatMesh:
    """Triangulate every loop of a cut-out (picture pixels) into one :class:`FlatMesh`,
    one part per loop, at ``spacing`` pixels (None: :func:`default_spacing`)."""
    h = default_spacing(loops) if spacing is None else float(spacing)
    pix, faces, part, rings = [], [], [], []
    offset = 0
    for k, loop in enumerate(loops):
        p, f, n_b = triangulate_loop(loop, h)
        pix.append(p)
        faces.append(f + offset)
        part.append(np.full(len(p), k, dtype=np.int64))
        rings.append(np.arange(n_b, dtype=np.int64) + offset)
        offset += len(p)
    return FlatMesh(np.vstack(pix), np.vstack(faces), np.concatenate(part), tuple(rings))
