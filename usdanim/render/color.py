"""Colour handling of the raster: sRGB transfer functions and 8-bit conversion.

The raster works in **linear** RGB: 8-bit textures and plates are decoded from
sRGB to linear before they are filtered, lit and composited, and the result is
encoded back to sRGB only when it is written to an 8-bit file (PNG, MP4, GIF).
EXR output stays linear. Lighting and antialiasing (averaging of subsamples)
in linear light are what make edges and shading "gamma-correct".

The transfer functions are the IEC 61966-2-1 curves of :mod:`usdanim.color`.
"""

from __future__ import annotations

import numpy as np

from usdanim.color import linear_to_srgb, srgb_to_linear

__all__ = [
    "srgb_to_linear",
    "linear_to_srgb",
    "srgb8_to_linear",
    "linear_to_srgb8",
    "unpremultiply",
]

# 8-bit sRGB -> linear: a 256-entry table (exact for 8-bit inputs).
_DECODE8 = None
# linear -> 8-bit sRGB through a 16-bit quantisation of the linear value: the
# largest step of the table is below half an 8-bit level, and a table look-up
# is ~10x faster than evaluating the power per pixel.
_ENCODE16 = None


def srgb8_to_linear(values: np.ndarray) -> np.ndarray:
    """uint8 sRGB values → float32 linear light in [0, 1] (table look-up)."""
    global _DECODE8
    if _DECODE8 is None:
        _DECODE8 = srgb_to_linear(np.arange(256, dtype=np.float32) / 255.0)
    return _DECODE8[np.asarray(values, dtype=np.uint8)]


def linear_to_srgb8(values: np.ndarray) -> np.ndarray:
    """Linear light (any float array) → uint8 sRGB, clipped to [0, 1] first."""
    global _ENCODE16
    if _ENCODE16 is None:
        lin = np.arange(65536, dtype=np.float64) / 65535.0
        _ENCODE16 = np.round(linear_to_srgb(lin).astype(np.float64) * 255.0).astype(np.uint8)
    q = np.clip(np.asarray(values, dtype=np.float32), 0.0, 1.0)
    q *= np.float32(65535.0)
    q += np.float32(0.5)
    return _ENCODE16[q.astype(np.uint16)]


def unpremultiply(rgba: np.ndarray) -> np.ndarray:
    """(H, W, 4) premultiplied RGBA → straight (unassociated) alpha, float32.

    Pixels with zero alpha get colour 0.
    """
    rgba = np.asarray(rgba, dtype=np.float32)
    alpha = rgba[..., 3:4]
    safe = np.where(alpha > 0, alpha, 1.0)
    rgb = np.where(alpha > 0, rgba[..., :3] / safe, 0.0)
    return np.concatenate([rgb, alpha], axis=-1).astype(np.float32)
