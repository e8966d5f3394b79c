"""The background plate: the picture with the character's region inpainted.

The cut-out is dilated a little (its anti-aliased edge and any drawn outline
belong to the character, not the background), then grown over the dark rim
still around it (ink outside the mask, up to twice the dilation further) and
filled. Pixels outside the
dilated region are left exactly as they were. Methods:

- ``"patch"`` (the default): structure plus grain, as exemplar-based
  completion keeps a picture's texture (Bertalmio et al. 2003's split of an
  image into a smooth part and its texture). The picture is split into a
  low-pass part (a Gaussian of :data:`GRAIN_SIGMA` px, normalised over the
  known pixels) and the grain (the rest). The low-pass part is filled by
  Telea's fast marching at the working resolution (smooth, so nothing is
  lost by upsampling it); the grain is filled at full resolution by
  exemplars: overlapping :data:`PATCH` px tiles of the known grain, each
  taken among the nearest fully known tiles (seeded, so deterministic),
  blended with sine windows whose squares sum to one so that the blend keeps
  the grain's energy. Hand-written because OpenCV's exemplar method (xphoto
  shift-map) costs about 100 s at 0.5 MP here; this one costs about as much
  as Telea.
- ``"telea"``: Telea's fast marching method (references [6, 17] of the
  paper), a smooth fill; ``"ns"``: Navier-Stokes; ``"fsr"``: the contrib
  xphoto frequency-selective reconstruction; ``"shiftmap"``: xphoto's
  shift-map (exemplar, slow).

Large holes are filled at a reduced resolution (longer side 1024 px) and the
result upsampled into the hole: fast marching costs grow with the hole's
area, and the fill is smooth anyway.
"""

from __future__ import annotations

import logging

import numpy as np

__all__ = ["METHODS", "GRAIN_SIGMA", "PATCH", "default_dilation", "inpaint_background"]

log = logging.getLogger(__name__)

METHODS = ("patch", "telea", "ns", "fsr", "shiftmap")
_MAX_SIDE = 1024
#: Gaussian (px) splitting the picture into its smooth part and its grain.
GRAIN_SIGMA = 3.0
#: Side (px) of the grain exemplar tiles (they overlap by half).
PATCH = 16
# Fully known tiles a target tile chooses among (the nearest ones).
_CHOICES = 6


def default_dilation(size: tuple[int, int]) -> int:
    """Dilation radius in pixels for a (width, height) picture: 0.6 % of the longer side, >= 3."""
    return max(3, int(round(0.006 * max(size))))


def _fill(img: np.ndarray, hole: np.ndarray, method: str, radius: float) -> np.ndarray:
    """Inpaint ``hole`` of a float picture; OpenCV works on its 8-bit version (its float
    path for Telea returned values far outside [0, 1] in testing), which only costs
    the fill half a grey level of precision: pixels outside the hole are not touched."""
    import cv2

    src = np.round(np.clip(img, 0, 1) * 255).astype(np.uint8)
    if method in ("fsr", "shiftmap"):
        if not hasattr(cv2, "xphoto"):
            raise ValueError(f"the {method!r} method needs opencv-contrib (cv2.xphoto)")
        dst = np.zeros_like(src)
        flag = cv2.xphoto.INPAINT_FSR_FAST if method == "fsr" else cv2.xphoto.INPAINT_SHIFTMAP
        if method == "shiftmap":  # xphoto's shift-map works in CIE Lab
            lab = cv2.cvtColor(src, cv2.COLOR_RGB2Lab)
            cv2.xphoto.inpaint(lab, (~hole).astype(np.uint8), dst, flag)
            dst = cv2.cvtColor(dst, cv2.COLOR_Lab2RGB)
        else:
            cv2.xphoto.inpaint(src, (~hole).astype(np.uint8), dst, flag)
    else:
        flag = cv2.INPAINT_TELEA if method == "telea" else cv2.INPAINT_NS
        dst = cv2.inpaint(src, hole.astype(np.uint8), radius, flag)
    return dst.astype(np.float32) / 255.0


