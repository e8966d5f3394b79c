"""BVH motion capture files: read, convert to a :class:`~usdanim.skeleton.Motion`, write.

>>> from usdanim.bvh import read_bvh, write_bvh, BvhFile
>>> bvh = read_bvh("samples/walk.bvh")                      # doctest: +SKIP
>>> motion = bvh.to_motion()                                # Skeleton + local transforms
>>> write_bvh(BvhFile.from_motion(motion, rotation_order=bvh.rotation_orders()), "out.bvh")

See :mod:`usdanim.bvh.model` for how channels are interpreted.
"""

from usdanim.bvh.model import (
    CHANNEL_NAMES,
    DEFAULT_ROTATION_ORDER,
    END_SITE_SUFFIX,
    BvhFile,
    BvhJoint,
    euler_to_quat,
    quat_to_euler,
)
from usdanim.bvh.reader import MEMORY_FACTOR, parse_bvh, read_bvh
from usdanim.bvh.writer import format_bvh, motion_to_bvh, write_bvh

__all__ = [
    "CHANNEL_NAMES",
    "DEFAULT_ROTATION_ORDER",
    "END_SITE_SUFFIX",
    "MEMORY_FACTOR",
    "BvhFile",
    "BvhJoint",
    "euler_to_quat",
    "quat_to_euler",
    "read_bvh",
    "parse_bvh",
    "write_bvh",
    "format_bvh",
    "motion_to_bvh",
]
