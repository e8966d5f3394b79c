"""The files ``usdanim fit`` reads besides the picture: 2D joints and correspondences.

2D joints: our JSON, AnimatedDrawings' char_cfg.yaml, COCO keypoints.
:func:`read_joints` reads a file into ``(kind, joints)``: ``{key: (x, y)}`` in
the pixels of the picture as a file (x right, y down, origin at the top-left
corner, pixel centres at +0.5; scaling to a working resolution is the
caller's). :func:`usdanim.fit.joints.joints2d.joints_to_template` turns that
into ``{template joint name: (x, y)}``; :func:`read_template_joints` does both
and scales to the working picture. Our JSON names template joints (``kind =
"names"``); the foreign vocabularies become *roles* (``kind = "roles"``), and
:func:`usdanim.motion.joint_map.joint_roles` gives every template joint one,
whatever its naming convention (CMU, Mixamo, ...).

Formats, by suffix and content: ``*.json`` with ``"joints"`` is ours,
``{"joints": {"<template joint name>": [x, y], ...}}`` in continuous pixels;
``*.yaml``/``*.yml`` is AnimatedDrawings' (``width``, ``height`` and a
``skeleton`` list of ``{name, parent, loc: [x, y]}``); ``*.json`` with
``"annotations"`` is COCO (17 keypoints of one person of one image, whose
``width``/``height`` it gives).

Both foreign formats store integer pixel indices, so the pixel's centre (+0.5)
is used (as detectron2 reads COCO keypoints). In both, ``left`` is the
**character's** left, on the picture's *right* for a figure facing the viewer
(ad_char1: ``left_hand`` at x = 449, ``right_hand`` at x = 46 of 508 pixels);
the template faces the camera with its left on +x, so there is no swap.

AnimatedDrawings (:data:`AD_ROLES`, :data:`AD_DERIVED`; "-" = not mapped directly):

==================  ==============  ==========================================
AnimatedDrawings    role            note
==================  ==============  ==========================================
root                \\-              the same point as ``hip`` (AD's root motion)
hip                 hips
torso               neck.0          base of the neck, where the shoulders hang
neck                \\-              the middle of the head (used for head)
left_shoulder       upper_arm.L     the shoulder (upper-arm) joint
left_elbow          forearm.L
left_hand           hand.L          the wrist
left_hip            thigh.L
left_knee           shin.L
left_foot           foot.L          the ankle
right_shoulder      upper_arm.R
right_elbow         forearm.R
right_hand          hand.R
right_hip           thigh.R
right_knee          shin.R
right_foot          foot.R
==================  ==============  ==========================================

AD's ``neck`` lies in the middle of the drawn head (on the nose in ad_char1, 2
and 5), not at its base where the template's ``head`` joint is (the built-in
template's Head is at 1.56 m, its chin). So ``head`` is the midpoint of
``torso`` and ``neck``: along that line the drawn chins of ad_char1, 2 and 5
lie at 0.33, 0.52 and 0.51 of the way (the chin outline's ink, measured on
the pictures). Fitted by ``usdanim fit``, ad_char1/2's other 14 joints land
4.01/2.36 % of the height from their annotations with it, 4.17/2.64 % with
``head`` on ``neck``. Other names (ad_char5's six arms ``right_shoulder1..3`` ...) do not map;
they are skipped with one warning.

COCO (:data:`COCO_ROLES`, :data:`COCO_DERIVED`):

==============  ==============  ==============================================
COCO            role            note
==============  ==============  ==============================================
nose            \\-              used for head when an ear is missing
left_eye        \\-
right_eye       \\-
left_ear        \\-              used for head
right_ear       \\-              used for head
left_shoulder   upper_arm.L
right_shoulder  upper_arm.R
left_elbow      forearm.L
right_elbow     forearm.R
left_wrist      hand.L
right_wrist     hand.R
left_hip        thigh.L
right_hip       thigh.R
left_knee       shin.L
right_knee      shin.R
left_ankle      foot.L
right_ankle     foot.R
==============  ==============  ==============================================

COCO has no pelvis, neck or head keypoint: ``hips`` is the midpoint of the
two hips, ``neck.0`` of the two shoulders (both needed), and ``head`` =
``neck.0 + 0.7 (E - neck.0)`` with ``E`` the ears' midpoint, else the nose,
else the mean of the labelled eyes and ears (0.7: the built-in template's Neck
is at 1.42 m, Head at 1.56 m, its ears at about 1.62 m). Keypoints with
visibility 0 are not labelled and are skipped. The image is the one named like
the picture (by base name), or given by id, or the file's only image; of its
people the one given by annotation id (``--person ID``), else the one whose box
overlaps the ``--rect`` most, else the one with the most labelled keypoints
(ties: the larger box, then the lower annotation id), with a warning listing
the ids when there are several.

Correspondences JSON (``--correspondences``, :func:`read_correspondences`)::

    {"correspondences": [{"name": "headTop", "vertex": 1234, "point": [x, y]}, ...]}

``vertex`` is a template vertex on the silhouette loop (the stage's
``usdanim:fit:silhouette:indices`` lists them), ``point`` where it goes on the
character's outline, in the picture file's pixels; ``name`` is optional. They
must run round both loops in the same order.
"""

