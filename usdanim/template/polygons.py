"""Polygons as triangles: the fan from each polygon's first corner."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["fan_triangles"]


def fan_triangles(counts: Sequence[int] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fan-triangulate polygons of ``counts`` (P,) corners each (USD's faceVertexCounts).

    Polygon ``p``'s corners are ``s, s + 1, ..., s + counts[p] - 1`` of the
    concatenated corner list, ``s`` the sum of the counts before it; its
    triangle ``k`` is corners ``(s, s + k + 1, s + k + 2)``, so the winding is
    the polygon's. Polygons of fewer than three corners give none.

    Returns ``corners`` (T, 3) int64 indices into the corner list and
    ``polygon`` (T,) int64, the polygon each triangle comes from.
    """
    counts = np.asarray(counts, dtype=np.int64).ravel()
    starts = np.cumsum(counts) - counts
    n_tri = np.maximum(counts - 2, 0)
    polygon = np.repeat(np.arange(len(counts)), n_tri)
    k = np.arange(int(n_tri.sum())) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri)
    base = starts[polygon]
    return np.stack([base, base + k + 1, base + k + 2], axis=1), polygon
