"""Cutting a drawing out of a photo of its sheet of paper with no hint (usdanim.image.paper).

The photo is generated (usdanim.image.paper_sample): 12 megapixels, a wooden table,
the sheet with a fibre texture, an ink outline drawing with strokes inside, a
shadow gradient down to 45 % of the light, sensor noise, stored rotated with an
EXIF Orientation tag. Its truth mask is exact (the figure's distance field).
"""

from __future__ import annotations

import numpy as np
import pytest

from usdanim.image.cutout import cut_out
from usdanim.image.io import read_picture
from usdanim.image.paper import find_sheet, paper_cutout
from usdanim.image.paper_sample import paper_photo, write_rotated_jpeg


@pytest.fixture(scope="module")
def photo(tmp_path_factory):
    img, truth = paper_photo()
    path = tmp_path_factory.mktemp("paper") / "photo.jpg"
    write_rotated_jpeg(path, img)
    return path, img, truth


def _iou(a, b) -> float:
    return float(np.sum(a & b) / np.sum(a | b))


def test_exif_rotated_photo_reads_upright(photo):
    path, img, _ = photo
    pic = read_picture(path, max_side=0)
    assert pic.size == (img.shape[1], img.shape[0])
    assert float(np.abs(pic.rgb - img).mean()) < 0.02  # the JPEG's loss only


def test_paper_photo_cut_out_with_no_hint(photo):
    path, _, truth = photo
    pic = read_picture(path, max_side=0)
    cut = cut_out(pic.rgb)
    assert cut.mask.shape == truth.shape
    iou = _iou(cut.mask, truth)
    print(f"\n12 MP paper photo, no hint: IoU {iou:.4f} ({cut.method}, {cut.kind})")
    assert cut.kind == "drawing" and cut.method == "guess"
    assert iou >= 0.9


def test_paper_path_is_not_taken_for_other_pictures(shared_data):
    from usdanim.image.sample import render_sample

    assert paper_cutout(render_sample().image) is None
    coco = read_picture(shared_data / "pictures" / "coco_000000000785" / "000000000785.jpg")
    assert paper_cutout(coco.rgb) is None


def test_sheet_is_found_and_a_uniform_picture_has_none():
    rgb = np.zeros((300, 200, 3), np.uint8)
    rgb[...] = (120, 80, 40)  # a brown table
    rgb[50:250, 40:160] = (235, 233, 225)  # the sheet
    sheet = find_sheet(rgb)
    assert (
        sheet is not None
        and not sheet[~np.pad(np.ones((200, 120), bool), ((50, 50), (40, 40)))].any()
    )
    assert sheet[50:250, 40:160].mean() > 0.99  # the opening rounds its corners a little
    assert find_sheet(np.full((100, 100, 3), 240, np.uint8)) is None
    assert find_sheet(np.full((100, 100, 3), 240, np.uint8), whole=True).all()


def test_cutout_command_writes_the_mask_at_the_pictures_size(run_cli, tmp_path):
    from usdanim.image.io import read_mask

    img, truth = paper_photo(width=1800, height=2400)  # read at 2048 px: the working size
    write_rotated_jpeg(tmp_path / "photo.jpg", img)
    r = run_cli("cutout", tmp_path / "photo.jpg", "-o", tmp_path / "cut.usda",
                "--mask-out", tmp_path / "m.png")  # fmt: skip
    assert r.code == 0, r.err
    assert "sheet of paper" in r.err and "guess (drawing)" in r.out
    mask = read_mask(tmp_path / "m.png", (1800, 2400))
    iou = _iou(mask, truth)
    print(f"\nusdanim cutout, 1800x2400 paper photo, no hint: mask at 1800x2400, IoU {iou:.4f}")
    assert iou >= 0.9
