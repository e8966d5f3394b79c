"""Zero level set of a sampled scalar field, as a closed triangle mesh (marching tetrahedra).

Hand-written because scikit-image is not a dependency and pymeshlab meshes
only muparser expressions, not sampled arrays; marching *tetrahedra* (each
grid cube split into the six Kuhn tetrahedra around its main diagonal) needs a
16-case table instead of 256, and on a consistent triangulation of space the
level set of the piecewise-linear field is a closed 2-manifold whenever no
sample is exactly zero.
"""

from __future__ import annotations

import numpy as np

__all__ = ["marching_tetrahedra"]

# The six tetrahedra of a unit cube sharing the diagonal (0,0,0)-(1,1,1): for each
# permutation (a, b, c) of the axes, the path 0 -> e_a -> e_a + e_b -> 1.
_PERMS = ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0))


def _tet_corners() -> np.ndarray:
    """(6, 4, 3) integer corner offsets of the Kuhn tetrahedra."""
    out = np.zeros((6, 4, 3), dtype=np.int64)
    for t, (a, b, _c) in enumerate(_PERMS):
        out[t, 1, a] = 1
        out[t, 2, a] = out[t, 2, b] = 1
        out[t, 3] = 1
    return out


def _case_table() -> tuple[np.ndarray, np.ndarray]:
    """Per 4-bit inside code: up to two triangles as (2, 3, 2) tet-corner pairs, and a count."""
    tris = np.zeros((16, 2, 3, 2), dtype=np.int64)
    count = np.zeros(16, dtype=np.int64)
    for code in range(16):
        inside = [i for i in range(4) if code >> i & 1]
        outside = [i for i in range(4) if not code >> i & 1]
        if len(inside) in (1, 3):
            lone = inside[0] if len(inside) == 1 else outside[0]
            others = [i for i in range(4) if i != lone]
            tris[code, 0] = [(lone, o) for o in others]
            count[code] = 1
        elif len(inside) == 2:
            (i, j), (k, m) = inside, outside
            tris[code, 0] = [(i, k), (i, m), (j, m)]
            tris[code, 1] = [(i, k), (j, m), (j, k)]
            count[code] = 2
    return tris, count


_CORNERS = _tet_corners()
_TRIS, _COUNT = _case_table()


def marching_tetrahedra(
    field: np.ndarray, origin: np.ndarray, spacing: float
) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate ``field == 0`` with normals pointing towards positive values.

    Parameters
    ----------
    field : (nx, ny, nz) float
        Samples at ``origin + spacing * (i, j, k)``; negative inside. Must be
        positive on the whole boundary of the grid for a closed result.
    origin : (3,) float
        World position of sample (0, 0, 0).
    spacing : float
        Grid step (same on every axis).

    Returns
    -------
    points : (V, 3) float64
    faces : (F, 3) int64
        Counter-clockwise seen from the positive side (outward for an SDF).
    """
    f = np.asarray(field, dtype=np.float64)
    # Nudge exact zeros so that no sample sits on the surface (keeps it manifold).
    f = np.where(f == 0.0, 1e-12, f)
    nx, ny, nz = f.shape
    strides = np.array([ny * nz, nz, 1], dtype=np.int64)
    inside = (f < 0).ravel()
    flat = f.ravel()
    ii, jj, kk = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), np.arange(nz - 1), indexing="ij")
    base = (ii * strides[0] + jj * strides[1] + kk).ravel()
    cube_offsets = np.array(
        [a * strides[0] + b * strides[1] + c for a in (0, 1) for b in (0, 1) for c in (0, 1)]
    )
    n_in = np.zeros(base.shape, dtype=np.int64)
    for off in cube_offsets:
        n_in += inside[base + off]
    base = base[(n_in > 0) & (n_in < 8)]
    corner_lin = _CORNERS @ strides  # (6, 4)
    verts = (base[:, None, None] + corner_lin[None]).reshape(-1, 4)  # (C*6, 4)
    code = (inside[verts] * (1 << np.arange(4))).sum(axis=1)
    cnt = _COUNT[code]
    keep = cnt > 0
    verts, code, cnt = verts[keep], code[keep], cnt[keep]
    tet_of_tri = np.concatenate([np.flatnonzero(cnt >= 1), np.flatnonzero(cnt == 2)])
    slot = np.concatenate(
        [np.zeros(int((cnt >= 1).sum()), int), np.ones(int((cnt == 2).sum()), int)]
    )
    pairs = _TRIS[code[tet_of_tri], slot]  # (T, 3, 2) tet-corner pairs
    tv = verts[tet_of_tri]  # (T, 4) grid indices
    a = np.take_along_axis(tv, pairs[..., 0], axis=1)
    b = np.take_along_axis(tv, pairs[..., 1], axis=1)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * flat.size + hi
    uniq, inverse = np.unique(key.ravel(), return_inverse=True)
    faces = inverse.reshape(-1, 3).astype(np.int64)
    e0, e1 = uniq // flat.size, uniq % flat.size
    f0, f1 = flat[e0], flat[e1]
    # Keep crossings off the grid corners: no near-zero edges, same topology.
    t = np.clip(f0 / (f0 - f1), 0.05, 0.95)
    p0 = _grid_points(e0, strides, origin, spacing)
    p1 = _grid_points(e1, strides, origin, spacing)
    points = p0 + t[:, None] * (p1 - p0)
    # Orient every triangle along the field's gradient in its tetrahedron: from
    # any inside corner to any outside corner of the tetrahedron.
    tcode = code[tet_of_tri]
    in_slot = np.argmax((tcode[:, None] >> np.arange(4)) & 1, axis=1)
    out_slot = np.argmax(((tcode[:, None] >> np.arange(4)) & 1) == 0, axis=1)
    p_in = _grid_points(tv[np.arange(len(tv)), in_slot], strides, origin, spacing)
    p_out = _grid_points(tv[np.arange(len(tv)), out_slot], strides, origin, spacing)
    tri = points[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", normal, p_out - p_in) < 0
    faces[flip] = faces[flip][:, ::-1]
    return points, faces


def _grid_points(lin: np.ndarray, strides: np.ndarray, origin, spacing: float) -> np.ndarray:
    i = lin // strides[0]
    j = (lin % strides[0]) // strides[1]
    k = lin % strides[1]
    return np.asarray(origin, dtype=np.float64) + spacing * np.stack([i, j, k], axis=1)
