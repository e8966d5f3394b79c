"""Correspondences and the 4.1 spreading rule (usdanim.fit.body.correspond)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from fit_shapes import capsule_outline_distance, capsule_union

from usdanim.errors import InputError
from usdanim.fit.body.correspond import (
    NOTCH,
    TIP,
    auto_anchors,
    check_anchors,
    find_landmarks,
    loop_parameters,
    match_landmarks,
    orient_like,
    spread,
    user_anchors,
)
from usdanim.fit.body.silhouette import outer_silhouette_loop
from usdanim.fit.polyline import signed_area

# A 4 x 2 rectangle, counter-clockwise from its bottom-left corner: arc length
# along it is known in closed form.
RECT = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 2.0]])


def rect_arc(p: np.ndarray) -> np.ndarray:
    """Arc length from (0, 0) of points on RECT's boundary, written out by hand."""
    x, y = p[:, 0], p[:, 1]
    out = np.empty(len(p))
    bottom = np.isclose(y, 0) & (x < 4)
    right = np.isclose(x, 4) & ~bottom & (y < 2)
    top = np.isclose(y, 2) & ~right & (x > 0)
    left = np.isclose(x, 0) & ~top & ~bottom
    assert np.all(bottom | right | top | left), "points must lie on the rectangle"
    out[bottom] = x[bottom]
    out[right] = 4 + y[right]
    out[top] = 6 + (4 - x[top])
    out[left] = 10 + (2 - y[left])
    return out


@pytest.mark.parametrize(
    "positions, arcs",
    [
        ([0, 7, 20, 31], [0.5, 3.1, 6.0, 9.5]),
        ([3, 11, 25], [11.0, 2.0, 7.5]),  # an interval wraps past the contour's start
        ([5], [1.25]),  # one anchor: the whole loop is one interval
    ],
)
def test_paper_rule_equal_contour_length_between_anchors(positions, arcs):
    n = 40
    targets = spread(n, positions, arcs, RECT, spacing="paper")
    assert targets.shape == (n, 2)
    t = rect_arc(targets)
    for p, a in zip(positions, arcs, strict=True):  # anchors exactly where given
        assert t[p] == pytest.approx(a % 12, abs=1e-12)
    m = len(positions)
    for k in range(m):
        i0, i1 = positions[k], positions[(k + 1) % m] + (n if k == m - 1 else 0)
        t0 = arcs[k]
        t1 = t0 + ((arcs[(k + 1) % m] - t0) % 12 or 12)
        expected = (t1 - t0) / (i1 - i0)  # the paper's constraint
        j = np.arange(i0, i1 + 1)
        steps = np.mod(np.diff(t[j % n]), 12)
        np.testing.assert_allclose(steps, expected, atol=1e-9, rtol=0)
    # cyclic order kept: going round the loop, the targets go round the contour once
    steps = np.mod(np.diff(np.r_[t, t[0]]), 12)
    assert np.sum(steps) == pytest.approx(12.0)


def test_length_spacing_follows_the_silhouette_parameters():
    n = 12
    par = np.cumsum(np.r_[0.0, np.arange(1, n)])  # uneven spacing 1, 2, 3, ...
    period = par[-1] + 12.0
    targets = spread(n, [0, 6], [0.0, 6.0], RECT, spacing="length", parameters=(par, period))
    t = rect_arc(targets)
    # inside [0, 6): contour length proportional to the parameter steps
    scale = 6.0 / (par[6] - par[0])
    np.testing.assert_allclose(t[:7], par[:7] * scale, atol=1e-12)
    scale2 = 6.0 / (period - par[6])
    np.testing.assert_allclose(t[7:], 6.0 + (par[7:] - par[6]) * scale2, atol=1e-12)


def test_out_of_order_anchors_are_refused():
    with pytest.raises(InputError, match="out of cyclic order") as err:
        check_anchors(40, [0, 10, 20], [1.0, 5.0, 3.0], 12.0)
    assert err.value.element == "anchor 2"
    with pytest.raises(InputError, match="given twice"):
        check_anchors(40, [4, 4], [1.0, 2.0], 12.0)
    with pytest.raises(InputError, match="outside the loop"):
        check_anchors(40, [40], [1.0], 12.0)
    with pytest.raises(InputError, match="out of cyclic order"):
        check_anchors(40, [1, 2], [3.0, 3.0], 12.0)  # two vertices on one contour point


