"""The palette distance (usdanim.image.palette), on pictures with known colour shares."""

from __future__ import annotations

import numpy as np
import pytest

from usdanim.image.palette import palette_distance, palette_shares, picture_palette

RED, GREEN, BLUE, INK = (0.9, 0.1, 0.1), (0.1, 0.8, 0.2), (0.1, 0.2, 0.9), (0.05, 0.05, 0.05)


def _bands(shares, size=(60, 100)):
    """An image of horizontal bands of RED, GREEN, BLUE, INK with those pixel shares."""
    h, w = size
    img = np.zeros((h, w, 3), np.float32)
    rows = np.round(np.cumsum([0, *shares]) * h).astype(int)
    for k, colour in enumerate((RED, GREEN, BLUE, INK)):
        img[rows[k] : rows[k + 1]] = colour
    return img


def test_the_picture_itself_is_at_distance_zero_and_its_shares_are_exact():
    shares = (0.4, 0.3, 0.2, 0.1)
    pic = _bands(shares)
    mask = np.ones(pic.shape[:2], bool)
    pal = picture_palette(pic, mask, colours=4)
    assert sorted(np.round(pal.shares, 6)) == sorted(shares)
    assert palette_distance(pal, pic, mask) == 0.0
    # the same colours rearranged (a pose) keep their shares
    assert palette_distance(pal, pic[::-1, ::-1], mask) == pytest.approx(0.0)


def test_a_moved_share_is_the_distance():
    """10 % of the pixels turned from red to ink: the distance is 0.10 exactly (TV)."""
    pic = _bands((0.4, 0.3, 0.2, 0.1))
    mask = np.ones(pic.shape[:2], bool)
    pal = picture_palette(pic, mask, colours=4)
    other = _bands((0.3, 0.3, 0.2, 0.2))
    assert palette_distance(pal, other, mask) == pytest.approx(0.10)
    s = palette_shares(pal, other, mask)
    assert s.sum() == pytest.approx(1.0)


def test_only_the_mask_counts_and_an_empty_one_is_the_farthest():
    pic = _bands((0.5, 0.5, 0.0, 0.0))
    mask = np.zeros(pic.shape[:2], bool)
    mask[:30] = True  # the red half only
    pal = picture_palette(pic, np.ones_like(mask), colours=2)
    assert palette_distance(pal, pic, mask) == pytest.approx(0.5)
    assert palette_distance(pal, pic, np.zeros_like(mask)) == 1.0
    with pytest.raises(ValueError, match="fewer than"):
        picture_palette(pic, np.zeros_like(mask), colours=2)


def test_the_palette_is_deterministic():
    rng = np.random.default_rng(3)
    pic = rng.random((40, 40, 3)).astype(np.float32)
    mask = np.ones((40, 40), bool)
    a, b = picture_palette(pic, mask), picture_palette(pic, mask)
    assert np.array_equal(a.lab, b.lab) and np.array_equal(a.shares, b.shares)
