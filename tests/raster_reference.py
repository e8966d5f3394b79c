"""An independent reference for raster tests: one ray per pixel centre, Moller-Trumbore.

Nothing of the raster's screen-space scan, edge functions or z-buffer is
shared: rays come from the inverse of the camera matrix and hit triangles in 3D.
"""

from __future__ import annotations

import numpy as np


def ray_cast(points, faces, world_to_clip, width, height, *, chunk=64):
    """Per pixel centre: nearest triangle (-1 none), its barycentrics (u, v) and NDC depth.

    ``points`` (V, 3) world, ``faces`` (F, 3), ``world_to_clip`` row-vector
    OpenGL clip matrix. Both faces of every triangle are hit. Returns four
    (height, width) arrays: triangle, u, v (weights of vertices 1 and 2) and depth.
    """
    points = np.asarray(points, float)
    faces = np.asarray(faces, int)
    inv = np.linalg.inv(world_to_clip)
    xs, ys = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    ndc = np.stack([xs / width * 2 - 1, 1 - ys / height * 2], -1).reshape(-1, 2)

    def unproject(z):
        h = np.concatenate([ndc, np.full((len(ndc), 1), z), np.ones((len(ndc), 1))], 1) @ inv
        return h[:, :3] / h[:, 3:]

    origin = unproject(-1.0)
    direction = unproject(1.0) - origin  # t in [0, 1] spans near..far
    v0, v1, v2 = (points[faces[:, k]] for k in range(3))
    e1, e2 = v1 - v0, v2 - v0
    n = len(ndc)
    best_t = np.full(n, np.inf)
    tri = np.full(n, -1)
    bu, bv = np.zeros(n), np.zeros(n)
    for s in range(0, len(faces), chunk):  # chunks of triangles bound the memory
        f = slice(s, s + chunk)
        pvec = np.cross(direction[:, None, :], e2[None, f])
        det = np.einsum("fk,pfk->pf", e1[f], pvec)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv_det = 1.0 / det
            tvec = origin[:, None, :] - v0[None, f]
            u = np.einsum("pfk,pfk->pf", tvec, pvec) * inv_det
            qvec = np.cross(tvec, e1[None, f])
            v = np.einsum("pk,pfk->pf", direction, qvec) * inv_det
            t = np.einsum("fk,pfk->pf", e2[f], qvec) * inv_det
            hit = (np.abs(det) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)
        t = np.where(hit, t, np.inf)
        k = np.argmin(t, axis=1)
        rows = np.arange(n)
        tk = t[rows, k]
        better = tk < best_t
        best_t[better] = tk[better]
        tri[better] = s + k[better]
        bu[better], bv[better] = u[rows, k][better], v[rows, k][better]
    p = origin + direction * np.where(tri >= 0, best_t, 0)[:, None]
    clip = np.concatenate([p, np.ones((n, 1))], 1) @ world_to_clip
    depth = np.where(tri >= 0, clip[:, 2] / clip[:, 3], np.inf)
    shape = (height, width)
    return tri.reshape(shape), bu.reshape(shape), bv.reshape(shape), depth.reshape(shape)
