"""2D pose to the picture (usdanim.fit.joints.pose2d): recover a known view-plane pose."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO

from usdanim.fit.joints.pose2d import aim_in_view_plane, pose_template, rotate_about_z
from usdanim.skeleton import compose, local_to_world
from usdanim.skinning import skin_points, skinning_matrices


@pytest.fixture(scope="module")
def template():
    from usdanim.app.template import load_template

    return load_template(REPO / "samples" / "template.usda")


TURNS = {"LeftArm": -40.0, "LeftForeArm": 25.0, "RightArm": 35.0, "LeftUpLeg": 10.0,
         "RightLeg": -15.0, "Spine1": 5.0}  # fmt: skip


def _truth(template):
    """World transforms with the TURNS applied as local rotations about z (degrees)."""
    sk = template.skeleton
    local = np.array(sk.rest_local)
    assert np.allclose(local[:, :3, :3], np.eye(3))  # the built-in rest pose: no rotations
    for name, deg in TURNS.items():
        j = sk.names.index(name)
        half = np.radians(deg) / 2
        local[j] = compose(np.array([0, 0, np.sin(half), np.cos(half)]), local[j, 3, :3])
    return local_to_world(local, sk.parents)


def test_rotate_about_z_turns_about_the_pivot():
    m = rotate_about_z(np.pi / 2, np.array([1.0, 1.0, 0.5]))
    p = np.array([2.0, 1.0, 3.0, 1.0]) @ m
    np.testing.assert_allclose(p[:3], [1.0, 2.0, 3.0], atol=1e-15)


def test_view_plane_pose_is_recovered_from_2d_joints(template):
    truth = _truth(template)
    targets = {j: truth[j, 3, :2] for j in range(template.n_joints)}
    posed = aim_in_view_plane(template.bind_world, template.skeleton.parents, targets)
    np.testing.assert_allclose(posed[:, 3, :3], truth[:, 3, :3], atol=1e-9)
    np.testing.assert_allclose(posed, truth, atol=1e-9)  # rotations too


def test_posed_template_is_skinned_by_lbs(template):
    truth = _truth(template)
    names = template.skeleton.names
    # a COCO-like subset: shoulders, elbows, wrists, hips, knees, ankles, head
    subset = ["LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightForeArm", "RightHand",
              "LeftUpLeg", "LeftLeg", "LeftFoot", "RightUpLeg", "RightLeg", "RightFoot",
              "Head", "Neck"]  # fmt: skip
    targets = {n: truth[names.index(n), 3, :2] for n in subset}
    posed = pose_template(template, targets)
    for n in subset:
        j = names.index(n)
        np.testing.assert_allclose(posed.bind_world[j, 3, :2], targets[n], atol=1e-9)
    expected = skin_points(template.points, template.joint_indices, template.joint_weights,
                           skinning_matrices(template.bind_world, posed.bind_world))  # fmt: skip
    np.testing.assert_allclose(posed.points, expected, atol=1e-12)
    assert np.abs(posed.points - template.points).max() > 0.1  # the arms did move


def test_joint_below_a_given_one_is_not_turned_past_its_childs_target():
    # a chain root - a (given) - b (not given) - c (given) along +y, 1 apart; c's
    # target lies behind b (a drawn neck shorter than the template's a-b bone)
    world = np.tile(np.eye(4), (4, 1, 1))
    world[:, 3, 1] = [0.0, 1.0, 2.0, 3.0]
    parents = np.array([-1, 0, 1, 2])
    targets = {1: np.array([0.0, 1.0]), 3: np.array([0.1, 1.6])}
    kept = aim_in_view_plane(world, parents, targets, max_free_turn=2 * np.pi / 3)
    np.testing.assert_allclose(kept, world, atol=1e-12)  # b stays upright: c above it
    flipped = aim_in_view_plane(world, parents, targets)  # the default turns always
    aim = (targets[3] - [0.0, 2.0]) / np.linalg.norm(targets[3] - [0.0, 2.0])
    np.testing.assert_allclose(flipped[3, 3, :2], [0.0, 2.0] + aim, atol=1e-12)
