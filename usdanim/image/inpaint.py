"""The background plate: the picture with the character's region inpainted.

The cut-out is dilated a little (its anti-aliased edge and any drawn outline
belong to the character, not the background) and filled with OpenCV's
inpainting (Telea's fast marching method by default, references [6, 17] of
the paper; ``"ns"`` for Navier-Stokes, ``"fsr"`` for the contrib xphoto
frequency-selective reconstruction). Pixels outside the dilated region are
left exactly as they were.

Large holes are filled at a reduced resolution (longer side 1024 px) and the
result upsampled into the hole: fast marching costs grow with the hole's
area, and the fill is smooth anyway.
"""

from __future__ import annotations

import logging

import numpy as np

__all__ = ["METHODS", "default_dilation", "inpaint_background"]

log = logging.getLogger(__name__)

METHODS = ("telea", "ns", "fsr")
_MAX_SIDE = 1024


def default_dilation(size: tuple[int, int]) -> int:
    """Dilation radius in pixels for a (width, height) picture: 0.6 % of the longer side, >= 3."""
    return max(3, int(round(0.006 * max(size))))


def _fill(img: np.ndarray, hole: np.ndarray, method: str, radius: float) -> np.ndarray:
    """Inpaint ``hole`` of a float picture; OpenCV works on its 8-bit version (its float
    path for Telea returned values far outside [0, 1] in testing), which only costs
    the fill half a grey level of precision: pixels outside the hole are not touched."""
    import cv2

    src = np.round(np.clip(img, 0, 1) * 255).astype(np.uint8)
    if method == "fsr":
        if not hasattr(cv2, "xphoto"):
            raise ValueError("the 'fsr' method needs opencv-contrib (cv2.xphoto)")
        dst = np.zeros_like(src)
        cv2.xphoto.inpaint(src, (~hole).astype(np.uint8), dst, cv2.xphoto.INPAINT_FSR_FAST)
    else:
        flag = cv2.INPAINT_TELEA if method == "telea" else cv2.INPAINT_NS
        dst = cv2.inpaint(src, hole.astype(np.uint8), radius, flag)
    return dst.astype(np.float32) / 255.0


def inpaint_background(
    rgb: np.ndarray,
    mask: np.ndarray,
    *,
    dilate: int | None = None,
    method: str = "telea",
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
        ``"telea"``, ``"ns"`` or ``"fsr"``.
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
    if not hole.any():
        return img.copy()
    if hole.all():
        raise ValueError("nothing of the background is left to inpaint from")
    scale = min(1.0, _MAX_SIDE / max(h, w))
    if scale < 1.0:
        sw, sh = max(1, round(w * scale)), max(1, round(h * scale))
        small = cv2.resize(img, (sw, sh), interpolation=cv2.INTER_AREA)
        small_hole = cv2.resize(hole.astype(np.uint8), (sw, sh), interpolation=cv2.INTER_NEAREST)
        small_hole = cv2.dilate(small_hole, np.ones((3, 3), np.uint8)) > 0
        filled = cv2.resize(_fill(small, small_hole, method, radius * scale), (w, h),
                            interpolation=cv2.INTER_LINEAR)  # fmt: skip
        log.info("inpainted at %dx%d and upsampled", sw, sh)
    else:
        filled = _fill(img, hole, method, radius)
    out = img.copy()
    out[hole] = filled[hole]
    return np.clip(out, 0.0, 1.0)
