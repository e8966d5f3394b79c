"""Cutting the character out of its picture (paper section 3, GrabCut [16]).

Sources of the cut-out, in order of precedence (:func:`cut_out`):

1. a mask image (``method = "mask"``);
2. the picture's own alpha channel, when it is not fully opaque (``"alpha"``);
3. a rectangle ``(x, y, w, h)`` with optional foreground / background
   scribble masks: photos go through OpenCV's GrabCut (``"grabcut"``), line
   drawings through the drawing path (``"drawing"``);
4. nothing: a photo of a drawing on a sheet of paper is cut out by the paper
   path (:mod:`usdanim.image.paper`: the sheet, shadow-proof ink, the largest
   closed figure; with ``kind="auto"``); else the whole picture is treated as
   the rectangle (drawings) or a rectangle is guessed from how the picture
   differs from its border (photos); the result is reported as a guess
   (``"guess"``).

The drawing path exists because GrabCut fails on line art: a drawing's inside
is paper-coloured like its outside, so colour models cannot tell them apart
(plain GrabCut reaches 0.57-0.82 IoU on the AnimatedDrawings examples). It
finds the ink with an adaptive threshold, closes the gaps between strokes,
fills everything the strokes enclose, keeps the largest component and grows it
by the line's half-width.

GrabCut's hard labels put mixed (anti-aliased) edge pixels on the foreground
side; :func:`refine_edges` re-decides the pixels along the boundary by where
their colour lies between the nearby foreground and background colours.

All arrays are (H, W) in picture pixels; rectangles are (x, y, w, h) in pixels
with (x, y) the top-left corner.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from usdanim.errors import InputError
from usdanim.image.contour import is_soft_matte

__all__ = [
    "Cutout",
    "KINDS",
    "check_rect",
    "check_mask",
    "classify_kind",
    "drawing_mask",
    "grabcut",
    "refine_edges",
    "guess_rect",
    "cut_out",
    "grow_rect",
]

log = logging.getLogger(__name__)

KINDS = ("auto", "drawing", "photo")
_GRABCUT_ITERATIONS = 5
#: Pixels above which GrabCut runs at a working size (see :func:`grabcut`). Chosen on 12
#: generated 816x1224 photos with exact masks (random pose, girth, head size, background
#: colours and grain; load average ~8): at full size GrabCut reached IoU >= 0.98 on 6 of 12
#: (median 0.63: where figure and ground colours overlap it takes the ground), at 0.25 MP
#: on 9 of 12 (median 0.994); where both succeed, 0.25 MP loses 0.001-0.007 of IoU; the
#: median time fell from 31 s to 2.6 s. The test keeps two such cases within 0.01.
GRABCUT_WORK_PIXELS: float | None = 0.25e6
_INK_BLOCK = 0.05  # adaptive-threshold window, fraction of the longer side
_INK_OFFSET = 8  # grey levels darker than the local mean that count as ink
_CLOSE = 0.03  # gap closing between strokes, fraction of the longer side
_LINE_GROW = 0.008  # growth by the line's half-width, fraction of the longer side


@dataclass(frozen=True)
class Cutout:
    """A cut-out: ``mask`` (H, W) bool, True = character, and how it was made.

    ``matte`` is the soft (antialiased) matte it came from, (H, W) float32 in
    [0, 1] with ``mask == (matte >= 0.5)``, when the source had one (a mask
    image or a picture alpha with values between 0 and 1); else None. Contour
    loops are traced on it (sub-pixel, :func:`usdanim.image.contour.contour_loop`).
    """

    mask: np.ndarray
    method: str
    kind: str
    rect: tuple[int, int, int, int] | None = None
    matte: np.ndarray | None = None

    @property
    def outline_source(self) -> np.ndarray:
        """What to trace the contour on: the soft matte when there is one, else the mask."""
        return self.mask if self.matte is None else self.matte

    @property
    def guessed(self) -> bool:
        return self.method == "guess"


def check_rect(rect: tuple[int, int, int, int], size: tuple[int, int]) -> tuple[int, int, int, int]:
    """Clip ``rect`` to a ``size`` = (width, height) picture; InputError if it misses it."""
    x, y, w, h = rect
    width, height = size
    if w <= 0 or h <= 0:
        raise InputError(f"--rect {x},{y},{w},{h}: width and height must be positive")
    x0, y0, x1, y1 = max(x, 0), max(y, 0), min(x + w, width), min(y + h, height)
    if x1 - x0 < 2 or y1 - y0 < 2:
        raise InputError(
            f"--rect {x},{y},{w},{h} lies outside the {width}x{height} picture; "
            "give x,y,w,h inside it"
        )
    return x0, y0, x1 - x0, y1 - y0


def grow_rect(
    rect: tuple[int, int, int, int], fraction: float, size: tuple[int, int]
) -> tuple[int, int, int, int]:
    """Grow ``rect`` by ``fraction`` of its width and height (half on each side), clipped."""
    x, y, w, h = rect
    dx, dy = fraction * w / 2, fraction * h / 2
    x0, y0 = max(0, int(np.floor(x - dx))), max(0, int(np.floor(y - dy)))
    x1, y1 = min(size[0], int(np.ceil(x + w + dx))), min(size[1], int(np.ceil(y + h + dy)))
    return x0, y0, x1 - x0, y1 - y0


def check_mask(mask: np.ndarray, what: str = "mask", path=None) -> np.ndarray:
    """InputError if a cut-out mask is empty or covers the whole picture."""
    m = np.asarray(mask, dtype=bool)
    if not m.any():
        raise InputError(
            f"the {what} is empty (no pixel >= 50 %); 255 marks the character", path=path
        )
    if m.all():
        raise InputError(
            f"the {what} covers the whole picture; 255 marks the character, 0 the background",
            path=path,
        )
    return m


def _u8(rgb: np.ndarray) -> np.ndarray:
    return np.round(np.clip(rgb, 0, 1) * 255).astype(np.uint8)


def _ink(rgb: np.ndarray) -> np.ndarray:
    """Dark strokes on paper: (H, W) bool, from an adaptive (local mean) threshold."""
    import cv2

    grey = cv2.cvtColor(_u8(rgb), cv2.COLOR_RGB2GRAY)
    block = int(max(grey.shape) * _INK_BLOCK) | 1
    block = max(block, 3)
    return (
        cv2.adaptiveThreshold(
            grey, 255, cv2.ADAPTIVE_THRESH_MEAN_C, cv2.THRESH_BINARY_INV, block, _INK_OFFSET
        )
        > 0
    )


def classify_kind(rgb: np.ndarray) -> str:
    """``"drawing"`` when the picture looks like ink on paper, else ``"photo"``.

    Heuristic: away from the ink, a drawing is paper, nearly unsaturated
    (median HSV saturation < 0.12) and even in brightness (10-90 % spread
    < 0.085). Override it with ``kind=`` when it guesses wrong. Pictures over
    1.5 MP are judged at about 1 MP (statistics; the cost stays flat).
    """
    import cv2

    h, w = rgb.shape[:2]
    if h * w > 1_500_000:
        s = (1_000_000 / (h * w)) ** 0.5
        rgb = cv2.resize(np.asarray(rgb), (round(w * s), round(h * s)),
                         interpolation=cv2.INTER_AREA)  # fmt: skip
    ink = _ink(rgb)
    paper = ~(cv2.dilate(ink.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0)
    if paper.sum() < 0.2 * paper.size:
        return "photo"
    hsv = cv2.cvtColor(_u8(rgb), cv2.COLOR_RGB2HSV)
    sat = np.median(hsv[..., 1][paper]) / 255.0
    val = hsv[..., 2][paper] / 255.0
    spread = float(np.quantile(val, 0.9) - np.quantile(val, 0.1))
    kind = "drawing" if sat < 0.12 and spread < 0.085 else "photo"
    log.info("picture kind: %s (paper saturation %.3f, brightness spread %.3f)", kind, sat, spread)
    return kind


def _disc(diameter: int):
    import cv2

    d = max(int(diameter), 1) | 1
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (d, d))


def _largest_component(mask: np.ndarray) -> np.ndarray:
    import cv2

    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n < 2:
        return np.zeros_like(mask, dtype=bool)
    return labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


def drawing_mask(
    rgb: np.ndarray,
    rect: tuple[int, int, int, int] | None = None,
    *,
    fg: np.ndarray | None = None,
    bg: np.ndarray | None = None,
) -> np.ndarray:
    """The region a line drawing's strokes enclose, (H, W) bool (see module notes).

    Strokes outside ``rect`` are ignored; ``fg`` / ``bg`` scribbles are added
    to / removed from the result.
    """
    import cv2
    from scipy.ndimage import binary_fill_holes

    h, w = rgb.shape[:2]
    size = max(h, w)
    ink = _ink(rgb)
    inside = None
    if rect is not None:
        x, y, rw, rh = rect
        inside = np.zeros_like(ink)
        inside[y : y + rh, x : x + rw] = True
        ink &= inside
    # drop specks (paper grain, dust)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(ink.astype(np.uint8), connectivity=8)
    keep = np.zeros(n, bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= max(8, size * size * 2e-5)
    ink = keep[labels]
    if fg is not None:
        ink |= fg
    k = max(3, int(size * _CLOSE))
    padded = np.pad(ink, k).astype(np.uint8)  # room for the closing at the borders
    closed = cv2.morphologyEx(padded, cv2.MORPH_CLOSE, _disc(k)) > 0
    filled = binary_fill_holes(closed)[k:-k, k:-k]
    region = _largest_component(filled)
    grow = int(round(size * _LINE_GROW))
    if grow > 0 and region.any():
        region = cv2.dilate(region.astype(np.uint8), _disc(2 * grow + 1)) > 0
    if bg is not None:
        region &= ~bg
    if inside is not None:
        region &= inside
    return region


def refine_edges(
    rgb: np.ndarray, mask: np.ndarray, *, radius: int = 3, width: int = 1
) -> np.ndarray:
    """Re-decide the pixels along the mask's boundary by colour.

    For each pixel within ``width`` pixels of the boundary, F and B are the
    mean colours of the confident foreground and background pixels (``width``
    pixels away from the boundary) within ``radius``; the pixel is foreground
    when its colour's projection on the segment B -> F is past the middle (an
    alpha of at least 0.5).
    """
    import cv2

    img = np.asarray(rgb, dtype=np.float32)
    m = mask.astype(np.uint8)
    k = np.ones((2 * width + 1, 2 * width + 1), np.uint8)
    fg_core = cv2.erode(m, k) > 0
    bg_core = cv2.erode(1 - m, k) > 0
    band = (cv2.dilate(m, k) > 0) & ~fg_core
    win = (2 * radius + 1, 2 * radius + 1)

    def local_mean(core: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        weight = cv2.boxFilter(core.astype(np.float32), -1, win, normalize=False)
        total = cv2.boxFilter(img * core[..., None], -1, win, normalize=False)
        return total / np.maximum(weight, 1e-6)[..., None], weight

    f, wf = local_mean(fg_core)
    b, wb = local_mean(bg_core)
    d = f - b
    dd = (d * d).sum(axis=2)
    alpha = ((img - b) * d).sum(axis=2) / np.maximum(dd, 1e-12)
    decide = band & (wf > 0) & (wb > 0) & (dd > 0.01)
    out = mask.copy()
    out[decide] = alpha[decide] >= 0.5
    return out


def grabcut(
    rgb: np.ndarray,
    rect: tuple[int, int, int, int],
    *,
    fg: np.ndarray | None = None,
    bg: np.ndarray | None = None,
    iterations: int = _GRABCUT_ITERATIONS,
    work_pixels: float | None = GRABCUT_WORK_PIXELS,
) -> np.ndarray:
    """OpenCV GrabCut from a rectangle (and optional scribbles), edges refined.

    Outside ``rect`` is background, inside probably foreground; ``fg`` / ``bg``
    (H, W) bool scribbles are certain. When the rectangle touches the
    picture's borders, the picture is padded by replicating its border, so
    GrabCut always has background to learn from. Seeded (cv2.setRNGSeed) for
    deterministic output.

    A picture of more than ``work_pixels`` pixels (None: never) is cut at that
    working size (OpenCV's graph cut costs seconds per megapixel and iteration)
    and the result is brought back to full size, where the band the scale-down
    left uncertain (one working pixel either side of the edge) is re-decided by
    colour (:func:`refine_edges`).
    """
    import cv2

    h, w = rgb.shape[:2]
    scale = 1.0 if work_pixels is None else min(1.0, float(np.sqrt(work_pixels / (h * w))))
    if scale < 1.0:
        return _grabcut_scaled(rgb, rect, fg, bg, iterations, scale)
    x, y, rw, rh = rect
    touches = x <= 0 or y <= 0 or x + rw >= w or y + rh >= h
    pad = max(4, int(0.02 * max(h, w))) if touches else 0
    img = cv2.copyMakeBorder(
        cv2.cvtColor(_u8(rgb), cv2.COLOR_RGB2BGR), pad, pad, pad, pad, cv2.BORDER_REPLICATE
    )
    labels = np.full(img.shape[:2], cv2.GC_BGD, np.uint8)
    labels[pad + y : pad + y + rh, pad + x : pad + x + rw] = cv2.GC_PR_FGD
    if bg is not None:
        labels[pad : pad + h, pad : pad + w][bg] = cv2.GC_BGD
    if fg is not None:
        labels[pad : pad + h, pad : pad + w][fg] = cv2.GC_FGD
    if not (labels == cv2.GC_BGD).any() or not np.isin(labels, (cv2.GC_FGD, cv2.GC_PR_FGD)).any():
        raise InputError("GrabCut needs both background and foreground pixels; check --rect")
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    cv2.setRNGSeed(0)
    try:
        # The stubs want a rect; with GC_INIT_WITH_MASK OpenCV takes None (no rect is used).
        cv2.grabCut(  # type: ignore[call-overload]
            img, labels, None, bgd, fgd, iterations, cv2.GC_INIT_WITH_MASK
        )
    except cv2.error as exc:
        raise InputError(f"GrabCut failed ({str(exc).strip().splitlines()[-1]})") from None
    cut = np.isin(labels, (cv2.GC_FGD, cv2.GC_PR_FGD))[pad : pad + h, pad : pad + w]
    refined = refine_edges(rgb, cut)
    if fg is not None:
        refined |= fg
    if bg is not None:
        refined &= ~bg
    return refined


def _grabcut_scaled(rgb, rect, fg, bg, iterations, scale) -> np.ndarray:
    """:func:`grabcut` at ``scale`` (< 1) of the picture, then back to full size."""
    import cv2

    h, w = rgb.shape[:2]
    sw, sh = max(1, round(w * scale)), max(1, round(h * scale))
    sx, sy = sw / w, sh / h
    small = cv2.resize(np.asarray(rgb, dtype=np.float32), (sw, sh), interpolation=cv2.INTER_AREA)
    x, y, rw, rh = rect
    x0, y0 = int(np.floor(x * sx)), int(np.floor(y * sy))
    x1, y1 = min(sw, int(np.ceil((x + rw) * sx))), min(sh, int(np.ceil((y + rh) * sy)))
    small_rect = (x0, y0, max(1, x1 - x0), max(1, y1 - y0))

    def shrink(marks):  # a scribble pixel of the picture marks its working pixel
        if marks is None:
            return None
        return cv2.resize(marks.astype(np.uint8), (sw, sh), interpolation=cv2.INTER_AREA) > 0

    cut = grabcut(small, small_rect, fg=shrink(fg), bg=shrink(bg), iterations=iterations,
                  work_pixels=None)  # fmt: skip
    up = cv2.resize(cut.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR) >= 0.5
    up[:y, :] = False  # outside the rectangle is background, as at full size
    up[y + rh :, :] = False
    up[:, :x] = False
    up[:, x + rw :] = False
    reach = int(np.ceil(1.0 / scale))
    refined = refine_edges(rgb, up, radius=2 * reach + 1, width=reach)
    if fg is not None:
        refined |= fg
    if bg is not None:
        refined &= ~bg
    return refined


def guess_rect(rgb: np.ndarray) -> tuple[int, int, int, int]:
    """A rectangle around what differs most from the picture's border colours.

    The border ring (3 % wide) is taken as background; pixels farther from
    all of its colours (k-means, 8 clusters) than 95 % of the ring's own
    pixels are candidates; the bounding box of their largest component,
    grown by 10 %, is the guess. InputError if nothing stands out.
    """
    import cv2

    h, w = rgb.shape[:2]
    img = cv2.GaussianBlur(np.asarray(rgb, np.float32), (0, 0), 1.5)
    m = max(2, int(0.03 * min(h, w)))
    ring = np.ones((h, w), bool)
    ring[m:-m, m:-m] = False
    samples = img[ring].reshape(-1, 3)
    k = min(8, len(samples))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 1e-3)
    cv2.setRNGSeed(0)
    _, _, centres = cv2.kmeans(samples, k, None, criteria, 2, cv2.KMEANS_PP_CENTERS)
    dist = np.min(np.linalg.norm(img[..., None, :] - centres[None, None], axis=-1), axis=-1)
    threshold = max(float(np.quantile(dist[ring], 0.95)) * 1.5, 0.05)
    region = _largest_component(cv2.morphologyEx(
        (dist > threshold).astype(np.uint8), cv2.MORPH_OPEN, _disc(3)) > 0)  # fmt: skip
    if region.sum() < 0.002 * h * w:
        raise InputError(
            "no foreground stands out from the picture's background; give --mask or --rect"
        )
    ys, xs = np.nonzero(region)
    rect = (
        int(xs.min()),
        int(ys.min()),
        int(xs.max() - xs.min() + 1),
        int(ys.max() - ys.min() + 1),
    )
    return grow_rect(rect, 0.10, (w, h))


def _check_separated(mask: np.ndarray, rect: tuple[int, int, int, int] | None) -> np.ndarray:
    if not mask.any():
        raise InputError(
            "no foreground could be separated from the background; give --mask, or a "
            "tighter --rect (and --fg/--bg scribbles)"
        )
    if rect is not None:
        x, y, w, h = rect
        if mask.all() or (mask.sum() >= 0.995 * w * h and mask[y : y + h, x : x + w].all()):
            raise InputError(
                "the cut-out fills the whole rectangle: no background could be separated; "
                "give --mask or --fg/--bg scribbles"
            )
    elif mask.all():
        raise InputError("the cut-out covers the whole picture; give --mask or --rect")
    return mask


def cut_out(
    rgb: np.ndarray,
    *,
    mask: np.ndarray | None = None,
    alpha: np.ndarray | None = None,
    rect: tuple[int, int, int, int] | None = None,
    fg: np.ndarray | None = None,
    bg: np.ndarray | None = None,
    kind: str = "auto",
) -> Cutout:
    """Cut the character out of ``rgb`` ((H, W, 3) float sRGB) from the best source given.

    See the module notes for the order of the sources. ``rect`` must already
    be checked (:func:`check_rect`); masks must be the picture's size.
    """
    if kind not in KINDS:
        raise InputError(f"--kind {kind!r}: use one of {', '.join(KINDS)}")
    resolved = classify_kind(rgb) if kind == "auto" else kind
    if mask is not None:
        if is_soft_matte(mask):
            matte = np.clip(np.asarray(mask, dtype=np.float32), 0.0, 1.0)
            return Cutout(check_mask(matte >= 0.5), "mask", resolved, matte=matte)
        return Cutout(check_mask(mask), "mask", resolved)
    if alpha is not None and rect is None and float(alpha.min()) < 0.5 <= float(alpha.max()):
        matte = np.clip(np.asarray(alpha, dtype=np.float32), 0.0, 1.0)
        return Cutout(check_mask(alpha >= 0.5, "picture's alpha"), "alpha", resolved,
                      matte=matte if is_soft_matte(matte) else None)  # fmt: skip
    if rect is None and kind == "auto":
        from usdanim.image.paper import paper_cutout

        paper = paper_cutout(rgb, whole_sheet=resolved == "photo")
        if paper is not None:
            log.warning(
                "no --mask or --rect given: the drawing was cut out of its sheet of paper "
                "(an automatic guess); check the overlay"
            )
            return Cutout(_check_separated(paper.mask, None), "guess", "drawing")
    if rect is None:
        if resolved == "drawing":
            guess = Cutout(_check_separated(drawing_mask(rgb, None, fg=fg, bg=bg), None),
                           "guess", resolved)  # fmt: skip
        else:
            rect = guess_rect(rgb)
            region = _check_separated(grabcut(rgb, rect, fg=fg, bg=bg), rect)
            guess = Cutout(region, "guess", resolved, rect)
        log.warning(
            "no --mask or --rect given: the cut-out is an automatic guess; check the overlay"
        )
        return guess
    if resolved == "drawing":
        region = drawing_mask(rgb, rect, fg=fg, bg=bg)
        return Cutout(_check_separated(region, rect), "drawing", resolved, rect)
    region = grabcut(rgb, rect, fg=fg, bg=bg)
    return Cutout(_check_separated(region, rect), "grabcut", resolved, rect)