from __future__ import annotations

import json
import logging
import math
import os
from pathlib import Path

import numpy as np

from usdanim.errors import InputError
from usdanim.fileio import check_readable
from usdanim.fit.joints.joints2d import FileJoints, joints_to_template
from usdanim.template.model import Template

__all__ = [
    "AD_ROLES",
    "AD_DERIVED",
    "COCO_KEYPOINTS",
    "COCO_ROLES",
    "COCO_DERIVED",
    "COCO_HEAD_FRACTION",
    "read_joints",
    "read_template_joints",
    "read_correspondences",
]

log = logging.getLogger(__name__)

#: AnimatedDrawings ``char_cfg.yaml`` joint -> role (None: not mapped directly).
AD_ROLES: dict[str, str | None] = {
    "root": None,
    "hip": "hips",
    "torso": "neck.0",
    "neck": None,
    "left_shoulder": "upper_arm.L",
    "left_elbow": "forearm.L",
    "left_hand": "hand.L",
    "left_hip": "thigh.L",
    "left_knee": "shin.L",
    "left_foot": "foot.L",
    "right_shoulder": "upper_arm.R",
    "right_elbow": "forearm.R",
    "right_hand": "hand.R",
    "right_hip": "thigh.R",
    "right_knee": "shin.R",
    "right_foot": "foot.R",
}
#: role = a + t (b - a) for AnimatedDrawings joints (a, b) and fraction t.
AD_DERIVED: dict[str, tuple[str, str, float]] = {"head": ("torso", "neck", 0.5)}

#: COCO person keypoints in COCO's order.
COCO_KEYPOINTS = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip",
    "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
)  # fmt: skip
#: COCO keypoint -> role (None: only used to derive the head).
COCO_ROLES: dict[str, str | None] = {
    "nose": None,
    "left_eye": None,
    "right_eye": None,
    "left_ear": None,
    "right_ear": None,
    "left_shoulder": "upper_arm.L",
    "right_shoulder": "upper_arm.R",
    "left_elbow": "forearm.L",
    "right_elbow": "forearm.R",
    "left_wrist": "hand.L",
    "right_wrist": "hand.R",
    "left_hip": "thigh.L",
    "right_hip": "thigh.R",
    "left_knee": "shin.L",
    "right_knee": "shin.R",
    "left_ankle": "foot.L",
    "right_ankle": "foot.R",
}
#: role = a + t (b - a) for COCO keypoints (a, b) and fraction t.
COCO_DERIVED: dict[str, tuple[str, str, float]] = {
    "hips": ("left_hip", "right_hip", 0.5),
    "neck.0": ("left_shoulder", "right_shoulder", 0.5),
}
#: head = neck.0 + COCO_HEAD_FRACTION * (ears' midpoint - neck.0).
COCO_HEAD_FRACTION = 0.7

_OURS = 'expected {"joints": {"<joint name>": [x, y], ...}} with at least one joint'


# -- helpers ------------------------------------------------------------------------


def _line_of(text: str, needle: str) -> int | None:
    """1-based line of the first occurrence of ``needle`` in ``text``."""
    at = text.find(needle)
    return None if at < 0 else text.count("\n", 0, at) + 1


def _pair(value, *, path, line, element, what: str) -> tuple[float, float]:
    """``value`` as two finite numbers, else an InputError about ``what``."""
    ok = (
        isinstance(value, (list, tuple))
        and len(value) == 2
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    )
    if ok:
        x, y = float(value[0]), float(value[1])
        if math.isfinite(x) and math.isfinite(y):
            return x, y
    raise InputError(
        f"{what} must be [x, y] (two finite numbers), got {value!r}",
        path=path,
        line=line,
        element=element,
    )


