"""Overlay pictures of a fit, like the paper's Figures 2 and 4 (drawn with OpenCV).

- :func:`fit_overlay` (Figure 2): the picture, lightened, with the contour
  loop C in yellow, the template's silhouette loop S before the fit in blue
  (projected through the picture camera) and the correspondences S' in red:
  a dot on the contour, a ring on the silhouette vertex, a line between them.
- :func:`skeleton_overlay` (Figure 4): two panels side by side, each the
  size of the picture. Left, *before*: the template as the fit started
  (placed and posed) drawn grey over the lightened picture, with its skeleton.
  Right, *after*: the fitted character's outline over the picture, with the
  fitted skeleton. Bones are lines, joints dots (cyan before, green after).

Both return (H, W', 3) uint8 RGB arrays in picture pixels (x right, y down,
pixel centres at +0.5); line widths grow with the picture.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from usdanim.fit.character import FittedCharacter

__all__ = ["YELLOW", "BLUE", "RED", "fit_overlay", "skeleton_overlay", "draw_skeleton"]

YELLOW = (255, 220, 0)
BLUE = (40, 110, 255)
RED = (255, 30, 20)
_CYAN = (0, 200, 230)
_GREEN = (40, 200, 60)
_SHIFT = 4  # sub-pixel bits for OpenCV's drawing


def _fixed(points: np.ndarray) -> np.ndarray:
    """Pixel positions (centres at +0.5) -> OpenCV fixed-point integer coordinates."""
    return np.round((np.asarray(points, dtype=np.float64) - 0.5) * (1 << _SHIFT)).astype(np.int32)


def _base(picture: np.ndarray, fade: float = 0.45) -> np.ndarray:
    """The picture as uint8, lightened towards white by ``fade``."""
    rgb = np.clip(np.asarray(picture, dtype=np.float32), 0.0, 1.0)
    return np.ascontiguousarray(np.round(255.0 * (rgb * (1 - fade) + fade)).astype(np.uint8))


def _thickness(shape) -> int:
    return max(1, int(round(max(shape[:2]) / 450)))


def fit_overlay(character: FittedCharacter) -> np.ndarray:
    """(H, W, 3) uint8: contour yellow, silhouette blue, anchors red (Figure 2).

    ``character`` is a :class:`usdanim.fit.character.FittedCharacter`.
    """
    import cv2

    from usdanim.fit.flat.pipeline import FlatFit

    r = character.fit
    out = _base(character.picture.rgb)
    th = _thickness(out.shape)
    contour = _fixed(character.picture.loops[0].points).reshape(-1, 1, 2)
    if isinstance(r, FlatFit):  # the sheet's triangles (blue) inside the contour
        tris = _fixed(r.mesh.pixels)[r.mesh.faces].reshape(-1, 3, 1, 2)
        cv2.polylines(out, list(tris), True, BLUE, 1, cv2.LINE_AA, shift=_SHIFT)
        cv2.polylines(out, [contour], True, YELLOW, th, cv2.LINE_AA, shift=_SHIFT)
        return out
    cv2.polylines(out, [contour], True, YELLOW, th, cv2.LINE_AA, shift=_SHIFT)
    sil_px = r.camera.world_to_pixel(r.posed.points[r.silhouette])
    cv2.polylines(
        out, [_fixed(sil_px).reshape(-1, 1, 2)], True, BLUE, th, cv2.LINE_AA, shift=_SHIFT
    )
    radius = (2 * th + 1) << _SHIFT
    for a, b in zip(_fixed(sil_px[r.anchors]), _fixed(r.anchor_pixels), strict=True):
        cv2.line(out, tuple(map(int, a)), tuple(map(int, b)), RED, th, cv2.LINE_AA, shift=_SHIFT)
        cv2.circle(out, tuple(map(int, a)), radius, RED, th, cv2.LINE_AA, shift=_SHIFT)
        cv2.circle(out, tuple(map(int, b)), radius, RED, -1, cv2.LINE_AA, shift=_SHIFT)
    return out


def draw_skeleton(
    image: np.ndarray,
    pixels: np.ndarray,
    parents: np.ndarray,
    colour: tuple[int, int, int],
    thickness: int,
) -> None:
    """Draw bones (parent -> joint lines) and joints (dots) of (J, 2) pixels in place."""
    import cv2

    pts = _fixed(pixels)
    for j, p in enumerate(np.asarray(parents)):
        if p >= 0 and np.any(pts[j] != pts[p]):
            cv2.line(
                image,
                tuple(map(int, pts[p])),
                tuple(map(int, pts[j])),
                colour,
                thickness,
                cv2.LINE_AA,
                shift=_SHIFT,
            )
    for q in pts:
        cv2.circle(
            image,
            tuple(map(int, q)),
            (thickness + 1) << _SHIFT,
            colour,
            -1,
            cv2.LINE_AA,
            shift=_SHIFT,
        )


def skeleton_overlay(character: FittedCharacter) -> np.ndarray:
    """(H, 2W, 3) uint8: the skeleton before (left) and after (right) the fit (Figure 4)."""
    import cv2

    from usdanim.fit.flat.pipeline import FlatFit
    from usdanim.fit.raster import template_mask

    r = character.fit
    cam, t = r.camera, r.posed
    faces = r.mesh.faces if isinstance(r, FlatFit) else t.faces
    parents = t.skeleton.parents
    rgb = character.picture.rgb
    th = _thickness(rgb.shape)
    before = _base(rgb, 0.7)
    covered = template_mask(t.points, t.faces, cam)
    before[covered] = (0.5 * before[covered] + 0.5 * np.array([150, 150, 150])).astype(np.uint8)
    draw_skeleton(before, cam.world_to_pixel(t.joint_positions()), parents, _CYAN, th)
    after = _base(rgb, 0.2)
    fitted = template_mask(r.points, faces, cam).astype(np.uint8)
    outline, _ = cv2.findContours(fitted, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(after, outline, -1, BLUE, th, cv2.LINE_AA)
    draw_skeleton(after, cam.world_to_pixel(r.joints), parents, _GREEN, th)
    return np.ascontiguousarray(np.concatenate([before, after], axis=1))
