"""Placement similarity (usdanim.fit.joints.place): apply a known transform, recover it."""

from __future__ import annotations

import numpy as np
import pytest

from usdanim.fit.joints.place import Similarity2D, similarity_from_bounds, similarity_from_points


def _figure_points(seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform([-0.4, 0.0], [0.4, 1.8], (40, 2))


def test_bounds_by_height_recover_scale_and_shift():
    src = _figure_points()
    true = Similarity2D(312.5, 0.0, (250.0, -700.0))
    sim = similarity_from_bounds(src, true.apply(src))
    assert sim.scale == pytest.approx(312.5)
    assert sim.translation == pytest.approx((250.0, -700.0))
    # heights match, centres match, even when the widths disagree
    dst = true.apply(src) * [1.3, 1.0]
    sim = similarity_from_bounds(src, dst)
    mapped = sim.apply(src)
    assert np.ptp(mapped[:, 1]) == pytest.approx(np.ptp(dst[:, 1]))
    np.testing.assert_allclose(
        (mapped.min(0) + mapped.max(0)) / 2, (dst.min(0) + dst.max(0)) / 2, atol=1e-9
    )


def test_box_fit_is_least_squares_over_both_extents():
    src = np.array([[0.0, 0.0], [1.0, 2.0]])
    dst = np.array([[0.0, 0.0], [3.0, 4.0]])
    sim = similarity_from_bounds(src, dst, fit="box")
    assert sim.scale == pytest.approx((1 * 3 + 2 * 4) / (1 + 4))
    assert similarity_from_bounds(src, dst, fit="width").scale == pytest.approx(3.0)


@pytest.mark.parametrize("angle", [0.0, 0.3, -1.2])
def test_points_recover_a_similarity(angle):
    src = _figure_points(1)
    true = Similarity2D(2.5, angle, (1.0, -3.0))
    sim = similarity_from_points(src, true.apply(src), rotation=True)
    assert sim.scale == pytest.approx(2.5)
    assert sim.angle == pytest.approx(angle)
    assert sim.translation == pytest.approx((1.0, -3.0))
    if angle == 0.0:
        plain = similarity_from_points(src, true.apply(src))
        assert plain.scale == pytest.approx(2.5) and plain.angle == 0.0


def test_points_least_squares_with_noise_and_weights():
    src = _figure_points(2)
    true = Similarity2D(1.7, 0.0, (0.2, 0.1))
    rng = np.random.default_rng(3)
    dst = true.apply(src) + rng.normal(0, 1e-3, src.shape)
    sim = similarity_from_points(src, dst)
    assert sim.scale == pytest.approx(1.7, rel=1e-3)
    # one wild point with zero weight changes nothing
    dst2 = dst.copy()
    dst2[0] += 50
    w = np.ones(len(src))
    w[0] = 0
    sim2 = similarity_from_points(src, dst2, weights=w)
    sim3 = similarity_from_points(src[1:], dst[1:])
    assert sim2.scale == pytest.approx(sim3.scale)
    assert sim2.translation == pytest.approx(sim3.translation)


def test_inverse_round_trips():
    sim = Similarity2D(3.0, 0.4, (1.0, 2.0))
    p = _figure_points(4)
    np.testing.assert_allclose(sim.inverse().apply(sim.apply(p)), p, atol=1e-12)


def test_degenerate_input_is_refused():
    with pytest.raises(ValueError, match="extent"):
        similarity_from_bounds(np.zeros((3, 2)), np.ones((3, 2)))
    with pytest.raises(ValueError, match="coincide"):
        similarity_from_points(np.zeros((3, 2)), np.ones((3, 2)))
    with pytest.raises(ValueError, match="scale"):
        Similarity2D(0.0)
