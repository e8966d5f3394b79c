"""The procedural walk: deterministic, finite, on the ground, alternating feet, loops.

World positions come from an FK written here with scipy's Rotation (column
vectors), not from usdanim's own FK.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from usdanim.bvh import read_bvh
from usdanim.motion import WALK_JOINTS, walk, walk_skeleton

REPO = Path(__file__).resolve().parent.parent
_CMU_NAMES = (
    "Hips LHipJoint LeftUpLeg LeftLeg LeftFoot LeftToeBase RHipJoint RightUpLeg RightLeg "
    "RightFoot RightToeBase LowerBack Spine Spine1 Neck Neck1 Head LeftShoulder LeftArm "
    "LeftForeArm LeftHand LeftFingerBase LeftHandIndex1 LThumb RightShoulder RightArm "
    "RightForeArm RightHand RightFingerBase RightHandIndex1 RThumb"
)
CMU_31 = _CMU_NAMES.split()


def world_positions(motion) -> np.ndarray:
    """(F, J, 3) joint positions: p = R_parent · t + p_parent, R = R_parent · R_local."""
    parents = motion.skeleton.parents
    f, n = motion.rotations.shape[:2]
    pos = np.zeros((f, n, 3))
    rots: list[Rotation] = []
    for j in range(n):
        local = Rotation.from_quat(motion.rotations[:, j])
        p = parents[j]
        if p < 0:
            rots.append(local)
            pos[:, j] = motion.translations[:, j]
        else:
            rots.append(rots[p] * local)
            pos[:, j] = rots[p].apply(np.array(motion.translations[:, j])) + pos[:, p]
    return pos


@pytest.fixture(scope="module")
def two_cycles():
    return walk(cycles=2, frames_per_cycle=36, fps=30.0)


@pytest.fixture(scope="module")
def positions(two_cycles):
    return world_positions(two_cycles)


def test_skeleton_has_the_cmu_names_and_tips():
    skel = walk_skeleton()
    assert list(WALK_JOINTS) == CMU_31
    tips = [n for n in skel.names if n not in CMU_31]
    assert sorted(tips) == sorted(
        f"{p}_end"
        for p in (
            "LeftToeBase",
            "RightToeBase",
            "Head",
            "LeftHandIndex1",
            "RightHandIndex1",
            "LThumb",
            "RThumb",
        )
    )
    rest = walk_skeleton().rest_world()[:, 3, :3]
    assert rest[:, 1].max() == pytest.approx(175.0)  # head tip, cm
    assert rest[:, 1].min() == pytest.approx(0.0)  # toe tips on the floor
    left = rest[skel.index("LeftHand"), 0]
    assert left > 60 and rest[skel.index("RightHand"), 0] == pytest.approx(-left)  # +x is left
    metres = walk_skeleton(units="m").rest_local[:, 3, :3]
    assert np.allclose(metres * 100, skel.rest_local[:, 3, :3])


def test_deterministic_and_finite(two_cycles):
    again = walk(cycles=2, frames_per_cycle=36, fps=30.0)
    assert np.array_equal(again.rotations, two_cycles.rotations)
    assert np.array_equal(again.translations, two_cycles.translations)
    assert np.isfinite(two_cycles.rotations).all() and np.isfinite(two_cycles.translations).all()
    assert np.allclose(np.linalg.norm(two_cycles.rotations, axis=-1), 1.0)
    assert two_cycles.frame_time == pytest.approx(1 / 30)


def test_loops(two_cycles):
    rot, tra = two_cycles.rotations, two_cycles.translations
    assert np.allclose(rot[:36], rot[36:], atol=1e-12)
    assert np.allclose(tra[:36, 1:], tra[36:, 1:], atol=1e-12)
    advance = tra[36:, 0] - tra[:36, 0]
    assert np.allclose(advance, advance[0], atol=1e-9)  # one constant stride per cycle
    assert np.allclose(advance[0, :2], 0.0) and 90 < advance[0, 2] < 160  # cm, forward +z
    in_place = walk(cycles=2, root_motion=False)
    assert np.allclose(in_place.translations[:, 0, 2], 0.0)
    assert np.allclose(in_place.rotations, rot)


def test_on_the_ground_and_feet_alternate(two_cycles, positions):
    names = two_cycles.skeleton.names
    lt, rt = (
        positions[:, names.index("LeftToeBase_end")],
        positions[:, names.index("RightToeBase_end")],
    )
    la, ra = positions[:, names.index("LeftFoot")], positions[:, names.index("RightFoot")]
    lowest = positions[:, :, 1].min(axis=1)
    assert lowest.min() > -1e-6  # nothing below the floor
    # While the heel carries the weight (8 cm below the ankle) no joint is on the floor.
    assert lowest.max() < 3.0 and np.mean(lowest < 1e-6) >= 0.4
    # A foot is down when its toe tip touches or its ankle is at standing height (heel down).
    left_down = (lt[:, 1] < 0.5) | (la[:, 1] < 8.5)
    right_down = (rt[:, 1] < 0.5) | (ra[:, 1] < 8.5)
    assert (left_down & ~right_down).any() and (right_down & ~left_down).any()
    assert (left_down | right_down).all()  # always a foot on the ground
    # Which foot is ahead changes twice per cycle.
    ahead = np.sign(la[:, 2] - ra[:, 2])
    flips = np.count_nonzero(ahead != np.roll(ahead, 1))
    assert flips == 4
    # A supporting toe does not slide more than a few cm.
    for toe, down in ((lt, left_down), (rt, right_down)):
        runs = np.split(toe[:, 2], np.flatnonzero(np.diff(down.astype(int))) + 1)
        flags = np.split(down, np.flatnonzero(np.diff(down.astype(int))) + 1)
        for zs, fl in zip(runs, flags, strict=True):
            if fl[0]:
                assert np.ptp(zs) < 3.0


def test_arms_swing_opposite_the_legs(two_cycles, positions):
    names = two_cycles.skeleton.names
    hips = positions[:, 0, 2]
    for side in ("Left", "Right"):
        hand = positions[:, names.index(f"{side}Hand"), 2] - hips
        foot = positions[:, names.index(f"{side}Foot"), 2] - hips
        assert np.ptp(hand) > 15  # a visible swing, cm
        assert np.corrcoef(hand, foot)[0, 1] < -0.8
        # Hands hang below the shoulders (the T-pose rest lowered).
        assert (positions[:, names.index(f"{side}Hand"), 1] < 100).all()


def test_sample_file_is_what_the_tool_writes_and_reads_back():
    spec = importlib.util.spec_from_file_location(
        "make_sample_walk", REPO / "tools" / "make_sample_walk.py"
    )
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    sample = REPO / "samples" / "walk.bvh"
    assert sample.read_text() == tool.sample_walk_text()
    bvh = read_bvh(sample)
    assert [j.name for j in bvh.joints] == CMU_31 and bvh.n_frames == 108
    assert bvh.fps == pytest.approx(30.0)
    original = world_positions(walk(cycles=3))
    back = world_positions(bvh.to_motion())
    assert np.abs(back - original).max() < 176.0 * 1e-5
