"""2D joint readers: our JSON, AnimatedDrawings char_cfg.yaml, COCO keypoints.

Real files from ../shared/data/pictures (ad_char1, ad_char2, ad_char5, COCO image
785) are checked against values read from them here (yaml/json), against their
masks and against anatomy (left/right, head above hips); small generated files
cover every error.
"""

from __future__ import annotations

import json
import logging
import re

import cv2
import numpy as np
import pytest
import yaml

import usdanim.image.joint_formats as j2d
from usdanim.errors import InputError
from usdanim.image.joints2d import Joints2D, read_joints

AD_CHARS = ("ad_char1", "ad_char2")


def _ad(shared_data, name):
    folder = shared_data / "pictures" / name
    cfg = yaml.safe_load((folder / "char_cfg.yaml").read_text())
    locs = {j["name"]: j["loc"] for j in cfg["skeleton"]}
    mask = cv2.imread(str(folder / "mask.png"), cv2.IMREAD_GRAYSCALE) > 127
    return folder / "char_cfg.yaml", cfg, locs, mask


@pytest.mark.parametrize("name", AD_CHARS)
def test_animated_drawings_humanoids(shared_data, name):
    path, cfg, locs, mask = _ad(shared_data, name)
    joints = read_joints(path, size=(cfg["width"], cfg["height"]))
    assert joints.format == "animated_drawings" and joints.source == str(path)
    assert len(joints) == 15  # 16 AD joints; root is the same point as hip
    assert set(joints.names) == {
        "Hips", "Neck", "Head", "LeftArm", "LeftForeArm", "LeftHand", "RightArm",
        "RightForeArm", "RightHand", "LeftUpLeg", "LeftLeg", "LeftFoot", "RightUpLeg",
        "RightLeg", "RightFoot",
    }  # fmt: skip
    pairs = {"LeftHand": "left_hand", "RightFoot": "right_foot", "Hips": "hip",
             "Neck": "torso", "LeftArm": "left_shoulder"}  # fmt: skip
    for ours, theirs in pairs.items():
        assert np.allclose(joints.get(ours), np.array(locs[theirs]) + 0.5)
    # AD's neck is the middle of the head: Head (its base) halfway from torso to neck
    mid = (np.array(locs["torso"]) + np.array(locs["neck"])) / 2 + 0.5
    assert np.allclose(joints.get("Head"), mid)
    # the character's left is on the picture's right; head above neck above hips
    d = joints.as_dict()
    assert d["LeftHand"][0] > d["RightHand"][0] and d["LeftFoot"][0] > d["RightFoot"][0]
    assert d["Head"][1] < d["Neck"][1] < d["Hips"][1] < d["LeftFoot"][1]
    # every joint on (or within 3 px of) the character's mask
    dist = cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 5)
    for n, (x, y) in d.items():
        assert dist[int(y), int(x)] <= 3.0, n


def test_six_armed_bug_maps_what_maps(shared_data, caplog):
    path, cfg, locs, mask = _ad(shared_data, "ad_char5")
    with caplog.at_level(logging.WARNING, logger="usdanim.image.joints2d"):
        joints = read_joints(path, size=(cfg["width"], cfg["height"]))
    assert set(joints.names) == {"Hips", "Neck", "Head", "LeftUpLeg", "LeftLeg", "LeftFoot",
                                 "RightUpLeg", "RightLeg", "RightFoot"}  # fmt: skip
    warned = " ".join(r.getMessage() for r in caplog.records)
    assert "18 AnimatedDrawings joint(s)" in warned
    for arm in ("right_shoulder1", "left_hand3", "left_elbow2"):
        assert arm in warned
    assert np.allclose(joints.get("LeftFoot"), np.array(locs["left_foot"]) + 0.5)


def test_animated_drawings_size_and_scale(shared_data):
    path, cfg, locs, _ = _ad(shared_data, "ad_char1")
    with pytest.raises(InputError, match=r"for a 508x602 picture but the picture is 500x600"):
        read_joints(path, size=(500, 600))
    half = read_joints(path, size=(508, 602), scale=0.5)
    assert np.allclose(half.get("LeftHand"), (np.array(locs["left_hand"]) + 0.5) / 2)
    # without a size the file's own width/height bound the joints
    assert len(read_joints(path)) == 15


def _coco(shared_data):
    path = shared_data / "pictures" / "coco_000000000785" / "test_coco.json"
    data = json.loads(path.read_text())
    return path, data


