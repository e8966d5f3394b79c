"""A procedural walk: our own sinusoidal gait on a CMU-named skeleton (no mocap data).

The skeleton has the 31 joints of the CMU (cgspeed / MotionBuilder) BVH
conversions: Hips, LHipJoint, LeftUpLeg, LeftLeg, LeftFoot, LeftToeBase,
LowerBack, Spine, Spine1, Neck, Neck1, Head, LeftShoulder (clavicle), LeftArm,
LeftForeArm, LeftHand, LeftFingerBase, LeftHandIndex1, LThumb and the right
side (RHipJoint, …, RThumb), plus End Site tips named ``<Joint>_end``.

Frame and units: **centimetres** (``units="m"`` for metres), y up, the
character facing and walking towards +z, its left side on +x. The rest pose
is a T-pose standing on y = 0 (all channels zero); the motion lowers the arms.

The gait, per cycle phase φ = 2π·t/T (left leg φ, right leg φ + π): hip flexion
4° + 17°·sin φ, a knee bump of up to 60° in swing, the ankle keeping the foot
near flat, pelvis yaw and roll, spine counter-rotation, and arms swinging
opposite the legs (the left arm forward with the right leg). The hips' height
is set every frame so that the lowest point of the feet touches y = 0, and
their forward motion follows the supporting foot (smoothed to four harmonics,
so it slides by under 3 cm). The hip joints (LHipJoint, RHipJoint) undo the
pelvis rotation so the legs swing in the walking direction. A motion of whole
cycles loops: the pose after the last frame is the first frame's.
"""

from __future__ import annotations

import numpy as np

from usdanim.bvh.model import euler_to_quat
from usdanim.skeleton import Motion, Skeleton, compose, local_to_world

__all__ = ["WALK_JOINTS", "walk_skeleton", "walk"]

# (name, parent, rest offset in cm); End Site tips are "<parent>_end".
_LAYOUT: tuple[tuple[str, str | None, tuple[float, float, float]], ...] = (
    ("Hips", None, (0.0, 95.0, 0.0)),
    ("LHipJoint", "Hips", (0.0, 0.0, 0.0)),
    ("LeftUpLeg", "LHipJoint", (9.0, -6.0, 0.0)),
    ("LeftLeg", "LeftUpLeg", (0.0, -42.0, 0.0)),
    ("LeftFoot", "LeftLeg", (0.0, -39.0, 0.0)),
    ("LeftToeBase", "LeftFoot", (0.0, -6.0, 13.0)),
    ("LeftToeBase_end", "LeftToeBase", (0.0, -2.0, 6.0)),
    ("RHipJoint", "Hips", (0.0, 0.0, 0.0)),
    ("RightUpLeg", "RHipJoint", (-9.0, -6.0, 0.0)),
    ("RightLeg", "RightUpLeg", (0.0, -42.0, 0.0)),
    ("RightFoot", "RightLeg", (0.0, -39.0, 0.0)),
    ("RightToeBase", "RightFoot", (0.0, -6.0, 13.0)),
    ("RightToeBase_end", "RightToeBase", (0.0, -2.0, 6.0)),
    ("LowerBack", "Hips", (0.0, 2.0, -1.0)),
    ("Spine", "LowerBack", (0.0, 11.0, 0.0)),
    ("Spine1", "Spine", (0.0, 11.0, 0.5)),
    ("Neck", "Spine1", (0.0, 25.0, -1.0)),
    ("Neck1", "Neck", (0.0, 6.0, 1.0)),
    ("Head", "Neck1", (0.0, 7.0, 1.0)),
    ("Head_end", "Head", (0.0, 18.0, 0.0)),
    ("LeftShoulder", "Spine1", (2.0, 21.0, 0.0)),
    ("LeftArm", "LeftShoulder", (15.0, 0.0, 0.0)),
    ("LeftForeArm", "LeftArm", (28.0, 0.0, 0.0)),
    ("LeftHand", "LeftForeArm", (25.0, 0.0, 0.0)),
    ("LeftFingerBase", "LeftHand", (4.0, 0.0, 0.0)),
    ("LeftHandIndex1", "LeftFingerBase", (4.0, 0.0, 0.0)),
    ("LeftHandIndex1_end", "LeftHandIndex1", (3.0, 0.0, 0.0)),
    ("LThumb", "LeftHand", (2.0, 0.0, 3.0)),
    ("LThumb_end", "LThumb", (3.0, 0.0, 2.0)),
    ("RightShoulder", "Spine1", (-2.0, 21.0, 0.0)),
    ("RightArm", "RightShoulder", (-15.0, 0.0, 0.0)),
    ("RightForeArm", "RightArm", (-28.0, 0.0, 0.0)),
    ("RightHand", "RightForeArm", (-25.0, 0.0, 0.0)),
    ("RightFingerBase", "RightHand", (-4.0, 0.0, 0.0)),
    ("RightHandIndex1", "RightFingerBase", (-4.0, 0.0, 0.0)),
    ("RightHandIndex1_end", "RightHandIndex1", (-3.0, 0.0, 0.0)),
    ("RThumb", "RightHand", (-2.0, 0.0, 3.0)),
    ("RThumb_end", "RThumb", (-3.0, 0.0, 2.0)),
)

