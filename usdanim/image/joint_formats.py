"""Foreign 2D joint files: AnimatedDrawings ``char_cfg.yaml`` and COCO keypoints.

Used through :func:`usdanim.image.joints2d.read_joints` (which see for the
pixel conventions). Both formats' coordinates are integer pixel indices, so
the pixel's centre (+0.5) is used, as detectron2 reads COCO keypoints.

Left and right: in both formats "left" is the **character's** left, which
appears on the picture's *right* for a figure facing the viewer
(``ad_char1/char_cfg.yaml``: ``left_hand`` at x = 449, ``right_hand`` at
x = 46 of 508 pixels; COCO image 785: ``left_shoulder`` at x = 399,
``right_shoulder`` at x = 358). The template faces the camera with its left
on +x, the picture's right, so "left" maps to ``Left...`` with no swap.

AnimatedDrawings (:data:`ANIMATED_DRAWINGS_JOINTS`, :data:`ANIMATED_DRAWINGS_DERIVED`;
"-" = not mapped directly):

==================  ==============  ==========================================
AnimatedDrawings    template        note
==================  ==============  ==========================================
root                \\-              the same point as ``hip`` (AD's root motion)
hip                 Hips
torso               Neck            top of the spine, between the shoulders
neck                \\-              the middle of the head (used for Head)
left_shoulder       LeftArm         the shoulder (upper-arm) joint
left_elbow          LeftForeArm
left_hand           LeftHand        the wrist
left_hip            LeftUpLeg
left_knee           LeftLeg
left_foot           LeftFoot        the ankle
right_shoulder      RightArm
right_elbow         RightForeArm
right_hand          RightHand
right_hip           RightUpLeg
right_knee          RightLeg
right_foot          RightFoot
==================  ==============  ==========================================

AD's ``neck`` sits in the middle of the drawn head (on the nose in the three
shared characters), not at its base, so ``Head`` (the base of the head) is
the midpoint of ``torso`` and ``neck``: the drawn chins of ad_char1, 2 and 5
lie at about 0.4, 0.5 and 0.6 of the way from ``torso`` to ``neck`` (read
by eye off the pictures). Other names (``ad_char5``'s six arms
``right_shoulder1..3`` ...) do not map; they are skipped with one warning.

COCO (:data:`COCO_JOINTS`, :data:`COCO_DERIVED`):

==============  ==============  ==============================================
COCO            template        note
==============  ==============  ==============================================
nose            \\-              used for Head when the ears are missing
left_eye        \\-
right_eye       \\-
left_ear        \\-              used for Head
right_ear       \\-              used for Head
left_shoulder   LeftArm
right_shoulder  RightArm
left_elbow      LeftForeArm
right_elbow     RightForeArm
left_wrist      LeftHand
right_wrist     RightHand
left_hip        LeftUpLeg
right_hip       RightUpLeg
left_knee       LeftLeg
right_knee      RightLeg
left_ankle      LeftFoot
right_ankle     RightFoot
==============  ==============  ==============================================

COCO has no pelvis, neck or head joint: ``Hips`` is the midpoint of the two
hips, ``Neck`` of the two shoulders (both needed), and ``Head`` = ``Neck +
0.7 (E - Neck)`` with ``E`` the ears' midpoint, else the nose, else the mean
of the labelled eyes and ears (0.7: the built-in template's ``Neck`` is at
1.42 m, ``Head`` at 1.56 m, its ears at about 1.62 m).

The COCO image is found by file name or id; of its people with keypoints the
one with the most labelled keypoints is used (ties: the larger box, then the
lower annotation id; a warning says so). Keypoints with ``v = 0`` are skipped.
"""

from __future__ import annotations

import logging
import os

import numpy as np

from usdanim.errors import InputError
from usdanim.image.joints2d import Joints2D, check_size, joints_from_mapping, line_of, number_pair

__all__ = [
    "ANIMATED_DRAWINGS_JOINTS",
    "ANIMATED_DRAWINGS_DERIVED",
    "COCO_JOINTS",
    "COCO_DERIVED",
    "COCO_HEAD_FRACTION",
    "read_animated_drawings",
    "read_coco",
]

log = logging.getLogger(__name__)

#: AnimatedDrawings ``char_cfg.yaml`` joint -> template joint (None: not mapped directly).
ANIMATED_DRAWINGS_JOINTS: dict[str, str | None] = {
    "root": None,
    "hip": "Hips",
    "torso": "Neck",
    "neck": None,
    "left_shoulder": "LeftArm",
    "left_elbow": "LeftForeArm",
    "left_hand": "LeftHand",
    "left_hip": "LeftUpLeg",
    "left_knee": "LeftLeg",
    "left_foot": "LeftFoot",
    "right_shoulder": "RightArm",
    "right_elbow": "RightForeArm",
    "right_hand": "RightHand",
    "right_hip": "RightUpLeg",
    "right_knee": "RightLeg",
    "right_foot": "RightFoot",
}

