"""2D joint files (usdanim.app.inputs, fit.joints.joints2d): our JSON, char_cfg.yaml, COCO.

Real files from ../shared/data/pictures (ad_char1, ad_char2, ad_char5, COCO image
785 and 40083) are checked against values read from them here with yaml/json,
against their masks and against anatomy (left/right, head above hips); small
generated files cover every error.
"""

from __future__ import annotations

import json
import logging
import re

import cv2
import numpy as np
import pytest
import yaml
from conftest import REPO

import usdanim.app.inputs as j2d
from usdanim.app.inputs import COCO_KEYPOINTS, read_joints
from usdanim.errors import InputError
from usdanim.fit.joints.joints2d import FileJoints, joints_to_template
from usdanim.skeleton import Skeleton

AD_CHARS = ("ad_char1", "ad_char2")
LOGGER = "usdanim"  # the readers (usdanim.app.inputs) and joints_to_template


@pytest.fixture(scope="module")
def skeleton():
    from usdanim.app.template import load_template

    return load_template(REPO / "samples" / "template.usda").skeleton


def _skeleton(names, parents):
    """A skeleton with other names (identity rest pose: roles follow from names and tree)."""
    return Skeleton(tuple(names), np.array(parents), np.tile(np.eye(4), (len(names), 1, 1)))


def _read(path, skeleton, **kw):
    """The pipeline's two calls: the file, then its joints on the template."""
    return joints_to_template(*read_joints(path, **kw), skeleton, path=path)


# -- our JSON ---------------------------------------------------------------------------


def test_our_json_names_template_joints(tmp_path, skeleton):
    p = tmp_path / "j.json"
    p.write_text(json.dumps({"joints": {"Head": [10, 20.5], "LeftHand": [3, 4]}}))
    kind, joints = read_joints(p)
    assert kind == "names" and joints == {"Head": (10.0, 20.5), "LeftHand": (3.0, 4.0)}
    assert isinstance(joints, FileJoints) and joints.format == "json"
    assert joints.source == str(p)
    assert joints_to_template(kind, joints, skeleton) == joints
    p.write_text(json.dumps({"joints": {"Tail": [1, 2]}}))
    with pytest.raises(InputError, match="'Tail' is not in the template") as err:
        joints_to_template(*read_joints(p), skeleton, path=p)
    assert err.value.element == "Tail"


def test_our_json_round_trip(tmp_path, skeleton):
    from usdanim.image.sample import render_sample

    sample = render_sample()
    f = tmp_path / "j.json"
    f.write_text(sample.joints_json())
    kind, joints = read_joints(f, size=(512, 768))
    assert kind == "names" and joints.format == "json"
    assert list(joints) == list(sample.joints)
    for n, (x, y) in sample.joints.items():
        assert joints[n] == pytest.approx((x, y), abs=1e-4)  # the file rounds to 1e-4
    assert joints_to_template(kind, joints, skeleton) == joints
    # a template with its own names
    g = tmp_path / "mixamo.json"
    g.write_text('{"joints": {"mixamorig:Hips": [10, 20]}}')
    mixamo = _skeleton(["mixamorig:Hips", "mixamorig:Head"], [-1, 0])
    assert _read(g, mixamo) == {"mixamorig:Hips": (10.0, 20.0)}


@pytest.mark.parametrize(
    "text, match, line",
    [
        ('{"joints": {"Head": [1, 2],\n "Neck": [1, }}', "not valid JSON", 2),
        ('{"joints": {"Head": [1]}}', r"must be \[x, y\] \(two finite numbers\)", 1),
        ('{"joints": {"Head": [NaN, 1]}}', r"must be \[x, y\] \(two finite numbers\)", 1),
        ('{"joints": {"Head": [true, 1]}}', r"must be \[x, y\] \(two finite numbers\)", 1),
        ('{"points": {}}', "expected", None),
    ],
)
def test_bad_json_is_one_clear_error(tmp_path, text, match, line):
    p = tmp_path / "bad.json"
    p.write_text(text)
    with pytest.raises(InputError, match=match) as err:
        read_joints(p)
    assert err.value.path == str(p) and err.value.line == line


def test_unknown_names_listed_once(tmp_path, skeleton):
    f = tmp_path / "u.json"
    f.write_text('{"joints": {"Kopf": [1, 2], "Hals": [2, 3], "Hips": [1, 1]}}')
    with pytest.raises(InputError, match=r"Kopf: joint 'Kopf' is not in the template "
                       r"\(and 1 more: Hals\)"):  # fmt: skip
        _read(f, skeleton)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="joints file not found"):
        read_joints(tmp_path / "nope.json")


