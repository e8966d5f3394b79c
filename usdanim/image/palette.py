"""How much of a picture's look survives in a rendering: the palette distance.

The picture's cut-out is clustered into a few colours (:func:`picture_palette`, k-means
in CIE Lab, which OpenCV converts from sRGB); every pixel of a rendered character is
given its nearest palette colour, and the shares of the colours among the character's
pixels are compared with the picture's (:func:`palette_distance`: the total variation
distance, half the L1 distance of the two share vectors; 0 = the same shares, 1 = none
in common). Ink wrapped round a limb as stripes, paper colour on the sides or a
smeared texture all move shares from one colour to another; a pose does not, as long
as the character's own pixels are seen.

Images are (H, W, 3) float sRGB in [0, 1], masks (H, W) bool.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Palette", "palette_distance", "palette_shares", "picture_palette"]

#: Colours of the palette (issue 23's measure: 6).
DEFAULT_COLOURS = 6


@dataclass(frozen=True, eq=False)
class Palette:
    """``lab`` (K, 3) float32 CIE Lab centres (OpenCV's float scale: L in [0, 100]) and
    ``shares`` (K,) the picture's share of each among its cut-out's pixels."""

    lab: np.ndarray
    shares: np.ndarray


def _lab(rgb: np.ndarray) -> np.ndarray:
    import cv2

    pixels = np.clip(np.asarray(rgb, dtype=np.float32).reshape(-1, 1, 3), 0.0, 1.0)
    return cv2.cvtColor(pixels, cv2.COLOR_RGB2Lab).reshape(-1, 3)


def picture_palette(rgb: np.ndarray, mask: np.ndarray, colours: int = DEFAULT_COLOURS,
                    *, seed: int = 0) -> Palette:  # fmt: skip
    """The ``colours`` k-means centres of the cut-out's pixels (``mask``) and their shares.

    Deterministic: OpenCV's k-means++ with a fixed seed, 8 attempts, the best kept.
    ValueError when the cut-out has fewer pixels than colours.
    """
    import cv2

    m = np.asarray(mask, dtype=bool)
    n = int(m.sum())
    if n < colours:
        raise ValueError(f"the cut-out has {n} pixels, fewer than {colours} colours")
    lab = _lab(np.asarray(rgb)[m])
    cv2.setRNGSeed(int(seed))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 0.01)
    _, labels, centres = cv2.kmeans(lab, colours, None, criteria, 8, cv2.KMEANS_PP_CENTERS)
    shares = np.bincount(labels.ravel(), minlength=colours) / len(labels)
    return Palette(centres.astype(np.float32), shares.astype(np.float64))


def palette_shares(palette: Palette, rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(K,) share of each palette colour among ``rgb``'s pixels in ``mask`` (each pixel
    counted for its nearest centre in Lab); all zero when ``mask`` is empty."""
    m = np.asarray(mask, dtype=bool)
    k = len(palette.lab)
    if not m.any():
        return np.zeros(k)
    lab = _lab(np.asarray(rgb)[m])
    d = ((lab[:, None, :] - palette.lab[None, :, :]) ** 2).sum(axis=2)
    return np.bincount(np.argmin(d, axis=1), minlength=k) / len(lab)


def palette_distance(palette: Palette, rgb: np.ndarray, mask: np.ndarray) -> float:
    """Total variation distance between ``rgb``'s palette shares in ``mask`` and the
    picture's: ``0.5 * sum |s - s_picture|`` in [0, 1] (1 when ``mask`` is empty)."""
    s = palette_shares(palette, rgb, mask)
    if not s.any():
        return 1.0
    return float(0.5 * np.abs(s - palette.shares).sum())
