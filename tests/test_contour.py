"""Contour loops: analytic shapes with known outlines, orientation, resampling, islands."""

import logging

import numpy as np
import pytest
from scipy.ndimage import binary_fill_holes

from usdanim.camera import PictureCamera
from usdanim.errors import InputError
from usdanim.image.contour import (
    ContourLoop,
    contour_loop,
    distance_to_loop,
    rasterize_loop,
    resample_loop,
    signed_area,
)
from usdanim.image.sample import SampleParams, figure_sdf, render_sample


def _disc(w, h, cx, cy, r):
    x = np.arange(w) + 0.5
    y = np.arange(h) + 0.5
    return (x[None, :] - cx) ** 2 + (y[:, None] - cy) ** 2 < r * r


@pytest.mark.parametrize("radius", [6.5, 40.3, 120.8])
def test_disc_gives_a_circle_of_the_right_radius(radius):
    cx, cy = 150.3, 140.7
    loop = contour_loop(_disc(300, 290, cx, cy, radius), count=360)
    r = np.hypot(loop.points[:, 0] - cx, loop.points[:, 1] - cy)
    err = np.abs(r - radius)
    print(f"disc r={radius}: mean |r - R| = {err.mean():.3f} px, max {err.max():.3f} px")
    assert err.mean() < 0.15
    assert err.max() < 0.6
    assert len(loop) == 360 and loop.part == "body"


def test_orientation_is_counter_clockwise_on_the_picture():
    loop = contour_loop(_disc(100, 100, 50, 50, 30), count=64)
    p = loop.points
    # starts at the top and goes down the left side first (as a viewer sees it)
    assert p[0, 1] == pytest.approx(20.0, abs=0.3)
    assert p[0, 1] == p[:, 1].min()
    assert p[1, 0] < p[0, 0]
    quarter = p[16]  # a quarter of the way round: the leftmost point
    assert quarter[0] == pytest.approx(20.0, abs=0.3) and quarter[1] == pytest.approx(50, abs=1.0)
    assert signed_area(p) < 0  # negative in y-down pixel coordinates ...
    world = PictureCamera(100, 100, 0.01).pixel_to_world(p)
    assert signed_area(world) > 0  # ... counter-clockwise (positive) in the y-up world


def test_resampling_is_uniform_and_count_selectable():
    mask = np.zeros((80, 120), bool)
    mask[10:60, 20:100] = True
    for count in (8, 100, 777):
        p = contour_loop(mask, count=count).points
        assert len(p) == count
        step = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
        if count >= 100:
            assert step.std() / step.mean() < 0.02
    p = resample_loop(np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]), 8)
    np.testing.assert_allclose(p[:3], [[0, 0], [2, 0], [4, 0]])


def test_rectangle_area_and_border_contact():
    mask = np.zeros((60, 90), bool)
    mask[0:40, 0:50] = True  # touches the top and left borders
    loop = contour_loop(mask, count=400)
    assert loop.area == pytest.approx(2000, rel=0.01)  # corners are lightly rounded
    assert loop.points.min() >= -0.01
    assert loop.points[:, 0].max() == pytest.approx(50, abs=0.1)


def test_holes_are_ignored():
    ring = _disc(200, 200, 100, 100, 60) & ~_disc(200, 200, 100, 100, 30)
    loop = contour_loop(ring, count=200)
    r = np.hypot(loop.points[:, 0] - 100, loop.points[:, 1] - 100)
    assert np.abs(r - 60).max() < 0.6


def test_small_islands_are_dropped_and_recorded_not_logged(caplog):
    """The loop keeps the islands' areas; the warning is the cut-out's, once per run
    (tests/test_cli_contract.py), not every tracing's."""
    mask = _disc(200, 200, 80, 100, 50)
    mask[5:9, 180:185] = True
    mask[150:153, 10:13] = True
    with caplog.at_level(logging.DEBUG, logger="usdanim"):
        loop = contour_loop(mask, part="leftArm")
    assert caplog.text == ""
    assert sorted(loop.islands) == [9, 20]
    assert loop.points[:, 0].max() < 131 and loop.part == "leftArm"
    assert contour_loop(_disc(200, 200, 80, 100, 50)).islands == ()


def test_empty_mask_is_an_input_error():
    with pytest.raises(InputError, match="empty"):
        contour_loop(np.zeros((10, 10), bool))


def test_contour_loop_validates():
    with pytest.raises(ValueError):
        ContourLoop(np.zeros((2, 2)))
    with pytest.raises(ValueError):
        ContourLoop(np.full((4, 2), np.nan))
    loop = ContourLoop(np.array([[0.0, 0.0], [0.0, 2.0], [2.0, 2.0]]))
    assert not loop.points.flags.writeable and loop.area == pytest.approx(2.0)


def test_rasterize_counts_pixel_centres():
    square = np.array([[10.0, 10.0], [20.0, 10.0], [20.0, 20.0], [10.0, 20.0]])
    m = rasterize_loop(square, (30, 30))
    assert m.sum() == 100 and m[10:20, 10:20].all()
    tri = np.array([[0.0, 0.0], [8.2, 0.0], [0.0, 8.2]])
    assert rasterize_loop(tri, (8, 8)).sum() == 36  # centres (i+.5, j+.5) with i + j <= 7


def test_rasterized_loop_matches_its_mask():
    mask = _disc(120, 100, 60.2, 50.1, 33.3)
    loop = contour_loop(mask)
    back = rasterize_loop(loop.points, (120, 100))
    iou = (back & mask).sum() / (back | mask).sum()
    assert iou > 0.99


