"""Cutting out a drawing from a photo of its sheet of paper, with no hint.

:func:`paper_cutout` is tried by :func:`usdanim.image.cutout.cut_out` when
neither a mask, an alpha channel nor a rectangle is given. At a working
resolution of about :data:`WORK_PIXELS` pixels:

1. **The sheet**: the largest bright, unsaturated region (HSV saturation <
   0.2, value > 0.3), its holes (the drawing) filled, its convex hull. It must
   be a fair part of the picture (10-90 %) and nearly convex; a picture that is
   all paper is its own sheet only when the caller allows it.
2. **The strokes**, robust to shadows: the paper's local brightness is the
   grey picture closed (dark strokes removed) by a disc wider than a stroke
   and blurred; ink is what is :data:`INK_RATIO` times darker than it. A
   shadow multiplies both, so the ratio does not see it. Strokes near the
   sheet's edge (its own outline, shadows cast on it) are dropped.
3. **The figure**: strokes closed (gaps of up to 1.5 %, 3 %, 5 % of the
   working size, the first that encloses a figure), holes filled, the
   closing's bridges over concave corners removed again (erode by half the
   closing, add back the strokes, fill); of the filled figures not touching
   the sheet's edge the largest.
4. **The edge at full resolution**: the figure scaled up; in a band along its
   edge each pixel is decided again by the ink test on the full-resolution
   grey, so the outline follows the stroke's outer edge. Only the figure's
   bounding box is worked on at full size, so the cost grows slowly with the
   pixel count.

Returns None when there is no sheet, no ink or no closed figure (the caller
falls back to the other paths).
"""

from __future__ import annotations

import logging

import numpy as np

__all__ = ["WORK_PIXELS", "INK_RATIO", "PaperCut", "find_sheet", "paper_cutout"]

log = logging.getLogger(__name__)

#: Pixels of the working resolution (about 1 megapixel).
WORK_PIXELS = 1_000_000
#: Ink is darker than the paper around it by this factor (or more).
INK_RATIO = 0.75


class PaperCut:
    """A paper cut-out: ``mask`` (H, W) bool at the input's size, and the ``sheet``
    it was found on, (h, w) bool at the working resolution (``scale`` working pixels
    per input pixel)."""

    def __init__(self, mask: np.ndarray, sheet: np.ndarray, scale: float) -> None:
        self.mask = mask
        self.sheet = sheet
        self.scale = scale


def _u8(rgb: np.ndarray) -> np.ndarray:
    return np.round(np.clip(rgb, 0, 1) * 255).astype(np.uint8)


def _disc(r: int):
    import cv2

    d = 2 * max(int(r), 1) + 1
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (d, d))


def _fill_holes(mask: np.ndarray) -> np.ndarray:
    """Holes filled: everything not reachable from the border through the background."""
    import cv2

    m = np.pad(mask.astype(np.uint8), 1)
    flood = m.copy()
    cv2.floodFill(flood, np.zeros((m.shape[0] + 2, m.shape[1] + 2), np.uint8), (0, 0), 1)
    return ((m > 0) | (flood == 0))[1:-1, 1:-1]


