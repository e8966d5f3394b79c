"""A fitted head is as deep as it is drawn wide (issue 13, item 4: heads are round)."""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

from usdanim.fit.body.thickness import round_head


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


def _head_proportions(path) -> float:
    """Depth over the smaller of width and height of the vertices skinned mostly (>= 0.5)
    to the Head joint, from the stage as OpenUSD reads it."""
    stage = Usd.Stage.Open(str(path))
    body = stage.GetPrimAtPath("/Character/Body")
    points = np.array(UsdGeom.Mesh(body).GetPointsAttr().Get())
    binding = UsdSkel.BindingAPI(body)
    indices = np.array(binding.GetJointIndicesPrimvar().Get()).reshape(len(points), -1)
    weights = np.array(binding.GetJointWeightsPrimvar().Get()).reshape(len(points), -1)
    skeleton = UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton"))
    names = [str(t).split("/")[-1] for t in skeleton.GetJointsAttr().Get()]
    on_head = (weights * (indices == names.index("Head"))).sum(axis=1) >= 0.5
    assert on_head.sum() > 50
    size = min(np.ptp(points[on_head, 0]), np.ptp(points[on_head, 1]))
    return float(np.ptp(points[on_head, 2]) / size)


def test_fitted_head_keeps_the_templates_proportions(fitted_stage):
    """The sample picture fitted (its head drawn at another size than the template's): the
    head's depth changed as much as its drawn size, within 10 %."""
    from conftest import REPO

    fitted = _head_proportions(fitted_stage)
    template = _head_proportions(REPO / "samples" / "template.usda")
    print(f"head depth / drawn size: fitted {fitted:.3f}, template {template:.3f}")
    assert 0.9 <= fitted / template <= 1.1


def test_a_big_drawn_head_gets_deeper():
    rng = np.random.default_rng(4)
    d = rng.standard_normal((300, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    template = d * [0.1, 0.12, 0.1]
    fitted = template * [2.0, 2.0, 1.0]  # drawn twice as big, depth untouched by the fit
    out = round_head(fitted, np.ones(len(d)), template)
    assert np.isclose(np.ptp(out[:, 2]), 2 * np.ptp(template[:, 2]), rtol=1e-12)
    same = round_head(template, np.ones(len(d)), template)
    np.testing.assert_allclose(same, template, atol=1e-15)
