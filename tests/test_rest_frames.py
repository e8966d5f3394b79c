"""Facing from the whole take, and leading calibration frames dropped (issue 13, item 3).

The capture is made here: the procedural walk (facing +z), turned 163° about
the vertical on every frame, with a T pose (all channels zero, facing +z)
put before it as frame 0, as in the Perfume captures. The written stage is
read back by OpenUSD (``UsdSkel`` joint world transforms, tests/usdskel_eval.py):
the character faces the camera (+z, the thighs' left-right line × up) on
most frames and does not pop at its first frame.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SHARED_BVHS
from pxr import Usd
from scipy.spatial.transform import Rotation
from usdskel_eval import joint_names, skeleton_query, world_positions

from usdanim.app.animate import AnimateOptions, animate
from usdanim.bvh.writer import motion_to_bvh, write_bvh
from usdanim.motion.rest_frames import leading_rest_frames
from usdanim.motion.walk import walk
from usdanim.skeleton import Motion

TURN_DEG = 163.0


def turned_capture(path, *, rest_frames: int = 1, turn: float = TURN_DEG) -> None:
    """The walk turned by ``turn`` degrees about +y, after ``rest_frames`` T-pose frames."""
    motion = walk(cycles=3)
    q = Rotation.from_euler("y", turn, degrees=True)
    rotations = motion.rotations.copy()
    translations = motion.translations.copy()
    rotations[:, 0] = (q * Rotation.from_quat(rotations[:, 0])).as_quat()
    translations[:, 0] = q.apply(translations[:, 0])
    rest_r = np.tile([0.0, 0.0, 0.0, 1.0], (rest_frames, motion.skeleton.n_joints, 1))
    rest_t = np.repeat(motion.skeleton.rest_local[None, :, 3, :3], rest_frames, axis=0)
    out = Motion(
        motion.skeleton,
        np.concatenate([rest_r, rotations]),
        np.concatenate([rest_t, translations]),
        motion.frame_time,
    )
    write_bvh(motion_to_bvh(out), path)


def facing_and_moves(stage_path):
    """(F,) z of the unit forward direction and (F-1,) mean joint moves, from OpenUSD."""
    stage = Usd.Stage.Open(str(stage_path))
    query = skeleton_query(stage)
    names = joint_names(stage, query)
    times = np.arange(stage.GetStartTimeCode(), stage.GetEndTimeCode() + 0.5)
    p = world_positions(query, times)
    left = p[:, names.index("LeftUpLeg")] - p[:, names.index("RightUpLeg")]
    forward = np.cross(left, [0.0, 1.0, 0.0])
    forward /= np.linalg.norm(forward, axis=1, keepdims=True)
    moves = np.linalg.norm(np.diff(p, axis=0), axis=-1).mean(axis=1)
    return forward[:, 2], moves, times


@pytest.mark.parametrize("rest_frames", [1, 3])
def test_turned_take_faces_the_camera_and_does_not_pop(builtin_stage, tmp_path, rest_frames):
    bvh = tmp_path / "turned.bvh"
    turned_capture(bvh, rest_frames=rest_frames)
    out = animate(builtin_stage, [bvh], tmp_path / "out.usda").outputs[0]
    facing_z, moves, times = facing_and_moves(out)
    share = float((facing_z > 0).mean())
    pop = moves[0] / np.median(moves)
    print(f"faces the camera on {share:.0%} of frames; first move {pop:.2f}x the median")
    assert share >= 0.6
    assert moves[0] <= 5 * np.median(moves)
    assert times[0] == rest_frames  # the clip starts after the calibration frames (file timing)


def test_keep_rest_frames_keeps_them(builtin_stage, tmp_path):
    bvh = tmp_path / "turned.bvh"
    turned_capture(bvh)
    options = AnimateOptions(keep_rest_frames=True)
    out = animate(builtin_stage, [bvh], tmp_path / "kept.usda", options).outputs[0]
    facing_z, moves, times = facing_and_moves(out)
    assert times[0] == 0
    assert moves[0] > 5 * np.median(moves)  # the pop is there, as asked
    assert (facing_z[1:] > 0).mean() >= 0.6  # and the take still faces the camera


def test_cli_reports_dropped_frames_with_verbose(builtin_stage, tmp_path, run_cli):
    bvh = tmp_path / "turned.bvh"
    turned_capture(bvh, rest_frames=2)
    result = run_cli("animate", builtin_stage, "--bvh", bvh, "-o", tmp_path / "v.usda", "-v")
    assert result.code == 0, result.err
    assert "dropped 2 leading calibration frames" in result.err
    result = run_cli(
        "animate", builtin_stage, "--bvh", bvh, "-o", tmp_path / "k.usda", "--keep-rest-frames"
    )
    assert result.code == 0, result.err
    stage = Usd.Stage.Open(str(tmp_path / "k.usda"))
    assert stage.GetStartTimeCode() == 0


def test_plain_walk_has_no_rest_frames():
    from usdanim.motion.quat import forward_kinematics

    for turn in (0.0, 90.0, 163.0):
        motion = walk(cycles=2)
        _, p = forward_kinematics(motion.rotations, motion.translations, motion.skeleton.parents)
        assert leading_rest_frames(p, motion.frame_time) == 0, turn


def test_shared_captures_rest_frames(shared_data):
    """The shared captures: only CMU's cgspeed walk starts with a calibration T pose (frame 0)."""
    from usdanim.bvh import read_bvh
    from usdanim.motion.quat import forward_kinematics

    found = {}
    for name in SHARED_BVHS:
        m = read_bvh(shared_data / "bvh" / name).to_motion()
        _, p = forward_kinematics(m.rotations, m.translations, m.skeleton.parents)
        found[name] = leading_rest_frames(p, m.frame_time)
    print(found)
    assert found == {n: (1 if n.startswith("cmu_") else 0) for n in SHARED_BVHS}
