"""The pixels a mesh's projection covers: one rasteriser of projected triangles for the fit.

Two rules, for what the callers measure:

- **centres** (default): a pixel is covered when its centre lies inside a
  triangle (edges inclusive up to a 1e-5 barycentric tolerance), the rule of
  :func:`usdanim.render.raster.zbuffer`, of the renders and of the sample
  picture's mask, so a template's outline traced from it is measured like a
  picture's contour (:func:`template_mask`: the placement, holes, girth,
  quality and the overlay).
- **touched**: every pixel a triangle's fill touches (OpenCV's
  ``fillConvexPoly``, vertices rounded to 1/16 pixel, 8-connected edges; one
  call per triangle, since ``fillPoly`` fills overlapping polygons even-odd).
  A superset of the centres' mask that keeps slivers thinner than a pixel
  connected: the silhouette's traced outline
  (:mod:`usdanim.fit.body.silhouette`) and the head's region of the texture
  (:mod:`usdanim.fit.body.texture`).

Kept apart from :mod:`usdanim.fit.body.pipeline` so the fit's later steps can
measure coverage without importing the pipeline that calls them.
"""

from __future__ import annotations

import numpy as np

from usdanim.camera import PictureCamera

__all__ = ["triangle_mask", "template_mask"]

_SHIFT = 4  # sub-pixel vertex precision (1/16 px) of OpenCV's fixed-point filler


def triangle_mask(
    xy: np.ndarray,
    faces: np.ndarray,
    shape: tuple[int, int],
    *,
    touched: bool = False,
    centre: float = 0.5,
) -> np.ndarray:
    """(h, w) bool: the pixels of a ``shape`` = (h, w) grid the triangles ``xy[faces]`` cover.

    ``xy`` (V, 2) pixel coordinates, x right, y down; ``centre`` is where the
    first pixel's centre is (0.5: picture pixels, the corner at 0; 0: pixel
    centres at integers, OpenCV's frame). ``faces`` (F, 3) int, any winding.
    ``touched`` picks the rule (module notes): pixels touched by a triangle's
    fill, else pixels whose centre a triangle contains.
    """
    h, w = int(shape[0]), int(shape[1])
    faces = np.asarray(faces, dtype=np.int64)
    if not touched:
        from usdanim.render.raster import EMPTY, zbuffer

        px = np.asarray(xy, dtype=np.float64)
        if centre != 0.5:
            px = px + (0.5 - centre)
        keys = zbuffer(px, np.zeros(len(px)), faces, w, h)
        return (keys != EMPTY).reshape(h, w)
    import cv2

    out = np.zeros((h, w), dtype=np.uint8)
    tri = np.round((np.asarray(xy, dtype=np.float64)[faces] - centre) * (1 << _SHIFT))
    for t in tri.astype(np.int32):
        cv2.fillConvexPoly(out, t, 1, lineType=cv2.LINE_8, shift=_SHIFT)
    return out.astype(bool)


def template_mask(points: np.ndarray, faces: np.ndarray, camera: PictureCamera) -> np.ndarray:
    """(H, W) bool: picture pixels whose centre the mesh ``points`` (V, 3) world metres,
    ``faces`` (F, 3) projects over in ``camera`` (the centres' rule, module notes)."""
    xy = camera.world_to_pixel(np.asarray(points, dtype=np.float64))
    return triangle_mask(xy, faces, (camera.height, camera.width))
