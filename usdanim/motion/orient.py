"""The orientation of a capture: its up axis and facing, and the rotation ``C`` fixing them.

Directions are named by :data:`AXES` keys. ``C`` is a column-vector rotation
(scipy's convention) taking the capture's up axis to +y and its facing to +z,
our world frame (docs/DESIGN.md, "Frames and units"): a single rotation applied to the whole
source before retargeting.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from usdanim.errors import InputError
from usdanim.motion.quat import EPS, unit

__all__ = ["AXES", "source_rotation", "detect_orientation", "frame_headings", "take_heading"]

#: Axis names accepted for the source's up and facing directions.
AXES: dict[str, tuple[float, float, float]] = {
    "+x": (1.0, 0.0, 0.0),
    "-x": (-1.0, 0.0, 0.0),
    "+y": (0.0, 1.0, 0.0),
    "-y": (0.0, -1.0, 0.0),
    "+z": (0.0, 0.0, 1.0),
    "-z": (0.0, 0.0, -1.0),
}


def _snap(v: np.ndarray, allowed: Sequence[str]) -> str:
    """The axis name of :data:`AXES` among ``allowed`` closest to direction ``v``."""
    return max(allowed, key=lambda a: float(np.dot(AXES[a], v)))


def source_rotation(up: str, facing: str) -> np.ndarray:
    """``C`` (3, 3), the column-vector rotation taking ``up`` to +y and ``facing`` to +z."""
    u, f = np.array(AXES[up]), np.array(AXES[facing])
    if abs(float(np.dot(u, f))) > 0.5:
        raise InputError(f"up ({up}) and facing ({facing}) must be different axes")
    return np.array([np.cross(u, f), u, f])


def detect_orientation(
    positions: np.ndarray, roles: dict[str, int], up: str = "auto", facing: str = "auto"
) -> tuple[str, str]:
    """The source's up axis and facing, both over the whole take.

    ``positions`` (F, J, 3) world joint positions in the source's axes; ``roles``
    role → joint index. Up: the median direction from the feet to the head
    (else the axis along which the motion is tallest). Facing: the median
    over the frames of the unit horizontal direction perpendicular to up and
    to the left-right line of the thighs (else of the upper arms), snapped to
    an axis: a take that turns away from its first frame (a calibration pose
    facing elsewhere) is faced by where it spends its time.
    """
    if up == "auto":
        feet = [roles[r] for r in ("foot.L", "foot.R", "toe.L", "toe.R") if r in roles]
        if "head" in roles and feet:
            v = np.median(positions[:, roles["head"]] - positions[:, feet].mean(axis=1), axis=0)
            up = _snap(v, list(AXES))
        else:
            sides = np.median(positions.max(axis=1) - positions.min(axis=1), axis=0)
            up = "+" + "xyz"[int(np.argmax(sides))]
    if facing == "auto":
        facing = "+z" if up not in ("+z", "-z") else "+y"
        heading = take_heading(positions, roles, up)
        if heading is not None:
            allowed = [a for a in AXES if abs(np.dot(AXES[a], AXES[up])) < 0.5]
            facing = _snap(heading, allowed)
    return up, facing


def frame_headings(positions: np.ndarray, roles: dict[str, int], up: str) -> np.ndarray | None:
    """(F, 3) unit forward direction of the figure at every frame (zero where undefined).

    Forward is ``left × up`` for the left-right line of the thighs (else the
    upper arms, hip joints, clavicles); None when no such pair has a role.
    """
    u = np.asarray(AXES[up], dtype=np.float64)
    for part in ("thigh", "upper_arm", "hip_joint", "clavicle"):
        if f"{part}.L" in roles and f"{part}.R" in roles:
            left = positions[:, roles[f"{part}.L"]] - positions[:, roles[f"{part}.R"]]
            forward = np.cross(left, u)
            norm = np.linalg.norm(forward, axis=-1, keepdims=True)
            if not (norm > EPS).any():
                continue
            return np.where(norm > EPS, forward / np.maximum(norm, EPS), 0.0)
    return None


def take_heading(positions: np.ndarray, roles: dict[str, int], up: str) -> np.ndarray | None:
    """(3,) the take's facing: the component-wise median of :func:`frame_headings`.

    A robust centre of the per-frame directions (a few calibration frames or a
    brief turn do not move it). None when no heading is defined.
    """
    forward = frame_headings(positions, roles, up)
    if forward is None:
        return None
    valid = np.linalg.norm(forward, axis=-1) > 0.5
    median = np.median(forward[valid], axis=0)
    if np.linalg.norm(median) < EPS:  # a take that spins evenly: its mean direction
        median = forward[valid].mean(axis=0)
    return unit(median) if np.linalg.norm(median) > EPS else None