def inpaint_background(
    rgb: np.ndarray,
    mask: np.ndarray,
    *,
    dilate: int | None = None,
    method: str = "patch",
    radius: float = 5.0,
) -> np.ndarray:
    """Fill the character's region of a picture from its surroundings.

    Parameters
    ----------
    rgb
        (H, W, 3) float sRGB picture in [0, 1].
    mask
        (H, W) bool cut-out, True = character.
    dilate
        Pixels by which the region grows before it is filled (default
        :func:`default_dilation`).
    method
        One of :data:`METHODS` (see the module notes).
    radius
        Neighbourhood radius of the OpenCV inpainting, pixels.

    Returns
    -------
    (H, W, 3) float32 plate; equal to ``rgb`` outside the dilated region.
    """
    import cv2

    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    img = np.asarray(rgb, dtype=np.float32)
    h, w = img.shape[:2]
    grow = default_dilation((w, h)) if dilate is None else int(dilate)
    hole = np.asarray(mask, dtype=bool)
    if grow > 0:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow + 1, 2 * grow + 1))
        hole = cv2.dilate(hole.astype(np.uint8), kernel) > 0
    if grow > 0 and hole.any() and not hole.all():
        hole = _grow_over_ink(img, hole, 2 * grow)
    if not hole.any():
        return img.copy()
    if hole.all():
        raise ValueError("nothing of the background is left to inpaint from")
    if method == "patch":
        smooth, grain = _split(img, ~hole)
        filled = _at_working_size(smooth, hole, "telea", radius) + _grain_fill(grain, hole)
    else:
        filled = _at_working_size(img, hole, method, radius)
    out = img.copy()
    out[hole] = filled[hole]
    return np.clip(out, 0.0, 1.0)


def _grow_over_ink(img: np.ndarray, hole: np.ndarray, reach: int) -> np.ndarray:
    """``hole`` grown over the dark rim around it (an outline's ink and its antialiasing).

    Within ``reach`` px of the hole, a pixel joins it when it is connected to
    the hole through such pixels and darker than the background around it:
    its luminance below the median of a ring of known pixels ``reach`` to
    ``3 * reach`` px out, by more than three of that ring's robust deviations
    (1.4826 x the median absolute deviation), so grain and gentle shading stay.
    """
    import cv2

    def disc(r: int) -> np.ndarray:
        return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))

    luma = img @ np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)
    h8 = hole.astype(np.uint8)
    near = (cv2.dilate(h8, disc(reach)) > 0) & ~hole
    ring = (cv2.dilate(h8, disc(3 * reach)) > 0) & ~(cv2.dilate(h8, disc(reach)) > 0)
    if ring.sum() < 16 or not near.any():
        return hole
    centre = float(np.median(luma[ring]))
    spread = 1.4826 * float(np.median(np.abs(luma[ring] - centre))) + 1e-3
    dark = near & (luma < centre - 3.0 * spread)
    count, labels = cv2.connectedComponents((dark | hole).astype(np.uint8), connectivity=8)
    keep = np.zeros(count, dtype=bool)
    keep[np.unique(labels[hole])] = True
    keep[0] = False
    return hole | (dark & keep[labels])


def _at_working_size(img: np.ndarray, hole: np.ndarray, method: str, radius: float) -> np.ndarray:
    """:func:`_fill` at a longer side of at most 1024 px, upsampled back."""
    import cv2

    h, w = img.shape[:2]
    scale = min(1.0, _MAX_SIDE / max(h, w))
    if scale >= 1.0:
        return _fill(img, hole, method, radius)
    sw, sh = max(1, round(w * scale)), max(1, round(h * scale))
    small = cv2.resize(img, (sw, sh), interpolation=cv2.INTER_AREA)
    small_hole8 = cv2.resize(hole.astype(np.uint8), (sw, sh), interpolation=cv2.INTER_NEAREST)
    small_hole = cv2.dilate(small_hole8, np.ones((3, 3), np.uint8)) > 0
    log.info("inpainted at %dx%d and upsampled", sw, sh)
    return cv2.resize(_fill(small, small_hole, method, radius * scale), (w, h),
                      interpolation=cv2.INTER_LINEAR)  # fmt: skip


