"""2D joint files (usdanim.fit.joints2d): our JSON, char_cfg.yaml, COCO; bad files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import REPO

from usdanim.errors import InputError
from usdanim.fit.joints2d import COCO_KEYPOINTS, joints_to_template, read_joints


@pytest.fixture(scope="module")
def skeleton():
    from usdanim.template import load_template

    return load_template(REPO / "samples" / "template.usda").skeleton


def test_our_json_names_template_joints(tmp_path, skeleton):
    p = tmp_path / "j.json"
    p.write_text(json.dumps({"joints": {"Head": [10, 20.5], "LeftHand": [3, 4]}}))
    kind, joints = read_joints(p)
    assert kind == "names" and joints == {"Head": (10.0, 20.5), "LeftHand": (3.0, 4.0)}
    assert joints_to_template(kind, joints, skeleton) == joints
    p.write_text(json.dumps({"joints": {"Tail": [1, 2]}}))
    with pytest.raises(InputError, match="'Tail' is not in the template") as err:
        joints_to_template(*read_joints(p), skeleton, path=p)
    assert err.value.element == "Tail"


@pytest.mark.parametrize(
    "text, match, line",
    [
        ('{"joints": {"Head": [1, 2],\n "Neck": [1, }}', "not valid JSON", 2),
        ('{"joints": {"Head": [1]}}', "pair of numbers", None),
        ('{"points": {}}', "expected", None),
    ],
)
def test_bad_json_is_one_clear_error(tmp_path, text, match, line):
    p = tmp_path / "bad.json"
    p.write_text(text)
    with pytest.raises(InputError, match=match) as err:
        read_joints(p)
    assert err.value.path == str(p) and err.value.line == line


def test_animated_drawings_roles(tmp_path, skeleton):
    p = tmp_path / "char_cfg.yaml"
    p.write_text(
        "height: 10\nwidth: 10\nskeleton:\n"
        "- {name: root, parent: null, loc: [4, 5]}\n"
        "- {name: hip, parent: root, loc: [4, 5]}\n"
        "- {name: torso, parent: hip, loc: [4, 2]}\n"
        "- {name: neck, parent: torso, loc: [4, 1]}\n"
        "- {name: left_hand, parent: torso, loc: [8, 3]}\n"
        "- {name: right_foot, parent: root, loc: [2, 9]}\n"
    )
    kind, roles = read_joints(p)
    assert kind == "roles"
    joints = joints_to_template(kind, roles, skeleton)
    # pixel indices -> pixel centres; the character's left is the picture's right
    assert joints == {"Hips": (4.5, 5.5), "Neck": (4.5, 2.5), "Head": (4.5, 1.5),
                      "LeftHand": (8.5, 3.5), "RightFoot": (2.5, 9.5)}  # fmt: skip
    p.write_text("skeleton: [\n")
    with pytest.raises(InputError, match="not valid YAML"):
        read_joints(p)


def test_coco_keypoints_pick_the_picture_and_skip_unlabelled(tmp_path, skeleton):
    kp = np.zeros((17, 3))
    kp[:, :2] = np.arange(34).reshape(17, 2)
    kp[:, 2] = 2
    kp[COCO_KEYPOINTS.index("right_knee"), 2] = 0  # not labelled
    other = np.zeros((17, 3))
    data = {
        "images": [{"id": 1, "file_name": "a.jpg"}, {"id": 2, "file_name": "b.jpg"}],
        "annotations": [
            {"id": 10, "image_id": 1, "keypoints": other.ravel().tolist(), "num_keypoints": 0},
            {"id": 11, "image_id": 2, "keypoints": kp.ravel().tolist(), "num_keypoints": 16},
        ],
    }
    p = tmp_path / "coco.json"
    p.write_text(json.dumps(data))
    kind, roles = read_joints(p, picture="b.jpg")
    joints = joints_to_template(kind, roles, skeleton)
    ls, rs = (
        kp[COCO_KEYPOINTS.index("left_shoulder"), :2],
        kp[COCO_KEYPOINTS.index("right_shoulder"), :2],
    )
    assert joints["LeftArm"] == tuple(ls) and joints["RightArm"] == tuple(rs)
    assert joints["Neck"] == pytest.approx(tuple((ls + rs) / 2))
    assert joints["LeftHand"] == tuple(kp[COCO_KEYPOINTS.index("left_wrist"), :2])
    assert "RightLeg" not in joints and "LeftLeg" in joints
    with pytest.raises(InputError, match="no person with keypoints for c.jpg"):
        read_joints(p, picture="c.jpg")
