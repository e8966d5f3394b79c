"""Free cameras that frame a bounding box: front, side, back, three-quarter, orbit.

World frame as everywhere in usdanim: metres, y up, the character facing +z.
``front`` looks at the character's face (from +z), ``side`` at its left side
(from +x), ``back`` from -z; these three are orthographic and level, like the
picture's camera. ``three-quarter`` is a perspective view from 45 degrees
between front and side, 12 degrees above; ``orbit`` is the same perspective
camera circling the box once over the rendered frames (azimuth 0 = front,
increasing towards the character's left side).

Matrices are row-vector world → OpenGL clip (see :mod:`usdanim.render.raster`).
"""

from __future__ import annotations

import numpy as np

from usdanim.render.views import VIEWS

__all__ = [
    "VIEWS",
    "look_at",
    "orthographic",
    "perspective",
    "view_camera",
    "camera_axes",
    "camera_relative_light",
]

_ELEVATION = 12.0  # degrees above the horizon for the perspective views
_FOV_Y = 30.0  # vertical field of view of the perspective views, degrees


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """(4, 4) row-vector world → camera matrix; the camera looks down its -z, y up."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    back = eye - target
    if np.linalg.norm(back) == 0:
        raise ValueError("eye and target coincide")
    back /= np.linalg.norm(back)
    right = np.cross(up, back)
    if np.linalg.norm(right) < 1e-9:  # looking straight up or down: any right will do
        right = np.cross([0.0, 0.0, 1.0], back)
    right /= np.linalg.norm(right)
    cam = np.eye(4)
    cam[0, :3], cam[1, :3], cam[2, :3], cam[3, :3] = right, np.cross(back, right), back, eye
    return np.linalg.inv(cam)


def orthographic(left, right, bottom, top, near, far) -> np.ndarray:
    """(4, 4) row-vector camera → clip matrix of an orthographic view volume (OpenGL)."""
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1], m[2, 2] = 2 / (right - left), 2 / (top - bottom), -2 / (far - near)
    m[3, 0] = -(right + left) / (right - left)
    m[3, 1] = -(top + bottom) / (top - bottom)
    m[3, 2] = -(far + near) / (far - near)
    m[3, 3] = 1.0
    return m


def perspective(fov_y_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    """(4, 4) row-vector camera → clip matrix of a symmetric perspective frustum (OpenGL)."""
    f = 1.0 / np.tan(np.radians(fov_y_deg) / 2)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = f / aspect, f
    m[2, 2], m[3, 2] = (far + near) / (near - far), 2 * far * near / (near - far)
    m[2, 3] = -1.0
    return m


def _direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """Unit vector from the target towards the camera; azimuth 0 = +z, 90 = +x."""
    a, e = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.array([np.sin(a) * np.cos(e), np.sin(e), np.cos(a) * np.cos(e)])


def _corners(lo, hi) -> np.ndarray:
    return np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )


def view_camera(
    view: str,
    bbox_min,
    bbox_max,
    aspect: float,
    *,
    phase: float = 0.0,
    margin: float = 0.08,
    points: np.ndarray | None = None,
) -> np.ndarray:
    """World → clip matrix of a named free camera framing a box.

    Parameters
    ----------
    view
        One of :data:`VIEWS`.
    bbox_min, bbox_max : (3,) float
        The box to frame (world, metres), e.g. the character over all frames.
    aspect
        Image width / height.
    phase
        For ``orbit``: the fraction of the turn, in [0, 1).
    margin
        Empty border around the box, as a fraction of its framed size.
    points : (N, 3) float, optional
        Points inside the box (e.g. a subsample of the character over its
        frames): when given, the view is fitted to them instead of to the
        box's corners, which frames thin shapes (outstretched arms) tighter.

    Returns
    -------
    (4, 4) float64 row-vector world → OpenGL clip matrix.
    """
    if view not in VIEWS:
        raise ValueError(f"unknown view {view!r}; use one of {', '.join(VIEWS)}")
    lo, hi = np.asarray(bbox_min, float), np.asarray(bbox_max, float)
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()) or (hi < lo).any():
        raise ValueError("the bounding box must be finite with min <= max")
    size = hi - lo
    pad = max(float(size.max()), 1e-3) * 1e-3  # a flat box still gets a volume
    lo, hi = lo - pad, hi + pad
    centre = (lo + hi) / 2
    corners = _corners(lo, hi) - centre
    radius = float(np.linalg.norm(hi - lo) / 2)
    if points is not None:
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if len(pts):
            corners = pts - centre
    if view in ("front", "side", "back"):
        azimuth = {"front": 0.0, "side": 90.0, "back": 180.0}[view]
        d = _direction(azimuth, 0.0)
        view_m = look_at(centre + d * 2 * radius, centre)
        cam = corners @ view_m[:3, :3]
        half_w = np.abs(cam[:, 0]).max() * (1 + margin)
        half_h = np.abs(cam[:, 1]).max() * (1 + margin)
        half_w, half_h = max(half_w, half_h * aspect), max(half_h, half_w / aspect)
        near, far = 2 * radius - radius * 1.05, 2 * radius + radius * 1.05
        return view_m @ orthographic(-half_w, half_w, -half_h, half_h, max(near, 1e-4), far)

    tan_y = np.tan(np.radians(_FOV_Y) / 2) / (1 + margin)
    tan_x = tan_y * aspect
    azimuths = [45.0] if view == "three-quarter" else list(np.linspace(0, 360, 24, endpoint=False))
    distance = 0.0
    for az in azimuths:  # the orbit keeps one distance that frames every azimuth
        rot = look_at(_direction(az, _ELEVATION), np.zeros(3))[:3, :3]
        cam = corners @ rot  # camera-space offsets from the centre; +z towards the camera
        need = np.maximum(np.abs(cam[:, 0]) / tan_x, np.abs(cam[:, 1]) / tan_y) + cam[:, 2]
        distance = max(distance, float(need.max()))
    azimuth = 45.0 if view == "three-quarter" else 360.0 * (phase % 1.0)
    eye = centre + _direction(azimuth, _ELEVATION) * distance
    near = max(distance - radius * 1.05, distance * 1e-3)
    far = distance + radius * 1.05
    return look_at(eye, centre) @ perspective(_FOV_Y, aspect, near, far)


def camera_axes(world_to_clip: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World-space unit (right, up, back) of the camera of a world → clip matrix.

    ``back`` points from the scene towards the camera. Works for orthographic
    and perspective matrices (the axes are taken at the view's centre).
    """
    inv = np.linalg.inv(np.asarray(world_to_clip, dtype=np.float64))

    def at(x, y, z):
        h = np.array([x, y, z, 1.0]) @ inv
        return h[:3] / h[3]

    centre = at(0, 0, -0.5)
    right = at(1e-3, 0, -0.5) - centre
    up = at(0, 1e-3, -0.5) - centre
    back = at(0, 0, -1) - at(0, 0, 0)
    return tuple(v / np.linalg.norm(v) for v in (right, up, back))


def camera_relative_light(
    world_to_clip: np.ndarray, left: float = 1.0, above: float = 1.5, front: float = 1.0
) -> np.ndarray:
    """World direction towards a light at the camera's upper front-left.

    The default is 45 degrees to the left of the view axis and about 47
    degrees above it: modelling light that keeps ground shadows short.
    """
    right, up, back = camera_axes(world_to_clip)
    d = -left * right + above * up + front * back
    return d / np.linalg.norm(d)
