"""Cut-outs against exact masks (generated pictures) and given masks (real drawings, COCO)."""

import json

import numpy as np
import pytest

from usdanim.errors import InputError
from usdanim.image.contour import rasterize_loop
from usdanim.image.cutout import (
    check_mask,
    check_rect,
    classify_kind,
    cut_out,
    grabcut,
    grow_rect,
)
from usdanim.image.io import read_mask, read_picture
from usdanim.image.sample import SampleParams, render_sample

# Regression bars a few points below the IoU measured (in the comment) with
# `pytest -s tests/test_cutout.py`; a change to the cut-out that moves them re-measures.
DRAWING_BARS = {"ad_char1": 0.94, "ad_char2": 0.945, "ad_char5": 0.945}  # 0.9586 0.9649 0.9659


def _iou(a, b):
    return float((a & b).sum() / (a | b).sum())


def _bbox(mask):
    ys, xs = np.nonzero(mask)
    return int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1)


@pytest.mark.parametrize(
    "params",
    [
        SampleParams(),  # IoU 0.9967
        SampleParams(noise=0.03, seed=2, arm_angle=(30.0, 55.0)),  # 0.9971
        SampleParams(width=400, height=600, girth=1.2, figure_height=0.75, knee_bend=(10.0, 0.0)),
        # 0.9961
    ],
    ids=["default", "noisy", "stout"],
)
def test_grabcut_from_a_rectangle_matches_the_exact_mask(params):
    s = render_sample(params)
    size = (params.width, params.height)
    rect = grow_rect(_bbox(s.mask), 0.05, size)
    cut = cut_out(s.image, rect=check_rect(rect, size))
    iou = _iou(cut.mask, s.mask)
    print(
        f"sample {params.width}x{params.height} seed {params.seed}: "
        f"GrabCut from {rect}: IoU {iou:.4f}"
    )
    assert cut.method == "grabcut" and cut.kind == "photo"
    assert iou >= 0.99


@pytest.mark.parametrize("name", sorted(DRAWING_BARS))
def test_real_drawings_from_their_grown_bounding_rectangle(shared_data, name):
    folder = shared_data / "pictures" / name
    pic = read_picture(folder / "texture.png")
    truth = read_mask(folder / "mask.png", pic.size)
    rect = grow_rect(_bbox(truth), 0.05, pic.size)
    cut = cut_out(pic.rgb, rect=check_rect(rect, pic.size))  # kind chosen automatically
    iou = _iou(cut.mask, truth)
    print(f"{name}: kind {cut.kind}, method {cut.method}, rect {rect}: IoU {iou:.4f}")
    assert cut.kind == "drawing" and cut.method == "drawing"
    assert iou >= DRAWING_BARS[name]


def test_coco_photo_is_reported(shared_data):
    folder = shared_data / "pictures" / "coco_000000000785"
    pic = read_picture(folder / "000000000785.jpg")
    data = json.loads((folder / "test_coco.json").read_text())
    ann = next(a for a in data["annotations"] if a["image_id"] == 785)
    truth = np.zeros((pic.height, pic.width), bool)
    for poly in ann["segmentation"]:  # COCO polygons: pixel coordinates, corner origin
        truth |= rasterize_loop(np.array(poly, float).reshape(-1, 2), pic.size)
    rect = grow_rect(_bbox(truth), 0.05, pic.size)
    cut = cut_out(pic.rgb, rect=check_rect(rect, pic.size), kind="photo")
    iou = _iou(cut.mask, truth)
    auto_kind = classify_kind(pic.rgb)
    print(f"COCO 785 (photo path, GrabCut) from rect {rect}: IoU {iou:.4f}; auto kind {auto_kind}")
    assert cut.kind == "photo" and cut.method == "grabcut"
    assert auto_kind == "photo"  # the automatic choice agrees: a photograph
    # measured 0.7878 at the 0.25 MP working size (0.8256 at full size; 0.79-0.89 at working
    # sizes of 0.05-0.25 MP): a person on skis against snow, from a rectangle
    assert iou >= 0.77


def test_kind_classification():
    assert classify_kind(render_sample().image) == "photo"