# -- AnimatedDrawings -------------------------------------------------------------------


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
    assert kind == "roles" and roles.format == "animated_drawings"
    joints = joints_to_template(kind, roles, skeleton)
    # pixel indices -> pixel centres; the character's left is the picture's right;
    # Head (the base of the head) halfway from torso to neck (the middle of the head)
    assert joints == {"Hips": (4.5, 5.5), "Neck": (4.5, 2.5), "Head": (4.5, 2.0),
                      "LeftHand": (8.5, 3.5), "RightFoot": (2.5, 9.5)}  # fmt: skip
    p.write_text("skeleton: [\n")
    with pytest.raises(InputError, match="not valid YAML"):
        read_joints(p)


def _ad(shared_data, name):
    folder = shared_data / "pictures" / name
    cfg = yaml.safe_load((folder / "char_cfg.yaml").read_text())
    locs = {j["name"]: j["loc"] for j in cfg["skeleton"]}
    mask = cv2.imread(str(folder / "mask.png"), cv2.IMREAD_GRAYSCALE) > 127
    return folder / "char_cfg.yaml", cfg, locs, mask


@pytest.mark.parametrize("name", AD_CHARS)
def test_animated_drawings_humanoids(shared_data, skeleton, name):
    path, cfg, locs, mask = _ad(shared_data, name)
    kind, roles = read_joints(path, size=(cfg["width"], cfg["height"]))
    assert roles.format == "animated_drawings" and roles.source == str(path)
    assert len(roles) == 15  # 16 AD joints; root is the same point as hip
    joints = joints_to_template(kind, roles, skeleton)
    assert set(joints) == {
        "Hips", "Neck", "Head", "LeftArm", "LeftForeArm", "LeftHand", "RightArm",
        "RightForeArm", "RightHand", "LeftUpLeg", "LeftLeg", "LeftFoot", "RightUpLeg",
        "RightLeg", "RightFoot",
    }  # fmt: skip
    pairs = {"LeftHand": "left_hand", "RightFoot": "right_foot", "Hips": "hip",
             "Neck": "torso", "LeftArm": "left_shoulder"}  # fmt: skip
    for ours, theirs in pairs.items():
        assert np.allclose(joints[ours], np.array(locs[theirs]) + 0.5)
    # AD's neck is the middle of the head: Head (its base) halfway from torso to neck
    mid = (np.array(locs["torso"]) + np.array(locs["neck"])) / 2 + 0.5
    assert np.allclose(joints["Head"], mid)
    # the character's left is on the picture's right; head above neck above hips
    d = joints
    assert d["LeftHand"][0] > d["RightHand"][0] and d["LeftFoot"][0] > d["RightFoot"][0]
    assert d["Head"][1] < d["Neck"][1] < d["Hips"][1] < d["LeftFoot"][1]
    # every joint on (or within 3 px of) the character's mask
    dist = cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 5)
    for n, (x, y) in d.items():
        assert dist[int(y), int(x)] <= 3.0, n


def test_six_armed_bug_maps_what_maps(shared_data, skeleton, caplog):
    path, cfg, locs, mask = _ad(shared_data, "ad_char5")
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        joints = _read(path, skeleton, size=(cfg["width"], cfg["height"]))
    assert set(joints) == {"Hips", "Neck", "Head", "LeftUpLeg", "LeftLeg", "LeftFoot",
                           "RightUpLeg", "RightLeg", "RightFoot"}  # fmt: skip
    warned = " ".join(r.getMessage() for r in caplog.records)
    assert "18 AnimatedDrawings joint(s)" in warned
    for arm in ("right_shoulder1", "left_hand3", "left_elbow2"):
        assert arm in warned
    assert np.allclose(joints["LeftFoot"], np.array(locs["left_foot"]) + 0.5)


def test_animated_drawings_size(shared_data):
    path, cfg, locs, _ = _ad(shared_data, "ad_char1")
    with pytest.raises(InputError, match=r"for a 508x602 picture but the picture is 500x600"):
        read_joints(path, size=(500, 600))
    # without a size the file's own width/height bound the joints
    assert len(read_joints(path)[1]) == 15


