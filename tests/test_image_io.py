"""Reading pictures into the working space (sRGB float32), orientation, resizing, writing."""

import numpy as np
import OpenImageIO as oiio  # noqa: N813 (the conventional name)
import pytest

from usdanim.errors import InputError
from usdanim.image.io import Picture, read_mask, read_picture, write_image


def _write_raw(path, data, fmt, **attrs):
    """Write ``data`` (H, W, C) with OpenImageIO directly (independent of write_image)."""
    h, w, c = data.shape
    spec = oiio.ImageSpec(w, h, c, fmt)
    for key, value in attrs.items():
        spec.attribute(key, value)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec)
    assert out.write_image(np.ascontiguousarray(data))
    out.close()


def _srgb(x):
    """IEC 61966-2-1 encoding, written out here as the reference."""
    x = np.asarray(x, dtype=np.float64)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)


def _ramp(h=6, w=10):
    rng = np.random.default_rng(3)
    return (rng.random((h, w, 3)) * 255).astype(np.uint8)


def test_8bit_png_round_trip(tmp_path):
    data = _ramp()
    write_image(tmp_path / "a.png", data)
    pic = read_picture(tmp_path / "a.png")
    assert pic.size == (10, 6) and pic.rgb.dtype == np.float32 and pic.alpha is None
    np.testing.assert_array_equal(pic.to_uint8(), data)
    assert pic.scale == 1.0 and pic.original_size == (10, 6)
    assert not pic.rgb.flags.writeable


def test_16bit_png_is_normalised(tmp_path):
    data = (np.random.default_rng(4).random((5, 7, 3)) * 65535).astype(np.uint16)
    _write_raw(tmp_path / "b.png", data, oiio.UINT16)
    pic = read_picture(tmp_path / "b.png")
    np.testing.assert_allclose(pic.rgb, data / 65535.0, atol=1e-6)


def test_grey_and_grey_alpha(tmp_path):
    grey = np.arange(12, dtype=np.uint8).reshape(3, 4, 1) * 20
    _write_raw(tmp_path / "g.png", grey, oiio.UINT8)
    pic = read_picture(tmp_path / "g.png")
    assert pic.rgb.shape == (3, 4, 3)
    np.testing.assert_allclose(pic.rgb[..., 1], grey[..., 0] / 255.0, atol=1e-6)
    ga = np.concatenate([grey, 255 - grey], axis=2)
    _write_raw(tmp_path / "ga.png", ga, oiio.UINT8)
    pic = read_picture(tmp_path / "ga.png")
    np.testing.assert_allclose(pic.alpha, (255 - grey[..., 0]) / 255.0, atol=1e-6)


def test_rgba_keeps_alpha_apart(tmp_path):
    data = np.concatenate([_ramp(), np.full((6, 10, 1), 128, np.uint8)], axis=2)
    _write_raw(tmp_path / "c.png", data, oiio.UINT8, **{"oiio:UnassociatedAlpha": 1})
    pic = read_picture(tmp_path / "c.png")
    np.testing.assert_array_equal(pic.to_uint8(), data[..., :3])
    np.testing.assert_allclose(pic.alpha, 128 / 255.0, atol=1e-6)


def test_linear_exr_is_converted_to_srgb(tmp_path):
    lin = np.linspace(0.0, 1.0, 4 * 5 * 3, dtype=np.float32).reshape(4, 5, 3)
    lin[0, 0] = (2.0, 0.5, 0.0)  # HDR white clips to 1
    _write_raw(tmp_path / "d.exr", lin, oiio.FLOAT)
    pic = read_picture(tmp_path / "d.exr")
    assert pic.colorspace.startswith("lin")
    np.testing.assert_allclose(pic.rgb, _srgb(np.clip(lin, 0, 1)), atol=2e-5)
    assert pic.rgb[0, 0, 1] == pytest.approx(0.7353569, abs=1e-5)  # linear 0.5 in sRGB