def find_sheet(rgb8: np.ndarray, *, whole: bool = False) -> np.ndarray | None:
    """The sheet of paper in a (h, w, 3) uint8 sRGB picture, (h, w) bool, or None."""
    import cv2

    hsv = cv2.cvtColor(rgb8, cv2.COLOR_RGB2HSV)
    light = (hsv[..., 1] < 0.2 * 255) & (hsv[..., 2] > 0.3 * 255)
    size = max(rgb8.shape[:2])
    paper = cv2.morphologyEx(light.astype(np.uint8), cv2.MORPH_OPEN, _disc(size // 300))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(paper, connectivity=4)
    if n < 2:
        return None
    big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    region = _fill_holes(labels == big)
    frac = float(region.mean())
    if frac > 0.9:
        return np.ones(region.shape, bool) if whole else None
    if frac < 0.1:
        return None
    contours, _ = cv2.findContours(region.astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_SIMPLE)  # fmt: skip
    hull = cv2.convexHull(max(contours, key=cv2.contourArea))
    sheet = np.zeros(region.shape, np.uint8)
    cv2.fillPoly(sheet, [hull], 1)
    if region.sum() < 0.9 * sheet.sum():  # not a sheet: far from convex
        return None
    return sheet > 0


def _paper_light(grey: np.ndarray, stroke: int) -> np.ndarray:
    """The paper's local brightness under the strokes: grey closed by a disc wider than
    a stroke, then blurred (float32)."""
    import cv2

    closed = cv2.morphologyEx(grey, cv2.MORPH_CLOSE, _disc(stroke))
    return cv2.GaussianBlur(closed.astype(np.float32), (0, 0), stroke)


def paper_cutout(rgb: np.ndarray, *, whole_sheet: bool = False) -> PaperCut | None:
    """The drawn figure on a sheet of paper in a photo (module notes), or None.

    ``rgb`` is (H, W, 3) float sRGB in [0, 1] (or uint8); with ``whole_sheet``
    a picture that is all paper is taken as the sheet.
    """
    import cv2

    h, w = rgb.shape[:2]
    s = min(1.0, (WORK_PIXELS / (h * w)) ** 0.5)
    small = rgb if s >= 1.0 else cv2.resize(rgb, (round(w * s), round(h * s)),
                                            interpolation=cv2.INTER_AREA)  # fmt: skip
    small = small if small.dtype == np.uint8 else _u8(small)
    sh, sw = small.shape[:2]
    size = max(sh, sw)
    sheet = find_sheet(small, whole=whole_sheet)
    if sheet is None:
        return None
    grey = cv2.cvtColor(small, cv2.COLOR_RGB2GRAY)
    stroke = max(3, size // 60)
    light = _paper_light(grey, stroke)
    ink = grey.astype(np.float32) < INK_RATIO * light
    margin = max(3, size // 100)
    inner = cv2.erode(sheet.astype(np.uint8), _disc(margin)) > 0
    if whole_sheet and sheet.all():
        inner = np.zeros_like(sheet)
        inner[margin:-margin, margin:-margin] = True
    ink &= inner
    n, labels, stats, _ = cv2.connectedComponentsWithStats(ink.astype(np.uint8), connectivity=8)
    keep = np.zeros(n, bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= max(8, size * size * 2e-5)
    ink = keep[labels]
    if ink.sum() < 1e-4 * ink.size or ink.mean() > 0.3 * max(inner.mean(), 1e-9):
        return None
    figure = None
    for frac in (0.015, 0.03, 0.05):
        k = max(2, int(round(frac * size)))
        closed = cv2.morphologyEx(np.pad(ink, k).astype(np.uint8), cv2.MORPH_CLOSE, _disc(k))
        filled = _fill_holes(closed > 0)[k:-k, k:-k]
        core = cv2.erode(filled.astype(np.uint8), _disc(max(1, k // 2))) > 0
        near = cv2.dilate(core.astype(np.uint8), _disc(k)) > 0
        region = _fill_holes(core | (ink & near))
        region = cv2.morphologyEx(region.astype(np.uint8), cv2.MORPH_OPEN, _disc(1)) > 0
        n, labels, stats, _ = cv2.connectedComponentsWithStats(
            region.astype(np.uint8), connectivity=8
        )
        edge = ~inner
        best, best_area = 0, 0
        for c in range(1, n):
            area = int(stats[c, cv2.CC_STAT_AREA])
            if area <= best_area:
                continue
            x, y, cw, ch = (int(v) for v in stats[c, :4])
            part = labels[y : y + ch, x : x + cw] == c
            if (part & edge[y : y + ch, x : x + cw]).any():
                continue  # touches the sheet's edge: a shadow or the sheet's outline
            inked = int((part & ink[y : y + ch, x : x + cw]).sum())
            if area < 2.5 * inked:  # strokes that enclose nothing
                continue
            best, best_area = c, area
        if best and best_area > 0.002 * sh * sw:
            figure = labels == best
            break
    if figure is None:
        return None
    mask = _refine_full(rgb, figure, light, s, stroke)
    log.info("paper path: sheet %.0f %% of the picture, figure %.1f %%",
             100 * sheet.mean(), 100 * mask.mean())  # fmt: skip
    return PaperCut(mask, sheet, s)


def _refine_full(rgb, figure, light, s: float, stroke: int) -> np.ndarray:
    """The working-resolution figure at the input's size, its edge decided again by the
    ink test on the full-resolution grey within its bounding box."""
    import cv2

    h, w = rgb.shape[:2]
    ys, xs = np.nonzero(figure)
    pad = 2 * stroke + 4
    y0, y1 = max(0, int(ys.min() / s) - pad), min(h, int((ys.max() + 1) / s) + pad)
    x0, x1 = max(0, int(xs.min() / s) - pad), min(w, int((xs.max() + 1) / s) + pad)
    bw, bh = x1 - x0, y1 - y0

    def up(a: np.ndarray, interpolation) -> np.ndarray:
        """A working-resolution array resampled onto the full-resolution box."""
        if s >= 1.0:
            return a[y0:y1, x0:x1]
        mx = ((np.arange(bw, dtype=np.float32) + x0 + 0.5) * s - 0.5)[None, :].repeat(bh, 0)
        my = ((np.arange(bh, dtype=np.float32) + y0 + 0.5) * s - 0.5)[:, None].repeat(bw, 1)
        return cv2.remap(a, mx, my, interpolation, borderMode=cv2.BORDER_REPLICATE)

    inside = up(figure.astype(np.float32), cv2.INTER_LINEAR) >= 0.5
    out = np.zeros((h, w), bool)
    if s >= 1.0:
        out[y0:y1, x0:x1] = inside
        return out
    crop = np.ascontiguousarray(rgb[y0:y1, x0:x1])
    grey = cv2.cvtColor(crop, cv2.COLOR_RGB2GRAY).astype(np.float32)
    if crop.dtype != np.uint8:
        grey *= 255.0  # the working grey levels (0-255)
    ink = grey < INK_RATIO * up(light, cv2.INTER_LINEAR)
    r = max(1, int(round(1.5 / s)))
    core = cv2.erode(inside.astype(np.uint8), _disc(r)) > 0
    band = (cv2.dilate(inside.astype(np.uint8), _disc(r)) > 0) & ~core
    sub = _fill_holes(core | (band & ink))
    out[y0:y1, x0:x1] = sub
    return out