def _check_size(declared, size, *, path, line, what: str) -> None:
    """InputError if a file made for a ``declared`` picture is used on a ``size`` one."""
    if size is not None and tuple(int(v) for v in declared) != tuple(int(v) for v in size):
        raise InputError(
            f"{what} is for a {declared[0]}x{declared[1]} picture but the picture is "
            f"{size[0]}x{size[1]} pixels; give the joints of this picture",
            path=path,
            line=line,
        )


def _check_inside(points, size, *, path, lines, labels) -> None:
    """InputError for the first of ``points`` outside a ``size`` = (w, h) picture."""
    if size is None:
        return
    for key, (x, y) in points.items():
        if not (0.0 <= x <= size[0] and 0.0 <= y <= size[1]):
            raise InputError(
                f"joint at ({x:g}, {y:g}) is outside the picture ({size[0]}x{size[1]} pixels); "
                "joints are picture pixels, x right, y down from the top-left corner",
                path=path,
                line=lines.get(key),
                element=labels.get(key, key),
            )


def _derive(found, table, out, labels) -> None:
    """Add the ``table`` roles whose two source points are in ``found``."""
    for role, (a, b, t) in table.items():
        if a in found and b in found:
            p = np.asarray(found[a]) + t * (np.asarray(found[b]) - np.asarray(found[a]))
            out[role], labels[role] = (float(p[0]), float(p[1])), f"{a}+{b}"


# -- our JSON -----------------------------------------------------------------------


def _load_json(path: Path, text: str):
    def pairs(items):
        seen = {}
        for key, value in items:
            if key in seen:
                raise InputError(
                    "the name is given twice",
                    path=path,
                    line=_line_of(text, json.dumps(key)),
                    element=key,
                )
            seen[key] = value
        return seen

    try:
        return json.loads(text, object_pairs_hook=pairs)
    except json.JSONDecodeError as exc:
        raise InputError(
            f"not valid JSON: {exc.msg} (column {exc.colno})", path=path, line=exc.lineno
        ) from None


def _read_ours(path, text, data, size) -> FileJoints:
    joints = data["joints"]
    if not isinstance(joints, dict) or not joints:
        raise InputError(_OURS, path=path, line=_line_of(text, '"joints"'))
    points, lines = {}, {}
    for name, value in joints.items():
        lines[name] = _line_of(text, json.dumps(name))
        points[name] = _pair(
            value, path=path, line=lines[name], element=name, what="a joint position"
        )
    _check_inside(points, size, path=path, lines=lines, labels={})
    return FileJoints(points, source=path, format="json", lines=lines)


# -- AnimatedDrawings ---------------------------------------------------------------


def _yaml_item_lines(text: str) -> list[int]:
    """1-based line of each item of the top-level ``skeleton`` sequence."""
    import yaml

    node = yaml.compose(text, Loader=yaml.SafeLoader)
    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            if getattr(key, "value", None) == "skeleton" and isinstance(value, yaml.SequenceNode):
                return [item.start_mark.line + 1 for item in value.value]
    return []


def _read_ad(path, text: str, size) -> FileJoints:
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
        size_line = _line_of(text, "width:")
        if not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in (w, h)):
            raise InputError(
                f"width and height must be positive whole numbers, got {w!r}, {h!r}",
                path=path,
                line=size_line,
            )
        _check_size((w, h), size, path=path, line=size_line, what="the file")
        size = size or (w, h)
    found, lines, skipped = {}, {}, []
    for i, item in enumerate(data["skeleton"]):
        line = item_lines[i] if i < len(item_lines) else None
        if not isinstance(item, dict) or not isinstance(item.get("name"), str):
            raise InputError("a skeleton entry needs a 'name' and a 'loc'", path=path, line=line)
        name = item["name"]
        loc = _pair(item.get("loc"), path=path, line=line, element=name, what="loc")
        if name in found:
            raise InputError("the joint is given twice", path=path, line=line, element=name)
        if name not in AD_ROLES:
            skipped.append(name)
        found[name], lines[name] = (loc[0] + 0.5, loc[1] + 0.5), line
    used = {n: xy for n, xy in found.items() if n in AD_ROLES}
    _check_inside(used, size, path=path, lines=lines, labels={})
    if skipped:
        log.warning(
            "%s: %d AnimatedDrawings joint(s) with no humanoid role skipped: %s",
            path,
            len(skipped),
            ", ".join(skipped),
        )
    out, labels, where = {}, {}, {}
    for name, role in AD_ROLES.items():
        if role is not None and name in found:
            out[role], labels[role], where[role] = found[name], name, lines[name]
    _derive(found, AD_DERIVED, out, labels)
    where.update({r: lines[b] for r, (_, b, _) in AD_DERIVED.items() if r in out})
    if not out:
        raise InputError(
            "no joint of the file maps to a humanoid role: expected AnimatedDrawings names "
            "(hip, torso, left_hand ...)",
            path=path,
        )
    return FileJoints(out, source=path, format="animated_drawings", lines=where, labels=labels)