def test_scribbles_steer_grabcut():
    s = render_sample(SampleParams(width=256, height=384))
    rect = grow_rect(_bbox(s.mask), 0.05, (256, 384))
    bg = np.zeros_like(s.mask)
    bg[: int(s.joints["Neck"][1])] = True  # "everything above the neck is background"
    cut = cut_out(s.image, rect=rect, bg=bg)
    assert not cut.mask[: int(s.joints["Neck"][1])].any()
    assert cut.mask[int(s.joints["Hips"][1]), int(s.joints["Hips"][0])]
    fg = np.zeros_like(s.mask)
    fg[5:15, 5:15] = True  # a piece of the sky said to be foreground stays foreground
    assert cut_out(s.image, rect=rect, fg=fg).mask[5:15, 5:15].all()


@pytest.mark.parametrize(
    "params",
    [
        SampleParams(width=640, height=960),  # IoU full size 0.9972, working size 0.9972
        SampleParams(
            width=640,
            height=960,
            noise=0.04,
            seed=3,
            arm_angle=(-20.0, 60.0),
            elbow_bend=(50.0, 10.0),
            girth=1.4,
        ),  # IoU full size 0.9977, working size 0.9980
    ],
    ids=["default", "noisy-stout"],
)
def test_grabcut_working_size_keeps_the_full_size_cut(params):
    """A 0.6 MP photo is cut at the 0.25 MP working size (GRABCUT_WORK_PIXELS) and
    re-decided along the edge at full size: against the exact mask, within 0.01 of
    GrabCut at full size, and the scribbles still hold at full resolution."""
    s = render_sample(params)
    size = (params.width, params.height)
    rect = check_rect(grow_rect(_bbox(s.mask), 0.05, size), size)
    full = grabcut(s.image, rect, work_pixels=None)
    bg = np.zeros_like(s.mask)
    bg[: int(s.joints["Neck"][1])] = True
    working = grabcut(s.image, rect)
    steered = grabcut(s.image, rect, bg=bg)
    iou_full, iou_working = _iou(full, s.mask), _iou(working, s.mask)
    print(f"{params.seed}: full size IoU {iou_full:.4f}, working size {iou_working:.4f}")
    assert iou_working >= 0.99 and iou_working >= iou_full - 0.01
    assert not steered[bg].any()  # a full-resolution scribble is obeyed pixel for pixel


def test_automatic_guess_is_reported_as_a_guess():
    s = render_sample(SampleParams(width=256, height=384))
    cut = cut_out(s.image)
    print(f"guessed cut-out of the sample: IoU {_iou(cut.mask, s.mask):.4f}, rect {cut.rect}")
    assert cut.guessed and cut.method == "guess"
    assert _iou(cut.mask, s.mask) >= 0.98  # measured 0.9931


def test_mask_and_alpha_sources():
    s = render_sample(SampleParams(width=128, height=192))
    assert cut_out(s.image, mask=s.mask).method == "mask"
    cut = cut_out(s.image, alpha=s.mask.astype(np.float32))
    assert cut.method == "alpha" and np.array_equal(cut.mask, s.mask)
    # a fully opaque alpha says nothing: the cut-out falls back to the rectangle
    rect = grow_rect(_bbox(s.mask), 0.05, (128, 192))
    assert cut_out(s.image, alpha=np.ones((192, 128), np.float32), rect=rect).method == "grabcut"


def test_bad_inputs():
    with pytest.raises(InputError, match="outside the 100x80 picture"):
        check_rect((200, 10, 50, 50), (100, 80))
    with pytest.raises(InputError, match="positive"):
        check_rect((10, 10, 0, 50), (100, 80))
    assert check_rect((-10, -5, 50, 50), (100, 80)) == (0, 0, 40, 45)
    with pytest.raises(InputError, match="empty"):
        check_mask(np.zeros((4, 4), bool))
    with pytest.raises(InputError, match="whole picture"):
        check_mask(np.ones((4, 4), bool))
    with pytest.raises(InputError, match="--kind"):
        cut_out(np.zeros((8, 8, 3), np.float32), kind="sketch")


@pytest.mark.parametrize("kind", ["photo", "drawing", "auto"])
def test_a_picture_with_no_foreground_is_an_input_error(kind):
    flat = np.full((120, 100, 3), 0.6, np.float32)
    with pytest.raises(InputError, match="no foreground|no background"):
        cut_out(flat, rect=(20, 20, 60, 80), kind=kind)
    with pytest.raises(InputError, match="no foreground|no background"):
        cut_out(flat, kind=kind)