def test_user_correspondences_are_validated_and_named():
    loop = np.array([10, 11, 12, 13, 14, 15, 16, 17])
    ok = user_anchors(loop, RECT, [11, 15], np.array([[1.0, 0.01], [3.0, 2.0]]), tolerance=0.1)
    np.testing.assert_array_equal(ok[0], [1, 5])
    np.testing.assert_allclose(ok[1], [1.0, 7.0])  # snapped onto the contour
    with pytest.raises(InputError, match="vertex 99 is not on the silhouette loop") as err:
        user_anchors(loop, RECT, [11, 99], np.array([[1.0, 0.0], [3.0, 2.0]]), path="c.json")
    assert err.value.element == "correspondence 1" and err.value.path == "c.json"
    with pytest.raises(InputError, match="out of cyclic order") as err:
        user_anchors(loop, RECT, [11, 13, 15], np.array([[1.0, 0], [3.0, 2], [4, 1]]))
    assert err.value.element == "correspondence 2"
    with pytest.raises(InputError, match="from the contour") as err:
        user_anchors(loop, RECT, [11], np.array([[2.0, 1.0]]), tolerance=0.1,
                     names=["head"])  # fmt: skip
    assert err.value.element == "head"


def test_orient_like_reverses_opposite_loops():
    cw = RECT[::-1]
    out, flipped = orient_like(cw, RECT)
    assert flipped and signed_area(out) > 0
    same, flipped = orient_like(RECT, RECT)
    assert not flipped and same is RECT


def _figure_outline(capsules=None, pixel=0.004) -> np.ndarray:
    """Counter-clockwise (y up) outline of the capsule figure from its exact distance."""
    kw = {} if capsules is None else {"capsules": capsules}
    x = np.arange(-1.0, 1.0, pixel)
    y = np.arange(-0.15, 1.95, pixel)
    gx, gy = np.meshgrid(x, y)
    d = capsule_outline_distance(np.stack([gx.ravel(), gy.ravel()], 1), **kw).reshape(gx.shape)
    contours, _ = cv2.findContours((d < 0).astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_NONE)  # fmt: skip
    c = max(contours, key=cv2.contourArea).reshape(-1, 2)
    out = np.stack([x[c[:, 0]], y[c[:, 1]]], axis=1)
    return out if signed_area(out) > 0 else out[::-1]


T_POSE = (
    ((0.0, 0.9, 0.0), (0.0, 1.35, 0.0), 0.17),
    ((0.0, 1.62, 0.0), (0.0, 1.64, 0.0), 0.11),
    ((0.0, 1.40, 0.0), (0.0, 1.55, 0.0), 0.05),
    ((-0.1, 0.85, 0.0), (-0.2, 0.05, 0.0), 0.075),
    ((0.1, 0.85, 0.0), (0.2, 0.05, 0.0), 0.075),
    ((-0.2, 1.42, 0.0), (-0.8, 1.2, 0.0), 0.05),
    ((0.2, 1.42, 0.0), (0.8, 1.2, 0.0), 0.05),
)
# (name, kind, where): the extremities of T_POSE and its notches
EXPECTED = {
    "head": (TIP, (0.0, 1.75)),
    "right hand": (TIP, (-0.85, 1.18)),
    "right foot": (TIP, (-0.2, -0.025)),
    "left foot": (TIP, (0.2, -0.025)),
    "left hand": (TIP, (0.85, 1.18)),
    "crotch": (NOTCH, (0.0, 0.8)),
}


def test_landmarks_of_a_figure_are_its_extremities_and_notches():
    outline = _figure_outline(T_POSE)
    idx, kind, _ = find_landmarks(outline)
    tips = outline[idx[kind == TIP]]
    notches = outline[idx[kind == NOTCH]]
    assert len(tips) == 5 and len(notches) == 5  # neck x2, armpits x2, crotch
    for name, (k, where) in EXPECTED.items():
        pts = tips if k == TIP else notches
        d = np.min(np.linalg.norm(pts - np.array(where), axis=1))
        assert d < 0.08, name
    # kinds alternate round the loop
    assert np.all(kind != np.roll(kind, 1))


