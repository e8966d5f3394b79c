"""Skeleton fitting by barycentric coordinates (usdanim.fit.body.skeleton_fit)."""

from __future__ import annotations

import numpy as np
import pytest

from usdanim.fit.body.skeleton_fit import apply_binding, bind_joints, dominant_joints


def _grid(n: int, z: float, flip: bool):
    """(n+1)^2 points on [0, 1]^2 at depth z, and its triangles (facing +z unless flip)."""
    u = np.linspace(0, 1, n + 1)
    gx, gy = np.meshgrid(u, u)
    pts = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)], 1)
    faces = []
    for r in range(n):
        for c in range(n):
            a = r * (n + 1) + c
            b, d, e = a + 1, a + n + 1, a + n + 2
            faces += [[a, b, e], [a, e, d]]
    f = np.array(faces)
    return pts, (f[:, ::-1] if flip else f)


@pytest.fixture
def two_sheets():
    """A front sheet at z=+1 skinned to joint 1 and a back sheet at z=-1 skinned to joint 2."""
    front, ff = _grid(6, 1.0, False)
    back, bf = _grid(6, -1.0, True)
    pts = np.vstack([front, back])
    faces = np.vstack([ff, bf + len(front)])
    idx = np.r_[np.full(len(front), 1), np.full(len(back), 2)][:, None]
    w = np.ones((len(pts), 1))
    parents = np.array([-1, 0, 0, 1])
    return pts, faces, idx, w, parents


def test_choice_prefers_the_joints_bone_then_the_nearest_in_depth(two_sheets):
    pts, faces, idx, w, parents = two_sheets
    n_front = 49
    joints = np.array(
        [
            [0.31, 0.42, 0.0],  # 0: root, no sheet is its bone -> nearest in depth (tie: first)
            [0.55, 0.27, -0.9],  # 1: near the back sheet, but the front sheet is its bone
            [0.55, 0.27, 0.9],  # 2: near the front sheet, but the back sheet is its bone
            [0.72, 0.61, -0.95],  # 3: child of 1: the front sheet (its parent's bone) wins
        ]
    )
    b = bind_joints(pts, faces, joints, parents, idx, w)
    assert b.inside.all()
    on_front = faces[b.triangles].max(axis=1) < n_front
    assert on_front.tolist()[1:] == [True, False, True]
    assert b.belongs.tolist()[1:] == [True, True, True]
    np.testing.assert_allclose(b.barycentric.sum(axis=1), 1.0)
    # the coordinates reproduce the joints' projections
    np.testing.assert_allclose(apply_binding(b, faces, pts), joints[:, :2], atol=1e-12)


def test_nearest_in_depth_among_the_bones_triangles():
    front, ff = _grid(4, 1.0, False)
    mid, mf = _grid(4, 0.2, False)
    pts = np.vstack([front, mid])
    faces = np.vstack([ff, mf + len(front)])
    idx = np.zeros((len(pts), 1), dtype=int)
    w = np.ones((len(pts), 1))
    b = bind_joints(pts, faces, np.array([[0.4, 0.6, 0.3]]), np.array([-1]), idx, w)
    assert faces[b.triangles[0]].min() >= len(front)  # z=0.2 sheet: 0.1 away, not 0.7


def test_joints_follow_an_affine_map_of_the_mesh_exactly(two_sheets):
    pts, faces, idx, w, parents = two_sheets
    rng = np.random.default_rng(1)
    joints = np.c_[rng.uniform(0.05, 0.95, (4, 2)), rng.uniform(-1, 1, 4)]
    joints = np.vstack([joints, [[1.3, 0.5, 0.0]]])  # outside the mesh: fallback
    parents = np.r_[parents, 0]
    b = bind_joints(pts, faces, joints, parents, idx, w)
    assert b.inside.tolist() == [True] * 4 + [False]
    a = np.array([[1.7, 0.4], [-0.3, 0.8]])
    t = np.array([3.0, -2.0])
    moved = pts[:, :2] @ a.T + t
    np.testing.assert_allclose(
        apply_binding(b, faces, moved), joints[:, :2] @ a.T + t, atol=1e-12, rtol=0
    )


def test_dominant_joint_sums_weights_over_the_triangle():
    faces = np.array([[0, 1, 2]])
    idx = np.array([[0, 1], [1, 2], [2, 0]])
    w = np.array([[0.6, 0.4], [0.3, 0.7], [0.5, 0.5]])
    # sums: joint 0: 0.6 + 0.5 = 1.1, joint 1: 0.4 + 0.3 = 0.7, joint 2: 0.7 + 0.5 = 1.2
    assert dominant_joints(faces, idx, w, 3).tolist() == [2]


def test_joint_in_a_fitted_mesh_follows_the_fit():
    from fit_shapes import ellipsoid

    from usdanim.fit.body.silhouette import outer_silhouette_loop
    from usdanim.fit.body.skin import prepare_skin_fit

    v, f = ellipsoid()
    idx = np.zeros((len(v), 1), dtype=int)
    w = np.ones((len(v), 1))
    joints = np.array([[0.05, 0.1, 0.0], [0.1, -0.3, 0.05]])
    b = bind_joints(v, f, joints, np.array([-1, 0]), idx, w)
    loop = outer_silhouette_loop(v, f)
    fit = prepare_skin_fit(v, f, loop)
    sim = 1.3 * np.array([[np.cos(0.2), -np.sin(0.2)], [np.sin(0.2), np.cos(0.2)]])
    out = fit.solve(v[loop, :2] @ sim.T + [0.4, 0.0])
    np.testing.assert_allclose(
        apply_binding(b, f, out), joints[:, :2] @ sim.T + [0.4, 0.0], atol=1e-9
    )