#: Template joint = a + t (b - a) for AD joints (a, b) and fraction t.
ANIMATED_DRAWINGS_DERIVED: dict[str, tuple[str, str, float]] = {"Head": ("torso", "neck", 0.5)}

#: COCO person keypoint (in COCO's order) -> template joint (None: only used to derive).
COCO_JOINTS: dict[str, str | None] = {
    "nose": None,
    "left_eye": None,
    "right_eye": None,
    "left_ear": None,
    "right_ear": None,
    "left_shoulder": "LeftArm",
    "right_shoulder": "RightArm",
    "left_elbow": "LeftForeArm",
    "right_elbow": "RightForeArm",
    "left_wrist": "LeftHand",
    "right_wrist": "RightHand",
    "left_hip": "LeftUpLeg",
    "right_hip": "RightUpLeg",
    "left_knee": "LeftLeg",
    "right_knee": "RightLeg",
    "left_ankle": "LeftFoot",
    "right_ankle": "RightFoot",
}

#: Template joint = a + t (b - a) for COCO keypoints (a, b) and fraction t (Head: the notes).
COCO_DERIVED: dict[str, tuple[str, str, float]] = {
    "Hips": ("left_hip", "right_hip", 0.5),
    "Neck": ("left_shoulder", "right_shoulder", 0.5),
}

#: Head = Neck + COCO_HEAD_FRACTION * (ears' midpoint - Neck).
COCO_HEAD_FRACTION = 0.7


def _derive(found, table, values, spelt) -> None:
    """Add the ``table`` joints whose two source points are in ``found``."""
    for target, (a, b, t) in table.items():
        if a in found and b in found:
            p = np.asarray(found[a]) + t * (np.asarray(found[b]) - np.asarray(found[a]))
            values[target], spelt[target] = (float(p[0]), float(p[1])), f"{a}+{b}"


def _yaml_item_lines(text: str) -> list[int | None]:
    """1-based line of each item of the top-level ``skeleton`` sequence."""
    import yaml

    node = yaml.compose(text, Loader=yaml.SafeLoader)
    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            if getattr(key, "value", None) == "skeleton" and isinstance(value, yaml.SequenceNode):
                return [item.start_mark.line + 1 for item in value.value]
    return []


def read_animated_drawings(path, text: str, *, size, scale, joint_names) -> Joints2D:
    """An AnimatedDrawings ``char_cfg.yaml`` (``text``, read from ``path``) -> Joints2D."""
    import yaml

    try:
        data = yaml.safe_load(text)
        item_lines = _yaml_item_lines(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        line = None if mark is None else mark.line + 1
        raise InputError(f"not valid YAML: {problem}", path=path, line=line) from None
    if not isinstance(data, dict) or not isinstance(data.get("skeleton"), list):
        raise InputError(
            "expected an AnimatedDrawings char_cfg.yaml: width, height and a 'skeleton' "
            "list of {name, parent, loc: [x, y]}",
            path=path,
        )
    w, h = data.get("width"), data.get("height")
    if w is not None or h is not None:
        size_line = line_of(text, "width:")
        if not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in (w, h)):
            raise InputError(
                f"width and height must be positive whole numbers, got {w!r}, {h!r}",
                path=path,
                line=size_line,
            )
        check_size((w, h), size, path=path, line=size_line, what="the file")
        size = size or (w, h)
    found, lines, skipped = {}, {}, []
    for i, item in enumerate(data["skeleton"]):
        line = item_lines[i] if i < len(item_lines) else None
        if not isinstance(item, dict) or not isinstance(item.get("name"), str):
            raise InputError("a skeleton entry needs a 'name' and a 'loc'", path=path, line=line)
        name = item["name"]
        loc = number_pair(item.get("loc"), path=path, line=line, element=name, what="loc")
        if name not in ANIMATED_DRAWINGS_JOINTS:
            skipped.append(name)
        elif name in found:
            raise InputError("the joint is given twice", path=path, line=line, element=name)
        else:
            found[name], lines[name] = (loc[0] + 0.5, loc[1] + 0.5), line
    if skipped:
        log.warning(
            "%s: %d AnimatedDrawings joint(s) with no template counterpart skipped: %s",
            path,
            len(skipped),
            ", ".join(skipped),
        )
    values, spelt, where = {}, {}, {}
    for name, target in ANIMATED_DRAWINGS_JOINTS.items():
        if target is not None and name in found:
            values[target], spelt[target], where[target] = found[name], name, lines[name]
    _derive(found, ANIMATED_DRAWINGS_DERIVED, values, spelt)
    for target, (_, b, _) in ANIMATED_DRAWINGS_DERIVED.items():
        if target in values:
            where[target] = lines[b]
    return joints_from_mapping(
        values,
        source=str(path),
        format="animated_drawings",
        size=size,
        scale=scale,
        joint_names=joint_names,
        file_names=spelt,
        lines=where,
        strict_names=False,
    )