WALK_JOINTS: tuple[str, ...] = tuple(n for n, _, _ in _LAYOUT if not n.endswith("_end"))
_UNITS = {"cm": 1.0, "m": 0.01}
# Heel and sole points in each foot's frame (cm), for ground contact.
_HEEL = (0.0, -8.0, -4.0)


def walk_skeleton(*, units: str = "cm") -> Skeleton:
    """The walk's skeleton: 31 CMU-named joints + 7 End Site tips, T-pose rest."""
    scale = _scale(units)
    names = [n for n, _, _ in _LAYOUT]
    parents = [-1 if p is None else names.index(p) for _, p, _ in _LAYOUT]
    q = np.tile([0.0, 0.0, 0.0, 1.0], (len(names), 1))
    return Skeleton(
        tuple(names), np.array(parents), compose(q, np.array([o for *_, o in _LAYOUT]) * scale)
    )


def _scale(units: str) -> float:
    if units not in _UNITS:
        raise ValueError(f"units must be one of {sorted(_UNITS)}")
    return _UNITS[units]


def walk(
    *,
    cycles: int = 3,
    frames_per_cycle: int = 36,
    fps: float = 30.0,
    root_motion: bool = True,
    units: str = "cm",
) -> Motion:
    """A walk of ``cycles`` whole gait cycles (default 3 × 1.2 s = 3.6 s at 30 fps).

    Parameters
    ----------
    cycles, frames_per_cycle, fps
        Length: ``cycles * frames_per_cycle`` frames at ``fps``.
    root_motion
        Walk forward along +z; False walks in place (the hips keep z = 0).
    units
        ``"cm"`` (default, as most BVH files) or ``"m"``.

    Returns
    -------
    Motion
        On :func:`walk_skeleton`; deterministic (no randomness).
    """
    if cycles < 1 or frames_per_cycle < 4 or not fps > 0:
        raise ValueError("need cycles >= 1, frames_per_cycle >= 4 and fps > 0")
    skel = walk_skeleton(units="cm")
    n_frames = cycles * frames_per_cycle
    phase = 2 * np.pi * np.arange(n_frames) / frames_per_cycle
    sway = 1.5 * np.cos(phase)  # hips over the supporting leg, cm
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (n_frames, skel.n_joints, 1))
    for name, (order, angles) in _angles(phase, sway).items():
        rot[:, skel.index(name)] = euler_to_quat(angles, order)
    # The hip joints undo the pelvis rotation, so the legs swing in the walking frame.
    hips = rot[:, 0]
    for name in ("LHipJoint", "RHipJoint"):
        rot[:, skel.index(name)] = hips * [-1.0, -1.0, -1.0, 1.0]
    tra = np.broadcast_to(skel.rest_local[:, 3, :3], (n_frames, skel.n_joints, 3)).copy()
    tra[:, 0] = 0.0
    tra[:, 0, 0] = sway

    # Ground contact and no-slide root motion from the pose with the hips at the origin.
    world = local_to_world(compose(rot, tra), skel.parents)
    feet = []
    for foot, toe, tip in (
        ("LeftFoot", "LeftToeBase", "LeftToeBase_end"),
        ("RightFoot", "RightToeBase", "RightToeBase_end"),
    ):
        heel = np.append(_HEEL, 1.0) @ world[:, skel.index(foot)]
        feet.append(
            np.stack(
                [heel[:, :3], world[:, skel.index(toe), 3, :3], world[:, skel.index(tip), 3, :3]],
                axis=1,
            )
        )
    points = np.concatenate(feet, axis=1)  # (F, 6, 3): heel, toe, tip of left then right
    lowest = np.argmin(points[..., 1], axis=1)
    tra[:, 0, 1] = -points[np.arange(n_frames), lowest, 1]
    if root_motion:
        step = _cycle_steps(points, lowest, frames_per_cycle)
        tra[:, 0, 2] = np.concatenate([[0.0], np.cumsum(np.tile(step, cycles))[:-1]])
    scale = _scale(units)
    return Motion(walk_skeleton(units=units), rot, tra * scale, 1.0 / fps)


