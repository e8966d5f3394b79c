"""Closed polylines (usdanim.fit.polyline) and landmark registration, against brute force."""

from __future__ import annotations

import numpy as np
import pytest

from usdanim.fit.body.correspond import find_landmarks, register_landmarks
from usdanim.fit.polyline import cumulative_length, points_at, project_onto, resample


def _wobbly(n: int, seed: int = 0) -> np.ndarray:
    t = np.sort(np.random.default_rng(seed).uniform(0, 2 * np.pi, n))
    return np.stack([np.cos(t) * (1 + 0.3 * np.sin(3 * t)), np.sin(t)], axis=1)


def _brute_force(points, loop):
    cum, _ = cumulative_length(loop)
    seg = np.roll(loop, -1, axis=0) - loop
    best = np.full(len(points), np.inf)
    arc = np.zeros(len(points))
    for i in range(len(loop)):
        u = np.clip((points - loop[i]) @ seg[i] / (seg[i] @ seg[i]), 0, 1)
        d = np.linalg.norm(points - (loop[i] + u[:, None] * seg[i]), axis=1)
        better = d < best
        best[better] = d[better]
        arc[better] = cum[i] + u[better] * np.linalg.norm(seg[i])
    return best, arc


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_project_onto_equals_brute_force(seed):
    loop = _wobbly(60, seed)
    pts = np.random.default_rng(10 + seed).uniform(-2, 2, (400, 2))
    d, a = project_onto(pts, loop)
    bd, ba = _brute_force(pts, loop)
    np.testing.assert_allclose(d, bd, atol=1e-12)
    np.testing.assert_allclose(a, ba, atol=1e-12)


def test_points_at_walks_the_segments():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    got = points_at(square, np.array([0.0, 0.5, 1.25, 2.5, 3.75, 4.0, 5.5]))
    want = [[0, 0], [0.5, 0], [1, 0.25], [0.5, 1], [0, 0.25], [0, 0], [1, 0.5]]
    np.testing.assert_allclose(got, want, atol=1e-15)
    pts, arc = resample(square, 8)
    np.testing.assert_allclose(arc, np.arange(8) * 0.5)
    np.testing.assert_allclose(pts[1], [0.5, 0.0])


def test_registration_finds_the_same_place_on_a_resampled_curve():
    dense = _wobbly(2000, 3)
    a, _ = resample(dense, 700)
    b, _ = resample(np.roll(dense, 137, axis=0), 613)  # other samples, other start
    b = b * 1.5 + [0.2, -0.1]  # and scaled, moved
    ia, ka, arc_a = find_landmarks(a)
    ib, kb, arc_b = find_landmarks(b)
    assert len(ia) == len(ib) and np.array_equal(np.sort(ka), np.sort(kb))
    # pair each landmark of a with the nearest landmark of b (after undoing the move)
    pairs = [int(np.argmin(np.linalg.norm((b[ib] - [0.2, -0.1]) / 1.5 - a[i], axis=1)))
             for i in ia]  # fmt: skip
    refined = register_landmarks(a, arc_a, b, arc_b[pairs])
    # the refined points of b are the images of a's landmarks
    got = (points_at(b, refined) - [0.2, -0.1]) / 1.5
    want = points_at(a, arc_a)
    step = cumulative_length(b)[1] / len(b) / 1.5
    assert np.max(np.linalg.norm(got - want, axis=1)) < 0.1 * step
