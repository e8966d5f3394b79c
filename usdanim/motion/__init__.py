"""Motion: the procedural sample walk and joint matching for retargeting.

- :mod:`usdanim.motion.walk`: :func:`walk` — a loopable CMU-named walk (centimetres).
- :mod:`usdanim.motion.joint_map`: :func:`map_joints` — source → target joints by role.
"""

from usdanim.motion.joint_map import JointMap, joint_roles, map_joints, read_joint_map_json
from usdanim.motion.walk import WALK_JOINTS, walk, walk_skeleton

__all__ = [
    "WALK_JOINTS",
    "walk",
    "walk_skeleton",
    "JointMap",
    "joint_roles",
    "map_joints",
    "read_joint_map_json",
]