def _pick_image(path, data, *, image, image_id) -> dict:
    images = data.get("images")
    if not isinstance(images, list) or not all(isinstance(i, dict) for i in images):
        raise InputError("a COCO file needs an 'images' list", path=path)
    if image_id is not None:
        found = [i for i in images if i.get("id") == image_id]
        wanted = f"image with id {image_id}"
    elif image is not None:
        base = os.path.basename(str(image))
        found = [i for i in images if os.path.basename(str(i.get("file_name", ""))) == base]
        wanted = f"image named {base}"
    else:
        found = images if len(images) == 1 else []
        wanted = "single image (it annotates several: give the image id or the picture's name)"
    if not found:
        listing = ", ".join(f"{i.get('id')} ({i.get('file_name')})" for i in images[:8])
        more = " ..." if len(images) > 8 else ""
        raise InputError(f"has no {wanted}; its images are: {listing or 'none'}{more}", path=path)
    return found[0]


def _pick_person(path, data, iid, n_keypoints: int) -> dict:
    people = []
    for ann in data.get("annotations") or []:
        if not isinstance(ann, dict) or ann.get("image_id") != iid:
            continue
        kp = ann.get("keypoints")
        if not isinstance(kp, list) or len(kp) != 3 * n_keypoints:
            continue
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in kp):
            raise InputError(
                "keypoints must be numbers", path=path, element=f"annotation {ann.get('id')}"
            )
        labelled = sum(1 for v in kp[2::3] if v > 0)
        if labelled:
            box = ann.get("bbox") or []
            area = float(box[2]) * float(box[3]) if len(box) == 4 else 0.0
            people.append((-labelled, -area, ann.get("id", 0), ann))
    if not people:
        raise InputError(f"COCO image {iid} has no person with labelled keypoints", path=path)
    people.sort(key=lambda p: p[:3])
    ann = people[0][3]
    if len(people) > 1:
        log.warning(
            "%s: image %s has %d people with keypoints; using annotation %s "
            "(the most labelled keypoints)",
            path,
            iid,
            len(people),
            ann.get("id"),
        )
    return ann


def read_coco(path, data: dict, *, size, scale, joint_names, image, image_id) -> Joints2D:
    """A parsed COCO keypoints file (``data``, read from ``path``) -> Joints2D."""
    img = _pick_image(path, data, image=image, image_id=image_id)
    iid = img.get("id")
    if img.get("width") is not None and img.get("height") is not None:
        file_size = (int(img["width"]), int(img["height"]))
        check_size(file_size, size, path=path, line=None, what=f"COCO image {iid}")
        size = size or file_size
    keypoint_names = tuple(COCO_JOINTS)
    for cat in data.get("categories") or []:
        if isinstance(cat, dict) and isinstance(cat.get("keypoints"), list) and cat["keypoints"]:
            keypoint_names = tuple(str(k) for k in cat["keypoints"])
            break
    ann = _pick_person(path, data, iid, len(keypoint_names))
    kp = ann["keypoints"]
    found = {
        name: (float(kp[3 * k]) + 0.5, float(kp[3 * k + 1]) + 0.5)
        for k, name in enumerate(keypoint_names)
        if kp[3 * k + 2] > 0
    }
    values, spelt = {}, {}
    for name, target in COCO_JOINTS.items():
        if target is not None and name in found:
            values[target], spelt[target] = found[name], name
    _derive(found, COCO_DERIVED, values, spelt)
    if "Neck" in values:
        ears = [found[e] for e in ("left_ear", "right_ear") if e in found]
        face = [found[e] for e in ("left_eye", "right_eye", "left_ear", "right_ear") if e in found]
        ref = (
            np.mean(ears, axis=0)
            if len(ears) == 2
            else np.array(found["nose"])
            if "nose" in found
            else np.mean(face, axis=0)
            if face
            else None
        )
        if ref is not None:
            head = np.array(values["Neck"]) + COCO_HEAD_FRACTION * (ref - np.array(values["Neck"]))
            values["Head"], spelt["Head"] = (float(head[0]), float(head[1])), "ears/nose"
    spelt = {k: f"annotation {ann.get('id')} {v}" for k, v in spelt.items()}
    return joints_from_mapping(
        values,
        source=str(path),
        format="coco",
        size=size,
        scale=scale,
        joint_names=joint_names,
        file_names=spelt,
        strict_names=False,
    )
