"""``usdanim fit`` on every picture in ../shared/data/pictures with a mask and 2D joints.

Each case runs the command line with the built-in template (samples/template.usda
is it, at 10k vertices) and scores the WRITTEN stage: its character rendered
through its ``/Picture/Camera`` (alpha > 0.5) against the picture's mask (IoU),
and its Skeleton as OpenUSD evaluates it, seen through that camera, against the
annotated joints (mean distance over the mask's height).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fit_cases import (
    TEMPLATE,
    coco_skier,
    iou,
    joint_error,
    seen_through_camera,
    stage_joint_pixels,
)

from usdanim.app.inputs import read_joints
from usdanim.fit.joints.joints2d import joints_to_template

# Regression bars about two points below the IoU measured (comment) with `pytest -s`;
# the given joints are obeyed exactly (mean error measured 0.00 % of the height).
IOU_BARS = {"ad_char1": 0.985, "ad_char2": 0.955, "coco_785": 0.975}  # 0.9955 0.9678 0.9894
JOINT_ERROR_BAR = 0.001

pytestmark = pytest.mark.slow  # whole commands end to end (pyproject markers)


@pytest.fixture(scope="module")
def skeleton():
    from usdanim.app.template import load_template

    return load_template(TEMPLATE).skeleton


def _fit_and_score(run_cli, tmp_path, picture, mask_path, joints_path, skeleton, size, *,
                   picture_name=None):  # fmt: skip
    from usdanim.image.io import read_mask

    out = tmp_path / "character.usda"
    r = run_cli("fit", "--image", picture, "--mask", mask_path, "--joints", joints_path,
                "--template", TEMPLATE, "-o", out)  # fmt: skip
    assert r.code == 0, r.err
    from usdanim.usd.validate import errors_only, validate_file

    assert errors_only(validate_file(out)) == []
    mask = read_mask(mask_path, size)
    kind, roles = read_joints(joints_path, picture=picture_name)
    joints = joints_to_template(kind, roles, skeleton)
    # every given joint is obeyed: within 1 px through the stage's camera (OpenUSD)
    seen = stage_joint_pixels(out)
    worst = max(float(np.linalg.norm(seen[n] - np.asarray(xy, float))) for n, xy in joints.items())
    print(f"\n{Path(picture).name}: given joints within {worst:.4f} px")
    assert worst <= 1.0
    return iou(seen_through_camera(out), mask), joint_error(out, joints, mask)


@pytest.mark.parametrize("name", ["ad_char1", "ad_char2"])
def test_animated_drawings_characters(run_cli, tmp_path, shared_data, skeleton, name):
    import yaml

    folder = shared_data / "pictures" / name
    cfg = yaml.safe_load((folder / "char_cfg.yaml").read_text())
    score, err = _fit_and_score(run_cli, tmp_path, folder / "texture.png", folder / "mask.png",
                                folder / "char_cfg.yaml", skeleton,
                                (cfg["width"], cfg["height"]))  # fmt: skip
    print(f"\n{name}: IoU {score:.4f} through the stage's camera, mean joint error "
          f"{err:.2%} of the height")  # fmt: skip
    assert score >= IOU_BARS[name]
    assert err <= JOINT_ERROR_BAR


def test_coco_skier(run_cli, tmp_path, shared_data, skeleton):
    from usdanim.image.io import write_image

    folder, w, h, mask = coco_skier(shared_data)
    write_image(tmp_path / "mask.png", mask)
    score, err = _fit_and_score(run_cli, tmp_path, folder / "000000000785.jpg",
                                tmp_path / "mask.png", folder / "test_coco.json", skeleton,
                                (w, h), picture_name="000000000785.jpg")  # fmt: skip
    print(f"\ncoco 785: IoU {score:.4f} through the stage's camera, mean joint error "
          f"{err:.2%} of the height")  # fmt: skip
    assert score >= IOU_BARS["coco_785"]
    assert err <= JOINT_ERROR_BAR