# -- COCO ---------------------------------------------------------------------------


def _pick_image(path, data, *, picture, image_id) -> dict:
    images = data.get("images")
    if not isinstance(images, list) or not all(isinstance(i, dict) for i in images):
        raise InputError("a COCO file needs an 'images' list", path=path)
    if image_id is not None:
        found = [i for i in images if i.get("id") == image_id]
        wanted = f"image with id {image_id}"
    elif len(images) == 1:
        found = images
        wanted = "image"
        name = os.path.basename(str(images[0].get("file_name", "")))
        if picture is not None and name != os.path.basename(str(picture)):
            log.warning("%s: its only image is %s, not %s; using it", path, name, picture)
    elif picture is not None:
        base = os.path.basename(str(picture))
        found = [i for i in images if os.path.basename(str(i.get("file_name", ""))) == base]
        wanted = f"image named {base}"
    else:
        found = []
        wanted = "single image (it annotates several: give the image id or the picture's name)"
    if not found:
        listing = ", ".join(f"{i.get('id')} ({i.get('file_name')})" for i in images[:8])
        more = " ..." if len(images) > 8 else ""
        raise InputError(f"has no {wanted}; its images are: {listing or 'none'}{more}", path=path)
    return found[0]


def _pick_person(path, data, iid, n_keypoints: int, *, person=None, rect=None) -> dict:
    people = []
    for ann in data.get("annotations") or []:
        if not isinstance(ann, dict) or ann.get("image_id") != iid or "keypoints" not in ann:
            continue
        kp = ann["keypoints"]
        element = f"annotation {ann.get('id')}"
        if not isinstance(kp, list) or len(kp) != 3 * n_keypoints:
            got = len(kp) if isinstance(kp, list) else type(kp).__name__
            raise InputError(
                f"expected {n_keypoints} keypoints (x, y, v each), got {got} values",
                path=path,
                element=element,
            )
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in kp):
            raise InputError("keypoints must be numbers", path=path, element=element)
        labelled = sum(1 for v in kp[2::3] if v > 0)
        if labelled:
            box = ann.get("bbox") or []
            area = float(box[2]) * float(box[3]) if len(box) == 4 else 0.0
            people.append((-labelled, -area, ann.get("id", 0), ann))
    if not people:
        raise InputError(f"COCO image {iid} has no person with labelled keypoints", path=path)
    people.sort(key=lambda p: p[:3])
    ids = ", ".join(str(p[3].get("id")) for p in people)
    if person is not None:
        chosen = [p for p in people if p[3].get("id") == person]
        if not chosen:
            raise InputError(
                f"COCO image {iid} has no person with annotation id {person} and keypoints; "
                f"its people are annotations {ids}",
                path=path,
            )
        return chosen[0][3]
    if rect is not None and len(people) > 1:
        scored = [(-_box_iou(p[3].get("bbox"), rect), p[2], p[3]) for p in people]
        best = min(scored, key=lambda t: t[:2])
        if best[0] < 0:
            log.warning("%s: image %s has %d people with keypoints (annotations %s); using "
                        "annotation %s, whose box lies under the rectangle (--person ID to "
                        "choose)", path, iid, len(people), ids, best[2].get("id"))  # fmt: skip
            return best[2]
    ann = people[0][3]
    if len(people) > 1:
        log.warning(
            "%s: image %s has %d people with keypoints (annotations %s); using annotation %s "
            "(the most labelled keypoints; --person ID or --rect to choose)",
            path,
            iid,
            len(people),
            ids,
            ann.get("id"),
        )
    return ann


