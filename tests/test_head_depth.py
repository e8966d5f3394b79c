"""A fitted head is as deep as it is drawn wide (issue 13, item 4: heads are round)."""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

from usdanim.fit.thickness import round_head


def test_a_flat_head_becomes_round_and_the_neck_stays():
    rng = np.random.default_rng(3)
    d = rng.standard_normal((400, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    head = d * [0.10, 0.12, 0.03] + [0.0, 1.6, 0.2]  # 0.2 wide, 0.24 high, 0.06 deep
    neck = d[:50] * [0.04, 0.05, 0.04] + [0.0, 1.45, 0.2]
    points = np.concatenate([head, neck])
    weight = np.r_[np.ones(len(head)), np.zeros(len(neck))]
    out = round_head(points, weight)
    assert np.isclose(np.ptp(out[: len(head), 2]), np.ptp(out[: len(head), 0]), rtol=1e-12)
    np.testing.assert_array_equal(out[len(head) :], points[len(head) :])
    np.testing.assert_array_equal(out[:, :2], points[:, :2])
    mid = (points[: len(head), 2].min() + points[: len(head), 2].max()) / 2
    assert abs((out[: len(head), 2].min() + out[: len(head), 2].max()) / 2 - mid) < 1e-12


def test_fitted_head_is_as_deep_as_wide(fitted_stage):
    """On the sample picture's fitted stage, read by OpenUSD: the vertices skinned mostly to
    the Head joint span about as much in depth (z) as the smaller of their width and
    height (x, y)."""
    stage = Usd.Stage.Open(str(fitted_stage))
    body = stage.GetPrimAtPath("/Character/Body")
    points = np.array(UsdGeom.Mesh(body).GetPointsAttr().Get())
    binding = UsdSkel.BindingAPI(body)
    indices = np.array(binding.GetJointIndicesPrimvar().Get()).reshape(len(points), -1)
    weights = np.array(binding.GetJointWeightsPrimvar().Get()).reshape(len(points), -1)
    skeleton = UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton"))
    names = [str(t).split("/")[-1] for t in skeleton.GetJointsAttr().Get()]
    on_head = (weights * (indices == names.index("Head"))).sum(axis=1) >= 0.5
    assert on_head.sum() > 50
    width = min(np.ptp(points[on_head, 0]), np.ptp(points[on_head, 1]))
    depth = np.ptp(points[on_head, 2])
    print(f"head width {width:.4f} m, depth {depth:.4f} m")
    assert 0.85 <= depth / width <= 1.15
