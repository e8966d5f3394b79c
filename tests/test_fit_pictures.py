"""Fitting the built-in template to the real pictures in ../shared/data/pictures.

Each case: the picture's mask -> contour loop (usdanim.image.contour), its 2D
joints (char_cfg.yaml or COCO keypoints, usdanim.app.inputs) -> placement
and pose, then steps 3-7. Scores: IoU of the fitted mesh seen through the
stage's camera against the mask, and the mean distance of the fitted joints
to the annotated ones, as a fraction of the figure's height in the mask.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO
from fit_cases import coco_skier

from usdanim.app.inputs import read_joints
from usdanim.fit.body.pipeline import fit_template
from usdanim.fit.joints.joints2d import joints_to_template
from usdanim.fit.raster import template_mask
from usdanim.image.contour import contour_loop

# Regression bars about two points below the IoU measured (comment) with `pytest -s`;
# the given joints are obeyed exactly (mean error measured 0.00 % of the height).
IOU_BARS = {"ad_char1": 0.985, "ad_char2": 0.955, "coco_785": 0.975}  # 0.9952 0.9650 0.9875
JOINT_ERROR_BAR = 0.001

pytestmark = pytest.mark.slow  # whole commands end to end (pyproject markers)


@pytest.fixture(scope="module")
def template():
    from usdanim.app.template import load_template

    return load_template(REPO / "samples" / "template.usda")


def _contour(mask: np.ndarray) -> np.ndarray:
    rough = contour_loop(mask).points
    perimeter = float(np.sum(np.linalg.norm(rough - np.roll(rough, 1, axis=0), axis=1)))
    return contour_loop(mask, count=int(perimeter)).points


def _score(template, mask, joints, result):
    fitted = template_mask(result.points, template.faces, result.camera)
    iou = float(np.sum(fitted & mask) / np.sum(fitted | mask))
    names = list(template.skeleton.names)
    px = result.camera.world_to_pixel(result.joints)
    err = [np.linalg.norm(px[names.index(n)] - np.asarray(xy)) for n, xy in joints.items()]
    height = float(np.ptp(np.argwhere(mask)[:, 0]))
    return iou, float(np.mean(err)) / height


def _fit_ad(template, folder):
    import yaml

    from usdanim.image.io import read_mask

    cfg = yaml.safe_load((folder / "char_cfg.yaml").read_text())
    mask = read_mask(folder / "mask.png", (cfg["width"], cfg["height"]))
    kind, roles = read_joints(folder / "char_cfg.yaml")
    joints = joints_to_template(kind, roles, template.skeleton)
    result = fit_template(template, _contour(mask), (cfg["width"], cfg["height"]), joints2d=joints)
    return _score(template, mask, joints, result)


@pytest.mark.parametrize("name", ["ad_char1", "ad_char2"])
def test_animated_drawings_characters(template, shared_data, name):
    iou, err = _fit_ad(template, shared_data / "pictures" / name)
    print(f"{name}: IoU {iou:.4f}, mean joint error {err:.2%} of the height")
    assert iou >= IOU_BARS[name]
    assert err <= JOINT_ERROR_BAR


def test_coco_skier(template, shared_data):
    folder, w, h, mask = coco_skier(shared_data)
    kind, roles = read_joints(folder / "test_coco.json", picture="000000000785.jpg")
    joints = joints_to_template(kind, roles, template.skeleton)
    result = fit_template(template, _contour(mask), (w, h), joints2d=joints)
    iou, err = _score(template, mask, joints, result)
    print(f"coco 785: IoU {iou:.4f}, mean joint error {err:.2%} of the height")
    assert iou >= IOU_BARS["coco_785"]
    assert err <= JOINT_ERROR_BAR
