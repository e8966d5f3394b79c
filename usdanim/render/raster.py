"""Visibility for the simple raster: projection and a z-buffered triangle scan.

Hand-written because usd-core ships no Hydra/usdview and OpenCV has no
z-buffer; it is vectorised over triangles and scanline spans (no per-pixel
Python loops). Shading lives in :mod:`usdanim.render.shade`.

Conventions
-----------
- Matrices are USD row-vector style: ``clip = [x, y, z, 1] @ world_to_clip``.
  Clip space is OpenGL's (what ``Gf.Frustum.ComputeProjectionMatrix`` gives):
  after the divide by ``w``, x and y in [-1, 1] span the image (y up) and z in
  [-1, 1] runs from the near to the far plane. Orthographic projections have
  ``w = 1``.
- Image pixels (or samples): x right, y down, origin at the top-left corner,
  centres at +0.5, as the picture's pixels. A sample belongs to a triangle
  when its centre is inside it; edges are inclusive up to a 1e-5 barycentric
  tolerance, so shared edges never leave cracks (the z-test picks one side).
- Front faces are counter-clockwise as seen by the camera (USD's
  ``rightHanded`` orientation).

Algorithm
---------
Triangles are grouped by the number of sample rows their bounding box spans
(size classes 1, 2, 3, 4, 6, 8, 12 …); for each class one ``(rows, n)``
array gives every row's span between the three edges, so only covered samples
are ever generated. Depth (NDC z, affine in screen space) and the triangle
index are packed into one int64 key (32 bits of depth, 24 of index) and
resolved per sample with ``np.minimum.at``: a z-buffer in which ties go to the
lower triangle index, so the result is deterministic.

Limits: no near-plane clipping (a triangle with a vertex at ``w <= 0``, behind
a perspective camera, is dropped whole; samples beyond the near or far plane
are discarded); at most 2**24 - 1 triangles per pass.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "Fragments",
    "MAX_TRIANGLES",
    "project",
    "vertex_normals",
    "zbuffer",
    "zbuffer_window",
    "decode_zbuffer",
    "rasterize",
]

MAX_TRIANGLES = 1 << 24  # the triangle index uses 24 bits of the z-buffer key
EMPTY = np.iinfo(np.int64).max  # z-buffer key of a sample that nothing covers
_EDGE_EPS = 1e-5  # barycentric tolerance on edges (no cracks)
_CHUNK = 1 << 20  # (row, triangle) pairs per block, bounds the memory of one block
_SIZES = np.array(
    [1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256, 384, 512, 768, 1024]
    + [1536, 2048, 3072, 4096, 6144, 8192, 12288, 16384, 24576, 32768],
    dtype=np.int64,
)


@dataclass(frozen=True, eq=False)
class Fragments:
    """The visibility of one raster pass, per sample.

    Attributes
    ----------
    triangle : (H, W) int32
        Index of the visible triangle, -1 where nothing is drawn.
    depth : (H, W) float32
        Its NDC depth in [-1, 1] (near to far), +inf where nothing is drawn
        (quantised to 32 bits).
    """

    triangle: np.ndarray
    depth: np.ndarray


def project(points: np.ndarray, world_to_clip: np.ndarray, width: int, height: int):
    """World points → pixel coordinates, NDC depth and clip ``w``.

    Parameters
    ----------
    points : (V, 3) float
    world_to_clip : (4, 4) float
        Row-vector projection (``clip = [p, 1] @ M``), OpenGL clip space.
    width, height : int
        Image size in pixels (or samples).

    Returns
    -------
    xy : (V, 2) float64 pixel coordinates (x right, y down, centres at +0.5)
    z : (V,) float64 NDC depth (-1 near, +1 far)
    w : (V,) float64 clip w (1 for orthographic cameras; <= 0 behind the camera)
    """
    pts = np.asarray(points, dtype=np.float64)
    m = np.asarray(world_to_clip, dtype=np.float64)
    clip = pts @ m[:3] + m[3]
    w = clip[:, 3]
    safe = np.where(np.abs(w) > 1e-12, w, 1e-12)
    ndc = clip[:, :3] / safe[:, None]
    xy = np.empty((len(pts), 2))
    xy[:, 0] = (ndc[:, 0] + 1.0) * 0.5 * width
    xy[:, 1] = (1.0 - ndc[:, 1]) * 0.5 * height
    return xy, ndc[:, 2], w


def vertex_normals(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) unit vertex normals: area-weighted mean of the adjacent face normals.

    Isolated or degenerate vertices get (0, 0, 0).
    """
    p = np.asarray(points, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    fn = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])  # 2 × area × normal
    idx = f.ravel()
    n = np.empty_like(p)
    for k in range(3):
        n[:, k] = np.bincount(idx, weights=np.repeat(fn[:, k], 3), minlength=len(p))
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def _setup(xy, z, w, faces, window, cull_back):
    """Per-triangle bounding boxes and signed areas of the drawable triangles.

    ``window`` is the sample rectangle ``(x0, y0, x1, y1)`` (end exclusive) the
    boxes are clipped to. Per-corner arrays are (3, F) (one row per corner),
    which keeps every operation on contiguous rows.
    """
    wx0, wy0, wx1, wy1 = window
    ft = faces.T
    x, y = xy[:, 0][ft], xy[:, 1][ft]  # (3, F)
    area2 = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0])
    # Pixel y points down, so a counter-clockwise (front-facing) triangle has area2 < 0.
    front = area2 < 0
    zt, wt = z[ft], w[ft]
    keep = (np.abs(area2) > 1e-12) & (wt[0] > 1e-9) & (wt[1] > 1e-9) & (wt[2] > 1e-9)
    keep &= ~(
        ((zt[0] > 1) & (zt[1] > 1) & (zt[2] > 1)) | ((zt[0] < -1) & (zt[1] < -1) & (zt[2] < -1))
    )
    keep &= ~(np.asarray(cull_back, bool) & ~front)
    with np.errstate(invalid="ignore"):
        x0 = np.maximum(np.ceil(np.minimum(np.minimum(x[0], x[1]), x[2]) - 0.5), wx0)
        x1 = np.minimum(np.floor(np.maximum(np.maximum(x[0], x[1]), x[2]) - 0.5), wx1 - 1)
        y0 = np.maximum(np.ceil(np.minimum(np.minimum(y[0], y[1]), y[2]) - 0.5), wy0)
        y1 = np.minimum(np.floor(np.maximum(np.maximum(y[0], y[1]), y[2]) - 0.5), wy1 - 1)
        keep &= (x1 >= x0) & (y1 >= y0) & np.isfinite(area2)
    box = [np.nan_to_num(b).astype(np.int64) for b in (x0, x1, y0, y1)]
    return np.flatnonzero(keep), x, y, zt, area2, box, front