@pytest.mark.parametrize(
    "params",
    [
        SampleParams(),
        SampleParams(
            width=400, height=600, figure_height=0.7, arm_angle=(30.0, 60.0), girth=1.2, seed=5
        ),
    ],
)
def test_sample_figure_loop_lies_on_its_true_outline(params):
    sample = render_sample(params)
    loop = contour_loop(sample.mask, count=2000)
    p = loop.points
    d = figure_sdf(params, p)
    # figure_sdf is exact outside the figure; inside it is exact wherever the projection
    # of the point onto the zero level lands on the figure's outline, which we check.
    eps = 1e-3
    gx = (figure_sdf(params, p + [eps, 0]) - figure_sdf(params, p - [eps, 0])) / (2 * eps)
    gy = (figure_sdf(params, p + [0, eps]) - figure_sdf(params, p - [0, eps])) / (2 * eps)
    q = p - d[:, None] * np.stack([gx, gy], axis=1)
    verified = (d >= 0) | (np.abs(figure_sdf(params, q)) < 1e-2)
    err = np.abs(d)
    print(
        f"sample {params.width}x{params.height}: loop to true outline mean {err.mean():.3f} px, "
        f"95% {np.quantile(err, 0.95):.3f}, max {err.max():.3f}; exact for {verified.mean():.1%}"
    )
    assert verified.mean() > 0.99
    assert err.mean() < 0.5
    # and the other way round: every sample of the true outline is near the loop
    filled = binary_fill_holes(sample.mask)  # holes are not part of the outer outline
    edge = np.argwhere(filled ^ np.roll(filled, 1, axis=1))[::7][:, ::-1] + [0.0, 0.5]
    assert np.quantile(distance_to_loop(edge, p), 0.99) < 1.5


@pytest.mark.parametrize("radius", [6.5, 40.3, 120.8])
def test_soft_matte_is_outlined_on_its_half_coverage_line(radius):
    """An antialiased disc (coverage on an 8x8 grid of sub-pixel centres) is outlined
    along its 0.5 iso-line: far closer to the true circle than its binary mask."""
    cx, cy, k = 150.3, 140.7, 8
    fine = _disc(300 * k, 290 * k, cx * k, cy * k, radius * k)
    matte = fine.reshape(290, k, 300, k).mean(axis=(1, 3)).astype(np.float32)
    loop = contour_loop(matte, count=360)
    err = np.abs(np.hypot(loop.points[:, 0] - cx, loop.points[:, 1] - cy) - radius)
    binary = contour_loop(matte >= 0.5, count=360)
    err_b = np.abs(np.hypot(binary.points[:, 0] - cx, binary.points[:, 1] - cy) - radius)
    print(f"soft disc r={radius}: max |r - R| = {err.max():.3f} px (binary {err_b.max():.3f})")
    assert err.max() < 0.15 and err.max() < 0.5 * err_b.max()  # measured 0.09-0.11 px
    assert signed_area(loop.points) < 0 and len(loop) == 360


def test_a_zero_one_float_mask_takes_the_binary_path():
    mask = _disc(100, 100, 50.2, 49.7, 30)
    a = contour_loop(mask, count=64).points
    b = contour_loop(mask.astype(np.float32), count=64).points
    np.testing.assert_array_equal(a, b)


def _refine_to_edge_loop(points, field):
    """The edge search written as a plain loop over the points (the vectorised one's
    reference: it must give the same positions bit for bit)."""
    from scipy.ndimage import map_coordinates

    from usdanim.image import contour

    tangent = np.roll(points, -1, axis=0) - np.roll(points, 1, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    normal = np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)
    steps = np.linspace(-contour._SEARCH, contour._SEARCH, int(contour._SEARCH * 20) * 2 + 1)
    samples = points[:, None, :] + steps[None, :, None] * normal[:, None, :]
    coords = [samples[..., 1].ravel() - 0.5, samples[..., 0].ravel() - 0.5]
    values = map_coordinates(field, coords, order=1, mode="nearest").reshape(samples.shape[:2])
    above = values >= 0.5
    crossing = above[:, :-1] & ~above[:, 1:]
    centre = len(steps) // 2
    out = points.copy()
    idx = np.arange(len(steps) - 1)
    for i in np.nonzero(crossing.any(axis=1))[0]:
        ks = idx[crossing[i]]
        k = ks[np.argmin(np.abs(ks + 0.5 - centre))]
        v0, v1 = values[i, k], values[i, k + 1]
        frac = (v0 - 0.5) / (v0 - v1) if v0 != v1 else 0.5
        out[i] = points[i] + (steps[k] + frac * (steps[k + 1] - steps[k])) * normal[i]
    return out


def test_vectorised_edge_search_equals_the_loop():
    """30 random blob fields (some quantised, so samples tie and crossings repeat) and
    noisy guide loops: the same refined points as the loop, exactly."""
    import cv2

    from usdanim.image.contour import _refine_to_edge

    rng = np.random.default_rng(0)
    moved = 0
    for trial in range(30):
        m = np.zeros((120, 140), np.float32)
        for _ in range(5):
            centre = (int(rng.integers(30, 110)), int(rng.integers(30, 90)))
            cv2.circle(m, centre, int(rng.integers(5, 30)), 1, -1)
        field = cv2.GaussianBlur(m, (0, 0), float(rng.uniform(0.5, 2.0)))
        if trial % 3 == 0:
            field = np.round(field * 4) / 4
        th = np.linspace(0, 2 * np.pi, 300, endpoint=False)
        pts = np.stack([70 + 40 * np.cos(th), 60 + 35 * np.sin(th)], 1) + rng.normal(0, 3, (300, 2))
        ref = _refine_to_edge_loop(pts, field)
        assert np.array_equal(_refine_to_edge(pts, field), ref), trial
        moved += int(np.any(ref != pts, axis=1).sum())
    assert moved > 200  # the search did move points (not a vacuous comparison)