def _split(img: np.ndarray, known: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(smooth, grain) of ``img`` over the ``known`` pixels (both 0 elsewhere).

    ``smooth`` is a Gaussian of :data:`GRAIN_SIGMA` px normalised over the known
    pixels (the hole does not bleed into it); ``grain = img - smooth``.
    """
    import cv2

    k = known.astype(np.float32)
    blur = lambda a: cv2.GaussianBlur(a, (0, 0), GRAIN_SIGMA)  # noqa: E731
    weight = np.maximum(blur(k), 1e-6)
    smooth = blur(img * k[..., None]) / weight[..., None]
    smooth = np.where(known[..., None], smooth, 0.0).astype(np.float32)
    grain = np.where(known[..., None], img - smooth, 0.0).astype(np.float32)
    return smooth, grain


def _grain_fill(grain: np.ndarray, hole: np.ndarray) -> np.ndarray:
    """The grain inside ``hole`` from exemplar tiles of the known grain (see the module notes)."""
    import cv2
    from scipy.spatial import cKDTree

    h, w = hole.shape
    p, step = PATCH, PATCH // 2
    out = np.zeros_like(grain)
    if h < p or w < p:
        return out
    # Tiles (top-left corners on a half-tile grid) with no hole pixel are exemplars.
    holes = cv2.integral(hole.astype(np.uint8))
    ys, xs = np.mgrid[0 : h - p + 1 : step, 0 : w - p + 1 : step]
    ys, xs = ys.ravel(), xs.ravel()
    inside = holes[ys + p, xs + p] - holes[ys, xs + p] - holes[ys + p, xs] + holes[ys, xs]
    sources = np.flatnonzero(inside == 0)
    if not len(sources):
        return out
    tree = cKDTree(np.stack([ys[sources], xs[sources]], axis=1))
    rng = np.random.default_rng(0)
    win = np.sin(np.pi * (np.arange(p) + 0.5) / p).astype(np.float32)
    window = (win[:, None] * win[None, :])[..., None]  # squares sum to 1 at half overlap
    # Target tiles: every half-tile grid position (from p/2 before the image) touching the hole.
    ty, tx = np.mgrid[-step:h:step, -step:w:step]
    ty, tx = ty.ravel(), tx.ravel()
    y0, x0 = np.clip(ty, 0, h), np.clip(tx, 0, w)
    y1, x1 = np.clip(ty + p, 0, h), np.clip(tx + p, 0, w)
    touched = (holes[y1, x1] - holes[y0, x1] - holes[y1, x0] + holes[y0, x0]) > 0
    k = min(_CHOICES, len(sources))
    targets = np.flatnonzero(touched)
    _, near = tree.query(np.stack([ty[targets], tx[targets]], axis=1), k=k)
    near = np.asarray(near).reshape(len(targets), k)
    pick = near[np.arange(len(targets)), rng.integers(0, k, len(targets))]
    for t, s_ in zip(targets, sources[pick], strict=True):
        sy, sx = ys[s_], xs[s_]
        a, b = ty[t], tx[t]
        ya, yb, xa, xb = max(a, 0), min(a + p, h), max(b, 0), min(b + p, w)
        tile = grain[sy + ya - a : sy + yb - a, sx + xa - b : sx + xb - b]
        out[ya:yb, xa:xb] += tile * window[ya - a : yb - a, xa - b : xb - b]
    return out
