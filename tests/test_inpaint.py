"""The background plate against a synthetic picture whose true background is known."""

import numpy as np
import pytest

from usdanim.image.inpaint import inpaint_background
from usdanim.image.sample import SampleParams, render_sample


def _scene(width=320, height=480):
    """A smooth background (gradient + slow waves) and the sample figure drawn over it."""
    yy, xx = (np.mgrid[0:height, 0:width].astype(np.float32) + 0.5) * (480.0 / height)  # any size
    w, h = 320, 480
    bg = np.stack(
        [
            0.3 + 0.4 * yy / h + 0.05 * np.sin(xx / 37.0),
            0.6 - 0.2 * xx / w + 0.05 * np.cos(yy / 53.0),
            0.5 + 0.2 * np.sin((xx + yy) / 90.0),
        ],
        axis=2,
    ).astype(np.float32)
    s = render_sample(SampleParams(width=width, height=height, noise=0.0))
    picture = np.where(s.mask[..., None], s.image, bg)
    return picture, bg, s.mask


@pytest.mark.parametrize("method", ["telea", "ns", "fsr"])
def test_inpainting_beats_a_mean_colour_fill(method):
    picture, bg, mask = _scene()
    plate = inpaint_background(picture, mask, method=method)
    hole = mask
    err = np.abs(plate - bg)[hole].mean()
    mean_fill = np.abs(bg[~hole].mean(axis=0) - bg)[hole].mean()
    print(f"{method}: mean error in the hole {err:.4f} vs mean-colour fill {mean_fill:.4f}")
    assert err < mean_fill
    assert err < 0.5 * mean_fill


def test_pixels_away_from_the_region_are_untouched():
    picture, _, mask = _scene(160, 240)
    plate = inpaint_background(picture, mask, dilate=4)
    from scipy.ndimage import binary_dilation

    grown = binary_dilation(mask, structure=np.ones((3, 3)), iterations=5)  # covers a 4 px disc
    np.testing.assert_array_equal(plate[~grown], picture[~grown])
    assert plate.dtype == np.float32 and plate.shape == picture.shape
    # the figure's colours are gone from the hole: no red shirt left
    assert (plate[mask][:, 0] - plate[mask][:, 1]).max() < 0.35


def test_large_pictures_are_filled_at_a_working_size():
    picture, bg, mask = _scene(1200, 1800)
    plate = inpaint_background(picture, mask)
    err = np.abs(plate - bg)[mask].mean()
    mean_fill = np.abs(bg[~mask].mean(axis=0) - bg)[mask].mean()
    assert err < 0.5 * mean_fill


def test_bad_arguments():
    with pytest.raises(ValueError):
        inpaint_background(np.zeros((8, 8, 3)), np.zeros((8, 8), bool), method="magic")
    with pytest.raises(ValueError):
        inpaint_background(np.zeros((8, 8, 3)), np.ones((8, 8), bool))
    same = inpaint_background(np.full((8, 8, 3), 0.2), np.zeros((8, 8), bool))
    assert np.allclose(same, 0.2)
