"""The values a user types, parsed once for every front end (standard library only).

The command line (:mod:`usdanim.commands._types`, argparse ``type=`` functions) and
the batch's jobs file (:mod:`usdanim.app.jobs`) read the same formats with the same
ranges; each raises ``ValueError`` with what is wrong (not the text itself), and the
front end adds where it was and what was typed. Nothing here imports numpy, so
``--help`` stays quick.
"""

from __future__ import annotations

import math
import re

__all__ = ["FPS_RANGE", "MAX_IMAGE_SIDE", "frame_rate", "image_size", "rectangle"]

#: Frame rates (frames per second) a motion can be resampled to. Below 1 fps a take is
#: a few stills, not motion: 1e-9 fps turned the 108 frames (3.6 s) of samples/walk.bvh
#: into one time code that still validated. Above 10,000 fps (beyond any motion
#: capture: optical systems reach a few thousand) the samples only add size: a minute
#: is 600,000 frames.
FPS_RANGE = (1.0, 10_000.0)
#: The largest side of a rendered image (px).
MAX_IMAGE_SIDE = 4096
_SIZE = re.compile(r"^\s*(\d+)\s*[xX]\s*(\d+)\s*$")


def rectangle(text: str) -> tuple[int, int, int, int]:
    """``x,y,w,h`` in a picture's pixels from its top-left corner (rounded), w and h > 0."""
    try:
        values = [float(v) for v in re.split(r"[,\s]+", text.strip())]
    except ValueError:
        values = []
    if len(values) != 4:
        raise ValueError("expected four numbers x,y,w,h (pixels from the top-left corner)")
    if not all(abs(v) < 1e7 for v in values):  # inf, nan, 1e300
        raise ValueError("x,y,w,h must be finite pixel numbers")
    x, y, w, h = (int(round(v)) for v in values)
    if w <= 0 or h <= 0:
        raise ValueError("the width and height must be positive")
    return x, y, w, h


def frame_rate(text: str) -> float:
    """Frames per second, in :data:`FPS_RANGE`."""
    try:
        value = float(text)
    except ValueError:
        raise ValueError("not a number") from None
    low, high = FPS_RANGE
    if not (math.isfinite(value) and low <= value <= high):
        raise ValueError(f"a frame rate must be between {low:g} and {high:g} frames per second")
    return value


def image_size(text: str) -> tuple[int, int]:
    """``WIDTHxHEIGHT`` in pixels, each 1 to :data:`MAX_IMAGE_SIDE`."""
    m = _SIZE.match(text)
    if not m:
        raise ValueError("expected WIDTHxHEIGHT such as 512x512")
    w, h = int(m.group(1)), int(m.group(2))
    if not (1 <= w <= MAX_IMAGE_SIDE and 1 <= h <= MAX_IMAGE_SIDE):
        raise ValueError(f"width and height must be 1..{MAX_IMAGE_SIDE}")
    return w, h
