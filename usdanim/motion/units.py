"""A capture's length unit and up axis, measured on its joints; scaling, Z-up → Y-up, in place.

The unit guess measures the figure's size as the median, over (up to 50 of) the
frames, of the largest side of its joints' bounding box, and picks the unit of
:data:`UNITS` that makes it closest to 1.5 m (standing, crouching and bowing
captures of adults measure 1.3-1.7 m). The up axis is
:func:`usdanim.motion.orient.detect_orientation` on the same frames. Motions are
:class:`usdanim.skeleton.Motion`; lengths in the motion's own units unless named.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from usdanim.skeleton import Motion, Skeleton

__all__ = [
    "UNITS",
    "guess_units",
    "detect_up",
    "tallest_axis",
    "scaled",
    "z_up_to_y_up",
    "without_root_travel",
]

log = logging.getLogger(__name__)

#: Metres per unit. ``cmu`` is the CMU ASF length unit (inches / 0.45), which
#: the cgspeed BVH conversions of the CMU database keep.
UNITS: dict[str, float] = {
    "mm": 0.001,
    "cm": 0.01,
    "in": 0.0254,
    "cmu": 0.0254 / 0.45,
    "ft": 0.3048,
    "m": 1.0,
}
# The median pose size of adult captures (a little under body height).
_TYPICAL_SIZE_M = 1.5
# Z-up → Y-up as a column-vector rotation: -90° about X, (x, y, z) → (x, z, -y).
_Z_TO_Y = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _sampled_positions(motion: Motion) -> np.ndarray:
    """(f, J, 3) world joint positions at up to 50 evenly spread frames."""
    frames = np.unique(np.linspace(0, motion.n_frames - 1, min(motion.n_frames, 50)).astype(int))
    sub = Motion(motion.skeleton, motion.rotations[frames], motion.translations[frames], 1.0)
    return sub.world_matrices()[..., 3, :3]


def guess_units(motion: Motion, *, name: str = "motion") -> tuple[str, float]:
    """Guess the length unit of ``motion`` from the figure's size (see the module notes).

    Returns the unit name and the estimated height in the motion's units.
    """
    points = _sampled_positions(motion)
    sides = points.max(axis=1) - points.min(axis=1)
    height = float(np.median(sides.max(axis=1)))
    if not height > 0:
        log.warning("%s: the figure has no size; assuming centimetres", name)
        return "cm", height
    unit = min(UNITS, key=lambda u: abs(math.log(height * UNITS[u] / _TYPICAL_SIZE_M)))
    log.info(
        "%s: figure about %.4g units tall; guessing units '%s' (%.2f m); "
        "pass --units or --scale to choose",
        name,
        height,
        unit,
        height * UNITS[unit],
    )
    return unit, height


def tallest_axis(motion: Motion) -> int:
    """0, 1 or 2: the axis along which the figure's median bounding box is longest."""
    points = _sampled_positions(motion)
    return int(np.argmax(np.median(points.max(axis=1) - points.min(axis=1), axis=0)))


def detect_up(motion: Motion, *, name: str = "motion") -> str:
    """``"y"`` or ``"z"``: the capture's up axis, detected as ``usdanim animate`` does.

    :func:`usdanim.motion.orient.detect_orientation` on (up to 50 of) the frames: the
    median feet-to-head direction of the joints :func:`usdanim.motion.joint_map.joint_roles`
    names, else the axis the figure is tallest along. Logged at info level (``-v``); an
    up axis other than +y or +z is reported and taken as y (bvh2usd converts Z-up only).
    """
    from usdanim.motion.joint_map import joint_roles
    from usdanim.motion.orient import detect_orientation

    positions = _sampled_positions(motion)
    index = {n: i for i, n in enumerate(motion.skeleton.names)}
    roles = {role: index[joint] for joint, role in joint_roles(motion.skeleton).items()}
    up, _ = detect_orientation(positions, roles, "auto", "+x")
    how = "feet to head" if "head" in roles else "the tallest axis"
    if up not in ("+y", "+z"):
        log.warning(
            "%s: the capture's up axis looks like %s (%s); bvh2usd converts Y-up and Z-up "
            "captures only, so it is kept as Y-up; pass --up y or --up z to say which",
            name,
            up,
            how,
        )
        return "y"
    log.info("%s: up axis %s detected (%s); --up y or --up z overrides", name, up[1], how)
    return up[1]


def scaled(motion: Motion, factor: float) -> Motion:
    """``motion`` with every length (rest offsets, translations) times ``factor``."""
    rest = motion.skeleton.rest_local.copy()
    rest[:, 3, :3] *= factor
    skel = Skeleton(motion.skeleton.names, motion.skeleton.parents, rest)
    return Motion(skel, motion.rotations, motion.translations * factor, motion.frame_time)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) xyzw quaternions (a then b in column convention: a·b)."""
    from scipy.spatial.transform import Rotation

    shape = np.broadcast_shapes(a.shape, b.shape)
    ra = Rotation.from_quat(np.broadcast_to(a, shape).reshape(-1, 4))
    rb = Rotation.from_quat(np.broadcast_to(b, shape).reshape(-1, 4))
    return (ra * rb).as_quat().reshape(shape)


def z_up_to_y_up(motion: Motion) -> Motion:
    """Rotate the whole figure from Z-up to Y-up (−90° about X) by changing its root joints."""
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(_Z_TO_Y).as_quat()
    roots = np.flatnonzero(motion.skeleton.parents < 0)
    rot = motion.rotations.copy()
    tra = motion.translations.copy()
    rot[:, roots] = _quat_mul(q, rot[:, roots])
    tra[:, roots] = tra[:, roots] @ _Z_TO_Y.T
    rest = motion.skeleton.rest_local.copy()
    row = np.eye(4)
    row[:3, :3] = _Z_TO_Y.T  # row-vector form of the same rotation
    rest[roots] = rest[roots] @ row
    skel = Skeleton(motion.skeleton.names, motion.skeleton.parents, rest)
    return Motion(skel, rot, tra, motion.frame_time)


def without_root_travel(motion: Motion) -> Motion:
    """``motion`` in place: every root loses the first root's horizontal (X, Z) travel
    since the first frame; heights (Y) and rotations are kept. Y up."""
    roots = np.flatnonzero(motion.skeleton.parents < 0)
    tra = motion.translations.copy()
    travel = tra[:, roots[0], :] - tra[0, roots[0], :]
    travel[:, 1] = 0.0  # keep the height
    tra[:, roots] -= travel[:, None, :]
    return Motion(motion.skeleton, motion.rotations, tra, motion.frame_time)
