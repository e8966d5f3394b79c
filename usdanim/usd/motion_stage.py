"""A stage that plays one motion: SkelRoot → Skeleton → SkelAnimation (bvh2usd's output).

Layout (docs/DESIGN.md, "USD layout")::

    /Character              SkelRoot, kind component, defaultPrim, extent over the motion
        Skeleton            joints (sanitised paths), restTransforms (local),
                            bindTransforms (world rest pose), usdanim:originalJointNames,
                            SkelBindingAPI with skel:animationSource → Motion
            Motion          SkelAnimation: translations, rotations, scales per frame

Stage metadata: upAxis Y, metersPerUnit 1, timeCodesPerSecond = framesPerSecond,
start and end time codes, defaultPrim.
"""

from __future__ import annotations

import numpy as np
from pxr import Usd, Vt

from usdanim.names import ANIMATION_NAME, CHARACTER_PATH, SKELETON_NAME
from usdanim.skeleton import Motion
from usdanim.usd.anim import define_skel_animation, skel_animation_values
from usdanim.usd.geometry import author_skel_root_extent
from usdanim.usd.skel import define_skel_root, define_skeleton
from usdanim.usd.stage import new_stage

__all__ = ["build_motion_stage", "SKELETON_PATH", "ANIMATION_PATH"]

SKELETON_PATH = f"{CHARACTER_PATH}/{SKELETON_NAME}"
ANIMATION_PATH = f"{SKELETON_PATH}/{ANIMATION_NAME}"


def build_motion_stage(
    motion: Motion,
    *,
    times: np.ndarray,
    time_codes_per_second: float,
    extent: np.ndarray | None = None,
    comment: str | None = None,
) -> Usd.Stage:
    """An in-memory Y-up, metre stage playing ``motion``.

    Parameters
    ----------
    motion
        Local joint transforms in metres, Y up (see :mod:`usdanim.app.convert`).
    times
        (F,) time codes of the frames, strictly increasing.
    time_codes_per_second
        Also written as framesPerSecond.
    extent
        (2, 3) min/max corner (metres) covering the motion's joints, or None: with
        UsdSkel's per-frame bounds (which already cover every joint at every frame),
        the SkelRoot's extent at the default time.
    comment
        Written as the root layer's comment (e.g. the source file name).
    """
    times = np.asarray(times, dtype=np.float64)
    box = None if extent is None else np.asarray(extent, dtype=np.float64)
    if times.shape != (motion.n_frames,) or motion.n_frames == 0:
        raise ValueError("times must have one entry per frame (and at least one frame)")
    if box is not None and (
        box.shape != (2, 3) or not np.all(np.isfinite(box)) or np.any(box[0] > box[1])
    ):
        raise ValueError("extent must be a finite (2, 3) min/max box")
    if not time_codes_per_second > 0:
        raise ValueError("time_codes_per_second must be positive")

    stage = new_stage(
        up_axis="Y",
        meters_per_unit=1.0,
        time_codes_per_second=time_codes_per_second,
        start=float(times[0]),
        end=float(times[-1]),
    )
    root = define_skel_root(stage, CHARACTER_PATH)
    stage.SetDefaultPrim(root.GetPrim())
    skel = define_skeleton(stage, SKELETON_PATH, motion.skeleton)
    values = skel_animation_values(motion)
    define_skel_animation(stage, ANIMATION_PATH, motion, times=times, skeleton=skel, values=values)
    # UsdSkel's bound at each frame (what validators compare), the take's box as default
    author_skel_root_extent(root, times, joint_values=values)
    if box is not None:
        extent_attr = root.GetExtentAttr()
        union = np.asarray(extent_attr.Get(), dtype=np.float64)
        both = np.stack([np.minimum(union[0], box[0]), np.maximum(union[1], box[1])])
        extent_attr.Set(Vt.Vec3fArray.FromNumpy(both.astype(np.float32)))
    if comment:
        stage.GetRootLayer().comment = comment
    return stage
