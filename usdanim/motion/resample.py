"""Frame ranges and frame rates of a motion: cut, resample (slerp, lerp), snap rates.

Frame numbers are 0-based; a frame's time code is its frame number unless the
motion is resampled, when time codes are the whole ticks of the new rate
counting from the source's frame 0 (``seconds × fps``). Rates are snapped to
the nearest whole or NTSC rate (23.976, 29.97, 59.94) when within 0.01 %.
"""

from __future__ import annotations

import logging
import math
from dataclasses import replace

import numpy as np

from usdanim import user_values
from usdanim.errors import InputError
from usdanim.skeleton import Motion

__all__ = ["snap_fps", "check_frame_options", "resample", "cut_frames", "resample_to"]

log = logging.getLogger(__name__)

_NTSC = (24000 / 1001, 30000 / 1001, 60000 / 1001)


def snap_fps(fps: float) -> float:
    """``fps`` snapped to a whole or NTSC rate within 0.01 %, else unchanged."""
    for candidate in (float(round(fps)), *_NTSC):
        if candidate > 0 and abs(fps - candidate) <= 1e-4 * candidate:
            return candidate
    return float(fps)


#: Frame rates a motion may be resampled to (:data:`usdanim.user_values.FPS_RANGE`, where the
#: range is justified; the command line and the jobs file check the same).
FPS_RANGE = user_values.FPS_RANGE


def check_frame_options(fps: float | None, start: int | None, end: int | None) -> None:
    """InputError unless ``fps`` is in :data:`FPS_RANGE` and ``start <= end`` are frame
    numbers >= 0."""
    for name, value in (("start", start), ("end", end)):
        if value is not None and (int(value) != value or value < 0):
            raise InputError(f"{name} must be a frame number >= 0, got {value}", element=name)
    if start is not None and end is not None and end < start:
        raise InputError(f"end ({end}) is before start ({start})", element="end")
    low, high = FPS_RANGE
    if fps is not None and not (math.isfinite(fps) and low <= fps <= high):
        raise InputError(f"fps must be between {low:g} and {high:g}, got {fps}", element="fps")


def resample(motion: Motion, times_s: np.ndarray, source_times_s: np.ndarray) -> Motion:
    """Sample ``motion`` (frames at ``source_times_s``) at ``times_s`` seconds.

    Rotations: spherical linear interpolation per joint (scipy ``Slerp``);
    translations: linear. ``times_s`` must lie within the source times.
    The result's ``frame_time`` is ``times_s[1] - times_s[0]`` (or the source's).
    """
    from scipy.spatial.transform import Rotation, Slerp

    src = np.asarray(source_times_s, np.float64)
    dst = np.clip(np.asarray(times_s, np.float64), src[0], src[-1])
    n_joints = motion.skeleton.n_joints
    rot = np.empty((len(dst), n_joints, 4))
    tra = np.empty((len(dst), n_joints, 3))
    for j in range(n_joints):
        if len(src) > 1:
            rot[:, j] = Slerp(src, Rotation.from_quat(motion.rotations[:, j]))(dst).as_quat()
        else:
            rot[:, j] = motion.rotations[0, j]
        for axis in range(3):
            tra[:, j, axis] = np.interp(dst, src, motion.translations[:, j, axis])
    frame_time = float(dst[1] - dst[0]) if len(dst) > 1 else motion.frame_time
    return Motion(motion.skeleton, rot, tra, frame_time)


def cut_frames(
    motion: Motion, start: int | None, end: int | None, *, name: str = "motion"
) -> tuple[Motion, np.ndarray]:
    """Frames ``start``..``end`` (0-based, inclusive; None: the first, the last) of ``motion``.

    Returns the cut motion and its frame numbers (F,) float64. InputError for
    an empty motion or a start past the last frame; an end past it is clamped
    with a warning.
    """
    n = motion.n_frames
    if n == 0:
        raise InputError("the motion has no frames", path=name)
    first = 0 if start is None else int(start)
    last = n - 1 if end is None else int(end)
    if first > n - 1:
        raise InputError(f"start frame {first} is past the last frame ({n - 1})", path=name)
    if last > n - 1:
        log.warning("%s: end frame %d is past the last frame; using %d", name, last, n - 1)
        last = n - 1
    cut = Motion(
        motion.skeleton,
        motion.rotations[first : last + 1],
        motion.translations[first : last + 1],
        motion.frame_time,
    )
    return cut, np.arange(first, last + 1, dtype=np.float64)


def resample_to(
    motion: Motion, frames: np.ndarray, fps: float | None, *, name: str = "motion"
) -> tuple[Motion, np.ndarray, float]:
    """Resample ``motion`` (whose frame numbers are ``frames``) to ``fps`` time codes a second.

    Returns the motion, its time codes and timeCodesPerSecond. Without ``fps``
    (or at the source's own, snapped, rate) the frames are the time codes;
    otherwise the time codes are the whole ticks of ``fps`` inside the source's
    time span (slerp rotations, lerp translations). InputError when that leaves
    fewer than 2 frames of a take of 2 or more (the rate is too low for its length).
    """
    source_fps = snap_fps(1.0 / motion.frame_time)
    if fps is None or math.isclose(snap_fps(fps), source_fps, rel_tol=1e-9):
        return replace(motion, frame_time=1.0 / source_fps), frames, source_fps
    tcps = snap_fps(float(fps))
    src_s = frames / source_fps  # the snapped rate: .0333333 means 1/30
    first = math.ceil(src_s[0] * tcps - 1e-6)
    last = math.floor(src_s[-1] * tcps + 1e-6)
    times = np.arange(first, last + 1, dtype=np.float64)
    if times.size == 0 or (times.size < 2 <= len(frames)):
        span = float(src_s[-1] - src_s[0])
        raise InputError(
            f"resampling {len(frames)} frames ({span:.3g} s) to {tcps:g} fps leaves "
            f"{times.size} frame{'' if times.size == 1 else 's'}; "
            + (f"use a rate of at least {2 / span:.3g} fps" if span > 0 else "keep its rate")
            + " or a longer frame range",
            path=name,
        )
    out = replace(resample(motion, times / tcps, src_s), frame_time=1.0 / tcps)
    log.info(
        "%s: resampled %d frames at %.6g fps to %d at %.6g",
        name, len(frames), source_fps, len(times), tcps,
    )  # fmt: skip
    return out, times, tcps