def test_animated_drawings_against_a_template_without_those_joints(shared_data, caplog):
    path, cfg, _, _ = _ad(shared_data, "ad_char1")
    small = _skeleton(["Hips", "Spine", "Head"], [-1, 0, 1])
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        j = _read(path, small)
    assert set(j) == {"Hips", "Head"}
    assert "left_hand" in caplog.text and "torso" in caplog.text
    # roles, not names: a Mixamo-named template gets the same joints
    mixamo = _skeleton(["mixamorig:Hips", "mixamorig:Head"], [-1, 0])
    assert _read(path, mixamo) == {"mixamorig:Hips": j["Hips"], "mixamorig:Head": j["Head"]}
    with pytest.raises(InputError, match="no joint of the file maps"):
        _read(path, _skeleton(["Tail", "Wing"], [-1, 0]))


# -- COCO -------------------------------------------------------------------------------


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
    at = {n: kp[i, :2] + 0.5 for i, n in enumerate(COCO_KEYPOINTS)}  # pixel centres
    ls, rs = at["left_shoulder"], at["right_shoulder"]
    assert joints["LeftArm"] == tuple(ls) and joints["RightArm"] == tuple(rs)
    assert joints["Neck"] == pytest.approx(tuple((ls + rs) / 2))
    assert joints["LeftHand"] == tuple(at["left_wrist"])
    assert "RightLeg" not in joints and "LeftLeg" in joints
    with pytest.raises(InputError, match="has no image named c.jpg"):
        read_joints(p, picture="c.jpg")
    with pytest.raises(InputError, match="annotates several"):
        read_joints(p)
    # a file annotating one image is that picture's, whatever it was renamed to
    one = dict(data, images=data["images"][1:], annotations=data["annotations"][1:])
    p.write_text(json.dumps(one))
    assert read_joints(p, picture="renamed.png")[1] == roles


def _coco(shared_data):
    path = shared_data / "pictures" / "coco_000000000785" / "test_coco.json"
    data = json.loads(path.read_text())
    return path, data


def test_coco_785(shared_data, skeleton):
    path, data = _coco(shared_data)
    ann = next(a for a in data["annotations"] if a["image_id"] == 785)
    kp = np.array(ann["keypoints"], dtype=float).reshape(17, 3)
    names = data["categories"][0]["keypoints"]
    assert tuple(names) == COCO_KEYPOINTS
    at = {n: kp[i, :2] + 0.5 for i, n in enumerate(names)}
    kind, by_name = read_joints(path, size=(640, 425), picture="/some/folder/000000000785.jpg")
    _, by_id = read_joints(path, size=(640, 425), image_id=785)
    assert by_name == by_id
    assert by_name.format == "coco" and len(by_name) == 15
    j = joints_to_template(kind, by_name, skeleton)
    assert len(j) == 15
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


def test_coco_picks_the_most_annotated_person(shared_data, skeleton, caplog):
    path, data = _coco(shared_data)
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        joints = _read(path, skeleton, size=(500, 333), image_id=40083)
    best = max((a for a in data["annotations"] if a["image_id"] == 40083),
               key=lambda a: sum(v > 0 for v in a["keypoints"][2::3]))  # fmt: skip
    assert "3 people" in caplog.text or "2 people" in caplog.text
    assert f"annotation {best['id']}" in caplog.text
    # keypoints with visibility 0 are skipped: this person has no ankles
    kp = np.array(best["keypoints"]).reshape(17, 3)
    assert kp[15, 2] == 0 and kp[16, 2] == 0
    assert "LeftFoot" not in joints and "RightFoot" not in joints
    assert np.allclose(joints["LeftHand"], kp[9, :2] + 0.5)


def test_coco_errors(shared_data, tmp_path):
    path, data = _coco(shared_data)
    with pytest.raises(InputError, match=r"has no image named 000000000001\.jpg.*785") as e:
        read_joints(path, picture="000000000001.jpg")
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
    with pytest.raises(InputError, match=r"left_wrist: joint at \(700\.5, .*outside the picture "
                       r"\(640x425"):  # fmt: skip
        read_joints(f, image_id=785)
    ann["keypoints"] = ann["keypoints"][:-3]
    f.write_text(json.dumps(outside))
    with pytest.raises(InputError, match=rf"annotation {ann['id']}: expected 17 keypoints"):
        read_joints(f, image_id=785)


# -- every bad file: one line naming the file (and line, element) -----------------------