def test_landmarks_match_across_a_reposed_reproportioned_figure():
    a = _figure_outline(T_POSE)
    # arms lowered 20 degrees, legs 10 % longer, torso 30 % wider; shifted
    posed = list(T_POSE)
    posed[0] = (posed[0][0], posed[0][1], 0.22)
    posed[3] = ((-0.12, 0.85, 0.0), (-0.25, -0.03, 0.0), 0.08)
    posed[4] = ((0.12, 0.85, 0.0), (0.25, -0.03, 0.0), 0.08)
    posed[5] = ((-0.2, 1.42, 0.0), (-0.72, 1.0, 0.0), 0.05)
    posed[6] = ((0.2, 1.42, 0.0), (0.72, 1.0, 0.0), 0.05)
    b = _figure_outline(tuple(posed)) + [0.03, -0.02]
    ia, ka, _ = find_landmarks(a)
    ib, kb, _ = find_landmarks(b)
    pairs = match_landmarks(a[ia], ka, b[ib], kb, scale=1.8)
    assert len(pairs) == 10
    for name, (k, where) in EXPECTED.items():
        i = np.argmin(np.linalg.norm(a[ia] - np.array(where), axis=1))
        j = pairs[pairs[:, 0] == i, 1]
        assert len(j) == 1 and kb[j[0]] == k, name
        # the partner is the same body part: nearest landmark of that kind in b
        cand = np.flatnonzero(kb == k)
        shift = np.array(where) + [0.03, -0.02]
        assert j[0] == cand[np.argmin(np.linalg.norm(b[ib[cand]] - shift, axis=1))], name


def test_auto_anchors_pair_the_same_body_parts():
    from fit_shapes import FIGURE

    v, f = capsule_union()
    loop = outer_silhouette_loop(v, f)
    s = v[loop, :2]
    # the contour: the same figure's exact outline, 1.2x larger and moved
    c = _figure_outline(FIGURE) * 1.2 + [0.1, 0.05]
    pos, arcs = auto_anchors((s - s.mean(0)) * 1.2 + s.mean(0) * 1.2 + [0.1, 0.05], c)
    assert len(pos) >= 6
    targets = spread(len(loop), pos, arcs, c)
    # each anchored silhouette vertex goes to the same place of the scaled figure
    expected = s[pos] * 1.2 + [0.1, 0.05]
    assert np.max(np.linalg.norm(targets[pos] - expected, axis=1)) < 0.05


def test_loop_parameters_on_an_outline_are_foot_point_arcs():
    s = np.array([[0.5, 0.0], [4.0, 1.0], [2.0, 2.0], [0.0, 1.5]])
    par, period = loop_parameters(s, RECT)
    assert period == pytest.approx(12.0)
    np.testing.assert_allclose(par, [0.5, 5.0, 8.0, 10.5])


def test_a_far_notch_is_left_unmatched_when_notches_are_cheaper_to_skip():
    # two tips in place, one notch 0.3 (of the scale) from its counterpart:
    # matching it costs 0.3; leaving both notches unmatched costs 2 x notch skip
    a_xy = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    b_xy = np.array([[0.0, 0.0], [1.0, 0.3], [2.0, 0.0]])
    kinds = np.array([TIP, NOTCH, TIP])
    plain = match_landmarks(a_xy, kinds, b_xy, kinds, scale=1.0, skip_cost=0.2)
    assert plain.tolist() == [[0, 0], [1, 1], [2, 2]]  # 0.3 < 0.4
    cheap = match_landmarks(a_xy, kinds, b_xy, kinds, scale=1.0, skip_cost=0.2,
                            notch_skip_cost=0.1)  # fmt: skip
    assert cheap.tolist() == [[0, 0], [2, 2]]  # 0.2 < 0.3: the notch has no counterpart
    # a tip that far is still matched: its skip cost is unchanged
    b_tip = np.array([[0.0, 0.3], [1.0, 0.0], [2.0, 0.0]])
    tips = match_landmarks(a_xy, kinds, b_tip, kinds, scale=1.0, skip_cost=0.2,
                           notch_skip_cost=0.1)  # fmt: skip
    assert tips.tolist() == [[0, 0], [1, 1], [2, 2]]