def _box_iou(box, rect) -> float:
    """Intersection over union of a COCO bbox [x, y, w, h] and a rect (x, y, w, h)."""
    if not isinstance(box, (list, tuple)) or len(box) != 4:
        return 0.0
    ax, ay, aw, ah = (float(v) for v in box)
    bx, by, bw, bh = (float(v) for v in rect)
    iw = max(0.0, min(ax + aw, bx + bw) - max(ax, bx))
    ih = max(0.0, min(ay + ah, by + bh) - max(ay, by))
    inter = iw * ih
    union = aw * ah + bw * bh - inter
    return inter / union if union > 0 else 0.0


def _read_coco(path, data: dict, *, size, picture, image_id, person=None, rect=None) -> FileJoints:
    img = _pick_image(path, data, picture=picture, image_id=image_id)
    iid = img.get("id")
    if img.get("width") is not None and img.get("height") is not None:
        declared = (int(img["width"]), int(img["height"]))
        _check_size(declared, size, path=path, line=None, what=f"COCO image {iid}")
        size = size or declared
    names: tuple[str, ...] = COCO_KEYPOINTS
    for cat in data.get("categories") or []:
        if isinstance(cat, dict) and isinstance(cat.get("keypoints"), list) and cat["keypoints"]:
            names = tuple(str(k) for k in cat["keypoints"])
            break
    ann = _pick_person(path, data, iid, len(names), person=person, rect=rect)
    kp = ann["keypoints"]
    found = {
        name: (float(kp[3 * k]) + 0.5, float(kp[3 * k + 1]) + 0.5)
        for k, name in enumerate(names)
        if kp[3 * k + 2] > 0
    }
    who = f"annotation {ann.get('id')} "
    _check_inside(found, size, path=path, lines={}, labels={n: who + n for n in found})
    out, labels = {}, {}
    for name, role in COCO_ROLES.items():
        if role is not None and name in found:
            out[role], labels[role] = found[name], name
    _derive(found, COCO_DERIVED, out, labels)
    if "neck.0" in out:  # the head from the ears, else the nose, else the face
        ears = [found[e] for e in ("left_ear", "right_ear") if e in found]
        face = [found[e] for e in ("left_eye", "right_eye", "left_ear", "right_ear") if e in found]
        refs = ears if len(ears) == 2 else [found["nose"]] if "nose" in found else face
        if refs:
            neck = np.array(out["neck.0"])
            head = neck + COCO_HEAD_FRACTION * (np.mean(refs, axis=0) - neck)
            out["head"], labels["head"] = (float(head[0]), float(head[1])), "ears/nose"
    labels = {k: who + v for k, v in labels.items()}
    return FileJoints(out, source=path, format="coco", labels=labels)


# -- the API -----------------------------------------------------------------------


def read_joints(
    path: str | os.PathLike[str],
    *,
    picture: str | os.PathLike[str] | None = None,
    size: tuple[int, int] | None = None,
    image_id: int | None = None,
    person: int | None = None,
    rect: tuple[float, float, float, float] | None = None,
) -> tuple[str, FileJoints]:
    """Read a joints file: returns ``(kind, joints)``.

    Parameters
    ----------
    path
        Our JSON, an AnimatedDrawings char_cfg.yaml or a COCO keypoints JSON
        (module notes).
    picture
        The picture's file name: picks the image of a COCO file with several
        (matched by base name).
    size
        (width, height) of the picture as a file, before any resize: a file
        declaring another size, or joints outside it, are an InputError. Without
        it, the size the file declares (char_cfg.yaml, COCO) bounds the joints.
    image_id
        COCO only: the image by id (instead of ``picture``).
    person
        COCO only: the person by annotation id (an InputError listing the ids
        if it is not there).
    rect
        COCO only, without ``person``: of several people, the one whose box
        overlaps this (x, y, w, h) rectangle (picture pixels) most.

    Returns
    -------
    kind : str
        ``"names"`` (our JSON: template joint names) or ``"roles"`` (the tables).
    joints : FileJoints
        ``{key: (x, y)}`` in the file's picture pixels (module notes).

    Raises
    ------
    InputError
        Unreadable or malformed file (with its line where known), a name given
        twice, joints outside the picture, a file for another picture size, a
        COCO file without the image or without a person.
    """
    p = check_readable(path, "joints file")
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError("not a text file (expected JSON or YAML)", path=p) from None
    except OSError as exc:
        raise InputError(f"cannot read the joints file ({exc.strerror})", path=p) from None
    suffix = p.suffix.lower()
    if suffix in (".yaml", ".yml"):
        return "roles", _spread(p, _read_ad(p, text, size))
    if suffix != ".json":
        raise InputError(
            f"unknown joints file type {suffix or '(none)'!r}: use .json (our format or COCO "
            "keypoints) or an AnimatedDrawings char_cfg .yaml",
            path=p,
        )
    data = _load_json(p, text)
    if isinstance(data, dict) and "joints" in data:
        return "names", _spread(p, _read_ours(p, text, data, size))
    if isinstance(data, dict) and "annotations" in data:
        coco = _read_coco(
            p, data, size=size, picture=picture, image_id=image_id, person=person, rect=rect
        )
        return "roles", _spread(p, coco)
    raise InputError(
        f"not a joints file: {_OURS}, or a COCO keypoints file (images, annotations)", path=p
    )


