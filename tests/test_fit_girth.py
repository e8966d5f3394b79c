"""Girth adaptation before the silhouette loop (usdanim.fit.body.girth): analytic cases.

Masks are rectangles, so every half-width is known in pixels; the shaping is
checked on points whose offsets from a straight bone are known.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO

from usdanim.fit.body.girth import girth_ratios, scale_girth

H, W = 300, 300
# one bone, straight down the picture from (100, 50) to (100, 250) pixels: in the
# world (y up) it points down, so its left side is the picture's right (+x)
JOINTS = np.array([[100.25, 50.0], [100.25, 250.0]])
PARENTS = np.array([-1, 0])
LEFT, RIGHT = 0, 1


def _bar(x0: int, x1: int) -> np.ndarray:
    m = np.zeros((H, W), dtype=bool)
    m[20:280, x0:x1] = True
    return m


def test_half_widths_on_each_side():
    tpl = _bar(90, 110)  # 10 px each side of the bone
    pic = _bar(80, 130)  # 20 px on the picture's left, 30 px on its right
    g = girth_ratios(pic, tpl, JOINTS, PARENTS, clamp=4.0)
    assert g.ratio[0, LEFT] == pytest.approx(3.0, abs=0.1)  # the picture's right
    assert g.ratio[0, RIGHT] == pytest.approx(2.0, abs=0.1)
    assert g.measured[0].all() and g.active
    # a joint without children has no segment: not measured, ratio 1
    assert not g.measured[1].any() and g.ratio[1].tolist() == [1.0, 1.0]
    # clamped
    assert girth_ratios(pic, tpl, JOINTS, PARENTS, clamp=2.0).ratio[0, LEFT] == 2.0


def test_joints_left_out_keep_ratio_one():
    # three joints in a line: the middle one measured, or left out (as the fit
    # leaves out the clavicles) - then neither it nor its child gets a ratio
    joints = np.array([[100.25, 50.0], [100.25, 150.0], [100.25, 250.0]])
    parents = np.array([-1, 0, 1])
    tpl, pic = _bar(90, 110), _bar(80, 130)
    every = girth_ratios(pic, tpl, joints, parents, clamp=4.0)
    assert every.measured[:2].all() and every.ratio[1, LEFT] == pytest.approx(3.0, abs=0.1)
    some = girth_ratios(pic, tpl, joints, parents, clamp=4.0, measure=np.array([True, False, True]))
    assert some.measured[0].all() and not some.measured[1].any()
    assert some.ratio[1].tolist() == [1.0, 1.0] and some.active  # the root still acts
    none = girth_ratios(pic, tpl, joints, parents, measure=np.array([False, False, False]))
    assert not none.active and np.all(none.ratio == 1.0)


def test_a_shifted_limb_is_not_a_change_of_girth():
    # same 20-px width, 5 px to the right: one side grows as the other shrinks
    g = girth_ratios(_bar(95, 115), _bar(90, 110), JOINTS, PARENTS)
    assert g.ratio[0] == pytest.approx([1.0, 1.0], abs=0.05)
    assert not g.active


def test_growth_stops_at_the_next_part_of_the_template():
    # the template has a second part 10 px right of its limb (an arm beside the
    # body); the picture fills both and the gap: the limb grows to meet it
    tpl = _bar(90, 110) | _bar(120, 130)
    pic = _bar(90, 130)
    g = girth_ratios(pic, tpl, JOINTS, PARENTS, clamp=4.0)
    assert g.ratio[0, LEFT] == pytest.approx(2.0, abs=0.1)  # to x = 120, not 130
    assert g.ratio[0, RIGHT] == pytest.approx(1.0, abs=0.06)


def test_matching_masks_and_thin_parts_do_not_act():
    same = _bar(90, 110)
    g = girth_ratios(same, same, JOINTS, PARENTS)
    assert g.ratio[0] == pytest.approx([1.0, 1.0], abs=0.06) and not g.active
    # twice as wide on its right: a limb is adapted, a finger (2 px) is not
    assert girth_ratios(_bar(90, 140), _bar(90, 120), JOINTS, PARENTS).active
    g = girth_ratios(_bar(99, 104), _bar(99, 102), JOINTS, PARENTS)
    assert not g.measured[0].any() and not g.active


def test_scale_girth_scales_offsets_from_the_bone_per_side():
    joints = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # world: bone 0 points up
    pts = np.array([
        [-0.1, 0.5, 0.3],  # left of the bone (seen from +z, pointing up: -x)
        [0.1, 0.5, -0.2],  # right
        [0.0, 1.2, 0.1],  # beyond the segment's end, on its axis: the mean ratio
        [0.05, 0.25, 0.0],  # on bone 1 (a leaf: around the point (0, 1))
    ])  # fmt: skip
    idx = np.array([[0], [0], [0], [1]])
    w = np.ones((4, 1))
    ratio = np.array([[2.0, 3.0], [1.0, 1.0]])
    out = scale_girth(pts, joints, PARENTS, idx, w, ratio)
    np.testing.assert_allclose(out[:, 2], pts[:, 2])  # z untouched
    np.testing.assert_allclose(out[0, :2], [-0.2, 0.5])
    np.testing.assert_allclose(out[1, :2], [0.3, 0.5])
    np.testing.assert_allclose(out[2, :2], [0.0, 1.0 + 2.5 * 0.2])
    np.testing.assert_allclose(out[3], pts[3])  # ratio 1: in place
    # blended by the weights: half on each bone
    half = scale_girth(pts[:1], joints, PARENTS, np.array([[0, 1]]), np.array([[0.5, 0.5]]),
                       ratio)  # fmt: skip
    # f = 0.5 (0, 0.5) + 0.5 (0, 1); r = 0.5 * 2 (left of bone 0) + 0.5 * 1 (bone 1)
    f = np.array([0.0, 0.75])
    np.testing.assert_allclose(half[0, :2], f + 1.5 * (pts[0, :2] - f))


def test_the_fit_is_unchanged_bit_for_bit_when_the_template_matches():
    from test_fit_pipeline import _camera, _traced

    from usdanim.app.template import load_template
    from usdanim.fit.body.options import FitOptions
    from usdanim.fit.body.pipeline import fit_template

    template = load_template(REPO / "samples" / "template.usda")
    contour = _traced(template.points, template.faces, _camera(template.points))
    on = fit_template(template, contour, (1024, 768))
    off = fit_template(template, contour, (1024, 768), options=FitOptions(girth=False))
    assert np.array_equal(on.points, off.points)
    assert np.array_equal(on.silhouette, off.silhouette)
