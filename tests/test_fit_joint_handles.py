"""Given joints in the skin fit: joint anchors (usdanim.fit.body.correspond.joint_anchors)
and the rings themselves (usdanim.fit.body.steps)."""

from __future__ import annotations

import numpy as np

from usdanim.fit.body.correspond import joint_anchors
from usdanim.fit.body.steps import joint_rings


def test_joint_rings_split_weights_between_a_joint_and_its_parent_through_helpers():
    # joints: 0 root, 1 helper on the root, 2 child of the helper, 3 child of 2
    parents = np.array([-1, 0, 1, 2])
    joints = np.array([[0, 0, 0], [0, 0, 0], [0, 1, 0], [0, 2, 0]], dtype=float)
    idx = np.array([[0, 2], [1, 2], [2, 3], [2, 3], [3, 0], [0, 2], [1, 2]])
    wts = np.array([[0.5, 0.5], [0.6, 0.4], [0.5, 0.5], [0.9, 0.1], [1.0, 0.0], [0.2, 0.8],
                    [0.45, 0.55]])  # fmt: skip
    rings, owners = joint_rings(idx, wts, parents, joints, [2, 3, 0])
    # joint 2's parent side is the helper 1 and the root 0 (the helper sits on it):
    # vertices 0 (0.5 / 0.5), 1 (0.6 / 0.4) and 6 split; 5 is 0.2 / 0.8, past 35 / 65
    assert owners == [2]  # joint 3's ring has one vertex (2), fewer than 3; the root none
    assert rings[0].tolist() == [0, 1, 6]


def test_joint_anchors_put_each_side_of_a_ring_beside_the_given_joint():
    # a tall rectangle contour (counter-clockwise), the silhouette the same shape
    # sampled every 0.1; the joint at y = 1 is given at y = 1.5
    h, w = 3.0, 0.4
    side = np.arange(0, h, 0.1)
    loop = np.concatenate([
        np.stack([np.full_like(side, w / 2), side], 1),  # right side, up
        np.stack([np.full_like(side, -w / 2), h - side], 1),  # left side, down
    ])  # fmt: skip
    fine = np.arange(0, h, 0.01)
    contour = np.concatenate([np.stack([np.full_like(fine, w / 2), fine], 1),
                              np.stack([np.full_like(fine, -w / 2), h - fine], 1)])  # fmt: skip
    # the ring at y = 1: right side loop positions 9-11, left side 49-51 (y = 1.1..0.9)
    ring = np.array([9, 10, 11, 49, 50, 51])
    pos, arc = joint_anchors(np.array([0]), np.array([0.0]), contour, loop, [ring],
                             np.array([[0.0, 1.0]]), np.array([[0.0, 1.5]]))  # fmt: skip
    assert pos.tolist() == [0, 10, 50]
    # the contour's arc length at (0.2, 1.5), and at (-0.2, 1.5): up the right side to
    # y = 2.99, across the top to (-0.2, 3.0), down to y = 1.5
    assert np.allclose(arc[1:], [1.5, 2.99 + np.hypot(0.4, 0.01) + 1.5], atol=1e-9)


def test_joint_anchors_out_of_order_are_left_out():
    h, w = 3.0, 0.4
    side = np.arange(0, h, 0.1)
    loop = np.concatenate([np.stack([np.full_like(side, w / 2), side], 1),
                           np.stack([np.full_like(side, -w / 2), h - side], 1)])  # fmt: skip
    contour = loop.copy()
    # anchors at loop positions 20 (right, y = 2.0) and 40 (left, y = 2.0), each on its
    # own place; the ring at position 10 (right, y = 1.0) given at y = 2.5 would land
    # past the first on the contour: out of order, dropped
    arc40 = 2.9 + np.hypot(0.4, 0.1) + 1.0
    pos, arc = joint_anchors(np.array([20, 40]), np.array([2.0, arc40]), contour, loop,
                             [np.array([10])], np.array([[0.2, 1.0]]),
                             np.array([[0.2, 2.5]]))  # fmt: skip
    assert pos.tolist() == [20, 40]
    # given at y = 1.5 it is kept
    pos, arc = joint_anchors(np.array([20, 40]), np.array([2.0, arc40]), contour, loop,
                             [np.array([10])], np.array([[0.2, 1.0]]),
                             np.array([[0.2, 1.5]]))  # fmt: skip
    assert pos.tolist() == [10, 20, 40] and np.isclose(arc[0], 1.5)


def _rectangle_loop():
    h, w = 3.0, 0.4
    side = np.arange(0, h, 0.1)
    loop = np.concatenate([np.stack([np.full_like(side, w / 2), side], 1),
                           np.stack([np.full_like(side, -w / 2), h - side], 1)])  # fmt: skip
    return loop, 2.9 + np.hypot(0.4, 0.1) + 1.0  # the loop, the arc of position 40


def test_a_landmark_far_off_gives_way_to_a_ring_side_a_tie_does_not():
    loop, arc40 = _rectangle_loop()
    # landmarks at loop positions 20 (arc 2.0) and 40; the ring side at position 10
    # (right side, y = 1.0) of a joint on the axis: offset 0.2 (the half-width)
    ring, joint = [np.array([10])], np.array([[0.0, 1.0]])

    def anchors(y_given, displace):
        return joint_anchors(np.array([20, 40]), np.array([2.0, arc40]), loop, loop, ring,
                             joint, np.array([[0.0, y_given]]), displace=displace)  # fmt: skip

    # given at y = 2.5 it lands 0.5 past the landmark at 2.0: 2.5 times its offset
    pos, arc = anchors(2.5, 2.0)
    assert pos.tolist() == [10, 40] and np.allclose(arc, [2.5, arc40])
    for displace in (0.0, 3.0):  # off, or a gap under 3 offsets: the landmark stays
        assert anchors(2.5, displace)[0].tolist() == [20, 40]
    # given at y = 2.2: 0.2 past, one offset - a tie, the landmark stays
    assert anchors(2.2, 2.0)[0].tolist() == [20, 40]


def test_only_landmarks_give_way_not_other_ring_sides():
    loop, arc40 = _rectangle_loop()
    # no landmark between: the first ring's side (position 20, given at y = 2.0) is
    # anchored; the second's (position 10) given at y = 2.8 would cross it: dropped
    pos, arc = joint_anchors(np.array([40]), np.array([arc40]), loop, loop,
                             [np.array([20]), np.array([10])],
                             np.array([[0.0, 2.0], [0.0, 1.0]]),
                             np.array([[0.0, 2.0], [0.0, 2.8]]), displace=2.0)  # fmt: skip
    assert sorted(pos.tolist()) == [20, 40]
