"""The picture camera: an orthographic front view whose image plane is the picture.

Conventions (docs/DESIGN.md, "Frames and units"):

- Picture pixels: x right, y down, origin at the picture's top-left *corner*;
  the centre of pixel (column i, row j) is at (i + 0.5, j + 0.5).
- World: metres, y up, right-handed; the character faces +z, towards the
  camera, which looks down -z.
- One pixel is ``meters_per_pixel`` (``s``) metres in world x and y. The
  picture centre (pixel ``(W/2, H/2)``) lies at world ``(center_x, center_y,
  plane_z)``; so pixel ``(u, v)`` is world
  ``x = center_x + (u - W/2) s``, ``y = center_y - (v - H/2) s``.
- Being orthographic, the projection ignores depth: every world point with
  the same x, y lands on the same pixel.

USD's camera apertures are in tenths of a scene unit (``GfCamera``'s
``APERTURE_UNIT`` is 0.1, and for orthographic projection the frustum window
is the aperture times that unit). So with ``metersPerUnit = 1`` the
horizontal aperture is ``10 * W * s`` and the vertical one ``10 * H * s``;
``tests/test_camera.py`` checks this against ``UsdGeom.Camera.GetCamera()``'s
frustum.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PictureCamera", "APERTURE_UNIT"]

#: USD apertures are expressed in tenths of a scene unit (GfCamera::APERTURE_UNIT).
APERTURE_UNIT = 0.1


@dataclass(frozen=True)
class PictureCamera:
    """Orthographic front camera for a ``width`` x ``height`` pixel picture.

    Parameters
    ----------
    width, height
        Picture size in pixels (the working resolution the contour uses).
    meters_per_pixel
        World length of one pixel, metres (> 0).
    center
        World ``(x, y)`` of the picture centre, metres.
    plane_z
        World z of the picture plane (where the character stands), metres.
    distance
        How far in front of the picture plane (+z) the camera sits, metres; it
        only matters for clipping, as the projection is orthographic.
    """

    width: int
    height: int
    meters_per_pixel: float
    center: tuple[float, float] = (0.0, 0.0)
    plane_z: float = 0.0
    distance: float = 10.0

    def __post_init__(self) -> None:
        if int(self.width) != self.width or int(self.height) != self.height:
            raise ValueError("width and height must be whole numbers of pixels")
        if self.width < 1 or self.height < 1:
            raise ValueError(f"picture size must be positive, got {self.width}x{self.height}")
        if not (math.isfinite(self.meters_per_pixel) and self.meters_per_pixel > 0):
            raise ValueError(f"meters_per_pixel must be > 0, got {self.meters_per_pixel}")
        if not (math.isfinite(self.distance) and self.distance > 0):
            raise ValueError(f"distance must be > 0, got {self.distance}")
        c = tuple(float(v) for v in self.center)
        if len(c) != 2 or not all(math.isfinite(v) for v in c):
            raise ValueError("center must be two finite numbers (x, y)")
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        object.__setattr__(self, "meters_per_pixel", float(self.meters_per_pixel))
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "plane_z", float(self.plane_z))
        object.__setattr__(self, "distance", float(self.distance))

    @classmethod
    def fit_to_pixels(
        cls,
        width: int,
        height: int,
        pixel_points: np.ndarray,
        world_points: np.ndarray,
        *,
        plane_z: float = 0.0,
        distance: float = 10.0,
    ) -> PictureCamera:
        """The camera under which ``world_points`` best cover ``pixel_points``.

        Both are (N, 2) (world x, y in metres; pixels), N >= 2; the scale comes
        from the ratio of their vertical extents (height is the most reliable
        extent of a standing figure), the centre from aligning the midpoints of
        their bounding boxes. This is how a metric template is placed on a
        picture: the template keeps its size and the camera absorbs the scale.
        """
        px = np.asarray(pixel_points, dtype=np.float64).reshape(-1, 2)
        wd = np.asarray(world_points, dtype=np.float64).reshape(-1, 2)
        if len(px) < 2 or len(wd) < 2:
            raise ValueError("need at least two points of each kind")
        px_h = float(np.ptp(px[:, 1]))
        wd_h = float(np.ptp(wd[:, 1]))
        if px_h <= 0 or wd_h <= 0:
            raise ValueError("points must have a vertical extent")
        s = wd_h / px_h
        px_mid = (px.min(axis=0) + px.max(axis=0)) / 2
        wd_mid = (wd.min(axis=0) + wd.max(axis=0)) / 2
        cx = wd_mid[0] - (px_mid[0] - width / 2) * s
        cy = wd_mid[1] + (px_mid[1] - height / 2) * s
        return cls(width, height, s, (float(cx), float(cy)), plane_z, distance)

    # -- projection --------------------------------------------------------
    def pixel_to_world(
        self, pixels: np.ndarray, *, z: float | np.ndarray | None = None
    ) -> np.ndarray:
        """Picture pixels (N, 2) -> world (N, 2) x, y; or (N, 3) when ``z`` is given.

        ``z`` is a scalar or an (N,) array of world z values (metres).
        """
        p = np.asarray(pixels, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2:
            raise ValueError(f"pixels must have shape (N, 2), got {p.shape}")
        s = self.meters_per_pixel
        x = self.center[0] + (p[:, 0] - self.width / 2) * s
        y = self.center[1] - (p[:, 1] - self.height / 2) * s
        if z is None:
            return np.stack([x, y], axis=1)
        zz = np.broadcast_to(np.asarray(z, dtype=np.float64), x.shape)
        return np.stack([x, y, zz], axis=1)

    def world_to_pixel(self, points: np.ndarray) -> np.ndarray:
        """World points (N, 2) or (N, 3) (z ignored: orthographic) -> pixels (N, 2)."""
        w = np.asarray(points, dtype=np.float64)
        if w.ndim != 2 or w.shape[1] not in (2, 3):
            raise ValueError(f"points must have shape (N, 2) or (N, 3), got {w.shape}")
        s = self.meters_per_pixel
        u = (w[:, 0] - self.center[0]) / s + self.width / 2
        v = self.height / 2 - (w[:, 1] - self.center[1]) / s
        return np.stack([u, v], axis=1)

    # -- picture rectangle in the world --------------------------------------
    @property
    def world_size(self) -> tuple[float, float]:
        """Width and height of the picture in world metres."""
        return self.width * self.meters_per_pixel, self.height * self.meters_per_pixel

    def corners(self, z: float | None = None) -> np.ndarray:
        """(4, 3) world corners of the picture at depth ``z`` (default the picture plane).

        Order: bottom-left, bottom-right, top-right, top-left (counter-clockwise
        seen from the camera, so a quad with this order faces +z).
        """
        px = np.array(
            [[0.0, self.height], [self.width, self.height], [self.width, 0.0], [0.0, 0.0]]
        )
        return self.pixel_to_world(px, z=self.plane_z if z is None else z)

    # -- USD camera values ---------------------------------------------------
    def apertures(self, meters_per_unit: float = 1.0) -> tuple[float, float]:
        """USD ``(horizontalAperture, verticalAperture)`` for a stage in ``meters_per_unit``.

        Tenths of a scene unit: ``10 * W * s / metersPerUnit`` and likewise for H.
        """
        w, h = self.world_size
        return (w / meters_per_unit / APERTURE_UNIT, h / meters_per_unit / APERTURE_UNIT)

    @property
    def position(self) -> tuple[float, float, float]:
        """World position of the camera (metres): in front of the picture centre."""
        return (self.center[0], self.center[1], self.plane_z + self.distance)

    def clipping_range(self, depth_behind: float = 5.0) -> tuple[float, float]:
        """Near/far distances that see from just in front of the camera to
        ``depth_behind`` metres behind the picture plane."""
        return (min(0.01, self.distance / 10), self.distance + depth_behind)
