"""What bvh2usd keeps of a BVH file on the stage: each joint's Euler rotation order.

``usdanim:bvh:rotationOrders`` (:data:`usdanim.names.ATTR_BVH_ROTATION_ORDERS`): a
string per joint on the Skeleton, in its joint order, read back by usd2bvh.
"""

from __future__ import annotations

from pxr import Sdf, Usd, Vt

from usdanim.names import ATTR_BVH_ROTATION_ORDERS, ATTR_ORIGINAL_JOINT_NAMES
from usdanim.usd.anim import AnimationSource
from usdanim.usd.motion_stage import SKELETON_PATH

__all__ = ["record_rotation_orders", "recorded_rotation_orders"]


def record_rotation_orders(stage: Usd.Stage, orders: dict[str, str]) -> None:
    """Keep each joint's source Euler order (``{original joint name: "ZXY"}``) on the
    Skeleton of a stage built by :func:`usdanim.usd.motion_stage.build_motion_stage`."""
    prim = stage.GetPrimAtPath(SKELETON_PATH)
    names = prim.GetAttribute(ATTR_ORIGINAL_JOINT_NAMES).Get()
    attr = prim.CreateAttribute(ATTR_BVH_ROTATION_ORDERS, Sdf.ValueTypeNames.StringArray,
                                custom=True)  # fmt: skip
    attr.Set(Vt.StringArray([orders.get(str(n), "") for n in names]))


def recorded_rotation_orders(
    stage: Usd.Stage, source: AnimationSource, default: str
) -> list[str] | None:
    """Per-joint orders bvh2usd kept on the Skeleton, in ``source``'s joint order, with
    ``default`` for joints it had none for; None when none (or not one per joint) were kept."""
    attr = stage.GetPrimAtPath(source.skeleton_path).GetAttribute(ATTR_BVH_ROTATION_ORDERS)
    kept = [str(o).upper() for o in attr.Get() or []] if attr and attr.HasAuthoredValue() else []
    if len(kept) != source.motion.skeleton.n_joints:
        return None
    return [o if sorted(o) == ["X", "Y", "Z"] else default for o in kept]
