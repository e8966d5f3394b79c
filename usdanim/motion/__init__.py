"""Motion: procedural motions (the sample walk) and, later, retargeting."""

from usdanim.motion.walk import WALK_JOINTS, walk, walk_skeleton

__all__ = ["WALK_JOINTS", "walk", "walk_skeleton"]