def test_jpeg_and_tiff_read(tmp_path, shared_data):
    pic = read_picture(shared_data / "pictures" / "coco_000000000785" / "000000000785.jpg")
    assert pic.size == (640, 425) and pic.alpha is None
    data = _ramp()
    _write_raw(tmp_path / "e.tif", data, oiio.UINT8)
    np.testing.assert_array_equal(read_picture(tmp_path / "e.tif").to_uint8(), data)


def test_orientation_metadata_is_applied(tmp_path):
    shown = _ramp(4, 7)
    # EXIF orientation 6: the stored row 0 is the visual right column, stored column 0 the
    # visual top row, i.e. stored[r, c] = shown[c, W - 1 - r] = np.rot90(shown)[r, c].
    stored = np.ascontiguousarray(np.rot90(shown))
    _write_raw(tmp_path / "o.tif", stored, oiio.UINT8, Orientation=6)
    pic = read_picture(tmp_path / "o.tif")
    np.testing.assert_array_equal(pic.to_uint8(), shown)


def test_large_pictures_use_a_working_resolution(tmp_path):
    data = np.zeros((1200, 3000, 3), np.uint8)
    data[:, :1500] = (200, 40, 10)
    data[:, 1500:] = (10, 90, 220)
    write_image(tmp_path / "big.png", data)
    pic = read_picture(tmp_path / "big.png", max_side=2048)
    assert pic.size == (2048, 819) and pic.original_size == (3000, 1200)
    assert pic.scale == pytest.approx(2048 / 3000)
    # flat colours survive, and the colour edge at x = 1500 lands at 1500 * scale = 1024
    np.testing.assert_allclose(pic.to_uint8()[400, 100], (200, 40, 10), atol=1)
    np.testing.assert_allclose(pic.to_uint8()[400, 2000], (10, 90, 220), atol=1)
    row = pic.rgb[400, :, 0]
    assert row[1021] > 0.7 and row[1026] < 0.1
    full = read_picture(tmp_path / "big.png", max_side=0)
    assert full.size == (3000, 1200)


def test_masks_read_threshold_and_check_size(tmp_path):
    m = np.zeros((6, 8), np.uint8)
    m[2:5, 3:7] = 255
    write_image(tmp_path / "m.png", m)
    mask = read_mask(tmp_path / "m.png", (8, 6))
    np.testing.assert_array_equal(mask, m > 0)
    with pytest.raises(InputError, match="8x6 pixels but the picture is 9x6"):
        read_mask(tmp_path / "m.png", (9, 6))
    half = read_mask(tmp_path / "m.png", (4, 3), original_size=(8, 6))
    assert half.shape == (3, 4) and half.sum() == 4


@pytest.mark.parametrize("content", [b"", b"not an image at all", "truncated"])
def test_unreadable_files_raise_input_error(tmp_path, content):
    path = tmp_path / "bad.png"
    if content == "truncated":
        write_image(tmp_path / "ok.png", _ramp(200, 300))
        whole = (tmp_path / "ok.png").read_bytes()
        content = whole[: len(whole) // 2]
    path.write_bytes(content)
    with pytest.raises(InputError, match="bad.png: cannot read the picture"):
        read_picture(path)


def test_missing_file_raises_input_error(tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_picture(tmp_path / "nope.png")


def test_write_is_atomic_and_deterministic(tmp_path):
    with pytest.raises(InputError, match="unsupported image format"):
        write_image(tmp_path / "x.bmpx", _ramp())
    assert list(tmp_path.iterdir()) == []
    write_image(tmp_path / "a.png", _ramp())
    write_image(tmp_path / "b.png", _ramp())
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()
    write_image(tmp_path / "p.exr", np.full((3, 3, 3), 0.25, np.float32))
    assert read_picture(tmp_path / "p.exr").rgb[1, 1, 0] == pytest.approx(_srgb(0.25), abs=1e-4)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png", "b.png", "p.exr"]


def test_picture_validates_shapes():
    with pytest.raises(ValueError):
        Picture(rgb=np.zeros((4, 4)), original_size=(4, 4))
    with pytest.raises(ValueError):
        Picture(rgb=np.zeros((4, 4, 3)), alpha=np.zeros((3, 4)), original_size=(4, 4))
