"""The fit's rasteriser of projected triangles (usdanim.fit.raster): its two rules."""

import numpy as np

from usdanim.fit.raster import triangle_mask

# A 4 x 3 pixel rectangle from (2, 2) to (6, 5), picture pixels (corner origin), as two triangles.
RECT = np.array([[2.0, 2.0], [6.0, 2.0], [6.0, 5.0], [2.0, 5.0]])
RECT_FACES = np.array([[0, 1, 2], [0, 2, 3]])


def test_centres_rule_covers_exactly_the_pixels_whose_centre_is_inside():
    mask = triangle_mask(RECT, RECT_FACES, (8, 9))
    want = np.zeros((8, 9), bool)
    want[2:5, 2:6] = True  # centres 2.5 ... 5.5 across, 2.5 ... 4.5 down
    np.testing.assert_array_equal(mask, want)
    # either winding
    np.testing.assert_array_equal(triangle_mask(RECT, RECT_FACES[:, ::-1], (8, 9)), want)


def test_touched_rule_keeps_a_sliver_the_centres_miss():
    # 0.2 px tall, between pixel centres (rows 3.5 and 4.5): no centre inside
    sliver = np.array([[1.0, 3.7], [7.0, 3.9], [1.0, 3.9]])
    face = np.array([[0, 1, 2]])
    assert not triangle_mask(sliver, face, (8, 9)).any()
    touched = triangle_mask(sliver, face, (8, 9), touched=True)
    rows, cols = np.nonzero(touched)
    assert set(rows) <= {3, 4} and set(range(1, 7)) <= set(cols)
    # on the rectangle: a superset of the centres' pixels, within one pixel of them
    centres = triangle_mask(RECT, RECT_FACES, (8, 9))
    rect = triangle_mask(RECT, RECT_FACES, (8, 9), touched=True)
    assert (rect >= centres).all()
    grown = np.zeros_like(centres)
    grown[1:6, 1:7] = True
    assert (rect <= grown).all()


def test_the_pixel_centre_convention():
    """``centre = 0`` (pixel centres at integers): the same pixels for coordinates 0.5 less."""
    for touched in (False, True):
        a = triangle_mask(RECT + 0.25, RECT_FACES, (8, 9), touched=touched)
        b = triangle_mask(RECT - 0.25, RECT_FACES, (8, 9), touched=touched, centre=0.0)
        np.testing.assert_array_equal(a, b)
