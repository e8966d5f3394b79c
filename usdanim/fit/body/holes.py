"""Closing the gaps the outer silhouette cannot reach (after the skin fit, step 5).

Why. The skin fit (4.2) pulls only the template's *outer* silhouette loop onto
the contour. Where the picture's outline spans two parts the template keeps
apart - an arm lying over a wide body, legs under a coat or skirt - the parts'
inner edges are free vertices: the arm's outer edge goes to the contour, the
body's side stays at the template's width, and a gap of uncovered character
opens between them. Measured on the generated family (``tests/fit_family.py``,
50 cases): the five cases under IoU 0.95 (0.893-0.946) were all such gaps.

What. The fitted mesh is rasterised through the picture camera; uncovered
pixels of the character's mask form components, and those of at least
``min_area`` of the mask's area are gaps. A gap's border vertices are the free
vertices (not silhouette-loop handles) on the fitted mesh's silhouette edges
(Hertzmann's: between a front- and a back-facing triangle of the fitted 2D
positions, see :mod:`usdanim.fit.body.silhouette`) within ``reach`` pixels of it.
Each casts a ray out of the mesh (down the gradient of the blurred coverage)
across the gap, in 0.5-pixel steps, to where the ray meets the mesh again or
leaves the mask; length ``L``. Which side fills the gap is the skeleton's call:
the part nearer the root lies behind its limbs (a body behind the arm over it),
so a vertex whose dominant joint is nearer the root than the dominant joint of
the vertex its ray meets moves the whole way (``L`` plus ``overlap`` pixels, so
it tucks under the other part), one farther from it is held where it is, and
so is the whole part in front (its dominant joint's vertices: left free, the
arm's inner side is dragged along by the body growing under it, over the
arm's outer edge and out of the picture's outline), and two at
the same depth (two legs under a skirt) move half way each (plus the overlap).
A ray that leaves the mask without meeting the mesh moves its vertex the whole
way. The moved vertices become extra handles of a second solve; ``rounds``
times, each on the result of the last.
"""

from __future__ import annotations

import numpy as np

from usdanim.camera import PictureCamera

__all__ = ["joint_depths", "gap_handles"]


def joint_depths(parents: np.ndarray) -> np.ndarray:
    """(J,) int: number of ancestors of each joint (roots 0; parents listed first)."""
    par = np.asarray(parents, dtype=np.int64)
    depth = np.zeros(len(par), dtype=np.int64)
    for j, p in enumerate(par):
        if p >= 0:
            depth[j] = depth[p] + 1
    return depth


def _silhouette_vertices(xy: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V,) bool: vertices on an edge between a front- and a back-facing triangle."""
    f = np.asarray(faces, dtype=np.int64)
    a, b, c = xy[f[:, 0]], xy[f[:, 1]], xy[f[:, 2]]
    area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    front = area > 0
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    side = np.tile(front, 3)
    key = np.sort(edges, axis=1)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.ravel()
    n_front = np.bincount(inv, weights=side.astype(np.float64))
    n_all = np.bincount(inv)
    mixed = (n_front > 0) & (n_front < n_all) | (n_all == 1)
    out = np.zeros(len(xy), dtype=bool)
    out[key[mixed[inv]].ravel()] = True
    return out


def _bilinear(img: np.ndarray, px: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``img`` (H, W) at pixel positions (N, 2) (centres at +0.5)."""
    h, w = img.shape
    x = np.clip(px[:, 0] - 0.5, 0, w - 1.001)
    y = np.clip(px[:, 1] - 0.5, 0, h - 1.001)
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = x - x0, y - y0
    return ((1 - fx) * (1 - fy) * img[y0, x0] + fx * (1 - fy) * img[y0, x0 + 1]
            + (1 - fx) * fy * img[y0 + 1, x0] + fx * fy * img[y0 + 1, x0 + 1])  # fmt: skip


