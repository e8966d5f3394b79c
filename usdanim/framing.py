"""Framing a take: the picture's camera widened and shifted so the whole character stays in view.

A picture crop is often tight (AnimatedDrawings crops touch the character),
so a character that straightens its legs or raises its arms leaves the
picture's frame. The *shot* is the picture camera (same orthographic
direction, same metres per pixel, so the picture keeps its pixel scale)
whose window is the union of the picture and the character's screen bounds
over the take, each side of the bounds padded by :data:`MARGIN` of the
bounds' larger side (at least :data:`MIN_MARGIN_PX` pixels). The window is
snapped outwards to whole picture pixels (the picture lands on whole pixels
of the shot) and to an even width and height (movie encoders want them).
A take that stays inside the picture with that margin keeps the picture's
own frame.

Pixels are picture pixels (x right, y down, :mod:`usdanim.camera`); world
values metres, y up.
"""

from __future__ import annotations

import math

import numpy as np

from usdanim.camera import PictureCamera

__all__ = ["MARGIN", "MIN_MARGIN_PX", "shot_window", "shot_camera", "screen_bounds"]

#: Padding around the character's bounds, as a share of their larger side.
MARGIN = 0.06
#: ... and at least this many picture pixels.
MIN_MARGIN_PX = 4.0


def screen_bounds(camera: PictureCamera, points: np.ndarray) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) picture-pixel bounds of world ``points`` (..., 3) seen by ``camera``."""
    px = camera.world_to_pixel(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    lo, hi = px.min(axis=0), px.max(axis=0)
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def shot_window(
    width: int, height: int, bounds: tuple[float, float, float, float] | None
) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) whole picture pixels of the shot (see the module notes).

    ``bounds`` are the character's picture-pixel bounds over the take (None:
    the picture alone). ``x0 <= 0``, ``y0 <= 0``, ``x1 >= width``, ``y1 >= height``.
    """
    x0, y0, x1, y1 = 0.0, 0.0, float(width), float(height)
    if bounds is not None:
        bx0, by0, bx1, by1 = bounds
        pad = max(MARGIN * max(bx1 - bx0, by1 - by0), MIN_MARGIN_PX)
        x0, y0 = min(x0, bx0 - pad), min(y0, by0 - pad)
        x1, y1 = max(x1, bx1 + pad), max(y1, by1 + pad)
    wx0, wy0 = math.floor(x0 + 1e-6), math.floor(y0 + 1e-6)
    wx1, wy1 = math.ceil(x1 - 1e-6), math.ceil(y1 - 1e-6)
    if (wx0, wy0, wx1, wy1) == (0, 0, width, height):
        return wx0, wy0, wx1, wy1  # the picture's own frame, whatever its parity
    wx1 += (wx1 - wx0) % 2
    wy1 += (wy1 - wy0) % 2
    return wx0, wy0, wx1, wy1


def shot_camera(camera: PictureCamera, window: tuple[int, int, int, int]) -> PictureCamera:
    """The picture camera seeing ``window`` (x0, y0, x1, y1 picture pixels) at its pixel scale."""
    x0, y0, x1, y1 = window
    centre = camera.pixel_to_world(np.array([[(x0 + x1) / 2.0, (y0 + y1) / 2.0]]))[0]
    return PictureCamera(
        int(x1 - x0),
        int(y1 - y0),
        camera.meters_per_pixel,
        (float(centre[0]), float(centre[1])),
        camera.plane_z,
        camera.distance,
    )