@pytest.mark.parametrize(
    ("name", "text", "pattern"),
    [
        ("a.json", '{"joints": {\n  "Hips": [1, 2],\n  "LeftHnad": [3, 4]\n}}',
         r"a\.json:3: LeftHnad: joint 'LeftHnad' is not in the template; "
         r"did you mean 'LeftHand'\?"),
        ("b.json", '{"joints": {\n  "Hips": [1, 2],\n  "Head": [3, 900]\n}}',
         r"b\.json:3: Head: joint at \(3, 900\) is outside the picture \(100x200 pixels\)"),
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
         r"j\.yaml:6: left_hand: joint at \(150\.5, 20\.5\) is outside the picture "
         r"\(100x200 pixels\)"),
        ("k.yaml", "width: 100\nheight: 200\nbones: []\n", r"expected an AnimatedDrawings"),
        ("l.yaml", "width: 100\nheight: 200\nskeleton:\n- name: shoulder9\n  loc: [1, 2]\n",
         r"no joint of the file maps"),
        ("m.txt", "Hips 1 2", r"unknown joints file type '\.txt'"),
        ("n.yaml", "width: 100\nheight: 200\nskeleton:\n- name: hip\n  loc: [1, 2]\n"
         "- name: hip\n  loc: [3, 4]\n", r"n\.yaml:6: hip: the joint is given twice"),
        ("o.yaml", "width: -100\nheight: 200\nskeleton:\n- name: hip\n  loc: [1, 2]\n",
         r"o\.yaml:1: width and height must be positive whole numbers"),
        ("p.yaml", "width: 100\nheight: 200\nskeleton:\n- loc: [1, 2]\n",
         r"p\.yaml:4: a skeleton entry needs a 'name'"),
    ],
)  # fmt: skip
def test_bad_files(tmp_path, skeleton, name, text, pattern):
    f = tmp_path / name
    f.write_text(text)
    with pytest.raises(InputError, match=pattern) as e:
        _read(f, skeleton, size=(100, 200))
    assert str(f) in str(e.value)
    assert "\n" not in str(e.value)


def test_not_a_text_file(tmp_path):
    f = tmp_path / "j.json"
    f.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(InputError, match="not a text file"):
        read_joints(f)


# -- the documented tables are the code's -----------------------------------------------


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


def test_docstring_tables_match_the_dicts(skeleton):
    from usdanim.motion.joint_map import joint_roles

    doc = j2d.__doc__
    ad = _doc_table(doc, "AnimatedDrawings    role")
    coco = _doc_table(doc, "COCO            role")
    assert ad == j2d.AD_ROLES and list(ad) == list(j2d.AD_ROLES)
    assert coco == j2d.COCO_ROLES and tuple(coco) == COCO_KEYPOINTS
    # every role the readers produce is one the built-in template has
    targets = {v for v in j2d.AD_ROLES.values() if v} | set(j2d.AD_DERIVED)
    targets |= {v for v in j2d.COCO_ROLES.values() if v} | set(j2d.COCO_DERIVED) | {"head"}
    assert targets <= set(joint_roles(skeleton).values())


def test_coco_person_by_id_or_under_the_rectangle(shared_data, skeleton, caplog):
    path, data = _coco(shared_data)
    people = [a for a in data["annotations"]
              if a["image_id"] == 40083 and any(v > 0 for v in a["keypoints"][2::3])]  # fmt: skip
    assert len(people) >= 2
    for ann in people:  # each person by its id: exactly its own keypoints
        kind, roles = read_joints(path, size=(500, 333), image_id=40083, person=ann["id"])
        kp = np.array(ann["keypoints"]).reshape(17, 3)
        if kp[9, 2] > 0:
            assert roles["hand.L"] == pytest.approx(tuple(kp[9, :2] + 0.5))
        x, y, w, h = ann["bbox"]
        # the rectangle around that person's box picks it, and the warning lists the ids
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger=LOGGER):
            _, by_rect = read_joints(path, size=(500, 333), image_id=40083,
                                     rect=(x - 5, y - 5, w + 10, h + 10))  # fmt: skip
        assert by_rect == roles
        assert f"using annotation {ann['id']}" in caplog.text
        assert all(str(a["id"]) in caplog.text for a in people)
    with pytest.raises(InputError, match=r"no person with annotation id 999.*annotations"):
        read_joints(path, size=(500, 333), image_id=40083, person=999)