def test_coco_785(shared_data):
    path, data = _coco(shared_data)
    ann = next(a for a in data["annotations"] if a["image_id"] == 785)
    kp = np.array(ann["keypoints"], dtype=float).reshape(17, 3)
    names = data["categories"][0]["keypoints"]
    at = {n: kp[i, :2] + 0.5 for i, n in enumerate(names)}
    by_name = read_joints(path, size=(640, 425), image="/some/folder/000000000785.jpg")
    by_id = read_joints(path, size=(640, 425), image_id=785)
    assert by_name.as_dict() == by_id.as_dict()
    j = by_name.as_dict()
    assert by_name.format == "coco" and len(by_name) == 15
    assert np.allclose(j["LeftArm"], at["left_shoulder"])
    assert np.allclose(j["RightFoot"], at["right_ankle"])
    assert np.allclose(j["Hips"], (at["left_hip"] + at["right_hip"]) / 2)
    neck = (at["left_shoulder"] + at["right_shoulder"]) / 2
    assert np.allclose(j["Neck"], neck)
    ears = (at["left_ear"] + at["right_ear"]) / 2
    assert np.allclose(j["Head"], neck + 0.7 * (ears - neck))
    # left on the picture's right (the skier faces the camera), head above the hips
    assert j["LeftArm"][0] > j["RightArm"][0] and j["LeftUpLeg"][0] > j["RightUpLeg"][0]
    assert j["Head"][1] < j["Neck"][1] < j["Hips"][1]
    x, y, w, h = ann["bbox"]
    for name, (px, py) in j.items():
        assert x - 1 <= px <= x + w + 1 and y - 1 <= py <= y + h + 1, name


def test_coco_picks_the_most_annotated_person(shared_data, caplog):
    path, data = _coco(shared_data)
    with caplog.at_level(logging.WARNING, logger="usdanim.image.joints2d"):
        joints = read_joints(path, size=(500, 333), image_id=40083)
    best = max((a for a in data["annotations"] if a["image_id"] == 40083),
               key=lambda a: sum(v > 0 for v in a["keypoints"][2::3]))  # fmt: skip
    assert "3 people" in caplog.text or "2 people" in caplog.text
    assert f"annotation {best['id']}" in caplog.text
    # keypoints with visibility 0 are skipped: this person has no ankles
    kp = np.array(best["keypoints"]).reshape(17, 3)
    assert kp[15, 2] == 0 and kp[16, 2] == 0
    assert joints.get("LeftFoot") is None and joints.get("RightFoot") is None
    assert np.allclose(joints.get("LeftHand"), kp[9, :2] + 0.5)


def test_coco_errors(shared_data, tmp_path):
    path, data = _coco(shared_data)
    with pytest.raises(InputError, match=r"has no image named 000000000001\.jpg.*785") as e:
        read_joints(path, image="000000000001.jpg")
    assert str(path) in str(e.value)
    with pytest.raises(InputError, match=r"has no image with id 7"):
        read_joints(path, image_id=7)
    with pytest.raises(InputError, match="annotates several"):
        read_joints(path)
    with pytest.raises(InputError, match=r"COCO image 785 is for a 640x425 picture"):
        read_joints(path, size=(320, 212), image_id=785)
    empty = dict(data, annotations=[a for a in data["annotations"] if a["image_id"] != 785])
    f = tmp_path / "noperson.json"
    f.write_text(json.dumps(empty))
    with pytest.raises(InputError, match="no person with labelled keypoints"):
        read_joints(f, image_id=785)
    outside = json.loads(json.dumps(data))
    ann = next(a for a in outside["annotations"] if a["image_id"] == 785)
    ann["keypoints"][9 * 3] = 700  # left_wrist x beyond the 640-px width
    f = tmp_path / "outside.json"
    f.write_text(json.dumps(outside))
    with pytest.raises(InputError, match=r"left_wrist: joint at \(700\.5, .*outside the 640x425"):
        read_joints(f, image_id=785)


def test_our_json_round_trip(tmp_path):
    from usdanim.image.sample import render_sample

    sample = render_sample()
    f = tmp_path / "j.json"
    f.write_text(sample.joints_json())
    joints = read_joints(f, size=(512, 768))
    assert joints.format == "json"
    assert list(joints.names) == list(sample.joints)
    for n, (x, y) in sample.joints.items():
        assert joints.get(n) == pytest.approx((x, y), abs=1e-4)  # the file rounds to 1e-4
    assert np.allclose(read_joints(f, scale=2.0).points, joints.points * 2)
    # a template with its own names
    g = tmp_path / "mixamo.json"
    g.write_text('{"joints": {"mixamorig:Hips": [10, 20]}}')
    j = read_joints(g, joint_names=["mixamorig:Hips", "mixamorig:Head"])
    assert j.as_dict() == {"mixamorig:Hips": (10.0, 20.0)}


def _write(tmp_path, name, text):
    f = tmp_path / name
    f.write_text(text)
    return f


