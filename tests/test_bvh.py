"""BVH reading, forward kinematics and writing, against independent references.

References: the figures in ../shared/data/SOURCES.md (counted independently of
our reader), an FK written here from first principles with scipy's Rotation,
and scipy's intrinsic ``from_euler``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from usdanim.bvh import BvhFile, euler_to_quat, format_bvh, parse_bvh, quat_to_euler, read_bvh

# SOURCES.md: file -> (root, joints incl. root, End Sites, rotation orders, fps, frames)
REAL_FILES = {
    "cmu_12_01_walk.bvh": ("Hips", 31, 7, {"ZYX"}, 120, 524),
    "ad_fair1_dab.bvh": ("Hips", 27, 7, {"XYZ", "YXZ"}, 30, 339),
    "ad_rokoko_jesse_dance.bvh": ("Hips", 60, 13, {"YXZ"}, 100, 1007),
    "bvhpython_test_mocapbank.bvh": ("Hips", 19, 5, {"ZXY"}, 30, 455),
    "bandai1_bow_masculinity_001.bvh": ("joint_Root", 22, 5, {"ZXY"}, 30, 70),
}


@pytest.mark.parametrize("name", sorted(REAL_FILES))
def test_real_files_parse_with_the_documented_layout(shared_data, name):
    root, n_joints, n_ends, orders, fps, frames = REAL_FILES[name]
    bvh = read_bvh(shared_data / "bvh" / name)
    assert bvh.joints[0].name == root and bvh.joints[0].parent == -1
    assert len(bvh.joints) == n_joints
    assert sum(len(j.end_sites) for j in bvh.joints) == n_ends
    assert set(bvh.rotation_orders().values()) == orders
    assert bvh.fps == pytest.approx(fps, rel=1e-4)
    assert bvh.frames.shape == (frames, sum(len(j.channels) for j in bvh.joints))
    motion = bvh.to_motion()
    assert motion.skeleton.n_joints == n_joints + n_ends
    assert bvh.to_motion(end_sites=False).skeleton.n_joints == n_joints
