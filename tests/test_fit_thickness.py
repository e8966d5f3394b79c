"""Thickness adjustment (usdanim.fit.body.thickness) on analytic cylinders."""

from __future__ import annotations

import numpy as np
import pytest

from usdanim.fit.body.thickness import adjust_depth, bone_distances, thickness_ratios


def _cylinder(radius: float, length: float, z0: float, x0: float = 0.0, n_ring=24, n_len=20):
    """Points of a cylinder around the x axis at depth z0, from x0 to x0 + length."""
    t = np.linspace(0, 2 * np.pi, n_ring, endpoint=False)
    x = np.linspace(x0, x0 + length, n_len)
    gx, gt = np.meshgrid(x, t)
    return np.stack([gx.ravel(), radius * np.cos(gt.ravel()), z0 + radius * np.sin(gt.ravel())], 1)


@pytest.mark.parametrize("k", [1.5, 0.7, 2.0])
def test_cylinder_widened_by_k_gets_ratio_k_and_depth_offsets_scaled_by_k(k):
    r, z0 = 0.1, 0.3
    pts = _cylinder(r, 1.0, z0)
    joints = np.array([[0.0, 0.0, z0], [1.0, 0.0, z0]])
    parents = np.array([-1, 0])
    idx = np.zeros((len(pts), 1), dtype=int)
    w = np.ones((len(pts), 1))
    # silhouette seen down -z: the two rim lines y = +-r
    sil = np.flatnonzero(np.isclose(np.abs(pts[:, 1]), r))
    assert len(sil) == 40
    d0 = bone_distances(pts[sil], sil, joints, parents, idx, w)
    assert d0[0] == pytest.approx(r) and np.isnan(d0[1])  # the leaf has no weights
    widened = pts[:, :2] * [1.0, k]  # the 2D fit: k times wider about the bone
    d1 = bone_distances(widened[sil], sil, joints, parents, idx, w)
    assert d1[0] == pytest.approx(k * r)
    th = thickness_ratios(d0, d1, parents, min_distance=1e-6)
    assert th.ratio.tolist() == pytest.approx([k, k])  # the leaf inherits
    assert th.measured.tolist() == [True, False]
    new_pts, new_joints = adjust_depth(pts, widened, joints, joints[:, :2], parents, idx, w,
                                       th.ratio)  # fmt: skip
    np.testing.assert_allclose(new_pts[:, 2] - z0, k * (pts[:, 2] - z0), atol=1e-12)
    # the result is the cylinder of radius k r around the same bone
    np.testing.assert_allclose(np.hypot(new_pts[:, 1], new_pts[:, 2] - z0), k * r, atol=1e-12)
    np.testing.assert_allclose(new_joints, joints, atol=1e-12)  # bone in the depth plane


def test_blended_weights_scale_by_the_weighted_ratio():
    z0 = -0.2
    pts = _cylinder(0.1, 2.0, z0, x0=0.0)
    joints = np.array([[0.0, 0.0, z0], [1.0, 0.0, z0], [2.0, 0.0, z0]])
    parents = np.array([-1, 0, 1])
    wb = np.clip(pts[:, 0] - 0.5, 0, 1)  # 0 -> 1 across x in [0.5, 1.5]
    idx = np.stack([np.zeros(len(pts), int), np.ones(len(pts), int)], 1)
    w = np.stack([1 - wb, wb], 1)
    ratio = np.array([1.5, 0.8, 0.8])
    new_pts, _ = adjust_depth(pts, pts[:, :2], joints, joints[:, :2], parents, idx, w, ratio)
    expected = (1 - wb) * 1.5 + wb * 0.8  # equation (3)
    np.testing.assert_allclose(new_pts[:, 2] - z0, expected * (pts[:, 2] - z0), atol=1e-12)


def test_joint_depths_scale_by_their_own_ratio_about_the_root():
    joints = np.array([[0, 0, 0.5], [0, 1, 0.9], [0, 2, 0.1]], float)
    parents = np.array([-1, 0, 1])
    pts = np.zeros((0, 3))
    empty = np.zeros((0, 1))
    _, new = adjust_depth(pts, pts[:, :2], joints, joints[:, :2], parents, empty.astype(int),
                          empty, np.array([2.0, 1.5, 0.5]))  # fmt: skip
    np.testing.assert_allclose(new[:, 2], [0.5, 0.5 + 1.5 * 0.4, 0.5 + 0.5 * -0.4])


def test_vertices_follow_their_bone_when_the_bone_moves_in_depth():
    z0 = 0.0
    pts = _cylinder(0.1, 1.0, z0, x0=1.0)  # around the bone from joint 1 to joint 2
    joints = np.array([[0, 0, 0.0], [1, 0, 0.4], [2, 0, 0.4]], float)
    parents = np.array([-1, 0, 1])
    idx = np.ones((len(pts), 1), dtype=int)
    w = np.ones((len(pts), 1))
    pts[:, 2] += 0.4  # the cylinder sits on its bone
    ratio = np.array([1.0, 2.0, 2.0])
    new_pts, new_j = adjust_depth(pts, pts[:, :2], joints, joints[:, :2], parents, idx, w, ratio)
    assert new_j[1:, 2].tolist() == pytest.approx([0.8, 0.8])
    # offsets from the (moved) bone doubled
    np.testing.assert_allclose(new_pts[:, 2] - 0.8, 2 * (pts[:, 2] - 0.4), atol=1e-12)


def test_guards_small_or_missing_distances_and_clamp():
    parents = np.array([-1, 0, 1, 1])
    before = np.array([0.1, 1e-9, np.nan, 0.1])
    after = np.array([0.2, 0.5, 0.3, 10.0])
    th = thickness_ratios(before, after, parents, min_distance=1e-4)
    assert th.measured.tolist() == [True, False, False, True]
    assert th.ratio.tolist() == pytest.approx([2.0, 2.0, 2.0, 4.0])  # inherited; clamped