def gap_handles(
    xy: np.ndarray,
    faces: np.ndarray,
    handles: np.ndarray,
    camera: PictureCamera,
    inside: np.ndarray,
    part: np.ndarray,
    depth: np.ndarray,
    *,
    min_area: float = 0.002,
    reach: float = 2.0,
    overlap: float = 1.5,
    max_length: float = 0.25,
) -> tuple[np.ndarray, np.ndarray]:
    """Extra skin-fit handles that close the gaps between parts (see the module docstring).

    Parameters
    ----------
    xy : (V, 2)
        Fitted positions, world x, y (metres).
    faces : (F, 3)
        Triangles (the welded mesh's).
    handles : (H,)
        The silhouette loop's vertices (already constrained; never moved here).
    camera
        The picture camera.
    inside : (H_px, W_px) bool
        The character's mask.
    part : (V,) int
        Each vertex's dominant joint.
    depth : (J,) int
        Each joint's depth in the skeleton (:func:`joint_depths`).
    min_area
        Smallest gap, as a fraction of the mask's area.
    reach
        Border vertices lie within this many pixels of the gap.
    overlap
        Pixels a moving vertex goes past its share of the gap.
    max_length
        Rays longer than this fraction of the mask's height are not followed.

    Returns
    -------
    vertices : (K,) int64, targets : (K, 2) float
        Free vertices to constrain and where (world x, y). Empty without gaps.
    """
    import cv2

    empty = np.zeros(0, dtype=np.int64), np.zeros((0, 2))
    m = np.asarray(inside, dtype=bool)
    area = int(np.count_nonzero(m))
    if area == 0:
        return empty
    from usdanim.fit.raster import template_mask

    f = np.asarray(faces, dtype=np.int64)
    covered = template_mask(xy, f, camera)
    gap = m & ~covered
    n_lab, labels, stats, _ = cv2.connectedComponentsWithStats(gap.astype(np.uint8), connectivity=8)
    big = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= min_area * area) + 1
    if not len(big):
        return empty
    holes = np.isin(labels, big)
    dist = cv2.distanceTransform((~holes).astype(np.uint8), cv2.DIST_L2, 3)
    px = camera.world_to_pixel(xy)
    sil = _silhouette_vertices(xy, f)
    sil[np.asarray(handles, dtype=np.int64)] = False
    near = sil & (_bilinear(dist, px) <= reach)
    cand = np.flatnonzero(near)
    if not len(cand):
        return empty
    # out of the mesh: down the gradient of the blurred coverage
    blur = cv2.GaussianBlur(covered.astype(np.float32), (0, 0), 2.0)
    gy, gx = np.gradient(blur)
    g = -np.stack([_bilinear(gx, px[cand]), _bilinear(gy, px[cand])], axis=1)
    norm = np.linalg.norm(g, axis=1)
    ok = norm > 1e-6
    cand, g = cand[ok], g[ok] / norm[ok, None]
    rows = np.flatnonzero(m.any(axis=1))
    limit = max_length * float(np.ptp(rows) + 1)
    t = np.arange(0.5, limit, 0.5)
    ray = px[cand, None, :] + t[None, :, None] * g[:, None, :]
    h, w = m.shape
    rx = np.clip(np.floor(ray[..., 0]).astype(np.int64), 0, w - 1)
    ry = np.clip(np.floor(ray[..., 1]).astype(np.int64), 0, h - 1)
    in_gap = holes[ry, rx]
    # the ray starts on the mesh's edge: skip what is still covered, then cross the gap
    started = np.maximum.accumulate(in_gap, axis=1)
    stop = started & ~in_gap
    has_start = started.any(axis=1)
    first = np.argmax(started, axis=1)
    if not np.any(has_start):
        return empty
    stop_at = np.where(stop.any(axis=1), np.argmax(stop, axis=1), -1)
    keep = has_start & (stop_at > 0) & (first <= 2 * reach)
    cand, g, stop_at = cand[keep], g[keep], stop_at[keep]
    if not len(cand):
        return empty
    length = t[stop_at]
    end = px[cand] + length[:, None] * g
    ex = np.clip(np.floor(end[:, 0]).astype(np.int64), 0, w - 1)
    ey = np.clip(np.floor(end[:, 1]).astype(np.int64), 0, h - 1)
    meets = covered[ey, ex]
    # the part met: the nearest mesh vertex to where the ray ends
    from scipy.spatial import cKDTree

    _, other = cKDTree(px).query(end)
    d_own, d_other = depth[part[cand]], depth[part[other]]
    share = np.where(d_own < d_other, 1.0, np.where(d_own > d_other, 0.0, 0.5))
    share = np.where(meets, share, 1.0)
    move = np.where(share > 0, share * length + overlap, 0.0)
    target_px = px[cand] + move[:, None] * g
    # the parts in front (met by a ray that moves the whole way) are held entirely
    front = np.unique(part[other[meets & (share == 1.0)]])
    held = np.isin(part, front)
    held[cand] = False
    held[np.asarray(handles, dtype=np.int64)] = False
    hv = np.flatnonzero(held)
    verts = np.r_[cand, hv].astype(np.int64)
    return verts, camera.pixel_to_world(np.r_[target_px, px[hv]])


def spill_handles(
    xy: np.ndarray,
    handles: np.ndarray,
    camera: PictureCamera,
    inside: np.ndarray,
    *,
    tolerance: float = 1.0,
    nearest: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Extra skin-fit handles that bring back what the fit pushed out of the outline.

    A skin fit that squeezes a wide template into thin drawn parts (a stick
    figure's neck and shoulders) folds free vertices out past the contour (a
    flap by the shoulder). Each free vertex projecting more than ``tolerance``
    pixels outside ``inside`` (the character's mask) is sent to the centre of the
    nearest pixel inside. Returns ``(vertices (K,), targets (K, 2) world x, y)``.
    ``nearest``: ``inside``'s distance field ``(dist, iy, ix)`` (scipy's
    ``distance_transform_edt(~inside, return_indices=True)``) when the caller has it.
    """
    from scipy.ndimage import distance_transform_edt

    m = np.asarray(inside, dtype=bool)
    px = camera.world_to_pixel(xy)
    h, w = m.shape
    if nearest is None:
        dist, (iy, ix) = distance_transform_edt(~m, return_indices=True)
    else:
        dist, iy, ix = nearest
    x = np.clip(np.floor(px[:, 0]).astype(np.int64), 0, w - 1)
    y = np.clip(np.floor(px[:, 1]).astype(np.int64), 0, h - 1)
    off_picture = (px[:, 0] < 0) | (px[:, 0] >= w) | (px[:, 1] < 0) | (px[:, 1] >= h)
    out = (dist[y, x] > tolerance) | off_picture
    out[np.asarray(handles, dtype=np.int64)] = False
    v = np.flatnonzero(out)
    target = np.stack([ix[y[v], x[v]] + 0.5, iy[y[v], x[v]] + 0.5], axis=1)
    return v.astype(np.int64), camera.pixel_to_world(target)