@pytest.mark.parametrize(
    ("name", "text", "pattern"),
    [
        ("a.json", '{"joints": {\n  "Hips": [1, 2],\n  "LeftHnad": [3, 4]\n}}',
         r"a\.json:3: LeftHnad: not a joint of the template; did you mean 'LeftHand'\?"),
        ("b.json", '{"joints": {\n  "Hips": [1, 2],\n  "Head": [3, 900]\n}}',
         r"b\.json:3: Head: joint at \(3, 900\) lies outside the 100x200 picture"),
        ("c.json", '{"joints": {\n  "Hips": [1, 2],,\n}}', r"c\.json:2: not valid JSON"),
        ("d.json", '{"joints": {\n  "Hips": [1, 2],\n  "Hips": [3, 4]\n}}',
         r"d\.json:2: Hips: the name is given twice"),
        ("e.json", '{"joints": {"Hips": [1, "x"]}}', r"Hips: a joint position must be \[x, y\]"),
        ("f.json", '{"joints": {}}', r"f\.json:1: expected \{\"joints\""),
        ("g.json", "[1, 2]", r"not a joints file"),
        ("h.yaml", "width: 100\nheight: 200\nskeleton:\n- name: hip\n  loc: [1, 2\n",
         r"h\.yaml:\d+: not valid YAML"),
        ("i.yaml", "width: 100\nheight: 200\nskeleton:\n- name: hip\n  loc: [1, 2]\n"
         "- name: neck\n  loc: [1]\n", r"i\.yaml:6: neck: loc must be \[x, y\]"),
        ("j.yaml", "width: 100\nheight: 200\nskeleton:\n- name: hip\n  loc: [1, 2]\n"
         "- name: left_hand\n  loc: [150, 20]\n",
         r"j\.yaml:6: left_hand: joint at \(150\.5, 20\.5\) lies outside .*joint LeftHand"),
        ("k.yaml", "width: 100\nheight: 200\nbones: []\n", r"expected an AnimatedDrawings"),
        ("l.yaml", "width: 100\nheight: 200\nskeleton:\n- name: shoulder9\n  loc: [1, 2]\n",
         r"no joint of the file maps"),
        ("m.txt", "Hips 1 2", r"unknown joints file type '\.txt'"),
    ],
)  # fmt: skip
def test_bad_files(tmp_path, name, text, pattern):
    f = _write(tmp_path, name, text)
    with pytest.raises(InputError, match=pattern) as e:
        read_joints(f, size=(100, 200))
    assert str(f) in str(e.value)
    assert "\n" not in str(e.value)


def test_unknown_names_listed_once(tmp_path):
    f = _write(tmp_path, "u.json", '{"joints": {"Kopf": [1, 2], "Hals": [2, 3], "Hips": [1, 1]}}')
    with pytest.raises(InputError, match=r"Kopf: not a joint of the template \(and 1 more: Hals\)"):
        read_joints(f)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="joints file not found"):
        read_joints(tmp_path / "nope.json")


def test_animated_drawings_against_a_template_without_those_joints(shared_data, caplog):
    path, cfg, _, _ = _ad(shared_data, "ad_char1")
    with caplog.at_level(logging.WARNING, logger="usdanim.image.joints2d"):
        j = read_joints(path, joint_names=["Hips", "Head", "Spine"])
    assert set(j.names) == {"Hips", "Head"}
    assert "LeftHand" in caplog.text
    with pytest.raises(InputError, match="no joint of the file maps"):
        read_joints(path, joint_names=["mixamorig:Hips"])


def test_joints2d_validation():
    with pytest.raises(ValueError, match="unique"):
        Joints2D(("Hips", "Hips"), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="2 names but 1 points"):
        Joints2D(("Hips", "Head"), np.zeros((1, 2)))
    j = Joints2D(("Hips",), [[1.0, 2.0]], "x", "coco")
    assert not j.points.flags.writeable and j.get("Head") is None


def _doc_table(doc: str, first: str) -> dict[str, str | None]:
    """Rows of the reST table in ``doc`` whose header starts with ``first``."""
    block = doc[doc.index(first) :]
    rows, rules = {}, 0
    for line in block.splitlines():
        if line.startswith("=="):
            rules += 1
            if rules == 2:  # the header line comes first, then the rule above the rows
                break
            continue
        if rules == 1 and line.strip():
            parts = re.split(r"\s{2,}", line.strip())
            rows[parts[0]] = None if parts[1] == "\\-" else parts[1]
    return rows


def test_docstring_tables_match_the_dicts():
    doc = j2d.__doc__
    assert _doc_table(doc, "AnimatedDrawings    template") == j2d.ANIMATED_DRAWINGS_JOINTS
    assert _doc_table(doc, "COCO            template") == j2d.COCO_JOINTS
    builtin = {n for n, _, _ in __import__("usdanim.template.builtin").template.builtin.JOINTS}
    targets = {v for v in j2d.ANIMATED_DRAWINGS_JOINTS.values() if v}
    targets |= {v for v in j2d.COCO_JOINTS.values() if v} | set(j2d.COCO_DERIVED) | {"Head"}
    targets |= set(j2d.ANIMATED_DRAWINGS_DERIVED)
    assert targets <= builtin
