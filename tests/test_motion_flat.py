"""usdanim.motion.flat: a flat character's motion in its picture plane, analytic cases.

A three-joint chain lying along +x in the plane z = 0.5: a motion already in the plane
comes back unchanged; a bone swung towards the camera takes the direction of its
projection at its own length; a bone pointing straight at the camera keeps its drawn
angle to its parent; limbs go in front of the torso by the capture's depth, at most
LAYER_DEPTH.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from usdanim.motion.flat import LAYER_DEPTH, flatten_motion, in_plane_angles
from usdanim.motion.quat import matrix_quats
from usdanim.skeleton import Motion, Skeleton

PLANE = 0.5


def _chain() -> tuple[Skeleton, np.ndarray]:
    """Root at (0, 1, PLANE), then two bones of 0.3 and 0.2 m along +x; bind = rest."""
    local = np.tile(np.eye(4), (3, 1, 1))
    local[0, 3, :3] = (0.0, 1.0, PLANE)
    local[1, 3, :3] = (0.3, 0.0, 0.0)
    local[2, 3, :3] = (0.2, 0.0, 0.0)
    sk = Skeleton(("root", "mid", "tip"), np.array([-1, 0, 1]), local)
    return sk, sk.rest_world()


def _row(rot: Rotation) -> np.ndarray:
    """A row-vector 3x3 (p' = p @ M) of a scipy rotation."""
    return rot.as_matrix().T


def _motion(sk: Skeleton, rotations: list[np.ndarray], root=(0.0, 1.0, PLANE)) -> Motion:
    """One frame: local row-vector rotations per joint, the rest's bone offsets."""
    local = np.array(sk.rest_local)
    for j, r in enumerate(rotations):
        local[j, :3, :3] = r
    local[0, 3, :3] = root
    return Motion(sk, matrix_quats(local[None, :, :3, :3]), local[None, :, 3, :3], 1 / 30)


def test_a_motion_in_the_plane_comes_back_unchanged():
    sk, bind = _chain()
    turns = [_row(Rotation.from_euler("z", a, degrees=True)) for a in (10, 35, -50)]
    motion = _motion(sk, turns, root=(0.2, 0.9, PLANE))
    flat = flatten_motion(motion, bind, PLANE)
    assert np.allclose(flat.world_matrices(), motion.world_matrices(), atol=1e-12)


def test_a_bone_swung_towards_the_camera_takes_its_projection_at_full_length():
    sk, bind = _chain()
    # the mid joint turns 60 degrees about y (its bone swings towards +z) then 30 about z:
    # projected on the plane the bone points at 30 degrees, shortened to cos(60)
    turn = Rotation.from_euler("z", 30, degrees=True) * Rotation.from_euler("y", -60, degrees=True)
    motion = _motion(sk, [np.eye(3), _row(turn), np.eye(3)])
    moved = motion.world_matrices()[0]
    bone3d = moved[2, 3, :3] - moved[1, 3, :3]
    assert bone3d[2] > 0.1  # the capture's bone leaves the plane
    w = flatten_motion(motion, bind, PLANE).world_matrices()[0]
    bone = w[2, 3, :3] - w[1, 3, :3]
    assert np.isclose(np.linalg.norm(bone), 0.2, atol=1e-12)
    assert np.allclose(bone, 0.2 * np.array([np.cos(np.pi / 6), np.sin(np.pi / 6), 0]), atol=1e-9)
    assert np.allclose(w[:, 3, 2], PLANE, atol=1e-12)
    skin = np.linalg.inv(bind) @ w
    assert np.allclose(skin[:, :3, 2], [0, 0, 1], atol=1e-12)  # turns about z only


def test_a_bone_pointing_at_the_camera_keeps_its_drawn_angle_to_its_parent():
    sk, bind = _chain()
    parent = Rotation.from_euler("z", 40, degrees=True)
    # rolled 50 degrees about itself, then swung to point at the camera (+z): its whole
    # rotation's in-plane part is 90 degrees, its bone's projection a point
    at_camera = Rotation.from_euler("y", -90, degrees=True) * Rotation.from_euler(
        "x", 50, degrees=True
    )
    assert np.allclose(at_camera.apply([1, 0, 0]), [0, 0, 1], atol=1e-12)
    motion = _motion(sk, [_row(parent), _row(at_camera), np.eye(3)])
    theta = np.degrees(in_plane_angles(motion.world_matrices(), bind, sk.parents)[0])
    assert np.isclose(theta[0], 40, atol=1e-9)  # the root (one child, in the plane)
    assert np.isclose(theta[1], 40, atol=1e-6)  # seen along itself: the root's angle
    w = flatten_motion(motion, bind, PLANE).world_matrices()[0]
    bone = w[2, 3, :3] - w[1, 3, :3]
    assert np.allclose(bone, 0.2 * np.array([np.cos(np.radians(40)), np.sin(np.radians(40)), 0]))


def test_limbs_are_layered_by_the_capture_depth():
    sk, bind = _chain()
    layers = np.array([0, 1, 1])
    for forward, sign in ((-60, 1), (60, -1)):  # about y: -60 swings +x towards +z
        turn = _row(Rotation.from_euler("y", forward, degrees=True))
        motion = _motion(sk, [np.eye(3), turn, np.eye(3)])
        w = flatten_motion(motion, bind, PLANE, layers).world_matrices()[0]
        z = w[:, 3, 2] - PLANE
        assert z[0] == 0.0
        assert np.isclose(z[1], z[2]) and 0 < sign * z[1] <= LAYER_DEPTH