def _cycle_steps(points: np.ndarray, lowest: np.ndarray, frames_per_cycle: int) -> np.ndarray:
    """Forward step of the hips from each frame of the first cycle to the next (cm).

    The step is how far the supporting point moves back relative to the hips;
    its jumps when support passes from one point to another are smoothed by
    keeping the first four harmonics (the cycle's distance, the mean, is kept).
    """
    i = np.arange(frames_per_cycle)
    k = lowest[i]
    step = points[i, k, 2] - points[(i + 1) % frames_per_cycle, k, 2]
    spectrum = np.fft.rfft(step)
    spectrum[5:] = 0.0
    return np.fft.irfft(spectrum, n=frames_per_cycle)


def _bump(phase: np.ndarray, centre: float, power: float) -> np.ndarray:
    """A smooth periodic bump in [0, 1], peaking at ``phase == centre``."""
    return ((1 + np.cos(phase - centre)) / 2) ** power


def _angles(phase: np.ndarray, sway: np.ndarray) -> dict[str, tuple[str, np.ndarray]]:
    """Local rotations per joint: (intrinsic order, (F, 3) Euler angles in degrees)."""
    out: dict[str, tuple[str, np.ndarray]] = {}
    zero = np.zeros_like(phase)

    def zxy(z=zero, x=zero, y=zero):
        return "ZXY", np.stack(np.broadcast_arrays(z, x, y), axis=-1).astype(float)

    # Both legs lean against the sway so the supporting foot stays put.
    lean = -np.degrees(np.arcsin(sway / 87.0))

    for side, p, s in (("Left", phase, 1.0), ("Right", phase + np.pi, -1.0)):
        flex = 4 + 17 * np.sin(p)  # thigh forward, degrees
        knee = 5 + 55 * _bump(p, -0.4, 2.5)  # peaks in early swing, straight at heel strike
        ankle = 0.6 * (flex - knee) + 10 * _bump(p, -1.9, 4)  # near flat, push at toe-off
        out[f"{side}UpLeg"] = zxy(z=lean, x=-flex)
        out[f"{side}Leg"] = zxy(x=knee)
        out[f"{side}Foot"] = zxy(x=ankle)
        out[f"{side}ToeBase"] = zxy(x=-15 * _bump(p, -1.9, 4))
        arm = 14 * np.sin(p + np.pi)  # forward swing, opposite the same-side leg
        out[f"{side}Shoulder"] = zxy(z=s * (-5 + 2 * np.sin(2 * phase)))
        # Swing about the body's x axis after lowering the arm: R = Rx · Rz.
        out[f"{side}Arm"] = "XZY", np.stack([-arm, s * -72 + zero, zero], axis=-1)
        out[f"{side}ForeArm"] = zxy(y=s * -(12 + 8 * (1 + np.sin(p + np.pi)) / 2))
        out[f"{side}Hand"] = zxy(z=s * -5)
    out["Hips"] = zxy(z=3 * np.cos(phase), y=-5 * np.sin(phase), x=2)
    out["LowerBack"] = zxy(y=2 * np.sin(phase))
    out["Spine"] = zxy(y=2 * np.sin(phase))
    out["Spine1"] = zxy(y=2.5 * np.sin(phase), z=-1.5 * np.cos(phase))
    out["Neck"] = zxy(x=-3, y=-1.5 * np.sin(phase))
    out["Head"] = zxy(x=-2 + 1.5 * np.cos(2 * phase), z=-1.5 * np.cos(phase))
    return out
