"""The 2D joints a fit uses when none are given: found from the cut-out's shape.

:func:`automatic_joints` is the rule ``usdanim fit`` applies without ``--joints``:
the joints found from the mask's shape (:func:`usdanim.fit.joints.shape_joints.shape_joints`
with the template's bone ratios), unless the template is not a humanoid, none are
found, or they match the template's own pose (then the fit places by the outline's
bounds and does not re-pose). Pixels: the mask's (x right, y down, centres at +0.5).
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

import numpy as np

from usdanim.camera import PictureCamera

if TYPE_CHECKING:
    from usdanim.template.model import Template

__all__ = ["POSE_TOLERANCE", "automatic_joints", "pose_deviation", "shape_joints_for"]

log = logging.getLogger(__name__)

#: Joints found from the shape re-pose the template only when they lie farther than this
#: (mean, fraction of the outline's height) from the template's own joints placed by the
#: outline's bounds: its own projection deviates 2.1 %, the nearest generated pose that
#: differs (the sample figure in a T-pose, tests/test_shape_joints.py) 4.2 %.
POSE_TOLERANCE = 0.03


def automatic_joints(
    mask: np.ndarray,
    template: Template,
    contour: np.ndarray,
    size: tuple[int, int],
    *,
    source: str = "",
) -> dict[str, tuple[float, float]] | None:
    """``{template joint: (x, y) pixels}`` for a fit given no joints, or None (place by
    the outline's bounds, do not re-pose): ``mask`` (H, W) the cut-out, ``contour``
    (N, 2) its loop in pixels, ``size`` the picture's ``(width, height)``; ``source``
    names the picture in the log."""
    found = shape_joints_for(mask, template, source=source)
    if not found:
        return None
    if pose_deviation(template, contour, size, found) < POSE_TOLERANCE:
        log.info("%s: the joints found match the template's own pose; not re-posed", source)
        return None
    return found


def pose_deviation(template: Template, contour: np.ndarray, size, joints2d: dict) -> float:
    """Mean distance of ``joints2d`` (pixels) from the template's joints placed by the
    contour's bounds (``place`` without joints), over the contour's height."""
    pts = np.asarray(template.points, dtype=np.float64)
    joints = template.joint_positions()
    root = int(np.flatnonzero(template.skeleton.parents < 0)[0])
    cam = PictureCamera.fit_to_pixels(int(size[0]), int(size[1]), np.asarray(contour),
                                      pts[:, :2], plane_z=float(joints[root, 2]))  # fmt: skip
    px = cam.world_to_pixel(joints)
    names = list(template.skeleton.names)
    d = [np.linalg.norm(px[names.index(n)] - np.asarray(xy)) for n, xy in joints2d.items()]
    return float(np.mean(d)) / max(float(np.ptp(np.asarray(contour)[:, 1])), 1.0)


def shape_joints_for(mask: np.ndarray, template: Template, *, source: str = "") -> dict:
    """``{template joint: (x, y) mask pixels}`` found from the cut-out's shape
    (:func:`usdanim.fit.joints.shape_joints.shape_joints`, the template's bone ratios);
    {} (the fit then places by the bounds) when the shape has no head and feet."""
    from usdanim.fit.joints.shape_joints import (
        NEEDED_ROLES,
        ratios_from_template,
        roles_to_names,
        shape_joints,
    )
    from usdanim.motion.joint_map import joint_roles

    missing = sorted(set(NEEDED_ROLES) - set(joint_roles(template.skeleton).values()))
    if missing:  # not a humanoid template: nothing to match a figure's joints to
        log.info("%s: the template has no %s joint; placing by the outline's bounds",
                 source, ", ".join(missing))  # fmt: skip
        return {}
    try:
        found = shape_joints(mask, ratios_from_template(template))
    except ValueError as exc:
        say = log.info if "too small" in str(exc) else log.warning  # tiny: the fit says so
        say("%s: no --joints, and none found from the cut-out's shape (%s); "
            "placing by the outline's bounds", source, exc)  # fmt: skip
        return {}
    names = roles_to_names(found.joints, template.skeleton)
    low = sorted(k for k, c in found.confidence.items() if c < 0.5)
    log.info(
        "%s: no --joints given; %d 2D joints found from the cut-out's shape%s "
        "(see them with `usdanim joints`, correct and pass them back with --joints)",
        source, len(names), f", guessed: {', '.join(low)}" if low else "",
    )  # fmt: skip
    return names
