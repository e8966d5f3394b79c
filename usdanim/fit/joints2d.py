"""2D joints of a picture: our JSON, AnimatedDrawings' char_cfg.yaml, COCO keypoints.

All three are read into ``{template joint name: (x, y)}`` in picture pixels
(x right, y down, origin at the top-left corner, pixel centres at +0.5).
Foreign vocabularies go through *roles* (:func:`usdanim.motion.joint_map.joint_roles`
gives every template joint one, whatever its naming convention), by this table:

==================  ========================  ===========================
role                AnimatedDrawings          COCO (17 keypoints)
==================  ========================  ===========================
``hips``            ``root``                  mid-point of the two hips
``neck.0``          ``torso``                 mid-point of the shoulders
``head``            ``neck``                  (none: the face points are not a joint)
``upper_arm.L/R``   ``left/right_shoulder``   ``left/right_shoulder``
``forearm.L/R``     ``left/right_elbow``      ``left/right_elbow``
``hand.L/R``        ``left/right_hand``       ``left/right_wrist``
``thigh.L/R``       ``left/right_hip``        ``left/right_hip``
``shin.L/R``        ``left/right_knee``       ``left/right_knee``
``foot.L/R``        ``left/right_foot``       ``left/right_ankle``
==================  ========================  ===========================

AnimatedDrawings' ``hip`` sits on ``root`` and is skipped. Its ``torso`` is
where the shoulders hang from (the base of the neck) and its ``neck`` where the
head sits. ``left``/``right`` are the character's own sides in both (the
character faces the viewer, so its left is on the picture's right). COCO
keypoints with visibility 0 are not labelled and are skipped; pixel
coordinates in char_cfg.yaml are integer pixel indices, so 0.5 is added.

Our JSON: ``{"joints": {"<template joint name>": [x, y], ...}}``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from usdanim.errors import InputError

__all__ = ["AD_ROLES", "COCO_ROLES", "COCO_KEYPOINTS", "read_joints", "joints_to_template"]

AD_ROLES = {
    "root": "hips",
    "torso": "neck.0",
    "neck": "head",
    "left_shoulder": "upper_arm.L",
    "left_elbow": "forearm.L",
    "left_hand": "hand.L",
    "right_shoulder": "upper_arm.R",
    "right_elbow": "forearm.R",
    "right_hand": "hand.R",
    "left_hip": "thigh.L",
    "left_knee": "shin.L",
    "left_foot": "foot.L",
    "right_hip": "thigh.R",
    "right_knee": "shin.R",
    "right_foot": "foot.R",
}
COCO_KEYPOINTS = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip",
    "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
)  # fmt: skip
COCO_ROLES = {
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
_COCO_MIDPOINTS = {"hips": ("left_hip", "right_hip"), "neck.0": ("left_shoulder", "right_shoulder")}


def _point(value, path, element) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in value)
    except (TypeError, ValueError):
        raise InputError("expected a pair of numbers [x, y]", path=path, element=element) from None
    if not (np.isfinite(x) and np.isfinite(y)):
        raise InputError("coordinates must be finite", path=path, element=element)
    return x, y


def _read_ours(data, path) -> dict[str, tuple[float, float]]:
    joints = data.get("joints") if isinstance(data, dict) else None
    if not isinstance(joints, dict) or not joints:
        raise InputError('expected {"joints": {"<joint name>": [x, y], ...}}', path=path)
    return {str(k): _point(v, path, str(k)) for k, v in joints.items()}


def _read_ad(data, path) -> dict[str, tuple[float, float]]:
    roles: dict[str, tuple[float, float]] = {}
    for k, item in enumerate(data.get("skeleton") or []):
        name = item.get("name") if isinstance(item, dict) else None
        if name is None or "loc" not in item:
            raise InputError("each skeleton entry needs a name and a loc", path=path,
                             element=f"skeleton[{k}]")  # fmt: skip
        if name in AD_ROLES:
            x, y = _point(item["loc"], path, name)
            roles[AD_ROLES[name]] = (x + 0.5, y + 0.5)
    if not roles:
        raise InputError("no AnimatedDrawings joint names (root, torso, left_hand ...)", path=path)
    return roles


def _read_coco(data, path, picture: str | None) -> dict[str, tuple[float, float]]:
    images = {im["id"]: im for im in data.get("images", [])}
    people = [a for a in data.get("annotations", []) if a.get("keypoints")]
    if picture is not None and len(images) > 1:
        ids = [i for i, im in images.items() if Path(im.get("file_name", "")).name == picture]
        people = [a for a in people if a.get("image_id") in ids]
    if not people:
        raise InputError(f"no person with keypoints{f' for {picture}' if picture else ''}",
                         path=path)  # fmt: skip
    person = max(people, key=lambda a: (a.get("num_keypoints", 0), a.get("area", 0)))
    kp = np.asarray(person["keypoints"], dtype=np.float64).reshape(-1, 3)
    if len(kp) != len(COCO_KEYPOINTS):
        raise InputError(f"expected {len(COCO_KEYPOINTS)} keypoints, got {len(kp)}", path=path,
                         element=f"annotation {person.get('id')}")  # fmt: skip
    seen = {n: (x, y) for n, (x, y, v) in zip(COCO_KEYPOINTS, kp, strict=True) if v > 0}
    roles = {COCO_ROLES[n]: p for n, p in seen.items() if n in COCO_ROLES}
    for role, (a, b) in _COCO_MIDPOINTS.items():
        if a in seen and b in seen:
            roles[role] = tuple((np.array(seen[a]) + np.array(seen[b])) / 2)
    return roles


def read_joints(path: str | os.PathLike[str], *, picture: str | None = None):
    """Read a joints file: returns ``(kind, joints)``.

    ``kind`` is ``"names"`` (our JSON: keys are template joint names) or
    ``"roles"`` (AnimatedDrawings, COCO: keys are roles, see the table).
    ``picture`` (a file name) picks the image in a COCO file with several.
    Raises :class:`InputError` naming the file for anything malformed.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"cannot read the joints file ({exc.strerror})", path=p) from None
    if p.suffix.lower() in (".yaml", ".yml"):
        import yaml

        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            line = getattr(getattr(exc, "problem_mark", None), "line", None)
            raise InputError("not valid YAML", path=p,
                             line=None if line is None else line + 1) from None  # fmt: skip
        if not isinstance(data, dict) or "skeleton" not in data:
            raise InputError("expected an AnimatedDrawings char_cfg.yaml (a skeleton list)",
                             path=p)  # fmt: skip
        return "roles", _read_ad(data, p)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON ({exc.msg})", path=p, line=exc.lineno) from None
    if isinstance(data, dict) and "annotations" in data:
        return "roles", _read_coco(data, p, picture)
    return "names", _read_ours(data, p)


def joints_to_template(kind: str, joints: dict, skeleton, *, path=None) -> dict:
    """``{template joint name: (x, y)}`` from :func:`read_joints`' output.

    Names must exist in the template; roles the template lacks are dropped.
    """
    names = list(skeleton.names)
    if kind == "names":
        for name in joints:
            if name not in names:
                raise InputError(f"joint {name!r} is not in the template; its joints are "
                                 f"{', '.join(names[:6])}, ...", path=path,
                                 element=name)  # fmt: skip
        return dict(joints)
    from usdanim.motion.joint_map import joint_roles

    by_role = {role: name for name, role in joint_roles(skeleton).items()}
    return {by_role[r]: xy for r, xy in joints.items() if r in by_role}
