"""Contour loops: the ordered outer outline of a cut-out (paper section 3).

Coordinates are picture pixels: x right, y down, origin at the top-left
corner of the picture, the centre of pixel (column i, row j) at
(i + 0.5, j + 0.5).

Orientation. A loop is **counter-clockwise as a viewer sees the picture**:
from its first point (the topmost) it goes down the left side first. Because
y points down, such a loop has a *negative* shoelace sum
``A = 1/2 * sum(x_i * y_(i+1) - x_(i+1) * y_i)`` in pixel coordinates; mapped
to the world (y up) by :class:`usdanim.camera.PictureCamera` it has a positive
area, i.e. it is counter-clockwise there too.

How a loop is traced (:func:`contour_loop`):

1. the mask's connected components (8-connected) are found; the largest is
   kept and the others ("islands") are dropped (their areas are kept on the
   loop, :attr:`ContourLoop.islands`, for the caller to report once); its holes
   are filled (only the outer outline matters);
2. OpenCV's ``findContours`` gives the outline as a chain of boundary-pixel
   centres, which is resampled at 1 px spacing;
3. each point is moved along its normal to where the lightly blurred mask
   (Gaussian, sigma 0.8 px) crosses 0.5 -- a sub-pixel edge;
4. the result is smoothed a little (circular Gaussian over the arc) and
   resampled at uniform arc length to ``count`` points.

A **soft matte** (float values in [0, 1] with some strictly between, e.g. an
antialiased PNG alpha or a coverage render) is its own sub-pixel edge: the
region is ``matte >= 0.5``, step 3 takes the 0.5 crossing of the bilinearly
interpolated matte itself (no blur), and step 4 does not smooth (the crossings
are already sub-pixel; smoothing would round the crotch and fingertips
inwards). A coverage matte's 0.5 iso-line lies on the true outline to a few
hundredths of a pixel along straight edges. A bool (or 0/1) mask takes the
binary path above, unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usdanim.errors import InputError

__all__ = [
    "ContourLoop",
    "DEFAULT_COUNT",
    "contour_loop",
    "is_soft_matte",
    "outer_region",
    "resample_loop",
    "signed_area",
    "loop_length",
    "rasterize_loop",
    "distance_to_loop",
]

#: Default number of points of a resampled loop.
DEFAULT_COUNT = 512
_EDGE_SIGMA = 0.8  # px: blur of the binary mask before its 0.5 level is taken
_SMOOTH_SIGMA = 1.0  # px of arc: the light smoothing of the refined outline
_SEARCH = 2.0  # px: how far along the normal the sub-pixel edge is searched


@dataclass(frozen=True)
class ContourLoop:
    """A closed contour loop (the last point connects back to the first).

    Attributes
    ----------
    points
        (N, 2) float64 picture pixels (x right, y down, pixel centres at +0.5),
        N >= 3, counter-clockwise as seen on the picture (negative
        :func:`signed_area`), first point topmost; read-only.
    part
        Name of the part the loop outlines (``"body"`` for the whole figure).
    islands
        Pixel areas of the mask's other components, left out of the outline (the
        command that made the mask warns about them, once: usdanim.app.cutout).
    """

    points: np.ndarray
    part: str = "body"
    islands: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        pts = np.array(self.points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3:
            raise ValueError(f"points must have shape (N >= 3, 2), got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("points must be finite")
        if not self.part:
            raise ValueError("a loop needs a part name")
        pts.flags.writeable = False
        object.__setattr__(self, "points", pts)

    def __len__(self) -> int:
        return len(self.points)

    @property
    def length(self) -> float:
        """Perimeter in pixels."""
        return loop_length(self.points)

    @property
    def area(self) -> float:
        """Enclosed area in square pixels (positive)."""
        return abs(signed_area(self.points))


def signed_area(points: np.ndarray) -> float:
    """Shoelace sum of a closed (N, 2) polyline in its own coordinates.

    In picture coordinates (y down) it is negative for loops that look
    counter-clockwise on the picture.
    """
    p = np.asarray(points, dtype=np.float64)
    q = np.roll(p, -1, axis=0)
    return 0.5 * float(np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]))


def loop_length(points: np.ndarray) -> float:
    """Perimeter of a closed (N, 2) polyline."""
    p = np.asarray(points, dtype=np.float64)
    return float(np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1).sum())


def resample_loop(points: np.ndarray, count: int) -> np.ndarray:
    """``count`` points at uniform arc length along a closed (N, 2) polyline.

    The first output point is the first input point.
    """
    if count < 3:
        raise ValueError("a loop needs at least 3 points")
    p = np.asarray(points, dtype=np.float64)
    closed = np.vstack([p, p[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = cum[-1]
    if total <= 0:
        raise ValueError("the loop has zero length")
    targets = np.arange(count) * (total / count)
    x = np.interp(targets, cum, closed[:, 0])
    y = np.interp(targets, cum, closed[:, 1])
    return np.stack([x, y], axis=1)


def _smooth_closed(points: np.ndarray, sigma: float) -> np.ndarray:
    """Circular Gaussian smoothing of a closed polyline, ``sigma`` in samples."""
    from scipy.ndimage import gaussian_filter1d

    if sigma <= 0:
        return points.copy()
    return gaussian_filter1d(points, sigma, axis=0, mode="wrap")


def outer_region(mask: np.ndarray, *, part: str = "body") -> tuple[np.ndarray, tuple[int, ...]]:
    """The largest 8-connected component of ``mask`` with its holes filled, (H, W) bool,
    and the pixel areas of the other components (dropped). InputError if the mask is
    empty (``part`` names it)."""
    import cv2

    m = np.ascontiguousarray(np.asarray(mask, dtype=bool), dtype=np.uint8)
    if m.ndim != 2:
        raise ValueError(f"mask must be (H, W), got {np.shape(mask)}")
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise InputError("the cut-out is empty: no foreground pixel", element=part)
    filled = []
    for c in contours:
        canvas = np.zeros_like(m)
        cv2.drawContours(canvas, [c], -1, 1, thickness=cv2.FILLED)
        filled.append(canvas)
    areas = [int(f.sum()) for f in filled]
    best = int(np.argmax(areas))
    dropped = tuple(a for i, a in enumerate(areas) if i != best)
    return filled[best].astype(bool), dropped


def _boundary_chain(region: np.ndarray) -> np.ndarray:
    """Boundary-pixel centres of a single filled region, (M, 2) picture pixels."""
    import cv2

    contours, _ = cv2.findContours(
        region.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE
    )
    c = max(contours, key=len)
    return c.reshape(-1, 2).astype(np.float64) + 0.5


def _refine_to_edge(points: np.ndarray, field: np.ndarray) -> np.ndarray:
    """Move each point of a positively oriented loop along its outward normal to the
    0.5 crossing of ``field`` (bilinear; pixel centres at +0.5)."""
    from scipy.ndimage import map_coordinates

    tangent = np.roll(points, -1, axis=0) - np.roll(points, 1, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    normal = np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)  # outward if area > 0
    steps = np.linspace(-_SEARCH, _SEARCH, int(_SEARCH * 20) * 2 + 1)
    samples = points[:, None, :] + steps[None, :, None] * normal[:, None, :]
    coords = [samples[..., 1].ravel() - 0.5, samples[..., 0].ravel() - 0.5]
    values = map_coordinates(field, coords, order=1, mode="nearest").reshape(samples.shape[:2])
    above = values >= 0.5
    crossing = above[:, :-1] & ~above[:, 1:]  # inside -> outside going outward
    centre = len(steps) // 2
    out = points.copy()
    # Per point with a crossing: the one nearest the start (the first on a tie), then the
    # linear 0.5 crossing between its two samples (all points at once).
    rows = np.flatnonzero(crossing.any(axis=1))
    gap = np.abs(np.arange(len(steps) - 1) + 0.5 - centre)
    k = np.argmin(np.where(crossing[rows], gap, np.inf), axis=1)
    v0, v1 = values[rows, k], values[rows, k + 1]
    same = v0 == v1
    frac = np.where(same, 0.5, (v0 - 0.5) / np.where(same, 1, v0 - v1))
    shift = steps[k] + frac * (steps[k + 1] - steps[k])
    out[rows] = points[rows] + shift[:, None] * normal[rows]
    return out


def is_soft_matte(mask: np.ndarray) -> bool:
    """True if ``mask`` is a float matte with values strictly between 0 and 1 (antialiased)."""
    m = np.asarray(mask)
    if m.dtype == bool or not np.issubdtype(m.dtype, np.floating):
        return False
    return bool(np.any((m > 0.0) & (m < 1.0)))


def contour_loop(
    mask: np.ndarray, *, count: int = DEFAULT_COUNT, part: str = "body"
) -> ContourLoop:
    """The outer outline of a binary mask or a soft matte as a :class:`ContourLoop`.

    Parameters
    ----------
    mask
        (H, W) bool (or 0/non-0), True = foreground, in picture pixels; or a
        float soft matte in [0, 1] (foreground coverage), outlined along its
        0.5 iso-line (module notes).
    count
        Number of points of the loop (uniform arc length), >= 3.
    part
        The part name stored on the loop.

    Raises
    ------
    InputError
        The mask is empty or its foreground is too small to outline.
    """
    import cv2

    if count < 3:
        raise ValueError("count must be >= 3")
    soft = is_soft_matte(mask)
    matte = None
    if soft:
        matte = np.clip(np.asarray(mask, dtype=np.float32), 0.0, 1.0)
        if not np.all(np.isfinite(matte)):
            raise ValueError("the matte must be finite")
        mask = matte >= 0.5
    region, islands = outer_region(mask, part=part)
    if region.sum() < 4:
        raise InputError("the cut-out is too small to outline (under 4 pixels)", element=part)
    # Work on the region's bounding box with a margin: the edge search needs room.
    ys, xs = np.nonzero(region)
    pad = int(np.ceil(_SEARCH + 4 * _EDGE_SIGMA)) + 2
    x0, y0 = xs.min() - pad, ys.min() - pad
    crop = np.zeros((ys.max() - ys.min() + 1 + 2 * pad, xs.max() - xs.min() + 1 + 2 * pad), bool)
    crop[pad:-pad, pad:-pad] = region[ys.min() : ys.max() + 1, xs.min() : xs.max() + 1]
    if matte is not None:  # the matte itself, restricted to the kept region's neighbourhood
        near = cv2.dilate(crop.astype(np.uint8), np.ones((2 * pad + 1,) * 2, np.uint8)) > 0
        box = (slice(ys.min() - pad, ys.max() + 1 + pad), slice(x0, xs.max() + 1 + pad))
        field: np.ndarray = np.zeros(crop.shape, np.float32)
        _paste(field, matte, box)
        field[~near] = 0.0
    else:
        field = cv2.GaussianBlur(crop.astype(np.float32), (0, 0), _EDGE_SIGMA)

    chain = _boundary_chain(crop)
    if len(chain) < 3:
        # A one- or two-pixel-wide sliver: outline its pixel squares instead.
        chain = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]) + chain.min(axis=0)
        chain -= 0.5
    dense = resample_loop(chain, max(int(np.ceil(loop_length(chain))), 8))
    if signed_area(dense) < 0:
        dense = dense[::-1].copy()
    guide = _smooth_closed(dense, 1.5)
    refined = _refine_to_edge(guide, field)
    smooth = _smooth_closed(resample_loop(refined, len(refined)), 0.0 if soft else _SMOOTH_SIGMA)
    pts = resample_loop(smooth, count)
    pts = pts[::-1]  # positive shoelace in y-down coordinates -> counter-clockwise on screen
    top = int(np.lexsort((pts[:, 0], pts[:, 1]))[0])
    pts = np.roll(pts, -top, axis=0) + (x0, y0)
    return ContourLoop(pts, part, islands)


def _paste(dst: np.ndarray, src: np.ndarray, box: tuple[slice, slice]) -> None:
    """``dst[:] = src[box]`` where ``box`` (rows, columns) may run past ``src``'s borders
    (the part outside reads as 0)."""
    rows, cols = box
    r0, c0 = max(rows.start, 0), max(cols.start, 0)
    r1, c1 = min(rows.stop, src.shape[0]), min(cols.stop, src.shape[1])
    if r1 > r0 and c1 > c0:
        rr, cc = slice(r0 - rows.start, r1 - rows.start), slice(c0 - cols.start, c1 - cols.start)
        dst[rr, cc] = src[r0:r1, c0:c1]


def rasterize_loop(points: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W) bool mask of the pixels whose centres lie inside the closed polyline.

    ``size`` is (width, height); even-odd rule. Hand-written scanline fill,
    because OpenCV's ``fillPoly`` also sets the pixels its edges touch (it
    grows a shape by up to a pixel), which would bias IoU measurements.
    """
    w, h = size
    a = np.asarray(points, dtype=np.float64)
    b = np.roll(a, -1, axis=0)
    out = np.zeros((h, w), bool)
    xc = np.arange(w) + 0.5
    lo = max(int(np.floor(a[:, 1].min())), 0)
    hi = min(int(np.ceil(a[:, 1].max())) + 1, h)
    for row in range(lo, hi):
        yc = row + 0.5
        crosses = (a[:, 1] <= yc) != (b[:, 1] <= yc)
        if not crosses.any():
            continue
        ea, eb = a[crosses], b[crosses]
        xs = np.sort(ea[:, 0] + (yc - ea[:, 1]) * (eb[:, 0] - ea[:, 0]) / (eb[:, 1] - ea[:, 1]))
        out[row] = np.searchsorted(xs, xc) % 2 == 1
    return out


def distance_to_loop(queries: np.ndarray, loop_points: np.ndarray) -> np.ndarray:
    """Distance from each (Q, 2) query point to the closed polyline (N, 2), (Q,)."""
    q = np.asarray(queries, dtype=np.float64)
    a = np.asarray(loop_points, dtype=np.float64)
    b = np.roll(a, -1, axis=0)
    best = np.full(len(q), np.inf)
    d = b - a
    dd = np.maximum((d * d).sum(axis=1), 1e-24)
    for start in range(0, len(q), 256):  # chunks keep the (Q, N) temporaries small
        qq = q[start : start + 256, None, :]
        t = np.clip(((qq - a) * d).sum(axis=2) / dd, 0.0, 1.0)
        proj = a + t[..., None] * d
        best[start : start + 256] = np.sqrt(((qq - proj) ** 2).sum(axis=2)).min(axis=1)
    return best