def _spread(path: Path, joints):
    """``joints`` unless they all sit within 2 pixels of one point (no pose to fit)."""
    xy = np.array([tuple(v)[:2] for v in joints.values()], dtype=np.float64).reshape(-1, 2)
    if len(xy) >= 2 and float(np.ptp(xy, axis=0).max()) < 2.0:
        raise InputError(
            f"all {len(xy)} joints lie within 2 pixels of ({xy[0, 0]:g}, {xy[0, 1]:g}); "
            "give each joint where it is in the picture",
            path=path,
        )
    return joints


def read_template_joints(
    joints_path: str | os.PathLike[str],
    template: Template,
    picture_name: str,
    scale: float,
    size: tuple[int, int],
    original: tuple[int, int],
    person: int | None = None,
    rect: tuple[int, int, int, int] | None = None,
) -> dict[str, tuple[float, float]]:
    """``{template joint: (x, y) working pixels}`` from a joints file (:func:`read_joints`).

    ``picture_name`` picks a COCO file's image, ``original`` is the picture
    file's (width, height), ``size`` the working picture's and ``scale`` working
    pixels per file pixel; ``person`` and ``rect`` pick a COCO file's person.
    An InputError when fewer than two joints map to the template's or one lies
    outside the picture.
    """
    kind, raw = read_joints(joints_path, picture=picture_name, size=original, person=person,
                            rect=rect)  # fmt: skip
    joints = joints_to_template(kind, raw, template.skeleton, path=joints_path)
    if len(joints) < 2:
        raise InputError(
            f"only {len(joints)} of the file's joints map to the template's joints; "
            "at least two are needed",
            path=joints_path,
        )
    out = {}
    for name, (x, y) in joints.items():
        wx, wy = float(x) * scale, float(y) * scale
        if not (0 <= wx <= size[0] and 0 <= wy <= size[1]):
            raise InputError(
                f"joint at ({float(x):g}, {float(y):g}) is outside the picture "
                f"({size[0] / scale:.0f}x{size[1] / scale:.0f} pixels)",
                path=joints_path,
                element=name,
            )
        out[name] = (wx, wy)
    return out


def read_correspondences(
    path: str | os.PathLike[str], *, scale: float = 1.0
) -> tuple[list[tuple[int, tuple[float, float]]], list[str]]:
    """Read a correspondences JSON (see the module notes); ``scale``: working pixels per
    file pixel.

    Returns ``[(vertex, (x, y) working pixels)]`` and a name per entry.
    Raises :class:`InputError` naming the file and the entry.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"cannot read the correspondences ({exc.strerror})", path=p) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON ({exc.msg})", path=p, line=exc.lineno) from None
    items = data.get("correspondences") if isinstance(data, dict) else None
    if not isinstance(items, list) or not items:
        raise InputError(
            'expected {"correspondences": [{"vertex": N, "point": [x, y]}, ...]}', path=p
        )
    out, names = [], []
    for k, item in enumerate(items):
        label = f"correspondences[{k}]"
        if not isinstance(item, dict) or "vertex" not in item or "point" not in item:
            raise InputError('each entry needs "vertex" and "point"', path=p, element=label)
        name = str(item.get("name") or label)
        v = item["vertex"]
        if isinstance(v, bool) or not isinstance(v, int):
            raise InputError(f"vertex must be a whole number, got {v!r}", path=p, element=name)
        try:
            x, y = (float(c) for c in item["point"])
        except (TypeError, ValueError):
            raise InputError("point must be [x, y]", path=p, element=name) from None
        if not (np.isfinite(x) and np.isfinite(y)):
            raise InputError("point must be finite", path=p, element=name)
        out.append((int(v), (x * scale, y * scale)))
        names.append(name)
    if len(set(names)) != len(names):
        raise InputError("correspondence names must be unique", path=p)
    return out, names
