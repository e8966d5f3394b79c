"""Which picture pixels a projected mesh covers (pixel centres inside a triangle).

Kept apart from :mod:`usdanim.fit.body.pipeline` so the fit's later steps
(:mod:`usdanim.fit.body.holes`, :mod:`usdanim.fit.quality`) can measure coverage
without importing the pipeline that calls them.
"""

from __future__ import annotations

import numpy as np

from usdanim.camera import PictureCamera


def template_mask(points: np.ndarray, faces: np.ndarray, camera: PictureCamera) -> np.ndarray:
    """(H, W) bool: picture pixels whose centre the projected mesh covers.

    The same rule as the sample picture's mask and the raster (pixel centres
    inside a triangle), so a template's own outline traced from this mask is
    measured like a picture's contour.
    """
    from usdanim.render.raster import EMPTY, zbuffer

    xy = camera.world_to_pixel(np.asarray(points, dtype=np.float64))
    keys = zbuffer(xy, np.zeros(len(xy)), faces, camera.width, camera.height)
    return (keys != EMPTY).reshape(camera.height, camera.width)