def zbuffer(
    xy: np.ndarray,
    z: np.ndarray,
    faces: np.ndarray,
    width: int,
    height: int,
    *,
    w: np.ndarray | None = None,
    cull_back: bool | np.ndarray = False,
) -> np.ndarray:
    """Z-buffered visibility of triangles at sample centres, as packed keys.

    Parameters
    ----------
    xy : (V, 2) float
        Pixel (sample) coordinates, see :func:`project`.
    z : (V,) float
        NDC depth; samples outside [-1, 1] are discarded.
    faces : (F, 3) int
        Triangles; F < 2**24.
    width, height : int
        Grid size.
    w : (V,) float, optional
        Clip w; triangles with a vertex at ``w <= 0`` are dropped. Default 1.
    cull_back : bool or (F,) bool
        Drop back-facing (clockwise as seen by the camera) triangles.

    Returns
    -------
    (height · width,) int64
        Per sample (row-major) ``depth_q << 24 | triangle``, or :data:`EMPTY`.
    """
    keys, _ = zbuffer_window(xy, z, faces, width, height, w=w, cull_back=cull_back, crop=False)
    return keys


def zbuffer_window(
    xy: np.ndarray,
    z: np.ndarray,
    faces: np.ndarray,
    width: int,
    height: int,
    *,
    w: np.ndarray | None = None,
    cull_back: bool | np.ndarray = False,
    crop: bool = True,
    align: int = 1,
) -> tuple[np.ndarray, tuple[int, int, int, int]]:
    """:func:`zbuffer` over just the samples the drawn triangles' boxes can cover.

    Arguments as :func:`zbuffer`; with ``crop`` the keys cover only the
    rectangle ``window = (x0, y0, x1, y1)`` of samples (end exclusive, the
    union of the drawable triangles' bounding boxes, grown to multiples of
    ``align`` and kept inside the grid); every sample outside it is
    :data:`EMPTY`. The keys inside are the same as :func:`zbuffer`'s.

    Returns
    -------
    keys : ((y1 - y0) · (x1 - x0),) int64, row-major over the window
    window : (x0, y0, x1, y1)
    """
    xy = np.asarray(xy, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(faces) >= MAX_TRIANGLES:
        raise ValueError(f"at most {MAX_TRIANGLES - 1} triangles per pass")
    w = np.ones(len(z)) if w is None else np.asarray(w, dtype=np.float64)
    window = (0, 0, width, height)
    if not len(faces):
        if crop:
            return np.zeros(0, np.int64), (0, 0, 0, 0)
        return np.full(width * height, EMPTY, dtype=np.int64), window
    setup = _setup(xy, z, w, faces, window, cull_back)
    if crop:
        kept, box = setup[0], setup[5]
        if not len(kept):
            return np.zeros(0, np.int64), (0, 0, 0, 0)
        lo = [int(box[0][kept].min()), int(box[2][kept].min())]
        hi = [int(box[1][kept].max()) + 1, int(box[3][kept].max()) + 1]
        window = (
            lo[0] // align * align,
            lo[1] // align * align,
            min(width, -(-hi[0] // align) * align),
            min(height, -(-hi[1] // align) * align),
        )
    zbuf = np.full((window[2] - window[0]) * (window[3] - window[1]), EMPTY, dtype=np.int64)
    _fill(zbuf, setup, window)
    return zbuf, window


def decode_zbuffer(zbuf: np.ndarray, width: int, height: int) -> Fragments:
    """Unpack :func:`zbuffer` keys into triangle indices and depths."""
    hit = zbuf != EMPTY
    tri = np.full(width * height, -1, dtype=np.int32)
    tri[hit] = (zbuf[hit] & 0xFFFFFF).astype(np.int32)
    depth = np.full(width * height, np.inf, dtype=np.float32)
    depth[hit] = ((zbuf[hit] >> 24).astype(np.float64) / 0xFFFFFFFF * 2.0 - 1.0).astype(np.float32)
    return Fragments(tri.reshape(height, width), depth.reshape(height, width))


def rasterize(
    xy: np.ndarray,
    z: np.ndarray,
    faces: np.ndarray,
    width: int,
    height: int,
    *,
    w: np.ndarray | None = None,
    cull_back: bool | np.ndarray = False,
) -> Fragments:
    """Nearest triangle and its depth per sample; arguments as :func:`zbuffer`."""
    keys = zbuffer(xy, z, faces, width, height, w=w, cull_back=cull_back)
    return decode_zbuffer(keys, width, height)


def _fill(zbuf, setup, window) -> None:
    """Z-test every drawable triangle of ``setup`` (:func:`_setup`) into the window's keys."""
    kept, x, y, zt, area2, (bx0, bx1, by0, by1), _ = setup
    wx0, wy0, wx1, wy1 = window
    height = wy1 - wy0
    if not len(kept):
        return
    x, y, zt, a = x[:, kept], y[:, kept], zt[:, kept], area2[kept]
    bx0, bx1, by0 = bx0[kept], bx1[kept], by0[kept]
    # Barycentric b_i = cross(p_j - P, p_k - P) / area2 = c0 + dx·X + dy·Y (P = sample centre).
    c0 = np.empty((3, len(kept)))
    dx = np.empty((3, len(kept)))
    dy = np.empty((3, len(kept)))
    for i, (j, k) in enumerate(((1, 2), (2, 0), (0, 1))):
        dx[i] = (y[j] - y[k]) / a
        dy[i] = (x[k] - x[j]) / a
        c0[i] = (x[j] * y[k] - x[k] * y[j]) / a
    # NDC depth is affine on screen: z = zc0 + zx·X + zy·Y.
    zc0 = (zt * c0).sum(0)
    zx = (zt * dx).sum(0)
    zy = (zt * dy).sum(0)
    # Rows are processed as (rows, triangles) arrays, one per row-count class.
    cls = np.searchsorted(_SIZES, by1[kept] - by0 + 1)
    rows = np.minimum(_SIZES[cls], height)
    oy = np.minimum(by0, wy1 - rows)  # slide inside the window: extra rows are empty
    order = np.argsort(cls, kind="stable")
    bounds = np.flatnonzero(np.diff(cls[order])) + 1
    for members in np.split(order, bounds):
        gh = int(rows[members[0]])
        step = max(1, _CHUNK // gh)
        for s in range(0, len(members), step):
            sel = members[s : s + step]
            _fill_rows(zbuf, sel, gh, oy, bx0, bx1, c0, dx, dy, zc0, zx, zy, kept, window)


def _fill_rows(zbuf, sel, gh, oy, bx0, bx1, c0, dx, dy, zc0, zx, zy, kept, window) -> None:
    """Scanline spans of the triangles ``sel`` over ``gh`` rows from ``oy``, z-tested."""
    wx0, wy0, wx1, _ = window
    width = wx1 - wx0
    Y = oy[sel][None, :] + np.arange(gh)[:, None] + 0.5  # (gh, n) sample-centre y
    lo = np.broadcast_to(bx0[sel].astype(np.float64), Y.shape).copy()  # first column centre
    hi = np.broadcast_to(bx1[sel].astype(np.float64), Y.shape).copy()
    lo += 0.5
    hi += 0.5
    for i in range(3):
        ex = dx[i, sel]
        # b_i(X) = base + ex·X >= -eps: a bound on X where ex != 0, all or nothing where ex == 0.
        base = c0[i, sel][None, :] + dy[i, sel][None, :] * Y + _EDGE_EPS
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = -base / ex[None, :]
        np.maximum(lo, np.where(ex > 0, bound, -np.inf), out=lo)
        np.minimum(hi, np.where(ex < 0, bound, np.inf), out=hi)
        flat = ex == 0
        if flat.any():
            hi[flat[None, :] & (base < 0)] = -np.inf
    ix0 = np.ceil(lo - 0.5)
    length = np.floor(hi - 0.5) - ix0 + 1
    spans = np.flatnonzero(length > 0)  # row-major over (gh, n)
    if not len(spans):
        return
    n = len(sel)
    length = length.ravel()[spans].astype(np.int64)
    ix0 = ix0.ravel()[spans]
    row, col = np.divmod(spans, n)
    tri = sel[col]
    y_px = oy[tri] + row
    starts = np.cumsum(length) - length
    total = int(length.sum())
    within = np.arange(total, dtype=np.int64)
    within -= np.repeat(starts, length)
    pix = np.repeat((y_px - wy0) * width + (ix0.astype(np.int64) - wx0), length)
    pix += within
    # Depth at the first sample of each span, then its x slope along the span. It is
    # monotonic along a span (rounding is), so its ends tell whether any sample leaves [-1, 1].
    slope = zx[tri]
    z_first = zc0[tri] + slope * (ix0 + 0.5) + zy[tri] * (y_px + 0.5)
    z_last = z_first + slope * (length - 1)
    inside = bool(
        (z_first >= -1.0).all()
        and (z_first <= 1.0).all()
        and (z_last >= -1.0).all()
        and (z_last <= 1.0).all()
    )
    zs = np.repeat(z_first, length)
    zs += np.repeat(slope, length) * within
    ok = None if inside else (zs >= -1.0) & (zs <= 1.0)
    zs += 1.0
    zs *= 0.5 * 0xFFFFFFFF
    key = zs.astype(np.int64)
    key <<= 24
    key |= np.repeat(kept[tri], length)
    if ok is not None and not ok.all():
        pix, key = pix[ok], key[ok]
    np.minimum.at(zbuf, pix, key)
