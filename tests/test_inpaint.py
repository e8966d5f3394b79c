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


# -- grain (issue 13): pictures with a grainy background and an antialiased ink outline ------


def grainy_scene(seed: int, width: int = 240, height: int = 360, ink: int = 2):
    """(picture, true background, mask): a gradient with film/paper grain of random strength
    and size, the sample figure over it with a dark antialiased ink outline around its mask
    (reaching ``ink`` px outside it)."""
    import cv2

    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    base = np.stack(
        [0.55 + 0.3 * yy / height, 0.5 + 0.1 * np.sin(xx / 40 + seed), 0.45 - 0.2 * xx / width], 2
    )
    noise = rng.standard_normal((height, width, 3)).astype(np.float32)
    noise = cv2.GaussianBlur(noise, (0, 0), rng.uniform(0.6, 1.2))
    noise *= rng.uniform(0.03, 0.08) / noise.std()
    bg = np.clip(base + noise, 0, 1).astype(np.float32)
    s = render_sample(SampleParams(width=width, height=height, noise=0.0))
    m = s.mask.astype(np.uint8)
    out = np.ones((2 * ink + 1, 2 * ink + 1), np.uint8)
    ring = cv2.dilate(m, out) - cv2.erode(m, np.ones((3, 3), np.uint8))
    cover = cv2.GaussianBlur(np.maximum(m, ring).astype(np.float32), (0, 0), 0.8)[..., None]
    ink = cv2.GaussianBlur(ring.astype(np.float32), (0, 0), 0.8)[..., None]
    figure = s.image * (1 - ink) + 0.05 * ink
    return (bg * (1 - cover) + figure * cover).astype(np.float32), bg, s.mask


def grain_and_error(plate, bg, mask):
    """(grain ratio, low-frequency error) on the mask grown by 4 px.

    Grain: mean squared high-pass (the image minus its Gaussian of sigma 3 px)
    inside, over that of a ring 10 to 30 px outside. Error: mean absolute
    difference of the Gaussians (sigma 3 px) of the plate and the true background.
    """
    import cv2

    def g(x):
        return cv2.GaussianBlur(x, (0, 0), 3.0)

    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (9, 9))
    grown = cv2.dilate(mask.astype(np.uint8), disc)
    near = cv2.dilate(grown, np.ones((21, 21), np.uint8)) > 0
    ring = (cv2.dilate(grown, np.ones((61, 61), np.uint8)) > 0) & ~near
    grown = grown > 0
    high = plate - g(plate)
    grain = float((high[grown] ** 2).mean() / (high[ring] ** 2).mean())
    return grain, float(np.abs(g(plate) - g(bg))[grown].mean())


@pytest.mark.parametrize("seed", range(4))
def test_patch_fill_keeps_the_grain(seed):
    picture, bg, mask = grainy_scene(seed)
    ours = grain_and_error(inpaint_background(picture, mask, method="patch"), bg, mask)
    telea = grain_and_error(inpaint_background(picture, mask, method="telea"), bg, mask)
    print(f"seed {seed}: grain patch {ours[0]:.2f} telea {telea[0]:.2f}; "
          f"low-frequency error patch {ours[1]:.4f} telea {telea[1]:.4f}")  # fmt: skip
    assert ours[0] >= 0.5
    assert ours[1] <= 1.2 * telea[1]
    assert telea[0] < 0.5  # the smooth fill Telea makes loses it (the test can tell them apart)


def test_patch_fill_is_deterministic():
    picture, _, mask = grainy_scene(7, 120, 180)
    a = inpaint_background(picture, mask)
    b = inpaint_background(picture, mask)
    assert np.array_equal(a, b)


def test_the_hole_grows_over_ink_outside_the_mask():
    """An outline reaching 6 px outside the mask (the default dilation is 3 px here): no
    ink is left in the plate (every pixel up to 8 px out is background-bright)."""
    import cv2

    picture, bg, mask = grainy_scene(5, ink=6)
    plate = inpaint_background(picture, mask)
    luma = np.array([0.2126, 0.7152, 0.0722], np.float32)
    m = mask.astype(np.uint8)
    band = (cv2.dilate(m, np.ones((17, 17), np.uint8)) > 0) & ~mask
    floor = float((bg @ luma)[band].min())  # the darkest true background there
    before, after = float((picture @ luma)[band].min()), float((plate @ luma)[band].min())
    print(f"band: picture min {before:.3f}, plate min {after:.3f}, background min {floor:.3f}")
    assert before < floor - 0.2  # there is ink to remove
    assert after >= floor - 0.05
